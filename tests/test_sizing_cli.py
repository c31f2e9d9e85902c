"""``gr-jax size`` end to end on a small problem: the smallest sigma with the
peak roll limit cycle <= 1 rad over 15 speeds, with the time-integration check and a nested
brute-force grid through the sweep engine; the HDF5 layout, the plots, the progress lines, and
the refusals that protect files already written.

One ``gr-jax size`` run (in-process, module fixture) serves every test but the refusals, which
stop before any work.
"""

from __future__ import annotations

import contextlib
import io
import os

import h5py
import matplotlib
import numpy as np
import pytest
import yaml

matplotlib.use("Agg")

from gr_jax import cli
from gr_jax.sizing import checks

PROBLEM = {
    "title": "small sizing problem",
    "model": {"preset": "tang_dowell_1986", "blade_damper": "hydraulic", "params": {"m_hx": 0.5}},
    "design": {"sigma": {"init": 0.5, "lower": 0.05, "upper": 5.0}},
    "speeds": {"start": 1.3, "stop": 2.4, "num": 15},
    "objective": {"minimize": "size"},
    "constraints": {"peak_roll_amplitude": {"max": 1.0}},
    "check": {"time_integration": True, "speeds": 3, "grid": 9},
    "output": "small.h5",
}


def _run(argv):
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        code = cli.main(argv)
    return code, stdout.getvalue(), stderr.getvalue()


@pytest.fixture(scope="module")
def sized(tmp_path_factory):
    folder = tmp_path_factory.mktemp("size")
    config = folder / "small.yaml"
    config.write_text(yaml.safe_dump(PROBLEM, sort_keys=False))
    out = str(folder / "out" / "small.h5")
    code, stdout, stderr = _run(["size", str(config), "--out", out])
    return {"code": code, "stdout": stdout, "stderr": stderr, "out": out, "config": str(config), "folder": folder}


def test_converges_with_one_progress_line_per_iteration(sized):
    assert sized["code"] == 0, sized["stderr"]
    with h5py.File(sized["out"]) as f:
        iterations = int(f["sizing"].attrs["iterations"])
        assert bool(f["sizing"].attrs["converged"])
        assert f["sizing"].attrs["residual"] < f["sizing"].attrs["tol"]
    lines = [line for line in sized["stderr"].splitlines() if line.startswith("iter ")]
    assert len(lines) == iterations
    assert all("sigma=" in line and "peak_roll_amplitude" in line for line in lines)


def test_file_layout_units_and_history(sized):
    with h5py.File(sized["out"]) as f:
        assert f.attrs["gr_jax_format"] == "gr_jax.sizing"
        assert yaml.safe_load(f.attrs["config"]) == PROBLEM
        s = f["sizing"]
        n = int(s.attrs["iterations"])
        for name in ("sigma", "size", "peak_roll_amplitude", "peak_roll_amplitude_exact"):
            assert s["optimum"][name].shape == () and s["initial"][name].shape == ()
        assert s["initial/sigma"][()] == 0.5
        for name in ("objective", "residual", "penalty", "p", "sigma", "peak_roll_amplitude"):
            assert s["history"][name].shape == (n,)
        assert s["history/constraints"].shape == (n, 1)
        np.testing.assert_allclose(s["history/sigma"][-1], s["optimum/sigma"][()])
        assert s["curves/optimum/theta_x0"].shape[0] == 15
        missing = []
        f.visititems(lambda name, obj: missing.append(name) if isinstance(obj, h5py.Dataset)
                     and not {"units", "description"} <= set(obj.attrs) else None)
        assert not missing


def test_optimum_holds_by_time_integration_and_beats_the_grid(sized):
    with h5py.File(sized["out"]) as f:
        sigma = float(f["sizing/optimum/sigma"][()])
        exact = float(f["sizing/optimum/peak_roll_amplitude_exact"][()])
        ti = f["sizing/check/time_integration"]
        holds = bool(ti.attrs["holds"])
        roll, hb_roll = ti["roll_amplitude"][()], ti["hb_roll_amplitude"][()]
        grid = dict(f["sizing/check/grid"].attrs)
    # The optimum is on the constraint (smooth max = 1): the exact maximum over the 15 speeds is
    # below 1 by at most the p-norm's conservatism, 15^(1/p) - 1 <= 0.27 % at p = 1024 and the
    # stated gap tolerance 2e-3 at the last stage.
    assert 1.0 - 2.5e-3 <= exact <= 1.0
    # Time integration from the largest harmonic-balance cycle: harmonic balance keeps one
    # harmonic, the settled amplitude is within TIME_INTEGRATION_TOLERANCE (5 %) of it.
    assert holds
    np.testing.assert_allclose(roll, hb_roll, rtol=checks.TIME_INTEGRATION_TOLERANCE)
    # The nested brute-force grid (sweep engine, exact maxima): its best feasible objective within
    # 1 % of the optimum, and no grid point better than the optimum beyond the grid's resolution.
    assert grid["better"] == 0
    assert abs(grid["ratio"] - 1.0) < 0.01
    assert grid["resolution"] <= 0.01
    assert grid["ratio"] >= 1.0 - grid["resolution"]
    assert 0.3 < sigma < 3.0


def test_plots_and_summary(sized):
    plots = sorted(os.listdir(os.path.join(os.path.dirname(sized["out"]), "small_plots")))
    assert plots == [f"small_sizing_{k}.{e}" for k in ("amplitude", "convergence") for e in ("pdf", "png")]
    assert "brute-force grid: best feasible" in sized["stdout"]
    code, stdout, _ = _run(["info", sized["out"]])
    assert code == 0 and "gr_jax sizing file" in stdout and "sigma" in stdout
    code, stdout, _ = _run(["validate", sized["config"]])
    assert code == 0 and "valid sizing file" in stdout


def test_refusals_leave_files_untouched(sized, tmp_path):
    before = open(sized["out"], "rb").read()
    code, _, stderr = _run(["size", sized["config"], "--out", sized["out"]])
    assert code == 2 and "--overwrite" in stderr
    foreign = tmp_path / "foreign.h5"
    with h5py.File(foreign, "w") as f:
        f["x"] = np.arange(3)
    foreign_bytes = foreign.read_bytes()
    code, _, stderr = _run(["size", sized["config"], "--out", str(foreign), "--overwrite"])
    assert code == 2 and "not a gr_jax sizing file" in stderr
    assert foreign.read_bytes() == foreign_bytes
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({**PROBLEM, "constraints": {"peak_roll": {"max": 1.0}}}))
    code, _, stderr = _run(["size", str(bad), "--out", str(tmp_path / "x.h5")])
    assert code == 2 and "constraints.peak_roll" in stderr and len(stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x.h5").exists()
    code, _, stderr = _run(["size", sized["config"], "--out", str(tmp_path / "y.h5"), "--check-grid", "2"])
    assert code == 2 and "--check-grid" in stderr
    assert open(sized["out"], "rb").read() == before
