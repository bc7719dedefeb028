"""Campaign benchmark: throughput with 1 and with 2 workers, and the per-run overhead.

``softfmu campaign FILE --bench`` runs the campaign (its runs and its nominal run) into
temporary folders with a local pool of 1 and of ``workers`` (default 2) processes, twice each
(order 1, 2, 2, 1), and reports runs per minute (best of each) and their ratio; then the
overhead of one run, from the 1-worker campaign's stored timings (median): interpreter start
of the run's process, imports, FMU load (instantiate, initialize), metrics and series, and
everything around the simulation (wall − simulation); and the wall time of a run of one step
(pure overhead).  The figures go to stdout and ``out/bench_campaign.json``.
"""

from __future__ import annotations

import json
import os
import statistics
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from .. import tempdirs
from .engine import run_campaign
from .spec import CampaignSpec
from .store import Store


def _timings(folder: Path) -> dict[str, float]:
    with Store(folder) as st:
        recs = [r for r in st.records() if r.status == "ok"]
    keys = sorted({k for r in recs for k in r.timings})
    out = {k: statistics.median(r.timings[k] for r in recs if k in r.timings) for k in keys}
    out["overhead_s"] = statistics.median(r.overhead_s for r in recs if r.overhead_s is not None)
    return out


def measure(spec: CampaignSpec, workers: int = 2, rounds: int = 2) -> dict[str, Any]:
    """Throughput with 1 and ``workers`` processes, measured in the order 1, w, w, 1 (ABBA, so
    a drift in the machine's load hits both alike); the best of each is reported (on a shared
    machine, a slower repeat measures the other load, not the campaign)."""
    res: dict[str, Any] = {"campaign": spec.name, "runs": spec.n_runs + 1, "backend": spec.target.backend}
    res["load_average_before"] = os.getloadavg()[0]
    order = [1, workers, workers, 1] * (rounds // 2) if rounds > 1 else [1, workers]
    walls: dict[int, list[float]] = {1: [], workers: []}
    with tempfile.TemporaryDirectory(prefix="bench-", dir=tempdirs.process_dir()) as tmp:
        for k, n in enumerate(order):
            folder = Path(tmp) / f"w{n}_{k}"
            t0 = time.perf_counter()
            out = run_campaign(spec, folder, workers=n, progress=None, report=False)
            walls[n].append(time.perf_counter() - t0)
            res[f"counts_{n}"] = out.counts
            if n == 1 and "per_run_1" not in res:
                res["per_run_1"] = _timings(folder)
        for n in (1, workers):
            res[f"wall_s_{n}"] = min(walls[n])
            res[f"walls_{n}"] = walls[n]
            res[f"runs_per_min_{n}"] = 60.0 * (spec.n_runs + 1) / min(walls[n])
        res["speedup"] = res[f"runs_per_min_{workers}"] / res["runs_per_min_1"]
        res["speedup_median"] = statistics.median(walls[1]) / statistics.median(walls[workers])
        # a run of one step: what a run costs besides its simulation
        h = spec.target.step_size
        if h is None and spec.target.scenario is not None:
            from ..scenarios import load

            h = load(spec.target.scenario, list(spec.target.variants)).h
        one = replace(spec, target=replace(spec.target, stop_time=h), runs=4, parameters=())
        run_campaign(one, Path(tmp) / "one", workers=1, progress=None, report=False)
        with Store(Path(tmp) / "one") as st:
            res["one_step_run_s"] = statistics.median(r.wall_s for r in st.records() if r.wall_s is not None)
    res["workers"] = workers
    res["load_average_after"] = os.getloadavg()[0]
    return res


def main(spec: CampaignSpec, workers: int | None = None) -> int:
    w = workers or 2
    print(
        f"benchmark: campaign {spec.name}, {spec.n_runs + 1} runs ({spec.target.backend}), "
        f"1 and {w} workers ..."
    )
    r = measure(spec, w)
    p1 = r["per_run_1"]
    lines = [
        f"1 worker : {r['wall_s_1']:7.1f} s  {r['runs_per_min_1']:6.1f} runs/min",
        f"{w} workers: {r[f'wall_s_{w}']:7.1f} s  {r[f'runs_per_min_{w}']:6.1f} runs/min  "
        f"speed-up {r['speedup']:.2f}x (best of {len(r['walls_1'])}; medians: {r['speedup_median']:.2f}x)",
        "per run (1 worker, median): "
        + ", ".join(f"{k} {v:.3f} s" for k, v in p1.items() if k.endswith("_s")),
        f"a run of one step: {r['one_step_run_s']:.3f} s (process start, imports, FMU load, teardown)",
        f"load average {r['load_average_before']:.2f} before, {r['load_average_after']:.2f} after",
    ]
    print("\n".join(lines))
    out = Path("out")
    out.mkdir(exist_ok=True)
    (out / "bench_campaign.json").write_text(json.dumps(r, indent=1, default=str), encoding="utf-8")
    print(f"wrote {out / 'bench_campaign.json'}")
    return 0
