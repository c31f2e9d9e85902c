"""Monte Carlo scatter of model parameters: the ``samples`` section of a sweep file.

A sweep's ``samples`` section draws parameters from distributions; every sample is combined with
the grid axes (typically Omega), and the file gets per-sample results and their summaries:

    samples:
      n: 10000
      seed: 1
      confidence: 0.95          # optional, of the intervals on probabilities
      distributions:
        P_x: {normal: {mean: 1.03, std: 0.05}}
        sigma: {uniform: [0.3, 0.5], per_blade: true}
        "n_b[0]": {lognormal: {mean: 0.03, std: 0.01}}
        n_x: {normal: {mean: 0.0315, std: 0.02}, lower: 0.01, upper: 0.1}
        m_hx: {loguniform: [0.1, 1.0]}

This module parses and checks the section (``samples_section``, one-line ``ConfigError`` naming
the YAML path), draws the samples (``draw_samples``) and summarises results over them
(``binomial_interval``, ``sample_quantiles``). It knows nothing of the model beyond the names it
is given: which parameters exist, which are per blade, which must stay >= 0 or > 0.

Every draw is an inverse CDF of uniforms, and every target (``"P_x"``, ``"n_b[0]"``) has its own
random stream, ``np.random.default_rng([seed, zlib.crc32(target)])``. Hence the same section gives
bit-identical draws on any run and machine, adding, removing or reordering a distribution leaves
the other targets' draws as they were, and the first m of n samples are the samples of a run
with n = m (chunks and resumed runs agree; ``draw_samples(start=, stop=)`` draws a slice alone).
"""

from __future__ import annotations

import math
import re
import warnings
import zlib
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
from scipy import special, stats

from ..config_checks import ConfigError, check_keys, choice, is_number, mapping, number, positive_int, show, suggest

SAMPLES_KEYS = ("n", "seed", "distributions", "confidence")
DISTRIBUTIONS = ("normal", "lognormal", "uniform", "loguniform")
#: Most samples a sweep may draw (each is a whole grid of analyses).
MAX_SAMPLE_COUNT = 10**7
#: Largest seed: it is stored as a signed 64-bit integer in the file's attributes.
MAX_SEED = 2**63 - 1
#: Truncation bounds that keep less probability than this leave nothing to draw from.
MIN_MASS = 1e-12
#: Confidence of the intervals on probabilities when the section does not give one.
DEFAULT_CONFIDENCE = 0.95

_ENTRY_KEYS = DISTRIBUTIONS + ("lower", "upper", "per_blade")
_MOMENT_KEYS = ("mean", "std")
_RANGE_KEYS = ("low", "high")
_TARGET = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)(?:\[([0-9]+)\])?$")


@dataclass(frozen=True)
class Distribution:
    """One target of the ``samples`` section: what is drawn, from what, within which bounds.

    ``settings`` holds the kind's numbers as given: ``{"mean", "std"}`` for normal and lognormal
    (of the variable itself, not of its logarithm), ``{"low", "high"}`` for uniform and
    loguniform. ``lower`` / ``upper`` are the truncation bounds applied to a normal or lognormal
    (None: none on that side); ``auto_lower`` says the lower bound 0 came from the parameter's
    validity (it must stay >= 0 or > 0) rather than from the section.
    """

    target: str
    parameter: str
    blade: int | None
    per_blade: bool
    kind: str
    settings: dict = field(hash=False)
    lower: float | None
    upper: float | None
    auto_lower: bool

    def draw_shape(self, n: int, N: int) -> tuple[int, ...]:
        """Shape of ``n`` samples of this target on a rotor of ``N`` blades."""
        return (n, N) if self.per_blade else (n,)

    def lognormal_log_moments(self) -> tuple[float, float]:
        """(mu, s): mean and standard deviation of log X for a lognormal X of the given mean and std:
        s**2 = log(1 + (std / mean)**2), mu = log(mean) - s**2 / 2."""
        mean, std = self.settings["mean"], self.settings["std"]
        s2 = math.log1p((std / mean) ** 2)
        return math.log(mean) - 0.5 * s2, math.sqrt(s2)

    def standard_bounds(self) -> tuple[float, float]:
        """The truncation bounds of a normal or lognormal in standard deviations of the normal (of
        log X for a lognormal) from its mean: (a, b), -inf / inf where there is no bound."""
        loc, scale = self._loc_scale()
        lower, upper = self.lower, self.upper
        if self.kind == "lognormal":
            lower = math.log(lower) if lower is not None and lower > 0 else None
            upper = math.log(upper) if upper is not None else None
        a = -math.inf if lower is None else (lower - loc) / scale
        b = math.inf if upper is None else (upper - loc) / scale
        return a, b

    def mass_inside(self) -> float:
        """Probability of the untruncated distribution within [lower, upper] (1 for the uniform kinds)."""
        if self.kind in ("uniform", "loguniform"):
            return 1.0
        return _normal_mass(*self.standard_bounds())

    def _loc_scale(self) -> tuple[float, float]:
        if self.kind == "normal":
            return self.settings["mean"], self.settings["std"]
        return self.lognormal_log_moments()


@dataclass(frozen=True)
class SamplesSpec:
    """The checked ``samples`` section: ``n`` samples drawn with ``seed``; ``confidence`` of the
    intervals on probabilities; the distributions in the order given."""

    n: int
    seed: int
    confidence: float
    distributions: tuple[Distribution, ...]

    @property
    def targets(self) -> tuple[str, ...]:
        return tuple(d.target for d in self.distributions)

    @property
    def parameters(self) -> tuple[str, ...]:
        """The parameters that are drawn, each once, in the order first given."""
        return tuple(dict.fromkeys(d.parameter for d in self.distributions))

    def __getitem__(self, target: str) -> Distribution:
        for dist in self.distributions:
            if dist.target == target:
                return dist
        raise KeyError(target)


# ---------------------------------------------------------------------------------------------
# Parsing


def samples_section(raw, *, N: int, parameters: Sequence[str], blade_parameters: Sequence[str],
                    nonnegative: Sequence[str], positive: Sequence[str], path: str = "samples") -> SamplesSpec:
    """The ``samples`` section of a sweep file, checked: ``ConfigError`` naming the YAML path and the
    value on the first thing wrong, before anything is drawn.

    ``N`` is the number of blades; ``parameters`` the names a distribution may target;
    ``blade_parameters`` those that are per blade (they may be drawn ``per_blade`` or as
    ``name[k]``); ``nonnegative`` / ``positive`` those that must stay >= 0 / > 0 (a normal on one
    of them is truncated at 0, a range or bound below 0 is an error). ``seed`` defaults to 0 and
    ``confidence`` to 0.95.
    """
    if isinstance(N, bool) or not isinstance(N, (int, np.integer)) or N < 1:
        raise ValueError(f"N: must be a positive integer number of blades, got {N!r}")
    section = mapping(raw, path)
    if not section:
        raise ConfigError(path, "is empty: give n, seed and distributions")
    check_keys(section, SAMPLES_KEYS, path)
    if "n" not in section:
        raise ConfigError(f"{path}.n", "missing: give the number of samples")
    n = positive_int(section["n"], f"{path}.n", most=MAX_SAMPLE_COUNT, what="samples")
    seed = _seed(section.get("seed", 0), f"{path}.seed")
    confidence = DEFAULT_CONFIDENCE
    if "confidence" in section:
        confidence = number(section["confidence"], f"{path}.confidence")
        if not 0.0 < confidence < 1.0:
            raise ConfigError(f"{path}.confidence", f"must be strictly between 0 and 1 (0.95 for 95 %), "
                              f"got {show(section['confidence'])}")
    where = f"{path}.distributions"
    if "distributions" not in section:
        raise ConfigError(where, "missing: give at least one parameter to draw")
    entries = mapping(section["distributions"], where)
    if not entries:
        raise ConfigError(where, "is empty: give at least one parameter to draw")
    names = _Names(int(N), tuple(parameters), tuple(blade_parameters), tuple(nonnegative), tuple(positive))
    drawn: dict[str, list[Distribution]] = {}
    distributions = []
    for target, entry in entries.items():
        dist = _distribution(target, entry, f"{where}.{target}", names)
        for other in drawn.get(dist.parameter, []):
            if other.blade is None or dist.blade is None or other.blade == dist.blade:
                how = ("per blade" if other.per_blade else
                       "for every blade" if other.blade is None else f"for blade {other.blade}")
                raise ConfigError(f"{where}.{target}", f"{dist.parameter} is drawn {how} already "
                                  f"({where}.{other.target}): give one whole-rotor or per_blade entry, or "
                                  f"entries {dist.parameter}[k] for distinct blades")
        drawn.setdefault(dist.parameter, []).append(dist)
        distributions.append(dist)
    return SamplesSpec(n=n, seed=seed, confidence=confidence, distributions=tuple(distributions))


@dataclass(frozen=True)
class _Names:
    N: int
    parameters: tuple[str, ...]
    blade_parameters: tuple[str, ...]
    nonnegative: tuple[str, ...]
    positive: tuple[str, ...]


def _seed(value, path: str) -> int:
    seed = value
    if isinstance(value, float) and math.isfinite(value) and value.is_integer():
        seed = int(value)
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_SEED:
        raise ConfigError(path, f"must be an integer from 0 to 2**63 - 1, got {show(value)}")
    return seed


def _target(target, path: str, names: _Names) -> tuple[str, int | None]:
    if not isinstance(target, str):
        raise ConfigError(path, f"a target is a parameter name such as 'sigma' or 'sigma[0]', got {show(target)}")
    match = _TARGET.match(target)
    if match is None:
        raise ConfigError(path, "a target is a parameter name ('P_x') or one blade's coefficient ('n_b[0]', "
                          f"blades counted from 0){suggest(target, names.parameters)}")
    parameter, blade = match.group(1), match.group(2)
    if parameter not in names.parameters:
        raise ConfigError(path, f"unknown parameter{suggest(parameter, names.parameters)}; one of "
                          f"{', '.join(names.parameters)}")
    if blade is None:
        return parameter, None
    if parameter not in names.blade_parameters:
        raise ConfigError(path, f"{parameter} is one value for the rotor, not per blade; draw it as {parameter!r}")
    k = int(blade)
    if blade != str(k) or not 0 <= k < names.N:
        raise ConfigError(path, f"blade index must be 0 to {names.N - 1} (N = {names.N}, counted from 0), got {blade}")
    return parameter, k


def _distribution(target, entry, path: str, names: _Names) -> Distribution:
    parameter, blade = _target(target, path, names)
    if not isinstance(entry, dict):
        raise ConfigError(path, f"must be a mapping with one distribution, e.g. {{normal: {{mean: 1.0, std: 0.1}}}}, "
                          f"got {show(entry)}")
    check_keys(entry, _ENTRY_KEYS, path)
    kinds = [key for key in entry if key in DISTRIBUTIONS]
    if not kinds:
        raise ConfigError(path, f"missing the distribution: give one of {', '.join(DISTRIBUTIONS)}")
    if len(kinds) > 1:
        raise ConfigError(f"{path}.{kinds[1]}", f"a second distribution besides {kinds[0]}: give one")
    kind = choice(kinds[0], DISTRIBUTIONS, path)
    kind_path = f"{path}.{kind}"
    per_blade = entry.get("per_blade", False)
    if not isinstance(per_blade, bool):
        raise ConfigError(f"{path}.per_blade", f"must be true or false, got {show(per_blade)}")
    if per_blade and blade is not None:
        raise ConfigError(f"{path}.per_blade", f"{target} is one blade's coefficient already; per_blade draws "
                          f"{parameter} for every blade")
    if per_blade and parameter not in names.blade_parameters:
        raise ConfigError(f"{path}.per_blade", f"{parameter} is one value for the rotor, not per blade; per_blade "
                          f"is for {', '.join(names.blade_parameters)}")
    if kind in ("normal", "lognormal"):
        settings = _moments(entry[kind], kind_path)
        if kind == "lognormal" and settings["mean"] <= 0:
            raise ConfigError(f"{kind_path}.mean", f"a lognormal variable is > 0: its mean must be > 0, "
                              f"got {settings['mean']!r}")
    else:
        settings = _range(entry[kind], kind_path, kind)
        for key in ("lower", "upper"):
            if key in entry:
                raise ConfigError(f"{path}.{key}", f"truncates a normal or lognormal; for {kind}, give the range "
                                  f"{kind}: [low, high] instead")
    lower = number(entry["lower"], f"{path}.lower") if "lower" in entry else None
    upper = number(entry["upper"], f"{path}.upper") if "upper" in entry else None
    if lower is not None and upper is not None and lower >= upper:
        raise ConfigError(f"{path}.upper", f"must be above lower ({lower!r}), got {upper!r}")
    if kind == "lognormal" and lower is not None and lower < 0:
        raise ConfigError(f"{path}.lower", f"a lognormal variable is > 0 already: lower must be >= 0, got {lower!r}")
    auto_lower = False
    valid = _validity(parameter, names)
    if valid is not None:
        if kind in ("uniform", "loguniform") and settings["low"] < 0:
            key = f"{kind_path}.low" if isinstance(entry[kind], dict) else f"{kind_path}[0]"
            raise ConfigError(key, f"{parameter} must be {valid}, so the range must start at >= 0, "
                              f"got {settings['low']!r}")
        if lower is not None and lower < 0:
            raise ConfigError(f"{path}.lower", f"{parameter} must be {valid}, so lower must be >= 0, got {lower!r}")
        if kind == "normal" and lower is None:
            lower, auto_lower = 0.0, True
    dist = Distribution(target=target, parameter=parameter, blade=blade, per_blade=per_blade, kind=kind,
                        settings=settings, lower=lower, upper=upper, auto_lower=auto_lower)
    mass = dist.mass_inside()
    if not mass >= MIN_MASS:
        where = (f"{path}.lower" if lower is not None and not auto_lower else
                 f"{path}.upper" if upper is not None else path)
        auto = f" (lower 0: {parameter} must be {valid})" if auto_lower else ""
        raise ConfigError(where, f"the bounds [{_shown_bound(lower, '-inf')}, {_shown_bound(upper, 'inf')}]{auto} "
                          f"keep a probability of {mass:.3g} of {kind} {_shown_settings(settings)}, below "
                          f"{MIN_MASS:g}: nothing left to draw from")
    return dist


def _validity(parameter: str, names: _Names) -> str | None:
    if parameter in names.positive:
        return "> 0"
    if parameter in names.nonnegative:
        return ">= 0"
    return None


def _moments(raw, path: str) -> dict:
    if not isinstance(raw, dict):
        raise ConfigError(path, f"must be a mapping {{mean: ..., std: ...}}, got {show(raw)}")
    check_keys(raw, _MOMENT_KEYS, path)
    for key in _MOMENT_KEYS:
        if key not in raw:
            raise ConfigError(f"{path}.{key}", "missing (give mean and std)")
    mean = number(raw["mean"], f"{path}.mean")
    std = number(raw["std"], f"{path}.std", positive=True)
    return {"mean": mean, "std": std}


def _range(raw, path: str, kind: str) -> dict:
    if isinstance(raw, (list, tuple)):
        if len(raw) != 2:
            raise ConfigError(path, f"must be a range [low, high], got {show(raw)}")
        low, high = number(raw[0], f"{path}[0]"), number(raw[1], f"{path}[1]")
        low_path, high_path = f"{path}[0]", f"{path}[1]"
    elif isinstance(raw, dict):
        check_keys(raw, _RANGE_KEYS, path)
        for key in _RANGE_KEYS:
            if key not in raw:
                raise ConfigError(f"{path}.{key}", "missing (give low and high)")
        low, high = number(raw["low"], f"{path}.low"), number(raw["high"], f"{path}.high")
        low_path, high_path = f"{path}.low", f"{path}.high"
    else:
        raise ConfigError(path, f"must be a range [low, high] or {{low: ..., high: ...}}, got {show(raw)}")
    if kind == "loguniform" and low <= 0:
        raise ConfigError(low_path, f"a loguniform range must be > 0, got {low!r}")
    if not low < high:
        raise ConfigError(high_path, f"must be above low ({low!r}), got {high!r}")
    return {"low": low, "high": high}


def _shown_bound(value, none: str) -> str:
    return none if value is None else repr(value)


def _shown_settings(settings: dict) -> str:
    return "{" + ", ".join(f"{k}: {v!r}" for k, v in settings.items()) + "}"


# ---------------------------------------------------------------------------------------------
# Drawing


def stable_hash(target: str) -> int:
    """The stream number of a target: CRC-32 of its name, the same on every run and platform
    (Python's ``hash`` of a string changes from run to run)."""
    return zlib.crc32(target.encode("utf-8"))


def total_draws(spec: SamplesSpec, N: int) -> int:
    """How many numbers ``draw_samples`` makes in all: n per target, n * N per per-blade target."""
    return sum(math.prod(d.draw_shape(spec.n, N)) for d in spec.distributions)


def draw_samples(spec: SamplesSpec, N: int, *, start: int = 0, stop: int | None = None) -> dict[str, np.ndarray]:
    """The samples ``start`` to ``stop`` (default all ``spec.n``) of every target: target -> float64
    array of shape (stop - start,), or (stop - start, N) for a per-blade target.

    Each target's uniforms come from ``default_rng([seed, stable_hash(target)])``; a slice skips the
    uniforms before ``start`` (``PCG64.advance``), so it equals the same slice of the full draw,
    bit for bit. Uniforms lie in (0, 1) (an exact 0, probability 2**-53, is moved half a step up) so
    that no inverse CDF is infinite.
    """
    stop = spec.n if stop is None else stop
    if not 0 <= start <= stop <= spec.n:
        raise ValueError(f"start, stop: need 0 <= start <= stop <= n = {spec.n}, got {start}, {stop}")
    draws = {}
    for dist in spec.distributions:
        width = N if dist.per_blade else 1
        # default_rng([seed, h]) is Generator(PCG64(SeedSequence([seed, h]))); built by hand to advance it.
        bits = np.random.PCG64(np.random.SeedSequence([spec.seed, stable_hash(dist.target)]))
        bits.advance(start * width)  # Generator.random takes one 64-bit output per float64 uniform
        u = np.random.Generator(bits).random(dist.draw_shape(stop - start, N))
        u[u == 0.0] = 2.0**-54
        draws[dist.target] = inverse_cdf(dist, u)
    return draws


def inverse_cdf(dist: Distribution, u) -> np.ndarray:
    """The distribution's (truncated) inverse CDF at uniforms ``u`` in (0, 1); values clipped into
    [lower, upper] (the arithmetic may round one unit in the last place outside)."""
    u = np.asarray(u, dtype=float)
    s = dist.settings
    if dist.kind == "uniform":
        return np.clip(s["low"] + u * (s["high"] - s["low"]), s["low"], s["high"])
    if dist.kind == "loguniform":
        log_low, log_high = math.log(s["low"]), math.log(s["high"])
        return np.clip(np.exp(log_low + u * (log_high - log_low)), s["low"], s["high"])
    loc, scale = dist._loc_scale()
    x = loc + scale * truncated_standard_normal_ppf(u, *dist.standard_bounds())
    if dist.kind == "lognormal":
        x = np.exp(x)
    lower = -np.inf if dist.lower is None else dist.lower
    upper = np.inf if dist.upper is None else dist.upper
    return np.clip(x, lower, upper)


def truncated_standard_normal_ppf(u, a: float, b: float) -> np.ndarray:
    """Inverse CDF of the standard normal truncated to [a, b] (either may be infinite) at ``u``.

    The lower bound's CDF plus u times the mass inside, through Phi^-1, is the draw. When the
    interval lies above 0 the same is done on the mirror image (with the survival function):
    there the CDF is close to 1 and would lose the digits that the tail's small probabilities
    carry. Exact, not rejection: the k-th uniform always gives the k-th draw.
    """
    u = np.asarray(u, dtype=float)
    if a > 0:
        q_a, q_b = special.ndtr(-a), special.ndtr(-b)
        # (1 - u) is exact for u >= 1/2, so the far end of the tail keeps its digits.
        return -special.ndtri((1.0 - u) * q_a + u * q_b)
    p_a, p_b = special.ndtr(a), special.ndtr(b)
    return special.ndtri(p_a + u * (p_b - p_a))


def _normal_mass(a: float, b: float) -> float:
    if a > 0:
        return float(special.ndtr(-a) - special.ndtr(-b))
    return float(special.ndtr(b) - special.ndtr(a))


def describe(spec: SamplesSpec) -> dict:
    """A JSON-able description of the section for the file's attributes: n, seed, confidence, and per
    target its parameter, blade, per_blade, kind, settings, the bounds applied (None: none),
    whether the lower bound is the automatic one, and ``mass_inside``, the probability of the
    untruncated distribution within the bounds (1 when nothing is cut off); a lognormal's log
    moments (``log_mean``, ``log_std``) as well."""
    targets = {}
    for dist in spec.distributions:
        entry = {"parameter": dist.parameter, "blade": dist.blade, "per_blade": dist.per_blade, "kind": dist.kind,
                 "settings": dict(dist.settings), "lower": dist.lower, "upper": dist.upper,
                 "auto_lower": dist.auto_lower, "mass_inside": dist.mass_inside()}
        if dist.kind == "lognormal":
            entry["log_mean"], entry["log_std"] = dist.lognormal_log_moments()
        targets[dist.target] = entry
    return {"n": spec.n, "seed": spec.seed, "confidence": spec.confidence,
            "streams": "numpy PCG64 default_rng([seed, zlib.crc32(target)]), inverse CDF of uniforms",
            "distributions": targets}


# ---------------------------------------------------------------------------------------------
# Summaries


def binomial_interval(k, n, confidence: float = DEFAULT_CONFIDENCE) -> tuple[np.ndarray, np.ndarray]:
    """The exact (Clopper-Pearson) interval of a probability p from k successes in n trials: the
    ``confidence`` two-sided interval [lower, upper] with P(X >= k | lower) = P(X <= k | upper) =
    (1 - confidence) / 2, from the beta quantiles. Elementwise over arrays of k and n (broadcast);
    lower = 0 at k = 0, upper = 1 at k = n, and both NaN at n = 0 (no trials: nothing known).
    It covers p at least ``confidence`` of the time for every p and n (it is conservative).
    """
    if not is_number(confidence) or not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence: must be strictly between 0 and 1, got {confidence!r}")
    k, n = np.broadcast_arrays(np.asarray(k), np.asarray(n))
    kf, nf = k.astype(float), n.astype(float)
    if np.any(kf != np.round(kf)) or np.any(nf != np.round(nf)) or np.any(kf < 0) or np.any(kf > nf):
        raise ValueError("k, n: need whole numbers with 0 <= k <= n")
    alpha = 1.0 - confidence
    # The beta parameters are kept >= 1 where the closed form (0 or 1) is taken, so scipy never sees 0.
    lower = np.where(kf > 0, stats.beta.ppf(alpha / 2, np.maximum(kf, 1), nf - kf + 1), 0.0)
    upper = np.where(kf < nf, stats.beta.ppf(1 - alpha / 2, kf + 1, np.maximum(nf - kf, 1)), 1.0)
    none = nf == 0
    return np.where(none, np.nan, lower).astype(float), np.where(none, np.nan, upper).astype(float)


def sample_quantiles(values, levels, axis: int = -1) -> np.ndarray:
    """Quantiles at ``levels`` (in [0, 1]) of ``values`` along ``axis`` (the samples), ignoring NaN
    (a sample whose analysis failed). The quantile axis comes last: values of shape (S, n_Omega)
    with axis=0 and 3 levels give (n_Omega, 3); a scalar level gives no quantile axis. A slice of
    nothing but NaN, or of no samples, gives NaN, without a warning. Linear interpolation between
    order statistics (numpy's default)."""
    values = np.asarray(values, dtype=float)
    levels_array = np.asarray(levels, dtype=float)
    if levels_array.ndim > 1 or np.any(~(levels_array >= 0)) or np.any(levels_array > 1):
        raise ValueError(f"levels: need a level or a list of levels in [0, 1], got {levels!r}")
    moved = np.moveaxis(values, axis, -1)
    if moved.shape[-1] == 0:
        return np.full(moved.shape[:-1] + levels_array.shape, np.nan)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "All-NaN slice encountered", RuntimeWarning)
        q = np.nanquantile(moved, levels_array, axis=-1)
    return np.moveaxis(q, 0, -1) if levels_array.ndim == 1 else q
