"""Scale out: chunks dealt out to several JAX devices, and run as tasks on a Dask cluster of 2
worker processes that loses a worker in the middle of a sweep; threshold chunks as tasks too.

Every file is compared bit for bit with the file of a plain local run of the same config: each
chunk is computed by the same compiled program on the same padded values wherever it runs, so
there is no tolerance to choose. The cluster is a ``distributed.LocalCluster`` of 2 worker
processes with one thread each (the module's fixture); the workers are killed with SIGKILL from
inside the chunk they are computing, which is what losing a node looks like to the scheduler.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import h5py
import numpy as np
import pytest
import yaml

from gr_jax import cli
from gr_jax.storage import SweepFile
from gr_jax.sweep import cluster, runner
from gr_jax.sweep.spec import load_spec
from sweep_files import assert_same_datasets

distributed = pytest.importorskip("distributed")

#: Omega x sigma with linear, harmonic balance and time integration: 12 points in 6 chunks of 2.
CONFIG = {
    "title": "scale-out test sweep",
    "model": {"preset": "tang_dowell_1986", "blade_damper": "hydraulic", "params": {"m_hx": 0.5}},
    "grid": {"Omega": {"start": 1.0, "stop": 2.6, "num": 6}, "sigma": [0.2, 1.0]},
    # max_branches 2: a kernel of its own (test_sweep counts the compilations of its kernel).
    "analyses": {"linear": {}, "hb": {"max_branches": 2},
                 "ode": {"t_end": 30.0, "window": 10.0, "theta_x0": 0.1, "samples": 256}},
    "output": "scale.h5",
    "run": {"chunk_size": 2},
}
N_CHUNKS = 6

#: A test that waits on other processes fails after this many seconds instead of hanging CI.
TIMEOUT = 600


@pytest.fixture(scope="module")
def local_run(tmp_path_factory):
    """The reference: CONFIG run here, on this process's one device."""
    folder = tmp_path_factory.mktemp("scale_out")
    config = folder / "scale.yaml"
    config.write_text(yaml.safe_dump(CONFIG, sort_keys=False))
    path = str(folder / "local.h5")
    runner.run_sweep(load_spec(str(config)), output=path, progress=None)
    return {"config": str(config), "path": path}


def _recording_writes(monkeypatch) -> list[int]:
    written: list[int] = []
    original = SweepFile.write_chunk

    def recording(self, index, values):
        written.append(index)
        return original(self, index, values)

    monkeypatch.setattr(SweepFile, "write_chunk", recording)
    return written


# --------------------------------------------------------------------------------------------
# Several devices on one host (item 1)

def _two_cpu_devices_env() -> dict[str, str]:
    """A subprocess with 2 CPU devices, whose thread pool gr_jax sizes itself (no NPROC:
    ``gr_jax.runtime.configure_for_sweeps``, which the ``gr-jax`` program calls first)."""
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2")
    env.pop("NPROC", None)
    return env


TWO_DEVICES = textwrap.dedent("""
    import sys
    from gr_jax.runtime import configure_for_sweeps

    # As the gr-jax program does first: this script makes JAX's devices before calling main.
    configure_for_sweeps(on_late="raise")
    import jax
    from gr_jax.sweep import kernel

    assert len(jax.devices()) == 2, jax.devices()
    original = kernel.ChunkKernel.dispatch

    def recording(self, values, device=None):
        # Test-only: which device each chunk starts on.
        print(f"CHUNK-ON {device.id}", flush=True)
        return original(self, values, device)

    kernel.ChunkKernel.dispatch = recording
    from gr_jax.cli import main
    sys.exit(main(sys.argv[1:]))
""")


@pytest.mark.timeout(TIMEOUT)
def test_two_cpu_devices_equal_one_device(local_run, tmp_path):
    script = tmp_path / "two_devices.py"
    script.write_text(TWO_DEVICES)
    out = str(tmp_path / "two.h5")
    env = _two_cpu_devices_env()
    proc = subprocess.run([sys.executable, str(script), "run", local_run["config"], "--out", out, "--no-plots"],
                          capture_output=True, text=True, env=env, timeout=TIMEOUT)
    assert proc.returncode == 0, proc.stderr
    assert "in 6 chunks of 2 on 2 cpu devices, one chunk at a time" in proc.stderr
    devices = [int(line.split()[1]) for line in proc.stdout.splitlines() if line.startswith("CHUNK-ON")]
    assert len(devices) == N_CHUNKS and set(devices) == {0, 1}
    assert_same_datasets(local_run["path"], out)


#: Harmonic balance alone in 2 chunks of 256 points: large enough that jaxlib's LAPACK kernels
#: split their batches over XLA's CPU thread pool (where 2 CPU devices running at once hung), and
#: the size at which one SPMD program partitioned over 2 CPU devices (jit with a NamedSharding) hung.
HB_256 = {
    "model": {"preset": "tang_dowell_1986", "blade_damper": "hydraulic", "params": {"m_hx": 0.5}},
    "grid": {"Omega": {"start": 1.0, "stop": 2.8, "num": 64}, "sigma": {"start": 0.1, "stop": 2.0, "num": 8}},
    "analyses": {"hb": {}},
    "output": "hb256.h5",
    "run": {"chunk_size": 256},
}


@pytest.mark.timeout(TIMEOUT)
def test_two_cpu_devices_harmonic_balance_chunks_of_256(tmp_path):
    config = tmp_path / "hb256.yaml"
    config.write_text(yaml.safe_dump(HB_256, sort_keys=False))
    reference = str(tmp_path / "one.h5")
    runner.run_sweep(load_spec(str(config)), output=reference, progress=None)
    out = str(tmp_path / "two.h5")
    env = _two_cpu_devices_env()
    proc = subprocess.run([sys.executable, "-m", "gr_jax.cli", "run", str(config), "--out", out, "--no-plots"],
                          capture_output=True, text=True, env=env, timeout=TIMEOUT)
    assert proc.returncode == 0, proc.stderr
    assert "512 points in 2 chunks of 256 on 2 cpu devices" in proc.stderr
    assert_same_datasets(reference, out)


def test_devices_beyond_the_host_exit_2_before_any_work(local_run, tmp_path, capsys):
    out = tmp_path / "none.h5"
    assert cli.main(["run", local_run["config"], "--out", str(out), "--devices", "3"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "devices" in err and "cannot use 3" in err
    assert not out.exists()


# --------------------------------------------------------------------------------------------
# A Dask cluster (item 2)


@pytest.fixture(scope="module")
def dask_cluster():
    """A LocalCluster of 2 worker processes, one thread each, and a client of it."""
    local = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                     dashboard_address=None, silence_logs=40)
    client = distributed.Client(local, set_as_default=False)
    yield client
    client.close()
    local.close()


@pytest.fixture
def client(dask_cluster):
    """The module's client, once both workers are up (a killed one is restarted by its nanny)."""
    dask_cluster.wait_for_workers(2, timeout=120)
    return dask_cluster


def killing_task(target, marker: str, log: str):
    """A stand-in for ``cluster.compute_chunk`` (sent to the workers by value) that logs which
    process computed each chunk, and kills its own worker process with SIGKILL the first time it
    starts the chunk whose first point is ``target`` (Omega, sigma)."""

    def task(spec, values, points):
        import os
        import signal

        from gr_jax.sweep import cluster as on_worker

        first = (float(values["Omega"][0]), float(values["sigma"][0]))
        if first == target:
            try:
                os.close(os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
            except FileExistsError:
                pass
            else:
                with open(log, "a") as fh:
                    fh.write(f"killed {os.getpid()} {first[0]!r} {first[1]!r}\n")
                os.kill(os.getpid(), signal.SIGKILL)
        results = on_worker.compute_chunk(spec, values, points)
        with open(log, "a") as fh:
            fh.write(f"computed {os.getpid()} {first[0]!r} {first[1]!r}\n")
        return results

    return task


@pytest.mark.timeout(TIMEOUT)
def test_workers_record_failing_points_instead_of_raising(client):
    # connect sets the workers up (its worker plugin), as every run on a cluster goes through it
    assert cluster.connect(client) == (client, False)
    assert set(client.run(cluster.worker_error_mode).values()) == {"nan"}


@pytest.mark.timeout(TIMEOUT)
def test_preload_sets_up_a_worker_without_any_client_plugin():
    """``dask worker --preload gr_jax.runtime``: the worker is set up before any task."""
    assert "EQX_ON_ERROR" not in os.environ  # the worker process inherits this environment
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None,
                                  silence_logs=40, preload=["gr_jax.runtime"]) as local, \
            distributed.Client(local, set_as_default=False) as plain:
        assert list(plain.run(cluster.worker_error_mode).values()) == ["nan"]
        plugins = plain.run_on_scheduler(lambda dask_scheduler: list(dask_scheduler.worker_plugins))
        assert cluster.SweepWorkerSetup.name not in plugins


@pytest.mark.timeout(TIMEOUT)
def test_worker_killed_mid_sweep_loses_nothing_and_writes_nothing_twice(local_run, client, tmp_path, monkeypatch):
    spec = load_spec(local_run["config"])
    omega = np.linspace(1.0, 2.6, 6)
    target = (float(omega[2]), 0.2)  # chunk 2: (Omega[2], 0.2) and (Omega[2], 1.0)
    marker, log = str(tmp_path / "killed"), str(tmp_path / "log.txt")
    monkeypatch.setattr(cluster, "compute_chunk", killing_task(target, marker, log))
    written = _recording_writes(monkeypatch)
    pids_before = set(client.run(os.getpid).values())

    out = str(tmp_path / "cluster.h5")
    report = runner.run_sweep(spec, output=out, progress=None, scheduler=client)

    events = [line.split() for line in open(log).read().splitlines()]
    killed = [e for e in events if e[0] == "killed"]
    assert len(killed) == 1 and int(killed[0][1]) in pids_before  # one worker died inside chunk 2
    computed = [(int(e[1]), float(e[2]), float(e[3])) for e in events if e[0] == "computed"]
    target_runs = [pid for pid, w, s in computed if (w, s) == target]
    assert target_runs and int(killed[0][1]) not in target_runs  # chunk 2 ran elsewhere
    assert sorted(written) == list(range(N_CHUNKS))  # every chunk written, once
    assert report.chunks_computed == N_CHUNKS
    assert_same_datasets(local_run["path"], out)


@pytest.mark.timeout(TIMEOUT)
def test_cli_scheduler_resumes_a_local_run(local_run, client, tmp_path, monkeypatch, capsys):
    out = str(tmp_path / "resumed.h5")
    original = SweepFile.write_chunk

    def stop_after_two(self, index, values):
        original(self, index, values)
        if int(self._mask.sum()) == 2:
            raise KeyboardInterrupt  # the local run stops with 2 chunks written

    with monkeypatch.context() as mp:
        mp.setattr(SweepFile, "write_chunk", stop_after_two)
        with pytest.raises(KeyboardInterrupt):
            runner.run_sweep(load_spec(local_run["config"]), output=out, progress=None)
    with h5py.File(out, "r") as f:
        done = f["progress/chunk_done"][()].astype(bool)
    assert done.sum() == 2
    pending = sorted(int(i) for i in np.flatnonzero(~done))

    written = _recording_writes(monkeypatch)
    capsys.readouterr()
    address = client.scheduler.address
    assert cli.main(["run", local_run["config"], "--out", out, "--scheduler", address, "--no-plots"]) == 0
    captured = capsys.readouterr()
    assert f"on the Dask cluster at {address}: 2 worker(s), 2 thread(s)" in captured.err
    assert f"{len(pending)} of {N_CHUNKS} chunks computed now (resumed)" in captured.out
    assert sorted(written) == pending
    assert_same_datasets(local_run["path"], out)


def failing_task(target):
    """A stand-in for ``cluster.compute_chunk`` that raises for the chunk starting at ``target``."""

    def task(spec, values, points):
        from gr_jax.sweep import cluster as on_worker

        if (float(values["Omega"][0]), float(values["sigma"][0])) == target:
            raise FloatingPointError("test: this chunk fails on the worker")
        return on_worker.compute_chunk(spec, values, points)

    return task


@pytest.mark.timeout(TIMEOUT)
def test_failed_chunk_is_left_for_a_rerun_and_the_others_are_written(local_run, client, tmp_path, monkeypatch,
                                                                     capsys):
    out = str(tmp_path / "failed.h5")
    address = client.scheduler.address
    with monkeypatch.context() as mp:
        mp.setattr(cluster, "compute_chunk", failing_task((1.0, 0.2)))  # chunk 0
        assert cli.main(["run", local_run["config"], "--out", out, "--scheduler", address, "--no-plots",
                         "--quiet"]) == 1
    err = capsys.readouterr().err.strip()
    assert "1 chunk failed on the cluster and was not written" in err and "chunk 0: FloatingPointError" in err and "run again" in err
    with h5py.File(out, "r") as f:
        assert f["progress/chunk_done"][()].tolist() == [0] + [1] * (N_CHUNKS - 1)
        assert "map/boundary" not in f  # written once the grid is complete

    written = _recording_writes(monkeypatch)
    assert cli.main(["run", local_run["config"], "--out", out, "--scheduler", address, "--no-plots",
                     "--quiet"]) == 0
    assert written == [0]
    assert_same_datasets(local_run["path"], out)


#: Thresholds only over two speeds: no grid kernel, two threshold chunks of one column each.
THRESHOLD_ONLY = {
    "title": "thresholds on a cluster",
    "model": {"preset": "tang_dowell_1986", "blade_damper": "dry_friction", "params": {"m_db": 0.025, "m_hx": 0.5}},
    "grid": {"Omega": [1.78, 2.2]},
    "analyses": {"threshold": {"n_bisect": 6, "lower": 0.05, "upper": 1.0, "t_end": 40.0}},
    "output": "thr.h5",
    "run": {"chunk_size": 1},
}


def logging_stage_task(log: str):
    """A stand-in for ``cluster.compute_stage`` that logs the process and stage of each chunk."""

    def task(spec, stage, values, points):
        import os

        from gr_jax.sweep import cluster as on_worker

        results = on_worker.compute_stage(spec, stage, values, points)
        with open(log, "a") as fh:
            fh.write(f"{os.getpid()} {stage} {float(values['Omega'][0])!r}\n")
        return results

    return task


@pytest.mark.timeout(TIMEOUT)
def test_threshold_chunks_run_on_the_cluster(client, tmp_path, monkeypatch):
    config = tmp_path / "thr.yaml"
    config.write_text(yaml.safe_dump(THRESHOLD_ONLY, sort_keys=False))
    spec = load_spec(str(config))
    reference = str(tmp_path / "local.h5")
    runner.run_sweep(spec, output=reference, progress=None)

    log = str(tmp_path / "log.txt")
    monkeypatch.setattr(cluster, "compute_stage", logging_stage_task(log))
    monkeypatch.setattr(cluster, "compute_chunk", lambda *a: pytest.fail("a grid chunk of a threshold-only sweep ran"))
    out = str(tmp_path / "cluster.h5")
    runner.run_sweep(spec, output=out, progress=None, scheduler=client)
    events = [line.split() for line in open(log).read().splitlines()]
    workers = set(client.run(os.getpid).values())
    assert sorted((e[1], float(e[2])) for e in events) == [("threshold", 1.78), ("threshold", 2.2)]
    assert {int(e[0]) for e in events} <= workers and os.getpid() not in workers
    assert_same_datasets(reference, out)


def test_unreachable_scheduler_exits_2_before_any_file(local_run, tmp_path, monkeypatch, capsys):
    import socket

    with socket.socket() as s:  # a port with nobody listening
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT", 2.0)
    out = tmp_path / "never.h5"
    address = f"tcp://127.0.0.1:{port}"
    assert cli.main(["run", local_run["config"], "--out", str(out), "--scheduler", address]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"--scheduler {address}: no Dask scheduler reached" in err
    assert not out.exists()

    assert cli.main(["run", local_run["config"], "--out", str(out), "--scheduler", address, "--devices", "1"]) == 2
    assert "--devices: not with --scheduler" in capsys.readouterr().err
    assert not out.exists()
