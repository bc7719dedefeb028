"""Calling model functions: generated C through ctypes, or CasADi's VM as the fallback.

Both back-ends evaluate the same CasADi expression graph, so they agree to rounding.  Inputs
and outputs are dense float64 arrays; matrices are returned as (rows, cols) arrays.
"""

from __future__ import annotations

import ctypes
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ParameterError, StateError

_int = ctypes.c_longlong
_dbl_p = ctypes.POINTER(ctypes.c_double)


@dataclass(frozen=True)
class Signature:
    """Names and shapes of a function's inputs and outputs (from the kernel's metadata)."""

    name: str
    in_names: tuple[str, ...]
    in_shapes: tuple[tuple[int, int], ...]
    out_names: tuple[str, ...]
    out_shapes: tuple[tuple[int, int], ...]

    @classmethod
    def from_meta(cls, meta: dict[str, Any]) -> Signature:
        return cls(
            meta["name"],
            tuple(meta["in_names"]),
            tuple(tuple(s) for s in meta["in_shapes"]),  # type: ignore[misc]
            tuple(meta["out_names"]),
            tuple(tuple(s) for s in meta["out_shapes"]),  # type: ignore[misc]
        )

    def to_meta(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "in_names": list(self.in_names),
            "in_shapes": [list(s) for s in self.in_shapes],
            "out_names": list(self.out_names),
            "out_shapes": [list(s) for s in self.out_shapes],
        }


def _as_out(buf: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    r, c = shape
    if c == 1:
        return buf.copy()
    return buf.reshape((c, r)).T.copy()  # CasADi is column-major


def _views(block: np.ndarray, shapes: Sequence[tuple[int, int]]) -> list[np.ndarray]:
    out, at = [], 0
    for r, c in shapes:
        out.append(block[at : at + r * c])
        at += r * c
    return out


class Function:
    """A model function; call with arrays, get a tuple of arrays (vectors flat).

    ``inputs`` are consecutive views of one array, ``input_block``: inputs that follow each
    other can be written in one assignment."""

    sig: Signature
    backend: str
    input_block: np.ndarray
    inputs: list[np.ndarray]
    outputs: list[np.ndarray]

    def _buffers(self) -> None:
        self.input_block = np.zeros(sum(r * c for r, c in self.sig.in_shapes))
        self.inputs = _views(self.input_block, self.sig.in_shapes)
        self.outputs = [np.zeros(r * c) for r, c in self.sig.out_shapes]

    def __call__(self, *args: Any) -> tuple[np.ndarray, ...]:
        """Copy the inputs in, evaluate, return copies of the outputs."""
        for buf, a in zip(self.inputs, self._check(args), strict=True):
            buf[:] = a
        self.eval()
        return tuple(_as_out(b, s) for b, s in zip(self.outputs, self.sig.out_shapes, strict=True))

    def eval(self) -> None:
        """Evaluate in place: read ``self.inputs``, write ``self.outputs`` (the fast path)."""
        raise NotImplementedError

    def clone(self) -> Function:
        """The same function with its own input/output buffers."""
        raise NotImplementedError

    def _check(self, args: Sequence[Any]) -> list[np.ndarray]:
        if len(args) != len(self.sig.in_names):
            raise ParameterError(
                f"{self.sig.name} takes {len(self.sig.in_names)} inputs {self.sig.in_names}, got {len(args)}."
            )
        out = []
        for name, shape, a in zip(self.sig.in_names, self.sig.in_shapes, args, strict=True):
            arr = np.asarray(a, dtype=float)
            size = shape[0] * shape[1]
            if arr.size != size:
                raise ParameterError(
                    f"{self.sig.name}: Input {name} must have {size} entries, got {arr.size}."
                )
            out.append(np.ascontiguousarray(arr.T if arr.ndim == 2 else arr, dtype=float).reshape(-1))
        return out


class CFunction(Function):
    """A CasADi-generated C function in a shared library."""

    backend = "c"

    def __init__(self, lib: ctypes.CDLL, sig: Signature) -> None:
        self.sig = sig
        self._lib = lib
        fn = getattr(lib, sig.name)
        fn.restype = ctypes.c_int
        fn.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int]
        work = getattr(lib, sig.name + "_work")
        sz = [_int(), _int(), _int(), _int()]
        work(*[ctypes.byref(s) for s in sz])
        n_arg, n_res, n_iw, n_w = (max(int(s.value), 1) for s in sz)
        self._fn = fn
        self._buffers()
        self._arg = (_dbl_p * n_arg)(*[b.ctypes.data_as(_dbl_p) for b in self.inputs])
        self._res = (_dbl_p * n_res)(*[b.ctypes.data_as(_dbl_p) for b in self.outputs])
        self._iw = (_int * n_iw)()
        self._w = (ctypes.c_double * n_w)()
        self._args = (
            ctypes.addressof(self._arg),
            ctypes.addressof(self._res),
            ctypes.addressof(self._iw),
            ctypes.addressof(self._w),
            0,
        )

    def clone(self) -> CFunction:
        return CFunction(self._lib, self.sig)

    @property
    def pointers(self) -> tuple[int, ...]:
        """(function, arg, res, iw, w) addresses, for C code that calls this kernel itself
        (:mod:`softfmu.runtime.driver`); the buffers stay owned by this object."""
        fn = ctypes.cast(self._fn, ctypes.c_void_p).value
        assert fn is not None
        return (fn, *self._args[:4])

    def eval(self) -> None:
        if self._fn(*self._args) != 0:
            raise StateError(f"The compiled function {self.sig.name} failed.")


class CasadiFunction(Function):
    """The same function evaluated by CasADi's virtual machine (no compiler needed)."""

    backend = "casadi"

    def __init__(self, fn: Any, sig: Signature) -> None:
        self.sig = sig
        self._fn = fn
        self._buffers()

    def clone(self) -> CasadiFunction:
        return CasadiFunction(self._fn, self.sig)

    def eval(self) -> None:
        res = self._fn.call([b for b in self.inputs])
        for buf, r, shape in zip(self.outputs, res, self.sig.out_shapes, strict=True):
            buf[:] = np.asarray(r, dtype=float).reshape(shape).T.reshape(-1)
