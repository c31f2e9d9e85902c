"""Multiblade (Coleman) form of the linear equations (docs/model.md section 6).

For N >= 3 identical blades (blade 0's coefficients stand for all: ``parameters.first_blade``), xi~_k = xi_0 + xi_c cos psi_k + xi_s sin psi_k (+ reactionless modes)
turns the linear rotating-frame equations into constant coefficients. The cyclic pair (xi_s,
xi_c) couples with the fuselage; the collective, differential and higher cyclic modes do not:
each is the isolated rotating blade, xi'' + 2 n_b xi' + (nu0^2 Omega^2 + omega_lag^2) xi = 0
(centrifugal stiffness plus the lag spring: ``lag_stiffness``).

Time unit: the rates of the parameters (Hz) are used as angular rates, so eigenvalues s satisfy
Im s = modal frequency [Hz] and Re s = growth rate [Hz] (amplitude ~ exp(2 pi Re(s) t), t in s).
Every function here works on ``parameters.linear_system(params)``, the linear system: the viscous
coefficients, and the slopes at rest of a damper from test data (docs/model.md section 14).
"""

from __future__ import annotations

import jax.numpy as jnp

from ..parameters import RotorParams, first_blade, linear_system


def lag_stiffness(params: RotorParams, Omega, blade=first_blade):
    """A blade's lag stiffness per unit inertia: centrifugal nu0^2 Omega^2 plus the lag
    spring's omega_lag^2 (docs/model.md section 2); Omega and omega_lag in the same unit.

    blade: which blade's coefficients, a function of a per-blade leaf (..., N): blade 0's
    (``first_blade``, the blade of the identical-blade analyses) unless given."""
    return (blade(params.nu0) * Omega) ** 2 + blade(params.omega_lag) ** 2


def rotating_lag_frequency(params: RotorParams, Omega):
    """The undamped lag frequency of a blade in the rotating frame, sqrt(nu0^2 Omega^2 +
    omega_lag^2), in the unit of Omega. In the fixed frame the cyclic lag modes are at
    Omega - this (regressing; negative below the speed where it equals Omega) and Omega + this
    (progressing)."""
    return jnp.sqrt(lag_stiffness(linear_system(params), Omega))


def coleman_critical_speed(params: RotorParams):
    """The Coleman critical speed [Hz]: where the regressing lag frequency Omega - sqrt(nu0^2
    Omega^2 + omega_lag^2) (``rotating_lag_frequency``) equals the roll frequency P_x.

    Squaring, (1 - nu0^2) Omega^2 - 2 P_x Omega + P_x^2 - omega_lag^2 = 0, whose root with
    Omega > P_x is [P_x + sqrt(nu0^2 P_x^2 + (1 - nu0^2) omega_lag^2)] / (1 - nu0^2) (the other
    root is where the progressing lag frequency Omega + omega_rot equals P_x, which does not
    drive ground resonance). Written here as P_x / (1 - nu0) + omega_lag^2 / (nu0 P_x +
    sqrt(nu0^2 P_x^2 + (1 - nu0^2) omega_lag^2)), the same number without the cancellation,
    and exactly P_x / (1 - nu0) without a spring. nu0 < 1 is assumed: it is clipped at 0.99
    (for nu0 >= 1 without a spring the regressing frequency never reaches P_x).
    """
    params = linear_system(params)
    nu = jnp.minimum(first_blade(params.nu0), 0.99)
    w2 = first_blade(params.omega_lag) ** 2
    below = nu * params.P_x + jnp.sqrt((nu * params.P_x) ** 2 + (1.0 - nu * nu) * w2)
    safe = jnp.where(below > 0, below, 1.0)
    return params.P_x / (1.0 - nu) + jnp.where(below > 0, w2 / safe, 0.0)


def coupled_dofs(params: RotorParams) -> tuple[str, ...]:
    """Names of the coupled multiblade degrees of freedom, in matrix order."""
    return ("xi_s", "xi_c", "theta_x", "theta_z") if params.pitch else ("xi_s", "xi_c", "theta_x")


def coupled_matrices(params: RotorParams, Omega):
    """Mass, damping and stiffness matrices (M, C, K) of the coupled cyclic-fuselage system.

    M q'' + C q' + K q = 0 with q = (xi_s, xi_c, theta_x[, theta_z]); Omega in Hz. The cyclic
    lag stiffness is the blade's (``lag_stiffness``) less the Omega^2 of the transformation to
    the non-rotating frame: nu0^2 Omega^2 + omega_lag^2 - Omega^2.
    """
    params = linear_system(params)
    e1, e2, e3 = first_blade(params.eps1), params.eps2, params.eps3
    nb, W = first_blade(params.n_b), Omega
    # lag_stiffness(params, W) - W^2 with the two Omega^2 terms taken together first: no
    # cancellation for nu0 near 1, and without a spring the same rounding as (nu0^2 - 1) W^2.
    k_lag = (first_blade(params.nu0) ** 2 - 1.0) * W**2 + first_blade(params.omega_lag) ** 2
    zero = jnp.zeros_like(W * e1)
    one = zero + 1.0
    if params.pitch:
        M = jnp.array([[one, zero, -e1, zero], [zero, one, zero, e1], [-e2, zero, one, zero], [zero, e3, zero, one]])
        C = jnp.array([[2 * nb, -2 * W, zero, zero], [2 * W, 2 * nb, zero, zero],
                       [zero, zero, 2 * params.n_x, zero], [zero, zero, zero, 2 * params.n_z]])
        K = jnp.array([[k_lag, -2 * nb * W, zero, zero], [2 * nb * W, k_lag, zero, zero],
                       [zero, zero, params.P_x**2, zero], [zero, zero, zero, params.P_z**2]])
    else:
        M = jnp.array([[one, zero, -e1], [zero, one, zero], [-e2, zero, one]])
        C = jnp.array([[2 * nb, -2 * W, zero], [2 * W, 2 * nb, zero], [zero, zero, 2 * params.n_x]])
        K = jnp.array([[k_lag, -2 * nb * W, zero], [2 * nb * W, k_lag, zero], [zero, zero, params.P_x**2]])
    return M, C, K


def coupled_state_matrix(params: RotorParams, Omega):
    """First-order state matrix A (x' = A x, x = (q, q')) of the coupled system; Omega in Hz."""
    M, C, K = coupled_matrices(params, Omega)
    n = M.shape[0]
    Minv_K = jnp.linalg.solve(M, K)
    Minv_C = jnp.linalg.solve(M, C)
    top = jnp.concatenate([jnp.zeros((n, n)), jnp.eye(n)], axis=1)
    bottom = jnp.concatenate([-Minv_K, -Minv_C], axis=1)
    return jnp.concatenate([top, bottom], axis=0)


def reactionless_eigenvalues(params: RotorParams, Omega):
    """Eigenvalues of one uncoupled (collective / differential / higher cyclic) blade mode [Hz].

    Roots of s^2 + 2 n_b s + nu0^2 Omega^2 + omega_lag^2 = 0 (``lag_stiffness``), complex even
    when overdamped.
    """
    params = linear_system(params)
    nb = first_blade(params.n_b) + 0j
    disc = jnp.sqrt(nb**2 - lag_stiffness(params, Omega) + 0j)
    return jnp.stack([-nb + disc, -nb - disc])
