"""Damper laws from test data (docs/model.md section 14): a force-velocity table, and an
elastomeric damper's storage and loss stiffness against amplitude.

Both tables are immutable, hashable values held as static structure of ``RotorParams`` (a new
table recompiles; its scale factor ``s_b``, ``s_gx``, ``s_gz`` is a dynamic leaf). Internally they
are in the model's scaled units with time in seconds: lag rates kappa xi' [rad/s], moments per
unit inertia [rad/s^2] (the units of ``parameters.in_seconds``); the harmonic-balance functions
convert to the paper's Hz units themselves.

Force-velocity table (``ForceVelocityTable``): points (v_i, M_i), v_0 = 0 < v_1 < ..., M_0 = 0 <=
M_1 <= ... (a damper that dissipates at every speed and whose moment does not fall as it moves
faster). Between the points: the monotone piecewise-cubic Hermite interpolant of Fritsch &
Carlson (1980) with the derivatives of scipy's ``PchipInterpolator`` (Fritsch & Butland's
harmonic mean inside, the three-point end formula): C1, no overshoot, monotone where the data
are. Beyond the last point the moment grows linearly with the curve's slope there; for v < 0 it
is the odd extension M(-v) = -M(v). Its describing function (first harmonic of M(V cos a)) is a
Gauss-Legendre quadrature over each piece of the curve that V cos a crosses: the integrand is a
polynomial of cos a on each piece, so ``QUADRATURE_NODES`` nodes per piece give it to rounding
(relative error < 1e-13, checked against adaptive quadrature in the tests).

Elastomeric table (``ElastomerTable``): lag amplitudes A_i > 0 and the storage and loss
stiffness K'(A_i) > 0, K''(A_i) >= 0 measured at the test frequency omega_m. Time integration uses the nonlinear Kelvin-Voigt
element of Gandhi & Chopra (1996, "A time-domain non-linear viscoelastic damper model", Smart
Mater. Struct. 5, 517-528): a nonlinear spring f_s(x) in parallel with a nonlinear dashpot
f_d(v). Gandhi & Chopra fit polynomials by least squares; here both are odd piecewise-linear functions with their knots at the table's amplitudes
(x_i = A_i, v_i = omega_m A_i), fitted so that the element's first harmonic reproduces K'(A_i)
and K''(A_i) exactly at every table amplitude at omega_m: the describing function of a
piecewise-linear function at amplitude A_i reads only its slopes below A_i, so the slopes follow
one by one (``_fit_piecewise_linear``). Harmonic balance uses that element's complex stiffness
K'(A) + i K''(A) at the lag amplitude and the whirl's frequency (``complex_stiffness``: the exact
first harmonic of the element, which is the table at the table's amplitudes at omega_m), so that
harmonic balance and time integration describe one damper and differ only by the harmonics that
harmonic balance leaves out. Linear stability uses the element's small-amplitude slopes, K'(A_1)
and K''(A_1) / omega_m (docs/model.md section 14).
"""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp
import numpy as np

#: Gauss-Legendre nodes per piece of the force-velocity curve in the describing function.
QUADRATURE_NODES = 12

_GL_X, _GL_W = np.polynomial.legendre.leggauss(QUADRATURE_NODES)
TWO_PI = 2.0 * math.pi


class TableError(ValueError):
    """A table that cannot be a damper law: ``row`` is the 0-based row (data point) at fault, or
    None for the table as a whole; ``column`` the quantity."""

    def __init__(self, message: str, row: int | None = None, column: str | None = None):
        super().__init__(message)
        self.row = row
        self.column = column


def _pchip_slopes(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    from scipy.interpolate import PchipInterpolator

    if len(x) == 2:
        slope = (y[1] - y[0]) / (x[1] - x[0])
        return np.array([slope, slope])
    return PchipInterpolator(x, y).derivative()(x)


def _lead(arr, ndim: int):
    """``arr`` with ``ndim`` leading axes of size 1 (explicit broadcasting against a batch)."""
    arr = jnp.asarray(arr)
    return arr.reshape((1,) * ndim + arr.shape)


@dataclasses.dataclass(frozen=True)
class ForceVelocityTable:
    """A damper's moment against its rate, odd and monotone (module docstring).

    velocity, moment: the nodes (v_0 = 0, M_0 = 0), scaled, time in seconds [rad/s, rad/s^2];
    slope: the interpolant's derivative at each node [1/s]; source: where the data came from
    (a file name or "points"), for the records.
    """

    velocity: tuple[float, ...]
    moment: tuple[float, ...]
    slope: tuple[float, ...]
    source: str = dataclasses.field(default="points", compare=False)  # not part of the law

    @classmethod
    def from_points(cls, velocity, moment, source: str = "points") -> "ForceVelocityTable":
        """From v_i >= 0 (increasing) and M_i >= 0 (not decreasing); a first point at v > 0 gets
        (0, 0) in front of it. Raises ``TableError`` naming the row for data that break it."""
        v = np.asarray(velocity, dtype=float).reshape(-1)
        m = np.asarray(moment, dtype=float).reshape(-1)
        if v.shape != m.shape:
            raise TableError(f"velocity and moment need as many values, got {v.size} and {m.size}")
        for name, arr in (("velocity", v), ("moment", m)):
            bad = np.flatnonzero(~np.isfinite(arr))
            if bad.size:
                raise TableError(f"{name} must be a finite number, got {float(arr[bad[0]])!r}", int(bad[0]), name)
        if np.any(v < 0):
            row = int(np.flatnonzero(v < 0)[0])
            raise TableError(f"velocity must be >= 0, got {float(v[row])!r} (give the v >= 0 branch: the law is "
                             "extended to v < 0 as an odd function, M(-v) = -M(v))", row, "velocity")
        offset = 0
        if v.size and v[0] > 0:
            v, m, offset = np.concatenate([[0.0], v]), np.concatenate([[0.0], m]), 1
        if v.size < 2:
            raise TableError(f"needs at least two points (v = 0 and one more), got {v.size - offset}")
        if m[0] != 0.0:
            raise TableError(f"the moment at zero velocity must be 0 (a damper carries no moment at rest), got "
                             f"{float(m[0])!r}; a breakaway friction is a separate dry-friction element", 0, "moment")
        steps = np.diff(v)
        if np.any(steps <= 0):
            row = int(np.flatnonzero(steps <= 0)[0]) + 1
            raise TableError(f"velocity must increase from row to row, got {float(v[row])!r} after {float(v[row - 1])!r}",
                             row - offset, "velocity")
        rises = np.diff(m)
        if np.any(rises < 0):
            row = int(np.flatnonzero(rises < 0)[0]) + 1
            raise TableError(f"moment must not decrease as the velocity grows (a monotone damper law), got "
                             f"{float(m[row])!r} at velocity {float(v[row])!r} after {float(m[row - 1])!r}", row - offset, "moment")
        if m[-1] <= 0:
            raise TableError("moment is zero at every velocity: the table is no damper")
        d = _pchip_slopes(v, m)
        return cls(tuple(float(x) for x in v), tuple(float(x) for x in m), tuple(float(x) for x in d), source)

    def scaled(self, rate: float, moment: float) -> "ForceVelocityTable":
        """The same law in other units: velocities x rate, moments x moment."""
        return ForceVelocityTable.from_points(np.asarray(self.velocity) * rate, np.asarray(self.moment) * moment,
                                              self.source)

    @property
    def slope_at_rest(self) -> float:
        """dM/dv at v = 0 [1/s]: the law's linear damping about rest."""
        return self.slope[0]

    def moment_at(self, v):
        """M(v) [rad/s^2] at rates v [rad/s] (any shape), odd in v; smooth under differentiation
        (dM/dv at v = 0 is the slope at rest)."""
        v = jnp.asarray(v)
        speed = jnp.where(v >= 0, v, -v)
        knots = jnp.asarray(self.velocity)
        # The piece of each rate (the last one the linear extension), its cubic in u = v - v_j.
        j = jnp.clip(jnp.searchsorted(knots, speed, side="right") - 1, 0, knots.shape[0] - 1)
        c0, c1, c2, c3 = (jnp.asarray(column)[j] for column in self.piece_polynomials().T)
        u = speed - knots[j]
        value = c0 + u * (c1 + u * (c2 + u * c3))
        return jnp.where(v >= 0, value, -value)

    def piece_polynomials(self) -> np.ndarray:
        """(K, 4) coefficients c0..c3 of each piece's cubic in u = v - v_j: the Hermite cubic of the
        pieces between the points, the linear extension (c2 = c3 = 0) beyond the last."""
        v, m, d = (np.asarray(x) for x in (self.velocity, self.moment, self.slope))
        h = np.diff(v)
        secant = np.diff(m) / h
        cubic = np.stack([m[:-1], d[:-1], (3 * secant - 2 * d[:-1] - d[1:]) / h, (d[:-1] + d[1:] - 2 * secant) / h**2],
                         axis=-1)
        return np.concatenate([cubic, [[m[-1], d[-1], 0.0, 0.0]]])

    def describing_function(self, V):
        """First-harmonic amplitude N(V) = (4/pi) int_0^{pi/2} M(V cos a) cos a da [rad/s^2] at rate
        amplitudes V >= 0 [rad/s] (any shape): Gauss-Legendre over each piece of the curve."""
        V = jnp.asarray(V)
        knots = jnp.asarray(self.velocity)
        positive = V > 0
        safe_V = jnp.where(positive, V, 1.0)
        # The angle at which V cos a reaches each knot (0 past the amplitude); the last piece is the
        # linear extension, from the last knot up to V.
        ratio = _lead(knots, V.ndim) / safe_V[..., None]
        below = ratio < 1.0
        angle = jnp.where(below, jnp.arccos(jnp.where(below, ratio, 0.0)), 0.0)   # (..., K), decreasing
        upper = angle                                                          # a at v_j (larger a)
        lower = jnp.concatenate([angle[..., 1:], jnp.zeros_like(angle[..., :1])], axis=-1)  # a at v_{j+1}
        half = 0.5 * (upper - lower)
        mid = 0.5 * (upper + lower)
        a = mid[..., None] + half[..., None] * _lead(_GL_X, half.ndim)        # (..., K, n)
        c = jnp.cos(a)
        # Each node lies on a known piece: its cubic in u = v - v_j, no search.
        coefficients = self.piece_polynomials()                              # (K, 4)
        u = safe_V[..., None, None] * c - _lead(knots, V.ndim)[..., None]
        c0, c1, c2, c3 = (_lead(coefficients[:, k], V.ndim)[..., None] for k in range(4))
        integrand = (c0 + u * (c1 + u * (c2 + u * c3))) * c
        total = jnp.sum(half * jnp.sum(integrand * _lead(_GL_W, half.ndim), axis=-1), axis=-1)
        return jnp.where(positive, (4.0 / math.pi) * total, 0.0)

    def describing_function_hz(self, V):
        """The describing function in the paper's Hz units (rates in Hz, moments in Hz^2)."""
        return self.describing_function(TWO_PI * jnp.asarray(V)) / TWO_PI**2

    def moment_hz(self, v):
        """M(v) in the paper's Hz units."""
        return self.moment_at(TWO_PI * jnp.asarray(v)) / TWO_PI**2


def _saturation_gain(r):
    """S(r) = describing-function gain of x -> min(x, c) at amplitude A, r = c / A >= 0:
    (2/pi)(asin r + r sqrt(1 - r^2)) below 1, 1 from there on (numpy or jnp arrays)."""
    xp = jnp if not isinstance(r, np.ndarray) else np
    inside = r < 1.0
    safe = xp.where(inside, r, 0.0)
    value = (2.0 / math.pi) * (xp.arcsin(safe) + safe * xp.sqrt(1.0 - safe * safe))
    return xp.where(inside, value, 1.0)


def _fit_piecewise_linear(knots: np.ndarray, gains: np.ndarray) -> np.ndarray:
    """Slopes k_0..k_{K-1} of the odd piecewise-linear g with g' = k_j on [x_j, x_{j+1}] (x_0 = 0,
    x_j = knots[j - 1], the last slope continuing beyond) whose describing-function gain
    N(A)/A equals gains[i] at A = knots[i]. Triangular: the gain at knots[i] reads k_0..k_i."""
    x = np.concatenate([[0.0], knots])
    slopes = np.zeros(len(knots))
    for i, A in enumerate(knots):
        weights = _saturation_gain(x[1:i + 2] / A) - _saturation_gain(x[:i + 1] / A)
        slopes[i] = (gains[i] - np.dot(slopes[:i], weights[:i])) / weights[i]
    return slopes


def _piecewise_linear(knots, slopes, x):
    """The odd piecewise-linear function of ``_fit_piecewise_linear`` at x (jnp, any shape)."""
    x = jnp.asarray(x)
    lower = _lead(jnp.concatenate([jnp.zeros(1), knots[:-1]]), x.ndim)
    upper = _lead(jnp.concatenate([knots[:-1], jnp.full(1, jnp.inf)]), x.ndim)
    speed = jnp.where(x >= 0, x, -x)[..., None]
    value = jnp.sum(_lead(slopes, x.ndim) * (jnp.clip(speed, lower, upper) - lower), axis=-1)
    return jnp.where(x >= 0, value, -value)


@dataclasses.dataclass(frozen=True)
class ElastomerTable:
    """An elastomeric lag damper: storage and loss stiffness against lag amplitude at one test
    frequency, scaled (per unit inertia, time in seconds) (module docstring).

    amplitude: scaled lag amplitudes kappa xi_0 [rad], increasing; storage, loss: K', K''
    [1/s^2]; frequency: the test frequency omega_m [rad/s]; spring_slopes, dashpot_slopes: the
    fitted Kelvin-Voigt element's slopes [1/s^2, 1/s] on the pieces between amplitudes.
    """

    amplitude: tuple[float, ...]
    storage: tuple[float, ...]
    loss: tuple[float, ...]
    frequency: float
    spring_slopes: tuple[float, ...]
    dashpot_slopes: tuple[float, ...]
    source: str = dataclasses.field(default="points", compare=False)  # not part of the law

    @classmethod
    def from_points(cls, amplitude, storage, loss, frequency, source: str = "points") -> "ElastomerTable":
        """From amplitudes A_i > 0 (increasing), K'(A_i) > 0, K''(A_i) >= 0 and omega_m > 0 [rad/s].
        Raises ``TableError`` naming the row for data that break it, among them a loss stiffness
        that falls so fast with amplitude that no dashpot whose force grows with speed has it."""
        A = np.asarray(amplitude, dtype=float).reshape(-1)
        Ks = np.asarray(storage, dtype=float).reshape(-1)
        Kl = np.asarray(loss, dtype=float).reshape(-1)
        if not (A.shape == Ks.shape == Kl.shape):
            raise TableError(f"amplitude, storage and loss need as many values, got {A.size}, {Ks.size}, {Kl.size}")
        for name, arr in (("amplitude", A), ("storage", Ks), ("loss", Kl)):
            bad = np.flatnonzero(~np.isfinite(arr))
            if bad.size:
                raise TableError(f"{name} must be a finite number, got {float(arr[bad[0]])!r}", int(bad[0]), name)
        if A.size < 2:
            raise TableError(f"needs at least two amplitudes, got {A.size}")
        if not (np.isfinite(frequency) and frequency > 0):
            raise TableError(f"the test frequency must be > 0, got {frequency!r}", None, "frequency")
        checks = (("amplitude", A, A <= 0, "must be > 0"), ("storage", Ks, Ks <= 0, "must be > 0"),
                  ("loss", Kl, Kl < 0, "must be >= 0 (a loss stiffness dissipates)"))
        for name, arr, bad, rule in checks:
            if bad.any():
                row = int(np.flatnonzero(bad)[0])
                raise TableError(f"{name} {rule}, got {float(arr[row])!r}", row, name)
        steps = np.diff(A)
        if np.any(steps <= 0):
            row = int(np.flatnonzero(steps <= 0)[0]) + 1
            raise TableError(f"amplitude must increase from row to row, got {float(A[row])!r} after {float(A[row - 1])!r}",
                             row, "amplitude")
        if np.all(Kl == 0):
            raise TableError("loss is zero at every amplitude: the table is a spring, not a damper", None, "loss")
        spring = _fit_piecewise_linear(A, Ks)
        dashpot = _fit_piecewise_linear(frequency * A, Kl / frequency)
        tol = 1e-12 * np.max(np.abs(dashpot))
        if np.any(dashpot < -tol):
            row = int(np.flatnonzero(dashpot < -tol)[0])
            raise TableError(f"loss falls too fast with amplitude at {float(A[row])!r} ({float(Kl[row])!r} after "
                             f"{float(Kl[row - 1])!r}): the energy dissipated per cycle, pi K'' A^2, must not decrease "
                             "with amplitude faster than a dashpot allows (its fitted force falls with speed)",
                             row, "loss")
        return cls(tuple(map(float, A)), tuple(map(float, Ks)), tuple(map(float, Kl)), float(frequency),
                   tuple(map(float, spring)), tuple(map(float, dashpot)), source)

    @property
    def stiffness_at_rest(self) -> float:
        """The element's spring slope at rest, K'(A_1) [1/s^2]."""
        return self.spring_slopes[0]

    @property
    def damping_at_rest(self) -> float:
        """The element's dashpot slope at rest, K''(A_1) / omega_m [1/s]."""
        return self.dashpot_slopes[0]

    def spring_moment(self, x):
        """f_s(x) [rad/s^2] of the time-domain element at scaled lags x [rad]."""
        return _piecewise_linear(jnp.asarray(self.amplitude), jnp.asarray(self.spring_slopes), jnp.asarray(x))

    def dashpot_moment(self, v):
        """f_d(v) [rad/s^2] of the time-domain element at scaled lag rates v [rad/s]."""
        knots = self.frequency * jnp.asarray(self.amplitude)
        return _piecewise_linear(knots, jnp.asarray(self.dashpot_slopes), jnp.asarray(v))

    def complex_stiffness(self, A, frequency=None):
        """(K'(A), K''(A)) [1/s^2] of the time-domain element under a lag motion of amplitude A [rad]
        (scaled) at frequency omega [rad/s] (default the test frequency): the first harmonic of
        f_s and f_d in closed form. At omega_m it is the table at the table's amplitudes, constant
        below the first one; at another frequency the dashpot's loss is that of the rate amplitude
        omega A. Any shape of A (and frequency, broadcast against it)."""
        omega = self.frequency if frequency is None else frequency
        A = jnp.asarray(A)
        omega = jnp.broadcast_to(jnp.asarray(omega, dtype=A.dtype), jnp.broadcast_shapes(jnp.shape(omega), A.shape))
        A = jnp.broadcast_to(A, omega.shape)
        x = np.concatenate([[0.0], self.amplitude])

        def gain(knots, slopes, amplitude):
            # N(a) / a of the piecewise-linear function at amplitude a: below the first knot its
            # first slope exactly (a clamped there: no 0 / 0 at a = 0, and the same value).
            a = jnp.maximum(amplitude, knots[1])
            r = _lead(knots, a.ndim) / a[..., None]
            w = _saturation_gain(r[..., 1:]) - _saturation_gain(r[..., :-1])
            last = 1.0 - _saturation_gain(r[..., -1])  # the last slope continues beyond the table
            weights = jnp.concatenate([w[..., :-1], (w[..., -1] + last)[..., None]], axis=-1)
            return jnp.sum(_lead(jnp.asarray(slopes), a.ndim) * weights, axis=-1)

        storage = gain(x, self.spring_slopes, A)
        loss = omega * gain(self.frequency * x, self.dashpot_slopes, omega * A)
        return storage, loss

    def complex_stiffness_hz(self, A, P):
        """(K'(A), K''(A)) in the paper's Hz^2 units at a lag motion of amplitude A [rad] and
        frequency P [Hz] (its sign ignored)."""
        storage, loss = self.complex_stiffness(A, TWO_PI * jnp.abs(jnp.asarray(P)))
        return storage / TWO_PI**2, loss / TWO_PI**2


#: Names of the table-driven blade-damper laws, and what each holds.
TABLE_DAMPERS = {"tabulated": ForceVelocityTable, "elastomeric": ElastomerTable}
