"""Helpers shared by test modules (the fixtures stay in conftest.py): random planar parameters
and the comparison of a recursive formulation with its Lagrangian oracle (test_recursive3d,
test_recursive_planar)."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import casadi as ca
import numpy as np

from softfmu.params import PlanarParams

Functions = dict[str, ca.Function]


def random_planar_params(n: int, rng: np.random.Generator) -> PlanarParams:
    """Planar parameters around the scenario's (5–20 g, 5–15 cm segments), gravity random."""
    return PlanarParams(
        m=rng.uniform(0.005, 0.02, n),
        L0=rng.uniform(0.05, 0.15, n),
        k=rng.uniform(0.5, 2.0, n),
        beta=rng.uniform(0.05, 0.2, n),
        g=rng.normal(size=2) * 5,
    )


def rel(a: Any, b: Any) -> float:
    """max |a − b| / max |b| over the entries (a CasADi column against a flat array too)."""
    a, b = np.asarray(a, dtype=float).ravel(), np.asarray(b, dtype=float).ravel()
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300))


def assert_terms_equal(
    oracle: Functions, new: Functions, q: np.ndarray, qd: np.ndarray, p: np.ndarray, tol: float, where: str
) -> None:
    """terms, energy and C of ``new`` equal the oracle's to ``tol`` (relative) at (q, q̇)."""
    x = np.r_[q, qd]
    names = oracle["terms"].name_out()
    for a, b, name in zip(oracle["terms"](q, qd, p), new["terms"](q, qd, p), names, strict=True):
        assert rel(b, a) <= tol, f"{name}: {where}: {rel(b, a):.2e}"
    for a, b, name in zip(oracle["energy"](x, p), new["energy"](x, p), ("T", "U_g", "U_e"), strict=True):
        assert rel(b, a) <= tol, f"{name}: {where}: {rel(b, a):.2e}"
    assert rel(new["C"](q, qd, p), oracle["C"](q, qd, p)) <= tol, f"C: {where}"


def assert_steps_equal(
    oracle: Functions,
    new: Functions,
    x: np.ndarray,
    u: np.ndarray,
    p: np.ndarray,
    hs: Iterable[float],
    tol: float,
    where: str,
) -> None:
    """The ROS34PW2 ``step`` of ``new`` equals the oracle's for each substep h: x_new and f0
    to ``tol`` (relative), the error estimate to ``tol`` relative to x_new."""
    for h in hs:
        xo, eo, fo = (np.asarray(v).ravel() for v in oracle["step"](x, u, p, h))
        xn, en, fn = (np.asarray(v).ravel() for v in new["step"](x, u, p, h))
        assert rel(xn, xo) <= tol, f"step x_new, h={h}: {where}: {rel(xn, xo):.2e}"
        assert np.abs(en - eo).max() <= tol * np.abs(xo).max(), f"step err, h={h}: {where}"
        assert rel(fn, fo) <= tol, f"step f0, h={h}: {where}: {rel(fn, fo):.2e}"
