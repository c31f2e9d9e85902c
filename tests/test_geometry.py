"""Geometric nonlinearity (docs/model.md section 3): linear, quadratic and exact lag geometry.

The right-hand sides are checked directly as Taylor expansions of each other; the time
integrations check that the geometries agree when the physical lag xi~/kappa is small and part
ways when it is large.
"""

import math

import jax.numpy as jnp
import numpy as np
import pytest

from gr_jax.analyses import time_integration as ti
from gr_jax.models.equations_of_motion import rotating_frame_rhs, state_size
from gr_jax.parameters import TANG_DOWELL_1986_OMEGA, in_seconds, tang_dowell_1986

OMEGA = TANG_DOWELL_1986_OMEGA
GEOMETRIES = ("linear", "quadratic", "exact")


def _rhs(geometry, fuselage, y, t=0.37):
    params = in_seconds(tang_dowell_1986(geometry=geometry, fuselage=fuselage))
    return np.asarray(rotating_frame_rhs(t, jnp.asarray(y), params, 2 * math.pi * OMEGA))


def _slope(amplitudes, differences):
    return np.polyfit(np.log(amplitudes), np.log(differences), 1)[0]


@pytest.mark.parametrize("fuselage", ["roll", "roll_pitch"])
def test_quadratic_is_the_second_order_expansion_of_exact(fuselage):
    # Scale a whole random state (lags, angles and rates) by a: linear geometry is exact to
    # O(a) (its error is O(a^2)), quadratic keeps every O(a^2) term (its error is O(a^3)). The
    # hydraulic dampers are the same in every geometry and cancel. Over a = 1e-3..1e-2 the next
    # order changes a slope by O(a) ~ 1 %; roundoff (the exact form's sum of kappa Omega^2 cos psi_k,
    # ~1e-13) is far below the smallest difference (~1e-7).
    params = tang_dowell_1986(fuselage=fuselage)
    rng = np.random.default_rng(7)
    direction = rng.normal(size=state_size(params))
    amplitudes = np.geomspace(1e-3, 1e-2, 5)
    d_exact_quadratic, d_quadratic_linear, d_exact_linear = [], [], []
    for a in amplitudes:
        lin, quad, exact = (_rhs(g, fuselage, a * direction) for g in GEOMETRIES)
        d_exact_quadratic.append(np.linalg.norm(exact - quad))
        d_quadratic_linear.append(np.linalg.norm(quad - lin))
        d_exact_linear.append(np.linalg.norm(exact - lin))
    assert abs(_slope(amplitudes, d_exact_quadratic) - 3) < 0.05
    assert abs(_slope(amplitudes, d_quadratic_linear) - 2) < 0.05
    assert abs(_slope(amplitudes, d_exact_linear) - 2) < 0.05
    # The second-order parts agree: exact - linear ~ quadratic - linear, up to O(a) relative.
    assert d_exact_quadratic[0] < 0.05 * d_quadratic_linear[0]


def _limit_cycle(geometry, **overrides):
    return ti.simulate(tang_dowell_1986(geometry=geometry, **overrides), OMEGA, 0.1)


def test_geometries_agree_at_small_lag():
    # kappa = 300: physical lag xi~/kappa ~ 0.86 / 300 = 0.003 rad. The neglected terms are
    # O(xi/kappa) relative to the linear ones (they shift the mean lag, so max |xi~| by that
    # order); 3 xi~/kappa ~ 0.9 % bounds them. Measured: 0.05 % (theta_x) and 0.2 % (lag).
    reference = _limit_cycle("linear", kappa=300.0)
    xi_over_kappa = float(np.max(np.asarray(reference.lag_amplitude))) / 300.0
    tolerance = 3 * xi_over_kappa
    at_kappa_3 = {}
    for geometry in ("quadratic", "exact"):
        r = _limit_cycle(geometry, kappa=300.0)
        assert int(r.status) == ti.STATUS_SETTLED
        assert abs(float(r.theta_x_amplitude) / float(reference.theta_x_amplitude) - 1) < tolerance
        np.testing.assert_allclose(np.asarray(r.lag_amplitude), np.asarray(reference.lag_amplitude), rtol=tolerance)
        assert abs(float(r.lam) / float(reference.lam) - 1) < xi_over_kappa
        np.testing.assert_allclose(np.asarray(r.inter_blade_phase), 2 * np.pi / 3, atol=0.05)
        at_kappa_3[geometry] = _limit_cycle(geometry)  # the preset's kappa = 3: lag ~0.29 rad
    # At kappa = 3 the geometries move the cycle by far more (about 2 % in theta_x) ...
    linear_3 = _limit_cycle("linear")
    for geometry, r in at_kappa_3.items():
        small = abs(float(_limit_cycle(geometry, kappa=300.0).theta_x_amplitude) / float(reference.theta_x_amplitude) - 1)
        large = abs(float(r.theta_x_amplitude) / float(linear_3.theta_x_amplitude) - 1)
        assert large > 5 * small
    # ... while quadratic and exact still agree with each other better than with linear.
    q, e = (float(at_kappa_3[g].theta_x_amplitude) for g in ("quadratic", "exact"))
    assert abs(e - q) < abs(q - float(linear_3.theta_x_amplitude))


def test_geometries_part_ways_at_large_lag():
    # No blade damper (sigma~ = 0) at 1.78 Hz: with linear geometry the lag runs to xi~ ~ 19
    # (xi ~ 370 deg, far outside any lag stop: the linear kinematics are meaningless there); the
    # quadratic and exact kinematics limit the motion at a few times smaller amplitude.
    linear, quadratic, exact = (_limit_cycle(g, sigma=0.0) for g in GEOMETRIES)
    assert float(np.max(np.asarray(linear.lag_amplitude_deg))) > 180.0
    lin = float(linear.theta_x_amplitude)
    for r in (quadratic, exact):
        assert int(r.status) in (ti.STATUS_SETTLED, ti.STATUS_GROWING, ti.STATUS_DECAYING)
        assert float(r.theta_x_amplitude) < 0.5 * lin
    q, e = float(quadratic.theta_x_amplitude), float(exact.theta_x_amplitude)
    assert abs(e - q) < 0.1 * abs(lin - q)
