"""Scenario 3 on n segments (softfmu.scenarios.segments, ``softfmu build --segments N``): its
rules reproduce the 4-segment file, K_d keeps the loop's spectral radius, and (integration
tier: it compiles the n = 16 kernels) the SSP through the FMUs of both kinds equals the
library's closed loop."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from softfmu.cli import main
from softfmu.scenarios import load
from softfmu.scenarios.segments import damping_gains, robot3d_segments

from .test_cosim import master, max_rel_error


def test_four_segments_reproduce_the_scenario_file() -> None:
    """The rules give the file's e0 and reference exactly and its K_d to its two digits (5 %)."""
    sc, file = robot3d_segments(4), load("robot3d")
    assert sc.data["plant"]["initial"]["e0"] == file.data["plant"]["initial"]["e0"]
    for t in (0.0, 1.3, 17.0):
        for a, b in zip(sc.reference().sample(t), file.reference().sample(t), strict=True):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-15)
    Kd, Kd_file = np.array(sc.data["controller"]["Kd"]), np.array(file.data["controller"]["Kd"])
    np.testing.assert_allclose(Kd, Kd_file, rtol=0.05)


def test_damping_gains_keep_the_spectral_radius() -> None:
    """ρ(B⁻¹ K_d) = the bound (to 1e-9) for an ill-conditioned B, and K_d = ½ diag B where that
    already meets it."""
    rng = np.random.default_rng(0)
    Q, _ = np.linalg.qr(rng.normal(size=(12, 12)))
    B = Q @ np.diag(np.geomspace(1e-4, 1e3, 12)) @ Q.T
    Kd = damping_gains(B, 50.0)
    rho = np.abs(np.linalg.eigvals(np.linalg.solve(B, np.diag(Kd)))).max()
    assert abs(rho - 50.0) <= 1e-9 * 50 and np.all(Kd <= 0.5 * np.diag(B)) and np.all(Kd > 0)
    np.testing.assert_array_equal(damping_gains(B, 1e12), 0.5 * np.diag(B))


@pytest.mark.integration  # compiles the 16-segment kernels when the cache lacks them (minutes)
def test_sixteen_segments_through_fmus_equal_the_library(tmp_path: Path) -> None:
    """``softfmu build --segments 16``, then the first second of robot3d_n16.ssp (Jacobi, 200
    steps) through the pythonfmu and the native FMUs = the library's closed loop (1e-9 of each
    signal's scale; the two FMU kinds run the same kernels)."""
    fmus, ssp = tmp_path / "fmus", tmp_path / "ssp"
    assert main(["build", "--segments", "16", "--out", str(fmus), "--ssp-dir", str(ssp)]) == 0
    sc = robot3d_segments(16)
    sc.data["experiment"]["stop"] = 1.0
    lib = sc.run()
    assert lib.status == "ok"
    for path in (ssp / "robot3d_n16.ssp", ssp / "native" / "robot3d_n16.ssp"):
        res, out = master(tmp_path, path, stop_time=1.0)
        assert res.status == "ok" and out["info"]["n_steps"] == 200
        assert out["info"]["scenario_segments"] == 16
        np.testing.assert_array_equal(res.t, lib.t)
        assert max_rel_error(res, lib) < 1e-9


def test_segment_system_sources() -> None:
    """robot3d_n1: one parameter set, the scenario's size in its annotation, FMUs of 1 segment;
    its folder is not a committed source."""
    from lxml import etree

    from softfmu.cosim.generate import SEGMENT_SYSTEM, generate, segment_system
    from softfmu.cosim.ssp import NS, SSD_NAME

    g = generate(segment_system(1))
    assert g.sets == {"nominal": ()} and SEGMENT_SYSTEM.fullmatch(g.spec.name)
    assert {r: s.identifier for r, s in g.fmus.items()} == {
        "controller": "SlotineLi_robot3d_n1",
        "plant": "Plant_robot3d_n1",
        "reference": "Reference_robot3d_n1",
    }
    sf = etree.fromstring(g.files[SSD_NAME]).find(".//sf:Scenario", NS)
    assert sf is not None and sf.get("segments") == "1" and sf.get("name") == "robot3d"
