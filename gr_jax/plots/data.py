"""What the plots read: a sweep's axes, result arrays and attributes, already out of HDF5.

The plots know nothing about HDF5; the storage reader builds a :class:`SweepData` and hands it over.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ..units import UNITS

#: Fields that are not laid out over the grid (no leading grid dimensions).
GRID_FREE_FIELDS = frozenset({"ode/history/t"})


@dataclass(frozen=True)
class SweepData:
    """One sweep's results as numpy arrays.

    Attributes:
        axes: grid axis name -> 1-D array of its values, in the order of the grid dimensions; the
            grid is their cartesian product. Names are parameter names (``Omega`` [Hz], ``sigma``,
            ``m_hx``, ``theta_x0`` = initial roll disturbance [rad], ...).
        axis_units: axis name -> unit string (``"Hz"``, ``"1/rad"``, ``"rad"``); missing names fall
            back to :data:`gr_jax.units.UNITS` (the paper's units, docs/model.md).
        fields: HDF5 path -> array of shape ``grid_shape + extra`` (``hb/*`` has a trailing branch
            dimension, ``ode/xi_amp`` a trailing blade dimension, ``ode/history/*`` trailing time
            (and blade) dimensions); ``ode/history/t`` alone has shape ``(time,)`` [s].
        field_attrs: HDF5 path -> attributes (``units``, ``description``; integer code fields
            ``flag_values`` and ``flag_meanings``, space separated).
        boundary: for a 2-D map with an ``Omega`` axis, or None: ``{"axis": other axis name,
            "values": (n,), "lower": (n, bands), "upper": (n, bands)}``, the edges [Hz] of the
            linearly unstable Omega bands at each value of the other axis (NaN padded).
        boundaries: the map's boundaries as polylines (/map/boundaries): {name ("linear",
            "cycles", "limits/lag_deg", "threshold", "threshold/0.1"): {"x_axis", "y_axis": the
            plane's axes, "lines": [(x, y, {other axis: value})], "attrs": the group's}}; ``sel``
            keeps the lines of the slice it selects.
        attrs: root attributes (``title``, ``config``; ``kappa`` if the reader knows it, for
            lag angles in degrees).
        axis_labels: axis name -> the words that label it, for an axis drawn in other terms than
            its parameter (a grid axis given on a physical key: its values and unit are then the
            physical ones, ``load_sweep_data``).
    """

    axes: dict[str, np.ndarray]
    axis_units: dict[str, str] = field(default_factory=dict)
    fields: dict[str, np.ndarray] = field(default_factory=dict)
    field_attrs: dict[str, dict[str, Any]] = field(default_factory=dict)
    boundary: dict[str, Any] | None = None
    attrs: dict[str, Any] = field(default_factory=dict)
    boundaries: dict[str, dict[str, Any]] = field(default_factory=dict)
    axis_labels: dict[str, str] = field(default_factory=dict)

    def __post_init__(self):
        if not self.axes:
            raise ValueError("SweepData: a sweep needs at least one grid axis")
        axes = {}
        for name, values in self.axes.items():
            values = np.asarray(values, dtype=float)
            if values.ndim != 1 or values.size == 0:
                raise ValueError(f"SweepData: axis '{name}' must be a non-empty 1-D array, "
                                 f"got shape {values.shape}")
            axes[name] = values
        object.__setattr__(self, "axes", axes)
        shape = tuple(v.size for v in axes.values())
        fields = {}
        for path, arr in self.fields.items():
            arr = np.asarray(arr)
            if path not in GRID_FREE_FIELDS and arr.shape[:len(shape)] != shape:
                raise ValueError(f"SweepData: dataset '{path}' has shape {arr.shape}, which does not "
                                 f"start with the grid shape {shape}")
            fields[path] = arr
        object.__setattr__(self, "fields", fields)

    @property
    def dims(self) -> tuple[str, ...]:
        """Grid axis names, in grid order."""
        return tuple(self.axes)

    @property
    def grid_shape(self) -> tuple[int, ...]:
        return tuple(v.size for v in self.axes.values())

    @property
    def title(self) -> str | None:
        title = self.attrs.get("title")
        return str(title) if title not in (None, "") else None

    def unit(self, axis: str) -> str:
        """The unit of a grid axis (or of a parameter that is not an axis)."""
        return str(self.axis_units.get(axis, UNITS.get(axis, "")))

    def has(self, *paths: str) -> bool:
        """True if every one of these datasets is present."""
        return all(p in self.fields for p in paths)

    def require(self, kind: str, *paths: str) -> None:
        """Raise ValueError naming the first of ``paths`` that this sweep does not hold."""
        for path in paths:
            if path not in self.fields:
                held = ", ".join(sorted(self.fields)) or "none"
                raise ValueError(f"{kind} plot: needs dataset '{path}', which this sweep does not "
                                 f"hold (it holds: {held})")

    def flag_meanings(self, path: str, default: dict[int, str]) -> dict[int, str]:
        """Integer code -> meaning of an integer code field, from its attributes or ``default``."""
        attrs = self.field_attrs.get(path, {})
        values, meanings = attrs.get("flag_values"), attrs.get("flag_meanings")
        if values is None or meanings is None:
            return dict(default)
        if isinstance(meanings, bytes):
            meanings = meanings.decode()
        names = meanings.split() if isinstance(meanings, str) else [str(m) for m in meanings]
        return {int(v): n for v, n in zip(np.atleast_1d(values), names)}

    def point(self, index: tuple[int, ...]) -> dict[str, float]:
        """Axis name -> value at one grid point (a tuple of indices, one per axis)."""
        return {name: float(values[i]) for (name, values), i in zip(self.axes.items(), index)}

    def sel(self, **values: float) -> SweepData:
        """This sweep at fixed values of some axes (the nearest grid value), those axes dropped.

        Example: ``data.sel(m_hx=0.5)`` turns an Omega x sigma x m_hx grid into Omega x sigma.
        The values chosen go into ``attrs["selected"]`` (name -> value), so titles can quote them.
        """
        if not values:
            return self
        index: list[Any] = []
        attrs = dict(self.attrs)
        selected = dict(attrs.get("selected", {}))
        for name, axis in self.axes.items():
            if name in values:
                i = int(np.argmin(np.abs(axis - float(values[name]))))
                index.append(i)
                selected[name] = float(axis[i])
            else:
                index.append(slice(None))
        unknown = set(values) - set(self.axes)
        if unknown:
            raise ValueError(f"sel: no grid axis named {sorted(unknown)}; the axes are {list(self.axes)}")
        if len(values) == len(self.axes):
            raise ValueError("sel: cannot fix every axis; keep at least one")
        attrs["selected"] = selected
        fields = {p: (a if p in GRID_FREE_FIELDS else a[tuple(index)]) for p, a in self.fields.items()}
        axes = {n: a for n, a in self.axes.items() if n not in values}
        return replace(self, axes=axes, fields=fields, boundary=None, attrs=attrs,
                       boundaries=_select_lines(self.boundaries, selected))


def _select_lines(boundaries: dict[str, dict[str, Any]], selected: dict[str, float]) -> dict[str, dict[str, Any]]:
    """The boundaries' lines in the slice at the ``selected`` axis values (a plane axis fixed:
    none of that boundary)."""
    out = {}
    for name, b in boundaries.items():
        if b["x_axis"] in selected or b["y_axis"] in selected:
            continue
        lines = [line for line in b["lines"]
                 if all(np.isclose(line[2].get(a, v), v, rtol=1e-12, atol=0.0) for a, v in selected.items())]
        out[name] = {**b, "lines": lines}
    return out
