"""The plots of a Monte Carlo sweep: probability of instability and amplitude quantiles against
Omega, drawn from the /summary a real (tiny) sweep writes, the default kinds, and the spec's checks."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.collections import PolyCollection  # noqa: E402

from gr_jax.config_checks import ConfigError  # noqa: E402
from gr_jax.plot_kinds import SAMPLE_AXIS  # noqa: E402
from gr_jax.plots import SweepData, default_kinds, probability, quantiles, render  # noqa: E402
from gr_jax.plots.from_file import load_sweep_data  # noqa: E402
from gr_jax.sweep import spec as spec_module  # noqa: E402
from gr_jax.sweep.runner import run_sweep  # noqa: E402
from gr_jax.sweep.samples import binomial_interval  # noqa: E402

OMEGA = [1.0, 1.6, 2.2, 2.8]
N_SAMPLES = 50


@pytest.fixture(scope="module")
def mc(tmp_path_factory):
    """A 4 Omega x 50 sample sweep with linear and hb, written and read back as the plots read it."""
    path = tmp_path_factory.mktemp("mc") / "mc.h5"
    spec = spec_module.parse_spec(f"title: Monte Carlo test\nmodel: {{preset: tang_dowell_1986}}\n"
                                  f"grid: {{Omega: {OMEGA}}}\n" + _samples_yaml()
                                  + f"limits: {{lag_deg: 10}}\nanalyses: {{linear: {{}}, hb: {{}}}}\noutput: {path}\n")
    run_sweep(spec, output=str(path), overwrite=True)
    return load_sweep_data(str(path))


def _samples_yaml() -> str:
    return (f"samples:\n  n: {N_SAMPLES}\n  seed: 3\n  distributions:\n    sigma: {{uniform: [0.2, 0.5]}}\n")


def test_reads_the_summaries(mc):
    s = mc.attrs["samples"]
    assert s["n"] == N_SAMPLES and s["dims"] == ("Omega",) and s["confidence"] == pytest.approx(0.95)
    assert set(s["summary"]) == {"linear", "hb"}
    assert s["draws"]["sigma"].shape == (N_SAMPLES,)
    assert s["limits"] == {"lag_deg": 10.0}
    # The summary is what the per-sample results say (counted here, independently of the writer).
    stable = np.asarray(mc.fields["linear/stable"])
    np.testing.assert_allclose(s["summary"]["linear"]["p_unstable"], np.mean(stable == 0, axis=-1))


def test_defaults_are_the_sample_kinds(mc):
    assert SAMPLE_AXIS == spec_module.SAMPLE_AXIS
    assert mc.dims[-1] == SAMPLE_AXIS
    assert default_kinds(mc) == ["probability", "quantiles"]


def test_probability_draws_p_unstable_and_its_band(mc, tmp_path):
    s = mc.attrs["samples"]["summary"]
    fig = probability(mc)
    ax = fig.axes[0]
    line = next(ln for ln in ax.get_lines() if ln.get_label() == "linear/p_unstable")
    np.testing.assert_array_equal(line.get_xdata(), OMEGA)
    np.testing.assert_allclose(line.get_ydata(), s["linear"]["p_unstable"])
    # The band is the Clopper-Pearson interval: its vertices span [lower, upper] at each speed.
    band = next(c for c in ax.collections if isinstance(c, PolyCollection))
    ys = band.get_paths()[0].vertices[:, 1]
    lower, upper = binomial_interval(np.round(s["linear"]["p_unstable"] * N_SAMPLES).astype(int),
                                     np.full(4, N_SAMPLES), 0.95)
    assert ys.min() == pytest.approx(np.min(lower)) and ys.max() == pytest.approx(np.max(upper))
    assert ax.get_ylim() == pytest.approx((-0.03, 1.03)) and ax.get_ylabel() == "probability"
    hb = fig.axes[1]
    labels = {ln.get_label() for ln in hb.get_lines()}
    assert {"hb/p_limit_cycle", "hb/p_exceeds"} <= labels
    assert f"{N_SAMPLES} samples" in fig._suptitle.get_text() and "95" in fig._suptitle.get_text()
    written = render(mc, ["probability", "quantiles"], tmp_path, formats=("png",))
    assert [p.name for p in written] == ["sweep_probability.png", "sweep_quantiles.png"]
    assert all(p.stat().st_size > 10_000 for p in written)


def test_quantiles_draw_median_and_bands(mc):
    s = mc.attrs["samples"]["summary"]["hb"]
    fig = quantiles(mc)
    ax = fig.axes[0]                       # lag [deg]
    median = next(ln for ln in ax.get_lines() if ln.get_label() == "median")
    np.testing.assert_allclose(median.get_ydata(), s["lag_deg_quantiles"][:, 2])
    assert "[deg]" in ax.get_ylabel() and "[rad]" in fig.axes[1].get_ylabel()
    bands = [c for c in ax.collections if isinstance(c, PolyCollection)]
    assert [b.get_label() for b in bands] == ["0.05-0.95", "0.25-0.75"]
    limit = [ln for ln in ax.get_lines() if ln.get_label().startswith("limits.lag_deg")]
    assert limit and limit[0].get_ydata()[0] == 10.0


def _synthetic(q_lag: np.ndarray, curves: bool = False) -> SweepData:
    """A Monte Carlo SweepData with only its summaries (Omega x sample grid, 4 speeds)."""
    omega = np.array(OMEGA)
    axes = {"Omega": omega}
    dims = ("Omega",)
    if curves:
        axes["m_hx"] = np.array([0.0, 0.5])
        dims = ("Omega", "m_hx")
    axes[SAMPLE_AXIS] = np.arange(3.0)
    shape = q_lag.shape[:-1]
    p = np.linspace(0.0, 1.0, int(np.prod(shape))).reshape(shape)
    summary = {"linear": {"p_unstable": p, "p_unstable_lower": 0.8 * p, "p_unstable_upper": np.minimum(1.0, 1.2 * p),
                          "n_valid": np.full(shape, 3)},
               "hb": {"lag_deg_quantiles": q_lag, "theta_x0_quantiles": q_lag / 10.0, "n_valid": np.full(shape, 3)}}
    samples = {"n": 3, "seed": 0, "confidence": 0.9, "draws": {"sigma": np.array([0.3, 0.4, 0.5])},
               "summary": summary, "units": {}, "descriptions": {}, "dims": dims,
               "quantile": np.array([0.05, 0.25, 0.5, 0.75, 0.95]), "limits": {}}
    return SweepData(axes=axes, axis_units={"Omega": "Hz", "m_hx": "1/rad"}, attrs={"samples": samples})


def test_unbounded_quantiles_are_clipped_and_marked():
    q = np.tile(np.array([1.0, 2.0, 3.0, 4.0, 5.0]), (4, 1))
    q[2, 3:] = np.inf                      # at 2.2 Hz the top quarter of the samples has no bounded motion
    fig = quantiles(_synthetic(q))
    ax = fig.axes[0]
    top = ax.get_ylim()[1]
    assert np.isfinite(top) and top > 5.0
    outer = [c for c in ax.collections if c.get_label() == "0.05-0.95"][0]
    ys = outer.get_paths()[0].vertices[:, 1]
    assert np.all(np.isfinite(ys)) and ys.max() == pytest.approx(top)      # clipped at the top
    strips = [p for p in ax.patches if p.get_label() == "unbounded"]
    assert len(strips) == 1
    x0, x1 = strips[0].get_x(), strips[0].get_x() + strips[0].get_width()
    assert x0 == pytest.approx(0.5 * (1.6 + 2.2)) and x1 == pytest.approx(0.5 * (2.2 + 2.8))
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert any(t.startswith("unbounded (linearly unstable, no cycle)") for t in labels)
    median = next(ln for ln in ax.get_lines() if ln.get_label() == "median")
    np.testing.assert_allclose(median.get_ydata(), [3.0, 3.0, 3.0, 3.0])


def test_second_axis_gives_curves_and_columns():
    q = np.tile(np.array([1.0, 2.0, 3.0, 4.0, 5.0]), (4, 2, 1))
    q[:, 1] *= 2.0
    data = _synthetic(q, curves=True)
    fig = probability(data)
    lines = [ln for ln in fig.axes[0].get_lines() if ln.get_label() == "linear/p_unstable"]
    assert len(lines) == 2 and lines[0].get_color() != lines[1].get_color()
    np.testing.assert_allclose(lines[1].get_ydata(), data.attrs["samples"]["summary"]["linear"]["p_unstable"][:, 1])
    fig = quantiles(data)
    assert len([a for a in fig.axes if a.get_visible()]) == 4           # 2 amplitudes x 2 values of m_hx
    fig = quantiles(data, select={"m_hx": 0.5})
    median = next(ln for ln in fig.axes[0].get_lines() if ln.get_label() == "median")
    np.testing.assert_allclose(median.get_ydata(), 6.0)
    with pytest.raises(ValueError, match="select names 'nu0'"):
        probability(data, select={"nu0": 1.0})


def test_a_sweep_without_samples_has_no_such_plot():
    data = SweepData(axes={"Omega": np.array(OMEGA)}, fields={"linear/growth_rate": np.zeros(4)})
    assert "probability" not in default_kinds(data)
    with pytest.raises(ValueError, match="probability plot: needs the /summary of a Monte Carlo sweep"):
        probability(data)


def _yaml(plots: str, samples: bool = True, analyses: str = "linear: {}\n  hb: {}") -> str:
    return ("model: {preset: tang_dowell_1986}\ngrid:\n  Omega: [1.0, 2.0]\n  m_hx: [0.0, 0.2, 0.4, 0.6, 0.8]\n"
            + (_samples_yaml() if samples else "") + f"analyses:\n  {analyses}\noutput: x.h5\nplots: {plots}\n")


def test_spec_checks_the_sample_plots():
    with pytest.raises(ConfigError, match=r"plots\[1\].*needs a samples section"):
        spec_module.parse_spec(_yaml("[growth_rate, probability]", samples=False))
    with pytest.raises(ConfigError, match=r"plots\[0\].*quantiles plot needs analyses.hb or analyses.ode"):
        spec_module.parse_spec(_yaml("[quantiles]", analyses="linear: {}"))
    with pytest.raises(ConfigError, match=r"plots\[0\].*at most 4.*fix it with select"):
        spec_module.parse_spec(_yaml("[quantiles]"))
    with pytest.raises(ConfigError, match=r"plots\[0\]\.x.*another grid axis than sample"):
        spec_module.parse_spec(_yaml("[{kind: probability, x: sample}]"))
    spec = spec_module.parse_spec(_yaml("[probability, {kind: quantiles, select: {m_hx: 0.4}}]"))
    assert spec.plots == ("probability", ("quantiles", {"select": {"m_hx": 0.4}}))
