"""Scenario 3 on n segments (softfmu.scenarios.segments, ``softfmu build --segments N``): its
rules reproduce the 4-segment file, K_d keeps the loop's spectral radius, and (integration
tier: it compiles the n = 16 kernels) the SSP through the FMUs of both kinds equals the
library's closed loop."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from softfmu.cli import main
from softfmu.errors import ParameterError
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


@pytest.mark.integration  # compiles the kernels of n segments when the cache lacks them (minutes at n = 16)
@pytest.mark.parametrize("n", [1, 16])
def test_segments_through_fmus_equal_the_library(tmp_path: Path, n: int) -> None:
    """``softfmu build --segments N``, then the first second of robot3d_nN.ssp (Jacobi, 200
    steps) through the pythonfmu and the native FMUs = the library's closed loop (1e-9 of each
    signal's scale; the two FMU kinds run the same kernels).  n = 1: the smallest (no second
    half for e0's sign change, 35-74 s at load 10-13); n = 16: the largest.  n = 2, 4, 8, 12 passed the
    same check by hand (docs/performance.md)."""
    fmus, ssp = tmp_path / "fmus", tmp_path / "ssp"
    assert main(["build", "--segments", str(n), "--out", str(fmus), "--ssp-dir", str(ssp)]) == 0
    sc = robot3d_segments(n)
    sc.data["experiment"]["stop"] = 1.0
    lib = sc.run()
    assert lib.status == "ok"
    for path in (ssp / f"robot3d_n{n}.ssp", ssp / "native" / f"robot3d_n{n}.ssp"):
        res, out = master(tmp_path, path, stop_time=1.0)
        assert res.status == "ok" and out["info"]["n_steps"] == 200
        assert out["info"]["scenario_segments"] == n
        np.testing.assert_array_equal(res.t, lib.t)
        assert max_rel_error(res, lib) < 1e-9


def test_variants_apply_on_top_of_the_rules() -> None:
    """At n = 4 the sets ``paper`` and ``point_mass`` are the file's variants (``paper`` exactly:
    its K_d = 13 wins over the rules; ``point_mass`` up to K_d's rounding); at n = 2 the paper's
    gains stay, and the point-mass robot keeps the rod-inertia robot's K_d."""
    paper, file = robot3d_segments(4, ("paper",)), load("robot3d", ["paper"])
    assert {k: v for k, v in paper.data.items() if k != "title"} == {
        k: v for k, v in file.data.items() if k != "title"
    }
    pm, file = robot3d_segments(4, ("point_mass",)), load("robot3d", ["point_mass"])
    assert pm.data["plant"]["params"]["inertia"] == 0.0 == file.data["plant"]["params"]["inertia"]
    np.testing.assert_allclose(pm.data["controller"]["Kd"], file.data["controller"]["Kd"], rtol=0.05)
    two, two_pm = robot3d_segments(2, ["paper"]), robot3d_segments(2, ["point_mass"])
    assert two.data["controller"]["Kd"] == 13.0 and two.h == 0.00025
    assert two_pm.data["controller"]["Kd"] == robot3d_segments(2).data["controller"]["Kd"]
    with pytest.raises(ParameterError, match="variant 'bogus'"):
        robot3d_segments(2, ["bogus"])


def test_segment_system_sources() -> None:
    """robot3d_n1: the 4-segment system's parameter sets (above 4 segments only nominal), the
    scenario's size in its annotation, FMUs of 1 segment; its folder is not a committed source."""
    from lxml import etree

    from softfmu.cosim.generate import SEGMENT_SYSTEM, generate, parameter_sets, segment_system
    from softfmu.cosim.ssp import NS, SSD_NAME

    g = generate(segment_system(1))
    assert g.sets == {"nominal": (), "paper": ("paper",), "point_mass": ("point_mass",)}
    assert SEGMENT_SYSTEM.fullmatch(g.spec.name)
    assert parameter_sets(segment_system(5)) == {"nominal": ()}
    assert {r: s.identifier for r, s in g.fmus.items()} == {
        "controller": "SlotineLi_robot3d_n1",
        "plant": "Plant_robot3d_n1",
        "reference": "Reference_robot3d_n1",
    }
    sf = etree.fromstring(g.files[SSD_NAME]).find(".//sf:Scenario", NS)
    assert sf is not None and sf.get("segments") == "1" and sf.get("name") == "robot3d"
    paper = sf.find("sf:ParameterSet[@name='paper']", NS)
    assert paper is not None and paper.get("stepSize") == "0.00025"
    assert paper.get("algorithm") == "gauss-seidel"
