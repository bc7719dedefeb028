"""A whole run with inputs held, sampled at output points by dense output (``Model.simulate``).

The substeps do not end on the output points: between two accepted substeps the state is the
method's continuous extension.  Only the end of the run is landed on.  Three methods:

* ``"ros34pw2"``: the stiff integrator of :mod:`.integrator` (its ``step`` kernel), with the
  cubic Hermite interpolant of x and ẋ at both ends of a substep (order 3, as the method);
* ``"dopri5"``: the explicit pair DOPRI5 (``step_dopri5``, order 5) with its own continuous
  extension (order 4), for the non-stiff models;
* ``"auto"``: DOPRI5 with its stiffness test (:mod:`softfmu.dopri5`); when the test fires the
  rest of the run continues with ROS34PW2.

The loop runs in C (``softfmu_dense`` of ``advance.c``) when both kernels are generated C and
the runtime library is there, otherwise in Python (:func:`_run_python`, the same algorithm line
for line and the reference of the tests).  Co-simulation steps (inputs that jump at every
communication point) stay with :meth:`Integrator.advance`, which ends a substep on each.
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .. import dopri5
from ..errors import ParameterError
from . import driver as native
from .integrator import (
    _EXPONENT,
    IntegratorSettings,
    IntegratorStats,
    _after_accepted,
    _after_rejected,
    _error_norm,
    _next_substep,
    c_settings,
    native_failure,
)
from .kernel import CFunction, Function

METHODS = ("auto", "dopri5", "ros34pw2")
_CODE = {"ros34pw2": 0, "dopri5": 1, "auto": 2}


@dataclass
class DenseResult:
    """xs : (1 + len(t_out), nx) the state at 0, then at the output times; stats : substeps; switched : the
    time the ``auto`` method changed to ROS34PW2 (None: it did not)."""

    xs: np.ndarray
    stats: IntegratorStats
    switched: float | None


@dataclass
class _Inputs:
    """What one run starts from: the kernels, the settings, the method, the output times, the
    state x (advanced in place), the first substep h, the domain check and lower bounds."""

    ros: Function
    dp: Function | None
    s: IntegratorSettings
    method: str
    t_out: np.ndarray
    x: np.ndarray
    h: float
    check: Callable[[np.ndarray], None] | None
    lower: np.ndarray | None


def check_method(method: str) -> None:
    if method not in METHODS:
        raise ParameterError(f"Simulate: method must be one of {METHODS}, got {method!r}.")


def run(
    ros: Function,
    dp: Function | None,
    p: np.ndarray,
    x0: np.ndarray,
    u: np.ndarray,
    t_out: np.ndarray,
    settings: IntegratorSettings | None = None,
    method: str = "auto",
    check: Callable[[np.ndarray], None] | None = None,
    lower: np.ndarray | None = None,
    driver: ctypes.CDLL | None = None,
) -> DenseResult:
    """x at the times ``t_out`` (strictly increasing, > 0; the run starts at 0 from ``x0``).

    ros, dp : the model's ``step`` and ``step_dopri5`` kernels (own copies: their buffers are
    used); ``dp`` may be None for ``method="ros34pw2"``.  check, lower, driver : as for
    :class:`Integrator`.  Raises StateError when the run fails.
    """
    check_method(method)
    s = settings or IntegratorSettings()
    t_out = np.ascontiguousarray(t_out, dtype=float)
    if t_out.ndim != 1 or t_out.size < 1 or not (t_out[0] > 0 and np.all(np.diff(t_out) > 0)):
        raise ParameterError("Simulate: output times must be strictly increasing and > 0.")
    if method != "ros34pw2" and dp is None:
        raise ParameterError(f"Simulate: method {method!r} needs the model's step_dopri5 kernel.")
    for k in (ros, dp):
        if k is not None:
            k.inputs[1][:] = u
            k.inputs[2][:] = p
    h0 = min(s.h_init or float(t_out[-1]), s.h_max or math.inf)
    x = np.array(x0, dtype=float)
    use_c = (
        driver is not None
        and getattr(driver, "softfmu_dense", None) is not None
        and isinstance(ros, CFunction)
        and (dp is None or isinstance(dp, CFunction))
    )
    inputs = _Inputs(ros, dp, s, method, t_out, x, h0, check, lower)
    if use_c:
        assert driver is not None
        return _run_c(driver, inputs)
    return _run_python(inputs)


def _hermite(
    th: float, h: float, x0: np.ndarray, f0: np.ndarray, x1: np.ndarray, f1: np.ndarray
) -> np.ndarray:
    d = x1 - x0
    cubic = (1.0 - 2.0 * th) * d + (th - 1.0) * h * f0 + th * h * f1
    return (1.0 - th) * x0 + th * x1 + th * (th - 1.0) * cubic


def _run_python(run: _Inputs) -> DenseResult:
    """The loop of ``softfmu_dense`` in Python (see advance.c for the algorithm; the bounds
    are left to ``run.check``)."""
    ros, dp, s, method, t_out, x, h, check = (
        run.ros,
        run.dp,
        run.s,
        run.method,
        run.t_out,
        run.x,
        run.h,
        run.check,
    )
    nx, n_out, T = x.size, t_out.size, float(t_out[-1])
    rows = np.empty((n_out + 1, nx))
    rows[0] = x
    xs = rows[1:]
    stats = IntegratorStats()
    t, j, passed, n_since = 0.0, 0, 0, 0
    stiff_count = nonstiff_count = 0
    use_dp = method != "ros34pw2"
    switched: float | None = None
    pending: tuple[float, float, np.ndarray, np.ndarray] | None = None
    h_max = s.h_max or math.inf

    def call(k: Function, x: np.ndarray, h: float) -> None:
        k.inputs[0][:] = x
        k.inputs[3][0] = h
        k.eval()

    while t < T:
        n_since += 1
        last, h_try = _next_substep(s, n_since, T - t, h, T)
        k = dp if use_dp else ros
        assert k is not None
        call(k, x, h_try)
        x_new, err = k.outputs[0], k.outputs[1]
        if pending is not None:
            t0, h0, x0, f0 = pending
            while j < n_out and t_out[j] <= t:
                xs[j] = _hermite((t_out[j] - t0) / h0, h0, x0, f0, x, ros.outputs[2])
                j += 1
            pending = None
        e = _error_norm(s, x, x_new, err, h_try)
        exponent = -1.0 / 5.0 if k is dp else _EXPONENT  # 1/(embedded order + 1)
        if e <= 1.0:
            t_new = T if last else t + h_try
            if use_dp:
                r = k.outputs[2]
                r2, r3, r4 = r[:nx], r[nx : 2 * nx], r[2 * nx :]
                while j < n_out and (t_out[j] < t_new or last):
                    if t_out[j] >= T:
                        xs[j] = x_new
                    else:
                        th = (t_out[j] - t) / h_try
                        th1 = 1.0 - th
                        xs[j] = x + th * ((x_new - x) + th1 * (r2 + th * (r3 + th1 * r4)))
                    j += 1
            elif j < n_out and t_out[j] < t_new:
                pending = (t, h_try, x.copy(), ros.outputs[2].copy())
            elif last and j < n_out:
                xs[j] = x_new
                j += 1
            if use_dp and method == "auto":
                num, den = k.outputs[3]
                if den > 0.0 and h_try * math.sqrt(num / den) > dopri5.STIFF_BOUND:
                    nonstiff_count = 0
                    stiff_count += 1
                    if stiff_count == dopri5.STIFF_COUNT:
                        use_dp = False
                        switched = t_new
                else:
                    nonstiff_count += 1
                    if nonstiff_count == dopri5.NONSTIFF_RESET:
                        stiff_count = 0
            x = x_new.copy()
            t = t_new
            stats.accepted += 1
            if passed < n_out and t_out[passed] <= t:
                while passed < n_out and t_out[passed] <= t:
                    passed += 1
                n_since = 0
            if check is not None:
                check(x)
            h = _after_accepted(e, exponent, h, h_try, last)
        else:
            stats.rejected += 1
            h = _after_rejected(s, e, exponent, h_try)
        h = min(h, h_max)
    if pending is not None:
        call(ros, x, h)
        t0, h0, x0, f0 = pending
        while j < n_out:
            xs[j] = x if t_out[j] >= T else _hermite((t_out[j] - t0) / h0, h0, x0, f0, x, ros.outputs[2])
            j += 1
    return DenseResult(rows, stats, switched)


def _run_c(lib: ctypes.CDLL, run: _Inputs) -> DenseResult:
    """The same run by ``softfmu_dense`` (both kernels generated C)."""
    ros, dp, s, lower, t_out, x = run.ros, run.dp, run.s, run.lower, run.t_out, run.x
    assert isinstance(ros, CFunction) and (dp is None or isinstance(dp, CFunction))
    nx = x.size
    settings = c_settings(s, nx, lower is not None)
    low = np.full(nx, -math.inf) if lower is None else np.array(lower, dtype=float)
    refs = [native.KernelRef(*k.pointers) for k in (ros, dp if dp is not None else ros)]
    rows = np.zeros((t_out.size + 1, nx))
    rows[0] = x
    io = np.zeros(6)
    io[0] = run.h
    st = np.zeros(3, dtype=np.int64)
    status = lib.softfmu_dense(
        ctypes.addressof(refs[0]),
        ctypes.addressof(refs[1]),
        ctypes.addressof(settings),
        low.ctypes.data,
        _CODE[run.method],
        t_out.ctypes.data,
        t_out.size,
        x.ctypes.data,
        rows[1:].ctypes.data,
        io.ctypes.data,
        st.ctypes.data,
    )
    stats = IntegratorStats(int(st[0]), int(st[1]))
    if status == native.OK:
        return DenseResult(rows, stats, None if math.isnan(io[1]) else float(io[1]))
    raise native_failure(status, s, float(t_out[-1]), io, x, low, run.check, "A compiled step kernel failed.")
