"""Model name → builder of its CasADi functions (the only place that lists the models)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import casadi as ca

from ..errors import NotFoundError, ParameterError

#: a builder returns the model's functions, optionally with JSON-able information for the
#: kernel metadata (e.g. ``{"regressor_columns": [...]}``)
Built = dict[str, ca.Function] | tuple[dict[str, ca.Function], dict[str, Any]]
Builder = Callable[[int], Built]


#: the paper's augmented formulation (a cross-check) is built up to this many segments
PAPER_MAX_SEGMENTS = 8
#: the dense regressor Y and the Christoffel matrix C are built up to this many segments:
#: Y's columns grow like n³ (264 at n = 8, 1232 at n = 16, where Y alone is 1e6 instructions),
#: C by AD of B is 1.3e6 instructions at n = 16.  Beyond, the Slotine–Li law kernel takes Y π̂
#: and Yᵀσ from the regressor's structure without forming Y (``Yprod``, O(n³)), and the set
#: has no C kernel: nothing the FMUs or the loops run needs it, and ``Model.C`` forms it from
#: the terms kernel's C q̇ (``Model.C_polarized``; ½ ∂(C q̇)/∂q̇ as a kernel was 152k
#: instructions at n = 16, docs/performance.md)
DENSE_MAX_SEGMENTS = 8
#: from this many segments on, dyn and step are MX graphs over per-segment functions
#: (:class:`.recursive3d.SplitRecursion`): their code and compile time no longer grow with n
SPLIT_FROM_SEGMENTS = 5


def _robot3d(n: int) -> Built:
    """The production 3D robot: dynamics by O(n) recursions (:mod:`.recursive3d`)."""
    from ..params import Robot3DParams
    from . import augmented, kernels, recursive3d, regressor, robot3d

    mech, kin = robot3d.mechanics(n)
    terms, forward, solver = recursive3d.model_terms(mech, n, split=n >= SPLIT_FROM_SEGMENTS)
    fns = kernels.build(mech, f"robot3d_n{n}", terms, forward, solver, christoffel=n <= DENSE_MAX_SEGMENTS)
    fns.update(robot3d.kinematic_functions(mech, kin, n, f"robot3d_n{n}"))
    if n <= PAPER_MAX_SEGMENTS:
        fns.update(augmented.paper_functions(n, f"robot3d_n{n}"))
    dense = n <= DENSE_MAX_SEGMENTS
    reg, columns = regressor.for_model(mech, Robot3DParams, n, f"robot3d_n{n}", dense=dense)
    fns.update(reg)
    return fns, {"regressor_columns": columns}


def _robot3d_lagrangian(n: int) -> Built:
    """The same robot from its expanded Lagrangian (the former production formulation, now
    the oracle of the recursive one and its benchmark rival): dyn, terms, C, energy, step."""
    from . import kernels, robot3d

    mech, _ = robot3d.mechanics(n)
    return kernels.build(mech, f"robot3d_lagrangian_n{n}")


BUILDERS: dict[str, Builder] = {"robot3d": _robot3d, "robot3d_lagrangian": _robot3d_lagrangian}


#: the planar robot's production kernels come from the O(n) recursions
#: (:mod:`.recursive_planar`) from this many segments on, from the expanded Lagrangian below:
#: the faster of the two, measured with ``softfmu bench --kernels --model planar``
#: (docs/performance.md: at n ≤ 4 the recursion costs 0–7 % more per call, from n = 5 on less)
PLANAR_RECURSIVE_FROM = 5


def _planar_kernels(n: int, recursive: bool, name: str) -> tuple[dict[str, ca.Function], Any, Any]:
    from . import kernels, planar, recursive_planar

    mech, kin = planar.mechanics(n)
    if not recursive:
        return kernels.build(mech, name), mech, kin
    terms, forward, solver = recursive_planar.model_terms(mech, n)
    return kernels.build(mech, name, terms, forward, solver), mech, kin


def _planar_lagrangian(n: int) -> Built:
    """The planar robot from its expanded Lagrangian: the oracle of the recursive form and its
    benchmark rival (dyn, terms, C, energy, step)."""
    return _planar_kernels(n, False, f"planar_lagrangian_n{n}")[0]


def _planar_recursive(n: int) -> Built:
    """The planar robot by the O(n) recursions at every n (the benchmark's contender)."""
    return _planar_kernels(n, True, f"planar_recursive_n{n}")[0]


def _planar(n: int) -> Built:
    """The production planar robot: the faster formulation at this n, its kinematics, the
    augmented-chain cross-check and the regressor (from the Lagrangian mechanics)."""
    from ..params import PlanarParams
    from . import planar, regressor

    fns, mech, kin = _planar_kernels(n, n >= PLANAR_RECURSIVE_FROM, f"planar_n{n}")
    fns.update(planar.kinematic_functions(mech, kin, n, f"planar_n{n}"))
    fns.update(planar.chain_functions(mech, n, f"planar_n{n}"))
    reg, columns = regressor.for_model(mech, PlanarParams, n, f"planar_n{n}")
    fns.update(reg)
    return fns, {"regressor_columns": columns}


def _pendulum(kind: str) -> Builder:
    def build_pendulum(n: int) -> Built:
        from ..params import AffinePendulumParams, PendulumParams
        from . import kernels, pendulum, regressor

        if n != 1:
            raise ParameterError(f"{kind} has one segment, got n={n}.")
        affine = kind == "pendulum_affine"
        mech, kin = pendulum.affine_mechanics() if affine else pendulum.pcc_mechanics()
        fns = kernels.build(mech, kind)
        fns.update(pendulum.kinematic_functions(mech, kin, kind))
        reg, columns = regressor.for_model(mech, AffinePendulumParams if affine else PendulumParams, 1, kind)
        fns.update(reg)
        info: dict[str, Any] = {"regressor_columns": columns}
        if not affine:  # the controller model of scenario 2: also the paper's printed regressor
            text, text_columns = pendulum.text_regressor(mech, kind)
            fns.update(text)
            info["regressor_columns_text"] = text_columns
        return fns, info

    return build_pendulum


BUILDERS.update(
    {"planar": _planar, "planar_lagrangian": _planar_lagrangian, "planar_recursive": _planar_recursive}
)
BUILDERS.update({kind: _pendulum(kind) for kind in ("pendulum_affine", "pendulum_pcc")})


def build(kind: str, n: int) -> tuple[dict[str, ca.Function], dict[str, Any]]:
    """The model's functions (dense outputs) and its metadata information."""
    if kind not in BUILDERS:
        raise NotFoundError(f"There is no model kind {kind!r}; the kinds are {sorted(BUILDERS)}.")
    from .control_law import law_functions

    built = BUILDERS[kind](n)
    fns, info = built if isinstance(built, tuple) else (built, {})
    fns.update(law_functions(fns, f"{kind}_n{n}"))
    # dense outputs: the runtime exchanges plain column-major arrays; common subexpressions
    # merged (the law kernel shrinks from 47k to 20k instructions: the generated code of the
    # controller and the plant step then fit the caches together)
    out: dict[str, ca.Function] = {}
    for key, f in fns.items():
        mx = f.is_a("MXFunction")
        ins: Any = f.mx_in() if mx else f.sx_in()
        res = f.call(ins)
        opts = {} if mx else {"cse": True}
        out[key] = ca.Function(f.name(), ins, [ca.densify(r) for r in res], f.name_in(), f.name_out(), opts)
    return out, info
