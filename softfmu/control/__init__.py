"""Controllers (Slotine–Li adaptive, fixed-gain baselines) and reference trajectories."""

from .baselines import LQR, ComputedTorque, PDPlus
from .reference import Reference, ReferenceChannel
from .slotine_li import Controller, ControllerOutput, ControllerState, SlotineLi

__all__ = [
    "Controller",
    "ControllerOutput",
    "ControllerState",
    "SlotineLi",
    "PDPlus",
    "ComputedTorque",
    "LQR",
    "Reference",
    "ReferenceChannel",
]
