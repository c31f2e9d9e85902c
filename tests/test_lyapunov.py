"""Largest Lyapunov exponent (gr_jax.analyses.lyapunov) against known exponents.

Known values: the Lorenz system (sigma 10, rho 28, beta 8/3) has a largest exponent of about
0.9056 (Sprott, "Chaos and Time-Series Analysis", 2003); a linear system has the largest real
part of its eigenvalues; a ground-resonance rotor at rest outside the unstable band decays at
the multiblade growth rate; the rotor's limit cycle is a 2-torus (whirl at lambda, rotor at
Omega), neutral along the whirl phase, so its largest exponent is 0 within the bound.
Each GR configuration compiles once (~5 s on a 2-core CPU); a 300 s rotor record runs ~0.4 s.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gr_jax.analyses.linear import growth_rate
from gr_jax.analyses.lyapunov import (
    STATUS_OK,
    STATUS_UNBOUNDED,
    largest_lyapunov,
    lyapunov_exponent,
)
from gr_jax.parameters import TANG_DOWELL_1986_OMEGA, linearized, tang_dowell_1986

LORENZ_EXPONENT = 0.9056


def lorenz(t, y, args):
    sigma, rho, beta = args
    return jnp.stack([sigma * (y[1] - y[0]), y[0] * (rho - y[2]) - y[1], y[0] * y[1] - beta * y[2]])


def test_lorenz_largest_exponent_within_5_percent():
    r = lyapunov_exponent(lorenz, jnp.array([1.0, 1.0, 1.0]), (10.0, 28.0, 8.0 / 3.0), t_transient=20.0,
                          t_record=500.0, dt=0.01, renorm_interval=0.1, n_blocks=10)
    assert int(r.status) == STATUS_OK
    exponent, stderr = float(r.exponent), float(r.stderr)
    print(f"Lorenz largest exponent {exponent:.4f} +/- {stderr:.4f} (stderr of 10 blocks of 50 time units)")
    assert abs(exponent - LORENZ_EXPONENT) < 0.05 * LORENZ_EXPONENT
    assert 0.0 < stderr < 0.03
    # The bound is honest: the known value lies within 3 standard errors.
    assert abs(exponent - LORENZ_EXPONENT) < 3.0 * stderr
    assert r.block_exponents.shape == (10,) and r.log_growth.shape == (5000,)


def test_linear_system_gives_largest_real_eigenvalue():
    # Non-normal, eigenvalues -0.5 +/- 2i and -1.3: the largest exponent is -0.5.
    a = jnp.array([[-0.5, 2.0, 3.0], [-2.0, -0.5, 1.0], [0.0, 0.0, -1.3]])
    expected = float(np.max(np.linalg.eigvals(np.asarray(a)).real))
    r = lyapunov_exponent(lambda t, y, m: m @ y, jnp.array([1.0, 0.0, 1.0]), a, t_transient=10.0,
                          t_record=200.0, dt=0.01, renorm_interval=0.5)
    assert expected == pytest.approx(-0.5)
    assert float(r.exponent) == pytest.approx(expected, abs=0.01)
    assert abs(float(r.exponent) - expected) < 3.0 * float(r.stderr) + 1e-3


def test_argument_checks():
    with pytest.raises(ValueError, match="renorm_interval"):
        lyapunov_exponent(lorenz, jnp.ones(3), (10.0, 28.0, 8 / 3), t_transient=1.0, t_record=10.0, dt=0.01,
                          renorm_interval=0.015)
    with pytest.raises(ValueError, match="n_blocks"):
        lyapunov_exponent(lorenz, jnp.ones(3), (10.0, 28.0, 8 / 3), t_transient=1.0, t_record=1.1, dt=0.01,
                          renorm_interval=0.1, n_blocks=10)
    with pytest.raises(ValueError, match="y0"):
        lyapunov_exponent(lorenz, jnp.ones((2, 3)), (10.0, 28.0, 8 / 3), t_transient=1.0, t_record=10.0,
                          dt=0.01, renorm_interval=0.1)


# --------------------------------------------------------------------------------------------
# The ground-resonance model (linear geometry, hydraulic blade damper: the preset)

OMEGA = TANG_DOWELL_1986_OMEGA
RECORD = {"t_transient": 100.0, "t_record": 200.0, "dt": 0.005, "renorm_interval": 0.05}


def test_limit_cycle_exponent_is_zero_within_the_bound():
    # sigma~ = 0.4 at 1.78 Hz: the preset's limit cycle (theta_x ~ 1.34 rad). The response is a
    # torus in (lambda, Omega), not a locked periodic orbit, so the exponent is 0, not negative.
    r = largest_lyapunov(tang_dowell_1986(), OMEGA, 0.1, **RECORD)
    assert int(r.status) == STATUS_OK
    exponent, stderr = float(r.exponent), float(r.stderr)
    print(f"GR limit cycle (linear geometry) exponent {exponent:.4f} +/- {stderr:.4f} 1/s")
    assert 1.0 < float(r.max_position) < 2.0  # on the limit cycle, not at rest
    assert stderr < 0.02
    assert abs(exponent) < 3.0 * stderr + 2e-3


def test_stable_rotor_decays_at_the_multiblade_growth_rate():
    # Above the unstable band (1.11-2.63 Hz) the trivial solution attracts; as the motion
    # decays the hydraulic terms vanish and the exponent is the linear one (x 2 pi: Hz -> 1/s).
    # (Not at 0.8 Hz: there the least-damped mode's frequency, 0.7997 Hz, is within 3e-4 Hz of
    # Omega, its two Floquet multipliers nearly coincide, and the tangent turns with a period of
    # ~3000 s, so a 200 s record is 3 % off with a block stderr of only 1e-4.)
    p = tang_dowell_1986()
    r = largest_lyapunov(p, 3.0, 0.1, **RECORD)
    expected = 2.0 * math.pi * float(growth_rate(linearized(p), 3.0))
    assert expected < 0
    assert float(r.exponent) == pytest.approx(expected, rel=0.02)
    assert abs(float(r.exponent) - expected) < 3.0 * float(r.stderr)


def test_vmap_over_rotor_speeds_equals_single_calls():
    p = tang_dowell_1986()
    opts = {"t_transient": 10.0, "t_record": 20.0, "dt": 0.005, "renorm_interval": 0.05, "n_blocks": 4}
    omegas = jnp.array([1.5, 1.78])
    batched = jax.vmap(lambda w: largest_lyapunov(p, w, 0.1, **opts))(omegas)
    for i, w in enumerate((1.5, 1.78)):
        single = largest_lyapunov(p, w, 0.1, **opts)
        np.testing.assert_allclose(batched.exponent[i], single.exponent, rtol=1e-10)
        np.testing.assert_allclose(batched.block_exponents[i], single.block_exponents, rtol=1e-10)


def test_unbounded_trajectory_is_flagged_not_raised():
    # sigma~ = 0 with linear geometry: only the gear damper limits the roll (~6.8 rad); a 3 rad
    # bound flags it, and the exponent is NaN.
    p = tang_dowell_1986(sigma=0.0)
    params = jax.tree.map(lambda a, b: jnp.stack([a, b]), tang_dowell_1986(), p)
    r = jax.vmap(lambda q: largest_lyapunov(q, OMEGA, 0.1, bound=3.0, **RECORD))(params)
    assert r.status.tolist() == [STATUS_OK, STATUS_UNBOUNDED]
    assert np.isfinite(r.exponent[0]) and np.isnan(r.exponent[1])


@pytest.mark.slow
@pytest.mark.parametrize("geometry", ["quadratic", "exact"])
def test_step_halving_changes_the_exponent_little(geometry):
    p = tang_dowell_1986(sigma=0.0, geometry=geometry)
    coarse = largest_lyapunov(p, OMEGA, 0.1, **RECORD)
    fine = largest_lyapunov(p, OMEGA, 0.1, **{**RECORD, "dt": 0.0025})
    assert abs(float(coarse.exponent) - float(fine.exponent)) < 1e-3
