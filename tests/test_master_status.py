"""The master's FMI status path, against a hand-written C FMU that fails when told to.

``tests/data/status_fmu.c`` logs every FMI call to a file and returns a chosen status from a
chosen call; the FMU goes through fmpy's ``FMU2Slave`` as every FMU does, so the test sees
exactly which calls the master makes after a failure.
"""

from __future__ import annotations

import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest

from softfmu import FMUCallError, SoftFMUError, run_ssp

SOURCE = Path(__file__).with_name("data") / "status_fmu.c"
GUID = "{6b1f0a52-8d7e-4a8c-9b1e-5d1c3f0e7a21}"

MODEL_DESCRIPTION = f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="StatusFmu" guid="{GUID}" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="StatusFmu" canGetAndSetFMUstate="false"/>
  <DefaultExperiment startTime="0" stopTime="0.005" stepSize="0.001"/>
  <ModelVariables>
    <ScalarVariable name="y" valueReference="0" causality="output" variability="continuous">
      <Real/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="1"/></Outputs>
  </ModelStructure>
</fmiModelDescription>
"""

SSD = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
    xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations" version="1.0" name="status">
  <ssd:System name="status">
    <ssd:Elements>
      <ssd:Component name="probe" source="StatusFmu.fmu" type="application/x-fmu-sharedlibrary">
        <ssd:Connectors>
          <ssd:Connector name="y" kind="output"><ssc:Real/></ssd:Connector>
        </ssd:Connectors>
      </ssd:Component>
    </ssd:Elements>
  </ssd:System>
  <ssd:DefaultExperiment startTime="0.0" stopTime="0.005">
    <ssd:Annotations>
      <ssc:Annotation type="com.opensimulationplatform">
        <osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="0.001"/></osp:Algorithm>
      </ssc:Annotation>
    </ssd:Annotations>
  </ssd:DefaultExperiment>
</ssd:SystemStructureDescription>
"""


@pytest.fixture(scope="module")
def system(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The SSD of one StatusFmu component (compiled here, warnings are errors)."""
    if shutil.which("gcc") is None:
        pytest.skip("gcc is not installed")
    d = tmp_path_factory.mktemp("status_fmu")
    lib = d / "StatusFmu.so"
    subprocess.run(
        [
            "gcc",
            "-Wall",
            "-Wextra",
            "-Werror",
            "-shared",
            "-fPIC",
            "-fvisibility=hidden",
            "-o",
            str(lib),
            str(SOURCE),
        ],
        check=True,
    )
    with zipfile.ZipFile(d / "StatusFmu.fmu", "w") as z:
        z.writestr("modelDescription.xml", MODEL_DESCRIPTION)
        z.write(lib, "binaries/linux64/StatusFmu.so")
    (d / "SystemStructure.ssd").write_text(SSD)
    return d / "SystemStructure.ssd"


def _calls(
    system: Path,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    algorithm: str,
    function: str,
    at: int,
    status: int,
) -> tuple[list[str], Exception | None]:
    log = tmp_path / f"calls_{algorithm}_{function}_{at}_{status}.txt"
    monkeypatch.setenv("STATUS_FMU_LOG", str(log))
    monkeypatch.setenv("STATUS_FMU_FUNCTION", function)
    monkeypatch.setenv("STATUS_FMU_AT", str(at))
    monkeypatch.setenv("STATUS_FMU_STATUS", str(status))
    error: Exception | None = None
    try:
        run_ssp(system, algorithm=algorithm, log=None)
    except SoftFMUError as exc:
        error = exc
    return log.read_text().split(), error


def test_a_clean_run_terminates_and_frees(
    system: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls, error = _calls(system, tmp_path, monkeypatch, "jacobi", "none", 1, 0)
    assert error is None
    assert calls.count("fmi2DoStep") == 5 and calls[-2:] == ["fmi2Terminate", "fmi2FreeInstance"]


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
@pytest.mark.parametrize(("function", "at"), [("fmi2GetReal", 1), ("fmi2GetReal", 3), ("fmi2DoStep", 2)])
def test_a_fatal_instance_is_never_called_again(
    system: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, algorithm: str, function: str, at: int
) -> None:
    calls, error = _calls(system, tmp_path, monkeypatch, algorithm, function, at, 4)
    assert isinstance(error, FMUCallError)
    assert (error.component, error.function, error.status) == ("probe", function, "fatal")
    assert "'probe'" in str(error) and function in str(error) and "fatal" in str(error)
    fatal = [i for i, c in enumerate(calls) if c == function][at - 1]
    assert calls[fatal + 1 :] == [], calls  # not terminated, not freed: never called again


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_an_error_status_stops_the_run_and_frees(
    system: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, algorithm: str
) -> None:
    calls, error = _calls(system, tmp_path, monkeypatch, algorithm, "fmi2GetReal", 3, 3)
    assert isinstance(error, FMUCallError) and (error.function, error.status) == ("fmi2GetReal", "error")
    failed = [i for i, c in enumerate(calls) if c == "fmi2GetReal"][2]
    # FMI 2.0: after fmi2Error only fmi2FreeInstance (or Reset, SetFMUstate) is allowed
    assert calls[failed + 1 :] == ["fmi2FreeInstance"] and calls.count("fmi2DoStep") == 2
