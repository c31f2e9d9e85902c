"""Plots of time histories at a few grid points: roll and blade lag against time, the roll phase
plane, and the roll amplitude spectrum (the paper's Figs. 5-7 and 11-13)."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure
from matplotlib.transforms import blended_transform_factory

from ._common import (
    MAX_HISTORY_POINTS, evenly_spaced, panel_figure, point_text, scale_axis, set_title,
)
from .data import SweepData

#: The model's lag stop [deg] (docs/model.md section 1), drawn on physical lag angles.
LAG_STOP_DEG = 20.0
#: Scaled lag [rad] below which the blades are at rest over the lag window (no phase to quote).
LAG_AT_REST = 1e-4


def _history_points(data: SweepData, kind: str, points, max_points: int):
    """(t, grid indices to draw, note or None) for the history plots."""
    data.require(kind, "ode/history/t", "ode/history/theta_x")
    t = np.asarray(data.fields["ode/history/t"], float).ravel()
    theta = np.asarray(data.fields["ode/history/theta_x"], float)
    if theta.shape[-1] != t.size:
        raise ValueError(f"{kind} plot: 'ode/history/theta_x' has {theta.shape[-1]} samples, "
                         f"'ode/history/t' has {t.size}")
    if points is not None:
        chosen = []
        for pt in points:
            if isinstance(pt, dict):
                unknown = set(pt) - set(data.axes)
                if unknown:
                    raise ValueError(f"{kind} plot: points name {sorted(unknown)}, not grid axes {list(data.axes)}")
                chosen.append(tuple(int(np.argmin(np.abs(v - pt.get(n, v[0]))))
                                    for n, v in data.axes.items()))
            else:
                chosen.append(tuple(int(i) for i in pt))
        candidates = chosen
    else:
        candidates = [i for i in np.ndindex(data.grid_shape) if np.isfinite(theta[i]).any()]
    if not candidates:
        raise ValueError(f"{kind} plot: 'ode/history/theta_x' holds no finite history at any grid point")
    keep = evenly_spaced(len(candidates), max_points)
    note = None
    if keep.size < len(candidates):
        note = (f"showing {keep.size} of {len(candidates)} grid points with histories "
                f"(evenly spaced; pass points= to choose)")
    return t, [candidates[k] for k in keep], note


def _final_part(t: np.ndarray, window: float | None, fraction: float) -> np.ndarray:
    """Boolean mask of the last ``window`` seconds (default: the last ``fraction`` of the record)."""
    span = t[-1] - t[0]
    length = fraction * span if window is None else float(window)
    if length <= 0:
        raise ValueError(f"window must be positive, got {window}")
    return t >= t[-1] - length - 1e-12 * max(span, 1.0)


def _kappa(data: SweepData, index, kappa: float | None) -> float | None:
    if kappa is not None:
        return float(kappa)
    if "kappa" in data.axes:
        return data.point(index)["kappa"]
    value = data.attrs.get("kappa")
    try:
        return float(value) if value is not None else None
    except (TypeError, ValueError):
        return None


def time_history(data: SweepData, *, points=None, kappa: float | None = None,
                 lag_window: float | None = None, max_points: int = MAX_HISTORY_POINTS,
                 select: dict[str, float] | None = None) -> Figure:
    """Roll angle theta_x(t) over the whole record and the blade lag angles xi_k(t) over its final
    part (so the phase steps between blades can be read), one row per grid point.

    Lag angles in physical degrees (xi = xi~ / kappa) when kappa is known (the ``kappa`` argument,
    a ``kappa`` grid axis, or ``attrs["kappa"]``), with the +/-20 deg lag stop marked; otherwise the
    scaled lag xi~ in rad. Pitch theta_z is drawn with roll when the history has it.

    Args:
        data: needs ``ode/history/t`` and ``ode/history/theta_x`` (``ode/history/xi`` for the lag
            column).
        points: grid points to draw: a list of {axis: value} (nearest grid value; an axis left
            out takes its first value) or of index tuples. Default: every point with a history,
            at most ``max_points`` of them (evenly spaced; the title says so).
        kappa: lag scaling, overriding what the data say.
        lag_window: length [s] of the final part of the record in the lag column (default: the
            last tenth). The measured phase steps between neighbouring blades
            (``ode/inter_blade_phase``) are quoted there when the sweep has them.
        select: fix axes first, as in :func:`~gr_jax.plots.amplitude`.
    """
    data = data.sel(**select) if select else data
    t, indices, note = _history_points(data, "time_history", points, max_points)
    theta = np.asarray(data.fields["ode/history/theta_x"], float)
    xi = np.asarray(data.fields["ode/history/xi"], float) if data.has("ode/history/xi") else None
    theta_z = np.asarray(data.fields["ode/history/theta_z"], float) if data.has("ode/history/theta_z") else None
    ncols = 2 if xi is not None else 1
    fig = Figure(figsize=(6.2 * ncols, 2.3 * len(indices) + 0.9), layout="constrained")
    axs = fig.subplots(len(indices), ncols, squeeze=False, sharex="col")
    lag_part = _final_part(t, lag_window, 0.1)
    phase = (np.asarray(data.fields["ode/inter_blade_phase"], float)
             if data.has("ode/inter_blade_phase") else None)
    entries = {}
    for row, idx in enumerate(indices):
        ax = axs[row, 0]
        line = ax.plot(t, theta[idx], color="k", lw=0.8)[0]
        if theta_z is not None:
            entries[r"roll $\theta_x$"] = line
            entries[r"pitch $\theta_z$"] = ax.plot(t, theta_z[idx], color="C1", lw=0.8)[0]
        ax.set_ylabel(r"roll $\theta_x$ [rad]" if theta_z is None else "fuselage angle [rad]")
        ax.set_title(point_text(data, idx), fontsize="small", loc="left")
        scale_axis(ax, "y", theta[idx], None if theta_z is None else theta_z[idx])
        ax.grid(alpha=0.3)
        if xi is None:
            continue
        lax = axs[row, 1]
        k = _kappa(data, idx, kappa)
        lag = xi[idx]
        if lag.ndim == 1:
            lag = lag[:, None]
        moving = bool(np.nanmax(np.abs(lag[lag_part]), initial=0.0) > LAG_AT_REST)
        if k is not None:
            lag = np.degrees(lag / k)
            for sgn in (-1, 1):
                stop = lax.axhline(sgn * LAG_STOP_DEG, color="C3", ls=":", lw=0.9)
            entries[fr"$\pm${LAG_STOP_DEG:g} deg lag stop (physical lag $\tilde\xi_k/\kappa$, $\kappa$ = {k:.3g})"] = stop
            lax.set_ylabel(r"blade lag $\xi_k$ [deg]")
        else:
            lax.set_ylabel(r"scaled blade lag $\tilde\xi_k$ [rad]")
        for b in range(lag.shape[-1]):
            entries[fr"blade {b + 1}, $\xi_{{{b + 1}}}$"] = lax.plot(
                t[lag_part], lag[lag_part, b], lw=1.0, color=f"C{b % 10}", label=fr"$\xi_{{{b + 1}}}$")[0]
        scale_axis(lax, "y", lag[lag_part])
        lax.grid(alpha=0.3)
        if phase is not None and np.isfinite(phase[idx]).any() and moving:
            steps = ", ".join(f"{v:.0f}" for v in np.degrees(np.atleast_1d(phase[idx])))
            lax.set_title(f"phase steps between blades: {steps} deg", fontsize="small", loc="left")
        elif not moving:
            lax.set_title("blades at rest", fontsize="small", loc="left")
    for ax in axs[-1]:
        ax.set_xlabel("time $t$ [s]")
    for ax in axs.ravel():
        scale_axis(ax, "x", ax.get_lines()[0].get_xdata() if ax.get_lines() else None)
    if entries:
        # One legend for every row, below the columns: the lag curves fill their axes.
        fig.legend(list(entries.values()), list(entries), loc="outside lower center",
                   ncols=len(entries), fontsize="small")
    set_title(fig, data, "time histories", note)
    return fig


def _roll_segment(data, t, idx, window, fraction):
    theta = np.asarray(data.fields["ode/history/theta_x"], float)[idx]
    mask = _final_part(t, window, fraction) & np.isfinite(theta)
    if mask.sum() < 8:
        return None, None
    return t[mask], theta[mask]


def phase_plane(data: SweepData, *, window: float | None = None, points=None,
                max_points: int = MAX_HISTORY_POINTS, select: dict[str, float] | None = None) -> Figure:
    """Roll phase plane: theta_x' against theta_x over the final part of the history (Fig. 6).

    theta_x' comes from second-order finite differences of the sampled history (so it is only as
    smooth as the sampling: ask the sweep for enough points per period). A periodic limit
    cycle is a closed curve; aperiodic motion fills a band.

    Args:
        window: length [s] of the final part drawn (default: the last quarter of the record).
        points, max_points, select: as :func:`time_history`.
    """
    data = data.sel(**select) if select else data
    t, indices, note = _history_points(data, "phase_plane", points, max_points)
    fig, panels = panel_figure(len(indices), width=4.6, height=4.2, sharex=False)
    for (ax,), idx in zip(panels, indices):
        ts, th = _roll_segment(data, t, idx, window, 0.25)
        ax.set_title(point_text(data, idx), fontsize="small")
        ax.set_xlabel(r"roll $\theta_x$ [rad]")
        ax.set_ylabel(r"roll rate $\dot\theta_x$ [rad/s]")
        ax.grid(alpha=0.3)
        if ts is None:
            ax.text(0.5, 0.5, "too few samples in the window", transform=ax.transAxes, ha="center")
            continue
        rate = np.gradient(th, ts, edge_order=2)
        ax.plot(th, rate, color="k", lw=0.6)
        scale_axis(ax, "x", th)
        scale_axis(ax, "y", rate)
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.axvline(0.0, color="0.6", lw=0.6)
    span = "the last quarter of the record" if window is None else f"the last {window:g} s"
    set_title(fig, data, f"roll phase plane over {span}", note)
    return fig


def _amplitude_spectrum(ts: np.ndarray, th: np.ndarray):
    """(frequency [Hz], single-sided amplitude [rad]) of a Hann-tapered record.

    Resampled onto a uniform grid first if the samples are not evenly spaced; the scaling makes
    a sine of amplitude A peak at about A.
    """
    dt = np.diff(ts)
    if not np.allclose(dt, dt.mean(), rtol=1e-6):
        tu = np.linspace(ts[0], ts[-1], ts.size)
        th = np.interp(tu, ts, th)
        ts = tu
    step = (ts[-1] - ts[0]) / (ts.size - 1)
    w = np.hanning(ts.size)
    spec = np.fft.rfft((th - th.mean()) * w)
    amp = 2.0 * np.abs(spec) / w.sum()
    return np.fft.rfftfreq(ts.size, step), amp


def spectrum(data: SweepData, *, window: float | None = None, points=None,
             max_points: int = MAX_HISTORY_POINTS, select: dict[str, float] | None = None) -> Figure:
    """Amplitude spectrum of theta_x over the final part of the history (Fig. 7), log scale.

    Hann taper, single-sided amplitude [rad] against frequency [Hz]. Vertical lines mark the
    combination frequencies lambda, Omega, 2 Omega - lambda, 2 Omega and 2 Omega + lambda, with
    lambda from ``ode/lam`` at that point (else the spectrum's highest peak) and Omega from the
    grid axis (or ``attrs["Omega"]``; without either only lambda is marked).

    Args:
        window: length [s] of the final part analysed (default: the last half of the record).
        points, max_points, select: as :func:`time_history`.
    """
    data = data.sel(**select) if select else data
    t, indices, note = _history_points(data, "spectrum", points, max_points)
    lam_field = np.asarray(data.fields["ode/lam"], float) if data.has("ode/lam") else None
    fig = Figure(figsize=(7.2, 2.6 * len(indices) + 0.9), layout="constrained")
    axs = fig.subplots(len(indices), 1, squeeze=False, sharex=True)[:, 0]
    f_lines, f_nyquist = 0.0, np.inf
    for ax, idx in zip(axs, indices):
        ax.set_title(point_text(data, idx), fontsize="small", loc="left")
        ax.set_ylabel(r"$|\theta_x|$ amplitude [rad]")
        ax.grid(alpha=0.3)
        ts, th = _roll_segment(data, t, idx, window, 0.5)
        if ts is None:
            ax.text(0.5, 0.5, "too few samples in the window", transform=ax.transAxes, ha="center")
            continue
        f, amp = _amplitude_spectrum(ts, th)
        peak = float(np.max(amp[1:])) if amp.size > 1 else 0.0
        floor = peak * 1e-7 if peak > 0 else 1e-12
        shown = np.maximum(amp[1:], floor)
        ax.plot(f[1:], shown, color="k", lw=0.8)
        scale_axis(ax, "x", f[1:])
        if scale_axis(ax, "y", shown) == "log":
            ax.set_ylim(floor, peak * 3 if peak > 0 else 1.0)
        lam = float(lam_field[idx]) if lam_field is not None else np.nan
        lam_from = "ode/lam"
        if not np.isfinite(lam) and amp.size > 1:
            lam, lam_from = float(f[1 + np.argmax(amp[1:])]), "peak"
        Omega = data.point(idx).get("Omega", data.attrs.get("Omega"))
        lines = [(r"$\lambda$", lam)]
        if Omega is not None:
            Omega = float(Omega)
            lines += [(r"$\Omega$", Omega), (r"$2\Omega-\lambda$", 2 * Omega - lam),
                      (r"$2\Omega$", 2 * Omega), (r"$2\Omega+\lambda$", 2 * Omega + lam)]
        trans = blended_transform_factory(ax.transData, ax.transAxes)
        for label, freq in lines:
            if np.isfinite(freq) and freq > 0:
                ax.axvline(freq, color="C3", ls="--", lw=0.8, alpha=0.8)
                ax.text(freq, 0.97, label, transform=trans, rotation=90, ha="right", va="top",
                        fontsize="small", color="C3")
                f_lines = max(f_lines, freq)
        if lam_from == "peak":
            ax.text(0.99, 0.03, r"$\lambda$ from the spectral peak", transform=ax.transAxes,
                    ha="right", fontsize="x-small", color="0.3")
        f_nyquist = min(f_nyquist, f[-1])
    if np.isfinite(f_nyquist) and axs[-1].get_xscale() == "linear":
        axs[-1].set_xlim(0.0, min(f_lines * 1.2, f_nyquist) if f_lines > 0 else f_nyquist)
    axs[-1].set_xlabel("frequency [Hz]")
    span = "the last half of the record" if window is None else f"the last {window:g} s"
    set_title(fig, data, fr"roll spectrum (Hann taper) over {span}", note)
    return fig
