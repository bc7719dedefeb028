"""The planar PCC robot's dynamics by the O(n) recursions of :mod:`.recursive3d`.

The planar robot (:mod:`.planar`) is the special case of a chain of bodies on smooth joints
with one variable each: segment i turns its tip frame by θ_i about the plane's normal and
carries its point mass m_i at the chord midpoint.  Embedded in the xy plane of 3D space
(z the normal, rotations R_z), its local maps in the frame S_{i−1} at its base are, with
b_i = (L_i/2) sinc(θ_i/2) and d(φ) = (sin φ, −cos φ, 0) = R_z(φ) (0, −1, 0):

    tip frame:  R_z(θ_i),  origin 2 b_i d(θ_i/2)        (angular rate Jacobian e_z)
    body:       R_z(θ_i/2), mass point b_i d(θ_i/2)     (e_z/2; no rotational inertia)

— the same closed forms as :func:`.planar.kinematics`.  :func:`.recursive3d.compose_segment`
turns them into motion subspaces, biases and spatial inertias, and the recursions
(Newton–Euler, articulated body, composite rigid body, the O(n) :class:`MassSolver`) are the
3D robot's, unchanged: one implementation for both models.  The zero z components are
constants in the CasADi expressions, so the generated code does only the planar arithmetic.
"""

from __future__ import annotations

from collections.abc import Callable

import casadi as ca

from ..params import PlanarParams
from . import recursive3d
from .lagrangian import Dynamics, Mechanics
from .params import views
from .planar import half_chord
from .recursive3d import MassSolver, Segment

SX = ca.SX


def _rz(c: SX, s: SX) -> SX:
    """R_z(φ) from c = cos φ, s = sin φ."""
    return ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))


def segments(q: SX, qd: SX, L0: SX, m: SX, n: int) -> list[Segment]:
    """The forward kinematic pass of the planar chain (world frame, z the plane's normal)."""
    R, o = SX.eye(3), SX.zeros(3)
    w, v = SX.zeros(3), SX.zeros(3)
    ez = SX([0, 0, 1])  # the plane's normal: every joint turns about it
    out: list[Segment] = []
    for i in range(n):
        th, thd = q[i], qd[i]
        b = half_chord(th, L0[i])
        c, s = ca.cos(th / 2), ca.sin(th / 2)  # θ from θ/2 by the double-angle formulas
        chord = ca.vertcat(s, -c, 0)  # d(θ/2)
        R_loc = _rz(c * c - s * s, 2 * s * c)
        seg, w, v = recursive3d.compose_segment(
            R, o, w, v, th, thd, R_loc, _rz(c, s), 2 * b * chord, b * chord, ez, ez / 2, m[i], SX(0)
        )
        out.append(seg)
        R, o = seg.R_tip, seg.tip
    return out


def _embed(v: SX, n: int) -> SX:
    """Planar vectors (2n,) as 3D ones (3n,), z = 0."""
    return ca.vertcat(*[ca.vertcat(v[2 * i], v[2 * i + 1], 0) for i in range(n)])


def model_terms(mech: Mechanics, n: int) -> tuple[Dynamics, Callable[[SX, SX], SX], MassSolver]:
    """The recursive formulation of the planar robot ``mech`` (:func:`.planar.mechanics`):
    its terms (B by CRBA, C q̇ and G by RNEA, J_tip, energies), its forward dynamics
    (tau, f_ext) -> q̈ by ABA and the O(n) stage solver of the integrator."""
    q, qd = mech.q, mech.qd
    P = views(PlanarParams, mech.p, n)
    g = _embed(P["g"], 1)
    zero = SX.zeros(n)
    moving = segments(q, qd, P["L0"], P["m"], n)
    still = segments(q, zero, P["L0"], P["m"], n)
    J3 = recursive3d.tip_jacobian(still)
    planar_rows = [r for r in range(3 * n) if r % 3 != 2]
    d = Dynamics(
        mech,
        B=recursive3d.mass_matrix(still),
        Cqd=recursive3d.inverse_dynamics(moving, zero, SX.zeros(3)),
        G=recursive3d.inverse_dynamics(still, zero, g),
        J_tip=J3[planar_rows, :],
        T=recursive3d.kinetic_energy(moving),
        U_gravity=recursive3d.gravity_potential(still, g),
        U_elastic=0.5 * ca.dot(q, mech.K @ q),
    )

    def forward(tau: SX, f_ext: SX) -> SX:
        gen = mech.A @ tau - mech.K @ q - mech.D @ qd
        return recursive3d.forward_dynamics(moving, gen, g, _embed(f_ext, n))

    return d, forward, MassSolver.of_segments(still)
