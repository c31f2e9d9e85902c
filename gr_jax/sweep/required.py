"""The required value of a parameter at every point of a sweep's grid but Omega, under /required.

``analyses.required: {parameter, lower, upper, num, spacing}``: at each point of the grid axes
other than Omega, the smallest value of ``parameter`` in [lower, upper] for which the rotor is
linearly stable at every speed of the grid's Omega range (``analyses.required.required_value``;
the speeds of the worst case are the grid's Omega values, or the reduced axis's where the sweep
is ``reduce: Omega``). With ``limits: true`` the value must also keep every harmonic-balance
limit cycle at every scan speed within the sweep's ``limits`` (options of ``analyses.hb``), and the
stage writes the limit ratio at the value. The stage's work items are those points (one item, dimension ``point``,
for a grid of Omega alone), a chunk of ``run.chunk_size`` rotors at a time.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from ..analyses.required import CANDIDATES, CYCLE_SCALE, NUM, RTOL, SPEED_RTOL, parameter_scan, required_value
from ..parameters import PARAMETER_NAMES
from ..results import REQUIRED
from ..storage import StageField
from ..units import UNITS
from .spec import SweepSpec
from .stages import Stage, stage_chunk_size


def required_speeds(spec: SweepSpec) -> np.ndarray:
    """The rotor speeds [Hz] of the worst case: the grid's Omega values (the reduced axis's)."""
    if spec.reduced is not None:
        return np.asarray(spec.reduced.values, dtype=float)
    return np.asarray(next(a for a in spec.axes if a.name == "Omega").values, dtype=float)


def _items(spec: SweepSpec) -> dict[str, np.ndarray]:
    others = [a for a in spec.axes if a.name != "Omega"]
    return {a.name: np.asarray(a.values) for a in others} if others else {"point": np.array([np.nan])}


def required_chunk(spec: SweepSpec, values: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The required values of a chunk of points ({axis name: (chunk,) values}, the grid axes but
    Omega): the value (units of the parameter), critical_Omega [Hz], growth_rate [Hz], status,
    upper_edge, stable_intervals, each (chunk,)."""
    settings = spec.analyses["required"]
    n = len(next(iter(values.values())))
    names = [name for name in values if name in PARAMETER_NAMES]
    base = spec.base_params
    if names:
        batch = jax.vmap(lambda v: base.replace(**{k: v[i] for i, k in enumerate(names)}))(
            jnp.stack([jnp.asarray(values[k], dtype=float) for k in names], axis=-1))
    else:  # Omega alone, or disturbance axes: the same rotor at every item
        batch = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (n,) + jnp.shape(x)), base)
    cycles = {"limits": spec.limits, "hb_options": spec.analyses["hb"]} if settings.get("limits") else {}
    found = required_value(batch, settings["parameter"], settings["lower"], settings["upper"], required_speeds(spec),
                           num=settings.get("num", NUM), spacing=settings.get("spacing"), **cycles)
    out = {
        settings["parameter"]: np.asarray(found.value),
        "critical_Omega": np.asarray(found.critical_Omega),
        "growth_rate": np.asarray(found.growth_rate),
        "status": np.asarray(found.status).astype(np.int8),
        "upper_edge": np.asarray(found.upper_edge),
        "stable_intervals": np.asarray(found.stable_intervals).astype(np.int16),
    }
    if settings.get("limits"):
        out["limit_ratio"] = np.asarray(found.limit_ratio)
    return out


def required_stage(spec: SweepSpec) -> Stage:
    """The stage /required of ``spec``: dims the grid axes but Omega."""
    settings = spec.analyses["required"]
    name = settings["parameter"]
    units = UNITS.get(name, "1")
    items = _items(spec)
    dims = tuple(items)
    values, log = parameter_scan(settings["lower"], settings["upper"], settings.get("num", NUM), settings.get("spacing"))
    described = {
        name: ("f8", {"units": units, "description": f"smallest {name} in [lower, upper] that is linearly stable at every "
                      "speed of the Omega range: the lower edge of the first stable interval (NaN: none)"}),
        "critical_Omega": ("f8", {"units": "Hz", "description": f"rotor speed of the worst growth rate at the required "
                                  f"{name}, where it touches zero"}),
        "growth_rate": ("f8", {"units": "Hz", "description": f"worst linear growth rate over the speeds at the required {name} (<= 0)"}),
        "status": ("i1", {"units": "1", "description": "outcome of the search",
                          "flag_values": np.asarray(REQUIRED.flag_values, dtype=np.int64),
                          "flag_meanings": REQUIRED.flag_meanings}),
        "upper_edge": ("f8", {"units": units, "description": f"largest {name} of the first stable interval, above which more "
                              f"{name} destabilises again (NaN: stable up to upper)"}),
        "stable_intervals": ("i2", {"units": "1", "description": f"stable intervals of {name} in [lower, upper] seen "
                                    "(> 1: the lower edge is not unique; the first is reported)"}),
    }
    with_limits = bool(settings.get("limits"))
    if with_limits:
        described[name][1]["description"] = (f"smallest {name} in [lower, upper] that is linearly stable at every speed "
                                             "of the Omega range and keeps every harmonic-balance limit cycle at the "
                                             "scan speeds within the limits: the lower edge of the first acceptable "
                                             "interval (NaN: none)")
        described["critical_Omega"][1]["description"] = (f"rotor speed where the criterion binds at the required {name}: "
                                                         "that of the worst growth rate, or of the largest cycle "
                                                         "relative to its limit")
        described["upper_edge"][1]["description"] = (f"largest {name} of the first acceptable interval, above which "
                                                     f"more {name} is unstable or its cycles exceed the limits again "
                                                     "(NaN: acceptable up to upper)")
        described["limit_ratio"] = ("f8", {"units": "1", "description": f"largest harmonic-balance cycle amplitude over "
                                           f"its limit at the scan speeds at the required {name} (<= 1; 0: no cycle)"})
    fields = tuple(StageField(key, dtype, dims, (), attrs) for key, (dtype, attrs) in described.items())
    speeds = required_speeds(spec)
    attrs = {
        "parameter": name, "units": units, "lower": float(settings["lower"]), "upper": float(settings["upper"]),
        "num": int(len(values)), "spacing": "log" if log else "linear",
        "Omega_min": float(speeds.min()), "Omega_max": float(speeds.max()),
        "method": (f"worst multiblade growth rate over the speeds (scan of {len(speeds)} speeds + Coleman crossings + "
                   f"golden section, rtol {SPEED_RTOL:g}) at a {'log' if log else 'linear'} scan of {len(values)} values, "
                   f"golden section of the {CANDIDATES} lowest positive minima, bisection of the first stable "
                   "interval's edges"),
        "tolerance": RTOL,
        "limits": with_limits,
    }
    if with_limits:
        attrs["method"] += (f"; criterion max(growth rate, {CYCLE_SCALE:g} Hz x (largest cycle / limit - 1)) with the "
                            "harmonic-balance cycles at the scan speeds (not refined between them)")
        attrs.update({f"limit_{k}": float(v) for k, v in spec.limits.items()})
    n_items = int(np.prod([len(v) for v in items.values()]))
    return Stage("required", "required", items, fields, partial(required_chunk, spec), stage_chunk_size(spec, n_items),
                 attrs)


__all__ = ["required_chunk", "required_speeds", "required_stage"]
