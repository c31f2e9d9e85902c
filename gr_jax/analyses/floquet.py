"""Floquet stability of the rotating-frame linear equations: the independent check of ``linear``.

The linear equations of motion in the rotating frame (``models.equations_of_motion`` with
``parameters.linearized``) have coefficients periodic in time with the rotor period
T = 1 / Omega [s]. Their monodromy matrix Phi(T) (the state-transition matrix over one period,
from Phi(0) = I) has eigenvalues mu, the Floquet multipliers; the Floquet exponents are
rho = log(mu) / T [1/s], defined up to multiples of 2 pi i / T, and a solution grows like
exp(Re(rho) t). The growth rates reported here are in the multiblade module's Hz units,
Re(rho) / (2 pi) = log|mu| / (2 pi T), so they compare directly with Re(s) of
``linear.multiblade_eigenvalues`` (for N >= 3 the two sets of real parts are equal: the
multiblade transformation is periodic and preserves growth).

Nothing here uses multiblade coordinates or N >= 3: it works for any number of blades (one- and
two-bladed rotors have periodic coefficients that no transformation removes).

The monodromy is one diffrax solve of the matrix equation Phi' = A(t) Phi, the vector field
applied to every column of Phi (vmapped), with an 8th-order Dormand-Prince scheme and a tight
PID step-size control; the step sequence is shared by all columns.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..batching import map_batch
from ..linalg import eig, eigvals
from ..models.equations_of_motion import accelerations, rotating_frame_rhs, state_size
from ..parameters import BLADE_COEFFICIENTS, RotorParams, in_seconds, linearized
from ..results import FLOQUET

TWO_PI = 2.0 * math.pi


class FloquetResult(NamedTuple):
    """Floquet analysis of the linear rotating-frame system at one rotor speed (for a batch,
    every field has the batch shape in front).

    Attributes:
        growth_rates: log|mu| / (2 pi T) for every multiplier [Hz], sorted descending
            (state_size values: 2 (N + 1) roll, 2 (N + 2) roll and pitch).
        growth_rate: the largest of them [Hz]; > 0 is ground resonance.
        multipliers: Floquet multipliers mu, in the order of growth_rates.
        exponents: log(mu) / T [1/s] (principal branch of the logarithm), same order.
        monodromy: the state-transition matrix over one rotor period, in the state order of
            ``models.equations_of_motion`` (blade lags [xi~], fuselage angles, then rates [1/s]).
        status: a ``results.FLOQUET`` code: ``ok`` when the integration finished (diffrax
            reported success), ``solver_failure`` otherwise, when the other fields are not
            meaningful (e.g. raise ``FloquetOptions.max_steps``).
        num_steps: accepted integration steps.
    """

    growth_rates: jax.Array
    growth_rate: jax.Array
    multipliers: jax.Array
    exponents: jax.Array
    monodromy: jax.Array
    status: jax.Array
    num_steps: jax.Array


class FloquetOptions(eqx.Module):
    """Options of the monodromy integration (``floquet_analysis``).

    Attributes:
        rtol, atol: step-size control of the Dopri8 integration over one period (dynamic).
        max_steps: most integration steps (static); a solve that reaches it reports status
            ``solver_failure``, no exception, so that one bad point does not stop a batch.

    Immutable; concrete values are checked on construction (ValueError naming the field).
    """

    rtol: float = 1e-12
    atol: float = 1e-12
    max_steps: int = eqx.field(static=True, default=4096)

    def __check_init__(self):
        for name in ("rtol", "atol"):
            value = getattr(self, name)
            if isinstance(value, bool) or (isinstance(value, (int, float)) and not (math.isfinite(value) and value > 0)):
                raise ValueError(f"{name}: must be a finite number > 0, got {value!r}")
        n = self.max_steps
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f"max_steps: must be an integer >= 1, got {n!r}")


def _column_field(t, Phi, args):
    params_s, Omega_rad = args
    return jax.vmap(lambda y: rotating_frame_rhs(t, y, params_s, Omega_rad), in_axes=1, out_axes=1)(Phi)


@eqx.filter_jit
def _floquet(params: RotorParams, Omega, rtol, atol, max_steps: int) -> FloquetResult:
    params_s = in_seconds(linearized(params))
    Omega_rad = TWO_PI * Omega
    period = 1.0 / Omega
    n = state_size(params)
    solution = diffrax.diffeqsolve(
        diffrax.ODETerm(_column_field),
        diffrax.Dopri8(),
        t0=jnp.zeros_like(period),
        t1=period,
        dt0=period / 64.0,
        y0=jnp.eye(n),
        args=(params_s, Omega_rad),
        saveat=diffrax.SaveAt(t1=True),
        stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol),
        max_steps=max_steps,
        throw=False,
    )
    monodromy = solution.ys[-1]
    multipliers = eigvals(monodromy)
    rates = jnp.log(jnp.abs(multipliers)) / (TWO_PI * period)
    order = jnp.argsort(-rates)
    rates, multipliers = rates[order], multipliers[order]
    return FloquetResult(
        growth_rates=rates,
        growth_rate=rates[0],
        multipliers=multipliers,
        exponents=jnp.log(multipliers) / period,
        monodromy=monodromy,
        status=jnp.where(solution.result == diffrax.RESULTS.successful, FLOQUET.ok, FLOQUET.solver_failure).astype(jnp.int32),
        num_steps=solution.stats["num_accepted_steps"],
    )


def floquet_analysis(params: RotorParams, Omega, *, options: FloquetOptions = FloquetOptions()) -> FloquetResult:
    """Floquet multipliers and growth rates of the linearised rotating-frame equations.

    params: RotorParams (any N >= 1, either fuselage; its nonlinear dampers are dropped by
    ``parameters.linearized``, so only n_b, n_x, n_z and the couplings enter); Omega: rotor
    speed [Hz], > 0; options: ``FloquetOptions`` (tolerances and max_steps of the Dopri8
    integration over one period).

    Batches (``gr_jax.batching``): params with leading batch dimensions, broadcast against those
    of Omega; every field gets the batch shape in front. Pure and jit/vmap-able. Accuracy: the
    multipliers carry the integration error (~rtol) relative to the largest |mu|, so the growth
    rates are good to about rtol * max|mu| / (2 pi T |mu|) Hz, far below 1e-6 Hz here.
    Returns ``FloquetResult``.
    """
    if not isinstance(options, FloquetOptions):
        raise TypeError(f"options: expected FloquetOptions, got {type(options).__name__}")
    if not isinstance(Omega, jax.core.Tracer) and np.any(np.asarray(Omega) <= 0):
        raise ValueError(f"Omega: Floquet analysis needs a rotor speed > 0 Hz (period 1/Omega), got {Omega}")
    rtol, atol = jnp.asarray(options.rtol, jnp.float64), jnp.asarray(options.atol, jnp.float64)
    max_steps = int(options.max_steps)
    return map_batch(lambda p, w: _floquet(p, w, rtol, atol, max_steps), params,
                     jnp.asarray(Omega, dtype=jnp.float64), names=("Omega",))


def floquet_growth_rates(params: RotorParams, Omega, *, options: FloquetOptions = FloquetOptions()) -> jax.Array:
    """All Floquet growth rates [Hz], sorted descending (see ``floquet_analysis``)."""
    return floquet_analysis(params, Omega, options=options).growth_rates


def floquet_growth_rate(params: RotorParams, Omega, *, options: FloquetOptions = FloquetOptions()) -> jax.Array:
    """The largest Floquet growth rate [Hz] (see ``floquet_analysis``)."""
    return floquet_analysis(params, Omega, options=options).growth_rate


# --------------------------------------------------------------------------------------------
# Fixed-step monodromy for sweeps


class FloquetStability(NamedTuple):
    """Linear stability of the rotating-frame equations at one rotor speed by the fixed-step
    monodromy (``floquet_stability``); for a batch every field has the batch shape in front.

    Attributes:
        growth_rate: the largest log|mu| / (2 pi T) [Hz] (T = 1 / Omega), the multiblade
            module's unit (amplitude ~ exp(2 pi g t)); > 0 is ground resonance.
        stable: growth_rate < 0.
        critical_frequency: the fixed-frame frequency [Hz] that the fuselage roll shows in the
            least-stable mode with roll content (see ``floquet_stability``).
        status: a ``results.FLOQUET`` code: ``ok``, or ``solver_failure`` when the monodromy is
            not finite (absurd inputs); the other fields are then NaN (``stable`` False).
    """

    growth_rate: jax.Array
    stable: jax.Array
    critical_frequency: jax.Array
    status: jax.Array


#: Default RK4 steps per rotor period of ``floquet_stability`` (see its accuracy paragraph).
STEPS_PER_PERIOD = 128

#: A Floquet mode whose roll content (RMS of theta_x over the period, unit eigenvector) is below
#: this fraction of the largest mode's counts as showing no roll (a reactionless blade mode of
#: identical blades has rounding-level roll, ~1e-15).
ROLL_CONTENT_FLOOR = 1e-6


def _acceleration_rows(params_s: RotorParams, Omega_rad, t, n: int) -> jax.Array:
    """The lower rows of A(t) in y' = A(t) y, A = [[0, I], [rows]]: the Jacobian of the
    accelerations (nq x n), exact since the equations are linear in the state."""
    return jax.jacfwd(lambda y: accelerations(t, y, params_s, Omega_rad))(jnp.zeros(n, dtype=jnp.float64))


@eqx.filter_jit
def _floquet_stability(params: RotorParams, Omega, steps: int) -> FloquetStability:
    n = state_size(params)
    nq, N = n // 2, params.N
    finite_input = jnp.isfinite(Omega) & (Omega > 0)
    period = jnp.where(finite_input, 1.0 / Omega, 1.0)
    h = period / steps
    params_s = in_seconds(linearized(params))
    Omega_rad = TWO_PI / period
    # A's lower rows at the step ends and midpoints, t_j = j h / 2, j = 0 .. 2 steps: all at once.
    nodes = jnp.arange(2 * steps + 1) * (0.5 * h)
    rows = jax.vmap(lambda t: _acceleration_rows(params_s, Omega_rad, t, n))(nodes)
    eye = jnp.eye(n, dtype=rows.dtype)

    def field(rows_t, X):  # A(t) X with A = [[0, I], [rows_t]]: half a matrix product
        return jnp.concatenate([X[nq:], rows_t @ X], axis=0)

    def step(Phi, rows_k):  # one classical RK4 step of Phi' = A(t) Phi
        a0, ah, a1 = rows_k
        k1 = field(a0, Phi)
        k2 = field(ah, Phi + (0.5 * h) * k1)
        k3 = field(ah, Phi + (0.5 * h) * k2)
        k4 = field(a1, Phi + h * k3)
        return Phi + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4), Phi[N]

    monodromy, roll_rows = jax.lax.scan(step, eye, (rows[0:-1:2], rows[1::2], rows[2::2]))  # roll_rows[k]: row theta_x of Phi(k h)
    finite = finite_input & jnp.all(jnp.isfinite(monodromy))
    # LAPACK is not handed a non-finite matrix: the identity stands in, the results become NaN.
    multipliers, vectors = eig(jnp.where(finite, monodromy, eye))
    rates = jnp.log(jnp.abs(multipliers)) / (TWO_PI * period)
    exponents = jnp.log(multipliers) / period  # principal branch: Im in (-pi Omega, pi Omega] rad/s
    # The roll angle of each mode x_j(t) = Phi(t) v_j at the steps, without its Floquet factor:
    # p_j(t) = theta_x(t) exp(-rho_j t) is periodic, its harmonics n Omega.
    ts = jnp.arange(steps) * h
    roll = roll_rows.astype(vectors.dtype) @ vectors  # (steps, n)
    periodic = roll * jnp.exp(-exponents[None, :] * ts[:, None])
    content = jnp.sqrt(jnp.mean(jnp.abs(periodic) ** 2, axis=0))
    spectrum = jnp.abs(jnp.fft.fft(periodic, axis=0))
    harmonic = jnp.fft.fftfreq(steps, 1.0 / steps)[jnp.argmax(spectrum, axis=0)]  # integer n
    frequencies = jnp.abs(jnp.imag(exponents) / TWO_PI + harmonic / period)
    shows_roll = content > ROLL_CONTENT_FLOOR * jnp.max(content)
    critical = jnp.argmax(jnp.where(shows_roll, rates, -jnp.inf))
    growth = jnp.max(rates)
    nan = jnp.asarray(jnp.nan, dtype=rates.dtype)
    growth = jnp.where(finite, growth, nan)
    return FloquetStability(
        growth_rate=growth,
        stable=growth < 0,
        critical_frequency=jnp.where(finite, frequencies[critical], nan),
        status=jnp.where(finite, FLOQUET.ok, FLOQUET.solver_failure).astype(jnp.int32),
    )


def floquet_stability(params: RotorParams, Omega, *, steps_per_period: int = STEPS_PER_PERIOD) -> FloquetStability:
    """Linear stability of the rotating-frame equations for any blades, fast: for sweeps.

    The same linear system as ``floquet_analysis`` (``parameters.linearized``; every blade
    coefficient may differ per blade, any N >= 1, either fuselage), its monodromy Phi(T) by the
    classical fourth-order Runge-Kutta scheme with ``steps_per_period`` equal steps over one
    rotor period T = 1 / Omega. The field is linear, y' = A(t) y with A = [[0, I], [rows(t)]]:
    the acceleration rows are built at the step ends and midpoints all at once (the Jacobian of
    ``equations_of_motion.accelerations``, exact), then one scan steps the matrix Phi through
    the period, each RK4 stage a half-size matrix product. No step control, no while loop: a
    fixed cost, vmap- and jit-friendly.

    Accuracy. On an oscillation of angular frequency w, RK4 makes per step a relative error of
    the amplitude (w h)^6 / 144 and of the phase (w h)^5 / 120, h = T / steps. The fastest
    frequency of the rotating-frame solution is about f_max = Omega (1 + nu0) + P_x [Hz] (a blade
    lag nu0 Omega seen at the harmonics +/- Omega of the coefficients, the fuselage P_x), so
    z = 2 pi f_max T / steps = 2 pi (1 + nu0 + P_x / Omega) / steps. The growth rate takes the
    amplitude error directly, z^6 / (144 h) / (2 pi) Hz, and the frequency error, a relative
    z^4 / 120, through the coupling: a coupled mode's growth rate moves with the detuning of the
    modes at most by the order of the frequency shift itself, f_max z^4 / 120 Hz (away from the
    square-root edges of an undamped band). The bound stated for the growth rate is therefore

        |g - g_exact| <= f_max z^4 / 120   [Hz]       (``growth_rate_error_bound``)

    With the default 128 steps per period, at the preset's nu0 = 0.42, P_x = 1.03 Hz: z = 0.17,
    bound 1.2e-5 Hz at Omega = 0.5 Hz, 2.8e-6 Hz at 1.78 Hz, 2.6e-6 Hz at 4 Hz; the measured
    errors (against ``floquet_analysis``, both fuselages, 0.5-4 Hz) are at most 1.5e-8 Hz, 200 to
    30000 times below it: the bound takes the fastest frequency's phase error at full weight.
    Halving the steps multiplies the error by 16 (measured). The eigenvalues add rounding only.

    critical_frequency. The Floquet exponent rho = log(mu) / T has its imaginary part only modulo
    2 pi Omega. For each mode the roll angle theta_x(t) of the solution Phi(t) v (v the
    eigenvector of mu), times exp(-rho t), is periodic; the dominant harmonic n of its samples at
    the steps (FFT) gives the fixed-frame frequency |Im(rho) / (2 pi) + n Omega| [Hz] that the
    roll motion shows (theta_x is a fixed-frame coordinate). The mode taken is the least-stable
    one with roll content (RMS of the samples above ``ROLL_CONTENT_FLOOR`` of the largest mode's):
    for identical blades (N >= 3) that is the least-stable coupled mode, whose roll is a pure
    exp(2 pi s t), so the frequency equals ``linear.linear_stability``'s critical_frequency
    Im(s); the reactionless blade modes (collective, differential) have no roll and are skipped
    -- also where one of them is the least stable overall (growth_rate is still the largest over
    all modes, as the multiblade analysis's). Harmonics above steps / 2 alias; with dissimilar
    blades the periodic factor has several harmonics and the dominant one is reported.

    params: RotorParams, rates in Hz; per-blade coefficients shape (..., N). Omega: rotor speed
    [Hz], > 0. steps_per_period: RK4 steps over one period (static, an integer >= 8).

    Batches (``gr_jax.batching``): params with leading batch dimensions, broadcast against those
    of Omega; every field gets the batch shape in front. Pure and jit/vmap-able; eigenvalues by
    ``linalg.eig`` (host LAPACK on a GPU: call it on chunks of at most a few thousand rotors).
    A non-finite monodromy (non-finite or absurd inputs, a traced Omega <= 0) gives status
    ``solver_failure`` and NaN, no exception. Raises ValueError for a concrete Omega <= 0 or a
    bad steps_per_period. Returns ``FloquetStability``.
    """
    steps = steps_per_period
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 8:
        raise ValueError(f"steps_per_period: must be an integer >= 8, got {steps!r}")
    if not isinstance(Omega, jax.core.Tracer) and np.any(np.asarray(Omega) <= 0):
        raise ValueError(f"Omega: Floquet analysis needs a rotor speed > 0 Hz (period 1/Omega), got {Omega}")
    return map_batch(lambda p, w: _floquet_stability(p, w, int(steps)), params,
                     jnp.asarray(Omega, dtype=jnp.float64), names=("Omega",))


def growth_rate_error_bound(params: RotorParams, Omega, steps_per_period: int = STEPS_PER_PERIOD) -> jax.Array:
    """The bound f_max z^4 / 120 [Hz] on the RK4 error of ``floquet_stability``'s growth rate.

    f_max = Omega + sqrt((nu0 Omega)^2 + omega_lag^2) + max(P_x, P_z) [Hz] (largest over the
    blades), z = 2 pi f_max / (Omega steps_per_period)
    (see ``floquet_stability``); Omega [Hz]; broadcast over a batch.
    """
    def largest(name):
        value = jnp.asarray(getattr(params, name))
        return jnp.max(value, axis=-1) if name in BLADE_COEFFICIENTS else value

    Omega = jnp.asarray(Omega, dtype=jnp.float64)
    P = jnp.maximum(params.P_x, params.P_z) if params.pitch else params.P_x
    f_max = Omega + jnp.sqrt((largest("nu0") * Omega) ** 2 + largest("omega_lag") ** 2) + P
    z = TWO_PI * f_max / (Omega * steps_per_period)
    return f_max * z**4 / 120.0
