"""What each scenario variant shows, where no other test asserts it (issue 13): full-length runs
in the integration tier; scenario 3's continuous loop on the rod-inertia plant among the long
validations (``slow``).  The measured values are in docs/scenarios.md ("Results")."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from softfmu.scenarios import cli, load
from softfmu.sim.stability import loop_stability


def _rms(res, a: float, b: float) -> float:  # type: ignore[no-untyped-def]
    e = res["reference.q_d"] - res["plant.q_true"][:, : res["reference.q_d"].shape[1]]
    sel = (res.t >= a) & (res.t < b)
    return float(np.sqrt(np.mean(e[sel] ** 2)))


@pytest.mark.integration
def test_scenario3_point_masses_diverge_through_the_adaptation() -> None:
    # variant point_mass: the default gains at 5 ms (Jacobi) on the paper's point masses.
    # Measured: diverged at 0.35 s, ‖π̂‖ in the hundreds; not the linear loop at π̂ = π(p), which
    # is stable at that h (ρ = 0.99975), but the estimate on the way there (ρ = 1.0038 at π̂ = 0,
    # and B̂ overestimating the light modes while π̂ adapts); without adaptation (K_π = 0) the same
    # loop runs
    sc = load("robot3d", ["point_mass"])
    res = sc.run()
    assert res.status == "diverged" and res.t[-1] < 2.0
    assert np.linalg.norm(res["controller.pi_hat"], axis=1).max() > 100
    plant = sc.plant_model()
    assert loop_stability(plant, sc.controller(), sc.h, z_star=plant.pi(), scheme="jacobi").stable
    assert not loop_stability(plant, sc.controller(), sc.h, scheme="jacobi").stable  # at π̂ = 0
    frozen = load("robot3d", ["point_mass"], {"controller.K_pi": 0.0, "experiment.stop": 5.0}).run()
    assert frozen.status == "ok" and frozen.t[-1] == 5.0


@pytest.mark.integration
def test_scenario3_sideways_push_needs_a_shorter_step() -> None:
    # 5 N horizontal on every tip from 50 s, default gains: at 5 ms the loop diverges 3.9 s after
    # the push (measured); at 1 ms it holds (measured RMS e over [50, 55) 0.197, [55, 60) 0.124,
    # peak 0.48; over [70, 100] s 0.098)
    side = {"plant.disturbance.direction": [1.0, 0.0, 0.0], "experiment.stop": 60.0}
    res = load("robot3d", [], side).run()
    assert res.status == "diverged" and 50.0 < res.t[-1] < 60.0
    res = load("robot3d", [], {**side, "experiment.step": 0.001}).run()
    assert res.status == "ok" and res.t[-1] == 60.0
    assert _rms(res, 55, 60) < 0.18 and _rms(res, 55, 60) < _rms(res, 50, 55)


@pytest.mark.integration
def test_scenario2_regressor_and_plant_variants() -> None:
    # measured (200 s): the consistent regressor diverges on the affine plant with k = 1 at
    # 21.4 s; with k = 4 it leaves an offset after the disturbance (RMS 0.083 against 0.0175 for
    # the printed one); the PCC plant with k = 1 and the paper's gains is still recovering at
    # 200 s (θ0 = −1.26 rad; RMS 1.88 / 1.35)
    res = load("pendulum", ["consistent"]).run()
    assert res.status == "diverged" and 15.0 < res.t[-1] < 30.0
    printed, consistent = load("pendulum", ["k4"]), load("pendulum", ["consistent", "k4"])
    m_p, m_c = printed.metrics(printed.run()), consistent.metrics(consistent.run())
    assert not m_p.diverged and not m_c.diverged
    assert m_c.rms_e_dist > 3 * m_p.rms_e_dist and m_p.rms_e_dist < 0.025
    res = load("pendulum", ["pcc"]).run()
    assert res.status == "ok" and res.t[-1] == 200.0
    assert 0.5 < abs(res["plant.q_true"][-1, 0]) < 3.0  # not upright, not fallen over


@pytest.mark.integration
def test_scenario1_sideways_push() -> None:
    # measured (high gains): RMS e after the disturbance 0.103 sideways against 0.056 along
    # gravity (the regressor has no column for a sideways force)
    down, side = load("planar", ["high"]), load("planar", ["high", "push"])
    m_d, m_s = down.metrics(down.run()), side.metrics(side.run())
    assert not m_d.diverged and not m_s.diverged
    assert m_s.rms_e == m_d.rms_e  # the same run until the disturbance
    assert 1.5 * m_d.rms_e_dist < m_s.rms_e_dist < 0.15


@pytest.mark.integration
def test_scenario_paper_rows_are_the_same_in_worker_processes(
    tmp_path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:  # type: ignore[no-untyped-def]
    """``softfmu scenario paper --jobs 2`` prints the rows of ``--jobs 1`` in the same order with
    the same metrics (only the time cells differ), and each row is ``softfmu scenario run``'s."""
    runs = (("pendulum", ("k4", "pcc")), ("pendulum", ("k4",)))
    monkeypatch.setattr(cli, "PAPER_RUNS", runs)
    monkeypatch.setattr(cli, "PAPER_COMPARISONS", ())
    rows = {}
    for jobs in (1, 2):
        args = argparse.Namespace(
            out=str(tmp_path / str(jobs)), jobs=jobs, quiet=True, ssp_dir=str(tmp_path), error=1.5
        )
        assert cli._paper(args) == 0
        out = capsys.readouterr().out
        rows[jobs] = [ln.split(" | ")[:-4] for ln in out.splitlines() if ln.startswith("| pendulum |")]
    assert rows[1] == rows[2] and [r[1] for r in rows[1]] == ["k4 pcc", "k4"]
    sc = load("pendulum", ["k4", "pcc"])
    m = sc.metrics(sc.run())
    assert rows[1][0][5] == f"{m.rms_e:.4g}" and rows[1][0][6] == f"{m.rms_e_dist:.4g}"
    with pytest.raises(Exception, match="--jobs must be at least 1, got 0"):
        cli._paper(argparse.Namespace(out=str(tmp_path), jobs=0, quiet=True, ssp_dir=".", error=1.5))


@pytest.mark.slow
def test_scenario3_rod_inertia_default_gains_in_the_continuous_loop() -> None:
    # the default gains on the rod-inertia plant, sampled (5 ms, Jacobi) against the continuous
    # loop (rows every 5 ms): measured RMS e 0.0478 / 0.0427 sampled, 0.0482 / 0.0434
    # continuous; 46 301 substeps (2.3 per interval)
    sc = load("robot3d", ["continuous"])
    res = sc.run()
    m = sc.metrics(res)
    assert res.status == "ok" and res.info["loop"] == "continuous" and res.t[-1] == 100.0
    base = load("robot3d")
    m_s = base.metrics(base.run())
    assert m.rms_e < 0.06 and m.rms_e_dist < 0.06 and m.pi_hat_max < 100
    assert m.rms_e == pytest.approx(m_s.rms_e, rel=0.05) and m.rms_e_dist == pytest.approx(
        m_s.rms_e_dist, rel=0.05
    )


@pytest.mark.slow
def test_scenario3_rod_inertia_paper_gains_in_the_continuous_loop() -> None:
    # -v paper -v continuous: the paper's gains on the rod-inertia plant, rows every 5 ms;
    # measured RMS e 0.0120 / 0.0118 (sampled at 0.25 ms: 0.0120 / 0.0112), mean ‖e‖₂ 0.040 /
    # 0.040, max ‖π̂‖ 60.5; 336 310 substeps (16.8 per interval)
    sc = load("robot3d", ["paper", "continuous"])
    res = sc.run()
    m = sc.metrics(res)
    assert res.status == "ok" and res.info["loop"] == "continuous" and res.t[-1] == 100.0
    assert m.rms_e < 0.016 and m.rms_e_dist < 0.016 and m.e_norm < 0.055 and m.pi_hat_max < 120
