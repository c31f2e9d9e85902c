"""Plots over the grid: limit-cycle amplitude, linear growth rate, 2-D stability maps, and
harmonic balance against time integration (the paper's Figs. 2-4)."""

from __future__ import annotations

import numpy as np
from matplotlib import colormaps, patheffects
from matplotlib.colors import BoundaryNorm, ListedColormap, LogNorm
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.transforms import blended_transform_factory

from ._common import (
    Layout, axis_label, choose_scale, curve_colors, field_units, gappy_line, hb_branches,
    line_layout, ode_status_masks, panel_figure, place_legend, scale_axis, set_title, symbol,
    value_text,
)
from .data import SweepData

ROLL_AMPLITUDE = r"limit-cycle roll amplitude $\theta_{x0}$"
ROLL_AMPLITUDE_ODE = r"roll amplitude $|\theta_x|_{\max}$ over the final window"
LAMBDA = r"fuselage whirl frequency $\lambda$"

REGIME_DEFAULT = {-1: "not_computed", 0: "stable", 1: "limit_cycle", 2: "unbounded",
                  3: "disturbance_dependent", 4: "failed"}
REGIME_COLORS = {
    "not_computed": "#ffffff", "stable": "#a6d96a", "limit_cycle": "#fdae61", "unbounded": "#d7191c",
    "disturbance_dependent": "#7b3294", "failed": "#404040",
}

_BOUNDARY_STYLE = dict(color="k", ls="--", lw=1.4,
                       path_effects=[patheffects.withStroke(linewidth=3.0, foreground="w")])


# No seams between cells; rasterised so that a fine grid does not make a huge PDF.
_MESH = dict(edgecolors="none", antialiased=False, rasterized=True)


def _prepare(data: SweepData, select):
    return data.sel(**select) if select else data


def _curve_entries(data: SweepData, layout: Layout, colors):
    """(handles, labels, legend title) of the curve colours, titled with the curve axis and its unit."""
    if layout.curves is None:
        return [], [], None
    values = data.axes[layout.curves]
    handles = [Line2D([], [], color=c, lw=2) for c in colors]
    labels = [f"{values[i]:.4g}" for i in layout.curve_index]
    title = axis_label(data, layout.curves)
    if layout.curve_index.size < values.size:
        title += f"\n({layout.curve_index.size} of {values.size} values)"
    return handles, labels, title


def _legend(fig, ax, data: SweepData, layout: Layout, colors, entries, loc="best"):
    """One legend for the figure: the curve colours (titled with the curve axis), then the
    method or style ``entries`` [(handle, label)]; inside ``ax`` when it fits (place_legend)."""
    handles, labels, title = _curve_entries(data, layout, colors)
    handles += [h for h, _ in entries]
    labels += [lbl for _, lbl in entries]
    if not handles:
        return None
    return place_legend(fig, ax, handles, labels, title=title, loc=loc)


def _panel_title(ax, data: SweepData, layout: Layout, p: int):
    if layout.panels is not None:
        ax.set_title(value_text(data, layout.panels, data.axes[layout.panels][p]), fontsize="medium")


#: A time-integration amplitude [rad] above which a settled run is on a limit cycle, not at rest.
LIMIT_CYCLE_AMPLITUDE = 1e-2


def _on_cycle(amp, settled):
    """Settled time-integration amplitudes of runs on a limit cycle (NaN elsewhere): the values
    that decide an amplitude axis's scale (a run at rest has no cycle to measure)."""
    amp = np.asarray(amp, float)
    return np.where(settled & (amp > LIMIT_CYCLE_AMPLITUDE), amp, np.nan)


def _ode_points(ax, x, y, settled, growing, color, log: bool):
    """Time-integration amplitudes as markers; growing or unbounded runs as triangles at the top;
    on a log axis, settled runs below it (at rest) as triangles pointing down at the bottom."""
    y = np.asarray(y, float)
    ok = settled & np.isfinite(y)
    trans = blended_transform_factory(ax.transData, ax.transAxes)
    if log:
        rest = ok & (y < ax.get_ylim()[0])
        ok &= ~rest
        if rest.any():
            ax.plot(x[rest], np.full(rest.sum(), 0.02), ls="none", marker="v", ms=5, mfc="none",
                    color=color, transform=trans, clip_on=False)
    ax.plot(x[ok], y[ok], ls="none", marker="o", ms=4.5, mfc="none", mew=1.2, color=color)
    if growing.any():
        ax.plot(x[growing], np.full(growing.sum(), 0.98), ls="none", marker="^", ms=5, color=color,
                transform=trans, clip_on=False)


def _amplitude_axes(ax, data, layout, p, colors, hb_amp, ode_amp, settled, growing) -> str:
    """Draw one panel of amplitudes; the y scale from the harmonic-balance branches and the runs
    on a limit cycle (log beyond two decades), with headroom for the growing-run triangles."""
    x = data.axes[layout.x]
    cycles = [hb_amp[p] if hb_amp is not None else None,
              _on_cycle(ode_amp[p], settled[p]) if ode_amp is not None else None]
    if all(c is None or not np.isfinite(c).any() for c in cycles) and ode_amp is not None:
        cycles = [ode_amp[p]]
    yscale = scale_axis(ax, "y", *cycles, bottom_zero=True, headroom=1.12)
    for color, c in zip(colors, layout.curve_index):
        if hb_amp is not None:
            for b in range(hb_amp.shape[-1]):
                gappy_line(ax, x, hb_amp[p, c, :, b], color=color, lw=1.6)
        if ode_amp is not None:
            _ode_points(ax, x, ode_amp[p, c], settled[p, c], growing[p, c], color, yscale == "log")
    ax.set_xlabel(axis_label(data, layout.x))
    scale_axis(ax, "x", x)
    ax.grid(alpha=0.3, which="major")
    return yscale


def _method_entries(hb: bool, ode: bool, growing: bool, rest: bool = False):
    entries = []
    if hb:
        entries.append((Line2D([], [], color="0.3", lw=1.6), "harmonic balance (every branch)"))
    if ode:
        entries.append((Line2D([], [], color="0.3", ls="none", marker="o", mfc="none", mew=1.2),
                        "time integration"))
    if ode and growing:
        entries.append((Line2D([], [], color="0.3", ls="none", marker="^"),
                        "time integration: growing / unbounded"))
    if ode and rest:
        entries.append((Line2D([], [], color="0.3", ls="none", marker="v", mfc="none"),
                        "time integration: at rest (below the axis)"))
    return entries


def amplitude(data: SweepData, *, x: str | None = None, curves: str | None = None,
              panels: str | None = None, select: dict[str, float] | None = None) -> Figure:
    """Limit-cycle roll amplitude against rotor speed (the paper's Figs. 2 and 3).

    Harmonic balance (``hb/theta_x0``) as solid lines, every branch (sorted by amplitude, so the
    lines join like solutions); time integration (``ode/theta_x_amp``) as open circles where it
    settled, as triangles at the top where it kept growing. One colour per value of the second
    grid axis, one panel per value of a third. The amplitude axis is logarithmic where the limit
    cycles span more than two decades (``choose_scale``); runs at rest then sit as open
    triangles at its bottom edge.

    Args:
        data: the sweep; needs ``hb/theta_x0`` or ``ode/theta_x_amp``.
        x: the x axis (default ``Omega``, else the first grid axis).
        curves, panels: the axes drawn as coloured curves and as panels (default: the remaining
            axes in grid order).
        select: fix further axes at the nearest grid value, e.g. ``{"m_hx": 0.5}``.
    """
    data = _prepare(data, select)
    has_hb, has_ode = data.has("hb/theta_x0"), data.has("ode/theta_x_amp")
    if not (has_hb or has_ode):
        data.require("amplitude", "hb/theta_x0")
    layout = line_layout(data, "amplitude", x, curves, panels)
    hb_amp = layout.arrange(data, hb_branches(data)[0]) if has_hb else None
    ode_amp = layout.arrange(data, np.asarray(data.fields["ode/theta_x_amp"], float)) if has_ode else None
    settled, growing = (layout.arrange(data, m) for m in ode_status_masks(data))
    growing = growing if has_ode else np.zeros_like(growing)
    colors = curve_colors(layout.curve_index.size)
    fig, panels_ax = panel_figure(layout.panel_index.size)
    unit = field_units(data, "hb/theta_x0" if has_hb else "ode/theta_x_amp", "rad")
    rest = False
    for p, (ax,) in enumerate(panels_ax):
        scale = _amplitude_axes(ax, data, layout, p, colors, hb_amp, ode_amp, settled, growing)
        rest |= scale == "log" and any(ln.get_marker() == "v" for ln in ax.get_lines())
        ax.set_ylabel(f"{ROLL_AMPLITUDE if has_hb else ROLL_AMPLITUDE_ODE} [{unit}]")
        _panel_title(ax, data, layout, p)
    _legend(fig, panels_ax[0][0], data, layout, colors,
            _method_entries(has_hb, has_ode, bool(growing.any()), rest))
    set_title(fig, data, "limit-cycle roll amplitude")
    return fig


def _unstable_bands(x: np.ndarray, g: np.ndarray) -> list[tuple[float, float]]:
    """Intervals of x where g > 0, edges by linear interpolation of g between grid points."""
    pos = np.isfinite(g) & (g > 0)
    bands = []
    i = 0
    n = x.size
    while i < n:
        if not pos[i]:
            i += 1
            continue
        j = i
        while j + 1 < n and pos[j + 1]:
            j += 1

        def edge(a, b):
            if not np.isfinite(g[a]) or g[a] == g[b]:
                return x[b]
            return x[a] + (x[b] - x[a]) * g[a] / (g[a] - g[b])

        lo = x[i] if i == 0 else edge(i - 1, i)
        hi = x[j] if j == n - 1 else edge(j, j + 1)
        bands.append((float(lo), float(hi)))
        i = j + 1
    return bands


def growth_rate(data: SweepData, *, x: str | None = None, curves: str | None = None,
                panels: str | None = None, select: dict[str, float] | None = None) -> Figure:
    """Linear growth rate (largest real part of the multiblade eigenvalues, Hz) against rotor speed.

    A zero line, and the linearly unstable band (growth rate > 0, edges interpolated) shaded.
    Curves per value of the second grid axis; where they coincide (a parameter with no linear
    effect, such as a hydraulic damper) one curve is drawn and the legend says so.

    Args: as :func:`amplitude`; needs ``linear/growth_rate``.
    """
    data = _prepare(data, select)
    data.require("growth_rate", "linear/growth_rate")
    layout = line_layout(data, "growth_rate", x, curves, panels)
    g = layout.arrange(data, np.asarray(data.fields["linear/growth_rate"], float))
    xv = data.axes[layout.x]
    unit = field_units(data, "linear/growth_rate", "Hz")
    fig, panels_ax = panel_figure(layout.panel_index.size)
    all_same = layout.curves is not None and bool(np.allclose(
        g[:, layout.curve_index], g[:, layout.curve_index[:1]], rtol=1e-9, atol=1e-12, equal_nan=True))
    curve_index = layout.curve_index[:1] if all_same else layout.curve_index
    colors = curve_colors(curve_index.size)
    for p, (ax,) in enumerate(panels_ax):
        ax.axhline(0.0, color="0.4", lw=0.8)
        for color, c in zip(colors, curve_index):
            gappy_line(ax, xv, g[p, c], color=color, lw=1.6)
            for lo, hi in _unstable_bands(xv, g[p, c]):
                ax.axvspan(lo, hi, color="C3" if len(curve_index) == 1 else color, alpha=0.12, lw=0)
        ax.set_xlabel(axis_label(data, layout.x))
        ax.set_ylabel(f"linear growth rate [{unit}]")
        scale_axis(ax, "x", xv)
        scale_axis(ax, "y", g[p, curve_index])
        ax.grid(alpha=0.3)
        _panel_title(ax, data, layout, p)
    ax0 = panels_ax[0][0]
    band = (Patch(color="C3" if len(curve_index) == 1 else "0.5", alpha=0.2), "linearly unstable")
    if all_same:
        values = data.axes[layout.curves]
        place_legend(fig, ax0, [Line2D([], [], color="k", lw=1.6), band[0]],
                     [f"every {symbol(layout.curves)} ({values.size} values: no linear effect)", band[1]])
    else:
        _legend(fig, ax0, data, Layout(layout.x, layout.curves, layout.panels, curve_index,
                                       layout.panel_index), colors, [band])
    floquet = "Floquet" in str(data.field_attrs.get("linear/growth_rate", {}).get("description", ""))
    set_title(fig, data, "linear stability: largest Floquet growth rate (blades differ)" if floquet
              else "linear stability: largest real part of the multiblade eigenvalues")
    return fig


def _edges(v: np.ndarray, log: bool) -> np.ndarray:
    """Cell edges around axis values (midpoints; log midpoints on a log axis)."""
    if v.size == 1:
        return np.array([v[0] * 0.9, v[0] * 1.1]) if v[0] else np.array([-0.5, 0.5])
    w = np.log(v) if log else v
    mid = 0.5 * (w[1:] + w[:-1])
    e = np.concatenate([[w[0] - (mid[0] - w[0])], mid, [w[-1] + (w[-1] - mid[-1])]])
    e = np.exp(e) if log else e
    if v[0] >= 0 > e[0]:
        e[0] = 0.0          # a non-negative parameter (a damper, a speed): no cell below zero
    return e


def _is_log_spaced(v: np.ndarray) -> bool:
    if v.size < 3 or np.any(v <= 0):
        return False
    d, r = np.diff(v), np.diff(np.log(v))
    return not np.allclose(d, d[0], rtol=1e-6) and np.allclose(r, r[0], rtol=1e-6)


def _map_amplitude(data: SweepData, source: str | None):
    """(grid array, colour-bar label) of the roll amplitude to colour a map with."""
    has_hb, has_ode = data.has("hb/theta_x0"), data.has("ode/theta_x_amp")
    if source is None:
        # The harmonic balance does not see the initial disturbance; over theta_x0 only time
        # integration tells the maps apart.
        # Nor where it does not apply (blades that differ): there too time integration colours the map.
        not_applicable = data.has("hb/status") and bool(np.any(np.asarray(data.fields["hb/status"]) == 1))
        source = "ode" if has_ode and ("theta_x0" in data.dims or not has_hb or not_applicable) else (
            "hb" if has_hb else None)
    if source == "hb":
        data.require("map", "hb/theta_x0")
        amp = hb_branches(data)[0][..., 0]
        return amp, (f"largest limit-cycle roll amplitude $\\theta_{{x0}}$ "
                     f"[{field_units(data, 'hb/theta_x0', 'rad')}]\n(harmonic balance; grey: none)")
    if source == "ode":
        data.require("map", "ode/theta_x_amp")
        settled, _ = ode_status_masks(data)
        amp = np.where(settled, np.asarray(data.fields["ode/theta_x_amp"], float), np.nan)
        return amp, (f"roll amplitude over the final window "
                     f"[{field_units(data, 'ode/theta_x_amp', 'rad')}]\n(time integration; grey: not settled)")
    if source is not None:
        raise ValueError(f"map plot: amplitude_source must be 'hb', 'ode' or None, got {source!r}")
    return None, None


def _overlay_boundary(ax, data: SweepData, x: str, y: str) -> bool:
    b = data.boundary
    if not b or x != "Omega" or b.get("axis") != y:
        return False
    values = np.asarray(b["values"], float)
    lower = np.asarray(b["lower"], float).reshape(values.size, -1)
    upper = np.asarray(b["upper"], float).reshape(values.size, -1)
    for edges in (lower, upper):
        for j in range(edges.shape[1]):
            ax.plot(edges[:, j], values, **_BOUNDARY_STYLE)
    return True


#: Markers on a threshold curve at most (every k-th column beyond): a fine map keeps a line.
MAX_CURVE_MARKERS = 25

_HB_THRESHOLD_STYLE = dict(color="w", lw=1.4, ls="--",
                           path_effects=[patheffects.withStroke(linewidth=2.8, foreground="k")])


_HALO = [patheffects.withStroke(linewidth=3.4, foreground="w")]
#: How each kind of /map/boundaries line is drawn (limits and threshold levels take the next
#: colour of their list, one per limit or level).
_LINE_STYLES = {
    "linear": dict(color="k", ls="-", lw=2.2, path_effects=_HALO),
    "cycles": dict(color="#c2185b", ls="-.", lw=1.8, path_effects=_HALO),
}
_LIMIT_COLORS = ("#e65100", "#1565c0", "#2e7d32")
_LEVEL_COLORS = ("#4a148c", "#6a1b9a", "#8e24aa", "#ab47bc", "#ce93d8")


def _line_entries(data: SweepData) -> list[tuple[str, dict, str]]:
    """(name, style, legend label) of every boundary of ``data.boundaries``, in a fixed order."""
    out = []
    limits = levels = 0
    order = {"linear": 0, "cycles": 1, "limits": 2, "threshold": 3}
    for name in sorted(data.boundaries, key=lambda n: (order.get(n.split("/")[0], 4), n)):
        b = data.boundaries[name]
        attrs = b.get("attrs", {})
        if name in _LINE_STYLES:
            label = "linear stability boundary" if name == "linear" else "limit cycles exist (boundary)"
            out.append((name, _LINE_STYLES[name], label))
        elif name.startswith("limits/"):
            words = {"lag_deg": "lag", "roll": "roll", "pitch": "pitch"}.get(name.split("/", 1)[1], name)
            label = f"{words} {float(attrs.get('limit', np.nan)):g} {attrs.get('limit_units', '')}".strip()
            out.append((name, dict(color=_LIMIT_COLORS[limits % len(_LIMIT_COLORS)], ls=(0, (1.5, 1.2)), lw=2.0,
                                   path_effects=_HALO), label))
            limits += 1
        elif name.startswith("threshold/"):
            label = f"threshold {float(attrs.get('level', np.nan)):g} {attrs.get('level_units', 'rad')}"
            out.append((name, dict(color=_LEVEL_COLORS[levels % len(_LEVEL_COLORS)], ls="--", lw=1.6,
                                   path_effects=_HALO), label))
            levels += 1
        elif name == "threshold":
            out.append((name, dict(color="k", lw=1.6, marker="s", ms=3.0, path_effects=_HALO),
                        "disturbance threshold"))
    return out


def _overlay_lines(ax, data: SweepData, x: str, y: str, skip=()) -> list[tuple[dict, str]]:
    """Draw the boundaries of ``data.boundaries`` that lie in the (x, y) plane; returns the
    (style, label) of those drawn (a boundary with no line in this slice is not listed)."""
    drawn = []
    for name, style, label in _line_entries(data):
        if name in skip:
            continue
        b = data.boundaries[name]
        if (b["x_axis"], b["y_axis"]) == (x, y):
            swap = False
        elif (b["x_axis"], b["y_axis"]) == (y, x):
            swap = True
        else:
            continue
        lines = b["lines"]
        for lx, ly, _ in lines:
            ax.plot(*((ly, lx) if swap else (lx, ly)), **style)
        if lines:
            drawn.append((style, label))
    return drawn


def _overlay_threshold(ax, data: SweepData, x: str, y: str) -> bool:
    """Disturbance thresholds over a (column axis, theta_x0) map: time integration and HB."""
    t = data.attrs.get("threshold")
    if not t or y != "theta_x0" or t.get("axis") != x:
        return False
    values = np.asarray(t["values"], float)
    every = max(1, -(-values.size // MAX_CURVE_MARKERS))
    ax.plot(values, np.asarray(t["threshold"], float), color="k", lw=1.6, marker="s", ms=3.5,
            markevery=every)
    hb = np.asarray(t["hb_threshold"], float)
    applies = np.asarray(t["hb_applies"], bool)
    ax.plot(values, hb, **_HB_THRESHOLD_STYLE)
    marks = np.zeros(values.size, bool)
    marks[::every] = True
    marks &= applies
    ax.plot(values[marks], hb[marks], ls="none", marker="o", ms=4, mfc="w", mec="k")
    return True


def stability_map(data: SweepData, *, x: str | None = None, y: str | None = None,
                  select: dict[str, float] | None = None, amplitude_source: str | None = None) -> Figure:
    """2-D stability map over two grid axes (x = Omega when present): the ``map`` plot kind.

    Panels, side by side, as the data allow: the roll amplitude as a heatmap (largest
    harmonic-balance branch, or the time-integration amplitude where ``theta_x0`` is an axis or
    there is no harmonic balance; ``amplitude_source`` = "hb" / "ode" overrides); the regime
    (``map/regime``) in discrete colours with a legend of the code meanings; the linear growth
    rate (diverging colours, only when there is neither amplitude nor regime). The edges of the
    linearly unstable Omega band (``boundary``) are drawn over every panel as dashed curves, and
    the map's boundaries (``boundaries``, /map/boundaries) in this plane, each kind in its own
    style with a legend entry.
    """
    data = _prepare(data, select)
    dims = list(data.dims)
    if len(dims) != 2:
        hint = (f"; fix the others with select=, e.g. select={{{dims[2]!r}: {data.axes[dims[2]][0]:.4g}}}"
                if len(dims) > 2 else "")
        raise ValueError(f"map plot: needs a 2-D grid, this one has axes {dims}{hint}")
    x = x or ("Omega" if "Omega" in dims else dims[0])
    if x not in dims:
        raise ValueError(f"map plot: x={x!r} is not a grid axis; the axes are {dims}")
    y = y or next(d for d in dims if d != x)
    if y not in dims or y == x:
        raise ValueError(f"map plot: y={y!r} must be the other grid axis; the axes are {dims}")
    transpose = dims.index(x) == 1

    def grid(a):  # -> (y, x) for pcolormesh
        return a if transpose else a.T

    amp, amp_label = _map_amplitude(data, amplitude_source)
    # The colour scale from the limit cycles: runs at rest (time integration) have none.
    amp_scale = None if amp is None else (
        np.where(amp > LIMIT_CYCLE_AMPLITUDE, amp, np.nan) if "time integration" in amp_label else amp)
    has_regime = data.has("map/regime")
    panels = []
    if amp is not None:
        panels.append("amplitude")
    if has_regime:
        panels.append("regime")
    # A sweep reduced over Omega (linear/worst_Omega) shows its worst growth rate beside the regime.
    if not panels or (data.has("linear/worst_Omega") and data.has("linear/growth_rate")):
        if data.has("linear/growth_rate"):
            panels.append("growth")
        else:
            data.require("map", "map/regime")
    xv, yv = data.axes[x], data.axes[y]
    xlog, ylog = _is_log_spaced(xv), _is_log_spaced(yv)
    xe, ye = _edges(xv, xlog), _edges(yv, ylog)
    fig = Figure(figsize=(5.6 * len(panels) + 1.0, 4.6), layout="constrained")
    axs = fig.subplots(1, len(panels), squeeze=False, sharey=True)[0]
    drew_boundary = False
    line_labels: dict[str, dict] = {}
    regime_entries = None
    for ax, panel in zip(axs, panels):
        if panel == "amplitude":
            cmap = colormaps["viridis"].with_extremes(bad="0.82")
            norm = None
            if choose_scale(amp_scale) == "log":
                pos = amp_scale[np.isfinite(amp_scale) & (amp_scale > 0)]
                norm = LogNorm(vmin=max(float(pos.min()), 1e-4 * float(pos.max())), vmax=float(pos.max()))
                cmap = cmap.with_extremes(under=cmap(0.0), bad="0.82")
            mesh = ax.pcolormesh(xe, ye, grid(np.ma.masked_invalid(amp)), cmap=cmap, shading="flat",
                                 norm=norm, **({} if norm else {"vmin": 0.0}), **_MESH)
            fig.colorbar(mesh, ax=ax, label=amp_label, extend="min" if norm else "neither")
            ax.set_title("roll amplitude", fontsize="medium")
        elif panel == "growth":
            g = np.asarray(data.fields["linear/growth_rate"], float)
            lim = np.nanmax(np.abs(g)) if np.isfinite(g).any() else 1.0
            mesh = ax.pcolormesh(xe, ye, grid(np.ma.masked_invalid(g)), cmap="RdBu_r", vmin=-lim,
                                 vmax=lim, shading="flat", **_MESH)
            fig.colorbar(mesh, ax=ax, label=f"linear growth rate [{field_units(data, 'linear/growth_rate', 'Hz')}]")
            ax.set_title("worst linear growth rate over " + r"$\Omega$" if data.has("linear/worst_Omega")
                         else "linear growth rate", fontsize="medium")
        else:
            regime_entries = _regime_panel(fig, ax, data, xe, ye, grid)
        in_plane = {name for name, b in data.boundaries.items() if {b["x_axis"], b["y_axis"]} == {x, y}}
        # the /map/boundaries linear line is the band edges refined in both directions: one of them
        if "linear" not in in_plane and _overlay_boundary(ax, data, x, y):
            drew_boundary = True
        drew_threshold = _overlay_threshold(ax, data, x, y)
        for style, label in _overlay_lines(ax, data, x, y, skip=("threshold",) if drew_threshold else ()):
            if label not in line_labels:
                line_labels[label] = style
        ax.set_xlabel(axis_label(data, x))
        if xlog:
            ax.set_xscale("log")
        if ylog:
            ax.set_yscale("log")
        ax.set_xlim(xe[0], xe[-1])
        ax.set_ylim(ye[0], ye[-1])
    axs[0].set_ylabel(axis_label(data, y))
    handles, labels = [], []
    if drew_boundary:
        handles.append(Line2D([], [], **_BOUNDARY_STYLE))
        labels.append(r"linear stability boundary ($\Omega$ band edges)")
    for label, style in line_labels.items():
        handles.append(Line2D([], [], **style))
        labels.append(label)
    if drew_threshold:
        handles += [Line2D([], [], color="k", lw=1.6, marker="s", ms=3.5), Line2D([], [], **_HB_THRESHOLD_STYLE),
                    Line2D([], [], ls="none", marker="o", ms=4, mfc="w", mec="k")]
        labels += ["disturbance threshold (time integration, bisection)", "harmonic-balance threshold cycle",
                   "HB cycle within 10 % of the time-domain one"]
    if regime_entries:
        handles += regime_entries[0]
        labels += regime_entries[1]
    if handles:
        # One legend below the panels: the maps fill their axes, there is no room inside.
        fig.legend(handles, labels, loc="outside lower center", fontsize="small",
                   ncols=len(handles) if len(handles) <= 5 else -(-len(handles) // 2))
    set_title(fig, data, "stability map")
    return fig


def _regime_panel(fig, ax, data: SweepData, xe, ye, grid):
    meanings = data.flag_meanings("map/regime", REGIME_DEFAULT)
    meanings.setdefault(-1, "not_computed")
    codes = sorted(meanings)
    regime = np.asarray(data.fields["map/regime"]).astype(int)
    spare = iter(colormaps["tab10"].colors)
    colors = [REGIME_COLORS.get(meanings[c]) or next(spare) for c in codes]
    # Colour by position in the code list, so codes need not be contiguous.
    pos = np.searchsorted(codes, regime)
    pos = np.where(np.isin(regime, codes), pos, codes.index(-1))
    cmap = ListedColormap(colors)
    norm = BoundaryNorm(np.arange(len(codes) + 1) - 0.5, len(codes))
    ax.pcolormesh(xe, ye, grid(pos), cmap=cmap, norm=norm, shading="flat", **_MESH)
    present = [c for c in codes if np.any(regime == c)]
    handles = [Patch(facecolor=colors[codes.index(c)], edgecolor="0.5") for c in present]
    labels = ["regime: " + meanings[c].replace("_", " ") for c in present]
    ax.set_title("regime", fontsize="medium")
    return handles, labels


def hb_vs_ode(data: SweepData, *, x: str | None = None, curves: str | None = None,
              select: dict[str, float] | None = None) -> Figure:
    """Harmonic balance against time integration (the paper's Fig. 4): roll amplitude, and below it
    the whirl frequency lambda (when ``hb/lam`` or ``ode/lam`` is there), against rotor speed.

    Lines: every harmonic-balance branch; open circles: settled time integration. The title
    quotes the largest relative amplitude difference between the two where both exist.

    Args: as :func:`amplitude` (no panel axis); needs ``hb/theta_x0`` and ``ode/theta_x_amp``.
    """
    data = _prepare(data, select)
    data.require("hb_vs_ode", "hb/theta_x0", "ode/theta_x_amp")
    if len(data.dims) > 2:
        raise ValueError(f"hb_vs_ode plot: at most two grid axes (x and curves), this grid has "
                         f"{list(data.dims)}; fix the others with select=")
    layout = line_layout(data, "hb_vs_ode", x, curves, None)
    amp_b, lam_b = hb_branches(data, "hb/lam")
    hb_amp, hb_lam = layout.arrange(data, amp_b), layout.arrange(data, lam_b)
    ode_amp = layout.arrange(data, np.asarray(data.fields["ode/theta_x_amp"], float))
    settled, growing = (layout.arrange(data, m) for m in ode_status_masks(data))
    has_lam = data.has("hb/lam") or data.has("ode/lam")
    colors = curve_colors(layout.curve_index.size)
    fig = Figure(figsize=(6.8, 6.6 if has_lam else 4.4), layout="constrained")
    axs = fig.subplots(2 if has_lam else 1, 1, squeeze=False, sharex=True)[:, 0]
    ax = axs[0]
    scale = _amplitude_axes(ax, data, layout, 0, colors, hb_amp, ode_amp, settled, growing)
    rest = scale == "log" and any(ln.get_marker() == "v" for ln in ax.get_lines())
    ax.set_ylabel(f"{ROLL_AMPLITUDE} [{field_units(data, 'hb/theta_x0', 'rad')}]")
    if has_lam:
        ax.set_xlabel("")
        lax = axs[1]
        xv = data.axes[layout.x]
        ode_lam = (layout.arrange(data, np.asarray(data.fields["ode/lam"], float))
                   if data.has("ode/lam") else None)
        for color, c in zip(colors, layout.curve_index):
            for b in range(hb_lam.shape[-1]):
                gappy_line(lax, xv, hb_lam[0, c, :, b], color=color, lw=1.6)
            if ode_lam is not None:
                # A run at rest has no whirl: its window frequency is noise, not a limit cycle's.
                ok = settled[0, c] & (ode_amp[0, c] > LIMIT_CYCLE_AMPLITUDE)
                lax.plot(xv[ok], ode_lam[0, c][ok], ls="none", marker="o", ms=4.5, mfc="none",
                         mew=1.2, color=color)
        lax.set_xlabel(axis_label(data, layout.x))
        lax.set_ylabel(f"{LAMBDA} [{field_units(data, 'hb/lam', 'Hz')}]")
        lam_drawn = [np.asarray(ln.get_ydata(), float) for ln in lax.get_lines()]
        scale_axis(lax, "y", *lam_drawn)
        lax.grid(alpha=0.3)
    _legend(fig, ax, data, layout, colors, _method_entries(True, True, bool(growing.any()), rest))
    # Relative difference: each run that settled on a limit cycle (not one still decaying towards
    # rest, whose amplitude at t_end only says how slowly it decays) against the nearest
    # harmonic-balance branch.
    diff = np.abs(hb_amp[0] - ode_amp[0][..., None])
    diff = np.where(np.isfinite(diff), diff, np.inf).min(axis=-1)
    on_cycle = ode_amp[0] > LIMIT_CYCLE_AMPLITUDE
    if data.has("ode/status"):
        codes = layout.arrange(data, np.asarray(data.fields["ode/status"]))[0]
        on_cycle &= codes == 0
    ok = settled[0] & np.isfinite(diff) & on_cycle
    note = None
    if ok.any():
        rel = np.max(diff[ok] / ode_amp[0][ok])
        note = (f"time integration differs from the nearest branch by at most {100 * rel:.1f} % "
                f"({ok.sum()} points on a limit cycle)")
    set_title(fig, data, "harmonic balance vs time integration", note)
    return fig


#: A largest Lyapunov exponent this many standard errors above zero counts as chaotic.
CHAOS_SIGMAS = 3.0


def lyapunov(data: SweepData, *, x: str | None = None, curves: str | None = None,
             panels: str | None = None, select: dict[str, float] | None = None) -> Figure:
    """Largest Lyapunov exponent [1/s] against the x axis, with a 2-standard-error band.

    Filled markers where the exponent exceeds ``CHAOS_SIGMAS`` standard errors above zero
    (chaos); open markers elsewhere (0: a torus, < 0: a locked periodic response). Curves per
    value of the second grid axis, panels per value of a third. Needs ``lyapunov/exponent`` and
    ``lyapunov/stderr``.
    """
    data = _prepare(data, select)
    data.require("lyapunov", "lyapunov/exponent", "lyapunov/stderr")
    layout = line_layout(data, "lyapunov", x, curves, panels)
    exponent = layout.arrange(data, np.asarray(data.fields["lyapunov/exponent"], float))
    stderr = layout.arrange(data, np.asarray(data.fields["lyapunov/stderr"], float))
    xv = data.axes[layout.x]
    unit = field_units(data, "lyapunov/exponent", "1/s")
    fig, panels_ax = panel_figure(layout.panel_index.size)
    colors = curve_colors(layout.curve_index.size)
    for p, (ax,) in enumerate(panels_ax):
        ax.axhline(0.0, color="0.4", lw=0.8)
        for color, c in zip(colors, layout.curve_index):
            e, s = exponent[p, c], stderr[p, c]
            gappy_line(ax, xv, e, color=color, lw=1.2)
            ax.fill_between(xv, e - 2 * s, e + 2 * s, color=color, alpha=0.15, lw=0)
            chaotic = np.isfinite(e) & (e > CHAOS_SIGMAS * s) & (e > 0)
            ax.plot(xv[chaotic], e[chaotic], ls="none", marker="o", ms=5, color=color)
            ax.plot(xv[~chaotic], e[~chaotic], ls="none", marker="o", ms=5, mfc="none", mew=1.1, color=color)
        ax.set_xlabel(axis_label(data, layout.x))
        ax.set_ylabel(f"largest Lyapunov exponent [{unit}]")
        scale_axis(ax, "x", xv)
        scale_axis(ax, "y", exponent[p, layout.curve_index])
        ax.grid(alpha=0.3)
        _panel_title(ax, data, layout, p)
    _legend(fig, panels_ax[0][0], data, layout, colors, [
        (Line2D([], [], ls="none", marker="o", ms=5, color="k"),
         f"chaotic (> {CHAOS_SIGMAS:g} standard errors above 0)"),
        (Line2D([], [], ls="none", marker="o", ms=5, mfc="none", color="k"), "torus (0) or locked (< 0)"),
        (Patch(color="k", alpha=0.15), "2 standard errors")])
    set_title(fig, data, "chaos indicator: largest Lyapunov exponent (tangent equations)")
    return fig


def bifurcation(data: SweepData, *, select: dict[str, float] | None = None) -> Figure:
    """Bifurcation diagram: limit-cycle roll amplitude of every continued branch against Omega.

    Stable parts (slow flow) solid, unstable parts dashed, folds marked; one colour per value
    of the grid's other axis; time-integration amplitudes (``ode/theta_x_amp``) as circles when
    the sweep ran them. Needs the sweep's ``branches`` analysis (``attrs["branches"]``).
    """
    data = _prepare(data, select)
    branches = data.attrs.get("branches")
    if branches is None:
        raise ValueError("bifurcation plot: needs dataset 'branches/theta_x0' (analyses.branches), "
                         f"which this sweep does not hold (it holds: {', '.join(sorted(data.fields))})")
    axis = branches["axis"]
    values = np.asarray(branches["values"], float)
    p = np.asarray(branches["parameter"], float)
    a = np.asarray(branches["theta_x0"], float)
    stable = np.asarray(branches["stable"]).astype(bool)
    colors = curve_colors(values.size)
    fig = Figure(figsize=(7.6, 4.8), layout="constrained")
    ax = fig.subplots()
    ode_cycles = None
    if data.has("ode/theta_x_amp"):
        settled, _ = ode_status_masks(data)
        ode_cycles = _on_cycle(data.fields["ode/theta_x_amp"], settled)
    for c, color in enumerate(colors):
        for b in range(p.shape[1]):
            ok = np.isfinite(p[c, b]) & np.isfinite(a[c, b])
            if not ok.any():
                continue
            # Each point's class drawn on the segments next to it, so a change shows at the point.
            st = np.where(ok & stable[c, b], a[c, b], np.nan)
            un = np.where(ok & ~stable[c, b], a[c, b], np.nan)
            for seg, ls in ((st, "-"), (un, "--")):
                grown = seg.copy()
                grown[1:] = np.where(np.isnan(grown[1:]) & np.isfinite(seg[:-1]) & ok[1:], a[c, b, 1:], grown[1:])
                ax.plot(p[c, b], grown, ls=ls, color=color, lw=1.6)
        fp = np.asarray(branches["fold_parameter"], float)[c].reshape(-1)
        fa = np.asarray(branches["fold_theta_x0"], float)[c].reshape(-1)
        ax.plot(fp, fa, ls="none", marker="x", ms=7, mew=1.6, color=color)
    yscale = scale_axis(ax, "y", a, ode_cycles, bottom_zero=True, headroom=1.05)
    scale_axis(ax, "x", p)
    ode_drawn = False
    if data.has("ode/theta_x_amp") and "Omega" in data.axes:
        ode_drawn = True
        amp = np.asarray(data.fields["ode/theta_x_amp"], float)
        if yscale == "log":        # runs at rest sit below a log axis
            amp = np.where(amp > LIMIT_CYCLE_AMPLITUDE, amp, np.nan)
        dims = list(data.dims)
        if axis and axis in dims:
            amp = np.moveaxis(amp, [dims.index(axis), dims.index("Omega")], [0, 1])
        else:
            amp = amp.reshape(1, -1)
        for c, color in enumerate(colors[: amp.shape[0]]):
            ax.plot(data.axes["Omega"], amp[c], ls="none", marker="o", ms=4.5, mfc="none", mew=1.1, color=color)
    ax.set_xlabel(axis_label(data, "Omega"))
    ax.set_ylabel(f"{ROLL_AMPLITUDE} [rad]")
    ax.grid(alpha=0.3)
    handles = [Line2D([], [], color="k", lw=1.6), Line2D([], [], color="k", lw=1.6, ls="--"),
               Line2D([], [], ls="none", marker="x", ms=7, mew=1.6, color="k")]
    labels = ["stable limit cycle (slow flow)", "unstable limit cycle", "fold"]
    if ode_drawn:
        handles.append(Line2D([], [], ls="none", marker="o", ms=4.5, mfc="none", color="k"))
        labels.append("time integration")
    if axis:
        handles = [Line2D([], [], color=col, lw=1.6) for col in colors] + handles
        labels = [value_text(data, axis, v) for v in values] + labels
    place_legend(fig, ax, handles, labels)
    set_title(fig, data, "bifurcation diagram: harmonic-balance branches by pseudo-arclength continuation")
    return fig
