"""Temporary folders that never outlive their process.

Every temporary folder softfmu makes (unpacked FMUs and SSPs, a campaign run's job files) is
created under one folder per process, ``$TMPDIR/softfmu-<pid>-<start>`` (``start``: the
process's start time in clock ticks since boot, so a reused PID is not mistaken for the
owner).  It is removed when the process exits normally, on an error, on Ctrl-C and on SIGTERM
(the ``softfmu`` command turns SIGTERM into an orderly exit).  What a process killed outright
(kill -9, a crash, ``os._exit``) leaves behind is removed by :func:`sweep`, which every
``softfmu`` command calls at start: a ``softfmu-<pid>-<start>`` folder whose process is gone.

Campaign runs execute in child processes that end with ``os._exit`` (pythonfmu's exit-time
crashes); their parent points their ``TMPDIR`` into a folder of its own and removes it when the
child is done, so a child leaves nothing either.
"""

from __future__ import annotations

import atexit
import os
import re
import shutil
import tempfile
from pathlib import Path

PREFIX = "softfmu-"
_NAME = re.compile(r"^softfmu-(\d+)-(\d+)$")
_MINE: Path | None = None
_OWNER: int | None = None


def _start_ticks(pid: int) -> int | None:
    """The running process's start time (clock ticks since boot; /proc/<pid>/stat field 22), or
    None when there is no such process or it is a zombie."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text(encoding="ascii", errors="replace")
    except OSError:
        return None
    fields = stat[stat.rfind(")") + 2 :].split()  # after "pid (comm) "
    if not fields or fields[0] in ("Z", "X"):  # a zombie (nobody reaped it) or dead: gone
        return None
    try:
        return int(fields[19])
    except (IndexError, ValueError):
        return None


def process_dir() -> Path:
    """This process's temporary folder (created on first use, removed at exit)."""
    global _MINE, _OWNER
    pid = os.getpid()
    if _MINE is None or _OWNER != pid:  # first use, or a forked child: a folder of its own
        path = Path(tempfile.gettempdir()) / f"{PREFIX}{pid}-{_start_ticks(pid) or 0}"
        path.mkdir(mode=0o700, exist_ok=True)
        _MINE, _OWNER = path, pid
        atexit.register(_cleanup, path, pid)
    return _MINE


def mkdtemp(prefix: str) -> str:
    """A new temporary folder inside :func:`process_dir`."""
    return tempfile.mkdtemp(prefix=prefix, dir=process_dir())


def _cleanup(path: Path, pid: int) -> None:
    if os.getpid() == pid:
        shutil.rmtree(path, ignore_errors=True)


def sweep(root: str | Path | None = None) -> list[Path]:
    """Remove the folders of softfmu processes that no longer run; the folders removed."""
    base = Path(root or tempfile.gettempdir())
    removed = []
    try:
        entries = list(base.iterdir())
    except OSError:
        return []
    for p in entries:
        m = _NAME.match(p.name)
        if not m or not p.is_dir():
            continue
        pid, start = int(m.group(1)), int(m.group(2))
        alive = _start_ticks(pid)
        if alive is not None and (start == 0 or alive == start):
            continue
        try:
            if p.stat().st_uid != os.getuid():
                continue
        except OSError:
            continue
        shutil.rmtree(p, ignore_errors=True)
        if not p.exists():
            removed.append(p)
    return removed
