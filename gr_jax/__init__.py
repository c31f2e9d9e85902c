"""gr_jax: helicopter ground-resonance analysis with nonlinear dampers, in JAX.

The pipeline: ``parameters`` (one pytree of coefficients, the Tang & Dowell 1986 preset) ->
``models`` (damper laws, equations of motion, multiblade and harmonic-balance forms) ->
``analyses`` (linear stability, Floquet, harmonic balance, time integration) -> ``sweep``
(YAML spec, chunked kernel) -> ``storage`` (HDF5) -> ``plots`` and the ``gr-jax`` CLI.

Importing gr_jax turns on float64 in JAX (``jax_enable_x64``): the physics is float64 by default.

In the ``gr-jax`` command and in Dask worker processes (only there), equinox's runtime checks
inside diffrax, optimistix and lineax return NaN instead of raising (``EQX_ON_ERROR=nan``, unless set otherwise): a point that
fails inside a sweep is then recorded by its status while the sweep goes on, and the compiled
sweep kernel has no host callback, so JAX's persistent compilation cache can keep it
(``sweep.kernel``). Library users keep equinox's default.
"""

import os as _os
import sys as _sys


def _computes_sweep_chunks() -> bool:
    """True in the ``gr-jax`` command and in a Dask worker process (where ``gr-jax run
    --scheduler`` sends its chunks; distributed imported and a Worker alive in this process)."""
    if _sys.argv and _os.path.basename(_sys.argv[0]) == "gr-jax":
        return True
    worker = getattr(_sys.modules.get("distributed.worker"), "Worker", None)
    return bool(getattr(worker, "_instances", None))


if "equinox" not in _sys.modules and _computes_sweep_chunks():
    _os.environ.setdefault("EQX_ON_ERROR", "nan")


def _cpu_devices_requested() -> int:
    """CPU devices asked of XLA: XLA_FLAGS' --xla_force_host_platform_device_count, or JAX_NUM_CPU_DEVICES."""
    import re

    counts = re.findall(r"--xla_force_host_platform_device_count=(\d+)", _os.environ.get("XLA_FLAGS", ""))
    try:
        return max([int(c) for c in counts] + [int(_os.environ.get("JAX_NUM_CPU_DEVICES") or 0)])
    except ValueError:
        return 0


def _cpu_pool_threads() -> int | None:
    """Give XLA's CPU thread pool one thread per CPU device more than the cores; returns its size
    (None: XLA's default, one per core, or a pool made before gr_jax was imported).

    jaxlib's batched LAPACK kernels (eig, LU: the harmonic-balance seeds and Newton steps) cut a
    large batch into pieces for that pool and wait for them while holding a pool thread. With one
    program per CPU device running at once, every pool thread can be waiting like that with
    nobody left to run the pieces: two CPU devices on 2 cores deadlocked. XLA reads the pool size
    from ``NPROC`` when it creates the CPU client, so this must run before JAX's first computation.
    """
    if "jax" in _sys.modules:
        try:
            from jax._src import xla_bridge

            if xla_bridge.backends_are_initialized():
                return None
        except (ImportError, AttributeError):
            return None
    devices = _cpu_devices_requested()
    if devices > 1 and "NPROC" not in _os.environ:
        cores = len(_os.sched_getaffinity(0)) if hasattr(_os, "sched_getaffinity") else (_os.cpu_count() or 1)
        _os.environ["NPROC"] = str(cores + devices)
    try:
        return int(_os.environ["NPROC"]) if "NPROC" in _os.environ else None
    except ValueError:
        return None


#: Threads of XLA's CPU pool when gr_jax knows them (``sweep.kernel.concurrent_chunks``).
CPU_POOL_THREADS = _cpu_pool_threads()

import jax as _jax  # noqa: E402

_jax.config.update("jax_enable_x64", True)

__version__ = "0.1.0"

from .analyses.continuation import (  # noqa: E402
    ContinuationOptions as ContinuationOptions,
    LimitCycleBranch as LimitCycleBranch,
    continue_curve as continue_curve,
    limit_cycle_branch as limit_cycle_branch,
)
from .analyses.floquet import (  # noqa: E402
    FloquetResult as FloquetResult,
    floquet_analysis as floquet_analysis,
    floquet_growth_rate as floquet_growth_rate,
    floquet_growth_rates as floquet_growth_rates,
)
from .analyses.harmonic_balance import (  # noqa: E402
    HBOnset as HBOnset,
    LimitCycle as LimitCycle,
    LimitCycles as LimitCycles,
    hb_onset as hb_onset,
    limit_cycles as limit_cycles,
    linear_seed as linear_seed,
    solve_limit_cycle as solve_limit_cycle,
)
from .analyses.linear import (  # noqa: E402
    LinearStability as LinearStability,
    UnstableBands as UnstableBands,
    critical_mode as critical_mode,
    growth_rate as growth_rate,
    linear_stability as linear_stability,
    multiblade_eigenvalues as multiblade_eigenvalues,
    unstable_bands as unstable_bands,
)
from .analyses.lyapunov import (  # noqa: E402
    LyapunovResult as LyapunovResult,
    largest_lyapunov as largest_lyapunov,
    lyapunov_exponent as lyapunov_exponent,
)
from .analyses.thresholds import (  # noqa: E402
    basin_map as basin_map,
    disturbance_threshold as disturbance_threshold,
    hb_threshold as hb_threshold,
)
from .analyses.time_integration import (  # noqa: E402
    STATUS_NAMES as STATUS_NAMES,
    History as History,
    IntegrationOptions as IntegrationOptions,
    SimulationSummary as SimulationSummary,
    simulate as simulate,
    simulate_history as simulate_history,
)
from .parameters import (  # noqa: E402
    TANG_DOWELL_1986_ASSUMED as TANG_DOWELL_1986_ASSUMED,
    RotorParams as RotorParams,
    in_seconds as in_seconds,
    linearized as linearized,
    tang_dowell_1986 as tang_dowell_1986,
)
