"""The compiled substep loop (``advance.c``): built once, cached like a kernel, shipped in FMUs.

:class:`~softfmu.runtime.integrator.Integrator` runs its substeps through it whenever the
model's ``step`` kernel is generated C; otherwise (CasADi VM back-end, no compiler, a library
the loader rejects) it keeps its Python loop, which is the same algorithm and the reference the
tests compare against.  The Python loop costs ~9 µs of interpreter time per substep against
1.8–3 µs for the kernel itself; the planar robot and the soft pendulum take 10–40 substeps per
communication step.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import subprocess
import tempfile
from pathlib import Path

from ..errors import BuildError

SOURCE = Path(__file__).with_name("advance.c")
LIBRARY = "advance.so"
CFLAGS = ("-O2", "-fPIC", "-shared")

#: return codes of softfmu_advance
OK, TOO_MANY, H_MIN, DOMAIN, KERNEL = range(5)

_int = ctypes.c_longlong
_ptr = ctypes.c_void_p


class Settings(ctypes.Structure):
    """``sf_settings`` of advance.c (same field order and types)."""

    _fields_ = [
        ("rtol", ctypes.c_double),
        ("atol", ctypes.c_double),
        ("h_max", ctypes.c_double),
        ("h_min", ctypes.c_double),
        ("max_substeps", _int),
        ("by_position", _int),
        ("nx", _int),
        ("has_lower", _int),
    ]


@functools.cache
def source_hash() -> str:
    h = hashlib.sha256(SOURCE.read_bytes())
    h.update(" ".join(CFLAGS).encode())
    return h.hexdigest()[:16]


def compile_library(dest: Path, cc: str) -> None:
    """Compile advance.c to ``dest`` (written under a temporary name, then renamed)."""
    dest.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=dest.parent) as tmp:
        out = Path(tmp) / LIBRARY
        proc = subprocess.run(
            [cc, *CFLAGS, "-o", str(out), str(SOURCE), "-lm"], capture_output=True, encoding="utf-8"
        )
        if proc.returncode != 0:
            raise BuildError(f"compiling {SOURCE.name} failed:\n{proc.stderr[-2000:]}")
        os.replace(out, dest)


@functools.cache
def load(path: Path) -> ctypes.CDLL | None:
    """The library at ``path`` with its entry point typed, or None when it cannot be loaded
    (once per path and process: every integrator of a model shares it)."""
    try:
        lib = ctypes.CDLL(str(path))
    except OSError:
        return None
    fn = lib.softfmu_advance
    fn.restype = ctypes.c_int
    # step, arg, res, iw, w, settings, lower, H, x, io, stats
    fn.argtypes = [_ptr, _ptr, _ptr, _ptr, _ptr, _ptr, _ptr, ctypes.c_double, _ptr, _ptr, _ptr]
    return lib
