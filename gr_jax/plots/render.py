"""Every plot kind by name, the kinds that suit a sweep, and writing them to PNG and PDF."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from ..plot_kinds import PLOT_KINDS, SAMPLE_AXIS
from ._common import MAX_PANELS
from .coleman import coleman
from .data import SweepData
from .figures import amplitude, bifurcation, growth_rate, hb_vs_ode, lyapunov, stability_map
from .histories import phase_plane, spectrum, time_history
from .required import required
from .robustness import probability, quantiles

PLOTTERS: dict[str, Callable[..., Figure]] = {
    "amplitude": amplitude,
    "growth_rate": growth_rate,
    "map": stability_map,
    "hb_vs_ode": hb_vs_ode,
    "time_history": time_history,
    "phase_plane": phase_plane,
    "spectrum": spectrum,
    "lyapunov": lyapunov,
    "bifurcation": bifurcation,
    "coleman": coleman,
    "required": required,
    "probability": probability,
    "quantiles": quantiles,
}
assert tuple(PLOTTERS) == PLOT_KINDS

FORMATS = ("png", "pdf", "svg")


def plot(data: SweepData, kind: str, **options) -> Figure:
    """The Figure of one plot kind; ``options`` go to that kind's function."""
    if kind not in PLOTTERS:
        raise ValueError(f"unknown plot kind {kind!r}; the kinds are {', '.join(PLOT_KINDS)}")
    return PLOTTERS[kind](data, **options)


def default_kinds(data: SweepData) -> list[str]:
    """The plot kinds that suit this sweep, from the datasets it holds and the grid's shape.

    Line plots (amplitude, growth_rate, hb_vs_ode) need an x axis (Omega, else the first axis)
    with at least 3 values and at most three grid axes (a third as at most MAX_PANELS panels;
    hb_vs_ode at most two); ``map`` needs a 2-D grid with both axes longer than 1; the history
    kinds need ``ode/history/theta_x``. A Monte Carlo sweep (a ``sample`` axis) gets only the
    kinds of its summaries over the samples that it holds data for, ``probability`` and
    ``quantiles`` (the others would draw along the sample index, which orders nothing).
    """
    dims = data.dims
    if SAMPLE_AXIS in dims:
        return sample_kinds(data)
    x = "Omega" if "Omega" in dims else dims[0]
    others = [d for d in dims if d != x]
    lines = data.axes[x].size >= 3 and (
        len(others) <= 1 or (len(others) == 2 and data.axes[others[1]].size <= MAX_PANELS))
    has_hb, has_ode = data.has("hb/theta_x0"), data.has("ode/theta_x_amp")
    kinds = []
    if lines and (has_hb or has_ode):
        kinds.append("amplitude")
    if lines and data.has("linear/growth_rate") and x == "Omega":
        kinds.append("growth_rate")
    if lines and has_hb and has_ode and len(others) <= 1:
        kinds.append("hb_vs_ode")
    if (len(dims) == 2 and min(data.grid_shape) > 1
            and (data.has("map/regime") or has_hb or has_ode or data.has("linear/growth_rate"))):
        kinds.append("map")
    if data.attrs.get("branches") is not None:
        kinds.append("bifurcation")
    if data.attrs.get("required") is not None:
        kinds.append("required")
    if lines and data.has("lyapunov/exponent"):
        kinds.append("lyapunov")
    if data.has("ode/history/t", "ode/history/theta_x") and np.isfinite(
            np.asarray(data.fields["ode/history/theta_x"], float)).any():
        kinds += ["time_history", "phase_plane", "spectrum"]
    return kinds


def sample_kinds(data: SweepData) -> list[str]:
    """The kinds among ``SAMPLE_PLOT_KINDS`` that a Monte Carlo sweep holds data for: probability
    with any probability in /summary, quantiles with amplitude quantiles (analyses hb or ode)."""
    groups = (data.attrs.get("samples") or {}).get("summary", {})
    names = {name for values in groups.values() for name in values}
    kinds = []
    if names & {"p_unstable", "p_limit_cycle", "p_unbounded", "p_exceeds"}:
        kinds.append("probability")
    if any(name.endswith("_quantiles") for name in names):
        kinds.append("quantiles")
    return kinds


def render(data: SweepData, kinds: str | Iterable[str] | None, out_dir, *,
           formats: Iterable[str] = ("png", "pdf"), stem: str = "sweep", dpi: int = 150,
           options: dict[str, dict] | None = None) -> list[Path]:
    """Write each plot kind to ``out_dir/<stem>_<kind>.<format>``; returns the paths written.

    Args:
        data: the sweep.
        kinds: a kind, several, or None for :func:`default_kinds`. An explicit kind that the data
            cannot make raises ValueError (naming the missing dataset) before anything is written.
        out_dir: folder, created if missing.
        formats: file formats (png, pdf, svg).
        stem: file name prefix (for instance the HDF5 file's stem).
        dpi: resolution of raster formats.
        options: per-kind keyword arguments, e.g. ``{"amplitude": {"select": {"m_hx": 0.5}}}``.
    """
    kinds = default_kinds(data) if kinds is None else ([kinds] if isinstance(kinds, str) else list(kinds))
    formats = [f.lower().lstrip(".") for f in ([formats] if isinstance(formats, str) else formats)]
    for f in formats:
        if f not in FORMATS:
            raise ValueError(f"unknown figure format {f!r}; the formats are {', '.join(FORMATS)}")
    for k in kinds:
        if k not in PLOTTERS:
            raise ValueError(f"unknown plot kind {k!r}; the kinds are {', '.join(PLOT_KINDS)}")
    options = options or {}
    # Build every figure first, so a kind that cannot be drawn writes nothing.
    figures = [(f"{stem}_{k}", plot(data, k, **options.get(k, {}))) for k in kinds]
    return save_figures(figures, out_dir, formats, dpi)


def save_figures(figures, out_dir, formats, dpi: int) -> list[Path]:
    """Write each (name, figure) to ``out_dir/<name>.<format>`` (folder created); the paths written."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, fig in figures:
        for f in formats:
            path = out / f"{name}.{f}"
            fig.savefig(path, dpi=dpi)
            written.append(path)
    return written
