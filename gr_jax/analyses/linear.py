"""Linear stability of the trivial solution: multiblade (Coleman) eigenvalues (docs/model.md section 6).

The linear system is ``parameters.linearized(params)``: only the viscous coefficients n_b, n_x,
n_z and the inertia couplings enter (hydraulic laws have zero slope at rest; dry friction has no
linearisation and is dropped). For N >= 3 identical blades the multiblade transformation gives
constant coefficients: the cyclic pair (xi_s, xi_c) couples with the fuselage
(``models.multiblade.coupled_state_matrix``); the N - 2 remaining blade modes (collective,
differential, higher cyclic) are the isolated rotating blade.

Units: the rates of the parameters are in Hz and used as angular rates, so an eigenvalue s has
Im s = modal frequency [Hz] and Re s = growth rate [Hz] (amplitude ~ exp(2 pi Re(s) t), t in s).
The rotor speed ``Omega`` is in Hz throughout this module.

Everything here is pure and jit-able; only Python structure (N, fuselage, and the static options
``num``, ``max_bands``, ``max_iter`` of ``BandsOptions``) is static. Batches follow
``gr_jax.batching``: a RotorParams with leading batch dimensions on its leaves, broadcast against
those of ``Omega`` (or of ``Omega_min`` / ``Omega_max``); every result field carries the batch
shape in front. The eigenvalues come from LAPACK's ``geev``, on the host also when JAX computes
on a GPU (``gr_jax.linalg``).
"""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..batching import map_batch
from ..linalg import eig, eigvals
from ..models.multiblade import (
    coupled_dofs, coupled_matrices, coupled_state_matrix, lag_stiffness, reactionless_eigenvalues,
    rotating_lag_frequency,
)
from ..parameters import RotorParams, first_blade, linear_system, require_cyclic_rotor

_FLOAT = jnp.float64


def _as_float(x) -> jax.Array:
    # A Python float would be static under eqx.filter_jit (one compile per value): make it an array.
    return jnp.asarray(x, dtype=_FLOAT)


def _sort_by_real_descending(eigenvalues: jax.Array) -> jax.Array:
    """Sort by real part descending; ties (conjugate pairs) by imaginary part descending."""
    order = jnp.lexsort((-jnp.imag(eigenvalues), -jnp.real(eigenvalues)))
    return eigenvalues[order]


# --------------------------------------------------------------------------------------------
# Eigenvalues


def _coupled_eig(params: RotorParams, Omega):
    return eig(coupled_state_matrix(params, Omega))


def coupled_eigenvalues(params: RotorParams, Omega) -> jax.Array:
    """Eigenvalues [Hz] of the coupled cyclic-lag / fuselage block, sorted by real part descending.

    params: any RotorParams with N >= 3 (only its viscous coefficients enter); Omega: rotor
    speed [Hz]. Returns 6 complex values for the roll fuselage, 8 for roll and pitch (after the
    batch shape). Raises ValueError for N < 3.
    """
    return linear_stability(params, Omega).coupled_eigenvalues


def multiblade_eigenvalues(params: RotorParams, Omega) -> jax.Array:
    """All 2 (N + 1) (roll) or 2 (N + 2) (roll and pitch) eigenvalues [Hz] of the linear system.

    The coupled block (``coupled_eigenvalues``) plus N - 2 reactionless blade modes, each the
    pair -n_b +/- sqrt(n_b^2 - nu0^2 Omega^2 - omega_lag^2). Sorted by real part descending (conjugates: the
    positive imaginary part first). Omega: rotor speed [Hz]. Batched as ``linear_stability``
    (the eigenvalues on the last axis). Raises ValueError for N < 3.
    """
    return linear_stability(params, Omega).eigenvalues


# --------------------------------------------------------------------------------------------
# The least-stable coupled mode


def _critical_from_eig(eigenvalues, eigenvectors, n_dofs: int):
    # Of each conjugate pair take the member with Im >= 0 (the positive modal frequency).
    score = jnp.where(jnp.imag(eigenvalues) >= 0, jnp.real(eigenvalues), -jnp.inf)
    k = jnp.argmax(score)
    shape_q = eigenvectors[:n_dofs, k]
    # theta_x is the phase and amplitude reference (as in the harmonic-balance ansatz).
    return eigenvalues[k], (shape_q / shape_q[2]).at[2].set(1.0)


def critical_mode(params: RotorParams, Omega) -> tuple[jax.Array, jax.Array]:
    """The least-stable coupled mode: (eigenvalue [Hz], mode shape in multiblade dofs).

    Of the coupled block's eigenvalues with Im s >= 0, the one with the largest real part; its
    eigenvector restricted to the displacements q = (xi_s, xi_c, theta_x[, theta_z])
    (``models.multiblade.coupled_dofs``), scaled so that the theta_x entry is exactly 1 + 0j.

    Meaning of the shape: with s = g + i lam, the motion is q(tau) = Re(q_hat exp(s tau)),
    tau = 2 pi t. So theta_x = cos(lam tau) and, in the harmonic-balance ansatz of docs/model.md
    section 5 (theta_x0 = 1), xi~c = Re(q_hat[0]), xi~s = -Im(q_hat[0]) for the regressing
    whirl, which has q_hat[1] ~ 1j * q_hat[0]; theta_zc = Re(q_hat[3]), theta_zs = -Im(q_hat[3]).
    A mode with (almost) no roll content, e.g. a pure pitch mode of an anisotropic fuselage,
    makes the scaling by theta_x ill-conditioned. Omega: rotor speed [Hz]; batched as
    ``linear_stability``. Raises ValueError for N < 3.
    """
    result = linear_stability(params, Omega)
    return result.critical_eigenvalue, result.critical_mode


# --------------------------------------------------------------------------------------------
# Stability summary


class LinearStability(NamedTuple):
    """Linear stability of the trivial solution at one rotor speed (rates in Hz); for a batch
    every field has the batch shape in front.

    Attributes:
        growth_rate: largest real part of all eigenvalues [Hz]; > 0 is ground resonance.
        stable: growth_rate < 0 (asymptotic stability). An undamped system outside the band is
            marginal, its growth_rate ~ +/-1e-15 of round-off, so `stable` is then arbitrary.
        eigenvalues: all multiblade eigenvalues [Hz], sorted by real part descending.
        coupled_eigenvalues: those of the coupled cyclic-fuselage block, sorted the same way.
        modal_frequencies: the n largest imaginary parts of the coupled block [Hz], ascending
            (n = 3 roll, 4 roll and pitch): the positive modal frequencies; an overdamped
            (real) pair would show as a 0 here.
        critical_eigenvalue: the least-stable coupled eigenvalue with Im >= 0 [Hz].
        critical_frequency: its imaginary part [Hz] (the whirl frequency lam of the onset).
        critical_mode: its shape q = (xi_s, xi_c, theta_x[, theta_z]), theta_x = 1
            (see ``critical_mode``).
    """

    growth_rate: jax.Array
    stable: jax.Array
    eigenvalues: jax.Array
    coupled_eigenvalues: jax.Array
    modal_frequencies: jax.Array
    critical_eigenvalue: jax.Array
    critical_frequency: jax.Array
    critical_mode: jax.Array


@eqx.filter_jit
def _linear_stability(params: RotorParams, Omega) -> LinearStability:
    params = linear_system(params)
    eigenvalues, eigenvectors = _coupled_eig(params, Omega)
    n_dofs = len(coupled_dofs(params))
    coupled = _sort_by_real_descending(eigenvalues)
    blade = jnp.tile(reactionless_eigenvalues(params, Omega), params.N - 2)
    all_eigenvalues = _sort_by_real_descending(jnp.concatenate([coupled, blade]))
    largest = jnp.real(all_eigenvalues[0])
    critical_eigenvalue, shape_q = _critical_from_eig(eigenvalues, eigenvectors, n_dofs)
    return LinearStability(
        growth_rate=largest,
        stable=largest < 0,
        eigenvalues=all_eigenvalues,
        coupled_eigenvalues=coupled,
        modal_frequencies=jnp.sort(jnp.imag(eigenvalues))[n_dofs:],
        critical_eigenvalue=critical_eigenvalue,
        critical_frequency=jnp.imag(critical_eigenvalue),
        critical_mode=shape_q,
    )


class LinearGrowth(NamedTuple):
    """What a map needs of the multiblade stability (``linear_growth``): growth_rate [Hz],
    stable, critical_frequency [Hz], as in ``LinearStability``."""

    growth_rate: jax.Array
    stable: jax.Array
    critical_frequency: jax.Array


def _linear_growth(params: RotorParams, Omega) -> LinearGrowth:
    params = linear_system(params)
    coupled = eigvals(coupled_state_matrix(params, Omega))
    blade = jnp.max(jnp.real(reactionless_eigenvalues(params, Omega)))
    largest = jnp.maximum(jnp.max(jnp.real(coupled)), blade)
    score = jnp.where(jnp.imag(coupled) >= 0, jnp.real(coupled), -jnp.inf)
    critical = coupled[jnp.argmax(score)]
    return LinearGrowth(growth_rate=largest, stable=largest < 0, critical_frequency=jnp.imag(critical))


def linear_growth(params: RotorParams, Omega) -> LinearGrowth:
    """The growth rate, stability and critical frequency of ``linear_stability`` from the
    eigenvalues alone (no eigenvectors: about half the cost, for maps of many rotors); the same
    numbers to the eigenvalue solver's rounding. Batched as ``linear_stability``."""
    require_cyclic_rotor(params, "the multiblade analysis")
    return map_batch(_linear_growth, params, _as_float(Omega), names=("Omega",))


def linear_stability(params: RotorParams, Omega) -> LinearStability:
    """Multiblade linear stability at rotor speed ``Omega`` [Hz] (see ``LinearStability``).

    Batches (``gr_jax.batching``): params with leading batch dimensions, broadcast against those
    of Omega; every field gets the batch shape in front. Pure and jit/vmap-able. Raises
    ValueError for N < 3 (use ``analyses.floquet`` for any N) or shapes that do not broadcast.
    """
    require_cyclic_rotor(params, "the multiblade analysis")
    return map_batch(_linear_stability, params, _as_float(Omega), names=("Omega",))


def growth_rate(params: RotorParams, Omega) -> jax.Array:
    """Largest real part of the multiblade eigenvalues [Hz] at rotor speed ``Omega`` [Hz]
    (batched as ``linear_stability``)."""
    return jnp.real(multiblade_eigenvalues(params, Omega)[..., 0])


# --------------------------------------------------------------------------------------------
# Unstable bands of rotor speed


class UnstableBands(NamedTuple):
    """Rotor-speed intervals [Hz] where the linear growth rate is positive.

    Attributes:
        edges: (max_bands, 2) [lower, upper] edges [Hz], in increasing order, NaN-padded.
        count: number of bands found (at most max_bands).
        open_lower, open_upper: (max_bands,) bools: the band reaches the scan limit on that side
            (the edge reported is then Omega_min / Omega_max itself, not a stability boundary).
    For a batch every field has the batch shape in front.
        edge_error: (max_bands, 2) bound on |edge - true boundary| [Hz] (half the final bisection
            bracket; 0 for a scan limit; NaN for padding).
        truncated: more than max_bands bands were found; only the first max_bands are reported.
    """

    edges: jax.Array
    count: jax.Array
    open_lower: jax.Array
    open_upper: jax.Array
    edge_error: jax.Array
    truncated: jax.Array


class BandsOptions(eqx.Module):
    """Options of ``unstable_bands`` (immutable; concrete values checked on construction).

    Attributes:
        num: equally spaced speeds of the scan, >= 2 (static).
        xtol: bracket width [Hz] that ends the bisection of an edge (dynamic).
        threshold: growth rate [Hz] above which a speed counts as unstable (dynamic; default 0).
        max_bands: bands reported (static, >= 1).
        max_iter: most bisection halvings (static, >= 0; 64 reach float64 resolution).
    """

    num: int = eqx.field(static=True, default=201)
    xtol: float = 1e-6
    threshold: float = 0.0
    max_bands: int = eqx.field(static=True, default=4)
    max_iter: int = eqx.field(static=True, default=64)

    def __check_init__(self):
        for name, least in (("num", 2), ("max_bands", 1), ("max_iter", 0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < least:
                raise ValueError(f"{name}: must be an integer >= {least}, got {value!r}")
        if isinstance(self.xtol, (int, float)) and not self.xtol > 0:
            raise ValueError(f"xtol: must be > 0, got {self.xtol!r}")


def _growth_rate_core(params, Omega):
    params = linear_system(params)
    eigenvalues = eigvals(coupled_state_matrix(params, Omega))
    # The N - 2 >= 1 reactionless pairs are all equal: one of them is enough for the maximum.
    blade_max = jnp.max(jnp.real(reactionless_eigenvalues(params, Omega)))
    return jnp.maximum(jnp.max(jnp.real(eigenvalues)), blade_max)


@eqx.filter_jit
def _unstable_bands(params, Omega_min, Omega_max, xtol, threshold, num: int, max_bands: int, max_iter: int):
    grid = jnp.linspace(Omega_min, Omega_max, num)
    rates = jax.vmap(lambda w: _growth_rate_core(params, w))(grid)
    unstable = rates > threshold
    before = jnp.concatenate([jnp.zeros((1,), bool), unstable[:-1]])
    after = jnp.concatenate([unstable[1:], jnp.zeros((1,), bool)])
    starts = unstable & ~before
    ends = unstable & ~after
    n_found = jnp.sum(starts)
    i_start = jnp.nonzero(starts, size=max_bands, fill_value=0)[0]
    i_end = jnp.nonzero(ends, size=max_bands, fill_value=num - 1)[0]
    valid = jnp.arange(max_bands) < n_found
    open_lower = valid & (i_start == 0)
    open_upper = valid & (i_end == num - 1)

    # Brackets (stable side, unstable side) for every edge, lower edges then upper edges;
    # open or padded edges get a zero-width bracket and take no part in the bisection.
    lo_stable = grid[jnp.maximum(i_start - 1, 0)]
    lo_unstable = grid[i_start]
    hi_unstable = grid[i_end]
    hi_stable = grid[jnp.minimum(i_end + 1, num - 1)]
    active = jnp.concatenate([valid & ~open_lower, valid & ~open_upper])
    a0 = jnp.concatenate([jnp.where(active[:max_bands], lo_stable, lo_unstable),
                          jnp.where(active[max_bands:], hi_stable, hi_unstable)])
    b0 = jnp.concatenate([lo_unstable, hi_unstable])

    def not_done(state):
        a, b, it = state
        return (it < max_iter) & jnp.any(jnp.abs(b - a) > xtol)

    def bisect(state):
        a, b, it = state
        mid = 0.5 * (a + b)
        mid_unstable = jax.vmap(lambda w: _growth_rate_core(params, w))(mid) > threshold
        return jnp.where(mid_unstable, a, mid), jnp.where(mid_unstable, mid, b), it + 1

    a, b, _ = jax.lax.while_loop(not_done, bisect, (a0, b0, jnp.asarray(0)))
    edge = jnp.where(active, 0.5 * (a + b), b)
    error = jnp.where(active, 0.5 * jnp.abs(b - a), 0.0)
    nan = jnp.full((max_bands,), jnp.nan)
    edges = jnp.stack([jnp.where(valid, edge[:max_bands], nan), jnp.where(valid, edge[max_bands:], nan)], axis=1)
    edge_error = jnp.stack([jnp.where(valid, error[:max_bands], nan),
                            jnp.where(valid, error[max_bands:], nan)], axis=1)
    return UnstableBands(
        edges=edges,
        count=jnp.minimum(n_found, max_bands),
        open_lower=open_lower,
        open_upper=open_upper,
        edge_error=edge_error,
        truncated=n_found > max_bands,
    )


def unstable_bands(params: RotorParams, Omega_min, Omega_max, *,
                   options: BandsOptions = BandsOptions()) -> UnstableBands:
    """Rotor-speed bands [Hz] in [Omega_min, Omega_max] where the linear growth rate is > 0.

    The options (``BandsOptions``): num, xtol, threshold, max_bands, max_iter below.
    (More exactly, > ``threshold`` [Hz], default 0. An undamped system is marginal outside its
    band, growth rate +/-1e-16 of round-off, which would show as spurious bands: give it a small
    threshold such as 1e-12. Near an undamped band edge the growth rate rises like a square root,
    so such a threshold moves the edge by ~1e-24 Hz.)

    The growth rate is evaluated on ``num`` equally spaced speeds; every change of sign between
    neighbours is refined by bisection until the bracket is at most ``xtol`` [Hz] wide (each
    reported edge is then within xtol / 2 of a zero of the growth rate; ``edge_error`` gives the
    achieved bound), or ``max_iter`` halvings (64 reach float64 resolution from any bracket).
    A band that reaches a scan limit is reported with that limit as its edge and flagged in
    ``open_lower`` / ``open_upper``: widen the scan to find the true boundary. A band (or a
    stable gap) narrower than the grid spacing (Omega_max - Omega_min) / (num - 1) can be missed.
    More than ``max_bands`` bands sets ``truncated``. A NaN growth rate counts as stable.

    Static (recompile when changed): num, max_bands, max_iter and the structure of params.
    Dynamic: the parameter values, Omega_min, Omega_max, xtol and threshold. Batches
    (``gr_jax.batching``): params with leading batch dimensions, broadcast against those of
    Omega_min and Omega_max. Raises ValueError for N < 3, (concrete)
    Omega_min >= Omega_max, or shapes that do not broadcast.
    """
    require_cyclic_rotor(params, "the multiblade analysis")
    if not isinstance(options, BandsOptions):
        raise TypeError(f"options: expected BandsOptions, got {type(options).__name__}")
    num, max_bands, max_iter = options.num, options.max_bands, options.max_iter
    concrete = not any(isinstance(x, jax.core.Tracer) for x in (Omega_min, Omega_max))
    if concrete and not np.all(np.asarray(Omega_min) < np.asarray(Omega_max)):
        raise ValueError(f"Omega_min: the scan needs Omega_min < Omega_max, got {Omega_min} and {Omega_max}")
    xtol, threshold = _as_float(options.xtol), _as_float(options.threshold)

    def point(p, lo, hi):
        return _unstable_bands(p, lo, hi, xtol, threshold, int(num), int(max_bands), int(max_iter))

    return map_batch(point, params, _as_float(Omega_min), _as_float(Omega_max), names=("Omega_min", "Omega_max"))


# --------------------------------------------------------------------------------------------
# Every mode, named and followed along the rotor speed: the Coleman diagram


#: Steps of the continuation in rotor speed from the reference speed to the speed asked for
#: (static; see ``linear_modes``).
TRACK_STEPS = 512


def mode_names(params: RotorParams) -> tuple[str, ...]:
    """Names of the modes of ``linear_modes``, in its fixed order.

    The coupled modes (regressing and progressing cyclic lag, body roll, body pitch with
    ``fuselage: roll_pitch``), then one entry for each distinct kind of reactionless blade mode:
    the collective lag mode, and the differential lag mode for an even number of blades.
    """
    coupled = ("regressing_lag", "progressing_lag", "body_roll") + (("body_pitch",) if params.pitch else ())
    return coupled + ("collective_lag",) + (("differential_lag",) if params.N % 2 == 0 else ())


def _permutations(n: int) -> np.ndarray:
    import itertools

    return np.array(list(itertools.permutations(range(n))), dtype=np.int32)


def _positive_members(eigenvalues: jax.Array, n: int) -> jax.Array:
    """One eigenvalue per mode: the n with the largest imaginary part (ties: the larger real part).

    For a conjugate pair that is its member with Im >= 0; for an overdamped (real) pair, whose
    members both have Im = 0, the less stable member is taken, so the mode's growth rate is its
    largest real part."""
    order = jnp.lexsort((-jnp.real(eigenvalues), -jnp.imag(eigenvalues)))
    return eigenvalues[order[:n]]


def _folded(s: jax.Array) -> jax.Array:
    # A mode and its conjugate are one mode: compare eigenvalues in the upper half-plane, where
    # the regressing lag mode's frequency |Omega - omega_rot| turns back at zero rather than
    # crossing to negative values.
    return jnp.real(s) + 1j * jnp.abs(jnp.imag(s))


def _best_permutation(targets: jax.Array, candidates: jax.Array, perms: jax.Array) -> jax.Array:
    """The permutation p minimising sum_i |targets[i] - candidates[p[i]]|^2 (enumerated)."""
    cost = jnp.abs(targets[:, None] - candidates[None, :]) ** 2
    total = jnp.sum(cost[jnp.arange(targets.shape[0])[None, :], perms], axis=1)
    return perms[jnp.argmin(total)]


def uncoupled_modes(params: RotorParams, Omega) -> tuple[jax.Array, jax.Array]:
    """The coupled block's modes with eps1 = 0, in closed form, in the order of ``mode_names``.

    Returns (eigenvalues, undamped frequencies), both of shape (3,) roll or (4,) roll and pitch:
    the eigenvalue with Im >= 0 of each mode [Hz], regressing lag -n_b + i (Omega - omega_d)
    (folded to Im >= 0), progressing lag -n_b + i (Omega + omega_d), body roll
    -n_x + i sqrt(P_x^2 - n_x^2), body pitch -n_z + i sqrt(P_z^2 - n_z^2), with omega_d =
    sqrt(omega_rot^2 - n_b^2) the damped rotating lag frequency (an overdamped oscillator: the
    less stable real root); and the undamped lines |Omega - omega_rot|, Omega + omega_rot, P_x,
    P_z [Hz] (omega_rot = ``models.multiblade.rotating_lag_frequency``). Omega [Hz], one point.
    """
    omega_rot = rotating_lag_frequency(params, Omega)
    nb = first_blade(params.n_b) + 0j
    # Rotating-frame blade roots -n_b +/- i omega_d; the fixed-frame cyclic modes add +/- i Omega.
    root = -nb + jnp.sqrt(nb**2 - lag_stiffness(params, Omega) + 0j)
    regressing = _folded(root - 1j * Omega)
    progressing = _folded(root + 1j * Omega)

    def body(n, P):
        return _folded(-n + jnp.sqrt(n**2 - P**2 + 0j))

    eigenvalues = [regressing, progressing, body(params.n_x, params.P_x)]
    frequencies = [jnp.abs(Omega - omega_rot), Omega + omega_rot, params.P_x + 0.0 * Omega]
    if params.pitch:
        eigenvalues.append(body(params.n_z, params.P_z))
        frequencies.append(params.P_z + 0.0 * Omega)
    return jnp.stack(eigenvalues), jnp.stack(frequencies)


def reference_speed(params: RotorParams):
    """The rotor speed [Hz] at which ``linear_modes`` names the coupled modes.

    2 (max(P_x, P_z) + omega_lag + n_b + n_x + n_z) / max(|1 - nu0|, 0.1): for |1 - nu0| >= 0.1
    fast enough that the uncoupled regressing lag line |Omega - omega_rot| >= |1 - nu0| Omega -
    omega_lag lies at twice the body frequencies or more (and the progressing line higher), so
    that the coupled modes sit each near its own uncoupled line there. The clip at 0.1 keeps the
    speed finite for nu0 near 1, where the regressing line lies nearer the body frequencies
    (1.5 P_x at nu0 = 0.95, omega_lag = 0.5 Hz; far below them at nu0 = 1 exactly).
    """
    P = jnp.maximum(params.P_x, params.P_z) if params.pitch else params.P_x
    rates = first_blade(params.n_b) + params.n_x + (params.n_z if params.pitch else 0.0)
    return 2.0 * (P + first_blade(params.omega_lag) + rates) / jnp.maximum(jnp.abs(1.0 - first_blade(params.nu0)), 0.1)


#: Newton iterations per continuation step (quadratic convergence from an extrapolation that is
#: off by O(h^2)).
NEWTON_ITERATIONS = 3


def _det(P, rows=None, cols=None):
    """Determinant of the trailing square matrices of P by cofactor expansion (d <= 4: unrolled,
    elementwise arithmetic that vmaps without a LAPACK call)."""
    d = P.shape[-1]
    rows = list(range(d)) if rows is None else rows
    cols = list(range(d)) if cols is None else cols
    if len(rows) == 1:
        return P[..., rows[0], cols[0]]
    total = 0.0
    for k, c in enumerate(cols):
        minor = _det(P, rows[1:], cols[:k] + cols[k + 1:])
        total = total + (-1) ** k * P[..., rows[0], c] * minor
    return total


def _newton_roots(params: RotorParams, Omega, guesses, iterations: int):
    """Roots s of det(s^2 M + s C + K) = 0 (the coupled block's eigenvalues) near ``guesses``."""
    M, C, K = coupled_matrices(params, Omega)

    def characteristic(s):
        return _det(s[:, None, None] ** 2 * M[None] + s[:, None, None] * C[None] + K[None])

    def newton(_, s):
        value, slope = jax.jvp(characteristic, (s,), (jnp.ones_like(s),))
        safe = jnp.where(jnp.abs(slope) > 0, slope, 1.0)
        return s - jnp.where(jnp.abs(slope) > 0, value / safe, 0.0)

    # A loop, not unrolled: XLA fuses unrolled iterations into one expression that recomputes
    # the earlier ones (measured: the cost grew with the square of the iterations).
    return jax.lax.fori_loop(0, iterations, newton, guesses)


class LinearModes(NamedTuple):
    """Every mode of the multiblade system at one rotor speed, in the fixed (non-rotating) frame,
    in the order of ``mode_names(params)`` (for a batch every field has the batch shape in front
    of its trailing mode axis).

    Attributes:
        eigenvalue: the mode's eigenvalue s [Hz] with Im s >= 0 (an overdamped pair: its less
            stable real member).
        frequency: Im s, the modal frequency [Hz] in the fixed frame (>= 0).
        growth_rate: Re s [Hz] (amplitude ~ exp(2 pi Re(s) t), t in s); the largest over the
            modes is ``LinearStability.growth_rate``.
        damping_ratio: zeta = -Re s / |s| (dimensionless; < 0: unstable; 1 for a decaying real
            root; 0 for s = 0).
        uncoupled_frequency: the mode's undamped uncoupled line [Hz]: |Omega - omega_rot|,
            Omega + omega_rot, P_x, (P_z,) and omega_rot for the reactionless modes.
    """

    eigenvalue: jax.Array
    frequency: jax.Array
    growth_rate: jax.Array
    damping_ratio: jax.Array
    uncoupled_frequency: jax.Array


@eqx.filter_jit
def _linear_modes(params: RotorParams, Omega, steps: int = TRACK_STEPS,
                  iterations: int = NEWTON_ITERATIONS) -> LinearModes:
    params = linear_system(params)
    n = len(coupled_dofs(params))
    perms = jnp.asarray(_permutations(n))
    W_ref = reference_speed(params)
    # Name the modes at the reference speed (nearest uncoupled eigenvalues) ...
    reference, _ = uncoupled_modes(params, W_ref)
    start = _positive_members(eigvals(coupled_state_matrix(params, W_ref)), n)
    start = start[_best_permutation(reference, _folded(start), perms)]
    # ... and follow each along the rotor speed from there to Omega: at every step a Newton
    # corrector on det(s^2 M + s C + K) = 0 from the linear extrapolation of the two steps
    # before (elementwise arithmetic, no eigenvalue solver). The last step solves the
    # eigenproblem as ``linear_stability`` does (the same LAPACK routine) and takes the
    # eigenvalue nearest each extrapolation, so that the values are its eigenvalues to the bit.
    speeds = W_ref + (Omega - W_ref) * jnp.arange(1, steps) / steps

    def match(previous, before, eigenvalues):
        candidates = _positive_members(eigenvalues, n)
        predicted = 2.0 * _folded(previous) - _folded(before)
        return candidates[_best_permutation(predicted, _folded(candidates), perms)]

    def step(carry, W):
        previous, before = carry
        return (_newton_roots(params, W, 2.0 * previous - before, iterations), previous), None

    (previous, before), _ = jax.lax.scan(step, (start, start), speeds)
    coupled = match(previous, before, _coupled_eig(params, Omega)[0])
    blade = reactionless_eigenvalues(params, Omega)[0]  # Im >= 0 member (the less stable if real)
    kinds = 1 + (params.N % 2 == 0)
    eigenvalue = jnp.concatenate([coupled, jnp.full((kinds,), blade)])
    _, lines = uncoupled_modes(params, Omega)
    omega_rot = rotating_lag_frequency(params, Omega)
    uncoupled = jnp.concatenate([lines, jnp.full((kinds,), omega_rot)])
    magnitude = jnp.abs(eigenvalue)
    zeta = jnp.where(magnitude > 0, -jnp.real(eigenvalue) / jnp.where(magnitude > 0, magnitude, 1.0), 0.0)
    return LinearModes(
        eigenvalue=eigenvalue,
        frequency=jnp.imag(eigenvalue),
        growth_rate=jnp.real(eigenvalue),
        damping_ratio=zeta,
        uncoupled_frequency=uncoupled,
    )


def linear_modes(params: RotorParams, Omega) -> LinearModes:
    """Every mode of the multiblade system at rotor speed ``Omega`` [Hz], named and in a fixed
    order (``mode_names``), for the Coleman diagram (see ``LinearModes``).

    The modes, in the fixed frame (docs/model.md section 6, "Modes and the Coleman diagram"):
    regressing lag (uncoupled line |Omega - omega_rot|, omega_rot =
    ``models.multiblade.rotating_lag_frequency``), progressing lag (Omega + omega_rot), body
    roll (P_x), body pitch (P_z, ``fuselage: roll_pitch`` only): the coupled block, one mode per
    conjugate pair of its eigenvalues; then the reactionless blade modes, uncoupled, at the
    rotating frequency omega_rot: collective, and differential for even N. Those N - 2 modes
    (and the higher cyclic ones of N >= 5, which share the collective's eigenvalue) are one
    entry per distinct kind. A reactionless mode puts no force on the hub, so its fixed-frame
    frequency is that of the blades (multiblade coordinates of a higher cyclic mode would show
    it at |j Omega +/- omega_rot|; nothing in the fixed frame moves at those).

    Labelling. Each mode is one member of a conjugate pair, Im s >= 0 (``_positive_members``;
    the less stable member of an overdamped real pair). The names are given at the reference
    speed ``reference_speed(params)``, where the uncoupled lines are far apart, by the
    permutation (of at most 4! = 24, enumerated) that puts the coupled eigenvalues nearest the
    closed-form uncoupled ones (eps1 = 0, ``uncoupled_modes``). From there each mode is followed
    in ``TRACK_STEPS`` equal steps of rotor speed to Omega: at every step each eigenvalue is the
    root of det(s^2 M + s C + K) that ``NEWTON_ITERATIONS`` Newton steps reach from the linear
    extrapolation of the two steps before (no eigenvalue solver: elementwise arithmetic, five
    times faster than an eigenvalue solve per step, and the same modes to the bit in every
    damped case tried); at Omega itself the eigenvalues of ``linear_stability``'s solve are
    matched to those extrapolations (the permutation nearest in the upper half-plane, Re s + i
    |Im s|), so the values are its eigenvalues to the bit. So mode i at every Omega is one
    analytic branch of eigenvalues: its frequency and damping change continuously with Omega
    (the regressing line turns back at zero frequency, where |Omega - omega_rot| does) and the
    lines of a Coleman diagram do not jump. The labelling is a pure function of (params, Omega),
    so every grid point of a sweep computes it alone.

    What a name means. The inertia coupling is strong (eps1 eps2 = 0.244 at the preset): where
    two uncoupled lines cross, the coupled modes can veer apart and exchange character (0.27 Hz
    apart at the soft-in-plane rotor's |Omega - omega_rot| = P_x crossing, nu0 = 0.3 and
    omega_lag = 1.6 Hz; about 0.7 Hz at the preset's Omega + omega_rot = P_x), and through a
    damped coalescence band the continued branches may leave with each other's character. A name
    is that of the uncoupled line the mode follows at high rotor speed; below a veering or a
    band the named line can lie nearer another mode's uncoupled line
    (``LinearModes.uncoupled_frequency`` gives the lines to compare with). Names by eigenvector
    content at each speed would be right there but jump between lines at every veering; the
    branches are what a damped system's modes are.

    Limits. In an undamped rotor the band edges are exceptional points on the path (two
    eigenvalues and their eigenvectors coincide): inside the band the two coalesced modes have
    one frequency and growth rates +g and -g, and which name carries +g is a matter of round-off
    (the frequencies are continuous, the damping colour may swap). An overdamped pair (a real
    pair at a regressing lag frequency of zero, an overdamped body, or an overdamped blade,
    lag_stiffness < n_b^2, whose two lag modes both have the frequency Omega) reports frequency
    0 (or Omega) and its less stable root. The steps must resolve the veering and the bands: 512
    steps gave the modes of 2048 to the bit at the preset, a soft-in-plane rotor, nu0 = 0.95
    (reference speed 32 Hz) over 0.1-4 Hz and Hammond's heavily damped hub (sweeps/hammond.yaml,
    0.8-2 Hz), where 128 steps did not (names alternated between neighbouring speeds). Cost:
    about 0.6-1.3 ms a point on a 2-core CPU (one eigenvalue solve at the reference speed, one at
    Omega, 511 Newton-corrected steps).

    Batches (``gr_jax.batching``): params with leading batch dimensions, broadcast against those
    of Omega; every field gets the batch shape in front of the mode axis. Pure and jit/vmap-able
    (two eigenvalue solves of the coupled block per point, CPU only). Raises ValueError for N <
    3.
    """
    require_cyclic_rotor(params, "the multiblade analysis")
    return map_batch(_linear_modes, params, _as_float(Omega), names=("Omega",))
