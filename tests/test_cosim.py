"""The SSP systems and the co-simulation master: generated from the scenario data, valid, equal
to the library's closed loop, convergent in h, the same in libcosim and ECOS, the pendulum plant
swap, and clear errors for malformed input.

The FMUs are built once per session (``fmus`` in conftest.py) and the systems assembled from
them (``ssps``).  Everything that instantiates FMUs runs in a subprocess
(``tests/cosim_host.py``), as in tests/test_fmus.py.

Time labelling: row k of every engine holds the outputs after k steps, t_k = t0 + k h.  The
master computes t_k from k; libcosim counts integer nanoseconds and ECOS accumulates t in
floating point, so their doStep times (and with them the reference's sines) differ from k·h
in the last bits: the engines agree to ~1e-13 rather than bit for bit.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from lxml import etree

from softfmu import ClosedLoopResult, CosimResult, open_ssp
from softfmu.cosim.generate import SYSTEMS, generate, parameter_sets, stale_sources
from softfmu.cosim.ssp import NS, SSD_NAME, check, fmu_info, schema
from softfmu.scenarios import load

from .conftest import run_ecos_cli, run_host

HOST = Path(__file__).with_name("cosim_host.py")
ROOT = Path(__file__).resolve().parent.parent


# the session fixture ``ssps`` (every system built once) is in conftest.py


def host(job: dict[str, Any], tmp_path: Path) -> dict[str, Any]:
    """Run a job of tests/cosim_host.py in a fresh Python process; its JSON result."""
    return run_host(HOST, job, tmp_path, 900)


def master(tmp_path: Path, ssp: Path, **kw: Any) -> tuple[CosimResult, dict[str, Any]]:
    npz = tmp_path / f"m{len(list(tmp_path.glob('m*.npz')))}.npz"
    out = host({"task": "master", "ssp": str(ssp), "npz": str(npz), **kw}, tmp_path)
    z = np.load(npz)
    res = CosimResult(
        z["t"], [str(n) for n in z["names"]], z["data"], out["status"], out["message"], out["info"]
    )
    return res, out


def library(
    name: str, variants: tuple[str, ...] = (), scheme: str = "jacobi", **overrides: Any
) -> ClosedLoopResult:
    return load(name, variants, overrides).run(scheme)


def max_rel_error(res: CosimResult, lib: ClosedLoopResult, t_end: float = np.inf) -> float:
    """Largest |FMU − library| over the rows up to t_end, relative to each signal's range + 1."""
    rows = lib.t <= t_end
    err = 0.0
    for key, v in lib.signals.items():
        scale = np.abs(v).max() + 1.0
        err = max(err, float(np.abs(res[key][rows] - v[rows]).max() / scale))
    return err


# -- generation --------------------------------------------------------------------------------
def test_committed_ssp_sources_are_up_to_date() -> None:
    assert stale_sources(ROOT / "ssp") == [], "run `softfmu build` (or `softfmu build --sources-only`)"


def test_ssps_validate_against_the_schemas_and_their_fmus(ssps: Path) -> None:
    for s in SYSTEMS:
        folder = ssps / s.name
        ssd = etree.parse(str(folder / SSD_NAME))
        assert schema("ssd").validate(ssd), schema("ssd").error_log
        assert ssd.getroot().prefix == "ssd" and ssd.getroot().get("version") == "1.0"
        ssvs = sorted((folder / "resources").glob("*.ssv"))
        assert len(ssvs) == 3 * len(parameter_sets(s))
        for f in ssvs:
            doc = etree.parse(str(f))
            assert schema("ssv").validate(doc), (f, schema("ssv").error_log)
            assert doc.getroot().prefix == "ssv"
        for path in (folder, ssps / f"{s.name}.ssp"):
            with open_ssp(path) as system:
                assert system.warnings == []  # literal prefixes, version 1.0
                assert list(system.components) == ["controller", "plant", "reference"]
                fmus = {c.name: fmu_info(c.path, c.source) for c in system.components.values()}
                assert check(system, fmus) == []  # every input connected, names and types agree
                assert system.parameter_sets()[0] == "nominal"
                for c in system.components.values():  # every set binds every component, same name
                    assert [b.set_name for b in c.bindings] == list(parameter_sets(s))
                sc = load(s.scenario, s.variants)
                assert (system.step_size, system.stop_time) == (sc.h, sc.t_end)


def test_parameter_sets_are_the_scenario_objects_values(ssps: Path) -> None:
    """Values read back from the .ssv files equal what the Scenario objects compute: q0 from e0
    and the reference, K_π per column, the integrator settings (velocity_error included)."""
    for s in SYSTEMS:
        with open_ssp(ssps / s.name) as system:
            for set_name, variants in parameter_sets(s).items():
                sc = load(s.scenario, variants)
                vals = {
                    c.name: {p.name: p.value for b in c.bindings if b.set_name == set_name for p in b.values}
                    for c in system.components.values()
                }

                def vec(comp: str, name: str, vals: dict[str, dict[str, Any]] = vals) -> np.ndarray:
                    v = vals[comp]
                    return np.array(
                        [
                            v[k]
                            for k in sorted(
                                (k for k in v if k.startswith(name + "[")),
                                key=lambda k: int(k[len(name) + 1 : -1]),
                            )
                        ]
                    )

                pl, c, ref = sc.plant(), sc.controller(), sc.reference()
                np.testing.assert_array_equal(vec("plant", "q0"), pl.q_true)
                np.testing.assert_array_equal(vec("plant", "qd0"), pl.qd_true)
                np.testing.assert_array_equal(vec("plant", "k"), pl.model.params.k)
                np.testing.assert_array_equal(vec("controller", "K_pi"), c.K_pi)
                np.testing.assert_array_equal(vec("controller", "Kd"), c.Kd)
                np.testing.assert_array_equal(vec("controller", "Lambda"), c.Lambda)
                np.testing.assert_array_equal(
                    vec("reference", "amplitude"), [ch.amplitude for ch in ref.channels]
                )
                st = pl.integrator.settings
                assert vals["plant"]["integrator_rtol"] == st.rtol
                assert vals["plant"]["integrator_velocity_error"] == ("absolute", "position").index(
                    st.velocity_error
                )
                assert vals["plant"]["noise_seed"] == pl.noise.seed
    # the per-column K_π of the planar scenario is not uniform (relative to π's magnitude)
    assert len(set(load("planar").controller().K_pi)) > 3


def test_pendulum_systems_differ_only_in_the_plant(ssps: Path) -> None:
    a, b = (etree.parse(str(ssps / n / SSD_NAME)) for n in ("pendulum_affine", "pendulum_pcc"))
    comps = {
        n: {c.get("name"): c for c in t.iterfind("ssd:System/ssd:Elements/ssd:Component", NS)}
        for n, t in (("a", a), ("b", b))
    }
    for role in ("controller", "reference"):
        assert etree.tostring(comps["a"][role]) == etree.tostring(comps["b"][role])
        for f in (ssps / "pendulum_affine" / "resources").glob(f"{role}[._]*.ssv"):
            assert f.read_bytes() == (ssps / "pendulum_pcc" / "resources" / f.name).read_bytes()
    assert comps["a"]["plant"].get("source") == "resources/Plant_pendulum_affine.fmu"
    assert comps["b"]["plant"].get("source") == "resources/Plant_pendulum_pcc.fmu"

    def conns(t: Any) -> list[tuple[str, ...]]:
        return [tuple(c.attrib.values()) for c in t.iterfind("ssd:System/ssd:Connections/ssd:Connection", NS)]

    assert conns(a) == conns(b)  # the controller sees θ0 (q[1]) of either plant


# -- the master against the library ---------------------------------------------------------------
@pytest.mark.parametrize(
    ("stop", "steps"), [(2.0, 400), pytest.param(100.0, 20000, marks=pytest.mark.integration)]
)
def test_robot3d_through_fmus_equals_the_library(stop: float, steps: int, ssps: Path, tmp_path: Path) -> None:
    """Scenario 3 through the three FMUs, Jacobi (the default run: its first 2 s; the integration
    tier: all 100 s, 20 000 steps, the payload from 50 s), and Gauss–Seidel for up to 10 s
    (element order controller, plant, reference) = simulate() with the same sampling; measured
    max error relative to each signal's scale: ~3e-14."""
    csv = tmp_path / "robot3d.csv"
    res, out = master(tmp_path, ssps / "robot3d.ssp", csv=str(csv), stop_time=stop)
    assert res.status == "ok" and out["info"]["n_steps"] == steps and res.t[-1] == stop
    lib = library("robot3d", **{"experiment.stop": stop})
    np.testing.assert_array_equal(res.t, lib.t)
    assert max_rel_error(res, lib) < 1e-9
    # the CSV has the library's column names (and the plant's FMU-only columns are the same ones)
    header = csv.read_text(encoding="utf-8").split("\n", 1)[0].split(",")
    assert header == ["time", *res.names] and set(lib.columns()) <= set(header)
    back = CosimResult.from_csv(csv)
    np.testing.assert_array_equal(back.data, res.data)
    gs, _ = master(tmp_path, ssps / "robot3d", algorithm="gauss-seidel", stop_time=min(stop, 10.0))
    lib_gs = library("robot3d", scheme="gauss-seidel", **{"experiment.stop": min(stop, 10.0)})
    assert max_rel_error(gs, lib_gs) < 1e-9
    # and Jacobi is not Gauss–Seidel (one sample of delay)
    k = len(gs.t)
    assert np.abs(gs["controller.tau"] - res["controller.tau"][:k]).max() > 1e-3
    # another order: the reference before the controller, which then sees q_d one step ahead
    other, _ = master(
        tmp_path,
        ssps / "robot3d",
        algorithm="gauss-seidel",
        stop_time=0.5,
        order=["reference", "controller", "plant"],
    )
    assert other.status == "ok" and np.abs(other["controller.e"][1:] - gs["controller.e"][1:101]).max() > 1e-6


def test_results_converge_as_h_shrinks(ssps: Path, tmp_path: Path) -> None:
    """Scenario 3 without noise, 2 s, h = 4, 2, 1, 0.5 ms: the differences between successive
    halvings shrink by 2.01 (first order: the sampled, one-step-delayed loop); measured
    ‖q(4 ms) − q(2 ms)‖∞ = 4.0e-3, then 2.0e-3, 9.8e-4."""
    hs = (0.004, 0.002, 0.001, 0.0005)
    jobs = [
        {
            "task": "master",
            "ssp": str(ssps / "robot3d"),
            "npz": str(tmp_path / f"h{i}.npz"),
            "step_size": h,
            "stop_time": 2.0,
            "overrides": {"plant.noise_q_std": 0.0},
            "record": ["plant.q_true"],
        }
        for i, h in enumerate(hs)
    ]
    out = host({"task": "masters", "jobs": jobs}, tmp_path)["results"]
    assert all(r["status"] == "ok" for r in out)
    xs = {}
    for i, h in enumerate(hs):
        z = np.load(tmp_path / f"h{i}.npz")
        xs[h] = np.array([z["data"][int(round(t / h))] for t in (0.5, 1.0, 1.5, 2.0)])
    d = [np.abs(xs[h] - xs[h / 2]).max() for h in hs[:-1]]
    ratios = [d[i] / d[i + 1] for i in range(len(d) - 1)]
    assert d[-1] < 2e-3 and all(1.8 < r < 2.2 for r in ratios), (d, ratios)


def test_pendulum_swap_runs_both_plants_from_one_controller(ssps: Path, tmp_path: Path) -> None:
    """The same controller and reference with the affine and the PCC plant, each = the library
    (20 s, 1000 steps)."""
    for name, variants in (("pendulum_affine", ()), ("pendulum_pcc", ("pcc",))):
        res, out = master(tmp_path, ssps / f"{name}.ssp", stop_time=20.0)
        assert res.status == "ok", res.message
        lib = library("pendulum", variants, **{"experiment.stop": 20.0})
        assert max_rel_error(res, lib) < 1e-9, name
        assert res["plant.q_true"].shape[1] == (2 if name == "pendulum_affine" else 1)
        assert out["info"]["scenario_variants"] == list(variants)


def test_parameter_sets_select_the_variant(ssps: Path, tmp_path: Path) -> None:
    """planar 'high' = load('planar', ['high']); a system-level binding (inline, with a prefix)
    overrides the component-level set; --set style overrides go last."""
    res, out = master(tmp_path, ssps / "planar", parameter_set="high", stop_time=2.0)
    assert out["parameters"]["controller"]["Lambda[1]"] == 5.0
    assert max_rel_error(res, library("planar", ("high",), **{"experiment.stop": 2.0})) < 1e-9
    folder = tmp_path / "planar_sys"
    shutil.copytree(ssps / "planar", folder)
    ssd = folder / SSD_NAME
    text = ssd.read_text(encoding="utf-8")
    inline = (
        '<ssd:ParameterBindings><ssd:ParameterBinding prefix="plant."><ssd:ParameterValues>'
        '<ssv:ParameterSet version="1.0" name="high"><ssv:Parameters>'
        '<ssv:Parameter name="noise_q_std"><ssv:Real value="0.0"/></ssv:Parameter>'
        '<ssv:Parameter name="m[2]"><ssv:Real value="0.02"/></ssv:Parameter>'
        "</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding>"
        "</ssd:ParameterBindings>"
    )
    text = text.replace("    <ssd:Elements>\n", inline + "\n    <ssd:Elements>\n", 1)
    ssd.write_text(text, encoding="utf-8")
    res, out = master(tmp_path, folder, parameter_set="high", stop_time=0.2, overrides={"plant.m[2]": 0.03})
    p = out["parameters"]["plant"]
    assert (
        p["noise_q_std"] == 0.0 and p["m[2]"] == 0.03 and out["parameters"]["controller"]["Lambda[1]"] == 5.0
    )
    _, out = master(tmp_path, folder, parameter_set="nominal", stop_time=0.2)
    assert out["parameters"]["plant"]["noise_q_std"] == 0.032  # the system binding is of set 'high'


def test_robot3d_paper_set_through_fmus_equals_the_library(ssps: Path, tmp_path: Path) -> None:
    """Set ``paper`` (the paper's gains, 0.25 ms): its step and, with ``algorithm=None`` (what
    ``softfmu run`` passes), Gauss–Seidel come from the set's annotation; 0.1 s (400 steps) = the
    library's run with every row recorded."""
    res, out = master(tmp_path, ssps / "robot3d.ssp", parameter_set="paper", stop_time=0.1, algorithm=None)
    assert res.status == "ok" and out["info"]["n_steps"] == 400 and out["info"]["algorithm"] == "gauss-seidel"
    lib = library(
        "robot3d", ("paper",), "gauss-seidel", **{"experiment.stop": 0.1, "experiment.record_every": 1}
    )
    np.testing.assert_array_equal(res.t, lib.t)
    assert max_rel_error(res, lib) < 1e-9


def test_a_discarded_step_ends_the_run_like_the_library(ssps: Path, tmp_path: Path) -> None:
    """robot3d with point masses diverges (docs/model.md §3): the plant FMU discards the step, the
    run ends with status "diverged", the rows up to the last good point (= the library's) and
    the plant's reason; the instances are freed and a next run in the same process works."""
    lib = library("robot3d", ("point_mass",), **{"experiment.stop": 5.0})
    assert lib.status == "diverged"
    jobs = [
        {
            "task": "master",
            "ssp": str(ssps / "robot3d"),
            "parameter_set": "point_mass",
            "stop_time": 5.0,
            "npz": str(tmp_path / "d.npz"),
        },
        {
            "task": "master",
            "ssp": str(ssps / "pendulum_pcc.ssp"),
            "stop_time": 0.5,
            "npz": str(tmp_path / "p.npz"),
        },
    ]
    bad, good = host({"task": "masters", "jobs": jobs}, tmp_path)["results"]
    z = np.load(tmp_path / "d.npz")
    res = CosimResult(z["t"], [str(n) for n in z["names"]], z["data"], bad["status"], bad["message"])
    assert res.status == "diverged" and "plant: Plant_robot3d_n4: step at t = " in res.message
    np.testing.assert_array_equal(res.t, lib.t)
    # the library's rows: to rounding until the blow-up, which amplifies the reference FMU's
    # 1e-14 in q_d (see the scenario 3 equality test) tenfold every 5 ms: 1e-18 at 0.1 s,
    # 1e-13 at 0.2 s, 3e-12 at 0.3 s, 1e-9 in the last row (0.325 s)
    assert max_rel_error(res, lib, 0.3) < 1e-10
    assert max_rel_error(res, lib) < 1e-7
    assert good["status"] == "ok"


# -- other engines --------------------------------------------------------------------------------
def _record(res: CosimResult) -> list[list[str]]:
    return [n.split(".", 1) for n in res.names if n.startswith(("plant.q_true", "controller.tau"))]


@pytest.mark.integration  # ~22 s of CPU (the default tier: the native system in both, test_native_cosim.py)
def test_same_ssp_in_libcosim_and_ecos(ssps: Path, tmp_path: Path) -> None:
    """robot3d, 10 s (2000 steps), nominal set (libcosim: first binding; ECOS: by name), and a
    copy with ssc:LinearTransformation on two connections: libcosim and ECOS = the master to
    ~1e-13 relative (see the module docstring for the time labelling)."""
    lt = tmp_path / "robot3d_lt"
    shutil.copytree(ssps / "robot3d", lt)
    ssd = lt / SSD_NAME
    text = ssd.read_text(encoding="utf-8")
    for end, tr in (("f_ext[3]", 'factor="1.0" offset="0.7"'), ("tau[2]", 'factor="0.9" offset="0.0"')):
        old = f'endElement="plant" endConnector="{end}"/>'
        assert old in text
        text = text.replace(
            old, f'endElement="plant" endConnector="{end}"><ssc:LinearTransformation {tr}/></ssd:Connection>'
        )
    ssd.write_text(text, encoding="utf-8")
    for path, steps in ((ssps / "robot3d", 2000), (lt, 400)):
        h = 0.005
        res, _ = master(tmp_path, path, stop_time=steps * h)
        rec = _record(res)
        cols = [res.names.index(f"{c}.{v}") for c, v in rec]
        want = res.data[:, cols]
        lc = tmp_path / "lc.npz"
        host(
            {"task": "libcosim", "ssp": str(path), "h": h, "steps": steps, "record": rec, "npz": str(lc)},
            tmp_path,
        )
        ec = tmp_path / "ec.npz"
        host(
            {
                "task": "ecos",
                "ssp": str(path),
                "h": h,
                "steps": steps,
                "record": rec,
                "npz": str(ec),
                "parameter_set": "nominal",
            },
            tmp_path,
        )
        scale = np.abs(want).max(axis=0) + 1.0
        got_lc, got_ec = np.load(lc), np.load(ec)
        np.testing.assert_array_equal(got_lc["t_ns"], np.arange(1, steps + 1) * 5_000_000)
        assert np.abs((got_lc["rows"] - want[1:]) / scale).max() < 1e-11, path
        assert np.abs((got_ec["rows"] - want) / scale).max() < 1e-11, path
        np.testing.assert_allclose(got_ec["t"], res.t, rtol=0, atol=1e-9)
    # the transformations changed the run (and the three engines agree on it)
    assert not np.allclose(want, master(tmp_path, ssps / "robot3d", stop_time=2.0)[0].data[:, cols])


def test_ecos_command_line_runs_the_ssp_folder(ssps: Path, tmp_path: Path) -> None:
    """ECOS's C++ command line with the lines of `softfmu env` and `--parameterSet nominal`:
    the same q_true as the master (to the CSV's 6 decimals)."""
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    args = ["simulate", "--path", str(ssps / "robot3d"), "--stepSize", "0.005", "--stopTime", "1.0025"]
    run_ecos_cli([*args, "--parameterSet", "nominal", "--noParallel"], tmp_path, run_dir)
    lines = (run_dir / "robot3d.csv").read_text(encoding="utf-8").splitlines()
    rows = [[c.strip() for c in ln.split(",")] for ln in lines]
    col = rows[0].index("plant::q_true[1][REAL]")
    res, _ = master(tmp_path, ssps / "robot3d", stop_time=1.0)
    assert len(rows) - 1 == len(res.t)  # 200 steps and the initial row
    got = np.array([float(r[col]) for r in rows[1:]])
    np.testing.assert_allclose(got, res["plant.q_true[1]"], rtol=0, atol=1e-6)


# -- the command line -------------------------------------------------------------------------------
def _broken(ssps: Path, tmp_path: Path) -> dict[str, Path]:
    """Copies of the pendulum system, each broken one way."""
    out = {}

    def copy(name: str, edit: Any) -> None:
        d = tmp_path / name
        shutil.copytree(ssps / "pendulum_pcc", d)
        p = d / SSD_NAME
        p.write_text(edit(p.read_text(encoding="utf-8")), encoding="utf-8")
        out[name] = d

    copy("invalid_xml", lambda t: t[: len(t) // 2])
    copy(
        "no_variable",
        lambda t: t.replace(
            'endElement="plant" endConnector="tau[1]"', 'endElement="plant" endConnector="torque[1]"'
        ),
    )
    copy(
        "undeclared",
        lambda t: t.replace(
            '<ssd:Connector name="tau[1]" kind="input">', '<ssd:Connector name="tau_x" kind="input">', 1
        ),
    )
    copy(
        "type_mismatch",
        lambda t: t.replace(
            '<ssd:Connector name="q_d[1]" kind="output">\n            <ssc:Real unit="rad"/>',
            '<ssd:Connector name="q_d[1]" kind="output">\n            <ssc:Integer/>',
        ),
    )
    copy(
        "unconnected",
        lambda t: "".join(ln for ln in t.splitlines(keepends=True) if 'endConnector="f_ext[2]"' not in ln),
    )
    return out


def test_malformed_input_gives_a_message_and_exit_status(ssps: Path, tmp_path: Path) -> None:
    b = _broken(ssps, tmp_path)
    pend = str(ssps / "pendulum_pcc.ssp")
    cases = [
        (["run", str(tmp_path / "nowhere.ssp")], "No such SSP"),
        (["run", str(b["invalid_xml"])], "Invalid XML: Premature end of data"),
        (["run", str(b["no_variable"])], "has no connector 'torque[1]'"),
        (["run", str(b["undeclared"])], "connector 'tau_x' is not a variable of Plant_pendulum_pcc.fmu"),
        (["run", str(b["type_mismatch"])], "Type mismatch: connector reference.q_d[1] is declared Integer"),
        (["run", str(b["unconnected"])], "Unconnected input(s) of 'plant': f_ext[2] (every input must be"),
        (
            ["run", pend, "-v", "k44"],
            "The SSP has no variant (parameter set) 'k44'. Did you mean 'k4'? Variants: k4, nominal.",
        ),
        (["run", pend, "-p", "k5"], "The SSP has no variant (parameter set) 'k5'."),  # the old spelling
        (["run", pend, "--set", "plant.m[1]=-1", "--stop-time", "0.1"], "m must be > 0 kg, got -1"),
        (
            ["run", pend, "--set", "plant.mass=1"],
            "Override 'plant.mass': component 'plant' has no variable 'mass'.",
        ),
        (["run", pend, "--set", "plant.q[1]=1"], "plant.q[1] is an output and cannot be set"),
        (["run", pend, "--stop-time", "0.013"], "whole number"),
        (["validate", str(b["type_mismatch"])], "Type mismatch"),
        (["info", str(tmp_path / "nowhere.fmu")], "No such FMU."),
        (
            ["run", pend, "--algorithm", "gauss-seidel", "--order", "plant,controller"],
            "Order must list every",
        ),
    ]
    ok = ["run", pend, "--stop-time", "0.2", "-q", "--no-plots", "--out", str(tmp_path / "o")]
    out = host({"task": "cli", "cases": [argv for argv, _ in cases] + [ok]}, tmp_path)["cases"]
    assert out.pop()["rc"] == 0  # the process is still fine after every failure (instances freed)
    for (argv, text), r in zip(cases, out, strict=True):
        assert r["escaped"] == "" and "Traceback" not in r["stderr"], (argv, r)
        assert r["rc"] == 1, (argv, r)
        assert text in r["stderr"] + r["stdout"], (argv, r["stderr"], r["stdout"])
    # and the installed command, as a user runs it
    exe = Path(sys.executable).with_name("softfmu")
    proc = subprocess.run(
        [str(exe), "run", str(b["unconnected"])], capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 1 and "Unconnected input" in proc.stderr and "Traceback" not in proc.stderr


def test_run_info_validate_commands(ssps: Path, fmus: dict[str, Path], tmp_path: Path) -> None:
    out_dir = tmp_path / "out"
    cases = [
        ["run", str(ssps / "pendulum_pcc.ssp"), "-v", "k4", "--stop-time", "2", "--out", str(out_dir), "-q"],
        ["info", str(ssps / "robot3d.ssp")],
        ["info", str(fmus["Plant_planar_n4"])],
        [
            "validate",
            str(ssps / "robot3d.ssp"),
            str(ssps / "pendulum_affine"),
            str(fmus["Reference_planar_n4"]),
        ],
    ]
    run, info_ssp, info_fmu, val = host({"task": "cli", "cases": cases}, tmp_path)["cases"]
    assert run["rc"] == 0, run
    for f in (
        "pendulum_pcc_k4.csv",
        "pendulum_pcc_k4.png",
        "pendulum_pcc_k4_shape.png",
        "pendulum_pcc_k4_summary.json",
    ):
        assert (out_dir / f).is_file(), f
    summary = json.loads((out_dir / "pendulum_pcc_k4_summary.json").read_text(encoding="utf-8"))
    assert summary["status"] == "ok" and summary["parameter_set"] == "k4" and "rms_e" in summary["metrics"]
    assert (
        info_ssp["rc"] == 0
        and "variant 'paper' (scenario variants: paper) step 0.00025 s algorithm gauss-seidel"
        in info_ssp["stdout"]
    )
    assert "controller.tau[1..12] -> plant.tau[1..12]" in info_ssp["stdout"]
    assert info_fmu["rc"] == 0 and "f_ext[1..8]" in info_fmu["stdout"]
    assert val["rc"] == 0 and val["stdout"].count(": ok") == 3, val


def test_generated_content_follows_the_scenario_data() -> None:
    """A changed scenario value changes the generated set (no number is copied)."""
    spec = next(s for s in SYSTEMS if s.name == "robot3d")
    gen = generate(spec)
    text = gen.files["resources/plant_nominal.ssv"].decode()
    start = load("robot3d").plant().disturbance.start
    assert f'<ssv:Parameter name="dist_start">\n      <ssv:Real value="{start!r}" unit="s"/>' in text
    assert gen.files[SSD_NAME].count(b"<ssd:Connection ") == 12 + 12 + 2 * 12 + 3 * 12


def test_benchmark_selection_and_bad_options() -> None:
    from softfmu.cli import main as cli_main
    from softfmu.cosim.bench import RUNS, select_runs
    from softfmu.errors import ParameterError

    assert select_runs([]) == RUNS
    assert select_runs(["planar:high", "robot3d", "planar"]) == (
        ("planar", "high"),
        ("robot3d", "nominal"),
        ("planar", "nominal"),
    )
    with pytest.raises(ParameterError, match="--system 'planar:low' is none of the measured runs"):
        select_runs(["planar:low"])
    assert cli_main(["bench", "--cosim-only", "--runs", "0"]) == 1
    assert cli_main(["bench", "--cosim-only", "--system", "nope"]) == 1
