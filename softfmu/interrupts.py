"""Ctrl-C and SIGTERM as requests, acted on at a safe point.

Python runs a signal handler between any two bytecodes of the main thread, also inside an FMU's
Python callback (pythonfmu slaves run in the host's interpreter): the default handler's
``KeyboardInterrupt`` then escapes from inside the FMU, which reports a fatal error and cannot
be used again.  While a co-simulation runs, :func:`deferred` replaces the handlers of SIGINT
and SIGTERM by ones that only record the signal in :data:`pending`; the master checks it
between communication steps, stops there and returns the rows so far with status
``interrupted``.  A second signal of the same kind while one is pending raises at once (a
stuck step can still be broken).  A signal that is ignored when the run starts (a campaign's
run processes ignore Ctrl-C: their coordinator handles it) stays ignored.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from typing import Any

#: the number of the signal received during the current run (0: none)
pending = 0

NAMES: dict[int, str] = {signal.SIGINT: "SIGINT (Ctrl-C)", signal.SIGTERM: "SIGTERM"}
EXIT_STATUS: dict[int, int] = {signal.SIGINT: 130, signal.SIGTERM: 143}


def _record(signum: int, frame: Any) -> None:
    global pending
    if pending == signum:
        raise KeyboardInterrupt
    pending = signum


@contextlib.contextmanager
def deferred() -> Iterator[None]:
    """Within the block, SIGINT and SIGTERM set :data:`pending` instead of raising (main
    thread only; elsewhere nothing changes)."""
    global pending
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        current = signal.getsignal(sig)
        if current is signal.SIG_IGN:
            continue
        old[sig] = current
        signal.signal(sig, _record)
    pending = 0
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


def describe(signum: int) -> str:
    return NAMES.get(signum, f"signal {signum}")
