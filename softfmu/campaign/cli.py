"""``softfmu campaign FILE``: run (or resume) a batch validation campaign and write its report."""

from __future__ import annotations

import argparse
import math
import signal
import sys
from pathlib import Path
from typing import Any

from ..cliutil import parse_assignments, quiet_option, time_options, variant_option
from ..errors import ParameterError


def add_commands(sub: Any) -> None:
    """Register ``campaign`` on the ``softfmu`` command's subparsers."""
    c = sub.add_parser(
        "campaign",
        help="run a batch validation campaign (parallel, resumable; local pool or Dask)",
        description="Run every missing run of a campaign file into its folder, then judge the "
        "acceptance criteria and write report.html / report.md.  Interrupt at any time: the same "
        "command continues where it stopped.  Exit status 0: every criterion passed; 3: a "
        "criterion failed; 130: interrupted.",
    )
    c.add_argument("file", help="campaign TOML file (see softfmu.campaign.spec)")
    c.add_argument("--out", help="campaign folder (default: out/campaigns/<name>)")
    c.add_argument("--workers", type=int, help="local pool processes (default: every core)")
    c.add_argument("--scheduler", metavar="ADDRESS", help="run on this dask.distributed scheduler instead")
    c.add_argument(
        "--backend", choices=("fmu", "native", "monolithic", "ssp"), help="override the file's back-end"
    )
    c.add_argument("--runs", type=int, help="override the file's number of runs (per grid point)")
    variant_option(c, "override the target's variants (an SSP target: its one parameter set)")
    time_options(c, "the target's")
    c.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a fixed value for every run, added to the file's [overrides] (e.g. controller.Lambda=3)",
    )
    c.add_argument(
        "--restart",
        action="store_true",
        help="start over: discard the folder's stored runs and the FMUs they ran on",
    )
    c.add_argument("--retry-failed", action="store_true", help="run errored and crashed runs again")
    c.add_argument("--report-only", action="store_true", help="only rewrite the report from the stored runs")
    c.add_argument(
        "--no-report",
        action="store_true",
        help="run and judge, but write no report (report.html, report.md, runs.csv, summary.json, "
        "figures; --report-only writes them later)",
    )
    quiet_option(c)
    c.add_argument(
        "--bench",
        action="store_true",
        help="measure throughput with 1 and 2 workers and the per-run overhead (temporary folders)",
    )
    c.set_defaults(func=_campaign)


def _load(args: argparse.Namespace) -> Any:
    from dataclasses import replace

    from .spec import load

    spec = load(args.file)
    if args.backend:
        spec = replace(spec, target=replace(spec.target, backend=args.backend))
    if args.runs:
        spec = spec.with_runs(args.runs)
    t = spec.target
    if args.variant and t.ssp is not None:
        if len(args.variant) > 1:
            raise ParameterError(
                f"--variant: an SSP target applies one variant (parameter set), got {len(args.variant)}: "
                f"{', '.join(args.variant)}."
            )
        t = replace(t, parameter_set=args.variant[0])
    elif args.variant:
        t = replace(t, variants=tuple(args.variant))
    for option in ("stop_time", "step_size"):
        value = getattr(args, option)
        if value is not None:
            if not (math.isfinite(value) and value > 0):
                raise ParameterError(f"--{option.replace('_', '-')} must be > 0 s, got {value!r}.")
            t = replace(t, **{option: value})
    fixed = parse_assignments(args.set, "KEY=VALUE (TOML value)", strings=t.ssp is not None)
    for key in fixed:
        if any(d.key == key for d in spec.parameters):
            raise ParameterError(
                f"--set {key}: the campaign file varies {key} in [parameters]; a key is varied or "
                "fixed, not both."
            )
    return replace(spec, target=t, overrides={**spec.overrides, **fixed})


def _campaign(args: argparse.Namespace) -> int:
    from .engine import CampaignInterrupted, run_campaign
    from .report import summarize, write_report

    spec = _load(args)
    if args.no_report and args.report_only:
        raise ParameterError("--no-report and --report-only exclude each other: give one.")
    if args.bench:
        from .bench import main as bench_main

        return bench_main(spec, workers=args.workers)
    folder = Path(args.out or Path("out") / "campaigns" / spec.name)
    if args.report_only:
        from .lock import FolderLock
        from .store import Store

        if not (folder / "runs.sqlite").is_file():
            raise ParameterError(f"{folder} holds no campaign runs (no runs.sqlite): nothing to report.")
        with FolderLock(folder, "softfmu campaign --report-only"):
            with Store(folder) as store:
                damaged = store.verify()
            for msg in damaged:
                print(f"softfmu campaign: {folder}: {msg}", file=sys.stderr)
            if damaged:
                print(
                    f"softfmu campaign: {len(damaged)} run(s) removed from the store; run the command "
                    "without --report-only to run them again",
                    file=sys.stderr,
                )
            path = write_report(spec, folder)
            _print_summary(summarize(spec, folder), path)
        return 0

    def on_term(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, on_term)
    try:
        out = run_campaign(
            spec,
            folder,
            workers=args.workers,
            scheduler=args.scheduler,
            progress=None if args.quiet else sys.stderr,
            retry_failed=args.retry_failed,
            restart=args.restart,
            report=not args.no_report,
        )
    except CampaignInterrupted as exc:
        o = exc.outcome
        print(
            f"softfmu campaign: interrupted; {sum(o.counts.values())} of {o.total} runs are stored in "
            f"{o.folder}; run the same command again to continue",
            file=sys.stderr,
        )
        return 130
    finally:
        signal.signal(signal.SIGTERM, old)
    print(f"{spec.name}: {out.ran} runs in {out.elapsed_s:.1f} s on {out.executor or 'nothing (all stored)'}")
    _print_summary(summarize(spec, folder), out.report)
    return 0 if out.passed in (True, None) else 3


def _print_summary(s: dict[str, Any], report: Path | None) -> None:
    counts = ", ".join(f"{v} {k}" for k, v in sorted(s["counts"].items()))
    print(f"  {s['stored']}/{s['runs']} runs stored: {counts}")
    for c in s["criteria"]:
        print(f"  {'PASS' if c['verdict'] else 'FAIL'}  {c['name']}: {c['rule']} ({c['passed']}/{c['runs']})")
    for m in ("rms_e", "rms_e_dist", "pi_hat_max"):
        q = s["metrics"][m]
        if q["n"]:
            print(f"  {m}: median {q['median']:.4g}, 95 % {q['p95']:.4g}, max {q['max']:.4g}")
    verdict = {True: "PASS", False: "FAIL", None: "no criteria"}[s["passed"]]
    print(f"  verdict: {verdict}")
    if report is not None:
        print(f"  report: {report}")
