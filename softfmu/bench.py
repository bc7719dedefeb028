"""Benchmark: µs per forward-dynamics evaluation and per 1 ms integration interval.

Medians of ``repeat`` timing blocks; compiled (generated C) and fallback (CasADi VM).  The
interval step is :meth:`Integrator.advance` over 1 ms from a bent, moving state (adaptive
substeps included), on the paper's scenario-3 segment values with the slender-rod inertia.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import numpy as np

from .models import SoftRobot3D
from .params import Robot3DParams


def _median_us(fn: Callable[[], object], number: int, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        times.append((time.perf_counter() - t0) / number)
    return statistics.median(times) * 1e6


def bench_robot3d(n: int, backend: str, repeat: int) -> dict[str, float]:
    params = Robot3DParams.uniform(n, inertia=1.0 / 12.0, g=(0.0, 0.0, 9.81))
    robot = SoftRobot3D(params, backend=backend)  # type: ignore[arg-type]
    rng = np.random.default_rng(0)
    x = np.r_[rng.uniform(-0.3, 0.3, 3 * n), rng.uniform(-0.5, 0.5, 3 * n)]
    u = np.zeros(robot.nu_total)
    dyn = robot.kernels["dyn"].clone()
    for buf, v in zip(dyn.inputs, (x, u, robot.p), strict=True):
        buf[:] = v
    fast = backend == "c"
    f_us = _median_us(dyn.eval, 2000 if fast else 50, repeat)
    integ = robot.integrator()
    integ.advance(x, u, 1e-3)  # settle the substep size
    state = {"x": x}

    def one_step() -> None:
        state["x"] = integ.advance(state["x"], u, 1e-3)

    integ.stats.accepted = integ.stats.rejected = 0
    number = 500 if fast else 10
    step_us = _median_us(one_step, number, repeat)
    substeps = (integ.stats.accepted + integ.stats.rejected) / (number * repeat)
    return {"f_us": f_us, "step_us": step_us, "substeps": substeps}


def main(args: argparse.Namespace) -> int:
    print("3D PCC robot (inertia = m L0²/12, hanging), medians over", args.repeat, "blocks")
    print(f"{'n':>3} {'backend':>8} {'µs per f':>10} {'µs per 1 ms step':>17} {'substeps/step':>14}")
    for n in args.segments:
        for backend in ("c", "casadi"):
            r = bench_robot3d(n, backend, args.repeat)
            print(
                f"{n:>3} {backend:>8} {r['f_us']:>10.1f} {r['step_us']:>17.1f} {r['substeps']:>14.2f}",
                flush=True,
            )
    return 0
