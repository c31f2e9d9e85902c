"""``gr-jax size``: run a sizing file, prove the optimum, write the HDF5 record and the plots.

Steps of ``run_sizing``: refuse an existing output (unless overwriting) before any work; solve
the problem (``optimizer.size_dampers``, one progress line per iteration, the sharpness of the
smooth maxima tightened stage by stage); judge a disturbance-threshold constraint with the exact
friction model and correct the optimum on it (below); compute the amplitude and growth-rate
curves against rotor speed at the initial and optimal designs; confirm the optimum by time
integration and, if asked, by a brute-force grid through the sweep engine (``checks``); write
the file at once (``storage.sizing_file``, layout documented there and in the README).

The disturbance threshold: surrogate gradient, exact check. The optimiser's threshold
(``sizing.disturbance``) integrates a smoothed friction sign with a constant step so that it has
a gradient; it is a surrogate of the rotor with exact stick-slip friction, whose threshold it
puts 9 % low at m_db = 0.01, 1.3 % low at 0.025 and 0.26 % high at 0.05 (1.78 Hz;
``sizing.disturbance``). At the optimum the threshold is therefore computed again with the exact
model (``checks.exact_threshold_check``: bisection on adaptive time integration with stick and
slip). When the exact threshold a_e is not within ``checks.EXACT_TOLERANCE`` (0.2 %) of the limit
L on the feasible side -- violated, or conservative while the surrogate constraint binds -- the
optimum is corrected on the exact model: the surrogate constraint is given the limit
L' = a_s + (L (1 +/- EXACT_TOLERANCE / 2) - a_e) (a_s: the surrogate's smooth minimum at the
current optimum; an additive correction of the surrogate that matches the exact model there),
the problem is solved again from the current optimum at the last sharpness, and the exact
threshold is computed at the new optimum; at most ``MAX_EXACT_CORRECTIONS`` times. Each
correction is recorded (``check/exact_threshold``); if the exact constraint still does not hold,
the file and the progress lines say VIOLATED with the margin. Measured on
``sweeps/size_mdb_disturbance.yaml`` (a >= 0.3 rad at 1.78 Hz): the surrogate optimum m_db =
0.0239695 (16 iterations) has the exact threshold 0.30488, +1.63 %: feasible but 1 % too large a
damper; one correction (17 more iterations) gives m_db = 0.0237322 with the exact threshold
0.30044 (+0.15 %, inside the band) and the surrogate there 0.29541.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from typing import TextIO

import equinox as eqx
import numpy as np

from ..analyses.thresholds import THRESHOLD_OPTIONS
from ..results import INTEGRATION, OUTCOME, THRESHOLD
from ..storage.sizing_file import Dataset, check_output, write_sizing_file
from . import checks
from .config import SizingSpec
from .disturbance import DISTURBANCE_OPTIONS, friction_attributes
from .objectives import QUANTITIES
from .optimizer import (Sharpness, SizingResult, _concatenate, progress_line, size_dampers, sizing_problem,
                        smoothing_gaps)

_UNITS = {"peak_roll_amplitude": "rad", "peak_lag_deg": "deg", "peak_growth_rate": "Hz",
          "disturbance_threshold": "rad", "size": "1"}
#: Most corrections of the optimum on the exact friction model (module docstring); one is
#: expected to suffice where the surrogate's offset from the exact model is locally constant.
MAX_EXACT_CORRECTIONS = 3


@dataclass
class SizingReport:
    path: str
    result: SizingResult
    check: dict
    seconds: float


def _quantity_units(name: str) -> str:
    return _UNITS.get(name.removesuffix("_exact"), "1")


def _quantity_description(name: str) -> str:
    """``QUANTITIES[name]`` without its leading unit ("rad (what)" -> "what")."""
    text = QUANTITIES[name]
    units = _UNITS.get(name)
    if units and text.startswith(units + " ("):
        return text[len(units) + 2:].removesuffix(")")
    return text


def run_sizing(spec: SizingSpec, *, output: str | None = None, overwrite: bool = False,
               progress: TextIO | None = sys.stderr) -> SizingReport:
    """Solve, check and record the sizing problem ``spec`` (see the module docstring)."""
    import os

    from .. import __version__

    path = output or spec.output
    check_output(path, overwrite)  # before any work
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    t0 = time.perf_counter()
    say = (lambda line: (progress.write(line + "\n"), progress.flush())) if progress is not None else (lambda line: None)
    params = spec.base_params
    problem = sizing_problem(spec.bounds, objective=spec.objective,
                             constraints={n: {s: v} for n, (s, v) in spec.constraints.items()},
                             weights=spec.weights, hb_options=spec.hb, threshold_options=spec.disturbance)
    relation = {"max": "<=", "min": ">="}
    limits = ", ".join(f"{n} {relation[sense]} {v:g}" for n, (sense, v) in spec.constraints.items())
    say(f"{path}: minimise {spec.objective} over {', '.join(spec.names)}"
        + (f" subject to {limits}" if limits else "")
        + f"; {len(spec.speeds)} speeds {spec.speeds[0]:g}-{spec.speeds[-1]:g} Hz"
        + ("" if spec.points is None else f", operating points {', '.join(f'{w:g}' for w in spec.points)} Hz"))
    shown = problem.used
    result = size_dampers(
        params, spec.speeds, problem, spec.init, spec.bounds, points=spec.points, sharpness=spec.sharpness,
        callback=lambda i, r: say(progress_line(i, r, spec.names, shown)), **spec.optimizer)
    say(f"{'converged' if result.converged else 'NOT converged'} after {result.iterations} iterations: "
        + ", ".join(f"{n} = {v:.6g}" for n, v in result.design.items())
        + f" (first-order residual {result.residual:.2e}, tol {spec.optimizer['tol']:g})")
    exact = None
    if "disturbance_threshold" in spec.constraints:
        result, exact = judge_on_exact_model(spec, problem, result, say=say)
    gaps = smoothing_gaps(problem, result.quantities)

    curves = {"initial": checks.design_curves(params, spec.speeds, spec.init, spec.hb),
              "optimum": checks.design_curves(params, spec.speeds, result.design, spec.hb)}
    check: dict = {}
    if spec.check["time_integration"] and spec.constraints:
        say("checking the optimum by time integration ...")
        check["time_integration"] = checks.time_integration_check(
            params, spec.speeds, result.design, spec.constraints, curves=curves["optimum"], points=spec.points,
            count=spec.check["speeds"], hb_options=spec.hb, disturbance=spec.disturbance, exact=exact)
        for name, c in check["time_integration"]["constraints"].items():
            within = ("exact friction, no tolerance" if name == "disturbance_threshold"
                      else f"within {checks.TIME_INTEGRATION_TOLERANCE:.0%}")
            say(f"  time integration: {name} {c['value']:.6g} (limit {c['limit']:g}, ratio {c['ratio']:.4f}): "
                f"{'holds' if c['holds'] else 'VIOLATED'} ({within})")
    if exact is not None:
        check["exact_threshold"] = exact
    if spec.check["grid"]:
        say(f"brute-force grid, {spec.check['grid']} points per design variable, nested ...")
        grid = checks.grid_check(spec, result.design, float(result.quantities[spec.objective]), num=spec.check["grid"])
        check["grid"] = grid
        if grid["best"] is None:
            say("  no feasible grid point")
        else:
            say(f"  best feasible grid point {grid['best']} objective {grid['best_objective']:.6g}: "
                f"{grid['ratio']:.5f} x the optimum; resolution {grid['resolution']:.2%}; "
                f"{grid['better']} grid points better beyond it")

    tree = _record(spec, problem, result, gaps, curves, check)
    write_sizing_file(path, tree, config=spec.text, config_hash=spec.content_hash(), version=__version__,
                      title=spec.title, overwrite=overwrite)
    return SizingReport(path=path, result=result, check=check, seconds=time.perf_counter() - t0)


def _exact_line(exact: dict) -> str:
    sense = {"min": ">=", "max": "<="}[exact["sense"]]
    f = exact["friction"]
    return (f"exact friction (stick-slip, stick band {f['stick_band']:g} rad/s): disturbance_threshold "
            f"{exact['value']:.6g} (surrogate {exact.get('surrogate', float('nan')):.6g}, smoothed sign "
            f"{exact.get('surrogate_friction', {}).get('sign_smoothing', float('nan')):g} rad/s), required {sense} "
            f"{exact['limit']:g}: "
            f"{'holds' if exact['holds'] else 'VIOLATED'}, margin {exact['margin']:+.3%}")


def correction_target(sense: str, limit: float) -> float:
    """The exact threshold a correction aims at: half the tolerance band inside the limit,
    L (1 + EXACT_TOLERANCE / 2) for 'min' (L (1 - EXACT_TOLERANCE / 2) for 'max'; |L| for L < 0)."""
    side = 1.0 if sense == "min" else -1.0
    return limit + side * abs(limit) * checks.EXACT_TOLERANCE / 2


def exact_correction_limit(exact: dict, surrogate: float, active: bool) -> float | None:
    """The limit of the surrogate constraint that corrects an optimum on the exact model, or
    None when no correction is due (module docstring).

    exact: ``checks.exact_threshold_check`` at the optimum; surrogate: the surrogate constraint's
    value there [rad] (the smooth minimum over the operating points); active: whether the
    surrogate constraint binds there (its multiplier is > 0). None when the exact threshold is
    within the tolerance band (``exact['tight']``), not finite, or on the feasible side while the
    constraint does not bind (the design is set by something else: moving the limit changes
    nothing). Otherwise a_s + (target - a_e): the additive correction that makes the surrogate
    agree with the exact model at the optimum, so that the re-solved optimum puts the exact
    threshold at ``correction_target`` to first order.
    """
    if exact["tight"] or not np.isfinite(exact["value"]) or (exact["holds"] and not active):
        return None
    return float(surrogate + (correction_target(exact["sense"], exact["limit"]) - exact["value"]))


def judge_on_exact_model(spec: SizingSpec, problem, result: SizingResult, *, say=lambda line: None):
    """The disturbance-threshold constraint of ``spec`` at ``result``'s optimum with the exact
    friction model, and the corrections of the optimum on it (module docstring).

    ``problem`` is the ``SizingProblem`` the optimum was found for. Returns (result, exact): the
    corrected result (its history continued by the corrections' iterations, in further stages)
    and the ``checks.exact_threshold_check`` dict at its design, with ``corrections`` (one dict
    per correction: surrogate_limit, design, surrogate, exact, margin, iterations) and
    ``surrogate_limit`` (the limit the surrogate constraint had at the end).
    """
    sense, limit = spec.constraints["disturbance_threshold"]
    j = problem.constraint_names.index("disturbance_threshold")
    check = lambda design: checks.exact_threshold_check(  # noqa: E731
        spec.base_params, design, spec.points, (sense, limit), disturbance=spec.disturbance)
    say("judging the disturbance threshold at the optimum with the exact friction model ...")
    exact = check(result.design)
    say("  " + _exact_line(exact))
    surrogate_limit = limit
    corrections = []
    for _ in range(MAX_EXACT_CORRECTIONS):
        active = float(np.asarray(result.multipliers).reshape(-1)[j]) > 0.0
        corrected = exact_correction_limit(exact, float(result.quantities["disturbance_threshold"]), active)
        if corrected is None:
            break
        surrogate_limit = corrected
        say(f"  correcting the optimum on the exact model: surrogate limit {surrogate_limit:.6g} "
            f"(exact {exact['value']:.6g} against the target {correction_target(sense, limit):.6g})")
        shifted = eqx.tree_at(lambda q: q.constraint_limits, problem,
                              problem.constraint_limits.at[j].set(surrogate_limit))
        last = result.history
        sharpness = Sharpness(p=float(last.p[-1]), beta=float(last.beta[-1]), growth=spec.sharpness.growth,
                              max_stages=1, gap_tol=spec.sharpness.gap_tol, gap_tol_hz=spec.sharpness.gap_tol_hz)
        done = result.iterations
        # Warm: the last multipliers and penalty (the scaled constraint's scale |limit| moves by the
        # correction's few per cent only).
        settings = {**spec.optimizer, "penalty": float(last.penalty[-1])}
        new = size_dampers(spec.base_params, spec.speeds, shifted, result.design, spec.bounds, points=spec.points,
                           sharpness=sharpness, multipliers=result.multipliers,
                           callback=lambda i, r: say(progress_line(done + i, r, spec.names, problem.used)),
                           **settings)
        moved = any(abs(new.design[n] - result.design[n]) > 1e-12 * max(abs(result.design[n]), 1e-300)
                    for n in spec.names)
        result = _continue(result, new, problem.objective)
        exact = check(result.design)
        say("  " + _exact_line(exact))
        corrections.append({"surrogate_limit": surrogate_limit, "design": dict(result.design),
                            "surrogate": exact["surrogate"], "exact": exact["value"], "margin": exact["margin"],
                            "iterations": int(new.iterations), "converged": bool(new.converged)})
        if not moved:
            break
    if not exact["holds"]:
        say(f"  the optimum VIOLATES the exact-model constraint by {-exact['margin']:.3%}"
            + (f" after {len(corrections)} correction(s)" if corrections else ""))
    exact["corrections"] = corrections
    exact["surrogate_limit"] = surrogate_limit
    return result, exact


def _continue(result: SizingResult, new: SizingResult, objective: str) -> SizingResult:
    """``new`` (a solve started at ``result``'s optimum) with ``result``'s history in front: its
    stages numbered on, its scaled objective brought to the scale of ``result``'s (both are
    divided by the objective at their first design)."""
    first_old = float(result.history.quantities[objective][0])
    first_new = float(new.history.quantities[objective][0])
    factor = abs(first_new / first_old) if first_old != 0 and first_new != 0 else 1.0
    h = new.history
    h = h._replace(stage=h.stage + int(result.history.stage[-1]) + 1, objective=h.objective * factor)
    return new._replace(history=_concatenate([result.history, h]), iterations=result.iterations + new.iterations,
                        objective=float(new.objective) * factor)


def _codes(codes) -> str:
    """'0 settled, 1 growing, ...' from a ``results.ResultCodes``."""
    return codes.describe()


def _design_datasets(spec: SizingSpec, values: dict[str, float]) -> dict:
    return {v.name: Dataset(float(values[v.name]), units=v.units, lower=v.lower, upper=v.upper,
                            description=f"design variable {v.name}") for v in spec.design}


def _friction(name: str) -> dict:
    """The friction model's attributes of a sizing quantity: the disturbance threshold of the
    optimiser is the smoothed-friction surrogate (``disturbance.DISTURBANCE_OPTIONS``)."""
    return friction_attributes(DISTURBANCE_OPTIONS) if name.startswith("disturbance_threshold") else {}


def _quantity_datasets(quantities: dict) -> dict:
    out = {}
    for name, value in quantities.items():
        base = name.removesuffix("_exact")
        if base not in QUANTITIES:
            continue
        if name == base:
            what = _quantity_description(base)
        elif base == "disturbance_threshold":
            what = ("smallest surrogate threshold over the operating points (no smooth minimum; smoothed friction: "
                    "the exact friction model is in check/exact_threshold)")
        else:
            what = f"exact extreme over the grid of {base} (no smoothing)"
        out[name] = Dataset(float(value), units=_quantity_units(name), description=what, **_friction(name))
    return out


def _exact_group(e: dict) -> dict:
    """check/exact_threshold: the disturbance-threshold constraint judged with exact friction."""
    exact_friction, surrogate_friction = e["friction"], e.get("surrogate_friction", {})
    group = {
        "@attrs": {**exact_friction, "sense": e["sense"], "limit": e["limit"], "value": e["value"],
                   "surrogate": e.get("surrogate", float("nan")), "ratio": e["ratio"], "margin": e["margin"],
                   "holds": bool(e["holds"]), "tight": bool(e["tight"]), "tolerance": checks.EXACT_TOLERANCE,
                   "n_bisect": int(e["n_bisect"]), "surrogate_limit": float(e.get("surrogate_limit", e["limit"])),
                   "corrections": e.get("corrections", []), "surrogate_friction": surrogate_friction,
                   "procedure": "bisection on the outcome of adaptive time integration with stick-slip friction "
                             "(analyses.thresholds.disturbance_threshold); the surrogate is the optimiser's "
                             "smoothed-friction threshold"},
        "points": Dataset(e["points"], units="Hz", description="operating points"),
        "threshold": Dataset(e["threshold"], units="rad", description="roll disturbance threshold with exact "
                             "(stick-slip) friction; the range's upper end where every disturbance in it decays",
                             **exact_friction),
        "threshold_status": Dataset(e["threshold_status"], units="1",
                                    description=f"threshold status ({_codes(THRESHOLD)})", **exact_friction),
        "bracket_lower": Dataset(e["lower"], units="rad", description="final bisection bracket, lower end",
                                 **exact_friction),
        "bracket_upper": Dataset(e["upper"], units="rad", description="final bisection bracket, upper end",
                                 **exact_friction),
    }
    if "surrogate_threshold" in e:
        group["surrogate_threshold"] = Dataset(e["surrogate_threshold"], units="rad", description="the optimiser's "
                                               "surrogate threshold at the same design (smoothed friction)",
                                               **surrogate_friction)
        group["surrogate_status"] = Dataset(e["surrogate_status"], units="1", description=f"surrogate status "
                                            f"({_codes(THRESHOLD)})", **surrogate_friction)
    return group


def _record(spec, problem, result: SizingResult, gaps, curves, check) -> dict:
    h = result.history
    n_iter = len(h.residual)
    history = {
        "iteration": Dataset(np.arange(n_iter), units="1", description="optimiser iteration"),
        "objective": Dataset(h.objective, units="1", description="objective divided by its initial magnitude"),
        "residual": Dataset(h.residual, units="1", description="first-order (KKT) residual in the scaled variables"),
        "penalty": Dataset(h.penalty, units="1", description="augmented-Lagrangian penalty mu"),
        "stage": Dataset(h.stage, units="1", description="sharpness stage"),
        "p": Dataset(h.p, units="1", description="p of the p-norm smooth maximum"),
        "beta": Dataset(h.beta, units="1/Hz", description="sharpness of the log-sum-exp smooth maximum"),
        "multiplier_update": Dataset(h.multiplier_update.astype(bool), units="1",
                                     description="1 where the multipliers were updated after the iteration"),
    }
    if problem.constraint_names:
        history["constraints"] = Dataset(h.constraints, units="1", columns=list(problem.constraint_names),
                                         description="scaled constraints g (<= 0: feasible)")
        history["multipliers"] = Dataset(h.multipliers, units="1", columns=list(problem.constraint_names),
                                         description="Lagrange multipliers of the scaled constraints")
    for j, v in enumerate(spec.design):
        history[v.name] = Dataset(h.design[:, j], units=v.units, description=f"design variable {v.name}")
    for name, values in h.quantities.items():
        if name.removesuffix("_exact") in QUANTITIES:
            history[name] = Dataset(values, units=_quantity_units(name), description=f"{name} at each iteration",
                                    **_friction(name))
    first = {k: v[0] for k, v in h.quantities.items()}
    curve_group: dict = {"Omega": Dataset(spec.speeds, units="Hz", description="rotor speed")}
    for which, c in curves.items():
        group = {}
        for name, values in c.items():
            units, what = {"theta_x0": ("rad", "roll amplitude of each limit cycle (harmonic balance; NaN: none)"),
                           "lag_deg": ("deg", "physical lag amplitude xi0 / kappa of each limit cycle"),
                           "lam": ("Hz", "whirl frequency of each limit cycle"),
                           "n_branches": ("1", "limit cycles found"),
                           "growth_rate": ("Hz", "multiblade growth rate of the rest state")}[name]
            group[name] = Dataset(values, units=units, description=what)
        curve_group[which] = group
    sizing = {
        "@attrs": {
            "objective": spec.objective, "constraints": {n: [s, v] for n, (s, v) in spec.constraints.items()},
            "design_variables": list(spec.names), "weights": spec.weights, "converged": bool(result.converged),
            "iterations": int(result.iterations), "residual": float(result.residual), "tol": spec.optimizer["tol"],
            "smoothing_gaps": gaps, "sharpness": spec.sharpness._asdict(),
            "threshold_method": ("the disturbance threshold's value and gradient from a smoothed-friction surrogate; "
                                 "the constraint judged with exact stick-slip friction (check/exact_threshold)")
                                if "disturbance_threshold" in problem.used else "none",
            "method": "augmented Lagrangian (PHR), optax L-BFGS with box projection; gradients by implicit "
                      "differentiation through the Newton solutions (and diffrax for time integration)",
        },
        "optimum": {**_design_datasets(spec, result.design), **_quantity_datasets(result.quantities)},
        "initial": {**_design_datasets(spec, spec.init), **_quantity_datasets(first)},
        "history": history,
        "curves": curve_group,
    }
    if spec.points is not None:
        sizing["operating_points"] = Dataset(spec.points, units="Hz", description="operating points of the threshold")
    check_group: dict = {}
    if "time_integration" in check:
        c = check["time_integration"]
        group = {"@attrs": {"tolerance": checks.TIME_INTEGRATION_TOLERANCE,
                            "holds": bool(all(v["holds"] for v in c["constraints"].values())),
                            "constraints": c["constraints"]}}
        descriptions = {
            "Omega": ("Hz", "rotor speeds integrated (from the largest harmonic-balance cycle)"),
            "roll_amplitude": ("rad", "settled roll amplitude by time integration"),
            "lag_deg": ("deg", "settled physical lag amplitude by time integration (largest blade)"),
            "status": ("1", f"time-integration status ({_codes(INTEGRATION)})"),
            "hb_roll_amplitude": ("rad", "harmonic-balance roll amplitude at the same speeds"),
            "hb_lag_deg": ("deg", "harmonic-balance lag amplitude at the same speeds"),
            "points": ("Hz", "operating points"),
            "threshold": ("rad", "roll disturbance threshold by bisection on the outcome of time integration "
                                 "(exact friction)"),
            "threshold_status": ("1", f"threshold status ({_codes(THRESHOLD)}; always_decays: "
                                      "the threshold is above the range)"),
            "limit_outcome": ("1", f"outcome of the limit disturbance itself ({_codes(OUTCOME)})"),
        }
        exact_friction = friction_attributes(THRESHOLD_OPTIONS)
        for key, (units, what) in descriptions.items():
            if key in c:
                extra = exact_friction if key in ("threshold", "threshold_status", "limit_outcome") else {}
                group[key] = Dataset(c[key], units=units, description=what, **extra)
        check_group["time_integration"] = group
    if "exact_threshold" in check:
        check_group["exact_threshold"] = _exact_group(check["exact_threshold"])
    if "grid" in check:
        g = check["grid"]
        group = {"@attrs": {"resolution": float(g["resolution"]), "ratio": float(g["ratio"]),
                            "better": int(g["better"]), "best": g["best"] or {},
                            "best_objective": float(g["best_objective"]),
                            "method": "nested grids by the sweep engine, exact maxima over speeds"}}
        for i, level in enumerate(g["levels"]):
            lv = {name: Dataset(vals, units=spec.design[spec.names.index(name)].units, description="grid values")
                  for name, vals in level["values"].items()}
            lv["objective"] = Dataset(level["objective"], units="1", description=f"{spec.objective} at each grid point")
            lv["feasible"] = Dataset(level["feasible"], units="1", description="1 where every constraint holds (exact)")
            for name, values in level["quantities"].items():
                lv[name] = Dataset(values, units=_quantity_units(name), description=f"exact {name} at each grid point")
            group[f"level{i}"] = lv
        check_group["grid"] = group
    if check_group:
        sizing["check"] = check_group
    return {"sizing": sizing}
