"""The planar PCC robot (scenario 1; docs/model.md §4): kinematics against the arc, structural
properties of the dynamics, the augmented-chain formulation against the direct one."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from softfmu import IntegratorSettings, ParameterError, PlanarParams, PlanarPCC

from ._helpers import random_planar_params
from .conftest import Bdot, model

NS = [1, 2, 4]


def planar(n: int, backend: str = "casadi", params: PlanarParams | None = None) -> PlanarPCC:
    return model("planar", n, backend, params)  # type: ignore[no-any-return]


def arc_end(theta: np.ndarray, L: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tips (n, 2) and tangent angles (n,) of the constant-curvature arcs, by 60-point
    Gauss–Legendre quadrature of the tangent (sin φ, −cos φ) (rounding-exact for |θ| ≤ 10) —
    independent of the model's closed forms."""
    x, w = np.polynomial.legendre.leggauss(60)
    s, w = (x + 1) / 2, w / 2
    tip, psi = np.zeros(2), 0.0
    tips, angles = [], []
    for th, Li in zip(theta, L, strict=True):
        tip = tip + Li * np.array([w @ np.sin(psi + th * s), -(w @ np.cos(psi + th * s))])
        psi += th
        tips.append(tip)
        angles.append(psi)
    return np.array(tips), np.array(angles)


def random_state(n: int, rng: np.random.Generator, scale: float = 1.5) -> tuple[np.ndarray, np.ndarray]:
    return rng.uniform(-scale, scale, n), rng.normal(size=n)


@pytest.mark.parametrize("n", NS)
def test_tip_frame_equals_arc_end_for_any_theta(n: int) -> None:
    rng = np.random.default_rng(100 + n)
    p = random_planar_params(n, rng)
    r = planar(n, params=p)
    cases = [np.zeros(n), np.full(n, 1e-9), rng.uniform(-7, 7, n), np.full(n, 2 * np.pi)]
    cases += [rng.uniform(-3, 3, n) for _ in range(5)]
    for theta in cases:
        tips, angles = arc_end(theta, p.L0)
        for fk in (r.forward_kinematics(theta), r.chain_forward_kinematics(theta)):
            assert np.abs(fk["tips"] - tips).max() < 1e-15 + 1e-13 * p.L0.sum()
            assert np.abs(fk["tip_angles"] - angles).max() < 1e-14
            # docs/model.md §4: the mass sits at the chord midpoint (not the arc's centre of mass)
            bases = np.vstack([np.zeros(2), fk["tips"][:-1]])
            assert np.abs(fk["masses"] - (bases + fk["tips"]) / 2).max() < 1e-16 + 1e-14 * p.L0.sum()
        pts = r.backbone(theta)
        assert np.abs(pts[16::17] - tips).max() < 1e-13 * p.L0.sum()


def test_hangs_along_gravity_and_bends_counter_clockwise() -> None:
    r = planar(2)
    fk = r.forward_kinematics([0.0, 0.0])
    assert np.allclose(fk["tips"], [[0, -0.1], [0, -0.2]], atol=1e-16)
    assert r.forward_kinematics([0.5, 0.0])["tips"][0, 0] > 0  # θ > 0 swings the tip to +x
    assert np.abs(r.G(np.zeros(2))).max() < 1e-17  # hanging straight is an equilibrium


@pytest.mark.parametrize("n", NS)
def test_B_symmetric_positive_definite(n: int) -> None:
    rng = np.random.default_rng(110 + n)
    r = planar(n, params=random_planar_params(n, rng))
    for scale in (0.0, 1e-8, 1.0, 3.0, 7.0):
        B = r.B(random_state(n, rng, max(scale, 1e-30))[0])
        assert np.abs(B - B.T).max() <= 1e-15 * np.abs(B).max()
        assert np.linalg.eigvalsh(B).min() > 0


def test_B_at_straight_configuration_scenario_values() -> None:
    """docs/model.md §3: 4 × 10 g, 0.1 m, chord-midpoint masses: eigenvalues 2e-8 … 2e-3."""
    ev = np.linalg.eigvalsh(planar(4).B(np.zeros(4)))
    assert 1.5e-8 < ev[0] < 2.5e-8 and 1.5e-3 < ev[-1] < 2.5e-3


@pytest.mark.parametrize("n", NS)
def test_Bdot_minus_2C_is_skew_for_any_sigma(n: int) -> None:
    rng = np.random.default_rng(120 + n)
    r = planar(n, params=random_planar_params(n, rng))
    for _ in range(3):
        q, qd = random_state(n, rng)
        B_dot = Bdot(r, q, qd)
        for C in (r.C(q, qd), r.chain_terms(q, qd)["C"]):
            S = B_dot - 2 * C
            scale = np.abs(B_dot).max()  # (S = 0 for n = 1)
            assert np.abs(S + S.T).max() < 1e-7 * scale
            for _ in range(5):
                sigma = rng.normal(size=n)
                assert abs(sigma @ S @ sigma) < 1e-7 * scale * sigma @ sigma


@pytest.mark.parametrize("n", NS)
def test_fast_velocity_term_and_gravity(n: int) -> None:
    rng = np.random.default_rng(130 + n)
    r = planar(n, params=random_planar_params(n, rng))
    q, qd = random_state(n, rng)
    T = r.terms(q, qd)
    assert np.abs(T["Cqd"] - r.C(q, qd) @ qd).max() < 1e-12 * max(1e-6, np.abs(T["Cqd"]).max())
    eps = 1e-6
    U = [[r.energy(q + s * eps * e, 0 * q)["U_g"] for s in (1, -1)] for e in np.eye(n)]
    fd = [(up - um) / (2 * eps) for up, um in U]
    assert np.abs(T["G"] - fd).max() < 1e-7 * np.abs(T["G"]).max()
    assert np.allclose(T["A"], np.eye(n)) and np.allclose(T["K"], np.diag(r.params.k))
    assert np.allclose(T["D"], np.diag(r.params.beta))


@pytest.mark.parametrize("n", NS)
def test_power_balance(n: int) -> None:
    """dE/dt = q̇ᵀ(A τ + J_tipᵀ f − D q̇) at random states and inputs."""
    rng = np.random.default_rng(140 + n)
    r = planar(n, params=random_planar_params(n, rng))
    for _ in range(3):
        q, qd = random_state(n, rng)
        tau, f = 0.01 * rng.normal(size=n), 0.1 * rng.normal(size=2 * n)
        qdd = r.forward_dynamics(q, qd, tau, f)
        # dE/dt = ∂E/∂q q̇ + ∂E/∂q̇ q̈ with ∂E/∂q̇ = (B q̇)ᵀ; the q part by central differences
        # (q̈ is large along the stiff modes, so it is not differenced)
        eps = 1e-6
        E = [r.energy(q + s * eps * qd, qd)["E"] for s in (1, -1)]
        T = r.terms(q, qd)
        dE = (E[0] - E[1]) / (2 * eps) + qd @ T["B"] @ qdd
        power = qd @ (T["A"] @ tau + T["J_tip"].T @ f - T["D"] @ qd)
        assert abs(dE - power) < 1e-6 * max(1e-3, abs(power))


def test_energy_conserved_without_damping() -> None:
    """β = 0: |E(t) − E(0)| ≤ 1e-6 max T over 0.2 s at rtol 1e-8 (measured 2.8e-7 max T).

    4 segments of the scenario's masses and lengths with a soft k = 0.01 N·m/rad (undamped,
    the scenario's k = 1 puts a 7000 rad/s mode in the chain; same physics, 10× the substeps).
    """
    r = planar(4, params=PlanarParams.uniform(4, k=0.01, beta=0.0))
    tr = r.simulate([0.9, -0.6, 1.2, -0.3], np.zeros(4), 0.2, 0.01, settings=IntegratorSettings(1e-8, 1e-10))
    e = [r.energy(q, qd) for q, qd in zip(tr.q, tr.qd, strict=True)]
    E = np.array([x["E"] for x in e])
    T_max = max(x["T"] for x in e)
    assert T_max > 0.01  # the robot really moves: a quarter of the spring energy becomes kinetic
    assert np.abs(E - E[0]).max() <= 1e-6 * T_max


@pytest.mark.parametrize("n", NS)
def test_chain_formulation_equals_direct(n: int) -> None:
    """Eqs. (4)–(5) through the 4n-joint R-P-P-R chain give the direct model's terms."""
    rng = np.random.default_rng(150 + n)
    r = planar(n, params=random_planar_params(n, rng))
    for scale in (0.0, 1e-7, 1.0, 4.0):
        q, qd = random_state(n, rng, max(scale, 1e-30))
        direct, chain = r.terms(q, qd), r.chain_terms(q, qd)
        for key in ("B", "Cqd", "G", "J_tip"):
            ref = np.abs(direct[key]).max()
            assert np.abs(chain[key] - direct[key]).max() <= 1e-12 * ref, key
        C = r.C(q, qd)
        assert np.abs(chain["C"] - C).max() <= 1e-12 * max(np.abs(C).max(), 1e-12 * np.abs(direct["B"]).max())


def test_no_nan_at_or_near_straight_and_continuous() -> None:
    r = planar(4)
    rng = np.random.default_rng(160)
    qd = rng.normal(size=4)
    a0 = r.forward_dynamics(np.zeros(4), qd)
    d = rng.normal(size=4)
    for eps in (0.0, 1e-12, 1e-8, 1e-4):
        a = r.forward_dynamics(eps * d, qd)
        assert np.all(np.isfinite(a)) and np.all(np.isfinite(r.C(eps * d, qd)))
        assert np.abs(a - a0).max() <= 1e3 * eps * np.abs(a0).max() + 1e-9 * np.abs(a0).max()


@pytest.mark.parametrize("n", [1, 4])
def test_compiled_equals_fallback(n: int) -> None:
    rng = np.random.default_rng(170 + n)
    p = random_planar_params(n, rng)
    rc, rv = planar(n, "c", p), planar(n, "casadi", p)
    assert rc.kernels["dyn"].backend == "c" and rv.kernels["dyn"].backend == "casadi"
    for scale in (0.0, 1e-7, 1.0, 3.0):
        q, qd = random_state(n, rng, max(scale, 1e-30))
        tau, f = 0.01 * rng.normal(size=n), 0.1 * rng.normal(size=2 * n)
        a, b = rc.forward_dynamics(q, qd, tau, f), rv.forward_dynamics(q, qd, tau, f)
        assert np.abs(a - b).max() <= 1e-12 * np.abs(b).max()
        x, u = np.r_[q, qd], np.r_[tau, f]
        steps = (rc.kernels["step"](x, u, p.vector(), 1e-3), rv.kernels["step"](x, u, p.vector(), 1e-3))
        for oc, ov in zip(*steps, strict=True):
            assert np.abs(oc - ov).max() <= 1e-12 * max(1.0, np.abs(ov).max())


def test_integrator_matches_radau() -> None:
    """Scenario values, 2 segments released bent from rest, 0.3 s, sampled every 50 ms: the
    ROS34PW2 interval steps against scipy Radau (rtol 1e-10, atol 1e-12).  Measured max |Δq|:
    9e-11 rad at rtol 1e-9, 9e-8 rad at the default rtol 1e-6 (4 segments: 2e-10, 9e-8)."""
    n = 2
    r, rc = planar(n), planar(n, "c")  # Radau's right-hand side: the compiled kernels (same functions)
    q0, qd0 = np.array([0.6, -0.4]), np.zeros(n)

    def f(_t: float, x: np.ndarray) -> np.ndarray:
        return np.r_[x[n:], rc.forward_dynamics(x[:n], x[n:])]

    t = np.arange(7) * 0.05
    ref = solve_ivp(f, (0, t[-1]), np.r_[q0, qd0], method="Radau", t_eval=t, rtol=1e-10, atol=1e-12)
    assert ref.success and np.abs(ref.y[:n, -1] - q0).max() > 0.3  # it moved
    for settings, bound in ((IntegratorSettings(1e-9, 1e-11), 1e-9), (IntegratorSettings(), 1e-6)):
        tr = r.simulate(q0, qd0, t[-1], 0.05, settings=settings)
        assert np.abs(tr.q - ref.y[:n].T).max() < bound


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"m": [0.01, -0.01]}, r"Segment 2: m must be > 0 kg, got -0.01"),
        ({"L0": [0.0, 0.1]}, r"Segment 1: L0 must be > 0 m, got 0"),
        ({"k": [1.0, -2.0]}, r"Coordinate 2 \(segment 2, θ\): k must be >= 0 N·m/rad"),
        ({"g": [0.0, 0.0, -9.81]}, r"g must have 2 entries"),
    ],
)
def test_parameter_validation_messages(kwargs: dict[str, object], message: str) -> None:
    base = PlanarParams.uniform(2).as_dict()
    base.update(kwargs)  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match=message):
        PlanarParams(**base)
