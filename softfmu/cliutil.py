"""Small helpers shared by the command-line modules."""

from __future__ import annotations

import argparse
import json
import os
import sys
import tomllib
from pathlib import Path
from typing import Any

from .errors import ParameterError


def parse_assignments(pairs: list[str], usage: str = "KEY=VALUE", strings: bool = False) -> dict[str, Any]:
    """``--set`` options: ``KEY=VALUE`` with VALUE read as TOML (``3``, ``[1, 2]``, ``"x"``);
    with ``strings`` a VALUE that is not TOML is kept as the plain string."""
    out: dict[str, Any] = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ParameterError(f"--set needs {usage}, got {pair!r}.")
        try:
            out[key] = tomllib.loads(f"v = {value}")["v"]
        except tomllib.TOMLDecodeError as exc:
            if not strings:
                raise ParameterError(f"--set {key}: {value!r} is not a TOML value ({exc}).") from exc
            out[key] = value.strip()
    return out


# -- the options every run command spells the same way ----------------------------------------
def variant_option(p: Any, help: str, alias: bool = False) -> None:
    """``-v/--variant NAME`` (repeatable): a named set of parameter values, the scenario's
    variant or the SSP's parameter set of that name.  ``alias``: also the hidden
    ``-p/--parameter-set`` (the old spelling on ``softfmu run``)."""
    p.add_argument("-v", "--variant", action="append", default=[], metavar="NAME", help=help)
    if alias:
        p.add_argument("-p", "--parameter-set", dest="variant", action="append", help=argparse.SUPPRESS)


def time_options(p: Any, default: str, stop: bool = True) -> None:
    """``--stop-time`` and ``--step-size`` [s]."""
    if stop:
        p.add_argument("--stop-time", type=float, metavar="SECONDS", help=f"default: {default} stop time")
    p.add_argument(
        "--step-size", type=float, metavar="SECONDS", help=f"communication step; default: {default} step"
    )


def quiet_option(p: Any) -> None:
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")


def read_toml(path: Path, what: str) -> dict[str, Any]:
    """The TOML file's contents, or a ParameterError naming the file and the problem."""
    if not path.is_file():
        raise ParameterError(f"{what} {str(path)!r} does not exist.")
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"{what} {str(path)!r} is not valid TOML: {exc}.") from exc


# -- the result of a worker process: one JSON line on stdout, then os._exit ---------------------
def emit_result(result: dict[str, Any]) -> None:
    """Print ``result`` as the process's last JSON line and end the process at once: FMU
    libraries (pythonfmu) can crash in their teardown at interpreter exit, after the work is
    done, so the process skips it (see :func:`parse_result` for the other side)."""
    sys.stdout.write("\n" + json.dumps(result, default=float) + "\n")
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)


def parse_result(stdout: str) -> dict[str, Any] | None:
    """The last JSON line a process printed with :func:`emit_result`; None if there is none
    (the process died before) or it is not valid JSON."""
    lines = [ln for ln in stdout.splitlines() if ln.startswith("{")]
    if not lines:
        return None
    try:
        out = json.loads(lines[-1])
    except json.JSONDecodeError:
        return None
    return out if isinstance(out, dict) else None
