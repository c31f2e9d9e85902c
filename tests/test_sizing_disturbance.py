"""Differentiable roll-disturbance threshold (gr_jax.sizing.disturbance).

The rotor: the preset with dry friction in the blades (sigma = 0, gear m_hx = 0.5), m_db = 0.025,
at the paper's 1.78 Hz, with ``DISTURBANCE_OPTIONS`` (Tsit5, constant dt = 0.01 s, horizon
T = 40 s). One compiled value-and-gradient kernel (scalar omega, differentiable in m_db, m_hx,
omega, lower and upper) serves the gradient, agreement and no-bracket tests; the vmap test
compiles the batched search once more.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gr_jax.analyses import thresholds as th
from gr_jax.parameters import tang_dowell_1986
from gr_jax.sizing import disturbance as dist

OMEGA = 1.78
M_DB = 0.025
M_HX = 0.5
ROTOR = tang_dowell_1986(blade_damper="dry_friction", m_db=M_DB)


def _threshold(x, lower, upper):
    """Threshold and status at x = (m_db, m_hx, omega)."""
    params = ROTOR.replace(m_db=x[0], m_hx=x[1])
    r = dist.roll_disturbance_threshold(params, x[2], lower=lower, upper=upper)
    return r.threshold, r.status


_value_and_grad = jax.jit(jax.value_and_grad(_threshold, argnums=(0, 1, 2), has_aux=True))


def _at(m_db=M_DB, m_hx=M_HX, omega=OMEGA, lower=0.05, upper=2.0):
    (value, status), grads = _value_and_grad(jnp.array([m_db, m_hx, omega]), jnp.asarray(lower), jnp.asarray(upper))
    return float(value), int(status), grads


@pytest.fixture(scope="module")
def center():
    return _at()


def test_gradient_matches_central_differences(center):
    value, status, (g_x, g_lower, g_upper) = center
    assert status == dist.STATUS_FOUND
    assert 0.31 < value < 0.33
    assert float(g_lower) == 0.0 and float(g_upper) == 0.0  # an interior root does not move with the range
    # Central differences with a relative step 1e-4: truncation ~(1e-4)^2 = 1e-8 relative; each
    # value is converged to xtol = 1e-13 relative (and F is smooth to ~1e-15 here, see the module
    # docstring), which contributes ~1e-9 to the quotient. The implicit gradient is the exact
    # derivative of the discrete constant-step solve, so 1e-5 leaves a margin of >1000 on both.
    # The range only sets where the search starts (the root is interior): a narrow one saves a round.
    for k, (name, x0) in enumerate((("m_db", M_DB), ("m_hx", M_HX))):
        h = 1e-4 * x0
        plus = _at(**{name: x0 + h}, lower=0.30, upper=0.34)
        minus = _at(**{name: x0 - h}, lower=0.30, upper=0.34)
        assert plus[1] == minus[1] == dist.STATUS_FOUND
        fd = (plus[0] - minus[0]) / (2 * h)
        assert abs(float(g_x[k]) / fd - 1) < 1e-5, (name, float(g_x[k]), fd)
    # The threshold rises with blade friction (stronger friction holds a larger cycle) and with gear damping.
    assert float(g_x[0]) > 0 and float(g_x[1]) > 0
    assert np.isfinite(float(g_x[2]))


def test_agrees_with_the_adaptive_bisection(center):
    # The independent estimate: bisection on adaptive (rtol 1e-8) integration over 100 s with the
    # outcome rule; these arguments are those of tests/test_thresholds.py, so the suite compiles
    # that kernel once. Bracket width 5.5e-8 relative; measured 0.32036127.
    hb = th.hb_threshold(ROTOR, OMEGA)
    r = th.disturbance_threshold(ROTOR, OMEGA, options=th.ThresholdOptions(lower=0.2, upper=0.5, n_bisect=24, shape="roll",
                                 edge=True), hb_result=hb)
    assert int(r.status) == th.THRESHOLD_FOUND
    # The constant step dt = 0.01 s is the dominant difference: a_T moves by -4.3e-5 relative from
    # dt = 0.01 to 0.0025 here, and dt = 0.0025 agrees with the bisection to 1e-7; the horizon
    # T = 40 s adds ~1e-9, the bracket 5.5e-8. 1e-4 is about twice the expected difference.
    assert abs(center[0] / float(r.threshold) - 1) < 1e-4
    assert center[0] < float(r.threshold)  # the sign of the dt error (measured)


def test_vmap_over_operating_points_equals_a_loop(center):
    # Per-point ranges around the thresholds (0.320 and 0.376): fewer rounds, and lower / upper
    # are batched along with omega.
    omega = jnp.array([OMEGA, 2.0])
    r = dist.roll_disturbance_threshold(ROTOR, omega, lower=jnp.array([0.05, 0.3]), upper=jnp.array([2.0, 0.45]))
    loop = [center[0], _at(omega=2.0, lower=0.3, upper=0.45)[0]]
    np.testing.assert_array_equal(np.asarray(r.status), [dist.STATUS_FOUND] * 2)
    # The batched solves may round differently from the single ones; F is smooth to ~1e-15 and
    # each value converged to xtol = 1e-13, so agreement to 1e-12 relative.
    np.testing.assert_allclose(np.asarray(r.threshold), loop, rtol=1e-12)
    assert float(r.threshold[1]) > float(r.threshold[0])  # docs/thresholds.md: 0.376 at 2.0 Hz
    assert np.all(np.asarray(r.bracket_upper) / np.asarray(r.bracket_lower) - 1 <= 1e-13)


def test_no_bracket_gives_the_range_end_and_zero_gradients():
    # Below the threshold throughout [0.05, 0.2]: every size decays.
    value, status, (g_x, g_lower, g_upper) = _at(lower=0.05, upper=0.2)
    assert status == dist.STATUS_ALWAYS_DECAYS and value == 0.2
    np.testing.assert_array_equal(np.asarray(g_x), 0.0)
    assert float(g_lower) == 0.0 and float(g_upper) == 1.0
    # Above it throughout [0.4, 0.6]: every size grows.
    value, status, (g_x, g_lower, g_upper) = _at(lower=0.4, upper=0.6)
    assert status == dist.STATUS_ALWAYS_GROWS and value == 0.4
    np.testing.assert_array_equal(np.asarray(g_x), 0.0)
    assert float(g_lower) == 1.0 and float(g_upper) == 0.0
    # A non-finite input: FAILED, NaN value, but finite (zero) gradients.
    value, status, (g_x, g_lower, g_upper) = _at(omega=float("nan"))
    assert status == dist.STATUS_FAILED and np.isnan(value)
    np.testing.assert_array_equal(np.asarray(g_x), 0.0)
    # Too stiff for the step (dt lambda > STIFFNESS_LIMIT): FAILED rather than an unstable solve.
    value, status, (g_x, _, _) = _at(m_db=0.08)
    assert status == dist.STATUS_FAILED and np.all(np.isfinite(np.asarray(g_x)))


def test_options_and_inputs_are_checked():
    from gr_jax.analyses import time_integration as ti

    with pytest.raises(ValueError, match="constant step"):
        dist.roll_disturbance_threshold(ROTOR, OMEGA, options=ti.IntegrationOptions(sign_smoothing=0.01))
    with pytest.raises(ValueError, match="smoothed sign"):
        dist.roll_disturbance_threshold(ROTOR, OMEGA, options=ti.IntegrationOptions(dt=0.01, max_steps=20_000))
    with pytest.raises(ValueError, match="lower < upper"):
        dist.roll_disturbance_threshold(ROTOR, OMEGA, lower=0.5, upper=0.2)
    with pytest.raises(ValueError, match="1-D"):
        dist.roll_disturbance_threshold(ROTOR, jnp.ones((2, 2)))
    # m_db = 0.025, dt = 0.01, v_s = 0.01: dt lambda = 0.01 (2 pi)^2 0.025 / (0.01 (1 - 0.244)) = 1.31.
    np.testing.assert_allclose(float(dist.stiffness(ROTOR, dist.DISTURBANCE_OPTIONS)),
                               (2 * np.pi) ** 2 * 0.025 / (1 - 0.244), rtol=1e-12)


@pytest.mark.slow  # compiles the gradient of the batched search (~25 s on 2 cores)
def test_gradient_under_vmap_equals_a_loop_and_omega_differences(center):
    omega = jnp.array([OMEGA, 2.0])
    lower, upper = jnp.array([0.3, 0.3]), jnp.array([0.34, 0.45])

    def total(x, w):
        params = ROTOR.replace(m_db=x[0], m_hx=x[1])
        return jnp.sum(dist.roll_disturbance_threshold(params, w, lower=lower, upper=upper).threshold)

    g_x, g_w = jax.jit(jax.grad(total, argnums=(0, 1)))(jnp.array([M_DB, M_HX]), omega)
    at_2 = _at(omega=2.0, lower=0.3, upper=0.45)
    loop_x = np.asarray(center[2][0][:2]) + np.asarray(at_2[2][0][:2])
    loop_w = [float(center[2][0][2]), float(at_2[2][0][2])]
    # The same implicit gradient per point, batched: agreement to rounding (values to 1e-13).
    np.testing.assert_allclose(np.asarray(g_x), loop_x, rtol=1e-9)
    np.testing.assert_allclose(np.asarray(g_w), loop_w, rtol=1e-9)
    # d threshold / d omega against central differences. The finite-horizon threshold has fine
    # structure in omega (the phase of the rotor at T moves by 2 pi T = 250 rad per Hz): the
    # central-difference error is measured to be 2.4e4 h^2 relative (2.4e-6 at h = 1e-5 Hz,
    # 2.5e-8 at 1e-6 Hz), so the step is h = 1e-6 Hz: truncation 2.5e-8, and the values' 1e-13
    # convergence contributes 5e-8 to the quotient, both far below 1e-5.
    h = 1e-6
    r = dist.roll_disturbance_threshold(ROTOR, jnp.array([OMEGA + h, OMEGA - h]), lower=0.3, upper=0.34)
    fd = (float(r.threshold[0]) - float(r.threshold[1])) / (2 * h)
    assert abs(loop_w[0] / fd - 1) < 1e-5
