"""Test helpers: sweep configs written as YAML, one-line messages, and two sweep files compared
dataset by dataset. (Compiled sweep kernels need no helper: ``gr_jax.sweep.kernel`` keeps one per
``kernel_key`` in the process, so every test module's sweeps of one model structure share it.)"""

from __future__ import annotations

import h5py
import numpy as np
import yaml


def datasets(path) -> dict[str, tuple[np.ndarray, dict]]:
    """Every dataset of an HDF5 file: path -> (values, attributes but the dimension-scale links)."""
    out = {}
    with h5py.File(path, "r") as f:
        def visit(name, obj):
            if isinstance(obj, h5py.Dataset):
                out[name] = (obj[()], {k: obj.attrs[k] for k in obj.attrs if k not in ("DIMENSION_LIST", "REFERENCE_LIST")})
        f.visititems(visit)
    return out


def assert_same_datasets(path_a, path_b) -> None:
    """The files have the same datasets with equal values (NaN where NaN) and attributes."""
    a, b = datasets(path_a), datasets(path_b)
    assert sorted(a) == sorted(b)
    for name in a:
        (va, attrs_a), (vb, attrs_b) = a[name], b[name]
        assert va.dtype == vb.dtype and va.shape == vb.shape, name
        if va.dtype.kind == "f":
            assert np.array_equal(va, vb, equal_nan=True), name
        else:
            assert np.array_equal(va, vb), name
        assert attrs_a.keys() == attrs_b.keys(), name
        for key in attrs_a:
            x, y = np.asarray(attrs_a[key]), np.asarray(attrs_b[key])
            assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), (name, key)


def write_yaml(path, config) -> str:
    """Write ``config`` (a mapping) as a YAML file at ``path``; return the path as a string."""
    with open(path, "w") as fh:
        yaml.safe_dump(config, fh, sort_keys=False)
    return str(path)


def one_line(text: str) -> str:
    """The only line of ``text`` (an error message must be one line)."""
    lines = text.strip().splitlines()
    assert len(lines) == 1, text
    return lines[0]
