"""Exact dry friction: the stick-slip model of ``models.stick_slip`` and its integrations.

The held-solve algebra is checked against an independent construction: the mass matrix of the
equations of motion assembled row by row (docs/model.md section 2) and solved densely, with the
stick / slip state of every element found by enumerating all of them and keeping the consistent
one (a friction element held with its holding moment within the limit, or released with the
limit in the direction it then accelerates). The integrations are checked for what sticking
means (a held blade does not move; holding never needs more than the limit), against each other
(adaptive and constant-step RK4 converge to the same trajectory, RK4 at first order) and against
the smoothed law (tanh(v / v_s) converges to the exact one as v_s -> 0).
"""

import itertools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gr_jax.analyses import time_integration as ti
from gr_jax.models.equations_of_motion import blade_terms, gear_terms, rotating_frame_rhs, state_size
from gr_jax.models.stick_slip import StickSlip, friction_elements, stick_slip_accelerations, stick_slip_rhs
from gr_jax.parameters import in_seconds, tang_dowell_1986

OMEGA = 1.78
W = 2.0 * math.pi * OMEGA
BAND = 1e-6


def _rotor(fuselage="roll", geometry="linear", damper="dry_friction", **values):
    values.setdefault("m_db", 0.02)
    if damper == "hydraulic_dry":
        values.setdefault("sigma", 0.4)
    return tang_dowell_1986(blade_damper=damper, fuselage=fuselage, geometry=geometry, **values)


def _dense_solution(params, y, t, band):
    """Accelerations of every angle by enumeration over the stick / slip states of the elements.

    Independent of ``stick_slip``'s held solve and release rounds: the mass matrix is assembled
    from the rows of the equations of motion (blade k: xi~_k'' - eps1 R_k th_x'' + eps1 Q_k th_z''
    = F_k; roll: th_x'' - (2 eps2/N) sum R_k xi~_k'' = G_x + (2 eps2/N) sum Bx_k; pitch: th_z''
    + (2 eps3/N) sum Q_k xi~_k'' = G_z - (2 eps3/N) sum Bz_k), a friction moment lambda_e enters
    its element's right-hand side as -lambda_e, and a held element adds the constraint
    (its acceleration) = 0 with lambda_e unknown. Returns (accelerations, held set).
    """
    p = in_seconds(params)
    N, pitch = p.N, p.pitch
    nq = N + 1 + int(pitch)
    psi = W * t + 2.0 * np.pi * np.arange(N) / N
    xi, xid = y[:N], y[nq:nq + N]
    terms = blade_terms(p, jnp.sin(psi), jnp.cos(psi), jnp.asarray(xi), jnp.asarray(xid), W, friction=False)
    F0, R, Q, Bx, Bz = (np.asarray(v) for v in terms)
    fus = (y[N], y[nq + N], y[N + 1], y[nq + N + 1]) if pitch else (y[N], y[nq + N])
    G_x, G_z = gear_terms(p, *fus, friction=False)
    c_x = 2.0 * float(p.eps2) / N
    eps1 = float(p.eps1[0])
    M = np.eye(nq)
    f = np.zeros(nq)
    M[:N, N] = -eps1 * R
    M[N, :N] = -c_x * R
    f[:N] = F0
    f[N] = float(G_x) + c_x * Bx.sum()
    if pitch:
        c_z = 2.0 * float(p.eps3) / N
        M[:N, N + 1] = eps1 * Q
        M[N + 1, :N] = c_z * Q
        f[N + 1] = float(G_z) - c_z * Bz.sum()
    # Friction elements: (row, rate, limit).
    elements = []
    if params.blade_damper in ("dry_friction", "hydraulic_dry"):
        elements += [(k, xid[k], float(p.m_db[k])) for k in range(N)]
    if float(p.m_dx) > 0:
        elements.append((N, y[nq + N], float(p.m_dx)))
    if pitch and float(p.m_dz) > 0:
        elements.append((N + 1, y[nq + N + 1], float(p.m_dz)))
    in_band = [i for i, (_, v, _) in enumerate(elements) if abs(v) < band]
    found = []
    # Each element in the band: held (0), or released with lambda = +L (1) or -L (2).
    for choice in itertools.product(range(3), repeat=len(in_band)):
        mode = dict(zip(in_band, choice))
        lam = np.zeros(nq)
        held_rows = []
        for i, (row, v, L) in enumerate(elements):
            m = mode.get(i)
            if m is None:
                lam[row] = L * np.sign(v)
            elif m == 0:
                held_rows.append(row)
            else:
                lam[row] = L if m == 1 else -L
        # Unknowns: the nq accelerations and the holding moments of the held rows.
        n_h = len(held_rows)
        A = np.zeros((nq + n_h, nq + n_h))
        b = np.zeros(nq + n_h)
        A[:nq, :nq] = M
        b[:nq] = f - lam
        for j, row in enumerate(held_rows):
            A[row, nq + j] = 1.0  # + lambda_h on the left = - lambda_h on the right
            A[nq + j, row] = 1.0  # the held acceleration is zero
        x = np.linalg.solve(A, b)
        acc, holding = x[:nq], x[nq:]
        ok = True
        for j, row in enumerate(held_rows):
            L = next(L for (r, _, L) in elements if r == row)
            ok &= abs(holding[j]) <= L
        for i, m in mode.items():
            if m in (1, 2):
                row = elements[i][0]
                ok &= (acc[row] > 0) if m == 1 else (acc[row] < 0)
        if ok:
            found.append((acc, tuple(held_rows)))
    assert len(found) == 1, f"{len(found)} consistent stick / slip states"
    return found[0]


def _states(params, rng, n, stuck_fraction=0.5):
    """Random states with a random subset of the friction elements at rate 0 (inside the band)."""
    N = params.N
    nq = N + 1 + int(params.pitch)
    rate_rows = list(range(nq, nq + N)) + [nq + N] + ([nq + N + 1] if params.pitch else [])
    for _ in range(n):
        y = np.concatenate([rng.normal(scale=0.3, size=nq), rng.normal(scale=2.0, size=nq)])
        for r in rate_rows:
            if rng.random() < stuck_fraction:
                y[r] = 0.0
        yield y


@pytest.mark.parametrize("fuselage,geometry,damper,gear", [
    ("roll", "linear", "dry_friction", 0.0),
    ("roll", "exact", "hydraulic_dry", 0.3),
    ("roll_pitch", "quadratic", "dry_friction", 0.3),
    ("roll_pitch", "exact", "hydraulic_dry", 0.0),
])
def test_held_solve_is_the_enumerated_complementarity_solution(fuselage, geometry, damper, gear):
    # Limits comparable to the moments of random states, so that every combination of held and
    # released elements occurs; the held solve must find the one consistent state each time.
    extra = dict(m_dx=gear, m_dz=gear) if fuselage == "roll_pitch" else dict(m_dx=gear)
    params = _rotor(fuselage, geometry, damper, m_db=[0.3, 0.5, 0.8], kappa=2.0, **extra)
    p = in_seconds(params)
    model = StickSlip(friction_elements(params), jnp.asarray(BAND))
    nq = state_size(params) // 2
    rng = np.random.default_rng(3)
    rhs = jax.jit(lambda y: stick_slip_rhs(0.21, y, p, W, model))
    n_held = 0
    for y in _states(params, rng, 150):
        expected, held = _dense_solution(params, y, 0.21, BAND)
        got = np.asarray(rhs(jnp.asarray(y)))[nq:]
        # A dense solve against a closed-form one: roundoff of O(1) accelerations.
        np.testing.assert_allclose(got, expected, rtol=1e-10, atol=1e-10)
        n_held += len(held)
    assert n_held > 50  # the states did exercise holding


@pytest.mark.parametrize("fuselage", ["roll", "roll_pitch"])
@pytest.mark.parametrize("geometry", ["linear", "quadratic", "exact"])
def test_outside_the_band_it_is_the_sign_law(fuselage, geometry):
    # With every friction element's rate outside the band, stick-slip friction is L sign(v): the
    # right-hand side of the plain equations with an exact sign().
    params = _rotor(fuselage, geometry, "hydraulic_dry", m_dx=0.1, m_dz=0.1 if fuselage == "roll_pitch" else 0.0)
    p = in_seconds(params)
    model = StickSlip(friction_elements(params), jnp.asarray(BAND))
    ys = jnp.asarray(np.random.default_rng(5).normal(size=(20, state_size(params))))
    exact = jax.jit(jax.vmap(lambda y: stick_slip_rhs(0.4, y, p, W, model)))(ys)
    plain = jax.jit(jax.vmap(lambda y: rotating_frame_rhs(0.4, y, p, W)))(ys)
    np.testing.assert_allclose(exact, plain, rtol=1e-13, atol=1e-13)


def test_holding_moments_stay_within_the_limit():
    # Component form, batch of states: every held element's friction moment is within its limit,
    # every slipping one's is the limit, and held accelerations are zero.
    params = _rotor("roll_pitch", "linear", "dry_friction", m_db=0.5, m_dx=0.3, m_dz=0.3)
    p = in_seconds(params)
    model = StickSlip(friction_elements(params), jnp.asarray(BAND))
    rng = np.random.default_rng(11)
    ys = np.stack(list(_states(params, rng, 400)))
    N, nq = params.N, state_size(params) // 2
    psi = W * 0.3 + 2.0 * np.pi * np.arange(N) / N
    xidd, fdd, state = stick_slip_accelerations(
        p, [jnp.full(400, np.sin(a)) for a in psi], [jnp.full(400, np.cos(a)) for a in psi],
        [ys[:, k] for k in range(N)], [ys[:, nq + k] for k in range(N)],
        (ys[:, N], ys[:, nq + N], ys[:, N + 1], ys[:, nq + N + 1]), W, model)
    limits = [float(p.m_db[k]) for k in range(N)] + [float(p.m_dx), float(p.m_dz)]
    helds = list(state.blades_held) + [state.x_held, state.z_held]
    moments = list(state.blades_moment) + [state.x_moment, state.z_moment]
    accelerations = list(xidd) + list(fdd)
    for held, moment, acc, L in zip(helds, moments, accelerations, limits):
        held, moment, acc = np.asarray(held), np.asarray(moment), np.asarray(acc)
        assert held.any() and (~held).any()
        assert np.all(np.abs(moment[held]) <= L * (1 + 1e-12))
        np.testing.assert_allclose(np.abs(moment[~held]), L, rtol=1e-12)
        assert np.all(acc[held] == 0.0)


# --------------------------------------------------------------------------------------------
# Integrations


DECAYING, GROWING = 0.1, 0.4  # roll disturbances below and above the threshold at m_db = 0.02


def _history(options, theta_x0, ts, params=None):
    params = _rotor() if params is None else params
    return ti.simulate_history(params, OMEGA, jnp.asarray(ts), theta_x0, options=options)


def test_a_stuck_blade_does_not_move():
    # From a small disturbance the blades stick for good (the fuselage keeps a small 1/rev
    # response to the unequal stuck lags): over the last 10 s each lag angle is constant -- its
    # position rate is zero while held; the samples differ by the interpolant's rounding at most
    # (a few ulp of xi~) -- with the adaptive integrator and with RK4, where smoothed blades creep.
    ts = np.linspace(120.0, 130.0, 201)
    for options in (ti.IntegrationOptions(), ti.IntegrationOptions(method="rk4", dt=0.005)):
        h = _history(options, DECAYING, ts)
        assert int(h.status) == 0
        xi = np.asarray(h.xi)
        assert np.all(np.ptp(xi, axis=0) <= 4 * np.spacing(np.max(np.abs(xi), axis=0)))
        assert np.ptp(np.asarray(h.theta_x)) > 1e-4  # the fuselage still moves
    smoothed = _history(ti.IntegrationOptions(sign_smoothing=0.01), DECAYING, ts)
    assert np.all(np.ptp(np.asarray(smoothed.xi), axis=0) > 1e-12)


def test_rk4_converges_to_the_adaptive_trajectory():
    # A stick-slip transient to t = 20 s from a small disturbance (the blades slip, stick, break
    # away and stick for good), against an adaptive reference at rtol 1e-11 that resolves each
    # transition by step rejection. RK4 captures a stick at the end of the step in which the
    # lag rate changes sign: an O(dt) error per stick, so the convergence is at least first
    # order (measured 1.5 over dt = 4 ms .. 0.5 ms: the stick errors partly cancel); where a
    # blade sticks is a discrete event, so single halvings are not monotone, and the order is
    # fitted over three.
    ts = np.array([20.0])
    reference = np.asarray(_history(ti.IntegrationOptions(rtol=1e-11, atol=1e-13, max_steps=400_000), DECAYING,
                                    ts).ys[-1])
    dts = [0.004, 0.002, 0.001, 0.0005]
    errors = []
    for dt in dts:
        options = ti.IntegrationOptions(method="rk4", dt=dt, t_end=20.0, window=10.0)
        errors.append(np.max(np.abs(np.asarray(_history(options, DECAYING, ts).ys[-1]) - reference)))
    order = np.polyfit(np.log(dts), np.log(errors), 1)[0]
    assert order > 0.8, (errors, order)
    assert errors[-1] < 0.02 * np.max(np.abs(reference)), errors


def test_adaptive_tolerance_converges():
    # The adaptive integration converges with its tolerance through every stick and break-away:
    # the t = 20 s state of the transient above moves by ~1e-4 (rtol 1e-6) and ~2e-6 (rtol 1e-8)
    # of its size against rtol 1e-11 (measured; where a blade sticks is a discrete event, so the
    # loose tolerance's error varies by a few times with roundoff-level changes of the equations).
    ts = np.array([20.0])
    states = [np.asarray(_history(ti.IntegrationOptions(rtol=r, atol=r / 100, max_steps=400_000), DECAYING,
                                  ts).ys[-1]) for r in (1e-6, 1e-8, 1e-11)]
    scale = np.max(np.abs(states[2]))
    assert np.max(np.abs(states[0] - states[2])) < 1e-3 * scale
    assert np.max(np.abs(states[1] - states[2])) < 2e-5 * scale


def test_smoothed_friction_converges_to_the_exact_law():
    # tanh(v / v_s) -> stick and slip as v_s -> 0: the state at t = 20 s on the way to the large
    # cycle (the blades slip, stick and break away) approaches the exact trajectory about in
    # proportion to v_s (measured 2.3e-2, 3.4e-3, 4.3e-4 relative for v_s = 1e-2, 1e-3, 1e-4 rad/s:
    # the smoothed law creeps at ~v_s where the exact one holds).
    ts = np.array([20.0])
    exact = np.asarray(_history(ti.IntegrationOptions(), GROWING, ts).ys[-1])
    scale = np.max(np.abs(exact))
    differences = []
    for v_s in (1e-2, 1e-3, 1e-4):
        smoothed = _history(ti.IntegrationOptions(sign_smoothing=v_s), GROWING, ts)
        differences.append(np.max(np.abs(np.asarray(smoothed.ys[-1]) - exact)) / scale)
    assert differences[0] > 4 * differences[1] > 16 * differences[2], differences
    assert differences[2] < 1e-3


def test_a_batch_in_different_stick_states_equals_single_trajectories():
    # One vmapped RK4 solve over disturbances that decay (blades stuck) and grow (blades
    # slipping), and per-blade friction limits: each trajectory equals its own solve.
    params = _rotor(m_db=[0.018, 0.02, 0.022])
    options = ti.IntegrationOptions(method="rk4", dt=0.005, t_end=60.0, window=20.0)
    sizes = jnp.asarray([0.1, 0.2, 0.4, 0.6])
    batch = ti.simulate(params, OMEGA, sizes, options=options)
    for i, a in enumerate(np.asarray(sizes)):
        single = ti.simulate(params, OMEGA, float(a), options=options)
        # The same arithmetic on a batch and on one trajectory: equal to rounding.
        np.testing.assert_allclose(batch.theta_x_amplitude[i], single.theta_x_amplitude, rtol=1e-9)
        np.testing.assert_allclose(batch.lag_amplitude[i], single.lag_amplitude, rtol=1e-9)
    amplitudes = np.asarray(batch.theta_x_amplitude)
    assert amplitudes[0] < 0.01 < 1.0 < amplitudes[-1]


def test_friction_options_that_do_not_apply_are_errors():
    with pytest.raises(ValueError, match="^stick_band: applies to friction dampers"):
        ti.simulate(tang_dowell_1986(), OMEGA, 0.1, options=ti.IntegrationOptions(stick_band=1e-5))
    with pytest.raises(ValueError, match="^stick_band: .*sign_smoothing"):
        ti.IntegrationOptions(stick_band=1e-5, sign_smoothing=0.01)
    with pytest.raises(ValueError, match="^method: a constant step with 'tsit5'"):
        ti.simulate(_rotor(), OMEGA, 0.1, options=ti.IntegrationOptions(dt=0.01))
    # Gear friction alone makes friction elements: the option applies.
    gear = tang_dowell_1986(blade_damper="viscous", m_dx=0.02)
    assert friction_elements(gear).gear_x and not friction_elements(gear).blades
    ti.IntegrationOptions(stick_band=1e-5).check_friction(gear)
