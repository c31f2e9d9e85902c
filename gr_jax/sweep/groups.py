"""The one group a sweep writes whole, without chunks: /ode/history/t, the times of the kept
time histories (everything else is computed in chunks: the grid, and the stages of
``sweep.stages``)."""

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


def whole_groups(spec: SweepSpec) -> list[Group]:
    """The groups written whole after the stages: /ode/history/t [s] when histories are kept."""
    if "ode" not in spec.analyses or "history" not in spec.analyses["ode"]:
        return []
    from .kernel import history_times

    return [Group("ode/history", {"t": history_times(spec)},
                  dataset_attrs={"t": {"units": "s", "description": "times of the histories"}},
                  dims={"t": ("time",)})]


__all__ = ["Group", "whole_groups"]
