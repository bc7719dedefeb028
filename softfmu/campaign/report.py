"""Judging a campaign and writing its report (from the stored runs alone).

:func:`judge` evaluates every criterion over the stored runs (a run without metrics — error,
crash — fails every criterion).  :func:`write_report` writes into the campaign folder
``report.md`` (with the PNGs beside it), ``report.html`` (the same, self-contained: PNGs
embedded), ``runs.csv`` (one row per run: status, varied values, metrics, timings) and
``summary.json``.
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from . import page
from .sampling import NOMINAL
from .spec import METRICS, CampaignSpec
from .store import RunRecord, Store, write_atomic

_NUMERIC = tuple(m for m in METRICS if m != "diverged")


def judge(spec: CampaignSpec, folder: str | Path) -> tuple[list[dict[str, Any]], bool | None]:
    """Per criterion: passed/total runs, the share required, and the verdict; overall verdict
    (None without criteria).  The verdict needs every run of the campaign stored."""
    with Store(folder) as store:
        recs, nominal = _records(spec, store)
    return _judge(spec, recs, nominal)


def _records(spec: CampaignSpec, store: Store) -> tuple[list[RunRecord], RunRecord | None]:
    """The campaign's runs 0 … n−1 and its nominal run (None if not stored)."""
    recs, nominal = [], None
    for r in store.records():
        if r.idx == NOMINAL:
            nominal = r
        elif 0 <= r.idx < spec.n_runs:
            recs.append(r)
    return recs, nominal


def _judge(
    spec: CampaignSpec, recs: list[RunRecord], nominal: RunRecord | None
) -> tuple[list[dict[str, Any]], bool | None]:
    out = []
    complete = len(recs) == spec.n_runs
    nom = nominal.metrics if nominal is not None else None
    for c in spec.criteria:
        ok = [r.idx for r in recs if c.check(r.metrics, nom)]
        n = len(recs)
        share = len(ok) / n if n else 0.0
        out.append(
            {
                "name": c.name,
                "rule": c.text(nom),
                "passed": len(ok),
                "runs": n,
                "share": share,
                "required": c.fraction,
                "verdict": bool(complete and share >= c.fraction - 1e-12),
                "failing": [r.idx for r in recs if r.idx not in set(ok)],
            }
        )
    return out, (all(x["verdict"] for x in out) if out else None)


def _quantiles(v: np.ndarray) -> dict[str, float]:
    v = v[np.isfinite(v)]
    if not v.size:
        return {k: math.nan for k in ("min", "p5", "median", "p95", "max")} | {"n": 0}
    q = np.percentile(v, [0, 5, 50, 95, 100])
    return {"min": q[0], "p5": q[1], "median": q[2], "p95": q[3], "max": q[4], "n": int(v.size)}


def _g(x: Any) -> str:
    if x is None:
        return "–"
    if isinstance(x, bool):
        return str(x).lower()
    if isinstance(x, int):
        return str(x)
    if isinstance(x, float):
        return "–" if math.isnan(x) else f"{x:.4g}"
    if isinstance(x, list):
        if len(x) > 4:
            a = np.asarray(x, dtype=float)
            return f"[{len(x)} values {a.min():.3g}…{a.max():.3g}]"
        return "[" + ", ".join(_g(v) for v in x) + "]"
    return str(x)


def _flat(params: dict[str, Any]) -> dict[str, Any]:
    out = {}
    for k, v in params.items():
        if isinstance(v, list) and v and all(isinstance(x, int | float) for x in v):
            for j, x in enumerate(v):
                out[f"{k}[{j + 1}]"] = x
        else:
            out[k] = v
    return out


# -- figures ---------------------------------------------------------------------------------------
def _png(fig: Any) -> bytes:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    if fig.get_layout_engine() is None:
        fig.tight_layout()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()


def _histograms(spec: CampaignSpec, recs: list[RunRecord], nominal: RunRecord | None) -> bytes | None:
    from ..plotting import plt

    cols = [m for m in _NUMERIC if any(r.metrics and _finite(r.metrics.get(m)) for r in recs)]
    if not cols:
        return None
    units = _units(spec)
    fig, axes = plt.subplots(1, len(cols), figsize=(3.2 * len(cols), 2.8), squeeze=False)
    for ax, m in zip(axes[0], cols, strict=True):
        v = np.array([r.metrics[m] for r in recs if r.metrics and _finite(r.metrics.get(m))], dtype=float)
        ax.hist(v, bins=min(30, max(5, v.size // 2)), color="#4878a8", alpha=0.85)
        nom = nominal.metrics if nominal is not None else None
        for c in spec.criteria:
            b = c.bound(nom)
            if c.metric == m and isinstance(b, float | int) and not isinstance(b, bool):
                ax.axvline(float(b), color="#c03030", ls="--", lw=1.2, label=f"bound {float(b):.3g}")
        if nom and _finite(nom.get(m)):
            ax.axvline(float(nom[m]), color="k", ls=":", lw=1.2, label="nominal")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
        ax.set_title(m, fontsize=9)
        ax.set_xlabel(f"[{units[m]}]" if m in units else "")
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("runs")
    fig.suptitle(f"{spec.name}: metric distributions over {len(recs)} runs", fontsize=10)
    return _png(fig)


def _scenario(spec: CampaignSpec) -> Any | None:
    """The scenario of a scenario-target campaign (its plant's units, its metric windows), or
    None (an SSP target, or a scenario that no longer loads)."""
    if not spec.target.scenario:
        return None
    try:
        from ..scenarios import load

        return load(spec.target.scenario, list(spec.target.variants))
    except Exception:  # a report is still written without units
        return None


def _units(spec: CampaignSpec) -> dict[str, str]:
    """The unit of each metric, and ``q`` and ``param:<key>`` entries, from the target's plant
    model (the 3D robot's errors combine rad and m; its τ N·m and N); SI when unknown."""
    sc = _scenario(spec)
    model = sc.plant_model() if sc is not None else None
    if model is None:
        q, tau, fields = "SI", "SI", {}
    else:
        q, tau = model.error_unit(), model.input_unit()
        fields = {f"plant.params.{f.name}": f.unit for f in model.Params.FIELDS if f.unit}
    out = {m: q for m in ("rms_e", "rms_e_dist", "e_dist_peak", "q")}
    out |= {"pi_hat_max": "SI, per product", "pi_hat_rel": "× ‖π‖", "tau_peak": tau}
    out |= {f"param:{k}": u for k, u in fields.items()}
    out |= {"param:plant.disturbance.magnitude": "N", "param:plant.disturbance.start": "s"}
    return out


def _windows(spec: CampaignSpec) -> dict[str, float] | None:
    """The nominal run's metric windows and disturbance onset (the scenario's, then the
    campaign's ``[metrics]``), or None when the target names no scenario."""
    sc = _scenario(spec)
    if sc is None:
        return None
    return {**sc.windows(), **spec.windows}


def _finite(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def _envelope(
    spec: CampaignSpec, store: Store, recs: list[RunRecord], worst: list[int], nominal: RunRecord | None
) -> bytes | None:
    from ..plotting import plt

    series: list[tuple[RunRecord, dict[str, np.ndarray]]] = []
    for r in recs:
        s = store.series(r)
        if s is not None and "e_rms" in s and s["time"].size > 1:
            series.append((r, s))
    if not series:
        return None
    t_ref = max((s["time"] for _, s in series), key=lambda t: (t[-1], t.size))  # the longest run
    E = np.full((len(series), t_ref.size), np.nan)
    for j, (_, s) in enumerate(series):
        t, e = s["time"], s["e_rms"]
        inside = t_ref <= t[-1] + 1e-12
        E[j, inside] = np.interp(t_ref[inside], t, e)
    fig, ax = plt.subplots(figsize=(11, 3.8), layout="constrained")
    with np.errstate(all="ignore"):
        lo, p5, med, p95, hi = (np.nanpercentile(E, q, axis=0) for q in (0, 5, 50, 95, 100))
    ax.fill_between(t_ref, lo, hi, color="#4878a8", alpha=0.18, lw=0, label="min–max")
    ax.fill_between(t_ref, p5, p95, color="#4878a8", alpha=0.35, lw=0, label="5–95 %")
    ax.plot(t_ref, med, color="#1f3f66", lw=1.2, label="median")
    for j, (r, _) in enumerate(series):
        if r.idx in worst[:3]:
            ax.plot(t_ref, E[j], lw=0.8, alpha=0.9, label=f"run {r.idx}")
    ns = store.series(nominal) if nominal is not None else None
    if ns is not None and "e_rms" in ns:
        ax.plot(ns["time"], ns["e_rms"], color="k", ls="--", lw=0.9, label="nominal")
    ax.set_yscale("log")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"RMS over channels\nof q_d − q [{_units(spec)['q']}]")
    w = _windows(spec)
    if w is not None:  # the nominal run's windows and onset (a run's own onset may be varied)
        from ..plotting import _mark_events

        _mark_events(ax, w, float(t_ref[-1]), False, label=True)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))  # beside the curves, not on them
    alive = np.isfinite(E).sum(axis=0)
    if alive.min() < len(series):
        ax.set_title(
            f"error envelope ({len(series)} runs; {len(series) - alive[-1]} ended early)", fontsize=10
        )
    else:
        ax.set_title(f"error envelope over {len(series)} runs", fontsize=10)
    return _png(fig)


def _scatter(spec: CampaignSpec, recs: list[RunRecord], metric: str) -> bytes | None:
    from ..plotting import plt

    keys = [d.key for d in spec.parameters if d.kind not in ("index",)]
    pts = [r for r in recs if r.metrics and _finite(r.metrics.get(metric))]
    if not keys or len(pts) < 3:
        return None
    keys = keys[:8]
    units = _units(spec)
    fig, axes = plt.subplots(1, len(keys), figsize=(2.8 * len(keys), 2.6), squeeze=False, sharey=True)
    for ax, k in zip(axes[0], keys, strict=True):
        xs, ys = [], []
        for r in pts:
            v = r.params.get(k)
            try:
                x = float(np.mean(np.asarray(v, dtype=float)))
            except (TypeError, ValueError):
                continue
            xs.append(x)
            ys.append(float(r.metrics[metric]))  # type: ignore[index]
        ax.scatter(xs, ys, s=10, color="#4878a8")
        unit = units.get(f"param:{k}")
        ax.set_xlabel(
            k
            + (" (mean)" if any(isinstance(r.params.get(k), list) for r in pts) else "")
            + (f" [{unit}]" if unit else ""),
            fontsize=7,
        )
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel(f"{metric} [{units[metric]}]" if metric in units else metric)
    fig.suptitle(f"{metric} against the varied values", fontsize=10)
    return _png(fig)


# -- the page --------------------------------------------------------------------------------------
def summarize(spec: CampaignSpec, folder: str | Path) -> dict[str, Any]:
    """The numbers the report shows (also written as summary.json)."""
    with Store(folder) as store:
        recs, nominal = _records(spec, store)
        rerun = int(store.meta("rerun_damaged") or 0)
    criteria, passed = _judge(spec, recs, nominal)
    counts: dict[str, int] = {}
    for r in recs:
        counts[r.status] = counts.get(r.status, 0) + 1
    dist = {
        m: _quantiles(np.array([r.metrics[m] for r in recs if r.metrics and m in r.metrics], dtype=float))
        for m in _NUMERIC
    }
    timing = {
        k: _quantiles(np.array([getattr(r, k) for r in recs if getattr(r, k) is not None], dtype=float))
        for k in ("wall_s", "sim_s", "overhead_s")
    }
    return {
        "name": spec.name,
        "runs": spec.n_runs,
        "stored": len(recs),
        "counts": counts,
        "criteria": criteria,
        "passed": passed,
        "metrics": dist,
        "nominal": None
        if nominal is None
        else {"status": nominal.status, "message": nominal.message, "metrics": nominal.metrics},
        "timings": timing,
        "rerun_damaged": rerun,
    }


def _strict_json(v: Any) -> Any:
    """``v`` with every non-finite float as None (JSON has no NaN or infinity)."""
    if isinstance(v, float | np.floating):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, dict):
        return {k: _strict_json(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_strict_json(x) for x in v]
    if isinstance(v, np.integer):
        return int(v)
    return v


def _rank_metric(spec: CampaignSpec) -> str:
    for c in spec.criteria:
        if c.metric in _NUMERIC:
            return c.metric
    return "rms_e"


def _worst(spec: CampaignSpec, recs: list[RunRecord], n: int = 5) -> list[RunRecord]:
    m = _rank_metric(spec)

    def key(r: RunRecord) -> float:
        if r.status != "ok" or not r.metrics or not _finite(r.metrics.get(m)):
            return math.inf
        return float(r.metrics[m])

    return sorted(recs, key=key, reverse=True)[:n]


def write_report(spec: CampaignSpec, folder: str | Path) -> Path:
    """Write report.md, report.html, runs.csv, summary.json and the PNGs; the HTML's path."""
    folder = Path(folder)
    s = summarize(spec, folder)
    with Store(folder) as store:
        recs, nominal = _records(spec, store)
        worst = _worst(spec, recs)
        made = {
            "histograms.png": _histograms(spec, recs, nominal),
            "envelope.png": _envelope(spec, store, recs, [r.idx for r in worst], nominal),
            "sensitivity.png": _scatter(spec, recs, _rank_metric(spec)),
        }
    figs = {k: v for k, v in made.items() if v is not None}
    for name, data in figs.items():
        write_atomic(folder / name, data)
    _write_csv(folder / "runs.csv", recs)
    summary = json.dumps(_strict_json(s), indent=1, default=_jsonable, allow_nan=False)
    write_atomic(folder / "summary.json", summary.encode())

    ctx = _context(spec, s, recs, worst, list(figs))
    write_atomic(folder / "report.md", page.markdown(ctx).encode())
    path = folder / "report.html"
    write_atomic(path, page.html(ctx, figs).encode())
    return path


def _jsonable(x: Any) -> Any:
    if isinstance(x, np.generic):
        return x.item()
    return str(x)


def _write_csv(path: Path, recs: list[RunRecord]) -> None:
    keys: dict[str, None] = {}
    for r in recs:
        keys.update(dict.fromkeys(_flat(r.params)))
    head = [
        "run",
        "status",
        *keys,
        *METRICS,
        "wall_s",
        "sim_s",
        "overhead_s",
        "attempts",
        "worker",
        "message",
    ]
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(head)
    for r in recs:
        fp = _flat(r.params)
        m = r.metrics or {}
        w.writerow(
            [
                r.idx,
                r.status,
                *(fp.get(k, "") for k in keys),
                *(m.get(k, "") for k in METRICS),
                r.wall_s,
                r.sim_s,
                r.overhead_s,
                r.attempts,
                r.worker,
                r.message.splitlines()[0] if r.message else "",
            ]
        )
    write_atomic(path, buf.getvalue().encode())


def _context(
    spec: CampaignSpec, s: dict[str, Any], recs: list[RunRecord], worst: list[RunRecord], figs: list[str]
) -> dict[str, Any]:
    """What the report says, as plain values for the templates of :mod:`.page`."""
    t = spec.target
    kind, name = page.target_name(t.scenario, t.ssp)
    tm = s["timings"]
    nom = (s["nominal"] or {}).get("metrics") or {}
    rank = _rank_metric(spec)
    keys = [d.key for d in spec.parameters]
    bad = [r for r in recs if r.status != "ok"]

    def first_line(r: RunRecord, n: int) -> str:
        return r.message.splitlines()[0][:n] if r.message else ""

    return {
        "name": spec.name,
        "verdict": {True: "PASS", False: "FAIL", None: None}[s["passed"]],
        "description": spec.description,
        "target": {
            "kind": kind,
            "name": name,
            "variants": list(t.variants),
            "parameter_set": t.parameter_set or "",
            "backend": t.backend,
            "stop_time": f"{t.stop_time:g}" if t.stop_time else "",
            "step_size": f"{t.step_size:g}" if t.step_size else "",
        },
        "stored": s["stored"],
        "runs": s["runs"],
        "counts": ", ".join(f"{v} {k}" for k, v in sorted(s["counts"].items())) or "none",
        "seed": spec.seed,
        "fingerprint": spec.fingerprint(),
        "varied": [
            {"key": d.key, "kind": d.kind, "args": _args_text(d.args), "per_element": d.per_element}
            for d in spec.parameters
        ],
        "fixed": [{"key": k, "value": _g(v)} for k, v in spec.overrides.items()],
        "timing": {
            "wall": f"{tm['wall_s']['median']:.2f}",
            "sim": f"{tm['sim_s']['median']:.2f}",
            "overhead": f"{tm['overhead_s']['median']:.2f}",
        }
        if tm["wall_s"]["n"]
        else None,
        "criteria": [
            {
                "name": c["name"],
                "rule": c["rule"],
                "passing": f"{c['passed']}/{c['runs']} ({c['share']:.0%})",
                "failing": _idx_list(c["failing"]) if c["failing"] else "",
                "required": f"{c['required']:.0%}",
                "verdict": "PASS" if c["verdict"] else "FAIL",
            }
            for c in s["criteria"]
        ],
        "incomplete": s["runs"] - s["stored"] if s["criteria"] and s["stored"] < s["runs"] else 0,
        "rerun_damaged": s.get("rerun_damaged", 0),
        "metrics": [
            [m, _g(nom.get(m)), str(q["n"]), *(_g(q[k]) for k in ("min", "p5", "median", "p95", "max"))]
            for m, q in s["metrics"].items()
        ],
        "nominal_note": f"The nominal run ended {s['nominal']['status']}: {s['nominal']['message'][:300]}"
        if s["nominal"] is not None and s["nominal"]["status"] != "ok"
        else "",
        "figures": [{"name": f} for f in figs],
        "rank": rank,
        "keys": keys,
        "worst": [
            {
                "idx": r.idx,
                "status": r.status,
                "cells": [_g(r.params.get(k)) for k in keys],
                "metric": _g((r.metrics or {}).get(rank)),
                "message": first_line(r, 160),
            }
            for r in worst
        ],
        "unfinished": [{"idx": r.idx, "status": r.status, "message": first_line(r, 300)} for r in bad[:50]],
        "more_unfinished": max(0, len(bad) - 50),
    }


def _idx_list(ix: list[int], n: int = 12) -> str:
    return ", ".join(str(i) for i in ix[:n]) + (f", … ({len(ix)} in all)" if len(ix) > n else "")


def _args_text(a: dict[str, Any]) -> str:
    return "(" + ", ".join(f"{k} {_g(v)}" for k, v in a.items()) + ")" if a else ""
