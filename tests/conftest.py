from __future__ import annotations

import importlib.util
import json
import os
import shutil
import sqlite3
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from softfmu import MODELS, FmuSpec, Model, ModelParams, Robot3DParams, SoftRobot3D, default_specs
from softfmu.cliutil import parse_result
from softfmu.fmu.build import build_all
from softfmu.fmu.env import host_env
from softfmu.fmu.spec import plant_spec

from .buildcache import cached_build

ROOT = Path(__file__).resolve().parent.parent


def pytest_configure(config: pytest.Config) -> None:
    """Every build into the caches (a kernel compiled on the first run after a change, the
    tests' FMUs) says so on the terminal as it starts, past pytest's capture (in each xdist
    worker, whose standard error is the terminal's): a cold run is not minutes of silence."""
    import threading

    from softfmu.runtime import cachedir

    worker = os.environ.get("PYTEST_XDIST_WORKER")
    prefix = f"[{worker}] " if worker else ""

    def tell(what: str) -> None:
        line = f"\n{prefix}softfmu: {what}"
        capman = config.pluginmanager.getplugin("capturemanager")
        if capman is None or threading.current_thread() is not threading.main_thread():
            print(line, file=sys.stderr, flush=True)  # (a thread's: captured with its test)
            return
        with capman.global_and_fixture_disabled():
            print(line, file=sys.stderr, flush=True)

    cachedir.notice_hook = tell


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


_MODELS: dict[tuple[str, int, str], Model] = {}


def model(kind: str, n: int = 1, backend: str = "casadi", params: ModelParams | None = None) -> Any:
    """The model ``kind`` of n segments with its default values (``Params.uniform``), built once
    per session and back-end; with ``params``, that model with these values (``with_params``)."""
    key = (kind, n, backend)
    if key not in _MODELS:
        cls = MODELS[kind]
        _MODELS[key] = cls(cls.Params.uniform(n), backend=backend)  # type: ignore[arg-type]
    base = _MODELS[key]
    return base if params is None else base.with_params(params)


def robot(n: int, backend: str = "casadi", params: Robot3DParams | None = None) -> SoftRobot3D:
    return model("robot3d", n, backend, params)  # type: ignore[no-any-return]


# -- FMUs and systems, built once and kept between runs (tests/buildcache.py) ---------------------
def built_once(
    tmp_path_factory: pytest.TempPathFactory, name: str, build: Callable[[Path], list[Path]]
) -> list[Path]:
    """``build(folder)``'s paths, built once per test run (the reference campaign; the FMUs and
    systems are kept between runs, tests/buildcache.py): with pytest-xdist the first worker
    builds into a folder every worker of the run shares (under a file lock) and the others take
    its result; without it, into this session's temporary folder."""
    from softfmu.runtime.cachedir import locked

    root = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        root = root.parent  # the run's folder, above the workers' own
    folder, done = root / name, root / f"{name}.json"
    with locked(folder):
        if not done.exists():
            shutil.rmtree(folder, ignore_errors=True)
            folder.mkdir(parents=True)
            done.write_text(json.dumps([str(p) for p in build(folder)]), encoding="utf-8")
    return [Path(p) for p in json.loads(done.read_text(encoding="utf-8"))]


@pytest.fixture(scope="session")
def specs() -> dict[str, FmuSpec]:
    out = {s.identifier: s for s in default_specs()}
    extra = plant_spec("robot3d", 2)  # another n: two plant variants of one model in one process
    out[extra.identifier] = extra
    return out


@pytest.fixture(scope="session")
def fmus(tmp_path_factory: pytest.TempPathFactory, specs: dict[str, FmuSpec]) -> dict[str, Path]:
    paths = cached_build("fmus", lambda out: build_all(out, specs.values(), log=False))
    return {p.stem: p for p in paths}


@pytest.fixture(scope="session")
def ssps(fmus: dict[str, Path]) -> Path:
    """The folder with every generated system (``<name>/`` and ``<name>.ssp``)."""
    from softfmu.cosim.generate import build_ssps

    def build(out: Path) -> list[Path]:
        build_ssps(out, next(iter(fmus.values())).parent, log=None)
        return [out]

    return cached_build("ssp", build)[0]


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
def ssp_folders(ssps: Path, fmu_folders: list[Path]) -> list[Path]:
    """Every folder of SSP systems: the pythonfmu ones and, with native FMUs, the native ones."""
    out = [ssps]
    if len(fmu_folders) > 1:
        import importlib

        native_ssp = importlib.import_module("softfmu.native.ssp")

        def build(folder: Path) -> list[Path]:
            native_ssp.build_native_ssps(folder, fmu_folders[1], log=None)
            return [folder]

        out += cached_build("native_ssp", build)
    return out


@pytest.fixture(scope="session")
def native_fmus(specs: dict[str, FmuSpec], fmus: dict[str, Path]) -> dict[str, Path]:
    """The native twin of every FMU of ``fmus`` (tests/test_native.py)."""
    from softfmu.native.build import build_all_native, supported

    def build(out: Path) -> list[Path]:
        return build_all_native(fmus, out, [s for s in specs.values() if supported(s)], log=False)

    return {p.stem: p for p in cached_build("native", build)}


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


# -- the short campaign (tests/test_campaign.py, tests/test_faults.py, tests/test_native_cosim.py) --
# a short planar campaign: 6 runs of 5 s through the FMUs (about half a second each)
SHORT = """
name = "short"
seed = 5
runs = 6
[target]
scenario = "planar"
backend = "{backend}"
stop_time = 5.0
[metrics]
t_transient = 2.5
[parameters]
"plant.params.m" = {{ dist = "uniform", rel = 0.3 }}
"plant.params.k" = {{ dist = "loguniform", factor = [0.5, 2.0] }}
"plant.noise.seed" = {{ dist = "index", offset = 40 }}
[[criteria]]
metric = "diverged"
equals = false
[[criteria]]
metric = "rms_e"
max_vs_nominal = 3.0
"""


def short_spec(tmp: Path, backend: str = "fmu", extra: str = "") -> Path:
    p = tmp / f"short_{backend}.toml"
    p.write_text(SHORT.format(backend=backend) + extra, encoding="utf-8")
    return p


def rows(folder: Path) -> dict[int, tuple[Any, ...]]:
    """Every stored run: index → (status, params, metrics) as stored (JSON text)."""
    with sqlite3.connect(folder / "runs.sqlite") as db:
        return {r[0]: r[1:] for r in db.execute("SELECT idx, status, params, metrics FROM runs")}


def series(folder: Path) -> dict[int, dict[str, np.ndarray]]:
    from softfmu.campaign.store import Store

    with Store(folder) as st:
        return {r.idx: st.series(r) for r in st.records()}  # type: ignore[misc]


def assert_same_results(a: Path, b: Path, part: bool = False) -> None:
    """The campaigns in folders a and b stored the same runs with the same results (``part``:
    a's runs are some of b's, e.g. the first of a campaign with fewer runs)."""
    ra, rb = rows(a), rows(b)
    if part:
        assert set(ra) <= set(rb)
        rb = {i: rb[i] for i in ra}
    assert sorted(ra) == sorted(rb)
    assert ra == rb  # same status, parameters and metrics, to the last bit
    sa, sb = series(a), series(b)
    for i in sa:
        assert sa[i].keys() == sb[i].keys()
        for k in sa[i]:
            np.testing.assert_array_equal(sa[i][k], sb[i][k])


@pytest.fixture(scope="session")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The short campaign, uninterrupted, on the local pool (read only: copy it to change it)."""
    from softfmu.campaign.engine import run_campaign
    from softfmu.campaign.spec import load

    def build(tmp: Path) -> list[Path]:
        out = run_campaign(load(short_spec(tmp)), tmp / "run", progress=None)
        assert out.counts == {"ok": 6} and out.passed
        return [tmp / "run"]

    return built_once(tmp_path_factory, "reference", build)[0]


def short_runs(tmp: Path, backend: str) -> tuple[dict[int, Any], dict[int, dict[str, np.ndarray]]]:
    """The short campaign's nominal run and its first 2 runs on ``backend`` (into
    ``tmp/<backend>``): their metrics and series by run index."""
    from softfmu.campaign.engine import run_campaign
    from softfmu.campaign.spec import load
    from softfmu.campaign.store import Store

    out = run_campaign(
        load(short_spec(tmp, backend)).with_runs(2), tmp / backend, progress=None, report=False
    )
    assert out.counts == {"ok": 2}
    with Store(tmp / backend) as st:
        metrics = {r.idx: r.metrics for r in st.records()}
    return metrics, series(tmp / backend)


def start_campaign(
    spec: Path, folder: Path, *extra: str, env: dict[str, str] | None = None
) -> subprocess.Popen[str]:
    """``softfmu campaign SPEC --out FOLDER --quiet`` started in a session of its own (in ``env``)."""
    return subprocess.Popen(
        [sys.executable, "-m", "softfmu.cli", "campaign", str(spec), "--out", str(folder), "--quiet", *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        cwd=ROOT,
        env=env,
    )


def wait_stored(folder: Path, n: int, proc: subprocess.Popen[str], timeout: float = 120.0) -> int:
    """Wait until ``folder`` stores at least n runs (asserting that ``proc`` still runs)."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if (folder / "runs.sqlite").exists():
            try:
                k = len(rows(folder))
            except sqlite3.OperationalError:
                k = 0
            if k >= n:
                return k
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    raise AssertionError(f"fewer than {n} runs stored after {timeout} s")
