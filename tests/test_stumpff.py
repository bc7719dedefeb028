"""The Stumpff functions of softfmu/symbolic/stumpff.py: values against their series summed in
exact rational arithmetic, on both sides of the switch between series and closed forms, and
differentiation through the family against CasADi's AD of the values."""

from __future__ import annotations

from fractions import Fraction
from math import factorial

import casadi as ca
import numpy as np
import pytest

from softfmu.symbolic import stumpff

KMAX = 7
POINTS = (0.0, 1e-9, 0.3, 1.0, 3.9, stumpff.W_SWITCH, 4.1, 9.0, 30.0, 100.0)


def _exact(w: float, k: int) -> float:
    W = Fraction(w)
    return float(sum((-W) ** j / factorial(2 * j + k) for j in range(90)))


def test_values_match_the_series() -> None:
    w = ca.SX.sym("w")
    f = ca.Function("c", [w], [ca.vertcat(*stumpff.values(w, KMAX))])
    for wv in POINTS:
        got = np.asarray(f(wv)).ravel()
        for k in range(KMAX + 1):
            ref = _exact(wv, k)
            assert abs(got[k] - ref) <= 1e-13 * abs(ref), f"c_{k}({wv}) = {got[k]!r}, exactly {ref!r}"


def test_derivatives_through_the_family() -> None:
    """d/dq of an expression in c_k(w(q)) by the identity dc_k/dw = −(c_{k+1} − k c_{k+2})/2
    (first and second order) equals AD through the substituted values."""
    q, v = ca.SX.sym("q", 2), ca.SX.sym("v", 2)
    bend = q[0] ** 2 + q[1] ** 2
    fam = stumpff.Family("c", bend, ca.vertcat(2 * q[0], 2 * q[1]), KMAX)
    e = ca.vertcat(q[0] * fam[3] + fam[1], q[1] ** 2 * fam[2] - fam[0] * fam[3])
    d1 = stumpff.jacobian(e, q, [fam])
    d2 = stumpff.jtimes(d1 @ v, q, v, [fam])
    ours = ca.Function("ours", [q, v], stumpff.substitute([e, d1, d2], [fam]))
    ev = stumpff.substitute([e], [fam])[0]
    ad = ca.Function("ad", [q, v], [ev, ca.jacobian(ev, q), ca.jtimes(ca.jacobian(ev, q) @ v, q, v)])
    rng = np.random.default_rng(7)
    for scale in (0.0, 0.5, 1.5, 3.0, 6.0):  # bends on both sides of the switch (|Δ| = 2)
        qv, vv = scale * rng.uniform(-1, 1, 2), rng.normal(size=2)
        if np.isclose(qv @ qv, stumpff.W_SWITCH):
            continue  # AD through fmin/fmax is one-sided exactly at the switch
        for a, b in zip(ours(qv, vv), ad(qv, vv), strict=True):
            a, b = np.asarray(a), np.asarray(b)
            assert np.abs(a - b).max() <= 1e-13 * max(1.0, np.abs(b).max())


def test_differentiating_beyond_the_family_is_refused() -> None:
    q = ca.SX.sym("q")
    fam = stumpff.Family("c", q**2, 2 * q, 3)
    with pytest.raises(ValueError, match="c_4"):
        stumpff.jacobian(fam[3], q, [fam])
