"""Figures of trajectories and robot shapes (PNG, headless)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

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
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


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
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
