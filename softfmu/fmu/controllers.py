"""The LQR the FMUs run: numpy/scipy only (no python-control).

* :class:`ScipyLQR` — :class:`~softfmu.control.LQR` with the same design done by scipy (ZOH
  discretization by the matrix exponential, ``scipy.linalg.solve_discrete_are``) instead of
  python-control's ``c2d``/``dlqr``; the control law is the library's.  The gains equal
  python-control's (tests/test_fmus.py).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from ..control.baselines import LQR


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

    def _design(self, F: np.ndarray, G: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
        return dlqr_gain(F, G, self.h, Q, R)
