"""What a Monte Carlo sweep writes besides its per-sample results: the draws, and the summaries
over the samples at each point of the other grid axes.

A sweep with a ``samples`` section has the sample index as its last grid axis, so every result
dataset holds one value per (grid point, sample). After the chunks, ``sample_groups`` writes

- /samples/<target>: the drawn value of each sampled parameter, (sample,) or (sample, blade)
  for independent draws per blade (attributes: the distribution, its truncation);
- /summary/linear: p_unstable, the fraction of samples whose rest state is linearly unstable,
  with p_unstable_lower / p_unstable_upper, its exact (Clopper-Pearson) binomial interval at the
  section's confidence, and n_valid, the samples it counts (a point whose analysis failed is not
  counted);
- /summary/hb: p_limit_cycle (a limit cycle exists), and with top-level ``limits`` p_exceeds
  (some cycle exceeds some limit) and p_exceeds_<limit> per limit, each with its interval;
  theta_x0_quantiles, lag_deg_quantiles (and theta_z0_quantiles): quantiles over the samples of
  the largest cycle's amplitude, counting a sample without a cycle as 0 where its rest state
  is stable and as +inf where it is unstable (nothing bounds the motion there);
- /summary/ode: p_unbounded and p_limit_cycle (what the time integration settled to), and
  quantiles of theta_x_amp and of the largest blade's xi_amp_deg (+inf for a run that grew
  without bound or was still growing at t_end);

each over the grid's other axes (Omega, ...), the quantiles with a trailing ``quantile``
dimension whose coordinate holds the levels. Points where harmonic balance does not apply
(blades drawn per blade) are not counted in the hb summaries (n_valid says how many are).
"""

from __future__ import annotations

import json
from typing import Callable

import numpy as np

from ..results import INTEGRATION
from .groups import Group
from .spec import SAMPLE_AXIS, SweepSpec

#: Quantile levels of the amplitude summaries.
QUANTILE_LEVELS = (0.05, 0.25, 0.5, 0.75, 0.95)


def draws_group(spec: SweepSpec) -> Group:
    """/samples: the drawn values of every target, with their distribution as attributes."""
    from .samples import describe

    drawn = spec.drawn_samples()
    described = describe(spec.samples)
    datasets, attrs, dims = {}, {}, {}
    for d in spec.samples.distributions:
        values = np.asarray(drawn[d.target], dtype=float)
        name = d.target
        datasets[name] = values
        attrs[name] = {"units": _units(d.parameter), "description": f"drawn {d.target} of each sample"
                       + (" (independent draws per blade)" if d.per_blade else ""),
                       "distribution": json.dumps(described["distributions"][d.target])}
        dims[name] = (SAMPLE_AXIS, "blade") if values.ndim == 2 else (SAMPLE_AXIS,)
    group_attrs = {"n": int(spec.samples.n), "seed": int(spec.samples.seed),
                   "confidence": float(spec.samples.confidence), "streams": described["streams"]}
    return Group("samples", datasets, attrs, dims, group_attrs)


def _units(parameter: str) -> str:
    from ..units import units_of

    return units_of(parameter)


def sample_groups(spec: SweepSpec, read: Callable[[str], np.ndarray | None]) -> list[Group]:
    """The /samples draws and the /summary groups of a Monte Carlo sweep from its grid results
    (``read(path)``: the dataset's values, grid shape with the sample axis last, or None)."""
    if spec.samples is None:
        return []
    from .samples import binomial_interval, sample_quantiles

    confidence = float(spec.samples.confidence)
    other = spec.axis_names[:-1]
    levels = np.asarray(QUANTILE_LEVELS)
    groups = [draws_group(spec)]

    def probability(name: str, event: np.ndarray, valid: np.ndarray, what: str, out: dict, attrs: dict) -> None:
        k = np.sum(event & valid, axis=-1)
        n = np.sum(valid, axis=-1)
        with np.errstate(invalid="ignore", divide="ignore"):
            p = np.where(n > 0, k / np.maximum(n, 1), np.nan)
        lower, upper = binomial_interval(k, n, confidence)
        out[name], out[f"{name}_lower"], out[f"{name}_upper"] = p, np.asarray(lower), np.asarray(upper)
        attrs[name] = {"units": "1", "description": f"fraction of the samples where {what}"}
        for side in ("lower", "upper"):
            attrs[f"{name}_{side}"] = {"units": "1", "description": f"{side} end of the exact (Clopper-Pearson) "
                                       f"{100 * confidence:g} % binomial interval of {name}"}

    def quantiles(name: str, values: np.ndarray, units: str, what: str, out: dict, attrs: dict, dims: dict) -> None:
        out[name] = sample_quantiles(values, levels, axis=-1)
        attrs[name] = {"units": units, "description": f"quantiles over the samples of {what} (levels: the "
                       "coordinate quantile)"}
        dims[name] = other + ("quantile",)

    def finish(path: str, out: dict, attrs: dict, dims: dict, n_valid: np.ndarray, group_attrs: dict) -> Group:
        out["n_valid"] = n_valid.astype(np.int64)
        attrs["n_valid"] = {"units": "1", "description": "samples counted at the point (their analysis ran and "
                            "applies)"}
        if any(d[-1] == "quantile" for d in dims.values()):
            out["quantile"] = levels
            attrs["quantile"] = {"units": "1", "description": "quantile levels"}
            dims["quantile"] = ("quantile",)
        for name in out:
            dims.setdefault(name, other)
        return Group(path, out, attrs, dims, group_attrs)

    stable = read("linear/stable")
    unstable = None
    if stable is not None:
        stable = np.asarray(stable)
        valid = stable != 255
        growth = read("linear/growth_rate")
        if growth is not None:
            valid &= np.isfinite(np.asarray(growth))
        unstable = (stable == 0) & valid
        out, attrs, dims = {}, {}, {}
        probability("p_unstable", unstable, valid, "the rest state is linearly unstable (growth rate >= 0)",
                    out, attrs)
        groups.append(finish("summary/linear", out, attrs, dims, np.sum(valid, axis=-1),
                             {"method": spec.linear_method, "confidence": confidence}))
    n_branches = read("hb/n_branches")
    if n_branches is not None:
        n_branches = np.asarray(n_branches)
        valid = n_branches >= 0
        status = read("hb/status")
        if status is not None:
            valid &= np.asarray(status) == 0
        out, attrs, dims = {}, {}, {}
        has_cycle = (n_branches > 0) & valid
        probability("p_limit_cycle", has_cycle, valid, "harmonic balance finds a limit cycle", out, attrs)
        kappa = _blade0_kappa(spec)
        amplitudes = {"theta_x0": ("rad", read("hb/theta_x0")), "lag_deg": ("deg", None)}
        xi0 = read("hb/xi0")
        if xi0 is not None:
            amplitudes["lag_deg"] = ("deg", np.degrees(np.asarray(xi0) / kappa[..., None]))
        if spec.structure["fuselage"] == "roll_pitch":
            amplitudes["theta_z0"] = ("rad", read("hb/theta_z0"))
        largest = {}
        for name, (units, values) in amplitudes.items():
            if values is None:
                continue
            values = np.asarray(values, dtype=float)
            big = np.where(np.isfinite(values), values, -np.inf).max(axis=-1)
            rest = np.where(unstable, np.inf, 0.0) if unstable is not None else 0.0
            big = np.where(has_cycle, big, rest)
            largest[name] = big
            quantiles(f"{name}_quantiles", np.where(valid, big, np.nan), units,
                      f"the largest limit cycle's {name} (0 without a cycle at a stable rest state, inf at an "
                      "unstable one)", out, attrs, dims)
        if spec.limits:
            exceeds_any = np.zeros_like(valid)
            for limit, bound in spec.limits.items():
                name = {"lag_deg": "lag_deg", "roll": "theta_x0", "pitch": "theta_z0"}[limit]
                if name not in largest:
                    continue
                exceeds = has_cycle & (largest[name] > bound)
                exceeds_any = exceeds_any | exceeds
                probability(f"p_exceeds_{limit}", exceeds, valid, f"a limit cycle exceeds limits.{limit} = {bound:g}",
                            out, attrs)
            probability("p_exceeds", exceeds_any, valid, "a limit cycle exceeds one of the limits", out, attrs)
        groups.append(finish("summary/hb", out, attrs, dims, np.sum(valid, axis=-1), {"confidence": confidence}))
    ode_status = read("ode/status")
    if ode_status is not None:
        ode_status = np.asarray(ode_status)
        failed = (ode_status == INTEGRATION.solver_failure) | (ode_status == INTEGRATION.nan) | (ode_status < 0)
        valid = ~failed
        regime = read("map/regime")
        out, attrs, dims = {}, {}, {}
        unbounded = (ode_status == INTEGRATION.unbounded) | (ode_status == INTEGRATION.growing)
        probability("p_unbounded", unbounded & valid, valid, "the time integration grows without bound (or is "
                    "still growing at t_end)", out, attrs)
        if regime is not None:
            from .regimes import LIMIT_CYCLE

            probability("p_limit_cycle", (np.asarray(regime) == LIMIT_CYCLE) & valid, valid,
                        "the time integration settles on a limit cycle", out, attrs)
        # A run that grows without bound counts as +inf (as harmonic balance's unbounded samples).
        bounded = lambda v: np.where(valid, np.where(unbounded, np.inf, v), np.nan)  # noqa: E731
        theta = read("ode/theta_x_amp")
        if theta is not None:
            quantiles("theta_x_amp_quantiles", bounded(np.asarray(theta, dtype=float)), "rad",
                      "the roll amplitude of the final window (inf: unbounded)", out, attrs, dims)
        lag = read("ode/xi_amp_deg")
        if lag is not None:
            largest_lag = np.max(np.asarray(lag, dtype=float), axis=-1)
            quantiles("xi_amp_deg_quantiles", bounded(largest_lag), "deg",
                      "the largest blade's lag amplitude of the final window (inf: unbounded)", out, attrs, dims)
        groups.append(finish("summary/ode", out, attrs, dims, np.sum(valid, axis=-1), {"confidence": confidence}))
    return groups


def _blade0_kappa(spec: SweepSpec) -> np.ndarray:
    """kappa of blade 0 of each sample (the model's unless kappa is drawn), shaped to broadcast
    against the grid (other axes..., sample)."""
    drawn = spec.drawn_samples()
    kappa = np.asarray(spec.base_params.kappa, dtype=float)[..., 0]
    for d in spec.samples.distributions:
        if d.parameter == "kappa" and d.blade in (None, 0):
            values = np.asarray(drawn[d.target], dtype=float)
            kappa = values[:, 0] if values.ndim == 2 else values
    return np.broadcast_to(kappa, (len(spec.axes[-1].values),))


__all__ = ["QUANTILE_LEVELS", "draws_group", "sample_groups"]
