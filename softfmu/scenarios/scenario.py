"""Loading, building and running a scenario (see the package docstring for the format)."""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..cliutil import parse_assignments, read_toml
from ..control import LQR, ComputedTorque, PDPlus, Reference, ReferenceChannel, SlotineLi
from ..control.slotine_li import Controller
from ..errors import ParameterError, unknown_name
from ..models import MODELS, Model
from ..params import ModelParams
from ..runtime.integrator import IntegratorSettings
from ..sim.closed_loop import ClosedLoopResult, simulate
from ..sim.metrics import Metrics, metrics
from ..sim.plant import Disturbance, Noise, Plant
from .keys import TABLES, check

DATA = Path(__file__).with_name("data")
CONTROLLERS = ("slotine_li", "pd", "pd_plus", "computed_torque", "lqr")
LOOPS = ("sampled", "continuous")


def parse_overrides(pairs: list[str]) -> dict[str, Any]:
    """``KEY=VALUE`` strings (VALUE read as TOML: ``3``, ``[1, 2]``, ``"x"``) as the overrides
    :func:`load` takes: ``["controller.Lambda=3"]`` → ``{"controller.Lambda": 3}``."""
    return parse_assignments(pairs, "KEY=VALUE (TOML value)")


def available() -> list[str]:
    """Names of the scenarios shipped with the package."""
    return sorted(p.stem for p in DATA.glob("*.toml"))


def _set_dotted(d: dict[str, Any], key: str, value: Any, where: str) -> None:
    parts = key.split(".")
    node = d
    for i, p in enumerate(parts[:-1]):
        if p in TABLES and i > 0 and p not in node:
            node[p] = {}  # e.g. controller.nominal.m on a scenario without a [controller.nominal]
        if not isinstance(node.get(p), dict):
            tables = [k for k, v in node.items() if isinstance(v, dict) and k != "variants"]
            owner = f"{where} {key!r}: " + (f"[{'.'.join(parts[:i])}]" if i else "the scenario")
            raise ParameterError(unknown_name("table", p, tables, owner))
        node = node[p]
    node[parts[-1]] = value


def load(
    name: str | Path,
    variants: Sequence[str] = (),
    overrides: dict[str, Any] | None = None,
) -> Scenario:
    """A shipped scenario by name (see :func:`available`) or a TOML file, with variants applied
    in order, then explicit dotted overrides."""
    path = Path(name)
    if not path.suffix:
        path = DATA / f"{name}.toml"
        if not path.exists():
            raise ParameterError(unknown_name("scenario", str(name), available()))
    data = read_toml(path, "scenario file")
    known = data.get("variants", {})
    for v in variants:
        if v not in known:
            raise ParameterError(unknown_name("variant", v, known, f"Scenario {path.stem!r}"))
        for key, value in known[v].items():
            _set_dotted(data, key, value, f"Variant {v!r}, key")
    for key, value in (overrides or {}).items():
        _set_dotted(data, key, value, "Override")
    check(path.stem, data)
    return Scenario(path.stem, data, tuple(variants))


def _params(cls: type[ModelParams], n: int, values: dict[str, Any], where: str) -> ModelParams:
    names = {f.name for f in cls.FIELDS}
    for key in values:
        if key not in names:
            raise ParameterError(unknown_name("parameter", key, names, where))
    missing = sorted(names - set(values))
    if missing:
        raise ParameterError(f"{where} lacks the parameter(s) {', '.join(missing)}.")
    return cls.from_values(n, values)


def _vector(value: Any, size: int, where: str) -> np.ndarray:
    a = np.asarray(value, dtype=float).reshape(-1)
    if a.size == 1:
        a = np.full(size, a[0])
    if a.size != size:
        raise ParameterError(f"{where} must have 1 or {size} entries, got {a.size}.")
    return a


def per_column(spec: dict[str, Any], columns: list[str], pi_nominal: np.ndarray) -> np.ndarray:
    """K_π from a table: ``default`` for every column, or ``relative = γ`` for
    K_π,p = γ π_p(nominal)² (adaptation scaled to each product's order of magnitude, so every
    estimate moves at the same relative rate); other keys are substrings of column names
    (e.g. ``"|g|"``) whose columns get that value (later keys win)."""
    if "default" in spec:
        out = np.full(len(columns), float(spec["default"]))
    elif "relative" in spec:
        out = float(spec["relative"]) * np.asarray(pi_nominal, dtype=float) ** 2
    else:
        raise ParameterError(f"controller.K_pi table needs 'default' or 'relative', got keys {sorted(spec)}.")
    for key, value in spec.items():
        if key in ("default", "relative"):
            continue
        hit = np.array([key in c for c in columns])
        if not hit.any():
            raise ParameterError(f"controller.K_pi: no regressor column name contains {key!r}.")
        out[hit] = float(value)
    return out


@dataclass
class Scenario:
    name: str
    data: dict[str, Any]
    variants: tuple[str, ...] = ()

    # -- sections ------------------------------------------------------------------------
    def _section(self, key: str) -> dict[str, Any]:
        sec = self.data.get(key)
        if not isinstance(sec, dict):
            raise ParameterError(f"Scenario {self.name!r}: missing table [{key}].")
        return sec

    @property
    def title(self) -> str:
        return str(self.data.get("title", self.name))

    @property
    def experiment(self) -> dict[str, Any]:
        exp = dict(self._section("experiment"))
        for key in ("step", "stop"):
            v = exp.get(key)
            if not isinstance(v, int | float) or not (math.isfinite(v) and v > 0):
                raise ParameterError(f"Scenario {self.name!r}: experiment.{key} must be > 0 s, got {v!r}.")
        return exp

    @property
    def loop(self) -> str:
        """``sampled`` (the co-simulation loop, the default) or ``continuous`` (Theorem 1:
        controller inside the right-hand side; ``experiment.step`` is then the output interval)."""
        loop = self.experiment.get("loop", "sampled")
        if loop not in LOOPS:
            raise ParameterError(
                f"Scenario {self.name!r}: experiment.loop must be one of {LOOPS}, got {loop!r}."
            )
        return str(loop)

    def loop_settings(self) -> IntegratorSettings:
        """The continuous loop's integrator: the plant's settings with ``experiment.loop_rtol``,
        ``experiment.loop_atol`` where given (velocity errors absolute)."""
        exp = self.experiment
        kw = {k: exp[f"loop_{k}"] for k in ("rtol", "atol") if f"loop_{k}" in exp}
        return self.integrator_settings().with_(velocity_error="absolute", **kw)

    @property
    def record_every(self) -> int:
        """``experiment.record_every``: rows at every k-th step of the sampled loop (default 1)."""
        v = self.experiment.get("record_every", 1)
        if not isinstance(v, int) or isinstance(v, bool) or v < 1:
            raise ParameterError(
                f"Scenario {self.name!r}: experiment.record_every must be a positive integer, got {v!r}."
            )
        return v

    @property
    def h(self) -> float:
        return float(self.experiment["step"])

    @property
    def t_end(self) -> float:
        return float(self.experiment["stop"])

    # -- plant ---------------------------------------------------------------------------
    def model_class(self, section: str) -> type[Model]:
        kind = self._section(section).get("model")
        if kind not in MODELS:
            raise ParameterError(
                f"Scenario {self.name!r}: {section}.model must be one of {sorted(MODELS)}, got {kind!r}."
            )
        return MODELS[kind]

    def plant_params(self) -> ModelParams:
        sec = self._section("plant")
        cls = self.model_class("plant")
        return _params(
            cls.Params, int(sec.get("n", 1)), sec.get("params", {}), f"scenario {self.name!r}: plant.params"
        )

    def plant_model(self) -> Model:
        return self.model_class("plant")(self.plant_params())

    def reference(self) -> Reference:
        sec = self._section("reference")
        chans = sec.get("channels")
        if not isinstance(chans, list) or not chans:
            raise ParameterError(f"Scenario {self.name!r}: reference.channels must be a non-empty list.")
        return Reference([ReferenceChannel(**ch) for ch in chans])

    def initial_state(self, model: Model) -> tuple[np.ndarray, np.ndarray]:
        """q(0) = q_d(0) − e0 on the controlled coordinates (the paper states initial
        errors), plus q0 on all coordinates; q̇(0) = qd0."""
        init = self._section("plant").get("initial", {})
        q0 = _vector(init.get("q0", 0.0), model.nq, "plant.initial.q0")
        ref = self.reference()
        e0 = _vector(init.get("e0", 0.0), ref.n, "plant.initial.e0")
        q0[: ref.n] += ref.sample(0.0)[0] - e0
        return q0, _vector(init.get("qd0", 0.0), model.nq, "plant.initial.qd0")

    def integrator_settings(self) -> IntegratorSettings:
        """The plant's integrator settings ([plant.integrator], defaults for the rest)."""
        return IntegratorSettings(**self._section("plant").get("integrator", {}))

    def noise(self) -> Noise:
        return Noise(**self._section("plant").get("noise", {}))

    def plant(self, model: Model | None = None) -> Plant:
        sec = self._section("plant")
        model = model or self.plant_model()
        q0, qd0 = self.initial_state(model)
        dist = dict(sec.get("disturbance", {}))
        if "direction" in dist:
            dist["direction"] = tuple(dist["direction"])
        return Plant(
            model,
            q0,
            qd0,
            self.noise(),
            Disturbance(**dist),
            self.integrator_settings(),
        )

    # -- controller ----------------------------------------------------------------------
    def controller_params(self) -> ModelParams:
        """What the controller believes: the plant's parameters (converted to the controller
        model's class), with the ``nominal`` table's values and the ``nominal_error`` factor
        applied to every physical parameter (gravity excluded)."""
        sec = self._section("controller")
        cls = self.model_class("controller").Params
        plant = self._section("plant").get("params", {})
        values = {f.name: plant[f.name] for f in cls.FIELDS if f.name in plant}
        values.update(sec.get("nominal", {}))
        factor = float(sec.get("nominal_error", 1.0))
        if not (math.isfinite(factor) and factor > 0):
            raise ParameterError(f"controller.nominal_error must be > 0, got {factor!r}.")
        for f in cls.FIELDS:
            if f.name != "g" and f.name in values:
                values[f.name] = np.asarray(values[f.name], float) * factor
        n = int(sec.get("n", self._section("plant").get("n", 1)))
        return _params(cls, n, values, f"scenario {self.name!r}: controller model parameters")

    def controller(self, model: Model | None = None) -> Controller:
        sec = self._section("controller")
        kind = sec.get("kind", "slotine_li")
        model = model or self.model_class("controller")(self.controller_params())
        g = {k: v for k, v in sec.items() if k not in ("kind", "model", "n", "nominal", "nominal_error")}
        try:
            if kind == "slotine_li":
                if isinstance(g.get("K_pi"), dict):
                    variant = g.get("variant", "auto")
                    g["K_pi"] = per_column(
                        g["K_pi"], model.regressor_names(variant), model.pi(variant=variant)
                    )
                return SlotineLi(model, **g)
            if kind == "pd_plus":
                return PDPlus(model, **{k: g[k] for k in ("Lambda", "Kd")})
            if kind == "pd":  # the same law without any model: π̂ ≡ 0
                return SlotineLi(model, g["Lambda"], g["Kd"], 0.0)
            if kind == "computed_torque":
                return ComputedTorque(model, g["Kp"], g["Kv"])
            if kind == "lqr":
                return LQR(model, self.h, **{k: g[k] for k in ("Q_q", "Q_qd", "R") if k in g})
        except KeyError as exc:  # keys.check has named unknown gains and missing required ones
            raise ParameterError(
                f"Scenario {self.name!r}: controller {kind!r} needs the gain {exc.args[0]} (not given)."
            ) from None
        raise ParameterError(
            f"Scenario {self.name!r}: controller.kind must be one of {CONTROLLERS}, got {kind!r}."
        )

    def with_controller(self, kind: str, **gains: Any) -> Scenario:
        """The same scenario with another controller section (kind, gains)."""
        data = copy.deepcopy(self.data)
        keep = {
            k: v for k, v in data["controller"].items() if k in ("model", "n", "nominal", "nominal_error")
        }
        data["controller"] = {**keep, "kind": kind, **gains}
        return Scenario(self.name, data, self.variants)

    # -- running -------------------------------------------------------------------------
    def run(
        self,
        scheme: str | None = None,
        progress: Callable[[float], None] | None = None,
        loop: str | None = None,
    ) -> ClosedLoopResult:
        """The closed loop: sampled (``scheme`` or the scenario's) or continuous (``loop``, or the
        scenario's ``experiment.loop``)."""
        exp = self.experiment
        loop = loop or self.loop
        if loop not in LOOPS:
            raise ParameterError(f"Loop must be one of {LOOPS}, got {loop!r}.")
        if loop == "continuous":
            from ..sim.continuous import simulate_continuous

            ctrl = self.controller()
            if not isinstance(ctrl, SlotineLi):
                raise ParameterError(
                    f"Scenario {self.name!r}: the continuous loop needs controller.kind slotine_li or pd."
                )
            res = simulate_continuous(
                self.plant(), ctrl, self.reference(), self.h, self.t_end, self.loop_settings(), progress
            )
            res.info.update(scenario=self.name, variants=list(self.variants), loop="continuous")
            return res
        res = simulate(
            self.plant(),
            self.controller(),
            self.reference(),
            self.h,
            self.t_end,
            scheme or exp.get("scheme", "jacobi"),
            progress,
            self.record_every,
        )
        res.info.update(scenario=self.name, variants=list(self.variants), loop="sampled")
        return res

    def windows(self) -> dict[str, float]:
        """The metric windows: t_transient, t_dist (the disturbance onset, inf without one) and
        t_recover [s] (:func:`softfmu.sim.metrics.metrics`)."""
        exp = self.experiment
        dist = self._section("plant").get("disturbance", {})
        t_dist = float(dist.get("start", math.inf)) if dist.get("magnitude", 0.0) else math.inf
        return {
            "t_transient": float(exp.get("t_transient", 0.0)),
            "t_dist": t_dist,
            "t_recover": float(exp.get("t_recover", 0.0)),
        }

    def metrics(self, res: ClosedLoopResult) -> Metrics:
        return metrics(res, **self.windows())
