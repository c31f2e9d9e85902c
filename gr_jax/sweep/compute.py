"""A sweep computed into memory: grid-shaped numpy arrays, no file.

``compute_sweep(spec)`` runs the chunks of ``run_sweep``: the grid's (the same compiled kernel on
the same padded chunks, dealt out to the local devices the same way; none for a sweep without
point analyses) and each stage's after it (``sweep.stages``), and returns them as a
``SweepResult``: the arrays equal, to the bit, what ``storage.read_sweep`` reads from the file
that ``run_sweep`` writes for the spec with the same chunk size.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..runtime import warn_if_unconfigured
from .chunks import LocalChunks, chunk_values
from .groups import whole_groups
from .kernel import (
    default_chunk_size,
    has_point_analyses,
    make_chunk_kernel,
    placeholder_chunk,
    result_fields,
    result_group_attrs,
    sweep_devices,
)
from .spec import SweepSpec
from .stages import compute_stage_chunk, sweep_stages


@dataclass(frozen=True)
class SweepResult:
    """The results of a sweep in memory (see ``compute_sweep``).

    Attributes:
        axes: grid axis name -> values, in grid order (the first varies slowest).
        fields: dataset path -> values, as ``StoredSweep.fields``: the grid results
            ("linear/growth_rate", shape grid_shape + extra dims, in the dtype the file stores)
            and the groups' datasets ("map/boundary/lower", "threshold/threshold", ...).
        grid_fields: the paths of ``fields`` laid out over the grid, in the file's order.
        field_attrs: dataset path -> attributes as the file's (units, description, fill_value, flag meanings).
        field_dims: dataset path -> dimension names (grid axes, then extra dims).
        group_attrs: group path -> its attributes, as the file's: "ode" (the friction model of
            the time integration: friction, stick_band or sign_smoothing [rad/s]) and the
            stages' groups ("map/boundary", "threshold", "branches").
        chunk_size: points per compiled call.
    """

    axes: dict[str, np.ndarray]
    fields: dict[str, np.ndarray]
    grid_fields: tuple[str, ...]
    field_attrs: dict[str, dict[str, Any]] = field(default_factory=dict)
    field_dims: dict[str, tuple[str, ...]] = field(default_factory=dict)
    group_attrs: dict[str, dict[str, Any]] = field(default_factory=dict)
    chunk_size: int = 0

    def __getitem__(self, path: str) -> np.ndarray:
        """Values of a dataset, e.g. result["linear/growth_rate"]."""
        return self.fields[path]

    @property
    def grid_shape(self) -> tuple[int, ...]:
        return tuple(len(v) for v in self.axes.values())

    def keys(self):
        """The dataset paths, as a mapping's."""
        return self.fields.keys()

    def __repr__(self) -> str:
        grid = " x ".join(f"{name} ({len(v)})" for name, v in self.axes.items()) or "one point"
        return f"SweepResult({grid}; {len(self.fields)} datasets: {', '.join(self.fields)})"


def compute_sweep(spec: SweepSpec, *, chunk_size: int | None = None, devices: int | None = None) -> SweepResult:
    """Compute every result of ``spec`` in memory.

    chunk_size: points (and work items of each stage) per chunk (default: the spec's
    run.chunk_size, or ``kernel.GPU_CHUNK_SIZE`` on GPUs where the spec gives none; at most the grid's points, or a stage's items, as ``run_sweep`` chunks them);
    devices: how many local JAX devices the grid's chunks are dealt out to (default: all). The
    results equal those of ``run_sweep`` with the same chunk size, read back with ``read_sweep``.
    Memory: every result of the grid at once (``estimate.file_size`` says how much); use
    ``run_sweep`` for grids that do not fit. In a process not set up for sweeps
    (``gr_jax.runtime.configure_for_sweeps``) a sweep with batched linear algebra warns
    (``runtime.UnconfiguredProcess``).
    """
    warn_if_unconfigured(spec.analyses, "compute_sweep")
    device_list = sweep_devices(devices)
    chunk_size = chunk_size or default_chunk_size(spec, device_list)
    size = min(int(chunk_size or spec.chunk_size), spec.n_points)
    if size < 1:
        raise ValueError(f"chunk_size: must be a positive integer, got {chunk_size!r}")
    axes = {a.name: np.asarray(a.values, dtype=float) for a in spec.axes}
    shape = spec.shape
    fields = result_fields(spec)
    n_chunks = -(-spec.n_points // size)
    flat = {f.path: np.empty((spec.n_points,) + tuple(s for _, s in f.extra_dims), dtype=f.storage_dtype)
            for f in fields}
    if has_point_analyses(spec):
        kernel = make_chunk_kernel(spec, device_list)
        chunks = LocalChunks(kernel, list(range(n_chunks)), lambda i: chunk_values(axes, i, size))
    else:
        chunks = ((i, placeholder_chunk(spec, chunk_values(axes, i, size)[1])) for i in range(n_chunks))
    for index, results in chunks:
        start = index * size
        for path, values in results.items():
            flat[path][start:start + len(values)] = values
    out = {f.path: flat[f.path].reshape(shape + flat[f.path].shape[1:]) for f in fields}
    attrs = {f.path: f.dataset_attrs() for f in fields}
    dims = {f.path: spec.axis_names + tuple(name for name, _ in f.extra_dims) for f in fields}
    group_attrs = result_group_attrs(spec)
    for stage in sweep_stages(spec):
        stage_size = stage.size(chunk_size)
        arrays = {f.name: np.empty((stage.n_items,) + tuple(f.trailing), dtype=f.storage_dtype) for f in stage.fields}
        for index in range(-(-stage.n_items // stage_size)):
            values, points = chunk_values(stage.items, index, stage_size)
            for name, result in compute_stage_chunk(stage, values, points).items():
                arrays[name][index * stage_size:index * stage_size + points] = result
        for f in stage.fields:
            path = f"{stage.group}/{f.name}"
            out[path] = arrays[f.name].reshape(stage.item_shape + tuple(f.trailing))
            attrs[path] = dict(f.attrs)
            dims[path] = tuple(f.dims)
        group_attrs[stage.group] = dict(stage.attrs)
    from .sample_summary import sample_groups

    for group in whole_groups(spec) + sample_groups(spec, out.get):
        group_attrs[group.path] = dict(group.attrs) if group.attrs else group_attrs.get(group.path, {})
        for name, values in group.datasets.items():
            path = f"{group.path}/{name}"
            out[path] = np.asarray(values)
            attrs[path] = dict(group.dataset_attrs[name])
            dims[path] = tuple(group.dims.get(name, ()))
    if spec.boundaries:  # the map's boundaries, as read_sweep reads them from /map/boundaries
        from .contours import in_memory, map_boundaries

        lines, line_attrs, line_groups = in_memory(spec, map_boundaries(spec, out, dims))
        out.update(lines)
        attrs.update(line_attrs)
        dims.update({path: ("vertex",) if path.endswith(("/x", "/y")) else ("polyline",) for path in lines})
        group_attrs.update(line_groups)
    return SweepResult(axes=axes, fields=out, grid_fields=tuple(f.path for f in fields), field_attrs=attrs,
                       field_dims=dims, group_attrs=group_attrs, chunk_size=size)


__all__ = ["SweepResult", "compute_sweep"]
