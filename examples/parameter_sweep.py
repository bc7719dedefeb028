"""Tracking error against the plant's mass error: scenario 2's SSP run over a grid of pendulum
masses with softfmu's master (`run_ssp`, the FMUs of ssp/pendulum_pcc.ssp), one plot.

The Slotine–Li controller is not told the mass: it adapts π̂ (m L0², m |g| L0, k, β, m D²).
A heavier or lighter plant changes how far the estimate must travel, not the law.

    python examples/parameter_sweep.py [STOP_TIME]   # default 60 s; writes out/parameter_sweep.png
"""

import os
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from softfmu.cosim import run_ssp  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
SSP = Path(os.environ.get("SOFTFMU_SSP_DIR", ROOT / "ssp")) / "pendulum_pcc.ssp"
NOMINAL_MASS = 1.0  # kg: the scenario's pendulum mass (plant parameter m[1])
MASS_ERRORS = np.array([-0.5, -0.25, 0.0, 0.25, 0.5, 1.0])  # (m − m_nominal) / m_nominal


def sweep(stop_time: float) -> list[tuple[float, float, float]]:
    """(mass error, RMS tracking error over the second half, final |π̂|) per grid point."""
    out = []
    for err in MASS_ERRORS:
        res = run_ssp(SSP, stop_time=stop_time, overrides={"plant.m[1]": NOMINAL_MASS * (1 + err)}, log=None)
        if res.status != "ok":
            raise RuntimeError(f"mass error {err:+.2f}: {res.status} ({res.message})")
        e = res["controller.e[1]"][res.t >= stop_time / 2]
        pi = np.array([res[n][-1] for n in res.names if n.startswith("controller.pi_hat[")])
        out.append((float(err), float(np.sqrt(np.mean(e**2))), float(np.linalg.norm(pi))))
    return out


def plot(rows: list[tuple[float, float, float]], path: Path) -> Path:
    err, rms, _ = np.array(rows).T
    fig, ax = plt.subplots(figsize=(5, 3.5), layout="constrained")
    ax.plot(100 * err, rms, "o-")
    ax.set_xlabel("plant mass error [%]")
    ax.set_ylabel("RMS tracking error, second half [rad]")
    ax.set_title("Slotine–Li on the soft pendulum (scenario 2)")
    ax.grid(True, alpha=0.3)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


if __name__ == "__main__":
    stop = float(sys.argv[1]) if len(sys.argv) > 1 else float(os.environ.get("SOFTFMU_EXAMPLE_STOP", 60.0))
    rows = sweep(stop)
    for err, rms, pi in rows:
        print(f"mass error {100 * err:+5.0f} %: RMS e = {rms:.3e} rad, |π̂| = {pi:.3f}")
    print("wrote", plot(rows, Path(os.environ.get("SOFTFMU_EXAMPLE_OUT", "out")) / "parameter_sweep.png"))
