"""Independent FMI/SSP importers for the tests: the FMI Compliance Checker (fmuCheck) and
OMSimulator, looked for in a ``shared/tools`` folder beside the repository or above it (CI has
one; a user's clone does not, and the tests using them then skip with the reason).

``SOFTFMU_TOOLS`` names another folder with the same layout (``fmucheck/fmuCheck.linux64``,
``omsimulator/bin/OMSimulator``).
"""

from __future__ import annotations

import csv
import json
import os
import re
import shutil
import subprocess
import sys
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from lxml import etree

from softfmu.fmu.env import host_env

ROOT = Path(__file__).resolve().parent.parent
FMUCHECK = Path("fmucheck") / "fmuCheck.linux64"
OMSIMULATOR = Path("omsimulator") / "bin" / "OMSimulator"
#: the C locale with Python's UTF-8 rescues off: text read or written without an explicit
#: encoding is ASCII then (the locale of a C host such as fmu-manipulation-toolbox's container)
C_LOCALE = {"LC_ALL": "C", "LANG": "C", "PYTHONUTF8": "0", "PYTHONCOERCECLOCALE": "0"}


def tools_dir() -> Path | None:
    """``$SOFTFMU_TOOLS``, else the first ``shared/tools`` found walking up from the repository."""
    env = os.environ.get("SOFTFMU_TOOLS")
    if env:
        return Path(env)
    for d in (ROOT, *ROOT.parents):
        if (d / "shared" / "tools").is_dir():
            return d / "shared" / "tools"
    return None


def tool(rel: Path) -> Path:
    """The tool's executable, or skip the test saying what is missing."""
    base = tools_dir()
    if base is None:
        pytest.skip(f"no shared/tools folder beside or above {ROOT} (set SOFTFMU_TOOLS): {rel} absent")
    exe = base / rel
    if not os.access(exe, os.X_OK):
        pytest.skip(f"{exe} is not there or not executable")
    return exe


def c_host_env(locale: bool = True) -> dict[str, str]:
    """The environment of a C host running the pythonfmu FMUs (`softfmu env`), in the C locale."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}
    env.update(host_env())
    if locale:
        env.update(C_LOCALE)
    return env


def all_fmus(folder: Path) -> list[Path]:
    """Every FMU under ``folder``, recursively (pythonfmu and native ones alike)."""
    return sorted(folder.rglob("*.fmu"))


def all_ssps(folder: Path) -> list[Path]:
    return sorted(folder.rglob("*.ssp"))


#: the two tiers of a test over every FMU or SSP: one of each kind in the default run, the rest
#: in the integration tier (together: every one)
TIERS = ("representatives", pytest.param("the rest", marks=pytest.mark.integration))


def _kind(path: Path) -> tuple[str, str]:
    """(folder, role) of an FMU (plant, reference or controller, from its name) or (folder, "")
    of an SSP: the kinds of which the default tier takes one each."""
    if path.suffix == ".ssp":
        return str(path.parent), ""
    role = path.stem.split("_")[0]
    return str(path.parent), role if role in ("Plant", "Reference") else "controller"


def tier(paths: list[Path], which: str) -> list[Path]:
    """The first path (sorted) of each kind, or all the others."""
    first: dict[tuple[str, str], Path] = {}
    for p in sorted(paths):
        first.setdefault(_kind(p), p)
    chosen = set(first.values())
    return [p for p in sorted(paths) if (p in chosen) == (which == "representatives")]


def default_step(fmu: Path) -> float:
    with zipfile.ZipFile(fmu) as z:
        doc = etree.fromstring(z.read("modelDescription.xml"))
    de = doc.find("DefaultExperiment")
    return float(de.get("stepSize")) if de is not None and de.get("stepSize") else 1e-3


# -- the FMI Compliance Checker --------------------------------------------------------------
@dataclass
class CheckReport:
    rc: int
    fmu_messages: int  # "FMU reported: N warning(s) and error(s)"
    warnings: int  # "Checker reported: N Warning(s)"
    errors: int  # "Checker reported: N Error(s)"
    log: str

    @property
    def clean(self) -> bool:
        return self.rc == 0 and self.fmu_messages == 0 and self.warnings == 0 and self.errors == 0


def _count(pattern: str, text: str) -> int:
    m = re.search(pattern, text)
    return int(m.group(1)) if m else -1


def fmucheck(fmu: Path, mode: str, tmp: Path, steps: int = 20) -> CheckReport:
    """``fmuCheck -k MODE`` (xml or cs: ``steps`` communication steps of the FMU's
    DefaultExperiment step) with warnings logged, in the C locale."""
    exe = tool(FMUCHECK)
    args = [str(exe), "-k", mode, "-l", "3", "-t", str(tmp)]
    if mode == "cs":
        h = default_step(fmu)
        args += ["-h", repr(h), "-s", repr(steps * h), "-o", str(tmp / f"{fmu.stem}.csv")]
    proc = subprocess.run(
        [*args, str(fmu)],
        capture_output=True,
        encoding="utf-8",
        errors="replace",
        env=c_host_env(),
        timeout=300,
    )
    log = proc.stdout + proc.stderr
    return CheckReport(
        proc.returncode,
        _count(r"FMU reported:\s+(\d+) warning", log),
        _count(r"Checker reported:\s+(\d+) Warning", log),
        _count(r"(\d+) Error\(s\)", log),
        log,
    )


# -- OMSimulator -----------------------------------------------------------------------------
@dataclass
class OmsRun:
    rc: int
    log: str
    t: np.ndarray
    signals: dict[str, np.ndarray]  # "component.variable" -> values at t (after the step)

    @property
    def algebraic_loops(self) -> list[str]:
        return [ln.strip() for ln in self.log.splitlines() if "Alg. loop" in ln]


def omsimulator(ssp: Path, tmp: Path, stop_time: float) -> OmsRun:
    """OMSimulator on an .ssp (its own step from the oms annotation), result as CSV; the last
    row of each time (OMSimulator writes a communication point before and after the exchange)."""
    exe = tool(OMSIMULATOR)
    work = tmp / f"oms_{ssp.stem}"
    work.mkdir(parents=True, exist_ok=True)
    result = work / "result.csv"
    proc = subprocess.run(
        [str(exe), f"--stopTime={stop_time!r}", f"--resultFile={result}", f"--tempDir={work}", str(ssp)],
        capture_output=True,
        encoding="utf-8",
        errors="replace",
        env=c_host_env(),
        cwd=work,
        timeout=900,
    )
    log = proc.stdout + proc.stderr
    if proc.returncode != 0 or not result.is_file():
        return OmsRun(proc.returncode or 1, log, np.zeros(0), {})
    with result.open(newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    head, data = rows[0], np.array(rows[1:], dtype=float)
    t = data[:, 0]
    last = np.r_[t[1:] != t[:-1], True]  # the last row of each time
    signals = {}
    for j, name in enumerate(head[1:], start=1):
        parts = name.split(".")
        signals[".".join(parts[2:])] = data[last, j]  # strip "<model>.<system>."
    return OmsRun(proc.returncode, log, t[last], signals)


def max_rel_difference(
    t: np.ndarray, a: dict[str, np.ndarray], t_ref: np.ndarray, ref: dict[str, np.ndarray]
) -> tuple[float, str]:
    """Largest |a − ref| over the common times and signals, relative to each signal's range + 1."""
    idx = np.searchsorted(t_ref, t - 1e-9 * max(1.0, float(t_ref[-1])))
    ok = (idx < len(t_ref)) & (np.abs(t_ref[np.minimum(idx, len(t_ref) - 1)] - t) < 1e-9)
    worst, where = 0.0, ""
    for name, v in a.items():
        if name not in ref:
            continue
        r = ref[name]
        d = float(np.abs(v[ok] - r[idx[ok]]).max() / (np.abs(r).max() + 1.0))
        if not np.isfinite(d):
            return np.inf, name
        if d > worst:
            worst, where = d, name
    return worst, where


# -- fmu-manipulation-toolbox's fmucontainer ---------------------------------------------------
def container_description(system: str, fmu_dir: Path, name: str) -> tuple[dict[str, Any], dict[str, str]]:
    """fmucontainer's JSON for the generated system ``system`` with the FMUs of ``fmu_dir``: its
    connections, every parameter of the nominal set as a start value, and as outputs every
    output of the plant and the controller (exposed as ``<role>_<var>_<k>``: names with
    brackets are read as array aggregates).  Returns the JSON and exposed name → master name."""
    from softfmu.cosim.generate import component_specs, component_values, connections
    from softfmu.cosim.generate import system as system_spec
    from softfmu.scenarios import load

    spec = system_spec(system)
    sc = load(spec.scenario, spec.variants)
    specs = component_specs(sc)
    values = component_values(sc, specs)
    file = {r: f"{s.identifier}.fmu" for r, s in specs.items()}
    missing = [f for f in file.values() if not (fmu_dir / f).is_file()]
    if missing:
        raise FileNotFoundError(f"{fmu_dir}: no {missing}")
    start = []
    for role, s in specs.items():
        for g in s.groups:
            if g.causality == "parameter":
                start += [[file[role], n, v] for n, v in zip(g.names(), values[role][g.name], strict=True)]
    exposed, outputs = {}, []
    for role in ("plant", "controller"):
        for g in specs[role].groups:
            if g.causality == "output":
                for k, n in enumerate(g.names()):
                    alias = f"{role}_{g.name}_{k + 1}"
                    outputs.append([file[role], n, alias])
                    exposed[alias] = f"{role}.{n}"
    desc = {
        "name": name,
        "step_size": sc.h,
        "auto_link": False,
        "auto_input": False,
        "auto_output": False,
        "fmu": list(file.values()),
        "link": [[file[a], ac, file[b], bc] for a, ac, b, bc in connections(specs)],
        "output": outputs,
        "start": start,
    }
    return desc, exposed


def fmucontainer(desc: dict[str, Any], fmu_dir: Path, tmp: Path) -> tuple[Path, str]:
    """Build the container FMU of ``desc`` (fmucontainer of this environment) from ``fmu_dir``."""
    exe = Path(sys.executable).with_name("fmucontainer")
    if not exe.exists():
        pytest.skip("fmu-manipulation-toolbox is not installed (pip install -e .[dev])")
    work = tmp / "container"
    work.mkdir(parents=True, exist_ok=True)
    for f in desc["fmu"]:
        shutil.copyfile(fmu_dir / f, work / f)
    js = work / (Path(desc["name"]).stem + ".json")
    js.write_text(json.dumps(desc, indent=1), encoding="utf-8")
    proc = subprocess.run(
        [str(exe), "-container", js.name, "-fmu-directory", str(work)],
        capture_output=True,
        encoding="utf-8",
        errors="replace",
        cwd=work,
        timeout=600,
    )
    out = work / desc["name"]
    assert proc.returncode == 0 and out.is_file(), proc.stdout[-3000:] + proc.stderr[-3000:]
    return out, proc.stdout + proc.stderr
