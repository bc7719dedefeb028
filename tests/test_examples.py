"""examples/: every script, the notebook and the custom scenario run (short stop times), and
the plain-fmpy master equals `softfmu run` of the same system for both pendulum plants.

The examples read the FMUs and SSPs from ``SOFTFMU_FMU_DIR`` / ``SOFTFMU_SSP_DIR`` (default:
the repository's fmus/ and ssp/); here they get the session's builds.  Each test prints the
example's wall time (docs/examples.md quotes them).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from .conftest import run_host

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"
COSIM_HOST = Path(__file__).with_name("cosim_host.py")


def example_env(fmus: dict[str, Path], ssps: Path, out: Path, stop: float) -> dict[str, str]:
    env = dict(os.environ)
    env.update(
        SOFTFMU_FMU_DIR=str(next(iter(fmus.values())).parent),
        SOFTFMU_SSP_DIR=str(ssps),
        SOFTFMU_EXAMPLE_OUT=str(out),
        SOFTFMU_EXAMPLE_STOP=repr(stop),
        MPLBACKEND="Agg",
    )
    return env


@pytest.mark.parametrize("plant", ["pendulum_pcc", "pendulum_affine"])
def test_fmpy_master_equals_softfmu_run(
    plant: str, fmus: dict[str, Path], ssps: Path, tmp_path: Path
) -> None:
    """The example with its PLANT line changed: every output at every step equal to the
    softfmu master's run of ssp/<plant>.ssp (the same exchange, so bit for bit)."""
    env = example_env(fmus, ssps, tmp_path, 2.0)
    job = {
        "task": "fmpy_example",
        "example": str(EXAMPLES / "fmpy_master.py"),
        "plant": plant,
        "ssp": str(ssps / f"{plant}.ssp"),
        "stop_time": 2.0,
    }
    r = run_host(COSIM_HOST, job, tmp_path, 600, env)
    assert r["plant_fmu"].endswith(f"Plant_{plant}.fmu")
    assert r["same_t"] and r["n_common"] == r["n_master"] > 0, r
    assert r["max_diff"] == 0.0, r


def _run(args: list[str], env: dict[str, str], label: str = "", timeout: float = 900) -> tuple[str, float]:
    t0 = time.perf_counter()
    proc = subprocess.run(args, capture_output=True, encoding="utf-8", env=env, cwd=ROOT, timeout=timeout)
    wall = time.perf_counter() - t0
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    print(f"{label or Path(args[1]).name}: {wall:.1f} s")
    return proc.stdout, wall


@pytest.mark.parametrize(
    "script, stop", [("fmpy_master.py", 1.0), ("parameter_sweep.py", 1.0), ("libcosim_run.py", 1.0)]
)
def test_example_scripts_run(
    script: str, stop: float, fmus: dict[str, Path], ssps: Path, tmp_path: Path
) -> None:
    env = example_env(fmus, ssps, tmp_path, stop)
    out, _ = _run([sys.executable, str(EXAMPLES / script)], env)
    assert out.strip()
    if script == "parameter_sweep.py":
        assert (tmp_path / "parameter_sweep.png").stat().st_size > 1000
        assert out.count("mass error") == 6


@pytest.mark.parametrize("extra", [[], pytest.param(["--variant", "stiff"], marks=pytest.mark.integration)])
def test_custom_scenario_runs(extra: list[str], tmp_path: Path) -> None:
    """The command in examples/custom_scenario.toml (short), and its variant (integration tier)."""
    exe = str(Path(sys.executable).with_name("softfmu"))
    toml = str(EXAMPLES / "custom_scenario.toml")
    env = dict(os.environ, MPLBACKEND="Agg")
    out = tmp_path / ("base" if not extra else "stiff")
    _run(
        [
            exe,
            "scenario",
            "run",
            toml,
            *extra,
            "--set",
            "experiment.stop=1",
            "--out",
            str(out),
            "--quiet",
        ],
        env,
        "custom_scenario.toml " + " ".join(extra),
    )
    (found,) = out.glob("custom_scenario*_summary.json")
    metrics = json.loads(found.read_text(encoding="utf-8"))
    assert metrics["status"] == "ok" and metrics["t_end"] == 1.0, metrics


def test_notebook_is_valid_and_stripped() -> None:
    """The committed examples/notebook.ipynb is a valid notebook and carries no outputs."""
    nbformat = pytest.importorskip("nbformat")
    nb = nbformat.read(EXAMPLES / "notebook.ipynb", as_version=4)
    nbformat.validate(nb)
    for cell in nb.cells:
        if cell.cell_type == "code":
            assert cell.outputs == [] and cell.execution_count is None, "strip the notebook's outputs"


@pytest.mark.integration  # a Jupyter kernel running scenario 3, its figures and its animation
def test_notebook_executes(tmp_path: Path) -> None:
    """examples/notebook.ipynb runs top to bottom (nbclient, a short stop)."""
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    nb = nbformat.read(EXAMPLES / "notebook.ipynb", as_version=4)
    os.environ.setdefault("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    old = os.environ.get("SOFTFMU_EXAMPLE_STOP")
    os.environ["SOFTFMU_EXAMPLE_STOP"] = "2"
    t0 = time.perf_counter()
    try:
        nbclient.NotebookClient(
            nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
        ).execute()
    finally:
        if old is None:
            del os.environ["SOFTFMU_EXAMPLE_STOP"]
        else:
            os.environ["SOFTFMU_EXAMPLE_STOP"] = old
    print(f"notebook.ipynb: {time.perf_counter() - t0:.1f} s")
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    assert any("image/png" in o.get("data", {}) for o in outputs)  # the figures
    assert any("text/html" in o.get("data", {}) for o in outputs)  # the animation
