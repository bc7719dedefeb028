"""The LQR the FMUs run: numpy/scipy only (no python-control).

* :class:`ScipyLQR` — :class:`~softfmu.control.LQR` with the same design done by scipy (ZOH
  discretization by the matrix exponential, ``scipy.linalg.solve_discrete_are``) instead of
  python-control's ``c2d``/``dlqr``; the control law is the library's.  The gains equal
  python-control's (tests/test_fmus.py).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.linalg

from ..control.baselines import LQR, linearize
from ..control.slotine_li import Controller, _diag
from ..errors import ParameterError
from ..models.base import Model


def dlqr_gain(F: np.ndarray, G: np.ndarray, h: float, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """K of u = −K x minimizing Σ xᵀQx + uᵀRu for ẋ = F x + G u sampled with zero-order hold at h."""
    nx, nu = G.shape
    M = np.zeros((nx + nu, nx + nu))
    M[:nx, :nx], M[:nx, nx:] = F * h, G * h
    E = scipy.linalg.expm(M)
    Ad, Bd = E[:nx, :nx], E[:nx, nx:]
    P = scipy.linalg.solve_discrete_are(Ad, Bd, Q, R)
    return np.asarray(np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad))


class ScipyLQR(LQR):
    """:class:`~softfmu.control.LQR` (same arguments, same law), designed with scipy."""

    def __init__(
        self,
        model: Model,
        h: float,
        Q_q: Any = 1.0,
        Q_qd: Any = 0.01,
        R: Any = 1.0,
        q_star: Any = None,
    ) -> None:
        Controller.__init__(self, model)
        if not (np.isfinite(h) and h > 0):
            raise ParameterError(f"LQR: h must be > 0 s, got {h!r}")
        n = self.nq
        self.h = float(h)
        self.q_star = model._vec(q_star, n, "q_star")
        F, G, self.u_star = linearize(model, self.q_star)
        Q = np.diag(np.concatenate([_diag(Q_q, n, "Q_q"), _diag(Q_qd, n, "Q_qd", allow_zero=True)]))
        Rm = np.diag(_diag(R, self.nu, "R"))
        self.K = dlqr_gain(F, G, self.h, Q, Rm)
