"""``softfmu bench --native --breakdown``: where the time of one exchange step goes.

For each native system, in interleaved rounds (a fresh set of instances for each contender and
round, the whole experiment or ``steps`` steps):

* **master**: the softfmu master's own loop (:func:`softfmu.cosim.master._step`), timed as a
  whole (wall and the thread's CPU time);
* **C loop**: the same Jacobi exchange driven from C (``c/timer.c``: the same fmi2 function
  pointers, instances, value references and exchange vector; every call timed with
  ``clock_gettime``): what the FMUs cost with no Python in the loop, per call;
* **instrumented**: the master's calls (:class:`~softfmu.cosim.instance.Port` ``step``,
  ``read``, ``write``, the row recorded) timed one by one from Python.

Medians of per-call times are robust to the preemption of a shared machine (most calls are not
preempted); totals are given as minimum and median over the rounds.  The plant's doStep is then
split with the library's compiled kernels, timed in C on the same inputs: substeps per step
(from the library's run of the scenario, whose results equal the FMUs') × the ``step`` kernel;
the Slotine–Li controller's ``law`` kernel (regressor, Y π̂ + K_d σ, Yᵀσ, A).
"""

from __future__ import annotations

import contextlib
import ctypes
import statistics
import subprocess
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import BuildError, FMUError, SSPError

_TIMER = Path(__file__).resolve().parent / "c" / "timer.c"


class _CPort(ctypes.Structure):
    _fields_ = [
        ("c", ctypes.c_void_p),
        ("step", ctypes.c_void_p),
        ("get", ctypes.c_void_p),
        ("set", ctypes.c_void_p),
        ("out_vr", ctypes.c_void_p),
        ("n_out", ctypes.c_size_t),
        ("y_out", ctypes.c_void_p),
        ("in_vr", ctypes.c_void_p),
        ("n_in", ctypes.c_size_t),
        ("in_idx", ctypes.c_void_p),
        ("u", ctypes.c_void_p),
    ]


def timer_library(folder: Path) -> ctypes.CDLL:
    """``c/timer.c`` compiled into ``folder``."""
    from ..runtime import cache as kcache

    out = folder / "sf_timer.so"
    cc = kcache.compiler()
    if cc is None:
        raise BuildError("No C compiler (set CC): the breakdown times the calls in C.")
    subprocess.run(
        [cc, "-O2", "-fPIC", "-shared", "-Wall", "-Wextra", "-Werror", "-o", str(out), str(_TIMER)],
        check=True,
        capture_output=True,
    )
    lib = ctypes.CDLL(str(out))
    vp, ll, d, ip = ctypes.c_void_p, ctypes.c_longlong, ctypes.c_double, ctypes.POINTER(ctypes.c_int)
    lib.sf_time_exchange.restype = ll
    lib.sf_time_exchange.argtypes = [vp, ctypes.c_int, vp, d, d, ll, vp, ip, ip, ip]
    lib.sf_time_kernel.restype = ctypes.c_int
    lib.sf_time_kernel.argtypes = [vp, vp, vp, vp, vp, ll, vp]
    return lib


@dataclass
class Prepared:
    """A native system instantiated and initialized by the master, ready for its loop."""

    loop: Any
    ports: dict[str, Any]
    y: np.ndarray
    rec_idx: np.ndarray
    fmi_log: Any


@contextlib.contextmanager
def prepared(ssp: Path, stop_time: float | None = None) -> Iterator[Prepared]:
    """The master's set-up of ``ssp`` (cosim/master.py ``_run`` up to its loop), then the
    instances terminated and freed."""
    from ..cosim import master as M
    from ..cosim.ssp import open_ssp

    with open_ssp(ssp) as system:
        fmus = M.load_fmus(system)
        set_name = system.default_parameter_set()
        loop = M._loop_settings(system, set_name, stop_time, None, None, "jacobi", None, None)
        values = M._parameters(system, fmus, None, {})
        log = M._FmiLog(None)
        instances: dict[str, Any] = {}
        try:
            for name in system.components:
                instances[name] = M.Instance(name, fmus[name], log.callbacks, log.of)
            stop = loop.t0 + loop.n_steps * loop.h
            for name, inst in instances.items():
                inst.initialize(loop.t0, stop, values[name])
            ports, y, _, rec_idx = M._layout(system, fmus, instances, None)
            yield Prepared(loop, ports, y, rec_idx, log)
        finally:
            for inst in reversed(list(instances.values())):
                inst.close()


def master_loop(p: Prepared) -> tuple[float, float]:
    """The master's loop: (wall, thread CPU) seconds per step."""
    from ..cosim import master as M
    from ..recording import RowWriter

    writer = RowWriter(1 + p.rec_idx.size)
    c0 = time.thread_time()
    status, message, loop_s = M._step(p.loop, p.ports, p.y, p.rec_idx, p.fmi_log, None, writer)
    cpu = time.thread_time() - c0
    writer.discard()
    if status != "ok":
        raise FMUError(f"The master's run ended {status} ({message}).")
    return loop_s / p.loop.n_steps, cpu / p.loop.n_steps


def c_loop(p: Prepared, lib: ctypes.CDLL) -> tuple[np.ndarray, float, float]:
    """The exchange driven from C: (ns table n × (3 np + 1), wall and CPU seconds per step)."""
    from ..cosim import master as M

    seq = [p.ports[c] for c in p.loop.order]
    M._exchange(seq, p.y)  # the master's initial exchange
    keep = []
    cports = (_CPort * len(seq))()
    for cp, port in zip(cports, seq, strict=True):
        if port.linear:
            raise SSPError("The C loop takes no linear transformations.")
        inst = port.inst
        idx = np.ascontiguousarray(port.in_idx, dtype=np.int64)
        keep.append(idx)
        cp.c = inst.c.value
        fns = (inst.do_step, inst.get_real, inst.set_real)
        cp.step, cp.get, cp.set = (ctypes.cast(f, ctypes.c_void_p).value for f in fns)
        cp.out_vr, cp.n_out = ctypes.addressof(port.out_vr), port.n_out
        cp.y_out = ctypes.addressof(port.out_ct)
        cp.in_vr, cp.n_in = ctypes.addressof(port.in_vr), port.n_in
        cp.in_idx, cp.u = idx.ctypes.data, ctypes.addressof(port.u_ct)
    n = p.loop.n_steps
    ns = np.zeros((n, 3 * len(seq) + 1), dtype=np.int64)
    where = [ctypes.c_int() for _ in range(3)]
    w0, c0 = time.perf_counter(), time.thread_time()
    done = lib.sf_time_exchange(
        ctypes.addressof(cports),
        len(seq),
        p.y.ctypes.data,
        p.loop.t0,
        p.loop.h,
        n,
        ns.ctypes.data,
        *(ctypes.byref(x) for x in where),
    )
    wall, cpu = time.perf_counter() - w0, time.thread_time() - c0
    if done < n:
        fn = ("fmi2DoStep", "fmi2GetReal", "fmi2SetReal")[where[1].value]
        seq[where[0].value].inst.check(fn, where[2].value)  # raises with the FMU's message
        raise FMUError(f"The C loop stopped at step {done}: {fn} discarded.")
    return ns, wall / n, cpu / n


def instrumented_loop(p: Prepared) -> dict[str, np.ndarray]:
    """The master's Jacobi step (its calls as ``master._step`` makes them, from
    :meth:`~softfmu.cosim.instance.Port.calls`) timed call by call: name → ns per step."""
    from ..cosim import master as M

    seq = [(c, p.ports[c]) for c in p.loop.order]
    M._exchange([x for _, x in seq], p.y)
    if any(port.linear for _, port in seq):
        raise SSPError("The instrumented loop takes no linear transformations.")
    n, h, t0 = p.loop.n_steps, p.loop.h, p.loop.t0
    keys = [f"{c}.{k}" for c, _ in seq for k in ("step", "read", "write")] + ["record", "step total"]
    out = {k: np.zeros(n, dtype=np.int64) for k in keys}
    rows = np.empty((n + 1, p.rec_idx.size))
    if p.rec_idx.size != p.y.size:
        raise SSPError("The instrumented loop records every output.")
    pc, y = time.perf_counter_ns, p.y
    take = y.take
    t_c, h_c, true = ctypes.c_double(t0), ctypes.c_double(h), ctypes.c_int(1)
    steps, gets, puts = [], [], []
    for c, port in seq:
        st, get, put = port.calls()
        steps.append((*st, out[f"{c}.step"]))
        if get is not None:
            gets.append((*get, out[f"{c}.read"]))
        if put is not None:
            puts.append((*put, out[f"{c}.write"]))
    rec_t, tot_t = out["record"], out["step total"]
    for k in range(n):
        a = pc()
        t_c.value = t0 + k * h
        for fn, c, inst, tt in steps:
            s = pc()
            status = fn(c, t_c, h_c, true)
            if status:
                inst.check("fmi2DoStep", status)
            tt[k] = pc() - s
        for fn, c, vr, nv, buf, inst, tt in gets:
            s = pc()
            status = fn(c, vr, nv, buf)
            if status:
                inst.check("fmi2GetReal", status)
            tt[k] = pc() - s
        for idx, u, fn, c, vr, nv, buf, inst, tt in puts:
            s = pc()
            take(idx, None, u, "clip")
            status = fn(c, vr, nv, buf)
            if status:
                inst.check("fmi2SetReal", status)
            tt[k] = pc() - s
        s = pc()
        rows[k + 1] = y
        rec_t[k] = pc() - s
        tot_t[k] = pc() - a
    return out


def _library_kernels(
    system_name: str, lib: ctypes.CDLL, calls: int = 300, blocks: int = 9
) -> dict[str, float]:
    """The library's run of the system's scenario: substeps per step, and the median µs of
    its compiled ``step`` kernel (and the controller's ``law``), timed in C on the run's last
    inputs (``blocks`` interleaved blocks of ``calls`` calls; the least block median)."""
    from ..cosim.generate import system
    from ..scenarios import load
    from ..sim.closed_loop import simulate

    spec = system(system_name)
    sc = load(spec.scenario, spec.variants)
    plant, ctrl = sc.plant(), sc.controller()
    res = simulate(plant, ctrl, sc.reference(), sc.h, sc.t_end, sc.experiment.get("scheme", "jacobi"))
    n = len(res.t) - 1
    st = plant.integrator.stats
    out = {"substeps": (st.accepted + st.rejected) / n, "rejected": st.rejected / n}
    kernels: dict[str, Any] = {"step": plant.integrator._step}
    law = getattr(ctrl, "_law", None)
    if law is not None:
        kernels["law"] = law
    ns = np.zeros(calls, dtype=np.int64)
    best: dict[str, float] = {}
    for _ in range(blocks):  # interleaved blocks; the least of their medians (load spikes)
        for key, fn in kernels.items():
            rc = lib.sf_time_kernel(*fn.pointers, calls, ns.ctypes.data)
            if rc != 0:
                raise FMUError(f"Kernel {key} failed.")
            med = float(np.median(ns)) / 1e3
            best[key] = min(best.get(key, med), med)
    out.update(best)
    return out


def _stats(v: list[float]) -> tuple[float, float]:
    return min(v), statistics.median(v)


def breakdown(ssp: Path, system_name: str, rounds: int = 3, stop_time: float | None = None) -> dict[str, Any]:
    """Every figure of one system (µs per exchange step)."""
    with tempfile.TemporaryDirectory(prefix="softfmu-timer-") as tmp:
        lib = timer_library(Path(tmp))
        master_wall, master_cpu, c_wall, c_cpu, c_step = [], [], [], [], []
        c_calls: dict[str, list[float]] = {}
        py_calls: dict[str, list[float]] = {}
        n, h = 0, 0.0
        for _ in range(rounds):
            with prepared(ssp, stop_time) as p:
                w, c = master_loop(p)
                master_wall.append(w * 1e6)
                master_cpu.append(c * 1e6)
            with prepared(ssp, stop_time) as p:
                order = list(p.loop.order)
                n, h = p.loop.n_steps, p.loop.h
                ns, w, c = c_loop(p, lib)
                c_wall.append(w * 1e6)
                c_cpu.append(c * 1e6)
                c_step.append(float(np.median(ns[:, -1])) / 1e3)
                for i, comp in enumerate(order):
                    for j, what in enumerate(("step", "read", "write")):
                        med = float(np.median(ns[:, 3 * i + j])) / 1e3
                        c_calls.setdefault(f"{comp}.{what}", []).append(med)
            with prepared(ssp, stop_time) as p:
                for k, v in instrumented_loop(p).items():
                    py_calls.setdefault(k, []).append(float(np.median(v)) / 1e3)
        kern = _library_kernels(system_name, lib)
    return {
        "system": system_name,
        "steps": n,
        "h": h,
        "order": order,
        "master_wall": _stats(master_wall),
        "master_cpu": _stats(master_cpu),
        "c_wall": _stats(c_wall),
        "c_cpu": _stats(c_cpu),
        "c_step_median": _stats(c_step),
        "c_calls": {k: _stats(v) for k, v in c_calls.items()},
        "py_calls": {k: _stats(v) for k, v in py_calls.items()},
        "kernels": kern,
    }


def print_breakdown(r: dict[str, Any], h: float) -> None:
    """The table of one system (min of the rounds' medians, µs per exchange step)."""
    cc, pyc, k = r["c_calls"], r["py_calls"], r["kernels"]
    print(
        f"{r['system']}: {r['steps']} steps of {h * 1e3:g} ms "
        "(µs per exchange step; per call: min over rounds of the median)"
    )
    print(f"  {'part':44s} {'C loop':>8s} {'Python master':>14s}")
    for comp in r["order"]:
        print(f"  {comp + ' doStep':44s} {cc[comp + '.step'][0]:8.2f} {pyc[comp + '.step'][0]:14.2f}")
        if comp == "plant":
            sub, ks = k["substeps"], k["step"]
            what = f"  step kernel: {sub:.2f} substeps x {ks:.2f}"
            print(f"  {what:44s} {sub * ks:8.2f}")
        if comp == "controller" and "law" in k:
            print(f"  {'  law kernel (regressor, Y pi, Y^T sigma, A)':44s} {k['law']:8.2f}")
    gets = sum(cc[c + ".read"][0] for c in r["order"])
    sets = sum(cc[c + ".write"][0] for c in r["order"])
    pgets = sum(pyc[c + ".read"][0] for c in r["order"])
    psets = sum(pyc[c + ".write"][0] for c in r["order"])
    print(f"  {'fmi2GetReal, every FMU (Port.read)':44s} {gets:8.2f} {pgets:14.2f}")
    print(f"  {'fmi2SetReal + gather, every FMU (Port.write)':44s} {sets:8.2f} {psets:14.2f}")
    print(f"  {'row recorded':44s} {'':8s} {pyc['record'][0]:14.2f}")
    what = "one step (median of the per-step times)"
    print(f"  {what:44s} {r['c_step_median'][0]:8.2f} {pyc['step total'][0]:14.2f}")
    mw, mc, cw, ccpu = r["master_wall"], r["master_cpu"], r["c_wall"], r["c_cpu"]
    print(
        f"  whole loop, wall per step (min / median of the rounds): C {cw[0]:.1f} / {cw[1]:.1f}, "
        f"master {mw[0]:.1f} / {mw[1]:.1f}; CPU: C {ccpu[0]:.1f} / {ccpu[1]:.1f}, "
        f"master {mc[0]:.1f} / {mc[1]:.1f}"
    )
    print(
        f"  real time from the CPU time: C loop {h * 1e6 / ccpu[0]:.0f}x, master {h * 1e6 / mc[0]:.0f}x "
        f"(wall: {h * 1e6 / cw[0]:.0f}x, {h * 1e6 / mw[0]:.0f}x)"
    )
