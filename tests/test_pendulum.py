"""The soft inverted pendulum of [18] (scenario 2; docs/model.md §4): the affine-curvature plant,
its constant-curvature special case, closed forms, quadrature, stability of the upright."""

from __future__ import annotations

import math

import casadi as ca
import control
import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

from softfmu import (
    AffinePendulum,
    AffinePendulumParams,
    IntegratorSettings,
    Model,
    ParameterError,
    PCCPendulum,
    PendulumParams,
)
from softfmu.symbolic import pendulum as sym

from .conftest import model

#: the open-loop upright equilibrium of the affine pendulum is stable iff k/(m g L) > this
RHO_AFFINE = (13 + 2 * math.sqrt(31)) / 60
#: … and of the constant-curvature one iff k/(m g L) > 1/3
RHO_PCC = 1 / 3


def affine(backend: str = "casadi", params: AffinePendulumParams | None = None) -> AffinePendulum:
    return model("pendulum_affine", 1, backend, params)  # type: ignore[no-any-return]


def pcc(backend: str = "casadi", params: PendulumParams | None = None) -> PCCPendulum:
    return model("pendulum_pcc", 1, backend, params)  # type: ignore[no-any-return]


def random_params(rng: np.random.Generator) -> AffinePendulumParams:
    """Random values with gravity (0, −g) (the closed forms below assume that direction)."""
    return AffinePendulumParams(
        m=rng.uniform(0.5, 2.0),
        L0=rng.uniform(0.5, 1.5),
        k=rng.uniform(0.5, 5.0),
        beta=rng.uniform(0.05, 0.2),
        D=rng.uniform(0.05, 0.2),
        g=(0.0, -rng.uniform(5.0, 15.0)),
    )


def both(rng: np.random.Generator) -> tuple[AffinePendulum, PCCPendulum]:
    p = random_params(rng)
    return affine(params=p), pcc(params=p.convert(PendulumParams))


def sinc_and_derivative(x: float) -> tuple[float, float]:
    """S(x) = sin x / x and S′(x) = (x cos x − sin x)/x² (series below |x| = 1e-3)."""
    if abs(x) < 1e-3:
        return 1 - x**2 / 6 + x**4 / 120, -x / 3 + x**3 / 30
    return math.sin(x) / x, (x * math.cos(x) - math.sin(x)) / x**2


def linearization(model: Model) -> control.StateSpace:
    """The model linearized about the upright rest state (central differences of q̈)."""
    n, eps = model.nq, 1e-6

    def f(x: np.ndarray, tau: float) -> np.ndarray:
        return np.r_[x[n:], model.forward_dynamics(x[:n], x[n:], [tau])]

    A = np.column_stack([(f(eps * e, 0.0) - f(-eps * e, 0.0)) / (2 * eps) for e in np.eye(2 * n)])
    B = ((f(np.zeros(2 * n), eps) - f(np.zeros(2 * n), -eps)) / (2 * eps))[:, None]
    return control.ss(A, B, np.eye(n, 2 * n), np.zeros((n, 1)))


def max_real_pole(model: Model) -> float:
    return float(np.max(np.real(control.poles(linearization(model)))))


# -- kinematics and the constant-curvature special case -------------------------------------
def test_upright_and_bending_direction() -> None:
    a, c = affine(), pcc()
    assert np.allclose(a.tip([0, 0]), [0, 1], atol=1e-15) and np.allclose(c.tip([0]), [0, 1], atol=1e-15)
    assert a.tip([0.5, 0])[0] < 0 and c.tip([0.5])[0] < 0  # θ > 0 bends towards −x
    assert np.abs(a.G([0, 0])).max() < 1e-15 and abs(c.G([0])[0]) < 1e-15


def test_affine_with_theta1_zero_reduces_to_pcc() -> None:
    """At θ1 ≡ 0 (and θ̇1 = 0) the affine model's (0, 0) entries are the PCC model's terms."""
    rng = np.random.default_rng(200)
    for _ in range(8):
        a, c = both(rng)
        th0, thd0 = rng.uniform(-4, 4), rng.normal()
        Ta, Tc = a.terms([th0, 0.0], [thd0, 0.0]), c.terms([th0], [thd0])
        for key in ("B", "K", "D", "A"):
            assert abs(Ta[key][0, 0] - Tc[key][0, 0]) <= 1e-14 * abs(Tc[key][0, 0]), key
        assert abs(Ta["G"][0] - Tc["G"][0]) <= 1e-13 * max(1.0, abs(Tc["G"][0]))
        assert abs(a.C([th0, 0.0], [thd0, 0.0])[0, 0] - c.C([th0], [thd0])[0, 0]) <= 1e-13
        assert np.abs(Ta["J_tip"][:, 0] - Tc["J_tip"][:, 0]).max() <= 1e-14
        assert np.abs(a.backbone([th0, 0.0]) - c.backbone([th0])).max() <= 1e-14
        fa, fc = a.forward_kinematics([th0, 0.0]), c.forward_kinematics([th0])
        assert abs(fa["tip_angle"] - fc["tip_angle"]) < 1e-15


def test_quadrature_converges() -> None:
    """Gauss–Legendre tips against a 48-point rule, |θ0|, |θ1| ≤ 2π: the error falls by orders
    of magnitude per order step until rounding; the model's order reaches rounding level.
    Measured max errors (L = 1): order 8: 7e-7, 10: 1e-9, 12: 1e-12, 14: 4e-15, 16: 4e-15
    (and ≤ 4π: order 16: 3e-12)."""
    th = ca.SX.sym("th", 2)

    def rule(order: int) -> ca.Function:
        return ca.Function("tip", [th], [sym.affine_point(th[0], th[1], 1.0, 1.0, order)])

    rng = np.random.default_rng(210)
    pts = rng.uniform(-2 * np.pi, 2 * np.pi, (400, 2))
    ref = rule(48)
    errors = {}
    for order in (4, 6, 8, 10, 12, 14, sym.QUAD_ORDER):
        f = rule(order)
        errors[order] = max(float(np.abs(np.array(f(x)) - np.array(ref(x))).max()) for x in pts)
    for lo, hi in ((4, 6), (6, 8), (8, 10), (10, 12)):
        assert errors[hi] < 1e-2 * errors[lo]
    assert errors[8] > 1e-8  # the test is sensitive: low orders are visibly wrong
    assert errors[sym.QUAD_ORDER] < 2e-14
    # the compiled model (scaled by L) against adaptive quadrature (independent of the rule)
    a = affine()
    for x in pts[:20]:

        def alpha(s: float, x: np.ndarray = x) -> float:
            return float(x[0] * s + x[1] * s**2 / 2)

        tx = quad(lambda s, a=alpha: -math.sin(a(s)), 0, 1, epsabs=1e-14, limit=200)[0]
        ty = quad(lambda s, a=alpha: math.cos(a(s)), 0, 1, epsabs=1e-14, limit=200)[0]
        assert np.abs(a.tip(x) - np.array([tx, ty])).max() < 1e-13


def test_mass_model_with_high_order_jacobian() -> None:
    """B = m (J_tipᵀ J_tip + (D²/12) h hᵀ), h = (1, ½), with J_tip from a 48-point rule."""
    th = ca.SX.sym("th", 2)
    J48 = ca.Function("J", [th], [ca.jacobian(sym.affine_point(th[0], th[1], 1.0, 1.0, 48), th)])
    rng = np.random.default_rng(215)
    for _ in range(10):
        p = random_params(rng)
        a = affine(params=p)
        q = rng.uniform(-2 * np.pi, 2 * np.pi, 2)
        J = p.L0[0] * np.array(J48(q))
        h = np.array([1.0, 0.5])
        B = p.m[0] * (J.T @ J + p.D[0] ** 2 / 12 * np.outer(h, h))
        assert np.abs(a.B(q) - B).max() < 1e-13 * np.abs(B).max()
        assert np.abs(a.J_tip(q) - J).max() < 1e-13 * p.L0[0]


# -- closed forms ---------------------------------------------------------------------------
def test_pcc_terms_equal_closed_forms() -> None:
    """x = θ0/2, S = sinc: tip = L S (−sin x, cos x), so (docs/model.md §5, plus the thickness term)
    B = m L² (S′² + S²)/4 + m D²/12 and G = (m g L / 2)(S′ cos x − S sin x)."""
    rng = np.random.default_rng(220)
    for th0 in [0.0, 1e-9, 1e-4, *rng.uniform(-6, 6, 8)]:
        p = random_params(rng).convert(PendulumParams)
        c = pcc(params=p)
        m, L, D, g = p.m[0], p.L0[0], p.D[0], -p.g[1]
        x = th0 / 2
        S, dS = sinc_and_derivative(x)
        B = m * L**2 * (dS**2 + S**2) / 4 + m * D**2 / 12
        G = m * g * L / 2 * (dS * math.cos(x) - S * math.sin(x))
        assert abs(c.B([th0])[0, 0] - B) < 1e-14 * B
        assert abs(c.G([th0])[0] - G) < 1e-13 * m * g * L
        assert np.abs(c.tip([th0]) - L * S * np.array([-math.sin(x), math.cos(x)])).max() < 1e-15 * L


def test_affine_B_at_zero_and_G_near_zero_closed_forms() -> None:
    """At θ = 0 the tip moves along −x: J_tip(0) = −L [(½, ⅙); (0, 0)], so
    B(0) = m (L² [[¼, 1/12], [1/12, 1/36]] + (D²/12) [[1, ½], [½, ¼]]).
    Near 0, y_tip ≈ L (1 − ½ ∫₀¹ α² ds) with ∫ α² = θ0²/3 + θ0θ1/4 + θ1²/20, so
    ∂G/∂θ(0) = −m g L Γ, Γ = [[⅓, ⅛], [⅛, 1/20]] (PCC: −m g L/3)."""
    rng = np.random.default_rng(230)
    Gamma = np.array([[1 / 3, 1 / 8], [1 / 8, 1 / 20]])
    for _ in range(5):
        a, c = both(rng)
        m, L, D, g = a.params.m[0], a.params.L0[0], a.params.D[0], -a.params.g[1]
        B0 = m * (
            L**2 * np.array([[1 / 4, 1 / 12], [1 / 12, 1 / 36]])
            + D**2 / 12 * np.array([[1, 0.5], [0.5, 0.25]])
        )
        assert np.abs(a.B([0, 0]) - B0).max() < 1e-15 * np.abs(B0).max()
        assert abs(c.B([0])[0, 0] - m * (L**2 / 4 + D**2 / 12)) < 1e-15 * m * L**2
        eps = 1e-5
        dG = np.column_stack([(a.G(eps * e) - a.G(-eps * e)) / (2 * eps) for e in np.eye(2)])
        assert np.abs(dG + m * g * L * Gamma).max() < 1e-9 * m * g * L
        dGc = (c.G([eps])[0] - c.G([-eps])[0]) / (2 * eps)
        assert abs(dGc + m * g * L / 3) < 1e-9 * m * g * L
        # the model's own G at a small angle, against the linear law (second order is zero by symmetry)
        q = 1e-3 * rng.normal(size=2)
        assert np.abs(a.G(q) + m * g * L * Gamma @ q).max() < 1e-6 * m * g * L * np.abs(q).max()


def test_input_matrix_stiffness_and_damping() -> None:
    H = np.array([[1, 0.5], [0.5, 1 / 3]])
    p = AffinePendulumParams.uniform(k=4.0, beta=0.2)
    T = affine(params=p).terms([0.3, -0.2])
    assert np.allclose(T["A"], [[1.0], [0.5]], rtol=0, atol=1e-16)
    assert np.allclose(T["K"], 4 * H, rtol=0, atol=1e-15) and np.allclose(T["D"], 0.2 * H, rtol=0, atol=1e-16)
    Tc = pcc(params=p.convert(PendulumParams)).terms([0.3])
    assert Tc["A"].shape == (1, 1) and Tc["A"][0, 0] == 1 and Tc["K"][0, 0] == 4 and Tc["D"][0, 0] == 0.2


# -- structure of the dynamics --------------------------------------------------------------
@pytest.mark.parametrize("kind", ["affine", "pcc"])
def test_structure_skew_velocity_term_power(kind: str) -> None:
    rng = np.random.default_rng(240)
    for _ in range(4):
        a, c = both(rng)
        r: Model = a if kind == "affine" else c
        n = r.nq
        q, qd = rng.uniform(-3, 3, n), rng.normal(size=n)
        B = r.B(q)
        assert np.abs(B - B.T).max() <= 1e-15 * np.abs(B).max() and np.linalg.eigvalsh(B).min() > 0
        eps = 1e-6
        Bdot = (r.B(q + eps * qd) - r.B(q - eps * qd)) / (2 * eps)
        C = r.C(q, qd)
        S = Bdot - 2 * C
        for _ in range(5):
            sigma = rng.normal(size=n)
            assert abs(sigma @ S @ sigma) < 1e-7 * np.abs(Bdot).max() * sigma @ sigma
        T = r.terms(q, qd)
        assert np.abs(T["Cqd"] - C @ qd).max() < 1e-12 * max(1.0, np.abs(C @ qd).max())
        # power balance dE/dt = q̇ᵀ(A τ + J_tipᵀ f − D q̇)
        tau, f = rng.normal(size=1), rng.normal(size=2)
        qdd = r.forward_dynamics(q, qd, tau, f)
        E = [r.energy(q + s * eps * qd, qd)["E"] for s in (1, -1)]
        dE = (E[0] - E[1]) / (2 * eps) + qd @ B @ qdd
        power = qd @ (T["A"] @ tau + T["J_tip"].T @ f - T["D"] @ qd)
        assert abs(dE - power) < 1e-6 * max(1.0, abs(power))
        # J_tip is the tip's Jacobian (the external force's point of application)
        Jfd = np.column_stack([(r.tip(q + eps * e) - r.tip(q - eps * e)) / (2 * eps) for e in np.eye(n)])  # type: ignore[attr-defined]
        assert np.abs(T["J_tip"] - Jfd).max() < 1e-8


# -- stability of the upright equilibrium ---------------------------------------------------
def test_upright_stability_by_linearization() -> None:
    """Scenario 2 (m = 1 kg, L = 1 m, g = 9.81): k = 1 unstable, k = 4 stable (barely:
    measured poles −441, −40.1, −0.151 ± 0.373j), and the boundary found by bisection on k
    is k = (13 + 2√31)/60 m g L (PCC pendulum: m g L/3)."""
    mgL = 9.81
    base = AffinePendulumParams.uniform()
    p1 = control.poles(linearization(affine(params=base.replace(k=1.0))))
    p4 = control.poles(linearization(affine(params=base.replace(k=4.0))))
    assert np.max(p1.real) > 2.0  # measured 2.854
    assert np.max(p4.real) < -0.1  # measured −0.151
    for model_of, rho in (
        (lambda k: affine(params=base.replace(k=k)), RHO_AFFINE),
        (lambda k: pcc(params=base.convert(PendulumParams).replace(k=k)), RHO_PCC),
    ):
        lo, hi = 0.5, 8.0  # unstable, stable
        assert max_real_pole(model_of(lo)) > 0 > max_real_pole(model_of(hi))
        while hi - lo > 1e-7:
            mid = (lo + hi) / 2
            lo, hi = (mid, hi) if max_real_pole(model_of(mid)) > 0 else (lo, mid)
        assert abs(hi / mgL - rho) < 1e-6


def test_upright_stability_by_simulation() -> None:
    """Released near upright: k = 1 falls over at the unstable pole's rate, k = 4 returns."""
    base = AffinePendulumParams.uniform()
    a1 = affine(params=base.replace(k=1.0))
    rate = max_real_pole(a1)
    tr = a1.simulate([1e-4, 0.0], [0.0, 0.0], 2.5, 0.05)
    amp = np.abs(tr.q).max(axis=1)
    i1, i2 = 20, 40  # t = 1 s, 2 s: past the transient of the stable modes, still linear
    assert abs(math.log(amp[i2] / amp[i1]) - rate) < 0.02 * rate
    tr = a1.simulate([0.05, -0.05], [0.0, 0.0], 5.0, 0.05)
    assert np.abs(tr.q[-1]).max() > 1.0  # fell over
    a4 = affine(params=base.replace(k=4.0))
    tr = a4.simulate([0.05, -0.05], [0.0, 0.0], 30.0, 0.05)
    assert np.abs(tr.q[-100:]).max() < 0.1 * 0.05  # decays (pole −0.151; measured 1.1e-3 in the last 5 s)
    c4 = pcc(params=base.convert(PendulumParams).replace(k=4.0))
    tr = c4.simulate([0.05], [0.0], 30.0, 0.05)
    assert np.abs(tr.q[-100:]).max() < 0.1 * 0.05


# -- back-ends and integration --------------------------------------------------------------
@pytest.mark.parametrize("kind", ["affine", "pcc"])
def test_compiled_equals_fallback(kind: str) -> None:
    rng = np.random.default_rng(250)
    pa = random_params(rng)
    if kind == "affine":
        rc, rv = affine("c", pa), affine("casadi", pa)
    else:
        pp = pa.convert(PendulumParams)
        rc, rv = pcc("c", pp), pcc("casadi", pp)  # type: ignore[assignment]
    assert rc.kernels["dyn"].backend == "c" and rv.kernels["dyn"].backend == "casadi"
    n = rc.nq
    for scale in (0.0, 1e-7, 1.0, 6.0):
        q, qd = rng.uniform(-scale, scale, n), rng.normal(size=n)
        tau, f = rng.normal(size=1), rng.normal(size=2)
        a, b = rc.forward_dynamics(q, qd, tau, f), rv.forward_dynamics(q, qd, tau, f)
        assert np.abs(a - b).max() <= 1e-12 * max(1.0, np.abs(b).max())
        x, u = np.r_[q, qd], np.r_[tau, f]
        steps = (rc.kernels["step"](x, u, rc.p, 1e-3), rv.kernels["step"](x, u, rv.p, 1e-3))
        for oc, ov in zip(*steps, strict=True):
            assert np.abs(oc - ov).max() <= 1e-12 * max(1.0, np.abs(ov).max())


@pytest.mark.parametrize("kind", ["affine", "pcc"])
def test_integrator_matches_radau(kind: str) -> None:
    """k = 4, released from the paper's initial error (π/4, −π/4) (PCC: π/4) with a constant
    torque, 3 s sampled every 0.1 s, against scipy Radau (rtol 1e-10, atol 1e-12; itself
    within 1e-11 of rtol 1e-12).  Measured max |Δq|: affine 1.8e-11 rad at rtol 1e-10 and
    1.7e-7 at the default rtol 1e-6; PCC 2.5e-10 and 2.6e-6."""
    p = AffinePendulumParams.uniform(k=4.0)
    r: Model = affine(params=p) if kind == "affine" else pcc(params=p.convert(PendulumParams))
    # Radau's right-hand side from the compiled kernels (the same functions, 3x cheaper than the VM)
    rc: Model = affine("c", p) if kind == "affine" else pcc("c", p.convert(PendulumParams))
    n = r.nq
    q0 = np.array([np.pi / 4, -np.pi / 4])[:n]
    tau = [0.3]

    def f(_t: float, x: np.ndarray) -> np.ndarray:
        return np.r_[x[n:], rc.forward_dynamics(x[:n], x[n:], tau)]

    t = np.arange(31) * 0.1
    ref = solve_ivp(f, (0, t[-1]), np.r_[q0, np.zeros(n)], method="Radau", t_eval=t, rtol=1e-10, atol=1e-12)
    assert ref.success
    for settings, bound in ((IntegratorSettings(1e-10, 1e-12), 1e-9), (IntegratorSettings(), 1e-5)):
        tr = r.simulate(q0, np.zeros(n), t[-1], 0.1, tau=tau, settings=settings)
        assert np.abs(tr.q - ref.y[:n].T).max() < bound


# -- parameters -----------------------------------------------------------------------------
@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"m": [1.0, 1.0]}, r"one segment: m must have 1 entry, got 2"),
        ({"D": [0.0]}, r"Segment 1: D must be > 0 m, got 0"),
        ({"k": [-1.0]}, r"Segment 1: k must be >= 0 N·m/rad, got -1"),
        ({"g": [0.0, 0.0, -9.81]}, r"g must have 2 entries"),
    ],
)
def test_parameter_validation_messages(kwargs: dict[str, object], message: str) -> None:
    for cls in (AffinePendulumParams, PendulumParams):
        base = cls.uniform().as_dict()
        base.update(kwargs)  # type: ignore[arg-type]
        with pytest.raises(ParameterError, match=message):
            cls(**base)


def test_params_convert_and_sizes() -> None:
    p = AffinePendulumParams.uniform(k=4.0)
    c = p.convert(PendulumParams)
    assert p.nq == 2 and c.nq == 1 and np.array_equal(p.vector(), c.vector()) and p != c
    with pytest.raises(ParameterError, match="needs PendulumParams"):
        PCCPendulum(p, backend="casadi")
    with pytest.raises(ParameterError, match="one segment"):
        AffinePendulumParams.uniform(2)
