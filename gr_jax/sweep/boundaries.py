"""Stability boundaries of a sweep: the edges of the linearly unstable Omega band, under /map/boundary.

For grids of one or two axes with Omega among them and the linear analysis requested, the band
edges at each value of the other axis are refined by bisection on the multiblade growth rate
(``analyses.linear.unstable_bands``) to 1e-6 Hz within the grid's Omega range.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ..analyses.linear import unstable_bands
from ..parameters import PARAMETER_NAMES
from . import regimes
from .groups import Group
from .spec import SweepSpec

#: Most Omega bands kept per boundary curve.
MAX_BANDS = 4


def boundary_curves(spec: SweepSpec) -> dict[str, np.ndarray] | None:
    """Edges of the linearly unstable Omega band at each value of the map's other axis.

    For grids of one or two axes with Omega among them and the linear analysis requested: the
    band edges are refined by bisection on the multiblade growth rate to 1e-6 Hz within the
    grid's Omega range. Returns None where no such curve is defined.
    """
    if "linear" not in spec.analyses or "Omega" not in spec.axis_names or len(spec.axes) > 2:
        return None
    omega = next(a for a in spec.axes if a.name == "Omega").values
    if len(omega) < 2:
        return None
    others = [a for a in spec.axes if a.name != "Omega"]
    base = spec.base_params
    if others and others[0].name in PARAMETER_NAMES:
        other = others[0]
        batch = jax.vmap(lambda v: base.replace(**{other.name: v}))(jnp.asarray(other.values))
        bands = jax.vmap(lambda p: unstable_bands(p, omega.min(), omega.max(), num=max(len(omega), 201),
                                                  max_bands=MAX_BANDS))(batch)
        values = other.values
    else:
        one = unstable_bands(base, omega.min(), omega.max(), num=max(len(omega), 201), max_bands=MAX_BANDS)
        n = len(others[0].values) if others else 1
        bands = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (n,) + x.shape), one)
        values = others[0].values if others else np.array([np.nan])
    edges = np.asarray(bands.edges)
    return {
        "axis": others[0].name if others else "",
        "values": np.asarray(values),
        "lower": edges[..., 0],
        "upper": edges[..., 1],
        "open_lower": np.asarray(bands.open_lower),
        "open_upper": np.asarray(bands.open_upper),
        "count": np.asarray(bands.count),
    }


def boundary_group(spec: SweepSpec) -> Group | None:
    """``boundary_curves`` as the group /map/boundary (None for maps where none is defined)."""
    curves = boundary_curves(spec)
    if curves is None:
        return None
    other = curves["axis"] or "point"
    dims2 = (other, "band")
    datasets = {k: curves[k] for k in ("lower", "upper", "open_lower", "open_upper", "count")}
    datasets = {k: (v.astype(np.uint8) if v.dtype == bool else v) for k, v in datasets.items()}
    attrs = {
        "lower": {"units": "Hz", "description": "lower edge of each linearly unstable Omega band (NaN: none)"},
        "upper": {"units": "Hz", "description": "upper edge of each linearly unstable Omega band (NaN: none)"},
        "open_lower": {"units": "1", "description": "1 where the band reaches the lowest Omega of the grid"},
        "open_upper": {"units": "1", "description": "1 where the band reaches the highest Omega of the grid"},
        "count": {"units": "1", "description": "number of unstable bands"},
    }
    dims = {k: dims2 for k in ("lower", "upper", "open_lower", "open_upper")}
    dims["count"] = (other,)
    return Group("map/boundary", datasets, dataset_attrs=attrs, dims=dims,
                 attrs={"axis": curves["axis"], "method": "bisection of the multiblade growth rate, xtol 1e-6 Hz",
                        "regime_codes": " ".join(f"{i}={n}" for i, n in regimes.FLAGS)})


__all__ = ["MAX_BANDS", "boundary_curves", "boundary_group"]
