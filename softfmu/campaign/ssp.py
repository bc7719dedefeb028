"""SSP targets: runs of an SSP file through the co-simulation master of :mod:`softfmu.cosim`.

Keys are FMU variables ``component.variable`` (``plant.m[1]``); ``plant.m[*]`` names every
element of a vector at once.
"""

from __future__ import annotations

from typing import Any

from ..errors import ParameterError
from .spec import CampaignSpec


def _master() -> Any:
    try:
        from ..cosim import run_ssp  # type: ignore[attr-defined]
    except ImportError as exc:
        raise ParameterError(
            "SSP campaigns need the co-simulation master softfmu.cosim.run_ssp, which this install lacks"
        ) from exc
    return run_ssp


class SspPlan:
    def __init__(self, spec: CampaignSpec) -> None:
        _master()
        raise ParameterError("SSP campaigns are not available yet")


def run_ssp_job(job: dict[str, Any], timings: dict[str, float]) -> Any:
    raise ParameterError("SSP campaigns are not available yet")
