"""Y π̂ and Yᵀσ without forming Y (the law kernel of the 3D robot beyond DENSE_MAX_SEGMENTS):
equal to the dense products wherever Y exists, and exact (Y π(p) = B q̈_r + C q̇_r + G + K q +
D q̇_r) at n = 12 and 16, where it does not; the Christoffel C from the recursive C q̇."""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np
import pytest

from softfmu import AffinePendulumParams, PendulumParams, PlanarParams, Robot3DParams
from softfmu.params import ModelParams
from softfmu.symbolic import pendulum, planar, recursive3d, regressor, robot3d
from softfmu.symbolic.lagrangian import Mechanics

from .conftest import random_params


def _mechanics(kind: str, n: int) -> tuple[Mechanics, type[ModelParams]]:
    if kind == "robot3d":
        return robot3d.mechanics(n)[0], Robot3DParams
    if kind == "planar":
        return planar.mechanics(n)[0], PlanarParams
    if kind == "pendulum_affine":
        return pendulum.affine_mechanics()[0], AffinePendulumParams
    return pendulum.pcc_mechanics()[0], PendulumParams


@pytest.mark.parametrize(
    ("kind", "n"),
    [("robot3d", 1), ("robot3d", 2), ("planar", 2), ("pendulum_pcc", 1), ("pendulum_affine", 1)],
)
def test_products_equal_the_dense_ones(kind: str, n: int) -> None:
    """Yprod's (Y π̂, Yᵀσ) = (Y π̂, Yᵀσ) of the dense Y at random states, π̂ and σ (1e-13)."""
    mech, cls = _mechanics(kind, n)
    dense, names = regressor.for_model(mech, cls, n, "t")
    prod, names_p = regressor.for_model(mech, cls, n, "t", dense=False)
    assert names_p == names and set(prod) == {"Yprod", "pi"}
    rng = np.random.default_rng(7 + n)
    nq, dim = mech.nq, mech.dim
    for _ in range(3):
        q, qd, qdr, qddr, sigma = rng.normal(size=(5, nq))
        gdir = rng.normal(size=dim)
        gdir /= np.linalg.norm(gdir)
        pi_hat = rng.normal(size=len(names))
        Y = np.array(dense["Y"](q, qd, qdr, qddr, gdir))
        Ypi, Ysig = (np.array(v).ravel() for v in prod["Yprod"](q, qd, qdr, qddr, gdir, pi_hat, sigma))
        assert np.abs(Ypi - Y @ pi_hat).max() <= 1e-13 * np.abs(Y @ pi_hat).max()
        assert np.abs(Ysig - Y.T @ sigma).max() <= 1e-13 * np.abs(Y.T @ sigma).max()


def _recursive(n: int) -> dict[str, ca.Function]:
    """B, C q̇, G (recursive formulation) and K, D of the 3D robot as CasADi functions."""
    mech, _ = robot3d.mechanics(n)
    d, _, _ = recursive3d.model_terms(mech, n)
    q, qd, p = mech.q, mech.qd, mech.p
    return {
        "terms": ca.Function("t", [q, qd, p], [d.B, d.Cqd, d.G, mech.K, mech.D]),
        "C": ca.Function("C", [q, qd, p], [0.5 * ca.jacobian(d.Cqd, qd)]),
        **regressor.for_model(mech, Robot3DParams, n, "t", dense=False)[0],
    }


def _inverse_dynamics(f: dict[str, ca.Function], q: Any, qd: Any, qdr: Any, qddr: Any, p: Any) -> np.ndarray:
    """B q̈_r + C(q, q̇) q̇_r + G + K q + D q̇_r, with C q̇_r by polarization of the recursion's
    velocity product c(v) = C(q, v) v (the Christoffel C is symmetric in its two velocities):
    C(q, q̇) q̇_r = ½ (c(q̇ + q̇_r) − c(q̇) − c(q̇_r))."""

    def c(v: Any) -> np.ndarray:
        return np.array(f["terms"](q, v, p)[1]).ravel()

    B, _, G, K, D = (np.array(v) for v in f["terms"](q, qd, p))
    Cqdr = 0.5 * (c(qd + qdr) - c(qd) - c(qdr))
    return np.asarray(B @ qddr + Cqdr + G.ravel() + K @ q + D @ qdr)


def test_christoffel_from_the_recursion() -> None:
    """½ ∂(C q̇)/∂q̇ (what Model.C_polarized forms for n > 8) equals the Christoffel C by AD of
    B, and C q̇ (n = 2)."""
    from softfmu.symbolic.lagrangian import dynamics

    rng = np.random.default_rng(3)
    for n in (2,):
        f = _recursive(n)
        mech, _ = robot3d.mechanics(n)
        oracle = ca.Function("C", [mech.q, mech.qd, mech.p], [dynamics(mech).christoffel_C()])
        p = random_params(n, rng).vector()
        q, qd = rng.normal(size=(2, 3 * n))
        C, C0 = np.array(f["C"](q, qd, p)), np.array(oracle(q, qd, p))
        assert np.abs(C - C0).max() <= 1e-12 * np.abs(C0).max()
        Cqd = np.array(f["terms"](q, qd, p)[1]).ravel()
        assert np.abs(C @ qd - Cqd).max() <= 1e-12 * np.abs(Cqd).max()


@pytest.mark.slow
@pytest.mark.parametrize("n", [12, 16])
def test_products_exact_beyond_the_dense_regressor(n: int) -> None:
    """Y π(p) from Yprod = B q̈_r + C q̇_r + G + K q + D q̇_r at random states and parameters,
    and Yᵀσ · π̂ = σ · Y π̂ (the adaptation direction is the transpose), 1e-11 relative."""
    f = _recursive(n)
    rng = np.random.default_rng(n)
    N = 3 * n
    for _ in range(3):
        params = random_params(n, rng)
        p = params.vector()
        gdir = np.asarray(params.g) / np.linalg.norm(params.g)
        q, qd, qdr, qddr, sigma = rng.normal(scale=0.5, size=(5, N))
        pi = np.array(f["pi"](p)).ravel()
        Ypi, Ysig = (np.array(v).ravel() for v in f["Yprod"](q, qd, qdr, qddr, gdir, pi, sigma))
        ref = _inverse_dynamics(f, q, qd, qdr, qddr, p)
        assert np.abs(Ypi - ref).max() <= 1e-11 * np.abs(ref).max()
        pi_hat = rng.normal(size=pi.size)
        Ypi_hat = np.array(f["Yprod"](q, qd, qdr, qddr, gdir, pi_hat, sigma)[0]).ravel()
        assert abs(Ysig @ pi_hat - sigma @ Ypi_hat) <= 1e-11 * abs(Ysig) @ abs(pi_hat)
