"""Damper laws from test data in the analyses: a force-velocity table sampled from an analytic
law reproduces that law's harmonic-balance limit cycles and time integration, and harmonic balance
of a table law agrees with time integration of the same table.

The laws a continuous table can carry: viscous (a straight line, the same as extra n_b),
hydraulic (sigma v|v|) and the combined damper (quadratic to its knee, then linear), and the gear's
hydraulic m_hx v|v| as a gear table. The dry-friction laws (``dry_friction``, ``hydraulic_dry``,
gear m_dx) jump at v = 0 and cannot be a table: ``ForceVelocityTable.from_points`` refuses a
moment at rest (a breakaway friction is a separate element), so they are not sampled here.

Table density. PCHIP (scipy's slopes) reproduces a line exactly, but not a quadratic: its
interior slopes are weighted harmonic means of the neighbouring secants. On a geometric grid of
ratio 1 + e the relative slope error is O(e^2), and the cubic's relative error with it; next to
v = 0 the first gap (0 to v_1) is out of proportion to the grid and the error there is O(1), but
its weight in the describing function at amplitude V falls like (v_1 / V)^4. Measured for sigma
v^2 on 800 geometric points over 1e-4..10 (e = 0.0145): describing-function error 4e-9 at
V >= 30 v_1, 1e-9 at 100 v_1. ``_quadratic_grid`` below (e ~ 0.018, v_1 = V / 200 for the
cycles' smallest lag-rate amplitude V ~ 3 rad/s) so keeps the law's error near 1e-8, two decades
below the 1e-6 asked of the limit cycles: the amplitude moves by that relative error divided by
d log(N/V) / d log V (1 for the hydraulic law). The combined damper's kink at its knee needs a
knot at the knee and a grid graded towards it from both sides (a kink inside a piece is an
O(h dslope) error there).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gr_jax.analyses.harmonic_balance import HBOptions, limit_cycles
from gr_jax.analyses.linear import growth_rate
from gr_jax.analyses.time_integration import IntegrationOptions, simulate
from gr_jax.models.damper_tables import ForceVelocityTable
from gr_jax.models.dampers import blade_damper_moment, combined_describing_function
from gr_jax.parameters import in_seconds, linearized, tang_dowell_1986

OMEGAS = jnp.array([1.6, 2.0, 2.4])   # Hz, inside the preset's band of cycles (one each)
TWO_PI = 2.0 * math.pi


def _quadratic_grid(v_max: float, v_first: float = 0.015, points: int = 400) -> np.ndarray:
    return np.concatenate([[0.0], np.geomspace(v_first, v_max, points)])


def _cycles(params, options=HBOptions()):
    r = limit_cycles(params, OMEGAS, options=options)
    return np.asarray(r.theta_x0), np.asarray(r.lam), np.asarray(r.n_branches)


def _assert_same_cycles(table_rotor, law_rotor, rtol, options=HBOptions()):
    a_t, lam_t, n_t = _cycles(table_rotor, options)
    a_l, lam_l, n_l = _cycles(law_rotor)
    np.testing.assert_array_equal(n_t, n_l)
    assert n_l.min() >= 1
    np.testing.assert_allclose(a_t, a_l, rtol=rtol, equal_nan=True)
    np.testing.assert_allclose(lam_t, lam_l, rtol=rtol, equal_nan=True)


@pytest.fixture(scope="module")
def hydraulic_pair():
    law = tang_dowell_1986()                                   # hydraulic, sigma 0.4 per rad
    sigma = float(law.sigma[0])                                # sigma is the same in seconds
    v = _quadratic_grid(30.0)
    table = ForceVelocityTable.from_points(v, sigma * v * v)
    return tang_dowell_1986(blade_damper="tabulated", damper_table=table), law


def test_viscous_table_is_extra_n_b():
    # A straight line is exact in PCHIP: M = c v [1/s] is 2 n = c / (2 pi) in Hz, n_b + c / (4 pi).
    c = 0.3
    table = ForceVelocityTable.from_points([0.0, 1.0], [0.0, c])
    tab = tang_dowell_1986(blade_damper="tabulated", damper_table=table)
    law = tang_dowell_1986(blade_damper="viscous", n_b=float(tab.n_b[0]) + c / (4.0 * math.pi))
    # Both are rounding apart (the table's describing function is quadrature to 1e-13).
    _assert_same_cycles(tab, law, rtol=1e-9)
    np.testing.assert_allclose(growth_rate(tab, OMEGAS), growth_rate(law, OMEGAS), rtol=1e-12, atol=1e-14)


def test_hydraulic_table_limit_cycles(hydraulic_pair):
    _assert_same_cycles(*hydraulic_pair, rtol=1e-6)


def test_hydraulic_table_time_integration(hydraulic_pair):
    # Same options, same start: the trajectories differ by the law's 1e-8 error (and the
    # adaptive steps it moves), far below 1e-4.
    options = IntegrationOptions(t_end=30.0, window=10.0, rtol=1e-10, atol=1e-12)
    tab, law = (simulate(p, 2.4, 0.3, options=options) for p in hydraulic_pair)
    for name in ("theta_x_amplitude", "lag_amplitude", "lam"):
        np.testing.assert_allclose(np.asarray(getattr(tab, name)), np.asarray(getattr(law, name)), rtol=1e-4)


def _combined_grid(knee: float, v_max: float) -> np.ndarray:
    # A knot at the knee (the law's kink) and a grid graded geometrically (ratio 1.02) away from it
    # on both sides: the monotone cubic's slope at the knee averages the two sides' secants, and
    # the error that leaves is confined to pieces as short as the grading makes them (uniform
    # pieces of knee / 800 leave 8e-5 in the describing function, this grid 2e-8).
    near = knee * np.geomspace(1e-5, 0.3, int(math.log(0.3 / 1e-5) / 0.02))
    return np.unique(np.concatenate([np.linspace(0.0, knee, 801), knee - near, knee + near,
                                     knee + np.linspace(0.3 * knee, v_max - knee, 200)]))


def test_combined_table_limit_cycles_and_time_integration():
    law = tang_dowell_1986(blade_damper="combined", sigma=0.4, m0=0.1, d=0.05)
    s = in_seconds(law)
    sigma, m0, d = (float(getattr(s, n)[0]) for n in ("sigma", "m0", "d"))
    knee = math.sqrt(m0 / sigma)
    v = _combined_grid(knee, 30.0)
    moment = np.asarray(blade_damper_moment("combined", jnp.asarray(v), sigma, 0.0, m0, d))
    table = ForceVelocityTable.from_points(v, moment)
    # The sampled law's describing function against the closed form, over the cycles' range.
    V = np.geomspace(0.5, 10.0, 25)
    np.testing.assert_allclose(np.asarray(jax.jit(table.describing_function)(V)),
                               np.asarray(combined_describing_function(V, sigma, m0, d)), rtol=1e-7)
    tab = tang_dowell_1986(blade_damper="tabulated", damper_table=table)
    _assert_same_cycles(tab, law, rtol=1e-6)
    # Time integration of the table against the law's (the knee is crossed twice a lag cycle).
    options = IntegrationOptions(t_end=30.0, window=10.0, rtol=1e-10, atol=1e-12)
    s_t, s_l = (simulate(p, 2.0, 0.3, options=options) for p in (tab, law))
    for name in ("theta_x_amplitude", "lag_amplitude", "lam"):
        np.testing.assert_allclose(np.asarray(getattr(s_t, name)), np.asarray(getattr(s_l, name)), rtol=1e-4)


def test_gear_table_limit_cycles_and_time_integration():
    # The gear's m_hx v|v| (per rad: the same in seconds) as a gear table; the rotor goes to the
    # seeded search (the scan's gear forms do not cover a table), compared with the seeded search.
    law = tang_dowell_1986(m_hx=0.5)              # the preset: hydraulic blades, whose cycle is bounded
    m_hx = float(law.m_hx)
    v = _quadratic_grid(60.0)
    table = ForceVelocityTable.from_points(v, m_hx * v * v)
    tab = tang_dowell_1986(gear_table=table)
    assert float(tab.m_hx) == 0.0
    seeds = HBOptions(method="seeds")
    a_t, lam_t, n_t = _cycles(tab, seeds)
    a_l, lam_l, n_l = _cycles(law, seeds)
    np.testing.assert_array_equal(n_t, n_l)
    np.testing.assert_allclose(a_t, a_l, rtol=1e-6, equal_nan=True)
    np.testing.assert_allclose(lam_t, lam_l, rtol=1e-6, equal_nan=True)
    # From the seeded cycle's roll amplitude at 2.0 Hz, where the trajectory stays on the bounded
    # cycle: the two runs differ by the table's 1e-8 law error and the steps it moves.
    options = IntegrationOptions(t_end=30.0, window=10.0, rtol=1e-10, atol=1e-12)
    start = float(a_l[1, 0])
    s_t, s_l = (simulate(p, 2.0, start, options=options) for p in (tab, law))
    for name in ("theta_x_amplitude", "lag_amplitude", "lam"):
        np.testing.assert_allclose(np.asarray(getattr(s_t, name)), np.asarray(getattr(s_l, name)), rtol=1e-4)


def test_linear_stability_of_a_table_is_multiblade_with_its_slope():
    # A relief valve: slope c to the knee, then c / 20; linear stability sees c only.
    c = 0.4
    table = ForceVelocityTable.from_points([0.0, 0.5, 1.0, 5.0], [0.0, 0.5 * c, 0.5 * c + 0.025 * c, 0.5 * c + 0.225 * c])
    tab = tang_dowell_1986(blade_damper="tabulated", damper_table=table)
    viscous = tang_dowell_1986(blade_damper="viscous", n_b=float(tab.n_b[0]) + 0.5 * table.slope_at_rest / TWO_PI)
    Omega = jnp.linspace(1.0, 4.0, 13)
    np.testing.assert_allclose(growth_rate(tab, Omega), growth_rate(viscous, Omega), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(growth_rate(linearized(tab), Omega), growth_rate(viscous, Omega), rtol=1e-12,
                               atol=1e-14)


def test_elastomeric_example_limit_cycles_against_time_integration():
    # The example sweep's rotor (sweeps/elastomeric_damper.yaml): harmonic balance uses the
    # Kelvin-Voigt element's exact first harmonic, time integration the element itself, so they
    # differ by the harmonics harmonic balance leaves out. On this rotor and gear that truncation
    # alone, measured with an analytic viscous lag damper of similar damping (n_b = 0.25 Hz,
    # omega_lag = 0.95 Hz) over the band of cycles (1.95-2.85 Hz), is -16..+9 % in roll, -7..+21 %
    # in the lag amplitude (the time integration's peak also carries the whirl's other harmonics)
    # and +0.4..0.7 % in frequency; the elastomer measures -15..+6 %, -4..+19 % and +0.5..0.7 %
    # (benchmarks/damper_tables_bench.py). The bounds hold these three speeds to that spread: a
    # wrong loss or storage term (a factor 2 pi, the test frequency for the whirl's) moves the
    # cycle by tens of per cent.
    import os

    from gr_jax.sweep.spec import load_spec

    spec = load_spec(os.path.join(os.path.dirname(__file__), "..", "sweeps", "elastomeric_damper.yaml"))
    params = spec.base_params
    speeds = jnp.array([2.2, 2.5, 2.8])
    hb = limit_cycles(params, speeds)
    assert np.all(np.asarray(hb.n_branches) == 1)
    theta_hb, xi_hb, lam_hb = (np.asarray(getattr(hb.branches, n)[:, 0]) for n in ("theta_x0", "xi0", "lam"))
    options = IntegrationOptions(t_end=300.0, window=60.0, max_steps=400_000)
    ode = jax.vmap(lambda w: simulate(params, w, 0.1, options=options))(speeds)
    assert np.all(np.asarray(ode.status) == 0)   # settled on its cycle
    roll = np.asarray(ode.theta_x_amplitude) / theta_hb - 1
    lag = np.asarray(ode.lag_amplitude)[:, 0] / xi_hb - 1
    lam = np.asarray(ode.lam) / lam_hb - 1
    assert np.all(np.abs(roll) < 0.08), roll
    assert np.all((lag > -0.05) & (lag < 0.22)), lag
    assert np.all(np.abs(lam) < 0.01), lam
