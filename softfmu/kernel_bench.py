"""``softfmu bench --kernels``: a model's kernels, recursive against Lagrangian.

For each n, the generated C of ``dyn`` (f: one forward-dynamics call) and ``step`` (one
ROS34PW2 substep, h = 1 ms) of the O(n) recursions and of the expanded Lagrangian (the test
oracle), at one bent, moving state: ``--model robot3d`` (default) compares the production kind
``robot3d`` with ``robot3d_lagrangian`` (scenario 3's segments with the slender-rod inertia),
``--model planar`` the kinds ``planar_recursive`` and ``planar_lagrangian`` (scenario 1's
segments; the production kind ``planar`` is the faster of the two per n).
Timing blocks of every (n, formulation, kernel) are interleaved round by round, so load that
comes and goes hits all alike; the time is the thread's CPU time (``time.thread_time``), which
leaves out the time other processes hold the core (on a loaded machine wall-clock minima favour
the short blocks of small n); minimum and median per call are reported, and the ratios of the
minima.  A kernel that is not in the cache is compiled first; its compile time is printed, wall
clock and the compiler's CPU time (load-independent), and so is the symbolic build of a kind's
functions where it happens then.
"""

from __future__ import annotations

import argparse
import resource
import statistics
import time
from collections.abc import Callable

import numpy as np

from .errors import BuildError
from .params import PlanarParams, Robot3DParams
from .runtime.cache import KernelSet
from .runtime.kernel import Function

KEYS = ("dyn", "step")


def _robot3d_params(n: int) -> np.ndarray:
    return np.asarray(Robot3DParams.uniform(n, inertia=1.0 / 12.0, g=(0.0, 0.0, 9.81)).vector())


def _planar_params(n: int) -> np.ndarray:
    return np.asarray(PlanarParams.uniform(n).vector())


#: model -> (recursive kind, Lagrangian kind, joint variables per segment, force axes, parameters)
MODELS: dict[str, tuple[str, str, int, int, Callable[[int], np.ndarray]]] = {
    "robot3d": ("robot3d", "robot3d_lagrangian", 3, 3, _robot3d_params),
    "planar": ("planar_recursive", "planar_lagrangian", 1, 2, _planar_params),
}


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _prepared(ks: KernelSet, key: str, n: int, model: str) -> tuple[Function, tuple[float, float] | None]:
    """The loaded kernel with its inputs set, and the (wall, compiler CPU) seconds it took to
    compile (None: cached)."""
    _, _, k, axes, params = MODELS[model]
    so = ks.dir / f"{key}.so"
    cached = so.exists()
    t0, c0 = time.perf_counter(), _children_cpu()
    fn = ks[key].clone()
    built = None if cached else (time.perf_counter() - t0, _children_cpu() - c0)
    rng = np.random.default_rng(0)
    x = np.r_[rng.uniform(-0.3, 0.3, k * n), rng.uniform(-0.5, 0.5, k * n)]
    u = np.zeros((k + axes) * n)
    args: tuple[object, ...] = (x, u, params(n)) if key == "dyn" else (x, u, params(n), 1e-3)
    for buf, a in zip(fn.inputs, args, strict=True):
        buf[:] = a
    fn.eval()
    return fn, built


def run(
    segments: list[int], rounds: int, lagrangian_max: int, model: str = "robot3d"
) -> dict[tuple[int, str, str], list[float]]:
    """µs per call of every kernel, one entry per round."""
    new_kind, old_kind = MODELS[model][:2]
    fns: dict[tuple[int, str, str], Function] = {}
    for n in segments:
        for kind in (new_kind, old_kind):
            if kind == old_kind and n > lagrangian_max:
                continue
            ks = KernelSet(kind, n, "c")
            if not (ks.dir / "meta.json").exists():
                t0 = time.perf_counter()
                ks.meta  # noqa: B018 - the symbolic build, timed on its own
                print(f"  {kind} n={n}: symbolic build {time.perf_counter() - t0:.1f} s", flush=True)
            for key in KEYS:
                fns[(n, kind, key)], built = _prepared(ks, key, n, model)
                note = (
                    "cached" if built is None else f"compiled in {built[0]:.1f} s (gcc CPU {built[1]:.1f} s)"
                )
                print(f"  {kind} n={n} {key}: {note}", flush=True)
    # reference outputs agree (same model): a cheap guard against benchmarking a broken kernel
    for (n, kind, key), fn in fns.items():
        other = fns.get((n, new_kind, key))
        if other is not None and other is not fn:
            a, b = fn.outputs[0], other.outputs[0]
            if np.abs(a - b).max() > 1e-9 * max(1.0, np.abs(b).max()):
                raise BuildError(f"The {kind} n={n} {key} kernel disagrees with {new_kind}'s.")
    times: dict[tuple[int, str, str], list[float]] = {k: [] for k in fns}
    # the two formulations of one (n, kernel) back to back, their order swapped every round
    pairs = [
        [k for k in ((n, new_kind, key), (n, old_kind, key)) if k in fns] for n in segments for key in KEYS
    ]
    for r in range(rounds):
        for pair in pairs:
            for k in pair if r % 2 == 0 else pair[::-1]:
                n, _, key = k
                number = max(20, (20000 if key == "dyn" else 4000) // n)
                fn = fns[k]
                t0 = time.thread_time()
                for _ in range(number):
                    fn.eval()
                times[k].append((time.thread_time() - t0) / number * 1e6)
    return times


def main_kernels(args: argparse.Namespace) -> None:
    segments = list(args.segments)
    model = getattr(args, "model", "robot3d")
    new, old = MODELS[model][:2]
    print(
        f"{model} kernels, recursive ({new}) against expanded Lagrangian ({old}):"
        f" CPU µs per call (thread time), {args.repeat} interleaved rounds, min / median;"
        " ratio = Lagrangian / recursive, of the minima and (in brackets) the median of the"
        " per-round ratios"
    )
    times = run(segments, args.repeat, args.lagrangian_max, model)

    def cell(n: int, kind: str, key: str) -> str:
        t = times.get((n, kind, key))
        return "–" if t is None else f"{min(t):.2f} / {statistics.median(t):.2f}"

    def ratio(n: int, key: str) -> str:
        a, b = times.get((n, old, key)), times.get((n, new, key))
        if a is None or b is None:
            return "–"
        per_round = statistics.median(x / y for x, y in zip(a, b, strict=True))
        return f"{min(a) / min(b):.2f} ({per_round:.2f})"

    print(
        f"{'n':>3} {'f recursive':>16} {'f Lagrangian':>16} {'ratio':>11}"
        f" {'step recursive':>16} {'step Lagrangian':>16} {'ratio':>11}"
    )
    for n in segments:
        f_new, f_old = cell(n, new, "dyn"), cell(n, old, "dyn")
        s_new, s_old = cell(n, new, "step"), cell(n, old, "step")
        r_f, r_s = ratio(n, "dyn"), ratio(n, "step")
        print(f"{n:>3} {f_new:>16} {f_old:>16} {r_f:>11} {s_new:>16} {s_old:>16} {r_s:>11}")
    if 4 in segments:
        base = {key: min(times[(4, new, key)]) for key in KEYS}
        scaled = ", ".join(
            f"n={n}: f {min(times[(n, new, 'dyn')]) / base['dyn']:.2f}x, "
            f"step {min(times[(n, new, 'step')]) / base['step']:.2f}x"
            for n in segments
            if n != 4
        )
        print(f"recursive, cost against n = 4 (minima): {scaled}")
