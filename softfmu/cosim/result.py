"""What a co-simulation run returns: :class:`CosimResult` (the recorded outputs on the
communication grid) and the FMUs' :class:`LogMessage` s."""

from __future__ import annotations

import csv
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import NotFoundError, SSPError
from ..fileio import atomic_path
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
    and one column per scalar with the same names; status ``"ok"`` or ``"diverged"``.
    ``parameters``: the values set, per component; ``messages``: the FMUs' log.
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
        self._col = {n: i for i, n in enumerate(self.names)}
        groups: dict[str, list[tuple[int, int]]] = {}
        for i, n in enumerate(self.names):
            base, k = split_index(n)
            groups.setdefault(base, []).append((1 if k is None else k, i))
        self._groups = {g: [i for _, i in sorted(v)] for g, v in groups.items()}

    @property
    def signals(self) -> dict[str, np.ndarray]:
        """``component.variable`` → (N+1, n) array of its scalars in index order."""
        return {g: self.data[:, idx] for g, idx in self._groups.items()}

    def __getitem__(self, name: str) -> np.ndarray:
        if name in self._groups:
            return self.data[:, self._groups[name]]
        if name in self._col:
            return self.data[:, self._col[name]]
        raise NotFoundError(
            f"There is no recorded signal {name!r}; the signals are {', '.join(self._groups)}."
        )

    def __contains__(self, name: str) -> bool:
        return name in self._groups or name in self._col

    def columns(self) -> list[str]:
        return ["time", *self.names]

    def table(self) -> np.ndarray:
        return np.column_stack([self.t, self.data])

    def to_csv(self, path: str | Path, progress: Callable[[float], None] | None = None) -> Path:
        """Write atomically; values as the shortest repr that reads back exactly.  ``progress``
        is called with the fraction written (a long run's CSV takes seconds)."""
        path = Path(path)
        table = self.table()
        chunk = 20_000
        with atomic_path(path) as tmp, tmp.open("w", newline="", encoding="utf-8") as fh:
            fh.write(",".join(self.columns()) + "\n")
            rep = float.__repr__
            for start in range(0, len(table), chunk):
                fh.writelines(",".join(map(rep, row)) + "\n" for row in table[start : start + chunk].tolist())
                if progress is not None:
                    progress(min(1.0, (start + chunk) / len(table)))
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
