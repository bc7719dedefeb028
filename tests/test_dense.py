"""Dense output of ``simulate`` (softfmu/runtime/dense.py, ``softfmu_dense`` in advance.c): the
DOPRI5 tableau and its continuous extension, accuracy against a tight reference, fewer
substeps than output points, the C loop against the Python loop, the stiffness switch."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from softfmu import IntegratorSettings, ParameterError, Robot3DParams, StateError
from softfmu import dopri5 as tab
from softfmu.runtime import dense

from .conftest import robot

Q0 = np.array([0.4, -0.3, 0.05, -0.3, 0.2, 0.0, 0.2, 0.4, -0.05, -0.4, -0.2, 0.0])


def _dopri5_step(f, y, h):  # type: ignore[no-untyped-def]
    """The tableau of softfmu.dopri5 in numpy: (y_new, the continuous extension y(θ))."""
    k: list[np.ndarray] = []
    for i in range(7):
        k.append(f(y + h * sum((a * k[j] for j, a in enumerate(tab.A[i])), np.zeros_like(y))))
    y1 = y + h * sum(b * ki for b, ki in zip(tab.B, k, strict=True))
    r1 = y1 - y
    r2 = h * k[0] - r1
    r3 = r1 - h * k[6] - r2
    r4 = h * sum(d * ki for d, ki in zip(tab.D, k, strict=True))
    return y1, lambda th: y + th * (r1 + (1 - th) * (r2 + th * (r3 + (1 - th) * r4)))


def test_dopri5_step_is_order_5_and_its_extension_order_4() -> None:
    """Van der Pol (μ = 1): the global error of fixed steps falls like h⁵; the continuous
    extension's local error at θ = 0.4 (one step from the exact solution) like h⁵ (order 4)."""

    def f(y: np.ndarray) -> np.ndarray:
        return np.array([y[1], (1 - y[0] ** 2) * y[1] - y[0]])

    ref = solve_ivp(lambda t, y: f(y), (0, 1), [2, 0], rtol=1e-13, atol=1e-13, dense_output=True)
    errs, local = [], []
    for N in (10, 20, 40):
        y = np.array([2.0, 0.0])
        for _ in range(N):
            y, _ = _dopri5_step(f, y, 1.0 / N)
        errs.append(np.abs(y - ref.y[:, -1]).max())
        h = 0.4 / N * 10
        _, ext = _dopri5_step(f, ref.sol(0.2), h)
        local.append(np.abs(ext(0.4) - ref.sol(0.2 + 0.4 * h)).max())
    assert np.all(np.log2(np.array(errs[:-1]) / np.array(errs[1:])) > 4.7), errs
    assert np.all(np.log2(np.array(local[:-1]) / np.array(local[1:])) > 4.5), local


_REFERENCES: dict[tuple[object, ...], np.ndarray] = {}


def _reference(r, x0: np.ndarray, t: np.ndarray) -> np.ndarray:  # type: ignore[no-untyped-def]
    """Radau at rtol 1e-11 at the times t (kept: the parametrized tests share it)."""
    key = (r.nq, tuple(r.p), tuple(x0), t.size, float(t[-1]))
    if key not in _REFERENCES:
        _REFERENCES[key] = _solve(r, x0, t)
    return _REFERENCES[key]


def _solve(r, x0: np.ndarray, t: np.ndarray) -> np.ndarray:  # type: ignore[no-untyped-def]
    dyn = r.kernels["dyn"]
    u = np.zeros(r.nu_total)
    n = r.nq
    ref = solve_ivp(
        lambda _t, x: np.r_[x[n:], dyn(x, u, r.p)[0]],
        (0, t[-1]),
        x0,
        method="Radau",
        rtol=1e-11,
        atol=1e-13,
        t_eval=t,
    )
    assert ref.success
    return ref.y.T


@pytest.mark.parametrize("method", ["auto", "dopri5", "ros34pw2"])
def test_dense_output_matches_reference_with_few_substeps(method: str) -> None:
    """4 segments with rod inertia (not stiff), 1 s at 1 ms output, rtol 1e-6: within the
    accuracy of a run that ends a substep on every output (bound 1e-6, tests/test_integrator.py)
    with far fewer substeps than output points."""
    r = robot(4, "c", Robot3DParams.uniform(4, inertia=1 / 12, g=(0, 0, 9.81)))
    tr = r.simulate(Q0, np.zeros(12), 1.0, 1e-3, settings=IntegratorSettings(1e-6, 1e-8), method=method)
    ref = _reference(r, np.r_[Q0, np.zeros(12)], tr.t)
    err = np.abs(tr.q - ref[:, :12]).max()
    assert err < 1e-6
    assert np.abs(tr.qd - ref[:, 12:]).max() < 1e-5
    steps = tr.stats.accepted + tr.stats.rejected
    assert steps < {"ros34pw2": 600, "dopri5": 150, "auto": 150}[method], tr.stats
    assert tr.switched is None
    assert tr.t[-1] == 1.0 and tr.q.shape == (1001, 12) and np.array_equal(tr.q[0], Q0)


@pytest.mark.parametrize("method", ["auto", "ros34pw2"])
def test_compiled_dense_loop_equals_python_loop(method: str) -> None:
    """softfmu_dense (C) and the Python loop: the same substeps, outputs equal to rounding; the
    stiff point-mass robot, where ``auto`` changes to ROS34PW2 at the same time in both."""
    r = robot(4, "c", Robot3DParams.uniform(4, g=(0, 0, 9.81)))
    x0 = np.r_[Q0, np.zeros(12)]
    t = np.arange(1, 101) * 1e-3
    out = []
    for driver in (r.kernels.driver(), None):
        ks = [r.kernels["step"].clone(), r.kernels["step_dopri5"].clone()]
        res = dense.run(
            *ks,
            r.p,
            x0,
            np.zeros(r.nu_total),
            t,
            IntegratorSettings(1e-6, 1e-8),
            method,
            r.check_domain,
            r.domain_lower(),
            driver,
        )
        out.append(res)
    fast, slow = out
    assert fast.stats == slow.stats
    # equal to rounding: the point-mass robot's cond(B) ≈ 1e7 at n = 4 amplifies the two loops'
    # different operation order (numpy against C) to ≈ 2e-10 over the 100 outputs
    assert np.abs(fast.xs - slow.xs).max() < 1e-9
    if method == "auto":
        # the switch is a substep end: the error norms' rounding (above) moves the step sizes by ~1e-8
        assert fast.switched is not None and fast.switched == pytest.approx(slow.switched, rel=1e-6)


def test_auto_switches_to_ros34pw2_on_the_stiff_robot() -> None:
    """Point masses (eigenvalues of B spanning decades, docs/model.md): DOPRI5's stiffness
    test fires early and the run stays as accurate and about as cheap as ROS34PW2 alone."""
    r = robot(4, "c", Robot3DParams.uniform(4, g=(0, 0, 9.81)))
    settings = IntegratorSettings(1e-6, 1e-8)
    auto = r.simulate(Q0, np.zeros(12), 0.25, 1e-3, settings=settings)
    ros = r.simulate(Q0, np.zeros(12), 0.25, 1e-3, settings=settings, method="ros34pw2")
    explicit = r.simulate(Q0, np.zeros(12), 0.1, 1e-3, settings=settings, method="dopri5")
    assert auto.switched is not None and auto.switched < 0.02
    ref = _reference(r, np.r_[Q0, np.zeros(12)], auto.t)
    assert np.abs(auto.q - ref[:, :12]).max() < 1e-4  # the bound of the point-mass advance test
    assert np.abs(ros.q - ref[:, :12]).max() < 1e-4
    assert auto.stats.accepted + auto.stats.rejected <= ros.stats.accepted + ros.stats.rejected + 50
    # DOPRI5 alone is held at its stability limit: in 0.1 s more substeps than auto in 0.25 s
    assert explicit.stats.accepted > 1.5 * (auto.stats.accepted + auto.stats.rejected)


def test_dense_run_errors() -> None:
    r = robot(1, "c", Robot3DParams.uniform(1))
    with pytest.raises(ParameterError, match="method must be one of"):
        r.simulate(np.zeros(3), np.zeros(3), 0.1, 0.01, method="rk4")
    with pytest.raises(StateError, match="more than 3 substeps"):
        r.simulate(
            np.r_[0.5, 0.2, 0.0],
            np.r_[1.0, 1.0, 0.0],
            0.1,
            0.1,
            settings=IntegratorSettings(rtol=1e-12, atol=1e-14, max_substeps=3),
        )
    with pytest.raises(StateError, match=r"Segment 1: δL must be > −L0"):
        r.simulate(np.zeros(3), np.zeros(3), 20.0, 0.01, f_ext=[0, 0, -50.0])


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        (IntegratorSettings(rtol=1e-12, atol=1e-14, max_substeps=3), r"more than 3 substeps"),
        (IntegratorSettings(rtol=1e-12, atol=1e-14, h_min=1e-3), r"substep fell below h_min = 0\.001 s"),
    ],
    ids=["max_substeps", "h_min"],
)
def test_dense_loops_fail_alike(settings: IntegratorSettings, message: str) -> None:
    """softfmu_dense (C) and the Python loop give up at the same substep with the same message
    (the substep tried and its error norm are part of it)."""
    r = robot(1, "c", Robot3DParams.uniform(1))
    errors = []
    for driver in (r.kernels.driver(), None):
        ks = [r.kernels["step"].clone(), r.kernels["step_dopri5"].clone()]
        x0, u, t = np.r_[0.5, 0.2, 0.0, 1.0, 1.0, 0.0], np.zeros(r.nu_total), np.array([0.1])
        with pytest.raises(StateError, match=message) as info:
            dense.run(*ks, r.p, x0, u, t, settings, "ros34pw2", r.check_domain, r.domain_lower(), driver)
        errors.append(str(info.value))
    assert errors[0] == errors[1]


def test_compiled_loops_word_a_domain_bound_without_check() -> None:
    """With lower bounds but no check to word the violation, both C loops (softfmu_advance and
    softfmu_dense) name the entry, its value and its bound."""
    from softfmu.runtime.integrator import Integrator

    r = robot(1, "c", Robot3DParams.uniform(1, g=(0, 0, 0)))
    lower = np.r_[-np.inf, -np.inf, -0.01, np.full(3, -np.inf)]  # δL > −1 cm
    u = np.r_[np.zeros(3), 0, 0, -50.0]
    message = r"^State entry 3 left the domain \(x = -0\.01\d* <= -0\.01\)\.$"
    integ = Integrator(r.kernels["step"].clone(), r.p, None, None, lower, r.kernels.driver())
    assert integ.native
    x = np.zeros(6)
    with pytest.raises(StateError, match=message):
        for _ in range(100):
            x = integ.advance(x, u, 1e-2)
    ks = [r.kernels["step"].clone(), r.kernels["step_dopri5"].clone()]
    with pytest.raises(StateError, match=message):
        t = np.array([1.0])
        dense.run(*ks, r.p, np.zeros(6), u, t, None, "ros34pw2", None, lower, r.kernels.driver())


def test_peer_benchmark_is_skipped_without_soromox(monkeypatch: pytest.MonkeyPatch, capsys) -> None:  # type: ignore[no-untyped-def]
    """`softfmu bench --peers` installs nothing: without a Python that imports soromox it says
    so and succeeds."""
    import argparse

    from softfmu.peers import bench

    monkeypatch.delenv("SOFTFMU_PEER_PYTHON", raising=False)
    monkeypatch.setattr(bench.sys, "executable", "/nonexistent/python")
    assert bench.peer_python("/nonexistent/python3") is None
    args = argparse.Namespace(peer_python=None, segments=[1], rounds=1)
    assert bench.main_peers(args) == 0
    assert "peer benchmark skipped" in capsys.readouterr().out
