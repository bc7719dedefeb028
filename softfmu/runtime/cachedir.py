"""The kernel cache's folder: where it is, the compiler that fills it, its file lock, and the
notice each build into it gives.

Shared by the model kernels (:mod:`.cache`), the runtime's C library (:mod:`.driver`) and the
native FMUs' object files (:mod:`softfmu.native.build`).
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import shutil
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

#: where :func:`notice` writes; None: standard error (the tests route it past pytest's capture)
notice_hook: Callable[[str], None] | None = None


def notice(what: str) -> None:
    """Say that a build into the cache starts (a first use on new code can take minutes; later
    uses load what it leaves): one line ``softfmu: WHAT`` on standard error."""
    if notice_hook is not None:
        notice_hook(what)
    else:
        print(f"softfmu: {what}", file=sys.stderr, flush=True)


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
