"""Aircraft data in SI units (gr_jax.physical, docs/model.md section 11): the mapping by hand, the
published Hammond case's eigenvalues from an independent 12 x 12 system, round trips, every
inconsistency named by its key, and physical input through the sweep machinery, the CLI and a
sizing file."""

from __future__ import annotations

import contextlib
import io
import math

import h5py
import jax
import numpy as np
import pytest
import yaml
from scipy.optimize import linear_sum_assignment

import gr_jax
from gr_jax import cli, from_physical, to_physical
from gr_jax.plots._common import axis_label
from gr_jax.plots.from_file import load_sweep_data
from gr_jax.analyses.linear import linear_stability
from gr_jax.analyses.time_integration import IntegrationOptions, simulate, simulate_history
from gr_jax.physical import PhysicalError, model_values
from gr_jax.sizing.config import parse_sizing
from gr_jax.sweep.spec import ConfigError, load_spec, parse_spec

TWO_PI = 2.0 * math.pi

#: C. E. Hammond, "An application of Floquet theory to prediction of mechanical instability",
#: J. American Helicopter Society, 1974, in SI units: a four-bladed rotor on a hub that translates.
HAMMOND = dict(N=4, blade_mass_moment=289.1, blade_inertia=1084.7, blade_mass=94.9, hinge_offset=0.3048,
               lag_damper=4067.5, hub_mass_x=8026.6, hub_damping_x=51078.7, hub_stiffness_x=1240481.8,
               hub_mass_y=3283.6, hub_damping_y=25539.3, hub_stiffness_y=1240481.8)


def hammond_eigenvalues(Omega, *, N, blade_mass_moment, blade_inertia, blade_mass, hinge_offset, lag_damper,
                        hub_mass_x, hub_damping_x, hub_stiffness_x, hub_mass_y, hub_damping_y, hub_stiffness_y,
                        lag_spring=0.0):
    """Eigenvalues [rad/s] of Hammond's second-order model in multiblade coordinates, built here
    in numpy from the physical data (not from gr_jax's multiblade code); Omega in rad/s.

    q = (xi_0, xi_c, xi_s, xi_d, x, y) for N = 4: the collective and differential lag do not touch
    the hub; the cyclic rows are N/2 [I_b (xi_c'' + 2 Omega xi_s' - Omega^2 xi_c) + C (xi_c' +
    Omega xi_s) + K xi_c] + N/2 S_b y'' = 0 and N/2 [I_b (xi_s'' - 2 Omega xi_c' - Omega^2 xi_s) +
    C (xi_s' - Omega xi_c) + K xi_s] - N/2 S_b x'' = 0 with K = e S_b Omega^2 + K_lag (the sign of
    the lag coupling is that of a lag positive against the rotation), and the hub rows
    (M + N m_b) x'' + C_x x' + K_x x - N/2 S_b xi_s'' = 0, (M_y + N m_b) y'' + ... + N/2 S_b xi_c'' = 0.
    """
    assert N == 4
    S, I, C = blade_mass_moment, blade_inertia, lag_damper
    K = hinge_offset * S * Omega**2 + lag_spring
    h = N / 2
    M, D, G = np.zeros((6, 6)), np.zeros((6, 6)), np.zeros((6, 6))
    for k in (0, 3):  # collective, differential: N (I xi'' + C xi' + K xi) = 0
        M[k, k], D[k, k], G[k, k] = N * I, N * C, N * K
    M[1, 1], M[1, 5], D[1, 1], D[1, 2], G[1, 1], G[1, 2] = h * I, h * S, h * C, h * 2 * I * Omega, h * (K - I * Omega**2), h * C * Omega
    M[2, 2], M[2, 4], D[2, 2], D[2, 1], G[2, 2], G[2, 1] = h * I, -h * S, h * C, -h * 2 * I * Omega, h * (K - I * Omega**2), -h * C * Omega
    M[4, 4], M[4, 2], D[4, 4], G[4, 4] = hub_mass_x + N * blade_mass, -h * S, hub_damping_x, hub_stiffness_x
    M[5, 5], M[5, 1], D[5, 5], G[5, 5] = hub_mass_y + N * blade_mass, h * S, hub_damping_y, hub_stiffness_y
    A = np.block([[np.zeros((6, 6)), np.eye(6)], [-np.linalg.solve(M, G), -np.linalg.solve(M, D)]])
    return np.linalg.eigvals(A)


def _matched_difference(a, b) -> float:
    rows, cols = linear_sum_assignment(np.abs(a[:, None] - b[None, :]))
    return float(np.max(np.abs(a[rows] - b[cols])))


# --------------------------------------------------------------------------------------------
# The mapping


def test_mapping_by_hand_rotation_form_with_pitch():
    """Every line of docs/model.md section 11 against numbers worked out here."""
    S, I, m_b, e, H, N = 50.0, 400.0, 20.0, 0.5, 1.5, 3
    Jx, Jz = 9000.0, 15000.0
    phys = dict(N=N, blade_mass_moment=S, blade_inertia=I, blade_mass=m_b, hinge_offset=e, lag_spring=2.0e4,
                lag_damper=800.0, lag_damper_hydraulic=300.0, lag_damper_friction=40.0,
                hub_height=H, roll_inertia=Jx, roll_stiffness=4.0e6, roll_damping=3.0e4, roll_hydraulic=1.0e4,
                roll_friction=500.0, pitch_inertia=Jz, pitch_stiffness=9.0e6, pitch_damping=2.0e4)
    p = from_physical(phys)
    assert (p.N, p.blade_damper, p.fuselage) == (3, "hydraulic_dry", "roll_pitch")
    J_x, J_z = Jx + 3 * 20.0 * 2.25, Jz + 3 * 20.0 * 2.25   # 9135, 15135 kg m^2
    J_0 = 0.5 * (J_x + J_z)                                  # 12135
    kappa = 3 * 50.0 * 1.5 / (2 * J_0)
    expected = dict(
        nu0=math.sqrt(0.5 * 50.0 / 400.0), omega_lag=math.sqrt(2.0e4 / 400.0) / TWO_PI, n_b=800.0 / 800.0 / TWO_PI,
        kappa=kappa, eps1=3 * 2500.0 * 2.25 / (2 * J_0 * 400.0), eps2=J_0 / J_x, eps3=J_0 / J_z,
        P_x=math.sqrt(4.0e6 / J_x) / TWO_PI, n_x=3.0e4 / (2 * J_x) / TWO_PI, m_hx=1.0e4 / J_x,
        m_dx=500.0 / J_x / TWO_PI**2, P_z=math.sqrt(9.0e6 / J_z) / TWO_PI, n_z=2.0e4 / (2 * J_z) / TWO_PI,
        m_hz=0.0, m_dz=0.0, sigma=300.0 / 400.0 / kappa, m_db=kappa * 40.0 / 400.0 / TWO_PI**2, m0=0.0, d=0.0)
    for name, value in expected.items():
        np.testing.assert_allclose(np.asarray(getattr(p, name)), value, rtol=1e-14, atol=0, err_msg=name)


def test_mapping_of_the_combined_damper_keeps_its_knee():
    """knee rate sqrt(knee / hydraulic) [rad/s] = sqrt(m0 / sigma) / kappa in the model's time (x 2 pi)."""
    phys = dict(N=3, blade_mass_moment=50.0, blade_inertia=400.0, blade_mass=0.0, hinge_offset=0.5,
                lag_damper_hydraulic=300.0, lag_damper_knee=1200.0, lag_damper_slope=900.0,
                hub_height=1.5, roll_inertia=9000.0, roll_stiffness=4.0e6)
    p = from_physical(phys)
    assert p.blade_damper == "combined"
    knee_rate = math.sqrt(1200.0 / 300.0)
    np.testing.assert_allclose(np.sqrt(p.m0 / p.sigma) * TWO_PI / p.kappa, knee_rate, rtol=1e-14)
    np.testing.assert_allclose(p.d, 900.0 / 400.0 / TWO_PI, rtol=1e-14)


@pytest.mark.parametrize("Omega", [5.0, 15.0, 21.0, 25.0, 30.0, 40.0])
@pytest.mark.parametrize("lag_spring", [0.0, 2.7e5])  # N m/rad: the soft-in-plane example's spring
def test_hammond_eigenvalues_from_an_independent_system(Omega, lag_spring):
    """gr_jax's multiblade eigenvalues of from_physical(Hammond) [Hz] x 2 pi = the eigenvalues of
    the 12 x 12 first-order form of Hammond's second-order model [rad/s], every mode, to rounding;
    with and without a lag spring (the stiffness e S_b Omega^2 + K_lag of the independent system)."""
    data = dict(HAMMOND, lag_spring=lag_spring)
    ours = np.asarray(linear_stability(from_physical(data), Omega / TWO_PI).eigenvalues) * TWO_PI
    theirs = hammond_eigenvalues(Omega, **data)
    assert ours.shape == theirs.shape == (12,)
    assert _matched_difference(ours, theirs) <= 1e-12 * np.max(np.abs(theirs))


def test_undamped_hammond_rotor_is_unstable_where_the_independent_system_is():
    undamped = dict(HAMMOND, lag_damper=0.0, hub_damping_x=0.0, hub_damping_y=0.0)
    p = from_physical(undamped)
    for Omega in (15.0, 25.0, 30.0):  # rad/s; the coalescences of the regressing lag with the hub modes
        theirs = hammond_eigenvalues(Omega, **undamped)
        growth = float(linear_stability(p, Omega / TWO_PI).growth_rate) * TWO_PI
        assert theirs.real.max() > 0.5
        np.testing.assert_allclose(growth, theirs.real.max(), rtol=1e-12)


ROUND_TRIPS = {
    "translation_roll": dict(HAMMOND_X := {k: v for k, v in HAMMOND.items() if not k.endswith("_y")},
                             hub_hydraulic_x=300.0, hub_friction_x=800.0, lag_damper_hydraulic=[900.0, 950.0, 900.0, 870.0]),
    "translation_roll_pitch": dict(HAMMOND, lag_spring=3.0e4, lag_damper_friction=[150.0, 150.0, 120.0, 150.0]),
    "rotation_roll": dict(N=3, blade_mass_moment=50.0, blade_inertia=400.0, blade_mass=20.0, hinge_offset=0.5,
                          lag_damper=800.0, lag_damper_hydraulic=300.0, lag_damper_knee=1200.0, lag_damper_slope=900.0,
                          hub_height=1.5, roll_inertia=9000.0, roll_stiffness=4.0e6, roll_damping=3.0e4),
    "rotation_roll_pitch": dict(N=5, blade_mass_moment=120.0, blade_inertia=900.0, blade_mass=35.0, hinge_offset=0.25,
                                lag_spring=1.0e4, lag_damper=2.0e3, hub_height=2.1, roll_inertia=2.0e4,
                                roll_stiffness=7.0e6, roll_damping=4.0e4, roll_hydraulic=2.0e4, roll_friction=900.0,
                                pitch_inertia=6.0e4, pitch_stiffness=2.0e7, pitch_damping=1.0e4,
                                pitch_hydraulic=5.0e3, pitch_friction=1.5e3),
}


@pytest.mark.parametrize("case", list(ROUND_TRIPS))
def test_round_trip_physical_model_physical(case):
    phys = ROUND_TRIPS[case]
    p = from_physical(phys)
    back = to_physical(p, blade_inertia=phys["blade_inertia"], blade_mass=phys["blade_mass"],
                       hub_height=phys.get("hub_height"))
    full = {k: v for k, v in back.items() if k in phys or v != 0.0}
    assert set(full) == set(phys), set(full) ^ set(phys)
    for key, value in phys.items():
        np.testing.assert_allclose(np.asarray(back[key], dtype=float), np.asarray(value, dtype=float),
                                   rtol=1e-13, atol=1e-9, err_msg=key)
    again = from_physical(back)
    for name in gr_jax.parameters.PARAMETER_NAMES:
        np.testing.assert_allclose(np.asarray(getattr(again, name)), np.asarray(getattr(p, name)), rtol=1e-13,
                                   atol=1e-15, err_msg=name)


def test_model_values_vmap_equals_loop():
    """The arithmetic is plain jnp: vmapped over a batch of blade inertias and hub heights it gives
    what one call per rotor gives."""
    base = ROUND_TRIPS["rotation_roll_pitch"]
    full = from_physical(base)
    values = to_physical(full, blade_inertia=base["blade_inertia"], blade_mass=base["blade_mass"], hub_height=base["hub_height"])
    values = {k: v for k, v in values.items() if k != "N"}
    values.update(lag_damper_hydraulic=0.0, lag_damper_friction=0.0, lag_damper_knee=0.0, lag_damper_slope=0.0)
    inertias, heights = np.array([700.0, 900.0, 1300.0]), np.array([1.8, 2.1, 2.6])

    def one(I, H):
        return model_values({**values, "blade_inertia": I, "hub_height": H}, N=5, form="rotation", pitch=True)

    batched = jax.vmap(one)(inertias, heights)
    for k, (I, H) in enumerate(zip(inertias, heights)):
        single = one(I, H)
        for name, value in single.items():
            np.testing.assert_allclose(np.asarray(batched[name])[k], np.asarray(value), rtol=1e-15, atol=0, err_msg=name)


# --------------------------------------------------------------------------------------------
# Inconsistent input: the key and the value named


BLADE = dict(N=3, blade_mass_moment=50.0, blade_inertia=400.0, blade_mass=20.0, hinge_offset=0.5)
ROLL = dict(hub_height=1.5, roll_inertia=9000.0, roll_stiffness=4.0e6)


def _rotor(**changes):
    return {**BLADE, **ROLL, **changes}


BAD = [
    (_rotor(roll_inertai=1.0), "roll_inertai", "did you mean 'roll_inertia'"),
    (_rotor(blade_inertia=-400.0), "blade_inertia", "-400.0"),
    (_rotor(blade_inertia=0.0), "blade_inertia", "must be > 0"),
    (_rotor(blade_mass=-1.0), "blade_mass", "-1.0"),
    (_rotor(roll_stiffness=0.0), "roll_stiffness", "must be > 0"),
    (_rotor(lag_damper=-5.0), "lag_damper", "-5.0"),
    (_rotor(roll_damping=-1.0), "roll_damping", "-1.0"),
    (_rotor(lag_damper_hydraulic=[1.0, -2.0, 1.0]), "lag_damper_hydraulic[1]", "-2.0"),
    (_rotor(blade_inertia=100.0), "blade_inertia", "Cauchy-Schwarz"),   # S^2 / m_b = 125
    (_rotor(blade_mass=0.0, roll_inertia=1.0), "roll_inertia", "singular"),
    (_rotor(hub_mass_x=1000.0), "hub_mass_x", "cannot be mixed"),
    (_rotor(hub_mass_y=1000.0, hub_stiffness_y=1.0e6), "hub_mass_y", "cannot be mixed"),
    (dict(BLADE, hub_height=1.5), "roll_inertia", "missing"),
    (dict(BLADE), "roll_inertia", "missing"),
    (_rotor(pitch_inertia=1.0e4), "pitch_stiffness", "missing"),
    (dict(BLADE, hub_mass_y=1000.0, hub_stiffness_y=1.0e6), "hub_mass_x", "missing"),
    (_rotor(blade_inertia=[400.0, -1.0, 400.0]), "blade_inertia[1]", "-1.0"),
    (_rotor(lag_damper=[5.0, 6.0, -5.0]), "lag_damper[2]", "-5.0"),
    (_rotor(blade_inertia=[400.0, 100.0, 400.0]), "blade_inertia[1]", "Cauchy-Schwarz"),   # S^2 / m_b = 125
    (_rotor(blade_mass=[20.0, 20.0, 10.0], blade_inertia=200.0), "blade_inertia[2]", "= 250.0 kg m^2 of blade 2"),
    (_rotor(blade_mass=[20.0, 20.0]), "blade_mass", "N=3 entries"),
    (_rotor(lag_damper_hydraulic=[1.0, 2.0]), "lag_damper_hydraulic", "N=3 entries"),
    (_rotor(roll_damping=[1.0, 2.0, 3.0]), "roll_damping", "one number"),
    (_rotor(lag_damper_knee=10.0), "lag_damper_hydraulic", "missing"),
    (_rotor(lag_damper_knee=10.0, lag_damper_hydraulic=0.0), "lag_damper_hydraulic", "> 0"),
    (_rotor(N=0), "N", "positive integer"),
    (_rotor(hinge_offset=float("nan")), "hinge_offset", "finite"),
]


@pytest.mark.parametrize("phys,key,word", BAD, ids=[f"{b[1]}:{b[2][:16]}" for b in BAD])
def test_inconsistent_input_names_the_key_and_value(phys, key, word):
    with pytest.raises(PhysicalError) as err:
        from_physical(phys)
    assert err.value.key == key, str(err.value)
    assert str(err.value).startswith(f"{key}: ") and word in str(err.value), str(err.value)


def test_explicit_damper_law_is_checked_against_the_keys():
    phys = _rotor(lag_damper_friction=10.0)
    assert from_physical(phys).blade_damper == "dry_friction"
    assert from_physical(phys, blade_damper="hydraulic_dry").blade_damper == "hydraulic_dry"
    with pytest.raises(PhysicalError, match=r"^lag_damper_friction: blade_damper 'hydraulic' does not use"):
        from_physical(phys, blade_damper="hydraulic")
    assert from_physical(_rotor()).blade_damper == "viscous"
    assert from_physical(_rotor(lag_damper_hydraulic=[1.0, 2.0, 3.0])).sigma.shape == (3,)


def test_singular_mass_matrix_message_names_the_physical_keys():
    with pytest.raises(PhysicalError) as err:
        from_physical(_rotor(blade_mass=0.0, roll_inertia=1.0))
    for key in ("roll_inertia=1.0", "blade_mass_moment=50.0", "blade_inertia=400.0", "hub_height=1.5"):
        assert key in str(err.value)


# --------------------------------------------------------------------------------------------
# Through the sweep machinery, the CLI and a sizing file


PRESET_PHYSICAL = to_physical(gr_jax.tang_dowell_1986(), blade_inertia=1000.0, blade_mass=0.0, hub_height=2.0)
ANALYSES = {"linear": {}, "hb": {"max_branches": 2}, "ode": {"t_end": 12.0, "window": 4.0, "dt": 0.01, "method": "rk4"}}


@pytest.fixture(scope="module")
def preset_both_ways():
    """The preset as the paper's coefficients and as SI data (to_physical of the preset)."""
    grid = {"Omega": [1.4, 1.78]}
    physical = gr_jax.compute_sweep(gr_jax.sweep_spec({"physical": PRESET_PHYSICAL}, grid, ANALYSES))
    scaled = gr_jax.compute_sweep(gr_jax.sweep_spec(gr_jax.tang_dowell_1986(), grid, ANALYSES))
    return physical, scaled


def test_physical_input_gives_the_scaled_results(preset_both_ways):
    """The preset given in SI units is the preset to rounding (1e-16 in its coefficients): every
    dataset of linear, harmonic balance and a short RK4 integration agrees to 1e-9 (the integration
    runs 12 s of a growing whirl, which amplifies rounding by far less than 1e6)."""
    physical, scaled = preset_both_ways
    assert set(scaled.keys()) < set(physical.keys())
    for key in scaled.keys():
        np.testing.assert_allclose(np.asarray(physical[key], float), np.asarray(scaled[key], float), rtol=1e-9,
                                   atol=1e-12, err_msg=key)


def test_physical_outputs_in_si_units(preset_both_ways):
    physical, _ = preset_both_ways
    I, kappa = 1000.0, 3.0
    np.testing.assert_allclose(physical["physical/linear/growth_rate"], TWO_PI * physical["linear/growth_rate"], rtol=1e-15)
    np.testing.assert_allclose(physical["physical/hb/roll_amplitude"], np.degrees(physical["hb/theta_x0"]), rtol=1e-15)
    np.testing.assert_allclose(physical["physical/hb/lam_rad_s"], TWO_PI * physical["hb/lam"], rtol=1e-15)
    Omega = np.asarray(physical.axes["Omega"])[:, None]
    rate = physical["hb/xi0"] / kappa * TWO_PI * (Omega - physical["hb/lam"])
    np.testing.assert_allclose(physical["physical/hb/lag_rate_amplitude"], rate, rtol=1e-14)
    # The physical hydraulic law with its linear part: C v + C_h v^2 [N m].
    C, C_h = PRESET_PHYSICAL["lag_damper"], PRESET_PHYSICAL["lag_damper_hydraulic"]
    np.testing.assert_allclose(physical["physical/hb/damper_moment"], C * rate + C_h * rate**2, rtol=1e-13)
    ode_rate = physical["physical/ode/lag_rate_amplitude"]
    np.testing.assert_allclose(physical["physical/ode/damper_moment"], C * ode_rate + C_h * ode_rate**2, rtol=1e-13)
    assert physical.field_attrs["physical/ode/damper_moment"]["units"] == "N m"
    assert physical.field_attrs["physical/ode/roll_amplitude"]["units"] == "deg"


def test_lag_rate_amplitude_is_the_peak_of_the_sampled_lag_rate():
    """SimulationSummary.lag_rate_amplitude against central differences of the history's scaled
    lag over the same window (error (h w)^2 / 6 ~ 1e-4 at h = 4 ms, w = 2 pi 0.75 Hz)."""
    p = gr_jax.tang_dowell_1986()
    options = IntegrationOptions(t_end=20.0, window=6.0, dt=0.004, method="rk4", n_samples=1501)
    summary = simulate(p, 1.78, 0.3, options=options)
    times = np.linspace(14.0, 20.0, 1501)
    history = simulate_history(p, 1.78, times, 0.3, options=options)
    xi = np.asarray(history.xi)
    rate = (xi[2:] - xi[:-2]) / (2 * (times[1] - times[0]))
    np.testing.assert_allclose(summary.lag_rate_amplitude, np.abs(rate).max(axis=0), rtol=5e-4)


def _cli(argv):
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        code = cli.main(argv)
    return code, stdout.getvalue(), stderr.getvalue()


def _sweep_file(tmp_path, physical, **model):
    config = {"model": {"physical": physical, **model}, "grid": {"Omega": [2.0, 4.0]}, "analyses": {"linear": {}},
              "output": str(tmp_path / "out.h5")}
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump(config, sort_keys=False))
    return str(path)


def test_physical_sweep_file_runs_and_info_shows_the_mapping(tmp_path):
    path = _sweep_file(tmp_path, HAMMOND)
    code, _, stderr = _cli(["run", path])
    assert code == 0, stderr
    with h5py.File(tmp_path / "out.h5") as f:
        assert f.attrs["physical_lag_damper"] == "4067.5 N m s/rad"
        assert f.attrs["physical_form"] == "translation"
        assert f["physical/linear/growth_rate"].attrs["units"] == "1/s"
    code, stdout, _ = _cli(["info", str(tmp_path / "out.h5")])
    assert code == 0
    n_b = 4067.5 / (2 * 1084.7) / TWO_PI
    assert f"lag_damper         4067.5 N m s/rad -> n_b {n_b:.6g} Hz" in stdout
    assert "hub_stiffness_x    1240481.8 N/m -> P_x" in stdout


BAD_FILES = [
    (dict(HAMMOND, lag_dampr=1.0), {}, "model.physical.lag_dampr", "did you mean 'lag_damper'"),
    (dict(HAMMOND, blade_inertia=-1.0), {}, "model.physical.blade_inertia", "-1.0"),
    (HAMMOND, {"params": {"n_b": 0.1}}, "model.params", "model.physical"),
    (HAMMOND, {"preset": "tang_dowell_1986"}, "model.preset", "model.physical"),
    (HAMMOND, {"blade_damper": "hydraulic", "N": 3}, "model.N", "model.physical.N"),
    (HAMMOND, {"fuselage": "roll"}, "model.fuselage", "roll_pitch"),
    (dict(HAMMOND, lag_damper_friction=10.0), {"blade_damper": "hydraulic"}, "model.physical.lag_damper_friction",
     "does not use"),
]


@pytest.mark.parametrize("physical,model,where,word", BAD_FILES, ids=[b[2] for b in BAD_FILES])
def test_bad_physical_sweep_file_exits_2_and_writes_nothing(tmp_path, physical, model, where, word):
    path = _sweep_file(tmp_path, physical, **model)
    with pytest.raises(ConfigError) as err:
        parse_spec(open(path).read())
    assert err.value.path == where and word in str(err.value), str(err.value)
    code, _, stderr = _cli(["validate", path])
    assert code == 2 and where in stderr
    code, _, stderr = _cli(["run", path])
    assert code == 2 and not (tmp_path / "out.h5").exists()


def test_physical_data_are_hashed_and_kept():
    text = yaml.safe_dump({"model": {"physical": HAMMOND}, "grid": {"Omega": [2.0]}, "analyses": {"linear": {}},
                           "output": "x.h5"})
    spec = parse_spec(text)
    assert spec.physical == HAMMOND and spec.preset == ""
    other = parse_spec(text.replace("4067.5", "4000.0"))
    assert spec.content_hash() != other.content_hash()
    assert parse_spec(spec.text).content_hash() == spec.content_hash()


def test_sizing_file_with_a_physical_model_runs_its_linear_objective(tmp_path):
    problem = {
        "model": {"physical": {k: v for k, v in HAMMOND.items() if not k.endswith("_y")} | {"lag_damper": 1000.0}},
        "design": {"n_b": {"init": 0.05, "lower": 0.001, "upper": 1.0}},
        "speeds": {"start": 1.0, "stop": 6.0, "num": 21},
        "objective": {"minimize": "size"},
        "constraints": {"peak_growth_rate": {"max": -0.01}},
        "check": {"time_integration": False},
        "plots": [],
        "output": str(tmp_path / "size.h5"),
    }
    path = tmp_path / "size.yaml"
    path.write_text(yaml.safe_dump(problem, sort_keys=False))
    spec = parse_sizing(path.read_text())
    assert spec.physical["lag_damper"] == 1000.0 and spec.base_params.N == 4
    np.testing.assert_allclose(spec.base_params.n_b, 1000.0 / (2 * 1084.7) / TWO_PI, rtol=1e-15)
    code, stdout, stderr = _cli(["size", str(path)])
    assert code == 0, stderr
    with h5py.File(tmp_path / "size.h5") as f:
        assert bool(f["sizing"].attrs["converged"])
    assert "peak_growth_rate" in stdout


def _grid_spec(axis, model=None):
    return yaml.safe_dump({"model": model or {"physical": HAMMOND}, "grid": {"Omega": [2.0, 4.0], **axis},
                           "analyses": {"linear": {}}, "output": "x.h5"}, sort_keys=False)


def test_grid_axis_on_a_physical_key_is_an_axis_on_its_model_parameter(tmp_path):
    """grid.lag_damper sweeps n_b = C / (4 pi I_b) [Hz]; grid.hub_stiffness_x sweeps P_x =
    sqrt(K_x / (M_x + N m_b)) / 2 pi; the results equal those of the model axis with those values."""
    spec = parse_spec(_grid_spec({"lag_damper": [1000.0, 3000.0], "hub_stiffness_x": {"start": 1e6, "stop": 2e6, "num": 3}}))
    assert spec.axis_names == ("Omega", "n_b", "P_x")
    n_b = np.array([1000.0, 3000.0]) / (2 * 1084.7) / TWO_PI
    P_x = np.sqrt(np.array([1e6, 1.5e6, 2e6]) / (8026.6 + 4 * 94.9)) / TWO_PI
    np.testing.assert_allclose(spec.axes[1].values, n_b, rtol=1e-15)
    np.testing.assert_allclose(spec.axes[2].values, P_x, rtol=1e-15)
    assert spec.axes[2].spacing == "list"  # a square-root map does not keep the linear spacing
    assert spec.physical_axes["n_b"] == ("lag_damper", [1000.0, 3000.0], "N m s/rad")
    model_axes = parse_spec(_grid_spec({"n_b": spec.axes[1].values.tolist(), "P_x": spec.axes[2].values.tolist()}))
    a, b = gr_jax.compute_sweep(spec), gr_jax.compute_sweep(model_axes)
    np.testing.assert_array_equal(a["linear/growth_rate"], b["linear/growth_rate"])
    path = tmp_path / "axes.yaml"
    path.write_text(_grid_spec({"lag_damper": [1000.0, 3000.0]}).replace("x.h5", str(tmp_path / "axes.h5")))
    assert _cli(["run", str(path), "--no-plots"])[0] == 0
    with h5py.File(tmp_path / "axes.h5") as f:
        assert f.attrs["physical_axis_n_b"] == "lag_damper"
        assert f.attrs["physical_axis_n_b_units"] == "N m s/rad"
        assert f.attrs["physical_axis_n_b_values"] == "[1000.0, 3000.0]"
    assert "grid.lag_damper [1000.0, 3000.0] N m s/rad -> the file's axis n_b" in _cli(["info", str(tmp_path / "axes.h5")])[1]
    # The plots draw the axis as it was given: the physical key's words, values and unit.
    data = load_sweep_data(str(tmp_path / "axes.h5"))
    np.testing.assert_array_equal(data.axes["n_b"], [1000.0, 3000.0])
    assert axis_label(data, "n_b") == "lag damper [N m s/rad]" and data.unit("n_b") == "N m s/rad"
    assert data.sel(n_b=2900.0).attrs["selected"] == {"n_b": 3000.0}
    # Plot options may name the axis by its physical key; a selected value is in its unit.
    plotted = parse_spec(_grid_spec({"lag_damper": [1000.0, 3000.0]})
                         + "plots: [{kind: growth_rate, select: {lag_damper: 3000.0}}, {kind: growth_rate, curves: lag_damper}]\n")
    assert plotted.plots == (("growth_rate", {"select": {"n_b": 3000.0}}), ("growth_rate", {"curves": "n_b"}))


BAD_AXES = [
    ({"blade_inertia": [1000.0]}, None, "several model parameters"),
    ({"lag_damper": [1.0], "n_b": [0.1]}, None, "give one"),
    ({"roll_stiffness": [1.0e6]}, None, "fuselage form"),
    ({"hub_stiffness_y": [0.0]}, None, "must be > 0"),
    ({"lag_damper_hydraulic": [1.0]}, None, "does not use"),
    ({"lag_damper": [1.0]}, {"preset": "tang_dowell_1986"}, "grid.n_b"),
]


@pytest.mark.parametrize("axis,model,word", BAD_AXES, ids=[f"{next(iter(b[0]))}:{b[2]}" for b in BAD_AXES])
def test_bad_physical_grid_axis_names_the_axis(axis, model, word):
    with pytest.raises(ConfigError) as err:
        parse_spec(_grid_spec(axis, model))
    assert err.value.path == f"grid.{next(iter(axis))}" and word in str(err.value), str(err.value)


def test_grid_axis_on_a_per_blade_damper_key_sets_every_blade_alike():
    physical = dict(HAMMOND, lag_damper_hydraulic=[1.0, 2.0, 3.0, 4.0], lag_damper_friction=5.0)
    spec = parse_spec(_grid_spec({"lag_damper_hydraulic": [100.0, 200.0]}, {"physical": physical}))
    kappa = float(spec.base_params.kappa[0])
    assert spec.base_params.blade_damper == "hydraulic_dry"
    np.testing.assert_allclose(spec.axes[1].values, np.array([100.0, 200.0]) / (1084.7 * kappa), rtol=1e-15)


@pytest.mark.parametrize("name, lag_damper, band", [
    ("hammond", 1000.0, (17.84, 42.74)),         # rad/s, as the README quotes them
    ("soft_inplane", 1000.0, (36.33, 42.64)),
])
def test_example_helicopters_band_edges_are_the_independent_systems(name, lag_damper, band):
    """The examples sweeps/hammond.yaml and sweeps/soft_inplane.yaml: the unstable band's edges at
    lag_damper = 1000 N m s/rad (the file's bisected map/boundary) are where the growth rate of
    Hammond's own 12 x 12 system changes sign (0.05 rad/s inside: unstable, outside: stable), and
    the band the README quotes; the nominal Hammond rotor (4067.5 N m s/rad) is stable everywhere."""
    import os

    spec = load_spec(os.path.join(os.path.dirname(__file__), "..", "sweeps", f"{name}.yaml"))
    result = gr_jax.compute_sweep(spec)
    physical = dict(spec.physical)
    key, values, _ = spec.physical_axes["n_b"]
    column = values.index(lag_damper)
    lower = float(result.fields["map/boundary/lower"][column, 0]) * TWO_PI
    upper = float(result.fields["map/boundary/upper"][column, 0]) * TWO_PI
    np.testing.assert_allclose((lower, upper), band, atol=0.01)
    data = dict(physical, **{key: lag_damper})
    for edge, inside in ((lower, +1), (upper, -1)):
        assert hammond_eigenvalues(edge + 0.05 * inside, **data).real.max() > 0
        assert hammond_eigenvalues(edge - 0.05 * inside, **data).real.max() < 0
    if name == "hammond":
        nominal = dict(HAMMOND)
        growth = [hammond_eigenvalues(W, **nominal).real.max() for W in np.linspace(5.0, 45.0, 81)]
        assert max(growth) < -0.3  # 1/s: least damped -0.33 at 26.2 rad/s


# --------------------------------------------------------------------------------------------
# Dissimilar blades: every blade key a list of N


#: Three blades about a rolling fuselage: blade 1 has a 10 % larger first mass moment and inertia
#: (a heavier blade), blade 2's linear lag damper has failed (0), the hydraulic coefficient and
#: the lag spring differ too. Near the preset's rotor (the preset's eps1, kappa at blade 0).
DISSIMILAR = dict(N=3, blade_mass_moment=[40.0, 44.0, 40.0], blade_inertia=[1000.0, 1100.0, 1000.0], blade_mass=0.0,
                  hinge_offset=4.4, lag_spring=[0.0, 0.0, 2.0e4], lag_damper=[385.0, 385.0, 0.0],
                  lag_damper_hydraulic=[6.0e3, 6.0e3, 3.0e3], hub_height=2.0, roll_inertia=40.0,
                  roll_stiffness=1675.0, roll_damping=15.8)


def test_dissimilar_blades_map_to_each_blades_model_values():
    """The per-blade model coefficients of docs/model.md section 11, by hand for each blade
    (J_x = roll_inertia + H^2 sum m_k = J_0; kappa_k = N S_k H / (2 J_0), eps1_k = N S_k^2 H^2 /
    (2 J_0 I_k), ...). Plain float arithmetic against jnp's: a few roundings, rtol 1e-14."""
    d = DISSIMILAR
    p = from_physical(d)
    N, H, J = 3, d["hub_height"], d["roll_inertia"]
    want = {name: [] for name in ("kappa", "eps1", "nu0", "omega_lag", "n_b", "sigma")}
    for k in range(N):
        S, I = d["blade_mass_moment"][k], d["blade_inertia"][k]
        kappa = N * S * H / (2 * J)
        want["kappa"].append(kappa)
        want["eps1"].append(N * S * S * H * H / (2 * J * I))
        want["nu0"].append(math.sqrt(d["hinge_offset"] * S / I))
        want["omega_lag"].append(math.sqrt(d["lag_spring"][k] / I) / TWO_PI)
        want["n_b"].append(d["lag_damper"][k] / (2 * I) / TWO_PI)
        want["sigma"].append(d["lag_damper_hydraulic"][k] / (I * kappa))
    for name, values in want.items():
        np.testing.assert_allclose(np.asarray(getattr(p, name)), values, rtol=1e-14, atol=0, err_msg=name)
    assert float(p.eps2) == 1.0 and p.blade_damper == "hydraulic" and not p.identical_blades
    np.testing.assert_allclose(float(p.P_x), math.sqrt(1675.0 / 40.0) / TWO_PI, rtol=1e-15)
    assert float(p.n_b[2]) == 0.0 and float(p.omega_lag[0]) == 0.0


def test_dissimilar_round_trip_and_the_blade_mass_per_blade():
    """to_physical with a list of blade inertias is the inverse, per blade (rtol 1e-13 as the
    identical-blade round trips: a handful of roundings each way); per-blade blade masses enter
    the fuselage inertia as their sum."""
    p = from_physical(DISSIMILAR)
    back = to_physical(p, blade_inertia=DISSIMILAR["blade_inertia"], blade_mass=0.0, hub_height=2.0)
    for key, value in DISSIMILAR.items():
        np.testing.assert_allclose(np.asarray(back[key], dtype=float), np.asarray(value, dtype=float),
                                   rtol=1e-13, atol=1e-9, err_msg=key)
    assert back["hinge_offset"] == pytest.approx(4.4, rel=1e-14)  # one number: equal on every blade
    massive = dict(DISSIMILAR, blade_mass=[3.0, 3.3, 3.0], roll_inertia=30.0)
    q = from_physical(massive)
    J_x = 30.0 + 2.0**2 * (3.0 + 3.3 + 3.0)
    np.testing.assert_allclose(np.asarray(q.kappa), [3 * S * 2.0 / (2 * J_x) for S in (40.0, 44.0, 40.0)],
                               rtol=1e-14)
    again = to_physical(q, blade_inertia=massive["blade_inertia"], blade_mass=massive["blade_mass"], hub_height=2.0)
    np.testing.assert_allclose(again["roll_inertia"], 30.0, rtol=1e-13)
    np.testing.assert_allclose(again["blade_mass"], massive["blade_mass"], rtol=0)
    assert gr_jax.physical.physical_scale(massive) == dict(blade_inertia=[1000.0, 1100.0, 1000.0],
                                                           blade_mass=[3.0, 3.3, 3.0], hub_height=2.0)


def test_equal_lists_give_the_rotor_of_scalars_bit_for_bit():
    lists = {k: ([v] * 4 if k in gr_jax.physical.PER_BLADE_KEYS else v) for k, v in HAMMOND.items()}
    a, b = from_physical(HAMMOND), from_physical(lists)
    for name in gr_jax.parameters.PARAMETER_NAMES:
        assert np.array_equal(np.asarray(getattr(a, name)), np.asarray(getattr(b, name))), name
    assert gr_jax.physical.physical_scale(lists) == gr_jax.physical.physical_scale(HAMMOND)


def _physical_floquet_growth(d, Omega_hz):
    """The largest Floquet growth rate [Hz] of the physical rotating-frame equations of
    docs/model.md section 11 for blades k = 0..N-1 with their own S_k, I_k, e_k, K_k, C_k (the
    lag xi_k in rad, no scaling), roll about the axis H below the hub, integrated over one
    period by scipy's DOP853 (rtol 1e-12): independent of gr_jax's equations and integrators.
        I_k xi_k'' + C_k xi_k' + (e_k S_k W^2 + K_k) xi_k = S_k H theta'' sin psi_k
        J_x theta'' + C_x theta' + K_x theta = H sum_k S_k [(xi_k'' - W^2 xi_k) sin psi_k + 2 W xi_k' cos psi_k]
    with psi_k = W t + 2 pi k / N, W = 2 pi Omega [rad/s]."""
    from scipy.integrate import solve_ivp

    N, H = d["N"], d["hub_height"]
    b = {k: np.broadcast_to(np.asarray(d[k], dtype=float), (N,))
         for k in ("blade_mass_moment", "blade_inertia", "blade_mass", "hinge_offset", "lag_spring", "lag_damper")}
    S, I, e, K, C = (b[k] for k in ("blade_mass_moment", "blade_inertia", "hinge_offset", "lag_spring", "lag_damper"))
    J_x = d["roll_inertia"] + H**2 * b["blade_mass"].sum()
    W = TWO_PI * Omega_hz
    n = N + 1

    def field(t, y):
        psi = W * t + TWO_PI * np.arange(N) / N
        s, c = np.sin(psi), np.cos(psi)
        M = np.zeros((n, n)); D = np.zeros((n, n)); Kq = np.zeros((n, n))
        M[:N, :N] = np.diag(I); M[:N, N] = -S * H * s
        D[:N, :N] = np.diag(C); Kq[:N, :N] = np.diag(e * S * W**2 + K)
        M[N, N] = J_x; M[N, :N] = -H * S * s
        D[N, N] = d["roll_damping"]; D[N, :N] = -2.0 * W * H * S * c
        Kq[N, N] = d["roll_stiffness"]; Kq[N, :N] = H * S * W**2 * s
        Y = y.reshape(2 * n, -1)
        acc = np.linalg.solve(M, -(D @ Y[n:] + Kq @ Y[:n]))
        return np.concatenate([Y[n:], acc]).reshape(-1)

    T = 1.0 / Omega_hz
    sol = solve_ivp(field, (0.0, T), np.eye(2 * n).reshape(-1), method="DOP853", rtol=1e-12, atol=1e-12)
    monodromy = sol.y[:, -1].reshape(2 * n, 2 * n)
    return float(np.max(np.log(np.abs(np.linalg.eigvals(monodromy))))) / (TWO_PI * T)


def test_dissimilar_physical_rotor_floquet_equals_the_physical_equations_and_integrates():
    """gr_jax's Floquet growth rate of from_physical(DISSIMILAR) (the scaled per-blade model)
    equals that of the physical equations integrated in SI units by scipy, to the stated RK4
    bound of floquet_stability (growth_rate_error_bound) plus the DOP853 tolerance. Then a time
    integration of the same (nonlinear, hydraulic) rotor runs to a finite end."""
    from gr_jax.analyses.floquet import floquet_stability, growth_rate_error_bound

    p = from_physical(DISSIMILAR)
    speeds = np.array([1.2, 1.78])  # Hz: below the band and inside it
    ours = np.asarray(floquet_stability(p, speeds).growth_rate)
    bound = np.asarray(growth_rate_error_bound(p, speeds))
    theirs = np.array([_physical_floquet_growth(DISSIMILAR, w) for w in speeds])
    assert np.all(np.abs(ours - theirs) <= bound + 1e-9), (ours, theirs, bound)
    assert theirs[1] > 0 > theirs[0]  # the test sees both signs
    summary = simulate(p, 1.78, 0.05, options=IntegrationOptions(t_end=6.0, window=2.0, dt=0.01, method="rk4"))
    # Integrated to t_end (settled, growing or decaying: results.INTEGRATION codes 0-2), finite.
    assert int(summary.status) in (0, 1, 2) and np.all(np.isfinite(np.asarray(summary.lag_amplitude_deg)))
    assert np.asarray(summary.lag_amplitude_deg).shape == (3,)


def test_physical_damper_moment_of_each_blade_reads_its_inertia():
    """The sweep's /physical damper moment of blade k at the physical lag rate v is the physical
    law C_k v + C_h,k v^2 of that blade (the kernel's I_k [2 n_b v~ + M~(v~)] / kappa_k, v~ = kappa_k v),
    to rounding."""
    from gr_jax.sweep.kernel import _damper_moment

    p = from_physical(DISSIMILAR)
    v = np.array([0.3, 0.2, 0.5])  # rad/s, one per blade
    moment = np.asarray(_damper_moment(p, DISSIMILAR["blade_inertia"], np.asarray(p.kappa) * v))
    law = np.asarray(DISSIMILAR["lag_damper"]) * v + np.asarray(DISSIMILAR["lag_damper_hydraulic"]) * v**2
    np.testing.assert_allclose(moment, law, rtol=1e-13)
    one = float(_damper_moment(p, DISSIMILAR["blade_inertia"], float(p.kappa[1]) * 0.2, blade=1))
    np.testing.assert_allclose(one, law[1], rtol=1e-13)


def test_dissimilar_mass_matrix_and_blade_errors_through_a_sweep_file():
    """Errors of dissimilar physical data name model.physical.<key>[blade] through parse_spec;
    the singular mass matrix of dissimilar blades is the exact condition of
    parameters.first_violation, worded in physical keys; a valid file's linear analysis is Floquet."""
    cases = [
        (dict(DISSIMILAR, blade_inertia=[1000.0, -1.0, 1000.0]), "model.physical.blade_inertia[1]", "-1.0"),
        (dict(DISSIMILAR, blade_mass=[0.0, 0.0, 2.0], blade_inertia=[1000.0, 1100.0, 700.0]),
         "model.physical.blade_inertia[2]", "Cauchy-Schwarz"),  # S^2 / m = 800
        (dict(DISSIMILAR, roll_inertia=1.0), "model.physical.roll_inertia", "peak over the azimuth"),
    ]
    for physical, where, word in cases:
        with pytest.raises(ConfigError) as err:
            parse_spec(_grid_spec({}, {"physical": physical}))
        assert err.value.path == where and word in str(err.value), str(err.value)
    spec = parse_spec(_grid_spec({}, {"physical": DISSIMILAR}))
    assert spec.linear_method == "floquet" and spec.dissimilar_blades
    # One lag_damper for every blade is a different n_b_k = C / (2 I_k) on each: no one n_b axis.
    with pytest.raises(ConfigError) as err:
        parse_spec(_grid_spec({"lag_damper": [100.0, 200.0]}, {"physical": DISSIMILAR}))
    assert err.value.path == "grid.lag_damper" and "moves n_b of each blade differently" in str(err.value)
    # The gear's stiffness moves the rotor's P_x alone: still an axis.
    spec = parse_spec(_grid_spec({"roll_stiffness": [1000.0, 4000.0]}, {"physical": DISSIMILAR}))
    np.testing.assert_allclose(spec.axes[1].values, np.sqrt(np.array([1000.0, 4000.0]) / 40.0) / TWO_PI, rtol=1e-15)


def test_dissimilar_mass_matrix_bound_is_the_exact_one():
    """At the blades' exact bound (sum eps1_k + |sum eps1_k exp(4 pi i k / 3)|) eps2 / 3 = 1 the data
    are refused; 0.1 % inside they are accepted, though the largest blade's eps1_k eps2 is
    then above 1 (the identical-blade bound would refuse them)."""
    S = np.array([40.0, 44.0, 40.0]); I = np.array([1000.0, 1100.0, 1000.0]); H = 2.0
    # eps1_k = 3 S_k^2 H^2 / (2 J I_k) = a_k / J; the peak share a / J with a below.
    a_k = 3 * S**2 * H**2 / (2 * I)
    a = (a_k.sum() + abs((a_k * np.exp(4j * np.pi * np.arange(3) / 3)).sum())) / 3
    with pytest.raises(PhysicalError, match="peak over the azimuth"):
        from_physical(dict(DISSIMILAR, roll_inertia=a * 0.999))
    p = from_physical(dict(DISSIMILAR, roll_inertia=a * 1.001))
    assert float(np.max(np.asarray(p.eps1) * float(p.eps2))) > 1.0
