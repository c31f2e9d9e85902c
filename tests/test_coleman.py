"""Every multiblade mode (``analyses.linear.linear_modes``) and the Coleman diagram: the modes
against Floquet multipliers and the closed-form uncoupled modes, followed along the rotor speed
without label swaps; their sweep datasets, the coleman plot and its config checks."""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from scipy.optimize import linear_sum_assignment  # noqa: E402

from gr_jax import cli, from_physical  # noqa: E402
from gr_jax.analyses.floquet import floquet_analysis  # noqa: E402
from gr_jax.analyses.linear import (  # noqa: E402
    TRACK_STEPS, _linear_modes, linear_modes, linear_stability, mode_names,
)
from gr_jax.batching import batch_rotor, map_batch  # noqa: E402
from gr_jax.models.multiblade import rotating_lag_frequency  # noqa: E402
from gr_jax.parameters import tang_dowell_1986  # noqa: E402
from gr_jax.plots import SweepData, coleman, render  # noqa: E402
from gr_jax.plots.from_file import load_sweep_data  # noqa: E402
from gr_jax.storage import describe, read_sweep  # noqa: E402
from gr_jax.sweep.runner import run_sweep  # noqa: E402
from gr_jax.sweep.spec import ConfigError, parse_spec, sweep_spec  # noqa: E402

#: The soft-in-plane rotor of the continuity check: a lag spring above the roll frequency, so
#: that |Omega - omega_rot| falls through P_x (at 0.58 Hz), through zero (1.68 Hz) and meets P_x
#: again (coalescence, 2.7-3.1 Hz).
SOFT_IN_PLANE = dict(nu0=0.3, omega_lag=1.6)


def _expected_multipliers(params, Omega):
    """exp(2 pi s / Omega) for every multiblade eigenvalue s and its conjugate: the N - 2
    reactionless blade modes share the collective's pair (the differential and higher cyclic
    ones included)."""
    m = linear_modes(params, Omega)
    names = mode_names(params)
    s = np.asarray(m.eigenvalue)
    coupled = [s[i] for i, n in enumerate(names) if n not in ("collective_lag", "differential_lag")]
    blade = [s[names.index("collective_lag")]] * (params.N - 2)
    values = np.array(coupled + blade)
    values = np.concatenate([values, values.conj()])
    return np.exp(2 * math.pi * values / Omega), m


@pytest.mark.parametrize("kw, Omega", [({}, 1.78), ({}, 0.9), (dict(fuselage="roll_pitch", N=4, P_z=1.3), 2.2)])
def test_modes_are_the_floquet_multipliers_of_the_rotating_frame_equations(kw, Omega):
    # The rotating-frame equations have period T = 1/Omega s. A multiblade eigenvalue s [Hz used
    # as an angular rate] is a solution exp(s tau), tau = 2 pi t, times multiblade coefficients
    # periodic in T, so over one period it gains mu = exp(2 pi s T) = exp(2 pi s / Omega):
    # |mu| = exp(2 pi g / Omega), arg mu = 2 pi f / Omega (mod 2 pi). The Floquet solve knows
    # nothing of multiblade coordinates.
    params = tang_dowell_1986(**kw)
    expected, modes = _expected_multipliers(params, Omega)
    floquet = np.asarray(floquet_analysis(params, Omega).multipliers)
    assert expected.size == floquet.size
    cost = np.abs(expected[:, None] - floquet[None, :])
    rows, cols = linear_sum_assignment(cost)
    # Multipliers carry the Dopri8 error (rtol = atol = 1e-12) times the largest |mu| (< 3).
    assert cost[rows, cols].max() < 1e-8, cost[rows, cols].max()
    # The same statement per mode, in the project's Hz: modulus and angle.
    for s in np.asarray(modes.eigenvalue):
        mu = floquet[np.argmin(np.abs(floquet - np.exp(2 * math.pi * s / Omega)))]
        assert math.log(abs(mu)) * Omega / (2 * math.pi) == pytest.approx(s.real, abs=1e-8)
        angle = (2 * math.pi * s.imag / Omega - np.angle(mu) + math.pi) % (2 * math.pi) - math.pi
        assert abs(angle) < 1e-8


@pytest.mark.parametrize("kw", [{}, SOFT_IN_PLANE, dict(fuselage="roll_pitch", N=4, P_z=1.3, n_z=0.05)])
def test_without_coupling_every_mode_is_its_closed_form_uncoupled_mode(kw):
    params = tang_dowell_1986(eps1=0.0, **kw)
    W = np.linspace(0.3, 3.6, 34)
    m = linear_modes(params, W)
    wr = np.asarray(rotating_lag_frequency(params, W))
    wd = np.sqrt(wr**2 - params.n_b[0] ** 2)                      # damped rotating lag frequency
    nb, nx, nz = float(params.n_b[0]), float(params.n_x), float(params.n_z)
    closed = {
        "regressing_lag": -nb + 1j * np.abs(W - wd),
        "progressing_lag": -nb + 1j * (W + wd),
        "body_roll": np.full(W.shape, -nx + 1j * math.sqrt(float(params.P_x) ** 2 - nx**2)),
        "body_pitch": np.full(W.shape, -nz + 1j * math.sqrt(float(params.P_z) ** 2 - nz**2)),
        "collective_lag": -nb + 1j * wd,
        "differential_lag": -nb + 1j * wd,
    }
    names = mode_names(params)
    for i, name in enumerate(names):
        s = closed[name]
        np.testing.assert_allclose(np.asarray(m.frequency)[:, i], s.imag, rtol=0, atol=1e-12, err_msg=name)
        np.testing.assert_allclose(np.asarray(m.growth_rate)[:, i], s.real, rtol=0, atol=1e-12, err_msg=name)
        np.testing.assert_allclose(np.asarray(m.damping_ratio)[:, i], -s.real / np.abs(s), rtol=1e-10, err_msg=name)
    # Undamped, each mode lies on its own uncoupled line, to round-off.
    undamped = linear_modes(params.replace(n_b=0.0, n_x=0.0, n_z=0.0), W)
    np.testing.assert_allclose(undamped.frequency, undamped.uncoupled_frequency, rtol=0, atol=1e-12)


@pytest.mark.parametrize("kw", [SOFT_IN_PLANE, {}], ids=["soft_in_plane", "preset"])
def test_each_named_mode_is_followed_without_label_swaps(kw):
    # The eigenvalues are analytic in Omega away from exceptional points (none on the real Omega
    # line of a damped rotor), so each mode's frequency and growth rate change by at most
    # max|ds/dOmega| * h per grid step h. The uncoupled lines have slopes 1 +/- nu0 (< 2); the
    # coupling changes slopes by O(1) where modes veer (up to 1.75 measured on these grids), so
    # 4 h is a bound. A label swap instead moves a line by the distance between two modes, in
    # frequency or growth rate at least 0.054 Hz (soft-in-plane, their closest approach, at
    # 2.59 Hz in the band; 0.27 Hz in frequency at the veering near 0.6 Hz) and 0.080 Hz at the
    # preset: beyond 4 h for h <= 0.01 Hz. And halving h halves the largest change: no jumps.
    params = tang_dowell_1986(**kw)
    worst = []
    for h in (0.01, 0.005):
        W = np.arange(0.2, 3.6 + h / 2, h)
        m = linear_modes(params, W)
        steps = np.stack([np.abs(np.diff(np.asarray(m.frequency), axis=0)),
                          np.abs(np.diff(np.asarray(m.growth_rate), axis=0))])
        assert steps.max() <= 4 * h, (h, steps.max(axis=1).max(axis=0) / h)
        worst.append(steps.max(axis=1))
    assert np.all(worst[1] <= 0.6 * worst[0] + 1e-12), (worst[0], worst[1])
    # The grid does cross what it should: the regressing line through zero, and the band.
    if kw:
        assert np.asarray(m.frequency)[:, :3].min() < 0.02            # a coupled line through zero
    assert np.asarray(linear_stability(params, W).growth_rate).max() > 0.05


HAMMOND = dict(N=4, blade_mass_moment=289.1, blade_inertia=1084.7, blade_mass=94.9, hinge_offset=0.3048,
               lag_damper=4000.0, hub_mass_x=8026.6, hub_stiffness_x=1240481.8, hub_damping_x=51078.7,
               hub_mass_y=3283.6, hub_stiffness_y=1240481.8, hub_damping_y=25539.3)


@pytest.mark.parametrize("params, W", [
    # nu0 near 1 puts the reference speed far away (32 Hz) and the steps at 0.06 Hz.
    (tang_dowell_1986(nu0=0.95, omega_lag=0.5), np.linspace(0.1, 4.0, 40)),
    # Hammond's heavily damped hub modes near the regressing lag line: 128 steps did not
    # resolve them (the names alternated between neighbouring speeds at 6-12 rad/s).
    (from_physical(**HAMMOND), np.linspace(0.8, 2.0, 25)),
])
def test_the_continuation_is_resolved(params, W):
    # TRACK_STEPS from the reference speed give the modes that 4 x as many do, bit for bit.
    fine = map_batch(lambda p, w: _linear_modes(p, w, 4 * TRACK_STEPS), params, W)
    np.testing.assert_array_equal(linear_modes(params, W).eigenvalue, fine.eigenvalue)


@pytest.mark.parametrize("kw", [{}, SOFT_IN_PLANE, dict(fuselage="roll_pitch", N=4, P_z=1.3)])
def test_the_largest_modal_growth_rate_is_linear_stabilitys(kw):
    params = tang_dowell_1986(**kw)
    W = np.linspace(0.2, 4.0, 77)
    m = linear_modes(params, W)
    np.testing.assert_array_equal(np.asarray(m.growth_rate).max(axis=-1), linear_stability(params, W).growth_rate)
    zeta = np.asarray(m.damping_ratio)
    assert np.all((zeta < 0) == (np.asarray(m.growth_rate) > 0))
    assert np.all(np.asarray(m.frequency) >= 0)


def test_a_batch_is_the_loop_and_names_follow_the_structure():
    params = batch_rotor(tang_dowell_1986(**SOFT_IN_PLANE), n_b=[0.02, 0.03, 0.05])
    W = np.array([[0.6], [1.7], [2.9]]) * np.ones((1, 3))      # (speed, n_b) grid
    batch = linear_modes(params, W)
    assert batch.frequency.shape == (3, 3, 4)
    for i in range(3):
        for j, nb in enumerate((0.02, 0.03, 0.05)):
            one = linear_modes(tang_dowell_1986(n_b=nb, **SOFT_IN_PLANE), W[i, j])
            np.testing.assert_allclose(batch.eigenvalue[i, j], one.eigenvalue, rtol=1e-12, atol=1e-14)
    assert mode_names(tang_dowell_1986(N=4, fuselage="roll_pitch")) == (
        "regressing_lag", "progressing_lag", "body_roll", "body_pitch", "collective_lag", "differential_lag")
    with pytest.raises(ValueError, match="N"):
        linear_modes(tang_dowell_1986(N=2), 1.0)


# --------------------------------------------------------------------------------------------
# Sweep file, gr-jax info, the plot


def _drawn(fig) -> np.ndarray:
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba(), float) / 255.0


def _check_coleman_figure(fig, data, units: str, n_panels: int, extra_labels=()):
    """Panels, units, the colour bar, the legend, the shaded band and the red unstable stretches."""
    img = _drawn(fig)
    factor = 2 * math.pi if units == "rad/s" else 1.0
    panels = [ax for ax in fig.axes if ax.get_ylabel().startswith("modal frequency")]
    assert len(panels) == n_panels
    assert all(f"[{units}]" in ax.get_xlabel() and f"[{units}]" in ax.get_ylabel() for ax in panels)
    assert panels[0].get_xlim()[1] == pytest.approx(factor * data.axes["Omega"][-1])
    bars = [ax for ax in fig.axes if "damping ratio" in ax.get_ylabel()]
    assert len(bars) == 1 and "[%]" in bars[0].get_ylabel()     # the colour bar, in %
    legends = fig.legends + [ax.get_legend() for ax in fig.axes if ax.get_legend()]
    legend = [t.get_text() for leg in legends for t in leg.get_texts()]
    for label in ("regressing lag", "progressing lag", "body roll", "collective lag (reactionless)",
                  "linearly unstable band (growth rate > 0)", "unstable (damping ratio < 0)") + tuple(extra_labels):
        assert label in legend, legend
    # The unstable band is shaded over the speeds where the growth rate is > 0.
    g = np.asarray(data.fields["linear/growth_rate"], float).reshape(data.axes["Omega"].size, -1)[:, 0]
    spans = panels[0].patches
    assert spans, "no band shaded"
    inside = data.axes["Omega"][g > 0] * factor
    assert min(p.get_x() for p in spans) <= inside.min()
    assert max(p.get_x() + p.get_width() for p in spans) >= inside.max()
    assert np.sum((img[..., 0] > 0.55) & (img[..., 1] < 0.35) & (img[..., 2] < 0.35)) > 200   # red stretches
    assert np.mean(img[..., :3] < 0.9) > 0.02                  # lines drawn, not a blank figure


def test_sweep_writes_every_mode_and_the_coleman_plot_draws_it(tmp_path):
    spec = sweep_spec(model=tang_dowell_1986(blade_damper="viscous"),
                      grid={"Omega": np.linspace(0.5, 3.2, 28), "n_x": [0.0315, 0.06]},
                      analyses={"linear": {}}, plots=[{"kind": "coleman", "units": "rad/s"}], title="Coleman check")
    path = str(tmp_path / "coleman.h5")
    run_sweep(spec, output=path)
    stored = read_sweep(path)
    names = mode_names(spec.base_params)
    assert names == ("regressing_lag", "progressing_lag", "body_roll", "collective_lag")
    for field, units in (("frequency", "Hz"), ("damping_ratio", "%"), ("uncoupled_frequency", "Hz")):
        assert stored[f"linear/{field}"].shape == (28, 2, 4)
        assert stored.field_dims[f"linear/{field}"] == ("Omega", "n_x", "mode")
        assert stored.field_attrs[f"linear/{field}"]["modes"] == " ".join(names)
        assert stored.field_attrs[f"linear/{field}"]["units"] == units
    direct = linear_modes(batch_rotor(spec.base_params, n_x=[0.0315, 0.06]), stored.axes["Omega"][:, None])
    np.testing.assert_allclose(stored["linear/frequency"], direct.frequency, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(stored["linear/damping_ratio"], 100.0 * np.asarray(direct.damping_ratio),
                               rtol=1e-12, atol=1e-12)
    assert stored["linear/growth_rate"].shape == (28, 2)       # as before
    info = describe(path)
    assert all(f"{i}={n}" in info for i, n in enumerate(names)), info
    data = load_sweep_data(path)
    _check_coleman_figure(coleman(data, units="rad/s"), data, "rad/s", 2)
    paths = render(data, "coleman", tmp_path / "plots", options={"coleman": {"units": "rad/s"}})
    assert paths[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert cli.main(["plot", path, "--kind", "coleman", "--out", str(tmp_path / "cli")]) == 0
    assert (tmp_path / "cli" / "coleman_coleman.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_coleman_plot_of_a_roll_pitch_rotor():
    params = tang_dowell_1986(fuselage="roll_pitch", N=4, P_z=1.3)
    W = np.linspace(0.5, 3.2, 55)
    m = linear_modes(params, W)
    modes = {"modes": " ".join(mode_names(params)), "units": "Hz"}
    data = SweepData(axes={"Omega": W}, axis_units={"Omega": "Hz"}, fields={
        "linear/growth_rate": np.asarray(linear_stability(params, W).growth_rate),
        "linear/frequency": np.asarray(m.frequency), "linear/damping_ratio": 100 * np.asarray(m.damping_ratio),
        "linear/uncoupled_frequency": np.asarray(m.uncoupled_frequency)},
        field_attrs={"linear/frequency": modes, "linear/damping_ratio": {**modes, "units": "%"}})
    _check_coleman_figure(coleman(data), data, "Hz", 1, ("body pitch", "differential lag (reactionless)"))
    # A model given in SI units is drawn in rad/s unless the plot says otherwise.
    physical = SweepData(axes=data.axes, axis_units=data.axis_units, fields=data.fields, field_attrs=data.field_attrs,
                         attrs={"model_input": "physical"})
    assert "[rad/s]" in coleman(physical).axes[0].get_xlabel()
    assert "[Hz]" in coleman(physical, units="Hz").axes[0].get_xlabel()
    with pytest.raises(ValueError, match="units"):
        coleman(data, units="rpm")
    with pytest.raises(ValueError, match="draws along Omega"):
        coleman(data, x="n_b")


def test_coleman_plot_needs_and_options_are_checked():
    base = ("model: {preset: tang_dowell_1986}\n"
            "grid: {Omega: {start: 0.5, stop: 3, num: 5}, n_b: [0.01, 0.03], n_x: [0.02, 0.03]}\n"
            "analyses: {linear: {}}\noutput: out.h5\n")
    spec = parse_spec(base + "plots: [{kind: coleman, select: {n_x: 0.02}, units: rad/s}]")
    assert spec.plots == (("coleman", {"select": {"n_x": 0.02}, "units": "rad/s"}),)
    cases = [
        ("plots: [coleman]", "plots[0]", "one panel per value of one axis besides Omega"),
        ("plots: [growth_rate, {kind: coleman, select: {Omega: 1.0, n_x: 0.02}}]", "plots[1].select", "Omega"),
        ("plots: [{kind: coleman, select: {n_x: 0.02}, units: rpm}]", "plots[0].units", "rpm"),
        ("plots: [{kind: growth_rate, units: Hz}]", "plots[0].units", "only a coleman plot"),
        ("plots: [{kind: coleman, x: n_b, select: {n_x: 0.02}}]", "plots[0].x", "draws along Omega"),
    ]
    for plots, where, message in cases:
        with pytest.raises(ConfigError) as err:
            parse_spec(base + plots)
        assert err.value.path == where and message in str(err.value), str(err.value)
    with pytest.raises(ConfigError) as err:
        parse_spec(base.replace("linear", "hb") + "plots: [{kind: coleman, select: {n_x: 0.02}}]")
    assert err.value.path == "plots[0]" and "needs analyses.linear" in str(err.value)


def test_modes_are_asked_for_or_follow_a_coleman_plot(tmp_path):
    base = ("model: {preset: tang_dowell_1986}\n"
            "grid: {Omega: {start: 0.5, stop: 3, num: 5}}\n"
            "output: out.h5\n")
    assert parse_spec(base + "analyses: {linear: {}}").analyses["linear"] == {}
    assert parse_spec(base + "analyses: {linear: {modes: true}}").analyses["linear"] == {"modes": True}
    assert parse_spec(base + "analyses: {linear: {}}\nplots: [coleman]").analyses["linear"] == {"modes": True}
    for text, where, message in (
            ("analyses: {linear: {modes: false}}\nplots: [coleman]", "plots[0]", "modes"),
            ("analyses: {linear: {modes: 1}}", "analyses.linear.modes", "true or false"),
            ("analyses: {linear: {mode: true}}", "analyses.linear.mode", "modes")):
        with pytest.raises(ConfigError) as err:
            parse_spec(base + text)
        assert err.value.path == where and message in str(err.value), str(err.value)
    # Without modes the sweep writes the growth rate alone, and a coleman plot of it says what to do.
    spec = sweep_spec(model=tang_dowell_1986(), grid={"Omega": [1.0, 2.0]}, analyses={"linear": {}})
    path = str(tmp_path / "growth.h5")
    run_sweep(spec, output=path)
    stored = read_sweep(path)
    assert "linear/growth_rate" in stored.fields and "linear/frequency" not in stored.fields
    with pytest.raises(ValueError, match="analyses.linear.modes: true"):
        coleman(load_sweep_data(path))
