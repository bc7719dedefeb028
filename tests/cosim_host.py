"""Host side of the co-simulation tests: runs SSPs in the softfmu master, libcosim and ECOS, in
a process of its own (pythonfmu can break the process that hosts it, and libcosim aborts the
process when an FMU fails to initialize; docs/fmus.md).

``python tests/cosim_host.py JOB.json`` prints one JSON line last; series go to ``job["npz"]``.
A job is ``{"task": name, ...}``, see the ``task_*`` functions.  Ends with ``os._exit``.
"""

from __future__ import annotations

import contextlib
import io
import json
import sys
import traceback
from pathlib import Path
from typing import Any

import numpy as np

# run as a script from tests/: the ECOS loader and the answer of the FMU host serve both
from fmu_host import _ecospy, answer  # noqa: E402


def _jsonable(x: Any) -> Any:
    try:
        json.dumps(x)
        return x
    except TypeError:
        if isinstance(x, dict):
            return {str(k): _jsonable(v) for k, v in x.items()}
        if isinstance(x, list | tuple):
            return [_jsonable(v) for v in x]
        return str(x)


def task_master(job: dict[str, Any]) -> dict[str, Any]:
    """run_ssp with the job's keyword arguments; series to job["npz"]."""
    from softfmu.cosim import run_ssp

    kw = {
        k: job[k]
        for k in (
            "parameter_set",
            "stop_time",
            "step_size",
            "algorithm",
            "order",
            "overrides",
            "record",
            "allow_unconnected",
        )
        if k in job
    }
    res = run_ssp(job["ssp"], log=None, **kw)
    if job.get("csv"):
        res.to_csv(job["csv"])
    np.savez(job["npz"], t=res.t, data=res.data, names=np.array(res.names))
    return {
        "status": res.status,
        "message": res.message,
        "info": _jsonable({k: v for k, v in res.info.items() if k != "components"}),
        "parameters": _jsonable(res.parameters),
        "messages": [[m.instance, m.status, m.message] for m in res.messages],
    }


def task_fmpy_example(job: dict[str, Any]) -> dict[str, Any]:
    """examples/fmpy_master.py with its PLANT line set to job["plant"], against run_ssp of the
    same system: the largest difference of any output and whether the times are equal."""
    import types

    from softfmu.cosim import run_ssp

    src = Path(job["example"]).read_text(encoding="utf-8")
    line = 'PLANT = "pendulum_pcc"'
    assert src.count(line) == 1, "the example's PLANT line changed"
    mod = types.ModuleType("fmpy_master")
    mod.__file__ = job["example"]
    exec(compile(src.replace(line, f'PLANT = "{job["plant"]}"'), job["example"], "exec"), mod.__dict__)
    t, y = mod.run(job["stop_time"])
    res = run_ssp(job["ssp"], stop_time=job["stop_time"], log=None)
    common = [n for n in res.names if n in y]
    return {
        "same_t": bool(np.array_equal(t, res.t)),
        "n_common": len(common),
        "n_master": len(res.names),
        "max_diff": max(float(np.abs(y[n] - res[n]).max()) for n in common),
        "plant_fmu": str(mod.FMUS["plant"]),
    }


def task_masters(job: dict[str, Any]) -> dict[str, Any]:
    return {"results": [task_master(j) for j in job["jobs"]]}


def task_libcosim(job: dict[str, Any]) -> dict[str, Any]:
    """The SSP in libcosim (it applies every component's first parameter binding), stepped one
    step at a time; ``record`` [[component, variable], ...] after steps 1..steps (libcosim
    initializes inside its first step, so there is no row for t0 here)."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    h_ns = int(round(job["h"] * 1e9))
    ex = CosimExecution.from_ssp_file(job["ssp"], step_size=h_ns)
    idx = {s.name.decode(): s.index for s in ex.slave_infos()}
    vrs = {c: {v.name.decode(): v.reference for v in ex.slave_variables(i)} for c, i in idx.items()}
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    by_comp: dict[str, list[int]] = {}
    for c, v in job["record"]:
        by_comp.setdefault(c, []).append(vrs[c][v])

    def row() -> list[float]:
        vals = {c: obs.last_real_values(idx[c], refs) for c, refs in by_comp.items()}
        pos = {c: 0 for c in by_comp}
        out = []
        for c, _ in job["record"]:
            out.append(vals[c][pos[c]])
            pos[c] += 1
        return out

    rows, times = [], []
    for _ in range(job["steps"]):
        assert ex.step(1), "libcosim step failed"
        rows.append(row())
        times.append(ex.status().current_time)
    np.savez(job["npz"], rows=np.array(rows), t_ns=np.array(times))
    return {}


def task_ecos(job: dict[str, Any]) -> dict[str, Any]:
    """The SSP folder in ECOS with ``init(parameter_set=...)``; ``record`` after every step."""
    ecospy = _ecospy()
    from ecospy import EcosSimulation, SimulationListener

    ecospy.EcosLib.set_log_level("err")
    names = [f"{c}::{v}" for c, v in job["record"]]
    rows: list[list[float]] = []
    times: list[float] = []
    with EcosSimulation(ssp_path=job["ssp"], step_size=job["h"]) as sim:

        class Rec(SimulationListener):  # type: ignore[misc]
            def post(self, info: Any) -> None:
                rows.append([sim.get_real(n) for n in names])
                times.append(info.time)

        sim.add_listener("rec", Rec())
        assert sim.init(parameter_set=job.get("parameter_set"))
        rows.append([sim.get_real(n) for n in names])
        times.append(0.0)
        sim.step(job["steps"])
        sim.terminate()
    np.savez(job["npz"], rows=np.array(rows), t=np.array(times))
    return {}


def task_cli(job: dict[str, Any]) -> dict[str, Any]:
    """softfmu.cli.main on each argv in this process: exit code, stdout, stderr, and whether an
    exception escaped (a traceback)."""
    from softfmu.cli import main

    out = []
    for argv in job["cases"]:
        o, e = io.StringIO(), io.StringIO()
        escaped = ""
        with contextlib.redirect_stdout(o), contextlib.redirect_stderr(e):
            try:
                rc = main(argv)
            except SystemExit as exc:  # argparse
                rc = int(exc.code or 0)
            except BaseException:
                rc, escaped = -1, traceback.format_exc()
        out.append(
            {"argv": argv, "rc": rc, "stdout": o.getvalue(), "stderr": e.getvalue(), "escaped": escaped}
        )
    return {"cases": out}


def main() -> None:
    answer(globals(), json.loads(Path(sys.argv[1]).read_text(encoding="utf-8")))


if __name__ == "__main__":
    main()
