"""The kernel cache's folder: where it is, the compiler that fills it, and its file lock.

Shared by the model kernels (:mod:`.cache`), the runtime's C library (:mod:`.driver`) and the
native FMUs' object files (:mod:`softfmu.native.build`).
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import shutil
from collections.abc import Iterator
from pathlib import Path


def cache_root() -> Path:
    """``$SOFTFMU_CACHE``, default ``~/.cache/softfmu``."""
    return Path(os.environ.get("SOFTFMU_CACHE", Path.home() / ".cache" / "softfmu"))


def compiler() -> str | None:
    """``$CC``, else gcc, else cc on the PATH; None without one."""
    return os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")


@contextlib.contextmanager
def locked(path: Path) -> Iterator[None]:
    """Hold the exclusive lock ``path.lock`` (creating ``path``'s parent): one process at a time
    builds into the folder."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path.with_suffix(".lock"), "w", encoding="utf-8") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)
