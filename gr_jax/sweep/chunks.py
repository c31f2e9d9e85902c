"""The chunks of a sweep's grid: which points each holds, and running them on the local devices.

Chunk ``i`` of a grid chunked by ``size`` covers the flat (C-order) grid indices
``[i * size, min((i + 1) * size, n_points))``, as in the file's completion mask; its axis values
are padded to ``size`` by repeating the last point, so every chunk runs the same compiled program
(``kernel.pad_points``). ``run_sweep`` writes the chunks to a file, ``compute_sweep`` keeps them.
"""

from __future__ import annotations

import math
import time
from collections import deque
from typing import Callable, Mapping

import jax
import numpy as np

from .kernel import concurrent_chunks, pad_points


def chunk_values(axes: Mapping[str, np.ndarray], index: int, size: int) -> tuple[dict[str, np.ndarray], int]:
    """The axis values of chunk ``index`` of the grid ``axes`` ({name: values}, in grid order)
    padded to ``size`` points, and its number of points (fewer in the last chunk)."""
    shape = tuple(len(v) for v in axes.values())
    n_points = math.prod(shape)
    start = index * size
    stop = min(start + size, n_points)
    if not 0 <= start < n_points:
        raise IndexError(f"chunk {index}: out of range 0..{-(-n_points // size) - 1}")
    multi = np.unravel_index(np.arange(start, stop), shape)
    coords = {name: np.asarray(values)[i] for (name, values), i in zip(axes.items(), multi)}
    return {name: pad_points(np.asarray(v, dtype=float), size) for name, v in coords.items()}, stop - start


class LocalChunks:
    """(index, results) of each pending chunk, computed here, in order. The chunks are dealt out
    to the kernel's devices in turn, up to ``concurrent_chunks`` of them running at once
    (``ChunkKernel.dispatch`` returns before the chunk is done); as the oldest is read back the
    next one starts. ``values_of(index)``: the chunk's (padded values, points), as
    ``chunk_values`` gives them. ``first_seconds``: the first chunk's time (with its compilation,
    or its load from the cache)."""

    def __init__(self, kernel, pending: list[int], values_of: Callable[[int], tuple[dict, int]]):
        self.kernel, self.pending, self.values_of = kernel, pending, values_of
        self.at_once = concurrent_chunks(kernel.devices)
        self.first_seconds = 0.0

    def __iter__(self):
        devices = self.kernel.devices
        running: deque = deque()
        t0 = time.perf_counter()
        for count, index in enumerate(self.pending):
            values, points = self.values_of(index)
            running.append((index, points, self.kernel.dispatch(values, devices[count % len(devices)])))
            if len(running) >= self.at_once:
                yield self._finish(running.popleft(), t0)
        while running:
            yield self._finish(running.popleft(), t0)

    def _finish(self, item, t0):
        index, points, pending_results = item
        results = jax.device_get(pending_results)
        if not self.first_seconds:
            self.first_seconds = time.perf_counter() - t0
        return index, {path: np.asarray(v)[:points] for path, v in results.items()}


__all__ = ["LocalChunks", "chunk_values"]
