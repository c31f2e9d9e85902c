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

from ..models.equations_of_motion import rotating_frame_rhs, state_size
from ..parameters import RotorParams, in_seconds, linearized

TWO_PI = 2.0 * math.pi


class FloquetResult(NamedTuple):
    """Floquet analysis of the linear rotating-frame system at one rotor speed.

    Attributes:
        growth_rates: log|mu| / (2 pi T) for every multiplier [Hz], sorted descending
            (state_size values: 2 (N + 1) roll, 2 (N + 2) roll and pitch).
        growth_rate: the largest of them [Hz]; > 0 is ground resonance.
        multipliers: Floquet multipliers mu, in the order of growth_rates.
        exponents: log(mu) / T [1/s] (principal branch of the logarithm), same order.
        monodromy: the state-transition matrix over one rotor period, in the state order of
            ``models.equations_of_motion`` (blade lags [xi~], fuselage angles, then rates [1/s]).
        success: the integration finished (diffrax reported success); if False the other
            fields are not meaningful (e.g. raise max_steps).
        num_steps: accepted integration steps.
    """

    growth_rates: jax.Array
    growth_rate: jax.Array
    multipliers: jax.Array
    exponents: jax.Array
    monodromy: jax.Array
    success: jax.Array
    num_steps: jax.Array


def _column_field(t, Phi, args):
    params_s, omega_rad_s = args
    return jax.vmap(lambda y: rotating_frame_rhs(t, y, params_s, omega_rad_s), in_axes=1, out_axes=1)(Phi)


@eqx.filter_jit
def _floquet(params: RotorParams, omega, rtol, atol, max_steps: int) -> FloquetResult:
    params_s = in_seconds(linearized(params))
    omega_rad_s = TWO_PI * omega
    period = 1.0 / omega
    n = state_size(params)
    solution = diffrax.diffeqsolve(
        diffrax.ODETerm(_column_field),
        diffrax.Dopri8(),
        t0=jnp.zeros_like(period),
        t1=period,
        dt0=period / 64.0,
        y0=jnp.eye(n),
        args=(params_s, omega_rad_s),
        saveat=diffrax.SaveAt(t1=True),
        stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol),
        max_steps=max_steps,
        throw=False,
    )
    monodromy = solution.ys[-1]
    multipliers = jnp.linalg.eigvals(monodromy)
    rates = jnp.log(jnp.abs(multipliers)) / (TWO_PI * period)
    order = jnp.argsort(-rates)
    rates, multipliers = rates[order], multipliers[order]
    return FloquetResult(
        growth_rates=rates,
        growth_rate=rates[0],
        multipliers=multipliers,
        exponents=jnp.log(multipliers) / period,
        monodromy=monodromy,
        success=solution.result == diffrax.RESULTS.successful,
        num_steps=solution.stats["num_accepted_steps"],
    )


def floquet_analysis(params: RotorParams, omega, *, rtol=1e-12, atol=1e-12,
                     max_steps: int = 4096) -> FloquetResult:
    """Floquet multipliers and growth rates of the linearised rotating-frame equations.

    params: RotorParams (any N >= 1, either fuselage; its nonlinear dampers are dropped by
    ``parameters.linearized``, so only n_b, n_x, n_z and the couplings enter); omega: rotor
    speed [Hz], > 0; rtol, atol: step-size control of the Dopri8 integration over one period
    (dynamic); max_steps: static cap (a solve that hits it reports success=False, no exception,
    so that one bad point does not stop a vmapped sweep).

    Pure and jit/vmap-able over batches of parameters and rotor speeds. Accuracy: the
    multipliers carry the integration error (~rtol) relative to the largest |mu|, so the growth
    rates are good to about rtol * max|mu| / (2 pi T |mu|) Hz, far below 1e-6 Hz here.
    Returns ``FloquetResult``.
    """
    if not isinstance(omega, jax.core.Tracer) and np.any(np.asarray(omega) <= 0):
        raise ValueError(f"omega: Floquet analysis needs a rotor speed > 0 Hz (period 1/omega), got {omega}")
    return _floquet(params, jnp.asarray(omega, dtype=jnp.float64), jnp.asarray(rtol, jnp.float64), jnp.asarray(atol, jnp.float64), int(max_steps))


def floquet_growth_rates(params: RotorParams, omega, **options) -> jax.Array:
    """All Floquet growth rates [Hz], sorted descending (see ``floquet_analysis``)."""
    return floquet_analysis(params, omega, **options).growth_rates


def floquet_growth_rate(params: RotorParams, omega, **options) -> jax.Array:
    """The largest Floquet growth rate [Hz] (see ``floquet_analysis``)."""
    return floquet_analysis(params, omega, **options).growth_rate
