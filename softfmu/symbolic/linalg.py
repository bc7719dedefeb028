"""Dense Cholesky factorisation and solves written out in SX, compiled with the model."""

from __future__ import annotations

import casadi as ca

SX = ca.SX


def chol_factor(A: SX) -> list[list[SX]]:
    """Lower-triangular L with A = L Lᵀ (NaN entries if A is not positive definite)."""
    n = A.shape[0]
    L = [[SX(0)] * n for _ in range(n)]
    for j in range(n):
        s = A[j, j] - sum((L[j][k] ** 2 for k in range(j)), SX(0))
        L[j][j] = ca.sqrt(s)
        for i in range(j + 1, n):
            L[i][j] = (A[i, j] - sum((L[i][k] * L[j][k] for k in range(j)), SX(0))) / L[j][j]
    return L


def chol_solve_factored(L: list[list[SX]], b: SX) -> SX:
    n = len(L)
    y = [SX(0)] * n
    for i in range(n):
        y[i] = (b[i] - sum((L[i][k] * y[k] for k in range(i)), SX(0))) / L[i][i]
    x = [SX(0)] * n
    for i in reversed(range(n)):
        x[i] = (y[i] - sum((L[k][i] * x[k] for k in range(i + 1, n)), SX(0))) / L[i][i]
    return ca.vertcat(*x)


def chol_solve(A: SX, b: SX) -> SX:
    """x with A x = b for symmetric positive definite A."""
    return chol_solve_factored(chol_factor(A), b)
