"""Largest Lyapunov exponent from the tangent (variational) equations.

The state y and one tangent vector v are integrated together,

    y' = f(t, y),    v' = J(t, y) v,    J = df/dy,

with J v from ``jax.jvp`` of the same right-hand side the time integration uses (no Jacobian
is formed). Every renormalisation interval T_r the tangent is rescaled to unit length and
log |v| is accumulated (Benettin et al. 1980). After a transient t_transient (state and
tangent both integrated, the tangent renormalised, the growth discarded: the tangent then
points along the most expanding direction), the record t_record gives

    exponent = sum_j log |v_j| / t_record                       [1/time unit of f]

What the sign means. For an autonomous system a limit cycle has a zero exponent along the flow.
The rotating-frame ground-resonance equations are periodic in t (blade azimuth psi_k = Omega t
+ 2 pi k / N): time is not a state, so a response that is exactly periodic and stable gives a
negative largest exponent, a quasi-periodic response on a 2-torus (the whirl at lambda
unlocked from the rotor speed Omega: its phase relative to the azimuth is neutral) gives 0, and
chaos gives > 0. The ground-resonance "limit cycle" is in general such a torus (its spectrum has
lines at m lambda + n Omega), so its largest exponent is 0 within the bound, not negative.

Confidence bound. The record is cut into K equal blocks (``n_blocks``); each block gives an
exponent; ``stderr`` is their sample standard deviation / sqrt(K), the standard error of the
mean of K block estimates (valid when the blocks are longer than the correlation time of the
local growth rate; for a bounded non-chaotic response the block estimates also carry the
O(1 / block length) bias of a finite record, which the bound then over-states).

Integrator. Classical fixed-step RK4 (``analyses.rk4``, the stepper of the time integration)
on the augmented system (y, v), in ``lax.scan``: ``lyapunov_exponent`` steps a generic rhs with
``rk4.rk4_step``; ``largest_lyapunov`` steps the rotor with ``rk4.rotor_tangent_step``, the
component-form stage function of ``simulate``'s rk4 (azimuth by rotations, closed-form
mass-matrix solve) with the tangent by ``jax.jvp`` through it. The step counts are static
(``LyapunovOptions``: durations and step), every other number is traced, and the whole
computation vmaps over parameter batches, rotor speeds and disturbances. Step size: RK4's
phase error per step is about (h w)^5 / 120 for an oscillation of angular frequency w; the
ground-resonance responses have lines up to 2 Omega + lambda (about 5 Hz at the preset), and
dt = 0.005 s gives h w = 0.16 there (error ~1e-6 per step). Halving dt changed the exponent of
the preset's sigma~ = 0 response (quadratic and exact geometry, 1.78 Hz) by < 1e-4 1/s, and
that of chaotic responses by less than their bound (docs/chaos.md). Non-smooth damper laws: the
tangent of stick and slip needs the jumps' saltation matrices, which are not computed here, and
jvp differentiates sign() as 0, so a rotor with dry friction (blade or gear) needs
``sign_smoothing``: ``largest_lyapunov`` refuses it without.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..models.equations_of_motion import initial_state, state_size
from ..batching import given_arguments, map_batch, start_arguments
from ..models.stick_slip import has_dry_friction
from ..parameters import RotorParams, in_seconds
from ..results import LYAPUNOV
from .rk4 import RotorStages, rk4_step, rotor_tangent_step

TWO_PI = 2.0 * math.pi

#: The outcome codes of ``results.LYAPUNOV``: the record was integrated (ok, the code of a settled
#: simulation); an angle (lag or fuselage; position components) exceeded ``bound`` (unbounded:
#: exponent set to NaN); a non-finite state or tangent (nan).
STATUS_OK, STATUS_UNBOUNDED, STATUS_NAN = LYAPUNOV.ok, LYAPUNOV.unbounded, LYAPUNOV.nan


class LyapunovResult(NamedTuple):
    """Largest Lyapunov exponent of one trajectory (leading batch axes under vmap).

    exponent: largest Lyapunov exponent over the record [1/s for the rotor; 1/time unit of f].
    stderr: standard error of the mean of the ``n_blocks`` block exponents [same unit].
    block_exponents: (K,) exponent of each block of the record.
    log_growth: (n_renorm,) log |v| over each renormalisation interval of the record.
    samples: (n_renorm, n) state at the end of each renormalisation interval of the record
        (sample spacing = renorm_interval), for spectra and phase planes; (0, n) if not saved.
    sample_spacing: renorm_interval [time unit].
    max_position: largest finite |component| of the position part (first half of the state
        for the rotor; all of y for ``position_size=None``) at the renormalisation instants of
        transient and record.
    status: 0 ok, 3 unbounded (max_position > bound, also when the state overflowed after
        passing it), 5 non-finite otherwise. Exponents are NaN unless 0.
    """

    exponent: jax.Array
    stderr: jax.Array
    block_exponents: jax.Array
    log_growth: jax.Array
    samples: jax.Array
    sample_spacing: jax.Array
    max_position: jax.Array
    status: jax.Array


def _is_number(x) -> bool:
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool)


def _steps(name: str, interval: float, unit_name: str, unit: float) -> int:
    n = interval / unit
    k = round(n)
    if k < 1 or abs(n - k) > 1e-6 * max(1.0, n):
        raise ValueError(f"{name}: must be a positive whole multiple of {unit_name}={unit!r}, got {interval!r}")
    return k


class LyapunovOptions(eqx.Module):
    """How to integrate a largest Lyapunov exponent (immutable; validated on construction).

    Attributes:
        t_transient: length of the discarded transient [time unit of the rhs; s for the rotor]
            (state and tangent integrated, the tangent renormalised, the growth discarded); a
            whole multiple of renorm_interval, 0 for none.
        t_record: length of the record the exponent is taken over; a whole multiple of
            renorm_interval.
        dt: the RK4 step (module docstring for the choice).
        renorm_interval: T_r, the interval between renormalisations of the tangent; a whole
            multiple of dt.
        n_blocks: K, the blocks of the record for the standard error (the record's intervals
            must divide into K).
        save_samples: also return the state at each renormalisation of the record.
        sign_smoothing: None for an exact sign() in the rotor's dry-friction laws, else the width
            v_s [rad/s] of tanh(v / v_s) (the rotor only: ``lyapunov_exponent`` refuses it).
        bound: largest |position| (for the rotor: any scaled lag xi~_k or fuselage angle, rad)
            before the result is UNBOUNDED; inf for none.

    The durations, the step, n_blocks and save_samples fix the number of steps and the shapes:
    static (changing them recompiles). bound and sign_smoothing are dynamic leaves (traced: a
    new value does not recompile; whether sign_smoothing is None does).
    """

    t_transient: float = eqx.field(static=True, default=100.0)
    t_record: float = eqx.field(static=True, default=200.0)
    dt: float = eqx.field(static=True, default=0.005)
    renorm_interval: float = eqx.field(static=True, default=0.05)
    n_blocks: int = eqx.field(static=True, default=10)
    save_samples: bool = eqx.field(static=True, default=False)
    sign_smoothing: float | None = None
    bound: float = 100.0

    def __check_init__(self):
        for name in ("t_transient", "t_record", "dt", "renorm_interval"):
            value = getattr(self, name)
            if not _is_number(value):
                raise ValueError(f"{name}: must be a Python number (it fixes the number of steps), got {value!r}")
            if not math.isfinite(value) or value < 0 or (value == 0 and name != "t_transient"):
                raise ValueError(f"{name}: must be finite and > 0 (t_transient >= 0), got {value!r}")
        if isinstance(self.n_blocks, bool) or not isinstance(self.n_blocks, (int, np.integer)) or self.n_blocks < 2:
            raise ValueError(f"n_blocks: must be an integer >= 2, got {self.n_blocks!r}")
        if not isinstance(self.save_samples, bool):
            raise ValueError(f"save_samples: must be True or False, got {self.save_samples!r}")
        _, _, n_record = self._counts()
        if n_record % self.n_blocks:
            raise ValueError(f"n_blocks: the record's {n_record} renormalisation intervals do not divide into "
                             f"{self.n_blocks} equal blocks; change t_record, renorm_interval or n_blocks")
        if _is_number(self.bound) and not self.bound > 0:
            raise ValueError(f"bound: must be a number > 0 (inf for none), got {self.bound!r}")
        if _is_number(self.sign_smoothing) and not (math.isfinite(self.sign_smoothing) and self.sign_smoothing > 0):
            raise ValueError(f"sign_smoothing: must be None or a finite number > 0, got {self.sign_smoothing!r}")
        for name in ("bound", "sign_smoothing"):
            value = getattr(self, name)
            if value is not None and not _is_number(value) and not isinstance(value, jax.Array):
                raise ValueError(f"{name}: must be a number, got {value!r}")

    def _counts(self) -> tuple[int, int, int]:
        """(steps per renormalisation, renormalisations of the transient, of the record)."""
        per_renorm = _steps("renorm_interval", self.renorm_interval, "dt", self.dt)
        n_record = _steps("t_record", self.t_record, "renorm_interval", self.renorm_interval)
        n_transient = (0 if self.t_transient == 0 else
                       _steps("t_transient", self.t_transient, "renorm_interval", self.renorm_interval))
        return per_renorm, n_transient, n_record


def lyapunov_exponent(rhs: Callable, y0, args=None, *, t0=0.0, v0=None, position_size: int | None = None,
                      options: LyapunovOptions = LyapunovOptions()) -> LyapunovResult:
    """Largest Lyapunov exponent of y' = rhs(t, y, args) from y(t0) = y0 (module docstring).

    Args:
        rhs: right-hand side ``rhs(t, y, args)`` (pure jnp; differentiated by jax.jvp).
        y0: initial state, shape (n,). args: pytree passed to rhs (may be traced / batched).
        t0: start time (traced). v0: initial tangent (default (1, ..., 1) / sqrt(n)).
        position_size: how many leading components count as positions for ``options.bound``
            (None: all).
        options: ``LyapunovOptions`` (times in the time unit of rhs; sign_smoothing must be None).

    Returns a ``LyapunovResult``. Jit- and vmap-able over y0, args, t0 and v0.
    """
    if not isinstance(options, LyapunovOptions):
        raise TypeError(f"options: expected LyapunovOptions, got {type(options).__name__}")
    if options.sign_smoothing is not None:
        raise ValueError("sign_smoothing: smooths the rotor's dry-friction laws (largest_lyapunov); a generic rhs "
                         "smooths its own")
    y0 = jnp.asarray(y0, dtype=jnp.result_type(float))
    if y0.ndim != 1:
        raise ValueError(f"y0: expected one state of shape (n,), got {tuple(y0.shape)}; map batches with jax.vmap")
    dtype = y0.dtype
    v0 = _initial_tangent(v0, y0.shape[0], dtype)
    return _generic_core(rhs, y0, args, jnp.asarray(t0, dtype), v0, jnp.asarray(options.dt, dtype),
                         jnp.asarray(options.bound, dtype), options._counts(), options.n_blocks, options.save_samples,
                         position_size)


def _initial_tangent(v0, n: int, dtype):
    v0 = jnp.full((n,), 1.0 / math.sqrt(n), dtype=dtype) if v0 is None else jnp.asarray(v0, dtype=dtype)
    if v0.shape != (n,):
        raise ValueError(f"v0: expected a tangent of shape ({n},), got {tuple(v0.shape)}")
    return v0 / jnp.linalg.norm(v0)


@eqx.filter_jit
def _generic_core(rhs, y0, args, t0, v0, h, bound, counts, n_blocks, save_samples, position_size):
    def step(m, y, v, extra):
        t = t0 + m.astype(h.dtype) * h
        times = (t, t + 0.5 * h, t + h)

        def derivative(i, state):
            z, w = state
            return jax.jvp(lambda x: rhs(times[i], x, args), (z,), (w,))

        (y, v), _, _ = rk4_step(derivative, (y, v), h)
        return y, v, extra

    npos = y0.shape[0] if position_size is None else position_size
    return _benettin(step, y0, v0, (), lambda y: y, npos, h, bound, counts, n_blocks, save_samples)


def _benettin(step, y, v, extra, flat, npos, h, bound, counts, n_blocks, save_samples) -> LyapunovResult:
    """Integrate, renormalise the tangent every interval and take the exponent (module docstring).

    step(m, y, v, extra) -> (y, v, extra): one RK4 step m of the state y and tangent v (pytrees;
    extra: whatever the step carries); flat(y): the state as a vector; npos: its leading
    position components (for ``bound``); h: the step; counts: ``LyapunovOptions._counts``.
    """
    per_renorm, n_transient, n_record = counts
    first = flat(y)
    n, dtype = first.shape[0], first.dtype

    def interval(carry, _):
        m, y, v, extra, size = carry

        def one(c, _):
            m, y, v, extra = c
            y, v, extra = step(m, y, v, extra)
            return (m + 1, y, v, extra), None

        (m, y, v, extra), _ = jax.lax.scan(one, (m, y, v, extra), None, length=per_renorm)
        norm = jnp.linalg.norm(flat(v))
        # A zero or non-finite norm leaves NaN in the log: reported as STATUS_NAN.
        v = jax.tree.map(lambda x: x / norm, v)
        state = flat(y)
        # fmax ignores NaN: a trajectory that passed the bound and then overflowed is UNBOUNDED.
        size = jnp.fmax(size, jnp.max(jnp.abs(state[:npos])))
        out = (jnp.log(norm), state if save_samples else jnp.zeros((0,), dtype))
        return (m, y, v, extra, size), out

    carry = (jnp.zeros((), jnp.int32), y, v, extra, jnp.max(jnp.abs(first[:npos])))
    if n_transient:
        carry, _ = jax.lax.scan(interval, carry, None, length=n_transient)
    carry, (logs, samples) = jax.lax.scan(interval, carry, None, length=n_record)
    _, y_end, _, _, size = carry
    t_r = h * per_renorm
    exponent = jnp.sum(logs) / (n_record * t_r)
    blocks = jnp.sum(logs.reshape(n_blocks, -1), axis=1) / ((n_record // n_blocks) * t_r)
    stderr = jnp.std(blocks, ddof=1) / math.sqrt(n_blocks)
    finite = jnp.all(jnp.isfinite(logs)) & jnp.all(jnp.isfinite(flat(y_end)))
    status = jnp.where(size > bound, STATUS_UNBOUNDED, jnp.where(finite, STATUS_OK, STATUS_NAN)).astype(jnp.int32)
    good = status == STATUS_OK
    nan = jnp.asarray(jnp.nan, dtype)
    return LyapunovResult(
        exponent=jnp.where(good, exponent, nan), stderr=jnp.where(good, stderr, nan),
        block_exponents=jnp.where(good, blocks, nan), log_growth=logs,
        samples=samples if save_samples else jnp.zeros((0, n), dtype),
        sample_spacing=t_r, max_position=size, status=status)


@eqx.filter_jit
def _rotor_core(params_s, Omega_rad, y0, v0, h, bound, smoothing, total, counts, n_blocks, save_samples):
    dtype = y0.dtype
    stages = RotorStages(params_s, Omega_rad, lambda m: m.astype(dtype) * h, h, dtype, smoothing)

    def step(m, y, v, sin_cos):
        # pred: true at every step, unknown to the compiler (RotorStages)
        return rotor_tangent_step(stages, m, m < total, y, v, sin_cos, h)

    n = y0.shape[0]
    y = tuple(y0[i] for i in range(n))
    v = tuple(v0[i] for i in range(n))
    sin_cos = (jnp.zeros((), dtype), jnp.ones((), dtype))  # replaced at step 0 (fresh azimuth)
    return _benettin(step, y, v, sin_cos, jnp.stack, n // 2, h, bound, counts, n_blocks, save_samples)


def largest_lyapunov(params: RotorParams, Omega, theta_x0, theta_z0=0.0, *, xi0=None, y0=None, v0=None,
                     options: LyapunovOptions = LyapunovOptions()) -> LyapunovResult:
    """Largest Lyapunov exponent [1/s] of the rotating-frame equations (docs/model.md sections 2-3).

    Args:
        params: the rotor (rates in Hz; converted to seconds here); any geometry and damper.
        Omega: rotor speed [Hz]. theta_x0, theta_z0: initial roll / pitch [rad] (rest
            otherwise), or xi0 (initial scaled lags xi~_k) or a full state y0 (rates in rad/s).
        v0: initial tangent (default: all components equal).
        options: ``LyapunovOptions`` (times in s; the defaults: 100 s of transient, a 200 s
            record, dt = 0.005 s, renormalisation every 0.05 s, 10 blocks, bound 100 rad).
            With ``save_samples`` the state every renorm_interval of the record is kept
            (``samples``; the spectrum of ``spectrum.response_lines`` can be taken from it).

    Batches (``gr_jax.batching``): params with leading batch dimensions, broadcast against the
    leading dimensions of Omega, theta_x0, theta_z0 and of xi0, y0, v0 (before their trailing
    (N,) / (state size,)); every field gets the batch shape in front (one vmapped integration).
    Returns a ``LyapunovResult`` (time from 0: samples[j] is at t_transient + (j + 1) T_r);
    failures are status codes (``results.LYAPUNOV``), never exceptions. Jit- and vmap-able.
    """
    if not isinstance(params, RotorParams):
        raise TypeError(f"params: expected RotorParams, got {type(params).__name__}")
    if not isinstance(options, LyapunovOptions):
        raise TypeError(f"options: expected LyapunovOptions, got {type(options).__name__}")
    if options.sign_smoothing is None and has_dry_friction(params):
        raise ValueError("sign_smoothing: the Lyapunov exponent of a rotor with dry friction needs a smoothed sign "
                         "(the tangent of stick and slip is not linearised here); give sign_smoothing, e.g. 0.01 rad/s")
    dtype = jnp.result_type(float)
    n_state = state_size(params)
    arrays, names, core, given = start_arguments(params, Omega, theta_x0, theta_z0, xi0, y0, n_state=n_state, v0=v0)
    smoothing = None if options.sign_smoothing is None else jnp.asarray(options.sign_smoothing, dtype)
    counts = options._counts()
    per_renorm, n_transient, n_record = counts
    total = jnp.asarray(per_renorm * (n_transient + n_record), jnp.int32)
    dt, bound = jnp.asarray(options.dt, dtype), jnp.asarray(options.bound, dtype)

    def point(p, w, tx, tz, *rest):
        xi, y, v = given_arguments(rest, given)
        y = initial_state(p, tx, tz, xi) if y is None else y
        v = _initial_tangent(v, n_state, dtype)
        return _rotor_core(in_seconds(p), TWO_PI * w, y, v, dt, bound, smoothing, total, counts, options.n_blocks,
                           options.save_samples)

    return map_batch(point, params, *arrays, names=names, core_ndims=core)
