"""The classical (φ, θ, δL) parameterization of the same robot and its straight-shape
singularity (issue 13, item 4), next to the paper's (Δx, Δy, δL)."""

from __future__ import annotations

import numpy as np
import pytest

from softfmu.models.classical import (
    ClassicalRobot3D,
    jacobian,
    jacobian_dot,
    straight_crossing,
    to_classical,
    to_improved,
)
from softfmu.scenarios import load


@pytest.fixture(scope="module")
def model():  # type: ignore[no-untyped-def]
    return load("robot3d").plant_model()


def test_classical_model_is_the_same_robot(model) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(3)
    qc = np.tile([0.7, 0.25, 0.02], 4) + 0.05 * rng.standard_normal(12)
    qcd, tau = 0.3 * rng.standard_normal(12), rng.standard_normal(12)
    assert np.allclose(to_classical(to_improved(qc)), qc)
    cm = ClassicalRobot3D(model)
    qcdd = cm.forward_dynamics(qc, qcd, tau)
    J, Jd = jacobian(qc), jacobian_dot(qc, qcd)
    qdd = model.forward_dynamics(to_improved(qc), J @ qcd, tau)
    assert np.abs(J @ qcdd + Jd @ qcd - qdd).max() < 1e-9 * np.abs(qdd).max()
    # energy is coordinate-free: ½ q̇_cᵀ B_c q̇_c = ½ q̇ᵀ B q̇
    Bc = cm.terms(qc)["B"]
    assert 0.5 * qcd @ Bc @ qcd == pytest.approx(model.energy(to_improved(qc), J @ qcd)["T"], rel=1e-10)


def test_classical_model_is_singular_at_the_straight_shape(model) -> None:  # type: ignore[no-untyped-def]
    cm = ClassicalRobot3D(model)
    straight = to_classical(np.r_[0.0, 0.0, 0.0, np.tile([0.1, 0.1, 0.0], 3)])
    t = cm.terms(straight)
    assert np.linalg.matrix_rank(t["B"]) == 11 and np.linalg.matrix_rank(t["A"]) == 11
    assert np.linalg.det(t["A"][:3, :3]) == 0.0
    # det A_c,i = det J_i det A_i = −θ sinc²θ: → 0 linearly; the improved A stays regular
    for th in (1e-1, 1e-3, 1e-6):
        qc = straight.copy()
        qc[1] = th
        d = np.linalg.det(cm.terms(qc)["A"][:3, :3])
        assert d == pytest.approx(-th * np.sinc(th / np.pi) ** 2, rel=1e-9)
        assert abs(np.linalg.det(model.A(to_improved(qc))[:3, :3])) == pytest.approx(
            np.sinc(th / np.pi) ** 2, rel=1e-9
        )


def test_slotine_li_torque_unbounded_in_classical_coordinates_only(model) -> None:  # type: ignore[no-untyped-def]
    t = np.linspace(5.9, 6.5, 61)  # the pass near the straight shape (Δx_1 = 0 at t = 2π)
    peaks, peaks_c = [], []
    for eps in (0.01, 0.002):
        r = straight_crossing(model, eps, t)
        peaks.append(np.abs(r["tau"]).max())
        peaks_c.append(np.abs(r["tau_c"]).max())
    # measured: improved 34.3 both; classical 1.4e4 -> 3.5e5 (ε 0.01 -> 0.002, ~1/ε²)
    assert peaks[1] == pytest.approx(peaks[0], rel=0.01) and peaks[0] < 50
    assert peaks_c[0] > 100 * peaks[0] and peaks_c[1] > 10 * peaks_c[0]
    # on the reference (e = 0) both laws are the feedforward of the same motion: equal τ
    r0 = straight_crossing(model, 0.05, np.array([4.5, 6.0]), error=0.0)
    assert np.allclose(r0["tau"], r0["tau_c"], rtol=1e-8, atol=1e-8)
