"""The documentation (README.md, docs/*.md and the other committed Markdown files) against the
repository and the command line.

- every relative link resolves to a file of the repository (and a ``#anchor`` to a heading of
  the Markdown file it names);
- nothing points outside the repository: no link leaves it, no absolute path, no name of a
  Markdown file that the repository does not have (the team's private notes are not shipped);
- every ``softfmu ...`` line of a code block names a real sub-command (``scenario`` ones
  included) and only options that sub-command's ``--help`` lists; ``python3 tasks.py X`` names a
  real task;
- every ``python`` code block compiles.
"""

from __future__ import annotations

import contextlib
import functools
import io
import re
import shlex
import subprocess
from pathlib import Path

import pytest

from softfmu.cli import main

ROOT = Path(__file__).resolve().parent.parent
#: README.md, docs/*.md and every other Markdown file of the repository (ssp/, softfmu/runtime/),
#: not the build's outputs
BUILT = {"out", "fmus", "build", "dist"}
DOCS = sorted(
    {ROOT / "README.md", *(ROOT / "docs").glob("*.md")}
    | {p for p in ROOT.glob("[!.]*/**/*.md") if p.relative_to(ROOT).parts[0] not in BUILT}
)
IDS = [p.relative_to(ROOT).as_posix() for p in DOCS]

LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
FENCE = re.compile(r"^```([\w+-]*)\n(.*?)^```", re.S | re.M)
MD_NAME = re.compile(r"(?<![\w./-])((?:[\w.-]+/)*[\w-]+\.md)\b")
#: Markdown files the programs write (not in the repository, documented as outputs)
GENERATED_MD = {"fmus/README.md", "README.md", "report.md", "summary.md"}
TASKS = {"main", "test", "integration", "bench", "validate", "docs"}


def text(path: Path) -> str:
    return path.read_text(encoding="utf-8")


def prose(path: Path) -> str:
    """The file without its fenced code blocks (links are only links outside them)."""
    return FENCE.sub("", text(path))


@functools.cache
def tracked() -> frozenset[str]:
    out = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=False)
    return frozenset(out.stdout.split()) if out.returncode == 0 else frozenset()


def slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    h = re.sub(r"[`*_]", "", heading.strip().lower())
    return re.sub(r"[^\w\- ]", "", h).replace(" ", "-")


@functools.cache
def anchors(path: Path) -> frozenset[str]:
    return frozenset(slug(m) for m in re.findall(r"^#+\s+(.*)$", prose(path), re.M))


@pytest.mark.parametrize("path", DOCS, ids=IDS)
def test_relative_links_resolve_inside_the_repository(path: Path) -> None:
    bad = []
    for target in LINK.findall(prose(path)):
        if re.match(r"[a-z]+:", target):  # https:, mailto:
            continue
        file, _, anchor = target.partition("#")
        dest = (path.parent / file).resolve() if file else path
        if not dest.is_relative_to(ROOT):
            bad.append(f"{target}: outside the repository")
        elif not dest.exists():
            bad.append(f"{target}: no such file")
        elif anchor and dest.suffix == ".md" and anchor not in anchors(dest):
            bad.append(f"{target}: no heading #{anchor} in {dest.relative_to(ROOT)}")
    assert not bad, f"{path.relative_to(ROOT)}: " + "; ".join(bad)


@pytest.mark.parametrize("path", DOCS, ids=IDS)
def test_nothing_points_outside_the_repository(path: Path) -> None:
    body = text(path)
    bad = re.findall(r"(?<![\w.~])/(?:work|home|root|tmp)/[\w./-]+", body)
    bad += [m for m in ("shared/design", "../paper", "design/") if m in body]
    md_files = {Path(p).name for p in tracked() if p.endswith(".md")} | {Path(p).name for p in GENERATED_MD}
    for name in MD_NAME.findall(body):
        if Path(name).name not in md_files:
            bad.append(name)
    assert not bad, f"{path.relative_to(ROOT)} names what the repository does not have: {bad}"


@functools.cache
def help_text(*command: str) -> str:
    out = io.StringIO()
    with contextlib.redirect_stdout(out), pytest.raises(SystemExit):
        main([*command, "--help"])
    return out.getvalue()


def choices(*command: str) -> set[str]:
    m = re.search(r"\{([\w,-]+)\}", help_text(*command))
    assert m, f"no sub-commands in `softfmu {' '.join(command)} --help`"
    return set(m.group(1).split(","))


def options(*command: str) -> set[str]:
    return set(re.findall(r"(?<![\w-])(-{1,2}[A-Za-z][\w-]*)", help_text(*command)))


def commands(path: Path) -> list[list[str]]:
    """Every ``softfmu`` and ``tasks.py`` command line in the file's code blocks, split."""
    found = []
    for _lang, block in FENCE.findall(text(path)):
        for line in block.splitlines():
            line = line.strip().removeprefix("$ ")
            if not re.match(r"(\S*/)?softfmu\s|python3? tasks\.py\s|\S*python \S*tasks\.py\s", line):
                continue
            try:
                words = shlex.split(line, comments=True)
            except ValueError:  # an unbalanced quote in a comment
                words = shlex.split(line.split("#")[0])
            found.append(words)
    return found


def test_the_docs_show_commands() -> None:
    """The check below is not vacuous: the README alone shows several commands."""
    assert len(commands(ROOT / "README.md")) >= 5


@pytest.mark.parametrize("path", DOCS, ids=IDS)
def test_commands_in_code_blocks_exist(path: Path) -> None:
    top = choices()
    bad = []
    for words in commands(path):
        line = " ".join(words)
        if words[0].endswith("tasks.py") or (len(words) > 1 and words[1].endswith("tasks.py")):
            task = words[words.index(next(w for w in words if w.endswith("tasks.py"))) + 1]
            if task not in TASKS:
                bad.append(f"{line}: no task {task!r}")
            continue
        sub = words[1] if len(words) > 1 else ""
        if sub not in top:
            bad.append(f"{line}: no sub-command {sub!r} (softfmu has {sorted(top)})")
            continue
        command = [sub]
        if sub == "scenario":
            if len(words) < 3 or words[2] not in choices("scenario"):
                bad.append(f"{line}: no scenario sub-command {words[2:3]}")
                continue
            command.append(words[2])
        known = options(*command)
        for w in words[len(command) + 1 :]:
            opt = w.split("=")[0]
            if re.fullmatch(r"-{1,2}[A-Za-z][\w-]*", opt) and opt not in known:
                bad.append(f"{line}: `softfmu {' '.join(command)}` has no option {opt}")
    assert not bad, f"{path.relative_to(ROOT)}:\n  " + "\n  ".join(bad)


@pytest.mark.parametrize("path", DOCS, ids=IDS)
def test_python_code_blocks_compile(path: Path) -> None:
    for lang, block in FENCE.findall(text(path)):
        if lang == "python":
            compile(block, f"{path.relative_to(ROOT)} code block", "exec")


@pytest.mark.parametrize("path", DOCS, ids=IDS)
def test_commands_in_code_blocks_parse(path: Path) -> None:
    """Every ``softfmu ...`` line of a code block is a valid command line: softfmu's own argparse
    parser accepts it (its positional arguments, choices and value types, not only its option
    names)."""
    from softfmu.cli import build_parser

    parser, bad = build_parser(), []
    for words in commands(path):
        if any(w.endswith("tasks.py") for w in words):
            continue
        args = words[next(k for k, w in enumerate(words) if w.endswith("softfmu")) + 1 :]
        err = io.StringIO()
        try:
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
                parser.parse_args(args)
        except SystemExit as exc:
            if exc.code:
                bad.append(f"{' '.join(words)}: {err.getvalue().strip().splitlines()[-1]}")
    assert not bad, f"{path.relative_to(ROOT)}:\n  " + "\n  ".join(bad)
