"""Proof of a sizing optimum: the exact friction model, time integration and a brute-force grid.

``exact_threshold_check`` judges a disturbance-threshold constraint with the exact model: at
each operating point the smallest roll disturbance that reaches the large cycle by bisection
(``EXACT_BISECT`` steps) on the outcome of adaptive time integration with stick-slip friction
(``analyses.thresholds.disturbance_threshold`` with ``THRESHOLD_OPTIONS``), next to the
smoothed-friction surrogate that gave the optimiser its gradient (``sizing.disturbance``). The
constraint holds when the exact threshold is on the feasible side of the limit, without
tolerance (both are time integrations of the same equations; only the friction law differs).
The sizing run (``sizing.driver``) calls it at the optimum and corrects the optimum where the
exact value is not within ``EXACT_TOLERANCE`` of the limit.

``time_integration_check`` integrates the rotor at the optimal design in time (adaptive Tsit5,
``analyses.time_integration``): for the limit-cycle quantities it starts on the largest
harmonic-balance cycle at the speeds where the peaks are and at evenly spaced speeds between,
and reads the settled amplitudes; for the disturbance threshold it takes the exact-model
threshold (``exact_threshold_check``: the outcome rule, not the smooth decision function of
``sizing.disturbance``) and integrates the limit disturbance itself (exact friction). A
limit-cycle constraint "holds within 5 %" when the time-domain value is within
``TIME_INTEGRATION_TOLERANCE`` of the limit on its side (harmonic balance keeps one harmonic: the
ODE amplitudes of this model are 2-4 % above it, see the README); the threshold holds without
tolerance, as above.

``grid_check`` runs a brute-force grid over the same design variables through the sweep engine
(``sweep.compute_sweep`` on a sweep built with ``sweep.sweep_spec``, in memory): nested grids, each ``num`` points per
variable (log-spaced where the lower bound is > 0), the first over the bounds, each next over
the cells next to the best feasible point of the one before, until its step is below
``GRID_RESOLUTION`` relative. Feasibility and the objective are computed from the sweep's
datasets with exact maxima over the speeds (no smoothing); the sweep's disturbance thresholds
use its default, exact friction (``THRESHOLD_OPTIONS``).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ..analyses import thresholds as th
from ..analyses import time_integration as ti
from ..analyses.harmonic_balance import HBOptions, limit_cycles
from .disturbance import DISTURBANCE_OPTIONS, friction_attributes, roll_disturbance_threshold
from .objectives import HB_QUANTITIES, apply_design, growth_rates

#: Relative tolerance of the time-integration confirmation of a constraint: one harmonic
#: against the full motion, the accuracy harmonic balance can promise (README, measured agreement).
TIME_INTEGRATION_TOLERANCE = 0.05
#: The nested brute-force grids stop refining when their relative step is below this.
GRID_RESOLUTION = 0.005
#: Most nested levels of the brute-force grid.
GRID_LEVELS = 6
#: Bisection steps of the exact-model threshold: the default range [0.05, 2] rad (ratio 40)
#: shrinks to a bracket 40^(2^-24) - 1 = 2.2e-7 wide (relative).
EXACT_BISECT = 24
#: The exact-model threshold meets its limit "tightly" within this relative distance on the
#: feasible side (the optimiser's own accuracy: the default gap tolerance of the smooth
#: extrema, ``optimizer.Sharpness.gap_tol``); ``sizing.driver`` corrects an optimum outside it.
EXACT_TOLERANCE = 2e-3


# --------------------------------------------------------------------------------------------
# Curves against rotor speed


def design_curves(params, speeds, design, hb_options=None) -> dict[str, np.ndarray]:
    """Every harmonic-balance branch (roll theta_x0 [rad], lag [deg], lambda [Hz]) and the linear
    growth rate [Hz] against rotor speed at one design; arrays (n_speeds, branch) / (n_speeds,)."""
    rotor = apply_design(params, {k: jnp.asarray(v) for k, v in design.items()})
    speeds = jnp.asarray(speeds)
    out: dict[str, np.ndarray] = {}
    if rotor.N >= 3 and rotor.geometry == "linear":
        cycles = limit_cycles(rotor, speeds, options=HBOptions(**(hb_options or {})))
        b = cycles.branches
        found = np.asarray(b.converged)
        out["theta_x0"] = np.where(found, np.asarray(b.theta_x0), np.nan)
        out["lag_deg"] = np.where(found, np.rad2deg(np.asarray(b.xi0) / float(rotor.kappa[0])), np.nan)
        out["lam"] = np.where(found, np.asarray(b.lam), np.nan)
        out["n_branches"] = np.asarray(cycles.n_branches).astype(np.int32)
    if rotor.N >= 3:
        out["growth_rate"] = np.asarray(growth_rates(rotor, speeds))
    return out


# --------------------------------------------------------------------------------------------
# Time integration


def _check_speeds(curves, speeds, count: int) -> np.ndarray:
    """Indices of the speeds to integrate: the roll and lag peaks and evenly spaced speeds with a
    limit cycle, ``count`` in all at most."""
    roll = np.nan_to_num(np.nanmax(curves["theta_x0"], axis=-1, initial=0.0), nan=0.0)
    lag = np.nan_to_num(np.nanmax(curves["lag_deg"], axis=-1, initial=0.0), nan=0.0)
    have = np.flatnonzero(roll > 0)
    if have.size == 0:
        return have
    chosen = [int(np.argmax(roll)), int(np.argmax(lag))]
    rest = have[np.round(np.linspace(0, have.size - 1, max(count - 2, 1))).astype(int)]
    for i in rest:
        if len(set(chosen)) >= count:
            break
        chosen.append(int(i))
    return np.asarray(sorted(set(chosen)))


def _limit_check(values, sense, limit):
    value = float(np.nanmax(values)) if sense == "max" else float(np.nanmin(values))
    ratio = value / limit if limit != 0 else np.nan
    if sense == "max":
        holds = value <= limit * (1 + TIME_INTEGRATION_TOLERANCE) if limit > 0 else value <= limit
    else:
        holds = value >= limit * (1 - TIME_INTEGRATION_TOLERANCE)
    return value, ratio, bool(holds)


def _exact_side(sense: str, value: float, limit: float) -> tuple[float, float, bool, bool]:
    """(ratio, margin, holds, tight) of a value against a limit: margin > 0 on the feasible side
    (relative to |limit|); tight when 0 <= margin <= EXACT_TOLERANCE."""
    scale = abs(limit) if limit != 0 else 1.0
    ratio = value / limit if limit != 0 else float("nan")
    margin = ((value - limit) if sense == "min" else (limit - value)) / scale
    if not np.isfinite(margin):
        margin = -np.inf
    holds = bool(margin >= 0.0)
    return float(ratio), float(margin), holds, bool(holds and margin <= EXACT_TOLERANCE)


def exact_threshold_check(params, design, points, constraint, *, disturbance=None, surrogate=True) -> dict:
    """Judge the constraint on ``disturbance_threshold`` at ``design`` with the exact friction model.

    Args:
        params: the rotor (``RotorParams``); design: {name: value} set on it.
        points: operating points [Hz] (1-D).
        constraint: (sense, limit) of the constraint, 'min' (threshold >= limit) or 'max' [rad].
        disturbance: the sizing file's ``disturbance`` settings (lower, upper: the range [rad]).
        surrogate: also evaluate the smoothed-friction surrogate at the points (the optimiser's
            model, ``disturbance.roll_disturbance_threshold``) for comparison.

    Returns a dict: ``points``; per point the exact ``threshold`` [rad] (the range's upper end
    where every disturbance in it decays, NaN where even the lower end grows or a solve failed),
    ``threshold_status`` (``results.THRESHOLD``), the final bracket ``lower`` / ``upper``; the
    worst point's ``value``, the ``limit``, ``sense``, ``ratio`` = value / limit, ``margin`` (>= 0
    on the feasible side, relative), ``holds`` (no tolerance), ``tight`` (holds within
    ``EXACT_TOLERANCE``), ``friction`` (``disturbance.friction_attributes``), ``n_bisect``; with
    ``surrogate`` also ``surrogate_threshold``, ``surrogate_status`` per point, ``surrogate`` (the
    worst point's) and ``surrogate_friction``.
    """
    sense, limit = constraint
    rotor = apply_design(params, {k: jnp.asarray(v) for k, v in design.items()})
    settings = {k: v for k, v in (disturbance or {}).items() if k in ("lower", "upper")}
    options = th.ThresholdOptions(n_bisect=EXACT_BISECT, shape="roll", **settings)
    points = np.asarray(points, dtype=float).reshape(-1)
    found = th.disturbance_threshold(rotor, jnp.asarray(points), options=options)
    status = np.asarray(found.status)
    value = np.where(status == th.THRESHOLD_FOUND, np.asarray(found.threshold),
                     np.where(status == th.THRESHOLD_ALWAYS_DECAYS, np.asarray(found.upper), np.nan))
    finite = np.isfinite(value)
    worst = float(np.min(np.where(finite, value, -np.inf)) if sense == "min" else np.max(np.where(finite, value, np.inf)))
    ratio, margin, holds, tight = _exact_side(sense, worst, limit)
    out = {"points": points, "threshold": value, "threshold_status": status.astype(np.int8),
           "lower": np.asarray(found.lower), "upper": np.asarray(found.upper), "value": worst, "limit": float(limit),
           "sense": sense, "ratio": ratio, "margin": margin, "holds": holds, "tight": tight,
           "friction": friction_attributes(options.integration), "n_bisect": EXACT_BISECT}
    if surrogate:
        r = roll_disturbance_threshold(rotor, jnp.asarray(points), **settings)
        sur = np.asarray(r.threshold)
        out["surrogate_threshold"] = sur
        out["surrogate_status"] = np.asarray(r.status).astype(np.int8)
        ok = np.isfinite(sur)
        out["surrogate"] = (float(np.min(sur[ok]) if sense == "min" else np.max(sur[ok])) if ok.any()
                            else float("nan"))
        out["surrogate_friction"] = friction_attributes(DISTURBANCE_OPTIONS)
    return out


def time_integration_check(params, speeds, design, constraints, *, curves=None, points=None, count=9,
                           hb_options=None, disturbance=None, exact=None) -> dict:
    """Confirm the constraints of a design by time integration (see the module docstring).

    ``exact``: the result of ``exact_threshold_check`` at this design, if already computed (the
    threshold is not bisected again).

    Returns a dict of arrays and a ``constraints`` dict {quantity: {value, limit, ratio, holds}}
    (for the threshold also ``tolerance`` = 0 and ``friction``).
    """
    rotor = apply_design(params, {k: jnp.asarray(v) for k, v in design.items()})
    out: dict = {"constraints": {}}
    wanted_hb = [q for q in constraints if q in HB_QUANTITIES]
    if wanted_hb:
        curves = curves or design_curves(params, speeds, design, hb_options)
        idx = _check_speeds(curves, np.asarray(speeds), count)
        out["Omega"] = np.asarray(speeds)[idx]
        if idx.size:
            # The largest cycle per chosen speed, as the initial state (theta_x(0) = theta_x0).
            cycles = limit_cycles(rotor, jnp.asarray(out["Omega"]), options=HBOptions(**(hb_options or {})))
            last = jnp.clip(cycles.n_branches - 1, 0, None)
            rows = jnp.arange(last.shape[0])
            pick = lambda v: v[rows, last]  # noqa: E731  (the largest branch; v may have trailing dims)
            largest = jax.tree_util.tree_map(pick, cycles.branches)
            y0 = jax.vmap(lambda w, c: th.cycle_state(rotor, w, c) * c.theta_x0)(jnp.asarray(out["Omega"]), largest)
            summary = jax.jit(jax.vmap(lambda w, y: ti.simulate(rotor, w, 0.0, y0=y)))(jnp.asarray(out["Omega"]), y0)
            out["roll_amplitude"] = np.asarray(summary.theta_x_amplitude)
            out["lag_deg"] = np.asarray(jnp.max(summary.lag_amplitude_deg, axis=-1))
            out["status"] = np.asarray(summary.status).astype(np.int8)
            out["hb_roll_amplitude"] = np.asarray(largest.theta_x0)
            out["hb_lag_deg"] = np.rad2deg(np.asarray(largest.xi0) / float(rotor.kappa[0]))
        for name, column in (("peak_roll_amplitude", "roll_amplitude"), ("peak_lag_deg", "lag_deg")):
            if name in constraints:
                sense, limit = constraints[name]
                values = out.get(column, np.zeros(0))
                if values.size == 0:  # no limit cycle anywhere: nothing to integrate, amplitude 0
                    out["constraints"][name] = {"value": 0.0, "limit": limit, "ratio": 0.0, "holds": sense == "max"}
                    continue
                settled = np.isin(out["status"], (ti.STATUS_SETTLED, ti.STATUS_DECAYING))
                value, ratio, holds = _limit_check(np.where(settled, values, np.inf), sense, limit)
                out["constraints"][name] = {"value": value, "limit": limit, "ratio": ratio, "holds": holds}
    if "disturbance_threshold" in constraints:
        sense, limit = constraints["disturbance_threshold"]
        if exact is None:
            exact = exact_threshold_check(params, design, points, (sense, limit), disturbance=disturbance,
                                          surrogate=False)
        out["points"] = exact["points"]
        out["threshold"] = exact["threshold"]
        out["threshold_status"] = exact["threshold_status"]
        # The disturbance the rotor must survive, integrated as it is (exact friction): its
        # outcome at each point.
        summary = jax.vmap(lambda w: ti.simulate(rotor, w, limit, options=th.THRESHOLD_OPTIONS))(jnp.asarray(points))
        out["limit_outcome"] = np.asarray(th.outcome(summary, jnp.full(len(points), limit))).astype(np.int8)
        out["constraints"]["disturbance_threshold"] = {
            "value": exact["value"], "limit": limit, "ratio": exact["ratio"], "holds": exact["holds"],
            "tolerance": 0.0, "friction": exact["friction"]["friction"]}
    return out


# --------------------------------------------------------------------------------------------
# Brute-force grid through the sweep engine


def _level_values(lower, upper, num, log):
    return np.geomspace(lower, upper, num) if log else np.linspace(lower, upper, num)


def _grid_sweep(spec, values: dict[str, np.ndarray]):
    """The sweep of one level of the brute-force grid: the design variables at ``values`` by the
    sizing speeds (or, for the disturbance threshold, its points), with the analyses the
    constraints and the objective read."""
    from ..sweep.spec import sweep_spec

    model = {"preset": spec.preset, **spec.structure}
    if spec.physical:  # the model in SI units: its structure follows from the data
        model = {"physical": dict(spec.physical), "blade_damper": spec.structure["blade_damper"],
                 "geometry": spec.structure["geometry"]}
        model.update({key: spec.structure[key] for key in ("damper_table", "gear_table") if key in spec.structure})
    if spec.overrides:
        model["params"] = dict(spec.overrides)
    grid = dict(values)
    if "disturbance_threshold" in spec.used:
        grid["Omega"] = spec.points
        analyses = {"threshold": dict(spec.disturbance)}
    else:
        grid["Omega"] = spec.speeds
        analyses = {}
        if any(q in HB_QUANTITIES for q in spec.used):
            analyses["hb"] = dict(spec.hb)
        if "peak_growth_rate" in spec.used:
            analyses["linear"] = {}
    return sweep_spec(model, grid, analyses, title="brute-force grid of a sizing problem", run={"chunk_size": 2048})


def grid_quantities(spec, stored, shape) -> dict[str, np.ndarray]:
    """Exact sizing quantities at every design point of a sweep (``sweep.SweepResult``; design
    axes first, Omega last)."""
    out = {}
    kappa = float(spec.base_params.kappa[0])
    if "hb/theta_x0" in stored.fields:
        roll = np.nan_to_num(stored["hb/theta_x0"], nan=0.0)  # (design..., Omega, branch)
        lag = np.nan_to_num(np.rad2deg(stored["hb/xi0"] / kappa), nan=0.0)
        out["peak_roll_amplitude"] = roll.max(axis=(-1, -2))
        out["peak_lag_deg"] = lag.max(axis=(-1, -2))
    if "linear/growth_rate" in stored.fields:
        out["peak_growth_rate"] = stored["linear/growth_rate"].max(axis=-1)
    if "threshold/threshold" in stored.fields:
        thr = stored["threshold/threshold"]
        status = stored["threshold/status"]
        thr = np.where(status == th.THRESHOLD_ALWAYS_DECAYS, stored["threshold/upper"], thr)
        out["disturbance_threshold"] = np.nan_to_num(thr, nan=-np.inf).min(axis=-1)
    return {k: v.reshape(shape) for k, v in out.items()}


def _objective_values(spec, mesh, quantities):
    if spec.objective == "size":
        return sum(spec.weights.get(n, 1.0) * mesh[n] for n in spec.names)
    return quantities[spec.objective]


def _feasible(spec, quantities):
    ok = True
    for name, (sense, limit) in spec.constraints.items():
        q = quantities[name]
        ok = ok & ((q <= limit) if sense == "max" else (q >= limit))
    return np.asarray(ok)


def grid_check(spec, optimum: dict[str, float], optimum_objective: float, *, num: int) -> dict:
    """The brute-force nested grids of the module docstring, each computed by the sweep engine
    in memory (``compute_sweep``).

    Returns: per level the design values, objective and feasibility; the best feasible point,
    its objective, the ratio best / optimum and the finest relative step ``resolution``;
    ``better`` = the number of feasible grid points whose objective is below the optimum's by
    more than the grid's resolution (0 for a proof).
    """
    from ..sweep.compute import compute_sweep

    names = spec.names
    log = {v.name: v.lower > 0 for v in spec.design}
    ranges = {v.name: (v.lower, v.upper) for v in spec.design}
    levels = []
    best = None
    resolution = np.inf
    for level in range(GRID_LEVELS):
        values = {n: _level_values(*ranges[n], num, log[n]) for n in names}
        stored = compute_sweep(_grid_sweep(spec, values))
        shape = tuple(num for _ in names)
        mesh = dict(zip(names, np.meshgrid(*[values[n] for n in names], indexing="ij")))
        quantities = grid_quantities(spec, stored, shape)
        objective = _objective_values(spec, mesh, quantities)
        feasible = _feasible(spec, quantities)
        levels.append({"values": values, "objective": objective, "feasible": feasible, "quantities": quantities})
        if not feasible.any():
            break
        flat = np.where(feasible, objective, np.inf)
        index = np.unravel_index(int(np.argmin(flat)), shape)
        point = {n: float(values[n][i]) for n, i in zip(names, index)}
        if best is None or flat[index] < best[1]:
            best = (point, float(flat[index]))
        steps = []
        for n, i in zip(names, index):
            v = values[n]
            lo, hi = v[max(i - 1, 0)], v[min(i + 1, num - 1)]
            steps.append((v[1] / v[0] - 1) if log[n] else (v[1] - v[0]) / max(abs(v[i]), 1e-300))
            ranges[n] = (float(lo), float(hi))
        resolution = max(steps)
        if resolution <= GRID_RESOLUTION:
            break
    out = {"levels": levels, "resolution": resolution}
    if best is None:
        out.update(best=None, best_objective=np.nan, ratio=np.nan, better=0)
        return out
    better = 0
    for lv in levels:
        f = np.where(lv["feasible"], lv["objective"], np.inf)
        better += int(np.sum(f < optimum_objective * (1 - resolution)))
    out.update(best=best[0], best_objective=best[1], ratio=best[1] / optimum_objective, better=better)
    return out
