"""The worst case over Omega (``reduce: Omega``) on a 200 x 200 n_b x n_x grid, through the sweep.

Rows (seconds, median of ``--repeats``; the machine is printed with the table):
- reduced sweep: the preset (viscous), n_b x n_x, ``reduce: Omega`` over 0.3 - 4 Hz (38 scan
  speeds), linear, through ``run_sweep`` (HDF5 written), the compilation excluded (a first run
  that compiles is not counted).
- plain grid maximum: the same rotors on the full grid n_b x n_x x Omega (38 speeds, no
  refinement) through ``run_sweep``, then the maximum over Omega read back from the file.
- dense brute force: numpy's eig of the coupled multiblade matrix at 20001 speeds per rotor, in
  a loop over 20 rotors, extrapolated to the grid; it is also the reference the worst case is
  compared with (largest difference of the growth rate over those rotors).

    python benchmarks/worst_case_bench.py [--n 200] [--repeats 3]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import tempfile
import time

from gr_jax.runtime import configure_for_sweeps

configure_for_sweeps()  # first, before JAX and equinox start: as the gr-jax command does

import h5py  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import gr_jax  # noqa: E402
from gr_jax.analyses.worst_case import worst_growth_rate  # noqa: E402
from gr_jax.models.multiblade import coupled_state_matrix, reactionless_eigenvalues  # noqa: E402
from gr_jax.parameters import tang_dowell_1986  # noqa: E402

SPEEDS = {"start": 0.3, "stop": 4.0, "num": 38}
DENSE = 20001
BRUTE_ROTORS = 20


def spec(n: int, reduced: bool, output: str):
    grid = {"Omega": SPEEDS, "n_b": {"start": 0.005, "stop": 0.3, "num": n},
            "n_x": {"start": 0.005, "stop": 0.3, "num": n}}
    text = {"model": {"preset": "tang_dowell_1986", "blade_damper": "viscous"}, "grid": grid,
            "analyses": {"linear": {}}, "output": output}
    if reduced:
        text["reduce"] = "Omega"
    import yaml

    from gr_jax.sweep.spec import parse_spec

    return parse_spec(yaml.safe_dump(text))


def evaluations() -> int:
    """Growth-rate evaluations per point of the reduced sweep: the scan, the crossing, the golden
    steps (and two starting points) of each of the 2 refined maxima, and the mode at the worst speed."""
    from gr_jax.analyses.worst_case import RTOL, golden_steps

    speeds = np.linspace(SPEEDS["start"], SPEEDS["stop"], SPEEDS["num"])
    return speeds.size + 1 + 2 * (golden_steps(speeds, RTOL) + 2) + 1


def timed_sweep(s, repeats: int) -> list[float]:
    gr_jax.run_sweep(s, overwrite=True, progress=None)  # compiles (or loads from the cache)
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        gr_jax.run_sweep(s, overwrite=True, progress=None)
        times.append(time.perf_counter() - t)
    return times


def brute_force(params_list, speeds):
    """Largest growth rate [Hz] and its speed by numpy's eig at every speed, one rotor at a time."""
    matrix = jax.jit(jax.vmap(coupled_state_matrix, in_axes=(None, 0)))
    blade = jax.jit(jax.vmap(reactionless_eigenvalues, in_axes=(None, 0)))
    out = []
    for p in params_list:
        g = np.linalg.eigvals(np.asarray(matrix(p, speeds))).real.max(axis=-1)
        g = np.maximum(g, np.asarray(blade(p, speeds)).real.max(axis=-1))
        out.append((g.max(), speeds[np.argmax(g)]))
    return np.array(out)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=200, help="values of n_b and of n_x")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--skip-plain", action="store_true", help="leave out the plain grid maximum (1.5 M points)")
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        reduced = timed_sweep(spec(args.n, True, os.path.join(tmp, "reduced.h5")), args.repeats)
        rows.append(("reduced sweep (worst case, refined)", statistics.median(reduced), args.n ** 2 * evaluations()))
        with h5py.File(os.path.join(tmp, "reduced.h5")) as f:
            worst = np.asarray(f["linear/growth_rate"])
        if not args.skip_plain:
            plain = timed_sweep(spec(args.n, False, os.path.join(tmp, "plain.h5")), args.repeats)
            with h5py.File(os.path.join(tmp, "plain.h5")) as f:
                g = np.asarray(f["linear/growth_rate"])  # (Omega, n_b, n_x)
            scan_max = g.max(axis=0)
            rows.append(("plain grid maximum (38 speeds, no refinement)", statistics.median(plain), args.n ** 2 * 38))
            below = worst - scan_max
            print(f"worst case - plain grid maximum: min {below.min():.3g} Hz, max {below.max():.3g} Hz, "
                  f"points where it differs by > 1e-4 Hz: {int(np.sum(below > 1e-4))} of {below.size}")
    base = tang_dowell_1986(blade_damper="viscous")
    rng = np.random.default_rng(0)
    nb, nx = rng.uniform(0.005, 0.3, BRUTE_ROTORS), rng.uniform(0.005, 0.3, BRUTE_ROTORS)
    rotors = [base.replace(n_b=float(a), n_x=float(b)) for a, b in zip(nb, nx)]
    dense = jnp.linspace(SPEEDS["start"], SPEEDS["stop"], DENSE)
    brute_force(rotors[:1], dense)  # compiles the matrix builders
    t = time.perf_counter()
    ref = brute_force(rotors, dense)
    brute = (time.perf_counter() - t) / BRUTE_ROTORS * args.n ** 2
    rows.append((f"dense brute force (numpy eig, {DENSE} speeds, extrapolated from {BRUTE_ROTORS} rotors)", brute,
                 args.n ** 2 * DENSE))
    ours = worst_growth_rate(base.replace(n_b=jnp.asarray(nb), n_x=jnp.asarray(nx)),
                             np.linspace(SPEEDS["start"], SPEEDS["stop"], SPEEDS["num"]))
    print(f"worst case - dense brute force over {BRUTE_ROTORS} rotors: largest |difference| "
          f"{np.max(np.abs(np.asarray(ours.growth_rate) - ref[:, 0])):.3g} Hz "
          f"(the dense scan's own error is ~ g'' (spacing / 2)^2 / 2)")
    print()
    print(f"{args.n} x {args.n} n_b x n_x, worst case over 0.3 - 4 Hz; {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} cores, jax {jax.__version__}, median of {args.repeats}")
    print()
    print("| method | seconds | rotor-speed points |")
    print("|---|---:|---:|")
    for name, seconds, work in rows:
        print(f"| {name} | {seconds:.1f} | {work:,} |")


if __name__ == "__main__":
    main()
