"""The 3D PCC robot's dynamics by O(n) recursions (Newton–Euler and articulated body).

Each segment i is one body on a smooth 3-DOF joint q_i = (Δx, Δy, δL) (convention C−).  The
joint moves two things relative to the frame S_{i−1} at the segment's base: the segment's body
(its mass m_i at the arc's centre of mass, its rotational inertia diag(I_i, I_i, 0) in the
mid-arc frame) and the tip frame S_i that carries the rest of the chain.  Both motions are
configuration dependent; they come from the smooth closed forms of :mod:`.pcc3d`, differentiated
in the segment's own three variables only.

Spatial vectors are in world coordinates at the world origin, motion (ω; v_O) and force
(n_O; f), v_O the velocity of the body point that passes through the origin.  Per segment:

* S_b, S_t (6×3): the motion subspaces of the body and of the tip frame; spatial velocities
  V_b,i = V_{i−1} + S_b,i q̇_i and V_i = V_{i−1} + S_t,i q̇_i;
* c_b, c_t (6,): the velocity-product accelerations Ṡ q̇ (q̈_i = 0), so that
  A_b,i = A_{i−1} + S_b,i q̈_i + c_b,i and A_i = A_{i−1} + S_t,i q̈_i + c_t,i; gravity is the
  base acceleration A_0 = (0; −g);
* I_b (6×6): the body's spatial inertia, p_b = V_b ×* (I_b V_b) its velocity-product force.

Recursions (each O(n)):

* :func:`inverse_dynamics` (recursive Newton–Euler): τ = B q̈ + C q̇ + G − J_tipᵀ f_ext, with
  τ_i = S_b,iᵀ f_b,i + S_t,iᵀ W_{i+1} and W_i the wrench the part beyond joint i needs;
* :func:`forward_dynamics` (articulated body): q̈ from τ, with an optional diagonal "armature"
  added to B (the step's B + hγD + h²γ²K), joint inertia D_i = S_bᵀ I_b S_b + S_tᵀ I^A S_t;
* :func:`mass_matrix` (composite rigid body): B (dense output, O(n²) entries);
* :class:`MassSolver`: (B + diag a)⁻¹ b as a factorisation (per segment S_t, U, chol D) made
  once and O(n) solves, for the integrator's stage equations.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import casadi as ca

from ..errors import GenerationError
from ..params import Robot3DParams
from . import pcc3d, stumpff
from .lagrangian import Dynamics, Mechanics
from .linalg import chol_factor, chol_solve_factored
from .params import views

SX = ca.SX


def _rotation(r: SX, c1: SX, c2: SX) -> SX:
    """exp([r]×) = I + c_1 [r]× + c_2 [r]×² (c_k at w = |r|², :mod:`.stumpff`)."""
    rx = pcc3d.skew(r)
    return SX.eye(3) + c1 * rx + c2 * (rx @ rx)


def _spatial_w(dx: SX, dy: SX, scale: float, c2: SX, c3: SX) -> SX:
    """w (3×3) with [w q̇_j]× = Ṙ Rᵀ for R = pcc3d.rotation(scale Δx, scale Δy), in closed form.

    R = exp([r]×) with r = scale (Δy, −Δx, 0), so Ṙ Rᵀ = [J_l(r) ṙ]× with the left Jacobian
    J_l(r) = I + (1 − cos Δ)/Δ² [r]× + (Δ − sin Δ)/Δ³ [r]×², i.e. c_2 and c_3 at |r|² (smooth
    at Δ = 0); ∂r/∂q_j has the columns scale (0, −1, 0), scale (1, 0, 0), 0."""
    r = scale * ca.vertcat(dy, -dx, 0)
    rx = pcc3d.skew(r)
    Jl = SX.eye(3) + c2 * rx + c3 * (rx @ rx)
    dr = SX.zeros(3, 3)
    dr[1, 0], dr[0, 1] = -scale, scale
    return Jl @ dr


def _crf(V: SX, f: SX) -> SX:
    """V ×* f for a motion vector V = (ω; v) and a force vector f = (n; f)."""
    w, v, n, fl = V[:3], V[3:], f[:3], f[3:]
    return ca.vertcat(ca.cross(w, n) + ca.cross(v, fl), ca.cross(w, fl))


def _spatial_inertia(m: SX, c: SX, I_c: SX) -> SX:
    """Spatial inertia at the world origin of mass m at c with rotational inertia I_c (world)."""
    cx = pcc3d.skew(c)
    top = ca.horzcat(I_c + m * (cx.T @ cx), m * cx)
    bottom = ca.horzcat(m * cx.T, m * SX.eye(3))
    return ca.vertcat(top, bottom)


def _motion_cols(Jw: SX, Jv: SX, point: SX) -> SX:
    """Motion subspace (6×k) from angular Jacobian Jw and the linear one Jv of ``point``."""
    return ca.vertcat(Jw, Jv + pcc3d.skew(point) @ Jw)


def _wrench(point: SX, f: SX) -> SX:
    """The spatial force at the origin of a force f applied at ``point``."""
    return ca.vertcat(ca.cross(point, f), f)


@dataclass
class Segment:
    """World-frame kinematics of one segment at (q, q̇) (see the module docstring)."""

    Sb: SX
    St: SX
    cb: SX
    ct: SX
    Ib: SX
    pb: SX
    Vb: SX
    tip: SX  # world position of the tip frame's origin
    com: SX  # world position of the centre of mass
    R_tip: SX
    R_mid: SX
    m: SX
    # the body's own share of the articulated-body pass (structure of I_b exploited here):
    IbSb: SX  # I_b S_b (6×k)
    Db: SX  # S_bᵀ I_b S_b (k×k)
    bb: SX  # I_b c_b + p_b (6,)
    ub: SX  # S_bᵀ bb (k,)


def _segment(
    R: SX, o: SX, w: SX, v: SX, qj: SX, qdj: SX, L0: SX, m: SX, inertia: SX
) -> tuple[Segment, SX, SX]:
    """One segment on a parent frame of world pose (R, o), angular velocity w and origin
    velocity v: its :class:`Segment` and the tip frame's (w, v)."""
    L = L0 + qj[2]
    dx, dy = qj[0], qj[1]
    # c_k at w = Δ² (tip and centre of mass: second derivatives, so up to c_7) and at Δ²/4
    # (the mid-arc frame: first derivatives), differentiated through the family's identities
    bend = dx**2 + dy**2
    cw = stumpff.Family("cw", bend, ca.vertcat(2 * dx, 2 * dy, 0), 7)
    ch = stumpff.Family("ch", bend / 4, ca.vertcat(dx / 2, dy / 2, 0), 5)
    R_loc = _rotation(ca.vertcat(dy, -dx, 0), cw[1], cw[2])
    Rm_loc = _rotation(ca.vertcat(dy, -dx, 0) / 2, ch[1], ch[2])
    t_loc = L * ca.vertcat(-dx * cw[2], -dy * cw[2], cw[1])
    c_loc = L * ca.vertcat(-dx * cw[3], -dy * cw[3], cw[2])
    wt, wm = _spatial_w(dx, dy, 1.0, cw[2], cw[3]), _spatial_w(dx, dy, 0.5, ch[2], ch[3])
    return compose_segment(R, o, w, v, qj, qdj, R_loc, Rm_loc, t_loc, c_loc, wt, wm, m, inertia, [cw, ch])


def compose_segment(
    R: SX,
    o: SX,
    w: SX,
    v: SX,
    qj: SX,
    qdj: SX,
    R_loc: SX,
    Rm_loc: SX,
    t_loc: SX,
    c_loc: SX,
    wt: SX,
    wm: SX,
    m: SX,
    inertia: SX,
    families: Sequence[stumpff.Family] = (),
) -> tuple[Segment, SX, SX]:
    """A segment of k joint variables qj on a parent frame of world pose (R, o), angular
    velocity w and origin velocity v, from its local maps in the parent frame: tip rotation
    R_loc and origin t_loc, mid (body) rotation Rm_loc and mass point c_loc, their angular
    velocity Jacobians wt, wm (3×k, [wt q̇_j]× = Ṙ_loc R_locᵀ); the body's rotational inertia is
    diag(inertia, inertia, 0) in the mid frame.  The maps may be written on the symbols of
    Stumpff ``families`` (:mod:`.stumpff`): they are differentiated through the families'
    identities and substituted here.  Returns the :class:`Segment` (the body's share of the
    articulated-body pass included) and the tip frame's (w, v).  Any model whose segments are
    such bodies (the 3D robot, the planar robot embedded in the xy plane) runs the recursions
    below."""
    fams = list(families)
    dt, dc = stumpff.jacobian(t_loc, qj, fams), stumpff.jacobian(c_loc, qj, fams)
    # relative rates in the parent frame and their derivatives at q̈_j = 0
    Wt, Wm, Vt, Vc = wt @ qdj, wm @ qdj, dt @ qdj, dc @ qdj
    dWt, dWm = stumpff.jtimes(Wt, qj, qdj, fams), stumpff.jtimes(Wm, qj, qdj, fams)
    dVt, dVc = stumpff.jtimes(Vt, qj, qdj, fams), stumpff.jtimes(Vc, qj, qdj, fams)
    if fams:
        R_loc, Rm_loc, t_loc, c_loc, wt, wm, dt, dc, dWt, dWm, dVt, dVc = stumpff.substitute(
            [R_loc, Rm_loc, t_loc, c_loc, wt, wm, dt, dc, dWt, dWm, dVt, dVc], fams
        )
        Wt, Wm, Vt, Vc = wt @ qdj, wm @ qdj, dt @ qdj, dc @ qdj

    r_t, r_c = R @ t_loc, R @ c_loc
    o_t, p_c = o + r_t, o + r_c
    Om_t, Om_m, Vt_w, Vc_w = R @ Wt, R @ Wm, R @ Vt, R @ Vc
    v_t = v + ca.cross(w, r_t) + Vt_w  # classical velocities of the tip origin and the CoM
    v_c = v + ca.cross(w, r_c) + Vc_w
    # d/dt of the world relative rates (parent rotating with ω)
    aW_t = ca.cross(w, Om_t) + R @ dWt
    aW_m = ca.cross(w, Om_m) + R @ dWm
    aV_t = ca.cross(w, Vt_w) + R @ dVt
    aV_c = ca.cross(w, Vc_w) + R @ dVc
    St = _motion_cols(R @ wt, R @ dt, o_t)
    Sb = _motion_cols(R @ wm, R @ dc, p_c)
    # Ṡ q̇ = d/dt (Ω; V + P × Ω) at q̈ = 0
    ct = ca.vertcat(aW_t, aV_t + ca.cross(v_t, Om_t) + ca.cross(o_t, aW_t))
    cb = ca.vertcat(aW_m, aV_c + ca.cross(v_c, Om_m) + ca.cross(p_c, aW_m))

    R_mid = R @ Rm_loc
    z = R_mid[:, 2]
    I_c = inertia * (SX.eye(3) - z @ z.T)  # R diag(I, I, 0) Rᵀ
    Ib = _spatial_inertia(m, p_c, I_c)
    w_m = w + Om_m
    Vb = ca.vertcat(w_m, v_c - ca.cross(w_m, p_c))
    pb = _crf(Vb, Ib @ Vb)
    IbSb = Ib @ Sb
    bb = Ib @ cb + pb
    seg = Segment(
        Sb,
        St,
        cb,
        ct,
        Ib,
        pb,
        Vb,
        o_t,
        p_c,
        R @ R_loc,
        R_mid,
        m,
        IbSb,
        _symmetric(Sb.T @ IbSb),
        bb,
        Sb.T @ bb,
    )
    return seg, w + Om_t, v_t


def segments(q: SX, qd: SX, L0: SX, m: SX, inertia: SX, n: int) -> list[Segment]:
    """The forward kinematic pass: every segment's motion subspaces, biases and inertia."""
    R, o = SX.eye(3), SX.zeros(3)
    w, v = SX.zeros(3), SX.zeros(3)  # world angular velocity, velocity of the frame origin
    out: list[Segment] = []
    for j in range(n):
        seg, w, v = _segment(R, o, w, v, q[3 * j : 3 * j + 3], qd[3 * j : 3 * j + 3], L0[j], m[j], inertia[j])
        out.append(seg)
        R, o = seg.R_tip, seg.tip
    return out


def dof(segs: list[Segment]) -> int:
    """Joint variables per segment (3 for the 3D robot, 1 for the planar one)."""
    return int(segs[0].Sb.shape[1])


def factor_size(k: int) -> int:
    """Numbers per segment in a :class:`MassSolver` factorisation: S_t, U (6k each), chol D
    (for k = 1: 1/D)."""
    return 12 * k + k * (k + 1) // 2


def _ext_wrenches(segs: list[Segment], f_ext: SX | None) -> list[SX]:
    """The spatial forces at the origin of the world tip forces f_ext (3n,), per tip."""
    if f_ext is None:
        return [SX.zeros(6) for _ in segs]
    return [_wrench(s.tip, f_ext[3 * i : 3 * i + 3]) for i, s in enumerate(segs)]


def inverse_dynamics(segs: list[Segment], qdd: SX, gravity: SX, f_ext: SX | None = None) -> SX:
    """τ = B q̈ + C q̇ + G − J_tipᵀ f_ext (3n,) by recursive Newton–Euler.

    The velocities are those the segments were built with (q̇ = 0 segments give B q̈ + G)."""
    n, k = len(segs), dof(segs)
    A = ca.vertcat(SX.zeros(3), -gravity)
    fb = []
    for i, s in enumerate(segs):
        qi = qdd[k * i : k * i + k]
        Ab = A + s.Sb @ qi + s.cb
        fb.append(s.Ib @ Ab + s.pb)
        A = A + s.St @ qi + s.ct
    ext = _ext_wrenches(segs, f_ext)
    tau: list[SX] = [SX.zeros(k)] * n
    W = SX.zeros(6)  # the wrench the part beyond tip i needs (tip forces included)
    for i in range(n - 1, -1, -1):
        T = W - ext[i]
        tau[i] = segs[i].Sb.T @ fb[i] + segs[i].St.T @ T
        W = fb[i] + T
    return ca.vertcat(*tau)


def _chol3(D: SX) -> list[list[SX]]:
    return chol_factor(D)


def _articulate(U: SX, D: SX) -> tuple[list[list[SX]], SX]:
    """The joint factor of D and U D⁻¹ Uᵀ: the Cholesky factor L (U D⁻¹ Uᵀ = Yᵀ Y, Y = L⁻¹ Uᵀ),
    or for one joint variable the reciprocal 1/D, so that its solves are products
    (:func:`_joint_solve`)."""
    if D.shape[0] == 1:
        dinv = 1 / D[0, 0]
        return [[dinv]], (dinv * U) @ U.T
    L = _chol3(D)
    Y = _solve_cols(L, U.T)  # L⁻¹ Uᵀ (k×6)
    return L, Y.T @ Y


def _joint_solve(L: list[list[SX]], u: SX) -> SX:
    """D⁻¹ u from a factor of :func:`_articulate`."""
    return L[0][0] * u if len(L) == 1 else chol_solve_factored(L, u)


def _solve_cols(L: list[list[SX]], M: SX) -> SX:
    """L⁻¹ M for a lower-triangular L (forward substitution, column by column)."""
    k = len(L)
    cols = []
    for c in range(M.shape[1]):
        y = [SX(0)] * k
        for i in range(k):
            y[i] = (M[i, c] - sum((L[i][j] * y[j] for j in range(i)), SX(0))) / L[i][i]
        cols.append(ca.vertcat(*y))
    return ca.horzcat(*cols)


def _symmetric(M: SX) -> SX:
    """M's lower triangle mirrored (the upper one is then not computed)."""
    k = M.shape[0]
    out = SX.zeros(k, k)
    for i in range(k):
        for j in range(i + 1):
            out[i, j] = out[j, i] = M[i, j]
    return out


def _aba_back(
    body: tuple[SX, SX, SX, SX], St: SX, ct: SX, Ib: SX, IA: SX, pA: SX, tau: SX, armature: SX | None = None
) -> tuple[SX, list[list[SX]], SX, SX, SX]:
    """One segment of the articulated-body backward pass: from the tip subtree's articulated
    inertia IA and bias pA to (U, chol D, u) of the joint and the parent's (IA, pA).
    ``body``: the segment's (IbSb, Db, bb, ub) (:class:`Segment`)."""
    IbSb, Db, bb, ub = body
    U = IbSb + IA @ St
    D = Db + St.T @ (IA @ St)
    if armature is not None:
        D = D + ca.diag(armature)
    L, UDU = _articulate(U, D)
    u = tau - ub - St.T @ (IA @ ct + pA)
    IA_new = _symmetric(Ib + IA - UDU)
    return U, L, u, IA_new, bb + IA @ ct + pA + U @ _joint_solve(L, u)


def _ldl(D: SX) -> SX:
    """D = L diag(d) Lᵀ (3×3, L unit lower triangular) as (l₁₀, l₂₀, l₂₁, 1/d₀, 1/d₁, 1/d₂):
    the split recursion's joint factor, three divisions and no square root, its solves and
    U D⁻¹ Uᵀ products only (:func:`_ldl_solve`, :func:`_ldl_udu`)."""
    i0 = 1 / D[0, 0]
    l10, l20 = D[1, 0] * i0, D[2, 0] * i0
    i1 = 1 / (D[1, 1] - l10 * D[1, 0])
    e21 = D[2, 1] - l20 * D[1, 0]
    l21 = e21 * i1
    i2 = 1 / (D[2, 2] - l20 * D[2, 0] - l21 * e21)
    return ca.vertcat(l10, l20, l21, i0, i1, i2)


def _ldl_rows(Lv: SX, M: SX) -> list[SX]:
    """The rows of L⁻¹ M (forward substitution with the unit factor of :func:`_ldl`)."""
    y0 = M[0, :]
    y1 = M[1, :] - Lv[0] * y0
    return [y0, y1, M[2, :] - Lv[1] * y0 - Lv[2] * y1]


def _ldl_solve(Lv: SX, u: SX) -> SX:
    """D⁻¹ u from :func:`_ldl`."""
    y = _ldl_rows(Lv, u)
    x2 = y[2] * Lv[5]
    x1 = y[1] * Lv[4] - Lv[2] * x2
    return ca.vertcat(y[0] * Lv[3] - Lv[0] * x1 - Lv[1] * x2, x1, x2)


def _ldl_udu(Lv: SX, U: SX) -> SX:
    """U D⁻¹ Uᵀ = Σ_k y_kᵀ y_k / d_k, y = L⁻¹ Uᵀ."""
    y = _ldl_rows(Lv, U.T)
    return sum(((Lv[3 + k] * y[k]).T @ y[k] for k in range(3)), SX.zeros(6, 6))


def _aba_back_ldl(
    body: tuple[SX, SX, SX, SX], St: SX, ct: SX, Ib: SX, IA: SX, pA: SX, tau: SX, armature: SX | None = None
) -> tuple[SX, SX, SX, SX, SX]:
    """:func:`_aba_back` with the joint factor of :func:`_ldl` (the split recursion's)."""
    IbSb, Db, bb, ub = body
    U = IbSb + IA @ St
    D = Db + St.T @ (IA @ St)
    if armature is not None:
        D = D + ca.diag(armature)
    Lv = _ldl(D)
    u = tau - ub - St.T @ (IA @ ct + pA)
    IA_new = _symmetric(Ib + IA - _ldl_udu(Lv, U))
    return U, Lv, u, IA_new, bb + IA @ ct + pA + U @ _ldl_solve(Lv, u)


def _aba_forward_ldl(U: SX, Lv: SX, u: SX, St: SX, ct: SX, A: SX) -> tuple[SX, SX]:
    """:func:`_aba_forward` with the joint factor of :func:`_ldl`."""
    qi = _ldl_solve(Lv, u - U.T @ A)
    return qi, A + St @ qi + ct


def _body(s: Segment) -> tuple[SX, SX, SX, SX]:
    return s.IbSb, s.Db, s.bb, s.ub


def _aba_forward(U: SX, L: list[list[SX]], u: SX, St: SX, ct: SX, A: SX) -> tuple[SX, SX]:
    """One segment of the forward pass: q̈_i and the tip frame's spatial acceleration."""
    qi = _joint_solve(L, u - U.T @ A)
    return qi, A + St @ qi + ct


def forward_dynamics(
    segs: list[Segment], tau: SX, gravity: SX, f_ext: SX | None = None, armature: SX | None = None
) -> SX:
    """q̈ with (B + diag(armature)) q̈ + C q̇ + G − J_tipᵀ f_ext = τ, by the articulated-body
    algorithm (three passes, O(n))."""
    n, k = len(segs), dof(segs)
    ext = _ext_wrenches(segs, f_ext)
    IA, pA = SX.zeros(6, 6), -ext[n - 1]
    Us: list[SX] = [SX()] * n
    Ls: list[list[list[SX]]] = [[]] * n
    us: list[SX] = [SX()] * n
    for i in range(n - 1, -1, -1):
        s = segs[i]
        arm = None if armature is None else armature[k * i : k * i + k]
        tau_i = tau[k * i : k * i + k]
        Us[i], Ls[i], us[i], IA, pA = _aba_back(_body(s), s.St, s.ct, s.Ib, IA, pA, tau_i, arm)
        if i > 0:
            pA = pA - ext[i - 1]
    A = ca.vertcat(SX.zeros(3), -gravity)
    qdd = []
    for i, s in enumerate(segs):
        qi, A = _aba_forward(Us[i], Ls[i], us[i], s.St, s.ct, A)
        qdd.append(qi)
    return ca.vertcat(*qdd)


def mass_matrix(segs: list[Segment]) -> SX:
    """B (3n × 3n) by the composite rigid body algorithm: B_jj = S_bᵀ I_b S_b + S_tᵀ I^C S_t,
    B_ij = S_t,iᵀ (I_b,j S_b,j + I^C_{j+1} S_t,j) for i < j (I^C: the bodies beyond tip j)."""
    n = len(segs)
    blocks: list[list[SX]] = [[SX()] * n for _ in range(n)]
    IC = SX.zeros(6, 6)
    for j in range(n - 1, -1, -1):
        s = segs[j]
        U = s.Ib @ s.Sb + IC @ s.St
        blocks[j][j] = s.Sb.T @ (s.Ib @ s.Sb) + s.St.T @ (IC @ s.St)
        for i in range(j):
            blocks[i][j] = segs[i].St.T @ U
            blocks[j][i] = blocks[i][j].T
        IC = IC + s.Ib
    return ca.vertcat(*[ca.horzcat(*row) for row in blocks])


def tip_jacobian(segs: list[Segment]) -> SX:
    """J_tip (3n × kn): the linear Jacobian of each tip origin, tips stacked."""
    n, dk = len(segs), dof(segs)
    rows = []
    for k in range(n):
        P = segs[k].tip
        cols = [segs[j].St[3:, :] - pcc3d.skew(P) @ segs[j].St[:3, :] for j in range(k + 1)]
        cols += [SX.zeros(3, dk)] * (n - k - 1)
        rows.append(ca.horzcat(*cols))
    return ca.vertcat(*rows)


def kinetic_energy(segs: list[Segment]) -> SX:
    return sum((0.5 * ca.dot(s.Vb, s.Ib @ s.Vb) for s in segs), SX(0))


def gravity_potential(segs: list[Segment], gravity: SX) -> SX:
    return sum((-s.m * ca.dot(gravity, s.com) for s in segs), SX(0))


#: numbers stored per segment by :class:`MassSolver` for the 3D robot: S_t (18), U (18), chol(D) (6)
FACTOR_PER_SEGMENT = 42


class MassSolver:
    """(B(q) + diag a)⁻¹ b in O(n): :meth:`factor` once per configuration (the articulated
    inertias at q̇ = 0, no gravity), then :meth:`solve` per right-hand side (two passes)."""

    def __init__(self, q: SX, L0: SX, m: SX, inertia: SX, n: int) -> None:
        """q (3n,) and the parameter symbols: rest lengths L0, masses m, inertias (n,)."""
        self.q, self.n = q, n
        self.segs = segments(q, SX.zeros(3 * n), L0, m, inertia, n)
        self.compact = False
        self._constants: dict[int, float] | None = None  # a compact factorisation's, set by factor()

    @classmethod
    def of_segments(cls, segs: list[Segment]) -> MassSolver:
        """The solver of any chain of :class:`Segment` (built at q̇ = 0), k joint variables each.

        Its factorisation is compact: entries that are constants (such as a planar chain's
        out-of-plane zeros) are left out of the vector and enter :meth:`solve` as constants."""
        solver = cls.__new__(cls)
        solver.n, solver.segs, solver.compact = len(segs), segs, True
        solver._constants = None
        return solver

    def factor(self, armature: SX) -> SX:
        """The factorisation (FACTOR_PER_SEGMENT · n,) of B + diag(armature)."""
        parts: list[SX] = [SX.zeros(0)] * self.n
        IA = SX.zeros(6, 6)
        k = dof(self.segs)
        for i in range(self.n - 1, -1, -1):
            s = self.segs[i]
            U = s.IbSb + IA @ s.St
            D = s.Db + s.St.T @ (IA @ s.St) + ca.diag(armature[k * i : k * i + k])
            L, UDU = _articulate(U, D)
            IA = _symmetric(s.Ib + IA - UDU)
            lower = [L[r][c] for r in range(k) for c in range(r + 1)]
            parts[i] = ca.vertcat(ca.vec(s.St), ca.vec(U), *lower)
        F = ca.vertcat(*parts)
        if not self.compact:
            return F
        entries = [F[j] for j in range(F.numel())]
        self._constants = {j: float(e) for j, e in enumerate(entries) if e.is_constant()}
        return ca.vertcat(*[e for j, e in enumerate(entries) if j not in self._constants])

    def solve(self, F: SX, b: SX) -> SX:
        """x = (B + diag a)⁻¹ b from a factorisation F of :meth:`factor`."""
        n, d = self.n, dof(self.segs)
        k = factor_size(d)
        if self.compact:  # the full layout again, the constants of :meth:`factor` in place
            constants = self._constants
            if constants is None:
                raise GenerationError("MassSolver.solve: a compact factorisation needs factor() first.")
            stored = iter(F[j] for j in range(F.numel()))
            full = [SX(constants[j]) if j in constants else next(stored) for j in range(k * n)]
            F = ca.vertcat(*full)
        St, U, L = [], [], []
        for i in range(n):
            blk = F[k * i : k * (i + 1)]
            St.append(ca.reshape(blk[: 6 * d], 6, d))
            U.append(ca.reshape(blk[6 * d : 12 * d], 6, d))
            lo = iter(blk[12 * d + j] for j in range(d * (d + 1) // 2))
            rows = [[next(lo) for _ in range(r + 1)] for r in range(d)]
            L.append([row + [SX(0)] * (d - len(row)) for row in rows])
        z: list[SX] = [SX.zeros(d)] * n
        pA = SX.zeros(6)
        for i in range(n - 1, -1, -1):
            u = b[d * i : d * i + d] - St[i].T @ pA
            z[i] = u
            pA = pA + U[i] @ _joint_solve(L[i], u)
        A = SX.zeros(6)
        x = []
        for i in range(n):
            xi = _joint_solve(L[i], z[i] - U[i].T @ A)
            x.append(xi)
            A = A + St[i] @ xi
        return ca.vertcat(*x)


def model_terms(
    mech: Mechanics, n: int, split: bool = False
) -> tuple[Dynamics, Callable[[SX, SX], SX], MassSolver | SplitRecursion]:
    """The recursive formulation of the robot ``mech`` (:func:`.robot3d.mechanics`): its
    terms (B by CRBA, C q̇ and G by RNEA, J_tip, energies), its forward dynamics
    (tau, f_ext) -> q̈ by ABA, and the stage solver of the integrator: inlined SX
    (:class:`MassSolver`) or, with ``split``, MX graphs over per-segment functions
    (:class:`SplitRecursion`, which then also gives ``dyn``)."""
    q, qd = mech.q, mech.qd
    P = views(Robot3DParams, mech.p, n)
    g = P["g"]
    zero = SX.zeros(3 * n)
    moving = segments(q, qd, P["L0"], P["m"], P["inertia"], n)
    still = segments(q, zero, P["L0"], P["m"], P["inertia"], n)
    d = Dynamics(
        mech,
        B=mass_matrix(still),
        Cqd=inverse_dynamics(moving, zero, SX.zeros(3)),
        G=inverse_dynamics(still, zero, g),
        J_tip=tip_jacobian(still),
        T=kinetic_energy(moving),
        U_gravity=gravity_potential(still, g),
        U_elastic=0.5 * ca.dot(q, mech.K @ q),
    )

    def forward(tau: SX, f_ext: SX) -> SX:
        return forward_dynamics(moving, mech.A @ tau - mech.K @ q - mech.D @ qd, g, f_ext)

    if split:
        return d, forward, SplitRecursion(mech, n)
    return d, forward, MassSolver(q, P["L0"], P["m"], P["inertia"], n)


def _actuation(qj: SX, L0: SX) -> SX:
    """A_i(q_i) of :func:`.pcc3d.actuation_block` on the segment's Stumpff family c_k(Δ²)
    (sinc Δ = c_1, g(Δ) = c_3): written on the same family as :func:`_segment`'s, so that in
    one function common subexpressions merge it with the kinematics' c_k."""
    dx, dy = qj[0], qj[1]
    L = L0 + qj[2]
    cw = stumpff.Family("cw", dx**2 + dy**2, ca.vertcat(2 * dx, 2 * dy, 0), 7)
    g, s1 = cw[3], cw[1]
    A = ca.vertcat(
        ca.horzcat(dx * dy * g, -(dx**2 * g + s1), dx * g * L),
        ca.horzcat(dy**2 * g + s1, -dx * dy * g, dy * g * L),
        ca.horzcat(0, 0, s1),
    )
    return stumpff.substitute([A], [cw])[0]


def _segment_functions() -> dict[str, ca.Function]:
    """The per-segment steps of the recursions as SX functions, the same for every segment
    and every n: called from an MX graph, the generated code holds each once.  The chain's
    ends have their own versions, as the inlined recursion simplifies them: ``segment_base``
    (the first segment: its parent frame is the fixed base) and ``aba_back_tip``,
    ``aba_back_factor_tip`` (the last: nothing beyond it, IA = 0).  ``aba_back_factor`` is the
    step's start: one segment of the backward pass and of the factorisation of B + diag(arm).

    The segment's kinematics also give its generalised force A_i τ_i − K_i q_i − D_i q̇_i (on
    the Stumpff functions it evaluates anyway), and the body's spatial inertia I_b passes
    between the functions in its own sparsity (no densifying copy)."""
    sym = SX.sym
    R, o, w, v, qj, qdj = sym("R", 3, 3), sym("o", 3), sym("w", 3), sym("v", 3), sym("qj", 3), sym("qdj", 3)
    L0, m, inertia = sym("L0"), sym("m"), sym("I")
    tau_j, k_j, beta_j = sym("tau", 3), sym("k", 3), sym("beta", 3)
    gen = _actuation(qj, L0) @ tau_j - k_j * qj - beta_j * qdj
    cse = {"cse": True}
    fns: dict[str, ca.Function] = {}
    zero3 = SX.zeros(3)
    # outputs with their structural zeros dropped (S_t: 15 of 18, I_b: 24 of 36), D_b as its
    # lower triangle: the per-segment functions exchange only the entries that can be nonzero
    sparse = (0, 1, 0, 0, 1, 0, 1, 0, 0, 0, 0, 0)
    patterns: list[ca.Sparsity] = []
    for key, parent, ins in (
        ("segment", (R, o, w, v), [R, o, w, v]),
        ("segment_base", (SX.eye(3), zero3, zero3, zero3), []),
    ):
        seg, w_new, v_new = _segment(*parent, qj, qdj, L0, m, inertia)
        outs = [seg.IbSb, ca.tril(seg.Db), seg.bb, seg.ub, seg.St, seg.ct, seg.Ib, seg.tip, seg.R_tip]
        outs = [ca.sparsify(e) if sp else e for e, sp in zip([*outs, w_new, v_new, gen], sparse, strict=True)]
        if patterns:  # the base segment in the general one's pattern (it has more zeros)
            outs = [ca.project(e, sp) for e, sp in zip(outs, patterns, strict=True)]
        else:
            patterns = [e.sparsity() for e in outs]
        fns[key] = ca.Function(f"sf_{key}", [*ins, qj, qdj, L0, m, inertia, tau_j, k_j, beta_j], outs, cse)
    IbSb, Db_l, bb, ub = sym("IbSb", 6, 3), sym("Db", patterns[1]), sym("bb", 6), sym("ub", 3)
    St, ct, Ib = sym("St", patterns[4]), sym("ct", 6), sym("Ib", patterns[6])
    Db = ca.tril2symm(Db_l)
    lower = ca.Sparsity.lower(6)
    IA_l, pA, tau, arm, A = sym("IA", lower), sym("pA", 6), sym("tau", 3), sym("arm", 3), sym("A", 6)
    IAf_l, f_tip, tip = sym("IAf", lower), sym("f", 3), sym("tip", 3)
    IA, IAf = ca.tril2symm(IA_l), ca.tril2symm(IAf_l)
    body = (IbSb, Db, bb, ub)
    # the tip's external force enters the bias the segment passes on: p^A − (tip × f; f)
    pA_f = pA - ca.vertcat(ca.cross(tip, f_tip), f_tip)
    own = [IbSb, Db_l, bb, ub, St, ct, Ib]
    zero6, zeros66 = SX.zeros(6), SX.zeros(6, 6)
    zbody = (IbSb, Db, zero6, SX.zeros(3))
    for key, IA_in, IAf_in, pA_in, extra in (
        ("", IA, IAf, pA_f, [IA_l, pA]),
        ("_tip", zeros66, zeros66, -ca.vertcat(ca.cross(tip, f_tip), f_tip), []),
    ):
        U, Lv, u, IA_new, pA_new = _aba_back_ldl(body, St, ct, Ib, IA_in, pA_in, tau)
        fns[f"aba_back{key}"] = ca.Function(
            f"sf_aba_back{key}", [*own, *extra, f_tip, tip, tau], [U, Lv, u, ca.tril(IA_new), pA_new], cse
        )
        # the step's start: the same pass and the factorisation of B + diag(arm) in one call
        Uf, Lf, _, IAf_new, _ = _aba_back_ldl(zbody, St, zero6, Ib, IAf_in, zero6, SX.zeros(3), arm)
        fins = [*own, *extra, *([IAf_l] if extra else []), f_tip, tip, tau, arm]
        fouts = [U, Lv, u, ca.tril(IA_new), pA_new, Uf, Lf, ca.tril(IAf_new)]
        fns[f"aba_back_factor{key}"] = ca.Function(f"sf_aba_back_factor{key}", fins, fouts, cse)
    Us, Lv, us = sym("U", 6, 3), sym("Lv", 6), sym("u", 3)
    qi, A_new = _aba_forward_ldl(Us, Lv, us, St, ct, A)
    fns["aba_forward"] = ca.Function("sf_aba_forward", [Us, Lv, us, St, ct, A], [qi, A_new], cse)
    b = sym("b", 3)
    z = b - St.T @ pA
    fns["solve_back"] = ca.Function(
        "sf_solve_back", [St, Us, Lv, pA, b], [z, pA + Us @ _ldl_solve(Lv, z)], cse
    )
    xi, A_new = _aba_forward_ldl(Us, Lv, us, St, zero6, A)
    fns["solve_forward"] = ca.Function("sf_solve_forward", [St, Us, Lv, us, A], [xi, A_new], cse)
    return fns


class SplitRecursion:
    """The recursions as MX graphs over :func:`_segment_functions`: generated code and compile
    time independent of n (the integrator's step and the forward dynamics of long chains).

    Implements the integrator's split stage interface: :meth:`qdd`, :meth:`start`,
    :meth:`solve` and :meth:`stiffness_damping`, all on MX."""

    split = True

    def __init__(self, mech: Mechanics, n: int) -> None:
        self.n = n
        self.fns = _segment_functions()
        p = mech.p
        self._kd = ca.Function("sf_stiffness_damping", [p], [ca.diag(mech.K), ca.diag(mech.D)])

    def stiffness_damping(self, p: ca.MX) -> tuple[ca.MX, ca.MX]:
        """(diag K, diag D)."""
        k, d = self._kd(p)
        return k, d

    def _views(self, p: ca.MX) -> dict[str, ca.MX]:
        return {f.name: p[s] for f, s in Robot3DParams.layout(self.n)}

    def _kinematics(self, q: ca.MX, qd: ca.MX, tau: ca.MX, p: ca.MX) -> list[list[ca.MX]]:
        """Per segment the outputs of ``segment``: the body's share, S_t, c_t, I_b, the tip's pose
        and velocity, and the generalised force A_i τ_i − K_i q_i − D_i q̇_i (index 11)."""
        P = self._views(p)
        R, o, w, v = ca.MX.eye(3), ca.MX.zeros(3), ca.MX.zeros(3), ca.MX.zeros(3)
        out: list[list[ca.MX]] = []
        for j in range(self.n):
            sl = slice(3 * j, 3 * j + 3)
            own = [q[sl], qd[sl], P["L0"][j], P["m"][j], P["inertia"][j], tau[sl], P["k"][sl], P["beta"][sl]]
            if j == 0:
                res: list[ca.MX] = self.fns["segment_base"].call(own)
            else:
                res = self.fns["segment"].call([R, o, w, v, *own])
            out.append(res)
            o, R, w, v = res[7], res[8], res[9], res[10]
        return out

    def _forward(
        self, segs: list[list[ca.MX]], f_ext: ca.MX, g: ca.MX, armature: ca.MX | None = None
    ) -> tuple[ca.MX, ca.MX | None]:
        """q̈ by the articulated-body passes; with ``armature`` also the factorisation of
        B + diag(armature) (the same backward pass, one call per segment)."""
        n = self.n
        IA, IAf, pA = ca.MX(), ca.MX(), ca.MX()
        back: list[list[ca.MX]] = [[]] * n
        parts: list[ca.MX] = [ca.MX()] * n
        for i in range(n - 1, -1, -1):
            s = segs[i]
            chain = [] if i == n - 1 else [IA, pA]
            tail = [f_ext[3 * i : 3 * i + 3], s[7], s[11]]
            key = "_tip" if i == n - 1 else ""
            if armature is None:
                U, Lv, u, IA, pA = self.fns[f"aba_back{key}"](*s[:7], *chain, *tail)
            else:
                fchain = [] if i == n - 1 else [IAf]
                U, Lv, u, IA, pA, Uf, Lvf, IAf = self.fns[f"aba_back_factor{key}"](
                    *s[:7], *chain, *fchain, *tail, armature[3 * i : 3 * i + 3]
                )
                parts[i] = ca.vertcat(ca.vec(s[4]), ca.vec(Uf), Lvf)
            back[i] = [U, Lv, u]
        A = ca.vertcat(ca.MX.zeros(3), -g)
        qdd = []
        for i in range(n):
            qi, A = self.fns["aba_forward"](*back[i], segs[i][4], segs[i][5], A)
            qdd.append(qi)
        return ca.vertcat(*qdd), None if armature is None else ca.vertcat(*parts)

    def _segments(self, x: ca.MX, u: ca.MX, p: ca.MX) -> list[list[ca.MX]]:
        N = 3 * self.n
        return self._kinematics(x[:N], x[N:], u[:N], p)

    def qdd(self, x: ca.MX, u: ca.MX, p: ca.MX) -> ca.MX:
        """Forward dynamics q̈(x, u, p), u = (τ, f_ext)."""
        return self._forward(self._segments(x, u, p), u[3 * self.n :], self._views(p)["g"])[0]

    def start(self, x: ca.MX, u: ca.MX, p: ca.MX, armature: ca.MX) -> tuple[ca.MX, ca.MX]:
        """(q̈, the factorisation of B + diag(armature)) at one state (kinematics and the
        backward pass shared)."""
        qdd, F = self._forward(self._segments(x, u, p), u[3 * self.n :], self._views(p)["g"], armature)
        assert F is not None
        return qdd, F

    def solve(self, F: ca.MX, b: ca.MX) -> ca.MX:
        """(B + diag a)⁻¹ b from a factorisation of :meth:`start`: per segment S_t (its
        nonzeros), U and the joint factor of :func:`_ldl`, 42 entries as in :class:`MassSolver`."""
        n, k = self.n, FACTOR_PER_SEGMENT
        blk = [F[k * i : k * (i + 1)] for i in range(n)]
        St = [ca.reshape(bl[:18], 6, 3) for bl in blk]
        U = [ca.reshape(bl[18:36], 6, 3) for bl in blk]
        Lv = [bl[36:42] for bl in blk]
        z: list[ca.MX] = [ca.MX()] * n
        pA = ca.MX.zeros(6)
        for i in range(n - 1, -1, -1):
            z[i], pA = self.fns["solve_back"](St[i], U[i], Lv[i], pA, b[3 * i : 3 * i + 3])
        A = ca.MX.zeros(6)
        x = []
        for i in range(n):
            xi, A = self.fns["solve_forward"](St[i], U[i], Lv[i], z[i], A)
            x.append(xi)
        return ca.vertcat(*x)
