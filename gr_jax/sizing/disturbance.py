"""A differentiable roll-disturbance threshold from time integration, for damper sizing.

``roll_disturbance_threshold(params, Omega)`` is the smallest roll disturbance theta_x(0) = a
[rad] (everything else at rest: ``analyses.thresholds.roll_state``, the paper's Figs. 11-13) that
sends a rotor with friction in the blade dampers to the large limit cycle, judged by time
integration, as a smooth function of every float leaf of ``RotorParams`` (m_db, m_hx, n_x, ...)
and of the rotor speed Omega [Hz]. It is meant as the sizing constraint "the rotor is safe
against a roll disturbance up to 0.3 rad at 1.78 Hz": threshold(params, 1.78) >= 0.3.

Surrogate for the gradient, exact model for the check
-----------------------------------------------------
The model integrated here is a SURROGATE: the friction sign is smoothed, tanh(v / v_s) with
v_s = 0.01 rad/s, and the step is constant, so that the threshold is a smooth function of the
design and the optimiser gets a gradient. Exact dry friction (stick and slip,
``models.stick_slip``) is not differentiable in this sense (a blade sticks or slips; adaptive
steps are accepted or rejected). The sizing run (``sizing.driver``) therefore uses this function
only to drive the optimiser, and judges the constraint with the exact model:
``sizing.checks.exact_threshold_check`` bisects on the outcome of adaptive time integration with
stick and slip (``analyses.thresholds.disturbance_threshold`` with ``THRESHOLD_OPTIONS``) at the
optimum, and where the two disagree by more than ``checks.EXACT_TOLERANCE`` the driver corrects
the optimum on the exact model (see ``sizing.driver``). Both numbers are recorded, each with the
friction model that gave it (``friction_attributes``).

Measured at 1.78 Hz (preset with dry friction, m_hx = 0.5; surrogate a_T with
``DISTURBANCE_OPTIONS``; exact: bisection with stick and slip, brackets < 2.2e-7 relative):

    m_db         0.01      0.02      0.0237322  0.0239695  0.025     0.03      0.05
    surrogate    0.08723   0.22808   0.29541    0.29999    0.32035   0.42690   1.06488
    exact        0.09584   0.23461   0.30044    0.30488    0.32460   0.42778   1.06215
    exact/sur.   +9.9 %    +2.9 %    +1.70 %    +1.63 %    +1.3 %    +0.2 %    -0.26 %

The difference is the smoothing, first order in v_s: at m_db = 0.025, v_s = 0.002 moves the
smoothed threshold from 0.3204 to 0.3237, and the linear extrapolation to v_s = 0 gives 0.3245
against the exact 0.3246; the surrogate's constant step and horizon add 4e-5 there and up to 8e-4
at m_db = 0.05 (below). Up to
m_db ~0.03 the smoothed damper (whose force m_db tanh(v / v_s) stays below the friction limit at
rates < v_s) is the weaker one and the surrogate threshold the lower, so a surrogate optimum is
conservative there; at m_db = 0.05 the surrogate is 0.26 % optimistic. The difference exceeds
the check's 0.2 % tolerance band (``checks.EXACT_TOLERANCE``) everywhere but near m_db = 0.03,
which is why the exact model judges the optimum. The surrogate's gradient carries the exact threshold: between the two
optima of ``sweeps/size_mdb_disturbance.yaml`` above (m_db = 0.0239695 with the surrogate alone,
0.0237322 after the correction on the exact model) the exact threshold rises by 18.75 rad per
unit m_db, the surrogate's implicit gradient is 19.3 (-3 %).

Formulation
-----------
Response. Integrate the rotating-frame equations (``time_integration.simulate_history``) with a
CONSTANT step (Tsit5, dt) and a smoothed sign tanh(v / v_s) from y0 = a * roll_state to the
horizon T, and measure the roll response over the final window [T - W, T]:

    A_T(a, p, Omega) = sqrt(2) * RMS(theta_x)   (trapezoid rule over the window's n samples)

(the amplitude of a sinusoid). With a constant step every operation of the solve is a smooth
function of (a, p, Omega): no accepted/rejected steps, no exact sign. A trajectory that passes
``options.bound`` stops there (diffrax Event) and counts as growing.

Decision function. G(a) = log A_T(a) - log a, negative when the disturbance has died out by T,
positive when it has grown to the large cycle. The finite-horizon threshold a_T solves G = 0
(the forward solve uses the equivalent F = A_T / a - 1, which is finite where G is -inf).
Why a_T converges to the true threshold a*: from a* the trajectory runs onto the saddle
(unstable) limit cycle along its stable manifold; one started at a* (1 + d) leaves that cycle
after a time ~ -ln|d| / mu (mu: the cycle's Floquet rate) and either decays or grows. So the
outcome at T changes within |a / a* - 1| ~ exp(-mu T) of a*, and a_T - a* = O(exp(-mu T)).
Measured with ``DISTURBANCE_OPTIONS`` but t_end = T (m_db = 0.025; a_T(T) / a_T(60 s) - 1):

    T [s]     20       25       30       35       40       50
    1.4 Hz    2.9e-3   6.9e-4   1.6e-4   3.8e-5   9.4e-6   4.9e-7    (mu ~ 0.29 /s, the slowest)
    1.78 Hz   3.4e-5   2.5e-6   1.4e-7   1.2e-8   6.7e-10  3.3e-12   (mu ~ 0.54 /s)
    2.2 Hz    6.5e-5   4.0e-6   2.6e-7   1.5e-8   9.0e-10  2.9e-12
    2.5 Hz    3.1e-3   6.2e-4   2.5e-5   2.0e-6   1.2e-7   1.0e-9

(a_T = 0.25168, 0.32035, 0.48409, 1.30138 at T = 40). The same factor exp(mu T) makes F steep:
at T = 40 s, 1.78 Hz, A_T / a - 1 goes from -0.35 to +0.43 across a relative change of a of
2e-9 (linear within it to ~1 %); the root finder below is built for that.

Choice of dt, T, W (``DISTURBANCE_OPTIONS``):
- dt = 0.01 s. Relative change of a_T from dt = 0.01 to 0.005 s (T = 60 s): -5.0e-5 at 1.78 Hz,
  1.0e-4 at 1.4 Hz, 4.2e-4 at 2.2 Hz, 2.7e-3 at 2.5 Hz (the larger the threshold, the faster
  the blade motion through the smoothed sign), 8e-4 at m_db = 0.05 and 2e-5 at m_db = 0.015
  (1.78 Hz). At 1.78 Hz, m_db = 0.025, a_T = 0.3203475 is 4.3e-5 below the adaptive bisection
  on the same smoothed model (``thresholds.disturbance_threshold`` with
  ``SMOOTHED_THRESHOLD_OPTIONS``: 0.3203613), which dt = 0.0025 s reproduces to 1e-7.
  These are well below the effect of the sign smoothing itself (v_s = 0.01 -> 0.002 moves the
  threshold by 1 %, docs/thresholds.md). Give options with dt = 0.005 s (twice the cost) for
  ~6x less.
- Stiffness: a stuck dry-friction blade's rate relaxes at lambda = m_db (2 pi)^2 / (v_s (1 -
  eps1 eps2)) (130 /s at m_db = 0.025; ``stiffness`` returns dt lambda). Tsit5 is stable for
  dt lambda < 3.51; above ``STIFFNESS_LIMIT`` = 3.0 (m_db > 0.057 at the preset with dt = 0.01,
  v_s = 0.01) the status is FAILED rather than an unstable solve: give a smaller dt there. Below
  it the accuracy degrades with dt lambda, and so does the rounding noise of A_T: the threshold
  is reproducible to ~1e-15 at dt lambda = 1.3 (m_db 0.025), ~1e-11 at 1.8-2.1 (m_db 0.035-0.04),
  ~1e-10 at 2.6 (m_db 0.05) (the gradient, the exact derivative of the discrete map, is smooth).
- T = 40 s: the truncation a_T - a* (table above) is below the dt error at every point measured.
- W = 4 s (about four periods of the ~1 Hz whirl), 65 samples (16 per second).
- v_s = 0.01 rad/s, as ``thresholds.SMOOTHED_THRESHOLD_OPTIONS`` (the exact-friction
  ``THRESHOLD_OPTIONS`` judge the result, see above); bound 10 rad (above every disturbance
  searched, below the large cycle: a growing trajectory stops early).

Forward solve (no derivative is taken through it). Rounds of K trajectories, one vmapped solve
each: round 0 spans [lower, upper] geometrically (ends included) and finds the first size that
grows; later rounds are multisection (K points spaced geometrically inside the bracket: it
shrinks by K + 1 in log) until both ends lie on the nearly linear part of F (|F| <= 0.5), then
"vectorised secant" rounds (K points clustered geometrically around the secant root of the
bracket, the largest offset half way to each end, the smallest ~xtol / 4: a good secant estimate
converges in one or two rounds; a clustered round that shrinks the bracket less than
multisection would is followed by a multisection round). Stops when the bracket is narrower than
xtol (1e-13) relative; the value is the secant root of that bracket. Multisection alone reaches
xtol from [0.05, 2] in 11 rounds (at worst, alternating, 17), below ``max_rounds`` = 24.
Measured from [0.05, 2]: 8 rounds at 1.4 Hz, 10 at 1.78 and 2.2 Hz, 12 at 2.5 Hz, 11 at
m_db = 0.05. Non-finite responses (the trajectory passed the bound) count as "grows"; a solver
failure or a NaN (non-finite input) makes the status FAILED.

Gradient (implicit function theorem). At the root, d a_T / d p = -G_p / G_a =
A_p / (A_T / a - A_a), with (A_a, A_p, A_omega) from ONE reverse-mode pass through diffrax for the
single trajectory at a_T: ``simulate_history`` calls ``diffeqsolve`` with its default adjoint,
``diffrax.RecursiveCheckpointAdjoint`` (discretise-then-optimise: the exact derivative of the
constant-step solve, checkpointed). ``jax.custom_vjp`` keeps the root finder out of the
differentiation. Forward mode (jax.jvp / jacfwd) is not supported (custom_vjp; and diffrax's
checkpointed adjoint is reverse-only).

No bracket: if even ``lower`` grows, status ALWAYS_GROWS and threshold = lower; if not even
``upper`` grows, ALWAYS_DECAYS and threshold = upper; FAILED: threshold NaN. In all three the
gradient with respect to params and Omega is exactly 0 (the value is the range end: its
derivative with respect to that end is 1). Gradients are never NaN.

Status codes are those of ``results.THRESHOLD`` (found 0, always_decays 1, always_grows 2,
failed 4).

Fine structure in Omega: a_T(Omega) is smooth but wiggles on a scale of ~1e-3 Hz (the rotor's
phase at T moves by 2 pi T = 250 rad per Hz): at 1.78 Hz a central difference of step h in Omega
is off by 2.4e4 h^2 relative (2.4e-6 at h = 1e-5 Hz). The implicit gradient is the exact one;
the sizing examples hold Omega fixed (operating points), where this does not enter.

Cost (2 shared CPU cores; T = 40 s, K = 16, 1.78 Hz, m_db 0.025, [0.05, 2]; medians of 5):
the value 0.69 s, value and gradient 0.84 s (compilation 2.8 s and 6.9 s).
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..analyses import thresholds as th
from ..analyses import time_integration as ti
from ..parameters import RotorParams
from ..results import THRESHOLD

TWO_PI = 2.0 * math.pi

#: Integration options of the threshold (see the module docstring for the measurements behind
#: every number): constant step dt = 0.01 s with Tsit5, horizon T = t_end = 40 s, response window
#: W = 4 s sampled at 65 points, sign smoothing 0.01 rad/s, bound 10 rad.
DISTURBANCE_OPTIONS = ti.IntegrationOptions(t_end=40.0, window=4.0, method="tsit5", dt=0.01, sign_smoothing=0.01,
                                            bound=10.0, n_samples=65, max_steps=4_100)

STATUS_FOUND = THRESHOLD.found
STATUS_ALWAYS_DECAYS = THRESHOLD.always_decays
STATUS_ALWAYS_GROWS = THRESHOLD.always_grows
STATUS_FAILED = THRESHOLD.failed
_SEARCHING = -1

#: Largest dt * lambda of a stuck friction damper accepted (Tsit5's real stability limit is 3.51).
STIFFNESS_LIMIT = 3.0

#: Root-finder defaults: trajectories per round, most rounds, relative bracket width that ends
#: the search, |A/a - 1| at both ends below which the rounds cluster around the secant root.
DEFAULT_K = 16
DEFAULT_MAX_ROUNDS = 24
DEFAULT_XTOL = 1e-13
SECANT_SWITCH = 0.5


class RollThreshold(NamedTuple):
    """Result of ``roll_disturbance_threshold`` (shape of Omega).

    threshold: the finite-horizon threshold a_T [rad of theta_x(0)] (FOUND); ``lower`` for
        ALWAYS_GROWS, ``upper`` for ALWAYS_DECAYS, NaN for FAILED. Differentiable (custom VJP).
    status: int32 code (``results.THRESHOLD``).
    bracket_lower, bracket_upper: the final bracket [rad] (diagnostic; no derivative).
    n_solves: trajectories integrated by the forward search (diagnostic).
    """

    threshold: jax.Array
    status: jax.Array
    bracket_lower: jax.Array
    bracket_upper: jax.Array
    n_solves: jax.Array


class _Config(NamedTuple):
    options: ti.IntegrationOptions
    K: int
    max_rounds: int
    xtol: float
    switch: float


def _float(x):
    return jnp.asarray(x, dtype=jnp.result_type(float))


def window_times(options: ti.IntegrationOptions) -> np.ndarray:
    """Sample times [s] of the response window [t_end - window, t_end] (both ends included)."""
    s = np.arange(options.n_samples) / (options.n_samples - 1)
    return options.t_end - options.window * (1.0 - s)


def _trapezoid_weights(n: int) -> np.ndarray:
    w = np.ones(n)
    w[0] = w[-1] = 0.5
    return w / w.sum()


@functools.partial(jax.jit, static_argnames=("options",))
def roll_response(params: RotorParams, Omega, a, ts, options: ti.IntegrationOptions):
    """A_T = sqrt(2) * RMS of theta_x over the window ``ts`` (trapezoid) from theta_x(0) = a.

    Returns (A_T [rad], ``TimeHistory.status``). A_T is inf when the trajectory passed the bound
    (the samples after the stop are inf). Smooth in (a, params, Omega) with a constant step.
    Jitted so that ``ts`` is always traced inside (``simulate_history`` checks concrete times
    with ``float(ts[-1])``, which fails on a concrete array under someone else's trace).
    """
    h = ti.simulate_history(params, Omega, ts, y0=a * th.roll_state(params), options=options)
    weights = _trapezoid_weights(ts.shape[0])
    return jnp.sqrt(2.0 * jnp.sum(weights * h.theta_x**2)), h.status


def friction_attributes(options: ti.IntegrationOptions) -> dict:
    """Which friction model and integrator gave a number, as attributes for the sizing file.

    ``friction``: 'smoothed' (tanh(v / v_s); ``sign_smoothing`` = v_s [rad/s]) or 'stick_slip'
    (exact dry friction; ``stick_band`` = eta [rad/s]); ``method``; ``dt`` [s] for a constant step
    or ``rtol`` for adaptive stepping; ``t_end`` [s], the horizon.
    """
    if options.sign_smoothing is not None:
        out = {"friction": "smoothed", "sign_smoothing": float(options.sign_smoothing)}
    else:
        band = ti.DEFAULT_STICK_BAND if options.stick_band is None else options.stick_band
        out = {"friction": "stick_slip", "stick_band": float(band)}
    out["method"] = options.method
    if options.dt is None:
        out["rtol"] = float(ti._DEFAULT_RTOL if options.rtol is None else options.rtol)
    else:
        out["dt"] = float(options.dt)
    out["t_end"] = float(options.t_end)
    return out


def stiffness(params: RotorParams, options: ti.IntegrationOptions):
    """dt * lambda of a stuck friction damper (blade m_db or gear m_dx, m_dz) for the smoothed sign.

    lambda = m (2 pi)^2 / (v_s (1 - eps1 eps)) [1/s]: the slope of m tanh(v / v_s) at v = 0, with
    the blade mass-matrix factor 1 / (1 - eps1 eps2) (eps = max(eps2, eps3) with pitch).
    """
    m = jnp.zeros(())
    if params.blade_damper in ("dry_friction", "hydraulic_dry"):
        m = jnp.maximum(m, jnp.max(params.m_db))
    m = jnp.maximum(m, params.m_dx)
    eps = params.eps2
    if params.pitch:
        m = jnp.maximum(m, params.m_dz)
        eps = jnp.maximum(eps, params.eps3)
    factor = 1.0 - jnp.max(params.eps1, axis=-1) * eps
    z = options.dt * TWO_PI**2 * m / (options.sign_smoothing * jnp.where(factor > 0, factor, 1.0))
    return jnp.where(factor > 0, z, jnp.inf)


# --------------------------------------------------------------------------------------------
# Forward search (never differentiated)


def _secant(lo, hi, f_lo, f_hi):
    """Root of the line through (lo, f_lo), (hi, f_hi), inside [lo, hi]; the geometric mid-point
    when either value is not finite."""
    finite = jnp.isfinite(f_lo) & jnp.isfinite(f_hi) & (f_hi > f_lo)
    c = lo - f_lo * (hi - lo) / jnp.where(finite, f_hi - f_lo, 1.0)
    return jnp.where(finite, jnp.clip(c, lo, hi), jnp.sqrt(lo * hi))


def _round_points(it, lo, hi, f_lo, f_hi, lower, upper, cfg: _Config, cluster_ok=True):
    """The K sizes of a round, ascending (round 0: [lower, upper]; then inside (lo, hi)).

    Clustered around the secant root where both ends are on the nearly linear part of F and
    ``cluster_ok`` (the previous clustered round, if any, shrank the bracket at least as much as
    multisection would have); multisection otherwise."""
    K = cfg.K
    j = jnp.arange(K)
    # Round 0: K points from lower to upper, geometric, ends included.
    first = lower * (upper / lower) ** (j / (K - 1))
    # Multisection: K points geometric strictly inside the bracket.
    multi = lo * (hi / lo) ** ((j + 1) / (K + 1))
    # Clustered round: the secant root c and geometric offsets toward each end, the largest half
    # way to the end, the smallest ~xtol c / 4 (ratio q <= 1/2 per step).
    c = _secant(lo, hi, f_lo, f_hi)
    n_left = (K - 1) // 2
    n_right = K - 1 - n_left
    tiny = 0.25 * cfg.xtol * c

    def offsets(d, n):
        d = jnp.maximum(d, tiny)
        q = jnp.clip((tiny / d) ** (1.0 / n), 1e-6, 0.5)
        return d * q ** jnp.arange(1, n + 1)

    left = c - offsets(c - lo, n_left)            # offsets decrease: ascending toward c
    right = c + offsets(hi - c, n_right)[::-1]    # ascending away from c
    clustered = jnp.clip(jnp.concatenate([left, c[None], right]), lo, hi)
    near_linear = (jnp.isfinite(f_lo) & jnp.isfinite(f_hi) & (jnp.abs(f_lo) <= cfg.switch)
                   & (jnp.abs(f_hi) <= cfg.switch))
    use_cluster = near_linear & cluster_ok
    inner = jnp.where(use_cluster, clustered, multi)
    return jnp.where(it == 0, first, inner), use_cluster & (it > 0)


def _search(params, Omega, lower, upper, ts, cfg: _Config):
    """Forward search: (threshold, status, bracket_lower, bracket_upper, n_solves)."""
    options = cfg.options
    K = cfg.K
    dtype = jnp.result_type(float)
    z = stiffness(params, options)
    valid = (jnp.isfinite(lower) & jnp.isfinite(upper) & (lower > 0) & (upper > lower)
             & jnp.isfinite(Omega) & (z <= STIFFNESS_LIMIT))
    safe_lower = jnp.where(valid, lower, 1.0)
    safe_upper = jnp.where(valid, upper, 2.0)

    def evaluate(points):
        amp, status = jax.vmap(lambda a: roll_response(params, Omega, a, ts, options))(points)
        f = amp / points - 1.0
        failed = (status == ti.STATUS_SOLVER_FAILURE) | (status == ti.STATUS_NAN)
        grows = (status == ti.STATUS_UNBOUNDED) | ~(f < 0.0)
        return jnp.where(status == ti.STATUS_UNBOUNDED, jnp.inf, f), grows, jnp.any(failed)

    def cond(carry):
        it, status = carry[0], carry[1]
        return (status == _SEARCHING) & (it < cfg.max_rounds)

    def body(carry):
        it, status, lo, hi, f_lo, f_hi, n, cluster_ok = carry
        points, clustered = _round_points(it, lo, hi, f_lo, f_hi, safe_lower, safe_upper, cfg, cluster_ok)
        f, grows, failed = evaluate(points)
        # Round 0: the points themselves; later rounds: the bracket's ends around them.
        pts = jnp.concatenate([lo[None], points, hi[None]])
        fs = jnp.concatenate([f_lo[None], f, f_hi[None]])
        gs = jnp.concatenate([jnp.zeros(1, bool), grows, jnp.ones(1, bool)])
        first_round = it == 0
        gs = jnp.where(first_round, jnp.concatenate([grows[:1], grows, jnp.ones(1, bool)]), gs)
        i = jnp.argmax(gs)  # first size that grows
        i = jnp.where(first_round, jnp.maximum(i, 2), jnp.maximum(i, 1))
        new_lo, new_hi, new_f_lo, new_f_hi = pts[i - 1], pts[i], fs[i - 1], fs[i]
        converged = new_hi - new_lo <= cfg.xtol * new_lo
        new_status = jnp.where(converged, STATUS_FOUND, _SEARCHING)
        new_status = jnp.where(first_round & grows[0], STATUS_ALWAYS_GROWS, new_status)
        new_status = jnp.where(first_round & ~jnp.any(grows), STATUS_ALWAYS_DECAYS, new_status)
        new_status = jnp.where(failed, STATUS_FAILED, new_status)
        # A clustered round that shrank the bracket less than multisection (K + 1 in log) is not
        # repeated next round: with a poor secant estimate (noise, curvature) the search falls
        # back to multisection instead of halving.
        shrink = jnp.log1p((hi - lo) / lo) / jnp.maximum(jnp.log1p((new_hi - new_lo) / new_lo), 1e-300)
        cluster_ok = ~clustered | (shrink >= K + 1)
        return it + 1, new_status.astype(jnp.int32), new_lo, new_hi, new_f_lo, new_f_hi, n + K, cluster_ok

    nan = jnp.asarray(jnp.nan, dtype)
    init = (jnp.zeros((), jnp.int32), jnp.where(valid, _SEARCHING, STATUS_FAILED).astype(jnp.int32),
            safe_lower, safe_upper, nan, nan, jnp.zeros((), jnp.int32), jnp.ones((), bool))
    _, status, lo, hi, f_lo, f_hi, n, _ = jax.lax.while_loop(cond, body, init)
    status = jnp.where(status == _SEARCHING, STATUS_FAILED, status)  # max_rounds without convergence
    value = jnp.where(status == STATUS_FOUND, _secant(lo, hi, f_lo, f_hi),
                      jnp.where(status == STATUS_ALWAYS_GROWS, lower,
                                jnp.where(status == STATUS_ALWAYS_DECAYS, upper, jnp.nan)))
    return value.astype(dtype), status, lo, hi, n


# --------------------------------------------------------------------------------------------
# Implicit gradient


@functools.partial(jax.custom_vjp, nondiff_argnums=(5,))
def _threshold(params, Omega, lower, upper, ts, cfg):
    return _search(params, Omega, lower, upper, ts, cfg)


def _threshold_fwd(params, Omega, lower, upper, ts, cfg):
    out = _search(params, Omega, lower, upper, ts, cfg)
    return out, (params, Omega, ts, out[0], out[1])


def _threshold_bwd(cfg, residuals, cotangents):
    params, Omega, ts, value, status = residuals
    ct = cotangents[0]
    found = status == STATUS_FOUND
    # Differentiate at a finite point whatever the status (the result is discarded unless found).
    a = jnp.where(found, value, 1.0)
    amp_of = lambda a_, p_, w_: roll_response(p_, w_, a_, ts, cfg.options)[0]  # noqa: E731
    amp, vjp = jax.vjp(amp_of, a, params, Omega)
    amp_a, amp_p, amp_w = vjp(jnp.ones_like(amp))
    # da/dx = A_x / (A / a - A_a) at the root (-G_x / G_a with G = log A - log a).
    denom = amp / a - amp_a
    ok = found & jnp.isfinite(denom) & (denom != 0)
    scale = jnp.where(ok, ct / jnp.where(ok, denom, 1.0), 0.0)
    safe = lambda g: jnp.where(ok, scale * jnp.where(ok, g, 0.0), 0.0)  # noqa: E731
    ct_params = jax.tree_util.tree_map(safe, amp_p)
    ct_omega = safe(amp_w)
    ct_lower = jnp.where(status == STATUS_ALWAYS_GROWS, ct, 0.0)
    ct_upper = jnp.where(status == STATUS_ALWAYS_DECAYS, ct, 0.0)
    return ct_params, ct_omega, ct_lower, ct_upper, jnp.zeros_like(ts)


_threshold.defvjp(_threshold_fwd, _threshold_bwd)


@functools.lru_cache(maxsize=None)
def _compiled(cfg: _Config, batched: bool):
    def one(params, Omega, lower, upper, ts):
        return _threshold(params, Omega, lower, upper, ts, cfg)

    if batched:
        one = jax.vmap(one, in_axes=(None, 0, 0, 0, None))
    return jax.jit(one)


# --------------------------------------------------------------------------------------------
# Public entry point


def _check(params, options, K, max_rounds, xtol):
    if not isinstance(params, RotorParams):
        raise TypeError(f"params: expected RotorParams, got {type(params).__name__}")
    if jnp.ndim(params.P_x) != 0:
        raise ValueError(f"params: expected one rotor (scalar coefficients), got P_x of shape {jnp.shape(params.P_x)}; "
                         f"give several operating points through Omega, or map batches of params with jax.vmap")
    if not isinstance(options, ti.IntegrationOptions):
        raise TypeError(f"options: expected IntegrationOptions, got {type(options).__name__}")
    if options.dt is None:
        raise ValueError("options: the threshold needs a constant step dt (adaptive stepping is not smooth in the "
                         "parameters); use DISTURBANCE_OPTIONS or give dt")
    if options.sign_smoothing is None:
        raise ValueError("options: the threshold needs a smoothed sign (sign_smoothing > 0); the exact sign is not "
                         "differentiable")
    if isinstance(K, bool) or not isinstance(K, (int, np.integer)) or K < 3:
        raise ValueError(f"K: must be an integer >= 3, got {K!r}")
    if isinstance(max_rounds, bool) or not isinstance(max_rounds, (int, np.integer)) or max_rounds < 1:
        raise ValueError(f"max_rounds: must be an integer >= 1, got {max_rounds!r}")
    if not isinstance(xtol, (int, float)) or not (0 < xtol < 1):
        raise ValueError(f"xtol: must be a number in (0, 1), got {xtol!r}")


def roll_disturbance_threshold(
    params: RotorParams,
    Omega,
    *,
    lower=0.05,
    upper=2.0,
    options: ti.IntegrationOptions = DISTURBANCE_OPTIONS,
    K: int = DEFAULT_K,
    max_rounds: int = DEFAULT_MAX_ROUNDS,
    xtol: float = DEFAULT_XTOL,
) -> RollThreshold:
    """Smallest roll disturbance theta_x(0) [rad] that grows to the large cycle, differentiably.

    Args:
        params: one rotor (``RotorParams`` without batch axes), any damper law; meant for
            friction in the blades (e.g. ``tang_dowell_1986(blade_damper='dry_friction', m_db=...)``,
            sigma = 0), where rest is stable and a threshold exists.
        Omega: rotor speed [Hz]: a scalar, or a 1-D array of operating points (one vmapped search).
        lower, upper: range of disturbance sizes searched [rad], 0 < lower < upper (scalars or
            the shape of Omega).
        options: ``IntegrationOptions`` with a constant step ``dt`` and ``sign_smoothing`` (static);
            t_end is the horizon T, window / n_samples the response window. Default
            ``DISTURBANCE_OPTIONS``.
        K: trajectories per round (one vmapped solve each; static).
        max_rounds: most rounds (static); FAILED if the bracket is not narrower than xtol by then.
        xtol: relative width of the final bracket (static).

    Returns a ``RollThreshold``. ``threshold`` is differentiable with ``jax.grad`` / ``jax.vjp``
    with respect to params, Omega, lower and upper (implicit function theorem, see the module
    docstring), under ``jax.jit`` and ``jax.vmap``; reverse mode only.
    """
    _check(params, options, K, max_rounds, xtol)
    Omega = _float(Omega)
    if Omega.ndim > 1:
        raise ValueError(f"Omega: expected a scalar or a 1-D array of operating points, got shape {tuple(Omega.shape)}")
    for name, value in (("lower", lower), ("upper", upper)):
        if not isinstance(value, jax.core.Tracer) and np.ndim(value) == 0 and not (np.isfinite(value) and value > 0):
            raise ValueError(f"{name}: must be a finite number > 0, got {value!r}")
    if (not isinstance(lower, jax.core.Tracer) and not isinstance(upper, jax.core.Tracer)
            and np.ndim(lower) == 0 and np.ndim(upper) == 0 and not float(lower) < float(upper)):
        raise ValueError(f"lower, upper: need lower < upper, got {lower!r} and {upper!r}")
    lower, upper = _float(lower), _float(upper)
    cfg = _Config(options=options, K=int(K), max_rounds=int(max_rounds), xtol=float(xtol), switch=SECANT_SWITCH)
    ts = jnp.asarray(window_times(options))
    if Omega.ndim == 0:
        if lower.ndim or upper.ndim:
            raise ValueError("lower, upper: must be scalars for a scalar Omega")
        out = _compiled(cfg, False)(params, Omega, lower, upper, ts)
    else:
        lower, upper = jnp.broadcast_to(lower, Omega.shape), jnp.broadcast_to(upper, Omega.shape)
        out = _compiled(cfg, True)(params, Omega, lower, upper, ts)
    return RollThreshold(*out)
