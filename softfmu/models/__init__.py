"""The soft-robot models: numerical front-ends over the compiled kernels."""

from .base import Model
from .pendulum import AffinePendulum, PCCPendulum
from .planar import PlanarPCC
from .robot3d import SoftRobot3D

#: kernel-registry kind → model class (the names scenario files and FMUs use)
MODELS: dict[str, type[Model]] = {
    cls.KIND: cls for cls in (SoftRobot3D, PlanarPCC, AffinePendulum, PCCPendulum)
}

__all__ = ["Model", "MODELS", "SoftRobot3D", "PlanarPCC", "AffinePendulum", "PCCPendulum"]
