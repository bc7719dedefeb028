"""The public namespace: ``from softfmu import …`` and the error family."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

import softfmu
from softfmu import errors


def test_every_public_name_resolves_and_is_documented() -> None:
    doc = (Path(softfmu.__file__).parents[1] / "docs" / "api.md").read_text()
    for name in softfmu.__all__:
        assert getattr(softfmu, name) is not None, name
        assert f"`{name}`" in doc, f"{name} is not in docs/api.md"
    assert sorted(dir(softfmu)) == sorted(softfmu.__all__)
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        softfmu.nothing  # noqa: B018


def test_importing_the_package_loads_nothing_heavy() -> None:
    heavy = "('casadi', 'fmpy', 'numpy', 'scipy')"
    code = f"import sys, softfmu; print(sorted(m for m in {heavy} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_every_error_is_a_softfmu_error_and_its_builtin() -> None:
    family = {
        errors.ParameterError: ValueError,
        errors.SSPError: ValueError,
        errors.GenerationError: ValueError,
        errors.NotFoundError: KeyError,
        errors.StateError: ArithmeticError,
        errors.BuildError: RuntimeError,
        errors.FMUError: RuntimeError,
        errors.FMUCallError: RuntimeError,
        errors.StoreError: OSError,
        errors.CampaignLocked: RuntimeError,
    }
    classes = [v for v in vars(errors).values() if isinstance(v, type) and issubclass(v, Exception)]
    assert set(classes) == {errors.SoftFMUError, *family}
    for cls, builtin in family.items():
        assert issubclass(cls, errors.SoftFMUError) and issubclass(cls, builtin), cls
        assert getattr(softfmu, cls.__name__) is cls
    e = errors.FMUCallError("plant", "fmi2DoStep", "fatal")
    assert str(e) == "Component 'plant': fmi2DoStep returned fatal." and e.status == "fatal"
    assert str(errors.NotFoundError("There is no x.")) == "There is no x."
