"""Damper laws from test data: what a table costs against the analytic law it samples, and how
harmonic balance of the elastomeric example agrees with its time integration.

    python benchmarks/damper_tables_bench.py [--repeats R] [--json PATH]

1. Harmonic balance (every cycle, the whirl scan) of the preset rotor at 64 speeds, 1.2-2.8 Hz:
   the hydraulic law sigma v|v| against that law sampled as a table (401 points, the density the
   tests use for 1e-6 in the cycles) and against a relief-valve table of 17 points; per point,
   compiled, medians of R runs.
2. Time integration (120 s from theta_x = 0.1 rad, the sweep defaults otherwise) at 2.4 Hz: the
   hydraulic law, its table, and the elastomeric example's Kelvin-Voigt element against a viscous
   lag damper of similar damping: solver steps and wall time (medians).
3. The elastomeric example (sweeps/elastomeric_damper.yaml): harmonic balance against time
   integration over its band of cycles (theta_x0 > 0.05 rad), and the same comparison for the
   viscous comparator, whose only approximation in harmonic balance is the same truncation to one
   harmonic.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from gr_jax import runtime  # noqa: E402

runtime.configure_for_sweeps()

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

from gr_jax.analyses.harmonic_balance import limit_cycles  # noqa: E402
from gr_jax.analyses.time_integration import IntegrationOptions, simulate  # noqa: E402
from gr_jax.models.damper_tables import ForceVelocityTable  # noqa: E402
from gr_jax.parameters import tang_dowell_1986  # noqa: E402
from gr_jax.sweep.spec import load_spec  # noqa: E402

from harness import cpu_name  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TWO_PI = 2.0 * math.pi


def timed(fn, repeats):
    jax.block_until_ready(fn())  # compile
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def rotors():
    law = tang_dowell_1986()
    v = np.concatenate([[0.0], np.geomspace(0.015, 30.0, 400)])
    hydraulic = ForceVelocityTable.from_points(v, 0.4 * v * v)
    # A relief valve in seconds units: c v to the cracking rate, a tenth of c beyond, 17 points.
    c, crack = 1.2, 1.5
    r = np.array([0, 0.2, 0.4, 0.6, 0.8, 1.0, 1.2, 1.4, 1.5, 1.6, 1.8, 2.0, 2.5, 3, 5, 10, 30.0])
    relief = ForceVelocityTable.from_points(r, np.where(r < crack, c * r, c * crack + 0.1 * c * (r - crack)))
    return {"hydraulic law": law,
            "hydraulic table (401 points)": tang_dowell_1986(blade_damper="tabulated", damper_table=hydraulic),
            "relief-valve table (17 points)": tang_dowell_1986(blade_damper="tabulated", damper_table=relief)}


def hb_costs(repeats):
    speeds = jnp.linspace(1.2, 2.8, 64)
    out = {}
    for name, p in rotors().items():
        seconds = timed(lambda p=p: limit_cycles(p, speeds).theta_x0, repeats)
        out[name] = {"us_per_point": 1e6 * seconds / speeds.size}
    return out


def ode_costs(repeats):
    spec = load_spec(os.path.join(ROOT, "sweeps", "elastomeric_damper.yaml"))
    cases = dict(rotors())
    cases.pop("relief-valve table (17 points)")
    cases["elastomeric example (Kelvin-Voigt element)"] = spec.base_params
    cases["viscous comparator (n_b 0.25, omega_lag 0.95 Hz)"] = tang_dowell_1986(blade_damper="viscous", n_b=0.25,
                                                                                  omega_lag=0.95)
    options = IntegrationOptions(t_end=120.0, max_steps=400_000)
    out = {}
    for name, p in cases.items():
        run = jax.jit(lambda p: simulate(p, 2.4, 0.1, options=options))
        seconds = timed(lambda p=p: run(p).theta_x_amplitude, repeats)
        out[name] = {"seconds": seconds, "steps": int(run(p).num_steps)}
    return out


def agreement():
    spec = load_spec(os.path.join(ROOT, "sweeps", "elastomeric_damper.yaml"))
    speeds = jnp.linspace(1.9, 3.0, 23)
    options = IntegrationOptions(t_end=300.0, window=60.0, max_steps=400_000)
    out = {}
    for name, p in (("elastomeric example", spec.base_params),
                    ("viscous comparator", tang_dowell_1986(blade_damper="viscous", n_b=0.25, omega_lag=0.95))):
        hb = limit_cycles(p, speeds)
        ode = jax.vmap(lambda w: simulate(p, w, 0.1, options=options))(speeds)
        theta = np.asarray(hb.branches.theta_x0[:, 0])
        ok = (theta > 0.05) & (np.asarray(ode.status) == 0)
        roll = np.asarray(ode.theta_x_amplitude)[ok] / theta[ok] - 1
        lag = np.asarray(ode.lag_amplitude)[ok, 0] / np.asarray(hb.branches.xi0[:, 0])[ok] - 1
        lam = np.asarray(ode.lam)[ok] / np.asarray(hb.branches.lam[:, 0])[ok] - 1
        out[name] = {"speeds": [float(w) for w in np.asarray(speeds)[ok]],
                     "roll": [roll.min(), roll.max()], "lag": [lag.min(), lag.max()], "lam": [lam.min(), lam.max()]}
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    result = {"machine": {"cpu": cpu_name(), "cores": len(os.sched_getaffinity(0))},
              "hb": hb_costs(args.repeats), "ode": ode_costs(args.repeats), "agreement": agreement()}
    print(json.dumps(result, indent=1, default=float))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(result, fh, indent=1, default=float)


if __name__ == "__main__":
    main()
