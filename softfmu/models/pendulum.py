"""The soft inverted pendulum of [18] (the paper's scenario 2; docs/model.md §4).

Two plants with the same interface (one torque τ [N·m] in, q out, a 2-component world-frame
force at the tip): :class:`AffinePendulum` (affine curvature, q = (θ0, θ1)) and
:class:`PCCPendulum` (constant curvature, q = θ0).  Upright along +y at q = 0.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from ..errors import ParameterError
from ..params import AffinePendulumParams, PendulumParams
from .base import Model


class _SoftPendulum(Model):
    DIM: ClassVar[int] = 2
    SEGMENTED: ClassVar[bool] = False

    def input_kinds(self) -> tuple[str, ...]:
        """One bending torque."""
        return ("rad",) * self.nu

    def input_labels(self) -> tuple[str, ...]:
        return ("bending torque",) * self.nu

    def coordinate_names(self) -> list[str]:
        return [f"θ{i}" for i in range(self.nq)]

    def forward_kinematics(self, q: Any) -> dict[str, Any]:
        """tip (2,) [m] and tip_angle [rad] (tangent angle, counter-clockwise from +y)."""
        tip, angle = self.kernels["fk"](self._vec(q, self.nq, "q"), self.p)
        return {"tip": tip, "tip_angle": float(angle[0])}

    def tip(self, q: Any) -> np.ndarray:
        """Tip position (2,) [m]."""
        return self.forward_kinematics(q)["tip"]

    def backbone(self, q: Any) -> np.ndarray:
        """Points along the backbone, (N+1, 2) [m], s = 0, 1/N, …, 1."""
        return self.kernels["backbone"](self._vec(q, self.nq, "q"), self.p)[0].T


class AffinePendulum(_SoftPendulum):
    """Affine curvature κ(s) = θ0 + θ1 s; q = (θ0 [rad], θ1 [rad]); input matrix (1, ½)ᵀ."""

    KIND: ClassVar[str] = "pendulum_affine"
    TITLE: ClassVar[str] = "soft pendulum, affine curvature"
    Params = AffinePendulumParams
    params: AffinePendulumParams


class PCCPendulum(_SoftPendulum):
    """Constant curvature (θ1 ≡ 0); q = θ0 [rad]; input matrix 1.

    The controller model of scenario 2.  Regressors: ``"auto"`` (exact, columns m L0², m |g| L0,
    m D², k, β) and ``"text"``, the paper's printed (y1, y2, θ0, θ̇_{0,r}) with π = (m L0², m |g| L0,
    k, β), which is not exact (docs/model.md §5; :func:`softfmu.symbolic.pendulum.text_regressor`).
    """

    KIND: ClassVar[str] = "pendulum_pcc"
    TITLE: ClassVar[str] = "soft pendulum, constant curvature"
    Params = PendulumParams
    REGRESSOR_VARIANTS: ClassVar[tuple[str, ...]] = ("auto", "text")
    params: PendulumParams

    def regressor(self, q: Any, qd: Any, qdr: Any, qddr: Any, variant: str = "auto") -> np.ndarray:
        if variant == "text" and np.abs(self.gravity_direction - (0.0, -1.0)).max() > 1e-12:
            raise ParameterError(
                f"The text's regressor assumes gravity along (0, -1), got g = {tuple(self.params.g)}."
            )
        return super().regressor(q, qd, qdr, qddr, variant)
