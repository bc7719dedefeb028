"""Scenario 2 (the soft inverted pendulum) with plain fmpy: three FMUs connected by hand.

No softfmu import: only fmpy and the files `softfmu build` wrote (the FMUs in fmus/ and the
scenario's parameter values in ssp/<system>/resources/*_nominal.ssv).  The exchange is the one
of `softfmu run`, libcosim and ECOS, so the result equals `softfmu run ssp/pendulum_pcc.ssp`
to the last bit (tests/test_examples.py checks it for both plants):

* Jacobi: every FMU steps from the same outputs, then all outputs are passed on;
* communication points t_k = k h from an integer counter (no accumulated rounding);
* the outputs after initialization are exchanged before the first step.

    python examples/fmpy_master.py [STOP_TIME]      # default 200 s (the scenario's), e.g. 2
"""

import os
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

ROOT = Path(__file__).resolve().parent.parent

# the plant: swap the constant-curvature pendulum for the affine-curvature one with this line
PLANT = "pendulum_pcc"  # or "pendulum_affine"

FMU_DIR = Path(os.environ.get("SOFTFMU_FMU_DIR", ROOT / "fmus"))  # what `softfmu build` wrote
SYSTEM = Path(os.environ.get("SOFTFMU_SSP_DIR", ROOT / "ssp")) / PLANT  # the scenario's values
FMUS = {  # component name -> FMU (the controller's model is the PCC pendulum in both systems)
    "controller": FMU_DIR / "SlotineLi_pendulum_pcc_text.fmu",
    "plant": FMU_DIR / f"Plant_{PLANT}.fmu",
    "reference": FMU_DIR / "Reference_pendulum_pcc.fmu",
}
# (from component, output) -> (to component, input); the pendulum has one coordinate
CONNECTIONS = [
    (("controller", "tau[1]"), ("plant", "tau[1]")),
    (("reference", "f_ext[1]"), ("plant", "f_ext[1]")),  # zero force: every input is driven
    (("reference", "f_ext[2]"), ("plant", "f_ext[2]")),
    (("plant", "q[1]"), ("controller", "q[1]")),  # measured θ0 (with noise)
    (("plant", "qd[1]"), ("controller", "qd[1]")),
    (("reference", "q_d[1]"), ("controller", "q_d[1]")),
    (("reference", "qd_d[1]"), ("controller", "qd_d[1]")),
    (("reference", "qdd_d[1]"), ("controller", "qdd_d[1]")),
]
H = 0.02  # communication step [s], the scenario's


def parameters(ssv: Path) -> dict[str, tuple[str, float]]:
    """name -> (type, value) from an SSP parameter set (.ssv)."""
    out = {}
    for p in ET.parse(ssv).getroot().iter("{http://ssp-standard.org/SSP1/SystemStructureParameterValues}Parameter"):
        value = p[0]
        kind = value.tag.split("}")[1]  # Real or Integer
        out[p.get("name")] = (kind, float(value.get("value")))
    return out


def run(stop_time: float = 200.0) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Run the system; returns the times and every output ("plant.q_true[1]": values)."""
    fmus, vrs, outputs = {}, {}, {}
    for name, path in FMUS.items():
        md = read_model_description(path)
        vrs[name] = {v.name: v.valueReference for v in md.modelVariables}
        outputs[name] = [v.name for v in md.modelVariables if v.causality == "output"]
        fmu = FMU2Slave(
            guid=md.guid,
            unzipDirectory=extract(path),
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        fmu.instantiate(loggingOn=True)  # pythonfmu FMUs report errors only through the logger
        fmu.setupExperiment(startTime=0.0, stopTime=stop_time)
        for pname, (kind, value) in parameters(SYSTEM / "resources" / f"{name}_nominal.ssv").items():
            vr = [vrs[name][pname]]
            fmu.setReal(vr, [value]) if kind == "Real" else fmu.setInteger(vr, [int(value)])
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        fmus[name] = fmu

    def exchange() -> dict[str, list[float]]:
        out = {c: fmus[c].getReal([vrs[c][v] for v in outputs[c]]) for c in fmus}  # all outputs first
        for (src, o), (dst, i) in CONNECTIONS:
            fmus[dst].setReal([vrs[dst][i]], [out[src][outputs[src].index(o)]])
        return out

    n = int(round(stop_time / H))
    rows = [exchange()]  # the outputs at t = 0
    for k in range(n):
        t = k * H
        for fmu in fmus.values():  # Jacobi: every FMU steps from the inputs of t_k
            fmu.doStep(currentCommunicationPoint=t, communicationStepSize=H)  # raises if it fails
        rows.append(exchange())
    for fmu in fmus.values():
        fmu.terminate()
        fmu.freeInstance()
    t = H * np.arange(n + 1)
    return t, {f"{c}.{v}": np.array([r[c][j] for r in rows]) for c in fmus for j, v in enumerate(outputs[c])}


if __name__ == "__main__":
    stop = float(sys.argv[1]) if len(sys.argv) > 1 else float(os.environ.get("SOFTFMU_EXAMPLE_STOP", 200.0))
    t, y = run(stop)
    e = y["controller.e[1]"]
    print(f"{PLANT}: {len(t) - 1} steps of {H} s; θ0(end) = {y['plant.q_true[1]'][-1]:.6f} rad, "
          f"|e| max over the last quarter = {np.abs(e[3 * len(e) // 4:]).max():.3e} rad")
