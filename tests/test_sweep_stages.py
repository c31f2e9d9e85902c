"""The stages after the grid (thresholds, branches, the boundary) as chunks of the sweep machinery:
a threshold-only sweep runs no point kernel, its stage is written chunk by chunk under its own
mask, a run killed with SIGKILL between two threshold chunks resumes to the identical file, and
``compute_sweep`` gives the file's arrays. (The cluster path: tests/test_scale_out.py.)

The threshold sweep is small: two rotor speeds, a short bisection, one column per chunk.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap

import h5py
import numpy as np
import pytest

from gr_jax import cli
from gr_jax.storage import SweepFile, describe, read_sweep
from gr_jax.sweep import runner
from gr_jax.sweep.compute import compute_sweep
from gr_jax.sweep.spec import load_spec
from gr_jax.sweep.stages import sweep_stages
from gr_jax.sweep.thresholds import threshold_columns
from sweep_files import assert_same_datasets, write_yaml

#: Thresholds only, over two speeds: two chunks of one column each.
THRESHOLD_ONLY = {
    "title": "thresholds only",
    "model": {"preset": "tang_dowell_1986", "blade_damper": "dry_friction", "params": {"m_db": 0.025, "m_hx": 0.5}},
    "grid": {"Omega": [1.78, 2.2]},
    "analyses": {"threshold": {"n_bisect": 6, "lower": 0.05, "upper": 1.0, "t_end": 40.0}},
    "output": "thr.h5",
    "run": {"chunk_size": 1},
}


@pytest.fixture(scope="module")
def threshold_run(tmp_path_factory):
    """One uninterrupted run of THRESHOLD_ONLY, with no point kernel allowed."""
    folder = tmp_path_factory.mktemp("stages")
    config = write_yaml(folder / "thr.yaml", THRESHOLD_ONLY)
    out = str(folder / "thr.h5")
    original = runner.make_chunk_kernel

    def refused(*args, **kwargs):
        raise AssertionError("a sweep without point analyses compiled a point kernel")

    runner.make_chunk_kernel = refused
    try:
        assert cli.main(["run", config, "--out", out, "--no-plots", "--quiet"]) == 0
    finally:
        runner.make_chunk_kernel = original
    return {"config": config, "path": out, "folder": folder}


def test_a_threshold_only_sweep_runs_no_point_kernel_and_has_its_stage_mask(threshold_run):
    data = read_sweep(threshold_run["path"])
    assert data.is_complete
    assert np.array_equal(data["map/regime"], np.full((2,), -1, np.int8))
    assert list(data.stage_done) == ["threshold"] and data.stage_done["threshold"].tolist() == [True, True]
    assert data["threshold/threshold"].shape == (2,) and np.all(np.isfinite(data["threshold/threshold"]))
    assert data.field_dims["threshold/threshold"] == ("Omega",)
    with h5py.File(threshold_run["path"], "r") as f:
        assert f.attrs["gr_jax_format_version"] == 3
        mask = f["progress/stage_threshold"]
        assert mask.attrs["chunk_size"] == 1 and mask.attrs["n_items"] == 2 and mask.attrs["group"] == "threshold"
        assert sorted(f["threshold"].attrs) == ["shape"]
        assert sorted(f["threshold/status"].attrs) == ["DIMENSION_LIST", "description", "flag_meanings",
                                                        "flag_values", "units"]


def test_stage_chunks_equal_the_columns_computed_at_once(threshold_run):
    spec = load_spec(threshold_run["config"])
    data = read_sweep(threshold_run["path"])
    whole = threshold_columns(spec)
    assert whole.pop("axes") == ["Omega"]
    for name, values in whole.items():
        np.testing.assert_allclose(data[f"threshold/{name}"], values, rtol=1e-12, atol=0, err_msg=name)


def test_compute_sweep_gives_the_stage_arrays_of_the_file(threshold_run):
    result = compute_sweep(load_spec(threshold_run["config"]))
    data = read_sweep(threshold_run["path"])
    assert sorted(result.fields) == sorted(data.fields)
    for name, values in data.fields.items():
        assert result[name].dtype == values.dtype, name
        assert np.array_equal(result[name], values, equal_nan=values.dtype.kind == "f"), name
        assert result.field_dims[name] == data.field_dims[name], name
    assert result.group_attrs["threshold"] == {"shape": "roll"}


KILLABLE = textwrap.dedent("""
    import sys, time
    from gr_jax.storage import hdf5

    original = hdf5.SweepFile.write_stage_chunk

    def write_then_wait(self, name, index, values):
        # Test-only: announce each stage chunk once it is written and marked, then wait to be killed.
        original(self, name, index, values)
        print(f"STAGE-CHUNK-DONE {name} {index}", flush=True)
        time.sleep(120)

    hdf5.SweepFile.write_stage_chunk = write_then_wait
    from gr_jax.cli import main
    sys.exit(main(sys.argv[1:]))
""")


def test_a_run_killed_between_threshold_chunks_resumes_to_the_identical_file(threshold_run, tmp_path, monkeypatch,
                                                                              capsys):
    out = str(tmp_path / "killed.h5")
    script = tmp_path / "killable.py"
    script.write_text(KILLABLE)
    proc = subprocess.Popen([sys.executable, str(script), "run", threshold_run["config"], "--out", out, "--no-plots",
                             "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = ""
        for line in proc.stdout:
            if line.startswith("STAGE-CHUNK-DONE"):
                break
        assert line.strip() == "STAGE-CHUNK-DONE threshold 0", proc.stderr.read() if proc.poll() is not None else line
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdout.close()
        proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL
    data = read_sweep(out)
    assert data.chunks_complete and not data.is_complete
    assert data.stage_done["threshold"].tolist() == [True, False]
    assert np.isfinite(data["threshold/threshold"][0])
    assert np.isnan(data["threshold/threshold"][1]) and data["threshold/status"][1] == -1  # blank, not raw bytes
    text = describe(out)
    assert "post-processing pending" in text and "stage threshold: 1/2 chunks written" in text

    written = []
    original = SweepFile.write_stage_chunk
    monkeypatch.setattr(SweepFile, "write_stage_chunk",
                        lambda self, name, index, values: (written.append((name, index)), original(self, name, index, values)))
    grid_writes = []
    original_chunk = SweepFile.write_chunk
    monkeypatch.setattr(SweepFile, "write_chunk", lambda self, i, v: (grid_writes.append(i), original_chunk(self, i, v)))
    assert cli.main(["run", threshold_run["config"], "--out", out, "--no-plots", "--quiet"]) == 0
    capsys.readouterr()
    assert written == [("threshold", 1)] and grid_writes == []
    assert read_sweep(out).is_complete
    assert_same_datasets(threshold_run["path"], out)


def test_the_stages_of_a_sweep():
    spec = load_spec(os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "sweeps",
                                  "branches_hydraulic.yaml"))
    stages = sweep_stages(spec)
    assert [s.name for s in stages] == ["branches"]
    (branches,) = stages
    assert list(branches.items) == ["sigma"] and branches.item_shape == (3,) and branches.chunk_size == 3
    dims = {f.name: f.dims for f in branches.fields}
    assert dims["theta_x0"] == ("sigma", "branch_index", "point") and dims["n_points"] == ("sigma", "branch_index")
