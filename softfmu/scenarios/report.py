"""Running a scenario end to end: results CSV, metrics JSON and the Figs. 3–5 style plots."""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ..plotting import plot_closed_loop, plot_shape_trace
from .scenario import Scenario, load


def progress_bar(label: str, stream: Any = sys.stderr) -> Any:
    """A callback f(fraction) drawing ``label [#####     ] 42 % eta 3 s``."""
    start = time.perf_counter()
    last = [-1]

    def update(frac: float) -> None:
        pct = int(frac * 100)
        if pct == last[0]:
            return
        last[0] = pct
        el = time.perf_counter() - start
        eta = el * (1 - frac) / frac if frac > 0 else 0.0
        bar = "#" * (pct // 4)
        stream.write(f"\r{label} [{bar:<25}] {pct:3d} % eta {eta:5.1f} s")
        if pct >= 100:
            stream.write(f"\r{label} [{'#' * 25}] 100 % in {el:.1f} s\n")
        stream.flush()

    return update


def run_scenario(
    name: str | Path,
    variants: Sequence[str] = (),
    out_dir: str | Path = "out",
    overrides: dict[str, Any] | None = None,
    progress: bool = True,
    loop: str | None = None,
) -> dict[str, Any]:
    """Run, write ``<tag>.csv``, ``<tag>_metrics.json``, ``<tag>.png`` and ``<tag>_shape.png``;
    return the summary (metrics, wall time, real-time factor, paths)."""
    sc: Scenario = load(name, variants, overrides)
    loop = loop or sc.loop
    tag = "_".join([sc.name, *variants, *(["continuous"] if loop != sc.loop else [])])
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    res = sc.run(progress=progress_bar(tag) if progress else None, loop=loop)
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
    model = sc.plant_model()
    title = f"{sc.title} {' '.join(variants)}" + (" (continuous loop)" if loop == "continuous" else "")
    fig = plot_closed_loop(res, out / f"{tag}.png", title=title, names=model.coordinate_names())
    shape = plot_shape_trace(model, res, out / f"{tag}_shape.png", title=title)
    summary["files"] = [str(csv), str(fig), str(shape)]
    tmp = out / f"{tag}_metrics.json.tmp"
    tmp.write_text(json.dumps(summary, indent=2, default=float))
    tmp.replace(out / f"{tag}_metrics.json")
    return summary
