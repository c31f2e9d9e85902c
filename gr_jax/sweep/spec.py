"""A sweep: YAML or Python objects in, a validated ``SweepSpec`` out, before any work is done.

Two front ends share one validation: ``parse_spec`` / ``load_spec`` read the YAML text of a
sweep file, ``sweep_spec`` takes Python objects (a ``RotorParams`` or the model mapping, numpy
arrays or axis mappings for the grid) and makes the same mapping of plain values first.

Every error is one line that names the YAML path and the offending value, e.g.
``grid.Omega.num: must be a positive integer, got -3``; ``ConfigError`` carries the path.
The parameter names are a contract shared by YAML, HDF5 and the Python API (``GRID_NAMES``).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from ..analyses.step_stability import STEP_MARGIN, fastest_linear_mode, stability_bound
from ..config_checks import (
    MAX_COUNT,
    ConfigError,
    boolean,
    check_keys,
    choice,
    is_number,
    mapping,
    number,
    parse_file_size,
    positive_int,
    read_yaml_file,
    read_yaml_mapping,
    show,
    suggest,
)
from ..parameters import (
    BLADE_COEFFICIENTS,
    BLADE_DAMPERS,
    DAMPER_COEFFICIENTS,
    FUSELAGES,
    GEOMETRIES,
    NONNEGATIVE,
    PARAMETER_NAMES,
    POSITIVE,
    RotorParams,
    blade_target,
    first_violation,
    offending_values,
    require_equal_blades,
    tang_dowell_1986,
)
from ..plot_kinds import MAX_PANELS, PLOT_KINDS
from ..units import UNITS, units_of

PRESETS = {"tang_dowell_1986": tang_dowell_1986}
#: Initial conditions that a grid axis (or analyses.ode) may set [rad].
INITIAL_CONDITIONS = ("theta_x0", "theta_z0")
#: Every name a grid axis may take: the rotor speed, the model parameters, the disturbances.
GRID_NAMES = ("Omega",) + PARAMETER_NAMES + INITIAL_CONDITIONS
ANALYSES = ("linear", "hb", "ode", "lyapunov", "threshold", "branches", "required")

_TOP_KEYS = ("model", "grid", "samples", "analyses", "reduce", "limits", "boundaries", "output", "plots", "run",
             "title")
_MODEL_KEYS = ("preset", "blade_damper", "fuselage", "geometry", "N", "params", "physical", "damper_table", "gear_table")
#: The blade-damper laws whose law is a table, and the kind of table each reads.
_TABLE_KINDS = {"tabulated": "blade", "elastomeric": "elastomer"}
_AXIS_KEYS = ("start", "stop", "num", "spacing")
#: analyses.linear: ``modes`` adds every mode's frequency and damping ratio (``linear_modes``,
#: some 20 times the cost of the growth rate alone); a coleman plot turns it on.
_LINEAR_KEYS = ("modes",)
_HB_KEYS = ("method", "n_scan", "max_branches", "n_modes", "seed_amplitudes", "rtol", "atol", "max_steps")
_ODE_KEYS = ("t_end", "window", "theta_x0", "theta_z0", "dt", "method", "rtol", "atol", "max_steps",
             "sign_smoothing", "stick_band", "samples", "bound", "history", "precision")
#: Most grid points for which a sweep may keep time histories (each is a second integration).
MAX_HISTORY_POINTS = 64
_LYAPUNOV_KEYS = ("t_transient", "t_record", "dt", "renorm_interval", "n_blocks", "theta_x0", "theta_z0",
                  "sign_smoothing", "bound")
_THRESHOLD_KEYS = ("shape", "lower", "upper", "n_bisect", "t_end", "sign_smoothing", "stick_band")
_BRANCH_KEYS = ("parameter", "start_omega", "stop_omega", "start", "max_points")
_RUN_KEYS = ("chunk_size", "max_file_size")
#: The analyses a reduction over Omega (``reduce``) gives the worst case of.
REDUCIBLE_ANALYSES = ("linear", "hb", "required")
#: Limits on a limit cycle (``limits``): the physical lag amplitude xi0 / kappa [deg], the roll
#: amplitude theta_x0 [rad], the pitch amplitude theta_z0 [rad] (roll_pitch).
LIMIT_NAMES = {"lag_deg": "deg", "roll": "rad", "pitch": "rad"}
#: Parameters whose required value ``analyses.required`` finds: those that move the linear
#: growth rate (``parameters.linearized`` keeps them).
REQUIRED_PARAMETERS = ("n_b", "n_x", "n_z", "omega_lag", "P_x", "P_z", "nu0", "eps1", "eps2", "eps3")
_REQUIRED_KEYS = ("parameter", "lower", "upper", "num", "spacing", "limits")
_BOUNDARY_KEYS = ("axes", "kinds", "threshold_levels")
#: The boundaries a map can have, each with the analysis it needs.
BOUNDARY_KINDS = {"linear": "linear", "cycles": "hb", "limits": "hb", "threshold": "threshold"}
DEFAULT_CHUNK_SIZE = 256
#: Largest HDF5 file [bytes] a run writes without ``--force`` unless run.max_file_size says otherwise.
DEFAULT_MAX_FILE_SIZE = 20 * 10**9
#: Most blades a model may have (the paper's rotors have 3 to 5; more is a typo, not a rotor).
MAX_BLADES = 64
#: Most values of one grid axis (room for a million-point axis; the total is bounded elsewhere).
MAX_AXIS_VALUES = 10**8
#: Most samples of one trajectory (analyses.ode.samples, analyses.ode.history): each is kept in
#: memory for every point of a chunk.
MAX_SAMPLES = 10**6
#: Most limit cycles harmonic balance keeps per grid point (it finds a few; each is a column).
MAX_BRANCHES = 64


@dataclass(frozen=True, eq=False)
class Axis:
    """One grid axis: a parameter (or Omega, or a disturbance) and its values."""

    name: str
    values: np.ndarray
    spacing: str = "list"  # list | linear | log

    @property
    def units(self) -> str:
        return units_of(self.name)

    def __eq__(self, other) -> bool:
        """Axes are equal when their names, spacings and values (exactly) are."""
        if not isinstance(other, Axis):
            return NotImplemented
        return (self.name == other.name and self.spacing == other.spacing
                and np.array_equal(np.asarray(self.values), np.asarray(other.values)))

    __hash__ = None


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep: the model, the grid, the analyses with their settings, the output.

    Made by ``sweep_spec`` (Python objects) or ``parse_spec`` / ``load_spec`` (YAML). ``text`` is
    the sweep's YAML (the file's text, or for ``sweep_spec`` a dump of the mapping it validated),
    stored in the HDF5 file as its ``config``. ``output`` is "" for a spec made without one.
    """

    structure: dict[str, Any]          # N, blade_damper, geometry, fuselage
    preset: str
    overrides: dict[str, Any]          # model.params
    axes: tuple[Axis, ...]
    analyses: dict[str, dict[str, Any]]
    output: str
    plots: tuple  # plot kinds, or (kind, {option: value}) pairs
    chunk_size: int
    # Whether run.chunk_size was given (False: chunk_size is the default; a run on a GPU then
    # uses ``kernel.GPU_CHUNK_SIZE``). Not hashed.
    chunk_size_given: bool = field(default=True, compare=False)
    max_file_size: int = DEFAULT_MAX_FILE_SIZE  # bytes a run may write without --force (not hashed)
    text: str = field(default="", compare=False)  # the YAML; equal specs may differ in comments, layout
    title: str = ""
    base_params: RotorParams | None = field(default=None, compare=False, repr=False)
    physical: dict[str, Any] = field(default_factory=dict)  # model.physical as given (SI units); {} for none
    # Grid axes given on physical keys: {model parameter: (physical key, its values, unit)}; the
    # axis itself (``axes``) is on the model parameter, its values converted.
    physical_axes: dict[str, Any] = field(default_factory=dict)
    # ``reduce``: the axis reduced over (Omega, its values the scan of the worst case), not among
    # ``axes``; None for a sweep without a reduction.
    reduced: Axis | None = None
    limits: dict[str, float] = field(default_factory=dict)        # ``limits``: {name: limit} (LIMIT_NAMES)
    boundaries: dict[str, Any] = field(default_factory=dict)      # ``boundaries``: axes, kinds, threshold_levels
    # ``samples``: the Monte Carlo draws (``sweep.samples.SamplesSpec``), the grid's last axis
    # ``sample`` their index; None for a sweep without.
    samples: Any = None

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(a.values) for a in self.axes)

    @property
    def n_points(self) -> int:
        return int(np.prod(self.shape, dtype=np.int64)) if self.axes else 1

    @property
    def axis_names(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.axes)

    @property
    def dissimilar_blades(self) -> bool:
        """Whether the blades may differ somewhere on the grid: per-blade model values that
        differ, a grid axis on one blade's coefficient, or Monte Carlo draws per blade."""
        return bool(self._dissimilar_reason())

    def _dissimilar_reason(self) -> str:
        base = self.base_params
        if base is not None and not base.identical_blades:
            differ = [n for n in BLADE_COEFFICIENTS
                      if not np.all(np.asarray(getattr(base, n)) == np.asarray(getattr(base, n))[..., :1])]
            return f"the model's blades differ ({', '.join(differ)} per blade)"
        on_blade = [a.name for a in self.axes if blade_target(a.name)[1] is not None]
        if on_blade:
            return f"the grid axis {on_blade[0]} sets one blade's coefficient"
        if self.samples is not None:
            drawn = [d.target for d in self.samples.distributions if d.blade is not None or d.per_blade]
            if drawn:
                return f"samples.distributions.{drawn[0]} draws per blade"
        return ""

    @property
    def floquet_reason(self) -> str:
        """Why the linear stability of this sweep is a Floquet analysis ("" when the multiblade
        equations apply: identical blades, N >= 3)."""
        reason = self._dissimilar_reason()
        if reason:
            return reason + ": the multiblade equations assume identical blades"
        if self.base_params is not None and self.base_params.N < 3:
            return f"N={self.base_params.N}: the multiblade equations need N >= 3"
        return ""

    @property
    def linear_method(self) -> str:
        """``multiblade`` (Coleman equations, identical blades, N >= 3) or ``floquet``."""
        return "floquet" if self.floquet_reason else "multiblade"

    def drawn_samples(self) -> dict[str, np.ndarray]:
        """The Monte Carlo draws of every target ({target: (n,) or (n, N)}; {} without samples):
        a pure function of the samples section, drawn once per spec."""
        if self.samples is None:
            return {}
        cached = self.__dict__.get("_drawn")
        if cached is None:
            from .samples import draw_samples

            cached = draw_samples(self.samples, self.structure["N"])
            object.__setattr__(self, "_drawn", cached)
        return cached

    def content_hash(self) -> str:
        """Hash of everything that defines the datasets (not output path, plots or title)."""
        blob = dict(structure=self.structure, preset=self.preset, overrides=jsonable(self.overrides),
                    axes=[(a.name, np.asarray(a.values, dtype=float).tolist()) for a in self.axes],
                    analyses=jsonable(self.analyses))
        if self.physical:  # only then: the hashes of files with a scaled model stay as they were
            blob["physical"] = jsonable(self.physical)
        if self.physical_axes:
            blob["physical_axes"] = jsonable(self.physical_axes)
        if self.reduced is not None:
            blob["reduced"] = (self.reduced.name, np.asarray(self.reduced.values, dtype=float).tolist())
        for key in ("limits", "boundaries"):
            if getattr(self, key):
                blob[key] = jsonable(getattr(self, key))
        if self.samples is not None:
            from .samples import describe

            blob["samples"] = jsonable(describe(self.samples))
        return hashlib.sha256(json.dumps(blob, sort_keys=True).encode()).hexdigest()


def jsonable(x):
    if isinstance(x, dict):
        return {k: jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return x.tolist()
    return x


# --------------------------------------------------------------------------------------------
# Small checkers


def _param_error(err: ValueError, prefix: str) -> ConfigError:
    """Re-home a RotorParams error ('name: message') under a YAML path."""
    text = str(err)
    name, _, message = text.partition(": ")
    if name in PARAMETER_NAMES or name in ("N", "blade_damper", "geometry", "fuselage"):
        return ConfigError(f"{prefix}.{name}" if prefix else name, message)
    return ConfigError(prefix, text)


# --------------------------------------------------------------------------------------------
# Sections


def model_section(raw, structure_out: dict, physical_out: dict | None = None, *,
                  base_dir: str | None = None) -> tuple[str, dict, RotorParams]:
    """The model section: (preset, model.params, the base rotor); the structure into
    ``structure_out``. With ``model.physical`` (aircraft data in SI units, docs/model.md section
    11) the preset is "" and model.params empty, and the physical data go into ``physical_out``.
    ``model.damper_table`` / ``model.gear_table`` (``damper_data``): a table's ``file`` is read
    from ``base_dir`` (the YAML file's folder; None: the working folder); the tables go into
    ``structure_out`` as inline points in the units given (so that a hash of the structure
    changes with their numbers, and the mapping reads back to the same rotor)."""
    model = mapping(raw, "model")
    check_keys(model, _MODEL_KEYS, "model")
    if "physical" in model:
        return _physical_model_section(model, structure_out, physical_out, base_dir)
    preset = model.get("preset", "tang_dowell_1986")
    choice(preset, tuple(PRESETS), "model.preset")
    structure = {}
    if "blade_damper" in model:
        structure["blade_damper"] = choice(model["blade_damper"], BLADE_DAMPERS, "model.blade_damper")
    if "fuselage" in model:
        structure["fuselage"] = choice(model["fuselage"], FUSELAGES, "model.fuselage")
    if "geometry" in model:
        structure["geometry"] = choice(model["geometry"], GEOMETRIES, "model.geometry")
    if "N" in model:
        structure["N"] = positive_int(model["N"], "model.N", most=MAX_BLADES, what="blades")
    params_raw = mapping(model.get("params"), "model.params")
    overrides = {}
    for name, value in params_raw.items():
        path = f"model.params.{name}"
        if name not in PARAMETER_NAMES:
            hint = " (set it under grid or analyses.ode)" if name in INITIAL_CONDITIONS + ("Omega",) else suggest(name, PARAMETER_NAMES)
            raise ConfigError(path, f"unknown parameter{hint}")
        if name in BLADE_COEFFICIENTS and isinstance(value, list):
            overrides[name] = [number(v, f"{path}[{i}]") for i, v in enumerate(value)]
        else:
            overrides[name] = number(value, path)
    from .damper_data import model_units_table

    damper_data, gear_data = _table_data(model, structure.get("blade_damper", "hydraulic"), "", base_dir)
    tables = {}
    if damper_data is not None:
        tables["damper_table"] = model_units_table(damper_data)
    if gear_data is not None:
        for name in ("m_hx", "m_hz"):
            if name in overrides:
                raise ConfigError(f"model.params.{name}", f"model.gear_table is the landing gear's damper law: no "
                                  f"hydraulic {name} beside it (got {overrides[name]!r}); put it into the table, or "
                                  f"scale the table with s_g{name[-1]}")
        tables["gear_table"] = model_units_table(gear_data)
    try:
        base = PRESETS[preset](**structure, **tables, **overrides)
    except ValueError as err:
        raise _param_error(err, "model.params") from None
    for name in overrides:
        if not base.uses(name):
            raise ConfigError(f"model.params.{name}", unused_message(base, name))
    structure_out.update(N=base.N, blade_damper=base.blade_damper, geometry=base.geometry, fuselage=base.fuselage)
    _table_structure(structure_out, damper_data, gear_data)
    return preset, overrides, base


def _table_data(model: dict, blade_damper: str, physical_form: str, base_dir: str | None):
    """model.damper_table and model.gear_table read and checked (``damper_data.TableData``, None
    where not given), after the checks that a table goes with the blade-damper law."""
    from .damper_data import read_table

    kind = _TABLE_KINDS.get(blade_damper)
    if kind is None and "damper_table" in model:
        given = "blade_damper" in model
        raise ConfigError("model.damper_table", f"blade_damper {blade_damper!r}{'' if given else ' (the default)'} "
                          "takes no table: give model.blade_damper: tabulated (a force-velocity table) or "
                          "elastomeric (storage and loss stiffness against amplitude)")
    if kind is not None and "damper_table" not in model:
        what = ("rows (velocity, moment)" if kind == "blade" else
                "rows (amplitude, storage, loss) and the test frequency")
        raise ConfigError("model.damper_table", f"missing: blade_damper {blade_damper!r} takes its law from a table "
                          f"(file: a CSV file, or points: {what})")
    damper = read_table(model["damper_table"], "model.damper_table", kind, physical_form, base_dir) if kind else None
    gear = (read_table(model["gear_table"], "model.gear_table", "gear", physical_form, base_dir)
            if "gear_table" in model else None)
    return damper, gear


def _table_structure(structure_out: dict, damper_data, gear_data) -> None:
    for key, data in (("damper_table", damper_data), ("gear_table", gear_data)):
        if data is not None:
            structure_out[key] = data.as_mapping()


def _physical_model_section(model: dict, structure_out: dict, physical_out: dict | None, base_dir: str | None):
    """model.physical: the rotor from aircraft data in SI units (``gr_jax.physical``), its tables
    in SI units too (``damper_data.table_units``)."""
    from ..models.damper_tables import TWO_PI, ElastomerTable, ForceVelocityTable
    from ..physical import PhysicalError, check_physical, fuselage_form, has_pitch, params_from_checked

    for key in ("preset", "params"):
        if key in model:
            raise ConfigError(f"model.{key}", "cannot be given with model.physical (the model is given in SI units "
                              f"there; a parameter given both ways would be ambiguous): give one")
    physical = mapping(model["physical"], "model.physical")
    if not physical:
        raise ConfigError("model.physical", "is empty: give the rotor's data in SI units (N, blade_mass_moment, ...)")
    damper = choice(model["blade_damper"], BLADE_DAMPERS, "model.blade_damper") if "blade_damper" in model else None
    geometry = choice(model["geometry"], GEOMETRIES, "model.geometry") if "geometry" in model else "linear"
    try:
        checked = check_physical(physical, blade_damper=damper, gear_table="gear_table" in model)
    except PhysicalError as err:
        message = str(err).partition(": ")[2]
        if err.key == "blade_damper":
            raise ConfigError("model.blade_damper", message) from None
        if damper is not None and "does not use" in message:
            message += " (model.blade_damper)"
        raise ConfigError(f"model.physical.{err.key}", message) from None
    if "N" in model:
        n = positive_int(model["N"], "model.N", most=MAX_BLADES, what="blades")
        if n != checked["N"]:
            raise ConfigError("model.N", f"{n} differs from model.physical.N = {checked['N']}: give N once")
    if checked["N"] > MAX_BLADES:
        raise ConfigError("model.physical.N", f"must be at most {MAX_BLADES} blades, got {checked['N']}")
    fuselage = "roll_pitch" if has_pitch(physical) else "roll"
    if "fuselage" in model:
        given = choice(model["fuselage"], FUSELAGES, "model.fuselage")
        if given != fuselage:
            why = "pitch_* or hub_*_y keys" if fuselage == "roll_pitch" else "no pitch_* or hub_*_y key"
            raise ConfigError("model.fuselage", f"{given!r} differs from the fuselage of model.physical ({fuselage!r}: "
                              f"{why}); leave model.fuselage out")
    damper_data, gear_data = _table_data(model, checked["blade_damper"], fuselage_form(physical), base_dir)
    tables = {}
    if damper_data is not None:  # in SI units, converted by params_from_checked
        if damper_data.kind == "elastomer":
            tables["damper_table"] = ElastomerTable.from_points(
                damper_data.column("amplitude"), damper_data.column("storage"), damper_data.loss(),
                TWO_PI * damper_data.frequency, damper_data.source)
        else:
            tables["damper_table"] = ForceVelocityTable.from_points(
                damper_data.column("velocity"), damper_data.column("moment"), damper_data.source)
    if gear_data is not None:
        tables["gear_table"] = ForceVelocityTable.from_points(gear_data.column("velocity"), gear_data.column("moment"),
                                                              gear_data.source)
    try:
        base = params_from_checked(checked, geometry, **tables)
    except PhysicalError as err:  # one table for blades whose inertia or kappa differ
        raise ConfigError(f"model.physical.{err.key}", str(err).partition(": ")[2]) from None
    except ValueError as err:  # not expected after check_physical: a model value out of range
        raise ConfigError("model.physical", str(err)) from None
    structure_out.update(N=base.N, blade_damper=base.blade_damper, geometry=base.geometry, fuselage=base.fuselage)
    _table_structure(structure_out, damper_data, gear_data)
    if physical_out is not None:
        physical_out.update({k: plain(v) for k, v in physical.items()})
    return "", {}, base


def unused_message(params: RotorParams, name: str) -> str:
    if name in BLADE_COEFFICIENTS:
        used = ", ".join(DAMPER_COEFFICIENTS[params.blade_damper]) or "only n_b"
        return f"blade_damper {params.blade_damper!r} does not use {name} (it uses {used})"
    if name in ("s_gx", "s_gz") and params.gear_table is None:
        return "scales a gear damper table, and this rotor has no gear table (give model.gear_table)"
    if name in ("m_hx", "m_hz") and params.gear_table is not None:
        return (f"model.gear_table is the landing gear's damper law: no hydraulic {name} beside it; scale the "
                f"table with s_g{name[-1]}")
    return f"fuselage {params.fuselage!r} does not use {name} (it needs fuselage: roll_pitch)"


def parse_axis(name: str, raw, path: str) -> Axis:
    if isinstance(raw, list):
        if not raw:
            raise ConfigError(path, "the axis is empty: give at least one value")
        values = np.array([number(v, f"{path}[{i}]") for i, v in enumerate(raw)], dtype=float)
        _check_monotonic(values, path)
        return Axis(name, values, "list")
    if isinstance(raw, dict):
        check_keys(raw, _AXIS_KEYS, path)
        for key in ("start", "stop", "num"):
            if key not in raw:
                raise ConfigError(f"{path}.{key}", "missing (a range needs start, stop and num)")
        start = number(raw["start"], f"{path}.start")
        stop = number(raw["stop"], f"{path}.stop")
        num = positive_int(raw["num"], f"{path}.num", most=MAX_AXIS_VALUES, what="values per axis")
        spacing = choice(raw.get("spacing", "linear"), ("linear", "log"), f"{path}.spacing")
        if spacing == "log":
            for key, v in (("start", start), ("stop", stop)):
                if v <= 0:
                    raise ConfigError(f"{path}.{key}", f"a log-spaced axis needs values > 0, got {v!r}")
        if num > 1 and start == stop:
            raise ConfigError(path, f"start and stop are both {start!r}, so the {num} values are all equal: "
                              "give a stop other than start, or num: 1 for a single value")
        values = np.geomspace(start, stop, num) if spacing == "log" else np.linspace(start, stop, num)
        _check_monotonic(values, path)
        return Axis(name, values, spacing)
    if is_number(raw):
        return Axis(name, np.array([number(raw, path)]), "list")
    raise ConfigError(path, f"must be a list of values or a mapping {{start, stop, num}}, got {show(raw)}")


def _check_monotonic(values: np.ndarray, path: str) -> None:
    """An axis runs one way without repeats: plots, the boundary scan and the threshold columns
    read neighbouring values as neighbouring points (decreasing axes are fine)."""
    steps = np.diff(values)
    if steps.size == 0:
        return
    if np.any(steps == 0):
        i = int(np.flatnonzero(steps == 0)[0]) + 1
        raise ConfigError(f"{path}[{i}]", f"{float(values[i])!r} repeats the value before it ({path}[{i - 1}]): "
                          "remove the duplicate (an axis holds distinct values)")
    direction = np.sign(steps[0])
    if np.any(np.sign(steps) != direction):
        i = int(np.flatnonzero(np.sign(steps) != direction)[0]) + 1
        order = "increase" if direction > 0 else "decrease"
        raise ConfigError(f"{path}[{i}]", f"{float(values[i])!r} after {float(values[i - 1])!r} breaks the order: the "
                          f"values {order} until {path}[{i - 1}]; sort the axis (increasing or decreasing)")


def value_path(path: str, raw, index: int, num: int | None = None) -> str:
    """YAML path of value ``index`` of an axis: path[i] for a list; for a range path.start,
    path.stop, or path[i] for a value between them (``num``: the range's length)."""
    if isinstance(raw, list):
        return f"{path}[{index}]"
    if isinstance(raw, dict):
        if index == 0:
            return f"{path}.start"
        if num is None or index == num - 1:
            return f"{path}.stop"
        return f"{path}[{index}]"
    return path


def _grid_section(raw, base: RotorParams, physical: dict | None = None,
                  physical_axes: dict | None = None) -> tuple[Axis, ...]:
    grid = mapping(raw, "grid")
    axes = []
    for name, value in grid.items():
        path = f"grid.{name}"
        if name == "N":  # a contract name, but not an axis: checked first so it is not 'unknown'
            raise ConfigError(path, "the number of blades is structure, not a value: run one sweep per N (model.N)")
        if blade_target(str(name))[1] is not None:
            axes.append(_blade_axis(str(name), value, path, base, grid))
            continue
        if name not in GRID_NAMES and (axis := _physical_axis(name, value, path, base, physical, physical_axes)):
            if any(a.name == axis.name for a in axes) or axis.name in grid:
                raise ConfigError(path, f"moves {axis.name}, which grid.{axis.name} sweeps too: give one")
            axes.append(axis)
            continue
        if name not in GRID_NAMES:
            raise ConfigError(path, f"unknown parameter{suggest(name, GRID_NAMES)}; an axis is one of {', '.join(GRID_NAMES)}")
        axis = parse_axis(name, value, path)
        if name in PARAMETER_NAMES and not base.uses(name):
            raise ConfigError(path, unused_message(base, name))
        if name == "Omega" and np.any(axis.values <= 0):
            i = int(np.flatnonzero(axis.values <= 0)[0])
            raise ConfigError(value_path(path, value, i), f"rotor speeds must be > 0 Hz, got {float(axis.values[i])!r}")
        if name == "theta_z0" and not base.pitch:
            raise ConfigError(path, "fuselage 'roll' has no pitch disturbance (it needs fuselage: roll_pitch)")
        axes.append(axis)
    _check_grid_points(base, tuple(axes), grid)
    return tuple(axes)


def _blade_axis(name: str, value, path: str, base: RotorParams, grid: dict) -> Axis:
    """A grid axis on one blade's coefficient, ``n_b[0]``: that blade's values, the other blades
    keeping theirs (the model's)."""
    parameter, blade = blade_target(name)
    if parameter not in BLADE_COEFFICIENTS:
        hint = f"; an axis on one blade is one of {', '.join(b + '[k]' for b in BLADE_COEFFICIENTS)}"
        raise ConfigError(path, f"{parameter} is not a blade coefficient (one value per blade){hint}")
    if blade >= base.N:
        raise ConfigError(path, f"no blade {blade}: the rotor has N={base.N} blades, numbered 0 to {base.N - 1}")
    if not base.uses(parameter):
        raise ConfigError(path, unused_message(base, parameter))
    if parameter in grid:
        raise ConfigError(path, f"grid.{parameter} sets every blade's {parameter}, and this axis blade {blade}'s: "
                          "give one")
    return parse_axis(name, value, path)


def _physical_axis(name: str, value, path: str, base: RotorParams, physical: dict | None,
                   physical_axes: dict | None) -> Axis | None:
    """A grid axis named by a physical key (None for any other name). With model.physical, a key
    that moves exactly one model parameter becomes an axis on that parameter, its values
    converted (the other data held); ``physical_axes`` records {parameter: (key, values, unit)}
    for the file. Otherwise an error that says which model parameter to sweep."""
    from ..physical import AXIS_KEYS, MODEL_TARGETS, PHYSICAL_KEYS, PhysicalError, axis_to_model, check_physical

    if name not in PHYSICAL_KEYS:
        return None
    if not physical:
        target = MODEL_TARGETS[name][0] if name in AXIS_KEYS else None
        hint = f"sweep grid.{target}, which {name} maps onto (docs/model.md section 11)" if target else \
            "give the model in SI units (model.physical) to sweep the physical keys that move one model parameter"
        raise ConfigError(path, f"a physical key is a grid axis only with model.physical; {hint}")
    axis = parse_axis(name, value, path)
    checked = check_physical(physical, blade_damper=base.blade_damper)
    try:
        target, converted = axis_to_model(name, axis.values, checked)
    except PhysicalError as err:
        raise ConfigError(path, str(err).partition(": ")[2]) from None
    if physical_axes is not None and target in physical_axes:
        raise ConfigError(path, f"moves {target}, which grid.{physical_axes[target][0]} already sweeps: give one")
    if physical_axes is not None:
        physical_axes[target] = (name, axis.values.tolist(), PHYSICAL_KEYS[name][0])
    # A square-root map (P_x from a stiffness, nu0, omega_lag) does not keep a linear spacing.
    k = int(np.argmax(np.abs(axis.values)))
    linear_map = np.allclose(converted * axis.values[k], converted[k] * axis.values, rtol=1e-12, atol=0)
    spacing = axis.spacing if axis.spacing == "list" or axis.spacing == "log" or linear_map else "list"
    return Axis(target, converted, spacing)


def _check_grid_points(base: RotorParams, axes: tuple[Axis, ...], grid: dict) -> None:
    """Every grid point is a valid rotor: the conditions of ``parameters.first_violation`` over
    every combination of the parameter axes with model.params (not only each axis's ends: eps1
    and eps2 are each fine at their largest values, their product may not be).

    The axes are laid along their own dimensions and broadcast, so a condition costs as many
    operations as the combinations of the axes it reads (one million for a 1000 x 1000 grid).
    """
    n = len(axes)
    param_axes = {k: a for k, a in enumerate(axes) if blade_target(a.name)[0] in PARAMETER_NAMES}
    if not param_axes:
        return
    # Shape (axis 0, ..., axis n-1, blade): scalars and axes have one blade column, which stands
    # for every blade (an axis sets all blades alike); per-blade model.params keep N columns, and
    # an axis on one blade ("n_b[0]") replaces that blade's column along its dimension.
    values = {name: np.asarray(getattr(base, name), dtype=float).reshape((1,) * n + (-1,)) for name in PARAMETER_NAMES}
    for k, axis in param_axes.items():
        shape = [1] * (n + 1)
        shape[k] = axis.values.size
        name, blade = blade_target(axis.name)
        if blade is None:
            values[name] = axis.values.reshape(shape)
            continue
        current = values[name]
        full = np.broadcast_shapes(current.shape, tuple(shape[:-1]) + (base.N,))
        column = np.broadcast_to(current, full).copy()
        column[..., blade] = np.broadcast_to(axis.values.reshape(shape[:-1]), full[:-1])
        values[name] = column
    violation = first_violation(values, N=base.N, blade_damper=base.blade_damper, fuselage=base.fuselage,
                                gear_table=base.gear_table is not None)
    if violation is None:
        return
    index, at = offending_values(violation, values)
    involved = [k for k, a in param_axes.items() if blade_target(a.name)[0] in violation.names]

    def where(k: int) -> str:
        return value_path(f"grid.{axes[k].name}", grid[axes[k].name], index[k], axes[k].values.size)

    def shown(name: str) -> str:
        k = next((k for k in involved if blade_target(axes[k].name)[0] == name), None)
        return f"{name}={at[name]!r} ({where(k) if k is not None else 'model'})"

    label = "" if violation.names == (violation.label,) else f"{violation.label} "
    if len(involved) == 1:
        got = repr(at[violation.names[0]]) if len(violation.names) == 1 else ", ".join(map(shown, violation.names))
        raise ConfigError(where(involved[0]), label + violation.reason.format(got=got))
    got = ", ".join(map(shown, violation.names))
    names = " and ".join(f"grid.{axes[k].name}" for k in involved)
    raise ConfigError("grid", f"{label}{violation.reason.format(got=got)}: every combination of {names} must be a valid "
                      "rotor; narrow the axes")


def _analyses_section(raw, base: RotorParams, axes: tuple[Axis, ...]) -> dict[str, dict]:
    analyses = mapping(raw, "analyses")
    check_keys(analyses, ANALYSES, "analyses")
    if not analyses:
        raise ConfigError("analyses", "give at least one of linear, hb, ode, lyapunov")
    names = {a.name for a in axes}
    out: dict[str, dict] = {}
    for name, settings in analyses.items():
        path = f"analyses.{name}"
        settings = mapping(settings, path)
        if name in IDENTICAL_BLADE_ANALYSES:
            _require_identical_blades(base, path)
        if name in ("hb", "required") and base.N < 3:
            raise ConfigError("model.N", f"analyses.{name} needs N >= 3 blades (multiblade coordinates), got {base.N}")
        if name == "linear":
            check_keys(settings, _LINEAR_KEYS, path)
            out[name] = {}
            if "modes" in settings:
                out[name]["modes"] = boolean(settings["modes"], f"{path}.modes")
        elif name == "hb":
            check_keys(settings, _HB_KEYS, path)
            if base.geometry != "linear":
                raise ConfigError("model.geometry", f"analyses.hb is derived for geometry 'linear', got {base.geometry!r}")
            out[name] = hb_options(settings, path)
        elif name == "lyapunov":
            out[name] = _lyapunov_section(settings, path, base, names)
            _check_lyapunov_friction(out[name], path, base, axes)
        elif name == "threshold":
            out[name] = _threshold_section(settings, path, base, axes)
        elif name == "branches":
            out[name] = _branches_section(settings, path, base, axes)
        elif name == "required":
            out[name] = dict(settings)  # checked by _required_section, after the limits
        else:
            check_keys(settings, _ODE_KEYS, path)
            if base.N < 2:
                raise ConfigError("model.N", "analyses.ode needs N >= 2 blades (one blade is an unbalanced rotor the model omits)")
            ode: dict[str, Any] = _disturbances(settings, path, base, names)
            if "method" in settings:
                ode["method"] = choice(settings["method"], ("tsit5", "dopri5", "dopri8", "rk4"), f"{path}.method")
            if "precision" in settings:
                ode["precision"] = choice(settings["precision"], ("float64", "float32"), f"{path}.precision")
            for key in ("t_end", "window", "dt", "rtol", "atol", "sign_smoothing", "stick_band", "bound"):
                if key in settings:
                    ode[key] = number(settings[key], f"{path}.{key}", positive=True)
            if "max_steps" in settings:
                ode["max_steps"] = positive_int(settings["max_steps"], f"{path}.max_steps")
            if "samples" in settings:
                ode["samples"] = positive_int(settings["samples"], f"{path}.samples", most=MAX_SAMPLES,
                                               what="samples of the final window")
            if "history" in settings:
                ode["history"] = positive_int(settings["history"], f"{path}.history", most=MAX_SAMPLES,
                                               what="samples of a history")
                if ode["history"] < 2:
                    # The history is sampled uniformly from t = 0 to t_end, both ends included.
                    raise ConfigError(f"{path}.history", f"a history needs at least 2 samples (t = 0 and t_end), "
                                      f"got {ode['history']}")
                n_points = int(np.prod([len(a.values) for a in axes]))
                if n_points > MAX_HISTORY_POINTS:
                    raise ConfigError(f"{path}.history", f"time histories are kept for at most {MAX_HISTORY_POINTS} "
                                      f"grid points, the grid has {n_points}")
            try:
                options = integration_options(ode, gear_friction(base, axes))
                options.check_friction(base)
            except ValueError as err:
                raise _friction_error(_option_error(err, path), base) from None
            if options.dt is not None:
                _check_constant_step(options, base, axes, path)
            out[name] = ode
    return out


def _check_constant_step(options, base: RotorParams, axes: tuple[Axis, ...], path: str) -> None:
    """A constant step dt that the scheme integrates stably at every grid point.

    Beyond its stability bound an explicit Runge-Kutta scheme amplifies a mode by more than
    its physics every step: linearly stable rotors come out 'growing' or 'unbounded'. The step
    must keep dt |lambda| within ``analyses.step_stability.STEP_MARGIN`` of the bound (``stability_bound``) for the
    fastest linear mode of the grid (``fastest_linear_mode``).
    """
    dt, method = options.dt, options.method
    if dt > options.t_end:
        raise ConfigError(f"{path}.dt", f"a constant step longer than t_end ({options.t_end!r} s) never "
                          f"reaches it, got {dt!r}")
    if dt > options.window:
        raise ConfigError(f"{path}.dt", f"a constant step longer than the final window ({options.window!r} s) "
                          f"cannot sample it, got {dt!r}")
    rate, point = fastest_linear_mode(base, next(a.values for a in axes if a.name == "Omega"),
                                      {a.name: a.values for a in axes if a.name != "Omega"})
    bound = stability_bound(method)
    limit = STEP_MARGIN * bound / rate
    if dt > limit:
        where = ", ".join(f"{name}={value:.6g}" for name, value in point.items())
        raise ConfigError(f"{path}.dt", f"{method} with a constant step of {dt!r} s is unstable for the fastest "
                          f"linear mode, |lambda| = {rate:.4g} rad/s at {where}: dt |lambda| = {dt * rate:.3g} "
                          f"exceeds {STEP_MARGIN:g} x {bound:.3g} ({method}'s stability bound on the imaginary axis); "
                          f"use dt <= {_round_down(limit)} s")


def _round_down(x: float) -> float:
    """x > 0 rounded down to 2 significant digits (a step that stays below the limit)."""
    scale = 10.0 ** (math.floor(math.log10(x)) - 1)
    return round(math.floor(x / scale) * scale, 12)


#: Analyses that need identical blades everywhere: the threshold and the branches are
#: harmonic-balance solutions along a line of the grid, the required value and the worst case
#: over Omega search the multiblade growth rate. (Harmonic balance itself runs where the blades
#: are identical and reports the other points as not applicable; linear stability of
#: dissimilar blades is a Floquet analysis.)
IDENTICAL_BLADE_ANALYSES = ("threshold", "branches", "required")


def _require_identical_blades(base: RotorParams, path: str) -> None:
    try:
        require_equal_blades(base, path)
    except ValueError as err:
        name, _, message = str(err).partition(": ")
        raise ConfigError(f"model.params.{name}", f"{message}; give one value for all blades, or drop {path} "
                          "(analyses linear, hb, ode and lyapunov take per-blade values)") from None


def _disturbances(settings: dict, path: str, base: RotorParams, grid_names: set) -> dict:
    """The initial roll / pitch disturbances [rad] of an analysis that integrates in time."""
    out: dict[str, Any] = {}
    for key in ("theta_x0", "theta_z0"):
        if key in settings:
            if key in grid_names:
                raise ConfigError(f"{path}.{key}", f"also a grid axis (grid.{key}); set it in one place")
            if key == "theta_z0" and not base.pitch:
                raise ConfigError(f"{path}.{key}", "fuselage 'roll' has no pitch disturbance")
            out[key] = number(settings[key], f"{path}.{key}")
    return out


def _lyapunov_section(settings: dict, path: str, base: RotorParams, grid_names: set) -> dict:
    check_keys(settings, _LYAPUNOV_KEYS, path)
    if base.N < 2:
        raise ConfigError("model.N", "analyses.lyapunov needs N >= 2 blades")
    out: dict[str, Any] = _disturbances(settings, path, base, grid_names)
    for key in ("t_transient", "t_record", "dt", "renorm_interval", "sign_smoothing", "bound"):
        if key in settings:
            out[key] = number(settings[key], f"{path}.{key}", positive=True)
    if "n_blocks" in settings:
        out["n_blocks"] = positive_int(settings["n_blocks"], f"{path}.n_blocks")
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


def _check_lyapunov_friction(lyapunov: dict, path: str, base: RotorParams, axes) -> None:
    """The Lyapunov exponent of a rotor with dry friction (blade or gear, anywhere on the grid)
    needs a smoothed sign: the tangent equations do not linearise stick and slip."""
    from ..models.stick_slip import friction_elements

    if "sign_smoothing" not in lyapunov and friction_elements(base, gear_friction(base, axes)).any:
        raise ConfigError(f"{path}.sign_smoothing", "the Lyapunov exponent of a rotor with dry friction needs a "
                          "smoothed sign (the tangent of stick and slip is not linearised); give sign_smoothing, "
                          "e.g. 0.01 rad/s")


def _threshold_section(settings: dict, path: str, base: RotorParams, axes) -> dict:
    check_keys(settings, _THRESHOLD_KEYS, path)
    if base.N < 3 or base.geometry != "linear":
        raise ConfigError(path, "the threshold is compared with harmonic balance: it needs N >= 3 and geometry 'linear'")
    if len([a for a in axes if a.name != "theta_x0"]) > 2:
        raise ConfigError(path, "thresholds are computed per column of at most two axes besides theta_x0")
    out: dict[str, Any] = {}
    if "shape" in settings:
        out["shape"] = choice(settings["shape"], ("roll", "cycle"), f"{path}.shape")
    for key in ("lower", "upper", "t_end", "sign_smoothing", "stick_band"):
        if key in settings:
            out[key] = number(settings[key], f"{path}.{key}", positive=True)
    if "n_bisect" in settings:
        out["n_bisect"] = positive_int(settings["n_bisect"], f"{path}.n_bisect")
    lower, upper = out.get("lower", 0.05), out.get("upper", 2.0)
    if lower >= upper:
        raise ConfigError(f"{path}.upper", f"must be above lower ({lower!r}), got {upper!r}")
    if "stick_band" in out and "sign_smoothing" in out:
        # Checked here, not by IntegrationOptions: threshold_options lets the section's choice
        # replace the other one of the default options.
        raise ConfigError(f"{path}.stick_band", f"the stick band of exact friction does not apply with "
                          f"sign_smoothing={out['sign_smoothing']!r} (tanh(v / v_s) has no stick); give one of the two")
    try:
        threshold_options(out, gear_friction(base, axes)).check_friction(base)
    except ValueError as err:
        raise _friction_error(_option_error(err, path, _THRESHOLD_KEYS), base) from None
    return out


def _branches_section(settings: dict, path: str, base: RotorParams, axes) -> dict:
    check_keys(settings, _BRANCH_KEYS, path)
    if base.N < 3 or base.geometry != "linear":
        raise ConfigError(path, "branches are harmonic-balance solutions: they need N >= 3 and geometry 'linear'")
    if settings.get("parameter", "Omega") != "Omega":
        raise ConfigError(f"{path}.parameter", f"sweeps continue in Omega; got {settings['parameter']!r} "
                          "(continue in other parameters with gr_jax.analyses.continuation)")
    others = [a for a in axes if a.name != "Omega"]
    if any(blade_target(a.name)[1] is not None for a in others):
        raise ConfigError(path, "needs identical blades everywhere (branches are harmonic-balance solutions), but "
                          "a grid axis sets one blade's coefficient")
    if len(others) > 1 or (others and others[0].name not in PARAMETER_NAMES):
        raise ConfigError(path, "branches take a grid of Omega and at most one model parameter "
                          f"(one branch family per value); got axes {[a.name for a in axes]}")
    out: dict[str, Any] = {"parameter": "Omega"}
    for key in ("start_omega", "stop_omega", "start"):
        if key in settings:
            out[key] = number(settings[key], f"{path}.{key}", positive=True)
    if "max_points" in settings:
        out["max_points"] = positive_int(settings["max_points"], f"{path}.max_points")
        if out["max_points"] < 2:
            raise ConfigError(f"{path}.max_points", f"must be >= 2, got {out['max_points']}")
    return out


def _limits_section(raw, base: RotorParams, analyses: dict) -> dict[str, float]:
    """``limits``: the largest acceptable limit cycle, judged on harmonic balance."""
    limits = mapping(raw, "limits")
    check_keys(limits, tuple(LIMIT_NAMES), "limits")
    if not limits:
        raise ConfigError("limits", f"is empty: give one or more of {', '.join(LIMIT_NAMES)}")
    if "hb" not in analyses:
        raise ConfigError("limits", "limits are judged on the limit cycles of harmonic balance: add analyses.hb")
    if "pitch" in limits and not base.pitch:
        raise ConfigError("limits.pitch", "fuselage 'roll' has no pitch amplitude (it needs fuselage: roll_pitch)")
    return {name: number(limits[name], f"limits.{name}", positive=True) for name in LIMIT_NAMES if name in limits}


def _required_section(settings: dict, path: str, base: RotorParams, axes: tuple[Axis, ...],
                      limits: dict) -> dict[str, Any]:
    """``analyses.required``: the smallest value of a parameter in [lower, upper] that keeps the
    rotor linearly stable at every speed of the grid's Omega range (``sweep.required``)."""
    check_keys(settings, _REQUIRED_KEYS, path)
    for key in ("parameter", "lower", "upper"):
        if key not in settings:
            raise ConfigError(f"{path}.{key}", "missing (the required value needs parameter, lower and upper)")
    name = settings["parameter"]
    if not isinstance(name, str):
        raise ConfigError(f"{path}.parameter", f"must be a parameter name, got {show(name)}")
    if name not in REQUIRED_PARAMETERS:
        if name in PARAMETER_NAMES:
            raise ConfigError(f"{path}.parameter", f"{name} does not enter the linear stability (the linearisation keeps "
                              f"only {', '.join(REQUIRED_PARAMETERS)}), so no value of it is required for it")
        raise ConfigError(f"{path}.parameter", f"unknown parameter {name!r}{suggest(name, REQUIRED_PARAMETERS)}; "
                          f"one of {', '.join(REQUIRED_PARAMETERS)}")
    if not base.uses(name):
        raise ConfigError(f"{path}.parameter", unused_message(base, name))
    if any(a.name == name for a in axes):
        raise ConfigError(f"{path}.parameter", f"{name} is also a grid axis (grid.{name}); the required value is "
                          f"searched over [lower, upper]: remove grid.{name}")
    omega = next(a for a in axes if a.name == "Omega")
    if len(omega.values) < 2:
        raise ConfigError("grid.Omega", "the required value holds at every speed of the grid's Omega range: give at "
                          "least two rotor speeds")
    lower = number(settings["lower"], f"{path}.lower", nonnegative=True)
    upper = number(settings["upper"], f"{path}.upper", nonnegative=True)
    if lower >= upper:
        raise ConfigError(f"{path}.upper", f"must be above lower ({lower!r}), got {upper!r}")
    out: dict[str, Any] = {"parameter": name, "lower": lower, "upper": upper}
    if "num" in settings:
        out["num"] = positive_int(settings["num"], f"{path}.num", most=4096, what="values of the scan")
        if out["num"] < 2:
            raise ConfigError(f"{path}.num", f"the scan of [lower, upper] needs at least 2 values, got {out['num']}")
    if "spacing" in settings:
        out["spacing"] = choice(settings["spacing"], ("linear", "log"), f"{path}.spacing")
        if out["spacing"] == "log" and lower <= 0:
            raise ConfigError(f"{path}.lower", f"a log-spaced scan needs lower > 0, got {lower!r}")
    for value, key in ((lower, "lower"), (upper, "upper")):
        try:
            base.replace(**{name: value})
        except ValueError as err:
            raise ConfigError(f"{path}.{key}", str(err).partition(": ")[2] or str(err)) from None
    if "limits" in settings:
        out["limits"] = boolean(settings["limits"], f"{path}.limits")
        if out["limits"] and not limits:
            raise ConfigError(f"{path}.limits", "true needs the sweep's limits (lag_deg, roll, pitch) to judge the "
                              "limit cycles against: add limits (and analyses.hb)")
    return out


def _reduce_section(raw, axes: tuple[Axis, ...], analyses: dict) -> tuple[tuple[Axis, ...], Axis]:
    """``reduce``: the grid axis (Omega) over which the worst case is taken; the axes that remain
    and the reduced axis, whose values are the scan."""
    if not isinstance(raw, str):
        raise ConfigError("reduce", f"must name the grid axis to reduce over (Omega), got {show(raw)}")
    if raw not in {a.name for a in axes}:
        hint = suggest(raw, [a.name for a in axes])
        raise ConfigError("reduce", f"{raw!r} is not a grid axis{hint} (the grid has {', '.join(a.name for a in axes)})")
    if raw != "Omega":
        raise ConfigError("reduce", f"the worst case is taken over the rotor speed: reduce: Omega, got {raw!r}")
    omega = next(a for a in axes if a.name == "Omega")
    if len(omega.values) < 2:
        raise ConfigError("grid.Omega", "a reduction over Omega needs at least two rotor speeds (the scan it refines)")
    for name in analyses:
        if name not in REDUCIBLE_ANALYSES:
            raise ConfigError(f"analyses.{name}", f"has no worst case over Omega (reduce gives that of "
                              f"{', '.join(REDUCIBLE_ANALYSES)}): remove reduce or analyses.{name}")
    return tuple(a for a in axes if a.name != "Omega"), omega


def _boundaries_section(raw, axes: tuple[Axis, ...], analyses: dict, limits: dict) -> dict[str, Any]:
    """``boundaries``: the plane (two grid axes) and the kinds of boundary drawn in it."""
    if raw is True:
        raw = {}
    settings = mapping(raw, "boundaries")
    check_keys(settings, _BOUNDARY_KEYS, "boundaries")
    names = [a.name for a in axes]
    if "axes" in settings:
        plane = settings["axes"]
        if not isinstance(plane, list) or len(plane) != 2 or not all(isinstance(n, str) for n in plane):
            raise ConfigError("boundaries.axes", f"must name two grid axes, e.g. [Omega, n_b], got {show(plane)}")
        for i, n in enumerate(plane):
            if n not in names:
                raise ConfigError(f"boundaries.axes[{i}]", f"{n!r} is not a grid axis (the grid has {', '.join(names)})")
        if plane[0] == plane[1]:
            raise ConfigError("boundaries.axes[1]", f"the plane needs two different axes, got {plane[0]!r} twice")
    else:
        plane = [a.name for a in axes if len(a.values) > 1][:2]
        if len(plane) < 2:
            raise ConfigError("boundaries", "boundaries are lines in a plane of two grid axes with two values or more; "
                              f"the grid has {', '.join(names) or 'none'}")
    for i, n in enumerate(plane):
        if len(next(a for a in axes if a.name == n).values) < 2:
            raise ConfigError(f"boundaries.axes[{i}]", f"grid.{n} has one value: a boundary needs two or more")
    available = [k for k, need in BOUNDARY_KINDS.items() if need in analyses and (k != "limits" or limits)]
    if "kinds" in settings:
        kinds = settings["kinds"]
        if not isinstance(kinds, list) or not kinds:
            raise ConfigError("boundaries.kinds", f"must be a list of {', '.join(BOUNDARY_KINDS)}, got {show(kinds)}")
        for i, k in enumerate(kinds):
            path = f"boundaries.kinds[{i}]"
            choice(k, tuple(BOUNDARY_KINDS), path)
            if BOUNDARY_KINDS[k] not in analyses:
                raise ConfigError(path, f"the {k} boundary needs analyses.{BOUNDARY_KINDS[k]}")
            if k == "limits" and not limits:
                raise ConfigError(path, "the limits boundary needs limits (lag_deg, roll, pitch)")
    else:
        kinds = available
        if not kinds:
            raise ConfigError("boundaries", "no analysis of the sweep has a boundary: add analyses.linear, hb or threshold")
    out: dict[str, Any] = {"axes": list(plane), "kinds": list(dict.fromkeys(kinds))}
    if "threshold_levels" in settings:
        levels = settings["threshold_levels"]
        if not isinstance(levels, list) or not levels:
            raise ConfigError("boundaries.threshold_levels", f"must be a list of disturbances [rad], got {show(levels)}")
        out["threshold_levels"] = [number(v, f"boundaries.threshold_levels[{i}]", positive=True)
                                   for i, v in enumerate(levels)]
        if "threshold" not in out["kinds"]:
            raise ConfigError("boundaries.threshold_levels", "given, but no threshold boundary is drawn (it needs "
                              "analyses.threshold and the kind threshold)")
        if "theta_x0" in plane:
            raise ConfigError("boundaries.threshold_levels", "with theta_x0 in boundaries.axes the threshold boundary "
                              "is the threshold curve itself; levels are contours of the threshold over two other "
                              "axes: remove threshold_levels")
    return out


def hb_options(settings: dict, path: str) -> dict[str, Any]:
    """The options of harmonic balance (``limit_cycles``) from a mapping at ``path``: method (scan |
    seeds), n_scan, max_branches, n_modes, max_steps, rtol, atol, seed_amplitudes (a list; n_modes,
    max_steps and the seeds are the seeds method's). Shared by sweep and sizing files."""
    check_keys(settings, _HB_KEYS, path)
    hb: dict[str, Any] = {}
    # n_modes seeds from the eigenvalues of the coupled multiblade system: 6 with the roll
    # fuselage (8 with pitch); more no longer fit the seed array. max_branches is a trailing
    # dimension of every harmonic-balance dataset.
    limits = {"max_branches": (MAX_BRANCHES, "branches"),
              "n_modes": (6, "(the coupled system has 6 eigenvalues with the roll fuselage)"), "max_steps": (MAX_COUNT, "")}
    for key, (most, what) in limits.items():
        if key in settings:
            hb[key] = positive_int(settings[key], f"{path}.{key}", most=most, what=what)
    for key in ("rtol", "atol"):
        if key in settings:
            hb[key] = number(settings[key], f"{path}.{key}", positive=True)
    if "method" in settings:
        from ..analyses.harmonic_balance import HB_METHODS

        hb["method"] = choice(settings["method"], HB_METHODS, f"{path}.method")
    if "n_scan" in settings:
        hb["n_scan"] = positive_int(settings["n_scan"], f"{path}.n_scan", most=4096, what="whirl frequencies")
        if hb["n_scan"] < 8:
            raise ConfigError(f"{path}.n_scan", f"must be at least 8 whirl frequencies, got {show(settings['n_scan'])}")
    if "seed_amplitudes" in settings:
        seeds = settings["seed_amplitudes"]
        if not isinstance(seeds, list) or not seeds:
            raise ConfigError(f"{path}.seed_amplitudes", f"must be a non-empty list of amplitudes, got {show(seeds)}")
        hb["seed_amplitudes"] = [number(v, f"{path}.seed_amplitudes[{i}]", positive=True) for i, v in enumerate(seeds)]
    return hb


#: Defaults of analyses.lyapunov (seconds; rad).
LYAPUNOV_DEFAULTS = {"t_transient": 100.0, "t_record": 200.0, "dt": 0.005, "renorm_interval": 0.05, "n_blocks": 10}


def _option_error(err: ValueError, path: str, keys: Sequence[str] = _ODE_KEYS) -> ConfigError:
    """Re-home an ``IntegrationOptions`` error ('name: message') under the YAML path of its key
    (one of ``keys``, the section's), or of the section."""
    name, _, message = str(err).partition(": ")
    yaml_name = {"n_samples": "samples"}.get(name, name)
    if yaml_name in keys:
        return ConfigError(f"{path}.{yaml_name}", message)
    return ConfigError(path, str(err))


def _friction_error(err: ConfigError, base: RotorParams) -> ConfigError:
    """A sweep's words for a stick band on a rotor without friction elements: the gear's friction
    is decided from the model and the grid together (``gear_friction``)."""
    message = str(err)[len(err.path) + 2:]
    if err.path.endswith(".stick_band") and message.endswith("has no friction element"):
        names = "m_dx and m_dz are" if base.pitch else "m_dx is"
        return ConfigError(err.path, f"{message}, and {names} 0 in model.params and on the grid")
    return err


def nonzero_coefficients(base: RotorParams, axes: Sequence[Axis], names: Sequence[str]) -> tuple[str, ...]:
    """Those of ``names`` that are non-zero somewhere on the grid (in the model or on an axis)."""
    out = []
    for name in names:
        values = [np.asarray(getattr(base, name))] + [np.asarray(a.values) for a in axes if a.name == name]
        if any(bool(np.any(v != 0)) for v in values):
            out.append(name)
    return tuple(out)


def gear_friction(base: RotorParams, axes: Sequence[Axis]) -> bool:
    """Whether a sweep's rotors have dry friction in the gear somewhere on the grid (m_dx, or m_dz
    with pitch, non-zero in the model or on an axis): its stick-slip elements are then integrated."""
    names = ("m_dx", "m_dz") if base.pitch else ("m_dx",)
    values = [np.asarray(getattr(base, n)) for n in names]
    values += [np.asarray(a.values) for a in axes if a.name in names]
    return any(bool(np.any(v != 0)) for v in values)


def integration_options(ode: dict, gear: bool | None = None):
    """The time-integration options of an ``analyses.ode`` section; gear: whether the gear's dry
    friction sticks and slips (``gear_friction``; None leaves it to the rotor's values)."""
    from ..analyses.time_integration import IntegrationOptions

    kwargs = {k: v for k, v in ode.items() if k not in ("theta_x0", "theta_z0", "samples", "history")}
    if gear is not None:
        kwargs["gear_friction"] = gear
    if "samples" in ode:
        kwargs["n_samples"] = ode["samples"]
    if "max_steps" in kwargs:
        kwargs["max_steps"] = int(kwargs["max_steps"])
    return IntegrationOptions(**kwargs)


def threshold_options(threshold: dict, gear: bool | None = None):
    """The time-integration options of an ``analyses.threshold`` section: the default options of
    threshold work (``analyses.thresholds.THRESHOLD_OPTIONS``) with the section's t_end and its
    choice of friction model: stick_band (exact friction; the default's sign_smoothing dropped)
    or sign_smoothing (the default's stick_band dropped); gear as in ``integration_options``."""
    import dataclasses

    from ..analyses.thresholds import THRESHOLD_OPTIONS

    fields = {f.name: getattr(THRESHOLD_OPTIONS, f.name) for f in dataclasses.fields(THRESHOLD_OPTIONS)}
    if "t_end" in threshold:
        fields["t_end"] = threshold["t_end"]
        fields["window"] = min(fields["window"], threshold["t_end"])
    if "stick_band" in threshold:
        fields.update(stick_band=threshold["stick_band"], sign_smoothing=None)
    if "sign_smoothing" in threshold:
        fields.update(sign_smoothing=threshold["sign_smoothing"], stick_band=None)
    if gear is not None:
        fields["gear_friction"] = gear
    return type(THRESHOLD_OPTIONS)(**fields)


#: The friction models a sweep's time integration may use (``friction_attributes``).
FRICTION_MODELS = ("stick_slip", "smoothed", "none")


def friction_attributes(options, params: RotorParams) -> dict[str, Any]:
    """What a sweep's output says about its dry friction: ``friction`` (one of FRICTION_MODELS:
    "stick_slip", exact stick and slip of every friction element, ``models.stick_slip``;
    "smoothed", tanh(v / v_s) in place of sign(v); "none", the rotor has no friction element),
    with ``stick_band`` eta [rad/s] for stick_slip and ``sign_smoothing`` v_s [rad/s] for smoothed.

    options: the ``IntegrationOptions`` of the analysis (with its gear_friction decided, as
    ``integration_options`` / ``threshold_options`` give them); params: the base rotor."""
    from ..analyses.time_integration import DEFAULT_STICK_BAND
    from ..models.stick_slip import friction_elements

    if options.stick_slip_elements(params) is not None:
        band = DEFAULT_STICK_BAND if options.stick_band is None else options.stick_band
        return {"friction": "stick_slip", "stick_band": float(band)}
    if options.sign_smoothing is not None and friction_elements(params, options.gear_friction).any:
        return {"friction": "smoothed", "sign_smoothing": float(options.sign_smoothing)}
    return {"friction": "none"}


def ode_friction(spec: SweepSpec) -> dict[str, Any]:
    """``friction_attributes`` of the sweep's analyses.ode (the attributes of its /ode group)."""
    return friction_attributes(integration_options(spec.analyses["ode"], gear_friction(spec.base_params, spec.axes)),
                               spec.base_params)


def lyapunov_friction(spec: SweepSpec) -> dict[str, Any]:
    """The friction model of the sweep's analyses.lyapunov (the attributes of its /lyapunov
    group): "smoothed" with its sign_smoothing [rad/s] where the rotor has a friction element
    (validation requires the smoothing there), else "none"."""
    from ..models.stick_slip import friction_elements

    if friction_elements(spec.base_params, gear_friction(spec.base_params, spec.axes)).any:
        return {"friction": "smoothed", "sign_smoothing": float(spec.analyses["lyapunov"]["sign_smoothing"])}
    return {"friction": "none"}


def threshold_friction(spec: SweepSpec) -> dict[str, Any]:
    """``friction_attributes`` of the sweep's analyses.threshold (its bisection's trajectories)."""
    return friction_attributes(threshold_options(spec.analyses["threshold"], gear_friction(spec.base_params, spec.axes)),
                               spec.base_params)


# --------------------------------------------------------------------------------------------
# Entry points


SWEEP_FILE = "a sweep file is a mapping with model, grid, analyses and output"


def parse_spec(text: str, *, source: str = "<config>", base_dir: str | None = None) -> SweepSpec:
    """Validate the YAML text of a sweep; raise ``ConfigError`` naming the first bad path.
    ``source`` says where the text came from; the messages leave it to the caller to name it.
    base_dir: the folder a damper table's ``file`` is read from (None: the working folder)."""
    return spec_from_mapping(read_yaml_mapping(text, SWEEP_FILE), text, base_dir=base_dir)


def spec_from_mapping(raw: dict, text: str, *, base_dir: str | None = None) -> SweepSpec:
    """Validate a sweep read from YAML (``raw``; ``text`` its source, kept in the spec)."""
    return _validate(raw, text, output_required=True, base_dir=base_dir)


def _validate(raw: dict, text: str, *, output_required: bool, base_dir: str | None = None) -> SweepSpec:
    """The one validation of a sweep mapping of plain values (both front ends); ``ConfigError``
    names the first bad path. output_required: False lets a Python-built spec have no output."""
    check_keys(raw, _TOP_KEYS, "")
    for key in ("model", "analyses") + (("output",) if output_required else ()):
        if key not in raw:
            raise ConfigError(key, "missing (a sweep needs model, grid, analyses and output)")
    structure: dict[str, Any] = {}
    physical: dict[str, Any] = {}
    physical_axes: dict[str, Any] = {}
    preset, overrides, base = model_section(raw["model"], structure, physical, base_dir=base_dir)
    axes = _grid_section(raw.get("grid"), base, physical, physical_axes)
    if "Omega" not in {a.name for a in axes}:
        raise ConfigError("grid.Omega", "missing: every sweep needs rotor speeds (a list, one value, or {start, stop, num})")
    analyses = _analyses_section(raw["analyses"], base, axes)
    samples = drawn = None
    if "samples" in raw:
        (samples, drawn), axes = _samples_section(raw["samples"], base, axes, analyses, raw, physical)
    limits = _limits_section(raw["limits"], base, analyses) if "limits" in raw else {}
    if "required" in analyses:
        analyses["required"] = _required_section(analyses["required"], "analyses.required", base, axes, limits)
    axes, reduced = _reduce_section(raw["reduce"], axes, analyses) if "reduce" in raw else (axes, None)
    boundaries = _boundaries_section(raw["boundaries"], axes, analyses, limits) if "boundaries" in raw else {}
    output = raw.get("output", "")
    if "output" in raw:
        if not isinstance(output, str) or not output.strip():
            raise ConfigError("output", f"must be a file path, got {show(output)}")
        if not output.endswith((".h5", ".hdf5")):
            raise ConfigError("output", f"must end in .h5 or .hdf5, got {output!r}")
    plots_raw = raw.get("plots", [])
    if not isinstance(plots_raw, list):
        raise ConfigError("plots", f"must be a list of plot kinds, got {show(plots_raw)}")
    aliases = {key: target for target, (key, _, _) in physical_axes.items()}
    if reduced is not None:
        _reduced_plots(plots_raw)
    plots = tuple(_plot_entry(k, f"plots[{i}]", axes, analyses, aliases) for i, k in enumerate(plots_raw))
    _coleman_needs_modes(plots, analyses)
    if reduced is not None:
        _reduced_needs(analyses)
    run = mapping(raw.get("run"), "run")
    check_keys(run, _RUN_KEYS, "run")
    chunk_size = positive_int(run["chunk_size"], "run.chunk_size") if "chunk_size" in run else DEFAULT_CHUNK_SIZE
    max_file_size = (parse_file_size(run["max_file_size"], "run.max_file_size") if "max_file_size" in run
                     else DEFAULT_MAX_FILE_SIZE)
    title = raw.get("title", "")
    if not isinstance(title, str):
        raise ConfigError("title", f"must be a string, got {show(title)}")
    spec = SweepSpec(structure=structure, preset=preset, overrides=overrides, axes=axes, analyses=analyses,
                     output=output, plots=plots, chunk_size=chunk_size, chunk_size_given="chunk_size" in run,
                     max_file_size=max_file_size, text=text, title=title, base_params=base, physical=physical,
                     physical_axes=physical_axes, reduced=reduced, limits=limits, boundaries=boundaries,
                     samples=samples)
    if drawn is not None:  # drawn once, for the validity check; the spec keeps them
        object.__setattr__(spec, "_drawn", drawn)
    _check_dissimilar_blades(spec)
    return spec


def _check_dissimilar_blades(spec: SweepSpec) -> None:
    """What a sweep whose blades may differ cannot do: the analyses built on the multiblade
    equations or on one lag amplitude of all blades (``IDENTICAL_BLADE_ANALYSES``, the
    multiblade modes, the worst case over Omega, the linear boundaries)."""
    reason = spec.floquet_reason  # blades that may differ, or N < 3: no multiblade equations
    if not reason:
        return
    if spec.analyses.get("linear", {}).get("modes"):
        raise ConfigError("analyses.linear.modes", f"the multiblade modes need the multiblade equations, but {reason}; "
                          "drop modes (the Floquet analysis gives the growth rate and the critical frequency)")
    if spec.reduced is not None:
        raise ConfigError("reduce", f"the worst case over Omega searches the multiblade growth rate, but {reason}")
    if spec.boundaries:
        raise ConfigError("boundaries", f"the boundaries are traced on the multiblade and harmonic-balance results, "
                          f"but {reason}")
    dissimilar = spec._dissimilar_reason()
    for name in IDENTICAL_BLADE_ANALYSES if dissimilar else ():
        if name in spec.analyses:
            raise ConfigError(f"analyses.{name}", f"needs identical blades everywhere, but {dissimilar}; drop it or "
                              "make the blades equal")


#: The axis of a Monte Carlo sweep's samples: the grid's last axis, the sample index.
SAMPLE_AXIS = "sample"
#: Analyses and sections a Monte Carlo sweep cannot have (each is a search over the grid's
#: axes, not a per-sample result).
_NOT_WITH_SAMPLES = ("threshold", "branches", "required")


def _samples_section(raw, base: RotorParams, axes: tuple[Axis, ...], analyses: dict, top: dict,
                     physical: dict) -> tuple[tuple[Any, dict], tuple[Axis, ...]]:
    """The ``samples`` section (``sweep.samples``) and its draws, checked against the model, and
    the grid with the sample axis appended."""
    from .samples import samples_section

    for key in ("reduce", "boundaries"):
        if key in top:
            raise ConfigError("samples", f"cannot be combined with {key} (a Monte Carlo sweep summarises each "
                              "grid point over its samples)")
    for name in _NOT_WITH_SAMPLES:
        if name in analyses:
            raise ConfigError("samples", f"cannot be combined with analyses.{name}; run it in a sweep of its own")
    if physical:
        raise ConfigError("samples", "draws model parameters: give the model in model.params (a preset) to sample "
                          "its coefficients")
    parameters = [name for name in PARAMETER_NAMES if base.uses(name)]
    samples = samples_section(raw, N=base.N, parameters=parameters,
                              blade_parameters=[n for n in BLADE_COEFFICIENTS if base.uses(n)],
                              nonnegative=NONNEGATIVE, positive=POSITIVE, path="samples")
    names = {a.name for a in axes}
    for d in samples.distributions:
        path = f"samples.distributions.{d.target}"
        clash = [a for a in names if blade_target(a)[0] == d.parameter and
                 (d.blade is None or blade_target(a)[1] in (None, d.blade))]
        if clash:
            raise ConfigError(path, f"grid.{clash[0]} sweeps it too: a parameter is drawn or on the grid, not both")
    from .samples import draw_samples

    drawn = draw_samples(samples, base.N)
    _check_draws(base, samples, drawn)
    return (samples, drawn), tuple(axes) + (Axis(SAMPLE_AXIS, np.arange(samples.n, dtype=float), "list"),)


def _check_draws(base: RotorParams, samples, drawn: dict[str, np.ndarray]) -> None:
    """Every sample is a valid rotor with the model's other values (``parameters.first_violation``
    on the draws), else an error naming the distribution and how many draws break the rule."""
    n = samples.n
    # Only the drawn parameters and the couplings their products involve: the model's other values
    # are valid already, and a million samples of every parameter would not fit in memory.
    names = {d.parameter for d in samples.distributions} | {"eps1", "eps2", "eps3"}
    values = {name: np.asarray(getattr(base, name), dtype=float).reshape(1, -1) for name in names}
    source = {}
    for d in samples.distributions:
        draws = np.asarray(drawn[d.target], dtype=float)
        column = values[d.parameter]
        if d.blade is not None:
            column = np.broadcast_to(column, (n, column.shape[1])).copy()
            column[:, d.blade] = draws
        elif d.per_blade:
            column = draws.reshape(n, base.N)
        else:
            column = draws.reshape(n, 1)
        values[d.parameter] = column
        source[d.parameter] = d.target
    violation = first_violation(values, N=base.N, blade_damper=base.blade_damper, fuselage=base.fuselage,
                                gear_table=base.gear_table is not None)
    if violation is None:
        return
    drawn_names = [name for name in violation.names if name in source]
    index, at = offending_values(violation, values)
    bad = int(np.count_nonzero(np.any(violation.mask.reshape(n, -1), axis=-1)))
    got = ", ".join(f"{k}={v!r}" for k, v in at.items())
    where = f"samples.distributions.{source[drawn_names[0]]}" if drawn_names else "samples"
    raise ConfigError(where, f"{bad} of {n} draws break '{violation.label}: {violation.reason.format(got=got)}' "
                      f"(first: sample {index[0]}); narrow or truncate the distribution (lower / upper)")


_PLOT_OPTION_KEYS = ("kind", "x", "y", "curves", "panels", "select", "units")

#: The frequency units a coleman plot can be drawn in (``plots.coleman.UNIT_FACTORS``).
COLEMAN_UNITS = ("Hz", "rad/s")


#: What each plot kind draws from: the analyses whose datasets it reads (any one of a tuple of
#: alternatives; ode.history: analyses.ode with a history). ``map`` reads map/regime, which every
#: sweep writes, but it needs a 2-D grid.
PLOT_NEEDS: dict[str, tuple[tuple[str, ...], ...]] = {
    "amplitude": (("hb", "ode"),),
    "growth_rate": (("linear",),),
    "map": (),
    "hb_vs_ode": (("hb",), ("ode",)),
    "time_history": (("ode.history",),),
    "phase_plane": (("ode.history",),),
    "spectrum": (("ode.history",),),
    "lyapunov": (("lyapunov",),),
    "bifurcation": (("branches",),),
    "coleman": (("linear",),),
    "required": (("required",),),
    "probability": (("linear", "hb", "ode"),),
    "quantiles": (("hb", "ode"),),
}
assert tuple(PLOT_NEEDS) == PLOT_KINDS


def _coleman_needs_modes(plots: tuple, analyses: dict) -> None:
    """A coleman plot draws every mode: it turns ``analyses.linear.modes`` on, unless the sweep
    said ``modes: false`` (an error naming the plot)."""
    for i, entry in enumerate(plots):
        kind = entry if isinstance(entry, str) else entry[0]
        if kind != "coleman":
            continue
        if analyses["linear"].get("modes") is False:
            raise ConfigError(f"plots[{i}]", "a coleman plot draws every linear mode: it needs analyses.linear.modes "
                              "(true, the default with this plot), not false")
        analyses["linear"]["modes"] = True


def _plot_entry(entry, path: str, axes: tuple[Axis, ...], analyses: dict, aliases: dict | None = None):
    """A plot kind, or a mapping {kind, x, y, curves, panels, select} choosing how the grid is drawn
    (``y`` for maps; ``curves`` and ``panels`` for line plots; ``select`` fixes axes at a value).
    aliases: physical key -> the model parameter its grid axis runs as (a grid axis on a physical
    key); the plot options may name either, and a selected value of such an axis is in the
    physical key's unit, as the plots draw it."""
    aliases = aliases or {}
    if isinstance(entry, str):
        kind = choice(entry, PLOT_KINDS, path)
        _check_plot_needs(kind, {}, path, axes, analyses)
        return kind
    if not isinstance(entry, dict):
        raise ConfigError(path, f"must be a plot kind or a mapping with 'kind', got {show(entry)}")
    check_keys(entry, _PLOT_OPTION_KEYS, path)
    if "kind" not in entry:
        raise ConfigError(f"{path}.kind", "missing")
    kind = choice(entry["kind"], PLOT_KINDS, f"{path}.kind")
    names = [a.name for a in axes]
    options = {}
    for key in ("x", "y", "curves", "panels"):
        if key in entry:
            given = aliases.get(entry[key], entry[key])
            options[key] = choice(given, tuple(names) + tuple(aliases), f"{path}.{key}")
    if "select" in entry:
        select = mapping(entry["select"], f"{path}.select")
        for name, value in select.items():
            choice(name, tuple(names) + tuple(aliases), f"{path}.select")
            options.setdefault("select", {})[aliases.get(name, name)] = number(value, f"{path}.select.{name}")
        if len(select) == len(names):
            raise ConfigError(f"{path}.select", "fixes every grid axis; keep at least one to draw along")
    if "units" in entry:
        if kind != "coleman":
            raise ConfigError(f"{path}.units", f"only a coleman plot takes units, this is a {kind} plot")
        options["units"] = choice(entry["units"], COLEMAN_UNITS, f"{path}.units")
    _check_plot_needs(kind, options, path, axes, analyses)
    return (kind, options)


def _reduced_plots(plots_raw: list) -> None:
    """A sweep reduced over Omega keeps no Omega axis: refuse a plot that draws along it."""
    for i, entry in enumerate(plots_raw):
        if (entry.get("kind") if isinstance(entry, dict) else entry) == "coleman":
            raise ConfigError(f"plots[{i}]", "a coleman plot draws along Omega, which reduce: Omega takes the worst "
                              "case over: remove reduce or the plot")


def _reduced_needs(analyses: dict) -> None:
    """A sweep reduced over Omega keeps no Omega axis: refuse modes followed along it."""
    if analyses.get("linear", {}).get("modes"):
        raise ConfigError("analyses.linear.modes", "follows every mode along Omega, which reduce: Omega takes the "
                          "worst case over: remove reduce or modes")


def _check_plot_needs(kind: str, options: dict, path: str, axes: tuple[Axis, ...], analyses: dict) -> None:
    """Refuse a plot the sweep cannot draw (it would fail after the run, its results written)."""
    have = set(analyses) | ({"ode.history"} if "history" in analyses.get("ode", {}) else set())
    for alternatives in PLOT_NEEDS[kind]:
        if not have & set(alternatives):
            wanted = " or ".join(f"analyses.{a}" for a in alternatives)
            if alternatives == ("ode.history",):
                wanted = "analyses.ode.history (time histories kept at the grid points)"
            raise ConfigError(path, f"a {kind} plot needs {wanted}, which this sweep does not run")
    from ..plot_kinds import MAX_QUANTILE_COLUMNS, SAMPLE_PLOT_KINDS

    names = [a.name for a in axes]
    if kind in SAMPLE_PLOT_KINDS:
        if SAMPLE_AXIS not in names:
            raise ConfigError(path, f"a {kind} plot needs a samples section (it draws a Monte Carlo sweep's "
                              "summaries over its samples)")
        for key in ("y", "panels"):
            if key in options:
                raise ConfigError(f"{path}.{key}", f"a {kind} plot draws along x with curves; it takes no {key}")
        for key in ("x", "curves"):
            if options.get(key) == SAMPLE_AXIS:
                raise ConfigError(f"{path}.{key}", f"a {kind} plot summarises over the samples: {key} must be "
                                  f"another grid axis than {SAMPLE_AXIS}")
        if SAMPLE_AXIS in options.get("select", {}):
            raise ConfigError(f"{path}.select", f"a {kind} plot summarises over the samples: it cannot fix "
                              f"{SAMPLE_AXIS}")
        drawn = [n for n in names if n != SAMPLE_AXIS and n not in options.get("select", {})]
        if len(drawn) > 2:
            raise ConfigError(path, f"a {kind} plot draws along x with one curve per value of one more axis, this "
                              f"grid has {', '.join(drawn)} besides {SAMPLE_AXIS}; fix the others with select")
        x = options.get("x", "Omega" if "Omega" in drawn else drawn[0])
        curves = options.get("curves", next((n for n in drawn if n != x), None))
        n_curves = len(next(a.values for a in axes if a.name == curves)) if curves else 1
        if kind == "quantiles" and n_curves > MAX_QUANTILE_COLUMNS:
            raise ConfigError(path, f"a quantiles plot draws one column per value of {curves}, at most "
                              f"{MAX_QUANTILE_COLUMNS}, this grid has {n_curves}; fix it with select")
    if kind == "coleman":
        _check_coleman_axes(options, path, axes)
    if kind == "required":
        _check_required_axes(options, path, axes)
    if kind == "map":
        drawn = [a.name for a in axes if a.name not in options.get("select", {})]
        if len(drawn) != 2:
            raise ConfigError(path, f"a map plot needs a 2-D grid, this one draws {len(drawn)} axes ({', '.join(drawn)})"
                              + ("; fix the others with select" if len(drawn) > 2 else ""))


def _check_required_axes(options: dict, path: str, axes: tuple[Axis, ...]) -> None:
    """A required plot draws the required value along an axis besides Omega (x), one curve per
    value of one more (curves)."""
    for key in ("y", "panels"):
        if key in options:
            raise ConfigError(f"{path}.{key}", f"a required plot draws along x with curves; it takes no {key}")
    for key in ("x", "curves"):
        if options.get(key) == "Omega":
            raise ConfigError(f"{path}.{key}", "the required value holds over the whole Omega range: "
                              f"{key} must be another grid axis")
    select = options.get("select", {})
    others = [a.name for a in axes if a.name != "Omega" and a.name not in select and len(a.values) > 1]
    if not others:
        raise ConfigError(path, "a required plot draws along a grid axis besides Omega with two or more values; "
                                "the grid has none")
    drawn = {options.get("x", others[0])} | ({options["curves"]} if "curves" in options else set(others[1:2]))
    left = [n for n in others if n not in drawn]
    if left:
        raise ConfigError(path, f"a required plot draws x and one curve per value of one more axis; fix "
                                f"{', '.join(left)} with select")


def _check_coleman_axes(options: dict, path: str, axes: tuple[Axis, ...]) -> None:
    """A coleman plot draws along Omega, one panel per value of at most one other axis."""
    for key in ("x", "y", "curves"):
        if key in options and not (key == "x" and options[key] == "Omega"):
            raise ConfigError(f"{path}.{key}", "a coleman plot draws along Omega (one panel per value of one other "
                                               "axis: panels); it takes no " + key)
    select = options.get("select", {})
    if "Omega" in select:
        raise ConfigError(f"{path}.select", "a coleman plot needs the Omega axis to draw along; do not fix it")
    others = [a for a in axes if a.name != "Omega" and a.name not in select]
    if options.get("panels") == "Omega":
        raise ConfigError(f"{path}.panels", "a coleman plot draws along Omega; panels must be another axis")
    if len(others) > 1:
        raise ConfigError(path, f"a coleman plot draws one panel per value of one axis besides Omega, this grid "
                                f"has {', '.join(a.name for a in others)}; fix the others with select")
    if others and len(others[0].values) > MAX_PANELS:
        raise ConfigError(path, f"a coleman plot draws one panel per value of {others[0].name}: "
                                f"{len(others[0].values)} values, at most {MAX_PANELS}; fix it with select")


def sweep_spec(model, grid, analyses, *, output: str | None = None, plots=(), title: str = "",
               run: dict | None = None) -> SweepSpec:
    """A sweep built from Python objects, validated exactly as a sweep file is.

    model: a ``RotorParams`` (one rotor: its structure N, blade_damper, geometry, fuselage, and
        every value that differs from the Tang & Dowell 1986 preset of that structure), or the
        mapping of a sweep file's ``model`` section ({preset, blade_damper, N, params: {...}}).
    grid: {axis name: values}, the values a 1-D array or list, one number, or a range mapping
        {start, stop, num, spacing}; Omega [Hz] is required; the names are ``GRID_NAMES``.
    analyses: {analysis: settings} as in a sweep file ({"linear": {}, "hb": {"max_branches": 4}}).
    output: the HDF5 path ``run_sweep`` writes by default (None: none; give ``run_sweep`` one).
    plots: plot kinds, or mappings {kind, x, y, curves, panels, select}; title: the file's title.
    run: {chunk_size, max_file_size}.

    numpy arrays and scalars become lists and Python numbers, tuples lists; then the mapping goes
    through the checks of ``parse_spec``, so an error is the same ``ConfigError`` with the same
    YAML path (``grid.Omega[2]: ...``). The spec's ``text`` is the YAML dump of that mapping
    (``sweep_mapping``): ``parse_spec(spec.text)`` gives an equal spec with the same
    ``content_hash`` when ``output`` is given (a sweep file needs one).
    """
    raw = sweep_mapping(model, grid, analyses, output=output, plots=plots, title=title, run=run)
    return _validate(raw, mapping_text(raw), output_required=False)


def sweep_mapping(model, grid, analyses, *, output: str | None = None, plots=(), title: str = "",
                  run: dict | None = None) -> dict[str, Any]:
    """The sweep-file mapping of ``sweep_spec``'s arguments, in plain YAML values (not validated):
    keys title, model, grid, analyses, output, plots, run, each only where given."""
    raw: dict[str, Any] = {}
    if title:
        raw["title"] = title
    raw["model"] = model_mapping(model) if isinstance(model, RotorParams) else plain(model)
    raw["grid"] = plain(grid)
    raw["analyses"] = plain(analyses)
    if output is not None:
        raw["output"] = plain(output)
    plots = plain(plots)
    if plots:
        raw["plots"] = [dict(kind=p[0], **p[1]) if isinstance(p, list) and len(p) == 2 and isinstance(p[1], dict)
                        else p for p in plots]
    if run is not None:
        raw["run"] = plain(run)
    return raw


def mapping_text(raw: dict) -> str:
    """The YAML text of a sweep mapping of plain values (floats written so they read back exactly)."""
    import yaml

    return yaml.safe_dump(raw, sort_keys=False)


def plain(value):
    """``value`` in plain YAML values: numpy and JAX arrays become (nested) lists, numpy scalars
    Python numbers, tuples lists, mapping keys strings; anything else is left for the checks."""
    if isinstance(value, dict):
        return {str(k) if isinstance(k, np.str_) else k: plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray) or (hasattr(value, "__array__") and hasattr(value, "shape")
                                         and not isinstance(value, (str, bytes))):
        array = np.asarray(value)
        return array.item() if array.ndim == 0 else array.tolist()
    return value


def model_mapping(params: RotorParams) -> dict[str, Any]:
    """The ``model`` section of a sweep file for one rotor: the preset, the structure, and in
    ``params`` each value that differs from the preset of the same structure (a per-blade value
    whose blades are all equal as one number). Raises ``ConfigError`` at ``model.params.<name>``
    for a batched value (a sweep's model is one rotor: give the batch as grid axes)."""
    structure = {"blade_damper": params.blade_damper, "fuselage": params.fuselage, "geometry": params.geometry,
                 "N": int(params.N)}
    reference = tang_dowell_1986(**structure, damper_table=params.damper_table, gear_table=params.gear_table)
    overrides: dict[str, Any] = {}
    for name in PARAMETER_NAMES:
        value = np.asarray(getattr(params, name), dtype=float)
        blades = name in BLADE_COEFFICIENTS
        if value.ndim > 1 or (value.ndim == 1 and not (blades and value.shape == (params.N,))):
            raise ConfigError(f"model.params.{name}", f"a sweep's model is one rotor, got values of shape "
                              f"{value.shape}: give the values as a grid axis")
        if np.array_equal(*np.broadcast_arrays(value, np.asarray(getattr(reference, name), dtype=float))):
            continue
        if value.ndim == 1 and not np.all(value == value[0]):
            overrides[name] = value.tolist()
        else:
            overrides[name] = float(value.reshape(-1)[0])
    model: dict[str, Any] = {"preset": "tang_dowell_1986", **structure}
    if params.damper_table is not None or params.gear_table is not None:
        from .damper_data import table_mapping

        for key in ("damper_table", "gear_table"):
            if getattr(params, key) is not None:
                model[key] = table_mapping(getattr(params, key))
    if overrides:
        model["params"] = overrides
    return model


def load_spec(path: str) -> SweepSpec:
    """Read and validate a sweep file (``ConfigError`` messages do not name ``path``)."""
    text, raw = read_yaml_file(path, SWEEP_FILE, what="sweep file")
    return spec_from_mapping(raw, text, base_dir=os.path.dirname(os.path.abspath(path)))
