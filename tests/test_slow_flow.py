"""Slow flow (averaged amplitude-and-phase equations) of the regressing lag whirl.

Tolerances. Identities between two codings of the same equations hold to rounding: 1e-13
relative. Fixed points come from Newton solves converged to ~1e-14 on O(1) unknowns, so the
slow-flow rate there is ~1e-13 and 1e-10 is used. The trivial-state comparison with the
multiblade eigenvalues is not an identity: the slow flow keeps the regressing whirl only and is a
first-order expansion about i lam, so it is compared with the tolerance that those two
approximations leave (stated at each assertion, measured values in comments).
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gr_jax.analyses import harmonic_balance as hb
from gr_jax.analyses.continuation import branch_residual
from gr_jax.analyses.linear import linear_stability
from gr_jax.models import harmonic_balance as hbm
from gr_jax.models import slow_flow as sf
from gr_jax.parameters import linearized, tang_dowell_1986

OMEGA = 1.78

LAWS = [
    dict(),
    dict(fuselage="roll_pitch"),
    dict(fuselage="roll_pitch", blade_damper="hydraulic_dry", sigma=0.4, m_db=0.03, m_dx=0.01, m_dz=0.02),
    dict(blade_damper="combined", sigma=0.4, m0=0.02, d=0.1),
    dict(blade_damper="dry_friction", m_db=0.03),
]


@pytest.mark.parametrize("overrides", LAWS)
def test_residual_at_zero_phase_is_the_hb_residual(overrides):
    # The derivation's real form R(Y) must be Eq. 7 at theta_xs = 0, row by row, for every law.
    params = tang_dowell_1986(**overrides)
    x = (jnp.array([0.3, -0.7, 0.8, 0.2, -0.1, 1.1]) if params.pitch else jnp.array([0.3, -0.7, 0.8, 1.1]))
    Y, lam = sf._hb_state(params, x)
    expected = hbm.residual(params, OMEGA, x)
    np.testing.assert_allclose(sf.residual(params, OMEGA, lam, Y), expected, rtol=1e-13, atol=1e-15)
    # The continuation's residual (amplitude theta_x0 as an unknown, not its log) is the
    # normalised one of models.harmonic_balance.
    n = x.shape[0]
    v = hbm.to_normalized(params, x).at[n - 2].set(x[2])
    np.testing.assert_allclose(branch_residual(v, OMEGA, (params, OMEGA, "Omega")),
                               hbm.normalized_residual(params, OMEGA, hbm.to_normalized(params, x)),
                               rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize("fuselage", ["roll", "roll_pitch"])
def test_rate_matrix_is_the_frequency_derivative_of_the_linear_operator(fuselage):
    # Step 2 of the derivation: for the linear (viscous) system F(q; lam) = L(i lam) q, and B is
    # L'(i lam) = -i dF/dlam. Checked by autodiff of the residual with respect to lam.
    params = linearized(tang_dowell_1986(fuselage=fuselage))
    n = 6 if params.pitch else 4
    Y = jnp.array([0.3, -0.7, 0.8, 0.25, 0.2, -0.1])[:n]
    lam = 1.1
    S, X, Z = sf.to_complex(params, Y)
    q = jnp.stack([S, X, Z])[: n // 2]

    def F(l):
        out = sf.complex_residual(params, OMEGA, l, S, X, Z)
        return jnp.stack([jnp.real(c) for c in out] + [jnp.imag(c) for c in out])

    dF = jax.jacfwd(F)(lam)
    dF = (dF[:3] + 1j * dF[3:])[: n // 2]
    np.testing.assert_allclose(sf.complex_rate_matrix(params, OMEGA, lam) @ q, -1j * dF, rtol=1e-13, atol=1e-14)
    # and the real B_r (autodiff of the equations in the rates) is the same map
    dY = jnp.array([0.1, 0.2, -0.3, 0.4, 0.5, -0.6])[:n]
    dS, dX, dZ = sf.to_complex(params, dY)
    w = sf.complex_rate_matrix(params, OMEGA, lam) @ jnp.stack([dS, dX, dZ])[: n // 2]
    rows = sf._real_rows(params, w[0], w[1], w[2] if params.pitch else 0.0 * w[0])
    np.testing.assert_allclose(sf.rate_matrix(params, OMEGA, lam, Y) @ dY, rows, rtol=1e-13, atol=1e-14)


@pytest.mark.parametrize("overrides", LAWS)
def test_frame_invariance_dR_dlam_equals_B_times_phase_direction(overrides):
    # Step 5: shifting the frame frequency is a phase drift, dR/dlam = B_r(Y) v0(Y), at any
    # state (not only fixed points) and for every damper law: what makes the slow-flow
    # eigenvalue cross zero exactly at the HB folds.
    params = tang_dowell_1986(**overrides)
    n = 6 if params.pitch else 4
    Y = jnp.array([0.3, -0.7, 0.8, 0.25, 0.2, -0.1])[:n]
    lam = 1.1
    dR = jax.jacfwd(lambda l: sf.residual(params, OMEGA, l, Y))(lam)
    np.testing.assert_allclose(sf.rate_matrix(params, OMEGA, lam, Y) @ sf.phase_direction(params, Y), dR,
                               rtol=1e-12, atol=1e-13)


@pytest.mark.parametrize("fuselage", ["roll", "roll_pitch"])
def test_hb_solutions_are_fixed_points_with_one_phase_eigenvalue(fuselage):
    params = tang_dowell_1986(fuselage=fuselage)
    lc = hb.solve_limit_cycle(params, OMEGA)
    assert bool(lc.converged)
    x = hbm.to_physical(params, lc.y)
    Y, lam = sf._hb_state(params, x)
    assert float(jnp.max(jnp.abs(sf.vector_field(params, OMEGA, lam, Y)))) < 1e-10
    # The whole phase circle: rotating every complex amplitude by phi is again a fixed point.
    S, X, Z = sf.to_complex(params, Y)
    rotated = sf.to_real(params, *(c * np.exp(0.7j) for c in (S, X, Z)))
    assert float(jnp.max(jnp.abs(sf.vector_field(params, OMEGA, lam, rotated)))) < 1e-10
    # Its tangent i q is a null vector of the Jacobian ...
    J = sf.jacobian(params, OMEGA, lam, Y)
    v0 = sf.phase_direction(params, Y)
    assert float(jnp.max(jnp.abs(J @ v0))) < 1e-10 * float(jnp.max(jnp.abs(v0)))
    # ... and deflation removes exactly that eigenvalue: the full spectrum is the deflated one plus 0.
    full = np.sort_complex(np.asarray(jnp.linalg.eigvals(J)))
    stab = sf.stability(params, OMEGA, x)
    rest = np.sort_complex(np.concatenate([np.asarray(stab.eigenvalues), [0.0]]))
    np.testing.assert_allclose(rest, full, atol=1e-9)
    # The paper's sigma = 0.4 cycle at 1.78 Hz is stable (time integration settles on it).
    assert bool(stab.stable) and float(stab.growth_rate) < -0.05  # measured -0.132 Hz (roll)
    np.testing.assert_allclose(sf.normalized_stability(params, OMEGA, hbm.to_normalized(params, x).at[-2].set(x[2])
                                                       ).eigenvalues, stab.eigenvalues, rtol=1e-10, atol=1e-12)


def test_trivial_state_growth_rate_vanishes_at_the_hb_onset_and_tracks_the_multiblade_rate():
    params = tang_dowell_1986()
    onset = hb.hb_onset(params)
    for k in range(2):
        # Exactly (rounding) zero at the HB onset: the onset system is the slow flow's null space.
        eig = sf.trivial_eigenvalues(params, onset.Omega[k], onset.lam[k])
        assert abs(float(jnp.real(eig[0]))) < 1e-12
    # Near and inside the band, in the frame of the multiblade critical frequency, the slow-flow
    # growth rate approximates the multiblade growth rate. Differences measured: 1.7e-3 Hz at
    # 1.10 Hz, 2.2e-3 at 1.12, 9e-3 at 1.5, 2.7e-3 at 1.78, -1.3e-2 at 2.55, -4.8e-3 at 2.62:
    # the advancing whirl that harmonic balance drops (the ~1 % onset shift of docs/model.md 6)
    # plus the O(mu^2) of the first-order expansion. Bound 0.02 Hz, i.e. ~10 % of the peak rate.
    for omega in (1.10, 1.12, 1.5, 1.78, 2.2, 2.55, 2.62):
        ls = linear_stability(params, omega)
        eig = sf.trivial_eigenvalues(params, omega, ls.critical_frequency)
        assert abs(float(jnp.real(eig[0]) - ls.growth_rate)) < 0.02
        if abs(float(ls.growth_rate)) > 0.02:
            assert (float(jnp.real(eig[0])) > 0) == (float(ls.growth_rate) > 0)


def test_trivial_eigenvalue_is_first_order_root_of_the_regressing_whirl_model():
    # The regressing-whirl-only linear model det M(s) = 0 with
    # M(s) = [[L_b(s - i Omega), -(eps1/2) s^2], [-eps2 s^2, L_x(s)]] (the symbols of the
    # derivation). The slow-flow eigenvalue mu at frame lam approximates its root s* as
    # i lam + mu with an error O(|s* - i lam|^2): checked by halving the frame offset.
    # Near the lower onset the root is close to the imaginary axis, so the frame offset sets
    # the distance |s* - i lam|.
    params = linearized(tang_dowell_1986())
    p = jax.tree_util.tree_map(lambda v: np.asarray(v), params)
    omega = 1.12

    def det(s):
        Lb = (s - 1j * omega) ** 2 + 2 * float(p.n_b[0]) * (s - 1j * omega) + (float(p.nu0[0]) * omega) ** 2
        Lx = s**2 + 2 * float(p.n_x) * s + float(p.P_x) ** 2
        return Lb * Lx - 0.5 * float(p.eps1[0]) * float(p.eps2) * s**4

    s = 0.005 + 0.81j  # Newton on det from near the regressing-whirl root
    for _ in range(50):
        h = 1e-7
        s = s - det(s) / ((det(s + h) - det(s - h)) / (2 * h))
    assert abs(det(s)) < 1e-12
    errors = []
    for offset in (0.04, 0.02):
        lam = s.imag + offset
        eig = np.asarray(sf.trivial_eigenvalues(params, omega, lam))
        approx = 1j * lam + eig
        errors.append(np.min(np.abs(approx - s)))
    assert errors[1] < 0.35 * errors[0]  # second order: ratio ~ 1/4
    assert errors[0] < 0.1 * 0.04  # small against the offset itself


def test_dry_friction_small_cycle_unstable_large_stable():
    # docs/model.md section 5: with dry friction in the blades the small cycle is the unstable
    # threshold and the large one stable.
    params = tang_dowell_1986(blade_damper="dry_friction", m_db=0.03)
    r = hb.limit_cycles(params, OMEGA)
    assert int(r.n_branches) == 2
    stab = []
    for k in range(2):
        b = jax.tree_util.tree_map(lambda v, k=k: v[k], r.branches)
        stab.append(sf.stability(params, OMEGA, jnp.stack([b.xi_c, b.xi_s, b.theta_x0, b.lam])))
    assert not bool(stab[0].stable) and float(stab[0].growth_rate) > 0
    assert bool(stab[1].stable)
    # A saddle: one real positive eigenvalue (the fold direction), not an oscillatory loss.
    assert abs(float(jnp.imag(stab[0].eigenvalues[0]))) < 1e-12


def test_vmap_over_points_equals_loop():
    params = tang_dowell_1986()
    omegas = jnp.array([1.5, 1.78, 2.2])
    lcs = hb.limit_cycles(params, omegas)
    xs = jnp.stack([lcs.xi_c[:, 0], lcs.xi_s[:, 0], lcs.theta_x0[:, 0], lcs.lam[:, 0]], axis=-1)
    batched = jax.vmap(lambda w, x: sf.stability(params, w, x))(omegas, xs)
    for i in range(3):
        one = sf.stability(params, omegas[i], xs[i])
        np.testing.assert_allclose(batched.eigenvalues[i], one.eigenvalues, rtol=1e-12, atol=1e-14)
    assert bool(jnp.all(batched.stable))
    assert math.isfinite(float(batched.growth_rate[0]))
