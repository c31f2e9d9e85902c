"""HDF5 sweep files: preallocated N-D result datasets over a parameter grid, written chunk by chunk.

Layout (the names are a contract with users):

``/`` (root attributes)
    ``gr_jax_version``, ``config`` (the YAML text), ``config_hash``, ``created`` (ISO 8601, UTC),
    ``gr_jax_format`` (``"gr_jax.sweep"``) and ``gr_jax_format_version``, plus every item of the
    ``attrs`` given at creation (for instance the preset's assumed values).
``/axes/<name>``
    One 1-D dataset per grid axis (attribute ``units``), an HDF5 dimension scale attached to the
    leading dimensions of every result dataset; the grid is the cartesian product of the axes in
    the order of the ``/axes`` attribute ``grid_axes`` (C order: the first axis varies slowest).
    Each trailing extra dimension of a result (``branch``, ``blade``, ...) has an index scale
    ``/axes/<dim>`` = 0..size-1 too; the attribute ``extra_dims`` lists them.
``/<analysis>/<name>`` (or deeper: ``/ode/history/theta_x``)
    Result datasets such as ``/linear/growth_rate`` of shape ``grid_shape + extra dims``, with
    attributes ``units``, ``description``, ``long_name`` and ``fill_value``. Booleans are stored
    as ``uint8``. Each result group also holds soft links ``/<analysis>/<axis> -> /axes/<axis>``
    (see ``_link_scales`` for why). Integer codes carry CF ``flag_values`` and ``flag_meanings``
    (see ``flag_attrs``). A result group may carry attributes of its own, given at creation
    (``group_attrs``): a sweep's ``/ode`` and ``/lyapunov`` say which friction model their time
    integration used, ``friction`` = ``stick_slip`` (with ``stick_band`` [rad/s]), ``smoothed``
    (with ``sign_smoothing`` [rad/s]) or ``none``; files written before these attributes have
    none. (The time-integrated datasets of ``/threshold`` carry the same attributes.)
``/map/boundary``, ``/threshold``, ``/branches``
    Stage datasets (``SweepFile.begin_stage``): over the work items of a stage after the grid
    (values of an axis, columns of several), allocated when the stage begins and written chunk
    by chunk (``write_stage_chunk``), with the attributes the stage declares (``units``,
    ``description``) and the group's own attributes.
``/ode/history/t``, ...
    Free-form datasets written after the sweep by ``SweepFile.write_group`` (with ``units``).
``/progress/chunk_done``
    Completion mask, one ``uint8`` per chunk (1 = written); attributes ``chunk_size``,
    ``n_points``, ``n_chunks``. Chunk ``i`` covers the flat (C-order) grid indices
    ``[i * chunk_size, min((i + 1) * chunk_size, n_points))``.
``/progress/stage_<name>``
    Completion mask of stage ``<name>`` (``boundary``, ``threshold``, ``branches``), one ``uint8``
    per chunk of its work items; attributes ``group`` (where its datasets are), ``chunk_size``,
    ``n_items``, ``item_shape`` and ``fields`` / ``fills`` (JSON: its datasets and the values
    ``read_sweep`` shows for unfinished items). Chunk ``i`` covers the flat (C-order) item
    indices ``[i * chunk_size, min((i + 1) * chunk_size, n_items))``. (Format version 3; version 2
    files wrote these groups whole after the chunks and have no stage masks.)
``/progress/post_done``
    One ``uint8`` (shape (1,)): 1 once every step after the grid's chunks (every stage, and the
    groups written whole such as ``/ode/history/t``) is written, set last
    (``SweepFile.mark_post_processed``). A file is complete when every chunk is done and this is
    1. (Format version 1 files have no such dataset; their chunks' completion stands for both.)

Which points hold results: only the completion mask says. Result datasets are allocated at
creation but nothing is written into them then (fill time "never"), so creating a file of any
size takes a fraction of a second and, on file systems with sparse files (Linux: ext4, xfs,
tmpfs, ...), no disk space until the chunks are written. Points of unfinished chunks therefore
hold whatever the file has there: zero bytes in a new file (a partly written chunk may hold some
of its values). ``read_sweep`` (and so ``SweepData``, the plots and ``gr-jax info``) replaces the
points of unfinished chunks by each field's fill value (NaN for floats, -1 for signed integers,
255 for unsigned integers and bools; the ``fill_value`` attribute), so they read as before.
Users of h5py, h5netcdf or xarray who read a file that is not complete see those raw bytes
(0.0, 0) at the unfinished points (xarray's masking of ``_FillValue`` does not catch them): mask
with ``/progress/chunk_done``, or read with ``read_sweep``. A complete file holds results at
every point.

Crash safety (a run killed with SIGKILL at any moment leaves a file that opens and resumes):

* The file is built under a temporary name and renamed into place only when complete, so the
  target path holds either the old file, or nothing, or a complete new layout. (A temporary
  "<path>.creating" left by a killed creation is removed by the next run on the path.)
* Every dataset is contiguous and allocated at creation (``ALLOC_TIME_EARLY``): its storage has
  its place in the file from the start, so writing results afterwards changes raw data bytes
  only and never HDF5 metadata, and a write cut short cannot corrupt the structure of the file.
  (The test suite checks that writing a chunk leaves every byte outside the datasets' storage
  unchanged.) The small datasets (axes, mask, ``post_done``) have their values written at
  creation; the result datasets do not (see above): allocation without a fill write is what
  makes creation cheap, and it changes nothing of the metadata argument.
* ``write_chunk`` writes a chunk's data, flushes, then sets its mask entry and flushes again.
  A kill leaves at worst a chunk whose data is partly written and whose mask is unset; it is
  recomputed on resume. Resuming changes no metadata either (the hash is checked read-only).
* No ``libver='latest'``/SWMR: their superblock status flag makes a crashed file refuse to open.
  With the default (superblock v0) HDF5 also sets a "file open for writing" flag byte while the
  file is open r+, but ignores it when opening: a killed writer's file opens normally.

Free-form writes (``write_group``, ``set_attrs``) and the start of a stage (``begin_stage``)
create HDF5 objects and so change metadata; they are meant for after the grid's chunks are
complete. Writing a group again replaces the previous version, and a stage begun again without
its mask (made last) replaces its datasets, so a step cut short can rerun
(``/progress/post_done`` is still 0 then, written only after them, as raw data). A stage's chunks
are raw data writes like the grid's: data, flush, mask entry, flush.
Flushing hands the data to the operating system, which survives the death of the process (not a
power cut: no fsync).

One writer at a time: a run holds an exclusive advisory lock (``OutputLock``: ``flock`` on the
sidecar file "<path>.lock", which holds the writer's pid) from before it writes anything until
it is done; the operating system releases it when the process dies, so a killed run never blocks
the next one. Readers open the file read-only without HDF5's own file lock (``locking=False``),
so ``gr-jax info`` can watch a file while a run writes it (``writer_pid`` says whether one does):
during the chunks the metadata does not change, so what it reads is consistent. The writer opens
it without HDF5's lock too (HDF5 refuses two opens of a file in one process with different
locking settings); the ``OutputLock`` is what keeps a second gr_jax run out.
"""

from __future__ import annotations

import dataclasses
import datetime
import errno
import json
import math
import os
import sys
import time
from collections.abc import Mapping, Sequence
from typing import Any

import h5py
import numpy as np

try:
    import fcntl
except ImportError:  # not POSIX (Windows): OutputLock then locks nothing
    fcntl = None

__all__ = [
    "ConfigMismatch",
    "NotASweepFile",
    "OutputBusy",
    "OutputLock",
    "ResultField",
    "StageField",
    "StorageError",
    "StoredSweep",
    "SweepFile",
    "SweepFileExists",
    "completion_warning",
    "describe",
    "flag_attrs",
    "plural",
    "read_progress",
    "read_sweep",
    "warn_if_incomplete",
    "writer_pid",
]

FORMAT_NAME = "gr_jax.sweep"
#: 2: result datasets are not filled at creation (the mask says which points hold results) and
#: /progress/post_done records the post-processing. 3: the stages after the grid chunks (the
#: boundary, thresholds, branches) are written chunk by chunk with their own completion masks
#: /progress/stage_<name>. Version 2 files read as before; a run that finishes one adds the masks.
FORMAT_VERSION = 3
_RESERVED_ROOT_ATTRS = (
    "gr_jax_version",
    "config",
    "config_hash",
    "created",
    "gr_jax_format",
    "gr_jax_format_version",
)
# h5netcdf/netCDF-4 convention for a dimension that has no coordinate variable: the scale's NAME
# starts with this text, and xarray then shows the dimension without coordinates.
_NOT_A_VARIABLE = "This is a netCDF dimension but not a netCDF variable."


class StorageError(Exception):
    """Base class of the errors of the sweep-file layer."""


class NotASweepFile(StorageError):
    """The file does not exist as HDF5, or is HDF5 but not a gr_jax sweep file."""


class ConfigMismatch(StorageError):
    """The file was written by a different sweep configuration (its ``config_hash`` differs)."""


class SweepFileExists(StorageError, FileExistsError):
    """``SweepFile.create`` found a file at the path and ``overwrite`` was not given."""


class OutputBusy(StorageError):
    """Another run holds the output's lock (``OutputLock``): it is writing that file now."""


def plural(n: int, noun: str) -> str:
    """'1 point', '2 points', '0 points' (and 'chunk', 'branch' -> 'branches')."""
    n = int(n)
    if n == 1:
        return f"1 {noun}"
    return f"{n} {noun}{'es' if noun.endswith(('s', 'sh', 'ch', 'x')) else 's'}"


@dataclasses.dataclass(frozen=True)
class ResultField:
    """Description of one result dataset over the grid.

    Attributes:
        path: "<analysis>/<name>", e.g. "linear/growth_rate", "hb/theta_x0", "map/regime".
        dtype: numpy dtype of the values; bool is stored as uint8.
        extra_dims: trailing dimensions after the grid axes, as (name, size) pairs,
            e.g. (("branch", 4),) or (("blade", 3),). Each gets an index scale /axes/<name>.
        units: units attribute ("Hz", "rad", "1" for dimensionless).
        description: one sentence; also the CF ``long_name`` unless ``attrs`` gives one.
        fill: value of points not computed yet. None means NaN for floats, -1 for signed
            integers and the maximum for unsigned integers and bools (255).
        attrs: further attributes written at creation, e.g. ``flag_attrs(...)`` for codes.
    """

    path: str
    dtype: Any = np.float64
    extra_dims: tuple[tuple[str, int], ...] = ()
    units: str = "1"
    description: str = ""
    fill: Any = None
    attrs: Mapping[str, Any] = dataclasses.field(default_factory=dict)

    @property
    def storage_dtype(self) -> np.dtype:
        dtype = np.dtype(self.dtype)
        return np.dtype(np.uint8) if dtype == np.bool_ else dtype

    def dataset_attrs(self) -> dict[str, Any]:
        """The attributes of the field's dataset: units, description, long_name, fill_value
        (gr_jax_dtype "bool" for booleans), then ``attrs``."""
        out: dict[str, Any] = {"units": self.units, "description": self.description,
                               "long_name": self.description or self.path, "fill_value": self.fill_value}
        if np.dtype(self.dtype) == np.bool_:
            out["gr_jax_dtype"] = "bool"
        out.update(self.attrs)
        return out

    @property
    def fill_value(self):
        return _fill_value(self.storage_dtype, self.fill, f"ResultField {self.path!r}")


def _fill_value(dtype: np.dtype, fill, what: str):
    """`fill` in `dtype`; None: NaN for floats, -1 for signed and the maximum for unsigned integers."""
    if fill is not None:
        return dtype.type(fill)
    if np.issubdtype(dtype, np.inexact):
        return dtype.type(np.nan)
    if np.issubdtype(dtype, np.signedinteger):
        return dtype.type(-1)
    if np.issubdtype(dtype, np.unsignedinteger):
        return dtype.type(np.iinfo(dtype).max)
    raise ValueError(f"{what}: unsupported dtype {dtype}")


@dataclasses.dataclass(frozen=True)
class StageField:
    """One dataset of a stage (``SweepFile.begin_stage``), written chunk by chunk over the stage's
    work items.

    Attributes:
        name: the dataset's name in the stage's group ("threshold" in /threshold).
        dtype: numpy dtype of the values; bool is stored as uint8.
        dims: dimension names: one per work-item dimension, then one per trailing dimension. A
            grid axis of the same size is attached as its coordinates; another name becomes a
            dimension of the group without coordinates (as ``write_group`` does).
        trailing: sizes of the trailing dimensions (("band", 4) -> (4,)).
        attrs: the dataset's attributes, written as given (``units`` required).
        fill: value of items not computed yet (None: NaN, -1 or the unsigned maximum by dtype).
    """

    name: str
    dtype: Any
    dims: tuple[str, ...]
    trailing: tuple[int, ...] = ()
    attrs: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    fill: Any = None

    @property
    def storage_dtype(self) -> np.dtype:
        dtype = np.dtype(self.dtype)
        return np.dtype(np.uint8) if dtype == np.bool_ else dtype

    @property
    def fill_value(self):
        return _fill_value(self.storage_dtype, self.fill, f"StageField {self.name!r}")


#: Prefix of a stage's completion mask in /progress: /progress/stage_<name>.
STAGE_PREFIX = "stage_"


def flag_attrs(meanings: Mapping[str, int]) -> dict[str, Any]:
    """CF attributes for integer codes: ``{"stable": 0, "limit_cycle": 1}`` ->
    ``{"flag_values": array([0, 1]), "flag_meanings": "stable limit_cycle"}``."""
    for name in meanings:
        if not name or any(c.isspace() for c in name):
            raise ValueError(f"flag meaning {name!r}: must be a non-empty word without spaces")
    return {
        "flag_values": np.asarray(list(meanings.values()), dtype=np.int64),
        "flag_meanings": " ".join(meanings),
    }


def _extra_dim_names(fields: Sequence[ResultField]) -> set[str]:
    return {dim for field in fields for dim, _ in field.extra_dims}


def _points_done(chunk_done: np.ndarray, chunk_size: int, n_points: int) -> int:
    lengths = np.minimum(chunk_size, n_points - chunk_size * np.arange(len(chunk_done)))
    return int(lengths[np.asarray(chunk_done, bool)].sum())


def _write_flat_range(dset, array: np.ndarray, start: int, stop: int, shape: tuple[int, ...]) -> None:
    """Write ``array`` (stop - start, *trailing) to the flat C-order items [start, stop) of a
    dataset whose leading dimensions are ``shape`` (its trailing dimensions follow), one
    hyperslab per block of ``_flat_range_blocks``."""
    trailing = dset.shape[len(shape):]
    offset = 0
    for starts, counts in _flat_range_blocks(start, stop, shape):
        size = math.prod(counts)
        region = tuple(slice(s, s + c) for s, c in zip(starts, counts))
        dset[region] = array[offset:offset + size].reshape(*counts, *trailing)
        offset += size


def _flat_range_blocks(start: int, stop: int, shape: tuple[int, ...]):
    """Hyperslabs (starts, counts) covering the flat C-order indices [start, stop) of `shape`,
    in order: at most 2 * len(shape) - 1 blocks (a partial head row, full rows, a partial tail)."""
    if start >= stop:
        return []
    if len(shape) == 1:
        return [((start,), (stop - start,))]
    inner = math.prod(shape[1:])
    first, last = start // inner, (stop - 1) // inner
    if first == last:
        return [
            ((first, *s), (1, *c))
            for s, c in _flat_range_blocks(start - first * inner, stop - first * inner, shape[1:])
        ]
    blocks = []
    full_begin = first
    if start % inner:
        blocks += [((first, *s), (1, *c)) for s, c in _flat_range_blocks(start % inner, inner, shape[1:])]
        full_begin = first + 1
    full_end = stop // inner
    if full_end > full_begin:
        blocks.append(((full_begin,) + (0,) * (len(shape) - 1), (full_end - full_begin, *shape[1:])))
    if stop % inner:
        blocks += [((full_end, *s), (1, *c)) for s, c in _flat_range_blocks(0, stop % inner, shape[1:])]
    return blocks


def _attr_str(value) -> str:
    return value.decode() if isinstance(value, bytes) else str(value)


def _new_dataset(group: h5py.Group, name: str, shape, dtype, fill, *, write_fill: bool = True) -> h5py.Dataset:
    """A contiguous dataset allocated at creation, so later writes touch raw data only.

    write_fill: write `fill` into the storage now (fill time "alloc"); False leaves the storage
    unwritten (fill time "never": no bytes written, a sparse region of the file), for the result
    datasets, whose unfinished points the completion mask identifies. `fill` is recorded as the
    dataset's HDF5 fill value either way."""
    dcpl = h5py.h5p.create(h5py.h5p.DATASET_CREATE)
    dcpl.set_alloc_time(h5py.h5d.ALLOC_TIME_EARLY)
    return group.create_dataset(
        name, shape=shape, dtype=dtype, fillvalue=fill, fill_time="alloc" if write_fill else "never", dcpl=dcpl
    )


def _not_a_variable_dim(group: h5py.Group, name: str, size: int) -> h5py.Dataset:
    dset = _new_dataset(group, name, (size,), np.float32, 0.0)
    dset.make_scale(f"{_NOT_A_VARIABLE}{size:10d}")
    return dset


def _link_scales(group: h5py.Group, scales: Sequence[h5py.Dataset]) -> None:
    """Make the /axes scales visible from `group` as soft links of the same name.

    Why (checked with h5netcdf 1.8 and xarray 2026.9): h5netcdf names a dimension after the last
    path component of the scale that DIMENSION_LIST references (here /axes/Omega -> "Omega"),
    then looks that name up among the dimension scales of the variable's own group and its
    parents only, netCDF-style. A scale in the sibling group /axes is not found, and
    ``xr.open_dataset(path, engine="h5netcdf", group="linear")`` fails with KeyError 'Omega'.
    Copies (or links) at the root make the dimension names resolve, but open_dataset of a group
    does not inherit the parent's coordinate variables, so the dims come without coordinates.
    A soft link /linear/Omega -> /axes/Omega in each result group gives labelled dims and
    coordinates for open_dataset(group=...) and for open_datatree, while the data stays in one
    place, /axes/<name>, and the DIMENSION_LIST references still point at /axes/<name>.

    A result may share its name with a grid axis (``/hb/theta_x0``, the harmonic-balance roll
    amplitude, in a sweep over the initial disturbance ``theta_x0``): that group cannot hold the
    link, so the link goes to the root instead, where the dimension name still resolves (without
    coordinates in that one group).
    """
    for scale in scales:
        name = scale.name.rsplit("/", 1)[-1]
        if name not in group:
            group[name] = h5py.SoftLink(scale.name)
        elif group.get(name, getlink=True).__class__ is not h5py.SoftLink and name not in group.file:
            group.file[name] = h5py.SoftLink(scale.name)


def _stage_masks(progress: h5py.Group) -> dict[str, h5py.Dataset]:
    """The stages' completion masks in /progress, by stage name (none in version 2 files)."""
    return {key[len(STAGE_PREFIX):]: progress[key] for key in progress
            if key.startswith(STAGE_PREFIX) and "group" in progress[key].attrs}


@dataclasses.dataclass
class _Stage:
    """A stage's completion mask in an open file and what its attributes say."""

    mask: h5py.Dataset
    done: np.ndarray
    group: str
    chunk_size: int
    n_items: int
    item_shape: tuple[int, ...]
    fields: tuple[str, ...]
    fills: tuple[Any, ...]

    @classmethod
    def load(cls, mask: h5py.Dataset, h5file) -> _Stage:
        a = mask.attrs
        return cls(mask=mask, done=mask[()].astype(bool), group=_attr_str(a["group"]), chunk_size=int(a["chunk_size"]),
                   n_items=int(a["n_items"]), item_shape=tuple(json.loads(_attr_str(a["item_shape"]))),
                   fields=tuple(json.loads(_attr_str(a["fields"]))), fills=tuple(json.loads(_attr_str(a["fills"]))))


class SweepFile:
    """An open sweep file: the grid, the result fields, and the completion mask.

    Make one with `SweepFile.create` or `SweepFile.open_for_resume`; use it as a context manager
    or call `close()`.
    """

    def __init__(self, path: str | os.PathLike, h5file: h5py.File):
        self.path = os.fspath(path)
        self._file = h5file
        root = h5file.attrs
        if _attr_str(root.get("gr_jax_format", "")) != FORMAT_NAME or "progress" not in h5file:
            h5file.close()
            raise NotASweepFile(f"{self.path}: not a gr_jax sweep file (no gr_jax_format attribute)")
        axes_group = h5file["axes"]
        self.grid_axes: tuple[str, ...] = tuple(_attr_str(a) for a in axes_group.attrs["grid_axes"])
        self.axes: dict[str, np.ndarray] = {name: axes_group[name][()] for name in self.grid_axes}
        self.axis_units: dict[str, str] = {
            name: _attr_str(axes_group[name].attrs.get("units", "")) for name in self.grid_axes
        }
        self.grid_shape: tuple[int, ...] = tuple(len(v) for v in self.axes.values())
        progress = h5file["progress"]
        self._mask_dset = progress["chunk_done"]
        self.chunk_size = int(progress.attrs["chunk_size"])
        self.n_points = int(progress.attrs["n_points"])
        self.n_chunks = int(progress.attrs["n_chunks"])
        self.field_paths: tuple[str, ...] = tuple(json.loads(_attr_str(progress.attrs["fields"])))
        self._dsets = {p: h5file[p] for p in self.field_paths}
        self._mask = self._mask_dset[()].astype(bool)
        # Format version 1 has no post_done: completion of its chunks stands for the whole file.
        self._post_dset = progress.get("post_done")
        self._post_done = bool(self._post_dset[0]) if self._post_dset is not None else True
        self.config_hash = _attr_str(root["config_hash"])
        self._stages = {name: _Stage.load(mask, h5file) for name, mask in _stage_masks(progress).items()}

    # ---------------------------------------------------------------- creation and opening
    @classmethod
    def create(
        cls,
        path: str | os.PathLike,
        *,
        axes: Mapping[str, np.ndarray],
        axis_units: Mapping[str, str],
        fields: Sequence[ResultField],
        chunk_size: int,
        config_text: str,
        config_hash: str,
        attrs: Mapping[str, Any] | None = None,
        group_attrs: Mapping[str, Mapping[str, Any]] | None = None,
        overwrite: bool = False,
    ) -> SweepFile:
        """Write a new sweep file with every result allocated (not written: see the module
        docstring) and open it.

        Args:
            path: the HDF5 file. Built as "<path>.creating" and renamed into place when complete.
            axes: grid axes in order (first varies slowest); each a non-empty 1-D array.
            axis_units: units of each axis ("Hz", "1", ...).
            fields: the result datasets.
            chunk_size: grid points per chunk (positive).
            config_text: the YAML text of the sweep, stored as root attribute ``config``.
            config_hash: identifies the config; resuming requires the same hash.
            attrs: further root attributes (e.g. the preset's assumed values); a
                ``gr_jax_version`` here overrides the installed version.
            group_attrs: result group path ("ode") -> its attributes (each group must hold a
                field).
            overwrite: replace an existing file (atomically) instead of raising SweepFileExists.

        Returns:
            The file, open for writing chunks.
        """
        path = os.fspath(path)
        attrs = dict(attrs or {})
        if os.path.exists(path) and not overwrite:
            raise SweepFileExists(f"{path}: file exists; pass --overwrite to replace it")
        axes = {str(k): np.asarray(v) for k, v in axes.items()}
        if not axes:
            raise ValueError("a sweep needs at least one grid axis")
        for name, values in axes.items():
            if values.ndim != 1 or values.size == 0:
                raise ValueError(f"axis {name!r}: must be a non-empty 1-D array, got shape {values.shape}")
            if name not in axis_units:
                raise ValueError(f"axis {name!r}: no units in axis_units")
        if not isinstance(chunk_size, (int, np.integer)) or chunk_size <= 0:
            raise ValueError(f"chunk_size: must be a positive integer, got {chunk_size!r}")
        for key in attrs:
            if key in _RESERVED_ROOT_ATTRS and key != "gr_jax_version":
                raise ValueError(f"attrs: {key!r} is reserved for the sweep file itself")
        extra_dims: dict[str, int] = {}
        seen_paths = set()
        for field in fields:
            parts = field.path.split("/")
            if len(parts) < 2 or not all(parts) or parts[0] in ("axes", "progress"):
                raise ValueError(
                    f"field path {field.path!r}: must be '<analysis>/<name>' (or deeper), not under axes/ or progress/"
                )
            if field.path in seen_paths:
                raise ValueError(f"field path {field.path!r}: given twice")
            if parts[-1] in _extra_dim_names(fields):
                raise ValueError(f"field path {field.path!r}: the name is taken by an extra dim")
            seen_paths.add(field.path)
            field.fill_value  # noqa: B018  (validates the dtype)
            for dim, size in field.extra_dims:
                if dim in axes:
                    raise ValueError(f"field {field.path!r}: extra dim {dim!r} is also a grid axis")
                if int(size) <= 0 or extra_dims.setdefault(dim, int(size)) != int(size):
                    raise ValueError(
                        f"field {field.path!r}: extra dim {dim!r} has size {size}, "
                        f"expected a positive size the same in every field ({extra_dims.get(dim)})"
                    )
        group_attrs = {str(k).strip("/"): dict(v) for k, v in (group_attrs or {}).items()}
        field_groups = {field.path.rsplit("/", 1)[0] for field in fields}
        field_groups |= {g.split("/")[0] for g in field_groups}
        for group_path in group_attrs:
            if group_path not in field_groups:
                raise ValueError(f"group_attrs: {group_path!r} holds no result field")
        n_points = math.prod(len(v) for v in axes.values())
        n_chunks = -(-n_points // int(chunk_size))
        grid_shape = tuple(len(v) for v in axes.values())

        version = attrs.pop("gr_jax_version", None)
        if version is None:
            from gr_jax import __version__ as version  # lazy: keeps this module importable alone

        tmp = path + ".creating"
        if os.path.exists(tmp):
            os.remove(tmp)  # left by a creation that was killed
        with h5py.File(tmp, "w") as f:
            f.attrs["gr_jax_format"] = FORMAT_NAME
            f.attrs["gr_jax_format_version"] = FORMAT_VERSION
            f.attrs["gr_jax_version"] = str(version)
            f.attrs["config"] = config_text
            f.attrs["config_hash"] = config_hash
            f.attrs["created"] = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
            for key, value in attrs.items():
                f.attrs[key] = value

            axes_group = f.create_group("axes")
            axes_group.attrs["grid_axes"] = list(axes)
            axes_group.attrs["extra_dims"] = json.dumps(extra_dims)
            scales = {}
            for name, values in axes.items():
                scale = axes_group.create_dataset(name, data=values)
                scale.make_scale(name)
                scale.attrs["units"] = axis_units[name]
                scale.attrs["long_name"] = name
                scales[name] = scale
            for name, size in extra_dims.items():
                scale = axes_group.create_dataset(name, data=np.arange(size, dtype=np.int64))
                scale.make_scale(name)
                scale.attrs["units"] = "1"
                scale.attrs["long_name"] = f"{name} index"
                scales[name] = scale

            for field in fields:
                group_path, name = field.path.rsplit("/", 1)
                group = f.require_group(group_path)
                shape = grid_shape + tuple(int(s) for _, s in field.extra_dims)
                if isinstance(group.get(name, getlink=True), h5py.SoftLink):
                    del group[name]  # an axis link of an earlier field: the result takes the name
                    if name not in f:
                        f[name] = h5py.SoftLink(scales[name].name)
                dset = _new_dataset(group, name, shape, field.storage_dtype, field.fill_value, write_fill=False)
                dims = list(axes) + [d for d, _ in field.extra_dims]
                for i, dim in enumerate(dims):
                    dset.dims[i].attach_scale(scales[dim])
                _link_scales(group, [scales[d] for d in dims])
                for key, value in field.dataset_attrs().items():
                    dset.attrs[key] = value
            for group_path, values in group_attrs.items():
                for key, value in values.items():
                    f[group_path].attrs[key] = value

            progress = f.create_group("progress")
            chunk_dim = _not_a_variable_dim(progress, "chunk", n_chunks)
            mask = _new_dataset(progress, "chunk_done", (n_chunks,), np.uint8, 0)
            mask.dims[0].attach_scale(chunk_dim)
            mask.attrs["units"] = "1"
            mask.attrs["description"] = "1 where the chunk's results are written"
            mask.attrs["long_name"] = "chunk done"
            progress.attrs["chunk_size"] = int(chunk_size)
            progress.attrs["n_points"] = int(n_points)
            progress.attrs["n_chunks"] = int(n_chunks)
            progress.attrs["fields"] = json.dumps([field.path for field in fields])
            # Shape (1,), not a scalar: HDF5 stores a scalar in its object header (metadata).
            post = _new_dataset(progress, "post_done", (1,), np.uint8, 0)
            post.attrs["units"] = "1"
            post.attrs["description"] = "1 once every post-processing group after the chunks is written"
            post.attrs["long_name"] = "post-processing done"
            f.flush()
        os.replace(tmp, path)
        return cls(path, _open_for_writing(path))

    @classmethod
    def open_for_resume(cls, path: str | os.PathLike, config_hash: str) -> SweepFile:
        """Open an existing sweep file for writing the chunks still pending.

        Raises:
            NotASweepFile: the path is missing, not HDF5, or not a gr_jax sweep.
            ConfigMismatch: the file's config_hash differs from `config_hash`; the file is
                left untouched (it is checked read-only first).
        """
        path = os.fspath(path)
        stored = _read_config_hash(path)
        if stored != config_hash:
            raise ConfigMismatch(
                f"{path} was written by a different config (config_hash {stored}, "
                f"this config {config_hash}); pass --overwrite to replace it"
            )
        return cls(path, _open_for_writing(path))

    # ---------------------------------------------------------------- chunks
    def points_done(self) -> int:
        """Grid points in the chunks written so far."""
        return _points_done(self._mask, self.chunk_size, self.n_points)

    def pending_chunks(self) -> list[int]:
        """Sorted indices of the chunks not written yet."""
        return [int(i) for i in np.flatnonzero(~self._mask)]

    @property
    def chunks_complete(self) -> bool:
        """Every chunk is written (the post-processing may still be pending)."""
        return bool(self._mask.all())

    @property
    def post_processed(self) -> bool:
        """The post-processing after the chunks is recorded as done (``mark_post_processed``)."""
        return self._post_done

    @property
    def is_complete(self) -> bool:
        """Every chunk and the post-processing are done."""
        return self.chunks_complete and self._post_done

    def mark_post_processed(self) -> None:
        """Record that every post-processing group is written: the last write of a run. A raw
        data write like a mask entry (no metadata changes)."""
        if not self.chunks_complete:
            left = self.n_chunks - int(self._mask.sum())
            raise ValueError(f"{self.path}: {plural(left, 'chunk')} {'is' if left == 1 else 'are'} not written yet")
        if self._post_dset is not None:
            self._file.flush()  # the groups reach the OS before the marker says they are there
            self._post_dset[0] = 1
            self._file.flush()
        self._post_done = True

    def chunk_bounds(self, index: int) -> tuple[int, int]:
        """Flat grid indices [start, stop) of chunk `index`."""
        if not 0 <= index < self.n_chunks:
            raise IndexError(f"chunk {index}: out of range 0..{self.n_chunks - 1}")
        start = index * self.chunk_size
        return start, min(start + self.chunk_size, self.n_points)

    def chunk_coordinates(self, index: int) -> dict[str, np.ndarray]:
        """Axis values of each point of chunk `index`: name -> (chunk_len,) array."""
        start, stop = self.chunk_bounds(index)
        multi = np.unravel_index(np.arange(start, stop), self.grid_shape)
        return {name: self.axes[name][i] for name, i in zip(self.grid_axes, multi)}

    def write_chunk(self, index: int, values: Mapping[str, np.ndarray]) -> None:
        """Write the results of chunk `index`, then mark it done.

        Args:
            index: chunk index.
            values: every field path -> array of shape (chunk_len, *extra dims). For the last
                chunk an array padded to chunk_size points is accepted and its padding dropped.
        """
        start, stop = self.chunk_bounds(index)
        n = stop - start
        missing = set(self.field_paths) - set(values)
        unknown = set(values) - set(self.field_paths)
        if missing or unknown:
            raise KeyError(
                f"write_chunk({index}): missing fields {sorted(missing)}, unknown fields {sorted(unknown)}"
            )
        prepared = {}
        for path, value in values.items():
            dset = self._dsets[path]
            extra = dset.shape[len(self.grid_shape) :]
            array = np.asarray(value)
            if array.shape[:1] == (self.chunk_size,) and n < self.chunk_size:
                array = array[:n]
            if array.shape != (n, *extra):
                raise ValueError(f"write_chunk({index}): {path} has shape {array.shape}, expected {(n, *extra)}")
            prepared[path] = np.ascontiguousarray(array, dtype=dset.dtype)
        for path, array in prepared.items():
            _write_flat_range(self._dsets[path], array, start, stop, self.grid_shape)
        self._file.flush()  # data reaches the OS before the mask says it is there
        self._mask_dset[index] = 1
        self._file.flush()
        self._mask[index] = True

    # ---------------------------------------------------------------- free-form writes
    # ---------------------------------------------------------------- stages
    def has_stage(self, name: str) -> bool:
        """Whether the stage ``name`` has its datasets and completion mask in the file."""
        return name in self._stages

    def begin_stage(self, name: str, *, group: str, item_shape: Sequence[int], chunk_size: int,
                    fields: Sequence[StageField], attrs: Mapping[str, Any] | None = None) -> None:
        """Allocate the datasets of stage ``name`` under ``group`` (shape ``item_shape`` + each
        field's trailing sizes; not filled) and its completion mask /progress/stage_<name>, one
        ``uint8`` per chunk of ``chunk_size`` work items (flat C-order indices, as the grid's).
        Nothing happens when the stage is in the file already (a resumed run keeps its chunking).

        Like ``write_group`` this changes metadata: call it once the grid chunks are complete.
        The mask is made last, so a run killed before it leaves datasets that the next call
        replaces. A version 2 file that gets a stage is marked version 3.
        """
        if name in self._stages:
            return
        path = group.strip("/")
        if not path or path.split("/")[0] in ("axes", "progress"):
            raise ValueError(f"begin_stage({name!r}): {group!r} is not a place for stage datasets")
        item_shape = tuple(int(n) for n in item_shape)
        n_items = math.prod(item_shape)
        if n_items < 1 or int(chunk_size) < 1:
            raise ValueError(f"begin_stage({name!r}): needs work items and a chunk size >= 1")
        n_chunks = -(-n_items // int(chunk_size))
        protected = {p.rsplit("/", 1)[1] for p in self.field_paths if p.rsplit("/", 1)[0] == path}
        for field in fields:
            if "units" not in field.attrs:
                raise ValueError(f"begin_stage({name!r}): dataset {field.name!r} needs a 'units' attribute")
            if field.name in protected or field.name in self._file["axes"]:
                raise ValueError(f"begin_stage({name!r}): {field.name!r} is a result field or an axis")
            if len(field.dims) != len(item_shape) + len(field.trailing):
                raise ValueError(f"begin_stage({name!r}): {field.name!r} has {len(item_shape) + len(field.trailing)} "
                                 f"dims, got names {field.dims}")
        h5 = self._file
        grp = h5.require_group(path)
        datasets = {}
        for field in fields:
            if field.name in grp:
                del grp[field.name]  # of a begin that was killed before its mask
            # HDF5's own fill value stays 0, as in the groups that were written whole before the
            # stages had chunks; the value shown for unfinished items is the mask's ``fills``.
            dset = _new_dataset(grp, field.name, item_shape + tuple(field.trailing), field.storage_dtype,
                                0, write_fill=False)
            for key, value in field.attrs.items():
                dset.attrs[key] = value
            datasets[field.name] = dset
        for field in fields:
            dset = datasets[field.name]
            for i, (dim, size) in enumerate(zip(field.dims, dset.shape)):
                dset.dims[i].attach_scale(self._dimension(grp, dim, size))
        for key, value in (attrs or {}).items():
            grp.attrs[key] = value
        if int(_attr_str(h5.attrs.get("gr_jax_format_version", FORMAT_VERSION))) < FORMAT_VERSION:
            h5.attrs["gr_jax_format_version"] = FORMAT_VERSION
        h5.flush()  # the datasets are in place before the mask says the stage is
        progress = h5["progress"]
        key = STAGE_PREFIX + name
        chunk_dim = _not_a_variable_dim(progress, f"{key}_chunk", n_chunks)
        mask = _new_dataset(progress, key, (n_chunks,), np.uint8, 0)
        mask.dims[0].attach_scale(chunk_dim)
        mask.attrs["units"] = "1"
        mask.attrs["description"] = f"1 where the chunk's results of the stage {name} are written"
        mask.attrs["long_name"] = f"{name} chunk done"
        mask.attrs["group"] = path
        mask.attrs["chunk_size"] = int(chunk_size)
        mask.attrs["n_items"] = int(n_items)
        mask.attrs["item_shape"] = json.dumps(list(item_shape))
        mask.attrs["fields"] = json.dumps([field.name for field in fields])
        mask.attrs["fills"] = json.dumps([field.fill_value.item() for field in fields])
        h5.flush()
        self._stages[name] = _Stage.load(mask, h5)

    def stage_chunk_size(self, name: str) -> int:
        """Work items per chunk of stage ``name`` (the file's own)."""
        return self._stages[name].chunk_size

    def pending_stage_chunks(self, name: str) -> list[int]:
        """Sorted indices of the chunks of stage ``name`` not written yet."""
        return [int(i) for i in np.flatnonzero(~self._stages[name].done)]

    def stage_complete(self, name: str) -> bool:
        """Every chunk of stage ``name`` is written (False for a stage not begun)."""
        return name in self._stages and bool(self._stages[name].done.all())

    def write_stage_chunk(self, name: str, index: int, values: Mapping[str, np.ndarray]) -> None:
        """Write the results of chunk ``index`` of stage ``name``, then mark it done (as
        ``write_chunk``: data, flush, mask entry, flush). values: every field name -> array of
        shape (items in the chunk, *trailing); a last chunk padded to the chunk size is cut."""
        stage = self._stages[name]
        if not 0 <= index < stage.done.size:
            raise IndexError(f"stage {name} chunk {index}: out of range 0..{stage.done.size - 1}")
        start = index * stage.chunk_size
        stop = min(start + stage.chunk_size, stage.n_items)
        n = stop - start
        if set(values) != set(stage.fields):
            raise KeyError(f"write_stage_chunk({name!r}, {index}): fields {sorted(values)}, expected {sorted(stage.fields)}")
        grp = self._file[stage.group]
        prepared = {}
        for key, value in values.items():
            dset = grp[key]
            trailing = dset.shape[len(stage.item_shape):]
            array = np.asarray(value)
            if array.shape[:1] == (stage.chunk_size,) and n < stage.chunk_size:
                array = array[:n]
            if array.shape != (n, *trailing):
                raise ValueError(f"write_stage_chunk({name!r}, {index}): {key} has shape {array.shape}, "
                                 f"expected {(n, *trailing)}")
            prepared[key] = np.ascontiguousarray(array, dtype=dset.dtype)
        for key, array in prepared.items():
            _write_flat_range(grp[key], array, start, stop, stage.item_shape)
        self._file.flush()
        stage.mask[index] = 1
        self._file.flush()
        stage.done[index] = True

    def write_group(
        self,
        path: str,
        datasets: Mapping[str, np.ndarray],
        *,
        dataset_attrs: Mapping[str, Mapping[str, Any]],
        dims: Mapping[str, Sequence[str]] | None = None,
        attrs: Mapping[str, Any] | None = None,
    ) -> None:
        """Write free-form datasets into group `path` (created if needed), e.g. "map/boundary".

        Each dataset replaces one of the same name, so a post-processing step can be rerun.
        This changes HDF5 metadata: call it once the chunks are complete.

        Args:
            path: group path, e.g. "map/boundary".
            datasets: name -> array (any shape, e.g. a curve of variable row count).
            dataset_attrs: name -> attributes; each must include ``units``.
            dims: name -> one dimension name per axis. A grid axis or extra dim of /axes with
                the right size is attached (coordinates come with it); another name becomes a
                dimension of the group without coordinates. Default "<name>_dim<i>".
            attrs: attributes of the group.
        """
        path = path.strip("/")
        if path.split("/")[0] in ("axes", "progress") or not path:
            raise ValueError(f"write_group({path!r}): not a place for free-form datasets")
        axes_group = self._file["axes"]
        protected = {p.rsplit("/", 1)[1] for p in self.field_paths if p.rsplit("/", 1)[0] == path}
        arrays, dim_names = {}, {}
        for name, value in datasets.items():
            if "units" not in dataset_attrs.get(name, {}):
                raise ValueError(f"write_group({path!r}): dataset {name!r} needs a 'units' attribute")
            if name in protected or name in axes_group:
                raise ValueError(f"write_group({path!r}): {name!r} is a result field or an axis")
            arrays[name] = np.asarray(value)
            names = (dims or {}).get(name, [f"{name}_dim{i}" for i in range(arrays[name].ndim)])
            dim_names[name] = tuple(names)
            if len(dim_names[name]) != arrays[name].ndim:
                raise ValueError(
                    f"write_group({path!r}): {name!r} has {arrays[name].ndim} dims, got names {dim_names[name]}"
                )
        group = self._file.require_group(path)
        for name, array in arrays.items():
            if name in group:
                del group[name]
            group.create_dataset(name, data=array)
            for key, attr in dataset_attrs[name].items():
                group[name].attrs[key] = attr
        for name, array in arrays.items():
            if dim_names[name] == (name,):  # a coordinate variable, netCDF-style
                group[name].make_scale(name)
        for name, array in arrays.items():
            if dim_names[name] == (name,):
                continue
            dset = group[name]
            for i, (dim, size) in enumerate(zip(dim_names[name], array.shape)):
                dset.dims[i].attach_scale(self._dimension(group, dim, size))
        for key, attr in (attrs or {}).items():
            group.attrs[key] = attr
        self._file.flush()

    def read_values(self, path: str) -> np.ndarray | None:
        """The values of dataset ``path`` of this file (None when it has none), e.g. the grid's
        results for what is computed from them after the grid."""
        path = path.strip("/")
        obj = self._file.get(path)
        return obj[()] if isinstance(obj, h5py.Dataset) else None

    def write_polylines(self, path: str, lines: Mapping[str, Mapping[str, Any]], *,
                        attrs: Mapping[str, Any] | None = None) -> None:
        """Replace group ``path`` (e.g. "map/boundaries") with polylines, one subgroup each.

        lines: subgroup name ("linear", "limits/lag_deg") -> {"x", "y": (vertices,) coordinates,
        "count": (polylines,) vertices of each (a CF contiguous ragged array), "slice": {axis:
        (polylines,) value}, "units": {"x", "y", and each slice axis: units}, "attrs": the
        subgroup's attributes}. The whole group is rewritten, so a rerun after a kill leaves no
        part of an older write. Changes metadata: call it once the chunks are complete.
        """
        path = path.strip("/")
        if path.split("/")[0] in ("axes", "progress") or not path or path in self._file and \
                isinstance(self._file[path], h5py.Dataset):
            raise ValueError(f"write_polylines({path!r}): not a place for free-form datasets")
        if path in self._file:
            del self._file[path]
        top = self._file.require_group(path)
        for key, attr in (attrs or {}).items():
            top.attrs[key] = attr
        for name, line in lines.items():
            group = top.require_group(name)
            units = line["units"]
            count = np.asarray(line["count"], dtype=np.int64)
            group.create_dataset("x", data=np.asarray(line["x"], dtype=np.float64))
            group.create_dataset("y", data=np.asarray(line["y"], dtype=np.float64))
            group.create_dataset("count", data=count)
            group["x"].attrs.update({"units": units["x"], "description": "vertices, x coordinate"})
            group["y"].attrs.update({"units": units["y"], "description": "vertices, y coordinate"})
            group["count"].attrs.update({"units": "1", "sample_dimension": "vertex",
                                         "description": "vertices of each polyline, back to back in x and y"})
            sliced = group.require_group("slice")
            for axis, values in line["slice"].items():
                sliced.create_dataset(axis, data=np.asarray(values, dtype=np.float64))
                sliced[axis].attrs.update({"units": units.get(axis, "1"),
                                           "description": f"value of {axis} of each polyline's slice"})
            # netCDF dimensions (no coordinates): vertex for x and y, polyline for the rest
            vertex = _not_a_variable_dim(group, "vertex", group["x"].shape[0])
            polyline = _not_a_variable_dim(group, "polyline", count.shape[0])
            for dset, scale in ((group["x"], vertex), (group["y"], vertex), (group["count"], polyline),
                                *((sliced[axis], polyline) for axis in line["slice"])):
                dset.dims[0].attach_scale(scale)
            for key, attr in line.get("attrs", {}).items():
                group.attrs[key] = attr
        self._file.flush()

    def _dimension(self, group: h5py.Group, dim: str, size: int) -> h5py.Dataset:
        """The scale for dimension `dim` of `size` seen from `group`: the group's own, else
        /axes/<dim> (linked into the group), else a new dimension without coordinates."""
        link = group.get(dim, getlink=True)
        if link is not None and not isinstance(link, h5py.SoftLink):
            scale = group[dim]
            if _attr_str(scale.attrs.get("CLASS", "")) != "DIMENSION_SCALE":
                raise ValueError(f"{group.name}/{dim}: a dataset of that name is in the way of dimension {dim!r}")
            if scale.shape == (size,):
                return scale
            del group[dim]  # a dimension without coordinates of an older write
            link = None
        axes_group = self._file["axes"]
        if dim in axes_group and axes_group[dim].shape == (size,):
            if link is None:
                _link_scales(group, [axes_group[dim]])
            return axes_group[dim]
        if link is not None:
            raise ValueError(f"{group.name}/{dim}: has size {group[dim].shape}, the data needs {size}")
        return _not_a_variable_dim(group, dim, size)

    def set_attrs(self, path: str, attrs: Mapping[str, Any]) -> None:
        """Set attributes on an existing group or dataset ("/" for the root). Changes metadata:
        call it once the chunks are complete."""
        obj = self._file[path]
        for key, value in attrs.items():
            obj.attrs[key] = value
        self._file.flush()

    # ---------------------------------------------------------------- lifetime
    def close(self) -> None:
        if self._file.id.valid:
            self._file.close()

    def __enter__(self) -> SweepFile:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        done = int(self._mask.sum())
        return f"SweepFile({self.path!r}, grid={dict(zip(self.grid_axes, self.grid_shape))}, chunks {done}/{self.n_chunks})"


class OutputLock:
    """An exclusive advisory lock on the output `path` for as long as a run writes it.

    ``flock`` on the sidecar file "<path>.lock", which holds the holder's pid. The operating
    system releases the lock when the process dies (a killed run leaves at most a stale, unlocked
    lock file, which the next run takes over). A context manager; ``acquire`` raises
    ``OutputBusy`` at once when another run holds it. The lock file is removed on release.
    Without ``fcntl`` (not a POSIX system) the lock file is written but nothing is locked.
    """

    def __init__(self, path: str | os.PathLike):
        self.path = os.fspath(path)
        self.lock_path = self.path + ".lock"
        self._fd: int | None = None

    def acquire(self) -> OutputLock:
        # A reader's ``writer_pid`` holds a shared lock for a moment: a few quick retries keep it
        # from being taken for a writer. Each try opens the file afresh because a releasing
        # holder unlinks it: locking an unlinked file would lock nothing others can see.
        deadline = time.monotonic() + 0.2
        while True:
            try:
                fd = os.open(self.lock_path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as err:
                raise StorageError(f"{self.lock_path}: cannot create the lock file ({err.strerror})") from None
            try:
                if fcntl is not None:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as err:
                pid = _lock_holder(fd)
                os.close(fd)
                if err.errno not in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                    raise StorageError(f"{self.lock_path}: cannot lock ({err.strerror})") from None
                if time.monotonic() < deadline:
                    time.sleep(0.02)
                    continue
                who = f"pid {pid}" if pid else "pid unknown"
                raise OutputBusy(f"{self.path} is being written by another run ({who})") from None
            try:
                same = os.path.samestat(os.fstat(fd), os.stat(self.lock_path))
            except FileNotFoundError:
                same = False
            if not same:
                os.close(fd)
                continue
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode())
            self._fd = fd
            return self

    def release(self) -> None:
        if self._fd is None:
            return
        try:
            os.unlink(self.lock_path)  # while still holding it: see acquire
        except FileNotFoundError:
            pass
        os.close(self._fd)
        self._fd = None

    def __enter__(self) -> OutputLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


def _lock_holder(fd: int) -> int | None:
    try:
        text = os.pread(fd, 32, 0).decode(errors="replace").strip()
    except OSError:
        return None
    return int(text) if text.isdigit() else None


def writer_pid(path: str | os.PathLike) -> int | None:
    """The pid of the run writing `path` now (0 if it holds the lock but its pid is not readable
    yet), or None when no run holds its ``OutputLock``."""
    lock_path = os.fspath(path) + ".lock"
    if fcntl is None:
        return None
    try:
        fd = os.open(lock_path, os.O_RDONLY)
    except OSError:
        return None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except OSError:
            return _lock_holder(fd) or 0
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)


def _open_for_writing(path: str) -> h5py.File:
    # Without HDF5's file lock, like the readers (below): HDF5 refuses to open a file twice in a
    # process with different locking settings, and one writer at a time is ensured by the run's
    # OutputLock instead.
    try:
        return h5py.File(path, "r+", locking=False)
    except OSError as e:
        raise StorageError(f"{path}: cannot open for writing; is another run writing it? ({e})") from None


def _open_readonly(path: str) -> h5py.File:
    # Without HDF5's file lock: a running sweep holds it on its file, and readers (gr-jax info,
    # plots) may watch the file while the chunks are written (no metadata changes then).
    try:
        return h5py.File(path, "r", locking=False)
    except FileNotFoundError:
        raise NotASweepFile(f"{path}: no such file") from None
    except OSError as e:
        raise NotASweepFile(f"{path}: not a readable HDF5 file ({e})") from None


def _chunks_complete(stored) -> bool:
    """Every chunk is written (the post-processing may still be pending)."""
    return bool(stored.chunk_done.all())


def _is_complete(stored) -> bool:
    """Every chunk and the post-processing are done."""
    return _chunks_complete(stored) and stored.post_processed


@dataclasses.dataclass(frozen=True)
class StoredProgress:
    """The identity and completion of a sweep file, without its data (see `read_progress`)."""

    config_hash: str
    config_text: str
    chunk_size: int
    n_points: int
    chunk_done: np.ndarray
    post_processed: bool
    stage_done: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)

    chunks_complete = property(_chunks_complete, doc=_chunks_complete.__doc__)
    is_complete = property(_is_complete, doc=_is_complete.__doc__)


def read_progress(path: str | os.PathLike) -> StoredProgress:
    """The config hash and text, chunking and completion of the sweep file at `path`, read-only
    (no result is read). Raises NotASweepFile for anything else."""
    path = os.fspath(path)
    with _open_readonly(path) as f:
        if _attr_str(f.attrs.get("gr_jax_format", "")) != FORMAT_NAME or "progress" not in f:
            raise NotASweepFile(f"{path}: not a gr_jax sweep file (no gr_jax_format attribute)")
        progress = f["progress"]
        post = progress.get("post_done")
        return StoredProgress(
            config_hash=_attr_str(f.attrs["config_hash"]),
            config_text=_attr_str(f.attrs.get("config", "")),
            chunk_size=int(progress.attrs["chunk_size"]),
            n_points=int(progress.attrs["n_points"]),
            chunk_done=progress["chunk_done"][()].astype(bool),
            post_processed=bool(post[0]) if post is not None else True,
            stage_done={name: mask[()].astype(bool) for name, mask in _stage_masks(progress).items()},
        )


def _read_config_hash(path: str) -> str:
    with _open_readonly(path) as f:
        if _attr_str(f.attrs.get("gr_jax_format", "")) != FORMAT_NAME or "config_hash" not in f.attrs:
            raise NotASweepFile(f"{path}: not a gr_jax sweep file (no gr_jax_format attribute)")
        return _attr_str(f.attrs["config_hash"])


# -------------------------------------------------------------------- reading
@dataclasses.dataclass
class StoredSweep:
    """A sweep file read into memory (see `read_sweep`).

    Attributes:
        path: the file.
        axes: grid axis name -> values, in grid order (the first varies slowest).
        axis_units: axis name -> units.
        extra_dims: trailing dimension name -> size (branch, blade, ...).
        fields: dataset path -> values, for the grid results ("linear/growth_rate", shape
            grid_shape + extra dims) and the free-form datasets ("map/boundary/lower").
        field_attrs: dataset path -> attributes (units, description, flag_values, ...).
        field_dims: dataset path -> dimension names.
        grid_fields: the paths of `fields` laid out over the grid.
        chunk_done: completion mask, one bool per chunk.
        chunk_size, n_points: as in /progress.
        attrs: root attributes (config, config_hash, created, gr_jax_version, preset values).
        post_processed: /progress/post_done (True for format version 1 files).
        stage_done: stage name -> its completion mask, one bool per chunk (/progress/stage_<name>;
            none in files before format version 3).
        group_attrs: group path ("ode", "threshold", "map/boundary") -> its attributes, for the
            groups (but /axes and /progress) that have any.
    """

    path: str
    axes: dict[str, np.ndarray]
    axis_units: dict[str, str]
    extra_dims: dict[str, int]
    fields: dict[str, np.ndarray]
    field_attrs: dict[str, dict[str, Any]]
    field_dims: dict[str, tuple[str, ...]]
    grid_fields: tuple[str, ...]
    chunk_done: np.ndarray
    chunk_size: int
    n_points: int
    attrs: dict[str, Any]
    post_processed: bool = True
    stage_done: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)
    group_attrs: dict[str, dict[str, Any]] = dataclasses.field(default_factory=dict)

    def __getitem__(self, path: str) -> np.ndarray:
        """Values of a dataset, e.g. data["linear/growth_rate"]."""
        return self.fields[path]

    @property
    def grid_shape(self) -> tuple[int, ...]:
        return tuple(len(v) for v in self.axes.values())

    @property
    def n_chunks(self) -> int:
        return len(self.chunk_done)

    @property
    def chunks_done(self) -> int:
        return int(self.chunk_done.sum())

    @property
    def points_done(self) -> int:
        """Grid points in completed chunks."""
        return _points_done(self.chunk_done, self.chunk_size, self.n_points)

    chunks_complete = property(_chunks_complete, doc=_chunks_complete.__doc__)
    is_complete = property(_is_complete, doc=_is_complete.__doc__)

    @property
    def config_text(self) -> str:
        return self.attrs["config"]

    @property
    def config_hash(self) -> str:
        return self.attrs["config_hash"]


def _decode_attrs(attrs) -> dict[str, Any]:
    out = {}
    for key, value in attrs.items():
        if key in ("DIMENSION_LIST", "REFERENCE_LIST", "CLASS", "NAME"):
            continue
        out[key] = _attr_str(value) if isinstance(value, (bytes, str)) else value
    return out


def _dim_names(dset: h5py.Dataset) -> tuple[str, ...]:
    return tuple(dim[-1].name.rsplit("/", 1)[-1] if len(dim) else f"dim_{i}" for i, dim in enumerate(dset.dims))


def _blank_unfinished(values: np.ndarray, fill, done_points: np.ndarray) -> None:
    """Set the points of unfinished chunks to `fill` in place; `done_points` is one bool per
    flat grid point, the leading dims of `values` are the grid."""
    flat = values.reshape(done_points.size, -1)
    flat[~done_points] = fill


def read_sweep(path: str | os.PathLike, *, values: bool = True) -> StoredSweep:
    """Read a sweep file: axes (in grid order), result fields and free-form datasets with their
    attributes and dimension names, the completion mask and the root attributes. Points of
    unfinished chunks hold their fields' fill values (whatever the file's bytes there).

    values: False reads no dataset's values: `fields` then hold empty arrays of each dataset's
    dtype (enough to describe a file of any size, or one a run is writing)."""
    path = os.fspath(path)
    with _open_readonly(path) as f:
        if _attr_str(f.attrs.get("gr_jax_format", "")) != FORMAT_NAME:
            raise NotASweepFile(f"{path}: not a gr_jax sweep file (no gr_jax_format attribute)")
        axes_group = f["axes"]
        grid_axes = [_attr_str(a) for a in axes_group.attrs["grid_axes"]]
        progress = f["progress"]
        grid_fields = tuple(json.loads(_attr_str(progress.attrs["fields"])))
        paths = list(grid_fields)
        group_attrs: dict[str, dict[str, Any]] = {}

        def visit(name, obj):
            if isinstance(obj, h5py.Group) and name.split("/")[0] not in ("axes", "progress") and len(obj.attrs):
                group_attrs[name] = _decode_attrs(obj.attrs)
            if (
                isinstance(obj, h5py.Dataset)
                and name.split("/")[0] not in ("axes", "progress")
                and name not in grid_fields
                and not _attr_str(obj.attrs.get("NAME", "")).startswith(_NOT_A_VARIABLE)
            ):
                paths.append(name)

        f.visititems(visit)  # visits hard links only: the soft links to /axes are skipped
        chunk_done = progress["chunk_done"][()].astype(bool)
        chunk_size, n_points = int(progress.attrs["chunk_size"]), int(progress.attrs["n_points"])
        fields = {p: f[p][()] if values else np.empty((0,), f[p].dtype) for p in paths}
        field_attrs = {p: _decode_attrs(f[p].attrs) for p in paths}
        if values and not chunk_done.all():
            done_points = np.repeat(chunk_done, chunk_size)[:n_points]
            for p in grid_fields:
                _blank_unfinished(fields[p], f[p].fillvalue, done_points)
        stages = _stage_masks(progress)
        stage_done = {name: mask[()].astype(bool) for name, mask in stages.items()}
        for name, mask in stages.items():
            stage = _Stage.load(mask, f)
            if values and not stage.done.all():
                done_items = np.repeat(stage.done, stage.chunk_size)[:stage.n_items]
                for key, fill in zip(stage.fields, stage.fills):
                    _blank_unfinished(fields[f"{stage.group}/{key}"], fill, done_items)
        post = progress.get("post_done")
        return StoredSweep(
            path=path,
            axes={name: axes_group[name][()] for name in grid_axes},
            axis_units={name: _attr_str(axes_group[name].attrs.get("units", "")) for name in grid_axes},
            extra_dims=json.loads(_attr_str(axes_group.attrs["extra_dims"])),
            fields=fields,
            field_attrs=field_attrs,
            field_dims={p: _dim_names(f[p]) for p in paths},
            grid_fields=grid_fields,
            chunk_done=chunk_done,
            chunk_size=chunk_size,
            n_points=n_points,
            attrs=_decode_attrs(f.attrs),
            post_processed=bool(post[0]) if post is not None else True,
            stage_done=stage_done,
            group_attrs=group_attrs,
        )


def _fmt(x) -> str:
    return f"{x:.6g}" if isinstance(x, (float, np.floating)) else str(x)


def _completion_state(data: StoredSweep) -> str:
    if data.is_complete:
        return "complete"
    if data.chunks_complete:
        return "chunks complete, post-processing pending (finish it with gr-jax run on the same config)"
    return "incomplete (resume with gr-jax run on the same config)"


def describe(path: str | os.PathLike) -> str:
    """A text summary for ``gr-jax info FILE``: grid axes (size, range, units), the analyses and
    their datasets, completion (chunks and points, post-processing), config hash, creation time,
    and whether a run is writing the file now."""
    path = os.fspath(path)
    pid = writer_pid(path)
    try:
        data = read_sweep(path, values=False)
    except (OSError, KeyError, ValueError) as err:
        if pid is None:
            raise
        # A run rewriting the file's metadata (its post-processing) at the moment of reading.
        raise StorageError(f"{path}: being written by a run (pid {pid}) and not readable at this moment "
                           f"({err}); try again") from None
    a = data.attrs
    lines = [
        f"{data.path}: gr_jax sweep (gr_jax {a.get('gr_jax_version', '?')})",
    ]
    if pid is not None:
        lines.append(f"  being written by a run (pid {pid or '?'}): the completion below is a snapshot")
    lines += [
        f"  created      {a.get('created', '?')}",
        f"  config_hash  {a.get('config_hash', '?')}",
        f"grid: {' x '.join(map(str, data.grid_shape))} = {plural(data.n_points, 'point')} "
        f"({' x '.join(data.axes)})",
    ]
    if "reduced_axis" in a:  # reduce: every point holds the worst case over this axis's range
        lines.append(f"  reduced over {a['reduced_axis']}: each point is the worst case over {a.get('reduced_range', '?')}")
    lines.append("axes:")
    width = max(len(n) for n in data.axes)
    for name, values in data.axes.items():
        units = data.axis_units[name]
        units = f" {units}" if units and units != "1" else ""
        span = f"{_fmt(values[0])}" if len(values) == 1 else f"{_fmt(values[0])} .. {_fmt(values[-1])}"
        lines.append(f"  {name:<{width}}  {len(values):>6}  {span}{units}")
    if data.extra_dims:
        lines.append("extra dims: " + ", ".join(f"{k} ({v})" for k, v in data.extra_dims.items()))
    lines += damper_table_lines(path)
    lines.append("analyses:")
    groups: dict[str, list[str]] = {}
    friction: dict[str, Mapping[str, Any]] = {g: a for g, a in data.group_attrs.items() if "friction" in a}
    for p, values in data.fields.items():
        group, name = p.split("/", 1)
        attrs = data.field_attrs[p]
        if "friction" in attrs:
            friction.setdefault(group, attrs)  # a stage's datasets found by time integration
        units = attrs.get("units", "")
        desc = f"{name}({', '.join(data.field_dims[p])}) {values.dtype}"
        if units and units != "1":
            desc += f" [{units}]"
        if "flag_meanings" in attrs:
            pairs = zip(np.atleast_1d(attrs["flag_values"]), str(attrs["flag_meanings"]).split())
            desc += " {" + ", ".join(f"{v}={m}" for v, m in pairs) + "}"
        if "modes" in attrs:  # the names along a trailing mode dimension, in order
            desc += " {" + ", ".join(f"{i}={m}" for i, m in enumerate(str(attrs["modes"]).split())) + "}"
        groups.setdefault(group, []).append(desc)
    for group, descs in groups.items():
        lines.append(f"  {group}:")
        line = friction_line(friction.get(group, {}))
        if line:
            lines.append(f"    {line}")
        own = data.group_attrs.get(group, {})
        if "method" in own and "method_reason" in own:  # linear stability by Floquet analysis, and why
            lines.append(f"    method: {own['method']} ({own['method_reason']})")
        if "not_applicable" in own:
            lines.append(f"    not applicable where the blades differ (status): {own['not_applicable']}")
        lines.extend(f"    {d}" for d in descs)
    pct = 100.0 * data.points_done / data.n_points
    lines.append(
        f"completion: {data.chunks_done}/{plural(data.n_chunks, 'chunk')} of {plural(data.chunk_size, 'point')}, "
        f"{data.points_done}/{plural(data.n_points, 'point')} ({pct:.1f}%), {_completion_state(data)}"
    )
    if not data.is_complete:
        for name, done in data.stage_done.items():
            lines.append(f"  stage {name}: {int(done.sum())}/{plural(done.size, 'chunk')} written")
    return "\n".join(lines)


def damper_table_lines(path: str | os.PathLike) -> list[str]:
    """Lines on the damper tables of a sweep file (its /model/damper_table, /model/gear_table
    groups): the law, the source, the rows given and the range of each column with its units;
    [] for a file without tables."""
    lines: list[str] = []
    with h5py.File(os.fspath(path), "r") as f:
        model = f.get("model")
        if not isinstance(model, h5py.Group):
            return lines
        for key in ("damper_table", "gear_table"):
            group = model.get(key)
            if not isinstance(group, h5py.Group):
                continue
            a = group.attrs
            order = [c.strip() for c in _attr_str(a.get("columns", "")).split(",")]
            given = sorted((n for n in group if n.startswith("given_")),
                           key=lambda n: order.index(n[6:]) if n[6:] in order else len(order))
            n_rows = len(group[given[0]]) if given else 0
            source = _attr_str(a.get("source", "?"))
            where = "inline points" if source == "points" else f"file {source}"
            lines.append(f"  {key}: {_attr_str(a.get('law', '?'))}, {plural(n_rows, 'row')} from {where}, "
                         f"units {_attr_str(a.get('given_units', '?'))}")
            for name in given:
                values = group[name][()]
                units = _attr_str(group[name].attrs.get("units", ""))
                lines.append(f"    {name[len('given_'):]:<12} {_fmt(float(values.min()))} .. "
                             f"{_fmt(float(values.max()))} {units}".rstrip())
            if "frequency_hz" in a:
                lines.append(f"    test frequency {_fmt(float(a['frequency_hz']))} Hz")
    return (["model tables:"] + lines) if lines else lines


def friction_line(attrs: Mapping[str, Any]) -> str | None:
    """One line on the friction model of a group's time integration (its ``friction``
    attribute and the stick band or sign smoothing with it), or None where it says none."""
    model = attrs.get("friction")
    if model is None:
        return None
    model = _attr_str(model)
    if model == "stick_slip":
        detail = f" (exact stick and slip, stick band {_fmt(float(attrs['stick_band']))} rad/s)" if "stick_band" in attrs else ""
    elif model == "smoothed":
        detail = (f" (tanh(v/v_s) in place of sign(v), v_s = {_fmt(float(attrs['sign_smoothing']))} rad/s)"
                  if "sign_smoothing" in attrs else "")
    elif model == "none":
        detail = " (no friction element)"
    else:
        detail = ""
    return f"friction: {model}{detail}"


def completion_warning(path: str | os.PathLike) -> str | None:
    """One line saying what a plot of the sweep file at `path` lacks, or None when the file is
    complete (or is not a readable sweep file: the caller reports that)."""
    path = os.fspath(path)
    try:
        stored = read_progress(path)
    except (StorageError, OSError, KeyError, ValueError):
        return None
    done, post_done = stored.chunk_done, stored.post_processed
    writing = " (a run is writing it now)" if writer_pid(path) is not None else ""
    if not done.all():
        return (f"{path} is incomplete: {int(done.sum())} of {plural(done.size, 'chunk')}; "
                f"unfinished points are blank{writing}")
    if not post_done:
        return (f"{path}: chunks complete, post-processing pending (boundaries and other curves "
                f"computed after the chunks may be missing; finish with gr-jax run){writing}")
    return None


def warn_if_incomplete(path: str | os.PathLike, stream=None) -> None:
    """Write ``completion_warning(path)`` to `stream` (default: stderr) if there is one."""
    message = completion_warning(path)
    if message is not None:
        print(f"gr-jax: warning: {message}", file=stream or sys.stderr)
