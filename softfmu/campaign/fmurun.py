"""A scenario through its FMUs: which FMUs, their parameter values, and a minimal Jacobi master.

:func:`scenario_setup` turns a :class:`~softfmu.scenarios.Scenario` (variants and overrides
applied) into the plant, controller and reference FMU specifications and every parameter value
of each, read from the library objects the scenario builds (so an FMU run is the monolithic run
of the same scenario).  :func:`run_fmus` is the master: fmpy ``FMU2Slave`` instances with
logging on, an integer step counter t_k = t0 + k h, initial outputs exchanged after
initialization, then Jacobi steps (every component reads the outputs at t_k), exactly the
semantics of :mod:`softfmu.sim.closed_loop`; rows are the outputs at t_k, named
``component.variable`` like :class:`~softfmu.sim.closed_loop.ClosedLoopResult`.  A doStep that
does not return OK ends the run as ``diverged`` with the FMU's logged reason; every instance is
terminated and freed on any exit.

Run it in a process of its own (fmi.md): :mod:`softfmu.campaign.child` does.
"""

from __future__ import annotations

import ctypes
import fcntl
import math
import os
import shutil
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ParameterError
from ..sim.closed_loop import ClosedLoopResult

LABELS = ("ok", "warning", "discard", "error", "fatal", "pending")
#: the plant FMU's ``integrator_velocity_error`` codes (softfmu.fmu.spec.VELOCITY_ERRORS)
_VELOCITY_ERRORS = ("absolute", "position")


# -- scenario → FMUs and parameter values -----------------------------------------------------
@dataclass
class FmuSetup:
    """specs : role → FmuSpec; params : role → {variable: value}; h, n_steps; nc : controlled
    coordinates (the controller reads the plant's first nc)."""

    specs: dict[str, Any]
    params: dict[str, dict[str, float | int]]
    h: float
    n_steps: int
    nc: int


def _named(name: str, values: Any) -> dict[str, float]:
    return {f"{name}[{k + 1}]": float(x) for k, x in enumerate(np.atleast_1d(np.asarray(values, float)))}


def _model_values(params: Any) -> dict[str, float]:
    out: dict[str, float] = {}
    for f in type(params).FIELDS:
        out.update(_named(f.name, getattr(params, f.name)))
    return out


def scenario_setup(sc: Any, stop_time: float | None = None, step_size: float | None = None) -> FmuSetup:
    """The FMUs of scenario ``sc`` and every parameter value (plant, controller, reference)."""
    from ..control.baselines import ComputedTorque, PDPlus
    from ..control.slotine_li import SlotineLi
    from ..fmu.spec import REFERENCE_KINDS, controller_spec, plant_spec, reference_spec

    pl_sec, c_sec = sc.data["plant"], sc.data["controller"]
    n = int(pl_sec.get("n", 1))
    plant = sc.plant()
    pspec = plant_spec(pl_sec["model"], n)
    names = {v for g in pspec.groups for v in g.names()}
    p: dict[str, float | int] = _model_values(sc.plant_params())
    p.update(_named("q0", plant.q_true))
    p.update(_named("qd0", plant.qd_true))
    p.update(noise_q_std=plant.noise.q_std, noise_qd_std=plant.noise.qd_std, noise_seed=int(plant.noise.seed))
    d = plant.disturbance
    dim = len(pspec.group("dist_direction").names())
    direction = np.zeros(dim)
    given = np.asarray(d.direction, dtype=float)[:dim]
    direction[: given.size] = given
    on = d.magnitude != 0 and math.isfinite(d.start)
    p.update(dist_magnitude=d.magnitude if on else 0.0, dist_start=d.start if on else 0.0)
    p.update(_named("dist_direction", direction if np.any(direction) else np.eye(dim)[0]))
    st = plant.integrator.settings
    p.update(
        integrator_rtol=st.rtol,
        integrator_atol=st.atol,
        integrator_h_init=st.h_init or 0.0,
        integrator_h_max=st.h_max or 0.0,
        integrator_max_substeps=int(st.max_substeps),
    )
    from ..runtime.integrator import IntegratorSettings

    default = IntegratorSettings()
    for opt in ("velocity_error", "h_min"):
        fmu_name = f"integrator_{opt}"
        value = getattr(st, opt)
        if fmu_name in names:
            p[fmu_name] = _VELOCITY_ERRORS.index(value) if opt == "velocity_error" else value
        elif value != getattr(default, opt):
            raise ParameterError(
                f"scenario {sc.name!r}: plant.integrator.{opt} = {value!r} has no parameter in the plant FMU "
                f"{pspec.identifier} (it would run with {getattr(default, opt)!r}, not the scenario)"
            )
    unknown = sorted(set(p) - names)
    if unknown:
        raise ParameterError(f"{pspec.identifier} has no parameters {unknown}")

    ctrl = sc.controller()
    model_kind = c_sec["model"]
    nc_model = int(c_sec.get("n", n))
    cp: dict[str, float | int] = _model_values(sc.controller_params())
    if isinstance(ctrl, SlotineLi):
        kind = "pd_plus" if isinstance(ctrl, PDPlus) else "slotine_li"
        variant = ctrl.variant if kind == "slotine_li" else "auto"
        cp.update(_named("Lambda", ctrl.Lambda))
        cp.update(_named("Kd", ctrl.Kd))
        if kind == "slotine_li":
            cp.update(_named("K_pi", ctrl.K_pi))
            cp.update(_named("pi_hat0", ctrl.pi_hat0))
        cp.update(actuation_eps=ctrl.actuation.eps, actuation_mu_max=ctrl.actuation.mu_max)
    elif isinstance(ctrl, ComputedTorque):
        kind, variant = "computed_torque", "auto"
        cp.update(_named("Kp", ctrl.Kp))
        cp.update(_named("Kv", ctrl.Kv))
        cp.update(actuation_eps=ctrl.actuation.eps, actuation_mu_max=ctrl.actuation.mu_max)
    else:
        raise ParameterError(
            f"scenario {sc.name!r}: controller {type(ctrl).__name__} has no FMU run in campaigns "
            '(use backend = "monolithic")'
        )
    cspec = controller_spec(kind, model_kind, nc_model, variant=variant)
    cnames = {v for g in cspec.groups for v in g.names()}
    unknown = sorted(set(cp) - cnames)
    if unknown:
        raise ParameterError(f"{cspec.identifier} has no parameters {unknown}")

    rspec = reference_spec(model_kind, nc_model)
    chans = sc.reference().channels
    rp: dict[str, float | int] = {}
    for j, ch in enumerate(chans, start=1):
        rp[f"kind[{j}]"] = REFERENCE_KINDS.index(ch.kind)
        for key in ("amplitude", "omega", "phase", "offset", "start", "duration"):
            rp[f"{key}[{j}]"] = float(getattr(ch, key))
    h = float(step_size or sc.h)
    n_steps = int(round(float(stop_time or sc.t_end) / h))
    if n_steps < 1:
        raise ParameterError(f"stop time must be at least one step h = {h:g} s")
    return FmuSetup(
        {"plant": pspec, "controller": cspec, "reference": rspec},
        {"plant": p, "controller": cp, "reference": rp},
        h,
        n_steps,
        len(chans),
    )


def connections(setup: FmuSetup) -> list[tuple[str, str, str, str]]:
    """plant q, qd → controller (first nc coordinates); reference → controller; τ → plant."""
    out = []
    for k in range(1, setup.nc + 1):
        out += [("plant", f"{v}[{k}]", "controller", f"{v}[{k}]") for v in ("q", "qd")]
        out += [("reference", f"{v}[{k}]", "controller", f"{v}[{k}]") for v in ("q_d", "qd_d", "qdd_d")]
    ntau = len(setup.specs["controller"].group("tau").names())
    out += [("controller", f"tau[{k}]", "plant", f"tau[{k}]") for k in range(1, ntau + 1)]
    return out


# -- the master ---------------------------------------------------------------------------------
_LOG: dict[str, list[tuple[str, str]]] = {}
_CALLBACKS: list[Any] = []


def _on_log(env: Any, instance: Any, status: int, category: Any, message: bytes) -> None:
    name = instance.decode(errors="replace") if isinstance(instance, bytes) else str(instance)
    label = LABELS[status] if 0 <= status < len(LABELS) else str(status)
    _LOG.setdefault(name, []).append((label, message.decode(errors="replace")))


class _Instance:
    """One FMU2Slave with logging on, value references by name, preallocated ctypes buffers."""

    def __init__(self, path: str, name: str, unzip_dir: str, md: Any) -> None:
        from fmpy import calloc, free
        from fmpy.fmi2 import (
            FMU2Slave,
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )
        from fmpy.logging import addLoggerProxy

        self.name = name
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.types = {v.name: v.type for v in md.modelVariables}
        self.outputs = [v.name for v in md.modelVariables if v.causality == "output"]
        # fmpy's logger proxy is one per process (the last callbacks registered receive every
        # instance's messages), so all instances share one log, told apart by instance name
        self.messages = _LOG.setdefault(name, [])
        if not _CALLBACKS:
            cb = fmi2CallbackFunctions()
            cb.logger = fmi2CallbackLoggerTYPE(_on_log)
            cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            addLoggerProxy(ctypes.byref(cb))
            _CALLBACKS.append(cb)
        cb = _CALLBACKS[0]
        self.fmu = FMU2Slave(
            guid=md.guid,
            unzipDirectory=unzip_dir,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        self.fmu.instantiate(callbacks=cb, loggingOn=True)
        self.live = True
        self._out_vr = self._vrs(self.outputs)
        self._out = (ctypes.c_double * len(self.outputs))()
        self._in_names: list[str] = []

    def _vrs(self, names: list[str]) -> Any:
        return (ctypes.c_uint * len(names))(*[self.vr[n] for n in names])

    def set_params(self, values: dict[str, Any]) -> None:
        unknown = sorted(set(values) - set(self.vr))
        if unknown:
            raise ParameterError(f"{self.name}: no variables {unknown[:5]}")
        reals = {k: float(v) for k, v in values.items() if self.types[k] == "Real"}
        ints = {k: int(v) for k, v in values.items() if self.types[k] == "Integer"}
        if reals:
            self.fmu.setReal([self.vr[k] for k in reals], list(reals.values()))
        if ints:
            self.fmu.setInteger([self.vr[k] for k in ints], list(ints.values()))

    def bind_inputs(self, names: list[str]) -> None:
        self._in_names = names
        self._in_vr = self._vrs(names)
        self._in = (ctypes.c_double * len(names))()
        self._in_np = np.ctypeslib.as_array(self._in)

    def get_outputs(self) -> np.ndarray:
        self.fmu.fmi2GetReal(self.fmu.component, self._out_vr, len(self.outputs), self._out)
        return np.ctypeslib.as_array(self._out).copy()

    def set_inputs(self, values: np.ndarray) -> None:
        if self._in_names:
            self._in_np[:] = values
            self.fmu.fmi2SetReal(self.fmu.component, self._in_vr, len(self._in_names), self._in)

    def step(self, t: float, h: float) -> str:
        from fmpy.fmi1 import FMICallException

        try:
            self.fmu.fmi2DoStep(self.fmu.component, t, h, 1)
            return "ok"
        except FMICallException as exc:
            return LABELS[exc.status] if 0 <= exc.status < len(LABELS) else str(exc.status)

    def errors(self) -> str:
        return "; ".join(m for s, m in self.messages if s in ("error", "fatal"))

    def close(self) -> None:
        if not self.live:
            return
        self.live = False
        from fmpy.fmi1 import FMICallException

        try:
            self.fmu.terminate()
        except (FMICallException, OSError):
            pass
        try:
            self.fmu.freeInstance()
        except (FMICallException, OSError):
            pass


def run_fmus(
    fmus: dict[str, str],
    params: dict[str, dict[str, Any]],
    conns: list[tuple[str, str, str, str]],
    h: float,
    n_steps: int,
    t0: float = 0.0,
    progress: Callable[[float], None] | None = None,
    timings: dict[str, float] | None = None,
    unzipped: dict[str, str] | None = None,
) -> ClosedLoopResult:
    """Jacobi co-simulation of ``fmus`` (component → path), parameters set in initialization
    mode, outputs of every component recorded at every t_k.  ``timings`` receives ``load_s``
    (extract, instantiate, initialize) and ``sim_s`` (the stepping loop).  ``unzipped``:
    component → an extracted copy of its FMU to use (read only) instead of extracting one."""

    from fmpy import extract, read_model_description

    t_start = time.perf_counter()
    inst: dict[str, _Instance] = {}
    dirs = []
    try:
        for name, path in fmus.items():
            d = (unzipped or {}).get(name)
            if d is None:
                d = extract(path)
                dirs.append(d)
            md = read_model_description(str(Path(d) / "modelDescription.xml"))
            inst[name] = _Instance(path, name, d, md)
        for name, f in inst.items():
            f.fmu.setupExperiment(startTime=t0)
            f.fmu.enterInitializationMode()
            f.set_params(params.get(name, {}))
            f.fmu.exitInitializationMode()
        # inputs of each component, and where each one's value comes from in the outputs
        src_index: dict[str, list[tuple[str, int]]] = {name: [] for name in inst}
        inputs: dict[str, list[str]] = {name: [] for name in inst}
        for sc, sv, dc, dv in conns:
            inputs[dc].append(dv)
            src_index[dc].append((sc, inst[sc].outputs.index(sv)))
        for name, f in inst.items():
            f.bind_inputs(inputs[name])
        gather = {
            name: [
                (
                    sc,
                    np.array([i for s, i in src_index[name] if s == sc], dtype=int),
                    np.array([j for j, (s, _) in enumerate(src_index[name]) if s == sc], dtype=int),
                )
                for sc in dict.fromkeys(s for s, _ in src_index[name])
            ]
            for name in inst
        }
        rows = {name: np.full((n_steps + 1, len(f.outputs)), np.nan) for name, f in inst.items()}
        buf = {name: np.zeros(len(inputs[name])) for name in inst}

        def exchange(k: int) -> None:
            outs = {name: f.get_outputs() for name, f in inst.items()}
            for name in inst:
                rows[name][k] = outs[name]
                for sc, src, dst in gather[name]:
                    buf[name][dst] = outs[sc][src]
                inst[name].set_inputs(buf[name])

        t_loaded = time.perf_counter()
        exchange(0)
        status, message, k_last = "ok", "", n_steps
        for k in range(n_steps):
            t = t0 + k * h
            failed = [(name, s) for name, f in inst.items() if (s := f.step(t, h)) != "ok"]
            if failed:
                why = "; ".join(f"{name}: doStep returned {s}: {inst[name].errors()}" for name, s in failed)
                status, message, k_last = "diverged", f"t = {t:.6g} s: {why}", k
                break
            exchange(k + 1)
            if progress is not None:
                progress((k + 1) / n_steps)
        t_done = time.perf_counter()
        if timings is not None:
            timings["load_s"] = t_loaded - t_start
            timings["sim_s"] = t_done - t_loaded
    finally:
        for f in inst.values():
            f.close()
        for d in dirs:
            shutil.rmtree(d, ignore_errors=True)
    signals: dict[str, np.ndarray] = {}
    for name, f in inst.items():
        groups: dict[str, list[int]] = {}
        for j, var in enumerate(f.outputs):
            groups.setdefault(var.split("[")[0], []).append(j)
        for var, cols in groups.items():
            signals[f"{name}.{var}"] = rows[name][: k_last + 1, cols]
    t_grid = t0 + h * np.arange(k_last + 1)
    return ClosedLoopResult(t_grid, signals, status, message, {"h": h, "scheme": "jacobi", "engine": "fmpy"})


def unzipped_copy(fmu: str | Path) -> str:
    """An extracted copy of ``fmu`` beside it (``<name>.fmu.d/``), made once (under a file lock,
    renamed into place when complete) and shared read-only by every run on this machine."""
    import zipfile

    fmu = Path(fmu).resolve()
    target = fmu.with_name(fmu.name + ".d")
    stamp = f"{fmu.stat().st_size}-{fmu.stat().st_mtime_ns}"
    marker = target / ".softfmu-extracted"
    if marker.exists() and marker.read_text() == stamp:
        return str(target)
    with open(fmu.with_name(fmu.name + ".lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if marker.exists() and marker.read_text() == stamp:
            return str(target)
        tmp = Path(tempfile.mkdtemp(prefix=".extract-", dir=fmu.parent))
        with zipfile.ZipFile(fmu) as z:
            z.extractall(tmp)
        (tmp / ".softfmu-extracted").write_text(stamp)
        if target.exists():
            old = target.with_name(target.name + f".old{os.getpid()}")
            os.replace(target, old)
            shutil.rmtree(old, ignore_errors=True)
        os.replace(tmp, target)
    return str(target)
