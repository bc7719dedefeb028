"""The LQR gain in C (lqr.c: ZOH by expm, DARE by doubling) against scipy and python-control,
on the shipped LQR designs and on random stabilizable systems."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from softfmu.control.baselines import LQR, linearize
from softfmu.errors import ParameterError
from softfmu.fmu.controllers import ScipyLQR, dlqr_gain, dlqr_gain_c
from softfmu.models import MODELS
from softfmu.runtime import driver

pytestmark = pytest.mark.skipif(driver.shared() is None, reason="no C compiler: no runtime library")

#: the FMUs' designs (spec defaults) and the cross-check of tests/test_fmus.py
DESIGNS = [
    (kind, n, h, Q_q, Q_qd, R)
    for kind, n in (("robot3d", 4), ("planar", 4), ("pendulum_pcc", 1), ("pendulum_affine", 1))
    for h, Q_q, Q_qd, R in ((1e-3, 1.0, 0.01, 1.0), (2e-3, 2.0, 0.05, 0.5))
]


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a - b).max() / np.abs(b).max())


def _model(kind: str, n: int):  # type: ignore[no-untyped-def]
    cls = MODELS[kind]
    return cls(cls.Params.uniform(n) if n > 1 else cls.Params.uniform(k=4.0))


#: |K_C − K_scipy| / |K| reached on the shipped designs (h 1–2 ms), and why: the 3D robot's DARE
#: is ill-conditioned (closed-loop spectral radius 0.9998) and scipy's QZ solution is the less
#: accurate one (2e-7 from a 50-digit reference, C 2e-9: test_against_a_50_digit_reference); the
#: planar robot's stiff ZOH (‖F h‖₁ up to 7e4) leaves ~1e-10 in either expm; the affine
#: pendulum's gain moves by 2e-10 when Ad, Bd move by 2e-16 (C's and scipy's ZOH differ by that).
AGREEMENT = {"robot3d": 1e-6, "planar": 3e-10, "pendulum_pcc": 3e-12, "pendulum_affine": 1e-9}


def _design(kind: str, n: int, h: float, Q_q: float, Q_qd: float, R: float):  # type: ignore[no-untyped-def]
    model = _model(kind, n)
    F, G, _ = linearize(model, np.zeros(model.nq))
    nq = model.nq
    Q = np.diag(np.r_[np.full(nq, Q_q), np.full(nq, Q_qd)])
    return model, F, G, Q, np.diag(np.full(model.nu, R))


def _zoh(F: np.ndarray, G: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    nx, nu = G.shape
    M = np.zeros((nx + nu, nx + nu))
    M[:nx, :nx], M[:nx, nx:] = F * h, G * h
    E = scipy.linalg.expm(M)
    return E[:nx, :nx], E[:nx, nx:]


def _riccati_defect(Ad: np.ndarray, Bd: np.ndarray, Q: np.ndarray, R: np.ndarray, K: np.ndarray) -> float:
    """|K − (R + BᵀPB)⁻¹BᵀPA| / |K| with P the cost of the loop closed by K (a Lyapunov solve):
    zero exactly for the optimal gain."""
    Acl = Ad - Bd @ K
    P = scipy.linalg.solve_discrete_lyapunov(Acl.T, Q + K.T @ R @ K)
    K2 = np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
    return _rel(K2, K)


@pytest.mark.parametrize("kind,n,h,Q_q,Q_qd,R", DESIGNS)
def test_shipped_designs_equal_scipy_and_python_control(
    kind: str, n: int, h: float, Q_q: float, Q_qd: float, R: float
) -> None:
    model, F, G, Q, Rm = _design(kind, n, h, Q_q, Q_qd, R)
    ref = LQR(model, h, Q_q, Q_qd, R)  # python-control
    K_c = dlqr_gain_c(F, G, h, Q, Rm)
    assert K_c is not None
    K_scipy = dlqr_gain(F, G, h, Q, Rm)
    assert _rel(K_c, K_scipy) < AGREEMENT[kind]
    assert _rel(K_c, ref.K) < AGREEMENT[kind]
    Ad, Bd = _zoh(F, G, h)
    assert np.abs(np.linalg.eigvals(Ad - Bd @ K_c)).max() < 1
    assert _riccati_defect(Ad, Bd, Q, Rm, K_c) < AGREEMENT[kind]
    fmu = ScipyLQR(model, h, Q_q, Q_qd, R)  # the pythonfmu FMU's design: the C gain
    assert np.array_equal(fmu.K, K_c) and np.array_equal(fmu.u_star, ref.u_star)


@pytest.mark.slow
@pytest.mark.parametrize("kind,n", [("robot3d", 4), ("planar", 4), ("pendulum_pcc", 1)])
def test_against_a_50_digit_reference(kind: str, n: int) -> None:
    """The shipped design (h = 1 ms) against one done in 50-digit decimal arithmetic (Taylor
    expm with scaling and squaring, the doubling algorithm, exact solves): the C gain is within
    2e-8 (3D), 3e-10 (planar), 1e-12 (pendulum) of it; scipy's within 1e-6, 1e-10, 1e-12."""
    from decimal import Decimal, getcontext

    getcontext().prec = 50
    model, F, G, Q, R = _design(kind, n, 1e-3, 1.0, 0.01, 1.0)
    nx, nu = G.shape
    dec = np.vectorize(lambda x: Decimal(float(x)), otypes=[object])

    def solve(A: np.ndarray, B: np.ndarray) -> np.ndarray:
        A, B = A.copy(), B.copy()
        m = A.shape[0]
        for k in range(m):
            p = max(range(k, m), key=lambda i: abs(A[i, k]))
            A[[k, p]], B[[k, p]] = A[[p, k]], B[[p, k]]
            for i in range(k + 1, m):
                lk = A[i, k] / A[k, k]
                if lk != 0:
                    A[i, k:] -= lk * A[k, k:]
                    B[i] -= lk * B[k]
        X = B.copy()
        for i in range(m - 1, -1, -1):
            X[i] = (B[i] - A[i, i + 1 :].dot(X[i + 1 :])) / A[i, i]
        return X

    M = np.zeros((nx + nu, nx + nu))
    M[:nx, :nx], M[:nx, nx:] = F * 1e-3, G * 1e-3
    s = max(0, int(np.ceil(np.log2(np.abs(M).sum(0).max()))) + 4)
    A = dec(M) / Decimal(2**s)
    eye = dec(np.eye(nx + nu))
    E, term = eye.copy(), eye.copy()
    for k in range(1, 40):
        term = term.dot(A) / Decimal(k)
        E = E + term
    for _ in range(s):
        E = E.dot(E)
    Ad, Bd, Qd, Rd = E[:nx, :nx], E[:nx, nx:], dec(Q), dec(R)
    Gk, Hk, Ak, I = Bd.dot(solve(Rd, Bd.T)), Qd.copy(), Ad.copy(), dec(np.eye(nx))
    for _ in range(80):
        W = I + Gk.dot(Hk)
        Y1, Y2 = solve(W, Ak), solve(W, Gk)
        Hn = Hk + Ak.T.dot(Hk.dot(Y1))
        Gk, Ak = Gk + Ak.dot(Y2.dot(Ak.T)), Ak.dot(Y1)
        done = max(abs(x) for x in (Hn - Hk).flat) < Decimal(10) ** -40
        Hk = Hn
        if done:
            break
    K_ref = solve(Rd + Bd.T.dot(Hk.dot(Bd)), Bd.T.dot(Hk.dot(Ad))).astype(float)
    K_c = dlqr_gain_c(F, G, 1e-3, Q, R)
    assert K_c is not None
    bound_c, bound_scipy = {
        "robot3d": (2e-8, 1e-6),
        "planar": (3e-10, 1e-10),
        "pendulum_pcc": (1e-12, 1e-12),
    }[kind]
    assert _rel(K_c, K_ref) < bound_c
    assert _rel(dlqr_gain(F, G, 1e-3, Q, R), K_ref) < bound_scipy


def _random_system(rng: np.random.Generator, nx: int, nu: int) -> tuple[np.ndarray, ...]:
    F = rng.normal(size=(nx, nx)) * rng.uniform(0.2, 3)
    G = rng.normal(size=(nx, nu))
    L = rng.normal(size=(nx, nx))
    Q = L @ L.T / nx + 1e-3 * np.eye(nx)
    S = rng.normal(size=(nu, nu))
    R = S @ S.T + 0.1 * np.eye(nu)
    return F, G, Q, R


def test_random_stabilizable_systems() -> None:
    """Random (mostly open-loop unstable) systems, sizes 1–8 states, 1–4 inputs, h from 1 ms to
    0.5 s: the C gain stabilizes (|eig(Ad − Bd K)| < 1), its Riccati defect is never much above
    scipy's (mostly far below: the doubling is the more accurate on these), and the two gains
    agree to 1e-12 relative in most cases, 1e-8 in all (the rest is the DARE's conditioning:
    closed-loop spectral radii up to 0.9992)."""
    rng = np.random.default_rng(42)
    diffs = []
    for _ in range(60):
        nx = int(rng.integers(1, 9))
        nu = int(rng.integers(1, min(nx, 4) + 1))
        F, G, Q, R = _random_system(rng, nx, nu)
        h = float(10 ** rng.uniform(-3, np.log10(0.5)))
        K_c = dlqr_gain_c(F, G, h, Q, R)
        assert K_c is not None
        K_s = dlqr_gain(F, G, h, Q, R)
        diffs.append(_rel(K_c, K_s))
        Ad, Bd = _zoh(F, G, h)
        assert np.abs(np.linalg.eigvals(Ad - Bd @ K_c)).max() < 1
        assert _riccati_defect(Ad, Bd, Q, R, K_c) <= 10 * _riccati_defect(Ad, Bd, Q, R, K_s) + 1e-13
    assert max(diffs) < 1e-8 and np.mean(np.array(diffs) < 1e-12) > 0.75, sorted(diffs)[-10:]


def test_unstabilizable_system_refused() -> None:
    """An unstable mode the input cannot reach: no stabilizing solution, a named failure."""
    F = np.diag([1.0, -1.0])
    G = np.array([[0.0], [1.0]])
    with pytest.raises(ParameterError, match="LQR: no gain for this design: the doubling did not converge"):
        dlqr_gain_c(F, G, 0.01, np.eye(2), np.eye(1))
    with pytest.raises(ParameterError, match="invalid input"):
        dlqr_gain_c(F, G, 0.0, np.eye(2), np.eye(1))
    with pytest.raises(ParameterError, match="singular matrix"):
        dlqr_gain_c(F, np.ones((2, 1)), 0.01, np.eye(2), np.zeros((1, 1)))
