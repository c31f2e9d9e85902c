"""Test configuration: float64 and loud broadcasting, as the physics requires; XLA's CPU thread
pool of one thread, as in the ``gr-jax`` command (``gr_jax.runtime.configure_for_sweeps``:
jaxlib's batched LAPACK kernels can hang each other on a larger pool). Equinox keeps its default
error mode here: the tests call ``gr_jax.cli.main`` with a list, which sets nothing up."""

import os

os.environ.setdefault("NPROC", "1")

import jax  # noqa: E402

import gr_jax  # noqa: E402,F401  (turns on float64)

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")
