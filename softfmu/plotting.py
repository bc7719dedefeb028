"""Figures of trajectories and robot shapes (PNG, headless)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def plot_trajectories(
    t: np.ndarray, series: dict[str, np.ndarray], path: Path, title: str = "", ylabels: Sequence[str] = ()
) -> Path:
    """One panel per entry of ``series`` ((len(t), k) arrays), all over t."""
    fig, axes = plt.subplots(len(series), 1, figsize=(8, 2.6 * len(series)), sharex=True, squeeze=False)
    for i, (ax, (name, y)) in enumerate(zip(axes[:, 0], series.items(), strict=True)):
        ax.plot(t, y, lw=1)
        ax.set_ylabel(ylabels[i] if i < len(ylabels) else name)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("t [s]")
    if title:
        fig.suptitle(title)
    return _save(fig, path)


def plot_shapes_3d(
    shapes: Sequence[np.ndarray],
    times: Sequence[float],
    path: Path,
    title: str = "",
    gravity_down_z: bool = False,
) -> Path:
    """Backbone curves ((k, 3) arrays) at several instants, coloured by time.
    ``gravity_down_z`` draws the base-frame +z axis pointing down (a hanging robot)."""
    fig = plt.figure(figsize=(6, 6))
    ax = fig.add_subplot(projection="3d")
    cmap = plt.get_cmap("viridis")
    for i, (pts, t) in enumerate(zip(shapes, times, strict=True)):
        c = cmap(i / max(1, len(shapes) - 1))
        ax.plot(
            pts[:, 0],
            pts[:, 1],
            pts[:, 2],
            color=c,
            lw=1.5,
            label=f"t = {t:.2f} s" if i % max(1, len(shapes) // 5) == 0 else None,
        )
    allp = np.vstack(shapes)
    span = (allp.max(0) - allp.min(0)).max() / 2
    mid = (allp.max(0) + allp.min(0)) / 2
    ax.set_xlim(mid[0] - span, mid[0] + span)
    ax.set_ylim(mid[1] - span, mid[1] + span)
    ax.set_zlim(mid[2] - span, mid[2] + span)
    if gravity_down_z:
        ax.invert_zaxis()
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend(loc="upper left", fontsize=8)
    if title:
        ax.set_title(title)
    return _save(fig, path)


def _save(fig: Any, path: Path) -> Path:
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_closed_loop(
    res: Any,
    path: Path,
    title: str = "",
    max_channels: int = 12,
    names: list[str] | None = None,
) -> Path:
    """Figs. 3–5 style: q (true) against q_d, the tracking error q_d − q, its total ‖e(t)‖₂
    (the paper's Fig. 5), π̂ and τ over time.  ``res`` is a
    :class:`softfmu.sim.closed_loop.ClosedLoopResult`; ``names`` the coordinates' names
    (default q[1], q[2], …)."""
    t = res.t
    q_d = res["reference.q_d"][:, :max_channels]
    nc = q_d.shape[1]
    q = res["plant.q_true"][:, :nc]
    names = list(names or [f"q[{j + 1}]" for j in range(nc)])[:nc]
    fig, axes = plt.subplots(5, 1, figsize=(9, 13), sharex=True)
    cmap = plt.get_cmap("tab20" if nc > 10 else "tab10")
    for j in range(nc):
        c = cmap(j % cmap.N)
        axes[0].plot(t, q[:, j], color=c, lw=1.0, label=names[j])
        axes[0].plot(t, q_d[:, j], color=c, lw=0.8, ls="--")
        axes[1].plot(t, q_d[:, j] - q[:, j], color=c, lw=0.8)
    axes[0].set_ylabel("q (solid), q_d (dashed)\n[rad or m]")
    axes[0].legend(ncol=6, fontsize=7, loc="upper right")
    axes[1].set_ylabel("e = q_d − q [rad or m]")
    e_all = res["reference.q_d"] - res["plant.q_true"][:, : res["reference.q_d"].shape[1]]
    axes[2].plot(t, np.linalg.norm(e_all, axis=1), "k", lw=0.8)
    axes[2].set_ylabel("‖e(t)‖₂ [rad or m]")
    pi = res["controller.pi_hat"]
    if pi.shape[1]:
        axes[3].plot(t, pi, lw=0.7)
        axes[3].plot(t, np.linalg.norm(pi, axis=1), "k", lw=1.5, label="‖π̂‖")
        axes[3].legend(fontsize=8, loc="upper left")
    axes[3].set_ylabel("π̂ (SI units of each product)")
    axes[4].plot(t, res["controller.tau"], lw=0.7)
    axes[4].set_ylabel("τ [N·m or N]")
    axes[4].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    return _save(fig, path)


def plot_shape_trace(model: Any, res: Any, path: Path, n_shapes: int = 9, title: str = "") -> Path:
    """The robot's backbone at n_shapes instants of a closed-loop run (3D or planar)."""
    idx = np.linspace(0, len(res.t) - 1, n_shapes).astype(int)
    shapes = [model.backbone(res["plant.q_true"][i]) for i in idx]
    times = [float(res.t[i]) for i in idx]
    if shapes[0].shape[1] == 3:
        hanging = bool(np.asarray(model.params.g)[2] > 0)
        return plot_shapes_3d(shapes, times, path, title=title, gravity_down_z=hanging)
    fig, ax = plt.subplots(figsize=(6, 6))
    cmap = plt.get_cmap("viridis")
    for i, (pts, tk) in enumerate(zip(shapes, times, strict=True)):
        ax.plot(pts[:, 0], pts[:, 1], color=cmap(i / max(1, n_shapes - 1)), lw=1.5, label=f"t = {tk:.1f} s")
        ax.plot(pts[-1, 0], pts[-1, 1], "o", color=cmap(i / max(1, n_shapes - 1)), ms=3)
    ax.plot(0, 0, "ks", ms=6)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    if title:
        ax.set_title(title)
    return _save(fig, path)


def plot_accuracy(study: dict[str, Any], path: Path, noise: float | None = None) -> Path:
    """Cost against accuracy of a tolerance study (:func:`softfmu.scenarios.accuracy.accuracy`):
    max |q − q_ref| over the run against substeps per step, each point labelled rtol/atol."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    pts = [p for p in study["points"] if np.isfinite(p.state_error) and p.state_error > 0]
    for p in pts:
        ax.loglog(p.substeps_per_step, p.state_error, "o", color="C0")
        ax.annotate(
            f"{p.rtol:g}/{p.atol:g}",
            (p.substeps_per_step, p.state_error),
            fontsize=7,
            xytext=(4, 3),
            textcoords="offset points",
        )
    if noise:
        ax.axhline(noise, color="C3", lw=0.8, ls="--", label=f"measurement noise {noise:g}")
        ax.legend(fontsize=8)
    from matplotlib.ticker import FormatStrFormatter

    ax.xaxis.set_major_formatter(FormatStrFormatter("%g"))
    ax.xaxis.set_minor_formatter(FormatStrFormatter("%g"))
    ax.set_xlabel("substeps per communication step")
    ax.set_ylabel("max |q_true − q_ref| over the run")
    r = study["reference"]
    ax.set_title(
        f"{study['scenario']} {' '.join(study['variants'])}: rtol/atol against rtol {r['rtol']:g}, "
        f"atol {r['atol']:g}",
        fontsize=9,
    )
    ax.grid(alpha=0.3, which="both")
    return _save(fig, path)


def plot_singularity(runs: dict[float, dict[str, Any]], path: Path, title: str = "") -> Path:
    """The straight-configuration crossing in both parameterizations (:func:`softfmu.models.
    classical.straight_crossing`), one colour per distance ε of the pass."""
    fig, axes = plt.subplots(3, 2, figsize=(11, 10), sharex=True)
    cmap = plt.get_cmap("viridis")
    for i, (eps, r) in enumerate(sorted(runs.items(), reverse=True)):
        c = cmap(i / max(1, len(runs) - 1))
        t, lab = r["t"], f"ε = {eps:g} rad"
        axes[0, 0].plot(t, r["q_d"][:, 0], color=c, lw=1.2, label=f"Δx_1, {lab}")
        axes[0, 0].plot(t, r["q_d"][:, 1], color=c, lw=1.0, ls="--", label=f"Δy_1, {lab}")
        axes[0, 1].plot(t, r["qc_d"][:, 0], color=c, lw=1.2, label=f"φ_1, {lab}")
        axes[0, 1].plot(t, r["qc_d"][:, 1], color=c, lw=1.0, ls="--", label=f"θ_1, {lab}")
        axes[1, 0].semilogy(t, np.abs(r["qcd_d"][:, 0]), color=c, lw=1.2, label=f"|φ̇_1,d|, {lab}")
        axes[1, 0].semilogy(t, np.abs(r["qcdd_d"][:, 0]), color=c, lw=1.0, ls="--", label=f"|φ̈_1,d|, {lab}")
        axes[1, 1].semilogy(t, r["condB_c"], color=c, lw=1.2, label=f"cond B_c, {lab}")
        axes[1, 1].semilogy(t, r["condB"], color=c, lw=1.0, ls=":", label=f"cond B, {lab}")
        axes[2, 0].semilogy(t, np.abs(r["detA_c"]), color=c, lw=1.2, label=f"|det A_c,1|, {lab}")
        axes[2, 0].semilogy(t, np.abs(r["detA"]), color=c, lw=1.0, ls=":", label=f"|det A_1|, {lab}")
        axes[2, 1].semilogy(t, np.abs(r["tau_c"]).max(axis=1), color=c, lw=1.2, label=f"(φ, θ, δL), {lab}")
        axes[2, 1].semilogy(
            t, np.abs(r["tau"]).max(axis=1), color=c, lw=1.0, ls=":", label=f"(Δx, Δy, δL), {lab}"
        )
    axes[0, 0].set_ylabel("reference, (Δx, Δy, δL) [rad]")
    axes[0, 1].set_ylabel("the same reference, (φ, θ, δL) [rad]")
    axes[1, 0].set_ylabel("classical rates [rad/s, rad/s²]")
    axes[1, 1].set_ylabel("condition number of B")
    axes[2, 0].set_ylabel("|det| of segment 1's actuation")
    axes[2, 1].set_ylabel("max |τ| of the Slotine–Li law [N·m or N]")
    for ax in axes.flat:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    for ax in axes[2]:
        ax.set_xlabel("t [s]")
    if title:
        fig.suptitle(title)
    return _save(fig, path)
