"""Tableau of the Rosenbrock–W method ROS34PW2 (Rang & Angermann, BIT 45, 2005).

Four stages, order 3 for *any* matrix W in place of the Jacobian (a W-method), embedded order
2, L-stable, stiffly accurate.  Hairer–Wanner form:

    (I − hγ W) k_i = h f(y + Σ_j α_ij k_j) + h W Σ_j γ_ij k_j,   y_new = y + Σ b_i k_i

Implemented in the equivalent form that needs no product with W (Hairer & Wanner IV.7.25):

    (I/(hγ) − W) u_i = f(y + Σ_j A_ij u_j) + Σ_j (C_ij / h) u_j
    y_new = y + Σ m_i u_i,   y_err = Σ (m_i − m̂_i) u_i

with A = α Γ⁻¹, C = diag(Γ)⁻¹ − Γ⁻¹, m = bᵀ Γ⁻¹, m̂ = b̂ᵀ Γ⁻¹.  The order for arbitrary W and
L-stability are checked in tests/test_integrator.py.
"""

from __future__ import annotations

import numpy as np

GAMMA = 0.435866521508459
STAGES = 4
ORDER = 3

_alpha = np.zeros((4, 4))
_alpha[1, 0] = 0.87173304301691801
_alpha[2, 0] = 0.84457060015369423
_alpha[2, 1] = -0.11299064236484185
_alpha[3, 2] = 1.0
_Gamma = np.diag([GAMMA] * 4)
_Gamma[1, 0] = -0.87173304301691801
_Gamma[2, 0] = -0.90338057013044082
_Gamma[2, 1] = 0.054180672388095326
_Gamma[3, 0] = 0.24212380706095346
_Gamma[3, 1] = -1.2232505839045147
_Gamma[3, 2] = 0.54526025533510214
_b = np.array([0.24212380706095346, -1.2232505839045147, 1.5452602553351020, 0.43586652150845900])
_bhat = np.array([0.37810903145819369, -0.096042292212423178, 0.5, 0.2179332607542295])

_Gi = np.linalg.inv(_Gamma)
A: tuple[tuple[float, ...], ...] = tuple(
    tuple(float(v) for v in row[:i]) for i, row in enumerate(_alpha @ _Gi)
)
C: tuple[tuple[float, ...], ...] = tuple(
    tuple(float(v) for v in row[:i]) for i, row in enumerate(np.diag(1 / np.diag(_Gamma)) - _Gi)
)
M: tuple[float, ...] = tuple(float(v) for v in _b @ _Gi)
E: tuple[float, ...] = tuple(float(v) for v in (_b - _bhat) @ _Gi)
