"""The Slotine–Li law's model part as one kernel per regressor variant (model.md §5).

``law(q, qd, q_d, qd_d, qdd_d, pi_hat, Lambda, Kd, gdir, p) -> (v, Ysig, A, sigma)`` with
e = q_d − q, q̇_r = q̇_d + Λe, q̈_r = q̈_d + Λ(q̇_d − q̇), σ = q̇_r − q̇,
v = Y(q, q̇, q̇_r, q̈_r) π̂ + K_d σ (so τ solves A(q) τ = v), Ysig = Yᵀσ (the adaptation
direction).  Λ and K_d are diagonals; p supplies the stated rest lengths in A(q).  One call
instead of separate Y and A evaluations and two matrix products in Python.
"""

from __future__ import annotations

import casadi as ca

SX = ca.SX


def law_functions(fns: dict[str, ca.Function], name: str) -> dict[str, ca.Function]:
    """A ``law`` (and ``law_<variant>``) kernel for every regressor ``Y`` (``Y_<variant>``)."""
    terms = fns["terms"]
    i_A = terms.name_out().index("A")
    out: dict[str, ca.Function] = {}
    for key in sorted(k for k in fns if k == "Y" or k.startswith("Y_")):
        Yf = fns[key]
        nq = Yf.size1_in(0)
        q, qd, q_d, qd_d, qdd_d = (SX.sym(s, nq) for s in ("q", "qd", "q_d", "qd_d", "qdd_d"))
        lam, kd = SX.sym("Lambda", nq), SX.sym("Kd", nq)
        gdir = SX.sym("gdir", Yf.size1_in(4))
        p = SX.sym("p", terms.size1_in(2))
        e = q_d - q
        qdr = qd_d + lam * e
        qddr = qdd_d + lam * (qd_d - qd)
        sigma = qdr - qd
        Y = ca.reshape(Yf(q, qd, qdr, qddr, gdir), nq, -1)
        pi_hat = SX.sym("pi_hat", Y.size2())
        A = terms(q, SX.zeros(nq), p)[i_A]
        suffix = key[1:]
        out["law" + suffix] = ca.Function(
            f"{name}_law{suffix}",
            [q, qd, q_d, qd_d, qdd_d, pi_hat, lam, kd, gdir, p],
            [Y @ pi_hat + kd * sigma, Y.T @ sigma, A, sigma],
            ["q", "qd", "q_d", "qd_d", "qdd_d", "pi_hat", "Lambda", "Kd", "gdir", "p"],
            ["v", "Ysig", "A", "sigma"],
        )
    return out
