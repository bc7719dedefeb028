"""The paper's scenarios as data (``data/*.toml``) and the code that builds and runs them.

A scenario file has the tables ``plant`` (model, n, params, initial, noise, disturbance,
integrator), ``controller`` (kind, model, gains, nominal), ``reference`` (channels),
``experiment`` (step, stop, scheme, metric windows) and ``variants``: named sets of dotted
overrides (``"controller.Kd" = 0.1``) applied in the order given.  Every choice the paper
leaves open is a value in the file with a ``# choice:`` comment saying why.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..lazy import lazy_attributes

if TYPE_CHECKING:
    from .scenario import Scenario, available, load

__all__ = ["Scenario", "available", "load"]


#: imported on first use: ``softfmu --help``, ``list``, ``info`` and ``run`` do not import the
#: controllers (and scipy) through the commands' modules
__getattr__ = lazy_attributes(__name__, globals(), dict.fromkeys(__all__, "scenario"))
