"""The continuous-time closed loop of Theorem 1 as one stiff ODE, and its ROS34PW2 step kernel.

State z = (q, q̇, π̂, t) of the plant (nq coordinates), the Slotine–Li estimate (n_π) and time;
input w = (n_q, n_q̇, f_ext) held over an output interval (measurement noise on the nc
controlled coordinates, tip forces).  With y = (q[:nc] + n_q, q̇[:nc] + n_q̇) the measurement
and the reference q_d,j(t) = c_j + a_j sin(ω_j t + φ_j) evaluated inside the right-hand side:

    v, Yᵀσ, A_c = law(y, q_d, q̇_d, q̈_d, π̂)        (the controller model's compiled law)
    τ = A_c⁻¹ v                                       (exact inverse: no damping near singular A)
    F = A(q) τ + J_tipᵀ f_ext − C q̇ − G − K q − D q̇   (the plant's generalized force)
    ż = (q̇, B(q)⁻¹ F, K_π Yᵀσ, 1)

The step is the plant's ROS34PW2 W-method (:mod:`softfmu.symbolic.kernels`) on z, with
W = [[0, I, 0, 0], [B⁻¹ ∂F/∂q, B⁻¹ ∂F/∂q̇, 0, 0], 0, 0]: ∂F/∂q, ∂F/∂q̇ are exact (CasADi's
algorithmic derivatives, kernel ``W``), so they contain the law's K_d, K_d Λ and B̂ Λ
feedback that makes the loop stiff with point masses; the slow adaptation and time rows stay
explicit.  A W-method keeps order 3 for any W, so W is evaluated once per output interval (at
its start) and reused by every substep (the Jacobian is the expensive part).  A stage
(I/(hγ) − W) u = r reduces to

    (B − hγ ∂F/∂q̇ − h²γ² ∂F/∂q) u_v = hγ (B r_v + hγ ∂F/∂q r_q),   u_q = hγ (r_q + u_v),
    u_π = hγ r_π,  u_t = hγ r_t

with a QR factorisation (the matrix is not symmetric) once per step.  Every numeric value
(plant parameters, gains, the controller's model parameters, reference coefficients) is in
the parameter vector, so one compiled kernel serves every scenario of the same models.

The kernel is built from the plant's and the controller's cached CasADi functions; its cache
folder is keyed by the models' kernel hash and this file's content.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca

from .. import ros34pw2 as tab
from ..fileio import write_atomic
from ..runtime.cache import KernelSet, _signature, cache_root, source_hash
from ..symbolic.linalg import chol_solve

SX = ca.SX


@dataclass(frozen=True)
class LoopLayout:
    """Sizes of the closed loop (nq plant coordinates, nc controlled, n_π estimates, nu inputs,
    n_ext tip-force entries, n_p / n_pc plant / controller parameters, n_g gravity direction)."""

    nq: int
    nc: int
    n_pi: int
    nu: int
    n_ext: int
    n_p: int
    n_pc: int
    n_g: int

    @property
    def nz(self) -> int:
        return 2 * self.nq + self.n_pi + 1

    @property
    def nw(self) -> int:
        return 2 * self.nc + self.n_ext

    @property
    def n_const(self) -> int:
        """p_plant, Λ, K_d, K_π, ĝ, p_controller, and (c, a, ω, φ) of each reference channel."""
        return self.n_p + 2 * self.nc + self.n_pi + self.n_g + self.n_pc + 4 * self.nc


def _qr_solve(Q: SX, R: SX, b: SX) -> SX:
    """x with Q R x = b (R upper triangular), written out."""
    n = R.shape[0]
    y = Q.T @ b
    x = [SX(0)] * n
    for i in reversed(range(n)):
        x[i] = (y[i] - sum((R[i, k] * x[k] for k in range(i + 1, n)), SX(0))) / R[i, i]
    return ca.vertcat(*x)


def build(
    terms: ca.Function, law: ca.Function, nc: int, name: str
) -> tuple[dict[str, ca.Function], LoopLayout]:
    """``rhs(z, w, c) -> zdot`` and ``step(z, w, c, h) -> (z_new, err)`` of the loop of the
    plant with ``terms`` under the Slotine–Li ``law`` (of the controller's model)."""
    nq = terms.size1_in(0)
    n_p = terms.size1_in(2)
    i_B, i_Cqd, i_G, i_A, i_J, i_K, i_D = (
        terms.name_out().index(k) for k in ("B", "Cqd", "G", "A", "J_tip", "K", "D")
    )
    nu = terms.size2_out(i_A)
    n_ext = terms.size1_out(i_J)
    n_pi = law.size1_in(5)
    n_g = law.size1_in(8)
    n_pc = law.size1_in(9)
    lay = LoopLayout(nq, nc, n_pi, nu, n_ext, n_p, n_pc, n_g)

    z, w, c = SX.sym("z", lay.nz), SX.sym("w", lay.nw), SX.sym("c", lay.n_const)
    q, qd, pi_hat, t = z[:nq], z[nq : 2 * nq], z[2 * nq : 2 * nq + n_pi], z[lay.nz - 1]
    n_q, n_qd, f_ext = w[:nc], w[nc : 2 * nc], w[2 * nc :]
    at = 0

    def take(k: int) -> SX:
        nonlocal at
        out = c[at : at + k]
        at += k
        return out

    p, lam, kd, kpi, gdir, pc = take(n_p), take(nc), take(nc), take(n_pi), take(n_g), take(n_pc)
    ref = ca.reshape(take(4 * nc), nc, 4)  # columns c, a, ω, φ
    arg = ref[:, 2] * t + ref[:, 3]
    q_d = ref[:, 0] + ref[:, 1] * ca.sin(arg)
    qd_d = ref[:, 1] * ref[:, 2] * ca.cos(arg)
    qdd_d = -ref[:, 1] * ref[:, 2] ** 2 * ca.sin(arg)

    y_q = q[:nc] + n_q
    v, ysig, A_c, _ = law(y_q, qd[:nc] + n_qd, q_d, qd_d, qdd_d, pi_hat, lam, kd, gdir, pc)
    A_c = ca.reshape(A_c, nc, nu)  # nc == nu for a square actuation
    tau = ca.solve(A_c, v)
    T = terms(q, qd, p)
    B, A_p, J_tip = T[i_B], ca.reshape(T[i_A], nq, nu), ca.reshape(T[i_J], n_ext, nq)
    F = A_p @ tau + J_tip.T @ f_ext - T[i_Cqd] - T[i_G] - T[i_K] @ q - T[i_D] @ qd
    F_q, F_v = ca.jacobian(F, q), ca.jacobian(F, qd)
    cse = {"cse": True}
    fns: dict[str, ca.Function] = {}
    qdd = ca.solve(B, F)  # only for rhs (the step uses the factorised form below)
    zdot = ca.vertcat(qd, qdd, kpi * ysig, SX(1))
    fns["rhs"] = ca.Function(f"{name}_rhs", [z, w, c], [zdot], ["z", "w", "c"], ["zdot"], cse)
    fns["tau"] = ca.Function(
        f"{name}_tau",
        [z, w, c],
        [tau, q_d - y_q, q_d, qd_d, qdd_d],
        ["z", "w", "c"],
        ["tau", "e", "q_d", "qd_d", "qdd_d"],
        cse,
    )

    fns["W"] = ca.Function(f"{name}_W", [z, w, c], [B, F_q, F_v], ["z", "w", "c"], ["B", "F_q", "F_v"], cse)

    # -- the ROS34PW2 step, as in symbolic/kernels.py: a start (f, factor), f, a stage solve.
    # W's matrices come in behind the constants (p = (c, B, ∂F/∂q, ∂F/∂q̇), column-major): the
    # caller evaluates ``W`` once per output interval and every substep of it reuses them
    h = SX.sym("h")
    hg = h * tab.GAMMA
    cw = SX.sym("cw", lay.n_const + 3 * nq * nq)
    c0, Bw, Fqw, Fvw = (
        cw[: lay.n_const],
        *(
            ca.reshape(cw[lay.n_const + k * nq * nq : lay.n_const + (k + 1) * nq * nq], nq, nq)
            for k in range(3)
        ),
    )
    Qm, Rm = ca.qr(Bw - hg * Fvw - hg**2 * Fqw)
    qdd_c = chol_solve(B, F)
    f_c = ca.vertcat(qd, qdd_c, kpi * ysig, SX(1))
    f_cw = ca.Function("f", [z, w, c], [f_c])(z, w, c0)
    start = ca.Function(f"{name}_step_start", [z, w, cw, h], [f_cw, Qm, Rm, Bw, Fqw], cse)
    dyn = ca.Function(f"{name}_step_dyn", [z, w, cw], [f_cw], cse)
    r, Qs, Rs, Bs, Fqs = (
        SX.sym("r", lay.nz),
        SX.sym("Q", nq, nq),
        SX.sym("R", nq, nq),
        SX.sym("B", nq, nq),
        SX.sym("Fq", nq, nq),
    )
    rq, rv, rrest = r[:nq], r[nq : 2 * nq], r[2 * nq :]
    uv = _qr_solve(Qs, ca.triu(Rs), hg * (Bs @ rv + hg * (Fqs @ rq)))
    stage = ca.Function(
        f"{name}_step_stage", [r, Qs, Rs, Bs, Fqs, h], [ca.vertcat(hg * (rq + uv), uv, hg * rrest)], cse
    )
    Z, W, C, H = (ca.MX.sym(s, k) for s, k in (("z", lay.nz), ("w", lay.nw), ("p", cw.numel()), ("h", 1)))
    f0, Qv, Rv, Bv, Fqv = start(Z, W, C, H)
    U: list[ca.MX] = []
    for i in range(tab.STAGES):
        zi = Z + sum((a * U[j] for j, a in enumerate(tab.A[i]) if a != 0.0), ca.MX.zeros(lay.nz))
        fi = f0 if i == 0 else dyn(zi, W, C)
        ri = fi + sum((cc / H * U[j] for j, cc in enumerate(tab.C[i]) if cc != 0.0), ca.MX.zeros(lay.nz))
        U.append(stage(ri, Qv, Rv, Bv, Fqv, H))
    z_new = Z + sum((mi * U[i] for i, mi in enumerate(tab.M) if mi != 0.0), ca.MX.zeros(lay.nz))
    err_raw = sum((ei * U[i] for i, ei in enumerate(tab.E) if ei != 0.0), ca.MX.zeros(lay.nz))
    err = stage(err_raw / (H * tab.GAMMA), Qv, Rv, Bv, Fqv, H)  # Shampine's filter
    fns["step"] = ca.Function(
        f"{name}_step", [Z, W, C, H], [z_new, err], ["x", "u", "p", "h"], ["x_new", "err"]
    )
    return {k: _dense(f) for k, f in fns.items()}, lay


def _dense(f: ca.Function) -> ca.Function:
    """The same function with dense outputs (the runtime exchanges plain arrays)."""
    mx = f.is_a("MXFunction")
    ins: Any = f.mx_in() if mx else f.sx_in()
    res = f.call(ins)
    opts = {} if mx else {"cse": True}
    return ca.Function(f.name(), ins, [ca.densify(r) for r in res], f.name_in(), f.name_out(), opts)


def _file_hash() -> str:
    return hashlib.sha256(Path(__file__).read_bytes()).hexdigest()[:8]


class LoopKernelSet(KernelSet):
    """The loop's kernels (``rhs``, ``tau``, ``W``, ``step``) for one plant model and one controller
    model with its regressor variant, cached and compiled like a model's."""

    def __init__(self, plant: KernelSet, controller: KernelSet, variant: str = "auto") -> None:
        suffix = "" if variant == "auto" else f"_{variant}"
        kind = f"loop-{plant.kind}{plant.n}-{controller.kind}{controller.n}{suffix}"
        super().__init__(kind, 1, plant.requested)
        self.dir = cache_root() / f"{kind}-{source_hash()}-{_file_hash()}"
        self._plant, self._controller, self._law = plant, controller, "law" + suffix

    def _build_symbolic(self) -> None:
        import json
        import os

        terms = self._plant.casadi_function("terms")
        law = self._controller.casadi_function(self._law)
        nc = law.size1_in(0)
        fns, lay = build(terms, law, nc, self.kind.replace("-", "_"))
        self.dir.mkdir(parents=True, exist_ok=True)
        meta: dict[str, Any] = {"kind": self.kind, "n": 1, "functions": {}, "info": {"layout": lay.__dict__}}
        for key, f in fns.items():
            f.save(str(self.dir / f"{key}.casadi.tmp"))
            os.replace(self.dir / f"{key}.casadi.tmp", self.dir / f"{key}.casadi")
            meta["functions"][key] = _signature(f).to_meta()
        write_atomic(self.dir / "meta.json", json.dumps(meta, indent=1))

    @property
    def layout(self) -> LoopLayout:
        return LoopLayout(**self.info["layout"])
