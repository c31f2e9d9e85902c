"""Pseudo-arclength continuation: a generic engine and the harmonic-balance branches on top.

Generic engine (``continue_curve``): follow the solution curve of G(u, p) = 0, u in R^n, p a
scalar parameter, written z = (u, p) in R^(n+1).

- Start: the given z0 is corrected by Newton with one component held fixed (the parameter by
  default; e.g. the amplitude for a start at an onset), then the tangent is the null vector of
  G_z (SVD), oriented along ``direction``.
- Predictor z + h t; corrector: Newton on [G(z); t . (z - z_pred)] = 0 (Jacobians by autodiff).
  A step is accepted when Newton converged, the new tangent (bordered solve with the previous
  tangent, which keeps the orientation through folds) turns by less than ``max_turn`` and the
  corrector moved less than ``max_correction`` x h; else h is halved. After an accepted step
  h <- clip(h * clip(target_iterations / iterations, 1/2, 3/2), min_step, max_step).
- End: a component leaves its [lower, upper] bounds (the parameter interval, an amplitude
  reaching 0 at an onset): the last point is put exactly on the bound by Newton on
  [G(z); z_k - bound_k] = 0; or max_points stored; or h < min_step (step failure).
- Folds in p: where the p-component of the tangent changes sign between stored points, the
  Moore-Spence system G(u, p) = 0, G_u phi = 0, phi0 . phi = 1 is solved by Newton from the
  tangent-weighted interpolation (quadratic convergence, so the fold parameter is exact to
  rounding, not to the step size).

Everything is in ``jax.lax`` loops with static sizes (``max_points``, ``max_newton``,
``max_folds``) and NaN padding: the whole continuation jits once per structure and vmaps over
parameter batches. Failure is data (``status``, a ``results.CONTINUATION`` code, and the
per-point ``converged``), never an exception.

Harmonic balance (``limit_cycle_branch``): the unknowns are v = (u, w[, z_c, z_s], theta_x0, lam)
with xi~c = theta_x0 u, xi~s = theta_x0 w, theta_zc = theta_x0 z_c, theta_zs = theta_x0 z_s and
the residual is Eq. 7 (docs/model.md section 5) divided by theta_x0 (``models.slow_flow.residual`` with
``scale = theta_x0``). Unlike ``models.harmonic_balance.normalized_residual`` (log theta_x0) it is
smooth through theta_x0 = 0 for laws with a zero slope at rest, so a branch crosses the onset
transversally: started at theta_x0 = 0 it leaves the onset at a finite step, and it ends on the
bound theta_x0 = 0 at the next onset. Each point carries the slow-flow stability
(``models.slow_flow.normalized_stability``).
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..batching import map_batch
from ..models import harmonic_balance as hbm
from ..models import slow_flow as sfm
from ..parameters import (
    BLADE_COEFFICIENTS,
    PARAMETER_NAMES,
    RotorParams,
)
from ..results import CONTINUATION
from . import harmonic_balance as hba

# Why a curve ended (``Curve.status``): the codes of ``results.CONTINUATION``.
END_RUNNING = CONTINUATION.running
END_BOUND = CONTINUATION.bound
END_INTERVAL = CONTINUATION.interval
END_MAX_POINTS = CONTINUATION.max_points
END_STEP_FAILURE = CONTINUATION.step_failure
END_START_FAILURE = CONTINUATION.start_failure


class ContinuationOptions(eqx.Module):
    """Step control and sizes of a continuation (sizes static, numbers dynamic).

    Attributes:
        max_points: points stored, the start included (static).
        step: first arclength step; min_step, max_step: its limits (arclength in the units of z).
        tol: Newton stops when the step's max-norm is below tol * (1 + |z|).
        residual_tol: a point counts as converged when max |G| is below it.
        max_newton: Newton iterations per corrector (static).
        target_iterations: corrector iterations the step adapts towards.
        max_turn: largest angle [rad] between consecutive tangents.
        max_correction: largest corrector distance, as a multiple of the step.
        max_folds: fold slots (static).
        max_attempts: predictor-corrector attempts in all, accepted or not (static).
    """

    max_points: int = eqx.field(static=True, default=256)
    step: float = 0.02
    min_step: float = 1e-7
    max_step: float = 0.1
    tol: float = 1e-12
    residual_tol: float = 1e-10
    max_newton: int = eqx.field(static=True, default=12)
    target_iterations: float = 4.0
    max_turn: float = 0.35
    max_correction: float = 0.5
    max_folds: int = eqx.field(static=True, default=4)
    max_attempts: int = eqx.field(static=True, default=2048)

    def __check_init__(self):
        for name in ("max_points", "max_newton", "max_folds", "max_attempts"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 2:
                raise ValueError(f"{name}: must be an integer >= 2, got {value!r}")
        for name in ("step", "min_step", "max_step", "tol", "residual_tol", "target_iterations",
                     "max_turn", "max_correction"):
            value = getattr(self, name)
            if isinstance(value, (int, float)) and not (value > 0):
                raise ValueError(f"{name}: must be > 0, got {value!r}")

    def numbers(self) -> dict:
        """The numbers of the options as float64 arrays (the dynamic arguments of a continuation)."""
        f = lambda x: jnp.asarray(x, dtype=jnp.result_type(float))
        return dict(step=f(self.step), min_step=f(self.min_step), max_step=f(self.max_step), tol=f(self.tol),
                    residual_tol=f(self.residual_tol), target=f(self.target_iterations),
                    cos_turn=jnp.cos(f(self.max_turn)), max_correction=f(self.max_correction))


class Curve(eqx.Module):
    """A continued solution curve of G(u, p) = 0 (``continue_curve``); z = (u, p).

    Attributes:
        z: (max_points, n + 1) points in order along the curve, NaN past ``n_points``.
        tangent: (max_points, n + 1) unit tangents, oriented along the curve.
        converged: (max_points,) the point satisfies max |G| < residual_tol.
        iterations: (max_points,) corrector iterations.
        n_points: points stored.
        status: why it stopped, a ``results.CONTINUATION`` code.
        folds: (max_folds, n + 1) fold points (extrema of p along the curve), NaN-padded.
        fold_converged: (max_folds,) Moore-Spence Newton converged.
        fold_index: (max_folds,) index i of the stored point before each fold (fold between i, i+1).
        n_folds: folds found (<= max_folds stored).
    """

    z: jax.Array
    tangent: jax.Array
    converged: jax.Array
    iterations: jax.Array
    n_points: jax.Array
    status: jax.Array
    folds: jax.Array
    fold_converged: jax.Array
    fold_index: jax.Array
    n_folds: jax.Array


# --------------------------------------------------------------------------------------------
# Newton on square systems


def _newton(H, z0, tol, max_newton: int):
    """Newton on H(z) = 0 (square); returns (z, iterations, step converged)."""

    def cond(state):
        _, k, done = state
        return (k < max_newton) & ~done

    def body(state):
        z, k, _ = state
        value, jac = H(z), jax.jacfwd(H)(z)
        dz = jnp.linalg.solve(jac, value)
        ok = jnp.all(jnp.isfinite(dz))
        z_new = jnp.where(ok, z - dz, z)
        done = ~ok | (jnp.max(jnp.abs(dz)) <= tol * (1.0 + jnp.max(jnp.abs(z_new))))
        return z_new, k + 1, done

    z, k, _ = jax.lax.while_loop(cond, body, (z0, jnp.asarray(0), jnp.asarray(False)))
    good = jnp.all(jnp.isfinite(z))
    return z, k, good


def _tangent(G_z, t_prev):
    """Unit null vector of G_z (n x (n+1)) with positive projection on t_prev (bordered solve)."""
    n1 = G_z.shape[1]
    A = jnp.concatenate([G_z, t_prev[None, :]], axis=0)
    tau = jnp.linalg.solve(A, jnp.zeros((n1,)).at[n1 - 1].set(1.0))
    return tau / jnp.linalg.norm(tau)


def _null_vector(G_z, direction):
    _, _, vt = jnp.linalg.svd(G_z, full_matrices=True)
    t = vt[-1]
    return jnp.where(jnp.dot(t, direction) < 0, -t, t)


# --------------------------------------------------------------------------------------------
# The engine


def _continue(G, z0, direction, lower, upper, fix_index, numbers, *, max_points, max_newton, max_folds,
              max_attempts):
    n1 = z0.shape[0]
    tol, res_tol = numbers["tol"], numbers["residual_tol"]
    Gz = jax.jacfwd(G)

    def max_res(z):
        return jnp.max(jnp.abs(G(z)))

    # Start: correct with component fix_index held.
    target0 = z0[fix_index]
    z_start, it0, ok0 = _newton(lambda z: jnp.concatenate([G(z), (z[fix_index] - target0)[None]]), z0, tol, max_newton)
    ok0 = ok0 & (max_res(z_start) < res_tol)
    t_start = _null_vector(Gz(z_start), direction)

    nan_row = jnp.full((n1,), jnp.nan)
    Zs = jnp.full((max_points, n1), jnp.nan).at[0].set(z_start)
    Ts = jnp.full((max_points, n1), jnp.nan).at[0].set(t_start)
    conv = jnp.zeros((max_points,), bool).at[0].set(ok0)
    iters = jnp.zeros((max_points,), jnp.int32).at[0].set(it0)

    init = dict(z=z_start, t=t_start, h=numbers["step"], count=jnp.asarray(1), attempts=jnp.asarray(0),
                reason=jnp.where(ok0, END_RUNNING, END_START_FAILURE), Z=Zs, T=Ts, conv=conv, iters=iters)

    def cond(s):
        return (s["reason"] == END_RUNNING) & (s["attempts"] < max_attempts)

    def body(s):
        z, t, h = s["z"], s["t"], s["h"]
        z_pred = z + h * t
        H = lambda y: jnp.concatenate([G(y), jnp.dot(t, y - z_pred)[None]])
        y, k, good = _newton(H, z_pred, tol, max_newton)
        good = good & (max_res(y) < res_tol)
        tau = _tangent(Gz(y), t)
        turn_ok = jnp.dot(tau, t) >= numbers["cos_turn"]
        corr_ok = jnp.linalg.norm(y - z_pred) <= numbers["max_correction"] * h
        accept = good & turn_ok & corr_ok & jnp.all(jnp.isfinite(tau))

        # Leaving the bounds: put the point on the first bound crossed (largest overshoot fraction).
        below, above = y < lower, y > upper
        out = below | above
        left = jnp.any(out)
        bound = jnp.where(below, lower, upper)
        frac = jnp.where(out, (bound - z) / jnp.where(out, y - z, 1.0), jnp.inf)
        k_out = jnp.argmin(frac)
        b_val = bound[k_out]
        f = jnp.clip(frac[k_out], 0.0, 1.0)
        y_guess = z + f * (y - z)
        y_on, k_on, good_on = _newton(lambda q: jnp.concatenate([G(q), (q[k_out] - b_val)[None]]), y_guess, tol,
                                      max_newton)
        good_on = good_on & (max_res(y_on) < res_tol)
        tau_on = _tangent(Gz(y_on), t)
        y_final = jnp.where(left, y_on, y)
        tau_final = jnp.where(left, tau_on, tau)
        good_final = jnp.where(left, good_on, good)
        k_final = jnp.where(left, k + k_on, k)

        i = s["count"]
        Z = jnp.where(accept, s["Z"].at[i].set(y_final), s["Z"])
        T = jnp.where(accept, s["T"].at[i].set(tau_final), s["T"])
        conv = jnp.where(accept, s["conv"].at[i].set(good_final), s["conv"])
        iters = jnp.where(accept, s["iters"].at[i].set(k_final.astype(jnp.int32)), s["iters"])
        count = jnp.where(accept, i + 1, i)
        factor = jnp.clip(numbers["target"] / jnp.maximum(k, 1), 0.5, 1.5)
        h_new = jnp.where(accept, jnp.clip(h * factor, numbers["min_step"], numbers["max_step"]), 0.5 * h)

        param_bound = (k_out == n1 - 1)
        reason = END_RUNNING
        reason = jnp.where(~accept & (h_new < numbers["min_step"]), END_STEP_FAILURE, reason)
        reason = jnp.where(accept & (count >= max_points), END_MAX_POINTS, reason)
        reason = jnp.where(accept & left, jnp.where(param_bound, END_INTERVAL, END_BOUND), reason)
        return dict(z=jnp.where(accept, y_final, z), t=jnp.where(accept, tau_final, t), h=h_new, count=count,
                    attempts=s["attempts"] + 1, reason=jnp.asarray(reason), Z=Z, T=T, conv=conv, iters=iters)

    s = jax.lax.while_loop(cond, body, init)
    reason = jnp.where(s["reason"] == END_RUNNING, END_MAX_POINTS, s["reason"])
    Z, T = s["Z"], s["T"]

    # Folds: sign changes of the parameter component of the tangent between stored points.
    tp = T[:, n1 - 1]
    valid_pair = (jnp.arange(max_points - 1) + 1 < s["count"]) & s["conv"][:-1] & s["conv"][1:]
    change = valid_pair & (tp[:-1] * tp[1:] < 0)

    def refine(i):
        w = tp[i] / (tp[i] - tp[i + 1])
        z_f = Z[i] + w * (Z[i + 1] - Z[i])
        phi0 = T[i, : n1 - 1] + w * (T[i + 1, : n1 - 1] - T[i, : n1 - 1])
        phi0 = phi0 / jnp.linalg.norm(phi0)

        def M(q):
            zz, phi = q[:n1], q[n1:]
            Gu = Gz(zz)[:, : n1 - 1]
            return jnp.concatenate([G(zz), Gu @ phi, (jnp.dot(phi0, phi) - 1.0)[None]])

        q, _, ok = _newton(M, jnp.concatenate([z_f, phi0]), tol, 2 * max_newton)
        ok = ok & (jnp.max(jnp.abs(M(q))) < res_tol)
        return q[:n1], ok

    fz, fok = jax.vmap(refine)(jnp.arange(max_points - 1))
    rank = jnp.cumsum(change) - 1
    dest = jnp.where(change & (rank < max_folds), rank, max_folds)
    folds = jnp.full((max_folds + 1, n1), jnp.nan).at[dest].set(fz)[:max_folds]
    fold_ok = jnp.zeros((max_folds + 1,), bool).at[dest].set(fok & change)[:max_folds]
    fold_index = jnp.full((max_folds + 1,), -1).at[dest].set(jnp.arange(max_points - 1))[:max_folds]
    folds = jnp.where(fold_ok[:, None], folds, nan_row[None, :])
    return Curve(z=Z, tangent=T, converged=s["conv"], iterations=s["iters"], n_points=s["count"],
                 status=reason.astype(jnp.int32), folds=folds, fold_converged=fold_ok, fold_index=fold_index,
                 n_folds=jnp.sum(change))


def continue_curve(
    residual_fn: Callable,
    z0,
    args=None,
    *,
    direction=None,
    lower=None,
    upper=None,
    fix_index: int | None = None,
    options: ContinuationOptions = ContinuationOptions(),
) -> Curve:
    """Pseudo-arclength continuation of residual_fn(u, p, args) = 0 (see the module docstring).

    Args:
        residual_fn: (u (n,), p scalar, args) -> (n,) residual; must be jax-traceable.
        z0: (n + 1,) start (u0, p0), corrected first with component ``fix_index`` held
            (default n: the parameter).
        args: passed to residual_fn (a pytree; may be traced, e.g. under vmap).
        direction: (n + 1,) the start tangent is oriented to have a positive projection on it
            (default +e_p: increasing parameter).
        lower, upper: (n + 1,) bounds on z (default -inf / +inf); the curve ends on the first
            one it reaches.
        options: ``ContinuationOptions``.

    Returns a ``Curve``. Call under ``jax.jit`` / ``jax.vmap`` freely.
    """
    z0 = jnp.asarray(z0, dtype=jnp.result_type(float))
    n1 = z0.shape[-1]
    if direction is None:
        direction = jnp.zeros((n1,)).at[n1 - 1].set(1.0)
    lower = jnp.full((n1,), -jnp.inf) if lower is None else jnp.asarray(lower, dtype=z0.dtype)
    upper = jnp.full((n1,), jnp.inf) if upper is None else jnp.asarray(upper, dtype=z0.dtype)
    fix = n1 - 1 if fix_index is None else int(fix_index)

    def G(z):
        return residual_fn(z[: n1 - 1], z[n1 - 1], args)

    return _continue(G, z0, jnp.asarray(direction, dtype=z0.dtype), lower, upper, fix, options.numbers(),
                     max_points=options.max_points, max_newton=options.max_newton, max_folds=options.max_folds,
                     max_attempts=options.max_attempts)


# --------------------------------------------------------------------------------------------
# Harmonic-balance branches

#: Accepted names of the rotor-speed parameter.
OMEGA_NAMES = ("Omega",)


def with_parameter(params: RotorParams, Omega, name: str, value):
    """(params, Omega) with the parameter ``name`` set to ``value`` (all blades for a blade one)."""
    if name in OMEGA_NAMES:
        return params, value
    if name in BLADE_COEFFICIENTS:
        new = jnp.broadcast_to(value, getattr(params, name).shape).astype(getattr(params, name).dtype)
    else:
        new = jnp.asarray(value, dtype=getattr(params, name).dtype)
    return eqx.tree_at(lambda p: getattr(p, name), params, new), Omega


def parameter_value(params: RotorParams, Omega, name: str):
    """Current value of parameter ``name`` (blade 0 for a blade coefficient; Omega [Hz])."""
    if name in OMEGA_NAMES:
        return Omega
    leaf = getattr(params, name)
    return leaf[..., 0] if name in BLADE_COEFFICIENTS else leaf


def branch_residual(v, value, args):
    """Eq. 7 / theta_x0 in v = (u, w[, z_c, z_s], theta_x0, lam) at parameter ``value``.

    args = (params, Omega, name). Smooth through theta_x0 = 0 for laws with zero slope at rest.
    """
    params, Omega, name = args
    params, Omega = with_parameter(params, Omega, name, value)
    Y_hat, a, lam = sfm.normalized_state(params, v)
    return sfm.residual(params, Omega, lam, Y_hat, scale=a)


class LimitCycleBranch(eqx.Module):
    """A branch of harmonic-balance limit cycles with slow-flow stability (``limit_cycle_branch``).

    Per point (shape ``batch + (max_points,)``, NaN / False past ``n_points``):
        parameter: value of the continuation parameter.
        Omega: rotor speed [Hz] (= parameter for an Omega continuation).
        theta_x0 [rad], xi0 (scaled lag), phi0 [rad], lam [Hz], theta_z0 [rad] (0 for roll),
        xi_c, xi_s, theta_zc, theta_zs: the HB solution (docs/model.md section 5).
        stable: slow-flow stable (every eigenvalue left after removing the phase one has Re < 0);
            False at an onset point (theta_x0 = 0), where the branch meets the trivial solution
            and one eigenvalue is zero.
        growth_rate: largest real part of those eigenvalues [Hz].
        converged: corrector converged (max |residual / theta_x0| < residual_tol) and the root is
            physical (theta_x0 >= 0, 0 < lam < Omega).
        v: the continuation unknowns (u, w[, z_c, z_s], theta_x0, lam).
    Folds (``batch + (max_folds,)``, located by Newton on the Moore-Spence system): fold_parameter,
        fold_v (its unknowns v), fold_theta_x0, fold_lam, fold_converged, n_folds (found; more
        than max_folds are counted but not stored).
    n_points; status: why the branch ended, a ``results.CONTINUATION`` code (``bound``: at an
        onset, theta_x0 = 0).
    For a batch (``gr_jax.batching``) every field has the batch shape in front.
    """

    parameter: jax.Array
    Omega: jax.Array
    theta_x0: jax.Array
    xi0: jax.Array
    phi0: jax.Array
    lam: jax.Array
    theta_z0: jax.Array
    xi_c: jax.Array
    xi_s: jax.Array
    theta_zc: jax.Array
    theta_zs: jax.Array
    stable: jax.Array
    growth_rate: jax.Array
    converged: jax.Array
    v: jax.Array
    fold_parameter: jax.Array
    fold_v: jax.Array
    fold_theta_x0: jax.Array
    fold_lam: jax.Array
    fold_converged: jax.Array
    n_folds: jax.Array
    n_points: jax.Array
    status: jax.Array


def _package_branch(params, Omega, name, curve: Curve) -> LimitCycleBranch:
    n1 = curve.z.shape[-1]
    n = n1 - 1
    v, value = curve.z[:, :n], curve.z[:, n]
    stored = jnp.arange(curve.z.shape[0]) < curve.n_points

    def point(vi, pi):
        p, w = with_parameter(params, Omega, name, pi)
        stab = sfm.normalized_stability(p, w, jnp.where(jnp.isfinite(vi), vi, 1.0))
        return stab.growth_rate, w

    rate, Omegas = jax.vmap(point)(v, value)
    a, lam = v[:, n - 2], v[:, n - 1]
    xi_c, xi_s = a * v[:, 0], a * v[:, 1]
    if params.pitch:
        zc, zs = a * v[:, 2], a * v[:, 3]
    else:
        zc = zs = jnp.zeros_like(a)
    ok = stored & curve.converged & (a >= 0) & (lam > 0) & (lam < Omegas)
    mask = lambda x: jnp.where(ok, x, jnp.nan)
    rate = jnp.where(ok, rate, jnp.nan)

    def fold_point(zf):
        return zf[n - 2], zf[n - 1], zf[n]

    fa, flam, fp = jax.vmap(fold_point)(curve.folds)
    return LimitCycleBranch(
        parameter=mask(value), Omega=mask(Omegas), theta_x0=mask(a), xi0=mask(jnp.hypot(xi_c, xi_s)),
        phi0=mask(jnp.arctan2(xi_s, xi_c)), lam=mask(lam), theta_z0=mask(jnp.hypot(zc, zs)),
        xi_c=mask(xi_c), xi_s=mask(xi_s), theta_zc=mask(zc), theta_zs=mask(zs),
        stable=ok & (rate < 0) & (a > 0), growth_rate=rate, converged=ok, v=jnp.where(ok[:, None], v, jnp.nan),
        fold_parameter=fp, fold_v=curve.folds[:, :n], fold_theta_x0=fa, fold_lam=flam, fold_converged=curve.fold_converged,
        n_folds=curve.n_folds, n_points=curve.n_points, status=curve.status,
    )


def _onset_start(params, onset_index: int):
    """Continuation start (v, Omega) at the onset_index-th HB onset, theta_x0 = 0."""
    onset = hba.hb_onset(params)
    Omega = onset.Omega[onset_index]
    lam = onset.lam[onset_index]
    seed = hba.linear_seed(params, jnp.where(jnp.isfinite(Omega), Omega, 1.0))
    n = seed.shape[0]
    v = seed.at[0].set(onset.u[onset_index]).at[1].set(onset.w[onset_index]).at[n - 2].set(0.0).at[n - 1].set(lam)
    return v, Omega


@functools.partial(jax.jit, static_argnames=("name", "onset_index", "from_onset", "sizes"))
def _branch_core(params, Omega, v0, p0, direction, p_min, p_max, numbers, *, name, onset_index, from_onset, sizes):
    if from_onset:
        v0, p0 = _onset_start(params, onset_index)
    n = v0.shape[0]
    z0 = jnp.concatenate([v0, jnp.asarray(p0)[None]])
    lower = jnp.full((n + 1,), -jnp.inf).at[n - 2].set(0.0).at[n].set(p_min)
    upper = jnp.full((n + 1,), jnp.inf).at[n].set(p_max)
    if from_onset:
        dvec = jnp.zeros((n + 1,)).at[n - 2].set(1.0)
        fix = n - 2
    else:
        dvec = jnp.zeros((n + 1,)).at[n].set(direction)
        fix = n
    max_points, max_newton, max_folds, max_attempts = sizes

    def G(z):
        return branch_residual(z[:n], z[n], (params, Omega, name))

    curve = _continue(G, z0, dvec, lower, upper, fix, numbers, max_points=max_points, max_newton=max_newton,
                      max_folds=max_folds, max_attempts=max_attempts)
    return _package_branch(params, Omega, name, curve)


def limit_cycle_branch(
    params: RotorParams,
    parameter: str = "Omega",
    *,
    interval=(0.5, 4.0),
    Omega=None,
    start=None,
    onset: int = 0,
    direction: float = 1.0,
    options: ContinuationOptions = ContinuationOptions(),
) -> LimitCycleBranch:
    """Follow a branch of harmonic-balance limit cycles in one parameter, through folds.

    Args:
        params: ``RotorParams`` (N >= 3, linear geometry, identical blades; roll or roll_pitch),
            optionally with leading batch axes (``gr_jax.batching``): one branch per rotor.
        parameter: ``"Omega"`` (rotor speed [Hz]) or a name in ``parameters.PARAMETER_NAMES``
            (a blade coefficient is set on every blade).
        interval: (p_min, p_max): the branch ends on the first end it reaches.
        Omega: the rotor speed [Hz] when the parameter is not Omega (required then); ignored
            for an Omega continuation started at an onset. Leading axes broadcast with the batch.
        start: None to start at a harmonic-balance onset (Omega only: ``hb_onset``, theta_x0 = 0,
            heading into increasing theta_x0); or a solution to start from: a ``LimitCycle`` (its
            ``y``), normalised HB unknowns y (log theta_x0), at the current parameter value
            (``Omega`` for Omega, else the value in ``params``); leading axes broadcast with
            the batch.
        onset: which onset (ascending, 0 = lowest) to start at.
        direction: +1 / -1: initial direction in the parameter (for a start from a solution).
        options: ``ContinuationOptions``.

    Returns ``LimitCycleBranch``. A branch from the lower onset of a hydraulic rotor crosses the
    band, folds, and ends (``status`` = ``results.CONTINUATION.bound``) at the next onset on its
    unstable part.

    The arclength is measured in the plain Euclidean norm of (v, parameter), so the step limits
    of ``options`` are in those units: with amplitudes of order 100 rad (m_hx = 0) raise
    ``max_step`` accordingly, or the parameter advances very slowly.
    """
    hba.check_rotor(params)
    if params.blade_damper == "elastomeric":
        raise ValueError("blade_damper: a branch carries the slow-flow stability, which is derived for damper laws of "
                         "the lag rate; the elastomeric damper's stiffness depends on the lag amplitude (not supported: "
                         "use harmonic_balance.limit_cycles and time integration)")
    if parameter not in OMEGA_NAMES and parameter not in PARAMETER_NAMES:
        raise ValueError(f"parameter: {parameter!r} is neither Omega nor one of {', '.join(PARAMETER_NAMES)}")
    if parameter in BLADE_COEFFICIENTS and not params.uses(parameter):
        raise ValueError(f"parameter: blade_damper={params.blade_damper!r} does not use {parameter}")
    if parameter in ("eps3", "P_z", "n_z", "m_hz", "m_dz") and not params.pitch:
        raise ValueError(f"parameter: {parameter} enters only the roll_pitch fuselage")
    f = lambda x: jnp.asarray(x, dtype=jnp.result_type(float))
    from_onset = start is None
    if from_onset and parameter not in OMEGA_NAMES:
        raise ValueError("start: a continuation in a parameter other than Omega needs a start solution "
                         "(start=LimitCycle or normalised y) and Omega")
    if parameter not in OMEGA_NAMES and Omega is None:
        raise ValueError(f"Omega: a continuation in {parameter} needs the rotor speed Omega [Hz]")
    if from_onset:
        v0 = jnp.zeros((hbm.num_unknowns(params),))
        p0 = f(0.0)
        Omega_arg = f(0.0) if Omega is None else f(Omega)
    else:
        y = start.y if isinstance(start, hba.LimitCycle) else f(start)
        n = y.shape[-1]
        a = jnp.exp(y[..., n - 2])
        v0 = y.at[..., n - 2].set(a)
        if parameter in OMEGA_NAMES:
            if Omega is None:
                raise ValueError("Omega: the rotor speed of the start solution is needed")
            p0 = f(Omega)
        else:
            p0 = parameter_value(params, Omega, parameter)
        Omega_arg = f(Omega)
    sizes = (options.max_points, options.max_newton, options.max_folds, options.max_attempts)
    numbers = options.numbers()
    fixed = (f(direction), f(interval[0]), f(interval[1]))

    def point(p, w, v, q):
        return _branch_core(p, w, v, q, *fixed, numbers, name=parameter, onset_index=int(onset),
                            from_onset=from_onset, sizes=sizes)

    return map_batch(point, params, Omega_arg, f(v0), f(p0), names=("Omega", "start", "start"),
                     core_ndims=(0, 1, 0))


__all__ = [
    "ContinuationOptions",
    "Curve",
    "LimitCycleBranch",
    "branch_residual",
    "continue_curve",
    "limit_cycle_branch",
    "parameter_value",
    "with_parameter",
]
