"""The Slotine–Li law's model part as one kernel per regressor variant (model.md §5).

``law(q, qd, q_d, qd_d, qdd_d, pi_hat, Lambda, Kd, gdir, p) -> (v, Ysig, A, sigma)`` with
e = q_d − q, q̇_r = q̇_d + Λe, q̈_r = q̈_d + Λ(q̇_d − q̇), σ = q̇_r − q̇,
v = Y(q, q̇, q̇_r, q̈_r) π̂ + K_d σ (so τ solves A(q) τ = v), Ysig = Yᵀσ (the adaptation
direction).  Λ and K_d are diagonals; p supplies the stated rest lengths in A(q).  One call
instead of separate Y and A evaluations and two matrix products in Python.  Where Y is too
large to form (the 3D robot beyond DENSE_MAX_SEGMENTS segments: 1232 columns at n = 16), the
kernel takes Y π̂ and Yᵀσ from the regressor's structure (:meth:`.regressor.RegressorParts.products`).
"""

from __future__ import annotations

from collections.abc import Callable

import casadi as ca

SX = ca.SX


Products = Callable[[SX, SX, SX, SX, SX, SX, SX], tuple[SX, SX]]


def law_functions(fns: dict[str, ca.Function], name: str) -> dict[str, ca.Function]:
    """A ``law`` (and ``law_<variant>``) kernel for every regressor ``Y`` (``Y_<variant>``), and
    ``law`` from ``Yprod`` (Y π̂ and Yᵀσ without forming Y, :func:`.regressor.build`) where the
    model has no dense Y."""
    out: dict[str, ca.Function] = {}
    for key in sorted(k for k in fns if k == "Y" or k.startswith("Y_")):
        Yf = fns[key]
        nq = Yf.size1_in(0)

        def dense(
            q: SX, qd: SX, qdr: SX, qddr: SX, gdir: SX, pi_hat: SX, sigma: SX, Yf: ca.Function = Yf
        ) -> tuple[SX, SX]:
            Y = ca.reshape(Yf(q, qd, qdr, qddr, gdir), Yf.size1_in(0), -1)
            return Y @ pi_hat, Y.T @ sigma

        n_pi = Yf.numel_out(0) // nq
        out["law" + key[1:]] = _law(fns["terms"], nq, Yf.size1_in(4), n_pi, dense, f"{name}_law{key[1:]}")
    if "Yprod" in fns and "law" not in out:
        P = fns["Yprod"]

        def products(q: SX, qd: SX, qdr: SX, qddr: SX, gdir: SX, pi_hat: SX, sigma: SX) -> tuple[SX, SX]:
            Ypi, Ysig = P(q, qd, qdr, qddr, gdir, pi_hat, sigma)
            return Ypi, Ysig

        out["law"] = _law(fns["terms"], P.size1_in(0), P.size1_in(4), P.size1_in(5), products, f"{name}_law")
    return out


def _law(terms: ca.Function, nq: int, n_gdir: int, n_pi: int, products: Products, name: str) -> ca.Function:
    """The law kernel of the module docstring over (Y π̂, Yᵀσ) = products(q, q̇, q̇_r, q̈_r, ĝ, π̂, σ)."""
    q, qd, q_d, qd_d, qdd_d = (SX.sym(s, nq) for s in ("q", "qd", "q_d", "qd_d", "qdd_d"))
    lam, kd = SX.sym("Lambda", nq), SX.sym("Kd", nq)
    gdir = SX.sym("gdir", n_gdir)
    p = SX.sym("p", terms.size1_in(2))
    pi_hat = SX.sym("pi_hat", n_pi)
    e = q_d - q
    qdr = qd_d + lam * e
    qddr = qdd_d + lam * (qd_d - qd)
    sigma = qdr - qd
    Ypi, Ysig = products(q, qd, qdr, qddr, gdir, pi_hat, sigma)
    A = terms(q, SX.zeros(nq), p)[terms.name_out().index("A")]
    return ca.Function(
        name,
        [q, qd, q_d, qd_d, qdd_d, pi_hat, lam, kd, gdir, p],
        [Ypi + kd * sigma, Ysig, A, sigma],
        ["q", "qd", "q_d", "qd_d", "qdd_d", "pi_hat", "Lambda", "Kd", "gdir", "p"],
        ["v", "Ysig", "A", "sigma"],
    )
