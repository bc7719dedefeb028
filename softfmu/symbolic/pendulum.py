"""The soft inverted pendulum of [18] (scenario 2; model.md §4): affine and constant curvature.

Affine curvature κ(s) = θ0 + θ1 s, s ∈ [0, 1], tangent angle α(s) = θ0 s + θ1 s²/2 [rad],
backbone p(s) = L ∫₀ˢ (−sin α, cos α) dσ [m] (upright along +y at θ = 0).  The integral is
evaluated by Gauss–Legendre quadrature of order :data:`QUAD_ORDER` (smooth at θ1 = 0, where
the Fresnel closed form breaks down; the convergence is shown in tests/test_pendulum.py).

Mass model of [18]: all of m at the tip, spread over a transverse segment of thickness D, so
B = m (J_tipᵀ J_tip + (D²/12) h hᵀ) with h = ∂α(1)/∂θ = (1, ½): a point mass m at the tip
plus a planar body of inertia m D²/12 [kg·m²] turning with the tip angle α(1) = θ0 + θ1/2.
G = m g ∂y_tip/∂θ (gravity (0, −g)); K = k H, D = β H with H = [[1, ½], [½, ⅓]]; the input
matrix is H (1, 0)ᵀ = (1, ½)ᵀ (one torque τ [N·m]); an external force acts at the tip.

Constant curvature (θ1 ≡ 0, q = θ0): closed form p(1) = L S(x) (−sin x, cos x), x = θ0/2,
S = sinc; tip angle θ0; K = k, D = β, input 1.

:func:`text_regressor` is the paper's printed 1-DoF regressor of this pendulum, verbatim
(model.md §5 explains why it is inconsistent with any mass model); the consistent one is the
automatic regressor (:mod:`.regressor`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..params import AffinePendulumParams, ModelParams, PendulumParams
from . import smooth
from .lagrangian import Body, Mechanics, PointMass
from .params import symbols, views

SX = ca.SX

#: Gauss–Legendre order of the affine backbone: rounding-level (< 1e-14 L) for |θ0|, |θ1| ≤ 2π, < 1e-11 L
#: for |θ0|, |θ1| ≤ 4π (tests/test_pendulum.py); order 12 would give only 1e-12 at 2π
QUAD_ORDER = 16
#: backbone samples in ``backbone`` (s = 0, 1/N, …, 1)
BACKBONE_SAMPLES = 32

#: H_ij = 1/(i + j − 1), the 2×2 Hilbert ("Hankel" in the paper) matrix of K and D
HILBERT = ((1.0, 0.5), (0.5, 1.0 / 3.0))


def gauss_legendre(order: int) -> tuple[np.ndarray, np.ndarray]:
    """Nodes and weights of the Gauss–Legendre rule on [0, 1] (order points, exact to degree
    2·order − 1)."""
    x, w = np.polynomial.legendre.leggauss(order)
    return (x + 1) / 2, w / 2


def affine_point(theta0: SX, theta1: SX, L: SX, s: float, order: int = QUAD_ORDER) -> SX:
    """p(s) (2,) [m] of the affine-curvature backbone, by Gauss–Legendre on [0, s]."""
    nodes, weights = gauss_legendre(order)
    acc = SX.zeros(2)
    for u, w in zip(nodes, weights, strict=True):
        sig = s * float(u)
        alpha = theta0 * sig + theta1 * sig**2 / 2
        acc += float(w) * ca.vertcat(-ca.sin(alpha), ca.cos(alpha))
    return L * s * acc


def pcc_point(theta0: SX, L: SX, s: float) -> SX:
    """p(s) (2,) [m] of the constant-curvature backbone: the chord sL sinc(sθ0/2) at angle sθ0/2."""
    x = s * theta0 / 2
    return L * s * smooth.sinc_w(x**2) * ca.vertcat(-ca.sin(x), ca.cos(x))


@dataclass
class PendulumKinematics:
    tip: SX  # (2,) [m]
    tip_angle: SX  # [rad] tangent angle of the tip, counter-clockwise from +y
    backbone: SX  # (2 × (N+1)) [m]


def _mechanics(
    params: type[ModelParams],
    q: SX,
    kin_of: Callable[[SX, SX], PendulumKinematics],
    H: SX,
    A: SX,
) -> tuple[Mechanics, PendulumKinematics]:
    qd = SX.sym("qd", q.numel())
    p, P = symbols(params, 1)
    m, D = P["m"], P["D"]
    kin = kin_of(q, P["L0"])
    mech = Mechanics(
        q=q,
        qd=qd,
        p=p,
        masses=[PointMass(m, kin.tip)],
        gravity=P["g"],
        K=P["k"] * H,
        D=P["beta"] * H,
        A=A,
        tips=[PointMass(SX(0), kin.tip)],
        bodies=[Body(m * D**2 / 12, kin.tip_angle)],
    )
    return mech, kin


def affine_kinematics(q: SX, L: SX) -> PendulumKinematics:
    th0, th1 = q[0], q[1]
    pts = [affine_point(th0, th1, L, k / BACKBONE_SAMPLES) for k in range(BACKBONE_SAMPLES + 1)]
    return PendulumKinematics(affine_point(th0, th1, L, 1.0), th0 + th1 / 2, ca.horzcat(*pts))


def pcc_kinematics(q: SX, L: SX) -> PendulumKinematics:
    pts = [pcc_point(q[0], L, k / BACKBONE_SAMPLES) for k in range(BACKBONE_SAMPLES + 1)]
    return PendulumKinematics(pcc_point(q[0], L, 1.0), q[0], ca.horzcat(*pts))


def affine_mechanics() -> tuple[Mechanics, PendulumKinematics]:
    H = SX(np.array(HILBERT))
    return _mechanics(AffinePendulumParams, SX.sym("q", 2), affine_kinematics, H, H[:, 0])


def pcc_mechanics() -> tuple[Mechanics, PendulumKinematics]:
    return _mechanics(PendulumParams, SX.sym("q", 1), pcc_kinematics, SX.ones(1, 1), SX.ones(1, 1))


def kinematic_functions(mech: Mechanics, kin: PendulumKinematics, name: str) -> dict[str, ca.Function]:
    """fk(q, p) -> (tip (2,), tip angle); backbone(q, p) -> 2 × (N+1) points, base first."""
    q, p = mech.q, mech.p
    fk = ca.Function(f"{name}_fk", [q, p], [kin.tip, kin.tip_angle], ["q", "p"], ["tip", "tip_angle"])
    backbone = ca.Function(f"{name}_backbone", [q, p], [kin.backbone], ["q", "p"], ["points"])
    return {"fk": fk, "backbone": backbone}


#: the column products of :func:`text_regressor`, named as the automatic regressor names them
TEXT_REGRESSOR_COLUMNS = ["m[1]*L0[1]*L0[1]", "m[1]*|g|*L0[1]", "k[1]", "beta[1]"]


def text_regressor(mech: Mechanics, name: str) -> tuple[dict[str, ca.Function], list[str]]:
    """The paper's regressor of the constant-curvature pendulum, as printed (scenario 2).

    With x = θ0/2, S = sinc, S′ = dS/dx, S″ = d²S/dx² (all at x), the text gives
    Y(θ0, θ̇0, θ̇_{0,r}, θ̈_{0,r}) = (y1, y2, θ0, θ̇_{0,r}) and π = (mL², mgL, k, β)ᵀ with

        y1 = θ̈_{0,r}/16 · (S′² + 4 S² + 16) + θ̇_{0,r} θ̇0/16 · S′ (S″ + 2 S)
        y2 = −¼ (2 S cos x + S′ sin x)

    (S′(θ0/2) read as the derivative of sinc at θ0/2.  The OCR'd text has one unmatched closing
    parenthesis at the end of y1; an opening one anywhere that changes the grouping would
    multiply the velocity term by θ̈_{0,r}, which is not a force, so it is dropped.)
    It is *not* the regressor of this model:
    y2(0) = −½ (the upright state would not be an equilibrium), y1's inertia at θ0 = 0 is
    5/4 mL² (a tip mass gives 1/4) and its velocity term is not ½ dB/dθ0 θ̇0 θ̇_{0,r}
    (model.md §5).  The consistent one, b = (S′² + S²)/4, y1 = b θ̈_r + ½ b′ θ̇ θ̇_r,
    y2 = ½ (S′ cos x − S sin x), is the automatic regressor's (plus the tip body's m D² column).

    ``Y_text(q, qd, qdr, qddr, gdir)`` (gdir accepted for the common signature, unused: the
    text's y2 assumes gravity (0, −g)); ``pi_text(p)`` = (m L0², m |g| L0, k, β).
    """
    q, qd, p = mech.q, mech.qd, mech.p
    qdr, qddr = SX.sym("qdr", 1), SX.sym("qddr", 1)
    gdir = SX.sym("gdir", 2)
    xs = SX.sym("x")
    S = smooth.sinc_w(xs**2)
    S1 = ca.gradient(S, xs)
    S2 = ca.gradient(S1, xs)
    x = q[0] / 2
    S, S1, S2 = (ca.substitute(e, xs, x) for e in (S, S1, S2))
    y1 = qddr[0] / 16 * (S1**2 + 4 * S**2 + 16) + qdr[0] * qd[0] / 16 * S1 * (S2 + 2 * S)
    y2 = -0.25 * (2 * S * ca.cos(x) + S1 * ca.sin(x))
    Y = ca.horzcat(y1, y2, q[0], qdr[0])
    P = views(PendulumParams, p, 1)
    m, L, g = P["m"], P["L0"], ca.norm_2(P["g"])
    pi = ca.vertcat(m * L**2, m * g * L, P["k"], P["beta"])
    fns = {
        "Y_text": ca.Function(
            f"{name}_Y_text", [q, qd, qdr, qddr, gdir], [Y], ["q", "qd", "qdr", "qddr", "gdir"], ["Y"]
        ),
        "pi_text": ca.Function(f"{name}_pi_text", [p], [pi], ["p"], ["pi"]),
    }
    return fns, list(TEXT_REGRESSOR_COLUMNS)
