"""Damper laws in the time domain and their describing functions (docs/model.md sections 2 and 4).

Time-domain laws take a velocity v and return the damping moment (odd in v). Describing
functions take the amplitude V of v = V cos(a) and return the first-harmonic amplitude N(V) of
the moment, so that M(V cos a) ~ N(V) cos a. All are pure jnp functions, safe under jit, vmap and
differentiation (no NaN gradients at V = 0 or at the combined damper's knee).
"""

from __future__ import annotations

import math

import jax.numpy as jnp

HYDRAULIC_DF = 8.0 / (3.0 * math.pi)  #: v|v| -> (8 / 3 pi) V^2
DRY_FRICTION_DF = 4.0 / math.pi        #: sign(v) -> 4 / pi

#: Blade-damper laws with a dry-friction part m_db sign(v) (stick-slip elements, ``models.stick_slip``).
FRICTION_DAMPERS = ("dry_friction", "hydraulic_dry")


def signum(v, smoothing=None):
    """sign(v), exact (``smoothing=None``) or smoothed as tanh(v / smoothing)."""
    if smoothing is None:
        return jnp.sign(v)
    return jnp.tanh(v / smoothing)


def combined_knee(sigma, m0):
    """Velocity v* = sqrt(m0 / sigma) where the combined damper turns from quadratic to linear."""
    safe_sigma = jnp.where(sigma > 0, sigma, 1.0)
    return jnp.where(sigma > 0, jnp.sqrt(m0 / safe_sigma), jnp.inf)


def blade_damper_moment(kind: str, v, sigma, m_db, m0, d, smoothing=None, friction: bool = True, *,
                        s_b=None, table=None):
    """Nonlinear blade-damper moment M_b(v) (excluding the viscous 2 n_b v term).

    kind: ``viscous | hydraulic | dry_friction | combined | hydraulic_dry | tabulated |
    elastomeric``; v: lag rates; the coefficients broadcast against v (per blade). Units are
    those of v's time unit, but for the laws from test data (``table``, scaled by ``s_b``),
    whose tables are in seconds: ``tabulated`` is s_b M(v) of its force-velocity table,
    ``elastomeric`` the dashpot s_b f_d(v) of its time-domain element (the spring s_b f_s(xi) is
    a moment of the lag, ``elastomer_spring_moment``). friction=False leaves out the
    dry-friction part m_db sign(v) of the ``FRICTION_DAMPERS`` (the stick-slip model supplies
    that moment itself).
    """
    if kind == "tabulated":
        return s_b * table.moment_at(v)
    if kind == "elastomeric":
        return s_b * table.dashpot_moment(v)
    if kind in FRICTION_DAMPERS and not friction:
        return jnp.zeros_like(v) if kind == "dry_friction" else sigma * v * jnp.abs(v)
    sgn = signum(v, smoothing)
    if kind == "viscous":
        return jnp.zeros_like(v)
    if kind == "hydraulic":
        return sigma * v * jnp.abs(v)
    if kind == "dry_friction":
        return m_db * sgn
    if kind == "hydraulic_dry":
        return (m_db + sigma * v * v) * sgn
    if kind == "combined":
        knee = combined_knee(sigma, m0)
        speed = jnp.abs(v)
        inner = sigma * v * speed
        outer = sgn * (d * (speed - knee) + m0)
        return jnp.where(speed < knee, inner, outer)
    raise ValueError(f"blade_damper: unknown damper type {kind!r}")


def elastomer_spring_moment(kind: str, xi, s_b, table):
    """The spring s_b f_s(xi) of an elastomeric damper's time-domain element at scaled lags xi
    [rad] (seconds units); None for every other law."""
    if kind != "elastomeric":
        return None
    return s_b * table.spring_moment(xi)


def gear_damper_moment(v, m_h, m_d, smoothing=None, friction: bool = True, *, table=None, scale=None):
    """Landing-gear nonlinear moment m_h v|v| + m_d sign(v) (excluding the viscous term), plus
    scale M(v) of a gear force-velocity ``table`` (seconds units) where there is one;
    friction=False leaves out m_d sign(v)."""
    moment = m_h * v * jnp.abs(v)
    if table is not None:
        moment = scale * table.moment_at(v)
    if not friction:
        return moment
    return moment + m_d * signum(v, smoothing)


def combined_describing_function(V, sigma, m0, d):
    """First-harmonic amplitude of the combined quadratic-linear damper m3 at velocity amplitude V.

    For V <= v* it is the hydraulic (8/3pi) sigma V^2; beyond, with theta0 = asin(v*/V),
    (2/pi) {sigma V^2 [4/3 - 3/2 cos theta0 + 1/6 cos 3theta0] + 2 m0 cos theta0
            + (d/2) [pi - 2 theta0 - sin 2theta0] V}   (docs/model.md section 4).
    """
    knee = combined_knee(sigma, m0)
    beyond = V > knee
    safe_V = jnp.where(beyond, V, jnp.where(jnp.isfinite(knee), knee, 1.0) * 2.0 + 1.0)
    ratio = jnp.clip(jnp.where(beyond, jnp.where(jnp.isfinite(knee), knee, 0.0) / safe_V, 0.0), 0.0, 1.0)
    theta0 = jnp.arcsin(ratio)
    outer = (2.0 / math.pi) * (
        sigma * safe_V**2 * (4.0 / 3.0 - 1.5 * jnp.cos(theta0) + jnp.cos(3.0 * theta0) / 6.0)
        + 2.0 * m0 * jnp.cos(theta0)
        + 0.5 * d * (math.pi - 2.0 * theta0 - jnp.sin(2.0 * theta0)) * safe_V
    )
    return jnp.where(beyond, outer, HYDRAULIC_DF * sigma * V**2)


def blade_describing_function(kind: str, V, sigma, m_db, m0, d, *, s_b=None, table=None):
    """First-harmonic amplitude N(V) of the nonlinear blade-damper moment at velocity amplitude V
    (Hz units; a ``tabulated`` law by quadrature of its table, scaled by s_b). The elastomeric
    damper has none in V alone: harmonic balance uses its complex stiffness at the lag amplitude."""
    if kind == "tabulated":
        return s_b * table.describing_function_hz(V)
    if kind == "elastomeric":
        raise ValueError("blade_damper: the elastomeric damper's first harmonic depends on the lag amplitude, not "
                         "on the rate amplitude alone (use its complex stiffness)")
    if kind == "viscous":
        return jnp.zeros_like(V)
    if kind == "hydraulic":
        return HYDRAULIC_DF * sigma * V**2
    if kind == "dry_friction":
        return DRY_FRICTION_DF * m_db * jnp.ones_like(V)
    if kind == "hydraulic_dry":
        return HYDRAULIC_DF * sigma * V**2 + DRY_FRICTION_DF * m_db
    if kind == "combined":
        return combined_describing_function(V, sigma, m0, d)
    raise ValueError(f"blade_damper: unknown damper type {kind!r}")


def gear_describing_function(V, m_h, m_d, *, table=None, scale=None):
    """First-harmonic amplitude of m_h v|v| + m_d sign(v) at velocity amplitude V (Hz units), the
    hydraulic part replaced by scale N(V) of a gear force-velocity ``table`` where there is one."""
    if table is not None:
        return scale * table.describing_function_hz(V) + DRY_FRICTION_DF * m_d
    return HYDRAULIC_DF * m_h * V**2 + DRY_FRICTION_DF * m_d
