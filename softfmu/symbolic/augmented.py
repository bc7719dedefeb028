"""The paper's own formulation: the augmented rigid robot, 10 joints per segment (model.md §2),
and eqs. (4)–(6):  ξ = m(q),  ξ̇ = J_m q̇,  ξ̈ = J̇_m q̇ + J_m q̈  and

    B = J_mᵀ B_ξ J_m,   C q̇ = J_mᵀ (B_ξ J̇_m q̇ + C_ξ(ξ, J_m q̇) J_m q̇),   G = J_mᵀ G_ξ.

This is a cross-check of the production model (:mod:`.robot3d`), not a replacement: J_m is
unbounded at the straight configuration (‖J_m‖₂ = 2/Δ_i for small Δ_i, through the four
φ joints; the hypothesis ‖J_m‖ < 1 of the paper's Prop. 1 fails).  Measured: B and G stay at
rounding level down to Δ = 1e-9, C q̇ loses accuracy like 1e-15/Δ (relative), and all three are
undefined (NaN) at Δ = 0, while the pose and the production formulas are smooth there.

Map of one segment (table of model.md §2, written in convention C+; the project's C− is fed as
(−Δx, −Δy)), with x = Δ/2, S = sinc x, u = (sinc x − cos x)/x²:

    ξ = (φ, Δ/2 − η, b, η, −φ,  φ, η, b, Δ/2 − η, −φ),   joints R_z R_y P_z R_y R_z | R_z R_y P_z R_y R_z
    φ = atan2(−Δy, −Δx),  η = atan2(x u, S),  b = (L/2) √(x² u² + S²)

(η = atan(x u / S) for Δ < 2π, as in model.md; atan2 keeps the CoM on the right side beyond.)
The mass link (m_i and the rotational inertia diag(I_i, I_i, 0), ``inertia[i]``) rides rigidly
after joint 5, at the arc CoM, in the mid-arc tangent frame R_z(φ) R_y(Δ/2) R_z(−φ).
"""

from __future__ import annotations

import casadi as ca

from ..params import Robot3DParams
from .params import symbols
from .rigid import Chain, Joint, Link
from .smooth import sinc_w, u_w

SX = ca.SX

#: the 10 joints of one segment (model.md §2)
SEGMENT_JOINTS: tuple[Joint, ...] = tuple(
    Joint(kind, axis)  # type: ignore[arg-type]
    for kind, axis in ("Rz", "Ry", "Pz", "Ry", "Rz", "Rz", "Ry", "Pz", "Ry", "Rz")
)
JOINTS_PER_SEGMENT = len(SEGMENT_JOINTS)
#: the mass link is rigidly attached after this joint of its segment (1-based, as in the table)
MASS_JOINT = 5


def segment_xi(dx: SX, dy: SX, L: SX) -> SX:
    """ξ_i = m_i(Δx, Δy, L) (10,) of one segment, q in convention C−, L = L0 + δL [m]."""
    w = dx**2 + dy**2
    delta = ca.sqrt(w)
    phi = ca.atan2(-dy, -dx)  # C+ feed (−Δx, −Δy)
    wx = w / 4  # x² with x = Δ/2
    S, u = sinc_w(wx), u_w(wx)
    eta = ca.atan2(delta / 2 * u, S)
    b = L / 2 * ca.sqrt(wx * u**2 + S**2)
    half = delta / 2 - eta
    return ca.vertcat(phi, half, b, eta, -phi, phi, eta, b, half, -phi)


def xi_map(q: SX, L0: SX, n: int) -> SX:
    """ξ = m(q) (10n,) for q (3n,) and rest lengths L0 (n,) [m]."""
    return ca.vertcat(*[segment_xi(q[3 * i], q[3 * i + 1], L0[i] + q[3 * i + 2]) for i in range(n)])


def chain(m: SX, inertia: SX, n: int) -> Chain:
    """The augmented rigid robot of n segments: masses m (n,) [kg] at the origin of the mass
    link frames, rotational inertias diag(I, I, 0) with I = inertia (n,) [kg·m²]."""
    links = [
        Link(
            frame=JOINTS_PER_SEGMENT * i + MASS_JOINT,
            mass=m[i],
            com=SX.zeros(3),
            inertia=ca.diag(ca.vertcat(inertia[i], inertia[i], 0)),
        )
        for i in range(n)
    ]
    return Chain(SEGMENT_JOINTS * n, links)


def paper_functions(n: int, name: str) -> dict[str, ca.Function]:
    """CasADi functions of the paper's formulation for n segments; p is the flat vector of
    :class:`~softfmu.params.Robot3DParams`.  ``name`` prefixes the function names.

    * ``paper_terms(q, qd, p) -> (B (3n×3n), Cqd (3n,), G (3n,))``  eq. (6) terms via (4)–(5)
    * ``paper_chain(q, p) -> (xi (10n,), ends (3×n), R_ends (3×3n), masses (3×n), R_masses (3×3n))``
      world frames at the end of each segment's 10 joints and of each mass link [m]
    * ``paper_J_m(q, qd, p) -> (J_m (10n×3n), Jd_m_qd (10n,))``  J_m = ∂m/∂q and J̇_m q̇
    * ``paper_rigid(xi, xid, xidd, p) -> (tau, B_xi, G_xi, Cxi_xid)``  the rigid robot of eq. (4):
      RNE τ_ξ = ID(ξ, ξ̇, ξ̈, g) (10n,), CRBA B_ξ (10n×10n), G_ξ (10n,), C_ξ(ξ, ξ̇) ξ̇ (10n,)
    """
    N = JOINTS_PER_SEGMENT * n
    p, P = symbols(Robot3DParams, n)  # P: views of p per field (params.views)
    rob = chain(P["m"], P["inertia"], n)

    xi, xid, xidd = SX.sym("xi", N), SX.sym("xid", N), SX.sym("xidd", N)
    g = P["g"]
    rigid = ca.Function(
        f"{name}_paper_rigid",
        [xi, xid, xidd, p],
        [
            rob.inverse_dynamics(xi, xid, xidd, g),
            rob.inertia_matrix(xi),
            rob.gravity_vector(xi, g),
            rob.velocity_term(xi, xid),
        ],
        ["xi", "xid", "xidd", "p"],
        ["tau", "B_xi", "G_xi", "Cxi_xid"],
    )

    q, qd = SX.sym("q", 3 * n), SX.sym("qd", 3 * n)
    xi_q = xi_map(q, P["L0"], n)
    J_m = ca.jacobian(xi_q, q)
    xid_q = J_m @ qd
    Jd_m_qd = ca.jtimes(xid_q, q, qd)  # J̇_m q̇, the second time derivative of m at q̈ = 0

    _, B_xi, G_xi, Cxi_xid = rigid(xi_q, xid_q, SX.zeros(N), p)
    B = J_m.T @ B_xi @ J_m
    Cqd = J_m.T @ (B_xi @ Jd_m_qd + Cxi_xid)
    G = J_m.T @ G_xi

    fr = rob.frames(xi_q)
    ends = [fr[JOINTS_PER_SEGMENT * (i + 1)] for i in range(n)]
    mids = [fr[JOINTS_PER_SEGMENT * i + MASS_JOINT] for i in range(n)]
    return {
        "paper_terms": ca.Function(
            f"{name}_paper_terms", [q, qd, p], [B, Cqd, G], ["q", "qd", "p"], ["B", "Cqd", "G"]
        ),
        "paper_chain": ca.Function(
            f"{name}_paper_chain",
            [q, p],
            [
                xi_q,
                ca.horzcat(*[f.p for f in ends]),
                ca.horzcat(*[f.R for f in ends]),
                ca.horzcat(*[f.p for f in mids]),
                ca.horzcat(*[f.R for f in mids]),
            ],
            ["q", "p"],
            ["xi", "ends", "R_ends", "masses", "R_masses"],
        ),
        "paper_J_m": ca.Function(
            f"{name}_paper_J_m", [q, qd, p], [J_m, Jd_m_qd], ["q", "qd", "p"], ["J_m", "Jd_m_qd"]
        ),
        "paper_rigid": rigid,
    }
