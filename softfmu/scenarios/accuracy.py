"""How accurate a scenario's plant tolerances are: runs at chosen (rtol, atol) against the same
scenario integrated at a tight reference tolerance (``softfmu scenario accuracy``).

The measure is what a user of the results cares about: the largest deviation of the true plant
state from the reference over the whole run (and over its second half), and the largest
relative change of any metric; plus the cost, substeps per communication step.  The noise
sequence is seeded, so the runs differ only by the integration.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ..errors import ParameterError
from ..sim.closed_loop import ClosedLoopResult, simulate
from .scenario import load

#: (rtol, atol) of the reference run
REFERENCE = (1e-9, 1e-11)


@dataclass(frozen=True)
class AccuracyPoint:
    """One run: tolerances, status, cost and its deviation from the reference."""

    rtol: float
    atol: float
    status: str
    substeps_per_step: float
    wall_s: float
    state_error: float  # max |q_true − q_ref| over the run (inf if a run did not finish)
    state_error_late: float  # the same over the second half of the run
    metric_change: float  # max over metrics of |m − m_ref| / |m_ref|
    metrics: dict[str, Any]

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def _run(
    name: str, variants: Sequence[str], rtol: float, atol: float, overrides: dict[str, Any]
) -> tuple[ClosedLoopResult, dict[str, Any], float, float]:
    for what, v in (("rtol", rtol), ("atol", atol)):
        if not (math.isfinite(v) and v > 0):
            raise ParameterError(f"Accuracy: {what} must be > 0, got {v!r}.")
    sc = load(
        name, list(variants), {**overrides, "plant.integrator.rtol": rtol, "plant.integrator.atol": atol}
    )
    plant = sc.plant()
    t0 = time.perf_counter()
    res = simulate(
        plant, sc.controller(), sc.reference(), sc.h, sc.t_end, sc.experiment.get("scheme", "jacobi")
    )
    wall = time.perf_counter() - t0
    st = plant.integrator.stats
    n_steps = max(len(res.t) - 1, 1)
    return res, sc.metrics(res).as_dict(), (st.accepted + st.rejected) / n_steps, wall


def _compare(
    res: ClosedLoopResult, ref: ClosedLoopResult, m: dict[str, Any], m_ref: dict[str, Any]
) -> tuple[float, float, float]:
    if res.status != "ok" or ref.status != "ok" or len(res.t) != len(ref.t):
        return math.inf, math.inf, math.inf
    d = np.abs(res["plant.q_true"] - ref["plant.q_true"]).max(axis=1)
    late = d[len(d) // 2 :]
    change = 0.0
    for key, v in m_ref.items():
        if isinstance(v, bool):
            change = max(change, 0.0 if m[key] == v else math.inf)
        elif math.isfinite(v):
            change = max(change, abs(m[key] - v) / max(abs(v), 1e-300))
    return float(d.max()), float(late.max()), change


def accuracy(
    name: str,
    variants: Sequence[str] = (),
    points: Sequence[tuple[float, float]] | None = None,
    reference: tuple[float, float] = REFERENCE,
    overrides: dict[str, Any] | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """The reference run and one :class:`AccuracyPoint` per (rtol, atol) of ``points`` (default:
    the scenario's own tolerances)."""
    overrides = dict(overrides or {})
    if points is None:
        own = load(name, list(variants), overrides).integrator_settings()
        points = [(own.rtol, own.atol)]
    say = progress or (lambda s: None)
    say(f"reference rtol {reference[0]:g}, atol {reference[1]:g}")
    ref, m_ref, sub_ref, wall_ref = _run(name, variants, *reference, overrides)
    out_points = []
    for rtol, atol in points:
        say(f"rtol {rtol:g}, atol {atol:g}")
        res, m, sub, wall = _run(name, variants, rtol, atol, overrides)
        err, late, change = _compare(res, ref, m, m_ref)
        out_points.append(AccuracyPoint(rtol, atol, res.status, sub, wall, err, late, change, m))
    return {
        "scenario": name,
        "variants": list(variants),
        "reference": {
            "rtol": reference[0],
            "atol": reference[1],
            "status": ref.status,
            "substeps_per_step": sub_ref,
            "wall_s": wall_ref,
            "metrics": m_ref,
        },
        "points": out_points,
    }


def markdown_table(study: dict[str, Any]) -> str:
    r = study["reference"]
    lines = [
        f"reference: rtol {r['rtol']:g}, atol {r['atol']:g} ({r['status']}, "
        f"{r['substeps_per_step']:.1f} substeps per step, {r['wall_s']:.1f} s)",
        "",
        "| rtol | atol | status | substeps per step | wall s | max \\|q − q_ref\\| | second half "
        "| max metric change |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for p in study["points"]:
        lines.append(
            f"| {p.rtol:g} | {p.atol:g} | {p.status} | {p.substeps_per_step:.2f} | {p.wall_s:.2f} | "
            f"{p.state_error:.2e} | {p.state_error_late:.2e} | {100 * p.metric_change:.3g} % |"
        )
    return "\n".join(lines)
