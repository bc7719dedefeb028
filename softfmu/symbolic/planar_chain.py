"""Rigid planar serial chains of revolute (R) and prismatic (P) joints with point masses.

This is the rigid-robot side of the augmented formulation (the paper's eq. (4)) for planar
models: B_ξ(ξ), C_ξ(ξ, ξ̇) (Christoffel), G_ξ(ξ) and the Jacobians of chosen frames, as
CasADi expressions of the joint variables ξ.  Conventions:

* every joint acts along or about the current link axis; the axis at accumulated angle φ is
  d(φ) = (sin φ, −cos φ), so the zero configuration points along −y (a hanging chain);
* R joint j: φ ← φ + ξ_j [rad];  P joint j: o ← o + ξ_j d(φ) [m];
* frame j is the frame after joint j (origin o_j, angle φ_j); point masses and force points
  are fixed in such frames (at their origins).

B_ξ comes from the point-mass Jacobians J_j = ∂o_j/∂ξ (B_ξ = Σ m J_jᵀ J_j), which for a
chain of point masses equals what a composite-rigid-body pass would give.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from ..errors import ParameterError

SX = ca.SX


def axis(phi: SX) -> SX:
    """Unit link axis d(φ) = (sin φ, −cos φ) (2,)."""
    return ca.vertcat(ca.sin(phi), -ca.cos(phi))


@dataclass
class ChainFrames:
    """Origins (2,) and angles [rad] of the frames after each joint, symbolic in ξ."""

    origins: list[SX]
    angles: list[SX]


def forward_kinematics(joints: str, xi: SX) -> ChainFrames:
    """Frames after each joint of the chain ``joints`` (a string over {"R", "P"})."""
    if len(joints) != xi.numel() or set(joints) - {"R", "P"}:
        raise ParameterError(f"Joints must be a string over 'RP' of length {xi.numel()}, got {joints!r}.")
    o, phi = SX.zeros(2), SX(0)
    origins, angles = [], []
    for j, kind in enumerate(joints):
        if kind == "R":
            phi = phi + xi[j]
        else:
            o = o + xi[j] * axis(phi)
        origins.append(o)
        angles.append(phi)
    return ChainFrames(origins, angles)


@dataclass
class ChainDynamics:
    """The rigid chain's eq. (4) terms, symbolic in (ξ, ξ̇, masses, gravity).

    B : (nξ × nξ) [kg·m², kg·m, kg]  C : (nξ × nξ) Christoffel matrix  G : (nξ,)
    frames : forward kinematics; J_points : (2 × nξ) Jacobian of each requested frame origin
    """

    xi: SX
    xid: SX
    frames: ChainFrames
    B: SX
    C: SX
    G: SX
    J_points: list[SX]


def dynamics(
    joints: str, mass_frames: list[int], masses: list[SX], gravity: SX, point_frames: list[int]
) -> ChainDynamics:
    """Dynamics of the chain with point ``masses`` at the origins of frames ``mass_frames``.

    gravity : (2,) [m/s²] world gravity vector; point_frames : frames whose origin Jacobians
    are returned (the points where external forces act).
    """
    n = len(joints)
    xi, xid = SX.sym("xi", n), SX.sym("xid", n)
    fr = forward_kinematics(joints, xi)
    B = SX.zeros(n, n)
    U = SX(0)
    for j, m in zip(mass_frames, masses, strict=True):
        J = ca.jacobian(fr.origins[j], xi)
        B += m * (J.T @ J)
        U -= m * ca.dot(gravity, fr.origins[j])
    W = ca.jacobian(B @ xid, xi)
    Bdot = ca.reshape(ca.jtimes(ca.vec(B), xi, xid), n, n)
    C = 0.5 * (Bdot + W - W.T)
    G = ca.gradient(U, xi)
    J_points = [ca.jacobian(fr.origins[j], xi) for j in point_frames]
    return ChainDynamics(xi, xid, fr, B, C, G, J_points)
