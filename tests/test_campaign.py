"""Batch validation campaigns: sampling, the three scenarios' small campaigns against their
criteria, nothing lost when interrupted, Dask = local pool, failures recorded.

Campaign runs go through the FMUs (one process per run) unless a test says otherwise; the
campaigns are short (planar 5 s runs) except the three scenario campaigns, which run the
scenarios' full experiments.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from softfmu import ParameterError, run_campaign
from softfmu.campaign.report import summarize
from softfmu.campaign.sampling import ScenarioPlan
from softfmu.campaign.spec import load, parse
from softfmu.campaign.store import Store
from softfmu.scenarios import load as load_scenario

from .conftest import (
    SHORT,
    assert_same_results,
    rows,
    short_runs,
    short_spec,
    start_campaign,
    wait_stored,
)

ROOT = Path(__file__).resolve().parent.parent
CAMPAIGNS = ROOT / "campaigns"


# -- the campaign file and its sampling ------------------------------------------------------------
def test_sampling_depends_only_on_seed_run_and_key(tmp_path: Path) -> None:
    spec = load(short_spec(tmp_path))
    plan = ScenarioPlan(spec)
    v3 = plan.values(3)
    assert plan.values(3) == v3 and ScenarioPlan(load(short_spec(tmp_path))).values(3) == v3
    # more runs, other keys before it: the same values for the same (seed, run, key)
    more = parse(
        {
            "seed": 5,
            "runs": 50,
            "target": {"scenario": "planar"},
            "parameters": {
                "plant.params.beta": {"dist": "uniform", "rel": 0.1},
                "plant.params.k": {"dist": "loguniform", "factor": [0.5, 2.0]},
            },
        }
    )
    assert ScenarioPlan(more).values(3)["plant.params.k"] == v3["plant.params.k"]
    assert plan.values(4) != v3
    # ranges: 4 masses of 0.01 kg ±30 %, 4 stiffnesses ×[0.5, 2], the seed 40 + index
    ms = np.array([plan.values(i)["plant.params.m"] for i in range(6)])
    ks = np.array([plan.values(i)["plant.params.k"] for i in range(6)])
    assert ms.shape == (6, 4) and np.all((ms >= 0.007) & (ms <= 0.013)) and np.unique(ms).size == 24
    assert np.all((ks >= 0.5) & (ks <= 2.0)) and ks.min() < 0.8 and ks.max() > 1.3
    assert [plan.values(i)["plant.noise.seed"] for i in range(3)] == [40, 41, 42]
    # the run is the scenario with these values; the controller keeps the nominal model
    sc = load_scenario("planar", [], plan.overrides(v3))
    np.testing.assert_array_equal(sc.plant_params().m, v3["plant.params.m"])
    np.testing.assert_array_equal(sc.controller_params().m, load_scenario("planar").plant_params().m)


def test_grids_form_a_full_factorial() -> None:
    spec = parse(
        {
            "runs": 2,
            "target": {"scenario": "planar", "backend": "monolithic"},
            "parameters": {
                "controller.Lambda": {"grid": [1.0, 2.0, 3.0]},
                "plant.disturbance.magnitude": {"dist": "grid", "values": [0.0, 0.5]},
                "plant.noise.seed": {"dist": "integers", "low": 0, "high": 10},
            },
        }
    )
    plan = ScenarioPlan(spec)
    assert spec.n_runs == 12
    pts = [
        (plan.values(i)["controller.Lambda"], plan.values(i)["plant.disturbance.magnitude"])
        for i in range(12)
    ]
    assert sorted(set(pts)) == [(a, b) for a in (1.0, 2.0, 3.0) for b in (0.0, 0.5)]
    assert pts[:6] == pts[6:]  # every grid point once, then again
    assert all(0 <= plan.values(i)["plant.noise.seed"] <= 10 for i in range(12))


@pytest.mark.parametrize(
    ("data", "needle"),
    [
        ({"target": {}}, "exactly one of scenario or ssp"),
        ({"target": {"scenario": "planar"}, "parameters": {"x": {"dist": "gauss"}}}, "dist must be one of"),
        (
            {"target": {"scenario": "planar"}, "parameters": {"x": {"dist": "uniform", "rel": 2}}},
            "rel must be",
        ),
        ({"target": {"scenario": "planar"}, "parameters": {"x": {"dist": "uniform"}}}, "Arguments must be"),
        ({"target": {"scenario": "planar"}, "criteria": [{"metric": "rms"}]}, "metric must be one of"),
        ({"target": {"scenario": "planar"}, "criteria": [{"metric": "rms_e"}]}, "needs exactly one of"),
        ({"target": {"scenario": "planar", "backend": "gpu"}}, "backend must be one of"),
        ({"target": {"scenario": "planar"}, "runs": 0}, "Runs must be a positive integer"),
        ({"target": {"scenario": "planar"}, "colour": 1}, "Unknown top-level key 'colour'. Top-level keys: "),
    ],
)
def test_bad_campaign_files_are_refused_with_the_reason(data: dict[str, Any], needle: str) -> None:
    with pytest.raises(ParameterError, match=needle):
        parse(data)


# -- the three scenarios ---------------------------------------------------------------------------
@pytest.mark.integration  # the scenarios' full experiments: 20-90 s of CPU each
@pytest.mark.parametrize("scenario", ["robot3d", "planar", "pendulum"])
def test_scenario_campaign_meets_its_acceptance_criteria(scenario: str, tmp_path: Path) -> None:
    """4 runs of the full scenario through the FMUs with parameter errors (±20 %, the pendulum
    ±10 %), other noise seeds and disturbances: no divergence, RMS error after the transient and
    after the disturbance within 2× the nominal run's, max ‖π̂‖ within 10 ‖π(true plant)‖."""
    spec = load(CAMPAIGNS / f"smoke_{scenario}.toml")
    assert {c.metric for c in spec.criteria} == {"diverged", "rms_e", "rms_e_dist", "pi_hat_rel"}
    out = run_campaign(spec, tmp_path, progress=None)
    s = summarize(spec, tmp_path)
    detail = [(c["name"], c["passed"], c["failing"]) for c in s["criteria"]]
    assert out.counts == {"ok": 4}, detail
    assert out.passed, detail
    nominal = s["nominal"]["metrics"]
    assert s["nominal"]["status"] == "ok" and np.isfinite(nominal["rms_e_dist"])
    assert_report_is_complete(tmp_path)


def assert_report_is_complete(folder: Path) -> None:
    """The report: criteria, distributions, worst runs and figures embedded in one page, nothing
    fetched from elsewhere, and every file of the campaign folder."""
    page = (folder / "report.html").read_text(encoding="utf-8")
    for text in ("Acceptance criteria", "Metric distributions", "Worst runs", "data:image/png;base64,"):
        assert text in page
    assert "src='http" not in page and 'src="http' not in page
    for f in ("report.md", "envelope.png", "histograms.png", "runs.csv", "summary.json"):
        assert (folder / f).stat().st_size > 0


def test_the_short_campaign_report_is_complete(reference: Path) -> None:
    """The report of the default run's campaign (the scenario campaigns' in the integration tier)."""
    assert_report_is_complete(reference)


def test_fmu_runs_equal_library_runs(tmp_path: Path) -> None:
    """The FMU back-end is the monolithic closed loop of the same scenario (Jacobi, same sampling)."""
    (ma, sa), (mb, sb) = short_runs(tmp_path, "fmu"), short_runs(tmp_path, "monolithic")
    for i in (-1, 0, 1):
        for k, v in ma[i].items():
            assert v == pytest.approx(mb[i][k], rel=1e-9, abs=1e-12, nan_ok=True), (i, k)
        np.testing.assert_allclose(sa[i]["e_rms"], sb[i]["e_rms"], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(sa[i]["controller.tau"], sb[i]["controller.tau"], rtol=1e-6, atol=1e-6)


# -- nothing lost -----------------------------------------------------------------------------------
def test_killed_campaign_resumes_without_losing_or_repeating_runs(tmp_path: Path, reference: Path) -> None:
    """SIGKILL to the whole campaign (coordinator, pool, run processes) mid-way, then the same
    command again: every run exactly once, results identical to the uninterrupted campaign."""
    spec, folder = short_spec(tmp_path), tmp_path / "run"
    proc = start_campaign(spec, folder)
    stored = wait_stored(folder, 3, proc)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    before = rows(folder)
    assert stored <= len(before) < 7  # interrupted mid-way, what was stored stays
    again = start_campaign(spec, folder, "--no-report")  # (the report: the tests below)
    out, err = again.communicate(timeout=300)
    assert again.returncode == 0, err
    after = rows(folder)
    assert sorted(after) == list(range(-1, 6))
    assert all(after[i] == before[i] for i in before)  # stored runs were not run again
    assert_same_results(folder, reference)
    with Store(folder) as st:
        assert all(r.attempts == 1 for r in st.records())


@pytest.mark.integration  # ~60 s of CPU: three campaigns and a resume (the default run kills and resumes one)
def test_killed_worker_and_ctrl_c(tmp_path: Path, reference: Path) -> None:
    """A pool process killed mid-campaign: its runs are run again by a new pool, the campaign
    completes.  Ctrl-C: the campaign stops (exit 130) with what finished stored; run again, it
    completes.  Both give the uninterrupted campaign's results."""
    import psutil

    spec = short_spec(tmp_path)
    folder = tmp_path / "worker"
    proc = start_campaign(spec, folder)
    wait_stored(folder, 1, proc)
    pool = [c for c in psutil.Process(proc.pid).children() if "spawn_main" in " ".join(c.cmdline())]
    assert pool, "no pool processes found"
    pool[0].kill()
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    assert sorted(rows(folder)) == list(range(-1, 6))
    assert_same_results(folder, reference)

    folder = tmp_path / "ctrl_c"
    proc = start_campaign(spec, folder)
    wait_stored(folder, 2, proc)
    os.kill(proc.pid, signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "run the same command again to continue" in err
    assert len(rows(folder)) < 7
    again = start_campaign(spec, folder)
    out, err = again.communicate(timeout=300)
    assert again.returncode == 0, err
    assert_same_results(folder, reference)


def test_a_folder_of_runs_of_other_scenario_data_is_not_continued(tmp_path: Path) -> None:
    """The folder's fingerprint covers the scenario data the target reads: after a change of
    the scenario file (here the plant's tolerance), running into the same folder is refused
    instead of mixing old and new runs; --restart starts over."""
    scenario = tmp_path / "my_planar.toml"
    planar = ROOT / "softfmu" / "scenarios" / "data" / "planar.toml"
    scenario.write_text(planar.read_text(encoding="utf-8"), encoding="utf-8")
    camp = tmp_path / "c.toml"
    camp.write_text(
        SHORT.replace('scenario = "planar"', f'scenario = "{scenario}"')
        .replace("runs = 6", "runs = 1")
        .replace('backend = "{backend}"', 'backend = "monolithic"')
        .replace("stop_time = 5.0", "stop_time = 1.0")
        .replace("{{", "{")
        .replace("}}", "}"),
        encoding="utf-8",
    )
    out = tmp_path / "runs"
    assert run_campaign(load(camp), out, workers=1, progress=None, report=False).counts == {"ok": 1}
    text = scenario.read_text(encoding="utf-8")
    scenario.write_text(text.replace("rtol = 1e-6", "rtol = 1e-7", 1), encoding="utf-8")
    with pytest.raises(ParameterError, match="holds the runs of another campaign definition"):
        run_campaign(load(camp), out, workers=1, progress=None, report=False)
    again = run_campaign(load(camp), out, workers=1, progress=None, report=False, restart=True)
    assert again.ran == 2
    # --restart starts over also with the same definition
    assert run_campaign(load(camp), out, workers=1, progress=None, report=False, restart=True).ran == 2
    assert run_campaign(load(camp), out, workers=1, progress=None, report=False).ran == 0


@pytest.mark.integration  # ~20 s of CPU: the campaign's system of FMUs is built twice
def test_restart_rebuilds_the_fmus_a_resume_keeps(tmp_path: Path) -> None:
    """The fmu back-end writes its system once: a resumed campaign keeps running those FMUs,
    --restart discards them with the runs (after an upgrade they are rebuilt from the new code)."""
    camp = short_spec(tmp_path, "fmu")
    spec = load(camp).with_runs(1)
    out = tmp_path / "runs"
    run_campaign(spec, out, workers=1, progress=None, report=False)
    marker = out / "system" / "stale"
    marker.write_text("", encoding="utf-8")
    assert run_campaign(spec.with_runs(2), out, workers=1, progress=None, report=False).ran == 1
    assert marker.exists()  # resumed: the same system
    assert run_campaign(spec, out, workers=1, progress=None, report=False, restart=True).ran == 2
    assert not marker.exists() and (out / "system" / "fmus.json").is_file()


def test_resuming_on_other_code_warns(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The folder records the code its runs were made by; resuming on other code says so."""
    spec = load(short_spec(tmp_path, "monolithic")).with_runs(1)
    out = tmp_path / "runs"
    run_campaign(spec, out, workers=1, progress=None, report=False)
    run_campaign(spec.with_runs(2), out, workers=1, progress=None, report=False)
    assert "other softfmu code" not in capsys.readouterr().err
    with Store(out) as st:
        st.set_meta("code", "0123456789abcdef")  # as if made by another version
    assert run_campaign(spec.with_runs(3), out, workers=1, progress=None, report=False).ran == 1
    err = capsys.readouterr().err
    assert "its 3 stored runs were made by other softfmu code (0123456789abcdef" in err and "--restart" in err


def test_a_pool_broken_between_waits_is_replaced_at_submit() -> None:
    """A worker dies after the engine's last wait: the next submit replaces the pool instead of
    raising BrokenProcessPool (the race the killed-worker test can hit)."""
    from softfmu.campaign.executors import LocalPool

    pool = LocalPool(1)
    try:
        first = pool.submit({"index": 0, "backend": "nonexistent"})
        assert first.result(timeout=120)["status"] == "error"  # the pool runs
        for pid in pool.pids():
            os.kill(pid, signal.SIGKILL)
        deadline = time.time() + 60
        while not pool._pool._broken and time.time() < deadline:  # type: ignore[attr-defined]
            time.sleep(0.05)
        assert pool._pool._broken  # type: ignore[attr-defined]
        fut = pool.submit({"index": 1, "backend": "nonexistent"})
        assert pool.generation == 1
        assert fut.result(timeout=120)["status"] == "error"
    finally:
        pool.close(abort=True)


def test_failing_and_diverging_runs_are_recorded_with_their_reason(tmp_path: Path) -> None:
    """A bad parameter (error), an unstable gain (diverged) and a run past its timeout (crashed,
    retried once) are stored with the reason; the other runs finish."""
    p = tmp_path / "failures.toml"
    p.write_text(
        """
runs = 1
[target]
scenario = "planar"
stop_time = 10.0
[parameters]
"plant.params.m" = { grid = [0.01, -0.01] }
"controller.Kd" = { grid = [0.02, 5.0] }
[[criteria]]
metric = "diverged"
equals = false
""",
        encoding="utf-8",
    )
    out = run_campaign(load(p), tmp_path / "run", workers=1, progress=None, report=False)
    assert out.counts == {"ok": 1, "error": 2, "diverged": 1}
    assert out.passed is False
    with Store(tmp_path / "run") as st:
        recs = {r.idx: r for r in st.records()}
    assert "m must be > 0 kg, got -0.01" in recs[1].message and recs[1].metrics is None
    assert recs[2].status == "diverged" and "Integrator" in recs[2].message and recs[2].metrics["diverged"]
    assert recs[0].status == "ok" and recs[0].series

    slow = tmp_path / "timeout.toml"
    slow.write_text(
        SHORT.format(backend="fmu").replace("stop_time = 5.0", "stop_time = 5.0\ntimeout = 0.05"),
        encoding="utf-8",
    )
    out = run_campaign(load(slow).with_runs(1), tmp_path / "timeout", workers=1, progress=None, report=False)
    assert out.counts == {"crashed": 1}
    with Store(tmp_path / "timeout") as st:
        r = [r for r in st.records() if r.idx == 0][0]
    assert "timed out" in r.message and r.attempts == 2


def test_a_changed_campaign_does_not_mix_with_stored_runs(tmp_path: Path) -> None:
    p = short_spec(tmp_path, "monolithic")
    run_campaign(load(p).with_runs(1), tmp_path / "run", progress=None, report=False)
    p.write_text(p.read_text(encoding="utf-8").replace("seed = 5", "seed = 6"), encoding="utf-8")
    with pytest.raises(ParameterError, match="another campaign definition"):
        run_campaign(load(p).with_runs(1), tmp_path / "run", progress=None)
    out = run_campaign(load(p).with_runs(1), tmp_path / "run", progress=None, restart=True, report=False)
    assert out.ran == 2


# -- Dask ------------------------------------------------------------------------------------------
def test_dask_threads_give_the_local_pool_results(tmp_path: Path, reference: Path) -> None:
    """A campaign on a Dask scheduler with two in-process (thread) workers: its runs equal the
    local pool's (the worker processes: the test below and tests/test_faults.py, integration)."""
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        spec = load(short_spec(tmp_path)).with_runs(2)
        out = run_campaign(
            spec, tmp_path / "dask", scheduler=cluster.scheduler_address, progress=None, report=False
        )
    assert "Dask scheduler" in out.executor and out.counts == {"ok": 2}
    assert_same_results(tmp_path / "dask", reference, part=True)


@pytest.mark.integration  # ~45 s of CPU (two worker processes); the default tier: the threads above
def test_dask_local_cluster_gives_the_local_pool_results(tmp_path: Path, reference: Path) -> None:
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        out = run_campaign(
            load(short_spec(tmp_path)), tmp_path / "dask", scheduler=cluster.scheduler_address, progress=None
        )
    assert "Dask scheduler" in out.executor and out.counts == {"ok": 6}
    assert_same_results(tmp_path / "dask", reference)


# -- the command -----------------------------------------------------------------------------------
def test_command_runs_a_campaign_and_reports_the_verdict(tmp_path: Path) -> None:
    """The command, on library runs (on FMU runs: the killed and resumed campaign above and
    tests/test_faults.py's commands)."""
    spec = short_spec(tmp_path, "monolithic")
    cmd = [sys.executable, "-m", "softfmu.cli", "campaign", str(spec), "--out", "c", "--runs", "1"]
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path, timeout=300)  # a relative --out
    assert r.returncode == 0, r.stderr
    assert "verdict: PASS" in r.stdout and "report:" in r.stdout
    assert "not ok" not in r.stderr  # no progress bar when stderr is not a terminal (CI logs, pipes)
    assert rows(tmp_path / "c")[0][0] == "ok"
    bad = tmp_path / "bad.toml"
    bad.write_text('[target]\nscenario = "nowhere"\n', encoding="utf-8")
    r = subprocess.run([*cmd[:4], str(bad)], capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert r.returncode == 1 and "softfmu: error:" in r.stderr
    assert "Unknown scenario 'nowhere'. Scenarios: pendulum, planar, robot3d." in r.stderr
    assert "Traceback" not in r.stderr


# -- the paper's claim (long) -----------------------------------------------------------------------
# Found by these campaigns (docs/campaigns.md, "The paper's claim"); strict: a fix makes them fail as XPASS
_KNOWN = {
    "robot3d": "4 of 50 runs diverge (δL → −L0), all with segments 1–3 at most 0.78 m long "
    "against the controller's L0 = 1 m in A(q)",
    "pendulum": "26 of 50 runs diverge: the upright k = 1 pendulum falls as m L0 |g| / k grows "
    "past the nominal 9.8 (17 of 19 above 12)",
    "pendulum_k4": "above m L0 |g| / k = 2.5 (the nominal is 2.45) 23 of 25 runs diverge or settle "
    "away from upright",
}


@pytest.mark.slow
@pytest.mark.parametrize(
    "name",
    [
        pytest.param(n, marks=pytest.mark.xfail(reason=_KNOWN[n], strict=True)) if n in _KNOWN else n
        for n in ("robot3d", "planar", "pendulum", "pendulum_k4")
    ],
)
def test_paper_claim_tracking_under_50_percent_parameter_errors(name: str, tmp_path: Path) -> None:
    """campaigns/paper_<name>.toml: 50 runs, every mass, length, damping (and inertia,
    thickness) ±50 %, stiffness ×[0.5, 2], other noise seeds: no divergence, RMS errors after the
    transient and after the disturbance within 2× the nominal run's, max ‖π̂‖ within 10 ‖π(true plant)‖."""
    spec = load(CAMPAIGNS / f"paper_{name}.toml")
    out = run_campaign(spec, tmp_path, progress=None)
    s = summarize(spec, tmp_path)
    detail = [(c["name"], f"{c['passed']}/{c['runs']}", c["failing"]) for c in s["criteria"]]
    assert out.passed, detail


# -- an SSP target (the co-simulation master of softfmu.cosim) -----------------------------------
def test_ssp_campaign_through_the_master(tmp_path: Path, reference: Path) -> None:
    """A campaign on an SSP's FMU variables (``plant.m[*]``: every segment's mass) runs through
    ``softfmu.cosim.run_ssp``; its nominal run is the scenario's nominal run through the FMUs."""
    from softfmu.campaign.system import write_system

    ssp = write_system("planar", [], tmp_path / "planar_ssp")  # an SSP folder: .ssd + resources/
    p = tmp_path / "ssp.toml"
    p.write_text(
        f"""
seed = 1
runs = 2
[target]
ssp = "{ssp}"
stop_time = 5.0
[metrics]
t_transient = 2.5
[parameters]
"plant.m[*]" = {{ dist = "uniform", rel = 0.3 }}
"plant.noise_seed" = {{ dist = "index", offset = 40 }}
""",
        encoding="utf-8",
    )
    out = run_campaign(load(p), tmp_path / "ssp", workers=1, progress=None, report=False)
    assert out.counts == {"ok": 2}
    with Store(tmp_path / "ssp") as st:
        recs = {r.idx: r for r in st.records()}
    m = np.array(recs[0].params["plant.m[*]"])
    assert m.shape == (4,) and np.all((m >= 0.007) & (m <= 0.013)) and recs[0].metrics["rms_e"] > 0
    nominal = json.loads(rows(reference)[-1][2])  # the short campaign's nominal run (same scenario)
    for k in ("rms_e", "pi_hat_max", "tau_peak"):
        assert recs[-1].metrics[k] == pytest.approx(nominal[k], rel=1e-12), k


def test_progress_bars_draw_on_a_terminal_only(monkeypatch: pytest.MonkeyPatch) -> None:
    import io

    from softfmu.campaign.engine import Progress
    from softfmu.progress import fraction_bar

    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    for tty in (True, False):
        err = Terminal() if tty else io.StringIO()
        monkeypatch.setattr(sys, "stderr", err)
        p = Progress("demo", 10, 4, err)
        p.update("ok")
        p.update("diverged")
        p.close()
        f = fraction_bar("run")
        for x in (0.25, 0.5, 1.0):
            f(x)
        out = err.getvalue()
        if tty:
            assert "demo" in out and "6/10" in out and "1 not ok" in out and "100/100 %" in out
        else:
            assert out == ""
    err = Terminal()
    monkeypatch.setattr(sys, "stderr", err)
    Progress("quiet", 3, 0, None).update("ok")  # --quiet: nothing even on a terminal
    fraction_bar("quiet", quiet=True)(1.0)
    assert err.getvalue() == ""


def test_the_html_report_escapes_every_value(tmp_path: Path) -> None:
    """A name, a description and a parameter value that are markup appear as text."""
    p = tmp_path / "inject.toml"
    p.write_text(
        """
name = "<b>inject</b>"
description = "<script>alert('description')</script> & more"
runs = 1
[target]
scenario = "planar"
backend = "monolithic"
stop_time = 0.1
[overrides]
"title" = "<script>alert('value')</script>"
[parameters]
"plant.params.m" = { grid = [0.01] }
"""
    )
    out = run_campaign(load(p), tmp_path / "run", progress=None)
    assert out.counts == {"ok": 1}
    page = (tmp_path / "run" / "report.html").read_text()
    assert "<script" not in page
    assert "&lt;script&gt;alert(&#39;description&#39;)&lt;/script&gt; &amp; more" in page
    assert "&lt;script&gt;alert(&#39;value&#39;)&lt;/script&gt;" in page
    assert "<h1>Campaign &lt;b&gt;inject&lt;/b&gt;: no criteria</h1>" in page
    md = (tmp_path / "run" / "report.md").read_text()
    assert "<script>alert('description')</script>" in md  # Markdown is text: the description as written


def test_the_process_of_an_fmu_run_imports_no_controller_and_no_scipy() -> None:
    """What ``python -m softfmu.campaign.child`` imports before the FMUs load: the master, the
    store and the metrics, not the library's controllers and scipy (half a second of each
    native run's ~0.65 s; the pythonfmu FMUs import what they need themselves)."""
    code = (
        "import sys, softfmu.campaign.child, softfmu.campaign.ssp, softfmu.cosim.master, softfmu.cosim.ssp, "
        "softfmu.sim.metrics, "
        "softfmu.campaign.store; print(sorted(m for m in sys.modules if m.split('.')[0] == 'scipy' "
        "or m.startswith('softfmu.control')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout[:500]
