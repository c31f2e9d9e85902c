"""Floquet multipliers of the rotating-frame equations: the independent check of the multiblade analysis."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gr_jax.analyses.floquet import (
    FloquetOptions, FloquetResult, FloquetStability, floquet_analysis, floquet_growth_rate, floquet_growth_rates,
    floquet_stability, growth_rate_error_bound,
)
from gr_jax.analyses.linear import linear_stability, multiblade_eigenvalues
from gr_jax.models.equations_of_motion import state_size
from gr_jax.parameters import tang_dowell_1986
from gr_jax.results import FLOQUET

# Rotor speeds [Hz] outside (0.8, 3.2) and inside (1.3, 1.78, 2.4) the preset's band 1.11-2.63 Hz.
OMEGAS = jnp.array([0.8, 1.3, 1.78, 2.4, 3.2])

# Dopri8 at rtol = atol = 1e-12 over one period (about 50 steps) gives a monodromy matrix good to
# ~1e-11 relative to its largest multiplier (|mu| <= exp(2 pi 0.15 / 1.3) ~ 2); a growth rate
# log|mu| / (2 pi T) then carries ~1e-11 * Omega / (2 pi |mu|) < 1e-11 Hz. The measured agreement
# is ~1e-13 Hz; 1e-9 Hz keeps a wide margin and is still far inside the 1e-6 Hz required.
AGREEMENT = 1e-9


@pytest.mark.parametrize(
    "N, overrides",
    [
        (3, dict()),
        pytest.param(4, dict(), marks=pytest.mark.slow),
        (5, dict()),
        pytest.param(3, dict(fuselage="roll_pitch"), marks=pytest.mark.slow),
        (4, dict(fuselage="roll_pitch", eps3=0.6, P_z=1.4, n_z=0.05)),
        pytest.param(5, dict(fuselage="roll_pitch", eps3=1.5, P_z=0.8), marks=pytest.mark.slow),
    ],
    ids=["N3-roll", "N4-roll", "N5-roll", "N3-pitch", "N4-pitch-aniso", "N5-pitch-aniso"],
)
def test_floquet_growth_rates_equal_multiblade_real_parts(N, overrides):
    params = tang_dowell_1986(N=N, **overrides)
    floquet = jax.vmap(lambda w: floquet_analysis(params, w))(OMEGAS)
    assert np.all(floquet.status == FLOQUET.ok)
    multiblade = jax.vmap(lambda w: jnp.real(multiblade_eigenvalues(params, w)))(OMEGAS)
    assert floquet.growth_rates.shape == multiblade.shape == (OMEGAS.shape[0], state_size(params))
    # Every mode, not only the least stable: both sets sorted descending.
    difference = np.max(np.abs(np.asarray(floquet.growth_rates) - np.asarray(multiblade)))
    assert difference < AGREEMENT, difference
    np.testing.assert_allclose(floquet.growth_rate, multiblade[:, 0], rtol=0, atol=AGREEMENT)
    # The scan covers both regimes (the preset's band is 1.11-2.63 Hz; pitch moves it).
    assert np.any(multiblade[:, 0] > 0) and np.any(multiblade[:, 0] < 0)
    if "eps3" not in overrides:
        assert np.all(multiblade[1:4, 0] > 0) and np.all(multiblade[[0, 4], 0] < 0)


def test_single_call_equals_the_vmapped_one_and_fields():
    params = tang_dowell_1986()
    single = floquet_analysis(params, 1.78)
    assert isinstance(single, FloquetResult)
    batched = jax.vmap(lambda w: floquet_analysis(params, w))(OMEGAS)
    np.testing.assert_allclose(single.growth_rates, batched.growth_rates[2], rtol=0, atol=1e-12)
    np.testing.assert_allclose(floquet_growth_rates(params, 1.78), single.growth_rates, rtol=0, atol=0)
    assert floquet_growth_rate(params, 1.78) == single.growth_rates[0]
    # Exponents and multipliers are consistent: |mu| = exp(Re(rho) T), T = 1 / Omega.
    np.testing.assert_allclose(np.abs(single.multipliers), np.exp(single.exponents.real / 1.78), rtol=1e-12)
    np.testing.assert_allclose(single.growth_rates, single.exponents.real / (2 * np.pi), rtol=1e-12)
    assert single.monodromy.shape == (8, 8) and int(single.num_steps) > 0


@pytest.mark.parametrize("N, fuselage", [(1, "roll"), (2, "roll_pitch")])
def test_floquet_works_for_one_and_two_blades(N, fuselage):
    # eps1 = 0 makes the system block-triangular (the blades drive the fuselage, not back), so
    # the multipliers are those of the isolated blade (N times -n_b +/- i nu0 Omega...) and of the
    # isolated fuselage (-n_x, -n_z): exact growth rates known for any N.
    params = tang_dowell_1986(N=N, eps1=0.0, fuselage=fuselage, n_z=0.05)
    rates = np.asarray(floquet_growth_rates(params, 1.78))
    expected = [-0.03067] * (2 * N) + [-0.0315] * 2 + ([-0.05] * 2 if fuselage == "roll_pitch" else [])
    np.testing.assert_allclose(rates, sorted(expected, reverse=True), rtol=0, atol=AGREEMENT)


def test_undamped_two_bladed_monodromy_is_symplectic():
    # With no damping the rotating-frame equations are a time-periodic Lagrangian system, so the
    # monodromy matrix is symplectic: multipliers come in pairs (mu, 1/mu) and the growth rates
    # in pairs (r, -r). N = 2 has truly periodic coefficients (no multiblade transformation
    # applies), and at 0.8 Hz the undamped two-bladed rotor is unstable.
    params = tang_dowell_1986(N=2, n_b=0.0, n_x=0.0, n_z=0.0, fuselage="roll_pitch")
    rates = np.asarray([floquet_growth_rates(params, w) for w in (0.8, 1.78, 3.2)])
    np.testing.assert_allclose(rates + rates[:, ::-1], 0.0, rtol=0, atol=AGREEMENT)
    assert rates[0, 0] > 1e-2


@pytest.mark.slow  # max_steps is static: one more compile
def test_failed_integration_is_data_not_an_exception():
    result = floquet_analysis(tang_dowell_1986(), 1.78, options=FloquetOptions(max_steps=3))
    assert int(result.status) == FLOQUET.solver_failure


def test_nonpositive_rotor_speed_is_rejected():
    with pytest.raises(ValueError, match="Omega: .*> 0"):
        floquet_analysis(tang_dowell_1986(), 0.0)


# --------------------------------------------------------------------------------------------
# floquet_stability: the fixed-step monodromy for sweeps

# Stable (0.5, 0.8, 3.2, 4.0) and unstable (1.3, 1.78, 2.4) speeds of both fuselages.
SWEEP_OMEGAS = jnp.array([0.5, 0.8, 1.3, 1.78, 2.4, 3.2, 4.0])


@pytest.fixture(scope="module", params=["roll", "roll_pitch"])
def identical_blades(request):
    params = tang_dowell_1986(fuselage=request.param)
    return (params, floquet_stability(params, SWEEP_OMEGAS), linear_stability(params, SWEEP_OMEGAS),
            floquet_analysis(params, SWEEP_OMEGAS))


def test_fixed_step_growth_rate_equals_multiblade_and_adaptive_within_the_step_bound(identical_blades):
    params, fast, multiblade, adaptive = identical_blades
    assert np.all(fast.status == FLOQUET.ok)
    # The RK4 bound of the docstring, f_max z^4 / 120 (the fastest frequency's phase error per
    # unit time); the multiblade and the adaptive Floquet rates are exact to ~1e-11 Hz beside it.
    bound = np.asarray(growth_rate_error_bound(params, SWEEP_OMEGAS))
    assert np.all(bound < 2e-5)  # a meaningful check: the rates are 1e-2 - 2e-1 Hz
    np.testing.assert_array_less(np.abs(fast.growth_rate - multiblade.growth_rate), bound)
    np.testing.assert_array_less(np.abs(fast.growth_rate - adaptive.growth_rate), bound)
    np.testing.assert_array_equal(fast.stable, multiblade.stable)
    assert np.any(fast.stable) and not np.all(fast.stable)


def test_fixed_step_critical_frequency_is_the_multiblade_one(identical_blades):
    params, fast, multiblade, _ = identical_blades
    # For identical blades the least-stable coupled mode's roll is a pure exp(2 pi s t): its
    # frequency Im s is exact in the multiblade analysis, and the Floquet one carries the same
    # RK4 phase error as the rates (relative z^4 / 120 of the fastest frequency): the same bound.
    bound = np.asarray(growth_rate_error_bound(params, SWEEP_OMEGAS))
    np.testing.assert_array_less(np.abs(fast.critical_frequency - multiblade.critical_frequency), bound)


def test_fixed_step_error_falls_as_the_fourth_power_of_the_step():
    # Classical RK4: halving the step divides the error by 2^4 = 16 (asymptotically); a check
    # that the bound's order is the scheme's. 64 -> 128 steps at 1.78 Hz, against the adaptive.
    params = tang_dowell_1986()
    exact = float(floquet_analysis(params, 1.78).growth_rate)
    coarse = abs(float(floquet_stability(params, 1.78, steps_per_period=64).growth_rate) - exact)
    fine = abs(float(floquet_stability(params, 1.78, steps_per_period=128).growth_rate) - exact)
    assert 10.0 < coarse / fine < 25.0, (coarse, fine)


def test_fixed_step_vmap_equals_a_loop_of_single_calls():
    params = tang_dowell_1986(fuselage="roll_pitch")
    batched = floquet_stability(params, SWEEP_OMEGAS[:4])
    for i, w in enumerate(np.asarray(SWEEP_OMEGAS[:4])):
        single = floquet_stability(params, float(w))
        assert isinstance(single, FloquetStability) and single.growth_rate.shape == ()
        for name in ("growth_rate", "critical_frequency"):
            # Batched and single small matrix products may round differently: 1e-12 Hz.
            np.testing.assert_allclose(getattr(batched, name)[i], getattr(single, name), rtol=0, atol=1e-12)
        assert batched.status[i] == single.status and batched.stable[i] == single.stable


def test_fixed_step_non_finite_monodromy_is_a_status_not_an_exception():
    params = tang_dowell_1986()
    # A NaN rotor speed, and an absurd damping whose monodromy overflows, inside one vmap.
    result = floquet_stability(params, jnp.array([1.78, jnp.nan]))
    np.testing.assert_array_equal(result.status, [FLOQUET.ok, FLOQUET.solver_failure])
    assert np.isnan(result.growth_rate[1]) and np.isnan(result.critical_frequency[1]) and not result.stable[1]
    absurd = jax.vmap(lambda nb: floquet_stability(params.replace(n_b=nb), 1.78))(jnp.array([0.03067, -1e200]))
    np.testing.assert_array_equal(absurd.status, [FLOQUET.ok, FLOQUET.solver_failure])
    assert np.isnan(absurd.growth_rate[1]) and np.isfinite(absurd.growth_rate[0])


def test_fixed_step_bad_arguments_name_themselves():
    with pytest.raises(ValueError, match="steps_per_period: .*>= 8.*4"):
        floquet_stability(tang_dowell_1986(), 1.78, steps_per_period=4)
    with pytest.raises(ValueError, match="Omega: .*> 0"):
        floquet_stability(tang_dowell_1986(), -1.0)
