"""The damped inverse of A in C (actuation.c) against its numpy/LAPACK reference, on random
well- and ill-conditioned A with s_min from 1 down to 0 across ε, exactly singular A and n = 1."""

from __future__ import annotations

import ctypes

import numpy as np
import pytest

from softfmu.control.actuation import ActuationInverse
from softfmu.errors import StateError
from softfmu.runtime import driver

pytestmark = pytest.mark.skipif(driver.shared() is None, reason="no C compiler: no runtime library")


def _with_singular_values(rng: np.random.Generator, s: np.ndarray) -> np.ndarray:
    n = s.size
    U = np.linalg.qr(rng.normal(size=(n, n)))[0]
    V = np.linalg.qr(rng.normal(size=(n, n)))[0]
    return (U * s) @ V.T


def _kappa(A: np.ndarray, inv: ActuationInverse) -> float:
    """The sensitivity of τ to a relative rounding of A (see the first test)."""
    sv = np.linalg.svd(A, compute_uv=False)
    exact = sv[sv >= inv.eps]
    damped = 2 / inv.mu_max**2 if sv[-1] < inv.eps else 0.0
    return float(sv[0] * ((1 / exact[-1] if exact.size else 0.0) + damped))


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-300))


@pytest.mark.parametrize("n", [2, 3, 6, 12])
@pytest.mark.parametrize("eps", [1e-1, 1e-2, 1e-4])
def test_c_equals_numpy_from_well_conditioned_to_singular(n: int, eps: float) -> None:
    """Agreement to the problem's own conditioning: a rounding δ of A moves the exact inverse by
    ~‖A‖/s_min δ and the damped one by up to ~‖A‖/μ_max² δ (the damped gain s/(s² + μ²) has
    slope 1/μ² at s = 0), so the difference of two correct evaluations is measured against
    κ ε with κ = ‖A‖ (1/s_exact + 2/μ_max²·[damped]); it stays within 10 κ ε, and under 1e-14
    relative where A is well conditioned (s_min ≥ 0.5)."""
    rng = np.random.default_rng(100 * n + int(-np.log10(eps)))
    inv = ActuationInverse(eps=eps, mu_max=eps)
    assert inv.native
    s_mins = [1.0, 0.5, 10 * eps, 2 * eps, 1.01 * eps, 0.99 * eps, 0.5 * eps, 1e-1 * eps, 1e-6 * eps, 0.0]
    for s_min in s_mins:
        for _ in range(6):
            s = np.sort(rng.uniform(max(s_min, 0.2), 2.0, n))[::-1]
            s[-1] = s_min
            if rng.uniform() < 0.3 and n > 2:
                s[-2] = s_min * rng.uniform(1, 3)  # two small singular values
            A = _with_singular_values(rng, s) * rng.uniform(0.5, 2)
            v = rng.normal(size=n)
            tau_c, sing_c = inv.solve(A, v)
            tau_np, sing_np = inv.solve_numpy(A, v)
            sv = np.linalg.svd(A, compute_uv=False)
            damped = sv[-1] < eps
            assert _rel(tau_c, tau_np) <= 10 * _kappa(A, inv) * 2.2e-16
            if s_min >= 0.5:
                assert _rel(tau_c, tau_np) < 1e-14
            if abs(sv[-1] - eps) > 1e-9 * eps:
                assert sing_c == sing_np == damped
            if not damped:
                assert np.allclose(A @ tau_c, v, rtol=0, atol=1e-10 * np.linalg.norm(v) / sv[-1])


def test_exactly_singular_and_rank_deficient() -> None:
    rng = np.random.default_rng(7)
    inv = ActuationInverse(eps=1e-2, mu_max=1e-2)
    cases = [
        np.diag([1.0, 0.0]),
        np.diag([2.0, 0.0, 0.5]),
        np.zeros((3, 3)),
        np.ones((4, 4)),
        np.outer(rng.normal(size=5), rng.normal(size=5)),
        np.diag([1.0, 1.0, 0.0]) @ np.linalg.qr(rng.normal(size=(3, 3)))[0],
    ]
    for A in cases:
        v = rng.normal(size=A.shape[0])
        tau_c, sing_c = inv.solve(A, v)
        tau_np, sing_np = inv.solve_numpy(A, v)
        assert sing_c and sing_np and np.isfinite(tau_c).all()
        assert _rel(tau_c, tau_np) <= 10 * _kappa(A, inv) * 2.2e-16 or np.array_equal(tau_c, tau_np)
    tau, _ = inv.solve(np.diag([1.0, 0.0]), np.array([1.0, 1.0]))
    assert tau.tolist() == [1.0, 0.0]  # the singular direction gets no effort, the other is exact


def test_n_equals_one() -> None:
    for eps, mu in [(1e-2, 1e-2), (1e-1, 1e-3)]:
        inv = ActuationInverse(eps=eps, mu_max=mu)
        for a in [2.0, -0.5, eps, 1.5 * eps, 0.999 * eps, 0.3 * eps, -0.3 * eps, 1e-12, 0.0]:
            for v in [1.0, -3.0]:
                tc, sc = inv.solve(np.array([[a]]), np.array([v]))
                tn, sn = inv.solve_numpy(np.array([[a]]), np.array([v]))
                assert tc.tolist() == tn.tolist() and sc == sn == (abs(a) < eps)


def test_library_result_is_the_c_result_bitwise() -> None:
    """solve() is sf_actuation_solve, bit for bit, also for a transposed (non-contiguous) A
    as Slotine–Li passes it."""
    lib = driver.shared()
    rng = np.random.default_rng(3)
    inv = ActuationInverse()
    for n, s_min in [(12, 0.5), (12, 3e-3), (3, 0.0), (4, 1e-2)]:
        A = np.ascontiguousarray(_with_singular_values(rng, np.r_[np.ones(n - 1), s_min]).T).T
        v = rng.normal(size=n)
        tau = np.empty(n)
        work = np.empty(lib.sf_actuation_work(n))
        Ac = np.ascontiguousarray(A)
        rc = lib.sf_actuation_solve(n, Ac.ctypes.data, v.ctypes.data, inv.eps, inv.mu_max,
                                    tau.ctypes.data, work.ctypes.data)  # fmt: skip
        got, singular = inv.solve(A, v)
        assert got.view(np.uint64).tolist() == tau.view(np.uint64).tolist() and singular == (rc == 1)


def test_non_finite_input_refused() -> None:
    inv = ActuationInverse()
    for A, v, what in [
        (np.array([[1.0, np.nan], [0.0, 1.0]]), np.ones(2), "A"),
        (np.eye(2), np.array([1.0, np.inf]), "v"),
        (np.array([[np.inf]]), np.ones(1), "A"),
    ]:
        for solve in (inv.solve, inv.solve_numpy):
            with pytest.raises(StateError, match=f"^Actuation inverse: {what} has a non-finite entry\\.$"):
                solve(A, v)
    lib = driver.shared()
    tau, work = np.zeros(2), np.empty(lib.sf_actuation_work(2))
    eye, one = np.eye(2), np.ones(2)
    for eps, mu in [(0.0, 1.0), (1.0, -1.0), (np.nan, 1.0)]:
        assert lib.sf_actuation_solve(2, eye.ctypes.data, one.ctypes.data, eps, mu, tau.ctypes.data,
                                      work.ctypes.data) == -1  # fmt: skip
    _ = ctypes  # the library is typed by driver.load
