"""The CasADi functions every model provides, built from its :class:`Mechanics`.

Signature conventions (shared with :mod:`softfmu.runtime`):

* x = (q, q̇) : (2 nq,)   u = (τ, f_ext) : (nu + dim·n_tips,)   p : model parameter vector
* ``dyn(x, u, p) -> q̈``  forward dynamics (Cholesky of B)
* ``step(x, u, p, h) -> (x_new, err, f0)``  one ROS34PW2 step on ẋ = (q̇, q̈), see below;
  f0 = ẋ at x (its first stage, free), which with x, x_new and ẋ at x_new gives the cubic
  Hermite interpolant between the two (the dense output of ``simulate``)
* ``step_dopri5(x, u, p, h) -> (x_new, err, dense, stiff)``  one DOPRI5 step (explicit, order 5,
  for the non-stiff models): ``dense`` = (r₂, r₃, r₄) of its continuous extension and
  ``stiff`` = (‖k₇ − k₆‖², ‖x_new − x₆‖²), its stiffness test (:mod:`softfmu.dopri5`)
* ``terms(q, qd, p) -> (B, C q̇, G, A, J_tip, K, D)``, ``C(q, qd, p) -> C`` (Christoffel),
  ``energy(x, p) -> (T, U_g, U_e)``

The step is a Rosenbrock–W method: it keeps order 3 whatever matrix replaces the Jacobian, so
the matrix is chosen to capture exactly what makes these models stiff (model.md §3): the
linear spring and damper acting through the badly conditioned inertia,
W = [[0, I], [−B⁻¹K, −B⁻¹D]], with B taken at the step start.  A stage
(I/(hγ) − W)(u_q, u_v) = (r_q, r_v) then reduces, without ever inverting B, to

    (B + hγ D + h²γ² K) u_v = hγ (B r_v − hγ K r_q),    u_q = hγ (r_q + u_v)

whose matrix is symmetric positive definite (one Cholesky factorisation per step).

A model with an O(n) formulation hands :func:`build` its own terms and a
:class:`MassOperator`: the stage is then solved as
u_v = hγ (r_v − M⁻¹((hγD + h²γ²K) r_v + hγK r_q)), M = B + hγD + h²γ²K (the same equation),
with M factored once per step and each M⁻¹ an O(n) recursion instead of a dense Cholesky.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol, runtime_checkable

import casadi as ca

from .. import dopri5
from .. import ros34pw2 as tab
from ..errors import GenerationError
from .lagrangian import Dynamics, Mechanics, dynamics
from .linalg import chol_factor, chol_solve, chol_solve_factored

SX = ca.SX


class MassOperator(Protocol):
    """M = B(q) + diag(a) as a factorisation and its solves (SX in mech.q, mech.p)."""

    def factor(self, armature: SX) -> SX:
        """The factorisation of B + diag(armature) as one vector."""
        ...

    def solve(self, F: SX, b: SX) -> SX:
        """M⁻¹ b for a factorisation F (a symbol shaped as :meth:`factor`'s result)."""
        ...


@runtime_checkable
class SplitOperator(Protocol):
    """A model whose forward dynamics and stage solves are MX graphs over small per-segment
    functions (code size independent of n): q̈, the step start (q̈ and the factorisation of
    B + diag(armature)), M⁻¹ b and (diag K, diag D), all on MX."""

    split: bool

    def qdd(self, x: ca.MX, u: ca.MX, p: ca.MX) -> ca.MX: ...

    def start(self, x: ca.MX, u: ca.MX, p: ca.MX, armature: ca.MX) -> tuple[ca.MX, ca.MX]: ...

    def solve(self, F: ca.MX, b: ca.MX) -> ca.MX: ...

    def stiffness_damping(self, p: ca.MX) -> tuple[ca.MX, ca.MX]: ...


def build(
    mech: Mechanics,
    name: str,
    terms: Dynamics | None = None,
    forward: Callable[[SX, SX], SX] | None = None,
    solver: MassOperator | SplitOperator | None = None,
    christoffel: bool = True,
) -> dict[str, ca.Function]:
    """All standard functions of one model; ``name`` prefixes every function name.

    By default every term comes from the Lagrangian of ``mech`` (:func:`.lagrangian.dynamics`)
    and q̈ from a Cholesky solve of B; a model may supply its own ``terms``, ``forward``
    (a callable (tau, f_ext) -> q̈) and stage ``solver`` instead; a split solver
    (:class:`SplitOperator`) also gives ``dyn``.  ``christoffel``: whether to build ``C``
    (O(n³) by AD of B: 1.3e6 instructions for the 3D robot at n = 16)."""
    d = dynamics(mech) if terms is None else terms
    q, qd, p = mech.q, mech.qd, mech.p
    nu = mech.A.shape[1]
    tau = SX.sym("tau", nu)
    f_ext = SX.sym("f_ext", mech.dim * len(mech.tips))
    x, u = ca.vertcat(q, qd), ca.vertcat(tau, f_ext)
    if forward is None:
        rhs = mech.A @ tau + d.J_tip.T @ f_ext - d.Cqd - d.G - mech.K @ q - mech.D @ qd
        qdd = chol_solve(d.B, rhs)
    else:
        qdd = forward(tau, f_ext)

    f: dict[str, ca.Function] = {}
    if isinstance(solver, SplitOperator):
        X, Uin, P = ca.MX.sym("x", x.numel()), ca.MX.sym("u", u.numel()), ca.MX.sym("p", p.numel())
        f["dyn"] = ca.Function(f"{name}_dyn", [X, Uin, P], [solver.qdd(X, Uin, P)], ["x", "u", "p"], ["qdd"])
    else:
        f["dyn"] = ca.Function(f"{name}_dyn", [x, u, p], [qdd], ["x", "u", "p"], ["qdd"])
    f["terms"] = ca.Function(
        f"{name}_terms",
        [q, qd, p],
        [d.B, d.Cqd, d.G, mech.A, d.J_tip, mech.K, mech.D],
        ["q", "qd", "p"],
        ["B", "Cqd", "G", "A", "J_tip", "K", "D"],
    )
    if christoffel:
        f["C"] = ca.Function(f"{name}_C", [q, qd, p], [d.christoffel_C()], ["q", "qd", "p"], ["C"])
    f["energy"] = ca.Function(
        f"{name}_energy", [x, p], [d.T, d.U_gravity, d.U_elastic], ["x", "p"], ["T", "U_g", "U_e"]
    )
    f["step"] = _step(mech, x, u, qdd, d.B, name, solver)
    f["step_dopri5"] = _step_dopri5(f["dyn"], name)
    return f


def _step_dopri5(dyn: ca.Function, name: str) -> ca.Function:
    """One DOPRI5 step as an MX graph over the model's ``dyn(x, u, p) -> q̈`` (called once per
    stage: the generated code holds the dynamics once).  It needs nothing else of the model,
    so any formulation of ``dyn`` serves."""
    n = dyn.size1_in(0) // 2
    nu, n_p = dyn.size1_in(1), dyn.size1_in(2)
    if dyn.is_a("SXFunction"):  # common subexpressions merged, as in the other kernels
        ins = dyn.sx_in()
        dyn = ca.Function(f"{name}_dopri5_dyn", ins, dyn.call(ins), {"cse": True})

    def rhs(xi: ca.MX, Uin: ca.MX, P: ca.MX) -> ca.MX:
        return ca.vertcat(xi[n:], dyn(xi, Uin, P))

    X, Uin, P, H = ca.MX.sym("x", 2 * n), ca.MX.sym("u", nu), ca.MX.sym("p", n_p), ca.MX.sym("h")
    k: list[ca.MX] = []
    xi = X
    for i in range(7):
        if i > 0:
            xi = X + H * sum((a * k[j] for j, a in enumerate(dopri5.A[i]) if a != 0.0), ca.MX.zeros(2 * n))
        if i == 5:
            x6 = xi
        k.append(rhs(xi, Uin, P))
    x_new = xi  # the seventh stage sits at x + h Σ b_i k_i (first same as last)
    err = H * sum((e * k[i] for i, e in enumerate(dopri5.E) if e != 0.0), ca.MX.zeros(2 * n))
    r1 = x_new - X
    r2 = H * k[0] - r1
    r3 = r1 - H * k[6] - r2
    r4 = H * sum((dd * k[i] for i, dd in enumerate(dopri5.D) if dd != 0.0), ca.MX.zeros(2 * n))
    dk, dx = k[6] - k[5], x_new - x6
    stiff = ca.vertcat(ca.dot(dk, dk), ca.dot(dx, dx))
    return ca.Function(
        f"{name}_step_dopri5",
        [X, Uin, P, H],
        [x_new, err, ca.vertcat(r2, r3, r4), stiff],
        ["x", "u", "p", "h"],
        ["x_new", "err", "dense", "stiff"],
    )


def _step(
    mech: Mechanics,
    x: SX,
    u: SX,
    qdd: SX,
    B: SX,
    name: str,
    solver: MassOperator | SplitOperator | None = None,
) -> ca.Function:
    """The ROS34PW2 step as an MX graph over three compact SX functions — the start
    (q̈ and the Cholesky factor of B + hγD + h²γ²K), the dynamics (called once per later stage)
    and the stage solve (once per stage) — so the generated code holds each only once: a
    quarter of the fully inlined code, which keeps it in the processor's caches."""
    n = mech.nq
    p = mech.p
    h = SX.sym("h")
    hg = h * tab.GAMMA
    K, D = mech.K, mech.D
    cse = {"cse": True}
    r = SX.sym("r", 2 * n)
    rq, rv = r[:n], r[n:]
    if isinstance(solver, SplitOperator):
        start, dyn, stage = _split_stage_functions(solver, n, u.numel(), p.numel(), name)
    elif solver is None:
        L = chol_factor(B + hg * D + hg**2 * K)
        tril = [(i, j) for i in range(n) for j in range(i + 1)]
        start = ca.Function(
            f"{name}_step_start", [x, u, p, h], [qdd, ca.vertcat(*[L[i][j] for i, j in tril]), B], cse
        )
        Lv, Bs = SX.sym("L", len(tril)), SX.sym("B", n, n)
        Lm = [[SX(0)] * n for _ in range(n)]
        for k, (i, j) in enumerate(tril):
            Lm[i][j] = Lv[k]
        uv = chol_solve_factored(Lm, hg * (Bs @ rv - hg * (K @ rq)))
        stage_in = [Lv, Bs]
    else:  # M = B + diag(hγ D + h²γ² K) factored by the model (D, K diagonal)
        if not (ca.is_equal(K, ca.diag(ca.diag(K))) and ca.is_equal(D, ca.diag(ca.diag(D)))):
            raise GenerationError("A MassOperator needs diagonal K and D.")
        Fx = solver.factor(hg * ca.diag(D) + hg**2 * ca.diag(K))
        start = ca.Function(f"{name}_step_start", [x, u, p, h], [qdd, Fx], cse)
        Fs = SX.sym("F", Fx.numel())
        uv = hg * (rv - solver.solve(Fs, (hg * D + hg**2 * K) @ rv + hg * (K @ rq)))
        stage_in = [Fs]
    if not isinstance(solver, SplitOperator):
        dyn = ca.Function(f"{name}_step_dyn", [x, u, p], [qdd], cse)
        stage = ca.Function(f"{name}_step_stage", [r, *stage_in, p, h], [ca.vertcat(hg * (rq + uv), uv)], cse)

    X, Uin, P, H = ca.MX.sym("x", 2 * n), ca.MX.sym("u", u.numel()), ca.MX.sym("p", p.numel()), ca.MX.sym("h")
    qdd0, *fac = start(X, Uin, P, H)
    U: list[ca.MX] = []
    for i in range(tab.STAGES):
        xi = X + sum((a * U[j] for j, a in enumerate(tab.A[i]) if a != 0.0), ca.MX.zeros(2 * n))
        f_val = ca.vertcat(xi[n:], qdd0 if i == 0 else dyn(xi, Uin, P))
        ri = f_val + sum((c / H * U[j] for j, c in enumerate(tab.C[i]) if c != 0.0), ca.MX.zeros(2 * n))
        U.append(stage(ri, *fac, P, H))
    x_new = X + sum((mi * U[i] for i, mi in enumerate(tab.M) if mi != 0.0), ca.MX.zeros(2 * n))
    err_raw = sum((ei * U[i] for i, ei in enumerate(tab.E) if ei != 0.0), ca.MX.zeros(2 * n))
    # filtered estimate (I − hγW)⁻¹ err (Shampine's filter, as in RADAU5): the embedded
    # solution does not damp the stiff modes; one more stage solve
    err = stage(err_raw / (H * tab.GAMMA), *fac, P, H)
    f0 = ca.vertcat(X[n:], qdd0)
    return ca.Function(
        f"{name}_step", [X, Uin, P, H], [x_new, err, f0], ["x", "u", "p", "h"], ["x_new", "err", "f0"]
    )


def _split_stage_functions(
    solver: SplitOperator, n: int, nu: int, n_p: int, name: str
) -> tuple[ca.Function, ca.Function, ca.Function]:
    """start (x, u, p, h) -> (q̈, F), dyn (x, u, p) -> q̈ and stage (r, F, p, h) -> (u_q, u_v)
    from the solver's per-segment functions (start and dyn MX graphs over them, the stage
    one SX function); the stage solves
    (B + hγD + h²γ²K) u_v = hγ (B r_v − hγ K r_q) as
    u_v = hγ (r_v − M⁻¹((hγD + h²γ²K) r_v + hγK r_q))."""
    X, U, P, H = ca.MX.sym("x", 2 * n), ca.MX.sym("u", nu), ca.MX.sym("p", n_p), ca.MX.sym("h")
    hg = H * tab.GAMMA
    k, d = solver.stiffness_damping(P)
    arm = hg * d + hg**2 * k
    qdd0, F = solver.start(X, U, P, arm)
    # the stages' weights (hγD + h²γ²K, hγK) are formed once, in the start, and travel with F
    Fw = ca.vertcat(F, arm, hg * k)
    start = ca.Function(f"{name}_step_start", [X, U, P, H], [qdd0, Fw])
    dyn = ca.Function(f"{name}_step_dyn", [X, U, P], [solver.qdd(X, U, P)])
    # F in the start's own sparsity (the solver may leave structural zeros out)
    r, Fs = ca.MX.sym("r", 2 * n), ca.MX.sym("F", Fw.sparsity())
    rq, rv = r[:n], r[n:]
    nF = F.numel()
    arm_s, hk_s = Fs[nF : nF + n], Fs[nF + n :]
    uv = hg * (rv - solver.solve(Fs[:nF], arm_s * rv + hk_s * rq))
    stage = ca.Function(f"{name}_step_stage", [r, Fs, P, H], [ca.vertcat(hg * (rq + uv), uv)])
    # the stage solve inlined into one SX function (≈ 170 operations per segment, so it
    # compiles in seconds even at n = 16): it reads each entry of F once instead of once per
    # pass and makes no 2n calls; 0.97x the step (median of per-round ratios, n = 16)
    expanded = stage.expand()
    stage_in = expanded.sx_in()
    stage = ca.Function(stage.name(), stage_in, expanded.call(stage_in), {"cse": True})
    return start, dyn, stage
