"""Run a sweep into HDF5: its stages, each a set of work items computed in chunks and written
chunk by chunk.

The first stage is the grid: its chunks of points are computed by one compiled kernel
(``sweep.kernel``; a sweep without point analyses runs none and writes /map/regime = -1). The
stages after it (``sweep.stages``: the boundary, the thresholds, the branches) take their work
items from the spec and are written the same way under their own completion masks. Memory is
bounded by the chunk size, not by the grid. Each finished chunk is written and marked in its
mask, so a run that is killed resumes on the next ``run_sweep`` of the same config and
recomputes only the unfinished chunks (the chunking is stored in the file, so a resumed run
computes every chunk exactly as an uninterrupted run would).

The chunks run here (the grid's dealt out to the local JAX devices, ``kernel.ChunkKernel``), or
as tasks on a Dask cluster (``scheduler=``, ``sweep.cluster``); either way this process alone
writes the file.

Before anything is written the run is planned (``estimate.plan_run``: the file's size, the disk
space, the time) and refused when the file would not fit (``OutputTooLarge``). Then the run holds
the output's lock (``storage.OutputLock``) until it is done, so a second run on the same file
stops at once (``OutputBusy``) instead of replacing or interleaving with it. After the grid's
last chunk the stages run, then the groups written whole, and the end is recorded
(``/progress/post_done``); a rerun of a file whose stages were cut short computes only their
missing chunks, and a rerun of a complete file writes nothing at all.
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
from dataclasses import dataclass
from typing import TextIO

import numpy as np

from ..runtime import warn_if_unconfigured
from ..storage import ConfigMismatch, OutputLock, SweepFile, plural
from .boundaries import MAX_BANDS, boundary_curves
from .chunks import LocalChunks, chunk_values
from .estimate import OutputTooLarge, RunPlan, plan_run
from .files import file_attributes, open_sweep_file
from .groups import whole_groups
from .kernel import (
    concurrent_chunks,
    default_chunk_size,
    has_point_analyses,
    make_chunk_kernel,
    placeholder_chunk,
    sweep_devices,
)
from .spec import SweepSpec
from .stages import Stage, compute_stage_chunk, sweep_stages
from .thresholds import threshold_columns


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


def run_sweep(spec: SweepSpec, *, output: str | None = None, overwrite: bool = False,
              chunk_size: int | None = None, progress: TextIO | None = sys.stderr,
              devices: int | None = None, scheduler=None, force: bool = False,
              workers: int | None = None) -> RunReport:
    """Compute every unfinished chunk of the sweep and write it; then the stability boundaries.

    output: the HDF5 path (default: the spec's); overwrite: replace a file of another config;
    chunk_size: points per compiled call (default: the spec's run.chunk_size; where the spec
    gives none and the chunks run here on GPUs, ``kernel.GPU_CHUNK_SIZE``; a resumed file keeps
    its own); progress: stream for the progress bar (None: silent); devices: how many
    local JAX devices the chunks are dealt out to (default: all; not with a scheduler, where each
    worker computes on its first device); scheduler: a Dask scheduler address, scheduler file or
    ``distributed.Client``: the chunks run as tasks on that cluster (``sweep.cluster``). The
    scheduler is reached before the file is touched (``SchedulerUnreachable``); chunks that fail
    there are left unwritten and raise ``ChunksFailed`` once every other chunk is written.
    force: create a file above the spec's max_file_size. workers: how many worker processes
    compute the chunks on this machine (``sweep.local_workers``: started for this run through the
    Dask path, shut down when it ends, however it ends; the file is the same as with one).
    Default None, as 1: this process computes (a script that starts processes needs an
    ``if __name__ == "__main__":`` guard, and a library call should not take every core unasked);
    ``gr-jax run`` passes every core (``local_workers.available_cores``). A run with fewer than
    ``local_workers.MIN_CHUNKS`` chunks of work (grid or stage) left runs in this process
    whatever ``workers`` says; not with ``scheduler``, nor with ``devices`` above 1.

    Raises, before anything is written: ``OutputTooLarge`` (the file would not fit on the disk,
    or is above max_file_size without force), ``ConfigMismatch``, ``NotASweepFile``, and
    ``OutputBusy`` (another run holds the output's lock).
    """
    from . import cluster, local_workers

    if not (output or spec.output):
        raise ValueError("output: this spec names no output file; give run_sweep(spec, output=PATH), "
                         "or compute_sweep(spec) for the results in memory")
    if scheduler is not None and devices is not None:
        raise ValueError("devices: not with a scheduler (each Dask worker computes on its first device; "
                         "start one worker per device)")
    workers = 1 if workers is None else local_workers.check_workers(workers)
    if workers > 1 and scheduler is not None:
        raise ValueError(f"workers: not with a scheduler (the cluster's workers compute), got workers={workers}")
    if workers > 1 and devices is not None and devices > 1:
        raise ValueError(f"workers: not with devices={devices} (each worker process computes on one device; "
                         f"devices deals the chunks of this process out to its devices), got workers={workers}")
    device_list = sweep_devices(devices) if scheduler is None else None
    if chunk_size is None and device_list is not None:
        chunk_size = default_chunk_size(spec, device_list)
    plan_run(spec, output, overwrite=overwrite, chunk_size=chunk_size).check(force)
    if scheduler is None:
        warn_if_unconfigured(spec.analyses, "run_sweep")
    client, owned = cluster.connect(scheduler) if scheduler is not None else (None, False)
    try:
        return _run(spec, output, overwrite, chunk_size, progress, device_list, client, force, workers)
    finally:
        if owned:
            client.close()


def _run(spec, output, overwrite, chunk_size, progress, device_list, client, force, workers=1) -> RunReport:
    from . import cluster, local_workers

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
        if client is None and workers > 1:
            work = local_workers.work_chunks(spec, plan, chunk_size)
            if not local_workers.use_workers(workers, work):
                return _run_locked(spec, path, plan, progress, device_list, None, chunk_size,
                                   where=f"in this process ({plural(work, 'chunk')} of work: starting "
                                         f"{workers} worker processes would cost more than they save)")
            # Started under the lock, once the plan says there is work: a busy or complete file
            # starts no process. The workers are set up as on any cluster (cluster.connect).
            with local_workers.local_workers(workers) as local:
                cluster.connect(local)
                return _run_locked(spec, path, plan, progress, device_list, local, chunk_size,
                                   where=f"on {local_workers.describe_workers(local)}")
        return _run_locked(spec, path, plan, progress, device_list, client, chunk_size)


def _run_locked(spec, path, plan: RunPlan, progress, device_list, client, chunk_size, where: str | None = None) -> RunReport:
    from .cluster import ChunksFailed, ClusterRun, describe_cluster

    sweep_file, resumed = open_sweep_file(spec, path, overwrite=plan.creates, chunk_size=plan.chunk_size)
    failures: dict[int | str, str] = {}
    compile_seconds = 0.0
    with sweep_file:
        size = sweep_file.chunk_size
        pending = sweep_file.pending_chunks()
        total_chunks = sweep_file.n_chunks
        if where is not None:
            pass  # the caller's (local worker processes, or why not)
        elif client is not None:
            where = f"on the Dask cluster at {describe_cluster(client)}"
        else:
            at_once = concurrent_chunks(device_list)
            where = f"on {len(device_list)} {device_list[0].platform} devices" if len(device_list) > 1 else "in this process"
            if at_once < len(device_list):
                where += ", one chunk at a time (see sweep.kernel.concurrent_chunks)"
        if progress is not None and pending:
            state = f"resuming: {total_chunks - len(pending)} of {plural(total_chunks, 'chunk')} already done" \
                if resumed else f"{plural(spec.n_points, 'point')} in {plural(total_chunks, 'chunk')} of {size}"
            progress.write(f"{path}: {state}{' ' + where if where else ''}\n")
            for line in method_notes(spec):
                progress.write(f"{path}: {line}\n")
        t_start = time.perf_counter()
        if pending:
            bar = Progress(spec.n_points, sweep_file.points_done(), progress)
            remote = chunks = None
            if not has_point_analyses(spec):  # nothing per point: /map/regime = -1, no kernel
                chunks = ((index, placeholder_chunk(spec, chunk_values(sweep_file.axes, index, size)[1]))
                          for index in pending)
            elif client is not None:
                remote = ClusterRun(client, spec)
                chunks = remote.chunks({index: chunk_values(sweep_file.axes, index, size) for index in pending})
            else:
                chunks = LocalChunks(make_chunk_kernel(spec, device_list), pending,
                                     lambda index: chunk_values(sweep_file.axes, index, size))
            # closing: a run stopped here (Ctrl-C, a write that fails) cancels the cluster's
            # pending tasks now, while its client is still open.
            with _closing(chunks):
                for index, results in chunks:
                    sweep_file.write_chunk(index, results)
                    start, stop = sweep_file.chunk_bounds(index)
                    bar.update(stop - start)
            if remote is not None:
                failures, compile_seconds = dict(remote.failures), remote.first_result_seconds
            elif isinstance(chunks, LocalChunks):
                compile_seconds = chunks.first_seconds
        run_seconds = time.perf_counter() - t_start  # the grid's chunks (the stages after them not counted)
        if sweep_file.chunks_complete and not sweep_file.post_processed:
            failures.update(post_process(spec, sweep_file, client=client, chunk_size=chunk_size))
    if failures:
        raise ChunksFailed(path, failures)
    return RunReport(path=path, chunks_computed=len(pending), chunks_total=total_chunks, resumed=resumed,
                     compile_seconds=compile_seconds, run_seconds=run_seconds, points=spec.n_points)


def method_notes(spec: SweepSpec) -> list[str]:
    """What the log says about how a sweep computes its points beyond the usual: Floquet analysis
    for blades that differ, harmonic balance not applicable there, draws truncated at 0."""
    from .kernel import HB_NOT_APPLICABLE_MESSAGE

    notes = []
    if "linear" in spec.analyses and spec.linear_method == "floquet":
        notes.append(f"linear stability by Floquet analysis ({spec.floquet_reason})")
    if "hb" in spec.analyses and spec.dissimilar_blades:
        notes.append("hb: " + HB_NOT_APPLICABLE_MESSAGE)
    if spec.samples is not None:
        for d in spec.samples.distributions:
            mass = d.mass_inside()
            if d.auto_lower and mass < 1.0 - 1e-9:
                notes.append(f"samples: {d.target}'s {d.kind} distribution is truncated at 0 (it must stay "
                             f"positive): {100 * (1.0 - mass):.2g} % of its probability is cut off")
    return notes


@contextlib.contextmanager
def _closing(chunks):
    """Close the generator ``chunks`` (when it is one) as the block ends, however it ends."""
    try:
        yield chunks
    finally:
        close = getattr(chunks, "close", None)
        if close is not None:
            close()


def post_process(spec: SweepSpec, sweep_file: SweepFile, *, client=None, chunk_size: int | None = None) -> dict[str, str]:
    """Run every stage after the grid (``stages.sweep_stages``: boundary, thresholds, branches),
    each chunk by chunk into the file (``run_stage``), then write the groups written whole
    (``groups.whole_groups``: the history times; a Monte Carlo sweep's draws and summaries,
    ``sample_summary.sample_groups``; the map's boundaries, ``write_map_boundaries``) and record that all is there
    (``SweepFile.mark_post_processed``). A run killed before that leaves a file that says
    "post-processing pending", whose next run computes only the stage chunks not written.
    Returns the failed stage chunks on a cluster, {"<stage> chunk <i>": reason}; then nothing
    is marked and a rerun computes them."""
    failures: dict[str, str] = {}
    for stage in sweep_stages(spec):
        failures.update(run_stage(spec, stage, sweep_file, client=client, chunk_size=chunk_size))
    if failures:
        return failures
    from .sample_summary import sample_groups

    for group in whole_groups(spec) + sample_groups(spec, sweep_file.read_values):
        sweep_file.write_group(group.path, group.datasets, dataset_attrs=group.dataset_attrs, dims=group.dims,
                               attrs=group.attrs)
    if spec.boundaries:
        write_map_boundaries(spec, sweep_file)
    sweep_file.mark_post_processed()
    return failures


def write_map_boundaries(spec: SweepSpec, sweep_file: SweepFile) -> None:
    """Compute the boundaries of ``spec.boundaries`` from the grid's results in the file and
    write them, all at once, under /map/boundaries (``sweep.contours``): the group is replaced
    whole, so a rerun after a kill or a failure here leaves no part of an older write."""
    from .contours import GROUP, SOURCE_FIELDS, boundary_group_attrs, map_boundaries, polyline_groups

    fields = {path: values for path in SOURCE_FIELDS if (values := sweep_file.read_values(path)) is not None}
    lines = polyline_groups(spec, map_boundaries(spec, fields))
    sweep_file.write_polylines(GROUP, lines, attrs=boundary_group_attrs(spec))


def run_stage(spec: SweepSpec, stage: Stage, sweep_file: SweepFile, *, client=None,
              chunk_size: int | None = None) -> dict[str, str]:
    """Compute the unwritten chunks of ``stage`` (of ``spec``) and write each as it is done (the stage's
    datasets and mask are made first, ``SweepFile.begin_stage``; a file that has them keeps its
    chunking). The chunks run here in order, or as tasks on the Dask ``client``'s cluster.
    Returns the chunks that failed there, {"<stage> chunk <i>": reason}."""
    from .cluster import ClusterRun

    sweep_file.begin_stage(stage.name, group=stage.group, item_shape=stage.item_shape,
                           chunk_size=stage.size(chunk_size), fields=stage.fields, attrs=stage.attrs)
    size = sweep_file.stage_chunk_size(stage.name)
    pending = sweep_file.pending_stage_chunks(stage.name)
    if not pending:
        return {}
    work = {index: chunk_values(stage.items, index, size) for index in pending}
    if client is not None:
        remote = ClusterRun(client, spec, stage=stage.name)
        chunks = remote.chunks(work)
    else:
        remote = None
        chunks = ((index, compute_stage_chunk(stage, *work[index])) for index in pending)
    with _closing(chunks):
        for index, results in chunks:
            sweep_file.write_stage_chunk(stage.name, index, results)
    return {f"{stage.name} chunk {index}": reason for index, reason in (remote.failures if remote else {}).items()}


__all__ = ["run_sweep", "run_stage", "RunReport", "ConfigMismatch", "OutputTooLarge", "boundary_curves",
           "file_attributes", "open_sweep_file", "post_process", "threshold_columns", "MAX_BANDS"]
