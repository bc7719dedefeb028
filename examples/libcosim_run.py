"""Scenario 2's SSP in libcosim (the Open Simulation Platform's engine) from Python, libcosimpy.

libcosim reads the SSP as it is: the components, connections, the parameter set of each
component's first binding (`nominal`) and the step from the `osp:FixedStepAlgorithm`
annotation.  Its Jacobi exchange is the softfmu master's, so the plant's trajectory equals
`softfmu run ssp/pendulum_pcc.ssp` (tests/test_cosim.py checks it to 1e-15).

A C or C++ host (libcosim's C API, cosim's command line, ECOS's, fmuCheck, OMSimulator) runs
these pythonfmu FMUs only with the Python environment made visible: the FMUs' binary starts
an embedded interpreter but does not link libpython.  In that shell first run

    eval "$(softfmu env)"     # LD_PRELOAD=<libpython>, PATH, PYTHONHOME, PYTHONPATH

A Python host (this script) needs nothing of that: libpython is already loaded.

    python examples/libcosim_run.py [STOP_TIME]      # default 20 s
"""

import os
import sys
from pathlib import Path

from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimObserver import CosimObserver

ROOT = Path(__file__).resolve().parent.parent
SSP = Path(os.environ.get("SOFTFMU_SSP_DIR", ROOT / "ssp")) / "pendulum_pcc.ssp"
H = 0.02  # s, the scenario's step (libcosim counts time in integer nanoseconds)


def run(stop_time: float) -> list[tuple[float, float, float]]:
    """(t, θ0 of the plant, τ of the controller) after every step."""
    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_ssp_file(str(SSP), step_size=int(round(H * 1e9)))
    index = {s.name.decode(): s.index for s in ex.slave_infos()}
    refs = {c: {v.name.decode(): v.reference for v in ex.slave_variables(i)} for c, i in index.items()}
    observer = CosimObserver.create_last_value()
    ex.add_observer(observer)
    rows = []
    for _ in range(int(round(stop_time / H))):
        if not ex.step(1):  # libcosim initializes the FMUs inside the first step
            raise RuntimeError("libcosim step failed")
        theta = observer.last_real_values(index["plant"], [refs["plant"]["q_true[1]"]])[0]
        tau = observer.last_real_values(index["controller"], [refs["controller"]["tau[1]"]])[0]
        rows.append((ex.status().current_time * 1e-9, theta, tau))
    return rows


if __name__ == "__main__":
    stop = float(sys.argv[1]) if len(sys.argv) > 1 else float(os.environ.get("SOFTFMU_EXAMPLE_STOP", 20.0))
    rows = run(stop)
    t, theta, tau = rows[-1]
    print(f"libcosim: {len(rows)} steps of {H} s; at t = {t:g} s θ0 = {theta:.6f} rad, τ = {tau:.6f} N·m")
