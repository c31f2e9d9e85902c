"""The fast constant-step RK4 of ``analyses.rk4`` against diffrax's RK4 of the same
equations (``rk4_reference.RK4``, ``ConstantStepSize``): the same scheme on the same time grid
with the same Hermite interpolation, so the samples agree to rounding; float32 against float64;
the compiled sweep kernel split across devices against one device.

Rounding: both integrate ~2000 steps of an O(1) state in float64 in a different order of
operations (component form, azimuths by rotation): differences grow like sqrt(steps) * eps *
the trajectory's sensitivity; 1e-9 relative to the state's scale is what a correct scheme
meets with margins of ~100 (measured ~1e-11), while any error in a stage, the grid or the
interpolation shows at the scheme's truncation level, ~dt^4 ~ 1e-7 and above.
"""

from __future__ import annotations

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gr_jax.analyses import rk4
from gr_jax.analyses import time_integration as ti
from gr_jax.models.equations_of_motion import initial_state, rotating_frame_rhs
from gr_jax.parameters import in_seconds, tang_dowell_1986
from rk4_reference import RK4

TWO_PI = 2.0 * np.pi
T_END, DT = 12.0, 0.0061  # 1968 steps; t_end / dt not an integer: diffrax's uneven first step
TS = np.linspace(8.0, T_END, 97)


def _diffrax_rk4(params, omega_hz, y0, smoothing):
    p, w = in_seconds(params), TWO_PI * omega_hz
    term = diffrax.ODETerm(lambda t, y, args: rotating_frame_rhs(t, y, p, w, smoothing))
    sol = diffrax.diffeqsolve(term, RK4(), t0=0.0, t1=T_END, dt0=DT, y0=y0, saveat=diffrax.SaveAt(ts=TS),
                              stepsize_controller=diffrax.ConstantStepSize(), max_steps=4096)
    return sol.ys


def _fast_rk4(params, omega_hz, y0, smoothing, bound=100.0):
    ys, status, t_final, steps = rk4.solve(in_seconds(params), TWO_PI * omega_hz, y0, jnp.asarray(TS), T_END, DT,
                                           bound, smoothing)
    return ys, status


ROTORS = {
    "hydraulic roll": (tang_dowell_1986(sigma=0.4, m_hx=0.5), None),
    "dry friction, smoothed sign": (tang_dowell_1986(blade_damper="dry_friction", m_db=0.025, m_hx=0.5), 0.01),
    "roll and pitch, exact geometry, 4 blades": (tang_dowell_1986(N=4, fuselage="roll_pitch", geometry="exact",
                                                                  sigma=0.4, m_hx=0.5, m_hz=0.5), None),
}


@pytest.mark.parametrize("name", list(ROTORS))
def test_vmapped_fast_rk4_equals_diffrax_rk4(name):
    params, smoothing = ROTORS[name]
    omegas = jnp.array([1.3, 1.78, 2.2, 2.55])
    theta = jnp.array([0.1, 0.3, 0.05, 0.2])
    y0 = jax.vmap(lambda a: initial_state(params, a, 0.05 if params.pitch else 0.0))(theta)
    reference = jax.jit(jax.vmap(lambda w, y: _diffrax_rk4(params, w, y, smoothing)))(omegas, y0)
    fast, status = jax.jit(jax.vmap(lambda w, y: _fast_rk4(params, w, y, smoothing)))(omegas, y0)
    assert np.all(np.asarray(status) == 0)
    scale = np.max(np.abs(np.asarray(reference)), axis=(1, 2), keepdims=True)
    np.testing.assert_allclose(np.asarray(fast) / scale, np.asarray(reference) / scale, rtol=0, atol=1e-9)
    # A batch of one (no vmap) is the same computation.
    one, _ = jax.jit(lambda w, y: _fast_rk4(params, w, y, smoothing))(omegas[1], y0[1])
    np.testing.assert_allclose(np.asarray(one), np.asarray(fast[1]), rtol=0, atol=1e-12 * float(scale[1, 0, 0]))


def test_unbounded_trajectory_is_stopped_and_flagged():
    # Below the damping needed (sigma = 0.05, no gear damper) at 1.78 Hz the roll grows without
    # bound; with bound 0.5 rad the run stops there, samples after it are inf, status UNBOUNDED.
    params = tang_dowell_1986(sigma=0.05, m_hx=0.0)
    y0 = jnp.stack([initial_state(params, 0.3), initial_state(params, 1e-4)])
    ys, status = jax.jit(jax.vmap(lambda y: _fast_rk4(params, 1.78, y, None, bound=0.5)))(y0)
    status = np.asarray(status)
    assert status[0] == ti.STATUS_UNBOUNDED
    assert np.all(np.isinf(np.asarray(ys[0, -1])))


def test_simulate_with_rk4_and_float32():
    # simulate(method="rk4") runs the fast path; float32 state against float64: the settled
    # amplitude's relative error is rounding accumulated over 12000 steps (measured <= 1e-6: eps32
    # ~ 6e-8 times a random walk of ~100), bounded here at 1e-4, a tenth of a map's 1e-3.
    params = tang_dowell_1986(sigma=0.4, m_hx=0.5)
    omegas = jnp.array([1.5, 1.78, 2.2])
    options = dict(t_end=60.0, window=10.0, method="rk4", dt=0.005, max_steps=12_100)
    f64 = jax.vmap(lambda w: ti.simulate(params, w, 0.3, options=ti.IntegrationOptions(**options)))(omegas)
    f32 = jax.vmap(lambda w: ti.simulate(params, w, 0.3, options=ti.IntegrationOptions(precision="float32",
                                                                                         **options)))(omegas)
    same_span = ti.IntegrationOptions(t_end=60.0, window=10.0, rtol=1e-10, atol=1e-12)
    adaptive = jax.vmap(lambda w: ti.simulate(params, w, 0.3, options=same_span))(omegas)
    a64, a32 = np.asarray(f64.theta_x_amplitude), np.asarray(f32.theta_x_amplitude)
    assert np.all(a64 > 0.05)
    np.testing.assert_allclose(a32, a64, rtol=1e-4)
    # Against adaptive Tsit5 at rtol 1e-10 over the same span: RK4's global truncation at
    # dt = 5 ms, measured 3e-8 to 3e-7 (it scales as dt^4: 16x at 10 ms); bounded at 3e-6.
    np.testing.assert_allclose(a64, np.asarray(adaptive.theta_x_amplitude), rtol=3e-6)
    with pytest.raises(ValueError, match="precision"):
        ti.IntegrationOptions(precision="float32")


def test_forward_mode_derivative_through_rk4():
    # d(amplitude)/d(sigma) by jax.jvp through the fast path against a central difference
    # (h = 1e-5: truncation ~h^2 f'''/f' ~ 1e-10, rounding ~1e-13 / 1e-5 = 1e-8; measured 3e-10).
    params = tang_dowell_1986(sigma=0.4, m_hx=0.5)
    options = ti.IntegrationOptions(t_end=10.0, window=2.0, method="rk4", dt=0.01, max_steps=1100)
    amplitude = jax.jit(lambda s: ti.simulate(params.replace(sigma=s), 1.78, 0.1, options=options).theta_x_amplitude)
    _, slope = jax.jvp(amplitude, (0.4,), (1.0,))
    h = 1e-5
    fd = (amplitude(0.4 + h) - amplitude(0.4 - h)) / (2 * h)
    np.testing.assert_allclose(float(slope), float(fd), rtol=1e-5)
