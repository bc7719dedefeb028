"""Durable results: the SQLite run index and one compressed time-series file per run.

Only the coordinating process writes (one writer, no locking between workers).  A finished
run's series is written first (temporary file, fsync, rename into place), then its row is
committed in one transaction (WAL journal, synchronous=FULL): a crash at any point leaves
either the complete run or no trace of it, and a run without a row is simply run again.

Table ``runs``: ``idx`` (the run index, primary key: a run is never stored twice), ``status``
(``ok``, ``diverged``, ``error``: the run raised, ``crashed``: its process died or timed
out), ``params`` (JSON: the varied values), ``metrics`` (JSON), ``message`` (the reason of a
non-ok status), ``series`` (file name under ``series/``), timings (``wall_s`` as seen by the
worker, ``sim_s`` the stepping loop, ``overhead_s`` = wall − sim: process start, imports, FMU
load), ``attempts``, ``worker``, ``finished`` (UTC).  Table ``meta``: the campaign's
fingerprint and definition.
"""

from __future__ import annotations

import io
import json
import math
import shutil
import sqlite3
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import fileio
from ..errors import ParameterError

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS runs (
    idx INTEGER PRIMARY KEY,
    status TEXT NOT NULL,
    params TEXT NOT NULL,
    metrics TEXT,
    message TEXT NOT NULL DEFAULT '',
    series TEXT,
    wall_s REAL,
    sim_s REAL,
    overhead_s REAL,
    timings TEXT,
    attempts INTEGER NOT NULL DEFAULT 1,
    worker TEXT,
    finished TEXT NOT NULL
);
"""
FINAL = ("ok", "diverged", "error", "crashed")


@dataclass
class RunRecord:
    idx: int
    status: str
    params: dict[str, Any]
    metrics: dict[str, Any] | None
    message: str
    series: str | None
    wall_s: float | None
    sim_s: float | None
    overhead_s: float | None
    timings: dict[str, Any]
    attempts: int
    worker: str
    finished: str


def _json(obj: Any) -> str:
    def fix(v: Any) -> Any:
        if isinstance(v, float) and not math.isfinite(v):
            return repr(v)  # 'nan', 'inf': JSON has none; read back by _unjson
        if isinstance(v, dict):
            return {k: fix(x) for k, x in v.items()}
        if isinstance(v, list | tuple):
            return [fix(x) for x in v]
        if isinstance(v, np.generic):
            return fix(v.item())
        return v

    return json.dumps(fix(obj), sort_keys=True)


def _unjson(text: str | None) -> Any:
    if text is None:
        return None

    def fix(v: Any) -> Any:
        if isinstance(v, str) and v in ("nan", "inf", "-inf"):
            return float(v)
        if isinstance(v, dict):
            return {k: fix(x) for k, x in v.items()}
        if isinstance(v, list):
            return [fix(x) for x in v]
        return v

    return fix(json.loads(text))


def write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` durably: absent, old or complete even after a power cut."""
    fileio.write_atomic(path, data, durable=True)


class Store:
    """A campaign folder: ``runs.sqlite`` and ``series/run_NNNNNN.npz``."""

    def __init__(self, folder: str | Path) -> None:
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        (self.folder / "series").mkdir(exist_ok=True)
        self.db = sqlite3.connect(self.folder / "runs.sqlite", timeout=60.0, isolation_level=None)
        self.db.execute("PRAGMA journal_mode=WAL")
        self.db.execute("PRAGMA synchronous=FULL")
        self.db.executescript(_SCHEMA)

    def close(self) -> None:
        self.db.close()

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- the campaign's identity ----------------------------------------------------------
    def meta(self, key: str) -> str | None:
        row = self.db.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return None if row is None else str(row[0])

    def set_meta(self, key: str, value: str) -> None:
        self.db.execute("BEGIN IMMEDIATE")
        self.db.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)", (key, value))
        self.db.execute("COMMIT")

    def bind(self, fingerprint: str, definition: dict[str, Any], force: bool = False) -> None:
        """Tie the folder to one campaign definition; a different one is refused (its runs
        would mix with these).  ``force`` starts over: it deletes the stored runs, their
        series and the FMUs they ran on (``system/``), whatever the definition."""
        old = self.meta("fingerprint")
        if old is not None and old != fingerprint and not force:
            raise ParameterError(
                f"{self.folder} holds the runs of another campaign definition (fingerprint {old}, "
                f"this one {fingerprint}): use another --out folder, or --restart to discard them"
            )
        if force:
            self.db.execute("DELETE FROM runs")
            for f in (self.folder / "series").glob("*.npz"):
                f.unlink()
            shutil.rmtree(self.folder / "system", ignore_errors=True)
        self.db.execute("BEGIN IMMEDIATE")
        self.db.execute("INSERT OR REPLACE INTO meta VALUES ('fingerprint', ?)", (fingerprint,))
        self.db.execute("INSERT OR REPLACE INTO meta VALUES ('definition', ?)", (_json(definition),))
        self.db.execute("COMMIT")

    # -- runs -----------------------------------------------------------------------------
    def done(self) -> dict[int, str]:
        """Stored runs: index → status."""
        return {int(i): str(s) for i, s in self.db.execute("SELECT idx, status FROM runs")}

    def put(self, result: dict[str, Any], attempts: int = 1) -> None:
        """Store one finished run: its series file (atomically), then its row (one commit)."""
        idx = int(result["index"])
        series_name = None
        if result.get("series"):
            series_name = "run_nominal.npz" if idx < 0 else f"run_{idx:06d}.npz"
            write_atomic(self.folder / "series" / series_name, result["series"])
        t = dict(result.get("timings", {}))
        wall, sim = t.get("wall_s"), t.get("sim_s")
        over = wall - sim if wall is not None and sim is not None else None
        row = (
            idx,
            result["status"],
            _json(result.get("params", {})),
            _json(result["metrics"]) if result.get("metrics") is not None else None,
            str(result.get("message", "")),
            series_name,
            wall,
            sim,
            over,
            _json(t),
            attempts,
            str(result.get("worker", "")),
            time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        )
        self.db.execute("BEGIN IMMEDIATE")
        self.db.execute("INSERT OR REPLACE INTO runs VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?)", row)
        self.db.execute("COMMIT")

    def forget(self, statuses: tuple[str, ...]) -> int:
        """Delete the runs of these statuses (to run them again); their count."""
        q = ",".join("?" * len(statuses))
        self.db.execute("BEGIN IMMEDIATE")
        n = self.db.execute(f"DELETE FROM runs WHERE status IN ({q})", statuses).rowcount
        self.db.execute("COMMIT")
        return int(n)

    def records(self) -> Iterator[RunRecord]:
        cur = self.db.execute(
            "SELECT idx, status, params, metrics, message, series, wall_s, sim_s, overhead_s, timings, "
            "attempts, worker, finished FROM runs ORDER BY idx"
        )
        for r in cur:
            yield RunRecord(
                int(r[0]),
                r[1],
                _unjson(r[2]),
                _unjson(r[3]),
                r[4],
                r[5],
                r[6],
                r[7],
                r[8],
                _unjson(r[9]) or {},
                int(r[10]),
                r[11] or "",
                r[12],
            )

    def series(self, rec: RunRecord) -> dict[str, np.ndarray] | None:
        if not rec.series:
            return None
        path = self.folder / "series" / rec.series
        if not path.exists():
            return None
        with np.load(path) as z:
            return {k: z[k] for k in z.files}


# -- time series -------------------------------------------------------------------------------
def pack_series(res: Any, max_samples: int = 1000, signals: tuple[str, ...] | None = None) -> bytes:
    """A run's time series as a compressed .npz: ``time`` and one array per signal
    ``component.variable`` (rows: samples), every ⌈N/max_samples⌉-th sample (the last one
    always kept), float32; plus ``e_rms``, the RMS over channels of q_d − q_true at every
    kept sample, from the full-rate data (float64)."""
    t = np.asarray(res.t)
    n = t.size
    stride = max(1, math.ceil(n / max_samples))
    keep = np.arange(0, n, stride)
    if n and keep[-1] != n - 1:
        keep = np.append(keep, n - 1)
    arrays: dict[str, np.ndarray] = {"time": t[keep]}
    for name, v in res.signals.items():
        if signals is None or name in signals:
            arrays[name] = np.asarray(v)[keep].astype(np.float32)
    if "reference.q_d" in res.signals and "plant.q_true" in res.signals:
        qd = np.asarray(res.signals["reference.q_d"])
        e = qd - np.asarray(res.signals["plant.q_true"])[:, : qd.shape[1]]
        arrays["e_rms"] = np.sqrt(np.mean(e**2, axis=1))[keep]
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)  # type: ignore[arg-type]
    return buf.getvalue()
