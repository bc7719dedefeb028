"""What the kernel cache (``~/.cache/softfmu``, :func:`.cachedir.cache_root`) holds, and pruning
it (``softfmu cache``).

Every entry is filed under a hash of the code that built it: a kernel set
(``<kind>-n<n>-<hash>``), a closed loop's kernels (``loop-…-<hash>-<tag>``), the runtime library
(``driver-<hash>``), the tests' builds (``tests/``, which prune themselves). A new version of
the code builds new entries and never reads the old ones again, so the cache grows by a few
hundred MB per version used (a 3D set of 16 segments alone is 50–140 MB). Nothing removes old
entries on its own: a running process of another checkout may still use them.  ``softfmu cache
--prune`` removes the entries of other code versions, each under its own lock (a process that
builds into an entry holds it; one that has already loaded a library keeps its copy).
"""

from __future__ import annotations

import shutil
import time
from dataclasses import dataclass
from pathlib import Path

from .cachedir import cache_root, locked

#: the folder of the tests' builds (tests/buildcache.py)
TESTS = "tests"


@dataclass(frozen=True)
class Entry:
    path: Path
    bytes: int
    current: bool  #: built by this code version (what this checkout loads)
    last_change: float  #: newest modification time of its files (s since the epoch)

    @property
    def tests(self) -> bool:
        """The tests' builds (``tests/``): never current, pruned by the tests themselves."""
        return self.path.name == TESTS


def current_tags() -> tuple[str, ...]:
    """The hashes this code files its entries under: the kernels', the loop kernels' extra tag,
    the runtime library's."""
    from ..sim.continuous_kernel import _file_hash
    from . import cache, driver

    return (cache.source_hash(), _file_hash(), driver.source_hash())


def _current(name: str, tags: tuple[str, ...]) -> bool:
    kernels, loop, runtime = tags
    if name.startswith("loop-"):
        return name.endswith(f"-{kernels}-{loop}")
    if name.startswith("driver-"):
        return name == f"driver-{runtime}"
    return name.endswith(f"-{kernels}")


def _size(path: Path) -> tuple[int, float]:
    total, newest = 0, path.stat().st_mtime
    for f in path.rglob("*"):
        try:
            st = f.lstat()
        except FileNotFoundError:  # removed meanwhile (another process's temporary file)
            continue
        total += st.st_size
        newest = max(newest, st.st_mtime)
    return total, newest


def entries(root: Path | None = None) -> list[Entry]:
    """Every entry of the cache (the tests' folder counted as one, never current), largest first."""
    root = root or cache_root()
    if not root.is_dir():
        return []
    tags = current_tags()
    out = []
    for p in root.iterdir():
        if p.is_dir():
            size, newest = _size(p)
            out.append(Entry(p, size, p.name != TESTS and _current(p.name, tags), newest))
    return sorted(out, key=lambda e: e.bytes, reverse=True)


def remove(entry: Entry) -> None:
    """Remove ``entry`` under its lock (a process building into it finishes first)."""
    with locked(entry.path):
        shutil.rmtree(entry.path, ignore_errors=True)
    entry.path.with_suffix(".lock").unlink(missing_ok=True)


def prune(everything: bool = False, older_than_days: float = 0.0, root: Path | None = None) -> list[Entry]:
    """Remove the entries of other code versions unchanged for ``older_than_days`` (the tests'
    builds prune themselves); with ``everything``, every entry.  The entries removed."""
    cutoff = time.time() - older_than_days * 86400.0

    def old(e: Entry) -> bool:
        return not e.current and not e.tests and e.last_change <= cutoff

    gone = [e for e in entries(root) if everything or old(e)]
    for e in gone:
        remove(e)
    return gone
