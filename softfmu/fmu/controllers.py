"""The LQR the FMUs run: numpy/scipy only (no python-control).

* :class:`ScipyLQR` — :class:`~softfmu.control.LQR` with the design done without
  python-control: by the C gain ``sf_dlqr_gain`` (``softfmu/runtime/lqr.c``, the one the
  native FMUs compile) when the runtime library loads, else by scipy (ZOH discretization by the
  matrix exponential, ``scipy.linalg.solve_discrete_are``).  The control law is the library's.
  Both designs equal python-control's (tests/test_lqr.py, tests/test_fmus.py).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from ..control.baselines import LQR
from ..errors import ParameterError
from ..runtime import driver

#: sf_dlqr_gain's return codes
_FAILURES = {
    1: "invalid input (sizes, h or a non-finite entry)",
    2: "a singular matrix (Padé denominator, R, the doubling's I + G H or R + BdᵀP Bd)",
    3: "the doubling did not converge to a stabilizing solution",
}


def dlqr_gain(F: np.ndarray, G: np.ndarray, h: float, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """K of u = −K x minimizing Σ xᵀQx + uᵀRu for ẋ = F x + G u sampled with zero-order hold at h."""
    nx, nu = G.shape
    M = np.zeros((nx + nu, nx + nu))
    M[:nx, :nx], M[:nx, nx:] = F * h, G * h
    E = scipy.linalg.expm(M)
    Ad, Bd = E[:nx, :nx], E[:nx, nx:]
    P = scipy.linalg.solve_discrete_are(Ad, Bd, Q, R)
    return np.asarray(np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad))


def dlqr_gain_c(F: np.ndarray, G: np.ndarray, h: float, Q: np.ndarray, R: np.ndarray) -> np.ndarray | None:
    """:func:`dlqr_gain` computed by ``sf_dlqr_gain`` (lqr.c); None without the runtime
    library.  A failed design raises ParameterError with the reason."""
    lib = driver.shared()
    if lib is None or not hasattr(lib, "sf_dlqr_gain"):
        return None
    nx, nu = G.shape
    mats = [np.ascontiguousarray(m, dtype=float) for m in (F, G, Q, R)]
    K = np.empty((nu, nx))
    work = np.empty(max(lib.sf_dlqr_work(nx, nu), 1))
    Fc, Gc, Qc, Rc = mats
    rc = lib.sf_dlqr_gain(
        nx, nu, Fc.ctypes.data, Gc.ctypes.data, float(h), Qc.ctypes.data, Rc.ctypes.data,
        K.ctypes.data, work.ctypes.data,
    )  # fmt: skip
    if rc != 0:
        raise ParameterError(f"LQR: no gain for this design: {_FAILURES.get(rc, f'code {rc}')}.")
    return K


class ScipyLQR(LQR):
    """:class:`~softfmu.control.LQR` (same arguments, same law), designed by lqr.c when the
    runtime library loads, else by scipy."""

    def _design(self, F: np.ndarray, G: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
        K = dlqr_gain_c(F, G, self.h, Q, R)
        return dlqr_gain(F, G, self.h, Q, R) if K is None else K
