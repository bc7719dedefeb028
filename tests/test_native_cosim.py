"""The native SSP systems (ssp/native/*.ssp): every scenario through the native FMUs and the
softfmu master equals the library and the pythonfmu systems; libcosim and ECOS (in-process
and its command line, without any environment lines for the FMUs) run them alike."""

from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from softfmu.cosim.generate import SYSTEMS
from softfmu.cosim.master import run_ssp
from softfmu.scenarios import load

from .test_cosim import _record, host, master


@pytest.fixture(scope="module")
def systems(tmp_path_factory: pytest.TempPathFactory, ssps: Path, ssp_folders: list[Path]) -> Path:
    """``<dir>/<system>.ssp`` (pythonfmu) and ``<dir>/native/<system>.ssp``: links to the
    session's systems (conftest.py builds both kinds once per run)."""
    assert len(ssp_folders) == 2, "no native systems built"
    out = tmp_path_factory.mktemp("systems")
    for p in ssps.glob("*.ssp"):
        (out / p.name).symlink_to(p)
    (out / "native").symlink_to(ssp_folders[1] / "native", target_is_directory=True)
    return out


def _rel(res: Any, signals: dict[str, np.ndarray], rows: Any = slice(None)) -> float:
    """Largest |a − b| relative to each signal's range + 1 (as tests/test_cosim.py)."""
    return max(
        float(np.abs(res[k][rows] - v[rows]).max() / (np.abs(v).max() + 1.0)) for k, v in signals.items()
    )


FULL = {"planar": True, "pendulum_affine": True, "pendulum_pcc": True, "robot3d": False}


@pytest.mark.parametrize("name", [s.name for s in SYSTEMS])
def test_native_system_equals_the_library(name: str, systems: Path) -> None:
    """Whole runs (robot3d: 10 s here, the 100 s run in the slow test below)."""
    spec = next(s for s in SYSTEMS if s.name == name)
    over = {} if FULL[name] else {"experiment.stop": 10.0}
    lib = load(spec.scenario, spec.variants, over).run("jacobi")
    res = run_ssp(systems / "native" / f"{name}.ssp", stop_time=lib.t[-1])
    assert res.status == "ok", res.message
    np.testing.assert_array_equal(res.t, lib.t)
    assert _rel(res, lib.signals) < 1e-12


@pytest.mark.slow
def test_native_robot3d_100s_equals_library_and_pythonfmu(systems: Path, tmp_path: Path) -> None:
    lib = load("robot3d").run("jacobi")
    res = run_ssp(systems / "native" / "robot3d.ssp")
    assert res.status == "ok" and res.t[-1] == 100.0
    assert _rel(res, lib.signals) < 1e-12
    twin, _ = master(tmp_path, systems / "robot3d.ssp")
    assert _rel(res, {k: twin[k] for k in res.names}) < 1e-12


@pytest.mark.parametrize("name", [s.name for s in SYSTEMS])
def test_native_system_equals_the_pythonfmu_system(name: str, systems: Path, tmp_path: Path) -> None:
    twin, _ = master(tmp_path, systems / f"{name}.ssp", stop_time=0.5)
    res = run_ssp(systems / "native" / f"{name}.ssp", stop_time=0.5)
    assert res.status == twin.status == "ok" and res.names == twin.names
    assert _rel(res, {k: twin[k] for k in res.names}) < 1e-12


def test_native_ssp_in_libcosim_and_ecos(systems: Path, tmp_path: Path) -> None:
    """robot3d, 400 steps: libcosim and ECOS (in-process) = the master on the native system."""
    path, h, steps = systems / "native" / "robot3d.ssp", 0.005, 400
    res = run_ssp(path, stop_time=steps * h)
    rec = _record(res)
    want = res.data[:, [res.names.index(f"{c}.{v}") for c, v in rec]]
    lc, ec = tmp_path / "lc.npz", tmp_path / "ec.npz"
    job = {"ssp": str(path), "h": h, "steps": steps, "record": rec}
    host({"task": "libcosim", **job, "npz": str(lc)}, tmp_path)
    host({"task": "ecos", **job, "npz": str(ec), "parameter_set": "nominal"}, tmp_path)
    scale = np.abs(want).max(axis=0) + 1.0
    assert np.abs((np.load(lc)["rows"] - want[1:]) / scale).max() < 1e-12
    assert np.abs((np.load(ec)["rows"] - want) / scale).max() < 1e-12


def test_ecos_command_line_runs_the_native_ssp_without_environment_lines(
    systems: Path, tmp_path: Path
) -> None:
    """ECOS's C++ executable with the caller's environment minus every PYTHON* variable and
    without softfmu's env lines (no LD_PRELOAD, no PYTHONHOME): only ECOS's own libtbb path."""
    spec = importlib.util.find_spec("ecospy")
    if spec is None or spec.origin is None:
        pytest.skip("ecospy not installed")
    bindir = tmp_path / "ecosbin"
    bindir.mkdir()
    for exe in ("ecos", "proxyfmu"):
        shutil.copy(Path(spec.origin).parent / "binaries" / exe, bindir / exe)
        (bindir / exe).chmod(0o755)
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "LD_PRELOAD"))}
    env["LD_LIBRARY_PATH"] = os.path.join(sys.prefix, "lib")  # ECOS's own libtbb.so.12 (PyPI 'tbb')
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    args = ["simulate", "--path", str(systems / "native" / "robot3d.ssp"), "--stepSize", "0.005"]
    args += ["--stopTime", "1.0025", "--parameterSet", "nominal", "--noParallel"]
    proc = subprocess.run(
        [str(bindir / "ecos"), *args], cwd=run_dir, env=env, capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    rows = [[c.strip() for c in ln.split(",")] for ln in (run_dir / "robot3d.csv").read_text().splitlines()]
    col = rows[0].index("plant::q_true[1][REAL]")
    res = run_ssp(systems / "native" / "robot3d.ssp", stop_time=1.0)
    assert len(rows) - 1 == len(res.t)
    got = np.array([float(r[col]) for r in rows[1:]])
    np.testing.assert_allclose(got, res["plant.q_true[1]"], rtol=0, atol=1e-6)


@pytest.mark.integration  # ~11 s of CPU (a native system built for the campaign); the default tier:
# the same runs on the fmu back-end (tests/test_campaign.py) and every native system = the library
def test_campaign_native_backend_equals_the_monolithic_runs(tmp_path: Path) -> None:
    """Campaign back-end ``native``: the short planar campaign's runs (nominal and 2 sampled)
    through the native FMUs = the library's closed loop."""
    from .conftest import short_runs

    (ma, sa), (mb, sb) = short_runs(tmp_path, "native"), short_runs(tmp_path, "monolithic")
    assert (tmp_path / "native" / "system-native" / "fmus.json").is_file()
    for i in (-1, 0, 1):
        for k, v in ma[i].items():
            assert v == pytest.approx(mb[i][k], rel=1e-12, abs=1e-14, nan_ok=True), (i, k)
        np.testing.assert_allclose(sa[i]["controller.tau"], sb[i]["controller.tau"], rtol=1e-12, atol=1e-14)


def test_scenario_paper_runs_scenario3_and_its_paper_set_through_the_native_fmus(
    systems: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """``softfmu scenario paper``'s FMU rows: the default and ``paper`` sets through the native
    FMUs with each set's step and exchange (``paper``: Gauss–Seidel, 0.25 ms), equal to the
    library's ``paper`` run, the trace kept at the library run's rows; without a build the
    command says what is missing."""
    import argparse
    import json

    from softfmu.scenarios import cli

    ssp = str(systems / "native" / "robot3d.ssp")
    rows = [cli._fmu_row(ssp, s, str(tmp_path), False, stop_time=0.05) for s in cli.FMU_SETS]
    assert rows[0].startswith("| nominal | jacobi, 0.005 s | ok |")
    assert rows[1].startswith("| paper | gauss-seidel, 0.00025 s | ok |") and len(rows) == 2
    lib = load("robot3d", ["paper"], {"experiment.stop": 0.05, "experiment.record_every": 1}).run()
    res = run_ssp(ssp, "paper", stop_time=0.05, algorithm=None)
    assert res.status == "ok" and res.info["h"] == 0.00025 and res.info["algorithm"] == "gauss-seidel"
    np.testing.assert_array_equal(res.t, lib.t)
    assert _rel(res, lib.signals) < 1e-12
    kept = np.load(tmp_path / "native_paper.npz")  # every 20th step: the rows of the library run
    np.testing.assert_array_equal(kept["t"], lib.t[::20])
    np.testing.assert_allclose(kept["q_true"], lib["plant.q_true"][::20], rtol=0, atol=1e-12)
    assert json.loads((tmp_path / "native_paper_metrics.json").read_text())["status"] == "ok"
    # the row's metrics are taken over the library run's rows (every 20th step): its max ‖π̂‖
    # and max |τ| are the library run's (τ over every step: 15.4 against 9.93 at the rows)
    own = load("robot3d", ["paper"], {"experiment.stop": 0.05})
    m = own.metrics(own.run())
    assert rows[1].split(" | ")[8:10] == [f"{m.pi_hat_max:.4g}", f"{m.tau_peak:.4g}"]
    monkeypatch.setattr(cli, "PAPER_RUNS", ())
    monkeypatch.setattr(cli, "PAPER_COMPARISONS", ())
    args = argparse.Namespace(out=str(tmp_path / "p"), jobs=1, quiet=True, ssp_dir=str(tmp_path), error=1.5)
    assert cli._paper(args) == 0
    assert f"not run: {tmp_path / 'native' / 'robot3d.ssp'} does not exist" in capsys.readouterr().out


def test_breakdown_c_loop_reproduces_the_master(systems: Path) -> None:
    """The benchmark's C loop (softfmu/native/c/timer.c) makes the master's exchange: after
    n steps its exchange vector is the master's last row, bit for bit; its timings are sane."""
    import tempfile

    from softfmu.native import breakdown as B

    ssp, stop = systems / "native" / "pendulum_pcc.ssp", 1.0
    ref = run_ssp(ssp, stop_time=stop)
    with tempfile.TemporaryDirectory() as tmp:
        lib = B.timer_library(Path(tmp))
        with B.prepared(ssp, stop) as p:
            ns, wall, cpu = B.c_loop(p, lib)
            np.testing.assert_array_equal(p.y, ref.data[-1])
        assert ns.shape == (50, 3 * 3 + 1) and (ns[:, -1] > 0).all() and wall > 0
        with B.prepared(ssp, stop) as p:
            calls = B.instrumented_loop(p)
            np.testing.assert_array_equal(p.y, ref.data[-1])
        assert (calls["step total"] > 0).all()
        # the kernel timer evaluates the kernel on its buffers, as the library does
        plant = load("pendulum", ("pcc",)).plant()
        step = plant.integrator._step
        step.inputs[0][:] = plant.x
        step.inputs[3][:] = 1e-3
        step.eval()
        assert all(np.isfinite(o).all() for o in step.outputs)
        want = [o.copy() for o in step.outputs]
        for o in step.outputs:
            o[:] = np.nan
        t = np.zeros(3, dtype=np.int64)
        assert lib.sf_time_kernel(*step.pointers, 3, t.ctypes.data) == 0
        assert all(np.array_equal(a, b) for a, b in zip(step.outputs, want, strict=True))
        assert (t > 0).all()
