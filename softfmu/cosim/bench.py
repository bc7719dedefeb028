"""Benchmark: each scenario's SSP through its three FMUs and the master, against the library's
monolithic closed loop (``Scenario.run()``, the same sampling and results).

Each co-simulation runs the whole experiment (every output recorded, as ``softfmu run``) in a
fresh process; the real-time factor is simulated time / wall time of the stepping loop.  Each
is repeated ``runs`` times (fresh processes; the library's run as often, in this process) and
the best is reported with the median beside it: on a shared machine the best is the cost of
the work, the median what a user sees.  A second, instrumented run of up to 2000 steps splits
a step into the FMUs' calls (doStep, getReal, setReal per component) and the master's own work
(exchange, recording, loop).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from .. import tempdirs
from ..cliutil import emit_result, parse_result
from ..errors import FMUError, ParameterError, did_you_mean

#: (system, parameter set) pairs measured by default
RUNS = (
    ("robot3d", "nominal"),
    ("planar", "nominal"),
    ("planar", "high"),
    ("pendulum_affine", "nominal"),
    ("pendulum_affine", "k4"),
    ("pendulum_pcc", "nominal"),
    ("pendulum_pcc", "k4"),
)


def select_runs(names: list[str]) -> tuple[tuple[str, str], ...]:
    """The (system, set) pairs of ``RUNS`` named ``system`` or ``system:set``; all if none."""
    if not names:
        return RUNS
    out: list[tuple[str, str]] = []
    for item in names:
        name, _, set_name = item.partition(":")
        hits = [r for r in RUNS if r[0] == name and (not set_name or r[1] == set_name)]
        if not hits:
            known = [f"{s}:{p}" for s, p in RUNS]
            raise ParameterError(
                f"softfmu bench --system {item!r} is none of the measured runs."
                f"{did_you_mean(item, [*known, *(s for s, _ in RUNS)])} Runs: {', '.join(known)}."
            )
        out.extend(h for h in hits if h not in out)
    return tuple(out)


def _child(job: dict[str, Any]) -> dict[str, Any]:
    """In a fresh process: the full run, then an instrumented short one."""
    from . import instance as M
    from .master import run_ssp

    res = run_ssp(job["ssp"], job["set"], log=None)
    out: dict[str, Any] = {
        "status": res.status,
        "n_steps": res.info["n_steps"],
        "h": res.info["h"],
        "t_end": float(res.t[-1]),
        "loop_s": res.info["loop_s"],
    }
    acc: dict[str, float] = defaultdict(float)
    orig = M.Instance.__init__
    pc = time.perf_counter

    def init(self: Any, name: str, info: Any, cb: Any, log_of: Any) -> None:
        orig(self, name, info, cb, log_of)
        for attr in ("do_step", "get_real", "set_real"):
            f = getattr(self, attr)

            def timed(*a: Any, f: Any = f, key: str = f"{name}.{attr}") -> Any:
                t = pc()
                r = f(*a)
                acc[key] += pc() - t
                return r

            setattr(self, attr, timed)

    # the cost of the timing wrapper itself, taken out of the master's share
    def nop(*a: Any) -> int:
        return 0

    def timed_nop(*a: Any) -> int:
        t = pc()
        r = nop(*a)
        acc["_"] += pc() - t
        return r

    t = pc()
    for _ in range(20000):
        timed_nop()
    wrapper = (pc() - t) / 20000
    acc.clear()
    M.Instance.__init__ = init  # type: ignore[method-assign, assignment]
    steps = min(2000, res.info["n_steps"])
    short = run_ssp(job["ssp"], job["set"], stop_time=steps * res.info["h"], log=None)
    M.Instance.__init__ = orig  # type: ignore[method-assign]
    calls = {k: v / steps * 1e6 for k, v in acc.items()}
    n_calls = sum(1 for _ in calls)
    out["calls_us"] = calls
    out["short_loop_us"] = short.info["loop_s"] / steps * 1e6
    out["master_us"] = out["short_loop_us"] - sum(calls.values()) - n_calls * wrapper * 1e6
    return out


def run_child(ssp: Path, set_name: str) -> dict[str, Any]:
    with tempfile.NamedTemporaryFile("w", encoding="utf-8", suffix=".json", delete=False) as fh:
        json.dump({"ssp": str(ssp), "set": set_name}, fh)
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "softfmu.cosim.bench", fh.name],
            capture_output=True,
            encoding="utf-8",
            timeout=3600,
        )
    finally:
        os.unlink(fh.name)
    result = parse_result(proc.stdout)
    if proc.returncode != 0 or result is None:
        raise FMUError(f"The benchmark run of {ssp} failed: {proc.stderr[-2000:]}.")
    return result


def bench_cosim(
    runs: tuple[tuple[str, str], ...] = RUNS, ssp_dir: str | Path | None = None, repeat: int = 3
) -> list[dict[str, Any]]:
    """Measure ``runs``, each ``repeat`` times; builds the FMUs and SSPs into a temporary
    folder unless ``ssp_dir`` already holds the archives."""
    from ..scenarios import load
    from .generate import build_ssps, parameter_sets, system

    tmp = None
    if ssp_dir is None:
        tmp = tempfile.TemporaryDirectory(prefix="cosim-bench-", dir=tempdirs.process_dir())
        from ..fmu.build import build_fmu
        from .generate import generate

        fmu_dir = Path(tmp.name) / "fmus"
        for name in dict.fromkeys(n for n, _ in runs):
            for s in generate(system(name)).fmus.values():
                if not (fmu_dir / f"{s.identifier}.fmu").is_file():
                    build_fmu(s, fmu_dir)
        ssp_dir = Path(tmp.name) / "ssp"
        build_ssps(ssp_dir, fmu_dir, log=None)
    out = []
    try:
        for name, set_name in runs:
            spec = system(name)
            variants = parameter_sets(spec)[set_name]
            tries = [run_child(Path(ssp_dir) / f"{name}.ssp", set_name) for _ in range(repeat)]
            r = min(tries, key=lambda t: float(t["loop_s"]))
            monos = []
            for _ in range(repeat):
                sc = load(spec.scenario, variants)
                t0 = time.perf_counter()
                lib = sc.run()
                monos.append(time.perf_counter() - t0)
            r.update(
                system=name,
                set=set_name,
                mono_s=min(monos),
                mono_median_s=float(np.median(monos)),
                loop_median_s=float(np.median([t["loop_s"] for t in tries])),
                mono_status=lib.status,
            )
            out.append(r)
            _print_row(r)
    finally:
        if tmp is not None:
            tmp.cleanup()
    return out


def _header() -> None:
    print(
        f"{'system':16s} {'set':8s} {'steps':>6s} {'h':>6s} | {'FMUs (median)':>15s} {'µs/step':>8s} | "
        f"{'library (median)':>16s} {'µs/step':>8s} | {'ratio':>5s} | master µs/step, FMU calls µs/step"
    )


def _print_row(r: dict[str, Any]) -> None:
    n = r["n_steps"]
    fmu_us = r["loop_s"] / n * 1e6
    lib_us = r["mono_s"] / n * 1e6
    calls = r["calls_us"]
    comps = sorted({k.split(".")[0] for k in calls})
    parts = []
    for c in comps:
        io = calls.get(c + ".get_real", 0) + calls.get(c + ".set_real", 0)
        parts.append(f"{c} {calls.get(c + '.do_step', 0):.0f}+{io:.0f}")
    print(
        f"{r['system']:16s} {r['set']:8s} {n:6d} {r['h'] * 1e3:4g}ms | "
        f"{r['t_end'] / r['loop_s']:6.1f}x ({r['t_end'] / r['loop_median_s']:5.1f}x) {fmu_us:8.1f} | "
        f"{r['t_end'] / r['mono_s']:7.1f}x ({r['t_end'] / r['mono_median_s']:5.1f}x) {lib_us:8.1f} | "
        f"{fmu_us / lib_us:5.2f} | "
        f"{r['master_us']:.1f}; doStep+get/set: {', '.join(parts)}",
        flush=True,
    )


def main_cosim(args: Any = None) -> None:
    runs = int(getattr(args, "runs", 3))
    if runs < 1:
        raise ParameterError(f"softfmu bench --runs must be >= 1, got {runs}.")
    selected = select_runs(getattr(args, "system", None) or [])
    print("SSPs through the FMUs and the softfmu master (one fresh process per run, whole experiment)")
    print("against the library's monolithic run of the same scenario (same sampling, same results);")
    print(f"best of {runs} run{'s' if runs > 1 else ''} (median in brackets)")
    _header()
    bench_cosim(selected, repeat=runs)


if __name__ == "__main__":
    emit_result(_child(json.loads(Path(sys.argv[1]).read_text(encoding="utf-8"))))
