"""Damper tables in a config file: ``model.damper_table`` and ``model.gear_table`` read, checked
and converted to the tables of ``models.damper_tables`` (docs/model.md section 14).

A table is given inline or in a CSV file::

    damper_table:
      points: [[0.0, 0.0], [0.05, 0.004], [0.2, 0.009]]   # rows (velocity, moment)
      columns: [velocity, moment]                          # optional: the default order
    damper_table:
      file: relief_valve_damper.csv     # relative to the YAML file; a header row names the columns

A force-velocity table (blade_damper ``tabulated``, and every gear table) has the columns
``velocity`` and ``moment``; an elastomeric one (``elastomeric``) ``amplitude``, ``storage`` and
``loss`` or ``loss_factor`` (K'' = loss_factor K'), and the key ``frequency`` (the test
frequency [Hz]). The units are fixed (``table_units``): the model's (rates in Hz, moments and
stiffnesses in Hz^2, amplitudes in rad of the scaled lag, as ``model.params``) or, with
``model.physical``, SI. A CSV header may add a unit to a column, ``moment [N m]``: it must then be
that unit (a check, never a conversion).

Every error is a ``ConfigError`` naming the key and the row before any work is done:
``model.damper_table.points[3]: ...`` (0-based list index) or
``model.damper_table.file (relief.csv) line 5: ...`` (1-based file line, the header counted).
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..config_checks import ConfigError, check_keys, is_number, mapping, number, show, suggest
from ..models.damper_tables import TWO_PI, ElastomerTable, ForceVelocityTable, TableError


#: The keys of a table mapping.
TABLE_KEYS = ("file", "points", "columns", "frequency")
FORCE_VELOCITY_COLUMNS = ("velocity", "moment")
ELASTOMER_COLUMNS = ("amplitude", "storage", "loss")
#: The other name of the elastomer's third column: K'' = loss_factor K'.
LOSS_FACTOR = "loss_factor"


def table_units(kind: str, physical: str) -> dict[str, str]:
    """The unit of each column (and of ``frequency``) of a table. kind: "blade" (force-velocity),
    "elastomer" or "gear"; physical: "" for the model's units, "rotation" or "translation" (the
    form of ``model.physical``'s fuselage) for SI."""
    if not physical:
        if kind == "elastomer":
            return {"amplitude": "rad", "storage": "Hz^2", "loss": "Hz^2", LOSS_FACTOR: "1", "frequency": "Hz"}
        return {"velocity": "Hz", "moment": "Hz^2"}
    if kind == "elastomer":
        return {"amplitude": "rad", "storage": "N m/rad", "loss": "N m/rad", LOSS_FACTOR: "1", "frequency": "Hz"}
    if kind == "gear" and physical == "translation":
        return {"velocity": "m/s", "moment": "N"}
    return {"velocity": "rad/s", "moment": "N m"}


@dataclass(frozen=True)
class TableData:
    """A table as the config gives it (before any conversion).

    key: its YAML path ("model.damper_table"); kind: "blade", "elastomer" or "gear"; columns:
    the column names in ``rows``' order; rows: the numbers, as given; frequency: the
    elastomer's test frequency [Hz] (None otherwise); source: the file as written, or "points";
    places: each row's place for a message ("points[3]", "file (relief.csv) line 5").
    """

    key: str
    kind: str
    columns: tuple[str, ...]
    rows: tuple[tuple[float, ...], ...]
    frequency: float | None
    source: str
    places: tuple[str, ...]

    def column(self, name: str) -> np.ndarray:
        return np.asarray([row[self.columns.index(name)] for row in self.rows], dtype=float)

    def where(self, row: int | None) -> str:
        """The YAML path of data row ``row`` (0-based; None: the table)."""
        if row is None or not (0 <= row < len(self.places)):
            return self.key + (f".file ({self.source})" if self.source != "points" else ".points")
        return f"{self.key}.{self.places[row]}"

    def as_mapping(self) -> dict[str, Any]:
        """The table as inline points (reads back to the same table; the file's numbers inlined)."""
        out: dict[str, Any] = {"columns": list(self.columns), "points": [list(r) for r in self.rows]}
        if self.frequency is not None:
            out["frequency"] = self.frequency
        return out

    def loss(self) -> np.ndarray:
        """The elastomer's loss stiffness K'' at each row, in the table's units."""
        if LOSS_FACTOR in self.columns:
            return self.column(LOSS_FACTOR) * self.column("storage")
        return self.column("loss")


def _expected_columns(kind: str) -> tuple[tuple[str, ...], ...]:
    if kind == "elastomer":
        return (ELASTOMER_COLUMNS, ("amplitude", "storage", LOSS_FACTOR))
    return (FORCE_VELOCITY_COLUMNS,)


def _check_columns(names: list, path: str, kind: str, units: dict[str, str]) -> tuple[str, ...]:
    """Column names (a header cell may carry a unit, 'moment [N m]', which must be the fixed one)."""
    allowed = sorted({c for group in _expected_columns(kind) for c in group})
    out = []
    for i, raw in enumerate(names):
        if not isinstance(raw, str) or not raw.strip():
            raise ConfigError(path, f"column {i} needs a name ({' / '.join(allowed)}), got {show(raw)}")
        name, unit = raw.strip(), None
        for open_, close in (("[", "]"), ("(", ")")):
            if name.endswith(close) and open_ in name:
                name, unit = name[:name.rindex(open_)].strip(), name[name.rindex(open_) + 1:-1].strip()
                break
        if name not in allowed:
            raise ConfigError(path, f"unknown column {raw!r}{suggest(name, allowed)}; expected "
                              f"{' and '.join(', '.join(g) for g in _expected_columns(kind))}")
        if unit is not None and _unit_key(unit) != _unit_key(units[name]):
            raise ConfigError(path, f"column {name!r} is in {units[name]} here (the units are fixed, "
                              f"{_unit_context(units)}), got [{unit}]: convert the data")
        if name in out:
            raise ConfigError(path, f"column {name!r} given twice")
        out.append(name)
    if tuple(sorted(out)) not in [tuple(sorted(g)) for g in _expected_columns(kind)]:
        expected = " or ".join(", ".join(g) for g in _expected_columns(kind))
        raise ConfigError(path, f"needs the columns {expected}, got {', '.join(out) or 'none'}")
    return tuple(out)


def _unit_key(unit: str) -> str:
    return unit.replace(" ", "").replace("*", "").replace("·", "").replace("**", "^")


def _unit_context(units: dict[str, str]) -> str:
    return "SI with model.physical" if "N" in " ".join(units.values()) else "the model's units without model.physical"


def _row(values, n_columns: int, path_for_error: str) -> tuple[float, ...]:
    if not isinstance(values, (list, tuple)) or len(values) != n_columns:
        raise ConfigError(path_for_error, f"a row needs {n_columns} numbers, got {show(values)}")
    row = []
    for v in values:
        if isinstance(v, str):
            text = v.strip()
            try:
                v = float(text)
            except ValueError:
                raise ConfigError(path_for_error, f"{text!r} is not a number" if text else "a blank cell "
                                  "(every row needs a number in every column)") from None
        if not is_number(v) or not math.isfinite(float(v)):
            raise ConfigError(path_for_error, f"must hold finite numbers, got {show(v)}")
        row.append(float(v))
    return tuple(row)


def read_table(raw, key: str, kind: str, physical: str, base_dir: str | None) -> TableData:
    """Read ``model.damper_table`` or ``model.gear_table`` (``key``) into a ``TableData``.
    kind: "blade", "elastomer" or "gear"; physical: "" or the form of model.physical (units);
    base_dir: the folder a relative ``file`` is read from (None: the working folder)."""
    table = mapping(raw, key)
    check_keys(table, TABLE_KEYS, key)
    units = table_units(kind, physical)
    if ("file" in table) == ("points" in table):
        raise ConfigError(key, "give the table as file (a CSV file) or as points (a list of rows), "
                          + ("not both" if "file" in table else "got neither"))
    frequency = None
    if kind == "elastomer":
        if "frequency" not in table:
            raise ConfigError(f"{key}.frequency", "missing: the test frequency of the elastomer's K', K'' [Hz]")
        frequency = number(table["frequency"], f"{key}.frequency", positive=True)
    elif "frequency" in table:
        raise ConfigError(f"{key}.frequency", "only an elastomeric table has a test frequency (a force-velocity "
                          "law does not depend on frequency)")
    if "file" in table:
        if "columns" in table:
            raise ConfigError(f"{key}.columns", "a file names its columns in its header row: leave columns out")
        return _read_file(table["file"], key, kind, units, frequency, base_dir)
    points = table["points"]
    if not isinstance(points, list):
        raise ConfigError(f"{key}.points", f"must be a list of rows, got {show(points)}")
    if "columns" in table and not isinstance(table["columns"], list):
        raise ConfigError(f"{key}.columns", f"must be a list of column names, got {show(table['columns'])}")
    columns = (_check_columns(table["columns"], f"{key}.columns", kind, units) if "columns" in table
               else _expected_columns(kind)[0])
    rows = tuple(_row(r, len(columns), f"{key}.points[{i}]") for i, r in enumerate(points))
    return _checked(TableData(key, kind, columns, rows, frequency, "points",
                              tuple(f"points[{i}]" for i in range(len(rows)))))


def _read_file(name, key: str, kind: str, units: dict, frequency, base_dir: str | None) -> TableData:
    if not isinstance(name, str) or not name.strip():
        raise ConfigError(f"{key}.file", f"must be a file path, got {show(name)}")
    path = name if os.path.isabs(name) or base_dir is None else os.path.join(base_dir, name)
    where = f"file ({name})"
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            lines = list(csv.reader(f))
    except FileNotFoundError:
        relative = " (relative to the YAML file's folder)" if base_dir is not None and not os.path.isabs(name) else ""
        raise ConfigError(f"{key}.file", f"no such file: {name}{relative}") from None
    except (OSError, UnicodeDecodeError, csv.Error) as err:
        raise ConfigError(f"{key}.file", f"cannot read {name}: {err}") from None
    # Blank lines and '#' comment lines are skipped; the line numbers stay the file's.
    content = [(i + 1, cells) for i, cells in enumerate(lines)
               if cells and any(c.strip() for c in cells) and not cells[0].lstrip().startswith("#")]
    if not content:
        raise ConfigError(f"{key}.{where}", "is empty: give a header row naming the columns, then the rows")
    header_line, header = content[0]
    columns = _check_columns(header, f"{key}.{where} line {header_line}", kind, units)
    rows, places = [], []
    for line, cells in content[1:]:
        place = f"{where} line {line}"
        if len(cells) != len(columns):
            raise ConfigError(f"{key}.{place}", f"a row needs {len(columns)} cells ({', '.join(columns)}), "
                              f"got {len(cells)}")
        rows.append(_row(cells, len(columns), f"{key}.{place}"))
        places.append(place)
    return _checked(TableData(key, kind, columns, tuple(rows), frequency, name, tuple(places)))


def _checked(data: TableData) -> TableData:
    """The table's own rules, checked in the units given (the rules do not depend on units), so
    that a message shows the user's numbers and names the row."""
    if len(data.rows) < 2:
        raise ConfigError(data.where(None), f"needs at least two rows, got {len(data.rows)}")
    try:
        if data.kind == "elastomer":
            ElastomerTable.from_points(data.column("amplitude"), data.column("storage"), data.loss(),
                                       data.frequency)
        else:
            ForceVelocityTable.from_points(data.column("velocity"), data.column("moment"))
    except TableError as err:
        message = str(err)
        if data.kind == "elastomer" and LOSS_FACTOR in data.columns and err.column == "loss":
            message += " (loss = loss_factor x storage)"
        raise ConfigError(data.where(err.row), message) from None
    return data


def force_velocity_table(data: TableData, rate_scale: float, moment_scale: float) -> ForceVelocityTable:
    """The model's table (time in seconds) of a checked force-velocity table: velocity x
    rate_scale, moment x moment_scale."""
    return ForceVelocityTable.from_points(data.column("velocity") * rate_scale, data.column("moment") * moment_scale,
                                          data.source)


def elastomer_table(data: TableData, amplitude_scale: float, stiffness_scale: float) -> ElastomerTable:
    """The model's elastomer table: amplitude x amplitude_scale, K', K'' x stiffness_scale, the
    frequency [Hz] in rad/s."""
    return ElastomerTable.from_points(data.column("amplitude") * amplitude_scale,
                                      data.column("storage") * stiffness_scale, data.loss() * stiffness_scale,
                                      TWO_PI * data.frequency, data.source)


def model_units_table(data: TableData):
    """A table in the model's units (no model.physical) as the model's table (seconds)."""
    if data.kind == "elastomer":
        return elastomer_table(data, 1.0, TWO_PI**2)
    return force_velocity_table(data, TWO_PI, TWO_PI**2)


def table_mapping(table) -> dict[str, Any]:
    """The config mapping (model's units, inline points) of a model table: what
    ``model_units_table(read_table(...))`` reads back to the same table (to rounding)."""
    if isinstance(table, ElastomerTable):
        rows = [[a, s / TWO_PI**2, l / TWO_PI**2] for a, s, l in zip(table.amplitude, table.storage, table.loss)]
        return {"columns": list(ELASTOMER_COLUMNS), "points": rows, "frequency": table.frequency / TWO_PI}
    rows = [[v / TWO_PI, m / TWO_PI**2] for v, m in zip(table.velocity, table.moment)]
    return {"columns": list(FORCE_VELOCITY_COLUMNS), "points": rows}




#: What each dataset of a used table holds (the model's units, time in seconds).
_USED = {
    "blade": {"velocity": ("rad/s", "scaled lag rate kappa xi' at each node"),
              "moment": ("rad/s^2", "damper moment per unit blade inertia, scaled (kappa M / I_b)")},
    "gear": {"velocity": ("rad/s", "roll (and pitch) rate at each node"),
             "moment": ("rad/s^2", "gear damper moment per unit roll inertia")},
    "elastomer": {"amplitude": ("rad", "scaled lag amplitude kappa xi0 at each node"),
                  "storage": ("1/s^2", "storage stiffness K' per unit blade inertia"),
                  "loss": ("1/s^2", "loss stiffness K'' per unit blade inertia")},
}


def table_records(structure: dict, params, physical_form: str) -> list[dict[str, Any]]:
    """The HDF5 groups of a sweep's tables (``SweepFile.write_group`` arguments: path,
    datasets, dataset_attrs, dims, attrs): /model/damper_table and /model/gear_table, each with
    the table as used (the model's units, seconds; a first node (0, 0) added where the data
    start above rest) and as given (``given_<column>``, the config's units), and the law, the
    source file and the units in the attributes. structure: the spec's (the tables as given);
    params: the base rotor (the tables as used); physical_form: "" or model.physical's form."""
    out = []
    for key in ("damper_table", "gear_table"):
        if key not in structure:
            continue
        given, table = structure[key], getattr(params, key)
        kind = "gear" if key == "gear_table" else ("elastomer" if isinstance(table, ElastomerTable) else "blade")
        units = table_units(kind, physical_form)
        datasets, attrs_of, dims = {}, {}, {}
        for name, (unit, what) in _USED[kind].items():
            datasets[name] = np.asarray(getattr(table, name), dtype=float)
            attrs_of[name] = {"units": unit, "description": what + " (the table as used)"}
            dims[name] = ("node",)
        rows = np.asarray(given["points"], dtype=float).reshape(-1, len(given["columns"]))
        for i, column in enumerate(given["columns"]):
            datasets[f"given_{column}"] = rows[:, i]
            attrs_of[f"given_{column}"] = {"units": units[column], "description": f"{column} as given in the config"}
            dims[f"given_{column}"] = ("row",)
        attrs = {"law": ("gear damper (force-velocity)" if kind == "gear" else params.blade_damper),
                 "source": table.source, "given_units": "SI (model.physical)" if physical_form else "model (Hz)",
                 "columns": ", ".join(given["columns"])}
        if kind == "elastomer":
            attrs["frequency_hz"] = float(given["frequency"])
            attrs["frequency_rad_s"] = float(table.frequency)
        out.append(dict(path=f"model/{key}", datasets=datasets, dataset_attrs=attrs_of, dims=dims, attrs=attrs))
    return out


__all__ = ["TABLE_KEYS", "TableData", "elastomer_table", "force_velocity_table", "model_units_table", "read_table",
           "table_mapping", "table_records", "table_units"]
