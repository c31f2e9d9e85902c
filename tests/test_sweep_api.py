"""The Python sweep API: ``sweep_spec`` (the same validation as a sweep file, a YAML text that
reads back to an equal spec), ``compute_sweep`` (the arrays of the file, to the bit), and the
sizing grid check through it (the quantities of the old YAML-and-temporary-file path).

Grids are tiny and chunk sizes do not divide them, so the last chunk is padded.
"""

from __future__ import annotations

import os

import numpy as np
import pytest
import yaml

import gr_jax
from gr_jax import sweep
from gr_jax.parameters import tang_dowell_1986
from gr_jax.storage import read_sweep
from gr_jax.sweep.compute import compute_sweep
from gr_jax.sweep.runner import run_sweep
from gr_jax.sweep.spec import ConfigError, load_spec, parse_spec, sweep_spec

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

#: Omega x sigma, linear and harmonic balance: 10 points in chunks of 4 (the last one padded),
#: with the stability boundary over sigma.
SMALL = {
    "title": "python sweep",
    "model": {"preset": "tang_dowell_1986", "blade_damper": "hydraulic", "params": {"m_hx": 0.3}},
    "grid": {"Omega": {"start": 1.0, "stop": 2.6, "num": 5}, "sigma": [0.2, 1.0]},
    "analyses": {"linear": {}, "hb": {"max_branches": 3}},
    "output": "small.h5",
    "plots": ["growth_rate", {"kind": "map", "x": "Omega", "y": "sigma"}],
    "run": {"chunk_size": 4},
}


def _python_small(**changes):
    """SMALL built from Python objects: a RotorParams, numpy arrays and an axis mapping."""
    args = dict(model=tang_dowell_1986(blade_damper="hydraulic", m_hx=0.3),
                grid={"Omega": {"start": 1.0, "stop": 2.6, "num": np.int64(5)}, "sigma": np.array([0.2, 1.0])},
                analyses={"linear": {}, "hb": {"max_branches": 3}}, output="small.h5",
                plots=("growth_rate", ("map", {"x": "Omega", "y": "sigma"})), title="python sweep",
                run={"chunk_size": 4})
    args.update(changes)
    return sweep_spec(**args)


def test_public_names():
    assert gr_jax.sweep_spec is sweep_spec and gr_jax.compute_sweep is compute_sweep
    assert gr_jax.run_sweep is run_sweep and sweep.sweep_spec is sweep_spec and sweep.compute_sweep is compute_sweep
    assert {"SweepSpec", "SweepResult", "sweep_spec", "compute_sweep", "run_sweep"} <= set(gr_jax.__all__)


def test_python_spec_equals_the_yaml_one_and_its_text_reads_back():
    from_yaml = parse_spec(yaml.safe_dump(SMALL, sort_keys=False))
    built = _python_small()
    assert built == from_yaml
    assert built.content_hash() == from_yaml.content_hash()
    # the model as the mapping of a sweep file gives the same spec
    assert _python_small(model=dict(SMALL["model"])) == from_yaml
    # the spec's text is YAML that reads back to an equal spec with the same hash
    again = parse_spec(built.text)
    assert again == built and again.content_hash() == built.content_hash() and again.text == built.text
    assert yaml.safe_load(built.text)["grid"]["sigma"] == [0.2, 1.0]


def test_python_spec_of_values_that_do_not_print_short_reads_back_exactly():
    omega = np.linspace(1.0, 3.0, 7) * (1 + 1e-13)  # floats whose short repr has 17 digits
    built = sweep_spec(tang_dowell_1986(blade_damper="dry_friction", m_db=0.0312345678901234, N=4),
                       {"Omega": omega, "theta_x0": [0.05, 0.1]}, {"ode": {"t_end": 5.0, "window": 1.0}},
                       output="x.h5")
    again = parse_spec(built.text)
    assert again == built and again.content_hash() == built.content_hash()
    assert np.array_equal(again.axes[0].values, omega)
    assert built.overrides == {"m_db": 0.0312345678901234} and built.structure["N"] == 4


def test_yaml_specs_keep_their_text():
    for name in ("fig2.yaml", "mdb_disturbance_dry.yaml", "branches_hydraulic.yaml"):
        path = os.path.join(ROOT, "sweeps", name)
        with open(path, encoding="utf-8") as fh:
            assert load_spec(path).text == fh.read()


@pytest.mark.parametrize("changes, message", [
    ({"grid": {"Omega": np.array([1.0, 1.0])}},
     "grid.Omega[1]: 1.0 repeats the value before it (grid.Omega[0]): remove the duplicate (an axis holds distinct values)"),
    ({"grid": {"Omega": [1.0, 2.0], "sigmaa": [0.1]}}, None),
    ({"analyses": {"linear": {}, "hb": {"max_branches": 0}}}, None),
    ({"output": "small.txt"}, "output: must end in .h5 or .hdf5, got 'small.txt'"),
    ({"model": {"preset": "tang_dowell_1986", "blade_damper": "viscous", "params": {"m_hx": 0.5}}}, None),
])
def test_python_spec_errors_are_the_yaml_errors(changes, message):
    raw = {**SMALL, **{k: v for k, v in changes.items()}}
    raw = yaml.safe_load(yaml.safe_dump({k: sweep.spec.plain(v) for k, v in raw.items()}, sort_keys=False))
    with pytest.raises(ConfigError) as from_yaml:
        parse_spec(yaml.safe_dump(raw, sort_keys=False))
    with pytest.raises(ConfigError) as from_python:
        _python_small(**changes)
    assert str(from_python.value) == str(from_yaml.value)
    assert from_python.value.path == from_yaml.value.path
    if message is not None:
        assert str(from_python.value) == message


def test_a_batched_rotor_is_refused_by_name():
    batch = tang_dowell_1986(blade_damper="hydraulic").replace(sigma=np.array([[0.2], [0.4]]) * np.ones((2, 3)))
    with pytest.raises(ConfigError, match=r"^model\.params\.sigma: a sweep's model is one rotor"):
        _python_small(model=batch)


def test_a_spec_without_output_computes_and_runs_only_with_a_path(tmp_path):
    built = _python_small(output=None)
    assert built.output == "" and "output" not in yaml.safe_load(built.text)
    with pytest.raises(ValueError, match="output: this spec names no output file"):
        run_sweep(built, progress=None)


def test_compute_sweep_equals_the_file_to_the_bit(tmp_path):
    spec = _python_small(output=None)
    result = compute_sweep(spec)
    path = str(tmp_path / "small.h5")
    run_sweep(spec, output=path, progress=None)
    stored = read_sweep(path)
    assert stored.config_text == spec.text
    assert list(result.axes) == list(stored.axes)
    assert all(np.array_equal(result.axes[n], stored.axes[n]) for n in stored.axes)
    assert result.grid_fields == stored.grid_fields
    assert sorted(result.fields) == sorted(stored.fields)
    assert "map/boundary/lower" in result.fields
    for name, values in stored.fields.items():
        got = result[name]
        assert got.dtype == values.dtype and got.shape == values.shape, name
        assert np.array_equal(got, values, equal_nan=values.dtype.kind == "f"), name
        assert result.field_dims[name] == stored.field_dims[name], name
        wanted = {k: v for k, v in stored.field_attrs[name].items() if k not in ("NAME",)}
        assert wanted.keys() == result.field_attrs[name].keys(), name
        for key, value in wanted.items():
            x, y = np.asarray(value), np.asarray(result.field_attrs[name][key])
            assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), (name, key)


# --------------------------------------------------------------------------------------------
# Sizing: the brute-force grid in memory gives the quantities of the sweep files it used to write

SIZING = {
    "title": "small sizing problem",
    "model": {"preset": "tang_dowell_1986", "blade_damper": "hydraulic", "params": {"m_hx": 0.5}},
    "design": {"sigma": {"init": 0.5, "lower": 0.05, "upper": 5.0}},
    "speeds": {"start": 1.3, "stop": 2.4, "num": 6},
    "objective": {"minimize": "size"},
    "constraints": {"peak_roll_amplitude": {"max": 1.0}, "peak_growth_rate": {"max": 0.5}},
    "check": {"time_integration": False, "speeds": 3, "grid": 5},
    "output": "small.h5",
}


def _old_level_text(spec, values, output):
    """The sweep file the grid check wrote for one level before it used ``sweep_spec``."""
    model = {"preset": spec.preset, **spec.structure}
    if spec.overrides:
        model["params"] = dict(spec.overrides)
    grid = {name: [float(v) for v in vals] for name, vals in values.items()}
    grid["Omega"] = [float(w) for w in spec.speeds]
    analyses = {"hb": {k: (list(v) if isinstance(v, tuple) else v) for k, v in spec.hb.items()}, "linear": {}}
    text = {"title": "brute-force grid of a sizing problem", "model": model, "grid": grid, "analyses": analyses,
            "output": output, "run": {"chunk_size": 2048}}
    return yaml.safe_dump(text, sort_keys=False)


def test_sizing_grid_check_gives_the_quantities_of_the_old_sweep_files(tmp_path):
    from gr_jax.sizing import checks
    from gr_jax.sizing.config import parse_sizing

    spec = parse_sizing(yaml.safe_dump(SIZING, sort_keys=False))
    grid = checks.grid_check(spec, {"sigma": 0.5}, 0.5, num=5)
    assert len(grid["levels"]) >= 2
    for level, found in enumerate(grid["levels"][:2]):
        path = str(tmp_path / f"level{level}.h5")
        run_sweep(parse_spec(_old_level_text(spec, found["values"], path)), output=path, progress=None)
        old = checks.grid_quantities(spec, read_sweep(path), (5,))
        assert sorted(old) == sorted(found["quantities"])
        for name, values in old.items():
            assert np.array_equal(values, found["quantities"][name]), (level, name)
