"""Damper sizing: objective gradients, the 1/sigma closed form, a brute-force scan.

One rotor-speed grid of 8 points (1.8-2.5 Hz) and one problem structure (minimise sigma under a
roll and a lag limit) serve every optimisation, so the optimiser kernels compile once.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gr_jax import sizing
from gr_jax.parameters import tang_dowell_1986

OMEGA = jnp.linspace(1.8, 2.5, 8)  # Hz
BOUNDS = {"sigma": (0.01, 5.0)}


def _problem(roll_max, lag_max):
    return sizing.sizing_problem(BOUNDS, objective="size",
                                 constraints={"peak_roll_amplitude": roll_max, "peak_lag_deg": lag_max})


_quantities = jax.jit(sizing.sizing_quantities)
_jacobian = jax.jit(jax.jacrev(sizing.sizing_quantities, argnums=1))
WEIGHTS = {"sigma": 1.0, "m_hx": 0.2, "n_b": 3.0}


def _at(params, sigma, omega=OMEGA):
    """Every quantity at design sigma, through the one compiled kernel (3-variable design)."""
    design = {"sigma": jnp.asarray(sigma), "m_hx": params.m_hx, "n_b": params.n_b}
    return _quantities(params, design, omega, weights=WEIGHTS)


def test_smooth_max_bounds_and_homogeneity():
    a = jnp.array([0.0, 0.3, 1.0, 0.99, 0.2])
    s = sizing.smooth_max_pnorm(a, 64.0)
    assert 1.0 <= float(s) <= 1.0 + sizing.smooth_max_gap_bound(5, p=64.0)
    np.testing.assert_allclose(sizing.smooth_max_pnorm(3.0 * a, 64.0), 3.0 * s, rtol=1e-14)
    assert float(sizing.smooth_max_pnorm(jnp.zeros(4), 64.0)) == 0.0
    assert np.all(np.isfinite(jax.grad(sizing.smooth_max_pnorm)(jnp.zeros(4), 64.0)))
    g = jnp.array([-0.1, 0.05, 0.049])
    lse = sizing.smooth_max_lse(g, 2000.0)
    assert 0.05 <= float(lse) <= 0.05 + sizing.smooth_max_gap_bound(3, beta=2000.0)


def test_gradients_match_central_differences():
    # Reverse mode through the Newton roots (ImplicitAdjoint) against central differences.
    # Step: h = 1e-4 x value. The truncation error h^2 f'''/(6 f') is ~1e-8 relative for these
    # smooth functions (1/sigma-like, f'''/f' ~ 6/x^2), and rounding eps_f / h with eps_f ~ 1e-13
    # (Newton converged quadratically past atol = 1e-10) is ~1e-9: both far below the 1e-5 asked.
    params = tang_dowell_1986(m_hx=0.5)
    design = {"sigma": 0.5, "m_hx": 0.5, "n_b": 0.03067}
    weights = WEIGHTS
    as_jnp = lambda d: {k: jnp.asarray(v) for k, v in d.items()}
    jac = _jacobian(params, as_jnp(design), OMEGA, weights=weights)
    worst = 0.0
    for var, x in design.items():
        h = 1e-4 * x
        up = _quantities(params, as_jnp({**design, var: x + h}), OMEGA, weights=weights)
        down = _quantities(params, as_jnp({**design, var: x - h}), OMEGA, weights=weights)
        for name in (q for q in sizing.QUANTITIES if q in jac):
            fd = (float(up[name]) - float(down[name])) / (2 * h)
            ad = float(jac[name][var])
            assert np.isfinite(ad)
            if name == "peak_growth_rate" and var != "n_b":
                assert ad == 0.0 and abs(fd) < 1e-12  # the linearisation drops sigma and m_hx
                continue
            err = abs(ad - fd) / abs(fd)
            worst = max(worst, err)
            assert err < 1e-5, (name, var, ad, fd)
    print(f"worst relative gradient error {worst:.2e}")


def test_no_limit_cycle_gives_zero_amplitude_and_finite_gradient():
    # Below the unstable band (~1.11-2.63 Hz) there is no limit cycle: 0, and no NaN anywhere.
    # Same shapes and design keys as the gradient test: no new compile.
    params = tang_dowell_1986(m_hx=0.5)
    design = {"sigma": jnp.asarray(0.5), "m_hx": jnp.asarray(0.5), "n_b": jnp.asarray(0.03067)}
    below = jnp.linspace(0.5, 0.9, 8)
    q = _quantities(params, design, below, weights=WEIGHTS)
    assert float(q["peak_roll_amplitude"]) == 0.0 and float(q["peak_lag_deg"]) == 0.0
    jac = _jacobian(params, design, below, weights=WEIGHTS)
    assert all(float(jac[n][v]) == 0.0 for n in ("peak_roll_amplitude", "peak_lag_deg") for v in design)
    mixed = below.at[-1].set(2.0)
    q = _quantities(params, design, mixed, weights=WEIGHTS)
    jac = _jacobian(params, design, mixed, weights=WEIGHTS)
    assert float(q["peak_roll_amplitude"]) > 0.0
    assert all(np.isfinite(float(jac[n][v])) for n in jac for v in design)
    assert float(jac["peak_roll_amplitude"]["sigma"]) < 0.0


def test_closed_form_sigma_with_homogeneous_model():
    # m_hx = 0, hydraulic blade damper: amplitudes are exactly c(omega) / sigma (docs/model.md s. 5),
    # and the p-norm is homogeneous, so peak(sigma) = sigma0 peak(sigma0) / sigma exactly.
    params = tang_dowell_1986(m_hx=0.0)
    sigma0, roll_max = 0.5, 50.0  # rad (the homogeneous model's amplitudes are large)
    peak = lambda s: float(_at(params, s)["peak_roll_amplitude"])
    peak0, peak_check = peak(sigma0), peak(2 * sigma0)
    np.testing.assert_allclose(peak_check, peak0 / 2, rtol=1e-9)
    sigma_star = sigma0 * peak0 / roll_max
    assert BOUNDS["sigma"][0] < sigma_star < BOUNDS["sigma"][1]
    lines = []
    result = sizing.size_dampers(params, OMEGA, _problem(roll_max, 1e6), {"sigma": sigma0}, BOUNDS,
                                 tol=1e-7, callback=lambda i, r: lines.append(sizing.progress_line(i, r)))
    assert result.converged, lines[-3:]
    assert len(lines) == result.iterations == len(result.history.residual)
    assert result.history.residual[-1] < 1e-7
    # tol = 1e-7 on the scaled constraint g = peak / A_max - 1 = sigma*/sigma - 1 bounds the
    # relative error of sigma by ~1e-7; 1e-4 leaves room for the HB solve tolerance.
    rel = abs(result.design["sigma"] / sigma_star - 1)
    print(f"sigma found {result.design['sigma']:.10f}, closed form {sigma_star:.10f}, rel {rel:.1e}")
    assert rel < 1e-4


def test_preset_optimum_against_brute_force_scan():
    # m_hx = 0.5 (no closed form): smallest sigma with peak roll <= 1 rad and lag <= 20 deg.
    params = tang_dowell_1986(m_hx=0.5)
    roll_max, lag_max = 1.0, sizing.LAG_STOP_DEG
    result = sizing.size_dampers(params, OMEGA, _problem(roll_max, lag_max), {"sigma": 0.5}, BOUNDS, tol=1e-7)
    assert result.converged
    sigma_opt = result.design["sigma"]
    q = result.quantities
    assert float(q["peak_roll_amplitude"]) <= roll_max * (1 + 1e-6)
    assert float(q["peak_lag_deg"]) <= lag_max * (1 + 1e-6)
    # Brute force with the same objective: log grid of sigma over the bounds, feasibility per point.
    grid = np.geomspace(0.05, 5.0, 161)  # ratio 1.0292 between neighbours
    feasible = []
    for s in grid:
        qs = _at(params, s)
        feasible.append(float(qs["peak_roll_amplitude"]) <= roll_max and float(qs["peak_lag_deg"]) <= lag_max)
    feasible = np.asarray(feasible)
    best = grid[np.argmax(feasible)]  # smallest feasible grid sigma (the size objective is sigma)
    assert feasible.any() and np.all(feasible[np.argmax(feasible):])
    # No feasible grid point is better than the optimum, and the best one is within one step.
    assert np.all(grid[feasible] >= sigma_opt * (1 - 1e-9))
    assert best / sigma_opt < grid[1] / grid[0]
    print(f"sigma optimum {sigma_opt:.6f}, smallest feasible grid sigma {best:.6f}")


def test_problem_validation():
    with pytest.raises(ValueError, match="unknown sizing quantity"):
        sizing.sizing_problem(BOUNDS, constraints={"peak_roll": 1.0})
    with pytest.raises(ValueError, match="not a model parameter"):
        sizing.sizing_problem({"sigmaa": (0.1, 1.0)})
    with pytest.raises(ValueError, match="lower < upper"):
        sizing.sizing_problem({"sigma": (1.0, 0.1)})
