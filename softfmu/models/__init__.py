"""The soft-robot models: numerical front-ends over the compiled kernels."""

from .base import Model
from .robot3d import SoftRobot3D

__all__ = ["Model", "SoftRobot3D"]
