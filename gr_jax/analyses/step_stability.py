"""Stability of constant-step explicit Runge-Kutta integration on the rotor's linear modes.

A constant step dt integrates a mode of eigenvalue lambda without numerical growth while
dt |lambda| stays inside the scheme's stability region on the imaginary axis
(``stability_bound``); beyond it, linearly stable rotors come out 'growing' or 'unbounded'.
``fastest_linear_mode`` gives the largest |lambda| of the linearised rotating-frame equations
over a grid, so that a sweep can refuse a step that would report a numerical blow-up as physics.
Plain numpy (no compilation): it runs while a sweep file is validated.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

from ..models.multiblade import coupled_matrices, reactionless_eigenvalues
from ..parameters import BLADE_COEFFICIENTS, RotorParams, linear_system

#: Fraction of a scheme's stability bound that a constant step may use: the fastest mode is an
#: estimate (a bound for the blades' rotating-frame frequencies, from the linear system only).
STEP_MARGIN = 0.9
#: Numerical growth per radian of a mode's phase that a scheme may add on the imaginary axis
#: (0.1 %: ten times below the damping ratio of a lightly damped lag mode, about 1 %).
STEP_GROWTH_PER_RADIAN = 1e-3
#: Parameters that enter the linearised equations (``parameters.linearized``): the only ones
#: that move the frequencies, so the only axes the step check runs over.
LINEAR_NAMES = ("nu0", "eps1", "eps2", "eps3", "P_x", "P_z", "n_b", "n_x", "n_z", "omega_lag")
#: Most parameter combinations the step check evaluates (one eigenvalue problem each) before it
#: takes only the ends of each axis.
STEP_CHECK_COMBINATIONS = 4096


def fastest_linear_mode(base: RotorParams, Omega, axes: dict[str, np.ndarray]) -> tuple[float, dict[str, float]]:
    """The largest |eigenvalue| [rad/s] of the linearised rotating-frame equations over a grid,
    and the grid point (Omega [Hz] and the parameter axes that enter) where it lies.

    base: the rotor; Omega: the grid's rotor speeds [Hz]; axes: the grid's parameter axes
    (name -> values; those that do not enter the linear equations are ignored).

    The multiblade eigenvalues s [Hz] (``models.multiblade``) are those of the non-rotating
    frame; in the rotating frame the blade coordinates carry them shifted by +/- Omega, so
    |s| + Omega bounds the blades' frequencies (the reactionless modes are rotating already).
    For N = 2 the mass coupling of the rotating frame reaches twice its multiblade value (see
    ``parameters.mass_matrix_limit``): eps1 is doubled, a bound on the frozen-azimuth system.

    The shift makes this a bound, not the exact rate: the preset with sigma = 1 at Omega = 1 Hz
    first blows up with rk4 between dt = 0.30 and 0.33 s, where dt 2 pi max |s| = 2.83 without
    the shift (the bound refuses dt > 0.138 s); but between the two the amplitudes already
    differ several-fold from a fine step's.

    Cost: |s| + Omega grows with Omega (as the lag frequencies sqrt(nu0^2 Omega^2 + omega_lag^2)
    do), so only the smallest and largest Omega are taken (the smallest too: a fuselage mode
    that veers away from a lag mode need not grow); the parameter axes that enter are taken in
    every combination when there are at most 4096, else each at its two ends.
    """
    Omega_axis = np.asarray(Omega, dtype=float)
    lin_axes = [(name, np.asarray(v, dtype=float)) for name, v in axes.items() if name in LINEAR_NAMES and base.uses(name)]
    columns = [np.unique([Omega_axis.min(), Omega_axis.max()])] + [v for _, v in lin_axes]
    if math.prod(c.size for c in columns) > STEP_CHECK_COMBINATIONS:
        columns = [np.unique([c.min(), c.max()]) for c in columns]
    mesh = [m.reshape(-1) for m in np.meshgrid(*columns, indexing="ij")]
    Omega = mesh[0]
    # Dissimilar blades: each blade coefficient at its largest over the blades (the fastest blade).
    linear = linear_system(base)   # a damper from test data: its slopes at rest
    values = {name: np.full(Omega.shape, float(np.max(np.asarray(getattr(linear, name))))) for name in LINEAR_NAMES}
    for (name, _), column in zip(lin_axes, mesh[1:]):
        values[name] = column
    coupling = 2.0 if base.N == 2 else 1.0
    values["eps1"] = coupling * values["eps1"]
    # The multiblade matrices read blade 0 of a per-blade coefficient: give those a blade axis.
    values = {name: v[:, None] if name in BLADE_COEFFICIENTS else v for name, v in values.items()}
    rotor = SimpleNamespace(**values, pitch=base.pitch)
    # (n, n, points) from the model's matrices, evaluated on numpy arrays; the first-order form
    # x' = A x, x = (q, q'), assembled here in numpy (batched over the points, no compilation).
    M, C, K = (np.moveaxis(np.asarray(m, dtype=float), -1, 0) for m in coupled_matrices(rotor, Omega))
    n = M.shape[-1]
    A = np.zeros((Omega.size, 2 * n, 2 * n))
    A[:, :n, n:] = np.eye(n)
    A[:, n:, :n] = -np.linalg.solve(M, K)
    A[:, n:, n:] = -np.linalg.solve(M, C)
    coupled = np.abs(np.linalg.eigvals(A)).max(axis=-1)
    reactionless = np.abs(np.asarray(reactionless_eigenvalues(rotor, Omega))).max(axis=0)
    fastest = np.maximum(coupled + Omega, reactionless)
    i = int(np.argmax(fastest))
    point = {"Omega": float(Omega[i]), **{name: float(np.asarray(values[name])[i].reshape(-1)[0]) for name, _ in lin_axes}}
    return 2.0 * math.pi * float(fastest[i]), point


_STABILITY_BOUNDS: dict[str, float] = {}


def stability_bound(method: str) -> float:
    """The largest dt |lambda| on the imaginary axis that a constant-step scheme integrates
    without growing: up to there the scheme's stability function R keeps ln|R(i y)| / y below
    ``STEP_GROWTH_PER_RADIAN`` (2 sqrt(2) = 2.83 for rk4, where |R| <= 1 exactly; about 1.34
    for tsit5, 1.38 for dopri5, 3.92 for dopri8, which grow slightly from smaller y on)."""
    if method not in _STABILITY_BOUNDS:
        import diffrax

        from .rk4 import RK4_TABLEAU

        tableau = {"rk4": RK4_TABLEAU, "tsit5": diffrax.Tsit5.tableau, "dopri5": diffrax.Dopri5.tableau,
                   "dopri8": diffrax.Dopri8.tableau}[method]
        y = np.arange(1, 10001) * 1e-3
        growth = np.log(np.abs(_stability_function(tableau, 1j * y))) / y
        _STABILITY_BOUNDS[method] = float(y[np.argmax(growth > STEP_GROWTH_PER_RADIAN)] - 1e-3)
    return _STABILITY_BOUNDS[method]


def _stability_function(tableau, z: np.ndarray) -> np.ndarray:
    """R(z) = 1 + z b^T (I - z A)^-1 1 of an explicit Runge-Kutta tableau (A strictly lower)."""
    stages = [np.ones_like(z)]
    for row in tableau.a_lower:
        stages.append(1.0 + z * sum(a * k for a, k in zip(np.asarray(row, dtype=float), stages)))
    return 1.0 + z * sum(b * k for b, k in zip(np.asarray(tableau.b_sol, dtype=float), stages))
