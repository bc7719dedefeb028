"""The runtime's C library: built once from its sources, cached like a kernel, shipped in FMUs.

One shared library (``advance.so``) holds every hand-written C source of the runtime, each
also compiled by the native FMUs from their ``sources/``:

* ``advance.c``: the substep loop of the integrator (below);
* ``noise.c``: the measurement-noise generator (:mod:`.noise`);
* ``actuation.c``: the damped inverse of A (:mod:`softfmu.control.actuation`);
* ``lqr.c``: the LQR gain (ZOH + DARE, :mod:`softfmu.control.baselines`);
* ``loop.c``: the sampled closed loop's exchange steps (:mod:`softfmu.sim.native_loop`; the
  library only).

:func:`shared` is the process's copy for the library's own users (noise, actuation, LQR): the
library bundled next to this module inside an FMU, else the cached build (compiled on first use
when a compiler is there), else None, and every user then runs its Python twin.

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
from typing import Any

from ..errors import BuildError
from .cachedir import cache_root, compiler, locked, notice

_HERE = Path(__file__).resolve().parent
#: the C sources compiled into the library, and the headers they include
SOURCES = tuple(_HERE / f for f in ("advance.c", "noise.c", "actuation.c", "lqr.c", "loop.c"))
HEADERS = tuple(_HERE / f for f in ("advance.h", "noise.h", "actuation.h", "lqr.h"))
SOURCE = SOURCES[0]
LIBRARY = "advance.so"
#: -ffp-contract=off: no fused multiply-add where the target has one, so every build of these
#: sources rounds as the Python twins do
CFLAGS = ("-O2", "-fPIC", "-shared", "-ffp-contract=off")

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


class KernelRef(ctypes.Structure):
    """``sf_kernel_ref`` of advance.c: a compiled kernel and its argument buffers."""

    _fields_ = [("fn", _ptr), ("arg", _ptr), ("res", _ptr), ("iw", _ptr), ("w", _ptr)]


@functools.cache
def source_hash() -> str:
    h = hashlib.sha256()
    for f in (*SOURCES, *HEADERS):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    h.update(" ".join(CFLAGS).encode())
    return h.hexdigest()[:16]


def compile_library(dest: Path, cc: str) -> None:
    """Compile the sources into one library ``dest`` (written under a temporary name, then
    renamed)."""
    dest.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=dest.parent) as tmp:
        out = Path(tmp) / LIBRARY
        notice(f"compiling the runtime library ({', '.join(f.name for f in SOURCES)}) ...")
        proc = subprocess.run(
            [cc, *CFLAGS, "-o", str(out), *map(str, SOURCES), "-lm"], capture_output=True, encoding="utf-8"
        )
        if proc.returncode != 0:
            names = ", ".join(f.name for f in SOURCES)
            raise BuildError(f"Compiling {names} failed:\n{proc.stderr[-2000:]}")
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
    dense = getattr(lib, "softfmu_dense", None)
    if dense is not None:  # ros, dp, settings, lower, method, t_out, n_out, x, x_out, io, stats
        dense.restype = ctypes.c_int
        dense.argtypes = [_ptr, _ptr, _ptr, _ptr, _int, _ptr, _int, _ptr, _ptr, _ptr, _ptr]
    for name, restype, argtypes in _SIGNATURES:
        f = getattr(lib, name, None)
        if f is None:  # an older library without this source: its users run their Python twin
            continue
        f.restype, f.argtypes = restype, argtypes
    return lib


_SIGNATURES: tuple[tuple[str, Any, list[Any]], ...] = (
    ("sf_rng_seed", None, [_ptr, ctypes.c_uint64]),
    ("sf_rng_next", ctypes.c_uint64, [_ptr]),
    ("sf_rng_normal", ctypes.c_double, [_ptr]),
    ("sf_rng_normals", None, [_ptr, _ptr, _int]),
    ("sf_actuation_work", _int, [_int]),
    # n, A, v, eps, mu_max, tau, work
    ("sf_actuation_solve", ctypes.c_int, [_int, _ptr, _ptr, ctypes.c_double, ctypes.c_double, _ptr, _ptr]),
    ("sf_dlqr_work", _int, [_int, _int]),
    # nx, nu, F, G, h, Q, R, K, work
    ("sf_dlqr_gain", ctypes.c_int, [_int, _int, _ptr, _ptr, ctypes.c_double, _ptr, _ptr, _ptr, _ptr]),
)


def cached_library() -> Path | None:
    """The library in the kernel cache, compiled there on first use; None without a compiler."""
    so = cache_root() / f"driver-{source_hash()}" / LIBRARY
    if not so.exists():
        cc = compiler()
        if cc is None:
            return None
        with locked(so.parent):
            if not so.exists():
                compile_library(so, cc)
    return so


@functools.cache
def shared() -> ctypes.CDLL | None:
    """The runtime library for noise, actuation and LQR, once per process, or None (then they
    run their Python twins): ``SOFTFMU_BACKEND=casadi`` (no compiled code) gives None; a library
    bundled next to this module (inside an FMU, which has no C sources) is used as it is;
    otherwise the cached build of the sources.  A library that cannot be loaded gives None."""
    if os.environ.get("SOFTFMU_BACKEND") == "casadi":
        return None
    bundled = _HERE / LIBRARY
    if bundled.exists() or not all(f.exists() for f in SOURCES):
        return load(bundled) if bundled.exists() else None
    try:
        path = cached_library()
    except BuildError:
        return None
    return None if path is None else load(path)
