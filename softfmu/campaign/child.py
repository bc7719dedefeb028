"""The process of one FMU run: ``python -m softfmu.campaign.child JOB.json``.

It dies with its parent (``PR_SET_PDEATHSIG``: a killed worker leaves no orphan FMU host),
runs the job, writes the series file, prints one JSON line and ends with ``os._exit`` after
flushing (pythonfmu's intermittent exit-time heap corruption, docs/fmus.md).  Timings: ``spawn_s``
(interpreter start until here), ``import_s``, ``load_s`` (reading the SSP, FMU extract,
instantiate, initialize: until the master's first progress report), ``sim_s`` (the stepping
loop), ``post_s`` (metrics, series).
"""

from __future__ import annotations

import time

_T_MAIN = time.time()

import ctypes  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import os  # noqa: E402
import signal  # noqa: E402
import sys  # noqa: E402
import traceback  # noqa: E402
from pathlib import Path  # noqa: E402
from types import SimpleNamespace  # noqa: E402
from typing import Any  # noqa: E402

from ..cliutil import emit_result  # noqa: E402
from ..errors import ParameterError  # noqa: E402


def _die_with_parent(parent: int | None) -> None:
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    if parent is not None and os.getppid() != parent:  # the parent died before the prctl
        os._exit(1)


def run_job(job: dict[str, Any]) -> dict[str, Any]:
    t0 = time.perf_counter()
    from ..sim.metrics import metrics
    from .store import pack_series

    timings: dict[str, float] = {}
    if job["kind"] == "ssp":
        from .ssp import run_ssp_job

        timings["import_s"] = time.perf_counter() - t0
        res = run_ssp_job(job, timings)
    else:
        raise ParameterError(f"Job kind must be 'ssp' or 'monolithic', got {job['kind']!r}.")
    t1 = time.perf_counter()
    w = job["windows"]
    m = metrics(res, w["t_transient"], w.get("t_dist", math.inf), w["t_recover"])
    signals = tuple(job["signals"]) if job.get("signals") is not None else None
    sig = res.signals  # views of the rows on disk
    if "controller.pi_hat" not in sig:  # a controller without estimates: an empty π̂
        import numpy as np

        sig["controller.pi_hat"] = np.zeros((len(res.t), 0))
    data = pack_series(SimpleNamespace(t=res.t, signals=sig), job["max_samples"], signals)
    from .store import write_atomic

    write_atomic(Path(job["series_path"]), data)
    timings["post_s"] = time.perf_counter() - t1
    return {
        "status": res.status,
        "message": res.message,
        "metrics": m.as_dict(),
        "series": True,
        "timings": timings,
    }


def main() -> None:
    job = json.loads(Path(sys.argv[1]).read_text(encoding="utf-8"))
    _die_with_parent(job.get("parent"))
    spawned = float(os.environ.get("SOFTFMU_SPAWNED", _T_MAIN))
    try:
        out = run_job(job)
    except Exception as exc:
        from ..errors import SoftFMUError

        msg = f"{type(exc).__name__}: {exc}"
        if not isinstance(exc, SoftFMUError):
            msg += "\n" + traceback.format_exc(limit=8)
        out = {"status": "error", "message": msg, "metrics": None, "series": False, "timings": {}}
    out["timings"]["spawn_s"] = _T_MAIN - spawned
    emit_result(out)


if __name__ == "__main__":
    main()
