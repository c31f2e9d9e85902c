"""Pseudo-arclength continuation: the generic engine on a closed-form curve, the HB branches.

Tolerances. Every stored point is a Newton root of the augmented system run to a step below
1e-12 (1 + |z|) with residual below 1e-10, and Newton's quadratic convergence leaves it at
rounding (~1e-14 in the residual). So a closed form evaluated at the points holds to ~1e-14
(asserted 1e-9), and a point-wise Newton solve at the same parameter returns the same root to
rounding times the conditioning (asserted 1e-8, as in test_harmonic_balance). Folds come from
Newton on the Moore-Spence system, so they too are exact to rounding, not to the step size
(asserted 1e-6 against closed forms, measured ~1e-15). Time integration of the full equations
is compared with what harmonic balance can promise there: within 5 % (docs/model.md section 5 quotes
2-4 % between the two on the large branch).
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gr_jax as g
from gr_jax.analyses import continuation as cont
from gr_jax.analyses import harmonic_balance as hb
from gr_jax.models import slow_flow as sf
from gr_jax.parameters import tang_dowell_1986
from gr_jax.results import CONTINUATION

# --------------------------------------------------------------------------------------------
# The generic engine on a Duffing oscillator's describing-function curve

DUFFING = (1.0, 1.0, 0.1, 0.3)  # w0, k (hardening), c, F: a curve bent over with two folds
W_MIN, W_MAX = 0.5, 3.0


def duffing_residual(u, w, args):
    """First harmonic of x'' + c x' + w0^2 x + k x^3 = F cos(w t), x = A cos(w t) + B sin(w t)."""
    w0, k, c, F = args
    A, B = u
    r2 = A * A + B * B
    return jnp.stack([(w0**2 - w**2) * A + c * w * B + 0.75 * k * r2 * A - F,
                      (w0**2 - w**2) * B - c * w * A + 0.75 * k * r2 * B])


def duffing_closed_form(a, w, args):
    """((w0^2 - w^2) a + 3/4 k a^3)^2 + (c w a)^2 - F^2, relative to F^2."""
    w0, k, c, F = args
    return (((w0**2 - w**2) * a + 0.75 * k * a**3) ** 2 + (c * w * a) ** 2 - F**2) / F**2


def duffing_folds(args):
    """Closed-form folds (a, w): Phi = 0 and dPhi/d(a^2) = 0 eliminate to a quintic in q = a^2,

    F^4/(2.25 k^2) + c^2 F^2/(1.5 k) q^2 - F^2 q^3 + c^2 w0^2 q^4 + 0.75 k c^2 q^5 = 0,
    w^2 = w0^2 + 0.75 k q + F^2 / (1.5 k q^2).
    """
    w0, k, c, F = args
    q = np.roots([0.75 * k * c**2, w0**2 * c**2, -F**2, c**2 * F**2 / (1.5 * k), 0.0, F**4 / (2.25 * k**2)])
    q = np.sort(q[(np.abs(q.imag) < 1e-12) & (q.real > 0)].real)
    return np.sqrt(q), np.sqrt(w0**2 + 0.75 * k * q + F**2 / (1.5 * k * q**2))


def run_duffing(args):
    return cont.continue_curve(duffing_residual, jnp.array([0.4, 0.0, W_MIN]), args,
                               lower=jnp.array([-jnp.inf, -jnp.inf, W_MIN]),
                               upper=jnp.array([jnp.inf, jnp.inf, W_MAX]))


@pytest.fixture(scope="module")
def duffing_curve():
    return jax.jit(run_duffing)(DUFFING)


def test_duffing_points_satisfy_the_closed_form(duffing_curve):
    c = duffing_curve
    n = int(c.n_points)
    assert CONTINUATION.name(int(c.status)) == "interval"
    assert bool(jnp.all(c.converged[:n]))
    z = np.asarray(c.z[:n])
    a, w = np.hypot(z[:, 0], z[:, 1]), z[:, 2]
    assert np.max(np.abs(duffing_closed_form(a, w, DUFFING))) < 1e-9  # measured 5e-15
    # Through both folds: the frequency goes up, back down, and up again to the interval's end.
    assert w[0] == W_MIN and abs(w[-1] - W_MAX) < 1e-12
    assert np.sum(np.diff(np.sign(np.diff(w))) != 0) == 2
    assert np.max(a) > 1.6  # the resonance peak, a_max ~ 1.69


def test_duffing_folds_equal_the_closed_form(duffing_curve):
    c = duffing_curve
    a_fold, w_fold = duffing_folds(DUFFING)
    assert int(c.n_folds) == 2 and bool(jnp.all(c.fold_converged[:2]))
    found = np.asarray(c.folds[:2])
    order = np.argsort(np.hypot(found[:, 0], found[:, 1]))  # closed-form folds sorted by amplitude
    np.testing.assert_allclose(found[order, 2], w_fold, atol=1e-6)   # measured 1e-15
    np.testing.assert_allclose(np.hypot(found[order, 0], found[order, 1]), a_fold, atol=1e-6)
    # The jump-down (upper) fold comes first along the curve, at the larger amplitude.
    assert found[0, 2] > found[1, 2]


@pytest.mark.slow  # a separate compilation of the batched engine (~8 s)
def test_engine_vmaps_over_arguments():
    forcings = jnp.array([0.25, 0.3])
    batched = jax.jit(jax.vmap(lambda F: run_duffing((1.0, 1.0, 0.1, F))))(forcings)
    for i, F in enumerate((0.25, 0.3)):
        one = jax.jit(run_duffing)((1.0, 1.0, 0.1, F))
        assert int(batched.n_points[i]) == int(one.n_points)
        np.testing.assert_allclose(batched.folds[i], one.folds, rtol=1e-12, atol=1e-12)
        _, w_fold = duffing_folds((1.0, 1.0, 0.1, F))
        np.testing.assert_allclose(np.sort(np.asarray(batched.folds[i, :2, 2])), np.sort(w_fold), atol=1e-6)


# --------------------------------------------------------------------------------------------
# Harmonic-balance branches on the preset (sigma = 0.4, m_hx = 0.5, hydraulic)


@pytest.fixture(scope="module")
def preset():
    return tang_dowell_1986()


@pytest.fixture(scope="module")
def branch(preset):
    return cont.limit_cycle_branch(preset)


@pytest.fixture(scope="module")
def onsets(preset):
    return hb.hb_onset(preset)


@pytest.fixture(scope="module")
def pointwise(preset, branch):
    """limit_cycles (multi-seed Newton, independent of the branch) at every interior branch
    point's Omega, and just below / above the fold: one batched call."""
    n = int(branch.n_points)
    fold = float(branch.fold_parameter[0])
    omegas = np.concatenate([np.asarray(branch.parameter[1:n - 1]), [fold - 1e-4, fold + 1e-4]])
    return hb.limit_cycles(preset, jnp.asarray(omegas))


def _split(branch):
    n = int(branch.n_points)
    omega = np.asarray(branch.parameter[:n])
    i_fold = int(np.argmax(omega))
    return n, omega, i_fold


def test_branch_runs_from_lower_onset_through_the_fold_back_to_the_upper_onset(branch, onsets):
    n, omega, i_fold = _split(branch)
    a = np.asarray(branch.theta_x0[:n])
    assert CONTINUATION.name(int(branch.status)) == "bound"  # ended at theta_x0 = 0
    assert bool(jnp.all(branch.converged[:n]))
    # Both ends are HB onsets: the Newton onset solves of hb_onset, to rounding.
    assert a[0] == 0.0 and a[-1] == 0.0
    assert abs(omega[0] - float(onsets.Omega[0])) < 1e-10   # 1.0989 Hz
    assert abs(omega[-1] - float(onsets.Omega[1])) < 1e-8   # 2.5972 Hz
    assert abs(float(branch.lam[n - 1]) - float(onsets.lam[1])) < 1e-8
    # One fold, past the upper onset: the subcritical end of the band.
    assert int(branch.n_folds) == 1 and bool(branch.fold_converged[0])
    fold = float(branch.fold_parameter[0])
    assert 2.72 < fold < 2.75  # measured 2.739329
    assert abs(fold - omega[i_fold]) < 0.01 and fold >= omega[i_fold]
    assert np.all(np.diff(omega[: i_fold + 1]) > 0) and np.all(np.diff(omega[i_fold:]) < 0)


def test_fold_is_a_singular_point_and_a_saddle_node(preset, branch, pointwise):
    fold, v = float(branch.fold_parameter[0]), branch.fold_v[0]
    residual = lambda vv: cont.branch_residual(vv, fold, (preset, fold, "Omega"))
    assert float(jnp.max(jnp.abs(residual(v)))) < 1e-12
    # Moore-Spence: the Jacobian in the unknowns at fixed Omega is singular at the fold.
    s = np.linalg.svd(np.asarray(jax.jacfwd(residual)(v)), compute_uv=False)
    assert s[-1] / s[0] < 1e-12
    # Slow flow: the saddle-node eigenvalue is zero there (one eigenvalue crosses at the fold).
    assert abs(float(sf.normalized_stability(preset, fold, v).growth_rate)) < 1e-10
    # Point-wise Newton: two roots of the pair just below the fold (they differ by ~sqrt(1e-4)),
    # none just above it.
    a_fold = float(branch.fold_theta_x0[0])
    near = lambda r: r[np.isfinite(r) & (np.abs(r - a_fold) < 0.1)]
    assert near(np.asarray(pointwise.theta_x0[-2])).size == 2
    assert near(np.asarray(pointwise.theta_x0[-1])).size == 0


def test_branch_points_equal_pointwise_newton(branch, pointwise):
    n, _, _ = _split(branch)
    interior = np.arange(1, n - 1)
    lc = pointwise
    worst = 0.0
    for row, i in enumerate(interior):
        roots = np.asarray(lc.theta_x0[row])
        j = int(np.nanargmin(np.abs(roots - float(branch.theta_x0[i]))))
        for name in ("theta_x0", "xi0", "phi0", "lam"):
            worst = max(worst, abs(float(getattr(lc, name)[row, j]) - float(getattr(branch, name)[i])))
    assert worst < 1e-8  # measured ~1e-15


def test_large_branch_stable_small_branch_unstable(branch):
    n, _, i_fold = _split(branch)
    stable = np.asarray(branch.stable[:n])
    rate = np.asarray(branch.growth_rate[:n])
    # Large branch: from just after the lower onset to the last point before the fold.
    assert np.all(stable[1:i_fold])
    assert np.all(rate[1:i_fold] < 0)
    # Small branch past the fold, down to (not including) the upper onset: unstable.
    assert np.all(~stable[i_fold + 1: n - 1])
    assert np.all(rate[i_fold + 1: n - 1] > 0)
    # The ends are onsets (one zero eigenvalue), reported as not stable.
    assert abs(rate[0]) < 1e-10 and abs(rate[-1]) < 1e-10 and not stable[0] and not stable[-1]


def _initial_state(params, omega, theta_x0, xi0, phi0, lam, theta_zc=0.0, theta_zs=0.0):
    """Rotating-frame state at t = 0 on the HB ansatz; rates from Hz to rad/s (x 2 pi)."""
    N = params.N
    phase = 2.0 * np.pi * np.arange(N) / N + phi0
    P = omega - lam
    lags, rates = xi0 * np.sin(phase), 2.0 * np.pi * xi0 * P * np.cos(phase)
    if params.pitch:
        return np.concatenate([lags, [theta_x0, theta_zc], rates, [0.0, 2.0 * np.pi * lam * theta_zs]])
    return np.concatenate([lags, [theta_x0], rates, [0.0]])


@pytest.mark.slow  # one vmapped integration of 4 trajectories over 200 s (~15 s on 2 cores)
def test_stability_classes_confirmed_by_time_integration(preset, branch):
    n, omega, i_fold = _split(branch)

    def nearest(target, small):
        idx = np.arange(i_fold + 1, n - 1) if small else np.arange(1, i_fold)
        return int(idx[np.argmin(np.abs(omega[idx] - target))])

    # Two stable points on the large branch, two unstable on the small one (2.6-2.73 Hz).
    cases = [nearest(1.78, False), nearest(2.2, False), nearest(2.66, True), nearest(2.71, True)]
    assert [bool(branch.stable[i]) for i in cases] == [True, True, False, False]
    y0 = jnp.asarray(np.stack([
        _initial_state(preset, omega[i], float(branch.theta_x0[i]), float(branch.xi0[i]), float(branch.phi0[i]),
                       float(branch.lam[i])) for i in cases]))
    omegas = jnp.asarray(omega[cases])
    options = g.IntegrationOptions(t_end=200.0, window=30.0)
    out = jax.vmap(lambda w, y: g.simulate(preset, w, 0.0, y0=y, options=options))(omegas, y0)
    assert np.all(np.asarray(out.status) == 0)  # settled, at a limit cycle or at rest
    amplitude = np.asarray(out.theta_x_amplitude)
    hb_amplitude = np.asarray(branch.theta_x0[jnp.asarray(cases)])
    ratio = amplitude / hb_amplitude
    # Stable: stays within 5 % (measured +2.4 % at 1.80 Hz, +3.5 % at 2.22 Hz: the HB error).
    assert np.all(np.abs(ratio[:2] - 1.0) < 0.05)
    # Unstable: leaves (here it grows to the large cycle, ~6x at 2.68 Hz, ~3x at 2.72 Hz).
    assert np.all(np.abs(ratio[2:] - 1.0) > 0.5)


# --------------------------------------------------------------------------------------------
# Other fuselage and other parameters


@pytest.mark.slow  # a separate compilation for the 2-DOF structure (~30 s on 2 cores)
def test_roll_pitch_branch():
    params = tang_dowell_1986(fuselage="roll_pitch")  # isotropic hub: P_z = P_x, eps3 = eps2
    b = cont.limit_cycle_branch(params)
    onsets = hb.hb_onset(params)
    n = int(b.n_points)
    assert CONTINUATION.name(int(b.status)) == "bound" and bool(jnp.all(b.converged[:n]))
    assert abs(float(b.parameter[0]) - float(onsets.Omega[0])) < 1e-10
    assert abs(float(b.parameter[n - 1]) - float(onsets.Omega[1])) < 1e-8
    assert int(b.n_folds) == 1 and float(b.fold_parameter[0]) > float(onsets.Omega[1])
    # Isotropic hub: the whirl is circular, equal roll and pitch amplitudes.
    np.testing.assert_allclose(b.theta_z0[1:n - 1], b.theta_x0[1:n - 1], rtol=1e-8)
    # Point-wise Newton (solve_limit_cycle, one vmapped call) from seeds perturbed by a few %
    # at every fourth interior point. (limit_cycles' multi-seed search misses some of these roots
    # with pitch, e.g. the large one at ~3.02 Hz, so its seeds are not used here.)
    pick = np.arange(1, n - 1, 4)
    y = np.asarray(b.v[pick])
    seeds = y.copy()
    seeds[:, :4] *= 1.03
    seeds[:, 4] = np.log(y[:, 4]) + 0.05
    seeds[:, 5] *= 1.01
    sol = jax.vmap(lambda w, y0: hb.solve_limit_cycle(params, w, y0))(b.parameter[pick], jnp.asarray(seeds))
    assert bool(jnp.all(sol.converged))
    for name in ("theta_x0", "xi0", "lam", "theta_z0"):
        np.testing.assert_allclose(getattr(sol, name), getattr(b, name)[pick], rtol=0, atol=1e-8)
    i_fold = int(np.argmax(np.asarray(b.parameter[:n])))
    assert np.all(np.asarray(b.stable[1:i_fold])) and not np.any(np.asarray(b.stable[i_fold + 1:n]))


@pytest.mark.slow  # its own compilations of the sigma branch and of a batched Newton (~25 s)
def test_continuation_in_sigma(preset):
    # From the 1.78 Hz solution, sigma from 0.4 up to 1.0: compared with point-wise Newton at
    # the same sigma (one vmapped solve over a batch of parameters).
    lc = hb.solve_limit_cycle(preset, 1.78)
    b = cont.limit_cycle_branch(preset, "sigma", Omega=1.78, start=lc, interval=(0.1, 1.0))
    n = int(b.n_points)
    assert CONTINUATION.name(int(b.status)) == "interval" and bool(jnp.all(b.converged[:n]))
    sigma = np.asarray(b.parameter[:n])
    assert abs(sigma[0] - 0.4) < 1e-14 and abs(sigma[-1] - 1.0) < 1e-12
    assert np.all(np.diff(sigma) > 0) and np.all(np.diff(np.asarray(b.theta_x0[:n])) < 0)
    pick = np.arange(0, n, max(1, n // 8))
    params_batch = jax.tree_util.tree_map(lambda *x: jnp.stack(x),
                                          *[preset.replace(sigma=float(sigma[i])) for i in pick])
    point = jax.vmap(lambda p, y: hb.solve_limit_cycle(p, 1.78, y))(params_batch, jnp.broadcast_to(lc.y, (pick.size, 4)))
    np.testing.assert_allclose(point.theta_x0, b.theta_x0[pick], rtol=0, atol=1e-8)
    np.testing.assert_allclose(point.lam, b.lam[pick], rtol=0, atol=1e-8)
    assert bool(jnp.all(b.stable[:n]))


def test_hydraulic_only_scaling_in_sigma_is_exact():
    # m_hx = 0, hydraulic blades: theta_x0 is exactly proportional to 1 / sigma (docs/model.md 5).
    # Amplitudes are ~100 rad here, so the step limit is raised to match the scale of z.
    params = tang_dowell_1986(m_hx=0.0)
    lc = hb.solve_limit_cycle(params, 1.78)
    options = cont.ContinuationOptions(max_step=10.0, step=1.0)
    b = cont.limit_cycle_branch(params, "sigma", Omega=1.78, start=lc, interval=(0.3, 1.0), options=options,
                                direction=-1.0)
    n = int(b.n_points)
    assert CONTINUATION.name(int(b.status)) == "interval"
    product = np.asarray(b.theta_x0[:n] * b.parameter[:n])
    np.testing.assert_allclose(product, product[0], rtol=1e-10)
    np.testing.assert_allclose(b.lam[:n], b.lam[0], rtol=1e-10)
    assert abs(float(b.parameter[n - 1]) - 0.3) < 1e-12


@pytest.mark.slow  # one compilation of the batched branch (~30 s on 2 cores)
def test_branch_vmaps_over_a_parameter_batch(preset):
    sigmas = jnp.array([0.4, 0.6])
    batch = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *[preset.replace(sigma=float(s)) for s in sigmas])
    batched = jax.vmap(lambda p: cont.limit_cycle_branch(p))(batch)
    for i, s in enumerate((0.4, 0.6)):
        one = cont.limit_cycle_branch(preset.replace(sigma=s))
        n = int(one.n_points)
        assert int(batched.n_points[i]) == n
        np.testing.assert_allclose(batched.theta_x0[i, :n], one.theta_x0[:n], rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(batched.fold_parameter[i], one.fold_parameter, rtol=1e-12)


def test_input_errors(preset):
    with pytest.raises(ValueError, match="parameter"):
        cont.limit_cycle_branch(preset, "sigmaa")
    with pytest.raises(ValueError, match="start"):
        cont.limit_cycle_branch(preset, "sigma", Omega=1.78)
    with pytest.raises(ValueError, match="does not use"):
        cont.limit_cycle_branch(preset, "m_db", Omega=1.78, start=jnp.zeros(4))
    with pytest.raises(ValueError, match="max_points"):
        cont.ContinuationOptions(max_points=1)
    assert math.isclose(float(cont.parameter_value(preset, 1.78, "sigma")), 0.4)
