"""A model's kernels loaded from a bundled directory (inside an FMU): no CasADi, no compiler,
no cache.

A bundle directory holds the kernel set's ``meta.json`` and, for each function it ships,
``<key>.so`` (the generated C, compiled for linux64 at build time) and ``<key>.casadi`` (the
serialised expression graph).  :func:`write_bundle` makes one from the kernel cache;
:class:`BundledKernelSet` loads it.  Loading function ``key``, in this order:

1. ``<key>.so`` through ctypes (back-ends ``"auto"`` and ``"c"``): the fast path.
2. Only when that library cannot be loaded (not bundled, or the dynamic loader rejects it: other
   platform or architecture, missing system libraries) and the back-end is ``"auto"`` (or
   ``"casadi"``): CasADi's VM on ``<key>.casadi``, **if casadi is importable** in the host
   process.  Same numbers, several times slower.
3. Otherwise :class:`~softfmu.errors.BuildError` with what failed and what would fix it — no
   silent degradation, nothing is compiled at run time.

``SOFTFMU_BACKEND`` (``auto``, ``c``, ``casadi``) overrides the back-end of every bundle, e.g.
to run the fallback on purpose.
"""

from __future__ import annotations

import ctypes
import json
import os
import shutil
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from ..errors import BuildError, NotFoundError
from . import driver
from .cache import Backend, KernelSet, check_backend
from .kernel import CasadiFunction, CFunction, Function

META = "meta.json"


def write_bundle(ks: KernelSet, keys: Iterable[str], dest: Path, casadi: bool = True) -> list[Path]:
    """Copy the compiled functions ``keys`` of ``ks`` (compiling them into the cache first if
    needed) and its metadata to ``dest``; with ``casadi``, also the serialised graphs for the
    VM fallback.  Returns the files written."""
    dest.mkdir(parents=True, exist_ok=True)
    meta = ks.meta
    shipped = []
    for key in keys:
        if key not in meta["functions"]:
            raise NotFoundError(
                f"{ks.kind} n={ks.n} has no function {key!r}; it has {sorted(meta['functions'])}."
            )
        shipped.append(key)
    out = []
    for key in shipped:
        src = ks.library(key)
        out.append(Path(shutil.copyfile(src, dest / f"{key}.so")))
        if casadi:
            out.append(Path(shutil.copyfile(ks.dir / f"{key}.casadi", dest / f"{key}.casadi")))
    if "step" in shipped:  # the integrator's compiled substep loop goes with its kernel
        loop = ks.driver_library()
        if loop is None:
            raise BuildError("No C compiler found: the substep loop cannot be compiled for the bundle.")
        out.append(Path(shutil.copyfile(loop, dest / driver.LIBRARY)))
    bundled = dict(meta, bundled=shipped)
    (dest / META).write_text(json.dumps(bundled, indent=1), encoding="utf-8")
    out.append(dest / META)
    return out


class BundledKernelSet(KernelSet):
    """The functions of one model from a bundle directory (see the module docstring).

    ``backends`` records, per loaded function, the back-end it runs on (``"c"`` or
    ``"casadi"``)."""

    def __init__(self, directory: str | Path, backend: Backend = "auto") -> None:
        # KernelSet.__init__ would locate the cache by the sources' hash: not wanted here
        backend = os.environ.get("SOFTFMU_BACKEND", backend)  # type: ignore[assignment]
        check_backend(backend)
        self.dir = Path(directory)
        meta_path = self.dir / META
        if not meta_path.exists():
            raise BuildError(f"Kernel bundle {self.dir} has no {META}.")
        self._meta = json.loads(meta_path.read_text(encoding="utf-8"))
        self.kind, self.n = str(self._meta["kind"]), int(self._meta["n"])
        self.requested = backend
        self._loaded: dict[str, Function] = {}
        self._casadi: dict[str, Any] = {}
        self.backends: dict[str, str] = {}

    @property
    def meta(self) -> dict[str, Any]:
        assert self._meta is not None
        return self._meta

    @property
    def bundled(self) -> list[str]:
        return list(self.meta.get("bundled", []))

    def backend_for(self, key: str) -> str:
        return self.function(key).backend

    def library(self, key: str) -> Path:
        so = self.dir / f"{key}.so"
        if not so.exists():
            raise BuildError(f"{self.kind} n={self.n}: function {key!r} is not in the bundle {self.dir}.")
        return so

    def driver_library(self) -> Path | None:
        so = self.dir / driver.LIBRARY
        return so if so.exists() else None

    def build_all(self) -> None:
        """Load every bundled function now (nothing is ever compiled from a bundle)."""
        for key in self.bundled:
            self.function(key)

    def casadi_function(self, key: str) -> Any:
        if key not in self._casadi:
            path = self.dir / f"{key}.casadi"
            if not path.exists():
                raise BuildError(f"{self.kind} n={self.n}: {path.name} is not in the bundle {self.dir}.")
            try:
                import casadi as ca
            except ImportError as exc:
                raise BuildError(
                    "The CasADi fallback needs the casadi package in the host's Python, "
                    f"which cannot be imported ({exc})."
                ) from exc
            self._casadi[key] = ca.Function.load(str(path))
        return self._casadi[key]

    def function(self, key: str) -> Function:
        if key not in self._loaded:
            if key not in self.names:
                raise NotFoundError(f"{self.kind} has no function {key!r}; it has {self.names}.")
            self._loaded[key] = self._load(key)
            self.backends[key] = self._loaded[key].backend
        return self._loaded[key]

    def _load(self, key: str) -> Function:
        sig = self.signature(key)
        problems = []
        if self.requested in ("auto", "c"):
            so = self.dir / f"{key}.so"
            if so.exists():
                try:
                    return CFunction(ctypes.CDLL(str(so)), sig)
                except OSError as exc:
                    problems.append(f"{so.name} cannot be loaded ({exc})")
            else:
                problems.append(f"{so.name} is not in the bundle")
            if self.requested == "c":
                raise BuildError(f"{self.kind} n={self.n}: {'; '.join(problems)} (back-end 'c' requested).")
        try:
            return CasadiFunction(self.casadi_function(key), sig)
        except BuildError as exc:
            problems.append(str(exc))
            raise BuildError(
                f"{self.kind} n={self.n}: kernel {key!r} unavailable: {'; '.join(problems)}. "
                "Run on linux64 (the bundled libraries' platform) or install casadi for the VM fallback."
            ) from None
