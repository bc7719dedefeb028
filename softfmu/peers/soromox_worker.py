"""The SoRoMoX side of ``softfmu bench --peers``: run by the Python that has SoRoMoX and jax (a
separate environment; this file imports nothing of softfmu), one JSON request per line on
stdin, one JSON answer per line on stdout.

The robot: n constant-strain links (SoRoMoX's PCS), each 1 m long with 1 kg spread along it
(a solid rod of radius 2 cm), the strains κ_y, κ_z, σ_x active (bending and stretch: the
piecewise-constant-curvature robot), the rotational strains scaled by the link length (so
they are bending angles), stiffness 1 and damping 0.1 on every active coordinate, gravity
9.81 m/s² along the undeformed rod (hanging).

Requests: ``{"cmd": "setup", "n", "y0", "t_end", "dt", "rtol", "atol", "ref_rtol"}`` builds
the model, compiles f and the free response, and computes the tight reference;
``{"cmd": "f", "number"}`` times ``number`` forward-dynamics calls inside one compiled loop
(µs per call, the best of `blocks` loops); ``{"cmd": "sim", "number", "rtol", "atol"}`` times the
free response (Tsit5, PID step-size control, saved at every output point; ms, the best of
``number`` runs) and reports its steps and
its largest deviation from the reference over the outputs; ``{"cmd": "quit"}``.
"""

from __future__ import annotations

import json
import os
import sys
import time
from typing import Any

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import diffrax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import soromox as sx  # noqa: E402
from soromox.systems.components import LinkSpec  # noqa: E402
from soromox.systems.pcs.structures import PCSStructure  # noqa: E402

RADIUS, LENGTH, MASS = 0.02, 1.0, 1.0


def build(n: int):  # type: ignore[no-untyped-def]
    rho = MASS / (np.pi * RADIUS**2 * LENGTH)
    links = [
        LinkSpec.circular(
            length=LENGTH,
            radius=RADIUS,
            density=rho,
            reference_strain=[0, 0, 0, 1, 0, 0],
            stiffness=jnp.eye(6),
            damping=0.1 * jnp.eye(6),
        )
        for _ in range(n)
    ]
    sel = jnp.array([False, True, True, True, False, False] * n)
    structure = PCSStructure(strain_selector=sel, scale_rotational_basis_by_length=True)
    return sx.PCS.from_links(links, structure=structure, gravity=jnp.array([0.0, 0.0, 9.81]))


class Worker:
    def setup(self, n: int, y0: list, t_end: float, dt: float, ref_rtol: float, **_: object) -> dict:
        t0 = time.process_time()
        self.robot = robot = build(n)
        self.y0 = jnp.asarray(y0, dtype=float)
        self.ts = jnp.asarray(np.arange(1, int(round(t_end / dt)) + 1) * dt)
        self.ts = self.ts.at[-1].set(t_end)
        self.t_end = t_end
        term = diffrax.ODETerm(lambda t, y, args: robot.forward_dynamics(t, y))
        self.term = term

        def loop(y, k):  # noqa: ANN001, ANN202
            def body(i, acc):  # noqa: ANN001, ANN202
                return acc + robot.forward_dynamics(0.0, y + 1e-12 * i)

            return jax.lax.fori_loop(0, k, body, jnp.zeros_like(y))

        self.f_loop = jax.jit(loop, static_argnums=1)

        def solve(y0, rtol, atol, solver):  # noqa: ANN001, ANN202
            sol = diffrax.diffeqsolve(
                term,
                solver,
                0.0,
                t_end,
                1e-3,
                y0,
                saveat=diffrax.SaveAt(ts=self.ts),
                stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol),
                max_steps=1_000_000,
            )
            return sol.ys, sol.stats["num_accepted_steps"], sol.stats["num_rejected_steps"]

        self.sim = jax.jit(lambda y0, rtol, atol: solve(y0, rtol, atol, diffrax.Tsit5()))
        ref = jax.jit(lambda y0, rtol, atol: solve(y0, rtol, atol, diffrax.Dopri8()))
        ys, _, _ = ref(self.y0, ref_rtol, ref_rtol * 1e-2)
        self.ref = np.asarray(ys)
        jax.block_until_ready(self.f_loop(self.y0, 1000))
        compile_s = time.process_time() - t0
        return {"compile_s": compile_s, "nq": int(robot.num_active_strains)}

    def f(self, number: int, blocks: int = 3, **_: object) -> dict:
        jax.block_until_ready(self.f_loop(self.y0, number))
        best = float("inf")
        for _i in range(blocks):
            t0 = time.process_time()
            jax.block_until_ready(self.f_loop(self.y0, number))
            best = min(best, time.process_time() - t0)
        return {"us": best / number * 1e6}

    def sim_run(self, number: int, rtol: float, atol: float, **_: object) -> dict:
        out = self.sim(self.y0, rtol, atol)
        jax.block_until_ready(out)
        best = float("inf")
        for _i in range(number):
            t0 = time.process_time()
            out = self.sim(self.y0, rtol, atol)
            jax.block_until_ready(out)
            best = min(best, time.process_time() - t0)
        ms = best * 1e3
        ys, acc, rej = out
        nq = self.y0.size // 2
        err = float(np.abs(np.asarray(ys)[:, :nq] - self.ref[:, :nq]).max())
        return {"ms": ms, "accepted": int(acc), "rejected": int(rej), "err": err}


def main() -> None:
    w = Worker()
    for line in sys.stdin:
        req = json.loads(line)
        cmd = req.pop("cmd")
        if cmd == "quit":
            break
        try:
            handler: Any = {"setup": w.setup, "f": w.f, "sim": w.sim_run}[cmd]
            ans = handler(**req)
        except Exception as exc:  # the driver reports it and skips the peer
            ans = {"error": f"{type(exc).__name__}: {exc}"}
        print(json.dumps(ans), flush=True)


if __name__ == "__main__":
    main()
