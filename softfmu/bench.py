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
from typing import Any

import numpy as np

from . import tempdirs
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
    out = {"f_us": f_us, "step_us": step_us, "substeps": substeps, "first_us": first_us}
    if integ.native:  # the same interval with the substep loop in Python
        slow = model.integrator(native=False)
        slow.advance(slow.advance(x, u, 1e-3), u, 1e-3)
        out["step_python_loop_us"] = _median_us(lambda: slow.advance(x1, u, 1e-3), number, repeat)
    return out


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
        f" {'µs first step':>14} {'µs step, Python loop':>21}"
    )


def _row(label: str, backend: str, r: dict[str, float]) -> None:
    py = f"{r['step_python_loop_us']:.1f}" if "step_python_loop_us" in r else "–"
    print(
        f"{label:>16} {backend:>8} {r['f_us']:>10.1f} {r['step_us']:>17.1f} {r['substeps']:>14.2f}"
        f" {r['first_us']:>14.0f} {py:>21}",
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
    from .cosim.bench import main_cosim  # the scenarios' SSPs through the FMUs and the master

    if getattr(args, "peers", False):
        from .peers.bench import main_peers

        return main_peers(args)
    if getattr(args, "native", False):
        from .native.bench import main_native

        main_native(args)
        return 0
    if getattr(args, "cosim_only", False):
        main_cosim(args)
        return 0
    if getattr(args, "fmus_only", False):
        main_fmus(args)
        return 0
    if getattr(args, "kernels", False):
        from .kernel_bench import main_kernels

        main_kernels(args)
        return 0
    print("3D PCC robot (inertia = m L0²/12, hanging), medians over", args.repeat, "blocks")
    _header()
    for n in args.segments:
        for backend in ("c", "casadi"):
            _row(f"robot3d n={n}", backend, bench_robot3d(n, backend, args.repeat))
    main_planar_pendulum(args)
    main_fmus(args)
    main_cosim(args)
    return 0


# -- FMUs ------------------------------------------------------------------------------------
def bench_fmus(repeat: int, out_dir: str | None = None) -> dict[str, float]:
    """µs per communication step through fmpy (FMU2Slave, one setReal/getReal call per
    direction): the 3D plant (n = 4, scenario-3 defaults, 1 ms step) with 12 inputs set and 24
    outputs read, and its Slotine–Li controller with 60 inputs set and τ (12) or all 100
    outputs read; the library's own step beside each."""
    import shutil
    import tempfile

    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    from .fmu.build import SpecDefaults, build_fmu
    from .fmu.slave import make_controller, make_plant
    from .fmu.spec import controller_spec, plant_spec

    tmp = tempdirs.mkdtemp("bench-")
    out: dict[str, float] = {}
    try:
        specs = {"plant": plant_spec("robot3d", 4), "controller": controller_spec("slotine_li", "robot3d", 4)}
        fmus = {}
        for role, s in specs.items():
            path = build_fmu(s, out_dir or tmp)
            md = read_model_description(str(path))
            d = extract(str(path), unzipdir=tempfile.mkdtemp(dir=tmp))
            f = FMU2Slave(
                guid=md.guid,
                unzipDirectory=d,
                modelIdentifier=md.coSimulation.modelIdentifier,
                instanceName=role,
            )
            f.instantiate(loggingOn=False)
            f.setupExperiment(startTime=0.0)
            f.enterInitializationMode()
            f.exitInitializationMode()
            fmus[role] = (f, {v.name: v.valueReference for v in md.modelVariables})
        h = 1e-3
        rng = np.random.default_rng(0)
        plant, vr = fmus["plant"]
        tau_vr = [vr[f"tau[{k}]"] for k in range(1, 13)]
        out_vr = [vr[f"q[{k}]"] for k in range(1, 13)] + [vr[f"qd[{k}]"] for k in range(1, 13)]
        tau = [0.0] * 12
        k = [0]

        def plant_step() -> None:
            plant.setReal(tau_vr, tau)
            plant.doStep(k[0] * h, h)
            plant.getReal(out_vr)
            k[0] += 1

        plant_step()  # the first interval resolves the initial layer
        out["plant_fmu_us"] = _median_restored(plant, plant_step, 200, repeat)
        lib = make_plant(specs["plant"].to_json(), SpecDefaults(specs["plant"]), 0.0, _library_model)
        lib.step(h)
        s1 = lib.get_state()

        def lib_step() -> None:
            lib.set_state(s1)
            lib.step(h, np.zeros(12))

        out["plant_library_us"] = _median_us(lib_step, 300, repeat)

        ctrl, vr = fmus["controller"]
        in_vr = [vr[f"{n}[{j}]"] for n in ("q", "qd", "q_d", "qd_d", "qdd_d") for j in range(1, 13)]
        vals = list(rng.normal(0, 0.1, 60))
        tau_out = [vr[f"tau[{j}]"] for j in range(1, 13)]
        all_out = tau_out + [vr[f"e[{j}]"] for j in range(1, 13)] + [vr[f"pi_hat[{j}]"] for j in range(1, 77)]

        def ctrl_step(outs: list[int]) -> Callable[[], None]:
            def run() -> None:
                ctrl.setReal(in_vr, vals)
                ctrl.doStep(k[0] * h, h)
                ctrl.getReal(outs)
                k[0] += 1

            return run

        out["controller_fmu_us"] = _median_restored(ctrl, ctrl_step(tau_out), 200, repeat)
        out["controller_fmu_all_outputs_us"] = _median_restored(ctrl, ctrl_step(all_out), 200, repeat)
        out["controller_doStep_only_us"] = _median_us(lambda: ctrl.doStep(0.0, h), 300, repeat)
        c = make_controller(specs["controller"].to_json(), SpecDefaults(specs["controller"]), _library_model)
        x = [np.array(vals[i * 12 : (i + 1) * 12]) for i in range(5)]
        q, qd, q_d, qd_d, qdd_d = x
        out["controller_library_us"] = _median_us(lambda: c.step(q, qd, q_d, qd_d, qdd_d, h), 300, repeat)
        for f, _ in fmus.values():
            f.terminate()
            f.freeInstance()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return out


def _median_restored(fmu: Any, fn: Callable[[], None], number: int, repeat: int) -> float:
    """As :func:`_median_us`, every block from the same FMU state (no drift over long runs)."""
    state = fmu.getFMUstate()
    times = []
    for _ in range(repeat):
        fmu.setFMUstate(state)
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        times.append((time.perf_counter() - t0) / number)
    fmu.freeFMUstate(state)
    return statistics.median(times) * 1e6


def _library_model(kind: str, n: int, params: Any) -> Model:
    from .models import MODELS

    return MODELS[kind](params)


def main_fmus(args: argparse.Namespace) -> None:
    print("FMUs through fmpy (3D robot, 4 segments, 1 ms step), medians over", args.repeat, "blocks")
    r = bench_fmus(args.repeat)
    print(
        f"  plant FMU: set 12 inputs + doStep + get 24 outputs  {r['plant_fmu_us']:8.1f} µs"
        f"   (library Plant.step {r['plant_library_us']:.1f} µs; target ≤ 150)"
    )
    print(
        f"  controller FMU: set 60 inputs + doStep + get τ (12) {r['controller_fmu_us']:8.1f} µs"
        f"   (library step {r['controller_library_us']:.1f} µs; target ≤ 100)"
    )
    print(
        f"  controller FMU: ... + get all 100 outputs           {r['controller_fmu_all_outputs_us']:8.1f} µs"
    )
    print(f"  controller FMU: doStep alone                         {r['controller_doStep_only_us']:8.1f} µs")
