"""``softfmu scenario …``: the paper's scenarios run in the library (no FMI)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from ..cliutil import quiet_option, time_options, variant_option
from ..errors import ParameterError


def _overrides(args: argparse.Namespace) -> dict[str, Any]:
    """``--set`` pairs, then ``--stop-time`` and ``--step-size`` (experiment.stop, .step)."""
    from .scenario import parse_overrides

    out = parse_overrides(args.set)
    for key, option in (("experiment.stop", "stop_time"), ("experiment.step", "step_size")):
        value = getattr(args, option, None)
        if value is not None:
            out[key] = value
    return out


def _list(args: argparse.Namespace) -> int:
    """The scenarios, their variants and the SSP systems built from them (``softfmu list``)."""
    from ..cosim.generate import SYSTEMS, parameter_sets
    from .scenario import available, load

    print(
        "Scenarios (softfmu scenario run NAME [-v VARIANT]) and the SSP systems built from them\n"
        "(softfmu build; softfmu run ssp/SYSTEM.ssp [-v VARIANT]: a variant there is one of its\n"
        "parameter sets, nominal = none):\n"
    )
    for name in available():
        sc = load(name)
        print(f"{name:10s} {sc.title}")
        print(f"{'':10s} variants: {', '.join(sorted(sc.data.get('variants', {}))) or '–'}")
        for spec in (s for s in SYSTEMS if s.scenario == name):
            what = f"{name} -v {' -v '.join(spec.variants)}" if spec.variants else name
            sets = [v for v in parameter_sets(spec) if v != "nominal"]
            print(f"{'':10s} system {spec.name} = scenario {what}; its variants: {', '.join(sets) or '–'}")
    return 0


def _run(args: argparse.Namespace) -> int:
    from .report import run_scenario

    s = run_scenario(
        args.name,
        args.variant,
        args.out,
        _overrides(args),
        progress=not args.quiet,
        loop=args.loop,
        plots=not args.no_plots,
    )
    m = {k: (f"{v:.4g}" if v == v else "–") for k, v in s["metrics"].items() if isinstance(v, float)}
    short = " (–: the run stops before its window)" if "–" in m.values() else ""
    what = " ".join([s["scenario"], *s["variants"]])
    print(
        f"{what}: {' '.join(filter(None, (s['status'], s['message'])))}\n"
        f"  RMS error {m['rms_e']} (after the disturbance {m['rms_e_dist']}), "
        f"mean ‖e‖₂ {m['e_norm']} ({m['e_norm_dist']}){short}, "
        f"max ‖π̂‖ {m['pi_hat_max']}, max |τ| {m['tau_peak']}\n"
        f"  {s['t_end']:g} s simulated in {s['wall_s']:.2f} s: {s['real_time_factor']:.1f}x real time"
    )
    if args.animate:
        from ..animate import animate_csv

        csv = next(f for f in s["files"] if f.endswith(".csv"))
        s["files"].append(str(animate_csv(csv, fps=args.fps, max_frames=args.frames, quiet=args.quiet)))
    for f in s["files"]:
        print(f"  wrote {f}")
    return 0 if s["status"] == "ok" else 2


def _compare(args: argparse.Namespace) -> int:
    from ..plotting import plot_compare
    from .compare import compare, markdown_table
    from .scenario import load

    traces: dict[str, Any] = {}
    rows = compare(args.name, args.variant, args.error, overrides=_overrides(args), traces=traces)
    sc = load(args.name, args.variant, _overrides(args))
    model = sc.plant_model()
    table = markdown_table(rows, model.error_unit(), model.input_unit())
    print(table)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    tag = "_".join([args.name, *args.variant])
    (out / f"{tag}_compare.md").write_text(table + "\n", encoding="utf-8")
    (out / f"{tag}_compare.json").write_text(json.dumps(rows, indent=2, default=float), encoding="utf-8")
    title = (
        f"{' '.join([sc.name, *args.variant])}: every controller with the model off by ×{args.error:g} "
        "(each physical parameter)"
    )
    png = plot_compare(traces, rows, out / f"{tag}_compare.png", model, sc.windows(), title)
    for f in (f"{tag}_compare.md", f"{tag}_compare.json", png.name):
        print(f"wrote {out / f}")
    return 0


def _stability(args: argparse.Namespace) -> int:
    from ..sim.stability import loop_stability, max_stable_step
    from .scenario import load

    sc = load(args.name, args.variant, _overrides(args))
    plant, ctrl = sc.plant_model(), sc.controller()
    z = plant.pi() if ctrl.n_pi == len(plant.regressor_columns) else None
    scheme = sc.experiment.get("scheme", "jacobi")
    st = loop_stability(plant, ctrl, sc.h, z_star=z, scheme=scheme)
    h_max = max_stable_step(plant, ctrl, 1e-5, 1.0, scheme=scheme, z_star=z, n_grid=21)
    print(
        f"{sc.name} {' '.join(args.variant)} ({scheme}, at q = 0"
        f"{', π̂ = π(p)' if z is not None else ''}): spectral radius {st.rho:.6f} at h = {sc.h:g} s "
        f"({'stable' if st.stable else 'UNSTABLE'}, {st.n_neutral} neutral); "
        + (f"largest stable h ≈ {h_max:.3g} s" if h_max > 0 else "no stable h in [1e-05, 1] s")
    )
    return 0


def _point(text: str) -> tuple[float, float]:
    try:
        rtol, atol = (float(v) for v in text.split(","))
    except ValueError:
        raise ParameterError(f"--point needs RTOL,ATOL (e.g. 1e-6,1e-8), got {text!r}.") from None
    return rtol, atol


def _accuracy(args: argparse.Namespace) -> int:
    import sys

    from ..plotting import plot_accuracy
    from .accuracy import accuracy, markdown_table
    from .scenario import load

    sc = load(args.name, args.variant, _overrides(args))
    points = [_point(p) for p in args.point] or None
    if args.grid:
        own = sc.integrator_settings()
        grid = [*(points or [(own.rtol, own.atol)]), *((t, t) for t in (1e-7, 1e-6, 1e-5, 1e-4, 1e-3))]
        points = list(dict.fromkeys(grid))  # each point once, the given ones first
    study = accuracy(
        args.name,
        args.variant,
        points,
        overrides=_overrides(args),
        progress=lambda s: print(f"  run: {s}", file=sys.stderr, flush=True),
    )
    table = markdown_table(study)
    print(table)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    tag = "_".join([Path(args.name).stem, *args.variant])
    files = [
        out / f"{tag}_accuracy.md",
        out / f"{tag}_accuracy.json",
        plot_accuracy(
            study, out / f"{tag}_accuracy.png", sc.noise().q_std or None, sc.plant_model().error_unit()
        ),
    ]
    files[0].write_text(table + "\n", encoding="utf-8")
    study_json = dict(study, points=[p.as_dict() for p in study["points"]])
    files[1].write_text(json.dumps(study_json, indent=1, default=float), encoding="utf-8")
    for f in files:
        print(f"wrote {f}")
    return 0


#: the runs behind the scenario tables of docs/scenarios.md: (scenario, variants)
PAPER_RUNS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("planar", ()),
    ("planar", ("high",)),
    ("planar", ("high", "push")),
    ("pendulum", ()),
    ("pendulum", ("k4",)),
    ("pendulum", ("pcc",)),
    ("pendulum", ("k4", "pcc")),
    ("pendulum", ("consistent",)),
    ("pendulum", ("consistent", "k4")),
    ("pendulum", ("consistent", "k4", "pcc")),
    ("robot3d", ()),
    ("robot3d", ("paper",)),
    ("robot3d", ("paper_continuous",)),
    ("robot3d", ("continuous",)),
    ("robot3d", ("paper", "continuous")),
    ("planar", ("continuous",)),
    ("planar", ("high", "continuous")),
    ("planar", ("uniform",)),
    ("pendulum", ("continuous",)),
    ("pendulum", ("k4", "continuous")),
)
PAPER_COMPARISONS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("planar", ()),
    ("planar", ("high",)),
    ("pendulum", ()),
    ("pendulum", ("k4",)),
    ("pendulum", ("pcc",)),
    ("pendulum", ("k4", "pcc")),
    ("robot3d", ()),
)


#: the parameter sets of scenario 3 run through the native FMUs (the default and ``paper``)
FMU_SETS: tuple[str, ...] = ("nominal", "paper")

_METRIC_KEYS = ("rms_e", "rms_e_dist", "e_norm", "e_norm_dist", "e_dist_peak", "pi_hat_max", "tau_peak")


def _conditions(wall: float, cpu: float, load: tuple[float, float]) -> list[str]:
    """The cells wall time, CPU time and the 1-minute load average over the run."""
    return [f"{wall:.0f}", f"{cpu:.0f}", f"{load[0]:.1f}–{load[1]:.1f}"]


def _run_row(out: str, name: str, variants: tuple[str, ...], progress: bool) -> str:
    """One row of the runs table: ``softfmu scenario run NAME -v …`` with its files in ``out``."""
    from .report import run_scenario

    s = run_scenario(name, variants, out, progress=progress)
    m = s["metrics"]
    cells = [name, " ".join(variants) or "–", s["loop"], f"{s['h']:g}", s["status"]]
    cells += [f"{m[k]:.4g}" for k in _METRIC_KEYS]
    cells += [f"{s['real_time_factor']:.3g}", *_conditions(s["wall_s"], s["cpu_s"], s["load_average"])]
    return "| " + " | ".join(cells) + " |"


def _fmu_row(ssp: str, set_name: str, out: str, progress: bool, stop_time: float | None = None) -> str:
    """One row of scenario 3 through the native FMUs and softfmu's master (the set's step and
    exchange), with the library's metrics over the library run's rows (``paper``: every 20th
    step); writes ``native_<set>.npz`` (t, q_true, q_d, τ, π̂ at
    the library run's rows) and ``native_<set>_metrics.json`` into ``out``."""
    import os
    import time

    import numpy as np

    from ..cosim.master import run_ssp
    from ..cosim.result import CosimResult
    from ..progress import fraction_bar
    from .scenario import load

    bar = fraction_bar(f"{Path(ssp).name} {set_name}") if progress else None
    record = ("plant.q_true", "reference.q_d", "controller.tau", "controller.pi_hat")
    load0 = os.getloadavg()[0]
    t0, c0 = time.perf_counter(), time.process_time()
    res: Any = run_ssp(  # a CosimResult: the metrics read it as a closed-loop result
        ssp, set_name, stop_time=stop_time, algorithm=None, record=record, progress=bar, max_steps=10**6
    )
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    sc = load(res.info["scenario"], res.info["scenario_variants"])
    every = sc.record_every  # the rows of the library's run: the metrics are taken over them
    rows = CosimResult(res.t[::every], res.names, res.data[::every], res.status, res.message, res.info)
    m = sc.metrics(rows).as_dict()  # type: ignore[arg-type]  # read as a closed-loop result
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    arrays = {k.split(".")[1]: res[k][::every] for k in record}
    np.savez_compressed(folder / f"native_{set_name}.npz", t=res.t[::every], **arrays)
    info = {"status": res.status, "wall_s": wall, "cpu_s": cpu, "metrics": m, "h": res.info["h"]}
    (folder / f"native_{set_name}_metrics.json").write_text(json.dumps(info, indent=1, default=float))
    cells = [set_name, f"{res.info['algorithm']}, {res.info['h']:g} s", res.status]
    cells += [f"{m[k]:.4g}" for k in _METRIC_KEYS]
    cells += [f"{res.info['real_time_factor']:.3g}", *_conditions(wall, cpu, (load0, os.getloadavg()[0]))]
    return "| " + " | ".join(cells) + " |"


def _compare_block(name: str, variants: tuple[str, ...], error: float) -> str:
    from .compare import compare, markdown_table
    from .scenario import load

    model = load(name, variants).plant_model()
    table = markdown_table(compare(name, variants, error), model.error_unit(), model.input_unit())
    return "\n".join([f"### {name} {' '.join(variants)}", "", table, ""])


def _cost(task: tuple[Any, ...]) -> int:
    """A rough rank of a row's run time: scenario 3 at 0.25 ms or in the continuous loop (also
    through the FMUs) first, then scenario 3's other rows and the planar continuous ones."""
    words = {str(w) for w in task[1:] if isinstance(w, str)} | {
        w for a in task if isinstance(a, tuple) for w in a
    }
    if "robot3d" in words or task[0] is _fmu_row:
        return 3 if words & {"paper", "paper_continuous", "continuous"} else 2
    return 1 + bool(words & {"continuous", "uniform"})


def _paper(args: argparse.Namespace) -> int:
    """Every run and comparison of the tables in docs/scenarios.md; writes ``summary.md`` and the
    plots.  ``--jobs N`` runs N rows at a time in worker processes (printed in table order)."""
    from concurrent.futures import Future, ProcessPoolExecutor

    out = Path(args.out)
    jobs = int(args.jobs)
    if jobs < 1:
        raise ParameterError(f"--jobs must be at least 1, got {jobs}.")
    progress = not args.quiet and jobs == 1
    ssp = Path(args.ssp_dir) / "native" / "robot3d.ssp"
    times = "real time × | wall s | CPU s | load"
    sections: list[tuple[list[str], list[tuple[Any, ...]]]] = [
        (
            [
                "# The paper's scenarios, reproduced",
                "",
                "Wall and CPU time of each run's process, and the machine's 1-minute load average"
                " at its start and end.",
                "",
                "## Runs",
                "",
                "| scenario | variants | loop | h [s] | status | RMS e | RMS e after dist. | mean ‖e‖₂ "
                f"| mean ‖e‖₂ after | peak e after dist. | max ‖π̂‖ | max abs τ | {times} |",
                "|---" * 16 + "|",
            ],
            [(_run_row, str(out), name, variants, progress) for name, variants in PAPER_RUNS],
        )
    ]
    head = ["", f"## Scenario 3 through the native FMUs (`softfmu run {ssp} --parameter-set SET`)", ""]
    if ssp.exists():
        head += [
            "| set | exchange, step | status | RMS e | RMS e after dist. | mean ‖e‖₂ | mean ‖e‖₂ after "
            f"| peak e after dist. | max ‖π̂‖ | max abs τ | {times} |",
            "|---" * 14 + "|",
        ]
        sections.append((head, [(_fmu_row, str(ssp), s, str(out), progress) for s in FMU_SETS]))
    else:
        sections.append((head + [f"not run: {ssp} does not exist (`softfmu build` makes it)"], []))
    sections.append(
        (
            ["", f"## Adaptive vs fixed-gain baselines, every parameter of their model × {args.error}", ""],
            [(_compare_block, name, variants, args.error) for name, variants in PAPER_COMPARISONS],
        )
    )
    lines: list[str] = []
    pool = ProcessPoolExecutor(jobs) if jobs > 1 else None
    try:
        futures: list[list[Future[str]]] = []
        if pool is not None:  # the slow rows first, so that the last one to start is short
            order = sorted(
                ((i, j) for i, (_, tasks) in enumerate(sections) for j in range(len(tasks))),
                key=lambda ij: -_cost(sections[ij[0]][1][ij[1]]),
            )
            submitted = {ij: pool.submit(*sections[ij[0]][1][ij[1]]) for ij in order}
            futures = [[submitted[i, j] for j in range(len(tasks))] for i, (_, tasks) in enumerate(sections)]
        for i, (head, tasks) in enumerate(sections):
            lines += head
            print("\n".join(head), flush=True)
            for j, task in enumerate(tasks):
                row = futures[i][j].result() if pool is not None else task[0](*task[1:])
                lines.append(row)
                print(row, flush=True)
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
    print(f"wrote {out / 'summary.md'} and the plots next to it")
    return 0


def _singularity(args: argparse.Namespace) -> int:
    """The straight-configuration crossing in (φ, θ, δL) against (Δx, Δy, δL) (issue 13, item 4)."""
    import numpy as np

    from ..models.classical import straight_crossing
    from ..models.robot3d import SoftRobot3D
    from ..plotting import plot_singularity
    from .scenario import load

    model = load("robot3d").plant_model()
    assert isinstance(model, SoftRobot3D)
    t = np.linspace(args.t0, args.t1, args.points)
    runs = {eps: straight_crossing(model, eps, t) for eps in args.eps}
    print(
        "| ε [rad] | max abs τ (Δx, Δy, δL) | max abs τ (φ, θ, δL) | min abs det A_c,1 | max cond B_c "
        "| max cond B | max abs φ̇_d | max abs φ̈_d |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for eps, r in runs.items():
        print(
            f"| {eps:g} | {np.abs(r['tau']).max():.4g} | {np.abs(r['tau_c']).max():.4g} | "
            f"{np.abs(r['detA_c']).min():.3g} | {r['condB_c'].max():.3g} | {r['condB'].max():.3g} | "
            f"{np.abs(r['qcd_d'][:, 0]).max():.4g} | {np.abs(r['qcdd_d'][:, 0]).max():.4g} |"
        )
    out = Path(args.out)
    path = plot_singularity(
        runs,
        out / "singularity.png",
        "Segment 1 passing the straight shape at ε: Slotine–Li (Λ = 7, K_d = 13, exact model), robot\n"
        "0.01 rad behind on every Δx; solid: the classical (φ, θ, δL), dotted: the paper's (Δx, Δy, δL)",
    )
    print(f"wrote {path}")
    return 0


def _bench(args: argparse.Namespace) -> int:
    """Real-time factor of each scenario's monolithic run (best of --repeat)."""
    import time

    from .scenario import load

    for name, variants in (
        (n, tuple(v.split("+")) if v else ()) for n, v in (x.partition(":")[::2] for x in args.runs)
    ):
        sc = load(name, variants)
        best = best_cpu = float("inf")
        for _ in range(args.repeat):
            t0, c0 = time.perf_counter(), time.process_time()
            res = sc.run()
            best = min(best, time.perf_counter() - t0)
            best_cpu = min(best_cpu, time.process_time() - c0)
        # exchange steps, not recorded rows (a run may record every k-th step only)
        span = float(res.t[-1] - res.t[0])
        steps = max(1, round(span / sc.h))
        print(
            f"{name:9s} {'+'.join(variants) or '-':18s} {span:6.0f} s in {best:6.2f} s "
            f"(CPU {best_cpu:.2f} s): {span / best:6.1f}x real time, "
            f"{best / steps * 1e6:6.1f} µs per {sc.h * 1e3:g} ms step",
            flush=True,
        )
    return 0


def add_commands(sub: Any) -> None:
    p = sub.add_parser("scenario", help="the paper's scenarios in the library: list, run, compare, stability")
    ss = p.add_subparsers(dest="scenario_command", required=True)
    ls = ss.add_parser("list", help="the shipped scenarios, their variants and SSP systems (= softfmu list)")
    ls.set_defaults(func=_list)
    top = sub.add_parser("list", help="the scenarios, their variants and the SSP systems built from them")
    top.set_defaults(func=_list)
    pp = ss.add_parser(
        "paper", help="every run and comparison of docs/scenarios.md's tables (slow: the continuous rows)"
    )
    pp.add_argument("--out", default="out/paper")
    pp.add_argument("--error", type=float, default=1.5)
    pp.add_argument(
        "--jobs",
        type=int,
        default=1,
        help="rows run at a time in worker processes (default 1; no progress bars)",
    )
    quiet_option(pp)
    pp.add_argument(
        "--ssp-dir",
        default="ssp",
        help="where softfmu build put the SSPs (scenario 3 runs through SSP_DIR/native)",
    )
    pp.set_defaults(func=_paper)
    sg = ss.add_parser(
        "singularity", help="the classical (φ, θ, δL) model against (Δx, Δy, δL) through the straight shape"
    )
    sg.add_argument("--out", default="out")
    sg.add_argument(
        "--eps", type=float, nargs="+", default=[0.05, 0.01, 0.002], help="distances of the pass [rad]"
    )
    sg.add_argument("--t0", type=float, default=4.5)
    sg.add_argument("--t1", type=float, default=8.0)
    sg.add_argument("--points", type=int, default=351)
    sg.set_defaults(func=_singularity)
    bb = ss.add_parser("bench", help="real-time factor of the monolithic scenario runs")
    bb.add_argument(
        "runs",
        nargs="*",
        default=["robot3d", "planar", "planar:high", "pendulum", "pendulum:k4+pcc"],
        help="NAME or NAME:VARIANT+VARIANT",
    )
    bb.add_argument("--repeat", type=int, default=3)
    bb.set_defaults(func=_bench)
    for name, func, helptext in (
        ("run", _run, "run a scenario, write CSV, metrics and plots"),
        ("compare", _compare, "adaptive vs fixed-gain baselines with a wrong model"),
        ("stability", _stability, "sampled-loop spectral radius and largest stable step"),
        (
            "accuracy",
            _accuracy,
            "plant tolerances against a tight reference run (state error, metrics, cost)",
        ),
    ):
        c = ss.add_parser(name, help=helptext)
        c.add_argument("name", help="scenario name (softfmu list) or a TOML file")
        variant_option(c, "the scenario's variant (repeatable: applied in order)")
        time_options(c, "the scenario's", stop=name != "stability")
        c.add_argument(
            "--set",
            action="append",
            default=[],
            metavar="KEY=VALUE",
            help="override a scenario value, e.g. controller.Lambda=3",
        )
        if name != "stability":
            c.add_argument("--out", default="out", help="output folder")
        if name == "run":
            from ..cosim.cli import animation_options

            quiet_option(c)
            c.add_argument("--no-plots", action="store_true", help="no figures (<tag>.png, <tag>_shape.png)")
            c.add_argument("--animate", action="store_true", help="also write <tag>.gif: the backbone moving")
            animation_options(c)
            c.add_argument(
                "--loop",
                choices=("sampled", "continuous"),
                default=None,
                help="sampled (co-simulation) or continuous (controller inside the ODE); "
                "default: the scenario's",
            )
        if name == "accuracy":
            c.add_argument(
                "--point",
                action="append",
                default=[],
                metavar="RTOL,ATOL",
                help="tolerances to measure (repeatable; default: the scenario's own)",
            )
            c.add_argument(
                "--grid", action="store_true", help="also rtol = atol = 1e-7, 1e-6, 1e-5, 1e-4, 1e-3"
            )
        if name == "compare":
            c.add_argument(
                "--error",
                type=float,
                default=1.5,
                help="factor on every physical parameter of the controllers' model",
            )
        c.set_defaults(func=func)
