"""One run, on whatever executes it (a local pool process or a Dask worker): :func:`execute`.

``execute(task) -> result`` is the only function an executor calls.  Back-ends:

* ``fmu``: the scenario's plant, controller and reference FMUs (the campaign's system,
  :mod:`.system`) under the co-simulation master :func:`softfmu.cosim.run_ssp`, in a process
  of its own (``python -m softfmu.campaign.child``; docs/fmus.md: pythonfmu can break the process
  that hosts it);
* ``native``: the same with the native twins of those FMUs (:mod:`softfmu.native`);
* ``ssp``: an SSP through the same master, in a process of its own as well;
* ``monolithic``: the library's closed loop (:mod:`softfmu.sim.closed_loop`) in this process.

Whatever happens in the run, ``execute`` returns a result (``status`` ok, diverged, error or
crashed, with the reason in ``message``); only a failure of the executor itself raises.
"""

from __future__ import annotations

import json
import math
import os
import socket
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path
from typing import Any

from .. import tempdirs
from ..cliutil import parse_result
from ..errors import ParameterError, SoftFMUError
from .store import pack_series

CHILD = "softfmu.campaign.child"


def worker_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def execute(task: dict[str, Any]) -> dict[str, Any]:
    """Run one task (see :meth:`softfmu.campaign.sampling.ScenarioPlan.task`)."""
    t0 = time.perf_counter()
    base = {"index": task["index"], "params": task.get("params", {}), "worker": worker_name()}
    try:
        if task["backend"] == "monolithic":
            out = _monolithic(task)
        elif task["backend"] in ("fmu", "native"):
            out = _in_child(_fmu_job(task), task)
        elif task["backend"] == "ssp":
            out = _in_child({**task, "kind": "ssp"}, task)
        else:
            raise ParameterError(f"Backend must be 'ssp' or 'monolithic', got {task['backend']!r}.")
    except Exception as exc:
        out = {"status": "error", "message": f"{type(exc).__name__}: {exc}", "metrics": None}
        if not _is_user_error(exc):
            out["message"] += "\n" + traceback.format_exc(limit=8)
        out.setdefault("timings", {})
    if out.get("metrics") and task.get("scenario"):
        out["metrics"].update(_pi_metrics(task, out["metrics"]))
    out["timings"]["wall_s"] = time.perf_counter() - t0
    return {**base, **out}


def _pi_metrics(task: dict[str, Any], m: dict[str, Any]) -> dict[str, float]:
    """``pi_norm``: ‖π‖ of the run's true plant, as the controller's regressor counts its
    parameters (the controller's model class and regressor variant at the plant's values);
    ``pi_hat_rel`` = ``pi_hat_max`` / ``pi_norm``: how far π̂ strays, relative to the size of
    what it estimates (dimensionless, comparable across scenarios)."""
    try:
        import numpy as np

        from ..scenarios import load
        from ..scenarios.scenario import _params

        sc = load(task["scenario"], task["variants"], task["overrides"])
        cls = sc.model_class("controller")
        plant = sc.data["plant"].get("params", {})
        names = {f.name for f in cls.Params.FIELDS}
        n = int(sc.data["controller"].get("n", sc.data["plant"].get("n", 1)))
        params = _params(cls.Params, n, {k: v for k, v in plant.items() if k in names}, "the true plant")
        pi = cls(params).pi(variant=sc.data["controller"].get("variant", "auto"))
        norm = float(np.linalg.norm(pi))
    except Exception:  # a plant without such a model (or bad values): no relative metric
        return {}
    rel = float(m["pi_hat_max"]) / norm if norm > 0 and m.get("pi_hat_max") is not None else math.nan
    return {"pi_norm": norm, "pi_hat_rel": rel}


def _is_user_error(exc: Exception) -> bool:
    return isinstance(exc, SoftFMUError)


def _monolithic(task: dict[str, Any]) -> dict[str, Any]:
    from ..scenarios import load
    from ..sim.closed_loop import simulate

    t0 = time.perf_counter()
    sc = load(task["scenario"], task["variants"], task["overrides"])
    plant, ctrl, ref = sc.plant(), sc.controller(), sc.reference()
    t1 = time.perf_counter()
    res = simulate(plant, ctrl, ref, sc.h, sc.t_end, sc.experiment.get("scheme", "jacobi"))
    t2 = time.perf_counter()
    m = sc.metrics(res)
    series = pack_series(res, task["max_samples"], _signals(task))
    return {
        "status": res.status,
        "message": res.message,
        "metrics": m.as_dict(),
        "series": series,
        "timings": {"setup_s": t1 - t0, "sim_s": t2 - t1, "post_s": time.perf_counter() - t2},
    }


def _signals(task: dict[str, Any]) -> tuple[str, ...] | None:
    return tuple(task["signals"]) if task.get("signals") is not None else None


def _fmu_job(task: dict[str, Any]) -> dict[str, Any]:
    """The child's job: the campaign's system (or this machine's copy of it, on a cluster
    without a shared file system) with every parameter of the run as an override."""
    from ..scenarios import load
    from .system import ensure_system, run_overrides

    sc = load(task["scenario"], task["variants"], task["overrides"])
    native = task["backend"] == "native"
    system = ensure_system(task["scenario"], task["variants"], task.get("system"), native)
    return {
        "kind": "ssp",
        "ssp": system,
        "parameter_set": None,
        "stop_time": sc.t_end,
        "step_size": sc.h,
        "algorithm": sc.experiment.get("scheme", "jacobi"),
        "overrides": run_overrides(sc, system),
        "windows": sc.windows(),
        "max_samples": task["max_samples"],
        "signals": task.get("signals"),
    }


def _in_child(job: dict[str, Any], task: dict[str, Any]) -> dict[str, Any]:
    """Run ``job`` in ``python -m softfmu.campaign.child``; its result, or ``crashed``."""
    # the child ends with os._exit (no clean-up of its own): its TMPDIR is this folder, which
    # goes when the child is done, whatever the child unpacked into it
    with tempfile.TemporaryDirectory(prefix="run-", dir=tempdirs.process_dir()) as tmp:
        job = {**job, "series_path": str(Path(tmp) / "series.npz"), "parent": os.getpid()}
        job_path = Path(tmp) / "job.json"
        job_path.write_text(json.dumps(job), encoding="utf-8")
        spawned = time.time()
        env = dict(os.environ, SOFTFMU_SPAWNED=repr(spawned), TMPDIR=tmp)
        for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
            env.setdefault(var, "1")
        try:
            proc = subprocess.run(
                [sys.executable, "-m", CHILD, str(job_path)],
                capture_output=True,
                encoding="utf-8",
                timeout=float(task.get("timeout") or 3600.0),
                env=env,
            )
        except subprocess.TimeoutExpired as exc:
            return {
                "status": "crashed",
                "message": f"timed out after {exc.timeout:g} s (the run's process was killed)",
                "metrics": None,
                "timings": {},
            }
        result = parse_result(proc.stdout)
        series_path = Path(job["series_path"])
        if result is None or (result.get("series") and not series_path.exists()):
            how = f"signal {-proc.returncode}" if proc.returncode < 0 else f"exit status {proc.returncode}"
            return {
                "status": "crashed",
                "message": f"the run's process died ({how}): {proc.stderr[-1500:].strip()}",
                "metrics": None,
                "timings": {},
            }
        if result.get("series"):
            result["series"] = series_path.read_bytes()
        else:
            result["series"] = None
        result.setdefault("timings", {})
        return dict(result)
