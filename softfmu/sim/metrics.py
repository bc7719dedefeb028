"""The metrics of a closed-loop run, library or co-simulation alike (:func:`metrics`): RMS
tracking error over the paper's windows, ‖e‖₂, peaks of τ and π̂.

Only numpy: the process of a campaign's FMU run imports this alone (not the controllers, hence
not scipy: half a second per run of the native FMUs).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np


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


def tracking_error(res: Any) -> np.ndarray:
    """e = q_d − q_true on the controlled coordinates, (N+1, nc)."""
    nc = res["reference.q_d"].shape[1]
    return np.asarray(res["reference.q_d"] - res["plant.q_true"][:, :nc])


def error_norm(res: Any) -> np.ndarray:
    """The paper's Fig. 5 signal: ‖e(t)‖₂ over the controlled coordinates at every sample."""
    return np.asarray(np.linalg.norm(tracking_error(res), axis=1))


def blocks(res: Any, names: Sequence[str]) -> Iterator[tuple[np.ndarray, dict[str, np.ndarray]]]:
    """(t, {name: values}) of a result in bounded blocks (:meth:`ClosedLoopResult.blocks`,
    :meth:`softfmu.cosim.CosimResult.blocks`); any other result in one block."""
    if hasattr(res, "blocks"):
        yield from res.blocks(names)
    else:
        yield np.asarray(res.t), {n: np.asarray(res[n]) for n in names}


def metrics(res: Any, t_transient: float, t_dist: float = math.inf, t_recover: float = 0.0) -> Metrics:
    """The metrics of a result, read in blocks (a long run's rows on disk are never all in
    memory); a run of up to BLOCK_ROWS samples gives exactly the values of the whole arrays."""
    names = ["reference.q_d", "plant.q_true", "controller.tau"]
    has_pi = "controller.pi_hat" in res
    if has_pi:
        names.append("controller.pi_hat")
    sq = {"pre": [0.0, 0], "post": [0.0, 0]}  # sum of en², count
    norm = {"pre": [0.0, 0], "post": [0.0, 0]}  # sum of ‖e‖₂, count
    peak = tau_peak = pi_max = -math.inf
    any_after, e_end, tau_seen = False, math.nan, False
    for t, v in blocks(res, names):
        if not len(t):
            continue
        q_d = v["reference.q_d"]
        e = q_d - v["plant.q_true"][:, : q_d.shape[1]]
        en = np.sqrt(np.mean(e**2, axis=1))  # RMS over channels at each sample
        e2 = np.linalg.norm(e, axis=1)  # the paper's ‖e(t)‖₂
        for key, mask in (("pre", (t >= t_transient) & (t < t_dist)), ("post", t >= t_dist + t_recover)):
            if mask.any():
                sq[key][0] += float(np.sum(en[mask] ** 2))
                sq[key][1] += int(mask.sum())
                norm[key][0] += float(np.sum(e2[mask]))
                norm[key][1] += int(mask.sum())
        after = t >= t_dist
        if after.any():
            any_after = True
            peak = max(peak, float(np.abs(e[after]).max()))
        tau = np.abs(v["controller.tau"])
        if tau.size and not np.isnan(tau).all():
            tau_seen = True
            tau_peak = max(tau_peak, float(np.nanmax(tau)))
        if has_pi and v["controller.pi_hat"].shape[1]:
            pi_max = max(pi_max, float(np.linalg.norm(v["controller.pi_hat"], axis=1).max()))
        e_end = float(e2[-1])

    def mean(acc: list[Any], root: bool = False) -> float:
        if not acc[1]:
            return math.nan
        m = acc[0] / acc[1]
        return float(np.sqrt(m)) if root else float(m)

    return Metrics(
        rms_e=mean(sq["pre"], root=True),
        rms_e_dist=mean(sq["post"], root=True),
        e_dist_peak=peak if any_after else math.nan,
        pi_hat_max=pi_max if pi_max > -math.inf else 0.0,
        tau_peak=tau_peak if tau_seen else math.nan,
        diverged=res.status != "ok",
        e_norm=mean(norm["pre"]),
        e_norm_dist=mean(norm["post"]),
        e_norm_end=e_end,
    )
