"""A plant as a sampled system: the model, its integrator, measurement noise and a step
disturbance — exactly what the plant FMU wraps (one source of truth for both).

Time is an integer communication-step counter k with t_k = t0 + k h chosen by the caller;
:meth:`Plant.step` advances over [t, t + h] with the inputs held.  Conventions:

* **noise**: one Gaussian sample per communication point, drawn when the point is reached
  (``q = q_true + N(0, noise_q_std²)``, likewise q̇), from the seeded generator of
  :mod:`softfmu.runtime.noise` (xoshiro256**, the same numbers in C and Python): 2 nq normals
  per point, the q block then the q̇ block, both drawn even when a std is 0; the sample at t0 is
  drawn at construction.
* **disturbance**: a world-frame force ``magnitude · direction/|direction|`` on *every*
  segment tip, added to ``f_ext``, active on each interval whose start t satisfies
  t ≥ start − 1e-9 h (a sampled step: the same in the library and in co-simulation).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ParameterError, StateError
from ..models.base import Model
from ..runtime.integrator import IntegratorSettings, IntegratorState
from ..runtime.noise import NormalGenerator


@dataclass(frozen=True)
class Noise:
    """Gaussian measurement noise: q_std [rad or m], qd_std [rad/s or m/s], seed."""

    q_std: float = 0.0
    qd_std: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("q_std", "qd_std"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ParameterError(f"Noise: {name} must be >= 0, got {v!r}.")
        if int(self.seed) != self.seed or not 0 <= self.seed < 2**64:
            raise ParameterError(f"Noise: seed must be an integer in [0, 2^64), got {self.seed!r}.")


@dataclass(frozen=True)
class Disturbance:
    """A step force on every segment tip: magnitude [N] along direction (world frame) from start [s]."""

    magnitude: float = 0.0
    direction: tuple[float, ...] = (1.0, 0.0, 0.0)
    start: float = math.inf

    def __post_init__(self) -> None:
        if not math.isfinite(self.magnitude):
            raise ParameterError(f"Disturbance: magnitude must be finite, got {self.magnitude!r}.")
        d = np.asarray(self.direction, dtype=float)
        if not np.all(np.isfinite(d)) or (self.magnitude != 0 and np.linalg.norm(d) == 0):
            raise ParameterError(
                f"Disturbance: direction must be a finite non-zero vector, got {self.direction}."
            )
        if math.isnan(self.start):
            raise ParameterError("Disturbance: start must be a time in s, got nan.")

    def force(self, dim: int, n_tips: int) -> np.ndarray:
        """The force stacked over the tips, (dim · n_tips,)."""
        d = np.zeros(dim)
        given = np.asarray(self.direction, dtype=float)[:dim]
        d[: given.size] = given
        norm = float(np.linalg.norm(d))
        if self.magnitude == 0 or norm == 0:
            return np.zeros(dim * n_tips)
        return np.tile(self.magnitude * d / norm, n_tips)

    def active(self, t: float, h: float) -> bool:
        return t >= self.start - 1e-9 * h


@dataclass(frozen=True)
class PlantState:
    """Everything that determines the plant's future (saved by getFMUstate).

    t [s]; x = (q, q̇) the true state; y = (q, q̇) measured at t (with noise); rng : the noise
    generator's state, an opaque JSON-serializable value; integrator : its state.
    """

    t: float
    x: tuple[float, ...]
    y: tuple[float, ...]
    rng: Any
    integrator: IntegratorState

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready and exact: ``from_dict(json.loads(json.dumps(s.to_dict()))) == s``."""
        return {
            "t": self.t,
            "x": list(self.x),
            "y": list(self.y),
            "rng": copy.deepcopy(self.rng),
            "integrator": self.integrator.to_dict(),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PlantState:
        try:
            return cls(
                float(d["t"]),
                tuple(float(v) for v in d["x"]),
                tuple(float(v) for v in d["y"]),
                copy.deepcopy(d["rng"]),
                IntegratorState.from_dict(d["integrator"]),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise StateError(f"Not a plant state: {exc!r} in {sorted(d)}.") from None


class Plant:
    """model + integrator + noise + disturbance, advanced by communication steps."""

    def __init__(
        self,
        model: Model,
        q0: Any = None,
        qd0: Any = None,
        noise: Noise | None = None,
        disturbance: Disturbance | None = None,
        settings: IntegratorSettings | None = None,
        t0: float = 0.0,
    ) -> None:
        self.model = model
        self.noise = noise or Noise()
        self.disturbance = disturbance or Disturbance()
        self.integrator = model.integrator(settings)
        self.t = float(t0)
        self.x = model._x(q0, qd0)
        model.check_state(self.x)
        self._f_dist = self.disturbance.force(model.DIM, model.n_tips)
        self._rng = NormalGenerator(int(self.noise.seed))
        n = model.nq
        self._noise_scale = np.r_[np.full(n, self.noise.q_std), np.full(n, self.noise.qd_std)]
        self.y = self._measure()

    @property
    def nq(self) -> int:
        return self.model.nq

    @property
    def q_true(self) -> np.ndarray:
        return self.x[: self.nq]

    @property
    def qd_true(self) -> np.ndarray:
        return self.x[self.nq :]

    @property
    def q(self) -> np.ndarray:
        """Measured q at the current time (with noise)."""
        return self.y[: self.nq]

    @property
    def qd(self) -> np.ndarray:
        """Measured q̇ at the current time (with noise)."""
        return self.y[self.nq :]

    def _measure(self) -> np.ndarray:
        # always draw both blocks so the stream does not depend on which std is zero
        w = self._rng.normals(2 * self.nq)
        return self.x + self._noise_scale * w

    def step(self, h: float, tau: Any = None, f_ext: Any = None) -> None:
        """Advance over [t, t + h] with τ and f_ext held; raises StateError on divergence."""
        u = self.model._u(tau, f_ext)
        if not math.isfinite(u @ u):  # some entry is not finite (or u·u overflows: checked below)
            self._check_inputs(u)
        if self.disturbance.active(self.t, h):
            u[self.model.nu :] += self._f_dist
        self.x = self.integrator.advance(self.x, u, h)
        self.t += h
        self.y = self._measure()

    def _check_inputs(self, u: np.ndarray) -> None:
        if not np.isfinite(u).all():
            bad = int(np.flatnonzero(~np.isfinite(u))[0])
            what = "tau" if bad < self.model.nu else "f_ext"
            idx = bad + 1 if bad < self.model.nu else bad - self.model.nu + 1
            raise StateError(f"Input {what}[{idx}] is not finite ({u[bad]}).")

    # -- state save / restore (getFMUstate) -----------------------------------------------
    def get_state(self) -> PlantState:
        return PlantState(
            self.t,
            tuple(self.x.tolist()),
            tuple(self.y.tolist()),
            self._rng.state,
            self.integrator.get_state(),
        )

    def set_state(self, s: PlantState) -> None:
        if len(s.x) != self.x.size or len(s.y) != self.y.size:
            raise StateError(f"Plant state has {len(s.x)} entries, this plant {self.x.size}.")
        self.integrator.set_state(s.integrator)
        self.t, self.x, self.y = float(s.t), np.array(s.x, dtype=float), np.array(s.y, dtype=float)
        self._rng.state = copy.deepcopy(s.rng)
