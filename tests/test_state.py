"""Exact state: a rollback replays the run bit for bit, for the library and for every FMU.

Inputs jump at every step (a jump restarts the integrator's substep from the one saved after
the previous jump), the plants measure with noise (the generator's state is saved), and the
saved state goes both through getFMUstate/setFMUstate and through serialization into a fresh
instance.  The FMU test takes any folder of FMUs built from the specs: the pythonfmu ones
(built per session) and the native twins when they are there.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from softfmu import (
    LQR,
    MODELS,
    ComputedTorque,
    Controller,
    ControllerState,
    Disturbance,
    IntegratorSettings,
    Model,
    Noise,
    PDPlus,
    Plant,
    PlantState,
    SlotineLi,
)

from .conftest import run_host

HOST = Path(__file__).with_name("fmu_host.py")
H, N1, N2 = 1e-3, 5, 7

#: plant parameters of the rollback runs: noise on, the disturbance switched on mid-run
PLANT_PARAMS = {
    "noise_q_std": 0.01,
    "noise_qd_std": 0.02,
    "noise_seed": 11,
    "dist_magnitude": 0.5,
    "dist_start": (N1 + 2) * H,
}
#: the standard deviation of the inputs drawn at every step, by variable group
INPUT_STD = {"tau": 0.2, "f_ext": 0.1}


def _models() -> list[Model]:
    out = []
    for kind, n in (("robot3d", 2), ("planar", 4), ("pendulum_pcc", 1), ("pendulum_affine", 1)):
        cls = MODELS[kind]
        out.append(cls(cls.Params.uniform(n)))  # type: ignore[attr-defined]
    return out


@pytest.fixture(scope="module")
def models() -> list[Model]:
    return _models()


def _json(d: dict[str, Any]) -> dict[str, Any]:
    return json.loads(json.dumps(d))


# -- the library -------------------------------------------------------------------------------
def _plant(model: Model) -> Plant:
    return Plant(
        model,
        None,
        None,
        Noise(0.01, 0.02, 11),
        Disturbance(0.5, (1.0, 0.0, 0.0), (N1 + 2) * H),
        IntegratorSettings(rtol=1e-7),
    )


def _run_plant(p: Plant, taus: np.ndarray, k0: int) -> np.ndarray:
    rows = []
    for k in range(k0, k0 + N2):
        p.t = k * H
        p.step(H, taus[k])
        rows.append(np.r_[p.y, p.x])
    return np.array(rows)


def test_plant_rollback_is_exact(models: list[Model]) -> None:
    rng = np.random.default_rng(4)
    for model in models:
        taus = rng.normal(0, 0.2, (N1 + N2, model.nu))
        plant = _plant(model)
        for k in range(N1):
            plant.t = k * H
            plant.step(H, taus[k])
        saved = plant.get_state()
        blob = json.dumps(saved.to_dict())
        first = _run_plant(plant, taus, N1)
        plant.set_state(saved)
        again = _run_plant(plant, taus, N1)
        loaded = PlantState.from_dict(json.loads(blob))
        assert loaded == saved
        fresh = _plant(model)
        fresh.set_state(loaded)
        restored = _run_plant(fresh, taus, N1)
        assert np.array_equal(first, again), model.KIND
        assert np.array_equal(first, restored), model.KIND
        assert saved.integrator.h_jump is not None and saved.integrator.u_prev is not None


def _controller(model: Model, which: int) -> Controller:
    return (
        lambda: SlotineLi(model, 2.0, 0.5, 0.3),
        lambda: PDPlus(model, 2.0, 0.5),
        lambda: ComputedTorque(model, 4.0, 2.0),
        lambda: LQR(model, H),
    )[which]()


def _run_controller(c: Controller, signals: np.ndarray, k0: int) -> np.ndarray:
    return np.array([c.step(*signals[k], H).tau for k in range(k0, k0 + N2)])


def test_controller_rollback_is_exact(models: list[Model]) -> None:
    rng = np.random.default_rng(5)
    for model in models[:3]:  # the affine pendulum (nq = 2, nu = 1) is a plant only
        signals = rng.normal(0, 0.1, (N1 + N2, 5, model.nq))
        for which in range(4):
            c = _controller(model, which)
            for k in range(N1):
                c.step(*signals[k], H)
            saved = c.get_state()
            blob = json.dumps(saved.to_dict())
            first = _run_controller(c, signals, N1)
            c.set_state(saved)
            again = _run_controller(c, signals, N1)
            fresh = _controller(model, which)
            fresh.set_state(ControllerState.from_dict(json.loads(blob)))
            restored = _run_controller(fresh, signals, N1)
            name = f"{type(c).__name__} {model.KIND}"
            assert np.array_equal(first, again), name
            assert np.array_equal(first, restored), name
            if which == 0:
                assert saved.z != c.get_state().z, name  # π̂ did adapt


# -- the FMUs ----------------------------------------------------------------------------------
def _state_job(path: Path, rng: np.random.Generator) -> dict[str, Any]:
    """getFMUstate after N1 steps, N2 more, restore, again; inputs drawn for every Real input."""
    from fmpy import read_model_description

    md = read_model_description(str(path))
    variables = {v.name: v for v in md.modelVariables}
    inputs = [
        {
            v.name: float(rng.normal(0, INPUT_STD.get(v.name.partition("[")[0], 0.1)))
            for v in md.modelVariables
            if v.causality == "input" and v.type == "Real"
        }
        for _ in range(N1 + N2)
    ]
    params = {k: v for k, v in PLANT_PARAMS.items() if k in variables}
    return {"task": "state", "fmu": str(path), "params": params, "h": H, "n1": N1, "n2": N2, "inputs": inputs}


def _rollback_failures(paths: list[Path], tmp_path: Path) -> list[str]:
    rng = np.random.default_rng(9)
    jobs = [_state_job(p, rng) for p in paths]
    results = run_host(HOST, {"task": "states", "jobs": jobs}, tmp_path, 900)["results"]
    bad = []
    for path, r in zip(paths, results, strict=True):
        first = np.array(r["first"])
        for how in ("again", "restored"):
            other = np.array(r[how])
            if not np.array_equal(first, other):
                bad.append(f"{path.stem} ({how}): differs by {np.abs(first - other).max():.3g}")
        if path.stem.startswith("Plant") and not np.abs(first[-1] - first[0]).max() > 0:
            bad.append(f"{path.stem}: the outputs do not move")
    return bad


def _stateful(paths: list[Path]) -> list[Path]:
    """The plants and controllers (references have no state beyond the time)."""
    return sorted(p for p in paths if not p.stem.startswith("Reference"))


@pytest.mark.parametrize("kind", ["pythonfmu", "native"])
def test_fmu_rollback_is_exact(kind: str, request: pytest.FixtureRequest, tmp_path: Path) -> None:
    """Both kinds, from the tests' builds (the native ones were read from fmus/native, which a
    clean clone has not built: that half skipped in CI)."""
    built = request.getfixturevalue("fmus" if kind == "pythonfmu" else "native_fmus")
    paths = _stateful(list(built.values()))
    assert len(paths) >= 4
    assert _rollback_failures(paths, tmp_path) == []
