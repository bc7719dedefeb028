"""One specification per FMU: its variables (names, types, causalities, defaults, units,
descriptions), the library objects it wraps and the kernels it bundles.

The same :class:`FmuSpec` writes the JSON the FMU's slave registers its variables from
(:meth:`FmuSpec.to_json`), the units of modelDescription.xml (:mod:`.build`) and
``fmus/README.md`` (:func:`readme`).  Port contract (docs/fmus.md): vectors are scalars ``name[k]``,
1-based; SI units; plants, controllers and references of one model fit each other by name.

Defaults come from the shipped scenario of the same model where there is one
(:mod:`softfmu.scenarios`), else from the parameter classes' ``uniform`` values.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..control.reference import ReferenceChannel
from ..errors import NotFoundError, ParameterError
from ..models import MODELS, Model
from ..params import Field, ModelParams

#: the generalized force and the per-coordinate parameters of an angular / linear coordinate
_BY_COORD = {
    "rad": {"q": "rad", "qd": "rad/s", "qdd": "rad/s2", "tau": "N.m", "k": "N.m/rad", "beta": "N.m.s/rad"},
    "m": {"q": "m", "qd": "m/s", "qdd": "m/s2", "tau": "N", "k": "N/m", "beta": "N.s/m"},
}
_FIELD_UNITS = {"m": "kg", "L0": "m", "D": "m", "inertia": "kg.m2", "g": "m/s2"}

#: the reference generator's channel kinds (Integer parameter ``kind[j]``)
REFERENCE_KINDS = ("constant", "sine", "smooth_step")
#: the plant's Integer parameter ``integrator_velocity_error`` (IntegratorSettings.velocity_error)
VELOCITY_ERRORS = ("absolute", "position")
CONTROLLERS = ("slotine_li", "pd_plus", "computed_torque", "lqr")
ROLES = ("plant", "controller", "reference")


@dataclass(frozen=True)
class Group:
    """A vector of scalar variables ``name[1..size]`` (or one scalar ``name`` if size is None).

    type : "Real" | "Integer"; causality : "input" | "output" | "parameter";
    start, unit, label : one per element (label: what the element is, e.g. "segment 2").
    """

    name: str
    type: str
    causality: str
    description: str
    start: tuple[Any, ...]
    unit: tuple[str, ...]
    label: tuple[str, ...] = ()
    scalar: bool = False

    @property
    def size(self) -> int:
        return len(self.start)

    def names(self) -> list[str]:
        return [self.name] if self.scalar else [f"{self.name}[{k + 1}]" for k in range(self.size)]

    def descriptions(self) -> list[str]:
        out = []
        for k in range(self.size):
            lab = self.label[k] if self.label else ""
            unit = self.unit[k]
            out.append(f"{lab + ': ' if lab else ''}{self.description}{f' [{unit}]' if unit else ''}")
        return out

    def to_json(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "type": self.type,
            "causality": self.causality,
            "scalar": self.scalar,
            "names": self.names(),
            "start": list(self.start),
            "unit": list(self.unit),
            "description": self.descriptions(),
        }


@dataclass(frozen=True)
class FmuSpec:
    """identifier : the FMU's model identifier (file name, binary name, slave class);
    role : plant, controller or reference; model, n : the model kind and segments;
    controller : its kind (controllers); variant : regressor variant (Slotine–Li).  The
    kernels an FMU bundles are found at build time (:func:`softfmu.fmu.build.needed_kernels`)."""

    identifier: str
    role: str
    model: str
    n: int
    description: str
    groups: tuple[Group, ...]
    controller: str = ""
    variant: str = "auto"
    step_size: float = 1e-3
    notes: tuple[str, ...] = field(default=())

    def group(self, name: str) -> Group:
        for g in self.groups:
            if g.name == name:
                return g
        raise NotFoundError(f"{self.identifier} has no variable group {name!r}.")

    def initial_dependencies(self) -> dict[str, tuple[str, ...]]:
        """Output group → the parameter groups its value at the end of initialization
        depends on (``ModelStructure/InitialUnknowns``); no output depends on an input then.

        * plant: the state outputs are the initial state (``q0``, ``qd0``), the measured ones
          plus the first noise sample (its std and the seed);
        * controller: τ and e keep their start value 0 until the first doStep; π̂ is π̂(0)
          (Slotine–Li: ``pi_hat0``; PD+: π of its nominal model, every model parameter);
        * reference: the channels at the start time (every channel parameter), f_ext =
          ``f_ext_const``.

        At a communication point (``ModelStructure/Outputs``) no output depends on an input
        either (:meth:`output_dependencies`)."""
        params = tuple(g.name for g in self.groups if g.causality == "parameter")
        deps: dict[str, tuple[str, ...]] = {}
        for g in self.groups:
            if g.causality != "output":
                continue
            if self.role == "plant":
                which = {"q": "q", "q_true": "q", "qd": "qd", "qd_true": "qd"}[g.name]
                noise = (f"noise_{which}_std", "noise_seed") if g.name in ("q", "qd") else ()
                deps[g.name] = (f"{which}0", *noise)
            elif self.role == "controller":
                if g.name != "pi_hat":
                    deps[g.name] = ()
                elif self.controller == "slotine_li":
                    deps[g.name] = ("pi_hat0",)
                else:
                    deps[g.name] = tuple(f.name for f in MODELS[self.model].Params.FIELDS)
            else:
                deps[g.name] = ("f_ext_const",) if g.name == "f_ext" else tuple(
                    p for p in params if p != "f_ext_const"
                )
        return deps

    def output_dependencies(self) -> dict[str, tuple[str, ...]]:
        """Output group → the input groups it depends on at a communication point
        (``ModelStructure/Outputs``): none, for every FMU.  Plants output their state; the
        reference has no inputs; a controller's τ (and e, π̂) after doStep(t, h) are computed
        from its inputs at t, during that doStep, and a later setReal of the inputs does not
        change them until the next doStep: no direct feed-through, so a plant–controller
        loop is no algebraic loop (the exchange of :mod:`softfmu.cosim.master`, libcosim's
        and ECOS's: outputs are read after the step, inputs set before the next)."""
        return {g.name: () for g in self.groups if g.causality == "output"}

    def to_json(self) -> dict[str, Any]:
        return {
            "identifier": self.identifier,
            "role": self.role,
            "model": self.model,
            "n": self.n,
            "controller": self.controller,
            "variant": self.variant,
            "description": self.description,
            "step_size": self.step_size,
            "groups": [g.to_json() for g in self.groups],
        }


# -- helpers -----------------------------------------------------------------------------
def _model(kind: str, n: int) -> Model:
    cls = MODELS[kind]
    return cls(cls.Params.uniform(n))  # type: ignore[attr-defined]


def _coord_units(model: Model, what: str, size: int | None = None) -> tuple[str, ...]:
    """The unit of ``what`` (q, qd, qdd, tau, k, beta) for each coordinate (or its first
    ``size``)."""
    cu = model.coordinate_units()
    return tuple(_BY_COORD[cu[j % len(cu)]][what] for j in range(model.nq if size is None else size))


def _tau_units(model: Model) -> tuple[str, ...]:
    return tuple(_BY_COORD[k]["tau"] for k in model.input_kinds())


def _floats(v: Any, size: int) -> tuple[float, ...]:
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.size == 1:
        a = np.full(size, a[0])
    if a.size != size:
        raise ParameterError(f"The default has {a.size} entries, expected {size}.")
    return tuple(float(x) for x in a)


def _vec(
    name: str, causality: str, desc: str, start: Any, unit: Any, label: Any = (), typ: str = "Real"
) -> Group:
    size = len(unit)
    return Group(
        name,
        typ,
        causality,
        desc,
        _floats(start, size) if typ == "Real" else tuple(start),
        tuple(unit),
        tuple(label),
    )


def _scalar(name: str, desc: str, start: Any, unit: str = "", typ: str = "Real") -> Group:
    s = float(start) if typ == "Real" else int(start)
    return Group(name, typ, "parameter", desc, (s,), (unit,), (), scalar=True)


def _param_groups(kind: str, model: Model, params: ModelParams, what: str) -> list[Group]:
    """One parameter group per field of the model's parameter class."""
    out = []
    cls = type(params)
    n = params.n_segments
    for f in cls.FIELDS:
        size = cls.field_size(f, n)
        out.append(
            _vec(
                f.name,
                "parameter",
                f"{what}{f.description}",
                getattr(params, f.name),
                _field_units(model, f, size),
                _field_labels(model, f, size),
            )
        )
    return out


def _field_units(model: Model, f: Field, size: int) -> tuple[str, ...]:
    if f.name in _FIELD_UNITS:
        return (_FIELD_UNITS[f.name],) * size
    if f.per == "coordinate":
        return _coord_units(model, f.name, size)
    return (_BY_COORD["rad"][f.name],) * size


def _field_labels(model: Model, f: Field, size: int) -> tuple[str, ...]:
    if f.per == "segment":
        return tuple(f"segment {i + 1}" for i in range(size))
    if f.per == "coordinate":
        return model.coordinate_labels()
    if f.per == "axis":
        return tuple(f"component {'xyz'[i]}" for i in range(size))
    return ()


def _scenario_for(kind: str, n: int, section: str) -> Any:
    """The shipped scenario whose ``section`` (plant or controller) is this model, or None."""
    from ..scenarios import available, load

    for name in available():
        sc = load(name)
        sec = sc.data.get(section, {})
        if sec.get("model") == kind and int(sec.get("n", sc.data["plant"].get("n", 1))) == n:
            return sc
    return None


def _step_size(kind: str, n: int, section: str) -> float:
    """The communication step of the shipped scenario of this model (DefaultExperiment), else 1 ms."""
    sc = _scenario_for(kind, n, section)
    return float(sc.h) if sc is not None else 1e-3


def _default_params(kind: str, n: int, section: str = "plant") -> ModelParams:
    sc = _scenario_for(kind, n, section)
    if sc is not None:
        return sc.plant_params() if section == "plant" else sc.controller_params()
    return MODELS[kind].default_params(n)


def _io(kind: str, model: Model, causality: str, names: tuple[str, ...], what: str) -> list[Group]:
    desc = {
        "q": "generalized coordinate",
        "qd": "generalized velocity",
        "q_true": "generalized coordinate, true (no noise)",
        "qd_true": "generalized velocity, true (no noise)",
        "q_d": "desired coordinate",
        "qd_d": "desired velocity",
        "qdd_d": "desired acceleration",
    }
    unit = {"q": "q", "qd": "qd", "q_true": "q", "qd_true": "qd", "q_d": "q", "qd_d": "qd", "qdd_d": "qdd"}
    labels = model.coordinate_labels()
    return [
        _vec(
            nm,
            causality,
            what + desc[nm],
            0.0,
            _coord_units(model, unit[nm]),
            labels,
        )
        for nm in names
    ]


# -- the FMUs ----------------------------------------------------------------------------
def _suffix(kind: str, n: int) -> str:
    return f"{kind}_n{n}" if MODELS[kind].SEGMENTED else kind


def plant_spec(kind: str, n: int = 4) -> FmuSpec:
    """The plant: :class:`softfmu.sim.plant.Plant` over the model ``kind`` of n segments."""
    model = _model(kind, n)
    params = _default_params(kind, n)
    sc = _scenario_for(kind, n, "plant")
    q0, qd0 = np.zeros(model.nq), np.zeros(model.nq)
    noise: dict[str, Any] = {}
    dist: dict[str, Any] = {}
    integ: dict[str, Any] = {}
    if sc is not None:  # the scenario's plant, as the library builds it
        pl = sc.plant()
        q0, qd0 = pl.q_true, pl.qd_true
        noise = {"q_std": pl.noise.q_std, "qd_std": pl.noise.qd_std, "seed": pl.noise.seed}
        d = pl.disturbance
        dist = {
            "magnitude": d.magnitude,
            "direction": d.direction,
            "start": d.start if np.isfinite(d.start) else 0.0,
        }
        st = pl.integrator.settings
        integ = {
            "rtol": st.rtol,
            "atol": st.atol,
            "h_init": st.h_init,
            "h_max": st.h_max,
            "h_min": st.h_min,
            "max_substeps": st.max_substeps,
            "velocity_error": VELOCITY_ERRORS.index(st.velocity_error),
        }
    dim = model.DIM
    labels = model.coordinate_labels()
    tip_labels = tuple(f"tip of segment {i // dim + 1}, {'xyz'[i % dim]}" for i in range(model.n_ext))
    groups = [
        _vec("tau", "input", "actuation", 0.0, _tau_units(model), model.input_labels()),
        _vec(
            "f_ext",
            "input",
            "external force at the segment tip, world frame",
            0.0,
            ("N",) * model.n_ext,
            tip_labels,
        ),
        *_io(kind, model, "output", ("q", "qd"), "measured (with noise) "),
        *_io(kind, model, "output", ("q_true", "qd_true"), ""),
        *_param_groups(kind, model, params, ""),
        _vec("q0", "parameter", "initial coordinate", q0, _coord_units(model, "q"), labels),
        _vec("qd0", "parameter", "initial velocity", qd0, _coord_units(model, "qd"), labels),
        _scalar(
            "noise_q_std", "std of the Gaussian noise on the measured q (rad or m)", noise.get("q_std", 0.0)
        ),
        _scalar(
            "noise_qd_std",
            "std of the Gaussian noise on the measured qd (rad/s or m/s)",
            noise.get("qd_std", 0.0),
        ),
        _scalar(
            "noise_seed",
            "seed of the noise generator (xoshiro256** seeded by splitmix64), >= 0",
            noise.get("seed", 0),
            typ="Integer",
        ),
        _scalar(
            "dist_magnitude",
            "step disturbance: force on every segment tip, 0 = none",
            dist.get("magnitude", 0.0),
            "N",
        ),
        _vec(
            "dist_direction",
            "parameter",
            "step disturbance: direction (world frame, normalized)",
            dist.get("direction", (1.0, 0.0, 0.0)[:dim]),
            ("1",) * dim,
            tuple(f"component {'xyz'[i]}" for i in range(dim)),
        ),
        _scalar("dist_start", "step disturbance: onset time", dist.get("start", 0.0), "s"),
        _scalar("integrator_rtol", "integrator: relative tolerance", integ.get("rtol", 1e-6)),
        _scalar("integrator_atol", "integrator: absolute tolerance", integ.get("atol", 1e-8)),
        _scalar(
            "integrator_h_init",
            "integrator: first substep, 0 = the communication step",
            integ.get("h_init") or 0.0,
            "s",
        ),
        _scalar(
            "integrator_h_max", "integrator: largest substep, 0 = no limit", integ.get("h_max") or 0.0, "s"
        ),
        _scalar("integrator_h_min", "integrator: smallest substep", integ.get("h_min", 1e-12), "s"),
        _scalar(
            "integrator_max_substeps",
            "integrator: substeps per communication step before the step fails",
            integ.get("max_substeps", 100_000),
            typ="Integer",
        ),
        _scalar(
            "integrator_velocity_error",
            "integrator: velocity error measure, "
            + ", ".join(f"{i} = {k}" for i, k in enumerate(VELOCITY_ERRORS))
            + " (see IntegratorSettings)",
            integ.get("velocity_error", 0),
            typ="Integer",
        ),
    ]
    title = MODELS[kind].title(n)
    return FmuSpec(
        f"Plant_{_suffix(kind, n)}",
        "plant",
        kind,
        n,
        f"softfmu plant: {title} (stiff ROS34PW2 integrator, measurement noise, step disturbance)",
        tuple(groups),
        step_size=_step_size(kind, n, "plant"),
    )


_CONTROLLER_TITLES = {
    "slotine_li": "Slotine–Li adaptive controller",
    "pd_plus": "PD+ with nominal model compensation (Slotine–Li without adaptation)",
    "computed_torque": "computed torque on the nominal model",
    "lqr": "discrete LQR on the nominal model linearized at q_star (scipy design)",
}
_CONTROLLER_NAMES = {
    "slotine_li": "SlotineLi",
    "pd_plus": "PDPlus",
    "computed_torque": "ComputedTorque",
    "lqr": "LQR",
}


def controller_spec(controller: str, kind: str, n: int = 4, variant: str = "auto") -> FmuSpec:
    """A controller of the model ``kind`` (n segments); ``variant``: the Slotine–Li regressor."""
    if controller not in CONTROLLERS:
        raise ParameterError(f"controller must be one of {CONTROLLERS}, got {controller!r}.")
    model = _model(kind, n)
    if variant not in model.REGRESSOR_VARIANTS or (variant != "auto" and controller != "slotine_li"):
        raise ParameterError(f"{controller} of {kind} has no regressor variant {variant!r}.")
    nq, nu = model.nq, model.nu
    labels = model.coordinate_labels()
    sc = _scenario_for(kind, n, "controller")
    gains: dict[str, Any] = {}
    if sc is not None:  # the scenario's controller gains, as the library reads them
        c = sc.controller()
        gains = {"Lambda": getattr(c, "Lambda", 7.0), "Kd": getattr(c, "Kd", 1.0)}
        if getattr(c, "variant", None) == variant and hasattr(c, "K_pi"):
            gains.update(K_pi=c.K_pi, pi_hat0=c.pi_hat0)
    params = _default_params(kind, n, "controller")
    step = _step_size(kind, n, "controller")
    groups = [
        *_io(kind, model, "input", ("q", "qd"), "measured "),
        *_io(kind, model, "input", ("q_d", "qd_d", "qdd_d"), ""),
        _vec("tau", "output", "actuation", 0.0, _tau_units(model), model.input_labels()),
        _vec("e", "output", "tracking error q_d - q", 0.0, _coord_units(model, "q"), labels),
    ]
    notes: tuple[str, ...] = ()
    if controller in ("slotine_li", "pd_plus"):
        columns = model.regressor_names(variant)
        p = len(columns)
        col_labels = tuple(f"column {c + 1} ({name})" for c, name in enumerate(columns))
        groups.append(
            _vec(
                "pi_hat",
                "output",
                "parameter estimate (the column's parameter product, SI)",
                0.0,
                ("",) * p,
                col_labels,
            )
        )
        groups += [
            _vec("Lambda", "parameter", "gain Λ (diagonal)", gains.get("Lambda", 7.0), ("1/s",) * nq, labels),
            _vec(
                "Kd",
                "parameter",
                "gain K_d (diagonal, per coordinate; units of tau per qd)",
                gains.get("Kd", 1.0),
                ("",) * nq,
                labels,
            ),
        ]
        if controller == "slotine_li":
            groups += [
                _vec(
                    "K_pi",
                    "parameter",
                    "adaptation gain K_π (diagonal)",
                    gains.get("K_pi", 2.0),
                    ("",) * p,
                    col_labels,
                ),
                _vec(
                    "pi_hat0",
                    "parameter",
                    "initial estimate π̂(0)",
                    gains.get("pi_hat0", 0.0),
                    ("",) * p,
                    col_labels,
                ),
            ]
            notes = (
                "Of the model parameters only the rest lengths L0 (in A(q)) and the direction of g are used.",
            )
        else:
            notes = ("π̂ is frozen at π(nominal parameters).",)
    elif controller == "computed_torque":
        groups += [
            _vec("Kp", "parameter", "gain K_p (diagonal)", 25.0, ("1/s2",) * nq, labels),
            _vec("Kv", "parameter", "gain K_v (diagonal)", 10.0, ("1/s",) * nq, labels),
        ]
    else:
        groups += [
            _vec("Q_q", "parameter", "LQR weight on q - q_d", 1.0, ("",) * nq, labels),
            _vec("Q_qd", "parameter", "LQR weight on qd - qd_d", 0.01, ("",) * nq, labels),
            _vec("R", "parameter", "LQR weight on tau", 1.0, ("",) * nu, model.input_labels()),
            _vec("q_star", "parameter", "linearization point", 0.0, _coord_units(model, "q"), labels),
            _scalar("h", "sampling step the design assumes (use the communication step)", step, "s"),
        ]
    what = "controller model: " if controller == "slotine_li" else "nominal model: "
    groups += _param_groups(kind, model, params, what)
    if controller != "lqr":
        groups += [
            _scalar("actuation_eps", "A(q) inverse: singular-value threshold of the damping", 1e-2),
            _scalar("actuation_mu_max", "A(q) inverse: damping at a singular A", 1e-2),
        ]
    ident = f"{_CONTROLLER_NAMES[controller]}_{_suffix(kind, n)}" + (
        "" if variant == "auto" else f"_{variant}"
    )
    title = _CONTROLLER_TITLES[controller] + ("" if variant == "auto" else f", regressor variant {variant!r}")
    return FmuSpec(
        ident,
        "controller",
        kind,
        n,
        f"softfmu controller: {title} for the {kind} model ({nq} coordinates)",
        tuple(groups),
        controller=controller,
        variant=variant,
        step_size=step,
        notes=notes,
    )


def reference_spec(kind: str, n: int = 4) -> FmuSpec:
    """The reference generator for the controller of ``kind``: one channel per coordinate."""
    model = _model(kind, n)
    nq = model.nq
    labels = model.coordinate_labels()
    sc = _scenario_for(kind, n, "controller")
    chans: list[Any] = list(sc.reference().channels) if sc is not None else []
    chans += [ReferenceChannel()] * (nq - len(chans))

    def col(key: str) -> list[float]:
        return [float(getattr(c, key)) for c in chans]

    qu = _coord_units(model, "q")
    dim = model.DIM
    tips = tuple(f"tip of segment {i // dim + 1}, {'xyz'[i % dim]}" for i in range(model.n_ext))
    groups = [
        *_io(kind, model, "output", ("q_d", "qd_d", "qdd_d"), ""),
        _vec(
            "f_ext",
            "output",
            "external tip force for the plant's f_ext input (world frame; = f_ext_const)",
            0.0,
            ("N",) * model.n_ext,
            tips,
        ),
        _vec(
            "kind",
            "parameter",
            "channel kind: " + ", ".join(f"{i} = {k}" for i, k in enumerate(REFERENCE_KINDS)),
            [REFERENCE_KINDS.index(c.kind) for c in chans],
            ("",) * nq,
            labels,
            typ="Integer",
        ),
        _vec("amplitude", "parameter", "amplitude", col("amplitude"), qu, labels),
        _vec("omega", "parameter", "angular frequency (sine)", col("omega"), ("rad/s",) * nq, labels),
        _vec("phase", "parameter", "phase (sine)", col("phase"), ("rad",) * nq, labels),
        _vec("offset", "parameter", "offset", col("offset"), qu, labels),
        _vec("start", "parameter", "start time (smooth_step)", col("start"), ("s",) * nq, labels),
        _vec("duration", "parameter", "duration (smooth_step), > 0", col("duration"), ("s",) * nq, labels),
        _vec(
            "f_ext_const",
            "parameter",
            "constant external tip force output as f_ext (0 = none; the plant's own step disturbance "
            "is separate)",
            0.0,
            ("N",) * model.n_ext,
            tips,
        ),
    ]
    return FmuSpec(
        f"Reference_{_suffix(kind, n)}",
        "reference",
        kind,
        n,
        f"softfmu reference generator: {nq} channels (constant, sine, quintic smooth step), {kind} model, "
        "and a constant external tip force for the plant",
        tuple(groups),
        step_size=_step_size(kind, n, "controller"),
    )


def default_specs() -> list[FmuSpec]:
    """Every FMU ``build_fmus.py`` builds."""
    models = (("robot3d", 4), ("planar", 4), ("pendulum_pcc", 1))
    out = [
        plant_spec(k, n)
        for k, n in (("robot3d", 4), ("planar", 4), ("pendulum_pcc", 1), ("pendulum_affine", 1))
    ]
    for k, n in models:
        out += [controller_spec("slotine_li", k, n, variant=v) for v in MODELS[k].REGRESSOR_VARIANTS]
    for c in ("pd_plus", "computed_torque", "lqr"):
        out += [controller_spec(c, k, n) for k, n in models]
    out += [reference_spec(k, n) for k, n in models]
    return out


# -- fmus/README.md ----------------------------------------------------------------------
def _ranges(g: Group) -> str:
    if g.scalar:
        return g.name
    return f"{g.name}[1..{g.size}]"


def _start_text(g: Group) -> str:
    vals = list(g.start)
    if len(set(vals)) == 1:
        v = vals[0]
        return f"{v:g}" if isinstance(v, float) else str(v)
    return ", ".join(f"{v:g}" if isinstance(v, float) else str(v) for v in vals[:6]) + (
        ", …" if len(vals) > 6 else ""
    )


def _unit_text(g: Group) -> str:
    units = list(dict.fromkeys(u for u in g.unit if u))
    return " / ".join(units) if units else "–"


def fmu_table(specs: list[FmuSpec]) -> str:
    """The Markdown table listing the FMUs (also in docs/fmus.md)."""
    rows = ["| FMU | role | inputs | outputs |", "|---|---|---|---|"]
    for s in specs:
        ins = ", ".join(_ranges(g) for g in s.groups if g.causality == "input") or "–"
        outs = ", ".join(_ranges(g) for g in s.groups if g.causality == "output")
        rows.append(f"| `{s.identifier}.fmu` | {s.role} | {ins} | {outs} |")
    return "\n".join(rows)


def readme(specs: list[FmuSpec]) -> str:
    """fmus/README.md: every FMU, its ports, parameters, units and the host's requirements."""
    lines = [
        "# softfmu FMUs",
        "",
        "Generated by `python build_fmus.py` (`softfmu build`) from `softfmu/fmu/spec.py`; do not edit.",
        "",
        "FMI 2.0 co-simulation, built with pythonfmu 0.7.0 for linux64. Each FMU carries the softfmu",
        "code it runs (a private copy under a name unique to the FMU) and its compiled model",
        "kernels; the host needs **Python 3.11 with numpy and scipy** (no casadi, no compiler, no",
        "softfmu install). If a bundled kernel library cannot be loaded, the FMU falls back to",
        "CasADi's VM when `casadi` is importable, else initialization logs an error and every",
        "step returns fmi2Discard. Plant FMUs also carry the integrator's compiled substep loop",
        "(`advance.so`); where it cannot be loaded the integrator runs the same loop in Python",
        "(same results, slower). C/C++ hosts: run `softfmu env` for the environment lines",
        "(LD_PRELOAD of libpython, PATH, PYTHONHOME/PYTHONPATH).",
        "",
        "Conventions: vectors are scalars `name[k]`, 1-based; SI units (in each variable's `unit`",
        "and description). Instantiate with logging on: errors are reported through the logger.",
        "A bad parameter is logged (status error) at exitInitializationMode, which pythonfmu",
        "cannot fail without breaking the process, and every doStep then returns fmi2Discard with",
        "the reason; a non-finite input or a diverging state makes that doStep return fmi2Discard.",
        "getFMUstate/setFMUstate and serialization restore the complete state (integrator, noise",
        "generator, π̂, time). Outputs after doStep(t, h) are those at t + h; a controller's τ",
        "output after doStep(t, h) is computed from its inputs at t (one sample of delay in a",
        "Jacobi master).",
        "",
        fmu_table(specs),
        "",
    ]
    for s in specs:
        lines += [f"## {s.identifier}", "", s.description + ".", ""]
        lines += [f"- {note}" for note in s.notes]
        if s.notes:
            lines.append("")
        lines += [
            "| variable | causality | type | unit | default | description |",
            "|---|---|---|---|---|---|",
        ]
        for g in s.groups:
            desc = g.description + (" (per element: " + g.label[0].split(" (")[0] + " …)" if g.label else "")
            lines.append(
                f"| `{_ranges(g)}` | {g.causality} | {g.type} | {_unit_text(g)} | {_start_text(g)} | {desc} |"
            )
        lines.append("")
    return "\n".join(lines)
