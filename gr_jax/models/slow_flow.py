"""Slow flow of the regressing lag whirl: averaged amplitude-and-phase equations (docs/model.md 2, 4, 5).

The harmonic-balance equations (``models.harmonic_balance``) are the fixed points of this flow;
its linearisation there says whether a limit cycle is stable.

Derivation
----------
Time is the paper's: rates in Hz used as angular rates (tau = 2 pi t, t in s), so a slow-flow
eigenvalue mu means amplitude ~ exp(2 pi Re(mu) t), like ``analyses.linear``. N >= 3 identical
blades, linear geometry, psi_k = Omega t + 2 pi k / N, P = Omega - lam.

1. Ansatz with slowly varying complex amplitudes. Every fixed-frame quantity is written
   q(t) = c cos(lam t) + s sin(lam t) = Re(Q e^{i lam t}) with Q = c - i s:

       theta_x = Re(X(t) e^{i lam t}),   X = theta_xc - i theta_xs
       theta_z = Re(Z(t) e^{i lam t}),   Z = theta_zc - i theta_zs          (roll_pitch)
       xi~_k   = Re(-i S*(t) e^{i (P t + 2 pi k / N)}),  S = xi~c - i xi~s

   For constant amplitudes with X real this is the HB ansatz of docs/model.md section 5
   (xi~_k = xi~0 sin(P t + 2 pi k/N + phi0), theta_x = theta_x0 cos lam t), and the cyclic
   multiblade lag coordinates are xi_s(t) = Re(S e^{i lam t}), xi_c(t) = Re(i S e^{i lam t}):
   the regressing whirl only (xi_s - i xi_c = S e^{i lam t} carries no negative frequency).

2. Derivatives. For a linear operator L(d/dt) with real coefficients,
   L(d/dt)(A e^{i w t}) = e^{i w t} L(i w + d/dt) A ~ e^{i w t} [L(i w) A + L'(i w) A'],
   dropping A'' and higher (for x'' this is (-w^2 A + 2 i w A'); the viscous term adds 2 n A').
   A nonlinear damper f(v) acts on v = Re(V e^{i w t}) with the complex velocity amplitude
   V = i w A + A'; its first harmonic is (N(|V|) / |V|) V (N: the describing function, docs/model.md
   section 4), kept to first order in A' like the linear terms. (Dropping A' there would be the
   same order of approximation away from bifurcations, but it breaks the frame invariance
   below: the slow flow would then not have its zero eigenvalue exactly at the HB folds.)

3. Substitution and first harmonic. The fuselage rows are exactly theta_x'' + ... = eps2 xi_s''
   and theta_z'' + ... = -eps3 xi_c'' (the blade sums are multiblade derivatives). In the blade
   rows eps1 theta_x'' sin psi_k and -eps1 theta_z'' cos psi_k have a component at
   e^{i (P t + 2 pi k/N)} (kept: it drives the regressing whirl) and one at (Omega + lam)
   (dropped, as in the HB). Conjugating the blade row and writing it for S (the blade's
   velocity amplitude becomes P S + i S'), with L_b(s) = s^2 + 2 n_b s + nu0^2 Omega^2 + omega_lag^2
   at s = i (lam - Omega), i.e. L_b = K - 2 i n_b P, K = nu0^2 Omega^2 + omega_lag^2 - P^2, and
   c_b(V) = N_b(V) / V, c_g(V) = N_g(V) / V:

       E_b = (K - 2 i n_b P) S + (2 n_b - 2 i P) S' - i c_b(|P S + i S'|) (P S + i S')
             + (eps1/2) [lam^2 (X + i Z) - 2 i lam (X' + i Z')]
       E_x = (P_x^2 - lam^2 + 2 i n_x lam) X + (2 n_x + 2 i lam) X' + c_gx(|i lam X + X'|) (i lam X + X')
             + eps2 (lam^2 S - 2 i lam S')
       E_z = (P_z^2 - lam^2 + 2 i n_z lam) Z + (2 n_z + 2 i lam) Z' + c_gz(|i lam Z + Z'|) (i lam Z + Z')
             - i eps3 (lam^2 S - 2 i lam S')

   and E = 0 is the slow flow, B(q) q' = -F(q) to first order in q'. At q' = 0, with the signed
   D = 2 n_b P + sign(P) N_b(xi~0 |P|) / xi~0 and C_x = 2 n_x lam + sign(lam) N_gx(theta_x0 |lam|)
   / theta_x0 (C_z likewise),

       F_b = (K - i D) S + (eps1/2) lam^2 (X + i Z)
       F_x = (P_x^2 - lam^2 + i C_x) X + eps2 lam^2 S
       F_z = (P_z^2 - lam^2 + i C_z) Z - i eps3 lam^2 S,

   and the linear part of B = dE/dq' is

       B_lin = [[2 n_b - 2 i P,  -i eps1 lam,        eps1 lam      ],
                [-2 i eps2 lam,   2 n_x + 2 i lam,    0             ],
                [-2 eps3 lam,     0,                  2 n_z + 2 i lam]]

   (rows b, x, z: the derivatives of the symbols above with respect to i lam); the dampers add
   real-linear terms in q' (N'(V) along the velocity, N(V)/V across it).

4. Real form. The state is Y = (xi_c, xi_s, theta_xc, theta_xs[, theta_zc, theta_zs]) and the
   residual R(Y) = (Re F_b, -Im F_b, Re F_x, Im F_x[, Re F_z, -Im F_z]); at theta_xs = 0 these
   rows are exactly ``models.harmonic_balance.residual`` at x = (xi_c, xi_s, theta_x0[, theta_zc,
   theta_zs], lam) (the tests check it). So the real slow flow is B_r(Y) Y' = -R(Y), B_r the
   Jacobian of the real form of E with respect to Y' (autodiff), and its fixed points are the
   HB solutions.

5. Phase symmetry and frame invariance. F(e^{i phi} q) = e^{i phi} F(q) (the dampers depend on
   moduli only), so every fixed point comes with a circle of them (a time shift) and the
   Jacobian J = dY'/dY = -B_r^{-1} dR/dY has the zero eigenvalue with eigenvector i q* (real
   form: each (c, s) pair -> (s, -c)). It is removed exactly by deflation: with an orthonormal
   basis [v0 / |v0|, W], J v0 = 0 makes Q^T J Q block upper-triangular, so the other
   eigenvalues are those of W^T J W. A limit cycle is stable when all of these have negative
   real part. Changing the frame frequency lam -> lam + delta is the substitution
   q -> q e^{-i delta t}; the flow is invariant to first order exactly when dR/dlam = B_r v0,
   which holds for every state with the velocity amplitudes of step 2 (tested). It makes the
   HB fold (a null vector of the HB Jacobian in (Y, lam) at fixed phase) a double zero
   eigenvalue of J: the slow-flow stability changes exactly at the folds.

Independent checks (tests/test_slow_flow.py): at the trivial state the slow flow is linear, and
at the HB onset (``analyses.harmonic_balance.hb_onset``) it has a zero eigenvalue exactly; near
it its growth rate approaches the multiblade growth rate of the regressing mode, not exactly:
the slow flow is the first-order expansion about i lam of the regressing-whirl-only linear model
(error O(mu^2)), and that model omits the advancing whirl that the multiblade equations keep
(the ~1 % onset shift of docs/model.md section 6), a difference of order 1e-3 Hz in growth rate at
the preset.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from ..linalg import eigvals
from ..parameters import RotorParams, first_blade
from .harmonic_balance import blade_equivalent_damping, gear_equivalent_damping

#: Names of the real slow-flow state, in order.
ROLL_STATE = ("xi_c", "xi_s", "theta_xc", "theta_xs")
ROLL_PITCH_STATE = ("xi_c", "xi_s", "theta_xc", "theta_xs", "theta_zc", "theta_zs")


def state_names(params: RotorParams) -> tuple[str, ...]:
    """Names of the real slow-flow state Y for this fuselage model."""
    return ROLL_PITCH_STATE if params.pitch else ROLL_STATE


def _safe_abs(z):
    """|z| with a finite (zero) gradient at z = 0 (the double-where guard)."""
    sq = jnp.real(z) ** 2 + jnp.imag(z) ** 2
    positive = sq > 0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, sq, 1.0)), 0.0)


def to_complex(params: RotorParams, Y):
    """Complex amplitudes (S, X, Z) from the real state Y (Z = 0 for the roll fuselage)."""
    Y = jnp.asarray(Y)
    S = Y[..., 0] - 1j * Y[..., 1]
    X = Y[..., 2] - 1j * Y[..., 3]
    Z = Y[..., 4] - 1j * Y[..., 5] if params.pitch else jnp.zeros_like(S)
    return S, X, Z


def to_real(params: RotorParams, S, X, Z=None):
    """Real state Y from complex amplitudes (inverse of ``to_complex``)."""
    parts = [jnp.real(S), -jnp.imag(S), jnp.real(X), -jnp.imag(X)]
    if params.pitch:
        parts += [jnp.real(Z), -jnp.imag(Z)]
    return jnp.stack(parts, axis=-1)


def _blade_c(params: RotorParams, speed):
    """N_b(V) / V of the nonlinear blade damper at velocity amplitude V >= 0 [Hz]."""
    if params.blade_damper == "elastomeric":
        raise ValueError("blade_damper: the slow flow is derived for damper laws of the lag rate; the elastomeric "
                         "damper's stiffness depends on the lag amplitude (not supported here)")
    return blade_equivalent_damping(params, speed, jnp.ones_like(speed))


def complex_equations(params: RotorParams, Omega, lam, S, X, Z, dS, dX, dZ, *, scale=1.0):
    """The first-order averaged equations E(q, q') = B(q) q' + F(q) [Hz^2 x amplitude].

    Omega, lam [Hz]; (S, X, Z): complex amplitudes (module docstring), (dS, dX, dZ) their
    rates (per unit tau; Z, dZ ignored for the roll fuselage). Each nonlinear damper acts on its
    complex velocity amplitude (P S + i S' for the blades, i lam X + X' for the roll gear), so
    that E is exact to first order in the rates. The damper describing functions see amplitudes
    ``scale`` x those given: with amplitudes and rates divided by ``scale`` (> 0) this is
    E(physical) / scale, the amplitude-normalised form. Returns (E_b, E_x, E_z) (E_z = 0 for
    roll).
    """
    P = Omega - lam
    # K = lag_stiffness(params, Omega) - P^2, the spring's omega_lag^2 added last: without a
    # spring the compiled arithmetic rounds as nu0^2 Omega^2 - P^2 did (outputs bit for bit).
    K = (first_blade(params.nu0) * Omega) ** 2 - P * P + first_blade(params.omega_lag)**2
    lam2 = lam * lam
    e1 = 0.5 * first_blade(params.eps1)
    W_b = P * S + 1j * dS
    W_x = 1j * lam * X + dX
    g_x = gear_equivalent_damping(params.m_hx, params.m_dx, scale * _safe_abs(W_x), jnp.ones_like(lam),
                                  params.gear_table, params.s_gx)
    E_b = ((K - 2j * first_blade(params.n_b) * P) * S + (2.0 * first_blade(params.n_b) - 2j * P) * dS
           - 1j * _blade_c(params, scale * _safe_abs(W_b)) * W_b
           + e1 * (lam2 * (X + 1j * Z) - 2j * lam * (dX + 1j * dZ)))
    E_x = ((params.P_x**2 - lam2 + 2j * params.n_x * lam) * X + (2.0 * params.n_x + 2j * lam) * dX + g_x * W_x
           + params.eps2 * (lam2 * S - 2j * lam * dS))
    if params.pitch:
        W_z = 1j * lam * Z + dZ
        g_z = gear_equivalent_damping(params.m_hz, params.m_dz, scale * _safe_abs(W_z), jnp.ones_like(lam),
                                      params.gear_table, params.s_gz)
        E_z = ((params.P_z**2 - lam2 + 2j * params.n_z * lam) * Z + (2.0 * params.n_z + 2j * lam) * dZ + g_z * W_z
               - 1j * params.eps3 * (lam2 * S - 2j * lam * dS))
    else:
        E_z = jnp.zeros_like(E_b)
    return E_b, E_x, E_z


def complex_residual(params: RotorParams, Omega, lam, S, X, Z, *, scale=1.0):
    """(F_b, F_x, F_z) of the module docstring: the equations at constant amplitudes.

    F_b = (K - i D) S + (eps1/2) lam^2 (X + i Z), F_x = (P_x^2 - lam^2 + i C_x) X + eps2 lam^2 S,
    F_z = (P_z^2 - lam^2 + i C_z) Z - i eps3 lam^2 S; ``scale`` as in ``complex_equations``.
    """
    zero = jnp.zeros_like(S)
    return complex_equations(params, Omega, lam, S, X, Z, zero, zero, zero, scale=scale)


def complex_rate_matrix(params: RotorParams, Omega, lam):
    """The linear (viscous) part of B: L'(i lam) of the module docstring, 2 x 2 or 3 x 3 complex.

    This is the whole B at the trivial state for damper laws with zero slope at rest; the
    nonlinear dampers add their N'(V) terms (``rate_matrix``).
    """
    P = Omega - lam
    e1 = first_blade(params.eps1) * lam
    zero = jnp.zeros_like(P * e1) + 0j
    rows = [
        [2.0 * first_blade(params.n_b) - 2j * P, -1j * e1, e1],
        [-2j * params.eps2 * lam, 2.0 * params.n_x + 2j * lam, zero],
        [-2.0 * params.eps3 * lam, zero, 2.0 * params.n_z + 2j * lam],
    ]
    n = 3 if params.pitch else 2
    return jnp.stack([jnp.stack([jnp.asarray(v) + zero for v in row[:n]]) for row in rows[:n]])


def _real_rows(params: RotorParams, F_b, F_x, F_z):
    rows = [jnp.real(F_b), -jnp.imag(F_b), jnp.real(F_x), jnp.imag(F_x)]
    if params.pitch:
        rows += [jnp.real(F_z), -jnp.imag(F_z)]
    return jnp.stack(rows, axis=-1)


def equations(params: RotorParams, Omega, lam, Y, dY, *, scale=1.0):
    """Real form of ``complex_equations``: B_r(Y) dY + R(Y) (to first order in dY)."""
    S, X, Z = to_complex(params, Y)
    dS, dX, dZ = to_complex(params, dY)
    return _real_rows(params, *complex_equations(params, Omega, lam, S, X, Z, dS, dX, dZ, scale=scale))


def residual(params: RotorParams, Omega, lam, Y, *, scale=1.0):
    """Real slow-flow residual R(Y) (rows as ``models.harmonic_balance.residual``).

    params: one RotorParams; Omega, lam [Hz]; Y: real state (``state_names``). At
    theta_xs = 0 this equals the HB residual at (xi_c, xi_s, theta_x0 = theta_xc[, theta_zc,
    theta_zs], lam). ``scale``: see ``complex_equations``.
    """
    Y = jnp.asarray(Y)
    return equations(params, Omega, lam, Y, jnp.zeros_like(Y), scale=scale)


def rate_matrix(params: RotorParams, Omega, lam, Y, *, scale=1.0):
    """Real B_r(Y) with B_r Y' = -R(Y): dE/dY' at Y' = 0 (n x n, n = 4 roll, 6 roll_pitch)."""
    Y = jnp.asarray(Y)
    return jax.jacfwd(lambda dY: equations(params, Omega, lam, Y, dY, scale=scale))(jnp.zeros_like(Y))


@jax.jit
def vector_field(params: RotorParams, Omega, lam, Y, *, scale=1.0):
    """Y' = -B_r(Y)^{-1} R(Y): the slow flow in the frame rotating at lam [state per unit tau]."""
    return -jnp.linalg.solve(rate_matrix(params, Omega, lam, Y, scale=scale),
                             residual(params, Omega, lam, Y, scale=scale))


@jax.jit
def jacobian(params: RotorParams, Omega, lam, Y, *, scale=1.0):
    """dY'/dY of the slow flow at Y (autodiff)."""
    return jax.jacfwd(lambda y: vector_field(params, Omega, lam, y, scale=scale))(jnp.asarray(Y))


def phase_direction(params: RotorParams, Y):
    """Real form of i q: the tangent of the phase-shift circle of fixed points through Y."""
    S, X, Z = to_complex(params, Y)
    return to_real(params, 1j * S, 1j * X, 1j * Z)


class SlowFlowStability(NamedTuple):
    """Stability of a harmonic-balance solution from its slow flow.

    eigenvalues: the n - 1 eigenvalues [Hz] left after removing the phase-shift zero
        eigenvalue, sorted by real part descending (amplitude ~ exp(2 pi Re t), t in s).
    growth_rate: their largest real part [Hz].
    stable: growth_rate < 0.
    """

    eigenvalues: jax.Array
    growth_rate: jax.Array
    stable: jax.Array


def _deflated_eigenvalues(J, v0):
    n = J.shape[0]
    basis = jnp.concatenate([v0[:, None] / jnp.linalg.norm(v0), jnp.eye(n)], axis=1)
    Q, _ = jnp.linalg.qr(basis)
    W = Q[:, 1:n]
    eig = eigvals(W.T @ J @ W)
    order = jnp.lexsort((-jnp.imag(eig), -jnp.real(eig)))
    return eig[order]


def _stability(params, Omega, lam, Y_hat, scale):
    J = jacobian(params, Omega, lam, Y_hat, scale=scale)
    eig = _deflated_eigenvalues(J, phase_direction(params, Y_hat))
    rate = jnp.real(eig[0])
    return SlowFlowStability(eigenvalues=eig, growth_rate=rate, stable=rate < 0)


def _hb_state(params: RotorParams, x):
    """Real slow-flow state and lam from the HB physical unknowns x."""
    x = jnp.asarray(x)
    zero = jnp.zeros_like(x[..., 0])
    parts = [x[..., 0], x[..., 1], x[..., 2], zero]
    if params.pitch:
        parts += [x[..., 3], x[..., 4]]
    return jnp.stack(parts, axis=-1), x[..., -1]


def normalized_state(params: RotorParams, v):
    """(Y_hat, theta_x0, lam) from v = (u, w[, z_c, z_s], theta_x0, lam): Y = theta_x0 Y_hat."""
    v = jnp.asarray(v)
    one, zero = jnp.ones_like(v[..., 0]), jnp.zeros_like(v[..., 0])
    parts = [v[..., 0], v[..., 1], one, zero]
    if params.pitch:
        parts += [v[..., 2], v[..., 3]]
    n = v.shape[-1]
    return jnp.stack(parts, axis=-1), v[..., n - 2], v[..., n - 1]


@jax.jit
def stability(params: RotorParams, Omega, x) -> SlowFlowStability:
    """Slow-flow stability of the HB solution x = (xi_c, xi_s, theta_x0[, theta_zc, theta_zs], lam).

    params: one RotorParams (N >= 3, linear geometry, identical blades); Omega [Hz]; x in the
    physical unknowns of ``models.harmonic_balance`` (theta_x0 > 0). The flow is linearised in
    the frame of the solution's lam and the phase-shift eigenvalue is removed (module docstring).
    """
    Y, lam = _hb_state(params, x)
    return _stability(params, Omega, lam, Y, 1.0)


@jax.jit
def normalized_stability(params: RotorParams, Omega, v) -> SlowFlowStability:
    """As ``stability``, for v = (u, w[, z_c, z_s], theta_x0, lam): lag and pitch divided by theta_x0.

    Well defined at theta_x0 = 0 (the onset), where the phase direction is taken from the
    normalised shape; the Jacobian there is that of the trivial state.
    """
    Y_hat, a, lam = normalized_state(params, v)
    # The flow at Y = a * Y_hat: jacobian in Y_hat coordinates with scale a equals the one in Y
    # (F is homogeneous of degree one apart from the damper amplitudes).
    return _stability(params, Omega, lam, Y_hat, a)


@jax.jit
def trivial_eigenvalues(params: RotorParams, Omega, lam):
    """Eigenvalues [Hz] of the slow flow linearised at the trivial state, in the frame lam.

    With the nonlinear dampers' zero slope at rest (hydraulic laws), these are the first-order
    approximations mu of the regressing-whirl-only linear model's roots s = i lam + mu. Each
    appears twice (with its conjugate) in the real form; sorted by real part descending.
    """
    n = 6 if params.pitch else 4
    J = jacobian(params, Omega, lam, jnp.zeros((n,)))
    eig = eigvals(J)
    order = jnp.lexsort((-jnp.imag(eig), -jnp.real(eig)))
    return eig[order]
