"""Validated, frozen parameter sets of the models.

One class per model; each lists its fields once (:class:`Field`), and that list is the single
source of truth for validation, for the order of the flat parameter vector the compiled
kernels take, and (later) for FMU parameter names.  A bad value is rejected once, here, with a
message that names the field, the element, the rule, the unit and the value::

    segment 2: L0 must be > 0 m, got -0.1
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, ClassVar, Literal, TypeVar

import numpy as np

from .errors import ParameterError

Rule = Literal["positive", "nonnegative", "finite"]
Per = Literal["segment", "coordinate", "axis", "scalar"]

#: the largest 3D robot this version builds (``softfmu build --segments``, ``softfmu bench --peers``)
ROBOT3D_MAX_SEGMENTS = 16

_RULE_TEXT = {"positive": "> 0", "nonnegative": ">= 0", "finite": "finite"}


@dataclass(frozen=True)
class Field:
    """One physical parameter: a vector with one entry per segment, coordinate or axis."""

    name: str
    per: Per
    unit: str
    rule: Rule
    description: str


P = TypeVar("P", bound="ModelParams")


class ModelParams:
    """Base of the parameter classes: validation, flat vector, uniform construction.

    Subclasses are frozen dataclasses whose attributes are read-only float arrays, and set
    ``FIELDS``, ``DOF_PER_SEGMENT``, ``COORDINATE_NAMES``, ``COORDINATE_UNITS`` and ``N_AXES``.
    """

    FIELDS: ClassVar[tuple[Field, ...]]
    DOF_PER_SEGMENT: ClassVar[int]
    COORDINATE_NAMES: ClassVar[tuple[str, ...]]
    #: the unit of each coordinate of one segment ("rad" or "m"), in the order of the names
    COORDINATE_UNITS: ClassVar[tuple[str, ...]]
    N_AXES: ClassVar[int]

    # -- sizes -------------------------------------------------------------------------
    @property
    def n_segments(self) -> int:
        return int(np.asarray(getattr(self, self.FIELDS[0].name)).size)

    @property
    def nq(self) -> int:
        return self.n_segments * self.DOF_PER_SEGMENT

    @classmethod
    def field_size(cls, field: Field, n_segments: int) -> int:
        return {
            "segment": n_segments,
            "coordinate": n_segments * cls.DOF_PER_SEGMENT,
            "axis": cls.N_AXES,
            "scalar": 1,
        }[field.per]

    @classmethod
    def vector_size(cls, n_segments: int) -> int:
        return sum(cls.field_size(f, n_segments) for f in cls.FIELDS)

    @classmethod
    def layout(cls, n_segments: int) -> list[tuple[Field, slice]]:
        """(field, slice into the flat vector) in kernel order."""
        out, start = [], 0
        for f in cls.FIELDS:
            size = cls.field_size(f, n_segments)
            out.append((f, slice(start, start + size)))
            start += size
        return out

    # -- validation --------------------------------------------------------------------
    def _element_label(self, field: Field, idx: int) -> str:
        """What an element is, at the start of a message: "Segment 2", "Coordinate 3 (…)"."""
        if field.per == "segment":
            return f"Segment {idx + 1}"
        if field.per == "coordinate":
            seg, j = divmod(idx, self.DOF_PER_SEGMENT)
            return f"Coordinate {idx + 1} (segment {seg + 1}, {self.COORDINATE_NAMES[j]})"
        if field.per == "axis":
            return f"Component {idx + 1}"
        return "Value"

    def __post_init__(self) -> None:
        first = self.FIELDS[0]
        n = np.atleast_1d(np.asarray(getattr(self, first.name), dtype=float)).size
        if n < 1:
            raise ParameterError(f"{first.name} must have at least one segment, got none.")
        for field in self.FIELDS:
            raw = getattr(self, field.name)
            if isinstance(raw, bool | np.bool_) or np.asarray(raw).dtype == bool:
                raise ParameterError(f"{field.name} must be a number (a Real), got the Boolean {raw!r}.")
            try:
                arr = np.array(raw, dtype=float).reshape(-1)
            except (TypeError, ValueError) as exc:
                raise ParameterError(
                    f"{field.name} must be a number or a sequence of numbers, got {raw!r}."
                ) from exc
            size = self.field_size(field, n)
            if arr.size == 1 and size > 1:
                arr = np.full(size, arr[0])
            if arr.size != size:
                raise ParameterError(
                    f"{field.name} must have {size} entries (one per {field.per}, "
                    f"{n} segments), got {arr.size}."
                )
            for idx, value in enumerate(arr):
                ok = math.isfinite(value) and (
                    field.rule == "finite"
                    or (field.rule == "positive" and value > 0)
                    or (field.rule == "nonnegative" and value >= 0)
                )
                if not ok:
                    unit = f" {field.unit}" if field.unit else ""
                    rule = _RULE_TEXT[field.rule] + ("" if field.rule == "finite" else unit)
                    if not math.isfinite(value) and field.rule != "finite":
                        rule = f"a finite number {rule}"  # not "> 0 kg, got inf"
                    raise ParameterError(
                        f"{self._element_label(field, idx)}: {field.name} must be {rule}, got {value:g}."
                    )
            arr.setflags(write=False)
            object.__setattr__(self, field.name, arr)

    # -- conversions -------------------------------------------------------------------
    def vector(self) -> np.ndarray:
        """The flat parameter vector in kernel order (see :meth:`layout`)."""
        return np.concatenate([np.asarray(getattr(self, f.name)) for f in self.FIELDS])

    @classmethod
    def from_vector(cls: type[P], p: np.ndarray, n_segments: int) -> P:
        p = np.asarray(p, dtype=float).reshape(-1)
        if p.size != cls.vector_size(n_segments):
            raise ParameterError(
                f"Parameter vector must have {cls.vector_size(n_segments)} entries "
                f"for {n_segments} segments, got {p.size}."
            )
        return cls(**{f.name: p[s] for f, s in cls.layout(n_segments)})

    def __eq__(self, other: object) -> bool:
        return (
            type(other) is type(self)
            and other.n_segments == self.n_segments  # type: ignore[attr-defined]
            and bool(np.array_equal(other.vector(), self.vector()))  # type: ignore[attr-defined]
        )

    def __hash__(self) -> int:
        return hash((type(self).__name__, self.vector().tobytes()))

    def replace(self: P, **changes: Any) -> P:
        return dataclasses.replace(self, **changes)  # type: ignore[type-var]

    @classmethod
    def from_values(cls: type[P], n_segments: int, values: dict[str, Any]) -> P:
        """n segments, each field given as one number (every element) or as its full vector."""
        if not isinstance(n_segments, int | np.integer) or n_segments < 1:
            raise ParameterError(f"n_segments must be an integer >= 1, got {n_segments!r}.")
        kwargs = {}
        for f in cls.FIELDS:
            v = np.array(values[f.name], dtype=float).reshape(-1)
            size = cls.field_size(f, int(n_segments))
            kwargs[f.name] = np.full(size, v[0]) if v.size == 1 and size > 1 else v
        return cls(**kwargs)

    def as_dict(self) -> dict[str, list[float]]:
        return {f.name: np.asarray(getattr(self, f.name)).tolist() for f in self.FIELDS}


@dataclass(frozen=True, eq=False)
class Robot3DParams(ModelParams):
    """Parameters of the 3D PCC robot of n segments (model.md §1–3).

    m : (n,) [kg] lumped mass of each segment (at the arc's centre of mass)
    L0 : (n,) [m] rest length of each segment
    k : (3n,) [N·m/rad for Δx, Δy; N/m for δL] stiffness per coordinate
    beta : (3n,) [N·m·s/rad; N·s/m] damping per coordinate
    inertia : (n,) [kg·m²] rotational inertia of each mass link about the transverse axes of
        its mid-arc frame (0 = the paper's point mass)
    g : (3,) [m/s²] gravity vector in the base frame S_0
    """

    m: Any
    L0: Any
    k: Any
    beta: Any
    inertia: Any
    g: Any

    FIELDS: ClassVar[tuple[Field, ...]] = (
        Field("m", "segment", "kg", "positive", "mass of the segment"),
        Field("L0", "segment", "m", "positive", "rest length of the segment"),
        Field("k", "coordinate", "N·m/rad or N/m", "nonnegative", "stiffness"),
        Field("beta", "coordinate", "N·m·s/rad or N·s/m", "nonnegative", "damping"),
        Field(
            "inertia",
            "segment",
            "kg·m²",
            "nonnegative",
            "rotational inertia of the mass link about its transverse axes",
        ),
        Field("g", "axis", "m/s²", "finite", "gravity vector in the base frame"),
    )
    DOF_PER_SEGMENT: ClassVar[int] = 3
    COORDINATE_NAMES: ClassVar[tuple[str, ...]] = ("Δx", "Δy", "δL")
    COORDINATE_UNITS: ClassVar[tuple[str, ...]] = ("rad", "rad", "m")
    N_AXES: ClassVar[int] = 3

    @classmethod
    def uniform(
        cls,
        n_segments: int,
        m: float = 1.0,
        L0: float = 1.0,
        k: float = 1.0,
        beta: float = 0.1,
        inertia: float = 0.0,
        g: tuple[float, float, float] = (0.0, 0.0, -9.81),
    ) -> Robot3DParams:
        """n identical segments (the paper's scenario-3 values by default, point masses)."""
        return cls.from_values(n_segments, dict(m=m, L0=L0, k=k, beta=beta, inertia=inertia, g=g))


@dataclass(frozen=True, eq=False)
class PlanarParams(ModelParams):
    """Parameters of the planar PCC robot of n segments (model.md §4, scenario 1).

    m : (n,) [kg] lumped mass of each segment (at the chord midpoint, model.md §4)
    L0 : (n,) [m] length of each segment (constant: the planar model has no elongation)
    k : (n,) [N·m/rad] bending stiffness per segment
    beta : (n,) [N·m·s/rad] bending damping per segment
    g : (2,) [m/s²] gravity vector in the base frame (the robot hangs along −y at θ = 0)
    """

    m: Any
    L0: Any
    k: Any
    beta: Any
    g: Any

    FIELDS: ClassVar[tuple[Field, ...]] = (
        Field("m", "segment", "kg", "positive", "mass of the segment"),
        Field("L0", "segment", "m", "positive", "length of the segment"),
        Field("k", "coordinate", "N·m/rad", "nonnegative", "bending stiffness"),
        Field("beta", "coordinate", "N·m·s/rad", "nonnegative", "bending damping"),
        Field("g", "axis", "m/s²", "finite", "gravity vector in the base frame"),
    )
    DOF_PER_SEGMENT: ClassVar[int] = 1
    COORDINATE_NAMES: ClassVar[tuple[str, ...]] = ("θ",)
    COORDINATE_UNITS: ClassVar[tuple[str, ...]] = ("rad",)
    N_AXES: ClassVar[int] = 2

    @classmethod
    def uniform(
        cls,
        n_segments: int,
        m: float = 0.01,
        L0: float = 0.1,
        k: float = 1.0,
        beta: float = 0.1,
        g: tuple[float, float] = (0.0, -9.81),
    ) -> PlanarParams:
        """n identical segments (the paper's scenario-1 values by default, hanging)."""
        return cls.from_values(n_segments, dict(m=m, L0=L0, k=k, beta=beta, g=g))


@dataclass(frozen=True, eq=False)
class _PendulumFields(ModelParams):
    """The soft pendulum of [18] (model.md §4, scenario 2): one segment, upright along +y.

    m : (1,) [kg] mass, all of it at the tip
    L0 : (1,) [m] length of the pendulum
    k : (1,) [N·m/rad] stiffness (the model's K is k H, H the 2×2 Hilbert matrix, or k for the
        constant-curvature pendulum)
    beta : (1,) [N·m·s/rad] damping (D = β H, or β)
    D : (1,) [m] thickness: the tip mass is spread over a transverse segment of this length
    g : (2,) [m/s²] gravity vector (upright is along +y; (0, −g) is the inverted pendulum)
    """

    m: Any
    L0: Any
    k: Any
    beta: Any
    D: Any
    g: Any

    FIELDS: ClassVar[tuple[Field, ...]] = (
        Field("m", "segment", "kg", "positive", "tip mass"),
        Field("L0", "segment", "m", "positive", "length of the pendulum"),
        Field("k", "segment", "N·m/rad", "nonnegative", "stiffness"),
        Field("beta", "segment", "N·m·s/rad", "nonnegative", "damping"),
        Field("D", "segment", "m", "positive", "thickness of the tip mass (transverse extent)"),
        Field("g", "axis", "m/s²", "finite", "gravity vector in the base frame"),
    )
    N_AXES: ClassVar[int] = 2

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.n_segments != 1:
            raise ParameterError(
                f"The soft pendulum has one segment: m must have 1 entry, got {self.n_segments}."
            )

    @classmethod
    def uniform(
        cls: type[P],
        n_segments: int = 1,
        m: float = 1.0,
        L0: float = 1.0,
        k: float = 1.0,
        beta: float = 0.1,
        D: float = 0.1,
        g: tuple[float, float] = (0.0, -9.81),
    ) -> P:
        """The paper's scenario-2 values by default (k = 1; the stiffer case is k = 4)."""
        if n_segments != 1:
            raise ParameterError(f"The soft pendulum has one segment, got n_segments={n_segments!r}.")
        return cls.from_values(1, dict(m=m, L0=L0, k=k, beta=beta, D=D, g=g))

    def convert(self, cls: type[P]) -> P:
        """The same physical values as the other pendulum's parameter class."""
        return cls(**{f.name: getattr(self, f.name) for f in self.FIELDS})


@dataclass(frozen=True, eq=False)
class PendulumParams(_PendulumFields):
    """Parameters of the constant-curvature soft pendulum (q = θ0); fields as :class:`_PendulumFields`."""

    DOF_PER_SEGMENT: ClassVar[int] = 1
    COORDINATE_NAMES: ClassVar[tuple[str, ...]] = ("θ0",)
    COORDINATE_UNITS: ClassVar[tuple[str, ...]] = ("rad",)


@dataclass(frozen=True, eq=False)
class AffinePendulumParams(_PendulumFields):
    """Parameters of the affine-curvature soft pendulum (q = (θ0, θ1)); fields as
    :class:`_PendulumFields`."""

    DOF_PER_SEGMENT: ClassVar[int] = 2
    COORDINATE_NAMES: ClassVar[tuple[str, ...]] = ("θ0", "θ1")
    COORDINATE_UNITS: ClassVar[tuple[str, ...]] = ("rad", "rad")
