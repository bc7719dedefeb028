"""Controllers, references and the actuation inverse (softfmu.control)."""

from __future__ import annotations

import control as ct
import numpy as np
import pytest

from softfmu import (
    LQR,
    ActuationInverse,
    ComputedTorque,
    ParameterError,
    PCCPendulum,
    PDPlus,
    PendulumParams,
    PlanarParams,
    PlanarPCC,
    Reference,
    ReferenceChannel,
    Robot3DParams,
    SlotineLi,
    StateError,
)

from .conftest import Bdot, random_params, robot


def _signals(rng: np.random.Generator, n: int) -> tuple[np.ndarray, ...]:
    return tuple(rng.uniform(-0.6, 0.6, n) for _ in range(5))


# -- references --------------------------------------------------------------------------
@pytest.mark.parametrize(
    "ch",
    [
        ReferenceChannel("sine", amplitude=0.7, omega=1.3, phase=0.4, offset=-0.2),
        ReferenceChannel("smooth_step", amplitude=0.5, offset=0.1, start=0.3, duration=0.8),
        ReferenceChannel("constant", offset=0.25),
    ],
)
def test_reference_derivatives_are_consistent(ch: ReferenceChannel) -> None:
    t, d = np.linspace(0.0, 2.0, 41), 1e-6
    for tk in t:
        q0, v0, a0 = ch(tk)
        qp, vp, _ = ch(tk + d)
        qm, vm, _ = ch(tk - d)
        assert (qp - qm) / (2 * d) == pytest.approx(v0, abs=1e-6)
        assert (vp - vm) / (2 * d) == pytest.approx(a0, abs=1e-4)  # kink in the jerk at the step ends


def test_smooth_step_endpoints() -> None:
    ch = ReferenceChannel("smooth_step", amplitude=2.0, offset=1.0, start=1.0, duration=2.0)
    assert ch(0.0) == (1.0, 0.0, 0.0)
    assert ch(3.5) == pytest.approx((3.0, 0.0, 0.0))
    assert ch(2.0)[0] == pytest.approx(2.0)


def test_reference_bad_input_names_the_rule() -> None:
    with pytest.raises(ParameterError, match="kind must be one of"):
        ReferenceChannel("square")
    with pytest.raises(ParameterError, match="duration must be > 0"):
        ReferenceChannel("smooth_step", duration=0.0)
    with pytest.raises(ParameterError, match="omega must be finite"):
        ReferenceChannel("sine", omega=float("nan"))
    q, qd, qdd = Reference.constant([1.0, 2.0]).sample(5.0)
    assert q.tolist() == [1.0, 2.0] and not qd.any() and not qdd.any()


# -- actuation inverse -------------------------------------------------------------------
def test_actuation_inverse_is_exact_when_well_conditioned() -> None:
    rng = np.random.default_rng(1)
    A = np.eye(4) + 0.3 * rng.normal(size=(4, 4))
    v = rng.normal(size=4)
    tau, singular = ActuationInverse().solve(A, v)
    assert not singular
    assert np.allclose(A @ tau, v, rtol=0, atol=1e-13)


def test_actuation_inverse_is_continuous_and_finite_through_the_singularity() -> None:
    inv = ActuationInverse(eps=1e-2, mu_max=1e-2)
    v = np.array([1.0, 1.0])
    taus = []
    for s in np.linspace(2e-2, 0.0, 401):
        tau, _ = inv.solve(np.diag([1.0, s]), v)
        taus.append(tau)
    taus_a = np.array(taus)
    assert np.all(np.isfinite(taus_a))
    assert np.abs(np.diff(taus_a, axis=0)).max() < 1.0  # no jump
    assert taus_a[-1][1] == 0.0 and taus_a[-1][0] == 1.0  # the regular direction stays exact
    s = np.linspace(2e-2, 0.0, 401)
    expected = np.where(s >= 1e-2, 1 / np.maximum(s, 1e-300), s / 1e-4)  # gain s/ε² below ε
    assert np.allclose(taus_a[:, 1], expected, rtol=1e-12, atol=1e-12)


def test_controller_at_singular_actuation_3d() -> None:
    """Δ_1 = π makes det A_1 = sinc² π = 0: τ stays finite and the flag says so."""
    m = robot(2, "c", Robot3DParams.uniform(2, inertia=0.1))
    c = SlotineLi(m, 1.0, 1.0, 0.5, pi_hat0=m.pi())
    q = np.zeros(6)
    q[0] = np.pi
    A = m.A(q)
    assert np.linalg.svd(A, compute_uv=False)[-1] < 1e-12
    out = c.output(q, np.zeros(6), np.full(6, 0.1), np.zeros(6), np.zeros(6))
    assert out.singular and np.all(np.isfinite(out.tau))
    near = q.copy()
    for delta in (1e-3, 1e-5, 1e-7):  # continuous: the difference shrinks with the distance
        near[0] = np.pi - delta
        out_near = c.output(near, np.zeros(6), np.full(6, 0.1), np.zeros(6), np.zeros(6))
        assert np.abs(out_near.tau - out.tau).max() < 2e3 * delta * (1 + np.abs(out.tau).max())


# -- Slotine–Li ----------------------------------------------------------------------------
@pytest.mark.parametrize("n", [1, 2])
def test_slotine_li_law_with_exact_parameters(n: int) -> None:
    """With π̂ = π(p): A τ = B q̈_r + C q̇_r + G + K q + D q̇_r + K_d σ, and the update is
    h K_π Yᵀσ."""
    rng = np.random.default_rng(10 + n)
    m = robot(n, "c", random_params(n, rng))
    nq = 3 * n
    Lam, Kd = rng.uniform(0.5, 3, nq), rng.uniform(0.5, 3, nq)
    K_pi = rng.uniform(0.1, 1.0, len(m.regressor_columns))
    c = SlotineLi(m, Lam, Kd, K_pi, pi_hat0=m.pi())
    q, qd, q_d, qd_d, qdd_d = _signals(rng, nq)
    out = c.step(q, qd, q_d, qd_d, qdd_d, 0.01)
    e = q_d - q
    qdr, qddr = qd_d + Lam * e, qdd_d + Lam * (qd_d - qd)
    sigma = qdr - qd
    t = m.terms(q, qd)
    rhs = t["B"] @ qddr + m.C(q, qd) @ qdr + t["G"] + t["K"] @ q + t["D"] @ qdr + Kd * sigma
    assert np.allclose(t["A"] @ out.tau, rhs, rtol=1e-10, atol=1e-10)
    Y = m.regressor(q, qd, qdr, qddr)
    assert np.allclose(c.pi_hat, m.pi() + 0.01 * K_pi * (Y.T @ sigma), rtol=1e-12, atol=1e-12)
    assert np.allclose(out.e, e) and np.allclose(out.sigma, sigma)


@pytest.mark.parametrize("n", [1, 2])
def test_lyapunov_derivative_is_negative_semidefinite(n: int) -> None:
    """Theorem 1's V = ½σᵀBσ + ½π̃ᵀK_π⁻¹π̃ has V̇ = −σᵀ(K_d + D)σ for any π̂ (continuous law):
    checked at random states with the plant's forward dynamics and a finite-difference Ḃ."""
    rng = np.random.default_rng(20 + n)
    p = random_params(n, rng)
    m = robot(n, "c", p)
    nq = 3 * n
    Lam, Kd = rng.uniform(0.5, 3, nq), rng.uniform(0.5, 3, nq)
    npi = len(m.regressor_columns)
    K_pi = rng.uniform(0.1, 1.0, npi)
    pi_hat = m.pi() * (1 + rng.uniform(-0.5, 0.5, npi))
    c = SlotineLi(m, Lam, Kd, K_pi, pi_hat0=pi_hat)
    for _ in range(3):
        q, qd, q_d, qd_d, qdd_d = _signals(rng, nq)
        out = c.output(q, qd, q_d, qd_d, qdd_d)
        sigma = out.sigma
        qddr = qdd_d + Lam * (qd_d - qd)
        qdd = m.forward_dynamics(q, qd, out.tau)
        sigma_dot = qddr - qdd
        B_dot = Bdot(m, q, qd)
        Y = m.regressor(q, qd, qd_d + Lam * (q_d - q), qddr)
        pi_dot = K_pi * (Y.T @ sigma)
        pi_tilde = pi_hat - m.pi()
        V_dot = sigma @ m.B(q) @ sigma_dot + 0.5 * sigma @ B_dot @ sigma + pi_tilde @ (pi_dot / K_pi)
        expected = -sigma @ (Kd * sigma + m.D @ sigma)
        assert V_dot == pytest.approx(expected, rel=1e-6, abs=1e-8)
        assert expected < 0


def test_pendulum_controller_variants() -> None:
    m = PCCPendulum(PendulumParams.uniform(k=4.0))
    auto = SlotineLi(m, 0.1, 0.1, 0.05)
    text = SlotineLi(m, 0.1, 0.1, 0.05, variant="text")
    assert auto.n_pi == len(m.regressor_names("auto"))
    assert text.n_pi == len(m.regressor_names("text")) == 4
    args = (np.array([0.3]), np.array([0.1]), np.zeros(1), np.zeros(1), np.zeros(1))
    assert auto.output(*args).tau.shape == (1,)
    # π̂ = 0: only K_d σ is left; both variants agree
    assert auto.output(*args).tau == pytest.approx(text.output(*args).tau)
    with pytest.raises(ParameterError, match="no regressor variant 'text'"):
        SlotineLi(robot(1, "c"), 1.0, 1.0, 1.0, variant="text")


def test_controller_input_and_gain_errors_name_the_culprit() -> None:
    m = robot(1, "c")
    with pytest.raises(ParameterError, match=r"Kd\[2\] must be > 0, got -1\.$"):
        SlotineLi(m, 1.0, [1.0, -1.0, 1.0], 1.0)
    with pytest.raises(ParameterError, match="Lambda must have 1 or 3 entries"):
        SlotineLi(m, [1.0, 2.0], 1.0, 1.0)
    with pytest.raises(ParameterError, match="K_pi"):
        SlotineLi(m, 1.0, 1.0, -0.1)
    c = SlotineLi(m, 1.0, 1.0, 1.0)
    z = np.zeros(3)
    with pytest.raises(StateError, match=r"^Controller input qd\[2\] is not finite"):
        c.output(z, [0.0, np.nan, 0.0], z, z, z)
    with pytest.raises(ParameterError, match="step h must be > 0"):
        c.step(z, z, z, z, z, 0.0)


def test_state_roundtrip_and_reset() -> None:
    m = robot(1, "c")
    c = SlotineLi(m, 1.0, 1.0, 1.0)
    rng = np.random.default_rng(3)
    sig = _signals(rng, 3)
    c.step(*sig, 0.01)
    saved = c.state
    first = c.step(*sig, 0.01).tau
    c.set_state(saved)
    assert np.array_equal(c.step(*sig, 0.01).tau, first)
    c.reset()
    assert not c.pi_hat.any()
    with pytest.raises(StateError, match="^Controller state has 2 entries"):
        c.set_state(np.zeros(2))


# -- baselines -----------------------------------------------------------------------------
def test_pd_plus_is_slotine_li_frozen_at_nominal() -> None:
    rng = np.random.default_rng(4)
    m = robot(2, "c", random_params(2, rng))
    pd = PDPlus(m, 2.0, 1.5)
    sl = SlotineLi(m, 2.0, 1.5, 0.0, pi_hat0=m.pi())
    sig = _signals(rng, 6)
    assert np.allclose(pd.step(*sig, 0.01).tau, sl.step(*sig, 0.01).tau, rtol=1e-14, atol=1e-14)
    assert np.array_equal(pd.pi_hat, m.pi())


def test_computed_torque_imposes_the_error_dynamics() -> None:
    rng = np.random.default_rng(5)
    m = robot(2, "c", random_params(2, rng))
    Kp, Kv = rng.uniform(1, 5, 6), rng.uniform(1, 5, 6)
    c = ComputedTorque(m, Kp, Kv)
    q, qd, q_d, qd_d, qdd_d = _signals(rng, 6)
    tau = c.output(q, qd, q_d, qd_d, qdd_d).tau
    qdd = m.forward_dynamics(q, qd, tau)
    assert np.allclose(qdd, qdd_d + Kv * (qd_d - qd) + Kp * (q_d - q), rtol=1e-8, atol=1e-8)


def test_lqr_gain_is_python_control_dlqr_and_stabilizes() -> None:
    from softfmu.control.baselines import linearize
    from softfmu.sim.stability import loop_stability

    m = PlanarPCC(PlanarParams.uniform(2, m=0.05, L0=0.2, k=0.5, beta=0.2))
    h = 0.01
    c = LQR(m, h, Q_q=10.0, Q_qd=0.1, R=1.0)
    F, G, u_star = linearize(m, np.zeros(2))
    sysd = ct.c2d(ct.ss(F, G, np.eye(4), np.zeros((4, 2))), h, "zoh")
    K, _, _ = ct.dlqr(sysd.A, sysd.B, np.diag([10, 10, 0.1, 0.1]), np.eye(2))
    assert np.allclose(c.K, K, rtol=1e-10, atol=1e-12)
    st = loop_stability(m, c, h, scheme="gauss-seidel")
    assert st.stable and st.equilibrium_residual < 1e-12
    # the gradient matches the model's: F = ∂f/∂x at the rest state
    d = 1e-5
    x = np.zeros(2)
    x[0] = d
    fwd = m.forward_dynamics(x, np.zeros(2), u_star)
    assert np.allclose(fwd / d, F[2:, 0], rtol=1e-3, atol=1e-6)


def test_actuation_fast_path_bound_never_exceeds_the_smallest_singular_value() -> None:
    rng = np.random.default_rng(8)
    for n in (2, 3, 6, 12):
        for _ in range(50):
            A = rng.normal(size=(n, n)) * rng.uniform(0.01, 3, n)
            s = np.linalg.svd(A, compute_uv=False)
            bound = abs(np.linalg.det(A)) / (np.sum(A * A) / (n - 1)) ** ((n - 1) / 2)
            assert bound <= s[-1] * (1 + 1e-12)


def test_vectorized_reference_equals_its_channels() -> None:
    chans = [
        ReferenceChannel("sine", amplitude=0.7, omega=1.3, phase=0.4, offset=-0.2),
        ReferenceChannel("smooth_step", amplitude=0.5, offset=0.1, start=0.3, duration=0.8),
        ReferenceChannel("constant", offset=0.25),
    ]
    ref = Reference(chans)
    for t in np.linspace(-1.0, 3.0, 57):
        got = np.array(ref.sample(float(t)))
        want = np.array([ch(float(t)) for ch in chans]).T
        assert np.array_equal(got, want)  # bit for bit: both are the libm evaluation
    # the block form the closed loop uses: row k is sample(t_k), bit for bit
    ts = 0.1 + np.arange(57) * 0.0731
    block = ref.sample_block(ts)
    for k, t in enumerate(ts):
        for got_k, want_k in zip(block, ref.sample(float(t)), strict=True):
            assert np.array_equal(got_k[k], want_k)


def test_reference_is_the_libm_evaluation_a_c_twin_makes() -> None:
    """q_d = c + a·sin(ω t + φ), q̇_d = (a ω)·cos(·), q̈_d = (−a ω ω)·sin(·) with libm's sin and cos
    (called here through ctypes, as C code would), bit for bit over 20 000 samples."""
    import ctypes
    import ctypes.util

    libm = ctypes.CDLL(ctypes.util.find_library("m"))
    libm.sin.restype = libm.cos.restype = ctypes.c_double
    libm.sin.argtypes = libm.cos.argtypes = [ctypes.c_double]
    chans = [
        ReferenceChannel("sine", amplitude=0.2, omega=0.5 + 0.1 * i, phase=0.7854 * i) for i in range(12)
    ]
    ref = Reference(chans)
    for t in np.arange(0.0, 100.0, 0.005):
        q, qd, qdd = ref.sample(float(t))
        for i, ch in enumerate(chans):
            arg = ch.omega * float(t) + ch.phase
            a, w = ch.amplitude, ch.omega
            s, c = libm.sin(arg), libm.cos(arg)
            assert (q[i], qd[i], qdd[i]) == (ch.offset + a * s, a * w * c, -(a * w) * w * s)
