"""The planar PCC robot of n segments (scenario 1; model.md §4), in two formulations.

Coordinates q = θ = (θ_1, …, θ_n) [rad], one bending angle per segment; the robot hangs
along −y at θ = 0.  With ψ_{i−1} = Σ_{j<i} θ_j, b_i = (L_i/2) sinc(θ_i/2) and the chord
direction d_i = (sin(ψ_{i−1} + θ_i/2), −cos(ψ_{i−1} + θ_i/2)):

    mass_i = tip_{i−1} + b_i d_i        (the chord midpoint, model.md §4)
    tip_i  = tip_{i−1} + 2 b_i d_i      (the arc's end; its tangent angle is ψ_i)

* :func:`mechanics` — the direct smooth form (the production plant): those positions as
  point masses of a :class:`Mechanics`; K = diag(k), D = diag(β), A = I.
* :func:`chain_functions` — the paper's formulation: each segment is the rigid R-P-P-R chain
  ξ_i = m_i(θ_i) = (θ_i/2, b_i, b_i, θ_i/2) with the mass between the two P joints; B_ξ, C_ξ,
  G_ξ of the 4n-joint chain (:mod:`planar_chain`) are mapped back by eqs. (4)–(5):
  B = J_mᵀ B_ξ J_m, C = J_mᵀ(B_ξ J̇_m + C_ξ J_m), G = J_mᵀ G_ξ, J_tip = J_ξ J_m.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from ..params import PlanarParams
from . import planar_chain, smooth
from .lagrangian import Mechanics, PointMass
from .params import symbols, views

SX = ca.SX

#: joints of one segment's augmented rigid chain
SEGMENT_JOINTS = "RPPR"
#: backbone samples per segment in ``backbone`` (s = 0, 1/N, …, 1)
BACKBONE_SAMPLES = 16


def half_chord(theta: SX, L: SX) -> SX:
    """b = (L/2) sinc(θ/2) [m]: half the chord of an arc of length L and angle θ (smooth at 0)."""
    return 0.5 * L * smooth.sinc_w(theta**2 / 4)


@dataclass
class PlanarKinematics:
    """World positions (2,) [m] and tangent angles [rad] along the chain, symbolic in q."""

    tips: list[SX]
    tip_angles: list[SX]
    masses: list[SX]


def kinematics(q: SX, L: SX, n: int) -> PlanarKinematics:
    tip, psi = SX.zeros(2), SX(0)
    tips, angles, masses = [], [], []
    for i in range(n):
        b = half_chord(q[i], L[i])
        d = planar_chain.axis(psi + q[i] / 2)
        masses.append(tip + b * d)
        tip = tip + 2 * b * d
        psi = psi + q[i]
        tips.append(tip)
        angles.append(psi)
    return PlanarKinematics(tips, angles, masses)


def mechanics(n: int) -> tuple[Mechanics, PlanarKinematics]:
    q, qd = SX.sym("q", n), SX.sym("qd", n)
    p, P = symbols(PlanarParams, n)
    kin = kinematics(q, P["L0"], n)
    mech = Mechanics(
        q=q,
        qd=qd,
        p=p,
        masses=[PointMass(P["m"][i], pos) for i, pos in enumerate(kin.masses)],
        gravity=P["g"],
        K=ca.diag(P["k"]),
        D=ca.diag(P["beta"]),
        A=SX.eye(n),
        tips=[PointMass(SX(0), pos) for pos in kin.tips],
    )
    return mech, kin


def augmented_map(q: SX, L: SX, n: int) -> SX:
    """ξ = m(θ) (4n,): per segment (θ_i/2, b_i, b_i, θ_i/2)."""
    parts = []
    for i in range(n):
        b = half_chord(q[i], L[i])
        parts += [q[i] / 2, b, b, q[i] / 2]
    return ca.vertcat(*parts)


def chain_functions(mech: Mechanics, n: int, name: str) -> dict[str, ca.Function]:
    """The augmented-chain formulation of the same robot.

    chain_terms(q, qd, p) -> (B, C, Cqd, G, J_tip) with C from eq. (5) (not re-derived in q);
    chain_fk(q, p) -> (tips 2×n, tip angles n, masses 2×n) from the chain's frames.
    """
    q, qd, p = mech.q, mech.qd, mech.p
    P = views(PlanarParams, p, n)
    joints = SEGMENT_JOINTS * n
    mass_frames = [4 * i + 1 for i in range(n)]  # after the first P joint of each segment
    tip_frames = [4 * i + 3 for i in range(n)]
    ch = planar_chain.dynamics(joints, mass_frames, [P["m"][i] for i in range(n)], P["g"], tip_frames)
    xi_q = augmented_map(q, P["L0"], n)
    Jm = ca.jacobian(xi_q, q)
    Jm_dot = ca.reshape(ca.jtimes(ca.vec(Jm), q, qd), 4 * n, n)
    fr = ch.frames
    exprs = [ch.B, ch.C, ch.G, *ch.J_points]
    exprs += [ca.horzcat(*[fr.origins[j] for j in tip_frames])]
    exprs += [ca.vertcat(*[fr.angles[j] for j in tip_frames])]
    exprs += [ca.horzcat(*[fr.origins[j] for j in mass_frames])]
    sub = ca.substitute(exprs, [ch.xi, ch.xid], [xi_q, Jm @ qd])
    B_xi, C_xi, G_xi = sub[0], sub[1], sub[2]
    J_xi_tips = sub[3 : 3 + n]
    tips, angles, masses = sub[3 + n :]
    B = Jm.T @ B_xi @ Jm
    C = Jm.T @ (B_xi @ Jm_dot + C_xi @ Jm)
    G = Jm.T @ G_xi
    J_tip = ca.vertcat(*[J @ Jm for J in J_xi_tips])
    terms = ca.Function(
        f"{name}_chain_terms",
        [q, qd, p],
        [B, C, C @ qd, G, J_tip],
        ["q", "qd", "p"],
        ["B", "C", "Cqd", "G", "J_tip"],
    )
    fk = ca.Function(
        f"{name}_chain_fk", [q, p], [tips, angles, masses], ["q", "p"], ["tips", "tip_angles", "masses"]
    )
    return {"chain_terms": terms, "chain_fk": fk}


def kinematic_functions(mech: Mechanics, kin: PlanarKinematics, n: int, name: str) -> dict[str, ca.Function]:
    """fk(q, p) -> (tips 2×n, tip angles n, masses 2×n);
    backbone(q, p) -> 2 × n(N+1) points of the arcs, N = BACKBONE_SAMPLES, base first."""
    q, p = mech.q, mech.p
    L = views(PlanarParams, p, n)["L0"]
    pts = []
    base, psi = SX.zeros(2), SX(0)
    for i in range(n):
        for k in range(BACKBONE_SAMPLES + 1):
            s = k / BACKBONE_SAMPLES
            # the sub-arc [0, s] of segment i: angle sθ, length sL
            pts.append(base + 2 * half_chord(s * q[i], s * L[i]) * planar_chain.axis(psi + s * q[i] / 2))
        base, psi = kin.tips[i], kin.tip_angles[i]
    fk = ca.Function(
        f"{name}_fk",
        [q, p],
        [ca.horzcat(*kin.tips), ca.vertcat(*kin.tip_angles), ca.horzcat(*kin.masses)],
        ["q", "p"],
        ["tips", "tip_angles", "masses"],
    )
    backbone = ca.Function(f"{name}_backbone", [q, p], [ca.horzcat(*pts)], ["q", "p"], ["points"])
    return {"fk": fk, "backbone": backbone}
