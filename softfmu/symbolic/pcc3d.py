"""One constant-curvature 3D segment in the improved parameterization (model.md §1).

q_i = (Δx, Δy, δL), convention C−: Δx > 0 bends the segment towards −x of S_{i−1}.
All maps are entire functions of (Δx, Δy): no division by Δ anywhere, so they and all their
derivatives are finite at the straight configuration.
"""

from __future__ import annotations

import casadi as ca

from .smooth import g_w, sinc_w

SX = ca.SX


def skew(v: SX) -> SX:
    """[v]× such that [v]× a = v × a."""
    return ca.vertcat(
        ca.horzcat(0, -v[2], v[1]),
        ca.horzcat(v[2], 0, -v[0]),
        ca.horzcat(-v[1], v[0], 0),
    )


def vee(S: SX) -> SX:
    """Inverse of :func:`skew` applied to the skew part of S."""
    return ca.vertcat(S[2, 1] - S[1, 2], S[0, 2] - S[2, 0], S[1, 0] - S[0, 1]) / 2


def rotation(dx: SX, dy: SX) -> SX:
    """R_{i−1}^i = I + sinc Δ [r]× + ½ sinc²(Δ/2) [r]×², r = (Δy, −Δx, 0)."""
    w = dx**2 + dy**2
    s1 = sinc_w(w)
    s2 = sinc_w(w / 4) ** 2
    r = skew(ca.vertcat(dy, -dx, 0))
    return SX.eye(3) + s1 * r + (s2 / 2) * (r @ r)


def translation(dx: SX, dy: SX, L: SX) -> SX:
    """t_{i−1}^i = L (−Δx s2/2, −Δy s2/2, s1): the tip of the arc in S_{i−1}."""
    w = dx**2 + dy**2
    s1 = sinc_w(w)
    s2 = sinc_w(w / 4) ** 2
    return L * ca.vertcat(-dx * s2 / 2, -dy * s2 / 2, s1)


def arc_com(dx: SX, dy: SX, L: SX) -> SX:
    """Centre of mass of the uniform arc in S_{i−1}: L (−Δx g, −Δy g, s2/2)."""
    w = dx**2 + dy**2
    g = g_w(w)
    s2 = sinc_w(w / 4) ** 2
    return L * ca.vertcat(-dx * g, -dy * g, s2 / 2)


def actuation_block(dx: SX, dy: SX, L: SX) -> SX:
    """A_i (paper eq. before (6), with the OCR's Δ² sin Δ corrected to Δ sin Δ).

    Columns: the generalised forces of a torque about the tip's x axis, one about its
    y axis, and a force along the tip tangent.  det A_i = sinc² Δ.
    """
    w = dx**2 + dy**2
    g = g_w(w)
    s1 = sinc_w(w)
    return ca.vertcat(
        ca.horzcat(dx * dy * g, -(dx**2 * g + s1), dx * g * L),
        ca.horzcat(dy**2 * g + s1, -dx * dy * g, dy * g * L),
        ca.horzcat(0, 0, s1),
    )


def homogeneous(R: SX, t: SX) -> SX:
    return ca.vertcat(ca.horzcat(R, t), ca.horzcat(SX.zeros(1, 3), SX.ones(1, 1)))
