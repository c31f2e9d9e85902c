"""The required blade damping n_b at 200 fuselage dampings n_x, through the sweep, beside a brute force.

    python benchmarks/required_bench.py                  # 200 values of n_x, 3 repeats
    python benchmarks/required_bench.py --n 50 --repeats 2

The engine: ``run_sweep`` on the example sweep (sweeps/required_blade_damping.yaml: n_x from 0 to
0.3, Omega 38 speeds from 0.3 to 4 Hz, n_b in [0.001, 2]), HDF5 writes included; the first run
with its compilation, then the median of ``--repeats`` runs into fresh files. The baseline: at a
few values of n_x, numpy's eigenvalues of the state matrix on a dense grid of n_b (400 log-spaced
values) times Omega (2000 speeds), the required n_b the first grid value stable at every grid
speed; its time per n_x extrapolated to ``--n`` values, and its difference from the engine (the
grid's n_b step is 2 % relative, and a band narrower than its speed step can be missed). Prints a
markdown table.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time

os.environ.setdefault("NPROC", "1")  # as gr-jax run (gr_jax.runtime.configure_for_sweeps)

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

from gr_jax.batching import batch_rotor  # noqa: E402
from gr_jax.models.multiblade import coupled_matrices, reactionless_eigenvalues  # noqa: E402
from gr_jax.parameters import tang_dowell_1986  # noqa: E402
from gr_jax.storage import read_sweep  # noqa: E402
from gr_jax.sweep import run_sweep, sweep_spec  # noqa: E402

LOWER, UPPER = 0.001, 2.0
SPEEDS = np.linspace(0.3, 4.0, 38)


def engine(n: int, output: str):
    spec = sweep_spec({"preset": "tang_dowell_1986"}, {"Omega": SPEEDS, "n_x": np.linspace(0.0, 0.3, n)},
                      {"required": {"parameter": "n_b", "lower": LOWER, "upper": UPPER}})
    t0 = time.perf_counter()
    run_sweep(spec, output=output, progress=None)
    return time.perf_counter() - t0


def brute_required(n_x: float, n_b: np.ndarray, speeds: np.ndarray) -> float:
    """The first n_b of the grid whose largest real part [Hz] over every grid speed is <= 0."""
    base = tang_dowell_1986().replace(n_x=n_x)
    worst = np.empty(n_b.size)
    for i, nb in enumerate(n_b):  # one n_b at a time: 2000 speeds of 6 x 6 systems
        rotors = batch_rotor(base, n_b=np.full(speeds.size, nb))
        M, C, K = (np.asarray(m) for m in jax.vmap(coupled_matrices)(rotors, speeds))
        n = M.shape[-1]
        A = np.zeros((speeds.size, 2 * n, 2 * n))
        A[:, :n, n:] = np.eye(n)
        A[:, n:, :n] = -np.linalg.solve(M, K)
        A[:, n:, n:] = -np.linalg.solve(M, C)
        coupled = np.linalg.eigvals(A).real.max()
        blades = np.asarray(jax.vmap(reactionless_eigenvalues)(rotors, speeds)).real.max()
        worst[i] = max(coupled, blades)
    stable = np.flatnonzero(worst <= 0)
    return float(n_b[stable[0]]) if stable.size else float("nan")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=200, help="values of n_x")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--brute", type=int, default=3, help="values of n_x the brute force runs at")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        first = engine(args.n, os.path.join(tmp, "first.h5"))
        times = [engine(args.n, os.path.join(tmp, f"run{i}.h5")) for i in range(args.repeats)]
        stored = read_sweep(os.path.join(tmp, "first.h5"))
        n_x = np.asarray(stored.axes["n_x"])
        required = np.asarray(stored.fields["required/n_b"])
    n_b = np.geomspace(LOWER, UPPER, 400)
    speeds = np.linspace(SPEEDS[0], SPEEDS[-1], 2000)
    picks = np.unique(np.round(np.linspace(0.5, 1.0, args.brute) * (n_x.size - 1)).astype(int))
    t0 = time.perf_counter()
    brute = np.array([brute_required(float(n_x[i]), n_b, speeds) for i in picks])
    per_value = (time.perf_counter() - t0) / picks.size
    diff = np.nanmax(np.abs(brute / required[picks] - 1.0)) if np.isfinite(brute).any() else float("nan")
    print(f"| method | {args.n} values of n_x | notes |")
    print("|---|---|---|")
    print(f"| engine, `run_sweep` (first run, with compilation) | {first:.1f} s | 33-value log scan of n_b, bisection to 1e-6 |")
    print(f"| engine, `run_sweep` (median of {args.repeats}) | {statistics.median(times):.1f} s | "
          f"{np.isfinite(required).sum()} of {args.n} with a required n_b |")
    print(f"| brute force, numpy eig on 400 n_b x 2000 Omega (extrapolated from {picks.size}) | {per_value * args.n:.0f} s | "
          f"largest difference from the engine {diff:.1%} (its n_b step: 1.9 %) |")
    print(f"\n{sys.platform}, {os.cpu_count()} cores; jax {jax.__version__}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
