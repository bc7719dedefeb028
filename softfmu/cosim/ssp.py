"""SSP 1.0 system structures: reading them (``.ssp`` archive, folder or ``.ssd`` file) and
checking them against their FMUs.

What is read: one ``ssd:System`` of ``ssd:Component`` elements (FMUs), their connectors,
component- and system-level ``ssd:ParameterBindings`` (``.ssv`` files or inline
``ssd:ParameterValues``), ``ssd:Connections`` with an optional ``ssc:LinearTransformation``,
``ssd:DefaultExperiment`` (start, stop; the step size from the Open Simulation Platform
annotation ``osp:FixedStepAlgorithm baseStepSize``, which libcosim reads too) and the
``org.softfmu`` annotation (the scenario and per-set experiment of the generated systems).

Every problem is an :class:`SSPError` with a message naming the file, line and item; a
malformed input never surfaces as a traceback.  :func:`check` compares the structure with
the FMUs' model descriptions: connectors that are not variables, type or causality
mismatches, unconnected or doubly connected inputs, parameters that do not exist.
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import zipfile
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lxml import etree

from .. import tempdirs
from ..errors import SSPError, unknown_name
from ..variables import convert, split_index

SSD_NS = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC_NS = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV_NS = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
SSM_NS = "http://ssp-standard.org/SSP1/SystemStructureParameterMapping"
OSP_NS = "http://opensimulationplatform.com/SSP/OSPAnnotations"
#: namespace of the softfmu annotation (``ssc:Annotation type="org.softfmu"``)
SOFTFMU_NS = "urn:softfmu:ssp:1"
SOFTFMU_ANNOTATION = "org.softfmu"
#: OMSimulator's annotation (``ssc:Annotation type="org.openmodelica"``, prefix ``oms`` matched literally)
OMS_NS = "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"
OMS_ANNOTATION = "org.openmodelica"
#: the literal prefixes libcosim and ECOS require (they match prefixes, not namespaces)
PREFIXES = {"ssd": SSD_NS, "ssc": SSC_NS, "ssv": SSV_NS}
NS = {**PREFIXES, "ssm": SSM_NS, "osp": OSP_NS, "oms": OMS_NS, "sf": SOFTFMU_NS}
TYPES = ("Real", "Integer", "Boolean", "String")
SSD_NAME = "SystemStructure.ssd"
FMU_MIME = "application/x-fmu-sharedlibrary"
SSV_MIME = "application/x-ssp-parameter-set"


def schema_dir() -> Path:
    """fmpy's bundled SSP 1.0 schemas."""
    import fmpy

    return Path(fmpy.__file__).parent / "ssp" / "schema"


_SCHEMAS: dict[str, etree.XMLSchema] = {}


def schema(kind: str) -> etree.XMLSchema:
    """The XSD 1.0 schema of ``kind``: "ssd" or "ssv"."""
    if kind not in _SCHEMAS:
        name = {"ssd": "SystemStructureDescription.xsd", "ssv": "SystemStructureParameterValues.xsd"}[kind]
        _SCHEMAS[kind] = etree.XMLSchema(etree.parse(str(schema_dir() / name)))
    return _SCHEMAS[kind]


def _short(text: str) -> str:
    """Schema messages with ``{namespace}`` replaced by the usual prefix."""
    for prefix, uri in NS.items():
        text = text.replace("{" + uri + "}", prefix + ":")
    return text


def parse_xml(path: Path, kind: str, shown: str | None = None) -> etree._ElementTree:
    """Parse and schema-validate an .ssd or .ssv file; SSPError with file:line otherwise."""
    shown = shown or str(path)
    if not path.is_file():
        raise SSPError(f"{shown}: No such file.")
    try:
        tree = etree.parse(str(path), etree.XMLParser(remove_blank_text=False, resolve_entities=False))
    except etree.XMLSyntaxError as exc:
        line = exc.lineno if exc.lineno else "?"
        raise SSPError(f"{shown}:{line}: Invalid XML: {exc.msg}.") from None
    sch = schema(kind)
    try:
        valid = sch.validate(tree)
    except etree.XMLSchemaValidateError as exc:  # e.g. an unresolved entity reference in the tree
        raise SSPError(f"{shown}: Cannot be checked against the SSP 1.0 schema ({exc}).") from None
    if not valid:
        errs = [f"{shown}:{e.line}: {_short(e.message)}" for e in sch.error_log][:8]
        what = "SSP 1.0 system structure description" if kind == "ssd" else "SSP 1.0 parameter set"
        raise SSPError(f"{shown}: Not a valid {what} (schema {sch_name(kind)}):\n  " + "\n  ".join(errs))
    return tree


def sch_name(kind: str) -> str:
    return "SystemStructureDescription.xsd" if kind == "ssd" else "SystemStructureParameterValues.xsd"


# -- the structure --------------------------------------------------------------------------
@dataclass(frozen=True)
class Connector:
    """kind: input, output, parameter, calculatedParameter, inout, unspecified; type: Real, …"""

    name: str
    kind: str
    type: str
    unit: str = ""


@dataclass(frozen=True)
class ParameterValue:
    name: str
    type: str
    value: Any
    unit: str = ""


@dataclass
class Binding:
    """One ParameterBinding: the values of one named ParameterSet; ``where`` names its file."""

    set_name: str
    values: list[ParameterValue]
    where: str
    prefix: str = ""


@dataclass
class Component:
    name: str
    source: str
    path: Path
    connectors: dict[str, Connector]
    bindings: list[Binding]
    description: str = ""
    line: int = 0


@dataclass(frozen=True)
class Connection:
    """start → end; the value the end receives is factor · start + offset."""

    start_element: str
    start_connector: str
    end_element: str
    end_connector: str
    factor: float = 1.0
    offset: float = 0.0
    line: int = 0

    @property
    def start(self) -> str:
        return f"{self.start_element}.{self.start_connector}"

    @property
    def end(self) -> str:
        return f"{self.end_element}.{self.end_connector}"


@dataclass
class SetExperiment:
    """The softfmu annotation's entry for one parameter set: the scenario variants it is and
    the experiment it needs (step/stop given only where the variant changes them)."""

    name: str
    variants: tuple[str, ...] = ()
    step_size: float | None = None
    stop_time: float | None = None
    algorithm: str | None = None


@dataclass
class SystemStructure:
    name: str
    ssd: Path
    system_name: str
    components: dict[str, Component]
    connections: list[Connection]
    bindings: list[Binding]
    start_time: float = 0.0
    stop_time: float | None = None
    step_size: float | None = None
    scenario: str = ""
    scenario_variants: tuple[str, ...] = ()
    #: > 0: the scenario on this many segments (softfmu.scenarios.segments)
    scenario_segments: int = 0
    set_experiments: dict[str, SetExperiment] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)

    @property
    def root(self) -> Path:
        return self.ssd.parent

    def parameter_sets(self) -> list[str]:
        """Names of the parameter sets, in order of first appearance (components, then system)."""
        names: dict[str, None] = {}
        for c in self.components.values():
            for b in c.bindings:
                names[b.set_name] = None
        for b in self.bindings:
            names[b.set_name] = None
        return list(names)

    def default_parameter_set(self) -> str | None:
        sets = self.parameter_sets()
        return sets[0] if sets else None


def _float(text: str | None, what: str, default: float | None = None) -> float | None:
    if text is None:
        return default
    try:
        v = float(text)
    except ValueError:
        raise SSPError(f"{what}: {text!r} is not a number.") from None
    return v


def _type_of(el: etree._Element) -> tuple[str, str]:
    """(type, unit) of a connector or parameter from its ssc:/ssv: type child."""
    for child in el:
        if not isinstance(child.tag, str):
            continue
        q = etree.QName(child)
        if q.namespace in (SSC_NS, SSV_NS) and q.localname in (*TYPES, "Enumeration", "Binary"):
            return q.localname, child.get("unit", "")
    return "", ""


def _check_prefixes(tree: etree._ElementTree, shown: str, warnings: list[str]) -> None:
    bad: dict[str, str] = {}
    for el in tree.iter():
        if not isinstance(el.tag, str):
            continue
        ns = etree.QName(el).namespace
        for prefix, uri in PREFIXES.items():
            if ns == uri and el.prefix != prefix:
                bad[uri] = el.prefix or "(default namespace)"
    for uri, used in bad.items():
        want = next(p for p, u in PREFIXES.items() if u == uri)
        warnings.append(
            f"{shown}: uses the prefix {used!r} for {uri}; libcosim and ECOS accept only the literal "
            f"prefix '{want}:'"
        )


def _values(pset: etree._Element, where: str) -> list[ParameterValue]:
    out = []
    for p in pset.iterfind("ssv:Parameters/ssv:Parameter", NS):
        name = p.get("name", "")
        typ, unit = _type_of(p)
        child = p.find(f"ssv:{typ}", NS)
        raw = child.get("value") if child is not None else None
        line = p.sourceline
        if typ not in TYPES or raw is None:
            raise SSPError(f"{where}:{line}: Parameter {name!r}: type {typ or 'none'} is not supported.")
        value = convert(raw, typ, f"{where}:{line}: parameter {name!r}")
        out.append(ParameterValue(name, typ, value, unit))
    return out


#: the default limit on a run's communication steps (run_ssp's max_steps, --max-steps)
MAX_STEPS = 10_000_000
#: the largest file an SSP archive may unpack (bytes; ``SOFTFMU_SSP_MAX_BYTES`` overrides)
MAX_MEMBER_BYTES = 1 << 30
#: the largest total an SSP archive may unpack (bytes; ``SOFTFMU_SSP_MAX_TOTAL_BYTES`` overrides)
MAX_TOTAL_BYTES = 4 << 30


def _limit(name: str, default: int) -> int:
    raw = os.environ.get(name)
    if raw is None:
        return default
    try:
        value = int(raw)
    except ValueError:
        raise SSPError(f"{name} must be a whole number of bytes, got {raw!r}.") from None
    if value <= 0:
        raise SSPError(f"{name} must be > 0 bytes, got {value}.")
    return value


def _inside(base: Path, src: str, where: str, what: str, allow_external: bool) -> Path:
    """``base / src``, refused (SSPError) when it resolves outside ``base`` (an absolute path,
    ``..`` or a symbolic link out of the SSP) unless ``allow_external``."""
    if "://" in src and not src.startswith("file://"):
        raise SSPError(f"{where}: {what} source {src!r} is a URI; only files inside the SSP are supported.")
    path = base / src.removeprefix("file://")
    if not allow_external:
        root = os.path.realpath(base)
        real = os.path.realpath(path)
        if os.path.isabs(src) or os.path.commonpath([root, real]) != root:
            raise SSPError(
                f"{where}: {what} source {src!r} points outside the SSP ({real}); an SSP may only use "
                "files inside its archive or folder (allow_external=True, or --allow-external on the "
                "command line, lifts this for an SSP you trust: its FMUs run native code)."
            )
    return path


def _bindings(
    parent: etree._Element, base: Path, shown_base: str, warnings: list[str], allow_external: bool = False
) -> list[Binding]:
    out = []
    for b in parent.iterfind("ssd:ParameterBindings/ssd:ParameterBinding", NS):
        line = b.sourceline
        if b.get("type", SSV_MIME) != SSV_MIME:
            raise SSPError(
                f"{shown_base}:{line}: Parameter binding of type {b.get('type')!r} is not supported."
            )
        if b.find("ssd:ParameterMapping", NS) is not None:
            raise SSPError(f"{shown_base}:{line}: ParameterMapping is not supported by the softfmu master.")
        if b.get("sourceBase", "SSD") != "SSD":
            raise SSPError(f"{shown_base}:{line}: sourceBase='component' is not supported.")
        prefix = b.get("prefix", "")
        src = b.get("source")
        if src:
            path = _inside(base, src, f"{shown_base}:{line}", "parameter binding", allow_external)
            shown = os.path.join(os.path.dirname(shown_base), src)
            if not path.is_file():
                raise SSPError(f"{shown_base}:{line}: Parameter binding source {src!r} does not exist.")
            tree = parse_xml(path, "ssv", shown)
            _check_prefixes(tree, shown, warnings)
            pset = tree.getroot()
            where = shown
        else:
            pset = b.find("ssd:ParameterValues/ssv:ParameterSet", NS)
            where = f"{shown_base}:{line}"
            if pset is None:
                raise SSPError(f"{where}: Parameter binding has neither a source nor inline ParameterValues.")
            # inline sets are 'lax' in the XSD 1.0 schema: validate them against the .ssv schema
            sch = schema("ssv")
            if not sch.validate(etree.ElementTree(pset)):
                errs = [_short(e.message) for e in sch.error_log][:4]
                raise SSPError(f"{where}: Inline ParameterSet is not valid: " + "; ".join(errs) + ".")
        out.append(Binding(pset.get("name", ""), _values(pset, where), where, prefix))
    return out


def read_ssd(ssd: str | Path, shown: str | None = None, allow_external: bool = False) -> SystemStructure:
    """Read and check the form of an .ssd (its .ssv files included); FMUs are not opened.
    Every ``source`` must lie inside the SSD's folder unless ``allow_external``."""
    ssd = Path(ssd)
    shown = shown or str(ssd)
    warnings: list[str] = []
    tree = parse_xml(ssd, "ssd", shown)
    _check_prefixes(tree, shown, warnings)
    root = tree.getroot()
    if root.get("version") != "1.0":
        warnings.append(f'{shown}: version {root.get("version")!r}; ECOS accepts only version="1.0"')
    system = root.find("ssd:System", NS)
    assert system is not None  # the schema requires it
    base = ssd.parent
    components: dict[str, Component] = {}
    for el in system.iterfind("ssd:Elements/*", NS):
        q = etree.QName(el)
        name = el.get("name", "")
        if q.localname != "Component":
            raise SSPError(
                f"{shown}:{el.sourceline}: Element {name!r} is an ssd:{q.localname}; the softfmu master "
                "runs flat systems of FMU components only."
            )
        typ = el.get("type", FMU_MIME)
        if typ != FMU_MIME:
            raise SSPError(
                f"{shown}:{el.sourceline}: Component {name!r} has type {typ!r}; only FMUs are supported."
            )
        if name in components:
            raise SSPError(f"{shown}:{el.sourceline}: Two elements are named {name!r}.")
        conns: dict[str, Connector] = {}
        for c in el.iterfind("ssd:Connectors/ssd:Connector", NS):
            typ_c, unit = _type_of(c)
            cname = c.get("name", "")
            if cname in conns:
                raise SSPError(
                    f"{shown}:{c.sourceline}: Component {name!r} declares connector {cname!r} twice."
                )
            conns[cname] = Connector(cname, c.get("kind", ""), typ_c, unit)
        src = el.get("source", "")
        components[name] = Component(
            name,
            src,
            _inside(base, src, f"{shown}:{el.sourceline}", f"component {name!r}", allow_external),
            conns,
            _bindings(el, base, shown, warnings, allow_external),
            el.get("description", ""),
            el.sourceline or 0,
        )
    if system.find("ssd:Connectors", NS) is not None and len(system.find("ssd:Connectors", NS)):
        warnings.append(f"{shown}: the system's own connectors are ignored by the softfmu master")
    connections = []
    for c in system.iterfind("ssd:Connections/ssd:Connection", NS):
        line = c.sourceline or 0
        se, ee = c.get("startElement"), c.get("endElement")
        if not se or not ee:
            raise SSPError(
                f"{shown}:{line}: Connection {c.get('startConnector')!r} -> {c.get('endConnector')!r} "
                "uses a connector of the system itself; only connections between components are supported."
            )
        factor, offset = 1.0, 0.0
        for t in c:
            if not isinstance(t.tag, str):
                continue
            local = etree.QName(t).localname
            if local == "LinearTransformation":
                factor = _float(t.get("factor"), f"{shown}:{line}: factor", 1.0) or 0.0
                offset = _float(t.get("offset"), f"{shown}:{line}: offset", 0.0) or 0.0
            elif local.endswith("MappingTransformation"):
                raise SSPError(
                    f"{shown}:{line}: The element ssc:{local} is not supported"
                    " (only ssc:LinearTransformation)."
                )
        connections.append(
            Connection(se, c.get("startConnector", ""), ee, c.get("endConnector", ""), factor, offset, line)
        )
    start, stop, step = 0.0, None, None
    de = root.find("ssd:DefaultExperiment", NS)
    if de is not None:
        start = _float(de.get("startTime"), f"{shown}: startTime", 0.0) or 0.0
        stop = _float(de.get("stopTime"), f"{shown}: stopTime")
        fs = de.find(".//osp:FixedStepAlgorithm", NS)
        if fs is not None:
            step = _float(fs.get("baseStepSize"), f"{shown}: baseStepSize")
    out = SystemStructure(
        root.get("name", ""),
        ssd,
        system.get("name", ""),
        components,
        connections,
        _bindings(system, base, shown, warnings, allow_external),
        start,
        stop,
        step,
        warnings=warnings,
    )
    where = f"ssd:Annotations/ssc:Annotation[@type='{SOFTFMU_ANNOTATION}']/sf:Scenario"
    sf = system.find(where, NS)  # the System's annotations (root-level in files before 2026-12)
    if sf is None:
        sf = root.find(where, NS)
    if sf is not None:
        out.scenario = sf.get("name", "")
        out.scenario_variants = tuple(sf.get("variants", "").split())
        segments = sf.get("segments", "0")
        out.scenario_segments = int(segments) if segments.isdigit() else 0
        for ps in sf.iterfind("sf:ParameterSet", NS):
            nm = ps.get("name", "")
            out.set_experiments[nm] = SetExperiment(
                nm,
                tuple(ps.get("variants", "").split()),
                _float(ps.get("stepSize"), f"{shown}: softfmu stepSize"),
                _float(ps.get("stopTime"), f"{shown}: softfmu stopTime"),
                ps.get("algorithm"),
            )
    return out


def _extract(z: zipfile.ZipFile, info: zipfile.ZipInfo, root: Path, limit: int, shown: str | Path) -> None:
    """Unpack one member, stopping at ``limit`` bytes whatever its header declares."""
    dest = root / info.filename
    if info.is_dir():
        dest.mkdir(parents=True, exist_ok=True)
        return
    dest.parent.mkdir(parents=True, exist_ok=True)
    written = 0
    with z.open(info) as src, open(dest, "wb") as out:
        while chunk := src.read(1 << 20):
            written += len(chunk)
            if written > limit:
                raise SSPError(
                    f"{shown}: Archive member {info.filename!r} unpacks to more than {limit} bytes "
                    "(SOFTFMU_SSP_MAX_BYTES)."
                )
            out.write(chunk)


@contextlib.contextmanager
def open_ssp(path: str | Path, allow_external: bool = False) -> Iterator[SystemStructure]:
    """The system structure of an ``.ssp`` archive (unpacked to a temporary folder for the
    duration of the ``with`` block), a folder with ``SystemStructure.ssd``, or an ``.ssd``.

    The SSP is closed: every ``source`` must resolve inside it (``allow_external`` lifts
    that, for an SSP you trust).  An archive may unpack at most ``MAX_MEMBER_BYTES`` per file
    and ``MAX_TOTAL_BYTES`` in all (environment variables ``SOFTFMU_SSP_MAX_BYTES`` and
    ``SOFTFMU_SSP_MAX_TOTAL_BYTES`` change them)."""
    p = Path(path)
    if not p.exists():
        raise SSPError(
            f"{path}: No such SSP (give an .ssp archive, a folder with {SSD_NAME}, or an .ssd file)."
        )
    if p.is_dir():
        if not (p / SSD_NAME).is_file():
            raise SSPError(f"{path}: Folder without {SSD_NAME}.")
        yield read_ssd(p / SSD_NAME, str(p / SSD_NAME), allow_external)
        return
    if p.suffix.lower() == ".ssd":
        yield read_ssd(p, None, allow_external)
        return
    if not zipfile.is_zipfile(p):
        raise SSPError(f"{path}: Not an SSP archive (not a zip file) and not an .ssd.")
    tmp = tempdirs.mkdtemp("ssp-")
    try:
        try:
            with zipfile.ZipFile(p) as z:
                max_one = _limit("SOFTFMU_SSP_MAX_BYTES", MAX_MEMBER_BYTES)
                max_all = _limit("SOFTFMU_SSP_MAX_TOTAL_BYTES", MAX_TOTAL_BYTES)
                total = 0
                for info in z.infolist():
                    member = info.filename
                    target = os.path.realpath(os.path.join(tmp, member))
                    if not target.startswith(os.path.realpath(tmp) + os.sep):
                        raise SSPError(f"{path}: Archive member {member!r} points outside the archive.")
                    total += info.file_size
                    if info.file_size > max_one:
                        raise SSPError(
                            f"{path}: Archive member {member!r} unpacks to {info.file_size} bytes, more than "
                            f"the limit of {max_one} (SOFTFMU_SSP_MAX_BYTES)."
                        )
                    if total > max_all:
                        raise SSPError(
                            f"{path}: The archive unpacks to more than {max_all} bytes in all "
                            "(SOFTFMU_SSP_MAX_TOTAL_BYTES)."
                        )
                for info in z.infolist():  # member by member, each checked against its declared size
                    _extract(z, info, Path(tmp), max_one, path)
        except (zipfile.BadZipFile, zlib.error, EOFError) as exc:
            raise SSPError(f"{path}: Damaged SSP archive ({exc}).") from None
        except OSError as exc:
            raise SSPError(f"{path}: Cannot unpack the SSP archive ({exc.strerror or exc}).") from None
        if not Path(tmp, SSD_NAME).is_file():
            raise SSPError(f"{path}: The archive has no {SSD_NAME} at its top.")
        yield read_ssd(Path(tmp, SSD_NAME), f"{path}!/{SSD_NAME}")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


# -- checking against the FMUs --------------------------------------------------------------
@dataclass
class Variable:
    name: str
    vr: int
    type: str
    causality: str
    variability: str
    initial: str | None
    start: Any
    unit: str
    description: str


@dataclass
class FmuInfo:
    """What the master needs from a modelDescription.xml."""

    path: Path
    identifier: str
    guid: str
    description: str
    variables: dict[str, Variable]
    step_size: float | None

    def of(self, causality: str) -> list[Variable]:
        return [v for v in self.variables.values() if v.causality == causality]


def fmu_info(path: Path, shown: str) -> FmuInfo:
    """Read an FMU's model description; SSPError if it is missing or not an FMI 2.0 CS FMU."""
    from fmpy import read_model_description

    if not path.is_file():
        raise SSPError(f"{shown}: No such FMU.")
    try:
        md = read_model_description(str(path), validate=False)
    except Exception as exc:  # fmpy raises plain Exceptions for broken archives and XML
        raise SSPError(f"{shown}: Cannot read the FMU's modelDescription.xml ({exc}).") from None
    if not str(md.fmiVersion).startswith("2.") or md.coSimulation is None:
        raise SSPError(f"{shown}: Not an FMI 2.0 co-simulation FMU (fmiVersion {md.fmiVersion}).")
    variables = {}
    for v in md.modelVariables:
        variables[v.name] = Variable(
            v.name,
            int(v.valueReference),
            str(v.type),
            str(v.causality or "local"),
            str(v.variability or "continuous"),
            v.initial,
            v.start,
            v.unit or "",
            v.description or "",
        )
    de = md.defaultExperiment
    return FmuInfo(
        path,
        md.coSimulation.modelIdentifier,
        md.guid,
        md.description or "",
        variables,
        float(de.stepSize) if de is not None and de.stepSize is not None else None,
    )


def settable(v: Variable) -> bool:
    """May a parameter binding set it (SSP 1.0 for FMI 2.0: inputs, and non-constant variables
    with initial exact or approx)?"""
    if v.causality == "input":
        return True
    if v.variability == "constant":
        return False
    if v.causality == "parameter":
        return v.initial in (None, "exact", "approx")
    return v.initial in ("exact", "approx")


def ranges(names: list[str]) -> str:
    """``q[1..12], qd[1..12], x`` from a list of scalar names."""
    groups: dict[str, list[int]] = {}
    order: list[str] = []
    for n in names:
        key, index = split_index(n)
        if key not in groups:
            groups[key] = []
            order.append(key)
        if index is not None:
            groups[key].append(index)
    out = []
    for k in order:
        idx = sorted(groups[k])
        if not idx:
            out.append(k)
        elif len(idx) == 1:
            out.append(f"{k}[{idx[0]}]")
        elif idx == list(range(idx[0], idx[-1] + 1)):
            out.append(f"{k}[{idx[0]}..{idx[-1]}]")
        else:
            out.append(f"{k}[{','.join(str(i) for i in idx)}]")
    return ", ".join(out)


def check(
    system: SystemStructure,
    fmus: dict[str, FmuInfo],
    parameter_set: str | None = None,
    allow_unconnected: bool = False,
) -> list[str]:
    """Every problem of the structure against the FMUs (an empty list: it can run)."""
    problems: list[str] = []
    where = system.ssd.name
    for c in system.components.values():
        info = fmus[c.name]
        fname = Path(c.source).name
        for con in c.connectors.values():
            v = info.variables.get(con.name)
            if v is None:
                problems.append(
                    f"Component {c.name!r}: connector {con.name!r} is not a variable of {fname} "
                    f"(inputs: {ranges([x.name for x in info.of('input')]) or '-'}; "
                    f"outputs: {ranges([x.name for x in info.of('output')]) or '-'})."
                )
                continue
            if con.type and con.type != v.type:
                problems.append(
                    f"Type mismatch: connector {c.name}.{con.name} is declared {con.type}, "
                    f"the FMU variable is {v.type}."
                )
            kinds = {"input": ("input", "inout"), "output": ("output", "inout")}
            if v.causality in kinds and con.kind not in (*kinds[v.causality], "unspecified"):
                problems.append(
                    f"Connector {c.name}.{con.name} has kind {con.kind!r}, "
                    f"the FMU variable is an {v.causality}."
                )
            if con.unit and v.unit and con.unit != v.unit:
                problems.append(
                    f"Unit mismatch: connector {c.name}.{con.name} is in {con.unit!r}, the FMU variable in "
                    f"{v.unit!r}."
                )
    incoming: dict[str, list[Connection]] = {}
    for k in system.connections:
        ok = True
        for elem, conn in ((k.start_element, k.start_connector), (k.end_element, k.end_connector)):
            comp = system.components.get(elem)
            if comp is None:
                problems.append(
                    f"{where}:{k.line}: Connection {k.start} -> {k.end}: no element named {elem!r} "
                    f"(elements: {', '.join(system.components)})."
                )
                ok = False
                continue
            if conn not in comp.connectors:
                exists = conn in fmus[elem].variables
                problems.append(
                    f"{where}:{k.line}: connection {k.start} -> {k.end}: {elem!r} has no connector "
                    f"{conn!r}"
                    + (
                        " (the FMU has the variable: declare it as a connector)"
                        if exists
                        else f" and {Path(comp.source).name} no variable of that name"
                    )
                )
                ok = False
        if not ok:
            continue
        sv = fmus[k.start_element].variables.get(k.start_connector)
        ev = fmus[k.end_element].variables.get(k.end_connector)
        if sv is None or ev is None:
            continue  # reported above as a connector that is not a variable
        if sv.causality not in ("output", "parameter", "calculatedParameter"):
            problems.append(
                f"{where}:{k.line}: Connection {k.start} -> {k.end}: "
                f"the start is an {sv.causality}, not an output."
            )
        if ev.causality != "input":
            problems.append(
                f"{where}:{k.line}: Connection {k.start} -> {k.end}: "
                f"the end is {ev.causality!r}, not an input."
            )
        if sv.type != ev.type:
            problems.append(
                f"{where}:{k.line}: Type mismatch: connection {k.start} ({sv.type}) -> {k.end} ({ev.type})."
            )
        elif sv.type != "Real":
            problems.append(
                f"{where}:{k.line}: Connection {k.start} -> {k.end}: {sv.type} connections are not supported."
            )
        if (k.factor != 1.0 or k.offset != 0.0) and sv.type != "Real":
            problems.append(
                f"{where}:{k.line}: LinearTransformation on the {sv.type} connection {k.start} -> {k.end}."
            )
        if not (math.isfinite(k.factor) and math.isfinite(k.offset)):
            problems.append(f"{where}:{k.line}: LinearTransformation of {k.end} is not finite.")
        incoming.setdefault(k.end, []).append(k)
    for end, ks in incoming.items():
        if len(ks) > 1:
            problems.append(
                f"Input {end} is connected {len(ks)} times (lines {', '.join(str(k.line) for k in ks)})."
            )
    if not allow_unconnected:
        for c in system.components.values():
            missing = [v.name for v in fmus[c.name].of("input") if f"{c.name}.{v.name}" not in incoming]
            if missing:
                problems.append(
                    f"Unconnected input(s) of {c.name!r}: {ranges(missing)} (every input must be connected)."
                )
    sets = system.parameter_sets()
    if parameter_set not in (None, "*") and parameter_set not in sets:
        problems.append(
            unknown_name("variant (parameter set)", parameter_set, sets, "The SSP", plural="Variants")
        )
    for c in system.components.values():
        own = {n: (c.name, n) for n in fmus[c.name].variables}
        for b in c.bindings:
            problems += _check_values(b, own, fmus, f"of {Path(c.source).name}")
    if system.bindings:
        names = {f"{c}.{n}": (c, n) for c in system.components for n in fmus[c].variables}
        for b in system.bindings:
            problems += _check_values(b, names, fmus, "of the system (names are component.variable)")
    return problems


def resolve(b: Binding, p: ParameterValue) -> str:
    """The name a binding's parameter applies to (the binding's prefix prepended)."""
    return b.prefix + p.name


def _check_values(
    b: Binding, names: dict[str, tuple[str, str]], fmus: dict[str, FmuInfo], of: str
) -> list[str]:
    out = []
    for p in b.values:
        key = resolve(b, p)
        target = names.get(key)
        if target is None:
            out.append(f"{b.where}: Parameter set {b.set_name!r}: {key!r} is not a variable {of}.")
            continue
        v = fmus[target[0]].variables[target[1]]
        if not settable(v):
            out.append(
                f"{b.where}: Parameter set {b.set_name!r}: {key!r} is an {v.causality} "
                f"({v.variability}) and cannot be set."
            )
        elif p.type != v.type and not (p.type == "Integer" and v.type == "Real"):
            out.append(
                f"{b.where}: Type mismatch: {key!r} is given as {p.type}, the FMU variable is {v.type}."
            )
    return out
