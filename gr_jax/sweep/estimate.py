"""Before a run writes anything: what it will do, how large its file is, how long it takes, and
whether it may start.

``plan_run`` looks at the spec and at the output path read-only (it writes nothing, not even a
folder) and returns a ``RunPlan``: create, overwrite, resume, finish the post-processing, or
nothing to do (already complete); the number of points and chunks; the file's size in bytes,
computed from the result fields' shapes and dtypes (every trailing dimension: branch, blade,
history samples, ...) plus the axes, the mask and an allowance for HDF5 metadata and the
post-processing groups; the disk space it needs and the free space of the target folder; and
an estimate of the run time from a table of per-point costs by analysis measured on a CPU.
``RunPlan.check`` refuses a file that would not fit on the disk with a margin, or one above the
spec's ``max_file_size`` (unless forced), with ``OutputTooLarge``: one line giving the estimate.
"""

from __future__ import annotations

import math
import os
import shutil
from dataclasses import dataclass

import numpy as np

from ..storage import plural
from ..storage.hdf5 import ConfigMismatch, read_progress
from .spec import LYAPUNOV_DEFAULTS, SweepSpec

#: Free space kept on the disk beyond the file [bytes]: this, or DISK_MARGIN_FRACTION of the
#: file, whichever is larger.
DISK_MARGIN_BYTES = 64 * 2**20
DISK_MARGIN_FRACTION = 0.05
#: HDF5 metadata of a sweep file: a base (superblock, root attributes, groups) and each dataset's
#: object header, dimension-scale references and attributes [bytes]. Measured files of 4 to 30
#: datasets take 25 to 110 KB beyond their data; these bound them from above.
METADATA_BASE_BYTES = 64 * 2**10
METADATA_PER_DATASET_BYTES = 6 * 2**10

#: Seconds per grid point, by analysis, at its defaults, on one CPU device of a 2-core Intel Xeon
#: (jax 0.10, float64), HDF5 writes included; see ``seconds_per_point`` for how settings scale them.
#: linear: 33 us per point; with ``modes`` (every mode followed along the rotor speed,
#: ``linear_modes``, 512 steps) 370 us more (4096 speeds of the preset in one call, median of 3,
#: 11 us for the eigenvalues alone; HDF5 writes make up the rest of the 33).
#: hb: the whirl-frequency scan (method scan, the default) 14 us per point with the roll fuselage,
#: 75 us with roll and pitch (benchmarks/RESULTS.md, "Harmonic balance: every cycle": 10^6 points
#: in one process, HDF5 writes included); the seeded search (method seeds, and a nonlinear pitch
#: gear) 546 us per point (10 seed amplitudes of each of the 2 least-stable modes, 20 solves).
#: ode, rk4: 81 ns per constant step of one trajectory (RESULTS.md, "ODE sweep": 60000 steps in
#: 4.84 ms); adaptive (tsit5, dopri5, dopri8): 0.33 ms per simulated second at the default
#: tolerances (rtol 1e-8), measured on quickstart's ODE settings (hydraulic dampers, t_end 130 s,
#: 512 points): 41 ms per point in chunks of 64, 47 ms in chunks of 256, 96 ms in chunks of 8 (a
#: vmapped adaptive solve steps at the pace of its slowest trajectory, and a small chunk pays its
#: fixed costs over few points: ADAPTIVE_SMALL_CHUNK). The plain diffrax figure of RESULTS.md
#: (24 us per simulated second, smooth viscous-like dynamics at rtol 1e-7) is 14x too optimistic
#: for the engine's sweeps.
#: lyapunov: 184 ns per RK4 step of the state and its tangent (one 64-point chunk at the defaults,
#: 60000 steps: 11 ms per point).
LINEAR_SECONDS = 33e-6
#: linear by Floquet analysis (blades that differ, or N < 3): the fixed-step monodromy, 128 RK4
#: steps per period, 0.38 ms per rotor (vmapped batch of 1000, N = 3 roll, median of 5).
FLOQUET_SECONDS = 380e-6
MODES_SECONDS = 370e-6
HB_SECONDS = 546e-6
HB_SOLVES = 20
HB_SCAN_SECONDS = 14e-6
HB_SCAN_PITCH_SECONDS = 75e-6
RK4_STEP_SECONDS = 81e-9
LYAPUNOV_STEP_SECONDS = 184e-9
#: reduce: Omega: seconds per growth-rate evaluation (one eigenvalue problem of the coupled block)
#: inside the worst case over the range, measured through the sweep (benchmarks/worst_case_bench.py:
#: the preset, viscous, 200 x 200 points, 38 scan speeds, 100 evaluations per point: 23.1 s, median
#: of 3; HDF5 writes included).
WORST_EIG_SECONDS = 5.8e-6


def _reduced_seconds(spec: SweepSpec, hb_seconds: float | None) -> dict[str, float]:
    """Seconds per point of a sweep reduced over Omega: the linear worst case is the scan, the
    Coleman crossings and the golden-section steps of each refined maximum; the harmonic balance
    runs at every scan speed (and the worst linear one), then one Newton solve per golden step of
    each refined amplitude."""
    from ..analyses.worst_case import HB_RTOL, RTOL, golden_steps, scan_speeds

    speeds = scan_speeds(spec.reduced.values)
    pitch = spec.structure["fuselage"] == "roll_pitch"
    costs: dict[str, float] = {}
    if "linear" in spec.analyses:
        candidates = 3 if pitch else 2
        evaluations = speeds.size + (2 if pitch else 1) + candidates * (golden_steps(speeds, RTOL) + 2) + 1
        costs["linear"] = WORST_EIG_SECONDS * evaluations
    if hb_seconds is not None:
        amplitudes = 3 if pitch else 2
        solves = amplitudes * (golden_steps(speeds, HB_RTOL) + 2)
        costs["hb"] = hb_seconds * (speeds.size + ("linear" in spec.analyses)) + HB_SECONDS / HB_SOLVES * solves
    return costs
ADAPTIVE_SECONDS_PER_SIMULATED_SECOND = 0.33e-3
ADAPTIVE_RTOL = 1e-8
#: An adaptive ODE chunk of n points costs about (1 + ADAPTIVE_SMALL_CHUNK / n) times n points.
ADAPTIVE_SMALL_CHUNK = 8
#: Where the table comes from, for the messages.
COST_SOURCE = "from per-point costs measured on a 2-core Xeon CPU (gr_jax.sweep.estimate)"


class OutputTooLarge(ValueError):
    """The sweep's file would not fit on the disk, or is above ``max_file_size`` (not forced)."""


def _ode_seconds(ode: dict, chunk_size: int) -> float:
    """Seconds of one trajectory of ``analyses.ode`` (settings as validated by the spec) in
    chunks of `chunk_size` points."""
    t_end = float(ode.get("t_end", 130.0))
    if ode.get("method", "tsit5") == "rk4" or ode.get("dt") is not None:
        dt = float(ode.get("dt") or 0.01)
        seconds = RK4_STEP_SECONDS * t_end / dt
        if ode.get("precision") == "float32":
            seconds /= 3.0  # RESULTS.md, "float32": 3.00x float64
        return seconds
    # An adaptive step's count grows like rtol^(-1/5) for a fifth-order pair.
    rtol = float(ode.get("rtol") or 1e-8)
    small_chunk = 1 + ADAPTIVE_SMALL_CHUNK / max(int(chunk_size), 1)
    return ADAPTIVE_SECONDS_PER_SIMULATED_SECOND * t_end * (ADAPTIVE_RTOL / rtol) ** 0.2 * small_chunk


def _hb_seconds(spec: SweepSpec) -> float:
    """Seconds per point of harmonic balance: the scan's measured cost, or the seeded search's,
    which scales with its Newton solves (seed amplitudes x modes, 20 at the defaults)."""
    hb = spec.analyses["hb"]
    pitch = spec.structure["fuselage"] == "roll_pitch"
    pitch_gear = pitch and any(bool(np.any(np.asarray(getattr(spec.base_params, n)) != 0))
                               or n in spec.axis_names for n in ("m_hz", "m_dz"))
    # An elastomeric blade damper or a gear table takes the seeded search (the scan's reduction
    # does not cover them, analyses.harmonic_balance._search_plan).
    seeded_law = spec.base_params.blade_damper == "elastomeric" or spec.base_params.gear_table is not None
    if hb.get("method", "scan") == "scan" and not pitch_gear and not seeded_law:
        return HB_SCAN_PITCH_SECONDS if pitch else HB_SCAN_SECONDS
    solves = len(hb.get("seed_amplitudes", [None] * 10)) * int(hb.get("n_modes", 2))
    return HB_SECONDS * solves / HB_SOLVES


def seconds_per_point(spec: SweepSpec, chunk_size: int | None = None) -> dict[str, float]:
    """Estimated seconds per grid point of each analysis of the spec computed in the chunks
    (of `chunk_size` points; default the spec's run.chunk_size).

    hb: the scan's cost per point, or the seeded search's, with its Newton solves (``_hb_seconds``);
    ode with its simulated time (and step for rk4, tolerance for adaptive methods), twice with
    ``history`` (a second integration); lyapunov with its steps, (t_transient + t_record) / dt.
    A sweep reduced over Omega (``reduce``) pays its scan and refinement per point
    (``_reduced_seconds``). The stages after the grid (boundary, thresholds, branches) are not counted.
    """
    costs: dict[str, float] = {}
    analyses = spec.analyses
    if spec.reduced is not None:
        hb_seconds = _hb_seconds(spec) if "hb" in analyses else None
        return _reduced_seconds(spec, hb_seconds)
    if "linear" in analyses and spec.linear_method == "floquet":
        costs["linear"] = FLOQUET_SECONDS
    elif "linear" in analyses:
        costs["linear"] = LINEAR_SECONDS + (MODES_SECONDS if analyses["linear"].get("modes") else 0.0)
    if "hb" in analyses:
        costs["hb"] = _hb_seconds(spec)
    if "ode" in analyses:
        ode = analyses["ode"]
        costs["ode"] = _ode_seconds(ode, chunk_size or spec.chunk_size) * (2 if "history" in ode else 1)
    if "lyapunov" in analyses:
        settings = {**LYAPUNOV_DEFAULTS, **analyses["lyapunov"]}
        steps = (settings["t_transient"] + settings["t_record"]) / settings["dt"]
        costs["lyapunov"] = LYAPUNOV_STEP_SECONDS * steps
    return costs


def _post_processing_bytes(spec: SweepSpec) -> int:
    """An upper bound of the groups written after the chunks: boundary curves (per value of the
    other axis: 4 bands x 4 arrays), thresholds (per column: 7 arrays), branches (per column:
    up to max_points x 4 arrays), the history times."""
    lengths = [len(a.values) for a in spec.axes]
    columns = max(1, math.prod(lengths) // max(lengths[0] if spec.axes else 1, 1))
    total = 40 * 8 * columns
    if "threshold" in spec.analyses:
        total += 7 * 8 * columns
    if "branches" in spec.analyses:
        total += 4 * 8 * columns * int(spec.analyses["branches"].get("max_points", 2000))
    if "ode" in spec.analyses and "history" in spec.analyses["ode"]:
        total += 8 * int(spec.analyses["ode"]["history"])
    return total


def file_size(spec: SweepSpec, chunk_size: int) -> tuple[int, int]:
    """(whole file, result datasets) [bytes] of a new sweep file of `spec` in chunks of
    `chunk_size`: each result field is grid points x its trailing dimensions x its item size."""
    from .kernel import result_fields

    n_points = math.prod(len(a.values) for a in spec.axes)
    fields = result_fields(spec)
    results = sum(n_points * math.prod(int(s) for _, s in f.extra_dims) * f.storage_dtype.itemsize for f in fields)
    extra = {dim: int(size) for f in fields for dim, size in f.extra_dims}
    axes = 8 * (sum(len(a.values) for a in spec.axes) + sum(extra.values()))
    n_chunks = -(-n_points // chunk_size)
    n_datasets = len(fields) + len(spec.axes) + len(extra) + 3
    metadata = METADATA_BASE_BYTES + METADATA_PER_DATASET_BYTES * n_datasets + 2 * len(spec.text.encode())
    return results + axes + n_chunks + 1 + metadata + _post_processing_bytes(spec), results


def free_space(path: str) -> tuple[int, str]:
    """(free bytes, folder) for a file at `path`: the nearest existing folder above it (the
    target folder itself when it exists)."""
    folder = os.path.dirname(os.path.abspath(path))
    while not os.path.isdir(folder):
        parent = os.path.dirname(folder)
        if parent == folder:
            break
        folder = parent
    return shutil.disk_usage(folder).free, folder


def size_text(n_bytes: float) -> str:
    """A size in decimal units: '512 B', '31.2 kB', '1.20 GB', '12.0 TB'."""
    n = float(n_bytes)
    for unit in ("B", "kB", "MB", "GB", "TB", "PB"):
        if n < 1000 or unit == "PB":
            break
        n /= 1000
    if unit == "B":
        return f"{int(n)} B"
    return f"{n:.0f} {unit}" if n >= 99.95 else f"{n:.3g} {unit}"


def duration_text(seconds: float) -> str:
    """'< 1 s', '12 s', '3 min', '2.5 h', '4 days', '1.9 years'."""
    if seconds < 1:
        return "< 1 s"
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 90 * 60:
        return f"{seconds / 60:.0f} min"
    if seconds < 48 * 3600:
        return f"{seconds / 3600:.2g} h"
    if seconds < 730 * 86400:
        return f"{seconds / 86400:.0f} days"
    years = seconds / (365.25 * 86400)
    return f"{years:.1f} years" if years < 10 else f"{years:,.0f} years"


@dataclass(frozen=True)
class RunPlan:
    """What ``gr-jax run`` will do with an output path, before anything is written.

    Attributes:
        path: the HDF5 file.
        state: "create" (no file), "overwrite" (replace a file), "resume" (chunks pending),
            "post" (every chunk done, the post-processing pending) or "complete" (nothing to do).
        n_points, n_chunks, chunk_size: the grid and its chunking (the file's own when it exists).
        points_left, chunks_left: what is still to compute.
        file_bytes: the file's size [bytes] (estimated for a new file; the existing file's size).
        result_bytes: the result datasets' share of it [bytes] (new files; 0 otherwise).
        disk_needed: bytes the run still writes into new disk blocks (a new file: all of it; an
            existing, sparse file: what is not allocated yet).
        disk_free, folder: free bytes of the folder the file goes to.
        seconds: estimated time of the chunks still to compute [s] (COST_SOURCE).
        costs: seconds per point by analysis.
        max_file_size: the limit above which a new file needs ``force`` [bytes].
        notes: lines to show the user (the chunking or config text a resumed file keeps).
    """

    path: str
    state: str
    n_points: int
    n_chunks: int
    chunk_size: int
    points_left: int
    chunks_left: int
    file_bytes: int
    result_bytes: int
    disk_needed: int
    disk_free: int
    folder: str
    seconds: float
    costs: dict
    max_file_size: int
    notes: tuple[str, ...] = ()

    @property
    def creates(self) -> bool:
        return self.state in ("create", "overwrite")

    def time_text(self) -> str:
        """'~3 min (from per-point costs measured ...: linear 33 us, hb 546 us per point; ...)'."""
        parts = ", ".join(f"{name} {_cost_text(cost)}" for name, cost in self.costs.items())
        per_point = f": {parts} per point" if parts else ""
        approx = duration_text(self.seconds)
        approx = approx if approx.startswith("<") else "~" + approx
        return (f"{approx} ({COST_SOURCE}{per_point}; compilation and "
                f"post-processing not included)")

    def size_line(self) -> str:
        """The sizes in one line: '1.20 GB (1,200,150,000 bytes), 79.0 GB free in /tmp'."""
        return (f"file {size_text(self.file_bytes)} ({self.file_bytes:,} bytes), "
                f"{size_text(self.disk_free)} free in {self.folder}")

    def lines(self) -> list[str]:
        """What to print before the run: the work, the file's size, the time, the notes."""
        chunks = f"{plural(self.n_chunks, 'chunk')} of {plural(self.chunk_size, 'point')}"
        if self.state == "complete":
            return [f"{self.path} is already complete ({plural(self.n_points, 'point')} in {chunks}): "
                    "nothing to compute, the file is left as it is"]
        if self.state == "post":
            head = [f"{self.path}: every chunk is done ({plural(self.n_points, 'point')} in {chunks}); "
                    "finishing the post-processing only"]
        elif self.state == "resume":
            head = [f"{self.path}: resuming, {plural(self.points_left, 'point')} left of {self.n_points} in "
                    f"{self.chunks_left} of {chunks}; {self.size_line()}",
                    f"time {self.time_text()}"]
        else:
            verb = "replacing the file" if self.state == "overwrite" else "new file"
            head = [f"{self.path}: {verb}, {plural(self.n_points, 'point')} in {chunks}; {self.size_line()}",
                    f"time {self.time_text()}"]
        return head + list(self.notes)

    def check(self, force: bool = False) -> None:
        """Raise ``OutputTooLarge`` (one line) when the run would overfill the disk, or create a
        file above ``max_file_size`` without `force`."""
        margin = max(DISK_MARGIN_BYTES, int(DISK_MARGIN_FRACTION * self.disk_needed))
        if self.disk_needed and self.disk_needed + margin > self.disk_free:
            raise OutputTooLarge(
                f"{self.path}: the file would take {size_text(self.file_bytes)} ({self.file_bytes:,} bytes"
                f"{'' if self.creates else ', ' + f'{self.disk_needed:,} of them still to be written'}), "
                f"{self.folder} has {size_text(self.disk_free)} free (a margin of {size_text(margin)} is kept); "
                f"nothing written")
        if self.creates and self.file_bytes > self.max_file_size and not force:
            raise OutputTooLarge(
                f"{self.path}: the file would take {size_text(self.file_bytes)} ({self.file_bytes:,} bytes), "
                f"above max_file_size {size_text(self.max_file_size)}; raise max_file_size in the config or "
                f"pass --force ({self.size_line()}, time {self.time_text().split(' (')[0]}); nothing written")


def _cost_text(seconds: float) -> str:
    if seconds < 1e-3:
        return f"{seconds * 1e6:.3g} us"
    if seconds < 1:
        return f"{seconds * 1e3:.3g} ms"
    return f"{seconds:.3g} s"


def plan_run(spec: SweepSpec, output: str | None = None, *, overwrite: bool = False,
             chunk_size: int | None = None) -> RunPlan:
    """What a run of `spec` into `output` (default: the spec's) would do; reads the file, if
    any, read-only and writes nothing.

    chunk_size: the points per chunk asked for (default: the spec's run.chunk_size); a resumed
    file keeps its own (a note says so).

    Raises:
        ConfigMismatch: the file exists, was written by another config, and not `overwrite`.
        NotASweepFile: the path holds something that is not a gr_jax sweep file (not `overwrite`).
    """
    path = output or spec.output
    n_points = spec.n_points
    asked = int(chunk_size or spec.chunk_size)
    free, folder = free_space(path)
    common = dict(path=path, disk_free=free, folder=folder, max_file_size=int(spec.max_file_size))
    if os.path.exists(path) and not overwrite:
        stored = read_progress(path)
        costs = seconds_per_point(spec, stored.chunk_size)
        per_point = sum(costs.values())
        if stored.config_hash != spec.content_hash():
            raise ConfigMismatch(
                f"{path} was written by a different config (config_hash {stored.config_hash}, "
                f"this config {spec.content_hash()}); pass --overwrite to replace it")
        done = stored.chunk_done
        lengths = np.minimum(stored.chunk_size, stored.n_points - stored.chunk_size * np.arange(done.size))
        points_left = int(lengths[~done].sum())
        if points_left == 0:
            state = "complete" if stored.post_processed else "post"
        else:
            state = "resume"
        notes = []
        if state != "complete" and min(asked, n_points) != stored.chunk_size:
            source = f"--chunk-size {chunk_size}" if chunk_size else f"run.chunk_size {spec.chunk_size}"
            notes.append(f"{path}: the file's chunking is kept ({plural(stored.chunk_size, 'point')} per chunk), "
                         f"not {source}; --overwrite starts afresh with {plural(min(asked, n_points), 'point')} per chunk")
        differing = _non_result_differences(stored.config_text, spec.text)
        if differing is not None:
            notes.append(f"{path}: the config text stored in the file differs from this config {differing}, "
                         "none of which changes results; the file keeps its own text, this run's plots follow "
                         "this config")
        st = os.stat(path)
        allocated = getattr(st, "st_blocks", 0) * 512 or st.st_size
        return RunPlan(state=state, n_points=stored.n_points, n_chunks=done.size, chunk_size=stored.chunk_size,
                       points_left=points_left, chunks_left=int((~done).sum()), file_bytes=st.st_size,
                       result_bytes=0, disk_needed=max(0, st.st_size - allocated) if points_left else 0,
                       seconds=points_left * per_point, costs=costs, notes=tuple(notes), **common)
    size = min(asked, n_points)
    costs = seconds_per_point(spec, size)
    n_chunks = -(-n_points // size)
    total, results = file_size(spec, size)
    return RunPlan(state="overwrite" if os.path.exists(path) else "create", n_points=n_points, n_chunks=n_chunks,
                   chunk_size=size, points_left=n_points, chunks_left=n_chunks, file_bytes=total,
                   result_bytes=results, disk_needed=total, seconds=n_points * sum(costs.values()), costs=costs,
                   **common)


def _non_result_differences(stored_text: str, text: str) -> str | None:
    """None when the two config texts are the same; else where they differ: 'in title, plots'
    (the top-level keys whose values differ; the same hash guarantees those are outside the
    results: title, plots, output, run), or 'in comments or layout only'."""
    if stored_text == text:
        return None
    import yaml

    try:
        old, new = yaml.safe_load(stored_text) or {}, yaml.safe_load(text) or {}
    except yaml.YAMLError:
        return "in its text"
    if not isinstance(old, dict) or not isinstance(new, dict):
        return "in its text"
    keys = [k for k in dict.fromkeys([*old, *new]) if old.get(k) != new.get(k)]
    return f"in {', '.join(map(str, keys))}" if keys else "in comments or layout only"
