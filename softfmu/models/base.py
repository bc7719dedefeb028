"""What every model offers: the terms of eq. (6), forward dynamics, energy, integration.

Subclasses set ``KIND`` (the kernel registry name), ``Params`` and implement
:meth:`check_state`.  Shapes: q, qd : (nq,); tau : (nu,); f_ext : (n_ext,) world-frame tip
forces (``dim`` per tip).  Units SI.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ..errors import ParameterError, StateError
from ..params import ModelParams
from ..runtime import dense
from ..runtime.cache import Backend, KernelSet
from ..runtime.integrator import Integrator, IntegratorSettings, IntegratorStats
from ..runtime.kernel import Function


@dataclass(frozen=True)
class Trajectory:
    """t : (N,) [s]; q, qd : (N, nq); stats: integrator substep counts; switched: the time
    ``simulate(method="auto")`` changed from DOPRI5 to ROS34PW2 (None: it did not)."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    stats: IntegratorStats
    switched: float | None = None


#: outputs of ``terms`` that are matrices (kept 2-D even when they have one column)
_MATRICES = frozenset({"B", "A", "J_tip", "K", "D"})

_KERNEL_SETS: dict[tuple[str, int, str], KernelSet] = {}


def kernel_set(kind: str, n: int, backend: Backend = "auto") -> KernelSet:
    key = (kind, n, backend)
    if key not in _KERNEL_SETS:
        _KERNEL_SETS[key] = KernelSet(kind, n, backend)
    return _KERNEL_SETS[key]


class Model:
    KIND: ClassVar[str]
    Params: ClassVar[type[ModelParams]]
    DIM: ClassVar[int]  # dimension of the workspace (3 or 2)
    #: regressors offered: "auto" (built from the model) and possibly published ones
    REGRESSOR_VARIANTS: ClassVar[tuple[str, ...]] = ("auto",)
    #: what the model is, for titles (``{n}``: the number of segments)
    TITLE: ClassVar[str]
    #: whether the number of segments is a choice (False: always one)
    SEGMENTED: ClassVar[bool] = True

    @classmethod
    def default_params(cls, n: int = 1) -> ModelParams:
        """The parameters an FMU of this model has by default: equal segments."""
        uniform: Any = getattr(cls.Params, "uniform")  # noqa: B009 - every parameter class has one
        return uniform(n)  # type: ignore[no-any-return]

    @classmethod
    def title(cls, n: int) -> str:
        return cls.TITLE.format(n=n)

    def coordinate_labels(self) -> tuple[str, ...]:
        """What each coordinate is: ``coordinate 4 (segment 2, Δx)``."""
        names = self.Params.COORDINATE_NAMES
        d = len(names)
        return tuple(f"coordinate {j + 1} (segment {j // d + 1}, {names[j % d]})" for j in range(self.nq))

    def coordinate_units(self) -> tuple[str, ...]:
        """The unit of each coordinate, ``"rad"`` or ``"m"`` (nq,)."""
        cu = self.Params.COORDINATE_UNITS
        return tuple(cu[j % len(cu)] for j in range(self.nq))

    def input_kinds(self) -> tuple[str, ...]:
        """The coordinate unit each input τ_i acts along (nu,): one input per coordinate."""
        return self.coordinate_units()

    def error_unit(self) -> str:
        """The unit of an error combined over the coordinates (an RMS, ‖e‖₂), for a label:
        ``"rad"``, or ``"rad and m combined"`` (the 3D robot)."""
        kinds = list(dict.fromkeys(self.coordinate_units()))
        return kinds[0] if len(kinds) == 1 else " and ".join(kinds) + " combined"

    def input_unit(self) -> str:
        """The unit of the inputs τ, for a label: ``"N·m"``, or ``"N·m and N"`` (the 3D robot)."""
        force = {"rad": "N·m", "m": "N"}
        return " and ".join(dict.fromkeys(force.get(k, "SI") for k in self.input_kinds()))

    def input_labels(self) -> tuple[str, ...]:
        """What each input τ_i is (nu,)."""
        return self.coordinate_labels()

    def __init__(
        self, params: ModelParams, backend: Backend = "auto", kernels: KernelSet | None = None
    ) -> None:
        """params : the model's parameters; backend : which kernels to load from the cache
        (:func:`kernel_set`); kernels : a kernel set to use instead (an FMU hands its bundled
        one)."""
        if not isinstance(params, self.Params):
            raise ParameterError(
                f"{type(self).__name__} needs {self.Params.__name__}, got {type(params).__name__}."
            )
        self.params = params
        self.p = params.vector()
        self.n = params.n_segments
        self.kernels = kernel_set(self.KIND, self.n, backend) if kernels is None else kernels
        if (self.kernels.kind, self.kernels.n) != (self.KIND, self.n):
            raise ParameterError(
                f"{type(self).__name__} of {self.n} segments needs the kernels of ({self.KIND!r}, {self.n}), "
                f"got ({self.kernels.kind!r}, {self.kernels.n})."
            )
        sig = self.kernels.signature("dyn")
        self.nq = sig.in_shapes[0][0] // 2
        self.nu_total = sig.in_shapes[1][0]
        self.n_ext = self.DIM * self.n_tips
        self.nu = self.nu_total - self.n_ext

    @property
    def n_tips(self) -> int:
        return self.n

    def coordinate_names(self) -> list[str]:
        """The names of q's entries in the paper's notation (figures' legends)."""
        return [f"q[{i + 1}]" for i in range(self.nq)]

    def with_params(self, params: ModelParams) -> Model:
        """The same model (sharing kernels) with other parameters."""
        other = object.__new__(type(self))
        other.__dict__.update(self.__dict__)
        if not isinstance(params, self.Params) or params.n_segments != self.n:
            raise ParameterError(f"with_params needs {self.Params.__name__} of {self.n} segments.")
        other.params, other.p = params, params.vector()
        return other

    # -- helpers -----------------------------------------------------------------------
    def _vec(self, v: Any, size: int, name: str) -> np.ndarray:
        if v is None:
            return np.zeros(size)
        arr = np.asarray(v, dtype=float).reshape(-1)
        if arr.size != size:
            raise ParameterError(f"{name} must have {size} entries, got {arr.size}.")
        return arr

    def _x(self, q: Any, qd: Any) -> np.ndarray:
        return np.concatenate([self._vec(q, self.nq, "q"), self._vec(qd, self.nq, "qd")])

    def _u(self, tau: Any, f_ext: Any) -> np.ndarray:
        u = np.zeros(self.nu_total)
        if tau is not None:
            u[: self.nu] = self._vec(tau, self.nu, "tau")
        if f_ext is not None:
            u[self.nu :] = self._vec(f_ext, self.n_ext, "f_ext")
        return u

    # -- the terms of eq. (6) ----------------------------------------------------------
    def terms(self, q: Any, qd: Any = None) -> dict[str, np.ndarray]:
        """B, C q̇ ("Cqd"), G, A, J_tip, K, D at (q, q̇) (K, D as nq × nq matrices)."""
        out = self.kernels["terms"](self._vec(q, self.nq, "q"), self._vec(qd, self.nq, "qd"), self.p)
        sig = self.kernels.signature("terms")
        # single-column matrices (B of a 1-DoF model, A with one input) come back flat: reshape
        return {
            name: v.reshape(shape) if name in _MATRICES else v
            for name, v, shape in zip(sig.out_names, out, sig.out_shapes, strict=True)
        }

    def B(self, q: Any) -> np.ndarray:
        return self.terms(q)["B"]

    def C(self, q: Any, qd: Any) -> np.ndarray:
        """Coriolis matrix from the Christoffel symbols of B: the ``C`` kernel where the set
        has one, else (the 3D robot above 8 segments) :meth:`C_polarized`."""
        q, qd = self._vec(q, self.nq, "q"), self._vec(qd, self.nq, "qd")
        if "C" not in self.kernels.names:
            return self.C_polarized(q, qd)
        return self.kernels["C"](q, qd, self.p)[0].reshape(self.nq, self.nq)

    def C_polarized(self, q: Any, qd: Any) -> np.ndarray:
        """The Christoffel C from the ``terms`` kernel's C q̇ alone: C q̇ = Γ(q̇, q̇) is a
        quadratic form in q̇ with Γ symmetric, and C e_j = Γ(e_j, q̇) = (Γ(q̇ + s e_j) −
        Γ(q̇ − s e_j)) / (4 s) for any s ≠ 0 (exact up to rounding; s = max |q̇|): 2 nq calls."""
        q, qd = self._vec(q, self.nq, "q"), self._vec(qd, self.nq, "qd")
        s = float(np.abs(qd).max())
        C = np.zeros((self.nq, self.nq))
        if s == 0.0:
            return C
        for j in range(self.nq):
            e = np.zeros(self.nq)
            e[j] = s
            C[:, j] = (self.terms(q, qd + e)["Cqd"] - self.terms(q, qd - e)["Cqd"]) / (4 * s)
        return C

    def G(self, q: Any) -> np.ndarray:
        return self.terms(q)["G"]

    def A(self, q: Any) -> np.ndarray:
        return self.terms(q)["A"]

    def J_tip(self, q: Any) -> np.ndarray:
        return self.terms(q)["J_tip"]

    @property
    def K(self) -> np.ndarray:
        """Stiffness matrix (nq × nq)."""
        return self.terms(np.zeros(self.nq))["K"]

    @property
    def D(self) -> np.ndarray:
        """Damping matrix (nq × nq)."""
        return self.terms(np.zeros(self.nq))["D"]

    def forward_dynamics(self, q: Any, qd: Any, tau: Any = None, f_ext: Any = None) -> np.ndarray:
        """q̈ = B⁻¹(A τ + J_tipᵀ f_ext − C q̇ − G − K q − D q̇)."""
        x = self._x(q, qd)
        self.check_state(x)
        return self.kernels["dyn"](x, self._u(tau, f_ext), self.p)[0]

    def energy(self, q: Any, qd: Any) -> dict[str, float]:
        """Kinetic T, gravitational U_g and elastic U_e energy [J]; E = T + U_g + U_e."""
        T, Ug, Ue = (float(v[0]) for v in self.kernels["energy"](self._x(q, qd), self.p))
        return {"T": T, "U_g": Ug, "U_e": Ue, "E": T + Ug + Ue}

    # -- linear parameterization (docs/model.md §5) ------------------------------------------
    @property
    def gravity_direction(self) -> np.ndarray:
        """ĝ = g/|g| (0 without gravity): the known direction the regressor uses."""
        g: np.ndarray = np.array(getattr(self.params, "g"), dtype=float)  # noqa: B009
        norm = float(np.linalg.norm(g))
        return g / norm if norm > 0 else np.zeros_like(g)

    def _regressor_suffix(self, variant: str) -> str:
        if variant not in self.REGRESSOR_VARIANTS:
            raise ParameterError(
                f"{type(self).__name__} has no regressor variant {variant!r}; "
                f"it has {self.REGRESSOR_VARIANTS}."
            )
        return "" if variant == "auto" else f"_{variant}"

    @property
    def regressor_columns(self) -> list[str]:
        """The parameter product each column of Y multiplies, e.g. ``m[2]*L0[1]*L0[2]``."""
        return self.regressor_names()

    def regressor_names(self, variant: str = "auto") -> list[str]:
        """:attr:`regressor_columns` of one of :attr:`REGRESSOR_VARIANTS`."""
        return list(self.kernels.info["regressor_columns" + self._regressor_suffix(variant)])

    def regressor(self, q: Any, qd: Any, qdr: Any, qddr: Any, variant: str = "auto") -> np.ndarray:
        """Y(q, q̇, q̇_r, q̈_r) (nq × n_π) with Y π = B q̈_r + C q̇_r + G + K q + D q̇_r.

        ``variant="auto"``: built from the model (exact); other variants (see
        :attr:`REGRESSOR_VARIANTS`) are published regressors that need not satisfy it.
        """
        key = "Y" + self._regressor_suffix(variant)
        n = self.nq
        args = (self._vec(v, n, name) for v, name in ((q, "q"), (qd, "qd"), (qdr, "qdr"), (qddr, "qddr")))
        return self.kernels[key](*args, self.gravity_direction)[0].reshape(n, -1)

    def pi(self, params: ModelParams | None = None, variant: str = "auto") -> np.ndarray:
        """π(p): the parameter products of :attr:`regressor_columns` (own parameters by default)."""
        key = "pi" + self._regressor_suffix(variant)
        p = self.p if params is None else params.vector()
        return self.kernels[key](p)[0]

    # -- integration -------------------------------------------------------------------
    def integrator(self, settings: IntegratorSettings | None = None, native: bool = True) -> Integrator:
        """A fresh integrator over this model's ``step`` kernel (own buffers); ``native``: its
        substep loop in C where available (False: the Python loop, e.g. to compare)."""
        # the integrator only accepts finite states (a non-finite one fails its error test),
        # so each accepted substep needs the domain check alone
        return Integrator(
            self.kernels["step"].clone(),
            self.p,
            settings,
            self.check_domain,
            self.domain_lower(),
            self.kernels.driver() if native else None,
        )

    def simulate(
        self,
        q0: Any,
        qd0: Any,
        t_end: float,
        dt: float,
        tau: Any = None,
        f_ext: Any = None,
        settings: IntegratorSettings | None = None,
        method: str = "auto",
    ) -> Trajectory:
        """Response to constant inputs, sampled every dt (rows of q, qd = samples).

        The samples come from the method's dense output: the substeps do not end on them
        (:mod:`softfmu.runtime.dense`).  ``method``: ``"auto"`` (DOPRI5, changing to ROS34PW2
        for good when its stiffness test fires), ``"dopri5"`` or ``"ros34pw2"``."""
        dense.check_method(method)
        n_steps = int(round(t_end / dt))
        if n_steps < 1 or abs(n_steps * dt - t_end) > 1e-9 * max(1.0, t_end):
            raise ParameterError(f"t_end must be a positive multiple of dt, got t_end={t_end}, dt={dt}.")
        x = self._x(q0, qd0)
        self.check_state(x)
        u = self._u(tau, f_ext)
        t = np.arange(n_steps + 1) * dt
        t[-1] = t_end
        ros, dp, driver = self._dense_kernels(method != "ros34pw2")
        res = dense.run(
            ros, dp, self.p, x, u, t[1:], settings, method, self.check_domain, self.domain_lower(), driver
        )
        xs = res.xs
        return Trajectory(t, xs[:, : self.nq], xs[:, self.nq :], res.stats, res.switched)

    def _dense_kernels(self, with_dopri5: bool) -> tuple[Function, Function | None, Any]:
        """simulate's own copies of the step kernels and the runtime library, made on first use
        (each run writes its p and u into them: a model and its with_params copies share them,
        one run at a time)."""
        cached = self.__dict__.get("_dense")
        if cached is None or (with_dopri5 and cached[1] is None):
            dp = self.kernels["step_dopri5"].clone() if with_dopri5 else None
            cached = (self.kernels["step"].clone(), dp, self.kernels.driver())
            self.__dict__["_dense"] = cached
        return cached

    def check_state(self, x: np.ndarray) -> None:
        """Raise StateError unless x is finite and inside the model's domain."""
        if not np.isfinite(x).all():
            bad = int(np.flatnonzero(~np.isfinite(x))[0])
            raise StateError(f"State entry {bad + 1} is not finite ({x[bad]}).")
        self.check_domain(x)

    def check_domain(self, x: np.ndarray) -> None:
        """Raise StateError if a finite x leaves the model's domain: x_i > lower_i for the
        bounds of :meth:`domain_lower` (the compiled substep loop tests the same bounds)."""
        lower = self.domain_lower()
        if lower is not None and not (x > lower).all():
            i = int(np.flatnonzero(~(x > lower))[0])
            raise StateError(self._domain_message(i, x))

    def domain_lower(self) -> np.ndarray | None:
        """Lower bounds on x = (q, q̇) (−inf where none); None: no domain (the default)."""
        return None

    def _domain_message(self, i: int, x: np.ndarray) -> str:
        return f"State entry {i + 1} must be > {self.domain_lower()[i]:g}, got {x[i]:g}."  # type: ignore[index]


def regressor_rank(
    model: Model,
    n_samples: int = 40,
    seed: int = 0,
    columns: list[int] | None = None,
    variant: str = "auto",
    rtol: float = 1e-10,
) -> int:
    """Numerical rank of Y stacked over ``n_samples`` random (q, q̇, q̇_r, q̈_r) ~ N(0, 1).

    Singular values above rtol·σ_max count; ``columns`` restricts Y to those columns (e.g.
    the point-mass ones).  Y does not depend on the parameters, only on the gravity direction.
    """
    rng = np.random.default_rng(seed)
    n = model.nq
    rows = []
    for _ in range(n_samples):
        q, qd, qdr, qddr = rng.normal(size=(4, n))
        rows.append(model.regressor(q, qd, qdr, qddr, variant=variant))
    Ys = np.vstack(rows)
    if columns is not None:
        Ys = Ys[:, columns]
    sv = np.linalg.svd(Ys, compute_uv=False)
    return int(np.sum(sv > rtol * sv[0])) if sv.size and sv[0] > 0 else 0
