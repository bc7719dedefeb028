"""The command line as a user meets it: one spelling per idea across the run commands, errors
said once as one sentence with the closest valid name, and the output's facts (units per
element, step counts of a diverged run).  Library cases run ``softfmu.cli.main`` in this
process; FMU cases in tests/cosim_host.py (FMU libraries are loaded in a fresh process)."""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path
from typing import Any

import pytest

from softfmu.cli import build_parser, main

from .conftest import run_host

HOST = Path(__file__).with_name("cosim_host.py")


def cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    """(exit status, stdout, stderr) of ``softfmu ARGV`` in this process."""
    try:
        rc = main(list(argv))
    except SystemExit as exc:  # argparse: --help, a bad option
        rc = int(exc.code or 0)
    out, err = capsys.readouterr()
    return rc, out, err


def subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    (action,) = (a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


def options(parser: argparse.ArgumentParser) -> dict[str, set[str]]:
    """dest → the option strings of every visible option."""
    out: dict[str, set[str]] = {}
    for a in parser._actions:
        if a.option_strings and a.help != argparse.SUPPRESS:
            out.setdefault(a.dest, set()).update(a.option_strings)
    return out


# -- one command line ---------------------------------------------------------------------------
def test_the_run_commands_spell_the_same_ideas_the_same_way() -> None:
    top = subparsers(build_parser())
    runs = {
        "run": top["run"],
        "scenario run": subparsers(top["scenario"])["run"],
        "campaign": top["campaign"],
    }
    for name, p in runs.items():
        opts = options(p)
        assert opts["variant"] == {"-v", "--variant"}, name
        assert opts["stop_time"] == {"--stop-time"} and opts["step_size"] == {"--step-size"}, name
        assert opts["quiet"] == {"-q", "--quiet"}, name
        assert opts["out"] == {"--out"} and opts["set"] == {"--set"}, name
    for name in ("run", "scenario run"):  # the outputs' options
        opts = options(runs[name])
        assert opts["no_plots"] == {"--no-plots"} and opts["animate"] == {"--animate"}, name
        assert opts["fps"] == {"--fps"} and opts["frames"] == {"--frames"}, name
    assert options(top["animate"])["quiet"] == {"-q", "--quiet"}
    for sub in ("compare", "accuracy"):
        opts = options(subparsers(top["scenario"])[sub])
        assert opts["variant"] == {"-v", "--variant"} and opts["stop_time"] == {"--stop-time"}, sub
    # -v is never "verbose"; the old spellings still parse, hidden
    assert options(top["run"])["verbose"] == {"--verbose"}
    assert build_parser().parse_args(["run", "x.ssp", "-p", "k4"]).variant == ["k4"]
    assert build_parser().parse_args(["demo", "--t-end", "1.5"]).stop_time == 1.5


def test_help_shows_no_markup(capsys: pytest.CaptureFixture[str]) -> None:
    top = subparsers(build_parser())
    helps = [cli(capsys, "--help")]
    for name, p in top.items():
        helps.append(cli(capsys, name, "--help"))
        for sub in (
            subparsers(p) if any(isinstance(a, argparse._SubParsersAction) for a in p._actions) else ()
        ):
            helps.append(cli(capsys, name, sub, "--help"))
    assert len(helps) > 15
    for rc, out, _ in helps:
        assert rc == 0 and out.startswith("usage: softfmu")
        assert "`" not in out and ":class:" not in out and ":func:" not in out, out


def test_list_maps_scenarios_to_their_systems(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, _ = cli(capsys, "list")
    assert rc == 0
    assert "system pendulum_pcc = scenario pendulum -v pcc; its variants: k4" in out
    assert "system pendulum_affine = scenario pendulum; its variants: k4" in out
    assert "system robot3d = scenario robot3d; its variants: paper, point_mass" in out
    assert re.search(r"^planar +Scenario 1: .*\n +variants: continuous, high, push, uniform$", out, re.M)
    assert cli(capsys, "scenario", "list")[1] == out


# -- unknown names: one line, one sentence, the closest valid name -------------------------------
SCENARIO_ERRORS = [
    (
        ["--set", "controller.Lamda=3"],
        "Scenario 'planar': controller 'slotine_li' has no key 'Lamda'. Did you mean 'Lambda'? Keys: "
        "K_pi, Kd, Lambda, kind, model, n, nominal, nominal_error, pi_hat0, variant.",
    ),
    (  # was silently accepted and ignored
        ["--set", "experiment.t_end=3"],
        "Scenario 'planar': [experiment] has no key 't_end'. Did you mean 'stop'? Keys: loop, loop_atol, "
        "loop_rtol, record_every, scheme, step, stop, t_recover, t_transient.",
    ),
    (
        ["-v", "hgh"],
        "Scenario 'planar' has no variant 'hgh'. Did you mean 'high'? Variants: continuous, high, push, "
        "uniform.",
    ),
    (
        ["--set", "plant.params.bta=1"],
        "Scenario 'planar': [plant.params] (planar) has no parameter 'bta'. Did you mean 'beta'? "
        "Parameters: L0, beta, g, k, m.",
    ),
    (
        ["--set", "plant.noise.sed=1"],
        "Scenario 'planar': [plant.noise] has no key 'sed'. Did you mean 'seed'? Keys: q_std, qd_std, seed.",
    ),
    (
        ["--set", "plnt.params.m=1"],
        "Override 'plnt.params.m': the scenario has no table 'plnt'. Did you mean 'plant'? Tables: "
        "controller, experiment, plant, reference.",
    ),
    (
        ["--set", 'controller.kind="pdd"'],
        "Scenario 'planar': controller.kind must be one of slotine_li, pd, pd_plus, computed_torque, lqr, "
        "got 'pdd'. Did you mean 'pd'?",
    ),
    (
        ["--set", "controller.nominal.mm=1"],  # the table is created; its keys are checked
        "Scenario 'planar': [controller.nominal] (planar) has no parameter 'mm'. Did you mean 'm'? "
        "Parameters: L0, beta, g, k, m.",
    ),
    (  # the negative mass: said once
        ["--set", "plant.params.m=-1", "--stop-time", "0.02"],
        "Segment 1: m must be > 0 kg, got -1.",
    ),
]


@pytest.mark.parametrize(("extra", "message"), SCENARIO_ERRORS, ids=[" ".join(a) for a, _ in SCENARIO_ERRORS])
def test_scenario_errors_are_one_sentence(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, extra: list[str], message: str
) -> None:
    rc, out, err = cli(capsys, "scenario", "run", "planar", *extra, "-q", "--out", str(tmp_path))
    assert rc == 1 and out == ""
    assert err == f"softfmu: error: {message}\n"
    assert list(tmp_path.iterdir()) == []


def test_unknown_scenario_names_the_scenarios(capsys: pytest.CaptureFixture[str]) -> None:
    rc, _, err = cli(capsys, "scenario", "stability", "plana")
    assert rc == 1
    assert (
        err == "softfmu: error: Unknown scenario 'plana'. Did you mean 'planar'? "
        "Scenarios: pendulum, planar, robot3d.\n"
    )


def test_scenario_run_stop_time_and_summary_name(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    rc, out, _ = cli(
        capsys, "scenario", "run", "pendulum", "-v", "k4", "--stop-time", "0.2", "--step-size", "0.01", "-q",
        "--out", str(tmp_path), "--no-plots",
    )  # fmt: skip
    assert rc == 0
    assert not list(tmp_path.glob("*.png"))  # --no-plots, as on softfmu run
    # 0.2 s ends before the metric windows: a dash and why, not "nan"
    assert "nan" not in out and "RMS error – " in out and "the run stops before its window" in out
    js = tmp_path / "pendulum_k4_summary.json"  # the name softfmu run writes
    assert f"wrote {js}" in out and not list(tmp_path.glob("*_metrics.json"))
    s = json.loads(js.read_text(encoding="utf-8"))
    assert s["t_end"] == pytest.approx(0.2) and s["h"] == 0.01 and s["variants"] == ["k4"]
    assert "0.2 s simulated" in out


def test_campaign_overrides_variant_and_times(tmp_path: Path) -> None:
    from softfmu.campaign.cli import _load

    root = Path(__file__).parents[1]
    parse = build_parser().parse_args
    spec = _load(
        parse(["campaign", str(root / "campaigns/smoke_planar.toml"), "-v", "high", "--stop-time", "2"])
    )
    assert (
        spec.target.variants == ("high",) and spec.target.stop_time == 2.0 and spec.target.step_size is None
    )
    smoke = str(root / "campaigns/smoke_planar.toml")
    assert _load(parse(["campaign", smoke, "--set", "controller.Lambda=3"])).overrides == {
        "controller.Lambda": 3
    }
    with pytest.raises(
        Exception, match=r"^--set plant\.params\.m: the campaign file varies plant\.params\.m in"
    ):
        _load(parse(["campaign", smoke, "--set", "plant.params.m=1"]))
    ssp = tmp_path / "c.toml"
    ssp.write_text('name = "c"\n[target]\nssp = "ssp/planar.ssp"\n', encoding="utf-8")
    assert _load(parse(["campaign", str(ssp), "-v", "push"])).target.parameter_set == "push"
    with pytest.raises(
        Exception, match=r"^--variant: an SSP target applies one variant \(parameter set\), got 2: a, b\.$"
    ):
        _load(parse(["campaign", str(ssp), "-v", "a", "-v", "b"]))
    with pytest.raises(Exception, match=r"^--stop-time must be > 0 s, got -1\.0\.$"):
        _load(parse(["campaign", str(ssp), "--stop-time", "-1"]))


# -- through the FMUs -----------------------------------------------------------------------------
def cases(tmp_path: Path, *argvs: list[str]) -> list[dict[str, Any]]:
    out: list[dict[str, Any]] = run_host(HOST, {"task": "cli", "cases": list(argvs)}, tmp_path, 900)["cases"]
    for r in out:
        assert r["escaped"] == "" and "Traceback" not in r["stderr"], r
    return out


def test_fmu_runs_count_steps_and_say_each_error_once(ssps: Path, tmp_path: Path) -> None:
    out = tmp_path / "o"
    diverged, negative, two = cases(
        tmp_path,
        # scenario 3 with point masses diverges in its first second (the substep falls below h_min)
        [
            "run",
            str(ssps / "robot3d"),
            "-v",
            "point_mass",
            "--stop-time",
            "1",
            "--no-plots",
            "-q",
            "--out",
            str(out),
        ],
        ["run", str(ssps / "planar.ssp"), "--set", "plant.m[1]=-1", "--stop-time", "0.04", "-q"],
        ["run", str(ssps / "planar.ssp"), "-v", "high", "-v", "push", "--stop-time", "0.04"],
    )
    # a diverged run's counts agree with its rows (the old line said 200 steps after 65)
    assert diverged["rc"] == 2
    m = re.search(
        r"robot3d: diverged \(.*\); (\d+) of (\d+) steps of ([\d.]+) s to t = ([\d.]+) s", diverged["stdout"]
    )
    assert m, diverged["stdout"]
    done, total, h, t = int(m[1]), int(m[2]), float(m[3]), float(m[4])
    assert total == 200 and h == 0.005 and 0 < done < total and t == pytest.approx(done * h)
    summary = json.loads((out / "robot3d_point_mass_summary.json").read_text(encoding="utf-8"))
    assert summary["steps_done"] == done and summary["status"] == "diverged"
    assert (out / "robot3d_point_mass.csv").read_text().count("\n") == done + 2  # header, t0, each step
    # the plant's discarded step is said once: in the run's line, not again as a log message
    said = diverged["stdout"] + diverged["stderr"]
    assert said.count("fell below h_min") == 1, said
    # the FMU's logged error and the run's error: one message
    assert negative["rc"] == 1
    assert negative["stderr"] == (
        "softfmu: error: Component 'plant' (resources/Plant_planar_n4.fmu) failed to initialize: "
        "Segment 1: m must be > 0 kg, got -1.\n"
    )
    assert two["rc"] == 1
    assert (
        two["stderr"]
        == "softfmu: error: --variant: an SSP applies one variant (parameter set), got 2: high, push.\n"
    )


def test_info_gives_the_unit_of_every_element(
    capsys: pytest.CaptureFixture[str], fmus: dict[str, Path], ssps: Path
) -> None:
    rc, out, _ = cli(capsys, "info", str(fmus["Plant_robot3d_n4"]))
    assert rc == 0
    line = {ln.split()[0]: ln.split()[2] for ln in out.splitlines() if ln.startswith("  ")}
    # q[3], q[6], … are δL in m; every third k entry is N/m (the model's COORDINATE_UNITS)
    assert line["q[1,2,4,5,7,8,10,11]"] == "rad" and line["q[3,6,9,12]"] == "m"
    assert line["k[1,2,4,5,7,8,10,11]"] == "N.m/rad" and line["k[3,6,9,12]"] == "N/m"
    assert line["tau[3,6,9,12]"] == "N" and line["m[1..4]"] == "kg"
    assert re.search(r"^  q\[3,6,9,12\] .* \(δL\)$", out, re.M) and re.search(
        r"^  k\[1,2,.*\(Δx, Δy\)$", out, re.M
    )
    rc, out, _ = cli(capsys, "info", str(fmus["Plant_planar_n4"]))
    assert rc == 0 and re.search(r"^  q\[1\.\.4\] +Real +rad ", out, re.M)  # one unit: one line
    rc, out, _ = cli(capsys, "info", str(ssps / "robot3d.ssp"))
    assert rc == 0 and "variant 'point_mass' (scenario variants: point_mass)" in out
    assert re.search(r"^    k\[3,6,9,12\] +Real +N/m ", out, re.M)


def test_run_of_a_missing_ssp_names_the_system_meant(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "ssp").mkdir()
    (tmp_path / "ssp" / "pendulum_pcc.ssp").write_bytes(b"")  # built systems are archives in ssp/
    rc, _, err = cli(capsys, "run", "pendulum")
    assert rc == 1
    assert err == (
        "softfmu: error: pendulum: No such SSP (give an .ssp archive, a folder with SystemStructure.ssd, "
        "or an .ssd file). Did you mean 'ssp/pendulum_pcc.ssp'? Systems (softfmu list): planar, "
        "pendulum_affine, pendulum_pcc, robot3d.\n"
    )
    rc, _, err = cli(capsys, "run", "robot3d")  # not built here: no suggestion of a missing file
    assert rc == 1 and "Did you mean" not in err and err.count("\n") == 1


def test_a_reader_that_stops_early_gets_no_traceback() -> None:
    """``softfmu list | head -1``: the pipe closes before softfmu writes; it ends quietly with
    128 + SIGPIPE, as a shell expects of a writer whose pipe stopped."""
    import subprocess
    import sys

    proc = subprocess.Popen(
        [sys.executable, "-m", "softfmu.cli", "list"], stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    assert proc.stdout is not None and proc.stderr is not None
    proc.stdout.close()  # before the interpreter has started: every write meets a closed pipe
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 141, err
    assert err == ""


def test_the_command_line_starts_without_the_heavy_libraries() -> None:
    """Building the parser (``softfmu --help``, and the start of every command) imports no
    scipy, fmpy, matplotlib or CasADi: each command loads what it uses (``--help`` 0.26 s
    against 0.78 s when the packages' ``__init__`` imported the controllers and the master)."""
    import subprocess
    import sys

    code = (
        "import sys; from softfmu.cli import build_parser; build_parser(); "
        "print(sorted({m.split('.')[0] for m in sys.modules} & {'scipy', 'fmpy', 'matplotlib', 'casadi'}))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
