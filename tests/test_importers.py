"""The FMUs and SSP systems in importers nobody here wrote: the FMI Compliance Checker
(fmuCheck) on every FMU, OMSimulator on every SSP (its result against the softfmu master), and
the run-time traps they exposed (exit-time heap corruption, the C locale, a second fmpy run).

Every FMU and SSP the build produces is found by globbing its output folders recursively, so
FMUs of another kind built there are covered without changing these tests.  The tools come
from ``shared/tools`` beside or above the repository (:mod:`tests.importers`); without it the
tool tests skip and say so.  docs/importers.md has the figures.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from . import importers as imp
from .conftest import run_host

HOST = Path(__file__).with_name("fmu_host.py")
COSIM_HOST = Path(__file__).with_name("cosim_host.py")
#: OMSimulator vs the softfmu master, relative to each signal's range + 1.  Both are Jacobi
#: masters that exchange the initial outputs after initialization; they differ only in how
#: they count time (OMSimulator adds h at every step, softfmu computes t0 + k h), which moves
#: the reference's sample times by rounding: observed ≤ 1e-11 over 1 s.
OMS_BOUND = 1e-9


def fmu_dir(fmus: dict[str, Path]) -> Path:
    return next(iter(fmus.values())).parent


@pytest.mark.parametrize("which", imp.TIERS)
def test_compliance_checker_passes_every_fmu(
    which: str, fmus: dict[str, Path], fmu_folders: list[Path], tmp_path: Path
) -> None:
    """fmuCheck -k xml and -k cs (20 steps of the FMU's DefaultExperiment step, the C locale,
    pythonfmu FMUs with the `softfmu env` lines): exit 0 (no crash at teardown), no error and
    no warning from the checker or the FMU.  Default run: a plant, a controller and a
    reference of each FMU kind; the integration tier: every other FMU."""
    paths = [p for d in fmu_folders for p in imp.all_fmus(d)]
    assert len(paths) >= len(fmus)
    paths = imp.tier(paths, which)
    assert paths
    bad = []
    for path in paths:
        for mode in ("xml", "cs"):
            r = imp.fmucheck(path, mode, tmp_path)
            if not r.clean:
                bad.append(
                    f"{path.name} -k {mode}: rc {r.rc}, FMU {r.fmu_messages}, checker "
                    f"{r.warnings} warnings {r.errors} errors\n{r.log[-1500:]}"
                )
    assert not bad, "\n".join(bad)


def _master(
    ssp: Path, stop: float, tmp_path: Path, env: dict[str, str] | None
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    npz = tmp_path / f"master_{ssp.stem}.npz"
    out = run_host(
        COSIM_HOST,
        {"task": "master", "ssp": str(ssp), "npz": str(npz), "stop_time": stop},
        tmp_path,
        900,
        env,
    )
    assert out["status"] == "ok", out["message"]
    z = np.load(npz)
    return z["t"], {str(n): z["data"][:, i] for i, n in enumerate(z["names"])}


@pytest.mark.parametrize("which", imp.TIERS)
def test_omsimulator_runs_every_ssp_like_the_master(
    which: str, ssp_folders: list[Path], tmp_path: Path
) -> None:
    """Every .ssp in OMSimulator (1 s, its step from the system's oms annotation): exit 0, no
    algebraic loop reported, every output equal to the softfmu master's run of the same system
    (nominal set, run in the C locale) within OMS_BOUND.  Default run: one system of each FMU
    kind; the integration tier: every other one."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")} | imp.C_LOCALE
    report = {}
    paths = imp.tier([p for d in ssp_folders for p in imp.all_ssps(d)], which)
    assert paths
    for ssp in paths:
        oms = imp.omsimulator(ssp, tmp_path, 1.0)
        assert oms.rc == 0, f"{ssp.name}: OMSimulator exit {oms.rc}\n{oms.log[-3000:]}"
        assert not oms.algebraic_loops, f"{ssp.name}: {oms.algebraic_loops}"
        errors = [ln for ln in oms.log.splitlines() if ln.startswith(("error:", "warning:"))]
        assert not errors, f"{ssp.name}: {errors}"
        t, ref = _master(ssp, 1.0, tmp_path, env)
        assert np.isclose(oms.t[-1], t[-1]) and len(oms.t) == len(t), (ssp.name, oms.t[-3:], t[-3:])
        assert set(ref) <= set(oms.signals), sorted(set(ref) - set(oms.signals))
        diff, where = imp.max_rel_difference(oms.t, oms.signals, t, ref)
        report[str(ssp.relative_to(ssp.parents[1]))] = (diff, where)
    print(json.dumps(report))
    assert all(d <= OMS_BOUND for d, _ in report.values()), report


@pytest.mark.parametrize("which", imp.TIERS)
def test_fmpy_simulate_twice_in_one_process(which: str, fmus: dict[str, Path], tmp_path: Path) -> None:
    """fmpy.simulate_fmu twice on every plant and controller FMU in one process: finite and
    identical results (the second run must not use the first run's deleted folder).  Default
    run: a plant and a controller; the integration tier: every other one."""
    paths = [p for p in imp.all_fmus(fmu_dir(fmus)) if not p.stem.startswith("Reference_")]
    paths = imp.tier(paths, which)
    assert paths
    h = {str(p): imp.default_step(p) for p in paths}
    res = run_host(HOST, {"task": "simulate_twice", "fmus": list(h), "h": h, "steps": 5}, tmp_path, 900)
    for path, (a, b) in res["runs"].items():
        a, b = np.array(a), np.array(b)
        assert a.shape == b.shape and a.shape[0] >= 5, path
        assert np.all(np.isfinite(b)), (path, b)
        assert np.array_equal(a, b), path


def test_fmu_and_command_line_in_the_c_locale(fmus: dict[str, Path], ssps: Path, tmp_path: Path) -> None:
    """With LC_ALL=C and Python's UTF-8 rescues off, an FMU runs in fmpy and `softfmu run`
    runs a system, prints and writes its files (the FMUs' metadata and the outputs hold θ, π̂)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")} | imp.C_LOCALE
    check = subprocess.run(
        [sys.executable, "-c", "import locale; print(locale.getpreferredencoding(False))"],
        capture_output=True,
        encoding="utf-8",
        env=env,
    )
    assert check.stdout.strip() in ("ANSI_X3.4-1968", "ascii"), check.stdout  # the locale bites
    plant = fmus["Plant_pendulum_affine"]
    h = imp.default_step(plant)
    res = run_host(
        HOST,
        {"task": "simulate_twice", "fmus": [str(plant)], "h": {str(plant): h}, "steps": 3},
        tmp_path,
        300,
        env,
    )
    assert np.all(np.isfinite(res["runs"][str(plant)][0]))
    exe = Path(sys.executable).with_name("softfmu")
    proc = subprocess.run(
        [
            str(exe),
            "run",
            str(ssps / "pendulum_pcc.ssp"),
            "--stop-time",
            "0.2",
            "--out",
            str(tmp_path / "run"),
        ],
        capture_output=True,
        encoding="utf-8",
        errors="replace",
        env=env,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    summary = json.loads((tmp_path / "run" / "pendulum_pcc_summary.json").read_text(encoding="utf-8"))
    assert summary


def test_fmucontainer_combines_plant_controller_reference(
    fmu_folders: list[Path], ssps: Path, tmp_path: Path
) -> None:
    """fmu-manipulation-toolbox's fmucontainer packs scenario 2's plant, controller and
    reference (every FMU folder of the build that holds them: pythonfmu, native) into one FMU;
    in fmpy, in the C locale, it equals the softfmu master's run of the same system (the
    container exchanges like the master: Jacobi, initial outputs passed before the first step)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")} | imp.C_LOCALE
    folders = [d for d in fmu_folders if (d / "Plant_pendulum_pcc.fmu").is_file()]
    assert folders
    t, ref = _master(ssps / "pendulum_pcc.ssp", 1.0, tmp_path, env)
    for i, d in enumerate(folders):
        desc, exposed = imp.container_description("pendulum_pcc", d, f"pendulum_pcc_{i}.fmu")
        fmu, _ = imp.fmucontainer(desc, d, tmp_path / f"c{i}")
        h = desc["step_size"]
        steps = int(round(1.0 / h))
        res = run_host(
            HOST,
            {"task": "simulate_twice", "fmus": [str(fmu)], "h": {str(fmu): h}, "steps": steps},
            tmp_path,
            600,
            env,
        )
        rows, names = np.array(res["runs"][str(fmu)][0]), res["names"][str(fmu)]
        assert np.array_equal(rows, np.array(res["runs"][str(fmu)][1]))
        assert np.allclose(rows[:, 0], t)
        for j, alias in enumerate(names[1:], start=1):
            r = ref[exposed[alias]]
            assert np.abs(rows[:, j] - r).max() <= 1e-12 * (np.abs(r).max() + 1), (d, alias)
