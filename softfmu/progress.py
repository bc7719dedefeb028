"""Progress bars for the commands, drawn by tqdm: on a terminal only (quiet when stderr is not
a TTY, e.g. in CI logs and pipes), and never with ``--quiet``.

A terminal that reports no size (0 columns and rows: ``script`` or a serial console with no size
set) gets a bar of ``$COLUMNS`` or 80 columns on a screen of ``$LINES`` or 24 rows: tqdm would
take the 0 literally and draw nothing."""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from typing import Any

from tqdm import tqdm

#: the size of a terminal that reports none (and whose environment sets no ``$COLUMNS``, ``$LINES``)
FALLBACK_SIZE = (80, 24)


def reported_size(stream: Any) -> tuple[int, int] | None:
    """(columns, rows) of ``stream``'s terminal, or None when it reports no size (either is 0)
    or is no terminal."""
    try:
        size = os.get_terminal_size(stream.fileno())
    except (AttributeError, ValueError, OSError):
        return None
    return (size.columns, size.lines) if size.columns > 0 and size.lines > 0 else None


def fallback_size() -> tuple[int, int]:
    """``$COLUMNS`` and ``$LINES`` where they are positive integers, else :data:`FALLBACK_SIZE`."""
    out = []
    for name, default in zip(("COLUMNS", "LINES"), FALLBACK_SIZE, strict=True):
        try:
            value = int(os.environ.get(name, ""))
        except ValueError:
            value = 0
        out.append(value if value > 0 else default)
    return out[0], out[1]


def bar(
    total: float, desc: str, unit: str = "it", quiet: bool = False, initial: float = 0, **kw: Any
) -> tqdm:
    """A tqdm bar on stderr; disabled with ``quiet`` or when stderr is not a terminal. It follows
    the terminal's width as it changes, or draws :func:`fallback_size` wide when the terminal
    reports no size."""
    stream = sys.stderr
    follow = reported_size(stream) is not None
    cols, rows = (None, None) if follow else fallback_size()
    return tqdm(
        total=total,
        desc=desc,
        unit=unit,
        initial=initial,
        disable=True if quiet else None,  # None: tqdm's own rule, off when not a TTY
        file=stream,
        dynamic_ncols=follow,
        ncols=cols,
        nrows=rows,
        leave=True,
        **kw,
    )


def fraction_bar(desc: str, quiet: bool = False) -> Callable[[float], None]:
    """A callback f(fraction done) drawing a percentage bar (the master's and the closed
    loop's ``progress``); the bar closes itself at 100 %."""
    b = bar(
        100, desc, unit="%", quiet=quiet, bar_format="{l_bar}{bar}| {n:.0f}/100 % [{elapsed}<{remaining}]"
    )

    def update(frac: float) -> None:
        pct = min(100.0, max(0.0, 100.0 * frac))
        if pct > b.n:
            b.update(pct - b.n)
        if pct >= 100.0:
            b.close()

    return update
