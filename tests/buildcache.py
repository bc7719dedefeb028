"""The tests' builds (FMUs, native twins, SSP systems), kept between test runs.

A build is filed under ``$SOFTFMU_CACHE/tests/<name>-<key>/`` (default ``~/.cache/softfmu``,
beside the compiled kernels), where ``key`` hashes everything the build reads: every file of the
imported ``softfmu`` package (Python, C, data), the tests' build definitions (``conftest.py``,
this file), the versions of Python and of the packages the builds use, and the C compiler. A
change to any of them gives a new key, hence a fresh build; an unchanged checkout reuses the
last one (the FMUs alone take ~45 s of CPU to build).

Concurrency, between the xdist workers of a run and between runs of other checkouts sharing
the cache: one process builds an entry, under its file lock, while the others wait for it; a
marker file written last says the entry is complete (an interrupted build is removed and redone
by the next process). Each process holds a shared lock on every entry it uses until it exits;
entries nobody holds, other than the current ones, are removed once unused for a day or when
more than ``KEEP`` entries exist (oldest first), so the cache does not grow without bound.
"""

from __future__ import annotations

import fcntl
import functools
import hashlib
import json
import shutil
import subprocess
import sys
import time
from collections.abc import Callable
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import IO

import softfmu
from softfmu.runtime.cachedir import cache_root, compiler, locked, notice

HERE = Path(__file__).resolve().parent
#: the packages whose code ends up in, or makes, the built files
PACKAGES = ("pythonfmu", "fmpy", "casadi", "numpy", "scipy", "lxml")
#: at most this many entries are kept (4 per key, ~16 MB together); unused ones go after MAX_AGE
KEEP = 40
MAX_AGE = 24 * 3600.0
_IN_USE: list[IO[str]] = []  # the shared locks this process holds (released when it exits)


@functools.cache
def source_key() -> str:
    """Hash of everything a test build depends on (computed once per process)."""
    h = hashlib.sha256()
    pkg = Path(softfmu.__file__).resolve().parent
    for f in sorted(p for p in pkg.rglob("*") if p.is_file() and "__pycache__" not in p.parts):
        h.update(str(f.relative_to(pkg)).encode())
        h.update(f.read_bytes())
    for f in (HERE / "conftest.py", HERE / "buildcache.py"):
        h.update(f.read_bytes())
    h.update(sys.version.encode())
    for name in PACKAGES:
        try:
            h.update(f"{name}=={version(name)}".encode())
        except PackageNotFoundError:
            h.update(f"{name} absent".encode())
    cc = compiler()
    if cc is not None:
        proc = subprocess.run([cc, "--version"], capture_output=True, text=True)
        h.update(f"{cc}\n{proc.stdout}".encode())
    return h.hexdigest()[:16]


def _use(entry: Path) -> None:
    """Hold a shared lock on ``entry`` for the rest of this process (taken under the cache's
    lock, so a prune never removes an entry in use)."""
    fh = open(entry.with_suffix(".use"), "w", encoding="utf-8")  # noqa: SIM115 - held until exit
    fcntl.flock(fh, fcntl.LOCK_SH)
    _IN_USE.append(fh)


def _prune(root: Path, keep: set[str]) -> None:
    """Remove the entries nobody holds that are too old or too many (oldest first)."""
    entries = sorted(root.glob("*.json"), key=lambda p: p.stat().st_mtime, reverse=True)
    now = time.time()
    for rank, marker in enumerate(entries):
        entry = marker.with_suffix("")
        if entry.name in keep or (rank < KEEP and now - marker.stat().st_mtime < MAX_AGE):
            continue
        with open(entry.with_suffix(".use"), "w", encoding="utf-8") as fh:
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                continue  # in use by a running test session
            shutil.rmtree(entry, ignore_errors=True)
            for suffix in (".json", ".lock", ".use"):
                entry.with_suffix(suffix).unlink(missing_ok=True)


def cached_build(name: str, build: Callable[[Path], list[Path]]) -> list[Path]:
    """``build(folder)``'s paths, from the cache when an entry of this name and key exists;
    otherwise built into it first (by one process at a time)."""
    root = cache_root() / "tests"
    entry = root / f"{name}-{source_key()}"
    marker = entry.with_suffix(".json")
    with locked(root / "cache"):  # the whole cache: taking an entry into use, pruning
        root.mkdir(parents=True, exist_ok=True)
        _use(entry)
        _prune(root, {e.with_suffix("").name for e in map(Path, (fh.name for fh in _IN_USE))})
    with locked(entry):  # this entry: one process builds it, the others wait for it
        if not marker.exists():
            shutil.rmtree(entry, ignore_errors=True)  # what an interrupted build left
            entry.mkdir()
            notice(f"building the tests' {name} into {entry} (once for this code; later runs reuse it) ...")
            t0 = time.monotonic()
            paths = [str(p.relative_to(entry)) for p in build(entry)]
            notice(f"built the tests' {name} in {time.monotonic() - t0:.0f} s")
            marker.write_text(json.dumps(paths), encoding="utf-8")
        marker.touch()  # last used (the prune's age)
    return [entry / p for p in json.loads(marker.read_text(encoding="utf-8"))]
