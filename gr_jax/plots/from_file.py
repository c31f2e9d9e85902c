"""Read a sweep file into the :class:`SweepData` that the plots draw."""

from __future__ import annotations

import ast

import numpy as np

from ..storage import read_sweep
from .data import GRID_FREE_FIELDS, SweepData

_BOUNDARY = "map/boundary/"


def load_sweep_data(path: str) -> SweepData:
    """The grid results, the boundary curves and the attributes of the HDF5 sweep at ``path``."""
    stored = read_sweep(path)
    fields = {p: stored.fields[p] for p in stored.grid_fields}
    for extra in GRID_FREE_FIELDS:
        if extra in stored.fields:
            fields[extra] = stored.fields[extra]
    attrs = dict(stored.attrs)
    kappa = attrs.get("param_kappa")
    if kappa is not None:
        attrs["kappa"] = float(np.asarray(ast.literal_eval(str(kappa))).reshape(-1)[0])
    boundary = None
    if _BOUNDARY + "lower" in stored.fields:
        axis = str(stored.field_attrs.get(_BOUNDARY + "lower", {}).get("axis", "")) or \
            str(attrs.get("boundary_axis", ""))
        axis = axis or _boundary_axis(stored)
        if axis in stored.axes:
            boundary = {
                "axis": axis,
                "values": stored.axes[axis],
                "lower": stored.fields[_BOUNDARY + "lower"],
                "upper": stored.fields[_BOUNDARY + "upper"],
            }
    if "threshold/threshold" in stored.fields:
        axes = stored.field_dims.get("threshold/threshold", ())
        # A curve over one column axis; axes of one value (a fixed rotor speed) are squeezed out.
        long_axes = [a for a in axes if a in stored.axes and len(stored.axes[a]) > 1]
        if len(long_axes) == 1 and all(a in stored.axes for a in axes):
            squeeze = lambda v: np.asarray(v).reshape(-1)  # noqa: E731
            attrs["threshold"] = {
                "axis": long_axes[0],
                "values": stored.axes[long_axes[0]],
                "threshold": squeeze(stored.fields["threshold/threshold"]),
                "hb_threshold": squeeze(stored.fields["threshold/hb_threshold"]),
                "hb_applies": squeeze(stored.fields["threshold/hb_applies"]).astype(bool),
                "shape": str(stored.attrs.get("threshold_shape", "roll")),
            }
    if "branches/theta_x0" in stored.fields:
        dims = stored.field_dims.get("branches/theta_x0", ())
        column_axis = dims[0] if dims and dims[0] in stored.axes else ""
        attrs["branches"] = {
            "axis": column_axis,
            "values": stored.axes[column_axis] if column_axis else np.array([np.nan]),
            **{name: stored.fields[f"branches/{name}"] for name in
               ("parameter", "theta_x0", "lam", "stable", "fold_parameter", "fold_theta_x0", "n_points")},
        }
    if "required/status" in stored.fields:
        dims = stored.field_dims.get("required/status", ())
        group = stored.group_attrs.get("required", {})
        name = str(group.get("parameter", ""))
        attrs["required"] = {
            "dims": tuple(dims), "axes": {d: stored.axes[d] for d in dims if d in stored.axes},
            "value": stored.fields[f"required/{name}"], "upper_edge": stored.fields["required/upper_edge"],
            "status": stored.fields["required/status"], "critical_Omega": stored.fields["required/critical_Omega"],
            **{k: group.get(k) for k in ("parameter", "units", "lower", "upper", "spacing", "Omega_min", "Omega_max")},
        }
    axes, axis_units, axis_labels = _physical_axes(stored, attrs)
    samples = _samples_summary(stored, attrs)
    if samples is not None:
        attrs["samples"] = samples
    if boundary is not None and boundary["axis"] in axis_labels:
        boundary["values"] = axes[boundary["axis"]]
    for summary in ("threshold", "branches"):
        if summary in attrs and attrs[summary].get("axis") in axis_labels:
            attrs[summary]["values"] = axes[attrs[summary]["axis"]]
    boundaries = _boundaries(stored, axes, axis_labels)
    return SweepData(axes=axes, axis_units=axis_units, fields=fields,
                     field_attrs={p: stored.field_attrs.get(p, {}) for p in fields}, boundary=boundary, attrs=attrs,
                     axis_labels=axis_labels, boundaries=boundaries)


def _samples_summary(stored, attrs) -> dict | None:
    """What a Monte Carlo sweep writes besides its per-sample results (``sweep.sample_summary``),
    for the probability and quantiles plots; None for a sweep without samples.

    {"n", "seed", "confidence": of the samples section; "draws": {target: (sample,) or (sample,
    blade)}; "summary": {"linear" | "hb" | "ode": {dataset name: array over ``dims`` (a trailing
    quantile dimension for the quantiles)}}; "units", "descriptions": {"<group>/<name>": ...};
    "dims": the grid axes the summaries run over (the grid's axes but the sample index);
    "quantile": the quantile levels; "limits": {limit: bound} of the sweep's ``limits``}."""
    group = stored.group_attrs.get("samples")
    if group is None:
        return None
    out = {"n": int(group.get("n", 0)), "seed": int(group.get("seed", 0)),
           "confidence": float(group.get("confidence", float("nan"))), "draws": {}, "summary": {},
           "units": {}, "descriptions": {}, "dims": (), "quantile": None, "limits": _limits(attrs)}
    for path, values in stored.fields.items():
        head, _, name = path.rpartition("/")
        field_attrs = stored.field_attrs.get(path, {})
        if head == "samples":
            out["draws"][name] = np.asarray(values)
        elif head.startswith("summary/"):
            if name == "quantile":
                out["quantile"] = np.asarray(values, dtype=float)
                continue
            out["summary"].setdefault(head.split("/", 1)[1], {})[name] = np.asarray(values)
            dims = tuple(d for d in stored.field_dims.get(path, ()) if d != "quantile")
            if len(dims) > len(out["dims"]):
                out["dims"] = dims
        else:
            continue
        out["units"][f"{head}/{name}"] = str(field_attrs.get("units", ""))
        out["descriptions"][f"{head}/{name}"] = str(field_attrs.get("description", ""))
    return out


def _limits(attrs) -> dict:
    """The sweep's top-level ``limits`` ({limit: bound}) from the sweep text in the file."""
    import yaml

    try:
        raw = yaml.safe_load(str(attrs.get("config", ""))) or {}
    except yaml.YAMLError:
        return {}
    limits = raw.get("limits") if isinstance(raw, dict) else None
    return {str(k): float(v) for k, v in limits.items()} if isinstance(limits, dict) else {}


def _boundaries(stored, axes, axis_labels) -> dict:
    """The polylines of /map/boundaries, as ``SweepData.boundaries``; the coordinates on an axis
    drawn in physical terms mapped onto its physical values (piecewise linearly between the
    grid's values: exact for a conversion that is linear in the parameter)."""
    from ..sweep.contours import read_boundaries

    out = {}
    for name, p in read_boundaries(stored.fields, stored.group_attrs).items():
        x_axis, y_axis = str(p.attrs.get("x_axis", "")), str(p.attrs.get("y_axis", ""))
        if x_axis not in stored.axes or y_axis not in stored.axes:
            continue

        def shown(axis, v):
            if axis not in axis_labels:
                return v
            model = np.asarray(stored.axes[axis], float)
            order = np.argsort(model)
            return np.interp(v, model[order], np.asarray(axes[axis], float)[order])

        lines = [(shown(x_axis, x), shown(y_axis, y), {a: float(shown(a, v)) for a, v in fixed.items()})
                 for x, y, fixed in p.lines()]
        out[name] = {"x_axis": x_axis, "y_axis": y_axis, "lines": lines, "attrs": dict(p.attrs)}
    return out


def _physical_axes(stored, attrs) -> tuple[dict, dict, dict]:
    """The grid axes as the plots draw them: an axis that the sweep file gave on a physical key
    (root attributes ``physical_axis_<parameter>``, ``_values``, ``_units``) in that key's values,
    unit and words, the others as stored."""
    axes, units, labels = dict(stored.axes), dict(stored.axis_units), {}
    for name in axes:
        key = attrs.get(f"physical_axis_{name}")
        if key is None:
            continue
        values = np.asarray(ast.literal_eval(str(attrs[f"physical_axis_{name}_values"])), dtype=float)
        if values.shape != axes[name].shape:
            continue
        axes[name] = values
        units[name] = str(attrs.get(f"physical_axis_{name}_units", ""))
        labels[name] = str(key).replace("_", " ")
    return axes, units, labels


def _boundary_axis(stored) -> str:
    dims = stored.field_dims.get(_BOUNDARY + "lower", ())
    return dims[0] if dims else ""
