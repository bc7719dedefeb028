"""Scenario 3 (the 3D robot's adaptive tracking) on a robot of n segments, by the rules that
make the 4-segment scenario: every value the file gives per segment or per coordinate is
extended from its pattern, everything else is the file's.

* the initial error e0: +0.05 on the coordinates of the first ⌊n/2⌋ segments, −0.05 on the
  rest (the paper: segments 1–2 and 3–4);
* K_d = ½ diag B(0) of the controller's model (the file's values are this, rounded), capped at
  c / diag(B(0)⁻¹) with the largest c that keeps the spectral radius of B(0)⁻¹ K_d at the
  4-segment scenario's (85 /s): beyond 4 segments B(0) is so badly conditioned (cond 9e6 at
  n = 16) that ½ diag B(0) would put it at 3.2e4 /s and the loop sampled at 5 ms diverges
  within five steps, even without adaptation; the cap lowers the gains of the light outer
  segments (where B(0)⁻¹ is large) and changes nothing at n ≤ 4;
* the reference of segment i: Δx = a sin(0.5 t + φ_i), Δy = a cos(0.5 t + φ_i),
  δL = 0.05 sin(0.25 t), φ_i = (i − 1) π/4, with a = 0.2 · min(1, 4/n): beyond 4 segments the
  robot as a whole bends as far as the 4-segment one (0.8 rad in all).  With a = 0.2 at n = 16
  (3.2 rad, the tip curling over the base) the loop diverged after 7.8 s at 5 ms (after 15.6 s
  with K_π relative); with a = 0.05 it tracks, RMS error 0.03 over its first 25 s.

A variant of the file that only changes parameters (``paper``, ``point_mass``) applies on top
of these rules, and what it sets wins over them: ``paper`` keeps the paper's Λ = 7, K_d = 13,
K_π = 2 on every coordinate and column at 0.25 ms (Gauss–Seidel), ``point_mass`` the rules'
gains on the plant without rod inertia (at n = 4 both are the file's variants up to K_d's
rounding).  The n-segment systems carry them up to :data:`VARIANT_MAX_SEGMENTS` segments, where
they keep what they have at 4 (docs/performance.md, measured at n = 1, 2, 4, 8, 16): the
paper's 0.25 ms is a third of the largest stable Gauss–Seidel step at n = 4 (the linearised
loop at q = 0, π̂ = π(p): 0.73 ms; 1.5 ms at n = 2), two thirds of it at n = 8 (0.37 ms) and
unstable at n = 16 (0.09 ms, spectral radius 4.3 at 0.25 ms); and the point-mass B(0), cond
6.6e6 at n = 4, has cond 4.2e12 at n = 8 and 1.8e19 at n = 16 (singular to working precision).
Variants that change the loop (``continuous``, ``paper_continuous``) are the library's, not a
parameter set.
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
#: the systems of more segments carry only ``nominal`` (see the module docstring)
VARIANT_MAX_SEGMENTS = 4


def overrides(n: int, Kd: np.ndarray) -> dict[str, object]:
    """The dotted overrides of scenario 3 for n segments, K_d given (3n,)."""
    half = 3 * (n // 2)
    amp = 0.2 * min(1.0, 4 / n)
    channels = []
    for i in range(n):
        phi = i * math.pi / 4
        channels += [
            {"kind": "sine", "amplitude": amp, "omega": 0.5, "phase": phi},
            {"kind": "sine", "amplitude": amp, "omega": 0.5, "phase": phi + math.pi / 2},
            {"kind": "sine", "amplitude": 0.05, "omega": 0.25, "phase": 0.0},
        ]
    return {
        "title": f"Scenario 3 on {n} segments: 3D PCC robot, adaptive tracking",
        "plant.n": n,
        "plant.initial.e0": [0.05] * half + [-0.05] * (3 * n - half),
        "controller.Kd": [float(k) for k in Kd],
        "reference.channels": channels,
    }


def robot3d_segments(n: int, variants: tuple[str, ...] | list[str] = ()) -> Scenario:
    """Scenario 3 of n segments (1 ≤ n ≤ ROBOT3D_MAX_SEGMENTS; n = 4 differs from the file
    only in K_d's rounding), with the file's ``variants`` applied on top of the rules: a key a
    variant sets is not overridden by them (K_d comes from the rod-inertia robot whatever the
    variants)."""
    if not (isinstance(n, int) and 1 <= n <= ROBOT3D_MAX_SEGMENTS):
        raise ParameterError(f"The number of segments must be in 1..{ROBOT3D_MAX_SEGMENTS}, got {n!r}.")
    variants = tuple(variants)
    probe = load(BASE, overrides=overrides(n, np.ones(3 * n)))
    model = probe.model_class("controller")(probe.controller_params())
    rules = overrides(n, damping_gains(model.B(np.zeros(model.nq)), _radius_at_4()))
    known = load(BASE).data.get("variants", {})
    for v in variants:
        if v not in known:
            load(BASE, [v])  # the error names the scenario's variants
        for key in known[v]:
            rules.pop(key, None)
    return load(BASE, variants, overrides=rules)


def _radius(B: np.ndarray, Kd: np.ndarray) -> float:
    return float(np.abs(np.linalg.eigvals(np.linalg.solve(B, np.diag(Kd)))).max())


def _radius_at_4() -> float:
    """ρ(B(0)⁻¹ K_d) of the 4-segment rule ½ diag B(0)."""
    sc = load(BASE)
    model = sc.model_class("controller")(sc.controller_params())
    B = model.B(np.zeros(model.nq))
    return _radius(B, 0.5 * np.diag(B))


def damping_gains(B: np.ndarray, radius: float) -> np.ndarray:
    """K_d = min(½ diag B, c / diag B⁻¹) with the largest c (bisection, 60 halvings of a log
    interval) for which ρ(B⁻¹ K_d) ≤ radius."""
    half, d = 0.5 * np.diag(B), 1.0 / np.diag(np.linalg.inv(B))
    if _radius(B, half) <= radius * (1 + 1e-12):
        return half
    lo, hi = 1e-9, float(half.max() / d.min())
    for _ in range(60):
        c = math.sqrt(lo * hi)
        lo, hi = (c, hi) if _radius(B, np.minimum(half, c * d)) <= radius else (lo, c)
    return np.minimum(half, lo * d)


def of_run(info: dict[str, Any]) -> Scenario:
    """The scenario a co-simulation ran (its result's info: ``scenario``, ``scenario_variants``
    and, for the systems of :func:`robot3d_segments`, ``scenario_segments``)."""
    n = info.get("scenario_segments")
    variants = info.get("scenario_variants") or []
    if isinstance(n, int) and n > 0:
        return robot3d_segments(n, [str(v) for v in variants])
    return load(str(info["scenario"]), [str(v) for v in variants])
