"""Plot kinds render headless (Agg) from synthetic sweeps, with units, curves and clear errors."""

from __future__ import annotations

import re
import zlib

import matplotlib

matplotlib.use("Agg")

import matplotlib.collections  # noqa: E402
import matplotlib.colors  # noqa: E402
import matplotlib.image  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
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


def _legends(fig):
    """Every legend of a figure: the figure's own and those of its axes."""
    return list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]


def _plain(text: str) -> str:
    """A title as one line of ordinary spaces (no line breaks, no no-break spaces)."""
    return " ".join(text.replace("\u00a0", " ").split())


def test_plot_kinds_are_the_contract():
    assert PLOT_KINDS == ("amplitude", "growth_rate", "map", "hb_vs_ode", "time_history",
                          "phase_plane", "spectrum", "lyapunov", "bifurcation", "coleman", "required",
                          "probability", "quantiles")


def _drawn(fig: Figure, dpi: int) -> np.ndarray:
    """The figure drawn in memory at ``dpi``: (rows, columns, RGBA) in [0, 1], first row on top."""
    fig.set_dpi(dpi)
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba(), float) / 255.0


def _over_white(rgba) -> np.ndarray:
    rgba = np.asarray(matplotlib.colors.to_rgba(rgba), float)
    return rgba[3] * rgba[:3] + (1 - rgba[3])


def _found_near(img: np.ndarray, xy_display: np.ndarray, color, radius: int = 2, tol: float = 0.1) -> np.ndarray:
    """For each display point (origin bottom left), whether a pixel within ``radius`` has ``color``."""
    rows, cols = img.shape[:2]
    target = _over_white(color)
    found = []
    for x, y in xy_display:
        r, c = int(round(rows - y)), int(round(x))
        patch = img[max(r - radius, 0):r + radius + 1, max(c - radius, 0):c + radius + 1, :3]
        found.append(patch.size > 0 and bool(np.any(np.max(np.abs(patch - target), axis=-1) < tol)))
    return np.asarray(found)


def _pdf_content(path) -> tuple[bytes, str]:
    """A PDF's content streams inflated, and the text they draw (the strings of its text blocks
    joined in drawing order)."""
    raw = path.read_bytes()
    content = b""
    for stream in re.findall(rb"stream\r?\n(.*?)endstream", raw, re.S):
        try:
            content += zlib.decompress(stream)
        except zlib.error:
            pass
    pieces = [re.sub(rb"\\(.)", rb"\1", string).decode("latin-1")
              for block in re.findall(rb"\bBT\b(.*?)\bET\b", content, re.S)
              for string in re.findall(rb"\(((?:[^()\\]|\\.)*)\)", block)]
    return content, "".join(pieces)


def _ascii_words(text: str) -> list[str]:
    """The plain words of a label, as a PDF draws them in ASCII: not mathtext, other glyphs, or
    words with a ligature (ff, fi, fl: one glyph)."""
    text = re.sub(r"\$[^$]*\$", " ", text)
    return [w for w in re.findall(r"[A-Za-z0-9.,]+", text)
            if len(w) > 1 and not any(pair in w for pair in ("ff", "fi", "fl"))]


def _assert_files_show(fig: Figure, png, pdf, dpi: int = 150) -> None:
    """The PNG holds the figure's pixels, its curves and legends; the PDF has its page size, its
    text and its curves' colours."""
    image = matplotlib.image.imread(png)
    drawn = _drawn(fig, dpi)
    assert image.shape == drawn.shape, (image.shape, drawn.shape)
    np.testing.assert_allclose(image, drawn, atol=1e-6)   # the file holds this figure (imread: float32)
    lines = [(ax, ln) for ax in fig.axes if ax.get_visible() for ln in _lines_with_data(ax)]
    assert lines or any(ax.collections for ax in fig.axes), "nothing drawn"
    for i, (ax, ln) in enumerate(lines):
        xy = np.column_stack([np.asarray(ln.get_xdata(), float), np.asarray(ln.get_ydata(), float)])
        if any(later_ax is ax and np.array_equal(xy, np.column_stack([later.get_xdata(), later.get_ydata()]).astype(float),
                                                 equal_nan=True) for later_ax, later in lines[i + 1:]):
            continue                                   # drawn over by a later curve of the same data
        # Midpoints of the drawn segments (both ends finite), away from the line's end caps.
        segment = np.all(np.isfinite(xy[1:]), axis=1) & np.all(np.isfinite(xy[:-1]), axis=1)
        ends = ln.get_transform().transform(np.where(np.isfinite(xy), xy, 0.0))
        middle = (0.5 * (ends[1:] + ends[:-1]))[segment]
        middle = middle[np.linspace(0, len(middle) - 1, min(len(middle), 25)).astype(int)] if len(middle) else middle
        middle = middle[[ax.bbox.contains(x, y) for x, y in middle]]
        if len(middle):
            found = _found_near(image, middle, ln.get_color())
            assert found.mean() >= 0.7, (ln.get_label(), found.mean())   # the curve is on the pixels of its data
    for ax in fig.axes:
        for mesh in ax.collections:
            if isinstance(mesh, matplotlib.collections.QuadMesh):
                packed = lambda rgb: np.round(np.asarray(rgb) * 255).astype(int) @ np.array([65536, 256, 1])  # noqa: E731
                colors = np.unique(packed([_over_white(c) for c in mesh.get_facecolors()]))
                box = ax.bbox
                region = image[int(image.shape[0] - box.y1):int(image.shape[0] - box.y0), int(box.x0):int(box.x1), :3]
                present = np.isin(colors, packed(region.reshape(-1, 3)))
                assert len(colors) > 1 and present.mean() >= 0.8, present.mean()   # the map's cells are drawn
    content, text = _pdf_content(pdf)
    width, height = fig.get_size_inches() * 72
    assert re.search(rb"/MediaBox \[ 0 0 ([0-9.]+) ([0-9.]+) \]", content + pdf.read_bytes()).groups() == (
        f"{width:g}".encode(), f"{height:g}".encode())
    strokes = {tuple(round(float(v), 3) for v in m) for m in
               re.findall(rb"([0-9.]+) ([0-9.]+) ([0-9.]+) RG", content)}
    strokes |= {(round(float(v), 3),) * 3 for v in re.findall(rb"(?<![0-9. ])\s?([0-9.]+) G\b", content)}
    for _, ln in lines:
        rgb = tuple(round(v, 3) for v in matplotlib.colors.to_rgb(ln.get_color()))
        assert rgb in strokes, (ln.get_label(), rgb)              # the PDF draws each curve in its colour
    labels = [t.get_text() for ax in fig.axes if ax.get_visible() for t in [ax.xaxis.label, ax.yaxis.label]]
    for ax in fig.axes:
        for axis, limits in ((ax.xaxis, ax.get_xlim()), (ax.yaxis, ax.get_ylim())):
            low, high = sorted(limits)
            labels += [tick.label1.get_text() for tick in axis.get_major_ticks()   # the ticks drawn
                       if ax.get_visible() and tick.label1.get_visible() and low <= tick.get_loc() <= high]
    labels += [t.get_text() for leg in _legends(fig) for t in leg.get_texts()]
    if fig._suptitle is not None:
        labels.append(fig._suptitle.get_text())
    words = [w for label in labels for w in _ascii_words(label)]
    assert words
    missing = [w for w in words if w not in text]
    assert not missing, missing                                    # tick labels, axis labels, legends, title
    for leg in _legends(fig):
        box = leg.get_window_extent()
        region = image[int(image.shape[0] - box.y1):int(image.shape[0] - box.y0), int(box.x0):int(box.x1), :3]
        for handle in leg.legend_handles:
            color = handle.get_color() if hasattr(handle, "get_color") and not hasattr(handle, "get_facecolor") \
                else handle.get_facecolor()
            if np.ndim(color) == 2:
                color = color[0]
            target = _over_white(color)
            assert np.any(np.max(np.abs(region - target), axis=-1) < 0.1), (leg, color)   # legend handles shown


@pytest.mark.parametrize("kind,which", [
    ("amplitude", "1d"), ("amplitude", "2d"), ("growth_rate", "1d"), ("growth_rate", "2d"),
    ("map", "2d"), ("hb_vs_ode", "1d"), ("hb_vs_ode", "2d"), ("time_history", "hist"),
    ("phase_plane", "hist"), ("spectrum", "hist"),
])
def test_each_kind_renders_png_and_pdf(kind, which, sweep_1d, sweep_2d, sweep_hist, tmp_path):
    data = {"1d": sweep_1d, "2d": sweep_2d, "hist": sweep_hist}[which]
    paths = render(data, kind, tmp_path, stem=which)
    assert [p.name for p in paths] == [f"{which}_{kind}.png", f"{which}_{kind}.pdf"]
    with open(paths[0], "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"
    with open(paths[1], "rb") as f:
        assert f.read(5) == b"%PDF-"
    _assert_files_show(plot(data, kind), *paths)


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
    legend_titles = [leg.get_title().get_text() for leg in _legends(fig)]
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
    titles = [leg.get_title().get_text() for leg in _legends(fig)]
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
    (legend,) = _legends(fig)                               # one, below the panels
    labels = [t.get_text() for t in legend.get_texts()]
    assert [lbl for lbl in labels if lbl.startswith("regime: ")] == [
        "regime: stable", "regime: limit cycle", "regime: disturbance dependent"]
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
    assert "2.3 %" in _plain(fig.get_suptitle())       # 0.024 / 1.024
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
    assert "showing 4 of 9" in _plain(fig.get_suptitle())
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
    kinds = default_kinds(sweep_2d)
    assert [p.name for p in paths] == [f"fig2_{k}.{f}" for k in kinds for f in ("png", "pdf")]
    for k, png, pdf in zip(kinds, paths[::2], paths[1::2]):
        _assert_files_show(plot(sweep_2d, k), png, pdf)


# One title per figure, legends inside, log axes where the data span decades -------------------
#
# Every plot kind, on synthetic sweeps: the title is the sweep's title followed by what the plot
# shows (said once, wrapped at word boundaries to the figure's width), the axis scales follow
# the data (log beyond two decades of finite positive values, linear otherwise and wherever a
# quantity changes sign), and each legend lies inside the figure (inside its axes, or below the
# axes without leaving part of the figure empty).

from gr_jax.plots import bifurcation, lyapunov  # noqa: E402
from gr_jax.plots import sizing as sizing_plots  # noqa: E402
from gr_jax.plots._common import _points_under, data_span, title_width  # noqa: E402


def _decades(data: SweepData, decades: float = 4.5) -> SweepData:
    """The same sweep with every roll amplitude multiplied by 10**(decades * (Omega - 1.1) / 1.5):
    over the unstable band 1.11-2.63 Hz the amplitudes then span about ``decades`` decades."""
    dims = list(data.dims)
    omega = np.meshgrid(*data.axes.values(), indexing="ij")[dims.index("Omega")]
    factor = 10.0 ** (decades * (omega - 1.1) / 1.5)
    fields = dict(data.fields)
    fields["hb/theta_x0"] = data.fields["hb/theta_x0"] * factor[..., None]
    if "ode/theta_x_amp" in fields:
        fields["ode/theta_x_amp"] = np.where(data.fields["ode/theta_x_amp"] > 1e-3,
                                             data.fields["ode/theta_x_amp"] * factor, 1e-6)
    return SweepData(data.axes, data.axis_units, fields, data.field_attrs, data.boundary, data.attrs)


def _lyapunov_sweep(title="Lyapunov exponents of a synthetic rotor"):
    kappa = np.array([0.1, 0.15, 0.2, 0.3, 0.5, 1.0, 3.0])
    sigma = np.array([0.0, 0.4])
    k = kappa[:, None] * np.ones((1, sigma.size))
    exponent = 0.3 * np.exp(-k / 0.05) - 0.002 + 0.001 * np.sin(7 * k)     # positive, then ~0 and < 0
    return SweepData({"kappa": kappa, "sigma": sigma}, {"kappa": "1", "sigma": "1/rad"},
                     {"lyapunov/exponent": exponent, "lyapunov/stderr": np.full(k.shape, 0.004)},
                     {"lyapunov/exponent": {"units": "1/s"}}, attrs={"title": title})


def _bifurcation_sweep(title="Bifurcation diagram: synthetic hydraulic blade dampers (m_hx = 0.5)",
                       decades: float = 0.0):
    """Continued branches over Omega for two sigma values: a stable arc that folds at the top
    speed and returns as an unstable cycle, and time integration at the grid speeds."""
    sigma = np.array([0.2, 0.4])
    s = np.linspace(0.0, 1.0, 80)
    param = np.empty((2, 1, s.size))
    amp = np.empty_like(param)
    for c, sg in enumerate(sigma):
        fold = 2.6 + 0.4 * (0.4 - sg)
        up = s < 0.8
        param[c, 0] = np.where(up, 1.1 + (fold - 1.1) * s / 0.8, fold - (fold - 2.6) * (s - 0.8) / 0.2)
        amp[c, 0] = np.where(up, 1.2 / (0.5 + sg) * np.sin(np.pi * 0.9 * s / 0.8) + 0.3 * s,
                             0.3 * (1.0 - s) / 0.2 + 0.05)
    amp *= 10.0 ** (decades * (param - 1.1) / 1.5)
    stable = np.broadcast_to(s < 0.8, param.shape).copy()
    omega = np.linspace(1.0, 3.2, 23)
    ode = np.interp(omega, param[0, 0, :64], amp[0, 0, :64], left=0.0, right=0.0)
    ode = np.stack([ode, 0.8 * ode], axis=-1)                       # (Omega, sigma)
    branches = {"axis": "sigma", "values": sigma, "parameter": param, "theta_x0": amp,
                "lam": np.full(param.shape, 1.1), "stable": stable,
                "fold_parameter": param[:, :, 63:64], "fold_theta_x0": amp[:, :, 63:64],
                "n_points": np.full((2, 1), s.size)}
    return SweepData({"Omega": omega, "sigma": sigma}, {"Omega": "Hz", "sigma": "1/rad"},
                     {"ode/theta_x_amp": ode, "ode/status": np.zeros(ode.shape, np.int8)},
                     {"ode/status": STATUS_ATTRS}, attrs={"title": title, "branches": branches})


def _sizing_record(decades: float = 0.0, title="Smallest lag damper sigma for a peak roll limit cycle <= 1 rad"):
    """A sizing file's dict as read_sizing_file returns it: one design variable, a roll limit."""
    omega = np.linspace(1.2, 2.6, 141)
    shape = np.clip(1.0 - ((omega - 1.62) / 1.0) ** 2, 0.0, None)
    growth = 10.0 ** (decades * (omega - 1.2) / 1.4)
    curve = lambda scale: {"theta_x0": (scale * np.sqrt(shape) * growth)[:, None],   # noqa: E731
                           "lag_deg": (15.0 * scale * np.sqrt(shape) * growth)[:, None],
                           "growth_rate": 0.15 * shape - 0.01}
    n = 40
    it = np.arange(n)
    return {"@attrs": {"title": title},
            "sizing": {
                "@attrs": {"design_variables": ["sigma"], "objective": "size",
                           "constraints": {"peak_roll_amplitude": ["max", 1.0]}, "tol": 1e-6,
                           "converged": True, "iterations": n},
                "initial": {"sigma": 0.5}, "optimum": {"sigma": 1.066},
                "curves": {"Omega": omega, "initial": curve(1.27), "optimum": curve(1.0)},
                "check": {"time_integration": {"Omega": omega[::20], "roll_amplitude": (np.sqrt(shape) * growth)[::20] * 1.01,
                                               "lag_deg": (15 * np.sqrt(shape) * growth)[::20] * 1.01}},
                "history": {"iteration": it, "objective": 1.0 + 1.1 * (1 - np.exp(-it / 8.0)),
                            "constraints": (0.27 * np.exp(-it / 5.0) - 1e-4)[:, None],
                            "residual": 10.0 ** (-7.5 * it / (n - 1)), "stage": (it >= 25).astype(int),
                            "p": np.where(it >= 25, 256.0, 64.0), "multiplier_update": it % 10 == 9,
                            "sigma": 0.5 + 0.566 * (1 - np.exp(-it / 8.0))},
            }}


def _check_title(fig, expected: str):
    """The figure's one title says ``expected``, wrapped at word boundaries to the figure's width."""
    text = fig.get_suptitle()
    lines = text.split("\n")
    assert _plain(text) == expected                   # nothing else, no word cut or glued
    width = title_width(fig)
    assert all(len(line) <= width for line in lines), (lines, width)
    for line in lines:                                # no line starts or ends inside "x = v"
        assert not line.rstrip().endswith(("=", "(")) and not line.lstrip().startswith(("=", ")"))
    # The figure says what it is once: the description is not repeated in the title, and no
    # axes title repeats the figure's title.
    words = _plain(expected).lower().split()
    for i in range(len(words) - 2):
        phrase = " ".join(words[i:i + 3])
        if not any(ch.isdigit() for ch in phrase) and len(phrase) > 12:
            assert _plain(text).lower().count(phrase) == 1, phrase
    for ax in fig.axes:
        for loc in ("left", "center", "right"):
            assert _plain(ax.get_title(loc=loc)).lower() not in _plain(text).lower() or not ax.get_title(loc=loc)


def _check_layout(fig):
    """The title and every legend lie inside the figure; a legend of an axes lies inside its axes
    and covers none of its data points, a legend of the figure lies below every axes; the axes
    fill most of the figure's width (no half-empty figure beside a legend)."""
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    renderer = canvas.get_renderer()
    box = fig.bbox
    tol = 2.0

    def inside(b, outer):
        return (b.x0 >= outer.x0 - tol and b.y0 >= outer.y0 - tol and b.x1 <= outer.x1 + tol
                and b.y1 <= outer.y1 + tol)

    assert inside(fig._suptitle.get_window_extent(renderer), box)
    legends = _legends(fig)
    for leg in legends:
        assert inside(leg.get_window_extent(renderer), box)
    for ax in fig.axes:
        if ax.get_legend() is not None:
            assert inside(ax.get_legend().get_window_extent(renderer), ax.bbox)
            assert _points_under(ax.get_legend(), ax) == 0
    for leg in fig.legends:
        top = leg.get_window_extent(renderer).y1
        assert all(top <= ax.get_tightbbox(renderer).y0 + tol for ax in fig.axes if ax.get_visible())
    visible = [ax for ax in fig.axes if ax.get_visible()]
    x0 = min(ax.get_tightbbox(renderer).x0 for ax in visible)
    x1 = max(ax.get_tightbbox(renderer).x1 for ax in visible)
    assert (x1 - x0) / box.width > 0.85, (x1 - x0) / box.width
    return legends


def _scales(ax):
    return ax.get_xscale(), ax.get_yscale()


T = "synthetic sweep"
AMPLITUDE = f"{T} Limit-cycle roll amplitude"


def test_data_span_is_largest_over_10th_percentile():
    # One value near a Hopf onset does not make a branch "span decades"; a 1/sigma law does, and
    # so do a few spectral lines above a floor.
    onset = np.r_[1e-3, np.linspace(0.5, 1.5, 30)]
    assert data_span(onset) < 10
    assert data_span(np.logspace(0, 4, 50)) > 1000
    assert data_span(np.r_[np.full(95, 1e-7), [0.8, 0.1, 0.02]]) > 1e6
    assert data_span(np.array([np.nan, -1.0, 0.0, 2.0])) == 1.0


@pytest.mark.parametrize("decades,scale", [(0.0, "linear"), (4.5, "log")])
def test_amplitude_title_scale_legend(decades, scale):
    data = _decades(_sweep({"Omega": OMEGA, "sigma": SIGMA}), decades)
    fig = amplitude(data)
    _check_title(fig, AMPLITUDE)
    ax = fig.axes[0]
    assert _scales(ax) == ("linear", scale)
    drawn = np.concatenate([np.asarray(ln.get_ydata(), float) for ln in _lines_with_data(ax)])
    assert (data_span(drawn) > 100) == (scale == "log")
    assert len(_check_layout(fig)) == 1                # one legend: inside, or below the axes
    if scale == "log":                                # runs at rest: triangles at the bottom
        assert any(ln.get_marker() == "v" for ln in ax.get_lines())


def test_amplitude_with_many_curves_has_one_compact_legend_below():
    data = _sweep({"Omega": OMEGA, "sigma": np.linspace(0, 1, 30)}, ode=False)
    fig = amplitude(data)
    (legend,) = _check_layout(fig)
    assert legend in fig.legends and legend._ncols >= 3


@pytest.mark.parametrize("decades", [0.0, 4.0])
def test_growth_rate_title_and_linear_scale_through_zero(decades):
    data = _sweep({"Omega": OMEGA, "sigma": SIGMA})
    fields = dict(data.fields)
    # Sign-changing growth rates stay linear, however many decades their magnitude spans.
    fields["linear/growth_rate"] = data.fields["linear/growth_rate"] * 10.0 ** (decades * (data.fields["linear/growth_rate"] > 0))
    fig = growth_rate(SweepData(data.axes, data.axis_units, fields, data.field_attrs, attrs=data.attrs))
    _check_title(fig, f"{T} Linear stability: largest real part of the multiblade eigenvalues")
    assert _scales(fig.axes[0]) == ("linear", "linear")
    _check_layout(fig)


@pytest.mark.parametrize("decades,scale", [(0.0, "linear"), (4.5, "log")])
def test_map_title_colour_scale_and_legend_below(decades, scale):
    data = _decades(_with_boundary(_sweep({"Omega": OMEGA, "sigma": SIGMA})), decades)
    fig = stability_map(data)
    _check_title(fig, f"{T} Stability map")
    main = [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]
    assert all(_scales(ax) == ("linear", "linear") for ax in main)
    (bar,) = [ax for ax in fig.axes if ax.get_label() == "<colorbar>"]
    assert bar.get_yscale() == scale and "[rad]" in bar.get_ylabel()
    (legend,) = _check_layout(fig)
    assert legend in fig.legends                      # the maps fill their axes: below them


@pytest.mark.parametrize("decades,scale", [(0.0, "linear"), (4.5, "log")])
def test_hb_vs_ode_title_scales_legend(decades, scale):
    fig = hb_vs_ode(_decades(_sweep({"Omega": OMEGA}, n_branch=1), decades))
    text = _plain(fig.get_suptitle())
    assert text.startswith(f"{T} Harmonic balance vs time integration; time integration differs")
    _check_title(fig, text)
    amp_ax, lam_ax = fig.axes[:2]
    assert _scales(amp_ax) == ("linear", scale) and _scales(lam_ax) == ("linear", "linear")
    assert len(_check_layout(fig)) == 1


def test_history_kinds_titles_scales_legends(sweep_hist):
    fig = time_history(sweep_hist)
    _check_title(fig, "histories Time histories")
    assert all(_scales(ax) == ("linear", "linear") for ax in fig.axes)
    (legend,) = _check_layout(fig)                     # blades and stop, once, below the columns
    assert [t.get_text() for t in legend.get_texts()][:1] == [
        r"$\pm$20 deg lag stop (physical lag $\tilde\xi_k/\kappa$, $\kappa$ = 3)"]
    fig = phase_plane(sweep_hist)
    _check_title(fig, "histories Roll phase plane over the last quarter of the record")
    assert all(_scales(ax) == ("linear", "linear") for ax in fig.axes)
    _check_layout(fig)
    fig = spectrum(sweep_hist)
    _check_title(fig, "histories Roll spectrum (Hann taper) over the last half of the record")
    assert all(_scales(ax) == ("linear", "log") for ax in fig.axes)
    _check_layout(fig)


def test_lyapunov_title_scales_legend():
    fig = lyapunov(_lyapunov_sweep())
    _check_title(fig, "Lyapunov exponents of a synthetic rotor Chaos indicator: largest Lyapunov "
                      "exponent (tangent equations)")
    assert _scales(fig.axes[0]) == ("linear", "linear")          # exponents change sign
    assert len(_check_layout(fig)) == 1


@pytest.mark.parametrize("decades,scale", [(0.0, "linear"), (4.0, "log")])
def test_bifurcation_says_bifurcation_diagram_once(decades, scale):
    fig = bifurcation(_bifurcation_sweep(decades=decades))
    _check_title(fig, "Bifurcation diagram: synthetic hydraulic blade dampers (m_hx = 0.5) "
                      "Harmonic-balance branches by pseudo-arclength continuation")
    assert _plain(fig.get_suptitle()).lower().count("bifurcation diagram") == 1
    assert _scales(fig.axes[0]) == ("linear", scale)
    assert len(_check_layout(fig)) == 1
    # Without the phrase in the sweep's title the figure says what it is.
    fig = bifurcation(_bifurcation_sweep(title="Hydraulic blade dampers"))
    _check_title(fig, "Hydraulic blade dampers Bifurcation diagram: harmonic-balance branches by "
                      "pseudo-arclength continuation")


def test_long_titles_wrap_at_word_boundaries():
    long = ("Basin map: rotor speed x roll disturbance, dry-friction blade dampers (m_db = 0.025), "
            "with a title long enough to need three lines at this width")
    data = _sweep({"Omega": OMEGA, "sigma": SIGMA}, title=long)
    fig = amplitude(data, select={"sigma": 0.4})
    _check_title(fig, long + r" Limit-cycle roll amplitude ($\tilde\sigma$ = 0.4 1/rad)")
    lines = fig.get_suptitle().split("\n")
    assert len(lines) >= 3
    assert any("(m_db\u00a0=\u00a00.025)" in line for line in lines)    # the phrase kept whole
    _check_layout(fig)


@pytest.mark.parametrize("decades,scale", [(0.0, "linear"), (4.0, "log")])
def test_sizing_plots_titles_scales_legends(decades, scale):
    record = _sizing_record(decades)
    title = record["@attrs"]["title"]
    fig = sizing_plots.amplitude(record)
    _check_title(fig, f"{title} Limit cycles before and after sizing")
    roll, lag = fig.axes
    assert _scales(roll) == ("linear", scale) and _scales(lag) == ("linear", scale)
    _check_layout(fig)
    fig = sizing_plots.convergence(record)
    _check_title(fig, f"{title} Optimiser convergence (converged, 40 iterations)")
    objective, constraint, residual, design = fig.axes
    assert objective.get_yscale() == "linear" and design.get_yscale() == "linear"
    assert constraint.get_yscale() == "symlog"          # crosses zero and closes on it over decades
    assert residual.get_yscale() == "log"               # 7.5 decades
    _check_layout(fig)
