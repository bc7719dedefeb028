"""The closed loop's exchange steps in C (softfmu.sim.native_loop, runtime/loop.c) against the
Python loop they replace: the same rows and the same final states bit for bit, divergence
worded the same, and the cases the C loop does not take left to Python."""

from __future__ import annotations

import numpy as np
import pytest

from softfmu import (
    ComputedTorque,
    Disturbance,
    IntegratorSettings,
    Noise,
    ParameterError,
    PDPlus,
    PlanarParams,
    PlanarPCC,
    Plant,
    Reference,
    ReferenceChannel,
    SlotineLi,
    simulate,
)
from softfmu.runtime import driver
from softfmu.sim import native_loop

pytestmark = pytest.mark.skipif(driver.shared() is None, reason="no C compiler: no runtime library")


@pytest.fixture(scope="module")
def planar() -> PlanarPCC:
    return PlanarPCC(PlanarParams.uniform(2, m=0.05, L0=0.2, k=0.5, beta=0.2))


def _run(model: PlanarPCC, native: bool, scheme: str, ctrl_kind: str = "slotine_li", **kw):  # type: ignore[no-untyped-def]
    plant = Plant(
        model,
        [0.3, -0.2],
        [0.1, 0.0],
        Noise(q_std=0.01, qd_std=0.02, seed=7),
        Disturbance(0.1, (1.0, 0.0), 1.3),  # inside the run, mid-block
        kw.pop("settings", None),
    )
    if ctrl_kind == "slotine_li":
        ctrl = SlotineLi(model, 2.0, 0.05, 0.5)
    else:
        ctrl = PDPlus(model, 2.0, 0.05)
    ref = Reference([ReferenceChannel("sine", 0.2, 3.0), ReferenceChannel("sine", 0.1, 5.0, 0.5)])
    res = simulate(plant, ctrl, ref, kw.pop("h", 0.005), kw.pop("t_end", 3.0), scheme, native=native, **kw)
    return res, plant, ctrl


def _same(a, b) -> None:  # type: ignore[no-untyped-def]
    (ra, pa, ca), (rb, pb, cb) = a, b
    assert ra.status == rb.status and ra.message == rb.message
    assert ra.table().shape == rb.table().shape
    assert ra.table().view(np.uint64).tolist() == rb.table().view(np.uint64).tolist()
    assert pa.get_state() == pb.get_state() and pa.t == pb.t
    assert ca.get_state() == cb.get_state()
    assert np.array_equal(ca._Y_sigma, cb._Y_sigma)


@pytest.mark.parametrize("scheme", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("every", [1, 7])
def test_c_loop_is_the_python_loop_bit_for_bit(planar: PlanarPCC, scheme: str, every: int) -> None:
    """600 steps (three reference blocks, the disturbance switching on inside one), noise on q
    and q̇, rows every 1 or 7 steps: every row, the plant's and the controller's state after."""
    assert native_loop.applies(*_run(planar, False, scheme, t_end=0.01)[1:])
    _same(_run(planar, False, scheme, record_every=every), _run(planar, True, scheme, record_every=every))


def test_pd_plus_and_a_continued_run(planar: PlanarPCC) -> None:
    """PD+ (the same law, K_π = 0) in C; a second run continues from the first's state."""
    a, b = _run(planar, False, "jacobi", "pd_plus"), _run(planar, True, "jacobi", "pd_plus")
    _same(a, b)
    ref = Reference.constant([0.0, 0.1])
    ra = simulate(a[1], a[2], ref, 0.005, 0.4, "jacobi", native=False)
    rb = simulate(b[1], b[2], ref, 0.005, 0.4, "jacobi", native=True)
    _same((ra, a[1], a[2]), (rb, b[1], b[2]))


def test_divergence_is_worded_and_recorded_as_in_python(planar: PlanarPCC) -> None:
    """A loop that blows up: the C loop leaves the failing step to the Python loop, so the
    message, the rows and the states are the Python loop's."""
    kw = {"settings": IntegratorSettings(max_substeps=2000), "h": 0.01, "t_end": 2.0}
    a = _run(planar, False, "jacobi", "pd_plus", **dict(kw))
    b = _run(planar, True, "jacobi", "pd_plus", **dict(kw))
    plant = Plant(planar, [0.3, -0.2], settings=IntegratorSettings(max_substeps=2000))
    ra = simulate(plant, PDPlus(planar, 5.0, 50.0), Reference.constant([0.0, 0.0]), 0.01, 2.0, native=False)
    plant2 = Plant(planar, [0.3, -0.2], settings=IntegratorSettings(max_substeps=2000))
    rb = simulate(plant2, PDPlus(planar, 5.0, 50.0), Reference.constant([0.0, 0.0]), 0.01, 2.0, native=True)
    assert ra.status == rb.status == "diverged" and ra.message == rb.message
    assert ra.table().view(np.uint64).tolist() == rb.table().view(np.uint64).tolist()
    assert plant.get_state() == plant2.get_state()
    _same(a, b)


def test_controllers_the_c_loop_does_not_take(planar: PlanarPCC) -> None:
    plant = Plant(planar, [0.3, -0.2])
    ctrl = ComputedTorque(planar, 4.0, 4.0)
    assert not native_loop.applies(plant, ctrl)
    with pytest.raises(ParameterError, match="^native=True: the C loop needs"):
        simulate(plant, ctrl, Reference.constant([0.0, 0.0]), 0.01, 0.05, native=True)
    res = simulate(plant, ctrl, Reference.constant([0.0, 0.0]), 0.01, 0.05)
    assert res.status == "ok" and len(res.t) == 6
