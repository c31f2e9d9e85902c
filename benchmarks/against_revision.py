"""The engine against an earlier revision of itself, in one run: does a change slow a sweep down?

    git worktree add /tmp/gr_jax_before <revision>
    python benchmarks/against_revision.py --baseline /tmp/gr_jax_before
    python benchmarks/against_revision.py --baseline /tmp/gr_jax_before --quick   # a smoke run

Each case is a sweep file run through ``gr_jax.cli.main(["run", ...])``, the code ``gr-jax run``
runs (HDF5 writes included, plots off), in a fresh process per (tree, case) whose ``gr_jax`` is
imported from that tree (``PYTHONPATH``). In each process the first run pays the compilation; the
file is deleted and the sweep run again ``--repeats`` times, and the median of those is the
figure (the in-process kernel cache makes them compilation-free). The process is set up as the
``gr-jax`` command sets itself up (``gr_jax.runtime.configure_for_sweeps``). The two trees take turns case
by case, so both see the same machine load; the persistent compilation cache is off so that
neither tree reads executables the other wrote. The report is a Markdown table (and ``--json``
the raw times); the ratio is this tree's median over the baseline's: > 1 is a slowdown. The
ratio of the fastest runs is beside it: on a shared machine a run is slowed, never sped up, by
the others, so the fastest is the least disturbed.

The cases cover every kernel family: constant-step RK4 and adaptive Tsit5 time integration,
harmonic balance on an Omega x sigma grid, Lyapunov exponents, disturbance thresholds and
branches (continuation), on the preset rotor of ``sweeps/``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile

import yaml

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)

#: The code each (tree, case) process runs: one cold run, then ``repeats`` timed warm runs.
PROBE = r"""
import json, os, sys, time
config, repeats = sys.argv[1], int(sys.argv[2])
from gr_jax.runtime import configure_for_sweeps
configure_for_sweeps()  # as the gr-jax command: XLA's CPU pool of one thread (without, HB chunks can hang)
from gr_jax.cli import main
import yaml
with open(config) as f:
    output = yaml.safe_load(f)["output"]
def once():
    if os.path.exists(output):
        os.remove(output)
    t0 = time.perf_counter()
    rc = main(["run", config, "--no-plots", "--quiet"])
    if rc != 0:
        raise SystemExit(f"gr-jax run exited {rc}")
    return time.perf_counter() - t0
cold = once()
warm = [once() for _ in range(repeats)]
print(json.dumps({"cold": cold, "warm": warm}))
"""

PRESET = {"preset": "tang_dowell_1986", "blade_damper": "hydraulic", "params": {"sigma": 0.4, "m_hx": 0.5}}
DRY = {"preset": "tang_dowell_1986", "blade_damper": "dry_friction", "params": {"m_db": 0.025}}


def cases(quick: bool) -> dict[str, dict]:
    """name -> sweep mapping (output filled in per run)."""
    n = 4 if quick else 1
    dt = 0.01 / (2.0 * 3.141592653589793)
    return {
        "ode rk4, 1024 rotor speeds x 60000 steps": {
            "model": PRESET, "grid": {"Omega": {"start": 1.2, "stop": 2.6, "num": 1024 // n}},
            "analyses": {"ode": {"method": "rk4", "dt": dt, "t_end": 95.5 / n, "window": 31.8 / n, "theta_x0": 0.1,
                                 "max_steps": 70000}},
            "run": {"chunk_size": 1024}},
        "ode tsit5 adaptive, 256 rotor speeds": {
            "model": PRESET, "grid": {"Omega": {"start": 1.2, "stop": 2.6, "num": 256 // n}},
            "analyses": {"ode": {"t_end": 100.0 / n, "window": 30.0 / n}}},
        "hb + linear, 64 x 64 Omega x sigma": {
            "model": PRESET, "grid": {"Omega": {"start": 1.2, "stop": 2.6, "num": 64 // n},
                                      "sigma": {"start": 0.1, "stop": 2.0, "num": 64 // n}},
            "analyses": {"linear": {}, "hb": {}}, "run": {"chunk_size": 4096}},
        "lyapunov, 16 rotor speeds": {
            "model": PRESET, "grid": {"Omega": {"start": 1.2, "stop": 2.6, "num": 16 // n}},
            "analyses": {"lyapunov": {"t_transient": 100.0 / n, "t_record": 200.0 / n}}},
        "threshold, 8 rotor speeds": {
            "model": DRY, "grid": {"Omega": {"start": 1.5, "stop": 2.3, "num": 8 // n}},
            "analyses": {"threshold": {"n_bisect": 12, "t_end": 60.0}}},
        "branches, hydraulic, 32 damper values": {
            "model": PRESET, "grid": {"Omega": [1.0, 3.0], "sigma": {"start": 0.2, "stop": 1.0, "num": 32 // n}},
            "analyses": {"branches": {"max_points": 200}}},
    }


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def run_case(tree: str, config: str, repeats: int) -> dict:
    env = dict(os.environ, PYTHONPATH=tree, GR_JAX_CACHE_DIR="off")
    out = subprocess.run([sys.executable, "-c", PROBE, config, str(repeats)], env=env, cwd=os.path.dirname(config),
                         capture_output=True, text=True)
    if out.returncode != 0:
        raise SystemExit(f"{tree}: {config}: failed\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", required=True, metavar="TREE", help="checkout of the earlier revision")
    parser.add_argument("--tree", default=ROOT, metavar="TREE", help="checkout measured against it (default: this one)")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--quick", action="store_true", help="small sizes (a smoke run)")
    parser.add_argument("--json", metavar="PATH", help="also write the raw times here")
    args = parser.parse_args(argv)
    trees = {"baseline": os.path.abspath(args.baseline), "this": os.path.abspath(args.tree)}
    for tree in trees.values():
        if not os.path.isdir(os.path.join(tree, "gr_jax")):
            parser.error(f"{tree}: no gr_jax package there")
    revision = {k: subprocess.run(["git", "-C", t, "rev-parse", "--short", "HEAD"], capture_output=True,
                                  text=True).stdout.strip() for k, t in trees.items()}
    raw: dict[str, dict] = {}
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for i, (name, sweep) in enumerate(cases(args.quick).items()):
            config = os.path.join(tmp, f"case{i}.yaml")
            with open(config, "w") as f:
                yaml.safe_dump({**sweep, "output": f"case{i}.h5"}, f, sort_keys=False)
            raw[name] = {k: run_case(t, config, args.repeats) for k, t in trees.items()}
            medians = {k: statistics.median(v["warm"]) for k, v in raw[name].items()}
            fastest = {k: min(v["warm"]) for k, v in raw[name].items()}
            rows.append((name, medians["baseline"], medians["this"], medians["this"] / medians["baseline"],
                         fastest["this"] / fastest["baseline"]))
            print(f"{name}: baseline {medians['baseline']:.3f} s, this {medians['this']:.3f} s, "
                  f"ratio {rows[-1][3]:.3f} (fastest runs: {rows[-1][4]:.3f})", flush=True)
    print()
    print(f"Machine: {cpu_model()}, {len(os.sched_getaffinity(0))} cores available; "
          f"baseline {revision['baseline']}, this {revision['this']}; median of {args.repeats} warm runs each.")
    print()
    print("| sweep (`gr-jax run`, plots off) | baseline [s] | this [s] | this / baseline | fastest / fastest |")
    print("|---|---|---|---|---|")
    for name, before, after, ratio, fastest_ratio in rows:
        print(f"| {name} | {before:.3f} | {after:.3f} | {ratio:.3f} | {fastest_ratio:.3f} |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"revisions": revision, "repeats": args.repeats, "cases": raw}, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
