"""Limit-cycle branches of a sweep: pseudo-arclength continuation in Omega, stored under /branches.

For each value of the grid's other axis (at most one, besides Omega), every harmonic-balance
branch over the Omega interval is followed through its folds (``analyses.continuation``), with
its slow-flow stability per point:

- rotors with a small-amplitude onset (viscous, hydraulic, combined blade dampers, and the
  continuous laws from test data, tabulated and elastomeric, which have no moment at rest)
  start at each harmonic-balance onset inside the interval (``hb_onset``);
- rotors with blade dry friction have no onset (the friction holds small motions): the branches
  start from the harmonic-balance solutions at ``start`` [Hz] (every branch found there), each
  followed downwards and upwards in Omega.

The stage's work items are the other axis's values (one item, dimension ``column``, for a grid
of Omega alone), a chunk of them continued at a time.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from ..analyses.continuation import ContinuationOptions, limit_cycle_branch
from ..analyses.harmonic_balance import HBOptions, limit_cycles
from ..parameters import PARAMETER_NAMES
from ..results import CONTINUATION
from ..storage import StageField
from .spec import SweepSpec
from .stages import Stage, stage_chunk_size

#: Blade dampers whose limit cycles grow from zero amplitude at an onset.
ONSET_DAMPERS = ("viscous", "hydraulic", "combined", "tabulated", "elastomeric")
#: Branch slots per column: two onsets, or up to MAX_SEEDS solutions x two directions.
MAX_SEEDS = 2
FIELDS = ("parameter", "theta_x0", "xi0", "lam", "stable", "growth_rate", "converged")


def _interval(spec: SweepSpec) -> tuple[float, float]:
    settings = spec.analyses["branches"]
    Omega = next(a for a in spec.axes if a.name == "Omega").values
    return float(settings.get("start_omega", Omega.min())), float(settings.get("stop_omega", Omega.max()))


def _other(spec: SweepSpec):
    others = [a for a in spec.axes if a.name != "Omega" and a.name in PARAMETER_NAMES]
    return others[0] if others else None


def _n_runs(spec: SweepSpec) -> int:
    """Branch slots per column: one per onset, or per seed solution and direction."""
    return 2 if spec.base_params.blade_damper in ONSET_DAMPERS else 2 * MAX_SEEDS


def branch_chunk(spec: SweepSpec, values: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Every branch of a chunk of columns ({item name: (chunk,) values}): arrays (chunk, branch,
    point) and folds (chunk, branch, fold); n_points, n_folds, end_reason (chunk, branch)."""
    settings = spec.analyses["branches"]
    options = ContinuationOptions(max_points=settings.get("max_points", 256))
    lo, hi = _interval(spec)
    other = _other(spec)
    base = spec.base_params
    (_, chunk), = values.items()
    chunk = np.asarray(chunk)
    batch = (jax.vmap(lambda v: base.replace(**{other.name: v}))(jnp.asarray(chunk)) if other is not None
             else jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x[None], (chunk.size,) + jnp.shape(x)), base))
    runs = []
    if base.blade_damper in ONSET_DAMPERS:
        # Widen the onset search a little: an onset just outside [lo, hi] still starts a branch
        # that crosses the interval, and the continuation stops at the interval's ends.
        for index in range(2):
            runs.append(jax.vmap(lambda p, i=index: limit_cycle_branch(
                p, "Omega", interval=(lo, hi), onset=i, options=options))(batch))
    else:
        omega0 = float(settings.get("start", 0.5 * (lo + hi)))
        seeds = limit_cycles(batch, jnp.full(chunk.shape, omega0), options=HBOptions(max_branches=MAX_SEEDS))
        for b in range(MAX_SEEDS):
            y = seeds.branches.y[:, b]
            for direction in (-1.0, 1.0):
                runs.append(jax.vmap(lambda p, yy, d=direction: limit_cycle_branch(
                    p, "Omega", interval=(lo, hi), Omega=omega0, start=yy, direction=d, options=options))(batch, y))
    stack = lambda name: np.stack([np.asarray(getattr(r, name)) for r in runs], axis=1)  # noqa: E731
    out = {name: stack(name) for name in FIELDS}
    for name in ("fold_parameter", "fold_theta_x0", "fold_lam", "fold_converged", "n_points", "n_folds"):
        out[name] = stack(name)
    out["end_reason"] = stack("status")
    # An empty start (no onset in range, no seed solution) leaves NaN rows: keep them, flagged
    # by n_points = 0, so the branch axis has a fixed size.
    valid = out["converged"].astype(bool)
    if base.blade_damper in ONSET_DAMPERS:
        # A branch from the lower onset that ends on the upper one is the branch from the upper
        # onset traversed backwards: keep one copy.
        n = out["n_points"]
        for c in range(chunk.size):
            if n[c, 0] > 0 and n[c, 1] > 0:
                end0 = out["parameter"][c, 0, n[c, 0] - 1]
                start1 = out["parameter"][c, 1, 0]
                if abs(end0 - start1) < 1e-6 * max(1.0, abs(start1)):
                    valid[c, 1] = False
                    out["n_points"][c, 1] = 0
                    out["n_folds"][c, 1] = 0
                    out["fold_converged"][c, 1] = False
    for name in ("parameter", "theta_x0", "xi0", "lam", "growth_rate"):
        out[name] = np.where(valid, out[name], np.nan)
    out["fold_parameter"] = np.where(out["fold_converged"].astype(bool), out["fold_parameter"], np.nan)
    out["fold_theta_x0"] = np.where(out["fold_converged"].astype(bool), out["fold_theta_x0"], np.nan)
    return out


#: Each dataset of /branches: dtype, trailing dimension, units, description.
_DATASETS = {
    "parameter": ("f8", "point", "Hz", "rotor speed Omega of each branch point"),
    "theta_x0": ("f8", "point", "rad", "roll amplitude of the limit cycle"),
    "xi0": ("f8", "point", "rad", "scaled lag amplitude xi~0 of the limit cycle"),
    "lam": ("f8", "point", "Hz", "whirl frequency lambda"),
    "stable": ("u1", "point", "1", "1 where the slow-flow eigenvalues (phase mode removed) all have Re < 0"),
    "growth_rate": ("f8", "point", "Hz", "largest real part of the slow-flow eigenvalues (phase mode removed)"),
    "converged": ("u1", "point", "1", "1 where the corrector converged to a physical root"),
    "fold_parameter": ("f8", "fold", "Hz", "rotor speed of each fold (Moore-Spence Newton, to 1e-6 Hz or better)"),
    "fold_theta_x0": ("f8", "fold", "rad", "roll amplitude at each fold"),
    "fold_lam": ("f8", "fold", "Hz", "whirl frequency at each fold"),
    "fold_converged": ("u1", "fold", "1", "1 where the fold was located"),
    "n_points": ("i8", None, "1", "points on each branch"),
    "n_folds": ("i8", None, "1", "folds found on each branch"),
    "end_reason": ("i4", None, "1", "why the branch ended (bound: at an onset, amplitude 0): "
                  + CONTINUATION.describe()),
}


def branch_stage(spec: SweepSpec) -> Stage:
    """The stage /branches of ``spec``: dims (other axis or ``column``, branch_index, point | fold)."""
    other = _other(spec)
    axis = other.name if other is not None else "column"
    items = {axis: np.asarray(other.values) if other is not None else np.array([np.nan])}
    options = ContinuationOptions(max_points=spec.analyses["branches"].get("max_points", 256))
    sizes = {"point": options.max_points, "fold": options.max_folds}
    runs = _n_runs(spec)
    fields = []
    for name, (dtype, last, units, text) in _DATASETS.items():
        dims = (axis, "branch_index") + ((last,) if last else ())
        trailing = (runs,) + ((sizes[last],) if last else ())
        fields.append(StageField(name, dtype, dims, trailing, {"units": units, "description": text}))
    lo, hi = _interval(spec)
    attrs = {"parameter": "Omega", "interval": np.array([lo, hi]), "axis": axis,
             "start": "onset" if spec.base_params.blade_damper in ONSET_DAMPERS else "solutions"}
    return Stage("branches", "branches", items, tuple(fields), partial(branch_chunk, spec),
                 stage_chunk_size(spec, len(items[axis])), attrs)


def branch_columns(spec: SweepSpec) -> dict:
    """Every branch of every column at once (``branch_chunk`` over all columns); ``axis``: the
    other axis's name ("" for none) and ``values`` its values."""
    stage = branch_stage(spec)
    other = _other(spec)
    (name, values), = stage.items.items()
    out = branch_chunk(spec, {name: values})
    out["axis"] = other.name if other is not None else ""
    out["values"] = values
    return out


__all__ = ["branch_chunk", "branch_columns", "branch_stage"]
