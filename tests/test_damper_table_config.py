"""Damper tables in sweep files (``model.damper_table``, ``model.gear_table``): inline points and
CSV files read to the same rotor, every bad table refused naming the key and the row, the SI
tables of ``model.physical`` converted as the analytic physical damper keys are, the tables
recorded in the HDF5 file, and the resume identity following the table's numbers."""

from __future__ import annotations

import copy

import h5py
import jax
import numpy as np
import pytest
import yaml

from gr_jax.config_checks import ConfigError
from gr_jax.models.damper_tables import TWO_PI, ElastomerTable, ForceVelocityTable
from gr_jax.models.dampers import blade_describing_function, gear_describing_function
from gr_jax.parameters import linearized
from gr_jax.physical import PhysicalError, from_physical
from gr_jax.storage import describe
from gr_jax.storage.hdf5 import ConfigMismatch
from gr_jax.sweep import runner
from gr_jax.sweep.spec import load_spec, model_mapping, parse_spec, sweep_spec

#: A relief-valve-like blade damper in the model's units: (lag rate [Hz], moment [Hz^2]).
RELIEF = [[0.0, 0.0], [0.05, 0.004], [0.2, 0.009], [0.5, 0.012]]
GEAR = [[0.0, 0.0], [0.1, 0.01], [0.3, 0.02]]
CSV = "velocity [Hz],moment [Hz^2]\n# a relief-valve damper: steep to the knee, flat beyond\n" + "".join(
    f"{v},{m}\n" for v, m in RELIEF)

BASE = {
    "model": {"preset": "tang_dowell_1986", "blade_damper": "tabulated", "damper_table": {"points": RELIEF},
              "gear_table": {"points": GEAR}},
    "grid": {"Omega": [1.0, 2.0]},
    "analyses": {"linear": {}},
    "output": "tables.h5",
}
ELASTOMER = {"frequency": 4.2, "columns": ["amplitude", "storage", "loss"],
             "points": [[0.01, 1.2, 0.5], [0.05, 1.0, 0.45], [0.2, 0.8, 0.4]]}


def config(**model) -> dict:
    raw = copy.deepcopy(BASE)
    raw["model"].update(model)
    return raw


def spec_of(raw, folder=None):
    if folder is None:
        return parse_spec(yaml.safe_dump(raw))
    path = folder / "sweep.yaml"
    path.write_text(yaml.safe_dump(raw))
    return load_spec(str(path))


def error_of(raw, folder=None) -> str:
    with pytest.raises(ConfigError) as info:
        spec_of(raw, folder)
    return str(info.value)


# --------------------------------------------------------------------------------------------
# Reading


def test_points_and_csv_file_give_the_table_of_the_model_units(tmp_path):
    (tmp_path / "relief.csv").write_text(CSV)
    inline = spec_of(config()).base_params
    from_file = spec_of(config(damper_table={"file": "relief.csv"}), tmp_path).base_params
    # Independent: the model's units (rates in Hz, moments in Hz^2) are the seconds table's / 2 pi, / (2 pi)^2.
    v, m = np.asarray(RELIEF).T
    expected = ForceVelocityTable.from_points(v * TWO_PI, m * TWO_PI**2)
    for table in (inline.damper_table, from_file.damper_table):
        assert table.velocity == expected.velocity and table.moment == expected.moment
    assert from_file.damper_table.source == "relief.csv"
    assert inline.gear_table.moment == ForceVelocityTable.from_points(
        np.asarray(GEAR)[:, 0] * TWO_PI, np.asarray(GEAR)[:, 1] * TWO_PI**2).moment
    assert (float(inline.s_gx), float(inline.s_b[0])) == (1.0, 1.0)  # the tables as measured
    # The same numbers from a file or inline: the same sweep (resume identity).
    assert spec_of(config()).content_hash() == spec_of(config(damper_table={"file": "relief.csv"}),
                                                        tmp_path).content_hash()


def test_elastomer_loss_factor_columns_read_as_loss(tmp_path):
    rows = ELASTOMER["points"]
    factor = dict(ELASTOMER, columns=["amplitude", "storage", "loss_factor"],
                  points=[[a, s, l / s] for a, s, l in rows])
    a = spec_of(config(blade_damper="elastomeric", damper_table=ELASTOMER)).base_params.damper_table
    b = spec_of(config(blade_damper="elastomeric", damper_table=factor)).base_params.damper_table
    assert isinstance(a, ElastomerTable) and a.frequency == 4.2 * TWO_PI
    np.testing.assert_allclose(a.storage, np.asarray(rows)[:, 1] * TWO_PI**2, rtol=1e-15)
    np.testing.assert_allclose(b.loss, a.loss, rtol=1e-15)  # l / s * s: one rounding each way


def test_scale_factors_are_axes_and_samples():
    raw = config()
    raw["grid"].update({"s_b[0]": [0.5, 1.0], "s_gx": [0.5, 2.0]})
    spec = spec_of(raw)
    assert spec.axis_names == ("Omega", "s_b[0]", "s_gx")
    raw = config()
    raw["samples"] = {"n": 4, "seed": 1, "distributions": {"s_b": {"uniform": [0.5, 1.5]}}}
    assert spec_of(raw).drawn_samples()["s_b"].shape == (4,)
    raw = config(gear_table=None)
    del raw["model"]["gear_table"]
    raw["grid"]["s_gx"] = [0.5, 1.0]
    assert "no gear table" in error_of(raw)


# --------------------------------------------------------------------------------------------
# Errors: the key and the row, before any work


def _with_row(rows, i, row):
    rows = [list(r) for r in rows]
    rows[i] = row
    return rows


BAD_POINTS = [
    (_with_row(RELIEF, 2, [0.2, 0.001]), "points[2]", "moment must not decrease"),
    (_with_row(RELIEF, 0, [0.0, 0.1]), "points[0]", "moment at zero velocity must be 0"),
    (_with_row(RELIEF, 3, [0.1, 0.012]), "points[3]", "velocity must increase"),
    (_with_row(RELIEF, 1, [0.05, "x"]), "points[1]", "'x' is not a number"),
    (_with_row(RELIEF, 1, [0.05, float("nan")]), "points[1]", "finite numbers"),
    (_with_row(RELIEF, 1, [0.05]), "points[1]", "a row needs 2 numbers"),
    (_with_row(RELIEF, 2, [-0.2, 0.009]), "points[2]", "velocity must be >= 0"),
    ([[0.0, 0.0]], "points", "at least two rows"),
]


@pytest.mark.parametrize("rows, where, what", BAD_POINTS)
def test_bad_points_name_the_row(rows, where, what):
    message = error_of(config(damper_table={"points": rows}))
    assert message.startswith(f"model.damper_table.{where}: ") and what in message, message


BAD_LINES = [
    ("0.2,0.001", "line 5", "moment must not decrease"),   # header, comment, 0, 0.05 -> this is line 5
    ("0.2,", "line 5", "blank cell"),
    ("0.2,nan", "line 5", "finite numbers"),
    ("0.2,0.009,1", "line 5", "a row needs 2 cells"),
]


@pytest.mark.parametrize("line, where, what", BAD_LINES)
def test_bad_file_lines_name_the_line(tmp_path, line, where, what):
    lines = CSV.splitlines()
    lines[4] = line
    (tmp_path / "relief.csv").write_text("\n".join(lines) + "\n")
    message = error_of(config(damper_table={"file": "relief.csv"}), tmp_path)
    assert message.startswith(f"model.damper_table.file (relief.csv) {where}: ") and what in message, message


@pytest.mark.parametrize("header, what", [
    ("velocity,force", "unknown column 'force'"),
    ("velocity [rad/s],moment [Hz^2]", "is in Hz here"),
    ("velocity", "needs the columns velocity, moment"),
])
def test_bad_headers_name_line_1(tmp_path, header, what):
    (tmp_path / "relief.csv").write_text(header + "\n0,0\n0.1,0.2\n")
    message = error_of(config(damper_table={"file": "relief.csv"}), tmp_path)
    assert message.startswith("model.damper_table.file (relief.csv) line 1: ") and what in message, message


def test_missing_file_names_the_key_and_the_path_as_written(tmp_path):
    message = error_of(config(damper_table={"file": "data/nope.csv"}), tmp_path)
    assert message == "model.damper_table.file: no such file: data/nope.csv (relative to the YAML file's folder)"


@pytest.mark.parametrize("model, where, what", [
    (dict(blade_damper="hydraulic"), "model.damper_table", "takes no table"),
    (dict(damper_table=None), "model.damper_table", "missing"),
    (dict(damper_table={"points": RELIEF, "colums": ["velocity", "moment"]}), "model.damper_table.colums",
     "did you mean 'columns'"),
    (dict(damper_table={"points": RELIEF, "file": "relief.csv"}), "model.damper_table", "not both"),
    (dict(damper_table={"points": RELIEF, "frequency": 3.0}), "model.damper_table.frequency", "only an elastomeric"),
    (dict(blade_damper="elastomeric", damper_table={k: v for k, v in ELASTOMER.items() if k != "frequency"}),
     "model.damper_table.frequency", "missing"),
    (dict(blade_damper="elastomeric", damper_table=dict(ELASTOMER, points=[[0.01, 1.2, 0.5], [0.05, -1.0, 0.45]])),
     "model.damper_table.points[1]", "storage must be > 0"),
    (dict(params={"m_hx": 0.3}), "model.params.m_hx", "no hydraulic m_hx beside it"),
    (dict(params={"sigma": 0.3}), "model.params.sigma", "does not use sigma"),
])
def test_table_and_law_errors(model, where, what):
    raw = config(**model)
    if raw["model"].get("damper_table") is None:
        raw["model"].pop("damper_table", None)
    message = error_of(raw)
    assert message.startswith(f"{where}: ") and what in message, message


# --------------------------------------------------------------------------------------------
# Physical units: the same rotor as the analytic physical damper keys

#: A rotor in SI, the fuselage as a rotation with pitch (J_x != J_z: the pitch scale s_gz shows).
PHYSICAL = dict(N=3, blade_mass_moment=50.0, blade_inertia=400.0, blade_mass=20.0, hinge_offset=0.5,
                hub_height=1.5, roll_inertia=9000.0, roll_stiffness=4.0e6, pitch_inertia=15000.0,
                pitch_stiffness=9.0e6)
C_H, C_HX = 300.0, 1.0e4   # N m s^2/rad^2: the blade's and the gear's quadratic dampers
#: 401 nodes of M = C v^2 on [0, 4] rad/s. The table's describing function differs from the
#: quadratic law's only by PCHIP's interpolation error (its harmonic-mean slopes are not exact
#: for v^2 data), which falls fast with the spacing: measured 5e-10 relative at these amplitudes
#: (3e-6 with 81 nodes). A wrong conversion is a factor kappa, I_b, J_x or 2 pi, an O(1) relative
#: error; rtol 1e-6 separates the two by orders of magnitude either way.
V_NODES = np.linspace(0.0, 4.0, 401).tolist()
RTOL_INTERPOLATION = 1e-6


def _physical_yaml(extra: dict, **model) -> dict:
    raw = copy.deepcopy(BASE)
    raw["model"] = {"physical": dict(PHYSICAL, **extra), **model}
    return raw


def test_physical_tables_match_the_analytic_physical_dampers(tmp_path):
    analytic = from_physical(dict(PHYSICAL, lag_damper_hydraulic=C_H, roll_hydraulic=C_HX, pitch_hydraulic=C_HX))
    for name, c in (("blade.csv", C_H), ("gear.csv", C_HX)):
        (tmp_path / name).write_text("velocity [rad/s],moment [N m]\n" + "".join(f"{v!r},{c * v * v!r}\n" for v in V_NODES))
    raw = _physical_yaml({}, blade_damper="tabulated", damper_table={"file": "blade.csv"},
                         gear_table={"file": "gear.csv"})
    tabled = spec_of(raw, tmp_path).base_params
    kappa = float(analytic.kappa[0])
    # Model rate amplitudes [Hz] of physical lag rates 0.5 .. 3.5 rad/s (kappa v / 2 pi), roll rates alike.
    V_lag = np.linspace(0.5, 3.5, 7) * kappa / TWO_PI
    V_roll = np.linspace(0.5, 3.5, 7) / TWO_PI
    zero = 0.0 * V_lag
    expected = blade_describing_function("hydraulic", V_lag, analytic.sigma[0], 0.0, 0.0, 0.0)
    got = jax.jit(jax.vmap(lambda V: blade_describing_function("tabulated", V, 0.0, 0.0, 0.0, 0.0, s_b=tabled.s_b[0],
                                                               table=tabled.damper_table)))(V_lag)
    np.testing.assert_allclose(got, expected, rtol=RTOL_INTERPOLATION)
    for m_h, scale in ((analytic.m_hx, tabled.s_gx), (analytic.m_hz, tabled.s_gz)):
        table_df = jax.jit(jax.vmap(lambda V: gear_describing_function(V, 0.0, 0.0, table=tabled.gear_table,
                                                                            scale=scale)))
        np.testing.assert_allclose(table_df(V_roll), gear_describing_function(V_roll, m_h, zero),
                                   rtol=RTOL_INTERPOLATION)
    np.testing.assert_allclose(float(tabled.s_gz), (9000.0 + 3 * 20.0 * 1.5**2) / (15000.0 + 3 * 20.0 * 1.5**2),
                               rtol=1e-14)  # J_x / J_z
    for name in ("nu0", "eps1", "eps2", "eps3", "kappa", "P_x", "P_z"):
        np.testing.assert_allclose(getattr(tabled, name), getattr(analytic, name), rtol=1e-15)


def test_physical_linear_tables_are_the_linear_dampers_exactly():
    """A linear table (PCHIP reproduces linear data exactly) is the lag_damper / roll_damping
    key; an elastomer of constant K', K'' the lag_spring with the lag_damper C = K'' / omega_m."""
    C, C_x, K, f = 800.0, 3.0e4, 2.0e4, 4.0
    analytic = from_physical(dict(PHYSICAL, lag_damper=C, roll_damping=C_x, pitch_damping=C_x, lag_spring=K))
    raw = _physical_yaml({"lag_spring": K}, blade_damper="tabulated", damper_table={"points": [[0, 0], [2.0, 2.0 * C]]},
                         gear_table={"points": [[0, 0], [1.0, C_x]]})
    lin = linearized(spec_of(raw).base_params)
    raw = _physical_yaml({}, blade_damper="elastomeric", damper_table={
        "frequency": f, "points": [[0.01, K, C * TWO_PI * f], [0.1, K, C * TWO_PI * f]]},
        gear_table={"points": [[0, 0], [1.0, C_x]]})
    elastomer = linearized(spec_of(raw).base_params)
    for p in (lin, elastomer):
        for name in ("n_b", "omega_lag", "n_x", "n_z"):
            np.testing.assert_allclose(getattr(p, name), getattr(analytic, name), rtol=1e-13, err_msg=name)


def test_physical_table_errors():
    raw = _physical_yaml({"roll_hydraulic": 1.0e4}, blade_damper="tabulated", damper_table={"points": RELIEF},
                         gear_table={"points": GEAR})
    assert error_of(raw).startswith("model.physical.roll_hydraulic: the gear table is the landing gear's damper law")
    raw = _physical_yaml({"blade_inertia": [400.0, 400.0, 410.0]}, blade_damper="tabulated",
                         damper_table={"points": RELIEF})
    assert error_of(raw).startswith("model.physical.blade_inertia: differs per blade")
    raw = _physical_yaml({}, blade_damper="tabulated", damper_table={"columns": ["velocity [Hz]", "moment"],
                                                                     "points": RELIEF})
    assert "velocity' is in rad/s here" in error_of(raw)
    with pytest.raises(PhysicalError, match="roll_hydraulic"):
        from_physical(dict(PHYSICAL, roll_hydraulic=1.0), gear_table=ForceVelocityTable.from_points([0, 1], [0, 1]))


# --------------------------------------------------------------------------------------------
# The rotor's mapping, the records, the resume identity


def test_model_mapping_writes_the_tables_back():
    for model in (config()["model"], config(blade_damper="elastomeric", damper_table=ELASTOMER)["model"]):
        raw = config(**model)
        params = spec_of(raw).base_params.replace(s_b=0.7)
        back = sweep_spec(params, {"Omega": [1.0]}, {"linear": {}}).base_params
        for key in ("damper_table", "gear_table"):
            a, b = getattr(params, key), getattr(back, key)
            for field in ("velocity", "moment", "amplitude", "storage", "loss"):
                if hasattr(a, field):  # to 2 roundings (/ 2 pi and x 2 pi)
                    np.testing.assert_allclose(getattr(b, field), getattr(a, field), rtol=1e-15, atol=0)
        np.testing.assert_array_equal(back.s_b, params.s_b)
        assert model_mapping(back)["damper_table"]["points"][0] == model_mapping(params)["damper_table"]["points"][0]


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    folder = tmp_path_factory.mktemp("tables")
    (folder / "relief.csv").write_text(CSV)
    raw = config(damper_table={"file": "relief.csv"})
    raw["grid"]["s_b"] = [0.5, 1.0]
    path = str(folder / "tables.h5")
    spec = spec_of(raw, folder)
    runner.run_sweep(spec, output=path, progress=None)
    return folder, raw, path


def test_hdf5_records_the_tables_as_given_and_as_used(recorded):
    folder, _, path = recorded
    with h5py.File(path, "r") as f:
        group = f["model/damper_table"]
        assert group.attrs["source"] == "relief.csv" and group.attrs["law"] == "tabulated"
        np.testing.assert_array_equal(group["given_velocity"][()], np.asarray(RELIEF)[:, 0])
        assert group["given_moment"].attrs["units"] == "Hz^2" and group["moment"].attrs["units"] == "rad/s^2"
        np.testing.assert_allclose(group["moment"][()], np.asarray(RELIEF)[:, 1] * TWO_PI**2, rtol=1e-15)
        assert f["model/gear_table"].attrs["source"] == "points"
        assert f.attrs["blade_damper"] == "tabulated"
    text = describe(path)
    assert "damper_table: tabulated, 4 rows from file relief.csv" in text
    assert "velocity     0 .. 0.5 Hz" in text


def test_resume_refuses_an_edited_table(recorded):
    folder, raw, path = recorded
    before = spec_of(raw, folder).content_hash()
    (folder / "relief.csv").write_text(CSV.replace("0.5,0.012", "0.5,0.013"))
    edited = spec_of(raw, folder)
    assert edited.content_hash() != before
    with pytest.raises(ConfigMismatch):
        runner.run_sweep(edited, output=path, progress=None)
