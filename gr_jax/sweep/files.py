"""The HDF5 file of a sweep: its root attributes and its creation (or reopening to resume).

``file_attributes`` lays out what the root of the file says about the sweep (version, title,
structure, the base parameter values, the preset's assumed values); ``open_sweep_file`` makes
the file with the grid's datasets (``kernel.result_fields``) and the attributes of their groups
(``kernel.result_group_attrs``: the friction model of /ode) or reopens one of the same config.
"""

from __future__ import annotations

import os

import numpy as np

from .. import __version__
from ..parameters import DAMPER_LAW_COEFFICIENTS, PARAMETER_NAMES, TANG_DOWELL_1986_ASSUMED
from ..storage import SweepFile
from .kernel import result_fields, result_group_attrs
from .spec import SweepSpec


def file_attributes(spec: SweepSpec) -> dict[str, str]:
    """Root attributes of a sweep file: version, title, structure and the preset's assumed values."""
    attrs = {"gr_jax_version": __version__, "title": spec.title, "preset": spec.preset}
    # The tables are groups of their own (/model/damper_table, /model/gear_table: ``table_records``).
    attrs.update({k: str(v) for k, v in spec.structure.items() if k not in ("damper_table", "gear_table")})
    base = spec.base_params
    for name in PARAMETER_NAMES:
        if name in ("s_b", "s_gx", "s_gz") and not base.uses(name):
            continue  # the scale of a table this rotor does not have
        value = np.asarray(getattr(base, name))
        if name not in DAMPER_LAW_COEFFICIENTS and value.ndim and np.all(value == value.reshape(-1)[0]):
            value = value.reshape(-1)[0]  # equal blades: one number, as for the rotor's coefficients
        attrs[f"param_{name}"] = str(value.tolist())
    if spec.physical:
        # The model given in SI units (docs/model.md section 11): each value with its unit.
        from ..physical import PHYSICAL_KEYS, fuselage_form

        attrs["model_input"] = "physical"
        attrs["physical_form"] = fuselage_form(spec.physical)
        for key, value in spec.physical.items():
            unit = PHYSICAL_KEYS[key][0]
            attrs[f"physical_{key}"] = f"{value} {unit}" if unit != "1" else str(value)
        # A grid axis given on a physical key: the file's axis is the model parameter it moves.
        for target, (key, values, unit) in spec.physical_axes.items():
            attrs[f"physical_axis_{target}"] = key
            attrs[f"physical_axis_{target}_values"] = str(list(values))
            attrs[f"physical_axis_{target}_units"] = unit
    if spec.reduced is not None:
        # reduce: Omega: every point holds the worst case over this axis's range (its values the scan).
        attrs["reduced_axis"] = spec.reduced.name
        attrs["reduced_values"] = str(np.asarray(spec.reduced.values, dtype=float).tolist())
        attrs["reduced_units"] = spec.reduced.units
        lo, hi = float(np.min(spec.reduced.values)), float(np.max(spec.reduced.values))
        attrs["reduced_range"] = f"{lo} to {hi} {spec.reduced.units}"
    for name, (value, why) in TANG_DOWELL_1986_ASSUMED.items():
        if spec.preset == "tang_dowell_1986":
            overridden = " (overridden by this config)" if name in spec.overrides or name in spec.axis_names else ""
            attrs[f"assumed_{name}"] = f"{value}: {why}{overridden}"
    return attrs


def open_sweep_file(spec: SweepSpec, path: str, *, overwrite: bool, chunk_size: int) -> tuple[SweepFile, bool]:
    """Create the sweep's file, or reopen it to resume. Returns (file, resumed).

    An existing file of the same config resumes (with its own chunk size); one written by a
    different config raises ``ConfigMismatch`` unless ``overwrite``. Nothing is changed on refusal.
    """
    if os.path.exists(path) and not overwrite:
        return SweepFile.open_for_resume(path, spec.content_hash()), True
    axes = {a.name: a.values for a in spec.axes}
    units = {a.name: a.units for a in spec.axes}
    f = SweepFile.create(path, axes=axes, axis_units=units, fields=result_fields(spec), chunk_size=chunk_size,
                         config_text=spec.text, config_hash=spec.content_hash(), attrs=file_attributes(spec),
                         group_attrs=result_group_attrs(spec), overwrite=overwrite)
    _write_tables(f, spec)
    return f, False


def _write_tables(f: SweepFile, spec: SweepSpec) -> None:
    """The damper tables as given and as used (``damper_data.table_records``), written at
    creation, before any chunk."""
    if "damper_table" not in spec.structure and "gear_table" not in spec.structure:
        return
    from ..physical import fuselage_form
    from .damper_data import table_records

    form = fuselage_form(spec.physical) if spec.physical else ""
    for record in table_records(spec.structure, spec.base_params, form):
        f.write_group(record["path"], record["datasets"], dataset_attrs=record["dataset_attrs"], dims=record["dims"],
                      attrs=record["attrs"])


__all__ = ["file_attributes", "open_sweep_file"]
