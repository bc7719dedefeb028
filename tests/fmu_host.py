"""Host side of the FMU tests: runs FMUs in fmpy, libcosim and ECOS, in a process of its own.

Instantiating pythonfmu FMUs can break the process that does it (docs/fmus.md), so the tests run
``python tests/fmu_host.py JOB.json`` and read a JSON result from stdout's last line.  A job is
``{"task": name, ...}``; see the ``task_*`` functions.  The process ends with ``os._exit`` after
flushing (pythonfmu's exit-time heap corruption, docs/fmus.md).
"""

from __future__ import annotations

import itertools
import json
import os
import shutil
import sys
import time
import traceback
from collections.abc import Callable
from ctypes import byref
from pathlib import Path
from typing import Any

LABELS = ["ok", "warning", "discard", "error", "fatal", "pending"]


# -- fmpy ------------------------------------------------------------------------------------
_MESSAGES: dict[int, list[tuple[str, str]]] = {}  # each instance's messages, by its token
_TOKENS = itertools.count(1)  # (next() is atomic: instances made in threads get distinct ones)


def _on_log(env: Any, instance: Any, status: int, category: Any, message: bytes) -> None:
    box = _MESSAGES.get(env or 0)
    if box is not None:
        box.append((LABELS[status], message.decode()))


_LOGGER: list[Any] = []  # the one logger callback of the process, created on first use


def _logger() -> Any:
    if not _LOGGER:
        from fmpy.fmi2 import fmi2CallbackLoggerTYPE

        _LOGGER.append(fmi2CallbackLoggerTYPE(_on_log))
    return _LOGGER[0]


class Fmu:
    """One fmpy instance with logging on; ``messages`` collects (status, text)."""

    _extracted: dict[str, tuple[Any, str]] = {}

    def __init__(self, path: str, name: str = "inst") -> None:
        from fmpy import calloc, extract, free, read_model_description
        from fmpy.fmi2 import (
            FMU2Slave,
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
        )
        from fmpy.logging import addLoggerProxy

        if path not in self._extracted:
            self._extracted[path] = (read_model_description(path), extract(path))
        md, d = self._extracted[path]
        self.md = md
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.types = {v.name: v.type for v in md.modelVariables}
        # as the master's logger (this host may not import softfmu): one callback for the process,
        # each message to its instance by componentEnvironment (fmpy's proxy keeps one target; a
        # callback per instance dangled once freed: in threads, a segfault)
        self._messages: list[tuple[str, str]] = []
        token = next(_TOKENS)
        _MESSAGES[token] = self._messages
        cb = fmi2CallbackFunctions()
        cb.logger = _logger()
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        cb.componentEnvironment = token
        addLoggerProxy(byref(cb))
        self._cb = cb
        self.fmu = FMU2Slave(
            guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name
        )
        self.fmu.instantiate(callbacks=cb, loggingOn=True)

    @property
    def messages(self) -> list[tuple[str, str]]:
        """(status, text) of every message this instance logged."""
        return self._messages

    def set(self, values: dict[str, Any]) -> None:
        reals = {k: v for k, v in values.items() if self.types[k] == "Real"}
        ints = {k: v for k, v in values.items() if self.types[k] == "Integer"}
        if reals:
            self.fmu.setReal([self.vr[k] for k in reals], [float(v) for v in reals.values()])
        if ints:
            self.fmu.setInteger([self.vr[k] for k in ints], [int(v) for v in ints.values()])

    def get(self, names: list[str]) -> list[float]:
        return list(self.fmu.getReal([self.vr[k] for k in names]))

    def init(self, params: dict[str, Any], t0: float = 0.0) -> None:
        self.fmu.setupExperiment(startTime=t0)
        self.fmu.enterInitializationMode()
        self.set(params)
        self.fmu.exitInitializationMode()

    def step(self, t: float, h: float) -> str:
        from fmpy.fmi1 import FMICallException

        try:
            self.fmu.doStep(t, h)
            return "ok"
        except FMICallException as exc:
            return LABELS[exc.status]

    def close(self) -> None:
        from fmpy.fmi1 import FMICallException

        try:
            self.fmu.terminate()
        except FMICallException:
            pass
        self.fmu.freeInstance()


def outputs_of(fmu: Fmu) -> list[str]:
    return [v.name for v in fmu.md.modelVariables if v.causality == "output"]


def task_run(job: dict[str, Any]) -> dict[str, Any]:
    """Run one instance: parameters, then per step the inputs of ``inputs[k]`` (a dict), doStep;
    record the outputs after initialization and after every step."""
    f = Fmu(job["fmu"])
    f.init(job.get("params", {}), job.get("t0", 0.0))
    names = job.get("outputs") or outputs_of(f)
    rows, status = [f.get(names)], []
    h, t0 = job["h"], job.get("t0", 0.0)
    for k, inp in enumerate(job["inputs"]):
        f.set(inp)
        status.append(f.step(t0 + k * h, h))
        rows.append(f.get(names))
    f.close()
    return {"names": names, "rows": rows, "status": status, "messages": f.messages}


def task_runs(job: dict[str, Any]) -> dict[str, Any]:
    """Several ``run`` jobs in one process, in order (later instances after failed ones)."""
    return {"results": [task_run(j) for j in job["jobs"]]}


def task_state(job: dict[str, Any]) -> dict[str, Any]:
    """Rollback: n1 steps, save (getFMUstate and serialized), n2 steps (recorded), restore, the
    same n2 steps again; then a new instance deserializes the state and runs them too."""
    h, n1, n2, inputs = job["h"], job["n1"], job["n2"], job["inputs"]
    f = Fmu(job["fmu"], "a")
    f.init(job.get("params", {}))
    names = outputs_of(f)

    def run(fmu: Fmu, k0: int) -> list[list[float]]:
        rows = []
        for k in range(k0, k0 + n2):
            fmu.set(inputs[k])
            assert fmu.step(k * h, h) == "ok", fmu.messages
            rows.append(fmu.get(names))
        return rows

    for k in range(n1):
        f.set(inputs[k])
        assert f.step(k * h, h) == "ok", f.messages
    state = f.fmu.getFMUstate()
    blob = bytes(f.fmu.serializeFMUstate(state))
    first = run(f, n1)
    f.fmu.setFMUstate(state)
    again = run(f, n1)
    f.fmu.freeFMUstate(state)
    g = Fmu(job["fmu"], "b")
    g.init(job.get("params", {}))
    s2 = g.fmu.deSerializeFMUstate(blob)
    g.fmu.setFMUstate(s2)
    g.fmu.freeFMUstate(s2)
    restored = run(g, n1)
    f.close()
    g.close()
    return {"first": first, "again": again, "restored": restored, "size": len(blob), "messages": f.messages}


def task_states(job: dict[str, Any]) -> dict[str, Any]:
    """Several ``state`` jobs in one process, in order."""
    return {"results": [task_state(j) for j in job["jobs"]]}


def task_many(job: dict[str, Any]) -> dict[str, Any]:
    """``count`` instances alive at once, then ``cycles`` instantiate/step/free cycles."""
    h, steps = job["h"], job["steps"]
    alive = [Fmu(job["fmu"], f"i{i}") for i in range(job["count"])]
    results = []
    for i, f in enumerate(alive):
        f.init({job["param"]: job["values"][i % len(job["values"])]})
    for k in range(steps):
        for f in alive:
            assert f.step(k * h, h) == "ok"
    results = [f.get([job["output"]])[0] for f in alive]
    for f in alive:
        f.close()
    cycles = []
    t0 = time.perf_counter()
    for i in range(job["cycles"]):
        f = Fmu(job["fmu"], f"c{i}")
        f.init({job["param"]: job["values"][i % len(job["values"])]})
        for k in range(steps):
            f.step(k * h, h)
        cycles.append(f.get([job["output"]])[0])
        f.close()
    return {
        "alive": results,
        "cycles": cycles,
        "ms_per_cycle": (time.perf_counter() - t0) / max(1, job["cycles"]) * 1e3,
    }


def task_closed_loop(job: dict[str, Any]) -> dict[str, Any]:
    """plant + controller + reference, Jacobi, initial outputs exchanged after initialization."""
    h, n = job["h"], job["steps"]
    comps = {name: Fmu(path, name) for name, path in job["fmus"].items()}
    for name, f in comps.items():
        f.init(job.get("params", {}).get(name, {}))
    conns = job["connections"]  # [src comp, src var, dst comp, dst var]

    def exchange() -> None:
        vals = {(c[0], c[1]): comps[c[0]].get([c[1]])[0] for c in conns}
        for c in conns:
            comps[c[2]].set({c[3]: vals[(c[0], c[1])]})

    record = job["record"]  # [comp, var]
    rows = []
    exchange()
    rows.append([comps[c].get([v])[0] for c, v in record])
    for k in range(n):
        for f in comps.values():
            assert f.step(k * h, h) == "ok", f.messages
        exchange()
        rows.append([comps[c].get([v])[0] for c, v in record])
    for f in comps.values():
        f.close()
    return {"rows": rows}


def task_simulate_one_twice(job: dict[str, Any]) -> dict[str, Any]:
    """fmpy.simulate_fmu twice on one FMU in this process (each call unpacks it anew)."""
    import numpy as np
    from fmpy import simulate_fmu

    out = []
    for _ in range(2):
        r = simulate_fmu(
            job["fmu"], stop_time=job["stop"], output_interval=job["h"], start_values=job.get("params", {})
        )
        out.append(np.array([r[n] for n in r.dtype.names]).T.tolist())
    return {"rows": out}


# -- libcosim ---------------------------------------------------------------------------------
def task_libcosim(job: dict[str, Any]) -> dict[str, Any]:
    """Each of ``runs`` (fmu, params, steps) alone, or connected components (``fmus`` +
    ``connections``): the ``record`` variables after the last step."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)
    h_ns = int(round(job["h"] * 1e9))
    ex = CosimExecution.from_step_size(step_size=h_ns)
    idx, vrs, types = {}, {}, {}
    for name, path in job["fmus"].items():
        idx[name] = ex.add_local_slave(CosimLocalSlave(fmu_path=path, instance_name=name))
        vrs[name] = {v.name.decode(): v.reference for v in ex.slave_variables(idx[name])}
        types[name] = {v.name.decode(): v.type for v in ex.slave_variables(idx[name])}
    for name, params in job.get("params", {}).items():
        for var, value in params.items():
            if types[name][var] == CosimVariableType.INTEGER.value:
                ex.integer_initial_value(idx[name], vrs[name][var], int(value))
            else:
                ex.real_initial_value(idx[name], vrs[name][var], float(value))
    for sc, sv, dc, dv in job.get("connections", []):
        ex.connect_real_variables(idx[sc], vrs[sc][sv], idx[dc], vrs[dc][dv])
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    assert ex.step(job["steps"]), "libcosim step failed"
    out = [obs.last_real_values(idx[c], [vrs[c][v]])[0] for c, v in job["record"]]
    return {"values": out}


# -- ECOS -------------------------------------------------------------------------------------
def _ecospy() -> Any:
    import ctypes
    import glob

    for p in glob.glob(os.path.join(sys.prefix, "lib", "libtbb.so.12*")):
        ctypes.CDLL(p, mode=ctypes.RTLD_GLOBAL)  # libecosc.so needs libtbb.so.12 (PyPI 'tbb' wheel)
        break
    import ecospy

    return ecospy


def task_ecos(job: dict[str, Any]) -> dict[str, Any]:
    ecospy = _ecospy()
    from ecospy import EcosSimulation, EcosSimulationStructure

    ecospy.EcosLib.set_log_level("err")
    ss = EcosSimulationStructure()
    for name, path in job["fmus"].items():
        ss.add_model(name, path)
    params = {f"{c}::{v}": val for c, p in job.get("params", {}).items() for v, val in p.items()}
    if params:
        ss.add_parameter_set("init", params)
    for sc, sv, dc, dv in job.get("connections", []):
        ss.make_real_connection(f"{sc}::{sv}", f"{dc}::{dv}")
    with EcosSimulation(structure=ss, step_size=job["h"]) as sim:
        assert sim.init(parameter_set="init" if params else None)
        sim.step(job["steps"])
        out = [sim.get_real(f"{c}::{v}") for c, v in job["record"]]
        sim.terminate()
    return {"values": out}


def task_simulate_twice(job: dict[str, Any]) -> dict[str, Any]:
    """fmpy's simulate_fmu twice on each FMU, all in this process (each call unpacks the FMU
    to a new folder and deletes it afterwards); both results per FMU."""
    import fmpy

    out, names = {}, {}
    for path in job["fmus"]:
        h = job["h"][path]
        runs = []
        for _ in range(2):
            r = fmpy.simulate_fmu(path, stop_time=job["steps"] * h, output_interval=h, step_size=h)
            runs.append([[float(x) for x in row] for row in r])
            names[path] = list(r.dtype.names)
        out[path] = runs
    return {"runs": out, "names": names}


def main() -> None:
    job = json.loads(Path(sys.argv[1]).read_text(encoding="utf-8"))
    if job.get("block"):  # the FMU must run without these (host needs numpy/scipy only)
        import importlib.abc

        class Blocker(importlib.abc.MetaPathFinder):
            def find_spec(self, name: str, path: Any, target: Any = None) -> Any:
                if name.split(".")[0] in job["block"]:
                    raise ImportError(f"{name} is blocked in this host")
                return None

        sys.meta_path.insert(0, Blocker())
    answer(globals(), job, after=_remove_extracted)


def _remove_extracted() -> None:
    for d in {d for _, d in Fmu._extracted.values()}:
        shutil.rmtree(d, ignore_errors=True)


def answer(tasks: dict[str, Any], job: dict[str, Any], after: Callable[[], None] | None = None) -> None:
    """Run the job's ``task_<name>`` of ``tasks``, print its JSON result as the last line (ok,
    or the traceback) and end the process with ``os._exit`` after flushing (both hosts)."""
    try:
        result = tasks["task_" + job["task"]](job)
        result["ok"] = True
    except Exception:
        result = {"ok": False, "error": traceback.format_exc()}
    if after is not None:
        after()
    sys.stdout.write("\n" + json.dumps(result, allow_nan=True) + "\n")
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)


if __name__ == "__main__":
    main()
