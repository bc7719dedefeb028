"""From a campaign to its runs: nominal values, each run's sampled values and its task.

A run's values depend only on the campaign seed, the run index and the key
(:meth:`CampaignSpec.rng`), so any run can be made again alone, in any order, on any worker.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ParameterError
from .spec import CampaignSpec

#: the run index of the nominal run: the target with the fixed overrides only
NOMINAL = -1


def _get_dotted(data: dict[str, Any], key: str) -> Any:
    node: Any = data
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return node


class ScenarioPlan:
    """Runs of a scenario target: each run is the scenario with dotted overrides."""

    def __init__(self, spec: CampaignSpec) -> None:
        from ..scenarios import load

        self.spec = spec
        t = spec.target
        assert t.scenario is not None
        self.scenario_name = t.scenario
        self.variants = list(t.variants)
        self.fixed = self._fixed_overrides()
        self.nominal_scenario = load(t.scenario, self.variants)  # what the controller was designed for
        self.base = load(t.scenario, self.variants, self.fixed)  # every run before sampling
        self.base.plant_params()  # fail early on a bad base
        self.base.controller()
        self._ctrl_fields = {f.name for f in self.base.model_class("controller").Params.FIELDS}

    def _fixed_overrides(self) -> dict[str, Any]:
        s, t = self.spec, self.spec.target
        out: dict[str, Any] = {}
        if t.stop_time is not None:
            out["experiment.stop"] = t.stop_time
        if t.step_size is not None:
            out["experiment.step"] = t.step_size
        if t.algorithm != "jacobi":
            out["experiment.scheme"] = t.algorithm
        for k in ("t_transient", "t_recover"):
            if k in s.windows:
                out[f"experiment.{k}"] = s.windows[k]
        out.update(s.overrides)
        return out

    def nominal(self, key: str) -> Any:
        """The base value of a key: ``plant.params.*`` and ``controller.nominal.*`` broadcast
        to one value per segment or coordinate; other keys as the scenario file has them."""
        parts = key.split(".")
        if len(parts) == 3 and parts[:2] == ["plant", "params"]:
            params = self.base.plant_params()
            if hasattr(params, parts[2]):
                return np.asarray(getattr(params, parts[2]), dtype=float).tolist()
        if len(parts) == 3 and parts[:2] == ["controller", "nominal"]:
            params = self.base.controller_params()
            if hasattr(params, parts[2]):
                return np.asarray(getattr(params, parts[2]), dtype=float).tolist()
        return _get_dotted(self.base.data, key)

    def values(self, run_index: int) -> dict[str, Any]:
        """The varied keys' values of run ``run_index`` (none for the nominal run)."""
        s = self.spec
        if run_index == NOMINAL:
            return {}
        grid = s.grid_point(run_index)
        out = {}
        for d in s.parameters:
            nom = self.nominal(d.key) if d.relative or d.per_element else None
            if d.relative and nom is None:
                raise ParameterError(
                    f"Campaign: parameter {d.key!r} is relative but the scenario has no value for it."
                )
            out[d.key] = d.sample(s.rng(run_index, d.key), nom, run_index, grid.get(d.key))
        return out

    def overrides(self, values: dict[str, Any]) -> dict[str, Any]:
        """All dotted overrides of a run: fixed ones, the sampled values, and (keep_nominal_model)
        the controller's model table pinned at the nominal plant values for every plant
        parameter the campaign changes, so that the controller does not learn the change."""
        over = {**self.fixed, **values}
        if self.spec.target.keep_nominal_model:
            changed = {
                k.split(".")[2]
                for k in over
                if k.startswith("plant.params.")
                and k.count(".") == 2
                and k.split(".")[2] in self._ctrl_fields
            }
            nominal_keys = [k for k in over if k.startswith("controller.nominal.")]
            if changed or nominal_keys:
                table = dict(self.nominal_scenario.data.get("controller", {}).get("nominal", {}))
                plant = self.nominal_scenario.data["plant"].get("params", {})
                for f in sorted(changed):
                    table.setdefault(f, plant[f])
                for k in nominal_keys:
                    table[k.split(".", 2)[2]] = over.pop(k)
                over.pop("controller.nominal", None)
                over = {"controller.nominal": table, **over}
        return over

    def task(self, run_index: int) -> dict[str, Any]:
        values = self.values(run_index)
        t = self.spec.target
        return {
            "index": run_index,
            "backend": t.backend,
            "scenario": self.scenario_name,
            "variants": self.variants,
            "overrides": _plain(self.overrides(values)),
            "params": _plain(values),
            "timeout": t.timeout,
            "max_samples": self.spec.max_samples,
            "signals": list(self.spec.signals) if self.spec.signals is not None else None,
        }

    def prepare(self, folder: Path) -> str | None:
        """The FMU back-end's system (the base scenario's FMUs), written once per campaign
        folder: a resumed campaign keeps running the FMUs it started with."""
        backend = self.spec.target.backend
        if backend not in ("fmu", "native"):
            return None
        from .system import FMUS_JSON, write_system

        system = folder / ("system" if backend == "fmu" else "system-native")
        if not (system / FMUS_JSON).is_file():
            write_system(self.scenario_name, self.variants, system, native=backend == "native")
        return str(system.resolve())


def _plain(v: Any) -> Any:
    """JSON/pickle-friendly builtins (numpy scalars and arrays → float, int, list)."""
    if isinstance(v, dict):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_plain(x) for x in v]
    if isinstance(v, np.ndarray):
        return _plain(v.tolist())
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.floating):
        return float(v)
    if isinstance(v, float) and math.isnan(v):
        return v
    return v


def plan(spec: CampaignSpec) -> ScenarioPlan:
    if spec.target.scenario is not None:
        return ScenarioPlan(spec)
    from .ssp import SspPlan

    return SspPlan(spec)  # type: ignore[return-value]
