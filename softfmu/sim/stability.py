"""Stability of the sampled loop at an operating point (docs/model.md §3: it decides h and gains).

The plant is linearized at x* = (q*, 0) with the static input u* and discretized with a
zero-order hold at h (python-control's ``c2d``); the controller's one-step map
(y, z) → (τ, z⁺) — y the measured q, q̇ of the coordinates it sees, z its internal state
(π̂ for Slotine–Li) — is linearized at (y*, z*) with the reference held at q*.  The loop is
closed as the co-simulation closes it (:mod:`.closed_loop`): with ``jacobi`` the plant uses
the controller's previous output (the delay adds nu states), with ``gauss-seidel`` the new one.

An adaptive law has neutral directions: π̂ components the loop does not excite give
eigenvalues exactly 1 (π̂ drifts there without harm).  They are counted in ``n_neutral`` and
left out of the spectral radius ``rho``; the loop is stable when ``rho < 1``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import control
import numpy as np

from ..control.baselines import linearize
from ..control.slotine_li import Controller
from ..errors import ParameterError
from ..models.base import Model
from .closed_loop import SCHEMES

_NEUTRAL_TOL = 1e-7


@dataclass(frozen=True)
class LoopStability:
    h: float
    rho: float  # spectral radius without the neutral eigenvalues
    n_neutral: int
    eigenvalues: np.ndarray
    equilibrium_residual: float  # |τ(x*) − u*|: is x* an equilibrium of the loop?

    @property
    def stable(self) -> bool:
        return self.rho < 1.0


def _controller_map(
    controller: Controller, q_star: np.ndarray, z_star: np.ndarray, h: float, eps: float = 1e-6
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """τ*, ∂τ/∂y, ∂τ/∂z, ∂z⁺/∂y, ∂z⁺/∂z by central differences (state restored after)."""
    nc = controller.nq
    saved = controller.state
    zero = np.zeros(nc)

    def f(y: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        controller.set_state(z)
        out = controller.step(y[:nc], y[nc:], q_star, zero, zero, h)
        return out.tau, controller.state

    y0 = np.concatenate([q_star, zero])
    tau0, _ = f(y0, z_star)
    cols_t, cols_z = [], []
    for v0, which in ((y0, "y"), (z_star, "z")):
        Tt, Tz = [], []
        for j in range(v0.size):
            d = eps * max(1.0, abs(v0[j]))
            vp, vm = v0.copy(), v0.copy()
            vp[j] += d
            vm[j] -= d
            args_p = (vp, z_star) if which == "y" else (y0, vp)
            args_m = (vm, z_star) if which == "y" else (y0, vm)
            tp, zp = f(*args_p)
            tm, zm = f(*args_m)
            Tt.append((tp - tm) / (2 * d))
            Tz.append((zp - zm) / (2 * d))
        nt, nz = tau0.size, z_star.size
        cols_t.append(np.array(Tt).T if Tt else np.zeros((nt, 0)))
        cols_z.append(np.array(Tz).T if Tz else np.zeros((nz, 0)))
    controller.set_state(saved)
    return tau0, cols_t[0], cols_t[1], cols_z[0], cols_z[1]


def loop_stability(
    plant_model: Model,
    controller: Controller,
    h: float,
    q_star: Any = None,
    z_star: Any = None,
    scheme: str = "jacobi",
) -> LoopStability:
    """The sampled loop's eigenvalues at q* (default 0) with the controller state z*
    (default: its current state)."""
    if scheme not in SCHEMES:
        raise ParameterError(f"Scheme must be one of {SCHEMES}, got {scheme!r}.")
    if not (math.isfinite(h) and h > 0):
        raise ParameterError(f"h must be > 0 s, got {h!r}.")
    n, nc, nu = plant_model.nq, controller.nq, plant_model.nu
    q_star = plant_model._vec(q_star, n, "q_star")
    z = controller.state if z_star is None else np.asarray(z_star, dtype=float).reshape(-1)
    F, G, u_star = linearize(plant_model, q_star)
    sysd = control.c2d(control.ss(F, G, np.eye(2 * n), np.zeros((2 * n, nu))), h, "zoh")
    Phi, Gam = np.asarray(sysd.A), np.asarray(sysd.B)
    tau0, Ty, Tz, Zy, Zz = _controller_map(controller, q_star[:nc], z, h)
    Cy = np.zeros((2 * nc, 2 * n))
    Cy[:nc, :nc] = np.eye(nc)
    Cy[nc:, n : n + nc] = np.eye(nc)
    nz = z.size
    if scheme == "gauss-seidel":
        M = np.block([[Phi + Gam @ Ty @ Cy, Gam @ Tz], [Zy @ Cy, Zz]])
    else:
        M = np.block(
            [
                [Phi, np.zeros((2 * n, nz)), Gam],
                [Zy @ Cy, Zz, np.zeros((nz, nu))],
                [Ty @ Cy, Tz, np.zeros((nu, nu))],
            ]
        )
    lam = np.linalg.eigvals(M)
    neutral = np.abs(np.abs(lam) - 1.0) < _NEUTRAL_TOL
    # only the π̂ block can be neutral: more neutral eigenvalues than π̂ entries is instability
    n_neutral = min(int(neutral.sum()), nz)
    mags = np.sort(np.abs(lam))[::-1]
    rest = np.abs(lam[~neutral]) if neutral.sum() <= nz else mags
    rho = float(rest.max()) if rest.size else 0.0
    return LoopStability(h, rho, n_neutral, lam, float(np.abs(tau0 - u_star).max()))


def max_stable_step(
    plant_model: Model,
    controller: Controller,
    h_lo: float = 1e-5,
    h_hi: float = 1.0,
    scheme: str = "jacobi",
    q_star: Any = None,
    z_star: Any = None,
    n_grid: int = 41,
) -> float:
    """The largest h on a log grid in [h_lo, h_hi] below which every grid point is stable,
    refined by bisection (0.0 if h_lo is already unstable)."""
    grid = np.geomspace(h_lo, h_hi, n_grid)

    def ok(h: float) -> bool:
        return loop_stability(plant_model, controller, h, q_star, z_star, scheme).stable

    if not ok(grid[0]):
        return 0.0
    lo = grid[0]
    for h in grid[1:]:
        if not ok(h):
            hi = h
            break
        lo = h
    else:
        return float(grid[-1])
    for _ in range(12):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return float(lo)
