"""Storage: HDF5 sweep files (preallocated N-D results over the grid, a chunk completion mask,
dimension scales for xarray). See `gr_jax.storage.hdf5` for the layout and crash-safety design."""

from .hdf5 import (
    ConfigMismatch as ConfigMismatch,
    NotASweepFile as NotASweepFile,
    ResultField as ResultField,
    StorageError as StorageError,
    StoredSweep as StoredSweep,
    SweepFile as SweepFile,
    SweepFileExists as SweepFileExists,
    describe as describe,
    flag_attrs as flag_attrs,
    read_sweep as read_sweep,
)
