"""Harmonic balance (docs/model.md section 5): residual equations, Newton solver, branches, onset.

Tolerances follow from the method. Newton is run to atol = rtol = 1e-10 on the normalised
unknowns (O(1) numbers); it stops after a step smaller than that, and quadratic convergence makes
the returned root accurate to rounding (~1e-14). Comparisons between two computations of the
same root therefore use 1e-8 (rounding times the conditioning of the 4 x 4 / 6 x 6 Jacobian,
with margin); comparisons against numbers quoted in docs/model.md use the digits it gives.
"""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import brentq

from gr_jax.analyses import harmonic_balance as hb
from gr_jax.models import harmonic_balance as hbm
from gr_jax.models.dampers import blade_describing_function
from gr_jax.models.multiblade import coupled_state_matrix
from gr_jax.parameters import tang_dowell_1986

OMEGA = 1.78
ATOL = 1e-10  # the solver's default atol: a reported root has normalised residual below it


@pytest.fixture(scope="module")
def preset():
    return tang_dowell_1986()


@pytest.fixture(scope="module")
def preset_result(preset):
    return hb.limit_cycles(preset, OMEGA)


def multiblade_band(params):
    """Edges of the linear unstable band from the multiblade eigenvalues (scipy brentq)."""
    def growth(omega):
        return np.max(np.linalg.eigvals(np.asarray(coupled_state_matrix(params, omega))).real)
    return brentq(growth, 0.9, 1.5, xtol=1e-13), brentq(growth, 2.2, 3.0, xtol=1e-13)


# --------------------------------------------------------------------------------------------
# The equations


def test_normalized_residual_is_residual_over_amplitude():
    # Every damper kind and gear law at an arbitrary point: the two forms are the same equations.
    y = jnp.array([0.3, -0.7, 0.2, -0.1, math.log(0.8), 1.1])
    params = tang_dowell_1986(fuselage="roll_pitch", blade_damper="hydraulic_dry", sigma=0.4, m_db=0.03,
                              m_dx=0.01, m_dz=0.02)
    x = hbm.to_physical(params, y)
    np.testing.assert_allclose(hbm.normalized_residual(params, OMEGA, y) * 0.8,
                               hbm.residual(params, OMEGA, x), rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(hbm.to_normalized(params, x), y, rtol=1e-14, atol=1e-15)


@pytest.mark.parametrize("kind, coefficients", [
    ("hydraulic", dict(sigma=0.4)), ("dry_friction", dict(m_db=0.03)),
    ("combined", dict(sigma=0.4, m0=0.01, d=0.05)), ("hydraulic_dry", dict(sigma=0.4, m_db=0.03))])
def test_blade_equivalent_damping_is_describing_function_over_amplitude(kind, coefficients):
    params = tang_dowell_1986(blade_damper=kind, **coefficients)
    xi0, P = 0.37, 0.75
    c = {k: coefficients.get(k, 0.0) for k in ("sigma", "m_db", "m0", "d")}
    expected = blade_describing_function(kind, xi0 * P, **c) / xi0
    assert float(hbm.blade_equivalent_damping(params, xi0, P)) == pytest.approx(float(expected), rel=1e-14)
    # Signed form: odd in P (the P|P| of a hydraulic damper), so a spurious lam > Omega root is
    # at least a consistent balance.
    assert float(hbm.blade_equivalent_damping(params, xi0, -P)) == pytest.approx(-float(expected), rel=1e-14)


def test_linear_seed_mapping_matches_hb_onset(preset):
    # The mapping from the eigenvector (u = Re q_xi_s, w = -Im q_xi_s, lam = Im s) is checked
    # against the harmonic-balance onset, an independent solve of the a -> 0 equations: at the
    # onset speed the multiblade mode and the HB whirl are the same motion up to the progressing
    # whirl that HB leaves out (docs/model.md section 6). Measured: lam within 1 %, (u, w) within 5 %
    # of |(u, w)|. A sign error in w or u would make the difference >= 25 %; asserted 10 % / 2 %.
    onset = hb.hb_onset(preset)
    for k in range(2):
        omega = float(onset.Omega[k])
        seed = np.asarray(hb.linear_seed(preset, omega, theta_x0=1.0))
        assert seed[2] == 0.0  # log theta_x0 = log 1
        assert seed[3] == pytest.approx(float(onset.lam[k]), rel=0.02)
        shape = np.array([float(onset.u[k]), float(onset.w[k])])
        assert np.linalg.norm(seed[:2] - shape) < 0.1 * np.linalg.norm(shape)


# --------------------------------------------------------------------------------------------
# Limit cycles


def test_checked_value_from_model_md(preset_result):
    # docs/model.md section 5: sigma = 0.4, m_hx = 0.5, Omega = 1.78 Hz -> theta_x0 ~ 1.336,
    # xi0 ~ 0.839, lam ~ 1.030 Hz; asserted to the digits given (half a unit in the last one).
    # Also to 1e-8 against the value this solver gives (regression: theta_x0 = 1.3354687964578).
    r = preset_result
    assert int(r.n_branches) == 1
    # theta_x0 = 1.33547 here: "1.336" is its double rounding (1.3355 -> 1.336), so one unit
    # in the last digit is allowed for it.
    assert float(r.theta_x0[0]) == pytest.approx(1.336, abs=1e-3)
    assert float(r.xi0[0]) == pytest.approx(0.839, abs=5e-4)
    assert float(r.lam[0]) == pytest.approx(1.030, abs=5e-4)
    assert float(r.theta_x0[0]) == pytest.approx(1.3354687964578, rel=1e-8)
    assert bool(r.converged[0]) and not np.any(np.asarray(r.converged[1:]))
    assert np.all(np.isnan(np.asarray(r.theta_x0[1:])))


def test_residual_at_solution_is_below_tolerance(preset, preset_result):
    b = preset_result.branches
    x = jnp.stack([b.xi_c[0], b.xi_s[0], b.theta_x0[0], b.lam[0]])
    # Physical residual (independent of the normalisation) relative to the amplitude.
    res = np.max(np.abs(np.asarray(hbm.residual(preset, OMEGA, x)))) / float(b.theta_x0[0])
    assert res < ATOL
    assert float(b.residual_norm[0]) < ATOL
    assert 0 < int(b.iterations[0]) < 64
    assert float(b.xi0[0]) == pytest.approx(math.hypot(float(b.xi_c[0]), float(b.xi_s[0])), rel=1e-14)
    assert float(b.xi_s[0]) == pytest.approx(float(b.xi0[0] * jnp.sin(b.phi0[0])), rel=1e-12)


def test_hydraulic_amplitude_is_exactly_proportional_to_one_over_sigma():
    # m_hx = 0 and a purely hydraulic blade damper: scaling every amplitude by c and sigma by
    # 1/c leaves the equations unchanged (docs/model.md section 5), so sigma * theta_x0 is constant
    # and lam does not change. 1e-8: two independent Newton solves, each accurate to rounding.
    sigmas = np.array([0.4, 0.8, 1.0])
    params = tang_dowell_1986(m_hx=0.0)
    batch = params.replace(sigma=jnp.asarray(np.repeat(sigmas[:, None], 3, axis=1)))
    r = hb.limit_cycles(batch, jnp.full(3, OMEGA))
    assert np.all(np.asarray(r.n_branches) == 1)
    scaled = np.asarray(r.theta_x0[:, 0]) * sigmas
    np.testing.assert_allclose(scaled, scaled[0], rtol=1e-8)
    np.testing.assert_allclose(np.asarray(r.xi0[:, 0]) * sigmas, float(r.xi0[0, 0]) * sigmas[0], rtol=1e-8)
    np.testing.assert_allclose(np.asarray(r.lam[:, 0]), float(r.lam[0, 0]), rtol=1e-8)
    assert scaled[0] > 4.0  # very large at the paper's sigma = 1 (docs/model.md section 8, Fig. 3)


def test_roll_pitch_with_eps3_zero_reduces_to_roll(preset, preset_result):
    # eps3 = 0 decouples the pitch equations (their forcing is eps3 lam^2 xi); the blade rows
    # then see theta_zc = theta_zs = 0 and the roll solution must come back. 1e-8: same root
    # computed twice (see the module docstring).
    pitch = preset.replace(fuselage="roll_pitch", eps3=0.0)
    r = hb.limit_cycles(pitch, OMEGA)
    assert int(r.n_branches) == 1
    for name in ("theta_x0", "xi0", "phi0", "lam"):
        assert float(getattr(r, name)[0]) == pytest.approx(float(getattr(preset_result, name)[0]), rel=1e-8)
    assert abs(float(r.theta_z0[0])) < 1e-12


def test_roll_pitch_solution_satisfies_six_equations(preset):
    # The 2-DOF fuselage with every gear law on (hydraulic and dry friction in x and z). The
    # preset's pitch is isotropic (P_z = P_x, eps3 = eps2, n_z = n_x, m_hz = m_hx): the hub then
    # whirls in a circle, theta_zc = 0 and theta_zs = theta_x0 (substitute into the last two
    # equations: they become the roll ones). Gear dry friction adds a small threshold cycle.
    params = preset.replace(fuselage="roll_pitch", m_dx=0.005, m_dz=0.005)
    r = hb.limit_cycles(params, OMEGA)
    assert int(r.n_branches) == 2
    for k in range(2):
        b = jax.tree_util.tree_map(lambda v: v[k], r.branches)
        x = jnp.stack([b.xi_c, b.xi_s, b.theta_x0, b.theta_zc, b.theta_zs, b.lam])
        res = np.max(np.abs(np.asarray(hbm.residual(params, OMEGA, x)))) / float(b.theta_x0)
        assert res < ATOL
        assert float(b.theta_zs) == pytest.approx(float(b.theta_x0), rel=1e-8)
        assert abs(float(b.theta_zc)) < 1e-8 * float(b.theta_x0)
        assert 0 < float(b.lam) < OMEGA
    assert float(r.theta_x0[0]) < 0.01 < float(r.theta_x0[1])


def test_dry_friction_has_a_small_and_a_large_limit_cycle():
    # Dry friction in the blades (m_db = 0.03, no hydraulic blade damper, gear m_hx = 0.5): the
    # small cycle is the threshold a disturbance must exceed (~0.32 rad here, between the
    # paper's theta_x(0) = 0.30 and 0.35 of Figs. 11-13), the large one is limited by the gear.
    params = tang_dowell_1986(blade_damper="dry_friction", m_db=0.03)
    r = hb.limit_cycles(params, OMEGA)
    assert int(r.n_branches) == 2
    small, large = float(r.theta_x0[0]), float(r.theta_x0[1])
    assert 0 < small < large
    assert large / small > 2  # distinct roots, not one found twice
    assert np.all(np.asarray(r.residual_norm[:2]) < ATOL)
    assert np.all((np.asarray(r.lam[:2]) > 0) & (np.asarray(r.lam[:2]) < OMEGA))


@pytest.mark.slow  # one compilation per damper law (~5 s each on 2 cores)
@pytest.mark.parametrize("kind, coefficients, n_expected", [
    ("viscous", dict(), 1),                                    # only the gear limits it
    ("combined", dict(sigma=0.4, m0=0.02, d=0.1), 1),         # knee at 0.22, cycle beyond it
    ("hydraulic_dry", dict(sigma=0.4, m_db=0.03), 2),
])
def test_other_blade_dampers(kind, coefficients, n_expected):
    params = tang_dowell_1986(blade_damper=kind, **coefficients)
    r = hb.limit_cycles(params, OMEGA)
    assert int(r.n_branches) == n_expected
    for k in range(n_expected):
        b = jax.tree_util.tree_map(lambda v: v[k], r.branches)
        x = jnp.stack([b.xi_c, b.xi_s, b.theta_x0, b.lam])
        assert np.max(np.abs(np.asarray(hbm.residual(params, OMEGA, x)))) / float(b.theta_x0) < ATOL
    if kind == "combined":
        lag_rate = float(r.xi0[0]) * (OMEGA - float(r.lam[0]))
        assert lag_rate > math.sqrt(0.02 / 0.4)


def test_no_limit_cycle_outside_the_linear_band(preset):
    # Hydraulic dampers only: no limit cycle well below or above the band (1.11-2.63 Hz); near
    # the upper edge the branch folds (subcritical, up to ~2.73 Hz), so 2.9 Hz is used.
    batch = preset.replace(sigma=jnp.full((3, 3), 0.4))  # (the call signature of the tests above)
    r = hb.limit_cycles(batch, jnp.array([0.9, 2.9, OMEGA]))
    assert np.asarray(r.n_branches).tolist() == [0, 0, 1]
    assert not np.any(np.asarray(r.converged[:2]))
    assert np.all(np.isnan(np.asarray(r.theta_x0[:2])))


def test_vmap_equals_loop_and_grid_compiles_once(preset):
    sigmas = jnp.array([0.3, 0.5, 0.7])
    omegas = jnp.array([1.3, 1.78, 2.2])
    # A batch for jax.vmap has every leaf batched; the library's own batching broadcasts.
    batch = jax.tree_util.tree_map(lambda v: jnp.broadcast_to(v, (3,) + v.shape), preset)
    batch = batch.replace(sigma=jnp.broadcast_to(sigmas[:, None], (3, 3)))

    traced = eqx.debug.assert_max_traces(lambda p, w: hb.limit_cycles(p, w), max_traces=1)
    vmapped = jax.jit(jax.vmap(traced))
    out = vmapped(batch, omegas)
    loop = [hb.limit_cycles(preset.replace(sigma=float(s)), float(w)) for s, w in zip(sigmas, omegas)]
    # The library's own batching (sigma batched, the other leaves broadcast).
    builtin = hb.limit_cycles(preset.replace(sigma=jnp.broadcast_to(sigmas[:, None], (3, 3))), omegas)
    for name in ("theta_x0", "xi0", "phi0", "lam", "residual_norm"):
        expected = np.stack([np.asarray(getattr(single, name)) for single in loop])
        # vmapped and single calls run the same float64 arithmetic in a different order (the
        # batched LU / eig); 1e-10 allows rounding times the Jacobian's conditioning.
        tol = dict(rtol=1e-10, atol=1e-20) if name != "residual_norm" else dict(rtol=0, atol=ATOL)
        np.testing.assert_allclose(np.asarray(getattr(out, name)), expected, **tol)
        np.testing.assert_allclose(np.asarray(getattr(builtin, name)), expected, **tol)
    assert np.all(np.asarray(out.n_branches) == 1)

    # New values, same structure and shapes: no retrace of the user's jit (assert_max_traces) ...
    vmapped(batch.replace(n_b=jnp.full((3, 3), 0.031), P_x=jnp.full(3, 1.02)), omegas + 0.05)
    # ... and none of the library's compiled core when called directly with new values (the
    # single-point calls of ``loop`` above compiled it for these shapes).
    before = hb._limit_cycles_core._cache_size()
    hb.limit_cycles(preset.replace(sigma=0.55, m_hx=0.4), 1.5, options=hb.HBOptions(rtol=1e-11, atol=1e-11))
    hb.limit_cycles(preset.replace(sigma=0.45), 1.9, options=hb.HBOptions(seed_amplitudes=tuple(np.geomspace(0.01, 10, 10))))
    assert hb._limit_cycles_core._cache_size() == before


def test_gradient_of_amplitude_wrt_sigma_matches_finite_differences(preset):
    # Implicit-function-theorem gradient vs central differences. Error analysis of the FD in
    # float64: truncation h^2 |f'''| / 6 with f ~ c / sigma (|f'''| ~ 6 f / sigma^3 ~ 1e2 at
    # sigma = 0.4), rounding ~ delta / h with delta ~ 1e-14 the accuracy of a converged root.
    # h = 1e-4 gives ~2e-7 + 1e-10 absolute on f' ~ 2, i.e. ~1e-7 relative: well below the
    # asserted 1e-5.
    def amplitude(sigma, params=preset):
        return hb.solve_limit_cycle(params.replace(sigma=sigma), OMEGA).theta_x0

    sigma, h = 0.4, 1e-4
    grad = float(jax.grad(amplitude)(jnp.float64(sigma)))
    fd = (float(amplitude(sigma + h)) - float(amplitude(sigma - h))) / (2 * h)
    assert grad == pytest.approx(fd, rel=1e-5)
    assert grad < 0  # more blade damping, smaller limit cycle (docs/model.md section 8, Fig. 2)

    # Exact check: with m_hx = 0, theta_x0 = c / sigma, so d theta_x0 / d sigma = -theta_x0 / sigma.
    homogeneous = preset.replace(m_hx=0.0)
    value, grad0 = jax.value_and_grad(lambda s: amplitude(s, homogeneous))(jnp.float64(sigma))
    assert float(grad0) == pytest.approx(-float(value) / sigma, rel=1e-8)


def test_solve_limit_cycle_matches_branch_search(preset, preset_result):
    single = hb.solve_limit_cycle(preset, OMEGA, theta_x0_seed=0.5)
    assert bool(single.converged)
    assert float(single.theta_x0) == pytest.approx(float(preset_result.theta_x0[0]), rel=1e-8)
    # Restart from a returned solution: converges at once to the same root.
    again = hb.solve_limit_cycle(preset, OMEGA, single.y)
    assert float(again.theta_x0) == pytest.approx(float(single.theta_x0), rel=1e-12)
    assert int(again.iterations) <= 2


# --------------------------------------------------------------------------------------------
# Onset


def test_hb_onset_is_close_to_the_multiblade_boundary(preset):
    onset = hb.hb_onset(preset)
    assert int(onset.n_onsets) == 2
    low, high = (float(w) for w in onset.Omega[:2])
    edge_low, edge_high = multiblade_band(preset)
    # docs/model.md section 6: about 1 % off the exact boundary, because HB keeps only the regressing
    # whirl. Measured -0.85 % and -1.14 % at the preset; asserted within 2 %.
    assert abs(low / edge_low - 1) < 0.02
    assert abs(high / edge_high - 1) < 0.02
    assert np.all(np.asarray(onset.residual_norm[:2]) < 1e-12)
    # The amplitude -> 0 limit: just inside the onset the limit cycle is small, and at the onset
    # itself the normalised equations with a tiny amplitude are satisfied to O(amplitude).
    inside = hb.limit_cycles(preset, low * (1 + 1e-4))
    assert float(np.nanmin(np.asarray(inside.theta_x0))) < 1e-2
    y = jnp.array([onset.u[0], onset.w[0], math.log(1e-9), onset.lam[0]])
    assert np.max(np.abs(np.asarray(hbm.normalized_residual(preset, low, y)))) < 1e-8


def test_public_entry_points_check_structure(preset):
    with pytest.raises(ValueError, match="N >= 3"):
        hb.limit_cycles(tang_dowell_1986(N=2), OMEGA)
    with pytest.raises(ValueError, match="geometry"):
        hb.solve_limit_cycle(preset.replace(geometry="quadratic"), OMEGA)
    with pytest.raises(ValueError, match="identical blades"):
        hb.hb_onset(preset.replace(sigma=[0.4, 0.4, 0.0]))
