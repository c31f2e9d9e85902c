"""Describing functions (docs/model.md section 4) against quadrature of the first harmonic.

N(V) = (1/pi) int_0^{2 pi} M(V cos a) cos a da, for each damper law M of ``models.dampers``
(the time-domain laws themselves, so the two forms are checked against each other).

Tolerance: 1e-8 relative. The integrand is a polynomial in cos a between breakpoints (sign
changes of v at a = pi/2, 3 pi/2 and the combined damper's knees |V cos a| = v*), which are given
to ``quad``, so Gauss-Kronrod is exact to rounding on each piece (error ~1e-14, asked for with
epsrel 1e-13); the closed forms round at ~1e-15. 1e-8 leaves a wide margin yet catches any wrong
coefficient (those errors are O(1e-2) or more).
"""

import math

import jax
import numpy as np
import pytest
from scipy.integrate import quad

from gr_jax.models.dampers import (
    blade_damper_moment,
    blade_describing_function,
    combined_knee,
    gear_damper_moment,
    gear_describing_function,
)

RTOL = 1e-8


def first_harmonic(moment, V, knee=None):
    """(1/pi) int_0^{2pi} M(V cos a) cos a da with breakpoints at every discontinuity / kink."""
    points = [0.5 * math.pi, 1.5 * math.pi]
    if knee is not None and knee < V:
        a1 = math.acos(knee / V)
        points += [a1, math.pi - a1, math.pi + a1, 2 * math.pi - a1]
    law = jax.jit(moment)
    value, error = quad(lambda a: float(law(V * math.cos(a))) * math.cos(a), 0.0, 2 * math.pi,
                        points=sorted(points), epsabs=1e-15, epsrel=1e-13, limit=400)
    assert error < 1e-12 * max(1.0, abs(value))
    return value / math.pi


# (kind, sigma, m_db, m0, d, V): V below and above the combined damper's knee sqrt(m0/sigma) = 0.5.
BLADE_CASES = [
    ("hydraulic", 0.4, 0.0, 0.0, 0.0, 0.7),
    ("hydraulic", 1.3, 0.0, 0.0, 0.0, 2.5),
    ("dry_friction", 0.0, 0.03, 0.0, 0.0, 0.2),
    ("dry_friction", 0.0, 0.5, 0.0, 0.0, 3.0),
    ("combined", 0.4, 0.0, 0.1, 0.15, 0.3),   # below the knee: purely quadratic
    ("combined", 0.4, 0.0, 0.1, 0.15, 0.5 + 1e-3),  # just past the knee
    ("combined", 0.4, 0.0, 0.1, 0.15, 0.9),
    ("combined", 0.4, 0.0, 0.1, 0.15, 6.0),
    ("combined", 2.0, 0.0, 0.5, 0.0, 1.7),     # flat beyond the knee (d = 0)
    ("hydraulic_dry", 0.4, 0.03, 0.0, 0.0, 0.8),
    ("hydraulic_dry", 0.4, 0.3, 0.0, 0.0, 0.05),
]


@pytest.mark.parametrize("kind, sigma, m_db, m0, d, V", BLADE_CASES)
def test_blade_describing_function_matches_quadrature(kind, sigma, m_db, m0, d, V):
    knee = float(combined_knee(sigma, m0)) if kind == "combined" else None
    if kind == "combined":
        assert knee == pytest.approx(math.sqrt(m0 / sigma))
    expected = first_harmonic(lambda v: blade_damper_moment(kind, v, sigma, m_db, m0, d), V, knee)
    got = float(blade_describing_function(kind, np.float64(V), sigma, m_db, m0, d))
    assert got == pytest.approx(expected, rel=RTOL, abs=0.0)


def test_viscous_blade_has_no_nonlinear_part():
    assert float(blade_describing_function("viscous", np.float64(1.2), 0.0, 0.0, 0.0, 0.0)) == 0.0


@pytest.mark.parametrize("m_h, m_d, V", [(0.5, 0.0, 1.1), (0.0, 0.02, 0.4), (0.5, 0.02, 0.07), (0.3, 0.1, 2.0)])
def test_gear_describing_function_matches_quadrature(m_h, m_d, V):
    expected = first_harmonic(lambda v: gear_damper_moment(v, m_h, m_d), V)
    got = float(gear_describing_function(np.float64(V), m_h, m_d))
    assert got == pytest.approx(expected, rel=RTOL, abs=0.0)


def test_combined_describing_function_is_continuous_at_the_knee():
    # At V = v* theta0 = pi/2 and the outer formula must equal the hydraulic one: (2/pi) sigma V^2
    # (4/3) = (8/3pi) sigma V^2. Within 1e-6 of the knee the jump is O(1e-6) relative (slope
    # continuity is not claimed), so 1e-5 separates a continuous form from a wrong constant.
    sigma, m0, d = 0.4, 0.1, 0.15
    knee = math.sqrt(m0 / sigma)
    below = float(blade_describing_function("combined", np.float64(knee * (1 - 1e-7)), sigma, 0.0, m0, d))
    above = float(blade_describing_function("combined", np.float64(knee * (1 + 1e-7)), sigma, 0.0, m0, d))
    assert above == pytest.approx(below, rel=1e-5)
