"""Exact dry friction (stick and slip): convergence in the step or tolerance, the stick band, and
the smoothed sign tanh(v / v_s) as v_s -> 0. The tables of docs/thresholds.md, section "Exact
friction: stick and slip".

    python benchmarks/friction_convergence.py --json benchmarks/friction_convergence.json
    python benchmarks/friction_convergence.py --rotors blade --repeats 1     # one rotor, faster

prints the tables (markdown) and writes the raw figures; about 30 min for both rotors on 2 shared
CPU cores (most of it the tight references and rk4 at the smallest steps).

Rotors (Omega = 1.78 Hz):
  * ``blade``: ``tang_dowell_1986(blade_damper="dry_friction", m_db=0.02)``, dry friction in the
    three blade dampers (hydraulic gear m_hx = 0.5);
  * ``gear``: the same with the roll-and-pitch fuselage and dry friction in the gear too
    (m_dx = m_dz = 0.005): five friction elements.

Quantities, each from one trajectory (``simulate`` / ``simulate_history``, default t_end = 130 s
and window = 32 s):
  * the large cycle from theta_x(0) = 0.4 rad: max |theta_x| over the window [rad] and the
    fuselage frequency lam [Hz];
  * two transients at t = 20 s, from theta_x(0) = 0.2 (the blades stick and slip 8-9 times and
    stay stuck from about 15 s: it decays) and 0.25 (it sticks and slips 4-6 times early, then
    grows: it passes near the unstable cycle): the largest error over the angles (lag xi~_k
    and fuselage) [rad] against a reference (tsit5 at rtol 1e-11, atol 1e-13, checked against
    dopri8 at the same tolerance);
  * the residual of the decaying trajectory from theta_x(0) = 0.2: max |theta_x| over the window
    [rad] (exact friction: the blades stick at unequal lag angles, an unbalanced rotor with a
    1/rev fuselage response; smoothed: the blades creep to rest);
  * solver steps (accepted and rejected) of each, and the wall-clock time of one configuration:
    a call of ``simulate`` (the large cycle and the decay, 130 s each, batched) and one of
    ``simulate_history`` (the two transients to 20 s), median of ``--repeats`` warm calls
    (compilation excluded: the first call).

Adaptive runs use atol = rtol / 100. The time is the machine's (shared); compare ratios.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from gr_jax import tang_dowell_1986  # noqa: E402
from gr_jax.analyses.time_integration import IntegrationOptions, simulate, simulate_history  # noqa: E402

OMEGA = 1.78
LARGE, DECAY, GROW = 0.4, 0.2, 0.25          # theta_x(0) [rad]
T_TRANSIENT = 20.0                           # time of the transients' state [s]
RTOLS = (1e-6, 1e-7, 1e-8, 1e-9, 1e-10)
DTS = (0.01, 0.005, 0.0025, 0.00125, 0.000625, 0.0003125)
BANDS = (1e-4, 1e-6, 1e-8)
SMOOTHING = (0.03, 0.01, 0.003, 0.001, 0.0003)
REFERENCE_RTOL = 1e-11
MAX_STEPS = 4_000_000
CHECK_METHODS = ("dopri8", "dopri5")
CHECK_STEPS = 1_000_000


def rotors():
    return {
        "blade": tang_dowell_1986(blade_damper="dry_friction", m_db=0.02),
        "gear": tang_dowell_1986(fuselage="roll_pitch", blade_damper="dry_friction", m_db=0.02, m_dx=0.005, m_dz=0.005),
    }


def adaptive(rtol, method="tsit5", max_steps=MAX_STEPS, **kw):
    return IntegrationOptions(method=method, rtol=rtol, atol=rtol / 100, max_steps=max_steps, **kw)


def rk4(dt, **kw):
    # One max_steps for every dt (a static option: the same compiled solve for all of them).
    return IntegrationOptions(method="rk4", dt=dt, max_steps=int(math.ceil(130.0 / min(DTS))) + 16, **kw)


def measure(params, options, repeats):
    """One configuration: the three trajectories' results, steps and the warm time of a batched call."""
    n = params.N

    # simulate and simulate_history compile once per structure and static options (method,
    # max_steps, ...); tolerances, dt, the stick band and v_s are traced values, so the warm calls
    # below reuse the compiled solve of the first.
    def run():
        s = simulate(params, OMEGA, jnp.array([LARGE, DECAY]), options=options)
        h = simulate_history(params, OMEGA, jnp.array([0.0, T_TRANSIENT]), jnp.array([DECAY, GROW]), options=options)
        return s, h

    jax.block_until_ready(run())
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(run())
        times.append(time.perf_counter() - t0)
    s, h = run()
    angles = np.asarray(h.ys)[:, -1, : state_angles(params)]
    return {
        "status": [int(x) for x in np.asarray(s.status)] + [int(x) for x in np.asarray(h.status)],
        "amplitude": float(s.theta_x_amplitude[0]), "lam": float(s.lam[0]),
        "residual": float(s.theta_x_amplitude[1]),
        "t_final": [float(x) for x in np.asarray(s.t_final)],
        "steps_large": int(s.num_steps[0]), "steps_decay": int(s.num_steps[1]),
        "steps_transients": [int(x) for x in np.asarray(h.num_steps)],
        "angles_decay": angles[0].tolist(), "angles_grow": angles[1].tolist(),
        "seconds": statistics.median(times), "n_blades": n,
    }


def state_angles(params) -> int:
    """The number of angles at the front of the state (N lags, then the fuselage's one or two)."""
    return params.N + (2 if params.pitch else 1)


def errors(row, ref):
    for key in ("decay", "grow"):
        row[f"error_{key}"] = float(np.max(np.abs(np.subtract(row[f"angles_{key}"], ref[f"angles_{key}"]))))
    row["amplitude_error"] = row["amplitude"] - ref["amplitude"]
    return row


def run_rotor(name, params, repeats, say):
    out = {}
    say(f"[{name}] reference: tsit5 at rtol {REFERENCE_RTOL:g}, checked with dopri8 and dopri5 ...")
    ref = measure(params, adaptive(REFERENCE_RTOL), 1)
    out["reference"] = ref
    # The checks get fewer steps: dopri8 at rtol <= 1e-10 stalls on the gear rotor's large cycle
    # (its step size collapses at t = 0.42 s; the table says so where it happens).
    out["checks"] = {m: errors(measure(params, adaptive(REFERENCE_RTOL, m, max_steps=CHECK_STEPS), 1), ref)
                     for m in CHECK_METHODS}
    out["tsit5"] = []
    for rtol in RTOLS:
        say(f"[{name}] tsit5 rtol {rtol:g} ...")
        out["tsit5"].append({"rtol": rtol, **errors(measure(params, adaptive(rtol), repeats), ref)})
    out["rk4"] = []
    for dt in DTS:
        say(f"[{name}] rk4 dt {dt:g} ...")
        out["rk4"].append({"dt": dt, **errors(measure(params, rk4(dt), repeats), ref)})
    out["stick_band"] = []
    for band in BANDS:
        say(f"[{name}] stick band {band:g} (and its own reference at rtol {REFERENCE_RTOL:g}) ...")
        row = {"stick_band": band, **errors(measure(params, adaptive(1e-8, stick_band=band), repeats), ref)}
        # The band's own effect without the integration error: its tight solve against the reference's.
        tight = errors(measure(params, adaptive(REFERENCE_RTOL, stick_band=band), 1), ref)
        row["tight"] = {k: tight[k] for k in ("error_decay", "error_grow", "amplitude_error", "amplitude", "residual")}
        out["stick_band"].append(row)
    out["smoothed"] = []
    for vs in SMOOTHING:
        say(f"[{name}] sign smoothing {vs:g} ...")
        row = {"sign_smoothing": vs, **errors(measure(params, adaptive(1e-8, sign_smoothing=vs), repeats), ref)}
        out["smoothed"].append(row)
    say(f"[{name}] smoothed 0.01 and exact with rk4 dt 0.005 ...")
    out["rk4_smoothed"] = errors(measure(params, rk4(0.005, sign_smoothing=0.01), repeats), ref)
    out["rk4_exact"] = next(r for r in out["rk4"] if r["dt"] == 0.005)
    return out


def order(rows, key):
    """Observed orders log2(e(dt) / e(dt / 2)) of consecutive rows, and the least-squares slope of
    log e against log dt over all of them."""
    pairs = [math.log2(abs(a[key]) / abs(b[key])) if a[key] and b[key] else float("nan") for a, b in zip(rows, rows[1:])]
    dt = np.log([r["dt"] for r in rows if r[key]])
    err = np.log([abs(r[key]) for r in rows if r[key]])
    return pairs, float(np.polyfit(dt, err, 1)[0])


def tables(results) -> str:
    lines = []
    for name, out in results["rotors"].items():
        ref = out["reference"]
        checks = []
        for m, c in out["checks"].items():
            failed = [f"{label} failed (status {st}{', t = %.3g s' % t if i < 2 else ''})"
                      for i, (label, st, t) in enumerate(zip(("large cycle", "decay", "transient 0.2", "transient 0.25"),
                                                              c["status"], c["t_final"] + [0, 0])) if st > 3]
            checks.append(f"{m}: amplitude {c['amplitude_error']:+.1e}, state at {T_TRANSIENT:g} s {c['error_decay']:.1e} "
                          f"(decay) / {c['error_grow']:.1e} (growth)" + (f" [{'; '.join(failed)}]" if failed else ""))
        lines += [f"### {name}", "",
                  f"reference (tsit5 rtol {REFERENCE_RTOL:g}): amplitude {ref['amplitude']:.7f} rad, lam {ref['lam']:.6f} Hz, "
                  f"residual {ref['residual']:.4e} rad, steps {ref['steps_large']} / {ref['steps_decay']} / "
                  f"{ref['steps_transients']}; against it, at the same tolerance: " + "; ".join(checks), "",
                  "| step / tolerance | amplitude [rad] | lam [Hz] | error at 20 s, decay [rad] | error at 20 s, growth [rad] "
                  "| residual [rad] | steps (large cycle) | steps (decay) | time [s] |",
                  "|---|---|---|---|---|---|---|---|---|"]

        def row(label, r):
            lines.append(f"| {label} | {r['amplitude']:.6f} | {r['lam']:.5f} | {r['error_decay']:.1e} | {r['error_grow']:.1e} "
                         f"| {r['residual']:.3e} | {r['steps_large']} | {r['steps_decay']} | {r['seconds']:.3f} |")

        for r in out["tsit5"]:
            row(f"tsit5 rtol {r['rtol']:g}", r)
        for r in out["rk4"]:
            row(f"rk4 dt {r['dt']:g}", r)
        for r in out["stick_band"]:
            row(f"tsit5 1e-8, eta {r['stick_band']:g}", r)
        for r in out["smoothed"]:
            row(f"tsit5 1e-8, v_s {r['sign_smoothing']:g}", r)
        row("rk4 dt 0.005, v_s 0.01", out["rk4_smoothed"])
        rk = [dict(r, residual_error=r["residual"] - ref["residual"]) for r in out["rk4"]]
        parts = []
        for key, label in (("error_decay", "decay"), ("error_grow", "growth"), ("amplitude_error", "amplitude"),
                           ("residual_error", "residual")):
            pairs, slope = order(rk, key)
            parts.append(f"{label} {', '.join(f'{x:.2f}' for x in pairs)} (fit {slope:.2f})")
        lines += ["", "rk4 observed order (log2 of consecutive errors; least-squares slope): " + "; ".join(parts), ""]
        lines += ["stick band, tight solves (rtol 1e-11) against the reference's (eta = 1e-6): " + "; ".join(
            f"eta {r['stick_band']:g}: decay {r['tight']['error_decay']:.1e}, growth {r['tight']['error_grow']:.1e}, "
            f"amplitude {r['tight']['amplitude_error']:+.1e}, residual {r['tight']['residual']:.4e}"
            for r in out["stick_band"]), ""]
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--rotors", default="blade,gear")
    parser.add_argument("--json", default=None, help="also write the raw figures here")
    args = parser.parse_args(argv)
    say = lambda *a: print(*a, file=sys.stderr, flush=True)  # noqa: E731
    all_rotors = rotors()
    results = {"date": time.strftime("%Y-%m-%d"), "Omega": OMEGA, "rotors": {}}
    for name in args.rotors.split(","):
        results["rotors"][name] = run_rotor(name, all_rotors[name], args.repeats, say)
        if args.json:
            with open(args.json, "w") as fh:
                json.dump(results, fh, indent=1)
    print(tables(results))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
