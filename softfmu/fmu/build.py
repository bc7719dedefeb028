"""Building the FMUs with pythonfmu from their specifications (:mod:`.spec`).

For each :class:`~.spec.FmuSpec`: stage a private copy of the runtime parts of softfmu under
the package name ``softfmu_<identifier>_<hash>`` (hash of everything bundled, so two FMUs — or
two builds of one FMU — never share a module name in a host process), with ``fmu.json`` and the
compiled kernels (from the kernel cache, compiled there first if needed), plus a slave module
``fmu_<identifier>_<hash>.py`` that only subclasses the slave; build with pythonfmu; then
rewrite modelDescription.xml (units, exact start values, ``<InitialUnknowns>``) and compress
the archive.  ``fmus/README.md`` comes from the same specifications.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import sys
import tempfile
import zipfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
from lxml import etree

from .. import tempdirs
from ..errors import BuildError
from ..models.base import Model
from ..runtime import driver
from ..runtime.bundle import write_bundle
from ..runtime.cache import KernelSet
from .spec import FmuSpec, default_specs, readme

_PKG = Path(__file__).resolve().parent.parent

#: the parts of softfmu an FMU runs (no symbolic maths, no casadi, no python-control)
RUNTIME_FILES = (
    "__init__.py",
    "dopri5.py",
    "errors.py",
    "fileio.py",
    "lazy.py",
    "params.py",
    "models/__init__.py",
    "models/base.py",
    "models/robot3d.py",
    "models/planar.py",
    "models/pendulum.py",
    "runtime/__init__.py",
    "runtime/kernel.py",
    "runtime/cache.py",
    "runtime/cachedir.py",
    "runtime/integrator.py",
    "runtime/dense.py",
    "runtime/driver.py",
    "runtime/noise.py",
    "runtime/bundle.py",
    "sim/__init__.py",
    "sim/plant.py",
    "control/__init__.py",
    "control/actuation.py",
    "control/baselines.py",
    "control/reference.py",
    "control/slotine_li.py",
    "fmu/__init__.py",
    "fmu/controllers.py",
    "fmu/slave.py",
)
_SLAVE_CLASS = {"plant": "PlantSlave", "controller": "ControllerSlave", "reference": "ReferenceSlave"}
#: host requirements stated in fmus/README.md and checked by the tests
HOST_PACKAGES = ("numpy", "scipy")


class SpecDefaults:
    """The spec's default parameter values (what the slave reads from its variables)."""

    def __init__(self, spec: FmuSpec) -> None:
        self._g = {g.name: g for g in spec.groups}

    def vec(self, name: str) -> np.ndarray:
        return np.array(self._g[name].start, dtype=float)

    def scalar(self, name: str) -> float:
        return float(self._g[name].start[0])

    def integer(self, name: str) -> int:
        return int(self._g[name].start[0])


def needed_kernels(spec: FmuSpec) -> list[str]:
    """The model functions the FMU runs: its library objects are made as the slave makes them
    (default parameters) and stepped once, on a kernel set that records what is loaded (and
    compiles it into the cache if needed)."""
    from ..models import MODELS
    from .slave import make_controller, make_plant

    if spec.role == "reference":
        return []
    sets: list[KernelSet] = []

    def factory(kind: str, n: int, params: Any) -> Model:
        model = MODELS[kind](params)
        model.kernels = KernelSet(kind, n, "c")
        sets.append(model.kernels)
        return model

    sp, get = spec.to_json(), SpecDefaults(spec)
    if spec.role == "plant":
        make_plant(sp, get, 0.0, factory).step(1e-3)
    else:
        c = make_controller(sp, get, factory)
        z = np.zeros(c.nq)
        c.step(z, z, z, z, z, 1e-3)
    return sorted({key for ks in sets for key in ks._loaded})


def _stage_package(spec: FmuSpec, root: Path) -> Path:
    pkg = root / "pkg"
    for rel in RUNTIME_FILES:
        dst = pkg / rel
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(_PKG / rel, dst)
    # the runtime C library (noise, damped inverse, LQR gain) for every FMU, next to driver.py
    lib = driver.cached_library()
    if lib is None:
        raise BuildError("No C compiler found: the runtime library cannot be compiled for the FMU.")
    shutil.copyfile(lib, pkg / "runtime" / driver.LIBRARY)
    kernels = needed_kernels(spec)
    meta = dict(spec.to_json(), kernels=kernels)
    (pkg / "fmu.json").write_text(json.dumps(meta, indent=1, ensure_ascii=False), encoding="utf-8")
    if kernels:
        ks = KernelSet(spec.model, spec.n, "c")
        write_bundle(ks, kernels, pkg / "kernels" / f"{spec.model}-n{spec.n}")
    return pkg


def _tree_hash(root: Path) -> str:
    h = hashlib.sha256()
    for f in sorted(p for p in root.rglob("*") if p.is_file()):
        h.update(str(f.relative_to(root)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:10]


def build_fmu(spec: FmuSpec, out_dir: str | Path) -> Path:
    """Build one FMU into ``out_dir``; returns the path of ``<identifier>.fmu``."""
    from pythonfmu import FmuBuilder

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f"build-{spec.identifier}-", dir=tempdirs.process_dir()) as tmp:
        stage = Path(tmp)
        staged = _stage_package(spec, stage)
        tag = f"{spec.identifier}_{_tree_hash(staged)}"
        pkg_name, module = f"softfmu_{tag}", f"fmu_{tag}"
        src = stage / "src"
        src.mkdir()
        pkg = Path(shutil.move(staged, src / pkg_name))
        base = _SLAVE_CLASS[spec.role]
        script = src / f"{module}.py"
        script.write_text(
            f'"""{spec.identifier}: {spec.description}.\n\nGenerated by softfmu.fmu.build; the code it runs '
            f'is the bundled package {pkg_name}."""\n\n'
            f"from {pkg_name}.fmu.slave import {base}, hold\n\n"
            "hold(globals())  # pythonfmu 0.7.0 releases a reference to this dict per instantiation\n\n\n"
            f"class {spec.identifier}({base}):\n    pass\n",
            encoding="utf-8",
        )
        saved_path = list(sys.path)
        try:
            fmu = FmuBuilder.build_FMU(
                script,
                dest=stage / "out",
                project_files=[pkg],
                canGetAndSetFMUstate=True,
                canSerializeFMUstate=True,
            )
        finally:
            sys.path[:] = saved_path
            for name in [m for m in sys.modules if m == module or m.split(".")[0] == pkg_name]:
                del sys.modules[name]
        target = out_dir / f"{spec.identifier}.fmu"
        _finish(Path(fmu), target, spec)
    return target


def build_all(
    out_dir: str | Path = "fmus", specs: Iterable[FmuSpec] | None = None, log: bool = True
) -> list[Path]:
    """Build every FMU (``default_specs()`` unless given) and ``README.md`` into ``out_dir``."""
    specs = list(specs) if specs is not None else default_specs()
    out_dir = Path(out_dir)
    paths = []
    for s in specs:
        paths.append(build_fmu(s, out_dir))
        if log:
            print(f"built {paths[-1]} ({paths[-1].stat().st_size / 1e6:.1f} MB)", flush=True)
    (out_dir / "README.md").write_text(readme(specs), encoding="utf-8")
    return paths


# -- modelDescription.xml ------------------------------------------------------------------
def model_description(xml: bytes, spec: FmuSpec) -> bytes:
    """pythonfmu's modelDescription.xml with units (UnitDefinitions and ``unit``), start
    values at full precision and the ModelStructure of the spec: every output's dependencies
    in ``<Outputs>`` (none: :meth:`FmuSpec.output_dependencies`) and ``<InitialUnknowns>``
    (parameters only: :meth:`FmuSpec.initial_dependencies`)."""
    root = etree.fromstring(xml)
    svs = root.find("ModelVariables").findall("ScalarVariable")
    scalars = [(g, k) for g in spec.groups for k in range(g.size)]
    if len(svs) != len(scalars):
        raise BuildError(f"{spec.identifier}: {len(svs)} variables in the XML, {len(scalars)} in the spec.")
    units: dict[str, None] = {}
    outputs = []
    first: dict[str, int] = {}
    for index, (sv, (g, k)) in enumerate(zip(svs, scalars, strict=True), start=1):
        if sv.get("name") != g.names()[k]:
            raise BuildError(
                f"{spec.identifier}: Variable {index} is {sv.get('name')}, expected {g.names()[k]}."
            )
        first.setdefault(g.name, index)
        typ = sv[0]
        if g.type == "Real":
            if g.unit[k]:
                typ.set("unit", g.unit[k])
                units[g.unit[k]] = None
            if "start" in typ.attrib:
                typ.set("start", repr(float(g.start[k])))
        if g.causality == "output":
            outputs.append((index, g.name))
    if units:
        ud = etree.Element("UnitDefinitions")
        for u in units:
            etree.SubElement(ud, "Unit", name=u)
        cs = root.find("CoSimulation")
        cs.addnext(ud)
    sizes = {g.name: g.size for g in spec.groups}

    def indices(groups: tuple[str, ...]) -> str:
        return " ".join(str(first[n] + k) for n in groups for k in range(sizes[n]))

    ms = root.find("ModelStructure")
    for child in list(ms):
        ms.remove(child)
    if outputs:
        out_deps, init_deps = spec.output_dependencies(), spec.initial_dependencies()
        ou = etree.SubElement(ms, "Outputs")
        for i, name in outputs:
            etree.SubElement(ou, "Unknown", index=str(i), dependencies=indices(out_deps[name]))
        iu = etree.SubElement(ms, "InitialUnknowns")
        for i, name in outputs:
            etree.SubElement(iu, "Unknown", index=str(i), dependencies=indices(init_deps[name]))
    etree.indent(root, space="  ")
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8")


def _finish(src: Path, target: Path, spec: FmuSpec) -> None:
    """Copy the FMU deflated, with the rewritten model description, to ``target`` (atomically)."""
    fd, tmp = tempfile.mkstemp(suffix=".fmu", dir=target.parent)
    os.close(fd)
    try:
        with zipfile.ZipFile(src) as zin, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zout:
            for info in zin.infolist():
                name = info.filename
                if name.startswith("binaries/") and not name.startswith("binaries/linux64/"):
                    continue  # the bundled runtime and kernels are for linux64 only
                data = zin.read(info)
                if info.filename == "modelDescription.xml":
                    data = model_description(data, spec)
                info.compress_type = zipfile.ZIP_DEFLATED
                zout.writestr(info, data)
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
