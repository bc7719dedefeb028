"""Recorded rows on disk: a run's memory does not grow with its length.

A run appends its rows (float64, ``width`` values each; the first one is the time) to a
:class:`RowWriter`, which keeps one chunk of about a megabyte in memory and appends every full
chunk to an anonymous file in the process's temporary folder (:mod:`softfmu.tempdirs`; the file
has no name, so nothing is left behind however the process ends), and to the CSV when it is
given one (the CSV is written as the run goes: an interrupted or stopped run keeps its rows so
far).  :meth:`RowWriter.close` gives a :class:`RowFile`: the rows as a read-only memory map
(``array``, what the result objects hand out) and in blocks read from the file
(:meth:`RowFile.blocks`, :meth:`RowFile.take`), which keep the reader's memory bounded as well.
The values are the ones written, bit for bit.
"""

from __future__ import annotations

import mmap
import os
import tempfile
import time
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from . import tempdirs
from .errors import StoreError

CHUNK_BYTES = 1 << 20  # the writer's chunk
BLOCK_ROWS = 1 << 18  # rows per block of the chunked readers (metrics, thinning)


def csv_lines(block: np.ndarray) -> list[str]:
    """CSV lines of a block of rows: every value as the shortest repr that reads back exactly."""
    rep = float.__repr__
    return [",".join(map(rep, row)) + "\n" for row in block.tolist()]


class RowWriter:
    """Rows of ``width`` float64 values, appended in chunks to an anonymous file; ``on_block``
    (writing the CSV, say) is called with every chunk as it is written.  ``row()`` is the next
    row's slot: fill it in.  ``block_s``: the wall time spent in ``on_block`` so far [s]."""

    def __init__(self, width: int, on_block: Callable[[np.ndarray], None] | None = None) -> None:
        self.width = int(width)
        self.buf = np.empty((max(16, CHUNK_BYTES // (8 * max(1, self.width))), self.width))
        self.n_buf = 0
        self.n_rows = 0
        self._file: Any = None  # created when the first chunk is full (a short run stays in memory)
        self._on_block = on_block
        self.block_s = 0.0

    def row(self) -> np.ndarray:
        if self.n_buf == len(self.buf):
            self.flush()
        r = self.buf[self.n_buf]
        self.n_buf += 1
        return r

    def drop_last(self) -> None:
        """Forget the row last given by :meth:`row` (not filled in after all)."""
        assert self.n_buf > 0, "no unflushed row to drop"
        self.n_buf -= 1

    def flush(self) -> None:
        block = self.buf[: self.n_buf]
        if self.n_buf:
            if self._file is None:
                self._file = tempfile.TemporaryFile(prefix="rows-", dir=tempdirs.process_dir())
            self._file.write(block.tobytes())
            if self._on_block is not None:
                t0 = time.perf_counter()
                self._on_block(block)
                self.block_s += time.perf_counter() - t0
        self.n_rows += self.n_buf
        self.n_buf = 0

    def close(self) -> RowFile:
        if self._file is None:  # fewer rows than a chunk: they stay in memory (no file, no descriptor)
            if self._on_block is not None and self.n_buf:
                self._on_block(self.buf[: self.n_buf])
            return RowFile(None, self.n_buf, self.width, self.buf[: self.n_buf].copy())
        self.flush()
        self._file.flush()
        return RowFile(self._file, self.n_rows, self.width)

    def discard(self) -> None:
        if self._file is not None:
            self._file.close()


class RowFile:
    """(n_rows, width) float64 rows in an anonymous file (or, fewer than a chunk, in memory:
    ``data``): ``array`` a read-only memory map of them; ``blocks`` and ``take`` read them in
    bounded blocks."""

    def __init__(self, file: Any, n_rows: int, width: int, data: np.ndarray | None = None) -> None:
        self._file = file
        self.n_rows, self.width = int(n_rows), int(width)
        self._map: mmap.mmap | None = None
        self._array: np.ndarray | None = None
        if data is not None:
            data.flags.writeable = False
            self._array = data

    @property
    def array(self) -> np.ndarray:
        if self._array is None:
            if self.n_rows == 0 or self.width == 0:
                a = np.empty((self.n_rows, self.width))
            else:
                self._map = mmap.mmap(
                    self._file.fileno(), self.n_rows * self.width * 8, access=mmap.ACCESS_READ
                )
                a = np.frombuffer(self._map, dtype=np.float64).reshape(self.n_rows, self.width)
            a.flags.writeable = False
            self._array = a
        return self._array

    def read(self, start: int, stop: int) -> np.ndarray:
        """Rows start..stop-1, read from the file (not through the memory map)."""
        start, stop = max(0, start), min(self.n_rows, stop)
        if stop <= start:
            return np.empty((0, self.width))
        if self._file is None:
            return self.array[start:stop]
        size = (stop - start) * self.width * 8
        data = os.pread(self._file.fileno(), size, start * self.width * 8)
        if len(data) != size:
            raise StoreError(f"Recorded rows: read {len(data)} of {size} bytes.")
        return np.frombuffer(data, dtype=np.float64).reshape(stop - start, self.width)

    def blocks(self, rows: int = BLOCK_ROWS) -> Iterator[tuple[int, np.ndarray]]:
        """(first row, block) for consecutive blocks of at most ``rows`` rows."""
        for start in range(0, self.n_rows, rows):
            yield start, self.read(start, start + rows)

    def take(self, idx: np.ndarray, rows: int = BLOCK_ROWS) -> np.ndarray:
        """The rows at the ascending indices ``idx``, read block by block."""
        idx = np.asarray(idx, dtype=np.intp)
        out = np.empty((idx.size, self.width))
        pos = 0
        for start in range(0, self.n_rows, rows):
            stop = min(self.n_rows, start + rows)
            hi = int(np.searchsorted(idx, stop, side="left"))
            if hi > pos:
                out[pos:hi] = self.read(start, stop)[idx[pos:hi] - start]
                pos = hi
            if pos == idx.size:
                break
        return out


def thin_index(n: int, max_rows: int) -> np.ndarray:
    """Every ⌈n/max_rows⌉-th of n rows, the last one always kept."""
    stride = max(1, -(-n // max_rows))
    keep = np.arange(0, n, stride)
    if n and keep[-1] != n - 1:
        keep = np.append(keep, n - 1)
    return keep
