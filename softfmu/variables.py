"""FMI variable names and values: the one place ``name[k]`` is parsed and a value is
converted to an FMI type.

Names: a vector's elements are the scalars ``name[1]``, ``name[2]``, … (1-based, as in the
FMUs' model descriptions); :func:`split_index` takes one apart.

Values, one rule set for parameter bindings (``.ssv`` files), overrides and the command line:

* ``Real``: a number or a numeric string; a Boolean is refused (``True`` is not 1.0 here);
* ``Integer``: an integral number or string within the 32-bit range of fmi2Integer; a
  Boolean is refused;
* ``Boolean``: ``True``/``False``, the integers 0 and 1, or the strings ``true``, ``false``,
  ``1``, ``0`` (any case);
* ``String``: any value, as its text.
"""

from __future__ import annotations

import math
import numbers
from typing import Any

from .errors import SSPError

#: the range of fmi2Integer (a C int)
INT32_MIN, INT32_MAX = -(2**31), 2**31 - 1
TYPES = ("Real", "Integer", "Boolean", "String")


def split_index(name: str) -> tuple[str, int | None]:
    """``"q[3]"`` → ``("q", 3)``; a name without a valid index → ``(name, None)``."""
    base, bracket, rest = name.partition("[")
    if bracket and rest.endswith("]") and rest[:-1].isdigit() and base:
        return base, int(rest[:-1])
    return name, None


def convert(value: Any, typ: str, what: str) -> Any:
    """``value`` as the Python value of the FMI type ``typ``; :class:`SSPError` naming ``what``
    and the rule when it is not one (see the module docstring)."""
    if typ not in TYPES:
        raise SSPError(f"{what}: The type {typ!r} is not one of {', '.join(TYPES)}.")
    out = _convert(value, typ)
    if out is None:
        rule = {"Real": "a number", "Integer": "an integral number", "Boolean": "true, false, 1 or 0"}
        raise SSPError(f"{what}: {value!r} is not a valid {typ} ({rule[typ]}).")
    if typ == "Integer" and not INT32_MIN <= out <= INT32_MAX:
        raise SSPError(
            f"{what}: {value!r} is outside the range of an FMI Integer [{INT32_MIN}, {INT32_MAX}]."
        )
    return out


def _convert(value: Any, typ: str) -> Any:
    """The converted value, or None when ``value`` is not one of ``typ``."""
    if typ == "String":
        return str(value)
    if typ == "Boolean":
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.strip().lower() in ("true", "false", "1", "0"):
            return value.strip().lower() in ("true", "1")
        if isinstance(value, numbers.Integral) and int(value) in (0, 1):
            return bool(value)
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Real | str):
        return None
    try:
        f = float(value)
    except (TypeError, ValueError, OverflowError):
        return None
    if typ == "Real":
        return f
    if not (math.isfinite(f) and f == int(f)):
        return None
    return int(value) if isinstance(value, numbers.Integral) else int(f)
