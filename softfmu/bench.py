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

from .models import AffinePendulum, Model, PCCPendulum, PlanarPCC, SoftRobot3D
from .params import AffinePendulumParams, PendulumParams, PlanarParams, Robot3DParams


def _median_us(fn: Callable[[], object], number: int, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        times.append((time.perf_counter() - t0) / number)
    return statistics.median(times) * 1e6


def bench_model(model: Model, x: np.ndarray, repeat: int) -> dict[str, float]:
    """µs per ``dyn`` evaluation and per 1 ms :meth:`Integrator.advance` (zero inputs), with
    the substeps per interval.  One interval from x first (it resolves the initial layer of
    the stiff modes, a one-off cost reported as ``first_us``); then the interval that follows
    it, x1 → x2, timed repeatedly (restarting from x1 keeps long benchmarks inside the model's
    domain; the substep size carries over as in a run)."""
    u = np.zeros(model.nu_total)
    dyn = model.kernels["dyn"].clone()
    for buf, v in zip(dyn.inputs, (x, u, model.p), strict=True):
        buf[:] = v
    fast = dyn.backend == "c"
    f_us = _median_us(dyn.eval, 2000 if fast else 50, repeat)
    integ = model.integrator()
    t0 = time.perf_counter()
    x1 = integ.advance(x, u, 1e-3)
    first_us = (time.perf_counter() - t0) * 1e6
    integ.advance(x1, u, 1e-3)

    def one_step() -> None:
        integ.advance(x1, u, 1e-3)

    integ.stats.accepted = integ.stats.rejected = 0
    number = 500 if fast else 10
    step_us = _median_us(one_step, number, repeat)
    substeps = (integ.stats.accepted + integ.stats.rejected) / (number * repeat)
    return {"f_us": f_us, "step_us": step_us, "substeps": substeps, "first_us": first_us}


def bench_robot3d(n: int, backend: str, repeat: int) -> dict[str, float]:
    """Scenario-3 segment values with the slender-rod inertia, hanging, from a bent, moving state."""
    params = Robot3DParams.uniform(n, inertia=1.0 / 12.0, g=(0.0, 0.0, 9.81))
    robot = SoftRobot3D(params, backend=backend)  # type: ignore[arg-type]
    rng = np.random.default_rng(0)
    return bench_model(robot, np.r_[rng.uniform(-0.3, 0.3, 3 * n), rng.uniform(-0.5, 0.5, 3 * n)], repeat)


def _past_initial_layer(model: Model, q0: np.ndarray, t: float = 0.05) -> np.ndarray:
    """The state reached t [s] after release at rest from q0 (zero inputs): moving, and past the
    initial layer of the stiff modes that a state chosen at random sits in (the planar chain
    and the affine pendulum have modes of 1e5 s⁻¹ and 4e2 s⁻¹ that any velocity excites)."""
    tr = model.simulate(q0, np.zeros_like(q0), t, t)
    return np.r_[tr.q[-1], tr.qd[-1]]


def bench_planar(n: int, backend: str, repeat: int) -> dict[str, float]:
    """Scenario-1 values (m = 10 g, L = 0.1 m, k = 1, β = 0.1, hanging, point masses), from a
    bent, moving state (50 ms after release from a random bend of up to 1 rad)."""
    model = PlanarPCC(PlanarParams.uniform(n), backend=backend)  # type: ignore[arg-type]
    rng = np.random.default_rng(0)
    return bench_model(model, _past_initial_layer(model, rng.uniform(-1.0, 1.0, n)), repeat)


def bench_pendulum(kind: str, backend: str, repeat: int) -> dict[str, float]:
    """Scenario-2 values (k = 4), 50 ms after release from the paper's initial error
    (π/4, −π/4) (PCC: π/4)."""
    if kind == "pendulum_affine":
        model: Model = AffinePendulum(AffinePendulumParams.uniform(k=4.0), backend=backend)  # type: ignore[arg-type]
        q0 = np.array([np.pi / 4, -np.pi / 4])
    else:
        model = PCCPendulum(PendulumParams.uniform(k=4.0), backend=backend)  # type: ignore[arg-type]
        q0 = np.array([np.pi / 4])
    return bench_model(model, _past_initial_layer(model, q0), repeat)


def _header() -> None:
    print(
        f"{'model':>16} {'backend':>8} {'µs per f':>10} {'µs per 1 ms step':>17} {'substeps/step':>14}"
        f" {'µs first step':>14}"
    )


def _row(label: str, backend: str, r: dict[str, float]) -> None:
    print(
        f"{label:>16} {backend:>8} {r['f_us']:>10.1f} {r['step_us']:>17.1f} {r['substeps']:>14.2f}"
        f" {r['first_us']:>14.0f}",
        flush=True,
    )


def main_planar_pendulum(args: argparse.Namespace) -> None:
    print("planar PCC (scenario 1), soft pendulum (scenario 2, k = 4), medians over", args.repeat, "blocks")
    _header()
    for n in args.segments:
        for backend in ("c", "casadi"):
            _row(f"planar n={n}", backend, bench_planar(n, backend, args.repeat))
    for kind in ("pendulum_affine", "pendulum_pcc"):
        for backend in ("c", "casadi"):
            _row(kind, backend, bench_pendulum(kind, backend, args.repeat))


def main(args: argparse.Namespace) -> int:
    print("3D PCC robot (inertia = m L0²/12, hanging), medians over", args.repeat, "blocks")
    _header()
    for n in args.segments:
        for backend in ("c", "casadi"):
            _row(f"robot3d n={n}", backend, bench_robot3d(n, backend, args.repeat))
    main_planar_pendulum(args)
    return 0
