"""The groups a sweep computes from its spec after the grid chunks: what they hold and in what order.

A group is a set of free-form datasets under one HDF5 path (``/map/boundary``, ``/threshold``,
``/branches``, ``/ode/history/t``) with their attributes and dimension names (``Group``): the
science modules (``sweep.boundaries``, ``sweep.thresholds``, ``sweep.branches``) compute them,
``sweep.runner`` writes them with ``SweepFile.write_group`` and ``sweep.compute`` returns them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .spec import SweepSpec


@dataclass(frozen=True)
class Group:
    """Datasets under ``path``: {name: array}, their attributes (each with ``units``), their
    dimension names, and the group's own attributes (as ``SweepFile.write_group`` takes them)."""

    path: str
    datasets: dict[str, np.ndarray]
    dataset_attrs: dict[str, dict[str, Any]]
    dims: dict[str, tuple[str, ...]]
    attrs: dict[str, Any] = field(default_factory=dict)


def history_group(spec: SweepSpec) -> Group:
    """/ode/history/t: the times [s] of the kept time histories."""
    from .kernel import history_times

    return Group("ode/history", {"t": history_times(spec)},
                 dataset_attrs={"t": {"units": "s", "description": "times of the histories"}},
                 dims={"t": ("time",)})


def post_groups(spec: SweepSpec) -> list[Group]:
    """Every group of the sweep, computed, in the order they are written: the stability
    boundaries (where defined), the thresholds, the branches, the history times."""
    from .boundaries import boundary_group
    from .branches import branch_group
    from .thresholds import threshold_group

    groups = []
    boundary = boundary_group(spec)
    if boundary is not None:
        groups.append(boundary)
    if "threshold" in spec.analyses:
        groups.append(threshold_group(spec))
    if "branches" in spec.analyses:
        groups.append(branch_group(spec))
    if "ode" in spec.analyses and "history" in spec.analyses["ode"]:
        groups.append(history_group(spec))
    return groups
