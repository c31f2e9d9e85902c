"""Disturbance thresholds of a sweep, per column of the grid axes but theta_x0, under /threshold.

Each column's smallest roll disturbance that sends the rotor to the large limit cycle, by
bisection on time integration (``analyses.thresholds.disturbance_threshold``), with the
harmonic-balance threshold cycle to compare.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from ..analyses import thresholds as th
from ..parameters import PARAMETER_NAMES
from .groups import Group
from .spec import SweepSpec


def threshold_columns(spec: SweepSpec) -> dict[str, np.ndarray]:
    """Disturbance thresholds per column: every combination of the grid axes but theta_x0.

    For each column, the smallest roll disturbance theta_x(0) that sends the rotor to the large
    limit cycle, by bisection on time integration (``analyses.thresholds.disturbance_threshold``,
    with the amplitude of the unstable cycle that the bracket's trajectories shadow), and the
    harmonic-balance threshold cycle; ``hb_applies`` where the two cycles agree within 10 %.
    """
    settings = dict(spec.analyses["threshold"])
    columns = [a for a in spec.axes if a.name != "theta_x0"]
    grids = np.meshgrid(*[a.values for a in columns], indexing="ij") if columns else []
    flat = {a.name: g.reshape(-1) for a, g in zip(columns, grids)}
    n = len(next(iter(flat.values()))) if flat else 1
    params_names = [name for name in flat if name in PARAMETER_NAMES]
    base = spec.base_params
    if params_names:
        batch = jax.vmap(lambda v: base.replace(**{k: v[i] for i, k in enumerate(params_names)}))(
            jnp.stack([jnp.asarray(flat[k]) for k in params_names], axis=-1))
    else:
        batch = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (n,) + jnp.shape(x)), base)
    omega = jnp.asarray(flat["Omega"])
    options = th.THRESHOLD_OPTIONS
    replace = {k: settings.pop(k) for k in ("t_end", "sign_smoothing") if k in settings}
    if replace:
        fields = {f.name: getattr(options, f.name) for f in dataclasses.fields(options)}
        fields.update(replace)
        fields["window"] = min(fields["window"], fields["t_end"])
        options = type(options)(**fields)
    hb = th.hb_threshold(batch, omega)
    # 26 halvings narrow the bracket to ~1e-8 of the range: the trajectories from its two ends
    # then shadow the unstable cycle long enough to measure its amplitude (edge=True).
    settings.setdefault("n_bisect", 26)
    found = th.disturbance_threshold(batch, omega, options=options, hb_result=hb, edge=True, **settings)
    shape = tuple(len(a.values) for a in columns)
    hb_amp = np.where(np.asarray(hb.exists), np.asarray(hb.theta_x0), np.nan)
    edge = np.asarray(found.edge_amplitude)
    applies = np.isfinite(edge) & np.isfinite(hb_amp) & (np.abs(edge / hb_amp - 1.0) <= th.HB_AGREEMENT)
    return {
        "axes": [a.name for a in columns],
        "threshold": np.asarray(found.threshold).reshape(shape),
        "lower": np.asarray(found.lower).reshape(shape),
        "upper": np.asarray(found.upper).reshape(shape),
        "status": np.asarray(found.status).astype(np.int8).reshape(shape),
        "cycle_amplitude": edge.reshape(shape),
        "hb_threshold": hb_amp.reshape(shape),
        "hb_applies": applies.astype(np.uint8).reshape(shape),
    }


def threshold_group(spec: SweepSpec) -> Group:
    """``threshold_columns`` as the group /threshold (dims: the grid axes but theta_x0)."""
    curves = threshold_columns(spec)
    dims = tuple(curves.pop("axes"))
    shape_name = spec.analyses["threshold"].get("shape", "roll")
    attrs = {
        "threshold": {"units": "rad", "description": f"smallest {shape_name} disturbance that reaches the large limit cycle (bisection on time integration; NaN: none in range)"},
        "lower": {"units": "rad", "description": "largest disturbance tried that did not reach the large cycle"},
        "upper": {"units": "rad", "description": "smallest disturbance tried that did"},
        "status": {"units": "1", "description": "outcome of the bisection",
                   "flag_values": np.arange(len(th.THRESHOLD_STATUS_NAMES)), "flag_meanings": " ".join(th.THRESHOLD_STATUS_NAMES)},
        "cycle_amplitude": {"units": "rad", "description": "roll amplitude of the unstable cycle the trajectories at the bracket shadow (time integration)"},
        "hb_threshold": {"units": "rad", "description": "roll amplitude of the harmonic-balance threshold (unstable) limit cycle"},
        "hb_applies": {"units": "1", "description": "1 where the time-domain unstable cycle is within 10 % of the harmonic-balance one"},
    }
    return Group("threshold", curves, dataset_attrs=attrs, dims={k: dims for k in curves},
                 attrs={"shape": shape_name})


__all__ = ["threshold_columns", "threshold_group"]
