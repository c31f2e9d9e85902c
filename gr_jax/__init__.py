"""gr_jax: helicopter ground-resonance analysis with nonlinear dampers, in JAX.

Importing gr_jax turns on float64 in JAX (``jax_enable_x64``): the physics is float64 by default.
"""

import jax as _jax

_jax.config.update("jax_enable_x64", True)

from .parameters import (  # noqa: E402
    RotorParams as RotorParams,
    in_seconds as in_seconds,
    tang_dowell_1986 as tang_dowell_1986,
    TANG_DOWELL_1986_ASSUMED as TANG_DOWELL_1986_ASSUMED,
)

__version__ = "0.1.0"
