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
* every instance is terminated and freed whatever happens (except after fmi2Fatal, when a
  pythonfmu instance must not be touched again); FMU log messages are collected (logging on)
  and passed to ``log``; an FMU that logs an error while initializing (a parameter out of
  range: pythonfmu cannot fail ``exitInitializationMode``) stops the run with that message.

Speed: one ``fmi2GetReal`` and one ``fmi2SetReal`` per FMU and step, on preallocated ctypes
arrays that share memory with numpy (the exchange is one ``numpy.take``).
"""

from __future__ import annotations

import atexit
import csv
import fnmatch
import hashlib
import logging
import math
import shutil
import tempfile
import time
from collections.abc import Callable, Sequence
from ctypes import byref, c_double, c_uint
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .ssp import FmuInfo, SSPError, SystemStructure, check, fmu_info, open_ssp, ranges, resolve, settable

ALGORITHMS = ("jacobi", "gauss-seidel")
STATUS = ("ok", "warning", "discard", "error", "fatal", "pending")
_log = logging.getLogger("softfmu.cosim")


@dataclass(frozen=True)
class LogMessage:
    instance: str
    status: str
    category: str
    message: str

    def __str__(self) -> str:
        return f"[{self.instance}] {self.status}: {self.message}"


def _default_log(m: LogMessage) -> None:
    level = {"ok": logging.DEBUG, "warning": logging.WARNING}.get(m.status, logging.ERROR)
    _log.log(level, "%s", m)


# -- the result -----------------------------------------------------------------------------
class CosimResult:
    """t (N+1,); ``names`` the recorded scalars ``component.variable``; ``data`` (N+1, len(names)).

    Like :class:`softfmu.sim.closed_loop.ClosedLoopResult`: ``res["plant.q"]`` is the (N+1, n)
    array of ``plant.q[1..n]``, ``res["plant.q[3]"]`` one column; ``to_csv`` writes ``time``
    and one column per scalar with the same names; status ``"ok"`` or ``"diverged"``.
    ``parameters``: the values set, per component; ``messages``: the FMUs' log.
    """

    def __init__(
        self,
        t: np.ndarray,
        names: Sequence[str],
        data: np.ndarray,
        status: str = "ok",
        message: str = "",
        info: dict[str, Any] | None = None,
        messages: list[LogMessage] | None = None,
        parameters: dict[str, dict[str, Any]] | None = None,
    ) -> None:
        self.t = np.asarray(t, dtype=float)
        self.names = list(names)
        self.data = np.asarray(data, dtype=float).reshape(len(self.t), len(self.names))
        self.status, self.message = status, message
        self.info = info or {}
        self.messages = messages or []
        self.parameters = parameters or {}
        self._col = {n: i for i, n in enumerate(self.names)}
        groups: dict[str, list[tuple[int, int]]] = {}
        for i, n in enumerate(self.names):
            base, br, rest = n.partition("[")
            if br and rest.endswith("]") and rest[:-1].isdigit():
                groups.setdefault(base, []).append((int(rest[:-1]), i))
            else:
                groups.setdefault(n, []).append((1, i))
        self._groups = {g: [i for _, i in sorted(v)] for g, v in groups.items()}

    @property
    def signals(self) -> dict[str, np.ndarray]:
        """``component.variable`` → (N+1, n) array of its scalars in index order."""
        return {g: self.data[:, idx] for g, idx in self._groups.items()}

    def __getitem__(self, name: str) -> np.ndarray:
        if name in self._groups:
            return self.data[:, self._groups[name]]
        if name in self._col:
            return self.data[:, self._col[name]]
        raise KeyError(f"no recorded signal {name!r}; signals: {', '.join(self._groups)}")

    def __contains__(self, name: str) -> bool:
        return name in self._groups or name in self._col

    def columns(self) -> list[str]:
        return ["time", *self.names]

    def table(self) -> np.ndarray:
        return np.column_stack([self.t, self.data])

    def to_csv(self, path: str | Path) -> Path:
        """Write atomically; values as the shortest repr that reads back exactly."""
        path = Path(path)
        tmp = path.with_suffix(path.suffix + ".tmp")
        with tmp.open("w", newline="") as fh:
            fh.write(",".join(self.columns()) + "\n")
            rep = float.__repr__
            fh.writelines(",".join(map(rep, row)) + "\n" for row in self.table().tolist())
        tmp.replace(path)
        return path

    @classmethod
    def from_csv(cls, path: str | Path) -> CosimResult:
        """A result read back from :meth:`to_csv` (or ClosedLoopResult.to_csv) output."""
        path = Path(path)
        with path.open(newline="") as fh:
            header = next(csv.reader(fh))
        if not header or header[0] != "time":
            raise SSPError(f"{path}: not a results CSV (first column must be 'time')")
        table = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
        return cls(table[:, 0], header[1:], table[:, 1:], info={"csv": str(path)})


# -- FMUs -----------------------------------------------------------------------------------
_EXTRACTED: dict[str, str] = {}


def _cleanup() -> None:
    for d in _EXTRACTED.values():
        shutil.rmtree(d, ignore_errors=True)


atexit.register(_cleanup)


def extracted(path: Path) -> str:
    """The FMU unpacked once per process and content (later pythonfmu instances keep using the
    first instance's folder, so it must live as long as the process)."""
    from fmpy import extract

    key = hashlib.sha256(path.read_bytes()).hexdigest()
    if key not in _EXTRACTED:
        _EXTRACTED[key] = extract(str(path), unzipdir=tempfile.mkdtemp(prefix="softfmu_fmu_"))
    return _EXTRACTED[key]


class _Slave:
    """One FMU instance with raw access to the FMI functions it is stepped with."""

    def __init__(self, name: str, info: FmuInfo, callbacks: Any) -> None:
        from fmpy.fmi2 import FMU2Slave

        self.name, self.info = name, info
        self.fatal = False
        self.state = "loaded"
        self.fmu = FMU2Slave(
            guid=info.guid,
            unzipDirectory=extracted(info.path),
            modelIdentifier=info.identifier,
            instanceName=name,
        )
        try:
            self.fmu.instantiate(callbacks=callbacks, loggingOn=True)
        except Exception as exc:
            self.fmu.freeLibrary()
            self.state = "freed"
            raise SSPError(
                f"component {name!r}: {info.path.name} could not be instantiated ({exc})"
            ) from None
        self.state = "instantiated"
        self.c = self.fmu.component
        fn = getattr(self.fmu, "_functions", {})

        def raw(n: str) -> Any:
            return fn.get(n) or getattr(self.fmu, n)

        self.do_step = raw("fmi2DoStep")
        self.get_real = raw("fmi2GetReal")
        self.set_real = raw("fmi2SetReal")

    def call(self, what: str, fn: Callable[..., Any], *args: Any, **kwargs: Any) -> None:
        """A wrapped fmpy call; FMICallException → SSPError (fatal remembered)."""
        from fmpy.fmi1 import FMICallException

        try:
            fn(*args, **kwargs)
        except FMICallException as exc:
            if exc.status >= 4:
                self.fatal = True
            raise SSPError(f"component {self.name!r}: {what} failed ({STATUS[exc.status]})") from None

    def close(self) -> None:
        from fmpy.fmi1 import FMICallException

        if self.fatal or self.state in ("freed", "loaded"):
            return  # after fmi2Fatal a pythonfmu instance must not be called again
        if self.state == "initialized":
            try:
                self.fmu.terminate()
            except FMICallException:
                pass
        try:
            self.fmu.freeInstance()
        except Exception:
            pass
        self.state = "freed"


@dataclass
class _Port:
    """A component's exchange buffers: outputs into a slice of y, inputs gathered from y."""

    slave: _Slave
    n_out: int
    out_vr: Any
    out_ct: Any
    n_in: int
    in_vr: Any
    in_idx: np.ndarray
    u: np.ndarray
    u_ct: Any
    linear: bool
    factor: np.ndarray
    offset: np.ndarray


def _ct(arr: np.ndarray) -> Any:
    """A ctypes double array sharing memory with a float64 numpy array (or a slice of one)."""
    return (c_double * arr.size).from_buffer(arr) if arr.size else (c_double * 1)()  # type: ignore[arg-type]


def _vrs(values: Sequence[int]) -> Any:
    return (c_uint * max(1, len(values)))(*values)


# -- the master -----------------------------------------------------------------------------
def _convert(value: Any, typ: str, what: str) -> Any:
    v: Any
    try:
        if typ == "Real":
            v = float(value)
        elif typ == "Integer":
            f = float(value)
            if f != int(f):
                raise ValueError
            v = int(f)
        elif typ == "Boolean":
            if isinstance(value, str):
                if value.lower() not in ("true", "false", "1", "0"):
                    raise ValueError
                v = value.lower() in ("true", "1")
            else:
                v = bool(value)
        else:
            v = str(value)
    except (TypeError, ValueError):
        raise SSPError(f"{what}: {value!r} is not a valid {typ}") from None
    return v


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
                out[c.name][name] = _convert(p.value, v.type, f"{b.where}: {name}")
    for b in chosen(system.bindings):
        for p in b.values:
            comp, _, name = resolve(b, p).partition(".")
            v = fmus[comp].variables[name]
            out[comp][name] = _convert(p.value, v.type, f"{b.where}: {comp}.{name}")
    for key, value in overrides.items():
        comp, dot, name = key.partition(".")
        if not dot or comp not in system.components:
            raise SSPError(
                f"override {key!r}: give component.variable with a component of "
                f"{', '.join(system.components)}"
            )
        var = fmus[comp].variables.get(name)
        if var is None:
            params = [x.name for x in fmus[comp].variables.values() if x.causality == "parameter"]
            raise SSPError(
                f"override {key!r}: {comp} has no variable {name!r} (parameters: {ranges(params)})"
            )
        if not settable(var):
            raise SSPError(f"override {key!r}: {comp}.{name} is an {var.causality} and cannot be set")
        out[comp][name] = _convert(value, var.type, f"override {key!r}")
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


def _set_values(s: _Slave, values: dict[str, Any]) -> None:
    by_type: dict[str, tuple[list[int], list[Any]]] = {}
    for name, value in values.items():
        v = s.info.variables[name]
        vrs, vals = by_type.setdefault(v.type, ([], []))
        vrs.append(v.vr)
        vals.append(value)
    for typ, (vrs, vals) in by_type.items():
        fn = {"Real": s.fmu.setReal, "Integer": s.fmu.setInteger, "Boolean": s.fmu.setBoolean}.get(typ)
        if fn is None:
            s.call(f"set {typ} parameters", s.fmu.setString, vrs, [x.encode() for x in vals])
        else:
            s.call(f"set {typ} parameters", fn, vrs, vals)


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

    Raises :class:`~softfmu.cosim.ssp.SSPError` (a :class:`~softfmu.errors.SoftFMUError`) for
    anything malformed or an FMU that fails to initialize; a discarded step is a result with
    status ``"diverged"``.  pythonfmu FMUs leak memory per instance and may corrupt the heap at
    exit after many instances: run many simulations in worker processes (ending with os._exit).
    """
    if algorithm is not None and algorithm not in ALGORITHMS:
        raise SSPError(f"algorithm must be one of {', '.join(ALGORITHMS)}, got {algorithm!r}")
    with open_ssp(path) as system:
        if algorithm is None:
            exp = system.set_experiments.get(parameter_set or "nominal")
            algorithm = (exp.algorithm if exp else None) or "jacobi"
        return _run(
            system,
            str(path),
            parameter_set,
            stop_time,
            step_size,
            start_time,
            algorithm,
            order,
            dict(overrides or {}),
            progress,
            record,
            log,
            allow_unconnected,
        )


def load_fmus(system: SystemStructure) -> dict[str, FmuInfo]:
    return {c.name: fmu_info(c.path, f"component {c.name!r}: {c.source}") for c in system.components.values()}


def _experiment(
    system: SystemStructure,
    set_name: str | None,
    stop_time: float | None,
    step_size: float | None,
    start_time: float | None,
) -> tuple[float, float, int]:
    exp = system.set_experiments.get(set_name or "")
    h = step_size or (exp.step_size if exp else None) or system.step_size
    stop = stop_time if stop_time is not None else (exp.stop_time if exp else None) or system.stop_time
    t0 = float(start_time if start_time is not None else system.start_time)
    if h is None:
        raise SSPError("no step size: give one (the SSD has no osp:FixedStepAlgorithm baseStepSize)")
    if stop is None:
        raise SSPError("no stop time: give one (the SSD's DefaultExperiment has no stopTime)")
    if not (math.isfinite(h) and h > 0):
        raise SSPError(f"step size must be > 0 s, got {h!r}")
    n = int(round((stop - t0) / h))
    if n < 1 or abs(n * h - (stop - t0)) > 1e-6 * h:
        raise SSPError(
            f"stop time {stop:g} s must be a whole number (>= 1) of steps of {h:g} s after the start {t0:g} s"
        )
    return float(h), t0, n


def _run(
    system: SystemStructure,
    shown: str,
    parameter_set: str | None,
    stop_time: float | None,
    step_size: float | None,
    start_time: float | None,
    algorithm: str,
    order: Sequence[str] | None,
    overrides: dict[str, Any],
    progress: Callable[[float], None] | None,
    record: Sequence[str] | None,
    log: Callable[[LogMessage], None] | None,
    allow_unconnected: bool,
) -> CosimResult:
    from fmpy import calloc, free
    from fmpy.fmi2 import (
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
    )
    from fmpy.logging import addLoggerProxy

    fmus = load_fmus(system)
    problems = check(system, fmus, parameter_set, allow_unconnected)
    if problems:
        raise SSPError(
            f"{shown}: " + ("\n  ".join(["cannot run:", *problems]) if len(problems) > 1 else problems[0])
        )
    set_name = parameter_set if parameter_set not in (None, "*") else system.default_parameter_set()
    h, t0, n_steps = _experiment(system, set_name, stop_time, step_size, start_time)
    names = list(system.components)
    if order is not None:
        order = [o.strip() for o in (order.split(",") if isinstance(order, str) else order)]
        if sorted(order) != sorted(names):
            raise SSPError(
                f"order must list every component once ({', '.join(names)}), got {', '.join(order)}"
            )
    else:
        order = names
    values = _parameters(system, fmus, parameter_set, overrides)

    messages: list[LogMessage] = []
    pending: list[LogMessage] = []

    def on_log(env: Any, instance: Any, status: int, category: Any, message: Any) -> None:
        try:
            m = LogMessage(
                (instance or b"").decode(errors="replace"),
                STATUS[status] if 0 <= status < len(STATUS) else str(status),
                (category or b"").decode(errors="replace"),
                (message or b"").decode(errors="replace"),
            )
            messages.append(m)
            pending.append(m)
            if log is not None:
                log(m)
        except Exception:  # never let an exception cross the C callback
            pass

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(on_log)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    addLoggerProxy(byref(cb))

    def errors_of(name: str) -> list[str]:
        out = [m.message for m in pending if m.instance == name and m.status in ("error", "fatal", "discard")]
        return out

    slaves: dict[str, _Slave] = {}
    wall0 = time.perf_counter()
    try:
        for name in names:
            slaves[name] = _Slave(name, fmus[name], cb)
        stop_abs = t0 + n_steps * h
        for name in names:
            s = slaves[name]
            pending.clear()
            s.call("setupExperiment", s.fmu.setupExperiment, startTime=t0, stopTime=stop_abs)
            _set_values(s, values[name])
            s.call("enterInitializationMode", s.fmu.enterInitializationMode)
            s.call("exitInitializationMode", s.fmu.exitInitializationMode)
            s.state = "initialized"
            errs = errors_of(name)
            if errs:
                raise SSPError(
                    f"component {name!r} ({system.components[name].source}) failed to initialize: "
                    + "; ".join(errs)
                )
        return _loop(
            system,
            fmus,
            slaves,
            order,
            algorithm,
            h,
            t0,
            n_steps,
            progress,
            record,
            messages,
            pending,
            values,
            set_name,
            parameter_set,
            shown,
            wall0,
        )
    finally:
        for s in reversed(list(slaves.values())):
            s.close()


def _loop(
    system: SystemStructure,
    fmus: dict[str, FmuInfo],
    slaves: dict[str, _Slave],
    order: Sequence[str],
    algorithm: str,
    h: float,
    t0: float,
    n_steps: int,
    progress: Callable[[float], None] | None,
    record: Sequence[str] | None,
    messages: list[LogMessage],
    pending: list[LogMessage],
    values: dict[str, dict[str, Any]],
    set_name: str | None,
    parameter_set: str | None,
    shown: str,
    wall0: float,
) -> CosimResult:
    names = list(slaves)
    # every Real output that is recorded or feeds a connection gets a slot in y
    rec_names = [
        f"{c}.{v.name}"
        for c in names
        for v in fmus[c].of("output")
        if v.type == "Real" and (record is None or _pattern_match(f"{c}.{v.name}", record))
    ]
    if record is not None and not rec_names:
        raise SSPError(f"record: no Real output matches {list(record)}")
    needed: dict[str, dict[str, None]] = {c: {} for c in names}
    for full in rec_names:
        c, _, v = full.partition(".")
        needed[c][v] = None
    real_conns = system.connections  # check() admits Real connections only
    for kc in real_conns:
        needed[kc.start_element][kc.start_connector] = None
    slot: dict[str, int] = {}
    out_vars: dict[str, list[str]] = {}
    for c in names:
        out_vars[c] = list(needed[c])
        for v in out_vars[c]:
            slot[f"{c}.{v}"] = len(slot)
    y = np.zeros(max(1, len(slot)))
    offsets = {}
    off = 0
    for c in names:
        offsets[c] = off
        off += len(out_vars[c])

    ports: dict[str, _Port] = {}
    for c in names:
        fi = fmus[c]
        n_out = len(out_vars[c])
        ins = [kc for kc in real_conns if kc.end_element == c]
        factor = np.array([kc.factor for kc in ins])
        offset = np.array([kc.offset for kc in ins])
        u = np.zeros(max(1, len(ins)))
        ports[c] = _Port(
            slaves[c],
            n_out,
            _vrs([fi.variables[v].vr for v in out_vars[c]]),
            _ct(y[offsets[c] : offsets[c] + n_out]) if n_out else None,
            len(ins),
            _vrs([fi.variables[kc.end_connector].vr for kc in ins]),
            np.array([slot[kc.start] for kc in ins], dtype=np.intp),
            u,
            _ct(u),
            bool(len(ins) and (np.any(factor != 1.0) or np.any(offset != 0.0))),
            factor,
            offset,
        )
    rec_idx = np.array([slot[n] for n in rec_names], dtype=np.intp)
    N1 = n_steps + 1
    rows = np.full((N1, len(rec_names)), np.nan)
    t_grid = t0 + h * np.arange(N1)

    def fail(c: str, what: str, rc: int) -> None:
        s = slaves[c]
        if rc >= 4:
            s.fatal = True
        raise SSPError(
            f"component {c!r}: {what} returned {STATUS[rc] if rc < len(STATUS) else rc}: "
            + "; ".join(m.message for m in pending if m.instance == c)
        )

    def get(c: str) -> None:
        p = ports[c]
        if p.n_out:
            rc = p.slave.get_real(p.slave.c, p.out_vr, p.n_out, p.out_ct)
            if rc > 1:
                fail(c, "fmi2GetReal", rc)

    def put(c: str) -> None:
        p = ports[c]
        if p.n_in:
            np.take(y, p.in_idx, out=p.u[: p.n_in])
            if p.linear:
                p.u[: p.n_in] *= p.factor
                p.u[: p.n_in] += p.offset
            rc = p.slave.set_real(p.slave.c, p.in_vr, p.n_in, p.u_ct)
            if rc > 1:
                fail(c, "fmi2SetReal", rc)

    pending.clear()
    for c in names:
        get(c)
    for c in names:
        put(c)
    rows[0] = y[rec_idx]
    status, message, k_last = "ok", "", n_steps
    every = max(1, n_steps // 200)
    seq_names = list(names if algorithm == "jacobi" else order)
    # the hot loop works on prebuilt tuples: (function, instance, arrays ..., name)
    steps = [(ports[c].slave.do_step, ports[c].slave.c, c) for c in seq_names]
    gets = {
        c: (p.slave.get_real, p.slave.c, p.out_vr, p.n_out, p.out_ct) for c, p in ports.items() if p.n_out
    }
    puts = {
        c: (
            p.slave.set_real,
            p.slave.c,
            p.in_vr,
            p.n_in,
            p.u_ct,
            p.in_idx,
            p.u[: p.n_in],
            p.linear,
            p.factor,
            p.offset,
        )
        for c, p in ports.items()
        if p.n_in
    }
    get_seq = [(c, *gets[c]) for c in seq_names if c in gets]
    put_seq = [(c, *puts[c]) for c in seq_names if c in puts]
    take = np.take
    loop0 = time.perf_counter()
    for k in range(n_steps):
        t = t0 + k * h
        if pending:
            pending.clear()
        rc = 0
        if algorithm == "jacobi":
            for do_step, inst, c in steps:
                rc = do_step(inst, t, h, 1)
                if rc > 1:
                    if rc == 2:
                        break
                    fail(c, "fmi2DoStep", rc)
            else:
                for c, get_real, inst, vr, n, ct in get_seq:
                    if get_real(inst, vr, n, ct) > 1:
                        fail(c, "fmi2GetReal", 3)
                for c, set_real, inst, vr, n, ct, idx, u, linear, factor, offset in put_seq:
                    take(y, idx, out=u)
                    if linear:
                        u *= factor
                        u += offset
                    if set_real(inst, vr, n, ct) > 1:
                        fail(c, "fmi2SetReal", 3)
        else:
            for do_step, inst, c in steps:
                put(c)
                rc = do_step(inst, t, h, 1)
                if rc > 1:
                    if rc == 2:
                        break
                    fail(c, "fmi2DoStep", rc)
                get(c)
        if rc == 2:
            who = [m for m in pending if m.status in ("error", "discard", "fatal")]
            status = "diverged"
            message = f"t = {t:.6g} s: " + (
                "; ".join(f"{m.instance}: {m.message}" for m in who) or "a step was discarded"
            )
            k_last = k
            break
        take(y, rec_idx, out=rows[k + 1])
        if progress is not None and ((k + 1) % every == 0 or k + 1 == n_steps):
            progress((k + 1) / n_steps)
    loop_s = time.perf_counter() - loop0
    if status != "ok":
        rows, t_grid = rows[: k_last + 1], t_grid[: k_last + 1]
    wall = time.perf_counter() - wall0
    info = {
        "ssp": shown,
        "system": system.name,
        "scenario": system.scenario,
        "scenario_variants": list(system.set_experiments[set_name].variants)
        if set_name in system.set_experiments
        else list(system.scenario_variants),
        "parameter_set": set_name if parameter_set != "*" else "*",
        "algorithm": algorithm,
        "order": list(order) if algorithm == "gauss-seidel" else list(names),
        "h": h,
        "start_time": t0,
        "stop_time": t0 + n_steps * h,
        "n_steps": n_steps,
        "loop_s": loop_s,
        "wall_s": wall,
        "real_time_factor": (float(t_grid[-1]) - t0) / loop_s if loop_s > 0 else math.inf,
        "components": {
            c: {
                "source": system.components[c].source,
                "identifier": fmus[c].identifier,
                "unzipped": slaves[c].fmu.unzipDirectory,
            }
            for c in names
        },
    }
    return CosimResult(t_grid, rec_names, rows, status, message, info, messages, values)
