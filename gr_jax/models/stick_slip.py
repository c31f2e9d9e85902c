"""Dry friction as it is: stick and slip of every friction element (Leine's switch model).

A friction element is a coordinate whose damper has a dry-friction part of limit L: the blade
lags with ``blade_damper`` ``dry_friction`` or ``hydraulic_dry`` (L = m_db of that blade) and the
fuselage roll and pitch with gear friction (L = m_dx, m_dz). The element's friction moment
lambda enters its row of the equations of motion as -lambda (as m_db sign(v) does). It

- slips while its rate v is outside the stick band |v| < eta: lambda = L sign(v);
- sticks inside the band while the moment that holds it, lambda_h, is within the limit
  (|lambda_h| <= L): its acceleration is zero and the rest of the system moves with that
  coordinate held (the holding moments are the constraint's reactions);
- breaks away inside the band when |lambda_h| > L: lambda = L sign(lambda_h), the limit in the
  direction that resists the excess, so the coordinate accelerates out of the band in the
  direction of the net moment and slips on with the same lambda.

This is the switch model of Leine, van Campen, de Kraker and van den Steen (1998), "Stick-slip
vibrations induced by alternate friction models", Nonlinear Dynamics 16, 41-54, extended to
several coupled elements: the elements in the band form a small linear complementarity problem
(which of them can be held together), solved by principal pivoting
(``stick_slip_accelerations``). The right-hand side is discontinuous only where a slipping
element enters the band (its moment jumps from kinetic to holding, as the physical one does at
v = 0); break-away is continuous (the holding moment equals the limit there). An adaptive
integrator locates each such jump by its error control; the constant-step RK4 of
``analyses.rk4`` captures a stick at the end of the step in which the rate changes sign.

Everything is elementwise on the state's components (``equations_of_motion``'s component form,
with the blade values as lists of N arrays): under ``jax.vmap`` each trajectory of a batch is in
its own stick / slip state. The held coordinates change the fuselage solve only through which
blades take part in it (``fuselage_system``'s ``free`` weights) and which fuselage rows are held.

Units: params in seconds (``in_seconds``), rates in rad/s, the band eta in rad/s.
"""

from __future__ import annotations

from typing import NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from ..parameters import RotorParams
from .dampers import FRICTION_DAMPERS
from .equations_of_motion import (
    FuselageSystem,
    _blade_map,
    blade_terms,
    blade_values,
    fuselage_system,
    gear_terms,
    solve_fuselage,
)


class FrictionElements(NamedTuple):
    """Which coordinates are friction elements (static): the blades' lags, the fuselage roll
    (gear friction m_dx) and pitch (m_dz)."""

    blades: bool
    gear_x: bool
    gear_z: bool

    @property
    def any(self) -> bool:
        return self.blades or self.gear_x or self.gear_z


def _may_be_nonzero(leaf) -> bool:
    if isinstance(leaf, jax.core.Tracer):
        return True
    return bool(np.any(np.asarray(leaf) != 0))


def friction_elements(params: RotorParams, gear: bool | None = None) -> FrictionElements:
    """The friction elements of a rotor: its blades when the damper law has dry friction, the
    gear when m_dx (m_dz with pitch) is non-zero. gear: True / False to say so, None to decide
    from the values (a traced value counts as possibly non-zero)."""
    blades = params.blade_damper in FRICTION_DAMPERS
    if gear is None:
        gear_x = _may_be_nonzero(params.m_dx)
        gear_z = params.pitch and _may_be_nonzero(params.m_dz)
    else:
        gear_x, gear_z = bool(gear), bool(gear) and params.pitch
    return FrictionElements(blades, gear_x, gear_z)


def has_dry_friction(params: RotorParams) -> bool:
    """Whether the rotor certainly has a friction element: its blade damper law has dry friction,
    or a concrete (not traced) gear coefficient m_dx (m_dz with pitch) is non-zero."""
    if params.blade_damper in FRICTION_DAMPERS:
        return True
    names = ("m_dx", "m_dz") if params.pitch else ("m_dx",)
    return any(not isinstance(getattr(params, n), jax.core.Tracer) and _may_be_nonzero(getattr(params, n))
               for n in names)


class StickSlip(NamedTuple):
    """The stick-slip model of a rotor: its friction elements (static) and the half-width eta of
    the stick band [rad/s] (a number or a traced scalar)."""

    elements: FrictionElements
    band: jax.Array


class ElementState(NamedTuple):
    """The friction elements after an evaluation: held (stuck) and their friction moments
    lambda [rad/s^2], for the blades (in the blades' container; None without blade friction) and
    the gear in roll and pitch (None where not an element)."""

    blades_held: object
    blades_moment: object
    x_held: object
    x_moment: object
    z_held: object
    z_moment: object


def _held_solve(params: RotorParams, terms, G0_x, G0_z, state: ElementState):
    """Accelerations with the held elements held and the others under their moments.

    Returns (blade accelerations, fuselage accelerations (tuple), holding moments as an
    ``ElementState`` (blades, roll, pitch; meaningful where held)).
    """
    if state.blades_held is not None:
        free = _blade_map(lambda h, f: jnp.where(h, 0.0, 1.0).astype(f.dtype), state.blades_held, terms.F)
        F = _blade_map(lambda f, h, m: f - jnp.where(h, 0.0, m), terms.F, state.blades_held, state.blades_moment)
    else:
        free, F = None, terms.F
    G_x = G0_x if state.x_held is None else G0_x - jnp.where(state.x_held, 0.0, state.x_moment)
    G_z = G0_z if state.z_held is None else G0_z - jnp.where(state.z_held, 0.0, state.z_moment)
    a11, a12, a21, a22, b1, b2 = fuselage_system(params, terms._replace(F=F), G_x, G_z, free)
    holding_z = None
    if not params.pitch:
        thdd_x = b1 / a11
        if state.x_held is not None:
            thdd_x = jnp.where(state.x_held, 0.0, thdd_x)
        thdd_z = None
        holding_x = b1
    else:
        # A held fuselage row is the identity row theta'' = 0; the other row is solved alone.
        one, zero = jnp.ones_like(a11), jnp.zeros_like(a11)
        hx = False if state.x_held is None else state.x_held
        hz = False if state.z_held is None else state.z_held
        thdd_x, thdd_z = solve_fuselage(FuselageSystem(
            jnp.where(hx, one, a11), jnp.where(hx, zero, a12), jnp.where(hz, zero, a21), jnp.where(hz, one, a22),
            jnp.where(hx, zero, b1), jnp.where(hz, zero, b2)))
        holding_x = b1 - a12 * thdd_z
        holding_z = b2 - a21 * thdd_x
    eps1 = blade_values(params.eps1, terms.R, params.N)  # each blade's own coupling
    if params.pitch:
        coupling = _blade_map(lambda r, q, e: e * (r * thdd_x - q * thdd_z), terms.R, terms.Q, eps1)
    else:
        coupling = _blade_map(lambda r, e: e * r * thdd_x, terms.R, eps1)
    if state.blades_held is not None:
        holding_b = _blade_map(lambda f, c: f + c, terms.F, coupling)
        xidd = _blade_map(lambda h, f, c: jnp.where(h, 0.0, f + c), state.blades_held, F, coupling)
    else:
        holding_b = None
        xidd = _blade_map(lambda f, c: f + c, F, coupling)
    fuselage_dd = (thdd_x,) if thdd_z is None else (thdd_x, thdd_z)
    return xidd, fuselage_dd, ElementState(None, holding_b, None, holding_x, None, holding_z)


#: Most pivots of the stick / slip state in one evaluation (``stick_slip_accelerations``); a
#: few are needed at most in practice (measured: tests/test_stick_slip.py), this only bounds
#: a pathological case.
MAX_PIVOTS = 16

_GROUPS = (("blades_held", "blades_moment"), ("x_held", "x_moment"), ("z_held", "z_moment"))


def _first(flags, before, blades: bool):
    """The first True of ``flags`` after those ``before``: (that one, in the container of
    ``flags``, and before | any). blades: flags is the blades' container (a list of N arrays or
    an array with a trailing blade axis), else one element's array."""
    if not blades:
        return flags & ~before, before | flags
    if isinstance(flags, (list, tuple)):
        out = []
        for f in flags:
            out.append(f & ~before)
            before = before | f
        return out, before
    first = flags & (jnp.cumsum(flags, axis=-1) == 1) & ~before[..., None]
    return first, before | jnp.any(flags, axis=-1)


def stick_slip_accelerations(params: RotorParams, sin_psi, cos_psi, xi, xid, fuselage: Sequence, Omega_rad,
                             model: StickSlip):
    """The second derivatives of every component with stick and slip (module docstring).

    As ``equations_of_motion.component_accelerations`` (either blade container); model:
    ``StickSlip``. Returns (blade accelerations, fuselage tuple, ``ElementState``).

    The stick / slip state of the elements in the band is a linear complementarity problem
    (the held accelerations are zero with the holding moments within their limits; a released
    element accelerates in the direction of its friction moment). It is solved by principal
    pivoting with Murty's least-index rule (Murty 1974, "Note on a Bard-type scheme for solving
    the complementarity problem", Opsearch 11; finite for the P-matrix of a positive definite
    mass matrix): start with every element of the band held; while an element is infeasible --
    held beyond its limit, or released against its moment -- switch the first such one and
    solve again. Usually no switch is needed, so the loop runs only while some trajectory needs one.
    """
    elements, band = model.elements, model.band
    terms = blade_terms(params, sin_psi, cos_psi, xi, xid, Omega_rad, friction=False)
    th_x, thd_x = fuselage[0], fuselage[1]
    th_z, thd_z = (fuselage[2], fuselage[3]) if params.pitch else (None, None)
    G0_x, G0_z = gear_terms(params, th_x, thd_x, th_z, thd_z, friction=False)
    in_band = lambda v: jnp.abs(v) < band  # noqa: E731
    state = ElementState(None, None, None, None, None, None)
    limits = dict(blades_moment=None, x_moment=None, z_moment=None)
    bands = dict(blades_held=None, x_held=None, z_held=None)
    if elements.blades:
        m_db = params.m_db if not isinstance(xid, (list, tuple)) else [params.m_db[..., k] for k in range(params.N)]
        bands["blades_held"] = _blade_map(in_band, xid)
        state = state._replace(blades_held=bands["blades_held"],
                               blades_moment=_blade_map(lambda L, v: L * jnp.sign(v), m_db, xid))
        limits["blades_moment"] = m_db
    if elements.gear_x:
        bands["x_held"] = in_band(thd_x)
        state = state._replace(x_held=bands["x_held"], x_moment=params.m_dx * jnp.sign(thd_x))
        limits["x_moment"] = params.m_dx
    if elements.gear_z:
        bands["z_held"] = in_band(thd_z)
        state = state._replace(z_held=bands["z_held"], z_moment=params.m_dz * jnp.sign(thd_z))
        limits["z_moment"] = params.m_dz
    present = [(h, m) for h, m in _GROUPS if getattr(state, h) is not None]

    def infeasible(state, solution):
        """Per group: held beyond the limit, or released in the band against its moment."""
        xidd, fuselage_dd, holding = solution
        accelerations = dict(blades_moment=xidd, x_moment=fuselage_dd[0],
                             z_moment=fuselage_dd[-1] if params.pitch else None)
        out = {}
        for held_name, moment_name in present:
            L = limits[moment_name]

            def flag(held, band_, h, m, a, L):
                tol = 1e-12 * L
                beyond = held & (jnp.abs(h) - L > tol)
                against = band_ & ~held & (-jnp.sign(m) * a > tol)
                return beyond | against

            out[held_name] = _blade_map(flag, getattr(state, held_name), bands[held_name],
                                        getattr(holding, moment_name), getattr(state, moment_name),
                                        accelerations[moment_name], L)
        return out

    def switch(state, solution, chosen, hold_released: bool):
        """Release the chosen held elements (moment: the limit toward the holding moment) and,
        with hold_released, hold the chosen released ones."""
        holding = solution[2]
        update = {}
        for held_name, moment_name in present:
            def one(f, held, m, h, L):
                return (held ^ f) if hold_released else (held & ~f), jnp.where(f & held, L * jnp.sign(h), m)

            pairs = _blade_map(one, chosen[held_name], getattr(state, held_name), getattr(state, moment_name),
                               getattr(holding, moment_name), limits[moment_name])
            if isinstance(pairs, list):
                update[held_name], update[moment_name] = [p[0] for p in pairs], [p[1] for p in pairs]
            else:
                update[held_name], update[moment_name] = pairs
        return state._replace(**update)

    def pivot(state, solution, flags):
        """Switch the first infeasible element of each trajectory (Murty's least-index rule)."""
        before = jnp.zeros(jnp.shape(fuselage_dd_shape), bool)
        first = {}
        for held_name, _ in present:
            first[held_name], before = _first(flags[held_name], before, held_name == "blades_held")
        return switch(state, solution, first, hold_released=True)

    def pending(flags):
        out = jnp.zeros((), bool)
        for value in flags.values():
            for v in (value if isinstance(value, (list, tuple)) else [value]):
                out = out | jnp.any(v)
        return out

    def body(carry):
        i, state, solution, flags = carry
        state = pivot(state, solution, flags)
        solution = _held_solve(params, terms, G0_x, G0_z, state)
        return i + 1, state, solution, infeasible(state, solution)

    solution = _held_solve(params, terms, G0_x, G0_z, state)
    fuselage_dd_shape = solution[1][0]  # one trajectory's (or the batch's) shape
    # An element that reverses through the band is held at first and released here; the
    # pivoting loop below then runs only where releasing it changed what the others need.
    state = switch(state, solution, infeasible(state, solution), hold_released=False)
    solution = _held_solve(params, terms, G0_x, G0_z, state)
    carry = (jnp.zeros((), jnp.int32), state, solution, infeasible(state, solution))
    _, state, solution, _ = jax.lax.while_loop(lambda c: (c[0] < MAX_PIVOTS) & pending(c[3]), body, carry)
    xidd, fuselage_dd, holding = solution
    final = {}
    for held_name, moment_name in present:
        args = (getattr(state, held_name), getattr(holding, moment_name), getattr(state, moment_name))
        final[moment_name] = _blade_map(lambda a, h, m: jnp.where(a, h, m), *args)
    return xidd, fuselage_dd, state._replace(**final)


def held_rates(params: RotorParams, state: ElementState, xid, fuselage_rates: Sequence):
    """The angles' time derivatives with the held elements held: zero where an element sticks
    (its rate, inside the band, does not move it), the rate elsewhere. xid: the blades' rates
    (either container); fuselage_rates: (theta_x',) or (theta_x', theta_z'). Returns (blade
    rates, fuselage tuple)."""
    hold = lambda held, v: v if held is None else jnp.where(held, jnp.zeros_like(v), v)  # noqa: E731
    blades = xid if state.blades_held is None else _blade_map(hold, state.blades_held, xid)
    out = [hold(state.x_held, fuselage_rates[0])]
    if len(fuselage_rates) > 1:
        out.append(hold(state.z_held, fuselage_rates[1]))
    return blades, tuple(out)


def held_flags(state: ElementState) -> list:
    """Whether each friction element is held, in element order (blades 0..N-1, roll, pitch;
    those present); the blades as given in a list container."""
    flags = list(state.blades_held) if state.blades_held is not None else []
    flags += [h for h in (state.x_held, state.z_held) if h is not None]
    return flags


def element_rates(params: RotorParams, elements: FrictionElements) -> list[int]:
    """Indices, in a state (vector or tuple of components), of the friction elements' rates, in
    element order."""
    N, pitch = params.N, params.pitch
    nq = N + 1 + int(pitch)
    index = list(range(nq, nq + N)) if elements.blades else []
    if elements.gear_x:
        index.append(nq + N)
    if elements.gear_z:
        index.append(nq + N + 1)
    return index


def stick_slip_rhs(t, y, params: RotorParams, Omega_rad, model: StickSlip):
    """dy/dt of the state vector ``y`` with stick and slip (``rotating_frame_rhs``'s layout)."""
    N = params.N
    nq = N + 1 + int(params.pitch)
    psi = Omega_rad * t + 2.0 * jnp.pi * jnp.arange(N) / N
    sin_psi, cos_psi = jnp.sin(psi), jnp.cos(psi)
    fuselage = (y[N], y[nq + N], y[N + 1], y[nq + N + 1]) if params.pitch else (y[N], y[nq + N])
    xidd, fuselage_dd, state = stick_slip_accelerations(params, sin_psi, cos_psi, y[:N], y[nq:nq + N], fuselage,
                                                         Omega_rad, model)
    rates = held_rates(params, state, y[nq:nq + N], (y[nq + N],) + ((y[nq + N + 1],) if params.pitch else ()))
    return jnp.concatenate([rates[0]] + [r[None] for r in rates[1]] + [xidd] + [a[None] for a in fuselage_dd])


__all__ = ["FrictionElements", "StickSlip", "ElementState", "friction_elements", "stick_slip_accelerations",
           "stick_slip_rhs", "element_rates"]
