"""The sampled closed loop, the plant wrapper and the loop stability check (softfmu.sim)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from softfmu import (
    Controller,
    ControllerOutput,
    Disturbance,
    IntegratorSettings,
    Noise,
    ParameterError,
    PCCPendulum,
    PDPlus,
    PendulumParams,
    PlanarParams,
    PlanarPCC,
    Plant,
    Reference,
    SlotineLi,
    StateError,
    loop_stability,
    max_stable_step,
    metrics,
    simulate,
)


@pytest.fixture(scope="module")
def planar() -> PlanarPCC:
    return PlanarPCC(PlanarParams.uniform(2, m=0.05, L0=0.2, k=0.5, beta=0.2))


def _loop(model: PlanarPCC, scheme: str, seed: int = 0, q_std: float = 0.01):
    plant = Plant(model, [0.3, -0.2], None, Noise(q_std=q_std, seed=seed), Disturbance(0.1, (1.0, 0.0), 0.1))
    ctrl = SlotineLi(model, 2.0, 0.05, 0.5)
    ref = Reference.constant([0.1, 0.2])
    return plant, ctrl, ref, simulate(plant, ctrl, ref, 0.01, 0.3, scheme)


@pytest.mark.parametrize("scheme", ["jacobi", "gauss-seidel"])
def test_loop_follows_the_cosimulation_exchange(planar: PlanarPCC, scheme: str) -> None:
    """Replaying the recorded exchange step by step reproduces every row exactly: the
    controller sees the plant's output at t_k; the plant gets the controller's output at t_k
    (Jacobi: computed one step earlier, 0 at t_0) or the one just computed (Gauss–Seidel)."""
    _, _, ref, res = _loop(planar, scheme)
    plant = Plant(planar, [0.3, -0.2], None, Noise(q_std=0.01, seed=0), Disturbance(0.1, (1.0, 0.0), 0.1))
    ctrl = SlotineLi(planar, 2.0, 0.05, 0.5)
    tau_prev = np.zeros(2)
    for k in range(len(res.t) - 1):
        assert np.array_equal(plant.q, res["plant.q"][k])
        assert np.array_equal(tau_prev, res["controller.tau"][k])
        out = ctrl.step(plant.q, plant.qd, *ref.sample(res.t[k]), 0.01)
        plant.step(0.01, out.tau if scheme == "gauss-seidel" else tau_prev)
        plant.t = res.t[k + 1]
        tau_prev = out.tau
    assert np.array_equal(plant.q_true, res["plant.q_true"][-1])
    assert np.array_equal(ctrl.pi_hat, res["controller.pi_hat"][-1])


def test_noise_is_seeded_and_disturbance_switches_on(planar: PlanarPCC) -> None:
    a = _loop(planar, "jacobi", seed=5)[3]
    b = _loop(planar, "jacobi", seed=5)[3]
    c = _loop(planar, "jacobi", seed=6)[3]
    assert np.array_equal(a.table(), b.table())
    assert not np.array_equal(a["plant.q"], c["plant.q"])
    noise = a["plant.q"] - a["plant.q_true"]
    assert 0.005 < noise.std() < 0.02
    quiet = _loop(planar, "jacobi", q_std=0.0)[3]
    assert np.array_equal(quiet["plant.q"], quiet["plant.q_true"])
    # the disturbance: rows before t = 0.1 s equal a run without it
    plant = Plant(planar, [0.3, -0.2], None, Noise(q_std=0.0))
    free = simulate(plant, SlotineLi(planar, 2.0, 0.05, 0.5), Reference.constant([0.1, 0.2]), 0.01, 0.3)
    before = free.t <= 0.1 + 1e-12
    assert np.array_equal(free["plant.q_true"][before], quiet["plant.q_true"][before])
    assert not np.allclose(free["plant.q_true"][-1], quiet["plant.q_true"][-1])


def test_plant_state_roundtrip_reproduces_the_future(planar: PlanarPCC) -> None:
    plant = Plant(planar, [0.3, -0.2], None, Noise(q_std=0.02, qd_std=0.1, seed=3))
    for _ in range(5):
        plant.step(0.01, [0.01, -0.02])
    saved = plant.get_state()
    first = [(plant.step(0.01, [0.02, 0.0]), plant.y.copy())[1] for _ in range(5)]
    plant.set_state(saved)
    again = [(plant.step(0.01, [0.02, 0.0]), plant.y.copy())[1] for _ in range(5)]
    assert np.array_equal(np.array(first), np.array(again))


def test_plant_rejects_bad_input(planar: PlanarPCC) -> None:
    plant = Plant(planar, [0.3, -0.2])
    with pytest.raises(StateError, match=r"^Input tau\[2\] is not finite"):
        plant.step(0.01, [0.0, math.nan])
    with pytest.raises(StateError, match=r"^Input f_ext\[3\] is not finite"):
        plant.step(0.01, [0.0, 0.0], [0, 0, math.inf, 0])
    with pytest.raises(ParameterError, match="^Noise: q_std must be >= 0"):
        Noise(q_std=-1.0)
    with pytest.raises(ParameterError, match=r"^Noise: seed must be an integer in \[0, 2\^64\)"):
        Noise(seed=1.5)  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="direction must be a finite non-zero vector"):
        Disturbance(1.0, (0.0, 0.0), 0.0)


def test_divergence_is_recorded_not_raised(planar: PlanarPCC) -> None:
    """K_d ≫ β on this stiff plant: the sampled loop blows up; the result says when and why
    and keeps the rows computed so far."""
    plant = Plant(planar, [0.3, -0.2], settings=IntegratorSettings(max_substeps=2000))
    res = simulate(plant, PDPlus(planar, 5.0, 50.0), Reference.constant([0.0, 0.0]), 0.01, 2.0)
    assert res.status == "diverged" and "t = " in res.message
    assert 1 < len(res.t) < 201 and np.all(np.isfinite(res["plant.q_true"][:-1]))
    m = metrics(res, 0.0)
    assert m.diverged


def test_bad_loop_arguments(planar: PlanarPCC) -> None:
    plant = Plant(planar, [0.0, 0.0])
    ctrl = SlotineLi(planar, 1.0, 0.05, 0.1)
    with pytest.raises(ParameterError, match="^Scheme must be one of"):
        simulate(plant, ctrl, Reference.constant([0, 0]), 0.01, 0.1, "random")
    with pytest.raises(ParameterError, match="^Reference has 1 channels, the controller 2 coordinates\\.$"):
        simulate(plant, ctrl, Reference.constant([0]), 0.01, 0.1)
    with pytest.raises(ParameterError, match="^Stop time must be at least one step"):
        simulate(plant, ctrl, Reference.constant([0, 0]), 0.01, 0.001)


def test_metrics_on_a_known_signal(planar: PlanarPCC) -> None:
    res = _loop(planar, "jacobi")[3]
    t = res.t
    e = res["reference.q_d"] - res["plant.q_true"]
    m = metrics(res, 0.1, 0.2, 0.05)
    sel = (t >= 0.1) & (t < 0.2)
    assert m.rms_e == pytest.approx(float(np.sqrt(np.mean(e[sel] ** 2))))
    assert m.e_dist_peak == pytest.approx(float(np.abs(e[t >= 0.2]).max()))
    assert m.pi_hat_max == pytest.approx(float(np.linalg.norm(res["controller.pi_hat"], axis=1).max()))


# -- sampled-loop stability ------------------------------------------------------------------
def test_stability_check_predicts_the_simulation(planar: PlanarPCC) -> None:
    """ρ < 1 ⇔ a small perturbation of the equilibrium decays in the simulated loop."""
    for Kd, expect_stable in ((0.05, True), (5.0, False)):
        ctrl = PDPlus(planar, 2.0, Kd)
        st = loop_stability(planar, ctrl, 0.01)
        assert st.stable is expect_stable and st.equilibrium_residual < 1e-10
        plant = Plant(planar, [1e-4, -1e-4], settings=IntegratorSettings(max_substeps=5000))
        res = simulate(plant, PDPlus(planar, 2.0, Kd), Reference.constant([0.0, 0.0]), 0.01, 1.0)
        grew = res.status != "ok" or bool(np.abs(res["plant.q_true"][-1]).max() > 1e-3)
        assert grew is (not expect_stable)


class _PD(Controller):
    """τ = −K_p q − K_d q̇ (no model, no state): a loop simple enough to do by hand."""

    def __init__(self, model: PCCPendulum, Kp: float, Kd: float) -> None:
        super().__init__(model)
        self.Kp, self.Kd = Kp, Kd

    def output(self, q, qd, q_d, qd_d, qdd_d) -> ControllerOutput:  # type: ignore[no-untyped-def]
        q, qd, q_d, qd_d, qdd_d = self._inputs(q, qd, q_d, qd_d, qdd_d)
        return ControllerOutput(-self.Kp * q - self.Kd * qd, q_d - q, qd_d - qd)


@pytest.mark.parametrize("scheme", ["gauss-seidel", "jacobi"])
def test_stability_of_a_scalar_loop_matches_the_closed_form(scheme: str) -> None:
    """b q̈ + β q̇ + k q = τ with τ = −K_p q − K_d q̇ held over h: the spectral radius equals
    that of the ZOH map built by hand (Jacobi: with the one-sample delay state)."""
    import scipy.linalg as sla

    m = PCCPendulum(PendulumParams.uniform(k=4.0, g=(0.0, 0.0)))
    b = float(m.B(np.zeros(1))[0, 0])
    k, beta = float(m.K[0, 0]), float(m.D[0, 0])
    Kp, Kd, h = 2.0, 0.3, 0.05
    st = loop_stability(m, _PD(m, Kp, Kd), h, scheme=scheme)
    F = np.array([[0.0, 1.0], [-k / b, -beta / b]])
    Gm = np.array([[0.0], [1.0 / b]])
    E = sla.expm(np.block([[F, Gm], [np.zeros((1, 3))]]) * h)
    Phi, Gam = E[:2, :2], E[:2, 2:]
    Kx = np.array([[-Kp, -Kd]])
    if scheme == "gauss-seidel":
        M = Phi + Gam @ Kx
    else:
        M = np.block([[Phi, Gam], [Kx, np.zeros((1, 1))]])
    assert st.rho == pytest.approx(max(abs(np.linalg.eigvals(M))), rel=1e-7)
    assert st.n_neutral == 0


def test_max_stable_step_brackets_the_boundary(planar: PlanarPCC) -> None:
    ctrl = PDPlus(planar, 2.0, 0.3)  # K_d > β: stable only for small h
    h_max = max_stable_step(planar, ctrl, 1e-5, 1.0, scheme="gauss-seidel", n_grid=13)
    assert 0 < h_max < 1.0
    assert loop_stability(planar, ctrl, 0.9 * h_max, scheme="gauss-seidel").stable
    assert not loop_stability(planar, ctrl, 1.2 * h_max, scheme="gauss-seidel").stable


def test_record_every_keeps_every_kth_row_and_the_last() -> None:
    from softfmu.scenarios import load

    full = load("pendulum", [], {"experiment.stop": 1.0}).run()
    thin = load("pendulum", [], {"experiment.stop": 1.0, "experiment.record_every": 7}).run()
    idx = np.unique(np.r_[np.arange(0, len(full.t), 7), len(full.t) - 1])
    assert np.array_equal(full.t[idx], thin.t)
    for key, v in full.signals.items():
        assert np.array_equal(v[idx], thin[key]), key
    with pytest.raises(ParameterError, match="experiment.record_every must be a positive integer"):
        load("pendulum", [], {"experiment.record_every": 0}).run()


def test_to_csv_reports_its_progress_and_writes_the_same_bytes(tmp_path):
    """softfmu scenario run's CSV writing shows progress: to_csv calls back after every block
    with the fraction of rows written, up to 1, and writes what it writes without a callback."""
    from softfmu.sim.closed_loop import ClosedLoopResult

    t = 0.005 * np.arange(5001)
    signals = {"plant.q": np.column_stack([np.sin(t), np.cos(t)]), "controller.tau": t[:, None] ** 2}
    res = ClosedLoopResult(t, signals)
    fractions: list[float] = []
    with_bar = res.to_csv(tmp_path / "a.csv", progress=fractions.append)
    plain = res.to_csv(tmp_path / "b.csv")
    assert with_bar.read_bytes() == plain.read_bytes()
    assert len(fractions) == 3 and fractions == sorted(fractions) and fractions[-1] == 1.0
    assert len(plain.read_text(encoding="utf-8").splitlines()) == 5002
