"""Plot kinds render headless (Agg) from synthetic sweeps, with units, curves and clear errors."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from gr_jax.plots import (  # noqa: E402
    PLOT_KINDS, SweepData, amplitude, default_kinds, growth_rate, hb_vs_ode, phase_plane, plot,
    render, spectrum, stability_map, time_history,
)

OMEGA_CRIT, HALF_BAND = 1.87, 0.76   # synthetic unstable band 1.11-2.63 Hz, as at the preset
REGIME_ATTRS = {"units": "1", "description": "regime", "flag_values": np.arange(5, dtype=np.int8),
                "flag_meanings": "stable limit_cycle unbounded disturbance_dependent failed"}
STATUS_ATTRS = {"units": "1", "description": "ode outcome", "flag_values": np.arange(6, dtype=np.int8),
                "flag_meanings": "settled growing decaying unbounded solver_failure nan"}
UNITS = {"Omega": "Hz", "sigma": "1/rad", "m_hx": "1/rad", "theta_x0": "rad"}


def _band_shape(omega):
    return 1.0 - ((omega - OMEGA_CRIT) / HALF_BAND) ** 2


def _sweep(axes: dict, n_branch: int = 2, ode: bool = True, title: str | None = "synthetic sweep"):
    """A sweep over Omega x (other axes) with linear, hb (n_branch branches), ode and regime fields."""
    mesh = np.meshgrid(*axes.values(), indexing="ij")
    grid = dict(zip(axes, mesh))
    omega = grid["Omega"]
    sigma = grid.get("sigma", np.full(omega.shape, 0.4))
    shape = _band_shape(omega)
    inside = shape > 0
    big = np.where(inside, 0.55 / (0.1 + sigma) * np.sqrt(np.clip(shape, 0, None)), np.nan)
    small = np.where(inside & (omega > 1.5), 0.3 * big, np.nan)
    # Store the small branch first in places: the plots must sort branches by amplitude.
    branches = [small, big] if n_branch == 2 else [big]
    theta = np.stack(branches, axis=-1)
    lam = np.where(np.isfinite(theta), 1.03 + 0.02 * (omega[..., None] - 1.78), np.nan)
    fields = {
        "linear/growth_rate": 0.05 * shape,
        "linear/stable": (~inside).astype(np.uint8),
        "linear/critical_frequency": np.full(omega.shape, 1.03),
        "hb/theta_x0": theta,
        "hb/xi0": 0.6 * theta,
        "hb/lam": lam,
        "hb/converged": np.isfinite(theta).astype(np.uint8),
        "hb/n_branches": np.isfinite(theta).sum(-1).astype(np.int16),
        "map/regime": np.where(inside, np.where(omega > 1.5, 3, 1), 0).astype(np.int8),
    }
    units = {"linear/growth_rate": "Hz", "linear/critical_frequency": "Hz", "hb/lam": "Hz"}
    field_attrs = {p: {"units": units.get(p, "rad" if p.startswith("hb/") else "1"), "description": p}
                   for p in fields}
    field_attrs["map/regime"] = REGIME_ATTRS
    if ode:
        status = np.where(inside, 0, 2).astype(np.int8)
        status[-1] = 3        # an unbounded run at the top speed (Omega is the first axis)
        fields |= {
            "ode/theta_x_amp": np.where(inside, 1.024 * big, 1e-6),
            "ode/lam": np.where(inside, 1.03 + 0.02 * (omega - 1.78), np.nan),
            "ode/status": status,
            "ode/xi_amp": np.repeat(np.where(inside, 0.6 * big, 0.0)[..., None], 3, -1),
        }
        field_attrs["ode/status"] = STATUS_ATTRS
    return SweepData(axes={k: np.asarray(v, float) for k, v in axes.items()},
                     axis_units={k: UNITS[k] for k in axes}, fields=fields, field_attrs=field_attrs,
                     attrs={"title": title} if title else {})


def _with_boundary(data: SweepData) -> SweepData:
    other = next(d for d in data.dims if d != "Omega")
    values = data.axes[other]
    lower = (OMEGA_CRIT - HALF_BAND + 0.05 * values)[:, None]
    upper = (OMEGA_CRIT + HALF_BAND - 0.1 * values)[:, None]
    return SweepData(data.axes, data.axis_units, data.fields, data.field_attrs,
                     boundary={"axis": other, "values": values, "lower": lower, "upper": upper},
                     attrs=data.attrs)


def _histories(sigmas=(0.0, 0.4), omega=1.78, kappa: float | None = 3.0) -> SweepData:
    """Omega x sigma points with roll and blade histories: quasi-periodic at sigma 0, periodic else."""
    t = np.linspace(0.0, 130.0, 2601)
    lam = 1.03
    theta, xi = [], []
    for s in sigmas:
        envelope = 1.0 - np.exp(-t / 15.0)
        th = 0.8 * np.cos(2 * np.pi * lam * t)
        if s == 0.0:
            th = th + 0.2 * np.cos(2 * np.pi * omega * t) + 0.1 * np.cos(2 * np.pi * (2 * omega - lam) * t)
        theta.append(envelope * th)
        phase = 2 * np.pi * (omega - lam) * t
        xi.append(np.stack([0.5 * envelope * np.sin(phase + 2 * np.pi * k / 3) for k in range(3)], -1))
    theta = np.asarray(theta)[None]            # (Omega=1, sigma, time)
    xi = np.asarray(xi)[None]                  # (Omega=1, sigma, time, blade)
    n = len(sigmas)
    fields = {
        "ode/history/t": t,
        "ode/history/theta_x": theta,
        "ode/history/xi": xi,
        "ode/theta_x_amp": np.abs(theta[..., -500:]).max(-1),
        "ode/lam": np.full((1, n), lam),
        "ode/status": np.zeros((1, n), np.int8),
        "ode/inter_blade_phase": np.full((1, n, 3), 2 * np.pi / 3),
    }
    return SweepData(axes={"Omega": np.array([omega]), "sigma": np.asarray(sigmas, float)},
                     axis_units={"Omega": "Hz", "sigma": "1/rad"}, fields=fields,
                     field_attrs={"ode/status": STATUS_ATTRS},
                     attrs={"title": "histories", **({"kappa": kappa} if kappa else {})})


OMEGA = np.linspace(1.0, 2.8, 37)
SIGMA = np.array([0.0, 0.4, 1.0])


@pytest.fixture(scope="module")
def sweep_1d():
    return _sweep({"Omega": OMEGA}, n_branch=1)


@pytest.fixture(scope="module")
def sweep_2d():
    return _with_boundary(_sweep({"Omega": OMEGA, "sigma": SIGMA}))


@pytest.fixture(scope="module")
def sweep_hist():
    return _histories()


def _lines_with_data(ax):
    """Plotted data lines (not the zero/reference lines): more than two points, some finite."""
    return [ln for ln in ax.get_lines() if np.asarray(ln.get_xdata()).size > 2
            and np.isfinite(np.asarray(ln.get_ydata(), float)).any() and ln.get_linestyle() != "None"]


def test_plot_kinds_are_the_contract():
    assert PLOT_KINDS == ("amplitude", "growth_rate", "map", "hb_vs_ode", "time_history",
                          "phase_plane", "spectrum", "lyapunov", "bifurcation")


@pytest.mark.parametrize("kind,which", [
    ("amplitude", "1d"), ("amplitude", "2d"), ("growth_rate", "1d"), ("growth_rate", "2d"),
    ("map", "2d"), ("hb_vs_ode", "1d"), ("hb_vs_ode", "2d"), ("time_history", "hist"),
    ("phase_plane", "hist"), ("spectrum", "hist"),
])
def test_each_kind_renders_png_and_pdf(kind, which, sweep_1d, sweep_2d, sweep_hist, tmp_path):
    data = {"1d": sweep_1d, "2d": sweep_2d, "hist": sweep_hist}[which]
    paths = render(data, kind, tmp_path, stem=which)
    assert [p.name for p in paths] == [f"{which}_{kind}.png", f"{which}_{kind}.pdf"]
    for p in paths:
        assert p.stat().st_size > 5_000, p
    with open(paths[0], "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"
    with open(paths[1], "rb") as f:
        assert f.read(5) == b"%PDF-"


def test_amplitude_one_line_per_sigma_and_branch(sweep_2d):
    fig = amplitude(sweep_2d)
    assert isinstance(fig, Figure)
    ax = fig.axes[0]
    assert ax.get_xlabel() == r"rotor speed $\Omega$ [Hz]"
    assert "[rad]" in ax.get_ylabel()
    # 3 sigma values x 2 branches of harmonic balance; time integration only as markers.
    assert len(_lines_with_data(ax)) == 3 * 2
    markers = [ln for ln in ax.get_lines() if ln.get_linestyle() == "None" and ln.get_marker() == "o"]
    assert len(markers) >= 3
    legend_titles = [leg.get_title().get_text() for leg in fig.legends]
    assert any("1/rad" in t for t in legend_titles)
    assert fig.get_suptitle().startswith("synthetic sweep")


def test_amplitude_sorts_branches_largest_first(sweep_2d):
    fig = amplitude(sweep_2d)
    lines = _lines_with_data(fig.axes[0])
    first, second = lines[0].get_ydata(), lines[1].get_ydata()
    both = np.isfinite(first) & np.isfinite(second)
    assert both.any() and np.all(first[both] >= second[both])


def test_amplitude_third_axis_gives_panels():
    data = _sweep({"Omega": OMEGA, "sigma": SIGMA, "m_hx": np.array([0.0, 0.5])})
    fig = amplitude(data)
    visible = [ax for ax in fig.axes if ax.get_visible()]
    assert len(visible) == 2
    assert "m_{hx}" in visible[1].get_title()
    one = amplitude(data, select={"m_hx": 0.5})
    assert len([ax for ax in one.axes if ax.get_visible()]) == 1
    assert "m_{hx}" in one.get_suptitle()


def test_too_many_panels_or_axes_is_an_error():
    data = _sweep({"Omega": OMEGA, "sigma": SIGMA, "m_hx": np.linspace(0, 1, 12)}, ode=False)
    with pytest.raises(ValueError, match="m_hx"):
        amplitude(data)
    data4 = _sweep({"Omega": OMEGA[:5], "sigma": SIGMA, "m_hx": np.array([0.0, 0.5]),
                    "theta_x0": np.array([0.1, 0.2])}, ode=False)
    with pytest.raises(ValueError, match="select="):
        amplitude(data4)
    with pytest.raises(ValueError, match="2-D grid"):
        stability_map(data4)


def test_many_curve_values_are_subsampled_and_said():
    data = _sweep({"Omega": OMEGA, "sigma": np.linspace(0, 1, 30)}, ode=False)
    fig = amplitude(data)
    assert len(_lines_with_data(fig.axes[0])) <= 12 * 2
    titles = [leg.get_title().get_text() for leg in fig.legends]
    assert any("of 30 values" in t for t in titles)


def test_growth_rate_zero_line_band_and_units(sweep_1d, sweep_2d):
    fig = growth_rate(sweep_1d)
    ax = fig.axes[0]
    assert ax.get_ylabel() == "linear growth rate [Hz]"
    assert ax.get_xlabel() == r"rotor speed $\Omega$ [Hz]"
    spans = [p for p in ax.patches]
    assert len(spans) == 1
    x = np.array([spans[0].get_x(), spans[0].get_x() + spans[0].get_width()])   # a Rectangle
    assert abs(x.min() - (OMEGA_CRIT - HALF_BAND)) < 1e-3 and abs(x.max() - (OMEGA_CRIT + HALF_BAND)) < 1e-3
    # sigma has no linear effect here: one curve, and the legend says so.
    fig2 = growth_rate(sweep_2d)
    assert len(_lines_with_data(fig2.axes[0])) == 1
    assert "no linear effect" in fig2.axes[0].get_legend().get_texts()[0].get_text()


def test_map_panels_boundary_and_regime_legend(sweep_2d):
    fig = stability_map(sweep_2d)
    main = [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]
    assert len(main) == 2                                   # amplitude, regime
    assert main[0].get_xlabel() == r"rotor speed $\Omega$ [Hz]"
    assert main[0].get_ylabel() == r"blade hydraulic damper $\tilde\sigma$ [1/rad]"
    # lower and upper band edge on each panel
    for ax in main:
        assert len([ln for ln in ax.get_lines() if ln.get_linestyle() == "--"]) == 2
    regime_legend = main[1].get_legend()
    labels = [t.get_text() for t in regime_legend.get_texts()]
    assert labels == ["stable", "limit cycle", "disturbance dependent"]
    colorbars = [ax for ax in fig.axes if ax.get_label() == "<colorbar>"]
    assert len(colorbars) == 1 and "[rad]" in colorbars[0].get_ylabel()


def test_map_with_linear_only_shows_growth_rate():
    data = _sweep({"Omega": OMEGA, "sigma": SIGMA}, ode=False)
    linear_only = SweepData(data.axes, data.axis_units,
                            {"linear/growth_rate": data.fields["linear/growth_rate"]})
    fig = stability_map(linear_only)
    assert "growth rate" in fig.axes[0].get_title()


def test_hb_vs_ode_has_amplitude_and_lambda(sweep_1d):
    fig = hb_vs_ode(sweep_1d)
    amp_ax, lam_ax = fig.axes[:2]
    assert "[rad]" in amp_ax.get_ylabel() and "[Hz]" in lam_ax.get_ylabel()
    assert lam_ax.get_xlabel() == r"rotor speed $\Omega$ [Hz]"
    assert "2.3 %" in fig.get_suptitle()       # 0.024 / 1.024
    # the unbounded run at the top speed is a triangle, not a circle
    assert any(ln.get_marker() == "^" for ln in amp_ax.get_lines())


def test_time_history_degrees_and_blades(sweep_hist):
    fig = time_history(sweep_hist)
    axs = fig.axes
    assert len(axs) == 2 * 2                                 # two points, roll and lag
    assert axs[1].get_ylabel() == r"blade lag $\xi_k$ [deg]"
    assert axs[-1].get_xlabel() == "time $t$ [s]"
    blade_lines = [ln for ln in axs[1].get_lines() if ln.get_label().startswith(r"$\xi")]
    assert len(blade_lines) == 3
    # 0.5 scaled / kappa 3 -> about 9.5 deg
    assert abs(np.abs(blade_lines[0].get_ydata()).max() - np.degrees(0.5 / 3.0)) < 0.2
    assert blade_lines[0].get_xdata()[0] >= 0.9 * 130.0 - 0.1       # the final tenth of the record
    assert "120, 120, 120 deg" in axs[1].get_title(loc="left")
    scaled = time_history(_histories(kappa=None))
    assert "scaled" in scaled.axes[1].get_ylabel() and "[rad]" in scaled.axes[1].get_ylabel()


def test_time_history_caps_points_and_says_so():
    data = _histories(sigmas=tuple(np.linspace(0.1, 1.0, 9)))
    fig = time_history(data, max_points=4)
    assert len(fig.axes) == 4 * 2
    assert "showing 4 of 9" in fig.get_suptitle()
    fig = time_history(data, points=[{"sigma": 0.5}])
    assert len(fig.axes) == 2


def test_phase_plane_uses_final_part(sweep_hist):
    fig = phase_plane(sweep_hist, window=20.0)
    ax = fig.axes[1]                                            # sigma 0.4: a pure cosine
    assert ax.get_xlabel() == r"roll $\theta_x$ [rad]" and "[rad/s]" in ax.get_ylabel()
    orbit = ax.get_lines()[0]
    # 20 s at 0.05 s sampling; the rate of a 0.8 rad, 1.03 Hz cosine peaks near 2 pi 1.03 0.8
    assert abs(orbit.get_xdata().size - 401) <= 1
    rate = np.asarray(orbit.get_ydata())
    assert 0.9 * 2 * np.pi * 1.03 * 0.8 < np.abs(rate).max() < 1.4 * 2 * np.pi * 1.03 * 0.8


def test_spectrum_peak_and_combination_lines(sweep_hist):
    fig = spectrum(sweep_hist)
    ax = fig.axes[0]
    assert ax.get_yscale() == "log" and fig.axes[-1].get_xlabel() == "frequency [Hz]"
    f, a = (np.asarray(v) for v in ax.get_lines()[0].get_data())
    assert abs(f[np.argmax(a)] - 1.03) < 0.02
    assert 0.6 < a.max() < 0.9                                 # Hann-scaled amplitude of 0.8 rad
    marks = sorted(ln.get_xdata()[0] for ln in ax.get_lines()[1:])
    omega, lam = 1.78, 1.03
    assert np.allclose(marks, sorted([lam, omega, 2 * omega - lam, 2 * omega, 2 * omega + lam]))


def test_spectrum_lambda_from_peak_without_ode_lam(sweep_hist):
    fields = {k: v for k, v in sweep_hist.fields.items() if k != "ode/lam"}
    data = SweepData(sweep_hist.axes, sweep_hist.axis_units, fields, attrs=sweep_hist.attrs)
    fig = spectrum(data)
    lam_line = fig.axes[0].get_lines()[1].get_xdata()[0]
    assert abs(lam_line - 1.03) < 0.02


@pytest.mark.parametrize("kind,missing", [
    ("amplitude", "hb/theta_x0"), ("growth_rate", "linear/growth_rate"), ("map", "map/regime"),
    ("hb_vs_ode", "ode/theta_x_amp"), ("time_history", "ode/history/t"),
    ("phase_plane", "ode/history/t"), ("spectrum", "ode/history/t"),
])
def test_missing_dataset_is_named(kind, missing, tmp_path):
    data = SweepData({"Omega": OMEGA, "sigma": SIGMA},
                     fields={"hb/theta_x0": np.zeros((OMEGA.size, SIGMA.size, 1))}
                     if kind == "hb_vs_ode" else {})
    with pytest.raises(ValueError, match=f"'{missing}'"):
        plot(data, kind)
    with pytest.raises(ValueError, match=f"'{missing}'"):
        render(data, [kind], tmp_path / "out")
    assert not (tmp_path / "out").exists()                      # nothing written


def test_bad_input_is_an_error(sweep_1d, tmp_path):
    with pytest.raises(ValueError, match="unknown plot kind"):
        render(sweep_1d, ["amplitudes"], tmp_path)
    with pytest.raises(ValueError, match="unknown figure format"):
        render(sweep_1d, ["amplitude"], tmp_path, formats=("gif",))
    with pytest.raises(ValueError, match="does not start with the grid shape"):
        SweepData({"Omega": OMEGA}, fields={"linear/growth_rate": np.zeros(3)})


def test_default_kinds(sweep_1d, sweep_2d, sweep_hist):
    assert default_kinds(sweep_1d) == ["amplitude", "growth_rate", "hb_vs_ode"]
    assert default_kinds(sweep_2d) == ["amplitude", "growth_rate", "hb_vs_ode", "map"]
    assert default_kinds(sweep_hist) == ["time_history", "phase_plane", "spectrum"]


def test_render_defaults_write_both_formats(sweep_2d, tmp_path):
    paths = render(sweep_2d, None, tmp_path / "figs", stem="fig2")
    assert len(paths) == 2 * len(default_kinds(sweep_2d))
    assert {p.suffix for p in paths} == {".png", ".pdf"}
    assert all(p.exists() and p.stat().st_size > 5_000 for p in paths)
