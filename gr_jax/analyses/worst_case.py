"""The worst case of the linear growth rate over a range of rotor speeds, refined between the speeds.

The multiblade growth rate g(Omega) (``analyses.linear.growth_rate``) is evaluated at the speeds
of a scan and at the Coleman critical speeds of the range (where an uncoupled regressing lag line
meets a body frequency: ``models.multiblade.coleman_critical_speed``, for P_x and, with pitch,
P_z). Each of the largest ``candidates`` local maxima of the scan is refined by golden-section
search in the bracket between its neighbours until the bracket is at most ``rtol`` times the
speed wide; the worst case is the largest value seen, scan values included, so it is never below
the scan's maximum.

Why the Coleman speeds: an unstable band that is narrower than the scan's spacing is one where
the damping nearly suffices, and as the damping grows towards enough the band shrinks onto the
coalescence of the regressing lag mode with a body mode, i.e. around the crossing of their
uncoupled lines (docs/model.md section 6). A scan that holds the crossing therefore sees the
band's peak however narrow the band, and the refinement finds the peak's value. What can still be
missed: a local maximum away from every scan speed and every crossing, narrower than the spacing
(a second peak of another character inside one scan interval); the bracket search finds the
largest value inside the bracket of a scan maximum, not a second peak beside it.

The growth rate at the many speeds of one rotor is computed with the (speed-independent) mass
matrix inverted once and the eigenvalues alone (``growth_rate_function``), about 4 times cheaper
than ``analyses.linear.growth_rate`` per speed in a sweep's chunks. ``worst_limit_cycle`` does the
same for the harmonic-balance limit cycles: the largest roll, lag (and pitch) amplitude over the
range, refined between the scan speeds by one Newton solve per golden-section step.

Rotor speeds in Hz, growth rates in Hz (amplitude ~ exp(2 pi g t)), as ``analyses.linear``.
The scan speeds are concrete (numpy): they fix the shapes and the number of golden-section steps.
Batches follow ``gr_jax.batching``: a RotorParams with leading batch dimensions.
"""

from __future__ import annotations

import math
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..batching import map_batch
from ..linalg import eigvals
from ..models.multiblade import coleman_critical_speed, coupled_matrices, reactionless_eigenvalues
from ..parameters import RotorParams, linear_system, require_cyclic_rotor

#: Local maxima of the scan refined by default: one per body crossing (P_x, and P_z with pitch)
#: and one more, so 2 for a roll rotor and 3 for a roll-pitch one (``default_candidates``).
CANDIDATES = None
#: Default relative width [1] of the final golden-section bracket of a maximum.
RTOL = 1e-6
_INV_PHI = (math.sqrt(5.0) - 1.0) / 2.0


class WorstGrowthRate(NamedTuple):
    """The largest linear growth rate over a range of rotor speeds.

    Attributes:
        growth_rate: the worst case [Hz] (> 0: unstable somewhere in the range).
        Omega: the rotor speed [Hz] where it occurs (within ``rtol`` relative).
        scan_growth_rate: the largest growth rate at the scan speeds alone [Hz] (the plain grid
            maximum: neither the Coleman speeds nor the refinement).
        scan_Omega: the scan speed [Hz] where that occurs.
    For a batch every field has the batch shape in front.
    """

    growth_rate: jax.Array
    Omega: jax.Array
    scan_growth_rate: jax.Array
    scan_Omega: jax.Array


def scan_speeds(speeds) -> np.ndarray:
    """The scan's speeds [Hz], checked: a 1-D array of at least two distinct positive speeds, in
    increasing order."""
    s = np.unique(np.asarray(speeds, dtype=float).ravel())
    if s.size < 2:
        raise ValueError(f"speeds: a range needs at least two distinct rotor speeds, got {np.asarray(speeds).tolist()!r}")
    if not np.all(np.isfinite(s)) or s[0] <= 0:
        raise ValueError(f"speeds: rotor speeds must be finite and > 0 Hz, got {s.tolist()!r}")
    return s


def golden_steps(speeds: np.ndarray, rtol: float) -> int:
    """Golden-section steps that shrink the widest bracket of two scan intervals to ``rtol``
    times the lowest speed (so to at most rtol times the speed of any maximum)."""
    widest = float(np.max(speeds[2:] - speeds[:-2])) if speeds.size > 2 else float(speeds[-1] - speeds[0])
    return max(1, math.ceil(math.log(rtol * speeds[0] / widest) / math.log(_INV_PHI)))


def _crossings(params: RotorParams):
    """Coleman critical speeds [Hz]: the regressing lag line meets P_x (and P_z with pitch)."""
    speeds = [coleman_critical_speed(params)]
    if params.pitch:
        speeds.append(coleman_critical_speed(params.replace(P_x=params.P_z)))
    return jnp.stack(speeds)


def growth_rate_function(params: RotorParams):
    """g(Omega): the largest real part [Hz] of the multiblade eigenvalues of one rotor at speed
    Omega [Hz], as ``analyses.linear.growth_rate`` but cheaper for many speeds of one rotor: the
    mass matrix does not depend on the speed, so it is inverted once, and only the eigenvalues
    (no eigenvectors) of the coupled block are computed."""
    params = linear_system(params)   # a damper law from test data: its slope at rest
    M, _, _ = coupled_matrices(params, jnp.asarray(1.0))
    n = M.shape[0]
    M_inv = jnp.linalg.inv(M)
    top = jnp.concatenate([jnp.zeros((n, n)), jnp.eye(n)], axis=1)

    def rate(Omega):
        _, C, K = coupled_matrices(params, Omega)
        A = jnp.concatenate([top, jnp.concatenate([-M_inv @ K, -M_inv @ C], axis=1)], axis=0)
        coupled = jnp.max(jnp.real(eigvals(A)))
        # The N - 2 >= 1 reactionless pairs are all equal: one of them is enough for the maximum.
        return jnp.maximum(coupled, jnp.max(jnp.real(reactionless_eigenvalues(params, Omega))))

    return rate


@partial(jax.jit, static_argnums=(2, 3))
def _worst(params: RotorParams, speeds: jax.Array, steps: int, candidates: int) -> WorstGrowthRate:
    crossing = jnp.clip(_crossings(params), speeds[0], speeds[-1])
    rate = jax.vmap(growth_rate_function(params))

    def safe(g):
        return jnp.where(jnp.isnan(g), -jnp.inf, g)

    g_scan = safe(rate(speeds))
    order = jnp.argsort(jnp.concatenate([speeds, crossing]))
    s = jnp.concatenate([speeds, crossing])[order]
    g = jnp.concatenate([g_scan, safe(rate(crossing))])[order]
    n = s.shape[0]
    left = jnp.concatenate([jnp.array([-jnp.inf]), g[:-1]])
    right = jnp.concatenate([g[1:], jnp.array([-jnp.inf])])
    peak = (g >= left) & (g >= right)
    k = min(candidates, n)
    _, index = jax.lax.top_k(jnp.where(peak, g, -jnp.inf), k)
    a = s[jnp.maximum(index - 1, 0)]
    b = s[jnp.minimum(index + 1, n - 1)]
    c = b - _INV_PHI * (b - a)
    d = a + _INV_PHI * (b - a)
    fc, fd = safe(rate(c)), safe(rate(d))

    def step(_, state):
        a, b, c, d, fc, fd = state
        keep_left = fc >= fd  # the maximum lies in [a, d]
        a2 = jnp.where(keep_left, a, c)
        b2 = jnp.where(keep_left, d, b)
        new = jnp.where(keep_left, b2 - _INV_PHI * (b2 - a2), a2 + _INV_PHI * (b2 - a2))
        f_new = safe(rate(new))
        c2 = jnp.where(keep_left, new, d)
        d2 = jnp.where(keep_left, c, new)
        fc2 = jnp.where(keep_left, f_new, fd)
        fd2 = jnp.where(keep_left, fc, f_new)
        return a2, b2, c2, d2, fc2, fd2

    a, b, c, d, fc, fd = jax.lax.fori_loop(0, steps, step, (a, b, c, d, fc, fd), unroll=True)
    values = jnp.concatenate([g[index], fc, fd])
    where = jnp.concatenate([s[index], c, d])
    best = jnp.argmax(values)
    scan_best = jnp.argmax(g_scan)
    nan = jnp.asarray(jnp.nan)
    finite = jnp.isfinite(values[best])
    return WorstGrowthRate(
        growth_rate=jnp.where(finite, values[best], nan),
        Omega=jnp.where(finite, where[best], nan),
        scan_growth_rate=jnp.where(jnp.isfinite(g_scan[scan_best]), g_scan[scan_best], nan),
        scan_Omega=jnp.where(jnp.isfinite(g_scan[scan_best]), speeds[scan_best], nan),
    )


def default_candidates(params: RotorParams) -> int:
    """Local maxima refined by default: one per body crossing of the regressing lag line and one
    more (2 for the roll fuselage, 3 with pitch)."""
    return 3 if params.pitch else 2


def worst_growth_rate(params: RotorParams, speeds, *, rtol: float = RTOL,
                      candidates: int | None = CANDIDATES) -> WorstGrowthRate:
    """The largest multiblade growth rate [Hz] over the rotor speeds [min(speeds), max(speeds)]
    and the speed where it occurs, refined between the scan ``speeds`` [Hz] (module docstring).

    speeds: concrete, at least two distinct positive values (any order; repeats dropped). rtol:
    relative width of the final bracket of each refined maximum. candidates: local maxima of the
    scan that are refined (None: ``default_candidates``). Batches (``gr_jax.batching``): params
    with leading batch dimensions.
    Pure and jit/vmap-able in params. Raises ValueError for N < 3 or bad speeds.
    """
    require_cyclic_rotor(params, "the multiblade analysis")
    s = scan_speeds(speeds)
    if not 0 < rtol < 1:
        raise ValueError(f"rtol: must be in (0, 1), got {rtol!r}")
    if candidates is None:
        candidates = default_candidates(params)
    if isinstance(candidates, bool) or not isinstance(candidates, (int, np.integer)) or candidates < 1:
        raise ValueError(f"candidates: must be an integer >= 1, got {candidates!r}")
    steps = golden_steps(s, rtol)
    speeds = jnp.asarray(s)
    return map_batch(lambda p: _worst(p, speeds, steps, int(candidates)), params)


# --------------------------------------------------------------------------------------------
# The largest harmonic-balance limit cycle over the range

#: Default relative width [1] of the final bracket of a largest limit cycle: the amplitude at a
#: smooth maximum is then exact to ~1e-8 relative, and where the maximum is an end of the branch
#: (a fold, or the end of the band) the speed is within 1e-4 relative of it.
HB_RTOL = 1e-4


class WorstLimitCycle(NamedTuple):
    """The largest harmonic-balance limit cycle over a range of rotor speeds.

    Attributes:
        theta_x0, theta_x0_Omega: the largest roll amplitude [rad] and the speed [Hz] where it
            occurs (NaN where no cycle exists at any speed tried).
        xi0, xi0_Omega: the largest scaled lag amplitude xi~0 = kappa xi0 [rad] and its speed [Hz].
        theta_z0, theta_z0_Omega: the largest pitch amplitude [rad] and its speed [Hz] (0 and NaN
            for the roll fuselage, whose cycles have no pitch).
        n_cycle_speeds: scan speeds at which harmonic balance finds a limit cycle.
        cycle_Omega_min, cycle_Omega_max: the lowest and highest such scan speed [Hz] (NaN: none).
        n_branches: the most distinct limit cycles at one scan speed.
        scan: the ``LimitCycles`` at the scan speeds (fields ``(n_speeds, max_branches)``).
    For a batch every field has the batch shape in front.
    """

    theta_x0: jax.Array
    theta_x0_Omega: jax.Array
    xi0: jax.Array
    xi0_Omega: jax.Array
    theta_z0: jax.Array
    theta_z0_Omega: jax.Array
    n_cycle_speeds: jax.Array
    cycle_Omega_min: jax.Array
    cycle_Omega_max: jax.Array
    n_branches: jax.Array
    scan: object


def _cycle_amplitudes(cycle, pitch: bool):
    """(theta_x0, xi0, theta_z0) of a LimitCycle stacked on a new last axis."""
    names = ("theta_x0", "xi0", "theta_z0") if pitch else ("theta_x0", "xi0")
    return jnp.stack([getattr(cycle, n) for n in names], axis=-1)


def _worst_cycle_point(params, speeds, options, steps: int) -> WorstLimitCycle:
    """One rotor: harmonic balance at every scan speed, then each largest amplitude refined by
    golden-section search between the neighbours of its scan speed, each trial a single Newton
    solve seeded with the scan's cycle there (continuation by one step)."""
    from .harmonic_balance import limit_cycles, solve_point

    scan = jax.vmap(lambda w: limit_cycles(params, w, options=options))(speeds)
    n = speeds.shape[0]
    amp = _cycle_amplitudes(scan.branches, params.pitch)          # (n, branch, q)
    amp0 = jnp.where(jnp.isnan(amp), -jnp.inf, amp)
    best_branch = jnp.argmax(amp0, axis=1)                        # (n, q)
    per_speed = jnp.max(amp0, axis=1)                             # (n, q)
    k = jnp.argmax(per_speed, axis=0)                             # (q,)
    branch = best_branch[k, jnp.arange(k.shape[0])]
    seed = scan.branches.y[k, branch]                             # (q, n_unknowns)
    a = speeds[jnp.maximum(k - 1, 0)]
    b = speeds[jnp.minimum(k + 1, n - 1)]

    def refine(q, seed, a, b):
        def f(w):
            value = _cycle_amplitudes(solve_point(params, w, seed, options.rtol, options.atol, options.max_steps),
                                      params.pitch)[q]
            return jnp.where(jnp.isnan(value), -jnp.inf, value)

        c = b - _INV_PHI * (b - a)
        d = a + _INV_PHI * (b - a)
        fc, fd = f(c), f(d)

        def step(_, state):
            a, b, c, d, fc, fd = state
            keep_left = fc >= fd
            a2 = jnp.where(keep_left, a, c)
            b2 = jnp.where(keep_left, d, b)
            new = jnp.where(keep_left, b2 - _INV_PHI * (b2 - a2), a2 + _INV_PHI * (b2 - a2))
            f_new = f(new)
            return (a2, b2, jnp.where(keep_left, new, d), jnp.where(keep_left, c, new),
                    jnp.where(keep_left, f_new, fd), jnp.where(keep_left, fc, f_new))

        a, b, c, d, fc, fd = jax.lax.fori_loop(0, steps, step, (a, b, c, d, fc, fd))
        return jnp.where(fc >= fd, fc, fd), jnp.where(fc >= fd, c, d)

    q = jnp.arange(k.shape[0])
    refined, where = jax.vmap(refine)(q, seed, a, b)
    scan_best = per_speed[k, q]
    use = refined > scan_best
    value = jnp.where(use, refined, scan_best)
    Omega = jnp.where(use, where, speeds[k])
    found = jnp.isfinite(value)
    value = jnp.where(found, value, jnp.nan)
    Omega = jnp.where(found, Omega, jnp.nan)
    has = scan.n_branches > 0
    nan = jnp.asarray(jnp.nan)
    if params.pitch:
        theta_z0, theta_z0_Omega = value[2], Omega[2]
    else:
        theta_z0, theta_z0_Omega = jnp.where(found[0], 0.0, nan), nan
    return WorstLimitCycle(
        theta_x0=value[0], theta_x0_Omega=Omega[0], xi0=value[1], xi0_Omega=Omega[1],
        theta_z0=theta_z0, theta_z0_Omega=theta_z0_Omega,
        n_cycle_speeds=jnp.sum(has),
        cycle_Omega_min=jnp.min(jnp.where(has, speeds, jnp.inf)).astype(speeds.dtype),
        cycle_Omega_max=jnp.max(jnp.where(has, speeds, -jnp.inf)).astype(speeds.dtype),
        n_branches=jnp.max(scan.n_branches),
        scan=scan,
    )


def _finite_or_nan(x):
    return jnp.where(jnp.isfinite(x), x, jnp.nan)


def worst_limit_cycle_point(params: RotorParams, speeds, options=None, *, rtol: float = HB_RTOL) -> WorstLimitCycle:
    """``worst_limit_cycle`` for one rotor inside a traced function (the sweep kernel): speeds a
    concrete 1-D array, sorted and distinct (``scan_speeds``)."""
    from .harmonic_balance import HBOptions

    options = HBOptions() if options is None else options
    s = np.asarray(speeds, dtype=float)
    result = _worst_cycle_point(params, jnp.asarray(s), options, golden_steps(s, rtol))
    return result._replace(cycle_Omega_min=_finite_or_nan(result.cycle_Omega_min),
                           cycle_Omega_max=_finite_or_nan(result.cycle_Omega_max))


def worst_limit_cycle(params: RotorParams, speeds, *, options=None, rtol: float = HB_RTOL) -> WorstLimitCycle:
    """The largest harmonic-balance limit cycle over the rotor speeds [min(speeds), max(speeds)]
    [Hz]: for each of theta_x0, xi0 (and theta_z0 with pitch) the largest amplitude over the
    cycles found at the scan speeds (``limit_cycles`` with ``options``, an ``HBOptions``), refined
    by golden-section search in the bracket of the neighbouring scan speeds until it is ``rtol``
    times the lowest speed wide, each trial one Newton solve seeded with the scan's largest cycle
    (so it follows that branch). The result is never below the scan's largest. Like the linear
    worst case it finds the largest value inside the bracket of the scan's largest, not a second
    peak of another branch elsewhere. Batches as ``worst_growth_rate``.
    """
    from .harmonic_balance import HBOptions, check_rotor

    check_rotor(params)
    s = scan_speeds(speeds)
    if not 0 < rtol < 1:
        raise ValueError(f"rtol: must be in (0, 1), got {rtol!r}")
    options = HBOptions() if options is None else options
    return jax.jit(lambda p: map_batch(lambda one: worst_limit_cycle_point(one, s, options, rtol=rtol), p))(params)


__all__ = ["CANDIDATES", "HB_RTOL", "RTOL", "WorstGrowthRate", "WorstLimitCycle", "default_candidates", "golden_steps",
           "scan_speeds", "worst_growth_rate", "worst_limit_cycle", "worst_limit_cycle_point"]
