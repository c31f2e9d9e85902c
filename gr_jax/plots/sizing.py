"""Figures of a sizing file (``gr-jax size``): the limit-cycle amplitudes against rotor speed
before and after sizing, and the optimiser's convergence.

Both read the nested dict of ``storage.sizing_file.read_sizing_file`` and return a Figure;
``render_sizing`` writes them as ``<stem>_sizing_<kind>.<format>``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from ..units import UNITS
from ._common import SYMBOLS, figure_title, place_legend, scale_axis
from .render import save_figures

SIZING_KINDS = ("amplitude", "convergence")
_LABELS = {
    "peak_roll_amplitude": r"peak roll amplitude $\theta_{x0}$ [rad]",
    "peak_lag_deg": r"peak lag amplitude $\xi_0/\kappa$ [deg]",
    "peak_growth_rate": "peak growth rate [Hz]",
    "disturbance_threshold": r"roll disturbance threshold [rad]",
    "size": "damper size",
}


def _design_text(record, which: str) -> str:
    s = record["sizing"]
    names = s["@attrs"]["design_variables"]
    parts = []
    for n in names:
        units = _attrs_units(s[which], n)
        parts.append(f"{SYMBOLS.get(n, n)} = {float(s[which][n]):.4g}{' ' + units if units and units != '1' else ''}")
    return ", ".join(parts)


def _attrs_units(group, name) -> str:
    return UNITS.get(name, "1")


def _title(fig: Figure, record, what: str) -> str:
    title = str(record["@attrs"].get("title", "")) or None
    return figure_title(fig, title, what)


def _branches(ax, Omega, amp, **style):
    """Every branch as points joined along speed, largest first in the legend."""
    amp = np.asarray(amp, float)
    if amp.ndim == 1:
        amp = amp[:, None]
    for b in range(amp.shape[1]):
        y = amp[:, b]
        if np.isfinite(y).any():
            ax.plot(Omega, y, marker=".", ms=3, **style)
            style = {k: v for k, v in style.items() if k != "label"}


def amplitude(record) -> Figure:
    """Limit-cycle roll and lag amplitudes (every HB branch) against rotor speed at the initial
    (grey, dashed) and optimal (colour) designs, the limits as horizontal lines, the time-
    integration check as circles; the growth rate when a constraint or the objective uses it; the
    threshold at the operating points when the disturbance threshold is constrained (the exact
    friction model's, circles, and the optimiser's smoothed-friction surrogate, squares)."""
    s = record["sizing"]
    attrs = s["@attrs"]
    constraints = attrs.get("constraints", {}) or {}
    used = {attrs["objective"], *constraints}
    curves = s["curves"]
    Omega = np.asarray(curves["Omega"], float)
    panels = []
    if "theta_x0" in curves["optimum"]:
        panels += ["roll", "lag"]
    if "peak_growth_rate" in used and "growth_rate" in curves["optimum"]:
        panels.append("growth")
    if "disturbance_threshold" in used:
        panels.append("threshold")
    fig = Figure(figsize=(6.4, 2.6 * len(panels) + 1.0), layout="constrained")
    axs = fig.subplots(len(panels), 1, squeeze=False, sharex=False)[:, 0]
    check = s.get("check", {}).get("time_integration", {})
    initial = dict(color="0.55", ls="--", lw=1.0, label=f"initial: {_design_text(record, 'initial')}")
    optimum = dict(color="C0", ls="-", lw=1.6, label=f"optimum: {_design_text(record, 'optimum')}")
    for ax, panel in zip(axs, panels):
        if panel in ("roll", "lag"):
            key, quantity = ("theta_x0", "peak_roll_amplitude") if panel == "roll" else ("lag_deg", "peak_lag_deg")
            _branches(ax, Omega, curves["initial"][key], **initial)
            _branches(ax, Omega, curves["optimum"][key], **optimum)
            ode_key = "roll_amplitude" if panel == "roll" else "lag_deg"
            if ode_key in check and np.size(check[ode_key]):
                ax.plot(check["Omega"], check[ode_key], "o", mfc="none", mec="C3", ms=6,
                        label="optimum, time integration")
            if quantity in constraints:
                sense, limit = constraints[quantity]
                ax.axhline(limit, color="k", lw=1.0, ls=":", label=f"limit ({sense} {limit:g})")
            ax.set_ylabel(_LABELS[quantity].replace("peak ", "limit-cycle "))
            ax.set_xlabel(r"rotor speed $\Omega$ [Hz]")
            drawn = [np.asarray(ln.get_ydata(), float) for ln in ax.get_lines()]
            scale_axis(ax, "y", *drawn, bottom_zero=True, headroom=1.08)
        elif panel == "growth":
            ax.plot(Omega, curves["initial"]["growth_rate"], **initial)
            ax.plot(Omega, curves["optimum"]["growth_rate"], **optimum)
            ax.axhline(0.0, color="0.3", lw=0.6)
            if "peak_growth_rate" in constraints:
                ax.axhline(constraints["peak_growth_rate"][1], color="k", lw=1.0, ls=":", label="limit")
            ax.set_ylabel("growth rate of rest [Hz]")
            ax.set_xlabel(r"rotor speed $\Omega$ [Hz]")
            scale_axis(ax, "y", curves["initial"]["growth_rate"], curves["optimum"]["growth_rate"])
        else:
            points = np.asarray(s["operating_points"], float)
            sense, limit = constraints["disturbance_threshold"]
            hist = s["history"]
            exact = s.get("check", {}).get("exact_threshold", {})
            judged = exact if "threshold" in exact else check
            if "threshold" in judged:
                ax.plot(judged["points"], judged["threshold"], "o", mfc="none", mec="C3", ms=7,
                        label="optimum, exact friction (stick-slip bisection)")
            if "surrogate_threshold" in exact:
                ax.plot(exact["points"], exact["surrogate_threshold"], "s", color="C0",
                        label="optimum, surrogate (smoothed friction, sizing)")
            else:
                ax.plot(points, np.full(points.shape, float(s["optimum"]["disturbance_threshold_exact"])), "s",
                        color="C0", label="optimum, surrogate (smoothed friction, sizing)")
            ax.plot(points, np.full(points.shape, float(hist["disturbance_threshold_exact"][0])), "s", color="0.55",
                    label="initial, surrogate")
            ax.axhline(limit, color="k", lw=1.0, ls=":", label=f"required ({sense} {limit:g} rad)")
            ax.set_ylabel(_LABELS["disturbance_threshold"])
            scale_axis(ax, "y", *[np.asarray(ln.get_ydata(), float) for ln in ax.get_lines()])
            ax.set_xlabel(r"operating point $\Omega$ [Hz]")
            ax.set_xlim(points.min() - 0.2, points.max() + 0.2)
        scale_axis(ax, "x", *[np.asarray(ln.get_xdata(), float) for ln in ax.get_lines()])
        ax.grid(alpha=0.3)
    # One legend: the styles are the same in every panel.
    entries = {}
    for ax in axs:
        for handle, label in zip(*ax.get_legend_handles_labels()):
            entries.setdefault(label, handle)
    place_legend(fig, axs[0], list(entries.values()), list(entries))
    _title(fig, record, "limit cycles before and after sizing")
    return fig


def _symlog_ticks(values, linthresh: float, most: int = 4) -> list[float]:
    """Zero and at most ``most`` decades on each side of it that the values reach, from
    ``linthresh`` up (every decade on a symlog axis crowds its labels into each other)."""
    values = np.asarray(values, float)
    values = values[np.isfinite(values)]
    ticks = [0.0]
    for sign in (1.0, -1.0):
        reach = values[sign * values > linthresh] * sign
        if reach.size == 0:
            continue
        lo, hi = int(np.floor(np.log10(linthresh))), int(np.ceil(np.log10(reach.max())))
        step = max(1, -(-(hi - lo) // most))
        ticks += [sign * 10.0 ** k for k in range(hi, lo - 1, -step)]
    return sorted(ticks)


def convergence(record) -> Figure:
    """Scaled objective, worst scaled constraint, first-order residual (with the tolerance) and
    design variables against iteration; sharpness stages shaded, multiplier updates ticked."""
    s = record["sizing"]
    h = s["history"]
    attrs = s["@attrs"]
    it = np.asarray(h["iteration"])
    names = attrs["design_variables"]
    fig = Figure(figsize=(6.4, 8.0), layout="constrained")
    axs = fig.subplots(4, 1, sharex=True)
    axs[0].plot(it, h["objective"], color="C0")
    axs[0].set_ylabel("objective / initial [-]")
    scale_axis(axs[0], "y", h["objective"])
    if "constraints" in h:
        g = np.asarray(h["constraints"], float)
        worst = g.max(axis=1)
        axs[1].plot(it, worst, color="C1")
        axs[1].axhline(0.0, color="k", lw=0.8, ls=":")
        # The worst constraint crosses zero (violated > 0, met < 0) and closes on it over
        # decades: symmetric log, linear within 1e-6 of zero, shows both the sign and the approach.
        axs[1].set_yscale("symlog", linthresh=1e-6)
        axs[1].set_yticks(_symlog_ticks(g, 1e-6))
    axs[1].set_ylabel("worst scaled\nconstraint g [-]")
    residual = np.maximum(np.asarray(h["residual"], float), 1e-16)
    axs[2].plot(it, residual, color="C2")
    scale_axis(axs[2], "y", residual, float(attrs["tol"]))
    axs[2].axhline(float(attrs["tol"]), color="k", lw=0.8, ls=":", label=f"tolerance {float(attrs['tol']):g}")
    axs[2].set_ylabel("first-order\nresidual [-]")
    axs[2].legend(fontsize="small")
    for j, n in enumerate(names):
        units = _attrs_units(None, n)
        axs[3].plot(it, h[n], color=f"C{j}",
                    label=SYMBOLS.get(n, n) + (f" [{units}]" if units and units != "1" else ""))
    axs[3].set_ylabel("design variables")
    scale_axis(axs[3], "y", *[h[n] for n in names])
    axs[3].legend(fontsize="small")
    axs[3].set_xlabel("iteration")
    stage = np.asarray(h["stage"])
    p = np.asarray(h["p"], float)
    for k in np.unique(stage):
        sel = it[stage == k]
        if k % 2 == 1:
            for ax in axs:
                ax.axvspan(sel.min() - 0.5, sel.max() + 0.5, color="0.93", zorder=0)
        axs[0].annotate(f"p = {p[stage == k][0]:g}", (sel.min(), 1.0), xycoords=("data", "axes fraction"),
                        va="top", fontsize="x-small")
    updates = it[np.asarray(h["multiplier_update"]).astype(bool)]
    for x in updates:
        axs[1].axvline(x, color="0.6", lw=0.5)
    for ax in axs:
        ax.grid(alpha=0.3)
    status = "converged" if attrs.get("converged") else "not converged"
    _title(fig, record, f"optimiser convergence ({status}, {int(attrs['iterations'])} iterations)")
    handles = [Line2D([], [], color="0.6", lw=0.5, label="multiplier update")]
    if np.any(np.unique(stage) % 2 == 1):
        handles.append(Patch(color="0.93", label="alternate sharpness stages"))
    axs[1].legend(handles=handles, fontsize="small", loc="best")
    return fig


PLOTTERS = {"amplitude": amplitude, "convergence": convergence}


def render_sizing(record, kinds, out_dir, *, stem: str = "size", formats=("png", "pdf"), dpi: int = 150) -> list[Path]:
    """Write each kind of ``SIZING_KINDS`` to ``out_dir/<stem>_sizing_<kind>.<format>``."""
    for k in kinds:
        if k not in PLOTTERS:
            raise ValueError(f"unknown sizing plot {k!r}; the kinds are {', '.join(SIZING_KINDS)}")
    figures = [(f"{stem}_sizing_{k}", PLOTTERS[k](record)) for k in kinds]
    return save_figures(figures, out_dir, formats, dpi)
