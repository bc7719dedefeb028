"""Co-simulation of SSP systems: the master (:func:`run_ssp`, on fmpy's FMU2Slave), SSP
reading and checking (:mod:`.ssp`), the systems generated from the scenario data
(:mod:`.generate`, written to ``ssp/``) and the ``softfmu`` sub-commands (:mod:`.cli`).

    from softfmu.cosim import run_ssp
    res = run_ssp("ssp/robot3d.ssp", "nominal", stop_time=10.0, overrides={"plant.m[1]": 1.2})
    res["plant.q_true"]            # (N+1, 12); res.t; res.status; res.to_csv("out.csv")
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..lazy import lazy_attributes

if TYPE_CHECKING:
    from .master import ALGORITHMS, CosimResult, LogMessage, applied_parameters, load_fmus, run_ssp
    from .ssp import SSPError, open_ssp


__all__ = [
    "ALGORITHMS",
    "CosimResult",
    "LogMessage",
    "SSPError",
    "applied_parameters",
    "load_fmus",
    "open_ssp",
    "run_ssp",
]

#: where each name lives: imported on first use (the commands' modules import this package;
#: ``softfmu --help`` need not load numpy and fmpy)
_WHERE = {name: ("ssp" if name in ("SSPError", "open_ssp") else "master") for name in __all__}

__getattr__ = lazy_attributes(__name__, globals(), _WHERE)
