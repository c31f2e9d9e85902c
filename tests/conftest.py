"""Test configuration: float64 and loud broadcasting, as the physics requires; XLA's CPU thread
pool of one thread, as in the ``gr-jax`` command (``gr_jax._size_cpu_thread_pool``: jaxlib's
batched LAPACK kernels can hang each other on a larger pool)."""

import os

os.environ.setdefault("NPROC", "1")

import jax  # noqa: E402

import gr_jax  # noqa: E402,F401  (turns on float64)

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")
