"""Running a scenario end to end: results CSV, metrics JSON and the Figs. 3–5 style plots."""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ..fileio import write_atomic
from ..plotting import plot_closed_loop, plot_shape_trace
from ..progress import fraction_bar
from .scenario import Scenario, load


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
    tag = "_".join([sc.name, *variants, *(["continuous"] if loop != sc.loop else [])])
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    res = sc.run(progress=fraction_bar(tag) if progress else None, loop=loop)
    wall = time.perf_counter() - t0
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
        "real_time_factor": float(res.t[-1]) / wall,
        "metrics": m.as_dict(),
    }
    csv = res.to_csv(out / f"{tag}.csv")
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
