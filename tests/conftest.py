from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from softfmu.fmu.build import build_all
from softfmu.fmu.spec import FmuSpec, default_specs, plant_spec
from softfmu.models import SoftRobot3D
from softfmu.params import Robot3DParams


@pytest.fixture(scope="session")
def rng_seed() -> int:
    return 20261213


def random_params(n: int, rng: np.random.Generator, inertia: bool = True) -> Robot3DParams:
    return Robot3DParams(
        m=rng.uniform(0.5, 2.0, n),
        L0=rng.uniform(0.5, 1.5, n),
        k=rng.uniform(0.5, 2.0, 3 * n),
        beta=rng.uniform(0.05, 0.2, 3 * n),
        inertia=rng.uniform(0.02, 0.2, n) if inertia else np.zeros(n),
        g=rng.normal(size=3) * 5,
    )


_MODELS: dict[tuple[int, str], SoftRobot3D] = {}


def robot(n: int, backend: str = "casadi", params: Robot3DParams | None = None) -> SoftRobot3D:
    key = (n, backend)
    if key not in _MODELS:
        _MODELS[key] = SoftRobot3D(Robot3DParams.uniform(n), backend=backend)  # type: ignore[arg-type]
    base = _MODELS[key]
    return base if params is None else base.with_params(params)  # type: ignore[return-value]


# -- FMUs, built once per session (tests/test_fmus.py, tests/test_cosim.py) --------------------
@pytest.fixture(scope="session")
def specs() -> dict[str, FmuSpec]:
    out = {s.identifier: s for s in default_specs()}
    extra = plant_spec("robot3d", 2)  # another n: two plant variants of one model in one process
    out[extra.identifier] = extra
    return out


@pytest.fixture(scope="session")
def fmus(tmp_path_factory: pytest.TempPathFactory, specs: dict[str, FmuSpec]) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("fmus")
    paths = build_all(out, specs.values(), log=False)
    return {p.stem: p for p in paths}
