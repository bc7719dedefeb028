"""The continuous-time closed loop (Theorem 1 as stated, issue 13 item 3)."""

from __future__ import annotations

import numpy as np
import pytest

from softfmu.errors import ParameterError
from softfmu.scenarios import load

_TIGHT = {"plant.integrator.rtol": 1e-9, "plant.integrator.atol": 1e-11}
_LOOP_TIGHT = {"experiment.loop_rtol": 1e-9, "experiment.loop_atol": 1e-11}


def _sampled_minus_continuous(name, variants, over, steps, t_out):  # type: ignore[no-untyped-def]
    cont = load(name, variants, {**over, **_TIGHT, **_LOOP_TIGHT, "experiment.step": t_out})
    cont = cont.run(loop="continuous")
    assert cont.status == "ok", cont.message
    out = []
    for h in steps:
        s = load(
            name, variants, {**over, **_TIGHT, "experiment.step": h, "experiment.scheme": "gauss-seidel"}
        )
        res = s.run(loop="sampled")
        assert res.status == "ok", res.message
        k = int(round(t_out / h))
        out.append(
            max(
                np.abs(res["plant.q_true"][::k] - cont["plant.q_true"]).max(),
                np.abs(res["controller.pi_hat"][::k] - cont["controller.pi_hat"]).max(),
            )
        )
    return np.array(out), cont


def test_continuous_equals_sampled_as_h_goes_to_zero_pendulum() -> None:
    # the PCC pendulum with k = 4 (stable sampled at every h here), no noise, 1 s
    over = {"plant.noise.q_std": 0.0, "experiment.stop": 1.0}
    d, cont = _sampled_minus_continuous("pendulum", ["pcc", "k4"], over, (2e-3, 1e-3, 5e-4), 0.02)
    # measured: 2.0e-4, 9.8e-5, 4.9e-5 (first order: the sampled law holds τ and π̂ over h)
    assert d[-1] < 1e-4
    assert np.all(d[1:] / d[:-1] == pytest.approx(0.5, abs=0.05))
    assert cont.info["loop"] == "continuous" and cont.info["substeps"] > 0


def test_continuous_loop_refuses_what_it_cannot_run() -> None:
    sc = load("pendulum", ["pcc", "k4"], {"experiment.stop": 0.04})
    with pytest.raises(ParameterError, match="experiment.loop must be one of"):
        load("pendulum", [], {"experiment.loop": "analog"}).run()
    with pytest.raises(ParameterError, match="slotine_li or pd"):
        sc.with_controller("computed_torque", Kp=1.0, Kv=2.0).run(loop="continuous")


@pytest.mark.slow
def test_continuous_equals_sampled_as_h_goes_to_zero_robot3d_paper() -> None:
    # scenario 3 with the paper's gains on the rod-inertia plant (sampled stable below 0.73 ms)
    over = {"plant.noise.q_std": 0.0, "experiment.stop": 0.5, "experiment.record_every": 1}
    d, _ = _sampled_minus_continuous("robot3d", ["paper"], over, (2.5e-4, 1.25e-4), 0.005)
    # measured (max over q and π̂, 0.5 s): 5.2e-3, 2.6e-3 (and 1.3e-3 at 62.5 µs): first order
    assert d[-1] < 4e-3 and d[1] / d[0] == pytest.approx(0.5, abs=0.05)


@pytest.mark.slow
def test_continuous_equals_sampled_as_h_goes_to_zero_planar() -> None:
    # scenario 1 with the high gains (K_d < β: the sampled loop is stable at every h), no noise
    over = {"plant.noise.q_std": 0.0, "plant.noise.qd_std": 0.0, "experiment.stop": 0.2}
    d, _ = _sampled_minus_continuous("planar", ["high"], over, (2e-3, 1e-3, 5e-4), 0.02)
    # measured (max over q and π̂, 0.2 s): 1.15e-2, 5.1e-3, 2.4e-3 (ratios 0.45, 0.46: first order)
    assert d[-1] < 5e-3 and np.all(d[1:] / d[:-1] == pytest.approx(0.5, abs=0.1))


@pytest.mark.slow
@pytest.mark.parametrize(
    # measured (metrics windows of each scenario), sampled at the scenario's own h against the
    # continuous loop: planar high 0.027 / 0.056 against 0.022 / 0.061; pendulum k = 1
    # 0.064 / 0.099 against 0.052 / 0.072; k = 4 0.0129 / 0.0175 against 0.0130 / 0.0175
    "name, variants, bound, bound_dist",
    [
        ("planar", ("high", "continuous"), 0.035, 0.08),
        ("pendulum", ("continuous",), 0.07, 0.095),
        ("pendulum", ("k4", "continuous"), 0.02, 0.025),
    ],
)
def test_scenarios_1_and_2_track_in_the_continuous_loop(
    name: str, variants: tuple[str, ...], bound: float, bound_dist: float
) -> None:
    sc = load(name, list(variants))
    res = sc.run()
    m = sc.metrics(res)
    assert res.status == "ok" and res.info["loop"] == "continuous"
    assert m.rms_e < bound and m.rms_e_dist < bound_dist
