"""Sweeps: a spec (from Python objects or YAML), its grid, and the chunked runner that computes it
into memory (``compute_sweep``) or into an HDF5 stability map (``run_sweep``).

The names below are imported on first use (the runner imports JAX's analyses).
"""

#: The public names, by the module that defines them.
_EXPORTS = {
    ".spec": ("Axis", "ConfigError", "GRID_NAMES", "SweepSpec", "load_spec", "parse_spec", "sweep_spec"),
    ".compute": ("SweepResult", "compute_sweep"),
    ".runner": ("RunReport", "run_sweep"),
}
_MODULE_OF = {name: module for module, names in _EXPORTS.items() for name in names}


def __getattr__(name: str):
    import importlib

    module = _MODULE_OF.get(name)
    if module is None:
        raise AttributeError(f"module 'gr_jax.sweep' has no attribute {name!r}")
    value = getattr(importlib.import_module(module, __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_MODULE_OF))


__all__ = sorted(_MODULE_OF)
