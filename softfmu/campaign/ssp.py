"""SSP targets: runs of an SSP through the co-simulation master :func:`softfmu.cosim.run_ssp`.

Keys are FMU variables ``component.variable`` (``plant.m[1]``); ``plant.m[*]`` names every
element of a vector at once (one value per element, sampled like a scenario's vector key).
Nominal values: the parameter set's (``[target] parameter_set``, default each element's first
binding), else the FMU's start value.  The metric windows come from ``[metrics]``
(``t_transient``, ``t_dist``, ``t_recover``), defaulting to the scenario the SSP was generated
from when ``[target] scenario`` names it — otherwise give them.
"""

from __future__ import annotations

import math
import re
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ParameterError
from ..variables import split_index
from .spec import CampaignSpec

_STAR = re.compile(r"^(?P<base>[^\[\]]+)\[\*\]$")


def _cosim() -> Any:
    try:
        from .. import cosim
    except ImportError as exc:
        raise ParameterError(
            "SSP campaigns need the co-simulation master softfmu.cosim.run_ssp, which this install lacks."
        ) from exc
    return cosim


class SspPlan:
    """Runs of an SSP target: each run is the parameter set with the run's overrides."""

    def __init__(self, spec: CampaignSpec) -> None:
        self.spec = spec
        assert spec.target.ssp is not None
        self.path = spec.target.ssp
        self.nominal_values = self._nominal_values()
        for d in spec.parameters:
            for name in self._expand(d.key):
                if name not in self.nominal_values:
                    raise ParameterError(f"Campaign: {d.key!r}: the SSP has no parameter {name!r}.")

    def _nominal_values(self) -> dict[str, Any]:
        """``component.variable`` → the value a run without overrides starts from."""
        _cosim()
        from ..cosim.master import applied_parameters, load_fmus
        from ..cosim.ssp import open_ssp, settable

        with open_ssp(self.path) as system:
            fmus = load_fmus(system)
            chosen = applied_parameters(system, fmus, self.spec.target.parameter_set)
            out: dict[str, Any] = {}
            for comp, info in fmus.items():
                for v in info.variables.values():
                    if settable(v) and v.causality == "parameter":
                        out[f"{comp}.{v.name}"] = v.start
                for name, value in chosen.get(comp, {}).items():
                    out[f"{comp}.{name}"] = value
        return out

    def _expand(self, key: str) -> list[str]:
        m = _STAR.match(key)
        if not m:
            return [key]
        base = m.group("base")
        indexed = {k: split_index(k) for k in self.nominal_values}
        names = [k for k, (b, i) in indexed.items() if b == base and i is not None]
        if not names:
            raise ParameterError(f"Campaign: {key!r}: the SSP has no parameters {base}[1..].")
        return sorted(names, key=lambda k: indexed[k][1] or 0)

    def nominal(self, key: str) -> Any:
        names = self._expand(key)
        if _STAR.match(key):
            return [float(self.nominal_values[n]) for n in names]
        return self.nominal_values.get(key)

    def values(self, run_index: int) -> dict[str, Any]:
        from .sampling import NOMINAL

        if run_index == NOMINAL:
            return {}
        s = self.spec
        grid = s.grid_point(run_index)
        return {
            d.key: d.sample(s.rng(run_index, d.key), self.nominal(d.key), run_index, grid.get(d.key))
            for d in s.parameters
        }

    def overrides(self, values: dict[str, Any]) -> dict[str, Any]:
        out: dict[str, Any] = dict(self.spec.overrides)
        for key, v in values.items():
            names = self._expand(key)
            if _STAR.match(key):
                vec = np.broadcast_to(np.asarray(v, dtype=float), (len(names),))
                out.update({n: float(x) for n, x in zip(names, vec, strict=True)})
            else:
                out[key] = v
        return out

    def windows(self) -> dict[str, float]:
        w = {"t_transient": 0.0, "t_dist": math.inf, "t_recover": 0.0}
        start = self.nominal_values.get("plant.dist_start")
        if self.nominal_values.get("plant.dist_magnitude") and start is not None:
            w["t_dist"] = float(start)
        w.update(self.spec.windows)
        return w

    def task(self, run_index: int) -> dict[str, Any]:
        from .sampling import _plain

        values = self.values(run_index)
        t = self.spec.target
        over = self.overrides(values)
        w = self.windows()
        if "plant.dist_start" in over and "t_dist" not in self.spec.windows:
            w["t_dist"] = float(over["plant.dist_start"])
        return {
            "index": run_index,
            "backend": "ssp",
            "ssp": self.path,
            "parameter_set": t.parameter_set,
            "stop_time": t.stop_time,
            "step_size": t.step_size,
            "algorithm": t.algorithm,
            "overrides": _plain(over),
            "params": _plain(values),
            "windows": w,
            "timeout": t.timeout,
            "max_samples": self.spec.max_samples,
            "signals": list(self.spec.signals) if self.spec.signals is not None else None,
        }

    def prepare(self, folder: Path) -> str | None:
        return None  # the SSP is the system


def run_ssp_job(job: dict[str, Any], timings: dict[str, float]) -> Any:
    """One SSP run (in the run's own process, :mod:`.child`): its CosimResult (rows on disk)."""
    cosim = _cosim()
    t0 = time.perf_counter()
    first: list[tuple[float, float]] = []

    def progress(frac: float) -> None:  # the first report marks the end of loading
        if not first:
            first.append((time.perf_counter(), frac))

    res = cosim.run_ssp(
        job["ssp"],
        job.get("parameter_set"),
        stop_time=job.get("stop_time"),
        step_size=job.get("step_size"),
        algorithm=job.get("algorithm") or "jacobi",
        overrides=job.get("overrides") or {},
        progress=progress,
        log=None,
    )
    t1 = time.perf_counter()
    if first:  # the steps before the first report (≤ 0.5 % of the run) are counted as stepping
        t_first, frac = first[0]
        stepping = (t1 - t_first) / max(1e-9, 1.0 - frac)
        timings["load_s"] = max(0.0, (t1 - t0) - stepping)
        timings["sim_s"] = stepping
    else:
        timings["sim_s"] = t1 - t0
    return res
