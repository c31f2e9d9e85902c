"""Floquet multipliers of the rotating-frame equations: the independent check of the multiblade analysis."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gr_jax.analyses.floquet import FloquetOptions, FloquetResult, floquet_analysis, floquet_growth_rate, floquet_growth_rates
from gr_jax.analyses.linear import multiblade_eigenvalues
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
