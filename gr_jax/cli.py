"""The ``gr-jax`` command: run, validate, inspect and plot sweeps; size dampers; regenerate the
paper's figures; copy out the example sweep files that come with the package.

Exit codes: 0 success, 1 failure, 2 bad input (a config error, a file of another config, an
output path that cannot be written), 130 interrupted (Ctrl-C). Every error ends as one line
``gr-jax: ...`` on stderr; ``GR_JAX_DEBUG=1`` shows the traceback of an unexpected one.
"""

from __future__ import annotations

import argparse
import os
import sys

EXIT_OK, EXIT_FAILURE, EXIT_BAD_INPUT = 0, 1, 2
#: The exit status of a command stopped by Ctrl-C (128 + SIGINT, as shells report it).
EXIT_INTERRUPTED = 130
#: Set to 1 to let an unexpected error end with its traceback instead of one line.
DEBUG_VARIABLE = "GR_JAX_DEBUG"
#: The default of ``gr-jax run --workers``: a count, or "all" (every core; the default).
WORKERS_VARIABLE = "GR_JAX_WORKERS"


class BadInput(Exception):
    """A bad argument found before any work: one line, exit 2."""


class CommandFailed(Exception):
    """A command that cannot finish (what is written stays written): one line, exit 1."""


def _parser() -> argparse.ArgumentParser:
    from .plot_kinds import PLOT_KINDS  # a table without imports: the parser stays quick

    parser = argparse.ArgumentParser(
        prog="gr-jax", description="Helicopter ground-resonance sweeps with nonlinear dampers (Tang & Dowell 1986 and beyond).")
    parser.add_argument("--version", action="version", version=f"gr-jax {_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    run = sub.add_parser("run", help="run a sweep file and write its HDF5 stability map and plots",
                         description="Run (or resume) the sweep of CONFIG; write the HDF5 file and its plots.")
    run.add_argument("config", metavar="CONFIG", help="sweep file (YAML)")
    run.add_argument("--out", metavar="PATH", help="HDF5 output path (default: the config's output)")
    run.add_argument("--overwrite", action="store_true", help="replace an existing file written by another config")
    run.add_argument("--force", action="store_true",
                     help="create a file larger than the config's max_file_size (never one the disk cannot hold)")
    run.add_argument("--chunk-size", type=int, metavar="N", help="grid points per compiled call (default: run.chunk_size, else 256, on a GPU 16384)")
    run.add_argument("--plots", metavar="DIR", help="folder for the plots (default: beside the HDF5 file)")
    run.add_argument("--no-plots", action="store_true", help="write the HDF5 file only")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument("--devices", type=int, metavar="N",
                     help="local JAX devices the chunks are dealt out to (default: all)")
    run.add_argument("--scheduler", metavar="ADDRESS",
                     help="run the chunks as tasks on the Dask cluster of this scheduler (tcp://host:port, or a "
                          "scheduler file); this process writes the file")
    run.add_argument("--workers", metavar="N",
                     help="worker processes computing the chunks on this machine, at most its cores; 1: compute in "
                          f"this process (default: ${WORKERS_VARIABLE}, or every core; one process for a sweep of "
                          "one chunk, and on a machine whose JAX has several devices or an accelerator)")

    validate = sub.add_parser("validate", help="check a sweep file without running it",
                              description="Validate CONFIG: exit 0 if it is runnable (with the size of its file and an "
                                          "estimate of its run time), 2 with one line naming the bad key otherwise.")
    validate.add_argument("config", metavar="CONFIG")

    info = sub.add_parser("info", help="describe a sweep file: axes, analyses, completion",
                          description="Print the axes, datasets and completion of an HDF5 sweep file.")
    info.add_argument("file", metavar="FILE")

    plot = sub.add_parser("plot", help="plot an HDF5 sweep file",
                          description="Draw the plots of FILE as PNG and PDF.")
    plot.add_argument("file", metavar="FILE")
    plot.add_argument("--kind", action="append", metavar="K",
                      help="plot kind (repeatable): " + ", ".join(PLOT_KINDS))
    plot.add_argument("--out", metavar="DIR", help="output folder (default: beside FILE)")

    size = sub.add_parser("size", help="size dampers: solve a sizing file, check the optimum, write HDF5 and plots",
                          description="Solve the damper-sizing problem of CONFIG by gradient-based optimisation, confirm "
                                      "the optimum by time integration (and a brute-force grid with --check-grid), and "
                                      "write the HDF5 record and its plots.")
    size.add_argument("config", metavar="CONFIG", help="sizing file (YAML)")
    size.add_argument("--out", metavar="PATH", help="HDF5 output path (default: the config's output)")
    size.add_argument("--overwrite", action="store_true", help="replace an existing output file")
    size.add_argument("--check-grid", type=int, metavar="N",
                      help="also run a brute-force grid of N points per design variable (overrides check.grid; 0: none)")
    size.add_argument("--plots", metavar="DIR", help="folder for the plots (default: beside the HDF5 file)")
    size.add_argument("--no-plots", action="store_true", help="write the HDF5 file only")
    size.add_argument("--quiet", action="store_true", help="no progress lines")

    figures = sub.add_parser("figures", help="regenerate the paper's figures from the example sweeps",
                             description="Run every paper-figure sweep (fig*.yaml of the example sweeps that come with "
                                         "gr_jax, or of --sweeps DIR) and draw its plots into DIR.")
    figures.add_argument("--out", metavar="DIR", required=True, help="output folder for the HDF5 files and figures")
    figures.add_argument("--sweeps", metavar="DIR",
                         help="folder of the sweep files (default: the example sweeps of the package, see gr-jax examples)")
    figures.add_argument("--only", action="append", metavar="NAME", help="run only this figure sweep (file stem; repeatable)")

    examples = sub.add_parser("examples", help="list the example sweep files that come with gr_jax, or copy them out",
                              description="List the example sweep and sizing files installed with gr_jax; with --copy "
                                          "DIR, copy them into DIR (an existing file is left alone unless --overwrite).")
    examples.add_argument("--copy", metavar="DIR", help="copy every example file into DIR (made if missing)")
    examples.add_argument("--overwrite", action="store_true", help="with --copy: replace files of the same name")
    return parser


def _version() -> str:
    from . import __version__

    return __version__


def _fail(message: str, code: int) -> int:
    print(f"gr-jax: {message}", file=sys.stderr)
    return code


def _plots_dir(h5_path: str, explicit: str | None) -> str:
    if explicit:
        return explicit
    stem = os.path.splitext(os.path.abspath(h5_path))[0]
    return stem + "_plots"


def _draw(h5_path: str, kinds, out_dir: str) -> list[str]:
    """Draw the plots of ``h5_path`` into ``out_dir``; ``CommandFailed`` where they cannot be written."""
    from .plots import default_kinds, render
    from .plots.from_file import load_sweep_data

    data = load_sweep_data(h5_path)
    chosen, options = [], {}
    for entry in kinds or default_kinds(data):
        kind, opts = (entry, {}) if isinstance(entry, str) else entry
        chosen.append(kind)
        options[kind] = opts
    stem = os.path.splitext(os.path.basename(h5_path))[0]
    try:
        return [str(p) for p in render(data, chosen, out_dir, stem=stem, options=options)]
    except OSError as err:
        raise CommandFailed(f"{out_dir}: cannot write the plots ({_os_reason(err)}); {h5_path} is written: "
                            f"gr-jax plot {h5_path} --out DIR draws them elsewhere") from None


def _os_reason(err: OSError) -> str:
    return err.strerror or str(err) or type(err).__name__


def _nearest_existing(path: str) -> str:
    """``path`` itself or its nearest ancestor that exists."""
    path = os.path.abspath(path)
    while not os.path.lexists(path):
        parent = os.path.dirname(path)
        if parent == path:
            break
        path = parent
    return path


def _folder_problem(folder: str, *, probe: bool) -> str | None:
    """Why ``folder`` cannot be (made and) written, or None. ``probe``: check writing by creating
    (and removing) an empty file in it, or in the nearest ancestor that exists."""
    import tempfile

    existing = _nearest_existing(folder)
    if not os.path.isdir(existing):
        return f"{existing} is a file, not a folder" if existing == os.path.abspath(folder) else \
            f"cannot make folder {folder}: {existing} is a file, not a folder"
    if not probe:
        return None
    if not os.access(existing, os.W_OK | os.X_OK):
        return f"cannot write in {existing} (permission denied)"
    # os.access answers yes to root on a read-only file system or in /proc: a real file is the
    # only sure test. Its name cannot be one of gr_jax's, and it is gone before any work starts.
    try:
        fd, probe_path = tempfile.mkstemp(prefix=".gr-jax-probe-", dir=existing)
    except OSError as err:
        return f"cannot write in {existing} ({_os_reason(err)})"
    os.close(fd)
    os.remove(probe_path)
    return None


def _check_paths(out: str, option: str, plots: str | None, plots_given: bool) -> None:
    """``BadInput`` unless the HDF5 file ``out`` can be written and the folder ``plots`` made."""
    if os.path.isdir(out):
        raise BadInput(f"{option}: {out} is a folder, not a file (name the HDF5 file, e.g. {os.path.join(out, 'sweep.h5')})")
    problem = _folder_problem(os.path.dirname(os.path.abspath(out)), probe=True)
    if problem:
        raise BadInput(f"{option} {out}: {problem}")
    if plots is not None:
        problem = _folder_problem(plots, probe=False)
        if problem:
            raise BadInput(f"--plots: {problem}" if plots_given else f"plots folder: {problem} (give --plots DIR)")


def cmd_run(args) -> int:
    from .storage import ConfigMismatch, OutputBusy, StorageError, plural
    from .sweep.cluster import ChunksFailed, SchedulerUnreachable
    from .sweep.estimate import OutputTooLarge, plan_run
    from .sweep.kernel import default_chunk_size, sweep_devices
    from .sweep.runner import run_sweep
    from .sweep.spec import ConfigError, load_spec

    if args.chunk_size is not None and args.chunk_size <= 0:
        return _fail(f"--chunk-size: must be a positive integer, got {args.chunk_size}", EXIT_BAD_INPUT)
    if args.devices is not None:
        if args.devices <= 0:
            return _fail(f"--devices: must be a positive integer, got {args.devices}", EXIT_BAD_INPUT)
        if args.scheduler is not None:
            return _fail("--devices: not with --scheduler (each Dask worker computes on its first device; "
                         "start one worker per device)", EXIT_BAD_INPUT)
        try:
            sweep_devices(args.devices)
        except ValueError as err:
            return _fail(f"--{err}", EXIT_BAD_INPUT)
    workers = _run_workers(args)
    if args.out is not None and not args.out.endswith((".h5", ".hdf5")):
        return _fail(f"--out: must end in .h5 or .hdf5, got {args.out!r}", EXIT_BAD_INPUT)
    try:
        spec = load_spec(args.config)
    except ConfigError as err:
        return _fail(f"{args.config}: {err}", EXIT_BAD_INPUT)
    out = args.out or spec.output
    _check_paths(out, "--out" if args.out else f"{args.config}: output",
                 None if args.no_plots else _plots_dir(out, args.plots), args.plots is not None)
    # The plan (size, disk, time; what a resumed file keeps) is printed and checked before
    # anything is written; run_sweep checks it again under the output's lock.
    chunk_size = args.chunk_size
    if chunk_size is None and args.scheduler is None:  # as run_sweep chooses it: GPUs get larger chunks
        chunk_size = default_chunk_size(spec, sweep_devices(args.devices))
    try:
        plan = plan_run(spec, args.out, overwrite=args.overwrite, chunk_size=chunk_size)
    except ConfigMismatch as err:
        return _fail(str(err), EXIT_BAD_INPUT)
    except StorageError as err:
        return _fail(str(err), EXIT_FAILURE)
    for line in plan.lines():
        print(line, flush=True)
    try:
        plan.check(args.force)
    except OutputTooLarge as err:
        return _fail(str(err), EXIT_BAD_INPUT)
    try:
        report = run_sweep(spec, output=args.out, overwrite=args.overwrite, chunk_size=chunk_size,
                           progress=None if args.quiet else sys.stderr, devices=args.devices,
                           scheduler=args.scheduler, force=args.force, workers=workers)
    except (ConfigMismatch, SchedulerUnreachable, OutputBusy, OutputTooLarge) as err:
        return _fail(str(err), EXIT_BAD_INPUT)
    except ChunksFailed as err:
        return _fail(str(err), EXIT_FAILURE)
    except StorageError as err:
        return _fail(str(err), EXIT_FAILURE)
    if report.already_complete:
        print(f"{report.path}: already complete; 0 of {plural(report.chunks_total, 'chunk')} computed now (resumed), "
              "nothing written")
    elif report.chunks_computed == 0:
        print(f"wrote {report.path}: the post-processing only; 0 of {plural(report.chunks_total, 'chunk')} "
              f"computed now (resumed)")
    else:
        print(f"wrote {report.path}: {plural(report.points, 'point')}, {report.chunks_computed} of "
              f"{plural(report.chunks_total, 'chunk')} computed now{' (resumed)' if report.resumed else ''}; "
              f"first chunk {report.compile_seconds:.1f} s (with compilation, or its load from the cache), "
              f"all {report.run_seconds:.1f} s")
    if spec.n_points <= TABLE_POINTS:
        print(summary_table(report.path))
    if not args.no_plots:
        paths = _draw(report.path, spec.plots, _plots_dir(report.path, args.plots))
        for path in paths:
            print(f"wrote {path}")
    return EXIT_OK


def _run_workers(args) -> int | None:
    """The worker processes of ``gr-jax run`` (``sweep.local_workers``), or ``BadInput``.

    --workers N (else $GR_JAX_WORKERS, else "all"): a count from 1 (this process) to the cores
    this process may use, or "all". Not with --scheduler (its cluster's workers compute) nor with
    --devices above 1 (this process deals its chunks to its devices); without --workers, those
    two, and a JAX with several devices or an accelerator (a GPU is one process's), compute here.
    None: with --scheduler."""
    from .sweep.local_workers import available_cores

    given = args.workers is not None
    text = args.workers if given else os.environ.get(WORKERS_VARIABLE, "").strip() or "all"
    name = "--workers" if given else WORKERS_VARIABLE
    cores = available_cores()
    if text.strip().lower() == "all":
        count = cores
    else:
        try:
            count = int(text)
        except ValueError:
            raise BadInput(f"{name}: must be a positive integer or 'all', got {text!r}") from None
        if count < 1:
            raise BadInput(f"{name}: must be a positive integer (1: compute in this process) or 'all', got {text!r}")
        if count > cores:
            raise BadInput(f"{name}: this process may run on {cores} core{'s' if cores != 1 else ''} "
                           f"(os.sched_getaffinity), got {count}: more workers than cores only share them")
    if args.scheduler is not None:
        if given:
            raise BadInput(f"--workers: not with --scheduler (the workers of its cluster compute), got {text}")
        return None
    if args.devices is not None and args.devices > 1:
        if given and count > 1:
            raise BadInput(f"--workers: not with --devices {args.devices} (each worker process computes on one "
                           f"device), got {text}")
        return 1
    if not given and count > 1:
        import jax

        if jax.default_backend() != "cpu" or len(jax.devices()) > 1:
            return 1  # several devices, or an accelerator: this process deals the chunks out to them
    return count


#: Sweeps up to this many points print a table of their results after the run.
TABLE_POINTS = 120


def summary_table(h5_path: str) -> str:
    """One row per grid point: axis values, linear growth rate, largest limit cycle, outcome."""
    import numpy as np

    from .plots.from_file import load_sweep_data

    data = load_sweep_data(h5_path)
    names = list(data.axes)
    grids = np.meshgrid(*data.axes.values(), indexing="ij")
    columns = [(f"{n} [{data.axis_units.get(n, '')}]", g.reshape(-1)) for n, g in zip(names, grids)]
    f = data.fields

    def largest(path):
        values = f[path].reshape(len(columns[0][1]), -1)
        finite = np.where(np.isfinite(values), values, -np.inf).max(axis=1)
        return np.where(np.isfinite(finite), finite, np.nan)

    if "linear/growth_rate" in f:
        columns.append(("growth [Hz]", f["linear/growth_rate"].reshape(-1)))
    if "linear/worst_Omega" in f:  # reduce: Omega, the worst case over the speed range
        columns.append(("worst at [Hz]", f["linear/worst_Omega"].reshape(-1)))
    if "hb/theta_x0" in f:
        columns.append(("HB theta_x0 [rad]", largest("hb/theta_x0")))
    if "hb/lam" in f:
        columns.append(("HB lam [Hz]", largest("hb/lam")))
    if "ode/theta_x_amp" in f:
        columns.append(("ODE theta_x [rad]", f["ode/theta_x_amp"].reshape(-1)))
        columns.append(("ODE lag [deg]", f["ode/xi_amp_deg"].reshape(len(columns[0][1]), -1).max(axis=1)))
    if "lyapunov/exponent" in f:
        columns.append(("Lyapunov [1/s]", f["lyapunov/exponent"].reshape(-1)))
        columns.append(("+/- [1/s]", f["lyapunov/stderr"].reshape(-1)))
        columns.append(("broadband", f["lyapunov/broadband_fraction"].reshape(-1)))
    has_regime = "map/regime" in f and bool(np.any(f["map/regime"] >= 0))
    regime_names = data.flag_meanings("map/regime", {}) if has_regime else {}
    widths = [max(len(name), 9) for name, _ in columns]
    header = "  ".join(f"{name:>{w}}" for (name, _), w in zip(columns, widths)) + ("  regime" if has_regime else "")
    lines = [header]
    for i in range(len(columns[0][1])):
        row = "  ".join(f"{values[i]:>{w}.4g}" for (_, values), w in zip(columns, widths))
        if has_regime:
            code = int(f["map/regime"].reshape(-1)[i])
            row += f"  {regime_names.get(code, code)}"
        lines.append(row)
    return "\n".join(lines)


def _read_config(path: str) -> dict | None:
    """The mapping of a config file, or None where it cannot be read as one (the sweep reader
    then says why)."""
    from .config_checks import ConfigError, read_yaml_file

    try:
        return read_yaml_file(path, "a config is a mapping")[1]
    except ConfigError:
        return None


def _is_sizing(raw: dict) -> bool:
    """A sizing file has a top-level ``design`` key (a sweep file has ``grid``)."""
    return "design" in raw and "grid" not in raw


def _is_sizing_config(path: str) -> bool:
    raw = _read_config(path)
    return raw is not None and _is_sizing(raw)


def cmd_size(args) -> int:
    import dataclasses

    from .storage.sizing_file import SizingFileExists, check_output, read_sizing_file
    from .sizing.config import load_sizing
    from .sizing.driver import run_sizing
    from .sweep.spec import ConfigError

    if args.out is not None and not args.out.endswith((".h5", ".hdf5")):
        return _fail(f"--out: must end in .h5 or .hdf5, got {args.out!r}", EXIT_BAD_INPUT)
    try:
        spec = load_sizing(args.config)
    except ConfigError as err:
        return _fail(f"{args.config}: {err}", EXIT_BAD_INPUT)
    if args.check_grid is not None:
        if args.check_grid != 0 and args.check_grid < 3:
            return _fail(f"--check-grid: needs 0 or >= 3 points per design variable, got {args.check_grid}", EXIT_BAD_INPUT)
        spec = dataclasses.replace(spec, check={**spec.check, "grid": int(args.check_grid)})
    path = args.out or spec.output
    _check_paths(path, "--out" if args.out else f"{args.config}: output",
                 None if args.no_plots or not spec.plots else _plots_dir(path, args.plots), args.plots is not None)
    try:
        check_output(path, args.overwrite)
    except SizingFileExists as err:
        return _fail(str(err), EXIT_BAD_INPUT)
    try:
        report = run_sizing(spec, output=path, overwrite=args.overwrite, progress=None if args.quiet else sys.stderr)
    except SizingFileExists as err:
        return _fail(str(err), EXIT_BAD_INPUT)
    result = report.result
    print(f"wrote {report.path}: {'converged' if result.converged else 'NOT converged'} in {result.iterations} "
          f"iterations, {report.seconds:.1f} s")
    print(sizing_summary(read_sizing_file(report.path)))
    if not args.no_plots and spec.plots:
        from .plots.sizing import render_sizing

        stem = os.path.splitext(os.path.basename(report.path))[0]
        for written in render_sizing(read_sizing_file(report.path), spec.plots, _plots_dir(report.path, args.plots), stem=stem):
            print(f"wrote {written}")
    return EXIT_OK if result.converged else EXIT_FAILURE


def sizing_summary(record) -> str:
    """The optimum, its quantities (smooth and exact), and the checks, as lines of text."""
    s = record["sizing"]
    attrs = s["@attrs"]
    lines = [f"objective: minimise {attrs['objective']}"]
    for name in attrs["design_variables"]:
        lines.append(f"  {name:<24s} {float(s['initial'][name]):12.6g} -> {float(s['optimum'][name]):12.6g}")
    constraints = attrs.get("constraints") or {}
    used = [attrs["objective"], *[c for c in constraints if c != attrs["objective"]]]
    for name in used:
        exact = s["optimum"].get(name + "_exact")
        limit = f"  ({constraints[name][0]} {constraints[name][1]:g})" if name in constraints else ""
        lines.append(f"  {name:<24s} {float(s['optimum'][name]):12.6g} smooth"
                     + (f", {float(exact):.6g} exact" if exact is not None else "") + limit)
    check = s.get("check", {})
    exact = check.get("exact_threshold", {}).get("@attrs")
    if exact:
        # The optimiser's threshold is a smoothed-friction surrogate; this is the constraint with
        # exact stick-slip friction, which decides.
        lines.append(f"  exact friction: disturbance_threshold {exact['value']:.6g} (surrogate {exact['surrogate']:.6g}), "
                     f"{exact['ratio']:.4f} x the limit: {'holds' if exact['holds'] else 'VIOLATED'}"
                     + (f" after {len(exact['corrections'])} correction(s)" if exact.get("corrections") else ""))
    for name, c in (check.get("time_integration", {}).get("@attrs", {}).get("constraints") or {}).items():
        lines.append(f"  time integration: {name} {c['value']:.6g}, {c['ratio']:.4f} x the limit: "
                     f"{'holds' if c['holds'] else 'VIOLATED'}")
    grid = check.get("grid", {}).get("@attrs")
    if grid:
        lines.append(f"  brute-force grid: best feasible {grid['best']}, objective {grid['best_objective']:.6g} = "
                     f"{grid['ratio']:.5f} x the optimum (resolution {grid['resolution']:.2%}, {grid['better']} better)")
    return "\n".join(lines)


def cmd_validate(args) -> int:
    from .sweep.spec import ConfigError, load_spec

    if _is_sizing_config(args.config):
        from .sizing.config import load_sizing

        try:
            sizing = load_sizing(args.config)
        except ConfigError as err:
            return _fail(f"{args.config}: {err}", EXIT_BAD_INPUT)
        print(f"{args.config}: valid sizing file; minimise {sizing.objective} over {', '.join(sizing.names)}; "
              f"{len(sizing.speeds)} speeds; constraints {', '.join(sizing.constraints) or 'none'}; output {sizing.output}")
        return EXIT_OK
    try:
        spec = load_spec(args.config)
    except ConfigError as err:
        return _fail(f"{args.config}: {err}", EXIT_BAD_INPUT)
    from .storage import plural
    from .sweep.estimate import OutputTooLarge, plan_run

    # The size and time of a fresh run (overwrite=True: an existing output is not read), and the
    # refusal a run would give.
    plan = plan_run(spec, spec.output, overwrite=True)
    try:
        plan.check()
    except OutputTooLarge as err:
        return _fail(f"{args.config}: {err}", EXIT_BAD_INPUT)
    axes = ", ".join(f"{a.name}[{len(a.values)}]" for a in spec.axes)
    # One line (scripts read it): the estimates go at its end.
    print(f"{args.config}: valid; {plural(spec.n_points, 'point')} ({axes}); analyses {', '.join(spec.analyses)}; "
          f"output {spec.output}; {plural(plan.n_chunks, 'chunk')} of {plural(plan.chunk_size, 'point')}, "
          f"{plan.size_line()}; time {plan.time_text()}")
    return EXIT_OK


def cmd_info(args) -> int:
    from .storage import StorageError, describe

    if not os.path.exists(args.file):
        return _fail(f"{args.file}: no such file", EXIT_BAD_INPUT)
    from .storage.sizing_file import is_sizing_file, read_sizing_file

    if is_sizing_file(args.file):
        print(f"{args.file}: gr_jax sizing file")
        print(sizing_summary(read_sizing_file(args.file)))
        return EXIT_OK
    try:
        print(describe(args.file))
    except StorageError as err:
        return _fail(str(err), EXIT_BAD_INPUT)
    physical = _physical_mapping(args.file)
    if physical:
        print("model given in SI units (model.physical -> model):")
        print("\n".join(f"  {line}" for line in physical))
    return EXIT_OK


def _physical_mapping(path: str) -> list[str]:
    """The lines of ``physical.mapping_lines`` for a sweep file whose model was given in SI units
    (read from the config it stores); [] for any other file."""
    import h5py

    from .config_checks import ConfigError, read_yaml_mapping
    from .physical import mapping_lines

    try:
        with h5py.File(path, "r") as f:
            if f.attrs.get("model_input") != "physical":
                return []
            config = f.attrs["config"]
            axes = [(name[len("physical_axis_"):], str(f.attrs[name]), str(f.attrs[f"{name}_units"]),
                     str(f.attrs[f"{name}_values"])) for name in f.attrs
                    if name.startswith("physical_axis_") and not name.endswith(("_values", "_units"))]
        model = read_yaml_mapping(config if isinstance(config, str) else config.decode(), "a sweep file")["model"]
        lines = mapping_lines(model["physical"], blade_damper=model.get("blade_damper"))
        lines += [f"grid.{key} {values} {unit} -> the file's axis {target}" for target, key, unit, values in axes]
        return lines
    except (OSError, KeyError, TypeError, ValueError, ConfigError) as err:
        return [f"(the mapping cannot be shown: {err})"]


def cmd_plot(args) -> int:
    from .storage import warn_if_incomplete
    warn_if_incomplete(args.file)  # a partial sweep file: blank points, missing curves
    from .plots import PLOT_KINDS
    from .storage import StorageError

    if not os.path.exists(args.file):
        return _fail(f"{args.file}: no such file", EXIT_BAD_INPUT)
    if args.out is not None and (problem := _folder_problem(args.out, probe=False)):
        return _fail(f"--out: {problem}", EXIT_BAD_INPUT)
    from .storage.sizing_file import is_sizing_file, read_sizing_file

    if is_sizing_file(args.file):
        from .plots.sizing import SIZING_KINDS, render_sizing

        kinds = args.kind or list(SIZING_KINDS)
        for kind in kinds:
            if kind not in SIZING_KINDS:
                return _fail(f"--kind: unknown sizing plot {kind!r}; expected one of {', '.join(SIZING_KINDS)}", EXIT_BAD_INPUT)
        stem = os.path.splitext(os.path.basename(args.file))[0]
        for path in render_sizing(read_sizing_file(args.file), kinds, _plots_dir(args.file, args.out), stem=stem):
            print(f"wrote {path}")
        return EXIT_OK
    for kind in args.kind or ():
        if kind not in PLOT_KINDS:
            return _fail(f"--kind: unknown plot kind {kind!r}; expected one of {', '.join(PLOT_KINDS)}", EXIT_BAD_INPUT)
    try:
        paths = _draw(args.file, args.kind, _plots_dir(args.file, args.out))
    except StorageError as err:
        return _fail(str(err), EXIT_BAD_INPUT)
    except ValueError as err:
        return _fail(f"{args.file}: {err}", EXIT_BAD_INPUT)
    for path in paths:
        print(f"wrote {path}")
    return EXIT_OK


#: The package that holds the example sweep files: pyproject.toml maps it to the top-level
#: ``sweeps/`` folder of the source tree.
EXAMPLES_PACKAGE = "gr_jax.examples"


def example_files() -> dict[str, str]:
    """The example sweep and sizing files that come with gr_jax, and the damper tables (CSV) they
    read: {file name: path}, sorted."""
    import pathlib
    from importlib import resources

    try:
        root = resources.files(EXAMPLES_PACKAGE)
        entries = list(root.iterdir())
    except (ModuleNotFoundError, FileNotFoundError, NotADirectoryError):
        # gr_jax imported from a source tree (PYTHONPATH), or installed with pip install -e,
        # whose import hook does not find a folder-less subpackage of a regular package: the
        # folder that pyproject.toml packages, beside the gr_jax folder.
        folder = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "sweeps")
        entries = [pathlib.Path(folder, n) for n in os.listdir(folder)] if os.path.isdir(folder) else []
    files = {}
    for entry in entries:
        if entry.name.endswith((".yaml", ".csv")) and entry.is_file():
            files[entry.name] = os.fspath(entry)
    return dict(sorted(files.items()))


def _example_title(path: str) -> str:
    if path.endswith(".csv"):
        return "damper table (read by the sweep files that name it)"
    raw = _read_config(path)
    if raw is None:
        return ""
    title = raw.get("title") or ""
    kind = "sizing" if _is_sizing(raw) else "sweep"
    return f"{kind}: {title}" if title else kind


def cmd_examples(args) -> int:
    import shutil

    files = example_files()
    if not files:
        return _fail(f"no example files found (package {EXAMPLES_PACKAGE}); reinstall gr_jax", EXIT_FAILURE)
    if args.copy is None:
        if args.overwrite:
            return _fail("--overwrite: only with --copy DIR", EXIT_BAD_INPUT)
        width = max(len(name) for name in files)
        for name, path in files.items():
            print(f"{name:<{width}}  {_example_title(path)}")
        print(f"({len(files)} files in {os.path.dirname(next(iter(files.values())))}; "
              f"gr-jax examples --copy DIR copies them out, then: gr-jax run DIR/quickstart.yaml)")
        return EXIT_OK
    problem = _folder_problem(args.copy, probe=False)
    if problem:
        return _fail(f"--copy: {problem}", EXIT_BAD_INPUT)
    targets = {name: os.path.join(args.copy, name) for name in files}
    existing = [path for path in targets.values() if os.path.lexists(path)]
    if existing and not args.overwrite:
        more = f" and {len(existing) - 1} more" if len(existing) > 1 else ""
        return _fail(f"--copy: {existing[0]}{more} exist(s); nothing copied (--overwrite replaces them)", EXIT_BAD_INPUT)
    if any(os.path.isdir(path) for path in existing):
        folder = next(path for path in existing if os.path.isdir(path))
        return _fail(f"--copy: {folder} is a folder; nothing copied", EXIT_BAD_INPUT)
    try:
        os.makedirs(args.copy, exist_ok=True)
        for name, source in files.items():
            shutil.copyfile(source, targets[name])
    except OSError as err:
        return _fail(f"--copy: cannot copy into {args.copy} ({_os_reason(err)})", EXIT_FAILURE)
    for target in targets.values():
        print(f"wrote {target}")
    return EXIT_OK


def cmd_figures(args) -> int:
    from .sweep.runner import run_sweep
    from .sweep.spec import ConfigError, load_spec

    if args.sweeps is None:
        where = f"the example sweeps of gr_jax ({EXAMPLES_PACKAGE})"
        candidates = example_files()
    elif os.path.isdir(args.sweeps):
        where = args.sweeps
        candidates = {name: os.path.join(args.sweeps, name) for name in sorted(os.listdir(args.sweeps))}
    else:
        return _fail(f"--sweeps: {args.sweeps} is not a folder", EXIT_BAD_INPUT)
    files = [path for name, path in candidates.items()
             if name.startswith("fig") and name.endswith(".yaml") and os.path.isfile(path)]
    if args.only:
        files = [f for f in files if os.path.splitext(os.path.basename(f))[0] in args.only]
    if not files:
        return _fail(f"{where}: no figure sweeps (fig*.yaml) found; give --sweeps DIR", EXIT_BAD_INPUT)
    problem = _folder_problem(args.out, probe=True)
    if problem:
        return _fail(f"--out: {problem}", EXIT_BAD_INPUT)
    specs = []
    for path in files:
        try:
            specs.append((path, load_spec(path)))
        except ConfigError as err:
            return _fail(f"{path}: {err}", EXIT_BAD_INPUT)
    os.makedirs(args.out, exist_ok=True)
    for path, spec in specs:
        stem = os.path.splitext(os.path.basename(path))[0]
        h5_path = os.path.join(args.out, stem + ".h5")
        print(f"{stem}: {spec.title or path}")
        report = run_sweep(spec, output=h5_path, overwrite=True, progress=None)
        print(f"  {report.points} points in {report.run_seconds:.1f} s")
        for written in _draw(h5_path, spec.plots, args.out):
            print(f"  wrote {written}")
    return EXIT_OK


COMMANDS = {"run": cmd_run, "size": cmd_size, "validate": cmd_validate, "info": cmd_info, "plot": cmd_plot,
            "figures": cmd_figures, "examples": cmd_examples}
#: Commands that write a file chunk by chunk and resume where an interrupted run stopped.
RESUMABLE = ("run", "figures")


class _PipeSafeStream:
    """sys.stdout (or stderr) that stops writing, without raising, once its reader has gone (``| head``).

    The command goes on (the plots are still drawn); what it would have printed is dropped. As
    https://docs.python.org/3/library/signal.html#note-on-sigpipe recommends, standard output is
    then pointed at os.devnull, so that Python's own flush at exit raises nothing either, and
    SIGPIPE keeps Python's disposition (ignored: a closed pipe is an error, not a kill).
    """

    def __init__(self, stream):
        self._stream = stream
        self.closed_by_reader = False

    def write(self, text: str) -> int:
        if self.closed_by_reader:
            return len(text)
        try:
            return self._stream.write(text)
        except BrokenPipeError:
            self._reader_gone()
            return len(text)

    def flush(self) -> None:
        if self.closed_by_reader:
            return
        try:
            self._stream.flush()
        except BrokenPipeError:
            self._reader_gone()

    def _reader_gone(self) -> None:
        self.closed_by_reader = True
        try:
            fileno = self._stream.fileno()
        except (AttributeError, OSError, ValueError):
            return
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, fileno)
        os.close(devnull)

    def __getattr__(self, name):
        return getattr(self._stream, name)


def main(argv=None) -> int:
    """Run the ``gr-jax`` command line ``argv`` (default: ``sys.argv[1:]``); return its exit code.

    With ``argv`` None this process is the ``gr-jax`` program (the console script, ``python -m
    gr_jax.cli``) and is set up for sweeps first (``gr_jax.runtime.configure_for_sweeps``:
    equinox's NaN mode, XLA's CPU thread pool), before equinox or JAX's backends start. A call
    with a list (from Python, tests) leaves the process's environment as it is.
    """
    if argv is None:
        from .runtime import configure_for_sweeps

        configure_for_sweeps()
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return EXIT_BAD_INPUT
    stdout, stderr = sys.stdout, sys.stderr
    safe = sys.stdout = _PipeSafeStream(stdout)
    # The progress bar goes to stderr: `gr-jax run ... 2>&1 | head` closes it as well.
    sys.stderr = _PipeSafeStream(stderr)
    try:
        return COMMANDS[args.command](args)
    except BadInput as err:
        return _fail(str(err), EXIT_BAD_INPUT)
    except CommandFailed as err:
        return _fail(str(err), EXIT_FAILURE)
    except KeyboardInterrupt:
        again = "; rerun the same command to resume" if args.command in RESUMABLE else ""
        if getattr(sys.stderr, "isatty", lambda: False)():
            sys.stderr.write("\n")  # after a progress bar that ends in "\r"
        return _fail(f"interrupted{again}", EXIT_INTERRUPTED)
    except Exception as err:
        if os.environ.get(DEBUG_VARIABLE, "") not in ("", "0"):
            raise
        text = str(err).strip().splitlines()
        reason = f"{type(err).__name__}: {text[0]}" if text else type(err).__name__
        return _fail(f"{args.command}: unexpected error: {reason} (please report this; {DEBUG_VARIABLE}=1 shows "
                     f"the traceback)", EXIT_FAILURE)
    finally:
        sys.stdout, sys.stderr = stdout, stderr
        if safe.closed_by_reader is False:
            try:
                stdout.flush()
            except BrokenPipeError:
                safe._reader_gone()
            except (OSError, ValueError):
                pass


if __name__ == "__main__":
    sys.exit(main())
