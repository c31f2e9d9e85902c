"""Disturbance thresholds and basin maps of a rotor with friction in the blade dampers.

With dry friction (m2) or the combined damper (m3) in the blades the rest state is locally
stable, and harmonic balance (docs/model.md section 5) typically finds two limit cycles at one rotor
speed: a small unstable one -- the size of disturbance the rotor must receive to leave rest --
and a large stable one that it then grows to. This module measures that threshold by time
integration and compares it with harmonic balance.

Entry points (all float64, jit- and vmap-friendly; parameter batches are leading axes on the
leaves of ``RotorParams``, broadcast against those of Omega, as ``gr_jax.batching`` describes):

- ``hb_threshold(params, Omega)``: the harmonic-balance threshold, the smallest of two or more
  non-trivial limit cycles (``HBThreshold``).
- ``disturbance_threshold(params, Omega, options=ThresholdOptions(...))``: the smallest
  disturbance that sends the rotor to the large cycle, by bisection on time integration
  (``DisturbanceThreshold``).
- ``basin_map(params, disturbances, Omega=..., m_db=...)``: outcome over a grid of disturbance
  sizes x rotor speeds (or x blade friction m_db), the threshold and the unstable cycle's
  amplitude per column, the HB threshold overlaid, and a per-column "harmonic balance applies"
  flag (``BasinMap``).
- ``outcome(summary, scale)``: the classification of one trajectory (``results.OUTCOME`` codes;
  a threshold search's status is a ``results.THRESHOLD`` code).

Disturbance shapes (``SHAPES``), both linear in the disturbance size ``a`` [rad], which is
always the initial roll angle theta_x(0):

- ``roll``: theta_x(0) = a, everything else at rest (the paper's Figs. 11-13).
- ``cycle``: the state of the HB threshold cycle at t = 0 (xi~_k = xi~0 sin(2 pi k / N + phi0),
  xi~_k' = 2 pi (Omega - lam) xi~0 cos(2 pi k / N + phi0), theta_x = theta_x0, theta_x' = 0,
  theta_z = theta_zc, theta_z' = 2 pi lam theta_zs; rates in rad/s) scaled by a / theta_x0.
  At a = theta_x0 the rotor starts on the HB cycle, so this shape compares the time-integration
  threshold with the HB one like for like.

Outcome rule (``outcome``). From the final window of ``time_integration.simulate`` with fuselage
amplitude A = max(theta_x, theta_z amplitude), the threshold-cycle scale s [rad] and the
amplitude b of the stable state below it (0 for rest): GROWS if the trajectory passed
the integration options' ``bound`` (UNBOUNDED) or A >= grow_factor s; DECAYS if A <= b + decay_fraction (s - b);
UNDECIDED between (still near the unstable cycle at t_end); FAILED for a solver failure or NaN.
s and b come from harmonic balance (``hb_threshold``) where it has a threshold cycle; elsewhere
s is the disturbance size a and b = 0.

Friction model. ``THRESHOLD_OPTIONS`` integrate exact dry friction (stick and slip,
``models.stick_slip``; adaptive Tsit5). A decaying trajectory then ends with the blades stuck at
unequal lag angles: the stuck rotor is unbalanced and the fuselage keeps a steady 1/rev response
(lambda = Omega, growth ratio 1.0000), measured at A = 1e-4 to 3e-2 rad, A / s = 2e-4 to 6e-2
(preset with dry friction, m_db = 0.01-0.05 at 1.78 Hz and m_db = 0.025 at 1.3-2.5 Hz, both
shapes, disturbances 0.2-0.999 of the threshold; the largest from cycle-shaped disturbances far
below the threshold, 4.5e-2 just below it at 1.3 Hz). A disturbance too small for any blade to
break away leaves the rotor balanced and decays at the gear's rate (2 pi n_x ~ 0.2 /s) to ~1e-8
rad at 100 s. (With the smoothed sign the blades creep back to a balanced rotor and every decay
ends at ~1e-7.) Growing trajectories pass the 4 rad bound: at 1.78 Hz within 11-26 s from
1.001-2 times the threshold, at 1.3 Hz (the slowest, Floquet rate ~0.3 /s) within 79 s from
1.001 times it. So the defaults decay_fraction = 0.5 (8 times the largest decay measured) and
grow_factor = 2 leave a wide margin on both sides, and a trajectory still shadowing the unstable
cycle (A ~ 0.64-0.99 s, the edge amplitude at 1.3-2.5 Hz) is UNDECIDED, not misclassified; none
of the measured bisections had an UNDECIDED or FAILED evaluation.

Edge tracking (``disturbance_threshold(..., edge=True)``). The two trajectories from a narrow
final bracket both run onto the unstable (saddle) limit cycle along its stable manifold and
shadow it until they part; the fuselage amplitude while they shadow it is the time-domain
counterpart of the HB threshold cycle, independent of the disturbance shape. The disturbance
threshold itself is not: it is where the line of scaled states a * shape crosses the stable
manifold. Harmonic balance "applies" where the edge amplitude is within 10 % of the HB
threshold (``HB_AGREEMENT``; measured figures in docs/thresholds.md).

Units: Omega and lam in Hz, angles in rad (xi~ is the scaled lag kappa xi), times in s, rates in
the state in rad/s (as in ``time_integration``).
"""

from __future__ import annotations

import dataclasses
import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..models.equations_of_motion import state_size
from ..batching import batch_shape, flatten_params, unflatten
from ..parameters import RotorParams, linearized
from ..results import OUTCOME, THRESHOLD
from . import harmonic_balance as hb
from . import time_integration as ti
from .linear import growth_rate

TWO_PI = 2.0 * np.pi

SHAPES = ("roll", "cycle")

# The codes of ``results.OUTCOME`` (one trajectory) and ``results.THRESHOLD`` (a search).
OUTCOME_DECAYS, OUTCOME_GROWS, OUTCOME_UNDECIDED, OUTCOME_FAILED = (
    OUTCOME.decays, OUTCOME.grows, OUTCOME.undecided, OUTCOME.failed)
THRESHOLD_FOUND, THRESHOLD_ALWAYS_DECAYS, THRESHOLD_ALWAYS_GROWS, THRESHOLD_NO_CYCLE, THRESHOLD_FAILED = (
    THRESHOLD.found, THRESHOLD.always_decays, THRESHOLD.always_grows, THRESHOLD.no_cycle, THRESHOLD.failed)

#: Harmonic balance "applies" in a column of a basin map when the time-domain unstable cycle
#: (``DisturbanceThreshold.edge_amplitude``) is within this relative distance of the HB
#: threshold cycle: 10 %, several times the 2-4 % by which one harmonic misses the stable
#: cycle (README, measured agreement).
HB_AGREEMENT = 0.10

#: Integration options for threshold work: exact dry friction (stick and slip, the default stick
#: band) with adaptive Tsit5 (rtol 1e-8). t_end 100 s: a decay ends at rest or on the stuck
#: rotor's 1/rev response (module docstring: A / s <= 6e-2 measured) well before it; growth from
#: 1.001 x the threshold passes the bound in ~22 s at 1.78 Hz and ~79 s at 1.3 Hz, and the
#: 26-step bisections measured at 1.3-2.5 Hz (bracket ends ~7e-8 from the threshold) never met
#: an UNDECIDED trajectory. bound 4 rad: above any disturbance a threshold search needs
#: (<= 2 rad) and its transients, below the large cycle's lag (xi~ ~ 17 at 1.78 Hz), so a growing
#: trajectory stops early (UNBOUNDED = GROWS). A trajectory takes at most ~27k steps (1.3 Hz,
#: 1.001 x the threshold), well inside max_steps.
THRESHOLD_OPTIONS = ti.IntegrationOptions(t_end=100.0, window=20.0, bound=4.0, n_samples=256, max_steps=200_000)

#: The same with the smoothed sign tanh(v / v_s), v_s = 0.01 rad/s (the model of the
#: differentiable threshold in ``sizing.disturbance``), for comparison. At 1.78 Hz its roll
#: threshold lies 9 % below the exact one at m_db = 0.01, 2.8 % at 0.02, 1.3 % at 0.025, and
#: within 0.6 % of it (either side, both shapes) at m_db >= 0.03.
SMOOTHED_THRESHOLD_OPTIONS = ti.IntegrationOptions(t_end=100.0, window=20.0, sign_smoothing=0.01, bound=4.0,
                                                   n_samples=256, max_steps=200_000)


def _float(x):
    return jnp.asarray(x, dtype=jnp.result_type(float))


def _is_number(x) -> bool:
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool)


class ThresholdOptions(eqx.Module):
    """Settings of a disturbance-threshold search (``disturbance_threshold``, ``basin_map``).

    Attributes:
        lower, upper: the range of disturbance sizes theta_x(0) [rad], 0 < lower < upper
            (dynamic; arrays broadcast with the batch).
        n_bisect: bisection steps (a traced loop count: changing it does not recompile).
        shape: the disturbance shape, 'roll' or 'cycle' (static).
        decay_fraction, grow_factor: the outcome rule's thresholds (dynamic; see ``outcome``).
        edge: also measure the amplitude of the unstable cycle that the bracket's trajectories
            shadow (``DisturbanceThreshold.edge_amplitude``; two more solves with histories;
            static). It needs a narrow bracket: n_bisect >~ 20 for a range ratio upper / lower ~ 5.
        integration: the ``IntegrationOptions`` of every trajectory (default ``THRESHOLD_OPTIONS``:
            exact stick-slip friction; ``SMOOTHED_THRESHOLD_OPTIONS`` for the smoothed sign).

    Immutable; concrete values are checked on construction (ValueError naming the field).
    """

    lower: float = 0.05
    upper: float = 2.0
    n_bisect: int = 8
    shape: str = eqx.field(static=True, default="roll")
    decay_fraction: float = 0.5
    grow_factor: float = 2.0
    edge: bool = eqx.field(static=True, default=False)
    integration: ti.IntegrationOptions = THRESHOLD_OPTIONS

    def __check_init__(self):
        if self.shape not in SHAPES:
            raise ValueError(f"shape: unknown disturbance shape {self.shape!r}; expected one of {', '.join(SHAPES)}")
        n = self.n_bisect
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise ValueError(f"n_bisect: must be an integer >= 0, got {n!r}")
        if not isinstance(self.edge, bool):
            raise ValueError(f"edge: must be True or False, got {self.edge!r}")
        if not isinstance(self.integration, ti.IntegrationOptions):
            raise ValueError(f"integration: expected IntegrationOptions, got {type(self.integration).__name__}")
        for name in ("lower", "upper", "decay_fraction", "grow_factor"):
            value = getattr(self, name)
            if _is_number(value) and not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name}: must be a finite number > 0, got {value!r}")
        if _is_number(self.lower) and _is_number(self.upper) and not self.lower < self.upper:
            raise ValueError(f"upper: the range needs lower < upper, got {self.lower!r} and {self.upper!r}")


#: The settings of ``basin_map``: 26 bisection steps narrow a range ratio of 40 to ~6e-8, which
#: the edge amplitude needs.
BASIN_OPTIONS = ThresholdOptions(n_bisect=26, edge=True)


# --------------------------------------------------------------------------------------------
# Results


class HBThreshold(eqx.Module):
    """The harmonic-balance threshold cycle (see ``hb_threshold`` for which branch it is).

    Attributes (shape ``batch``; NaN where ``exists`` is False):
        theta_x0: roll amplitude of the threshold cycle [rad].
        xi0, phi0: its scaled lag amplitude xi~0 [rad] and phase [rad] (harmonic_balance ansatz).
        lam: its whirl frequency [Hz].
        theta_zc, theta_zs: its pitch amplitudes [rad] (0 for the roll fuselage).
        below_theta_x0: roll amplitude of the next smaller cycle [rad] (a stable small cycle the
            rotor stays on below the threshold), 0 when there is none (the rotor returns to rest).
        large_theta_x0: roll amplitude of the largest cycle [rad] (where the rotor goes above
            the threshold); NaN when HB found none above the threshold cycle.
        n_branches: number of distinct non-trivial HB cycles found.
        exists: whether a threshold cycle was identified.
    """

    theta_x0: jax.Array
    xi0: jax.Array
    phi0: jax.Array
    lam: jax.Array
    theta_zc: jax.Array
    theta_zs: jax.Array
    below_theta_x0: jax.Array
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
        status: a ``results.THRESHOLD`` code.
        outcome_lower, outcome_upper: ``results.OUTCOME`` codes at the final bracket's ends.
        n_undecided: bisection evaluations (ends included) whose outcome was UNDECIDED (counted as
            "did not grow"); > 0 means t_end was short for trajectories that close to threshold.
        n_failed: evaluations that FAILED (counted as "did not grow").
        scale: the scale s of the outcome rule at the threshold [rad] (HB threshold where it
            exists, else NaN: the disturbance size itself was used).
        edge_amplitude: fuselage amplitude [rad] of the unstable (saddle) cycle that the
            trajectories from the bracket's ends shadow before they part (``edge_amplitude``);
            NaN when not computed or when the bracket was too wide for them to linger.
        edge_blocks: number of blocks the amplitude was measured over (0: not measured).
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
    edge_amplitude: jax.Array
    edge_blocks: jax.Array
    shape: str = eqx.field(static=True, default="roll")


class BasinMap(eqx.Module):
    """Outcome over a (disturbance, column) grid; a column is one rotor speed and one m_db.

    Attributes:
        disturbances: disturbance sizes theta_x(0) [rad], shape (n_d,).
        Omega: rotor speed of each column [Hz], shape (n_c,).
        m_db: blade dry-friction coefficient of each column (scaled m_db~, Hz^2), shape (n_c,).
        outcome: ``results.OUTCOME`` code per grid point, shape (n_d, n_c).
        final_amplitude: fuselage amplitude of the final window [rad] (NaN when UNBOUNDED),
            shape (n_d, n_c).
        status: ``results.INTEGRATION`` code per grid point, shape (n_d, n_c).
        threshold: ``DisturbanceThreshold`` per column with the map's shape, with the saddle
            cycle's amplitude (``edge_amplitude``), shape (n_c,).
        hb: ``HBThreshold`` per column, shape (n_c,).
        threshold_relative_difference: threshold.threshold / hb.theta_x0 - 1 (the disturbance
            threshold of the map's shape against HB), shape (n_c,).
        hb_relative_difference: threshold.edge_amplitude / hb.theta_x0 - 1 (the time-domain
            unstable cycle against the HB one: like for like), shape (n_c,).
        hb_applies: |hb_relative_difference| <= HB_AGREEMENT (10 %), shape (n_c,); False where
            either is missing (no HB threshold, no threshold in range, bracket too wide).
        shape: the map's disturbance shape (static).
    """

    disturbances: jax.Array
    Omega: jax.Array
    m_db: jax.Array
    outcome: jax.Array
    final_amplitude: jax.Array
    status: jax.Array
    threshold: DisturbanceThreshold
    hb: HBThreshold
    threshold_relative_difference: jax.Array
    hb_relative_difference: jax.Array
    hb_applies: jax.Array
    shape: str = eqx.field(static=True, default="roll")


# --------------------------------------------------------------------------------------------
# Outcome of one trajectory


def fuselage_amplitude(summary: ti.SimulationSummary):
    """max(theta_x, theta_z amplitude) of the final window [rad] (NaN when UNBOUNDED)."""
    return jnp.maximum(summary.theta_x_amplitude, summary.theta_z_amplitude)


def outcome(summary: ti.SimulationSummary, scale, *, below=0.0, decay_fraction=0.5, grow_factor=2.0):
    """Classify a trajectory: ``OUTCOME_GROWS | DECAYS | UNDECIDED | FAILED`` (int32).

    summary: ``time_integration.simulate`` result (any batch shape); scale: the amplitude s [rad]
    of the threshold cycle (the HB threshold, or the disturbance size); below: the amplitude b
    [rad] of the stable state below it (0: rest; a small stable cycle for the combined damper).
    GROWS: UNBOUNDED, or final fuselage amplitude A >= grow_factor s. DECAYS (to rest or to the
    small cycle): A <= b + decay_fraction (s - b). FAILED: solver failure or NaN status, or a
    non-finite scale. UNDECIDED otherwise (near the threshold cycle at t_end).
    """
    amplitude = fuselage_amplitude(summary)
    status = summary.status
    failed = (status == ti.STATUS_SOLVER_FAILURE) | (status == ti.STATUS_NAN)
    grows = (status == ti.STATUS_UNBOUNDED) | (amplitude >= grow_factor * scale)
    decays = amplitude <= below + decay_fraction * (scale - below)
    code = jnp.where(grows, OUTCOME_GROWS, jnp.where(decays, OUTCOME_DECAYS, OUTCOME_UNDECIDED))
    return jnp.where(failed | ~jnp.isfinite(scale), OUTCOME_FAILED, code).astype(jnp.int32)


# --------------------------------------------------------------------------------------------
# Harmonic-balance threshold and disturbance shapes


#: Damper laws with friction at rest: the rest state is stable at any rotor speed, so the
#: smallest non-trivial cycle is always the unstable threshold.
FRICTION_AT_REST = ("dry_friction", "hydraulic_dry")


def _hb_from_cycles(cycles: hb.LimitCycles, rest_stable) -> HBThreshold:
    b = cycles.branches
    n = cycles.n_branches
    index = jnp.where(rest_stable, 0, jnp.clip(n - 2, 0, None))
    exists = jnp.where(rest_stable, n >= 1, n >= 2)
    pick = lambda v, i: jnp.take_along_axis(v, jnp.clip(i, 0, None)[..., None], axis=-1)[..., 0]
    at = lambda v: jnp.where(exists, pick(v, index), jnp.nan)
    below = jnp.where(exists & (index >= 1), pick(b.theta_x0, index - 1), 0.0)
    large = jnp.where(exists & (n - 1 > index), pick(b.theta_x0, n - 1), jnp.nan)
    return HBThreshold(
        theta_x0=at(b.theta_x0), xi0=at(b.xi0), phi0=at(b.phi0), lam=at(b.lam),
        theta_zc=at(b.theta_zc), theta_zs=at(b.theta_zs),
        below_theta_x0=jnp.where(exists, below, jnp.nan), large_theta_x0=large, n_branches=n, exists=exists,
    )


def rest_is_stable(params: RotorParams, Omega):
    """Whether the rest state is stable: friction at rest in the blades (``FRICTION_AT_REST``),
    or a negative linear growth rate (multiblade, viscous part only) at ``Omega`` [Hz].
    Batched as ``gr_jax.batching`` describes."""
    Omega = _float(Omega)
    if params.blade_damper in FRICTION_AT_REST:
        return jnp.ones(batch_shape(params, Omega=Omega), dtype=bool)
    return growth_rate(linearized(params), Omega) < 0


def hb_threshold(params: RotorParams, Omega, *, options: hb.HBOptions = hb.HBOptions()) -> HBThreshold:
    """The harmonic-balance threshold at rotor speed(s) ``Omega`` [Hz].

    From every branch of ``harmonic_balance.limit_cycles`` (ascending theta_x0). Where the rest
    state is stable (``rest_is_stable``: friction at rest in the blades, or outside the linear
    unstable band) the smallest cycle is the threshold (it exists when one is found; the larger
    one where the rotor goes may be missing where HB's seeds miss it). Where rest is linearly
    unstable (the combined damper is hydraulic below its knee, so a small stable cycle grows out
    of rest) the threshold is the second largest cycle, the one below the large stable cycle
    (it exists when >= 2 cycles are found). Stability of the cycles is not computed: this is the
    alternation stable / unstable of branches ordered by amplitude. ``options`` are those of
    ``limit_cycles`` (``HBOptions``: e.g. more ``seed_amplitudes`` where branches are missed).
    Batches as ``limit_cycles``.
    """
    cycles = hb.limit_cycles(params, _float(Omega), options=options)
    return _hb_from_cycles(cycles, rest_is_stable(params, Omega))


def roll_state(params: RotorParams):
    """Unit roll disturbance: theta_x(0) = 1 rad, everything else at rest."""
    return jnp.zeros(state_size(params), dtype=jnp.result_type(float)).at[params.N].set(1.0)


def cycle_state(params: RotorParams, Omega, cycle: HBThreshold):
    """State of the HB threshold cycle at t = 0 divided by its theta_x0 (theta_x(0) = 1 rad).

    Omega [Hz]; cycle: an unbatched ``HBThreshold`` (or ``LimitCycle``-like: fields theta_x0,
    xi0, phi0, lam, theta_zc, theta_zs). Layout of ``equations_of_motion``; rates in rad/s.
    NaN where the cycle does not exist.
    """
    N = params.N
    arg = TWO_PI * jnp.arange(N) / N + cycle.phi0
    P = _float(Omega) - cycle.lam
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


def _unit_state(params, Omega, cycle, shape):
    if shape == "roll":
        return roll_state(params)
    return cycle_state(params, Omega, cycle)


# --------------------------------------------------------------------------------------------
# Bisection (one column; vmapped over columns: each step is one batched simulate)


def _check(params: RotorParams, options: ThresholdOptions) -> ti.IntegrationOptions:
    """Check the arguments before any work; return the integration options for this rotor.

    ``IntegrationOptions.check_friction`` raises ValueError naming ``stick_band`` or ``method``
    where a friction option does not apply to the rotor. Where ``gear_friction`` is None and the
    gear's friction coefficients are concrete, it is decided here from their values: inside the
    compiled bisection they are traced, and a traced m_dx would count as a possible gear
    friction element (a frictionless gear integrated as one with a zero limit).
    """
    if not isinstance(params, RotorParams):
        raise TypeError(f"params: expected RotorParams, got {type(params).__name__}")
    if not isinstance(options, ThresholdOptions):
        raise TypeError(f"options: expected ThresholdOptions, got {type(options).__name__}")
    integration = options.integration
    integration.check_friction(params)
    if integration.gear_friction is None:
        gear = [params.m_dx] + ([params.m_dz] if params.pitch else [])
        if not any(isinstance(v, jax.core.Tracer) for v in gear):
            integration = dataclasses.replace(integration, gear_friction=any(bool(np.any(np.asarray(v) != 0))
                                                                            for v in gear))
    return integration


def _classify(summary, sizes, hb_scale, hb_below, decay_fraction, grow_factor):
    """``outcome`` with the HB threshold as scale, or the disturbance size where HB has none."""
    have = jnp.isfinite(hb_scale)
    scale = jnp.where(have, hb_scale, sizes)
    below = jnp.where(have, hb_below, 0.0)
    return outcome(summary, scale, below=below, decay_fraction=decay_fraction, grow_factor=grow_factor)


#: Edge tracking: block length [s] (~4 periods of the whirl at lam ~ 1 Hz) and samples per block.
EDGE_BLOCK = 4.0
EDGE_SAMPLES_PER_BLOCK = 128
#: Two trajectories still shadow the same cycle while their block amplitudes agree to this.
EDGE_AGREEMENT = 0.01


def _edge_amplitude(params, Omega, y_unit, lo, hi, options):
    """Amplitude of the saddle cycle between the outcomes, from the bracket's two trajectories.

    Trajectories started just below and just above the threshold both approach the unstable
    limit cycle along its stable manifold and shadow it until their distance, growing at the
    cycle's Floquet rate, parts them. Per block of EDGE_BLOCK s: the fuselage amplitude (peak
    refined) of each; the cycle's amplitude is the median over the blocks after the first (the
    approach) in which the two agree within EDGE_AGREEMENT, and at least two such blocks are
    needed (a bracket of relative width ~1e-6 gives ~15 blocks at 1.78 Hz).
    Returns (amplitude [rad] or NaN, number of blocks used).
    """
    n_blocks = max(int(options.t_end // EDGE_BLOCK), 2)
    m = EDGE_SAMPLES_PER_BLOCK
    ts = jnp.linspace(0.0, n_blocks * EDGE_BLOCK, n_blocks * m + 1)[1:]
    N = params.N

    def blocks(a):
        h = ti.simulate_history(params, Omega, ts, y0=a * y_unit, options=options)
        fus = jnp.abs(h.ys[:, N:N + 1 + int(params.pitch)])
        amp = jnp.max(fus, axis=-1).reshape(n_blocks, m)
        return jax.vmap(ti.peak_amplitude)(amp)

    amp = jax.vmap(blocks)(jnp.stack([lo, hi]))
    a_lo, a_hi = amp[0], amp[1]
    close = jnp.isfinite(a_lo) & jnp.isfinite(a_hi) & (jnp.abs(a_hi / a_lo - 1.0) <= EDGE_AGREEMENT)
    # Only the blocks before the first parting count (after parting they may meet again at rest).
    together = jnp.cumprod(close.astype(jnp.int32)).astype(bool) & (jnp.arange(n_blocks) >= 1)
    n_used = jnp.sum(together).astype(jnp.int32)
    value = jnp.nanmedian(jnp.where(together, 0.5 * (a_lo + a_hi), jnp.nan))
    return jnp.where(n_used >= 2, value, jnp.nan), n_used


def _bisect_column(params, Omega, y_unit, hb_scale, hb_below, lower, upper, decay_fraction, grow_factor,
                   n_bisect, *, options, edge):
    lower, upper = _float(lower), _float(upper)

    # One loop, one simulate per pass (a single diffrax solve in the compiled graph): pass 0 tries
    # the lower end, pass 1 the upper end, the rest bisect the bracket when the ends bracket one.
    def step(i, carry):
        lo, hi, out_lo, out_hi, n_und, n_fail = carry
        bracketed = (out_lo != OUTCOME_GROWS) & (out_hi == OUTCOME_GROWS)
        a = jnp.where(i == 0, lower, jnp.where(i == 1, upper, jnp.sqrt(lo * hi)))  # geometric
        s = ti.simulate(params, Omega, 0.0, y0=a * y_unit, options=options)
        c = _classify(s, a, hb_scale, hb_below, decay_fraction, grow_factor)
        grows = c == OUTCOME_GROWS
        move = (i >= 2) & bracketed  # outside a bracket the loop still runs (vmap) but changes nothing
        out_lo = jnp.where(i == 0, c, jnp.where(move & ~grows, c, out_lo))
        out_hi = jnp.where(i == 1, c, jnp.where(move & grows, c, out_hi))
        lo = jnp.where(move & ~grows, a, lo)
        hi = jnp.where(move & grows, a, hi)
        counted = (i < 2) | move
        n_und = n_und + (counted & (c == OUTCOME_UNDECIDED)).astype(jnp.int32)
        n_fail = n_fail + (counted & (c == OUTCOME_FAILED)).astype(jnp.int32)
        return lo, hi, out_lo, out_hi, n_und, n_fail

    zero = jnp.zeros((), jnp.int32)
    carry = (lower, upper, zero + OUTCOME_FAILED, zero + OUTCOME_FAILED, zero, zero)
    lo, hi, out_lo, out_hi, n_und, n_fail = jax.lax.fori_loop(0, n_bisect + 2, step, carry)
    o_lo, o_hi = out_lo, out_hi

    no_cycle = ~jnp.all(jnp.isfinite(y_unit))
    status = jnp.where(out_lo == OUTCOME_GROWS, THRESHOLD_ALWAYS_GROWS,
                       jnp.where(out_hi == OUTCOME_FAILED, THRESHOLD_FAILED,
                                 jnp.where(out_hi != OUTCOME_GROWS, THRESHOLD_ALWAYS_DECAYS, THRESHOLD_FOUND)))
    status = jnp.where((out_lo == OUTCOME_FAILED) & (out_hi != OUTCOME_GROWS), THRESHOLD_FAILED, status)
    status = jnp.where(no_cycle, THRESHOLD_NO_CYCLE, status).astype(jnp.int32)
    found = status == THRESHOLD_FOUND
    if edge:
        edge_amp, edge_blocks = _edge_amplitude(params, Omega, y_unit, lo, hi, options)
        edge_amp = jnp.where(found, edge_amp, jnp.nan)
        edge_blocks = jnp.where(found, edge_blocks, 0)
    else:
        edge_amp, edge_blocks = jnp.full_like(lo, jnp.nan), jnp.zeros((), jnp.int32)
    return DisturbanceThreshold(
        threshold=jnp.where(found, jnp.sqrt(lo * hi), jnp.nan), lower=lo, upper=hi, status=status,
        outcome_lower=o_lo, outcome_upper=o_hi, n_undecided=n_und, n_failed=n_fail,
        scale=hb_scale, edge_amplitude=edge_amp, edge_blocks=edge_blocks,
    )


@functools.partial(jax.jit, static_argnames=("shape",))
def _column_inputs(params, Omega, hb_result: HBThreshold, shape):
    """Unit disturbance states (n_c, state), outcome scales and below-amplitudes (n_c,) of a flat
    column batch (NaN scale where HB has no threshold: ``outcome`` then uses the disturbance)."""
    def one(p, w, h):
        return (_unit_state(p, w, h, shape), jnp.where(h.exists, h.theta_x0, jnp.nan),
                jnp.where(h.exists, h.below_theta_x0, 0.0))

    return jax.vmap(one)(params, Omega, hb_result)


@functools.partial(jax.jit, static_argnames=("options", "edge"))
def _threshold_core(params, Omega, y_unit, scale, below, lower, upper, decay_fraction, grow_factor, n_bisect, *,
                    options, edge):
    def column(p, w, y, sc, bl, lo, hi):
        return _bisect_column(p, w, y, sc, bl, lo, hi, decay_fraction, grow_factor, n_bisect,
                              options=options, edge=edge)

    return jax.vmap(column)(params, Omega, y_unit, scale, below, lower, upper)


def disturbance_threshold(
    params: RotorParams,
    Omega,
    *,
    options: ThresholdOptions = ThresholdOptions(),
    hb_result: HBThreshold | None = None,
) -> DisturbanceThreshold:
    """The smallest disturbance theta_x(0) [rad] that sends the rotor to the large cycle.

    Bisection (geometric mid-points, ``options.n_bisect`` steps, so the bracket shrinks to
    (upper / lower)^(2^-n_bisect) in ratio) on ``time_integration.simulate`` from
    a * (unit disturbance of ``options.shape``: 'roll' or 'cycle', see the module docstring), with
    the ``outcome`` rule: a disturbance "grows" when its outcome is GROWS; DECAYS, UNDECIDED and
    FAILED count as not growing (UNDECIDED and FAILED are counted in the result).

    Args:
        params: ``RotorParams``, optionally with leading batch axes on its leaves (broadcast with
            Omega, options.lower and options.upper; ``gr_jax.batching``); every column is
            bisected in the same batched solve.
        Omega: rotor speed(s) [Hz].
        options: ``ThresholdOptions`` (range, steps, shape, outcome rule, edge, integration).
        hb_result: the ``hb_threshold`` of these columns, if already computed (it sets the
            outcome scale and, for shape='cycle', the disturbance shape).

    Returns:
        ``DisturbanceThreshold`` with fields of the batch shape; ``status`` a ``results.THRESHOLD``
        code: always_grows / always_decays when the range holds no change of outcome, no_cycle
        for shape='cycle' without an HB threshold cycle, failed when an end's simulation failed.

    Raises ValueError naming ``stick_band`` or ``method`` before any work where a friction option
    of ``options.integration`` does not apply to the rotor (``IntegrationOptions.check_friction``).
    """
    integration = _check(params, options)
    shape = options.shape
    Omega, lower, upper = _float(Omega), _float(options.lower), _float(options.upper)
    if hb_result is None:
        hb_result = hb_threshold(params, Omega)
    bshape = batch_shape(params, Omega=Omega, lower=lower, upper=upper, hb_result=hb_result.theta_x0)
    size = int(np.prod(bshape, dtype=int))
    flat = flatten_params(params, bshape)
    b = lambda x: jnp.broadcast_to(x, bshape).reshape((size,))
    hb_flat = jax.tree_util.tree_map(b, hb_result)
    Omega_flat = b(Omega)
    y_unit, scale, below = _column_inputs(flat, Omega_flat, hb_flat, shape)
    out = _threshold_core(flat, Omega_flat, y_unit, scale, below, b(lower), b(upper), _float(options.decay_fraction),
                          _float(options.grow_factor), jnp.asarray(int(options.n_bisect), jnp.int32),
                          options=integration, edge=bool(options.edge))
    out = unflatten(out, bshape)
    return DisturbanceThreshold(**{f: getattr(out, f) for f in DisturbanceThreshold.__dataclass_fields__
                                   if f != "shape"}, shape=shape)


# --------------------------------------------------------------------------------------------
# Basin maps


@functools.partial(jax.jit, static_argnames=("options",))
def _grid_core(params, Omega, y_unit, scale, below, disturbances, decay_fraction, grow_factor, *, options):
    def point(p, w, y, sc, bl, a):
        s = ti.simulate(p, w, 0.0, y0=a * y, options=options)
        return _classify(s, a, sc, bl, decay_fraction, grow_factor), fuselage_amplitude(s), s.status

    # vmap over columns of a vmap over disturbances: one batched solve of the whole grid.
    column = lambda p, w, y, sc, bl: jax.vmap(lambda a: point(p, w, y, sc, bl, a))(disturbances)
    code, amplitude, status = jax.vmap(column)(params, Omega, y_unit, scale, below)
    return code.T, amplitude.T, status.T


def _columns(params: RotorParams, Omega, m_db):
    """Column batch: params with leading axis n_c (m_db replaced when given), Omega (n_c,)."""
    if jnp.ndim(params.P_x) != 0:
        raise ValueError("params: basin_map takes one rotor (scalar coefficients); give the columns through Omega / m_db")
    Omega = jnp.atleast_1d(_float(Omega))
    if Omega.ndim != 1:
        raise ValueError(f"Omega: expected a scalar or a 1-D array of column values, got shape {tuple(Omega.shape)}")
    if m_db is None:
        n = Omega.shape[0]
        batch = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (n,) + jnp.shape(x)), params)
        return batch, Omega, jnp.broadcast_to(params.m_db[0], (n,))
    if not params.uses("m_db"):
        raise ValueError(f"m_db: blade_damper={params.blade_damper!r} does not use m_db; map over Omega instead")
    m_db = jnp.atleast_1d(_float(m_db))
    if m_db.ndim != 1:
        raise ValueError(f"m_db: expected a scalar or a 1-D array of column values, got shape {tuple(m_db.shape)}")
    try:
        n = int(np.broadcast_shapes(m_db.shape, Omega.shape)[0])
    except ValueError:
        raise ValueError(f"m_db: shape {tuple(m_db.shape)} does not broadcast with Omega's {tuple(Omega.shape)}") from None
    Omega, m_db = jnp.broadcast_to(Omega, (n,)), jnp.broadcast_to(m_db, (n,))
    batch = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (n,) + jnp.shape(x)), params)
    batch = eqx.tree_at(lambda p: p.m_db, batch, jnp.broadcast_to(m_db[:, None], (n, params.N)))
    return batch, Omega, m_db


def basin_map(
    params: RotorParams,
    disturbances,
    *,
    Omega,
    m_db=None,
    options: ThresholdOptions = BASIN_OPTIONS,
) -> BasinMap:
    """Outcome of time integration over (disturbance size, rotor speed) or (size, m_db).

    Args:
        params: one rotor (``RotorParams`` without batch axes).
        disturbances: disturbance sizes theta_x(0) [rad], 1-D.
        Omega: rotor speed [Hz], a scalar or one per column (1-D).
        m_db: blade dry-friction coefficient m_db~ [Hz^2], None (keep params') or one per column
            (1-D; broadcast with Omega). Needs a damper law that uses m_db.
        options: ``ThresholdOptions`` of the map (its shape, integration and outcome rule) and of
            the per-column threshold bisection (``disturbance_threshold``, always with
            ``edge=True``); the default ``BASIN_OPTIONS`` takes 26 steps, which narrow a range
            ratio of 40 to ~6e-8, as the edge amplitude needs.

    Returns a ``BasinMap``: the grid outcome is one batched solve of every point; each bisection
    step is one batched solve of every column. Harmonic balance "applies" in a column when the
    amplitude of the time-domain unstable cycle (the edge amplitude, whichever the disturbance
    shape) is within ``HB_AGREEMENT`` (10 %) of the HB threshold cycle. The disturbance threshold
    itself is not the criterion: it depends on the shape of the disturbance (docs/thresholds.md).
    """
    integration = _check(params, options)
    shape = options.shape
    disturbances = _float(disturbances)
    if disturbances.ndim != 1:
        raise ValueError(f"disturbances: expected a 1-D array of sizes [rad], got shape {tuple(disturbances.shape)}")
    batch, Omega_c, m_db_c = _columns(params, Omega, m_db)
    hb_result = hb_threshold(batch, Omega_c)
    y_unit, scale, below = _column_inputs(batch, Omega_c, hb_result, shape)
    code, amplitude, status = _grid_core(batch, Omega_c, y_unit, scale, below, disturbances,
                                         _float(options.decay_fraction), _float(options.grow_factor),
                                         options=integration)
    threshold = disturbance_threshold(batch, Omega_c, options=dataclasses.replace(options, edge=True),
                                      hb_result=hb_result)
    rel_threshold = threshold.threshold / hb_result.theta_x0 - 1.0
    rel = threshold.edge_amplitude / hb_result.theta_x0 - 1.0
    applies = jnp.isfinite(rel) & (jnp.abs(rel) <= HB_AGREEMENT)
    return BasinMap(disturbances=disturbances, Omega=Omega_c, m_db=m_db_c, outcome=code,
                    final_amplitude=amplitude, status=status, threshold=threshold, hb=hb_result,
                    threshold_relative_difference=rel_threshold, hb_relative_difference=rel,
                    hb_applies=applies, shape=shape)
