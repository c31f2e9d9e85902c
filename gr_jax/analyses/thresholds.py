"""Disturbance thresholds and basin maps of a rotor with friction in the blade dampers.

With dry friction (m2) or the combined damper (m3) in the blades the rest state is locally
stable, and harmonic balance (MODEL.md section 5) typically finds two limit cycles at one rotor
speed: a small unstable one -- the size of disturbance the rotor must receive to leave rest --
and a large stable one that it then grows to. This module measures that threshold by time
integration and compares it with harmonic balance.

Entry points (all float64, jit- and vmap-friendly; parameter batches are leading axes on the
leaves of ``RotorParams``, as in ``harmonic_balance.limit_cycles``):

- ``hb_threshold(params, omega)``: the harmonic-balance threshold, the smallest of two or more
  non-trivial limit cycles (``HBThreshold``).
- ``disturbance_threshold(params, omega, ...)``: the smallest disturbance that sends the rotor to
  the large cycle, by bisection on time integration (``DisturbanceThreshold``).
- ``basin_map(params, disturbances, omega=..., m_db=...)``: outcome over a grid of disturbance
  sizes x rotor speeds (or x blade friction m_db), the threshold per column and the HB threshold
  overlaid, with a per-column "harmonic balance applies" flag (``BasinMap``).
- ``outcome(summary, scale)``: the classification of one trajectory (``OUTCOME_*`` codes).

Disturbance shapes (``SHAPES``), both linear in the disturbance size ``a`` [rad], which is
always the initial roll angle theta_x(0):

- ``roll``: theta_x(0) = a, everything else at rest (the paper's Figs. 11-13).
- ``cycle``: the state of the HB threshold cycle at t = 0 (xi~_k = xi~0 sin(2 pi k / N + phi0),
  xi~_k' = 2 pi (Omega - lam) xi~0 cos(2 pi k / N + phi0), theta_x = theta_x0, theta_x' = 0,
  theta_z = theta_zc, theta_z' = 2 pi lam theta_zs; rates in rad/s) scaled by a / theta_x0.
  At a = theta_x0 the rotor starts on the HB cycle, so this shape compares the time-integration
  threshold with the HB one like for like.

Outcome rule (``outcome``). From the final window of ``time_integration.simulate`` with fuselage
amplitude A = max(theta_x, theta_z amplitude) and a scale s [rad]:
GROWS if the trajectory passed ``options.bound`` (UNBOUNDED) or A >= grow_factor s;
DECAYS if A <= decay_fraction s; UNDECIDED between (still near the unstable cycle at t_end, or
settled on a cycle not much larger than s); FAILED for a solver failure or NaN. The scale is the
HB threshold amplitude where it exists and the disturbance size a where it does not. Decaying
trajectories are at ~1e-8 rad at t_end (the fuselage loses energy at the gear's rate,
2 pi n_x ~ 0.2 /s, and the blades stick), growing ones at the large cycle (~20 x the threshold at
1.78 Hz) or past the bound, so the defaults 0.1 and 2 leave a wide margin on both sides.

Units: Omega and lam in Hz, angles in rad (xi~ is the scaled lag kappa xi), times in s, rates in
the state in rad/s (as in ``time_integration``).
"""

from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..models.equations_of_motion import state_size
from ..parameters import RotorParams
from . import harmonic_balance as hb
from . import time_integration as ti

TWO_PI = 2.0 * np.pi

SHAPES = ("roll", "cycle")

OUTCOME_DECAYS = 0
OUTCOME_GROWS = 1
OUTCOME_UNDECIDED = 2
OUTCOME_FAILED = 3
#: Name of each outcome code, indexed by the code.
OUTCOME_NAMES = ("decays", "grows", "undecided", "failed")

THRESHOLD_FOUND = 0
THRESHOLD_ALWAYS_DECAYS = 1  #: even the upper end of the range does not grow
THRESHOLD_ALWAYS_GROWS = 2   #: even the lower end of the range grows
THRESHOLD_NO_CYCLE = 3       #: shape='cycle' but harmonic balance has no threshold cycle
THRESHOLD_FAILED = 4         #: a simulation at an end of the range failed (solver / NaN)
#: Name of each threshold status code, indexed by the code.
THRESHOLD_STATUS_NAMES = ("found", "always_decays", "always_grows", "no_cycle", "failed")

#: Harmonic balance "applies" in a column of a basin map when the cycle-shaped time-integration
#: threshold is within this relative distance of the HB threshold (the issue's 10 %).
HB_AGREEMENT = 0.10

#: Integration options for threshold work. t_end 100 s: decay at ~0.2 /s leaves 1e-9 of the
#: disturbance; growth from 1.1 x the threshold reaches the bound in < 60 s at 1.78 Hz. Smoothed
#: sign (0.01 rad/s, converged to 1e-4 in tests/test_time_integration.py). bound 4 rad: above any
#: disturbance a threshold search needs (<= 2 rad) and its transients, below the large cycle's
#: lag (xi~ ~ 17 at 1.78 Hz), so a growing trajectory stops early (UNBOUNDED = GROWS).
THRESHOLD_OPTIONS = ti.IntegrationOptions(t_end=100.0, window=20.0, sign_smoothing=0.01, bound=4.0,
                                          n_samples=256, max_steps=200_000)


def _float(x):
    return jnp.asarray(x, dtype=jnp.result_type(float))


# --------------------------------------------------------------------------------------------
# Results


class HBThreshold(eqx.Module):
    """The harmonic-balance threshold cycle (the smallest of >= 2 non-trivial limit cycles).

    Attributes (shape ``batch``; NaN where ``exists`` is False):
        theta_x0: roll amplitude of the threshold cycle [rad].
        xi0, phi0: its scaled lag amplitude xi~0 [rad] and phase [rad] (harmonic_balance ansatz).
        lam: its whirl frequency [Hz].
        theta_zc, theta_zs: its pitch amplitudes [rad] (0 for the roll fuselage).
        large_theta_x0: roll amplitude of the largest cycle found [rad] (where the rotor goes).
        n_branches: number of distinct non-trivial HB cycles found.
        exists: n_branches >= 2 (a small cycle below a larger one: with friction in the blades
            the rest state is stable, so the small one is the unstable threshold).
    """

    theta_x0: jax.Array
    xi0: jax.Array
    phi0: jax.Array
    lam: jax.Array
    theta_zc: jax.Array
    theta_zs: jax.Array
    large_theta_x0: jax.Array
    n_branches: jax.Array
    exists: jax.Array


class DisturbanceThreshold(eqx.Module):
    """Disturbance threshold located by bisection on time integration.

    Attributes (shape ``batch``):
        threshold: geometric mid-point of the final bracket [rad of theta_x(0)]; NaN unless
            status is THRESHOLD_FOUND.
        lower, upper: the final bracket [rad]: the largest size tried that did not grow and the
            smallest that grew (the initial range when status is not FOUND).
        status: ``THRESHOLD_*`` code (``THRESHOLD_STATUS_NAMES``).
        outcome_lower, outcome_upper: outcome codes at the final bracket's ends.
        n_undecided: bisection evaluations (ends included) whose outcome was UNDECIDED (counted as
            "did not grow"); > 0 means t_end was short for trajectories that close to threshold.
        n_failed: evaluations that FAILED (counted as "did not grow").
        scale: the scale s of the outcome rule at the threshold [rad] (HB threshold where it
            exists, else NaN: the disturbance size itself was used).
        shape: the disturbance shape (static).
    """

    threshold: jax.Array
    lower: jax.Array
    upper: jax.Array
    status: jax.Array
    outcome_lower: jax.Array
    outcome_upper: jax.Array
    n_undecided: jax.Array
    n_failed: jax.Array
    scale: jax.Array
    shape: str = eqx.field(static=True, default="roll")


class BasinMap(eqx.Module):
    """Outcome over a (disturbance, column) grid; a column is one rotor speed and one m_db.

    Attributes:
        disturbances: disturbance sizes theta_x(0) [rad], shape (n_d,).
        omega: rotor speed of each column [Hz], shape (n_c,).
        m_db: blade dry-friction coefficient of each column (scaled m_db~, Hz^2), shape (n_c,).
        outcome: ``OUTCOME_*`` code per grid point, shape (n_d, n_c).
        final_amplitude: fuselage amplitude of the final window [rad] (NaN when UNBOUNDED),
            shape (n_d, n_c).
        status: ``time_integration`` status per grid point, shape (n_d, n_c).
        threshold: ``DisturbanceThreshold`` per column with the map's shape, shape (n_c,).
        cycle_threshold: ``DisturbanceThreshold`` per column with shape='cycle' (the like-for-like
            check of harmonic balance), shape (n_c,); the same object as ``threshold`` when the
            map's shape is 'cycle'.
        hb: ``HBThreshold`` per column, shape (n_c,).
        hb_relative_difference: cycle_threshold.threshold / hb.theta_x0 - 1 (NaN where either
            is missing), shape (n_c,).
        hb_applies: |hb_relative_difference| <= HB_AGREEMENT, shape (n_c,); False where either
            threshold is missing.
        shape: the map's disturbance shape (static).
    """

    disturbances: jax.Array
    omega: jax.Array
    m_db: jax.Array
    outcome: jax.Array
    final_amplitude: jax.Array
    status: jax.Array
    threshold: DisturbanceThreshold
    cycle_threshold: DisturbanceThreshold
    hb: HBThreshold
    hb_relative_difference: jax.Array
    hb_applies: jax.Array
    shape: str = eqx.field(static=True, default="roll")


# --------------------------------------------------------------------------------------------
# Outcome of one trajectory


def fuselage_amplitude(summary: ti.SimulationSummary):
    """max(theta_x, theta_z amplitude) of the final window [rad] (NaN when UNBOUNDED)."""
    return jnp.maximum(summary.theta_x_amplitude, summary.theta_z_amplitude)


def outcome(summary: ti.SimulationSummary, scale, *, decay_fraction=0.1, grow_factor=2.0):
    """Classify a trajectory: ``OUTCOME_GROWS | DECAYS | UNDECIDED | FAILED`` (int32).

    summary: ``time_integration.simulate`` result (any batch shape); scale: the amplitude s [rad]
    that separates rest from the large cycle (the HB threshold, or the disturbance size).
    GROWS: UNBOUNDED, or final fuselage amplitude >= grow_factor s. DECAYS: amplitude <=
    decay_fraction s. FAILED: solver failure or NaN status. UNDECIDED otherwise.
    """
    amplitude = fuselage_amplitude(summary)
    status = summary.status
    failed = (status == ti.STATUS_SOLVER_FAILURE) | (status == ti.STATUS_NAN)
    grows = (status == ti.STATUS_UNBOUNDED) | (amplitude >= grow_factor * scale)
    decays = amplitude <= decay_fraction * scale
    code = jnp.where(grows, OUTCOME_GROWS, jnp.where(decays, OUTCOME_DECAYS, OUTCOME_UNDECIDED))
    return jnp.where(failed | ~jnp.isfinite(scale), OUTCOME_FAILED, code).astype(jnp.int32)


# --------------------------------------------------------------------------------------------
# Harmonic-balance threshold and disturbance shapes


def _hb_from_cycles(cycles: hb.LimitCycles) -> HBThreshold:
    b = cycles.branches
    n = cycles.n_branches
    exists = n >= 2
    first = lambda v: jnp.where(exists, v[..., 0], jnp.nan)  # noqa: E731
    last = jnp.take_along_axis(b.theta_x0, jnp.clip(n - 1, 0, None)[..., None], axis=-1)[..., 0]
    return HBThreshold(
        theta_x0=first(b.theta_x0), xi0=first(b.xi0), phi0=first(b.phi0), lam=first(b.lam),
        theta_zc=first(b.theta_zc), theta_zs=first(b.theta_zs),
        large_theta_x0=jnp.where(exists, last, jnp.nan), n_branches=n, exists=exists,
    )


def hb_threshold(params: RotorParams, omega, **limit_cycle_options) -> HBThreshold:
    """The harmonic-balance threshold at rotor speed(s) ``omega`` [Hz].

    The smallest non-trivial limit cycle of ``harmonic_balance.limit_cycles`` (every branch,
    ascending theta_x0), reported when at least two exist (``exists``). Extra keyword arguments
    go to ``limit_cycles``. Batches as ``limit_cycles`` (params' leading axes broadcast with
    omega); also usable inside a user's jit / vmap.
    """
    return _hb_from_cycles(hb.limit_cycles(params, _float(omega), **limit_cycle_options))


def roll_state(params: RotorParams):
    """Unit roll disturbance: theta_x(0) = 1 rad, everything else at rest."""
    return jnp.zeros(state_size(params), dtype=jnp.result_type(float)).at[params.N].set(1.0)


def cycle_state(params: RotorParams, omega, cycle: HBThreshold):
    """State of the HB threshold cycle at t = 0 divided by its theta_x0 (theta_x(0) = 1 rad).

    omega [Hz]; cycle: an unbatched ``HBThreshold`` (or ``LimitCycle``-like: fields theta_x0,
    xi0, phi0, lam, theta_zc, theta_zs). Layout of ``equations_of_motion``; rates in rad/s.
    NaN where the cycle does not exist.
    """
    N = params.N
    arg = TWO_PI * jnp.arange(N) / N + cycle.phi0
    P = _float(omega) - cycle.lam
    xi = cycle.xi0 * jnp.sin(arg)
    xid = TWO_PI * P * cycle.xi0 * jnp.cos(arg)
    one = jnp.ones_like(cycle.theta_x0)
    if params.pitch:
        q = jnp.concatenate([xi, jnp.stack([cycle.theta_x0, cycle.theta_zc])])
        qd = jnp.concatenate([xid, jnp.stack([0.0 * one, TWO_PI * cycle.lam * cycle.theta_zs])])
    else:
        q = jnp.concatenate([xi, cycle.theta_x0[None]])
        qd = jnp.concatenate([xid, 0.0 * one[None]])
    return jnp.concatenate([q, qd]) / cycle.theta_x0


def _unit_state(params, omega, cycle, shape):
    if shape == "roll":
        return roll_state(params)
    return cycle_state(params, omega, cycle)


# --------------------------------------------------------------------------------------------
# Bisection (one column; vmapped over columns: each step is one batched simulate)


def _check(params: RotorParams, shape: str, options: ti.IntegrationOptions, n_bisect) -> None:
    if not isinstance(params, RotorParams):
        raise TypeError(f"params: expected RotorParams, got {type(params).__name__}")
    if shape not in SHAPES:
        raise ValueError(f"shape: unknown disturbance shape {shape!r}; expected one of {', '.join(SHAPES)}")
    if not isinstance(options, ti.IntegrationOptions):
        raise TypeError(f"options: expected IntegrationOptions, got {type(options).__name__}")
    if isinstance(n_bisect, bool) or not isinstance(n_bisect, (int, np.integer)) or n_bisect < 0:
        raise ValueError(f"n_bisect: must be an integer >= 0, got {n_bisect!r}")


def _simulate_sizes(params, omega, y_unit, sizes, options):
    """simulate from sizes[i] * y_unit, vmapped over sizes (one batched solve)."""
    return jax.vmap(lambda a: ti.simulate(params, omega, 0.0, y0=a * y_unit, options=options))(sizes)


def _classify(summary, sizes, hb_scale, decay_fraction, grow_factor):
    scale = jnp.where(jnp.isfinite(hb_scale), hb_scale, sizes)
    return outcome(summary, scale, decay_fraction=decay_fraction, grow_factor=grow_factor)


def _bisect_column(params, omega, y_unit, hb_scale, lower, upper, decay_fraction, grow_factor,
                   *, n_bisect, options, shape):
    lower, upper = _float(lower), _float(upper)
    ends = jnp.stack([lower, upper])
    code = _classify(_simulate_sizes(params, omega, y_unit, ends, options), ends, hb_scale,
                     decay_fraction, grow_factor)
    out_lo, out_hi = code[0], code[1]
    bracketed = (out_lo != OUTCOME_GROWS) & (out_hi == OUTCOME_GROWS)
    count = lambda c, k: jnp.sum(c == k).astype(jnp.int32)  # noqa: E731

    def step(_, carry):
        lo, hi, o_lo, o_hi, n_und, n_fail = carry
        mid = jnp.sqrt(lo * hi)  # geometric: the same relative precision at any size
        c = _classify(_simulate_sizes(params, omega, y_unit, mid[None], options), mid[None], hb_scale,
                      decay_fraction, grow_factor)[0]
        grows = c == OUTCOME_GROWS
        move = bracketed  # outside a bracket the loop still runs (vmap), but changes nothing
        lo = jnp.where(move & ~grows, mid, lo)
        hi = jnp.where(move & grows, mid, hi)
        o_lo = jnp.where(move & ~grows, c, o_lo)
        o_hi = jnp.where(move & grows, c, o_hi)
        n_und = n_und + (move & (c == OUTCOME_UNDECIDED)).astype(jnp.int32)
        n_fail = n_fail + (move & (c == OUTCOME_FAILED)).astype(jnp.int32)
        return lo, hi, o_lo, o_hi, n_und, n_fail

    carry = (lower, upper, out_lo, out_hi, count(code, OUTCOME_UNDECIDED), count(code, OUTCOME_FAILED))
    lo, hi, o_lo, o_hi, n_und, n_fail = jax.lax.fori_loop(0, n_bisect, step, carry)

    no_cycle = ~jnp.all(jnp.isfinite(y_unit))
    status = jnp.where(out_lo == OUTCOME_GROWS, THRESHOLD_ALWAYS_GROWS,
                       jnp.where(out_hi == OUTCOME_FAILED, THRESHOLD_FAILED,
                                 jnp.where(out_hi != OUTCOME_GROWS, THRESHOLD_ALWAYS_DECAYS, THRESHOLD_FOUND)))
    status = jnp.where((out_lo == OUTCOME_FAILED) & (out_hi != OUTCOME_GROWS), THRESHOLD_FAILED, status)
    status = jnp.where(no_cycle, THRESHOLD_NO_CYCLE, status).astype(jnp.int32)
    found = status == THRESHOLD_FOUND
    return DisturbanceThreshold(
        threshold=jnp.where(found, jnp.sqrt(lo * hi), jnp.nan), lower=lo, upper=hi, status=status,
        outcome_lower=o_lo, outcome_upper=o_hi, n_undecided=n_und, n_failed=n_fail,
        scale=hb_scale, shape=shape,
    )


def _column_inputs(params, omega, hb_result: HBThreshold, shape):
    """Unit disturbance state and outcome scale for one column."""
    y_unit = _unit_state(params, omega, hb_result, shape)
    scale = jnp.where(hb_result.exists, hb_result.theta_x0, jnp.nan)
    return y_unit, scale


@functools.partial(jax.jit, static_argnames=("n_bisect", "options", "shape"))
def _threshold_core(params, omega, hb_result, lower, upper, decay_fraction, grow_factor, *,
                    n_bisect, options, shape):
    def column(p, w, h, lo, hi):
        y_unit, scale = _column_inputs(p, w, h, shape)
        return _bisect_column(p, w, y_unit, scale, lo, hi, decay_fraction, grow_factor,
                              n_bisect=n_bisect, options=options, shape=shape)

    return jax.vmap(column)(params, omega, hb_result, lower, upper)


def disturbance_threshold(
    params: RotorParams,
    omega,
    *,
    lower=0.05,
    upper=2.0,
    n_bisect: int = 8,
    options: ti.IntegrationOptions = THRESHOLD_OPTIONS,
    shape: str = "roll",
    decay_fraction=0.1,
    grow_factor=2.0,
    hb_result: HBThreshold | None = None,
) -> DisturbanceThreshold:
    """The smallest disturbance theta_x(0) [rad] that sends the rotor to the large cycle.

    Bisection (geometric mid-points, ``n_bisect`` steps, so the bracket shrinks to
    (upper / lower)^(2^-n_bisect) in ratio) on ``time_integration.simulate`` from
    a * (unit disturbance of ``shape``: 'roll' or 'cycle', see the module docstring), with the
    ``outcome`` rule: a disturbance "grows" when its outcome is GROWS; DECAYS, UNDECIDED and
    FAILED count as not growing (UNDECIDED and FAILED are counted in the result).

    Args:
        params: ``RotorParams``, optionally with leading batch axes on its leaves (broadcast with
            omega, lower and upper); every column is bisected in the same batched solve.
        omega: rotor speed(s) [Hz].
        lower, upper: the range of disturbance sizes [rad], 0 < lower < upper.
        n_bisect: bisection steps (static).
        options: ``IntegrationOptions`` (static); the default ``THRESHOLD_OPTIONS``.
        shape: 'roll' or 'cycle' (static).
        decay_fraction, grow_factor: the outcome rule's thresholds.
        hb_result: the ``hb_threshold`` of these columns, if already computed (it sets the
            outcome scale and, for shape='cycle', the disturbance shape).

    Returns:
        ``DisturbanceThreshold`` with fields of the batch shape. status ALWAYS_GROWS / ALWAYS_DECAYS
        when the range holds no change of outcome, NO_CYCLE for shape='cycle' without an HB
        threshold cycle, FAILED when an end's simulation failed.
    """
    _check(params, shape, options, n_bisect)
    omega, lower, upper = _float(omega), _float(lower), _float(upper)
    if hb_result is None:
        hb_result = hb_threshold(params, omega)
    bshape = hb._batch_shape(params, omega, lower, upper, hb_result.theta_x0)
    size = int(np.prod(bshape, dtype=int))
    flat = hb._flatten_params(params, bshape)
    b = lambda x: jnp.broadcast_to(x, bshape).reshape((size,))  # noqa: E731
    hb_flat = jax.tree_util.tree_map(b, hb_result)
    out = _threshold_core(flat, b(omega), hb_flat, b(lower), b(upper), _float(decay_fraction),
                          _float(grow_factor), n_bisect=int(n_bisect), options=options, shape=shape)
    return hb._unflatten(out, bshape)


# --------------------------------------------------------------------------------------------
# Basin maps


@functools.partial(jax.jit, static_argnames=("options", "shape"))
def _grid_core(params, omega, hb_result, disturbances, decay_fraction, grow_factor, *, options, shape):
    def column(p, w, h):
        y_unit, scale = _column_inputs(p, w, h, shape)
        s = _simulate_sizes(p, w, y_unit, disturbances, options)
        code = _classify(s, disturbances, scale, decay_fraction, grow_factor)
        return code, fuselage_amplitude(s), s.status

    # vmap over columns of a vmap over disturbances: one batched solve of the whole grid.
    code, amplitude, status = jax.vmap(column)(params, omega, hb_result)
    return code.T, amplitude.T, status.T


def _columns(params: RotorParams, omega, m_db):
    """Column batch: params with leading axis n_c (m_db replaced when given), omega (n_c,)."""
    if jnp.ndim(params.nu0) != 0:
        raise ValueError("params: basin_map takes one rotor (scalar coefficients); give the columns through omega / m_db")
    omega = jnp.atleast_1d(_float(omega))
    if omega.ndim != 1:
        raise ValueError(f"omega: expected a scalar or a 1-D array of column values, got shape {tuple(omega.shape)}")
    if m_db is None:
        n = omega.shape[0]
        batch = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (n,) + jnp.shape(x)), params)
        return batch, omega, jnp.broadcast_to(params.m_db[0], (n,))
    if not params.uses("m_db"):
        raise ValueError(f"m_db: blade_damper={params.blade_damper!r} does not use m_db; map over omega instead")
    m_db = jnp.atleast_1d(_float(m_db))
    if m_db.ndim != 1:
        raise ValueError(f"m_db: expected a scalar or a 1-D array of column values, got shape {tuple(m_db.shape)}")
    n = int(np.broadcast_shapes(m_db.shape, omega.shape)[0])
    omega, m_db = jnp.broadcast_to(omega, (n,)), jnp.broadcast_to(m_db, (n,))
    batch = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (n,) + jnp.shape(x)), params)
    batch = eqx.tree_at(lambda p: p.m_db, batch, jnp.broadcast_to(m_db[:, None], (n, params.N)))
    return batch, omega, m_db


def basin_map(
    params: RotorParams,
    disturbances,
    *,
    omega,
    m_db=None,
    shape: str = "roll",
    lower=0.05,
    upper=2.0,
    n_bisect: int = 8,
    options: ti.IntegrationOptions = THRESHOLD_OPTIONS,
    decay_fraction=0.1,
    grow_factor=2.0,
    check_hb: bool = True,
) -> BasinMap:
    """Outcome of time integration over (disturbance size, rotor speed) or (size, m_db).

    Args:
        params: one rotor (``RotorParams`` without batch axes).
        disturbances: disturbance sizes theta_x(0) [rad], 1-D.
        omega: rotor speed [Hz], a scalar or one per column (1-D).
        m_db: blade dry-friction coefficient m_db~ [Hz^2], None (keep params') or one per column
            (1-D; broadcast with omega). Needs a damper law that uses m_db.
        shape: disturbance shape of the map, 'roll' or 'cycle'.
        lower, upper, n_bisect: range and steps of the per-column threshold bisection
            (``disturbance_threshold``).
        options, decay_fraction, grow_factor: as in ``disturbance_threshold``.
        check_hb: also bisect with shape='cycle' (when the map's shape is 'roll') to decide
            where harmonic balance applies; False skips it (cycle_threshold is then the map's
            threshold and hb_applies compares the map's shape with HB).

    Returns a ``BasinMap``: the grid outcome is one batched solve of every point; each bisection
    step is one batched solve of every column. "HB applies" in a column when the cycle-shaped
    threshold is within ``HB_AGREEMENT`` (10 %) of the HB threshold.
    """
    _check(params, shape, options, n_bisect)
    disturbances = _float(disturbances)
    if disturbances.ndim != 1:
        raise ValueError(f"disturbances: expected a 1-D array of sizes [rad], got shape {tuple(disturbances.shape)}")
    batch, omega_c, m_db_c = _columns(params, omega, m_db)
    hb_result = hb_threshold(batch, omega_c)
    code, amplitude, status = _grid_core(batch, omega_c, hb_result, disturbances, _float(decay_fraction),
                                         _float(grow_factor), options=options, shape=shape)
    kw = dict(lower=lower, upper=upper, n_bisect=n_bisect, options=options, decay_fraction=decay_fraction,
              grow_factor=grow_factor, hb_result=hb_result)
    threshold = disturbance_threshold(batch, omega_c, shape=shape, **kw)
    if shape == "cycle" or not check_hb:
        cycle = threshold
    else:
        cycle = disturbance_threshold(batch, omega_c, shape="cycle", **kw)
    rel = cycle.threshold / hb_result.theta_x0 - 1.0
    applies = jnp.isfinite(rel) & (jnp.abs(rel) <= HB_AGREEMENT)
    return BasinMap(disturbances=disturbances, omega=omega_c, m_db=m_db_c, outcome=code,
                    final_amplitude=amplitude, status=status, threshold=threshold, cycle_threshold=cycle,
                    hb=hb_result, hb_relative_difference=rel, hb_applies=applies, shape=shape)
