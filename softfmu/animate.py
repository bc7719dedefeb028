"""Animations of the backbone moving: GIF (Pillow, shipped with matplotlib) or MP4 (ffmpeg).

:func:`animate` draws one frame per sampled instant of a run: the backbone, the base, the
segment junctions and the tip, the tip's path so far, the gravity direction and the time.
Limits are fitted to the whole motion, once, so the robot does not jump between frames.
:func:`animate_csv` does the same for a result CSV of ``softfmu run`` or ``softfmu scenario
run``; the model comes from the summary file written beside the CSV, or is given.
"""

from __future__ import annotations

import json
from io import BytesIO
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib import animation  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402
from PIL import Image  # noqa: E402

from .errors import ParameterError, one_of  # noqa: E402
from .plotting import fit_limits, gravity_arrow, status_headline  # noqa: E402
from .progress import bar  # noqa: E402


def frame_indices(t: np.ndarray, max_frames: int) -> np.ndarray:
    """At most ``max_frames`` sample indices evenly spaced in time, first and last included."""
    if max_frames < 2:
        raise ParameterError(f"An animation needs at least 2 frames, got max_frames = {max_frames}.")
    n = len(t)
    if n <= max_frames:
        return np.arange(n)
    return np.unique(np.searchsorted(t, np.linspace(t[0], t[-1], max_frames)).clip(0, n - 1))


def _static_background(fig: Any, ax: Any, moving: tuple[Any, ...]) -> None:
    """Draw everything but the ``moving`` artists once, then show that picture behind them: the
    axes, ticks, legend and gravity arrow are drawn once, not once a frame (each frame then
    draws a few lines and the time label, about a tenth of the work)."""
    for a in moving:
        a.set_visible(False)
    fig.canvas.draw()
    background = np.asarray(fig.canvas.buffer_rgba()).copy()
    for a in moving:
        a.set_visible(True)
    for a in [*ax.get_children(), *fig.texts, *fig.legends]:
        if a not in moving and a is not ax.patch:
            a.set_visible(False)
    ax.set_axis_off()  # spines, ticks, labels, grid, 3D panes: in the background
    ax.patch.set_visible(False)
    fig.figimage(background, zorder=-1)  # pixel for pixel at the figure's dpi, the frames' dpi


class _GifWriter(animation.PillowWriter):
    """matplotlib's Pillow writer, each frame cut to 256 colours as it is grabbed by Pillow's fast
    octree (the writer's own cut at the end, median cut, took most of an animation's time)."""

    def setup(self, fig: Any, outfile: Any, dpi: float | None = None) -> None:
        super().setup(fig, outfile, dpi=dpi)
        self._paletted: list[Image.Image] = []

    def grab_frame(self, **savefig_kwargs: Any) -> None:
        buf = BytesIO()
        self.fig.savefig(buf, **{**savefig_kwargs, "format": "rgba", "dpi": self.dpi})
        im = Image.frombuffer("RGBA", self.frame_size, buf.getvalue(), "raw", "RGBA", 0, 1).convert("RGB")
        self._paletted.append(im.quantize(256, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE))

    def finish(self) -> None:
        first, *rest = self._paletted
        first.save(self.outfile, save_all=True, append_images=rest, duration=int(1000 / self.fps), loop=0)


def _writer(path: Path, fps: int) -> animation.AbstractMovieWriter:
    suffix = path.suffix.lower()
    if suffix == ".gif":
        return _GifWriter(fps=fps)
    if suffix == ".mp4":
        if not animation.writers.is_available("ffmpeg"):
            raise ParameterError(f"{path}: An MP4 needs ffmpeg on PATH; write a .gif instead.")
        return animation.FFMpegWriter(fps=fps)
    raise ParameterError(f"{path}: The animation must be a .gif or an .mp4, got {suffix or 'no suffix'!r}.")


def animate(
    model: Any,
    t: np.ndarray,
    q: np.ndarray,
    path: str | Path,
    *,
    fps: int = 20,
    max_frames: int = 200,
    title: str = "",
    quiet: bool = True,
    status: str = "ok",
) -> Path:
    """Write the animation of the backbone of ``model`` over the samples (t (N,), q (N, nq)).

    Playback: the frames span the run evenly, at ``fps`` frames per second (the time-lapse
    factor is shown in the title); a progress bar unless ``quiet``; returns the path written.
    ``status``: the run's (``ok``, ``diverged``, ...); a run that did not finish says so in the
    title of every frame (``DIVERGED at t = 0.6 s``), in red, as its figures do."""
    path = Path(path)
    writer = _writer(path, fps)
    t, q = np.asarray(t, dtype=float), np.asarray(q, dtype=float)
    if q.ndim != 2 or len(q) != len(t) or q.shape[1] != model.nq:
        raise ParameterError(f"q must be ({len(t)}, {model.nq}) for this model, got {q.shape}.")
    idx = frame_indices(t, max_frames)
    shapes = [np.asarray(model.backbone(q[i])) for i in idx]
    dim = shapes[0].shape[1]
    per = len(shapes[0]) // max(1, model.n)  # points per segment (the backbone's layout)
    joints = [per * (s + 1) - 1 for s in range(model.n)]
    allp = np.vstack(shapes)
    g = np.asarray(getattr(model.params, "g", np.zeros(dim)), dtype=float)[:dim]
    speed = (t[idx[-1]] - t[idx[0]]) / max(1, len(idx) - 1) * fps
    fig = plt.figure(figsize=(6, 6))
    ax: Any = fig.add_subplot(projection="3d") if dim == 3 else fig.add_subplot()
    # the shape figure's box, once for the whole motion: fitted to it (10 % margin, 5 cm at
    # least), 3D short sides at least a third of the longest, planar ones equal aspect
    lo, hi = fit_limits(allp, 0.0 if dim == 3 else 0.6)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    if dim == 3:
        span = hi - lo
        ax.set_zlim(lo[2], hi[2])
        ax.set_zlabel("z [m]")
        ax.set_box_aspect(np.maximum(span, 0.35 * span.max()))
        for axis in (ax.xaxis, ax.yaxis):
            axis.set_major_locator(MaxNLocator(4))
        if g[2] > 0:  # a hanging robot (gravity along +z): +z drawn downwards
            ax.invert_zaxis()
    else:
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
    gravity_arrow(ax, g, lo, hi, allp)  # from the box corner farthest from the robot

    def pts(a: np.ndarray) -> list[np.ndarray]:
        return [a[:, k] for k in range(dim)]

    line: Any
    trail: Any
    joint: Any
    tip: Any
    # the shape figure's markers: base a black square, junctions circles, the tip a triangle
    (line,) = ax.plot(*pts(shapes[0]), color="C0", lw=2.5, label="backbone")
    (trail,) = ax.plot(*pts(shapes[0][-1:]), color="C1", lw=0.8, alpha=0.7, label="tip path")
    (joint,) = ax.plot(
        *pts(shapes[0][joints[:-1]]),
        "o",
        color="C2",
        ms=5,
        mec="k",
        mew=0.4,
        label="junctions" if model.n > 1 else "_junctions",
    )
    (tip,) = ax.plot(*pts(shapes[0][-1:]), "^", color="C1", ms=8, mec="k", mew=0.5, label="tip")
    ax.plot(*pts(shapes[0][:1]), "ks", ms=8, label="base")
    # the legend below the axes (inside them it covered the base or the gravity arrow)
    fig.legend(loc="lower center", ncol=3, fontsize=7, frameon=False, bbox_to_anchor=(0.5, 0.0))
    fig.subplots_adjust(bottom=0.14)
    # the title as the figures': a run that did not finish says so, in red
    head = "".join(
        f"{line}\n" for line in (title, "" if status == "ok" else status_headline(status, t[-1])) if line
    )
    txt = fig.suptitle("", color="k" if status == "ok" else "C3")
    tips = np.array([s[-1] for s in shapes])
    moving = (line, trail, joint, tip, txt)

    def draw(f: int) -> None:
        s = shapes[f]
        for artist, a in ((line, s), (joint, s[joints[:-1]]), (tip, s[-1:]), (trail, tips[: f + 1])):
            artist.set_data(a[:, 0], a[:, 1])
            if dim == 3:
                artist.set_3d_properties(a[:, 2])
        txt.set_text(f"{head}t = {t[idx[f]]:.2f} s  (played at {speed:.3g}x)")

    _static_background(fig, ax, moving)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    try:
        frames = bar(len(shapes), f"writing {path.name}", "frame", quiet=quiet)
        with writer.saving(fig, str(tmp), dpi=fig.dpi), frames as b:
            for f in range(len(shapes)):
                draw(f)
                writer.grab_frame()
                b.update()
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)
        plt.close(fig)
    return path


# -- from a result CSV ------------------------------------------------------------------------
def _summary(csv: Path) -> dict[str, Any]:
    """The summary beside a result CSV, ``<stem>_summary.json`` (``<stem>_metrics.json`` before
    it was renamed), or {} when there is none."""
    for name in (csv.stem + "_summary.json", csv.stem + "_metrics.json"):
        f = csv.with_name(name)
        if f.is_file():
            out = json.loads(f.read_text(encoding="utf-8"))
            return out if isinstance(out, dict) else {}
    return {}


def _model_from_summary(csv: Path) -> tuple[Any, str]:
    """The plant model of a run, from the summary beside its CSV (:func:`_summary`): of
    softfmu run (the plant FMU and the parameters set: it has ``components``) or of softfmu
    scenario run (the scenario)."""
    from .models import MODELS

    run = csv.with_name(csv.stem + "_summary.json")
    s = _summary(csv)
    if s and "components" not in s and "scenario" in s:
        from .scenarios import load

        sc = load(s["scenario"], s.get("variants", []))
        return sc.plant_model(), sc.title
    if s:
        from .fmu.spec import plant_spec

        ident = str(s.get("components", {}).get("plant", {}).get("identifier", ""))
        kind, n = _kind_of(ident)
        if kind not in MODELS:
            raise ParameterError(f"{run}: The plant {ident!r} is not a softfmu plant; give --model.")
        values = {**_starts(plant_spec(kind, n)), **(s.get("parameters", {}).get("plant", {}))}
        cls = MODELS[kind]
        params = {}
        for f in cls.Params.FIELDS:
            size = cls.Params.field_size(f, n)
            params[f.name] = [float(values[f"{f.name}[{k + 1}]"]) for k in range(size)]
        title = str(s.get("system", ""))
        if s.get("scenario"):  # a system generated from a scenario: its title, and the system
            from .scenarios import load

            title = f"{load(s['scenario']).title}\n{title}.ssp through the FMUs"
        return cls(cls.Params(**params)), title
    raise ParameterError(f"{csv}: No {run.name} beside it names the model; give --model.")


def _kind_of(identifier: str) -> tuple[str, int]:
    """("robot3d", 4) from "Plant_robot3d_n4" (also a native twin's identifier)."""
    body = identifier.removeprefix("Plant_").removesuffix("_native")
    head, sep, n = body.rpartition("_n")
    if sep and n.isdigit():
        return head, int(n)
    return body, 1


def _starts(spec: Any) -> dict[str, float]:
    return {name: float(v) for g in spec.groups for name, v in zip(g.names(), g.start, strict=True)}


def model_for(kind: str, n: int) -> Any:
    """The model ``kind`` with the default parameters of its plant FMU."""
    from .fmu.spec import plant_spec
    from .models import MODELS

    if kind not in MODELS:
        raise ParameterError(one_of("--model", kind, MODELS))
    cls = MODELS[kind]
    values = _starts(plant_spec(kind, n))
    fields = {
        f.name: [values[f"{f.name}[{k + 1}]"] for k in range(cls.Params.field_size(f, n))]
        for f in cls.Params.FIELDS
    }
    return cls(cls.Params(**fields))


def animate_csv(
    csv: str | Path,
    out: str | Path | None = None,
    model: Any = None,
    signal: str = "plant.q_true",
    **kw: Any,
) -> Path:
    """Animate a result CSV (``time`` and ``<signal>[k]`` columns); ``out`` defaults to the CSV's
    name with ``.gif``.  The run's status (a diverged run says so) comes from the summary beside
    the CSV unless ``status`` is given."""
    from .cosim.master import CosimResult

    csv = Path(csv)
    if not csv.is_file():
        raise ParameterError(f"{csv}: No such result file.")
    res = CosimResult.from_csv(csv)
    title = ""
    if model is None:
        model, title = _model_from_summary(csv)
    if signal not in res:
        raise ParameterError(f"{csv}: No {signal} columns to animate.")
    kw.setdefault("status", str(_summary(csv).get("status", "ok")))
    return animate(model, res.t, res[signal], out or csv.with_suffix(".gif"), title=title, **kw)
