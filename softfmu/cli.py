"""The ``softfmu`` command."""

from __future__ import annotations

import argparse
import os
import signal
import sys
from pathlib import Path

from .errors import SoftFMUError

DESCRIPTION = (
    "Soft-robot models and their adaptive controller as FMI 2.0 co-simulation FMUs: run the "
    "paper's scenarios in the library (scenario run), build the FMUs and SSP systems (build), "
    "run them through the co-simulation master (run) and in batch campaigns (campaign). "
    "Start with: softfmu list."
)


def _demo(args: argparse.Namespace) -> int:
    import numpy as np

    from .models import SoftRobot3D
    from .params import Robot3DParams
    from .plotting import plot_free_response, plot_shapes_3d

    n = args.segments
    # scenario-3 segments (m = 1 kg, L0 = 1 m, k = 1, β = 0.1) with the rod inertia; the axial
    # stiffness is raised to 100 N/m so that gravity does not stretch the robot by tens of metres
    params = Robot3DParams.uniform(n, inertia=1.0 / 12.0, g=(0.0, 0.0, 9.81)).replace(
        k=np.tile([1.0, 1.0, 100.0], n)
    )
    robot = SoftRobot3D(params)
    q0 = np.tile([0.4, -0.3, 0.0], n)
    print(
        f"simulating the {n}-segment 3D robot, hanging, released from a bent state for {args.stop_time} s ..."
    )
    res = robot.simulate(q0, np.zeros(3 * n), args.stop_time, 1e-3)
    out = Path(args.out)
    E = np.array([robot.energy(q, qd)["E"] for q, qd in zip(res.q[::10], res.qd[::10], strict=True)])
    f1 = plot_free_response(
        robot,
        res.t,
        res.q,
        res.qd,
        out / "robot3d_free_response.png",
        f"3D PCC robot, {n} segments: free response",
    )
    idx = np.linspace(0, len(res.t) - 1, 9).astype(int)
    f2 = plot_shapes_3d(
        [robot.backbone(res.q[i]) for i in idx],
        [res.t[i] for i in idx],
        out / "robot3d_shapes.png",
        title="backbone shapes (gravity along +z, drawn downwards)",
        gravity_down_z=True,
        n_segments=n,
    )
    st = res.stats
    print(
        f"done: {st.accepted} substeps accepted, {st.rejected} rejected; energy {E[0]:.4f} J -> {E[-1]:.4f} J"
    )
    print(f"wrote {f1}\nwrote {f2}")
    return 0


def _bench(args: argparse.Namespace) -> int:
    from .bench import main as bench_main

    return bench_main(args)


def _env(args: argparse.Namespace) -> int:
    from .fmu.env import host_env_lines

    print("\n".join(host_env_lines()))
    return 0


def _mb(n: int) -> str:
    return f"{n / 1e6:.0f} MB" if n >= 1e6 else f"{n / 1e3:.0f} kB"


def _cache(args: argparse.Namespace) -> int:
    import time

    from .errors import ParameterError
    from .runtime.cachedir import cache_root
    from .runtime.cacheinfo import entries, prune

    if args.older_than is not None and not (args.older_than >= 0):
        raise ParameterError(f"--older-than must be a number of days ≥ 0, got {args.older_than:g}.")
    if args.older_than is not None and not args.prune:
        raise ParameterError("--older-than applies to --prune: give both (e.g. --prune --older-than 30).")
    if args.largest < 0:
        raise ParameterError(f"--largest must be a whole number ≥ 0, got {args.largest}.")
    if args.clear or args.prune:
        gone = prune(everything=args.clear, older_than_days=args.older_than or 0.0)
        what = "every entry" if args.clear else "the entries of other code versions"
        print(f"{cache_root()}: removed {what}: {len(gone)}, {_mb(sum(e.bytes for e in gone))}")
        return 0
    found = entries()
    cur = [e for e in found if e.current]
    old = [e for e in found if not e.current and not e.tests]
    tests = [e for e in found if e.tests]
    print(f"{cache_root()}: {len(found)} entries, {_mb(sum(e.bytes for e in found))}")
    print(f"  built by this code version: {len(cur)}, {_mb(sum(e.bytes for e in cur))}")
    if old:
        day = time.strftime("%Y-%m-%d", time.localtime(max(e.last_change for e in old)))
        print(
            f"  of other code versions: {len(old)}, {_mb(sum(e.bytes for e in old))} (newest {day}); "
            "softfmu cache --prune removes them"
        )
    if tests:
        print(f"  the tests' builds (tests/, pruned by the tests): {_mb(tests[0].bytes)}")
    for e in cur[: args.largest]:
        print(f"    {_mb(e.bytes):>7}  {e.path.name}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The ``softfmu`` command's parser, every sub-command registered."""
    parser = argparse.ArgumentParser(prog="softfmu", description=DESCRIPTION)
    sub = parser.add_subparsers(dest="command", required=True)
    d = sub.add_parser("demo", help="simulate the 3D robot and write plots")
    d.add_argument("--segments", type=int, default=4)
    d.add_argument(
        "--stop-time", type=float, default=3.0, metavar="SECONDS", help="simulated time (default 3)"
    )
    d.add_argument("--t-end", dest="stop_time", type=float, help=argparse.SUPPRESS)  # the old name
    d.add_argument("--out", default="out")
    d.set_defaults(func=_demo)
    b = sub.add_parser("bench", help="measure µs per dynamics evaluation and per integration step")
    b.add_argument("--segments", type=int, nargs="*", default=[1, 2, 4, 8])
    b.add_argument("--repeat", type=int, default=5)
    b.add_argument("--fmus-only", action="store_true", help="only the FMU step through fmpy")
    b.add_argument(
        "--kernels",
        action="store_true",
        help="only a model's f and step kernels, recursive against Lagrangian, per --segments "
        "(interleaved rounds: --repeat; the model: --model)",
    )
    b.add_argument(
        "--model",
        choices=("robot3d", "planar"),
        default="robot3d",
        help="--kernels: the 3D robot (default) or the planar one",
    )
    b.add_argument(
        "--lagrangian-max",
        type=int,
        default=8,
        metavar="N",
        help="--kernels: build the Lagrangian rival up to N segments (default 8; it compiles slowly)",
    )
    b.add_argument("--cosim-only", action="store_true", help="only the scenarios' SSPs through the master")
    b.add_argument(
        "--native",
        action="store_true",
        help="only the native FMUs beside the pythonfmu ones and the library (needs softfmu build)",
    )
    b.add_argument(
        "--breakdown",
        action="store_true",
        help="with --native: where the time of an exchange step goes (C loop against the master, "
        "per FMU call, kernels), per system (--system)",
    )
    b.add_argument(
        "--runs", type=int, default=3, help="co-simulation runs per system (fresh processes; best and median)"
    )
    b.add_argument(
        "--system",
        action="append",
        default=[],
        metavar="NAME[:VARIANT]",
        help="co-simulation: only this system (and variant; repeatable), e.g. planar:high",
    )
    b.add_argument(
        "--peers",
        action="store_true",
        help="only softfmu against SoRoMoX (installs nothing; skipped when SoRoMoX is not importable)",
    )
    b.add_argument("--peer-python", help="a Python that can import soromox (default $SOFTFMU_PEER_PYTHON)")
    b.add_argument("--rounds", type=int, default=5, help="--peers: interleaved rounds per segment count")
    b.set_defaults(func=_bench)
    e = sub.add_parser("env", help="print the environment lines C/C++ hosts need to run the FMUs")
    e.set_defaults(func=_env)
    c = sub.add_parser(
        "cache",
        help="what the kernel cache (~/.cache/softfmu, $SOFTFMU_CACHE) holds; --prune removes old versions",
        description="The compiled kernels are filed under a hash of the code that built them: each "
        "code version used adds its own entries, old ones are never read again. Without options: "
        "the cache's size, split into this code version's entries and the others'.",
    )
    c.add_argument("--prune", action="store_true", help="remove the entries of other code versions")
    c.add_argument(
        "--older-than",
        type=float,
        metavar="DAYS",
        help="with --prune: only those unchanged for DAYS days",
    )
    c.add_argument("--clear", action="store_true", help="remove every entry (rebuilt on next use)")
    c.add_argument("--largest", type=int, default=5, metavar="N", help="list this code's N largest entries")
    c.set_defaults(func=_cache)
    from .scenarios.cli import add_commands as scenario_commands

    scenario_commands(sub)
    from .cosim.cli import add_commands as cosim_commands  # build, run, validate, info

    cosim_commands(sub)
    from .campaign.cli import add_commands as campaign_commands

    campaign_commands(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from . import tempdirs

    tempdirs.sweep()  # what killed softfmu processes left in $TMPDIR
    old = signal.signal(signal.SIGTERM, _terminate)
    try:
        return int(args.func(args))
    except SoftFMUError as exc:
        print(f"softfmu: error: {exc}", file=sys.stderr)
        return 1
    except Terminated:
        print("softfmu: terminated (SIGTERM)", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print("softfmu: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # stdout's reader left (softfmu list | head): what it wanted, it has
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # (the flush at exit)
        return 141  # 128 + SIGPIPE, as a shell reports a writer its pipe stopped
    finally:  # the process's temporary folder goes at exit (unpacked FMUs are reused until then)
        signal.signal(signal.SIGTERM, old)


class Terminated(KeyboardInterrupt):
    """SIGTERM, turned into an exception so that every clean-up runs (exit status 143)."""


def _terminate(signum: int, frame: object) -> None:
    raise Terminated


if __name__ == "__main__":
    sys.exit(main())
