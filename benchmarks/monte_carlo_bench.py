"""Monte Carlo: 10^5 sampled rotors x 64 rotor speeds of linear stability and harmonic balance.

    python benchmarks/monte_carlo_bench.py [--samples N] [--workers N] [--repeats R] [--json PATH]

The example sweeps/monte_carlo_scatter.yaml (P_x, n_x, n_b and the hydraulic blade damper drawn;
linear + hb; limits) with ``samples.n`` raised to 10^5: 6.4 million grid points, through
``run_sweep`` -- the ``gr-jax run`` code path, HDF5 writes and the /summary post-processing
included -- on ``--workers`` local worker processes (default: every core) and in this process
alone. A first run compiles (and fills the persistent compilation cache); the timed runs rewrite
the file. Also the per-point cost of each analysis alone (linear, hb) in this process, from the
same kernel on one chunk. Medians of the timed runs; figures to stdout and, with --json, a file.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from gr_jax import runtime  # noqa: E402

runtime.configure_for_sweeps()  # as the gr-jax command: XLA's CPU pool of one thread

import jax  # noqa: E402
import yaml  # noqa: E402

from gr_jax.sweep.chunks import chunk_values  # noqa: E402
from gr_jax.sweep.kernel import make_chunk_kernel  # noqa: E402
from gr_jax.sweep.runner import run_sweep  # noqa: E402
from gr_jax.sweep.spec import spec_from_mapping  # noqa: E402

from harness import cpu_name  # noqa: E402
from hb_million import timed_runs  # noqa: E402  (first run, then the median of rewrites)

EXAMPLE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "sweeps", "monte_carlo_scatter.yaml")


def scatter_spec(n_samples: int, output: str, analyses: dict | None = None, chunk_size: int = 8192):
    with open(EXAMPLE) as f:
        raw = yaml.safe_load(f)
    raw["samples"]["n"] = n_samples
    raw["output"] = output
    raw["plots"] = []
    raw["run"] = {"chunk_size": chunk_size}
    if analyses is not None:
        raw["analyses"] = analyses
        if "hb" not in analyses:
            raw.pop("limits", None)  # limits are judged on harmonic-balance cycles
    return spec_from_mapping(raw, yaml.safe_dump(raw))


def per_point(spec, repeats: int = 5) -> float:
    """Median seconds per point of the sweep's kernel on one chunk, in this process."""
    kernel = make_chunk_kernel(spec)
    axes = {a.name: np.asarray(a.values, dtype=float) for a in spec.axes}
    values, points = chunk_values(axes, 3, spec.chunk_size)
    jax.block_until_ready(kernel.dispatch(values))
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(kernel.dispatch(values))
        times.append(time.perf_counter() - t0)
    return statistics.median(times) / points


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=100_000)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--json", metavar="PATH")
    args = parser.parse_args(argv)
    out = {"machine": cpu_name(), "cores": os.cpu_count(), "samples": args.samples, "speeds": 64,
           "points": args.samples * 64, "command": "python benchmarks/monte_carlo_bench.py " + " ".join(argv or sys.argv[1:])}
    with tempfile.TemporaryDirectory() as tmp:
        spec = scatter_spec(args.samples, os.path.join(tmp, "mc.h5"))
        for name, analyses in (("linear", {"linear": {}}), ("hb", {"hb": {}}), ("linear+hb", None)):
            seconds = per_point(scatter_spec(args.samples, os.path.join(tmp, "x.h5"), analyses))
            out[f"per_point_us_{name}"] = 1e6 * seconds
            print(f"kernel, {name}: {1e6 * seconds:.2f} us per point (one process, chunk 8192)", flush=True)
        for label, workers in ((f"{args.workers} workers", args.workers), ("one process", 1)):
            first, median, runs = timed_runs(spec, args.repeats, workers)
            key = "workers" if workers > 1 else "one_process"
            out[key] = {"workers": workers, "first_s": first, "median_s": median, "runs_s": runs}
            print(f"run_sweep, {label}: first {first:.1f} s, median {median:.1f} s over {args.repeats} "
                  f"({args.samples * 64 / median:,.0f} points/s)", flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
