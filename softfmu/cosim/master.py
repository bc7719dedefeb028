"""The co-simulation master: runs an SSP's FMUs with fmpy's ``FMU2Slave``.

Semantics (the same as :func:`softfmu.sim.closed_loop.simulate`, libcosim and ECOS):

* an integer step counter: communication points t_k = t0 + k h, computed from k (no
  accumulated rounding); ``doStep(t_k, h)``;
* parameters (bindings of the chosen set, then overrides) are set after instantiation, before
  initialization; after ``exitInitializationMode`` every component's outputs are read and the
  inputs set (the initial exchange), and row 0 records the outputs at t0;
* ``jacobi`` (default): every component steps from the inputs of t_k, then all outputs are
  exchanged; ``gauss-seidel``: the components step one after the other in ``order`` (default:
  the SSD's element order), each with the newest outputs of those before it;
* row k of the result holds every component's outputs at t_k (after k steps); a step an FMU
  discards ends the run with status ``"diverged"`` and the rows up to t_k, as ``simulate``;
* connections carry ``ssc:LinearTransformation`` (factor · value + offset);
* every FMI call's status goes through one check (:mod:`.instance`): an error or fatal status
  raises :class:`~softfmu.errors.FMUCallError` (component, function, status); every instance
  is terminated and freed whatever happens, except that a failed one is only freed and a
  fatal one is never called again; FMU log messages are collected (logging on) and passed to
  ``log``; an FMU that logs an error while initializing (a parameter out of range: pythonfmu
  cannot fail ``exitInitializationMode``) stops the run with that message.

Speed: one ``fmi2GetReal`` and one ``fmi2SetReal`` per FMU and step, on preallocated ctypes
arrays that share memory with numpy (the exchange is one ``ndarray.take`` per component), the
calls' arguments bound once, the rows in a preallocated table (see ``_step``).
"""

from __future__ import annotations

import contextlib
import fnmatch
import functools
import itertools
import logging
import math
import time
import weakref
from collections.abc import Callable, Sequence
from ctypes import byref, c_double, c_int
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import interrupts
from ..errors import FMUError, SSPError, did_you_mean
from ..recording import RowWriter, csv_lines
from ..variables import convert
from .instance import DISCARD, STATUS, Instance, Port
from .result import CosimResult, LogMessage
from .ssp import MAX_STEPS, FmuInfo, SystemStructure, check, fmu_info, open_ssp, ranges, resolve, settable

ALGORITHMS = ("jacobi", "gauss-seidel")
_log = logging.getLogger("softfmu.cosim")


def _default_log(m: LogMessage) -> None:
    level = {"ok": logging.DEBUG, "warning": logging.WARNING}.get(m.status, logging.ERROR)
    _log.log(level, "%s", m)


# -- the master -----------------------------------------------------------------------------
def _parameters(
    system: SystemStructure,
    fmus: dict[str, FmuInfo],
    parameter_set: str | None,
    overrides: dict[str, Any],
) -> dict[str, dict[str, Any]]:
    """component → {variable: value}: the chosen set's component-level bindings (in order),
    then its system-level ones (higher in the hierarchy: they win), then the overrides.
    ``parameter_set``: a set name, None (each element's first binding, as libcosim) or "*"
    (every binding, later ones winning: the SSP 1.0 rule)."""
    out: dict[str, dict[str, Any]] = {c: {} for c in system.components}

    def chosen(bindings: list[Any]) -> list[Any]:
        if parameter_set == "*":
            return bindings
        if parameter_set is None:
            return bindings[:1]
        return [b for b in bindings if b.set_name == parameter_set]

    for c in system.components.values():
        for b in chosen(c.bindings):
            for p in b.values:
                name = resolve(b, p)
                v = fmus[c.name].variables[name]
                out[c.name][name] = convert(p.value, v.type, f"{b.where}: {name}")
    for b in chosen(system.bindings):
        for p in b.values:
            comp, _, name = resolve(b, p).partition(".")
            v = fmus[comp].variables[name]
            out[comp][name] = convert(p.value, v.type, f"{b.where}: {comp}.{name}")
    for key, value in overrides.items():
        comp, dot, name = key.partition(".")
        if not dot or comp not in system.components:
            hint = did_you_mean(comp, system.components) if dot else ""
            raise SSPError(
                f"Override {key!r} must be component.variable with a component of the system, got "
                f"{comp!r}.{hint} Components: {', '.join(system.components)}."
            )
        var = fmus[comp].variables.get(name)
        if var is None:
            params = [x.name for x in fmus[comp].variables.values() if x.causality == "parameter"]
            raise SSPError(
                f"Override {key!r}: component {comp!r} has no variable {name!r}.{did_you_mean(name, params)}"
                f" Parameters: {ranges(params)}."
            )
        if not settable(var):
            raise SSPError(f"Override {key!r}: {comp}.{name} is an {var.causality} and cannot be set.")
        out[comp][name] = convert(value, var.type, f"override {key!r}")
    return out


def applied_parameters(
    system: SystemStructure,
    fmus: dict[str, FmuInfo],
    parameter_set: str | None = None,
    overrides: dict[str, Any] | None = None,
) -> dict[str, dict[str, Any]]:
    """component → {variable: value}: what :func:`run_ssp` sets for ``parameter_set`` and
    ``overrides`` (FMU start values not included); ``fmus`` from :func:`load_fmus`."""
    return _parameters(system, fmus, parameter_set, dict(overrides or {}))


def check_initialization(system: SystemStructure, fmus: dict[str, FmuInfo]) -> list[str]:
    """What goes wrong when every component is initialized with each parameter set's values
    (instantiate, set, enter and exit initialization mode, terminate, free): one line per
    failure, naming the set, the component and what the FMU said (a NaN or negative mass, say)."""
    problems: list[str] = []
    sets: list[str | None] = list(system.parameter_sets()) or [None]
    fmi_log = _FmiLog(None)
    for set_name in sets:
        where = f"parameter set {set_name!r}" if set_name else "the default parameters"
        try:
            values = _parameters(system, fmus, set_name, {})
        except SSPError as exc:
            problems.append(f"{where}: {exc}")
            continue
        exp = system.set_experiments.get(set_name or "")
        t0 = float(system.start_time)
        stop = (exp.stop_time if exp else None) or system.stop_time or t0 + 1.0
        for name in system.components:
            inst = None
            fmi_log.clear()
            try:
                inst = Instance(name, fmus[name], fmi_log.callbacks, fmi_log.of)
                inst.initialize(t0, float(stop), values[name])
                errors = fmi_log.of(name)
                if errors:  # pythonfmu cannot fail exitInitializationMode: it logs an error instead
                    problems.append(f"{where}: component {name!r} does not initialize: {errors}")
            except (FMUError, SSPError) as exc:
                problems.append(f"{where}: {exc}")
            finally:
                if inst is not None:
                    inst.close()
    return problems


def _pattern_match(name: str, patterns: Sequence[str]) -> bool:
    return any(fnmatch.fnmatchcase(name, p) or fnmatch.fnmatchcase(name, p + "[[]*[]]") for p in patterns)


def run_ssp(
    path: str | Path,
    parameter_set: str | None = None,
    *,
    stop_time: float | None = None,
    step_size: float | None = None,
    start_time: float | None = None,
    algorithm: str | None = "jacobi",
    order: Sequence[str] | None = None,
    overrides: dict[str, Any] | None = None,
    progress: Callable[[float], None] | None = None,
    record: Sequence[str] | None = None,
    log: Callable[[LogMessage], None] | None = _default_log,
    allow_unconnected: bool = False,
    allow_external: bool = False,
    max_steps: int = MAX_STEPS,
    csv: str | Path | Callable[[str], str | Path] | None = None,
) -> CosimResult:
    """Run an SSP (``.ssp`` archive, folder with SystemStructure.ssd, or ``.ssd``).

    parameter_set : the ParameterSet name to apply (every binding of that name, component- and
        system-level); None: each element's first binding (what libcosim does; ``nominal`` in
        the generated systems); ``"*"``: every binding in order (the SSP 1.0 rule)
    stop_time, step_size, start_time : default: the set's entry in the softfmu annotation, then
        the SSD's DefaultExperiment (stop, start) and OSP ``baseStepSize`` (step); the stop must
        be a whole number of steps after the start
    algorithm : "jacobi" or "gauss-seidel"; None: the set's (softfmu annotation), else
        jacobi; order : component names, Gauss–Seidel order
        (default: the SSD's element order)
    overrides : ``{"plant.m[1]": 1.2, ...}``, applied after the parameter set
    progress : called with the fraction done (at most ~200 times)
    record : patterns of the Real outputs to record (``"plant.q_true"``, ``"controller.*"``,
        ``"plant.q[1]"``); default every Real output of every component
    log : receives every FMU log message (default: the ``softfmu.cosim`` logger); all are also
        in ``result.messages``
    allow_unconnected : run even if an input has no incoming connection (it keeps its start
        value); by default that is an error
    allow_external : let the SSP's ``source`` attributes point outside its archive or folder
        (refused by default: an SSP is closed; an FMU runs native code, so only for SSPs you trust)
    max_steps : the most communication steps a run may take (raise it explicitly for very
        long runs)
    csv : write the result's CSV (as :meth:`CosimResult.to_csv`) to this path as the run goes,
        chunk by chunk; or a function of the system's name giving the path.  The file is
        opened when the stepping starts; whatever way the run ends, it holds the rows up to there

    The rows are recorded on disk as the run goes (:mod:`softfmu.recording`): the memory a run
    needs does not grow with its length; the result's arrays are read-only memory maps of them.

    Ctrl-C and SIGTERM (in the main thread) stop the run between two steps: the result holds
    the rows so far, with status ``"interrupted"`` (:mod:`softfmu.interrupts`).

    Raises :class:`~softfmu.errors.SSPError` (a ``ValueError``) for anything malformed,
    :class:`~softfmu.errors.FMUError` (a ``RuntimeError``; :class:`~softfmu.errors.FMUCallError`
    when an FMI call failed) for an FMU that fails to instantiate, initialize or step; both are
    :class:`~softfmu.errors.SoftFMUError`.  A discarded step is a result with status
    ``"diverged"``.  pythonfmu FMUs leak memory per instance and may corrupt the heap at
    exit after many instances: run many simulations in worker processes (ending with os._exit).
    """
    if algorithm is not None and algorithm not in ALGORITHMS:
        raise SSPError(f"Algorithm must be one of {', '.join(ALGORITHMS)}, got {algorithm!r}.")
    # Ctrl-C / SIGTERM stop the run between two steps (rows so far, status "interrupted")
    # instead of raising inside an FMU's callback
    with interrupts.deferred(), open_ssp(path, allow_external) as system:
        if algorithm is None:
            exp = system.set_experiments.get(parameter_set or "nominal")
            algorithm = (exp.algorithm if exp else None) or "jacobi"
        settings = {
            "stop_time": stop_time,
            "step_size": step_size,
            "start_time": start_time,
            "algorithm": algorithm,
            "order": order,
            "record": record,
            "max_steps": max_steps,
        }
        return _run(
            system,
            str(path),
            parameter_set,
            dict(overrides or {}),
            settings,
            progress,
            log,
            allow_unconnected,
            csv,
        )


def load_fmus(system: SystemStructure) -> dict[str, FmuInfo]:
    return {c.name: fmu_info(c.path, f"component {c.name!r}: {c.source}") for c in system.components.values()}


def _experiment(
    system: SystemStructure,
    set_name: str | None,
    stop_time: float | None,
    step_size: float | None,
    start_time: float | None,
    max_steps: int = MAX_STEPS,
) -> tuple[float, float, int]:
    exp = system.set_experiments.get(set_name or "")
    h = step_size or (exp.step_size if exp else None) or system.step_size
    stop = stop_time if stop_time is not None else (exp.stop_time if exp else None) or system.stop_time
    t0 = float(start_time if start_time is not None else system.start_time)
    if h is None:
        raise SSPError("No step size: give one (the SSD has no osp:FixedStepAlgorithm baseStepSize).")
    if stop is None:
        raise SSPError("No stop time: give one (the SSD's DefaultExperiment has no stopTime).")
    if not (math.isfinite(h) and h > 0):
        raise SSPError(f"Step size must be > 0 s, got {h!r}.")
    for what, v in (("stop time", stop), ("start time", t0)):
        if not math.isfinite(v):
            raise SSPError(f"{what} must be a finite number of seconds, got {v!r}.")
    steps = (stop - t0) / h
    if steps > max_steps:
        raise SSPError(
            f"{stop - t0:g} s in steps of {h:g} s is {steps:.4g} communication steps, more than the "
            f"limit of {max_steps} (allow it with max_steps, --max-steps on the command line)."
        )
    n = int(round(steps))
    if n < 1 or abs(n * h - (stop - t0)) > 1e-6 * h:
        raise SSPError(
            f"Stop time {stop:g} s must be a whole number (>= 1) of steps of {h:g} s after the start "
            f"{t0:g} s."
        )
    return float(h), t0, n


@dataclass(frozen=True)
class LoopSettings:
    """How the master steps the system.

    h [s], t0 [s], n_steps : the communication grid t_k = t0 + k h, k = 0..n_steps
    algorithm : "jacobi" or "gauss-seidel"; order : the components in stepping order (the
        element order for Jacobi)
    record : patterns of the Real outputs recorded (None: every one)
    """

    h: float
    t0: float
    n_steps: int
    algorithm: str
    order: tuple[str, ...]
    record: tuple[str, ...] | None = None


def _run(
    system: SystemStructure,
    shown: str,
    parameter_set: str | None,
    overrides: dict[str, Any],
    settings: dict[str, Any],
    progress: Callable[[float], None] | None,
    log: Callable[[LogMessage], None] | None,
    allow_unconnected: bool,
    csv: str | Path | Callable[[str], str | Path] | None = None,
) -> CosimResult:
    fmus = load_fmus(system)
    problems = check(system, fmus, parameter_set, allow_unconnected)
    if problems:
        raise SSPError(
            f"{shown}: " + ("\n  ".join(["Cannot run:", *problems]) if len(problems) > 1 else problems[0])
        )
    set_name = parameter_set if parameter_set not in (None, "*") else system.default_parameter_set()
    loop = _loop_settings(system, set_name, **settings)
    values = _parameters(system, fmus, parameter_set, overrides)
    fmi_log = _FmiLog(log)
    instances: dict[str, Instance] = {}
    wall0 = time.perf_counter()
    try:
        for name in system.components:
            instances[name] = Instance(name, fmus[name], fmi_log.callbacks, fmi_log.of)
        stop = loop.t0 + loop.n_steps * loop.h
        for name, inst in instances.items():
            fmi_log.clear()
            inst.initialize(loop.t0, stop, values[name])
            errors = fmi_log.of(name)
            if errors:  # pythonfmu cannot fail exitInitializationMode: it logs an error instead
                errors = errors.replace(f"{fmus[name].identifier}: initialization failed: ", "")
                raise FMUError(
                    f"Component {name!r} ({system.components[name].source}) failed to initialize: "
                    f"{errors.rstrip('.')}."
                )
        ports, y, rec_names, rec_idx = _layout(system, fmus, instances, loop.record)
        csv_path = Path(csv(system.name or Path(shown).stem) if callable(csv) else csv) if csv else None
        with contextlib.ExitStack() as stack:
            fh = None
            if csv_path is not None:
                fh = stack.enter_context(csv_path.open("w", newline="", encoding="utf-8"))
                fh.write(",".join(["time", *rec_names]) + "\n")
            writer = RowWriter(
                1 + rec_idx.size, None if fh is None else lambda b: fh.writelines(csv_lines(b))
            )
            try:
                cpu0 = time.thread_time()
                status, message, loop_s = _step(loop, ports, y, rec_idx, fmi_log, progress, writer)
                loop_cpu_s = time.thread_time() - cpu0
            finally:  # an error too keeps the rows up to there in the CSV
                rows = writer.close()
        t_last = loop.t0 + loop.h * (rows.n_rows - 1)
        info = {
            "ssp": shown,
            "system": system.name,
            "scenario": system.scenario,
            "scenario_variants": list(system.set_experiments[set_name].variants)
            if set_name in system.set_experiments
            else list(system.scenario_variants),
            "scenario_segments": system.scenario_segments,
            "parameter_set": set_name if parameter_set != "*" else "*",
            "algorithm": loop.algorithm,
            "order": list(loop.order),
            "h": loop.h,
            "start_time": loop.t0,
            "stop_time": stop,
            "n_steps": loop.n_steps,
            "steps_done": rows.n_rows - 1,
            "loop_s": loop_s,
            "csv_s": writer.block_s,  # of loop_s: writing the CSV as the run goes
            "loop_cpu_s": loop_cpu_s,  # this thread's CPU time: what the loop costs on a busy machine
            "wall_s": time.perf_counter() - wall0,
            "real_time_factor": (t_last - loop.t0) / loop_s if loop_s > 0 else math.inf,
            "components": {
                c: {
                    "source": system.components[c].source,
                    "identifier": fmus[c].identifier,
                    "unzipped": instances[c].fmu.unzipDirectory,
                }
                for c in instances
            },
        }
        if csv_path is not None:
            info["csv"] = str(csv_path)
        return CosimResult.recorded(rows, rec_names, status, message, info, fmi_log.messages, values)
    finally:
        for inst in reversed(list(instances.values())):
            inst.close()


def _loop_settings(
    system: SystemStructure,
    set_name: str | None,
    stop_time: float | None,
    step_size: float | None,
    start_time: float | None,
    algorithm: str,
    order: Sequence[str] | str | None,
    record: Sequence[str] | None,
    max_steps: int = MAX_STEPS,
) -> LoopSettings:
    h, t0, n_steps = _experiment(system, set_name, stop_time, step_size, start_time, max_steps)
    names = list(system.components)
    seq = names
    if order is not None:
        seq = [o.strip() for o in (order.split(",") if isinstance(order, str) else order)]
        if sorted(seq) != sorted(names):
            raise SSPError(
                f"Order must list every component once ({', '.join(names)}), got {', '.join(seq)}."
            )
    if algorithm == "jacobi":
        seq = names
    return LoopSettings(h, t0, n_steps, algorithm, tuple(seq), None if record is None else tuple(record))


_FAILED = ("discard", "error", "fatal")


#: the runs' logs by token (the componentEnvironment their FMUs pass back with every message)
_LOGS: dict[int, weakref.ref[_FmiLog]] = {}
_TOKENS = itertools.count(1)


def _dispatch(env: Any, instance: Any, status: int, category: Any, message: Any) -> None:
    """The one logger callback of the process. fmpy's logger proxy (which formats the
    variadic message) keeps a single target for the whole process: with a callback per run, a
    second run, in a thread or after the first, redirected the first run's messages to itself,
    and once it was freed an FMU's next message called freed memory (a segfault). This one
    lives as long as the process and hands each message to its run by ``env``."""
    ref = _LOGS.get(env or 0)
    log = ref() if ref is not None else None
    if log is not None:
        log._on_log(env, instance, status, category, message)


@functools.cache
def _dispatcher() -> Any:
    from fmpy.fmi2 import fmi2CallbackLoggerTYPE

    return fmi2CallbackLoggerTYPE(_dispatch)  # kept for the life of the process (the cache)


class _FmiLog:
    """The FMUs' logger callback: every message kept (``messages``) and passed to ``log``;
    ``of(instance)`` joins the instance's errors since the last ``clear``."""

    def __init__(self, log: Callable[[LogMessage], None] | None) -> None:
        from fmpy import calloc, free
        from fmpy.fmi2 import (
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
        )
        from fmpy.logging import addLoggerProxy

        self.messages: list[LogMessage] = []
        self.pending: list[LogMessage] = []
        self._log = log
        token = next(_TOKENS)
        _LOGS[token] = weakref.ref(self, lambda _: _LOGS.pop(token, None))
        cb = fmi2CallbackFunctions()
        cb.logger = _dispatcher()
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        cb.componentEnvironment = token
        addLoggerProxy(byref(cb))
        self.callbacks = cb

    def _on_log(self, env: Any, instance: Any, status: int, category: Any, message: Any) -> None:
        try:
            m = LogMessage(
                (instance or b"").decode(errors="replace"),
                STATUS[status] if 0 <= status < len(STATUS) else str(status),
                (category or b"").decode(errors="replace"),
                (message or b"").decode(errors="replace"),
            )
            self.messages.append(m)
            self.pending.append(m)
            if self._log is not None:
                self._log(m)
        except Exception:  # never let an exception cross the C callback
            pass

    def clear(self) -> None:
        self.pending.clear()

    def of(self, instance: str) -> str:
        return "; ".join(
            m.message
            for m in self.pending
            if m.instance == instance and m.status in ("error", "fatal", "discard")
        )

    def failures(self) -> str:
        """Every instance's errors since the last clear, each with its instance's name."""
        return "; ".join(f"{m.instance}: {m.message}" for m in self.pending if m.status in _FAILED)


def _layout(
    system: SystemStructure,
    fmus: dict[str, FmuInfo],
    instances: dict[str, Instance],
    record: Sequence[str] | None,
) -> tuple[dict[str, Port], np.ndarray, list[str], np.ndarray]:
    """The exchange vector y (one slot per Real output that is recorded or feeds a
    connection), each component's port on it, the recorded names and their slots."""
    names = list(instances)
    rec_names = [
        f"{c}.{v.name}"
        for c in names
        for v in fmus[c].of("output")
        if v.type == "Real" and (record is None or _pattern_match(f"{c}.{v.name}", record))
    ]
    if record is not None and not rec_names:
        raise SSPError(f"The record patterns {list(record)} match no Real output.")
    needed: dict[str, dict[str, None]] = {c: {} for c in names}
    for full in rec_names:
        c, _, v = full.partition(".")
        needed[c][v] = None
    for kc in system.connections:  # check() admits Real connections only
        needed[kc.start_element][kc.start_connector] = None
    slot = {f"{c}.{v}": i for i, (c, v) in enumerate((c, v) for c in names for v in needed[c])}
    y = np.zeros(max(1, len(slot)))
    ports: dict[str, Port] = {}
    first = 0
    for c in names:
        variables = fmus[c].variables
        outs = list(needed[c])
        ins = [kc for kc in system.connections if kc.end_element == c]
        ports[c] = Port(
            instances[c],
            [variables[v].vr for v in outs],
            y[first : first + len(outs)],
            [variables[kc.end_connector].vr for kc in ins],
            [slot[kc.start] for kc in ins],
            [kc.factor for kc in ins],
            [kc.offset for kc in ins],
        )
        first += len(outs)
    return ports, y, rec_names, np.array([slot[n] for n in rec_names], dtype=np.intp)


def _exchange(ports: Sequence[Port], y: np.ndarray) -> None:
    """Every output into y, then every input from y."""
    for p in ports:
        p.read()
    for p in ports:
        p.write(y)


def _step(
    loop: LoopSettings,
    ports: dict[str, Port],
    y: np.ndarray,
    rec_idx: np.ndarray,
    fmi_log: _FmiLog,
    progress: Callable[[float], None] | None,
    rows: RowWriter,
) -> tuple[str, str, float]:
    """The communication steps, each row (time, the recorded outputs) appended to ``rows``
    (up to a discarded step): status, message and the loop's wall time [s].

    The Jacobi loop is the hot path: per component and step one doStep, one getReal and one
    setReal through ctypes on arguments bound once (:meth:`Port.calls`), each status given to
    :meth:`Instance.check` unless it is fmi2OK, the inputs gathered with ``ndarray.take``
    into preallocated buffers and the row copied into the writer's preallocated block: no
    numpy array is created per step."""
    seq = [ports[c] for c in loop.order]
    fmi_log.clear()
    _exchange(list(ports.values()), y)
    row = rows.row()
    row[0] = loop.t0
    np.take(y, rec_idx, out=row[1:])
    every = max(1, loop.n_steps // 200)
    h, t0, pending = loop.h, loop.t0, fmi_log.pending
    calls = [p.calls() for p in seq]
    steps = [c[0] for c in calls]
    gets = [c[1] for c in calls if c[1] is not None]
    puts = [c[2] for c in calls if c[2] is not None]
    linear = [p for p, c in zip(seq, calls, strict=True) if p.n_in and c[2] is None]
    take = y.take
    jacobi = loop.algorithm == "jacobi"
    t_c, h_c, true = c_double(t0), c_double(h), c_int(1)  # doStep's arguments
    loop0 = time.perf_counter()
    for k in range(loop.n_steps):
        t = t0 + k * h
        t_c.value = t
        if interrupts.pending:  # Ctrl-C or SIGTERM, acted on between two steps
            why = interrupts.describe(interrupts.pending)
            message = f"{why} at step {k} of {loop.n_steps} (t = {t:.6g} s)"
            return "interrupted", message, time.perf_counter() - loop0
        if pending:
            pending.clear()
        done = True
        if jacobi:
            for fn, c, inst in steps:
                status = fn(c, t_c, h_c, true)
                if status and inst.check("fmi2DoStep", status) == DISCARD:
                    done = False
                    break
        else:
            for p in seq:
                p.write(y)
                if not p.step(t_c, h_c):
                    done = False
                    break
                p.read()
        if not done:
            message = f"t = {t:.6g} s: " + (fmi_log.failures() or "a step was discarded")
            return "diverged", message, time.perf_counter() - loop0
        if jacobi:  # every output into y, then every input from y (_exchange, unrolled)
            for fn, c, vr, n, buf, inst in gets:
                status = fn(c, vr, n, buf)
                if status:
                    inst.check("fmi2GetReal", status)
            for idx, u, fn, c, vr, n, buf, inst in puts:
                take(idx, None, u, "clip")
                status = fn(c, vr, n, buf)
                if status:
                    inst.check("fmi2SetReal", status)
            for p in linear:
                p.write(y)
        row = rows.row()
        row[0] = t0 + (k + 1) * h  # t_k = t0 + k h from the integer k
        take(rec_idx, None, row[1:], "clip")
        if progress is not None and ((k + 1) % every == 0 or k + 1 == loop.n_steps):
            progress((k + 1) / loop.n_steps)
    return "ok", "", time.perf_counter() - loop0
