"""HDF5 sizing files: the record of one damper-sizing run (``gr-jax size``), written at once.

Layout (names are a contract with users; ``gr_jax.sizing.driver`` fills it):

``/`` (root attributes)
    ``gr_jax_version``, ``config`` (the YAML text), ``config_hash``, ``created`` (ISO 8601, UTC),
    ``gr_jax_format`` = ``"gr_jax.sizing"``, ``gr_jax_format_version``, ``title``.
``/sizing`` (attributes: objective, constraints, converged, residual, tol, iterations, ...)
    ``optimum/<variable>`` and ``initial/<variable>``: the design values (scalars, ``units``);
    ``optimum/<quantity>`` and ``initial/<quantity>``: the sizing quantities there (smooth and
    ``<quantity>_exact``);
    ``history/<name>``: one row per optimiser iteration (objective, residual, penalty, stage, p,
    beta, each design variable, each quantity; ``constraints`` and ``multipliers`` 2-D);
    ``curves/...``: amplitude and growth rate against rotor speed at the initial and optimal
    designs; ``check/...``: the confirmation by time integration and the brute-force grid;
    ``check/exact_threshold`` (with a disturbance-threshold constraint): the constraint judged
    with exact stick-slip friction at the optimum, per operating point the exact and the
    surrogate threshold, and in its attributes value, surrogate, limit, margin, holds, tight and
    the corrections of the optimum on the exact model (``sizing.driver``).

Every dataset has ``units`` and ``description`` attributes. Every disturbance-threshold number
also says which friction model gave it: ``friction`` = ``"smoothed"`` (the optimiser's
differentiable surrogate, with ``sign_smoothing`` [rad/s]) or ``"stick_slip"`` (exact friction,
with ``stick_band`` [rad/s]), with the integrator's ``method``, ``dt`` [s] or ``rtol``, and
``t_end`` [s]. The file is written under a temporary
name in the target's folder and renamed over the target only when complete, so a run killed at
any moment leaves either the previous file untouched or the new one whole.
"""

from __future__ import annotations

import datetime
import json
import os
from collections.abc import Mapping
from typing import Any

import h5py
import numpy as np

from .hdf5 import NotASweepFile, StorageError

FORMAT_NAME = "gr_jax.sizing"
FORMAT_VERSION = 1


class SizingFileExists(StorageError, FileExistsError):
    """The output exists and overwriting was not asked for."""


class Dataset:
    """A value with its attributes (``units``, ``description``, ...), for ``write_sizing_file``."""

    def __init__(self, value, **attrs):
        self.value = value
        self.attrs = attrs


def _attr(value):
    if isinstance(value, (dict, list, tuple)) and not (isinstance(value, (list, tuple)) and value
                                                       and all(isinstance(v, (int, float)) for v in value)):
        return json.dumps(value)
    if value is None:
        return "none"
    return value


def _write(group: h5py.Group, tree: Mapping[str, Any]) -> None:
    for name, item in tree.items():
        if name == "@attrs":
            for key, value in item.items():
                group.attrs[key] = _attr(value)
        elif isinstance(item, Mapping):
            _write(group.require_group(name), item)
        else:
            ds = item if isinstance(item, Dataset) else Dataset(item)
            value = np.asarray(ds.value)
            if value.dtype == bool:
                value = value.astype(np.uint8)
            if value.dtype.kind == "U":
                value = value.astype(h5py.string_dtype())
            dset = group.create_dataset(name, data=value)
            for key, attr in ds.attrs.items():
                dset.attrs[key] = _attr(attr)


def check_output(path: str, overwrite: bool) -> None:
    """Raise unless a sizing file may be written at ``path``: a new path, or with ``overwrite``
    an earlier sizing file (any other file there, a sweep file included, is never replaced)."""
    if not os.path.exists(path):
        return
    if not overwrite:
        raise SizingFileExists(f"{path}: exists; pass --overwrite to replace it")
    if os.path.isdir(path) or not is_sizing_file(path):
        raise SizingFileExists(f"{path}: exists and is not a gr_jax sizing file; refusing to replace it "
                               "(choose another --out or remove it)")


def write_sizing_file(path: str, tree: Mapping[str, Any], *, config: str, config_hash: str, version: str,
                      title: str = "", overwrite: bool = False) -> None:
    """Write ``tree`` (nested mappings of arrays or ``Dataset``; ``'@attrs'`` keys hold a group's
    attributes) as a sizing file, atomically. Refuses an existing ``path`` unless ``overwrite``
    (see ``check_output``)."""
    check_output(path, overwrite)
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    temporary = os.path.join(directory, f".{os.path.basename(path)}.{os.getpid()}.tmp")
    try:
        with h5py.File(temporary, "w") as f:
            f.attrs.update({
                "gr_jax_version": version, "config": config, "config_hash": config_hash, "title": title,
                "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
                "gr_jax_format": FORMAT_NAME, "gr_jax_format_version": FORMAT_VERSION,
            })
            _write(f, tree)
        os.replace(temporary, path)
    finally:
        if os.path.exists(temporary):
            os.remove(temporary)


def _read(group: h5py.Group) -> dict[str, Any]:
    out: dict[str, Any] = {"@attrs": {k: _decode(v) for k, v in group.attrs.items()}}
    for name, item in group.items():
        if isinstance(item, h5py.Group):
            out[name] = _read(item)
        else:
            value = item[()]
            if isinstance(value, bytes):
                value = value.decode()
            elif isinstance(value, np.ndarray) and value.dtype.kind == "O":
                value = np.asarray([v.decode() if isinstance(v, bytes) else v for v in value.ravel()]).reshape(value.shape)
            out[name] = value
    return out


def _decode(value):
    if isinstance(value, bytes):
        value = value.decode()
    if isinstance(value, str) and value[:1] in "[{":
        try:
            return json.loads(value)
        except ValueError:
            return value
    if isinstance(value, np.generic):
        return value.item()
    return value


def is_sizing_file(path: str) -> bool:
    try:
        with h5py.File(path, "r") as f:
            return _decode(f.attrs.get("gr_jax_format", "")) == FORMAT_NAME
    except OSError:
        return False


def read_sizing_file(path: str) -> dict[str, Any]:
    """The whole file as nested dicts of numpy values; attributes under ``'@attrs'``."""
    try:
        with h5py.File(path, "r") as f:
            if _decode(f.attrs.get("gr_jax_format", "")) != FORMAT_NAME:
                raise NotASweepFile(f"{path}: not a gr_jax sizing file (no gr_jax_format = {FORMAT_NAME!r})")
            return _read(f)
    except FileNotFoundError:
        raise NotASweepFile(f"{path}: no such file") from None
    except OSError as err:
        raise NotASweepFile(f"{path}: not a readable HDF5 file ({err})") from None
