"""The paper's scenarios (data files) and what a reproduction must show (issue 4)."""

from __future__ import annotations

import numpy as np
import pytest

from softfmu import ParameterError, parse_overrides
from softfmu.cli import main as cli_main
from softfmu.scenarios import available, load
from softfmu.scenarios.accuracy import accuracy
from softfmu.scenarios.compare import compare


def test_every_scenario_and_variant_builds() -> None:
    assert available() == ["pendulum", "planar", "robot3d"]
    for name in available():
        sc = load(name)
        for v in [None, *sc.data.get("variants", {})]:
            s = load(name, [v] if v else [])
            plant, ctrl, ref = s.plant(), s.controller(), s.reference()
            assert ref.n == ctrl.nq <= plant.nq
            assert s.h > 0 and s.t_end > s.h
    # every run of softfmu scenario paper has its own file names (paper + continuous is not
    # the variant paper_continuous)
    from softfmu.scenarios.cli import PAPER_RUNS
    from softfmu.scenarios.report import run_tag

    tags = [run_tag(load(n), v) for n, v in PAPER_RUNS]
    assert len(set(tags)) == len(tags) and "robot3d_paper+continuous" in tags


def test_scenario_errors_name_the_problem(tmp_path) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(
        ParameterError, match=r"^Unknown scenario 'nope'\. Scenarios: pendulum, planar, robot3d\.$"
    ):
        load("nope")
    with pytest.raises(
        ParameterError, match=r"^Scenario 'planar' has no variant 'x'\. Variants: continuous, high,"
    ):
        load("planar", ["x"])
    with pytest.raises(
        ParameterError,
        match=r"^Override 'nosuch\.value': the scenario has no table 'nosuch'\. Tables: controller,",
    ):
        load("planar", overrides={"nosuch.value": 1})
    bad = tmp_path / "bad.toml"
    bad.write_text("[plant\nmodel = 1", encoding="utf-8")
    with pytest.raises(ParameterError, match="is not valid TOML"):
        load(bad)
    with pytest.raises(
        ParameterError,
        match=r"^Scenario 'planar': \[plant\.params\] \(planar\) has no parameter 'mass'\. "
        r"Parameters: L0, beta, g, k, m\.$",
    ):
        load("planar", overrides={"plant.params.mass": 1.0}).plant_params()
    with pytest.raises(ParameterError, match="plant.model must be one of"):
        load("planar", overrides={"plant.model": "robot9d"}).plant_model()
    with pytest.raises(ParameterError, match=r"^Segment 2: m must be > 0 kg, got -1\.$"):
        load("planar", overrides={"plant.params.m": [0.01, -1.0, 0.01, 0.01]}).plant_params()
    with pytest.raises(ParameterError, match="controller.kind must be one of"):
        load("planar", overrides={"controller.kind": "fuzzy"}).controller()
    with pytest.raises(ParameterError, match="no regressor column name contains 'zz'"):
        load("robot3d", overrides={"controller.K_pi": {"default": 1.0, "zz": 2.0}}).controller()
    assert parse_overrides(["controller.Lambda=3", "plant.noise.seed=4", "x.y=[1, 2]"]) == {
        "controller.Lambda": 3,
        "plant.noise.seed": 4,
        "x.y": [1, 2],
    }
    with pytest.raises(ParameterError, match="--set needs KEY=VALUE"):
        parse_overrides(["Lambda"])


def test_initial_state_is_the_papers_initial_error() -> None:
    sc = load("robot3d")
    q0, qd0 = sc.initial_state(sc.plant_model())
    q_d0 = sc.reference().sample(0.0)[0]
    assert np.allclose(q_d0 - q0, [0.05] * 6 + [-0.05] * 6) and not qd0.any()
    sc = load("pendulum")
    q0, _ = sc.initial_state(sc.plant_model())
    assert np.allclose(-q0, [np.pi / 4, -np.pi / 4])  # θ_d = 0, error (π/4, −π/4)
    sc = load("planar")
    q0, _ = sc.initial_state(sc.plant_model())
    assert np.allclose(sc.reference().sample(0.0)[0] - q0, [1, -1, 1, -1])


def _tail(res, a: float, b: float) -> float:  # type: ignore[no-untyped-def]
    e = res["reference.q_d"] - res["plant.q_true"][:, : res["reference.q_d"].shape[1]]
    sel = (res.t >= a) & (res.t < b)
    return float(np.sqrt(np.mean(e[sel] ** 2)))


def test_scenario3_tracks_bounded_and_recovers() -> None:
    sc = load("robot3d")
    res = sc.run()
    m = sc.metrics(res)
    assert res.status == "ok"
    assert _tail(res, 20, 50) < 0.5 * _tail(res, 0, 10)  # converging
    assert m.rms_e < 0.06 and m.rms_e_dist < 0.06  # measured 0.048, 0.042
    assert m.pi_hat_max < 100  # bounded (measured 54)
    assert _tail(res, 80, 100) < _tail(res, 50, 55)  # recovers after the 5 N payload
    # the paper's Fig. 5 metric from the arrays: ‖e(t)‖₂ over the 12 coordinates, averaged over
    # [20, 50) and [70, 100] s (measured 0.160 and 0.147)
    e = np.linalg.norm(res["reference.q_d"] - res["plant.q_true"], axis=1)
    assert m.e_norm == pytest.approx(e[(res.t >= 20) & (res.t < 50)].mean(), rel=1e-12)
    assert m.e_norm_dist == pytest.approx(e[res.t >= 70].mean(), rel=1e-12)
    assert m.e_norm_end == e[-1] and 0.1 < m.e_norm < 0.2


def test_scenario1_higher_gains_converge_faster() -> None:
    low, high = load("planar"), load("planar", ["high"])
    r_low, r_high = low.run(), high.run()
    assert r_low.status == r_high.status == "ok"
    m_low, m_high = low.metrics(r_low), high.metrics(r_high)
    assert m_high.rms_e < 0.25 * m_low.rms_e  # measured 0.027 vs 0.18
    for r in (r_low, r_high):
        assert _tail(r, 15, 25) < 0.6 * _tail(r, 0, 5)
    assert m_high.rms_e_dist < 0.1 and m_high.pi_hat_max < 10


@pytest.mark.parametrize(
    # measured RMS θ0 over [100, 125) and [170, 200) s: 0.085/0.10, 0.009/0.017, 0.010/0.012
    "variants, final",
    [((), 0.15), (("k4",), 0.03), (("k4", "pcc"), 0.03)],
)
def test_scenario2_pendulum_reaches_upright(variants: tuple[str, ...], final: float) -> None:
    """From (θ0, θ1) = (−π/4, π/4) the pendulum falls, whips and comes back upright (θ_d = 0):
    RMS θ0 small before the disturbance at 125 s and again after it.  (The k = 1 PCC plant with
    the paper's gains is still recovering at 200 s — see docs/scenarios.md — and is not asserted.)"""
    sc = load("pendulum", list(variants))
    res = sc.run()
    assert res.status == "ok"
    assert _tail(res, 100, 125) < final
    assert _tail(res, 170, 200) < final
    assert sc.metrics(res).pi_hat_max < 5


def test_adaptive_beats_the_baselines_with_50_percent_error_planar() -> None:
    rows = {r["controller"]: r for r in compare("planar", ["high"], 1.5)}
    adaptive = rows.pop("slotine_li")
    assert adaptive["status"] == "ok"
    for r in rows.values():
        assert r["status"] != "ok" or r["rms_e"] > 5 * adaptive["rms_e"]


@pytest.mark.parametrize(
    "name, variants, bound",
    [
        ("planar", (), 1e-3),  # the default tier: one scenario's whole run twice (~10 s of CPU)
        pytest.param("planar", ("high",), 1e-3, marks=pytest.mark.integration),
        pytest.param("pendulum", (), 1e-3, marks=pytest.mark.integration),
        pytest.param("pendulum", ("k4",), 1e-3, marks=pytest.mark.integration),
        pytest.param("robot3d", (), 1e-4, marks=pytest.mark.slow),
    ],
)
def test_scenario_tolerances_are_accurate(name: str, variants: tuple[str, ...], bound: float) -> None:
    """The plant tolerances of the scenario data (chosen from an accuracy study, docs/scenarios.md
    "Scenario choices") against a run at rtol 1e-9, atol 1e-11: the true state within
    ``bound`` (rad or m; the noise is 0.032) over the whole run, every metric within 1 %."""
    study = accuracy(name, variants)
    assert study["reference"]["status"] == "ok"
    (p,) = study["points"]
    sc = load(name, list(variants))
    integ = sc.data["plant"]["integrator"]
    assert (p.rtol, p.atol) == (integ["rtol"], integ["atol"])
    assert p.status == "ok" and p.state_error < bound and p.metric_change < 1e-2
    assert p.state_error_late <= p.state_error and p.substeps_per_step >= 1


def test_accuracy_study_measures_what_it_says(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """The study's numbers from an independent computation (two explicit runs), a looser point
    is less accurate and cheaper, the command writes its table, JSON and plot, and bad
    tolerances are refused."""
    over = {"experiment.stop": 3.0}
    study = accuracy("planar", (), [(1e-6, 1e-6), (1e-4, 1e-4)], overrides=over)
    tight = load("planar", [], {**over, "plant.integrator.rtol": 1e-9, "plant.integrator.atol": 1e-11}).run()
    own = load("planar", [], {**over, "plant.integrator.rtol": 1e-6, "plant.integrator.atol": 1e-6}).run()
    fine, coarse = study["points"]
    assert fine.state_error == np.abs(own["plant.q_true"] - tight["plant.q_true"]).max()
    assert coarse.state_error > fine.state_error and coarse.substeps_per_step < fine.substeps_per_step
    cmd = ["scenario", "accuracy", "planar", "--set", "experiment.stop=1.0", "--out", str(tmp_path)]
    assert cli_main(cmd) == 0
    assert {f.name for f in tmp_path.iterdir()} == {f"planar_accuracy.{e}" for e in ("md", "json", "png")}
    with pytest.raises(ParameterError, match="^Accuracy: rtol must be > 0, got -1"):
        accuracy("planar", (), [(-1.0, 1e-6)], overrides=over)
    assert cli_main(["scenario", "accuracy", "planar", "--point", "1e-6"]) == 1


def test_scenario3_paper_gains_run_stably_short() -> None:
    # the paper's Λ, K_d, K_π on the rod-inertia plant, Gauss–Seidel at 0.25 ms, first 2 s
    # (measured RMS e over [1, 2) s: 0.065 with noise 0.032; ‖π̂‖ 23 at 4 s)
    sc = load("robot3d", ["paper"], {"experiment.stop": 2.0})
    res = sc.run()
    assert res.status == "ok" and res.info["scheme"] == "gauss-seidel" and res.info["h"] == 0.00025
    assert np.allclose(np.diff(res.t), 0.005)  # rows every 20 steps
    assert _tail(res, 1, 2) < 0.1
    assert sc.metrics(res).pi_hat_max < 50


@pytest.mark.slow
def test_scenario1_uniform_adaptation_gain_tracks_all_segments_in_the_continuous_loop() -> None:
    # K_π = 0.1 on every column (no knowledge of the parameters' magnitudes), K_d = 0.5 > β:
    # measured RMS 0.051 / 0.028, per-segment max |e| over [15, 25) s 0.10, 0.06, 0.09, 0.11
    sc = load("planar", ["uniform"])
    res = sc.run()
    m = sc.metrics(res)
    assert res.status == "ok" and res.info["loop"] == "continuous"
    assert m.rms_e < 0.07 and m.rms_e_dist < 0.05
    e = res["reference.q_d"] - res["plant.q_true"]
    sel = (res.t >= 15) & (res.t < 25)
    assert np.abs(e[sel]).max(axis=0).max() < 0.16


@pytest.mark.slow
def test_scenario3_paper_gains_full_run() -> None:
    # 100 s, 400 000 steps of 0.25 ms; measured RMS e 0.0120 over [20, 50), 0.0112 over
    # [70, 100] s; mean ‖e‖₂ 0.039 and 0.038; max ‖π̂‖ 67 (still creeping up at 100 s)
    sc = load("robot3d", ["paper"])
    res = sc.run()
    m = sc.metrics(res)
    assert res.status == "ok"
    assert m.rms_e < 0.016 and m.rms_e_dist < 0.016
    assert m.e_norm < 0.055 and m.pi_hat_max < 120
    assert m.rms_e < 0.5 * load("robot3d").metrics(load("robot3d").run()).rms_e  # ~4x the default's


@pytest.mark.slow
def test_scenario3_paper_plant_and_gains_track_in_the_continuous_loop() -> None:
    # point masses + Λ = 7, K_d = 13, K_π = 2: the sampled loop is unstable down to 1 µs; the
    # continuous one tracks the whole 100 s (measured: RMS 0.065 over [1, 2), 0.029 over
    # [8, 10), 0.0121 over [20, 50), 0.0117 over [70, 100]; mean ‖e‖₂ 0.040 and 0.040; max
    # ‖π̂‖ 60; 28 substeps per 5 ms interval; ~25 min on the loaded development machine)
    sc = load("robot3d", ["paper_continuous"])
    res = sc.run()
    m = sc.metrics(res)
    assert res.status == "ok" and res.info["loop"] == "continuous" and res.t[-1] == 100.0
    assert _tail(res, 8, 10.001) < 0.045 and _tail(res, 8, 10.001) < 0.7 * _tail(res, 1, 2)
    assert m.rms_e < 0.016 and m.rms_e_dist < 0.016 and m.e_norm < 0.055
    assert m.pi_hat_max < 120
