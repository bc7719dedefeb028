"""The automatically built regressor: Y π(p) = B q̈_r + C q̇_r + G + K q + D q̇_r, for every model;
the paper's printed pendulum regressor; column counts and numerical ranks."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from softfmu import (
    AffinePendulumParams,
    Model,
    ModelParams,
    ParameterError,
    PendulumParams,
    Robot3DParams,
)
from softfmu.models.base import regressor_rank

from ._helpers import random_planar_params
from .conftest import model, random_params


def _pendulum_params(cls: type[ModelParams]) -> Callable[[int, np.random.Generator], ModelParams]:
    def make(_n: int, rng: np.random.Generator) -> ModelParams:
        return cls(
            m=rng.uniform(0.5, 2.0),
            L0=rng.uniform(0.5, 1.5),
            k=rng.uniform(0.5, 5.0),
            beta=rng.uniform(0.05, 0.2),
            D=rng.uniform(0.05, 0.3),
            g=rng.normal(size=2) * 5,
        )

    return make


RANDOM_PARAMS: dict[str, Callable[[int, np.random.Generator], ModelParams]] = {
    "robot3d": random_params,
    "planar": random_planar_params,
    "pendulum_pcc": _pendulum_params(PendulumParams),
    "pendulum_affine": _pendulum_params(AffinePendulumParams),
}
CASES = [(kind, n) for kind in ("robot3d", "planar") for n in (1, 2, 4)]
CASES += [("pendulum_pcc", 1), ("pendulum_affine", 1)]


def reference(r: Model, q: np.ndarray, qd: np.ndarray, qdr: np.ndarray, qddr: np.ndarray) -> np.ndarray:
    T = r.terms(q, qd)
    out: np.ndarray = T["B"] @ qddr + r.C(q, qd) @ qdr + T["G"] + T["K"] @ q + T["D"] @ qdr
    return out


@pytest.mark.parametrize(("kind", "n"), CASES)
def test_regressor_identity(kind: str, n: int) -> None:
    """Y π(p) = B q̈_r + C q̇_r + G + K q + D q̇_r at random states and random parameters."""
    rng = np.random.default_rng(100 + n + 10 * len(kind))
    base = model(kind, n)
    for _ in range(4):
        r = base.with_params(RANDOM_PARAMS[kind](n, rng))
        q, qd, qdr, qddr = rng.normal(size=(4, r.nq)) * 0.8
        lhs = r.regressor(q, qd, qdr, qddr) @ r.pi()
        rhs = reference(r, q, qd, qdr, qddr)
        assert np.abs(lhs - rhs).max() <= 1e-12 * max(1.0, np.abs(rhs).max())


@pytest.mark.parametrize("n", [1, 2, 4])
def test_regressor_identity_robot3d_point_masses(n: int) -> None:
    rng = np.random.default_rng(200 + n)
    for _ in range(3):
        r = model("robot3d", n).with_params(random_params(n, rng, inertia=False))
        q, qd, qdr, qddr = rng.normal(size=(4, 3 * n)) * 0.6
        rhs = reference(r, q, qd, qdr, qddr)
        assert np.abs(r.regressor(q, qd, qdr, qddr) @ r.pi() - rhs).max() <= 1e-12 * max(1, np.abs(rhs).max())


@pytest.mark.parametrize(("kind", "n"), CASES)
def test_regressor_smooth_at_straight(kind: str, n: int) -> None:
    """Finite at q = 0 and continuous there (the sinc-type maps are evaluated by series)."""
    r = model(kind, n)
    rng = np.random.default_rng(8 + n)
    qd, qdr, qddr, d = rng.normal(size=(4, r.nq))
    Y0 = r.regressor(np.zeros(r.nq), qd, qdr, qddr)
    assert Y0.shape == (r.nq, len(r.regressor_columns)) and np.all(np.isfinite(Y0))
    for eps in (1e-3, 1e-5, 1e-8):
        Ye = r.regressor(eps * d, qd, qdr, qddr)
        assert np.all(np.isfinite(Ye))
        assert np.abs(Ye - Y0).max() < 100 * eps * max(1, np.abs(Y0).max())


def _point_mass(columns: list[str]) -> list[int]:
    """Columns without a body inertia (the 3D link inertias, the pendulum's tip body m D²)."""
    return [i for i, c in enumerate(columns) if not (c.startswith("inertia") or "*D[" in c)]


#: (kind, n): columns, rank, point-mass columns, their rank (docs/model.md, "Regressor")
RANKS = {
    ("robot3d", 1): (12, 12, 11, 11),
    ("robot3d", 2): (28, 28, 26, 26),
    ("robot3d", 4): (76, 69, 72, 65),
    ("planar", 1): (4, 4, 4, 4),
    ("planar", 2): (11, 9, 11, 9),
    ("planar", 4): (38, 22, 38, 22),
    ("pendulum_pcc", 1): (5, 5, 4, 4),
    ("pendulum_affine", 1): (5, 5, 4, 4),
}


@pytest.mark.parametrize(("kind", "n"), CASES)
def test_columns_and_rank(kind: str, n: int) -> None:
    r = model(kind, n)
    cols = r.regressor_columns
    n_cols, rank, n_point, point_rank = RANKS[kind, n]
    assert len(cols) == n_cols and len(set(cols)) == n_cols and r.pi().shape == (n_cols,)
    point = _point_mass(cols)
    assert len(point) == n_point
    assert regressor_rank(r, 40, seed=1) == rank
    assert regressor_rank(r, 40, seed=2, columns=point) == point_rank


def test_column_names() -> None:
    cols = model("robot3d", 4).regressor_columns
    assert cols[:3] == ["m[1]*L0[1]*L0[1]", "m[1]*L0[1]", "m[1]"]
    assert {"inertia[4]", "k[12]", "beta[1]", "m[4]*|g|*L0[3]"} <= set(cols)
    # planar: the masses sit at the chord midpoints, linear in the rest lengths (no constant part)
    planar = model("planar", 2).regressor_columns
    assert planar == [
        "m[1]*L0[1]*L0[1]",
        "m[1]*|g|*L0[1]",
        "m[2]*L0[1]*L0[1]",
        "m[2]*L0[1]*L0[2]",
        "m[2]*L0[2]*L0[2]",
        "m[2]*|g|*L0[1]",
        "m[2]*|g|*L0[2]",
        "k[1]",
        "k[2]",
        "beta[1]",
        "beta[2]",
    ]
    pendulum = ["m[1]*L0[1]*L0[1]", "m[1]*|g|*L0[1]", "m[1]*D[1]*D[1]", "k[1]", "beta[1]"]
    assert model("pendulum_pcc", 1).regressor_columns == pendulum
    assert model("pendulum_affine", 1).regressor_columns == pendulum


def test_pi_from_physical_parameters() -> None:
    p = Robot3DParams.uniform(2, m=[2.0, 3.0], L0=[0.5, 0.7], g=(0, 0, -9.81), inertia=[0.1, 0.2])
    r = model("robot3d", 2).with_params(p)
    pi = dict(zip(r.regressor_columns, r.pi(), strict=True))
    assert pi["m[2]*L0[1]*L0[2]"] == pytest.approx(3.0 * 0.5 * 0.7, rel=1e-15)
    assert pi["m[1]*|g|*L0[1]"] == pytest.approx(2.0 * 9.81 * 0.5, rel=1e-15)
    assert pi["inertia[2]"] == 0.2 and pi["beta[6]"] == 0.1
    pp = PendulumParams.uniform(m=2.0, L0=0.8, k=4.0, beta=0.1, D=0.1, g=(0.0, -9.81))
    pi = dict(zip(model("pendulum_pcc", 1).regressor_columns, model("pendulum_pcc", 1).pi(pp), strict=True))
    assert pi == pytest.approx(
        {
            "m[1]*L0[1]*L0[1]": 1.28,
            "m[1]*|g|*L0[1]": 2 * 9.81 * 0.8,
            "m[1]*D[1]*D[1]": 0.02,
            "k[1]": 4.0,
            "beta[1]": 0.1,
        },
        rel=1e-15,
    )


# -- the PCC pendulum (scenario 2's controller model): consistent and printed regressors --------


def _sinc_derivatives(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """S = sinc, S′, S″ at x ≠ 0 (from x S = sin x: S + x S′ = cos x, 2 S′ + x S″ = −x S)."""
    S = np.sin(x) / x
    S1 = (np.cos(x) - S) / x
    return S, S1, -S - 2 * S1 / x


def _pendulum_states(rng: np.random.Generator, k: int) -> np.ndarray:
    th = rng.uniform(0.2, 3.0, k) * rng.choice([-1, 1], k)  # away from 0 for the closed forms
    return np.column_stack([th, *rng.normal(size=(3, k))])


def consistent_pendulum_regressor(th: float, thd: float, thdr: float, thddr: float) -> np.ndarray:
    """docs/model.md §5: x = θ0/2, b = (S′² + S²)/4, y1 = b θ̈_r + ½ b′ θ̇ θ̇_r, y2 = ½(S′ cos x − S sin x),
    (y1, y2, θ0, θ̇_{0,r}) for π = (mL², mgL, k, β)."""
    x = th / 2
    S, S1, S2 = _sinc_derivatives(np.array(x))
    b = (S1**2 + S**2) / 4
    db = S1 * (S2 + S) / 4  # db/dθ0 = ½ db/dx
    return np.array([b * thddr + 0.5 * db * thd * thdr, 0.5 * (S1 * np.cos(x) - S * np.sin(x)), th, thdr])


def text_pendulum_regressor(th: float, thd: float, thdr: float, thddr: float) -> np.ndarray:
    """The paper's printed y1, y2 (scenario 2), independent of the kernel's transcription."""
    x = th / 2
    S, S1, S2 = _sinc_derivatives(np.array(x))
    y1 = thddr / 16 * (S1**2 + 4 * S**2 + 16) + thdr * thd / 16 * S1 * (S2 + 2 * S)
    y2 = -0.25 * (2 * S * np.cos(x) + S1 * np.sin(x))
    return np.array([y1, y2, th, thdr])


def test_pcc_pendulum_automatic_regressor_is_the_consistent_one() -> None:
    """Y_auto = (y1, y2, θ̈_r/12, θ0, θ̇_{0,r}) with docs/model.md's consistent y1, y2 for π = (mL², m|g|L,
    m D², k, β): the consistent 4-column regressor plus the tip body's column; with D = 0 the two
    give the same Y π."""
    r = model("pendulum_pcc", 1)
    rng = np.random.default_rng(31)
    for th, thd, thdr, thddr in _pendulum_states(rng, 20):
        Y = r.regressor(th, thd, thdr, thddr)[0]
        Yc = consistent_pendulum_regressor(th, thd, thdr, thddr)
        assert np.abs(Y[[0, 1, 3, 4]] - Yc).max() <= 1e-13 * max(1, np.abs(Yc).max())
        assert Y[2] == pytest.approx(thddr / 12, rel=1e-14)
    assert np.array_equal(r.pi()[[0, 1, 3, 4]], r.pi(variant="text"))


def test_pcc_pendulum_text_regressor() -> None:
    r = model("pendulum_pcc", 1)
    assert r.regressor_names("text") == ["m[1]*L0[1]*L0[1]", "m[1]*|g|*L0[1]", "k[1]", "beta[1]"]
    assert np.allclose(r.pi(variant="text"), [1.0, 9.81, 1.0, 0.1], rtol=1e-15)
    rng = np.random.default_rng(32)
    for th, thd, thdr, thddr in _pendulum_states(rng, 20):
        Y = r.regressor(th, thd, thdr, thddr, variant="text")
        assert Y.shape == (1, 4)
        Yt = text_pendulum_regressor(th, thd, thdr, thddr)
        assert np.abs(Y[0] - Yt).max() <= 1e-13 * max(1, np.abs(Yt).max())
    # at the upright state: y2 = −½ (not an equilibrium), inertia 5/4 instead of 1/4
    Y0 = r.regressor(0.0, 0.0, 0.0, 1.0, variant="text")[0]
    assert Y0 == pytest.approx([1.25, -0.5, 0.0, 0.0], abs=1e-15)
    assert r.regressor(0.0, 0.0, 0.0, 1.0)[0] == pytest.approx([0.25, 0.0, 1 / 12, 0.0, 0.0], abs=1e-15)
    Ye = r.regressor(1e-7, 0.3, -0.2, 0.5, variant="text")
    assert (
        np.all(np.isfinite(Ye)) and np.abs(Ye - r.regressor(0.0, 0.3, -0.2, 0.5, variant="text")).max() < 1e-6
    )
    assert regressor_rank(r, 40, seed=3, variant="text") == 4
    with pytest.raises(ParameterError, match="gravity"):
        r.with_params(PendulumParams.uniform(g=(0.0, 9.81))).regressor(0, 0, 0, 0, variant="text")
    with pytest.raises(ParameterError, match="variant"):
        model("pendulum_affine", 1).regressor(np.zeros(2), None, None, None, variant="text")
