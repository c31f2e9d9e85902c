"""Boundaries of a stability map as polylines (``boundaries:``), under /map/boundaries.

In the plane of two grid axes (``spec.boundaries["axes"]``, x then y) and in each 2-D slice of
the grid (every combination of the other axes' values, C order), a boundary is the zero contour
of an indicator that is positive on one side:

- ``linear``: the multiblade growth rate [Hz] (``analyses.linear.growth_rate``; for a sweep
  reduced over Omega its worst case over the speed range, ``analyses.worst_case``);
- ``cycles``: +1 where harmonic balance finds a limit cycle, -1 where it finds none;
- ``limits``: the largest cycle's amplitude minus the limit, one indicator per limit of
  ``spec.limits`` (lag_deg: xi0 / kappa [deg]; roll: theta_x0 [rad]; pitch: theta_z0 [rad]);
  no cycle counts as below the limit;
- ``threshold``: with theta_x0 a plane axis, the disturbance threshold curve itself
  (``threshold/threshold`` against the other plane axis); else the contours of the threshold
  field at ``boundaries.threshold_levels`` [rad] (default: up to three round levels between the
  field's quartiles, ``default_threshold_levels``).

The indicator at the grid nodes is read from the grid's results. Every grid edge (neighbouring
nodes along x or along y) where its sign changes holds one crossing, refined by bisection along
that grid line, the other coordinate fixed (in log for a log-spaced axis): on the indicator
itself (the growth rate, or harmonic balance at the midpoint) to ``LINEAR_RTOL`` / ``HB_RTOL``
relative in the coordinate (relative to the bracket's larger end). A harmonic-balance bisection
follows the cycle of the bracket's positive end (one Newton solve from it at each midpoint,
besides the grid's multi-seed search: ``hb_indicator``), so a cycle that the multi-seed search
misses at a midpoint does not move the crossing. Threshold contours are not re-integrated: their
crossings are the linear interpolation of the stored field along the edge, as are the
harmonic-balance crossings of a sweep reduced over Omega (its nodes hold a worst case over the
speeds, which one harmonic-balance solve does not give). The crossings are joined cell by cell
(marching squares): a cell with two crossing edges holds one segment; a saddle cell (four) is
resolved by the indicator at the cell's centre (the corners whose sign differs from the centre's
are cut off). Segments that share an edge are chained into polylines: open ones end on the
grid's border or beside a cell with a NaN corner, closed ones repeat their first vertex.

The crossings of one slice are bisected all at once, in batches of at most ``BATCH`` rotors (one
compiled call per batch width and indicator), as the grid's chunks are. What is not guaranteed:
a boundary that enters and leaves a grid cell through the same edge (two crossings on one grid
line between neighbouring nodes) is not seen, as in any contouring of sampled values; and the
nodes are the grid's own results (a node where the multi-seed search misses a cycle is drawn as
one without it, and the lines go round it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np

from ..parameters import PARAMETER_NAMES
from .spec import SweepSpec

#: Relative width [1] of the final bracket of a crossing of the linear growth rate.
LINEAR_RTOL = 1e-6
#: Relative width [1] of the final bracket of a harmonic-balance crossing (existence, limits):
#: each step is a harmonic-balance solve from the seeds; finer than this the answer is decided
#: by which seed converges, not by the cycle branch.
HB_RTOL = 1e-5
#: Rotors per compiled call of an indicator (the batched eigenvalue solvers stay well inside
#: what one XLA call handles).
BATCH = 256
#: The limit names of ``spec.limits`` and their words on a plot.
LIMIT_LABELS = {"lag_deg": ("lag", "deg"), "roll": ("roll", "rad"), "pitch": ("pitch", "rad")}

GROUP = "map/boundaries"


@dataclass
class Polylines:
    """Polylines in the plane (x, y) of a map: the vertices of all of them, back to back.

    Attributes:
        x, y: (vertices,) coordinates in the axes' units.
        count: (polylines,) vertices of each polyline (a CF contiguous ragged array).
        slice: {other axis: (polylines,) its value} for each polyline.
        attrs: x_axis, y_axis, method, tolerance (and level / limit where they apply).
    """

    x: np.ndarray
    y: np.ndarray
    count: np.ndarray
    slice: dict[str, np.ndarray]
    attrs: dict[str, Any] = field(default_factory=dict)

    def lines(self) -> list[tuple[np.ndarray, np.ndarray, dict[str, float]]]:
        """[(x, y, {other axis: value})] one per polyline."""
        out, start = [], 0
        for k, n in enumerate(np.asarray(self.count, int)):
            out.append((self.x[start:start + n], self.y[start:start + n],
                        {a: float(v[k]) for a, v in self.slice.items()}))
            start += n
        return out


# --------------------------------------------------------------------------------------------
# Marching squares


def _node_positive(f: np.ndarray) -> np.ndarray:
    return np.asarray(f) > 0


def crossing_edges(f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The grid edges of a 2-D field f (x index first) where its sign changes (both ends finite):
    (along-x edges (i, j): nodes (i, j)-(i+1, j), along-y edges (i, j): nodes (i, j)-(i, j+1)),
    each an (n, 2) index array."""
    f = np.asarray(f, float)
    ok = np.isfinite(f)
    s = _node_positive(f)
    ex = (s[1:, :] != s[:-1, :]) & ok[1:, :] & ok[:-1, :]
    ey = (s[:, 1:] != s[:, :-1]) & ok[:, 1:] & ok[:, :-1]
    return np.argwhere(ex), np.argwhere(ey)


def march(f: np.ndarray, centre: Callable[[np.ndarray], np.ndarray] | None = None) -> list[tuple[tuple, tuple]]:
    """The segments of the zero contour of a 2-D field ``f`` (x index first), each a pair of
    edge keys ("x", i, j) / ("y", i, j) (``crossing_edges``). ``centre``: (cells, 2) cell
    indices -> the indicator at their centres, asked for the saddle cells only (None: the mean
    of the corners)."""
    f = np.asarray(f, float)
    nx, ny = f.shape
    s = _node_positive(f)
    ok = np.isfinite(f)
    segments, saddles = [], []
    for i in range(nx - 1):
        for j in range(ny - 1):
            corners = [(i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)]
            if not all(ok[c] for c in corners):
                continue
            sc = [s[c] for c in corners]
            # edge k joins corner k and corner k+1 (mod 4)
            keys = [("x", i, j), ("y", i + 1, j), ("x", i, j + 1), ("y", i, j)]
            cut = [k for k in range(4) if sc[k] != sc[(k + 1) % 4]]
            if len(cut) == 2:
                segments.append((keys[cut[0]], keys[cut[1]]))
            elif len(cut) == 4:
                saddles.append((i, j, keys, sc))
    if saddles:
        cells = np.array([(i, j) for i, j, _, _ in saddles])
        if centre is None:
            mid = np.array([np.mean([f[i, j], f[i + 1, j], f[i + 1, j + 1], f[i, j + 1]]) for i, j in cells])
        else:
            mid = np.asarray(centre(cells), float)
        for (i, j, keys, sc), m in zip(saddles, mid):
            positive = bool(m > 0)
            # cut off the corners whose sign differs from the centre's: corner k lies between
            # edges k-1 and k
            for k in range(4):
                if sc[k] != positive:
                    segments.append((keys[(k - 1) % 4], keys[k]))
    return segments


def chain(segments: list[tuple[tuple, tuple]]) -> list[list[tuple]]:
    """Join segments that share an edge key into polylines (lists of edge keys); a closed one
    repeats its first key at the end. Open ones first, each from an end of degree one."""
    links: dict[tuple, list[int]] = {}
    for n, (a, b) in enumerate(segments):
        links.setdefault(a, []).append(n)
        links.setdefault(b, []).append(n)
    used = [False] * len(segments)
    lines = []

    def walk(start):
        line, key = [start], start
        while True:
            nxt = [n for n in links[key] if not used[n]]
            if not nxt:
                return line
            n = nxt[0]
            used[n] = True
            a, b = segments[n]
            key = b if a == key else a
            line.append(key)
            if key == start:
                return line

    for key in sorted(k for k, v in links.items() if len(v) == 1):
        if any(not used[n] for n in links[key]):
            lines.append(walk(key))
    for n in range(len(segments)):
        if not used[n]:
            lines.append(walk(segments[n][0]))
    return lines


# --------------------------------------------------------------------------------------------
# Refinement along grid lines


def _is_log(values: np.ndarray, spacing: str) -> bool:
    """Whether an axis is bisected (and interpolated) in log: a log-spaced axis, or a list of
    values in geometric progression (as the map plot draws it on a log scale)."""
    v = np.asarray(values, float)
    if spacing in ("log", "linear"):
        return spacing == "log"
    if v.size < 3 or np.any(v <= 0):
        return False
    d, r = np.diff(v), np.diff(np.log(v))
    return not np.allclose(d, d[0], rtol=1e-6) and np.allclose(r, r[0], rtol=1e-6)


def bisect_crossings(indicator: Callable[[np.ndarray], np.ndarray], lo: np.ndarray, hi: np.ndarray,
                     positive_lo: np.ndarray, log: np.ndarray, rtol: float) -> np.ndarray:
    """Bisect n brackets [lo, hi] of one coordinate at once to ``rtol`` relative width.

    indicator: (n,) coordinates -> (n,) values (the other coordinates of each bracket are bound
    in it), or a ``Tracked`` one of the coordinates (it follows a state from each bracket's
    positive end, updated when the midpoint is positive); positive_lo: whether the indicator is
    > 0 at lo. log: bisect in log(coordinate).
    The final width is at most rtol times max(|lo|, |hi|) (rtol in log(coordinate) for log).
    Returns the midpoints of the final brackets. The steps are as many as the widest bracket
    needs (all brackets take them: one batch per step)."""
    lo, hi = np.asarray(lo, float).copy(), np.asarray(hi, float).copy()
    log = np.asarray(log, bool)
    if lo.size == 0:
        return lo
    to_t = lambda v: np.where(log, np.log(np.where(log, v, 1.0)), v)  # noqa: E731
    from_t = lambda t: np.where(log, np.exp(np.where(log, t, 0.0)), t)  # noqa: E731
    a, b = to_t(lo), to_t(hi)
    # relative to the bracket's larger end: an edge that starts at zero (no damper) ends too
    scale = np.where(log, 1.0, np.maximum(np.maximum(np.abs(lo), np.abs(hi)), 1e-300))
    need = np.abs(b - a) / (rtol * scale)
    steps = int(math.ceil(math.log2(max(float(need.max()), 1.0)))) + 1
    tracked = isinstance(indicator, Tracked)
    if tracked:  # what is followed: the state at each bracket's positive end
        state = indicator.start(from_t(np.where(positive_lo, a, b)))[1]
    for _ in range(steps):
        m = 0.5 * (a + b)
        if tracked:
            value, found = indicator.step(from_t(m), state)
            fm = _node_positive(value)
            state = np.where(fm[:, None], found, state)
        else:
            fm = _node_positive(indicator(from_t(m)))
        move_lo = fm == positive_lo
        a = np.where(move_lo, m, a)
        b = np.where(move_lo, b, m)
    return from_t(0.5 * (a + b))


# --------------------------------------------------------------------------------------------
# Indicators


_COMPILED: dict[str, Callable] = {}


def _param_axes(spec: SweepSpec) -> list[str]:
    return [a.name for a in spec.axes if a.name in PARAMETER_NAMES]


#: Batch widths of the compiled indicators: a call is padded to the smallest that holds it (at
#: most two compilations per indicator).
_WIDTHS = (32, BATCH)


def _batched(spec: SweepSpec, kind: str, point: Callable, extra: tuple[str, ...] = ()) -> Callable:
    """{axis: (n,) values} -> the point function's outputs, (n, ...) numpy arrays (a tuple of
    them for a point function that returns a tuple), in padded batches of at most BATCH.
    extra: inputs that are not axes, passed through (e.g. a seed, (n, k))."""
    names = _param_axes(spec)
    key = repr((kind, spec.structure, spec.analyses, names,
                None if spec.reduced is None else np.asarray(spec.reduced.values).tolist()))
    if key not in _COMPILED:
        _COMPILED[key] = jax.jit(jax.vmap(point, in_axes=(None, 0)))
    compiled = _COMPILED[key]

    def run(values: dict[str, np.ndarray]):
        n = len(next(iter(values.values())))
        width = next((w for w in _WIDTHS if w >= n), BATCH)
        parts = []
        for start in range(0, n, width):
            stop = min(start + width, n)
            chunk = {k: np.asarray(v[start:stop], float) for k, v in values.items()
                     if k in names or k == "Omega" or k in extra}
            chunk = {k: np.concatenate([v, np.repeat(v[-1:], width - len(v), axis=0)]) for k, v in chunk.items()}
            result = compiled(spec.base_params, chunk)
            parts.append(jax.tree_util.tree_map(lambda r: np.asarray(r)[:stop - start], result))
        return jax.tree_util.tree_map(lambda *r: np.concatenate(r), *parts)

    return run


def _params(base, names, values):
    return base.replace(**{n: values[n] for n in names}) if names else base


def linear_indicator(spec: SweepSpec) -> Callable[[dict[str, np.ndarray]], np.ndarray]:
    """{axis: (n,) values} -> the growth rate [Hz] there (the worst over the reduced speeds for
    a reduced sweep)."""
    from ..analyses.linear import growth_rate
    from ..analyses.worst_case import worst_growth_rate

    names = _param_axes(spec)
    if spec.reduced is not None:
        speeds = np.asarray(spec.reduced.values, float)
        point = lambda base, v: worst_growth_rate(_params(base, names, v), speeds).growth_rate  # noqa: E731
    else:
        point = lambda base, v: growth_rate(_params(base, names, v), v["Omega"])  # noqa: E731
    return _batched(spec, "linear", point)


def _hb_options(spec: SweepSpec):
    from ..analyses.harmonic_balance import HBOptions
    from .kernel import DEFAULT_MAX_BRANCHES

    hb = dict(spec.analyses.get("hb", {}))
    hb.setdefault("max_branches", DEFAULT_MAX_BRANCHES)
    return HBOptions(**hb)


#: The columns of the harmonic-balance indicators: existence, then the limits.
_HB_COLUMNS = ("cycles", "lag_deg", "roll", "pitch")


class Tracked:
    """An indicator that follows a cycle along the bisection: ``start(values)`` -> (indicator,
    state) at points where nothing is known yet; ``step(values, state)`` -> (indicator, state)
    seeded with the state of the bracket's positive end (``bisect_crossings``)."""

    def __init__(self, run: Callable, column: int):
        self.run, self.column = run, column

    def __call__(self, values: dict[str, np.ndarray]) -> np.ndarray:
        return self.start(values)[0]

    def start(self, values):
        n = len(next(iter(values.values())))
        return self.step(values, None if n == 0 else np.full((n, self.run.n_unknowns), np.nan))

    def step(self, values, state):
        f, y = self.run({**values, "_y0": state})
        return f[:, self.column], y


def hb_indicator(spec: SweepSpec, limit: str | None = None) -> Tracked:
    """{axis: (n,) values} -> +1 / -1 where harmonic balance finds a cycle / none (limit None);
    else the largest cycle's amplitude minus ``spec.limits[limit]`` (-limit without a cycle).

    The cycles are those of ``limit_cycles`` (the grid's multi-seed search, with the sweep's
    options) and, inside a bisection, the cycle of the bracket's positive end followed by one
    Newton solve from it (``Tracked``): the multi-seed search alone misses the large cycle at
    some speeds where it exists (beyond the linear band), which would put a crossing where the
    branch has none. One compiled function serves every column."""
    from ..analyses.harmonic_balance import limit_cycles, solve_limit_cycle

    names = _param_axes(spec)
    options = _hb_options(spec)
    bounds = jnp.asarray([0.0] + [float(spec.limits.get(n, 0.0)) for n in _HB_COLUMNS[1:]])

    def point(base, v):
        params = _params(base, names, v)
        result = limit_cycles(params, v["Omega"], options=options)
        b = result.branches
        y0 = v["_y0"]
        seeded = jnp.all(jnp.isfinite(y0))
        one = solve_limit_cycle(params, v["Omega"], jnp.where(seeded, y0, 1.0), options=options)
        join = lambda a, c: jnp.concatenate([a, c[None]])  # noqa: E731
        ok = join(jnp.isfinite(b.theta_x0), seeded & one.converged & jnp.isfinite(one.theta_x0))
        roll, xi0 = join(b.theta_x0, one.theta_x0), join(b.xi0, one.xi0)
        pitch = join(b.theta_z0, one.theta_z0) if params.pitch else roll
        exist = jnp.where(jnp.any(ok), 1.0, -1.0)
        largest = [jnp.max(jnp.where(ok, a, 0.0)) for a in (jnp.degrees(xi0 / params.kappa[..., 0]), roll, pitch)]
        ys = jnp.concatenate([b.y, one.y[None]])
        pick = jnp.argmax(jnp.where(ok, roll, -jnp.inf))
        y = jnp.where(jnp.any(ok), ys[pick], jnp.nan)
        return jnp.stack([exist] + largest) - bounds, y

    run = _batched(spec, f"hb {sorted(spec.limits.items())}", point, extra=("_y0",))
    run.n_unknowns = 6 if spec.base_params.pitch else 4
    return Tracked(run, _HB_COLUMNS.index(limit or "cycles"))


def _hb_refined(spec: SweepSpec, limit: str | None):
    """The harmonic-balance indicator that refines crossings; None for a sweep reduced over
    Omega (its nodes hold a worst case over the speeds: the crossings are then interpolated)."""
    return None if spec.reduced is not None else hb_indicator(spec, limit)


def _hb_node_values(spec: SweepSpec, fields: dict[str, np.ndarray], limit: str | None) -> np.ndarray:
    """The hb indicator at the grid nodes, from the grid's results."""
    n = np.asarray(fields["hb/n_branches"])
    if limit is None:
        return np.where(n > 0, 1.0, -1.0)
    kappa = float(np.asarray(spec.base_params.kappa)[0])
    path = {"lag_deg": "hb/xi0", "roll": "hb/theta_x0", "pitch": "hb/theta_z0"}[limit]
    amp = np.asarray(fields[path], float)
    if limit == "lag_deg":
        amp = np.degrees(amp / kappa)
    amp = np.where(np.isfinite(amp), amp, 0.0).max(axis=-1)
    return amp - float(spec.limits[limit])


# --------------------------------------------------------------------------------------------
# Boundaries of a sweep


def plane(spec: SweepSpec) -> tuple[str, str, list[str]]:
    """(x axis, y axis, the other axes) of the boundaries' plane."""
    x, y = spec.boundaries["axes"]
    return x, y, [a.name for a in spec.axes if a.name not in (x, y)]


def _slices(spec: SweepSpec, field_values: np.ndarray, dims: tuple[str, ...]):
    """Yield ({other axis: value}, 2-D field (x, y)) for each slice of a field over ``dims``."""
    x, y, others = plane(spec)
    axes = {a.name: np.asarray(a.values, float) for a in spec.axes}
    others = [o for o in others if o in dims]
    moved = np.moveaxis(np.asarray(field_values), [dims.index(x), dims.index(y)], [0, 1]) \
        if x in dims and y in dims else None
    rest = [d for d in dims if d not in (x, y)]
    for index in np.ndindex(*[len(axes[o]) for o in rest]):
        yield {o: float(axes[o][i]) for o, i in zip(rest, index)}, moved[(slice(None), slice(None)) + index]


def contour_lines(spec: SweepSpec, f2: np.ndarray, fixed: dict[str, float],
                  indicator: Callable[[dict[str, np.ndarray]], np.ndarray] | None, rtol: float):
    """The polylines [(x, y)] of the zero contour of one slice's field ``f2`` (x index first),
    its crossings bisected with ``indicator`` ({axis: values} -> values; None: linear
    interpolation of f2 along the edge)."""
    x, y, _ = plane(spec)
    axes = {a.name: a for a in spec.axes}
    xv, yv = np.asarray(axes[x].values, float), np.asarray(axes[y].values, float)
    xlog, ylog = _is_log(xv, axes[x].spacing), _is_log(yv, axes[y].spacing)
    ex, ey = crossing_edges(f2)
    s = _node_positive(f2)
    n = len(ex) + len(ey)
    px, py = np.empty(n), np.empty(n)
    keys = [("x", int(i), int(j)) for i, j in ex] + [("y", int(i), int(j)) for i, j in ey]
    if n and indicator is None:
        for k, (d, i, j) in enumerate(keys):
            i2, j2 = (i + 1, j) if d == "x" else (i, j + 1)
            fa, fb = f2[i, j], f2[i2, j2]
            w = fa / (fa - fb)
            if d == "x":
                px[k], py[k] = _lerp(xv[i], xv[i2], w, xlog), yv[j]
            else:
                px[k], py[k] = xv[i], _lerp(yv[j], yv[j2], w, ylog)
    elif n:
        # along x: the x coordinate is bisected, y fixed; along y the other way round
        ix, jx = ex[:, 0], ex[:, 1]
        iy, jy = ey[:, 0], ey[:, 1]
        lo = np.concatenate([xv[ix], yv[jy]])
        hi = np.concatenate([xv[ix + 1], yv[jy + 1]])
        pos_lo = np.concatenate([s[ix, jx], s[iy, jy]])
        log = np.concatenate([np.full(len(ex), xlog), np.full(len(ey), ylog)])
        fixed_x = np.concatenate([np.full(len(ex), np.nan), xv[iy]])
        fixed_y = np.concatenate([yv[jx], np.full(len(ey), np.nan)])
        along_x = np.arange(n) < len(ex)

        def coordinates(t):
            values = {name: np.full(n, v) for name, v in fixed.items()}
            values[x] = np.where(along_x, t, fixed_x)
            values[y] = np.where(along_x, fixed_y, t)
            return values

        if isinstance(indicator, Tracked):
            along = Tracked(None, indicator.column)
            along.start = lambda t: indicator.start(coordinates(t))  # noqa: E731
            along.step = lambda t, state: indicator.step(coordinates(t), state)  # noqa: E731
        else:
            along = lambda t: indicator(coordinates(t))  # noqa: E731
        t = bisect_crossings(along, lo, hi, pos_lo, log, rtol)
        px, py = np.where(along_x, t, fixed_x), np.where(along_x, fixed_y, t)
    point = {key: (px[k], py[k]) for k, key in enumerate(keys)}

    def centre(cells):
        cx = np.array([_lerp(xv[i], xv[i + 1], 0.5, xlog) for i, _ in cells])
        cy = np.array([_lerp(yv[j], yv[j + 1], 0.5, ylog) for _, j in cells])
        values = {name: np.full(len(cells), v) for name, v in fixed.items()}
        values[x], values[y] = cx, cy
        return indicator(values)

    lines = chain(march(f2, centre if indicator is not None else None))
    return [(np.array([point[k][0] for k in line]), np.array([point[k][1] for k in line])) for line in lines]


def _lerp(a, b, w, log):
    return float(np.exp(np.log(a) + w * (np.log(b) - np.log(a)))) if log else float(a + w * (b - a))


def _collect(spec: SweepSpec, field_values, dims, indicator, rtol, attrs) -> Polylines:
    x, y, others = plane(spec)
    xs, ys, counts, slices = [], [], [], {o: [] for o in others}
    for fixed, f2 in _slices(spec, field_values, dims):
        for lx, ly in contour_lines(spec, f2, fixed, indicator, rtol):
            xs.append(lx), ys.append(ly), counts.append(len(lx))
            for o in others:
                slices[o].append(fixed.get(o, np.nan))
    return _polylines(spec, xs, ys, counts, slices, attrs)


def _polylines(spec, xs, ys, counts, slices, attrs) -> Polylines:
    x, y, _ = plane(spec)
    return Polylines(x=np.concatenate(xs) if xs else np.empty(0), y=np.concatenate(ys) if ys else np.empty(0),
                     count=np.asarray(counts, dtype=np.int64),
                     slice={o: np.asarray(v, float) for o, v in slices.items()},
                     attrs={"x_axis": x, "y_axis": y, **attrs})


def _threshold_curve(spec: SweepSpec, threshold: np.ndarray, dims: tuple[str, ...]) -> Polylines:
    """With theta_x0 a plane axis: the threshold against the other plane axis, one polyline per
    run of finite values in each slice."""
    x, y, others = plane(spec)
    column = y if x == "theta_x0" else x
    axes = {a.name: np.asarray(a.values, float) for a in spec.axes}
    moved = np.moveaxis(np.asarray(threshold, float), dims.index(column), 0)
    rest = [d for d in dims if d != column]
    xs, ys, counts, slices = [], [], [], {o: [] for o in others}
    for index in np.ndindex(*[len(axes[o]) for o in rest]):
        t = moved[(slice(None),) + index]
        fixed = {o: float(axes[o][i]) for o, i in zip(rest, index)}
        finite = np.isfinite(t)
        edges = np.flatnonzero(np.diff(np.concatenate([[0], finite.astype(int), [0]])))
        for a, b in zip(edges[::2], edges[1::2]):
            c, v = axes[column][a:b], t[a:b]
            xs.append(c if x == column else v), ys.append(v if x == column else c), counts.append(b - a)
            for o in others:
                slices[o].append(fixed.get(o, np.nan))
    return _polylines(spec, xs, ys, counts, slices,
                      {"method": "the disturbance threshold of each column (bisection on time integration)",
                       "tolerance": np.nan})


def default_threshold_levels(threshold: np.ndarray) -> list[float]:
    """Threshold levels [rad] when none are given: three round values inside the field's range."""
    t = np.asarray(threshold, float)
    t = t[np.isfinite(t) & (t > 0)]
    if t.size == 0:
        return []
    lo, hi = float(np.quantile(t, 0.25)), float(np.quantile(t, 0.75))
    levels = sorted({float(f"{v:.1g}") for v in np.geomspace(max(lo, 1e-12), max(hi, 1e-12), 3)})
    return levels


def map_boundaries(spec: SweepSpec, fields: dict[str, np.ndarray],
                   field_dims: dict[str, tuple[str, ...]] | None = None) -> dict[str, Polylines]:
    """Every boundary of ``spec.boundaries`` from the grid results ``fields`` ({path: array},
    grid-shaped; "threshold/threshold" over the grid axes but theta_x0): {name: Polylines},
    name "linear", "cycles", "limits/<limit>", "threshold" or "threshold/<level>"."""
    if not spec.boundaries:
        return {}
    dims = spec.axis_names
    out: dict[str, Polylines] = {}
    for kind in spec.boundaries["kinds"]:
        if kind == "linear":
            out["linear"] = _collect(spec, fields["linear/growth_rate"], dims, linear_indicator(spec), LINEAR_RTOL,
                                     {"method": "bisection of the multiblade growth rate along grid lines"
                                      + (" (worst case over Omega)" if spec.reduced is not None else "")
                                      + ", marching squares", "tolerance": LINEAR_RTOL, "units": "Hz"})
        elif kind == "cycles":
            out["cycles"] = _collect(spec, _hb_node_values(spec, fields, None), dims, _hb_refined(spec, None), HB_RTOL,
                                     {"method": "bisection on the existence of a harmonic-balance limit cycle along "
                                      "grid lines, marching squares", "tolerance": HB_RTOL})
        elif kind == "limits":
            for name in spec.limits:
                words, units = LIMIT_LABELS[name]
                out[f"limits/{name}"] = _collect(
                    spec, _hb_node_values(spec, fields, name), dims, _hb_refined(spec, name), HB_RTOL,
                    {"method": f"bisection on the largest harmonic-balance {words} amplitude minus the limit along "
                     "grid lines, marching squares", "tolerance": HB_RTOL, "limit": float(spec.limits[name]),
                     "limit_units": units, "limit_name": name})
        elif kind == "threshold":
            tdims = (field_dims or {}).get("threshold/threshold") or tuple(d for d in dims if d != "theta_x0")
            threshold = np.asarray(fields["threshold/threshold"], float)
            if "theta_x0" in spec.boundaries["axes"]:
                out["threshold"] = _threshold_curve(spec, threshold, tuple(tdims))
                continue
            levels = spec.boundaries.get("threshold_levels") or default_threshold_levels(threshold)
            for level in levels:
                out[f"threshold/{level:g}"] = _collect(
                    spec, threshold - level, tuple(tdims), None, 0.0,
                    {"method": "linear interpolation of the disturbance threshold along grid lines, marching squares",
                     "tolerance": np.nan, "level": float(level), "level_units": "rad"})
    return out


def boundary_group_attrs(spec: SweepSpec) -> dict[str, Any]:
    x, y, others = plane(spec)
    return {"x_axis": x, "y_axis": y, "slice_axes": " ".join(others), "kinds": " ".join(spec.boundaries["kinds"])}


#: The grid results the boundaries are computed from.
SOURCE_FIELDS = ("linear/growth_rate", "hb/n_branches", "hb/xi0", "hb/theta_x0", "hb/theta_z0", "threshold/threshold")


def _units(spec: SweepSpec, name: str) -> str:
    axes = {a.name: a for a in spec.axes}
    return axes[name].units if name in axes else "1"


def polyline_groups(spec: SweepSpec, boundaries: dict[str, Polylines]) -> dict[str, dict[str, Any]]:
    """The boundaries as ``SweepFile.write_polylines`` takes them."""
    out = {}
    for name, p in boundaries.items():
        units = {"x": _units(spec, p.attrs["x_axis"]), "y": _units(spec, p.attrs["y_axis"]),
                 **{a: _units(spec, a) for a in p.slice}}
        out[name] = {"x": p.x, "y": p.y, "count": p.count, "slice": p.slice, "units": units,
                     "attrs": {**p.attrs, "kind": name.split("/")[0]}}
    return out


def in_memory(spec: SweepSpec, boundaries: dict[str, Polylines]):
    """(fields, attrs, group attrs) of the boundaries as ``compute_sweep`` keeps them: the
    paths and attributes that ``read_sweep`` reads from the file."""
    fields, attrs, groups = {}, {}, {GROUP: boundary_group_attrs(spec)}
    for name, line in polyline_groups(spec, boundaries).items():
        base = f"{GROUP}/{name}"
        groups[base] = dict(line["attrs"])
        for key in ("x", "y"):
            fields[f"{base}/{key}"] = np.asarray(line[key], dtype=np.float64)
            attrs[f"{base}/{key}"] = {"units": line["units"][key], "description": f"vertices, {key} coordinate"}
        fields[f"{base}/count"] = np.asarray(line["count"], dtype=np.int64)
        attrs[f"{base}/count"] = {"units": "1", "sample_dimension": "vertex",
                                  "description": "vertices of each polyline, back to back in x and y"}
        for axis, values in line["slice"].items():
            fields[f"{base}/slice/{axis}"] = np.asarray(values, dtype=np.float64)
            attrs[f"{base}/slice/{axis}"] = {"units": line["units"][axis],
                                             "description": f"value of {axis} of each polyline's slice"}
    return fields, attrs, groups


def read_boundaries(fields: dict[str, np.ndarray], group_attrs: dict[str, dict[str, Any]]) -> dict[str, Polylines]:
    """The boundaries of a sweep read back ({path: values} and {group: attrs} of ``read_sweep``
    or ``compute_sweep``): {name: Polylines}, name as ``map_boundaries``'s."""
    out = {}
    prefix = GROUP + "/"
    for path in fields:
        if path.startswith(prefix) and path.endswith("/count"):
            name = path[len(prefix):-len("/count")]
            base = prefix + name
            slices = {p[len(base) + 7:]: np.asarray(v, float) for p, v in fields.items()
                      if p.startswith(base + "/slice/")}
            out[name] = Polylines(x=np.asarray(fields[base + "/x"], float), y=np.asarray(fields[base + "/y"], float),
                                  count=np.asarray(fields[path], np.int64), slice=slices,
                                  attrs=dict(group_attrs.get(base, {})))
    return out


__all__ = ["BATCH", "GROUP", "HB_RTOL", "LINEAR_RTOL", "SOURCE_FIELDS", "Polylines", "Tracked", "bisect_crossings",
           "boundary_group_attrs", "chain", "contour_lines", "crossing_edges", "default_threshold_levels",
           "hb_indicator", "in_memory", "linear_indicator", "map_boundaries", "march", "plane", "polyline_groups",
           "read_boundaries"]
