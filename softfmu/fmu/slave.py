"""The FMU side: pythonfmu slaves that are thin wrappers over the library's objects.

Each FMU bundles a private copy of the softfmu runtime under a package name of its own, with
``fmu.json`` (its :class:`~softfmu.fmu.spec.FmuSpec`) and ``kernels/`` (compiled model
functions) at the package's top.  A slave registers its variables from ``fmu.json``, keeps
every value in one list indexed by value reference, and wraps

* plants: :class:`softfmu.sim.plant.Plant` (``step(h, tau, f_ext)``, one noise sample per
  communication point);
* controllers: a :class:`softfmu.control.Controller` (``step`` at each doStep: τ from the inputs
  at t, π̂ advanced by h);
* references: :class:`softfmu.control.Reference` (outputs at t + h after doStep(t, h)).

No exception leaves a callback (pythonfmu turns one into fmi2Fatal and a broken process):
errors are logged with status error and the next doStep returns False (fmi2Discard).

Every file an instance reads (``fmu.json``, the kernels) is found from the ``resources``
folder the host passed to *this* instantiation, not from the imported module's location: a
Python host that unpacks the FMU again for a second run (fmpy's ``simulate_fmu`` does, then
deletes the folder) keeps the first run's modules imported, and their folder is gone.

:func:`finalize_python_at_exit` works around pythonfmu 0.7.0's exit-time heap corruption
in C hosts (see its docstring).
"""

from __future__ import annotations

import ctypes
import json
import math
import os
import sys
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any, ClassVar, Protocol

import numpy as np
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Status

from ..control.actuation import ActuationInverse
from ..control.baselines import ComputedTorque, PDPlus
from ..control.reference import Reference, ReferenceChannel
from ..control.slotine_li import Controller, ControllerState, SlotineLi
from ..errors import FMUError, ParameterError
from ..models import MODELS
from ..models.base import Model
from ..runtime.bundle import BundledKernelSet
from ..runtime.integrator import IntegratorSettings
from ..sim.plant import Disturbance, Noise, Plant, PlantState
from .controllers import ScipyLQR

_PKG = Path(__file__).resolve().parents[1]
SPEC_FILE = "fmu.json"
REFERENCE_KINDS = ("constant", "sine", "smooth_step")
VELOCITY_ERRORS = ("absolute", "position")  # = spec.VELOCITY_ERRORS (this module is bundled alone)


_HELD: list[dict[str, Any]] = []


def hold(module_globals: dict[str, Any]) -> None:
    """Keep one more reference to a slave module's globals.

    pythonfmu 0.7.0's ``findClass`` (run at every fmi2Instantiate) executes the slave module's
    code again in the module's namespace and then releases a reference to that namespace it
    never took (``Py_DECREF`` of the borrowed ``PyModule_GetDict``).  A slave module that
    defines no functions has few references to its namespace, so after an instantiation or two
    the namespace is freed and the next instantiation fails ("module has no attribute").  The
    generated slave module calls this at every execution: one reference taken per one released.
    """
    _HELD.append(module_globals)


class Values(Protocol):
    """Parameter values by name (the slave, or the spec's defaults at build time)."""

    def vec(self, name: str) -> np.ndarray: ...

    def scalar(self, name: str) -> float: ...

    def integer(self, name: str) -> int: ...


def package_dir(resources: str | None) -> Path:
    """The bundled package's folder in the ``resources`` folder of this instantiation (the
    imported module's own folder when there is none: the builder instantiates the class
    outside any FMU)."""
    if resources:
        here = Path(resources) / _PKG.name
        if (here / SPEC_FILE).is_file():
            return here
    return _PKG


def spec(pkg: Path = _PKG) -> dict[str, Any]:
    """The FMU's specification (``fmu.json`` at the top of the bundled package)."""
    out: dict[str, Any] = json.loads((pkg / SPEC_FILE).read_text(encoding="utf-8"))
    return out


_EXIT_HOOKED: set[str] = set()


def finalize_python_at_exit(resources: str | None, identifier: str) -> bool:
    """Make a C host's exit finalize Python before pythonfmu's binary destroys its state.

    pythonfmu 0.7.0's binary keeps the embedded interpreter in a global ``shared_ptr`` and
    also clears that pointer from an ELF destructor (``finalizePythonInterpreter``).  A host
    that exits without unloading the FMU's library (fmuCheck, OMSimulator) runs the global's
    C++ destructor first (``exit`` handlers) and the ELF destructor after it (``_dl_fini``),
    which then releases the already freed control block: a double free, reported later by
    glibc as ``free(): corrupted unsorted chunks`` (valgrind: "Invalid read ... in
    finalizePythonInterpreter ... inside a block free'd by __run_exit_handlers").

    Here, once per loaded copy of the binary: pin the library (``dlopen`` with
    ``RTLD_NOLOAD`` of the very file the host loaded: it is not unloaded before exit) and
    register its ``finalizePythonInterpreter`` as an exit handler.  Exit handlers run in the
    reverse order of registration, so this one, registered after the library's globals, runs
    first: it finalizes the interpreter while everything is intact and clears the pointer, and
    the two later destructors find nothing to release.  In a Python host (the interpreter
    belongs to the host) the call only joins pythonfmu's idle thread.  Returns whether the
    handler was registered (False outside a C-loaded FMU, e.g. at build time)."""
    if not resources or not sys.platform.startswith("linux"):
        return False
    so = Path(resources).parent / "binaries" / "linux64" / f"{identifier}.so"
    key = str(so.resolve()) if so.exists() else ""
    if not key or key in _EXIT_HOOKED:
        return False
    try:
        lib = ctypes.CDLL(key, mode=os.RTLD_NOW | os.RTLD_NOLOAD)  # only the loaded copy; pins it
        fin = ctypes.cast(lib.finalizePythonInterpreter, ctypes.c_void_p)
        cxa_atexit = ctypes.CDLL(None)["__cxa_atexit"]
    except (OSError, AttributeError):
        return False  # not loaded by a host (or not pythonfmu's binary): nothing to do
    cxa_atexit.argtypes = (ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p)
    cxa_atexit.restype = ctypes.c_int
    if cxa_atexit(fin, None, None) != 0:
        return False
    _EXIT_HOOKED.add(key)
    return True


def bundled_model(kind: str, n: int, params: Any, pkg: Path = _PKG) -> Model:
    """The model ``kind`` with its kernels from the FMU's bundle in ``pkg`` (a kernel set of
    its own per instance: no buffers shared between instances)."""
    return MODELS[kind](params, kernels=BundledKernelSet(pkg / "kernels" / f"{kind}-n{n}"))


class SoftSlave(Fmi2Slave):
    """Variables from the spec; values in ``self._v`` (index = value reference)."""

    author = "softfmu"
    version = "0.1.0"
    license = "MIT"

    _role: ClassVar[str] = ""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self._pkg = package_dir(self.resources)
        self._spec = sp = spec(self._pkg)
        finalize_python_at_exit(self.resources, sp["identifier"])
        self.modelName = sp["identifier"]
        self.description = sp["description"]
        self.default_experiment = DefaultExperiment(start_time=0.0, step_size=sp["step_size"])
        self._v: list[Any] = []
        self._slot: dict[str, slice] = {}
        self._is_real: list[bool] = []
        self._is_param: list[bool] = []
        for g in sp["groups"]:
            first = len(self._v)
            real = g["type"] == "Real"
            caus = getattr(Fmi2Causality, g["causality"])
            for name, start, desc in zip(g["names"], g["start"], g["description"], strict=True):
                vr = len(self._v)
                self._v.append(float(start) if real else int(start))
                self._is_real.append(real)
                self._is_param.append(g["causality"] == "parameter")
                kw: dict[str, Any] = {"causality": caus, "description": desc, "getter": self._getter(vr)}
                if g["causality"] == "parameter":
                    kw["variability"] = Fmi2Variability.fixed
                elif real:
                    kw["variability"] = Fmi2Variability.continuous
                else:
                    kw["variability"] = Fmi2Variability.discrete
                if g["causality"] != "output":
                    kw["setter"] = self._setter(vr)
                self.register_variable((Real if real else Integer)(name, **kw))
            self._slot[g["name"]] = slice(first, len(self._v))
        self._t0 = 0.0
        self._t = 0.0
        self._error = ""  # set when initialization failed: every step refuses with it
        self._initialized = False

    def log(
        self, msg: str, status: Fmi2Status = Fmi2Status.ok, category: str | None = None, debug: Any = None
    ) -> None:
        """As pythonfmu's, with ``%`` escaped: FMI loggers treat the message as a printf format."""
        super().log(msg.replace("%", "%%"), status, category)

    # -- values --------------------------------------------------------------------------
    def _getter(self, vr: int) -> Any:
        return lambda: self._v[vr]

    def _setter(self, vr: int) -> Any:
        def set_value(value: Any) -> None:
            self._v[vr] = value

        return set_value

    def vec(self, name: str) -> np.ndarray:
        return np.array(self._v[self._slot[name]], dtype=float)

    def scalar(self, name: str) -> float:
        return float(self._v[self._slot[name].start])

    def integer(self, name: str) -> int:
        return int(self._v[self._slot[name].start])

    def has(self, name: str) -> bool:
        return name in self._slot

    def span(self, *names: str) -> slice:
        """The value references of consecutive variable groups (one read or write per step
        instead of one per group); the spec orders them so (checked here)."""
        slots = [self._slot[n] for n in names]
        if any(a.stop != b.start for a, b in zip(slots, slots[1:], strict=False)):
            raise FMUError(f"{self.modelName}: The variable groups {names} are not consecutive.")
        return slice(slots[0].start, slots[-1].stop)

    def publish(self, name: str, values: Any) -> None:
        self._v[self._slot[name]] = np.asarray(values, dtype=float).reshape(-1).tolist()

    def _bad_vr(self, vrs: Any, real: bool) -> str:
        for vr in vrs:
            if not (0 <= vr < len(self._v)) or self._is_real[vr] != real:
                return f"value reference {vr} is not a{' Real' if real else 'n Integer'} variable"
        return ""

    def get_real(self, vrs: list[int]) -> list[float]:
        try:
            v = self._v
            return [float(v[vr]) for vr in vrs]
        except Exception:
            return self._refuse_get(vrs, True)

    def get_integer(self, vrs: list[int]) -> list[int]:
        try:
            v = self._v
            return [int(v[vr]) for vr in vrs]
        except Exception:
            return self._refuse_get(vrs, False)  # type: ignore[return-value]

    def _refuse_get(self, vrs: list[int], real: bool) -> list[Any]:
        self.log(f"get: {self._bad_vr(vrs, real) or traceback.format_exc()}", Fmi2Status.error)
        return [math.nan if real else 0 for _ in vrs]

    def set_real(self, vrs: list[int], values: list[float]) -> None:
        self._set(vrs, values, True)

    def set_integer(self, vrs: list[int], values: list[int]) -> None:
        self._set(vrs, values, False)

    def _set(self, vrs: list[int], values: list[Any], real: bool) -> None:
        try:
            v, is_real, is_param = self._v, self._is_real, self._is_param
            conv = float if real else int
            for vr, x in zip(vrs, values, strict=True):
                if vr < 0 or is_real[vr] != real:
                    self.log(f"set: {self._bad_vr([vr], real)}; ignored", Fmi2Status.error)
                elif self._initialized and is_param[vr]:
                    if v[vr] != x:
                        self.log(
                            f"parameter {self.vars[vr].name} cannot change after initialization; ignored",
                            Fmi2Status.warning,
                        )
                else:
                    v[vr] = conv(x)
        except Exception:
            self.log(f"set: {self._bad_vr(vrs, real) or traceback.format_exc()}", Fmi2Status.error)

    # -- life cycle ----------------------------------------------------------------------
    def setup_experiment(self, start_time: float, stop_time: Any = None, tolerance: Any = None) -> None:
        self._t0 = self._t = float(start_time)

    def exit_initialization_mode(self) -> None:
        try:
            self._initialize()
            self._initialized = True
        except Exception as exc:
            self._initialized = True
            self._error = f"{self.modelName}: initialization failed: {exc}"
            if not isinstance(exc, ValueError | ArithmeticError | RuntimeError):
                self._error += "\n" + traceback.format_exc()
            for g in self._spec["groups"]:
                if g["causality"] == "output" and g["type"] == "Real":
                    self.publish(g["name"], [math.nan] * len(g["names"]))
            self.log(self._error, Fmi2Status.error)

    def do_step(self, current_time: float, step_size: float) -> bool:
        try:
            if self._error:
                self.log(self._error, Fmi2Status.error)
                return False
            if not self._initialized:
                self.log("doStep before exitInitializationMode", Fmi2Status.error)
                return False
            if not (math.isfinite(step_size) and step_size > 0):
                self.log(f"communication step must be > 0 s, got {step_size!r}", Fmi2Status.error)
                return False
            self._step(float(current_time), float(step_size))
            self._t = current_time + step_size
            return True
        except Exception as exc:
            detail = "" if isinstance(exc, ValueError | ArithmeticError) else "\n" + traceback.format_exc()
            self.log(
                f"{self.modelName}: step at t = {current_time:.9g} s failed: {exc}{detail}", Fmi2Status.error
            )
            return False

    def _factory(self, kind: str, n: int, params: Any) -> Model:
        return bundled_model(kind, n, params, self._pkg)

    def _initialize(self) -> None:
        raise NotImplementedError

    def _step(self, t: float, h: float) -> None:
        raise NotImplementedError

    def _load_kernels(self, model: Model) -> None:
        """Load every kernel now (not at the first step) and log which back-end each runs on."""
        model.kernels.build_all()
        self.log(f"{self.modelName}: kernels {getattr(model.kernels, 'backends', {})}")

    # -- FMU state (getFMUstate / setFMUstate / serialization) --------------------------
    def _stateful(self) -> tuple[Any, Any] | None:
        """The library object whose state the FMU state holds (its ``get_state`` /
        ``set_state``) and the class of that state (``to_dict`` / ``from_dict``); None: none."""
        return None

    def _core_state(self) -> dict[str, Any]:
        s = self._stateful()
        return {} if s is None else s[0].get_state().to_dict()  # type: ignore[no-any-return]

    def _set_core_state(self, d: dict[str, Any]) -> None:
        s = self._stateful()
        if s is not None:
            s[0].set_state(s[1].from_dict(d))

    def _get_fmu_state(self) -> dict[str, Any]:
        try:
            return {
                "identifier": self.modelName,
                "v": list(self._v),
                "t": self._t,
                "t0": self._t0,
                "error": self._error,
                "initialized": self._initialized,
                "core": self._core_state() if self._initialized and not self._error else {},
            }
        except Exception:
            self.log(f"getFMUstate: {traceback.format_exc()}", Fmi2Status.error)
            return {"invalid": "getFMUstate failed"}

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        try:
            if state.get("identifier") != self.modelName:
                self.log(
                    f"setFMUstate: not a state of {self.modelName} ({state.get('invalid', '')})",
                    Fmi2Status.error,
                )
                return
            self._v = list(state["v"])
            self._t, self._t0 = state["t"], state["t0"]
            if state["core"] and not (self._initialized and not self._error):
                self._initialize()  # a state saved after initialization, restored before it
                self._v = list(state["v"])
            self._error, self._initialized = state["error"], state["initialized"]
            if state["core"]:
                self._set_core_state(state["core"])
        except Exception:
            self.log(f"setFMUstate: {traceback.format_exc()}", Fmi2Status.error)

    @staticmethod
    def _fmu_state_to_bytes(state: dict[str, Any]) -> bytes:
        try:
            return json.dumps(state).encode()
        except Exception:
            return b"{}"

    @staticmethod
    def _fmu_state_from_bytes(data: bytes) -> dict[str, Any]:
        try:
            out = json.loads(bytes(data).decode())
            return out if isinstance(out, dict) else {"invalid": "not a softfmu FMU state"}
        except Exception as exc:
            return {"invalid": f"not a softfmu FMU state ({exc})"}


ModelFactory = Callable[[str, int, Any], Model]


def _model_params(kind: str, get: Values) -> Any:
    cls = MODELS[kind].Params
    return cls(**{f.name: get.vec(f.name) for f in cls.FIELDS})


def _velocity_error(index: int) -> str:
    if not 0 <= index < len(VELOCITY_ERRORS):
        raise ParameterError(
            "integrator_velocity_error must be "
            + " or ".join(f"{i} ({k})" for i, k in enumerate(VELOCITY_ERRORS))
            + f", got {index}."
        )
    return VELOCITY_ERRORS[index]


def make_plant(sp: dict[str, Any], get: Values, t0: float, factory: ModelFactory = bundled_model) -> Plant:
    """The plant an FMU of spec ``sp`` runs, from its parameter values."""
    model = factory(sp["model"], sp["n"], _model_params(sp["model"], get))
    settings = IntegratorSettings(
        rtol=get.scalar("integrator_rtol"),
        atol=get.scalar("integrator_atol"),
        h_init=get.scalar("integrator_h_init") or None,
        h_max=get.scalar("integrator_h_max") or None,
        h_min=get.scalar("integrator_h_min"),
        max_substeps=get.integer("integrator_max_substeps"),
        velocity_error=_velocity_error(get.integer("integrator_velocity_error")),
    )
    noise = Noise(get.scalar("noise_q_std"), get.scalar("noise_qd_std"), get.integer("noise_seed"))
    dist = Disturbance(
        get.scalar("dist_magnitude"), tuple(get.vec("dist_direction")), get.scalar("dist_start")
    )
    return Plant(model, get.vec("q0"), get.vec("qd0"), noise, dist, settings, t0=t0)


def make_controller(sp: dict[str, Any], get: Values, factory: ModelFactory = bundled_model) -> Controller:
    """The controller an FMU of spec ``sp`` runs, from its parameter values."""
    kind, n, which = sp["model"], sp["n"], sp["controller"]
    model = factory(kind, n, _model_params(kind, get))
    if which == "lqr":
        return ScipyLQR(
            model, get.scalar("h"), get.vec("Q_q"), get.vec("Q_qd"), get.vec("R"), get.vec("q_star")
        )
    act = ActuationInverse(get.scalar("actuation_eps"), get.scalar("actuation_mu_max"))
    if which == "slotine_li":
        return SlotineLi(
            model,
            get.vec("Lambda"),
            get.vec("Kd"),
            get.vec("K_pi"),
            get.vec("pi_hat0"),
            act,
            variant=sp["variant"],
        )
    if which == "pd_plus":
        return PDPlus(model, get.vec("Lambda"), get.vec("Kd"), act)
    if which == "computed_torque":
        return ComputedTorque(model, get.vec("Kp"), get.vec("Kv"), act)
    raise ParameterError(
        f"Controller must be one of lqr, slotine_li, pd_plus, computed_torque, got {which!r}."
    )


def make_reference(get: Values) -> Reference:
    """The reference generator from its parameter values."""
    kinds = get.vec("kind")
    chans = []
    for j, k in enumerate(kinds):
        if not (k == int(k) and 0 <= int(k) < len(REFERENCE_KINDS)):
            raise ParameterError(
                f"kind[{j + 1}] must be one of "
                + ", ".join(f"{i} ({name})" for i, name in enumerate(REFERENCE_KINDS))
                + f", got {k:g}."
            )
        args = {
            key: float(get.vec(key)[j])
            for key in ("amplitude", "omega", "phase", "offset", "start", "duration")
        }
        try:
            chans.append(ReferenceChannel(REFERENCE_KINDS[int(k)], **args))
        except ValueError as exc:
            raise ParameterError(f"Channel {j + 1}: {str(exc).rstrip('.')}.") from None
    return Reference(chans)


class PlantSlave(SoftSlave):
    """tau, f_ext in; q, qd (measured), q_true, qd_true out."""

    plant: Plant

    def _initialize(self) -> None:
        self.plant = make_plant(self._spec, self, self._t0, self._factory)
        self._load_kernels(self.plant.model)
        self._out = self.span("q", "qd", "q_true", "qd_true")
        self._outputs()

    def _outputs(self) -> None:
        p = self.plant  # (q, qd) measured = p.y, (q_true, qd_true) = p.x
        self._v[self._out] = np.concatenate((p.y, p.x)).tolist()

    def _step(self, t: float, h: float) -> None:
        self.plant.t = t
        self.plant.step(h, self.vec("tau"), self.vec("f_ext"))
        self._outputs()

    def _stateful(self) -> tuple[Any, Any]:
        return self.plant, PlantState


class ControllerSlave(SoftSlave):
    """q, qd, q_d, qd_d, qdd_d in; tau, e (and pi_hat) out."""

    controller: Controller
    _warned = False

    def _initialize(self) -> None:
        self.controller = c = make_controller(self._spec, self, self._factory)
        if self.has("pi_hat"):
            self.publish("pi_hat", c.pi_hat)
        self._in = self.span("q", "qd", "q_d", "qd_d", "qdd_d")
        self._out = self.span("tau", "e")
        self._load_kernels(c.model)

    def _step(self, t: float, h: float) -> None:
        c = self.controller
        design_h = getattr(c, "h", None)
        if design_h is not None and abs(design_h - h) > 1e-9 * design_h and not self._warned:
            self.log(f"LQR designed for h = {design_h:g} s, stepped with h = {h:g} s", Fmi2Status.warning)
            self._warned = True
        X = np.array(self._v[self._in], dtype=float).reshape(5, -1)  # q, qd, q_d, qd_d, qdd_d
        out = c.step(X[0], X[1], X[2], X[3], X[4], h)
        self._v[self._out] = np.concatenate((out.tau, out.e)).tolist()
        if self.has("pi_hat"):
            self.publish("pi_hat", c.pi_hat)

    def _stateful(self) -> tuple[Any, Any]:
        return self.controller, ControllerState


class ReferenceSlave(SoftSlave):
    """q_d, qd_d, qdd_d out: the channels at the communication point."""

    reference: Reference

    def _initialize(self) -> None:
        self.reference = make_reference(self)
        if self.has("f_ext"):  # constant: published once
            self.publish("f_ext", self.vec("f_ext_const"))
        self._outputs(self._t0)

    def _outputs(self, t: float) -> None:
        q_d, qd_d, qdd_d = self.reference.sample(t)
        self.publish("q_d", q_d)
        self.publish("qd_d", qd_d)
        self.publish("qdd_d", qdd_d)

    def _step(self, t: float, h: float) -> None:
        self._outputs(t + h)
