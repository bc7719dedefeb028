"""One writer per campaign folder: an exclusive lock held for a whole campaign command.

The lock is ``fcntl.flock`` on ``<folder>/.lock``, a file that also records its holder (PID,
host, start time).  The kernel drops a flock when its process dies, however it dies (kill -9
included), so a lock left behind never blocks anyone: the next process takes it and says
whose it was.  A second live process is refused with the holder's PID and start time.

Nested use in one process (the engine, then the report it writes) shares one lock.  The lock
is advisory and local: on a network file system without flock support two machines could
still both write; run a campaign's coordinator on one machine (its Dask workers never write
the folder).
"""

from __future__ import annotations

import fcntl
import json
import os
import socket
import sys
import time
from pathlib import Path
from typing import Any

from ..errors import CampaignLocked

LOCK_NAME = ".lock"


_HELD: dict[Path, list[Any]] = {}  # folder -> [file object, depth]


def _describe(info: dict[str, Any]) -> str:
    started = info.get("started")
    when = time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime(started)) if started else "an unknown time"
    return f"PID {info.get('pid', '?')} on {info.get('host', '?')}, started {when}"


def _read(fh: Any) -> dict[str, Any]:
    fh.seek(0)
    try:
        out = json.loads(fh.read() or "{}")
    except ValueError:
        return {}
    return out if isinstance(out, dict) else {}


class FolderLock:
    """``with FolderLock(folder):`` — the campaign folder's exclusive lock (see module doc)."""

    def __init__(self, folder: str | Path, command: str = "softfmu campaign") -> None:
        self.folder = Path(folder).resolve()
        self.command = command
        self.previous: dict[str, Any] = {}  # the stale holder's record, when taken over

    def __enter__(self) -> FolderLock:
        held = _HELD.get(self.folder)
        if held is not None:
            held[1] += 1
            return self
        path = self.folder / LOCK_NAME
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            fh = open(path, "a+", encoding="utf-8")  # noqa: SIM115 - held until __exit__
        except OSError as exc:
            raise CampaignLocked(f"{self.folder}: Cannot open its lock file ({exc.strerror}).") from None
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = _read(fh)
            fh.close()
            raise CampaignLocked(
                f"{self.folder} is in use by another campaign process ({_describe(holder)}); "
                "wait for it to finish or stop it, or use another --out folder."
            ) from None
        old = _read(fh)
        mine = {
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "started": time.time(),
            "command": self.command,
        }
        if old and old.get("pid") != os.getpid():
            self.previous = old
            print(
                f"softfmu: {self.folder}: took over the lock left by {_describe(old)} (no longer running)",
                file=sys.stderr,
                flush=True,
            )
        fh.seek(0)
        fh.truncate()
        fh.write(json.dumps(mine))
        fh.flush()
        _HELD[self.folder] = [fh, 1]
        return self

    def __exit__(self, *exc: object) -> None:
        held = _HELD.get(self.folder)
        if held is None:
            return
        held[1] -= 1
        if held[1] > 0:
            return
        del _HELD[self.folder]
        fh = held[0]
        try:
            fh.seek(0)
            fh.truncate()  # released cleanly: no holder to report
            fh.flush()
        finally:
            fcntl.flock(fh.fileno(), fcntl.LOCK_UN)
            fh.close()
