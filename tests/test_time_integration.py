"""Time integration (gr_jax.analyses.time_integration) against the physics of docs/model.md.

Compilations are the cost here (about 5-8 s each on a 2-core CPU, a run is 0.1-0.3 s), so the
tests share a few configurations: the preset (hydraulic, roll, linear geometry, default options)
single and batched by 3, the linearized rotor's history and summary, and one smoothed
dry-friction rotor. Structure-changing checks (N = 4 and 2, roll + pitch, RK4, exact sign) are
marked slow.
"""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gr_jax.analyses import time_integration as ti
from gr_jax.analyses.floquet import floquet_growth_rate
from gr_jax.models import multiblade
from gr_jax.parameters import TANG_DOWELL_1986_OMEGA, linearized, tang_dowell_1986

OMEGA = TANG_DOWELL_1986_OMEGA  # 1.78 Hz
HB_THETA_X0 = 1.336  # harmonic balance at the preset, docs/model.md section 5
HB_LAM = 1.030


@pytest.fixture(scope="module")
def preset():
    return tang_dowell_1986()


@pytest.fixture(scope="module")
def preset_result(preset):
    return ti.simulate(preset, OMEGA, 0.1)


def _stack(*trees):
    return jax.tree.map(lambda *xs: jnp.stack(xs), *trees)


def _assert_summary_close(a, b, rtol):
    for name in ("theta_x_amplitude", "lag_amplitude", "lam", "inter_blade_phase"):
        np.testing.assert_allclose(np.asarray(getattr(a, name)), np.asarray(getattr(b, name)), rtol=rtol, err_msg=name)
    assert int(a.status) == int(b.status)


# --------------------------------------------------------------------------------------------
# Options and input checks (no compilation)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(window=200.0), "window"),
        (dict(dt=-0.01, method="rk4"), "dt"),
        (dict(method="rk4"), "method"),
        (dict(method="euler"), "method"),
        (dict(dt=0.01, rtol=1e-6), "rtol"),
        (dict(dt=1e-4, method="rk4", max_steps=1000), "max_steps"),
        (dict(t_end=-1.0), "t_end"),
        (dict(sign_smoothing=0.0), "sign_smoothing"),
        (dict(n_samples=4), "n_samples"),
        (dict(bound=float("nan")), "bound"),
    ],
)
def test_options_are_validated_before_tracing(kwargs, message):
    with pytest.raises(ValueError, match=rf"^{message}:"):
        ti.IntegrationOptions(**kwargs)


def test_single_blade_is_refused():
    with pytest.raises(ValueError, match=r"^N:.*N >= 2"):
        ti.simulate(tang_dowell_1986(N=1), OMEGA, 0.1)


def test_two_blades_with_a_singular_mass_matrix_are_refused():
    # sum sin^2 psi_k = 2 sin^2 psi is not constant for two blades: the fuselage row's Schur
    # complement reaches 1 - 2 eps1 eps2 twice a revolution, so the parameters are refused.
    with pytest.raises(ValueError, match=r"^eps1\*eps2: must be < 0.5.*N=2"):
        tang_dowell_1986(N=2, eps1=0.6)


# --------------------------------------------------------------------------------------------
# Signal processing of the window, on signals with known answers


def test_window_estimators_on_synthetic_signals():
    ts = jnp.linspace(98.0, 130.0, 1024)
    f, amp, phase = 1.0329, 1.3672, 0.7
    x = amp * jnp.cos(2 * jnp.pi * f * ts + phase) + 0.05 * jnp.cos(2 * jnp.pi * 2.81 * ts)
    # Parabolic peak: error ~ (omega h)^4 / 8 relative with h = 32/1023 s: ~ 1e-5 of the 1.37 peak.
    assert abs(float(ti.peak_amplitude(amp * jnp.cos(2 * jnp.pi * f * ts + phase))) - amp) < 2e-5 * amp
    # Hann taper, 4x zero padding, log-parabola: a few 1e-5 of a 1/32 Hz bin; the second tone's
    # leakage through the Hann side lobes is far below that.
    assert abs(float(ti.power_spectrum_peak(ts[1] - ts[0], x)) - f) < 1e-4 * f
    blades = jnp.stack([jnp.sin(2 * jnp.pi * 0.747 * ts + 2 * jnp.pi * k / 3 + 0.3) for k in range(3)])
    X = ti.phase_at(ts, blades, 0.747)
    steps = np.angle(np.roll(np.asarray(X), -1) * np.conj(np.asarray(X)))
    np.testing.assert_allclose(steps, 2 * np.pi / 3, atol=1e-3)


# --------------------------------------------------------------------------------------------
# The preset's limit cycle (docs/model.md section 5; the paper's Fig. 5)


def test_preset_settles_to_a_regressing_whirl(preset, preset_result):
    r = preset_result
    assert int(r.status) == ti.STATUS_SETTLED
    lag = np.asarray(r.lag_amplitude)
    assert (lag.max() - lag.min()) / lag.mean() < 0.02
    np.testing.assert_allclose(np.asarray(r.inter_blade_phase), 2 * np.pi / 3, atol=0.05)
    # docs/model.md: time integration settles about 2.4 % above harmonic balance's 1.336 (1.368); the
    # 0.5 % band is the spread between these two published figures' rounding, well above the
    # integration error (rtol 1e-8) and the parabolic peak refinement (~1e-5).
    assert abs(float(r.theta_x_amplitude) / (1.024 * HB_THETA_X0) - 1) < 5e-3
    # lambda within 0.5 % of harmonic balance (docs/model.md: they differ by ~0.3 %).
    assert abs(float(r.lam) / HB_LAM - 1) < 5e-3
    # The lag mode in the rotating frame runs at Omega - lambda (FFT error ~1e-4 Hz each).
    assert abs(float(r.blade_frequency) - (OMEGA - float(r.lam))) < 2e-3
    np.testing.assert_allclose(np.asarray(r.lag_amplitude_deg), np.degrees(lag / 3.0), rtol=1e-12)
    assert float(r.t_final) == 130.0 and float(r.sign_smoothing) == 0.0
    assert float(r.theta_z_amplitude) == 0.0
    assert abs(float(r.growth_ratio) - 1) < 0.01


def test_per_blade_dampers(preset, preset_result):
    # A weaker damper on blade 2 breaks the symmetry: that blade lags more (docs/model.md section 2).
    weak = ti.simulate(preset.replace(sigma=[0.4, 0.4, 0.1]), OMEGA, 0.1)
    lag = np.asarray(weak.lag_amplitude)
    assert int(weak.status) == ti.STATUS_SETTLED
    assert lag[2] > 1.2 * max(lag[0], lag[1])
    assert (lag.max() - lag.min()) / lag.mean() > 0.2
    # Equal per-blade values are the equal-blade rotor (same compiled function, same answer).
    equal = ti.simulate(preset.replace(sigma=[0.4, 0.4, 0.4]), OMEGA, 0.1)
    _assert_summary_close(equal, preset_result, rtol=1e-12)
    lag = np.asarray(equal.lag_amplitude)
    assert (lag.max() - lag.min()) / lag.mean() < 0.02


# --------------------------------------------------------------------------------------------
# Batching and compilation


def test_vmap_equals_a_loop_and_values_never_recompile(preset):
    sigmas = [0.3, 0.4, 0.6]
    thetas = [0.05, 0.1, 0.2]
    batch = jax.vmap(lambda s: preset.replace(sigma=s))(jnp.asarray(sigmas))
    # The single calls compile the preset's structure (once in this process); from then on no
    # call traces it again: not vmapped, nor at other rotor speeds, disturbances or numeric options.
    singles = [ti.simulate(preset.replace(sigma=s), OMEGA, th) for s, th in zip(sigmas, thetas)]
    before = eqx.debug.get_num_traces(ti._simulate_core)
    # Under the user's own vmap the gear friction m_dx is a tracer, which counts as possibly
    # non-zero (its stick-slip elements would be integrated: another structure); this rotor has
    # none, and gear_friction=False says so.
    no_gear_friction = ti.IntegrationOptions(gear_friction=False)
    batched = jax.vmap(lambda p, th: ti.simulate(p, OMEGA, th, options=no_gear_friction))(batch, jnp.asarray(thetas))
    for i, single in enumerate(singles):
        # Batched XLA code rounds differently; the adaptive controller may then take a different
        # step here and there, which moves a stable limit cycle by ~rtol, not more.
        _assert_summary_close(jax.tree.map(lambda x: x[i], batched), single, rtol=1e-6)
    # A grid of rotor speeds, disturbances and numeric options reuses one compiled function.
    for omega in (1.5, 1.78, 2.0):
        for opts in (ti.IntegrationOptions(), ti.IntegrationOptions(t_end=90.0, window=20.0, rtol=1e-7, bound=50.0)):
            ti.simulate(preset, omega, 0.15, options=opts)
    assert eqx.debug.get_num_traces(ti._simulate_core) == before


def test_bad_elements_do_not_spoil_a_batch(preset):
    good = preset
    nan_damper = eqx.tree_at(lambda p: p.sigma, preset, jnp.array([0.4, jnp.nan, 0.4]))
    # A blade 300x stiffer needs ~300x the steps: max_steps (1e5) runs out.
    stiff = preset.replace(nu0=120.0)
    batch = _stack(good, nan_damper, stiff)
    r = jax.vmap(lambda p, th: ti.simulate(p, OMEGA, th))(batch, jnp.array([0.1, 0.1, 0.1]))
    np.testing.assert_array_equal(np.asarray(r.status), [ti.STATUS_SETTLED, ti.STATUS_NAN, ti.STATUS_SOLVER_FAILURE])
    assert int(r.num_steps[1]) < 100  # the NaN element was replaced by a rest state, not stepped to max_steps
    assert np.all(np.isnan(np.asarray(r.theta_x_amplitude[1:])))
    single = ti.simulate(good, OMEGA, 0.1)
    _assert_summary_close(jax.tree.map(lambda x: x[0], r), single, rtol=1e-6)
    nan_disturbance = ti.simulate(preset, OMEGA, float("nan"))
    assert int(nan_disturbance.status) == ti.STATUS_NAN


# --------------------------------------------------------------------------------------------
# Linear rotor: time integration against the multiblade eigenvalues (docs/model.md section 6)


def _least_stable_mode(params, omega_hz):
    A = np.asarray(multiblade.coupled_state_matrix(params, omega_hz))
    eigenvalues, vectors = np.linalg.eig(A)
    i = int(np.argmax(eigenvalues.real))
    return eigenvalues[i], vectors[:, i]


def _rotating_state(params, omega_hz, mode):
    """Real part of a Coleman mode (xi_s, xi_c, theta_x, rates in Hz units) as a rotating-frame state.

    multiblade uses Hz rates as angular rates, i.e. time tau = 2 pi t: rates per second are
    2 pi times the mode's. xi~_k = xi_c cos psi_k + xi_s sin psi_k with psi_k(0) = 2 pi k / N.
    """
    N = params.N
    v = mode * (0.1 / mode[2])  # theta_x(0) = 0.1
    xs, xc, th = v[:3].real
    xsd, xcd, thd = TWO_PI * v[3:].real
    psi = TWO_PI * np.arange(N) / N
    W = TWO_PI * omega_hz
    xi = xc * np.cos(psi) + xs * np.sin(psi)
    xid = xcd * np.cos(psi) + xsd * np.sin(psi) + W * (xs * np.cos(psi) - xc * np.sin(psi))
    return np.concatenate([xi, [th], xid, [thd]])


TWO_PI = 2 * math.pi


def _envelope_rate(ts, x, t_from=0.0):
    """Growth rate [Hz] of |x| from a straight-line fit of log|x| at its peaks (parabola-refined)."""
    ts, a = np.asarray(ts), np.abs(np.asarray(x))
    k = np.where((a[1:-1] > a[:-2]) & (a[1:-1] >= a[2:]))[0] + 1
    k = k[ts[k] >= t_from]
    lm, l0, lp = np.log(a[k - 1]), np.log(a[k]), np.log(a[k + 1])
    delta = 0.5 * (lm - lp) / (lm - 2 * l0 + lp)
    t_peak = ts[k] + delta * (ts[1] - ts[0])
    log_peak = l0 - 0.25 * (lm - lp) * delta
    assert len(k) >= 10
    return np.polyfit(t_peak, log_peak, 1)[0] / TWO_PI


# Large bound: the linear solution may grow by e^30 over the fit and must not be cut off.
LINEAR_HISTORY = ti.IntegrationOptions(bound=1e20)


@pytest.mark.parametrize("omega_hz", [1.0, 1.78, 2.5, 3.0])
def test_linear_growth_rate_matches_multiblade(omega_hz):
    # Start on the least-stable Coleman eigenvector: only that mode (and its conjugate) is
    # excited, so theta_x = A exp(2 pi Re(s) t) cos(...) from t = 0 and its peaks fall on an exact
    # exponential. The fit is then limited only by integration error (rtol 1e-8) and the
    # parabola through each sampled peak (100 samples a period): measured ~1e-7 relative. The
    # 1e-3 bound is 20x tighter than the 2 % asked for and 1e4x looser than measured.
    params = linearized(tang_dowell_1986())
    s, mode = _least_stable_mode(params, omega_hz)
    assert abs(s.real) > 0.005  # clear of the stability boundary: a relative test means something
    ts = np.linspace(0.0, 20.0, 2001)
    h = ti.simulate_history(params, omega_hz, ts, y0=_rotating_state(params, omega_hz, mode), options=LINEAR_HISTORY)
    assert int(h.status) == 0
    rate = _envelope_rate(ts, h.theta_x)
    assert np.sign(rate) == np.sign(s.real)
    assert abs(rate / s.real - 1) < 1e-3


def test_linear_growth_rate_from_a_roll_disturbance():
    # From a plain roll disturbance every coupled mode is excited. At 1.78 Hz the least-stable
    # mode (+0.152 Hz) leads the next (-0.061 Hz) by 0.21 Hz: after 15 s the others are
    # exp(-2 pi 0.21 15) ~ 3e-9 of it, so a fit over 15-30 s sees one mode.
    params = linearized(tang_dowell_1986())
    s, _ = _least_stable_mode(params, OMEGA)
    ts = np.linspace(0.0, 30.0, 2001)  # same length as above: the same compiled function
    h = ti.simulate_history(params, OMEGA, ts, theta_x0=0.1, options=LINEAR_HISTORY)
    rate = _envelope_rate(ts, h.theta_x, t_from=15.0)
    assert abs(rate / s.real - 1) < 1e-3


# --------------------------------------------------------------------------------------------
# Status codes


def test_status_codes_of_the_linear_rotor():
    params = linearized(tang_dowell_1986())
    # Strongly unstable (+0.15 Hz) with a bound of 1 rad: stopped early by the event.
    r = ti.simulate(params, OMEGA, 0.1, options=ti.IntegrationOptions(bound=1.0))
    assert int(r.status) == ti.STATUS_UNBOUNDED
    assert 0 < float(r.t_final) < 10 and np.isnan(float(r.theta_x_amplitude))
    # Weakly unstable (+0.006 Hz at 2.6 Hz): grows by exp(2 pi 0.006 16) = 1.8 between the
    # window's halves but stays below the default bound of 100 by 130 s.
    r = ti.simulate(params, 2.6, 0.1)
    assert int(r.status) == ti.STATUS_GROWING and float(r.growth_ratio) > 1.5
    # Stable (-0.008 Hz at 2.7 Hz): decays, still above rest_amplitude at 130 s.
    r = ti.simulate(params, 2.7, 0.1)
    assert int(r.status) == ti.STATUS_DECAYING and float(r.growth_ratio) < 0.7
    # Stable (-0.016 Hz at 3.0 Hz): below rest_amplitude (1e-6) in the window's second half: at rest.
    r = ti.simulate(params, 3.0, 0.1)
    assert int(r.status) == ti.STATUS_SETTLED and float(r.theta_x_amplitude) < 1e-5 and float(r.growth_ratio) < 0.5


def test_too_few_steps_is_a_solver_failure():
    r = ti.simulate(linearized(tang_dowell_1986()), OMEGA, 0.1, options=ti.IntegrationOptions(max_steps=200))
    assert int(r.status) == ti.STATUS_SOLVER_FAILURE
    assert int(r.num_steps) == 200 and float(r.t_final) < 130.0


# --------------------------------------------------------------------------------------------
# Sign smoothing (docs/model.md section 2, sign(0))


def test_sign_smoothing_converges():
    # Hydraulic plus dry friction in the blades: a limit cycle with lag rates ~4 rad/s, so a
    # width v_s changes the friction moment over a fraction ~v_s / 4 of each cycle. Started near
    # the cycle (theta_x0 = 1.3) so that the friction threshold is not in play.
    params = tang_dowell_1986(blade_damper="hydraulic_dry", m_db=0.01)
    widths = (1.0, 1e-1, 1e-2, 1e-3)
    results = [ti.simulate(params, OMEGA, 1.3, options=ti.IntegrationOptions(sign_smoothing=v)) for v in widths]
    for v, r in zip(widths, results):
        assert int(r.status) == ti.STATUS_SETTLED
        assert float(r.sign_smoothing) == v
    amp = np.array([float(r.theta_x_amplitude) for r in results])
    steps = np.abs(np.diff(amp)) / amp[-1]
    # Measured: 3.6e-3, 1.1e-5, 3e-6. Successive widths approach each other, and the last two
    # agree to well within the 1e-4 left by settling of the limit cycle over 130 s.
    assert steps[0] > 10 * steps[1]
    assert steps[1] < 1e-4 and steps[2] < 1e-4
    lag = np.array([np.asarray(r.lag_amplitude) for r in results])
    assert np.max(np.abs(lag[-1] - lag[-2]) / lag[-1]) < 1e-4


@pytest.mark.slow
def test_exact_sign_is_the_limit_of_smoothing():
    # Exact sign() under adaptive stepping: each velocity reversal shrinks the step until the
    # jump is resolved to atol (costly at rtol 1e-8); looser tolerances keep it within max_steps.
    params = tang_dowell_1986(blade_damper="hydraulic_dry", m_db=0.01)
    exact = ti.simulate(params, OMEGA, 1.3, options=ti.IntegrationOptions(rtol=1e-6, atol=1e-8))
    smooth = ti.simulate(params, OMEGA, 1.3, options=ti.IntegrationOptions(sign_smoothing=1e-3))
    assert int(exact.status) == ti.STATUS_SETTLED and float(exact.sign_smoothing) == 0.0
    assert abs(float(exact.theta_x_amplitude) / float(smooth.theta_x_amplitude) - 1) < 1e-4


# --------------------------------------------------------------------------------------------
# Other structures (each compiles its own function)


@pytest.mark.slow
@pytest.mark.parametrize("N", [4, 5])
def test_more_blades_whirl_with_2pi_over_N_steps(N):
    r = ti.simulate(tang_dowell_1986(N=N), OMEGA, 0.1)
    assert int(r.status) == ti.STATUS_SETTLED
    lag = np.asarray(r.lag_amplitude)
    assert lag.shape == (N,) and (lag.max() - lag.min()) / lag.mean() < 0.02
    np.testing.assert_allclose(np.asarray(r.inter_blade_phase), 2 * np.pi / N, atol=0.05)
    # The scaled model depends on N only through the blade phases: the same cycle within ~1 %.
    assert abs(float(r.theta_x_amplitude) / (1.024 * HB_THETA_X0) - 1) < 0.02


@pytest.mark.slow
def test_two_blades_run():
    # Two blades (periodic coefficients, no multiblade form): at the preset the rest state is
    # stable by Floquet analysis (largest growth rate -0.024 Hz), so from 0.1 rad the rotor comes
    # to rest (theta_x ~3e-8 rad in the final window, below rest_amplitude 1e-6), the two blades
    # lagging equally in antiphase.
    params = tang_dowell_1986(N=2)
    assert float(floquet_growth_rate(params, OMEGA)) < -0.02
    r = ti.simulate(params, OMEGA, 0.1)
    assert int(r.status) == ti.STATUS_SETTLED
    assert 0 < float(r.theta_x_amplitude) < 1e-6 and float(r.growth_ratio) < 0.5
    lag = np.asarray(r.lag_amplitude)
    assert lag.shape == (2,) and abs(lag[1] / lag[0] - 1) < 1e-6 and 0 < lag[0] < 1e-6
    np.testing.assert_allclose(np.abs(np.asarray(r.inter_blade_phase)), np.pi, atol=0.05)


@pytest.mark.slow
def test_roll_and_pitch_whirl_is_circular():
    # Isotropic hub (the preset's assumed pitch values equal roll): a circular whirl, theta_z
    # amplitude = theta_x amplitude, whichever axis is disturbed.
    params = tang_dowell_1986(fuselage="roll_pitch")
    for r in (ti.simulate(params, OMEGA, 0.1), ti.simulate(params, OMEGA, 0.0, 0.1)):
        assert int(r.status) == ti.STATUS_SETTLED
        assert abs(float(r.theta_z_amplitude) / float(r.theta_x_amplitude) - 1) < 1e-3
        np.testing.assert_allclose(np.asarray(r.inter_blade_phase), 2 * np.pi / 3, atol=0.05)


@pytest.mark.slow
def test_constant_step_rk4_agrees_with_adaptive(preset, preset_result):
    # RK4 at dt = 0.01 s: ~70 steps per period of the fastest (2.8 Hz) component, global error
    # ~ (omega dt)^4 ~ 1e-5; measured 2e-6 against the adaptive rtol 1e-8 result.
    r = ti.simulate(preset, OMEGA, 0.1, options=ti.IntegrationOptions(method="rk4", dt=0.01))
    assert int(r.num_steps) == 13000
    _assert_summary_close(r, preset_result, rtol=1e-4)


def _modal_solution(params, omega_hz, s, mode, ts):
    """Rotating-frame states (layout of ``_rotating_state``) at times ``ts`` [s] of the linear
    rotor started by ``_rotating_state(params, omega_hz, mode)``: the multiblade state
    v exp(2 pi s t) turned into blade coordinates at the azimuths psi_k = 2 pi Omega t + 2 pi k / N."""
    N = params.N
    w = (mode * (0.1 / mode[2]))[None, :] * np.exp(TWO_PI * s * np.asarray(ts))[:, None]
    xs, xc, th = (w[:, i].real[:, None] for i in range(3))
    xsd, xcd, thd = ((TWO_PI * w[:, 3 + i]).real[:, None] for i in range(3))
    psi = TWO_PI * omega_hz * np.asarray(ts)[:, None] + TWO_PI * np.arange(N) / N
    W = TWO_PI * omega_hz
    xi = xc * np.cos(psi) + xs * np.sin(psi)
    xid = xcd * np.cos(psi) + xsd * np.sin(psi) + W * (xs * np.cos(psi) - xc * np.sin(psi))
    return np.concatenate([xi, th, xid, thd], axis=1)


def test_history_is_the_modal_solution():
    # Started on the least-stable Coleman mode, the linear rotor's history is that mode in closed
    # form: every sample of every state (lags, roll and their rates) against it, and the named
    # fields against the columns of ys. Integration error (rtol 1e-8) accumulated over the ~5
    # periods of 5 s: measured at most 8e-9 of each state's largest value; 1e-6 asserted (a wrong
    # sign, azimuth or column would be of order 1).
    params = linearized(tang_dowell_1986())
    s, mode = _least_stable_mode(params, OMEGA)
    ts = np.linspace(0.0, 5.0, 2001)  # the length of the growth-rate tests: no new compilation
    h = ti.simulate_history(params, OMEGA, ts, y0=_rotating_state(params, OMEGA, mode), options=LINEAR_HISTORY)
    assert int(h.status) == 0 and float(h.t_final) == 5.0
    expected = _modal_solution(params, OMEGA, s, mode, ts)
    ys = np.asarray(h.ys)
    assert ys.shape == expected.shape == (2001, 8)
    scale = np.max(np.abs(expected), axis=0)
    for k in range(8):  # each state to 1e-6 of its own largest value (the rates are ~10x the angles)
        np.testing.assert_allclose(ys[:, k], expected[:, k], rtol=0, atol=1e-6 * scale[k], err_msg=f"state {k}")
    np.testing.assert_array_equal(np.asarray(h.xi), ys[:, :3])
    np.testing.assert_array_equal(np.asarray(h.theta_x), ys[:, 3])
    np.testing.assert_array_equal(np.asarray(h.theta_z), 0.0)
    np.testing.assert_array_equal(np.asarray(h.ts), ts)
    # Initial values given as angles land in their places.
    h = ti.simulate_history(linearized(tang_dowell_1986()), OMEGA, ts, 0.1, xi0=[0.0, 0.01, 0.0], options=LINEAR_HISTORY)
    np.testing.assert_array_equal(np.asarray(h.ys[0]), [0.0, 0.01, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0])
    assert int(h.status) == 0 and float(h.t_final) == 5.0
