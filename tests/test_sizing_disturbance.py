"""Differentiable roll-disturbance threshold (gr_jax.sizing.disturbance) and its exact check.

The rotor: the preset with dry friction in the blades (sigma = 0, gear m_hx = 0.5), m_db = 0.025,
at the paper's 1.78 Hz, with ``DISTURBANCE_OPTIONS`` (Tsit5, constant dt = 0.01 s, horizon
T = 40 s, smoothed sign v_s = 0.01 rad/s: the gradient surrogate). One compiled value-and-gradient
kernel (scalar omega, differentiable in m_db, m_hx, omega, lower and upper) serves the gradient,
agreement and no-bracket tests; the vmap test compiles the batched search once more. The exact
model (stick-slip friction, ``sizing.checks.exact_threshold_check``) judges the optimum of
``sweeps/size_mdb_disturbance.yaml`` before and after the sizing run's correction on it (the
optimiser itself is not run here); its bisection kernel (one column) is the one of
tests/test_thresholds.py's range tests.
"""

from __future__ import annotations

import h5py
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gr_jax.analyses import thresholds as th
from gr_jax.analyses import time_integration as ti
from gr_jax.parameters import tang_dowell_1986
from gr_jax.sizing import checks, driver
from gr_jax.sizing import disturbance as dist
from gr_jax.storage.sizing_file import read_sizing_file, write_sizing_file

OMEGA = 1.78
M_DB = 0.025
M_HX = 0.5
ROTOR = tang_dowell_1986(blade_damper="dry_friction", m_db=M_DB)


def _threshold(x, lower, upper):
    """Threshold and status at x = (m_db, m_hx, omega)."""
    params = ROTOR.replace(m_db=x[0], m_hx=x[1])
    r = dist.roll_disturbance_threshold(params, x[2], lower=lower, upper=upper)
    return r.threshold, r.status


_value_and_grad = jax.jit(jax.value_and_grad(_threshold, argnums=(0, 1, 2), has_aux=True))


def _at(m_db=M_DB, m_hx=M_HX, omega=OMEGA, lower=0.05, upper=2.0):
    (value, status), grads = _value_and_grad(jnp.array([m_db, m_hx, omega]), jnp.asarray(lower), jnp.asarray(upper))
    return float(value), int(status), grads


@pytest.fixture(scope="module")
def center():
    return _at()


def test_gradient_matches_central_differences(center):
    value, status, (g_x, g_lower, g_upper) = center
    assert status == dist.STATUS_FOUND
    assert 0.31 < value < 0.33
    assert float(g_lower) == 0.0 and float(g_upper) == 0.0  # an interior root does not move with the range
    # Central differences with a relative step 1e-4: truncation ~(1e-4)^2 = 1e-8 relative; each
    # value is converged to xtol = 1e-13 relative (and F is smooth to ~1e-15 here, see the module
    # docstring), which contributes ~1e-9 to the quotient. The implicit gradient is the exact
    # derivative of the discrete constant-step solve, so 1e-5 leaves a margin of >1000 on both.
    # The range only sets where the search starts (the root is interior): a narrow one saves a round.
    for k, (name, x0) in enumerate((("m_db", M_DB), ("m_hx", M_HX))):
        h = 1e-4 * x0
        plus = _at(**{name: x0 + h}, lower=0.30, upper=0.34)
        minus = _at(**{name: x0 - h}, lower=0.30, upper=0.34)
        assert plus[1] == minus[1] == dist.STATUS_FOUND
        fd = (plus[0] - minus[0]) / (2 * h)
        assert abs(float(g_x[k]) / fd - 1) < 1e-5, (name, float(g_x[k]), fd)
    # The threshold rises with blade friction (stronger friction holds a larger cycle) and with gear damping.
    assert float(g_x[0]) > 0 and float(g_x[1]) > 0
    assert np.isfinite(float(g_x[2]))


def test_agrees_with_the_adaptive_bisection(center):
    # The independent estimate on the same (smoothed-sign) model: bisection on adaptive (rtol
    # 1e-8) integration over 100 s with the outcome rule; these arguments are those of
    # tests/test_thresholds.py, so the suite compiles that kernel once. Bracket width 5.5e-8
    # relative; measured 0.32036127. (The exact friction model is further off, +1.3 % here: the
    # tests below.)
    hb = th.hb_threshold(ROTOR, OMEGA)
    options = th.ThresholdOptions(lower=0.2, upper=0.5, n_bisect=24, shape="roll", edge=True,
                                  integration=th.SMOOTHED_THRESHOLD_OPTIONS)
    r = th.disturbance_threshold(ROTOR, OMEGA, options=options, hb_result=hb)
    assert int(r.status) == th.THRESHOLD_FOUND
    # The constant step dt = 0.01 s is the dominant difference: a_T moves by -4.3e-5 relative from
    # dt = 0.01 to 0.0025 here, and dt = 0.0025 agrees with the bisection to 1e-7; the horizon
    # T = 40 s adds ~1e-9, the bracket 5.5e-8. 1e-4 is about twice the expected difference.
    assert abs(center[0] / float(r.threshold) - 1) < 1e-4
    assert center[0] < float(r.threshold)  # the sign of the dt error (measured)


def test_vmap_over_operating_points_equals_a_loop(center):
    # Per-point ranges around the thresholds (0.320 and 0.376): fewer rounds, and lower / upper
    # are batched along with omega.
    omega = jnp.array([OMEGA, 2.0])
    r = dist.roll_disturbance_threshold(ROTOR, omega, lower=jnp.array([0.05, 0.3]), upper=jnp.array([2.0, 0.45]))
    loop = [center[0], _at(omega=2.0, lower=0.3, upper=0.45)[0]]
    np.testing.assert_array_equal(np.asarray(r.status), [dist.STATUS_FOUND] * 2)
    # The batched solves may round differently from the single ones; F is smooth to ~1e-15 and
    # each value converged to xtol = 1e-13, so agreement to 1e-12 relative.
    np.testing.assert_allclose(np.asarray(r.threshold), loop, rtol=1e-12)
    assert float(r.threshold[1]) > float(r.threshold[0])  # docs/thresholds.md: 0.376 at 2.0 Hz
    assert np.all(np.asarray(r.bracket_upper) / np.asarray(r.bracket_lower) - 1 <= 1e-13)


def test_no_bracket_gives_the_range_end_and_zero_gradients():
    # Below the threshold throughout [0.05, 0.2]: every size decays.
    value, status, (g_x, g_lower, g_upper) = _at(lower=0.05, upper=0.2)
    assert status == dist.STATUS_ALWAYS_DECAYS and value == 0.2
    np.testing.assert_array_equal(np.asarray(g_x), 0.0)
    assert float(g_lower) == 0.0 and float(g_upper) == 1.0
    # Above it throughout [0.4, 0.6]: every size grows.
    value, status, (g_x, g_lower, g_upper) = _at(lower=0.4, upper=0.6)
    assert status == dist.STATUS_ALWAYS_GROWS and value == 0.4
    np.testing.assert_array_equal(np.asarray(g_x), 0.0)
    assert float(g_lower) == 1.0 and float(g_upper) == 0.0
    # A non-finite input: FAILED, NaN value, but finite (zero) gradients.
    value, status, (g_x, g_lower, g_upper) = _at(omega=float("nan"))
    assert status == dist.STATUS_FAILED and np.isnan(value)
    np.testing.assert_array_equal(np.asarray(g_x), 0.0)
    # Too stiff for the step (dt lambda > STIFFNESS_LIMIT): FAILED rather than an unstable solve.
    value, status, (g_x, _, _) = _at(m_db=0.08)
    assert status == dist.STATUS_FAILED and np.all(np.isfinite(np.asarray(g_x)))


def test_options_and_inputs_are_checked():
    with pytest.raises(ValueError, match="constant step"):
        dist.roll_disturbance_threshold(ROTOR, OMEGA, options=ti.IntegrationOptions(sign_smoothing=0.01))
    with pytest.raises(ValueError, match="smoothed sign"):
        dist.roll_disturbance_threshold(ROTOR, OMEGA, options=ti.IntegrationOptions(dt=0.01, max_steps=20_000))
    with pytest.raises(ValueError, match="lower < upper"):
        dist.roll_disturbance_threshold(ROTOR, OMEGA, lower=0.5, upper=0.2)
    with pytest.raises(ValueError, match="1-D"):
        dist.roll_disturbance_threshold(ROTOR, jnp.ones((2, 2)))
    # m_db = 0.025, dt = 0.01, v_s = 0.01: dt lambda = 0.01 (2 pi)^2 0.025 / (0.01 (1 - 0.244)) = 1.31.
    np.testing.assert_allclose(float(dist.stiffness(ROTOR, dist.DISTURBANCE_OPTIONS)),
                               (2 * np.pi) ** 2 * 0.025 / (1 - 0.244), rtol=1e-12)


# --------------------------------------------------------------------------------------------
# The surrogate against the exact friction model (the sizing run's check)

#: The smallest m_db with surrogate a_T(1.78 Hz) >= 0.3 (``sweeps/size_mdb_disturbance.yaml``
#: solved with the surrogate alone, optimiser tol 1e-6) and the optimum after the driver's
#: correction on the exact model (measured with ``gr-jax size``).
SURROGATE_OPTIMUM = 0.0239695
CORRECTED_OPTIMUM = 0.0237322


@pytest.fixture(scope="module")
def exact_at_optima():
    """``checks.exact_threshold_check`` at both optima (one compiled bisection kernel)."""
    return [checks.exact_threshold_check(ROTOR, {"m_db": m}, [OMEGA], ("min", 0.3), disturbance={"lower": 0.05, "upper": 2.0})
            for m in (SURROGATE_OPTIMUM, CORRECTED_OPTIMUM)]


def test_exact_check_at_the_known_optimum(exact_at_optima):
    at_surrogate, at_corrected = exact_at_optima
    for e in exact_at_optima:
        assert e["friction"] == {"friction": "stick_slip", "stick_band": ti.DEFAULT_STICK_BAND, "method": "tsit5",
                                 "rtol": 1e-8, "t_end": 100.0}
        assert e["surrogate_friction"] == {"friction": "smoothed", "sign_smoothing": 0.01, "method": "tsit5",
                                           "dt": 0.01, "t_end": 40.0}
        assert e["threshold_status"].tolist() == [th.THRESHOLD_FOUND] and e["n_bisect"] == checks.EXACT_BISECT
        # 24 halvings of [0.05, 2]: a bracket 40^(2^-24) - 1 = 2.2e-7 wide.
        assert e["upper"][0] / e["lower"][0] - 1 < 2.3e-7
    # The surrogate optimum sits on the surrogate constraint (to the optimiser's tol 1e-6 on the
    # scaled constraint, and the 7-digit design).
    assert abs(at_surrogate["surrogate"] / 0.3 - 1) < 1e-5
    # With exact friction its threshold is higher (measured 0.30488, +1.63 %): the smoothed
    # damper is the weaker one at this m_db (tests/test_thresholds.py: +1.3 % at m_db = 0.025,
    # and the module docstring of sizing.disturbance: +2.9 % at 0.02). The constraint holds, but
    # not tightly (beyond EXACT_TOLERANCE = 0.2 %): the driver corrects this optimum.
    assert at_surrogate["holds"] and not at_surrogate["tight"]
    assert 0.013 < at_surrogate["margin"] < 0.02
    assert at_surrogate["value"] == at_surrogate["threshold"][0] and at_surrogate["ratio"] == at_surrogate["value"] / 0.3
    # The corrected optimum: the exact threshold within [0.3, 0.3 (1 + EXACT_TOLERANCE)]
    # (measured 0.300439, margin +0.15 %), the surrogate 1.5 % below the limit there.
    assert at_corrected["holds"] and at_corrected["tight"]
    assert 0.0 <= at_corrected["margin"] <= checks.EXACT_TOLERANCE
    assert 0.98 < at_corrected["surrogate"] / 0.3 < 0.99


def test_the_surrogate_gradient_predicts_the_exact_slope(exact_at_optima):
    # The correction's premise: the surrogate's offset from the exact model is locally constant,
    # so the surrogate's gradient carries the exact threshold. The exact slope between the two
    # optima (0.2 % apart in threshold) against the implicit gradient of the surrogate between them.
    exact = [e["value"] for e in exact_at_optima]
    slope = (exact[0] - exact[1]) / (SURROGATE_OPTIMUM - CORRECTED_OPTIMUM)
    grads = [float(_at(m_db=m, lower=0.28, upper=0.31)[2][0][0]) for m in (SURROGATE_OPTIMUM, CORRECTED_OPTIMUM)]
    # Measured: exact 18.75 rad per unit m_db, surrogate 19.41 and 19.26 at the two ends (-3 %).
    # The offset is not quite constant: the smoothing error falls from +2.9 % of the threshold at
    # m_db = 0.02 to +1.3 % at 0.025 (module docstring of sizing.disturbance), i.e. by ~0.3 x
    # 0.016 / 0.005 ~ 1 rad per unit m_db, 5 % of the slope; 10 % is twice that.
    assert abs(slope / np.mean(grads) - 1) < 0.1, (slope, grads)


def test_the_correction_lands_on_the_corrected_optimum(exact_at_optima):
    at_surrogate, at_corrected = exact_at_optima
    # At the surrogate optimum (constraint binding) the exact threshold is 1.6 % above the limit:
    # the surrogate constraint gets the limit a_s + (0.3 (1 + EXACT_TOLERANCE / 2) - a_e).
    target = driver.correction_target("min", 0.3)
    np.testing.assert_allclose(target, 0.3 * (1 + checks.EXACT_TOLERANCE / 2), rtol=1e-15)
    shifted = driver.exact_correction_limit(at_surrogate, at_surrogate["surrogate"], active=True)
    np.testing.assert_allclose(shifted, at_surrogate["surrogate"] + target - at_surrogate["value"], rtol=1e-15)
    # The corrected optimum (recorded by the sizing run, which re-solved the surrogate problem
    # with that limit to tol 1e-6) is where the surrogate meets it, and no further correction is
    # due there: the exact threshold is inside the band.
    assert abs(at_corrected["surrogate"] / shifted - 1) < 1e-5
    assert driver.exact_correction_limit(at_corrected, at_corrected["surrogate"], active=True) is None
    # A violation moves the limit up by the shortfall; a slack constraint is left alone while it
    # holds; a non-finite exact value (a solve failed) cannot be corrected.
    violated = {**at_surrogate, "value": 0.29, "holds": False, "tight": False}
    np.testing.assert_allclose(driver.exact_correction_limit(violated, 0.3, active=False), 0.3 + target - 0.29,
                               rtol=1e-15)
    assert driver.exact_correction_limit(at_surrogate, at_surrogate["surrogate"], active=False) is None
    failed = {**violated, "value": -np.inf}
    assert driver.exact_correction_limit(failed, 0.3, active=True) is None


def test_the_record_names_the_friction_models(exact_at_optima, tmp_path):
    # The datasets the sizing run writes for the threshold: the optimiser's (surrogate) numbers
    # and the exact check, each with the friction model that gave it.
    e = {**exact_at_optima[0], "corrections": [], "surrogate_limit": 0.3}
    quantities = {"size": SURROGATE_OPTIMUM, "disturbance_threshold": 0.3, "disturbance_threshold_exact": 0.3}
    tree = {"sizing": {"optimum": driver._quantity_datasets(quantities),
                       "check": {"exact_threshold": driver._exact_group(e)}}}
    path = str(tmp_path / "record.h5")
    write_sizing_file(path, tree, config="", config_hash="", version="test")
    s = read_sizing_file(path)["sizing"]
    a = s["check"]["exact_threshold"]["@attrs"]
    assert a["friction"] == "stick_slip" and a["stick_band"] == ti.DEFAULT_STICK_BAND and a["method"] == "tsit5"
    assert a["holds"] and not a["tight"] and a["value"] == e["value"] and a["surrogate"] == e["surrogate"]
    assert a["surrogate_friction"] == e["surrogate_friction"] and a["n_bisect"] == checks.EXACT_BISECT
    with h5py.File(path) as f:
        g = f["sizing"]
        for name in ("threshold", "threshold_status", "bracket_lower", "bracket_upper"):
            assert g["check/exact_threshold"][name].attrs["friction"] == "stick_slip"
            assert g["check/exact_threshold"][name].attrs["stick_band"] == ti.DEFAULT_STICK_BAND
        for name in ("check/exact_threshold/surrogate_threshold", "optimum/disturbance_threshold",
                     "optimum/disturbance_threshold_exact"):
            assert g[name].attrs["friction"] == "smoothed" and g[name].attrs["sign_smoothing"] == 0.01
        assert "friction" not in g["optimum/size"].attrs
        np.testing.assert_array_equal(g["check/exact_threshold/threshold"][()], e["threshold"])


@pytest.mark.slow  # compiles the gradient of the batched search (~25 s on 2 cores)
def test_gradient_under_vmap_equals_a_loop_and_omega_differences(center):
    omega = jnp.array([OMEGA, 2.0])
    lower, upper = jnp.array([0.3, 0.3]), jnp.array([0.34, 0.45])

    def total(x, w):
        params = ROTOR.replace(m_db=x[0], m_hx=x[1])
        return jnp.sum(dist.roll_disturbance_threshold(params, w, lower=lower, upper=upper).threshold)

    g_x, g_w = jax.jit(jax.grad(total, argnums=(0, 1)))(jnp.array([M_DB, M_HX]), omega)
    at_2 = _at(omega=2.0, lower=0.3, upper=0.45)
    loop_x = np.asarray(center[2][0][:2]) + np.asarray(at_2[2][0][:2])
    loop_w = [float(center[2][0][2]), float(at_2[2][0][2])]
    # The same implicit gradient per point, batched: agreement to rounding (values to 1e-13).
    np.testing.assert_allclose(np.asarray(g_x), loop_x, rtol=1e-9)
    np.testing.assert_allclose(np.asarray(g_w), loop_w, rtol=1e-9)
    # d threshold / d omega against central differences. The finite-horizon threshold has fine
    # structure in omega (the phase of the rotor at T moves by 2 pi T = 250 rad per Hz): the
    # central-difference error is measured to be 2.4e4 h^2 relative (2.4e-6 at h = 1e-5 Hz,
    # 2.5e-8 at 1e-6 Hz), so the step is h = 1e-6 Hz: truncation 2.5e-8, and the values' 1e-13
    # convergence contributes 5e-8 to the quotient, both far below 1e-5.
    h = 1e-6
    r = dist.roll_disturbance_threshold(ROTOR, jnp.array([OMEGA + h, OMEGA - h]), lower=0.3, upper=0.34)
    fd = (float(r.threshold[0]) - float(r.threshold[1])) / (2 * h)
    assert abs(loop_w[0] / fd - 1) < 1e-5
