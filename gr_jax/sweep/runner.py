"""Run a sweep: chunk the grid, compute each chunk with one compiled kernel, write it to HDF5.

Memory is bounded by the chunk size, not by the grid. Each finished chunk is written and marked
in the file's completion mask, so a run that is killed resumes on the next ``run_sweep`` of the
same config and recomputes only the unfinished chunks (the chunking is stored in the file, so a
resumed run computes every chunk exactly as an uninterrupted run would).

The chunks run here, dealt out to the local JAX devices (``kernel.ChunkKernel``), or as tasks on
a Dask cluster (``scheduler=``, ``sweep.cluster``); either way this process alone writes the file.

Before anything is written the run is planned (``estimate.plan_run``: the file's size, the disk
space, the time) and refused when the file would not fit (``OutputTooLarge``). Then the run holds
the output's lock (``storage.OutputLock``) until it is done, so a second run on the same file
stops at once (``OutputBusy``) instead of replacing or interleaving with it. After the last chunk
the post-processing groups are written and then recorded (``/progress/post_done``); a rerun of a
file whose post-processing was cut short does only that, and a rerun of a complete file writes
nothing at all.
"""

from __future__ import annotations

import os
import sys
import time
from collections import deque
from dataclasses import dataclass
from typing import TextIO

import jax
import jax.numpy as jnp
import numpy as np

from .. import __version__
from ..results import THRESHOLD
from ..analyses.linear import BandsOptions, unstable_bands
from ..parameters import PARAMETER_NAMES, TANG_DOWELL_1986_ASSUMED
from ..storage import ConfigMismatch, OutputLock, SweepFile, plural
from . import regimes
from .estimate import OutputTooLarge, RunPlan, plan_run
from .kernel import concurrent_chunks, history_times, make_chunk_kernel, pad_points, result_fields, sweep_devices
from .spec import SweepSpec

#: Most Omega bands kept per boundary curve.
MAX_BANDS = 4


@dataclass(frozen=True)
class RunReport:
    """What a run did: the file, how many chunks it computed now, and how long it took [s].
    already_complete: the file was complete before the run, which wrote nothing."""

    path: str
    chunks_computed: int
    chunks_total: int
    resumed: bool
    compile_seconds: float
    run_seconds: float
    points: int
    already_complete: bool = False


class Progress:
    """A one-line progress bar: points done, points per second, time left."""

    def __init__(self, total: int, done: int, stream: TextIO | None):
        self.total, self.done, self.stream = total, done, stream
        self.start = time.perf_counter()
        self.start_done = done
        self.tty = bool(stream is not None and hasattr(stream, "isatty") and stream.isatty())
        self.last_print = 0.0

    def update(self, points: int) -> None:
        self.done += points
        if self.stream is None:
            return
        now = time.perf_counter()
        if not self.tty and now - self.last_print < 2.0 and self.done < self.total:
            return
        self.last_print = now
        elapsed = max(now - self.start, 1e-9)
        rate = (self.done - self.start_done) / elapsed
        left = (self.total - self.done) / rate if rate > 0 else float("inf")
        width = 30
        filled = int(width * self.done / max(self.total, 1))
        line = (f"[{'#' * filled}{'.' * (width - filled)}] {self.done}/{plural(self.total, 'point')}  "
                f"{rate:,.1f} points/s  {_duration(left)} left")
        self.stream.write(("\r" + line) if self.tty else (line + "\n"))
        if self.tty and self.done >= self.total:
            self.stream.write("\n")
        self.stream.flush()


def _duration(seconds: float) -> str:
    if not np.isfinite(seconds):
        return "?"
    seconds = int(round(seconds))
    return f"{seconds // 3600}h{seconds % 3600 // 60:02d}m" if seconds >= 3600 else f"{seconds // 60}m{seconds % 60:02d}s"


def file_attributes(spec: SweepSpec) -> dict[str, str]:
    """Root attributes of a sweep file: version, title, structure and the preset's assumed values."""
    attrs = {"gr_jax_version": __version__, "title": spec.title, "preset": spec.preset}
    attrs.update({k: str(v) for k, v in spec.structure.items()})
    base = spec.base_params
    for name in PARAMETER_NAMES:
        value = np.asarray(getattr(base, name))
        attrs[f"param_{name}"] = str(value.tolist())
    for name, (value, why) in TANG_DOWELL_1986_ASSUMED.items():
        if spec.preset == "tang_dowell_1986":
            overridden = " (overridden by this config)" if name in spec.overrides or name in spec.axis_names else ""
            attrs[f"assumed_{name}"] = f"{value}: {why}{overridden}"
    return attrs


def open_sweep_file(spec: SweepSpec, path: str, *, overwrite: bool, chunk_size: int) -> tuple[SweepFile, bool]:
    """Create the sweep's file, or reopen it to resume. Returns (file, resumed).

    An existing file of the same config resumes (with its own chunk size); one written by a
    different config raises ``ConfigMismatch`` unless ``overwrite``. Nothing is changed on refusal.
    """
    if os.path.exists(path) and not overwrite:
        return SweepFile.open_for_resume(path, spec.content_hash()), True
    axes = {a.name: a.values for a in spec.axes}
    units = {a.name: a.units for a in spec.axes}
    f = SweepFile.create(path, axes=axes, axis_units=units, fields=result_fields(spec), chunk_size=chunk_size,
                         config_text=spec.text, config_hash=spec.content_hash(), attrs=file_attributes(spec),
                         overwrite=overwrite)
    return f, False


def run_sweep(spec: SweepSpec, *, output: str | None = None, overwrite: bool = False,
              chunk_size: int | None = None, progress: TextIO | None = sys.stderr,
              devices: int | None = None, scheduler=None, force: bool = False) -> RunReport:
    """Compute every unfinished chunk of the sweep and write it; then the stability boundaries.

    output: the HDF5 path (default: the spec's); overwrite: replace a file of another config;
    chunk_size: points per compiled call (default: the spec's run.chunk_size; a resumed file
    keeps its own); progress: stream for the progress bar (None: silent); devices: how many
    local JAX devices the chunks are dealt out to (default: all; not with a scheduler, where each
    worker computes on its first device); scheduler: a Dask scheduler address, scheduler file or
    ``distributed.Client``: the chunks run as tasks on that cluster (``sweep.cluster``). The
    scheduler is reached before the file is touched (``SchedulerUnreachable``); chunks that fail
    there are left unwritten and raise ``ChunksFailed`` once every other chunk is written.
    force: create a file above the spec's max_file_size.

    Raises, before anything is written: ``OutputTooLarge`` (the file would not fit on the disk,
    or is above max_file_size without force), ``ConfigMismatch``, ``NotASweepFile``, and
    ``OutputBusy`` (another run holds the output's lock).
    """
    from . import cluster

    if scheduler is not None and devices is not None:
        raise ValueError("devices: not with a scheduler (each Dask worker computes on its first device; "
                         "start one worker per device)")
    plan_run(spec, output, overwrite=overwrite, chunk_size=chunk_size).check(force)
    device_list = sweep_devices(devices) if scheduler is None else None
    client, owned = cluster.connect(scheduler) if scheduler is not None else (None, False)
    try:
        return _run(spec, output, overwrite, chunk_size, progress, device_list, client, force)
    finally:
        if owned:
            client.close()


def _run(spec, output, overwrite, chunk_size, progress, device_list, client, force) -> RunReport:
    path = output or spec.output
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with OutputLock(path):
        # Planned again under the lock: what another run did before it released the file counts.
        plan = plan_run(spec, output, overwrite=overwrite, chunk_size=chunk_size)
        plan.check(force)
        leftover = path + ".creating"
        if os.path.exists(leftover):  # a killed creation's; no other run can be making it now
            os.remove(leftover)
        if plan.state == "complete":
            return RunReport(path=path, chunks_computed=0, chunks_total=plan.n_chunks, resumed=True,
                             compile_seconds=0.0, run_seconds=0.0, points=plan.n_points, already_complete=True)
        return _run_locked(spec, path, plan, progress, device_list, client)


def _run_locked(spec, path, plan: RunPlan, progress, device_list, client) -> RunReport:
    from .cluster import ChunksFailed, ClusterRun, describe_cluster

    sweep_file, resumed = open_sweep_file(spec, path, overwrite=plan.creates, chunk_size=plan.chunk_size)
    failures: dict[int, str] = {}
    compile_seconds = 0.0
    with sweep_file:
        size = sweep_file.chunk_size
        pending = sweep_file.pending_chunks()
        total_chunks = sweep_file.n_chunks
        if client is not None:
            where = f"on the Dask cluster at {describe_cluster(client)}"
        else:
            at_once = concurrent_chunks(device_list)
            where = f"on {len(device_list)} {device_list[0].platform} devices" if len(device_list) > 1 else ""
            if at_once < len(device_list):
                where += ", one chunk at a time (see sweep.kernel.concurrent_chunks)"
        if progress is not None and pending:
            state = f"resuming: {total_chunks - len(pending)} of {plural(total_chunks, 'chunk')} already done" \
                if resumed else f"{plural(spec.n_points, 'point')} in {plural(total_chunks, 'chunk')} of {size}"
            progress.write(f"{path}: {state}{' ' + where if where else ''}\n")
        t_start = time.perf_counter()
        if pending:
            bar = Progress(spec.n_points, sweep_file.points_done(), progress)
            if client is not None:
                remote = ClusterRun(client, spec.text)
                chunks = remote.chunks({index: _chunk_values(sweep_file, index, size) for index in pending})
            else:
                chunks = LocalChunks(make_chunk_kernel(spec, device_list), sweep_file, pending, size)
            for index, results in chunks:
                sweep_file.write_chunk(index, results)
                start, stop = sweep_file.chunk_bounds(index)
                bar.update(stop - start)
            if client is not None:
                failures, compile_seconds = remote.failures, remote.first_result_seconds
            else:
                compile_seconds = chunks.first_seconds
        run_seconds = time.perf_counter() - t_start
        if sweep_file.chunks_complete and not sweep_file.post_processed:
            post_process(spec, sweep_file)
    if failures:
        raise ChunksFailed(path, failures)
    return RunReport(path=path, chunks_computed=len(pending), chunks_total=total_chunks, resumed=resumed,
                     compile_seconds=compile_seconds, run_seconds=run_seconds, points=spec.n_points)


def post_process(spec: SweepSpec, sweep_file: SweepFile) -> None:
    """Write every group computed after the chunks (boundaries, thresholds, branches, history
    times), then record that they are all there (``SweepFile.mark_post_processed``): a run killed
    before that leaves a file that says "post-processing pending", finished by the next run."""
    write_boundaries(spec, sweep_file)
    if "threshold" in spec.analyses:
        write_thresholds(spec, sweep_file)
    if "branches" in spec.analyses:
        from .branches import write_branches

        write_branches(spec, sweep_file)
    if "ode" in spec.analyses and "history" in spec.analyses["ode"]:
        sweep_file.write_group("ode/history", {"t": history_times(spec)},
                               dataset_attrs={"t": {"units": "s", "description": "times of the histories"}},
                               dims={"t": ("time",)})
    sweep_file.mark_post_processed()


def _chunk_values(sweep_file: SweepFile, index: int, size: int) -> tuple[dict[str, np.ndarray], int]:
    """The axis values of chunk ``index`` padded to the compiled size, and its number of points."""
    coords = sweep_file.chunk_coordinates(index)
    points = len(next(iter(coords.values())))
    return {name: pad_points(np.asarray(v, dtype=float), size) for name, v in coords.items()}, points


class LocalChunks:
    """(index, results) of each pending chunk, computed here, in order. The chunks are dealt out
    to the kernel's devices in turn, up to ``concurrent_chunks`` of them running at once
    (``ChunkKernel.dispatch`` returns before the chunk is done); as the oldest is read back the
    next one starts. ``first_seconds``: the first chunk's time (with its compilation, or its load
    from the cache)."""

    def __init__(self, kernel, sweep_file: SweepFile, pending: list[int], size: int):
        self.kernel, self.sweep_file, self.pending, self.size = kernel, sweep_file, pending, size
        self.at_once = concurrent_chunks(kernel.devices)
        self.first_seconds = 0.0

    def __iter__(self):
        devices = self.kernel.devices
        running: deque = deque()
        t0 = time.perf_counter()
        for count, index in enumerate(self.pending):
            values, points = _chunk_values(self.sweep_file, index, self.size)
            running.append((index, points, self.kernel.dispatch(values, devices[count % len(devices)])))
            if len(running) >= self.at_once:
                yield self._finish(running.popleft(), t0)
        while running:
            yield self._finish(running.popleft(), t0)

    def _finish(self, item, t0):
        index, points, pending_results = item
        results = jax.device_get(pending_results)
        if not self.first_seconds:
            self.first_seconds = time.perf_counter() - t0
        return index, {path: np.asarray(v)[:points] for path, v in results.items()}


def boundary_curves(spec: SweepSpec) -> dict[str, np.ndarray] | None:
    """Edges of the linearly unstable Omega band at each value of the map's other axis.

    For grids of one or two axes with Omega among them and the linear analysis requested: the
    band edges are refined by bisection on the multiblade growth rate to 1e-6 Hz within the
    grid's Omega range. Returns None where no such curve is defined.
    """
    if "linear" not in spec.analyses or "Omega" not in spec.axis_names or len(spec.axes) > 2:
        return None
    omega = next(a for a in spec.axes if a.name == "Omega").values
    if len(omega) < 2:
        return None
    others = [a for a in spec.axes if a.name != "Omega"]
    base = spec.base_params
    if others and others[0].name in PARAMETER_NAMES:
        other = others[0]
        batch = jax.vmap(lambda v: base.replace(**{other.name: v}))(jnp.asarray(other.values))
        bands = jax.vmap(lambda p: unstable_bands(p, omega.min(), omega.max(), options=BandsOptions(
            num=max(len(omega), 201), max_bands=MAX_BANDS)))(batch)
        values = other.values
    else:
        one = unstable_bands(base, omega.min(), omega.max(), options=BandsOptions(num=max(len(omega), 201),
                                                                                 max_bands=MAX_BANDS))
        n = len(others[0].values) if others else 1
        bands = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (n,) + x.shape), one)
        values = others[0].values if others else np.array([np.nan])
    edges = np.asarray(bands.edges)
    return {
        "axis": others[0].name if others else "",
        "values": np.asarray(values),
        "lower": edges[..., 0],
        "upper": edges[..., 1],
        "open_lower": np.asarray(bands.open_lower),
        "open_upper": np.asarray(bands.open_upper),
        "count": np.asarray(bands.count),
    }


def write_boundaries(spec: SweepSpec, sweep_file: SweepFile) -> None:
    """Store ``boundary_curves`` under /map/boundary (nothing for maps where none is defined)."""
    curves = boundary_curves(spec)
    if curves is None:
        return
    other = curves["axis"] or "point"
    dims2 = (other, "band")
    datasets = {k: curves[k] for k in ("lower", "upper", "open_lower", "open_upper", "count")}
    datasets = {k: (v.astype(np.uint8) if v.dtype == bool else v) for k, v in datasets.items()}
    attrs = {
        "lower": {"units": "Hz", "description": "lower edge of each linearly unstable Omega band (NaN: none)"},
        "upper": {"units": "Hz", "description": "upper edge of each linearly unstable Omega band (NaN: none)"},
        "open_lower": {"units": "1", "description": "1 where the band reaches the lowest Omega of the grid"},
        "open_upper": {"units": "1", "description": "1 where the band reaches the highest Omega of the grid"},
        "count": {"units": "1", "description": "number of unstable bands"},
    }
    dims = {k: dims2 for k in ("lower", "upper", "open_lower", "open_upper")}
    dims["count"] = (other,)
    sweep_file.write_group("map/boundary", datasets, dataset_attrs=attrs, dims=dims,
                           attrs={"axis": curves["axis"], "method": "bisection of the multiblade growth rate, xtol 1e-6 Hz",
                                  "regime_codes": " ".join(f"{i}={n}" for i, n in regimes.FLAGS)})


def threshold_columns(spec: SweepSpec) -> dict[str, np.ndarray]:
    """Disturbance thresholds per column: every combination of the grid axes but theta_x0.

    For each column, the smallest roll disturbance theta_x(0) that sends the rotor to the large
    limit cycle, by bisection on time integration (``analyses.thresholds.disturbance_threshold``,
    with the amplitude of the unstable cycle that the bracket's trajectories shadow), and the
    harmonic-balance threshold cycle; ``hb_applies`` where the two cycles agree within 10 %.
    """
    from ..analyses import thresholds as th

    settings = dict(spec.analyses["threshold"])
    columns = [a for a in spec.axes if a.name != "theta_x0"]
    grids = np.meshgrid(*[a.values for a in columns], indexing="ij") if columns else []
    flat = {a.name: g.reshape(-1) for a, g in zip(columns, grids)}
    n = len(next(iter(flat.values()))) if flat else 1
    params_names = [name for name in flat if name in PARAMETER_NAMES]
    base = spec.base_params
    if params_names:
        batch = jax.vmap(lambda v: base.replace(**{k: v[i] for i, k in enumerate(params_names)}))(
            jnp.stack([jnp.asarray(flat[k]) for k in params_names], axis=-1))
    else:
        batch = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (n,) + jnp.shape(x)), base)
    omega = jnp.asarray(flat["Omega"])
    options = th.THRESHOLD_OPTIONS
    replace = {k: settings.pop(k) for k in ("t_end", "sign_smoothing") if k in settings}
    if replace:
        import dataclasses
        fields = {f.name: getattr(options, f.name) for f in dataclasses.fields(options)}
        fields.update(replace)
        fields["window"] = min(fields["window"], fields["t_end"])
        options = type(options)(**fields)
    hb = th.hb_threshold(batch, omega)
    # 26 halvings narrow the bracket to ~1e-8 of the range: the trajectories from its two ends
    # then shadow the unstable cycle long enough to measure its amplitude (edge=True).
    settings.setdefault("n_bisect", 26)
    found = th.disturbance_threshold(batch, omega, options=th.ThresholdOptions(integration=options, edge=True, **settings),
                                     hb_result=hb)
    shape = tuple(len(a.values) for a in columns)
    hb_amp = np.where(np.asarray(hb.exists), np.asarray(hb.theta_x0), np.nan)
    edge = np.asarray(found.edge_amplitude)
    applies = np.isfinite(edge) & np.isfinite(hb_amp) & (np.abs(edge / hb_amp - 1.0) <= th.HB_AGREEMENT)
    return {
        "axes": [a.name for a in columns],
        "threshold": np.asarray(found.threshold).reshape(shape),
        "lower": np.asarray(found.lower).reshape(shape),
        "upper": np.asarray(found.upper).reshape(shape),
        "status": np.asarray(found.status).astype(np.int8).reshape(shape),
        "cycle_amplitude": edge.reshape(shape),
        "hb_threshold": hb_amp.reshape(shape),
        "hb_applies": applies.astype(np.uint8).reshape(shape),
    }


def write_thresholds(spec: SweepSpec, sweep_file: SweepFile) -> None:
    """Store ``threshold_columns`` under /threshold (dims: the grid axes but theta_x0)."""
    curves = threshold_columns(spec)
    dims = tuple(curves.pop("axes"))
    shape_name = spec.analyses["threshold"].get("shape", "roll")
    attrs = {
        "threshold": {"units": "rad", "description": f"smallest {shape_name} disturbance that reaches the large limit cycle (bisection on time integration; NaN: none in range)"},
        "lower": {"units": "rad", "description": "largest disturbance tried that did not reach the large cycle"},
        "upper": {"units": "rad", "description": "smallest disturbance tried that did"},
        "status": {"units": "1", "description": "outcome of the bisection",
                   "flag_values": np.asarray(THRESHOLD.flag_values, dtype=np.int64), "flag_meanings": THRESHOLD.flag_meanings},
        "cycle_amplitude": {"units": "rad", "description": "roll amplitude of the unstable cycle the trajectories at the bracket shadow (time integration)"},
        "hb_threshold": {"units": "rad", "description": "roll amplitude of the harmonic-balance threshold (unstable) limit cycle"},
        "hb_applies": {"units": "1", "description": "1 where the time-domain unstable cycle is within 10 % of the harmonic-balance one"},
    }
    sweep_file.write_group("threshold", curves, dataset_attrs=attrs, dims={k: dims for k in curves},
                           attrs={"shape": shape_name})


__all__ = ["run_sweep", "RunReport", "ConfigMismatch", "OutputTooLarge", "boundary_curves", "post_process",
           "threshold_columns"]
