"""What a careless user can do to the ``gr-jax`` command, and the one line it answers with.

Output paths that cannot be written (a folder for the HDF5 file, a file for the plots folder, an
unwritable folder), a reader that closes standard output early (``| head -1``), Ctrl-C in the
middle of a run, a scheduler file that does not exist, and an error nobody foresaw. Also the
process setup the command makes for itself (``gr_jax.runtime``), which a plain ``import gr_jax``
must not make, and the example sweep files that come with the package.

The sweeps are tiny (linear stability on 2 x 2 points); the runs that must be separate processes
(stdout, Ctrl-C, the import) are subprocesses of this Python with this checkout first on the path.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
import tomllib
import zipfile

import h5py
import matplotlib
import pytest
import yaml

matplotlib.use("Agg")

from sweep_files import one_line, write_yaml
from gr_jax import cli
from gr_jax.sweep import runner

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SWEEPS = os.path.join(ROOT, "sweeps")
TIMEOUT = 300

TINY = {
    "title": "tiny robustness sweep",
    "model": {"preset": "tang_dowell_1986"},
    "grid": {"Omega": [1.0, 2.0], "sigma": [0.2, 1.0]},
    "analyses": {"linear": {}},
    "output": "tiny.h5",
    "plots": ["growth_rate"],
}

#: Long enough to be interrupted: time integration in 12 chunks of 2 points.
SLOW = {
    "model": {"preset": "tang_dowell_1986", "blade_damper": "hydraulic", "params": {"m_hx": 0.5}},
    "grid": {"Omega": {"start": 1.0, "stop": 2.6, "num": 12}, "sigma": [0.2, 1.0]},
    "analyses": {"linear": {}, "ode": {"t_end": 60.0, "window": 10.0, "theta_x0": 0.1, "samples": 256}},
    "output": "slow.h5",
    "run": {"chunk_size": 2},
}






def _env(**changes) -> dict[str, str]:
    """This process's environment with this checkout first on the path; None removes a variable."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([ROOT, os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep))
    for name, value in changes.items():
        if value is None:
            env.pop(name, None)
        else:
            env[name] = value
    return env


def _gr_jax(*args) -> list[str]:
    return [sys.executable, "-m", "gr_jax.cli", *args]


@pytest.fixture
def tiny(tmp_path, monkeypatch) -> str:
    """The tiny config in an empty working folder (its default output lands there)."""
    monkeypatch.chdir(tmp_path)
    return write_yaml(tmp_path / "tiny.yaml", TINY)


@pytest.fixture(scope="module")
def tiny_h5(tmp_path_factory) -> str:
    folder = tmp_path_factory.mktemp("robust")
    config = write_yaml(folder / "tiny.yaml", TINY)
    out = str(folder / "tiny.h5")
    assert cli.main(["run", config, "--out", out, "--no-plots", "--quiet"]) == 0
    return out


# --------------------------------------------------------------------------------------------
# Output paths


def test_plots_naming_a_file_exits_2_before_any_work(tiny, tmp_path, capsys):
    (tmp_path / "afile").write_text("keep me")
    assert cli.main(["run", tiny, "--plots", "afile", "--quiet"]) == 2
    line = one_line(capsys.readouterr().err)
    assert line == f"gr-jax: --plots: {tmp_path / 'afile'} is a file, not a folder"
    assert sorted(os.listdir(tmp_path)) == ["afile", "tiny.yaml"]  # no HDF5 file
    assert (tmp_path / "afile").read_text() == "keep me"

    assert cli.main(["run", tiny, "--plots", "afile/sub", "--quiet"]) == 2
    assert "--plots: cannot make folder afile/sub: " in one_line(capsys.readouterr().err)
    assert sorted(os.listdir(tmp_path)) == ["afile", "tiny.yaml"]


def test_default_plots_folder_taken_by_a_file_exits_2_before_any_work(tiny, tmp_path, capsys):
    (tmp_path / "tiny_plots").write_text("keep me")
    assert cli.main(["run", tiny, "--quiet"]) == 2
    assert one_line(capsys.readouterr().err) == \
        f"gr-jax: plots folder: {tmp_path / 'tiny_plots'} is a file, not a folder (give --plots DIR)"
    assert sorted(os.listdir(tmp_path)) == ["tiny.yaml", "tiny_plots"]
    assert cli.main(["run", tiny, "--quiet", "--no-plots"]) == 0  # no plots, no folder needed


def test_size_out_naming_a_folder_exits_2_before_any_work(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "d.h5").mkdir()
    sizing = cli.example_files()["size_sigma_roll_limit.yaml"]
    assert cli.main(["size", sizing, "--out", "d.h5", "--quiet"]) == 2
    assert one_line(capsys.readouterr().err).startswith("gr-jax: --out: d.h5 is a folder, not a file")
    assert sorted(os.listdir(tmp_path)) == ["d.h5"] and os.listdir(tmp_path / "d.h5") == []


def test_plot_out_naming_a_file_exits_2(tiny_h5, tmp_path, capsys):
    target = tmp_path / "afile"
    target.write_text("keep me")
    assert cli.main(["plot", tiny_h5, "--out", str(target)]) == 2
    assert one_line(capsys.readouterr().err) == f"gr-jax: --out: {target} is a file, not a folder"
    assert target.read_text() == "keep me"


@pytest.mark.parametrize("overwrite", [[], ["--overwrite"]])
def test_out_naming_a_folder_exits_2_and_leaves_nothing(tiny, tmp_path, capsys, overwrite):
    folder = tmp_path / "d.h5"
    folder.mkdir()
    (folder / "inside").write_text("keep me")
    assert cli.main(["run", tiny, "--out", "d.h5", "--quiet", *overwrite]) == 2
    line = one_line(capsys.readouterr().err)
    assert line.startswith("gr-jax: --out: d.h5 is a folder, not a file")
    assert sorted(os.listdir(tmp_path)) == ["d.h5", "tiny.yaml"]  # no d.h5.creating
    assert os.listdir(folder) == ["inside"] and (folder / "inside").read_text() == "keep me"


def test_config_output_naming_a_folder_exits_2(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "results.h5").mkdir()
    config = write_yaml(tmp_path / "c.yaml", dict(TINY, output="results.h5"))
    assert cli.main(["run", config, "--quiet"]) == 2
    assert f"{config}: output: results.h5 is a folder, not a file" in one_line(capsys.readouterr().err)
    assert os.listdir(tmp_path / "results.h5") == []


def test_out_under_a_regular_file_exits_2(tiny, tmp_path, capsys):
    (tmp_path / "afile").write_text("keep me")
    assert cli.main(["run", tiny, "--out", "afile/x.h5", "--quiet"]) == 2
    assert one_line(capsys.readouterr().err) == \
        f"gr-jax: --out afile/x.h5: {tmp_path / 'afile'} is a file, not a folder"
    assert (tmp_path / "afile").read_text() == "keep me"


def test_out_in_a_folder_nobody_may_write_exits_2(tiny, tmp_path, monkeypatch, capsys):
    locked = tmp_path / "locked"
    locked.mkdir()
    real_access = os.access
    monkeypatch.setattr(os, "access", lambda path, mode, **kw: False if os.fspath(path) == str(locked)
                        else real_access(path, mode, **kw))
    assert cli.main(["run", tiny, "--out", "locked/x.h5", "--quiet"]) == 2
    assert one_line(capsys.readouterr().err) == \
        f"gr-jax: --out locked/x.h5: cannot write in {locked} (permission denied)"
    assert os.listdir(locked) == []


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a chmod 555 folder")
def test_out_in_a_read_only_folder_exits_2(tiny, tmp_path, capsys):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    try:
        assert cli.main(["run", tiny, "--out", "locked/x.h5", "--quiet"]) == 2
        assert "cannot write in" in one_line(capsys.readouterr().err)
        assert os.listdir(locked) == []
    finally:
        locked.chmod(0o755)


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a chmod 555 folder")
def test_read_only_plots_folder_keeps_the_file_and_exits_1(tiny, tmp_path, capsys):
    locked = tmp_path / "plots"
    locked.mkdir()
    locked.chmod(0o555)
    try:
        assert cli.main(["run", tiny, "--plots", "plots", "--quiet"]) == 1
        assert "plots: cannot write the plots (Permission denied)" in one_line(capsys.readouterr().err)
        assert os.listdir(locked) == [] and (tmp_path / "tiny.h5").exists()
    finally:
        locked.chmod(0o755)


def test_out_where_no_file_can_be_made_exits_2(tiny, capsys):
    # /proc refuses new files even to root, for whom os.access says yes
    assert cli.main(["run", tiny, "--out", "/proc/gr-jax-test.h5", "--quiet"]) == 2
    assert one_line(capsys.readouterr().err).startswith("gr-jax: --out /proc/gr-jax-test.h5: cannot write in /proc (")


def test_unwritable_plots_folder_keeps_the_file_and_exits_1(tiny, tmp_path, capsys):
    assert cli.main(["run", tiny, "--plots", "/proc/gr-jax-test-plots", "--quiet"]) == 1
    captured = capsys.readouterr()
    line = one_line(captured.err)
    assert line.startswith("gr-jax: /proc/gr-jax-test-plots: cannot write the plots (")
    assert "tiny.h5 is written: gr-jax plot tiny.h5 --out DIR draws them elsewhere" in line
    assert "wrote tiny.h5: 4 points" in captured.out
    with h5py.File(tmp_path / "tiny.h5", "r") as f:
        assert f["progress/chunk_done"][()].all()


# --------------------------------------------------------------------------------------------
# Standard output closed early, Ctrl-C


def _read_stderr(proc, lines: list[str]) -> threading.Thread:
    def read():
        for line in proc.stderr:
            lines.append(line)

    thread = threading.Thread(target=read, daemon=True)
    thread.start()
    return thread


@pytest.mark.timeout(TIMEOUT)
@pytest.mark.parametrize("merged", [False, True], ids=["stdout", "stdout-and-stderr"])
def test_output_closed_early_still_draws_the_plots(tmp_path, merged):
    """``gr-jax run CONFIG | head -1`` (and ``2>&1 | head -1``, where the progress bar goes too)."""
    config = write_yaml(tmp_path / "tiny.yaml", TINY)
    args = ("run", config) if merged else ("run", config, "--quiet")
    proc = subprocess.Popen(_gr_jax(*args), cwd=tmp_path, env=_env(PYTHONUNBUFFERED="1"), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT if merged else subprocess.PIPE, text=True)
    err: list[str] = []
    reader = None if merged else _read_stderr(proc, err)
    first = proc.stdout.readline()
    proc.stdout.close()  # the reader goes away; the progress, the table and the plot lines follow
    assert proc.wait(timeout=TIMEOUT) == 0, "".join(err)
    if reader is not None:
        reader.join(timeout=10)
    # The run's first line is its plan (size, disk, time), printed before anything is written.
    assert first.startswith("tiny.h5: new file, 4 points in 1 chunk of 4 points")
    assert "".join(err) == ""  # no BrokenPipeError, no traceback
    plots = tmp_path / "tiny_plots"
    assert sorted(os.listdir(plots)) == ["tiny_growth_rate.pdf", "tiny_growth_rate.png"]


@pytest.mark.timeout(TIMEOUT)
def test_ctrl_c_is_one_line_exit_130_and_the_file_resumes(tmp_path):
    config = write_yaml(tmp_path / "slow.yaml", SLOW)
    # The program gets Ctrl-C's default disposition whatever this process inherited: a shell
    # running the suite in the background (`cmd &` without job control) ignores SIGINT, and an
    # ignored SIGINT is inherited, so the run would go on to the end.
    proc = subprocess.Popen(_gr_jax("run", config, "--no-plots"), cwd=tmp_path, env=_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    err: list[str] = []
    reader = _read_stderr(proc, err)
    deadline = time.monotonic() + TIMEOUT / 2
    # the progress bar's first line after a chunk is written: "[#...] 2/24 points ..."
    while not any(re.search(r"\] [1-9]\d*/24 points", line) for line in err):
        assert proc.poll() is None and time.monotonic() < deadline, "".join(err)
        time.sleep(0.1)
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=TIMEOUT) == 130, "".join(err)
    reader.join(timeout=10)
    assert err[-1] == "gr-jax: interrupted; rerun the same command to resume\n"
    assert "Traceback" not in "".join(err) and "KeyboardInterrupt" not in "".join(err)
    assert not os.path.exists(tmp_path / "slow.h5.creating")
    with h5py.File(tmp_path / "slow.h5", "r") as f:
        done = int(f["progress/chunk_done"][()].sum())
    assert 1 <= done < 12

    again = subprocess.run(_gr_jax("run", config, "--no-plots", "--quiet"), cwd=tmp_path, env=_env(),
                           capture_output=True, text=True, timeout=TIMEOUT)
    assert again.returncode == 0, again.stderr
    assert f"{12 - done} of 12 chunks computed now (resumed)" in again.stdout


# --------------------------------------------------------------------------------------------
# Scheduler file, unexpected errors


def test_missing_scheduler_file_exits_2_at_once(tiny, tmp_path, capsys):
    start = time.monotonic()
    assert cli.main(["run", tiny, "--scheduler", "sched.json", "--quiet"]) == 2
    assert time.monotonic() - start < 5  # not a wait for the file to appear
    assert one_line(capsys.readouterr().err) == \
        "gr-jax: --scheduler sched.json: no such scheduler file (dask scheduler --scheduler-file PATH writes it)"
    assert sorted(os.listdir(tmp_path)) == ["tiny.yaml"]


@pytest.mark.parametrize("name, is_file", [
    ("tcp://10.0.0.1:8786", False), ("node1.cluster.org:8786", False), ("[::1]:8786", False),
    ("node1.cluster.org", False),  # an address without a port: Dask's business, as before
    ("sched.json", True), ("shared/sched", True), ("a_folder", True),
])
def test_scheduler_names_a_file_or_an_address(tmp_path, monkeypatch, name, is_file):
    from gr_jax.sweep import cluster

    monkeypatch.chdir(tmp_path)
    (tmp_path / "a_folder").mkdir()
    assert cluster.is_scheduler_file(name) is is_file


def test_scheduler_naming_a_folder_exits_2(tiny, tmp_path, capsys):
    (tmp_path / "shared").mkdir()
    assert cli.main(["run", tiny, "--scheduler", "shared", "--quiet"]) == 2
    assert one_line(capsys.readouterr().err) == "gr-jax: --scheduler shared: is a folder, not a scheduler file"
    assert sorted(os.listdir(tmp_path)) == ["shared", "tiny.yaml"]


def test_unexpected_error_is_one_line_exit_1_and_debug_shows_it(tiny, tmp_path, monkeypatch, capsys):
    def broken(*args, **kwargs):
        raise ZeroDivisionError("something nobody foresaw\nsecond line")

    monkeypatch.setattr(runner, "run_sweep", broken)
    monkeypatch.delenv(cli.DEBUG_VARIABLE, raising=False)
    assert cli.main(["run", tiny, "--quiet"]) == 1
    assert one_line(capsys.readouterr().err) == (
        "gr-jax: run: unexpected error: ZeroDivisionError: something nobody foresaw "
        "(please report this; GR_JAX_DEBUG=1 shows the traceback)")
    monkeypatch.setenv(cli.DEBUG_VARIABLE, "1")
    with pytest.raises(ZeroDivisionError):
        cli.main(["run", tiny, "--quiet"])


# --------------------------------------------------------------------------------------------
# Process setup: the program sets itself up, a plain import sets nothing

IMPORT_ONLY = """
import json, os, sys
import jax  # jax sets a few variables of its own when imported
before = dict(os.environ)
import gr_jax
after = dict(os.environ)
print(json.dumps({"changed": sorted(k for k in set(before) | set(after) if before.get(k) != after.get(k)),
                  "equinox": "equinox" in sys.modules}))
"""


def test_plain_import_changes_no_environment_variable(tmp_path):
    env = _env(EQX_ON_ERROR=None, NPROC=None, XLA_FLAGS="--xla_force_host_platform_device_count=2")
    proc = subprocess.run([sys.executable, "-c", IMPORT_ONLY], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=TIMEOUT)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout) == {"changed": [], "equinox": False}


SETUP = """
import json, os, sys, warnings
from gr_jax import runtime
warnings.simplefilter("error")
result = {{"set": runtime.configure_for_sweeps(), "again": runtime.configure_for_sweeps()}}
{after}
print(json.dumps(result))
"""


@pytest.mark.parametrize("changes, expected", [
    ({}, {"EQX_ON_ERROR": "nan", "NPROC": "1"}),
    ({"EQX_ON_ERROR": "raise", "NPROC": "4"}, {}),
    ({"XLA_FLAGS": "--xla_force_host_platform_device_count=3"}, {"EQX_ON_ERROR": "nan", "NPROC": "cores+3"}),
])
def test_configure_for_sweeps_sets_only_what_is_unset(tmp_path, changes, expected):
    env = _env(**{"EQX_ON_ERROR": None, "NPROC": None, "XLA_FLAGS": None, "JAX_NUM_CPU_DEVICES": None, **changes})
    after = "import equinox; result['mode'] = os.environ['EQX_ON_ERROR']; result['cores'] = len(os.sched_getaffinity(0))"
    proc = subprocess.run([sys.executable, "-c", SETUP.format(after=after)], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=TIMEOUT)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    if expected.get("NPROC") == "cores+3":
        expected = dict(expected, NPROC=str(result["cores"] + 3))
    assert result["set"] == expected and result["again"] == {}
    assert result["mode"] == changes.get("EQX_ON_ERROR", "nan")


LATE = """
import json, os, warnings
import jax.numpy as jnp
import equinox
from gr_jax import runtime
jnp.ones(2).block_until_ready()  # JAX has made its CPU client
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    runtime.configure_for_sweeps()
try:
    os.environ.pop("EQX_ON_ERROR"); os.environ.pop("NPROC")
    runtime.configure_for_sweeps(on_late="raise")
    raised = None
except RuntimeError as err:
    raised = str(err)
print(json.dumps({"warnings": [f"{w.category.__name__}: {w.message}" for w in caught], "raised": raised,
                  "set after raise": [k for k in ("EQX_ON_ERROR", "NPROC") if k in os.environ]}))
"""


def test_configure_for_sweeps_too_late_says_so(tmp_path):
    env = _env(EQX_ON_ERROR=None, NPROC=None, XLA_FLAGS=None, JAX_NUM_CPU_DEVICES=None)
    proc = subprocess.run([sys.executable, "-c", LATE], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=TIMEOUT)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    assert len(result["warnings"]) == 1
    warning = result["warnings"][0]
    assert warning.startswith("ConfiguredTooLate: gr_jax.runtime.configure_for_sweeps called too late: ")
    assert "EQX_ON_ERROR=nan (equinox is imported already" in warning
    assert "NPROC=1 (JAX has made its CPU client already)" in warning
    assert "called too late" in result["raised"] and result["set after raise"] == []


PYTHON_SWEEP = """
import json, sys, warnings
{setup}
import gr_jax
spec = gr_jax.sweep_spec(model={{"preset": "tang_dowell_1986"}}, grid={{"Omega": [1.2, 1.8]}},
                         analyses={analyses})
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    gr_jax.compute_sweep(spec)
print(json.dumps([f"{{w.category.__name__}}: {{w.message}}" for w in caught]))
"""


@pytest.mark.parametrize("setup, analyses, warned", [
    ("", {"linear": {}}, True),
    ("from gr_jax.runtime import configure_for_sweeps; configure_for_sweeps()", {"linear": {}}, False),
    ("", {"ode": {"t_end": 2.0, "window": 1.0}}, False),   # no batched linear algebra: nothing to hang
])
def test_a_python_sweep_in_a_process_not_set_up_for_sweeps_warns(tmp_path, setup, analyses, warned):
    # A library user's process keeps XLA's default CPU pool unless configure_for_sweeps sizes
    # it; harmonic-balance and eigenvalue chunks can hang there, so compute_sweep says so.
    env = _env(EQX_ON_ERROR=None, NPROC=None, XLA_FLAGS=None, JAX_NUM_CPU_DEVICES=None)
    code = PYTHON_SWEEP.format(setup=setup, analyses=analyses)
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=TIMEOUT)
    assert proc.returncode == 0, proc.stderr
    caught = json.loads(proc.stdout)
    if warned:
        assert len(caught) == 1 and caught[0].startswith("UnconfiguredProcess: compute_sweep: XLA's CPU thread pool")
        assert "gr_jax.runtime.configure_for_sweeps()" in caught[0]
    else:
        assert caught == []


PROGRAM = """
import os, sys
sys.argv = ["gr-jax", "examples"]
from gr_jax.cli import main
code = main()
print("SETUP", os.environ.get("EQX_ON_ERROR"), os.environ.get("NPROC"), code)
"""


def test_the_program_sets_itself_up_and_main_with_a_list_does_not(tmp_path, capsys):
    env = _env(EQX_ON_ERROR=None, NPROC=None, XLA_FLAGS=None, JAX_NUM_CPU_DEVICES=None)
    proc = subprocess.run([sys.executable, "-c", PROGRAM], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=TIMEOUT)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines()[-1] == "SETUP nan 1 0"
    before = dict(os.environ)
    assert cli.main(["examples"]) == 0
    assert dict(os.environ) == before


# --------------------------------------------------------------------------------------------
# The example files that come with the package


def test_examples_lists_every_packaged_file(capsys):
    files = cli.example_files()
    assert list(files) == sorted(n for n in os.listdir(SWEEPS) if n.endswith((".yaml", ".csv")))
    assert "relief_valve_damper.csv" in files  # the damper table an example reads, copied with it
    assert "quickstart.yaml" in files and "fig5.yaml" in files
    assert cli.main(["examples"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in out[:-1]] == list(files)
    assert next(line for line in out if line.startswith("quickstart.yaml")).split(None, 1)[1].startswith("sweep: ")
    assert next(line for line in out if line.startswith("size_sigma_roll_limit.yaml")).split(None, 1)[1] \
        .startswith("sizing: ")


def test_examples_copy_never_overwrites_without_overwrite(tmp_path, capsys):
    target = tmp_path / "x"
    assert cli.main(["examples", "--copy", str(target)]) == 0
    names = sorted(os.listdir(target))
    assert names == list(cli.example_files())
    with open(os.path.join(SWEEPS, "quickstart.yaml"), "rb") as fh:
        assert (target / "quickstart.yaml").read_bytes() == fh.read()
    assert capsys.readouterr().out.count("wrote ") == len(names)

    (target / "quickstart.yaml").write_text("my edits")
    assert cli.main(["examples", "--copy", str(target)]) == 2
    line = one_line(capsys.readouterr().err)
    assert line.startswith(f"gr-jax: --copy: {target}") and "nothing copied (--overwrite replaces them)" in line
    assert (target / "quickstart.yaml").read_text() == "my edits"

    assert cli.main(["examples", "--copy", str(target), "--overwrite"]) == 0
    assert (target / "quickstart.yaml").read_text() != "my edits"

    afile = tmp_path / "afile"
    afile.write_text("keep me")
    assert cli.main(["examples", "--copy", str(afile)]) == 2
    assert one_line(capsys.readouterr().err) == f"gr-jax: --copy: {afile} is a file, not a folder"


def test_example_outputs_are_relative_so_copies_run_anywhere():
    for name, path in cli.example_files().items():
        if name.endswith(".csv"):
            continue  # a damper table, no output of its own
        with open(path, encoding="utf-8") as fh:
            output = yaml.safe_load(fh)["output"]
        assert not os.path.isabs(output) and ".." not in output.split("/") and "/" not in output, (name, output)


def test_figures_without_sweeps_uses_the_packaged_files(tmp_path, capsys):
    assert cli.main(["figures", "--out", str(tmp_path / "o"), "--only", "fig99"]) == 2
    assert "the example sweeps of gr_jax (gr_jax.examples): no figure sweeps" in one_line(capsys.readouterr().err)
    assert not (tmp_path / "o").exists()


def test_pyproject_packages_every_subpackage_and_the_examples():
    with open(os.path.join(ROOT, "pyproject.toml"), "rb") as fh:
        setuptools = tomllib.load(fh)["tool"]["setuptools"]
    found = sorted(".".join(os.path.relpath(d, ROOT).split(os.sep)) for d, _, files in os.walk(os.path.join(ROOT, "gr_jax"))
                   if "__init__.py" in files)
    assert sorted(setuptools["packages"]) == sorted(found + [cli.EXAMPLES_PACKAGE])
    assert setuptools["package-dir"] == {cli.EXAMPLES_PACKAGE: "sweeps"}
    assert setuptools["package-data"] == {cli.EXAMPLES_PACKAGE: ["*.yaml", "*.csv"]}


INSTALLED = """
import json, os, sys
from importlib import resources
import gr_jax
from gr_jax.cli import main
root = resources.files("gr_jax.examples")
names = sorted(p.name for p in root.iterdir() if p.name.endswith(".yaml"))
codes = [main(["examples", "--copy", "x"]), main(["figures", "--out", "figs", "--only", "fig5"])]
print(json.dumps({"package": gr_jax.__file__, "names": names, "codes": codes, "copied": sorted(os.listdir("x")),
                  "figs": sorted(os.listdir("figs"))}))
"""


@pytest.mark.timeout(TIMEOUT)
def test_an_installed_wheel_carries_the_examples(tmp_path):
    """The wheel ``pip install .`` installs, unpacked where nothing else of gr_jax is."""
    import shutil

    # Built from a copy of what the build reads, so that the build folders stay out of the checkout.
    source = tmp_path / "source"
    shutil.copytree(os.path.join(ROOT, "gr_jax"), source / "gr_jax", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(SWEEPS, source / "sweeps")
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(os.path.join(ROOT, name), source / name)
    wheels = tmp_path / "wheels"
    build = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(wheels), str(source)],
                           capture_output=True, text=True, timeout=TIMEOUT)
    if build.returncode != 0:
        pytest.skip(f"pip cannot build a wheel here: {build.stderr.strip().splitlines()[-1:]}")
    (wheel,) = wheels.glob("gr_jax-*.whl")
    site = tmp_path / "site"
    with zipfile.ZipFile(wheel) as zf:
        zf.extractall(site)
    run_in = tmp_path / "elsewhere"
    run_in.mkdir()
    env = dict(_env(EQX_ON_ERROR=None, NPROC="1"), PYTHONPATH=str(site))
    proc = subprocess.run([sys.executable, "-c", INSTALLED], cwd=run_in, env=env, capture_output=True, text=True,
                          timeout=TIMEOUT)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout.splitlines()[-1])
    assert result["package"] == str(site / "gr_jax" / "__init__.py")
    expected = sorted(n for n in os.listdir(SWEEPS) if n.endswith(".yaml"))
    tables = sorted(n for n in os.listdir(SWEEPS) if n.endswith(".csv"))
    assert tables, "the examples' damper tables are packaged"
    assert result["names"] == expected and result["copied"] == sorted(expected + tables)
    assert result["codes"] == [0, 0]
    assert result["figs"] == ["fig5.h5", "fig5_time_history.pdf", "fig5_time_history.png"]
