"""One measurement in a fresh process, printed as one JSON line (for ``harness.py``).

    python benchmarks/probe.py sweep CONFIG_YAML_FILE   # run_sweep: seconds, peak RSS
    python benchmarks/probe.py sweep CONFIG_YAML_FILE --repeats 5   # then 5 more runs (compiled): their times

Peak resident memory is VmHWM of ``/proc/self/status`` at the end (the process's high-water mark,
JAX and XLA included).
"""

from __future__ import annotations

import json
import resource
import sys
import time


def _peak_mib() -> float:
    # VmHWM: this process image's high-water mark (getrusage's ru_maxrss would include the parent's
    # peak, which Linux carries over fork and exec).
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return float(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main(argv) -> int:
    kind, rest = argv[0], argv[1:]
    t0 = time.perf_counter()
    if kind != "sweep":
        raise SystemExit(f"unknown probe {kind!r}")
    from gr_jax.sweep.runner import run_sweep
    from gr_jax.sweep.spec import load_spec

    spec = load_spec(rest[0])
    report = run_sweep(spec, overwrite=True, progress=None)
    out = {"seconds": time.perf_counter() - t0, "compile_seconds": report.compile_seconds,
           "run_seconds": report.run_seconds, "points": report.points}
    if rest[1:2] == ["--repeats"]:
        warm = []
        for _ in range(int(rest[2])):
            t1 = time.perf_counter()
            run_sweep(spec, overwrite=True, progress=None)
            warm.append(time.perf_counter() - t1)
        out["warm_seconds"] = warm
    import jax

    out.update(peak_mib=_peak_mib(), devices=len(jax.devices()))
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
