"""Solving A(q) τ = v for τ, defined also where A(q) is singular.

A(q) of the 3D robot loses rank where det A_i = sinc² Δ_i = 0 (a segment bent by Δ_i → π),
and it is badly conditioned on the way there.  The controller uses a
damped inverse (Nakamura's singularity-robust inverse) that equals A⁻¹ exactly while the
smallest singular value s_min ≥ ε and blends in damping below it:

    τ = V diag(s_i / (s_i² + μ_i²)) Uᵀ v,   μ_i² = μ_max² (1 − (s_i/ε)²) for s_i < ε, else 0,

applied only to the singular values below ε (the well-conditioned directions keep the exact
inverse), so τ is continuous in q, finite at the singularity (the singular direction gets no
effort) and bounded near it: with the default μ_max = ε a direction's gain is s_i/ε², rising
linearly from 0 at the singularity to the exact 1/s_i at s_i = ε.  ``singular`` reports
that the damping was active.

The algorithm is one C source, ``softfmu/runtime/actuation.c`` (``sf_actuation_solve``), shared
with the native FMUs; :meth:`ActuationInverse.solve` calls it through the runtime library
(:func:`softfmu.runtime.driver.shared`) when that loads, and otherwise runs
:meth:`ActuationInverse.solve_numpy`, the same algorithm on LAPACK (the reference of the tests:
the two agree to ~1e-13 relative, tests/test_actuation.py).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.linalg.lapack import dgesv

from ..errors import ParameterError, StateError
from ..runtime import driver


class ActuationInverse:
    """eps : the singular-value threshold below which damping starts (A's scale is 1)
    mu_max : the damping at s_min = 0
    """

    def __init__(self, eps: float = 1e-2, mu_max: float = 1e-2) -> None:
        if not (np.isfinite(eps) and eps > 0):
            raise ParameterError(f"Actuation inverse: eps must be > 0, got {eps!r}.")
        if not (np.isfinite(mu_max) and mu_max > 0):
            raise ParameterError(f"Actuation inverse: mu_max must be > 0, got {mu_max!r}.")
        self.eps, self.mu_max = float(eps), float(mu_max)
        lib = driver.shared()
        self._lib: Any = lib if lib is not None and hasattr(lib, "sf_actuation_solve") else None
        self._c: Any = None if self._lib is None else self._lib.sf_actuation_solve
        self._buffers: dict[int, tuple[Any, ...]] = {}

    @property
    def native(self) -> bool:
        """True when :meth:`solve` runs the C code."""
        return self._c is not None

    def solve(self, A: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, bool]:
        """(τ, singular) with A τ = v where A is well conditioned; StateError for a non-finite
        entry of A or v."""
        if self._c is None:
            return self.solve_numpy(A, v)
        n = A.shape[0]
        bufs = self._buffers.get(n)
        if bufs is None:
            arrays = (np.empty((n, n)), np.empty(n), np.empty(n), np.empty(self._lib.sf_actuation_work(n)))
            bufs = self._buffers[n] = (*arrays, *(x.ctypes.data for x in arrays))
        a, b, tau, _, pa, pb, ptau, pwork = bufs
        a[...] = A
        b[...] = v
        rc = self._c(n, pa, pb, self.eps, self.mu_max, ptau, pwork)
        if rc < 0:
            raise _non_finite(A, v)
        return tau.copy(), rc == 1

    def solve_numpy(self, A: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, bool]:
        """:meth:`solve` in numpy/LAPACK (the fallback without the C library, and the tests'
        reference)."""
        if not (np.isfinite(A).all() and np.isfinite(v).all()):
            raise _non_finite(A, v)
        if A.shape[0] == 1:
            a = float(A[0, 0])
            if abs(a) >= self.eps:
                return v / a, False
            mu2 = self.mu_max**2 * (1 - (a / self.eps) ** 2)
            return v * a / (a * a + mu2), True
        # fast path: s_min ≥ |det A| / (‖A‖_F² / (n−1))^((n−1)/2) (AM–GM on s_1 ⋯ s_{n−1});
        # LAPACK's dgesv gives the solution and, from its LU factors, |det A| in one call
        n = A.shape[0]
        lu, _, x, info = dgesv(A, v)
        if info == 0:
            det = abs(math.prod(lu.diagonal().tolist()))
            fro2 = float(np.vdot(A, A))
            if det / (fro2 / (n - 1)) ** ((n - 1) / 2) >= self.eps:
                return x, False
        U, s, Vt = np.linalg.svd(A)
        if s[-1] >= self.eps:
            return Vt.T @ ((U.T @ v) / s), False
        damping = self.mu_max**2 * np.clip(1 - (s / self.eps) ** 2, 0.0, None)
        return Vt.T @ ((U.T @ v) * s / (s * s + damping)), True


def _non_finite(A: np.ndarray, v: np.ndarray) -> StateError:
    what = "A" if not np.isfinite(A).all() else "v"
    return StateError(f"Actuation inverse: {what} has a non-finite entry.")
