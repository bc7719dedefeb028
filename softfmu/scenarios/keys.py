"""The keys a scenario may have, and the check that names a misspelt one.

A key the code does not read (``experiment.t_end`` for ``experiment.stop``, a gain
``Lamda``) would otherwise be accepted and ignored, or end in a Python ``TypeError``.  The
valid keys come from the classes that read them: the parameter classes' ``FIELDS``, the
dataclasses of noise, disturbance, integrator and reference channel, the controllers'
constructors.
"""

from __future__ import annotations

import inspect
from dataclasses import fields
from typing import Any

from ..control import LQR, ComputedTorque, PDPlus, ReferenceChannel, SlotineLi
from ..errors import ParameterError, one_of, unknown_name
from ..models import MODELS
from ..runtime.integrator import IntegratorSettings
from ..sim.plant import Disturbance, Noise

#: the tables a ``--set`` override may create when the scenario has none
TABLES = ("params", "initial", "noise", "disturbance", "integrator", "nominal")
TOP = ("title", "description", "plant", "controller", "reference", "experiment", "variants")
PLANT = ("model", "n", "params", "initial", "noise", "disturbance", "integrator")
INITIAL = ("e0", "q0", "qd0")
EXPERIMENT = (
    "step",
    "stop",
    "scheme",
    "t_transient",
    "t_recover",
    "loop",
    "loop_rtol",
    "loop_atol",
    "record_every",
)
#: other spellings of experiment keys (the command line's names among them)
EXPERIMENT_ALIASES = {
    "t_end": "stop",
    "t_stop": "stop",
    "stop_time": "stop",
    "duration": "stop",
    "h": "step",
    "dt": "step",
    "step_size": "step",
}
CONTROLLER = ("kind", "model", "n", "nominal", "nominal_error")
#: what each controller kind builds (its gains are that class's constructor arguments)
_CLASSES: dict[str, type] = {
    "slotine_li": SlotineLi,
    "pd": SlotineLi,  # the same law without a model: π̂ ≡ 0
    "pd_plus": PDPlus,
    "computed_torque": ComputedTorque,
    "lqr": LQR,
}
#: constructor arguments a scenario cannot give (objects, or set from the experiment)
_NOT_GAINS = ("self", "model", "h", "actuation", "q_star")


def gains(kind: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(required, optional) gains of a controller kind, from its class's constructor."""
    sig = inspect.signature(_CLASSES[kind])
    req: list[str] = []
    opt: list[str] = []
    for p in sig.parameters.values():
        if p.name in _NOT_GAINS or p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
            continue
        (req if p.default is p.empty else opt).append(p.name)
    if kind == "pd":  # Λ and K_d only; K_π and the estimate's settings are ignored
        return ("Lambda", "Kd"), tuple(n for n in (*req, *opt) if n not in ("Lambda", "Kd"))
    return tuple(req), tuple(opt)


def _names(cls: type) -> tuple[str, ...]:
    return tuple(f.name for f in fields(cls))


def _table(value: Any, where: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise ParameterError(f"{where} must be a table, got {value!r}.")
    return value


def _keys(
    table: dict[str, Any],
    valid: tuple[str, ...],
    owner: str,
    aliases: dict[str, str] | None = None,
    what: str = "key",
) -> None:
    for key in table:
        if key not in valid:
            raise ParameterError(unknown_name(what, key, valid, owner, aliases))


def _params_keys(table: Any, model: Any, where: str, scenario: str) -> None:
    section = where.split(".")[0]
    if model not in MODELS:
        raise ParameterError(f"{scenario}: " + one_of(f"{section}.model", model, MODELS))
    names = tuple(f.name for f in MODELS[model].Params.FIELDS)
    _keys(_table(table, f"{scenario}: {where}"), names, f"{scenario}: [{where}] ({model})", what="parameter")


def check(name: str, data: dict[str, Any]) -> None:
    """Every key of the scenario ``name`` is one the code reads; a ParameterError names the
    first that is not, the closest valid one and the valid list."""
    sc = f"Scenario {name!r}"
    _keys(data, TOP, sc)
    plant = _table(data.get("plant", {}), f"{sc}: [plant]")
    _keys(plant, PLANT, f"{sc}: [plant]")
    _params_keys(plant.get("params", {}), plant.get("model"), "plant.params", sc)
    for key, valid in (
        ("initial", INITIAL),
        ("noise", _names(Noise)),
        ("disturbance", _names(Disturbance)),
        ("integrator", _names(IntegratorSettings)),
    ):
        _keys(_table(plant.get(key, {}), f"{sc}: plant.{key}"), valid, f"{sc}: [plant.{key}]")
    exp = _table(data.get("experiment", {}), f"{sc}: [experiment]")
    _keys(exp, EXPERIMENT, f"{sc}: [experiment]", EXPERIMENT_ALIASES)
    ref = _table(data.get("reference", {}), f"{sc}: [reference]")
    _keys(ref, ("channels",), f"{sc}: [reference]")
    chans = ref.get("channels", [])
    for j, ch in enumerate(chans if isinstance(chans, list) else []):
        _keys(
            _table(ch, f"{sc}: reference channel {j + 1}"),
            _names(ReferenceChannel),
            f"{sc}: reference channel {j + 1}",
        )
    ctrl = _table(data.get("controller", {}), f"{sc}: [controller]")
    kind = ctrl.get("kind", "slotine_li")
    if kind not in _CLASSES:
        raise ParameterError(f"{sc}: " + one_of("controller.kind", kind, _CLASSES))
    req, opt = gains(kind)
    _keys(ctrl, (*CONTROLLER, *req, *opt), f"{sc}: controller {kind!r}")
    missing = [g for g in req if g not in ctrl]
    if missing:
        raise ParameterError(
            f"{sc}: Controller {kind!r} needs the gain{'s' if len(missing) > 1 else ''} "
            f"{', '.join(missing)} (not given)."
        )
    _params_keys(ctrl.get("nominal", {}), ctrl.get("model"), "controller.nominal", sc)
