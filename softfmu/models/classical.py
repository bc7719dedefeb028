"""The classical PCC parameterization (φ, θ, δL) of the paper's reference [10], as a model of
the same physical robot as :class:`SoftRobot3D` — the singularity the paper's (Δx, Δy, δL)
removes.

Per segment, φ is the direction of bending and θ the bending angle; in the project's convention
C− (docs/model.md §1, φ = atan2(−Δy, −Δx), θ = Δ):

    Δx = −θ cos φ,   Δy = −θ sin φ,   δL = δL.

Everything physical is the same robot: the kinetic, gravitational and elastic energies, the
damping and the actuation are those of :class:`SoftRobot3D` pulled back by the map's Jacobian
J = ∂(Δx, Δy, δL)/∂(φ, θ, δL) (block diagonal, det J_i = −θ_i):

    B_c = Jᵀ B J,   C_c q̇_c = Jᵀ (B J̇ + C J) q̇_c,   G_c = Jᵀ G,   K-force Jᵀ K q,
    D_c = Jᵀ D J,   A_c = Jᵀ A.

At θ_i = 0 the first column of J_i vanishes: B_c and A_c lose rank (det A_c,i = −θ_i sinc² θ_i),
φ_i is undefined and its rates are unbounded along motions that pass near the straight shape.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import ParameterError
from .robot3d import SoftRobot3D


def to_improved(qc: Any) -> np.ndarray:
    """(φ, θ, δL) per segment → (Δx, Δy, δL)."""
    qc = np.asarray(qc, dtype=float).reshape(-1, 3)
    phi, th, dl = qc.T
    return np.column_stack([-th * np.cos(phi), -th * np.sin(phi), dl]).reshape(-1)


def to_classical(q: Any) -> np.ndarray:
    """(Δx, Δy, δL) → (φ, θ, δL); φ = atan2(−Δy, −Δx), which is arbitrary (0 here) at Δ = 0."""
    q = np.asarray(q, dtype=float).reshape(-1, 3)
    dx, dy, dl = q.T
    return np.column_stack([np.arctan2(-dy, -dx), np.hypot(dx, dy), dl]).reshape(-1)


def jacobian(qc: Any) -> np.ndarray:
    """J = ∂q/∂q_c (3n × 3n, block diagonal)."""
    qc = np.asarray(qc, dtype=float).reshape(-1, 3)
    n = qc.shape[0]
    J = np.zeros((3 * n, 3 * n))
    for i, (phi, th, _) in enumerate(qc):
        c, s = np.cos(phi), np.sin(phi)
        J[3 * i : 3 * i + 3, 3 * i : 3 * i + 3] = [[th * s, -c, 0.0], [-th * c, -s, 0.0], [0.0, 0.0, 1.0]]
    return J


def jacobian_dot(qc: Any, qcd: Any) -> np.ndarray:
    """dJ/dt along q̇_c."""
    qc = np.asarray(qc, dtype=float).reshape(-1, 3)
    qcd = np.asarray(qcd, dtype=float).reshape(-1, 3)
    n = qc.shape[0]
    Jd = np.zeros((3 * n, 3 * n))
    for i in range(n):
        phi, th, _ = qc[i]
        dphi, dth, _ = qcd[i]
        c, s = np.cos(phi), np.sin(phi)
        Jd[3 * i : 3 * i + 2, 3 * i : 3 * i + 2] = [
            [dth * s + th * c * dphi, s * dphi],
            [-dth * c + th * s * dphi, -c * dphi],
        ]
    return Jd


class ClassicalRobot3D:
    """The robot of ``model`` (a :class:`SoftRobot3D`) in the coordinates (φ_i, θ_i, δL_i)."""

    def __init__(self, model: SoftRobot3D) -> None:
        if not isinstance(model, SoftRobot3D):
            raise ParameterError(f"ClassicalRobot3D needs a SoftRobot3D, got {type(model).__name__}.")
        self.model = model
        self.nq = model.nq

    def coordinate_names(self) -> list[str]:
        return [f"{c}_{i + 1}" for i in range(self.model.n) for c in ("φ", "θ", "δL")]

    def terms(self, qc: Any, qcd: Any = None) -> dict[str, np.ndarray]:
        """B, C q̇ ("Cqd"), G, A, K-force ("Kq"), D in classical coordinates at (q_c, q̇_c)."""
        qc = np.asarray(qc, dtype=float).reshape(-1)
        qcd = np.zeros(self.nq) if qcd is None else np.asarray(qcd, dtype=float).reshape(-1)
        J, Jd = jacobian(qc), jacobian_dot(qc, qcd)
        q, qd = to_improved(qc), J @ qcd
        T = self.model.terms(q, qd)
        C = self.model.C(q, qd)
        B = T["B"]
        return {
            "B": J.T @ B @ J,
            "Cqd": J.T @ (B @ Jd + C @ J) @ qcd,
            "G": J.T @ T["G"],
            "A": J.T @ T["A"],
            "Kq": J.T @ (T["K"] @ q),
            "D": J.T @ T["D"] @ J,
        }

    def forward_dynamics(self, qc: Any, qcd: Any, tau: Any = None) -> np.ndarray:
        """q̈_c = B_c⁻¹ (A_c τ − C_c q̇_c − G_c − K-force − D_c q̇_c) (singular at θ_i = 0)."""
        t = self.terms(qc, qcd)
        tau = np.zeros(self.nq) if tau is None else np.asarray(tau, dtype=float)
        rhs = t["A"] @ tau - t["Cqd"] - t["G"] - t["Kq"] - t["D"] @ np.asarray(qcd, dtype=float)
        return np.asarray(np.linalg.solve(t["B"], rhs))

    def slotine_li_tau(
        self, qc: Any, qcd: Any, qc_d: Any, qcd_d: Any, qcdd_d: Any, Lambda: float, Kd: float
    ) -> np.ndarray:
        """The Slotine–Li τ of Theorem 1 written in these coordinates, with the exact model
        (π̂ = π): τ = A_c⁻¹ (B_c q̈_r + C_c(q̇_c) q̇_r + G_c + K-force + D_c q̇_r + K_d σ)."""
        qc, qcd = np.asarray(qc, dtype=float), np.asarray(qcd, dtype=float)
        e = _wrap(np.asarray(qc_d, dtype=float) - qc)
        qdr = np.asarray(qcd_d, dtype=float) + Lambda * e
        qddr = np.asarray(qcdd_d, dtype=float) + Lambda * (np.asarray(qcd_d, dtype=float) - qcd)
        J, Jd = jacobian(qc), jacobian_dot(qc, qcd)
        q, qd = to_improved(qc), J @ qcd
        T = self.model.terms(q, qd)
        C = self.model.C(q, qd)
        B = T["B"]
        v = J.T @ (B @ (J @ qddr + Jd @ qdr) + C @ (J @ qdr) + T["G"] + T["K"] @ q + T["D"] @ (J @ qdr))
        v = v + Kd * (qdr - qcd)
        return np.asarray(np.linalg.solve(J.T @ T["A"], v))


def _wrap(e: np.ndarray) -> np.ndarray:
    """φ errors taken modulo 2π into (−π, π] (every third entry from the first)."""
    e = e.copy()
    e[0::3] = np.angle(np.exp(1j * e[0::3]))
    return e


def straight_crossing(
    model: SoftRobot3D,
    eps: float,
    t: np.ndarray,
    amplitude: float = 0.2,
    omega: float = 0.5,
    error: float = 0.01,
    Lambda: float = 7.0,
    Kd: float = 13.0,
) -> dict[str, np.ndarray]:
    """A motion of segment 1 past the straight shape at distance ``eps`` [rad]:
    Δx_1 = a sin(ωt), Δy_1 = eps, δL_1 = 0 (the others bent, fixed at Δx = Δy = 0.1), the robot
    behind the reference by ``error`` [rad] on every Δx (q̇ on it).  Returns, per
    instant, both coordinate sets of the reference, their rates, |det A|, cond B and the
    Slotine–Li τ (exact model, the paper's Λ and K_d) of each parameterization."""
    n = model.n
    rows: dict[str, list[Any]] = {
        k: []
        for k in ("q_d", "qc_d", "qcd_d", "qcdd_d", "detA", "detA_c", "condB", "condB_c", "tau", "tau_c")
    }
    cm = ClassicalRobot3D(model)
    for tk in t:
        q_d, qd_d, qdd_d = np.zeros(3 * n), np.zeros(3 * n), np.zeros(3 * n)
        q_d[0::3], q_d[1::3] = 0.1, 0.1
        q_d[0] = amplitude * np.sin(omega * tk)
        q_d[1] = eps
        qd_d[0] = amplitude * omega * np.cos(omega * tk)
        qdd_d[0] = -amplitude * omega**2 * np.sin(omega * tk)
        q, qd = q_d.copy(), qd_d.copy()
        q[0::3] -= error  # a lag along Δx: the robot passes the straight shape at eps too
        # classical reference: q̇_c = J⁻¹ q̇, q̈_c = J⁻¹ (q̈ − J̇ q̇_c) (undefined at θ = 0)
        qc_d = to_classical(q_d)
        Jd_ = jacobian(qc_d)
        qcd_d = np.linalg.solve(Jd_, qd_d)
        qcdd_d = np.linalg.solve(Jd_, qdd_d - jacobian_dot(qc_d, qcd_d) @ qcd_d)
        qc = to_classical(q)
        qcd = np.linalg.solve(jacobian(qc), qd)
        T = model.terms(q, qd)
        Tc = cm.terms(qc, qcd)
        e = q_d - q
        qdr, qddr = qd_d + Lambda * e, qdd_d + Lambda * (qd_d - qd)
        v = T["B"] @ qddr + model.C(q, qd) @ qdr + T["G"] + T["K"] @ q + T["D"] @ qdr + Kd * (qdr - qd)
        rows["q_d"].append(q_d)
        rows["qc_d"].append(qc_d)
        rows["qcd_d"].append(qcd_d)
        rows["qcdd_d"].append(qcdd_d)
        rows["detA"].append(np.linalg.det(T["A"][:3, :3]))
        rows["detA_c"].append(np.linalg.det(Tc["A"][:3, :3]))
        rows["condB"].append(np.linalg.cond(T["B"]))
        rows["condB_c"].append(np.linalg.cond(Tc["B"]))
        rows["tau"].append(np.linalg.solve(T["A"], v))
        rows["tau_c"].append(cm.slotine_li_tau(qc, qcd, qc_d, qcd_d, qcdd_d, Lambda, Kd))
    return {"t": np.asarray(t, dtype=float), **{k: np.asarray(v) for k, v in rows.items()}}
