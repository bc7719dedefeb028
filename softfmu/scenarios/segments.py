"""Scenario 3 (the 3D robot's adaptive tracking) on a robot of n segments, by the rules that
make the 4-segment scenario: every value the file gives per segment or per coordinate is
extended from its pattern, everything else is the file's.

* the initial error e0: +0.05 on the coordinates of the first ⌊n/2⌋ segments, −0.05 on the
  rest (the paper: segments 1–2 and 3–4);
* K_d = ½ diag B(0) of the controller's model (the file's values are this, rounded);
* the reference of segment i: Δx = 0.2 sin(0.5 t + φ_i), Δy = 0.2 cos(0.5 t + φ_i),
  δL = 0.05 sin(0.25 t), φ_i = (i − 1) π/4.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..errors import ParameterError
from ..params import ROBOT3D_MAX_SEGMENTS
from .scenario import Scenario, load

#: the scenario these systems extend
BASE = "robot3d"


def overrides(n: int, Kd: np.ndarray) -> dict[str, object]:
    """The dotted overrides of scenario 3 for n segments, K_d given (3n,)."""
    half = 3 * (n // 2)
    channels = []
    for i in range(n):
        phi = i * math.pi / 4
        channels += [
            {"kind": "sine", "amplitude": 0.2, "omega": 0.5, "phase": phi},
            {"kind": "sine", "amplitude": 0.2, "omega": 0.5, "phase": phi + math.pi / 2},
            {"kind": "sine", "amplitude": 0.05, "omega": 0.25, "phase": 0.0},
        ]
    return {
        "title": f"Scenario 3 on {n} segments: 3D PCC robot, adaptive tracking",
        "plant.n": n,
        "plant.initial.e0": [0.05] * half + [-0.05] * (3 * n - half),
        "controller.Kd": [float(k) for k in Kd],
        "reference.channels": channels,
    }


def robot3d_segments(n: int) -> Scenario:
    """Scenario 3 of n segments (1 ≤ n ≤ ROBOT3D_MAX_SEGMENTS; n = 4 differs from the file
    only in K_d's rounding)."""
    if not (isinstance(n, int) and 1 <= n <= ROBOT3D_MAX_SEGMENTS):
        raise ParameterError(f"The number of segments must be in 1..{ROBOT3D_MAX_SEGMENTS}, got {n!r}.")
    probe = load(BASE, overrides={**overrides(n, np.ones(3 * n))})
    model = probe.model_class("controller")(probe.controller_params())
    Kd = 0.5 * np.diag(model.B(np.zeros(model.nq)))
    return load(BASE, overrides={**overrides(n, Kd)})


def of_run(info: dict[str, Any]) -> Scenario:
    """The scenario a co-simulation ran (its result's info: ``scenario``, ``scenario_variants``
    and, for the systems of :func:`robot3d_segments`, ``scenario_segments``)."""
    n = info.get("scenario_segments")
    if isinstance(n, int) and n > 0:
        return robot3d_segments(n)
    variants = info.get("scenario_variants") or []
    return load(str(info["scenario"]), [str(v) for v in variants])
