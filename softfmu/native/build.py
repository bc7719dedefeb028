"""Building the native FMUs: every softfmu FMU as FMI 2.0 co-simulation in C, no Python.

A native FMU is the twin of a pythonfmu FMU (:mod:`softfmu.fmu.build`), made from the same
:class:`~softfmu.fmu.spec.FmuSpec`:

* ``modelDescription.xml`` is the twin's, with only the GUID, the model identifier
  (``<identifier>``, the same as the twin's: the two kinds live in different folders), the
  generation tool, ``needsExecutionTool="false"`` and ``<SourceFiles>`` changed or added, so
  every fix of the twin's variables carries over;
* ``sources/``: the hand-written C of this package (``c/``: the FMI layer and the role), the
  generated variable table and constants (``sf_model.h``, ``sf_model.c``, from the twin's
  modelDescription and the spec), the CasADi-generated kernels the role calls (from the
  kernel cache), the library's substep loop ``softfmu/runtime/advance.c`` (plants) and the
  shared numerics sources it needs, and the FMI 2.0 headers (from fmpy);
* ``binaries/linux64/<identifier>.so`` compiled here from exactly those sources.

The kernels are compiled once into object files kept in the kernel cache (they are large;
the hand-written C is compiled per build).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import tempfile
import threading
import uuid
import zipfile
from collections.abc import Iterable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from lxml import etree

from ..errors import BuildError
from ..fmu.spec import FmuSpec
from ..models import MODELS
from ..runtime import cache as kcache
from ..runtime.cache import KernelSet
from ..runtime.cachedir import notice

HERE = Path(__file__).resolve().parent
C_DIR = HERE / "c"
RUNTIME = HERE.parent / "runtime"
#: the hand-written sources of each role (beside fmi2_cs.c and sf_fmu.h)
ROLE_SOURCES = {"plant": ("plant.c",), "controller": ("controller.c",), "reference": ("reference.c",)}
#: flags of the hand-written C (-ffp-contract=off: no fused multiply-add, rounding as the library)
CFLAGS = ("-O2", "-fPIC", "-std=gnu11", "-ffp-contract=off", "-fvisibility=hidden", "-Wall", "-Wextra")
#: one FMU's sources staged at a time: staging may generate and compile kernels into the cache
_STAGING = threading.Lock()
#: the kernels: the cache's optimization level, symbols hidden
KERNEL_CFLAGS = (*[f for f in kcache.CFLAGS if f != "-shared"], "-ffp-contract=off", "-fvisibility=hidden")
GENERATION_TOOL = "softfmu native (hand-written FMI 2.0 C layer, CasADi-generated kernels)"


def fmi_headers() -> Path:
    """The FMI 2.0 headers shipped with fmpy."""
    import fmpy

    path = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (path / "fmi2Functions.h").exists():
        raise BuildError(f"The FMI 2.0 headers are not in {path} (fmpy installation).")
    return path


def _shared(name: str) -> Path | None:
    """A shared numerics source of softfmu/runtime (noise.c, actuation.c, lqr.c) if present."""
    p = RUNTIME / name
    return p if p.exists() else None


def _needed_shared(spec: FmuSpec) -> list[str]:
    if spec.role == "plant":
        return ["noise"] if _shared("noise.c") else []
    if spec.role == "controller":
        out = ["actuation"] if spec.controller != "lqr" else ["actuation", "lqr"]
        missing = [n for n in out if _shared(f"{n}.c") is None]
        if missing:
            raise BuildError(f"{spec.identifier}: Softfmu/runtime/{missing[0]}.c is missing.")
        return out
    return []


def supported(spec: FmuSpec) -> bool:
    """Whether this checkout can build the native twin of ``spec`` (controllers need the
    shared numerics sources of softfmu/runtime)."""
    try:
        _needed_shared(spec)
    except BuildError:
        return False
    return spec.role != "controller" or (C_DIR / "controller.c").exists()


def _c_string(s: str) -> str:
    out = []
    for b in s.encode():
        c = chr(b)
        if c in '"\\':
            out.append("\\" + c)
        elif 32 <= b < 127:
            out.append(c)
        else:
            out.append(f"\\{b:03o}")
    return '"' + "".join(out) + '"'


def _c_double(v: float) -> str:
    if v != v:
        return "NAN"
    if v in (float("inf"), float("-inf")):
        return "INFINITY" if v > 0 else "(-INFINITY)"
    return repr(float(v))


# -- the generated table and constants ------------------------------------------------------
def _variables(xml: bytes) -> list[dict[str, Any]]:
    root = etree.fromstring(xml)
    out = []
    for sv in root.find("ModelVariables").findall("ScalarVariable"):
        typ = sv[0]
        out.append(
            {
                "name": sv.get("name"),
                "vr": int(sv.get("valueReference")),
                "type": typ.tag,
                "causality": sv.get("causality", "local"),
                "start": float(typ.get("start", "0")),
            }
        )
    return out


def _model_info(spec: FmuSpec) -> dict[str, Any]:
    cls = MODELS[spec.model]
    uniform: Any = getattr(cls.Params, "uniform")  # noqa: B009
    params = uniform(spec.n) if spec.model in ("robot3d", "planar") else uniform()
    model = cls(params)
    return {"model": model, "params_cls": cls.Params}


def generate_model(
    spec: FmuSpec, xml: bytes, guid: str, kernels: dict[str, str], shared: list[str]
) -> tuple[str, str]:
    """sf_model.h and sf_model.c of the FMU: constants, value references of each variable
    group, the variable table (from modelDescription.xml), the parameter fields, the kernels."""
    vars_ = _variables(xml)
    if [v["vr"] for v in vars_] != list(range(len(vars_))):
        raise BuildError(f"{spec.identifier}: Value references are not 0..{len(vars_) - 1} in order.")
    by_name = {v["name"]: v for v in vars_}
    spec_names = [nm for g in spec.groups for nm in g.names()]
    if spec_names != [v["name"] for v in vars_]:
        raise BuildError(f"{spec.identifier}: The modelDescription's variables are not the spec's.")
    info = _model_info(spec)
    model, pcls = info["model"], info["params_cls"]
    n = spec.n
    h: list[str] = [
        f"/* {spec.identifier}: generated by softfmu.native.build from its FmuSpec; do not edit. */",
        "#ifndef SF_MODEL_H",
        "#define SF_MODEL_H",
        "#include <math.h>",
        f"#define SF_IDENTIFIER {_c_string(spec.identifier)}",
        f"#define SF_GUID {_c_string(guid)}",
        f"#define SF_NV {len(vars_)}",
        f"#define SF_ROLE_{spec.role.upper()} 1",
        f"#define SF_MODEL_{spec.model.upper()} 1",
        f"#define SF_NQ {model.nq}",
        f"#define SF_NU {model.nu}",
        f"#define SF_NEXT {model.n_ext}",
        f"#define SF_DIM {model.DIM}",
        f"#define SF_N_SEGMENTS {n}",
        f"#define SF_N_AXES {pcls.N_AXES}",
        f"#define SF_DOF_PER_SEGMENT {pcls.DOF_PER_SEGMENT}",
        f"#define SF_NP {pcls.vector_size(n)}",
    ]
    if spec.role == "controller":
        h.append(f"#define SF_CONTROLLER_{spec.controller.upper()} 1")
        npi = spec.group("pi_hat").size if any(g.name == "pi_hat" for g in spec.groups) else 0
        h.append(f"#define SF_NPI {npi}")
    if spec.role != "reference":
        h.append(f"#define SF_N_FIELDS {len(pcls.FIELDS)}")
    else:
        h.append("#define SF_N_FIELDS 0")
    for name in shared:
        h.append(f"#define SF_HAVE_{name.upper()} 1")
    for g in spec.groups:
        h.append(f"#define SF_VR_{g.name} {by_name[g.names()[0]]['vr']}")
    for f, sl in pcls.layout(n):
        h.append(f"#define SF_P_{f.name} {sl.start}")
    proto = "(const double **arg, double **res, long long *iw, double *w, int mem)"
    wproto = "(long long *sz_arg, long long *sz_res, long long *sz_iw, long long *sz_w)"
    for key, fname in kernels.items():
        base = key.split("_")[0]  # law_text: also SF_LAW_* (the role calls its variant's law)
        if base != key:
            h += [f"#define SF_{base.upper()}_{x} SF_{key.upper()}_{x}" for x in ("FN", "WORK", "NAME")]
        h += [
            f"int {fname}{proto};",
            f"int {fname}_work{wproto};",
            f"#define SF_{key.upper()}_FN {fname}",
            f"#define SF_{key.upper()}_WORK {fname}_work",
            f"#define SF_{key.upper()}_NAME {_c_string(fname)}",
        ]
    h.append("#endif")
    c: list[str] = [
        f"/* {spec.identifier}: generated by softfmu.native.build; do not edit. */",
        '#include "sf_fmu.h"',
        "",
        "const sf_var SF_VARS[SF_NV] = {",
    ]
    caus = {"input": "SF_INPUT", "output": "SF_OUTPUT", "parameter": "SF_PARAMETER"}
    for v in vars_:
        if v["causality"] not in caus or v["type"] not in ("Real", "Integer"):
            raise BuildError(
                f"{spec.identifier}: Variable {v['name']} ({v['causality']} {v['type']}) unsupported."
            )
        typ, start = f"SF_{v['type'].upper()}", _c_double(v["start"])
        c.append(f"    {{{_c_string(v['name'])}, {typ}, {caus[v['causality']]}, {start}}},")
    c.append("};")
    if spec.role != "reference":
        rules = {
            "positive": "SF_RULE_POSITIVE",
            "nonnegative": "SF_RULE_NONNEGATIVE",
            "finite": "SF_RULE_FINITE",
        }
        per = {"segment": "SF_PER_SEGMENT", "coordinate": "SF_PER_COORDINATE", "axis": "SF_PER_AXIS"}
        c.append("const sf_field SF_FIELDS[SF_N_FIELDS] = {")
        for f, sl in pcls.layout(n):
            c.append(
                f"    {{{_c_string(f.name)}, SF_VR_{f.name}, {sl.stop - sl.start}, {per[f.per]}, "
                f"{rules[f.rule]}, {_c_string(f.unit)}}},"
            )
        c.append("};")
        names = ", ".join(_c_string(x) for x in pcls.COORDINATE_NAMES)
        c.append(f"const char *const SF_COORDINATE_NAMES[SF_DOF_PER_SEGMENT] = {{{names}}};")
    return "\n".join(h) + "\n", "\n".join(c) + "\n"


# -- compiling ------------------------------------------------------------------------------
def _compiler() -> str:
    cc = kcache.compiler()
    if cc is None:
        raise BuildError("No C compiler found (set CC or install gcc): native FMUs are compiled C.")
    return cc


def _run(cmd: list[str], what: str) -> None:
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise BuildError(f"Compiling {what} failed:\n{proc.stderr[-3000:]}")
    if proc.stderr.strip() and "-Wall" in cmd:
        raise BuildError(f"Compiling {what} gave warnings:\n{proc.stderr[-3000:]}")


def kernel_object(ks: KernelSet, key: str) -> tuple[Path, Path, str]:
    """(generated C, object file, C function name) of kernel ``key``: the C from the kernel
    cache (generated there first if needed), its object compiled once into the cache."""
    ks.library(key)  # generates <key>.c (and the library) if needed
    src = ks.dir / f"{key}.c"
    if not src.exists():
        raise BuildError(f"{ks.kind} n={ks.n}: generated C of {key!r} is not in the kernel cache {ks.dir}.")
    tag = hashlib.sha256(" ".join(KERNEL_CFLAGS).encode()).hexdigest()[:8]
    obj = ks.dir / "native" / f"{key}-{tag}.o"
    if not obj.exists():
        obj.parent.mkdir(parents=True, exist_ok=True)
        with kcache.locked(obj.parent):
            if not obj.exists():
                fd, tmp = tempfile.mkstemp(suffix=".o", dir=obj.parent)
                os.close(fd)
                try:
                    notice(f"compiling {ks.kind} n={ks.n} {key} for the native FMUs ...")
                    _run([_compiler(), *KERNEL_CFLAGS, "-c", "-o", tmp, str(src)], f"kernel {key}")
                    os.replace(tmp, obj)
                finally:
                    Path(tmp).unlink(missing_ok=True)
    return src, obj, ks.signature(key).name


def compile_binary(sources: Path, c_files: list[str], objects: list[Path], out: Path) -> None:
    """Compile the hand-written and generated C of ``sources`` and link with the kernel
    objects into the shared library ``out``."""
    cc = _compiler()
    with tempfile.TemporaryDirectory() as tmp:
        objs = []
        for name in c_files:
            o = Path(tmp) / (name + ".o")
            _run([cc, *CFLAGS, "-I", str(sources), "-c", "-o", str(o), str(sources / name)], name)
            objs.append(str(o))
        _run(
            [cc, "-shared", "-Wl,-Bsymbolic", "-o", str(out), *objs, *map(str, objects), "-lm"],
            f"linking {out.name}",
        )


# -- the FMU --------------------------------------------------------------------------------
def _guid(spec: FmuSpec, digest: str) -> str:
    return str(uuid.uuid5(uuid.NAMESPACE_URL, f"softfmu-native:{spec.identifier}:{digest}"))


def model_description(twin_xml: bytes, spec: FmuSpec, guid: str, source_files: list[str]) -> bytes:
    """The twin's modelDescription.xml with the native FMU's GUID, generation tool and
    ``<SourceFiles>``, and needsExecutionTool false."""
    root = etree.fromstring(twin_xml)
    root.set("guid", guid)
    root.set("generationTool", GENERATION_TOOL)
    cs = root.find("CoSimulation")
    cs.set("modelIdentifier", spec.identifier)
    cs.set("needsExecutionTool", "false")
    cs.set("canNotUseMemoryManagementFunctions", "true")
    for old in cs.findall("SourceFiles"):
        cs.remove(old)
    sf = etree.SubElement(cs, "SourceFiles")
    for name in source_files:
        etree.SubElement(sf, "File", name=name)
    etree.indent(root, space="  ")
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8")


def stage_sources(spec: FmuSpec, twin_xml: bytes, dest: Path) -> tuple[list[str], list[Path], str]:
    """Write the FMU's sources into ``dest``; returns (C files to compile here, kernel
    objects, GUID)."""
    dest.mkdir(parents=True, exist_ok=True)
    shared = _needed_shared(spec)
    files: list[tuple[str, bytes]] = []
    for name in ("sf_fmu.h", "fmi2_cs.c", *ROLE_SOURCES[spec.role]):
        files.append((name, (C_DIR / name).read_bytes()))
    if spec.role == "plant":
        files.append(("advance.c", (RUNTIME / "advance.c").read_bytes()))
        files.append(("advance.h", (RUNTIME / "advance.h").read_bytes()))
    for name in shared:
        files.append((f"{name}.c", (RUNTIME / f"{name}.c").read_bytes()))
        files.append((f"{name}.h", (RUNTIME / f"{name}.h").read_bytes()))
    from ..fmu.build import needed_kernels

    kernels: dict[str, str] = {}
    objects: list[Path] = []
    kernel_files: list[tuple[str, bytes]] = []
    if spec.role != "reference":
        ks = KernelSet(spec.model, spec.n, "c")
        for key in needed_kernels(spec):
            src, obj, fname = kernel_object(ks, key)
            kernels[key] = fname
            objects.append(obj)
            kernel_files.append((f"kernel_{key}.c", src.read_bytes()))
    digest = hashlib.sha256(twin_xml)
    for name, data in files + kernel_files:
        digest.update(name.encode())
        digest.update(data)
    guid = _guid(spec, digest.hexdigest())
    header, table = generate_model(spec, twin_xml, guid, kernels, shared)
    files += [("sf_model.h", header.encode()), ("sf_model.c", table.encode())]
    for name, data in files + kernel_files:
        (dest / name).write_bytes(data)
    for h in ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"):
        shutil.copyfile(fmi_headers() / h, dest / h)
    c_files = [name for name, _ in files if name.endswith(".c")]
    return c_files, objects, guid


def source_files(sources: Path) -> list[str]:
    """Every C file of ``sources`` in the order listed in the modelDescription."""
    names = sorted(p.name for p in sources.glob("*.c"))
    return [n for n in names if not n.startswith("kernel_")] + [n for n in names if n.startswith("kernel_")]


def build_native(spec: FmuSpec, twin: str | Path, out_dir: str | Path) -> Path:
    """Build the native twin of the pythonfmu FMU ``twin`` into ``out_dir``/<identifier>.fmu."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(twin) as z:
        twin_xml = z.read("modelDescription.xml")
    with tempfile.TemporaryDirectory(prefix=f"softfmu_native_{spec.identifier}_") as tmp:
        root = Path(tmp)
        sources = root / "sources"
        with _STAGING:  # the kernel cache is locked between processes, not between threads
            c_files, objects, guid = stage_sources(spec, twin_xml, sources)
        binary = root / "binaries" / "linux64" / f"{spec.identifier}.so"
        binary.parent.mkdir(parents=True)
        compile_binary(sources, c_files, objects, binary)
        md = model_description(twin_xml, spec, guid, source_files(sources))
        (root / "modelDescription.xml").write_bytes(md)
        target = out_dir / f"{spec.identifier}.fmu"
        fd, tmp_fmu = tempfile.mkstemp(suffix=".fmu", dir=out_dir)
        os.close(fd)
        try:
            with zipfile.ZipFile(tmp_fmu, "w", zipfile.ZIP_DEFLATED) as z:
                z.write(root / "modelDescription.xml", "modelDescription.xml")
                z.write(binary, f"binaries/linux64/{binary.name}")
                for f in sorted(sources.iterdir()):
                    z.write(f, f"sources/{f.name}")
                # the spec as data (softfmu's tools read it, e.g. for the shape figures)
                z.writestr("resources/softfmu_native/fmu.json", json.dumps(spec.to_json(), indent=1))
            os.replace(tmp_fmu, target)
        except BaseException:
            Path(tmp_fmu).unlink(missing_ok=True)
            raise
    return target


def build_all_native(
    twins: dict[str, Path], out_dir: str | Path, specs: Iterable[FmuSpec], log: bool = True
) -> list[Path]:
    """The native twin of each spec's pythonfmu FMU (``twins``: identifier -> path), compiled
    side by side on every core (gcc runs outside the GIL); listed in the order of ``specs``."""
    specs = list(specs)
    with ThreadPoolExecutor(max_workers=max(1, min(len(specs), os.cpu_count() or 1))) as pool:
        futures = [pool.submit(build_native, s, twins[s.identifier], out_dir) for s in specs]
        paths = []
        for f in futures:
            paths.append(f.result())
            if log:
                print(f"built {paths[-1]} ({paths[-1].stat().st_size / 1e6:.1f} MB, native)", flush=True)
    return paths
