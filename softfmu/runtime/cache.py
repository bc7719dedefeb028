"""Building, caching and loading the kernels of a model.

A model's functions are built once from the symbolic definitions (CasADi), serialised, and
compiled to shared libraries on first use, one per function, in a cache folder keyed by a hash
of every source file that defines them.  Nothing built is ever committed: the cache lives in
``$SOFTFMU_CACHE`` (default ``~/.cache/softfmu``).  Concurrent processes are serialised by a
file lock, and every file is written to a temporary name and renamed into place.

Back-ends: ``"c"`` (generated C, needs gcc the first time), ``"casadi"`` (CasADi's VM, the
no-compiler fallback, same numbers), ``"auto"`` (C when a compiler or a built library is
there, else the VM).
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import json
import os
import subprocess
import tempfile
from pathlib import Path
from typing import Any, Literal

from ..errors import BuildError, NotFoundError, ParameterError
from ..fileio import atomic_path, write_atomic
from . import driver
from .cachedir import cache_root, compiler, locked, notice
from .kernel import CasadiFunction, CFunction, Function, Signature

Backend = Literal["auto", "c", "casadi"]
BACKENDS: tuple[str, ...] = ("auto", "c", "casadi")

#: gcc flags; -O1 compiles these large straight-line functions ~2x faster than -O2 at equal speed
CFLAGS = ("-O1", "-fPIC", "-shared")
_PKG = Path(__file__).resolve().parent.parent
_SOURCES = ("symbolic", "params.py", "ros34pw2.py", "dopri5.py")


@functools.cache
def source_hash() -> str:
    """Hash of everything that defines the kernels: sources, CasADi version, flags.

    Computed once per process, so a process always files its kernels under the hash of the
    sources it loaded, even if they are edited while it runs."""
    h = hashlib.sha256()
    for rel in _SOURCES:
        path = _PKG / rel
        files = sorted(path.rglob("*.py")) if path.is_dir() else [path]
        for f in files:
            h.update(str(f.relative_to(_PKG)).encode())
            h.update(f.read_bytes())
    try:
        from importlib.metadata import version

        h.update(version("casadi").encode())
    except Exception:  # pragma: no cover - casadi absent: prebuilt kernels only
        h.update(b"no-casadi")
    h.update(" ".join(CFLAGS).encode())
    return h.hexdigest()[:16]


def _signature(f: Any) -> Signature:
    return Signature(
        f.name(),
        tuple(f.name_in()),
        tuple(tuple(f.size_in(i)) for i in range(f.n_in())),
        tuple(f.name_out()),
        tuple(tuple(f.size_out(i)) for i in range(f.n_out())),
    )


def check_backend(backend: str) -> None:
    """The one rule for a requested back-end (kernel sets of the cache and of a bundle)."""
    if backend not in BACKENDS:
        raise ParameterError(f"Backend must be one of {BACKENDS}, got {backend!r}.")


class KernelSet:
    """The functions of one model (kind, n), loaded lazily from the cache."""

    def __init__(self, kind: str, n: int, backend: Backend = "auto", root: Path | None = None):
        check_backend(backend)
        self.kind, self.n = kind, n
        self.dir = (root or cache_root()) / f"{kind}-n{n}-{source_hash()}"
        self.requested = backend
        self._meta: dict[str, Any] | None = None
        self._loaded: dict[str, Function] = {}
        self._casadi: dict[str, Any] = {}

    # -- metadata and the symbolic build ------------------------------------------------
    @property
    def meta(self) -> dict[str, Any]:
        if self._meta is None:
            meta_path = self.dir / "meta.json"
            if not meta_path.exists():
                with locked(self.dir):
                    if not meta_path.exists():
                        self._build_symbolic()
            self._meta = json.loads(meta_path.read_text(encoding="utf-8"))
        return self._meta

    def _build_symbolic(self) -> None:
        from ..symbolic import registry

        self.dir.mkdir(parents=True, exist_ok=True)
        notice(f"building the {self.kind} n={self.n} functions symbolically (once, into {self.dir}) ...")
        fns, info = registry.build(self.kind, self.n)
        meta: dict[str, Any] = {"kind": self.kind, "n": self.n, "functions": {}, "info": info}
        for key, f in fns.items():
            with atomic_path(self.dir / f"{key}.casadi") as tmp:
                f.save(str(tmp))
            meta["functions"][key] = _signature(f).to_meta()
        write_atomic(self.dir / "meta.json", json.dumps(meta, indent=1))

    @property
    def info(self) -> dict[str, Any]:
        """Model information recorded at build time (e.g. regressor column names)."""
        return dict(self.meta.get("info", {}))

    @property
    def names(self) -> list[str]:
        return list(self.meta["functions"])

    def signature(self, key: str) -> Signature:
        return Signature.from_meta(self.meta["functions"][key])

    # -- back-ends ---------------------------------------------------------------------
    def backend_for(self, key: str) -> str:
        if self.requested != "auto":
            return self.requested
        return "c" if (self.dir / f"{key}.so").exists() or compiler() else "casadi"

    def casadi_function(self, key: str) -> Any:
        if key not in self._casadi:
            import casadi as ca

            self.meta  # noqa: B018 - ensures the serialised functions exist
            self._casadi[key] = ca.Function.load(str(self.dir / f"{key}.casadi"))
        return self._casadi[key]

    def library(self, key: str) -> Path:
        """Path of the compiled function, building it if needed."""
        so = self.dir / f"{key}.so"
        if not so.exists():
            self.meta  # noqa: B018 - load (or build) first: building takes the same lock
            with locked(self.dir):
                if not so.exists():
                    self._compile(key, so)
        return so

    def _compile(self, key: str, so: Path) -> None:
        import casadi as ca

        cc = compiler()
        if cc is None:
            raise BuildError("No C compiler found (set CC or install gcc); use backend='casadi' instead.")
        f = self.casadi_function(key)
        c_file = self.dir / f"{key}.c"
        with tempfile.TemporaryDirectory(dir=self.dir) as tmp:
            cg = ca.CodeGenerator(f"{key}.c", {"with_header": False})
            cg.add(f)
            cwd = os.getcwd()
            os.chdir(tmp)
            try:
                cg.generate()
            finally:
                os.chdir(cwd)
            tmp_so = Path(tmp) / f"{key}.so"
            cmd = [cc, *CFLAGS, "-o", str(tmp_so), str(Path(tmp) / f"{key}.c")]
            notice(f"compiling {self.kind} n={self.n} {key} ...")
            proc = subprocess.run(cmd, capture_output=True, encoding="utf-8")
            if proc.returncode != 0:
                raise BuildError(f"Compiling {key} failed:\n{proc.stderr[-2000:]}")
            os.replace(Path(tmp) / f"{key}.c", c_file)
            os.replace(tmp_so, so)

    def driver(self) -> ctypes.CDLL | None:
        """The compiled substep loop (:mod:`.driver`), compiled into the cache on first use;
        None on the VM back-end or without a compiler (the integrator then loops in Python)."""
        if self.backend_for("step") != "c":
            return None
        path = self.driver_library()
        return None if path is None else driver.load(path)

    def driver_library(self) -> Path | None:
        return driver.cached_library()

    def function(self, key: str) -> Function:
        """The loaded function ``key`` on this set's back-end (a fresh buffer set each call
        is not made: one instance per key and KernelSet)."""
        if key not in self._loaded:
            if key not in self.names:
                raise NotFoundError(f"{self.kind} has no function {key!r}; it has {self.names}.")
            sig = self.signature(key)
            if self.backend_for(key) == "c":
                lib = ctypes.CDLL(str(self.library(key)))
                self._loaded[key] = CFunction(lib, sig)
            else:
                self._loaded[key] = CasadiFunction(self.casadi_function(key), sig)
        return self._loaded[key]

    def __getitem__(self, key: str) -> Function:
        return self.function(key)

    def build_all(self) -> None:
        """Compile every function now (used by the benchmark and the FMU build)."""
        for key in self.names:
            self.library(key)
