"""Model parameters: one immutable pytree for every coefficient of the ground-resonance model.

Units follow the paper (docs/model.md section 1): every rate -- rotor speed Omega, fuselage
frequencies P_x and P_z, viscous coefficients n_b, n_x, n_z and the slope d of the combined
damper -- is in Hz. The harmonic-balance and multiblade equations are homogeneous in that unit;
time integration converts once to seconds (``in_seconds``). The blade-damper coefficients are the
paper's scaled ("tilde") values: sigma = sigma~, m_db = m_db~, m0 = m0~ (docs/model.md section 1).

Structure (number of blades, damper law, geometry, fuselage model) is static: changing it
recompiles. Every physical number is a dynamic float64 leaf: changing it never recompiles.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

BLADE_DAMPERS = ("viscous", "hydraulic", "dry_friction", "combined", "hydraulic_dry", "tabulated", "elastomeric")
#: Blade-damper laws from test data: the table each needs (``models.damper_tables``).
TABLE_DAMPERS = {"tabulated": "ForceVelocityTable", "elastomeric": "ElastomerTable"}
GEOMETRIES = ("linear", "quadratic", "exact")
FUSELAGES = ("roll", "roll_pitch")

#: The blade-damper law's coefficients (which of them a law reads: ``DAMPER_COEFFICIENTS``).
DAMPER_LAW_COEFFICIENTS = ("sigma", "m_db", "m0", "d", "s_b")
#: Coefficients of each blade, one value per blade (shape (..., N)): the blade's lag frequency
#: ratio, coupling and scaling (from its mass moment and inertia), lag spring, linear lag damper
#: and damper law. Equal values on every blade are the rotor of the multiblade and
#: harmonic-balance analyses; any other set is a rotor with dissimilar blades.
BLADE_COEFFICIENTS = ("nu0", "eps1", "n_b", "kappa", "omega_lag") + DAMPER_LAW_COEFFICIENTS
#: Coefficients of the rotor as a whole (the fuselage and its gear; eps2, eps3 are fuselage
#: inertia ratios), one value per rotor.
SCALAR_COEFFICIENTS = ("eps2", "eps3", "P_x", "P_z", "n_x", "n_z", "m_hx", "m_dx", "m_hz", "m_dz", "s_gx", "s_gz")
#: Scale factors of a tabulated gear damper in roll and pitch (1: the table as measured).
GEAR_TABLE_COEFFICIENTS = ("s_gx", "s_gz")
#: Which blade-damper coefficients each damper law reads (n_b is always there).
DAMPER_COEFFICIENTS = {
    "viscous": (),
    "hydraulic": ("sigma",),
    "dry_friction": ("m_db",),
    "combined": ("sigma", "m0", "d"),
    "hydraulic_dry": ("sigma", "m_db"),
    "tabulated": ("s_b",),
    "elastomeric": ("s_b",),
}
#: Coefficients that must not be negative (damping of every kind).
NONNEGATIVE = ("n_b", "n_x", "n_z", "m_hx", "m_dx", "m_hz", "m_dz", "eps1", "eps3", "nu0", "omega_lag",
               "s_gx", "s_gz") + DAMPER_LAW_COEFFICIENTS
#: Coefficients that must be strictly positive.
POSITIVE = ("eps2", "P_x", "P_z", "kappa")


def _is_concrete(x: Any) -> bool:
    return not isinstance(x, jax.core.Tracer)


def _as_float(x: Any) -> jax.Array:
    return jnp.asarray(x, dtype=jnp.result_type(float))


class RotorParams(eqx.Module):
    """Every coefficient of the model (docs/model.md), as one immutable pytree.

    Attributes (rates in Hz, see the module docstring):
        N: number of blades (static).
        blade_damper: ``viscous | hydraulic | dry_friction | combined | hydraulic_dry`` (static).
        geometry: ``linear | quadratic | exact`` blade-lag geometry (static; docs/model.md section 3).
        fuselage: ``roll`` (1-DOF) or ``roll_pitch`` (2-DOF) (static).
        nu0: lag frequency ratio (rotating lag frequency / Omega).
        eps1, eps2, eps3: inertia coupling parameters (docs/model.md section 1).
        P_x, P_z: fuselage roll and pitch natural frequencies [Hz].
        n_b, n_x, n_z: viscous damping coefficients of blade, roll, pitch [Hz].
        sigma, m_db, m0, d: blade-damper coefficients: hydraulic [1/rad], dry friction and
            knee moment [Hz^2], combined-damper slope [Hz].
        s_b: scale factor of a blade damper from test data (``tabulated``, ``elastomeric``):
            its moment is s_b times the table's (1: as measured).
        s_gx, s_gz: scale factors of a tabulated gear damper in roll and pitch.
        damper_table: the blade damper's table for ``tabulated`` (a ``ForceVelocityTable``) and
            ``elastomeric`` (an ``ElastomerTable``), None otherwise (static).
        gear_table: a ``ForceVelocityTable`` of the landing-gear damper (roll rate -> moment per
            unit roll inertia), in place of the hydraulic m_hx v|v| (m_hz with pitch), or None
            (static).
        m_hx, m_dx, m_hz, m_dz: landing-gear hydraulic [1/rad] and dry-friction [Hz^2]
            coefficients in roll (x) and pitch (z).
        kappa: lag scaling N S H / (2 J0); physical lag xi = xi~ / kappa [rad].
        omega_lag: non-rotating lag frequency of the blade on its lag spring [Hz] (0: no spring);
            the blade's lag stiffness per unit inertia is nu0^2 Omega^2 + omega_lag^2.

    The blade coefficients (``BLADE_COEFFICIENTS``: nu0, eps1, n_b, kappa, omega_lag and the
    damper law's sigma, m_db, m0, d) are per blade, shape (N,) (a leading batch shape in
    front); a single number sets every blade alike, a list of N numbers gives each blade its own
    (a degraded damper on one blade). The other coefficients are the rotor's, one number each.

    Build one with ``tang_dowell_1986(...)`` or ``RotorParams(...)``; change values with
    ``params.replace(...)``. Concrete values are validated on construction; traced values
    (inside jit / vmap) are not.
    """

    nu0: jax.Array
    eps1: jax.Array
    eps2: jax.Array
    eps3: jax.Array
    P_x: jax.Array
    P_z: jax.Array
    n_b: jax.Array
    n_x: jax.Array
    n_z: jax.Array
    m_hx: jax.Array
    m_dx: jax.Array
    m_hz: jax.Array
    m_dz: jax.Array
    kappa: jax.Array
    omega_lag: jax.Array
    sigma: jax.Array
    m_db: jax.Array
    m0: jax.Array
    d: jax.Array
    s_b: jax.Array
    s_gx: jax.Array
    s_gz: jax.Array
    N: int = eqx.field(static=True, default=3)
    blade_damper: str = eqx.field(static=True, default="hydraulic")
    geometry: str = eqx.field(static=True, default="linear")
    fuselage: str = eqx.field(static=True, default="roll")
    damper_table: Any = eqx.field(static=True, default=None)
    gear_table: Any = eqx.field(static=True, default=None)

    def __init__(
        self,
        *,
        nu0, eps1, eps2, P_x, n_b, n_x,
        eps3=0.0, P_z=1.0, n_z=0.0,
        m_hx=0.0, m_dx=0.0, m_hz=0.0, m_dz=0.0, kappa=1.0, omega_lag=0.0,
        sigma=0.0, m_db=0.0, m0=0.0, d=0.0, s_b=None, s_gx=None, s_gz=None,
        N: int = 3, blade_damper: str = "hydraulic", geometry: str = "linear",
        fuselage: str = "roll", damper_table=None, gear_table=None,
    ):
        _check_structure(N, blade_damper, geometry, fuselage, damper_table, gear_table)
        self.N = int(N)
        self.blade_damper = blade_damper
        self.geometry = geometry
        self.fuselage = fuselage
        self.damper_table = damper_table
        self.gear_table = gear_table
        # A table's scale factor is 1 (the table as measured) unless given; 0 where no table.
        if s_b is None:
            s_b = 1.0 if blade_damper in TABLE_DAMPERS else 0.0
        gear_default = 1.0 if gear_table is not None else 0.0
        s_gx = gear_default if s_gx is None else s_gx
        s_gz = gear_default if s_gz is None else s_gz
        scalars = dict(eps2=eps2, eps3=eps3, P_x=P_x, P_z=P_z, n_x=n_x, n_z=n_z, m_hx=m_hx, m_dx=m_dx,
                       m_hz=m_hz, m_dz=m_dz, s_gx=s_gx, s_gz=s_gz)
        for name, value in scalars.items():
            setattr(self, name, _as_float(value))
        blades = dict(nu0=nu0, eps1=eps1, n_b=n_b, kappa=kappa, omega_lag=omega_lag, sigma=sigma, m_db=m_db,
                      m0=m0, d=d, s_b=s_b)
        for name, value in blades.items():
            setattr(self, name, _per_blade(name, value, self.N))

    def __check_init__(self):
        validate(self)

    def replace(self, **values) -> "RotorParams":
        """A copy with some values changed (numbers or structure), validated like a new one."""
        unknown = sorted(set(values) - set(PARAMETER_NAMES) - set(STRUCTURE_FIELDS))
        if unknown:
            raise ValueError(f"{unknown[0]}: not a model parameter{_suggest(unknown[0])}")
        fields = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        n_new = values.get("N", self.N)
        if n_new != self.N:
            # Per-blade values can only follow a change of N when all blades are equal.
            for name in BLADE_COEFFICIENTS:
                if name not in values:
                    arr = np.asarray(fields[name]) if _is_concrete(fields[name]) else None
                    if arr is None or not np.all(arr == arr.reshape(-1)[0]):
                        raise ValueError(f"N: changing N to {n_new} needs new per-blade values of {name}")
                    fields[name] = arr.reshape(-1)[0]
        fields.update(values)
        return RotorParams(**fields)

    @property
    def pitch(self) -> bool:
        """True for the 2-DOF (roll + pitch) fuselage."""
        return self.fuselage == "roll_pitch"

    @property
    def identical_blades(self) -> bool:
        """Whether every blade coefficient is equal on all blades (concrete values only: a traced
        rotor raises TypeError -- its blades are known only when the values are)."""
        return blades_identical(self)

    def uses(self, name: str) -> bool:
        """Whether the blade damper law (or the fuselage model) reads coefficient ``name``."""
        if name in DAMPER_LAW_COEFFICIENTS:
            return name in DAMPER_COEFFICIENTS[self.blade_damper]
        if name == "s_gx":
            return self.gear_table is not None
        if name == "s_gz":
            return self.gear_table is not None and self.pitch
        if name in ("m_hx", "m_hz") and self.gear_table is not None:
            return False  # the gear table is the gear's damper law

        if name in ("eps3", "P_z", "n_z", "m_hz", "m_dz"):
            return self.pitch
        if name == "kappa":
            return True  # physical lag angles in degrees need it whatever the geometry
        if name == "omega_lag":
            return True  # the lag spring enters every analysis, linear and nonlinear
        return name in PARAMETER_NAMES


#: Every coefficient, in the order of the fields.
PARAMETER_NAMES = ("nu0", "eps1", "eps2", "eps3", "P_x", "P_z", "n_b", "n_x", "n_z", "m_hx", "m_dx", "m_hz", "m_dz",
                   "kappa", "omega_lag") + DAMPER_LAW_COEFFICIENTS + GEAR_TABLE_COEFFICIENTS
#: The static structure of a rotor (changing one recompiles).
STRUCTURE_FIELDS = ("N", "blade_damper", "geometry", "fuselage", "damper_table", "gear_table")


def blade_target(name: str) -> tuple[str, int | None]:
    """(parameter, blade) of a value's name: ``"n_b[0]"`` is blade 0's n_b -> ("n_b", 0); a plain
    name -> (name, None). The name itself is not checked."""
    if name.endswith("]") and "[" in name:
        base, _, index = name[:-1].partition("[")
        if index.isdigit():
            return base, int(index)
    return name, None


def with_values(params: RotorParams, values) -> RotorParams:
    """``params`` with named values set: ``{"P_x": 1.1}`` sets a rotor coefficient (a blade
    coefficient on every blade), ``{"n_b[0]": 0.0}`` one blade's coefficient, the others keeping
    theirs; a blade coefficient may also be given with a trailing blade axis (..., N). Values may be
    traced (inside jit / vmap), as ``replace``."""
    whole = {name: v for name, v in values.items() if blade_target(name)[1] is None}
    out = params.replace(**whole) if whole else params
    single = [(blade_target(name), v) for name, v in values.items() if blade_target(name)[1] is not None]
    if not single:
        return out
    changed = {}
    for (name, blade), v in single:
        if name not in BLADE_COEFFICIENTS:
            raise ValueError(f"{name}[{blade}]: {name} is not a blade coefficient (one value per blade: "
                             f"{', '.join(BLADE_COEFFICIENTS)})")
        if not 0 <= blade < params.N:
            raise ValueError(f"{name}[{blade}]: no such blade, the rotor has N={params.N} (blades 0 to {params.N - 1})")
        leaf = changed.get(name, getattr(out, name))
        v = _as_float(v)
        leaf = jnp.broadcast_to(leaf, jnp.broadcast_shapes(leaf.shape, v.shape + (params.N,)))
        changed[name] = leaf.at[..., blade].set(v)
    return out.replace(**changed)


def _suggest(name: str) -> str:
    import difflib

    close = difflib.get_close_matches(name, PARAMETER_NAMES, n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _check_structure(N, blade_damper, geometry, fuselage, damper_table=None, gear_table=None) -> None:
    if isinstance(N, bool) or not isinstance(N, (int, np.integer)) or N < 1:
        raise ValueError(f"N: must be a positive integer number of blades, got {N!r}")
    if blade_damper not in BLADE_DAMPERS:
        raise ValueError(f"blade_damper: unknown damper type {blade_damper!r}; expected one of {', '.join(BLADE_DAMPERS)}")
    if geometry not in GEOMETRIES:
        raise ValueError(f"geometry: unknown geometry {geometry!r}; expected one of {', '.join(GEOMETRIES)}")
    if fuselage not in FUSELAGES:
        raise ValueError(f"fuselage: unknown fuselage model {fuselage!r}; expected one of {', '.join(FUSELAGES)}")
    from .models.damper_tables import ElastomerTable, ForceVelocityTable

    needed = {"tabulated": ForceVelocityTable, "elastomeric": ElastomerTable}.get(blade_damper)
    if needed is None and damper_table is not None:
        raise ValueError(f"damper_table: blade_damper={blade_damper!r} takes no table (tabulated and elastomeric do)")
    if needed is not None and not isinstance(damper_table, needed):
        raise ValueError(f"damper_table: blade_damper={blade_damper!r} needs a {needed.__name__} "
                         f"(models.damper_tables), got {type(damper_table).__name__}")
    if gear_table is not None and not isinstance(gear_table, ForceVelocityTable):
        raise ValueError(f"gear_table: must be a ForceVelocityTable (models.damper_tables), got "
                         f"{type(gear_table).__name__}")


def first_blade(leaf):
    """Blade 0's value of a per-blade coefficient (..., N) -> (...): the blade that stands for
    all of them in the analyses of identical blades (multiblade, harmonic balance)."""
    return leaf[..., 0]


def blades_identical(params: RotorParams) -> bool:
    """Whether every blade coefficient of a concrete rotor (or every rotor of a concrete batch)
    is equal on all blades."""
    for name in BLADE_COEFFICIENTS:
        leaf = getattr(params, name)
        if not _is_concrete(leaf):
            raise TypeError(f"{name}: traced values; whether the blades are identical is known only for concrete ones")
        arr = np.asarray(leaf)
        if not np.all(arr == arr[..., :1]):
            return False
    return True


def _per_blade(name: str, value, N: int) -> jax.Array:
    arr = _as_float(value)
    if arr.ndim == 0:
        return jnp.full((N,), arr)
    if arr.shape[-1] != N:
        raise ValueError(f"{name}: per-blade values need {N} entries (one per blade), got shape {tuple(arr.shape)}")
    return arr


class Violation(NamedTuple):
    """A validity condition that some values break (``first_violation``).

    label: what the condition is about, a parameter name or a product such as ``eps1*eps2``.
    names: the parameters the condition reads. reason: the rule, with ``{got}`` where the
    offending values go. mask: True where the condition fails, shaped as the values it read
    broadcast together.
    """

    label: str
    names: tuple[str, ...]
    reason: str
    mask: np.ndarray


def mass_matrix_limit(N: int) -> tuple[float, str]:
    """The bound on eps1 eps2 (and eps1 eps3) below which the mass matrix is regular, and why
    it is smaller for N < 3 (appended to the error message)."""
    # The fuselage row's Schur complement is 1 - (2 eps1 eps2 / N) sum sin^2 psi_k: N/2 for
    # N >= 3, but 2 sin^2 psi up to 2 for N = 2 (and sin^2 psi for N = 1) in the rotating frame.
    if N >= 3:
        return 1.0, ""
    return 0.5, f" for N={N}, whose sum of sin^2 psi_k reaches 2 / N of its N >= 3 value"


def first_violation(values, *, N: int, blade_damper: str, fuselage: str, gear_table: bool = False) -> Violation | None:
    """The first validity condition that ``values`` break, or None when every value is valid.

    values: parameter name -> numpy array (any subset of ``PARAMETER_NAMES``). The conditions
    are elementwise, so the arrays may carry any leading shape -- one rotor, a batch, or a grid
    whose axes broadcast against each other (only the arrays of one condition are broadcast
    together). Checks, in this order: finite numbers, non-negative damping, positive frequencies
    and kappa, a regular mass matrix (eps1 eps2 < 1, and eps1 eps3 < 1 with pitch; 0.5 for
    N < 3), blade-damper coefficients that the damper law does not use left at zero, and sigma
    > 0 for the combined damper; a tabulated gear damper's scale factors s_gx, s_gz only with a
    gear table (``gear_table``), and no hydraulic m_hx, m_hz beside one.
    """
    values = {name: np.asarray(v) for name, v in values.items()}
    for name, arr in values.items():
        bad = ~np.isfinite(arr)
        if bad.any():
            return Violation(name, (name,), "must be a finite number, got {got}", bad)
    for name in NONNEGATIVE:
        if name in values and (bad := values[name] < 0).any():
            return Violation(name, (name,), "must be >= 0 (negative damping or coupling is not physical), got {got}", bad)
    for name in POSITIVE:
        if name in values and (bad := values[name] <= 0).any():
            return Violation(name, (name,), "must be > 0, got {got}", bad)
    limit, why = mass_matrix_limit(N)
    products = [("eps1", "eps2")] + ([("eps1", "eps3")] if fuselage == "roll_pitch" else [])
    for a, b in products:
        if a not in values or b not in values:
            continue
        e1 = values[a]
        if e1.ndim and e1.shape[-1] == N and N > 1 and not np.all(e1 == e1[..., :1]):
            # Dissimilar blades: the blades' share of the fuselage row peaks at
            # (eps / N) (sum eps1_k + |sum eps1_k exp(4 pi i k / N)|) over the azimuth
            # (docs/model.md section 2); equal blades give back eps1 eps / limit.
            phases = np.exp(4j * np.pi * np.arange(N) / N)
            share = (e1.sum(axis=-1) + np.abs((e1 * phases).sum(axis=-1))) / N
            other = values[b][..., 0] if values[b].ndim == e1.ndim else values[b]
            bad = np.asarray(share * other >= 1.0)
            bad = np.broadcast_to(bad[..., None], np.broadcast_shapes(bad.shape + (1,), e1.shape))
            if bad.any():
                return Violation(f"{a}*{b}", (a, b), "must be < 1 for the blades' average coupling, "
                                 f"(sum {a}_k + |sum {a}_k exp(4 pi i k / N)|) {b} / N (the mass matrix is singular "
                                 "otherwise), got {got}", bad)
            continue
        other = values[b][..., None] if values[b].ndim < e1.ndim else values[b]  # a rotor value beside blade ones
        if (bad := e1 * other >= limit).any():
            return Violation(f"{a}*{b}", (a, b), f"must be < {limit:g} (the mass matrix is singular otherwise{why}), "
                             "got {got}", bad)
    for name in DAMPER_LAW_COEFFICIENTS:
        if name in values and name not in DAMPER_COEFFICIENTS[blade_damper] and (bad := values[name] != 0).any():
            uses = ", ".join(DAMPER_COEFFICIENTS[blade_damper]) or "only n_b"
            return Violation(name, (name,), f"blade_damper={blade_damper!r} does not use {name} (got {{got}}); "
                             f"it uses {uses}", bad)
    for name in GEAR_TABLE_COEFFICIENTS:
        if not gear_table and name in values and (bad := values[name] != 0).any():
            return Violation(name, (name,), "scales a tabulated gear damper, and this rotor has no gear table "
                             "(got {got})", bad)
    for name in ("m_hx", "m_hz"):
        if gear_table and name in values and (bad := values[name] != 0).any():
            return Violation(name, (name,), "the gear table is the gear's damper law: no hydraulic "
                             f"{name} beside it (got {{got}}); scale the table with s_g{name[-1]}", bad)
    if blade_damper == "combined" and "sigma" in values and (bad := values["sigma"] <= 0).any():
        return Violation("sigma", ("sigma",), "the combined damper needs sigma > 0 (its knee is at sqrt(m0/sigma)), "
                         "got {got}", bad)
    return None


def offending_values(violation: Violation, values) -> tuple[tuple[int, ...], dict[str, float]]:
    """The first index where ``violation`` fails (in its mask's shape) and the value of each
    parameter it reads there."""
    mask = violation.mask
    index = np.unravel_index(int(np.argmax(mask)), mask.shape) if mask.ndim else ()
    def aligned(value):  # a rotor value (batch shape) beside a per-blade mask (batch + (N,))
        value = np.asarray(value)
        return value.reshape(value.shape + (1,) * (mask.ndim - value.ndim)) if 0 < value.ndim < mask.ndim else value

    at = {name: float(np.broadcast_to(aligned(values[name]), mask.shape)[index]) for name in violation.names}
    return tuple(int(i) for i in index), at


def violation_message(violation: Violation, at: dict[str, float]) -> str:
    """'label: reason' with the offending values: 'got 0.5' for one parameter, 'got eps1=0.9,
    eps2=1.5' for a product."""
    got = repr(at[violation.names[0]]) if len(at) == 1 else ", ".join(f"{n}={v!r}" for n, v in at.items())
    return f"{violation.label}: {violation.reason.format(got=got)}"


def validate(params: RotorParams) -> None:
    """Raise ``ValueError`` naming the parameter and value for any invalid concrete input.

    The conditions are those of ``first_violation``; traced values are skipped.
    """
    values = {}
    for name in PARAMETER_NAMES:
        leaf = getattr(params, name)
        if _is_concrete(leaf):
            values[name] = np.asarray(leaf)
    violation = first_violation(values, N=params.N, blade_damper=params.blade_damper, fuselage=params.fuselage,
                                gear_table=params.gear_table is not None)
    if violation is not None:
        raise ValueError(violation_message(violation, offending_values(violation, values)[1]))


def require_cyclic_rotor(params: RotorParams, analysis: str) -> None:
    """The multiblade and harmonic-balance analyses rest on sum sin^2 = N/2: they need N >= 3."""
    if params.N < 3:
        raise ValueError(f"N: {analysis} needs N >= 3 blades (multiblade coordinates), got N={params.N}")


def require_linear_geometry(params: RotorParams, analysis: str) -> None:
    if params.geometry != "linear":
        raise ValueError(f"geometry: {analysis} is derived for geometry='linear', got {params.geometry!r}")


def require_equal_blades(params: RotorParams, analysis: str) -> None:
    """Harmonic balance and multiblade analysis assume identical blades."""
    for name in BLADE_COEFFICIENTS:
        leaf = getattr(params, name)
        if _is_concrete(leaf):
            arr = np.asarray(leaf)
            if not np.all(arr == arr[..., :1]):
                raise ValueError(f"{name}: {analysis} assumes identical blades, got per-blade values {arr.tolist()}")


# --------------------------------------------------------------------------------------------
# The preset


#: Values of the preset that the paper does not give: name -> (value, why it was chosen).
TANG_DOWELL_1986_ASSUMED = {
    "nu0": (0.4213, "chosen so that the Coleman critical speed P_x/(1-nu0) is the paper's 1.78 Hz"),
    "kappa": (3.0, "chosen so that the sigma=0.4 limit cycle keeps the lag inside the +/-20 deg stop "
                   "while sigma=0 does not; used only for geometric nonlinearity and degrees"),
    "sigma": (0.4, "the paper's Fig. 4 value; per figure (Figs. 2-4 use 0-1)"),
    "eps3": (1.0, "2-DOF fuselage only: J_z = J_x (isotropic hub), not given in the paper"),
    "P_z": (1.03, "2-DOF fuselage only: equal to P_x (isotropic hub), not given in the paper"),
    "n_z": (0.0315, "2-DOF fuselage only: equal to n_x, not given in the paper"),
    "m_hz": (0.5, "2-DOF fuselage only: equal to m_hx, not given in the paper"),
}

#: Values the paper gives (its Fig. 2 caption and text).
TANG_DOWELL_1986_GIVEN = {
    "N": 3, "n_b": 0.03067, "n_x": 0.0315, "P_x": 1.03, "m_hx": 0.5, "m_dx": 0.0,
    "eps1": 0.244, "eps2": 1.0,
}

#: The rotor speed the paper studies most [Hz].
TANG_DOWELL_1986_OMEGA = 1.78


def tang_dowell_1986(**overrides) -> RotorParams:
    """The paper's model, with the assumed values of ``TANG_DOWELL_1986_ASSUMED``.

    Keyword overrides change any value or the structure (``blade_damper``, ``geometry``,
    ``fuselage``, ``N``). Blade-damper coefficients that the chosen damper does not use are
    zero unless given (and giving one is an error). With no override the blade damper is
    hydraulic with sigma = 0.4 (the paper's Fig. 4).
    """
    structure = {k: overrides.pop(k) for k in STRUCTURE_FIELDS if k in overrides}
    unknown = sorted(set(overrides) - set(PARAMETER_NAMES))
    if unknown:
        raise ValueError(f"{unknown[0]}: not a model parameter{_suggest(unknown[0])}")
    values: dict[str, Any] = {k: v for k, v in TANG_DOWELL_1986_GIVEN.items()}
    values.update({k: v for k, (v, _) in TANG_DOWELL_1986_ASSUMED.items()})
    values.update(structure)
    damper = values.get("blade_damper", "hydraulic")
    if damper in DAMPER_COEFFICIENTS:
        for name in DAMPER_LAW_COEFFICIENTS:
            if name not in DAMPER_COEFFICIENTS[damper]:
                values[name] = 0.0
    if values.get("gear_table") is not None:
        values["m_hx"] = values["m_hz"] = 0.0  # the table is the gear's damper law
    values.update(overrides)
    return RotorParams(**values)


def assumed_values_metadata() -> dict[str, str]:
    """The preset's assumed values as flat strings, for file metadata."""
    return {f"assumed_{k}": f"{v} ({why})" for k, (v, why) in TANG_DOWELL_1986_ASSUMED.items()}


# --------------------------------------------------------------------------------------------
# Units


TWO_PI = 2.0 * math.pi


def in_seconds(params: RotorParams) -> RotorParams:
    """Coefficients for time in seconds (docs/model.md section 1).

    Rates (P_x, P_z, n_b, n_x, n_z, d, omega_lag) x 2 pi; dry-friction coefficients and m0 (angular
    accelerations) x (2 pi)^2; hydraulic coefficients (sigma, m_hx, m_hz, per rad) unchanged.
    No validation (the input was validated; the values may be traced).
    """
    w, w2 = TWO_PI, TWO_PI**2
    scaled = dict(P_x=w, P_z=w, n_b=w, n_x=w, n_z=w, d=w, omega_lag=w, m_db=w2, m0=w2, m_dx=w2, m_dz=w2)
    names = tuple(scaled)
    return eqx.tree_at(lambda p: tuple(getattr(p, n) for n in names), params,
                       tuple(getattr(params, n) * scaled[n] for n in names))


def linearized(params: RotorParams) -> RotorParams:
    """The same rotor with every nonlinear damper removed and linear geometry.

    Only the viscous n_b, n_x, n_z remain (with the stiffnesses, the lag spring omega_lag among
    them, which is linear and stays): the linear system whose stability the multiblade and
    Floquet analyses compute. (Hydraulic laws have zero slope at rest, so this is also their
    linearisation about the trivial solution; dry friction has none and is dropped.) A damper
    from test data contributes its slope at rest: a force-velocity table's dM/dv(0) joins n_b
    (n_x, n_z for the gear) as 2 n = s dM/dv(0); an elastomeric damper's small-amplitude element
    adds its spring K'(A_1) to the lag stiffness (omega_lag^2) and its dashpot K''(A_1)/omega_m to
    n_b (docs/model.md section 14).
    """
    zero = jnp.zeros_like
    per_hz = 1.0 / TWO_PI  # a slope [1/s] of the seconds-unit tables in Hz
    n_b, omega_lag, n_x, n_z = params.n_b, params.omega_lag, params.n_x, params.n_z
    table = params.damper_table
    if params.blade_damper == "tabulated":
        n_b = n_b + 0.5 * params.s_b * table.slope_at_rest * per_hz
    elif params.blade_damper == "elastomeric":
        n_b = n_b + 0.5 * params.s_b * table.damping_at_rest * per_hz
        omega_lag = jnp.sqrt(omega_lag**2 + params.s_b * table.stiffness_at_rest * per_hz**2)
    if params.gear_table is not None:
        n_x = n_x + 0.5 * params.s_gx * params.gear_table.slope_at_rest * per_hz
        n_z = n_z + 0.5 * params.s_gz * params.gear_table.slope_at_rest * per_hz
    stripped = eqx.tree_at(
        lambda p: (p.sigma, p.m_db, p.m0, p.d, p.m_hx, p.m_dx, p.m_hz, p.m_dz, p.s_b, p.s_gx, p.s_gz,
                   p.n_b, p.omega_lag, p.n_x, p.n_z),
        params,
        (zero(params.sigma), zero(params.m_db), zero(params.m0), zero(params.d),
         zero(params.m_hx), zero(params.m_dx), zero(params.m_hz), zero(params.m_dz),
         zero(params.s_b), zero(params.s_gx), zero(params.s_gz), n_b, omega_lag, n_x, n_z),
    )
    return _restructure(stripped, blade_damper="viscous", geometry="linear", damper_table=None, gear_table=None)


def linear_system(params):
    """The rotor whose coefficients the linear (multiblade) equations read: ``linearized(params)``
    where a damper law from test data adds its slopes at rest, ``params`` itself otherwise (its
    viscous coefficients are already the linear system's; any object with the coefficients, a
    duck-typed rotor of numpy arrays among them, passes through)."""
    if getattr(params, "damper_table", None) is None and getattr(params, "gear_table", None) is None:
        return params
    return linearized(params)


def _restructure(params: RotorParams, **structure) -> RotorParams:
    """Change static fields without re-validating traced leaves."""
    new = object.__new__(RotorParams)
    for f in dataclasses.fields(params):
        object.__setattr__(new, f.name, structure.get(f.name, getattr(params, f.name)))
    return new
