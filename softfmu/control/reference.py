"""Reference trajectories q_d(t), q̇_d(t), q̈_d(t), one channel per controlled coordinate.

Kinds: ``constant`` (offset), ``sine`` (offset + amplitude·sin(omega·t + phase)) and
``smooth_step`` (offset + amplitude·s((t − start)/duration), s the quintic 10τ³ − 15τ⁴ + 6τ⁵,
so q̇_d and q̈_d are continuous).

Reproducible in C bit for bit: sin and cos are libm's (``math``), powers are written as products
and every expression is evaluated in the order written here (docs/numerics.md gives the C).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError

KINDS = ("constant", "sine", "smooth_step")


@dataclass(frozen=True)
class ReferenceChannel:
    """kind; amplitude, offset [rad or m]; omega [rad/s]; phase [rad]; start, duration [s]."""

    kind: str = "constant"
    amplitude: float = 0.0
    omega: float = 1.0
    phase: float = 0.0
    offset: float = 0.0
    start: float = 0.0
    duration: float = 1.0

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ParameterError(f"Reference: kind must be one of {KINDS}, got {self.kind!r}.")
        for name in ("amplitude", "omega", "phase", "offset", "start", "duration"):
            v = getattr(self, name)
            if not math.isfinite(v):
                raise ParameterError(f"Reference: {name} must be finite, got {v!r}.")
        if self.kind == "smooth_step" and not self.duration > 0:
            raise ParameterError(f"Reference: duration must be > 0 s, got {self.duration!r}.")

    def __call__(self, t: float) -> tuple[float, float, float]:
        a, c = self.amplitude, self.offset
        if self.kind == "constant":
            return c, 0.0, 0.0
        if self.kind == "sine":
            w, arg = self.omega, self.omega * t + self.phase
            return c + a * math.sin(arg), a * w * math.cos(arg), -a * w * w * math.sin(arg)
        T = self.duration
        s = min(max((t - self.start) / T, 0.0), 1.0)
        return (
            c + a * (s * s * s) * (10 - 15 * s + 6 * s * s),
            a * 30 * s * s * ((1 - s) * (1 - s)) / T,
            a * 60 * s * (1 - s) * (1 - 2 * s) / (T * T),
        )


class Reference:
    """Independent channels; ``sample(t)`` → (q_d, q̇_d, q̈_d), each (n,) (vectorized over the
    channels; equal to calling each :class:`ReferenceChannel`)."""

    def __init__(self, channels: Sequence[ReferenceChannel]) -> None:
        if not channels:
            raise ParameterError("Reference: needs at least one channel.")
        self.channels = tuple(channels)
        col = {
            f: np.array([getattr(c, f) for c in self.channels], dtype=float)
            for f in ("amplitude", "omega", "phase", "offset", "start", "duration")
        }
        self._a, self._w, self._phi, self._c = col["amplitude"], col["omega"], col["phase"], col["offset"]
        self._t0, self._T = col["start"], col["duration"]
        kinds = np.array([c.kind for c in self.channels])
        self._sine = kinds == "sine"
        self._step = kinds == "smooth_step"
        self._any_step = bool(self._step.any())
        # sine channels: q = c + a sin(ωt + φ), precomputed coefficients (0 for other kinds)
        self._a_sine = np.where(self._sine, self._a, 0.0)
        self._aw_sine = self._a_sine * self._w
        self._aww_sine = -self._aw_sine * self._w

    @property
    def n(self) -> int:
        return len(self.channels)

    @classmethod
    def constant(cls, values: Sequence[float]) -> Reference:
        return cls([ReferenceChannel("constant", offset=float(v)) for v in values])

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q_d, q̇_d, q̈_d) at time t: :meth:`sample_block` at one time."""
        q, qd, qdd = self.sample_block(np.array([t], dtype=float))
        return q[0], qd[0], qdd[0]

    def sample_block(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q_d, q̇_d, q̈_d) at every time of ``t`` (K,), each (K, n): row k depends on t[k]
        alone (elementwise operations; sin and cos from libm (math), not numpy's: numpy may use
        its own SIMD versions, which need not round as libm's do, and the C twin calls libm,
        docs/numerics.md)."""
        t = np.asarray(t, dtype=float).reshape(-1, 1)
        arg = self._w * t + self._phi
        flat = arg.reshape(-1).tolist()
        sin = np.array([math.sin(x) for x in flat]).reshape(arg.shape)
        q = self._c + self._a_sine * sin
        qd = self._aw_sine * np.array([math.cos(x) for x in flat]).reshape(arg.shape)
        qdd = self._aww_sine * sin
        if self._any_step:
            a, T = self._a, self._T
            s = np.clip((t - self._t0) / T, 0.0, 1.0)
            q = np.where(self._step, self._c + a * (s * s * s) * (10 - 15 * s + 6 * s * s), q)
            qd = np.where(self._step, a * 30 * s * s * ((1 - s) * (1 - s)) / T, qd)
            qdd = np.where(self._step, a * 60 * s * (1 - s) * (1 - 2 * s) / (T * T), qdd)
        return q, qd, qdd
