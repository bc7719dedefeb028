"""``softfmu build | run | validate | info``: FMUs and SSP systems from the command line.

Malformed input ends with ``softfmu: error: <what, where>`` on stderr and exit status 1
(never a traceback; ``SOFTFMU_DEBUG=1`` shows one for internal errors).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..cliutil import parse_assignments, quiet_option, time_options, variant_option
from ..errors import SoftFMUError, did_you_mean
from ..variables import split_index
from .ssp import MAX_STEPS, SSPError


def _guard(fn: Callable[[argparse.Namespace], int]) -> Callable[[argparse.Namespace], int]:
    """Every failure becomes a message: SoftFMUError passes to softfmu.cli.main's handler,
    OS errors and anything unexpected are turned into one."""

    def run(args: argparse.Namespace) -> int:
        try:
            return fn(args)
        except (SoftFMUError, KeyboardInterrupt):
            raise
        except OSError as exc:
            raise SSPError(f"{exc.filename or ''}: {exc.strerror or exc}.".lstrip(": ")) from None
        except Exception as exc:
            if os.environ.get("SOFTFMU_DEBUG"):
                traceback.print_exc()
            raise SSPError(
                f"Internal error: {type(exc).__name__}: {exc} (SOFTFMU_DEBUG=1 shows the traceback)."
            ) from None

    return run


def _overrides(pairs: list[str]) -> dict[str, Any]:
    # a value that is not TOML stays a string (or a bad number: the master says so)
    return parse_assignments(pairs, "component.variable=VALUE", strings=True)


# -- build ------------------------------------------------------------------------------------
def _build(args: argparse.Namespace) -> int:
    from .generate import build_ssps, write_sources

    if args.sources_only:
        gens = write_sources(args.ssp_dir)
        print(f"wrote the sources of {len(gens)} SSP systems to {args.ssp_dir}/")
        return 0
    from ..fmu.build import build_all

    if args.segments:
        return _build_segments(args)
    paths = build_all(args.out)
    print(f"{len(paths)} FMUs and {Path(args.out) / 'README.md'}")
    ssps = build_ssps(args.ssp_dir, args.out)
    print(f"{len(ssps)} SSP systems: {', '.join(str(p) for p in ssps)} (folders beside them)")
    if args.kind == "both":  # the native twins of the same FMUs and systems (softfmu.native)
        from ..fmu.spec import default_specs
        from ..native.build import build_all_native
        from ..native.ssp import build_native_ssps

        twins = {p.stem: p for p in paths}
        native = build_all_native(twins, Path(args.out) / "native", default_specs())
        print(f"{len(native)} native FMUs in {Path(args.out) / 'native'}")
        ssps = build_native_ssps(args.ssp_dir, Path(args.out) / "native")
        print(f"{len(ssps)} native SSP systems: {', '.join(str(p) for p in ssps)}")
    return 0


def _build_segments(args: argparse.Namespace) -> int:
    """``softfmu build --segments N ...``: for each N the FMUs of scenario 3 on N segments
    (plant, Slotine–Li controller, reference; their native twins too with ``--kind both``) and
    the SSP system ``<ssp-dir>/robot3d_nN.ssp`` (native: ``<ssp-dir>/native/robot3d_nN.ssp``)."""
    import time

    from ..errors import ParameterError
    from ..fmu.build import build_all
    from .generate import build_segment_ssps, component_specs, scenario_of, segment_system

    bad = [n for n in args.segments if not 1 <= n <= MAX_SEGMENTS]
    if bad:
        raise ParameterError(f"--segments must be in 1..{MAX_SEGMENTS}, got {bad[0]}.")
    for n in dict.fromkeys(args.segments):
        t0, c0 = time.perf_counter(), time.process_time()
        specs = list(component_specs(scenario_of(segment_system(n), ())).values())
        paths = build_all(args.out, specs)
        t1, c1 = time.perf_counter(), time.process_time()
        gens = build_segment_ssps([n], args.ssp_dir, args.out)
        print(f"n = {n}: pythonfmu FMUs in {t1 - t0:.0f} s ({c1 - c0:.0f} s CPU of this process)", flush=True)
        if args.kind == "both":
            from ..native.build import build_all_native
            from ..native.ssp import build_native_ssps

            twins = {p.stem: p for p in paths}
            build_all_native(twins, Path(args.out) / "native", specs)
            build_native_ssps(args.ssp_dir, Path(args.out) / "native", gens=gens)
            t2, c2 = time.perf_counter(), time.process_time()
            print(
                f"n = {n}: native FMUs in {t2 - t1:.0f} s ({c2 - c1:.0f} s CPU of this process)", flush=True
            )
    return 0


#: the largest number of segments ``softfmu build --segments`` accepts
from ..params import ROBOT3D_MAX_SEGMENTS as MAX_SEGMENTS  # noqa: E402


# -- run --------------------------------------------------------------------------------------
class _Printer:
    """The FMUs' log messages on stderr: warnings at once (informational ones with
    ``--verbose``); errors and discarded steps at the end (:meth:`flush`), only those the
    message that ended the run does not already say, so that each error is said once.  On a
    terminal a message starts on a line of its own (a progress bar may hold the current one)."""

    def __init__(self, verbose: bool) -> None:
        self.verbose = verbose
        self.errors: list[Any] = []

    @staticmethod
    def _write(text: str) -> None:
        sys.stderr.write(("\n" if sys.stderr.isatty() else "") + f"{text}\n")
        sys.stderr.flush()

    def __call__(self, m: Any) -> None:
        if m.status in ("error", "fatal", "discard"):
            self.errors.append(m)
        elif m.status != "ok":
            self._write(str(m))
        elif self.verbose:
            sys.stderr.write(f"{m}\n")
            sys.stderr.flush()

    def flush(self, said: str = "") -> None:
        for m in self.errors:  # the master quotes an initialization error without its prefix
            if m.message.split(": initialization failed: ")[-1].rstrip(".") not in said:
                self._write(str(m))
        self.errors.clear()


def plant_model(unzipped: str | Path, params: dict[str, Any]) -> Any:
    """The library model of a softfmu plant FMU (unpacked in ``unzipped``) with the parameter
    values of a run; None if it is not a softfmu plant."""
    from ..models import MODELS

    metas = sorted(Path(unzipped).glob("resources/softfmu_*/fmu.json"))
    try:
        meta = json.loads(metas[0].read_text(encoding="utf-8")) if metas else {}
    except (OSError, ValueError):
        return None
    if meta.get("role") != "plant" or meta.get("model") not in MODELS:
        return None
    cls = MODELS[meta["model"]]
    vals = {}
    groups = {g["name"]: g for g in meta["groups"]}
    for f in cls.Params.FIELDS:
        g = groups[f.name]
        vals[f.name] = [float(params.get(n, s)) for n, s in zip(g["names"], g["start"], strict=True)]
    return cls(cls.Params(**vals))


def _json(o: Any) -> Any:
    try:
        return float(o)
    except (TypeError, ValueError):
        return str(o)


def write_outputs(
    res: Any, out: Path, tag: str, title: str, plots: bool = True, quiet: bool = False
) -> list[Path]:
    """CSV, summary JSON (info, metrics of the scenario) and the figures of a run."""
    from ..plotting import plot_closed_loop, plot_shape_trace
    from ..progress import fraction_bar

    out.mkdir(parents=True, exist_ok=True)
    csv = out / f"{tag}.csv"
    if res.info.get("csv") and Path(res.info["csv"]).resolve() == csv.resolve():
        files = [csv]  # written by the master as the run went
    else:
        big = len(res.t) * (len(res.names) + 1) > 2_000_000  # about a second of writing: show it
        files = [res.to_csv(csv, fraction_bar(f"writing {tag}.csv", quiet=quiet or not big))]
    summary: dict[str, Any] = {
        "status": res.status,
        "message": res.message,
        **{k: v for k, v in res.info.items() if k != "components"},
        "components": {
            c: {k: v for k, v in d.items() if k != "unzipped"}
            for c, d in res.info.get("components", {}).items()
        },
        "parameters": res.parameters,
    }
    windows = None
    if res.info.get("scenario"):
        from ..scenarios.segments import of_run

        try:
            sc = of_run(res.info)
            summary["metrics"] = sc.metrics(res).as_dict()
            windows = sc.windows()
        except (SoftFMUError, KeyError) as exc:
            summary["metrics_error"] = str(exc)
    need = ("reference.q_d", "plant.q_true", "controller.tau", "controller.pi_hat")
    if plots and not all(s in res for s in need):
        print(f"no figures: they need {', '.join(s for s in need if s not in res)} recorded")
    elif plots:
        plant = res.info.get("components", {}).get("plant", {})
        model = plant_model(plant["unzipped"], res.parameters.get("plant", {})) if plant else None
        files.append(plot_closed_loop(res, out / f"{tag}.png", title=title, model=model, windows=windows))
        if model is not None:
            files.append(plot_shape_trace(model, res, out / f"{tag}_shape.png", title=title))
    summary["files"] = [str(f) for f in files]
    js = out / f"{tag}_summary.json"
    js.write_text(json.dumps(summary, indent=2, default=_json), encoding="utf-8")
    files.append(js)
    return files


def _tag(args: argparse.Namespace, system: str, variant: str | None) -> str:
    """The run's file names: ``--tag``, or the system, the variant given and "gs" for Gauss–Seidel."""
    return args.tag or "_".join(
        x for x in (system, variant or "", "gs" if args.algorithm == "gauss-seidel" else "") if x
    )


def _run_ssp(args: argparse.Namespace, path: Path, label: str, variant: str | None, printer: _Printer) -> Any:
    from ..progress import fraction_bar
    from .master import run_ssp

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    return run_ssp(
        path,
        variant,
        stop_time=args.stop_time,
        step_size=args.step_size,
        start_time=args.start_time,
        algorithm=args.algorithm,
        order=args.order.split(",") if args.order else None,
        overrides=_overrides(args.set),
        progress=None if args.quiet else fraction_bar(f"{label} ({args.algorithm or 'its algorithm'})"),
        log=printer,
        allow_unconnected=args.allow_unconnected,
        record=args.record or None,
        allow_external=args.allow_external,
        max_steps=args.max_steps,
        csv=lambda system: out / f"{_tag(args, system or label, variant)}.csv",  # written as the run goes
    )


def _no_such_ssp(path: Path) -> SSPError:
    """A path that does not exist, with the built system it probably means (ssp/planar.ssp for
    "planar", ssp/pendulum_pcc.ssp for "pendulum")."""
    from .generate import SYSTEMS

    built = {s.name: Path("ssp") / f"{s.name}.ssp" for s in SYSTEMS}
    hit = did_you_mean(path.name.removesuffix(".ssp"), built).removeprefix(" Did you mean ").strip("'?")
    hint = f" Did you mean {str(built[hit])!r}?" if hit in built and built[hit].exists() else ""
    return SSPError(
        f"{path}: No such SSP (give an .ssp archive, a folder with SystemStructure.ssd, or an .ssd "
        f"file).{hint} Systems (softfmu list): {', '.join(built)}."
    )


def _run(args: argparse.Namespace) -> int:
    path = Path(args.ssp)
    if not path.exists():
        raise _no_such_ssp(path)
    label = path.name.removesuffix(".ssp")
    variant = one_variant(args)
    printer = _Printer(args.verbose)
    try:
        res = _run_ssp(args, path, label, variant, printer)
    except SoftFMUError as exc:
        printer.flush(str(exc))
        raise
    printer.flush(res.message)  # a diverged run's message says what the FMU logged
    name = res.info["system"] or label
    tag = _tag(args, name, variant)
    title = name
    if res.info.get("scenario"):
        from ..scenarios.segments import of_run

        title = of_run(res.info).title
    algorithm = res.info.get("algorithm", args.algorithm)
    title += f"\n{name}.ssp through the FMUs: variant {res.info['parameter_set'] or '-'}, {algorithm}"
    files = write_outputs(res, Path(args.out), tag, title, plots=not args.no_plots, quiet=args.quiet)
    i = res.info
    print(
        f"{label}: {res.status}{' (' + res.message + ')' if res.message else ''}; {i['steps_done']} of "
        f"{i['n_steps']} steps of {i['h']:g} s to t = {res.t[-1]:g} s in {i['loop_s']:.2f} s "
        f"({i['real_time_factor']:.1f}x real time"
        + (f"; {i['csv_s']:.2f} s of it writing the CSV" if i.get("csv_s", 0) >= 0.01 else "")
        + ")"
    )
    if args.animate:
        from ..animate import animate

        plant = res.info.get("components", {}).get("plant", {})
        model = plant_model(plant["unzipped"], res.parameters.get("plant", {})) if plant else None
        if model is None or "plant.q_true" not in res:
            print("no animation: it needs a softfmu plant named 'plant' with plant.q_true recorded")
        else:
            gif = Path(args.out) / f"{tag}.gif"
            q = res["plant.q_true"]
            kw = {
                "fps": args.fps,
                "max_frames": args.frames,
                "title": title,
                "quiet": args.quiet,
                "status": res.status,
            }
            files.append(animate(model, res.t, q, gif, **kw))
    for f in files:
        print(f"wrote {f}")
    if res.status == "interrupted":  # the rows so far are written; the exit status says why
        from .. import interrupts

        return interrupts.EXIT_STATUS.get(interrupts.pending, 130)
    return 0 if res.status == "ok" else 2


def one_variant(args: argparse.Namespace) -> str | None:
    """The single variant of ``softfmu run`` (an SSP applies one parameter set)."""
    if len(args.variant) > 1:
        raise SSPError(
            f"--variant: an SSP applies one variant (parameter set), got {len(args.variant)}: "
            f"{', '.join(args.variant)}."
        )
    return args.variant[0] if args.variant else None


def animation_options(p: Any) -> None:
    """The animation options of ``softfmu animate`` and of ``--animate`` on the run commands."""
    p.add_argument("--fps", type=int, default=20, help="frames per second of the playback (default 20)")
    p.add_argument(
        "--frames", type=int, default=200, help="the most frames, spread evenly over the run (200)"
    )


def _animate(args: argparse.Namespace) -> int:
    from ..animate import animate_csv, model_for

    model = model_for(args.model, args.segments) if args.model else None
    path = animate_csv(args.result, args.out, model, fps=args.fps, max_frames=args.frames, quiet=args.quiet)
    print(f"wrote {path}")
    return 0


_EXTERNAL_HELP = (
    "let the SSP use FMUs and parameter files outside its archive or folder (absolute paths, ..); "
    "only for an SSP you trust: an FMU runs native code"
)


# -- validate ---------------------------------------------------------------------------------
def validate_fmu(path: Path) -> list[str]:
    from fmpy.validation import validate_fmu as fmpy_validate

    try:
        return [str(p) for p in fmpy_validate(str(path))]
    except Exception as exc:
        return [f"cannot be read ({exc})"]


def validate_ssp(path: Path, allow_external: bool = False) -> tuple[list[str], list[str]]:
    """(problems, warnings) of an SSP: schema, structure against its FMUs, every parameter set,
    its FMUs; a softfmu-generated one also against the scenario data of now."""
    from .master import check_initialization, load_fmus
    from .ssp import check, open_ssp

    warnings: list[str] = []
    try:
        with open_ssp(path, allow_external) as system:
            warnings += system.warnings
            fmus = load_fmus(system)
            problems = check(system, fmus)
            if not problems:  # every parameter set's values, as the FMUs judge them
                problems += check_initialization(system, fmus)
            for c in system.components.values():
                problems += [f"{c.source}: {p}" for p in validate_fmu(c.path)]
            if system.scenario:
                warnings += _stale(system)
    except SSPError as exc:
        return [str(exc)], warnings
    return problems, warnings


def _stale(system: Any) -> list[str]:
    from .generate import SYSTEMS, generate

    spec = next((s for s in SYSTEMS if s.name == system.name), None)
    if spec is None:
        return []
    try:
        gen = generate(spec)
    except SoftFMUError as exc:
        return [f"cannot regenerate {system.name} from the scenario data: {exc}"]
    changed = [
        rel
        for rel, data in gen.files.items()
        if not (system.root / rel).is_file() or (system.root / rel).read_bytes() != data
    ]
    if changed:
        return [
            f"{system.name}: {', '.join(changed)} differ from what the scenario data generates now "
            "(run softfmu build)"
        ]
    return []


def _validate(args: argparse.Namespace) -> int:
    paths = [Path(p) for p in args.paths]
    if not paths:
        paths = [
            *sorted(Path(args.fmu_dir).glob("*.fmu")),
            *sorted(Path(args.fmu_dir).glob("native/*.fmu")),  # the native twins (softfmu.native)
            *sorted(Path(args.ssp_dir).glob("*.ssp")),
            *sorted(Path(args.ssp_dir).glob("native/*.ssp")),
        ]
        if not paths:
            raise SSPError(
                f"Nothing to validate in {args.fmu_dir}/ or {args.ssp_dir}/ (run softfmu build first)."
            )
    bad = 0
    for p in paths:  # every file is reported, whatever the ones before it were
        warnings: list[str] = []
        if not p.exists():
            problems = ["no such file or folder"]
        elif p.suffix.lower() == ".fmu":
            problems = validate_fmu(p)
        else:
            problems, warnings = validate_ssp(p, args.allow_external)
        for w in warnings:
            print(f"{p}: warning: {w}")
        if problems:
            bad += 1
            print(f"{p}: {len(problems)} problem{'s' if len(problems) > 1 else ''}:")
            for prob in problems:
                print(f"  {prob}")
        else:
            print(f"{p}: ok")
    if bad:
        print(f"softfmu: error: {bad} of {len(paths)} invalid", file=sys.stderr)
        return 1
    return 0


# -- info -------------------------------------------------------------------------------------
#: the coordinate an element is, in its description: "coordinate 3 (segment 1, δL): …"
_COORDINATE = re.compile(r"^coordinate \d+ \(segment \d+, ([^)]+)\)")


def _fmu_lines(info: Any, indent: str = "", values: dict[str, Any] | None = None) -> list[str]:
    """Ports and parameters grouped by vector; ``values``: what a parameter set sets (shown
    instead of the FMU's start values)."""
    from .ssp import ranges

    lines = []
    for caus in ("input", "output", "parameter"):
        vs = info.of(caus)
        if not vs:
            continue
        lines.append(f"{indent}{caus}s:")
        groups: dict[tuple[str, str], list[Any]] = {}
        for v in vs:  # one line per vector and unit: q[1,2,4,…] in rad, q[3,6,…] in m
            groups.setdefault((split_index(v.name)[0], v.unit), []).append(v)
        split = {name for name, _ in groups if sum(1 for n, _ in groups if n == name) > 1}
        width = max(24, *(len(ranges([m.name for m in g])) for g in groups.values()))
        for (name, _), members in groups.items():
            v0 = members[0]
            kinds = list(
                dict.fromkeys(
                    m.group(1) for m in map(_COORDINATE.search, (x.description for x in members)) if m
                )
            )
            of = f" ({', '.join(kinds)})" if name in split and kinds else ""
            starts = [(values or {}).get(m.name, m.start) for m in members]
            start = (
                starts[0]
                if len(set(starts)) == 1
                else ", ".join(str(s) for s in starts[:4]) + (", …" if len(starts) > 4 else "")
            )
            desc = v0.description.split(": ", 1)[-1] if ": " in v0.description else v0.description
            what = "value" if values and members[0].name in values else "start"
            shown = f"{what} {start}  " if start is not None else ""
            lines.append(
                f"{indent}  {ranges([m.name for m in members]):{width}s} {v0.type:8s} {v0.unit or '-':10s} "
                f"{shown}{desc}{of}"
            )
    return lines


def _info(args: argparse.Namespace) -> int:
    from .master import _parameters, load_fmus
    from .ssp import fmu_info, open_ssp, ranges

    p = Path(args.path)
    if p.suffix.lower() == ".fmu":
        info = fmu_info(p, str(p))
        print(f"{p}: {info.identifier} — {info.description}")
        if info.step_size:
            print(f"default step size {info.step_size:g} s")
        print("\n".join(_fmu_lines(info)))
        return 0
    with open_ssp(p) as system:
        fmus = load_fmus(system)
        first = system.default_parameter_set()
        applied = _parameters(system, fmus, first, {})
        print(f"{p}: system {system.name!r}" + (f" (scenario {system.scenario})" if system.scenario else ""))
        exp = f"start {system.start_time:g} s"
        if system.stop_time is not None:
            exp += f", stop {system.stop_time:g} s"
        if system.step_size is not None:
            exp += f", step {system.step_size:g} s"
        print(f"default experiment: {exp}")
        sets = system.parameter_sets()
        for s in sets:
            e = system.set_experiments.get(s)
            extra = ""
            if e is not None:
                extra = " " + " ".join(
                    x
                    for x in (
                        f"(scenario variants: {' '.join(e.variants)})" if e.variants else "",
                        f"step {e.step_size:g} s" if e.step_size else "",
                        f"stop {e.stop_time:g} s" if e.stop_time else "",
                        f"algorithm {e.algorithm}" if e.algorithm else "",
                    )
                    if x
                )
            print(f"variant {s!r}{extra}{' (shown below)' if s == first else ''}")
        for c in system.components.values():
            f = fmus[c.name]
            print(f"\ncomponent {c.name!r}: {c.source} ({f.identifier}) — {f.description}")
            bound = sorted({b.set_name for b in c.bindings})
            print(f"  variants (parameter sets): {', '.join(bound) or '-'}")
            print("\n".join(_fmu_lines(f, "  ", applied[c.name])))
        print("\nconnections:")
        groups: dict[tuple[str, str, str, str, float, float], list[tuple[str, str]]] = {}
        for k in system.connections:
            key = (
                k.start_element,
                split_index(k.start_connector)[0],
                k.end_element,
                split_index(k.end_connector)[0],
                k.factor,
                k.offset,
            )
            groups.setdefault(key, []).append((k.start_connector, k.end_connector))
        for (se, _, ee, _, fac, off), pairs in groups.items():
            tr = "" if (fac, off) == (1.0, 0.0) else f"  (x {fac:g} + {off:g})"
            print(f"  {se}.{ranges([a for a, _ in pairs])} -> {ee}.{ranges([b for _, b in pairs])}{tr}")
    return 0


def add_commands(sub: Any) -> None:
    """Register build, run, validate and info on the ``softfmu`` parser's sub-parsers."""
    b = sub.add_parser("build", help="build every FMU (fmus/) and the SSP systems of the scenarios (ssp/)")
    b.add_argument("--out", default="fmus", help="folder of the FMUs (default fmus)")
    b.add_argument("--ssp-dir", default="ssp", help="folder of the SSP systems (default ssp)")
    b.add_argument(
        "--kind",
        choices=("both", "pythonfmu"),
        default="both",
        help="both (default): the pythonfmu FMUs and SSPs and their native twins (<out>/native, "
        "<ssp-dir>/native); pythonfmu: only the former",
    )
    b.add_argument(
        "--segments",
        type=int,
        nargs="+",
        metavar="N",
        help="only scenario 3 on N segments (1..16; several values: 4 12 16): its plant, "
        "Slotine-Li controller and reference FMUs and the SSP system <ssp-dir>/robot3d_nN.ssp, "
        "both kinds unless --kind pythonfmu",
    )
    b.add_argument(
        "--sources-only",
        action="store_true",
        help="only regenerate the .ssd/.ssv sources from the scenario data (no FMUs, no archives)",
    )
    b.set_defaults(func=_guard(_build))

    a = sub.add_parser(
        "animate",
        help="write a GIF (or MP4) of the backbone moving, from a run's result CSV",
        description="Animate plant.q_true of a result CSV of softfmu run or softfmu scenario run. "
        "The model comes from the summary written beside the CSV, or from --model/--segments.",
    )
    a.add_argument("result", help="result CSV (time and plant.q_true[k] columns)")
    a.add_argument("--out", help="output .gif or .mp4 (default: the CSV's name with .gif)")
    a.add_argument("--model", help="the plant model (robot3d, planar, pendulum_pcc, pendulum_affine)")
    a.add_argument("--segments", type=int, default=1, help="segments of --model (default 1)")
    animation_options(a)
    quiet_option(a)
    a.set_defaults(func=_guard(_animate))

    r = sub.add_parser("run", help="run an SSP through the softfmu master; writes the CSV and the figures")
    r.add_argument("ssp", help="an .ssp archive, a folder with SystemStructure.ssd, or an .ssd file")
    variant_option(
        r, "the SSP's variant: one of its parameter sets (default: the first, nominal)", alias=True
    )
    time_options(r, "the SSP's (its variant's)")
    r.add_argument("--start-time", type=float, help="default: the SSP's start time")
    r.add_argument(
        "--algorithm",
        choices=("jacobi", "gauss-seidel"),
        default=None,
        help="default: the parameter set's (softfmu annotation), else jacobi",
    )
    r.add_argument("--order", help="Gauss–Seidel order, comma-separated (default: the SSD's element order)")
    r.add_argument(
        "--set", action="append", default=[], metavar="COMPONENT.VARIABLE=VALUE", help="override a parameter"
    )
    r.add_argument("--out", default="out", help="output folder (default out)")
    r.add_argument("--tag", help="file name stem of the outputs (default: system[_set][_gs])")
    r.add_argument(
        "--record",
        action="append",
        metavar="PATTERN",
        help="outputs to keep (plant.q_true, 'controller.*'; repeatable; default all; the figures need "
        "plant.q_true, reference.q_d, controller.tau and controller.pi_hat)",
    )
    r.add_argument("--no-plots", action="store_true", help="no figures (<tag>.png, <tag>_shape.png)")
    r.add_argument("--animate", action="store_true", help="also write <tag>.gif: the backbone moving")
    animation_options(r)
    r.add_argument("--allow-unconnected", action="store_true", help="run with unconnected inputs")
    r.add_argument("--allow-external", action="store_true", help=_EXTERNAL_HELP)
    r.add_argument(
        "--max-steps",
        type=int,
        default=MAX_STEPS,
        help=f"the most communication steps a run may take (default {MAX_STEPS}; against endless runs)",
    )
    quiet_option(r)
    r.add_argument("--verbose", action="store_true", help="show the FMUs' informational messages too")
    r.set_defaults(func=_guard(_run))

    v = sub.add_parser("validate", help="validate FMUs (fmpy) and SSPs (schemas, structure, FMUs)")
    v.add_argument(
        "paths",
        nargs="*",
        help="FMUs and SSPs (default: fmus/*.fmu, fmus/native/*.fmu, ssp/*.ssp, ssp/native/*.ssp)",
    )
    v.add_argument("--allow-external", action="store_true", help=_EXTERNAL_HELP)
    v.add_argument("--fmu-dir", default="fmus")
    v.add_argument("--ssp-dir", default="ssp")
    v.set_defaults(func=_guard(_validate))

    i = sub.add_parser(
        "info", help="an FMU's or SSP's ports, parameters (a line per unit), connections and variants"
    )
    i.add_argument("path")
    i.set_defaults(func=_guard(_info))
