"""The Slotine–Li adaptive controller of Theorem 1 (docs/model.md §5), sampled.

    e = q_d − q,  q̇_r = q̇_d + Λ e,  q̈_r = q̈_d + Λ (q̇_d − q̇),  σ = q̇_r − q̇
    τ = A(q)⁻¹ (Y(q, q̇, q̇_r, q̈_r) π̂ + K_d σ),   dπ̂/dt = K_π Yᵀ σ,   π̂(0) = 0

Sampled at t_k = k h (as in co-simulation): τ_k uses π̂_k and is held over [t_k, t_k + h];
the adaptation law is integrated over the same interval with the inputs held,
π̂_{k+1} = π̂_k + h K_π Yᵀ_k σ_k (exact for the held right-hand side).  Λ, K_d, K_π are
diagonal (given as vectors or scalars).  The controller knows only what the paper grants:
the structure of the model (its regressor), the rest lengths in A(q) and the direction of
gravity; every other physical parameter is learnt in π̂.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from ..errors import ParameterError, StateError
from ..models.base import Model
from .actuation import ActuationInverse


class ControllerOutput(NamedTuple):
    """What one sampling instant produces: τ (nu,), e = q_d − q, σ, and whether A(q) was
    treated as singular (damped inverse active).  (A named tuple: built once per sample, it
    costs a fifth of a frozen dataclass.)"""

    tau: np.ndarray
    e: np.ndarray
    sigma: np.ndarray
    singular: bool = False


@dataclass(frozen=True)
class ControllerState:
    """A controller's internal state z: π̂ (n_π,) for the adaptive ones, empty for static ones.
    Everything that determines the controller's future (saved by getFMUstate)."""

    z: tuple[float, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready and exact."""
        return {"z": list(self.z)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ControllerState:
        try:
            return cls(tuple(float(v) for v in d["z"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise StateError(f"Not a controller state: {exc!r} in {sorted(d)}.") from None


def _diag(value: Any, size: int, name: str, allow_zero: bool = False) -> np.ndarray:
    v = np.asarray(value, dtype=float).reshape(-1)
    if v.size == 1:
        v = np.full(size, float(v[0]))
    if v.size != size:
        raise ParameterError(f"{name} must have 1 or {size} entries, got {v.size}.")
    bad = ~np.isfinite(v) | ((v < 0) if allow_zero else (v <= 0))
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        rule = ">= 0" if allow_zero else "> 0"
        raise ParameterError(f"{name}[{i + 1}] must be {rule}, got {float(v[i]):g}.")
    return v


class Controller:
    """A sampled controller of the model's nq coordinates and nu inputs.

    ``step(q, qd, q_d, qd_d, qdd_d, h)`` returns the output held over the next h and advances
    the internal state; ``output(...)`` only evaluates.  ``state`` is the internal state as a
    flat array; ``get_state`` the same as a :class:`ControllerState` (getFMUstate), which
    ``set_state`` restores (it also takes the flat array).
    """

    model: Model
    nq: int
    nu: int

    def __init__(self, model: Model) -> None:
        self.model = model
        self.nq, self.nu = model.nq, model.nu

    @property
    def n_pi(self) -> int:
        return 0

    @property
    def pi_hat(self) -> np.ndarray:
        return np.zeros(0)

    @property
    def state(self) -> np.ndarray:
        return np.zeros(0)

    def get_state(self) -> ControllerState:
        return ControllerState(tuple(self.state.tolist()))

    def set_state(self, state: ControllerState | np.ndarray) -> None:
        z = self._z(state)
        if z.size:
            raise StateError(f"Controller state has {z.size} entries, expected 0.")

    def _z(self, state: ControllerState | np.ndarray) -> np.ndarray:
        """The flat state checked for size."""
        z = np.array(state.z if isinstance(state, ControllerState) else state, dtype=float).reshape(-1)
        if z.size != self.state.size:
            raise StateError(f"Controller state has {z.size} entries, expected {self.state.size}.")
        return z

    def reset(self) -> None:
        """Back to the initial internal state."""

    def _inputs(self, *vectors: Any) -> np.ndarray:
        """The five inputs stacked as rows (5, nq), checked: sizes, finite."""
        try:
            X = np.array(vectors, dtype=float).reshape(5, self.nq)
        except ValueError:
            X = None
        if X is None or not np.isfinite(X).all():
            for name, v in zip(("q", "qd", "q_d", "qd_d", "qdd_d"), vectors, strict=True):
                a = np.asarray(v, dtype=float).reshape(-1)
                if a.size != self.nq:
                    raise ParameterError(
                        f"Controller input {name} must have {self.nq} entries, got {a.size}."
                    )
                if not np.all(np.isfinite(a)):
                    i = int(np.flatnonzero(~np.isfinite(a))[0])
                    raise StateError(f"Controller input {name}[{i + 1}] is not finite ({a[i]}).")
        assert X is not None
        return X

    def output(self, q: Any, qd: Any, q_d: Any, qd_d: Any, qdd_d: Any) -> ControllerOutput:
        raise NotImplementedError

    def advance(self, h: float) -> None:
        """Integrate the internal state over h with the last output's signals held."""

    def step(self, q: Any, qd: Any, q_d: Any, qd_d: Any, qdd_d: Any, h: float) -> ControllerOutput:
        if not (math.isfinite(h) and h > 0):
            raise ParameterError(f"Controller step h must be > 0 s, got {h!r}.")
        out = self.output(q, qd, q_d, qd_d, qdd_d)
        self.advance(h)
        return out


class SlotineLi(Controller):
    """Theorem 1.  model: the controller's model (its kernels give Y and A; of its parameters
    only the rest lengths, in A(q), and the gravity direction, in Y, are used).

    Lambda (nq,), Kd (nq,) > 0; K_pi (n_π,) ≥ 0; pi_hat0 (n_π,) (default 0);
    actuation : how A(q)⁻¹ is applied (damped near singular A);
    variant : the regressor (``"auto"``, built from the model; the PCC pendulum also has the
    paper's printed ``"text"`` one, see :attr:`Model.REGRESSOR_VARIANTS`).
    """

    def __init__(
        self,
        model: Model,
        Lambda: Any,
        Kd: Any,
        K_pi: Any,
        pi_hat0: Any = None,
        actuation: ActuationInverse | None = None,
        variant: str = "auto",
    ) -> None:
        super().__init__(model)
        n = self.nq
        self.variant = variant
        suffix = model._regressor_suffix(variant)
        self._law = model.kernels["law" + suffix].clone()
        self.Lambda = _diag(Lambda, n, "Lambda")
        self.Kd = _diag(Kd, n, "Kd")
        self.columns = self._columns()
        p = len(self.columns)
        self.K_pi = _diag(K_pi, p, "K_pi", allow_zero=True)
        self.pi_hat0 = np.zeros(p) if pi_hat0 is None else np.asarray(pi_hat0, dtype=float).reshape(-1)
        if self.pi_hat0.size != p or not np.all(np.isfinite(self.pi_hat0)):
            raise ParameterError(f"pi_hat0 must have {p} finite entries, got {self.pi_hat0.size}.")
        self.actuation = actuation or ActuationInverse()
        self._pi_hat = self.pi_hat0.copy()
        self._Y_sigma = np.zeros(p)
        self._g_dir = model.gravity_direction
        ins = self._law.inputs  # q, qd, q_d, qd_d, qdd_d, pi_hat, Lambda, Kd, gdir, p
        ins[6][:], ins[7][:], ins[8][:], ins[9][:] = self.Lambda, self.Kd, self._g_dir, model.p
        self._signals = self._law.input_block[: 5 * n]
        self._q_in, self._q_d_in = self._signals[:n], self._signals[2 * n : 3 * n]
        self._pi_in = ins[5]
        out = self._law.outputs  # v, Yᵀσ, A (column-major nq × nu), σ
        self._v, self._Ysig, self._A_t, self._sigma = out[0], out[1], out[2].reshape(self.nu, n).T, out[3]
        self._h_K_pi: tuple[float, np.ndarray] = (0.0, np.zeros(p))

    def _columns(self) -> list[str]:
        return self.model.regressor_names(self.variant)

    @property
    def n_pi(self) -> int:
        return len(self.columns)

    @property
    def pi_hat(self) -> np.ndarray:
        return self._pi_hat.copy()

    @property
    def state(self) -> np.ndarray:
        return self._pi_hat.copy()

    def set_state(self, state: ControllerState | np.ndarray) -> None:
        self._pi_hat = self._z(state)

    def reset(self) -> None:
        self._pi_hat = self.pi_hat0.copy()

    def output(self, q: Any, qd: Any, q_d: Any, qd_d: Any, qdd_d: Any) -> ControllerOutput:
        """τ from the compiled law kernel (v = Y π̂ + K_d σ, Yᵀσ, A, σ), then A τ = v."""
        sig = self._signals  # q, qd, q_d, qd_d, qdd_d: the law's first inputs
        try:  # the fast path: five vectors of nq entries straight into the kernel's inputs
            np.concatenate((q, qd, q_d, qd_d, qdd_d), out=sig)
            ok = math.isfinite(sig @ sig)  # false for any non-finite entry (or an overflow)
        except (ValueError, TypeError):
            ok = False
        if not ok:  # sizes and finiteness checked with the library's messages
            sig[:] = self._inputs(q, qd, q_d, qd_d, qdd_d).reshape(-1)
        self._pi_in[:] = self._pi_hat
        self._law.eval()
        self._Y_sigma = self._Ysig.copy()
        tau, singular = self.actuation.solve(self._A_t, self._v)
        return ControllerOutput(tau, self._q_d_in - self._q_in, self._sigma.copy(), singular)

    def advance(self, h: float) -> None:
        hk, h_K_pi = self._h_K_pi
        if hk != h:  # h K_π once per step size (the same rounding as h * K_pi each time)
            self._h_K_pi = (h, h * self.K_pi)
            h_K_pi = self._h_K_pi[1]
        self._pi_hat = self._pi_hat + h_K_pi * self._Y_sigma
