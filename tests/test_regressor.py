"""The automatically built regressor: Y π(p) = B q̈_r + C q̇_r + G + K q + D q̇_r."""

from __future__ import annotations

import numpy as np
import pytest

from softfmu.params import Robot3DParams

from .conftest import random_params, robot


def reference(r, q, qd, qdr, qddr):  # type: ignore[no-untyped-def]
    T = r.terms(q, qd)
    return T["B"] @ qddr + r.C(q, qd) @ qdr + T["G"] + T["K"] @ q + T["D"] @ qdr


@pytest.mark.parametrize("n", [1, 2, 4])
@pytest.mark.parametrize("inertia", [True, False])
def test_regressor_identity_robot3d(n: int, inertia: bool) -> None:
    rng = np.random.default_rng(100 + n + 10 * inertia)
    for _ in range(4):
        r = robot(n, params=random_params(n, rng, inertia))
        q, qd, qdr, qddr = (rng.normal(size=3 * n) * 0.6 for _ in range(4))
        lhs = r.regressor(q, qd, qdr, qddr) @ r.pi()
        rhs = reference(r, q, qd, qdr, qddr)
        assert np.abs(lhs - rhs).max() <= 1e-12 * max(1.0, np.abs(rhs).max())


def test_regressor_columns_and_rank_robot3d() -> None:
    """Counts of model.md §5: 72 columns with point masses (+1 per link inertia), rank 65 (+4)."""
    n = 4
    r = robot(n)
    cols = r.regressor_columns
    assert len(cols) == 76 and len(set(cols)) == 76
    assert cols[:3] == ["m[1]*L0[1]*L0[1]", "m[1]*L0[1]", "m[1]"]
    assert {"inertia[4]", "k[12]", "beta[1]", "m[4]*|g|*L0[3]"} <= set(cols)
    rng = np.random.default_rng(7)
    Ys = np.vstack([r.regressor(*(rng.normal(size=3 * n) for _ in range(4))) for _ in range(40)])
    sv = np.linalg.svd(Ys, compute_uv=False)
    assert int(np.sum(sv > sv[0] * 1e-10)) == 69
    point = [i for i, c in enumerate(cols) if not c.startswith("inertia")]
    sv = np.linalg.svd(Ys[:, point], compute_uv=False)
    assert len(point) == 72 and int(np.sum(sv > sv[0] * 1e-10)) == 65


def test_pi_from_physical_parameters() -> None:
    p = Robot3DParams.uniform(2, m=[2.0, 3.0], L0=[0.5, 0.7], g=(0, 0, -9.81), inertia=[0.1, 0.2])
    r = robot(2, params=p)
    pi = dict(zip(r.regressor_columns, r.pi(), strict=True))
    assert pi["m[2]*L0[1]*L0[2]"] == pytest.approx(3.0 * 0.5 * 0.7, rel=1e-15)
    assert pi["m[1]*|g|*L0[1]"] == pytest.approx(2.0 * 9.81 * 0.5, rel=1e-15)
    assert pi["inertia[2]"] == 0.2 and pi["beta[6]"] == 0.1


def test_regressor_smooth_at_straight() -> None:
    n = 2
    r = robot(n)
    rng = np.random.default_rng(8)
    qd, qdr, qddr = (rng.normal(size=3 * n) for _ in range(3))
    d = rng.normal(size=3 * n)
    Y0 = r.regressor(np.zeros(3 * n), qd, qdr, qddr)
    assert np.all(np.isfinite(Y0))
    for eps in (1e-5, 1e-8):
        assert np.abs(r.regressor(eps * d, qd, qdr, qddr) - Y0).max() < 100 * eps * max(1, np.abs(Y0).max())
