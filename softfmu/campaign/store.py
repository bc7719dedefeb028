"""Durable results: the SQLite run index and one compressed time-series file per run.

Only the coordinating process writes (its workers never touch the folder), and one process at
a time: campaign commands hold the folder's lock (:mod:`.lock`).  A finished run's series is
written first (temporary file, fsync, rename into place), then its row, with the series'
SHA-256, is committed in one transaction (WAL journal, synchronous=FULL): a crash at any point
leaves either the complete run or no trace of it, and a run without a row is simply run again.
:meth:`Store.verify` checks every stored series against its checksum (resume, report and
``--retry-failed`` call it): a damaged or missing series loses its row, so the run runs again.

Table ``runs``: ``idx`` (the run index, primary key: a run is never stored twice), ``status``
(``ok``, ``diverged``, ``error``: the run raised, ``crashed``: its process died or timed
out), ``params`` (JSON: the varied values), ``metrics`` (JSON), ``message`` (the reason of a
non-ok status), ``series`` (file name under ``series/``), timings (``wall_s`` as seen by the
worker, ``sim_s`` the stepping loop, ``overhead_s`` = wall − sim: process start, imports, FMU
load), ``attempts``, ``worker``, ``finished`` (UTC), ``sha256`` (of the series file).  Table
``meta``: the campaign's fingerprint and definition.
"""

from __future__ import annotations

import hashlib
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
from ..errors import ParameterError, StoreError
from ..recording import thin_index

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
    finished TEXT NOT NULL,
    sha256 TEXT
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
    try:
        fileio.write_atomic(path, data, durable=True)
    except OSError as exc:  # a full disk, a read-only folder: the temporary file is gone
        raise StoreError(f"Cannot write {path} ({exc.strerror or exc}).") from None


class Store:
    """A campaign folder: ``runs.sqlite`` and ``series/run_NNNNNN.npz``."""

    def __init__(self, folder: str | Path, fresh: bool = False) -> None:
        """``fresh``: a damaged ``runs.sqlite`` is replaced by an empty one (``--restart``)
        instead of refused."""
        self.folder = Path(folder)
        db = self.folder / "runs.sqlite"
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            (self.folder / "series").mkdir(exist_ok=True)
            try:
                self.db = self._open(db)
            except sqlite3.OperationalError as exc:  # read-only, locked, cannot open: not damage
                raise StoreError(f"{db}: Cannot open the campaign index for writing ({exc}).") from None
            except sqlite3.DatabaseError:
                if not fresh:
                    raise
                for suffix in ("", "-wal", "-shm"):
                    db.with_name(db.name + suffix).unlink(missing_ok=True)
                self.db = self._open(db)
        except StoreError:
            raise
        except sqlite3.DatabaseError as exc:
            raise StoreError(
                f"{db} is damaged or not a campaign index ({exc}); use --restart to start over "
                "(its runs are lost) or restore it from a copy."
            ) from None
        except OSError as exc:
            why = exc.strerror or exc
            raise StoreError(f"{self.folder}: Cannot write the campaign folder ({why}).") from None

    @staticmethod
    def _open(path: Path) -> sqlite3.Connection:
        db = sqlite3.connect(path, timeout=60.0, isolation_level=None)
        try:
            db.execute("PRAGMA journal_mode=WAL")
            db.execute("PRAGMA synchronous=FULL")
            db.executescript(_SCHEMA)
            cols = {r[1] for r in db.execute("PRAGMA table_info(runs)")}
            if "sha256" not in cols:  # a folder written before series were checksummed
                db.execute("ALTER TABLE runs ADD COLUMN sha256 TEXT")
        except BaseException:
            db.close()
            raise
        return db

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
                f"this one {fingerprint}): use another --out folder, or --restart to discard them."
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
        series_name = digest = None
        if result.get("series"):
            series_name = series_file(idx)
            write_atomic(self.folder / "series" / series_name, result["series"])
            digest = hashlib.sha256(result["series"]).hexdigest()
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
            digest,
        )
        self.db.execute("BEGIN IMMEDIATE")
        self.db.execute("INSERT OR REPLACE INTO runs VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?,?)", row)
        self.db.execute("COMMIT")

    def forget(self, statuses: tuple[str, ...]) -> int:
        """Delete the runs of these statuses (to run them again); their count."""
        q = ",".join("?" * len(statuses))
        self.db.execute("BEGIN IMMEDIATE")
        n = self.db.execute(f"DELETE FROM runs WHERE status IN ({q})", statuses).rowcount
        self.db.execute("COMMIT")
        return int(n)

    def verify(self) -> list[str]:
        """Check every stored run's series file against its checksum; a missing or damaged one
        loses its row (the run is then run again) and is named in the returned messages.  A
        row from before checksums were kept is checked by reading its file, then given one."""
        for tmp in (self.folder / "series").glob(".*.tmp"):  # a killed writer's (the folder is locked)
            tmp.unlink(missing_ok=True)
        problems: list[tuple[int, str]] = []
        fill: list[tuple[str, int]] = []
        rows = self.db.execute("SELECT idx, series, sha256 FROM runs WHERE series IS NOT NULL").fetchall()
        for idx, name, digest in rows:
            path = self.folder / "series" / name
            try:
                data = path.read_bytes()
            except FileNotFoundError:
                problems.append((idx, f"its series file series/{name} is missing"))
                continue
            except OSError as exc:
                problems.append((idx, f"its series file series/{name} cannot be read ({exc.strerror})"))
                continue
            actual = hashlib.sha256(data).hexdigest()
            if digest is None:
                try:
                    with np.load(io.BytesIO(data)) as z:
                        for k in z.files:
                            z[k]
                except Exception as exc:
                    problems.append((idx, f"its series file series/{name} is damaged ({exc})"))
                    continue
                fill.append((actual, idx))
            elif actual != digest:
                problems.append((idx, f"its series file series/{name} is damaged (checksum mismatch)"))
        if fill:
            self.db.execute("BEGIN IMMEDIATE")
            self.db.executemany("UPDATE runs SET sha256 = ? WHERE idx = ?", fill)
            self.db.execute("COMMIT")
        if problems:
            self.db.execute("BEGIN IMMEDIATE")
            self.db.executemany("DELETE FROM runs WHERE idx = ?", [(i,) for i, _ in problems])
            n = int(self.meta("rerun_damaged") or 0) + len(problems)
            self.db.execute("INSERT OR REPLACE INTO meta VALUES ('rerun_damaged', ?)", (str(n),))
            self.db.execute("COMMIT")
            for i, _ in problems:
                (self.folder / "series" / series_file(i)).unlink(missing_ok=True)
        return [f"{run_name(i)}: {why}; it will run again" for i, why in problems]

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
        try:
            with np.load(path) as z:
                return {k: z[k] for k in z.files}
        except Exception as exc:  # damaged after verify(): name the run, never a raw zip error
            where = f"{self.folder}: {run_name(rec.idx)}: series/{rec.series}"
            raise StoreError(f"{where} is damaged ({exc}).") from None


def series_file(idx: int) -> str:
    return "run_nominal.npz" if idx < 0 else f"run_{idx:06d}.npz"


def run_name(idx: int) -> str:
    return "the nominal run" if idx < 0 else f"run {idx}"


# -- time series -------------------------------------------------------------------------------
def pack_series(res: Any, max_samples: int = 1000, signals: tuple[str, ...] | None = None) -> bytes:
    """A run's time series as a compressed .npz: ``time`` and one array per signal
    ``component.variable`` (rows: samples), every ⌈N/max_samples⌉-th sample (the last one
    always kept), float32; plus ``e_rms``, the RMS over channels of q_d − q_true at every
    kept sample, from the full-rate data (float64)."""
    n = len(res.t)
    keep = thin_index(n, max_samples)  # only these rows are read (a long run's stay on disk)
    arrays: dict[str, np.ndarray] = {"time": np.asarray(res.t)[keep]}
    sig = res.signals
    for name, v in sig.items():
        if signals is None or name in signals:
            arrays[name] = np.asarray(v)[keep].astype(np.float32)
    if "reference.q_d" in sig and "plant.q_true" in sig:
        qd = np.asarray(sig["reference.q_d"])[keep]
        e = qd - np.asarray(sig["plant.q_true"])[keep][:, : qd.shape[1]]
        arrays["e_rms"] = np.sqrt(np.mean(e**2, axis=1))
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)  # type: ignore[arg-type]
    return buf.getvalue()
