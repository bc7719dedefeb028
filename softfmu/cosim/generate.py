"""The SSP systems of the paper's scenarios, generated from the scenario data (one source of
truth: :mod:`softfmu.scenarios` builds the library objects, and every value written here is
read back from those objects).

One system per scenario and plant (:data:`SYSTEMS`): components ``controller``, ``plant``,
``reference`` (listed in the Gauss–Seidel order that equals the library's
``simulate(scheme="gauss-seidel")``).  Connections:

* ``controller.tau[k] -> plant.tau[k]``;
* ``plant.q[k], plant.qd[k] -> controller.q[k], controller.qd[k]`` for the controller's
  coordinates (the pendulum controller sees θ0 of the affine plant only);
* ``reference.q_d/qd_d/qdd_d[k] -> controller.q_d/qd_d/qdd_d[k]``;
* ``reference.f_ext[k] -> plant.f_ext[k]``: the reference FMU's constant external-force
  output (parameter ``f_ext_const``, 0 in every set), so every input is connected; the
  scenario's payload step stays the plant's own ``dist_*`` parameters, as in the library.

Parameter sets: ``nominal`` (the scenario as the system's variants load it) and one per
scenario variant that only changes parameters (variants that change a model, the controller
kind or the regressor variant change an FMU, i.e. are another system); each set is complete
(every parameter of every component), one ``.ssv`` per component and set, all components'
files of one set carrying the same ``ssv:ParameterSet`` name (ECOS applies a set by name;
libcosim applies each component's first binding, which is ``nominal``).  A variant's change
of the experiment (step, stop) goes into the ``org.softfmu`` annotation.
"""

from __future__ import annotations

import math
import re
import shutil
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
from lxml import etree

from ..errors import GenerationError, unknown_name
from ..fileio import atomic_path
from ..fmu.spec import REFERENCE_KINDS, VELOCITY_ERRORS, FmuSpec, controller_spec, plant_spec, reference_spec
from ..runtime.integrator import IntegratorSettings
from ..scenarios import Scenario, load
from ..sim.plant import Disturbance, Noise
from .ssp import (
    OMS_ANNOTATION,
    OMS_NS,
    OSP_NS,
    SOFTFMU_ANNOTATION,
    SOFTFMU_NS,
    SSC_NS,
    SSD_NAME,
    SSD_NS,
    SSV_NS,
)

ROLES = ("controller", "plant", "reference")  # element order = the Gauss–Seidel order
#: scenario keys that change an FMU (so a variant setting them is another system, not a set)
STRUCTURAL = (
    "plant.model",
    "plant.n",
    "controller.model",
    "controller.n",
    "controller.kind",
    "controller.variant",
)
#: scenario keys only the library's loop has (a variant setting them has no SSP parameter set)
MONOLITHIC = ("experiment.loop", "experiment.loop_rtol", "experiment.loop_atol")


@dataclass(frozen=True)
class SystemSpec:
    """name : the SSP's name (``ssp/<name>/``, ``ssp/<name>.ssp``); scenario, variants : what it is."""

    name: str
    scenario: str
    variants: tuple[str, ...] = ()
    #: > 0: scenario 3 on this many segments (:func:`softfmu.scenarios.segments.robot3d_segments`),
    #: with the parameter sets of the 4-segment system up to 4 segments (``nominal`` alone above);
    #: built by ``softfmu build --segments N``, not committed
    segments: int = 0


SYSTEMS = (
    SystemSpec("planar", "planar"),
    SystemSpec("pendulum_affine", "pendulum"),
    SystemSpec("pendulum_pcc", "pendulum", ("pcc",)),
    SystemSpec("robot3d", "robot3d"),
)


def system(name: str) -> SystemSpec:
    for s in SYSTEMS:
        if s.name == name:
            return s
    raise GenerationError(unknown_name("system", name, (s.name for s in SYSTEMS)))


def segment_system(n: int) -> SystemSpec:
    """The system ``robot3d_n<n>``: scenario 3 on a robot of n segments."""
    return SystemSpec(f"robot3d_n{n}", "robot3d", (), n)


def scenario_of(spec: SystemSpec, variants: tuple[str, ...]) -> Scenario:
    """The scenario a system's parameter set loads."""
    if spec.segments:
        from ..scenarios.segments import robot3d_segments

        return robot3d_segments(spec.segments, variants)
    return load(spec.scenario, variants)


def parameter_sets(spec: SystemSpec) -> dict[str, tuple[str, ...]]:
    """Set name → the scenario variants it loads (``nominal`` first)."""
    if spec.segments:
        from ..scenarios.segments import VARIANT_MAX_SEGMENTS

        if spec.segments > VARIANT_MAX_SEGMENTS:
            return {"nominal": ()}
    variants = load(spec.scenario).data.get("variants", {})
    out = {"nominal": spec.variants}
    for v, keys in variants.items():
        if v in spec.variants or any(k in STRUCTURAL or k in MONOLITHIC for k in keys):
            continue
        out[v] = (*spec.variants, v)
    return out


def component_specs(sc: Scenario) -> dict[str, FmuSpec]:
    """The FMUs of a scenario's plant, controller and reference."""
    plant, ctrl = sc.data["plant"], sc.data["controller"]
    n = int(plant.get("n", 1))
    nc = int(ctrl.get("n", n))
    kind = ctrl.get("kind", "slotine_li")
    variant = ctrl.get("variant", "auto") if kind == "slotine_li" else "auto"
    return {
        "controller": controller_spec(kind, ctrl["model"], nc, variant),
        "plant": plant_spec(plant["model"], n),
        "reference": reference_spec(ctrl["model"], nc),
    }


# -- values from the library objects --------------------------------------------------------
Values = dict[str, list[Any]]


def _vec(v: Any) -> list[float]:
    return [float(x) for x in np.atleast_1d(np.asarray(v, dtype=float))]


def _handled(cls: type, names: set[str]) -> None:
    missing = {f.name for f in fields(cls)} - names  # type: ignore[arg-type]
    if missing:
        raise GenerationError(
            f"{cls.__name__} has field(s) {sorted(missing)} that the plant FMU has no parameter for; "
            "add them to softfmu/fmu/spec.py and softfmu/cosim/generate.py."
        )


def plant_values(sc: Scenario) -> Values:
    pl = sc.plant()
    params = pl.model.params
    out: Values = {f.name: _vec(getattr(params, f.name)) for f in type(params).FIELDS}
    out["q0"], out["qd0"] = _vec(pl.q_true), _vec(pl.qd_true)
    _handled(Noise, {"q_std", "qd_std", "seed"})
    out["noise_q_std"], out["noise_qd_std"] = [float(pl.noise.q_std)], [float(pl.noise.qd_std)]
    out["noise_seed"] = [int(pl.noise.seed)]
    _handled(Disturbance, {"magnitude", "direction", "start"})
    d = pl.disturbance
    on = d.magnitude != 0 and math.isfinite(d.start)  # start = inf: never active
    direction = np.zeros(pl.model.DIM)
    given = np.asarray(d.direction, dtype=float)[: pl.model.DIM]
    direction[: given.size] = given  # as Disturbance.force reads it
    out["dist_magnitude"] = [float(d.magnitude) if on else 0.0]
    out["dist_direction"] = _vec(direction)
    out["dist_start"] = [float(d.start) if on else 0.0]
    st = pl.integrator.settings
    _handled(
        IntegratorSettings, {"rtol", "atol", "h_init", "h_max", "h_min", "max_substeps", "velocity_error"}
    )
    out["integrator_rtol"], out["integrator_atol"] = [float(st.rtol)], [float(st.atol)]
    out["integrator_h_init"] = [float(st.h_init or 0.0)]
    out["integrator_h_max"] = [float(st.h_max or 0.0)]
    out["integrator_h_min"] = [float(st.h_min)]
    out["integrator_max_substeps"] = [int(st.max_substeps)]
    out["integrator_velocity_error"] = [VELOCITY_ERRORS.index(st.velocity_error)]
    return out


def controller_values(sc: Scenario, spec: FmuSpec) -> Values:
    c: Any = sc.controller()
    fields_ = {f.name for f in type(c.model.params).FIELDS}
    out: Values = {}
    for g in spec.groups:
        if g.causality != "parameter":
            continue
        if g.name in fields_:
            out[g.name] = _vec(getattr(c.model.params, g.name))
        elif g.name.startswith("actuation_"):
            out[g.name] = [float(getattr(c.actuation, g.name.removeprefix("actuation_")))]
        elif g.name == "h":
            out[g.name] = [sc.h]
        elif hasattr(c, g.name):
            out[g.name] = _vec(getattr(c, g.name))
        else:
            raise GenerationError(
                f"{spec.identifier}: The scenario's controller has no value for {g.name!r}."
            )
    return out


def reference_values(sc: Scenario, spec: FmuSpec) -> Values:
    chans = sc.reference().channels
    out: Values = {"kind": [REFERENCE_KINDS.index(c.kind) for c in chans]}
    for key in ("amplitude", "omega", "phase", "offset", "start", "duration"):
        out[key] = [float(getattr(c, key)) for c in chans]
    out["f_ext_const"] = [0.0] * spec.group("f_ext_const").size
    return out


def component_values(sc: Scenario, specs: dict[str, FmuSpec]) -> dict[str, Values]:
    """Every parameter of every component, checked against the FMU specs (complete, sized)."""
    vals = {
        "controller": controller_values(sc, specs["controller"]),
        "plant": plant_values(sc),
        "reference": reference_values(sc, specs["reference"]),
    }
    for role, v in vals.items():
        s = specs[role]
        params = {g.name: g for g in s.groups if g.causality == "parameter"}
        if set(v) != set(params):
            raise GenerationError(
                f"{s.identifier}: Parameters {sorted(set(params) - set(v))} have no value from the scenario, "
                f"{sorted(set(v) - set(params))} are not parameters of the FMU."
            )
        for name, values in v.items():
            if len(values) != params[name].size:
                raise GenerationError(
                    f"{s.identifier}: {name} has {len(values)} values, the FMU {params[name].size}."
                )
            for x in values:
                if isinstance(x, float) and not math.isfinite(x):
                    raise GenerationError(f"{s.identifier}: {name} is not finite ({x}).")
    return vals


# -- units ----------------------------------------------------------------------------------
_BASE = {"kg": {"kg": 1}, "m": {"m": 1}, "s": {"s": 1}, "rad": {"rad": 1}, "N": {"kg": 1, "m": 1, "s": -2}}


def base_units(unit: str) -> dict[str, int]:
    """SI base-unit exponents of the FMUs' unit strings (``N.m.s/rad``, ``kg.m2``, ``1/s2``)."""
    num, _, den = unit.partition("/")
    out: dict[str, int] = {}
    for part, sign in ((num, 1), (den, -1)):
        if part in ("", "1"):
            continue
        for tok in part.split("."):
            m = re.fullmatch(r"([A-Za-z]+)(\d*)", tok)
            if m is None or m.group(1) not in _BASE:
                raise GenerationError(f"Unit {unit!r}: cannot read {tok!r}.")
            for b, e in _BASE[m.group(1)].items():
                out[b] = out.get(b, 0) + sign * e * int(m.group(2) or 1)
    return {k: v for k, v in out.items() if v}


def _units(parent: etree._Element, units: list[str], prefix: str) -> None:
    if not units:
        return
    el = etree.SubElement(parent, f"{{{prefix}}}Units")
    for u in units:
        unit = etree.SubElement(el, f"{{{SSC_NS}}}Unit", name=u)
        etree.SubElement(unit, f"{{{SSC_NS}}}BaseUnit", {k: str(v) for k, v in base_units(u).items()})


# -- XML ------------------------------------------------------------------------------------
def _num(x: Any) -> str:
    return repr(float(x)) if isinstance(x, float) else str(int(x))


def _tostring(root: etree._Element) -> bytes:
    etree.indent(root, space="  ")
    body = etree.tostring(root, encoding="unicode", pretty_print=True)
    return ('<?xml version="1.0" encoding="UTF-8"?>\n' + body).encode()


def ssv(set_name: str, spec: FmuSpec, values: Values, description: str) -> bytes:
    root = etree.Element(
        f"{{{SSV_NS}}}ParameterSet",
        nsmap={"ssv": SSV_NS, "ssc": SSC_NS},
        version="1.0",
        name=set_name,
        description=description,
    )
    params = etree.SubElement(root, f"{{{SSV_NS}}}Parameters")
    units: dict[str, None] = {}
    for g in spec.groups:
        if g.causality != "parameter":
            continue
        for k, name in enumerate(g.names()):
            p = etree.SubElement(params, f"{{{SSV_NS}}}Parameter", name=name)
            attrs = {"value": _num(values[g.name][k])}
            if g.type == "Real" and g.unit[k]:
                attrs["unit"] = g.unit[k]
                units[g.unit[k]] = None
            etree.SubElement(p, f"{{{SSV_NS}}}{g.type}", attrs)
    _units(root, list(units), SSV_NS)
    return _tostring(root)


def connections(specs: dict[str, FmuSpec]) -> list[tuple[str, str, str, str]]:
    """(start element, start connector, end element, end connector) of the scenario loop."""
    ctrl, plant = specs["controller"], specs["plant"]
    out = [("controller", n, "plant", n) for n in plant.group("tau").names()]
    if ctrl.group("tau").size != plant.group("tau").size:
        raise GenerationError(
            f"{ctrl.identifier} and {plant.identifier} have different numbers of inputs tau."
        )
    out += [("reference", n, "plant", n) for n in plant.group("f_ext").names()]
    if specs["reference"].group("f_ext").size != plant.group("f_ext").size:
        raise GenerationError(f"{specs['reference'].identifier} cannot drive f_ext of {plant.identifier}.")
    for var in ("q", "qd"):
        out += [("plant", n, "controller", n) for n in ctrl.group(var).names()]
    for var in ("q_d", "qd_d", "qdd_d"):
        out += [("reference", n, "controller", n) for n in ctrl.group(var).names()]
    return out


def source(spec: FmuSpec) -> str:
    return f"resources/{spec.identifier}.fmu"


def ssv_name(role: str, set_name: str) -> str:
    """``resources/<role>_nominal.ssv`` for the nominal set, ``resources/<role>.<set>.ssv`` for
    the others.  The nominal binding is each component's first (libcosim applies the first);
    OMSimulator applies every binding in the alphabetical order of its ``source`` and the last
    one wins (its bindings are a ``std::map`` keyed by the source), and "." sorts before "_",
    so the nominal file is also its last: both run the nominal set."""
    return f"resources/{role}_nominal.ssv" if set_name == "nominal" else f"resources/{role}.{set_name}.ssv"


@dataclass
class Generated:
    """One system's sources: relative path → bytes, and the FMU specs it needs."""

    spec: SystemSpec
    files: dict[str, bytes]
    fmus: dict[str, FmuSpec]
    sets: dict[str, tuple[str, ...]]
    title: str


def generate(spec: SystemSpec) -> Generated:
    sets = parameter_sets(spec)
    scenarios = {name: scenario_of(spec, variants) for name, variants in sets.items()}
    nominal = scenarios["nominal"]
    specs = component_specs(nominal)
    files: dict[str, bytes] = {}
    for name, sc in scenarios.items():
        other = component_specs(sc)
        if {r: s.identifier for r, s in other.items()} != {r: s.identifier for r, s in specs.items()}:
            raise GenerationError(f"{spec.name}: Parameter set {name!r} needs other FMUs ({other}).")
        vals = component_values(sc, specs)
        desc = f"{sc.title}: parameter set {name!r}"
        for role in ROLES:
            files[ssv_name(role, name)] = ssv(name, specs[role], vals[role], desc)
    files[SSD_NAME] = ssd(spec, nominal, scenarios, sets, specs)
    return Generated(spec, files, specs, sets, nominal.title)


def ssd(
    spec: SystemSpec,
    nominal: Scenario,
    scenarios: dict[str, Scenario],
    sets: dict[str, tuple[str, ...]],
    specs: dict[str, FmuSpec],
) -> bytes:
    E = SSD_NS
    root = etree.Element(
        f"{{{E}}}SystemStructureDescription",
        # every namespace on the root: libcosim's parser (boost ptree) reads an xmlns attribute on
        # osp:Algorithm as an algorithm named "<xmlattr>"
        nsmap={"ssd": SSD_NS, "ssc": SSC_NS, "ssv": SSV_NS, "osp": OSP_NS, "oms": OMS_NS, "sf": SOFTFMU_NS},
        version="1.0",
        name=spec.name,
        description=f"{nominal.title} (generated by softfmu from scenario {spec.scenario!r}; do not edit)",
        generationTool="softfmu",
    )
    system = etree.SubElement(
        root,
        f"{{{E}}}System",
        name=spec.name,
        description="elements in Gauss-Seidel order (controller, plant, reference)",
    )
    elements = etree.SubElement(system, f"{{{E}}}Elements")
    units: dict[str, None] = {}
    for role in ROLES:
        s = specs[role]
        comp = etree.SubElement(
            elements, f"{{{E}}}Component", name=role, source=source(s), description=s.description
        )
        comp.set("type", "application/x-fmu-sharedlibrary")
        conns = etree.SubElement(comp, f"{{{E}}}Connectors")
        for g in s.groups:
            if g.causality not in ("input", "output"):
                continue
            for k, name in enumerate(g.names()):
                c = etree.SubElement(conns, f"{{{E}}}Connector", name=name, kind=g.causality)
                attrs = {}
                if g.type == "Real" and g.unit[k]:
                    attrs["unit"] = g.unit[k]
                    units[g.unit[k]] = None
                etree.SubElement(c, f"{{{SSC_NS}}}{g.type}", attrs)
        pb = etree.SubElement(comp, f"{{{E}}}ParameterBindings")
        for set_name in sets:
            etree.SubElement(pb, f"{{{E}}}ParameterBinding", source=ssv_name(role, set_name))
    cs = etree.SubElement(system, f"{{{E}}}Connections")
    for se, sc_, ee, ec in connections(specs):
        etree.SubElement(
            cs, f"{{{E}}}Connection", startElement=se, startConnector=sc_, endElement=ee, endConnector=ec
        )
    _units(root, list(units), E)
    de = etree.SubElement(root, f"{{{E}}}DefaultExperiment", startTime="0.0", stopTime=repr(nominal.t_end))
    ann = etree.SubElement(etree.SubElement(de, f"{{{E}}}Annotations"), f"{{{SSC_NS}}}Annotation")
    ann.set("type", "com.opensimulationplatform")
    alg = etree.SubElement(ann, f"{{{OSP_NS}}}Algorithm")
    etree.SubElement(alg, f"{{{OSP_NS}}}FixedStepAlgorithm", baseStepSize=repr(nominal.h))
    # the System's annotations (the schema puts ssd:Annotations last in ssd:System):
    # OMSimulator reads the system type and step from the *first* ssc:Annotation there when its
    # type is org.openmodelica, and refuses any root-level element other than System, Units,
    # Enumerations and DefaultExperiment; the softfmu annotation follows it
    sys_ann = etree.SubElement(system, f"{{{E}}}Annotations")
    ann = etree.SubElement(sys_ann, f"{{{SSC_NS}}}Annotation", type=OMS_ANNOTATION)
    info = etree.SubElement(
        etree.SubElement(ann, f"{{{OMS_NS}}}Annotations"), f"{{{OMS_NS}}}SimulationInformation"
    )
    # oms-ma: fixed-step Jacobi master (every component steps from the same outputs)
    etree.SubElement(info, f"{{{OMS_NS}}}FixedStepMaster", description="oms-ma", stepSize=repr(nominal.h))
    ann = etree.SubElement(sys_ann, f"{{{SSC_NS}}}Annotation")
    ann.set("type", SOFTFMU_ANNOTATION)
    sf = etree.SubElement(
        ann,
        f"{{{SOFTFMU_NS}}}Scenario",
        name=nominal.name,
        variants=" ".join(spec.variants),
    )
    if spec.segments:
        sf.set("segments", str(spec.segments))
    for set_name, sc in scenarios.items():
        attrs = {"name": set_name, "variants": " ".join(sets[set_name])}
        if sc.h != nominal.h:
            attrs["stepSize"] = repr(sc.h)
        if sc.t_end != nominal.t_end:
            attrs["stopTime"] = repr(sc.t_end)
        scheme = sc.experiment.get("scheme", "jacobi")
        if scheme != nominal.experiment.get("scheme", "jacobi"):
            attrs["algorithm"] = str(scheme)
        etree.SubElement(sf, f"{{{SOFTFMU_NS}}}ParameterSet", attrs)
    return _tostring(root)


def _set_note(s: Scenario, nominal: Scenario) -> str:
    """`` (step …, gauss-seidel)`` where a set's experiment differs from the nominal one."""
    scheme = s.experiment.get("scheme", "jacobi")
    parts = [f"step {s.h:g} s"] if s.h != nominal.h else []
    parts += [str(scheme)] if scheme != nominal.experiment.get("scheme", "jacobi") else []
    return f" ({', '.join(parts)})" if parts else ""


def readme(gens: list[Generated]) -> bytes:
    """ssp/README.md: what each system is, its sets and where the runnable archives are."""
    lines = [
        "# SSP systems of the paper's scenarios",
        "",
        "Generated by `softfmu build` from `softfmu/scenarios/data/*.toml` (`softfmu/cosim/generate.py`);",
        "do not edit. Committed: each system's `SystemStructure.ssd` and `resources/*.ssv`. `softfmu build`",
        "adds the FMUs to `<system>/resources/` and writes the runnable archive `<system>.ssp` (not",
        "committed). Run one with `softfmu run ssp/<system>.ssp [--parameter-set NAME]`, or load the",
        "archive or folder into libcosim or ECOS (select a set in ECOS with `--parameterSet NAME`;",
        "libcosim applies each component's first binding, `nominal`), or the archive into OMSimulator",
        "(it applies the first binding too; see docs/importers.md).",
        "",
        "| system | scenario | plant | controller | reference | parameter sets | step, stop |",
        "|---|---|---|---|---|---|---|",
    ]
    for g in gens:
        sc = load(g.spec.scenario, g.spec.variants)
        loaded = {n: load(g.spec.scenario, v) for n, v in g.sets.items()}

        sets = ", ".join(f"`{n}`{_set_note(s, sc)}" for n, s in loaded.items())
        what = " ".join((g.spec.scenario, *g.spec.variants))
        lines.append(
            f"| `{g.spec.name}` | {what} "
            f"| `{g.fmus['plant'].identifier}` | `{g.fmus['controller'].identifier}` "
            f"| `{g.fmus['reference'].identifier}` | {sets} | {sc.h:g} s, {sc.t_end:g} s |"
        )
    lines += [
        "",
        "Every set is complete (all parameters of every component). Components are listed in the",
        'Gauss-Seidel order that reproduces the library\'s `simulate(scheme="gauss-seidel")`;',
        "Jacobi (the default of softfmu, libcosim and ECOS) reproduces `simulate()`. The reference",
        "FMU's `f_ext` output (parameter `f_ext_const`, zero) drives the plant's `f_ext` input, so",
        "every input is connected; the payload step is the plant's `dist_*` parameters.",
        "",
    ]
    return "\n".join(lines).encode()


def generate_all(systems: tuple[SystemSpec, ...] = SYSTEMS) -> tuple[list[Generated], dict[str, bytes]]:
    """Every system and the tree of sources under ``ssp/`` (relative path → bytes)."""
    gens = [generate(s) for s in systems]
    tree = {f"{g.spec.name}/{rel}": data for g in gens for rel, data in g.files.items()}
    tree["README.md"] = readme(gens)
    return gens, tree


#: the folders of :func:`build_segment_ssps` (build output, not committed sources)
SEGMENT_SYSTEM = re.compile(r"robot3d_n\d+")


def _sources_on_disk(ssp_dir: Path) -> set[str]:
    out = set()
    for p in ssp_dir.rglob("*"):
        rel = p.relative_to(ssp_dir)
        if SEGMENT_SYSTEM.fullmatch(rel.parts[0]):
            continue
        if p.is_file() and (p.suffix in (".ssd", ".ssv") or rel.as_posix() == "README.md"):
            out.add(rel.as_posix())
    return out


def stale_sources(ssp_dir: str | Path) -> list[str]:
    """Sources in ``ssp_dir`` that differ from what the scenario data generates now (missing,
    changed or left over); empty when ``ssp/`` is up to date."""
    ssp_dir = Path(ssp_dir)
    _, tree = generate_all()
    out = []
    for rel, data in tree.items():
        p = ssp_dir / rel
        if not p.is_file():
            out.append(f"{rel} (missing)")
        elif p.read_bytes() != data:
            out.append(f"{rel} (changed)")
    out += [f"{rel} (not generated)" for rel in sorted(_sources_on_disk(ssp_dir) - set(tree))]
    return out


def write_sources(ssp_dir: str | Path) -> list[Generated]:
    """Write every system's .ssd and .ssv files (and ssp/README.md); remove stale ones."""
    ssp_dir = Path(ssp_dir)
    gens, tree = generate_all()
    for rel in _sources_on_disk(ssp_dir) - set(tree):
        (ssp_dir / rel).unlink()
    for rel, data in tree.items():
        p = ssp_dir / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        if not p.is_file() or p.read_bytes() != data:
            p.write_bytes(data)
    return gens


def build_ssps(
    ssp_dir: str | Path = "ssp",
    fmu_dir: str | Path = "fmus",
    log: Callable[[str], None] | None = print,
) -> list[Path]:
    """Write the sources, put each system's FMUs into ``<ssp_dir>/<system>/resources/`` (from
    ``fmu_dir``, built there first if missing) and write ``<ssp_dir>/<system>.ssp``."""
    ssp_dir, fmu_dir = Path(ssp_dir), Path(fmu_dir)
    return [pack(g, ssp_dir, fmu_dir, log) for g in write_sources(ssp_dir)]


def pack(g: Generated, ssp_dir: Path, fmu_dir: Path, log: Callable[[str], None] | None = print) -> Path:
    """Put a generated system's FMUs into ``<ssp_dir>/<system>/resources/`` (from ``fmu_dir``,
    built there first if missing) and write ``<ssp_dir>/<system>.ssp``; its sources must be in
    the folder."""
    from ..fmu.build import build_fmu

    folder = ssp_dir / g.spec.name
    for s in g.fmus.values():
        fmu = fmu_dir / f"{s.identifier}.fmu"
        if not fmu.is_file():
            build_fmu(s, fmu_dir)
        shutil.copyfile(fmu, folder / source(s))
    for old in (folder / "resources").glob("*.fmu"):
        if old.name not in {Path(source(s)).name for s in g.fmus.values()}:
            old.unlink()
    target = ssp_dir / f"{g.spec.name}.ssp"
    with atomic_path(target) as tmp, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        z.write(folder / SSD_NAME, SSD_NAME)
        for f in sorted((folder / "resources").iterdir()):
            z.write(f, f"resources/{f.name}")
    if log:
        log(f"wrote {target} ({', '.join(g.sets)}) and {folder}/")
    return target


def build_segment_ssps(
    segments: list[int],
    ssp_dir: str | Path = "ssp",
    fmu_dir: str | Path = "fmus",
    log: Callable[[str], None] | None = print,
) -> list[Generated]:
    """The systems ``robot3d_n<N>`` (:func:`segment_system`) under ``ssp_dir`` with their
    sources (not part of the committed ``ssp/`` tree: :func:`stale_sources` ignores them)."""
    ssp_dir, fmu_dir = Path(ssp_dir), Path(fmu_dir)
    gens = [generate(segment_system(n)) for n in segments]
    for g in gens:
        for rel, data in g.files.items():
            p = ssp_dir / g.spec.name / rel
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_bytes(data)
        pack(g, ssp_dir, fmu_dir, log)
    return gens
