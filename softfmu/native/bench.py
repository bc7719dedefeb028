"""``softfmu bench --native``: the native FMUs beside the pythonfmu ones and the library, in one
run, interleaved (A, B, A, B, ... blocks; minimum and median per contender; ratios).

1. One scenario-3 exchange step through fmpy (3D plant and Slotine–Li controller, 5 ms: set
   the inputs, doStep, get the outputs of both): native vs pythonfmu.
2. The native 3D plant's doStep over 1 ms vs the library's compiled ``Integrator.advance``
   over the same interval from the same state.
3. Each scenario's system through the softfmu master (native SSPs): real-time factor; and
   libcosim (a C++ master) on the native robot3d system.
"""

from __future__ import annotations

import os
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import BuildError, SSPError, unknown_name


def _interleaved(
    fns: dict[str, Callable[[], None]], number: int, rounds: int
) -> dict[str, tuple[float, float]]:
    """(min, median) µs per call of each function, blocks of ``number`` calls interleaved."""
    times: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(rounds):
        for k, fn in fns.items():
            t0 = time.perf_counter()
            for _ in range(number):
                fn()
            times[k].append((time.perf_counter() - t0) / number * 1e6)
    return {k: (min(v), statistics.median(v)) for k, v in times.items()}


class _Slave:
    def __init__(self, path: Path, name: str) -> None:
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        md = read_model_description(str(path))
        self.dir = extract(str(path), unzipdir=tempfile.mkdtemp(prefix="softfmu_nbench_"))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.f = FMU2Slave(
            guid=md.guid,
            unzipDirectory=self.dir,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        self.f.instantiate(loggingOn=False)
        self.f.setupExperiment(startTime=0.0)
        self.f.enterInitializationMode()
        self.f.exitInitializationMode()

    def vrs(self, *groups: tuple[str, int]) -> list[int]:
        return [self.vr[f"{g}[{k}]"] for g, n in groups for k in range(1, n + 1)]


def _exchange(plant: _Slave, ctrl: _Slave) -> Callable[[], None]:
    """One exchange step of plant and controller (Jacobi, 5 ms); every 200 steps back to the
    start, so that every block times the same stretch."""
    p_out = plant.vrs(("q", 12), ("qd", 12))
    p_in = plant.vrs(("tau", 12))
    c_in = ctrl.vrs(("q", 12), ("qd", 12), ("q_d", 12), ("qd_d", 12), ("qdd_d", 12))
    c_out = ctrl.vrs(("tau", 12))
    ref, h = [0.0] * 36, 5e-3
    state: dict[str, Any] = {"k": 0, "y": list(plant.f.getReal(p_out)), "tau": [0.0] * 12}
    saved = (plant.f.getFMUstate(), ctrl.f.getFMUstate())

    def step() -> None:
        if state["k"] == 200:
            plant.f.setFMUstate(saved[0])
            ctrl.f.setFMUstate(saved[1])
            state["k"] = 0
        t = state["k"] * h
        ctrl.f.setReal(c_in, state["y"] + ref)
        plant.f.setReal(p_in, state["tau"])
        ctrl.f.doStep(t, h)
        plant.f.doStep(t, h)
        state["tau"] = list(ctrl.f.getReal(c_out))
        state["y"] = list(plant.f.getReal(p_out))
        state["k"] += 1

    return step


def exchange_step(fmu_dir: Path, native_dir: Path, rounds: int) -> dict[str, tuple[float, float]]:
    """µs per scenario-3 exchange step (plant + Slotine–Li, 5 ms) for both kinds."""
    fns = {}
    for kind, d in (("pythonfmu", fmu_dir), ("native", native_dir)):
        plant = _Slave(d / "Plant_robot3d_n4.fmu", "plant")
        ctrl = _Slave(d / "SlotineLi_robot3d_n4.fmu", "controller")
        fns[kind] = _exchange(plant, ctrl)
    return _interleaved(fns, 200, rounds)


def plant_vs_library(native_dir: Path, rounds: int) -> dict[str, tuple[float, float]]:
    """µs of the native 3D plant's doStep(1 ms) vs the library's Integrator.advance(1 ms)."""
    from ..fmu.build import SpecDefaults
    from ..fmu.slave import make_plant
    from ..fmu.spec import plant_spec
    from ..models import MODELS

    spec = plant_spec("robot3d", 4)
    plant = _Slave(native_dir / "Plant_robot3d_n4.fmu", "plant")
    h = 1e-3
    plant.f.doStep(0.0, h)  # past the first interval (the initial layer)
    s0 = plant.f.getFMUstate()
    lib = make_plant(spec.to_json(), SpecDefaults(spec), 0.0, lambda k, n, p: MODELS[k](p))
    lib.step(h)
    st = lib.get_state()
    integ, u = lib.integrator, np.zeros(lib.model.nu_total)
    x0 = np.array(st.x)

    def native() -> None:
        plant.f.setFMUstate(s0)
        plant.f.doStep(h, h)

    def library() -> None:
        integ.set_state(st.integrator)
        integ.advance(x0, u, h)

    def native_restore_only() -> None:
        plant.f.setFMUstate(s0)

    return _interleaved({"native": native, "library": library, "restore": native_restore_only}, 200, rounds)


def systems(native_ssp_dir: Path) -> dict[str, dict[str, float]]:
    """Each scenario's native system through the master: wall time and real-time factor."""
    from ..cosim.generate import SYSTEMS
    from ..cosim.master import run_ssp

    out = {}
    for s in SYSTEMS:
        t0 = time.perf_counter()
        res = run_ssp(native_ssp_dir / f"{s.name}.ssp")
        wall = time.perf_counter() - t0
        out[s.name] = {
            "steps": float(res.info["n_steps"]),
            "loop_s": float(res.info["loop_s"]),
            "loop_cpu_s": float(res.info["loop_cpu_s"]),
            "wall_s": wall,
            "real_time_factor": float(res.info["real_time_factor"]),
            "cpu_factor": (float(res.t[-1]) - float(res.t[0])) / max(float(res.info["loop_cpu_s"]), 1e-9),
        }
    return out


def libcosim_robot3d(native_ssp_dir: Path) -> dict[str, float]:
    """libcosim (C++ master, no Python in the loop) on the native robot3d system, 100 s."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_ssp_file(str(native_ssp_dir / "robot3d.ssp"), step_size=5_000_000)
    t0, c0 = time.perf_counter(), time.process_time()
    assert ex.step(20000)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {
        "steps": 20000.0,
        "wall_s": wall,
        "real_time_factor": 100 / wall,
        "cpu_s": cpu,
        "cpu_factor": 100 / cpu,
    }


def main_native(args: Any) -> None:
    fmu_dir, ssp_dir = Path(getattr(args, "fmu_dir", "fmus")), Path(getattr(args, "ssp_dir", "ssp"))
    native_dir, native_ssp = fmu_dir / "native", ssp_dir / "native"
    for need in (
        fmu_dir / "Plant_robot3d_n4.fmu",
        native_dir / "Plant_robot3d_n4.fmu",
        native_ssp / "robot3d.ssp",
    ):
        if not need.exists():
            raise BuildError(f"softfmu bench --native: {need} is missing; run softfmu build first.")
    if getattr(args, "breakdown", False):
        main_breakdown(native_ssp, getattr(args, "system", None) or [], max(3, args.repeat))
        return
    rounds = max(3, args.repeat)
    print(f"native vs pythonfmu vs library (interleaved blocks, {rounds} rounds; min / median µs)")
    r = exchange_step(fmu_dir, native_dir, rounds)
    ratio = r["pythonfmu"][0] / r["native"][0]
    print(
        f"  scenario-3 exchange step (plant + Slotine–Li, 5 ms, set/doStep/get):  pythonfmu "
        f"{r['pythonfmu'][0]:.1f} / {r['pythonfmu'][1]:.1f}, "
        f"native {r['native'][0]:.1f} / {r['native'][1]:.1f}"
        f"  -> native {ratio:.1f}x faster (target >= 3)"
    )
    p = plant_vs_library(native_dir, rounds)
    nat = p["native"][0] - p["restore"][0]
    print(
        f"  3D plant over 1 ms: native doStep {nat:.1f} (setFMUstate {p['restore'][0]:.1f} subtracted), "
        f"library Integrator.advance {p['library'][0]:.1f} -> {nat / p['library'][0]:.2f}x (target <= 1.3)"
    )
    print(f"  (load average before the systems: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)")
    for name, s in systems(native_ssp).items():
        target = 100 if name == "robot3d" else 600
        print(
            f"  {name:16s} native system through the master: {s['steps']:.0f} steps in {s['loop_s']:.2f} s, "
            f"{s['real_time_factor']:.0f}x real time (target >= {target}); CPU {s['loop_cpu_s']:.2f} s: "
            f"{s['cpu_factor']:.0f}x"
        )
    try:
        lc = libcosim_robot3d(native_ssp)
        print(
            f"  robot3d native system in libcosim: 20000 steps in {lc['wall_s']:.2f} s, "
            f"{lc['real_time_factor']:.0f}x real time; CPU {lc['cpu_s']:.2f} s: {lc['cpu_factor']:.0f}x"
        )
    except ImportError:
        print("  libcosim: libcosimpy not installed")


def main_breakdown(native_ssp: Path, names: list[str], rounds: int) -> None:
    """``softfmu bench --native --breakdown [--system NAME]``: :mod:`.breakdown` per system."""
    from ..cosim.generate import SYSTEMS
    from .breakdown import breakdown, print_breakdown

    known = {s.name: s for s in SYSTEMS}
    chosen = [n.partition(":")[0] for n in names] or list(known)
    for n in chosen:
        if n not in known:
            raise SSPError(unknown_name("system", n, known))
    print(
        f"where an exchange step's time goes: the native systems, {rounds} interleaved rounds "
        f"(master, C loop, instrumented master); load average {os.getloadavg()[0]:.1f} "
        f"on {os.cpu_count()} cores"
    )
    for n in chosen:
        r = breakdown(native_ssp / f"{n}.ssp", n, rounds)
        print_breakdown(r, float(r["h"]))
