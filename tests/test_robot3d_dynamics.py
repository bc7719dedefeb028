"""Structural properties of the 3D model's dynamics (docs/model.md §3) on random states."""

from __future__ import annotations

import numpy as np
import pytest

from softfmu import ParameterError, Robot3DParams, StateError

from .conftest import Bdot, random_params, robot

NS = [1, 2, 4]


def random_state(n: int, rng: np.random.Generator, scale: float = 0.8) -> tuple[np.ndarray, np.ndarray]:
    q = rng.uniform(-scale, scale, 3 * n)
    q[2::3] *= 0.2
    return q, rng.normal(size=3 * n)


@pytest.mark.parametrize("n", NS)
def test_B_symmetric_positive_definite(n: int) -> None:
    rng = np.random.default_rng(10 + n)
    for inertia in (True, False):
        r = robot(n, params=random_params(n, rng, inertia))
        for _ in range(5):
            B = r.B(random_state(n, rng)[0])
            assert np.abs(B - B.T).max() <= 1e-15 * np.abs(B).max()
            assert np.linalg.eigvalsh(B).min() > 0


@pytest.mark.parametrize("n", NS)
def test_Bdot_minus_2C_is_skew_for_any_sigma(n: int) -> None:
    rng = np.random.default_rng(20 + n)
    r = robot(n, params=random_params(n, rng))
    for _ in range(3):
        q, qd = random_state(n, rng)
        S = Bdot(r, q, qd) - 2 * r.C(q, qd)
        assert np.abs(S + S.T).max() < 1e-7 * max(1.0, np.abs(S).max())
        for _ in range(5):
            sigma = rng.normal(size=3 * n)
            assert abs(sigma @ S @ sigma) < 1e-7 * np.abs(S).max() * sigma @ sigma


@pytest.mark.parametrize("n", NS)
def test_fast_velocity_term_equals_christoffel(n: int) -> None:
    """The hot path's recursive C q̇ equals the Christoffel matrix times q̇."""
    rng = np.random.default_rng(30 + n)
    r = robot(n, params=random_params(n, rng))
    for _ in range(5):
        q, qd = random_state(n, rng)
        c_fast = r.terms(q, qd)["Cqd"]
        c_chr = r.C(q, qd) @ qd
        assert np.abs(c_fast - c_chr).max() < 1e-12 * max(1.0, np.abs(c_chr).max())


@pytest.mark.parametrize("n", [1, 2])
def test_polarized_christoffel_equals_the_kernel(n: int) -> None:
    """C by polarization of the terms kernel's C q̇ (what Model.C uses above 8 segments, where
    no C kernel is built) = the C kernel, also at tiny and zero q̇."""
    rng = np.random.default_rng(35 + n)
    r = robot(n, params=random_params(n, rng))
    for scale in (1.0, 1e-6, 0.0):
        q, qd = random_state(n, rng)
        qd *= scale
        C, P = r.C(q, qd), r.C_polarized(q, qd)
        assert np.abs(P - C).max() <= 1e-12 * max(np.abs(C).max(), 1e-300), scale


@pytest.mark.parametrize("n", NS)
def test_gravity_is_gradient_of_potential(n: int) -> None:
    rng = np.random.default_rng(40 + n)
    r = robot(n, params=random_params(n, rng))
    q, _ = random_state(n, rng)
    G = r.G(q)
    eps = 1e-6
    fd = np.array(
        [
            (r.energy(q + eps * e, 0 * q)["U_g"] - r.energy(q - eps * e, 0 * q)["U_g"]) / (2 * eps)
            for e in np.eye(3 * n)
        ]
    )
    assert np.abs(G - fd).max() < 1e-7 * max(1.0, np.abs(G).max())


@pytest.mark.parametrize("n", [1, 2])
def test_power_balance(n: int) -> None:
    """dE/dt = q̇ᵀ(A τ + J_tipᵀ f − D q̇) at random states and inputs."""
    rng = np.random.default_rng(50 + n)
    r = robot(n, params=random_params(n, rng))
    for _ in range(3):
        q, qd = random_state(n, rng)
        tau, f = rng.normal(size=3 * n), rng.normal(size=3 * n)
        qdd = r.forward_dynamics(q, qd, tau, f)
        eps = 1e-6
        E = [r.energy(q + s * eps * qd, qd + s * eps * qdd)["E"] for s in (1, -1)]
        dE = (E[0] - E[1]) / (2 * eps)
        T = r.terms(q, qd)
        power = qd @ (T["A"] @ tau + T["J_tip"].T @ f - T["D"] @ qd)
        assert abs(dE - power) < 1e-6 * max(1.0, abs(power))


def test_no_nan_at_or_near_straight() -> None:
    n = 4
    r = robot(n, params=Robot3DParams.uniform(n, inertia=0.0))
    rng = np.random.default_rng(60)
    for scale in (0.0, 1e-12, 1e-9, 1e-6, 1e-3):
        q = scale * rng.normal(size=3 * n)
        qd = rng.normal(size=3 * n)
        for out in (r.forward_dynamics(q, qd, rng.normal(size=12)), r.C(q, qd), *r.terms(q, qd).values()):
            assert np.all(np.isfinite(out))
        x_new, err, _ = r.kernels["step"](np.r_[q, qd], np.zeros(24), r.p, 1e-3)
        assert np.all(np.isfinite(x_new)) and np.all(np.isfinite(err))


def test_dynamics_continuous_through_straight() -> None:
    r = robot(2, params=Robot3DParams.uniform(2, inertia=0.1))
    rng = np.random.default_rng(61)
    d = rng.normal(size=6)
    qd = rng.normal(size=6)
    a0 = r.forward_dynamics(0 * d, qd)
    for eps in (1e-4, 1e-6, 1e-8):
        assert np.abs(r.forward_dynamics(eps * d, qd) - a0).max() < 50 * eps * max(1, np.abs(a0).max())


@pytest.mark.parametrize("n", [1, 4])
def test_compiled_equals_fallback(n: int) -> None:
    rng = np.random.default_rng(70 + n)
    p = random_params(n, rng)
    rc, rv = robot(n, "c", p), robot(n, "casadi", p)
    assert rc.kernels["dyn"].backend == "c" and rv.kernels["dyn"].backend == "casadi"
    for scale in (0.0, 1e-7, 0.5, 1.5):
        q, qd = random_state(n, rng, scale=max(scale, 1e-30))
        tau, f = rng.normal(size=3 * n), rng.normal(size=3 * n)
        a, b = rc.forward_dynamics(q, qd, tau, f), rv.forward_dynamics(q, qd, tau, f)
        assert np.abs(a - b).max() <= 1e-12 * max(1.0, np.abs(b).max())
        x = np.r_[q, qd]
        u = np.r_[tau, f]
        for oc, ov in zip(
            rc.kernels["step"](x, u, p.vector(), 1e-3),
            rv.kernels["step"](x, u, p.vector(), 1e-3),
            strict=True,
        ):
            assert np.abs(oc - ov).max() <= 1e-12 * max(1.0, np.abs(ov).max())


def test_state_outside_domain_is_rejected_with_segment_and_value() -> None:
    r = robot(2, params=Robot3DParams.uniform(2, L0=[1.0, 0.5]))
    q = np.zeros(6)
    q[5] = -0.6
    with pytest.raises(StateError, match=r"^Segment 2: δL must be > −L0 = -0.5 m.*got δL = -0.6 m\.$"):
        r.forward_dynamics(q, np.zeros(6))
    q[5] = np.nan
    with pytest.raises(StateError, match="not finite"):
        r.forward_dynamics(q, np.zeros(6))


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"m": [1.0, -1.0]}, r"Segment 2: m must be > 0 kg, got -1"),
        ({"L0": [0.0, 1.0]}, r"Segment 1: L0 must be > 0 m, got 0"),
        ({"k": [1.0] * 4 + [-2.0, 1.0]}, r"Coordinate 5 \(segment 2, Δy\): k must be >= 0"),
        ({"beta": [float("nan")] * 6}, r"Coordinate 1 \(segment 1, Δx\): beta must be a finite number >= 0"),
        ({"inertia": [0.1, -0.1]}, r"Segment 2: inertia must be >= 0 kg·m², got -0.1"),
        ({"g": [0.0, 0.0]}, r"g must have 3 entries"),
        ({"k": [1.0] * 5}, r"k must have 6 entries \(one per coordinate, 2 segments\), got 5"),
    ],
)
def test_parameter_validation_messages(kwargs: dict[str, object], message: str) -> None:
    base = Robot3DParams.uniform(2).as_dict()
    base.update(kwargs)  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match=message):
        Robot3DParams(**base)


def test_params_roundtrip_and_frozen() -> None:
    p = Robot3DParams.uniform(3, inertia=0.1)
    assert Robot3DParams.from_vector(p.vector(), 3) == p
    assert p != p.replace(m=[1.0, 1.0, 2.0])
    with pytest.raises(ValueError):
        p.m[0] = 2.0  # read-only array
    with pytest.raises(AttributeError):
        p.m = [1.0] * 3  # type: ignore[misc]


def test_library_before_meta_does_not_deadlock(tmp_path: object, monkeypatch: pytest.MonkeyPatch) -> None:
    """Compiling a function of a fresh kernel set first builds its metadata (same lock); each
    build says so as it starts."""
    from pathlib import Path

    from softfmu.runtime import cachedir
    from softfmu.runtime.cache import KernelSet

    said: list[str] = []
    monkeypatch.setattr(cachedir, "notice_hook", said.append)
    ks = KernelSet("robot3d", 1, "c", root=Path(str(tmp_path)))
    so = ks.library("energy")
    assert so.exists() and (ks.dir / "meta.json").exists()
    assert said == [
        f"building the robot3d n=1 functions symbolically (once, into {ks.dir}) ...",
        "compiling robot3d n=1 energy ...",
    ]
