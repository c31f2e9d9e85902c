"""Sweep and sizing files as people write them, and the inputs that used to pass validation and
fail later: every bad input is one line naming the YAML path, exit status 2, before any work.

Numbers in every written form; duplicated keys; unreadable, non-UTF-8, empty and too deeply
nested files; axes that do not run one way; grid points that are not valid rotors; per-blade
values for analyses of identical blades; histories, samples and plots that cannot work; constant
steps beyond the integrator's stability bound; the run's largest file size.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import time

import h5py
import numpy as np
import pytest
import yaml

from gr_jax import cli
from gr_jax.analyses.step_stability import fastest_linear_mode, stability_bound
from gr_jax.parameters import tang_dowell_1986
from gr_jax.config_checks import MAX_NESTING
from gr_jax.sizing.config import load_sizing, parse_sizing
from gr_jax.sweep.spec import (
    DEFAULT_MAX_FILE_SIZE,
    PLOT_KINDS,
    ConfigError,
    load_spec,
    parse_spec,
)

SWEEP = """\
model: {preset: tang_dowell_1986}
grid:
  Omega: [1.5, 1.8]
analyses:
  linear: {}
output: out.h5
"""

SIZING = """\
model: {preset: tang_dowell_1986, blade_damper: hydraulic, params: {m_hx: 0.5}}
design: {sigma: {init: 0.5, lower: 0.01, upper: 5.0}}
speeds: {start: 1.2, stop: 2.6, num: 141}
objective: {minimize: size}
constraints: {peak_roll_amplitude: {max: 1.0}}
output: size.h5
"""


def _sweep(**sections) -> str:
    """SWEEP with top-level sections replaced (values are YAML text, inserted as written)."""
    config = yaml.safe_load(SWEEP)
    lines = []
    for key in ("model", "grid", "analyses", "output", "plots", "run"):
        if key in sections:
            if sections[key] is not None:
                lines.append(f"{key}: {sections[key]}")
        elif key in config:
            lines.append(f"{key}: {json.dumps(config[key])}")  # JSON is YAML in flow style
    return "\n".join(lines) + "\n"


def _error(text: str) -> ConfigError:
    with pytest.raises(ConfigError) as info:
        parse_spec(text)
    assert "\n" not in str(info.value)
    return info.value


def _sizing_error(text: str) -> ConfigError:
    with pytest.raises(ConfigError) as info:
        parse_sizing(text)
    assert "\n" not in str(info.value)
    return info.value


def _cli(*argv) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main(list(argv))
    return code, out.getvalue(), err.getvalue()


def _one_line(text: str) -> str:
    lines = text.strip().splitlines()
    assert len(lines) == 1, text
    return lines[0]


# --------------------------------------------------------------------------------------------
# Numbers as people write them


NUMBER_FORMS = [("1e-8", 1e-8), ("1E+3", 1000.0), ("5e2", 500.0), ("-2.5e-3", -2.5e-3), (".5", 0.5),
                ("1.", 1.0), ("+1", 1.0), ("2", 2.0), ("1.5e0", 1.5), ("-.25", -0.25)]


@pytest.mark.parametrize("written, value", NUMBER_FORMS, ids=[w for w, _ in NUMBER_FORMS])
def test_sweep_numbers_in_every_form(written, value):
    spec = parse_spec(_sweep(analyses=f"{{ode: {{theta_x0: {written}, t_end: 3e1, window: 1e1}}}}"))
    assert spec.analyses["ode"]["theta_x0"] == value
    assert spec.analyses["ode"]["t_end"] == 30.0 and spec.analyses["ode"]["window"] == 10.0
    grid = parse_spec(_sweep(grid=f"{{Omega: [1.5e0, 2E0], theta_x0: [{written}]}}", analyses="{ode: {}}"))
    assert grid.axes[1].values.tolist() == [value]


@pytest.mark.parametrize("written, value", [(w, v) for w, v in NUMBER_FORMS if v > 0],
                         ids=[w for w, v in NUMBER_FORMS if v > 0])
def test_sizing_numbers_in_every_form(written, value):
    spec = parse_sizing(SIZING.replace("{max: 1.0}", f"{{max: {written}}}").replace("m_hx: 0.5", "m_hx: 5e-1"))
    assert spec.constraints["peak_roll_amplitude"] == ("max", value)
    assert float(spec.base_params.m_hx) == 0.5


def test_sizing_negative_number_in_e_notation():
    spec = parse_sizing(SIZING.replace("peak_roll_amplitude: {max: 1.0}", "peak_growth_rate: {max: -2.5e-3}"))
    assert spec.constraints["peak_growth_rate"] == ("max", -2.5e-3)


@pytest.mark.parametrize("written", [".inf", "-.inf", ".nan", "1e999"])
def test_non_finite_numbers_are_still_refused(written):
    err = _error(_sweep(analyses=f"{{ode: {{t_end: {written}}}}}"))
    assert err.path == "analyses.ode.t_end" and "must be a finite number" in str(err)


@pytest.mark.parametrize("written, shown", [("1e-8x", "'1e-8x'"), ("'1e-8'", "'1e-8'"), ("fast", "'fast'"), ("1.2.3", "'1.2.3'"),
                                            (".", "'.'")])
def test_a_string_that_is_not_a_number_names_its_path(written, shown):
    err = _error(_sweep(grid=f"{{Omega: [1.5, {written}]}}"))
    assert str(err) == f"grid.Omega[1]: must be a finite number, got {shown}"
    err = _sizing_error(SIZING.replace("init: 0.5", f"init: {written}"))
    assert str(err) == f"design.sigma.init: must be a finite number, got {shown}"


def test_whole_numbers_written_as_floats_are_counts():
    spec = parse_spec(_sweep(grid="{Omega: {start: 1.0, stop: 2.0, num: 1e1}}", run="{chunk_size: 6.4e1}"))
    assert spec.shape == (10,) and spec.chunk_size == 64
    assert parse_spec(_sweep(model="{preset: tang_dowell_1986, N: 4.0}")).structure["N"] == 4
    assert parse_sizing(SIZING + "optimizer: {max_iter: 1e2}\n").optimizer["max_iter"] == 100


@pytest.mark.parametrize("section, text, path, message", [
    ("model", "{preset: tang_dowell_1986, N: 1e20}", "model.N", "must be at most 64 blades, got 1e+20"),
    ("model", "{preset: tang_dowell_1986, N: 65}", "model.N", "must be at most 64 blades, got 65"),
    ("grid", "{Omega: {start: 1.0, stop: 2.0, num: 1e12}}", "grid.Omega.num", "must be at most 100000000 values per axis"),
    ("run", "{chunk_size: 2.5}", "run.chunk_size", "must be a positive integer, got 2.5"),
    ("analyses", "{ode: {max_steps: 1e20}}", "analyses.ode.max_steps", "must be at most 2147483647"),
])
def test_absurd_counts_are_one_line_errors(tmp_path, section, text, path, message):
    err = _error(_sweep(**{section: text}))
    assert err.path == path and str(err).startswith(f"{path}: {message}"), str(err)
    config = tmp_path / "absurd.yaml"
    config.write_text(_sweep(**{section: text}))
    code, _, stderr = _cli("validate", str(config))
    assert code == 2
    assert _one_line(stderr) == f"gr-jax: {config}: {err}"


def test_sizing_counts_are_bounded():
    err = _sizing_error(SIZING.replace("num: 141", "num: 1e12"))
    assert err.path == "speeds.num" and "at most" in str(err)
    err = _sizing_error(SIZING + "check: {speeds: 2.5}\n")
    assert str(err) == "check.speeds: must be a positive integer, got 2.5"


@pytest.mark.parametrize("hb, path, message", [
    ("{n_modes: 7}", "analyses.hb.n_modes", "must be at most 6 (the coupled system has 6 eigenvalues"),
    ("{max_branches: 1e9}", "analyses.hb.max_branches", "must be at most 64 branches"),
    ("{method: scna}", "analyses.hb.method", "must be one of scan, seeds, got 'scna' (did you mean 'scan'?)"),
    ("{n_scan: 4}", "analyses.hb.n_scan", "must be at least 8 whirl frequencies, got 4"),
    ("{n_scan: 1e-8}", "analyses.hb.n_scan", "must be a positive integer"),
    ("{n_scan: 100000}", "analyses.hb.n_scan", "must be at most 4096 whirl frequencies"),
])
def test_harmonic_balance_counts_are_bounded(hb, path, message):
    err = _error(_sweep(analyses=f"{{hb: {hb}}}"))
    assert err.path == path and message in str(err), str(err)
    assert parse_spec(_sweep(analyses="{hb: {n_modes: 6, max_branches: 64}}")).analyses["hb"]["n_modes"] == 6


# --------------------------------------------------------------------------------------------
# Duplicated keys


@pytest.mark.parametrize("text, path, line, first", [
    (SWEEP + "output: other.h5\n", "output", 7, 6),
    (SWEEP.replace("  linear: {}\n", "  linear: {}\n  linear: {}\n"), "analyses.linear", 6, 5),
    (SWEEP.replace("  Omega: [1.5, 1.8]\n", "  Omega: [1.5, 1.8]\n  Omega: [2.0]\n"), "grid.Omega", 4, 3),
    (SWEEP + "plots:\n  - {kind: map, kind: amplitude}\n", "plots[0].kind", 8, 8),
    (SWEEP.replace("{preset: tang_dowell_1986}", "{preset: tang_dowell_1986, params: {sigma: 0.2, sigma: 0.4}}"),
     "model.params.sigma", 1, 1),
])
def test_duplicated_keys_are_refused_at_any_depth(text, path, line, first):
    err = _error(text)
    assert err.path == path
    assert f"duplicate key at line {line} (first at line {first})" in str(err)


def test_duplicated_key_in_a_sizing_file():
    err = _sizing_error(SIZING + "output: again.h5\n")
    assert err.path == "output" and "duplicate key at line 7 (first at line 6)" in str(err)


def test_yaml_merge_keys_are_not_duplicates():
    text = SWEEP.replace("analyses:\n  linear: {}\n",
                         "defaults: &ode {t_end: 20.0, window: 5.0}\nanalyses:\n  ode: {<<: *ode, window: 4.0}\n")
    # The duplicate check runs on reading, before the keys are checked: 'window' merged from the
    # anchor and given again passed it, and 'defaults' (a place for the anchor) is then refused.
    assert _error(text).path == "defaults"


def test_an_alias_nested_in_itself_is_read_once():
    err = _error(SWEEP + "plots: &loop [*loop]\n")
    assert err.path == "plots[0]" and "must be a plot kind" in str(err)


# --------------------------------------------------------------------------------------------
# Files: unreadable, not UTF-8, empty, too deep; the path named once


def _deep_list(depth: int) -> str:
    return "[" * depth + "]" * depth + "\n"


def _deep_mapping(depth: int) -> str:
    return "{a: " * depth + "1" + "}" * depth + "\n"


@pytest.mark.parametrize("content, message", [
    (b"model: {preset: tang_dowell_1986}\ntitle: \"caf\xe9\"\n",
     "the sweep file is not UTF-8 text: byte 0xe9 at line 2 (save it as UTF-8)"),
    (_deep_list(5000).encode(), f"nested more than {MAX_NESTING} levels deep at line 1, column {MAX_NESTING + 1}"),
    (("grid: " + _deep_mapping(5000)).encode(), f"nested more than {MAX_NESTING} levels deep at line 1"),
    (b"", "the file is empty; a sweep file is a mapping with model, grid, analyses and output"),
    (b"# only a comment\n", "the file is empty"),
], ids=["latin-1", "deep-list", "deep-mapping", "empty", "comment-only"])
def test_unreadable_configs_are_one_line_errors(tmp_path, content, message):
    config = tmp_path / "bad.yaml"
    config.write_bytes(content)
    with pytest.raises(ConfigError) as info:
        load_spec(str(config))
    assert str(info.value).startswith(message), str(info.value)
    code, _, stderr = _cli("run", str(config), "--out", str(tmp_path / "out.h5"))
    assert code == 2
    assert _one_line(stderr).startswith(f"gr-jax: {config}: {message}")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.yaml"]


def test_nesting_at_the_limit_is_read():
    # MAX_NESTING levels in all: the top mapping and the grid mapping are two of them.
    text = SWEEP + "title: " + _deep_list(MAX_NESTING - 1)
    assert _error(text).path == "title"  # read, then refused as not a string


def test_sizing_file_reader_is_the_same(tmp_path):
    config = tmp_path / "size.yaml"
    config.write_bytes(SIZING.encode() + b"title: \"\xff\"\n")
    with pytest.raises(ConfigError, match="^the sizing file is not UTF-8 text: byte 0xff at line 7"):
        load_sizing(str(config))
    with pytest.raises(ConfigError, match=r"^cannot read the sizing file \(No such file or directory\)$"):
        load_sizing(str(tmp_path / "missing.yaml"))


@pytest.mark.parametrize("content, message", [
    ("model: [1, 2\n", "not valid YAML at line 2, column 1"),
    ("- 1\n- 2\n", "a sweep file is a mapping with model, grid, analyses and output; got [1, 2]"),
    (None, "cannot read the sweep file (No such file or directory)"),
], ids=["syntax", "not-a-mapping", "missing"])
def test_validate_names_the_config_path_once(tmp_path, content, message):
    config = tmp_path / "config.yaml"
    if content is not None:
        config.write_text(content)
    code, _, stderr = _cli("validate", str(config))
    line = _one_line(stderr)
    assert code == 2
    assert line.startswith(f"gr-jax: {config}: {message}"), line
    assert line.count(str(config)) == 1 and line.count("config.yaml") == 1


# --------------------------------------------------------------------------------------------
# Axes run one way


@pytest.mark.parametrize("axis, path, words", [
    ("[2.0, 1.2, 1.8, 1.5]", "grid.Omega[2]", ["1.8 after 1.2", "sort the axis"]),
    ("[1.2, 1.5, 1.4]", "grid.Omega[2]", ["1.4 after 1.5", "increase until grid.Omega[1]", "sort the axis"]),
    ("[1.5, 1.5]", "grid.Omega[1]", ["1.5 repeats", "remove the duplicate"]),
    ("[1.2, 1.5, 1.8, 1.5]", "grid.Omega[3]", ["1.5 after 1.8", "sort"]),
    ("{start: 1.5, stop: 1.5, num: 10}", "grid.Omega", ["start and stop are both 1.5", "num: 1"]),
])
def test_axes_must_be_strictly_monotonic(axis, path, words):
    err = _error(_sweep(grid=f"{{Omega: {axis}}}"))
    assert err.path == path, str(err)
    for word in words:
        assert word in str(err), str(err)


def test_decreasing_and_single_valued_axes_stay_allowed():
    spec = parse_spec(_sweep(grid="{Omega: {start: 2.0, stop: 1.0, num: 3}, sigma: [0.6, 0.4, 0.2]}"))
    assert spec.axes[0].values.tolist() == [2.0, 1.5, 1.0] and spec.axes[1].values.tolist() == [0.6, 0.4, 0.2]
    assert parse_spec(_sweep(grid="{Omega: {start: 1.5, stop: 1.5, num: 1}, sigma: [0.4]}")).shape == (1, 1)
    assert parse_spec(_sweep(grid="{Omega: 1.5}")).shape == (1,)


def test_sizing_speeds_must_be_distinct():
    err = _sizing_error(SIZING.replace("{start: 1.2, stop: 2.6, num: 141}", "[1.2, 1.5, 1.5]"))
    assert err.path == "speeds[2]" and "remove the duplicate" in str(err)


# --------------------------------------------------------------------------------------------
# Every grid point is a valid rotor


def test_every_combination_of_the_parameter_axes_is_checked(tmp_path):
    with pytest.raises(ValueError, match="eps1\\*eps2: must be < 1"):
        tang_dowell_1986(eps1=0.9, eps2=1.5)
    text = _sweep(grid="{Omega: [1.5, 1.8], eps1: [0.5, 0.9], eps2: [1.0, 1.5]}")
    err = _error(text)
    assert err.path == "grid"
    assert str(err).startswith("grid: eps1*eps2 must be < 1 (the mass matrix is singular otherwise), got "
                               "eps1=0.9 (grid.eps1[1]), eps2=1.5 (grid.eps2[1])")
    assert "every combination of grid.eps1 and grid.eps2" in str(err)
    config = tmp_path / "combo.yaml"
    config.write_text(text)
    code, _, stderr = _cli("validate", str(config))
    assert code == 2 and _one_line(stderr) == f"gr-jax: {config}: {err}"


def test_an_axis_against_model_params_names_the_axis_value():
    err = _error(_sweep(model="{preset: tang_dowell_1986, params: {eps1: 0.8}}", grid="{Omega: [1.5], eps2: [1.0, 1.2, 1.4]}"))
    assert err.path == "grid.eps2[2]"
    assert "eps1*eps2 must be < 1" in str(err) and "eps1=0.8 (model), eps2=1.4 (grid.eps2[2])" in str(err)
    err = _error(_sweep(grid="{Omega: [1.5], eps2: {start: 1.0, stop: 5.0, num: 5}}"))
    assert err.path == "grid.eps2[4]" or err.path == "grid.eps2.stop"


def test_pitch_coupling_over_the_grid():
    err = _error(_sweep(model="{preset: tang_dowell_1986, fuselage: roll_pitch}",
                        grid="{Omega: [1.5], eps1: [0.2, 0.6], eps3: [1.0, 2.0]}"))
    assert err.path == "grid" and "eps1*eps3 must be < 1" in str(err) and "eps1=0.6" in str(err)


def test_the_grid_check_is_fast_for_a_million_points():
    text = _sweep(grid="{Omega: [1.5], eps1: {start: 0.0, stop: 0.5, num: 1000}, eps2: {start: 0.1, stop: 1.9, num: 1000}}")
    start = time.perf_counter()
    spec = parse_spec(text)
    assert spec.n_points == 10**6
    assert time.perf_counter() - start < 5.0
    bad = text.replace("stop: 1.9", "stop: 2.1")
    err = _error(bad)
    # The first offending combination in grid order: eps1 = 0.4765 (index 952) is the smallest
    # eps1 whose product with the largest eps2 = 2.1 reaches 1.
    assert err.path == "grid" and "eps1=0.47647647647647645 (grid.eps1[952]), eps2=2.1 (grid.eps2.stop)" in str(err)


# --------------------------------------------------------------------------------------------
# Per-blade values and the analyses that assume identical blades


PER_BLADE = "{preset: tang_dowell_1986, params: {sigma: [0.2, 0.4, 0.6]}}"


@pytest.mark.parametrize("analyses", ["{hb: {}, ode: {}, branches: {}}", "{hb: {}, ode: {}, threshold: {}}"])
def test_per_blade_values_refused_for_identical_blade_analyses(analyses):
    err = _error(_sweep(model=PER_BLADE, analyses=analyses))
    first = next(a for a in ("branches", "threshold") if a in analyses)
    assert err.path == "model.params.sigma"
    assert f"analyses.{first} assumes identical blades" in str(err) and "[0.2, 0.4, 0.6]" in str(err)


@pytest.mark.parametrize("analyses", ["{hb: {}}", "{linear: {}, hb: {}}"])
def test_per_blade_values_make_hb_not_applicable_and_linear_floquet(analyses):
    spec = parse_spec(_sweep(model=PER_BLADE, analyses=analyses))
    assert spec.dissimilar_blades and spec.linear_method == "floquet"
    assert "sigma per blade" in spec.floquet_reason


def test_per_blade_values_kept_for_time_integration_and_lyapunov():
    spec = parse_spec(_sweep(model=PER_BLADE, analyses="{ode: {}, lyapunov: {}, linear: {}}"))
    np.testing.assert_array_equal(np.asarray(spec.base_params.sigma), [0.2, 0.4, 0.6])
    same = parse_spec(_sweep(model="{preset: tang_dowell_1986, params: {sigma: [0.4, 0.4, 0.4]}}", analyses="{hb: {}}"))
    assert "hb" in same.analyses


def test_sizing_with_per_blade_values_and_harmonic_balance():
    text = SIZING.replace("params: {m_hx: 0.5}", "params: {m_hx: 0.5, sigma: [0.2, 0.4, 0.6]}")
    text = text.replace("design: {sigma: {init: 0.5, lower: 0.01, upper: 5.0}}", "design: {m_hx: {init: 0.5, lower: 0.1, upper: 1.0}}")
    text = text.replace("m_hx: 0.5, ", "")
    err = _sizing_error(text)
    assert err.path == "model.params.sigma" and "assumes identical blades" in str(err)


# --------------------------------------------------------------------------------------------
# Histories and samples


@pytest.mark.parametrize("ode, path, message", [
    ("{history: 1}", "analyses.ode.history", "a history needs at least 2 samples (t = 0 and t_end), got 1"),
    ("{history: 0}", "analyses.ode.history", "must be a positive integer"),
    ("{history: 1e7}", "analyses.ode.history", "must be at most 1000000 samples of a history"),
    ("{samples: 8}", "analyses.ode.samples", "must be an integer >= 16, got 8"),
    ("{samples: 1e9}", "analyses.ode.samples", "must be at most 1000000"),
])
def test_histories_and_samples_that_cannot_work(ode, path, message):
    err = _error(_sweep(analyses=f"{{ode: {ode}}}"))
    assert err.path == path and message in str(err), str(err)


def test_a_history_of_two_samples_is_allowed():
    spec = parse_spec(_sweep(analyses="{ode: {history: 2}}"))
    assert spec.analyses["ode"]["history"] == 2


# --------------------------------------------------------------------------------------------
# Plots that need an analysis the sweep lacks


PLOT_CASES = [
    ("amplitude", "{linear: {}}", "analyses.hb or analyses.ode"),
    ("growth_rate", "{hb: {}}", "analyses.linear"),
    ("hb_vs_ode", "{ode: {}}", "analyses.hb"),
    ("hb_vs_ode", "{hb: {}}", "analyses.ode"),
    ("time_history", "{ode: {}}", "analyses.ode.history"),
    ("phase_plane", "{linear: {}}", "analyses.ode.history"),
    ("spectrum", "{ode: {}}", "analyses.ode.history"),
    ("lyapunov", "{ode: {}}", "analyses.lyapunov"),
    ("bifurcation", "{hb: {}}", "analyses.branches"),
    ("map", "{linear: {}}", "a 2-D grid"),
    ("coleman", "{hb: {}}", "analyses.linear"),
    ("required", "{linear: {}}", "analyses.required"),
    ("probability", "{linear: {}}", "a samples section"),
    ("quantiles", "{linear: {}}", "analyses.hb or analyses.ode"),
]


def test_plot_cases_cover_every_kind():
    assert {kind for kind, _, _ in PLOT_CASES} == set(PLOT_KINDS)


@pytest.mark.parametrize("kind, analyses, needs", PLOT_CASES, ids=[f"{k}-{a}" for k, a, _ in PLOT_CASES])
def test_plot_needs_are_checked_at_validation(kind, analyses, needs):
    err = _error(_sweep(analyses=analyses, plots=f"[growth_rate, {kind}]" if "linear" in analyses else f"[{kind}]"))
    index = 1 if "linear" in analyses else 0
    assert err.path == f"plots[{index}]", str(err)
    assert f"a {kind} plot needs {needs}" in str(err)
    mapping = _error(_sweep(analyses=analyses, plots=f"[{{kind: {kind}}}]"))
    assert mapping.path == "plots[0]" and needs in str(mapping)


def test_plots_with_their_analyses_pass():
    spec = parse_spec(_sweep(grid="{Omega: [1.5, 1.8], sigma: [0.2, 0.4]}",
                             analyses="{linear: {}, hb: {}, ode: {history: 64}}",
                             plots="[amplitude, growth_rate, hb_vs_ode, map, time_history, phase_plane, spectrum]"))
    assert len(spec.plots) == 7
    spec = parse_spec(_sweep(grid="{Omega: [1.5, 1.8], sigma: [0.2, 0.4], m_hx: [0.5, 1.0]}",
                             plots="[{kind: map, select: {m_hx: 0.5}}]"))
    assert spec.plots[0][0] == "map"
    err = _error(_sweep(grid="{Omega: [1.5, 1.8], sigma: [0.2, 0.4], m_hx: [0.5, 1.0]}", plots="[map]"))
    assert err.path == "plots[0]" and "draws 3 axes" in str(err) and "select" in str(err)


# --------------------------------------------------------------------------------------------
# A constant step within the scheme's stability bound


STABLE_ROTOR = "{preset: tang_dowell_1986, params: {sigma: 1.0}}"


def _rk4_sweep(dt, t_end=20.0, window=5.0, method="rk4", output="out.h5"):
    return _sweep(model=STABLE_ROTOR, grid="{Omega: [1.0]}",
                  analyses=f"{{linear: {{}}, ode: {{t_end: {t_end}, window: {window}, method: {method}, dt: {dt}, "
                           f"theta_x0: 0.01}}}}", output=output)


def test_rk4_step_beyond_its_stability_bound_is_refused(tmp_path):
    err = _error(_rk4_sweep(0.5))
    assert err.path == "analyses.ode.dt"
    message = str(err)
    assert "rk4 with a constant step of 0.5 s is unstable" in message
    assert "at Omega=1" in message and "0.9 x 2.83" in message and "use dt <= " in message
    config = tmp_path / "rk4.yaml"
    config.write_text(_rk4_sweep(0.5))
    code, _, stderr = _cli("run", str(config), "--out", str(tmp_path / "out.h5"))
    assert code == 2 and _one_line(stderr) == f"gr-jax: {config}: {err}"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rk4.yaml"]


def test_the_suggested_step_is_accepted_and_a_slightly_larger_one_refused():
    message = str(_error(_rk4_sweep(0.5)))
    suggested = float(message.rsplit("use dt <= ", 1)[1].split()[0])
    parse_spec(_rk4_sweep(suggested))
    assert _error(_rk4_sweep(1.2 * suggested)).path == "analyses.ode.dt"


def test_rk4_at_a_small_step_runs_and_finds_the_rotor_stable(tmp_path):
    config = tmp_path / "rk4.yaml"
    out = tmp_path / "rk4.h5"
    config.write_text(_rk4_sweep(0.01, output=str(out)))
    code, stdout, stderr = _cli("run", str(config), "--no-plots", "--quiet")
    assert code == 0, stderr
    with h5py.File(out, "r") as f:
        assert f["linear/stable"][()].tolist() == [1]
        status = f["ode/status"][()].tolist()
    assert status[0] in (0, 2), status  # settled or decaying, never growing or unbounded
    assert stdout.strip().splitlines()[-1].split()[-1] == "stable", stdout  # the regime column of the table


@pytest.mark.parametrize("dt, t_end, window, path, message", [
    (30.0, 20.0, 5.0, "analyses.ode.dt", "a constant step longer than t_end (20.0 s)"),
    (8.0, 20.0, 5.0, "analyses.ode.dt", "a constant step longer than the final window (5.0 s)"),
])
def test_steps_longer_than_the_run_or_the_window(dt, t_end, window, path, message):
    err = _error(_rk4_sweep(dt, t_end, window))
    assert err.path == path and message in str(err), str(err)


def test_constant_step_tsit5_is_checked_too():
    err = _error(_rk4_sweep(0.2, method="tsit5"))
    assert err.path == "analyses.ode.dt" and "tsit5 with a constant step" in str(err)
    assert f"{stability_bound('tsit5'):.3g}" in str(err)
    parse_spec(_rk4_sweep(0.01, method="tsit5"))


@pytest.mark.parametrize("method", ["rk4", "tsit5", "dopri5", "dopri8"])
def test_stability_bound_is_where_the_scheme_starts_to_grow(method):
    """Integrate y' = i w y with a constant step: within the bound the amplitude stays (growth
    below 0.1 % per radian), well beyond it the scheme amplifies the oscillation."""
    import diffrax
    import jax.numpy as jnp

    from rk4_reference import RK4

    from gr_jax.analyses.time_integration import _solver

    bound = stability_bound(method)
    assert {"rk4": 2.83, "tsit5": 1.34, "dopri5": 1.38, "dopri8": 3.92}[method] == pytest.approx(bound, abs=0.01)

    def amplitude_after(y_step: float, radians: float = 200.0) -> float:
        # y' = i y as a real pair (x, v): x' = -v, v' = x, a rotation of unit angular rate.
        steps = int(radians / y_step)
        solver = RK4() if method == "rk4" else _solver(method)
        sol = diffrax.diffeqsolve(diffrax.ODETerm(lambda t, y, args: jnp.stack([-y[1], y[0]])), solver,
                                  t0=0.0, t1=steps * y_step, dt0=y_step, y0=jnp.array([1.0, 0.0]),
                                  stepsize_controller=diffrax.ConstantStepSize(), max_steps=steps + 2)
        return float(jnp.linalg.norm(sol.ys[-1])) ** (1.0 / (steps * y_step))  # growth per radian

    assert amplitude_after(0.95 * bound) < 1.001
    assert amplitude_after(1.3 * bound) > 1.002


def test_fastest_mode_bounds_the_rotating_frame_frequencies():
    from gr_jax.analyses.linear import multiblade_eigenvalues

    spec = parse_spec(_sweep(grid="{Omega: [1.0, 2.0, 3.0], P_x: [0.8, 1.2]}"))
    rate, point = fastest_linear_mode(spec.base_params, spec.axes[0].values, {a.name: a.values for a in spec.axes[1:]})
    assert point == {"Omega": 3.0, "P_x": 1.2}
    s = np.abs(np.asarray(multiblade_eigenvalues(spec.base_params.replace(P_x=1.2), 3.0))).max()
    assert rate == pytest.approx(2 * math.pi * (s + 3.0), rel=1e-9)


# --------------------------------------------------------------------------------------------
# run.max_file_size


@pytest.mark.parametrize("written, size", [
    ("1000000000", 10**9), ("2e10", 2 * 10**10), ('"500 MB"', 500 * 10**6), ('"20GB"', 20 * 10**9),
    ('"2 GiB"', 2 * 2**30), ('"1.5 TB"', 15 * 10**11), ('"750 kB"', 750_000), ('"64 KiB"', 65536), ('"4096"', 4096),
])
def test_max_file_size(written, size):
    assert parse_spec(_sweep(run=f"{{max_file_size: {written}}}")).max_file_size == size


def test_max_file_size_default_and_not_in_the_hash():
    spec = parse_spec(SWEEP)
    assert spec.max_file_size == DEFAULT_MAX_FILE_SIZE == 20 * 10**9
    other = parse_spec(_sweep(run="{max_file_size: 5 GB}"))
    assert other.max_file_size == 5 * 10**9 and other.content_hash() == spec.content_hash()


@pytest.mark.parametrize("written, message", [
    ('"5 parsecs"', "unknown unit 'parsecs'"), ('"MB"', "must be a size in bytes"), ("-1", "must be > 0"),
    ("0.5", "at least 1 byte"), ("[1]", "must be a size in bytes"), (".inf", "must be a finite number"),
])
def test_bad_max_file_size(written, message):
    err = _error(_sweep(run=f"{{max_file_size: {written}}}"))
    assert err.path == "run.max_file_size" and message in str(err), str(err)




# --------------------------------------------------------------------------------------------
# Friction options: stick_band, sign_smoothing, and constant steps that cannot hold a stick

DRY = "{preset: tang_dowell_1986, blade_damper: dry_friction, params: {m_db: 0.02}}"
HYDRAULIC = "{preset: tang_dowell_1986, blade_damper: hydraulic}"
GEAR_DRY = "{preset: tang_dowell_1986, blade_damper: viscous, params: {m_dx: 0.02}}"


@pytest.mark.parametrize("model, grid, analyses, path, words", [
    (HYDRAULIC, "{Omega: [1.78]}", "{ode: {stick_band: 1.0e-5}}", "analyses.ode.stick_band",
     ["applies to friction dampers", "blade_damper='hydraulic' has no friction element",
      "m_dx is 0 in model.params and on the grid"]),
    ("{blade_damper: viscous, fuselage: roll_pitch}", "{Omega: [1.78]}", "{ode: {stick_band: 1.0e-5}}",
     "analyses.ode.stick_band", ["blade_damper='viscous' has no friction element", "m_dx and m_dz are 0"]),
    (HYDRAULIC, "{Omega: [1.78]}", "{threshold: {stick_band: 1.0e-5}}", "analyses.threshold.stick_band",
     ["applies to friction dampers", "blade_damper='hydraulic' has no friction element"]),
    (DRY, "{Omega: [1.78]}", "{ode: {stick_band: 1.0e-5, sign_smoothing: 0.01}}", "analyses.ode.stick_band",
     ["does not apply with sign_smoothing=0.01", "give one of the two"]),
    (DRY, "{Omega: [1.78]}", "{threshold: {stick_band: 1.0e-5, sign_smoothing: 0.01}}",
     "analyses.threshold.stick_band", ["does not apply with sign_smoothing=0.01", "give one of the two"]),
    (DRY, "{Omega: [1.78]}", "{ode: {method: tsit5, dt: 0.005}}", "analyses.ode.method",
     ["a constant step with 'tsit5' cannot hold a sticking friction damper", "use method 'rk4'",
      "adaptive stepping", "sign_smoothing"]),
    (GEAR_DRY, "{Omega: [1.78]}", "{ode: {method: dopri8, dt: 0.005}}", "analyses.ode.method",
     ["'dopri8' cannot hold a sticking friction damper"]),
    ("{blade_damper: viscous}", "{Omega: [1.78], m_dx: [0.0, 0.02]}", "{ode: {method: dopri5, dt: 0.005}}",
     "analyses.ode.method", ["'dopri5' cannot hold"]),
    (DRY, "{Omega: [1.78]}", "{ode: {stick_band: -1.0e-6}}", "analyses.ode.stick_band", ["must be > 0"]),
], ids=["no-friction", "no-friction-pitch", "threshold-no-friction", "with-smoothing", "threshold-with-smoothing",
        "tsit5-step", "dopri8-step-gear", "dopri5-step-gear-axis", "negative"])
def test_friction_options_that_do_not_apply_are_refused_at_validation(tmp_path, model, grid, analyses, path, words):
    text = _sweep(model=model, grid=grid, analyses=analyses)
    err = _error(text)
    assert err.path == path, str(err)
    for word in words:
        assert word in str(err), str(err)
    config = tmp_path / "config.yaml"
    config.write_text(text)
    code, _, stderr = _cli("validate", str(config))
    assert code == 2 and _one_line(stderr) == f"gr-jax: {config}: {err}"


@pytest.mark.parametrize("model, grid, analyses", [
    (DRY, "{Omega: [1.78]}", "{ode: {stick_band: 1.0e-5}, threshold: {stick_band: 1.0e-5}}"),
    (GEAR_DRY, "{Omega: [1.78]}", "{ode: {stick_band: 1.0e-5}}"),
    ("{blade_damper: viscous}", "{Omega: [1.78], m_dx: [0.0, 0.02]}", "{ode: {stick_band: 1.0e-5}}"),
    ("{blade_damper: viscous, fuselage: roll_pitch}", "{Omega: [1.78], m_dz: [0.0, 0.02]}",
     "{ode: {stick_band: 1.0e-5}}"),
    (DRY, "{Omega: [1.78]}", "{ode: {method: rk4, dt: 0.005}}"),
    (DRY, "{Omega: [1.78]}", "{ode: {method: tsit5, dt: 0.005, sign_smoothing: 0.01}}"),
    (HYDRAULIC, "{Omega: [1.78]}", "{ode: {method: tsit5, dt: 0.005}}"),
    (DRY, "{Omega: [1.78]}", "{threshold: {sign_smoothing: 0.01}, ode: {sign_smoothing: 0.01}}"),
], ids=["dry", "gear", "gear-axis", "gear-pitch-axis", "rk4-step", "smoothed-step", "frictionless-step",
        "smoothed"])
def test_friction_options_that_apply_pass(model, grid, analyses):
    spec = parse_spec(_sweep(model=model, grid=grid, analyses=analyses))
    for name, settings in yaml.safe_load(analyses).items():
        assert spec.analyses[name] == settings


@pytest.mark.parametrize("model, grid", [
    (DRY, "{Omega: [1.78]}"),
    ("{blade_damper: viscous}", "{Omega: [1.78], m_dx: [0.0, 0.02]}"),
], ids=["blade", "gear-axis"])
def test_lyapunov_of_a_friction_rotor_needs_sign_smoothing(model, grid):
    err = _error(_sweep(model=model, grid=grid, analyses="{lyapunov: {}}"))
    assert err.path == "analyses.lyapunov.sign_smoothing" and "needs a smoothed sign" in str(err), str(err)
    spec = parse_spec(_sweep(model=model, grid=grid, analyses="{lyapunov: {sign_smoothing: 0.01}}"))
    assert spec.analyses["lyapunov"] == {"sign_smoothing": 0.01}
    parse_spec(_sweep(model=HYDRAULIC, grid="{Omega: [1.78]}", analyses="{lyapunov: {}}"))


# --------------------------------------------------------------------------------------------
# Limits on the limit cycle, reductions and boundaries: the keys a stability chart adds


def test_limits_as_people_write_them():
    spec = parse_spec(_sweep(analyses="{hb: {}}") + "limits: {lag_deg: 2e1, roll: .5}\n")
    assert spec.limits == {"lag_deg": 20.0, "roll": 0.5}
    assert "limits" in spec.text


@pytest.mark.parametrize("limits, analyses, path, words", [
    ("{lag_degs: 20}", "{hb: {}}", "limits.lag_degs", "did you mean 'lag_deg'"),
    ("{roll: -1.0}", "{hb: {}}", "limits.roll", "> 0"),
    ("{roll: 0}", "{hb: {}}", "limits.roll", "> 0"),
    ("{}", "{hb: {}}", "limits", "is empty"),
    ("{lag_deg: 20}", "{linear: {}}", "limits", "add analyses.hb"),
    ("{pitch: 0.1}", "{hb: {}}", "limits.pitch", "roll_pitch"),
    ("20", "{hb: {}}", "limits", "mapping"),
])
def test_bad_limits_name_the_key(limits, analyses, path, words):
    err = _error(_sweep(analyses=analyses) + f"limits: {limits}\n")
    assert err.path == path and words in str(err), str(err)


def test_charts_keys_change_the_content_hash():
    """A resumed file must not mix a map with its worst case, or two sets of limits."""
    plain = parse_spec(_sweep(analyses="{linear: {}, hb: {}}"))
    reduced = parse_spec(_sweep(analyses="{linear: {}, hb: {}}") + "reduce: Omega\n")
    limited = parse_spec(_sweep(analyses="{linear: {}, hb: {}}") + "limits: {roll: 1.0}\n")
    other = parse_spec(_sweep(analyses="{linear: {}, hb: {}}") + "limits: {roll: 0.5}\n")
    hashes = {s.content_hash() for s in (plain, reduced, limited, other)}
    assert len(hashes) == 4
    assert reduced.axis_names == () and reduced.reduced.name == "Omega"
