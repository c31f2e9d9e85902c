"""The smallest value of a parameter that keeps a rotor linearly stable over a range of speeds.

F(p) is the worst multiblade growth rate [Hz] over the rotor speeds [min(speeds), max(speeds)]
of the rotor with parameter ``name`` = p (``worst_case.worst_growth_rate``: a scan of the speeds,
the Coleman critical speeds, golden-section refinement of the maxima). The rotor is stable over
the range where F(p) <= 0. The stable set {p in [lower, upper]: F(p) <= 0} need not be an
interval ending at ``upper``: with too little fuselage damping no blade damping suffices (the set
is empty), and beyond some blade damping the lag damper couples the blades to the body so firmly
that the fuselage mode destabilises again (the set ends before ``upper``). So the search is:

1. a scan of F at ``num`` values of p in [lower, upper] (log spacing by default when lower > 0);
2. golden-section refinement of the ``candidates`` lowest local minima of the scan that are
   still > 0, each in the bracket between its neighbours, in case a stable window narrower than
   the scan's spacing lies there;
3. bisection, to ``rtol`` relative, of the lower edge of the FIRST stable interval of the scan
   and the refined minima (the required value), and of that interval's upper edge (where more of
   the parameter destabilises again; NaN when it is stable up to ``upper``);
4. the number of stable intervals seen (more than one: the lower edge is not unique; the first
   one is reported).

What can be missed: a stable window narrower than the scan's spacing that is not at one of the
refined minima (the refinement covers the lowest ``candidates`` of them), and an unstable gap
narrower than the spacing inside a stable run of the scan (the upper edge is then the first one
the scan sees). Near p = 0 on a linear scan from lower = 0 the tolerance is relative to the first
scan step instead. The growth rates are those of ``analyses.linear`` [Hz] (amplitude ~
exp(2 pi g t)), the speeds in Hz, p in the units of the parameter (``gr_jax.units``).

With ``limits`` ({lag_deg, roll, pitch}: the largest acceptable physical lag amplitude xi0 / kappa
[deg], roll amplitude theta_x0 [rad], pitch amplitude theta_z0 [rad]) the rotor must also keep
every harmonic-balance limit cycle inside them: F(p) becomes max(g(p), CYCLE_SCALE * (r(p) - 1))
with r(p) = max_k A_k(p) / limit_k and A_k the largest amplitude of quantity k over every branch
``limit_cycles`` finds at each SCAN speed (not refined between them). F <= 0 again means
acceptable, so the scan, the golden sections and the bisections are those above.
"""

from __future__ import annotations

import math
from functools import partial
from collections.abc import Mapping
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..analyses.harmonic_balance import HBOptions, limit_cycles
from ..batching import map_batch
from ..parameters import PARAMETER_NAMES, RotorParams, first_blade, require_cyclic_rotor
from ..results import REQUIRED
from .worst_case import CANDIDATES as SPEED_CANDIDATES
from .worst_case import _worst, default_candidates, golden_steps, scan_speeds

#: Values of the scan of [lower, upper] by default.
NUM = 33
#: Default relative tolerance [1] of the required value and the upper edge (bisection).
RTOL = 1e-6
#: Local minima of the scan (> 0) refined by default for a narrow stable window.
CANDIDATES = 2
#: Golden-section steps of a minimum's refinement: they shrink its bracket (two scan intervals)
#: to 0.618^16 ~ 5e-4 of its width, where F near a smooth minimum is within ~1e-7 of the bracket's
#: variation of its minimum.
GOLDEN_STEPS = 16
#: Default relative width [1] of the speed bracket of each worst case. The search uses only the
#: sign of the worst growth rate; near a smooth maximum over the speed a location error of
#: delta (relative) changes the maximum by O(delta^2) of its curvature, ~1e-8 relative here, far
#: below the bisection's tolerance on the parameter (worst_case.RTOL = 1e-6 costs a third more).
SPEED_RTOL = 1e-4
_INV_PHI = (math.sqrt(5.0) - 1.0) / 2.0
#: The cycle term of the criterion with ``limits`` [Hz per unit relative excess of a limit]: only
#: its sign and continuity matter to the bisection; 1 Hz puts a 1 % excess at 0.01 Hz, the size of
#: the growth rates near an edge, so the golden section of a minimum weighs both terms alike.
CYCLE_SCALE = 1.0
#: The limits a limit cycle can be held to (``limits``), with their units.
LIMITS = {"lag_deg": "deg", "roll": "rad", "pitch": "rad"}


class RequiredValue(NamedTuple):
    """The smallest stabilising value of a parameter in [lower, upper] (``required_value``).

    Attributes:
        value: the required value (units of the parameter): the lower edge of the first stable
            interval, to ``rtol`` relative; ``lower`` when already stable there; NaN when no value
            in the range suffices or the search failed.
        critical_Omega: the rotor speed [Hz] of the worst growth rate at ``value``: where the growth
            rate touches zero (at ``lower`` when stable already there: the least stable speed).
        growth_rate: the worst growth rate [Hz] over the speeds at ``value`` (<= 0, ~0 at an edge).
        status: ``results.REQUIRED`` code: found, none (no value in the range suffices),
            stable_at_lower, failed (NaN growth rates).
        upper_edge: the largest value of the first stable interval (units of the parameter), where
            more of the parameter destabilises again; NaN when the interval reaches ``upper``.
        stable_intervals: the number of stable intervals of [lower, upper] seen (scan and refined
            minima); > 1: more than one lower edge, the first is reported.
        limit_ratio: with ``limits``, the largest ratio [1] of a harmonic-balance cycle amplitude
            to its limit over the scan speeds at ``value`` (<= 1; 0: no cycle); NaN without.
    With ``limits`` the search is for the value that is also within them, and critical_Omega is
    the speed where the criterion binds: the worst growth rate's or the largest cycle's.
    For a batch every field has the batch shape in front.
    """

    value: jax.Array
    critical_Omega: jax.Array
    growth_rate: jax.Array
    status: jax.Array
    upper_edge: jax.Array
    stable_intervals: jax.Array
    limit_ratio: jax.Array


def parameter_scan(lower: float, upper: float, num: int, spacing: str | None) -> tuple[np.ndarray, bool]:
    """The scan's values of the parameter (``num`` of them from lower to upper) and whether they
    are log-spaced (the default when lower > 0)."""
    if not (np.isfinite(lower) and np.isfinite(upper)) or not lower < upper:
        raise ValueError(f"lower, upper: need finite lower < upper, got {lower!r}, {upper!r}")
    if isinstance(num, bool) or not isinstance(num, (int, np.integer)) or num < 2:
        raise ValueError(f"num: the scan needs an integer >= 2 values, got {num!r}")
    if spacing is None:
        spacing = "log" if lower > 0 else "linear"
    if spacing not in ("log", "linear"):
        raise ValueError(f"spacing: must be 'log' or 'linear', got {spacing!r}")
    if spacing == "log":
        if lower <= 0:
            raise ValueError(f"lower: a log-spaced scan needs lower > 0, got {lower!r}")
        return np.geomspace(lower, upper, int(num)), True
    return np.linspace(lower, upper, int(num)), False


def bisection_steps(values: np.ndarray, rtol: float) -> int:
    """Halvings that shrink any bracket of one scan interval to ``rtol`` times the value (relative
    to the interval's upper end where its lower end is 0)."""
    lo, hi = values[:-1], values[1:]
    scale = np.where(lo > 0, lo, hi)
    return max(1, math.ceil(math.log2(float(np.max((hi - lo) / (rtol * scale))))))


def _minima(x_scan, g_scan, candidates: int):
    """The ``candidates`` lowest interior local minima of the scan that are > 0: their indices,
    whether each is one (a scan with fewer has padding), and their brackets (the neighbours)."""
    num = x_scan.shape[0]
    g_safe = jnp.where(jnp.isnan(g_scan), jnp.inf, g_scan)
    left = jnp.concatenate([jnp.array([jnp.inf]), g_safe[:-1]])
    right = jnp.concatenate([g_safe[1:], jnp.array([jnp.inf])])
    interior = (jnp.arange(num) > 0) & (jnp.arange(num) < num - 1)
    minimum = interior & (g_safe <= left) & (g_safe <= right) & (g_safe > 0) & jnp.isfinite(g_safe)
    _, index = jax.lax.top_k(jnp.where(minimum, -g_safe, -jnp.inf), candidates)
    return index, minimum[index], x_scan[jnp.maximum(index - 1, 0)], x_scan[jnp.minimum(index + 1, num - 1)]


def _unstable(g):
    return ~(g <= 0.0)  # a NaN counts as unstable (and fails the search)


def _merged(x_scan, g_scan, index, refined, x_min, g_min):
    """The scan values and the refined minima in order of the parameter, with their stability: the
    first stable run, its edges' brackets and the number of stable runs."""
    # A minimum not refined stands at its scan value: same place, same stability, no new edge.
    x_min = jnp.where(refined, x_min, x_scan[index])
    g_min = jnp.where(refined, g_min, g_scan[index])
    x_all = jnp.concatenate([x_scan, x_min])
    g_all = jnp.concatenate([g_scan, g_min])
    order = jnp.argsort(x_all)
    x_all, g_all = x_all[order], g_all[order]
    stable = ~_unstable(g_all)
    n = x_all.shape[0]
    intervals = stable[0].astype(jnp.int32) + jnp.sum(stable[1:] & ~stable[:-1])
    any_stable = jnp.any(stable)
    first = jnp.argmax(stable)  # the first stable value
    after = stable | (jnp.arange(n) <= first)
    has_upper = any_stable & ~jnp.all(after)
    beyond = jnp.argmin(after)  # the first unstable value after the first stable run
    low_edge = any_stable & (first > 0)
    # (stable end, unstable end) of the lower and the upper edge; an edge that is not there gets a
    # zero-width bracket, which the bisection leaves alone.
    s = jnp.stack([x_all[first], jnp.where(has_upper, x_all[jnp.maximum(beyond - 1, 0)], x_all[first])])
    t = jnp.stack([jnp.where(low_edge, x_all[jnp.maximum(first - 1, 0)], x_all[first]),
                   jnp.where(has_upper, x_all[beyond], x_all[first])])
    return s, t, intervals, any_stable, low_edge, has_upper


def limit_ratio(params: RotorParams, speeds: jax.Array, limits: tuple, hb: tuple):
    """The largest ratio [1] of a harmonic-balance limit-cycle amplitude to its limit over the
    speeds [Hz] (0: no cycle), and the speed [Hz] where it is reached. limits: (name, limit)
    pairs of ``LIMITS``; hb: (option, value) pairs of ``HBOptions``. One rotor (no batch axes)."""
    cycles = limit_cycles(params, speeds, options=HBOptions(**dict(hb)))
    found = cycles.branches.converged
    amplitudes = {"roll": cycles.branches.theta_x0, "pitch": cycles.branches.theta_z0,
                  "lag_deg": jnp.rad2deg(cycles.branches.xi0 / first_blade(params.kappa))}  # physical lag xi0 / kappa
    # The padded (NaN) branches are replaced before any arithmetic: no cycle counts as 0.
    ratio = jnp.max(jnp.stack([jnp.max(jnp.where(found, amplitudes[k], 0.0), axis=-1) / limit for k, limit in limits]),
                    axis=0)
    at = jnp.argmax(ratio)
    return ratio[at], speeds[at]


@partial(jax.jit, static_argnums=(1, 4, 5, 6, 7, 8, 9, 10))
def _required(params: RotorParams, name: str, values: jax.Array, speeds: jax.Array, log: bool,
              speed_steps: int, speed_candidates: int, candidates: int, steps: int, limits: tuple = (),
              hb: tuple = ()) -> RequiredValue:
    # One loop whose every step evaluates the worst growth rate at ``width`` values of the
    # parameter, so that the costly worst case (eigenvalues at every speed, golden sections) is
    # compiled once: the scan, then the golden sections of the minima, the bisections, the end.
    x_scan = jnp.log(values) if log else values
    to_value = jnp.exp if log else (lambda x: x)
    num = x_scan.shape[0]
    k = min(candidates, num)
    width = max(2, k)
    n_scan = -(-num // width)
    x_pad = jnp.concatenate([x_scan, jnp.full((n_scan * width - num,), x_scan[-1])])
    # Phase ends: scan | golden starts (c, then d) | golden steps | bisections | the required value.
    ends = np.cumsum([n_scan, 2, GOLDEN_STEPS, steps, 1])

    def worst(x):
        """The criterion F [Hz] (<= 0: acceptable), the speed [Hz] where it binds, the worst growth
        rate [Hz] and the limit ratio [1] (NaN without limits) at the value exp(x) (or x)."""
        rotor = params.replace(**{name: to_value(x)})
        w = _worst(rotor, speeds, speed_steps, speed_candidates)
        if not limits:
            return w.growth_rate, w.Omega, w.growth_rate, jnp.full_like(w.growth_rate, jnp.nan)
        ratio, at = limit_ratio(rotor, speeds, limits, hb)
        cycle = CYCLE_SCALE * (ratio - 1.0)
        binds = cycle > w.growth_rate
        # A NaN growth rate stays NaN (the search fails) whatever the cycles.
        criterion = jnp.where(binds & ~jnp.isnan(w.growth_rate), cycle, w.growth_rate)
        return criterion, jnp.where(binds, at, w.Omega), w.growth_rate, ratio

    def pad(x):
        return jnp.concatenate([x, jnp.full((width - x.shape[0],), x[0])]) if x.shape[0] < width else x

    def minima(state):
        return _minima(x_scan, state["g_scan"][:num], k)

    def golden_point(state):
        a, b, c, d, fc, fd = (state[n] for n in ("a", "b", "c", "d", "fc", "fd"))
        keep_left = ~(fc > fd)  # the minimum lies in [a, d]
        a2, b2 = jnp.where(keep_left, a, c), jnp.where(keep_left, d, b)
        return keep_left, a2, b2, jnp.where(keep_left, b2 - _INV_PHI * (b2 - a2), a2 + _INV_PHI * (b2 - a2))

    def minima_found(state):
        index, refined, _, _ = minima(state)
        pick_c = ~(state["fc"] > state["fd"])
        return (index, refined, jnp.where(pick_c, state["c"], state["d"]),
                jnp.where(pick_c, state["fc"], state["fd"]))

    def brackets(t, state):
        """The bisection's brackets: from the scan and the minima at its first step, then the state's."""
        s0, t0, *_ = _merged(x_scan, state["g_scan"][:num], *minima_found(state))
        first = t == ends[2]
        return jnp.where(first, s0, state["s"]), jnp.where(first, t0, state["t"])

    def points(branch, t, state):
        def scan(_):
            return jax.lax.dynamic_slice(x_pad, ((t * width),), (width,))

        def golden_start(_):
            _, _, a, b = minima(state)
            c, d = b - _INV_PHI * (b - a), a + _INV_PHI * (b - a)
            return pad(jnp.where(t == ends[0], c, d))

        def golden(_):
            return pad(golden_point(state)[3])

        def bisect(_):
            s, u = brackets(t, state)
            return pad(0.5 * (s + u))

        def final(_):
            return pad(state["s"])

        return jax.lax.switch(branch, [scan, golden_start, golden, bisect, final], None)

    def update(branch, t, state, x, g, omega, rate, ratio):
        def scan(_):
            return {**state, "g_scan": jax.lax.dynamic_update_slice(state["g_scan"], g, (t * width,))}

        def golden_start(_):
            _, _, a, b = minima(state)
            is_c = t == ends[0]
            return {**state, "a": a, "b": b,
                    "c": jnp.where(is_c, x[:k], state["c"]), "fc": jnp.where(is_c, g[:k], state["fc"]),
                    "d": jnp.where(is_c, state["d"], x[:k]), "fd": jnp.where(is_c, state["fd"], g[:k])}

        def golden(_):
            keep_left, a2, b2, new = golden_point(state)
            f_new = g[:k]
            return {**state, "a": a2, "b": b2,
                    "c": jnp.where(keep_left, new, state["d"]), "d": jnp.where(keep_left, state["c"], new),
                    "fc": jnp.where(keep_left, f_new, state["fd"]), "fd": jnp.where(keep_left, state["fc"], f_new)}

        def bisect(_):
            s, u = brackets(t, state)
            ok = ~_unstable(g[:2])
            mid = x[:2]
            return {**state, "s": jnp.where(ok, mid, s), "t": jnp.where(ok, u, mid)}

        def final(_):
            return {**state, "g_req": rate[0], "omega_req": omega[0], "ratio_req": ratio[0]}

        return jax.lax.switch(branch, [scan, golden_start, golden, bisect, final], None)

    def body(t, state):
        branch = jnp.searchsorted(jnp.asarray(ends), t, side="right")
        x = points(branch, t, state)
        g, omega, rate, ratio = jax.vmap(worst)(x)
        return update(branch, t, state, x, g, omega, rate, ratio)

    zeros_k = jnp.zeros((k,))
    state = {"g_scan": jnp.zeros((n_scan * width,)), "a": zeros_k, "b": zeros_k, "c": zeros_k, "d": zeros_k,
             "fc": zeros_k, "fd": zeros_k, "s": jnp.zeros((2,)), "t": jnp.zeros((2,)),
             "g_req": jnp.asarray(0.0), "omega_req": jnp.asarray(0.0), "ratio_req": jnp.asarray(0.0)}
    state = jax.lax.fori_loop(0, int(ends[-1]), body, state)

    g_scan = state["g_scan"][:num]
    _, _, intervals, any_stable, low_edge, has_upper = _merged(x_scan, g_scan, *minima_found(state))
    s, g_req = state["s"], state["g_req"]
    failed = jnp.any(jnp.isnan(g_scan)) | (any_stable & jnp.isnan(g_req))
    status = jnp.where(failed, REQUIRED.failed,
                       jnp.where(~any_stable, REQUIRED.none,
                                 jnp.where(low_edge, REQUIRED.found, REQUIRED.stable_at_lower)))
    good = ~failed & any_stable
    nan = jnp.asarray(jnp.nan)
    return RequiredValue(
        value=jnp.where(good, jnp.where(low_edge, to_value(s[0]), values[0]), nan),
        critical_Omega=jnp.where(good, state["omega_req"], nan),
        growth_rate=jnp.where(good, g_req, nan),
        status=status.astype(jnp.int32),
        upper_edge=jnp.where(good & has_upper, to_value(s[1]), nan),
        stable_intervals=jnp.where(failed, 0, intervals).astype(jnp.int32),
        limit_ratio=jnp.where(good, state["ratio_req"], nan),
    )


def required_value(params: RotorParams, name: str, lower: float, upper: float, speeds, *, num: int = NUM,
                   spacing: str | None = None, rtol: float = RTOL, candidates: int = CANDIDATES,
                   speed_rtol: float = SPEED_RTOL, speed_candidates: int | None = SPEED_CANDIDATES,
                   limits: Mapping[str, float] | None = None, hb_options: Mapping | None = None) -> RequiredValue:
    """The smallest value of parameter ``name`` in [lower, upper] for which the rotor is linearly
    stable at every rotor speed of [min(speeds), max(speeds)] [Hz] (module docstring).

    name: a parameter that moves the linear growth rate (n_b, n_x, ...). lower, upper: the range,
    in the parameter's units. speeds: the speed scan of the worst case (concrete, >= 2 distinct
    positive values). num, spacing: the scan of [lower, upper] ('log' by default when lower > 0,
    else 'linear'). rtol: relative tolerance of the edges (bisection). candidates: positive local
    minima of the scan refined for a narrow stable window. speed_rtol, speed_candidates: those of
    ``worst_growth_rate``. limits: {lag_deg [deg], roll [rad], pitch [rad]} that every harmonic-
    balance limit cycle at every scan speed must also be within (module docstring); hb_options:
    keyword options of ``HBOptions`` for those cycles. Batches (``gr_jax.batching``): params with leading batch dimensions;
    pure and jit/vmap-able in params. Raises ValueError for bad arguments or N < 3.
    """
    require_cyclic_rotor(params, "the multiblade analysis")
    if name not in PARAMETER_NAMES:
        raise ValueError(f"name: not a model parameter, got {name!r}")
    values, log = parameter_scan(float(lower), float(upper), num, spacing)
    if not 0 < rtol < 1:
        raise ValueError(f"rtol: must be in (0, 1), got {rtol!r}")
    if not 0 < speed_rtol < 1:
        raise ValueError(f"speed_rtol: must be in (0, 1), got {speed_rtol!r}")
    if speed_candidates is None:
        speed_candidates = default_candidates(params)
    for what, count in (("candidates", candidates), ("speed_candidates", speed_candidates)):
        if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 1:
            raise ValueError(f"{what}: must be an integer >= 1, got {count!r}")
    limit_items = ()
    if limits:
        for key, limit in limits.items():
            if key not in LIMITS:
                raise ValueError(f"limits: unknown limit {key!r}; one of {', '.join(LIMITS)}")
            if not (isinstance(limit, (int, float, np.floating)) and np.isfinite(limit) and limit > 0):
                raise ValueError(f"limits.{key}: must be a positive number, got {limit!r}")
        if "pitch" in limits and not params.pitch:
            raise ValueError("limits.pitch: the roll fuselage has no pitch amplitude (it needs roll_pitch)")
        limit_items = tuple((k, float(limits[k])) for k in LIMITS if k in limits)
    hb_items = tuple(sorted((k, tuple(v) if isinstance(v, (list, tuple, np.ndarray)) else v)
                            for k, v in (hb_options or {}).items()))
    HBOptions(**dict(hb_items))  # checks the options (ValueError naming the field)
    s = scan_speeds(speeds)
    steps = bisection_steps(values, rtol)
    speed_steps = golden_steps(s, speed_rtol)
    v, sp = jnp.asarray(values), jnp.asarray(s)
    return map_batch(lambda p: _required(p, name, v, sp, log, speed_steps, int(speed_candidates), int(candidates),
                                         steps, limit_items, hb_items), params)


__all__ = ["CANDIDATES", "CYCLE_SCALE", "LIMITS", "NUM", "RTOL", "RequiredValue", "bisection_steps", "limit_ratio",
           "parameter_scan", "required_value"]
