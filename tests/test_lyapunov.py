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
    LyapunovOptions,
    largest_lyapunov,
    lyapunov_exponent,
)
from gr_jax.parameters import TANG_DOWELL_1986_OMEGA, linearized, tang_dowell_1986
from gr_jax.sweep.spec import LYAPUNOV_DEFAULTS

LORENZ_EXPONENT = 0.9056


def lorenz(t, y, args):
    sigma, rho, beta = args
    return jnp.stack([sigma * (y[1] - y[0]), y[0] * (rho - y[2]) - y[1], y[0] * y[1] - beta * y[2]])


def test_lorenz_largest_exponent_within_5_percent():
    options = LyapunovOptions(t_transient=20.0, t_record=500.0, dt=0.01, renorm_interval=0.1, n_blocks=10)
    r = lyapunov_exponent(lorenz, jnp.array([1.0, 1.0, 1.0]), (10.0, 28.0, 8.0 / 3.0), options=options)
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
    r = lyapunov_exponent(lambda t, y, m: m @ y, jnp.array([1.0, 0.0, 1.0]), a,
                          options=LyapunovOptions(t_transient=10.0, t_record=200.0, dt=0.01, renorm_interval=0.5))
    assert expected == pytest.approx(-0.5)
    assert float(r.exponent) == pytest.approx(expected, abs=0.01)
    assert abs(float(r.exponent) - expected) < 3.0 * float(r.stderr) + 1e-3


def test_argument_checks():
    # Every check names the field at fault.
    with pytest.raises(ValueError, match="^renorm_interval"):
        LyapunovOptions(t_transient=1.0, t_record=10.0, dt=0.01, renorm_interval=0.015)
    with pytest.raises(ValueError, match="^n_blocks"):
        LyapunovOptions(t_transient=1.0, t_record=1.1, dt=0.01, renorm_interval=0.1, n_blocks=10)
    with pytest.raises(ValueError, match="^t_record"):
        LyapunovOptions(t_record=200.01)
    with pytest.raises(ValueError, match="^dt"):
        LyapunovOptions(dt=0.0)
    with pytest.raises(ValueError, match="^n_blocks"):
        LyapunovOptions(n_blocks=1)
    with pytest.raises(ValueError, match="^bound"):
        LyapunovOptions(bound=-1.0)
    with pytest.raises(ValueError, match="^sign_smoothing"):
        LyapunovOptions(sign_smoothing=0.0)
    with pytest.raises(ValueError, match="^save_samples"):
        LyapunovOptions(save_samples=1)
    options = LyapunovOptions(t_transient=1.0, t_record=10.0, dt=0.01, renorm_interval=0.1)
    with pytest.raises(ValueError, match="^y0"):
        lyapunov_exponent(lorenz, jnp.ones((2, 3)), (10.0, 28.0, 8 / 3), options=options)
    with pytest.raises(ValueError, match="^sign_smoothing"):
        lyapunov_exponent(lorenz, jnp.ones(3), (10.0, 28.0, 8 / 3), options=LyapunovOptions(sign_smoothing=0.01))
    with pytest.raises(TypeError, match="^options"):
        largest_lyapunov(tang_dowell_1986(), 1.78, 0.1, options={"dt": 0.005})
    with pytest.raises(ValueError, match="^y0"):
        largest_lyapunov(tang_dowell_1986(), 1.78, 0.1, y0=jnp.zeros(3))
    # Dry friction (blade or gear) without a smoothed sign: the tangent of stick and slip is not
    # linearised, so the exponent would be wrong; refused before any work.
    for rotor in (tang_dowell_1986(blade_damper="dry_friction", m_db=0.02), tang_dowell_1986(m_dx=0.02)):
        with pytest.raises(ValueError, match="^sign_smoothing: the Lyapunov exponent of a rotor with dry friction"):
            largest_lyapunov(rotor, 1.78, 0.1)


def test_options_are_immutable_and_the_sweep_defaults_are_theirs():
    options = LyapunovOptions()
    with pytest.raises(AttributeError):
        options.dt = 0.01
    # The YAML section's defaults (sweep.spec) are the options' defaults.
    assert {name: getattr(options, name) for name in LYAPUNOV_DEFAULTS} == LYAPUNOV_DEFAULTS


# --------------------------------------------------------------------------------------------
# The ground-resonance model (linear geometry, hydraulic blade damper: the preset)

OMEGA = TANG_DOWELL_1986_OMEGA
RECORD = LyapunovOptions(t_transient=100.0, t_record=200.0, dt=0.005, renorm_interval=0.05)


def test_limit_cycle_exponent_is_zero_within_the_bound():
    # sigma~ = 0.4 at 1.78 Hz: the preset's limit cycle (theta_x ~ 1.34 rad). The response is a
    # torus in (lambda, Omega), not a locked periodic orbit, so the exponent is 0, not negative.
    r = largest_lyapunov(tang_dowell_1986(), OMEGA, 0.1, options=RECORD)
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
    r = largest_lyapunov(p, 3.0, 0.1, options=RECORD)
    expected = 2.0 * math.pi * float(growth_rate(linearized(p), 3.0))
    assert expected < 0
    assert float(r.exponent) == pytest.approx(expected, rel=0.02)
    assert abs(float(r.exponent) - expected) < 3.0 * float(r.stderr)


def test_vmap_over_rotor_speeds_equals_single_calls():
    p = tang_dowell_1986()
    opts = LyapunovOptions(t_transient=10.0, t_record=20.0, dt=0.005, renorm_interval=0.05, n_blocks=4)
    omegas = jnp.array([1.5, 1.78])
    batched = jax.vmap(lambda w: largest_lyapunov(p, w, 0.1, options=opts))(omegas)
    for i, w in enumerate((1.5, 1.78)):
        single = largest_lyapunov(p, w, 0.1, options=opts)
        np.testing.assert_allclose(batched.exponent[i], single.exponent, rtol=1e-10)
        np.testing.assert_allclose(batched.block_exponents[i], single.block_exponents, rtol=1e-10)


def test_unbounded_trajectory_is_flagged_not_raised():
    # sigma~ = 0 with linear geometry: only the gear damper limits the roll (~6.8 rad); a 3 rad
    # bound flags it, and the exponent is NaN.
    p = tang_dowell_1986(sigma=0.0)
    params = jax.tree.map(lambda a, b: jnp.stack([a, b]), tang_dowell_1986(), p)
    bounded = LyapunovOptions(t_transient=100.0, t_record=200.0, dt=0.005, renorm_interval=0.05, bound=3.0)
    r = jax.vmap(lambda q: largest_lyapunov(q, OMEGA, 0.1, options=bounded))(params)
    assert r.status.tolist() == [STATUS_OK, STATUS_UNBOUNDED]
    assert np.isfinite(r.exponent[0]) and np.isnan(r.exponent[1])


@pytest.mark.slow
@pytest.mark.parametrize("geometry", ["quadratic", "exact"])
def test_step_halving_changes_the_exponent_little(geometry):
    p = tang_dowell_1986(sigma=0.0, geometry=geometry)
    coarse = largest_lyapunov(p, OMEGA, 0.1, options=RECORD)
    fine = largest_lyapunov(p, OMEGA, 0.1, options=LyapunovOptions(t_transient=100.0, t_record=200.0, dt=0.0025,
                                                                   renorm_interval=0.05))
    assert abs(float(coarse.exponent) - float(fine.exponent)) < 1e-3


def test_rotor_state_and_tangent_equal_the_reference_rk4():
    # The rotor's state and tangent, stepped by the RK4 core in component form (the tangent by
    # jvp through its stage function), against diffrax's RK4 (rk4_reference) on the augmented
    # state vector (y, J y) of rotating_frame_rhs: the same scheme, so equal to rounding over two
    # renormalisation intervals (400 steps; measured 4e-15 in log |v|, 4e-15 of the state's
    # scale), in the hardest structure: four blades, roll and pitch, exact geometry, smoothed
    # dry friction. A wrong tangent shows at O(1) in log_growth, a wrong stage at ~dt^4 ~ 1e-9.
    import diffrax
    from rk4_reference import RK4

    from gr_jax.models.equations_of_motion import initial_state, rotating_frame_rhs
    from gr_jax.parameters import in_seconds

    p = tang_dowell_1986(N=4, fuselage="roll_pitch", geometry="exact", blade_damper="dry_friction", m_db=0.025,
                         m_hx=0.5, m_hz=0.5)
    options = LyapunovOptions(t_transient=0.0, t_record=2.0, dt=0.005, renorm_interval=1.0, n_blocks=2,
                              save_samples=True, sign_smoothing=0.01)
    r = largest_lyapunov(p, 1.78, 0.3, 0.1, options=options)

    ps, w = in_seconds(p), 2 * math.pi * 1.78
    y = initial_state(p, 0.3, 0.1)
    n = y.shape[0]
    v = jnp.full(n, 1 / math.sqrt(n))

    def field(t, yv, args):
        f, jv = jax.jvp(lambda z: rotating_frame_rhs(t, z, ps, w, 0.01), (yv[:n],), (yv[n:],))
        return jnp.concatenate([f, jv])

    logs, states = [], []
    for k in range(2):
        sol = diffrax.diffeqsolve(diffrax.ODETerm(field), RK4(), t0=float(k), t1=float(k + 1), dt0=0.005,
                                  y0=jnp.concatenate([y, v]), stepsize_controller=diffrax.ConstantStepSize(),
                                  max_steps=256)
        y, v = sol.ys[-1][:n], sol.ys[-1][n:]
        logs.append(float(jnp.log(jnp.linalg.norm(v))))
        v = v / jnp.linalg.norm(v)
        states.append(np.asarray(y))
    assert int(r.status) == STATUS_OK
    assert abs(logs[0]) > 0.1  # the tangent does grow or shrink: the comparison is not of zeros
    np.testing.assert_allclose(np.asarray(r.log_growth), logs, rtol=0, atol=1e-12)
    states = np.stack(states)
    np.testing.assert_allclose(np.asarray(r.samples) / np.abs(states).max(), states / np.abs(states).max(),
                               rtol=0, atol=1e-12)
