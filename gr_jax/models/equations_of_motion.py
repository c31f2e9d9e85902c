"""Rotating-frame equations of motion: N blades lagging on a rolling (and pitching) fuselage.

MODEL.md sections 2-3, in the scaled lag angle xi~ = kappa xi. State vector, for N blades:

    y = [xi~_0 .. xi~_{N-1}, theta_x, (theta_z), xi~'_0 .. xi~'_{N-1}, theta_x', (theta_z')]

blade k at azimuth psi_k = Omega t + 2 pi k / N. Every geometry is written in one form: the blade
row  xi~_k'' = F_k + eps1 (R_k theta_x'' - Q_k theta_z''),  the fuselage rows
theta_x'' = G_x + (2 eps2/N) sum_k (R_k xi~_k'' + Bx_k),  theta_z'' = G_z - (2 eps3/N) sum_k (Q_k xi~_k'' + Bz_k),
where (R_k, Q_k) are sin/cos of the blade's lag-displaced azimuth in the chosen geometry:

- linear:    R = sin psi, Q = cos psi, Bx = -Omega^2 sin psi xi~ + 2 Omega cos psi xi~'  (Eqs. 1-3)
- quadratic: R = sin psi + cos psi xi~/kappa, Q = cos psi - sin psi xi~/kappa, and the second-order
             terms of A4 (MODEL.md section 3) in Bx
- exact:     R = sin(psi + xi), Q = cos(psi + xi), Bx = kappa (Omega + xi')^2 cos(psi + xi)   (A1-A2)

(physical xi = xi~/kappa). The pitch rows of quadratic and exact geometry are the same
construction for the hub motion along the other axis (the paper writes A1-A2 for roll only).
Substituting the blade rows into the fuselage rows leaves a 2 x 2 (1 x 1 for roll) system for
the fuselage accelerations, solved in closed form: no matrix factorisation in the step.

Time is in seconds: pass ``in_seconds(params)`` and Omega in rad/s.
"""

from __future__ import annotations

import jax.numpy as jnp

from ..parameters import RotorParams
from .dampers import blade_damper_moment, gear_damper_moment


def state_size(params: RotorParams) -> int:
    """Length of the state vector: 2 (N + 1) for roll, 2 (N + 2) for roll and pitch."""
    return 2 * (params.N + 1 + int(params.pitch))


def blade_azimuths(t, omega, N: int):
    """psi_k = Omega t + 2 pi k / N for k = 0..N-1 (Omega in rad/s, t in s)."""
    return omega * t + 2.0 * jnp.pi * jnp.arange(N) / N


def initial_state(params: RotorParams, theta_x0=0.0, theta_z0=0.0, xi0=None):
    """State at rest but for a roll (and pitch) disturbance and optional scaled lag angles xi~."""
    N = params.N
    nq = N + 1 + int(params.pitch)
    y0 = jnp.zeros(2 * nq, dtype=jnp.result_type(float))
    if xi0 is not None:
        y0 = y0.at[:N].set(jnp.broadcast_to(jnp.asarray(xi0, dtype=y0.dtype), (N,)))
    y0 = y0.at[N].set(theta_x0)
    if params.pitch:
        y0 = y0.at[N + 1].set(theta_z0)
    return y0


def geometry_terms(geometry: str, psi, xi, xid, omega, kappa):
    """(R, Q, Bx, Bz) per blade for the chosen geometry (see the module docstring)."""
    s, c = jnp.sin(psi), jnp.cos(psi)
    w2 = omega * omega
    if geometry == "linear":
        R, Q = s, c
        Bx = -w2 * s * xi + 2.0 * omega * c * xid
        Bz = -w2 * c * xi - 2.0 * omega * s * xid
    elif geometry == "quadratic":
        g = xi / kappa
        R = s + c * g
        Q = c - s * g
        Bx = (-w2 * s * xi + 2.0 * omega * c * xid
              + (-2.0 * omega * s * xid * xi + c * (-0.5 * w2 * xi * xi + xid * xid)) / kappa)
        Bz = (-w2 * c * xi - 2.0 * omega * s * xid
              + (0.5 * w2 * s * xi * xi - 2.0 * omega * c * xi * xid - s * xid * xid) / kappa)
    elif geometry == "exact":
        a = psi + xi / kappa
        R, Q = jnp.sin(a), jnp.cos(a)
        w = omega + xid / kappa
        Bx = kappa * w * w * Q
        Bz = -kappa * w * w * R
    else:
        raise ValueError(f"geometry: unknown geometry {geometry!r}")
    return R, Q, Bx, Bz


def accelerations(t, y, params: RotorParams, omega, sign_smoothing=None):
    """Second derivatives (xi~_k'', theta_x'', theta_z'') of the state ``y`` at time ``t``.

    params: in seconds (``in_seconds``); omega: rotor speed [rad/s]; sign_smoothing: None for an
    exact sign() in the dry-friction laws, else the width v_s [rad/s] of tanh(v / v_s).
    Returns an array of length N + 1 (+1 with pitch).
    """
    N = params.N
    pitch = params.pitch
    nq = N + 1 + int(pitch)
    xi, xid = y[:N], y[nq:nq + N]
    th_x, thd_x = y[N], y[nq + N]
    psi = blade_azimuths(t, omega, N)
    R, Q, Bx, Bz = geometry_terms(params.geometry, psi, xi, xid, omega, params.kappa)

    blade_moment = blade_damper_moment(params.blade_damper, xid, params.sigma, params.m_db,
                                       params.m0, params.d, sign_smoothing)
    F = -(2.0 * params.n_b * xid + blade_moment + (params.nu0 * omega) ** 2 * xi)
    G_x = -(2.0 * params.n_x * thd_x + gear_damper_moment(thd_x, params.m_hx, params.m_dx, sign_smoothing)
            + params.P_x**2 * th_x)
    c_x = 2.0 * params.eps2 / N
    a11 = 1.0 - c_x * params.eps1 * jnp.sum(R * R)
    b1 = G_x + c_x * (jnp.sum(R * F) + jnp.sum(Bx))
    if not pitch:
        thdd_x = b1 / a11
        xidd = F + params.eps1 * R * thdd_x
        return jnp.concatenate([xidd, thdd_x[None]])

    th_z, thd_z = y[N + 1], y[nq + N + 1]
    G_z = -(2.0 * params.n_z * thd_z + gear_damper_moment(thd_z, params.m_hz, params.m_dz, sign_smoothing)
            + params.P_z**2 * th_z)
    c_z = 2.0 * params.eps3 / N
    rq = jnp.sum(R * Q)
    a12 = c_x * params.eps1 * rq
    a21 = c_z * params.eps1 * rq
    a22 = 1.0 - c_z * params.eps1 * jnp.sum(Q * Q)
    b2 = G_z - c_z * (jnp.sum(Q * F) + jnp.sum(Bz))
    det = a11 * a22 - a12 * a21
    thdd_x = (b1 * a22 - a12 * b2) / det
    thdd_z = (a11 * b2 - a21 * b1) / det
    xidd = F + params.eps1 * (R * thdd_x - Q * thdd_z)
    return jnp.concatenate([xidd, thdd_x[None], thdd_z[None]])


def rotating_frame_rhs(t, y, params: RotorParams, omega, sign_smoothing=None):
    """dy/dt of the first-order system (seconds, rad/s; see ``accelerations``)."""
    nq = y.shape[0] // 2
    return jnp.concatenate([y[nq:], accelerations(t, y, params, omega, sign_smoothing)])
