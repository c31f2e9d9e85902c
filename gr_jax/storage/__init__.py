"""Storage: HDF5 sweep files (results allocated over the grid, a chunk completion mask, dimension
scales for xarray, an output lock for the run writing them). See `gr_jax.storage.hdf5` for the
layout and crash-safety design."""

from .hdf5 import (
    ConfigMismatch as ConfigMismatch,
    NotASweepFile as NotASweepFile,
    OutputBusy as OutputBusy,
    OutputLock as OutputLock,
    ResultField as ResultField,
    StageField as StageField,
    StorageError as StorageError,
    StoredSweep as StoredSweep,
    SweepFile as SweepFile,
    SweepFileExists as SweepFileExists,
    completion_warning as completion_warning,
    describe as describe,
    flag_attrs as flag_attrs,
    plural as plural,
    read_progress as read_progress,
    read_sweep as read_sweep,
    warn_if_incomplete as warn_if_incomplete,
    writer_pid as writer_pid,
)
