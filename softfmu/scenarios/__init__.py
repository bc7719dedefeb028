"""The paper's scenarios as data (``data/*.toml``) and the code that builds and runs them.

A scenario file has the tables ``plant`` (model, n, params, initial, noise, disturbance,
integrator), ``controller`` (kind, model, gains, nominal), ``reference`` (channels),
``experiment`` (step, stop, scheme, metric windows) and ``variants``: named sets of dotted
overrides (``"controller.Kd" = 0.1``) applied in the order given.  Every choice the paper
leaves open is a value in the file with a ``# choice:`` comment saying why.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .scenario import Scenario, available, load

__all__ = ["Scenario", "available", "load"]


def __getattr__(name: str) -> Any:
    """``Scenario``, ``available``, ``load`` on first use: ``softfmu --help``, ``list``, ``info``
    and ``run`` do not import the controllers (and scipy) through the commands' modules."""
    if name not in __all__:
        raise AttributeError(f"module 'softfmu.scenarios' has no attribute {name!r}")
    from . import scenario

    value = getattr(scenario, name)
    globals()[name] = value
    return value
