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

Integrator. Classical fixed-step RK4 on the augmented system (y, v), in ``lax.scan``: the
step count is static (a Python int from the times), every other number is traced, and the
whole computation vmaps over parameter batches, rotor speeds and disturbances. Step size: RK4's
phase error per step is about (h w)^5 / 120 for an oscillation of angular frequency w; the
ground-resonance responses have lines up to 2 Omega + lambda (about 5 Hz at the preset), and
dt = 0.005 s gives h w = 0.16 there (error ~1e-6 per step). Halving dt changed the exponent of
the preset's sigma~ = 0 response (quadratic and exact geometry, 1.78 Hz) by < 1e-4 1/s, and
that of chaotic responses by less than their bound (docs/chaos.md). Non-smooth damper laws: jvp differentiates sign() as
0, so dry friction without ``sign_smoothing`` misses the friction jump; use a smoothed sign for
Lyapunov exponents of dry-friction rotors.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp

from ..models.equations_of_motion import initial_state, rotating_frame_rhs
from ..parameters import RotorParams, in_seconds
from ..results import LYAPUNOV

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


def _steps(name: str, interval: float, dt: float) -> int:
    n = interval / dt
    k = round(n)
    if k < 1 or abs(n - k) > 1e-6 * max(1.0, n):
        raise ValueError(f"{name}: must be a positive whole multiple of dt={dt!r}, got {interval!r}")
    return k


def _rk4_tangent_step(rhs, args, t, y, v, h):
    """One classical RK4 step of y' = f, v' = J v (J v by jax.jvp)."""

    def f(tt, yy, vv):
        return jax.jvp(lambda z: rhs(tt, z, args), (yy,), (vv,))

    k1y, k1v = f(t, y, v)
    k2y, k2v = f(t + 0.5 * h, y + 0.5 * h * k1y, v + 0.5 * h * k1v)
    k3y, k3v = f(t + 0.5 * h, y + 0.5 * h * k2y, v + 0.5 * h * k2v)
    k4y, k4v = f(t + h, y + h * k3y, v + h * k3v)
    y1 = y + (h / 6.0) * (k1y + 2.0 * k2y + 2.0 * k3y + k4y)
    v1 = v + (h / 6.0) * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
    return y1, v1


def lyapunov_exponent(rhs: Callable, y0, args=None, *, t_transient: float, t_record: float, dt: float,
                      renorm_interval: float, t0=0.0, v0=None, n_blocks: int = 10,
                      save_samples: bool = False, position_size: int | None = None,
                      bound: float = math.inf) -> LyapunovResult:
    """Largest Lyapunov exponent of y' = rhs(t, y, args) from y(t0) = y0 (module docstring).

    Args:
        rhs: right-hand side ``rhs(t, y, args)`` (pure jnp; differentiated by jax.jvp).
        y0: initial state, shape (n,). args: pytree passed to rhs (may be traced / batched).
        t_transient, t_record: lengths of the discarded transient and of the record (Python
            floats: they fix the number of steps; whole multiples of renorm_interval).
        dt: RK4 step (Python float). renorm_interval: T_r, a whole multiple of dt.
        t0: start time (traced). v0: initial tangent (default (1, ..., 1) / sqrt(n)).
        n_blocks: K blocks for the standard error (the record's intervals must divide into K).
        save_samples: also return the state at each renormalisation of the record.
        position_size: how many leading components count as positions for ``bound``
            (None: all).
        bound: largest |position| before the result is called unbounded.

    Returns a ``LyapunovResult``. Jit- and vmap-able over y0, args, t0 and v0.
    """
    for name, value in (("t_transient", t_transient), ("t_record", t_record), ("dt", dt),
                        ("renorm_interval", renorm_interval)):
        if isinstance(value, jax.core.Tracer) or not isinstance(value, (int, float)) or isinstance(value, bool):
            raise ValueError(f"{name}: must be a Python number (it fixes the number of steps), got {value!r}")  # noqa: TRY004
        if not math.isfinite(value) or value < 0 or (value == 0 and name != "t_transient"):
            raise ValueError(f"{name}: must be finite and > 0 (t_transient >= 0), got {value!r}")
    per_renorm = _steps("renorm_interval", renorm_interval, dt)
    n_record = _steps("t_record", t_record, renorm_interval)
    n_transient = 0 if t_transient == 0 else _steps("t_transient", t_transient, renorm_interval)
    if isinstance(n_blocks, bool) or not isinstance(n_blocks, int) or n_blocks < 2:
        raise ValueError(f"n_blocks: must be an integer >= 2, got {n_blocks!r}")
    if n_record % n_blocks:
        raise ValueError(f"n_blocks: the record's {n_record} renormalisation intervals do not divide into "
                         f"{n_blocks} equal blocks; change t_record, renorm_interval or n_blocks")
    y0 = jnp.asarray(y0, dtype=jnp.result_type(float))
    if y0.ndim != 1:
        raise ValueError(f"y0: expected one state of shape (n,), got {tuple(y0.shape)}; map batches with jax.vmap")
    if not isinstance(bound, (int, float)) or isinstance(bound, bool) or not bound > 0:
        raise ValueError(f"bound: must be a number > 0 (inf for none), got {bound!r}")
    # Step counts are static; dt, bound and t0 are traced (changing them does not recompile).
    return _lyapunov_core(rhs, y0, args, jnp.asarray(t0, dtype=y0.dtype), v0, jnp.asarray(dt, dtype=y0.dtype),
                          per_renorm, n_transient, n_record, n_blocks, bool(save_samples), position_size,
                          jnp.asarray(bound, dtype=y0.dtype))


@eqx.filter_jit
def _lyapunov_core(rhs, y0, args, t0, v0, dt, per_renorm, n_transient, n_record, n_blocks, save_samples,
                   position_size, bound):
    n = y0.shape[0]
    dtype = y0.dtype
    if v0 is None:
        v0 = jnp.full((n,), 1.0 / math.sqrt(n), dtype=dtype)
    v0 = jnp.asarray(v0, dtype=dtype)
    v0 = v0 / jnp.linalg.norm(v0)
    h = dt
    npos = n if position_size is None else position_size

    def interval(carry, _):
        t, y, v, size = carry

        def step(c, _):
            tt, yy, vv = c
            yy, vv = _rk4_tangent_step(rhs, args, tt, yy, vv, h)
            return (tt + h, yy, vv), None

        (t, y, v), _ = jax.lax.scan(step, (t, y, v), None, length=per_renorm)
        norm = jnp.linalg.norm(v)
        # A zero or non-finite norm leaves NaN in the log: reported as STATUS_NAN.
        v = v / norm
        # fmax ignores NaN: a trajectory that passed the bound and then overflowed is UNBOUNDED.
        size = jnp.fmax(size, jnp.max(jnp.abs(y[:npos])))
        out = (jnp.log(norm), y if save_samples else jnp.zeros((0,), dtype))
        return (t, y, v, size), out

    carry = (t0, y0, v0, jnp.max(jnp.abs(y0[:npos])))
    if n_transient:
        carry, _ = jax.lax.scan(interval, carry, None, length=n_transient)
    carry, (logs, samples) = jax.lax.scan(interval, carry, None, length=n_record)
    _, y_end, _, size = carry
    t_r = h * per_renorm
    exponent = jnp.sum(logs) / (n_record * t_r)
    blocks = jnp.sum(logs.reshape(n_blocks, -1), axis=1) / ((n_record // n_blocks) * t_r)
    stderr = jnp.std(blocks, ddof=1) / math.sqrt(n_blocks)
    finite = jnp.all(jnp.isfinite(logs)) & jnp.all(jnp.isfinite(y_end))
    status = jnp.where(size > bound, STATUS_UNBOUNDED, jnp.where(finite, STATUS_OK, STATUS_NAN)).astype(jnp.int32)
    good = status == STATUS_OK
    nan = jnp.asarray(jnp.nan, dtype)
    return LyapunovResult(
        exponent=jnp.where(good, exponent, nan), stderr=jnp.where(good, stderr, nan),
        block_exponents=jnp.where(good, blocks, nan), log_growth=logs,
        samples=samples if save_samples else jnp.zeros((0, n), dtype),
        sample_spacing=t_r, max_position=size, status=status)


def _rotor_rhs(t, y, args):
    params_s, omega_rad_s, smoothing = args
    return rotating_frame_rhs(t, y, params_s, omega_rad_s, smoothing)


def _rotor_rhs_exact_sign(t, y, args):
    params_s, omega_rad_s = args
    return rotating_frame_rhs(t, y, params_s, omega_rad_s, None)


def largest_lyapunov(params: RotorParams, omega_hz, theta_x0, theta_z0=0.0, *, t_transient: float = 100.0,
                     t_record: float = 200.0, dt: float = 0.005, renorm_interval: float = 0.05,
                     xi0=None, y0=None, v0=None, n_blocks: int = 10, sign_smoothing: float | None = None,
                     save_samples: bool = False, bound: float = 100.0) -> LyapunovResult:
    """Largest Lyapunov exponent [1/s] of the rotating-frame equations (docs/model.md sections 2-3).

    Args:
        params: the rotor (rates in Hz; converted to seconds here); any geometry and damper.
        omega_hz: rotor speed Omega [Hz]. theta_x0, theta_z0: initial roll / pitch [rad] (rest
            otherwise), or xi0 (initial scaled lags xi~_k) or a full state y0 (rates in rad/s).
        t_transient, t_record [s], dt [s] (RK4 step; see the module docstring for the choice),
        renorm_interval [s]: as in ``lyapunov_exponent`` (Python floats: they set the number of
            steps; changing them recompiles).
        v0: initial tangent (default: all components equal). n_blocks: K for the bound.
        sign_smoothing: width v_s [rad/s] of tanh(v / v_s) in the dry-friction laws, or None.
        save_samples: keep the state every renorm_interval of the record (``samples``; the
            spectrum of ``spectrum.response_lines`` can be taken from it).
        bound: largest |angle| (scaled lag xi~ or fuselage, rad) before status UNBOUNDED.

    Returns a ``LyapunovResult`` (time from 0: samples[j] is at t_transient + (j + 1) T_r).
    Jit- and vmap-able over params, omega_hz, theta_x0, theta_z0, xi0, y0 and v0.
    """
    if not isinstance(params, RotorParams):
        raise TypeError(f"params: expected RotorParams, got {type(params).__name__}")
    if y0 is None:
        dtype = jnp.result_type(float)
        y0 = initial_state(params, jnp.asarray(theta_x0, dtype), jnp.asarray(theta_z0, dtype), xi0)
    omega = TWO_PI * jnp.asarray(omega_hz, dtype=jnp.result_type(float))
    if sign_smoothing is None:
        rhs, args = _rotor_rhs_exact_sign, (in_seconds(params), omega)
    else:
        rhs, args = _rotor_rhs, (in_seconds(params), omega, jnp.asarray(sign_smoothing, jnp.result_type(float)))
    return lyapunov_exponent(rhs, y0, args, t_transient=t_transient, t_record=t_record, dt=dt,
                             renorm_interval=renorm_interval, v0=v0, n_blocks=n_blocks,
                             save_samples=save_samples, position_size=len(y0) // 2, bound=bound)
