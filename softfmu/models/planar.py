"""The planar PCC soft robot of n segments (the paper's scenario 1; docs/model.md §4)."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from ..params import PlanarParams
from .base import Model


class PlanarPCC(Model):
    """n constant-curvature segments in the plane, q = θ (n,) [rad] bending angles.

    Hangs along −y at θ = 0; masses at the chord midpoints.  Inputs: tau (n,) [N·m] one
    torque per bending angle (A = I), f_ext (2n,) [N] world-frame force at each segment tip.
    """

    KIND: ClassVar[str] = "planar"
    TITLE: ClassVar[str] = "planar PCC soft robot, {n} segments"
    Params = PlanarParams
    DIM: ClassVar[int] = 2

    params: PlanarParams

    # -- kinematics --------------------------------------------------------------------
    def coordinate_names(self) -> list[str]:
        return [f"θ_{i + 1}" for i in range(self.n)]

    def _frames(self, tips: np.ndarray, angles: np.ndarray, masses: np.ndarray) -> dict[str, np.ndarray]:
        n = self.n
        return {"tips": tips.reshape(2, n).T, "tip_angles": angles, "masses": masses.reshape(2, n).T}

    def forward_kinematics(self, q: Any) -> dict[str, np.ndarray]:
        """tips (n, 2) [m], tip_angles (n,) [rad] (tangent, from −y), masses (n, 2) [m]."""
        tips, angles, masses = self.kernels["fk"](self._vec(q, self.nq, "q"), self.p)
        return self._frames(tips, angles, masses)

    def backbone(self, q: Any) -> np.ndarray:
        """Points along the arcs, (n·(N+1), 2) [m], N samples per segment, base first."""
        return self.kernels["backbone"](self._vec(q, self.nq, "q"), self.p)[0].T

    # -- the paper's formulation -------------------------------------------------------
    def chain_terms(self, q: Any, qd: Any = None) -> dict[str, np.ndarray]:
        """B, C, C q̇ ("Cqd"), G, J_tip through the augmented R-P-P-R chain and eqs. (4)–(5)."""
        f = self.kernels["chain_terms"]
        out = f(self._vec(q, self.nq, "q"), self._vec(qd, self.nq, "qd"), self.p)
        shapes = dict(zip(f.sig.out_names, f.sig.out_shapes, strict=True))
        return {
            name: v.reshape(shapes[name]) if name in ("B", "C", "J_tip") else v
            for name, v in zip(f.sig.out_names, out, strict=True)
        }

    def chain_forward_kinematics(self, q: Any) -> dict[str, np.ndarray]:
        """As :meth:`forward_kinematics`, from the frames of the augmented rigid chain."""
        tips, angles, masses = self.kernels["chain_fk"](self._vec(q, self.nq, "q"), self.p)
        return self._frames(tips, angles, masses)
