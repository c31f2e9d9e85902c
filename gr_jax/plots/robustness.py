"""Plots of a Monte Carlo sweep (a sweep file with a ``samples`` section): the probability of
ground resonance against the rotor speed, and the quantiles of the limit-cycle amplitudes.

Both read the summaries over the samples that ``load_sweep_data`` makes of /summary and
/samples (``attrs["samples"]``, see ``from_file._samples_summary``), laid out over the grid's
axes but the sample index (Omega, and at most one more drawn as curves or columns).
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from ..plot_kinds import MAX_QUANTILE_COLUMNS
from ._common import MAX_CURVES, axis_label, curve_colors, evenly_spaced, place_legend, set_title, symbol, value_text
from .data import SweepData

#: At most this many values along x, the values are marked as well as joined.
COARSE = 40
#: Fraction of the axes' height, at its top, of the strip that marks the speeds where a quantile
#: is unbounded (the quantiles there are clipped at the top of the axis).
UNBOUNDED_STRIP = 0.08
UNBOUNDED_COLOR = "tab:red"
UNBOUNDED_LABEL = "unbounded (linearly unstable, no cycle)"
ODE_UNBOUNDED_LABEL = "some runs grow without bound (quantiles of the bounded runs)"
LIMIT_COLOR = "tab:red"

#: The probabilities drawn, by summary group: (dataset, legend words, colour alone, line style).
PROBABILITIES = {
    "linear": [("p_unstable", "rest state linearly unstable", "tab:red", "-")],
    "hb": [("p_limit_cycle", "a limit cycle exists", "tab:orange", "--"),
           ("p_exceeds", "a limit cycle exceeds {limits}", "tab:purple", "-.")],
    "ode": [("p_unbounded", "the motion grows without bound", "k", ":"),
            ("p_limit_cycle", "settles on a limit cycle", "tab:brown", (0, (5, 1, 1, 1, 1, 1)))],
}
GROUP_NAMES = {"linear": "linear stability", "hb": "harmonic balance", "ode": "time integration"}
GROUP_SHORT = {"linear": "linear", "hb": "HB", "ode": "ODE"}

#: The amplitude quantiles drawn, one row each: (group, dataset, y label, the limit it meets).
QUANTITIES = [
    ("hb", "lag_deg_quantiles", "HB lag amplitude\n" + r"$\xi_0/\kappa$ [deg]", "lag_deg"),
    ("hb", "theta_x0_quantiles", "HB roll amplitude\n" + r"$\theta_{x0}$ [rad]", "roll"),
    ("hb", "theta_z0_quantiles", "HB pitch amplitude\n" + r"$\theta_{z0}$ [rad]", "pitch"),
    ("ode", "xi_amp_deg_quantiles", "ODE largest blade lag\namplitude [deg]", "lag_deg"),
    ("ode", "theta_x_amp_quantiles", "ODE roll amplitude\n" + r"$|\theta_x|_{\max}$ [rad]", "roll"),
]
LIMIT_WORDS = {"lag_deg": "lag {:g} deg", "roll": "roll {:g} rad", "pitch": "pitch {:g} rad"}


def _summary(data: SweepData, kind: str) -> dict:
    summary = data.attrs.get("samples")
    if summary is None or not summary.get("summary"):
        raise ValueError(f"{kind} plot: needs the /summary of a Monte Carlo sweep (a sweep file with a samples "
                         "section), which this sweep does not hold")
    return summary


def _layout(data: SweepData, summary: dict, kind: str, x, curves, select, max_curves: int | None):
    """(x axis, curve axis or None, curve indices, take, fixed) for the summaries' axes:
    ``take(array)`` is the array at the ``select`` values (nearest), reordered to (curve, x,
    *extra), the curves drawn only (an evenly spaced subset of more than MAX_CURVES); ``fixed``
    the selected values as text. More than ``max_curves`` curve values is an error."""
    dims = list(summary["dims"])
    select = dict(select or {})
    index: dict[str, int] = {}
    for name, value in select.items():
        if name not in dims:
            raise ValueError(f"{kind} plot: select names {name!r}, which is not an axis of the summaries; they run "
                             f"over {', '.join(dims)}")
        values = np.asarray(data.axes[name], float)
        index[name] = int(np.argmin(np.abs(values - float(value))))
    free = [d for d in dims if d not in index]
    if not free:
        raise ValueError(f"{kind} plot: select fixes every axis ({', '.join(dims)}); keep one to draw along")
    x = x or ("Omega" if "Omega" in free else free[0])
    if x not in free:
        raise ValueError(f"{kind} plot: x={x!r} must be one of the axes the summaries run over ({', '.join(free)})")
    rest = [d for d in free if d != x]
    if curves is None and rest:
        curves = rest[0]
    if curves is not None and curves not in rest:
        raise ValueError(f"{kind} plot: curves={curves!r} must be an axis besides x ({', '.join(rest) or 'none'})")
    extra = [d for d in rest if d != curves]
    if extra:
        raise ValueError(f"{kind} plot: draws along x with one curve per value of one more axis; fix "
                         f"{', '.join(extra)} with select, e.g. select={{{extra[0]!r}: "
                         f"{float(data.axes[extra[0]][0]):.4g}}}")
    n_curves = data.axes[curves].size if curves else 1
    if max_curves is not None and n_curves > max_curves:
        raise ValueError(f"{kind} plot: {n_curves} values of {curves!r} (a column each), at most {max_curves}; fix "
                         "it with select")
    curve_index = evenly_spaced(n_curves, MAX_CURVES)

    def take(arr):
        arr = np.asarray(arr)
        idx = tuple(index.get(d, slice(None)) for d in dims)
        arr = arr[idx]
        kept = [d for d in dims if d not in index]
        order = ([kept.index(curves)] if curves else []) + [kept.index(x)]
        arr = np.moveaxis(arr, order, list(range(len(order))))
        return arr[curve_index] if curves else arr[None]

    fixed = [value_text(data, d, float(data.axes[d][i])) for d, i in index.items()]
    return x, curves, curve_index, take, fixed


def _sampled(summary: dict) -> str:
    """'P_x, sigma' drawn, as symbols."""
    names = [symbol(t.split("[")[0]) + (t[t.index("["):] if "[" in t else "") for t in summary.get("draws", {})]
    return ", ".join(names)


def _note(summary: dict, n_valid: list[np.ndarray]) -> str:
    """The samples counted, where fewer than all were."""
    counted = np.concatenate([np.asarray(v, float).ravel() for v in n_valid]) if n_valid else np.zeros(0)
    if counted.size and counted.min() < summary["n"]:
        return f"{int(counted.min())} to {int(counted.max())} of the {summary['n']} samples counted at a point"
    return ""


def probability(data: SweepData, *, x: str | None = None, curves: str | None = None,
                select: dict[str, float] | None = None) -> Figure:
    """The probability of each event the summaries count against the x axis (Omega), with its
    confidence band (the exact binomial interval at the samples section's confidence): one panel
    per analysis (linear: the rest state is unstable; harmonic balance: a limit cycle exists, one
    exceeds the ``limits``; time integration: the motion grows without bound, settles on a
    cycle), one curve per value of the ``curves`` axis (the summaries' other axis, if any).
    ``select`` fixes an axis at its nearest value. Needs /summary (a ``samples`` section).
    """
    summary = _summary(data, "probability")
    groups = [g for g in ("linear", "hb", "ode") if any(
        name in summary["summary"].get(g, {}) for name, *_ in PROBABILITIES[g])]
    if not groups:
        raise ValueError("probability plot: the /summary holds no probability (p_unstable, p_limit_cycle, "
                         "p_unbounded)")
    x, curves, curve_index, take, fixed = _layout(data, summary, "probability", x, curves, select, None)
    xv = np.asarray(data.axes[x], float)
    n_curves = curve_index.size
    colors = curve_colors(n_curves)
    marker = {"marker": "o", "ms": 3.0} if xv.size <= COARSE else {}
    limits = ", ".join(LIMIT_WORDS.get(k, k + " {:g}").format(v) for k, v in summary.get("limits", {}).items())
    fig = Figure(figsize=(7.6, 1.2 + 2.5 * len(groups)), layout="constrained")
    axs = fig.subplots(len(groups), 1, sharex=True, squeeze=False)[:, 0]
    handles, labels, n_valid = [], [], []
    for ax, group in zip(axs, groups):
        values = summary["summary"][group]
        if "n_valid" in values:
            n_valid.append(take(values["n_valid"]))
        for name, words, alone, style in PROBABILITIES[group]:
            if name not in values:
                continue
            p, lower, upper = (take(values[name + s]) for s in ("", "_lower", "_upper"))
            for c in range(n_curves):
                color = alone if n_curves == 1 else colors[c]
                ok = np.isfinite(lower[c]) & np.isfinite(upper[c])
                ax.fill_between(xv, lower[c], upper[c], where=ok, color=color, alpha=0.18, lw=0,
                                interpolate=False)
                ax.plot(xv, p[c], color=color, ls=style, lw=1.6, label=f"{group}/{name}", **marker)
            color = alone if n_curves == 1 else "0.3"
            handles.append((Patch(color=color, alpha=0.18, lw=0), Line2D([], [], color=color, ls=style, lw=1.6)))
            labels.append(f"{GROUP_SHORT[group]}: " + words.format(limits=limits or "the limits"))
        ax.set_ylim(-0.03, 1.03)
        ax.set_yticks([0.0, 0.25, 0.5, 0.75, 1.0])
        ax.set_ylabel("probability")
        ax.set_title(GROUP_NAMES[group], fontsize="small", loc="left")
        ax.grid(alpha=0.3)
    axs[-1].set_xlim(xv.min(), xv.max())
    axs[-1].set_xlabel(axis_label(data, x))
    title = None
    if curves:
        cv = np.asarray(data.axes[curves], float)
        handles = [Line2D([], [], color=col, lw=2) for col in colors] + handles
        labels = [f"{cv[i]:.4g}" for i in curve_index] + labels
        title = axis_label(data, curves)
        if curve_index.size < cv.size:
            title += f"\n({curve_index.size} of {cv.size} values)"
    place_legend(fig, axs[0], handles, labels, title=title)
    confidence = summary.get("confidence", float("nan"))
    what = _over_samples("probability of ground resonance", summary, fixed)
    note = f"bands: exact {100 * confidence:g} % binomial intervals"
    more = _note(summary, n_valid)
    set_title(fig, data, what, note + (f"; {more}" if more else ""))
    return fig


def _over_samples(what: str, summary: dict, fixed) -> str:
    """'<what> over n samples of <the drawn parameters> (<the fixed axes>)': a plot's subject."""
    text = f"{what} over {summary['n']} samples"
    drawn = _sampled(summary)
    if drawn:
        text += f" of {drawn}"
    if fixed:
        text += " (" + ", ".join(fixed) + ")"
    return text


def _levels(levels: np.ndarray):
    """(median index, [(low, high) index pairs, outermost first]) of symmetric quantile levels."""
    levels = np.asarray(levels, float)
    median = int(np.argmin(np.abs(levels - 0.5)))
    pairs = []
    for i in range(levels.size // 2):
        j = levels.size - 1 - i
        if np.isclose(levels[i] + levels[j], 1.0):
            pairs.append((i, j))
    return median, pairs


def _runs(mask: np.ndarray):
    """(start, stop) index pairs of the runs of True in ``mask`` (stop inclusive)."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    return list(zip(edges[::2], edges[1::2] - 1))


def _span(x: np.ndarray, start: int, stop: int) -> tuple[float, float]:
    """The x extent of points start..stop, reaching halfway to the neighbours (a lone point: a
    strip a grid step wide)."""
    lo = x[start] if start == 0 else 0.5 * (x[start - 1] + x[start])
    hi = x[stop] if stop == x.size - 1 else 0.5 * (x[stop] + x[stop + 1])
    return lo, hi


def quantiles(data: SweepData, *, x: str | None = None, curves: str | None = None,
              select: dict[str, float] | None = None) -> Figure:
    """Quantiles over the samples of the limit-cycle amplitudes against the x axis (Omega): the
    median as a line, the 25-75 % band darker, the 5-95 % band lighter; one row per amplitude
    (harmonic balance: lag [deg], roll (and pitch) [rad]; time integration: the largest blade's
    lag [deg], roll [rad]), one column per value of the ``curves`` axis (the summaries' other
    axis, if any). A sample that is linearly unstable with no limit cycle has no bounded
    amplitude (+inf): quantiles that reach it are clipped at the top of the axis, and a hatched
    strip there marks those speeds. ``select`` fixes an axis at its nearest value. Needs
    /summary/hb or /summary/ode (a ``samples`` section).
    """
    summary = _summary(data, "quantiles")
    rows = [row for row in QUANTITIES if row[1] in summary["summary"].get(row[0], {})]
    if not rows:
        raise ValueError("quantiles plot: the /summary holds no amplitude quantiles (needs analyses.hb or "
                         "analyses.ode)")
    x, curves, curve_index, take, fixed = _layout(data, summary, "quantiles", x, curves, select,
                                                  MAX_QUANTILE_COLUMNS)
    xv = np.asarray(data.axes[x], float)
    n_cols = curve_index.size
    levels = summary.get("quantile")
    levels = np.asarray(levels if levels is not None else (0.05, 0.25, 0.5, 0.75, 0.95), float)
    median, pairs = _levels(levels)
    marker = {"marker": "o", "ms": 3.0} if xv.size <= COARSE else {}
    fig = Figure(figsize=(max(6.4, 4.6 * n_cols), 1.2 + 2.4 * len(rows)), layout="constrained")
    # Each panel its own y range: a column's amplitudes may be orders of magnitude above another's.
    axs = fig.subplots(len(rows), n_cols, sharex=True, squeeze=False)
    alphas = np.linspace(0.2, 0.45, max(len(pairs), 1))     # outer band lightest
    limits = summary.get("limits", {})
    marks: dict[str, tuple] = {}
    for r, (group, name, label, limit) in enumerate(rows):
        q = np.asarray(take(summary["summary"][group][name]), float)      # (curve, x, level)
        # Where a quantile is +inf (harmonic balance: unstable without a cycle) or, for time
        # integration, where some runs are unbounded (their amplitude is left out of the quantiles).
        unbounded = np.isposinf(q).any(axis=-1)                            # (curve, x)
        if group == "ode" and "p_unbounded" in summary["summary"]["ode"]:
            runs_unbounded = np.asarray(take(summary["summary"]["ode"]["p_unbounded"]), float) > 0
        else:
            runs_unbounded = np.zeros_like(unbounded)
        for c in range(n_cols):
            ax = axs[r, c]
            finite = q[c][np.isfinite(q[c])]
            bound = limits.get(limit)
            top = max(float(finite.max()) if finite.size else 0.0, 1.1 * bound if bound else 0.0)
            top = top if top > 0 else 1.0
            strip = unbounded[c] | runs_unbounded[c]
            ceiling = 1.08 * top / ((1.0 - UNBOUNDED_STRIP) if strip.any() else 1.0)
            shown = np.where(np.isposinf(q[c]), ceiling, q[c])                # (x, level)
            for (lo, hi), alpha in zip(pairs, alphas):
                ok = np.isfinite(shown[:, lo]) & np.isfinite(shown[:, hi])
                ax.fill_between(xv, shown[:, lo], shown[:, hi], where=ok, color="tab:blue", alpha=alpha,
                                lw=0, label=f"{levels[lo]:g}-{levels[hi]:g}")
            ax.plot(xv, shown[:, median], color="navy", lw=1.6, label="median", **marker)
            for mask, hatch, words in ((unbounded[c], "////", UNBOUNDED_LABEL + ": clipped at the top"),
                                       (runs_unbounded[c] & ~unbounded[c], "\\\\", ODE_UNBOUNDED_LABEL)):
                for start, stop in _runs(mask):
                    marks[words] = (Patch(facecolor="none", edgecolor=UNBOUNDED_COLOR, hatch=hatch, lw=0.8), words)
                    ax.axvspan(*_span(xv, start, stop), ymin=1.0 - UNBOUNDED_STRIP, ymax=1.0, facecolor="none",
                               edgecolor=UNBOUNDED_COLOR, hatch=hatch, lw=0.8, label="unbounded")
            if bound:
                words = f"limits.{limit} = {bound:g} " + ("deg" if limit == "lag_deg" else "rad")
                marks[words] = (Line2D([], [], color=LIMIT_COLOR, ls="--", lw=1.2), words)
                ax.axhline(bound, color=LIMIT_COLOR, ls="--", lw=1.2, label=words)
            ax.set_ylim(0.0, ceiling)
            ax.set_xlim(xv.min(), xv.max())
            ax.grid(alpha=0.3)
            if c == 0:
                ax.set_ylabel(label)
            if r == len(rows) - 1:
                ax.set_xlabel(axis_label(data, x))
            if curves and r == 0:
                ax.set_title(value_text(data, curves, float(data.axes[curves][curve_index[c]])), fontsize="small")
    handles = [Line2D([], [], color="navy", lw=1.6, **marker)]
    labels = [f"median ({100 * levels[median]:g} %)"]
    for (lo, hi), alpha in zip(reversed(pairs), reversed(alphas)):
        handles.append(Patch(color="tab:blue", alpha=alpha, lw=0))
        labels.append(f"{100 * levels[lo]:g}-{100 * levels[hi]:g} % of the samples")
    for handle, words in marks.values():
        handles.append(handle)
        labels.append(words)
    # Below the panels: the bands fill the axes, so no corner inside them is free of data.
    for ncols in range(min(3, len(handles)), 0, -1):      # as many columns as fit the figure's width
        legend = fig.legend(handles, labels, loc="outside lower center", ncols=ncols, fontsize="small")
        fig.draw_without_rendering()
        if ncols == 1 or legend.get_window_extent().width <= 0.98 * fig.bbox.width:
            break
        legend.remove()
    what = _over_samples("limit-cycle amplitude quantiles", summary, fixed)
    n_valid = [take(summary["summary"][g]["n_valid"]) for g in sorted({row[0] for row in rows})
               if "n_valid" in summary["summary"][g]]
    note = "no cycle at a stable rest state counts as 0"
    more = _note(summary, n_valid)
    set_title(fig, data, what, note + (f"; {more}" if more else ""))
    return fig


__all__ = ["probability", "quantiles"]
