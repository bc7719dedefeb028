"""The monolithic closed loop: plant, sampled controller and reference, exchanged exactly as
the co-simulation master exchanges them (so an FMU run can be compared with it sample by
sample).

Communication points t_k = t0 + k h (integer k).  At t_k the outputs of every component are
known: the plant's measured q, q̇ (noise sample k), the reference at t_k and the controller's
τ, π̂, e.  Then every component steps over [t_k, t_{k+1}]:

* ``jacobi`` (the default, what libcosim and ECOS do): every component reads the outputs at
  t_k.  The controller computes τ from the plant's output at t_k during its step, so its new
  τ is an output at t_{k+1}; the plant meanwhile uses the controller's output at t_k.  The
  loop therefore has one sample of computational delay (τ at t_0 is 0).
* ``gauss-seidel``: the controller steps first, from the plant's and the reference's outputs
  at t_k, and the plant then uses the τ it has just computed — no delay.  (In a master this is
  the order controller, plant, reference: the reference's output at t_k is the one it produced
  in the previous step, so it may step last.)

Recorded rows are the outputs at t_k (co-simulation semantics: ``controller.tau`` at row k
is the controller's output at t_k).  The controller sees the plant's first ``nq_c``
coordinates (the pendulum controller acts on θ0 of the affine plant).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..control.reference import Reference
from ..control.slotine_li import Controller
from ..errors import ParameterError, StateError
from ..fileio import atomic_path
from ..recording import BLOCK_ROWS, RowFile, RowWriter, thin_index
from .native_loop import BLOCK, NativeLoop, applies
from .plant import Plant

SCHEMES = ("jacobi", "gauss-seidel")
_BLOCK = BLOCK  # reference samples computed together (and the C loop's steps per call)


@dataclass
class ClosedLoopResult:
    """t (N+1,); signals["component.variable"] (N+1, size); status "ok" or "diverged".

    A result of :func:`simulate` or :func:`~softfmu.sim.continuous.simulate_continuous` keeps
    its rows on disk (``rows``, :mod:`softfmu.recording`): ``t`` and the signals are read-only
    memory maps of them, and :meth:`blocks`, :meth:`thinned` and :meth:`to_csv` read them in
    bounded blocks."""

    t: np.ndarray
    signals: dict[str, np.ndarray]
    status: str = "ok"
    message: str = ""
    info: dict[str, object] = field(default_factory=dict)
    rows: RowFile | None = field(default=None, repr=False, compare=False)
    layout: dict[str, slice] = field(default_factory=dict, repr=False, compare=False)

    @classmethod
    def recorded(
        cls, rows: RowFile, layout: dict[str, slice], status: str, message: str, info: dict[str, object]
    ) -> ClosedLoopResult:
        """A result over rows on disk: column 0 the time, ``layout`` each signal's columns."""
        a = rows.array
        return cls(a[:, 0], {n: a[:, sl] for n, sl in layout.items()}, status, message, info, rows, layout)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.signals[name]

    def __contains__(self, name: str) -> bool:
        return name in self.signals

    def columns(self) -> list[str]:
        """CSV column names: ``time`` then ``component.variable[k]`` (1-based)."""
        cols = ["time"]
        for name, v in self.signals.items():
            comp, var = name.split(".", 1)
            cols += [f"{comp}.{var}[{k + 1}]" for k in range(v.shape[1])]
        return cols

    def table(self) -> np.ndarray:
        return np.column_stack([self.t, *self.signals.values()])

    def _on_disk(self) -> bool:
        """The rows on disk are this result's signals (none replaced or added since)."""
        return self.rows is not None and list(self.signals) == list(self.layout)

    def blocks(
        self, names: Sequence[str], rows: int = BLOCK_ROWS
    ) -> Iterator[tuple[np.ndarray, dict[str, np.ndarray]]]:
        """(t, {name: values}) for consecutive blocks of at most ``rows`` rows, read from disk
        block by block (the memory a reader needs does not grow with the run)."""
        if self.rows is not None and all(n in self.layout for n in names):
            for _, block in self.rows.blocks(rows):
                yield block[:, 0], {n: block[:, self.layout[n]] for n in names}
            return
        for start in range(0, len(self.t), rows):
            sl = slice(start, start + rows)
            yield self.t[sl], {n: self.signals[n][sl] for n in names}

    def thinned(self, max_rows: int) -> ClosedLoopResult:
        """This result, or (if it has more than ``max_rows`` rows) every ⌈N/max_rows⌉-th row
        and the last, in memory (for figures of very long runs)."""
        if len(self.t) <= max_rows:
            return self
        keep = thin_index(len(self.t), max_rows)
        info = {**self.info, "thinned_from": len(self.t)}
        if self.rows is not None and self._on_disk():
            table = self.rows.take(keep)
            sig = {n: table[:, sl] for n, sl in self.layout.items()}
            return ClosedLoopResult(table[:, 0], sig, self.status, self.message, info)
        sig = {n: np.asarray(v)[keep] for n, v in self.signals.items()}
        return ClosedLoopResult(self.t[keep], sig, self.status, self.message, info)

    def to_csv(self, path: str | Path, progress: Callable[[float], None] | None = None) -> Path:
        """Write atomically (a temporary file renamed into place), block by block;
        ``progress``: called with the fraction of the rows written after each block."""
        path = Path(path)
        rows = 2_000 if progress is not None else 20_000
        total = max(len(self.t), 1)
        done = 0
        with atomic_path(path) as tmp, tmp.open("w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(self.columns())
            if self.rows is not None and self._on_disk():
                blocks: Iterator[np.ndarray] = (block for _, block in self.rows.blocks(rows))
            else:
                blocks = (
                    np.column_stack([self.t[sl], *(v[sl] for v in self.signals.values())])
                    for sl in (slice(a, a + rows) for a in range(0, len(self.t), rows))
                )
            for block in blocks:
                w.writerows(block.tolist())
                done += len(block)
                if progress is not None:
                    progress(done / total)
        return path


def signal_widths(n: int, nc: int, nu: int, npi: int) -> dict[str, int]:
    """The recorded signals of a closed-loop run and their widths, for n plant coordinates,
    nc controlled ones, nu inputs and npi estimates."""
    return {
        "plant.q": n,
        "plant.qd": n,
        "plant.q_true": n,
        "plant.qd_true": n,
        "reference.q_d": nc,
        "reference.qd_d": nc,
        "reference.qdd_d": nc,
        "controller.tau": nu,
        "controller.pi_hat": npi,
        "controller.e": nc,
    }


class SignalRecorder:
    """The rows of a closed-loop run on disk (:class:`~softfmu.recording.RowWriter`): the time,
    then each signal's columns (``layout``); ``csv``: also written there as the run goes."""

    def __init__(self, widths: dict[str, int], csv_path: str | Path | None = None) -> None:
        self.layout: dict[str, slice] = {}
        pos = 1
        for name, k in widths.items():
            self.layout[name] = slice(pos, pos + k)
            pos += k
        self._fh: Any = None
        on_block = None
        if csv_path is not None:
            self._fh = Path(csv_path).open("w", newline="", encoding="utf-8")
            w = csv.writer(self._fh)
            cols = ["time"] + [f"{name}[{k + 1}]" for name, width in widths.items() for k in range(width)]
            w.writerow(cols)

            def on_block(block: np.ndarray) -> None:
                w.writerows(block.tolist())

        self.writer = RowWriter(pos, on_block)

    def result(self, status: str, message: str, info: dict[str, object]) -> ClosedLoopResult:
        try:
            rows = self.writer.close()
        finally:
            if self._fh is not None:
                self._fh.close()
        return ClosedLoopResult.recorded(rows, self.layout, status, message, info)

    def abandon(self) -> None:
        """The run failed: keep the CSV's rows so far, drop the rest."""
        try:
            self.writer.flush()
        finally:
            self.writer.discard()
            if self._fh is not None:
                self._fh.close()


def simulate(
    plant: Plant,
    controller: Controller,
    reference: Reference,
    h: float,
    t_end: float,
    scheme: str = "jacobi",
    progress: Callable[[float], None] | None = None,
    record_every: int = 1,
    csv: str | Path | None = None,
    native: bool | None = None,
) -> ClosedLoopResult:
    """Run the loop from the plant's current time for round(t_end/h) steps of h, recording the
    outputs at every ``record_every``-th communication point (and the last).  The rows go to
    disk as the run goes (the memory it needs does not grow with its length); ``csv``: the
    result's CSV (:meth:`ClosedLoopResult.to_csv`), also written as the run goes.

    ``native``: None (default) takes the steps in C (:mod:`.native_loop`, the same numbers bit
    for bit) when the plant and a Slotine–Li or PD+ controller run compiled kernels, else in
    Python; False always in Python; True requires C (ParameterError when it does not apply)."""
    if scheme not in SCHEMES:
        raise ParameterError(f"Scheme must be one of {SCHEMES}, got {scheme!r}.")
    if not (math.isfinite(h) and h > 0):
        raise ParameterError(f"Step size h must be > 0 s, got {h!r}.")
    n_steps = int(round(t_end / h))
    if n_steps < 1:
        raise ParameterError(f"Stop time must be at least one step h = {h:g} s, got {t_end!r}.")
    if int(record_every) != record_every or record_every < 1:
        raise ParameterError(f"record_every must be a positive integer, got {record_every!r}.")
    every = int(record_every)
    nc = controller.nq
    if reference.n != nc:
        raise ParameterError(f"Reference has {reference.n} channels, the controller {nc} coordinates.")
    if nc > plant.nq or controller.nu != plant.model.nu:
        raise ParameterError(
            f"Controller ({nc} coordinates, {controller.nu} inputs) does not fit the plant "
            f"({plant.nq} coordinates, {plant.model.nu} inputs)."
        )
    t0 = plant.t
    n, nu, npi = plant.nq, controller.nu, controller.n_pi
    rec = SignalRecorder(signal_widths(n, nc, nu, npi), csv)
    L = rec.layout
    s_q, s_qd, s_qt, s_qdt = L["plant.q"], L["plant.qd"], L["plant.q_true"], L["plant.qd_true"]
    s_r = (L["reference.q_d"], L["reference.qd_d"], L["reference.qdd_d"])
    s_tau, s_pi, s_e = L["controller.tau"], L["controller.pi_hat"], L["controller.e"]
    tau_out = np.zeros(nu)  # the controller's outputs before its first step
    e_out = np.zeros(nc)
    status, message = "ok", ""
    gs = scheme == "gauss-seidel"
    step_c, step_p = controller.step, plant.step
    block = np.empty((0, 0))
    R: tuple[np.ndarray, ...] = (block, block, block)
    fast: NativeLoop | None = None
    if native is not False:
        if applies(plant, controller):
            fast = NativeLoop(plant, controller, h, gs, every, rec.writer.width)  # type: ignore[arg-type]
        elif native:
            raise ParameterError(
                "native=True: the C loop needs a Slotine-Li or PD+ controller and a plant, "
                "all on compiled kernels."
            )
    python_at = -1  # a step the C loop left to the Python loop
    k = 0
    try:
        while True:
            t = t0 + k * h
            i = k % _BLOCK
            if i == 0:  # the reference at the next _BLOCK points in one call (bit-identical to sample)
                R = reference.sample_block(t0 + np.arange(k, min(k + _BLOCK, n_steps + 1)) * h)
            if fast is not None and k < n_steps and k != python_at:
                k1 = min(k - i + _BLOCK, n_steps)  # to the end of this reference block
                kk, tau_out, e_out = fast.run(
                    t0, k, k1, (R[0][i:], R[1][i:], R[2][i:]), tau_out, e_out, rec.writer
                )
                if kk < k1:
                    python_at = kk  # not taken in C: the Python step words the failure
                if progress is not None and kk > k:
                    progress(kk / n_steps)
                k = kk
                continue
            r = (R[0][i], R[1][i], R[2][i])
            if k % every == 0 or k == n_steps:  # a recorded step
                row = rec.writer.row()
                row[0] = t0 + h * k
                row[s_q], row[s_qd], row[s_qt], row[s_qdt] = plant.q, plant.qd, plant.q_true, plant.qd_true
                row[s_r[0]], row[s_r[1]], row[s_r[2]] = r
                row[s_tau], row[s_pi], row[s_e] = tau_out, controller.pi_hat, e_out
            if k == n_steps:
                break
            try:
                y = plant.y
                out = step_c(y[:nc], y[n : n + nc], *r, h)
                step_p(h, out.tau if gs else tau_out)
            except StateError as exc:
                status, message = "diverged", f"t = {t:.6g} s: {exc}"
                break
            tau_out, e_out = out.tau, out.e
            plant.t = t0 + (k + 1) * h  # integer step counter: no accumulated rounding
            if progress is not None:
                progress((k + 1) / n_steps)
            k += 1
    except BaseException:
        rec.abandon()
        raise
    return rec.result(status, message, {"h": h, "scheme": scheme, "record_every": every})
