"""Harmonic-balance limit cycles and onset (docs/model.md section 5).

Three entry points, all pure, jit-compiled once per structure (number of blades, damper law,
fuselage model, static option sizes) and batched over parameter grids:

- ``limit_cycles(params, Omega)``: every distinct non-trivial limit cycle at each rotor speed,
  in a fixed-size trailing ``branch`` axis (sorted by theta_x0, padded with NaN).
- ``solve_limit_cycle(params, Omega, y0=None)``: one Newton solve from one seed; differentiable
  (``jax.grad`` / ``jax.jvp``) with respect to every physical parameter and Omega through the
  implicit function theorem (``optimistix.ImplicitAdjoint``).
- ``hb_onset(params)``: the rotor speeds where the harmonic-balance amplitude goes to zero.

Options are immutable modules passed as ``options=``: ``HBOptions`` (method, scan size, branch
count, tolerances, the seeded search's seeds) and ``HBOnsetOptions``.

Every rate is in Hz (the equations are homogeneous in the unit). Amplitudes are the scaled lag
xi~ (docs/model.md section 1) and radians for the fuselage.

Method. ``limit_cycles`` finds every cycle from a scalar equation in the whirl frequency
(``HBOptions.method = "scan"``, the default; ``whirl_scan`` and docs/model.md section 5 give the
reduction, the argument that no cycle is missed and its limits); a rotor whose pitch gear is
nonlinear (m_hz or m_dz > 0, roll_pitch), which the reduction does not cover, uses the seeded
search (``method = "seeds"``, the earlier engine), point by point where a batch has both kinds.
So do, at every point, an ``elastomeric`` blade damper (its storage stiffness depends on the lag
amplitude) and a tabulated landing gear (``gear_table``), which the reduction does not cover
either; a ``tabulated`` blade damper is scanned (``whirl_scan._table_velocities``).
The seeded search is Newton (``optimistix.Newton``, Jacobian by autodiff) on the
amplitude-normalised unknowns y = (u, w, [z_c, z_s,] log theta_x0, lam) of
``models.harmonic_balance.normalized_residual``: the equations divided by theta_x0, so the
trivial solution is not a root. Its seeds come from the multiblade eigenvectors
(``models.multiblade.coupled_state_matrix``, of ``parameters.linear_system``: a damper law from
test data enters with its slope at rest, an elastomer's spring among them) of the least-stable
coupled modes with
0 < Im s < Omega, at several log-spaced amplitudes. Either way a root is reported only when it is
finite, 0 < lam < Omega (the regressing lag whirl; docs/model.md section 4), theta_x0 > 0 (by
construction) and the residual max-norm on the full equations is below ``atol``. Roots found
twice are merged when log theta_x0 and lam / Omega agree within ``DEDUP_TOL``.

Batching (``gr_jax.batching``): ``params`` may carry leading batch axes on its leaves (scalar
leaves shape ``batch``, per-blade leaves ``batch + (N,)``); they broadcast against ``Omega``
(and a seed ``y0``'s leading axes). The kernel is one vmap of the single-point solve, and it also
works inside a user's ``jax.vmap`` / ``jax.jit``.

Did it work: every solution carries a per-root boolean ``converged`` (``LimitCycle``, ``HBOnset``)
rather than a status code. It is not an outcome of the call but a property of each slot of the
fixed-size branch / onset axes: most slots are padding (no root there) and a root either passed
every check or it is not reported, so there is nothing between the two values to encode.
"""

from __future__ import annotations

import functools
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from ..batching import map_batch
from ..models import harmonic_balance as hbm
from ..models.multiblade import coleman_critical_speed, coupled_state_matrix
from ..parameters import (
    RotorParams,
    require_cyclic_rotor,
    require_equal_blades,
    require_linear_geometry,
)

#: Default seed amplitudes theta_x0 [rad] (log-spaced over 1e-3..30, docs/model.md section 5).
DEFAULT_SEED_AMPLITUDES = tuple(float(a) for a in np.geomspace(1e-3, 30.0, 10))
#: Default onset seeds, as multiples of the Coleman critical speed (``multiblade.coleman_critical_speed``:
#: P_x / (1 - nu0) without a lag spring).
DEFAULT_ONSET_SEED_RATIOS = tuple(float(r) for r in np.geomspace(0.4, 2.5, 12))
#: Two roots are the same limit cycle when |d log theta_x0| and |d lam| / Omega are below this.
DEDUP_TOL = 1e-6
#: Newton iterates of log theta_x0 are clipped to [log 1e-12, log 1e8]: keeps exp() finite.
LOG_AMPLITUDE_BOUNDS = (math.log(1e-12), math.log(1e8))

_ANALYSIS = "harmonic balance"
#: Search methods of ``limit_cycles``: ``scan`` (every cycle, from the scalar equation in the whirl
#: frequency: ``whirl_scan``) and ``seeds`` (Newton from multiblade-mode seeds, the earlier engine).
HB_METHODS = ("scan", "seeds")
#: Whirl frequencies scanned over (0, Omega) by the ``scan`` method.
DEFAULT_SCAN = 64


# --------------------------------------------------------------------------------------------
# Results


class LimitCycle(eqx.Module):
    """One harmonic-balance solution (or a batch / branch array of them; NaN where none).

    Attributes:
        theta_x0: roll amplitude [rad] (> 0; the phase reference, theta_x = theta_x0 cos lam t).
        xi0: scaled lag amplitude sqrt(xi~c^2 + xi~s^2) (physical lag = xi0 / kappa [rad]).
        phi0: lag phase [rad], xi~_k = xi0 sin((Omega - lam) t + 2 pi k / N + phi0).
        lam: whirl frequency in the fixed frame [Hz]; 0 < lam < Omega.
        xi_c, xi_s: xi0 cos phi0, xi0 sin phi0.
        theta_zc, theta_zs, theta_z0: pitch cosine / sine amplitudes and sqrt(zc^2 + zs^2) [rad]
            (0 for the roll fuselage).
        converged: Newton converged to a root that passed every check (see the module docstring).
        residual_norm: max-norm of the normalised residual (equations / theta_x0) at the solution.
        iterations: Newton steps taken (method seeds), or the bracket refinement steps of the
            whirl-frequency root (method scan).
        y: the normalised unknowns (u, w, [z_c, z_s,] log theta_x0, lam): a seed for a later solve.
    """

    theta_x0: jax.Array
    xi0: jax.Array
    phi0: jax.Array
    lam: jax.Array
    xi_c: jax.Array
    xi_s: jax.Array
    theta_zc: jax.Array
    theta_zs: jax.Array
    theta_z0: jax.Array
    converged: jax.Array
    residual_norm: jax.Array
    iterations: jax.Array
    y: jax.Array


class LimitCycles(eqx.Module):
    """All distinct limit cycles per rotor speed: ``branches`` has a trailing axis of size
    ``max_branches`` (ascending theta_x0, NaN / converged=False past the last one found).

    Attributes:
        Omega: rotor speeds [Hz], shape ``batch``.
        branches: a ``LimitCycle`` whose fields have shape ``batch + (max_branches,)``
            (``y``: ``batch + (max_branches, n_unknowns)``).
        n_branches: number of distinct limit cycles stored per point (<= max_branches).
        n_found: number of distinct limit cycles found (> n_branches when some did not fit).
    """

    Omega: jax.Array
    branches: LimitCycle
    n_branches: jax.Array
    n_found: jax.Array

    def __getattr__(self, name):
        # Convenience: result.theta_x0 is result.branches.theta_x0.
        if name in LimitCycle.__dataclass_fields__:
            return getattr(self.branches, name)
        raise AttributeError(name)


class HBOnset(eqx.Module):
    """Harmonic-balance onset speeds (amplitude -> 0), ascending, NaN-padded to ``max_onsets``.

    Attributes:
        Omega: onset rotor speeds [Hz], shape ``batch + (max_onsets,)``.
        lam: whirl frequency at onset [Hz].
        u, w: lag shape at onset, xi~c / theta_x0 and xi~s / theta_x0.
        converged, residual_norm, iterations: as in ``LimitCycle``.
        n_onsets: number of distinct onset speeds stored.
    """

    Omega: jax.Array
    lam: jax.Array
    u: jax.Array
    w: jax.Array
    converged: jax.Array
    residual_norm: jax.Array
    iterations: jax.Array
    n_onsets: jax.Array


# --------------------------------------------------------------------------------------------
# Options


def _check_count(name: str, value, least: int = 1) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < least:
        raise ValueError(f"{name}: must be an integer >= {least}, got {value!r}")


def _check_positive(name: str, value) -> None:
    if isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool):
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{name}: must be a finite number > 0, got {value!r}")
    elif isinstance(value, bool) or isinstance(value, str):
        raise ValueError(f"{name}: must be a finite number > 0, got {value!r}")


def _check_seeds(name: str, values) -> None:
    if isinstance(values, jax.core.Tracer):
        return
    arr = np.asarray(values, dtype=float)
    if arr.ndim != 1 or arr.size < 1 or not np.all(np.isfinite(arr)) or not np.all(arr > 0):
        raise ValueError(f"{name}: must be a non-empty 1-D sequence of finite numbers > 0, got {values!r}")


class HBOptions(eqx.Module):
    """Options of the harmonic-balance limit cycles (``limit_cycles``, ``solve_limit_cycle``).

    Attributes:
        method: ``scan`` (every cycle from the whirl-frequency equation, ``whirl_scan``; the
            default) or ``seeds`` (Newton from multiblade-mode seeds; also used, point by point,
            where the pitch gear is nonlinear, and always for an elastomeric blade damper or a
            tabulated gear). Static.
        n_scan: whirl frequencies the scan samples in each interval (static, >= 8).
        nonzero: which gear coefficients (of SEARCH_COEFFICIENTS: m_hx, m_dx, m_hz, m_dz) may be
            non-zero in the batch, a hint for compiled code whose values are traced (the sweep
            kernel gives it); None reads the values where they are concrete and otherwise compiles
            every variant. Static.
        seed_amplitudes: roll amplitudes theta_x0 [rad] to seed Newton at (the values are dynamic,
            the count is static).
        n_modes: how many least-stable coupled multiblade modes seed (each at every amplitude;
            static).
        max_branches: size of the trailing branch axis of ``LimitCycles`` (static).
        rtol, atol: Newton tolerances on the normalised unknowns; ``atol`` also bounds the
            normalised residual max-norm of a reported root (dynamic: changing them never
            recompiles).
        max_steps: Newton iterations per seed (static).

    seed_amplitudes, n_modes, rtol and max_steps serve the seeded search; ``solve_limit_cycle``
    reads rtol, atol and max_steps only. Immutable; concrete values are checked on construction
    (ValueError naming the field).
    """

    seed_amplitudes: tuple = DEFAULT_SEED_AMPLITUDES
    n_modes: int = eqx.field(static=True, default=2)
    max_branches: int = eqx.field(static=True, default=4)
    rtol: float = 1e-10
    atol: float = 1e-10
    max_steps: int = eqx.field(static=True, default=64)
    method: str = eqx.field(static=True, default="scan")
    n_scan: int = eqx.field(static=True, default=DEFAULT_SCAN)
    nonzero: tuple | None = eqx.field(static=True, default=None)

    def __check_init__(self):
        if self.method not in HB_METHODS:
            raise ValueError(f"method: must be one of {', '.join(HB_METHODS)}, got {self.method!r}")
        if self.nonzero is not None and not (isinstance(self.nonzero, tuple)
                                             and all(isinstance(n, str) for n in self.nonzero)):
            raise ValueError(f"nonzero: must be None or a tuple of parameter names, got {self.nonzero!r}")
        _check_count("n_scan", self.n_scan, least=8)
        _check_seeds("seed_amplitudes", self.seed_amplitudes)
        for name in ("n_modes", "max_branches", "max_steps"):
            _check_count(name, getattr(self, name))
        for name in ("rtol", "atol"):
            _check_positive(name, getattr(self, name))


class HBOnsetOptions(eqx.Module):
    """Options of the harmonic-balance onset search (``hb_onset``).

    Attributes:
        seed_ratios: Newton seeds, as multiples of the Coleman critical speed
            (``multiblade.coleman_critical_speed``: P_x / (1 - nu0) without a lag spring; values
            dynamic, count static).
        max_onsets: size of the trailing onset axis of ``HBOnset`` (static).
        rtol, atol: Newton tolerances; ``atol`` also bounds the residual of a reported onset
            (dynamic).
        max_steps: Newton iterations per seed (static).
    """

    seed_ratios: tuple = DEFAULT_ONSET_SEED_RATIOS
    max_onsets: int = eqx.field(static=True, default=4)
    rtol: float = 1e-12
    atol: float = 1e-12
    max_steps: int = eqx.field(static=True, default=64)

    def __check_init__(self):
        _check_seeds("seed_ratios", self.seed_ratios)
        for name in ("max_onsets", "max_steps"):
            _check_count(name, getattr(self, name))
        for name in ("rtol", "atol"):
            _check_positive(name, getattr(self, name))


# --------------------------------------------------------------------------------------------
# Checks


def check_rotor(params: RotorParams) -> None:
    """Raise TypeError / ValueError unless ``params`` is a rotor harmonic balance applies to:
    N >= 3, linear geometry, identical blades."""
    if not isinstance(params, RotorParams):
        raise TypeError(f"params: expected RotorParams, got {type(params).__name__}")
    require_cyclic_rotor(params, _ANALYSIS)
    require_linear_geometry(params, _ANALYSIS)
    require_equal_blades(params, _ANALYSIS)


def _float(x):
    return jnp.asarray(x, dtype=jnp.result_type(float))


def _check_options(options, cls) -> None:
    if not isinstance(options, cls):
        raise TypeError(f"options: expected {cls.__name__}, got {type(options).__name__}")


# --------------------------------------------------------------------------------------------
# Seeds from the multiblade eigenvectors


def mode_seeds(params: RotorParams, Omega, n_modes: int):
    """Normalised seeds (log theta_x0 = 0) from the n_modes least-stable coupled modes.

    Only modes with 0 < Im s < Omega are eligible (the regressing whirl); when fewer exist the
    least-stable eligible one is repeated. Not differentiated (eig has no eigenvector JVP, and a
    seed needs none).
    """
    params, Omega = jax.lax.stop_gradient((params, Omega))
    A = coupled_state_matrix(params, Omega)
    n_q = A.shape[0] // 2
    eigenvalues, eigenvectors = jnp.linalg.eig(A)
    frequency = jnp.imag(eigenvalues)
    eligible = (frequency > 0) & (frequency < Omega)
    key = jnp.where(eligible, jnp.real(eigenvalues), -jnp.inf)
    order = jnp.argsort(-key)
    picks = order[:n_modes]
    picks = jnp.where(eligible[picks], picks, order[0])
    seeds = hbm.linear_mode_to_normalized(params, eigenvalues[picks], eigenvectors[:n_q, picks].T)
    # A mode without roll motion cannot be normalised by theta_x: fall back to a generic whirl.
    fallback = _generic_seed(params, Omega)
    ok = jnp.all(jnp.isfinite(seeds), axis=-1, keepdims=True) & (jnp.max(jnp.abs(seeds), axis=-1, keepdims=True) < 1e6)
    return jnp.where(ok, seeds, fallback[None, :])


def _generic_seed(params: RotorParams, Omega):
    lam = jnp.clip(params.P_x, 0.05 * Omega, 0.95 * Omega)
    zero = jnp.zeros_like(lam)
    if params.pitch:
        return jnp.stack([zero, zero + 0.5, zero, zero, zero, lam])
    return jnp.stack([zero, zero + 0.5, zero, lam])


def linear_seed(params: RotorParams, Omega, theta_x0=1.0, mode: int = 0):
    """Normalised unknowns y from the ``mode``-th least-stable coupled multiblade mode (0: the
    least stable) with 0 < Im s < Omega [Hz], scaled to roll amplitude theta_x0 [rad].

    Batched as ``limit_cycles`` (params, Omega and theta_x0 broadcast); y on the last axis."""
    i_log = hbm.num_unknowns(params) - 2

    def point(p, w, a):
        return mode_seeds(p, w, mode + 1)[mode].at[i_log].set(jnp.log(a))

    return map_batch(point, params, _float(Omega), _float(theta_x0), names=("Omega", "theta_x0"))


# --------------------------------------------------------------------------------------------
# Newton


def _newton(residual_fn, y0, args, rtol, atol, max_steps: int, lower=None, upper=None):
    options = {}
    if lower is not None:
        options = dict(lower=lower, upper=upper)
    sol = optx.root_find(
        residual_fn, optx.Newton(rtol=rtol, atol=atol), y0, args,
        options=options, max_steps=max_steps, throw=False,
    )
    return sol.value, sol.result == optx.RESULTS.successful, sol.stats["num_steps"]


def _lc_residual(y, args):
    params, Omega = args
    return hbm.normalized_residual(params, Omega, y)


def _amplitude_bounds(n: int):
    lower = jnp.full((n,), -jnp.inf).at[n - 2].set(LOG_AMPLITUDE_BOUNDS[0])
    upper = jnp.full((n,), jnp.inf).at[n - 2].set(LOG_AMPLITUDE_BOUNDS[1])
    return lower, upper


def solve_point(params, Omega, y0, rtol, atol, max_steps: int):
    """One Newton solve; returns a LimitCycle with NaN where the root fails a check."""
    n = hbm.num_unknowns(params)
    lower, upper = _amplitude_bounds(n)
    y, success, steps = _newton(_lc_residual, y0, (params, Omega), rtol, atol, max_steps, lower, upper)
    return _package(params, Omega, y, success, steps, atol)


def _package(params, Omega, y, success, steps, atol) -> LimitCycle:
    n = hbm.num_unknowns(params)
    res = jnp.max(jnp.abs(hbm.normalized_residual(params, Omega, y)))
    lam = y[n - 1]
    log_a = y[n - 2]
    valid = (success & jnp.all(jnp.isfinite(y)) & (lam > 0) & (lam < Omega) & (res < atol)
             & (log_a > LOG_AMPLITUDE_BOUNDS[0]) & (log_a < LOG_AMPLITUDE_BOUNDS[1]))
    x = hbm.to_physical(params, y)
    xi_c, xi_s, theta_x0 = x[0], x[1], x[2]
    if params.pitch:
        theta_zc, theta_zs = x[3], x[4]
    else:
        theta_zc = theta_zs = jnp.zeros_like(theta_x0)
    nan = jnp.nan
    mask = lambda v: jnp.where(valid, v, nan)  # noqa: E731
    return LimitCycle(
        theta_x0=mask(theta_x0),
        xi0=mask(jnp.sqrt(xi_c**2 + xi_s**2)),
        phi0=mask(jnp.arctan2(xi_s, xi_c)),
        lam=mask(lam),
        xi_c=mask(xi_c),
        xi_s=mask(xi_s),
        theta_zc=mask(theta_zc),
        theta_zs=mask(theta_zs),
        theta_z0=mask(jnp.sqrt(theta_zc**2 + theta_zs**2)),
        converged=valid,
        residual_norm=res,
        iterations=steps,
        y=jnp.where(valid, y, nan),
    )


def _distinct(keys, valid, size: int):
    """Indices of the distinct valid entries, ascending in keys[:, 0], padded to ``size``.

    keys: (M, k) comparison keys (first column sorts); two entries are the same when every key
    differs by less than DEDUP_TOL (the first of them is kept). Returns (index (size,), filled
    (size,), n_found). Pairwise comparisons and one scatter: no sort (slow under vmap on CPU).
    """
    m = keys.shape[0]
    close = jnp.all(jnp.abs(keys[:, None, :] - keys[None, :, :]) < DEDUP_TOL, axis=-1)
    earlier = jnp.tril(jnp.ones((m, m), dtype=bool), k=-1)
    duplicate = jnp.any(close & earlier & valid[None, :], axis=1)
    keep = valid & ~duplicate
    first = keys[:, 0]
    below = (first[None, :] < first[:, None]) | ((first[None, :] == first[:, None]) & earlier)
    rank = jnp.sum(below & keep[None, :], axis=1)
    dest = jnp.where(keep & (rank < size), rank, size)
    index = jnp.zeros((size + 1,), dtype=jnp.int32).at[dest].set(jnp.arange(m, dtype=jnp.int32))[:size]
    filled = jnp.zeros((size + 1,), dtype=bool).at[dest].set(keep)[:size]
    return index, filled, jnp.sum(keep)


def _pick(index, filled, tree):
    def pick(v):
        chosen = v[index]
        blank = jnp.nan if jnp.issubdtype(v.dtype, jnp.floating) else jnp.zeros((), v.dtype)
        f = filled.reshape(filled.shape + (1,) * (chosen.ndim - 1))
        return jnp.where(f, chosen, blank)

    return jax.tree_util.tree_map(pick, tree)


def _solve_small(A, b):
    """x with A x = b for one small square A (4 x 4 or 6 x 6): Gaussian elimination with partial
    pivoting, unrolled in array operations. No LAPACK call: jaxlib's batched LAPACK kernels wait on
    XLA's CPU thread pool and can hang a large batch (``gr_jax.runtime``), and for these sizes the
    unrolled form is faster under vmap."""
    n = A.shape[-1]
    M = jnp.concatenate([A, b[:, None]], axis=1)
    rows = jnp.arange(n)
    for k in range(n):
        pivot = k + jnp.argmax(jnp.abs(M[k:, k]))
        swapped = jnp.where(rows[:, None] == k, M[pivot], jnp.where(rows[:, None] == pivot, M[k], M))
        M = swapped
        factor = jnp.where(rows > k, M[:, k] / M[k, k], 0.0)
        M = M - factor[:, None] * M[k][None, :]
    x = jnp.zeros((n,), M.dtype)
    for k in reversed(range(n)):
        x = x.at[k].set((M[k, n] - jnp.dot(M[k, :n], x)) / M[k, k])
    return x


def _newton_step(params, Omega, y):
    """y - J^-1 r(y) on the full normalised equations (y unchanged where the step is not finite)."""
    r = hbm.normalized_residual(params, Omega, y)
    J = jax.jacfwd(lambda z: hbm.normalized_residual(params, Omega, z))(y)
    step = _solve_small(J, r)
    return jnp.where(jnp.all(jnp.isfinite(step)), y - step, y)


@jax.custom_jvp
def _implicit_root(params, Omega, y, valid):
    """A root y of the full normalised equations, returned as is; its derivative with respect to
    params and Omega is the implicit function theorem's, -J^-1 dr (J = dr/dy at the root), so
    the scan's cycles differentiate like Newton's (``solve_limit_cycle``) at no cost until asked.
    Where ``valid`` is False (an empty branch slot) the derivative is 0, with J replaced by the
    identity so that neither the derivative nor its transpose meets a singular matrix."""
    return y


@_implicit_root.defjvp
def _implicit_root_jvp(primals, tangents):
    params, Omega, y, valid = primals
    d_params, d_Omega, _, _ = tangents
    _, r_dot = jax.jvp(lambda p, w: hbm.normalized_residual(p, w, y), (params, Omega), (d_params, d_Omega))
    J = jax.jacfwd(lambda z: hbm.normalized_residual(params, Omega, z))(y)
    ok = valid & jnp.all(jnp.isfinite(J))
    J = jnp.where(ok, J, jnp.eye(J.shape[-1], dtype=J.dtype))
    return y, -jnp.linalg.solve(J, jnp.where(ok, r_dot, 0.0))


def _bracket_point(params, Omega, atol, max_branches: int, n_scan: int, gear_terms: tuple):
    """Every limit cycle at one speed from the whirl-frequency scan (``whirl_scan``)."""
    from . import whirl_scan as ws

    fixed, Omega_fixed = jax.lax.stop_gradient((params, Omega))
    lo, hi = ws.search_intervals(fixed, Omega_fixed, n_scan, max_branches)

    def roots_of(residual):
        lams, found = jax.vmap(lambda a, b: ws.scan_roots(residual, a, b, n_scan, max_branches))(lo, hi)
        return lams.reshape(-1), found.reshape(-1)

    lams, found = roots_of(lambda lam: ws.primary_residual(fixed, Omega_fixed, lam, gear_terms))
    y, ok = jax.vmap(lambda lam: ws.primary_cycles(fixed, Omega_fixed, lam, gear_terms))(lams)   # (roots, k, n)
    n = y.shape[-1]
    ys, oks = [y.reshape(-1, n)], [(found[:, None] & ok).reshape(-1)]
    if len(gear_terms) == 2:   # both a hydraulic and a dry-friction part: a second gear root
        lams, found = roots_of(lambda lam: ws.secondary_residual(fixed, Omega_fixed, lam))
        y, ok = jax.vmap(lambda lam: ws.nonlinear_gear_cycle(fixed, Omega_fixed, lam, 0))(lams)
        ys.append(y)
        oks.append(found & ok)
    y = jnp.concatenate(ys)
    ok = jnp.concatenate(oks)
    steps = jnp.full((), ws.ILLINOIS_STEPS, jnp.int32)
    # The roots' own checks here; the full equations are checked on the cycles kept (_package).
    log_a, lam = y[:, n - 2], y[:, n - 1]
    ok = (ok & jnp.all(jnp.isfinite(y), axis=-1) & (lam > 0) & (lam < Omega_fixed)
          & (log_a > LOG_AMPLITUDE_BOUNDS[0]) & (log_a < LOG_AMPLITUDE_BOUNDS[1]))
    keys = jnp.stack([log_a, lam / Omega_fixed], axis=-1)
    index, filled, n_found = _distinct(keys, ok, max_branches)
    # Differentiable through the implicit function theorem (no work unless differentiated).
    y_chosen = jnp.where(filled[:, None], y[index], 0.0)
    # Two Newton steps on the full equations: the root of the reduced equation is exact to
    # rounding, but rebuilding y from it can lose digits next to the ends of the interval (near
    # K_p = 0, xi~ grows like 1/sqrt(K_p); next to a gear-friction edge theta_x0 = (4/pi) m_dx / c
    # with c a difference of nearly equal dampings): each step squares that error.
    y_chosen = jax.vmap(lambda yy: _newton_step(fixed, Omega_fixed, _newton_step(fixed, Omega_fixed, yy)))(y_chosen)
    y_chosen = jnp.where(filled[:, None] & jnp.isfinite(y_chosen), y_chosen, 0.0)
    y_root = jax.vmap(lambda yy, good: _implicit_root(params, Omega, yy, good))(y_chosen, filled)
    branches = jax.vmap(lambda yy, good: _package(params, Omega, yy, good, steps, atol))(y_root, filled)
    # A kept root that fails the full equations' check is not a cycle: it leaves the count too.
    rejected = jnp.sum(filled & ~branches.converged)
    return branches, jnp.sum(branches.converged), n_found - rejected


def _limit_cycles_point(params, Omega, log_seeds, rtol, atol, max_steps, max_branches, n_modes):
    directions = mode_seeds(params, Omega, n_modes)  # (n_modes, n)
    n = directions.shape[-1]
    y0 = jnp.broadcast_to(directions[:, None, :], (n_modes, log_seeds.shape[0], n))
    y0 = y0.at[:, :, n - 2].set(jnp.broadcast_to(log_seeds[None, :], (n_modes, log_seeds.shape[0])))
    y0 = y0.reshape(-1, n)
    sols = jax.vmap(lambda y: solve_point(params, Omega, y, rtol, atol, max_steps))(y0)
    keys = jnp.stack([sols.y[:, n - 2], sols.y[:, n - 1] / Omega], axis=-1)
    index, filled, n_found = _distinct(keys, sols.converged, max_branches)

    def pick(v):
        chosen = v[index]
        blank = jnp.nan if jnp.issubdtype(v.dtype, jnp.floating) else jnp.zeros((), v.dtype)
        f = filled.reshape(filled.shape + (1,) * (chosen.ndim - 1))
        return jnp.where(f, chosen, blank)

    branches = jax.tree_util.tree_map(pick, sols)
    return branches, jnp.sum(filled), n_found


@functools.partial(jax.jit, static_argnames=("max_steps", "max_branches", "n_modes", "method", "n_scan",
                                             "gear_terms"))
def _limit_cycles_core(params, Omega, log_seeds, rtol, atol, *, max_steps, max_branches, n_modes, method, n_scan,
                       gear_terms):
    """method: "seeds", "scan", or "scan+seeds" (the scan where the pitch gear is linear, the seeds
    where it is not: the scan's reduction needs a linear pitch gear)."""

    def seeded(p, w):
        return _limit_cycles_point(p, w, log_seeds, rtol, atol, max_steps, max_branches, n_modes)

    def point(p, w):
        if method == "seeds":
            branches, n_branches, n_found = seeded(p, w)
        else:
            branches, n_branches, n_found = _bracket_point(p, w, atol, max_branches, n_scan, gear_terms)
            if method == "scan+seeds":
                other = seeded(p, w)
                linear = (p.m_hz == 0) & (p.m_dz == 0)
                branches, n_branches, n_found = jax.tree_util.tree_map(
                    lambda a, b: jnp.where(linear, a, b), (branches, n_branches, n_found), other)
        return LimitCycles(Omega=w, branches=branches, n_branches=n_branches, n_found=n_found)

    return map_batch(point, params, Omega, names=("Omega",))


#: Gear coefficients whose presence changes the compiled search (``HBOptions.nonzero``).
SEARCH_COEFFICIENTS = ("m_hx", "m_dx", "m_hz", "m_dz")


def _may_be_nonzero(params: RotorParams, options: "HBOptions") -> dict[str, str]:
    """For each of SEARCH_COEFFICIENTS: "none" (zero at every point), "all" or "some" (also when
    the values are traced and ``options.nonzero`` gives no hint)."""
    out = {}
    for name in SEARCH_COEFFICIENTS:
        if options.nonzero is not None:
            out[name] = "some" if name in options.nonzero else "none"
            continue
        try:
            values = np.asarray(getattr(params, name)) != 0
        except (jax.errors.TracerArrayConversionError, jax.errors.ConcretizationTypeError):
            out[name] = "some"
            continue
        out[name] = "none" if not values.any() else ("all" if values.all() else "some")
    return out


def _search_plan(params: RotorParams, options: "HBOptions") -> tuple[str, bool]:
    """(method, gear_terms): the search actually compiled. ``seeds`` for a rotor whose pitch
    gear is nonlinear (m_hz or m_dz > 0), where the whirl-frequency reduction does not apply;
    both, selected per point, where only some points have one; ``seeds`` too for an
    elastomeric blade damper and for a tabulated gear, which the reduction does not cover
    (``whirl_scan``). gear_terms: those of m_hx, m_dx that may be non-zero (the forms of the
    reduced equation compiled; a second gear root with both)."""
    present = _may_be_nonzero(params, options)
    gear_terms = tuple(name for name in ("m_hx", "m_dx") if present[name] != "none")
    if options.method == "seeds" or params.blade_damper == "elastomeric" or params.gear_table is not None:
        return "seeds", gear_terms
    if params.pitch:
        pitch = [present["m_hz"], present["m_dz"]]
        if "all" in pitch:
            return "seeds", gear_terms
        if "some" in pitch:
            return "scan+seeds", gear_terms
    return "scan", gear_terms


def limit_cycles(params: RotorParams, Omega, *, options: HBOptions = HBOptions()) -> LimitCycles:
    """Every distinct non-trivial harmonic-balance limit cycle at each rotor speed.

    Args:
        params: ``RotorParams`` (N >= 3, linear geometry, identical blades; roll or roll_pitch),
            optionally with leading batch axes on its leaves (``gr_jax.batching``).
        Omega: rotor speed(s) [Hz], any shape broadcastable with the parameter batch.
        options: ``HBOptions`` (seed amplitudes and modes, max_branches, Newton tolerances and
            max_steps).

    Returns:
        ``LimitCycles``: fields ``batch + (max_branches,)``, ascending theta_x0, NaN-padded; with
        dry friction in the blades the smaller of two roots is typically the unstable threshold
        cycle, the larger the stable one (docs/model.md section 5). Stability is not computed here.
        Raises ValueError naming the argument for shapes that do not broadcast.
    """
    check_rotor(params)
    _check_options(options, HBOptions)
    log_seeds = jnp.log(_float(options.seed_amplitudes)).reshape(-1)
    method, gear_terms = _search_plan(params, options)
    return _limit_cycles_core(params, _float(Omega), log_seeds, _float(options.rtol), _float(options.atol),
                              max_steps=int(options.max_steps), max_branches=int(options.max_branches),
                              n_modes=int(options.n_modes), method=method, n_scan=int(options.n_scan),
                              gear_terms=gear_terms)


@functools.partial(jax.jit, static_argnames=("max_steps",))
def _solve_core(params, Omega, y0, rtol, atol, *, max_steps):
    point = lambda p, w, y: solve_point(p, w, jax.lax.stop_gradient(y), rtol, atol, max_steps)  # noqa: E731
    return map_batch(point, params, Omega, y0, names=("Omega", "y0"), core_ndims=(0, 1))


def solve_limit_cycle(
    params: RotorParams,
    Omega,
    y0=None,
    *,
    theta_x0_seed=1.0,
    mode: int = 0,
    options: HBOptions = HBOptions(),
) -> LimitCycle:
    """One Newton solve of the harmonic balance per rotor and rotor speed; differentiable.

    Args:
        params: ``RotorParams``, optionally with leading batch axes (``gr_jax.batching``).
        Omega: rotor speed [Hz] (leading axes broadcast with the rotor's).
        y0: normalised seed (u, w, [z_c, z_s,] log theta_x0, lam), leading axes broadcast with
            the batch; default ``linear_seed(params, Omega, theta_x0_seed, mode)``. Seeds are not
            differentiated.
        theta_x0_seed: roll amplitude [rad] of the default seed; mode: which least-stable mode.
        options: ``HBOptions`` (rtol, atol and max_steps are used).

    Returns:
        ``LimitCycle`` with fields of the batch shape (NaN and converged=False when the root fails
        a check). ``jax.grad`` of any field with respect to params' leaves or Omega goes through
        the implicit function theorem at the root (optimistix's ImplicitAdjoint), not through the
        Newton iterations.
    """
    check_rotor(params)
    _check_options(options, HBOptions)
    Omega = _float(Omega)
    if y0 is None:
        y0 = linear_seed(params, Omega, theta_x0_seed, mode)
    return _solve_core(params, Omega, _float(y0), _float(options.rtol), _float(options.atol),
                       max_steps=int(options.max_steps))


# --------------------------------------------------------------------------------------------
# Onset: the a -> 0 limit, with Omega as an unknown


def _onset_residual(z, params):
    return hbm.onset_residual(params, z)


def _onset_point(params, ratios, rtol, atol, max_steps, max_onsets):
    n = hbm.num_unknowns(params)
    critical = coleman_critical_speed(params)
    Omegas = jax.lax.stop_gradient(critical) * ratios

    def one(Omega_seed):
        mode = mode_seeds(params, Omega_seed, 1)[0]
        z0 = jnp.concatenate([mode[: n - 2], mode[n - 1:], Omega_seed[None]])
        z, success, steps = _newton(_onset_residual, z0, params, rtol, atol, max_steps)
        res = jnp.max(jnp.abs(hbm.onset_residual(params, z)))
        Omega, lam = z[n - 1], z[n - 2]
        valid = (success & jnp.all(jnp.isfinite(z)) & (Omega > 0) & (lam > 0) & (lam < Omega)
                 & (res < atol))
        return z, valid, res, steps

    z, valid, res, steps = jax.vmap(one)(Omegas)
    keys = (z[:, n - 1] / critical)[:, None]
    index, filled, _ = _distinct(keys, valid, max_onsets)
    pick = lambda v: jnp.where(filled, v[index], jnp.nan)  # noqa: E731
    return HBOnset(
        Omega=pick(z[:, n - 1]),
        lam=pick(z[:, n - 2]),
        u=pick(z[:, 0]),
        w=pick(z[:, 1]),
        converged=filled,
        residual_norm=pick(res),
        iterations=jnp.where(filled, steps[index], 0),
        n_onsets=jnp.sum(filled),
    )


@functools.partial(jax.jit, static_argnames=("max_steps", "max_onsets"))
def _onset_core(params, ratios, rtol, atol, *, max_steps, max_onsets):
    return map_batch(lambda p: _onset_point(p, ratios, rtol, atol, max_steps, max_onsets), params)


def hb_onset(params: RotorParams, *, options: HBOnsetOptions = HBOnsetOptions()) -> HBOnset:
    """Rotor speeds where the harmonic-balance limit-cycle amplitude goes to zero.

    Solves the theta_x0 -> 0 limit of the normalised equations (``models.harmonic_balance.
    onset_residual``) for (u, w, [z_c, z_s,] lam, Omega) together, by Newton from seeds at
    ``options.seed_ratios`` x the Coleman critical speed (``multiblade.coleman_critical_speed``,
    P_x / (1 - nu0) without a lag spring) with the multiblade eigenvector there. For a hydraulic
    damper these are the ends of the branch of limit cycles; they differ slightly from the exact multiblade stability boundary because harmonic balance
    keeps only the regressing whirl (docs/model.md section 6). Dry friction has no small-amplitude
    limit and is left out (see ``onset_residual``).

    params: ``RotorParams``, optionally batched (``gr_jax.batching``); options: ``HBOnsetOptions``.
    Returns ``HBOnset`` with fields ``batch + (max_onsets,)``, ascending Omega, NaN-padded.
    """
    check_rotor(params)
    _check_options(options, HBOnsetOptions)
    ratios = _float(options.seed_ratios).reshape(-1)
    return _onset_core(params, ratios, _float(options.rtol), _float(options.atol),
                       max_steps=int(options.max_steps), max_onsets=int(options.max_onsets))
