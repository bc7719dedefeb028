"""The progress bars (softfmu.progress) on a real pseudo-terminal: drawn at a fallback width when
the terminal reports a size of 0 × 0 (``script`` with no size set), at the terminal's width when
it reports one, and not at all with ``quiet``."""

from __future__ import annotations

import fcntl
import os
import struct
import sys
import termios
from collections.abc import Iterator
from pathlib import Path
from typing import TextIO

import pytest

from softfmu import progress

Terminal = tuple[int, int, TextIO]


@pytest.fixture
def terminal(monkeypatch: pytest.MonkeyPatch) -> Iterator[Terminal]:
    """A pty: (master fd, slave fd, the slave opened as a text stream, stderr while bars draw)."""
    master, slave = os.openpty()
    err = os.fdopen(slave, "w", encoding="utf-8", closefd=True)
    monkeypatch.delenv("COLUMNS", raising=False)
    monkeypatch.delenv("LINES", raising=False)
    yield master, slave, err
    err.close()
    os.close(master)


def resize(fd: int, cols: int, rows: int) -> None:
    fcntl.ioctl(fd, termios.TIOCSWINSZ, struct.pack("HHHH", rows, cols, 0, 0))


def drawn(master: int) -> list[str]:
    """What the bars wrote, split at carriage returns and newlines (one redraw each)."""
    os.set_blocking(master, False)
    chunks = []
    while True:
        try:
            data = os.read(master, 65536)
        except BlockingIOError:
            break
        if not data:
            break
        chunks.append(data)
    text = b"".join(chunks).decode("utf-8", "replace")
    return [s for s in text.replace("\n", "\r").split("\r") if s.strip()]


def run_bars(err: TextIO, quiet: bool = False) -> None:
    """A step bar and a fraction bar to the end, with ``err`` as stderr (set here, in the test's
    call: pytest's capture puts its own stderr back between a fixture and the test)."""
    with pytest.MonkeyPatch.context() as m:
        m.setattr(sys, "stderr", err)
        b = progress.bar(4, "steps", quiet=quiet)
        for _ in range(4):
            b.update(1)
        b.close()
        f = progress.fraction_bar("fraction", quiet=quiet)
        for x in (0.5, 1.0):
            f(x)
        err.flush()


def test_a_terminal_of_zero_size_gets_bars_of_the_fallback_width(terminal: Terminal) -> None:
    master, slave, err = terminal
    resize(slave, 0, 0)
    assert progress.reported_size(err) is None
    run_bars(err)
    lines = drawn(master)
    steps = [s for s in lines if s.startswith("steps") and "4/4" in s]
    frac = [s for s in lines if s.startswith("fraction") and "100/100 %" in s]
    assert steps and frac, lines
    cols = progress.FALLBACK_SIZE[0]
    assert cols - 1 <= len(steps[-1]) <= cols, steps[-1]  # tqdm fills the width (but may leave one)
    assert "█" in steps[-1]


def test_columns_from_the_environment_when_the_terminal_reports_none(
    terminal: Terminal, monkeypatch: pytest.MonkeyPatch
) -> None:
    master, slave, err = terminal
    resize(slave, 0, 0)
    monkeypatch.setenv("COLUMNS", "60")
    monkeypatch.setenv("LINES", "x")  # not a number: the fallback
    assert progress.fallback_size() == (60, progress.FALLBACK_SIZE[1])
    run_bars(err)
    steps = [s for s in drawn(master) if s.startswith("steps") and "4/4" in s]
    assert steps and 59 <= len(steps[-1]) <= 60, steps


def test_a_sized_terminal_gets_bars_of_its_width(terminal: Terminal) -> None:
    master, slave, err = terminal
    resize(slave, 50, 20)
    assert progress.reported_size(err) == (50, 20)
    run_bars(err)
    steps = [s for s in drawn(master) if s.startswith("steps") and "4/4" in s]
    assert steps and 49 <= len(steps[-1]) <= 50, steps  # tqdm may leave the last column free


def test_quiet_draws_nothing_even_on_a_terminal(terminal: Terminal) -> None:
    master, slave, err = terminal
    resize(slave, 0, 0)
    run_bars(err, quiet=True)
    assert drawn(master) == []


def test_a_build_into_the_cache_says_so_before_it_starts(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """Compiling into the cache can take minutes on new code: the notice comes first, on
    standard error by default, or to the hook a host sets (the tests' terminal line)."""
    from softfmu.runtime import cachedir, driver

    cc = cachedir.compiler()
    if cc is None:
        pytest.skip("no C compiler")
    so, said = tmp_path / "a.so", []
    monkeypatch.setattr(cachedir, "notice_hook", lambda what: said.append((what, so.exists())))
    driver.compile_library(so, cc)
    names = ", ".join(f.name for f in driver.SOURCES)
    assert said == [(f"compiling the runtime library ({names}) ...", False)]  # before, not after
    assert so.is_file()

    monkeypatch.setattr(cachedir, "notice_hook", None)
    cachedir.notice("compiling x n=1 f ...")
    assert capsys.readouterr().err == "softfmu: compiling x n=1 f ...\n"
