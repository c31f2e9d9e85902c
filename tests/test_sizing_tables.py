"""Damper sizing with laws from test data: the tables' scale factors s_b, s_gx, s_gz as design
variables, their gradients through the solvers against central differences, the sizing file's
checks, and a relief-valve damper sized by its scale factor against a bisection.

One rotor-speed grid of 8 points (1.3-2.4 Hz) and one compiled kernel per damper law.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import quad
from scipy.interpolate import PchipInterpolator

from gr_jax import sizing
from gr_jax.config_checks import ConfigError
from gr_jax.models.damper_tables import ElastomerTable, ForceVelocityTable
from gr_jax.parameters import tang_dowell_1986
from gr_jax.sizing import config

TWO_PI = 2.0 * math.pi
OMEGA = jnp.linspace(1.3, 2.4, 8)  # Hz
USED = ("peak_roll_amplitude", "peak_lag_deg", "peak_growth_rate")
HB = {"method": "seeds"}  # the whirl scan does not take the laws from test data


def relief_valve_points(c=1.0, knee=0.5, ratio=0.1):
    """A relief-valve blade damper in the paper's Hz units: M = c v up to the knee rate, then the
    slope ratio x c (the valve open). Rates [Hz], moments [Hz^2] (like m_db)."""
    v = np.array([0.0, 0.25, 0.5, 1.0, 2.0, 4.0]) * knee / 0.5
    return v, np.where(v <= knee, c * v, c * knee + ratio * c * (v - knee))


def relief_valve_table():
    v, m = relief_valve_points()
    return ForceVelocityTable.from_points(v * TWO_PI, m * TWO_PI**2)  # seconds units


def elastomer_table():
    """A softening elastomer (K', K'' falling with amplitude) tested at 0.5 Hz, Hz^2 values."""
    amplitude = [0.02, 0.05, 0.1, 0.2, 0.4]  # scaled lag amplitude [rad]
    storage = np.array([0.3, 0.26, 0.22, 0.18, 0.15]) * TWO_PI**2
    loss = np.array([0.5, 0.42, 0.34, 0.27, 0.2]) * TWO_PI**2
    return ElastomerTable.from_points(amplitude, storage, loss, TWO_PI * 0.5)


def _quantities(params, design):
    return sizing.sizing_quantities(params, design, OMEGA, used=USED, hb_options=HB)


_values = jax.jit(_quantities)
_jacobian = jax.jit(jax.jacrev(_quantities, argnums=1))


def _check_gradients(params, s_b, h_rel=1e-4):
    # Reverse mode through the seeded HB Newton roots (implicit function theorem) and the
    # multiblade eigenvalues, against central differences with h = 1e-4 s_b: truncation
    # h^2 f'''/(6 f') ~ 1e-8 relative for these smooth curves, rounding eps_f / (h f') ~ 1e-9
    # (Newton converged past atol 1e-10); 1e-5 as in the hydraulic test (test_sizing).
    design = {"s_b": jnp.asarray(s_b)}
    jac = _jacobian(params, design)
    h = h_rel * s_b
    up = _values(params, {"s_b": jnp.asarray(s_b + h)})
    down = _values(params, {"s_b": jnp.asarray(s_b - h)})
    errors = {}
    for name in USED:
        ad = float(jac[name]["s_b"])
        fd = (float(up[name]) - float(down[name])) / (2 * h)
        assert np.isfinite(ad) and ad < 0, (name, ad)  # a larger damper: smaller cycles, more stable
        errors[name] = abs(ad - fd) / abs(fd)
        assert errors[name] < 1e-5, (name, ad, fd)
    print(params.blade_damper, s_b, {k: f"{v:.1e}" for k, v in errors.items()})


@pytest.mark.parametrize("s_b", [0.6, 1.0])  # the second reuses the compiled kernels
def test_tabulated_gradients_match_central_differences(s_b):
    params = tang_dowell_1986(blade_damper="tabulated", damper_table=relief_valve_table(), m_hx=0.5)
    roll = float(_values(params, {"s_b": jnp.asarray(s_b)})["peak_roll_amplitude"])
    assert 0.3 < roll < 1.0  # a limit cycle at every speed: the gradient is the HB roots'
    _check_gradients(params, s_b)


def test_elastomeric_gradients_match_central_differences():
    params = tang_dowell_1986(blade_damper="elastomeric", damper_table=elastomer_table(), m_hx=0.5)
    # The element's complex stiffness is C1 but not C2 in the amplitude at each table amplitude
    # (the saturation gain's sqrt(1 - r^2) at r = 1), so a central difference across a knot has
    # an O(h^1.5) error instead of O(h^2): h = 1e-6 s_b keeps it below the tolerance, rounding
    # eps_f / (h f') ~ 1e-10 / 1e-6 ~ 1e-7 with it.
    _check_gradients(params, 1.0, h_rel=1e-6)


def test_growth_rate_sees_the_table_slope_at_rest():
    # The linear system is the linearised one: a relief valve's slope c at rest is a viscous
    # damper 2 n_b = s_b c, so the growth rate at s_b equals the viscous rotor's (same arithmetic
    # up to the sum n_b + s_b c / 2).
    table = relief_valve_table()
    params = tang_dowell_1986(blade_damper="tabulated", damper_table=table, m_hx=0.5, s_b=0.6)
    c_hz = table.slope_at_rest / TWO_PI
    viscous = tang_dowell_1986(blade_damper="viscous", n_b=float(params.n_b[0]) + 0.6 * c_hz / 2)
    np.testing.assert_allclose(sizing.growth_rates(params, OMEGA), sizing.growth_rates(viscous, OMEGA),
                               rtol=0, atol=1e-13)


def _reference_slope(table, V):
    """dN/dV = (4/pi) int_0^{pi/2} M'(V cos a) cos^2 a da, M' from scipy's PCHIP (end slope beyond)."""
    v = np.asarray(table.velocity)
    d = PchipInterpolator(v, np.asarray(table.moment)).derivative()
    slope = lambda x: float(d(x)) if x <= v[-1] else float(d(v[-1]))  # noqa: E731
    knots = [math.acos(k / V) for k in v[1:] if k < V]
    value, _ = quad(lambda a: slope(V * math.cos(a)) * math.cos(a) ** 2, 0.0, math.pi / 2, points=knots or None,
                    epsabs=0, epsrel=1e-12, limit=200)
    return 4.0 / math.pi * value


def test_describing_function_slope_is_finite_at_the_knots():
    # V cos a reaches a knot v_j at a = arccos(v_j / V), whose derivative in V is infinite as
    # V -> v_j+. The boundary terms of neighbouring pieces cancel (M is continuous), leaving a
    # rounding error ~ eps / sqrt(2 eps) ~ 1e-8 relative one ulp above a knot; exactly at a knot
    # the piece is empty and its arccos is not differentiated. 1e-6 bounds both with room.
    table = relief_valve_table()
    slope = jax.jit(jax.vmap(jax.grad(table.describing_function)))
    amplitudes = []
    for knot in table.velocity[1:]:
        amplitudes += [knot, np.nextafter(knot, np.inf), np.nextafter(knot, -np.inf), knot * (1 + 1e-12),
                       knot * (1 - 1e-12), knot * 1.001]
    got = np.asarray(slope(jnp.asarray(amplitudes)))
    assert np.all(np.isfinite(got))
    want = np.asarray([_reference_slope(table, V) for V in amplitudes])
    np.testing.assert_allclose(got, want, rtol=1e-6)


# --------------------------------------------------------------------------------------------
# The sizing file's checks on the scale factors


def test_design_section_takes_the_scale_factors():
    tabulated = tang_dowell_1986(blade_damper="tabulated", damper_table=relief_valve_table(), m_hx=0.5)
    entry = {"init": 1.0, "lower": 0.1, "upper": 5.0}
    (variable,) = config._design_section({"s_b": entry}, tabulated, {})
    assert (variable.name, variable.units) == ("s_b", "1")
    elastomeric = tang_dowell_1986(blade_damper="elastomeric", damper_table=elastomer_table())
    assert config._design_section({"s_b": entry}, elastomeric, {})[0].name == "s_b"
    with pytest.raises(ConfigError, match=r"design.s_b\[0\].*one blade's s_b.*give design.s_b"):
        config._design_section({"s_b[0]": entry}, tabulated, {})
    with pytest.raises(ConfigError, match="design.s_b: blade_damper 'hydraulic' does not use s_b"):
        config._design_section({"s_b": entry}, tang_dowell_1986(m_hx=0.5), {})
    with pytest.raises(ConfigError, match="design.s_gx: s_gx scales a landing-gear damper table.*has none"):
        config._design_section({"s_gx": entry}, tabulated, {})
    geared = tang_dowell_1986(gear_table=relief_valve_table())
    assert config._design_section({"s_gx": entry}, geared, {})[0].name == "s_gx"
    with pytest.raises(ConfigError, match="design.m_hx: the gear table is the gear's damper law.*s_gx"):
        config._design_section({"m_hx": entry}, geared, {})
    with pytest.raises(ConfigError, match="design.s_gz: fuselage 'roll' does not use s_gz"):
        config._design_section({"s_gz": entry}, geared, {})


def test_growth_rate_objective_needs_a_slope_at_rest():
    entry = {"init": 1.0, "lower": 0.1, "upper": 5.0}
    tabulated = tang_dowell_1986(blade_damper="tabulated", damper_table=relief_valve_table(), m_hx=0.5)
    design = config._design_section({"s_b": entry}, tabulated, {})
    config._physics_checks(tabulated, design, "peak_growth_rate", {}, None)  # the valve's slope c at rest
    # A moment that starts flat (PCHIP's end slope of 0, v^2-like data) has no linear part.
    flat = ForceVelocityTable.from_points([0.0, 1.0, 2.0], [0.0, 1.0, 4.0])
    assert flat.slope_at_rest == 0.0
    hydraulic_like = tang_dowell_1986(blade_damper="tabulated", damper_table=flat, m_hx=0.5)
    with pytest.raises(ConfigError, match="objective.minimize: peak_growth_rate moves only"):
        config._physics_checks(hydraulic_like, config._design_section({"s_b": entry}, hydraulic_like, {}),
                               "peak_growth_rate", {}, None)


# --------------------------------------------------------------------------------------------
# A relief-valve damper sized by its scale factor


def test_relief_valve_sizing_against_bisection():
    # Smallest s_b with the (smooth) peak roll amplitude <= 0.6 rad. The size objective is s_b
    # itself and the peak falls with s_b, so the optimum is the root of peak(s_b) = 0.6: found
    # independently by bisection on the same quantity (which the optimiser never evaluates in
    # this way).
    params = tang_dowell_1986(blade_damper="tabulated", damper_table=relief_valve_table(), m_hx=0.5)
    limit = 0.6
    problem = sizing.sizing_problem({"s_b": (0.1, 5.0)}, objective="size",
                                    constraints={"peak_roll_amplitude": limit}, hb_options=HB)
    # penalty 100: the multipliers settle in a few updates (one variable, one active constraint).
    result = sizing.size_dampers(params, OMEGA, problem, {"s_b": 0.55}, {"s_b": (0.1, 5.0)}, tol=1e-6, penalty=100.0)
    # First-order optimal (``converged`` also asks the smooth maximum to be within 0.2 % of the
    # exact one, which p = 64 over these 8 speeds is not; the bisection below is on the same
    # smooth quantity).
    assert result.residual < 1e-6
    s_opt = result.design["s_b"]
    peak = lambda s: float(_values(params, {"s_b": jnp.asarray(s)})["peak_roll_amplitude"])  # noqa: E731
    lo, hi = 0.5, 0.6
    assert peak(lo) > limit > peak(hi)
    for _ in range(24):  # bracket 0.1 / 2^24 ~ 6e-9
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if peak(mid) > limit else (lo, mid)
    # tol = 1e-6 on g = peak / limit - 1, and d log peak / d log s_b ~ -0.6 here: s_b to ~2e-6
    # relative; 1e-5 leaves room for the HB solve tolerance.
    rel = abs(s_opt / hi - 1)
    print(f"s_b optimum {s_opt:.8f} in {result.iterations} iterations, bisection {hi:.8f}, rel {rel:.1e}")
    assert rel < 1e-5


def test_sizing_file_reads_a_table_beside_it_and_its_grid_check_keeps_it(tmp_path, monkeypatch):
    # A table file is relative to the sizing file (not the working folder), and the brute-force
    # grid check of a physical model rebuilds the rotor with its table.
    from gr_jax.sizing.checks import _grid_sweep

    folder = tmp_path / "case"
    folder.mkdir()
    (folder / "damper.csv").write_text("velocity [rad/s],moment [N m]\n0,0\n0.05,200\n0.1,300\n0.5,500\n")
    (folder / "size.yaml").write_text("""
model:
  blade_damper: tabulated
  damper_table: {file: damper.csv}
  physical: {N: 4, blade_mass_moment: 289.1, blade_inertia: 1084.7, blade_mass: 94.9, hinge_offset: 0.3048,
             hub_mass_x: 8026.6, hub_stiffness_x: 1240481.8, hub_damping_x: 51078.7, hub_hydraulic_x: 2.0e5}
design: {s_b: {init: 1.0, lower: 0.1, upper: 5.0}}
speeds: {start: 2.0, stop: 4.0, num: 5}
objective: {minimize: size}
constraints: {peak_roll_amplitude: {max: 0.01}}
output: size.h5
""")
    monkeypatch.chdir(tmp_path)   # elsewhere than the sizing file
    spec = config.load_sizing(str(folder / "size.yaml"))
    assert spec.base_params.damper_table.velocity[-1] > 0
    grid = _grid_sweep(spec, {"s_b": np.array([0.5, 1.0])})
    assert grid.base_params.damper_table == spec.base_params.damper_table
