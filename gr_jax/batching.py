"""The batching convention of every public analysis, and the helpers that implement it.

Convention. A public analysis (``linear_stability``, ``floquet_analysis``, ``limit_cycles``,
``simulate``, ...) computes one rotor at one operating point, and takes batches the same way:

- A ``RotorParams`` may carry common leading batch dimensions on its numeric leaves: scalar
  coefficients of shape ``batch``, per-blade coefficients of shape ``batch + (N,)`` (they keep
  their trailing blade dimension). The structure (N, damper law, geometry, fuselage) is one for
  the whole batch. ``batch_rotor(params, n_b=..., Omega=...)`` builds such a rotor from values.
- The other array arguments of the operating point (the rotor speed ``Omega``, a disturbance,
  a start state) carry leading dimensions that broadcast, numpy style, against the rotor's.
- The result carries the broadcast batch shape in front of each field's own shape.
- An incompatible shape is a ``ValueError`` that names the parameter or argument.

Each analysis is written for one point and mapped over the flattened batch with one
``jax.vmap`` (``map_batch``), the result reshaped back. An unbatched call (batch shape ``()``),
as under a user's own ``jax.vmap`` or ``jax.jit``, calls the single-point function directly, so
wrapping an analysis in ``jax.vmap`` and passing it a batch compute the same thing.

This module is low in the layering: it imports only ``parameters`` and JAX.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .parameters import BLADE_COEFFICIENTS, PARAMETER_NAMES, SCALAR_COEFFICIENTS, RotorParams

__all__ = ["batch_rotor", "batch_shape", "flatten_params", "given_arguments", "map_batch", "start_arguments", "unflatten"]


def _leaf_batch_shape(params: RotorParams, name: str) -> tuple[int, ...]:
    shape = tuple(jnp.shape(getattr(params, name)))
    return shape[:-1] if name in BLADE_COEFFICIENTS else shape


def _broadcast_named(named: Sequence[tuple[str, tuple[int, ...]]], what: str) -> tuple[int, ...]:
    """np.broadcast_shapes of the shapes, with a ValueError naming the first one that does not fit."""
    shape: tuple[int, ...] = ()
    source = None
    for name, s in named:
        try:
            shape = tuple(np.broadcast_shapes(shape, tuple(s)))
        except ValueError:
            origin = f" (from {source})" if source is not None else ""
            raise ValueError(f"{name}: batch shape {tuple(s)} does not broadcast with the {what} batch shape "
                             f"{shape}{origin}") from None
        if len(s) and source is None:
            source = name
    return shape


def batch_shape(params: RotorParams, *arrays, **named_arrays) -> tuple[int, ...]:
    """The common batch shape of a rotor and the leading dimensions of other arguments.

    Args:
        params: ``RotorParams``; the batch dimensions of a scalar coefficient are its whole
            shape, those of a per-blade coefficient its shape without the trailing (N,).
        arrays, named_arrays: batch parts of other arguments (arrays or shapes' worth of
            values); a keyword names the argument in the error message.

    Returns the broadcast shape (a tuple). Raises ValueError naming the first parameter or
    argument whose batch dimensions do not broadcast with the others.
    """
    if not isinstance(params, RotorParams):
        raise TypeError(f"params: expected RotorParams, got {type(params).__name__}")
    named = [(name, _leaf_batch_shape(params, name)) for name in SCALAR_COEFFICIENTS + BLADE_COEFFICIENTS]
    shape = _broadcast_named(named, "rotor's")
    others = [(f"argument {i + 1}", tuple(jnp.shape(a))) for i, a in enumerate(arrays)]
    others += [(name, tuple(jnp.shape(a))) for name, a in named_arrays.items()]
    return _broadcast_named([("params", shape)] + others, "rotor's and arguments'")


def flatten_params(params: RotorParams, shape: tuple[int, ...]) -> RotorParams:
    """The rotor with every leaf broadcast to ``shape`` (+ (N,) for per-blade ones) and the
    batch flattened to one leading axis of size prod(shape)."""
    size = math.prod(shape)
    names = SCALAR_COEFFICIENTS + BLADE_COEFFICIENTS
    new = []
    for name in names:
        leaf = getattr(params, name)
        tail = (params.N,) if name in BLADE_COEFFICIENTS else ()
        new.append(jnp.broadcast_to(leaf, tuple(shape) + tail).reshape((size,) + tail))
    return eqx.tree_at(lambda p: tuple(getattr(p, n) for n in names), params, tuple(new))


def unflatten(tree, shape: tuple[int, ...]):
    """Reshape the leading (flattened batch) axis of every array leaf of ``tree`` to ``shape``."""
    return jax.tree_util.tree_map(lambda x: x.reshape(tuple(shape) + x.shape[1:]), tree)


def batch_rotor(params: RotorParams, **values) -> RotorParams:
    """A rotor batched over the given parameter values (the others broadcast to the batch).

    Args:
        params: the base ``RotorParams`` (itself unbatched or batched).
        values: parameter name (``parameters.PARAMETER_NAMES``) -> values of any shape; the
            shapes broadcast together and with the base's batch. A per-blade coefficient
            (sigma, m_db, m0, d) is set on every blade: its values have the batch shape only.

    Returns a ``RotorParams`` whose leaves all have the broadcast batch shape (per-blade ones
    + (N,)), validated like any rotor. Raises ValueError naming the parameter for an unknown
    name, a shape that does not broadcast, or an invalid value.
    """
    if not isinstance(params, RotorParams):
        raise TypeError(f"params: expected RotorParams, got {type(params).__name__}")
    for name in values:
        if name not in PARAMETER_NAMES:
            raise ValueError(f"{name}: not a model parameter (batch_rotor takes {', '.join(PARAMETER_NAMES)})")
    arrays = {name: jnp.asarray(v, dtype=jnp.result_type(float)) for name, v in values.items()}
    base = batch_shape(params)
    shape = _broadcast_named([("params", base)] + [(n, tuple(a.shape)) for n, a in arrays.items()],
                             "rotor's and values'")
    new = {}
    for name in PARAMETER_NAMES:
        if name in BLADE_COEFFICIENTS:
            value = arrays[name][..., None] if name in arrays else getattr(params, name)
            new[name] = jnp.broadcast_to(value, shape + (params.N,))
        else:
            new[name] = jnp.broadcast_to(arrays.get(name, getattr(params, name)), shape)
    return params.replace(**new)


def map_batch(point: Callable, params: RotorParams, *arrays, names: Sequence[str] | None = None,
              core_ndims: Sequence[int] | None = None):
    """Run a single-point function over the common batch of a rotor and other arguments.

    Args:
        point: ``point(one_rotor, *one_point_arrays) -> pytree of arrays`` for one rotor.
        params: ``RotorParams``, batched as in the module docstring.
        arrays: the other per-point arguments; each has leading batch dimensions followed by
            ``core_ndims[i]`` dimensions of its own (default 0: a scalar per point).
        names: the arguments' names, for the error on a shape that does not broadcast.

    Returns ``point``'s result with the broadcast batch shape in front of every leaf. With an
    empty batch shape ``point`` is called directly (no vmap); otherwise the batch is flattened,
    mapped with one ``jax.vmap`` and reshaped back.
    """
    arrays = tuple(jnp.asarray(a) for a in arrays)
    core = tuple(core_ndims) if core_ndims is not None else (0,) * len(arrays)
    labels = tuple(names) if names is not None else tuple(f"argument {i + 1}" for i in range(len(arrays)))
    for label, a, k in zip(labels, arrays, core):
        if a.ndim < k:
            raise ValueError(f"{label}: expected at least {k} dimension(s) per point, got shape {tuple(a.shape)}")
    leading = {label: np.broadcast_to(np.empty((), bool), a.shape[:a.ndim - k]) for label, a, k in zip(labels, arrays, core)}
    shape = batch_shape(params, **leading)
    if shape == ():
        return point(params, *arrays)
    size = math.prod(shape)
    flat = flatten_params(params, shape)
    flat_arrays = [jnp.broadcast_to(a, shape + a.shape[a.ndim - k:]).reshape((size,) + a.shape[a.ndim - k:])
                   for a, k in zip(arrays, core)]
    return unflatten(jax.vmap(point)(flat, *flat_arrays), shape)


def start_arguments(params: RotorParams, Omega, theta_x0, theta_z0, xi0, y0, *, n_state: int, **per_point):
    """The per-point arguments of an analysis that starts a trajectory (``simulate``,
    ``simulate_history``, ``largest_lyapunov``), ready for ``map_batch``.

    Args:
        params: the ``RotorParams`` (only N is read here).
        Omega [Hz], theta_x0, theta_z0 [rad]: batched scalars per point.
        xi0: None, or initial scaled lags per point: a scalar for every blade, or a trailing (N,).
        y0: None, or full start states with a trailing (n_state,).
        n_state: the state size of the model (``equations_of_motion.state_size``).
        per_point: further optional vectors with a trailing (n_state,) (e.g. a start tangent
            ``v0``), None when not given.

    Returns (arrays, names, core_ndims, given): the arrays in the order Omega, theta_x0,
    theta_z0, then those given among xi0, y0 and ``per_point``; their names and trailing
    dimensions for ``map_batch``; and which optional ones were given, for ``given_arguments``.
    Raises ValueError naming xi0, y0 or the ``per_point`` argument whose trailing size is wrong.
    """
    f = lambda x: jnp.asarray(x, dtype=jnp.result_type(float))  # noqa: E731
    arrays, names, core = [f(Omega), f(theta_x0), f(theta_z0)], ["Omega", "theta_x0", "theta_z0"], [0, 0, 0]
    if xi0 is not None:
        xi0 = f(xi0)
        if xi0.ndim and xi0.shape[-1] != params.N:
            raise ValueError(f"xi0: per-blade values need a trailing dimension of {params.N} (N), got shape "
                             f"{tuple(xi0.shape)}")
        arrays.append(xi0), names.append("xi0"), core.append(min(xi0.ndim, 1))
    optional = {"y0": y0, **per_point}
    for name, value in optional.items():
        if value is None:
            continue
        value = f(value)
        if value.ndim < 1 or value.shape[-1] != n_state:
            raise ValueError(f"{name}: expected vectors of shape (..., {n_state}), got {tuple(value.shape)}")
        arrays.append(value), names.append(name), core.append(1)
    given = (xi0 is not None,) + tuple(v is not None for v in optional.values())
    return arrays, tuple(names), tuple(core), given


def given_arguments(rest, given) -> list:
    """The optional arguments of ``start_arguments`` inside the mapped point function: ``rest``
    (the arrays after Omega, theta_x0, theta_z0) spread back over the optional slots, None where
    ``given`` says an argument was not given."""
    rest = list(rest)
    return [rest.pop(0) if g else None for g in given]
