"""The ``gr-jax`` command end to end on a tiny config: run, validate, info, plot, figures, --help,
and the exit codes (0 success, 1 failure, 2 bad input).

Most commands run in-process through ``gr_jax.cli.main`` (no JAX re-import); one exit-code check
goes through the installed console script. The compiled kernel is reused within the process
(``gr_jax.sweep.kernel`` keeps one per kernel key).
"""

from __future__ import annotations

import contextlib
import io
import os
import shutil
import subprocess

import h5py
import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

from sweep_files import one_line, write_yaml
from gr_jax import cli

TINY = {
    "title": "tiny CLI sweep",
    "model": {"preset": "tang_dowell_1986", "blade_damper": "hydraulic", "params": {"m_hx": 0.5}},
    "grid": {"Omega": [1.0, 1.5, 2.65], "sigma": [0.2, 1.0]},
    "analyses": {"linear": {}, "hb": {"max_branches": 2}},
    "output": "tiny.h5",
    "plots": ["amplitude", "map"],
    "run": {"chunk_size": 4},
}




@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """``gr-jax run CONFIG --out OUT`` once; its exit code, output and files."""
    folder = tmp_path_factory.mktemp("cli")
    config = write_yaml(folder / "tiny.yaml", TINY)
    out = str(folder / "result" / "tiny.h5")
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        code = cli.main(["run", config, "--out", out])
    return {"code": code, "out": out, "config": config, "folder": folder, "stdout": stdout.getvalue(),
            "stderr": stderr.getvalue()}




# --------------------------------------------------------------------------------------------
# run


def test_run_writes_file_and_plots(tiny_run):
    assert tiny_run["code"] == 0, tiny_run["stderr"]
    out = tiny_run["out"]
    with h5py.File(out, "r") as f:
        assert f["progress/chunk_done"][()].all()
        assert f["linear/growth_rate"].shape == (3, 2)
        assert f["hb/theta_x0"].shape == (3, 2, 2)
        assert np.isfinite(f["linear/growth_rate"][()]).all()
        assert f.attrs["title"] == "tiny CLI sweep"
    plots = os.path.join(os.path.dirname(out), "tiny_plots")
    for kind in TINY["plots"]:
        for ext in ("png", "pdf"):
            path = os.path.join(plots, f"tiny_{kind}.{ext}")
            assert os.path.getsize(path) > 1000, path
            assert f"wrote {path}" in tiny_run["stdout"]
    with open(os.path.join(plots, "tiny_map.png"), "rb") as fh:
        assert fh.read(8) == b"\x89PNG\r\n\x1a\n"
    with open(os.path.join(plots, "tiny_map.pdf"), "rb") as fh:
        assert fh.read(5) == b"%PDF-"
    # progress and the summary
    assert "6 points in 2 chunks of 4" in tiny_run["stderr"]
    assert "points/s" in tiny_run["stderr"]
    assert "2 of 2 chunks computed now" in tiny_run["stdout"]
    assert "disturbance_dependent" in tiny_run["stdout"] and "limit_cycle" in tiny_run["stdout"]


def test_rerun_of_a_complete_file_computes_nothing(tiny_run, capsys):
    before = h5py.File(tiny_run["out"], "r")
    growth = before["linear/growth_rate"][()]
    before.close()
    assert cli.main(["run", tiny_run["config"], "--out", tiny_run["out"], "--no-plots", "--quiet"]) == 0
    out = capsys.readouterr()
    assert "0 of 2 chunks computed now (resumed)" in out.out
    assert out.err == ""  # --quiet: no progress bar
    with h5py.File(tiny_run["out"], "r") as f:
        np.testing.assert_array_equal(f["linear/growth_rate"][()], growth)


@pytest.mark.parametrize("extra, message", [
    (["--chunk-size", "0"], "--chunk-size: must be a positive integer, got 0"),
    (["--out", "result.txt"], "--out: must end in .h5 or .hdf5"),
])
def test_run_bad_options_exit_2(tiny_run, tmp_path, monkeypatch, capsys, extra, message):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["run", tiny_run["config"], *extra]) == 2
    assert message in one_line(capsys.readouterr().err)
    assert os.listdir(tmp_path) == []


def test_run_missing_config_exits_2(tmp_path, capsys):
    assert cli.main(["run", str(tmp_path / "nope.yaml")]) == 2
    assert "cannot read the sweep file" in one_line(capsys.readouterr().err)


def test_run_over_a_foreign_file_fails_without_touching_it(tiny_run, tmp_path, capsys):
    out = tmp_path / "foreign.h5"
    with h5py.File(out, "w") as f:
        f["data"] = np.arange(3)
    before = out.read_bytes()
    code = cli.main(["run", tiny_run["config"], "--out", str(out), "--no-plots", "--quiet"])
    assert code in (1, 2)
    assert "not a gr_jax sweep file" in one_line(capsys.readouterr().err)
    assert out.read_bytes() == before


# --------------------------------------------------------------------------------------------
# validate


def test_validate_good_config(tiny_run, capsys):
    assert cli.main(["validate", tiny_run["config"]]) == 0
    line = one_line(capsys.readouterr().out)
    assert "valid" in line and "6 points" in line and "Omega[3]" in line and "sigma[2]" in line


def test_validate_bad_config_console_script(tmp_path):
    config = dict(TINY, grid={"Omega": {"start": 1.0, "stop": 2.0, "num": -3}})
    path = write_yaml(tmp_path / "bad.yaml", config)
    proc = subprocess.run(["gr-jax", "validate", path], capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 2
    assert proc.stdout == ""
    line = one_line(proc.stderr)
    assert line.endswith("grid.Omega.num: must be a positive integer, got -3")
    assert path in line
    assert os.listdir(tmp_path) == ["bad.yaml"]


def test_validate_bad_config_in_process(tmp_path, capsys):
    config = dict(TINY, analyses={"odee": {}})
    assert cli.main(["validate", write_yaml(tmp_path / "bad.yaml", config)]) == 2
    assert "analyses.odee: unknown key (did you mean 'ode'?)" in one_line(capsys.readouterr().err)


# --------------------------------------------------------------------------------------------
# info, plot


def test_info_shows_axes_analyses_and_completion(tiny_run, capsys):
    assert cli.main(["info", tiny_run["out"]]) == 0
    text = capsys.readouterr().out
    assert "3 x 2 = 6 points" in text
    assert "Omega" in text and "1 .. 2.65 Hz" in text
    assert "sigma" in text and "0.2 .. 1 1/rad" in text
    assert "growth_rate" in text and "theta_x0" in text and "regime" in text
    assert "completion: 2/2 chunks of 4 points, 6/6 points (100.0%), complete" in text


def test_info_of_a_partial_file_shows_pending(tiny_run, tmp_path, capsys):
    partial = str(tmp_path / "partial.h5")
    shutil.copy(tiny_run["out"], partial)
    with h5py.File(partial, "r+") as f:
        f["progress/chunk_done"][1] = 0
    assert cli.main(["info", partial]) == 0
    text = capsys.readouterr().out
    line = next(line for line in text.splitlines() if line.startswith("completion:"))
    assert line.startswith("completion: 1/2 chunks of 4 points, 4/6 points")
    assert not line.endswith(", complete")


@pytest.mark.parametrize("command", ["info", "plot"])
def test_missing_file_exits_2(tmp_path, capsys, command):
    assert cli.main([command, str(tmp_path / "missing.h5")]) == 2
    assert "no such file" in one_line(capsys.readouterr().err)


def test_info_of_a_non_sweep_file_exits_2(tmp_path, capsys):
    path = tmp_path / "other.h5"
    with h5py.File(path, "w") as f:
        f["x"] = 1.0
    assert cli.main(["info", str(path)]) == 2
    assert "not a gr_jax sweep file" in one_line(capsys.readouterr().err)


def test_plot_map_writes_png_and_pdf(tiny_run, tmp_path, capsys):
    out = tmp_path / "plots"
    assert cli.main(["plot", tiny_run["out"], "--kind", "map", "--kind", "growth_rate", "--out", str(out)]) == 0
    assert sorted(os.listdir(out)) == ["tiny_growth_rate.pdf", "tiny_growth_rate.png", "tiny_map.pdf", "tiny_map.png"]
    assert all(os.path.getsize(out / name) > 1000 for name in os.listdir(out))
    assert capsys.readouterr().out.count("wrote ") == 4


def test_plot_unknown_kind_exits_2(tiny_run, tmp_path, capsys):
    out = tmp_path / "plots"
    assert cli.main(["plot", tiny_run["out"], "--kind", "mapp", "--out", str(out)]) == 2
    assert "unknown plot kind 'mapp'" in one_line(capsys.readouterr().err)
    assert not out.exists()


def test_plot_kind_without_data_exits_2(tiny_run, tmp_path, capsys):
    # no time integration in this file: nothing to draw a time history of
    assert cli.main(["plot", tiny_run["out"], "--kind", "time_history", "--out", str(tmp_path / "p")]) == 2
    assert "needs dataset 'ode/history/t'" in one_line(capsys.readouterr().err)


# --------------------------------------------------------------------------------------------
# help, no command


@pytest.mark.parametrize("argv", [["--help"], ["run", "--help"], ["validate", "--help"], ["info", "--help"],
                                  ["plot", "--help"], ["figures", "--help"], ["examples", "--help"]])
def test_help_exits_0(argv, capsys):
    with pytest.raises(SystemExit) as info:
        cli.main(argv)
    assert info.value.code == 0
    text = capsys.readouterr().out
    assert text.startswith("usage: gr-jax")
    if argv[0] == "run":
        for option in ("--out", "--overwrite", "--chunk-size"):
            assert option in text


def test_no_command_or_unknown_option_exit_2(capsys):
    assert cli.main([]) == 2
    with pytest.raises(SystemExit) as info:
        cli.main(["run", "x.yaml", "--bogus"])
    assert info.value.code == 2


# --------------------------------------------------------------------------------------------
# figures


def test_figures_only_runs_the_named_sweep(tmp_path, capsys):
    sweeps = tmp_path / "sweeps"
    sweeps.mkdir()
    fig = dict(TINY, title="Fig. T: tiny", output="ignored.h5", plots=["amplitude"])
    fig["grid"] = {"Omega": [1.2, 2.0, 2.65], "sigma": [0.4, 1.0]}  # 6 points: the kernel is reused
    write_yaml(sweeps / "figT.yaml", fig)
    # another figure sweep that --only leaves out (it would be slow and is invalid besides)
    write_yaml(sweeps / "figU.yaml", dict(TINY, grid={"Omega": {"start": 1.0, "stop": 2.0, "num": -1}}))
    out = tmp_path / "out"
    assert cli.main(["figures", "--sweeps", str(sweeps), "--out", str(out), "--only", "figT"]) == 0
    assert sorted(os.listdir(out)) == ["figT.h5", "figT_amplitude.pdf", "figT_amplitude.png"]
    assert "Fig. T: tiny" in capsys.readouterr().out
    with h5py.File(out / "figT.h5", "r") as f:
        np.testing.assert_array_equal(f["axes/Omega"][()], [1.2, 2.0, 2.65])
        assert f["progress/chunk_done"][()].all()
    # without --only the invalid sweep is reported before anything runs
    out2 = tmp_path / "out2"
    assert cli.main(["figures", "--sweeps", str(sweeps), "--out", str(out2)]) == 2
    assert "figU.yaml: grid.Omega.num: must be a positive integer, got -1" in one_line(capsys.readouterr().err)
    assert not out2.exists()


def test_figures_with_no_figure_sweeps_exits_2(tmp_path, capsys):
    assert cli.main(["figures", "--sweeps", str(tmp_path), "--out", str(tmp_path / "o")]) == 2
    assert "no figure sweeps" in one_line(capsys.readouterr().err)


@pytest.mark.parametrize("model, ode, line", [
    ({"blade_damper": "dry_friction", "params": {"m_db": 0.02}}, {},
     "friction: stick_slip (exact stick and slip, stick band 1e-06 rad/s)"),
    ({"blade_damper": "dry_friction", "params": {"m_db": 0.02}}, {"stick_band": 1e-5},
     "friction: stick_slip (exact stick and slip, stick band 1e-05 rad/s)"),
    ({"blade_damper": "hydraulic_dry", "params": {"m_db": 0.02}}, {"sign_smoothing": 0.01},
     "friction: smoothed (tanh(v/v_s) in place of sign(v), v_s = 0.01 rad/s)"),
    ({"blade_damper": "viscous", "params": {"m_dx": 0.02}}, {}, "friction: stick_slip (exact stick and slip, stick band 1e-06 rad/s)"),
    ({"blade_damper": "hydraulic"}, {}, "friction: none (no friction element)"),
    ({"blade_damper": "hydraulic"}, {"sign_smoothing": 0.01}, "friction: none (no friction element)"),
], ids=["exact", "stick-band", "smoothed", "gear", "none", "none-smoothing-unused"])
def test_info_says_which_friction_model_the_ode_used(tmp_path, capsys, model, ode, line):
    """The /ode group of a new sweep file names its friction model (written at creation, so no
    chunk needs to run for this), and gr-jax info prints it once, under ode."""
    from gr_jax.sweep.files import open_sweep_file
    from gr_jax.sweep.spec import sweep_spec

    spec = sweep_spec(model, {"Omega": [1.78]}, {"ode": ode})
    path = str(tmp_path / "f.h5")
    sweep_file, resumed = open_sweep_file(spec, path, overwrite=False, chunk_size=1)
    sweep_file.close()
    assert not resumed
    with h5py.File(path, "r") as f:
        assert f["ode"].attrs["friction"] in ("stick_slip", "smoothed", "none")
    assert cli.main(["info", path]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[lines.index("  ode:") + 1] == f"    {line}"
    assert sum(text.strip().startswith("friction:") for text in lines) == 1


def test_info_says_which_friction_model_the_lyapunov_exponents_used(tmp_path, capsys):
    from gr_jax.sweep.files import open_sweep_file
    from gr_jax.sweep.spec import sweep_spec

    spec = sweep_spec({"blade_damper": "dry_friction", "params": {"m_db": 0.02}}, {"Omega": [1.78]},
                      {"lyapunov": {"sign_smoothing": 0.01}})
    path = str(tmp_path / "f.h5")
    open_sweep_file(spec, path, overwrite=False, chunk_size=1)[0].close()
    assert cli.main(["info", path]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[lines.index("  lyapunov:") + 1] == "    friction: smoothed (tanh(v/v_s) in place of sign(v), v_s = 0.01 rad/s)"
