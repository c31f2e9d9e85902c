"""Sizing files (gr_jax.sizing.config): the examples in sweeps/ are valid, and every kind of bad
input is refused before any work with an error that names the offending key."""

from __future__ import annotations

import copy
import glob
import os

import numpy as np
import pytest
import yaml

from gr_jax.sizing.config import load_sizing, parse_sizing
from gr_jax.sweep.spec import ConfigError

SWEEPS = os.path.join(os.path.dirname(__file__), os.pardir, "sweeps")

GOOD = {
    "model": {"preset": "tang_dowell_1986", "blade_damper": "hydraulic", "params": {"m_hx": 0.5}},
    "design": {"sigma": {"init": 0.5, "lower": 0.01, "upper": 5.0}},
    "speeds": {"start": 1.2, "stop": 2.6, "num": 141},
    "objective": {"minimize": "size"},
    "constraints": {"peak_roll_amplitude": {"max": 1.0}, "peak_lag_deg": {"max": 20.0}},
    "output": "size.h5",
}


def _parse(config) -> object:
    return parse_sizing(yaml.safe_dump(config, sort_keys=False), source="test.yaml")


def _with(path: str, value):
    """GOOD with the dotted ``path`` set to ``value`` (``DELETE`` removes it)."""
    config = copy.deepcopy(GOOD)
    *parents, last = path.split(".")
    node = config
    for key in parents:
        node = node.setdefault(key, {})
    if value is DELETE:
        del node[last]
    else:
        node[last] = value
    return config


DELETE = object()


def test_documented_example_parses():
    spec = _parse(GOOD)
    assert spec.names == ("sigma",)
    assert spec.objective == "size"
    assert spec.constraints == {"peak_roll_amplitude": ("max", 1.0), "peak_lag_deg": ("max", 20.0)}
    np.testing.assert_allclose(spec.speeds, np.linspace(1.2, 2.6, 141))
    assert float(spec.base_params.m_hx) == 0.5


@pytest.mark.parametrize("path", sorted(glob.glob(os.path.join(SWEEPS, "size_*.yaml"))),
                         ids=lambda p: os.path.basename(p))
def test_examples_in_sweeps_are_valid(path):
    spec = load_sizing(path)
    assert spec.constraints and spec.output.endswith(".h5")


def test_two_variable_problem_and_operating_points():
    two = _with("design.m_hx", {"init": 0.5, "lower": 0.0, "upper": 2.0})
    del two["model"]["params"]
    two["objective"] = {"minimize": "size", "weights": {"sigma": 1.0, "m_hx": 2.0}}
    spec = _parse(two)
    assert spec.names == ("sigma", "m_hx") and spec.weights == {"sigma": 1.0, "m_hx": 2.0}
    friction = copy.deepcopy(GOOD)
    friction["model"] = {"preset": "tang_dowell_1986", "blade_damper": "dry_friction"}
    friction["design"] = {"m_db": {"init": 0.04, "lower": 0.005, "upper": 0.05}}
    friction["operating_points"] = [1.78]
    friction["constraints"] = {"disturbance_threshold": {"min": 0.3}}
    spec = _parse(friction)
    assert spec.points.tolist() == [1.78] and spec.constraints == {"disturbance_threshold": ("min", 0.3)}


BAD = [
    # (path set, value, the path the error must name, a word of the message)
    ("design.sigmaa", {"init": 0.5, "lower": 0.01, "upper": 5.0}, "design.sigmaa", "sigma"),
    ("design.P_x", {"init": 0.5, "lower": 0.1, "upper": 1.0}, "design.P_x", "damper"),
    ("design.m_hx", {"init": 0.5, "lower": 0.0, "upper": 2.0}, "design.m_hx", "model.params.m_hx"),
    ("design.sigma.lower", 6.0, "design.sigma.upper", "above lower"),
    ("design.sigma.init", 9.0, "design.sigma.init", "9"),
    ("design.sigma.upper", "big", "design.sigma.upper", "number"),
    ("design.sigma.step", 0.1, "design.sigma.step", "step"),
    ("speeds", {"start": 2.6, "stop": 1.2, "num": 5}, "speeds", "increase"),
    ("speeds", [1.2, -1.0], "speeds[1]", "> 0"),
    ("objective.minimize", "peak_rol_amplitude", "objective.minimize", "peak_roll_amplitude"),
    ("objective.minimize", "disturbance_threshold", "objective.minimize", "min"),
    ("objective.weights", {"m_hx": 1.0}, "objective.weights.m_hx", "design variable"),
    ("objective.weights", {"sigma": -1.0}, "objective.weights.sigma", "> 0"),
    ("constraints.peak_lag", {"max": 20.0}, "constraints.peak_lag", "peak_lag_deg"),
    ("constraints.peak_lag_deg", 20.0, "constraints.peak_lag_deg", "max: 20"),
    ("constraints.peak_lag_deg", {"max": 20.0, "min": 1.0}, "constraints.peak_lag_deg", "exactly one"),
    ("constraints.peak_lag_deg", {"below": 20.0}, "constraints.peak_lag_deg.below", "max"),
    ("constraints.peak_roll_amplitude", {"max": -1.0}, "constraints.peak_roll_amplitude.max", "never"),
    ("constraints.peak_lag_deg", {"max": 200.0}, "constraints.peak_lag_deg.max", "stop"),
    ("constraints.disturbance_threshold", {"min": 0.3}, "constraints.disturbance_threshold", "friction"),
    ("operating_points", [1.78], "operating_points", "disturbance_threshold"),
    ("model.N", 2, "model.N", "3"),
    ("model.geometry", "exact", "model.geometry", "linear"),
    ("hb.seed_amplitudes", [], "hb.seed_amplitudes", "non-empty"),
    ("disturbance.upper", 0.01, "disturbance.upper", "above"),
    # The friction models are fixed (smoothed surrogate for the gradient, stick and slip for the
    # check): a sizing file takes no integration options.
    ("disturbance.stick_band", 1e-6, "disturbance.stick_band", "lower, upper"),
    ("disturbance.sign_smoothing", 0.01, "disturbance.sign_smoothing", "lower, upper"),
    ("optimizer.p", 0.5, "optimizer.p", ">= 1"),
    ("optimizer.tighten", 1.0, "optimizer.tighten", "> 1"),
    ("optimizer.max_iter", 0, "optimizer.max_iter", "integer"),
    ("optimizer.speed", 1, "optimizer.speed", "tol"),
    ("check.grid", 2, "check.grid", ">= 3"),
    ("check.time_integration", "yes", "check.time_integration", "true or false"),
    ("output", "size.csv", "output", ".h5"),
    ("plots", ["amplitude", "map"], "plots[1]", "convergence"),
    ("output", DELETE, "output", "missing"),
    ("speeds", DELETE, "speeds", "missing"),
    ("colour", "red", "colour", "unknown"),
]


@pytest.mark.parametrize("path,value,where,word", BAD, ids=[b[2] + ":" + str(b[1])[:20] for b in BAD])
def test_bad_input_names_the_key(path, value, where, word):
    config = _with(path, value)
    with pytest.raises(ConfigError) as err:
        _parse(config)
    assert err.value.path == where, str(err.value)
    assert word in str(err.value)


def test_peak_growth_rate_needs_a_viscous_design_variable():
    config = _with("objective.minimize", "peak_growth_rate")
    with pytest.raises(ConfigError) as err:
        _parse(config)
    assert err.value.path == "objective.minimize" and "n_b" in str(err.value)


def test_not_yaml_and_not_a_mapping():
    with pytest.raises(ConfigError, match="not valid YAML at line 1"):
        parse_sizing("design: [1, 2", source="test.yaml")
    with pytest.raises(ConfigError, match="a sizing file is a mapping"):
        parse_sizing("- 1\n- 2\n", source="test.yaml")


SIZING_TEXT = """\
model: {preset: tang_dowell_1986, blade_damper: hydraulic, params: {m_hx: 5e-1}}
design: {sigma: {init: .5, lower: 1e-2, upper: 5E+0}}
speeds: {start: 1.2, stop: 2.6, num: 1.41e2}
objective: {minimize: size}
constraints: {peak_roll_amplitude: {max: 1.}, peak_lag_deg: {max: 2e1}}
optimizer: {tol: 1e-6, max_iter: 2e2}
output: size.h5
"""


def test_numbers_as_people_write_them():
    spec = parse_sizing(SIZING_TEXT)
    assert spec.design[0] == type(spec.design[0])("sigma", 0.5, 0.01, 5.0)
    assert spec.speeds.size == 141 and float(spec.base_params.m_hx) == 0.5
    assert spec.constraints == {"peak_roll_amplitude": ("max", 1.0), "peak_lag_deg": ("max", 20.0)}
    assert spec.optimizer["tol"] == 1e-6 and spec.optimizer["max_iter"] == 200


def test_duplicate_keys_and_messages_without_the_file_name(tmp_path):
    with pytest.raises(ConfigError) as err:
        parse_sizing(SIZING_TEXT.replace("{minimize: size}", "{minimize: size, minimize: peak_lag_deg}"),
                     source="test.yaml")
    assert err.value.path == "objective.minimize" and "duplicate key at line 4 (first at line 4)" in str(err.value)
    for text in ("design: [1, 2", "- 1\n"):
        with pytest.raises(ConfigError) as err:
            parse_sizing(text, source="test.yaml")
        assert "test.yaml" not in str(err.value)
    path = tmp_path / "latin.yaml"
    path.write_bytes(SIZING_TEXT.encode() + b"title: \"\xe9\"\n")
    with pytest.raises(ConfigError) as err:
        load_sizing(str(path))
    assert str(err.value) == "the sizing file is not UTF-8 text: byte 0xe9 at line 8 (save it as UTF-8)"
    assert str(path) not in str(err.value)


@pytest.mark.parametrize("path,value,where,word", [
    ("speeds", [1.2, 1.8, 1.5], "speeds[2]", "sort"),
    ("speeds", {"start": 1.2, "stop": 2.6, "num": 1e12}, "speeds.num", "at most"),
    ("optimizer.max_iter", 2.5, "optimizer.max_iter", "positive integer"),
    ("model.N", 1e20, "model.N", "at most 64 blades"),
])
def test_axes_and_counts(path, value, where, word):
    with pytest.raises(ConfigError) as err:
        _parse(_with(path, value))
    assert err.value.path == where and word in str(err.value), str(err.value)
