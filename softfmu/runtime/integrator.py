"""Adaptive integration of ẋ = (q̇, q̈) over one interval [t, t + H] (the plant FMU's step).

Substeps are ROS34PW2 steps (the compiled ``step`` kernel: L-stable, order 3, embedded order
2), with the standard step-size controller on the scaled RMS error norm.  The last substep
lands exactly on t + H; the proposed next substep is kept between calls (and is part of the
state an FMU must save).  Inputs u are held constant over the interval.

The substep loop runs in C (:mod:`.driver`, ``advance.c``) when the kernel is generated C and
the driver library is there; otherwise in Python.  Both are the same algorithm and agree to
rounding (the order of one sum in the error norm differs).
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..errors import ParameterError, StateError
from . import driver as native
from .kernel import CFunction, Function


@dataclass(frozen=True)
class IntegratorSettings:
    """rtol, atol : error tolerances (scaled RMS norm ≤ 1 per substep)
    h_init : first substep [s] (None: the interval itself, shrunk by the controller)
    h_max : largest substep [s] (None: no limit)
    max_substeps : per interval, before the run is declared diverged
    velocity_error : ``"absolute"`` — q̇ errors measured like q's, against atol + rtol |q̇|;
        ``"position"`` — a q̇ error is weighed by the substep, h δq̇ (the position error it
        causes), against the position tolerance: the velocities of near-massless modes then
        count like the algebraic variables they nearly are (the index-2 scaling of RADAU5).
        The planar robot's light modes (time constants ~0.3 µs) re-excited by every jump of a
        sampled τ otherwise force ~300 substeps of 10 ns per interval.
    """

    rtol: float = 1e-6
    atol: float = 1e-8
    h_init: float | None = None
    h_max: float | None = None
    h_min: float = 1e-12
    max_substeps: int = 100_000
    velocity_error: str = "absolute"

    def __post_init__(self) -> None:
        for name in ("rtol", "atol", "h_min"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ParameterError(f"Integrator: {name} must be > 0, got {v!r}.")
        for name in ("h_init", "h_max"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ParameterError(f"Integrator: {name} must be > 0 s or None, got {v!r}.")
        if self.velocity_error not in ("absolute", "position"):
            raise ParameterError(
                f"Integrator: velocity_error must be 'absolute' or 'position', got {self.velocity_error!r}."
            )
        if self.max_substeps < 1:
            raise ParameterError(f"Integrator: max_substeps must be >= 1, got {self.max_substeps}.")

    def with_(self, **kw: object) -> IntegratorSettings:
        return replace(self, **kw)  # type: ignore[arg-type]


def c_settings(s: IntegratorSettings, nx: int, has_lower: bool) -> native.Settings:
    """The settings as the C loops (advance.c: softfmu_advance, softfmu_dense) take them."""
    return native.Settings(
        s.rtol,
        s.atol,
        math.inf if s.h_max is None else s.h_max,
        s.h_min,
        s.max_substeps,
        int(s.velocity_error == "position"),
        nx,
        int(has_lower),
    )


def _too_many(s: IntegratorSettings, H: float, h: float) -> StateError:
    return StateError(
        f"Integrator: more than {s.max_substeps} substeps in one interval of {H:g} s "
        f"(last substep {h:.3g} s): the state diverges or the problem is too stiff."
    )


def _below_h_min(s: IntegratorSettings, e: float) -> StateError:
    return StateError(f"Integrator: substep fell below h_min = {s.h_min:g} s (error norm {e:.3g}).")


_SAFETY, _FAC_MIN, _FAC_MAX = 0.9, 0.2, 5.0
_EXPONENT = -1.0 / 3.0  # 1/(embedded order + 1)
_JUMP_GROWTH = 1.25


def _next_substep(
    s: IntegratorSettings, n_sub: int, left: float, h: float, span: float
) -> tuple[bool, float]:
    """The head of a substep in both Python loops (this module's and :mod:`.dense`'s, as in
    advance.c): raises when ``n_sub`` (the substeps counted so far, this one included) exceeds
    max_substeps (``span``: the interval the message names); else (last, h_try): whether the
    proposal h reaches the end, ``left`` away (then the substep lands on it), and the substep."""
    if n_sub > s.max_substeps:
        raise _too_many(s, span, h)
    last = h >= left * (1 - 1e-12)
    return last, (left if last else h)


def _error_norm(s: IntegratorSettings, x: np.ndarray, x_new: np.ndarray, err: np.ndarray, h: float) -> float:
    """The scaled RMS norm of a substep h's error estimate (inf if it is not finite: a
    non-finite x_new enters the scale too); as error_norm of advance.c."""
    nq = x.size // 2
    scale = s.atol + s.rtol * np.maximum(np.abs(x), np.abs(x_new))
    r = err / scale
    if s.velocity_error == "position":
        r[nq:] = h * err[nq:] / scale[:nq]
    e = math.sqrt(float(r @ r) / r.size)
    return e if math.isfinite(e) else math.inf


def _after_accepted(e: float, exponent: float, h: float, h_try: float, last: bool) -> float:
    """The next substep after an accepted h_try of error norm e (h: the proposal before it; a
    last substep, shortened to land on the end, says nothing of the natural size: h is kept
    when larger); as next_after_accepted of advance.c."""
    fac = _FAC_MAX if e == 0 else min(_FAC_MAX, max(_FAC_MIN, _SAFETY * e**exponent))
    return max(h, h_try * fac) if last else h_try * fac


def _after_rejected(s: IntegratorSettings, e: float, exponent: float, h_try: float) -> float:
    """The retry after a rejected h_try of error norm e (a non-finite norm shrinks it the most);
    raises when it falls below h_min.  As next_after_rejected and below_h_min of advance.c."""
    fac = _FAC_MIN if not math.isfinite(e) else max(_FAC_MIN, _SAFETY * e**exponent)
    h = h_try * fac
    if h < s.h_min:
        raise _below_h_min(s, e)
    return h


@dataclass
class IntegratorStats:
    accepted: int = 0
    rejected: int = 0


@dataclass(frozen=True)
class IntegratorState:
    """Everything of the integrator that determines its future (an FMU saves it).

    h_next : the proposed next substep [s] (None: the interval itself at the next call)
    h_jump : the first substep accepted after the last jump of u [s] (the restart after the
        next jump), None before any jump
    u_prev : the inputs of the last interval (a jump is a change of them), None before the
        first interval
    accepted, rejected : substep counts
    """

    h_next: float | None = None
    h_jump: float | None = None
    u_prev: tuple[float, ...] | None = None
    accepted: int = 0
    rejected: int = 0

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready and exact (floats survive ``json`` round trips bit for bit)."""
        return {
            "h_next": self.h_next,
            "h_jump": self.h_jump,
            "u_prev": None if self.u_prev is None else list(self.u_prev),
            "accepted": self.accepted,
            "rejected": self.rejected,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> IntegratorState:
        try:
            u = d["u_prev"]
            return cls(
                None if d["h_next"] is None else float(d["h_next"]),
                None if d["h_jump"] is None else float(d["h_jump"]),
                None if u is None else tuple(float(v) for v in u),
                int(d["accepted"]),
                int(d["rejected"]),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise StateError(f"Not an integrator state: {exc!r} in {sorted(d)}.") from None


class Integrator:
    """Integrates one model with fixed parameters; ``advance`` is the interval step.

    step : the model's compiled ``step(x, u, p, h) -> (x_new, err)`` kernel
    check : called with each accepted state, raises :class:`StateError` when it is invalid
    lower : the domain as lower bounds on x (−inf: none), None for no domain; ``check`` must
        raise exactly when some x_i ≤ lower_i (the C loop tests the bounds, then lets
        ``check`` word the error)
    driver : the compiled substep loop (:func:`softfmu.runtime.driver.load`), or None for the
        Python loop; only used with a C kernel
    """

    def __init__(
        self,
        step: Function,
        p: np.ndarray,
        settings: IntegratorSettings | None = None,
        check: Callable[[np.ndarray], None] | None = None,
        lower: np.ndarray | None = None,
        driver: ctypes.CDLL | None = None,
    ) -> None:
        self.settings = settings or IntegratorSettings()
        self._step = step
        self._x, self._u, self._p, self._h = step.inputs
        self._p[:] = p
        self._x_new, self._err = step.outputs[0], step.outputs[1]
        self._check = check
        # the state (IntegratorState): the proposed substep; the restart after a jump of u,
        # the first substep accepted after the previous jump (the sampled τ jumps every
        # interval and re-excites the same fast layer; starting where the last layer was
        # resolved saves the rejections that would shrink h_next again); the last inputs
        self._h_next: float | None = self.settings.h_init
        self._h_jump: float | None = None
        self._u_prev: np.ndarray | None = None
        self.stats = IntegratorStats()
        self._native: _NativeLoop | None = None
        if driver is not None and isinstance(step, CFunction):
            self._native = _NativeLoop(driver, step, self.settings, lower)

    @property
    def native(self) -> bool:
        """Whether the substeps run in the compiled loop."""
        return self._native is not None

    @property
    def h_next(self) -> float | None:
        """The proposed next substep [s]."""
        return self._h_next

    @property
    def h_jump(self) -> float | None:
        """The first substep accepted after the last jump of u [s]."""
        return self._h_jump

    def get_state(self) -> IntegratorState:
        """The state that determines the future (a value: later steps do not change it)."""
        u = self._u_prev
        return IntegratorState(
            self._h_next,
            self._h_jump,
            None if u is None else tuple(u.tolist()),
            self.stats.accepted,
            self.stats.rejected,
        )

    def set_state(self, state: IntegratorState) -> None:
        """Continue from ``state`` (from :meth:`get_state` of this or an equal integrator)."""
        u = state.u_prev
        if u is not None and len(u) != self._u.size:
            raise StateError(f"Integrator state has {len(u)} inputs, this integrator {self._u.size}.")
        self._h_next, self._h_jump = state.h_next, state.h_jump
        self._u_prev = None if u is None else np.array(u, dtype=float)
        self.stats.accepted, self.stats.rejected = state.accepted, state.rejected

    def set_parameters(self, p: np.ndarray) -> None:
        self._p[:] = p

    def advance(self, x: np.ndarray, u: np.ndarray, H: float) -> np.ndarray:
        """State at t + H from x at t, with u held; raises StateError on divergence."""
        s = self.settings
        if not H > 0:
            raise ParameterError(f"Interval H must be > 0 s, got {H!r}.")
        self._u[:] = u
        # bitwise comparison (a sign change of a zero counts as a jump: harmless, and 5x
        # cheaper than np.array_equal at these sizes)
        jumped = self._u_prev is not None and self._u.tobytes() != self._u_prev.tobytes()
        self._u_prev = self._u.copy()
        done = 0.0
        h = min(self._h_next or H, s.h_max or math.inf)
        if jumped and self._h_jump is not None:
            h = min(h, _JUMP_GROWTH * self._h_jump)  # may grow from one jump to the next
        if self._native is not None:
            xk, first, self._h_next = self._native.run(x, h, H, self)
            if jumped:
                self._h_jump = first
            return xk
        xk = np.array(x, dtype=float)
        first_accepted: float | None = None
        n_sub = 0
        while done < H:
            n_sub += 1
            last, h_try = _next_substep(s, n_sub, H - done, h, H)
            self._x[:] = xk
            self._h[0] = h_try
            self._step.eval()
            x_new = self._x_new
            e = _error_norm(s, xk, x_new, self._err, h_try)
            if e <= 1.0:
                xk = x_new.copy()
                done = H if last else done + h_try
                self.stats.accepted += 1
                if first_accepted is None:
                    first_accepted = h_try
                if self._check is not None:
                    self._check(xk)
                h = _after_accepted(e, _EXPONENT, h, h_try, last)
            else:
                self.stats.rejected += 1
                h = _after_rejected(s, e, _EXPONENT, h_try)
            h = min(h, s.h_max or math.inf)
        self._h_next = h
        if jumped:
            self._h_jump = first_accepted
        return xk


class _NativeLoop:
    """The call of ``softfmu_advance`` with everything but x, the first substep and H bound."""

    def __init__(self, lib: ctypes.CDLL, step: CFunction, s: IntegratorSettings, lower: np.ndarray | None):
        self._fn = lib.softfmu_advance
        self._step = step  # keeps the buffers the pointers refer to alive
        nx = step.sig.in_shapes[0][0]
        self._settings = c_settings(s, nx, lower is not None)
        self._lower = np.full(nx, -math.inf) if lower is None else np.array(lower, dtype=float)
        if self._lower.shape != (nx,):
            raise ParameterError(f"Integrator: lower must have {nx} entries, got {self._lower.shape}.")
        self._x = np.zeros(nx)
        self._io = np.zeros(5)
        self._stats = np.zeros(2, dtype=np.int64)
        fn, arg, res, iw, w = step.pointers
        self._head = (fn, arg, res, iw, w, ctypes.addressof(self._settings), self._lower.ctypes.data)
        self._tail = (self._x.ctypes.data, self._io.ctypes.data, self._stats.ctypes.data)

    def run(self, x: np.ndarray, h: float, H: float, integ: Integrator) -> tuple[np.ndarray, float, float]:
        """x at t + H, the first accepted substep and the proposed next; updates ``integ``'s
        stats."""
        self._x[:] = x
        io, st = self._io, self._stats
        io[0] = h
        st[:] = 0
        status = self._fn(*self._head, H, *self._tail)
        integ.stats.accepted += int(st[0])
        integ.stats.rejected += int(st[1])
        if status == native.OK:
            return self._x.copy(), float(io[1]), float(io[0])
        raise native_failure(
            status,
            integ.settings,
            H,
            io,
            self._x,
            self._lower,
            integ._check,
            f"The compiled function {self._step.sig.name} failed.",
        )


def native_failure(
    status: int,
    s: IntegratorSettings,
    span: float,
    io: np.ndarray,
    x: np.ndarray,
    lower: np.ndarray,
    check: Callable[[np.ndarray], None] | None,
    kernel_failed: str,
) -> StateError:
    """The error of a failed C loop (softfmu_advance, softfmu_dense): ``status`` its SF_* code,
    io and x (the last accepted state) as it left them, span the interval or run [s];
    ``check`` words a domain violation when given, ``kernel_failed`` is the SF_KERNEL message."""
    if status == native.TOO_MANY:
        return _too_many(s, span, float(io[2]))
    if status == native.H_MIN:
        return _below_h_min(s, float(io[3]))
    if status == native.DOMAIN:
        if check is not None:
            check(x.copy())
        i = int(io[4])
        return StateError(f"State entry {i + 1} left the domain (x = {x[i]:g} <= {lower[i]:g}).")
    return StateError(kernel_failed)
