"""The closed-loop and shape figures: units on every axis, one panel per segment and unit, the
same colour for a coordinate everywhere, the metric windows and the disturbance onset when
given, a diverged run said in the title.  Inspects matplotlib Figures (no pixels)."""

from __future__ import annotations

import math
import re

import matplotlib.pyplot as plt
import numpy as np
import pytest

from softfmu.plotting import closed_loop_figure, shape_figure
from softfmu.scenarios import load
from softfmu.sim.closed_loop import ClosedLoopResult

UNIT = re.compile(r"\[(rad|m|N·m|N|s|SI, per product|rad and m combined)\]")


@pytest.fixture(scope="module")
def models() -> dict[str, object]:
    return {name: load(name).plant_model() for name in ("robot3d", "planar", "pendulum")}


def _result(model: object, nc: int, nu: int, n_pi: int = 3, status: str = "ok") -> ClosedLoopResult:
    """A short synthetic run: q_d sinusoids, q lagging them, τ and π̂ smooth."""
    t = np.linspace(0.0, 10.0, 201)
    nq = model.nq  # type: ignore[attr-defined]
    q_d = 0.1 * np.sin(np.outer(t, np.arange(1, nc + 1)) * 0.3)
    q = np.zeros((len(t), nq))
    q[:, :nc] = 0.9 * q_d + 0.01
    sig = {
        "reference.q_d": q_d,
        "plant.q_true": q,
        "controller.tau": np.cos(np.outer(t, np.ones(nu))),
        "controller.pi_hat": np.outer(1 - np.exp(-t), np.arange(1, n_pi + 1)),
    }
    msg = "t = 10 s: integrator: substep fell below h_min" if status != "ok" else ""
    return ClosedLoopResult(t, sig, status, msg)


def _lines(fig: plt.Figure) -> dict[str, list[object]]:
    out: dict[str, list[object]] = {}
    for ax in fig.axes:
        for ln in ax.get_lines():
            if not ln.get_label().startswith("_"):
                out.setdefault(ln.get_label(), []).append(ln.get_color())
    return out


# (scenario, nc, nu, expected panels: q panels + e per unit + ‖e‖ + π̂ + τ per unit)
CASES = [("robot3d", 12, 12, 4 * 2 + 2 + 1 + 1 + 2), ("planar", 4, 4, 5), ("pendulum", 1, 1, 5)]


@pytest.mark.parametrize(("name", "nc", "nu", "panels"), CASES)
def test_closed_loop_panels_units_and_names(models, name, nc, nu, panels) -> None:
    model = models[name]
    fig = closed_loop_figure(_result(model, nc, nu), "a title", model=model)
    try:
        assert len(fig.axes) == panels
        for ax in fig.axes:
            if ax.get_ylabel():  # the per-segment q panels right of the first share its label
                assert UNIT.search(ax.get_ylabel()), ax.get_ylabel()
        assert fig.axes[-1].get_xlabel() == "t [s]"
        q_axes = [ax for ax in fig.axes if ax.get_ylabel().startswith("q [") or ax.get_title()]
        names = {"robot3d": "Δx₂", "planar": "θ₃", "pendulum": "θ0"}[name]
        assert any(names in ln.get_label() for ax in q_axes for ln in ax.get_lines())
        # no q or e panel mixes rad and m: every named line of a panel is of the panel's unit
        units = dict(zip(model.coordinate_names(), model.coordinate_units(), strict=True))
        pretty = {k.replace("_", ""): u for k, u in units.items()}
        typed = 0
        for ax in fig.axes:
            seen = {
                pretty.get(re.sub(r"[₀-₉]", lambda c: str(ord(c.group()) - ord("₀")), ln.get_label()))
                for ln in ax.get_lines()
            } - {None}
            assert len(seen) <= 1, (ax.get_ylabel(), seen)
            typed += len(seen)
        assert typed == (10 if name == "robot3d" else 2)  # every q and e panel was checked
        assert fig._suptitle.get_text() == "a title"
        # drawn: the figure's title clears the panels' own titles (the 3D robot's "segment k")
        fig.canvas.draw()
        top = fig._suptitle.get_window_extent()
        for ax in fig.axes:
            if ax.get_title():
                assert not top.overlaps(ax.title.get_window_extent()), ax.get_title()
            assert ax.get_window_extent().y1 <= top.y0 + 1
    finally:
        plt.close(fig)


def test_colours_consistent_and_distinct(models) -> None:
    model = models["robot3d"]
    fig = closed_loop_figure(_result(model, 12, 12), model=model)
    try:
        lines = _lines(fig)
        coords = [f"{c}{s}" for s in "₁₂₃₄" for c in ("Δx", "Δy", "δL")]
        for c in coords:  # q panel and e panel: the same colour
            assert len(lines[c]) == 2 and lines[c][0] == lines[c][1], c
        for unit_group in (
            [c for c in coords if not c.startswith("δL")],
            [c for c in coords if c.startswith("δL")],
        ):  # coordinates sharing an axis never share a colour
            assert len({tuple(np.atleast_1d(lines[c][0])) for c in unit_group}) == len(unit_group)
        taus = [k for k in lines if k.startswith("τ on ")]
        assert len(taus) == 12 and lines["τ on Δx₃"][0] == lines["Δx₃"][0]
    finally:
        plt.close(fig)


def _gids(fig: plt.Figure) -> set[str]:
    return {a.get_gid() for ax in fig.axes for a in (*ax.lines, *ax.patches) if a.get_gid()}


def test_windows_and_onset_marked_only_when_given(models) -> None:
    model = models["planar"]
    res = _result(model, 4, 4)
    w = {"t_transient": 2.0, "t_dist": 5.0, "t_recover": 1.0}
    fig = closed_loop_figure(res, model=model, windows=w)
    try:
        assert _gids(fig) == {"window_rms", "onset", "window_dist"}
        onset = [ln for ax in fig.axes for ln in ax.lines if ln.get_gid() == "onset"]
        assert len(onset) == len(fig.axes) and all(ln.get_xdata()[0] == 5.0 for ln in onset)
        labels = [t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().get_texts()]
        assert "disturbance onset 5 s" in labels and any(s.startswith("RMS window [2, 5)") for s in labels)
    finally:
        plt.close(fig)
    fig = closed_loop_figure(res, model=model, windows={"t_transient": 2.0, "t_dist": math.inf})
    try:
        assert _gids(fig) == {"window_rms"}  # no disturbance: no onset, no second window
    finally:
        plt.close(fig)
    fig = closed_loop_figure(res, model=model)
    try:
        assert _gids(fig) == set()
    finally:
        plt.close(fig)


def test_diverged_run_says_so(models) -> None:
    model = models["robot3d"]
    res = _result(model, 12, 12, status="diverged")
    fig = closed_loop_figure(res, "scenario 3", model=model)
    try:
        title = fig._suptitle.get_text()
        assert title.startswith("scenario 3\nDIVERGED at t = 10 s\n") and "h_min" in title
        assert "diverged" in _gids(fig)
    finally:
        plt.close(fig)
    fig = shape_figure(model, res, n_shapes=3, title="scenario 3")
    try:
        assert "DIVERGED at t = 10 s" in fig.axes[0].get_title()
    finally:
        plt.close(fig)
    fig = closed_loop_figure(_result(model, 12, 12), "scenario 3", model=model)
    try:
        assert "DIVERGED" not in fig._suptitle.get_text() and "diverged" not in _gids(fig)
    finally:
        plt.close(fig)


@pytest.mark.parametrize("name", ["robot3d", "planar", "pendulum"])
def test_shape_figure(models, name) -> None:
    model = models[name]
    nc = {"robot3d": 12, "planar": 4, "pendulum": 1}[name]
    res = _result(model, nc, nc)
    fig = shape_figure(model, res, n_shapes=5, title="shapes")
    try:
        ax, cbar = fig.axes
        assert cbar.get_ylabel() == "t [s]"
        labels = {t.get_text() for t in ax.get_legend().get_texts()}
        assert {"base", "tip"} <= labels and any(s.startswith("gravity g (9.81") for s in labels)
        assert ("segment junctions" in labels) == (model.n > 1)
        # the limits hug the motion: within 10 % + 5 cm of the points on every axis (a planar
        # side widened to 0.6 of the longest)
        pts = np.vstack([model.backbone(res["plant.q_true"][i]) for i in (0, 50, 100, 150, 200)])
        lims = [ax.get_xlim(), ax.get_ylim()] + ([sorted(ax.get_zlim())] if pts.shape[1] == 3 else [])
        longest = max(np.ptp(p) * 1.2 + 0.1 for p in pts.T)
        for (lo, hi), p in zip(lims, pts.T, strict=True):
            side = max(np.ptp(p) * 1.2 + 0.1, 0.6 * longest if pts.shape[1] == 2 else 0.0)
            assert hi - lo <= side + 1e-9
            assert lo <= p.min() and hi >= p.max()
    finally:
        plt.close(fig)


def _blown_up(model: object, nc: int, status: str) -> ClosedLoopResult:
    """A run whose last tenth grows exponentially to ~1e100 (a diverged loop), with an inf τ."""
    res = _result(model, nc, nc, status=status)
    t = res.t
    grow = np.exp(np.clip(t - 9.0, 0.0, None) * 230.0)[:, None]  # 1 until t = 9 s, e^230 at 10 s
    sig = {k: res[k] for k in ("reference.q_d", "controller.pi_hat")}
    sig["plant.q_true"] = res["plant.q_true"] * grow
    tau = res["controller.tau"] * grow
    tau[-1, 0] = np.inf
    sig["controller.tau"] = tau
    return ClosedLoopResult(t, sig, status, res.message)


def test_a_blown_up_run_gets_log_axes_and_finite_limits(models) -> None:
    model = models["robot3d"]
    fig = closed_loop_figure(_blown_up(model, 12, "diverged"), "scenario 3", model=model)
    try:
        by_label = {ax.get_ylabel(): ax for ax in fig.axes if ax.get_ylabel()}
        for label in ("e = q_d − q [rad]", "e = q_d − q [m]", "τ [N·m]", "τ [N]"):
            ax = by_label[label]
            assert ax.get_yscale() == "symlog", label
            ticks = [v for v in ax.get_yticks() if ax.get_ylim()[0] <= v <= ax.get_ylim()[1]]
            assert 0.0 in ticks and len(ticks) <= 5, (label, ticks)
            assert max(abs(v) for v in ticks) > 1e50  # the ticks reach the blow-up
        norm = next(ax for lab, ax in by_label.items() if lab.startswith("‖e(t)‖₂"))
        assert norm.get_yscale() == "symlog" and norm.get_ylim()[0] == 0.0  # a norm: nothing below 0
        assert by_label["π̂ [SI, per product]"].get_yscale() == "linear"  # bounded: kept linear
        for ax in fig.axes:
            assert np.isfinite(ax.get_ylim()).all()
    finally:
        plt.close(fig)
    # such numbers in a run that finished: linear axes (a figure of an ok run is unchanged)
    model = models["planar"]
    fig = closed_loop_figure(_blown_up(model, 4, "ok"), "scenario 1", model=model)
    try:
        assert {ax.get_yscale() for ax in fig.axes} == {"linear"}
    finally:
        plt.close(fig)


def test_a_failed_fmu_step_is_said_in_full_in_the_title(models) -> None:
    model = models["pendulum"]
    res = _result(model, 1, 1, status="diverged")
    why = "segment 1: δL must be > −L0 = -1 m (segment length L0 + δL > 0), got δL = -1.02341 m"
    msg = f"t = 10 s: plant: Plant_robot3d_n4: step at t = 10 s failed: {why}"  # softfmu run's wording
    fig = closed_loop_figure(ClosedLoopResult(res.t, res.signals, "diverged", msg), "scenario", model=model)
    try:
        title = fig._suptitle.get_text()
        assert title.split("\n") == ["scenario", "DIVERGED at t = 10 s", f"plant: {why}"], title
    finally:
        plt.close(fig)


def test_the_gravity_arrow_keeps_clear_of_the_robot(models) -> None:
    """The arrow starts in the corner of the box farthest from the backbone (it was drawn over
    the base of the hanging 3D robot)."""
    model = models["planar"]
    res = _result(model, 4, 4)
    fig = shape_figure(model, res, n_shapes=5)
    try:
        ax = fig.axes[0]
        (arrow,) = [c for c in ax.get_children() if c.get_gid() == "gravity"]
        start, end = np.asarray(arrow.xyann), np.asarray(arrow.xy)
        pts = np.vstack([model.backbone(res["plant.q_true"][i]) for i in (0, 50, 100, 150, 200)])
        span = np.array([np.ptp(ax.get_xlim()), np.ptp(ax.get_ylim())])
        path = start + np.linspace(0, 1, 11)[:, None] * (end - start)
        gap = np.min(np.linalg.norm((pts[:, None, :] - path[None]) / span, axis=2))
        assert gap > 0.1, gap  # a tenth of the box at least between the arrow and any point
    finally:
        plt.close(fig)


def test_free_response_figure_one_panel_per_kind(models) -> None:
    """softfmu demo's free response: q and q̇ per coordinate kind (no "q [rad, m]" axis), each
    coordinate by its name."""
    from softfmu.plotting import free_response_figure

    model = models["robot3d"]
    t = np.linspace(0.0, 1.0, 21)
    q = np.sin(np.outer(t, np.arange(1, 13)))
    fig = free_response_figure(model, t, q, np.cos(np.outer(t, np.arange(1, 13))), "demo")
    try:
        assert [ax.get_ylabel() for ax in fig.axes] == ["q [rad]", "q̇ [rad/s]", "q [m]", "q̇ [m/s]"]
        labels = [{ln.get_label() for ln in ax.get_lines()} for ax in fig.axes]
        assert "Δx₁" in labels[0] and "δL₁" not in labels[0] and labels[2] == {f"δL{s}" for s in "₁₂₃₄"}
    finally:
        plt.close(fig)


def test_accuracy_figure_names_the_unit(tmp_path, monkeypatch) -> None:
    from types import SimpleNamespace

    import softfmu.plotting as plotting

    seen = {}
    monkeypatch.setattr(plotting, "_save", lambda fig, path: seen.setdefault("y", fig.axes[0].get_ylabel()))
    pts = [
        SimpleNamespace(rtol=r, atol=r, substeps_per_step=k, state_error=e)
        for r, k, e in ((1e-3, 2, 1e-3), (1e-6, 9, 1e-6))
    ]
    study = {
        "points": pts,
        "scenario": "robot3d",
        "variants": [],
        "reference": {"rtol": 1e-10, "atol": 1e-12},
    }
    plotting.plot_accuracy(study, tmp_path / "a.png", 1e-3, load("robot3d").plant_model().error_unit())
    assert seen["y"] == "max |q_true − q_ref| over the run [rad and m combined]"
    assert load("planar").plant_model().error_unit() == "rad"
    assert load("robot3d").plant_model().input_unit() == "N·m and N"
    assert load("planar").plant_model().input_unit() == "N·m"


def test_compare_figure_units_colours_and_the_diverged_runs(models) -> None:
    """``softfmu scenario compare``'s figure: ‖e‖₂ and max |τ| with the plant's units, a colour
    per controller shared by both panels, a diverged run marked where it stopped and named so
    in the legend, a controller that could not be designed listed with its reason."""
    from softfmu.plotting import compare_figure

    t = np.linspace(0.0, 10.0, 101)
    traces = {
        "slotine_li": (t, 0.3 * np.exp(-t) + 0.01, np.r_[0.0, np.ones(100)]),  # τ(t0) = 0: a gap
        "pd_plus": (t[:40], np.exp(t[:40]), np.exp(2 * t[:40])),
    }
    rows = [
        {"controller": "slotine_li", "status": "ok"},
        {"controller": "pd_plus", "status": "diverged"},
        {"controller": "lqr", "status": "failed", "message": "no stabilizing solution"},
    ]
    windows = {"t_transient": 5.0, "t_dist": math.inf, "t_recover": 0.0}
    fig = compare_figure(traces, rows, models["robot3d"], windows, "robot3d")
    e_ax, tau_ax = fig.axes
    assert e_ax.get_ylabel() == "‖e(t)‖₂ [rad and m combined]"
    assert tau_ax.get_ylabel() == "max |τ(t)| [N·m and N]" and tau_ax.get_xlabel() == "t [s]"
    assert e_ax.get_yscale() == tau_ax.get_yscale() == "log"
    labels = e_ax.get_legend().get_texts()
    names = [x.get_text() for x in labels]
    assert "slotine li" in names and "pd plus (diverged at 3.9 s)" in names
    assert "lqr: failed (no stabilizing solution)" in names
    assert "RMS window [5, 10) s" in names
    colours = [{ln.get_label(): ln.get_color() for ln in ax.get_lines()} for ax in fig.axes]
    assert colours[0]["slotine li"] != colours[0]["pd plus (diverged at 3.9 s)"]
    for ax, own in zip(fig.axes, colours, strict=True):  # both panels: a colour per controller, an ×
        assert own["slotine li"] == colours[0]["slotine li"]
        marks = [ln for ln in ax.get_lines() if ln.get_marker() == "x"]
        assert len(marks) == 1 and marks[0].get_xdata()[0] == pytest.approx(3.9)
    tau_line = next(ln for ln in tau_ax.get_lines() if ln.get_label() == "slotine li")
    assert np.isnan(tau_line.get_ydata()[0])  # not floored to a tiny value that squashes the axis
    plt.close(fig)
