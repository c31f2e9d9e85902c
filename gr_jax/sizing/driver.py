"""``gr-jax size``: run a sizing file, prove the optimum, write the HDF5 record and the plots.

Steps of ``run_sizing``: refuse an existing output (unless overwriting) before any work; solve
the problem (``optimizer.size_dampers``, one progress line per iteration, the sharpness of the
smooth maxima tightened stage by stage); compute the amplitude and growth-rate curves against
rotor speed at the initial and optimal designs; confirm the optimum by time integration and, if
asked, by a brute-force grid through the sweep engine (``checks``); write the file at once
(``storage.sizing_file``, layout documented there and in the README).
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from typing import TextIO

import numpy as np

from ..results import INTEGRATION, OUTCOME, THRESHOLD
from ..storage.sizing_file import Dataset, check_output, write_sizing_file
from . import checks
from .config import SizingSpec
from .objectives import QUANTITIES
from .optimizer import SizingResult, progress_line, size_dampers, sizing_problem, smoothing_gaps

_UNITS = {"peak_roll_amplitude": "rad", "peak_lag_deg": "deg", "peak_growth_rate": "Hz",
          "disturbance_threshold": "rad", "size": "1"}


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
    gaps = smoothing_gaps(problem, result.quantities)
    say(f"{'converged' if result.converged else 'NOT converged'} after {result.iterations} iterations: "
        + ", ".join(f"{n} = {v:.6g}" for n, v in result.design.items())
        + f" (first-order residual {result.residual:.2e}, tol {spec.optimizer['tol']:g})")

    curves = {"initial": checks.design_curves(params, spec.speeds, spec.init, spec.hb),
              "optimum": checks.design_curves(params, spec.speeds, result.design, spec.hb)}
    check: dict = {}
    if spec.check["time_integration"] and spec.constraints:
        say("checking the optimum by time integration ...")
        check["time_integration"] = checks.time_integration_check(
            params, spec.speeds, result.design, spec.constraints, curves=curves["optimum"], points=spec.points,
            count=spec.check["speeds"], hb_options=spec.hb, disturbance=spec.disturbance)
        for name, c in check["time_integration"]["constraints"].items():
            say(f"  time integration: {name} {c['value']:.6g} (limit {c['limit']:g}, ratio {c['ratio']:.4f}): "
                f"{'holds' if c['holds'] else 'VIOLATED'} within {checks.TIME_INTEGRATION_TOLERANCE:.0%}")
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


def _codes(codes) -> str:
    """'0 settled, 1 growing, ...' from a ``results.ResultCodes``."""
    return codes.describe()


def _design_datasets(spec: SizingSpec, values: dict[str, float]) -> dict:
    return {v.name: Dataset(float(values[v.name]), units=v.units, lower=v.lower, upper=v.upper,
                            description=f"design variable {v.name}") for v in spec.design}


def _quantity_datasets(quantities: dict) -> dict:
    out = {}
    for name, value in quantities.items():
        base = name.removesuffix("_exact")
        if base not in QUANTITIES:
            continue
        what = _quantity_description(base) if name == base else f"exact extreme over the grid of {base} (no smoothing)"
        out[name] = Dataset(float(value), units=_quantity_units(name), description=what)
    return out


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
            history[name] = Dataset(values, units=_quantity_units(name), description=f"{name} at each iteration")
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
            "threshold": ("rad", "roll disturbance threshold by bisection on the outcome of time integration"),
            "threshold_status": ("1", f"threshold status ({_codes(THRESHOLD)}; always_decays: "
                                      "the threshold is above the range)"),
            "limit_outcome": ("1", f"outcome of the limit disturbance itself ({_codes(OUTCOME)})"),
        }
        for key, (units, what) in descriptions.items():
            if key in c:
                group[key] = Dataset(c[key], units=units, description=what)
        check_group["time_integration"] = group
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
