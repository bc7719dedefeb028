"""``softfmu bench --peers``: softfmu against SoRoMoX on the 3D robot, side by side in one run.

Installs nothing.  SoRoMoX (jax) runs in a Python of its own (``--peer-python``, default
``$SOFTFMU_PEER_PYTHON``, else this Python when it can import soromox), as a worker process
(:mod:`.soromox_worker`) pinned with ``taskset`` to the same core as this process, XLA on one
thread; without such a Python the peer part is skipped with a message.

Per segment count n, in interleaved rounds (softfmu, then SoRoMoX, then the ratio; each
figure of a round is the best of a few runs, the table gives the median over rounds and the
ratio's minimum and median over rounds).  Times are the process's CPU time
(``time.process_time``), not wall time: on a machine shared with other jobs a wall-clock block
that fits in one scheduler slice runs at full speed and a longer one does not, which would
favour whichever side has the shorter blocks.  XLA runs on one thread, so its CPU time is its
time:

* f: one forward-dynamics evaluation (softfmu: the compiled ``dyn`` kernel called from
  Python, median of blocks; SoRoMoX: ``forward_dynamics`` inside one compiled ``fori_loop``);
* the 1 s free response from rest in a bent state (:func:`initial_state`), zero inputs,
  output every 1 ms: softfmu ``simulate`` (method ``auto``) against SoRoMoX's Tsit5 (diffrax, PID control,
  ``SaveAt(ts=...)``).  Accuracy is matched: each run's largest |q − q_ref| over the outputs
  against its own model's tight reference (softfmu: scipy's DOP853 at rtol 1e-12 on the same
  dynamics kernel; SoRoMoX: diffrax's Dopri8 at rtol 1e-12); SoRoMoX runs at rtol 1e-6,
  atol 1e-8, softfmu at the loosest rtol of a ladder (atol = rtol/100) that is at least as
  accurate.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import BuildError, StateError
from ..models import SoftRobot3D
from ..params import Robot3DParams
from ..runtime.integrator import IntegratorSettings

WORKER = Path(__file__).with_name("soromox_worker.py")
T_END, DT = 1.0, 1e-3
PEER_TOL = (1e-6, 1e-8)
LADDER = (1e-5, 3e-6, 1e-6, 3e-7, 1e-7, 3e-8, 1e-8, 3e-9, 1e-9)
REF_RTOL = 1e-12
#: the largest 3D robot whose kernels this version builds in reasonable time
from ..params import ROBOT3D_MAX_SEGMENTS as MAX_SEGMENTS  # noqa: E402


def initial_state(n: int) -> np.ndarray:
    """(q, q̇): segment i bent by (0.1, −0.2)·(−1)^i rad, stretched 5 mm, at rest."""
    q = np.concatenate([np.array([0.1, -0.2, 0.005]) * (1 if i % 2 == 0 else -1) for i in range(n)])
    q[2::3] = 0.005
    return np.r_[q, np.zeros(3 * n)]


def peer_python(explicit: str | None) -> str | None:
    """The Python that can import soromox, or None."""
    for cand in (explicit, os.environ.get("SOFTFMU_PEER_PYTHON"), sys.executable):
        if not cand:
            continue
        try:
            ok = subprocess.run([cand, "-c", "import soromox, diffrax"], capture_output=True, timeout=300)
        except (OSError, subprocess.TimeoutExpired):
            continue
        if ok.returncode == 0:
            return cand
    return None


class Peer:
    """The SoRoMoX worker process."""

    def __init__(self, python: str, core: int | None) -> None:
        env = dict(os.environ)
        env["XLA_FLAGS"] = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
        env["OMP_NUM_THREADS"] = "1"
        cmd = [python, str(WORKER)]
        if core is not None and shutil.which("taskset"):
            cmd = ["taskset", "-c", str(core), *cmd]
        self.proc = subprocess.Popen(
            cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env, bufsize=1
        )

    def ask(self, **req: Any) -> dict[str, Any]:
        assert self.proc.stdin is not None and self.proc.stdout is not None
        self.proc.stdin.write(json.dumps(req) + "\n")
        self.proc.stdin.flush()
        line = self.proc.stdout.readline()
        if not line:
            raise BuildError("The SoRoMoX worker ended before it answered.")
        ans: dict[str, Any] = json.loads(line)
        if "error" in ans:
            raise BuildError(f"The SoRoMoX worker failed ({ans['error']}).")
        return ans

    def close(self) -> None:
        try:
            self.ask(cmd="quit")
        except (RuntimeError, OSError, ValueError):
            pass
        self.proc.wait(timeout=60)


class Ours:
    """softfmu's side for one n: the model, its reference, timings."""

    def __init__(self, n: int) -> None:
        from scipy.integrate import solve_ivp

        self.n = n
        self.robot = SoftRobot3D(Robot3DParams.uniform(n, inertia=1.0 / 12.0, g=(0.0, 0.0, 9.81)))
        self.x0 = initial_state(n)
        dyn = self.robot.kernels["dyn"].clone()
        u = np.zeros(self.robot.nu_total)
        t = np.arange(1, int(round(T_END / DT)) + 1) * DT

        def f(_t: float, x: np.ndarray) -> np.ndarray:
            return np.r_[x[3 * n :], dyn(x, u, self.robot.p)[0]]

        tol = {"rtol": REF_RTOL, "atol": REF_RTOL * 1e-2}
        ref = solve_ivp(f, (0, T_END), self.x0, method="DOP853", t_eval=t, **tol)
        if not ref.success:
            raise StateError(f"The softfmu reference run failed ({ref.message}).")
        self.ref = ref.y.T
        self.dyn = dyn
        for buf, v in zip(dyn.inputs, (self.x0, u, self.robot.p), strict=True):
            buf[:] = v

    def f_us(self, number: int, blocks: int = 15) -> float:
        """µs per call, the best of ``blocks`` blocks."""
        best = float("inf")
        for _ in range(blocks):
            t0 = time.process_time()
            for _ in range(number):
                self.dyn.eval()
            best = min(best, (time.process_time() - t0) / number)
        return best * 1e6

    def run(self, rtol: float) -> tuple[Any, float]:
        n = self.n
        s = IntegratorSettings(rtol=rtol, atol=rtol * 1e-2)
        tr = self.robot.simulate(self.x0[: 3 * n], self.x0[3 * n :], T_END, DT, settings=s)
        return tr, float(np.abs(tr.q[1:] - self.ref[:, : 3 * n]).max())

    def sim_ms(self, rtol: float, number: int) -> float:
        """ms per free response (``simulate`` alone), the best of ``number`` runs."""
        n, best = self.n, float("inf")
        s = IntegratorSettings(rtol=rtol, atol=rtol * 1e-2)
        q0, qd0 = self.x0[: 3 * n], self.x0[3 * n :]
        for _ in range(number):
            t0 = time.process_time()
            self.robot.simulate(q0, qd0, T_END, DT, settings=s)
            best = min(best, time.process_time() - t0)
        return best * 1e3


def _ratios(a: list[float], b: list[float]) -> str:
    r = [y / x for x, y in zip(a, b, strict=True)]
    return f"{min(r):.1f} / {statistics.median(r):.1f}"


def main_peers(args: argparse.Namespace) -> int:
    python = peer_python(getattr(args, "peer_python", None))
    if python is None:
        print(
            "SoRoMoX is not importable here (set --peer-python or SOFTFMU_PEER_PYTHON to a Python "
            "that has soromox and jax): peer benchmark skipped."
        )
        return 0
    core: int | None = None
    if hasattr(os, "sched_getaffinity"):
        core = max(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {core})
    rounds = max(1, args.rounds)
    print(f"softfmu against SoRoMoX ({python}), both pinned to core {core}, {rounds} interleaved rounds")
    rows = []
    for n in args.segments:
        if n > MAX_SEGMENTS:
            print(f"n = {n}: softfmu's 3D kernels stop at n = {MAX_SEGMENTS} here; SoRoMoX alone", flush=True)
            rows.append(_peer_only(python, core, n, rounds))
            print(json.dumps(rows[-1]), flush=True)
            continue
        ours = Ours(n)
        peer = Peer(python, core)
        try:
            setup = peer.ask(cmd="setup", n=n, y0=ours.x0.tolist(), t_end=T_END, dt=DT, ref_rtol=REF_RTOL)
            p_sim = peer.ask(cmd="sim", number=1, rtol=PEER_TOL[0], atol=PEER_TOL[1])
            rtol, (tr, err) = LADDER[-1], ours.run(LADDER[-1])
            for cand in LADDER:
                tr_c, err_c = ours.run(cand)
                if err_c <= p_sim["err"]:
                    rtol, tr, err = cand, tr_c, err_c
                    break
            f_a, f_b, s_a, s_b = [], [], [], []
            for _ in range(rounds):
                f_a.append(ours.f_us(500))
                f_b.append(peer.ask(cmd="f", number=100, blocks=5)["us"])
                s_a.append(ours.sim_ms(rtol, 3))
                s_b.append(peer.ask(cmd="sim", number=3, rtol=PEER_TOL[0], atol=PEER_TOL[1])["ms"])
        finally:
            peer.close()
        row = {
            "n": n,
            "f_softfmu_us": statistics.median(f_a),
            "f_soromox_us": statistics.median(f_b),
            "f_ratio": _ratios(f_a, f_b),
            "sim_softfmu_ms": statistics.median(s_a),
            "softfmu_rtol": rtol,
            "softfmu_steps": f"{tr.stats.accepted}+{tr.stats.rejected}",
            "softfmu_method": "DOPRI5" if tr.switched is None else f"ROS34PW2 from t = {tr.switched:.3g} s",
            "softfmu_err": err,
            "sim_soromox_ms": statistics.median(s_b),
            "soromox_steps": f"{p_sim['accepted']}+{p_sim['rejected']}",
            "soromox_err": p_sim["err"],
            "sim_ratio": _ratios(s_a, s_b),
            "soromox_compile_s": setup["compile_s"],
        }
        rows.append(row)
        print(json.dumps(row), flush=True)
    print()
    print(markdown(rows))
    return 0


def _peer_only(python: str, core: int | None, n: int, rounds: int) -> dict[str, Any]:
    peer = Peer(python, core)
    try:
        y0 = initial_state(n).tolist()
        setup = peer.ask(cmd="setup", n=n, y0=y0, t_end=T_END, dt=DT, ref_rtol=REF_RTOL)
        p_sim = peer.ask(cmd="sim", number=1, rtol=PEER_TOL[0], atol=PEER_TOL[1])
        f_b = [peer.ask(cmd="f", number=100, blocks=5)["us"] for _ in range(rounds)]
        s_b = [peer.ask(cmd="sim", number=3, rtol=PEER_TOL[0], atol=PEER_TOL[1])["ms"] for _ in range(rounds)]
    finally:
        peer.close()
    return {
        "n": n,
        "f_soromox_us": statistics.median(f_b),
        "sim_soromox_ms": statistics.median(s_b),
        "soromox_steps": f"{p_sim['accepted']}+{p_sim['rejected']}",
        "soromox_err": p_sim["err"],
        "soromox_compile_s": setup["compile_s"],
    }


def markdown(rows: list[dict[str, Any]]) -> str:
    lines = [
        "| n | f softfmu µs | f SoRoMoX µs | ratio min / median "
        "| 1 s response softfmu ms (rtol; steps; max err) "
        "| SoRoMoX Tsit5 ms (steps; max err) | ratio min / median |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        if "f_softfmu_us" not in r:
            lines.append(
                f"| {r['n']} | – | {r['f_soromox_us']:.1f} | – | – | {r['sim_soromox_ms']:.1f} "
                f"({r['soromox_steps']}; {r['soromox_err']:.1e}) | – |"
            )
            continue
        lines.append(
            f"| {r['n']} | {r['f_softfmu_us']:.2f} | {r['f_soromox_us']:.1f} | {r['f_ratio']} | "
            f"{r['sim_softfmu_ms']:.2f} ({r['softfmu_rtol']:g}; {r['softfmu_steps']} {r['softfmu_method']}; "
            f"{r['softfmu_err']:.1e}) | {r['sim_soromox_ms']:.1f} "
            f"({r['soromox_steps']}; {r['soromox_err']:.1e}) | {r['sim_ratio']} |"
        )
    return "\n".join(lines)
