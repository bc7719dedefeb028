"""What a co-simulation run returns: :class:`CosimResult` (the recorded outputs on the
communication grid) and the FMUs' :class:`LogMessage` s."""

from __future__ import annotations

import csv
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import NotFoundError, SSPError
from ..fileio import atomic_path
from ..recording import BLOCK_ROWS, RowFile, csv_lines, thin_index
from ..variables import split_index


@dataclass(frozen=True)
class LogMessage:
    instance: str
    status: str
    category: str
    message: str

    def __str__(self) -> str:
        return f"[{self.instance}] {self.status}: {self.message}"


# -- the result -----------------------------------------------------------------------------
class CosimResult:
    """t (N+1,); ``names`` the recorded scalars ``component.variable``; ``data`` (N+1, len(names)).

    Like :class:`softfmu.sim.closed_loop.ClosedLoopResult`: ``res["plant.q"]`` is the (N+1, n)
    array of ``plant.q[1..n]``, ``res["plant.q[3]"]`` one column; ``to_csv`` writes ``time``
    and one column per scalar with the same names; status ``"ok"``, ``"diverged"`` or
    ``"interrupted"``.  ``parameters``: the values set, per component; ``messages``: the FMUs' log.

    A result of :func:`~softfmu.cosim.run_ssp` keeps its rows on disk (:mod:`softfmu.recording`):
    ``t``, ``data`` and the signals are read-only memory maps of them, and :meth:`blocks`,
    :meth:`thinned` and :meth:`to_csv` read them in bounded blocks.
    """

    def __init__(
        self,
        t: np.ndarray,
        names: Sequence[str],
        data: np.ndarray,
        status: str = "ok",
        message: str = "",
        info: dict[str, Any] | None = None,
        messages: list[LogMessage] | None = None,
        parameters: dict[str, dict[str, Any]] | None = None,
    ) -> None:
        self.t = np.asarray(t, dtype=float)
        self.names = list(names)
        self.data = np.asarray(data, dtype=float).reshape(len(self.t), len(self.names))
        self.status, self.message = status, message
        self.info = info or {}
        self.messages = messages or []
        self.parameters = parameters or {}
        self.rows: RowFile | None = None  # the rows on disk (time first), when recorded there
        self._col = {n: i for i, n in enumerate(self.names)}
        groups: dict[str, list[tuple[int, int]]] = {}
        for i, n in enumerate(self.names):
            base, k = split_index(n)
            groups.setdefault(base, []).append((1 if k is None else k, i))
        self._groups = {g: [i for _, i in sorted(v)] for g, v in groups.items()}

    @classmethod
    def recorded(
        cls,
        rows: RowFile,
        names: Sequence[str],
        status: str = "ok",
        message: str = "",
        info: dict[str, Any] | None = None,
        messages: list[LogMessage] | None = None,
        parameters: dict[str, dict[str, Any]] | None = None,
    ) -> CosimResult:
        """A result over rows on disk: column 0 the time, then one column per name."""
        table = rows.array
        res = cls(table[:, 0], names, table[:, 1:], status, message, info, messages, parameters)
        res.rows = rows
        return res

    def _cols(self, name: str) -> list[int] | slice:
        idx = self._groups[name] if name in self._groups else [self._col[name]]
        if idx == list(range(idx[0], idx[-1] + 1)):
            return slice(idx[0], idx[-1] + 1)  # a view, not a copy
        return idx

    @property
    def signals(self) -> dict[str, np.ndarray]:
        """``component.variable`` → (N+1, n) array of its scalars in index order."""
        return {g: self.data[:, self._cols(g)] for g in self._groups}

    def __getitem__(self, name: str) -> np.ndarray:
        if name in self._groups:
            return self.data[:, self._cols(name)]
        if name in self._col:
            return self.data[:, self._col[name]]
        raise NotFoundError(
            f"There is no recorded signal {name!r}; the signals are {', '.join(self._groups)}."
        )

    def __contains__(self, name: str) -> bool:
        return name in self._groups or name in self._col

    def __len__(self) -> int:
        return len(self.t)

    def columns(self) -> list[str]:
        return ["time", *self.names]

    def table(self) -> np.ndarray:
        return np.column_stack([self.t, self.data])

    def _table_blocks(self, rows: int = BLOCK_ROWS) -> Iterator[tuple[int, np.ndarray]]:
        """(first row, block of the table: time, then the data) in bounded blocks."""
        if self.rows is not None:
            yield from self.rows.blocks(rows)
            return
        for start in range(0, len(self.t), rows):
            sl = slice(start, start + rows)
            yield start, np.column_stack([self.t[sl], self.data[sl]])

    def blocks(
        self, names: Sequence[str], rows: int = BLOCK_ROWS
    ) -> Iterator[tuple[np.ndarray, dict[str, np.ndarray]]]:
        """(t, {name: values}) for consecutive blocks of at most ``rows`` rows, read from disk
        block by block (the memory a reader needs does not grow with the run)."""
        cols = {n: self._cols(n) for n in names}
        if self.rows is None:
            for start in range(0, len(self.t), rows):
                sl = slice(start, start + rows)
                yield self.t[sl], {n: self.data[sl, c] for n, c in cols.items()}
            return
        for _, block in self.rows.blocks(rows):
            data = block[:, 1:]
            yield block[:, 0], {n: data[:, c] for n, c in cols.items()}

    def thinned(self, max_rows: int) -> CosimResult:
        """This result, or (if it has more than ``max_rows`` rows) every ⌈N/max_rows⌉-th row
        and the last, in memory (for figures of very long runs)."""
        if len(self.t) <= max_rows:
            return self
        keep = thin_index(len(self.t), max_rows)
        if self.rows is not None:
            table = self.rows.take(keep)
            t, data = table[:, 0], table[:, 1:]
        else:
            t, data = self.t[keep], self.data[keep]
        info = {**self.info, "thinned_from": len(self.t)}
        return CosimResult(
            t, self.names, data, self.status, self.message, info, self.messages, self.parameters
        )

    def to_csv(self, path: str | Path, progress: Callable[[float], None] | None = None) -> Path:
        """Write atomically; values as the shortest repr that reads back exactly.  ``progress``
        is called with the fraction written (a long run's CSV takes seconds)."""
        path = Path(path)
        n = max(1, len(self.t))
        with atomic_path(path) as tmp, tmp.open("w", newline="", encoding="utf-8") as fh:
            fh.write(",".join(self.columns()) + "\n")
            for start, block in self._table_blocks(20_000):
                fh.writelines(csv_lines(block))
                if progress is not None:
                    progress(min(1.0, (start + len(block)) / n))
        return path

    @classmethod
    def from_csv(cls, path: str | Path) -> CosimResult:
        """A result read back from :meth:`to_csv` (or ClosedLoopResult.to_csv) output."""
        path = Path(path)
        with path.open(newline="", encoding="utf-8") as fh:
            header = next(csv.reader(fh))
        if not header or header[0] != "time":
            raise SSPError(f"{path}: Not a results CSV (first column must be 'time').")
        table = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
        return cls(table[:, 0], header[1:], table[:, 1:], info={"csv": str(path)})
