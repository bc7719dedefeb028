"""The 3D robot's O(n) recursive formulation (softfmu/symbolic/recursive3d.py) against its
oracle, the expanded Lagrangian formulation of the same robot (kernels.build on the lumped-mass
Mechanics): every model function at random states, bent and straight (Δ = 0), with the rod
inertia and with point masses.  Both are evaluated by CasADi's VM (nothing compiled)."""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np
import pytest

from softfmu.params import Robot3DParams
from softfmu.symbolic import kernels, recursive3d, robot3d

from ._helpers import assert_steps_equal, assert_terms_equal, rel
from .conftest import random_params

TOL = 1e-12


@functools.cache
def formulations(n: int, split: bool = False) -> tuple[dict[str, ca.Function], dict[str, ca.Function]]:
    """(oracle, recursive) functions of n segments; ``split``: dyn and step as MX graphs over
    the per-segment functions."""
    mech, _ = robot3d.mechanics(n)
    oracle = kernels.build(mech, f"oracle_n{n}")
    terms, forward, solver = recursive3d.model_terms(mech, n, split)
    new = kernels.build(mech, f"recursive_n{n}", terms, forward, solver)
    return oracle, new


def _states(n: int, rng: np.random.Generator) -> list[tuple[str, Robot3DParams, np.ndarray, np.ndarray]]:
    out = []
    for inertia in (True, False):
        for straight in (False, True):
            params = random_params(n, rng, inertia)
            q = rng.uniform(-1.0, 1.0, 3 * n)
            q[2::3] *= 0.2
            if straight:
                q[0::3] = q[1::3] = 0.0
            label = ("rod" if inertia else "points") + (", Δ = 0" if straight else "")
            out.append((label, params, q, rng.normal(size=3 * n)))
    # one segment straight, the others bent
    params = random_params(n, rng)
    q = rng.uniform(-1.0, 1.0, 3 * n)
    q[0:2] = 0.0
    out.append(("rod, Δ_1 = 0", params, q, rng.normal(size=3 * n)))
    # bends of up to 2.5 rad: beyond the switch of the recursion's Stumpff functions (|Δ| = 2)
    params = random_params(n, rng)
    q = rng.uniform(-1.0, 1.0, 3 * n)
    q[0::3] = 2.0 * np.sign(q[0::3]) + 0.5 * q[0::3]
    q[2::3] *= 0.2
    out.append(("rod, strongly bent", params, q, rng.normal(size=3 * n)))
    return out


def _check(n: int, split: bool = False) -> None:
    oracle, new = formulations(n, split)
    rng = np.random.default_rng(100 + n)
    for label, params, q, qd in _states(n, rng):
        p = params.vector()
        u = rng.normal(size=6 * n)
        x = np.r_[q, qd]
        where = f"n={n}, {label}"
        assert_terms_equal(oracle, new, q, qd, p, TOL, where)
        B = np.asarray(oracle["terms"](q, qd, p)[0])
        if np.linalg.cond(B) > 1e8:
            # straight point-mass chains of n ≥ 5 reach cond(B) ≈ 1e10: neither solve keeps 8
            # digits there and the step's Cholesky (either formulation's) may fail; the terms
            # above are what can be compared
            continue
        # forward dynamics: the solve amplifies rounding by cond(B); the oracle's own Cholesky
        # error is of the same size, so compare the backward error B Δq̈ against the forces
        qdd_o = np.asarray(oracle["dyn"](x, u, p)).ravel()
        qdd_n = np.asarray(new["dyn"](x, u, p)).ravel()
        # q̈ and the step are solves, good to ~ε cond(B) in either formulation: 1e-12 while
        # cond(B) ≤ 4e2 (the rod inertia at n ≤ 4 stays within 1e-12 up to cond 1e4), point
        # masses reach cond(B) ≈ 1e7 at n = 4, the rod inertia 1e5 at n = 8
        points = params.inertia[0] == 0
        solve_tol = max(TOL, 10 * np.finfo(float).eps * np.linalg.cond(B)) if points or n > 4 else TOL
        B_dq = B @ (qdd_n - qdd_o)
        scale = np.abs(B).max() * np.abs(qdd_o).max() if points else np.abs(B @ qdd_o).max()
        assert np.abs(B_dq).max() <= TOL * scale, f"dyn: {where}"
        assert rel(qdd_n, qdd_o) <= solve_tol, f"dyn: {where}: {rel(qdd_n, qdd_o):.2e}"
        assert_steps_equal(oracle, new, x, u, p, (1e-4, 1e-2), solve_tol, where)


@pytest.mark.parametrize("split", [False, True])
@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_recursive_equals_lagrangian(n: int, split: bool) -> None:
    _check(n, split)


@pytest.mark.slow
@pytest.mark.parametrize("split", [False, True])
@pytest.mark.parametrize("n", [5, 6, 7, 8])
def test_recursive_equals_lagrangian_long_chains(n: int, split: bool) -> None:
    _check(n, split)


def test_mass_solver_solves_shifted_mass_matrix() -> None:
    """(B + diag a)⁻¹ b from the O(n) factorisation against a dense solve (n = 3)."""
    n = 3
    mech, _ = robot3d.mechanics(n)
    terms, _, solver = recursive3d.model_terms(mech, n)
    a, b = ca.SX.sym("a", 3 * n), ca.SX.sym("b", 3 * n)
    F = solver.factor(a)
    Fs = ca.SX.sym("F", F.numel())
    solve = ca.Function("s", [Fs, b], [solver.solve(Fs, b)])
    fac = ca.Function("f", [mech.q, a, mech.p], [F, terms.B])
    rng = np.random.default_rng(7)
    for inertia in (True, False):
        p = random_params(n, rng, inertia).vector()
        q = rng.uniform(-1, 1, 3 * n)
        arm = rng.uniform(0, 2, 3 * n)
        Fv, B = fac(q, arm, p)
        rhs = rng.normal(size=3 * n)
        ref = np.linalg.solve(np.asarray(B) + np.diag(arm), rhs)
        assert rel(solve(Fv, rhs), ref) <= 1e-13
    assert recursive3d.FACTOR_PER_SEGMENT * n == F.numel()


def test_ldl_joint_factor_solves_and_forms_udu() -> None:
    """The split recursion's joint factor D = L diag(d) Lᵀ: D⁻¹ u and U D⁻¹ Uᵀ against dense
    numpy at random symmetric positive definite D (including a badly conditioned one)."""
    D, U, u = ca.SX.sym("D", 3, 3), ca.SX.sym("U", 6, 3), ca.SX.sym("u", 3)
    Lv = recursive3d._ldl(D)
    f = ca.Function("f", [D, U, u], [recursive3d._ldl_solve(Lv, u), recursive3d._ldl_udu(Lv, U)])
    rng = np.random.default_rng(9)
    for scale in (1.0, 1e-6):
        M = rng.normal(size=(3, 3))
        Dv = M @ M.T + np.diag([1.0, scale, 1.0])
        Uv, uv = rng.normal(size=(6, 3)), rng.normal(size=3)
        x, udu = f(Dv, Uv, uv)
        assert rel(x, np.linalg.solve(Dv, uv)) <= 1e-12 * np.linalg.cond(Dv)
        ref = Uv @ np.linalg.solve(Dv, Uv.T)
        assert rel(udu, ref) <= 1e-12 * np.linalg.cond(Dv)


def test_inverse_dynamics_inverts_forward_dynamics() -> None:
    """RNEA(q, q̇, ABA(q, q̇, τ)) = τ with tip forces (n = 3, no oracle involved)."""
    n = 3
    q, qd, tau, fe = (ca.SX.sym(s, 3 * n) for s in ("q", "qd", "tau", "fe"))
    L0, m, inertia = (ca.SX.sym(s, n) for s in ("L0", "m", "I"))
    g = ca.SX.sym("g", 3)
    segs = recursive3d.segments(q, qd, L0, m, inertia, n)
    qdd = recursive3d.forward_dynamics(segs, tau, g, fe)
    back = recursive3d.inverse_dynamics(segs, qdd, g, fe)
    f = ca.Function("f", [q, qd, tau, fe, L0, m, inertia, g], [back])
    rng = np.random.default_rng(3)
    args = [rng.uniform(-1, 1, 3 * n), rng.normal(size=3 * n), rng.normal(size=3 * n), rng.normal(size=3 * n)]
    args += [rng.uniform(0.5, 1.5, n), rng.uniform(0.5, 2, n), rng.uniform(0.02, 0.2, n), rng.normal(size=3)]
    assert rel(f(*args), args[2]) <= 1e-13


@pytest.mark.slow
def test_split_equals_inlined_at_sixteen_segments() -> None:
    """n = 16 (beyond the oracle's reach): the split MX graphs of dyn and step against the
    inlined SX recursion, which the oracle tests hold to the Lagrangian for n ≤ 8."""
    n = 16
    mech, _ = robot3d.mechanics(n)
    terms, forward, _ = recursive3d.model_terms(mech, n)
    tau, f_ext = ca.SX.sym("tau", 3 * n), ca.SX.sym("f_ext", 3 * n)
    x, u = ca.vertcat(mech.q, mech.qd), ca.vertcat(tau, f_ext)
    inlined = ca.Function("f", [x, u, mech.p], [forward(tau, f_ext)])
    split = recursive3d.SplitRecursion(mech, n)
    X, U, P = ca.MX.sym("x", 6 * n), ca.MX.sym("u", 6 * n), ca.MX.sym("p", mech.p.numel())
    dyn = ca.Function("g", [X, U, P], [split.qdd(X, U, P)])
    arm = ca.MX.sym("a", 3 * n)
    b = ca.MX.sym("b", 3 * n)
    _, F = split.start(X, U, P, arm)
    solve = ca.Function("s", [X, U, P, arm, b], [split.solve(F, b)])
    B = ca.Function("B", [mech.q, mech.p], [terms.B])
    rng = np.random.default_rng(16)
    for straight in (False, True):
        q = rng.uniform(-0.5, 0.5, 3 * n)
        q[2::3] *= 0.2
        if straight:
            q[0::3] = q[1::3] = 0.0
        xv, uv = np.r_[q, rng.normal(size=3 * n)], rng.normal(size=6 * n)
        p = random_params(n, rng).vector()
        assert rel(dyn(xv, uv, p), inlined(xv, uv, p)) <= TOL
        a, rhs = rng.uniform(0, 1, 3 * n), rng.normal(size=3 * n)
        ref = np.linalg.solve(np.asarray(B(q, p)) + np.diag(a), rhs)
        assert rel(solve(xv, uv, p, a, rhs), ref) <= 1e-12


def test_build_segments_out_of_range(capsys: pytest.CaptureFixture[str]) -> None:
    from softfmu.cli import main

    assert main(["build", "--segments", "4", "17", "--out", "/nonexistent"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["softfmu: error: --segments must be in 1..16, got 17."]


@pytest.mark.slow
@pytest.mark.parametrize("n", [12, 16])
def test_long_chain_free_response_dissipates(n: int) -> None:
    """The compiled n = 12, 16 robot released from a bent state: its energy never grows
    (damping, no input) by more than the integrator's tolerance, and it stays finite."""
    from softfmu import Robot3DParams, SoftRobot3D

    robot = SoftRobot3D(Robot3DParams.uniform(n, inertia=1.0 / 12.0, g=(0.0, 0.0, 9.81)), backend="c")
    q0 = np.tile([0.3, -0.2, 0.0], n)
    tr = robot.simulate(q0, np.zeros(3 * n), 0.5, 0.01)
    E = np.array([robot.energy(q, qd)["E"] for q, qd in zip(tr.q, tr.qd, strict=True)])
    assert np.isfinite(E).all()
    assert np.diff(E).max() <= 1e-6 * np.abs(E).max()
    assert E[-1] < E[0]
