"""The native FMUs (softfmu.native): the same variables as their pythonfmu twins, the same
results as the twins and the library, FMI semantics as the standard means them, and builds
from their own sources.

Native FMUs need no subprocess host (no Python inside them): they run in this process,
through fmpy (``tests.fmu_host.Fmu``) or ctypes.
"""

from __future__ import annotations

import ctypes
import json
import shutil
import subprocess
import sys
import threading
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu
from lxml import etree

from softfmu.control.reference import Reference, ReferenceChannel
from softfmu.fmu.spec import FmuSpec

from . import importers as imp
from .fmu_host import Fmu, task_run, task_simulate_one_twice, task_state
from .test_fmus import (
    BAD,
    _controller_jobs,
    _library_plant_rows,
    _plant_job,
    host,
    named,
)

QUIET = {"noise_q_std": 0.0, "noise_qd_std": 0.0}
PLANTS = ["Plant_robot3d_n4", "Plant_planar_n4", "Plant_pendulum_pcc", "Plant_pendulum_affine"]


def _md(path: Path) -> etree._Element:
    with zipfile.ZipFile(path) as z:
        return etree.fromstring(z.read("modelDescription.xml"))


@pytest.mark.parametrize("which", imp.TIERS)  # one FMU of each role here, the others in the integration tier
def test_native_fmus_validate_and_keep_the_twins_variables(
    which: str, fmus: dict[str, Path], native_fmus: dict[str, Path], tmp_path: Path
) -> None:
    assert native_fmus
    for path in imp.tier(list(native_fmus.values()), which):
        name = path.stem
        assert validate_fmu(str(path)) == [], name  # XSD and fmpy's checks
        a, b = _md(fmus[name]), _md(path)
        for tag in (
            "ModelVariables",
            "ModelStructure",
            "UnitDefinitions",
            "LogCategories",
            "DefaultExperiment",
        ):
            ea, eb = a.find(tag), b.find(tag)
            assert (ea is None) == (eb is None), (name, tag)
            if ea is not None:
                assert etree.tostring(ea) == etree.tostring(eb), (name, tag)
        differ = {k for k in set(a.attrib) | set(b.attrib) if a.get(k) != b.get(k)}
        assert differ <= {"guid", "generationTool", "generationDateAndTime"}, (name, differ)
        cs = b.find("CoSimulation")
        assert cs.get("modelIdentifier") == name and cs.get("needsExecutionTool") == "false"
        listed = [f.get("name") for f in cs.find("SourceFiles")]
        with zipfile.ZipFile(path) as z:
            names = set(z.namelist())
            assert {f"sources/{f}" for f in listed} <= names and f"binaries/linux64/{name}.so" in names
            assert not any(n.endswith(".py") for n in names), name  # nothing of Python inside
            so = z.read(f"binaries/linux64/{name}.so")
        lib = tmp_path / f"{name}.so"
        lib.write_bytes(so)
        nm = subprocess.run(["nm", "-D", "--defined-only", str(lib)], capture_output=True, text=True)
        exported = {line.split()[-1] for line in nm.stdout.splitlines() if line.split()[1] in "TDBR"}
        assert exported and all(e.startswith("fmi2") for e in exported), (name, exported)


def _native_run(path: Path, job: dict[str, Any]) -> dict[str, Any]:
    return task_run(dict(job, fmu=str(path)))


@pytest.mark.parametrize("name", PLANTS)
def test_native_plant_equals_twin_and_library(
    name: str, fmus: dict[str, Path], native_fmus: dict[str, Path], specs: dict[str, FmuSpec], tmp_path: Path
) -> None:
    s, h, steps = specs[name], 1e-3, 40
    job, inputs = _plant_job(s, np.random.default_rng(5), steps, h)  # noise, disturbance included
    native = _native_run(native_fmus[name], job)
    assert native["status"] == ["ok"] * steps, native["messages"]
    twin = host(dict(job, fmu=str(fmus[name])), tmp_path)
    rows = _library_plant_rows(s, job["params"], inputs, h)
    rows_n = np.array(native["rows"])
    np.testing.assert_allclose(rows_n, rows, rtol=1e-12, atol=1e-300)
    np.testing.assert_array_equal(rows_n, np.array(twin["rows"]))
    assert np.abs(rows_n[-1] - rows_n[0]).max() > 1e-4  # it moved


def test_native_controllers_equal_twins_and_library(
    fmus: dict[str, Path], native_fmus: dict[str, Path], specs: dict[str, FmuSpec], tmp_path: Path
) -> None:
    h, steps = 1e-3, 25
    # the library's LQR is the FMUs' design (ScipyLQR, sf_dlqr_gain), not python-control's (~1e-8 off)
    names, jobs, expected = _controller_jobs(specs, fmus, h, steps)
    twins = host({"task": "runs", "jobs": jobs}, tmp_path)["results"]
    for name, job, twin, e in zip(names, jobs, twins, expected, strict=True):
        r = _native_run(native_fmus[name], job)
        assert r["status"] == ["ok"] * steps, (name, r["messages"])
        got, scale = np.array(r["rows"]), np.abs(e).max(axis=0) + 1e-300
        assert np.abs((got - e) / scale).max() < 1e-12, name  # relative to each output's range
        assert np.abs((got - np.array(twin["rows"])) / scale).max() < 1e-12, name
        assert np.abs(e).max() > 0, name


def test_native_reference_equals_library(native_fmus: dict[str, Path], specs: dict[str, FmuSpec]) -> None:
    s = specs["Reference_planar_n4"]
    params = {
        **named("kind", [0, 1, 2, 1]),
        **named("amplitude", [0.0, 0.3, 0.5, 0.1]),
        **named("omega", [1.0, 2.0, 1.0, 7.0]),
        **named("phase", [0.0, 0.4, 0.0, 1.0]),
        **named("offset", [0.2, 0.1, -0.1, 0.0]),
        **named("start", [0.0, 0.0, 0.002, 0.0]),
        **named("duration", [1.0, 1.0, 0.01, 1.0]),
        **named("f_ext_const", np.arange(1.0, 9.0)),
    }
    h, steps = 1e-3, 30
    outs = [n for g in ("q_d", "qd_d", "qdd_d", "f_ext") for n in s.group(g).names()]
    res = _native_run(
        native_fmus[s.identifier], {"params": params, "h": h, "inputs": [{}] * steps, "outputs": outs}
    )
    kinds = ("constant", "sine", "smooth_step")
    keys = ("amplitude", "omega", "phase", "offset", "start", "duration")
    ref = Reference(
        [
            ReferenceChannel(kinds[int(params[f"kind[{j}]"])], *(params[f"{k}[{j}]"] for k in keys))
            for j in range(1, 5)
        ]
    )
    rows = np.array([np.concatenate([*ref.sample(k * h), np.arange(1.0, 9.0)]) for k in range(steps + 1)])
    np.testing.assert_allclose(np.array(res["rows"]), rows, rtol=1e-12, atol=1e-15)
    assert np.abs(rows[:, 8:12]).max() > 0.1  # the step and the sines move


# -- FMI semantics ------------------------------------------------------------------------------
def _raises(fn: Any, *args: Any) -> int:
    with pytest.raises(FMICallException) as info:
        fn(*args)
    return int(info.value.status)


ERROR, DISCARD = 3, 2


def test_native_bad_parameters_fail_exit_initialization(native_fmus: dict[str, Path]) -> None:
    for name, value, text in BAD:
        f = Fmu(str(native_fmus["Plant_robot3d_n4"]))
        f.fmu.setupExperiment(startTime=0.0)
        f.fmu.enterInitializationMode()
        f.set({name: value})
        assert _raises(f.fmu.exitInitializationMode) == ERROR, name
        errors = [m for s, m in f.messages if s == "error"]
        assert errors and text in errors[-1] and "initialization failed" in errors[-1], (name, f.messages)
        assert np.isnan(f.get(["q[1]"])[0])  # outputs: no value
        assert _raises(f.fmu.doStep, 0.0, 1e-3) == ERROR  # not in step mode
        f.fmu.reset()  # recovers: start values again
        f.init(QUIET)
        assert f.step(0.0, 1e-3) == "ok"
        f.close()
    ref = Fmu(str(native_fmus["Reference_pendulum_pcc"]))
    ref.fmu.setupExperiment(startTime=0.0)
    ref.fmu.enterInitializationMode()
    ref.fmu.setInteger([ref.vr["kind[1]"]], [7])
    assert _raises(ref.fmu.exitInitializationMode) == ERROR
    assert any("kind[1] must be one of" in m and "got 7" in m for _, m in ref.messages)
    ref.close()


def test_native_nan_input_and_divergence_discard_and_recover(native_fmus: dict[str, Path]) -> None:
    f = Fmu(str(native_fmus["Plant_pendulum_pcc"]))
    f.init({})
    assert f.step(0.0, 1e-3) == "ok"
    state = f.fmu.getFMUstate()
    before = f.get(["q_true[1]", "qd_true[1]"])
    f.set({"tau[1]": float("nan")})
    assert f.step(1e-3, 1e-3) == "discard"
    assert any(s == "discard" and "tau[1] is not finite (nan)" in m for s, m in f.messages)
    assert f.get(["q_true[1]", "qd_true[1]"]) == before  # the state is kept
    assert f.step(1e-3, 1e-3) == "error"  # no step after a discarded one ...
    f.fmu.setFMUstate(state)  # ... until setFMUstate (or reset)
    f.set({"tau[1]": 0.0})
    assert f.step(1e-3, 1e-3) == "ok"
    f.fmu.freeFMUstate(state)
    f.close()
    g = Fmu(str(native_fmus["Plant_robot3d_n4"]))
    g.init(QUIET)
    g.set({"tau[3]": -1e6, "tau[6]": -1e6})  # pulls segments 1, 2 through zero length
    status = [g.step(k * 1e-2, 1e-2) for k in range(2)]
    assert status[0] == "discard" and status[1] == "error"
    assert any("\u03b4L must be > \u2212L0" in m or "substep" in m for _, m in g.messages), g.messages
    g.fmu.reset()
    g.init(QUIET)
    assert g.step(0.0, 1e-3) == "ok"
    g.close()


def test_native_controller_and_reference_checks(native_fmus: dict[str, Path]) -> None:
    c = Fmu(str(native_fmus["SlotineLi_robot3d_n4"]))
    c.fmu.setupExperiment(startTime=0.0)
    c.fmu.enterInitializationMode()
    c.set({"Lambda[2]": -1.0})
    assert _raises(c.fmu.exitInitializationMode) == ERROR
    assert any("Lambda[2] must be > 0, got -1" in m for s, m in c.messages if s == "error"), c.messages
    c.fmu.reset()
    c.init({})
    c.set({"qd_d[1]": float("nan")})
    assert c.step(0.0, 1e-3) == "discard"
    assert any("controller input qd_d[1] is not finite (nan)" in m for _, m in c.messages)
    c.fmu.reset()
    c.init({})
    assert c.step(0.0, 1e-3) == "ok"
    c.close()
    lqr = Fmu(str(native_fmus["LQR_planar_n4"]))
    lqr.init({"h": 1e-3})
    assert lqr.step(0.0, 2e-3) == "ok"  # designed for 1 ms: a warning, once
    assert lqr.step(2e-3, 2e-3) == "ok"
    warned = [m for s, m in lqr.messages if s == "warning"]
    assert len(warned) == 1 and "LQR designed for h = 0.001 s, stepped with h = 0.002 s" in warned[0]
    lqr.close()
    r = Fmu(str(native_fmus["Reference_planar_n4"]))
    r.fmu.setupExperiment(startTime=0.0)
    r.fmu.enterInitializationMode()
    r.set({"kind[3]": 2, "duration[3]": 0.0})
    assert _raises(r.fmu.exitInitializationMode) == ERROR
    assert any("channel 3: reference: duration must be > 0 s, got 0.0" in m for _, m in r.messages)
    r.close()


def test_native_wrong_calls_are_refused_with_a_reason(
    native_fmus: dict[str, Path], specs: dict[str, FmuSpec]
) -> None:
    f = Fmu(str(native_fmus["Plant_pendulum_pcc"]))
    assert _raises(f.fmu.doStep, 0.0, 1e-3) == ERROR  # before initialization
    assert any("fmi2DoStep: not allowed in mode instantiated" in m for _, m in f.messages)
    nv = len(f.md.modelVariables)
    assert _raises(f.fmu.getReal, [nv]) == ERROR
    assert any(f"value reference {nv} is not a Real" in m for _, m in f.messages)
    assert _raises(f.fmu.getInteger, [0]) == ERROR  # tau[1] is Real
    f.init({})
    for h in (0.0, -1e-3, float("nan")):
        assert _raises(f.fmu.doStep, 0.0, h) == ERROR
    assert any("communication step must be > 0 s" in m for _, m in f.messages)
    assert _raises(f.fmu.setReal, [f.vr["m[1]"]], [2.0]) == ERROR  # fixed after initialization
    assert _raises(f.fmu.setReal, [f.vr["q[1]"]], [2.0]) == ERROR  # an output
    f.fmu.setReal([f.vr["m[1]"]], [specs["Plant_pendulum_pcc"].group("m").start[0]])  # unchanged: fine
    assert f.step(0.0, 1e-3) == "ok"
    f.fmu.terminate()
    assert _raises(f.fmu.doStep, 1e-3, 1e-3) == ERROR  # after terminate
    f.fmu.freeInstance()


def _lib(path: Path) -> tuple[ctypes.CDLL, Any, str]:
    md = read_model_description(str(path))
    d = extract(str(path))
    lib = ctypes.CDLL(str(Path(d) / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"))
    return lib, md, d


def test_native_free_twice_and_calls_after_free_do_not_crash(native_fmus: dict[str, Path]) -> None:
    lib, md, d = _lib(native_fmus["Plant_pendulum_pcc"])
    lib.fmi2Instantiate.restype = ctypes.c_void_p
    lib.fmi2Instantiate.argtypes = [ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p]
    lib.fmi2Instantiate.argtypes += [ctypes.c_void_p, ctypes.c_int, ctypes.c_int]
    lib.fmi2FreeInstance.argtypes = [ctypes.c_void_p]
    lib.fmi2DoStep.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
    lib.fmi2Reset.argtypes = [ctypes.c_void_p]
    # no callbacks at all (logger NULL): still safe
    for _ in range(3):
        c = lib.fmi2Instantiate(b"x", 1, md.guid.encode(), b"", None, 0, 0)
        assert c
        lib.fmi2FreeInstance(c)
        lib.fmi2FreeInstance(c)  # a second free
        assert lib.fmi2DoStep(c, 0.0, 1e-3, 1) == ERROR  # a call after free
        assert lib.fmi2Reset(c) == ERROR
    lib.fmi2FreeInstance(None)
    assert lib.fmi2Instantiate(b"x", 1, b"{not-the-guid}", b"", None, 0, 0) is None
    assert lib.fmi2Instantiate(b"x", 0, md.guid.encode(), b"", None, 0, 0) is None  # model exchange
    shutil.rmtree(d, ignore_errors=True)


def test_native_state_is_exact_and_foreign_states_are_refused(
    native_fmus: dict[str, Path], specs: dict[str, FmuSpec]
) -> None:
    rng = np.random.default_rng(9)
    job, inputs = _plant_job(specs["Plant_robot3d_n4"], rng, 12, 1e-3)
    job["params"].update(noise_q_std=0.0, noise_qd_std=0.0)
    res = task_state(dict(job, fmu=str(native_fmus["Plant_robot3d_n4"]), n1=5, n2=7))
    first = np.array(res["first"])
    assert np.array_equal(first, np.array(res["again"]))
    assert np.array_equal(first, np.array(res["restored"]))
    assert np.abs(first[-1] - first[0]).max() > 0
    f, g = (
        Fmu(str(native_fmus["Plant_pendulum_pcc"]), "f"),
        Fmu(str(native_fmus["Plant_pendulum_affine"]), "g"),
    )
    f.init(QUIET)
    g.init(QUIET)
    assert f.step(0.0, 1e-3) == "ok"
    before = f.get(["q_true[1]", "qd_true[1]"])
    other = g.fmu.getFMUstate()
    assert _raises(f.fmu.setFMUstate, other) == ERROR
    blob = bytes(g.fmu.serializeFMUstate(other))
    assert _raises(f.fmu.deSerializeFMUstate, blob) == ERROR
    own = bytes(f.fmu.serializeFMUstate(f.fmu.getFMUstate()))
    assert _raises(f.fmu.deSerializeFMUstate, own[:-1]) == ERROR  # wrong size
    assert _raises(f.fmu.deSerializeFMUstate, own + b"\0") == ERROR
    # (fmpy's logger proxy is one per process: the last instance's logger gets every message)
    assert any("not a serialized state of Plant_pendulum_pcc" in m for _, m in f.messages + g.messages)
    assert f.get(["q_true[1]", "qd_true[1]"]) == before  # unchanged
    assert f.step(1e-3, 1e-3) == "ok"
    g.fmu.freeFMUstate(other)
    f.close()
    g.close()


def test_native_many_instances_and_threads(native_fmus: dict[str, Path]) -> None:
    path = str(native_fmus["Plant_planar_n4"])
    job = {"params": {"noise_q_std": 0.0, "noise_qd_std": 0.0}, "h": 1e-3, "inputs": [{}] * 60}

    def q0(i: int) -> dict[str, Any]:
        return dict(job, params=dict(job["params"], **{"q0[1]": 0.1 * (i % 3)}))

    serial = [_native_run(Path(path), q0(i))["rows"] for i in range(3)]
    out: dict[int, Any] = {}

    def worker(i: int) -> None:
        out[i] = task_run(dict(q0(i), fmu=path))["rows"]

    threads = [threading.Thread(target=worker, args=(i,)) for i in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for i in range(8):
        assert out[i] == serial[i % 3], i
    alive = [Fmu(path, f"i{i}") for i in range(50)]
    for i, f in enumerate(alive):
        f.init(q0(i)["params"])
    for k in range(5):
        for f in alive:
            assert f.step(k * 1e-3, 1e-3) == "ok"
    for i, f in enumerate(alive):
        assert f.get(["q[1]"]) == serial[i % 3][5][:1]
        f.close()


# -- built from its own sources ------------------------------------------------------------------
def _rebuild_with_gcc(path: Path, dest: Path) -> Path:
    """The FMU with its binary rebuilt by gcc from the files its modelDescription lists."""
    d = dest / "unzipped"
    with zipfile.ZipFile(path) as z:
        z.extractall(d)
    md = read_model_description(str(d))
    listed = md.buildConfigurations[0].sourceFileSets[0].sourceFiles
    ident = md.coSimulation.modelIdentifier
    so = d / "binaries" / "linux64" / f"{ident}.so"
    so.unlink()
    cmd = ["gcc", "-O2", "-fPIC", "-shared", "-I", str(d / "sources"), "-o", str(so)]
    subprocess.run([*cmd, *(str(d / "sources" / f) for f in listed), "-lm"], check=True)
    out = dest / path.name
    shutil.make_archive(str(out.with_suffix("")), "zip", d)
    out.with_suffix(".zip").rename(out)
    return out


def test_native_rebuilt_from_its_sources_gives_identical_results(
    native_fmus: dict[str, Path], specs: dict[str, FmuSpec], tmp_path: Path
) -> None:
    from fmpy.build import build_platform_binary

    name = "Plant_pendulum_affine"
    job, _ = _plant_job(specs[name], np.random.default_rng(2), 30, 1e-3)
    job["params"].update(noise_q_std=0.0, noise_qd_std=0.0)
    want = _native_run(native_fmus[name], job)
    rebuilt = _rebuild_with_gcc(native_fmus[name], tmp_path / "gcc")
    assert _native_run(rebuilt, job)["rows"] == want["rows"]
    # fmpy's source-FMU helper (CMake) on the reference generator
    ref = native_fmus["Reference_planar_n4"]
    d = tmp_path / "cmake"
    with zipfile.ZipFile(ref) as z:
        z.extractall(d)
    (d / "binaries" / "linux64" / "Reference_planar_n4.so").unlink()
    build_platform_binary(str(d))
    assert (d / "binaries" / "linux64" / "Reference_planar_n4.so").exists()
    rjob = {"params": named("kind", [1, 1, 2, 0]), "h": 1e-3, "inputs": [{}] * 20}
    out = tmp_path / "ref.fmu"
    shutil.make_archive(str(out.with_suffix("")), "zip", d)
    out.with_suffix(".zip").rename(out)
    assert _native_run(out, rjob)["rows"] == _native_run(ref, rjob)["rows"]


@pytest.mark.parametrize("name", ["Plant_pendulum_pcc", "SlotineLi_pendulum_pcc", "Reference_planar_n4"])
def test_simulate_fmu_twice_gives_identical_results_for_both_kinds(
    name: str, fmus: dict[str, Path], native_fmus: dict[str, Path], tmp_path: Path
) -> None:
    job = {"task": "simulate_one_twice", "stop": 0.05, "h": 1e-3, "params": QUIET if "Plant" in name else {}}
    runs = {"pythonfmu": host(dict(job, fmu=str(fmus[name])), tmp_path)["rows"]}
    if name in native_fmus:
        runs["native"] = task_simulate_one_twice(dict(job, fmu=str(native_fmus[name])))["rows"]
    for kind, (a, b) in runs.items():
        assert np.isfinite(a).all() and np.array_equal(a, b), kind
    if len(runs) == 2:
        np.testing.assert_allclose(runs["native"][0], runs["pythonfmu"][0], rtol=1e-12, atol=1e-300)


# -- a host with nothing but fmpy ----------------------------------------------------------------
_FMPY_ONLY = """
import json, sys
import numpy as np
from fmpy import simulate_fmu
out = {}
for path, params in json.loads(sys.argv[1]):
    r = simulate_fmu(path, stop_time=0.02, output_interval=1e-3, start_values=params)
    out[path] = np.array([r[n] for n in r.dtype.names]).T.tolist()
mods = sorted(m for m in sys.modules if m.split('.')[0] in ('scipy', 'casadi', 'softfmu', 'pythonfmu'))
print(json.dumps({"rows": out, "modules": mods}))
"""


@pytest.fixture(scope="session")
def fmpy_only_python(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A venv holding only ``pip install fmpy`` (and what fmpy needs), once per session."""
    venv = tmp_path_factory.mktemp("fmpy_only") / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    py = venv / "bin" / "python"
    subprocess.run([str(py), "-m", "pip", "install", "--quiet", "fmpy"], check=True, capture_output=True)
    return py


@pytest.mark.slow
def test_native_fmus_run_in_a_venv_with_only_fmpy(
    fmpy_only_python: Path, native_fmus: dict[str, Path]
) -> None:
    have = subprocess.run(
        [
            str(fmpy_only_python),
            "-c",
            "import importlib.util as u; print([m for m in "
            "('scipy', 'casadi', 'softfmu', 'pythonfmu') if u.find_spec(m)])",
        ],
        capture_output=True,
        text=True,
        check=True,
        cwd=fmpy_only_python.parent,  # not the checkout (softfmu importable from there)
    )
    assert have.stdout.strip() == "[]"
    jobs = [[str(p), QUIET if name.startswith("Plant") else {}] for name, p in native_fmus.items()]
    proc = subprocess.run(
        [str(fmpy_only_python), "-c", _FMPY_ONLY, json.dumps(jobs)],
        capture_output=True,
        text=True,
        cwd=fmpy_only_python.parent,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    res = json.loads(proc.stdout.strip().splitlines()[-1])
    assert res["modules"] == []
    for path, params in jobs:
        here = task_simulate_one_twice({"fmu": path, "stop": 0.02, "h": 1e-3, "params": params})["rows"][0]
        assert res["rows"][path] == here, path
