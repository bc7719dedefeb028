"""The 3D PCC robot of n segments as lumped masses (the production formulation, model.md §3).

Each segment's mass sits at its arc's centre of mass; its optional rotational inertia
diag(I, I, 0) acts in the mid-arc frame.  Coordinates q = (Δx_1, Δy_1, δL_1, …), convention C−.

Jacobians and bias accelerations are propagated along the chain by the moving-frame formulas
(the forward pass of recursive Newton–Euler): each segment contributes only derivatives of its
own 3-variable maps, so the cost grows as n² (Jacobian columns) rather than through nested AD
of the whole chain.  Frame S_j moves relative to S_{j−1} with angular velocity w_j q̇_j and
origin velocity ∂t_j q̇_j (both in S_{j−1}); a point fixed in S_j or beyond, at world
position P, gets the Jacobian column R_{j−1}∂t_j + Ω × (P − t_j) with Ω = R_{j−1} w_j.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from ..params import Robot3DParams
from . import pcc3d
from .lagrangian import Body, Mechanics, PointMass
from .params import symbols, views

SX = ca.SX


@dataclass
class _Motion:
    """World-frame pose, velocity and bias acceleration (at q̈ = 0) of a frame or point."""

    R: SX
    pos: SX
    omega: SX
    vel: SX
    alpha: SX
    acc: SX


@dataclass
class Kinematics3D:
    """World-frame kinematics of the chain, symbolic in (q, q̇, p)."""

    tips: list[_Motion]  # frames S_1..S_n
    coms: list[_Motion]  # the segments' mass points (R = mid-arc frame)
    J_tip: list[SX]  # (3 × 3n) linear Jacobian of each tip
    J_com: list[SX]  # (3 × 3n) linear Jacobian of each CoM
    J_mid: list[SX]  # (3 × 3n) world angular Jacobian of each mid-arc frame


def _spatial_w(R: SX, qj: SX) -> SX:
    """w with [w q̇]× = Ṙ Rᵀ: angular-velocity Jacobian of R(q_j) in its parent's frame."""
    dR = ca.jacobian(ca.vec(R), qj)
    return ca.horzcat(*[pcc3d.vee(ca.reshape(dR[:, k], 3, 3) @ R.T) for k in range(qj.numel())])


def _child(parent: _Motion, R_loc: SX, t_loc: SX, w: SX, dt: SX, qj: SX, qdj: SX) -> _Motion:
    """Compose a frame moving relative to ``parent`` (local maps of q_j) into world motion."""
    Rp = parent.R
    w_rel = w @ qdj
    v_rel = dt @ qdj
    alpha_rel = ca.jtimes(w_rel, qj, qdj)
    acc_rel = ca.jtimes(v_rel, qj, qdj)
    r = Rp @ t_loc
    Rw = Rp @ w_rel
    Rv = Rp @ v_rel
    wp = parent.omega
    return _Motion(
        R=Rp @ R_loc,
        pos=parent.pos + r,
        omega=wp + Rw,
        vel=parent.vel + ca.cross(wp, r) + Rv,
        alpha=parent.alpha + Rp @ alpha_rel + ca.cross(wp, Rw),
        acc=parent.acc
        + ca.cross(parent.alpha, r)
        + ca.cross(wp, ca.cross(wp, r))
        + 2 * ca.cross(wp, Rv)
        + Rp @ acc_rel,
    )


def kinematics(q: SX, qd: SX, L0: SX, n: int) -> Kinematics3D:
    z3 = SX.zeros(3)
    base = _Motion(SX.eye(3), z3, z3, z3, z3, z3)
    parent = base
    tips: list[_Motion] = []
    coms: list[_Motion] = []
    # per segment j: Jacobian columns of its own tip frame motion, for downstream points
    cols_t: list[tuple[SX, SX]] = []  # (R_{j−1} ∂t_j, Ω_j) each 3×3
    J_tip, J_com, J_mid = [], [], []
    for j in range(n):
        qj, qdj = q[3 * j : 3 * j + 3], qd[3 * j : 3 * j + 3]
        L = L0[j] + qj[2]
        R_loc = pcc3d.rotation(qj[0], qj[1])
        t_loc = pcc3d.translation(qj[0], qj[1], L)
        c_loc = pcc3d.arc_com(qj[0], qj[1], L)
        Rm_loc = pcc3d.rotation(qj[0] / 2, qj[1] / 2)
        w_t, w_m = _spatial_w(R_loc, qj), _spatial_w(Rm_loc, qj)
        dt, dc = ca.jacobian(t_loc, qj), ca.jacobian(c_loc, qj)

        com = _child(parent, Rm_loc, c_loc, w_m, dc, qj, qdj)
        tip = _child(parent, R_loc, t_loc, w_t, dt, qj, qdj)

        def upstream(point: SX) -> list[SX]:
            # columns of segments i < j: the point rides rigidly on frame S_i
            return [Rdt + _cross_cols(Om, point - tips[i].pos) for i, (Rdt, Om) in enumerate(cols_t)]

        Jc = upstream(com.pos) + [parent.R @ dc]
        Jt = upstream(tip.pos) + [parent.R @ dt]
        Jm = [Om for _, Om in cols_t] + [parent.R @ w_m]
        zeros = [SX.zeros(3, 3)] * (n - j - 1)
        J_com.append(ca.horzcat(*(Jc + zeros)))
        J_tip.append(ca.horzcat(*(Jt + zeros)))
        J_mid.append(ca.horzcat(*(Jm + zeros)))
        cols_t.append((parent.R @ dt, parent.R @ w_t))
        tips.append(tip)
        coms.append(com)
        parent = tip
    return Kinematics3D(tips, coms, J_tip, J_com, J_mid)


def _cross_cols(Om: SX, r: SX) -> SX:
    """Columns Ω_k × r for each column Ω_k of Om."""
    return ca.horzcat(*[ca.cross(Om[:, k], r) for k in range(Om.shape[1])])


def actuation(q: SX, L0: SX, n: int) -> SX:
    """A(q) = blockdiag(A_1, …, A_n); L in A_i is L0_i + δL_i."""
    A = SX.zeros(3 * n, 3 * n)
    for i in range(n):
        dx, dy, dL = q[3 * i], q[3 * i + 1], q[3 * i + 2]
        A[3 * i : 3 * i + 3, 3 * i : 3 * i + 3] = pcc3d.actuation_block(dx, dy, L0[i] + dL)
    return A


def mechanics(n: int) -> tuple[Mechanics, Kinematics3D]:
    q = SX.sym("q", 3 * n)
    qd = SX.sym("qd", 3 * n)
    p, P = symbols(Robot3DParams, n)
    kin = kinematics(q, qd, P["L0"], n)
    masses = [PointMass(P["m"][i], c.pos, kin.J_com[i], c.acc) for i, c in enumerate(kin.coms)]
    bodies = []
    for i, c in enumerate(kin.coms):
        I_body = ca.diag(ca.vertcat(P["inertia"][i], P["inertia"][i], 0))
        # body-frame angular Jacobian and bias: Rᵀ(world ones)
        bodies.append(Body(I_body, c.R, c.R.T @ kin.J_mid[i], c.R.T @ c.alpha))
    tips = [PointMass(SX(0), t.pos, kin.J_tip[i], t.acc) for i, t in enumerate(kin.tips)]
    mech = Mechanics(
        q=q,
        qd=qd,
        p=p,
        masses=masses,
        gravity=P["g"],
        K=ca.diag(P["k"]),
        D=ca.diag(P["beta"]),
        A=actuation(q, P["L0"], n),
        tips=tips,
        bodies=bodies,
    )
    return mech, kin


#: backbone samples per segment in ``backbone`` (s = 0, 1/N, …, 1)
BACKBONE_SAMPLES = 16


def kinematic_functions(mech: Mechanics, kin: Kinematics3D, n: int, name: str) -> dict[str, ca.Function]:
    """fk(q, p) -> (tip positions 3×n, tip rotations 3×3n, CoMs 3×n, mid-arc rotations 3×3n);
    backbone(q, p) -> 3 × n(N+1) points of the arcs, N = BACKBONE_SAMPLES."""
    q, p = mech.q, mech.p
    L0 = views(Robot3DParams, p, n)["L0"]
    pts = []
    R_prev, t_prev = SX.eye(3), SX.zeros(3)
    for j in range(n):
        dx, dy, dL = q[3 * j], q[3 * j + 1], q[3 * j + 2]
        L = L0[j] + dL
        for k in range(BACKBONE_SAMPLES + 1):
            s = k / BACKBONE_SAMPLES
            pts.append(t_prev + R_prev @ pcc3d.translation(s * dx, s * dy, s * L))
        t_prev = t_prev + R_prev @ pcc3d.translation(dx, dy, L)
        R_prev = R_prev @ pcc3d.rotation(dx, dy)
    fk = ca.Function(
        f"{name}_fk",
        [q, p],
        [
            ca.horzcat(*[t.pos for t in kin.tips]),
            ca.horzcat(*[t.R for t in kin.tips]),
            ca.horzcat(*[c.pos for c in kin.coms]),
            ca.horzcat(*[c.R for c in kin.coms]),
        ],
        ["q", "p"],
        ["tips", "R_tips", "coms", "R_mids"],
    )
    backbone = ca.Function(f"{name}_backbone", [q, p], [ca.horzcat(*pts)], ["q", "p"], ["points"])
    return {"fk": fk, "backbone": backbone}
