"""HDF5 sweep files: round trip, crash safety under SIGKILL, config checks, xarray labels."""

import os
import signal
import subprocess
import sys
import textwrap
import time

import h5py
import numpy as np
import pytest

from gr_jax.storage import (
    ConfigMismatch,
    NotASweepFile,
    OutputBusy,
    OutputLock,
    ResultField,
    SweepFile,
    SweepFileExists,
    describe,
    flag_attrs,
    read_progress,
    read_sweep,
    writer_pid,
)
from gr_jax.storage import hdf5 as storage_hdf5
from gr_jax.storage.hdf5 import _flat_range_blocks

REGIMES = {"stable": 0, "limit_cycle": 1, "unbounded": 2, "disturbance_dependent": 3, "failed": 4}


def _fields(n_blade=3):
    return [
        ResultField("linear/growth_rate", np.float64, (), "Hz", "largest real part of the eigenvalues"),
        ResultField("linear/stable", bool, (), "1", "all eigenvalues in the left half plane", fill=255),
        ResultField("hb/theta_x0", np.float64, (("branch", 4),), "rad", "roll amplitude of each branch"),
        ResultField("ode/xi_amp", np.float32, (("blade", n_blade),), "rad", "lag amplitude per blade"),
        ResultField("map/regime", np.int8, (), "1", "regime code", fill=-1, attrs=flag_attrs(REGIMES)),
    ]


def _axes(n_omega=7, n_sigma=3):
    return {"Omega": np.linspace(1.2, 2.6, n_omega), "sigma": np.linspace(0.0, 1.0, n_sigma)}


def _values(start, stop):
    """Deterministic results of the flat grid indices [start, stop) (same formula in the child)."""
    k = np.arange(start, stop)
    return {
        "linear/growth_rate": 0.5 * k - 3.0,
        "linear/stable": (k % 2).astype(bool),
        "hb/theta_x0": k[:, None] + 0.25 * np.arange(4)[None, :],
        "ode/xi_amp": (2.0 * k[:, None] + np.arange(3)[None, :]).astype(np.float32),
        "map/regime": (k % 5).astype(np.int8),
    }


def _create(path, axes=None, chunk_size=4, config_hash="hash-A", **kw):
    axes = _axes() if axes is None else axes
    return SweepFile.create(
        path,
        axes=axes,
        axis_units={"Omega": "Hz", "sigma": "1"},
        fields=_fields(),
        chunk_size=chunk_size,
        config_text="grid:\n  Omega: {start: 1.2, stop: 2.6, num: 7}\n",
        config_hash=config_hash,
        attrs={"assumed_m_db": "0.1", "gr_jax_version": "test"},
        **kw,
    )


def _finish(sf):
    for index in sf.pending_chunks():
        sf.write_chunk(index, _values(*sf.chunk_bounds(index)))


def _expected_full(axes):
    shape = tuple(len(v) for v in axes.values())
    n = int(np.prod(shape))
    return {p: v.reshape(shape + v.shape[1:]) for p, v in _values(0, n).items()}


def _assert_same_files(a, b):
    """Dataset by dataset (values and attributes), axes, completion and root attributes."""
    da, db = read_sweep(a), read_sweep(b)
    assert list(da.axes) == list(db.axes)
    for name in da.axes:
        np.testing.assert_array_equal(da.axes[name], db.axes[name])
    assert da.fields.keys() == db.fields.keys() and da.grid_fields == db.grid_fields
    for path in da.fields:
        assert da[path].dtype == db[path].dtype, path
        np.testing.assert_array_equal(da[path], db[path], err_msg=path)
        assert da.field_dims[path] == db.field_dims[path]
        assert da.field_attrs[path].keys() == db.field_attrs[path].keys()
    np.testing.assert_array_equal(da.chunk_done, db.chunk_done)
    skip = {"created"}
    assert {k: str(v) for k, v in da.attrs.items() if k not in skip} == {
        k: str(v) for k, v in db.attrs.items() if k not in skip
    }


def test_flat_range_blocks_cover_the_range_in_order():
    rng = np.random.default_rng(0)
    for shape in [(7,), (7, 3), (4, 5, 6), (2, 3, 1, 5)]:
        n = int(np.prod(shape))
        for _ in range(60):
            start, stop = sorted(rng.integers(0, n + 1, size=2))
            flat = np.arange(n).reshape(shape)
            got = np.concatenate(
                [flat[tuple(slice(s, s + c) for s, c in zip(st, ct))].ravel() for st, ct in _flat_range_blocks(start, stop, shape)]
                or [np.array([], int)]
            )
            np.testing.assert_array_equal(got, np.arange(start, stop))
            assert len(_flat_range_blocks(start, stop, shape)) <= 2 * len(shape) - 1


def test_round_trip_with_extra_dims_and_ragged_last_chunk(tmp_path):
    path = tmp_path / "sweep.h5"
    axes = _axes(7, 3)  # 21 points, chunks of 4: the last one has 1 point
    with _create(path, axes) as sf:
        assert sf.n_chunks == 6 and sf.pending_chunks() == list(range(6)) and not sf.is_complete
        assert sf.chunk_bounds(5) == (20, 21)
        coords = sf.chunk_coordinates(1)  # flat 4..7 -> (1,1) (1,2) (2,0) (2,1)
        np.testing.assert_array_equal(coords["Omega"], axes["Omega"][[1, 1, 2, 2]])
        np.testing.assert_array_equal(coords["sigma"], axes["sigma"][[1, 2, 0, 1]])
        for index in [3, 0, 5, 1]:  # any order
            sf.write_chunk(index, _values(*sf.chunk_bounds(index)))
        assert sf.pending_chunks() == [2, 4]
        # the last chunk may come padded to chunk_size: the padding is dropped
        padded = _values(20, 24)
        sf.write_chunk(5, padded)
        _finish(sf)
        assert sf.chunks_complete and sf.pending_chunks() == []
        assert not sf.is_complete  # until the post-processing is recorded
        sf.mark_post_processed()
        assert sf.is_complete

    data = read_sweep(path)
    expected = _expected_full(axes)
    assert list(data.axes) == ["Omega", "sigma"] and data.grid_shape == (7, 3)
    np.testing.assert_array_equal(data.axes["Omega"], axes["Omega"])
    assert data.axis_units == {"Omega": "Hz", "sigma": "1"}
    assert data.extra_dims == {"branch": 4, "blade": 3}
    for p, v in expected.items():
        got = data[p]
        assert got.shape == v.shape, p
        np.testing.assert_array_equal(got, v.astype(got.dtype), err_msg=p)
    assert data["linear/stable"].dtype == np.uint8
    assert data["ode/xi_amp"].dtype == np.float32
    assert data.field_dims["hb/theta_x0"] == ("Omega", "sigma", "branch")
    assert data.field_dims["ode/xi_amp"] == ("Omega", "sigma", "blade")
    assert data.field_attrs["linear/growth_rate"]["units"] == "Hz"
    assert data.is_complete and data.chunks_done == 6 and data.points_done == 21
    assert data.attrs["config_hash"] == "hash-A" and data.attrs["assumed_m_db"] == "0.1"
    assert data.attrs["gr_jax_version"] == "test" and "Omega" in data.config_text
    with h5py.File(path) as f:
        assert f["axes/blade"][()].tolist() == [0, 1, 2]
        assert f["axes/branch"][()].tolist() == [0, 1, 2, 3]
        for p in expected:
            assert {"units", "description", "long_name"} <= set(f[p].attrs)
            assert f[p].id.get_create_plist().get_layout() == h5py.h5d.CONTIGUOUS


def test_unwritten_points_hold_the_fill_and_completion_counts_points(tmp_path):
    path = tmp_path / "partial.h5"
    with _create(path) as sf:
        sf.write_chunk(5, _values(20, 21))
        sf.write_chunk(0, _values(0, 4))
    data = read_sweep(path)
    assert data.chunks_done == 2 and data.points_done == 5 and not data.is_complete
    flat = data["linear/growth_rate"].ravel()
    assert np.isnan(flat[4:20]).all() and not np.isnan(flat[:4]).any()
    assert (data["map/regime"].ravel()[4:20] == -1).all()
    assert (data["linear/stable"].ravel()[4:20] == 255).all()


def test_write_chunk_checks_fields_and_shapes(tmp_path):
    with _create(tmp_path / "s.h5") as sf:
        values = _values(0, 4)
        with pytest.raises(KeyError, match="missing fields"):
            sf.write_chunk(0, {k: v for k, v in values.items() if k != "hb/theta_x0"})
        with pytest.raises(ValueError, match="hb/theta_x0 has shape"):
            sf.write_chunk(0, {**values, "hb/theta_x0": values["hb/theta_x0"][:, :3]})
        with pytest.raises(IndexError):
            sf.write_chunk(6, values)
        assert sf.pending_chunks() == list(range(6))


def test_create_refuses_an_existing_file_unless_overwrite(tmp_path):
    path = tmp_path / "s.h5"
    with _create(path) as sf:
        _finish(sf)
    with pytest.raises(SweepFileExists, match="--overwrite"):
        _create(path)
    with _create(path, config_hash="hash-B", overwrite=True) as sf:
        assert sf.pending_chunks() == list(range(6))
    assert read_sweep(path).attrs["config_hash"] == "hash-B"
    assert not os.path.exists(str(path) + ".creating")


def test_changed_config_refuses_to_resume_and_leaves_the_file_identical(tmp_path):
    path = tmp_path / "s.h5"
    with _create(path) as sf:
        sf.write_chunk(0, _values(0, 4))
    before = path.read_bytes()
    with pytest.raises(ConfigMismatch, match=r"s\.h5 was written by a different config.*--overwrite"):
        SweepFile.open_for_resume(path, "hash-B")
    assert path.read_bytes() == before
    with SweepFile.open_for_resume(path, "hash-A") as sf:
        assert sf.pending_chunks() == [1, 2, 3, 4, 5]


def test_files_that_are_not_sweeps_are_refused(tmp_path):
    plain = tmp_path / "plain.h5"
    with h5py.File(plain, "w") as f:
        f["x"] = np.arange(3)
    text = tmp_path / "notes.h5"
    text.write_text("not hdf5")
    for path in [plain, text, tmp_path / "missing.h5"]:
        with pytest.raises(NotASweepFile, match=path.name):
            SweepFile.open_for_resume(path, "hash-A")
        with pytest.raises(NotASweepFile):
            read_sweep(path)


def test_writing_chunks_changes_raw_data_bytes_only(tmp_path):
    """The premise of the crash safety: after creation no HDF5 metadata is rewritten."""
    path = tmp_path / "s.h5"
    _create(path).close()
    before = np.frombuffer(path.read_bytes(), np.uint8)
    inside = np.zeros(before.size, bool)
    with h5py.File(path) as f:

        def mark(name, obj):
            if isinstance(obj, h5py.Dataset):
                offset = obj.id.get_offset()
                inside[offset : offset + obj.id.get_storage_size()] = True

        f.visititems(mark)
    with SweepFile.open_for_resume(path, "hash-A") as sf:
        _finish(sf)
    after = np.frombuffer(path.read_bytes(), np.uint8)
    assert after.size == before.size
    changed = np.flatnonzero(after != before)
    assert changed.size > 0 and inside[changed].all()


# A child process that writes chunks and gets killed. It loads hdf5.py on its own (no JAX import:
# the module needs only numpy and h5py) so that each child starts in a fraction of a second.
CHILD = textwrap.dedent(
    """
    import importlib.util, os, signal, sys, time
    import numpy as np
    import h5py
    spec = importlib.util.spec_from_file_location("gr_jax_storage_hdf5", sys.argv[1])
    storage = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = storage
    spec.loader.exec_module(storage)

    def values(start, stop):
        k = np.arange(start, stop)
        return {
            "linear/growth_rate": 0.5 * k - 3.0,
            "linear/stable": (k % 2).astype(bool),
            "hb/theta_x0": k[:, None] + 0.25 * np.arange(4)[None, :],
            "ode/xi_amp": (2.0 * k[:, None] + np.arange(3)[None, :]).astype(np.float32),
            "map/regime": (k % 5).astype(np.int8),
        }

    mode = sys.argv[2]
    if mode == "loop":  # write every pending chunk, announce it, sleep
        path, pause, delay = sys.argv[3], float(sys.argv[4]), float(sys.argv[5])
        sf = storage.SweepFile.open_for_resume(path, "hash-A")
        for index in sf.pending_chunks():
            print("start", index, flush=True)
            chunk = values(*sf.chunk_bounds(index))
            time.sleep(delay)
            sf.write_chunk(index, chunk)
            print("done", index, flush=True)
            time.sleep(pause)
    elif mode == "killpoints":  # one forked writer per kill point, each SIGKILLs itself at step n
        for path in sys.argv[3:]:
            n = int(path.rsplit("_", 1)[1].split(".")[0])
            pid = os.fork()
            if pid == 0:
                steps = [0]
                def step():
                    if steps[0] == n:
                        os.kill(os.getpid(), signal.SIGKILL)
                    steps[0] += 1
                setitem, flush = h5py.Dataset.__setitem__, h5py.File.flush
                def counted_setitem(self, key, value):
                    step(); setitem(self, key, value)
                def counted_flush(self):
                    step(); flush(self)
                h5py.Dataset.__setitem__, h5py.File.flush = counted_setitem, counted_flush
                sf = storage.SweepFile.open_for_resume(path, "hash-A")
                index = sf.pending_chunks()[0]
                sf.write_chunk(index, values(*sf.chunk_bounds(index)))
                print("not killed", n, flush=True)
                os._exit(0)
            os.waitpid(pid, 0)
    elif mode == "create":  # SIGKILL just before the finished layout is renamed into place
        os.replace = lambda *a: os.kill(os.getpid(), signal.SIGKILL)
        storage.SweepFile.create(
            sys.argv[3], axes={"Omega": np.arange(3.0)}, axis_units={"Omega": "Hz"},
            fields=[storage.ResultField("linear/growth_rate", units="Hz")], chunk_size=2,
            config_text="", config_hash="other", attrs={"gr_jax_version": "test"}, overwrite=True,
        )
    """
)


def _child(tmp_path, *args, **popen):
    script = tmp_path / "child.py"
    script.write_text(CHILD)
    return subprocess.Popen(
        [sys.executable, str(script), storage_hdf5.__file__, *map(str, args)],
        stdout=subprocess.PIPE,
        text=True,
        **popen,
    )


def _check_killed_file(path, reference, axes):
    """A killed file opens, its done chunks hold the right data, and resuming completes it
    identically to the uninterrupted reference. Returns the pending chunks found."""
    expected = _expected_full(axes)
    with SweepFile.open_for_resume(path, "hash-A") as sf:
        pending = sf.pending_chunks()
        done = [i for i in range(sf.n_chunks) if i not in pending]
        data = read_sweep(path)
        for index in done:
            start, stop = sf.chunk_bounds(index)
            for p, v in expected.items():
                extra = v.shape[len(sf.grid_shape) :]
                got = data[p].reshape(sf.n_points, *extra)[start:stop]
                want = v.reshape(sf.n_points, *extra)[start:stop].astype(got.dtype)
                np.testing.assert_array_equal(got, want, err_msg=f"{p} chunk {index}")
        _finish(sf)
    _assert_same_files(path, reference)
    return pending


def test_sigkill_between_and_during_chunks_resumes_to_the_uninterrupted_result(tmp_path):
    axes = _axes()
    reference = tmp_path / "reference.h5"
    with _create(reference, axes) as sf:
        _finish(sf)

    path = tmp_path / "killed.h5"
    _create(path, axes).close()
    child = _child(tmp_path, "loop", path, 0.05, 0.0)
    while True:  # kill it after two chunks, in the middle of its sleep or of chunk 2
        line = child.stdout.readline()
        if line.startswith("done 1"):
            break
    time.sleep(0.03)
    os.kill(child.pid, signal.SIGKILL)
    child.wait()
    assert child.returncode == -signal.SIGKILL
    pending = _check_killed_file(path, reference, axes)
    assert pending[:1] in ([2], [3]) and pending[-1] == 5


def test_sigkill_at_every_step_of_a_chunk_write(tmp_path):
    """Deterministic kill points: before each hyperslab write, each flush and the mask write."""
    axes = _axes()
    reference = tmp_path / "reference.h5"
    with _create(reference, axes) as sf:
        _finish(sf)
    # Chunk 1 (flat 4..7 of a 7 x 3 grid) takes 2 hyperslabs per field: 10 writes, a flush, the
    # mask, a flush; kill point 13 is never reached.
    n_steps = 14
    paths = []
    for n in range(n_steps):
        p = tmp_path / f"kill_{n}.h5"
        with _create(p, axes) as sf:
            sf.write_chunk(0, _values(0, 4))
        paths.append(p)
    child = _child(tmp_path, "killpoints", *paths)
    out, _ = child.communicate(timeout=60)
    assert child.returncode == 0
    assert out.split() == ["not", "killed", str(n_steps - 1)]
    for n, p in enumerate(paths):
        pending = _check_killed_file(p, reference, axes)
        # the chunk counts as done only once its mask entry has been written (step 11)
        if n <= 11:
            assert pending[:1] == [1], (n, pending)
        elif n == 13:
            assert pending[:1] == [2], (n, pending)
        # n == 12: the mask is written but not flushed; either answer is consistent


def test_sigkill_during_large_writes(tmp_path):
    """Kill the writer as soon as chunk 1's first bytes reach the file, i.e. inside the writes."""
    axes = {"Omega": np.linspace(1.0, 3.0, 600), "sigma": np.linspace(0.0, 1.0, 250)}
    chunk_size = 40_000  # about 3 MB of results per chunk
    reference = tmp_path / "reference.h5"
    with _create(reference, axes, chunk_size=chunk_size) as sf:
        _finish(sf)
    # The watcher below must run beside the writer, not take turns with it on one CPU.
    cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    partial = 0
    for attempt in range(3):
        path = tmp_path / f"large_{attempt}.h5"
        _create(path, axes, chunk_size=chunk_size).close()
        with h5py.File(path) as f:  # where chunk 1 of the first field written lies in the file
            offset = f["linear/growth_rate"].id.get_offset() + 8 * chunk_size
        fd = os.open(path, os.O_RDONLY)
        try:
            fill = os.pread(fd, 8, offset)
            child = _child(tmp_path, "loop", path, 0.0, 0.05)  # waits 50 ms before each chunk's writes
            if len(cpus) >= 2:
                os.sched_setaffinity(child.pid, {cpus[0]})
                os.sched_setaffinity(0, {cpus[1]})  # this thread only
            while not child.stdout.readline().startswith("start 1"):
                pass
            deadline = time.monotonic() + 10.0
            while os.pread(fd, 8, offset) == fill and time.monotonic() < deadline:
                pass
            os.kill(child.pid, signal.SIGKILL)
            child.wait()
        finally:
            os.close(fd)
            if len(cpus) >= 2:
                os.sched_setaffinity(0, cpus)
        with h5py.File(path, "r") as f:  # the raw bytes: read_sweep blanks unfinished chunks
            raw = f["ode/xi_amp"][()].reshape(-1, 3)[chunk_size : 2 * chunk_size]
            chunk_1_done = bool(f["progress/chunk_done"][1])
        written = raw == _values(chunk_size, 2 * chunk_size)["ode/xi_amp"]
        partial += bool(not chunk_1_done and not written.all())
        pending = _check_killed_file(path, reference, axes)
        assert 0 not in pending and pending[-1] == 3
    # Every try above resumed to the reference whatever the kill caught. Whether a kill lands
    # inside a write is a race with the scheduler: on a loaded machine the writer may finish
    # before the watcher looks, so an uncaught race is reported, not failed (the deterministic
    # kills of test_sigkill_at_every_step_of_a_chunk_write cover every step of a chunk write).
    if partial == 0:
        pytest.skip("no kill landed inside a write on this machine's schedule; resume checked for every try")


def test_sigkill_during_creation_leaves_the_old_file(tmp_path):
    path = tmp_path / "s.h5"
    with _create(path) as sf:
        sf.write_chunk(0, _values(0, 4))
    before = path.read_bytes()
    child = _child(tmp_path, "create", path)
    child.wait(timeout=60)
    assert child.returncode == -signal.SIGKILL
    assert path.read_bytes() == before
    assert os.path.exists(str(path) + ".creating")
    with _create(path, overwrite=True) as sf:  # a later create clears the leftover
        assert sf.pending_chunks() == list(range(6))
    assert not os.path.exists(str(path) + ".creating")


def test_flag_meanings_and_free_form_groups(tmp_path):
    path = tmp_path / "s.h5"
    with _create(path) as sf:
        _finish(sf)
        lower = np.array([1.5, 1.6, 1.8])
        curve = np.array([[1.5, 0.0], [1.55, 0.5], [1.8, 1.0], [2.0, 0.7]])
        for n_rows in (2, 4):  # written twice: the second replaces the first
            sf.write_group(
                "map/boundary",
                {"Omega_lower": lower, "curve_0": curve[:n_rows]},
                dataset_attrs={"Omega_lower": {"units": "Hz"}, "curve_0": {"units": "Hz", "columns": "Omega sigma"}},
                dims={"Omega_lower": ("sigma",), "curve_0": ("point", "coordinate")},
                attrs={"method": "bisection on linear/growth_rate"},
            )
        with pytest.raises(ValueError, match="units"):
            sf.write_group("map/boundary", {"x": lower}, dataset_attrs={})
    with h5py.File(path) as f:
        regime = f["map/regime"]
        np.testing.assert_array_equal(regime.attrs["flag_values"], [0, 1, 2, 3, 4])
        assert regime.attrs["flag_meanings"] == "stable limit_cycle unbounded disturbance_dependent failed"
        assert regime.dtype == np.int8
        assert f["map/boundary"].attrs["method"].startswith("bisection")
    data = read_sweep(path)
    np.testing.assert_array_equal(data["map/boundary/curve_0"], curve)
    assert data.field_dims["map/boundary/Omega_lower"] == ("sigma",)
    assert data.field_attrs["map/boundary/curve_0"]["columns"] == "Omega sigma"
    with pytest.raises(ValueError, match="without spaces"):
        flag_attrs({"limit cycle": 1})


def test_describe_mentions_axes_analyses_and_completion(tmp_path):
    path = tmp_path / "s.h5"
    with _create(path) as sf:
        sf.write_chunk(0, _values(0, 4))
        sf.write_chunk(5, _values(20, 21))
    text = describe(path)
    assert "Omega" in text and "sigma" in text and "Hz" in text
    assert "1.2 .. 2.6" in text and "7 x 3 = 21 points" in text
    for name in ["linear:", "growth_rate", "hb:", "theta_x0", "branch", "ode:", "xi_amp", "blade", "map:"]:
        assert name in text
    assert "0=stable" in text and "4=failed" in text
    assert "2/6 chunks" in text and "5/21 points" in text and "incomplete" in text
    assert "hash-A" in text and read_sweep(path).attrs["created"] in text


def test_xarray_opens_each_group_with_labelled_dims_and_coordinates(tmp_path):
    xr = pytest.importorskip("xarray")
    pytest.importorskip("h5netcdf")
    path = tmp_path / "s.h5"
    axes = _axes()
    with _create(path, axes) as sf:
        _finish(sf)
        sf.write_group(
            "map/boundary",
            {"Omega_lower": np.array([1.5, 1.6, 1.8]), "curve_0": np.zeros((4, 2))},
            dataset_attrs={"Omega_lower": {"units": "Hz"}, "curve_0": {"units": "Hz"}},
            dims={"Omega_lower": ("sigma",)},
        )
    expected = _expected_full(axes)
    layout = {
        "linear": {"growth_rate": ("Omega", "sigma"), "stable": ("Omega", "sigma")},
        "hb": {"theta_x0": ("Omega", "sigma", "branch")},
        "ode": {"xi_amp": ("Omega", "sigma", "blade")},
        "map": {"regime": ("Omega", "sigma")},
    }
    for group, variables in layout.items():
        with xr.open_dataset(path, engine="h5netcdf", group=group) as ds:
            assert set(ds.data_vars) == set(variables)
            for name, dims in variables.items():
                assert ds[name].dims == dims
                np.testing.assert_array_equal(ds[name].values, expected[f"{group}/{name}"].astype(ds[name].dtype))
                assert "units" in ds[name].attrs
            np.testing.assert_array_equal(ds["Omega"].values, axes["Omega"])
            np.testing.assert_array_equal(ds["sigma"].values, axes["sigma"])
            assert ds["Omega"].attrs["units"] == "Hz"
    with xr.open_dataset(path, engine="h5netcdf", group="hb") as ds:
        assert ds["branch"].values.tolist() == [0, 1, 2, 3]
        assert float(ds["theta_x0"].sel(Omega=axes["Omega"][2], sigma=0.5, branch=1)) == 7 + 0.25
    with xr.open_dataset(path, engine="h5netcdf", group="map") as ds:
        assert ds["regime"].attrs["flag_meanings"].split()[0] == "stable"
    with xr.open_dataset(path, engine="h5netcdf", group="map/boundary") as ds:
        assert ds["Omega_lower"].dims == ("sigma",) and "sigma" in ds.coords
        assert ds["curve_0"].dims == ("curve_0_dim0", "curve_0_dim1")
    with xr.open_dataset(path, engine="h5netcdf") as ds:
        assert ds.attrs["config_hash"] == "hash-A"
    tree = xr.open_datatree(path, engine="h5netcdf")
    assert tree["linear"]["growth_rate"].dims == ("Omega", "sigma")
    assert tree["progress"]["chunk_done"].values.all()
    tree.close()


def test_nested_result_groups_and_coordinate_variables(tmp_path):
    """Fields deeper than one group (ode/history/*) and free-form data beside them, as the runner
    writes them; a free-form dataset named after its only dimension becomes its coordinate."""
    path = tmp_path / "s.h5"
    axes = {"Omega": np.array([1.5, 2.0, 2.5])}
    fields = [
        ResultField("ode/history/theta_x", np.float64, (("time", 5),), "rad", "roll angle history"),
        ResultField("ode/history/xi", np.float64, (("time", 5), ("blade", 3)), "rad", "lag histories"),
    ]
    with SweepFile.create(
        path, axes=axes, axis_units={"Omega": "Hz"}, fields=fields, chunk_size=2,
        config_text="", config_hash="h", attrs={"gr_jax_version": "test"},
    ) as sf:
        for index in sf.pending_chunks():
            start, stop = sf.chunk_bounds(index)
            k = np.arange(start, stop, dtype=float)
            sf.write_chunk(index, {
                "ode/history/theta_x": k[:, None] + np.arange(5),
                "ode/history/xi": np.broadcast_to(k[:, None, None], (stop - start, 5, 3)),
            })
        assert sf.points_done() == 3
        times = np.linspace(0.0, 1.0, 5)
        sf.write_group("ode/history", {"t": times}, dataset_attrs={"t": {"units": "s"}}, dims={"t": ("time",)})
        sf.write_group("map/boundary", {"sigma_values": np.array([0.0, 1.0]), "lower": np.array([1.6, 1.7])},
                       dataset_attrs={"sigma_values": {"units": "1"}, "lower": {"units": "Hz"}},
                       dims={"sigma_values": ("sigma_values",), "lower": ("sigma_values",)})
        with pytest.raises(ValueError, match="result field"):
            sf.write_group("ode/history", {"theta_x": times}, dataset_attrs={"theta_x": {"units": "rad"}})
    data = read_sweep(path)
    assert data.grid_fields == ("ode/history/theta_x", "ode/history/xi")
    assert data.field_dims["ode/history/xi"] == ("Omega", "time", "blade")
    assert data.field_dims["ode/history/t"] == ("time",)
    np.testing.assert_array_equal(data["ode/history/t"], times)
    np.testing.assert_array_equal(data["ode/history/theta_x"][2], 2 + np.arange(5))
    assert data.field_dims["map/boundary/lower"] == ("sigma_values",)
    assert "map/boundary/sigma_values" in data.fields
    xr = pytest.importorskip("xarray")
    pytest.importorskip("h5netcdf")
    with xr.open_dataset(path, engine="h5netcdf", group="ode/history") as ds:
        assert ds["xi"].dims == ("Omega", "time", "blade") and ds["t"].dims == ("time",)
        np.testing.assert_array_equal(ds["Omega"].values, axes["Omega"])
    with xr.open_dataset(path, engine="h5netcdf", group="map/boundary") as ds:
        assert ds["lower"].dims == ("sigma_values",) and "sigma_values" in ds.coords


def test_output_lock_is_exclusive_released_and_taken_over_when_stale(tmp_path):
    path = str(tmp_path / "s.h5")
    assert writer_pid(path) is None
    with OutputLock(path) as lock:
        assert writer_pid(path) == os.getpid()
        with open(lock.lock_path) as fh:
            assert fh.read().strip() == str(os.getpid())
        with pytest.raises(OutputBusy, match=rf"s\.h5 is being written by another run \(pid {os.getpid()}\)"):
            OutputLock(path).acquire()  # another open file description: flock conflicts in-process too
    assert not os.path.exists(path + ".lock") and writer_pid(path) is None
    # A killed holder leaves its lock file, unlocked: the next run takes it over.
    with open(path + ".lock", "w") as fh:
        fh.write("999999\n")
    assert writer_pid(path) is None
    with OutputLock(path):
        assert writer_pid(path) == os.getpid()
    assert not os.path.exists(path + ".lock")


def test_read_progress_and_post_processing_marker(tmp_path):
    path = tmp_path / "s.h5"
    with _create(path) as sf:
        _finish(sf)
        assert sf.chunks_complete and not sf.post_processed
    stored = read_progress(path)
    assert stored.config_hash == "hash-A" and stored.chunk_size == 4 and stored.n_points == 21
    assert stored.chunks_complete and not stored.is_complete
    assert "chunks complete, post-processing pending" in describe(path)
    with SweepFile.open_for_resume(path, "hash-A") as sf:
        sf.mark_post_processed()
    assert read_progress(path).is_complete and read_sweep(path).is_complete
    assert describe(path).endswith("(100.0%), complete")
    with _create(tmp_path / "partial.h5") as sf:
        sf.write_chunk(0, _values(0, 4))
        with pytest.raises(ValueError, match="5 chunks are not written yet"):
            sf.mark_post_processed()


def test_format_1_files_without_post_done_count_their_chunks(tmp_path):
    """Files written before /progress/post_done: complete when every chunk is."""
    path = tmp_path / "old.h5"
    with _create(path) as sf:
        _finish(sf)
    with h5py.File(path, "r+") as f:
        del f["progress/post_done"]
        f.attrs["gr_jax_format_version"] = 1
    assert read_sweep(path).is_complete and read_progress(path).is_complete
    with SweepFile.open_for_resume(path, "hash-A") as sf:
        assert sf.is_complete
        sf.mark_post_processed()  # nothing to record
    assert describe(path).endswith("(100.0%), complete")


# --------------------------------------------------------------------------------------------
# Stages: datasets over work items of their own, written chunk by chunk under their own mask


def _stage_fields():
    from gr_jax.storage import StageField

    return [
        StageField("lower", np.float64, ("sigma", "band"), (2,), {"units": "Hz", "description": "band edges"}),
        StageField("count", np.int64, ("sigma",), (), {"units": "1", "description": "bands"}),
        StageField("ok", bool, ("sigma",), (), {"units": "1", "description": "found"}),
    ]


def _stage_values(start, stop):
    k = np.arange(start, stop)
    return {"lower": k[:, None] + 0.5 * np.arange(2)[None, :], "count": k * 10, "ok": k % 2 == 0}


def test_a_stage_is_written_chunk_by_chunk_and_resumes(tmp_path):
    path = tmp_path / "s.h5"
    with _create(path) as sf:
        _finish(sf)
        assert not sf.has_stage("edges")
        sf.begin_stage("edges", group="map/edges", item_shape=(3,), chunk_size=2, fields=_stage_fields(),
                       attrs={"axis": "sigma"})
        assert sf.pending_stage_chunks("edges") == [0, 1] and not sf.stage_complete("edges")
        sf.write_stage_chunk("edges", 0, _stage_values(0, 2))
    stored = read_sweep(path)
    assert list(stored.stage_done) == ["edges"] and stored.stage_done["edges"].tolist() == [True, False]
    assert stored["map/edges/lower"][:2].tolist() == [[0.0, 0.5], [1.0, 1.5]]
    assert np.isnan(stored["map/edges/lower"][2]).all()  # unfinished: the fill, not raw bytes
    assert stored["map/edges/count"].tolist() == [0, 10, -1] and stored["map/edges/ok"].tolist() == [1, 0, 255]
    assert stored.field_dims["map/edges/lower"] == ("sigma", "band")
    assert "  stage edges: 1/2 chunks written" in describe(path)
    with SweepFile.open_for_resume(path, "hash-A") as sf:
        # begun already: kept with its own chunking
        sf.begin_stage("edges", group="map/edges", item_shape=(3,), chunk_size=3, fields=_stage_fields())
        assert sf.stage_chunk_size("edges") == 2 and sf.pending_stage_chunks("edges") == [1]
        sf.write_stage_chunk("edges", 1, {k: np.concatenate([v, v[-1:]]) for k, v in _stage_values(2, 3).items()})
        assert sf.stage_complete("edges")
        sf.mark_post_processed()
    stored = read_sweep(path)
    assert stored.is_complete and stored["map/edges/count"].tolist() == [0, 10, 20]
    assert "stage edges" not in describe(path)
    with h5py.File(path, "r") as f:
        assert f.attrs["gr_jax_format_version"] == 3
        assert dict(f["map/edges"].attrs) == {"axis": "sigma"}
        lower = f["map/edges/lower"]
        assert {k for k in lower.attrs} == {"units", "description", "DIMENSION_LIST"}
        assert lower.dims[0][0].name == "/axes/sigma"  # a grid axis of the size: its coordinates
        assert f["progress/stage_edges"].attrs["n_items"] == 3


def test_format_2_files_read_and_describe_as_before(tmp_path):
    """Files written before the stages had their own masks: no /progress/stage_*."""
    path = tmp_path / "v2.h5"
    with _create(path) as sf:
        _finish(sf)
        sf.mark_post_processed()
    with h5py.File(path, "r+") as f:
        f.attrs["gr_jax_format_version"] = 2
    stored = read_sweep(path)
    assert stored.is_complete and stored.stage_done == {} and read_progress(path).stage_done == {}
    assert describe(path).endswith("(100.0%), complete")
    with SweepFile.open_for_resume(path, "hash-A") as sf:
        assert sf.is_complete and not sf.has_stage("threshold")


# --------------------------------------------------------------------------------------------
# Group attributes: the friction model of /ode


def test_group_attrs_are_written_at_creation_read_back_and_described(tmp_path):
    path = tmp_path / "s.h5"
    friction = {"friction": "stick_slip", "stick_band": 1e-6}
    with _create(path, group_attrs={"ode": friction}) as sf:
        _finish(sf)
        sf.mark_post_processed()
    with h5py.File(path, "r") as f:
        assert dict(f["ode"].attrs) == friction
        assert f.attrs["gr_jax_format_version"] == 3  # attributes only: no new format
    stored = read_sweep(path)
    assert stored.group_attrs == {"ode": friction}
    lines = describe(path).splitlines()
    at = lines.index("  ode:")
    assert lines[at + 1] == "    friction: stick_slip (exact stick and slip, stick band 1e-06 rad/s)"
    assert sum(line.strip().startswith("friction:") for line in lines) == 1


@pytest.mark.parametrize("attrs, line", [
    ({"friction": "smoothed", "sign_smoothing": 0.01},
     "friction: smoothed (tanh(v/v_s) in place of sign(v), v_s = 0.01 rad/s)"),
    ({"friction": "none"}, "friction: none (no friction element)"),
])
def test_the_friction_line_of_each_model(tmp_path, attrs, line):
    path = tmp_path / "s.h5"
    with _create(path, group_attrs={"ode": attrs}) as sf:
        _finish(sf)
    assert f"    {line}" in describe(path).splitlines()
    assert read_sweep(path).group_attrs["ode"] == attrs


def test_files_without_group_attrs_read_and_describe_as_before(tmp_path):
    """A file written before /ode said its friction model: no group attribute, no friction line."""
    path = tmp_path / "old.h5"
    with _create(path) as sf:
        _finish(sf)
        sf.mark_post_processed()
    stored = read_sweep(path)
    assert stored.group_attrs == {}
    text = describe(path)
    assert "friction:" not in text and text.endswith("(100.0%), complete")


def test_group_attrs_need_a_result_group(tmp_path):
    with pytest.raises(ValueError, match="group_attrs: 'lyapunov' holds no result field"):
        _create(tmp_path / "s.h5", group_attrs={"lyapunov": {"friction": "none"}})
    assert not (tmp_path / "s.h5").exists()
