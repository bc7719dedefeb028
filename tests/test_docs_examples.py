"""The Python examples of the documentation run (the docs' equivalent of doctest).

Every ```python block of README.md and docs/*.md is run as written, in a fresh interpreter with
an empty folder as its working directory, one interpreter per page (its blocks one after the
other, each in a namespace of its own). A comment line right above the block may say otherwise:

- ``<!-- docs-test: integration -->``: it needs the built systems (``ssp/…``) or is long; it
  runs in the second tier, in a folder whose ``ssp`` is the test session's built systems;
- ``<!-- docs-test: skip: REASON -->``: not run here, for the reason given (e.g. another test
  runs the same calls).

A block that appears twice (README and docs/scenarios.md show the same lines) runs once.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
FENCE = re.compile(r"^```([\w+-]*)\n(.*?)^```", re.S | re.M)
MARK = re.compile(r"<!--\s*docs-test:\s*(\w+)(?::\s*(.*?))?\s*-->\s*\Z")
TIERS = {"default", "integration", "skip"}

#: runs each block (JSON on stdin: [[label, code], ...]) in a namespace of its own; prints one
#: JSON line: the label and traceback of every block that raised
DRIVER = """
import json, sys, traceback
failed = []
for label, code in json.load(sys.stdin):
    try:
        exec(compile(code, label, "exec"), {"__name__": "__main__"})
    except BaseException:
        failed.append([label, traceback.format_exc(limit=-3)])
print(json.dumps(failed))
"""


@dataclass(frozen=True)
class Block:
    page: str
    line: int
    code: str
    tier: str
    reason: str

    @property
    def label(self) -> str:
        return f"{self.page}:{self.line}"


def blocks() -> list[Block]:
    out, seen = [], set()
    for path in PAGES:
        text = path.read_text(encoding="utf-8")
        for m in FENCE.finditer(text):
            if m[1] != "python" or m[2] in seen:
                continue
            seen.add(m[2])
            before = text[: m.start()].rstrip("\n").rsplit("\n", 1)[-1]
            mark = MARK.search(before)
            tier, reason = (mark[1], mark[2] or "") if mark else ("default", "")
            line = text.count("\n", 0, m.start()) + 2  # the block's first line of code
            out.append(Block(path.relative_to(ROOT).as_posix(), line, m[2], tier, reason))
    return out


BLOCKS = blocks()


def pages(tier: str) -> list[str]:
    return sorted({b.page for b in BLOCKS if b.tier == tier})


def run_blocks(page: str, tier: str, cwd: Path) -> None:
    todo = [[b.label, b.code] for b in BLOCKS if b.page == page and b.tier == tier]
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONPATH": str(ROOT)}
    r = subprocess.run(
        [sys.executable, "-c", DRIVER],
        input=json.dumps(todo),
        capture_output=True,
        text=True,
        cwd=cwd,
        env=env,
        timeout=900,
    )
    assert r.returncode == 0, r.stderr
    failed = json.loads(r.stdout.strip().splitlines()[-1])
    assert not failed, "\n".join(f"{label}:\n{tb}" for label, tb in failed)


def test_every_python_example_is_run_or_says_why_not() -> None:
    assert len(BLOCKS) >= 6  # not vacuous: README, api.md, model.md, cosim.md show Python
    bad = [b.label for b in BLOCKS if b.tier not in TIERS or (b.tier == "skip" and not b.reason)]
    assert not bad, f"a docs-test mark that is not one of {sorted(TIERS)} (skip needs a reason): {bad}"
    assert len(pages("default")) >= 3


@pytest.mark.parametrize("page", pages("default"))
def test_python_examples_run(page: str, tmp_path: Path) -> None:
    run_blocks(page, "default", tmp_path)


@pytest.mark.integration
@pytest.mark.parametrize("page", pages("integration"))
def test_python_examples_on_the_built_systems_run(page: str, ssps: Path, tmp_path: Path) -> None:
    (tmp_path / "ssp").symlink_to(ssps, target_is_directory=True)
    run_blocks(page, "integration", tmp_path)
