"""The planar robot's O(n) recursive formulation (softfmu/symbolic/recursive_planar.py, the 3D
robot's recursions on one-variable segments) against its oracle, the expanded Lagrangian of the
same robot (kind ``planar_lagrangian``): every model function at random states, bent, straight
(θ = 0) and with one segment straight.  Both are evaluated by CasADi's VM (nothing compiled)."""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np
import pytest

from softfmu.errors import GenerationError
from softfmu.params import PlanarParams
from softfmu.symbolic import recursive3d, recursive_planar, registry

from ._helpers import assert_steps_equal, assert_terms_equal, random_planar_params, rel

TOL = 1e-12


@functools.cache
def formulations(n: int) -> tuple[dict[str, ca.Function], dict[str, ca.Function]]:
    """(oracle, recursive) functions of n segments."""
    oracle = registry.BUILDERS["planar_lagrangian"](n)
    new = registry.BUILDERS["planar_recursive"](n)
    assert isinstance(oracle, dict) and isinstance(new, dict)
    return oracle, new


def _states(n: int, rng: np.random.Generator) -> list[tuple[str, np.ndarray]]:
    bent = rng.uniform(-2.0, 2.0, n)
    one = rng.uniform(-2.0, 2.0, n)
    one[rng.integers(n)] = 0.0
    wide = rng.uniform(-7.0, 7.0, n)  # beyond the series switch |θ/2| = 1 and past 2π
    return [("bent", bent), ("θ = 0", np.zeros(n)), ("one θ_i = 0", one), ("|θ| ≤ 7", wide)]


def _check(n: int) -> None:
    oracle, new = formulations(n)
    rng = np.random.default_rng(200 + n)
    for label, q in _states(n, rng):
        p = random_planar_params(n, rng).vector()
        qd = rng.normal(size=n)
        u = 0.01 * rng.normal(size=3 * n)  # τ [N·m] and tip forces [N] on 5–20 g segments
        x = np.r_[q, qd]
        where = f"n={n}, {label}"
        assert_terms_equal(oracle, new, q, qd, p, TOL, where)
        # q̈ and the step are solves: either formulation is good to ~ε cond(B) (the point-mass
        # chain reaches cond(B) ≈ 1e6 at n = 8); the backward error B Δq̈ is held to 1e-12
        B = np.asarray(oracle["terms"](q, qd, p)[0])
        solve_tol = max(TOL, 10 * np.finfo(float).eps * np.linalg.cond(B))
        qdd_o = np.asarray(oracle["dyn"](x, u, p)).ravel()
        qdd_n = np.asarray(new["dyn"](x, u, p)).ravel()
        assert np.abs(B @ (qdd_n - qdd_o)).max() <= TOL * np.abs(B).max() * np.abs(qdd_o).max(), (
            f"dyn: {where}"
        )
        assert rel(qdd_n, qdd_o) <= solve_tol, f"dyn: {where}: {rel(qdd_n, qdd_o):.2e}"
        # the planar robot takes substeps of 25–100 µs (docs/numerics.md)
        assert_steps_equal(oracle, new, x, u, p, (1e-5, 1e-3), solve_tol, where)
        # the explicit step within its stability bound: h |λ|max = 1 for the eigenvalues λ of
        # the linear part [[0, I], [−B⁻¹K, −B⁻¹D]] (stiff springs and dampers on light masses)
        K, D = (np.asarray(v) for v in oracle["terms"](q, qd, p)[5:7])
        W = np.block([[np.zeros((n, n)), np.eye(n)], [-np.linalg.solve(B, K), -np.linalg.solve(B, D)]])
        h = 1.0 / np.abs(np.linalg.eigvals(W)).max()
        do, dn = oracle["step_dopri5"](x, u, p, h), new["step_dopri5"](x, u, p, h)
        assert rel(dn[0], do[0]) <= solve_tol, f"dopri5 x_new: {where}"
        assert rel(dn[2], do[2]) <= solve_tol, f"dopri5 dense: {where}"
        err_scale = solve_tol * np.abs(np.asarray(do[0])).max()
        assert np.abs(np.asarray(dn[1]) - np.asarray(do[1])).max() <= err_scale, f"dopri5 err: {where}"
        # the stiffness test ‖k₇ − k₆‖² is a difference of stages ~1e4 times larger: its
        # rounding is relative to those
        assert rel(dn[3], do[3]) <= 1e-8, f"stiff: {where}: {rel(dn[3], do[3]):.2e}"


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_recursive_equals_lagrangian(n: int) -> None:
    _check(n)


@pytest.mark.slow
@pytest.mark.parametrize("n", [5, 6, 7, 8])
def test_recursive_equals_lagrangian_long_chains(n: int) -> None:
    _check(n)


def test_compact_factorisation_solves_shifted_mass_matrix() -> None:
    """(B + diag a)⁻¹ b from the planar chain's compact O(n) factorisation (its constant
    out-of-plane entries left out) against a dense solve (n = 3)."""
    n = 3
    oracle, _ = formulations(n)
    q, qd, p = (ca.SX.sym(s, k) for s, k in (("q", n), ("qd", n), ("p", oracle["terms"].size1_in(2))))
    P = {f.name: p[s] for f, s in PlanarParams.layout(n)}
    solver = recursive3d.MassSolver.of_segments(
        recursive_planar.segments(q, ca.SX.zeros(n), P["L0"], P["m"], n)
    )
    a, b = ca.SX.sym("a", n), ca.SX.sym("b", n)
    F = solver.factor(a)
    assert F.numel() < recursive3d.factor_size(1) * n  # the constants are left out
    Fs = ca.SX.sym("F", F.numel())
    solve = ca.Function("s", [Fs, b, p], [solver.solve(Fs, b)])
    fac = ca.Function("f", [q, a, p], [F])
    rng = np.random.default_rng(8)
    for q0 in (rng.uniform(-2, 2, n), np.zeros(n)):
        pv = random_planar_params(n, rng).vector()
        arm = rng.uniform(0, 2, n)
        rhs = rng.normal(size=n)
        B = np.asarray(oracle["terms"](q0, np.zeros(n), pv)[0])
        ref = np.linalg.solve(B + np.diag(arm), rhs)
        assert rel(solve(fac(q0, arm, pv), rhs, pv), ref) <= 1e-12


def test_compact_solve_before_factor_is_a_named_error() -> None:
    """A compact solver knows its constants only after factor(): solve() before it says so."""
    n = 2
    q = ca.SX.sym("q", n)
    L0, m = ca.SX.sym("L0", n), ca.SX.sym("m", n)
    solver = recursive3d.MassSolver.of_segments(recursive_planar.segments(q, ca.SX.zeros(n), L0, m, n))
    with pytest.raises(GenerationError, match=r"needs factor\(\) first"):
        solver.solve(ca.SX.sym("F", 4), ca.SX.sym("b", n))
