"""Animations of the backbone: frame count, frames that differ, every model kind, the commands."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from softfmu.animate import animate, frame_indices, model_for
from softfmu.errors import ParameterError

ROOT = Path(__file__).resolve().parent.parent


def frames(path: Path) -> list[bytes]:
    with Image.open(path) as im:
        out = []
        for k in range(im.n_frames):
            im.seek(k)
            out.append(im.convert("RGB").tobytes())
        return out


@pytest.mark.parametrize(("kind", "n"), [("robot3d", 2), ("planar", 2), ("pendulum_affine", 1)])
def test_each_model_animates_with_the_frames_asked_for(kind: str, n: int, tmp_path: Path) -> None:
    model = model_for(kind, n)
    t = np.linspace(0.0, 2.0, 101)
    q = 0.6 * np.sin(np.outer(t, np.arange(1, model.nq + 1)))  # every coordinate moves
    path = animate(model, t, q, tmp_path / f"{kind}.gif", max_frames=4, fps=10)  # each ~0.5 s of CPU
    fr = frames(path)
    assert len(fr) == 4
    assert len(set(fr)) == 4  # no two frames alike: the robot moves and the time label changes
    assert not list(tmp_path.glob(".*tmp*"))


def test_frame_selection_and_bad_requests(tmp_path: Path) -> None:
    t = np.linspace(0.0, 10.0, 1001)
    idx = frame_indices(t, 11)
    np.testing.assert_allclose(t[idx], np.linspace(0, 10, 11))
    assert list(frame_indices(t[:5], 11)) == [0, 1, 2, 3, 4]
    model = model_for("pendulum_pcc", 1)
    with pytest.raises(ParameterError, match=r"must be a \.gif or an \.mp4"):
        animate(model, t, np.zeros((1001, 1)), tmp_path / "x.avi")
    with pytest.raises(ParameterError, match=r"q must be \(1001, 1\)"):
        animate(model, t, np.zeros((1001, 2)), tmp_path / "x.gif")
    with pytest.raises(
        ParameterError, match="^--model must be one of robot3d, planar, pendulum_affine, pendulum_pcc, got"
    ):
        model_for("octopus", 1)


def softfmu(*args: str) -> subprocess.CompletedProcess[str]:
    """``python -m softfmu.cli ARGS`` from the repository."""
    return subprocess.run(
        [sys.executable, "-m", "softfmu.cli", *args], capture_output=True, text=True, cwd=ROOT, timeout=600
    )


def test_run_writes_an_animation_and_animate_reads_its_csv(ssps: Path, tmp_path: Path) -> None:
    ssp = str(ssps / "pendulum_affine.ssp")
    r = softfmu(
        "run",
        ssp,
        "--stop-time",
        "2",
        "--out",
        str(tmp_path),
        "--animate",
        "--frames",
        "6",
        "--no-plots",
        "--quiet",
    )
    assert r.returncode == 0, r.stderr
    assert len(frames(tmp_path / "pendulum_affine.gif")) == 6
    r = softfmu(
        "animate", str(tmp_path / "pendulum_affine.csv"), "--frames", "5", "--out", str(tmp_path / "a.gif")
    )
    assert r.returncode == 0, r.stderr
    assert len(set(frames(tmp_path / "a.gif"))) == 5
    r = softfmu("animate", str(tmp_path / "nothing.csv"))
    assert r.returncode == 1 and "No such result file." in r.stderr and "Traceback" not in r.stderr


def test_scenario_run_writes_an_animation(tmp_path: Path) -> None:
    r = softfmu(
        "scenario",
        "run",
        "pendulum",
        "--set",
        "experiment.stop=2",
        "--out",
        str(tmp_path),
        "--animate",
        "--frames",
        "4",
        "--quiet",
    )
    assert r.returncode == 0, r.stderr
    gif = next(tmp_path.glob("*.gif"))
    assert len(set(frames(gif))) == 4


def test_a_diverged_run_says_so_on_every_frame(tmp_path: Path) -> None:
    """The title of every frame of a run that did not finish is red (and says DIVERGED at t = …,
    as the figures do); a finished run's is black."""
    model = model_for("pendulum_affine", 1)
    t = np.linspace(0.0, 0.5, 11)
    q = 0.3 * np.sin(np.outer(t, 4.0 * np.arange(1, model.nq + 1)))

    def red_rows(status: str) -> list[int]:
        path = animate(model, t, q, tmp_path / f"{status}.gif", max_frames=3, status=status)
        with Image.open(path) as im:
            out = []
            for k in range(im.n_frames):
                im.seek(k)
                a = np.asarray(im.convert("RGB"), dtype=int)
                top = a[: int(0.12 * len(a))]  # the title's rows
                red = (top[..., 0] > 180) & (top[..., 1] < 90) & (top[..., 2] < 90)
                out.append(int(red.sum()))
            return out

    assert all(n > 20 for n in red_rows("diverged"))
    assert red_rows("ok") == [0, 0, 0]
