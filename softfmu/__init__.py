"""softfmu: soft-robot models and adaptive control as FMI 2.0 co-simulation components.

One import for users (``docs/api.md``)::

    from softfmu import SoftRobot3D, Robot3DParams, Plant, SlotineLi, Reference, simulate
    from softfmu import run_ssp, run_campaign, load_scenario

The names are loaded on first use: ``import softfmu`` stays cheap (the FMUs bundle this
package without the parts they do not run, and worker processes start fast).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from .lazy import lazy_attributes

__version__ = "0.1.0"

#: public name → the module that defines it
_WHERE: dict[str, str] = {
    # models and their parameters
    "Model": "models",
    "MODELS": "models",
    "SoftRobot3D": "models",
    "PlanarPCC": "models",
    "PCCPendulum": "models",
    "AffinePendulum": "models",
    "ModelParams": "params",
    "Robot3DParams": "params",
    "PlanarParams": "params",
    "PendulumParams": "params",
    "AffinePendulumParams": "params",
    # integration, the sampled plant, the closed loop
    "Integrator": "runtime.integrator",
    "IntegratorSettings": "runtime.integrator",
    "IntegratorState": "runtime.integrator",
    "Plant": "sim.plant",
    "PlantState": "sim.plant",
    "Noise": "sim.plant",
    "Disturbance": "sim.plant",
    "simulate": "sim.closed_loop",
    "ClosedLoopResult": "sim.closed_loop",
    "Metrics": "sim.metrics",
    "metrics": "sim.metrics",
    "loop_stability": "sim.stability",
    "max_stable_step": "sim.stability",
    # controllers and references
    "Controller": "control",
    "ControllerOutput": "control",
    "ControllerState": "control",
    "SlotineLi": "control",
    "PDPlus": "control",
    "ComputedTorque": "control",
    "LQR": "control",
    "Reference": "control",
    "ReferenceChannel": "control",
    "ActuationInverse": "control.actuation",
    # scenarios
    "Scenario": "scenarios.scenario",
    "load_scenario": "scenarios.scenario",
    "available_scenarios": "scenarios.scenario",
    "parse_overrides": "scenarios.scenario",
    # FMUs, SSPs, co-simulation, campaigns
    "FmuSpec": "fmu.spec",
    "default_specs": "fmu.spec",
    "build_fmus": "fmu.build",
    "run_ssp": "cosim.master",
    "CosimResult": "cosim.result",
    "LoopSettings": "cosim.master",
    "LogMessage": "cosim.result",
    "applied_parameters": "cosim.master",
    "open_ssp": "cosim.ssp",
    "run_campaign": "campaign.engine",
    "load_campaign": "campaign.spec",
    # errors
    "SoftFMUError": "errors",
    "ParameterError": "errors",
    "StateError": "errors",
    "BuildError": "errors",
    "NotFoundError": "errors",
    "SSPError": "errors",
    "GenerationError": "errors",
    "FMUError": "errors",
    "FMUCallError": "errors",
    "StoreError": "errors",
    "CampaignLocked": "errors",
}
#: public names that are another name in their module
_ALIAS = {
    "load_scenario": "load",
    "available_scenarios": "available",
    "build_fmus": "build_all",
    "load_campaign": "load",
}

__all__ = [
    "__version__",
    "ActuationInverse",
    "AffinePendulum",
    "AffinePendulumParams",
    "applied_parameters",
    "available_scenarios",
    "build_fmus",
    "BuildError",
    "CampaignLocked",
    "ClosedLoopResult",
    "ComputedTorque",
    "Controller",
    "ControllerOutput",
    "ControllerState",
    "CosimResult",
    "default_specs",
    "Disturbance",
    "FMUCallError",
    "FMUError",
    "FmuSpec",
    "GenerationError",
    "Integrator",
    "IntegratorSettings",
    "IntegratorState",
    "load_campaign",
    "load_scenario",
    "LogMessage",
    "loop_stability",
    "LoopSettings",
    "LQR",
    "max_stable_step",
    "Metrics",
    "metrics",
    "Model",
    "ModelParams",
    "MODELS",
    "Noise",
    "NotFoundError",
    "open_ssp",
    "ParameterError",
    "parse_overrides",
    "PCCPendulum",
    "PDPlus",
    "PendulumParams",
    "PlanarParams",
    "PlanarPCC",
    "Plant",
    "PlantState",
    "Reference",
    "ReferenceChannel",
    "Robot3DParams",
    "run_campaign",
    "run_ssp",
    "Scenario",
    "simulate",
    "SlotineLi",
    "SoftFMUError",
    "SoftRobot3D",
    "SSPError",
    "StoreError",
    "StateError",
]


__getattr__ = lazy_attributes(__name__, globals(), _WHERE, _ALIAS)


def __dir__() -> list[str]:
    return sorted(__all__)


if TYPE_CHECKING:  # the same names for type checkers and editors
    from .campaign.engine import run_campaign
    from .campaign.spec import load as load_campaign
    from .control.actuation import ActuationInverse
    from .control.baselines import LQR, ComputedTorque, PDPlus
    from .control.reference import Reference, ReferenceChannel
    from .control.slotine_li import Controller, ControllerOutput, ControllerState, SlotineLi
    from .cosim.master import LoopSettings, applied_parameters, run_ssp
    from .cosim.result import CosimResult, LogMessage
    from .cosim.ssp import open_ssp
    from .errors import (
        BuildError,
        FMUCallError,
        FMUError,
        GenerationError,
        NotFoundError,
        ParameterError,
        SoftFMUError,
        SSPError,
        StateError,
    )
    from .fmu.build import build_all as build_fmus
    from .fmu.spec import FmuSpec, default_specs
    from .models import MODELS, AffinePendulum, Model, PCCPendulum, PlanarPCC, SoftRobot3D
    from .params import AffinePendulumParams, ModelParams, PendulumParams, PlanarParams, Robot3DParams
    from .runtime.integrator import Integrator, IntegratorSettings, IntegratorState
    from .scenarios.scenario import Scenario, parse_overrides
    from .scenarios.scenario import available as available_scenarios
    from .scenarios.scenario import load as load_scenario
    from .sim.closed_loop import ClosedLoopResult, simulate
    from .sim.metrics import Metrics, metrics
    from .sim.plant import Disturbance, Noise, Plant, PlantState
    from .sim.stability import loop_stability, max_stable_step
