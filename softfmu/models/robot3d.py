"""The 3D PCC soft robot of n segments (the paper's main model, eq. (6))."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from ..params import Robot3DParams
from .base import Model


class SoftRobot3D(Model):
    """n constant-curvature segments, q_i = (Δx, Δy, δL), convention C− (docs/model.md §1).

    Inputs: tau (3n,) per segment (τ_x, τ_y [N·m] about the tip axes, τ_L [N] along the
    tip tangent), f_ext (3n,) [N] world-frame force at each segment tip.
    """

    KIND: ClassVar[str] = "robot3d"
    TITLE: ClassVar[str] = "3D PCC soft robot, {n} segments"
    Params = Robot3DParams
    DIM: ClassVar[int] = 3

    @classmethod
    def default_params(cls, n: int = 1) -> Robot3DParams:
        """Scenario 3's segments: slender-rod inertia, hanging under gravity."""
        return Robot3DParams.uniform(n, inertia=1.0 / 12.0, g=(0.0, 0.0, 9.81))

    params: Robot3DParams

    def coordinate_names(self) -> list[str]:
        return [f"{c}_{i + 1}" for i in range(self.n) for c in ("Δx", "Δy", "δL")]

    def domain_lower(self) -> np.ndarray:
        """Segment lengths L0 + δL > 0."""
        lower = np.full(2 * self.nq, -np.inf)
        lower[2 : self.nq : 3] = -np.asarray(self.params.L0, dtype=float)
        return lower

    def _domain_message(self, i: int, x: np.ndarray) -> str:
        seg = i // 3
        return (
            f"Segment {seg + 1}: δL must be > −L0 = {-self.params.L0[seg]:g} m "
            f"(segment length L0 + δL > 0), got δL = {x[i]:g} m."
        )

    # -- kinematics --------------------------------------------------------------------
    def forward_kinematics(self, q: Any) -> dict[str, np.ndarray]:
        """World frame quantities: tips (n,3), R_tips (n,3,3), coms (n,3), R_mids (n,3,3)."""
        tips, R, coms, Rm = self.kernels["fk"](self._vec(q, self.nq, "q"), self.p)
        n = self.n
        return {
            "tips": tips.T,
            "R_tips": R.reshape(3, n, 3).transpose(1, 0, 2),
            "coms": coms.T,
            "R_mids": Rm.reshape(3, n, 3).transpose(1, 0, 2),
        }

    def backbone(self, q: Any) -> np.ndarray:
        """Points along the arcs, (n·(N+1), 3), N samples per segment, base first."""
        return self.kernels["backbone"](self._vec(q, self.nq, "q"), self.p)[0].T
