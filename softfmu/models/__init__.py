"""The soft-robot models: numerical front-ends over the compiled kernels."""

from .base import Model
from .pendulum import AffinePendulum, PCCPendulum
from .planar import PlanarPCC
from .robot3d import SoftRobot3D

__all__ = ["Model", "SoftRobot3D", "PlanarPCC", "AffinePendulum", "PCCPendulum"]
