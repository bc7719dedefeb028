"""The paper's augmented rigid robot (docs/model.md §2, eqs. (4)–(6)) as a cross-check of the
production 3D model, and the generic rigid chain (RNE, CRBA) it is built on.

Measured agreement (seeded draws below; the asserted tolerances leave a margin of ≥ 5×):
chain end frames vs PCC tips ≤ 2e-15, mass links vs arc CoMs ≤ 2e-15 (also at Δ = 1e-9 and 0);
paper vs production, relative to the largest entry, at random q: B ≤ 5e-14, C q̇ ≤ 3e-13,
G ≤ 1e-15.  Near the straight configuration the paper's C q̇ loses accuracy like 1e-15/Δ (through
J_m ~ 2/Δ) while B and G stay at rounding level; at Δ = 0 the paper's terms are undefined.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from softfmu import SoftRobot3D
from softfmu.symbolic import lagrangian, rigid

from .conftest import random_params, robot

NS = [1, 2, 4]
DELTAS = [1e-3, 1e-6, 1e-9, 0.0]


def config(
    n: int, rng: np.random.Generator, delta: float | None = None, max_delta: float = 1.2
) -> np.ndarray:
    """q (3n,) with every segment's bending Δ = delta (random in (0.05, max_delta) if None),
    random bending directions and elongations δL uniform in ±0.15 m."""
    mag = rng.uniform(0.05, max_delta, n) if delta is None else np.full(n, delta)
    a = rng.uniform(0, 2 * np.pi, n)
    q = np.zeros(3 * n)
    q[0::3], q[1::3], q[2::3] = mag * np.cos(a), mag * np.sin(a), rng.uniform(-0.15, 0.15, n)
    return q


def paper(r: SoftRobot3D, key: str, *args: np.ndarray) -> tuple[np.ndarray, ...]:
    return r.kernels[key](*args, r.p)


def stacked(R: np.ndarray) -> np.ndarray:
    """(n, 3, 3) → 3 × 3n, the layout of the kernels' rotation outputs."""
    return np.hstack(list(R))


def rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a - b).max() / np.abs(b).max())


# -- (a) kinematic and dynamic equivalence of the chain ------------------------------------
@pytest.mark.parametrize("n", NS)
@pytest.mark.parametrize("delta", [None, *DELTAS, 7.0, 11.0])
def test_chain_end_frames_and_mass_links_equal_pcc(n: int, delta: float | None) -> None:
    """End of each segment's 10 joints = PCC tip frame; mass link = arc CoM in the mid-arc frame.
    Δ = 7 and 11 (> 2π) check the atan2 form of η beyond the range of atan(x u / S)."""
    rng = np.random.default_rng(100 + n)
    for _ in range(4):
        r = robot(n, "casadi", random_params(n, rng))
        q = config(n, rng, delta)
        xi, ends, R_ends, masses, R_masses = paper(r, "paper_chain", q)
        fk = r.forward_kinematics(q)
        assert xi.shape == (10 * n,)
        scale = float(np.sum(r.params.L0))
        assert np.abs(ends.T - fk["tips"]).max() < 1e-14 * scale
        assert np.abs(R_ends - stacked(fk["R_tips"])).max() < 1e-14
        assert np.abs(masses.T - fk["coms"]).max() < 1e-14 * scale
        assert np.abs(R_masses - stacked(fk["R_mids"])).max() < 1e-14


def test_segment_map_closed_forms_and_series() -> None:
    """η, b of the smooth forms equal the paper's arccos form / b = Lγ/Δ, and the series of
    docs/model.md §2 near Δ = 0; the joint values add up to Δ/2 per half and ±φ cancel."""
    rng = np.random.default_rng(7)
    r = robot(1, "casadi", random_params(1, rng))
    L0 = float(r.params.L0[0])
    for delta in [1e-2, 0.3, 1.0, 2.5]:
        q = config(1, rng, delta)
        xi = paper(r, "paper_chain", q)[0]
        L, x = L0 + q[2], delta / 2
        S = np.sin(x) / x
        gamma = np.sqrt(1 + S * (S - 2 * np.cos(x)))
        eta = xi[3]
        assert xi[0] == pytest.approx(np.arctan2(-q[1], -q[0]), abs=1e-15)
        np.testing.assert_allclose(xi[[4, 9]], -xi[0], rtol=0, atol=0)
        np.testing.assert_allclose(xi[[1, 8]], delta / 2 - eta, rtol=1e-15, atol=1e-17)
        np.testing.assert_allclose(xi[[6]], eta, rtol=0, atol=0)
        np.testing.assert_allclose(xi[[2, 7]], L * gamma / delta, rtol=1e-11 if delta < 0.1 else 1e-14)
        if delta >= 0.3:  # the arccos form is accurate only away from Δ = 0
            assert eta == pytest.approx(np.arccos(np.sin(x) / gamma), rel=1e-12)
        else:
            assert eta == pytest.approx(delta / 6 + delta**3 / 810, rel=1e-8)
            assert xi[2] / L == pytest.approx(0.5 - delta**2 / 72 + delta**4 / 6480, rel=1e-12)


# -- (b) the paper's dynamics equal the production ones ------------------------------------
@pytest.mark.parametrize("n", NS)
@pytest.mark.parametrize("inertia", [True, False])
def test_paper_terms_equal_production(n: int, inertia: bool) -> None:
    """B = J_mᵀ B_ξ J_m, C q̇ = J_mᵀ(B_ξ J̇_m q̇ + C_ξ J_m q̇), G = J_mᵀ G_ξ equal the lumped-mass
    model (arc CoMs, mid-arc inertia) at random q away from Δ = 0, random parameters."""
    rng = np.random.default_rng(200 + n + 10 * inertia)
    worst = {"B": 0.0, "Cqd": 0.0, "G": 0.0}
    for _ in range(10):
        r = robot(n, "casadi", random_params(n, rng, inertia))
        q, qd = config(n, rng), rng.normal(size=3 * n)
        B, Cqd, G = paper(r, "paper_terms", q, qd)
        ref = r.terms(q, qd)
        for key, val in (("B", B), ("Cqd", Cqd), ("G", G)):
            worst[key] = max(worst[key], rel(val, ref[key]))
    assert worst["B"] < 2e-13, worst
    assert worst["Cqd"] < 3e-12, worst
    assert worst["G"] < 1e-14, worst


# -- (c) the rigid chain: CRBA against RNE, and against Euler–Lagrange -----------------------
@pytest.mark.parametrize("n", NS)
@pytest.mark.parametrize("inertia", [True, False])
def test_crba_equals_rne_columns(n: int, inertia: bool) -> None:
    """B_ξ (CRBA) = [ID(ξ, 0, e_j) − G_ξ]_j (RNE); symmetric positive semidefinite, of rank 3n with
    point masses and 5n − 1 with link inertia (joint 5 of segment 1 spins the first mass link
    about its own axis, where its inertia is 0); also ID = B_ξ ξ̈ + C_ξ ξ̇ + G_ξ and
    C_ξ ξ̇ = ID(ξ, ξ̇, 0) − G_ξ with gravity."""
    rng = np.random.default_rng(300 + n + 10 * inertia)
    N = 10 * n
    zero = np.zeros(N)
    r = robot(n, "casadi", random_params(n, rng, inertia))
    for from_q in (True, False):
        xi = paper(r, "paper_chain", config(n, rng))[0] if from_q else rng.uniform(-np.pi, np.pi, N)
        _, B_xi, G_xi, _ = paper(r, "paper_rigid", xi, zero, zero)
        B_rne = np.column_stack([paper(r, "paper_rigid", xi, zero, e)[0] - G_xi for e in np.eye(N)])
        scale = np.abs(B_xi).max()
        assert np.abs(B_xi - B_rne).max() < 1e-13 * scale
        assert np.abs(B_rne - B_rne.T).max() < 1e-13 * scale
        eig = np.linalg.eigvalsh(B_xi)
        assert eig.min() > -1e-13 * scale
        assert np.sum(eig > 1e-10 * scale) == (5 * n - 1 if inertia else 3 * n)

        xid, xidd = rng.normal(size=N), rng.normal(size=N)
        tau, _, _, Cxi_xid = paper(r, "paper_rigid", xi, xid, xidd)
        tau_v = paper(r, "paper_rigid", xi, xid, zero)[0]
        assert np.abs(tau - (B_xi @ xidd + Cxi_xid + G_xi)).max() < 1e-12 * np.abs(tau).max()
        assert np.abs(Cxi_xid - (tau_v - G_xi)).max() < 1e-12 * max(1.0, np.abs(Cxi_xid).max())


def _random_chain(rng: np.random.Generator) -> rigid.Chain:
    """A chain of 7 random joints and 5 links (one on the base, two on one frame) with random
    CoM offsets and full inertia tensors, to exercise what the augmented robot does not."""
    kinds, axes = rng.choice(["R", "P"], 7), rng.choice(["x", "y", "z"], 7)
    joints = [rigid.Joint(str(k), str(a)) for k, a in zip(kinds, axes, strict=True)]  # type: ignore[arg-type]
    links = []
    for frame in (0, 2, 4, 4, 7):
        A = rng.normal(size=(3, 3))
        links.append(
            rigid.Link(
                frame, ca.SX(rng.uniform(0.5, 2)), ca.SX(rng.normal(size=3)), ca.SX(A @ A.T + np.eye(3))
            )
        )
    return rigid.Chain(joints, links)


def test_rigid_chain_equals_euler_lagrange() -> None:
    """RNE/CRBA of a generic chain = the Euler–Lagrange terms by automatic differentiation
    (:mod:`softfmu.symbolic.lagrangian`) of the same links' positions and orientations."""
    rng = np.random.default_rng(400)
    for _ in range(3):
        ch = _random_chain(rng)
        N = ch.n
        xi, xid, g = ca.SX.sym("xi", N), ca.SX.sym("xid", N), ca.SX.sym("g", 3)
        fr = ch.frames(xi)
        pos = ch.link_positions(xi)
        mech = lagrangian.Mechanics(
            q=xi,
            qd=xid,
            p=g,
            masses=[lagrangian.PointMass(lk.mass, c) for lk, c in zip(ch.links, pos, strict=True)],
            gravity=g,
            K=ca.SX.zeros(N, N),
            D=ca.SX.zeros(N, N),
            A=ca.SX.zeros(N, 0),
            tips=[],
            bodies=[lagrangian.Body(lk.inertia, fr[lk.frame].R) for lk in ch.links],
        )
        el = lagrangian.dynamics(mech)
        f = ca.Function(
            "f",
            [xi, xid, g],
            [
                ch.inertia_matrix(xi),
                ch.velocity_term(xi, xid),
                ch.gravity_vector(xi, g),
                el.B,
                el.Cqd,
                el.G,
            ],
        )
        for _ in range(3):
            B, C, G, B_el, C_el, G_el = (np.array(v) for v in f(*(rng.normal(size=s) for s in (N, N, 3))))
            assert rel(B, B_el) < 1e-13
            assert rel(C, C_el) < 1e-12
            assert rel(G, G_el) < 1e-13


# -- (d) J_m is unbounded at the straight configuration, B is not ----------------------------
@pytest.mark.parametrize("n", [1, 2, 4])
def test_J_m_grows_like_2_over_delta_while_B_stays_bounded(n: int) -> None:
    """The paper's Prop. 1 assumes ‖J_m‖ < 1.  In fact ‖J_m‖₂ = 2/Δ for small Δ (the four ±φ
    joints move at ±1/Δ under a tangential q̇), so J_m is unbounded near the straight
    configuration and undefined at Δ = 0, while B = J_mᵀ B_ξ J_m stays bounded: it equals the
    production B, which is smooth and tends to its value at Δ = 0."""
    rng = np.random.default_rng(500 + n)
    r = robot(n, "casadi", random_params(n, rng))
    q0 = config(n, rng, 0.0)
    B0 = r.B(q0)
    direction = np.zeros(3 * n)
    a = rng.uniform(0, 2 * np.pi, n)
    direction[0::3], direction[1::3] = np.cos(a), np.sin(a)
    for delta in [1e-2, 1e-4, 1e-6, 1e-8]:
        q = q0 + delta * direction
        J_m, _ = paper(r, "paper_J_m", q, np.zeros(3 * n))
        assert np.linalg.norm(J_m, 2) * delta / 2 == pytest.approx(1.0, rel=1e-12)
        tangential = np.zeros(3 * n)
        tangential[0::3], tangential[1::3] = -np.sin(a), np.cos(a)  # unit per segment
        assert np.linalg.norm(J_m @ tangential) == pytest.approx(2 / delta * np.sqrt(n), rel=1e-12)
        B = paper(r, "paper_terms", q, rng.normal(size=3 * n))[0]
        assert rel(B, r.B(q)) < 1e-13
        assert np.abs(B - B0).max() < 10 * delta * np.abs(B0).max()
    J_m, _ = paper(r, "paper_J_m", q0, np.zeros(3 * n))
    B = paper(r, "paper_terms", q0, np.zeros(3 * n))[0]
    assert not np.all(np.isfinite(J_m)) and not np.all(np.isfinite(B))
    assert np.all(np.isfinite(B0))


def test_velocity_term_accuracy_degrades_like_one_over_delta() -> None:
    """The paper's C q̇ is a difference of terms of size ~ 1/Δ² (J̇_m) and 1/Δ (J_m): its error
    against the production C q̇ grows like ε/Δ (measured ≈ 1e-15/Δ relative, n = 1, 2, 4)."""
    rng = np.random.default_rng(600)
    n = 2
    for delta in [1e-3, 1e-6, 1e-9]:
        err = 0.0
        for _ in range(5):
            r = robot(n, "casadi", random_params(n, rng))
            q, qd = config(n, rng, delta), rng.normal(size=3 * n)
            err = max(err, rel(paper(r, "paper_terms", q, qd)[1], r.terms(q, qd)["Cqd"]))
        assert err < 5e-14 / delta
