"""Differentiable sizing quantities over a rotor-speed grid.

Every function here is pure and differentiable in the design values: ``jax.grad`` goes through
the harmonic-balance Newton solutions by the implicit function theorem (optimistix's
``ImplicitAdjoint`` inside ``analyses.harmonic_balance``), never through the Newton iterations,
and through the multiblade eigenvalues for the growth rate.

Design values are a mapping ``{name: scalar}`` of ``RotorParams`` coefficients (``sigma``,
``m_db``, ``m0``, ``d``, ``m_hx``, ``m_dx``, ``n_b``, ``n_x``, ..., the lag spring ``omega_lag``, and
the scale factors ``s_b``, ``s_gx``, ``s_gz`` of the dampers from test data, whose moments are the
scale times the table's); blade coefficients are set equal on every blade. Rotor speeds ``Omega`` are a 1-D grid in Hz.

Smooth maxima over the speed grid (n points):

- amplitudes (>= 0) use the p-norm ``smooth_max_pnorm(a, p) = (sum a_i^p)^(1/p)``. It is
  positively homogeneous of degree 1 (so the 1/sigma law of docs/model.md section 5 carries over to
  it exactly) and brackets the true maximum: ``max a <= smooth <= n^(1/p) max a``, a relative gap
  of at most ``n^(1/p) - 1 ~ ln(n) / p``. In practice only the points near the peak count: with
  m points within a fraction d of the peak the gap is about ``ln(m) / p``. It tightens as 1/p.
  Default ``DEFAULT_P = 64`` (gap <= 3.7 % for 11 speeds, <= 8 % for 141; about 1-2 % for the
  preset's smooth amplitude curves).
- growth rates (any sign) use the log-sum-exp ``smooth_max_lse(g, beta) = (1/beta) log sum
  exp(beta g_i)``: ``max g <= smooth <= max g + ln(n) / beta`` [Hz]; tightens as 1/beta.
  Default ``DEFAULT_BETA = 2000`` per Hz (gap <= 1.2e-3 Hz for 11 speeds).

Speeds with no limit cycle contribute amplitude 0: the NaN-padded branches are replaced by 0 with
``jnp.where`` before any arithmetic, so neither values nor gradients see a NaN.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import jax
import jax.numpy as jnp

from ..analyses.harmonic_balance import HBOptions, limit_cycles
from ..linalg import eigvals
from ..models.multiblade import coupled_state_matrix, lag_stiffness
from ..parameters import PARAMETER_NAMES, RotorParams, first_blade, linear_system, require_cyclic_rotor
from .disturbance import roll_disturbance_threshold

#: Default p of the p-norm smooth maximum of amplitudes (see the module docstring).
DEFAULT_P = 64.0
#: Default sharpness of the log-sum-exp smooth maximum of growth rates [1/Hz].
DEFAULT_BETA = 2000.0
#: The model's lag stop [deg] (docs/model.md section 1).
LAG_STOP_DEG = 20.0

#: The quantities ``sizing_quantities`` returns, with their units.
QUANTITIES = {
    "peak_roll_amplitude": "rad (p-norm smooth max over speeds of the largest HB theta_x0)",
    "peak_lag_deg": "deg (p-norm smooth max of the largest physical lag xi0/kappa)",
    "peak_growth_rate": "Hz (log-sum-exp smooth max of the multiblade growth rate)",
    "size": "weighted sum of the design coefficients",
    "disturbance_threshold": "rad (smooth min over the operating points of the smallest roll disturbance that "
                             "reaches the large limit cycle, by time integration)",
}
#: Quantities given by a smooth maximum (or minimum) over speeds, with the exact value beside
#: them in ``sizing_quantities`` as ``<name>_exact``.
SMOOTHED = ("peak_roll_amplitude", "peak_lag_deg", "peak_growth_rate", "disturbance_threshold")
HB_QUANTITIES = ("peak_roll_amplitude", "peak_lag_deg")


def _float(x):
    return jnp.asarray(x, dtype=jnp.result_type(float))


def apply_design(params: RotorParams, design: Mapping[str, jax.Array]) -> RotorParams:
    """``params`` with the design values set (works on traced values; blade coefficients are
    broadcast to every blade)."""
    unknown = sorted(set(design) - set(PARAMETER_NAMES))
    if unknown:
        raise ValueError(f"{unknown[0]}: not a model parameter and cannot be a design variable")
    return params.replace(**{k: _float(v) for k, v in design.items()})


def smooth_max_pnorm(values: jax.Array, p=DEFAULT_P) -> jax.Array:
    """p-norm smooth maximum of non-negative ``values`` (last axis): max <= s <= n^(1/p) max.

    Evaluated as M (sum (a/M)^p)^(1/p) with M = max a held constant in differentiation; the
    expression does not depend on M, so value and gradient are the p-norm's exactly, without
    overflow. All zeros give 0 with a zero gradient.
    """
    values = _float(values)
    top = jax.lax.stop_gradient(jnp.max(values, axis=-1, keepdims=True))
    safe_top = jnp.where(top > 0, top, 1.0)
    ratio_sum = jnp.sum((values / safe_top) ** p, axis=-1)
    # ratio_sum >= 1 whenever top > 0; the guard keeps the all-zero case finite (0^(1/p)' = inf).
    safe_sum = jnp.where(top[..., 0] > 0, ratio_sum, 1.0)
    return jnp.where(top[..., 0] > 0, safe_top[..., 0] * safe_sum ** (1.0 / p), 0.0)


def smooth_min_pnorm(values: jax.Array, p=DEFAULT_P) -> jax.Array:
    """Smooth minimum of positive ``values`` (last axis), 1 / p-norm(1 / a):
    min / n^(1/p) <= s <= min, homogeneous of degree 1 like ``smooth_max_pnorm``."""
    return 1.0 / smooth_max_pnorm(1.0 / _float(values), p)


def smooth_max_lse(values: jax.Array, beta=DEFAULT_BETA) -> jax.Array:
    """Log-sum-exp smooth maximum (last axis): max <= s <= max + ln(n) / beta."""
    values = _float(values)
    return jax.nn.logsumexp(beta * values, axis=-1) / beta


def smooth_max_gap_bound(n: int, *, p=None, beta=None) -> float:
    """Worst-case gap between the smooth and the true maximum over n speeds: relative
    ``n^(1/p) - 1`` for the p-norm, absolute ``ln(n) / beta`` [Hz] for log-sum-exp."""
    if p is not None:
        return n ** (1.0 / p) - 1.0
    return math.log(n) / beta


def limit_cycle_amplitudes(params: RotorParams, Omega, **hb_options):
    """Largest harmonic-balance roll amplitude [rad] and physical lag amplitude [deg] per speed.

    Over every branch ``limit_cycles`` finds at each speed, the largest theta_x0 and the largest
    xi0 / kappa (in degrees); 0 where there is no limit cycle. Shapes ``Omega.shape``.
    """
    cycles = limit_cycles(params, Omega, options=HBOptions(**hb_options))
    found = cycles.branches.converged
    # NaN-safe: the padded entries are replaced before any arithmetic, so their cotangent is 0.
    roll = jnp.where(found, cycles.branches.theta_x0, 0.0)
    lag = jnp.where(found, cycles.branches.xi0, 0.0)
    # blade 0's kappa (identical blades, unbatched params): xi = xi~ / kappa [rad].
    return jnp.max(roll, axis=-1), jnp.rad2deg(jnp.max(lag, axis=-1) / first_blade(params.kappa))


def growth_rates(params: RotorParams, Omega) -> jax.Array:
    """Multiblade growth rate [Hz] of the trivial solution at each speed (> 0: unstable).

    The largest real part of the coupled cyclic-fuselage eigenvalues and of the reactionless
    blade pair -n_b +/- sqrt(n_b^2 - nu0^2 Omega^2 - omega_lag^2) (N - 2 copies; ``multiblade.
    lag_stiffness``), as ``analyses.linear.growth_rate``.
    Computed here with ``eigvals``: ``linear_stability`` also returns eigenvectors, and JAX has no
    derivative for ``eig`` when eigenvectors are computed.
    """
    require_cyclic_rotor(params, "the multiblade growth rate")
    # The linear system: a damper from test data enters by its slope at rest (a force-velocity
    # table's joins n_b, n_x, n_z; an elastomer's spring joins omega_lag); for every other law
    # the coefficients read below are unchanged.
    params = linear_system(params)

    def one(w):
        rate = jnp.max(jnp.real(eigvals(coupled_state_matrix(params, w))))
        if params.N > 2:
            # Re of -n_b +/- sqrt(n_b^2 - k), k = nu0^2 w^2 + omega_lag^2: -n_b when underdamped,
            # else -n_b + sqrt(...).
            disc = first_blade(params.n_b) ** 2 - lag_stiffness(params, w)
            # Double where: sqrt'(0) = inf would turn a zero cotangent into NaN.
            root = jnp.where(disc > 0, jnp.sqrt(jnp.where(disc > 0, disc, 1.0)), 0.0)
            rate = jnp.maximum(rate, -first_blade(params.n_b) + root)
        return rate

    return jax.vmap(one)(_float(Omega))


def peak_roll_amplitude(params, design, Omega, *, p=DEFAULT_P, hb_options=None) -> jax.Array:
    """p-norm smooth maximum over ``Omega`` [Hz] of the largest HB roll amplitude [rad]."""
    roll, _ = limit_cycle_amplitudes(apply_design(params, design), _float(Omega), **(hb_options or {}))
    return smooth_max_pnorm(roll, p)


def peak_lag_deg(params, design, Omega, *, p=DEFAULT_P, hb_options=None) -> jax.Array:
    """p-norm smooth maximum over ``Omega`` [Hz] of the largest physical lag amplitude [deg]
    (xi~0 / kappa), to compare with the +/- ``LAG_STOP_DEG`` stop."""
    _, lag = limit_cycle_amplitudes(apply_design(params, design), _float(Omega), **(hb_options or {}))
    return smooth_max_pnorm(lag, p)


def peak_growth_rate(params, design, Omega, *, beta=DEFAULT_BETA) -> jax.Array:
    """Log-sum-exp smooth maximum over ``Omega`` [Hz] of the linear growth rate [Hz].

    A margin requirement ``growth rate <= -margin`` is the constraint ``peak_growth_rate <=
    -margin``. Only viscous coefficients (n_b, n_x, n_z), the lag spring (omega_lag) and the
    scale factors of the dampers from test data (s_b, s_gx, s_gz, through their slopes at rest)
    move it among the design variables: the linearisation drops the hydraulic and dry-friction
    laws (``parameters.linearized``).
    """
    return smooth_max_lse(growth_rates(apply_design(params, design), Omega), beta)


def growth_rate_margin(params, design, Omega, *, beta=DEFAULT_BETA) -> jax.Array:
    """Stability margin [Hz]: minus ``peak_growth_rate`` (> 0: stable at every speed)."""
    return -peak_growth_rate(params, design, Omega, beta=beta)


def damper_size(design: Mapping[str, jax.Array], weights: Mapping[str, float] | None = None) -> jax.Array:
    """Damper size: sum over the design variables of weight x value (weights default to 1)."""
    weights = weights or {}
    return sum(_float(weights.get(k, 1.0)) * _float(v) for k, v in sorted(design.items()))


def sizing_quantities(params, design, Omega, *, points=None, used=None, weights=None, p=DEFAULT_P,
                      beta=DEFAULT_BETA, hb_options=None, threshold_options=None) -> dict[str, jax.Array]:
    """The sizing quantities of ``QUANTITIES`` at one design, from one harmonic-balance solve over
    ``Omega`` [Hz] and, for ``disturbance_threshold``, time integration at ``points`` [Hz].

    Args:
        used: the quantities wanted (default: every one but ``disturbance_threshold``, which
            needs ``points``); ``size`` is always returned. For each smoothed quantity the exact
            maximum (minimum for the threshold) over the grid is returned as ``<name>_exact``
            (for the tightening of the sharpness and for reports; not differentiable at kinks).
        points: operating points [Hz] of ``disturbance_threshold`` (1-D).
        weights, p, beta: damper-size weights and smooth-maximum sharpness (module docstring).
        hb_options: options of ``limit_cycles``; threshold_options: keyword options of
            ``disturbance.roll_disturbance_threshold``.
    """
    if used is None:
        used = [q for q in QUANTITIES if q != "disturbance_threshold"]
    unknown = sorted(set(used) - set(QUANTITIES))
    if unknown:
        raise ValueError(f"{unknown[0]}: unknown sizing quantity; expected one of {', '.join(QUANTITIES)}")
    rotor = apply_design(params, design)
    out = {"size": damper_size(design, weights)}
    if any(q in used for q in HB_QUANTITIES):
        roll, lag = limit_cycle_amplitudes(rotor, _float(Omega), **(hb_options or {}))
        for name, values in (("peak_roll_amplitude", roll), ("peak_lag_deg", lag)):
            if name in used:
                out[name] = smooth_max_pnorm(values, p)
                out[name + "_exact"] = jnp.max(values)
    if "peak_growth_rate" in used:
        rates = growth_rates(rotor, _float(Omega))
        out["peak_growth_rate"] = smooth_max_lse(rates, beta)
        out["peak_growth_rate_exact"] = jnp.max(rates)
    if "disturbance_threshold" in used:
        if points is None:
            raise ValueError("disturbance_threshold: needs operating points (rotor speeds in Hz)")
        found = roll_disturbance_threshold(rotor, _float(points).reshape(-1), **(threshold_options or {}))
        out["disturbance_threshold"] = smooth_min_pnorm(found.threshold, p)
        out["disturbance_threshold_exact"] = jnp.min(found.threshold)
        out["disturbance_threshold_status"] = jnp.max(found.status)
    return out
