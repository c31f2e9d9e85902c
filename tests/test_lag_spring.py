"""The lag spring omega_lag (docs/model.md sections 2-6): the blade's stiffness nu0^2 Omega^2
becomes nu0^2 Omega^2 + omega_lag^2 in every analysis.

Each analysis with a spring is checked against one that does not share its approximation:
multiblade eigenvalues against Floquet multipliers and against the closed form of the uncoupled
rotor, harmonic balance against time integration, the lag-displaced geometries against the
linear one, the harmonic-balance onset against the multiblade band edge, the Coleman critical
speed against its defining equation, sizing gradients against central differences. That the
default omega_lag = 0 changes nothing is pinned by the existing tests (preset values) and by
``python -m tests.reference_outputs``.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import yaml

from gr_jax import sizing
from gr_jax.analyses import continuation as cont
from gr_jax.analyses import harmonic_balance as hb
from gr_jax.analyses import time_integration as ti
from gr_jax.analyses.floquet import floquet_analysis
from gr_jax.analyses.linear import BandsOptions, growth_rate, multiblade_eigenvalues, unstable_bands
from gr_jax.models import harmonic_balance as hbm
from gr_jax.models import slow_flow as sf
from gr_jax.models import stick_slip as ss
from gr_jax.models.equations_of_motion import accelerations, state_size
from gr_jax.models.multiblade import coleman_critical_speed, coupled_matrices, lag_stiffness, rotating_lag_frequency
from gr_jax.parameters import in_seconds, linearized, tang_dowell_1986
from gr_jax.results import FLOQUET
from gr_jax.sizing.config import parse_sizing
from gr_jax.sweep.spec import ConfigError, parse_spec

#: Lag-spring frequencies [Hz]: below and above the preset's roll frequency P_x = 1.03 Hz.
SPRINGS = (0.5, 1.5)
#: The preset's viscous blade damping [Hz].
N_B = 0.03067

# As in tests/test_floquet.py: Dopri8 at rtol = atol = 1e-12 over one rotor period gives the
# monodromy matrix to ~1e-11 of its largest multiplier (|mu| <= ~2 here); measured with a spring
# 9e-13 (N = 3, roll) and 5e-12 (N = 4, roll_pitch) in the multipliers, 2e-13 Hz in the rates.
AGREEMENT = 1e-9


def _hydraulic(**overrides):
    return tang_dowell_1986(sigma=0.4, m_hx=0.5, **overrides)


def _match(expected, found):
    """Largest distance between two sets of complex numbers, pairing each expected value with
    the nearest unused found one."""
    found = list(np.asarray(found))
    worst = 0.0
    for x in np.asarray(expected):
        j = int(np.argmin(np.abs(np.asarray(found) - x)))
        worst = max(worst, abs(found.pop(j) - x))
    return worst


# --------------------------------------------------------------------------------------------
# Linear: multiblade, Floquet, closed form


@pytest.mark.parametrize("N, fuselage", [(3, "roll"), (4, "roll_pitch")])
def test_multiblade_eigenvalues_equal_floquet_multipliers_with_a_spring(N, fuselage):
    # The multiblade eigenvalues s [Hz] (non-rotating frame) are the Floquet exponents of the
    # rotating-frame equations up to multiples of i Omega, so exp(2 pi s / Omega) are the
    # multipliers over one rotor period 1 / Omega [s] -- a check of the frequencies as well as
    # the growth rates (the spring moves the frequencies far more than the rates).
    omegas = jnp.array([1.3, 2.1, 3.0])  # Hz: below, in and above the bands of both springs
    for omega_lag in SPRINGS:
        params = tang_dowell_1986(N=N, fuselage=fuselage, omega_lag=omega_lag)
        floquet = jax.vmap(lambda w: floquet_analysis(params, w))(omegas)
        assert np.all(np.asarray(floquet.status) == FLOQUET.ok)
        s = np.asarray(jax.vmap(lambda w: multiblade_eigenvalues(params, w))(omegas))
        assert s.shape[-1] == state_size(params)
        for i, w in enumerate(np.asarray(omegas)):
            assert _match(np.exp(2 * np.pi * s[i] / w), floquet.multipliers[i]) < AGREEMENT
            np.testing.assert_allclose(floquet.growth_rates[i], s[i].real, rtol=0, atol=AGREEMENT)
        # The spring matters: without it the multipliers are others.
        plain = np.asarray(multiblade_eigenvalues(params.replace(omega_lag=0.0), 2.1))
        assert _match(np.exp(2 * np.pi * plain / 2.1), floquet.multipliers[1]) > 1e-2


def test_uncoupled_rotor_has_the_closed_form_lag_modes():
    # eps1 = 0: the fuselage does not drive the blades, so each blade is the damped oscillator
    # xi'' + 2 n_b xi' + k xi = 0, k = nu0^2 Omega^2 + omega_lag^2, with roots -n_b +/- i w_d,
    # w_d = sqrt(k - n_b^2), in the rotating frame. In the non-rotating frame the cyclic pair is
    # at -n_b +/- i (w_d + Omega) and -n_b +/- i (w_d - Omega), the N - 2 reactionless modes at
    # -n_b +/- i w_d; the fuselage keeps -n_x +/- i sqrt(P_x^2 - n_x^2) (and pitch alike).
    # Floquet multipliers are exp(2 pi s / Omega) of the rotating-frame roots (2N of them).
    Omega = 1.9
    for N, fuselage in ((3, "roll"), (4, "roll_pitch")):
        for omega_lag in SPRINGS:
            params = tang_dowell_1986(N=N, fuselage=fuselage, eps1=0.0, n_z=0.05, omega_lag=omega_lag)
            k = (0.4213 * Omega) ** 2 + omega_lag**2
            assert float(lag_stiffness(params, Omega)) == pytest.approx(k, rel=1e-15)
            # The cyclic stiffness of the coupled matrices is the blade's less Omega^2.
            K = np.asarray(coupled_matrices(params, Omega)[2])
            assert K[0, 0] == K[1, 1] == pytest.approx(k - Omega**2, rel=1e-14)
            w_d = math.sqrt(k - N_B**2)
            lag = [complex(-N_B, sign * w_d) for sign in (1, -1)]
            fus = [complex(-0.0315, sign * math.sqrt(1.03**2 - 0.0315**2)) for sign in (1, -1)]
            if fuselage == "roll_pitch":
                fus += [complex(-0.05, sign * math.sqrt(1.03**2 - 0.05**2)) for sign in (1, -1)]
            cyclic = [complex(-N_B, sign * (w_d + shift)) for sign in (1, -1) for shift in (Omega, -Omega)]
            expected = cyclic + lag * (N - 2) + fus
            s = np.asarray(multiblade_eigenvalues(params, Omega))
            assert _match(expected, s) < 1e-12
            rotating = lag * N + fus
            multipliers = np.exp(2 * np.pi * np.asarray(rotating) / Omega)
            floquet = floquet_analysis(params, Omega)
            assert _match(multipliers, floquet.multipliers) < AGREEMENT


# --------------------------------------------------------------------------------------------
# The equations of motion: where the spring enters


@pytest.mark.parametrize("geometry", ["linear", "quadratic", "exact"])
def test_spring_is_a_blade_moment_linear_in_the_lag_in_every_geometry(geometry):
    # The spring's moment K_lag xi (physical lag) about the hinge is a generalised force on the
    # lag coordinate only (docs/model.md section 3): with the mass matrix M(y) of the state,
    # assembled row by row here from the lag-displaced azimuths, switching the spring on changes
    # the accelerations by a with M a = (-(2 pi omega_lag)^2 xi~_k on the blade rows, 0 on the
    # fuselage rows), at any lag angle (large ones included: 0.3-1.5 rad physical here).
    N, kappa, omega_lag, t = 3, 3.0, 1.5, 0.41
    params = tang_dowell_1986(geometry=geometry, fuselage="roll_pitch", kappa=kappa)
    Omega_rad = 2 * math.pi * 1.78
    y = jnp.asarray(np.random.default_rng(3).normal(size=state_size(params)) * 2.0)
    without = np.asarray(accelerations(t, y, in_seconds(params), Omega_rad))
    with_spring = np.asarray(accelerations(t, y, in_seconds(params.replace(omega_lag=omega_lag)), Omega_rad))
    a = with_spring - without
    psi = Omega_rad * t + 2 * np.pi * np.arange(N) / N
    xi = np.asarray(y[:N])
    g = xi / kappa
    R, Q = {"linear": (np.sin(psi), np.cos(psi)),
            "quadratic": (np.sin(psi) + np.cos(psi) * g, np.cos(psi) - np.sin(psi) * g),
            "exact": (np.sin(psi + g), np.cos(psi + g))}[geometry]
    e1, c_x, c_z = 0.244, 2 * 1.0 / N, 2 * 1.0 / N
    M = np.eye(N + 2)
    M[:N, N], M[:N, N + 1] = -e1 * R, e1 * Q
    M[N, :N], M[N + 1, :N] = -c_x * R, c_z * Q
    force = np.concatenate([-(2 * math.pi * omega_lag) ** 2 * xi, [0.0, 0.0]])
    np.testing.assert_allclose(M @ a, force, rtol=0, atol=1e-11 * np.max(np.abs(force)))


def test_spring_moment_holds_or_breaks_a_stuck_friction_damper():
    # Stick and slip (models.stick_slip) with the spring: a blade at rest with lag xi~ = 0.01 at
    # azimuth 0 (no hub coupling there: sin psi = 0, and the rotor at rest) is held while its
    # restoring moment k xi~ is within the friction limit m_db (2 pi)^2 = 0.987 rad/s^2: without
    # a spring k xi~ = (2 pi nu0 1.78)^2 xi~ = 0.222, held by exactly that moment; with a 1.5 Hz
    # spring k xi~ = 1.110 > 0.987, it breaks away, accelerating at -(k xi~ - limit) towards 0.
    Omega_rad, xi = 2 * math.pi * 1.78, 0.01
    limit = (2 * math.pi) ** 2 * 0.025
    azimuths = 2 * np.pi * np.arange(3) / 3
    held = []
    for omega_lag in (0.0, 1.5):
        params = tang_dowell_1986(blade_damper="dry_friction", m_db=0.025, omega_lag=omega_lag)
        model = ss.StickSlip(ss.friction_elements(params), jnp.asarray(1e-6))
        zero = jnp.zeros(())
        xidd, fuselage, state = ss.stick_slip_accelerations(
            in_seconds(params), jnp.sin(azimuths), jnp.cos(azimuths), jnp.array([xi, 0.0, 0.0]), jnp.zeros(3),
            (zero, zero), Omega_rad, model)
        k = (2 * math.pi) ** 2 * ((0.4213 * 1.78) ** 2 + omega_lag**2)
        assert abs(float(fuselage[0])) < 1e-14
        held.append(k * xi < limit)
        if held[-1]:
            assert bool(np.all(state.blades_held)) and np.all(np.asarray(xidd) == 0.0)
            assert abs(float(state.blades_moment[0])) == pytest.approx(k * xi, rel=1e-12)
        else:
            assert not bool(state.blades_held[0]) and bool(np.all(state.blades_held[1:]))
            assert float(xidd[0]) == pytest.approx(-(k * xi - limit), rel=1e-12)
    assert held == [True, False]


def _settled(params, Omega, t_end=80.0):
    # 80 s from theta_x(0) = 0.1: growth rates >= 0.1 Hz at these points reach the cycle in
    # ~15 s; the status (settled over the last 32 s) proves it.
    result = ti.simulate(params, Omega, 0.1, options=ti.IntegrationOptions(t_end=t_end, window=32.0))
    assert int(result.status) == ti.STATUS_SETTLED
    return result


@pytest.mark.parametrize("N, fuselage, omega_lag, Omega", [
    (3, "roll", 0.5, 2.1), (3, "roll", 1.5, 3.05),
    # Its own compilations (~10 s); the spring enters the pitch rows nowhere new (K is common).
    pytest.param(4, "roll_pitch", 0.5, 2.2, marks=pytest.mark.slow)],
    ids=["N3-roll-0.5Hz", "N3-roll-1.5Hz", "N4-pitch-0.5Hz"])
def test_harmonic_balance_against_time_integration_with_a_spring(N, fuselage, omega_lag, Omega):
    # As tests/test_cross_checks.py without the spring: one harmonic misses the higher harmonics
    # of the hydraulic damper moment (2-4 % in amplitude, 0.3 % in frequency, docs/model.md
    # section 5), so 6 % and 2 %; a spring left out of either side moves the cycle by tens of
    # percent (omega_lag^2 = 0.25 Hz^2 beside nu0^2 Omega^2 = 0.78 Hz^2). Measured: roll
    # +0.8 %, +0.4 %, +2.4 %; lam +0.24 %, +0.16 %, -0.05 %; lag +2.6 %, +3.7 %, +2.2 %.
    params = _hydraulic(N=N, fuselage=fuselage, omega_lag=omega_lag)
    assert float(growth_rate(params, Omega)) > 0.09
    cycles = hb.limit_cycles(params, jnp.asarray([Omega]))
    assert int(cycles.n_branches[0]) == 1
    theta_hb, xi_hb, lam_hb = (float(getattr(cycles.branches, n)[0, 0]) for n in ("theta_x0", "xi0", "lam"))
    ode = _settled(params, Omega)
    assert float(ode.theta_x_amplitude) == pytest.approx(theta_hb, rel=0.06)
    assert float(ode.theta_x_amplitude) > theta_hb  # the harmonics HB drops add to the peak
    assert float(ode.lam) == pytest.approx(lam_hb, rel=0.02)
    np.testing.assert_allclose(np.asarray(ode.lag_amplitude), xi_hb, rtol=0.06)
    np.testing.assert_allclose(np.asarray(ode.inter_blade_phase), 2 * np.pi / N, atol=0.05)
    # The slow flow of the same cycle (its own equations, with the spring) calls it stable, as
    # time integration found; and the continuation residual in omega_lag vanishes there.
    x = hbm.to_physical(params, cycles.branches.y[0, 0])
    assert bool(sf.stability(params, Omega, x).stable)
    v = cycles.branches.y[0, 0].at[-2].set(cycles.branches.theta_x0[0, 0])
    args = (params.replace(omega_lag=0.0), jnp.asarray(Omega), "omega_lag")
    assert float(jnp.max(jnp.abs(cont.branch_residual(v, omega_lag, args)))) < 1e-9
    assert float(jnp.max(jnp.abs(cont.branch_residual(v, 0.0, args)))) > 1e-2


def test_geometries_agree_with_a_spring_at_small_lag():
    # As tests/test_geometry.py: kappa = 300 makes the physical lag xi~/kappa ~ 0.002 rad, so
    # the lag-displaced geometries differ from the linear one by O(xi~/kappa); 3 xi~/kappa
    # bounds the amplitudes, xi~/kappa the frequency. The spring is the same term in all three.
    params = _hydraulic(omega_lag=0.5, kappa=300.0)
    reference = _settled(params, 2.1)
    xi_over_kappa = float(np.max(np.asarray(reference.lag_amplitude))) / 300.0
    for geometry in ("quadratic", "exact"):
        r = _settled(params.replace(geometry=geometry), 2.1)
        assert float(r.theta_x_amplitude) == pytest.approx(float(reference.theta_x_amplitude), rel=3 * xi_over_kappa)
        np.testing.assert_allclose(np.asarray(r.lag_amplitude), np.asarray(reference.lag_amplitude),
                                   rtol=3 * xi_over_kappa)
        assert float(r.lam) == pytest.approx(float(reference.lam), rel=xi_over_kappa)


# --------------------------------------------------------------------------------------------
# Critical speed, bands, onsets


def test_coleman_critical_speed_with_a_spring():
    # Without a spring it is exactly the familiar P_x / (1 - nu0).
    plain = tang_dowell_1986()
    assert float(coleman_critical_speed(plain)) == 1.03 / (1 - 0.4213)
    for omega_lag, nu0 in ((0.5, 0.4213), (1.5, 0.4213), (1.6, 0.3), (0.7, 0.0)):
        params = tang_dowell_1986(omega_lag=omega_lag, nu0=nu0)
        Omega = float(coleman_critical_speed(params))
        # Its definition: the regressing lag frequency equals the roll frequency there.
        assert Omega - float(rotating_lag_frequency(params, Omega)) == pytest.approx(1.03, rel=1e-14)
        # The quadratic formula of the brief form (with its cancellation).
        closed = (1.03 + math.sqrt(nu0**2 * 1.03**2 + (1 - nu0**2) * omega_lag**2)) / (1 - nu0**2)
        assert Omega == pytest.approx(closed, rel=1e-14)
        # With eps1 = 0 the multiblade regressing lag mode crosses P_x there (frequency Omega - w_d,
        # w_d the damped rotating frequency: 1e-4 from Omega - sqrt(k) at n_b = 0.03 Hz).
        uncoupled = params.replace(eps1=0.0, n_b=0.0)
        s = np.asarray(multiblade_eigenvalues(uncoupled, Omega))
        assert np.min(np.abs(np.abs(s.imag) - 1.03)) < 1e-12


@pytest.mark.parametrize("omega_lag", SPRINGS)
def test_hb_onset_against_the_multiblade_band_edges_with_a_spring(omega_lag):
    # Harmonic balance keeps only the regressing whirl: its onset is ~1 % inside the exact
    # boundary (docs/model.md section 6), 2 % with a margin. Measured with the spring: bands
    # 1.545-2.740 Hz (0.5 Hz) and 2.702-3.440 Hz (1.5 Hz); onsets 0.4 % and 1.0 %, 0.2 % and
    # 0.4 % below the edges. The default seeds sit at multiples of the critical speed, which the
    # spring moves up (2.015 and 2.988 Hz, inside the bands).
    params = _hydraulic(omega_lag=omega_lag)
    bands = unstable_bands(params, 0.5, 5.0, options=BandsOptions(xtol=1e-9))
    assert int(bands.count) == 1
    lower, upper = (float(e) for e in np.asarray(bands.edges[0]))
    assert lower < float(coleman_critical_speed(params)) < upper
    onset = hb.hb_onset(params)
    speeds = np.asarray(onset.Omega)[np.asarray(onset.converged)]
    assert speeds.size == 2
    assert speeds[0] == pytest.approx(lower, rel=0.02) and speeds[1] == pytest.approx(upper, rel=0.02)
    lam = np.asarray(onset.lam)[np.asarray(onset.converged)]
    assert np.all((lam > 0) & (lam < speeds))
    # The slow flow of the trivial state is neutral there (its own equations with the spring).
    for k in range(2):
        eig = sf.trivial_eigenvalues(params, onset.Omega[k], onset.lam[k])
        assert abs(float(jnp.real(eig[0]))) < 1e-12


def test_soft_in_plane_rotor():
    # omega_lag = 1.6 Hz > P_x with nu0 = 0.3: below Omega = 1.6 / sqrt(1 - 0.09) = 1.68 Hz the
    # blade's rotating lag frequency exceeds Omega, so the "regressing" lag frequency Omega -
    # omega_rot is negative (the mode whirls with the rotor). At Omega = 0.58 Hz its magnitude
    # equals P_x -- a frequency coincidence of a positive-energy mode, no instability -- and the
    # one unstable band lies around the Coleman critical speed 2.843 Hz (measured 2.592-3.252).
    params = _hydraulic(omega_lag=1.6, nu0=0.3)
    coincidence = (-1.03 + math.sqrt(0.09 * 1.03**2 + 0.91 * 1.6**2)) / 0.91
    assert coincidence - float(rotating_lag_frequency(params, coincidence)) == pytest.approx(-1.03, rel=1e-12)
    assert float(growth_rate(params, coincidence)) < 0
    bands = unstable_bands(params, 0.2, 6.0, options=BandsOptions(xtol=1e-9))
    assert int(bands.count) == 1 and not bool(bands.open_lower[0]) and not bool(bands.open_upper[0])
    lower, upper = (float(e) for e in np.asarray(bands.edges[0]))
    assert lower < float(coleman_critical_speed(params)) < upper
    assert lower > 2.0
    onset = hb.hb_onset(params)
    speeds = np.asarray(onset.Omega)[np.asarray(onset.converged)]
    assert speeds.size == 2
    assert speeds[0] == pytest.approx(lower, rel=0.02) and speeds[1] == pytest.approx(upper, rel=0.02)
    # Harmonic balance reports only 0 < lam < Omega (P > 0, the regressing whirl): no root at
    # the low speeds where the lag mode's fixed-frame frequency is negative, none with lam >
    # Omega anywhere, and cycles only in and just beyond the band.
    speeds = jnp.asarray([0.4, coincidence, 1.0, 1.5, 2.0, 2.8, 3.1, 4.0, 5.0])
    cycles = hb.limit_cycles(params, speeds)
    found = np.asarray(cycles.branches.converged)
    lam = np.asarray(cycles.branches.lam)
    assert np.all((lam[found] > 0) & (lam[found] < np.broadcast_to(np.asarray(speeds)[:, None], lam.shape)[found]))
    has_cycle = np.asarray(cycles.n_branches) > 0
    assert not np.any(has_cycle[:5]) and np.all(has_cycle[5:7])
    assert not np.any(has_cycle[-2:])


# --------------------------------------------------------------------------------------------
# Sizing, sweeps, the step check


_quantities = jax.jit(sizing.sizing_quantities)
_jacobian = jax.jit(jax.jacrev(sizing.sizing_quantities, argnums=1))


def test_sizing_gradient_in_omega_lag_against_central_differences():
    # As tests/test_sizing.py: h = 1e-4 x value, truncation ~1e-8 and rounding ~1e-9 relative.
    # omega_lag moves every quantity, the linear growth rate included (through the coupled
    # matrices and the reactionless pair, lag_stiffness). Measured: <= 4e-8 (growth rate, whose
    # log-sum-exp at beta = 2000 /Hz is the most curved), 1e-9 to 7e-9 for the amplitudes.
    params = tang_dowell_1986(m_hx=0.5)
    omega = jnp.linspace(1.8, 2.5, 8)
    design = {"sigma": 0.5, "omega_lag": 0.5}
    as_jnp = lambda d: {k: jnp.asarray(v) for k, v in d.items()}  # noqa: E731
    jac = _jacobian(params, as_jnp(design), omega)
    h = 1e-4 * design["omega_lag"]
    up = _quantities(params, as_jnp({**design, "omega_lag": 0.5 + h}), omega)
    down = _quantities(params, as_jnp({**design, "omega_lag": 0.5 - h}), omega)
    for name in ("peak_roll_amplitude", "peak_lag_deg", "peak_growth_rate"):
        fd = (float(up[name]) - float(down[name])) / (2 * h)
        ad = float(jac[name]["omega_lag"])
        assert abs(fd) > 1e-3, name  # the spring moves it
        assert abs(ad - fd) < 1e-5 * abs(fd), (name, ad, fd)
    # And the growth rate is the multiblade one at the grid's least stable speed.
    rates = np.asarray(sizing.growth_rates(params.replace(omega_lag=0.5), omega))
    np.testing.assert_allclose(rates, [float(growth_rate(params.replace(omega_lag=0.5), w)) for w in omega],
                               rtol=0, atol=1e-12)


def test_omega_lag_is_a_sizing_design_variable():
    config = {
        "model": {"preset": "tang_dowell_1986", "blade_damper": "hydraulic", "params": {"m_hx": 0.5}},
        "design": {"omega_lag": {"init": 0.5, "lower": 0.0, "upper": 2.0}},
        "speeds": {"start": 1.2, "stop": 3.4, "num": 23},
        "objective": {"minimize": "peak_growth_rate"},
        "output": "size.h5",
    }
    spec = parse_sizing(yaml.safe_dump(config), source="test.yaml")
    assert spec.names == ("omega_lag",) and spec.bounds["omega_lag"] == (0.0, 2.0)
    config["design"]["omega_lag"]["lower"] = -0.1
    with pytest.raises(ConfigError) as err:
        parse_sizing(yaml.safe_dump(config), source="test.yaml")
    assert err.value.path == "design.omega_lag.lower"


SWEEP = """
model: {{preset: tang_dowell_1986, blade_damper: hydraulic, params: {{m_hx: 0.5{params}}}}}
grid: {{Omega: [1.0, 2.8]{grid}}}
analyses: {{ode: {{method: rk4, dt: 0.045, t_end: 60.0, window: 20.0}}}}
output: out.h5
"""


def test_constant_step_check_sees_the_spring():
    # The spring raises the blades' frequencies: rk4 at dt = 0.045 s is stable for the preset
    # (fastest mode 48.8 rad/s at 2.8 Hz, limit 0.052 s) but not with omega_lag = 5 Hz (73.5
    # rad/s, limit 0.035 s), whether the spring is a model value or a grid axis.
    parse_spec(SWEEP.format(params="", grid=""))
    for params, grid in ((", omega_lag: 5.0", ""), ("", ", omega_lag: [0.0, 5.0]")):
        with pytest.raises(ConfigError) as err:
            parse_spec(SWEEP.format(params=params, grid=grid))
        assert err.value.path == "analyses.ode.dt"
        assert ("omega_lag=5" in str(err.value)) == bool(grid)


def test_linearized_and_uses_keep_the_spring():
    params = _hydraulic(omega_lag=0.7)
    assert float(linearized(params).omega_lag[0]) == 0.7
    assert params.uses("omega_lag") and tang_dowell_1986(blade_damper="viscous").uses("omega_lag")
