"""The sweep file: YAML in, a validated ``SweepSpec`` out, before any work is done.

Every error is one line that names the YAML path and the offending value, e.g.
``grid.Omega.num: must be a positive integer, got -3``; ``ConfigError`` carries the path.
The parameter names are a contract shared by YAML, HDF5 and the Python API (``GRID_NAMES``).
"""

from __future__ import annotations

import difflib
import hashlib
import json
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import yaml

from ..parameters import (
    BLADE_COEFFICIENTS,
    BLADE_DAMPERS,
    DAMPER_COEFFICIENTS,
    FUSELAGES,
    GEOMETRIES,
    PARAMETER_NAMES,
    RotorParams,
    tang_dowell_1986,
)

PRESETS = {"tang_dowell_1986": tang_dowell_1986}
#: Initial conditions that a grid axis (or analyses.ode) may set [rad].
INITIAL_CONDITIONS = ("theta_x0", "theta_z0")
#: Every name a grid axis may take: the rotor speed, the model parameters, the disturbances.
GRID_NAMES = ("Omega",) + PARAMETER_NAMES + INITIAL_CONDITIONS
#: Units of each grid name (rates in Hz as in MODEL.md).
UNITS = {
    "Omega": "Hz", "nu0": "1", "eps1": "1", "eps2": "1", "eps3": "1", "P_x": "Hz", "P_z": "Hz",
    "n_b": "Hz", "n_x": "Hz", "n_z": "Hz", "m_hx": "1/rad", "m_dx": "Hz^2", "m_hz": "1/rad",
    "m_dz": "Hz^2", "kappa": "1", "sigma": "1/rad", "m_db": "Hz^2", "m0": "Hz^2", "d": "Hz",
    "theta_x0": "rad", "theta_z0": "rad", "N": "1",
}
PLOT_KINDS = ("amplitude", "growth_rate", "map", "hb_vs_ode", "time_history", "phase_plane", "spectrum",
              "lyapunov", "bifurcation")
ANALYSES = ("linear", "hb", "ode", "lyapunov", "threshold", "branches")

_TOP_KEYS = ("model", "grid", "analyses", "output", "plots", "run", "title")
_MODEL_KEYS = ("preset", "blade_damper", "fuselage", "geometry", "N", "params")
_AXIS_KEYS = ("start", "stop", "num", "spacing")
_HB_KEYS = ("max_branches", "n_modes", "seed_amplitudes", "rtol", "atol", "max_steps")
_ODE_KEYS = ("t_end", "window", "theta_x0", "theta_z0", "dt", "method", "rtol", "atol", "max_steps",
             "sign_smoothing", "samples", "bound", "history", "precision")
#: Most grid points for which a sweep may keep time histories (each is a second integration).
MAX_HISTORY_POINTS = 64
_LYAPUNOV_KEYS = ("t_transient", "t_record", "dt", "renorm_interval", "n_blocks", "theta_x0", "theta_z0",
                  "sign_smoothing", "bound")
_THRESHOLD_KEYS = ("shape", "lower", "upper", "n_bisect", "t_end", "sign_smoothing")
_BRANCH_KEYS = ("parameter", "start_omega", "stop_omega", "start", "max_points")
_RUN_KEYS = ("chunk_size",)
DEFAULT_CHUNK_SIZE = 256


class ConfigError(ValueError):
    """Invalid sweep input. ``path`` is the dotted YAML path; ``str(err)`` is 'path: message'."""

    def __init__(self, path: str, message: str):
        self.path = path
        super().__init__(f"{path}: {message}" if path else message)


@dataclass(frozen=True)
class Axis:
    """One grid axis: a parameter (or Omega, or a disturbance) and its values."""

    name: str
    values: np.ndarray
    spacing: str = "list"  # list | linear | log

    @property
    def units(self) -> str:
        return UNITS.get(self.name, "1")


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep: the model, the grid, the analyses with their settings, the output."""

    structure: dict[str, Any]          # N, blade_damper, geometry, fuselage
    preset: str
    overrides: dict[str, Any]          # model.params
    axes: tuple[Axis, ...]
    analyses: dict[str, dict[str, Any]]
    output: str
    plots: tuple  # plot kinds, or (kind, {option: value}) pairs
    chunk_size: int
    text: str = ""
    title: str = ""
    base_params: RotorParams | None = field(default=None, compare=False, repr=False)

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(a.values) for a in self.axes)

    @property
    def n_points(self) -> int:
        return int(np.prod(self.shape, dtype=np.int64)) if self.axes else 1

    @property
    def axis_names(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.axes)

    def content_hash(self) -> str:
        """Hash of everything that defines the datasets (not output path, plots or title)."""
        blob = dict(structure=self.structure, preset=self.preset, overrides=_jsonable(self.overrides),
                    axes=[(a.name, np.asarray(a.values, dtype=float).tolist()) for a in self.axes],
                    analyses=_jsonable(self.analyses))
        return hashlib.sha256(json.dumps(blob, sort_keys=True).encode()).hexdigest()


def _jsonable(x):
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return x.tolist()
    return x


# --------------------------------------------------------------------------------------------
# Small checkers


def _suggest(key: str, allowed) -> str:
    close = difflib.get_close_matches(str(key), list(allowed), n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _check_keys(mapping: dict, allowed, path: str) -> None:
    for key in mapping:
        if key not in allowed:
            where = f"{path}.{key}" if path else str(key)
            raise ConfigError(where, f"unknown key{_suggest(key, allowed)}; expected one of {', '.join(allowed)}")


def _mapping(value, path: str) -> dict:
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ConfigError(path, f"must be a mapping, got {_show(value)}")
    return value


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _number(value, path: str, *, positive=False, nonnegative=False) -> float:
    if not _is_number(value) or not math.isfinite(float(value)):
        raise ConfigError(path, f"must be a finite number, got {_show(value)}")
    if positive and value <= 0:
        raise ConfigError(path, f"must be > 0, got {_show(value)}")
    if nonnegative and value < 0:
        raise ConfigError(path, f"must be >= 0, got {_show(value)}")
    return float(value)


def _positive_int(value, path: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
        raise ConfigError(path, f"must be a positive integer, got {_show(value)}")
    return int(value)


def _choice(value, choices, path: str) -> str:
    if not isinstance(value, str) or value not in choices:
        raise ConfigError(path, f"must be one of {', '.join(choices)}, got {_show(value)}{_suggest(value, choices)}")
    return value


def _show(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _param_error(err: ValueError, prefix: str) -> ConfigError:
    """Re-home a RotorParams error ('name: message') under a YAML path."""
    text = str(err)
    name, _, message = text.partition(": ")
    if name in PARAMETER_NAMES or name in ("N", "blade_damper", "geometry", "fuselage"):
        return ConfigError(f"{prefix}.{name}" if prefix else name, message)
    return ConfigError(prefix, text)


# --------------------------------------------------------------------------------------------
# Sections


def _model_section(raw, structure_out: dict) -> tuple[str, dict, RotorParams]:
    model = _mapping(raw, "model")
    _check_keys(model, _MODEL_KEYS, "model")
    preset = model.get("preset", "tang_dowell_1986")
    _choice(preset, tuple(PRESETS), "model.preset")
    structure = {}
    if "blade_damper" in model:
        structure["blade_damper"] = _choice(model["blade_damper"], BLADE_DAMPERS, "model.blade_damper")
    if "fuselage" in model:
        structure["fuselage"] = _choice(model["fuselage"], FUSELAGES, "model.fuselage")
    if "geometry" in model:
        structure["geometry"] = _choice(model["geometry"], GEOMETRIES, "model.geometry")
    if "N" in model:
        structure["N"] = _positive_int(model["N"], "model.N")
    params_raw = _mapping(model.get("params"), "model.params")
    overrides = {}
    for name, value in params_raw.items():
        path = f"model.params.{name}"
        if name not in PARAMETER_NAMES:
            hint = " (set it under grid or analyses.ode)" if name in INITIAL_CONDITIONS + ("Omega",) else _suggest(name, PARAMETER_NAMES)
            raise ConfigError(path, f"unknown parameter{hint}")
        if name in BLADE_COEFFICIENTS and isinstance(value, list):
            overrides[name] = [_number(v, f"{path}[{i}]") for i, v in enumerate(value)]
        else:
            overrides[name] = _number(value, path)
    try:
        base = PRESETS[preset](**structure, **overrides)
    except ValueError as err:
        raise _param_error(err, "model.params") from None
    for name in overrides:
        if not base.uses(name):
            raise ConfigError(f"model.params.{name}", _unused_message(base, name))
    structure_out.update(N=base.N, blade_damper=base.blade_damper, geometry=base.geometry, fuselage=base.fuselage)
    return preset, overrides, base


def _unused_message(params: RotorParams, name: str) -> str:
    if name in BLADE_COEFFICIENTS:
        used = ", ".join(DAMPER_COEFFICIENTS[params.blade_damper]) or "only n_b"
        return f"blade_damper {params.blade_damper!r} does not use {name} (it uses {used})"
    return f"fuselage {params.fuselage!r} does not use {name} (it needs fuselage: roll_pitch)"


def _axis(name: str, raw, path: str) -> Axis:
    if isinstance(raw, list):
        if not raw:
            raise ConfigError(path, "the axis is empty: give at least one value")
        values = np.array([_number(v, f"{path}[{i}]") for i, v in enumerate(raw)], dtype=float)
        return Axis(name, values, "list")
    if isinstance(raw, dict):
        _check_keys(raw, _AXIS_KEYS, path)
        for key in ("start", "stop", "num"):
            if key not in raw:
                raise ConfigError(f"{path}.{key}", "missing (a range needs start, stop and num)")
        start = _number(raw["start"], f"{path}.start")
        stop = _number(raw["stop"], f"{path}.stop")
        num = _positive_int(raw["num"], f"{path}.num")
        spacing = _choice(raw.get("spacing", "linear"), ("linear", "log"), f"{path}.spacing")
        if spacing == "log":
            for key, v in (("start", start), ("stop", stop)):
                if v <= 0:
                    raise ConfigError(f"{path}.{key}", f"a log-spaced axis needs values > 0, got {v!r}")
            values = np.geomspace(start, stop, num)
        else:
            values = np.linspace(start, stop, num)
        return Axis(name, values, spacing)
    if _is_number(raw):
        return Axis(name, np.array([_number(raw, path)]), "list")
    raise ConfigError(path, f"must be a list of values or a mapping {{start, stop, num}}, got {_show(raw)}")


def _value_path(path: str, raw, index: int) -> str:
    """YAML path of value ``index`` of an axis: path[i] for a list, path.start / path.stop for a range."""
    if isinstance(raw, list):
        return f"{path}[{index}]"
    if isinstance(raw, dict):
        return f"{path}.start" if index == 0 else f"{path}.stop"
    return path


def _grid_section(raw, base: RotorParams) -> tuple[Axis, ...]:
    grid = _mapping(raw, "grid")
    axes = []
    for name, value in grid.items():
        path = f"grid.{name}"
        if name == "N":  # a contract name, but not an axis: checked first so it is not 'unknown'
            raise ConfigError(path, "the number of blades is structure, not a value: run one sweep per N (model.N)")
        if name not in GRID_NAMES:
            raise ConfigError(path, f"unknown parameter{_suggest(name, GRID_NAMES)}; an axis is one of {', '.join(GRID_NAMES)}")
        axis = _axis(name, value, path)
        if name in PARAMETER_NAMES and not base.uses(name):
            raise ConfigError(path, _unused_message(base, name))
        if name == "Omega" and np.any(axis.values <= 0):
            i = int(np.flatnonzero(axis.values <= 0)[0])
            raise ConfigError(_value_path(path, value, i), f"rotor speeds must be > 0 Hz, got {float(axis.values[i])!r}")
        if name == "theta_z0" and not base.pitch:
            raise ConfigError(path, "fuselage 'roll' has no pitch disturbance (it needs fuselage: roll_pitch)")
        if name in PARAMETER_NAMES:
            for i in (int(np.argmin(axis.values)), int(np.argmax(axis.values))):
                try:
                    base.replace(**{name: float(axis.values[i])})
                except ValueError as err:
                    raise ConfigError(_value_path(path, value, i), str(err).partition(": ")[2] or str(err)) from None
        axes.append(axis)
    return tuple(axes)


def _analyses_section(raw, base: RotorParams, axes: tuple[Axis, ...]) -> dict[str, dict]:
    analyses = _mapping(raw, "analyses")
    _check_keys(analyses, ANALYSES, "analyses")
    if not analyses:
        raise ConfigError("analyses", "give at least one of linear, hb, ode, lyapunov")
    names = {a.name for a in axes}
    out: dict[str, dict] = {}
    for name, settings in analyses.items():
        path = f"analyses.{name}"
        settings = _mapping(settings, path)
        if name in ("linear", "hb") and base.N < 3:
            raise ConfigError("model.N", f"analyses.{name} needs N >= 3 blades (multiblade coordinates), got {base.N}")
        if name == "linear":
            _check_keys(settings, (), path)
            out[name] = {}
        elif name == "hb":
            _check_keys(settings, _HB_KEYS, path)
            if base.geometry != "linear":
                raise ConfigError("model.geometry", f"analyses.hb is derived for geometry 'linear', got {base.geometry!r}")
            out[name] = hb_options(settings, path)
        elif name == "lyapunov":
            out[name] = _lyapunov_section(settings, path, base, names)
        elif name == "threshold":
            out[name] = _threshold_section(settings, path, base, axes)
        elif name == "branches":
            out[name] = _branches_section(settings, path, base, axes)
        else:
            _check_keys(settings, _ODE_KEYS, path)
            if base.N < 2:
                raise ConfigError("model.N", "analyses.ode needs N >= 2 blades (one blade is an unbalanced rotor the model omits)")
            ode: dict[str, Any] = _disturbances(settings, path, base, names)
            if "method" in settings:
                ode["method"] = _choice(settings["method"], ("tsit5", "dopri5", "dopri8", "rk4"), f"{path}.method")
            if "precision" in settings:
                ode["precision"] = _choice(settings["precision"], ("float64", "float32"), f"{path}.precision")
            for key in ("t_end", "window", "dt", "rtol", "atol", "sign_smoothing", "bound"):
                if key in settings:
                    ode[key] = _number(settings[key], f"{path}.{key}", positive=True)
            for key in ("max_steps", "samples"):
                if key in settings:
                    ode[key] = _positive_int(settings[key], f"{path}.{key}")
            if "history" in settings:
                ode["history"] = _positive_int(settings["history"], f"{path}.history")
                n_points = int(np.prod([len(a.values) for a in axes]))
                if n_points > MAX_HISTORY_POINTS:
                    raise ConfigError(f"{path}.history", f"time histories are kept for at most {MAX_HISTORY_POINTS} "
                                      f"grid points, the grid has {n_points}")
            try:
                integration_options(ode)
            except ValueError as err:
                raise _option_error(err, path) from None
            out[name] = ode
    return out


def _disturbances(settings: dict, path: str, base: RotorParams, grid_names: set) -> dict:
    """The initial roll / pitch disturbances [rad] of an analysis that integrates in time."""
    out: dict[str, Any] = {}
    for key in ("theta_x0", "theta_z0"):
        if key in settings:
            if key in grid_names:
                raise ConfigError(f"{path}.{key}", f"also a grid axis (grid.{key}); set it in one place")
            if key == "theta_z0" and not base.pitch:
                raise ConfigError(f"{path}.{key}", "fuselage 'roll' has no pitch disturbance")
            out[key] = _number(settings[key], f"{path}.{key}")
    return out


def _lyapunov_section(settings: dict, path: str, base: RotorParams, grid_names: set) -> dict:
    _check_keys(settings, _LYAPUNOV_KEYS, path)
    if base.N < 2:
        raise ConfigError("model.N", "analyses.lyapunov needs N >= 2 blades")
    out: dict[str, Any] = _disturbances(settings, path, base, grid_names)
    for key in ("t_transient", "t_record", "dt", "renorm_interval", "sign_smoothing", "bound"):
        if key in settings:
            out[key] = _number(settings[key], f"{path}.{key}", positive=True)
    if "n_blocks" in settings:
        out["n_blocks"] = _positive_int(settings["n_blocks"], f"{path}.n_blocks")
    full = {**LYAPUNOV_DEFAULTS, **out}
    for key in ("t_transient", "t_record", "renorm_interval"):
        steps = full[key] / full["dt"]
        if abs(steps - round(steps)) > 1e-6 * max(1.0, steps):
            raise ConfigError(f"{path}.{key}", f"must be a whole number of steps dt={full['dt']!r}, got {full[key]!r}")
    blocks = full["t_record"] / full["renorm_interval"] / full["n_blocks"]
    if abs(blocks - round(blocks)) > 1e-6 * max(1.0, blocks) or round(blocks) < 1:
        raise ConfigError(f"{path}.n_blocks", f"t_record / renorm_interval must split into {full['n_blocks']} "
                          f"equal blocks, got {full['t_record']!r} / {full['renorm_interval']!r}")
    return out


def _threshold_section(settings: dict, path: str, base: RotorParams, axes) -> dict:
    _check_keys(settings, _THRESHOLD_KEYS, path)
    if base.N < 3 or base.geometry != "linear":
        raise ConfigError(path, "the threshold is compared with harmonic balance: it needs N >= 3 and geometry 'linear'")
    if len([a for a in axes if a.name != "theta_x0"]) > 2:
        raise ConfigError(path, "thresholds are computed per column of at most two axes besides theta_x0")
    out: dict[str, Any] = {}
    if "shape" in settings:
        out["shape"] = _choice(settings["shape"], ("roll", "cycle"), f"{path}.shape")
    for key in ("lower", "upper", "t_end", "sign_smoothing"):
        if key in settings:
            out[key] = _number(settings[key], f"{path}.{key}", positive=True)
    if "n_bisect" in settings:
        out["n_bisect"] = _positive_int(settings["n_bisect"], f"{path}.n_bisect")
    lower, upper = out.get("lower", 0.05), out.get("upper", 2.0)
    if lower >= upper:
        raise ConfigError(f"{path}.upper", f"must be above lower ({lower!r}), got {upper!r}")
    return out


def _branches_section(settings: dict, path: str, base: RotorParams, axes) -> dict:
    _check_keys(settings, _BRANCH_KEYS, path)
    if base.N < 3 or base.geometry != "linear":
        raise ConfigError(path, "branches are harmonic-balance solutions: they need N >= 3 and geometry 'linear'")
    if settings.get("parameter", "Omega") != "Omega":
        raise ConfigError(f"{path}.parameter", f"sweeps continue in Omega; got {settings['parameter']!r} "
                          "(continue in other parameters with gr_jax.analyses.continuation)")
    others = [a for a in axes if a.name != "Omega"]
    if len(others) > 1 or (others and others[0].name not in PARAMETER_NAMES):
        raise ConfigError(path, "branches take a grid of Omega and at most one model parameter "
                          f"(one branch family per value); got axes {[a.name for a in axes]}")
    out: dict[str, Any] = {"parameter": "Omega"}
    for key in ("start_omega", "stop_omega", "start"):
        if key in settings:
            out[key] = _number(settings[key], f"{path}.{key}", positive=True)
    if "max_points" in settings:
        out["max_points"] = _positive_int(settings["max_points"], f"{path}.max_points")
        if out["max_points"] < 2:
            raise ConfigError(f"{path}.max_points", f"must be >= 2, got {out['max_points']}")
    return out


def hb_options(settings: dict, path: str) -> dict[str, Any]:
    """The options of harmonic balance (``limit_cycles``) from a mapping at ``path``: max_branches,
    n_modes, max_steps, rtol, atol, seed_amplitudes (a list). Shared by sweep and sizing files."""
    _check_keys(settings, _HB_KEYS, path)
    hb: dict[str, Any] = {}
    for key in ("max_branches", "n_modes", "max_steps"):
        if key in settings:
            hb[key] = _positive_int(settings[key], f"{path}.{key}")
    for key in ("rtol", "atol"):
        if key in settings:
            hb[key] = _number(settings[key], f"{path}.{key}", positive=True)
    if "seed_amplitudes" in settings:
        seeds = settings["seed_amplitudes"]
        if not isinstance(seeds, list) or not seeds:
            raise ConfigError(f"{path}.seed_amplitudes", f"must be a non-empty list of amplitudes, got {_show(seeds)}")
        hb["seed_amplitudes"] = [_number(v, f"{path}.seed_amplitudes[{i}]", positive=True) for i, v in enumerate(seeds)]
    return hb


#: Defaults of analyses.lyapunov (seconds; rad).
LYAPUNOV_DEFAULTS = {"t_transient": 100.0, "t_record": 200.0, "dt": 0.005, "renorm_interval": 0.05, "n_blocks": 10}


def _option_error(err: ValueError, path: str) -> ConfigError:
    name, _, message = str(err).partition(": ")
    yaml_name = {"n_samples": "samples"}.get(name, name)
    if yaml_name in _ODE_KEYS:
        return ConfigError(f"{path}.{yaml_name}", message)
    return ConfigError(path, str(err))


def integration_options(ode: dict):
    """The time-integration options of an ``analyses.ode`` section."""
    from ..analyses.time_integration import IntegrationOptions

    kwargs = {k: v for k, v in ode.items() if k not in ("theta_x0", "theta_z0", "samples", "history")}
    if "samples" in ode:
        kwargs["n_samples"] = ode["samples"]
    if "max_steps" in kwargs:
        kwargs["max_steps"] = int(kwargs["max_steps"])
    return IntegrationOptions(**kwargs)


# --------------------------------------------------------------------------------------------
# Entry points


def read_yaml_mapping(text: str, source: str, expected: str) -> dict:
    """The YAML text as a mapping; ``ConfigError`` with the line and column of a syntax error, or
    naming ``expected`` (what the file should be) when it is not a mapping."""
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise ConfigError("", f"{source}: not valid YAML{where}: {getattr(err, 'problem', err)}") from None
    if not isinstance(raw, dict):
        raise ConfigError("", f"{source}: {expected}; got {_show(raw)}")
    return raw


def parse_spec(text: str, *, source: str = "<config>") -> SweepSpec:
    """Validate the YAML text of a sweep; raise ``ConfigError`` naming the first bad path."""
    raw = read_yaml_mapping(text, source, "a sweep file is a mapping with model, grid, analyses and output")
    _check_keys(raw, _TOP_KEYS, "")
    for key in ("model", "analyses", "output"):
        if key not in raw:
            raise ConfigError(key, "missing (a sweep needs model, grid, analyses and output)")
    structure: dict[str, Any] = {}
    preset, overrides, base = _model_section(raw["model"], structure)
    axes = _grid_section(raw.get("grid"), base)
    if "Omega" not in {a.name for a in axes}:
        raise ConfigError("grid.Omega", "missing: every sweep needs rotor speeds (a list, one value, or {start, stop, num})")
    analyses = _analyses_section(raw["analyses"], base, axes)
    output = raw["output"]
    if not isinstance(output, str) or not output.strip():
        raise ConfigError("output", f"must be a file path, got {_show(output)}")
    if not output.endswith((".h5", ".hdf5")):
        raise ConfigError("output", f"must end in .h5 or .hdf5, got {output!r}")
    plots_raw = raw.get("plots", [])
    if not isinstance(plots_raw, list):
        raise ConfigError("plots", f"must be a list of plot kinds, got {_show(plots_raw)}")
    plots = tuple(_plot_entry(k, f"plots[{i}]", axes) for i, k in enumerate(plots_raw))
    run = _mapping(raw.get("run"), "run")
    _check_keys(run, _RUN_KEYS, "run")
    chunk_size = _positive_int(run["chunk_size"], "run.chunk_size") if "chunk_size" in run else DEFAULT_CHUNK_SIZE
    title = raw.get("title", "")
    if not isinstance(title, str):
        raise ConfigError("title", f"must be a string, got {_show(title)}")
    return SweepSpec(structure=structure, preset=preset, overrides=overrides, axes=axes, analyses=analyses,
                     output=output, plots=plots, chunk_size=chunk_size, text=text, title=title, base_params=base)


_PLOT_OPTION_KEYS = ("kind", "x", "y", "curves", "panels", "select")


def _plot_entry(entry, path: str, axes: tuple[Axis, ...]):
    """A plot kind, or a mapping {kind, x, y, curves, panels, select} choosing how the grid is drawn
    (``y`` for maps; ``curves`` and ``panels`` for line plots; ``select`` fixes axes at a value)."""
    if isinstance(entry, str):
        return _choice(entry, PLOT_KINDS, path)
    if not isinstance(entry, dict):
        raise ConfigError(path, f"must be a plot kind or a mapping with 'kind', got {_show(entry)}")
    _check_keys(entry, _PLOT_OPTION_KEYS, path)
    if "kind" not in entry:
        raise ConfigError(f"{path}.kind", "missing")
    kind = _choice(entry["kind"], PLOT_KINDS, f"{path}.kind")
    names = [a.name for a in axes]
    options = {}
    for key in ("x", "y", "curves", "panels"):
        if key in entry:
            options[key] = _choice(entry[key], tuple(names), f"{path}.{key}")
    if "select" in entry:
        select = _mapping(entry["select"], f"{path}.select")
        for name, value in select.items():
            _choice(name, tuple(names), f"{path}.select")
            options.setdefault("select", {})[name] = _number(value, f"{path}.select.{name}")
    return (kind, options)


def load_spec(path: str) -> SweepSpec:
    """Read and validate a sweep file."""
    try:
        with open(path, encoding="utf-8") as fh:
            text = fh.read()
    except OSError as err:
        raise ConfigError("", f"{path}: cannot read the sweep file ({err.strerror})") from None
    return parse_spec(text, source=path)
