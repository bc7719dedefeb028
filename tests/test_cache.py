"""``softfmu cache``: the kernel cache's size by code version, and pruning the other versions'
entries (softfmu.runtime.cacheinfo), on a cache of made-up entries."""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest

from softfmu.cli import main
from softfmu.runtime.cacheinfo import current_tags


@pytest.fixture
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A cache with this code's entries (a kernel set, a loop, the runtime library), three of
    other versions (one of them 10 days old) and the tests' folder."""
    kernels, loop, runtime = current_tags()
    root = tmp_path / "cache"
    sizes = {
        f"robot3d-n4-{kernels}": 3000,
        f"loop-planar4-planar4-{kernels}-{loop}": 2000,
        f"driver-{runtime}": 1000,
        "robot3d-n4-0123456789abcdef": 5_000_000,
        f"loop-planar4-planar4-{kernels}-00000000": 4000,  # this kernel hash, another loop file
        "driver-0123456789abcdef": 700,
        "tests": 900,
    }
    for name, size in sizes.items():
        (root / name).mkdir(parents=True)
        (root / name / "f.so").write_bytes(b"\0" * size)
        (root / f"{name}.lock").touch()
    ten_days = time.time() - 10 * 86400
    for f in (root / "driver-0123456789abcdef", root / "driver-0123456789abcdef" / "f.so"):
        os.utime(f, (ten_days, ten_days))
    monkeypatch.setenv("SOFTFMU_CACHE", str(root))
    return root


def test_the_cache_is_told_by_code_version(cache: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["cache"]) == 0
    out = capsys.readouterr().out
    assert f"{cache}: 7 entries, 5 MB" in out
    assert "built by this code version: 3, 6 kB" in out
    assert "of other code versions: 3, 5 MB" in out and "softfmu cache --prune removes them" in out
    assert "the tests' builds (tests/, pruned by the tests): 1 kB" in out


def test_prune_removes_only_other_versions_and_older_than_keeps_the_recent(
    cache: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    kernels, loop, runtime = current_tags()
    assert main(["cache", "--prune", "--older-than", "5"]) == 0
    assert "removed the entries of other code versions: 1, 1 kB" in capsys.readouterr().out
    assert not (cache / "driver-0123456789abcdef").exists()
    assert not (cache / "driver-0123456789abcdef.lock").exists()
    assert (cache / "robot3d-n4-0123456789abcdef").exists()  # 10 days is older, today is not
    assert main(["cache", "--prune"]) == 0
    assert "removed the entries of other code versions: 2, 5 MB" in capsys.readouterr().out
    left = sorted(p.name for p in cache.iterdir() if p.is_dir())
    assert left == sorted(
        [f"driver-{runtime}", f"loop-planar4-planar4-{kernels}-{loop}", f"robot3d-n4-{kernels}", "tests"]
    )
    assert main(["cache", "--clear"]) == 0
    assert "removed every entry: 4" in capsys.readouterr().out
    assert list(cache.iterdir()) == []


def test_a_negative_age_is_refused_by_name(cache: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["cache", "--prune", "--older-than", "-1"]) == 1
    assert capsys.readouterr().err == "softfmu: error: --older-than must be a number of days ≥ 0, got -1.\n"
    assert (cache / "driver-0123456789abcdef").exists()
    assert main(["cache", "--older-than", "5"]) == 1  # without --prune it would do nothing
    assert "--older-than applies to --prune: give both" in capsys.readouterr().err
    assert main(["cache", "--largest", "-2"]) == 1
    assert capsys.readouterr().err == "softfmu: error: --largest must be a whole number ≥ 0, got -2.\n"
