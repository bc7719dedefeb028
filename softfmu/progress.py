"""Progress bars for the commands, drawn by tqdm: on a terminal only (quiet when stderr is not
a TTY, e.g. in CI logs and pipes), and never with ``--quiet``."""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any

from tqdm import tqdm


def bar(
    total: float, desc: str, unit: str = "it", quiet: bool = False, initial: float = 0, **kw: Any
) -> tqdm:
    """A tqdm bar on stderr; disabled with ``quiet`` or when stderr is not a terminal."""
    return tqdm(
        total=total,
        desc=desc,
        unit=unit,
        initial=initial,
        disable=True if quiet else None,  # None: tqdm's own rule, off when not a TTY
        file=sys.stderr,
        dynamic_ncols=True,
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
