"""Small helpers shared by the command-line modules."""

from __future__ import annotations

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
            raise ParameterError(f"--set needs {usage}, got {pair!r}")
        try:
            out[key] = tomllib.loads(f"v = {value}")["v"]
        except tomllib.TOMLDecodeError as exc:
            if not strings:
                raise ParameterError(f"--set {key}: {value!r} is not a TOML value ({exc})") from exc
            out[key] = value.strip()
    return out


def read_toml(path: Path, what: str) -> dict[str, Any]:
    """The TOML file's contents, or a ParameterError naming the file and the problem."""
    if not path.is_file():
        raise ParameterError(f"{what} {str(path)!r} does not exist")
    try:
        return tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"{what} {str(path)!r} is not valid TOML: {exc}") from exc
