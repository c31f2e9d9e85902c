"""Monte Carlo sweeps and rotors with dissimilar blades, through the sweep front end.

- The probability of linear instability from the samples equals the distribution's mass beyond
  the stability boundary (found by bisection of the multiblade growth rate, independently of the
  sweep), within the exact binomial interval.
- A killed Monte Carlo run resumes to the file of an uninterrupted one.
- A grid axis on one blade's damper: Floquet analysis chosen and recorded, harmonic balance
  reported not applicable where the blades differ, the regime from the others.
- Bad samples / per-blade input is an error naming the key, before any work.
"""

from __future__ import annotations

import h5py
import jax
import numpy as np
import pytest
from scipy import stats

from gr_jax.analyses.linear import linear_stability
from gr_jax.parameters import tang_dowell_1986
from gr_jax.sweep import ConfigError, parse_spec
from gr_jax.sweep.compute import compute_sweep
from gr_jax.sweep.runner import run_sweep

from test_local_workers import assert_same_file

VISCOUS = "{preset: tang_dowell_1986, blade_damper: viscous, params: {n_b: 0.3, n_x: 0.2}}"
SPEEDS = (1.6, 2.0, 2.2)
N_SAMPLES = 4000
CONFIDENCE = 0.999


def _boundary_n_x(Omega: float) -> float:
    """The gear damping n_x* below which the viscous rotor is linearly unstable at Omega: bisection
    of the multiblade growth rate (decreasing in n_x across the bracket, checked) to 1e-13."""
    base = tang_dowell_1986(blade_damper="viscous", n_b=0.3, n_x=0.2)
    rate = jax.jit(lambda n_x: linear_stability(base.replace(n_x=n_x), Omega).growth_rate)
    lo, hi = 1e-4, 0.5
    assert float(rate(lo)) > 0 > float(rate(hi))
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if float(rate(mid)) > 0 else (lo, mid)
    return 0.5 * (lo + hi)


@pytest.fixture(scope="module")
def scatter():
    boundaries = np.array([_boundary_n_x(w) for w in SPEEDS])
    mean, std = 0.12, 0.04  # n_x* is 0.156, 0.125 and 0.089 Hz at SPEEDS
    text = f"""
model: {VISCOUS}
grid: {{Omega: {list(SPEEDS)}}}
samples:
  n: {N_SAMPLES}
  seed: 7
  confidence: {CONFIDENCE}
  distributions:
    n_x: {{normal: {{mean: {mean}, std: {std}}}}}
analyses: {{linear: {{}}}}
output: scatter.h5
"""
    spec = parse_spec(text)
    return spec, compute_sweep(spec), boundaries, (mean, std)


def test_probability_of_instability_is_the_mass_beyond_the_boundary(scatter):
    spec, result, boundaries, (mean, std) = scatter
    # n_x must stay >= 0: the normal is truncated at 0 (exactly, by its inverse CDF).
    truncated = stats.truncnorm((0.0 - mean) / std, np.inf, loc=mean, scale=std)
    expected = truncated.cdf(boundaries)  # unstable where the drawn n_x is below n_x*
    assert np.all((expected > 0.05) & (expected < 0.95))  # the check has power: p is not 0 or 1
    p = result.fields["summary/linear/p_unstable"]
    lower, upper = result.fields["summary/linear/p_unstable_lower"], result.fields["summary/linear/p_unstable_upper"]
    # The exact interval covers the true p with probability >= 99.9 % for any seed.
    assert np.all((lower <= expected) & (expected <= upper)), (p, expected)
    # and the sample fraction is the count of the per-sample results
    stable = result.fields["linear/stable"]
    np.testing.assert_array_equal(p, np.mean(stable == 0, axis=-1))
    np.testing.assert_array_equal(result.fields["summary/linear/n_valid"], N_SAMPLES)
    # each sample's verdict is the boundary's: drawn n_x below n_x* <=> unstable
    drawn = result.fields["samples/n_x"]
    np.testing.assert_array_equal(stable == 0, drawn[None, :] < boundaries[:, None])


def test_killed_monte_carlo_run_resumes_to_the_same_file(tmp_path, monkeypatch):
    from gr_jax.storage import SweepFile

    text = f"""
model: {{preset: tang_dowell_1986}}
grid: {{Omega: [1.5, 1.8, 2.1]}}
samples:
  n: 40
  seed: 3
  distributions:
    P_x: {{normal: {{mean: 1.03, std: 0.05}}}}
    sigma: {{uniform: [0.3, 0.5]}}
limits: {{lag_deg: 10}}
analyses: {{linear: {{}}, hb: {{}}}}
run: {{chunk_size: 32}}
output: whole.h5
"""
    spec = parse_spec(text)
    whole = str(tmp_path / "whole.h5")
    run_sweep(spec, output=whole, progress=None)
    killed = str(tmp_path / "killed.h5")
    original = SweepFile.write_chunk
    written = []

    def crash_after_two(self, index, values):
        if len(written) == 2:
            raise KeyboardInterrupt("killed")
        written.append(index)
        return original(self, index, values)

    monkeypatch.setattr(SweepFile, "write_chunk", crash_after_two)
    with pytest.raises(KeyboardInterrupt):
        run_sweep(spec, output=killed, progress=None)
    monkeypatch.setattr(SweepFile, "write_chunk", original)
    with h5py.File(killed, "r") as f:
        assert f["progress/chunk_done"][()].sum() == 2 and "summary" not in f
    run_sweep(spec, output=killed, progress=None)
    assert_same_file(whole, killed)
    with h5py.File(killed, "r") as f:
        assert f["samples/P_x"].shape == (40,) and f["summary/hb/lag_deg_quantiles"].shape == (3, 5)
        assert f["samples"].attrs["seed"] == 3


DEGRADED = f"""
model: {VISCOUS}
grid:
  Omega: [1.2, 1.8]
  "n_b[0]": [0.3, 0.0]
analyses: {{linear: {{}}, hb: {{}}, ode: {{t_end: 120.0, window: 30.0, theta_x0: 0.01}}}}
output: degraded.h5
"""


def test_a_failed_damper_is_found_by_floquet_and_time_integration():
    spec = parse_spec(DEGRADED)
    assert spec.linear_method == "floquet" and "n_b[0]" in spec.floquet_reason
    result = compute_sweep(spec)
    f = result.fields
    assert result.group_attrs["linear"]["method"] == "floquet"
    assert "not applicable" in result.group_attrs["hb"]["not_applicable"]
    stable = f["linear/stable"]  # (Omega, n_b[0])
    # nominal dampers: stable at both speeds; blade 0's damper failed: unstable at 1.8 Hz only
    np.testing.assert_array_equal(stable, [[1, 1], [1, 0]])
    # the time integration shows the same: from a 0.01 rad roll the failed-damper rotor grows until
    # the gear's hydraulic damper (m_hx) bounds it on a limit cycle; the others decay to rest
    from gr_jax.results import INTEGRATION

    status, roll = f["ode/status"], f["ode/theta_x_amp"]
    assert status[1, 1] in (INTEGRATION.settled, INTEGRATION.growing) and roll[1, 1] > 0.05
    assert {status[0, 0], status[1, 0]} <= {INTEGRATION.decaying, INTEGRATION.settled}
    assert roll[0, 0] < 1e-4 and roll[1, 0] < 1e-4
    # harmonic balance ran where the blades are equal and is marked not applicable elsewhere
    from gr_jax.sweep.kernel import HB_APPLIES, HB_NOT_APPLICABLE

    np.testing.assert_array_equal(f["hb/status"], [[HB_APPLIES, HB_NOT_APPLICABLE]] * 2)
    assert np.all(f["hb/n_branches"][:, 1] == -1) and np.all(np.isnan(f["hb/theta_x0"][:, 1]))
    assert np.all(f["hb/n_branches"][:, 0] >= 0)
    from gr_jax.sweep.regimes import LIMIT_CYCLE, STABLE

    assert f["map/regime"][1, 1] == LIMIT_CYCLE and f["map/regime"][0, 1] == STABLE


@pytest.mark.parametrize("grid, analyses, path, words", [
    ('{Omega: [1.8], "n_b[3]": [0.1]}', "{linear: {}}", 'grid.n_b[3]', "no blade 3"),
    ('{Omega: [1.8], "P_x[0]": [1.0]}', "{linear: {}}", 'grid.P_x[0]', "not a blade coefficient"),
    ('{Omega: [1.8], n_b: [0.2], "n_b[0]": [0.1]}', "{linear: {}}", 'grid.n_b[0]', "give one"),
    ('{Omega: [1.8], "sigma[0]": [0.1]}', "{linear: {}}", 'grid.sigma[0]', "does not use sigma"),
    ('{Omega: [1.8], "n_b[0]": [0.1]}', "{linear: {modes: true}}", "analyses.linear.modes", "identical blades"),
    ('{Omega: [1.8], "n_b[0]": [0.1, 0.2]}', "{hb: {}, branches: {}}", "analyses.branches",
     "identical blades"),
])
def test_per_blade_axis_errors_name_the_key(grid, analyses, path, words):
    with pytest.raises(ConfigError) as err:
        parse_spec(f"model: {VISCOUS}\ngrid: {grid}\nanalyses: {analyses}\noutput: x.h5\n")
    assert err.value.path == path and words in str(err.value)


@pytest.mark.parametrize("samples, path, words", [
    ("{n: 10, distributions: {n_x: {normal: {mean: 0.1, std: -0.1}}}}", "samples.distributions.n_x.normal.std", ""),
    ("{n: 10, distributions: {n_x: {uniform: [0.3, 0.1]}}}", "samples.distributions.n_x.uniform", ""),
    ("{n: 10, distributions: {n_x: {gaussian: {mean: 0.1, std: 0.1}}}}", "samples.distributions.n_x", "gaussian"),
    ("{n: 10, distributions: {Omega: {uniform: [1, 2]}}}", "samples.distributions.Omega", ""),
    ("{n: 10, distributions: {eps1: {uniform: [0.5, 1.5]}}}", "samples.distributions.eps1", "eps1*eps2"),
    ("{n: 10, distributions: {n_b: {uniform: [0.1, 0.5]}}}", "samples.distributions.n_b", "grid.n_b"),
])
def test_bad_samples_name_the_key(samples, path, words):
    with pytest.raises(ConfigError) as err:
        parse_spec(f"model: {VISCOUS}\ngrid: {{Omega: [1.8], n_b: [0.2, 0.3]}}\nsamples: {samples}\n"
                   "analyses: {linear: {}}\noutput: x.h5\n")
    assert err.value.path.startswith(path) and words in str(err.value), str(err.value)


def test_samples_refuse_the_searches_over_the_grid():
    with pytest.raises(ConfigError) as err:
        parse_spec(f"model: {VISCOUS}\ngrid: {{Omega: [1.8, 2.0]}}\nsamples: {{n: 5, distributions: "
                   "{n_x: {uniform: [0.1, 0.2]}}}\nreduce: Omega\nanalyses: {linear: {}}\noutput: x.h5\n")
    assert err.value.path == "samples" and "reduce" in str(err.value)


def test_a_two_bladed_rotor_gets_floquet_and_no_multiblade_modes():
    spec = parse_spec("model: {preset: tang_dowell_1986, N: 2}\ngrid: {Omega: [1.5]}\nanalyses: {linear: {}}\n"
                      "output: x.h5\n")
    assert spec.linear_method == "floquet" and "N=2" in spec.floquet_reason and not spec.dissimilar_blades
    with pytest.raises(ConfigError) as err:
        parse_spec("model: {preset: tang_dowell_1986, N: 2}\ngrid: {Omega: [1.5]}\n"
                   "analyses: {linear: {modes: true}}\noutput: x.h5\n")
    assert err.value.path == "analyses.linear.modes" and "N=2" in str(err.value)
