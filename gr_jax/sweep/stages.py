"""A sweep is a list of stages, each a set of work items computed in chunks.

The first stage is the grid: its work items are the grid points, computed by the compiled kernel
of ``sweep.kernel`` and stored over the grid (``kernel.result_fields``, the mask
/progress/chunk_done). The stages after it take their work items from the spec alone:

- ``boundary`` (``sweep.boundaries``): the values of the map's other axis, for /map/boundary;
- ``threshold`` (``sweep.thresholds``): the columns, every combination of the axes but theta_x0;
- ``branches`` (``sweep.branches``): the values of the other axis, one branch family each;
- ``required`` (``sweep.required``): the points of the grid axes but Omega.

Each is a ``Stage``: its work items (the cartesian product of ``items``, C order, as the grid's
points), the datasets it declares (``storage.StageField``: name, dtype, dims, trailing sizes,
attributes, fill), and ``compute``, which maps the padded values of one chunk of work items to
its results. ``run_sweep`` writes each stage chunk by chunk with its own completion mask
(/progress/stage_<name>), resumes it after a kill and deals its chunks to a Dask cluster as it
does the grid's; ``compute_sweep`` keeps the arrays. A chunk of work items covers the flat
indices ``[i * chunk_size, min((i + 1) * chunk_size, n_items))`` and is padded to the chunk size
by repeating its last item, so every chunk of a stage computes the same batch width.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from ..storage import StageField
from .spec import SweepSpec


@dataclass(frozen=True)
class Stage:
    """One stage after the grid: work items, declared datasets, and the computation of a chunk.

    Attributes:
        name: the stage's name ("boundary", "threshold", "branches"); its mask is
            /progress/stage_<name>.
        group: the HDF5 group of its datasets ("map/boundary").
        items: {name: values}: the work items are every combination (C order, the first name
            varies slowest); a name that is a grid axis is attached as the items' coordinates.
        fields: the datasets, each with the item dims first (``StageField.dims``).
        compute: compute(values) -> {dataset name: (chunk, *trailing) array}, where values is
            {item name: (chunk,) values} of one chunk, padded (``chunks.chunk_values``).
        chunk_size: work items per chunk.
        attrs: the group's attributes.
    """

    name: str
    group: str
    items: dict[str, np.ndarray]
    fields: tuple[StageField, ...]
    compute: Callable[[dict[str, np.ndarray]], dict[str, np.ndarray]]
    chunk_size: int
    attrs: dict[str, Any] = field(default_factory=dict)

    @property
    def item_shape(self) -> tuple[int, ...]:
        return tuple(len(v) for v in self.items.values())

    @property
    def n_items(self) -> int:
        return math.prod(self.item_shape)

    def size(self, chunk_size: int | None = None) -> int:
        """Work items per chunk when a run asks for ``chunk_size`` (None: the stage's own),
        at most the stage's items."""
        return min(int(chunk_size), self.n_items) if chunk_size else self.chunk_size


def stage_chunk_size(spec: SweepSpec, n_items: int) -> int:
    """Work items per chunk of a stage: ``run.chunk_size``, at most the stage's items."""
    return max(1, min(int(spec.chunk_size), int(n_items)))


def sweep_stages(spec: SweepSpec) -> list[Stage]:
    """The stages after the grid of ``spec``, in the order they run: the stability boundary
    (where one is defined), the thresholds, the branches, the required value."""
    from .boundaries import boundary_stage
    from .branches import branch_stage
    from .required import required_stage
    from .thresholds import threshold_stage

    stages = []
    boundary = boundary_stage(spec)
    if boundary is not None:
        stages.append(boundary)
    if "threshold" in spec.analyses:
        stages.append(threshold_stage(spec))
    if "branches" in spec.analyses:
        stages.append(branch_stage(spec))
    if "required" in spec.analyses:
        stages.append(required_stage(spec))
    return stages


def stage_of(spec: SweepSpec, name: str) -> Stage:
    """The stage ``name`` of ``spec`` (KeyError for a stage the sweep does not have)."""
    for stage in sweep_stages(spec):
        if stage.name == name:
            return stage
    raise KeyError(f"the sweep has no stage {name!r}")


def compute_stage_chunk(stage: Stage, values: dict[str, np.ndarray], points: int) -> dict[str, np.ndarray]:
    """The results of one chunk of ``stage`` (its first ``points`` work items), as numpy arrays
    in the declared dtypes."""
    results = stage.compute(values)
    dtypes = {f.name: f.storage_dtype for f in stage.fields}
    return {name: np.asarray(np.asarray(v)[:points], dtype=dtypes[name]) for name, v in results.items()}


__all__ = ["Stage", "compute_stage_chunk", "stage_chunk_size", "stage_of", "sweep_stages"]
