"""gr_jax: helicopter ground-resonance analysis with nonlinear dampers, in JAX.

The pipeline: ``parameters`` (one pytree of coefficients, the Tang & Dowell 1986 preset) ->
``models`` (damper laws, equations of motion, multiblade and harmonic-balance forms) ->
``analyses`` (linear stability, Floquet, harmonic balance, time integration) -> ``sweep``
(YAML spec, chunked kernel) -> ``storage`` (HDF5) -> ``plots`` and the ``gr-jax`` CLI.

Importing gr_jax turns on float64 in JAX (``jax_enable_x64``): the physics is float64 by default.

In the ``gr-jax`` command and in Dask worker processes (only there), equinox's runtime checks
inside diffrax, optimistix and lineax return NaN instead of raising (``EQX_ON_ERROR=nan``, unless
set otherwise): a point that fails inside a sweep is then recorded by its status while the sweep
goes on, and the compiled sweep kernel has no host callback, so JAX's persistent compilation
cache can keep it (``sweep.kernel``). Library users keep equinox's default. There too, and where
several CPU devices are asked for, gr_jax sizes XLA's CPU thread pool (``_size_cpu_thread_pool``).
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


def _size_cpu_thread_pool() -> None:
    """Size XLA's CPU thread pool before JAX makes its CPU client (it reads ``NPROC`` then), unless
    ``NPROC`` is set: one thread in the processes that compute sweep chunks (the ``gr-jax``
    command, Dask workers), cores + devices threads where several CPU devices are asked for.

    jaxlib's batched LAPACK kernels (eig; LU and triangular solves: the harmonic-balance seeds and
    Newton steps) cut a large batch into pieces for that pool and wait for them while holding one
    of its threads. When as many of them wait at once as the pool has threads, nobody is left to
    run the pieces and the process hangs: two CPU devices on 2 cores did, with 1000-point
    harmonic-balance chunks, and once two triangular solves of one chunk on one device did. With
    one thread the kernels run their whole batch themselves (measured on 2 cores: the same speed
    for a harmonic-balance sweep, the same results to the bit). XLA gives several CPU devices at
    least one thread each, so there the pool gets a thread per core to spare, and the devices take
    turns (``sweep.kernel.concurrent_chunks``).
    """
    if "NPROC" in _os.environ:
        return
    if "jax" in _sys.modules:
        try:
            from jax._src import xla_bridge

            if xla_bridge.backends_are_initialized():
                return
        except (ImportError, AttributeError):
            return
    devices = _cpu_devices_requested()
    if devices > 1:
        cores = len(_os.sched_getaffinity(0)) if hasattr(_os, "sched_getaffinity") else (_os.cpu_count() or 1)
        _os.environ["NPROC"] = str(cores + devices)
    elif _computes_sweep_chunks():
        _os.environ["NPROC"] = "1"


_size_cpu_thread_pool()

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
