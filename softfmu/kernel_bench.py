"""``softfmu bench --kernels``: the 3D robot's model kernels, recursive against Lagrangian.

For each n, the generated C of ``dyn`` (f: one forward-dynamics call) and ``step`` (one
ROS34PW2 substep, h = 1 ms) of the production formulation (kind ``robot3d``: O(n)
recursions) and of the expanded Lagrangian it replaced (kind ``robot3d_lagrangian``, the test
oracle), at one bent, moving state of scenario 3's segments with the slender-rod inertia.
Timing blocks of every (n, formulation, kernel) are interleaved round by round, so load that
comes and goes hits all alike; the time is the thread's CPU time (``time.thread_time``), which
leaves out the time other processes hold the core (on a loaded machine wall-clock minima favour
the short blocks of small n); minimum and median per call are reported, and the ratios of the
minima.  A kernel that is not in the cache is compiled first; its compile time is printed (the
symbolic build of the kind's functions included where it happens then).
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from .errors import BuildError
from .params import Robot3DParams
from .runtime.cache import KernelSet
from .runtime.kernel import Function

KINDS = ("robot3d", "robot3d_lagrangian")
KEYS = ("dyn", "step")


def _prepared(ks: KernelSet, key: str, n: int) -> tuple[Function, float | None]:
    """The loaded kernel with its inputs set, and the seconds it took to build (None: cached)."""
    so = ks.dir / f"{key}.so"
    t0 = time.perf_counter()
    cached = so.exists()
    fn = ks[key].clone()
    built = None if cached else time.perf_counter() - t0
    p = Robot3DParams.uniform(n, inertia=1.0 / 12.0, g=(0.0, 0.0, 9.81)).vector()
    rng = np.random.default_rng(0)
    x = np.r_[rng.uniform(-0.3, 0.3, 3 * n), rng.uniform(-0.5, 0.5, 3 * n)]
    args: tuple[object, ...] = (x, np.zeros(6 * n), p) if key == "dyn" else (x, np.zeros(6 * n), p, 1e-3)
    for buf, a in zip(fn.inputs, args, strict=True):
        buf[:] = a
    fn.eval()
    return fn, built


def run(segments: list[int], rounds: int, lagrangian_max: int) -> dict[tuple[int, str, str], list[float]]:
    """µs per call of every kernel, one entry per round."""
    fns: dict[tuple[int, str, str], Function] = {}
    for n in segments:
        for kind in KINDS:
            if kind == "robot3d_lagrangian" and n > lagrangian_max:
                continue
            ks = KernelSet(kind, n, "c")
            for key in KEYS:
                fns[(n, kind, key)], built = _prepared(ks, key, n)
                note = "cached" if built is None else f"built in {built:.1f} s"
                print(f"  {kind} n={n} {key}: {note}", flush=True)
    # reference outputs agree (same model): a cheap guard against benchmarking a broken kernel
    for (n, kind, key), fn in fns.items():
        other = fns.get((n, "robot3d", key))
        if other is not None and other is not fn:
            a, b = fn.outputs[0], other.outputs[0]
            if np.abs(a - b).max() > 1e-9 * max(1.0, np.abs(b).max()):
                raise BuildError(f"The {kind} n={n} {key} kernel disagrees with robot3d's.")
    times: dict[tuple[int, str, str], list[float]] = {k: [] for k in fns}
    for _ in range(rounds):
        for k, fn in fns.items():
            n, _, key = k
            number = max(20, (20000 if key == "dyn" else 4000) // n)
            t0 = time.thread_time()
            for _ in range(number):
                fn.eval()
            times[k].append((time.thread_time() - t0) / number * 1e6)
    return times


def main_kernels(args: argparse.Namespace) -> None:
    segments = list(args.segments)
    print(
        "3D robot kernels, recursive (robot3d) against expanded Lagrangian (robot3d_lagrangian):"
        f" CPU µs per call (thread time), {args.repeat} interleaved rounds, min / median"
    )
    times = run(segments, args.repeat, args.lagrangian_max)

    def cell(n: int, kind: str, key: str) -> str:
        t = times.get((n, kind, key))
        return "–" if t is None else f"{min(t):.2f} / {statistics.median(t):.2f}"

    def ratio(n: int, key: str) -> str:
        a, b = times.get((n, "robot3d_lagrangian", key)), times.get((n, "robot3d", key))
        return "–" if a is None or b is None else f"{min(a) / min(b):.2f}"

    print(
        f"{'n':>3} {'f recursive':>16} {'f Lagrangian':>16} {'ratio':>6}"
        f" {'step recursive':>16} {'step Lagrangian':>16} {'ratio':>6}"
    )
    for n in segments:
        f_new, f_old = cell(n, "robot3d", "dyn"), cell(n, "robot3d_lagrangian", "dyn")
        s_new, s_old = cell(n, "robot3d", "step"), cell(n, "robot3d_lagrangian", "step")
        r_f, r_s = ratio(n, "dyn"), ratio(n, "step")
        print(f"{n:>3} {f_new:>16} {f_old:>16} {r_f:>6} {s_new:>16} {s_old:>16} {r_s:>6}")
    if 4 in segments:
        base = {key: min(times[(4, "robot3d", key)]) for key in KEYS}
        scaled = ", ".join(
            f"n={n}: f {min(times[(n, 'robot3d', 'dyn')]) / base['dyn']:.2f}x, "
            f"step {min(times[(n, 'robot3d', 'step')]) / base['step']:.2f}x"
            for n in segments
            if n != 4
        )
        print(f"recursive, cost against n = 4 (minima): {scaled}")
