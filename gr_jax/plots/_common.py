"""Labels, grid layouts and drawing helpers shared by the plot kinds."""

from __future__ import annotations

import re
import textwrap

from dataclasses import dataclass

import numpy as np
from matplotlib import colormaps
from matplotlib.figure import Figure

from ..plot_kinds import MAX_PANELS as MAX_PANELS  # more panels is an error (fix it with ``select=``)
from ..results import INTEGRATION
from .data import SweepData

#: More values than this on the curve axis: an evenly spaced subset is drawn, and the legend says so.
MAX_CURVES = 12
#: Grid points with time histories drawn at most; beyond, an evenly spaced subset, and the title says so.
MAX_HISTORY_POINTS = 6

SYMBOLS = {
    "Omega": r"$\Omega$", "nu0": r"$\nu_0$", "eps1": r"$\varepsilon_1$", "eps2": r"$\varepsilon_2$",
    "eps3": r"$\varepsilon_3$", "P_x": r"$P_x$", "P_z": r"$P_z$", "n_b": r"$n_b$", "n_x": r"$n_x$",
    "n_z": r"$n_z$", "sigma": r"$\tilde\sigma$", "m_db": r"$\tilde m_{db}$", "m0": r"$\tilde m_0$",
    "d": r"$d$", "m_hx": r"$m_{hx}$", "m_dx": r"$m_{dx}$", "m_hz": r"$m_{hz}$", "m_dz": r"$m_{dz}$",
    "kappa": r"$\kappa$", "omega_lag": r"$\omega_{\xi 0}$", "theta_x0": r"$\theta_x(0)$", "N": r"$N$",
    "s_b": r"$s_b$", "s_gx": r"$s_{gx}$", "s_gz": r"$s_{gz}$",
}
NAMES = {
    "Omega": "rotor speed", "nu0": "lag frequency ratio", "P_x": "fuselage roll frequency",
    "P_z": "fuselage pitch frequency", "n_b": "blade viscous damping", "n_x": "roll viscous damping",
    "n_z": "pitch viscous damping", "sigma": "blade hydraulic damper", "m_db": "blade dry friction",
    "m0": "blade damper knee", "d": "blade damper slope", "m_hx": "roll hydraulic damper",
    "m_dx": "roll dry friction", "m_hz": "pitch hydraulic damper", "m_dz": "pitch dry friction",
    "kappa": "lag scaling", "omega_lag": "non-rotating lag frequency", "theta_x0": "initial roll disturbance", "N": "blades",
    "eps1": "inertia ratio", "eps2": "inertia ratio", "eps3": "inertia ratio",
    "s_b": "blade damper table scale", "s_gx": "roll gear damper table scale",
    "s_gz": "pitch gear damper table scale",
}

#: Time-integration outcomes (ode/status) whose window amplitude is a settled response.
SETTLED_STATUS = ("settled", "decaying")
#: Time-integration outcomes that mean the motion was still growing or left the bound.
GROWING_STATUS = ("growing", "unbounded")
#: Names of the ode/status codes for a file without flag attributes (``results.INTEGRATION``).
DEFAULT_ODE_STATUS = dict(INTEGRATION)


def unit_suffix(unit: str) -> str:
    if unit in ("", "1", "-"):
        return " [-]"
    return f" [{unit}]"


def _blade(name: str) -> tuple[str, int | None]:
    """(parameter, blade) of "n_b[0]" (one blade's coefficient), (name, None) otherwise."""
    if name.endswith("]") and "[" in name and name[:-1].partition("[")[2].isdigit():
        base, _, index = name[:-1].partition("[")
        return base, int(index)
    return name, None


def symbol(name: str) -> str:
    base, blade = _blade(name)
    if blade is not None:  # blade k's coefficient: the symbol with the blade as a subscript
        inner = SYMBOLS.get(base, base.replace("_", r"\_")).strip("$")
        return f"${inner}^{{({blade})}}$"
    return SYMBOLS.get(name, name.replace("_", r"\_"))


def axis_label(data: SweepData, name: str) -> str:
    """'rotor speed $\\Omega$ [Hz]' for an axis or parameter name."""
    if name in data.axis_labels:
        return data.axis_labels[name] + unit_suffix(data.unit(name))
    base, blade = _blade(name)
    if blade is not None:
        words = NAMES.get(base, base)
        return f"{words}, blade {blade} {symbol(name)}" + unit_suffix(data.unit(name))
    words = NAMES.get(name)
    head = f"{words} {symbol(name)}" if words else symbol(name)
    return head + unit_suffix(data.unit(name))


def value_text(data: SweepData, name: str, value: float, unit: bool = True) -> str:
    """'$\\Omega$ = 1.78 Hz' for one value of an axis."""
    u = data.unit(name)
    tail = f" {u}" if unit and u not in ("", "1", "-") else ""
    return f"{data.axis_labels.get(name, symbol(name))} = {value:.4g}{tail}"


def point_text(data: SweepData, index: tuple[int, ...]) -> str:
    return ", ".join(value_text(data, n, v) for n, v in data.point(index).items())


def field_units(data: SweepData, path: str, default: str) -> str:
    return str(data.field_attrs.get(path, {}).get("units", default))


def curve_colors(n: int) -> list:
    """One colour for a single curve (black), an ordered sequence for several."""
    if n == 1:
        return ["k"]
    cmap = colormaps["viridis"]
    return [cmap(v) for v in np.linspace(0.0, 0.85, n)]


def evenly_spaced(n: int, cap: int) -> np.ndarray:
    if n <= cap:
        return np.arange(n)
    return np.unique(np.round(np.linspace(0, n - 1, cap)).astype(int))


@dataclass(frozen=True)
class Layout:
    """How a grid maps onto a line plot: an x axis, a curve axis, a panel axis (names or None)."""

    x: str
    curves: str | None
    panels: str | None
    curve_index: np.ndarray      # which curve-axis values are drawn
    panel_index: np.ndarray

    def arrange(self, data: SweepData, arr: np.ndarray) -> np.ndarray:
        """Reorder a grid array to (panel, curve, x, *extra), size 1 for a missing axis."""
        dims = list(data.dims)
        nd = len(dims)
        order = [dims.index(a) for a in (self.panels, self.curves) if a is not None]
        order.append(dims.index(self.x))
        out = np.moveaxis(arr, order, list(range(len(order))))
        if self.curves is None:
            out = out[None]
        if self.panels is None:
            out = out[None]
        assert out.ndim == arr.ndim + (3 - nd)
        return out


def line_layout(data: SweepData, kind: str, x: str | None, curves: str | None,
                panels: str | None) -> Layout:
    """Choose x (Omega when present), the curve axis and the panel axis of a line plot."""
    dims = list(data.dims)
    if x is None:
        x = "Omega" if "Omega" in dims else dims[0]
    for name, what in ((x, "x"), (curves, "curves"), (panels, "panels")):
        if name is not None and name not in dims:
            raise ValueError(f"{kind} plot: {what}={name!r} is not a grid axis; the axes are {dims}")
    rest = [d for d in dims if d not in (x, curves, panels)]
    if curves is None and rest:
        curves = rest.pop(0)
    if panels is None and rest:
        panels = rest.pop(0)
    if rest:
        raise ValueError(f"{kind} plot: the grid has {len(dims)} axes {dims}; a line plot shows at most "
                         f"three (x, curves, panels). Fix the others with select=, e.g. "
                         f"select={{{rest[0]!r}: {data.axes[rest[0]][0]:.4g}}}")
    n_panels = data.axes[panels].size if panels else 1
    if n_panels > MAX_PANELS:
        raise ValueError(f"{kind} plot: {n_panels} values of '{panels}' would make {n_panels} panels "
                         f"(at most {MAX_PANELS}); fix it with select= or plot the 'map' kind")
    n_curves = data.axes[curves].size if curves else 1
    return Layout(x, curves, panels, evenly_spaced(n_curves, MAX_CURVES), np.arange(n_panels))


def panel_figure(n: int, *, width: float = 6.4, height: float = 4.2, ncols_max: int = 3,
                 sharex: bool = True, sharey: bool = False, nrows_per: int = 1):
    """A Figure with ``n`` panels (each ``nrows_per`` axes tall); returns (fig, list of axes arrays)."""
    ncols = min(n, ncols_max)
    nrows = -(-n // ncols)
    fig = Figure(figsize=(width * (0.85 if ncols > 1 else 1.0) * ncols,
                          height * nrows * (0.75 if nrows_per > 1 else 1.0) * nrows_per),
                 layout="constrained")
    axs = fig.subplots(nrows * nrows_per, ncols, squeeze=False, sharex=sharex, sharey=sharey)
    panels = []
    for p in range(nrows * ncols):
        r, c = divmod(p, ncols)
        if p < n:
            panels.append(axs[r * nrows_per:(r + 1) * nrows_per, c])
        else:
            for ax in axs[r * nrows_per:(r + 1) * nrows_per, c]:
                ax.set_visible(False)
    return fig, panels


def gappy_line(ax, x, y, **kw):
    """A line broken at NaNs, with a dot on every isolated finite point (a line alone hides them)."""
    y = np.asarray(y, dtype=float)
    lines = ax.plot(x, y, **kw)
    ok = np.isfinite(y)
    left = np.concatenate([[False], ok[:-1]])
    right = np.concatenate([ok[1:], [False]])
    lone = ok & ~left & ~right
    if lone.any():
        ax.plot(np.asarray(x)[lone], y[lone], ls="none", marker=".", color=lines[0].get_color())
    return lines[0]


def sort_branches(amp: np.ndarray, *others: np.ndarray):
    """Order the trailing branch dimension by amplitude, largest first, NaN last.

    Branch indices from a root finder need not follow one solution from one grid point to the
    next; sorted, branch 0 is the largest limit cycle everywhere, so lines join like solutions.
    """
    key = np.where(np.isfinite(amp), -amp, np.inf)
    order = np.argsort(key, axis=-1, kind="stable")
    return (np.take_along_axis(amp, order, -1),
            *(np.take_along_axis(o, order, -1) for o in others))


def hb_branches(data: SweepData, *others: str):
    """(hb/theta_x0, *others) with non-converged branches blanked, sorted by roll amplitude.

    Every array has a trailing branch dimension; a missing ``others`` dataset comes back all NaN.
    """
    nd = len(data.dims)

    def load(path, dtype=float):
        a = np.array(data.fields[path], dtype=dtype)
        return a[..., None] if a.ndim == nd else a

    amp = load("hb/theta_x0")
    rest = [load(p) if p in data.fields else np.full(amp.shape, np.nan) for p in others]
    if "hb/converged" in data.fields:
        bad = load("hb/converged", None) != 1
        amp = np.where(bad, np.nan, amp)
        rest = [np.where(bad, np.nan, a) for a in rest]
    return sort_branches(amp, *rest)


def ode_status_masks(data: SweepData):
    """(settled, growing) boolean grid masks from ode/status, or (all True, all False) without it."""
    if "ode/status" not in data.fields:
        shape = data.grid_shape
        return np.ones(shape, bool), np.zeros(shape, bool)
    status = np.asarray(data.fields["ode/status"])
    meanings = data.flag_meanings("ode/status", DEFAULT_ODE_STATUS)
    settled = np.isin(status, [c for c, n in meanings.items() if n in SETTLED_STATUS])
    growing = np.isin(status, [c for c, n in meanings.items() if n in GROWING_STATUS])
    return settled, growing


#: Characters per inch of a title line at the suptitle's size (medium, 10 pt): DejaVu Sans
#: averages about 14 characters an inch of running text there, so 12.5 leave a margin.
TITLE_CHARS_PER_INCH = 12.5
#: A no-break space: binds the words of a phrase ("m_hx = 0.5", "1.78 Hz", "Fig. 2") together.
NBSP = "\u00a0"
#: Units that stay on the line of the number before them.
_UNITS = r"(?:Hz|rad|deg|s|1/rad|1/s|Hz\^2|%)"
#: Parenthesised groups up to this many characters are not broken across lines.
_SHORT_GROUP = 32


def title_width(fig) -> int:
    """Characters a title line may hold across the whole width of ``fig``."""
    return max(30, int(fig.get_figwidth() * TITLE_CHARS_PER_INCH))


def _bind_phrases(text: str) -> str:
    """No-break spaces inside the phrases a line must not split (outside $...$ math only)."""
    parts = text.split("$")
    for k in range(0, len(parts), 2):          # the even parts are outside math
        t = parts[k]
        t = re.sub(r" ?(<=|>=|=|<|>) ?", lambda m: m.group(0).replace(" ", NBSP), t)
        t = re.sub(rf"(\d) (?={_UNITS}(?![\w/]))", rf"\1{NBSP}", t)
        t = re.sub(r"\b(Figs?\.) ", rf"\1{NBSP}", t)
        parts[k] = t
    text = "$".join(parts)
    # Short groups in parentheses stay whole, wherever their math is.
    return re.sub(r"\([^()]{1,%d}\)" % _SHORT_GROUP, lambda m: m.group(0).replace(" ", NBSP), text)


def wrap_title(text: str, width: int) -> str:
    """``text`` wrapped at word boundaries to ``width`` characters a line, never inside a word or
    one of the phrases :func:`_bind_phrases` binds (a phrase longer than a line keeps its line)."""
    return textwrap.fill(_bind_phrases(text), width, break_long_words=False, break_on_hyphens=False)


def _drop_repeated_head(title: str | None, what: str) -> str:
    """'bifurcation diagram: branches' under a title that already says 'Bifurcation diagram'
    becomes 'branches': the figure says what it is once."""
    head, sep, rest = what.partition(": ")
    if sep and title and head.lower() in title.lower():
        return rest
    return what


def figure_title(fig, title: str | None, what: str, note: str | None = None) -> str:
    """The one title of a figure, as a left-aligned suptitle: the sweep's ``title`` (when there is
    one), then what the figure shows, then an optional ``note``, as one text wrapped at word
    boundaries to the figure's width. Returns the text set (no-break spaces included)."""
    what = _drop_repeated_head(title, what)
    subject = what[:1].upper() + what[1:]
    if note:
        subject += "; " + note
    width = title_width(fig)
    lines = ([wrap_title(title, width)] if title else []) + [wrap_title(subject, width)]
    text = "\n".join(lines)
    fig.suptitle(text, fontsize="medium", x=0.01, ha="left")
    return text


def set_title(fig, data: SweepData, what: str, note: str | None = None) -> str:
    """Figure title: the sweep's title when it has one, then what the figure shows (with the
    values of axes fixed by ``select``)."""
    fixed = [value_text(data, n, v) for n, v in data.attrs.get("selected", {}).items()]
    if fixed:
        what += " (" + ", ".join(fixed) + ")"
    return figure_title(fig, data.title, what, note)


#: A positive quantity whose largest value exceeds its 10th percentile (:func:`data_span`) by
#: more than this ratio is drawn on a log axis.
LOG_SPAN = 100.0


def data_span(*arrays) -> float:
    """Ratio of the largest to the 10th percentile of the finite positive values of ``arrays``
    (1.0 with fewer than two). The 10th percentile, not the smallest value: a limit-cycle branch
    born at a Hopf onset reaches zero amplitude continuously, so its smallest grid value only
    says how close a grid point fell to the onset; the largest value stays, so a few lines above
    a floor (a spectrum) count in full."""
    vals = np.concatenate([np.asarray(a, float).ravel() for a in arrays if a is not None] or [np.zeros(0)])
    vals = vals[np.isfinite(vals) & (vals > 0)]
    if vals.size < 2:
        return 1.0
    lo = np.percentile(vals, 10.0)
    return float(vals.max() / lo) if lo > 0 else float("inf")


def choose_scale(*arrays) -> str:
    """"log" for a positive quantity spanning more than two decades (:func:`data_span`), else
    "linear"; a quantity that changes sign (growth rates, angles, exponents) stays linear, so its
    zero crossing reads as it is."""
    vals = np.concatenate([np.asarray(a, float).ravel() for a in arrays if a is not None] or [np.zeros(0)])
    vals = vals[np.isfinite(vals)]
    if vals.size == 0 or np.any(vals < 0):
        return "linear"
    return "log" if data_span(vals) > LOG_SPAN else "linear"


def scale_axis(ax, which: str, *arrays, bottom_zero: bool = False, headroom: float = 1.0) -> str:
    """Set the ``which`` ("x" or "y") scale of ``ax`` from its data by :func:`choose_scale`, and
    the limits that go with it: on a log axis from half the smallest positive value to 1.5 times
    the largest (1.15 without ``headroom``); on a linear axis from zero when
    ``bottom_zero`` (an amplitude), with the same headroom. Returns the scale."""
    scale = choose_scale(*arrays)
    vals = np.concatenate([np.asarray(a, float).ravel() for a in arrays if a is not None] or [np.zeros(0)])
    vals = vals[np.isfinite(vals)]
    setter = ax.set_yscale if which == "y" else ax.set_xscale
    lim = ax.set_ylim if which == "y" else ax.set_xlim
    setter(scale)
    if scale == "log":
        pos = vals[vals > 0]
        top = float(pos.max())
        lim(0.5 * float(pos.min()), top * (1.5 if headroom > 1 else 1.15))
    elif bottom_zero:
        top = float(vals.max()) if vals.size else 0.0
        lim(0.0, headroom * top if top > 0 else 1.0)
    return scale


#: At most this many legend entries go inside the axes; more make one legend below them.
MAX_INSIDE_ENTRIES = 9


def _points_under(legend, ax) -> int:
    """How many drawn data points of ``ax`` (line vertices and markers) the legend covers."""
    box = legend.get_window_extent()
    n = 0
    for line in ax.get_lines():
        xy = np.asarray(line.get_xydata(), float)
        if xy.size == 0:
            continue
        xy = xy[np.all(np.isfinite(xy), axis=1)]
        if xy.size == 0:
            continue
        d = line.get_transform().transform(xy)
        n += int(np.sum((d[:, 0] > box.x0) & (d[:, 0] < box.x1) & (d[:, 1] > box.y0) & (d[:, 1] < box.y1)))
    return n


def place_legend(fig, ax, handles, labels, *, title: str | None = None, loc: str = "best"):
    """One legend: inside ``ax`` (``loc``, "best" by default) when it has at most
    MAX_INSIDE_ENTRIES entries and covers no data point there (call it after drawing the data),
    else below the axes of the figure in several columns."""
    kw = dict(fontsize="small", title_fontsize="small", title=title)
    if len(handles) <= MAX_INSIDE_ENTRIES:
        legend = ax.legend(handles, labels, loc=loc, framealpha=0.9, **kw)
        fig.draw_without_rendering()             # lay the figure out, so "best" has chosen
        if _points_under(legend, ax) == 0:
            return legend
        legend.remove()
    # Below the axes: as many columns as fit the figure's width (one row if it fits, at most 6).
    for ncols in range(min(6, len(handles)), 0, -1):
        legend = fig.legend(handles, labels, loc="outside lower center", ncols=ncols, **kw)
        fig.draw_without_rendering()
        if ncols == 1 or legend.get_window_extent().width <= 0.98 * fig.bbox.width:
            return legend
        legend.remove()
