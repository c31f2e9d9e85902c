"""The sizing file: YAML in, a validated ``SizingSpec`` out, before any work is done.

A sizing file (``gr-jax size CONFIG`` runs it)::

    title: "Smallest lag damper for a 1 rad roll limit"
    model: {preset: tang_dowell_1986, blade_damper: hydraulic, params: {m_hx: 0.5}}
    design: {sigma: {init: 0.5, lower: 0.01, upper: 5.0}}
    speeds: {start: 1.2, stop: 2.6, num: 141}         # Hz (or a list)
    operating_points: [1.78]                          # Hz, for disturbance_threshold only
    objective: {minimize: size, weights: {sigma: 1.0}}
    constraints: {peak_roll_amplitude: {max: 1.0}, peak_lag_deg: {max: 20.0}}
    hb: {seed_amplitudes: [...]}                      # options of harmonic balance
    disturbance: {lower: 0.05, upper: 2.0}            # options of the disturbance threshold
    optimizer: {tol: 1.0e-6, max_iter: 200, p: 64, beta: 2000, tighten: 4, max_stages: 4, gap_tol: 2.0e-3}
    check: {time_integration: true, speeds: 9, grid: 0}
    output: size.h5
    plots: [amplitude, convergence]

Every error is one line ``yaml.path: message`` naming the offending value (``ConfigError`` of
the sweep files, exit status 2 in the CLI).
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..analyses.thresholds import FRICTION_AT_REST
from ..config_checks import (
    ConfigError,
    check_keys,
    choice,
    mapping,
    number,
    positive_int,
    read_yaml_file,
    read_yaml_mapping,
    show,
    suggest,
)
from ..parameters import BLADE_COEFFICIENTS, RotorParams, blade_target, require_equal_blades
from ..sweep import spec as sweep_spec
from ..units import UNITS
from .objectives import HB_QUANTITIES, LAG_STOP_DEG, QUANTITIES
from .optimizer import Sharpness

#: Coefficients that may be design variables: every damper coefficient of the model, the
#: blade's lag spring (omega_lag, its non-rotating lag frequency [Hz]) and the scale factors of
#: the dampers from test data (s_b: the blade's table, tabulated or elastomeric; s_gx, s_gz: the
#: gear table in roll and pitch; dimensionless, 1 = the table as measured).
DESIGN_VARIABLES = ("sigma", "m_db", "m0", "d", "n_b", "m_hx", "m_dx", "n_x", "m_hz", "m_dz", "n_z", "omega_lag",
                    "s_b", "s_gx", "s_gz")
#: Viscous coefficients.
VISCOUS = ("n_b", "n_x", "n_z")
#: Scale factors of the dampers from test data.
TABLE_SCALES = ("s_b", "s_gx", "s_gz")
#: The design variables that move the linear growth rate: the viscous coefficients, the lag
#: spring and the tables' scale factors (the linearisation drops the hydraulic and dry-friction
#: laws and keeps a table's slope at rest, ``parameters.linearized``).
LINEAR_DESIGN_VARIABLES = VISCOUS + ("omega_lag",) + TABLE_SCALES
SIZING_PLOTS = ("amplitude", "convergence")

_TOP_KEYS = ("title", "model", "design", "speeds", "operating_points", "objective", "constraints", "hb",
             "disturbance", "optimizer", "check", "output", "plots")
_DESIGN_KEYS = ("init", "lower", "upper")
_OBJECTIVE_KEYS = ("minimize", "weights")
_OPTIMIZER_KEYS = ("tol", "max_iter", "max_inner", "penalty", "p", "beta", "tighten", "max_stages", "gap_tol",
                   "gap_tol_hz")
_CHECK_KEYS = ("time_integration", "speeds", "grid")
_DISTURBANCE_KEYS = ("lower", "upper")
#: Defaults of the check section.
CHECK_DEFAULTS = {"time_integration": True, "speeds": 9, "grid": 0}


@dataclass(frozen=True)
class DesignVariable:
    name: str
    init: float
    lower: float
    upper: float

    @property
    def units(self) -> str:
        return UNITS.get(self.name, "1")


@dataclass(frozen=True)
class SizingSpec:
    """A validated sizing problem (see the module docstring for the file)."""

    structure: dict[str, Any]
    preset: str
    overrides: dict[str, Any]
    design: tuple[DesignVariable, ...]
    speeds: np.ndarray                  # Hz
    points: np.ndarray | None           # Hz (disturbance_threshold)
    objective: str
    weights: dict[str, float]
    constraints: dict[str, tuple[str, float]]   # quantity -> ('max' | 'min', limit)
    hb: dict[str, Any]
    disturbance: dict[str, Any]
    optimizer: dict[str, Any]           # tol, max_iter, max_inner, penalty
    sharpness: Sharpness
    check: dict[str, Any]
    output: str
    plots: tuple[str, ...]
    text: str = ""
    title: str = ""
    base_params: RotorParams | None = field(default=None, compare=False, repr=False)
    physical: dict[str, Any] = field(default_factory=dict)  # model.physical as given (SI units); {} for none

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(v.name for v in self.design)

    @property
    def used(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys((self.objective, *self.constraints)))

    @property
    def bounds(self) -> dict[str, tuple[float, float]]:
        return {v.name: (v.lower, v.upper) for v in self.design}

    @property
    def init(self) -> dict[str, float]:
        return {v.name: v.init for v in self.design}

    def content_hash(self) -> str:
        blob = dict(structure=self.structure, preset=self.preset, overrides=sweep_spec.jsonable(self.overrides),
                    design=[(v.name, v.init, v.lower, v.upper) for v in self.design],
                    speeds=np.asarray(self.speeds).tolist(),
                    points=None if self.points is None else np.asarray(self.points).tolist(),
                    objective=self.objective, weights=self.weights, constraints=self.constraints, hb=self.hb,
                    disturbance=self.disturbance, optimizer=self.optimizer, sharpness=self.sharpness._asdict(),
                    check=self.check)
        if self.physical:  # only then: the hashes of files with a scaled model stay as they were
            blob["physical"] = sweep_spec.jsonable(self.physical)
        return hashlib.sha256(json.dumps(blob, sort_keys=True, default=str).encode()).hexdigest()


# --------------------------------------------------------------------------------------------
# Sections


def _design_section(raw, base: RotorParams, overrides: dict) -> tuple[DesignVariable, ...]:
    design = mapping(raw, "design")
    if not design:
        raise ConfigError("design", "give at least one design variable, e.g. {sigma: {init: 0.5, lower: 0.01, upper: 5.0}}")
    out = []
    for name, entry in design.items():
        path = f"design.{name}"
        coefficient, blade = blade_target(str(name))
        if blade is not None and coefficient in DESIGN_VARIABLES:
            raise ConfigError(path, f"one blade's {coefficient} cannot be a design variable: sizing sets every blade "
                              f"alike (its harmonic balance needs identical blades); give design.{coefficient}")
        if name not in DESIGN_VARIABLES:
            raise ConfigError(path, f"not a damper coefficient or the lag spring{suggest(name, DESIGN_VARIABLES)}; "
                              f"a design variable is one of {', '.join(DESIGN_VARIABLES)}")
        if not base.uses(name):
            raise ConfigError(path, _unused_message(base, name))
        if name in overrides:
            raise ConfigError(path, f"also set in model.params.{name}; the design's init is its starting value, "
                              "set it in one place")
        entry = mapping(entry, path)
        check_keys(entry, _DESIGN_KEYS, path)
        for key in _DESIGN_KEYS:
            if key not in entry:
                raise ConfigError(f"{path}.{key}", "missing (a design variable needs init, lower and upper)")
        lower = number(entry["lower"], f"{path}.lower", nonnegative=True)
        upper = number(entry["upper"], f"{path}.upper", positive=True)
        init = number(entry["init"], f"{path}.init")
        if upper <= lower:
            raise ConfigError(f"{path}.upper", f"must be above lower ({lower!r}), got {upper!r}")
        if not lower <= init <= upper:
            raise ConfigError(f"{path}.init", f"must lie within [lower, upper] = [{lower!r}, {upper!r}], got {init!r}")
        for key, value in (("lower", lower), ("upper", upper)):
            try:
                base.replace(**{name: value})
            except ValueError as err:
                raise ConfigError(f"{path}.{key}", str(err).partition(": ")[2] or str(err)) from None
        out.append(DesignVariable(name, init, lower, upper))
    return tuple(out)


def _unused_message(base: RotorParams, name: str) -> str:
    """Why the rotor does not read design variable ``name`` (``base.uses(name)`` is False)."""
    if name in ("s_gx", "s_gz") and base.gear_table is None:
        return (f"{name} scales a landing-gear damper table, and the model has none (model.gear_table); the "
                "gear's damper law here is m_hx, m_dx (m_hz, m_dz with pitch)")
    if name in ("m_hx", "m_hz") and base.gear_table is not None:
        return (f"the gear table is the gear's damper law: {name} is not used beside it; size the table by its "
                f"scale factor s_g{name[-1]}")
    return sweep_spec.unused_message(base, name)


def _speeds(raw, path: str) -> np.ndarray:
    axis = sweep_spec.parse_axis("Omega", raw, path)
    if np.any(axis.values <= 0):
        i = int(np.flatnonzero(axis.values <= 0)[0])
        raise ConfigError(sweep_spec.value_path(path, raw, i), f"rotor speeds must be > 0 Hz, got {float(axis.values[i])!r}")
    if np.any(np.diff(axis.values) <= 0):
        raise ConfigError(path, "rotor speeds must increase")
    return axis.values


def _objective_section(raw, names: tuple[str, ...]) -> tuple[str, dict[str, float]]:
    objective = mapping(raw, "objective")
    check_keys(objective, _OBJECTIVE_KEYS, "objective")
    if "minimize" not in objective:
        raise ConfigError("objective.minimize", f"missing: the quantity to minimise, one of {', '.join(QUANTITIES)}")
    name = choice(objective["minimize"], tuple(QUANTITIES), "objective.minimize")
    if name == "disturbance_threshold":
        raise ConfigError("objective.minimize", "a disturbance threshold is made large, not small: bound it with "
                          "constraints.disturbance_threshold: {min: value}")
    weights_raw = mapping(objective.get("weights"), "objective.weights")
    weights = {}
    for var, w in weights_raw.items():
        if var not in names:
            raise ConfigError(f"objective.weights.{var}", f"not a design variable{suggest(var, names)}; the design "
                              f"variables are {', '.join(names)}")
        weights[var] = number(w, f"objective.weights.{var}", positive=True)
    if weights and name != "size":
        raise ConfigError("objective.weights", f"weights define the damper size; the objective is {name!r}")
    return name, weights


def _constraints_section(raw) -> dict[str, tuple[str, float]]:
    constraints = mapping(raw, "constraints")
    out = {}
    for name, entry in constraints.items():
        path = f"constraints.{name}"
        if name not in QUANTITIES:
            raise ConfigError(path, f"unknown quantity{suggest(name, QUANTITIES)}; expected one of {', '.join(QUANTITIES)}")
        if _is_plain_number(entry):
            raise ConfigError(path, f"give the sense and the limit, {{max: {entry}}} or {{min: {entry}}}")
        entry = mapping(entry, path)
        check_keys(entry, ("max", "min"), path)
        if len(entry) != 1:
            raise ConfigError(path, f"needs exactly one of max or min, got {show(entry)}")
        sense, value = next(iter(entry.items()))
        limit = number(value, f"{path}.{sense}")
        if name in HB_QUANTITIES + ("size",) and sense == "max" and limit <= 0:
            raise ConfigError(f"{path}.max", f"{name} is >= 0: a limit {limit!r} can never be met")
        if name == "disturbance_threshold" and sense == "min" and limit <= 0:
            raise ConfigError(f"{path}.min", f"must be a disturbance > 0 rad, got {limit!r}")
        out[name] = (sense, limit)
    return out


def _is_plain_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _hb_section(raw) -> dict[str, Any]:
    out = sweep_spec.hb_options(mapping(raw, "hb"), "hb")
    if "seed_amplitudes" in out:
        out["seed_amplitudes"] = tuple(out["seed_amplitudes"])  # the spec is frozen and hashed
    return out


def _disturbance_section(raw) -> dict[str, Any]:
    settings = mapping(raw, "disturbance")
    check_keys(settings, _DISTURBANCE_KEYS, "disturbance")
    out = {k: number(settings[k], f"disturbance.{k}", positive=True) for k in _DISTURBANCE_KEYS if k in settings}
    lower, upper = out.get("lower", 0.05), out.get("upper", 2.0)
    if lower >= upper:
        raise ConfigError("disturbance.upper", f"must be above lower ({lower!r}), got {upper!r}")
    return out


def _optimizer_section(raw) -> tuple[dict[str, Any], Sharpness]:
    settings = mapping(raw, "optimizer")
    check_keys(settings, _OPTIMIZER_KEYS, "optimizer")
    out: dict[str, Any] = {"tol": 1e-6, "max_iter": 200}
    for key in ("tol", "penalty"):
        if key in settings:
            out[key] = number(settings[key], f"optimizer.{key}", positive=True)
    for key in ("max_iter", "max_inner"):
        if key in settings:
            out[key] = positive_int(settings[key], f"optimizer.{key}")
    sharp: dict[str, Any] = {}
    for key in ("p", "beta", "gap_tol", "gap_tol_hz"):
        if key in settings:
            sharp[key] = number(settings[key], f"optimizer.{key}", positive=True)
    if "p" in sharp and sharp["p"] < 1:
        raise ConfigError("optimizer.p", f"a p-norm needs p >= 1, got {sharp['p']!r}")
    if "tighten" in settings:
        sharp["growth"] = number(settings["tighten"], "optimizer.tighten", positive=True)
        if sharp["growth"] <= 1:
            raise ConfigError("optimizer.tighten", f"the sharpness grows by this factor per stage: must be > 1, got {sharp['growth']!r}")
    if "max_stages" in settings:
        sharp["max_stages"] = positive_int(settings["max_stages"], "optimizer.max_stages")
    return out, Sharpness(**sharp)


def _check_section(raw, n_design: int) -> dict[str, Any]:
    settings = mapping(raw, "check")
    check_keys(settings, _CHECK_KEYS, "check")
    out = dict(CHECK_DEFAULTS)
    if "time_integration" in settings:
        value = settings["time_integration"]
        if not isinstance(value, bool):
            raise ConfigError("check.time_integration", f"must be true or false, got {show(value)}")
        out["time_integration"] = value
    if "speeds" in settings:
        out["speeds"] = positive_int(settings["speeds"], "check.speeds")
    if "grid" in settings:
        grid = settings["grid"]
        if grid != 0:
            grid = positive_int(grid, "check.grid")
            if grid < 3:
                raise ConfigError("check.grid", f"a brute-force grid needs >= 3 points per design variable, got {grid}")
            if grid**n_design > 200_000:
                raise ConfigError("check.grid", f"{grid}^{n_design} = {grid**n_design} design points is too many for a "
                                  "brute-force sweep (at most 200000)")
        out["grid"] = int(grid)
    return out


def _moves_growth_rate(base: RotorParams, name: str) -> bool:
    """Whether design variable ``name`` enters the linear system (``parameters.linearized``): a
    table's scale factor only where its law has a slope at rest (a force-velocity table whose
    moment starts flat, dM/dv(0) = 0, has none; an elastomer's spring always enters)."""
    if name not in LINEAR_DESIGN_VARIABLES:
        return False
    if name == "s_b" and base.blade_damper == "tabulated":
        return base.damper_table.slope_at_rest > 0
    if name in ("s_gx", "s_gz") and base.gear_table is not None:
        return base.gear_table.slope_at_rest > 0
    return True


def _physics_checks(base: RotorParams, design, objective: str, constraints: dict, points) -> None:
    used = (objective, *constraints)
    hb_used = any(q in HB_QUANTITIES for q in used)
    if any(q in HB_QUANTITIES + ("peak_growth_rate",) for q in used) and base.N < 3:
        raise ConfigError("model.N", f"the peak quantities need N >= 3 blades (multiblade coordinates), got {base.N}")
    if hb_used and base.geometry != "linear":
        raise ConfigError("model.geometry", f"harmonic balance is derived for geometry 'linear', got {base.geometry!r}")
    if hb_used:
        try:
            require_equal_blades(base, "harmonic balance")
        except ValueError as err:
            name, _, message = str(err).partition(": ")
            raise ConfigError(f"model.params.{name}", f"{message} (the peak roll and lag amplitudes are its "
                              "limit cycles); give one value for all blades") from None
    names = [v.name for v in design]
    if objective == "peak_growth_rate" and not any(_moves_growth_rate(base, n) for n in names):
        raise ConfigError("objective.minimize", "peak_growth_rate moves only with viscous coefficients, the lag "
                          f"spring and the scale factors of tables with a slope at rest "
                          f"({', '.join(LINEAR_DESIGN_VARIABLES)}); the design has {', '.join(names)}")
    if "disturbance_threshold" in used:
        if base.blade_damper not in FRICTION_AT_REST:
            raise ConfigError("constraints.disturbance_threshold", "a disturbance threshold needs friction at rest in the "
                              f"blades (blade_damper {' or '.join(FRICTION_AT_REST)}), got {base.blade_damper!r}")
        if points is None:
            raise ConfigError("operating_points", "missing: disturbance_threshold is judged at operating points "
                              "(rotor speeds in Hz), e.g. operating_points: [1.78]")
    elif points is not None:
        raise ConfigError("operating_points", "only constraints.disturbance_threshold uses operating points")
    if "peak_lag_deg" in constraints:
        sense, limit = constraints["peak_lag_deg"]
        if sense == "max" and limit > 90.0:
            raise ConfigError("constraints.peak_lag_deg.max", f"a lag amplitude in degrees; {limit!r} is beyond any "
                              f"physical stop (the model's is {LAG_STOP_DEG:g} deg)")


# --------------------------------------------------------------------------------------------
# Entry points


SIZING_FILE = "a sizing file is a mapping with model, design, speeds, objective and output"


def parse_sizing(text: str, *, source: str = "<config>") -> SizingSpec:
    """Validate the YAML text of a sizing file; raise ``ConfigError`` naming the first bad path.
    ``source`` says where the text came from; the messages leave it to the caller to name it."""
    return sizing_from_mapping(read_yaml_mapping(text, SIZING_FILE), text)


def sizing_from_mapping(raw: dict, text: str, *, base_dir: str | None = None) -> SizingSpec:
    """Validate a sizing file read from YAML (``raw``; ``text`` its source, kept in the spec).
    ``base_dir``: the folder that a damper table's ``file`` is relative to (the sizing file's;
    None: the working folder)."""
    check_keys(raw, _TOP_KEYS, "")
    for key in ("model", "design", "speeds", "objective", "output"):
        if key not in raw:
            raise ConfigError(key, "missing (a sizing file needs model, design, speeds, objective and output)")
    structure: dict[str, Any] = {}
    physical: dict[str, Any] = {}
    preset, overrides, base = sweep_spec.model_section(raw["model"], structure, physical, base_dir=base_dir)
    for name, value in overrides.items():
        if name in BLADE_COEFFICIENTS and isinstance(value, list) and name in (raw.get("design") or {}):
            raise ConfigError(f"model.params.{name}", "per-blade values cannot be a design variable")
    design = _design_section(raw["design"], base, overrides)
    names = tuple(v.name for v in design)
    speeds = _speeds(raw["speeds"], "speeds")
    points = None
    if "operating_points" in raw:
        points = _speeds(raw["operating_points"], "operating_points")
    objective, weights = _objective_section(raw["objective"], names)
    constraints = _constraints_section(raw.get("constraints"))
    _physics_checks(base, design, objective, constraints, points)
    hb = _hb_section(raw.get("hb"))
    disturbance = _disturbance_section(raw.get("disturbance"))
    optimizer, sharpness = _optimizer_section(raw.get("optimizer"))
    check = _check_section(raw.get("check"), len(design))
    output = raw["output"]
    if not isinstance(output, str) or not output.strip():
        raise ConfigError("output", f"must be a file path, got {show(output)}")
    if not output.endswith((".h5", ".hdf5")):
        raise ConfigError("output", f"must end in .h5 or .hdf5, got {output!r}")
    plots_raw = raw.get("plots", list(SIZING_PLOTS))
    if plots_raw is False:
        plots_raw = []
    if not isinstance(plots_raw, list):
        raise ConfigError("plots", f"must be a list of {', '.join(SIZING_PLOTS)}, got {show(plots_raw)}")
    plots = tuple(choice(k, SIZING_PLOTS, f"plots[{i}]") for i, k in enumerate(plots_raw))
    title = raw.get("title", "")
    if not isinstance(title, str):
        raise ConfigError("title", f"must be a string, got {show(title)}")
    return SizingSpec(structure=structure, preset=preset, overrides=overrides, design=design, speeds=speeds,
                      points=points, objective=objective, weights=weights, constraints=constraints, hb=hb,
                      disturbance=disturbance, optimizer=optimizer, sharpness=sharpness, check=check, output=output,
                      plots=plots, text=text, title=title, base_params=base, physical=physical)


def load_sizing(path: str) -> SizingSpec:
    """Read and validate a sizing file (``ConfigError`` messages do not name ``path``)."""
    text, raw = read_yaml_file(path, SIZING_FILE, what="sizing file")
    return sizing_from_mapping(raw, text, base_dir=os.path.dirname(os.path.abspath(path)))
