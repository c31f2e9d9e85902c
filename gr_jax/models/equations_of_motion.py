"""Rotating-frame equations of motion: N blades lagging on a rolling (and pitching) fuselage.

docs/model.md sections 2-3, in the scaled lag angle xi~ = kappa xi. State vector, for N blades:

    y = [xi~_0 .. xi~_{N-1}, theta_x, (theta_z), xi~'_0 .. xi~'_{N-1}, theta_x', (theta_z')]

blade k at azimuth psi_k = Omega t + 2 pi k / N. Every geometry is written in one form: the blade
row  xi~_k'' = F_k + eps1 (R_k theta_x'' - Q_k theta_z''),  the fuselage rows
theta_x'' = G_x + (2 eps2/N) sum_k (R_k xi~_k'' + Bx_k),  theta_z'' = G_z - (2 eps3/N) sum_k (Q_k xi~_k'' + Bz_k),
where (R_k, Q_k) are sin/cos of the blade's lag-displaced azimuth in the chosen geometry:

- linear:    R = sin psi, Q = cos psi, Bx = -Omega^2 sin psi xi~ + 2 Omega cos psi xi~'  (Eqs. 1-3)
- quadratic: R = sin psi + cos psi xi~/kappa, Q = cos psi - sin psi xi~/kappa, and the second-order
             terms of A4 (docs/model.md section 3) in Bx
- exact:     R = sin(psi + xi), Q = cos(psi + xi), Bx = kappa (Omega + xi')^2 cos(psi + xi)   (A1-A2)

(physical xi = xi~/kappa). The pitch rows of quadratic and exact geometry are the same
construction for the hub motion along the other axis (the paper writes A1-A2 for roll only).
Substituting the blade rows into the fuselage rows leaves a 2 x 2 (1 x 1 for roll) system for
the fuselage accelerations, solved in closed form: no matrix factorisation in the step.

Time is in seconds: pass ``in_seconds(params)`` and the rotor speed ``Omega_rad`` in rad/s.

One implementation, in component form (``blade_terms``, ``fuselage_accelerations``,
``blade_accelerations``, or the three at once in ``component_accelerations``): one array per
state component, elementwise operations only. The blades' values come either as sequences of N
same-shape arrays, so that a batch of trajectories is a structure of arrays that vectorises (the
RK4 core of ``analyses.rk4``, which takes the blades' sines and cosines from one azimuth by
rotations: ``blade_azimuth_terms``), or as one array with a trailing blade axis. ``accelerations``
and ``rotating_frame_rhs`` are the same equations on a state vector (for diffrax and the Floquet
analysis): they slice the vector into the blades' and the fuselage's components, take each
blade's sin / cos psi_k, call the component form and stack.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple, Sequence

import jax.numpy as jnp

from ..parameters import RotorParams
from .dampers import blade_damper_moment, elastomer_spring_moment, gear_damper_moment
from .multiblade import lag_stiffness


def state_size(params: RotorParams) -> int:
    """Length of the state vector: 2 (N + 1) for roll, 2 (N + 2) for roll and pitch."""
    return 2 * (params.N + 1 + int(params.pitch))


def initial_state(params: RotorParams, theta_x0=0.0, theta_z0=0.0, xi0=None):
    """State at rest but for a roll (and pitch) disturbance and optional scaled lag angles xi~."""
    N = params.N
    nq = N + 1 + int(params.pitch)
    y0 = jnp.zeros(2 * nq, dtype=jnp.result_type(float))
    if xi0 is not None:
        y0 = y0.at[:N].set(jnp.broadcast_to(jnp.asarray(xi0, dtype=y0.dtype), (N,)))
    y0 = y0.at[N].set(theta_x0)
    if params.pitch:
        y0 = y0.at[N + 1].set(theta_z0)
    return y0


def geometry_terms(geometry: str, s, c, xi, xid, Omega_rad, kappa):
    """(R, Q, Bx, Bz) of one blade for the chosen geometry (see the module docstring).

    s, c: sine and cosine of the blade's azimuth psi; xi, xid: scaled lag xi~ [rad] and its rate
    [rad/s]; Omega_rad: rotor speed [rad/s]; kappa: the lag scaling. Exact geometry takes
    sin / cos (psi + xi) by the angle-addition formulas (one sin / cos pair of xi~ / kappa); the
    other geometries need no further trigonometry.
    """
    w2 = Omega_rad * Omega_rad
    if geometry == "linear":
        R, Q = s, c
        Bx = -w2 * s * xi + 2.0 * Omega_rad * c * xid
        Bz = -w2 * c * xi - 2.0 * Omega_rad * s * xid
    elif geometry == "quadratic":
        g = xi / kappa
        R = s + c * g
        Q = c - s * g
        Bx = (-w2 * s * xi + 2.0 * Omega_rad * c * xid
              + (-2.0 * Omega_rad * s * xid * xi + c * (-0.5 * w2 * xi * xi + xid * xid)) / kappa)
        Bz = (-w2 * c * xi - 2.0 * Omega_rad * s * xid
              + (0.5 * w2 * s * xi * xi - 2.0 * Omega_rad * c * xi * xid - s * xid * xid) / kappa)
    elif geometry == "exact":
        g = xi / kappa
        sg, cg = jnp.sin(g), jnp.cos(g)
        R, Q = s * cg + c * sg, c * cg - s * sg
        w = Omega_rad + xid / kappa
        Bx = kappa * w * w * Q
        Bz = -kappa * w * w * R
    else:
        raise ValueError(f"geometry: unknown geometry {geometry!r}")
    return R, Q, Bx, Bz


# --------------------------------------------------------------------------------------------
# Component form (structure of arrays)


def blade_azimuth_terms(sin_a, cos_a, N: int):
    """sin psi_k and cos psi_k, psi_k = a + 2 pi k / N, from sin a and cos a: two lists of N arrays.

    The blade offsets are rotations by constants, so one sin / cos pair serves every blade.
    """
    sin_psi, cos_psi = [sin_a], [cos_a]
    for k in range(1, N):
        ck, sk = math.cos(2.0 * math.pi * k / N), math.sin(2.0 * math.pi * k / N)
        sin_psi.append(sin_a * ck + cos_a * sk)
        cos_psi.append(cos_a * ck - sin_a * sk)
    return sin_psi, cos_psi


class BladeTerms(NamedTuple):
    """Per-blade terms of the equations (module docstring), in the blade container of the state
    they came from (``blade_terms``): lists of N arrays, or arrays with a trailing blade axis.

    F: blade restoring and damping acceleration F_k; R, Q: sin / cos of the blade's
    lag-displaced azimuth; Bx, Bz: the blade's inertia terms in the fuselage rows.
    """

    F: Any
    R: Any
    Q: Any
    Bx: Any
    Bz: Any


def _is_sequence(blades) -> bool:
    """Whether a per-blade quantity is a sequence of N arrays (else an array with a blade axis)."""
    return isinstance(blades, (list, tuple))


def _blade_sum(fn, *blades):
    """sum over the blades of fn(per-blade values...), for either blade container."""
    if _is_sequence(blades[0]):
        return sum(fn(*values) for values in zip(*blades))
    return jnp.sum(fn(*blades), axis=-1)


def _blade_map(fn, *blades):
    """fn applied blade by blade, in the container of ``blades[0]``."""
    if _is_sequence(blades[0]):
        return [fn(*values) for values in zip(*blades)]
    return fn(*blades)


def blade_values(leaf, like, N: int):
    """A per-blade coefficient (..., N) in the blade container of ``like`` (``blade_terms``): the
    list of its N columns for a sequence, the array itself (its trailing blade axis) otherwise."""
    if _is_sequence(like):
        return [leaf[..., k] for k in range(N)]
    return leaf


def blade_terms(params: RotorParams, sin_psi, cos_psi, xi, xid, Omega_rad, sign_smoothing=None,
                friction: bool = True) -> BladeTerms:
    """F_k, R_k, Q_k, Bx_k, Bz_k of each blade from its azimuth's sine and cosine, lag xi~_k and rate.

    params: in seconds (``in_seconds``), leaves that broadcast against the state components
    (per-blade coefficients (..., N)). sin_psi, cos_psi (of each blade's azimuth psi_k), xi (the
    scaled lags xi~_k [rad]) and xid (their rates [rad/s]) are given per blade in one of two
    containers: sequences of N arrays of one shape (the structure of arrays of the RK4 core), or
    arrays with a trailing blade axis (..., N) (the state-vector form, ``accelerations``).
    Omega_rad: rotor speed [rad/s]; sign_smoothing: None for an exact sign() in the dry-friction
    law, else the width v_s [rad/s] of tanh(v / v_s); friction=False leaves the dry-friction
    moment out of F_k (``models.stick_slip`` adds it). Returns ``BladeTerms`` in the same container.

    The restoring term of F_k is (nu0_k^2 Omega^2 + omega_lag_k^2) xi~_k (``multiblade.lag_stiffness``:
    centrifugal stiffness plus the lag spring) in every geometry: both are linear in the lag
    angle in A1, and the spring's moment about the hinge does not reach the fuselage rows
    (docs/model.md section 3). Every blade coefficient is the blade's own (dissimilar blades).
    """
    def blade(s, c, x, xd, coefficient):
        r, q, bx, bz = geometry_terms(params.geometry, s, c, x, xd, Omega_rad, coefficient(params.kappa))
        moment = blade_damper_moment(params.blade_damper, xd, coefficient(params.sigma), coefficient(params.m_db),
                                     coefficient(params.m0), coefficient(params.d), sign_smoothing, friction,
                                     s_b=coefficient(params.s_b), table=params.damper_table)
        spring = lag_stiffness(params, Omega_rad, coefficient)
        elastomer = elastomer_spring_moment(params.blade_damper, x, coefficient(params.s_b), params.damper_table)
        if elastomer is not None:
            moment = moment + elastomer
        return -(2.0 * coefficient(params.n_b) * xd + moment + spring * x), r, q, bx, bz

    if not _is_sequence(xi):
        return BladeTerms(*blade(sin_psi, cos_psi, xi, xid, lambda leaf: leaf))
    per_blade = [blade(sin_psi[k], cos_psi[k], xi[k], xid[k], lambda leaf, k=k: leaf[..., k]) for k in range(params.N)]
    return BladeTerms(*(list(column) for column in zip(*per_blade)))


def gear_terms(params: RotorParams, th_x, thd_x, th_z=None, thd_z=None, sign_smoothing=None, friction: bool = True):
    """(G_x, G_z): the fuselage's own restoring and damping accelerations [rad/s^2] (G_z None for
    roll only); friction=False leaves the gear friction m_dx, m_dz out (``models.stick_slip``)."""
    G_x = -(2.0 * params.n_x * thd_x + gear_damper_moment(thd_x, params.m_hx, params.m_dx, sign_smoothing, friction,
                                                                 table=params.gear_table, scale=params.s_gx)
            + params.P_x**2 * th_x)
    if not params.pitch:
        return G_x, None
    G_z = -(2.0 * params.n_z * thd_z + gear_damper_moment(thd_z, params.m_hz, params.m_dz, sign_smoothing, friction,
                                                                 table=params.gear_table, scale=params.s_gz)
            + params.P_z**2 * th_z)
    return G_x, G_z


class FuselageSystem(NamedTuple):
    """The fuselage rows once the blade rows are substituted: [a11 a12; a21 a22] (theta_x'',
    theta_z'') = (b1, b2); a12, a21, a22, b2 are None for the roll-only fuselage."""

    a11: Any
    a12: Any
    a21: Any
    a22: Any
    b1: Any
    b2: Any


def fuselage_system(params: RotorParams, terms: BladeTerms, G_x, G_z=None, free=None) -> FuselageSystem:
    """The fuselage rows (``FuselageSystem``) from the blade terms and the fuselage's own G_x, G_z.

    free: None (every blade lags freely), or per blade (the container of ``terms``) 1 where the
    lag is free and 0 where it is held (a stuck friction damper: xi~_k'' = 0, so its row drops out
    of the substitution; its inertia terms Bx_k, Bz_k stay).
    """
    N = params.N
    if free is None:
        weighted = lambda fn: _blade_sum(fn, terms.R, terms.Q, terms.F)  # noqa: E731
    else:
        weighted = lambda fn: _blade_sum(lambda r, q, f, w: w * fn(r, q, f), terms.R, terms.Q, terms.F, free)  # noqa: E731
    # The inertia coupling eps1_k of each blade, as the largest coupling times each blade's share
    # of it (exactly 1 for equal blades, whose arithmetic is then that of a single coupling).
    largest = jnp.max(params.eps1, axis=-1)
    safe = jnp.where(largest > 0, largest, 1.0)[..., None]
    share = blade_values(jnp.where(largest[..., None] > 0, params.eps1 / safe, 0.0), terms.R, N)
    if free is None:
        coupled = lambda a, b: _blade_sum(lambda s, x, y: (s * x) * y, share, a, b)  # noqa: E731
    else:
        coupled = lambda a, b: _blade_sum(lambda s, x, y, w: w * ((s * x) * y), share, a, b, free)  # noqa: E731
    c_x = 2.0 * params.eps2 / N
    a11 = 1.0 - c_x * largest * coupled(terms.R, terms.R)
    b1 = G_x + c_x * (weighted(lambda r, q, f: r * f) + _blade_sum(lambda b: b, terms.Bx))
    if not params.pitch:
        return FuselageSystem(a11, None, None, None, b1, None)
    c_z = 2.0 * params.eps3 / N
    rq = coupled(terms.R, terms.Q)
    a12 = c_x * largest * rq
    a21 = c_z * largest * rq
    a22 = 1.0 - c_z * largest * coupled(terms.Q, terms.Q)
    b2 = G_z - c_z * (weighted(lambda r, q, f: q * f) + _blade_sum(lambda b: b, terms.Bz))
    return FuselageSystem(a11, a12, a21, a22, b1, b2)


def solve_fuselage(system: FuselageSystem):
    """(theta_x'', theta_z'') of a ``FuselageSystem`` in closed form (theta_z'' None for roll)."""
    a11, a12, a21, a22, b1, b2 = system
    if a12 is None:
        return b1 / a11, None
    det = a11 * a22 - a12 * a21
    return (b1 * a22 - a12 * b2) / det, (a11 * b2 - a21 * b1) / det


#: The fraction of its value at rest below which the fuselage rows' determinant counts as
#: singular (``mass_matrix_degenerate``): the blades' inertia coupling has grown a hundredfold.
MASS_MATRIX_FLOOR = 0.01


def mass_matrix_degenerate(params: RotorParams, sin_psi, cos_psi, xi):
    """True where the lags make the fuselage rows singular: their determinant (``fuselage_system``
    with every blade free) below ``MASS_MATRIX_FLOOR`` of its value at rest (1 - eps1 eps2)
    (1 - eps1 eps3). Only the lag-displaced geometries can get there -- quadratic geometry at a
    physical lag of about sqrt(1 / (eps1 eps2) - 1) rad (1.8 rad for the preset), far outside the
    expansion's range; linear geometry's rows are validated regular -- so this is False for
    linear geometry. Blade values in either container of ``blade_terms``.
    """
    if params.geometry == "linear":
        return False
    zero = (lambda v: [jnp.zeros_like(x) for x in v]) if _is_sequence(xi) else jnp.zeros_like
    terms = blade_terms(params, sin_psi, cos_psi, xi, zero(xi), jnp.zeros(()))
    a11, a12, a21, a22, _, _ = fuselage_system(params, terms, 0.0, 0.0 if params.pitch else None)
    eps1 = jnp.max(params.eps1, axis=-1)  # the blades' largest coupling (equal blades: theirs)
    rest = 1.0 - eps1 * params.eps2
    if not params.pitch:
        return a11 < MASS_MATRIX_FLOOR * rest
    rest = rest * (1.0 - eps1 * params.eps3)
    return a11 * a22 - a12 * a21 < MASS_MATRIX_FLOOR * rest


def fuselage_accelerations(params: RotorParams, terms: BladeTerms, th_x, thd_x, th_z=None, thd_z=None,
                           sign_smoothing=None):
    """(theta_x'', theta_z'') [rad/s^2] from the blade terms: the closed-form 1 x 1 (roll) or 2 x 2 solve.

    params: in seconds; terms: ``blade_terms`` of the same state (either container); th_x, thd_x
    (th_z, thd_z): fuselage roll (pitch) angle [rad] and rate [rad/s]; sign_smoothing: as in
    ``blade_terms`` (the gear dampers). theta_z'' is None for the roll-only fuselage.
    """
    G_x, G_z = gear_terms(params, th_x, thd_x, th_z, thd_z, sign_smoothing)
    return solve_fuselage(fuselage_system(params, terms, G_x, G_z))


def blade_accelerations(params: RotorParams, terms: BladeTerms, thdd_x, thdd_z=None):
    """xi~_k'' = F_k + eps1 (R_k theta_x'' - Q_k theta_z'') for each blade, in the container of
    ``terms`` (a list of N arrays, or an array with a trailing blade axis)."""
    eps1 = blade_values(params.eps1, terms.F, params.N)
    if thdd_z is None:
        return _blade_map(lambda f, r, e: f + e * r * thdd_x, terms.F, terms.R, eps1)
    return _blade_map(lambda f, r, q, e: f + e * (r * thdd_x - q * thdd_z), terms.F, terms.R, terms.Q, eps1)


def component_accelerations(params: RotorParams, sin_psi, cos_psi, xi, xid, fuselage: Sequence, Omega_rad,
                            sign_smoothing=None):
    """The second derivatives of every component: (xi~_k'' per blade, fuselage tuple).

    sin_psi, cos_psi, xi, xid: per blade, in either container of ``blade_terms``; fuselage:
    (theta_x, theta_x') or, with pitch, (theta_x, theta_x', theta_z, theta_z') [rad, rad/s]; the
    rest as in ``blade_terms``. The blade accelerations come in the blades' container; the
    fuselage tuple is (theta_x'',) or (theta_x'', theta_z'') [rad/s^2].
    """
    terms = blade_terms(params, sin_psi, cos_psi, xi, xid, Omega_rad, sign_smoothing)
    thdd_x, thdd_z = fuselage_accelerations(params, terms, *fuselage, sign_smoothing=sign_smoothing)
    fuselage_dd = (thdd_x,) if thdd_z is None else (thdd_x, thdd_z)
    return blade_accelerations(params, terms, *fuselage_dd), fuselage_dd


def split_state(params: RotorParams, y: Sequence):
    """(xi, xid, fuselage) of a state given as a sequence of its 2 nq components (a tuple of
    arrays, the RK4 core's state): the lists of the N lags and of their N rates, and the fuselage
    (angle, rate) pairs, as ``component_accelerations`` takes them."""
    N, pitch = params.N, params.pitch
    nq = N + 1 + int(pitch)
    q, r = [y[i] for i in range(nq)], [y[nq + i] for i in range(nq)]
    fuselage = (q[N], r[N], q[N + 1], r[N + 1]) if pitch else (q[N], r[N])
    return q[:N], r[:N], fuselage


def accelerations(t, y, params: RotorParams, Omega_rad, sign_smoothing=None):
    """Second derivatives (xi~_k'', theta_x'', theta_z'') of the state vector ``y`` at time ``t``.

    t [s]; y: the state vector (module docstring); params: in seconds (``in_seconds``);
    Omega_rad: rotor speed [rad/s]; sign_smoothing: None for an exact sign() in the dry-friction
    laws, else the width v_s [rad/s] of tanh(v / v_s). Returns an array of length N + 1 (+1 with
    pitch): ``component_accelerations`` with a blade axis (each blade's sin / cos psi_k), stacked.
    """
    N = params.N
    nq = N + 1 + int(params.pitch)
    psi = Omega_rad * t + 2.0 * jnp.pi * jnp.arange(N) / N
    fuselage = (y[N], y[nq + N], y[N + 1], y[nq + N + 1]) if params.pitch else (y[N], y[nq + N])
    xidd, fuselage_dd = component_accelerations(params, jnp.sin(psi), jnp.cos(psi), y[:N], y[nq:nq + N], fuselage,
                                                Omega_rad, sign_smoothing)
    return jnp.concatenate([xidd] + [a[None] for a in fuselage_dd])


def rotating_frame_rhs(t, y, params: RotorParams, Omega_rad, sign_smoothing=None):
    """dy/dt of the first-order system: (y's rates, ``accelerations``) [s, rad/s]."""
    nq = y.shape[0] // 2
    return jnp.concatenate([y[nq:], accelerations(t, y, params, Omega_rad, sign_smoothing)])
