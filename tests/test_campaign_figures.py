"""The campaign report's figures label their axes with units and mark the nominal run's metric
windows (the closed-loop figures' rules, docs/figures.md)."""

from __future__ import annotations

from pathlib import Path

from softfmu.campaign.report import _units, _windows
from softfmu.campaign.spec import load

ROOT = Path(__file__).resolve().parent.parent


def test_units_follow_the_target_plant() -> None:
    u3 = _units(load(ROOT / "campaigns" / "smoke_robot3d.toml"))
    assert u3["rms_e"] == u3["q"] == "rad and m combined" and u3["tau_peak"] == "N·m and N"
    assert u3["param:plant.params.m"] == "kg" and u3["param:plant.disturbance.start"] == "s"
    up = _units(load(ROOT / "campaigns" / "smoke_planar.toml"))
    assert up["rms_e"] == "rad" and up["tau_peak"] == "N·m" and up["pi_hat_max"] == "SI, per product"


def test_windows_are_the_nominal_scenarios() -> None:
    w = _windows(load(ROOT / "campaigns" / "smoke_robot3d.toml"))
    assert w is not None and w["t_dist"] == 50.0 and w["t_transient"] == 20.0
