"""One FMU instance as the master drives it: every FMI call through one status check.

An instance is loaded and instantiated with fmpy's ``FMU2Slave`` (public API: ``dll``,
``component``, ``instantiate``, ``freeInstance``); the master then calls the FMI functions
itself, on function pointers of its own with their C signatures, so that every call's real
status goes through :meth:`Instance.check`.  That check is the only place a status is judged,
as in FMPy's ``_call``:

* ``ok`` and ``warning`` pass (the hot loop calls it only for a status other than ``ok``);
* ``discard`` from ``fmi2DoStep`` is returned (the caller ends the run as diverged);
* anything else raises :class:`~softfmu.errors.FMUCallError` naming the component, the
  function and the status; ``fatal`` (or an unknown status) marks the instance fatal, and a
  fatal instance is never called again, not even to be freed.
"""

from __future__ import annotations

import atexit
import hashlib
import shutil
from collections.abc import Callable, Sequence
from ctypes import CFUNCTYPE, POINTER, c_char_p, c_double, c_int, c_size_t, c_uint, c_void_p
from pathlib import Path
from typing import Any

import numpy as np

from .. import tempdirs
from ..errors import FMUCallError, FMUError
from .ssp import FmuInfo

STATUS = ("ok", "warning", "discard", "error", "fatal", "pending")
OK, WARNING, DISCARD, ERROR, FATAL = range(5)

_VR = POINTER(c_uint)
#: the FMI 2.0 functions the master calls: their arguments after the component
_SIGNATURES: dict[str, tuple[Any, ...]] = {
    "fmi2SetupExperiment": (c_int, c_double, c_double, c_int, c_double),
    "fmi2EnterInitializationMode": (),
    "fmi2ExitInitializationMode": (),
    "fmi2Terminate": (),
    "fmi2DoStep": (c_double, c_double, c_int),
    "fmi2GetReal": (_VR, c_size_t, POINTER(c_double)),
    "fmi2SetReal": (_VR, c_size_t, POINTER(c_double)),
    "fmi2SetInteger": (_VR, c_size_t, POINTER(c_int)),
    "fmi2SetBoolean": (_VR, c_size_t, POINTER(c_int)),
    "fmi2SetString": (_VR, c_size_t, POINTER(c_char_p)),
}
#: ctypes element type of the values of each FMI type (fmi2Boolean is an int)
_C_TYPES: dict[str, Any] = {"Real": c_double, "Integer": c_int, "Boolean": c_int, "String": c_char_p}

_EXTRACTED: dict[str, str] = {}
_TRUE = c_int(1)  # noSetFMUStatePriorToCurrentPoint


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
        _EXTRACTED[key] = extract(str(path), unzipdir=tempdirs.mkdtemp("fmu-"))
    return _EXTRACTED[key]


def c_array(arr: np.ndarray) -> Any:
    """A ctypes double array sharing memory with a float64 numpy array (or a slice of one)."""
    return (c_double * arr.size).from_buffer(arr) if arr.size else (c_double * 1)()  # type: ignore[arg-type]


def c_vrs(values: Sequence[int]) -> Any:
    return (c_uint * max(1, len(values)))(*values)


class Instance:
    """One FMU instance: ``call(function, *args)`` calls an FMI function and checks its status.

    ``do_step``, ``get_real``, ``set_real`` are the raw functions of the hot loop (called with
    ``c`` first and ctypes objects of the C types, their status then given to :meth:`check`
    unless it is fmi2OK); ``log_of`` returns what this
    instance has logged since the master last cleared its log (for error messages).
    """

    def __init__(self, name: str, info: FmuInfo, callbacks: Any, log_of: Callable[[str], str]) -> None:
        from fmpy.fmi2 import FMU2Slave

        self.name, self.info = name, info
        self._log_of = log_of
        self.fatal = False
        self.failed = False  # a call returned error or worse: only fmi2FreeInstance is left
        self.state = "loaded"
        self.fmu = FMU2Slave(
            guid=info.guid,
            unzipDirectory=extracted(info.path),
            modelIdentifier=info.identifier,
            instanceName=name,
        )
        try:
            self.fmu.instantiate(callbacks=callbacks, loggingOn=True)
        except Exception as exc:  # fmpy raises a plain Exception when fmi2Instantiate returns NULL
            self.fmu.freeLibrary()
            self.state = "freed"
            raise FMUError(
                f"Component {name!r}: {info.path.name} could not be instantiated ({exc})."
            ) from None
        self.state = "instantiated"
        self.c = c_void_p(self.fmu.component)
        self._fn = {
            fname: CFUNCTYPE(c_int, c_void_p, *args)((fname, self.fmu.dll))
            for fname, args in _SIGNATURES.items()
        }
        # the hot loop's three functions without argtypes: called with ctypes objects of the
        # exact C types only (c_void_p, c_double, c_int, c_size_t, ctypes arrays), which
        # saves ctypes' conversion (~1 µs of ~2-3 µs per call, measured through fmpy's dll)
        self.do_step = self._untyped("fmi2DoStep")  # (c, c_double t, c_double h, c_int)
        self.get_real = self._untyped("fmi2GetReal")  # (c, c_uint array, c_size_t, c_double array)
        self.set_real = self._untyped("fmi2SetReal")  # the same

    def _untyped(self, fname: str) -> Any:
        dll = self.fmu.dll
        fn = dll._FuncPtr((fname, dll))
        fn.restype = c_int
        return fn

    def check(self, function: str, status: int) -> int:
        """The one judgement of an FMI status (see the module's docstring); returns it."""
        if status <= WARNING or (status == DISCARD and function == "fmi2DoStep"):
            return status
        self.failed = True
        known = 0 <= status < len(STATUS)
        if status == FATAL or not known:
            self.fatal = True
        raise FMUCallError(
            self.name, function, STATUS[status] if known else str(status), self._log_of(self.name)
        )

    def call(self, function: str, *args: Any) -> int:
        """``function(c, *args)`` with its status checked."""
        return self.check(function, self._fn[function](self.c, *args))

    def set_values(self, values: dict[str, Any]) -> None:
        """Set variables by name (grouped by type: one call per type)."""
        by_type: dict[str, tuple[list[int], list[Any]]] = {}
        for name, value in values.items():
            v = self.info.variables[name]
            vrs, vals = by_type.setdefault(v.type, ([], []))
            vrs.append(v.vr)
            vals.append(value.encode() if v.type == "String" else value)
        for typ, (vrs, vals) in by_type.items():
            arr = (_C_TYPES[typ] * len(vals))(*vals)
            self.call(f"fmi2Set{typ}", c_vrs(vrs), len(vrs), arr)

    def initialize(self, t0: float, stop: float, values: dict[str, Any]) -> None:
        """setupExperiment, the parameter values, enter and exit initialization mode."""
        self.call("fmi2SetupExperiment", 0, 0.0, t0, 1, stop)
        self.set_values(values)
        self.call("fmi2EnterInitializationMode")
        self.call("fmi2ExitInitializationMode")
        self.state = "initialized"

    def close(self) -> None:
        """Terminate (when initialized and not failed) and free; a fatal instance is left alone."""
        if self.fatal or self.state in ("freed", "loaded"):
            return
        if self.state == "initialized" and not self.failed:
            try:
                self.call("fmi2Terminate")
            except FMUCallError:
                pass
        try:
            self.fmu.freeInstance()
        except Exception:  # the library may already be gone; nothing left to release
            pass
        self.state = "freed"


class Port:
    """A component's exchange: its outputs read into a slice of y, its inputs gathered from y
    (with ``factor · value + offset`` when a connection transforms)."""

    __slots__ = (
        "inst",
        "n_out",
        "n_out_c",
        "out_vr",
        "out_ct",
        "n_in",
        "n_in_c",
        "in_vr",
        "in_idx",
        "u",
        "u_ct",
        "linear",
        "factor",
        "offset",
    )

    def __init__(
        self,
        inst: Instance,
        out_vrs: Sequence[int],
        y_out: np.ndarray,
        in_vrs: Sequence[int],
        in_idx: Sequence[int],
        factor: Sequence[float],
        offset: Sequence[float],
    ) -> None:
        self.inst = inst
        self.n_out, self.out_vr = len(out_vrs), c_vrs(out_vrs)
        self.n_out_c = c_size_t(self.n_out)
        self.out_ct = c_array(y_out)
        self.n_in, self.in_vr = len(in_vrs), c_vrs(in_vrs)
        self.n_in_c = c_size_t(self.n_in)
        self.in_idx = np.array(in_idx, dtype=np.intp)
        self.u = np.zeros(self.n_in)
        self.u_ct = c_array(self.u)
        self.factor, self.offset = np.array(factor, dtype=float), np.array(offset, dtype=float)
        self.linear = bool(np.any(self.factor != 1.0) or np.any(self.offset != 0.0))

    def read(self) -> None:
        """The outputs into y."""
        if self.n_out:
            s = self.inst
            status = s.get_real(s.c, self.out_vr, self.n_out_c, self.out_ct)
            if status:  # fmi2OK (0) needs no judgement: everything else goes to check
                s.check("fmi2GetReal", status)

    def write(self, y: np.ndarray) -> None:
        """The inputs from y."""
        if self.n_in:
            # the method with mode="clip" (the indices are valid): np.take(..., out=) costs
            # ~5 µs per call (dispatch, and a buffered copy for mode="raise"), this ~0.5 µs
            y.take(self.in_idx, None, self.u, "clip")
            if self.linear:
                self.u *= self.factor
                self.u += self.offset
            s = self.inst
            status = s.set_real(s.c, self.in_vr, self.n_in_c, self.u_ct)
            if status:
                s.check("fmi2SetReal", status)

    def step(self, t: c_double, h: c_double) -> bool:
        """doStep(t, h) (ctypes doubles); False when the FMU discarded the step."""
        s = self.inst
        status = s.do_step(s.c, t, h, _TRUE)
        return not status or s.check("fmi2DoStep", status) != DISCARD

    def calls(self) -> tuple[tuple[Any, ...], tuple[Any, ...] | None, tuple[Any, ...] | None]:
        """The master's hot loop's view of this port: its doStep, getReal and setReal with
        their arguments bound once, ``(function, c, ..., instance)``; getReal None without
        outputs, setReal None without inputs or with a linear transformation (then
        :meth:`write`), setReal's tuple led by the gather (indices, buffer)."""
        s = self.inst
        get = (s.get_real, s.c, self.out_vr, self.n_out_c, self.out_ct, s) if self.n_out else None
        put = (
            (self.in_idx, self.u, s.set_real, s.c, self.in_vr, self.n_in_c, self.u_ct, s)
            if self.n_in and not self.linear
            else None
        )
        return (s.do_step, s.c, s), get, put
