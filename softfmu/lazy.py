"""Names of a package imported on first use (a module ``__getattr__``, PEP 562): the commands'
modules import the packages, and ``softfmu --help`` need not load numpy, scipy and fmpy."""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any


def lazy_attributes(
    package: str, namespace: dict[str, Any], where: Mapping[str, str], alias: Mapping[str, str] | None = None
) -> Callable[[str], Any]:
    """The ``__getattr__`` of ``package``: each name of ``where`` (name → submodule) imported from
    its submodule (under its ``alias`` there, if any) on first use, then kept in ``namespace``."""

    def __getattr__(name: str) -> Any:
        if name not in where:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f".{where[name]}", package), (alias or {}).get(name, name))
        namespace[name] = value
        return value

    return __getattr__
