"""Aircraft data in SI units, in and out: the mapping to and from the model's scaled coefficients.

A ground-resonance engineer starts from the blade's mass properties, the lag damper's law and
the landing gear's stiffness and damping in SI units; the model (docs/model.md sections 1-2)
takes the paper's scaled coefficients with every rate in Hz. ``from_physical`` maps the first to
a ``RotorParams``; ``to_physical`` maps back, given what the scaled model cannot know (the blade
inertia, the hub height or the hub-translation form, the blade mass). The derivation, the table
of every line and the checks are in docs/model.md section 11.

The physical data are flat keys (``PHYSICAL_KEYS``, each with its unit), so that a YAML
``model.physical`` section and a Python call look alike; every key of the blade
(``PER_BLADE_KEYS``) may be a list of N values, one per blade (a rotor with dissimilar blades)::

    from_physical(N=4, blade_mass_moment=289.1, blade_inertia=1084.7, blade_mass=94.9,
                  hinge_offset=0.3048, lag_damper=4067.5,
                  hub_mass_x=8026.6, hub_stiffness_x=1240481.8, hub_damping_x=51078.7,
                  hub_mass_y=3283.6, hub_stiffness_y=1240481.8, hub_damping_y=25539.3)

The fuselage comes in one of two forms:

- **rotation** about axes at ``hub_height`` H below the hub (the paper's Fig. 1a): ``roll_*``
  and, for the 2-DOF fuselage, ``pitch_*``;
- **hub translation** (Coleman & Feingold, most published cases): ``hub_*_x`` and, for two
  directions, ``hub_*_y``; the model's roll is then x / (1 m) and its pitch y / (1 m).

x is the direction in which the model's roll moves the hub, y the pitch one; a blade lag
(positive in the model's sense) is driven by S_b (a_x sin psi - a_y cos psi) in both forms.

``model_values`` is the arithmetic alone (plain jnp on arrays, so it can be vmapped);
``from_physical`` checks the data first and raises ``PhysicalError`` (a ``ValueError``) naming
the key and the value.
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import jax.numpy as jnp
import numpy as np

from .parameters import BLADE_DAMPERS, GEOMETRIES, RotorParams, mass_matrix_limit

TWO_PI = 2.0 * math.pi

#: Every physical key: unit and meaning.
PHYSICAL_KEYS: dict[str, tuple[str, str]] = {
    "N": ("1", "number of blades"),
    "blade_mass_moment": ("kg m", "S_b, the blade's first mass moment about the lag hinge"),
    "blade_inertia": ("kg m^2", "I_b, the blade's moment of inertia about the lag hinge"),
    "blade_mass": ("kg", "m_b, the blade's mass (moves with the hub; 0 when the fuselage values include the blades)"),
    "hinge_offset": ("m", "e, the lag hinge's distance from the shaft (centrifugal lag stiffness e S_b Omega^2)"),
    "lag_spring": ("N m/rad", "K_lag, the lag spring at the hinge"),
    "lag_damper": ("N m s/rad", "C, the lag damper's linear coefficient"),
    "lag_damper_hydraulic": ("N m s^2/rad^2", "C_h, the lag damper's quadratic (hydraulic) coefficient"),
    "lag_damper_friction": ("N m", "F, the lag damper's dry-friction moment"),
    "lag_damper_knee": ("N m", "the combined damper's knee moment (knee rate sqrt(knee / hydraulic))"),
    "lag_damper_slope": ("N m s/rad", "the combined damper's slope beyond the knee"),
    "hub_height": ("m", "H, the hub's height above the fuselage's roll (and pitch) axes"),
    "roll_inertia": ("kg m^2", "the fuselage's roll inertia about its roll axis, the blades' mass excluded"),
    "roll_stiffness": ("N m/rad", "the landing gear's roll stiffness"),
    "roll_damping": ("N m s/rad", "the landing gear's linear roll damping"),
    "roll_hydraulic": ("N m s^2/rad^2", "the landing gear's quadratic roll damping"),
    "roll_friction": ("N m", "the landing gear's dry-friction roll moment"),
    "pitch_inertia": ("kg m^2", "the fuselage's pitch inertia about its pitch axis, the blades' mass excluded"),
    "pitch_stiffness": ("N m/rad", "the landing gear's pitch stiffness"),
    "pitch_damping": ("N m s/rad", "the landing gear's linear pitch damping"),
    "pitch_hydraulic": ("N m s^2/rad^2", "the landing gear's quadratic pitch damping"),
    "pitch_friction": ("N m", "the landing gear's dry-friction pitch moment"),
    "hub_mass_x": ("kg", "the hub's effective mass in x (the roll direction), the blades excluded"),
    "hub_stiffness_x": ("N/m", "the hub's support stiffness in x"),
    "hub_damping_x": ("N s/m", "the hub's linear damping in x"),
    "hub_hydraulic_x": ("N s^2/m^2", "the hub's quadratic damping in x"),
    "hub_friction_x": ("N", "the hub's dry-friction force in x"),
    "hub_mass_y": ("kg", "the hub's effective mass in y (the pitch direction), the blades excluded"),
    "hub_stiffness_y": ("N/m", "the hub's support stiffness in y"),
    "hub_damping_y": ("N s/m", "the hub's linear damping in y"),
    "hub_hydraulic_y": ("N s^2/m^2", "the hub's quadratic damping in y"),
    "hub_friction_y": ("N", "the hub's dry-friction force in y"),
}

BLADE_KEYS = ("N", "blade_mass_moment", "blade_inertia", "blade_mass", "hinge_offset", "lag_spring", "lag_damper")
#: The lag damper's law beyond its linear coefficient (which of them a law reads: ``DAMPER_KEYS``).
DAMPER_LAW_KEYS = ("lag_damper_hydraulic", "lag_damper_friction", "lag_damper_knee", "lag_damper_slope")
#: Keys of each blade: one number (every blade alike) or a list of N numbers, one per blade (the
#: model holds every blade coefficient per blade; blades that differ are analysed by Floquet).
PER_BLADE_KEYS = BLADE_KEYS[1:] + DAMPER_LAW_KEYS
ROTATION_KEYS = ("hub_height",) + tuple(f"{axis}_{what}" for axis in ("roll", "pitch")
                                        for what in ("inertia", "stiffness", "damping", "hydraulic", "friction"))
TRANSLATION_KEYS = tuple(f"hub_{what}_{axis}" for axis in ("x", "y")
                         for what in ("mass", "stiffness", "damping", "hydraulic", "friction"))

#: The model parameter(s) each physical key moves (with the other keys held).
MODEL_TARGETS: dict[str, tuple[str, ...]] = {
    "N": ("N",),
    "blade_mass_moment": ("nu0", "eps1", "kappa", "sigma", "m_db", "m0"),
    "blade_inertia": ("nu0", "eps1", "omega_lag", "n_b", "sigma", "m_db", "m0", "d"),
    "blade_mass": ("P_x", "n_x", "m_hx", "m_dx", "eps1", "eps2", "eps3", "kappa", "P_z", "n_z", "m_hz", "m_dz",
                   "sigma", "m_db", "m0"),
    "hinge_offset": ("nu0",),
    "lag_spring": ("omega_lag",),
    "lag_damper": ("n_b",),
    "lag_damper_hydraulic": ("sigma",),
    "lag_damper_friction": ("m_db",),
    "lag_damper_knee": ("m0",),
    "lag_damper_slope": ("d",),
    "hub_height": ("P_x", "n_x", "m_hx", "m_dx", "eps1", "eps2", "eps3", "kappa", "P_z", "n_z", "m_hz", "m_dz",
                   "sigma", "m_db", "m0"),
    "roll_inertia": ("P_x", "n_x", "m_hx", "m_dx", "eps1", "eps2", "eps3", "kappa", "sigma", "m_db", "m0"),
    "pitch_inertia": ("P_z", "n_z", "m_hz", "m_dz", "eps1", "eps2", "eps3", "kappa", "sigma", "m_db", "m0"),
    "hub_mass_x": ("P_x", "n_x", "m_hx", "m_dx", "eps1", "eps2", "eps3", "kappa", "sigma", "m_db", "m0"),
    "hub_mass_y": ("P_z", "n_z", "m_hz", "m_dz", "eps1", "eps2", "eps3", "kappa", "sigma", "m_db", "m0"),
}
for _axis, _model in (("roll", "x"), ("pitch", "z")):
    for _what, _param in (("stiffness", "P"), ("damping", "n"), ("hydraulic", "m_h"), ("friction", "m_d")):
        MODEL_TARGETS[f"{_axis}_{_what}"] = (f"{_param}_{_model}",)
for _axis, _model in (("x", "x"), ("y", "z")):
    for _what, _param in (("stiffness", "P"), ("damping", "n"), ("hydraulic", "m_h"), ("friction", "m_d")):
        MODEL_TARGETS[f"hub_{_what}_{_axis}"] = (f"{_param}_{_model}",)
assert set(MODEL_TARGETS) == set(PHYSICAL_KEYS)

#: The damper laws and the damper keys each reads (the linear lag_damper is always read).
DAMPER_KEYS = {
    "viscous": (),
    "hydraulic": ("lag_damper_hydraulic",),
    "dry_friction": ("lag_damper_friction",),
    "hydraulic_dry": ("lag_damper_hydraulic", "lag_damper_friction"),
    "combined": ("lag_damper_hydraulic", "lag_damper_knee", "lag_damper_slope"),
    # Laws from test data: the table (``blade_table_to_model``) beside the linear lag_damper.
    "tabulated": (),
    "elastomeric": (),
}


class PhysicalError(ValueError):
    """Inconsistent physical data. ``key`` is the offending physical key; ``str(err)`` is
    'key: message'."""

    def __init__(self, key: str, message: str):
        self.key = key
        super().__init__(f"{key}: {message}")


# --------------------------------------------------------------------------------------------
# Structure: which form, which damper law


def fuselage_form(physical: Mapping[str, Any]) -> str:
    """'rotation' (roll_* / pitch_* with hub_height) or 'translation' (hub_*_x / hub_*_y)."""
    rotation = [k for k in ROTATION_KEYS if k in physical]
    translation = [k for k in TRANSLATION_KEYS if k in physical]
    if rotation and translation:
        raise PhysicalError(translation[0], f"the hub-translation form (hub_*_x, hub_*_y) cannot be mixed with the "
                            f"fuselage-rotation form (hub_height, roll_*, pitch_*; {rotation[0]} given): give one")
    if not rotation and not translation:
        raise PhysicalError("roll_inertia", "missing: give the fuselage as a rotation (hub_height, roll_inertia, "
                            "roll_stiffness, ...) or as a hub translation (hub_mass_x, hub_stiffness_x, ...)")
    return "rotation" if rotation else "translation"


def has_pitch(physical: Mapping[str, Any]) -> bool:
    """Whether the data have a second fuselage direction (pitch_* or hub_*_y): fuselage roll_pitch."""
    return any(k.startswith("pitch_") or (k.startswith("hub_") and k.endswith("_y")) for k in physical)


def infer_blade_damper(physical: Mapping[str, Any]) -> str:
    """The blade-damper law the damper keys given imply: none viscous, hydraulic hydraulic,
    friction dry_friction, hydraulic and friction hydraulic_dry, knee or slope combined."""
    given = {k for k in DAMPER_LAW_KEYS if k in physical}
    if given & {"lag_damper_knee", "lag_damper_slope"}:
        return "combined"
    if given == {"lag_damper_hydraulic", "lag_damper_friction"}:
        return "hydraulic_dry"
    if given == {"lag_damper_hydraulic"}:
        return "hydraulic"
    if given == {"lag_damper_friction"}:
        return "dry_friction"
    return "viscous"


# --------------------------------------------------------------------------------------------
# The arithmetic


def model_values(physical: Mapping[str, Any], *, N: int, form: str, pitch: bool) -> dict[str, Any]:
    """The model's coefficients from physical data (plain arithmetic: jnp arrays, vmappable).

    physical: every key of the form (defaults filled: 0 for the damping, spring and damper
    keys). A key of each blade (``PER_BLADE_KEYS``) is a 0-d value (every blade alike) or has a
    trailing blade axis of length N (blade k's value at [..., k]; length 1 broadcasts), behind
    the leading batch shape of the rotor keys; a rotor key has the batch shape alone. form:
    'rotation' or 'translation'; pitch: a second fuselage direction. Returns the values of
    ``RotorParams`` (rates in Hz, the blade-damper coefficients the scaled tilde ones,
    docs/model.md section 11): the blade coefficients (``parameters.BLADE_COEFFICIENTS``) with a
    trailing blade axis of N, the rotor's without; no checks.

    Blade k (first mass moment S_k, inertia I_k, mass m_k, hinge offset e_k, lag spring K_k,
    damper C_k) against the common fuselage: J_x = roll_inertia + H^2 sum_k m_k (hub_mass_x +
    sum_k m_k with H = 1 m in the translation form), J_0 = (J_x + J_z) / 2 with pitch, J_x
    without; kappa_k = N S_k H / (2 J_0) scales blade k's lag so that its coupling into the
    fuselage rows is the common (2 eps2 / N) xi~_k'' (eps2 = J_0 / J_x), and then
    eps1_k = N S_k^2 H^2 / (2 J_0 I_k), nu0_k = sqrt(e_k S_k / I_k).
    """
    p = {k: jnp.asarray(v, dtype=jnp.float64) for k, v in physical.items()}
    # Every value to the same rank (batch + the blade axis for a blade's; the rotor's without),
    # so that they broadcast without rank promotion.
    lead = max([p[k].ndim - 1 for k in p if k in PER_BLADE_KEYS] + [p[k].ndim for k in p if k not in PER_BLADE_KEYS])
    for k, v in p.items():
        rank = lead + 1 if k in PER_BLADE_KEYS else lead
        p[k] = v if k in PER_BLADE_KEYS and v.ndim == 0 else jnp.reshape(v, (1,) * (rank - v.ndim) + v.shape)

    def blade(name):  # (..., N) or (..., 1): a 0-d value is every blade's
        value = p[name]
        return jnp.reshape(value, (1,) * (lead + 1)) if value.ndim == 0 else value

    def blade_sum(value):  # sum over the blades of a (..., N) or (..., 1) value
        return N * value[..., 0] if value.shape[-1] == 1 else jnp.sum(value, axis=-1)

    S, I, e = blade("blade_mass_moment"), blade("blade_inertia"), blade("hinge_offset")
    m_total = blade_sum(blade("blade_mass"))  # the blades' mass, moving with the hub
    if form == "rotation":
        H = p["hub_height"]
        J_x = p["roll_inertia"] + m_total * H**2
        K_x, C_x, Ch_x, F_x = (p[f"roll_{w}"] for w in ("stiffness", "damping", "hydraulic", "friction"))
        if pitch:
            J_z = p["pitch_inertia"] + m_total * H**2
            K_z, C_z, Ch_z, F_z = (p[f"pitch_{w}"] for w in ("stiffness", "damping", "hydraulic", "friction"))
    else:
        # The hub's translation x in metres is a rotation x / (1 m) about an axis 1 m below it.
        H = jnp.ones_like(m_total)
        J_x = p["hub_mass_x"] + m_total
        K_x, C_x, Ch_x, F_x = (p[f"hub_{w}_x"] for w in ("stiffness", "damping", "hydraulic", "friction"))
        if pitch:
            J_z = p["hub_mass_y"] + m_total
            K_z, C_z, Ch_z, F_z = (p[f"hub_{w}_y"] for w in ("stiffness", "damping", "hydraulic", "friction"))
    J_0 = 0.5 * (J_x + J_z) if pitch else J_x
    H_b, J_0b = H[..., None], J_0[..., None]  # the rotor's values beside the blades'
    kappa = N * S * H_b / (2.0 * J_0b)
    blades = dict(
        nu0=jnp.sqrt(e * S / I),
        omega_lag=jnp.sqrt(blade("lag_spring") / I) / TWO_PI,
        n_b=blade("lag_damper") / (2.0 * I) / TWO_PI,
        kappa=kappa,
        eps1=N * S**2 * H_b**2 / (2.0 * J_0b * I),
        # The blade damper per unit blade inertia, then written for the scaled lag rate kappa xi'.
        sigma=blade("lag_damper_hydraulic") * (1.0 / (I * kappa)),
        m_db=blade("lag_damper_friction") * (kappa / I / TWO_PI**2),
        m0=blade("lag_damper_knee") * (kappa / I / TWO_PI**2),
        d=blade("lag_damper_slope") * (1.0 / I / TWO_PI),
    )
    out = {name: jnp.broadcast_to(v, v.shape[:-1] + (N,)) for name, v in blades.items()}
    out.update(
        eps2=J_0 / J_x,
        P_x=jnp.sqrt(K_x / J_x) / TWO_PI,
        n_x=C_x / (2.0 * J_x) / TWO_PI,
        m_hx=Ch_x / J_x,
        m_dx=F_x / J_x / TWO_PI**2,
    )
    if pitch:
        out.update(eps3=J_0 / J_z, P_z=jnp.sqrt(K_z / J_z) / TWO_PI, n_z=C_z / (2.0 * J_z) / TWO_PI,
                   m_hz=Ch_z / J_z, m_dz=F_z / J_z / TWO_PI**2)
    return out


# --------------------------------------------------------------------------------------------
# Checks, then the mapping


def _positive_blade_count(value) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        if isinstance(value, float) and value.is_integer() and value >= 1:
            return int(value)
        raise PhysicalError("N", f"must be a positive integer number of blades, got {value!r}")
    return int(value)


def _number(key: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not math.isfinite(float(value)):
        raise PhysicalError(key, f"must be a finite number [{PHYSICAL_KEYS[key][0]}], got {value!r}")
    return float(value)


def _values(key: str, value, N: int):
    """A float, or for ``PER_BLADE_KEYS`` possibly a list of N floats: as a numpy array (the
    lag-damper law's keys always, the others when the blades' values differ; equal values of
    those are one float, so that a rotor of identical blades is the one it is today)."""
    if hasattr(value, "tolist") and not isinstance(value, (int, float)):
        value = np.asarray(value).tolist()
    if isinstance(value, (list, tuple)):
        if len(value) != N:
            raise PhysicalError(key, f"a per-blade list needs N={N} entries (one per blade), got {len(value)}")
        numbers = [_checked_entry(key, i, v) for i, v in enumerate(value)]
        if key in DAMPER_LAW_KEYS or any(v != numbers[0] for v in numbers):
            return np.asarray(numbers, dtype=float)
        return numbers[0]
    return _number(key, value)


def _checked_entry(key: str, i: int, v) -> float:
    try:
        return _number(key, v)
    except PhysicalError as err:
        raise PhysicalError(f"{key}[{i}]", str(err).partition(": ")[2]) from None


_REQUIRED = {
    "blade": ("blade_mass_moment", "blade_inertia", "blade_mass", "hinge_offset"),
    "rotation": ("hub_height", "roll_inertia", "roll_stiffness"),
    "rotation_pitch": ("pitch_inertia", "pitch_stiffness"),
    "translation": ("hub_mass_x", "hub_stiffness_x"),
    "translation_pitch": ("hub_mass_y", "hub_stiffness_y"),
}
#: Keys that must be > 0 (the others >= 0).
_POSITIVE = ("blade_mass_moment", "blade_inertia", "hub_height", "roll_inertia", "roll_stiffness", "pitch_inertia",
             "pitch_stiffness", "hub_mass_x", "hub_stiffness_x", "hub_mass_y", "hub_stiffness_y")


def check_physical(physical: Mapping[str, Any], *, blade_damper: str | None = None,
                   gear_table: bool = False) -> dict[str, Any]:
    """Check physical data before any work. Returns a dict: 'values' (every key of the form but
    N, the defaults 0 filled in, per-blade lists as numpy arrays -- the damper law's always, the
    other blade keys' where the blades differ, equal ones as one number), 'N', 'form' ('rotation' | 'translation'), 'pitch' (bool) and 'blade_damper' (the
    law given, or the one the damper keys imply).

    Raises ``PhysicalError`` naming the key and the value: an unknown key (with a suggestion),
    a missing one, non-finite, negative or (where it must be positive) zero values, both fuselage
    forms, the x / y or roll / pitch directions mixed across forms, a list where one number is
    needed or of other than N values, a damper key the chosen law does not use, a blade that
    breaks the Cauchy-Schwarz bound I_b >= S_b^2 / m_b, and a singular mass matrix (the exact
    condition for dissimilar blades). An entry of a per-blade list is named ``key[k]``.
    gear_table: whether a table is the landing gear's damper law (then no quadratic roll_hydraulic,
    pitch_hydraulic, hub_hydraulic_x, hub_hydraulic_y beside it).
    """
    import difflib

    physical = dict(physical)
    for key in physical:
        if key not in PHYSICAL_KEYS:
            close = difflib.get_close_matches(str(key), list(PHYSICAL_KEYS), n=1, cutoff=0.6)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise PhysicalError(str(key), f"not a physical key{hint}; expected one of {', '.join(PHYSICAL_KEYS)}")
    if "N" not in physical:
        raise PhysicalError("N", "missing: the number of blades")
    N = _positive_blade_count(physical["N"])
    form = fuselage_form(physical)
    pitch = has_pitch(physical)
    required = _REQUIRED["blade"] + _REQUIRED[form] + (_REQUIRED[f"{form}_pitch"] if pitch else ())
    for key in required:
        if key not in physical:
            raise PhysicalError(key, f"missing ({PHYSICAL_KEYS[key][1]} [{PHYSICAL_KEYS[key][0]}])")
    if form == "translation" and pitch and "hub_mass_x" not in physical:
        raise PhysicalError("hub_mass_x", "missing: the y direction needs the x one (the model's roll)")
    inferred = infer_blade_damper(physical)
    if blade_damper is None:
        blade_damper = inferred
    elif blade_damper not in BLADE_DAMPERS:
        raise PhysicalError("blade_damper", f"unknown damper law {blade_damper!r}; expected one of "
                            f"{', '.join(BLADE_DAMPERS)}")
    for key in DAMPER_LAW_KEYS:
        if key in physical and key not in DAMPER_KEYS[blade_damper]:
            uses = ", ".join(DAMPER_KEYS[blade_damper]) or "only lag_damper"
            raise PhysicalError(key, f"blade_damper {blade_damper!r} does not use {key} (got {physical[key]!r}); "
                                f"it uses {uses}")
    if gear_table:
        for key in ("roll_hydraulic", "pitch_hydraulic", "hub_hydraulic_x", "hub_hydraulic_y"):
            if key in physical:
                raise PhysicalError(key, f"the gear table is the landing gear's damper law: no quadratic {key} "
                                    f"beside it (got {physical[key]!r}); put it into the table")
    if blade_damper == "combined" and "lag_damper_hydraulic" not in physical:
        raise PhysicalError("lag_damper_hydraulic", "missing: the combined damper needs its hydraulic coefficient "
                            "(the knee rate is sqrt(knee / hydraulic))")
    values: dict[str, Any] = {}
    for key, raw in physical.items():
        if key == "N":
            continue
        if isinstance(raw, (list, tuple, np.ndarray)) and key not in PER_BLADE_KEYS:
            raise PhysicalError(key, f"must be one number [{PHYSICAL_KEYS[key][0]}], got a list {list(raw)!r}")
        value = _values(key, raw, N)
        arr = np.asarray(value)
        positive = key in _POSITIVE
        bad = (arr <= 0) if positive else (arr < 0)
        if bad.any():
            shown = float(arr[np.argmax(bad)]) if arr.ndim else float(arr)
            where = f"{key}[{int(np.argmax(bad))}]" if arr.ndim else key
            rule = "must be > 0" if positive else "must be >= 0 (negative damping, stiffness or mass is not physical)"
            raise PhysicalError(where, f"{rule} [{PHYSICAL_KEYS[key][0]}], got {shown!r}")
        values[key] = value
    if blade_damper == "combined" and np.any(np.asarray(values["lag_damper_hydraulic"]) <= 0):
        raise PhysicalError("lag_damper_hydraulic", f"the combined damper needs a hydraulic coefficient > 0 (its "
                            f"knee rate is sqrt(knee / hydraulic)), got {physical['lag_damper_hydraulic']!r}")
    _check_blade_inertias(values, N)
    for key in ("lag_spring", "lag_damper", "lag_damper_hydraulic", "lag_damper_friction", "lag_damper_knee",
                "lag_damper_slope"):
        values.setdefault(key, 0.0)
    axes = (("roll", "pitch") if pitch else ("roll",)) if form == "rotation" else (("x", "y") if pitch else ("x",))
    for axis in axes:
        for what in ("damping", "hydraulic", "friction"):
            values.setdefault(f"{axis}_{what}" if form == "rotation" else f"hub_{what}_{axis}", 0.0)
    _check_mass_matrix(values, N, form, pitch)
    return dict(values=values, N=N, form=form, pitch=pitch, blade_damper=blade_damper)


def _per_blade_values(values: dict, keys, N: int) -> tuple[bool, list[np.ndarray]]:
    """Whether any of ``keys`` differs per blade, and each as an array of N (one per blade)."""
    arrays = [np.asarray(values[key], dtype=float) for key in keys]
    return any(a.ndim for a in arrays), [np.broadcast_to(a, (N,)) for a in arrays]


def _shown(value):
    """A checked value as the user gave it: a number, or a per-blade list."""
    return np.asarray(value).tolist() if np.ndim(value) else value


def _check_blade_inertias(values: dict, N: int) -> None:
    """Each blade's I_k >= S_k^2 / m_k where m_k > 0 (Cauchy-Schwarz, docs/model.md section 11):
    named ``blade_inertia[k]`` when the blades differ."""
    per_blade, (S, I, m_b) = _per_blade_values(values, ("blade_mass_moment", "blade_inertia", "blade_mass"), N)
    with np.errstate(divide="ignore"):
        bound = np.where(m_b > 0, S**2 / np.where(m_b > 0, m_b, 1.0), 0.0)
    bad = I < bound
    if bad.any():
        k = int(np.argmax(bad))
        key, blade = (f"blade_inertia[{k}]", f" of blade {k}") if per_blade else ("blade_inertia", "")
        raise PhysicalError(key, f"must be >= blade_mass_moment^2 / blade_mass = {float(bound[k])!r} kg m^2{blade} "
                            f"(the Cauchy-Schwarz bound of a real blade: S_b^2 <= m_b I_b), got {float(I[k])!r} "
                            f"(blade_mass_moment={float(S[k])!r}, blade_mass={float(m_b[k])!r})")


def _check_mass_matrix(values: dict, N: int, form: str, pitch: bool) -> None:
    """A regular mass matrix (``parameters.first_violation`` on the model's eps1_k, eps2, eps3:
    eps1 eps2 below ``parameters.mass_matrix_limit`` for identical blades, the exact condition
    on the blades' azimuth-dependent share for dissimilar ones), named in physical keys:
    N S_b^2 H^2 / (2 I_b J_x) is the rotor's lag-coupled inertia over the roll inertia."""
    from .parameters import first_violation

    model = model_values(values, N=N, form=form, pitch=pitch)
    names = ("eps1", "eps2") + (("eps3",) if pitch else ())
    violation = first_violation({n: np.asarray(model[n]) for n in names}, N=N, blade_damper="viscous",
                                fuselage="roll_pitch" if pitch else "roll")
    if violation is None:
        return
    eps, inertia_key, axis = (("eps2", "roll_inertia" if form == "rotation" else "hub_mass_x", "x")
                              if violation.label == "eps1*eps2" else
                              ("eps3", "pitch_inertia" if form == "rotation" else "hub_mass_y", "z"))
    limit, why = mass_matrix_limit(N)
    eps1, other = np.asarray(model["eps1"]), float(np.asarray(model[eps]))
    H = values.get("hub_height", 1.0)
    J = values[inertia_key] + float(np.sum(np.broadcast_to(values["blade_mass"], (N,)))) * (
        H**2 if form == "rotation" else 1.0)
    if np.all(eps1 == eps1[0]):
        text = (f"the rotor's lag-coupled inertia N S_b^2 H^2 / (2 I_b J_{axis}) = {float(eps1[0] * other)!r} must "
                f"be < {limit:g} (eps1*{eps}: the mass matrix is singular otherwise{why})")
    else:
        # The blades' share of the fuselage row, (2 / N) sum_k eps1_k eps sin^2 psi_k, at its
        # azimuth peak (parameters.first_violation; docs/model.md section 2).
        share = (eps1.sum() + abs((eps1 * np.exp(4j * np.pi * np.arange(N) / N)).sum())) / N * other
        text = (f"the blades' lag-coupled inertia at its peak over the azimuth, max over psi of "
                f"sum_k S_k^2 H^2 sin^2 psi_k / (I_k J_{axis}) = {float(share)!r} must be < 1 (eps1_k*{eps}: the "
                "mass matrix is singular otherwise)")
    height = f", hub_height={H!r}" if form == "rotation" else ""
    raise PhysicalError(inertia_key, f"{text}; got {inertia_key}={values[inertia_key]!r} (J_{axis} = {J!r} with the "
                        f"blades), blade_mass_moment={_shown(values['blade_mass_moment'])!r}, "
                        f"blade_inertia={_shown(values['blade_inertia'])!r}, "
                        f"blade_mass={_shown(values['blade_mass'])!r}{height}")


def from_physical(physical: Mapping[str, Any] | None = None, /, *, blade_damper: str | None = None,
                  geometry: str = "linear", damper_table=None, gear_table=None, **keys) -> RotorParams:
    """The model (``RotorParams``) of a rotor given in SI units (docs/model.md section 11).

    physical: a mapping of ``PHYSICAL_KEYS`` (or give them as keyword arguments, or both).
    blade_damper: the blade-damper law; None infers it from the damper keys given (none:
    viscous; lag_damper_hydraulic: hydraulic; lag_damper_friction: dry_friction; both:
    hydraulic_dry; lag_damper_knee / lag_damper_slope: combined); given, every damper key must be
    one the law uses. geometry: linear | quadratic | exact (docs/model.md section 3). The
    fuselage is roll_pitch when pitch_* or hub_*_y keys are given, roll otherwise.
    damper_table: for blade_damper tabulated / elastomeric, the damper's table in SI units
    (``blade_table_to_model``); gear_table: the landing gear's damper table in SI units
    (``gear_table_to_model``), in place of the quadratic roll_hydraulic / hub_hydraulic_x.

    Raises ``PhysicalError`` (a ValueError) naming the key and the value (``check_physical``).
    """
    data = dict(physical or {})
    for key, value in keys.items():
        if key in data:
            raise PhysicalError(key, "given twice (in the mapping and as a keyword)")
        data[key] = value
    if geometry not in GEOMETRIES:
        raise PhysicalError("geometry", f"unknown geometry {geometry!r}; expected one of {', '.join(GEOMETRIES)}")
    checked = check_physical(data, blade_damper=blade_damper, gear_table=gear_table is not None)
    return params_from_checked(checked, geometry, damper_table=damper_table, gear_table=gear_table)


def params_from_checked(checked: dict, geometry: str = "linear", *, damper_table=None,
                        gear_table=None) -> RotorParams:
    """The RotorParams of data checked by ``check_physical`` (the blade-damper coefficients its
    law does not read set to 0). damper_table, gear_table: tables in SI units
    (``blade_table_to_model``, ``gear_table_to_model``), converted here."""
    N, damper, pitch = checked["N"], checked["blade_damper"], checked["pitch"]
    model = model_values(checked["values"], N=N, form=checked["form"], pitch=pitch)
    unused = {"viscous": ("sigma", "m_db", "m0", "d"), "hydraulic": ("m_db", "m0", "d"),
              "dry_friction": ("sigma", "m0", "d"), "hydraulic_dry": ("m0", "d"), "combined": ("m_db",),
              "tabulated": ("sigma", "m_db", "m0", "d"), "elastomeric": ("sigma", "m_db", "m0", "d")}[damper]
    for name in unused:
        model[name] = 0.0
    tables = {}
    if damper_table is not None:
        tables["damper_table"] = blade_table_to_model(damper_table, checked)
    if gear_table is not None:
        tables["gear_table"], s_gz = gear_table_to_model(gear_table, checked)
        if pitch:
            model["s_gz"] = s_gz
    return RotorParams(**model, N=N, blade_damper=damper, geometry=geometry,
                       fuselage="roll_pitch" if pitch else "roll", **tables)


def _one_blade_value(checked: dict, key: str, why: str) -> float:
    value = np.asarray(checked["values"][key], dtype=float)
    if value.ndim and np.any(value != value.reshape(-1)[0]):
        raise PhysicalError(key, f"differs per blade ({value.tolist()}): {why}; give the blades equal {key}")
    return float(value.reshape(-1)[0])


def blade_table_to_model(table, checked: dict):
    """A blade damper's table in SI units as the model's (``models.damper_tables``, time in
    seconds), for the rotor of ``checked`` (``check_physical``).

    table: a ``ForceVelocityTable`` of the damper moment M [N m] against the physical lag rate
    v [rad/s], or an ``ElastomerTable`` of K', K'' [N m/rad] against the physical lag amplitude
    A [rad] at its test frequency [rad/s]. The model's lag is xi~ = kappa xi and its equation is
    per unit blade inertia: v~ = kappa v, M~ = kappa M / I_b; A~ = kappa A, K~ = K / I_b (the
    stiffness of xi~ per unit inertia, as lag_spring -> omega_lag^2); the frequency stays.
    One table serves every blade, so kappa and I_b must be equal for every blade (PhysicalError
    naming blade_inertia or blade_mass_moment otherwise: scale factors s_b per blade cannot
    make one table two blades' laws in both rate and moment).
    """
    from .models.damper_tables import ElastomerTable

    why = "one damper table serves every blade, and its conversion to the model reads I_b and kappa"
    inertia = _one_blade_value(checked, "blade_inertia", why)
    _one_blade_value(checked, "blade_mass_moment", why)
    model = model_values(checked["values"], N=checked["N"], form=checked["form"], pitch=checked["pitch"])
    kappa = float(np.asarray(model["kappa"]).reshape(-1)[0])
    if isinstance(table, ElastomerTable):
        return ElastomerTable.from_points(np.asarray(table.amplitude) * kappa, np.asarray(table.storage) / inertia,
                                          np.asarray(table.loss) / inertia, table.frequency, table.source)
    return table.scaled(kappa, kappa / inertia)


def gear_table_to_model(table, checked: dict):
    """A landing-gear damper's ``ForceVelocityTable`` in SI units as the model's, and the pitch
    scale s_gz. The table is the moment [N m] against the roll rate [rad/s] (fuselage rotation)
    or the force [N] against the hub velocity [m/s] (hub translation, the model's roll x / (1 m)):
    the rate stays, the moment is per unit roll inertia J_x (the blades' mass included, as
    roll_damping -> n_x). With pitch the same law acts in pitch, per unit pitch inertia J_z:
    the model's one table then needs s_gz = J_x / J_z = eps3 / eps2 (returned; 1 without pitch)."""
    model = model_values(checked["values"], N=checked["N"], form=checked["form"], pitch=checked["pitch"])
    values = checked["values"]
    m_total = float(np.sum(np.broadcast_to(np.asarray(values["blade_mass"], dtype=float), (checked["N"],))))
    if checked["form"] == "rotation":
        J_x = values["roll_inertia"] + m_total * values["hub_height"] ** 2
    else:
        J_x = values["hub_mass_x"] + m_total
    s_gz = float(np.asarray(model["eps3"]) / np.asarray(model["eps2"])) if checked["pitch"] else 1.0
    return table.scaled(1.0, 1.0 / float(J_x)), s_gz


# --------------------------------------------------------------------------------------------
# Grid axes on physical keys


#: Physical keys that move exactly one model parameter (the others held): these may be grid axes.
AXIS_KEYS = tuple(k for k, targets in MODEL_TARGETS.items() if len(targets) == 1 and k != "N")


def axis_to_model(key: str, values, checked: dict) -> tuple[str, np.ndarray]:
    """A grid axis on the physical key ``key`` as the model parameter it moves: (the parameter's
    name, its value at each of ``values``), with every other datum of ``checked`` (the result of
    ``check_physical``) held. Raises ``PhysicalError`` for a key that moves several model
    parameters, is not of the data's fuselage form or direction, or a value out of range."""
    if key not in AXIS_KEYS:
        targets = ", ".join(MODEL_TARGETS.get(key, ()))
        raise PhysicalError(key, f"moves several model parameters ({targets}): it cannot be a grid axis; "
                            "run one sweep per value")
    form, pitch = checked["form"], checked["pitch"]
    own = ROTATION_KEYS if form == "rotation" else TRANSLATION_KEYS
    if key not in own + PER_BLADE_KEYS:
        raise PhysicalError(key, f"is not a key of the data's fuselage form ({form}: "
                            f"{'hub_height, roll_*, pitch_*' if form == 'rotation' else 'hub_*_x, hub_*_y'})")
    if not pitch and (key.startswith("pitch_") or key.endswith("_y")):
        raise PhysicalError(key, "the data have no pitch / y direction (fuselage roll): give pitch_* or hub_*_y "
                            "in model.physical")
    if key in DAMPER_LAW_KEYS and key not in DAMPER_KEYS[checked["blade_damper"]]:
        raise PhysicalError(key, f"blade_damper {checked['blade_damper']!r} does not use {key}; give "
                            f"model.physical.{key} (or model.blade_damper) for a law that does")
    values = np.asarray(values, dtype=float)
    positive = key in _POSITIVE
    bad = (values <= 0) if positive else (values < 0)
    if bad.any():
        rule = "must be > 0" if positive else "must be >= 0"
        raise PhysicalError(key, f"{rule} [{PHYSICAL_KEYS[key][0]}], got {float(values[np.argmax(bad)])!r}")
    target = MODEL_TARGETS[key][0]
    data = dict(checked["values"])
    data[key] = values if key not in PER_BLADE_KEYS else values[:, None]  # an axis sets every blade alike
    model = np.asarray(model_values(data, N=checked["N"], form=form, pitch=pitch)[target])
    model = model.reshape(values.shape[0], -1)
    if np.any(model != model[:, :1]):
        # Blades of different mass data: one physical value gives each blade its own model value.
        differ = [k for k in ("blade_mass_moment", "blade_inertia") if np.ndim(data[k])]
        raise PhysicalError(key, f"moves {target} of each blade differently (the blades' {', '.join(differ)} "
                            f"differ: {target} = {model[0].tolist()} at {key} = {float(values[0])!r}), and a grid "
                            f"axis on {target} sets every blade alike: run one sweep per value, or give the "
                            "blades equal mass data")
    return target, model[:, 0]


# --------------------------------------------------------------------------------------------
# The inverse


def to_physical(params: RotorParams, *, blade_inertia, blade_mass, hub_height=None) -> dict[str, Any]:
    """The physical data of a model rotor, given what the scaled model cannot know.

    blade_inertia: I_b [kg m^2], one number or a list of N (blade k's I_k); blade_mass: m_b [kg]
    (0 when the fuselage inertias include the blades), one number or a list of N; hub_height:
    H [m] for the fuselage-rotation form, None for the hub-translation form (hub_*_x, hub_*_y).
    Returns the flat physical keys of ``from_physical`` for that form, the damper keys of the
    rotor's law and the pitch / y keys only with pitch; a key of each blade whose values are all
    equal as one number, unequal ones as a list of N. Exact inverse of ``from_physical`` (to
    rounding), for identical and dissimilar blades alike; docs/model.md section 11.
    """
    N = params.N
    I = _blade_array("blade_inertia", blade_inertia, N)
    m_b = _blade_array("blade_mass", blade_mass, N)
    form = "translation" if hub_height is None else "rotation"
    H = 1.0 if hub_height is None else float(hub_height)
    f = lambda name: np.asarray(getattr(params, name), dtype=float)  # noqa: E731
    kappa, eps1 = f("kappa"), f("eps1")
    if kappa.ndim != 1:
        raise ValueError(f"params: to_physical takes one rotor, got per-blade values of shape {kappa.shape}")
    S = eps1 * I / (kappa * H)              # eps1_k / kappa_k = S_k H / I_k
    J_0 = float((N * S * H / (2.0 * kappa))[0])  # kappa_k = N S_k H / (2 J_0), the same J_0 for every blade
    J_x = J_0 / f("eps2")
    out: dict[str, Any] = {"N": N, "blade_mass_moment": _one_or_list(S), "blade_inertia": _one_or_list(I),
                           "blade_mass": _one_or_list(m_b),
                           "hinge_offset": _one_or_list(f("nu0") ** 2 * I / S),
                           "lag_spring": _one_or_list(I * (TWO_PI * f("omega_lag")) ** 2),
                           "lag_damper": _one_or_list(2.0 * I * TWO_PI * f("n_b"))}
    blade = {"lag_damper_hydraulic": I * kappa * f("sigma"),
             "lag_damper_friction": I * f("m_db") / kappa * TWO_PI**2,
             "lag_damper_knee": I * f("m0") / kappa * TWO_PI**2,
             "lag_damper_slope": I * f("d") * TWO_PI}
    for key in DAMPER_KEYS[params.blade_damper]:
        out[key] = _one_or_list(blade[key])
    axes = [("x", J_x, "P_x", "n_x", "m_hx", "m_dx")]
    if params.pitch:
        axes.append(("z", J_0 / f("eps3"), "P_z", "n_z", "m_hz", "m_dz"))
    if form == "rotation":
        out["hub_height"] = H
    # The blades' mass moving with the hub (N m_b for identical blades, as from_physical adds it).
    m_total = N * float(m_b[0]) if np.all(m_b == m_b[0]) else float(np.sum(m_b))
    for axis, J, P, n, mh, md in axes:
        if form == "rotation":
            name = "roll" if axis == "x" else "pitch"
            keys = (f"{name}_inertia", f"{name}_stiffness", f"{name}_damping", f"{name}_hydraulic", f"{name}_friction")
            fuselage = J - m_total * H**2
        else:
            name = "x" if axis == "x" else "y"
            keys = tuple(f"hub_{w}_{name}" for w in ("mass", "stiffness", "damping", "hydraulic", "friction"))
            fuselage = J - m_total
        values = (fuselage, J * (TWO_PI * f(P)) ** 2, 2.0 * J * TWO_PI * f(n), J * f(mh), J * f(md) * TWO_PI**2)
        out.update({k: float(v) for k, v in zip(keys, values)})
    return out


def _blade_array(key: str, value, N: int) -> np.ndarray:
    """A number or a list of N numbers as N floats, one per blade (ValueError naming ``key``)."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        return np.full(N, float(arr))
    if arr.shape != (N,):
        raise ValueError(f"{key}: one number or a list of N={N} (one per blade), got shape {arr.shape}")
    return arr


def _one_or_list(values):
    """Per-blade values as one number when every blade's is the same, else a list. Values that
    differ by rounding alone count as the same: the inverse of blades whose mass data differ
    recovers an equal key (hinge offset, damper) to a few ulps, e.g. 0.5 and 0.5000000000000001;
    a physical difference is many orders above the 8 ulps allowed."""
    arr = np.asarray(values, dtype=float).reshape(-1)
    return float(arr[0]) if np.all(np.abs(arr - arr[0]) <= 8 * np.finfo(float).eps * np.abs(arr[0])) \
        else arr.tolist()


def physical_scale(checked_or_physical: Mapping[str, Any]) -> dict[str, Any]:
    """What ``to_physical`` needs besides the model, from physical data: blade_inertia and
    blade_mass (one number when every blade's is the same, else a list of N) and hub_height
    (None for the hub-translation form)."""
    p = checked_or_physical
    return dict(blade_inertia=_one_or_list(p["blade_inertia"]), blade_mass=_one_or_list(p["blade_mass"]),
                hub_height=float(p["hub_height"]) if "hub_height" in p else None)


def mapping_lines(physical: Mapping[str, Any], *, blade_damper: str | None = None) -> list[str]:
    """What ``gr-jax info`` prints for a physical-input file: each physical value with its unit
    beside the model value(s) it gives, e.g. 'lag_damper  4067.5 N m s/rad -> n_b 0.29843 Hz'."""
    from .units import UNITS

    params = from_physical(physical, blade_damper=blade_damper)
    pitch = params.pitch

    def model(name: str) -> str:
        value = np.asarray(getattr(params, name))
        value = value.reshape(-1)[0] if np.all(value == value.reshape(-1)[0]) else value.tolist()
        unit = UNITS.get(name, "1")
        text = f"{value:.6g}" if isinstance(value, (float, np.floating)) else str([float(f"{v:.6g}") for v in value])
        return f"{name} {text}" + (f" {unit}" if unit != "1" else "")

    def shown(value) -> str:
        if isinstance(value, (list, tuple)):
            return "[" + ", ".join(f"{float(v):.10g}" for v in value) + "]"
        return f"{float(value):.10g}" if not isinstance(value, (int, np.integer)) else str(value)

    width = max(len(k) for k in physical)
    lines = []
    for key, value in physical.items():
        unit = PHYSICAL_KEYS[key][0]
        given = f"{key:<{width}}  {shown(value)}" + (f" {unit}" if unit != "1" else "")
        targets = [t for t in MODEL_TARGETS[key] if t == "N" or params.uses(t) and (pitch or t not in ("eps3",))]
        if key == "N":
            lines.append(f"{given} -> N {params.N}")
        elif len(MODEL_TARGETS[key]) == 1:
            lines.append(f"{given} -> {model(targets[0])}" if targets else given)
        else:
            lines.append(f"{given} -> with the other mass data: {', '.join(targets)}")
    mass = ["nu0", "eps1", "eps2"] + (["eps3"] if pitch else []) + ["kappa"]
    lines.append("mass data give: " + ", ".join(model(n) for n in mass))
    if not params.identical_blades:
        lines.append("the blades differ (a list is blade 0, 1, ...): linear stability by Floquet analysis; "
                     "harmonic balance assumes identical blades and does not apply")
    return lines


__all__ = ["PHYSICAL_KEYS", "MODEL_TARGETS", "PhysicalError", "check_physical", "from_physical", "model_values",
           "to_physical", "physical_scale", "fuselage_form", "infer_blade_damper", "mapping_lines",
           "params_from_checked", "AXIS_KEYS", "axis_to_model"]
