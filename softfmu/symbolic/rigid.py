"""A rigid serial chain in CasADi SX: forward kinematics, recursive Newton–Euler (RNE) inverse
dynamics and the composite rigid body algorithm (CRBA), robot-independent.

Structure.  N joints; frame S_0 is the base (world), frame S_k the frame after joint k.  Joint k is
revolute (``"R"``: S_k = S_{k−1} · Rot(axis, ξ_k)) or prismatic (``"P"``: S_k = S_{k−1} ·
Trans(ξ_k · axis)) about/along one axis x, y or z of S_{k−1}; there are no fixed offsets between
joints (a fixed offset is a joint held constant).  A :class:`Link` is rigidly attached to one frame.

Everything is expressed in world (S_0) coordinates.  Units: ξ in rad (R) or m (P), ξ̇, ξ̈ per s
and s²; generalised forces τ in N·m (R) or N (P); masses kg, lengths m, inertias kg·m², gravity
m/s².  Shapes: ξ, ξ̇, ξ̈, τ are (N,); B_ξ is (N, N).

The dynamics are those of eq. (4) of the paper, B_ξ ξ̈ + C_ξ ξ̇ + G_ξ = τ_ξ, with
τ_ξ = ID(ξ, ξ̇, ξ̈, g) (:meth:`Chain.inverse_dynamics`, RNE), G_ξ = ID(ξ, 0, 0, g),
C_ξ(ξ, ξ̇) ξ̇ = ID(ξ, ξ̇, 0, g) − G_ξ and B_ξ from the CRBA.  The two algorithms are independent
(RNE propagates accelerations and forces; the CRBA sums spatial inertias), which is what lets
the tests check one against the other.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import casadi as ca

from ..errors import ParameterError

SX = ca.SX

JointKind = Literal["R", "P"]
Axis = Literal["x", "y", "z"]
_AXIS_INDEX = {"x": 0, "y": 1, "z": 2}


@dataclass(frozen=True)
class Joint:
    """One joint: ``kind`` "R" (revolute about ``axis``) or "P" (prismatic along ``axis``),
    the axis being x, y or z of the frame before the joint."""

    kind: JointKind
    axis: Axis

    def __post_init__(self) -> None:
        if self.kind not in ("R", "P"):
            raise ParameterError(f"Joint kind must be 'R' or 'P', got {self.kind!r}.")
        if self.axis not in _AXIS_INDEX:
            raise ParameterError(f"Joint axis must be 'x', 'y' or 'z', got {self.axis!r}.")

    @property
    def unit(self) -> SX:
        """(3,) the axis in the frame before the joint."""
        e = SX.zeros(3)
        e[_AXIS_INDEX[self.axis]] = 1
        return e

    def rotation(self, value: SX) -> SX:
        """(3×3) rotation of S_k relative to S_{k−1} (identity for a prismatic joint)."""
        if self.kind == "P":
            return SX.eye(3)
        c, s = ca.cos(value), ca.sin(value)
        i = _AXIS_INDEX[self.axis]
        j, k = (i + 1) % 3, (i + 2) % 3
        R = SX.eye(3)
        R[j, j], R[j, k], R[k, j], R[k, k] = c, -s, s, c
        return R


@dataclass(frozen=True)
class Link:
    """A rigid body attached to frame S_``frame`` (i.e. right after joint ``frame``; 0 = base).

    mass : [kg];  com : (3,) [m] centre of mass in S_frame;
    inertia : (3×3) [kg·m²] rotational inertia about the centre of mass, axes of S_frame.
    """

    frame: int
    mass: SX
    com: SX
    inertia: SX


@dataclass(frozen=True)
class Frame:
    """World pose of a frame: R (3×3) orientation, p (3,) [m] origin."""

    R: SX
    p: SX


class Chain:
    """A serial chain of ``joints`` carrying ``links``."""

    def __init__(self, joints: list[Joint] | tuple[Joint, ...], links: list[Link]) -> None:
        self.joints = tuple(joints)
        self.links = list(links)
        for link in self.links:
            if not 0 <= link.frame <= len(self.joints):
                raise ParameterError(f"Link frame must be in 0..{len(self.joints)}, got {link.frame}.")

    @property
    def n(self) -> int:
        """Number of joints N."""
        return len(self.joints)

    # -- kinematics --------------------------------------------------------------------
    def frames(self, xi: SX) -> list[Frame]:
        """World poses of S_0 … S_N (N + 1 frames) at joint values ξ (N,)."""
        out = [Frame(SX.eye(3), SX.zeros(3))]
        for k, joint in enumerate(self.joints):
            prev = out[-1]
            if joint.kind == "R":
                out.append(Frame(prev.R @ joint.rotation(xi[k]), prev.p))
            else:
                out.append(Frame(prev.R, prev.p + prev.R @ joint.unit * xi[k]))
        return out

    def axes(self, frames: list[Frame]) -> list[SX]:
        """World axis z_k (3,) of each joint k = 1..N (list index k − 1): R_{k−1} e_axis."""
        return [frames[k].R @ joint.unit for k, joint in enumerate(self.joints)]

    def link_positions(self, xi: SX) -> list[SX]:
        """World centre of mass (3,) [m] of every link."""
        fr = self.frames(xi)
        return [fr[lk.frame].p + fr[lk.frame].R @ lk.com for lk in self.links]

    # -- recursive Newton–Euler ----------------------------------------------------------
    def inverse_dynamics(self, xi: SX, xid: SX, xidd: SX, gravity: SX) -> SX:
        """τ = ID(ξ, ξ̇, ξ̈, g) (N,): the joint forces that produce ξ̈ at (ξ, ξ̇) under gravity g (3,).

        Forward pass: angular velocity ω_k, angular acceleration α_k and origin acceleration a_k
        of each frame, starting from a_0 = −g (gravity as a base acceleration).  Backward pass:
        force f_k and moment n_k (about the origin of S_k) that S_{k−1} exerts on the part of the
        chain beyond joint k; τ_k = z_k · n_k (R) or z_k · f_k (P).
        """
        fr = self.frames(xi)
        z = self.axes(fr)
        N = self.n
        omega, alpha, acc = [SX.zeros(3)], [SX.zeros(3)], [-gravity]
        for k, joint in enumerate(self.joints):
            w, al, a = omega[-1], alpha[-1], acc[-1]
            if joint.kind == "R":
                omega.append(w + z[k] * xid[k])
                alpha.append(al + ca.cross(w, z[k] * xid[k]) + z[k] * xidd[k])
                acc.append(a)
            else:
                d = fr[k + 1].p - fr[k].p
                omega.append(w)
                alpha.append(al)
                acc.append(
                    a
                    + ca.cross(al, d)
                    + ca.cross(w, ca.cross(w, d))
                    + 2 * ca.cross(w, z[k] * xid[k])
                    + z[k] * xidd[k]
                )
        # net force and moment about the frame origin needed by the links on each frame
        F = [SX.zeros(3) for _ in range(N + 1)]
        M = [SX.zeros(3) for _ in range(N + 1)]
        for lk in self.links:
            k, R = lk.frame, fr[lk.frame].R
            r = R @ lk.com
            a_c = acc[k] + ca.cross(alpha[k], r) + ca.cross(omega[k], ca.cross(omega[k], r))
            f_c = lk.mass * a_c
            w_b, al_b = R.T @ omega[k], R.T @ alpha[k]  # body-frame rates
            n_c = R @ (lk.inertia @ al_b + ca.cross(w_b, lk.inertia @ w_b))
            F[k] = F[k] + f_c
            M[k] = M[k] + n_c + ca.cross(r, f_c)
        tau = [SX(0)] * N
        f, n = SX.zeros(3), SX.zeros(3)
        for k in range(N, 0, -1):  # frame k, joint k (list index k − 1)
            if k < N:
                n = n + ca.cross(fr[k + 1].p - fr[k].p, f)  # move the moment to the origin of S_k
            f, n = f + F[k], n + M[k]
            joint = self.joints[k - 1]
            # the origin of S_k lies on the axis of a revolute joint k
            tau[k - 1] = ca.dot(z[k - 1], n if joint.kind == "R" else f)
        return ca.vertcat(*tau)

    def gravity_vector(self, xi: SX, gravity: SX) -> SX:
        """G_ξ(ξ) = ID(ξ, 0, 0, g) (N,)."""
        zero = SX.zeros(self.n)
        return self.inverse_dynamics(xi, zero, zero, gravity)

    def velocity_term(self, xi: SX, xid: SX) -> SX:
        """C_ξ(ξ, ξ̇) ξ̇ = ID(ξ, ξ̇, 0, g) − G_ξ(ξ) (N,), for any gravity g.

        Evaluated as ID(ξ, ξ̇, 0, 0): the same, because ID is affine in (ξ̈, g) at fixed (ξ, ξ̇),
        without the cancellation of the gravity part (the tests check the identity).
        """
        return self.inverse_dynamics(xi, xid, SX.zeros(self.n), SX.zeros(3))

    # -- composite rigid body algorithm ----------------------------------------------------
    def inertia_matrix(self, xi: SX) -> SX:
        """B_ξ(ξ) (N × N) [kg, kg·m, kg·m²] by the composite rigid body algorithm.

        Spatial vectors at the world origin, (angular; linear): joint k has the motion subspace
        s_k = (z_k, p_k × z_k) (R, axis through p_k) or (0, z_k) (P).  A link of mass m, world CoM
        c and world rotational inertia I_c has the spatial inertia
        I_O = [[I_c + m [c]×ᵀ[c]×, m [c]×], [m [c]×ᵀ, m 1]] (so that T = ½ vᵀ I_O v).  With the
        composite inertia I^C_k = Σ_{links on frames ≥ k} I_O, B_ξ[i, j] = s_iᵀ I^C_{max(i,j)} s_j.
        """
        fr = self.frames(xi)
        z = self.axes(fr)
        N = self.n
        S = []
        for k, joint in enumerate(self.joints):
            if joint.kind == "R":
                S.append(ca.vertcat(z[k], ca.cross(fr[k].p, z[k])))
            else:
                S.append(ca.vertcat(SX.zeros(3), z[k]))
        own = [SX.zeros(6, 6) for _ in range(N + 1)]
        for lk in self.links:
            R = fr[lk.frame].R
            c = fr[lk.frame].p + R @ lk.com
            cx = _skew(c)
            I_c = R @ lk.inertia @ R.T
            top = ca.horzcat(I_c + lk.mass * (cx.T @ cx), lk.mass * cx)
            bottom = ca.horzcat(lk.mass * cx.T, lk.mass * SX.eye(3))
            own[lk.frame] = own[lk.frame] + ca.vertcat(top, bottom)
        cols: list[list[SX]] = [[SX(0)] * N for _ in range(N)]
        IC = SX.zeros(6, 6)
        for j in range(N, 0, -1):  # joint j (list index j − 1) moves frames j, j+1, …
            IC = IC + own[j]
            Fj = IC @ S[j - 1]
            for i in range(j):
                cols[i][j - 1] = cols[j - 1][i] = ca.dot(S[i], Fj)
        return ca.vertcat(*[ca.horzcat(*row) for row in cols])


def _skew(v: SX) -> SX:
    return ca.vertcat(
        ca.horzcat(0, -v[2], v[1]),
        ca.horzcat(v[2], 0, -v[0]),
        ca.horzcat(-v[1], v[0], 0),
    )
