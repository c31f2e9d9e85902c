"""The worst case over the rotor speed (``analyses.worst_case``, ``reduce: Omega``): against dense
brute-force scans (numpy's eigenvalues; harmonic balance at every speed of a fine grid), a narrow
unstable band the grid maximum misses, vmap against a loop, and a reduced sweep end to end
against the same sweep on the full grid."""

import h5py
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gr_jax.analyses.harmonic_balance import limit_cycles
from gr_jax.analyses.linear import growth_rate
from gr_jax.analyses.worst_case import worst_growth_rate, worst_limit_cycle
from gr_jax.cli import main
from gr_jax.config_checks import ConfigError
from gr_jax.models.multiblade import coupled_state_matrix, reactionless_eigenvalues
from gr_jax.batching import batch_rotor
from gr_jax.parameters import tang_dowell_1986
from gr_jax.storage.hdf5 import describe
from gr_jax.sweep.kernel import REGIME_SEVERITY
from gr_jax.sweep.spec import parse_spec

SPEEDS = np.linspace(0.3, 4.0, 12)  # Hz; 0.34 Hz apart, far wider than a band near enough damping


def dense_worst(params, lo=0.3, hi=4.0, num=20001, zoom=2001):
    """Largest growth rate [Hz] and its speed by numpy's eigenvalues at ``num`` speeds, then again
    at ``zoom`` speeds across the two intervals around the best (the brute-force reference)."""
    matrix = jax.jit(jax.vmap(coupled_state_matrix, in_axes=(None, 0)))
    blade = jax.jit(jax.vmap(reactionless_eigenvalues, in_axes=(None, 0)))

    def g(speeds):
        coupled = np.linalg.eigvals(np.asarray(matrix(params, jnp.asarray(speeds)))).real.max(axis=-1)
        return np.maximum(coupled, np.asarray(blade(params, jnp.asarray(speeds))).real.max(axis=-1))

    speeds = np.linspace(lo, hi, num)
    values = g(speeds)
    k = int(np.argmax(values))
    fine = np.linspace(speeds[max(k - 1, 0)], speeds[min(k + 1, num - 1)], zoom)
    fine_values = g(fine)
    j = int(np.argmax(fine_values))
    return max(fine_values[j], values[k]), fine[j]


ROTORS = {
    "roll": tang_dowell_1986(blade_damper="viscous", n_b=0.02, n_x=0.03),
    "roll_pitch": tang_dowell_1986(blade_damper="viscous", fuselage="roll_pitch", n_b=0.02, n_x=0.03, n_z=0.02),
    "lag_spring": tang_dowell_1986(blade_damper="viscous", n_b=0.01, n_x=0.05, omega_lag=0.4),
}


@pytest.mark.parametrize("name", list(ROTORS))
def test_worst_growth_rate_matches_a_dense_scan(name):
    params = ROTORS[name]
    worst = worst_growth_rate(params, SPEEDS)
    reference, where = dense_worst(params)
    # The golden-section bracket ends 1e-6 x Omega (< 4e-6 Hz) wide; at a smooth maximum the
    # growth rate is then exact to ~g'' (4e-6)^2 ~ 1e-11 Hz, at a kink (two modes' real parts
    # crossing) to |g'| x 4e-6 with |g'| < 1 (the preset's slopes are ~0.3). The reference's
    # second scan is 2 x 1.85e-4 / 2000 = 1.9e-7 Hz apart: at most g'' (1e-7)^2 below the peak at
    # a smooth maximum, |g'| 1e-7 at a kink. 5e-6 Hz covers both.
    assert abs(float(worst.growth_rate) - reference) < 5e-6
    assert float(worst.growth_rate) >= reference - 5e-6
    assert abs(float(worst.Omega) - where) < 1e-3
    assert float(worst.growth_rate) >= float(worst.scan_growth_rate)


def _critical_damping(n_x, lo=0.05, hi=0.5, steps=40):
    """The blade damping n_b at which the worst growth rate over 0.3 - 4 Hz crosses zero (bisection;
    the worst growth rate falls with n_b over [0.05, 0.5] at n_x = 0.2)."""
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        g = worst_growth_rate(tang_dowell_1986(blade_damper="viscous", n_b=mid, n_x=n_x), SPEEDS).growth_rate
        lo, hi = (mid, hi) if g > 0 else (lo, mid)
    return lo


def test_a_narrow_band_that_the_grid_maximum_misses():
    n_x = 0.2  # the preset needs n_b ~ 0.25 then; with less fuselage damping no n_b up to 1 suffices
    n_b = _critical_damping(n_x) * (1 - 1e-3)  # damping just below what suffices
    params = tang_dowell_1986(blade_damper="viscous", n_b=n_b, n_x=n_x)
    grid_max = float(np.max(np.asarray(growth_rate(params, jnp.asarray(SPEEDS)))))
    worst = worst_growth_rate(params, SPEEDS)
    reference, where = dense_worst(params, 0.3, 4.0, 40001)
    assert grid_max < 0 < reference              # the grid maximum says stable, the rotor is not
    assert float(worst.growth_rate) > 0
    assert abs(float(worst.growth_rate) - reference) < 5e-6  # tolerance as above
    assert abs(float(worst.Omega) - where) < 1e-3
    # The band is narrower than the grid's spacing: unstable at the worst speed, stable 0.05 Hz on.
    assert float(growth_rate(params, float(worst.Omega) + 0.05)) < 0
    assert float(growth_rate(params, float(worst.Omega) - 0.05)) < 0


def test_a_batch_equals_a_loop():
    base = tang_dowell_1986(blade_damper="viscous")
    n_b = np.array([0.005, 0.02, 0.06, 0.2])
    n_x = np.array([0.01, 0.04, 0.1, 0.2])
    batch = worst_growth_rate(batch_rotor(base, n_b=jnp.asarray(n_b), n_x=jnp.asarray(n_x)), SPEEDS)
    for i in range(n_b.size):
        one = worst_growth_rate(base.replace(n_b=float(n_b[i]), n_x=float(n_x[i])), SPEEDS)
        # The same arithmetic per rotor; a batched eigenvalue call may round the last bits differently.
        np.testing.assert_allclose(float(batch.growth_rate[i]), float(one.growth_rate), rtol=0, atol=1e-12)
        np.testing.assert_allclose(float(batch.Omega[i]), float(one.Omega), rtol=1e-9)


HYDRAULIC = tang_dowell_1986(blade_damper="hydraulic", m_hx=0.5, sigma=0.4)


def test_largest_limit_cycle_matches_a_dense_harmonic_balance_scan():
    speeds = np.linspace(1.0, 2.8, 10)
    worst = worst_limit_cycle(HYDRAULIC, speeds)
    dense = np.linspace(1.0, 2.8, 1801)  # 1e-3 Hz apart
    cycles = limit_cycles(HYDRAULIC, jnp.asarray(dense))
    for name, Omega in (("theta_x0", worst.theta_x0_Omega), ("xi0", worst.xi0_Omega)):
        per_speed = np.asarray(getattr(cycles, name))
        per_speed = np.where(np.isnan(per_speed), -np.inf, per_speed).max(axis=-1)
        k = int(np.argmax(per_speed))
        # A smooth maximum: the dense scan (5e-4 Hz from it at most) is below it by ~a'' (5e-4)^2 / 2,
        # a'' ~ 10 rad/Hz^2 here, so ~1e-6 rad; the refined value (bracket 1e-4 x Omega) is exact to 1e-8.
        assert float(getattr(worst, name)) >= per_speed[k] - 1e-9
        assert float(getattr(worst, name)) - per_speed[k] < 1e-5
        assert abs(float(Omega) - dense[k]) < 2e-3
    scan = limit_cycles(HYDRAULIC, jnp.asarray(speeds))
    assert int(worst.n_cycle_speeds) == int(np.sum(np.asarray(scan.n_branches) > 0))


REDUCED = """
model: {preset: tang_dowell_1986, blade_damper: hydraulic}
grid:
  Omega: {start: 1.0, stop: 2.8, num: 8}
  sigma: [0.4, 1.0]
  m_hx: [0.3, 0.5]
REDUCE
analyses: {linear: {}, hb: {}}
output: OUT
plots: PLOTS
"""


@pytest.fixture(scope="module")
def reduced_and_full(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("reduced")
    paths = {}
    for name, reduce in (("reduced", "reduce: Omega"), ("full", "")):
        out, config = tmp / f"{name}.h5", tmp / f"{name}.yaml"
        config.write_text(REDUCED.replace("OUT", str(out)).replace("REDUCE", reduce)
                          .replace("PLOTS", "[map]" if reduce else "[]"))
        plots = ["--plots", str(tmp / "plots")] if name == "reduced" else ["--no-plots"]
        assert main(["run", str(config), "--quiet"] + plots) == 0
        paths[name] = out
    return paths, tmp


def test_a_reduced_sweep_holds_the_worst_case_of_the_full_grid(reduced_and_full):
    paths, tmp = reduced_and_full
    with h5py.File(paths["reduced"]) as r, h5py.File(paths["full"]) as f:
        assert r.attrs["reduced_axis"] == "Omega" and r.attrs["reduced_units"] == "Hz"
        assert list(r["axes"].attrs["grid_axes"]) == ["sigma", "m_hx"]
        assert r["linear/worst_Omega"].attrs["units"] == "Hz"
        full_g = np.asarray(f["linear/growth_rate"])  # (Omega, sigma, m_hx)
        worst = np.asarray(r["linear/growth_rate"])
        # The scan's maximum is the full grid's maximum (the same eigenvalues), the worst case at least that.
        np.testing.assert_allclose(np.asarray(r["linear/scan_growth_rate"]), full_g.max(axis=0), atol=1e-12)
        assert np.all(worst >= full_g.max(axis=0) - 1e-12)
        assert np.array_equal(np.asarray(r["linear/stable"]), (worst < 0).astype(np.uint8))
        w = np.asarray(r["linear/worst_Omega"])
        assert np.all((w >= 1.0) & (w <= 2.8))
        full_amp = np.asarray(f["hb/theta_x0"])  # (Omega, sigma, m_hx, branch)
        full_max = np.where(np.isnan(full_amp), -np.inf, full_amp).max(axis=(0, -1))
        amp = np.asarray(r["hb/theta_x0"])
        assert np.all(np.where(np.isfinite(full_max), amp >= full_max - 1e-12, True))
        has = np.asarray(f["hb/n_branches"]) > 0
        assert np.array_equal(np.asarray(r["hb/n_cycle_speeds"]), has.sum(axis=0))
        speeds = np.asarray(f["axes/Omega"])[:, None, None]
        lowest = np.where(has, speeds, np.inf).min(axis=0)
        np.testing.assert_array_equal(np.asarray(r["hb/cycle_Omega_min"]), np.where(np.isfinite(lowest), lowest, np.nan))
        np.testing.assert_allclose(np.asarray(r["hb/lag_deg"]),
                                   np.degrees(np.asarray(r["hb/xi0"]) / float(r.attrs["param_kappa"])), rtol=1e-12)
        # The worst regime is at least as severe as every regime on the full grid.
        rank = {code: i for i, code in enumerate(REGIME_SEVERITY)}
        full_rank = np.vectorize(rank.get)(np.asarray(f["map/regime"])).max(axis=0)
        assert np.all(np.vectorize(rank.get)(np.asarray(r["map/regime"])) >= full_rank)
    assert (tmp / "plots" / "reduced_map.png").stat().st_size > 10_000
    assert "reduced over Omega: each point is the worst case over 1.0 to 2.8 Hz" in describe(paths["reduced"])


BAD = """
model: {preset: tang_dowell_1986, blade_damper: viscous}
grid: {Omega: {start: 0.3, stop: 4.0, num: 5}, n_b: [0.01, 0.02]}
analyses: ANALYSES
reduce: REDUCE
output: x.h5
plots: PLOTS
"""


@pytest.mark.parametrize("reduce, analyses, plots, path", [
    ("n_x", "{linear: {}}", "[]", "reduce"),            # not a grid axis
    ("n_b", "{linear: {}}", "[]", "reduce"),            # a grid axis, but not the rotor speed
    ("Omega", "{linear: {}, ode: {}}", "[]", "analyses.ode"),
    ("Omega", "{linear: {modes: true}}", "[]", "analyses.linear.modes"),
    ("Omega", "{linear: {}}", "[coleman]", "plots[0]"),
])
def test_bad_reductions_are_refused_naming_the_key(reduce, analyses, plots, path):
    text = BAD.replace("ANALYSES", analyses).replace("REDUCE", reduce).replace("PLOTS", plots)
    with pytest.raises(ConfigError) as err:
        parse_spec(text)
    assert err.value.path == path


PHYSICAL = """
model:
  physical: {N: 4, blade_mass_moment: 289.1, blade_inertia: 1084.7, blade_mass: 94.9, hinge_offset: 0.3048,
             lag_damper: 4067.5, hub_mass_x: 8026.6, hub_stiffness_x: 1240481.8, hub_damping_x: 51078.7,
             hub_mass_y: 3283.6, hub_stiffness_y: 1240481.8, hub_damping_y: 25539.3}
grid: {Omega: {start: 0.8, stop: 7.2, num: 30}, lag_damper: [0.0, 4067.5]}
reduce: Omega
analyses: {linear: {}}
output: OUT
"""


def test_a_reduced_sweep_in_physical_units(tmp_path):
    out, config = tmp_path / "physical.h5", tmp_path / "physical.yaml"
    config.write_text(PHYSICAL.replace("OUT", str(out)))
    assert main(["run", str(config), "--quiet", "--no-plots"]) == 0
    with h5py.File(out) as f:
        g = np.asarray(f["linear/growth_rate"])
        assert f["physical/linear/growth_rate"].attrs["units"] == "1/s"
        np.testing.assert_allclose(np.asarray(f["physical/linear/growth_rate"]), 2 * np.pi * g, rtol=1e-15)
        np.testing.assert_allclose(np.asarray(f["physical/linear/worst_Omega"]),
                                   2 * np.pi * np.asarray(f["linear/worst_Omega"]), rtol=1e-15)
        # Hammond's rotor: unstable without its lag dampers, stable at every speed with them.
        assert g[0] > 0 > g[1]
        assert list(np.asarray(f["map/regime"])) == [2, 0]
