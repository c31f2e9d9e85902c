"""Sweeps on a Dask cluster: each chunk is a task, workers compute, this process writes the file.

``run_sweep(spec, scheduler=ADDRESS)`` (``gr-jax run CONFIG --scheduler ADDRESS``) connects to a
running Dask scheduler, submits every unfinished chunk of the sweep file as one task and writes
each chunk's results as they arrive: the client is the only writer, the file has the layout of a
local run, and a run that stops (the client killed, the cluster gone) resumes like a local one.
The chunks of the stages after the grid (thresholds, branches, the boundary: ``sweep.stages``)
are tasks too (``compute_stage``), submitted once the grid's chunks are written.

A task carries the ``SweepSpec`` (pickled: a few kB) and the chunk's axis values, padded to the
chunk size as a local run pads them; a worker compiles the kernel once per process (keyed as a
local run keys it, and kept on disk in the persistent compilation cache) and returns the chunk's
results. Every point is therefore computed by the same compiled program as in a local run and
the files are equal.

Losing a worker is Dask's business: the scheduler runs the tasks of a worker that died on the
others (each task at most ``distributed.scheduler.allowed-failures`` times, 3 by default, before it
fails with ``KilledWorker``). A chunk is written once, when its first result reaches the client. A
chunk whose task fails is left unwritten and the others go on; the run then ends with
``ChunksFailed`` and a rerun computes only what is missing.

The workers are set up as the ``gr-jax`` command sets itself up (``gr_jax.runtime``:
``EQX_ON_ERROR=nan``, so a point that fails is recorded by its status; XLA's CPU pool of one
thread): ``connect`` registers the worker plugin ``SweepWorkerSetup`` with the scheduler, which
runs it on every worker, now and as they join; ``dask worker --preload gr_jax.runtime`` does the
same from the worker's side, for workers started before any client connects.
"""

from __future__ import annotations

import os
import re
import time
import uuid
from dataclasses import dataclass, field
from typing import Iterator

import numpy as np
from distributed import WorkerPlugin

from ..storage import plural

#: Seconds to wait for the scheduler before giving up.
CONNECT_TIMEOUT = 10.0


class SchedulerUnreachable(ConnectionError):
    """The scheduler given to ``--scheduler`` could not be reached (nothing was started)."""


class SchedulerFileMissing(SchedulerUnreachable):
    """``--scheduler`` names a scheduler file that does not exist (or is not a file)."""


class ChunksFailed(RuntimeError):
    """Some chunks failed on the cluster; the others are written and a rerun resumes the rest."""

    def __init__(self, path: str, failures: dict[int | str, str]):
        # failures: {grid chunk index: reason}, and {"<stage> chunk <i>": reason} for the stages
        self.path, self.failures = path, dict(failures)
        first = min(self.failures, key=lambda k: (0, k, "") if isinstance(k, int) else (1, 0, k))
        label = f"chunk {first}" if isinstance(first, int) else first
        count = plural(len(self.failures), "chunk")
        super().__init__(f"{path}: {count} failed on the cluster and {'was' if len(self.failures) == 1 else 'were'} not written "
                         f"({label}: {self.failures[first]}); the file keeps every other chunk, "
                         f"run again to compute the missing ones")


#: An address: ``scheme://...`` or ``host:port`` (``[v6 address]:port`` too).
_ADDRESS = re.compile(r"^([a-z][a-z0-9+.-]*://.*|\[[0-9a-fA-F:.]+\]:\d+|[A-Za-z0-9_.-]+:\d+)$")


def is_scheduler_file(scheduler: str) -> bool:
    """Whether ``--scheduler`` names a scheduler file rather than an address: a file that exists,
    or a name that is no address and looks like a path (a folder in it, or ``.json``: what
    ``dask scheduler --scheduler-file`` writes)."""
    if os.path.isfile(scheduler):
        return True
    name = scheduler.strip()
    if _ADDRESS.match(name):
        return False
    return os.sep in name or (os.altsep or os.sep) in name or name.lower().endswith(".json") or os.path.isdir(name)


def connect(scheduler):
    """A ``distributed.Client`` for ``scheduler`` and whether this call opened it; the workers
    of its cluster are set up for sweeps (``SweepWorkerSetup``).

    scheduler: an address (``tcp://host:8786``, ``host:8786``), the path of a scheduler file
    (``dask scheduler --scheduler-file``), or a ``distributed.Client`` (used as it is).
    Raises ``SchedulerFileMissing`` at once for a scheduler file that does not exist, and
    ``SchedulerUnreachable`` when no scheduler answers within ``CONNECT_TIMEOUT`` seconds.
    """
    from distributed import Client

    if isinstance(scheduler, Client):
        set_up_workers(scheduler)
        return scheduler, False
    if not isinstance(scheduler, str) or not scheduler.strip():
        raise SchedulerUnreachable(f"--scheduler: must be a scheduler address or scheduler file, got {scheduler!r}")
    if not is_scheduler_file(scheduler):
        where = {"address": scheduler.strip()}
    elif os.path.isfile(scheduler):
        where = {"scheduler_file": scheduler}
    else:
        # Dask would wait for the file to appear until the timeout: a file that is not there
        # now is a typo far more often than a scheduler still starting.
        what = "is a folder, not a scheduler file" if os.path.isdir(scheduler) else \
            "no such scheduler file (dask scheduler --scheduler-file PATH writes it)"
        raise SchedulerFileMissing(f"--scheduler {scheduler}: {what}")
    try:
        client = Client(**where, timeout=CONNECT_TIMEOUT, set_as_default=False)
    except (OSError, TimeoutError, ValueError, TypeError) as err:
        reason = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise SchedulerUnreachable(f"--scheduler {scheduler}: no Dask scheduler reached ({reason}; "
                                   f"waited up to {CONNECT_TIMEOUT:g} s)") from None
    try:
        set_up_workers(client)
    except BaseException:
        client.close()
        raise
    return client, True


class SweepWorkerSetup(WorkerPlugin):
    """A Dask worker plugin: ``gr_jax.runtime.configure_for_sweeps()`` in each worker process."""

    name = "gr-jax-sweep-setup"
    idempotent = True

    def setup(self, worker) -> None:
        from gr_jax.runtime import configure_for_sweeps

        configure_for_sweeps()


def set_up_workers(client) -> None:
    """Register ``SweepWorkerSetup`` with the client's scheduler: it runs on every worker now and
    on each worker that joins later, before the worker runs a task of this sweep."""
    # A worker plugin registered by a client is kept by the scheduler and set up on the workers
    # present and on every worker that connects afterwards (distributed's "Worker Lifecycle
    # Plugins", https://docs.dask.org/en/stable/customize-initialization.html, and
    # https://distributed.dask.org/en/stable/plugins.html). ``idempotent``: a second sweep on
    # the same cluster does not set them up again.
    client.register_plugin(SweepWorkerSetup(), name=SweepWorkerSetup.name)


def describe_cluster(client) -> str:
    """'tcp://...: 2 worker(s), 2 thread(s)' (the cluster as the scheduler sees it now)."""
    threads = client.nthreads()
    return f"{client.scheduler.address}: {len(threads)} worker(s), {sum(threads.values())} thread(s)"


# --------------------------------------------------------------------------------------------
# On the workers

def compute_chunk(spec, values: dict[str, np.ndarray], points: int) -> dict[str, np.ndarray]:
    """Run on a worker: the results of one chunk of ``spec`` (a ``SweepSpec``; its first
    ``points`` points), computed on the worker's first JAX device (start one worker per device:
    one thread each).

    values: {axis name: (chunk size,) axis values}, padded as the local runner pads them.
    """
    from .kernel import make_chunk_kernel, sweep_devices

    kernel = make_chunk_kernel(spec, sweep_devices(1))
    results = kernel(values)
    return {path: np.asarray(v)[:points] for path, v in results.items()}


def compute_stage(spec, stage: str, values: dict[str, np.ndarray], points: int) -> dict[str, np.ndarray]:
    """Run on a worker: the results of one chunk of the stage ``stage`` of ``spec`` (its first
    ``points`` work items; ``sweep.stages``), computed on the worker's default JAX device.

    values: {item name: (chunk size,) values}, padded as the local runner pads them.
    """
    from .stages import compute_stage_chunk, stage_of

    return compute_stage_chunk(stage_of(spec, stage), values, points)


def worker_error_mode() -> str:
    """Run on a worker: how equinox's runtime checks behave there (``EQX_ON_ERROR``)."""
    return os.environ.get("EQX_ON_ERROR", "raise")


# --------------------------------------------------------------------------------------------
# On the client


@dataclass
class ClusterRun:
    """The chunks of one sweep file submitted to a cluster, yielded as their results arrive."""

    client: object
    spec: object  # the SweepSpec, sent with every task
    stage: str | None = None  # a stage after the grid (sweep.stages); None: the grid's chunks
    failures: dict[int, str] = field(default_factory=dict)
    first_result_seconds: float = 0.0

    def chunks(self, chunk_values: dict[int, tuple[dict[str, np.ndarray], int]]) -> Iterator[tuple[int, dict]]:
        """Submit every chunk {index: (padded values, points)}; yield (index, results) as each
        finishes, in the order they finish. Failed chunks are recorded in ``failures``."""
        from distributed import as_completed

        token = uuid.uuid4().hex[:8]
        futures = {}
        for index, (values, points) in chunk_values.items():
            # The spec (a few kB) travels with each task: no task depends on data that a lost
            # worker could take with it.
            if self.stage is None:
                future = self.client.submit(compute_chunk, self.spec, values, points,
                                            key=f"gr-jax-chunk-{index}-{token}", pure=False)
            else:
                future = self.client.submit(compute_stage, self.spec, self.stage, values, points,
                                            key=f"gr-jax-{self.stage}-{index}-{token}", pure=False)
            futures[future.key] = (index, future)
        start = time.perf_counter()
        try:
            for future in as_completed([f for _, f in futures.values()], loop=self.client.loop):
                index, _ = futures.pop(future.key)
                if future.status == "finished":
                    try:
                        results = future.result()
                    except Exception as err:  # lost between finishing and arriving
                        self.failures[index] = _reason(err)
                        continue
                    if not self.first_result_seconds:
                        self.first_result_seconds = time.perf_counter() - start
                    yield index, results
                else:
                    self.failures[index] = _reason(future.exception()) if future.status == "error" else future.status
                future.release()
        finally:
            if futures:
                self.client.cancel([f for _, f in futures.values()])


def _reason(err) -> str:
    text = str(err).strip().splitlines()
    return f"{type(err).__name__}: {text[0]}" if text else type(err).__name__


__all__ = ["connect", "set_up_workers", "describe_cluster", "compute_chunk", "compute_stage", "ClusterRun", "ChunksFailed",
           "SchedulerUnreachable", "SchedulerFileMissing", "SweepWorkerSetup", "CONNECT_TIMEOUT"]
