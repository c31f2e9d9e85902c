"""The baselines the engine is measured against (the performance targets), each computing what the engine computes.

- ``plain_diffrax_sweep``: ``jax.jit(jax.vmap(diffrax.diffeqsolve))`` of the engine's equations
  (``rotating_frame_rhs``) written as a user would, Tsit5 with a constant step or a PID controller,
  saving the final window and taking max |theta_x| there.
- ``scipy_trajectory``: ``scipy.integrate.solve_ivp`` of the roll model (N = 3, hydraulic blade
  and gear dampers) with a plain-Python right-hand side, one trajectory at a time.
- ``numba_reference``: ``benchmarks/numba_rk4_reference.py``, a hand-written compiled reference
  (fixed-step RK4, numba, parallel over the cores).
- ``ScipyHarmonicBalance``: ``scipy.optimize.root`` of the engine's normalised harmonic-balance
  residual (jitted, with its jitted Jacobian) from the engine's seeds, one seed at a time.

Units: the engine integrates in seconds with Omega in rad/s; the numba reference uses the
coefficients in Hz as angular rates, i.e. time tau = 2 pi t. A reference step dt_ref is the
engine's dt = dt_ref / (2 pi) s: the same trajectory, the same number of steps.
"""

from __future__ import annotations

import importlib.util
import math
import os

import diffrax
import jax
import jax.numpy as jnp
import numpy as np

from gr_jax.analyses import harmonic_balance as hb
from gr_jax.models import harmonic_balance as hbm
from gr_jax.models.equations_of_motion import initial_state, rotating_frame_rhs
from gr_jax.parameters import in_seconds

TWO_PI = 2.0 * math.pi
REFERENCE = os.path.join(os.path.dirname(__file__), "numba_rk4_reference.py")


# --------------------------------------------------------------------------------------------
# (b) plain vmapped diffrax


def plain_diffrax_sweep(params, t_end, dt, window_times, *, adaptive=False, rtol=1e-7, atol=1e-9, theta_x0=0.1):
    """A jitted f(Omega (B,)) -> (amplitude (B,), steps (B,)) as a user would write it."""
    p = in_seconds(params)
    y0 = initial_state(params, theta_x0)
    ts = jnp.asarray(window_times)

    def vector_field(t, y, args):
        return rotating_frame_rhs(t, y, p, args)

    def one(Omega):
        controller = diffrax.PIDController(rtol=rtol, atol=atol) if adaptive else diffrax.ConstantStepSize()
        sol = diffrax.diffeqsolve(diffrax.ODETerm(vector_field), diffrax.Tsit5(), t0=0.0, t1=t_end, dt0=dt, y0=y0,
                                  args=TWO_PI * Omega, saveat=diffrax.SaveAt(ts=ts),
                                  stepsize_controller=controller, max_steps=int(10 * t_end / dt) + 16, throw=False)
        return jnp.max(jnp.abs(sol.ys[:, params.N]), axis=0), sol.stats["num_steps"]

    return jax.jit(jax.vmap(one))


# --------------------------------------------------------------------------------------------
# (c) scipy solve_ivp


def roll_rhs(params, Omega):
    """Plain-Python dy/dt [1/s] of the N = 3 roll model with hydraulic blade and gear dampers."""
    p = in_seconds(params)
    Om = TWO_PI * Omega
    nu0, n_b, n_x, P_x = (float(p.nu0[0]), float(p.n_b[0]), float(p.n_x), float(p.P_x))
    e1, e2 = float(p.eps1[0]), float(p.eps2)
    sig, mhx = float(np.ravel(p.sigma)[0]), float(p.m_hx)
    c = 2.0 * e2 / 3.0
    offsets = [(math.cos(2 * math.pi * k / 3), math.sin(2 * math.pi * k / 3)) for k in range(3)]
    k_spring = (nu0 * Om) ** 2

    def f(t, y):
        x, v, th, w = y[0:3], y[4:7], y[3], y[7]
        s0, c0 = math.sin(Om * t), math.cos(Om * t)
        S = [s0 * ck + c0 * sk for ck, sk in offsets]
        C = [c0 * ck - s0 * sk for ck, sk in offsets]
        F = [-(2 * n_b * v[k] + sig * v[k] * abs(v[k]) + k_spring * x[k]) for k in range(3)]
        G = -(2 * n_x * w + mhx * w * abs(w) + P_x * P_x * th) + c * (
            -Om * Om * (x[0] * S[0] + x[1] * S[1] + x[2] * S[2]) + 2 * Om * (v[0] * C[0] + v[1] * C[1] + v[2] * C[2]))
        thdd = (G + c * (S[0] * F[0] + S[1] * F[1] + S[2] * F[2])) / (1 - c * e1 * (S[0] ** 2 + S[1] ** 2 + S[2] ** 2))
        return [v[0], v[1], v[2], w, F[0] + e1 * S[0] * thdd, F[1] + e1 * S[1] * thdd, F[2] + e1 * S[2] * thdd, thdd]

    return f


def scipy_trajectory(params, Omega, t_end, window_times, *, method="DOP853", rtol=1e-7, atol=1e-9, theta_x0=0.1):
    """(max |theta_x| over the window samples, f evaluations, theta_x samples) of one run."""
    from scipy.integrate import solve_ivp

    y0 = np.zeros(8)
    y0[3] = theta_x0
    sol = solve_ivp(roll_rhs(params, Omega), (0.0, t_end), y0, method=method, rtol=rtol, atol=atol,
                    t_eval=np.asarray(window_times))
    return float(np.max(np.abs(sol.y[3]))), int(sol.nfev), sol.y[3]


# --------------------------------------------------------------------------------------------
# (d) the numba reference


def numba_reference():
    """The compiled reference module (``sweep(Om, th0, sig, mhx, dt, nsteps, window_steps)``)."""
    path = os.path.abspath(REFERENCE)
    if not os.path.exists(path):
        raise FileNotFoundError(f"{path}: the numba reference is missing")
    spec = importlib.util.spec_from_file_location("numba_rk4_reference", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# --------------------------------------------------------------------------------------------
# (e) scipy root of the harmonic-balance residual


class ScipyHarmonicBalance:
    """``scipy.optimize.root`` (hybr) of ``normalized_residual`` with its jitted Jacobian, seed by
    seed, from the engine's seeds (the least-stable mode's direction x the seed amplitudes).

    The residual and Jacobian are compiled once, with sigma an argument; compilation is not timed.
    """

    def __init__(self, params):
        self.params = params
        residual = lambda y, omega, sigma: hbm.normalized_residual(params.replace(sigma=sigma), omega, y)  # noqa: E731
        self.f = jax.jit(residual)
        self.jac = jax.jit(jax.jacfwd(residual))

    def seeds(self, omega, sigma):
        directions = np.asarray(hb.mode_seeds(self.params.replace(sigma=sigma), jnp.asarray(omega), 1))
        n = directions.shape[-1]
        out = np.repeat(directions, len(hb.DEFAULT_SEED_AMPLITUDES), axis=0)
        out[:, n - 2] = np.log(np.asarray(hb.DEFAULT_SEED_AMPLITUDES))
        return out

    def solve_point(self, omega, sigma, seeds):
        """Converged roll amplitudes theta_x0 found from the seeds, and the residual evaluations."""
        from scipy.optimize import root

        found, nfev = [], 0
        w, s = jnp.asarray(omega), jnp.asarray(sigma)
        fun = lambda y: np.asarray(self.f(jnp.asarray(y), w, s))  # noqa: E731
        jac = lambda y: np.asarray(self.jac(jnp.asarray(y), w, s))  # noqa: E731
        for y0 in seeds:
            sol = root(fun, y0, jac=jac, method="hybr", tol=1e-12)
            nfev += sol.nfev
            if sol.success and np.all(np.isfinite(sol.x)) and np.max(np.abs(fun(sol.x))) < 1e-8:
                found.append(math.exp(sol.x[-2]))
        return found, nfev
