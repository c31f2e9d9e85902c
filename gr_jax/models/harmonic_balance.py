"""Harmonic-balance equations of the regressing lag whirl (docs/model.md section 5, the paper's Eq. 7).

Ansatz (N >= 3 identical blades, linear geometry, every rate in Hz):

    xi~_k   = xi~0 sin((Omega - lam) t + 2 pi k / N + phi0),   xi~c = xi~0 cos phi0, xi~s = xi~0 sin phi0
    theta_x = theta_x0 cos(lam t)
    theta_z = theta_zc cos(lam t) + theta_zs sin(lam t)          (roll_pitch only)

With P = Omega - lam, K = nu0^2 Omega^2 + omega_lag^2 - P^2 (``multiblade.lag_stiffness`` less
P^2: centrifugal stiffness plus the lag spring), D = 2 n_b P + N_b(xi~0 P) / xi~0 and
C_z = 2 n_z lam + N_gz(theta_z0 lam) / theta_z0 (N_b, N_g: describing functions, docs/model.md
section 4), balancing the first harmonics gives

    K xi~c - D xi~s + (1/2) eps1 lam^2 (theta_x0 + theta_zs) = 0
    K xi~s + D xi~c - (1/2) eps1 lam^2 theta_zc             = 0
    (P_x^2 - lam^2) theta_x0 + eps2 lam^2 xi~c              = 0
    2 n_x lam theta_x0 + N_gx(theta_x0 lam) - eps2 lam^2 xi~s = 0
    (P_z^2 - lam^2) theta_zc + C_z theta_zs - eps3 lam^2 xi~s = 0   (roll_pitch only)
    (P_z^2 - lam^2) theta_zs - C_z theta_zc + eps3 lam^2 xi~c = 0   (roll_pitch only)

(re-derived here from docs/model.md section 2: the regressing component of the hub excitation is
(1/2) lam^2 theta_x0 sin((Omega - lam) t + 2 pi k/N), and the blade sums give the fuselage forcing
-eps2 lam^2 xi~0 cos(lam t - phi0)). The damper terms use the signed forms, V = xi~0 |P| and
sign(P) N_b(V) / xi~0, which equal the ones above for 0 < lam < Omega (the only physical range,
which the solver enforces) and keep the residual an honest balance elsewhere.

Two forms of the unknowns:

- physical: ``x = (xi_c, xi_s, theta_x0, [theta_zc, theta_zs,] lam)`` -> ``residual``;
- amplitude-normalised: ``y = (u, w, [z_c, z_s,] log_theta_x0, lam)`` with xi~c = theta_x0 u,
  xi~s = theta_x0 w, theta_zc = theta_x0 z_c, theta_zs = theta_x0 z_s, and the residual divided by
  theta_x0 -> ``normalized_residual``. Apart from the damper terms the equations are homogeneous
  of degree 1 in the amplitudes, so the trivial solution is not a root of the normalised form,
  and theta_x0 = exp(log_theta_x0) > 0 by construction.

The a -> 0 limit of the normalised equations, with Omega as an unknown in place of
log_theta_x0, gives the harmonic-balance onset (``onset_residual``).

Blade coefficients are per-blade arrays in ``RotorParams``; harmonic balance assumes identical
blades and reads blade 0 (the analysis entry points check that the blades are equal).
"""

from __future__ import annotations

import jax.numpy as jnp

from ..parameters import RotorParams, first_blade, linearized
from .dampers import DRY_FRICTION_DF, HYDRAULIC_DF, blade_describing_function

#: Names of the physical unknowns, in order.
ROLL_UNKNOWNS = ("xi_c", "xi_s", "theta_x0", "lam")
ROLL_PITCH_UNKNOWNS = ("xi_c", "xi_s", "theta_x0", "theta_zc", "theta_zs", "lam")
#: Names of the amplitude-normalised unknowns, in order.
ROLL_NORMALIZED = ("u", "w", "log_theta_x0", "lam")
ROLL_PITCH_NORMALIZED = ("u", "w", "z_c", "z_s", "log_theta_x0", "lam")


def unknown_names(params: RotorParams) -> tuple[str, ...]:
    """Names of the physical unknowns ``x`` for this fuselage model."""
    return ROLL_PITCH_UNKNOWNS if params.pitch else ROLL_UNKNOWNS


def normalized_names(params: RotorParams) -> tuple[str, ...]:
    """Names of the normalised unknowns ``y`` for this fuselage model."""
    return ROLL_PITCH_NORMALIZED if params.pitch else ROLL_NORMALIZED


def num_unknowns(params: RotorParams) -> int:
    """4 for the roll fuselage, 6 for roll and pitch."""
    return 6 if params.pitch else 4


def _blade0(params: RotorParams):
    """Blade 0's damper coefficients (sigma, m_db, m0, d); HB assumes identical blades."""
    return tuple(getattr(params, name)[..., 0] for name in ("sigma", "m_db", "m0", "d"))


def _safe_positive(x):
    """(x > 0, x where positive else 1): the double-where guard against 0/0 and its NaN gradient."""
    positive = x > 0
    return positive, jnp.where(positive, x, 1.0)


def blade_equivalent_damping(params: RotorParams, xi0, P):
    """N_b(xi~0 |P|) / xi~0 * sign(P): the nonlinear blade damper's part of D [Hz^2 per unit lag].

    xi0: scaled lag amplitude (>= 0); P = Omega - lam [Hz]. At xi0 = 0 the value is the limit (0
    for laws with zero slope at rest, a table's slope at rest times |P|) and 0 (sign(0) = 0) for
    dry friction, whose limit is infinite.
    """
    sigma, m_db, m0, d = _blade0(params)
    kind = params.blade_damper
    speed = jnp.abs(P)
    sign = jnp.sign(P)
    if kind == "elastomeric":
        # The element's loss stiffness at the lag amplitude and the whirl's frequency |P| (the
        # table's at the test frequency): K'' xi~0 is the moment in quadrature.
        return first_blade(params.s_b) * params.damper_table.complex_stiffness_hz(xi0, P)[1] * sign
    if kind == "viscous":
        return jnp.zeros_like(xi0 * P)
    if kind == "hydraulic":
        # Closed form: smooth at xi0 = 0 (the amplitude -> 0 limit is exact here).
        return HYDRAULIC_DF * sigma * xi0 * speed * P
    positive, safe_xi0 = _safe_positive(xi0)
    value = blade_describing_function(kind, safe_xi0 * speed, sigma, m_db, m0, d, s_b=first_blade(params.s_b),
                                      table=params.damper_table) / safe_xi0
    if kind == "tabulated":
        # A table's limit at xi0 = 0 is its slope at rest: N(V) / xi0 -> s_b M'(0) |P| (Hz units).
        at_rest = first_blade(params.s_b) * params.damper_table.slope_at_rest / (2.0 * jnp.pi) * speed
        return sign * jnp.where(positive & (speed > 0), value, at_rest)
    return jnp.where(positive, sign * value, 0.0)


def blade_equivalent_stiffness(params: RotorParams, xi0):
    """The elastomeric damper's storage stiffness s_b K'(xi~0) at the lag amplitude [Hz^2] (added
    to the blade's lag stiffness in the balance; the element's spring does not depend on the
    frequency); None for every other law."""
    if params.blade_damper != "elastomeric":
        return None
    return first_blade(params.s_b) * params.damper_table.complex_stiffness_hz(xi0, 0.0)[0]


def gear_equivalent_damping(m_h, m_d, amplitude, lam, table=None, scale=None):
    """N_g(amplitude |lam|) / amplitude * sign(lam) for m_h v|v| + m_d sign(v) [Hz^2], the
    hydraulic part replaced by scale N(V) of a gear force-velocity ``table`` where one is given.

    amplitude >= 0 (theta_x0 or theta_z0); the dry-friction part is 0 at amplitude 0 (sign(0) = 0),
    a table's part its slope at rest (its limit).
    """
    positive, safe_amp = _safe_positive(amplitude)
    if table is not None:
        V = safe_amp * jnp.abs(lam)
        at_rest = table.slope_at_rest / (2.0 * jnp.pi) * jnp.abs(lam)
        hydraulic = scale * jnp.where(positive & (V > 0), table.describing_function_hz(V) / safe_amp, at_rest)
        hydraulic = hydraulic * jnp.sign(lam)
    else:
        hydraulic = HYDRAULIC_DF * m_h * amplitude * jnp.abs(lam) * lam
    dry = jnp.where(positive, DRY_FRICTION_DF * m_d * jnp.sign(lam) / safe_amp, 0.0)
    return hydraulic + dry


def _balance(params: RotorParams, Omega, xi_c, xi_s, theta_x0, theta_zc, theta_zs, lam, *, scale):
    """The harmonic-balance equations with every term divided by ``scale`` (> 0).

    The homogeneous terms are linear in the amplitudes, so passing amplitudes already divided by
    ``scale`` gives them directly; only the damper terms need the true amplitudes (``scale`` x).
    """
    P = Omega - lam
    # K = lag_stiffness(params, Omega) - P^2, the spring's omega_lag^2 added last: without a
    # spring the compiled arithmetic rounds as nu0^2 Omega^2 - P^2 did (outputs bit for bit).
    K = (first_blade(params.nu0) * Omega) ** 2 - P * P + first_blade(params.omega_lag)**2
    lam2 = lam * lam
    xi0 = jnp.sqrt(xi_c * xi_c + xi_s * xi_s)
    storage = blade_equivalent_stiffness(params, scale * xi0)
    if storage is not None:
        K = K + storage
    D = 2.0 * first_blade(params.n_b) * P + blade_equivalent_damping(params, scale * xi0, P)
    half_e1 = 0.5 * first_blade(params.eps1) * lam2
    C_x = 2.0 * params.n_x * lam + gear_equivalent_damping(params.m_hx, params.m_dx, scale * theta_x0, lam,
                                                              params.gear_table, params.s_gx)
    rows = [
        K * xi_c - D * xi_s + half_e1 * (theta_x0 + theta_zs),
        K * xi_s + D * xi_c - half_e1 * theta_zc,
        (params.P_x**2 - lam2) * theta_x0 + params.eps2 * lam2 * xi_c,
        C_x * theta_x0 - params.eps2 * lam2 * xi_s,
    ]
    if params.pitch:
        theta_z0 = jnp.sqrt(theta_zc * theta_zc + theta_zs * theta_zs)
        C_z = 2.0 * params.n_z * lam + gear_equivalent_damping(params.m_hz, params.m_dz, scale * theta_z0, lam,
                                                                  params.gear_table, params.s_gz)
        e3 = params.eps3 * lam2
        rows += [
            (params.P_z**2 - lam2) * theta_zc + C_z * theta_zs - e3 * xi_s,
            (params.P_z**2 - lam2) * theta_zs - C_z * theta_zc + e3 * xi_c,
        ]
    return jnp.stack(rows)


def residual(params: RotorParams, Omega, x):
    """The harmonic-balance residual in the physical unknowns (docs/model.md section 5).

    params: one (unbatched) ``RotorParams``; Omega: rotor speed [Hz];
    x: ``(xi_c, xi_s, theta_x0, lam)`` (roll) or ``(xi_c, xi_s, theta_x0, theta_zc, theta_zs, lam)``
    (roll_pitch), lam in Hz. Returns the 4 or 6 equation residuals (units Hz^2 x amplitude).
    """
    x = jnp.asarray(x)
    if params.pitch:
        xi_c, xi_s, theta_x0, theta_zc, theta_zs, lam = (x[..., i] for i in range(6))
    else:
        xi_c, xi_s, theta_x0, lam = (x[..., i] for i in range(4))
        theta_zc = theta_zs = jnp.zeros_like(theta_x0)
    # Every damper term is written as (N(V) / amplitude) x amplitude, which is N(V) exactly for
    # amplitude > 0 (for gear dry friction, (4/pi) m_dx sign(lam)).
    one = jnp.ones_like(theta_x0)
    return _balance(params, Omega, xi_c, xi_s, theta_x0, theta_zc, theta_zs, lam, scale=one)


def normalized_residual(params: RotorParams, Omega, y):
    """The harmonic-balance residual divided by theta_x0, in the normalised unknowns.

    y: ``(u, w, log_theta_x0, lam)`` (roll) or ``(u, w, z_c, z_s, log_theta_x0, lam)``
    (roll_pitch); see the module docstring. Equals ``residual(params, Omega, to_physical(y)) /
    theta_x0`` exactly (up to rounding), and is never zero at theta_x0 -> 0 away from the onset.
    """
    y = jnp.asarray(y)
    u, w, z_c, z_s, log_a, lam = _split_normalized(params, y)
    a = jnp.exp(log_a)
    return _balance(params, Omega, u, w, jnp.ones_like(a), z_c, z_s, lam, scale=a)


def _split_normalized(params: RotorParams, y):
    if params.pitch:
        return tuple(y[..., i] for i in range(6))
    u, w, log_a, lam = (y[..., i] for i in range(4))
    zero = jnp.zeros_like(u)
    return u, w, zero, zero, log_a, lam


def to_physical(params: RotorParams, y):
    """Physical unknowns ``x`` from normalised ``y`` (see the module docstring)."""
    y = jnp.asarray(y)
    u, w, z_c, z_s, log_a, lam = _split_normalized(params, y)
    a = jnp.exp(log_a)
    if params.pitch:
        return jnp.stack([a * u, a * w, a, a * z_c, a * z_s, lam], axis=-1)
    return jnp.stack([a * u, a * w, a, lam], axis=-1)


def to_normalized(params: RotorParams, x):
    """Normalised unknowns ``y`` from physical ``x`` (theta_x0 > 0)."""
    x = jnp.asarray(x)
    if params.pitch:
        xi_c, xi_s, a, zc, zs, lam = (x[..., i] for i in range(6))
        return jnp.stack([xi_c / a, xi_s / a, zc / a, zs / a, jnp.log(a), lam], axis=-1)
    xi_c, xi_s, a, lam = (x[..., i] for i in range(4))
    return jnp.stack([xi_c / a, xi_s / a, jnp.log(a), lam], axis=-1)


def onset_residual(params: RotorParams, z):
    """The a -> 0 limit of ``normalized_residual``, with the rotor speed as an unknown.

    z: ``(u, w, lam, Omega)`` (roll) or ``(u, w, z_c, z_s, lam, Omega)`` (roll_pitch), rates in Hz.
    Every damper term with zero slope at rest (hydraulic, the combined damper's quadratic part)
    vanishes in the limit, leaving the viscous n_b, n_x, n_z: the equations of
    ``parameters.linearized(params)``. Dry friction (blade or gear) has no small-amplitude limit
    (its equivalent damping grows without bound as a -> 0); it is dropped here, so the onset
    returned for such a rotor is that of its viscous part.
    """
    z = jnp.asarray(z)
    lin = linearized(params)
    n = num_unknowns(params)
    Omega = z[..., n - 1]
    if params.pitch:
        u, w, z_c, z_s, lam = (z[..., i] for i in range(5))
    else:
        u, w, lam = (z[..., i] for i in range(3))
        z_c = z_s = jnp.zeros_like(u)
    one = jnp.ones_like(u)
    return _balance(lin, Omega, u, w, one, z_c, z_s, lam, scale=one)


def linear_mode_to_normalized(params: RotorParams, eigenvalue, eigenvector):
    """Normalised HB unknowns (with log_theta_x0 = 0) from a multiblade eigenpair.

    eigenvector: the q-part (xi_s, xi_c, theta_x[, theta_z]) of a mode of
    ``multiblade.coupled_state_matrix`` with Im(eigenvalue) > 0. With q(t) = Re(v e^{i lam t})
    and v scaled so v_theta_x = 1 (theta_x = cos lam t), the HB ansatz in multiblade coordinates
    reads xi_s^MB(t) = xi~c cos lam t + xi~s sin lam t and theta_z = theta_zc cos + theta_zs sin, so
    u = Re(v_xi_s), w = -Im(v_xi_s), z_c = Re(v_z), z_s = -Im(v_z), lam = Im(eigenvalue).
    (xi_c^MB(t) = xi~s cos lam t - xi~c sin lam t is the same whirl, 90 deg behind.)
    """
    v = eigenvector / eigenvector[..., 2:3]
    lam = jnp.imag(eigenvalue)
    u, w = jnp.real(v[..., 0]), -jnp.imag(v[..., 0])
    zero = jnp.zeros_like(lam)
    if params.pitch:
        return jnp.stack([u, w, jnp.real(v[..., 3]), -jnp.imag(v[..., 3]), zero, lam], axis=-1)
    return jnp.stack([u, w, zero, lam], axis=-1)
