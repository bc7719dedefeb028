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
"""

from __future__ import annotations

import casadi as ca

from .. import dopri5
from .. import ros34pw2 as tab
from .lagrangian import Mechanics, dynamics
from .linalg import chol_factor, chol_solve, chol_solve_factored

SX = ca.SX


def build(mech: Mechanics, name: str) -> dict[str, ca.Function]:
    """All standard functions of one model; ``name`` prefixes every function name."""
    d = dynamics(mech)
    q, qd, p = mech.q, mech.qd, mech.p
    nu = mech.A.shape[1]
    tau = SX.sym("tau", nu)
    f_ext = SX.sym("f_ext", mech.dim * len(mech.tips))
    x, u = ca.vertcat(q, qd), ca.vertcat(tau, f_ext)
    rhs = mech.A @ tau + d.J_tip.T @ f_ext - d.Cqd - d.G - mech.K @ q - mech.D @ qd
    qdd = chol_solve(d.B, rhs)

    f: dict[str, ca.Function] = {}
    f["dyn"] = ca.Function(f"{name}_dyn", [x, u, p], [qdd], ["x", "u", "p"], ["qdd"])
    f["terms"] = ca.Function(
        f"{name}_terms",
        [q, qd, p],
        [d.B, d.Cqd, d.G, mech.A, d.J_tip, mech.K, mech.D],
        ["q", "qd", "p"],
        ["B", "Cqd", "G", "A", "J_tip", "K", "D"],
    )
    f["C"] = ca.Function(f"{name}_C", [q, qd, p], [d.christoffel_C()], ["q", "qd", "p"], ["C"])
    f["energy"] = ca.Function(
        f"{name}_energy", [x, p], [d.T, d.U_gravity, d.U_elastic], ["x", "p"], ["T", "U_g", "U_e"]
    )
    f["step"] = _step(mech, x, u, qdd, d.B, name)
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


def _step(mech: Mechanics, x: SX, u: SX, qdd: SX, B: SX, name: str) -> ca.Function:
    """The ROS34PW2 step as an MX graph over three compact SX functions — the start
    (q̈ and the Cholesky factor of B + hγD + h²γ²K), the dynamics (called once per later stage)
    and the stage solve (once per stage) — so the generated code holds each only once: a
    quarter of the fully inlined code, which keeps it in the processor's caches."""
    n = mech.nq
    p = mech.p
    h = SX.sym("h")
    hg = h * tab.GAMMA
    K, D = mech.K, mech.D
    L = chol_factor(B + hg * D + hg**2 * K)
    tril = [(i, j) for i in range(n) for j in range(i + 1)]
    cse = {"cse": True}
    start = ca.Function(
        f"{name}_step_start", [x, u, p, h], [qdd, ca.vertcat(*[L[i][j] for i, j in tril]), B], cse
    )
    dyn = ca.Function(f"{name}_step_dyn", [x, u, p], [qdd], cse)
    r, Lv, Bs = SX.sym("r", 2 * n), SX.sym("L", len(tril)), SX.sym("B", n, n)
    Lm = [[SX(0)] * n for _ in range(n)]
    for k, (i, j) in enumerate(tril):
        Lm[i][j] = Lv[k]
    rq, rv = r[:n], r[n:]
    uv = chol_solve_factored(Lm, hg * (Bs @ rv - hg * (K @ rq)))
    stage = ca.Function(f"{name}_step_stage", [r, Lv, Bs, p, h], [ca.vertcat(hg * (rq + uv), uv)], cse)

    X, Uin, P, H = ca.MX.sym("x", 2 * n), ca.MX.sym("u", u.numel()), ca.MX.sym("p", p.numel()), ca.MX.sym("h")
    qdd0, Lval, Bval = start(X, Uin, P, H)
    U: list[ca.MX] = []
    for i in range(tab.STAGES):
        xi = X + sum((a * U[j] for j, a in enumerate(tab.A[i]) if a != 0.0), ca.MX.zeros(2 * n))
        f_val = ca.vertcat(xi[n:], qdd0 if i == 0 else dyn(xi, Uin, P))
        ri = f_val + sum((c / H * U[j] for j, c in enumerate(tab.C[i]) if c != 0.0), ca.MX.zeros(2 * n))
        U.append(stage(ri, Lval, Bval, P, H))
    x_new = X + sum((mi * U[i] for i, mi in enumerate(tab.M) if mi != 0.0), ca.MX.zeros(2 * n))
    err_raw = sum((ei * U[i] for i, ei in enumerate(tab.E) if ei != 0.0), ca.MX.zeros(2 * n))
    # filtered estimate (I − hγW)⁻¹ err (Shampine's filter, as in RADAU5): the embedded
    # solution does not damp the stiff modes; one more stage solve
    err = stage(err_raw / (H * tab.GAMMA), Lval, Bval, P, H)
    f0 = ca.vertcat(X[n:], qdd0)
    return ca.Function(
        f"{name}_step", [X, Uin, P, H], [x_new, err, f0], ["x", "u", "p", "h"], ["x_new", "err", "f0"]
    )
