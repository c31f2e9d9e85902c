"""Disturbance thresholds and basin maps (gr_jax.analyses.thresholds).

The rotor: the preset with dry friction in the blades (sigma = 0, gear m_hx = 0.5), m_db = 0.025,
at the paper's 1.78 Hz. Harmonic balance gives a threshold cycle theta_x0 = 0.262 and a large one
(6.22). Time integration uses ``THRESHOLD_OPTIONS``: exact (stick-slip) dry friction, adaptive
Tsit5, t_end 100 s, bound 4 rad. Below the threshold the fuselage loses its motion at the gear's
rate (2 pi n_x ~ 0.2 /s, plus the hydraulic gear) and the blades stick at unequal lag angles: the
stuck, unbalanced rotor leaves a steady 1/rev fuselage response of ~2e-3 rad (A / s < 1e-2 here,
against the decay_fraction 0.5 of the outcome rule). Above it the whirl grows at ~0.5 /s (the
saddle cycle's Floquet rate) and passes the 4 rad bound within ~22 s from 0.1 % above threshold.
t_end = 100 s therefore decides every disturbance more than ~1e-7 (relative) from the threshold.
The threshold tests share one compiled bisection kernel per option set (one column); the
trajectories that check them are integrated in one batched solve.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gr_jax.analyses import thresholds as th
from gr_jax.analyses import time_integration as ti
from gr_jax.parameters import tang_dowell_1986

OMEGA = 1.78
M_DB = 0.025
HB_THRESHOLD = 0.262  # harmonic balance, docs/model.md section 5 at this rotor
OPTIONS = th.THRESHOLD_OPTIONS
#: The smoothed-sign threshold at v_s = 0.002 rad/s (docs/thresholds.md, roll, this rotor).
ROLL_THRESHOLD_VS_0002 = 0.3237


@pytest.fixture(scope="module")
def rotor():
    return tang_dowell_1986(blade_damper="dry_friction", m_db=M_DB)


@pytest.fixture(scope="module")
def hb_result(rotor):
    return th.hb_threshold(rotor, OMEGA)


# --------------------------------------------------------------------------------------------
# Pure pieces


def test_outcome_rule_on_synthetic_summaries():
    def summary(status, amplitude):
        a = jnp.asarray(amplitude, dtype=float)
        nan = jnp.full_like(a, jnp.nan)
        return ti.SimulationSummary(status=jnp.asarray(status, jnp.int32), theta_x_amplitude=a,
                                    theta_z_amplitude=jnp.zeros_like(a), lag_amplitude=nan, lag_amplitude_deg=nan,
                                    lam=nan, blade_frequency=nan, inter_blade_phase=nan, growth_ratio=nan,
                                    t_final=nan, num_steps=nan, sign_smoothing=nan, stick_band=nan)

    s = summary([0, 0, 0, 0, 3, 4, 5], [1e-9, 0.12, 0.2, 0.6, np.nan, np.nan, np.nan])
    code = np.asarray(th.outcome(s, 0.25))
    expected = [th.OUTCOME_DECAYS, th.OUTCOME_DECAYS, th.OUTCOME_UNDECIDED, th.OUTCOME_GROWS,
                th.OUTCOME_GROWS, th.OUTCOME_FAILED, th.OUTCOME_FAILED]
    np.testing.assert_array_equal(code, expected)
    # A small stable cycle below the threshold (combined damper): decays means "back to it".
    code = np.asarray(th.outcome(summary([0, 0], [0.8, 1.1]), 1.25, below=0.77))
    np.testing.assert_array_equal(code, [th.OUTCOME_DECAYS, th.OUTCOME_UNDECIDED])


def test_hb_threshold_is_the_small_cycle(hb_result):
    assert bool(hb_result.exists) and int(hb_result.n_branches) == 2
    assert abs(float(hb_result.theta_x0) / HB_THRESHOLD - 1) < 2e-3
    assert float(hb_result.large_theta_x0) > 20 * float(hb_result.theta_x0)
    assert float(hb_result.below_theta_x0) == 0.0


def test_cycle_state_is_the_hb_ansatz_at_t0(rotor, hb_result):
    y = np.asarray(th.cycle_state(rotor, OMEGA, hb_result)) * float(hb_result.theta_x0)
    k = np.arange(3)
    arg = 2 * np.pi * k / 3 + float(hb_result.phi0)
    P = OMEGA - float(hb_result.lam)
    np.testing.assert_allclose(y[:3], float(hb_result.xi0) * np.sin(arg), atol=1e-14)
    np.testing.assert_allclose(y[4:7], 2 * np.pi * P * float(hb_result.xi0) * np.cos(arg), atol=1e-14)
    assert y[3] == pytest.approx(float(hb_result.theta_x0)) and y[7] == 0.0


def test_bad_options_are_errors(rotor):
    # A stick band for a rotor without friction elements, and a constant step that cannot hold a
    # sticking damper: refused before any work (no harmonic balance, no integration).
    hydraulic = tang_dowell_1986(blade_damper="hydraulic")
    banded = th.ThresholdOptions(integration=ti.IntegrationOptions(t_end=100.0, window=20.0, stick_band=1e-5))
    with pytest.raises(ValueError, match="^stick_band: .*no friction element"):
        th.disturbance_threshold(hydraulic, OMEGA, options=banded)
    stepped = th.ThresholdOptions(integration=ti.IntegrationOptions(t_end=100.0, window=20.0, dt=0.01,
                                                                    max_steps=10_000))
    for call in (lambda: th.disturbance_threshold(rotor, OMEGA, options=stepped),
                 lambda: th.basin_map(rotor, [0.2, 0.3], Omega=OMEGA, options=stepped)):
        with pytest.raises(ValueError, match="^method: a constant step with 'tsit5' cannot hold a sticking"):
            call()
    with pytest.raises(ValueError, match="shape: unknown disturbance shape"):
        th.ThresholdOptions(shape="pitch")
    with pytest.raises(ValueError, match="n_bisect: must be an integer"):
        th.ThresholdOptions(n_bisect=-1)
    with pytest.raises(ValueError, match="upper: the range needs lower < upper"):
        th.ThresholdOptions(lower=0.5, upper=0.2)


# --------------------------------------------------------------------------------------------
# The paper's situation and the bisection (time integration)


@pytest.fixture(scope="module")
def roll_threshold(rotor, hb_result):
    # Range ratio 2.5 and 24 steps: bracket ~5e-8 relative, narrow enough for edge tracking.
    return th.disturbance_threshold(rotor, OMEGA, options=th.ThresholdOptions(lower=0.2, upper=0.5, n_bisect=24, shape="roll",
                                    edge=True), hb_result=hb_result)


@pytest.fixture(scope="module")
def cycle_threshold(rotor, hb_result):
    return th.disturbance_threshold(rotor, OMEGA, options=th.ThresholdOptions(lower=0.15, upper=0.4, n_bisect=24, shape="cycle",
                                    edge=True), hb_result=hb_result)


@pytest.fixture(scope="module")
def smoothed_roll_threshold(rotor, hb_result):
    # The same bisection with the smoothed sign (v_s = 0.01 rad/s); tests/test_sizing_disturbance.py
    # compares the differentiable threshold with it (one kernel for both).
    options = th.ThresholdOptions(lower=0.2, upper=0.5, n_bisect=24, shape="roll", edge=True,
                                  integration=th.SMOOTHED_THRESHOLD_OPTIONS)
    return th.disturbance_threshold(rotor, OMEGA, options=options, hb_result=hb_result)


@pytest.fixture(scope="module")
def checked(rotor, hb_result, roll_threshold, cycle_threshold):
    """One batched solve (exact friction): the paper's three roll disturbances, then 0.5 % either
    side of the roll and of the cycle-shaped thresholds."""
    roll, cycle = th.roll_state(rotor), th.cycle_state(rotor, OMEGA, hb_result)
    r, c = float(roll_threshold.threshold), float(cycle_threshold.threshold)
    sizes = jnp.array([0.25, 0.30, 0.35, 0.995 * r, 1.005 * r, 0.995 * c, 1.005 * c])
    shapes = jnp.stack([roll, roll, roll, roll, roll, cycle, cycle])
    s = jax.vmap(lambda a, y: ti.simulate(rotor, OMEGA, 0.0, y0=a * y, options=OPTIONS))(sizes, shapes)
    return s, np.asarray(th.outcome(s, hb_result.theta_x0))


def test_paper_situation_decay_decay_growth(hb_result, checked):
    # Figs. 11-13, with exact (stick-slip) friction: roll-only disturbances 0.25 and 0.30 decay,
    # 0.35 grows to the large cycle.
    s, code = checked
    np.testing.assert_array_equal(code[:3], [th.OUTCOME_DECAYS, th.OUTCOME_DECAYS, th.OUTCOME_GROWS])
    np.testing.assert_array_equal(np.asarray(s.sign_smoothing), 0.0)
    np.testing.assert_array_equal(np.asarray(s.stick_band), ti.DEFAULT_STICK_BAND)
    # A decay ends with the blades stuck at unequal angles: an unbalanced rotor, so the fuselage
    # keeps a steady response at the rotor frequency (lambda = Omega within the zero-padded FFT's
    # bin, 1 / (4 x 20 s) = 0.0125 Hz, measured to 1e-4; growth ratio 1 to 1e-3; so the blades
    # are stuck, not creeping), small against the threshold cycle: measured
    # A / s = 8.5e-3 and 6.5e-3, far below the outcome rule's decay_fraction = 0.5.
    decayed = slice(0, 2)
    amp = np.asarray(th.fuselage_amplitude(s))[decayed] / float(hb_result.theta_x0)
    assert np.all((amp > 1e-4) & (amp < 2e-2)), amp
    np.testing.assert_allclose(np.asarray(s.lam[decayed]), OMEGA, atol=0.0125)
    np.testing.assert_allclose(np.asarray(s.growth_ratio[decayed]), 1.0, atol=1e-3)
    # The growing one passes the bound early (measured 14.5 s).
    assert int(s.status[2]) == ti.STATUS_UNBOUNDED and float(s.t_final[2]) < 40.0


def test_roll_threshold_brackets_a_change_of_outcome(roll_threshold, checked):
    r = roll_threshold
    assert int(r.status) == th.THRESHOLD_FOUND and int(r.n_undecided) == 0 and int(r.n_failed) == 0
    # Measured 0.32460 with exact friction: between the paper's 0.30 and 0.35.
    assert 0.31 < float(r.threshold) < 0.33
    assert float(r.upper) / float(r.lower) - 1 < 1e-6
    # Checked by direct simulation 0.5 % either side (the bracket itself is only 5e-8 wide).
    np.testing.assert_array_equal(checked[1][3:5], [th.OUTCOME_DECAYS, th.OUTCOME_GROWS])


def test_cycle_threshold_brackets_a_change_of_outcome(cycle_threshold, checked):
    r = cycle_threshold
    assert int(r.status) == th.THRESHOLD_FOUND and int(r.n_undecided) == 0
    np.testing.assert_array_equal(checked[1][5:7], [th.OUTCOME_DECAYS, th.OUTCOME_GROWS])


def test_exact_threshold_is_the_limit_of_the_smoothed_sign(roll_threshold, smoothed_roll_threshold):
    exact, smooth = float(roll_threshold.threshold), float(smoothed_roll_threshold.threshold)
    assert int(smoothed_roll_threshold.status) == th.THRESHOLD_FOUND
    # tanh(v / v_s) differs from sign(v) only at |v| <~ v_s, where the smoothed damper pushes less
    # than its friction limit: a weaker damper, a lower threshold, by an error first order in
    # v_s. The smoothed thresholds at v_s = 0.01 (here: 0.32036) and 0.002 (docs/thresholds.md:
    # 0.3237, +1.0 %) extrapolate linearly to 0.3245 at v_s = 0, 1.3 % above the v_s = 0.01
    # value. Measured: exact 0.32460, +1.32 %. Bounds: above the smoothed value by 0.5-2 % (the
    # ~1 % convergence of v_s = 0.01 at m_db >= 0.02, to a factor 2), and within 1e-3 of the
    # extrapolation (its second-order remainder is a fraction ~0.002 / 0.01 of the 1 % change
    # between the two smoothed values, ~2e-4; the 4-digit v_s = 0.002 value adds 2e-4).
    assert 0.005 < exact / smooth - 1 < 0.02
    extrapolated = smooth + (ROLL_THRESHOLD_VS_0002 - smooth) * 0.01 / (0.01 - 0.002)
    assert abs(exact / extrapolated - 1) < 1e-3
    # The saddle cycle's amplitude, which HB predicts, moves less: measured 0.2450 exact, 0.24408
    # smoothed (+0.4 %; docs/thresholds.md has 0.2465 at v_s = 0.002): within 2 %.
    assert abs(float(roll_threshold.edge_amplitude) / float(smoothed_roll_threshold.edge_amplitude) - 1) < 0.02


def test_thresholds_against_harmonic_balance(hb_result, roll_threshold, cycle_threshold):
    hb_amp = float(hb_result.theta_x0)
    # The disturbance threshold depends on its shape: roll-only +24 % (energy in the fuselage
    # mode, which the gear damps), HB-cycle-shaped -17 % (measured +23.9 % and -16.6 % with exact
    # friction; +22.3 % and -16.3 % with the smoothed sign, v_s = 0.01). The cycle shape is
    # NOT within 10 % of HB here: the HB state at t = 0 is not on the time-domain saddle cycle
    # (whose lag motion has ~20 % higher harmonics from the friction), and a line of scaled
    # states crosses the saddle's stable manifold wherever its shape puts it.
    assert 0.15 < float(roll_threshold.threshold) / hb_amp - 1 < 0.30
    assert -0.25 < float(cycle_threshold.threshold) / hb_amp - 1 < -0.10
    # What harmonic balance predicts is the saddle cycle itself: both bisections end on
    # trajectories that shadow the same unstable cycle (edge tracking), of amplitude 0.245 and
    # 0.243 (roll, cycle), 6.5 % and 7.1 % below the HB cycle -- within HB_AGREEMENT (10 %).
    for r in (roll_threshold, cycle_threshold):
        assert int(r.edge_blocks) >= 3
        assert abs(float(r.edge_amplitude) / hb_amp - 1) < th.HB_AGREEMENT
    assert abs(float(roll_threshold.edge_amplitude) / float(cycle_threshold.edge_amplitude) - 1) < 0.02


def test_no_threshold_in_range_is_flagged(rotor, hb_result):
    r = th.disturbance_threshold(rotor, OMEGA, options=th.ThresholdOptions(lower=0.05, upper=0.2, n_bisect=2), hb_result=hb_result)
    assert int(r.status) == th.THRESHOLD_ALWAYS_DECAYS and np.isnan(float(r.threshold))
    r = th.disturbance_threshold(rotor, OMEGA, options=th.ThresholdOptions(lower=0.4, upper=0.6, n_bisect=2), hb_result=hb_result)
    assert int(r.status) == th.THRESHOLD_ALWAYS_GROWS and np.isnan(float(r.threshold))


# --------------------------------------------------------------------------------------------
# Basin map (vmapped grid) against single simulate calls


@pytest.mark.slow  # compiles the grid kernel and a 2-column bisection (~40 s on 2 cores)
def test_basin_map_equals_single_simulations(rotor):
    disturbances = np.array([0.25, 0.30, 0.35])
    omegas = np.array([1.6, 1.78])
    bm = th.basin_map(rotor, disturbances, Omega=omegas, options=th.ThresholdOptions(n_bisect=24, lower=0.2, upper=0.5, edge=True))
    assert bm.outcome.shape == (3, 2) and bm.threshold.threshold.shape == (2,)
    np.testing.assert_array_equal(np.asarray(bm.outcome[:, 1]), [th.OUTCOME_DECAYS, th.OUTCOME_DECAYS, th.OUTCOME_GROWS])
    for i, j in ((0, 0), (2, 0), (1, 1), (2, 1)):
        s = ti.simulate(rotor, float(omegas[j]), float(disturbances[i]), options=OPTIONS)
        assert int(s.status) == int(bm.status[i, j])
        code = int(th.outcome(s, bm.hb.theta_x0[j]))
        assert code == int(bm.outcome[i, j])
        a, b = float(th.fuselage_amplitude(s)), float(bm.final_amplitude[i, j])
        # A decayed trajectory ends on the stuck rotor's 1/rev response, set by the lag angles at
        # which the blades stuck. The batched grid rounds differently from a single solve, and
        # each sticking decision (|v| < eta = 1e-6 rad/s) moves with the rounding: measured
        # 1.5e-6 relative at 0.30 rad, 1.78 Hz (1e-9 with the smoothed sign). 1e-4 of a ~2e-3 rad
        # response is far from the outcome rule's 0.5 s.
        assert (np.isnan(a) and np.isnan(b)) or abs(a - b) <= 1e-4 * abs(a)
    # At 1.78 Hz the saddle cycle is 6.5 % below HB: harmonic balance applies there.
    assert bool(bm.hb_applies[1]) and abs(float(bm.hb_relative_difference[1])) < th.HB_AGREEMENT
    # the per-column threshold lies between the grid's last decay and first growth
    for j in range(2):
        grows = np.asarray(bm.outcome[:, j]) == th.OUTCOME_GROWS
        t = float(bm.threshold.threshold[j])
        assert np.all(disturbances[grows] > t) and np.all(disturbances[~grows] < t)


# --------------------------------------------------------------------------------------------
# The combined damper (m3)


@pytest.mark.slow  # its own damper law: a new compilation (~60 s on 2 cores)
def test_combined_damper_has_a_threshold():
    # Outside the linear unstable band (2.8 Hz > 2.63 Hz) rest is stable; with d = 0 the combined
    # damper is hydraulic below its knee sqrt(m0/sigma) = 0.35 and pure friction m0 above it,
    # so harmonic balance has a threshold cycle (0.622) like dry friction. A roll-only
    # disturbance decays up to 3 rad there (at high rotor speed the gear takes the roll energy out
    # before it reaches the lag whirl: +214 % at 2.5 Hz with dry friction); the HB-cycle-shaped
    # one has a threshold.
    params = tang_dowell_1986(blade_damper="combined", sigma=0.4, m0=0.05, d=0.0)
    h = th.hb_threshold(params, 2.8)
    assert bool(h.exists) and abs(float(h.theta_x0) / 0.6225 - 1) < 1e-3
    r = th.disturbance_threshold(params, 2.8, options=th.ThresholdOptions(lower=0.2, upper=2.0, n_bisect=8, shape="cycle"), hb_result=h)
    assert int(r.status) == th.THRESHOLD_FOUND
    y_unit = th.cycle_state(params, 2.8, h)
    s = jax.vmap(lambda a: ti.simulate(params, 2.8, 0.0, y0=a * y_unit, options=OPTIONS))(jnp.array([float(r.lower), float(r.upper)]))
    np.testing.assert_array_equal(np.asarray(th.outcome(s, h.theta_x0)), [th.OUTCOME_DECAYS, th.OUTCOME_GROWS])
