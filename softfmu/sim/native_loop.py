"""The sampled closed loop's exchange steps in C (``softfmu/runtime/loop.c``), for
:func:`softfmu.sim.closed_loop.simulate`.

It applies when every component already runs compiled code in the Python loop: the plant's
substeps (``softfmu_advance``), its noise (``noise.c``), a Slotine–Li or PD+ controller with a
generated law kernel and the compiled damped inverse (``actuation.c``).  It takes the same steps
with the same operations as the Python loop, bit for bit, without the interpreter between the
kernels: a run of the 3D robot at 0.25 ms spends ~30 µs in the kernels per step, the Python loop
~200 µs around them.

:meth:`NativeLoop.run` takes the steps of one reference block: the state of the plant, its
integrator, its noise generator and the controller is copied in, advanced and copied back.  A
step that would fail is left to the Python loop, which then raises with the library's message.
"""

from __future__ import annotations

import ctypes
import math
from typing import Any

import numpy as np

from ..control.slotine_li import SlotineLi
from ..runtime import driver
from ..runtime.kernel import CFunction
from ..runtime.noise import _Rng
from .plant import Plant

_ptr = ctypes.c_void_p
_int = ctypes.c_longlong
_dbl = ctypes.c_double


class _PlantC(ctypes.Structure):
    """``sf_loop_plant`` of loop.c (same field order and types)."""

    _fields_ = [
        ("step", driver.KernelRef),
        ("settings", _ptr),
        ("lower", _ptr),
        ("x", _ptr),
        ("y", _ptr),
        ("noise_scale", _ptr),
        ("f_dist", _ptr),
        ("dist_start", _dbl),
        ("u_prev", _ptr),
        ("scal", _ptr),
        ("stats", _ptr),
        ("rng", _ptr),
        ("work", _ptr),
        ("n", _int),
        ("nu", _int),
        ("n_ext", _int),
    ]


class _ControllerC(ctypes.Structure):
    """``sf_loop_controller`` of loop.c."""

    _fields_ = [
        ("law", driver.KernelRef),
        ("sig", _ptr),
        ("pi_in", _ptr),
        ("v", _ptr),
        ("Ysig", _ptr),
        ("A", _ptr),
        ("sigma", _ptr),
        ("pi_hat", _ptr),
        ("Y_sigma", _ptr),
        ("h_K_pi", _ptr),
        ("eps", _dbl),
        ("mu_max", _dbl),
        ("act_work", _ptr),
        ("nc", _int),
        ("nu", _int),
        ("n_pi", _int),
    ]


def _library() -> Any:
    lib = driver.shared()
    fn = None if lib is None else getattr(lib, "softfmu_loop", None)
    if fn is not None and fn.argtypes is None:
        fn.restype = _int
        # plant, controller, t0, h, k0, k1, every, gs, ref_q, ref_qd, ref_qdd, tau_out, e_out,
        # rows, width, n_rows
        fn.argtypes = [_ptr, _ptr, _dbl, _dbl, _int, _int, _int, ctypes.c_int,
                       _ptr, _ptr, _ptr, _ptr, _ptr, _ptr, _int, _ptr]  # fmt: skip
    return fn


def _record(cls: type[ctypes.Structure], **values: Any) -> Any:
    """The record ``cls`` of loop.c from its fields by name (all of them, asserted): a pointer
    field takes an array (its data; the array must outlive the record) or a ctypes object (its
    address), a kernel field a :class:`CFunction` (its :class:`driver.KernelRef`), a number itself."""
    kinds = {f[0]: f[1] for f in cls._fields_}
    assert values.keys() == kinds.keys(), f"{cls.__name__}: {sorted(kinds.keys() ^ values.keys())}"
    return cls(**{name: _field(kinds[name], v) for name, v in values.items()})


def _field(kind: Any, v: Any) -> Any:
    if kind is _ptr:
        if isinstance(v, np.ndarray):
            assert v.flags.c_contiguous
            return v.ctypes.data
        return ctypes.addressof(v)
    if kind is driver.KernelRef:
        return driver.KernelRef(*v.pointers)
    return v


def applies(plant: Plant, controller: Any) -> bool:
    """Whether the C loop takes this plant and controller (else the Python loop runs)."""
    integ = plant.integrator
    return (
        type(plant).step is Plant.step
        and integ._native is not None
        and plant._rng.native
        and isinstance(controller, SlotineLi)
        and type(controller).output is SlotineLi.output
        and type(controller).advance is SlotineLi.advance
        and type(controller).step is SlotineLi.step
        and isinstance(controller._law, CFunction)
        and controller.actuation.native
        and controller.nq == controller.nu
        and _library() is not None
    )


class NativeLoop:
    """The C loop bound to one plant, controller, step h and scheme."""

    def __init__(
        self, plant: Plant, controller: SlotineLi, h: float, gauss_seidel: bool, every: int, width: int
    ):
        self._fn = _library()
        self.plant, self.controller = plant, controller
        self.h, self.gs, self.every, self.width = h, gauss_seidel, every, width
        model, integ = plant.model, plant.integrator
        n, nc, nu, npi = plant.nq, controller.nq, model.nu, controller.n_pi
        nut = model.nu_total
        native = integ._native
        assert native is not None
        self._x, self._y = np.zeros(2 * n), np.zeros(2 * n)
        self._noise_scale = np.ascontiguousarray(plant._noise_scale, dtype=float)
        self._f_dist = np.ascontiguousarray(plant._f_dist, dtype=float)
        self._u_prev = np.zeros(nut)
        self._scal = np.zeros(3)
        self._stats = np.zeros(2, dtype=np.int64)
        self._rng = _Rng()
        self._work = np.zeros(4 * 2 * n + 2 * nut + nc)
        self._pi_hat, self._Y_sigma = np.zeros(npi), np.zeros(npi)
        self._h_K_pi = h * controller.K_pi  # as SlotineLi.advance forms it
        act = controller.actuation
        self._act_work = np.zeros(int(act._lib.sf_actuation_work(nc)) + nc * nu)
        self._tau, self._e = np.zeros(nu), np.zeros(nc)
        self._rows = np.zeros((-(-BLOCK // every) + 1, width))
        self._n_rows = np.zeros(1, dtype=np.int64)
        law = controller._law
        assert isinstance(law, CFunction) and isinstance(integ._step, CFunction)
        self._p = _record(
            _PlantC, step=integ._step, settings=native._settings, lower=native._lower, x=self._x,
            y=self._y, noise_scale=self._noise_scale, f_dist=self._f_dist,
            dist_start=float(plant.disturbance.start), u_prev=self._u_prev, scal=self._scal,
            stats=self._stats, rng=self._rng, work=self._work, n=n, nu=nu, n_ext=model.n_ext,
        )  # fmt: skip
        out = law.outputs  # v, Yᵀσ, A, σ
        self._c = _record(
            _ControllerC, law=law, sig=controller._signals, pi_in=controller._pi_in, v=out[0],
            Ysig=out[1], A=out[2], sigma=out[3], pi_hat=self._pi_hat, Y_sigma=self._Y_sigma,
            h_K_pi=self._h_K_pi, eps=act.eps, mu_max=act.mu_max, act_work=self._act_work, nc=nc,
            nu=nu, n_pi=npi,
        )  # fmt: skip
        self._head = (ctypes.addressof(self._p), ctypes.addressof(self._c))
        a = lambda arr: arr.ctypes.data  # noqa: E731
        self._tail = (a(self._tau), a(self._e), a(self._rows), width, a(self._n_rows))

    def run(
        self,
        t0: float,
        k0: int,
        k1: int,
        ref: tuple[np.ndarray, ...],
        tau_out: np.ndarray,
        e_out: np.ndarray,
        writer: Any,
    ) -> tuple[int, np.ndarray, np.ndarray]:
        """Steps k0 .. k1 − 1 (``ref``: the reference at k0 .. k1 − 1 at least); the recorded rows
        go to ``writer``.  (The first step not taken, τ and e at t_k there.)"""
        p, c, integ = self.plant, self.controller, self.plant.integrator
        self._x[:], self._y[:] = p.x, p.y
        scal = self._scal
        scal[0] = math.nan if integ._h_next is None else integ._h_next
        scal[1] = math.nan if integ._h_jump is None else integ._h_jump
        if integ._u_prev is None:
            scal[2] = 0.0
        else:
            scal[2] = 1.0
            self._u_prev[:] = integ._u_prev
        self._stats[:] = (integ.stats.accepted, integ.stats.rejected)
        self._rng.s[:] = p._rng.state
        self._pi_hat[:] = c._pi_hat
        self._tau[:], self._e[:] = tau_out, e_out
        self._n_rows[0] = 0
        rq, rqd, rqdd = (np.ascontiguousarray(r, dtype=float) for r in ref)
        k = int(
            self._fn(
                *self._head,
                t0,
                self.h,
                k0,
                k1,
                self.every,
                int(self.gs),
                rq.ctypes.data,
                rqd.ctypes.data,
                rqdd.ctypes.data,
                *self._tail,
            )  # fmt: skip
        )
        for j in range(int(self._n_rows[0])):
            writer.row()[:] = self._rows[j]
        if k > k0:  # the state after step k − 1
            p.x, p.y = self._x.copy(), self._y.copy()
            p.t = t0 + k * self.h
            integ._h_next = float(scal[0])
            integ._h_jump = None if math.isnan(scal[1]) else float(scal[1])
            integ._u_prev = self._u_prev.copy()
            integ.stats.accepted, integ.stats.rejected = int(self._stats[0]), int(self._stats[1])
            p._rng.state = list(self._rng.s)
            c._pi_hat, c._Y_sigma = self._pi_hat.copy(), self._Y_sigma.copy()
            return k, self._tau.copy(), self._e.copy()
        return k, tau_out, e_out


BLOCK = 256  # the most steps of one call (closed_loop's reference block)
