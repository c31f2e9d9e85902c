"""Disturbance thresholds of a sweep, per column of the grid axes but theta_x0, under /threshold.

Each column's smallest roll disturbance that sends the rotor to the large limit cycle, by
bisection on time integration (``analyses.thresholds.disturbance_threshold``), with the
harmonic-balance threshold cycle to compare. The stage's work items are the columns: every
combination of the grid axes but theta_x0 (C order), computed a chunk of columns at a time.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from ..analyses import thresholds as th
from ..parameters import PARAMETER_NAMES
from ..results import THRESHOLD
from ..storage import StageField
from .spec import SweepSpec, gear_friction, threshold_friction, threshold_options
from .stages import Stage, stage_chunk_size

#: Keys of analyses.threshold that set the integration options (``spec.threshold_options``),
#: not the search's ``ThresholdOptions``.
_INTEGRATION_KEYS = ("t_end", "sign_smoothing", "stick_band")


def _options(spec: SweepSpec):
    """The time-integration options of the bisection: the threshold defaults with the sweep's
    t_end and friction model, the gear's friction decided for the whole grid as in the kernel."""
    return threshold_options(spec.analyses["threshold"], gear_friction(spec.base_params, spec.axes))


def threshold_chunk(spec: SweepSpec, values: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The thresholds of a chunk of columns ({axis name: (chunk,) values}, every grid axis but
    theta_x0): threshold, lower, upper [rad], status, cycle_amplitude, hb_threshold [rad] and
    hb_applies, each (chunk,).

    For each column, the smallest roll disturbance theta_x(0) that sends the rotor to the large
    limit cycle, by bisection on time integration (``analyses.thresholds.disturbance_threshold``,
    with the amplitude of the unstable cycle that the bracket's trajectories shadow), and the
    harmonic-balance threshold cycle; ``hb_applies`` where the two cycles agree within 10 %.
    """
    settings = {k: v for k, v in spec.analyses["threshold"].items() if k not in _INTEGRATION_KEYS}
    n = len(next(iter(values.values())))
    params_names = [name for name in values if name in PARAMETER_NAMES]
    base = spec.base_params
    if params_names:
        batch = jax.vmap(lambda v: base.replace(**{k: v[i] for i, k in enumerate(params_names)}))(
            jnp.stack([jnp.asarray(values[k]) for k in params_names], axis=-1))
    else:
        batch = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (n,) + jnp.shape(x)), base)
    Omega = jnp.asarray(values["Omega"])
    options = _options(spec)
    hb = th.hb_threshold(batch, Omega)
    # 26 halvings narrow the bracket to ~1e-8 of the range: the trajectories from its two ends
    # then shadow the unstable cycle long enough to measure its amplitude (edge=True).
    settings.setdefault("n_bisect", 26)
    found = th.disturbance_threshold(batch, Omega, options=th.ThresholdOptions(integration=options, edge=True, **settings),
                                     hb_result=hb)
    hb_amp = np.where(np.asarray(hb.exists), np.asarray(hb.theta_x0), np.nan)
    edge = np.asarray(found.edge_amplitude)
    applies = np.isfinite(edge) & np.isfinite(hb_amp) & (np.abs(edge / hb_amp - 1.0) <= th.HB_AGREEMENT)
    return {
        "threshold": np.asarray(found.threshold),
        "lower": np.asarray(found.lower),
        "upper": np.asarray(found.upper),
        "status": np.asarray(found.status).astype(np.int8),
        "cycle_amplitude": edge,
        "hb_threshold": hb_amp,
        "hb_applies": applies.astype(np.uint8),
    }


#: The threshold datasets that time integration finds (the others: its outcome code and harmonic balance).
INTEGRATED = ("threshold", "lower", "upper", "cycle_amplitude")


def threshold_stage(spec: SweepSpec) -> Stage:
    """The stage /threshold of ``spec``: dims the grid axes but theta_x0."""
    columns = [a for a in spec.axes if a.name != "theta_x0"]
    items = {a.name: np.asarray(a.values) for a in columns}
    dims = tuple(items)
    shape_name = spec.analyses["threshold"].get("shape", "roll")
    described = {
        "threshold": ("f8", {"units": "rad", "description": f"smallest {shape_name} disturbance that reaches the large limit cycle (bisection on time integration; NaN: none in range)"}),
        "lower": ("f8", {"units": "rad", "description": "largest disturbance tried that did not reach the large cycle"}),
        "upper": ("f8", {"units": "rad", "description": "smallest disturbance tried that did"}),
        "status": ("i1", {"units": "1", "description": "outcome of the bisection",
                          "flag_values": np.asarray(THRESHOLD.flag_values, dtype=np.int64),
                          "flag_meanings": THRESHOLD.flag_meanings}),
        "cycle_amplitude": ("f8", {"units": "rad", "description": "roll amplitude of the unstable cycle the trajectories at the bracket shadow (time integration)"}),
        "hb_threshold": ("f8", {"units": "rad", "description": "roll amplitude of the harmonic-balance threshold (unstable) limit cycle"}),
        "hb_applies": ("u1", {"units": "1", "description": "1 where the time-domain unstable cycle is within 10 % of the harmonic-balance one"}),
    }
    # The datasets found by time integration say which friction model it used (the group's own
    # attributes are the stage's: its disturbance shape).
    friction = threshold_friction(spec)
    for name in INTEGRATED:
        described[name][1].update(friction)
    fields = tuple(StageField(name, dtype, dims, (), attrs) for name, (dtype, attrs) in described.items())
    n_items = int(np.prod([len(v) for v in items.values()]))
    return Stage("threshold", "threshold", items, fields, partial(threshold_chunk, spec),
                 stage_chunk_size(spec, n_items), {"shape": shape_name})


def threshold_columns(spec: SweepSpec) -> dict[str, np.ndarray]:
    """Every column's threshold at once (``threshold_chunk`` over all columns), each shaped like
    the grid axes but theta_x0; ``axes``: their names."""
    stage = threshold_stage(spec)
    grids = np.meshgrid(*stage.items.values(), indexing="ij")
    out = threshold_chunk(spec, {name: g.reshape(-1) for name, g in zip(stage.items, grids)})
    return {"axes": list(stage.items), **{k: v.reshape(stage.item_shape) for k, v in out.items()}}


__all__ = ["threshold_chunk", "threshold_columns", "threshold_stage"]
