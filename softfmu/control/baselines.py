"""Fixed-gain baselines on the controller interface of :mod:`.slotine_li`.

All three use a *nominal* model (its parameters are the designer's belief, e.g. 50 % off):

* :class:`PDPlus` — the Slotine–Li law without adaptation, π̂ ≡ π(nominal):
  τ = A⁻¹(Y π_nom + K_d σ) (a passivity-based PD+ with model compensation);
* :class:`ComputedTorque` — τ = A⁻¹[B(q)(q̈_d + K_v ė + K_p e) + C(q, q̇) q̇ + G + K q + D q̇];
* :class:`LQR` — the nominal model linearized at (q*, 0) around the static input u* that
  holds it there, discretized with zero-order hold at the sampling step h, gains from
  python-control's ``dlqr``: τ = u* − K [q − q_d; q̇ − q̇_d].
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np

from ..errors import ParameterError
from ..models.base import Model
from .actuation import ActuationInverse
from .slotine_li import Controller, ControllerOutput, SlotineLi, _diag


class PDPlus(SlotineLi):
    """Slotine–Li with π̂ frozen at the nominal model's π (K_π = 0)."""

    def __init__(self, model: Model, Lambda: Any, Kd: Any, actuation: ActuationInverse | None = None) -> None:
        super().__init__(model, Lambda, Kd, 0.0, pi_hat0=model.pi(), actuation=actuation)


class ComputedTorque(Controller):
    """Kp, Kv (nq,) > 0: the error dynamics ë + K_v ė + K_p e = 0 when the model is exact."""

    def __init__(self, model: Model, Kp: Any, Kv: Any, actuation: ActuationInverse | None = None) -> None:
        super().__init__(model)
        self.Kp = _diag(Kp, self.nq, "Kp")
        self.Kv = _diag(Kv, self.nq, "Kv")
        self.actuation = actuation or ActuationInverse()

    def output(self, q: Any, qd: Any, q_d: Any, qd_d: Any, qdd_d: Any) -> ControllerOutput:
        q, qd, q_d, qd_d, qdd_d = self._inputs(q, qd, q_d, qd_d, qdd_d)
        e, ed = q_d - q, qd_d - qd
        t = self.model.terms(q, qd)
        v = t["B"] @ (qdd_d + self.Kv * ed + self.Kp * e) + t["Cqd"] + t["G"] + t["K"] @ q + t["D"] @ qd
        tau, singular = self.actuation.solve(t["A"], v)
        return ControllerOutput(tau, e, ed, singular)


def linearize(model: Model, q_star: Any, eps: float = 1e-6) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(F, G, u*): ẋ ≈ F (x − x*) + G (τ − u*) at x* = (q*, 0), u* the static input holding q*.

    Central differences of the forward dynamics (step eps·max(1, |·|)).  u* is the least-squares
    solution of A(q*) u* = G(q*) + K q*, computed so that a C twin evaluating the same kernels
    gets the same F, G, u* bit for bit (docs/numerics.md): sums in index order, then the damped
    inverse (sf_actuation_solve, ε = μ_max = 1e-12, exact for s_min ≥ 1e-12) of A, or of the
    normal equations AᵀA u = Aᵀv when A has fewer columns than rows (the affine pendulum)."""
    n, nu = model.nq, model.nu
    q_star = model._vec(q_star, n, "q_star")
    zero = np.zeros(n)
    t = model.terms(q_star, zero)
    u_star = static_input(np.asarray(t["A"], dtype=float), t["G"], t["K"], q_star)
    x0 = np.concatenate([q_star, zero])

    def f(x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return np.concatenate([x[n:], model.forward_dynamics(x[:n], x[n:], u)])

    F = np.empty((2 * n, 2 * n))
    for j in range(2 * n):
        d = eps * max(1.0, abs(x0[j]))
        xp, xm = x0.copy(), x0.copy()
        xp[j] += d
        xm[j] -= d
        F[:, j] = (f(xp, u_star) - f(xm, u_star)) / (2 * d)
    G = np.empty((2 * n, nu))
    for j in range(nu):
        d = eps * max(1.0, abs(u_star[j]))
        up, um = u_star.copy(), u_star.copy()
        up[j] += d
        um[j] -= d
        G[:, j] = (f(x0, up) - f(x0, um)) / (2 * d)
    return F, G, u_star


@functools.cache
def _u_star_solver() -> ActuationInverse:
    return ActuationInverse(eps=1e-12, mu_max=1e-12)


def _dot(a: list[float], b: list[float]) -> float:
    s = 0.0
    for x, y in zip(a, b, strict=True):
        s += x * y
    return s


def static_input(A: np.ndarray, G: np.ndarray, K: np.ndarray, q: np.ndarray) -> np.ndarray:
    """u* with A u* = G + K q (least squares when A is tall), every sum in index order."""
    Kl, ql = np.asarray(K, dtype=float).tolist(), np.asarray(q, dtype=float).tolist()
    v = [g + _dot(row, ql) for g, row in zip(np.asarray(G, dtype=float).tolist(), Kl, strict=True)]
    rows, cols = A.shape
    if rows == cols:
        return _u_star_solver().solve(A, np.array(v))[0]
    At = A.T.tolist()
    N = np.array([[_dot(ak, al) for al in At] for ak in At])
    return _u_star_solver().solve(N, np.array([_dot(ak, v) for ak in At]))[0]


class LQR(Controller):
    """h : sampling step [s] the design assumes; Q_q, Q_qd (nq,), R (nu,) weights; q_star the
    linearization point (default 0)."""

    def __init__(
        self,
        model: Model,
        h: float,
        Q_q: Any = 1.0,
        Q_qd: Any = 0.01,
        R: Any = 1.0,
        q_star: Any = None,
    ) -> None:
        super().__init__(model)
        if not (np.isfinite(h) and h > 0):
            raise ParameterError(f"LQR: h must be > 0 s, got {h!r}.")
        n = self.nq
        self.h = float(h)
        self.q_star = model._vec(q_star, n, "q_star")
        F, G, self.u_star = linearize(model, self.q_star)
        Q = np.diag(np.concatenate([_diag(Q_q, n, "Q_q"), _diag(Q_qd, n, "Q_qd", allow_zero=True)]))
        Rm = np.diag(_diag(R, self.nu, "R"))
        self.K = self._design(F, G, Q, Rm)

    def _design(self, F: np.ndarray, G: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
        """The discrete LQR gain of ẋ = F x + G u sampled with zero-order hold at h."""
        import control  # here, not at the top: PD+ and computed torque run without python-control (FMUs)

        nx, nu = G.shape
        sysd = control.c2d(control.ss(F, G, np.eye(nx), np.zeros((nx, nu))), self.h, "zoh")
        K, _, _ = control.dlqr(sysd.A, sysd.B, Q, R)
        return np.asarray(K)

    def output(self, q: Any, qd: Any, q_d: Any, qd_d: Any, qdd_d: Any) -> ControllerOutput:
        q, qd, q_d, qd_d, qdd_d = self._inputs(q, qd, q_d, qd_d, qdd_d)
        dx = np.concatenate([q - q_d, qd - qd_d])
        return ControllerOutput(self.u_star - self.K @ dx, q_d - q, qd_d - qd, False)
