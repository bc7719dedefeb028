"""Figures of trajectories and robot shapes (PNG, headless)."""

from __future__ import annotations

import itertools
import math
import re
import textwrap
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.cm import ScalarMappable  # noqa: E402
from matplotlib.colors import Normalize  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.ticker import FixedLocator, MaxNLocator, NullLocator  # noqa: E402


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


def free_response_figure(model: Any, t: np.ndarray, q: np.ndarray, qd: np.ndarray, title: str = "") -> Figure:
    """A free response (no controller): q and q̇ over t, one panel per coordinate kind (the 3D
    robot: bending [rad] and elongation [m]), each coordinate by its own name and in the
    colour it has in the closed-loop figure."""
    co = _coordinates(model, q.shape[1], q.shape[1])
    kinds = co.kinds
    fig, axes = plt.subplots(
        2 * len(kinds),
        1,
        figsize=(9, 2.4 * 2 * len(kinds) + 0.6),
        sharex=True,
        squeeze=False,
        layout="constrained",
    )
    for r, u in enumerate(kinds):
        idx = co.index(u)
        for ax, ys, label in ((axes[2 * r, 0], q, f"q [{u}]"), (axes[2 * r + 1, 0], qd, f"q̇ [{u}/s]")):
            for j in idx:
                ax.plot(t, ys[:, j], color=co.colours[j], lw=1.0, label=co.names[j])
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
            _headroom(ax)
            ax.legend(fontsize=7, loc="upper right", ncol=min(6, len(idx)))
    axes[-1, 0].set_xlabel("t [s]")
    if title:
        fig.suptitle(title)
    return fig


def plot_free_response(
    model: Any, t: np.ndarray, q: np.ndarray, qd: np.ndarray, path: Path, title: str = ""
) -> Path:
    """:func:`free_response_figure` written to ``path`` (PNG)."""
    return _save(free_response_figure(model, t, q, qd, title), path)


def plot_shapes_3d(
    shapes: Sequence[np.ndarray],
    times: Sequence[float],
    path: Path,
    title: str = "",
    gravity_down_z: bool = False,
    n_segments: int = 1,
) -> Path:
    """:func:`shapes_figure` of backbone curves ((k, 3) arrays) written to ``path``.
    ``gravity_down_z``: gravity along +z of the base frame, drawn downwards (a hanging robot)."""
    g = (0.0, 0.0, 9.81) if gravity_down_z else None
    return _save(shapes_figure(shapes, times, n_segments, g, title), path)


def _save(fig: Any, path: Path) -> Path:
    if fig.get_layout_engine() is None:  # a figure with its own layout (room for its title) keeps it
        fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


_SUB = str.maketrans("0123456789", "₀₁₂₃₄₅₆₇₈₉")
_FORCE_UNIT = {"rad": "N·m", "m": "N"}


def _pretty(name: str) -> str:
    """``Δx_2`` → ``Δx₂`` (the paper's subscripts)."""
    base, sep, idx = name.rpartition("_")
    return base + idx.translate(_SUB) if sep and idx.isdigit() else name


@dataclass(frozen=True)
class _Coordinates:
    """What the closed-loop figure needs to know about q: names, units, segment of each entry,
    one colour each, and the unit each input τ_i acts along."""

    names: list[str]
    units: list[str]
    segment: list[int]
    colours: list[Any]
    input_units: list[str]

    @property
    def kinds(self) -> list[str]:
        """The distinct units, in order of first appearance (rad before m for the 3D robot)."""
        return list(dict.fromkeys(self.units))

    @property
    def per_segment(self) -> bool:
        """One q panel per segment when a segment's coordinates mix units (the 3D robot)."""
        return any(
            len({u for u, s in zip(self.units, self.segment, strict=True) if s == k}) > 1
            for k in set(self.segment)
        )

    def index(self, unit: str, segment: int | None = None) -> list[int]:
        return [
            j
            for j, (u, s) in enumerate(zip(self.units, self.segment, strict=True))
            if u == unit and segment in (None, s)
        ]


def _coordinates(model: Any | None, nc: int, nu: int) -> _Coordinates:
    """Names, units and colours of the nc controlled coordinates of ``model`` (None: unknown
    plant, q[j] in SI units).  Colours: a hue pair per segment from tab20 (Δx dark, Δy light;
    δL takes its segment's dark hue on its own axes), tab10 when a segment has one
    coordinate per unit."""
    if model is None:
        names, units, seg = [f"q[{j + 1}]" for j in range(nc)], ["SI"] * nc, [0] * nc
        in_units = ["SI"] * nu
    else:
        d = len(model.Params.COORDINATE_NAMES)
        names = [_pretty(n) for n in model.coordinate_names()[:nc]]
        units = list(model.coordinate_units()[:nc])
        seg = [j // d for j in range(nc)]
        in_units = list(model.input_kinds()[:nu])
    rank = [sum(1 for i in range(j) if seg[i] == seg[j] and units[i] == units[j]) for j in range(nc)]
    if max(rank, default=0) > 0:
        tab = plt.get_cmap("tab20")
        colours = [tab((2 * seg[j] + rank[j]) % 20) for j in range(nc)]
    else:
        tab = plt.get_cmap("tab10")
        colours = [tab(j % 10) for j in range(nc)]
    return _Coordinates(names, units, seg, colours, in_units)


def _mark_events(
    ax: Any, windows: Mapping[str, float] | None, t_end: float, stopped: bool, label: bool
) -> None:
    """Shade the metric windows, draw the disturbance onset and where a diverged run stopped.
    ``windows``: t_transient, t_dist (inf: none), t_recover (:meth:`Scenario.windows`); None
    draws no window.  Labels only where ``label`` (the panel that carries the legend)."""

    def lab(text: str) -> str | None:
        return text if label else None

    if windows is not None:
        t_tr = float(windows.get("t_transient", 0.0))
        t_dist = float(windows.get("t_dist", math.inf))
        t_rec = float(windows.get("t_recover", 0.0))
        t1 = min(t_dist, t_end)
        if t1 > t_tr:
            ax.axvspan(
                t_tr,
                t1,
                color="0.6",
                alpha=0.15,
                lw=0,
                gid="window_rms",
                label=lab(f"RMS window [{t_tr:g}, {t1:g}) s"),
            )
        if t_dist < t_end:
            ax.axvline(t_dist, color="C3", lw=1.2, gid="onset", label=lab(f"disturbance onset {t_dist:g} s"))
            if t_dist + t_rec < t_end:
                ax.axvspan(
                    t_dist + t_rec,
                    t_end,
                    color="C3",
                    alpha=0.08,
                    lw=0,
                    gid="window_dist",
                    label=lab(f"RMS window after it [{t_dist + t_rec:g}, end] s"),
                )
    if stopped:
        ax.axvline(t_end, color="k", lw=1.0, ls=":", gid="diverged", label=lab(f"diverged at {t_end:.4g} s"))


def status_headline(status: str, t_end: float) -> str:
    """``DIVERGED at t = 0.6 s``: a run that did not finish, said as its figures say it."""
    return f"{status.upper()} at t = {t_end:.4g} s"


#: a failed FMU step's wording, ``plant: Plant_robot3d_n4: step at t = 0.6 s failed: <why>``:
#: the title already says when, and the FMU's name adds nothing to the component's
_STEP_FAILED = re.compile(r"(?P<who>[\w.-]+): [\w.-]+: step at t = [^:]*? failed: ")


def _status_title(title: str, res: Any) -> str:
    """The caller's title, and when the run did not finish: its status, where, and why (the
    simulator's message, wrapped to two lines at most)."""
    if res.status == "ok":
        return title
    why = re.sub(r"^t = [^:]*: ", "", res.message)  # the simulators' messages start with where
    why = _STEP_FAILED.sub(r"\g<who>: ", why)
    head = f"{title}\n" if title else ""
    lines = textwrap.wrap(why, 100, max_lines=2, placeholder=" ...")
    return "\n".join([f"{head}{status_headline(res.status, float(res.t[-1]))}", *lines])


#: a stopped run's panel whose values grow past this many times their level over the run's
#: first tenth gets a symmetric-log axis (the blow-up would flatten everything before it)
BLOWUP_RATIO = 20.0


def _blowup_scale(ax: Any, n: int) -> bool:
    """Give ``ax`` a symlog y-axis when its curves (of ``n`` samples) end far above their early
    level: linear within that level, logarithmic beyond.  Returns whether it did."""
    ys = [np.asarray(ln.get_ydata(), dtype=float) for ln in ax.get_lines() if len(ln.get_ydata()) == n]
    if not ys or n < 3:
        return False
    k = max(3, math.ceil(0.1 * n))
    early = np.abs(np.concatenate([y[:k] for y in ys]))
    every = np.abs(np.concatenate(ys))
    early, every = early[np.isfinite(early)], every[np.isfinite(every)]
    if not every.size or every.max() == 0.0:
        return False
    level = early.max() if early.size and early.max() > 0 else every[every > 0].min()
    if every.max() <= BLOWUP_RATIO * level:
        return False
    ax.set_yscale("symlog", linthresh=float(level), linscale=0.5)
    # 0 and at most two decades each side the curves reach, the first a quarter of the axis
    # away from the linear band (the default ticks pile up around 0 when the blow-up spans
    # tens of decades)
    top = math.log10(every.max())
    lo = math.ceil(math.log10(level) + max(0.7, 0.25 * (top - math.log10(level) + 0.5)))
    hi = math.floor(top)
    decades = np.unique(np.linspace(min(lo, hi), hi, max(1, min(2, hi - lo + 1))).round())
    data = np.concatenate(ys)
    signs = [sg for sg in (-1.0, 1.0) if np.nanmax(sg * data) > level]
    ax.yaxis.set_major_locator(FixedLocator(sorted([0.0, *(sg * 10.0**d for sg in signs for d in decades)])))
    ax.yaxis.set_minor_locator(NullLocator())
    if np.nanmin(data) >= 0.0:  # a norm: no empty half below 0
        ax.set_ylim(bottom=0.0)
    elif np.nanmax(data) <= 0.0:
        ax.set_ylim(top=0.0)
    ax.set_gid("symlog")
    return True


def _finite(a: np.ndarray) -> np.ndarray:
    """``a`` with ±inf as NaN (matplotlib cannot scale an axis to inf; NaN is a gap)."""
    a = np.asarray(a, dtype=float)
    return a if np.isfinite(a).all() else np.where(np.isinf(a), np.nan, a)


def _plot_group(
    ax: Any, t: np.ndarray, ys: np.ndarray, co: _Coordinates, idx: list[int], dashed: np.ndarray | None = None
) -> None:
    for j in idx:
        ax.plot(t, ys[:, j], color=co.colours[j], lw=1.0, label=co.names[j])
        if dashed is not None:
            ax.plot(t, dashed[:, j], color=co.colours[j], lw=0.9, ls="--")
    if dashed is not None:
        ax.plot([], [], color="0.4", lw=0.9, ls="--", label="q_d (dashed)")
    ax.legend(fontsize=7, loc="upper right", ncol=min(4, len(idx) + (dashed is not None)))


MAX_PLOT_ROWS = 200_000  # samples drawn per curve at most (a longer run is thinned)


def closed_loop_figure(
    res: Any,
    title: str = "",
    model: Any | None = None,
    windows: Mapping[str, float] | None = None,
    max_channels: int = 12,
) -> Figure:
    """Figs. 3–5 style: q (solid) against q_d (dashed) per segment and unit, the tracking error
    e = q_d − q per unit, its total ‖e(t)‖₂ (the paper's Fig. 5), π̂ and τ per unit.  ``res``: a
    :class:`softfmu.sim.closed_loop.ClosedLoopResult`; ``model``: the plant's model (names and
    units; None: q[j] in SI); ``windows``: the metric windows and disturbance onset to mark
    (:meth:`softfmu.scenarios.Scenario.windows`; None: none marked).  A run of more than
    MAX_PLOT_ROWS samples is drawn from every k-th of them (read from disk block by block)."""
    if hasattr(res, "thinned"):
        res = res.thinned(MAX_PLOT_ROWS)
    t = res.t
    q_d = _finite(res["reference.q_d"][:, :max_channels])
    nc = q_d.shape[1]
    q = _finite(res["plant.q_true"][:, :nc])
    e = q_d - q
    tau = _finite(res["controller.tau"])
    co = _coordinates(model, nc, tau.shape[1])
    kinds, in_kinds = co.kinds, list(dict.fromkeys(co.input_units))
    cols = (max(co.segment) + 1) if co.per_segment else 1
    rows = len(kinds) * 2 + 2 + len(in_kinds)
    # constrained layout: room for the figure's title above the panels' own titles (tight_layout
    # let a one-line title overlap the 3D robot's "segment k" titles)
    fig = plt.figure(figsize=(max(9.0, 3.2 * cols), 1.9 * rows + 1.0), layout="constrained")
    gs = fig.add_gridspec(rows, cols)
    first = fig.add_subplot(gs[0, 0])
    axes: list[Any] = []

    def panel(r: int, c: int | slice) -> Any:
        ax = first if (r, c) == (0, 0) else fig.add_subplot(gs[r, c], sharex=first)
        axes.append(ax)
        return ax

    for r, u in enumerate(kinds):
        for c in range(cols):
            idx = co.index(u, c if co.per_segment else None)
            ax = panel(r, c)
            _plot_group(ax, t, q, co, idx, dashed=q_d)
            ax.set_ylabel(f"q [{u}]" if c == 0 else "")
            if co.per_segment:
                ax.set_title(f"segment {c + 1}", fontsize=9)
    r0 = len(kinds)
    for r, u in enumerate(kinds):
        ax = panel(r0 + r, slice(None))
        _plot_group(ax, t, e, co, co.index(u))
        ax.set_ylabel(f"e = q_d − q [{u}]")
    ax_n = panel(2 * r0, slice(None))
    ax_n.plot(t, _finite(np.linalg.norm(e, axis=1)), "k", lw=0.9, label="‖e(t)‖₂")
    ax_n.set_ylabel("‖e(t)‖₂ [" + (kinds[0] if len(kinds) == 1 else " and ".join(kinds) + " combined") + "]")
    ax_pi = panel(2 * r0 + 1, slice(None))
    pi = _finite(res["controller.pi_hat"])
    if pi.shape[1]:
        ax_pi.plot(t, pi, lw=0.6, color="0.65")
        ax_pi.plot([], [], lw=0.6, color="0.65", label="π̂ entries")
        ax_pi.plot(t, _finite(np.linalg.norm(pi, axis=1)), "k", lw=1.4, label="‖π̂‖")
        ax_pi.legend(fontsize=7, loc="upper left")
    ax_pi.set_ylabel("π̂ [SI, per product]")
    for r, u in enumerate(in_kinds):
        ax = panel(2 * r0 + 2 + r, slice(None))
        idx = [j for j, k in enumerate(co.input_units) if k == u]
        for j in idx:
            colour = co.colours[j] if tau.shape[1] == nc else plt.get_cmap("tab10")(j % 10)
            name = f"τ on {co.names[j]}" if tau.shape[1] == nc else f"τ{str(j + 1).translate(_SUB)}"
            ax.plot(t, tau[:, j], color=colour, lw=0.8, label=name)
        ax.legend(fontsize=7, loc="upper right", ncol=min(6, len(idx)))
        ax.set_ylabel(f"τ [{_FORCE_UNIT.get(u, 'SI')}]")
    stopped = res.status != "ok"
    for ax in axes:
        if not (stopped and _blowup_scale(ax, len(t))) and ax is not ax_pi:
            _headroom(ax)
        _mark_events(ax, windows, float(t[-1]), stopped, label=ax is ax_n)
        ax.grid(alpha=0.3)
    ax_n.legend(fontsize=7, loc="upper right")
    axes[-1].set_xlabel("t [s]")
    full = _status_title(title, res)
    if full:
        fig.suptitle(full, color="C3" if stopped else "k")
    return fig


#: room added above a panel's curves for the legend in its upper right corner
HEADROOM = 0.3


def _headroom(ax: Any) -> None:
    """Raise the top of a linear panel by :data:`HEADROOM` of its span: the legend sits above
    the curves instead of over them."""
    lo, hi = ax.get_ylim()
    if np.isfinite([lo, hi]).all() and hi > lo:
        ax.set_ylim(lo, hi + HEADROOM * (hi - lo))


def plot_closed_loop(
    res: Any,
    path: Path,
    title: str = "",
    model: Any | None = None,
    windows: Mapping[str, float] | None = None,
    max_channels: int = 12,
) -> Path:
    """:func:`closed_loop_figure` written to ``path`` (PNG)."""
    return _save(closed_loop_figure(res, title, model, windows, max_channels), path)


def shape_figure(model: Any, res: Any, n_shapes: int = 9, title: str = "") -> Figure:
    """The robot's backbone at n_shapes instants of a closed-loop run (3D or planar), coloured
    by time (viridis, colour bar in s); base, segment junctions and tips marked; the gravity
    direction drawn; limits fitted to the motion."""
    idx = np.unique(np.linspace(0, len(res.t) - 1, n_shapes).astype(int))
    shapes = [np.asarray(model.backbone(res["plant.q_true"][i])) for i in idx]
    times = [float(res.t[i]) for i in idx]
    g = np.asarray(model.params.g, dtype=float)
    return shapes_figure(shapes, times, model.n, g, _status_title(title, res), res.status != "ok")


def shapes_figure(
    shapes: Sequence[np.ndarray],
    times: Sequence[float],
    n_segments: int = 1,
    g: Sequence[float] | np.ndarray | None = None,
    title: str = "",
    alarm: bool = False,
) -> Figure:
    """Backbone curves ((k, 2) or (k, 3) arrays, n_segments arcs of equal sample counts each) at
    the instants ``times``, coloured by time; base, junctions and tip marked; gravity ``g``
    drawn (and z pointing down when g is along +z: a hanging robot); ``alarm`` draws the title
    in red."""
    dim = shapes[0].shape[1]
    tt = np.asarray(times, dtype=float)
    fig = plt.figure(figsize=(6.5, 7) if dim == 3 else (7, 6.5))
    ax: Any = fig.add_subplot(projection="3d" if dim == 3 else None)
    norm = Normalize(tt[0], tt[-1] if tt[-1] > tt[0] else tt[0] + 1.0)
    cmap = plt.get_cmap("viridis")
    per = shapes[0].shape[0] // max(1, n_segments)
    joints = [per * (k + 1) - 1 for k in range(n_segments)]
    for pts, tk in zip(shapes, tt, strict=True):
        c = cmap(norm(tk))
        ax.plot(*pts.T, color=c, lw=1.5)
        ax.plot(*pts[joints[:-1]].T, "o", color=c, ms=3.5, mec="k", mew=0.3)
        ax.plot(*pts[[-1]].T, "^", color=c, ms=6, mec="k", mew=0.4)
    ax.plot(*shapes[0][[0]].T, "s", color="k", ms=7, label="base")
    if len(joints) > 1:
        ax.plot([], [], "o", color="0.6", mec="k", mew=0.3, ms=3.5, label="segment junctions")
    ax.plot([], [], "^", color="0.6", mec="k", mew=0.4, ms=6, label="tip")
    lo, hi = fit_limits(np.vstack(shapes), 0.0 if dim == 3 else 0.6)
    g_vec = np.zeros(dim) if g is None else np.asarray(g, dtype=float)
    gravity_arrow(ax, g_vec, lo, hi, np.vstack(shapes))
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    if dim == 3:
        span = hi - lo
        ax.set_zlim(lo[2], hi[2])
        ax.set_box_aspect(np.maximum(span, 0.35 * span.max()))
        for axis in (ax.xaxis, ax.yaxis):
            axis.set_major_locator(MaxNLocator(4))
        ax.set_zlabel("z [m]")
        if g_vec[2] > 0:
            ax.invert_zaxis()  # hanging: gravity along +z of the base frame, drawn downwards
    else:
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(fontsize=8, loc="upper left" if dim == 3 else "best")
    fig.colorbar(
        ScalarMappable(norm=norm, cmap=cmap),
        ax=ax,
        shrink=0.6,
        pad=0.08 if dim == 3 else 0.04,
        label="t [s]",
    )
    if title:
        ax.set_title(title, fontsize=9, color="C3" if alarm else "k")
    return fig


def fit_limits(pts: np.ndarray, min_ratio: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Per-axis limits around the points with a 10 % margin (5 cm at least), each side widened
    about its centre to at least ``min_ratio`` of the longest (an equal-aspect plot stays
    readable)."""
    lo, hi = pts.min(0), pts.max(0)
    pad = np.maximum(0.1 * (hi - lo), 0.05)
    lo, hi = lo - pad, hi + pad
    grow = np.maximum(min_ratio * (hi - lo).max() - (hi - lo), 0.0) / 2
    return lo - grow, hi + grow


def gravity_arrow(
    ax: Any, g: np.ndarray, lo: np.ndarray, hi: np.ndarray, pts: np.ndarray | None = None
) -> None:
    """An arrow along g, a fifth of the box's largest side long, from the corner of the box
    farthest from the backbone's points ``pts`` (not over the base of a robot that hangs from
    the box's top)."""
    if not np.any(g):
        return
    d = g / np.linalg.norm(g) * 0.2 * float((hi - lo).max())
    inset = 0.08 * (hi - lo)
    along = np.abs(d) >= 0.5 * np.abs(d).max()  # the axes gravity points along: start upstream
    options = []
    for corner in itertools.product((0, 1), repeat=len(g)):
        c = np.where(np.asarray(corner) == 1, hi - inset, lo + inset)
        c = np.where(along, np.where(d > 0, lo + inset, hi - inset), c)
        options.append(c)
    if pts is not None and len(pts):
        span = np.maximum(hi - lo, 1e-9)

        def clearance(c: np.ndarray) -> float:  # the nearest point of the arrow's path, in box units
            path = c + np.linspace(0.0, 1.0, 5)[:, None] * d
            return float(np.min(np.linalg.norm((pts[:, None, :] - path[None]) / span, axis=2)))

        start = max(options, key=clearance)
    else:
        start = options[-1]
    if len(g) == 3:
        ax.quiver(*start, *d, color="C3", lw=1.5, arrow_length_ratio=0.25, gid="gravity")
    else:
        ax.annotate(
            "", start + d, start, arrowprops={"arrowstyle": "->", "color": "C3", "lw": 1.5}, gid="gravity"
        )
    ax.plot([], [], color="C3", lw=1.5, label=f"gravity g ({np.linalg.norm(g):g} m/s²)")


def plot_shape_trace(model: Any, res: Any, path: Path, n_shapes: int = 9, title: str = "") -> Path:
    """:func:`shape_figure` written to ``path`` (PNG)."""
    return _save(shape_figure(model, res, n_shapes, title), path)


def plot_accuracy(study: dict[str, Any], path: Path, noise: float | None = None, unit: str = "") -> Path:
    """Cost against accuracy of a tolerance study (:func:`softfmu.scenarios.accuracy.accuracy`):
    max |q − q_ref| over the run against substeps per step, each point labelled rtol/atol;
    ``unit``: that of q (the 3D robot's combines rad and m)."""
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
    ax.set_ylabel("max |q_true − q_ref| over the run" + (f" [{unit}]" if unit else ""))
    r = study["reference"]
    ax.set_title(
        f"{study['scenario']} {' '.join(study['variants'])}: rtol/atol against rtol {r['rtol']:g}, "
        f"atol {r['atol']:g}",
        fontsize=9,
    )
    ax.grid(alpha=0.3, which="both")
    return _save(fig, path)


def compare_figure(
    traces: Mapping[str, tuple[np.ndarray, np.ndarray, np.ndarray]],
    rows: Sequence[Mapping[str, Any]],
    model: Any,
    windows: Mapping[str, float] | None = None,
    title: str = "",
) -> Figure:
    """``softfmu scenario compare``'s runs in one figure: ‖e(t)‖₂ (the paper's Fig. 5 signal)
    and max |τ(t)| of each controller, log scale, one colour per controller in both panels;
    a diverged run ends where it stopped, marked ×, and says so in the legend."""
    fig, axes = plt.subplots(2, 1, figsize=(10, 7), sharex=True)
    status = {str(r["controller"]): str(r.get("status", "")) for r in rows}
    t_end = max((float(t[-1]) for t, _, _ in traces.values() if len(t)), default=0.0)
    for i, (kind, (t, e2, tau)) in enumerate(traces.items()):
        c, ok = f"C{i}", status.get(kind) == "ok"
        how = "" if ok else f" ({status.get(kind) or 'stopped'} at {t[-1]:.3g} s)"
        label = kind.replace("_", " ") + how
        for ax, y in ((axes[0], e2), (axes[1], tau)):
            y = _finite(np.asarray(y, dtype=float))
            y = np.where(y > 0, y, np.nan)  # log scale: τ(t0) = 0 (the loop's one-sample delay) is a gap
            ax.semilogy(t, y, color=c, lw=1.1, label=label)
            last = np.flatnonzero(np.isfinite(y))
            if not ok and last.size:  # where the run stopped
                ax.plot(t[last[-1]], float(y[last[-1]]), "x", color=c, ms=8)
    for r in rows:  # a controller that could not even be designed has no trace: say so
        if str(r["controller"]) not in traces:
            why = str(r.get("message", ""))[:60]
            axes[0].plot([], [], " ", label=f"{r['controller']}: {r.get('status')} ({why})")
    for k, ax in enumerate(axes):
        _mark_events(ax, windows, t_end, False, label=k == 0)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel(f"‖e(t)‖₂ [{model.error_unit()}]")
    axes[1].set_ylabel(f"max |τ(t)| [{model.input_unit()}]")
    axes[1].set_xlabel("t [s]")
    axes[0].legend(fontsize=8, loc="best")
    if title:
        fig.suptitle(title)
    return fig


def plot_compare(
    traces: Mapping[str, tuple[np.ndarray, np.ndarray, np.ndarray]],
    rows: Sequence[Mapping[str, Any]],
    path: Path,
    model: Any,
    windows: Mapping[str, float] | None = None,
    title: str = "",
) -> Path:
    """:func:`compare_figure`, written to ``path``."""
    return _save(compare_figure(traces, rows, model, windows, title), path)


#: one colour per distance ε of the pass (plot_singularity): dark, distinct, none pale on white
_EPS_COLOURS = ("#1f4e9c", "#d95f02", "#1b9e77", "#7b3294", "#a6761d", "#e7298a")


def plot_singularity(runs: dict[float, dict[str, Any]], path: Path, title: str = "") -> Path:
    """The straight-configuration crossing in both parameterizations (:func:`softfmu.models.
    classical.straight_crossing`), one colour per distance ε of the pass; solid: the classical
    (φ, θ, δL), dotted: the paper's (Δx, Δy, δL)."""
    fig, axes = plt.subplots(3, 2, figsize=(11, 10), sharex=True)
    classical, paper = "(φ, θ, δL)", "(Δx, Δy, δL)"
    for i, (eps, r) in enumerate(sorted(runs.items(), reverse=True)):
        c = _EPS_COLOURS[i % len(_EPS_COLOURS)]
        t, lab = r["t"], f"ε = {eps:g} rad"
        axes[0, 0].plot(t, r["q_d"][:, 0], color=c, lw=1.2, label=f"Δx₁, {lab}")
        axes[0, 0].plot(t, r["q_d"][:, 1], color=c, lw=1.0, ls="--", label=f"Δy₁, {lab}")
        axes[0, 1].plot(t, r["qc_d"][:, 0], color=c, lw=1.2, label=f"φ₁, {lab}")
        axes[0, 1].plot(t, r["qc_d"][:, 1], color=c, lw=1.0, ls="--", label=f"θ₁, {lab}")
        rate, accel = np.abs(r["qcd_d"][:, 0]), np.abs(r["qcdd_d"][:, 0])
        axes[1, 0].semilogy(t, rate, color=c, lw=1.2, label=f"|φ̇₁| [rad/s], {lab}")
        axes[1, 0].semilogy(t, accel, color=c, lw=1.0, ls="--", label=f"|φ̈₁| [rad/s²], {lab}")
        axes[1, 1].semilogy(t, r["condB_c"], color=c, lw=1.2, label=f"{classical}, {lab}")
        axes[1, 1].semilogy(t, r["condB"], color=c, lw=1.0, ls=":", label=f"{paper}, {lab}")
        axes[2, 0].semilogy(t, np.abs(r["detA_c"]), color=c, lw=1.2, label=f"{classical}, {lab}")
        axes[2, 0].semilogy(t, np.abs(r["detA"]), color=c, lw=1.0, ls=":", label=f"{paper}, {lab}")
        axes[2, 1].semilogy(t, np.abs(r["tau_c"]).max(axis=1), color=c, lw=1.2, label=f"{classical}, {lab}")
        axes[2, 1].semilogy(t, np.abs(r["tau"]).max(axis=1), color=c, lw=1.0, ls=":", label=f"{paper}, {lab}")
    axes[0, 0].set_ylabel("reference Δx₁, Δy₁ [rad]")
    axes[0, 1].set_ylabel("the same reference as φ₁, θ₁ [rad]")
    axes[1, 0].set_ylabel("reference rates of φ₁ [rad/s, rad/s²]")
    axes[1, 1].set_ylabel("condition number of B [–]")
    axes[2, 0].set_ylabel("|det| of segment 1's actuation block [–]")
    axes[2, 1].set_ylabel("max |τ| of the Slotine–Li law [N·m or N]")
    for ax in axes.flat:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    for ax in axes[2]:
        ax.set_xlabel("t [s]")
    if title:
        fig.suptitle(title)
    return _save(fig, path)
