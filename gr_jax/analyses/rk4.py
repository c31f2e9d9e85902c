"""Classical RK4 with a constant step: the one stepper of gr_jax's constant-step integrations.

``rk4_step`` is the scheme on any pytree state. The rotor's equations are stepped by it in
component form, with the stage function ``RotorStages``: ``solve`` / ``solve_batch`` integrate
the trajectories of ``time_integration.simulate`` and ``simulate_history`` for ``method="rk4"``,
and ``lyapunov.largest_lyapunov`` steps the state and its tangent (``rotor_tangent_step``: the
tangent by ``jax.jvp`` through the same stage function); ``lyapunov.lyapunov_exponent`` steps a
generic right-hand side with ``rk4_step`` too.

``solve`` computes what a diffrax solve with ``ConstantStepSize`` and the RK4 tableau computes --
the same time grid (the first step dt, then t_m = t_end m / M with M = ceil(t_end / dt), as
diffrax lays it), the same four stages, samples from the third-order Hermite interpolant on the
first and last stage (diffrax's ``ThirdOrderHermitePolynomialInterpolation.from_k``), the bound
checked at the end of every step and inf for samples after it -- and agrees with it to rounding
(tests/test_performance.py holds that diffrax solver as the independent reference). What makes
it faster, on a CPU, than a general solver:

- Structure of arrays. The state is a tuple of 2 (N + 1) (+2 with pitch) scalars per trajectory,
  so under ``jax.vmap`` every state component is one contiguous vector over the batch and every
  operation is elementwise (``equations_of_motion``'s component form).
- Trigonometry once per 32 steps. The azimuth's sine and cosine at the stage times follow from
  those at the step's start by rotations with per-trajectory constants (cos, sin of Omega h / 2 and
  Omega h), and the start's are carried from step to step the same way; every 32nd step (and the
  first two, whose lengths differ on diffrax's grid) takes them afresh from sin / cos of Omega t in
  the time precision (float64 under x64, also for a float32 state). The blades' azimuths are
  rotations by the constants 2 pi k / N.
- The mass-matrix solve in closed form (``fuselage_accelerations``).
- No dense output: a step keeps only its Hermite data, and the samples are written as the
  integration passes them (the final window of ``simulate`` is 1024 samples, not every step).
- Shared values stored once. XLA's CPU backend fuses chains of elementwise operations into loops
  that each produce one array, and it recomputes a value shared by several such loops inside
  every one of them: the 8 state components of an RK4 step of the N = 3 roll model would each
  recompute the whole step (measured: 8 copies of every stage, 8x the work). The stage's
  fuselage accelerations, its blade accelerations and the azimuth terms are therefore computed
  inside ``lax.cond`` with a predicate that is true at run time but unknown to the compiler: a
  conditional's results are buffers that the consumers read, so each is computed once.

Under ``jax.vmap`` the step counters and times stay unbatched (shared by the batch), so the loops
are plain while loops over the whole batch. A trajectory that passes the bound is recorded at
that step (time, step count, finiteness) and integrated on with the batch; its results are
discarded (status UNBOUNDED or NAN), as its window is in ``simulate``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

from ..models.equations_of_motion import (
    blade_accelerations,
    blade_azimuth_terms,
    blade_terms,
    fuselage_accelerations,
    mass_matrix_degenerate,
    split_state,
)
from ..models.stick_slip import StickSlip, element_rates, held_flags, held_rates, stick_slip_accelerations
from ..parameters import RotorParams
from ..results import INTEGRATION

STATUS_NAN, STATUS_SETTLED, STATUS_UNBOUNDED = INTEGRATION.nan, INTEGRATION.settled, INTEGRATION.unbounded

#: Steps between fresh sin / cos evaluations of the azimuth (rotations in between).
ANCHOR_INTERVAL = 32


class Tableau(NamedTuple):
    """Butcher tableau of an explicit Runge-Kutta scheme: nodes c, the strictly lower rows of A,
    weights b (the form ``step_stability`` evaluates the stability function from)."""

    c: tuple
    a_lower: tuple
    b_sol: tuple


#: The coefficients ``rk4_step`` implements.
RK4_TABLEAU = Tableau(c=(0.5, 0.5, 1.0), a_lower=((0.5,), (0.0, 0.5), (0.0, 0.0, 1.0)),
                      b_sol=(1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0))


def rk4_step(derivative: Callable, y, h):
    """One classical RK4 step of y' = f(t, y) on a pytree y.

    derivative(stage, z): f at the stage's time and the pytree z, for stage 0 (the step's start),
    1 (its middle: the second and third stages) or 2 (its end). h: the step [time unit of f].
    Returns (y_next, k1, k4), k1 and k4 the first and last stages times h (the Hermite data).
    """
    tmap = jax.tree.map
    k1 = tmap(lambda f: h * f, derivative(0, y))
    k2 = tmap(lambda f: h * f, derivative(1, tmap(lambda a, k: a + 0.5 * k, y, k1)))
    k3 = tmap(lambda f: h * f, derivative(1, tmap(lambda a, k: a + 0.5 * k, y, k2)))
    k4 = tmap(lambda f: h * f, derivative(2, tmap(lambda a, k: a + k, y, k3)))
    y_next = tmap(lambda a, b, c, d, e: a + (b / 6.0 + c / 3.0 + d / 3.0 + e / 6.0), y, k1, k2, k3, k4)
    return y_next, k1, k4


class _Escape(NamedTuple):
    """First step whose end state is beyond the bound (or not finite), per trajectory."""

    escaped: jax.Array
    t: jax.Array
    steps: jax.Array
    finite: jax.Array


def _stored(pred, fn, *operands):
    """fn(*operands) computed once into buffers (``pred`` is True; see the module docstring)."""
    shapes = jax.eval_shape(fn, *operands)
    return lax.cond(pred, fn, lambda *_: jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), shapes), *operands)


def num_steps(t_end, dt):
    """Steps of the constant-step grid to t_end, as diffrax counts them: ceil(t_end / dt)."""
    t_end, dt = lax.stop_gradient((t_end, dt))  # an integer count: no derivative
    return jnp.ceil(t_end / jnp.nextafter(dt, jnp.inf)).astype(jnp.int32)


class RotorStages:
    """The rotor's right-hand side at the stages of an RK4 step, in component form.

    Args:
        params: the rotor in seconds (``in_seconds``); leaves of the state's dtype that broadcast
            against the state components (per-blade ones (..., N)).
        Omega_rad: rotor speed [rad/s] in the time precision (float64 under x64).
        time: time(m) [s] of step m's start (a traced int32 m), in the time precision.
        h_nominal: the step length [s] the azimuth is rotated by between fresh evaluations.
        dtype: the state's dtype.
        sign_smoothing: None (exact sign) or the tanh width [rad/s] (a traced scalar).
        stick_slip: None, or the ``StickSlip`` model of the rotor's friction elements (then
            sign_smoothing is None): the stages stick and slip (``models.stick_slip``).

    ``azimuths(m, pred, sin_cos)`` gives sin, cos of Omega t at the start, middle and end of step
    m from those at its start (rotations; afresh on the first two and every ANCHOR_INTERVAL-th
    step); ``derivative(pred, sin_cos, z)`` gives dz/dt of the state tuple z. ``pred`` must be
    True at run time and unknown to the compiler (the step count's test ``m < M``): the stage's
    shared values are computed once (module docstring).
    """

    def __init__(self, params: RotorParams, Omega_rad, time: Callable, h_nominal, dtype, sign_smoothing=None,
                 stick_slip: StickSlip | None = None):
        self.params = params
        self.stick_slip = stick_slip
        self.dtype = dtype
        self.time = time
        self.Omega_rad = Omega_rad
        self.Omega_state = Omega_rad.astype(dtype)
        self.smoothing = sign_smoothing
        half_turn = Omega_rad * (0.5 * h_nominal)
        self.half = (jnp.cos(half_turn).astype(dtype), jnp.sin(half_turn).astype(dtype))
        self.full = (jnp.cos(2.0 * half_turn).astype(dtype), jnp.sin(2.0 * half_turn).astype(dtype))

    def azimuths(self, m, pred, sin_cos):
        """((sin, cos) at the start, middle and end of step m) from (sin, cos) at its start."""
        dtype, Omega_rad = self.dtype, self.Omega_rad
        (cos_half, sin_half), (cos_full, sin_full) = self.half, self.full

        def afresh(sin_a, cos_a):
            t0, t1 = self.time(m), self.time(m + 1)
            angles = (Omega_rad * t0, Omega_rad * (t0 + 0.5 * (t1 - t0)), Omega_rad * t1)
            return tuple(f(a).astype(dtype) for a in angles for f in (jnp.sin, jnp.cos))

        def rotated(sin_a, cos_a):
            return (sin_a, cos_a, sin_a * cos_half + cos_a * sin_half, cos_a * cos_half - sin_a * sin_half,
                    sin_a * cos_full + cos_a * sin_full, cos_a * cos_full - sin_a * sin_full)

        fresh = (m < 2) | (m % ANCHOR_INTERVAL == 0)
        s0, c0, s1, c1, s2, c2 = lax.cond(fresh & pred, afresh, rotated, *sin_cos)
        return (s0, c0), (s1, c1), (s2, c2)

    def _terms(self, sin_a, cos_a, z):
        sin_psi, cos_psi = blade_azimuth_terms(sin_a, cos_a, self.params.N)
        xi, xid, _ = split_state(self.params, z)
        return blade_terms(self.params, sin_psi, cos_psi, xi, xid, self.Omega_state, self.smoothing)

    def _fuselage_part(self, sin_a, cos_a, z):
        _, _, fuselage = split_state(self.params, z)
        thdd_x, thdd_z = fuselage_accelerations(self.params, self._terms(sin_a, cos_a, z), *fuselage,
                                                sign_smoothing=self.smoothing)
        return (thdd_x,) if thdd_z is None else (thdd_x, thdd_z)

    def _blade_part(self, sin_a, cos_a, z, thdd):
        return tuple(blade_accelerations(self.params, self._terms(sin_a, cos_a, z), *thdd))

    def _stick_slip_part(self, sin_a, cos_a, z):
        """(dz/dt, held flags of the friction elements) with stick and slip."""
        params = self.params
        sin_psi, cos_psi = blade_azimuth_terms(sin_a, cos_a, params.N)
        xi, xid, fuselage = split_state(params, z)
        xidd, thdd, state = stick_slip_accelerations(params, sin_psi, cos_psi, xi, xid, fuselage, self.Omega_state,
                                                     self.stick_slip)
        blade_rates, fuselage_rates = held_rates(params, state, xid, fuselage[1::2])
        return tuple(blade_rates) + fuselage_rates + tuple(xidd) + thdd, tuple(held_flags(state))

    def held(self, pred, sin_cos, z):
        """Whether each friction element (``stick_slip.element_rates`` order) is held in state z."""
        return _stored(pred, self._stick_slip_part, *sin_cos, z)[1]

    def derivative(self, pred, sin_cos, z):
        """dz/dt (a tuple of the state's components) at the azimuth (sin, cos) = sin_cos."""
        nq = len(z) // 2
        if self.stick_slip is not None:
            return _stored(pred, self._stick_slip_part, *sin_cos, z)[0]
        thdd = _stored(pred, self._fuselage_part, *sin_cos, z)
        xidd = _stored(pred, self._blade_part, *sin_cos, z, thdd)
        return tuple(z[nq:]) + xidd + thdd


def rotor_step(stages: RotorStages, m, pred, y, sin_cos, h):
    """One RK4 step of the rotor from the start of step m: (y_next, k1, k4, sin_cos_next).

    y: the state as a tuple of components; sin_cos: (sin, cos) of Omega t at the step's start;
    h: the step [s] in the state's dtype; pred as in ``RotorStages``.
    """
    at = stages.azimuths(m, pred, sin_cos)
    y_next, k1, k4 = rk4_step(lambda i, z: stages.derivative(pred, at[i], z), y, h)
    return y_next, k1, k4, at[2]


def capture_sticking(stages: RotorStages, pred, y, y_next, sin_cos_next):
    """Stick the friction elements whose rate changed sign during a step and can be held there.

    A constant step crosses the stick band in one step; each element whose rate changed sign
    between y and y_next is set to rate zero where the stick-slip model holds it in that state
    (its holding moment within the limit), and keeps its rate where it breaks away. Returns the
    new y_next (a tuple of components).
    """
    index = element_rates(stages.params, stages.stick_slip.elements)
    crossed = {i: y[i] * y_next[i] < 0 for i in index}
    projected = tuple(jnp.where(crossed[i], jnp.zeros_like(v), v) if i in crossed else v
                      for i, v in enumerate(y_next))
    held = stages.held(pred, sin_cos_next, projected)
    keep = {i: crossed[i] & h for i, h in zip(index, held)}
    return tuple(jnp.where(keep[i], jnp.zeros_like(v), v) if i in keep else v for i, v in enumerate(y_next))


def rotor_tangent_step(stages: RotorStages, m, pred, y, v, sin_cos, h):
    """One RK4 step of the rotor's state y and a tangent v (v' = J v, J v by ``jax.jvp`` of the
    same stage function): (y_next, v_next, sin_cos_next); arguments as in ``rotor_step``."""
    at = stages.azimuths(m, pred, sin_cos)

    def derivative(i, state):
        z, w = state
        return jax.jvp(lambda x: stages.derivative(pred, at[i], x), (z,), (w,))

    (y_next, v_next), _, _ = rk4_step(derivative, (y, v), h)
    return y_next, v_next, at[2]


def solve(params: RotorParams, Omega_rad, y0, ts, t_end, dt, bound, sign_smoothing=None, save_rates: bool = True,
          stick_slip: StickSlip | None = None):
    """Integrate one trajectory with constant-step RK4 and sample it at ``ts``.

    Args:
        params: the rotor in seconds (``in_seconds``); its dtype (and y0's) is the working
            precision of the state.
        Omega_rad: rotor speed [rad/s] in the time precision (float64 under x64).
        y0: initial state (layout of ``equations_of_motion``).
        ts: (n,) non-decreasing sample times in [0, t_end] [s]; t_end: end time [s];
            dt: the step [s]; bound: largest |angle| before the trajectory is unbounded [rad].
        sign_smoothing: None (exact sign) or the tanh width [rad/s] (a traced scalar).
        save_rates: sample the whole state (True) or the angles only (False).
        stick_slip: None, or the ``StickSlip`` model (sign_smoothing None): the stages stick and
            slip, and after each step ``capture_sticking`` holds the elements whose rate changed
            sign where they can be held.

    Returns (samples (n, 2 nq or nq), status 0 / 3 (UNBOUNDED) / 5 (NAN), t_final, num_steps),
    as ``time_integration``'s diffrax solve returns them. Under ``jax.vmap`` over the rotor,
    rotor speed and initial state (times and options shared), the batch is integrated as one
    structure of arrays (``solve_batch``); a single call is a batch of one.
    """
    smoothed = sign_smoothing is not None
    smoothing = jnp.asarray(sign_smoothing if smoothed else 0.0, y0.dtype)
    elements = None if stick_slip is None else stick_slip.elements
    band = jnp.asarray(0.0 if stick_slip is None else stick_slip.band, y0.dtype)

    def batch_of(params, Omega_rad, y0, ts, t_end, dt, bound, smoothing, band):
        model = None if elements is None else StickSlip(elements, band)
        return solve_batch(params, Omega_rad, y0, ts, t_end, dt, bound, smoothing if smoothed else None, save_rates,
                           model)

    def single(params, Omega_rad, y0, ts, t_end, dt, bound, smoothing, band):
        one = jax.tree.map(lambda x: x[None], (params, Omega_rad, y0))
        return jax.tree.map(lambda x: x[0], batch_of(*one, ts, t_end, dt, bound, smoothing, band))

    @jax.custom_batching.custom_vmap
    def solve_one(params, Omega_rad, y0, ts, t_end, dt, bound, smoothing, band):
        return single(params, Omega_rad, y0, ts, t_end, dt, bound, smoothing, band)

    @solve_one.def_vmap
    def _batched(axis_size, in_batched, params, Omega_rad, y0, ts, t_end, dt, bound, smoothing, band):
        args = (params, Omega_rad, y0, ts, t_end, dt, bound, smoothing, band)
        shared = in_batched[3:]
        if any(jax.tree.leaves(shared)):
            # Times or options that differ across the batch: the generic batching of one solve.
            in_axes = jax.tree.map(lambda b: 0 if b else None, in_batched)
            out = jax.vmap(single, in_axes=tuple(in_axes), axis_size=axis_size)(*args)
        else:
            rotor_batched, omega_batched, y0_batched = in_batched[:3]
            Omega_rad = Omega_rad if omega_batched else jnp.broadcast_to(Omega_rad, (axis_size,) + jnp.shape(Omega_rad))
            y0 = y0 if y0_batched else jnp.broadcast_to(y0, (axis_size,) + jnp.shape(y0))
            # Unbatched coefficients stay scalars (per-blade ones (N,)): they broadcast.
            params = jax.tree.map(lambda x, b: x if b else x[None], params, rotor_batched)
            out = batch_of(params, Omega_rad, y0, ts, t_end, dt, bound, smoothing, band)
        return out, jax.tree.map(lambda _: True, out)

    return solve_one(params, Omega_rad, y0, ts, t_end, dt, bound, smoothing, band)


def solve_batch(params: RotorParams, Omega_rad, y0, ts, t_end, dt, bound, sign_smoothing=None, save_rates: bool = True,
                stick_slip: StickSlip | None = None):
    """``solve`` for a batch: params leaves (B,) or (1,) (per-blade (B, N) or (1, N)), Omega_rad (B,),
    y0 (B, 2 nq); ts, t_end, dt, bound, sign_smoothing and stick_slip shared. Returns samples (B, n, saved),
    status, t_final, num_steps (B,)."""
    dtype = y0.dtype
    time_dtype = jnp.result_type(Omega_rad, t_end)
    nq = y0.shape[-1] // 2
    batch = y0.shape[:-1]
    t_end = jnp.asarray(t_end, time_dtype)
    dt = jnp.asarray(dt, time_dtype)
    M = num_steps(t_end, dt)
    Mf = M.astype(time_dtype)
    Omega_rad = jnp.asarray(Omega_rad, time_dtype)
    bound = jnp.asarray(bound, dtype)
    smoothing = None if sign_smoothing is None else jnp.asarray(sign_smoothing, dtype)
    # A scalar coefficient of shape (1,) broadcasts like a scalar; per-blade (1, N) likewise.

    def time(m):
        # diffrax's ConstantStepSize: the first step is dt, then t_end * m / M, the last t_end.
        t = t_end * (m.astype(time_dtype) / Mf)
        t = jnp.where(m == 1, jnp.minimum(dt, t_end), t)
        return jnp.where(m >= M, t_end, t)

    if stick_slip is not None:
        stick_slip = StickSlip(stick_slip.elements, jnp.asarray(stick_slip.band, dtype))
    stages = RotorStages(params, Omega_rad, time, t_end / Mf, dtype, smoothing, stick_slip)

    def step(m, y, sin_cos):
        """One RK4 step from t_m: (y_{m+1}, k1, k4 (h f of the first and last stage), sin_cos_{m+1})."""
        pred = m < M  # true wherever a step is taken; not known to the compiler
        h = (time(m + 1) - time(m)).astype(dtype)
        y_next, k1, k4, sin_cos_next = rotor_step(stages, m, pred, y, sin_cos, h)
        if stick_slip is not None:
            y_next = capture_sticking(stages, pred, y, y_next, sin_cos_next)
        return y_next, k1, k4, sin_cos_next

    def check(m, y_next, sin_cos, escape: _Escape) -> _Escape:
        inside = jnp.abs(y_next[0]) <= bound
        for q in y_next[1:nq]:
            inside = inside & (jnp.abs(q) <= bound)
        if params.geometry != "linear":
            # The lags' geometry can make the mass matrix singular: that stops a trajectory too.
            sin_psi, cos_psi = blade_azimuth_terms(*sin_cos, params.N)
            inside = inside & ~mass_matrix_degenerate(params, sin_psi, cos_psi, list(y_next[:params.N]))
        first = ~inside & ~escape.escaped  # ~(|q| <= bound) is also True for NaN
        return _Escape(
            escaped=escape.escaped | ~inside,
            t=jnp.where(first, time(m + 1), escape.t),
            steps=jnp.where(first, m + 1, escape.steps),
            finite=jnp.where(first, jnp.isfinite(sum(y_next)), escape.finite),
        )

    saved = 2 * nq if save_rates else nq
    n = ts.shape[0]

    def step_and_sample(carry):
        m, y, sin_cos, escape, j, samples = carry
        y_next, k1, k4, sin_cos = step(m, y, sin_cos)
        escape = check(m, y_next, sin_cos, escape)
        t0, t1 = time(m), time(m + 1)

        def write(inner):
            # Hermite interpolation on [t0, t1] at every sample time <= t1, as diffrax saves them;
            # samples are time-major (n, B): one contiguous row per sample.
            j, samples = inner
            tj = ts[j]
            s = jnp.clip((tj - t0) / (t1 - t0), 0.0, 1.0).astype(dtype)
            gone = escape.escaped & (tj > escape.t)
            out = []
            for i in range(saved):
                a = k1[i] + k4[i] + 2 * y[i] - 2 * y_next[i]
                b = -2 * k1[i] - k4[i] - 3 * y[i] + 3 * y_next[i]
                value = ((a * s + b) * s + k1[i]) * s + y[i]
                out.append(lax.dynamic_update_index_in_dim(samples[i], jnp.where(gone, jnp.inf, value), j, 0))
            return j + 1, tuple(out)

        j, samples = lax.while_loop(lambda c: (c[0] < n) & (ts[jnp.minimum(c[0], n - 1)] <= t1), write, (j, samples))
        return m + 1, y_next, sin_cos, escape, j, samples

    def going(carry):
        # Stop at t_end, or once every trajectory of the batch has passed the bound.
        return (carry[0] < M) & ~jnp.all(carry[3].escaped)

    carry = (
        jnp.zeros((), jnp.int32),
        tuple(y0[..., i] for i in range(2 * nq)),
        (jnp.zeros(batch, dtype), jnp.ones(batch, dtype)),
        _Escape(jnp.zeros(batch, bool), jnp.full(batch, t_end), jnp.full(batch, M), jnp.ones(batch, bool)),
        jnp.zeros((), jnp.int32),
        tuple(jnp.full(ts.shape + batch, jnp.inf, dtype) for _ in range(saved)),
    )
    def step_only(carry):
        m, y, sin_cos, escape, j, samples = carry
        y_next, _, _, sin_cos = step(m, y, sin_cos)
        return m + 1, y_next, sin_cos, check(m, y_next, sin_cos, escape), j, samples

    # Up to the step that holds the first sample, no sampling; then step and sample.
    carry = lax.while_loop(lambda c: going(c) & (time(c[0] + 1) < ts[0]), step_only, carry)
    _, _, _, escape, _, samples = lax.while_loop(going, step_and_sample, carry)

    status = jnp.where(escape.escaped, jnp.where(escape.finite, STATUS_UNBOUNDED, STATUS_NAN), STATUS_SETTLED)
    t_final = jnp.where(escape.escaped, escape.t, t_end)
    steps = jnp.where(escape.escaped, escape.steps, M)
    return jnp.moveaxis(jnp.stack(samples, axis=-1), 0, -2), status, t_final, steps
