"""The required-value chart: the smallest stabilising value of a parameter against a grid axis.

Reads the summary that ``load_sweep_data`` makes of /required (``attrs["required"]``): the
required value over the grid axes but Omega, its status, the upper edge of the stable interval.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from ..plot_kinds import MAX_PANELS
from ..results import REQUIRED
from ._common import axis_label, curve_colors, place_legend, set_title, symbol, unit_suffix, value_text
from .data import SweepData

#: Fill of the unstable region below a single curve, and of the x range where no value suffices.
UNSTABLE = "0.3"
NONE = "tab:red"
#: At most this many values along x, the values are marked as well as joined.
COARSE = 40


def _runs(mask: np.ndarray):
    """(start, stop) index pairs of the runs of True in ``mask`` (stop inclusive)."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    return list(zip(edges[::2], edges[1::2] - 1))


def _span(x: np.ndarray, start: int, stop: int) -> tuple[float, float]:
    """The x extent of points start..stop, reaching halfway to the neighbours."""
    lo = x[start] if start == 0 else 0.5 * (x[start - 1] + x[start])
    hi = x[stop] if stop == x.size - 1 else 0.5 * (x[stop] + x[stop + 1])
    return lo, hi


def required(data: SweepData, *, x: str | None = None, curves: str | None = None,
             select: dict[str, float] | None = None) -> Figure:
    """The required value of ``analyses.required``'s parameter against the x axis (the first grid
    axis but Omega with more than one value), one curve per value of the ``curves`` axis (the next
    one). Below a curve the rotor is unstable somewhere in the speed range; where no value in
    [lower, upper] suffices (status none) the x range is shaded; the upper edge of the stable
    interval (too much of the parameter destabilises again) is dashed, the region above it hatched.
    ``select`` fixes the other axes at their nearest values. Needs /required (analyses.required).
    """
    summary = data.attrs.get("required")
    if summary is None:
        raise ValueError("required plot: needs dataset 'required/status' (analyses.required), which this sweep does not "
                         f"hold (it holds: {', '.join(sorted(data.fields))})")
    dims = list(summary["dims"])
    arrays = {k: np.asarray(summary[k], float) for k in ("value", "upper_edge", "status")}
    select = dict(select or {})
    for name in list(dims):
        if name in select:
            values = np.asarray(summary["axes"][name], float)
            i = int(np.argmin(np.abs(values - float(select[name]))))
            arrays = {k: np.take(v, i, axis=dims.index(name)) for k, v in arrays.items()}
            dims.remove(name)
    long = [d for d in dims if d in summary["axes"] and len(summary["axes"][d]) > 1]
    x = x or (long[0] if long else None)
    if x is None or x not in dims:
        raise ValueError(f"required plot: needs an axis to draw along besides Omega (the required value is over "
                         f"{', '.join(dims) or 'no axis'})")
    rest = [d for d in dims if d != x]
    if curves is None:
        curves = next((d for d in rest if d in long), None)
    elif curves not in rest:
        raise ValueError(f"required plot: curves must be a grid axis besides Omega and x, got {curves!r}")
    extra = [d for d in rest if d != curves and len(summary["axes"].get(d, [0])) > 1]
    if extra:
        raise ValueError(f"required plot: draws one curve per value of one axis; fix {', '.join(extra)} with select")
    order = [dims.index(curves)] if curves else []
    order.append(dims.index(x))
    arrays = {k: np.moveaxis(v, order, list(range(len(order)))) for k, v in arrays.items()}
    arrays = {k: v.reshape((-1 if curves else 1, len(summary["axes"][x]))) for k, v in arrays.items()}
    n_curves = arrays["value"].shape[0]
    if n_curves > 2 * MAX_PANELS:
        raise ValueError(f"required plot: {n_curves} curves of {curves}, at most {2 * MAX_PANELS}; fix it with select")
    xv = np.asarray(data.axes.get(x, summary["axes"][x]), float)
    name, units = summary["parameter"], summary["units"]
    lower, upper = float(summary["lower"]), float(summary["upper"])
    colors = curve_colors(n_curves)
    marker = {"marker": "o", "ms": 3.5} if xv.size <= COARSE else {}  # a lone point of a coarse grid shows
    fig = Figure(figsize=(7.6, 4.8), layout="constrained")
    ax = fig.add_subplot()
    for c in range(n_curves):
        value, edge, status = arrays["value"][c], arrays["upper_edge"][c], arrays["status"][c]
        color = colors[c]
        ax.plot(xv, value, color=color, lw=1.6, **marker)
        ax.fill_between(xv, lower, value, where=np.isfinite(value), color=UNSTABLE if n_curves == 1 else color,
                        alpha=0.12 if n_curves == 1 else 0.06, lw=0)
        if np.isfinite(edge).any():
            ax.plot(xv, edge, color=color, lw=1.2, ls="--", **({**marker, "mfc": "none"} if marker else {}))
            ax.fill_between(xv, edge, upper, where=np.isfinite(edge), facecolor="none", edgecolor="0.45",
                            hatch="//", lw=0)
        for start, stop in _runs(status == REQUIRED.none):
            ax.axvspan(*_span(xv, start, stop), color=NONE, alpha=0.18 if n_curves == 1 else 0.08, lw=0)
        for start, stop in _runs(status == REQUIRED.failed):
            ax.axvspan(*_span(xv, start, stop), facecolor="none", edgecolor="r", hatch="xx", lw=0)
    if summary.get("spacing") == "log":
        ax.set_yscale("log")
    ax.set_ylim(lower, upper)
    ax.set_xlim(xv.min(), xv.max())
    ax.set_xlabel(axis_label(data, x))
    ax.set_ylabel(f"required {symbol(name)}{unit_suffix(units)}")
    ax.grid(alpha=0.3)
    handles, labels = [], []
    title = None
    if curves:
        cv = np.asarray(data.axes.get(curves, summary["axes"][curves]), float)
        handles += [Line2D([], [], color=col, lw=2) for col in colors]
        labels += [f"{v:.4g}" for v in cv]
        title = axis_label(data, curves)
    handles += [Line2D([], [], color="k", lw=1.6), Patch(color=UNSTABLE, alpha=0.12),
                Line2D([], [], color="k", lw=1.2, ls="--"), Patch(facecolor="none", edgecolor="0.45", hatch="//"),
                Patch(color=NONE, alpha=0.18)]
    labels += [f"required {symbol(name)}: stable at every speed", "unstable at some speed",
               f"upper edge: more {symbol(name)} destabilises", f"too much {symbol(name)}",
               f"no {symbol(name)} in [{lower:g}, {upper:g}] suffices"]
    place_legend(fig, ax, handles, labels, title=title, loc="lower right")
    speeds = f"$\\Omega$ = {summary['Omega_min']:.3g} to {summary['Omega_max']:.3g} Hz"
    fixed = ", ".join(value_text(data, d, float(np.asarray(summary["axes"][d]).reshape(-1)[0]))
                      for d in rest if d != curves and d in summary["axes"] and d in data.axes)
    set_title(fig, data, f"required {symbol(name)} for stability over {speeds}" + (f" ({fixed})" if fixed else ""))
    return fig


__all__ = ["required"]
