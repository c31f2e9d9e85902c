"""Multiblade linear stability: eigenvalues, the least-stable mode, the unstable band of the preset."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gr_jax.analyses.linear import (
    BandsOptions,
    LinearStability,
    UnstableBands,
    critical_mode,
    coupled_eigenvalues,
    growth_rate,
    linear_stability,
    multiblade_eigenvalues,
    unstable_bands,
)
from gr_jax.models.multiblade import coupled_matrices
from gr_jax.parameters import TANG_DOWELL_1986_ASSUMED, TANG_DOWELL_1986_GIVEN, tang_dowell_1986

# Eigenvalues of a well-conditioned 6x6 / 8x8 matrix with O(1) entries are accurate to a few ulp
# times the condition number: 1e-10 is a safe bound for "equal up to round-off".
ROUND_OFF = 1e-10

COLEMAN_SPEED = TANG_DOWELL_1986_GIVEN["P_x"] / (1.0 - TANG_DOWELL_1986_ASSUMED["nu0"][0])  # 1.78 Hz


@pytest.mark.parametrize("fuselage", ["roll", "roll_pitch"])
@pytest.mark.parametrize("N", [3, 4, 5])
def test_eigenvalue_count_order_and_reactionless_modes(N, fuselage):
    params = tang_dowell_1986(N=N, fuselage=fuselage)
    eigenvalues = np.asarray(multiblade_eigenvalues(params, COLEMAN_SPEED))
    n_dofs = 4 if fuselage == "roll_pitch" else 3
    assert eigenvalues.shape == (2 * (N + n_dofs - 2),)
    assert np.all(np.diff(eigenvalues.real) <= 0)
    # A real matrix: the spectrum is closed under conjugation.
    np.testing.assert_allclose(np.sort_complex(eigenvalues), np.sort_complex(eigenvalues.conj()), atol=ROUND_OFF)
    # N - 2 reactionless pairs, each the isolated blade: real part -n_b, frequency
    # sqrt(nu0^2 Omega^2 - n_b^2).
    nb, nu0 = TANG_DOWELL_1986_GIVEN["n_b"], TANG_DOWELL_1986_ASSUMED["nu0"][0]
    blade_freq = np.sqrt((nu0 * COLEMAN_SPEED) ** 2 - nb**2)
    is_blade = np.isclose(eigenvalues, -nb + 1j * blade_freq, atol=ROUND_OFF) | np.isclose(
        eigenvalues, -nb - 1j * blade_freq, atol=ROUND_OFF)
    assert is_blade.sum() >= 2 * (N - 2)
    # The spectrum is the coupled block plus those pairs.
    coupled = np.asarray(coupled_eigenvalues(params, COLEMAN_SPEED))
    assert coupled.shape == (2 * n_dofs,)
    rest = np.concatenate([coupled, np.tile([-nb + 1j * blade_freq, -nb - 1j * blade_freq], N - 2)])
    np.testing.assert_allclose(np.sort_complex(eigenvalues), np.sort_complex(rest), atol=ROUND_OFF)


@pytest.mark.parametrize("fuselage", ["roll", "roll_pitch"])
def test_linear_stability_fields_and_critical_mode(fuselage):
    params = tang_dowell_1986(fuselage=fuselage, eps3=0.7, P_z=1.3)
    result = linear_stability(params, COLEMAN_SPEED)
    assert isinstance(result, LinearStability)
    n_dofs = 4 if fuselage == "roll_pitch" else 3
    assert result.growth_rate > 0 and not result.stable  # 1.78 Hz is in the band
    assert result.growth_rate == pytest.approx(float(np.max(result.eigenvalues.real)), abs=0)
    freqs = np.asarray(result.modal_frequencies)
    assert freqs.shape == (n_dofs,) and np.all(freqs > 0) and np.all(np.diff(freqs) >= 0)
    np.testing.assert_allclose(np.sort(freqs), np.sort(result.coupled_eigenvalues.imag[result.coupled_eigenvalues.imag > 0]),
                               atol=ROUND_OFF)
    s, q = critical_mode(params, COLEMAN_SPEED)
    assert s == result.critical_eigenvalue and float(s.real) == pytest.approx(float(result.growth_rate), abs=ROUND_OFF)
    assert result.critical_frequency > 0
    np.testing.assert_allclose(q, result.critical_mode, atol=ROUND_OFF)
    assert q.shape == (n_dofs,) and q[2] == 1.0 + 0.0j
    # The shape solves the quadratic eigenproblem (s^2 M + s C + K) q = 0 of the coupled block.
    M, C, K = (np.asarray(m) for m in coupled_matrices(params, COLEMAN_SPEED))
    residual = (s**2 * M + s * C + K) @ np.asarray(q)
    assert np.max(np.abs(residual)) < ROUND_OFF
    # Ground resonance is a regressing lag whirl: xi_c ~ i xi_s. Only approximately, the exact
    # mode also holds a small advancing component (about 10 % of the amplitude at the preset).
    assert abs(q[1] - 1j * q[0]) < 0.2 * abs(q[0])


def test_preset_unstable_band():
    params = tang_dowell_1986()
    bands = unstable_bands(params, 0.5, 4.0, options=BandsOptions(num=201, xtol=1e-6, max_bands=4))
    assert isinstance(bands, UnstableBands)
    assert int(bands.count) == 1 and not bool(bands.truncated)
    assert bands.edges.shape == (4, 2) and np.all(np.isnan(bands.edges[1:]))
    lower, upper = (float(e) for e in bands.edges[0])
    assert not bands.open_lower[0] and not bands.open_upper[0]
    # docs/model.md section 7: "the linear unstable band is then about 1.11-2.63 Hz".
    assert lower == pytest.approx(1.11, abs=0.01) and upper == pytest.approx(2.63, abs=0.01)
    assert lower < COLEMAN_SPEED < upper
    assert np.all(bands.edge_error[0] <= 0.5e-6)
    # Bisection to a bracket of xtol puts the root within xtol/2 of the reported edge, so the
    # growth rate changes sign between edge - 1e-6 and edge + 1e-6.
    assert growth_rate(params, lower - 1e-6) < 0 < growth_rate(params, lower + 1e-6)
    assert growth_rate(params, upper - 1e-6) > 0 > growth_rate(params, upper + 1e-6)


def test_band_touching_the_scan_limits_is_flagged_open():
    params = tang_dowell_1986()
    inside = unstable_bands(params, 1.5, 2.0, options=BandsOptions(num=11))
    assert int(inside.count) == 1
    np.testing.assert_allclose(inside.edges[0], [1.5, 2.0], rtol=0, atol=1e-15)
    assert bool(inside.open_lower[0]) and bool(inside.open_upper[0])
    np.testing.assert_array_equal(inside.edge_error[0], [0.0, 0.0])
    upper_only = unstable_bands(params, 1.5, 3.0, options=BandsOptions(num=11))
    assert bool(upper_only.open_lower[0]) and not bool(upper_only.open_upper[0])
    assert float(upper_only.edges[0, 1]) == pytest.approx(2.627, abs=1e-3)
    stable = unstable_bands(params, 3.0, 4.0, options=BandsOptions(num=11))
    assert int(stable.count) == 0 and np.all(np.isnan(stable.edges))


def test_more_bands_than_max_bands_sets_truncated():
    # A stiff pitch mode (P_z = 2.5 Hz) has its own Coleman speed P_z / (1 - nu0) = 4.3 Hz, well
    # above the roll band: two separate bands (about 1.07-2.60 and 3.39-6.69 Hz).
    params = tang_dowell_1986(fuselage="roll_pitch", P_z=2.5, eps3=1.0)
    bands = unstable_bands(params, 0.5, 8.0, options=BandsOptions(num=301, max_bands=4))
    assert int(bands.count) == 2 and not bool(bands.truncated)
    assert bands.edges[0, 0] < TANG_DOWELL_1986_GIVEN["P_x"] / (1 - 0.4213) < bands.edges[0, 1]
    assert bands.edges[0, 1] < bands.edges[1, 0] < 2.5 / (1 - 0.4213) < bands.edges[1, 1]
    one = unstable_bands(params, 0.5, 8.0, options=BandsOptions(num=301, max_bands=1))
    assert int(one.count) == 1 and bool(one.truncated)
    np.testing.assert_allclose(one.edges[0], bands.edges[0], atol=1e-12)


@pytest.mark.parametrize("N", [1, 2])
def test_fewer_than_three_blades_is_rejected(N):
    params = tang_dowell_1986(N=N)
    for call in (lambda: multiblade_eigenvalues(params, 1.78), lambda: linear_stability(params, 1.78),
                 lambda: critical_mode(params, 1.78), lambda: unstable_bands(params, 0.5, 4.0),
                 lambda: coupled_eigenvalues(params, 1.78)):
        with pytest.raises(ValueError, match=rf"N: .*N >= 3.*N={N}"):
            call()


def test_empty_scan_is_rejected():
    with pytest.raises(ValueError, match="Omega_min: the scan needs Omega_min < Omega_max"):
        unstable_bands(tang_dowell_1986(), 2.0, 1.0)


def test_vmap_equals_loop_and_compiles_once():
    base = tang_dowell_1986()
    omegas = jnp.array([0.9, 1.5, 1.78, 2.4, 3.0])
    n_bs = jnp.array([0.0, 0.03067, 0.08])
    W, NB = (a.reshape(-1) for a in jnp.meshgrid(omegas, n_bs, indexing="ij"))

    @jax.jit
    @eqx.debug.assert_max_traces(max_traces=1)
    def batched(n_b, omega):
        return jax.vmap(lambda nb, w: linear_stability(base.replace(n_b=nb), w))(n_b, omega)

    result = batched(NB, W)
    for i in range(W.shape[0]):
        single = linear_stability(base.replace(n_b=float(NB[i])), float(W[i]))
        for name in LinearStability._fields:
            np.testing.assert_allclose(np.asarray(getattr(result, name))[i], np.asarray(getattr(single, name)),
                                       atol=ROUND_OFF, err_msg=name)
    batched(NB * 1.1, W + 0.01)  # new values, same shapes: no retrace (assert_max_traces)

    P_xs = jnp.array([0.9, 1.03, 1.2])

    @jax.jit
    @eqx.debug.assert_max_traces(max_traces=1)
    def batched_bands(P_x):
        return jax.vmap(lambda px: unstable_bands(base.replace(P_x=px), 0.5, 4.0, options=BandsOptions(num=101, max_bands=2)))(P_x)

    bands = batched_bands(P_xs)
    for i, px in enumerate(P_xs):
        single = unstable_bands(base.replace(P_x=float(px)), 0.5, 4.0, options=BandsOptions(num=101, max_bands=2))
        for name in UnstableBands._fields:
            np.testing.assert_allclose(np.asarray(getattr(bands, name))[i], np.asarray(getattr(single, name)),
                                       atol=1e-12, err_msg=name)
    assert np.all(np.asarray(bands.count) == 1)
    # A stiffer fuselage needs a faster rotor: the band moves up with P_x.
    assert np.all(np.diff(np.asarray(bands.edges[:, 0, 0])) > 0)
    batched_bands(P_xs * 0.95)


def test_undamped_system_is_marginal_outside_the_band():
    # With no damping at all the coupled system is gyroscopic-conservative: its spectrum is
    # symmetric about the imaginary axis (s -> -conj(s)), so outside the coalescence band every
    # eigenvalue is on the imaginary axis and the growth rate is 0 up to round-off.
    params = tang_dowell_1986(n_b=0.0, n_x=0.0)
    for omega in (0.5, 0.9, 3.0, 4.0):
        eigenvalues = np.asarray(multiblade_eigenvalues(params, omega))
        assert np.max(np.abs(eigenvalues.real)) < 1e-12, omega
    for omega in (1.3, COLEMAN_SPEED, 2.4):
        eigenvalues = np.asarray(multiblade_eigenvalues(params, omega))
        assert eigenvalues[0].real > 1e-3
        mirrored = -eigenvalues.conj()
        assert np.max(np.min(np.abs(eigenvalues[:, None] - mirrored[None, :]), axis=1)) < ROUND_OFF
    # Marginal round-off (+/-1e-16) needs a threshold, else it shows as noise bands.
    undamped = unstable_bands(params, 0.5, 4.0, options=BandsOptions(threshold=1e-12))
    assert int(undamped.count) == 1
    assert undamped.edges[0, 0] < COLEMAN_SPEED < undamped.edges[0, 1]


def test_fuselage_damping_alone_destabilises_the_regressing_lag_mode():
    # For nu0 < 1 the regressing lag mode has negative energy in the fixed frame: damping only
    # the fuselage (n_b = 0) makes it grow at every rotor speed, far from the band too (the
    # classical result that ground resonance needs blade damping).
    params = tang_dowell_1986(n_b=0.0)
    for omega in (0.5, 0.9, 3.0, 4.0):
        assert growth_rate(params, omega) > 0, omega
    assert growth_rate(tang_dowell_1986(), 0.9) < 0
