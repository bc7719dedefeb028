"""The continuous-time closed loop (Theorem 1 as stated): plant, control law and adaptation law
integrated together as one stiff ODE (:mod:`.continuous_kernel`), no sampling of τ.

Rows are recorded every output interval h at t_k = t0 + k h, with the same names and meaning as
the sampled loop's (:mod:`.closed_loop`), so the metrics and figures are shared.  Measurement
noise is the plant's (one sample per output point, the same stream as the sampled loop at the
same h), held over the interval: the controller inside the right-hand side sees
q + n_k, q̇ + n′_k on [t_k, t_{k+1}).  The payload is the plant's disturbance, applied on the
intervals the sampled loop applies it on.  ``controller.tau`` at row k is τ(t_k).

Only the Slotine–Li law (and its model-free form, π̂ ≡ 0 with K_π = 0) is offered, with sine
and constant reference channels; A_c(q) is inverted exactly (the sampled controller damps it
near a singular A).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..control.reference import Reference
from ..control.slotine_li import SlotineLi
from ..errors import ParameterError, StateError
from ..runtime.integrator import Integrator, IntegratorSettings
from .closed_loop import ClosedLoopResult, SignalRecorder, signal_widths
from .continuous_kernel import LoopKernelSet
from .plant import Plant

_KERNELS: dict[tuple[str, int, str, int, str, str], LoopKernelSet] = {}


def loop_kernels(plant: Plant, controller: SlotineLi) -> LoopKernelSet:
    pk, ck = plant.model.kernels, controller.model.kernels
    key = (pk.kind, pk.n, ck.kind, ck.n, controller.variant, pk.requested)
    if key not in _KERNELS:
        _KERNELS[key] = LoopKernelSet(pk, ck, controller.variant)
    return _KERNELS[key]


def _reference_coefficients(reference: Reference) -> np.ndarray:
    """(c, a, ω, φ) per channel, column-major (the kernel's layout)."""
    rows = []
    for j, ch in enumerate(reference.channels):
        if ch.kind == "constant":
            rows.append((ch.offset, 0.0, 0.0, 0.0))
        elif ch.kind == "sine":
            rows.append((ch.offset, ch.amplitude, ch.omega, ch.phase))
        else:
            raise ParameterError(
                f"Continuous loop: reference channel {j + 1} has kind {ch.kind!r}; "
                "it supports 'sine' and 'constant'."
            )
    return np.asarray(rows, dtype=float).T.reshape(-1)


def simulate_continuous(
    plant: Plant,
    controller: SlotineLi,
    reference: Reference,
    h: float,
    t_end: float,
    settings: IntegratorSettings | None = None,
    progress: Callable[[float], None] | None = None,
    csv: str | Path | None = None,
) -> ClosedLoopResult:
    """Integrate the closed loop from the plant's and the controller's current state, recording
    every h up to t_end (settings: the loop integrator's tolerances; default the plant's).  The
    rows go to disk as the run goes; ``csv``: the result's CSV, also written as the run goes."""
    if not isinstance(controller, SlotineLi):
        raise ParameterError(
            "Continuous loop: the controller must be Slotine–Li (kind slotine_li or pd), "
            f"got {type(controller).__name__}."
        )
    if not (math.isfinite(h) and h > 0):
        raise ParameterError(f"Output interval h must be > 0 s, got {h!r}.")
    n_steps = int(round(t_end / h))
    if n_steps < 1:
        raise ParameterError(f"Stop time must be at least one interval h = {h:g} s, got {t_end!r}.")
    model = plant.model
    n, nc, nu = model.nq, controller.nq, controller.nu
    if reference.n != nc:
        raise ParameterError(f"Reference has {reference.n} channels, the controller {nc} coordinates.")
    if nc > n or nu != model.nu:
        raise ParameterError(
            f"Controller ({nc} coordinates, {nu} inputs) does not fit the plant "
            f"({n} coordinates, {model.nu} inputs)."
        )
    ks = loop_kernels(plant, controller)
    lay = ks.layout
    c = np.concatenate(
        [
            model.p,
            controller.Lambda,
            controller.Kd,
            controller.K_pi,
            controller.model.gravity_direction,
            controller.model.p,
            _reference_coefficients(reference),
        ]
    )
    if c.size != lay.n_const:
        raise ParameterError(f"Continuous loop: {c.size} constants for a kernel of {lay.n_const}.")
    settings = (settings or plant.integrator.settings).with_(velocity_error="absolute")
    lower = model.domain_lower()
    z_lower = None if lower is None else np.r_[lower, np.full(lay.n_pi + 1, -np.inf)]

    def check(z: np.ndarray) -> None:
        model.check_domain(z[: 2 * n])

    nq2 = n * n
    cw = np.concatenate([c, np.zeros(3 * nq2)])  # the step's p: constants, then W's B, ∂F/∂q, ∂F/∂q̇
    integ = Integrator(
        ks["step"].clone(),
        cw,
        settings,
        check if lower is not None else None,
        z_lower,
        ks.driver(),
    )
    out_fn = ks["tau"].clone()
    jac = ks["W"].clone()
    t0 = plant.t
    z = np.concatenate([plant.x, controller.pi_hat, [t0]])
    rec = SignalRecorder(signal_widths(n, nc, nu, lay.n_pi), csv)
    w = np.zeros(lay.nw)
    try:
        status, message = _integrate(
            plant, controller, z, w, c, cw, integ, out_fn, jac, rec, h, n_steps, progress
        )
    except BaseException:
        rec.abandon()
        raise
    st = integ.stats
    info = {"h": h, "scheme": "continuous", "substeps": st.accepted, "rejected": st.rejected}
    return rec.result(status, message, info)


def _integrate(
    plant: Plant,
    controller: SlotineLi,
    z: np.ndarray,
    w: np.ndarray,
    c: np.ndarray,
    cw: np.ndarray,
    integ: Integrator,
    out_fn: Any,
    jac: Any,
    rec: SignalRecorder,
    h: float,
    n_steps: int,
    progress: Callable[[float], None] | None,
) -> tuple[str, str]:
    """The output intervals, each row recorded: status and message."""
    n, nc = plant.model.nq, controller.nq
    nq2 = n * n
    L = rec.layout
    t0 = plant.t
    for k in range(n_steps + 1):
        t = t0 + k * h
        y = plant.y  # the measurement at t_k (drawn when the plant reached t_k)
        w[:nc] = y[:nc] - plant.x[:nc]
        w[nc : 2 * nc] = y[n : n + nc] - plant.x[n : n + nc]
        w[2 * nc :] = plant._f_dist if plant.disturbance.active(t, h) else 0.0
        tau, e, q_d, qd_d, qdd_d = out_fn(z, w, c)
        row = rec.writer.row()
        row[0] = t0 + h * k
        row[L["plant.q"]], row[L["plant.qd"]] = y[:n], y[n:]
        row[L["plant.q_true"]], row[L["plant.qd_true"]] = plant.x[:n], plant.x[n:]
        row[L["reference.q_d"]], row[L["reference.qd_d"]], row[L["reference.qdd_d"]] = q_d, qd_d, qdd_d
        row[L["controller.tau"]], row[L["controller.pi_hat"]], row[L["controller.e"]] = tau, z[2 * n : -1], e
        if k == n_steps:
            break
        try:
            if not np.isfinite(tau).all():
                raise StateError("The actuation τ is not finite (A(q) singular).")
            jac(z, w, c)  # W for every substep of this interval
            for i, m in enumerate(jac.outputs):
                cw[c.size + i * nq2 : c.size + (i + 1) * nq2] = m
            integ.set_parameters(cw)
            z = integ.advance(z, w, h)
        except StateError as exc:
            return "diverged", f"t = {t:.6g} s: {exc}"
        z[-1] = t0 + (k + 1) * h  # integer step counter: no accumulated rounding
        plant.x = z[: 2 * n].copy()
        plant.t = t0 + (k + 1) * h
        plant.y = plant._measure()
        controller.set_state(z[2 * n : -1])
        if progress is not None:
            progress((k + 1) / n_steps)
    return "ok", ""
