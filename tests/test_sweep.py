"""Sweeps: validation before any work, the chunked kernel against single-point analyses, one
compilation per sweep, kill -9 and resume to identical datasets, regimes, boundaries, xarray.

Grids are tiny (a few Omega points, t_end 30 s) and chunk sizes do not divide them, so the last
chunk is always padded. Compiled kernels are reused within the process (``gr_jax.sweep.kernel``
keeps one per kernel key).
"""

from __future__ import annotations

import copy
import os
import signal
import subprocess
import sys
import textwrap

import h5py
import numpy as np
import pytest
import yaml

from gr_jax import cli
from gr_jax.analyses.harmonic_balance import HBOptions, limit_cycles
from gr_jax.analyses.linear import BandsOptions, linear_stability, unstable_bands
from gr_jax.analyses.time_integration import simulate
from gr_jax.parameters import tang_dowell_1986
from gr_jax.storage import SweepFile
from gr_jax.sweep import regimes, runner
from gr_jax.sweep.kernel import make_chunk_kernel
from gr_jax.sweep.spec import ConfigError, integration_options, load_spec, parse_spec
from sweep_files import assert_same_datasets as _assert_same_datasets

# --------------------------------------------------------------------------------------------
# Configs

#: Omega x sigma with every analysis: 10 points in chunks of 4 (the last one padded).
MAIN = {
    "title": "test sweep",
    "model": {"preset": "tang_dowell_1986", "blade_damper": "hydraulic", "params": {"m_hx": 0.5}},
    "grid": {"Omega": {"start": 1.0, "stop": 2.6, "num": 5}, "sigma": [0.2, 1.0]},
    "analyses": {"linear": {}, "hb": {"max_branches": 3},
                 "ode": {"t_end": 30.0, "window": 10.0, "theta_x0": 0.1, "samples": 256}},
    "output": "main.h5",
    "run": {"chunk_size": 4},
}


def _yaml(config: dict) -> str:
    return yaml.safe_dump(config, sort_keys=False)


def _write(path, config: dict) -> str:
    path = str(path)
    with open(path, "w") as fh:
        fh.write(_yaml(config))
    return path


@pytest.fixture(scope="module")
def main_run(tmp_path_factory):
    """MAIN run once, uninterrupted, counting the traces of the per-point function; the
    library's kernel of its spec (``make_chunk_kernel`` hands out the process's compiled kernel
    of the spec's kernel key) and its compiled variants before the run."""
    folder = tmp_path_factory.mktemp("main")
    config = _write(folder / "main.yaml", MAIN)
    spec = load_spec(config)
    kernel = make_chunk_kernel(spec)
    variants_before = kernel._cache_size()  # 0 unless an earlier test of this process ran this kernel
    traces = []
    original = regimes.classify

    def counting(*args, **kwargs):
        traces.append(1)  # called once per trace of the kernel's point function
        return original(*args, **kwargs)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(regimes, "classify", counting)
        report = runner.run_sweep(spec, output=str(folder / "A.h5"), progress=None)
    return {"spec": spec, "path": str(folder / "A.h5"), "config": config, "report": report, "traces": len(traces),
            "kernel": kernel, "variants_before": variants_before, "folder": folder}


# --------------------------------------------------------------------------------------------
# Validation (item 2)


def _set(path: str, value):
    def mutate(config):
        keys = path.split(".")
        node = config
        for key in keys[:-1]:
            node = node[key]
        node[keys[-1]] = value
    return mutate


def _delete(path: str):
    def mutate(config):
        keys = path.split(".")
        node = config
        for key in keys[:-1]:
            node = node[key]
        del node[keys[-1]]
    return mutate


BAD_CONFIGS = [
    # unknown keys at each level, with the nearest valid one
    ("unknown-top", _set("modle", {}), "modle: unknown key (did you mean 'model'?)"),
    ("unknown-model", _set("model.blade_dampr", "viscous"), "model.blade_dampr: unknown key (did you mean 'blade_damper'?)"),
    ("unknown-param", _set("model.params.sigmaa", 0.3), "model.params.sigmaa: unknown parameter (did you mean 'sigma'?)"),
    ("unknown-range-key", _set("grid.Omega.stp", 2.0), "grid.Omega.stp: unknown key (did you mean 'stop'?)"),
    ("unknown-analysis", _set("analyses.odee", {}), "analyses.odee: unknown key (did you mean 'ode'?)"),
    ("unknown-ode-key", _set("analyses.ode.t_ned", 30.0), "analyses.ode.t_ned: unknown key (did you mean 't_end'?)"),
    ("unknown-hb-key", _set("analyses.hb.max_branch", 2), "analyses.hb.max_branch: unknown key (did you mean 'max_branches'?)"),
    ("unknown-run-key", _set("run.chunk", 3), "run.chunk: unknown key (did you mean 'chunk_size'?)"),
    ("unknown-damper", _set("model.blade_damper", "hydrolic"), "model.blade_damper: must be one of viscous, hydraulic"),
    # wrong types
    ("string-for-number", _set("grid.Omega.start", "fast"), "grid.Omega.start: must be a finite number, got 'fast'"),
    ("string-param", _set("model.params.m_hx", "half"), "model.params.m_hx: must be a finite number, got 'half'"),
    ("string-in-list", _set("grid.sigma", [0.2, "x"]), "grid.sigma[1]: must be a finite number, got 'x'"),
    ("list-for-mapping", _set("model.params", [1, 2]), "model.params: must be a mapping, got [1, 2]"),
    ("list-for-ode", _set("analyses.ode", [30.0]), "analyses.ode: must be a mapping, got [30.0]"),
    ("list-for-grid", _set("grid", [1, 2]), "grid: must be a mapping, got [1, 2]"),
    ("string-axis", _set("grid.sigma", "0.4"), "grid.sigma: must be a list of values or a mapping {start, stop, num}, got '0.4'"),
    ("bool-count", _set("grid.Omega.num", True), "grid.Omega.num: must be a positive integer, got True"),
    # empty axis, counts
    ("empty-axis", _set("grid.sigma", []), "grid.sigma: the axis is empty"),
    ("negative-count", _set("grid.Omega.num", -3), "grid.Omega.num: must be a positive integer, got -3"),
    ("zero-count", _set("grid.Omega.num", 0), "grid.Omega.num: must be a positive integer, got 0"),
    ("float-count", _set("grid.Omega.num", 2.5), "grid.Omega.num: must be a positive integer, got 2.5"),
    ("zero-chunk", _set("run.chunk_size", 0), "run.chunk_size: must be a positive integer, got 0"),
    ("range-missing-num", _delete("grid.Omega.num"), "grid.Omega.num: missing"),
    # axes over unknown or unused parameters
    ("unknown-axis", _set("grid.sigmax", [1.0]), "grid.sigmax: unknown parameter (did you mean 'sigma'?)"),
    ("unused-axis", _set("grid.m0", [1.0]), "grid.m0: blade_damper 'hydraulic' does not use m0"),
    ("unused-param", _set("model.params.m0", 1.0), "model.params.m0: blade_damper='hydraulic' does not use m0"),
    ("pitch-axis-on-roll", _set("grid.P_z", [1.0]), "grid.P_z: fuselage 'roll' does not use P_z"),
    ("N-axis", _set("grid.N", [3, 4]), "grid.N: the number of blades is structure"),
    # spacing, Omega, geometry, ode options, output, physical values
    ("log-nonpositive", _set("grid.Omega", {"start": 0.0, "stop": 2.0, "num": 3, "spacing": "log"}),
     "grid.Omega.start: a log-spaced axis needs values > 0, got 0.0"),
    ("log-typo", _set("grid.Omega.spacing", "logg"), "grid.Omega.spacing: must be one of linear, log, got 'logg' (did you mean 'log'?)"),
    ("missing-Omega", _delete("grid.Omega"), "grid.Omega: missing"),
    ("negative-Omega", _set("grid.Omega", [1.0, -2.0]), "grid.Omega[1]: rotor speeds must be > 0 Hz, got -2.0"),
    ("hb-nonlinear-geometry", _set("model.geometry", "exact"), "model.geometry: analyses.hb is derived for geometry 'linear', got 'exact'"),
    ("window-over-t_end", _set("analyses.ode.window", 40.0), "analyses.ode.window: the final window (40.0 s) must not be longer than t_end (30.0 s)"),
    ("negative-t_end", _set("analyses.ode.t_end", -1.0), "analyses.ode.t_end: must be > 0, got -1.0"),
    ("rk4-adaptive", _set("analyses.ode.method", "rk4"), "analyses.ode.method: 'rk4' has no error estimate"),
    ("theta_x0-twice", _set("grid.theta_x0", [0.1, 0.2]), "analyses.ode.theta_x0: also a grid axis (grid.theta_x0)"),
    ("no-analyses", _set("analyses", {}), "analyses: give at least one of linear, hb, ode"),
    ("output-not-h5", _set("output", "map.nc"), "output: must end in .h5 or .hdf5, got 'map.nc'"),
    ("negative-in-grid-list", _set("grid.sigma", [0.2, -0.4]), "grid.sigma[1]: must be >= 0"),
    ("negative-in-range", _set("grid.sigma", {"start": -0.2, "stop": 1.0, "num": 3}), "grid.sigma.start: must be >= 0"),
    ("negative-param", _set("model.params.n_b", -0.1), "model.params.n_b: must be >= 0"),
    ("bad-plot-kind", _set("plots", ["mapp"]), "plots[0]: must be one of amplitude"),
]


@pytest.mark.parametrize("mutate, expected", [c[1:] for c in BAD_CONFIGS], ids=[c[0] for c in BAD_CONFIGS])
def test_validation_names_yaml_path_and_value(mutate, expected):
    config = copy.deepcopy(MAIN)
    mutate(config)
    with pytest.raises(ConfigError) as info:
        parse_spec(_yaml(config))
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(expected), message
    assert message.startswith(info.value.path + ": ")


def test_valid_main_config_parses():
    spec = parse_spec(_yaml(MAIN))
    assert spec.axis_names == ("Omega", "sigma")
    assert spec.shape == (5, 2)
    np.testing.assert_allclose(spec.axes[0].values, np.linspace(1.0, 2.6, 5))
    assert spec.chunk_size == 4
    log = copy.deepcopy(MAIN)
    log["grid"]["Omega"] = {"start": 1.0, "stop": 4.0, "num": 3, "spacing": "log"}
    np.testing.assert_allclose(parse_spec(_yaml(log)).axes[0].values, [1.0, 2.0, 4.0])


def test_not_yaml_or_not_a_mapping_is_one_line():
    for text in ("model: [unclosed", "- just\n- a list\n"):
        with pytest.raises(ConfigError) as info:
            parse_spec(text)
        assert "\n" not in str(info.value)


def test_bad_config_exits_2_and_leaves_existing_output_untouched(tmp_path):
    config = copy.deepcopy(MAIN)
    config["grid"]["Omega"]["num"] = -3
    out = tmp_path / "precious.h5"
    out.write_bytes(b"not yours to touch\x00" * 10)
    before = out.read_bytes()
    path = _write(tmp_path / "bad.yaml", config)
    proc = subprocess.run(["gr-jax", "run", path, "--out", str(out)], capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "grid.Omega.num: must be a positive integer, got -3" in lines[0]
    assert out.read_bytes() == before
    assert sorted(os.listdir(tmp_path)) == ["bad.yaml", "precious.h5"]


# --------------------------------------------------------------------------------------------
# Kernel (item 3)


def test_one_compilation_serves_every_chunk_including_the_padded_one(main_run):
    report = main_run["report"]
    assert report.chunks_total == 3 and report.chunks_computed == 3  # 10 points in 4 + 4 + 2 (padded)
    # One compiled variant serves the three chunks, and the run traced the point function once
    # (none if an earlier test of this process had compiled this kernel already).
    assert main_run["kernel"]._cache_size() == 1
    assert main_run["traces"] == 1 - main_run["variants_before"]


def _grid_index(spec, omega_index, sigma_index):
    return spec.axes[0].values[omega_index], spec.axes[1].values[sigma_index]


@pytest.mark.parametrize("omega_index, sigma_index", [(1, 0), (4, 1)])  # chunk 0 and the padded chunk 2
def test_chunk_equals_single_point_analyses(main_run, omega_index, sigma_index):
    spec = main_run["spec"]
    omega, sigma = _grid_index(spec, omega_index, sigma_index)
    params = spec.base_params.replace(sigma=float(sigma))
    with h5py.File(main_run["path"], "r") as f:
        stored = {name: f[name][omega_index, sigma_index] for name in
                  ("linear/growth_rate", "linear/stable", "hb/theta_x0", "hb/lam", "hb/n_branches",
                   "ode/theta_x_amp", "ode/xi_amp", "ode/lam", "ode/status")}
    lin = linear_stability(params, omega)
    np.testing.assert_allclose(stored["linear/growth_rate"], lin.growth_rate, rtol=1e-9, atol=1e-12)
    assert stored["linear/stable"] == int(lin.stable)
    hb = limit_cycles(params, omega, options=HBOptions(max_branches=3))
    np.testing.assert_allclose(stored["hb/theta_x0"], hb.branches.theta_x0, rtol=1e-7, atol=1e-10)
    np.testing.assert_allclose(stored["hb/lam"], hb.branches.lam, rtol=1e-7, atol=1e-10)
    assert stored["hb/n_branches"] == int(hb.n_branches)
    ode = simulate(params, omega, 0.1, options=integration_options(spec.analyses["ode"]))
    np.testing.assert_allclose(stored["ode/theta_x_amp"], ode.theta_x_amplitude, rtol=1e-6, atol=1e-10)
    np.testing.assert_allclose(stored["ode/xi_amp"], ode.lag_amplitude, rtol=1e-6, atol=1e-10)
    np.testing.assert_allclose(stored["ode/lam"], ode.lam, rtol=1e-6)
    assert stored["ode/status"] == int(ode.status)


def test_results_vary_over_the_grid(main_run):
    # Guard against a kernel that ignores its axis inputs (e.g. a constant baked in).
    with h5py.File(main_run["path"], "r") as f:
        growth = f["linear/growth_rate"][()]
        amp = f["ode/theta_x_amp"][()]
        assert f["progress/chunk_done"][()].tolist() == [1, 1, 1]
    assert np.all(np.isfinite(growth)) and np.all(np.isfinite(amp))
    assert np.ptp(growth[:, 0]) > 1e-3           # over Omega
    np.testing.assert_array_equal(growth[:, 0], growth[:, 1])   # sigma has no linear effect
    inside = growth[:, 0] > 0
    assert inside.any()
    assert np.all(np.abs(amp[inside, 0] - amp[inside, 1]) > 1e-3)  # but sets the limit cycle


# --------------------------------------------------------------------------------------------
# Resume after kill -9 (item 3)

KILLABLE = textwrap.dedent("""
    import sys, time
    from gr_jax.storage import hdf5

    original = hdf5.SweepFile.write_chunk

    def write_then_wait(self, index, values):
        # Test-only: announce each chunk once it is written and marked done, then wait to be killed.
        original(self, index, values)
        print(f"CHUNK-DONE {index}", flush=True)
        time.sleep(120)

    hdf5.SweepFile.write_chunk = write_then_wait
    from gr_jax.cli import main
    sys.exit(main(sys.argv[1:]))
""")


def test_kill_9_resume_matches_uninterrupted_run(main_run, tmp_path, monkeypatch, capsys):
    config = main_run["config"]
    out = str(tmp_path / "B.h5")
    script = tmp_path / "killable.py"
    script.write_text(KILLABLE)
    proc = subprocess.Popen([sys.executable, str(script), "run", config, "--out", out, "--no-plots", "--quiet"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = ""
        for line in proc.stdout:
            if line.startswith("CHUNK-DONE"):
                break
        assert line.startswith("CHUNK-DONE"), proc.stderr.read() if proc.poll() is not None else line
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdout.close()
        proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL
    with h5py.File(out, "r") as f:
        done = f["progress/chunk_done"][()].astype(bool)
    assert 0 < done.sum() < len(done)
    pending = [int(i) for i in np.flatnonzero(~done)]

    written = []
    original = SweepFile.write_chunk

    def recording(self, index, values):
        written.append(index)
        return original(self, index, values)

    monkeypatch.setattr(SweepFile, "write_chunk", recording)
    assert cli.main(["run", config, "--out", out, "--no-plots", "--quiet"]) == 0
    stdout = capsys.readouterr().out
    assert f"{len(pending)} of 3 chunks computed now (resumed)" in stdout
    assert written == pending
    _assert_same_datasets(main_run["path"], out)


def test_changed_config_refuses_to_resume_unless_overwrite(main_run, tmp_path, capsys):
    out = str(tmp_path / "C.h5")
    assert cli.main(["run", main_run["config"], "--out", out, "--no-plots", "--quiet"]) == 0
    _assert_same_datasets(main_run["path"], out)
    with open(out, "rb") as fh:
        before = fh.read()
    changed = copy.deepcopy(MAIN)
    changed["grid"]["Omega"]["stop"] = 2.5
    config = _write(tmp_path / "changed.yaml", changed)
    capsys.readouterr()
    assert cli.main(["run", config, "--out", out, "--no-plots", "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--overwrite" in err and "different config" in err
    with open(out, "rb") as fh:
        assert fh.read() == before

    assert cli.main(["run", config, "--out", out, "--no-plots", "--quiet", "--overwrite"]) == 0
    with h5py.File(out, "r") as f:
        omega = f["axes/Omega"][()]
        growth = f["linear/growth_rate"][:, 0]
        assert f["progress/chunk_done"][()].all()
        assert "stop: 2.5" in f.attrs["config"]
    np.testing.assert_allclose(omega, np.linspace(1.0, 2.5, 5))
    params = main_run["spec"].base_params.replace(sigma=0.2)
    expected = [float(linear_stability(params, w).growth_rate) for w in omega]
    np.testing.assert_allclose(growth, expected, rtol=1e-9, atol=1e-12)


# --------------------------------------------------------------------------------------------
# Regimes (item 4)

REGIMES = {
    "model": {"preset": "tang_dowell_1986", "blade_damper": "hydraulic", "params": {"m_hx": 0.5, "sigma": 0.4}},
    "grid": {"Omega": [1.0, 1.5, 2.65, 2.8]},
    "analyses": {"linear": {}, "hb": {}},
    "output": "regimes.h5",
    "run": {"chunk_size": 3},
}


def test_regime_codes_and_flag_meanings(tmp_path):
    spec = parse_spec(_yaml(REGIMES))
    path = str(tmp_path / "regimes.h5")
    runner.run_sweep(spec, output=path, progress=None)
    with h5py.File(path, "r") as f:
        regime = f["map/regime"]
        codes = regime[()]
        assert regime.dtype == np.int8
        assert str(regime.attrs["flag_meanings"]).split() == list(regimes.NAMES)
        np.testing.assert_array_equal(regime.attrs["flag_values"], np.arange(len(regimes.NAMES)))
        assert regime.attrs["units"] == "1"
        stable = f["linear/stable"][()]
        n_branches = f["hb/n_branches"][()]
    names = [regimes.NAMES[c] for c in codes]
    assert names == ["stable", "limit_cycle", "disturbance_dependent", "stable"]
    # and for the reasons the rules give: linearly stable without a cycle; one cycle inside the
    # band; two harmonic-balance branches (threshold and stable cycle) beside a stable rest state.
    np.testing.assert_array_equal(stable, [1, 0, 1, 1])
    np.testing.assert_array_equal(n_branches, [0, 1, 2, 0])


# --------------------------------------------------------------------------------------------
# Boundaries (item 5)

BOUNDARY = {
    "model": {"preset": "tang_dowell_1986", "blade_damper": "hydraulic", "params": {"m_hx": 0.5}},
    "grid": {"Omega": {"start": 0.8, "stop": 3.0, "num": 6}, "n_b": [0.02, 0.05, 0.08]},
    "analyses": {"linear": {}},
    "output": "boundary.h5",
    "run": {"chunk_size": 4},
}


def test_boundaries_equal_unstable_bands_and_growth_changes_sign(tmp_path):
    spec = parse_spec(_yaml(BOUNDARY))
    path = str(tmp_path / "boundary.h5")
    runner.run_sweep(spec, output=path, progress=None)
    with h5py.File(path, "r") as f:
        group = f["map/boundary"]
        assert group.attrs["axis"] == "n_b"
        lower, upper, count = group["lower"][()], group["upper"][()], group["count"][()]
        np.testing.assert_array_equal(group["n_b"][()], [0.02, 0.05, 0.08])
        assert group["lower"].attrs["units"] == "Hz"
    assert lower.shape == (3, runner.MAX_BANDS)
    for i, n_b in enumerate(BOUNDARY["grid"]["n_b"]):
        params = spec.base_params.replace(n_b=n_b)
        bands = unstable_bands(params, 0.8, 3.0, options=BandsOptions(max_bands=runner.MAX_BANDS))
        assert count[i] == int(bands.count) == 1
        np.testing.assert_allclose(lower[i], bands.edges[:, 0], atol=1e-6, equal_nan=True)
        np.testing.assert_allclose(upper[i], bands.edges[:, 1], atol=1e-6, equal_nan=True)
        lo, hi = lower[i, 0], upper[i, 0]
        assert 0.8 < lo < hi < 3.0

        def g(w, params=params):
            return float(linear_stability(params, w).growth_rate)

        assert g(lo - 1e-4) < 0 < g(lo + 1e-4)
        assert g(hi - 1e-4) > 0 > g(hi + 1e-4)
        assert abs(g(lo)) < 1e-4 and abs(g(hi)) < 1e-4
    # the boundary moves with the other axis (it is not one curve copied)
    assert np.ptp(lower[:, 0]) > 1e-2


# --------------------------------------------------------------------------------------------
# xarray (item 4)


def test_xarray_opens_groups_with_labelled_dimensions(main_run):
    xr = pytest.importorskip("xarray")
    path, spec = main_run["path"], main_run["spec"]
    omega, sigma = spec.axes[0].values, spec.axes[1].values
    with xr.open_dataset(path, group="linear", engine="h5netcdf") as ds:
        assert ds["growth_rate"].dims == ("Omega", "sigma")
        np.testing.assert_array_equal(ds["Omega"].values, omega)
        np.testing.assert_array_equal(ds["sigma"].values, sigma)
        assert ds["growth_rate"].attrs["units"] == "Hz"
        with h5py.File(path, "r") as f:
            np.testing.assert_array_equal(ds["growth_rate"].values, f["linear/growth_rate"][()])
        # label-based selection works
        assert float(ds["growth_rate"].sel(Omega=omega[2], sigma=sigma[1])) == pytest.approx(
            float(ds["growth_rate"].values[2, 1]))
    with xr.open_dataset(path, group="hb", engine="h5netcdf") as ds:
        assert ds["theta_x0"].dims == ("Omega", "sigma", "branch")
        assert ds.sizes["branch"] == 3
        assert ds["theta_x0"].attrs["units"] == "rad"
    with xr.open_dataset(path, group="ode", engine="h5netcdf") as ds:
        assert ds["xi_amp"].dims == ("Omega", "sigma", "blade")
        assert ds.sizes["blade"] == spec.structure["N"]
        assert ds["theta_x_amp"].dims == ("Omega", "sigma")
        assert "flag_meanings" in ds["status"].attrs
        np.testing.assert_array_equal(ds["Omega"].values, omega)
    with xr.open_dataset(path, group="map", engine="h5netcdf") as ds:
        assert ds["regime"].dims == ("Omega", "sigma")
        np.testing.assert_array_equal(ds["sigma"].values, sigma)
    with xr.open_dataset(path, group="map/boundary", engine="h5netcdf") as ds:
        assert ds["lower"].dims == ("sigma", "band")
        np.testing.assert_array_equal(ds["sigma"].values, sigma)


def test_root_attributes(main_run):
    with h5py.File(main_run["path"], "r") as f:
        attrs = dict(f.attrs)
        with open(main_run["config"]) as fh:
            assert attrs["config"] == fh.read()
        for key in ("gr_jax_version", "created", "config_hash"):
            assert key in attrs
        assert any(k.startswith("assumed_") for k in attrs)
        for name in ("linear/growth_rate", "hb/theta_x0", "ode/theta_x_amp", "ode/status", "map/regime"):
            assert "units" in f[name].attrs, name
        np.testing.assert_array_equal(f["axes/Omega"][()], main_run["spec"].axes[0].values)
        assert f["axes/Omega"].attrs["units"] == "Hz"


def test_importing_gr_jax_turns_on_float64(main_run):
    # In a fresh process (this one's conftest turns float64 on by itself): JAX starts in float32,
    # and importing gr_jax makes float64 the default, for the parameters and for the arithmetic
    # of an analysis: its growth rate there equals this process's float64 one to rounding (in
    # float32 it is off by 3e-6 of its value at 1.5 Hz).
    script = ("import jax, jax.numpy as jnp; assert jnp.asarray(1.0).dtype == jnp.float32; "
              "import gr_jax; assert jnp.asarray(1.0).dtype == jnp.float64; "
              "from gr_jax.parameters import tang_dowell_1986; from gr_jax.analyses.linear import linear_stability; "
              "p = tang_dowell_1986(); assert p.sigma.dtype == jnp.float64; "
              "g = linear_stability(p, 1.5).growth_rate; assert g.dtype == jnp.float64; print(float(g).hex())")
    env = {k: v for k, v in os.environ.items() if k != "JAX_ENABLE_X64"}
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == 0, proc.stderr
    here = float(linear_stability(tang_dowell_1986(), 1.5).growth_rate)
    assert abs(float.fromhex(proc.stdout.strip()) - here) <= 1e-12 * abs(here), (proc.stdout, here)
    # and the sweep's physics results are stored in float64
    with h5py.File(main_run["path"], "r") as f:
        for name in ("linear/growth_rate", "hb/theta_x0", "ode/theta_x_amp"):
            assert f[name].dtype == np.float64, name
