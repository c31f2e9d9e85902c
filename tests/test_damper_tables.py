"""Damper laws from test data (gr_jax.models.damper_tables), each against something independent.

- The force-velocity describing function (Gauss-Legendre per piece) against scipy's adaptive
  quadrature of the same interpolant, and against the closed forms of the analytic laws when the
  table is sampled from them (there the error is the interpolation's, bounded below).
- The interpolant against the rules it promises: through the points, monotone, odd, linear
  beyond the table with the end slope, the slope at rest by autodiff.
- The elastomer's Kelvin-Voigt element: its first harmonic by numerical quadrature of the
  time-domain moments equals the table at every table amplitude (the fit is exact there).
- Bad tables: errors that name the row.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import quad

from gr_jax.models.damper_tables import ElastomerTable, ForceVelocityTable, TableError
from gr_jax.models import dampers
from gr_jax.parameters import linearized, tang_dowell_1986

TWO_PI = 2.0 * math.pi


def relief_valve_table():
    """A hydraulic damper with a relief valve: c v below the relief rate, a much flatter slope
    above it, measured at 9 rates (seconds units)."""
    v = np.array([0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.8, 1.2, 2.0])
    c, relief, after = 2.0, 0.4, 0.15
    m = np.where(v < relief, c * v, c * relief + after * (v - relief))
    return ForceVelocityTable.from_points(v, m)


def scipy_law(table):
    """The same law built independently: scipy's PchipInterpolator through the points, linear
    beyond the last one with the interpolant's end slope."""
    from scipy.interpolate import PchipInterpolator

    v, m = np.asarray(table.velocity), np.asarray(table.moment)
    cubic = PchipInterpolator(v, m)
    end_slope = float(cubic.derivative()(v[-1]))
    return lambda x: np.where(x <= v[-1], cubic(np.minimum(x, v[-1])), m[-1] + end_slope * (x - v[-1]))


def numerical_df(table, V):
    """(4/pi) int_0^{pi/2} M(V cos a) cos a da by scipy's adaptive quadrature of ``scipy_law``,
    told where the knots are (the interpolant is only C1 there)."""
    law = scipy_law(table)
    knots = np.asarray(table.velocity)
    points = np.arccos(knots[(knots > 0) & (knots < V)] / V)
    value, _ = quad(lambda a: float(law(V * math.cos(a))) * math.cos(a), 0.0, math.pi / 2,
                    points=points if points.size else None, epsabs=1e-14, epsrel=1e-12, limit=500)
    return 4.0 / math.pi * value


@pytest.mark.parametrize("V", [0.05, 0.37, 0.4, 1.1, 2.0, 5.0])
def test_describing_function_matches_adaptive_quadrature(V):
    table = relief_valve_table()
    expected = numerical_df(table, V)
    # The per-piece Gauss-Legendre rule integrates a polynomial of cos a on each piece: its own
    # error is at rounding; 1e-10 is quad's tolerance with margin.
    assert float(table.describing_function(V)) == pytest.approx(expected, rel=1e-10)


def test_interpolant_is_monotone_odd_and_linear_beyond():
    table = relief_valve_table()
    v = np.asarray(table.velocity)
    m = np.asarray(table.moment)
    np.testing.assert_allclose(np.asarray(table.moment_at(v)), m, rtol=0, atol=1e-15)
    fine = np.linspace(0.0, 3.0, 3001)
    values = np.asarray(table.moment_at(fine))
    np.testing.assert_allclose(values, scipy_law(table)(fine), rtol=1e-13, atol=1e-15)
    assert np.all(np.diff(values) >= -1e-15)
    # No overshoot: between two points the moment stays between their moments.
    assert values.max() <= m[-1] + table.slope[-1] * (3.0 - v[-1]) + 1e-12
    np.testing.assert_array_equal(np.asarray(table.moment_at(-fine)), -values)
    beyond = np.array([2.5, 4.0])
    np.testing.assert_allclose(np.asarray(table.moment_at(beyond)), m[-1] + table.slope[-1] * (beyond - v[-1]),
                               rtol=1e-14)
    slope = float(jax.grad(lambda x: table.moment_at(x))(0.0))
    assert slope == pytest.approx(table.slope_at_rest, rel=1e-14)
    assert table.slope_at_rest == pytest.approx(2.0, rel=1e-12)  # the data's c, linear near rest


def test_table_sampled_from_hydraulic_law_reproduces_its_describing_function():
    # sigma v|v| sampled every h: PCHIP's error for a quadratic is O(h^2) in the slopes, so the
    # first harmonic at amplitudes spanning many points is within ~(h / V)^2 of the closed form.
    sigma = 0.4
    v = np.linspace(0.0, 20.0, 4001)  # h = 0.005 rad/s
    table = ForceVelocityTable.from_points(v, sigma * v * v)
    V = jnp.array([0.5, 1.0, 2.0, 3.0])  # Hz units: 2 pi V < 20 rad/s, inside the table
    got = table.describing_function_hz(V)
    want = dampers.blade_describing_function("hydraulic", V, sigma, 0.0, 0.0, 0.0)
    np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=1e-9)


def test_describing_function_gradient_is_finite_at_knots():
    table = relief_valve_table()
    df, grad = jax.jit(table.describing_function), jax.jit(jax.grad(table.describing_function))
    for V in (0.4, 0.5, 2.0, 2.0 + 1e-12):  # at knots and at the table's end
        g = float(grad(V))
        assert np.isfinite(g)
        fd = (float(df(V + 1e-6)) - float(df(V - 1e-6))) / 2e-6
        assert g == pytest.approx(fd, rel=1e-5)


def test_rotor_with_a_table_linearises_to_its_slope_at_rest():
    table = relief_valve_table()
    p = tang_dowell_1986(blade_damper="tabulated", damper_table=table, s_b=0.5)
    lin = linearized(p)
    # 2 n_b = s_b dM/dv(0) in seconds, /(2 pi) to Hz.
    np.testing.assert_allclose(np.asarray(lin.n_b), 0.03067 + 0.5 * 0.5 * 2.0 / TWO_PI, rtol=1e-14)


def elastomer_table():
    A = np.array([0.01, 0.02, 0.05, 0.1, 0.2, 0.3, 0.5, 1.0])
    storage = TWO_PI**2 * (0.6 + 0.4 / (1 + A / 0.1))
    loss = 0.8 * (0.7 + 0.3 / (1 + A / 0.2)) * storage
    return ElastomerTable.from_points(A, storage, loss, TWO_PI * 1.3)


def split_quadrature(f, breaks, nodes=20):
    """int_0^{pi/2} f(t) dt by Gauss-Legendre between the breaks (where f has its kinks): an
    integrand smooth on every piece gives rounding-level accuracy."""
    edges = np.unique(np.concatenate([[0.0, math.pi / 2], np.clip(breaks, 0.0, math.pi / 2)]))
    x, w = np.polynomial.legendre.leggauss(nodes)
    total = 0.0
    for lo, hi in zip(edges[:-1], edges[1:]):
        t = 0.5 * (hi - lo) * x + 0.5 * (hi + lo)
        total += 0.5 * (hi - lo) * np.dot(w, f(t))
    return total


def test_elastomer_element_reproduces_the_table_at_its_amplitudes():
    table = elastomer_table()
    w = table.frequency
    knots = np.asarray(table.amplitude)
    spring, dashpot = jax.jit(table.spring_moment), jax.jit(table.dashpot_moment)
    for i, A in enumerate(table.amplitude):
        # First harmonic of the time-domain moments under x = A sin(w t), by quadrature in time
        # split where x (and v) crosses a knot of the piecewise-linear spring (and dashpot).
        kinks = np.arcsin(np.clip(knots / A, 0.0, 1.0))
        storage = 4.0 / (math.pi * A) * split_quadrature(
            lambda t: np.asarray(spring(A * np.sin(t))) * np.sin(t), kinks)
        loss = 4.0 / (math.pi * A) * split_quadrature(
            lambda t: np.asarray(dashpot(A * w * np.sin(t))) * np.sin(t), kinks)
        assert storage == pytest.approx(table.storage[i], rel=1e-12)
        assert loss == pytest.approx(table.loss[i], rel=1e-12)
    closed = table.complex_stiffness(jnp.asarray(table.amplitude))
    np.testing.assert_allclose(np.asarray(closed[0]), table.storage, rtol=1e-12)
    np.testing.assert_allclose(np.asarray(closed[1]), table.loss, rtol=1e-12)
    # Below the first amplitude the element is linear: the first row's values.
    small = table.complex_stiffness(jnp.asarray([0.0, 0.5 * table.amplitude[0]]))
    np.testing.assert_allclose(np.asarray(small[0]), table.storage[0], rtol=1e-14)
    np.testing.assert_allclose(np.asarray(small[1]), table.loss[0], rtol=1e-14)
    # Between the amplitudes this table's element does not overshoot: K' and K'' stay between
    # the neighbouring rows (both fall with amplitude here).
    mid = np.sqrt(np.asarray(table.amplitude[:-1]) * np.asarray(table.amplitude[1:]))
    storage, loss = (np.asarray(x) for x in table.complex_stiffness(mid))
    for got, rows in ((storage, np.asarray(table.storage)), (loss, np.asarray(table.loss))):
        assert np.all(got <= rows[:-1]) and np.all(got >= rows[1:])


def test_elastomer_loss_at_another_frequency_is_the_dashpots():
    # At frequency omega the dashpot sees the rate amplitude omega A: its loss is omega times the
    # test-frequency gain at the amplitude omega A / omega_m (the same rate amplitude).
    table = elastomer_table()
    A, omega = 0.07, 2.0 * table.frequency
    _, loss = table.complex_stiffness(A, omega)
    _, at_test = table.complex_stiffness(A * omega / table.frequency)
    assert float(loss) == pytest.approx(float(at_test) * omega / table.frequency, rel=1e-13)


def test_elastomer_linearises_to_its_small_amplitude_element():
    table = elastomer_table()
    p = tang_dowell_1986(blade_damper="elastomeric", damper_table=table, n_b=0.0)
    lin = linearized(p)
    np.testing.assert_allclose(np.asarray(lin.omega_lag) ** 2 * TWO_PI**2, table.storage[0], rtol=1e-13)
    np.testing.assert_allclose(np.asarray(lin.n_b) * 2 * TWO_PI, table.loss[0] / table.frequency, rtol=1e-13)


@pytest.mark.parametrize("v, m, row, words", [
    ([0.0, 1.0, 2.0], [0.0, 1.0, 0.5], 2, "must not decrease"),
    ([0.0, 1.0, 1.0], [0.0, 1.0, 2.0], 2, "must increase"),
    ([0.0, -1.0], [0.0, 1.0], 1, "must be >= 0"),
    ([0.0, 1.0, np.nan], [0.0, 1.0, 2.0], 2, "finite"),
    ([0.0, 1.0], [0.1, 1.0], 0, "zero velocity must be 0"),
])
def test_bad_force_velocity_tables_name_the_row(v, m, row, words):
    with pytest.raises(TableError, match=words) as err:
        ForceVelocityTable.from_points(v, m)
    assert err.value.row == row


def test_too_short_tables_are_refused():
    with pytest.raises(TableError, match="at least two"):
        ForceVelocityTable.from_points([0.0], [0.0])
    with pytest.raises(TableError, match="at least two"):
        ElastomerTable.from_points([0.1], [1.0], [0.5], 1.0)


def test_bad_elastomer_tables_name_the_row():
    A = [0.01, 0.1, 0.5]
    with pytest.raises(TableError, match="storage must be > 0") as err:
        ElastomerTable.from_points(A, [1.0, 0.0, 1.0], [0.5, 0.5, 0.5], 5.0)
    assert err.value.row == 1
    with pytest.raises(TableError, match="loss falls too fast") as err:
        ElastomerTable.from_points(A, [1.0, 1.0, 1.0], [0.5, 0.5, 0.01], 5.0)
    assert err.value.row == 2
    with pytest.raises(TableError, match="amplitude must increase") as err:
        ElastomerTable.from_points([0.1, 0.1, 0.5], [1.0, 1.0, 1.0], [0.5, 0.5, 0.5], 5.0)
    assert err.value.row == 1
