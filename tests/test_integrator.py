"""The stiff integrator: tableau properties, the compiled step's order, accuracy against a
tight-tolerance Radau solution, energy conservation, and its error handling."""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from softfmu import IntegratorSettings, ParameterError, Robot3DParams, StateError
from softfmu import ros34pw2 as tab

from .conftest import robot

Q0 = np.array([0.4, -0.3, 0.05, -0.3, 0.2, 0.0, 0.2, 0.4, -0.05, -0.4, -0.2, 0.0])


def w_step(f, W, y, h):  # type: ignore[no-untyped-def]
    """The tableau in the implemented form, with an arbitrary matrix W (numpy)."""
    Wm = np.eye(len(y)) / (h * tab.GAMMA) - W
    U: list[np.ndarray] = []
    for i in range(tab.STAGES):
        yi = y + sum((a * U[j] for j, a in enumerate(tab.A[i])), np.zeros_like(y))
        r = f(yi) + sum((c / h * U[j] for j, c in enumerate(tab.C[i])), np.zeros_like(y))
        U.append(np.linalg.solve(Wm, r))
    return y + sum(m * u for m, u in zip(tab.M, U, strict=True)), sum(
        e * u for e, u in zip(tab.E, U, strict=True)
    )


def test_tableau_is_L_stable() -> None:
    for z in (-1e3, -1e6, -1e9):
        y, _ = w_step(lambda y, z=z: z * y, np.array([[z]]), np.array([1.0]), 1.0)
        assert abs(y[0]) < 5.0 / abs(z)  # R(z) → 0 as z → −∞
    for z in (-0.5 + 3j, -1e-3 + 30j, -10 + 0j):
        y, _ = w_step(lambda y, z=z: z * y, np.array([[z]]), np.array([1.0 + 0j]), 1.0)
        assert abs(y[0]) <= 1.0  # A-stable on samples of the left half-plane


@pytest.mark.parametrize("which", ["exact", "zero", "perturbed"])
def test_tableau_is_order_3_for_any_W(which: str) -> None:
    """A W-method: order 3 whatever matrix replaces the Jacobian (Van der Pol, μ = 1)."""

    def f(y: np.ndarray) -> np.ndarray:
        return np.array([y[1], (1 - y[0] ** 2) * y[1] - y[0]])

    def J(y: np.ndarray) -> np.ndarray:
        return np.array([[0, 1], [-2 * y[0] * y[1] - 1, 1 - y[0] ** 2]])

    P = np.array([[0.3, -1.1], [0.7, 0.4]])
    W = {"exact": J, "zero": lambda y: np.zeros((2, 2)), "perturbed": lambda y: J(y) + P}[which]
    ref = solve_ivp(lambda t, y: f(y), (0, 1), [2, 0], rtol=1e-13, atol=1e-13).y[:, -1]
    errs = []
    for N in (20, 40, 80):
        y = np.array([2.0, 0.0])
        for _ in range(N):
            y, _ = w_step(f, W(y), y, 1.0 / N)
        errs.append(np.abs(y - ref).max())
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(orders > 2.8), orders


def test_compiled_step_converges_at_order_3() -> None:
    """Fixed steps of the compiled 3D kernel (4 segments, rod inertia) against Radau."""
    r = robot(4, "c", Robot3DParams.uniform(4, inertia=1 / 12, g=(0, 0, 9.81)))
    x0 = np.r_[Q0, np.zeros(12)]
    u = np.zeros(24)
    dyn = r.kernels["dyn"]
    T = 0.05
    ref = solve_ivp(
        lambda t, x: np.r_[x[12:], dyn(x, u, r.p)[0]], (0, T), x0, method="Radau", rtol=1e-12, atol=1e-14
    ).y[:, -1]
    step = r.kernels["step"].clone()
    errs = []
    for N in (10, 20, 40):
        x = x0.copy()
        for _ in range(N):
            x = step(x, u, r.p, T / N)[0]
        errs.append(np.abs(x - ref).max())
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(orders > 2.5), (errs, orders)


@functools.cache
def _radau_free_response(inertia: float) -> Any:
    """The free response of test_free_response_matches_radau by Radau at rtol 1e-10 (dense
    output), once per inertia for the cases that share it."""
    r = robot(4, "c", Robot3DParams.uniform(4, inertia=inertia, g=(0, 0, 9.81)))
    u, dyn = np.zeros(24), r.kernels["dyn"]
    ref = solve_ivp(
        lambda t, x: np.r_[x[12:], dyn(x, u, r.p)[0]],
        (0, 1.0),
        np.r_[Q0, np.zeros(12)],
        method="Radau",
        rtol=1e-10,
        atol=1e-12,
        dense_output=True,
    )
    assert ref.success
    return ref.sol


@pytest.mark.parametrize(
    "inertia, H, rtol, bound",
    [
        # the point-mass robot: its Radau reference alone took a fifth of the default tier's CPU
        pytest.param(0.0, 1e-3, 1e-6, 1e-4, marks=pytest.mark.integration),
        pytest.param(0.0, 1e-2, 1e-6, 1e-4, marks=pytest.mark.integration),
        pytest.param(0.0, 1e-3, 1e-8, 5e-6, marks=pytest.mark.integration),
        (1 / 12, 1e-3, 1e-6, 1e-6),
        (1 / 12, 1e-2, 1e-6, 1e-6),
        (1 / 12, 1e-2, 1e-8, 1e-8),
    ],
)
def test_free_response_matches_radau(inertia: float, H: float, rtol: float, bound: float) -> None:
    """4 segments released from a bent state, hanging, β = 0.1; 1 s (docs/model.md §3: the point-mass
    robot whips and stays predictable for about 1.5 s). Max |q − q_ref| over all samples."""
    r = robot(4, "c", Robot3DParams.uniform(4, inertia=inertia, g=(0, 0, 9.81)))
    u = np.zeros(24)
    x0 = np.r_[Q0, np.zeros(12)]
    ref = _radau_free_response(inertia)
    integ = r.integrator(IntegratorSettings(rtol=rtol, atol=rtol * 1e-2))
    x, err = x0, 0.0
    for k in range(int(round(1.0 / H))):
        x = integ.advance(x, u, H)
        err = max(err, float(np.abs(x[:12] - ref((k + 1) * H)[:12]).max()))
    assert err < bound


@pytest.mark.parametrize("n, inertia, rtol, bound", [(4, 1 / 12, 1e-7, 1e-6), (2, 0.0, 1e-8, 1e-7)])
def test_energy_conserved_without_damping(n: int, inertia: float, rtol: float, bound: float) -> None:
    """β = 0, τ = 0, 10 s: relative drift of E = T + U_g + U_e below ``bound``. Axial stiffness
    100 N/m so that gravity does not collapse a segment (with k = 1 N/m it would)."""
    p = Robot3DParams.uniform(n, inertia=inertia, beta=0.0, g=(0, 0, 9.81)).replace(
        k=np.tile([1.0, 1.0, 100.0], n)
    )
    r = robot(n, "c", p)
    res = r.simulate(
        np.tile([0.4, -0.3, 0.05], n),
        np.zeros(3 * n),
        10.0,
        1e-2,
        settings=IntegratorSettings(rtol=rtol, atol=rtol * 1e-2),
    )
    E = np.array([r.energy(q, qd)["E"] for q, qd in zip(res.q, res.qd, strict=True)])
    assert np.abs(res.qd).max() > 5  # it really moves
    assert np.abs(E - E[0]).max() / abs(E[0]) < bound


def test_interval_lands_exactly_and_keeps_substep() -> None:
    r = robot(2, "casadi", Robot3DParams.uniform(2, inertia=0.1))
    integ = r.integrator()
    x = np.r_[np.tile([0.3, 0.1, 0.0], 2), np.zeros(6)]
    x1 = integ.advance(x, np.zeros(12), 2e-3)
    assert integ.h_next is not None and integ.h_next > 0
    # two halves equal one whole within the tolerance
    integ2 = r.integrator()
    x2 = integ2.advance(integ2.advance(x, np.zeros(12), 1e-3), np.zeros(12), 1e-3)
    assert np.abs(x1 - x2).max() < 1e-6


@pytest.mark.parametrize("backend", ["casadi", "c"])
def test_collapse_is_reported_with_segment(backend: str) -> None:
    """A large compressive tip force drives δL below −L0: StateError names segment and value
    (the Python loop and the compiled one)."""
    r = robot(1, backend, Robot3DParams.uniform(1, g=(0, 0, 0)))
    integ = r.integrator()
    assert integ.native == (backend == "c")
    x = np.zeros(6)
    with pytest.raises(StateError, match=r"^Segment 1: δL must be > −L0"):
        for _ in range(2000):
            x = integ.advance(x, np.r_[np.zeros(3), 0, 0, -50.0], 1e-2)


@pytest.mark.parametrize("kw", [{"rtol": 0.0}, {"atol": -1.0}, {"h_max": float("nan")}, {"max_substeps": 0}])
def test_bad_settings_rejected(kw: dict[str, float]) -> None:
    with pytest.raises(ParameterError, match="^Integrator: "):
        IntegratorSettings(**kw)  # type: ignore[arg-type]


@pytest.mark.parametrize("backend", ["casadi", "c"])
def test_too_many_substeps_is_a_state_error(backend: str) -> None:
    r = robot(1, backend, Robot3DParams.uniform(1))
    integ = r.integrator(IntegratorSettings(rtol=1e-12, atol=1e-14, max_substeps=3))
    with pytest.raises(StateError, match="more than 3 substeps"):
        integ.advance(np.r_[0.5, 0.2, 0.0, 1.0, 1.0, 0.0], np.zeros(6), 0.1)
    assert integ.stats.accepted + integ.stats.rejected == 3


@pytest.mark.parametrize("backend", ["casadi", "c"])
def test_substep_below_h_min_is_a_state_error(backend: str) -> None:
    r = robot(1, backend, Robot3DParams.uniform(1))
    integ = r.integrator(IntegratorSettings(rtol=1e-12, atol=1e-14, h_min=1e-3))
    with pytest.raises(StateError, match=r"substep fell below h_min = 0.001 s \(error norm"):
        integ.advance(np.r_[0.5, 0.2, 0.0, 1.0, 1.0, 0.0], np.zeros(6), 0.1)


def _interval_sequence(integ, x: np.ndarray, us: list[np.ndarray], H: float) -> list[np.ndarray]:  # type: ignore[no-untyped-def]
    out = []
    for u in us:
        x = integ.advance(x, u, H)
        out.append(x)
    return out


@pytest.mark.parametrize(
    "settings",
    [
        IntegratorSettings(),
        IntegratorSettings(rtol=1e-8, atol=1e-10, velocity_error="position"),
        IntegratorSettings(rtol=1e-5, atol=1e-7, h_max=2e-4, h_init=1e-6),
    ],
    ids=["default", "position", "h_max"],
)
def test_compiled_loop_equals_python_loop(settings: IntegratorSettings) -> None:
    """The C substep loop (advance.c) is the Python loop: same accepted and rejected substeps,
    the same proposed next substep and jump restart, states equal to rounding, over intervals
    with a jumping input (the sampled τ) and a moving, bent 3D robot."""
    r = robot(3, "c", Robot3DParams.uniform(3, inertia=1 / 12, g=(0, 0, 9.81)))
    rng = np.random.default_rng(5)
    us = [np.r_[rng.normal(size=9) * 0.5, np.zeros(9)] for _ in range(12)]
    x0 = np.r_[0.3, -0.2, 0.02, -0.3, 0.1, 0.0, 0.2, 0.4, -0.03, np.zeros(9)]
    fast = r.integrator(settings)
    slow = r.integrator(settings, native=False)
    assert fast.native and not slow.native
    xs_fast = _interval_sequence(fast, x0, us, 5e-3)
    xs_slow = _interval_sequence(slow, x0, us, 5e-3)
    assert fast.stats == slow.stats and fast.stats.accepted > 2 * len(us)
    assert fast.h_next == pytest.approx(slow.h_next, rel=1e-9)
    assert fast.h_jump == pytest.approx(slow.h_jump, rel=1e-9)
    assert np.abs(np.array(xs_fast) - np.array(xs_slow)).max() < 1e-11


def test_domain_bounds_are_the_domain_check() -> None:
    """The compiled loop tests x > domain_lower(); check_domain raises exactly then."""
    r = robot(2, "casadi", Robot3DParams.uniform(2, L0=[0.5, 0.8]))
    lower = r.domain_lower()
    assert lower[2] == -0.5 and lower[5] == -0.8 and np.isinf(np.delete(lower, [2, 5])).all()
    rng = np.random.default_rng(3)
    for _ in range(200):
        x = rng.normal(size=12) * 0.6
        inside = bool((x > lower).all())
        try:
            r.check_domain(x)
            raised = False
        except StateError:
            raised = True
        assert raised != inside
