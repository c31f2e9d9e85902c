"""Dissimilar blades (one degraded damper): the fixed-step Floquet stability of the rotating frame
against the adaptive monodromy and against time integration of the same linear equations."""

import jax.numpy as jnp
import numpy as np
import pytest

from gr_jax.analyses.floquet import floquet_analysis, floquet_stability, growth_rate_error_bound
from gr_jax.analyses.time_integration import IntegrationOptions, simulate_history
from gr_jax.parameters import tang_dowell_1986
from gr_jax.results import FLOQUET, INTEGRATION

OMEGAS = jnp.array([0.8, 1.3, 1.78, 2.4, 3.2])


@pytest.mark.parametrize("N, n_b", [(3, [0.3, 0.3, 0.0]), (4, [0.05, 0.2, 0.05, 0.2])], ids=["N3-failed", "N4-two-dampers"])
def test_dissimilar_blades_fixed_step_equals_adaptive_within_the_step_bound(N, n_b):
    params = tang_dowell_1986(N=N, n_b=n_b)
    fast = floquet_stability(params, OMEGAS)
    adaptive = floquet_analysis(params, OMEGAS)
    assert np.all(fast.status == FLOQUET.ok) and np.all(adaptive.status == FLOQUET.ok)
    # The RK4 bound f_max z^4 / 120 (floquet_stability's docstring) holds for any blades: it
    # depends on the fastest frequency, not on the blades being equal.
    bound = np.asarray(growth_rate_error_bound(params, OMEGAS))
    np.testing.assert_array_less(np.abs(fast.growth_rate - adaptive.growth_rate), bound)
    # Dissimilar blades are not the rotor with the mean damper: its growth rate differs by far
    # more than the bound (the check has something to detect).
    mean = floquet_analysis(tang_dowell_1986(N=N, n_b=float(np.mean(n_b))), OMEGAS).growth_rate
    assert np.max(np.abs(fast.growth_rate - mean)) > 100 * np.max(bound)


# A viscous rotor with gear damping, linear throughout (m_hx = 0: no hydraulic gear law), stable
# with every damper (growth rate -0.044 Hz at 2 Hz; -0.024 to -0.128 Hz at 1.5-2.4 Hz) and
# unstable with blade 0's damper failed (+0.033 Hz at 2 Hz).
FAILED_OMEGA = 2.0
NOMINAL_N_B = 0.3


def _viscous_rotor(n_b):
    return tang_dowell_1986(blade_damper="viscous", m_hx=0.0, n_x=0.2, n_b=n_b)


@pytest.fixture(scope="module")
def failed_damper():
    nominal = _viscous_rotor(NOMINAL_N_B)
    failed = _viscous_rotor([0.0, NOMINAL_N_B, NOMINAL_N_B])
    # 40 periods, 64 samples each; Dopri8 at rtol 1e-10 (the growth over 40 periods, a factor
    # ~60, is integrated to ~1e-9 relative: far below the fit's own error).
    periods, per_period = 40, 64
    T = 1.0 / FAILED_OMEGA
    ts = jnp.arange(periods * per_period) * (T / per_period)
    options = IntegrationOptions(method="dopri8", rtol=1e-10, atol=1e-18)
    start = dict(theta_x0=1e-6, xi0=[1e-6, 0.0, -5e-7])  # small: the growth stays below `bound`
    histories = {name: simulate_history(p, FAILED_OMEGA, ts, options=options, **start)
                 for name, p in (("nominal", nominal), ("failed", failed))}
    rolls = {name: np.asarray(h.theta_x).reshape(periods, per_period) for name, h in histories.items()}
    return nominal, failed, histories, rolls, T


def _growth_per_period_fit(roll, first_period):
    """|mu| of the dominant conjugate pair from roll samples at whole periods: at each phase
    within the period, theta_x(t + k T) = c mu^k + conj(c mu^k) (+ decayed modes), which obeys
    theta_{k+2} = a theta_{k+1} + b theta_k with b = -|mu|^2 at every phase: one least-squares
    fit of (a, b) over all phases and periods from ``first_period`` on (Prony's method)."""
    x = roll[first_period:]
    lhs = np.stack([x[1:-1].ravel(), x[:-2].ravel()], axis=1)
    (a, b), *_ = np.linalg.lstsq(lhs, x[2:].ravel(), rcond=None)
    return np.sqrt(-b)


def test_failed_damper_grows_at_the_floquet_rate_in_time_integration(failed_damper):
    nominal, failed, histories, rolls, T = failed_damper
    # (identical blades: the Floquet rate is the multiblade one, tests/test_floquet.py)
    assert np.all(np.asarray(floquet_stability(nominal, jnp.array([1.5, FAILED_OMEGA, 2.4])).growth_rate) < -0.02)
    floquet = floquet_stability(failed, FAILED_OMEGA)
    assert int(floquet.status) == FLOQUET.ok and not bool(floquet.stable)
    g = float(floquet.growth_rate)
    assert g > 0.02
    assert int(histories["failed"].status) == INTEGRATION.settled  # integrated to the end
    # The fitted rate over whole periods, from period 15 on: the other modes, at least
    # delta = g - g_2 slower (g_2 the second distinct Floquet rate), are then down by
    # exp(-2 pi delta t_15) relative to the dominant pair; that residual is the fit's error
    # scale on log|mu| per period, so on the rate: residual / (2 pi T), with a factor 10 margin.
    first = 15
    rates = np.asarray(floquet_analysis(failed, FAILED_OMEGA).growth_rates)
    second = rates[np.abs(rates - rates[0]) > 1e-6][0]
    residual = np.exp(-2 * np.pi * (rates[0] - second) * first * T)
    # Plus the RK4 bound of floquet_stability itself.
    tolerance = 10 * residual / (2 * np.pi * T) + float(growth_rate_error_bound(failed, FAILED_OMEGA))
    fitted = np.log(_growth_per_period_fit(rolls["failed"], first)) / (2 * np.pi * T)
    assert abs(fitted - g) < tolerance, (fitted, g, tolerance)
    assert tolerance < 0.1 * g  # the comparison is sharp enough to mean something


def test_nominal_dampers_decay_in_the_same_integration(failed_damper):
    nominal, _, histories, rolls, _ = failed_damper
    assert bool(floquet_stability(nominal, FAILED_OMEGA).stable)
    peak = np.max(np.abs(rolls["nominal"]), axis=1)
    # Rate -0.044 Hz: over the last 30 of 40 periods (15 s) the envelope falls by
    # exp(-2 pi 0.044 15) ~ 0.016; ask for a factor 0.1 (the per-period peak ripples: the roll
    # frequency is not a multiple of Omega).
    assert peak[-1] < 0.1 * peak[:10].max()
    assert np.all(np.diff(np.log(peak[10::5])) < 0)
