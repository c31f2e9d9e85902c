"""Stability boundaries of a sweep: the edges of the linearly unstable Omega band, under /map/boundary.

For grids of one or two axes with Omega among them and the linear analysis requested, the band
edges at each value of the other axis are refined by bisection on the multiblade growth rate
(``analyses.linear.unstable_bands``) to 1e-6 Hz within the grid's Omega range. The stage's work
items are the other axis's values (one item, dimension ``point``, for a grid of Omega alone).
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from ..analyses.linear import BandsOptions, unstable_bands
from ..parameters import PARAMETER_NAMES
from ..storage import StageField
from . import regimes
from .spec import SweepSpec
from .stages import Stage, stage_chunk_size

#: Most Omega bands kept per boundary curve.
MAX_BANDS = 4

_DESCRIPTIONS = {
    "lower": ("Hz", "lower edge of each linearly unstable Omega band (NaN: none)"),
    "upper": ("Hz", "upper edge of each linearly unstable Omega band (NaN: none)"),
    "open_lower": ("1", "1 where the band reaches the lowest Omega of the grid"),
    "open_upper": ("1", "1 where the band reaches the highest Omega of the grid"),
    "count": ("1", "number of unstable bands"),
}


def _defined(spec: SweepSpec) -> bool:
    if "linear" not in spec.analyses or "Omega" not in spec.axis_names or len(spec.axes) > 2:
        return False
    if spec.linear_method != "multiblade" or spec.samples is not None:
        return False  # the bisection is of the multiblade growth rate, on the model's rotor
    return len(next(a for a in spec.axes if a.name == "Omega").values) >= 2


def boundary_chunk(spec: SweepSpec, values: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The band edges at a chunk of values of the other axis ({name: (chunk,) values}):
    lower, upper (chunk, band) [Hz], open_lower, open_upper (chunk, band), count (chunk,)."""
    Omega = next(a for a in spec.axes if a.name == "Omega").values
    (name, chunk), = values.items()
    base = spec.base_params
    num = max(len(Omega), 201)
    if name in PARAMETER_NAMES:
        batch = jax.vmap(lambda v: base.replace(**{name: v}))(jnp.asarray(chunk))
        bands = jax.vmap(lambda p: unstable_bands(p, Omega.min(), Omega.max(), options=BandsOptions(num=num, max_bands=MAX_BANDS)))(batch)
    else:  # a disturbance axis, or none: the same band at every item
        one = unstable_bands(base, Omega.min(), Omega.max(), options=BandsOptions(num=num, max_bands=MAX_BANDS))
        bands = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (len(chunk),) + x.shape), one)
    edges = np.asarray(bands.edges)
    return {"lower": edges[..., 0], "upper": edges[..., 1], "open_lower": np.asarray(bands.open_lower),
            "open_upper": np.asarray(bands.open_upper), "count": np.asarray(bands.count)}


def boundary_stage(spec: SweepSpec) -> Stage | None:
    """The stage /map/boundary of ``spec`` (None for grids where no boundary is defined)."""
    if not _defined(spec):
        return None
    others = [a for a in spec.axes if a.name != "Omega"]
    axis = others[0].name if others else ""
    items = {axis: np.asarray(others[0].values)} if others else {"point": np.array([np.nan])}
    item = axis or "point"
    dtypes = {"lower": "f8", "upper": "f8", "open_lower": "u1", "open_upper": "u1", "count": "i8"}
    fields = tuple(StageField(name, dtypes[name], (item,) if name == "count" else (item, "band"),
                              () if name == "count" else (MAX_BANDS,),
                              {"units": units, "description": text})
                   for name, (units, text) in _DESCRIPTIONS.items())
    attrs = {"axis": axis, "method": "bisection of the multiblade growth rate, xtol 1e-6 Hz",
             "regime_codes": " ".join(f"{i}={n}" for i, n in regimes.FLAGS)}
    return Stage("boundary", "map/boundary", items, fields, partial(boundary_chunk, spec),
                 stage_chunk_size(spec, len(next(iter(items.values())))), attrs)


def boundary_curves(spec: SweepSpec) -> dict[str, np.ndarray] | None:
    """Edges of the linearly unstable Omega band at each value of the map's other axis, all at
    once: axis (its name, "" for none), values, lower, upper, open_lower, open_upper (bool),
    count. Returns None where no such curve is defined (see the module docstring)."""
    stage = boundary_stage(spec)
    if stage is None:
        return None
    (name, values), = stage.items.items()
    out = boundary_chunk(spec, {name: values})
    return {"axis": stage.attrs["axis"], "values": np.asarray(values), **out}


__all__ = ["MAX_BANDS", "boundary_chunk", "boundary_curves", "boundary_stage"]
