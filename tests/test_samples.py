"""The Monte Carlo ``samples`` section: checks that name the key, draws that follow their
distributions (against scipy.stats, which the sampler does not use for drawing), reproducible
per-target streams, and the exact binomial interval against textbook values and by coverage."""

from __future__ import annotations

import copy
import math
import warnings

import numpy as np
import pytest
from scipy import stats

from gr_jax.config_checks import ConfigError, read_yaml_mapping
from gr_jax.sweep.samples import (
    MAX_SAMPLE_COUNT,
    binomial_interval,
    describe,
    draw_samples,
    inverse_cdf,
    samples_section,
    sample_quantiles,
    total_draws,
)

N = 4
PARAMETERS = ("P_x", "P_z", "n_x", "m_hx", "eps3", "kappa", "sigma", "n_b", "nu0", "theta_x0")
BLADE_PARAMETERS = ("sigma", "n_b", "nu0", "kappa")
NONNEGATIVE = ("n_x", "m_hx", "eps3", "sigma", "n_b", "nu0")
POSITIVE = ("P_x", "P_z", "kappa")
# Kolmogorov-Smirnov: for n draws of a continuous distribution, P(D_n > c / sqrt(n)) -> the
# Kolmogorov tail, 1e-3 at c = 1.949 (asymptotic, accurate to <1 % at n = 20000). A correct
# sampler fails with probability 1e-3 for a random seed; the seeds here are fixed.
KS_N = 20000
KS_CRITICAL = 1.949 / math.sqrt(KS_N)

EXAMPLE = {
    "n": 10000,
    "seed": 1,
    "confidence": 0.95,
    "distributions": {
        "P_x": {"normal": {"mean": 1.03, "std": 0.05}},
        "sigma": {"uniform": [0.3, 0.5], "per_blade": True},
        "n_b[0]": {"lognormal": {"mean": 0.03, "std": 0.01}},
        "n_x": {"normal": {"mean": 0.0315, "std": 0.02}, "lower": 0.01, "upper": 0.1},
        "m_hx": {"loguniform": [0.1, 1.0]},
    },
}


def parse(raw, **kw):
    names = dict(N=N, parameters=PARAMETERS, blade_parameters=BLADE_PARAMETERS, nonnegative=NONNEGATIVE,
                 positive=POSITIVE)
    names.update(kw)
    return samples_section(raw, **names)


def with_distributions(distributions, n=KS_N, seed=7):
    return {"n": n, "seed": seed, "distributions": distributions}


def test_example_section_parses():
    spec = parse(EXAMPLE)
    assert (spec.n, spec.seed, spec.confidence) == (10000, 1, 0.95)
    assert spec.targets == ("P_x", "sigma", "n_b[0]", "n_x", "m_hx")
    p_x, sigma, n_b0, n_x, _ = spec.distributions
    assert p_x.auto_lower and p_x.lower == 0.0 and p_x.upper is None  # P_x must stay > 0
    assert sigma.per_blade and sigma.blade is None and sigma.lower is None
    assert (n_b0.parameter, n_b0.blade, n_b0.per_blade) == ("n_b", 0, False)
    assert (n_x.lower, n_x.upper, n_x.auto_lower) == (0.01, 0.1, False)
    assert parse({"n": 5, "distributions": {"P_x": {"uniform": {"low": 1, "high": 2}}}}).seed == 0
    info = describe(spec)
    assert info["distributions"]["P_x"]["auto_lower"] is True
    assert info["distributions"]["n_x"]["mass_inside"] == pytest.approx(
        stats.norm.cdf(0.1, 0.0315, 0.02) - stats.norm.cdf(0.01, 0.0315, 0.02), rel=1e-12)
    assert total_draws(spec, N) == 10000 * (4 + N)
    draws = draw_samples(spec, N)
    assert draws["sigma"].shape == (10000, N) and draws["P_x"].shape == (10000,)
    assert all(v.dtype == np.float64 for v in draws.values())
    hash(spec)  # a frozen spec can be a static argument or a dict key


def _mutate(change):
    raw = copy.deepcopy(EXAMPLE)
    change(raw)
    return raw


def _set(path, value):
    def change(raw):
        node = raw
        for key in path[:-1]:
            node = node[key]
        node[path[-1]] = value
    return change


def _drop(path):
    def change(raw):
        node = raw
        for key in path[:-1]:
            node = node[key]
        del node[path[-1]]
    return change


D = "distributions"
BAD = [
    (_set((D, "P_x", "normal", "std"), -0.05), "samples.distributions.P_x.normal.std", "> 0"),
    (_set((D, "P_x", "normal", "std"), 0), "samples.distributions.P_x.normal.std", "> 0"),
    (_drop((D, "P_x", "normal", "std")), "samples.distributions.P_x.normal.std", "missing"),
    (_set((D, "P_x", "normal", "spread"), 1), "samples.distributions.P_x.normal.spread", "unknown key"),
    (_set((D, "P_x", "normal"), 1e-8), "samples.distributions.P_x.normal", "mapping"),
    (_set((D, "P_x"), 1e-8), "samples.distributions.P_x", "mapping"),
    (_set((D,), 1e-8), "samples.distributions", "mapping"),
    (_set((D,), {}), "samples.distributions", "empty"),
    (_drop((D,)), "samples.distributions", "missing"),
    (_set((D, "sigma", "uniform"), [0.5, 0.3]), r"samples.distributions.sigma.uniform\[1\]", "above low"),
    (_set((D, "sigma", "uniform"), [0.3, 0.3]), r"samples.distributions.sigma.uniform\[1\]", "above low"),
    (_set((D, "sigma", "uniform"), {"low": 0.5, "high": 0.3}), "samples.distributions.sigma.uniform.high",
     "above low"),
    (_set((D, "sigma", "uniform"), [0.3]), "samples.distributions.sigma.uniform", r"\[low, high\]"),
    (_set((D, "sigma", "uniform"), [-0.1, 0.3]), r"samples.distributions.sigma.uniform\[0\]", ">= 0"),
    (_set((D, "sigma", "lower"), 0.35), "samples.distributions.sigma.lower", "give the range"),
    (_set((D, "m_hx", "loguniform"), [0.0, 1.0]), r"samples.distributions.m_hx.loguniform\[0\]", "> 0"),
    (_set((D, "n_x", "upper"), 0.01), "samples.distributions.n_x.upper", "above lower"),
    (_set((D, "n_x", "lower"), -0.01), "samples.distributions.n_x.lower", ">= 0"),
    (_set((D, "n_b[0]", "lognormal", "mean"), -0.03), r"samples.distributions.n_b\[0\].lognormal.mean", "> 0"),
    (_set((D, "P_x", "normal", "mean"), "one"), "samples.distributions.P_x.normal.mean", "finite number"),
    (_set((D, "P_x", "normal", "mean"), float("nan")), "samples.distributions.P_x.normal.mean", "finite number"),
    (_set((D, "P_x", "gaussian"), {"mean": 1, "std": 1}), "samples.distributions.P_x.gaussian",
     "unknown key"),
    (_set((D, "P_x", "uniform"), [1, 2]), "samples.distributions.P_x.uniform", "second distribution"),
    (_drop((D, "P_x", "normal")), "samples.distributions.P_x", "missing the distribution"),
    (_set((D, "P_x", "per_blade"), True), "samples.distributions.P_x.per_blade", "not per blade"),
    (_set((D, "sigma", "per_blade"), "yes"), "samples.distributions.sigma.per_blade", "true or false"),
    (_set((D, "Px"), {"normal": {"mean": 1, "std": 0.1}}), "samples.distributions.Px", "did you mean 'P_x'"),
    (_set((D, "P_x[0]"), {"normal": {"mean": 1, "std": 0.1}}), r"samples.distributions.P_x\[0\]", "not per blade"),
    (_set((D, "n_b[4]"), {"normal": {"mean": 1, "std": 0.1}}), r"samples.distributions.n_b\[4\]", "0 to 3"),
    (_set((D, "n_b[01]"), {"normal": {"mean": 1, "std": 0.1}}), r"samples.distributions.n_b\[01\]", "0 to 3"),
    (_set((D, "n_b[-1]"), {"normal": {"mean": 1, "std": 0.1}}), r"samples.distributions.n_b\[-1\]", "target"),
    (_set((D, "sigma[1]"), {"normal": {"mean": 0.4, "std": 0.1}}), r"samples.distributions.sigma\[1\]",
     "per blade already"),
    (_set((D, "n_b"), {"normal": {"mean": 0.03, "std": 0.01}}), "samples.distributions.n_b",
     r"for blade 0 already \(samples.distributions.n_b\[0\]\)"),
    (_set((D, "n_b[0]", "per_blade"), True), r"samples.distributions.n_b\[0\].per_blade", "one blade"),
    (_set((D, 3), {"normal": {"mean": 1, "std": 0.1}}), "samples.distributions.3", "target"),
    (_set(("n",), 0), "samples.n", "positive integer"),
    (_set(("n",), -5), "samples.n", "positive integer"),
    (_set(("n",), 2.5), "samples.n", "positive integer"),
    (_set(("n",), "100"), "samples.n", "positive integer"),
    (_set(("n",), MAX_SAMPLE_COUNT + 1), "samples.n", "at most 10000000 samples"),
    (_drop(("n",)), "samples.n", "missing"),
    (_set(("seed",), -1), "samples.seed", "integer from 0"),
    (_set(("seed",), 1.5), "samples.seed", "integer from 0"),
    (_set(("seed",), True), "samples.seed", "integer from 0"),
    (_set(("seed",), 2**63), "samples.seed", "integer from 0"),
    (_set(("confidence",), 1.0), "samples.confidence", "between 0 and 1"),
    (_set(("confidence",), 0), "samples.confidence", "between 0 and 1"),
    (_set(("confidence",), 95), "samples.confidence", "between 0 and 1"),
    (_set(("samples",), 10), "samples.samples", "unknown key"),
    (_set((D, "n_x", "upper"), 1.0), None, None),  # valid: the control case of the list
]


@pytest.mark.parametrize("change, path, message", BAD)
def test_bad_section_names_the_key(change, path, message):
    raw = _mutate(change)
    if path is None:
        parse(raw)
        return
    with pytest.raises(ConfigError, match=f"^{path}: .*{message}"):
        parse(raw)


@pytest.mark.parametrize("raw, path", [
    (1e-8, "samples"),
    ({}, "samples"),
    ({"n": 10, "distributions": {"P_x": {"normal": {"mean": 1.0, "std": 0.01}, "lower": 5.0}}},
     "samples.distributions.P_x.lower"),
    ({"n": 10, "distributions": {"P_x": {"normal": {"mean": 1.0, "std": 0.01}, "upper": 0.5}}},
     "samples.distributions.P_x.upper"),
    # The automatic bound at 0 leaves nothing: a nonnegative parameter around -1 with std 0.1.
    ({"n": 10, "distributions": {"n_x": {"normal": {"mean": -1.0, "std": 0.1}}}}, "samples.distributions.n_x"),
    ({"n": 10, "distributions": {"n_b[0]": {"lognormal": {"mean": 1.0, "std": 0.01}, "upper": 0.5}}},
     r"samples.distributions.n_b\[0\].upper"),
])
def test_bounds_without_mass_and_empty_sections(raw, path):
    with pytest.raises(ConfigError, match=f"^{path}: "):
        parse(raw)


def test_truncation_keeping_little_but_enough_mass_is_accepted():
    # mean 1, std 0.1, lower 1.6: 6 standard deviations out keeps ~1e-9 > 1e-12 of the mass; drawn
    # by the mirrored formula, so all draws are finite and above the bound.
    spec = parse(with_distributions({"P_x": {"normal": {"mean": 1.0, "std": 0.1}, "lower": 1.6}}, n=1000))
    x = draw_samples(spec, N)["P_x"]
    assert np.all(np.isfinite(x)) and np.all(x >= 1.6) and np.median(x) < 1.62
    # The mirrored inverse CDF agrees with scipy's truncnorm.ppf (log-space tails, another
    # algorithm) to rounding, out in the tail and within a two-sided interval above the mean.
    u = np.array([1e-9, 0.01, 0.3, 0.5, 0.9, 1 - 1e-9])
    np.testing.assert_allclose(inverse_cdf(spec.distributions[0], u),
                               stats.truncnorm.ppf(u, 6.0, np.inf, loc=1.0, scale=0.1), rtol=1e-12)
    both = parse(with_distributions({"P_x": {"normal": {"mean": 1.0, "std": 0.1}, "lower": 1.2, "upper": 1.3}}))
    np.testing.assert_allclose(inverse_cdf(both.distributions[0], u),
                               stats.truncnorm.ppf(u, 2.0, 3.0, loc=1.0, scale=0.1), rtol=1e-12)


def _ks(x, cdf) -> float:
    return stats.kstest(x, cdf).statistic


KS_CASES = {
    "normal": ({"P_z": {"normal": {"mean": 1.0, "std": 0.3}, "upper": 10.0}},
               stats.truncnorm(-1.0 / 0.3, 9.0 / 0.3, loc=1.0, scale=0.3).cdf),
    "normal_unbounded": ({"theta_x0": {"normal": {"mean": -0.2, "std": 0.05}}},
                         stats.norm(-0.2, 0.05).cdf),
    "normal_auto_truncated": ({"n_x": {"normal": {"mean": 0.01, "std": 0.02}}},
                              stats.truncnorm(-0.5, np.inf, loc=0.01, scale=0.02).cdf),
    "normal_truncated_both": ({"n_x": {"normal": {"mean": 0.0315, "std": 0.02}, "lower": 0.01, "upper": 0.1}},
                              stats.truncnorm((0.01 - 0.0315) / 0.02, (0.1 - 0.0315) / 0.02, loc=0.0315,
                                              scale=0.02).cdf),
    "normal_upper_tail": ({"P_x": {"normal": {"mean": 1.0, "std": 0.1}, "lower": 1.25}},
                          stats.truncnorm(2.5, np.inf, loc=1.0, scale=0.1).cdf),
    "lognormal": ({"kappa": {"lognormal": {"mean": 0.03, "std": 0.01}}},
                  stats.lognorm(s=math.sqrt(math.log1p(1 / 9)), scale=0.03 / math.sqrt(1 + 1 / 9)).cdf),
    "uniform": ({"eps3": {"uniform": {"low": 0.3, "high": 0.5}}}, stats.uniform(0.3, 0.2).cdf),
    "loguniform": ({"m_hx": {"loguniform": [0.1, 10.0]}}, stats.loguniform(0.1, 10.0).cdf),
}


@pytest.mark.parametrize("case", KS_CASES)
def test_draws_follow_their_distribution(case):
    distributions, cdf = KS_CASES[case]
    spec = parse(with_distributions(distributions))
    (dist,) = spec.distributions
    x = draw_samples(spec, N)[dist.target]
    assert _ks(x, cdf) < KS_CRITICAL
    lower = -np.inf if dist.lower is None else dist.lower
    upper = np.inf if dist.upper is None else dist.upper
    assert np.all((x >= lower) & (x <= upper))


def test_truncated_lognormal_follows_scipy():
    lower, upper = 0.02, 0.05
    spec = parse(with_distributions({"kappa": {"lognormal": {"mean": 0.03, "std": 0.01},
                                               "lower": lower, "upper": upper}}))
    (dist,) = spec.distributions
    mu, s = dist.lognormal_log_moments()
    log_x = np.log(draw_samples(spec, N)["kappa"])
    reference = stats.truncnorm((math.log(lower) - mu) / s, (math.log(upper) - mu) / s, loc=mu, scale=s)
    assert _ks(log_x, reference.cdf) < KS_CRITICAL
    assert np.all(log_x >= math.log(lower)) and np.all(log_x <= math.log(upper))
    # The inverse CDF itself agrees with scipy's truncnorm.ppf (a different algorithm) to rounding.
    u = np.array([1e-9, 0.01, 0.3, 0.5, 0.9, 1 - 1e-9])
    np.testing.assert_allclose(np.log(inverse_cdf(dist, u)), reference.ppf(u), rtol=1e-12)


def test_lognormal_has_the_requested_mean_and_std():
    mean, std = 0.03, 0.01
    spec = parse(with_distributions({"kappa": {"lognormal": {"mean": mean, "std": std}}}))
    x = draw_samples(spec, N)["kappa"]
    n = x.size
    # Standard errors: of the mean std / sqrt(n); of the sample std, by the delta method,
    # sqrt((mu4 - std**4) / n) / (2 std), with mu4 from the lognormal's kurtosis. 4 of them.
    (dist,) = spec.distributions
    mu, s = dist.lognormal_log_moments()
    excess = float(stats.lognorm(s=s, scale=math.exp(mu)).stats(moments="k"))
    mu4 = (excess + 3.0) * std**4
    assert abs(x.mean() - mean) < 4 * std / math.sqrt(n)
    assert abs(x.std(ddof=1) - std) < 4 * math.sqrt((mu4 - std**4) / n) / (2 * std)


def test_draws_are_reproducible_and_prefixes_agree():
    spec = parse(EXAMPLE)
    first, again = draw_samples(spec, N), draw_samples(parse(copy.deepcopy(EXAMPLE)), N)
    for target in first:
        assert np.array_equal(first[target], again[target])
    fewer = draw_samples(parse(_mutate(_set(("n",), 3000))), N)
    for target in first:
        assert np.array_equal(fewer[target], first[target][:3000])
    chunk = draw_samples(spec, N, start=2500, stop=6100)
    for target in first:
        assert np.array_equal(chunk[target], first[target][2500:6100])
    # Reordering, removing or adding a distribution leaves the other targets' draws as they were.
    def reorder(raw):
        raw[D] = dict(reversed(list(raw[D].items())))
        del raw[D]["m_hx"]
        raw[D]["eps3"] = {"uniform": [0.0, 1.0]}
    other = draw_samples(parse(_mutate(reorder)), N)
    for target in ("P_x", "sigma", "n_b[0]", "n_x"):
        assert np.array_equal(other[target], first[target])
    # A different seed gives different draws.
    assert not np.array_equal(draw_samples(parse(_mutate(_set(("seed",), 2))), N)["P_x"], first["P_x"])
    with pytest.raises(ValueError, match="start, stop"):
        draw_samples(spec, N, start=5, stop=spec.n + 1)


def test_per_blade_draws_are_independent():
    spec = parse(with_distributions({"sigma": {"normal": {"mean": 0.4, "std": 0.05}, "per_blade": True},
                                     "n_b[1]": {"uniform": [0.0, 0.1]}, "n_b[2]": {"uniform": [0.0, 0.1]}}))
    draws = draw_samples(spec, N)
    sigma = draws["sigma"]
    assert sigma.shape == (KS_N, N)
    # The sample correlation of independent columns has standard deviation ~1 / sqrt(n): 4 of them.
    corr = np.corrcoef(np.column_stack([sigma, draws["n_b[1]"], draws["n_b[2]"]]), rowvar=False)
    off_diagonal = corr[~np.eye(corr.shape[0], dtype=bool)]
    assert np.max(np.abs(off_diagonal)) < 4 / math.sqrt(KS_N)
    for blade in range(N):
        assert _ks(sigma[:, blade], stats.truncnorm(-8.0, np.inf, loc=0.4, scale=0.05).cdf) < KS_CRITICAL


# -- the binomial interval ---------------------------------------------------------------------

def test_binomial_interval_textbook_values():
    lower, upper = binomial_interval([0, 10, 5], [10, 10, 10], 0.95)
    # k = 0: P(X = 0 | p) = (1 - p)^n = 0.025 gives the upper end; k = n mirrors it.
    np.testing.assert_allclose(upper[0], 1 - 0.025 ** (1 / 10), rtol=1e-12)
    np.testing.assert_allclose(lower[1], 0.025 ** (1 / 10), rtol=1e-12)
    assert lower[0] == 0.0 and upper[1] == 1.0
    # k = 5 of 10: the tabulated 95 % interval (0.1871, 0.8129), e.g. R's binom.test(5, 10).
    np.testing.assert_allclose([lower[2], upper[2]], [0.1870860, 0.8129140], atol=5e-8)


def test_binomial_interval_solves_the_tail_equations():
    # The defining equations, checked with the binomial CDF (not the beta quantiles used to solve them):
    # P(X >= k | lower) = alpha / 2 and P(X <= k | upper) = alpha / 2.
    k = np.array([[1, 7, 50], [3, 120, 199]])
    n = np.array([[20, 20, 200], [200, 200, 200]])
    lower, upper = binomial_interval(k, n, 0.9)
    assert lower.shape == upper.shape == (2, 3)
    np.testing.assert_allclose(stats.binom.sf(k - 1, n, lower), 0.05, rtol=1e-8)
    np.testing.assert_allclose(stats.binom.cdf(k, n, upper), 0.05, rtol=1e-8)
    lo, hi = binomial_interval(0, [0, 5])  # broadcast k; no trials: nothing known
    assert np.isnan(lo[0]) and np.isnan(hi[0]) and lo[1] == 0.0 and 0 < hi[1] < 1


def test_binomial_interval_refuses_impossible_counts():
    for k, n in ([3, 2], [-1, 5], [1.5, 4]):
        with pytest.raises(ValueError, match="k, n"):
            binomial_interval(k, n)
    with pytest.raises(ValueError, match="confidence"):
        binomial_interval(1, 2, 1.0)


@pytest.mark.parametrize("p", [0.05, 0.3])
def test_binomial_interval_covers(p):
    n, trials, confidence = 200, 2000, 0.95
    k = np.random.default_rng(11).binomial(n, p, size=trials)
    lower, upper = binomial_interval(k, n, confidence)
    covered = np.mean((lower <= p) & (p <= upper))
    # Clopper-Pearson covers at least 95 % for every p; the simulated fraction scatters with the
    # binomial standard deviation sqrt(0.95 * 0.05 / trials): 3 of them below is the margin.
    assert covered >= confidence - 3 * math.sqrt(confidence * (1 - confidence) / trials)


def test_exceedance_probability_of_a_normal_is_inside_its_interval():
    # P(X > c) in closed form for X ~ normal(1, 0.2), c = 1.3: the fraction of draws above c is a
    # binomial count, whose 99.9 % interval must contain it (fails with probability 1e-3 by chance).
    spec = parse(with_distributions({"theta_x0": {"normal": {"mean": 1.0, "std": 0.2}}}))
    x = draw_samples(spec, N)["theta_x0"]
    lower, upper = binomial_interval(np.sum(x > 1.3), x.size, 0.999)
    assert lower <= stats.norm.sf(1.3, 1.0, 0.2) <= upper


# -- quantiles ---------------------------------------------------------------------------------

def test_sample_quantiles_ignore_nan_and_put_levels_last():
    rng = np.random.default_rng(3)
    values = rng.normal(size=(50, 6))  # (samples, Omega)
    values[::7, 2] = np.nan
    values[:, 5] = np.nan
    levels = [0.05, 0.5, 0.95]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        q = sample_quantiles(values, levels, axis=0)
    assert q.shape == (6, 3)
    for j in range(5):
        finite = values[:, j][np.isfinite(values[:, j])]
        np.testing.assert_allclose(q[j], np.quantile(finite, levels), rtol=0, atol=0)
    assert np.all(np.isnan(q[5]))
    assert sample_quantiles(values[:, 0], 0.5).shape == ()
    assert np.all(np.isnan(sample_quantiles(np.empty((3, 0)), levels)))
    with pytest.raises(ValueError, match="levels"):
        sample_quantiles(values, [0.5, 1.5])


def test_section_from_yaml_text():
    # As a sweep file writes it: a blade's target needs no quotes in block style, and 1e-8 is a
    # number (the loader reads YAML 1.2 floats), so a number where a mapping belongs is refused.
    text = """
samples:
  n: 1e4
  seed: 1
  distributions:
    P_x: {normal: {mean: 1.03, std: 0.05}}
    sigma: {uniform: [0.3, 0.5], per_blade: true}
    n_b[0]: {lognormal: {mean: 0.03, std: 0.01}}
    n_x: {normal: {mean: 0.0315, std: 0.02}, lower: 0.01, upper: 0.1}
    m_hx: {loguniform: [0.1, 1.0]}
"""
    spec = parse(read_yaml_mapping(text, "a sweep")["samples"])
    assert spec == parse(EXAMPLE)
    with pytest.raises(ConfigError, match=r"^samples.distributions.P_x.normal: must be a mapping"):
        parse(read_yaml_mapping(text.replace("{mean: 1.03, std: 0.05}", "1e-8"), "a sweep")["samples"])
