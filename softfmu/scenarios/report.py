"""Running a scenario end to end: results CSV, metrics JSON and the Figs. 3–5 style plots."""

from __future__ import annotations

import json
import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ..fileio import write_atomic
from ..plotting import plot_closed_loop, plot_shape_trace
from ..progress import fraction_bar
from .scenario import Scenario, load


def run_tag(sc: Scenario, variants: Sequence[str]) -> str:
    """The run's file names: the scenario and its variants joined by ``_``, or by ``+`` where
    ``_`` would name another variant (``paper`` + ``continuous`` against ``paper_continuous``)."""
    own = set(sc.data.get("variants", {}))
    if len(variants) > 1 and any(
        "_".join(variants[i:j]) in own for i in range(len(variants)) for j in range(i + 2, len(variants) + 1)
    ):
        return "_".join([sc.name, "+".join(variants)])
    return "_".join([sc.name, *variants])


def run_scenario(
    name: str | Path,
    variants: Sequence[str] = (),
    out_dir: str | Path = "out",
    overrides: dict[str, Any] | None = None,
    progress: bool = True,
    loop: str | None = None,
    plots: bool = True,
) -> dict[str, Any]:
    """Run, write ``<tag>.csv``, ``<tag>_summary.json``, ``<tag>.png`` and ``<tag>_shape.png``
    (the names ``softfmu run`` writes; no figures with ``plots`` false);
    return the summary (metrics, wall time, real-time factor, paths)."""
    sc: Scenario = load(name, variants, overrides)
    loop = loop or sc.loop
    tag = run_tag(sc, [*variants, *(["continuous"] if loop != sc.loop else [])])
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    load0 = os.getloadavg()[0]
    t0, c0 = time.perf_counter(), time.process_time()
    res = sc.run(progress=fraction_bar(tag) if progress else None, loop=loop)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    m = sc.metrics(res)
    summary: dict[str, Any] = {
        "scenario": sc.name,
        "variants": list(variants),
        "status": res.status,
        "message": res.message,
        "t_end": float(res.t[-1]),
        "h": sc.h,
        "loop": loop,
        "integrator": {k: res.info[k] for k in ("substeps", "rejected") if k in res.info},
        "wall_s": wall,
        "cpu_s": cpu,
        "load_average": [load0, os.getloadavg()[0]],  # 1-minute load average at start and end
        "real_time_factor": float(res.t[-1]) / wall,
        "metrics": m.as_dict(),
    }
    csv_bar = fraction_bar(f"{tag}: writing the CSV") if progress else None
    csv = res.to_csv(out / f"{tag}.csv", progress=csv_bar)
    files = [csv]
    if plots:
        model = sc.plant_model()
        title = f"{sc.title} {' '.join(variants)}" + (" (continuous loop)" if loop == "continuous" else "")
        windows = sc.windows()
        files.append(plot_closed_loop(res, out / f"{tag}.png", title=title, model=model, windows=windows))
        files.append(plot_shape_trace(model, res, out / f"{tag}_shape.png", title=title))
    js = out / f"{tag}_summary.json"
    summary["files"] = [*map(str, files), str(js)]
    write_atomic(js, json.dumps(summary, indent=2, default=float))
    return summary
