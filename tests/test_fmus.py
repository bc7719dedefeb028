"""The FMUs: valid, equal to the library they wrap, robust, in fmpy, libcosim and ECOS.

Every FMU is built once per session (``fmus`` fixture) into a temporary folder.  Instances run
in subprocesses (``tests/fmu_host.py``): a pythonfmu FMU can break the process that
instantiates it (docs/fmus.md), and the host then is a process of its own as in practice.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from lxml import etree

from softfmu import (
    LQR,
    MODELS,
    ActuationInverse,
    BuildError,
    ComputedTorque,
    Disturbance,
    FmuSpec,
    IntegratorSettings,
    Model,
    Noise,
    PDPlus,
    Plant,
    Reference,
    ReferenceChannel,
    SlotineLi,
    default_specs,
    simulate,
)
from softfmu.fmu.build import model_description
from softfmu.fmu.controllers import ScipyLQR
from softfmu.fmu.env import host_env, host_env_lines
from softfmu.fmu.spec import fmu_table
from softfmu.runtime.bundle import BundledKernelSet, write_bundle
from softfmu.runtime.cache import KernelSet
from softfmu.runtime.noise import NormalGenerator

from . import importers as imp
from .conftest import run_ecos_cli, run_host

HOST = Path(__file__).with_name("fmu_host.py")
ROOT = Path(__file__).resolve().parent.parent


# the session fixtures ``specs`` and ``fmus`` (every FMU built once) are in conftest.py


def host(job: dict[str, Any], tmp_path: Path, env: dict[str, str] | None = None) -> dict[str, Any]:
    """Run a job of tests/fmu_host.py in a fresh Python process; its JSON result."""
    return run_host(HOST, job, tmp_path, 600, env)


def values(spec: FmuSpec, name: str) -> np.ndarray:
    return np.array(spec.group(name).start, dtype=float)


def named(name: str, v: Any) -> dict[str, float]:
    return {f"{name}[{k + 1}]": float(x) for k, x in enumerate(np.atleast_1d(v))}


def model_of(spec: FmuSpec) -> Model:
    cls = MODELS[spec.model]
    return cls(cls.Params(**{f.name: values(spec, f.name) for f in cls.Params.FIELDS}))


# -- structure --------------------------------------------------------------------------------
@pytest.mark.parametrize("which", imp.TIERS)  # one FMU of each role here, the others in the integration tier
def test_every_fmu_validates(fmus: dict[str, Path], which: str) -> None:
    import fmpy
    from fmpy import validation

    xsd = Path(fmpy.__file__).parent / "schema" / "fmi2" / "fmi2ModelDescription.xsd"
    schema = etree.XMLSchema(etree.parse(str(xsd)))
    for path in imp.tier(list(fmus.values()), which):
        name = path.stem
        assert validation.validate_fmu(str(path)) == [], name
        with zipfile.ZipFile(path) as z:
            doc = etree.fromstring(z.read("modelDescription.xml"))
            names = z.namelist()
        assert schema.validate(doc), (name, schema.error_log)
        assert f"binaries/linux64/{name}.so" in names
        assert not any(n.startswith("binaries/win64") for n in names)
        units = {u.get("name") for u in doc.iter("Unit")}
        assert all(r.get("unit") in units for r in doc.iter("Real") if r.get("unit"))


def test_unique_module_and_package_names(fmus: dict[str, Path]) -> None:
    seen: set[str] = set()
    for path in fmus.values():
        with zipfile.ZipFile(path) as z:
            module = z.read("resources/slavemodule.txt").decode().strip()
            pkgs = {n.split("/")[1] for n in z.namelist() if n.startswith("resources/softfmu_")}
            meta = json.loads(z.read(f"resources/{next(iter(pkgs))}/fmu.json"))
        assert len(pkgs) == 1 and module not in seen and not (pkgs & seen)
        seen |= {module, *pkgs}
        assert meta["identifier"] == path.stem


def test_every_fmu_ships_the_runtime_library(fmus: dict[str, Path], tmp_path: Path) -> None:
    """Each FMU's package holds the runtime library (noise, damped inverse, LQR gain) next to
    driver.py; with it the bundled NormalGenerator runs C, without it the Python mirror, and
    both draw the library's numbers bit for bit (the mirror fallback of docs/numerics.md)."""
    import ctypes

    ref_pkg = ""
    for name, path in fmus.items():
        with zipfile.ZipFile(path) as z:
            pkg = next(n.split("/")[1] for n in z.namelist() if n.startswith("resources/softfmu_"))
            assert f"resources/{pkg}/runtime/advance.so" in z.namelist(), name
            if not ref_pkg and name.startswith("Reference_"):
                z.extractall(tmp_path / "fmu")
                ref_pkg = pkg
    res = tmp_path / "fmu" / "resources"
    lib = ctypes.CDLL(str(res / ref_pkg / "runtime" / "advance.so"))
    for fn in ("sf_rng_normals", "sf_actuation_solve", "sf_dlqr_gain", "softfmu_advance"):
        assert hasattr(lib, fn), fn
    want = NormalGenerator(11).normals(9).tolist()
    code = (
        f"import json; from {ref_pkg}.runtime.noise import NormalGenerator as N; g = N(11); "
        "print(json.dumps([g.native, g.normals(9).tolist()]))"
    )
    env = {k: v for k, v in os.environ.items() if k != "SOFTFMU_BACKEND"}
    for present in (True, False):
        if not present:
            (res / ref_pkg / "runtime" / "advance.so").unlink()
        out = subprocess.run(
            [sys.executable, "-c", code], cwd=res, env=env, capture_output=True, text=True, check=True
        )
        native, got = json.loads(out.stdout.strip().splitlines()[-1])
        assert native is present and got == want


def test_readmes_list_every_fmu(fmus: dict[str, Path], specs: dict[str, FmuSpec]) -> None:
    text = (next(iter(fmus.values())).parent / "README.md").read_text(encoding="utf-8")
    for s in specs.values():
        assert f"## {s.identifier}" in text
        for g in s.groups:
            assert f"`{g.names()[0] if g.scalar else g.name + '[1..' + str(g.size) + ']'}`" in text
    assert "numpy and scipy" in text
    # docs/fmus.md's FMU table is the generated one
    assert fmu_table(default_specs()) in (ROOT / "docs" / "fmus.md").read_text(encoding="utf-8")


def test_model_description_rewrite_keeps_values_exact(
    specs: dict[str, FmuSpec], fmus: dict[str, Path]
) -> None:
    s = specs["Plant_robot3d_n4"]
    with zipfile.ZipFile(fmus[s.identifier]) as z:
        doc = etree.fromstring(z.read("modelDescription.xml"))
    sv = {v.get("name"): v for v in doc.iter("ScalarVariable")}
    assert float(sv["inertia[1]"][0].get("start")) == values(s, "inertia")[0]
    assert sv["k[3]"][0].get("unit") == "N/m" and sv["k[1]"][0].get("unit") == "N.m/rad"
    assert len(doc.find("ModelStructure").find("InitialUnknowns")) == 4 * 12
    with pytest.raises(RuntimeError, match="variables"):
        model_description(etree.tostring(doc), specs["Plant_planar_n4"])


# -- kernels from a bundle ---------------------------------------------------------------------
def test_bundle_loader_c_and_fallback(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    ks = KernelSet("pendulum_pcc", 1, "c")
    write_bundle(ks, ["step"], tmp_path / "b")
    c, vm = BundledKernelSet(tmp_path / "b"), BundledKernelSet(tmp_path / "b", backend="casadi")
    x, u, p = (
        np.array([0.3, -0.2]),
        np.array([0.1, 0.0, 0.0]),
        MODELS["pendulum_pcc"].Params.uniform().vector(),
    )
    a, b = c["step"](x, u, p, [1e-3]), vm["step"](x, u, p, [1e-3])
    assert c.backends == {"step": "c"} and vm.backends == {"step": "casadi"}
    np.testing.assert_allclose(a[0], b[0], rtol=0, atol=1e-14)
    with pytest.raises(BuildError, match="not in the bundle"):
        c.library("dyn")
    # no loadable library and no casadi: a clear error, nothing compiled
    write_bundle(ks, ["step"], tmp_path / "bad")
    (tmp_path / "bad" / "step.so").unlink()  # a new file: the loaded library stays mapped
    (tmp_path / "bad" / "step.so").write_bytes(b"not a library")
    assert BundledKernelSet(tmp_path / "bad")["step"].backend == "casadi"  # the fallback
    monkeypatch.setitem(sys.modules, "casadi", None)
    with pytest.raises(BuildError, match="cannot be loaded.*casadi"):
        BundledKernelSet(tmp_path / "bad")["step"]


def test_bundle_ships_the_compiled_substep_loop(tmp_path: Path) -> None:
    """A bundle with ``step`` carries advance.so and its integrator runs the C loop; a bundle
    whose advance.so cannot be loaded (absent, or not a library) keeps the Python loop, with
    the same result."""
    ks = KernelSet("pendulum_pcc", 1, "c")
    write_bundle(ks, ["step"], tmp_path / "b")
    assert (tmp_path / "b" / "advance.so").is_file()
    params = MODELS["pendulum_pcc"].Params.uniform()
    x, u = np.array([0.3, -0.2]), np.array([0.1, 0.0, 0.0])
    results = []
    for damage in (None, "absent", "garbage"):
        folder = tmp_path / f"b_{damage}"
        write_bundle(ks, ["step"], folder)
        if damage is not None:
            (folder / "advance.so").unlink()
        if damage == "garbage":
            (folder / "advance.so").write_bytes(b"not a library")
        model = MODELS["pendulum_pcc"](params)
        model.kernels = BundledKernelSet(folder)
        integ = model.integrator()
        assert integ.native == (damage is None)
        results.append(integ.advance(x, u, 0.02))
    np.testing.assert_allclose(results[1], results[0], rtol=0, atol=1e-14)
    np.testing.assert_array_equal(results[2], results[1])


def test_scipy_lqr_equals_python_control() -> None:
    for kind, n in (("robot3d", 4), ("planar", 4), ("pendulum_pcc", 1)):
        cls = MODELS[kind]
        model = cls(cls.Params.uniform(n) if n > 1 else cls.Params.uniform(k=4.0))
        a, b = LQR(model, 2e-3, 2.0, 0.05, 0.5), ScipyLQR(model, 2e-3, 2.0, 0.05, 0.5)
        # the FMU's design is lqr.c's: it agrees with python-control to the DARE's conditioning
        # (the 3D design's python-control gain is the one 2e-7 off, tests/test_lqr.py)
        assert np.abs(b.K - a.K).max() < 1e-6 * np.abs(a.K).max()
        np.testing.assert_array_equal(b.u_star, a.u_star)


# -- FMU = library ------------------------------------------------------------------------------
def _plant_job(
    s: FmuSpec, rng: np.random.Generator, steps: int, h: float
) -> tuple[dict[str, Any], list[Any]]:
    model = model_of(s)
    params = {
        **named("m", values(s, "m") * rng.uniform(0.8, 1.2, values(s, "m").size)),
        **named("q0", values(s, "q0") + rng.normal(0, 0.05, model.nq)),
        **named("qd0", rng.normal(0, 0.1, model.nq)),
        "noise_q_std": 0.01,
        "noise_qd_std": 0.02,
        "noise_seed": 11,
        "dist_magnitude": 0.5,
        "dist_start": 3 * h,
        "integrator_rtol": 1e-7,
    }
    inputs = [
        {**named("tau", rng.normal(0, 0.2, model.nu)), **named("f_ext", rng.normal(0, 0.1, model.n_ext))}
        for _ in range(steps)
    ]
    return {"task": "run", "fmu": "", "params": params, "h": h, "inputs": inputs}, inputs


def _library_plant(s: FmuSpec, params: dict[str, Any]) -> Plant:
    cls = MODELS[s.model]
    vals = {g.name: values(s, g.name) for g in s.groups}
    for k, v in params.items():
        name, _, idx = k.partition("[")
        if idx:
            vals[name][int(idx[:-1]) - 1] = v
        else:
            vals[name] = np.array([v])
    model = cls(cls.Params(**{f.name: vals[f.name] for f in cls.Params.FIELDS}))
    return Plant(
        model,
        vals["q0"],
        vals["qd0"],
        Noise(float(vals["noise_q_std"][0]), float(vals["noise_qd_std"][0]), int(vals["noise_seed"][0])),
        Disturbance(
            float(vals["dist_magnitude"][0]), tuple(vals["dist_direction"]), float(vals["dist_start"][0])
        ),
        IntegratorSettings(
            rtol=float(vals["integrator_rtol"][0]),
            atol=float(vals["integrator_atol"][0]),
            h_init=float(vals["integrator_h_init"][0]) or None,
            h_max=float(vals["integrator_h_max"][0]) or None,
            h_min=float(vals["integrator_h_min"][0]),
            max_substeps=int(vals["integrator_max_substeps"][0]),
            velocity_error=("absolute", "position")[int(vals["integrator_velocity_error"][0])],
        ),
    )


def _library_plant_rows(s: FmuSpec, params: dict[str, Any], inputs: list[Any], h: float) -> np.ndarray:
    """The library plant's outputs (q, q̇, q_true, q̇_true) at t = 0 and after each step of a
    plant job's inputs, the rows a plant FMU's run records."""
    plant = _library_plant(s, params)
    rows = [np.r_[plant.q, plant.qd, plant.q_true, plant.qd_true]]
    for k, inp in enumerate(inputs):
        plant.t = k * h
        tau = np.array([v for key, v in inp.items() if key.startswith("tau")])
        f_ext = np.array([v for key, v in inp.items() if key.startswith("f_ext")])
        plant.step(h, tau, f_ext)
        rows.append(np.r_[plant.q, plant.qd, plant.q_true, plant.qd_true])
    return np.array(rows)


@pytest.mark.parametrize(
    "name", ["Plant_robot3d_n4", "Plant_planar_n4", "Plant_pendulum_pcc", "Plant_pendulum_affine"]
)
def test_plant_fmu_equals_library_plant(
    name: str, fmus: dict[str, Path], specs: dict[str, FmuSpec], tmp_path: Path
) -> None:
    s, h, steps = specs[name], 1e-3, 25
    job, inputs = _plant_job(s, np.random.default_rng(5), steps, h)
    job["fmu"] = str(fmus[name])
    res = host(job, tmp_path)
    assert res["status"] == ["ok"] * steps
    rows = _library_plant_rows(s, job["params"], inputs, h)
    np.testing.assert_allclose(np.array(res["rows"]), rows, rtol=0, atol=1e-12)
    assert np.abs(rows[-1] - rows[0]).max() > 1e-4  # it moved


def _library_controller(s: FmuSpec) -> Any:
    model = model_of(s)
    act = ActuationInverse() if s.controller != "lqr" else None
    if s.controller == "slotine_li":
        return SlotineLi(
            model,
            values(s, "Lambda"),
            values(s, "Kd"),
            values(s, "K_pi"),
            values(s, "pi_hat0"),
            act,
            s.variant,
        )
    if s.controller == "pd_plus":
        return PDPlus(model, values(s, "Lambda"), values(s, "Kd"), act)
    if s.controller == "computed_torque":
        return ComputedTorque(model, values(s, "Kp"), values(s, "Kv"), act)
    # the FMU's design is ScipyLQR's (lqr.c); its agreement with python-control's LQR, to the
    # Riccati equation's conditioning, is tests/test_lqr.py's and test_scipy_lqr_equals_python_control's
    h = float(values(s, "h")[0])
    return ScipyLQR(model, h, values(s, "Q_q"), values(s, "Q_qd"), values(s, "R"), values(s, "q_star"))


def _controller_jobs(
    specs: dict[str, FmuSpec], fmus: dict[str, Path], h: float, steps: int
) -> tuple[list[str], list[dict[str, Any]], list[np.ndarray]]:
    """Every controller FMU's run job (random inputs every step, seed 3) and the library
    controller's rows of it (τ, e and, for Slotine–Li and PD+, π̂): names, jobs, expected rows."""
    rng = np.random.default_rng(3)
    names = [n for n, s in specs.items() if s.role == "controller"]
    jobs, expected = [], []
    for name in names:
        s = specs[name]
        c = _library_controller(s)
        inputs, rows = [], [np.r_[np.zeros(c.nu), np.zeros(c.nq), c.pi_hat]]
        for _ in range(steps):
            sig = {key: rng.normal(0, 0.1, c.nq) for key in ("q", "qd", "q_d", "qd_d", "qdd_d")}
            inputs.append({k: v for key, vec in sig.items() for k, v in named(key, vec).items()})
            out = c.step(*sig.values(), h)
            rows.append(np.r_[out.tau, out.e, c.pi_hat])
        outs = [*s.group("tau").names(), *s.group("e").names()]
        if c.n_pi and s.controller in ("slotine_li", "pd_plus"):
            outs += s.group("pi_hat").names()
        jobs.append({"task": "run", "fmu": str(fmus[name]), "h": h, "inputs": inputs, "outputs": outs})
        expected.append(np.array(rows)[:, : len(outs)])
    return names, jobs, expected


def test_controller_fmus_equal_library_controllers(
    fmus: dict[str, Path], specs: dict[str, FmuSpec], tmp_path: Path
) -> None:
    h, steps = 1e-3, 8
    names, jobs, expected = _controller_jobs(specs, fmus, h, steps)
    res = host({"task": "runs", "jobs": jobs}, tmp_path)["results"]
    for name, r, e in zip(names, res, expected, strict=True):
        assert r["status"] == ["ok"] * steps, (name, r["messages"])
        np.testing.assert_allclose(
            np.array(r["rows"]), e, rtol=0, atol=1e-12 * max(1.0, np.abs(e).max()), err_msg=name
        )
        assert np.abs(e).max() > 0, name


def test_reference_fmu_equals_library(
    fmus: dict[str, Path], specs: dict[str, FmuSpec], tmp_path: Path
) -> None:
    s = specs["Reference_planar_n4"]
    params = {
        **named("kind", [0, 1, 2, 1]),
        **named("amplitude", [0.0, 0.3, 0.5, 0.1]),
        **named("omega", [1.0, 2.0, 1.0, 7.0]),
        **named("phase", [0.0, 0.4, 0.0, 1.0]),
        **named("offset", [0.2, 0.1, -0.1, 0.0]),
        **named("start", [0.0, 0.0, 0.002, 0.0]),
        **named("duration", [1.0, 1.0, 0.01, 1.0]),
    }
    h, steps = 1e-3, 15
    outs = [n for g in ("q_d", "qd_d", "qdd_d") for n in s.group(g).names()]
    params.update(named("f_ext_const", np.arange(1.0, 9.0)))
    res = host(
        {
            "task": "run",
            "fmu": str(fmus[s.identifier]),
            "params": params,
            "h": h,
            "inputs": [{}] * steps,
            "outputs": outs + s.group("f_ext").names(),
        },
        tmp_path,
    )
    kinds = ("constant", "sine", "smooth_step")
    ref = Reference(
        [
            ReferenceChannel(
                kinds[int(params[f"kind[{j}]"])],
                *(
                    params[f"{k}[{j}]"]
                    for k in ("amplitude", "omega", "phase", "offset", "start", "duration")
                ),
            )
            for j in range(1, 5)
        ]
    )
    rows = [np.concatenate([*ref.sample(k * h), np.arange(1.0, 9.0)]) for k in range(steps + 1)]
    np.testing.assert_allclose(np.array(res["rows"]), np.array(rows), rtol=0, atol=1e-12)


# -- robustness -------------------------------------------------------------------------------------
BAD = [
    ("m[2]", -1.0, "Segment 2: m must be > 0 kg, got -1"),
    ("L0[1]", 0.0, "Segment 1: L0 must be > 0 m, got 0"),
    ("k[3]", -2.0, "Coordinate 3 (segment 1, δL): k must be >= 0"),
    ("beta[1]", -0.5, "beta must be >= 0"),
    ("inertia[4]", -0.01, "Segment 4: inertia must be >= 0"),
    ("noise_q_std", -0.1, "q_std must be >= 0, got -0.1"),
    ("noise_qd_std", -3.0, "qd_std must be >= 0, got -3.0"),
]


def test_bad_parameters_and_inputs_give_error_status(fmus: dict[str, Path], tmp_path: Path) -> None:
    plant, good = str(fmus["Plant_robot3d_n4"]), str(fmus["Plant_pendulum_pcc"])
    jobs = []
    for name, value, _ in BAD:
        jobs.append({"task": "run", "fmu": plant, "params": {name: value}, "h": 1e-3, "inputs": [{}, {}]})
        jobs.append({"task": "run", "fmu": good, "h": 1e-3, "inputs": [{}] * 3})  # later instances work
    nan = float("nan")
    jobs.append({"task": "run", "fmu": good, "h": 1e-3, "inputs": [{}, {"tau[1]": nan}, {"tau[1]": 0.0}]})
    jobs.append({"task": "run", "fmu": good, "h": 1e-3, "inputs": [{"f_ext[2]": float("inf")}]})
    big = {"tau[3]": -1e6, "tau[6]": -1e6}  # pulls segments 1, 2 through zero length: diverges
    jobs.append({"task": "run", "fmu": plant, "h": 1e-2, "inputs": [big] * 3})
    ctrl = str(fmus["SlotineLi_pendulum_pcc"])
    jobs.append({"task": "run", "fmu": ctrl, "h": 1e-3, "inputs": [{"qd_d[1]": nan}, {"qd_d[1]": 0.0}]})
    jobs.append(
        {
            "task": "run",
            "fmu": str(fmus["Reference_pendulum_pcc"]),
            "params": {"kind[1]": 7},
            "h": 1e-3,
            "inputs": [{}],
        }
    )
    jobs.append({"task": "run", "fmu": good, "h": 1e-3, "inputs": [{}] * 3})
    res = host({"task": "runs", "jobs": jobs}, tmp_path)["results"]
    for i, (name, _value, text) in enumerate(BAD):
        bad, ok = res[2 * i], res[2 * i + 1]
        assert bad["status"] == ["discard", "discard"], name
        errors = [m for s, m in bad["messages"] if s == "error"]
        assert errors and all(text in m for m in errors), (name, bad["messages"])
        assert all(np.isnan(v) for v in bad["rows"][0])  # outputs say "no value"
        assert ok["status"] == ["ok"] * 3 and np.isfinite(ok["rows"]).all()
    r = res[2 * len(BAD)]
    assert r["status"] == ["ok", "discard", "ok"]
    assert any(s == "error" and "tau[1] is not finite (nan)" in m for s, m in r["messages"])
    r = res[2 * len(BAD) + 1]
    assert r["status"] == ["discard"] and any("f_ext[2] is not finite (inf)" in m for _, m in r["messages"])
    r = res[2 * len(BAD) + 2]
    assert "discard" in r["status"] and any(
        "δL must be > −L0" in m or "substep" in m for _, m in r["messages"]
    )
    r = res[2 * len(BAD) + 3]
    assert r["status"] == ["discard", "ok"] and any(
        "qd_d[1] is not finite (nan)" in m for _, m in r["messages"]
    )
    r = res[2 * len(BAD) + 4]
    assert r["status"] == ["discard"] and any(
        "kind[1] must be one of" in m and "got 7" in m for _, m in r["messages"]
    )
    assert res[-1]["status"] == ["ok"] * 3


def test_state_rollback_reproduces_the_run(
    fmus: dict[str, Path], specs: dict[str, FmuSpec], tmp_path: Path
) -> None:
    rng = np.random.default_rng(9)
    s = specs["Plant_robot3d_n4"]
    job, inputs = _plant_job(s, rng, 12, 1e-3)
    for name, params in (("Plant_robot3d_n4", job["params"]), ("SlotineLi_robot3d_n4", {})):
        if name.startswith("SlotineLi"):
            inputs = [
                {
                    k: v
                    for key in ("q", "qd", "q_d", "qd_d", "qdd_d")
                    for k, v in named(key, rng.normal(0, 0.1, 12)).items()
                }
                for _ in range(12)
            ]
        res = host(
            {
                "task": "state",
                "fmu": str(fmus[name]),
                "params": params,
                "h": 1e-3,
                "n1": 5,
                "n2": 7,
                "inputs": inputs,
            },
            tmp_path,
        )
        first = np.array(res["first"])
        assert np.array_equal(first, np.array(res["again"])), name
        assert np.array_equal(first, np.array(res["restored"])), name
        assert np.abs(first[-1] - first[0]).max() > 0


def test_two_variants_and_many_instances_in_one_process(
    fmus: dict[str, Path], specs: dict[str, FmuSpec], tmp_path: Path
) -> None:
    # robot3d n = 4 and n = 2, and both pendulums, alternating in one process
    jobs, expected = [], []
    for name in ("Plant_robot3d_n4", "Plant_robot3d_n2", "Plant_pendulum_pcc", "Plant_pendulum_affine") * 2:
        s = specs[name]
        plant = _library_plant(s, {})
        for k in range(5):
            plant.t = k * 1e-3
            plant.step(1e-3)
        jobs.append(
            {
                "task": "run",
                "fmu": str(fmus[name]),
                "h": 1e-3,
                "inputs": [{}] * 5,
                "outputs": s.group("q_true").names(),
            }
        )
        expected.append(plant.q_true)
    res = host({"task": "runs", "jobs": jobs}, tmp_path)["results"]
    for r, e in zip(res, expected, strict=True):
        np.testing.assert_allclose(r["rows"][-1], e, rtol=0, atol=1e-12)
    s = specs["Plant_pendulum_pcc"]
    m = host(
        {
            "task": "many",
            "fmu": str(fmus[s.identifier]),
            "count": 40,
            "cycles": 60,
            "steps": 3,
            "h": 1e-3,
            "param": "q0[1]",
            "values": [0.1, 0.2, 0.3],
            "output": "q_true[1]",
        },
        tmp_path,
    )
    want = {}
    for v in (0.1, 0.2, 0.3):
        p = _library_plant(s, {"q0[1]": v})
        for _ in range(3):
            p.step(1e-3)
        want[v] = float(p.q_true[0])
    assert m["alive"] == [want[(0.1, 0.2, 0.3)[i % 3]] for i in range(40)]
    assert m["cycles"] == [want[(0.1, 0.2, 0.3)[i % 3]] for i in range(60)]


@pytest.mark.parametrize("which", imp.TIERS)  # one FMU of each role here, the others in the integration tier
def test_fmus_need_only_numpy_and_scipy(which: str, fmus: dict[str, Path], tmp_path: Path) -> None:
    paths = imp.tier(list(fmus.values()), which)
    jobs = [{"task": "run", "fmu": str(p), "h": 1e-3, "inputs": [{}] * 2} for p in paths]
    res = host(
        {"task": "runs", "jobs": jobs, "block": ["casadi", "control", "softfmu", "matplotlib"]}, tmp_path
    )
    assert paths and len(res["results"]) == len(paths)
    for p, r in zip(paths, res["results"], strict=True):
        assert r["status"] == ["ok", "ok"], (p, r["messages"])
        assert not any("'casadi'" in m for _, m in r["messages"])


# -- three engines ----------------------------------------------------------------------------------
def _loop(specs: dict[str, FmuSpec], fmus: dict[str, Path], kind: str) -> dict[str, Any]:
    suffix = {"robot3d": "robot3d_n4", "planar": "planar_n4", "pendulum_pcc": "pendulum_pcc"}[kind]
    plant, ctrl, ref = specs[f"Plant_{suffix}"], specs[f"SlotineLi_{suffix}"], specs[f"Reference_{suffix}"]
    nq = len(ctrl.group("q").names())
    conns = []
    for k in range(1, nq + 1):
        conns += [
            ["plant", f"q[{k}]", "controller", f"q[{k}]"],
            ["plant", f"qd[{k}]", "controller", f"qd[{k}]"],
        ]
        conns += [["reference", f"{v}[{k}]", "controller", f"{v}[{k}]"] for v in ("q_d", "qd_d", "qdd_d")]
    conns += [
        ["controller", f"tau[{k}]", "plant", f"tau[{k}]"]
        for k in range(1, len(ctrl.group("tau").names()) + 1)
    ]
    record = [["plant", n] for n in plant.group("q_true").names()] + [
        ["controller", n] for n in ctrl.group("tau").names()
    ]
    record += [["controller", n] for n in ctrl.group("pi_hat").names()]
    return {
        "fmus": {
            "plant": str(fmus[plant.identifier]),
            "controller": str(fmus[ctrl.identifier]),
            "reference": str(fmus[ref.identifier]),
        },
        "params": {"plant": {"noise_q_std": 0.01, "noise_seed": 4}},
        "connections": conns,
        "record": record,
        "specs": (plant, ctrl, ref),
    }


def test_closed_loop_in_fmpy_libcosim_ecos_equals_library(
    fmus: dict[str, Path], specs: dict[str, FmuSpec], tmp_path: Path
) -> None:
    h, steps = 5e-3, 60
    loop = _loop(specs, fmus, "robot3d")
    plant_s, ctrl_s, ref_s = loop.pop("specs")
    job = {**loop, "h": h, "steps": steps}
    fm = np.array(host({**job, "task": "closed_loop"}, tmp_path)["rows"])
    lc = np.array(host({**job, "task": "libcosim"}, tmp_path)["values"])
    ec = np.array(host({**job, "task": "ecos"}, tmp_path)["values"])
    # the library's co-simulation-exact loop
    plant = _library_plant(plant_s, {"noise_q_std": 0.01, "noise_seed": 4})
    ctrl = _library_controller(ctrl_s)
    g = {n: values(ref_s, n) for n in ("kind", "amplitude", "omega", "phase", "offset", "start", "duration")}
    kinds = ("constant", "sine", "smooth_step")
    ref = Reference(
        [ReferenceChannel(kinds[int(g["kind"][j])], *(g[k][j] for k in list(g)[1:])) for j in range(12)]
    )
    res = simulate(plant, ctrl, ref, h, steps * h)
    lib = np.column_stack([res["plant.q_true"], res["controller.tau"], res["controller.pi_hat"]])
    scale = np.abs(lib).max(axis=0) + 1.0
    assert np.abs((fm - lib) / scale).max() < 1e-12
    assert np.abs((lc - lib[-1]) / scale).max() < 1e-12
    assert np.abs((ec - lib[-1]) / scale).max() < 1e-12
    assert np.abs(lib[-1, 12:24]).max() > 1e-3 and np.abs(lib[-1, 24:]).max() > 0


@pytest.mark.parametrize("which", imp.TIERS)  # one FMU of each role here, the others in the integration tier
def test_every_fmu_runs_alike_in_fmpy_libcosim_ecos(
    fmus: dict[str, Path], specs: dict[str, FmuSpec], tmp_path: Path, which: str
) -> None:
    h, steps = 1e-3, 10
    runs = []
    for path in imp.tier(list(fmus.values()), which):
        name = path.stem
        s = specs[name]
        inputs = {
            n: 0.05 * (k % 3 + 1) for g in s.groups if g.causality == "input" for k, n in enumerate(g.names())
        }
        outs = [n for g in s.groups if g.causality == "output" for n in g.names()]
        runs.append((name, path, inputs, outs))
    fm = host(
        {
            "task": "runs",
            "jobs": [
                {"task": "run", "fmu": str(p), "params": i, "h": h, "inputs": [{}] * steps, "outputs": o}
                for _, p, i, o in runs
            ],
        },
        tmp_path,
    )["results"]
    one = {"fmus": {}, "params": {}, "record": [], "h": h, "steps": steps}
    for name, path, inputs, outs in runs:
        one["fmus"][name] = str(path)
        one["params"][name] = inputs
        one["record"] += [[name, o] for o in outs]
    lc = host({**one, "task": "libcosim"}, tmp_path)["values"]
    ec = host({**one, "task": "ecos"}, tmp_path)["values"]
    got = [v for r in fm for v in r["rows"][-1]]
    assert len(got) == len(lc) == len(ec)
    np.testing.assert_allclose(lc, got, rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(ec, got, rtol=1e-12, atol=1e-13)
    assert all(r["status"] == ["ok"] * steps for r in fm)


# -- C hosts ------------------------------------------------------------------------------------------
def test_env_lines_name_an_existing_libpython() -> None:
    env = host_env()
    lib = env["LD_PRELOAD"]
    assert Path(lib).exists() and "libpython3" in Path(lib).name
    assert Path(env["PYTHONHOME"], "lib").exists()
    assert sys.prefix in env["PATH"].split(os.pathsep)[0]
    lines = host_env_lines()
    assert any(ln.startswith("export LD_PRELOAD=") for ln in lines)


def test_ecos_command_line_runs_an_fmu_with_the_env_lines(fmus: dict[str, Path], tmp_path: Path) -> None:
    fmu = fmus["Plant_robot3d_n4"]  # starts away from equilibrium
    args = ["simulate", "--path", str(fmu), "--stopTime", "0.05", "--stepSize", "0.001", "--noParallel"]
    proc = run_ecos_cli(args, tmp_path, tmp_path)
    csvs = list(tmp_path.rglob("*.csv"))
    assert csvs, proc.stdout
    rows = [ln.split(",") for ln in csvs[0].read_text(encoding="utf-8").splitlines() if ln.strip()]
    header = [c.strip() for c in rows[0]]
    col = next(i for i, c in enumerate(header) if "q_true[1]" in c)
    assert len(rows) >= 50 and abs(float(rows[-1][col]) - float(rows[1][col])) > 0
