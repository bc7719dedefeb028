"""One segment's closed forms (docs/model.md §1): exponential map, arc CoM, actuation matrix."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.linalg import expm

from softfmu.symbolic import pcc3d, smooth

_q = ca.SX.sym("q", 3)
_L = ca.SX.sym("L")
SEG = ca.Function(
    "seg",
    [_q, _L],
    [
        pcc3d.rotation(_q[0], _q[1]),
        pcc3d.translation(_q[0], _q[1], _L),
        pcc3d.arc_com(_q[0], _q[1], _L),
        pcc3d.actuation_block(_q[0], _q[1], _L),
    ],
)


def seg(q: np.ndarray, L: float) -> tuple[np.ndarray, ...]:
    return tuple(np.array(v) for v in SEG(q, L))


def arc_twist_T(dx: float, dy: float, L: float) -> np.ndarray:
    """exp of the constant twist of the arc: ω = (Δy, −Δx, 0) per unit s, v = (0, 0, L)."""
    w = np.array([dy, -dx, 0.0])
    X = np.zeros((4, 4))
    X[:3, :3] = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    X[:3, 3] = [0, 0, L]
    return expm(X)


def directions(rng: np.random.Generator, n: int) -> np.ndarray:
    a = rng.uniform(0, 2 * np.pi, n)
    return np.c_[np.cos(a), np.sin(a)]


CASES_DELTA = [1e-3, 1e-6, 1e-9, 0.0]


@pytest.mark.parametrize("delta", [*CASES_DELTA, "random"])
def test_tip_frame_is_exponential_of_arc_twist(delta: object) -> None:
    rng = np.random.default_rng(1)
    for d in directions(rng, 8):
        mag = rng.uniform(0.05, 3.0) if delta == "random" else float(delta)  # type: ignore[arg-type]
        dx, dy = mag * d
        L = rng.uniform(0.3, 2.0)
        R, t, _, _ = seg(np.array([dx, dy, 0.0]), L)
        T = arc_twist_T(dx, dy, L)
        assert np.abs(R - T[:3, :3]).max() < 1e-14
        assert np.abs(t.ravel() - T[:3, 3]).max() < 1e-14 * L * 10


def test_convention_c_minus_example() -> None:
    _, t, _, _ = seg(np.array([0.5, 0.0, 0.0]), 1.0)
    assert np.allclose(t.ravel(), [-0.2448348762, 0.0, 0.9588510772], atol=1e-9)


@pytest.mark.parametrize("delta", [*CASES_DELTA, "random"])
def test_com_equals_arc_quadrature(delta: object) -> None:
    rng = np.random.default_rng(2)
    s, wts = np.polynomial.legendre.leggauss(30)
    s, wts = (s + 1) / 2, wts / 2
    for d in directions(rng, 6):
        mag = rng.uniform(0.05, 3.0) if delta == "random" else float(delta)  # type: ignore[arg-type]
        dx, dy = mag * d
        L = rng.uniform(0.3, 2.0)
        pts = np.array([seg(np.array([si * dx, si * dy, 0.0]), si * L)[1].ravel() for si in s])
        c = seg(np.array([dx, dy, 0.0]), L)[2].ravel()
        assert np.abs(c - wts @ pts).max() < 1e-15 * 10 * L


def test_limits_at_straight_configuration() -> None:
    R, t, c, A = seg(np.zeros(3), 2.0)
    assert np.array_equal(R, np.eye(3))
    assert np.allclose(t.ravel(), [0, 0, 2.0], atol=0) and np.allclose(c.ravel(), [0, 0, 1.0], atol=0)
    assert np.array_equal(A, [[0, -1, 0], [1, 0, 0], [0, 0, 1]])


@pytest.mark.parametrize("delta", [0.0, 1e-9, 1e-6, 1e-3, 0.3, 1.0, 2.5, 3.1])
def test_det_A_is_sinc_squared(delta: float) -> None:
    rng = np.random.default_rng(3)
    for d in directions(rng, 5):
        dx, dy = delta * d
        A = seg(np.array([dx, dy, rng.uniform(-0.2, 0.2)]), 1.0)[3]
        sinc = np.sinc(delta / np.pi)
        assert abs(np.linalg.det(A) - sinc**2) < 1e-14


def _fd_jacobians(q: np.ndarray, L0: float, eps: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """Central differences: body angular Jacobian of the tip frame and linear Jacobian of its
    origin, both in the parent frame S_{i−1}."""
    Jw, Jv = np.zeros((3, 3)), np.zeros((3, 3))
    R0 = seg(q, L0 + q[2])[0]
    for k in range(3):
        e = np.zeros(3)
        e[k] = eps
        Rp, tp, _, _ = seg(q + e, L0 + q[2] + e[2])
        Rm, tm, _, _ = seg(q - e, L0 + q[2] - e[2])
        dR = (Rp - Rm) / (2 * eps)
        S = dR @ R0.T  # spatial angular velocity, parent frame
        Jw[:, k] = [S[2, 1], S[0, 2], S[1, 0]]
        Jv[:, k] = ((tp - tm) / (2 * eps)).ravel()
    return Jw, Jv


def test_A_columns_are_tip_torque_and_tangent_force_maps() -> None:
    """A_i = [J_ωᵀ x_i, J_ωᵀ y_i, J_vᵀ z_i]: torques about the tip's own x, y axes and a force
    along its tangent z_i (all expressed in S_{i−1})."""
    rng = np.random.default_rng(4)
    for _ in range(10):
        q = np.r_[rng.uniform(-1.5, 1.5, 2), rng.uniform(-0.3, 0.3)]
        L0 = rng.uniform(0.5, 1.5)
        R, _, _, A = seg(q, L0 + q[2])
        Jw, Jv = _fd_jacobians(q, L0)
        expected = np.c_[Jw.T @ R[:, 0], Jw.T @ R[:, 1], Jv.T @ R[:, 2]]
        assert np.abs(A - expected).max() < 5e-9


@pytest.mark.parametrize(
    "fn, exact",
    [
        (smooth.sinc_w, lambda x: np.sin(x) / x),
        (smooth.g_w, lambda x: (x - np.sin(x)) / x**3),
        (smooth.u_w, lambda x: (np.sin(x) / x - np.cos(x)) / x**2),
        (smooth.cos_w, np.cos),
    ],
)
def test_series_and_closed_form_agree_at_switch(fn: object, exact: object) -> None:
    w = ca.SX.sym("w")
    F = ca.Function("f", [w], [fn(w)])  # type: ignore[operator]
    dF = ca.Function("df", [w], [ca.jacobian(fn(w), w)])  # type: ignore[operator]
    for x in [0.999999, 1.0, 1.000001, 0.5, 2.0]:
        assert abs(float(F(x * x)) - exact(x)) < 2e-16  # type: ignore[operator]
    # derivative continuous across the switch and finite at 0
    assert abs(float(dF(1 - 1e-12)) - float(dF(1 + 1e-12))) < 1e-10
    assert np.isfinite(float(dF(0.0)))
