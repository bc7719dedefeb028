"""The monolithic closed loop: plant, sampled controller and reference, exchanged exactly as
the co-simulation master exchanges them (so an FMU run can be compared with it sample by
sample).

Communication points t_k = t0 + k h (integer k).  At t_k the outputs of every component are
known: the plant's measured q, q̇ (noise sample k), the reference at t_k and the controller's
τ, π̂, e.  Then every component steps over [t_k, t_{k+1}]:

* ``jacobi`` (the default, what libcosim and ECOS do): every component reads the outputs at
  t_k.  The controller computes τ from the plant's output at t_k during its step, so its new
  τ is an output at t_{k+1}; the plant meanwhile uses the controller's output at t_k.  The
  loop therefore has one sample of computational delay (τ at t_0 is 0).
* ``gauss-seidel``: the controller steps first, from the plant's and the reference's outputs
  at t_k, and the plant then uses the τ it has just computed — no delay.  (In a master this is
  the order controller, plant, reference: the reference's output at t_k is the one it produced
  in the previous step, so it may step last.)

Recorded rows are the outputs at t_k (co-simulation semantics: ``controller.tau`` at row k
is the controller's output at t_k).  The controller sees the plant's first ``nq_c``
coordinates (the pendulum controller acts on θ0 of the affine plant).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..control.reference import Reference
from ..control.slotine_li import Controller
from ..errors import ParameterError, StateError
from ..fileio import atomic_path
from .plant import Plant

SCHEMES = ("jacobi", "gauss-seidel")


@dataclass
class ClosedLoopResult:
    """t (N+1,); signals["component.variable"] (N+1, size); status "ok" or "diverged"."""

    t: np.ndarray
    signals: dict[str, np.ndarray]
    status: str = "ok"
    message: str = ""
    info: dict[str, object] = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.signals[name]

    def columns(self) -> list[str]:
        """CSV column names: ``time`` then ``component.variable[k]`` (1-based)."""
        cols = ["time"]
        for name, v in self.signals.items():
            comp, var = name.split(".", 1)
            cols += [f"{comp}.{var}[{k + 1}]" for k in range(v.shape[1])]
        return cols

    def table(self) -> np.ndarray:
        return np.column_stack([self.t, *self.signals.values()])

    def to_csv(self, path: str | Path) -> Path:
        """Write atomically (a temporary file renamed into place)."""
        path = Path(path)
        with atomic_path(path) as tmp, tmp.open("w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(self.columns())
            w.writerows(self.table().tolist())
        return path


def signal_buffers(rows: int, n: int, nc: int, nu: int, npi: int) -> dict[str, np.ndarray]:
    """The recorded signals of a closed-loop run, NaN until written: (rows, width) each, for n
    plant coordinates, nc controlled ones, nu inputs and npi estimates."""
    width = {
        "plant.q": n,
        "plant.qd": n,
        "plant.q_true": n,
        "plant.qd_true": n,
        "reference.q_d": nc,
        "reference.qd_d": nc,
        "reference.qdd_d": nc,
        "controller.tau": nu,
        "controller.pi_hat": npi,
        "controller.e": nc,
    }
    return {name: np.full((rows, k), np.nan) for name, k in width.items()}


def simulate(
    plant: Plant,
    controller: Controller,
    reference: Reference,
    h: float,
    t_end: float,
    scheme: str = "jacobi",
    progress: Callable[[float], None] | None = None,
    record_every: int = 1,
) -> ClosedLoopResult:
    """Run the loop from the plant's current time for round(t_end/h) steps of h, recording the
    outputs at every ``record_every``-th communication point (and the last)."""
    if scheme not in SCHEMES:
        raise ParameterError(f"Scheme must be one of {SCHEMES}, got {scheme!r}.")
    if not (math.isfinite(h) and h > 0):
        raise ParameterError(f"Step size h must be > 0 s, got {h!r}.")
    n_steps = int(round(t_end / h))
    if n_steps < 1:
        raise ParameterError(f"Stop time must be at least one step h = {h:g} s, got {t_end!r}.")
    if int(record_every) != record_every or record_every < 1:
        raise ParameterError(f"record_every must be a positive integer, got {record_every!r}.")
    every = int(record_every)
    nc = controller.nq
    if reference.n != nc:
        raise ParameterError(f"Reference has {reference.n} channels, the controller {nc} coordinates.")
    if nc > plant.nq or controller.nu != plant.model.nu:
        raise ParameterError(
            f"Controller ({nc} coordinates, {controller.nu} inputs) does not fit the plant "
            f"({plant.nq} coordinates, {plant.model.nu} inputs)."
        )
    t0 = plant.t
    rows = np.unique(np.r_[np.arange(0, n_steps + 1, every), n_steps])  # recorded steps
    N1 = rows.size
    n, nu, npi = plant.nq, controller.nu, controller.n_pi
    sig = signal_buffers(N1, n, nc, nu, npi)
    tau_out = np.zeros(nu)  # the controller's outputs before its first step
    e_out = np.zeros(nc)
    status, message, k_last = "ok", "", N1 - 1
    row = 0
    for k in range(n_steps + 1):
        t = t0 + k * h
        r = reference.sample(t)
        if k == rows[row]:
            sig["plant.q"][row], sig["plant.qd"][row] = plant.q, plant.qd
            sig["plant.q_true"][row], sig["plant.qd_true"][row] = plant.q_true, plant.qd_true
            sig["reference.q_d"][row], sig["reference.qd_d"][row], sig["reference.qdd_d"][row] = r
            sig["controller.tau"][row], sig["controller.pi_hat"][row], sig["controller.e"][row] = (
                tau_out,
                controller.pi_hat,
                e_out,
            )
            row += 1
        if k == n_steps:
            break
        try:
            out = controller.step(plant.q[:nc], plant.qd[:nc], *r, h)
            plant.step(h, out.tau if scheme == "gauss-seidel" else tau_out)
        except StateError as exc:
            status, message, k_last = "diverged", f"t = {t:.6g} s: {exc}", row - 1
            break
        tau_out, e_out = out.tau, out.e
        plant.t = t0 + (k + 1) * h  # integer step counter: no accumulated rounding
        if progress is not None:
            progress((k + 1) / n_steps)
    t_grid = t0 + h * rows
    if status != "ok":
        t_grid = t_grid[: k_last + 1]
        sig = {key: v[: k_last + 1] for key, v in sig.items()}
    return ClosedLoopResult(t_grid, sig, status, message, {"h": h, "scheme": scheme, "record_every": every})


@dataclass(frozen=True)
class Metrics:
    """rms_e : RMS of q_d − q_true over [t_transient, t_dist) (the whole tail without a
    disturbance) [rad or m]; rms_e_dist : over [t_dist + t_recover, end]; e_dist_peak : max
    |e| after t_dist; pi_hat_max : max ‖π̂‖; tau_peak : max |τ|; diverged.
    The paper's Fig. 5 metric, the total error ‖e(t)‖₂ (:func:`error_norm`): e_norm its mean
    over the first window, e_norm_dist over the second, e_norm_end its value at the last
    sample.  (‖e‖₂ = √nc × the per-sample RMS over the nc channels.)"""

    rms_e: float
    rms_e_dist: float
    e_dist_peak: float
    pi_hat_max: float
    tau_peak: float
    diverged: bool
    e_norm: float = math.nan
    e_norm_dist: float = math.nan
    e_norm_end: float = math.nan

    def as_dict(self) -> dict[str, float | bool]:
        return dict(self.__dict__)


def tracking_error(res: ClosedLoopResult) -> np.ndarray:
    """e = q_d − q_true on the controlled coordinates, (N+1, nc)."""
    nc = res["reference.q_d"].shape[1]
    return np.asarray(res["reference.q_d"] - res["plant.q_true"][:, :nc])


def error_norm(res: ClosedLoopResult) -> np.ndarray:
    """The paper's Fig. 5 signal: ‖e(t)‖₂ over the controlled coordinates at every sample."""
    return np.asarray(np.linalg.norm(tracking_error(res), axis=1))


def metrics(
    res: ClosedLoopResult, t_transient: float, t_dist: float = math.inf, t_recover: float = 0.0
) -> Metrics:
    t = res.t
    e = tracking_error(res)
    en = np.sqrt(np.mean(e**2, axis=1))  # RMS over channels at each sample
    e2 = error_norm(res)

    def rms(mask: np.ndarray) -> float:
        return float(np.sqrt(np.mean(en[mask] ** 2))) if mask.any() else math.nan

    pre = (t >= t_transient) & (t < t_dist)
    post = t >= t_dist + t_recover
    after = t >= t_dist
    pi = res["controller.pi_hat"]
    return Metrics(
        rms_e=rms(pre),
        rms_e_dist=rms(post),
        e_dist_peak=float(np.abs(e[after]).max()) if after.any() else math.nan,
        pi_hat_max=float(np.linalg.norm(pi, axis=1).max()) if pi.shape[1] else 0.0,
        tau_peak=float(np.nanmax(np.abs(res["controller.tau"]))),
        diverged=res.status != "ok",
        e_norm=float(e2[pre].mean()) if pre.any() else math.nan,
        e_norm_dist=float(e2[post].mean()) if post.any() else math.nan,
        e_norm_end=float(e2[-1]),
    )
