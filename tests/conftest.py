from __future__ import annotations

import importlib.util
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from softfmu import FmuSpec, Robot3DParams, SoftRobot3D, default_specs
from softfmu.cliutil import parse_result
from softfmu.fmu.build import build_all
from softfmu.fmu.env import host_env
from softfmu.fmu.spec import plant_spec


@pytest.fixture(scope="session")
def rng_seed() -> int:
    return 20261213


def random_params(n: int, rng: np.random.Generator, inertia: bool = True) -> Robot3DParams:
    return Robot3DParams(
        m=rng.uniform(0.5, 2.0, n),
        L0=rng.uniform(0.5, 1.5, n),
        k=rng.uniform(0.5, 2.0, 3 * n),
        beta=rng.uniform(0.05, 0.2, 3 * n),
        inertia=rng.uniform(0.02, 0.2, n) if inertia else np.zeros(n),
        g=rng.normal(size=3) * 5,
    )


def Bdot(model: Any, q: np.ndarray, qd: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    """dB/dt along q̇ by central differences (the passivity and Lyapunov tests)."""
    return np.asarray((model.B(q + eps * qd) - model.B(q - eps * qd)) / (2 * eps))


_MODELS: dict[tuple[int, str], SoftRobot3D] = {}


def robot(n: int, backend: str = "casadi", params: Robot3DParams | None = None) -> SoftRobot3D:
    key = (n, backend)
    if key not in _MODELS:
        _MODELS[key] = SoftRobot3D(Robot3DParams.uniform(n), backend=backend)  # type: ignore[arg-type]
    base = _MODELS[key]
    return base if params is None else base.with_params(params)  # type: ignore[return-value]


# -- FMUs, built once per session (tests/test_fmus.py, tests/test_cosim.py) --------------------
@pytest.fixture(scope="session")
def specs() -> dict[str, FmuSpec]:
    out = {s.identifier: s for s in default_specs()}
    extra = plant_spec("robot3d", 2)  # another n: two plant variants of one model in one process
    out[extra.identifier] = extra
    return out


@pytest.fixture(scope="session")
def fmus(tmp_path_factory: pytest.TempPathFactory, specs: dict[str, FmuSpec]) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("fmus")
    paths = build_all(out, specs.values(), log=False)
    return {p.stem: p for p in paths}


@pytest.fixture(scope="session")
def ssps(tmp_path_factory: pytest.TempPathFactory, fmus: dict[str, Path]) -> Path:
    """The folder with every generated system (``<name>/`` and ``<name>.ssp``)."""
    from softfmu.cosim.generate import build_ssps

    out = tmp_path_factory.mktemp("ssp")
    build_ssps(out, next(iter(fmus.values())).parent, log=None)
    return out


@pytest.fixture(scope="session")
def fmu_folders(request: pytest.FixtureRequest, fmus: dict[str, Path]) -> list[Path]:
    """Every folder of FMUs the build makes: the pythonfmu ones, and the native twins where
    the project builds them (fixture ``native_fmus``)."""
    out = [next(iter(fmus.values())).parent]
    try:
        native = request.getfixturevalue("native_fmus")
    except pytest.FixtureLookupError:
        return out
    return out + [next(iter(native.values())).parent] if native else out


@pytest.fixture(scope="session")
def ssp_folders(tmp_path_factory: pytest.TempPathFactory, ssps: Path, fmu_folders: list[Path]) -> list[Path]:
    """Every folder of SSP systems: the pythonfmu ones and, with native FMUs, the native ones."""
    out = [ssps]
    if len(fmu_folders) > 1:
        import importlib

        native_ssp = importlib.import_module("softfmu.native.ssp")
        folder = tmp_path_factory.mktemp("native_ssp")
        native_ssp.build_native_ssps(folder, fmu_folders[1], log=None)
        out.append(folder)
    return out


@pytest.fixture(scope="session")
def native_fmus(
    tmp_path_factory: pytest.TempPathFactory, specs: dict[str, FmuSpec], fmus: dict[str, Path]
) -> dict[str, Path]:
    """The native twin of every FMU of ``fmus`` (tests/test_native.py)."""
    from softfmu.native.build import build_all_native, supported

    out = tmp_path_factory.mktemp("native")
    paths = build_all_native(fmus, out, [s for s in specs.values() if supported(s)], log=False)
    return {p.stem: p for p in paths}


# -- ECOS's C++ command line (tests/test_fmus.py, tests/test_cosim.py) ---------------------------
def run_ecos_cli(args: list[str], tmp_path: Path, cwd: Path) -> subprocess.CompletedProcess[str]:
    """``ecos ARGS`` from the ecospy wheel, run with the environment of `softfmu env` (skips
    when ecospy is not installed); asserts it exits 0."""
    spec = importlib.util.find_spec("ecospy")
    if spec is None or spec.origin is None:
        pytest.skip("ecospy not installed")
    bindir = tmp_path / "ecosbin"
    bindir.mkdir(exist_ok=True)
    for exe in ("ecos", "proxyfmu"):
        shutil.copy(Path(spec.origin).parent / "binaries" / exe, bindir / exe)
        (bindir / exe).chmod(0o755)  # the wheel ships them without the executable bit
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}
    env.update(host_env())
    env["LD_LIBRARY_PATH"] = os.path.join(sys.prefix, "lib")  # ECOS's libtbb.so.12 (PyPI 'tbb' wheel)
    proc = subprocess.run(
        [str(bindir / "ecos"), *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    return proc


# -- the subprocess hosts (tests/fmu_host.py, tests/cosim_host.py) -------------------------------
def run_host(
    script: Path, job: dict[str, Any], tmp_path: Path, timeout: float, env: dict[str, str] | None = None
) -> dict[str, Any]:
    """Run a job of a host script in a fresh Python process; its JSON result (asserted ok)."""
    path = tmp_path / f"job_{job['task']}_{len(list(tmp_path.glob('job_*')))}.json"
    path.write_text(json.dumps(job), encoding="utf-8")
    proc = subprocess.run(
        [sys.executable, str(script), str(path)], capture_output=True, text=True, timeout=timeout, env=env
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    res = parse_result(proc.stdout)
    assert res is not None, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert res["ok"], res.get("error")
    return res
