"""Robot-independent Euler–Lagrange dynamics from mass positions (model.md §3).

A model describes itself as a :class:`Mechanics`: lumped masses and their world positions,
optional rigid bodies (rotational inertia and orientation), per-coordinate K and D, the
actuation matrix A(q) and the tip points where external forces act.  :func:`dynamics` derives

    B(q) q̈ + C(q, q̇) q̇ + G(q) + K q + D q̇ = A(q) τ + Σ_i J_tip,iᵀ f_i

Two forms of the velocity term are built and tested equal:

* ``Cqd`` (hot path): Σ m_i J_c,iᵀ (J̇_c,i q̇) + Σ J_ω,iᵀ (I_i J̇_ω,i q̇ + ω_i × I_i ω_i), with the
  bias accelerations J̇ q̇ as second directional derivatives of the kinematics;
* :meth:`Dynamics.christoffel_C`: the matrix from the Christoffel symbols of B, so that
  Ḃ − 2C is skew-symmetric for every σ (what Slotine–Li needs).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca

SX = ca.SX


@dataclass
class PointMass:
    """A lumped mass m at world position pos(q); J = ∂pos/∂q and bias = J̇ q̇ may be supplied
    (from a recursive algorithm), otherwise they are derived by AD."""

    m: SX
    pos: SX
    J: SX | None = None
    bias: SX | None = None


@dataclass
class Body:
    """A rigid body's rotational inertia.

    3D: ``inertia`` (3×3, body frame) and ``orientation`` R (3×3, world); optional body-frame
    angular-velocity Jacobian ``J`` and bias ``bias`` = ω̇_body at q̈ = 0.
    Planar: scalar ``inertia`` and the body's angle as ``orientation``.
    """

    inertia: SX
    orientation: SX
    J: SX | None = None
    bias: SX | None = None


@dataclass
class Mechanics:
    """Symbolic description of a lumped-mass robot.

    q, qd : (nq,) generalised coordinates and velocities
    p : flat parameter vector (its layout belongs to the model's parameter class)
    masses : lumped masses (:class:`PointMass`)
    bodies : rotational inertias (:class:`Body`)
    gravity : (dim,) gravity vector
    K, D : (nq × nq) symmetric positive semidefinite stiffness and damping matrices
    A : (nq × nu) actuation matrix
    tips : points where external forces (world frame, dim each) act, as :class:`PointMass`
        with m unused (their Jacobians J_tip)
    """

    q: SX
    qd: SX
    p: SX
    masses: list[PointMass]
    gravity: SX
    K: SX
    D: SX
    A: SX
    tips: list[PointMass]
    bodies: list[Body] = field(default_factory=list)

    @property
    def nq(self) -> int:
        return int(self.q.numel())

    @property
    def dim(self) -> int:
        return int(self.gravity.numel())


@dataclass
class Dynamics:
    """The symbolic terms of eq. (6) for one :class:`Mechanics`."""

    mech: Mechanics
    B: SX
    Cqd: SX  # C(q, q̇) q̇
    G: SX
    J_tip: SX  # (dim·n_tips × nq)
    T: SX  # kinetic energy
    U_gravity: SX
    U_elastic: SX

    def christoffel_C(self) -> SX:
        """C(q, q̇) from the Christoffel symbols of B (nq × nq).

        With W = ∂(B q̇)/∂q (q̇ held fixed), Γ gives C = ½(Ḃ + W − Wᵀ); hence C q̇ = Ḃ q̇ − ∇T
        and Ḃ − 2C = Wᵀ − W is skew-symmetric.
        """
        q, qd, n = self.mech.q, self.mech.qd, self.mech.nq
        W = ca.jacobian(self.B @ qd, q)
        Bdot = ca.reshape(ca.jtimes(ca.vec(self.B), q, qd), n, n)
        return 0.5 * (Bdot + W - W.T)


def _vee(S: SX) -> SX:
    return ca.vertcat(S[2, 1] - S[1, 2], S[0, 2] - S[2, 0], S[1, 0] - S[0, 1]) / 2


def second_directional(expr: SX, q: SX, qd: SX) -> SX:
    """d²expr/dt² at q̈ = 0, i.e. the bias term J̇ q̇ of expr's velocity J q̇."""
    return ca.jtimes(ca.jtimes(expr, q, qd), q, qd)


def body_angular_jacobian(R: SX, q: SX) -> SX:
    """J_ω with ω_body = J_ω q̇, ω_body = vee(Rᵀ Ṙ)."""
    dR = ca.jacobian(ca.vec(R), q)
    cols = [_vee(R.T @ ca.reshape(dR[:, j], 3, 3)) for j in range(q.numel())]
    return ca.horzcat(*cols)


def dynamics(mech: Mechanics) -> Dynamics:
    q, qd = mech.q, mech.qd
    n = mech.nq
    B = SX.zeros(n, n)
    Cqd = SX.zeros(n)
    U_g = SX(0)
    for pm in mech.masses:
        Jc = pm.J if pm.J is not None else ca.jacobian(pm.pos, q)
        bias = pm.bias if pm.bias is not None else second_directional(pm.pos, q, qd)
        B += pm.m * (Jc.T @ Jc)
        Cqd += pm.m * (Jc.T @ bias)
        U_g -= pm.m * ca.dot(mech.gravity, pm.pos)
    for body in mech.bodies:
        I, R = body.inertia, body.orientation
        if R.shape == (3, 3):
            Jw = body.J if body.J is not None else body_angular_jacobian(R, q)
            if body.bias is not None:
                alpha0 = body.bias
            else:  # ω̇_body at q̈ = 0 is the skew part of Rᵀ R̈
                alpha0 = _vee(R.T @ ca.reshape(second_directional(ca.vec(R), q, qd), 3, 3))
            w = Jw @ qd
            Cqd += Jw.T @ (I @ alpha0 + ca.cross(w, I @ w))
        else:  # planar: scalar inertia about the normal axis, body angle
            Jw = body.J if body.J is not None else ca.jacobian(R, q)
            alpha0 = body.bias if body.bias is not None else second_directional(R, q, qd)
            Cqd += Jw.T @ (I * alpha0)
        B += Jw.T @ I @ Jw
    T = 0.5 * ca.dot(qd, B @ qd)
    G = ca.gradient(U_g, q)
    U_e = 0.5 * ca.dot(q, mech.K @ q)
    J_tip = (
        ca.vertcat(*[t.J if t.J is not None else ca.jacobian(t.pos, q) for t in mech.tips])
        if mech.tips
        else SX.zeros(0, n)
    )
    return Dynamics(mech, B, Cqd, G, J_tip, T, U_g, U_e)
