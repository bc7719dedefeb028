"""The Stumpff functions c_k(w) = Σ_j (−w)^j / (2j + k)! and derivatives through them.

With x = √w: c_0 = cos x, c_1 = sin x / x, c_2 = (1 − cos x)/x², c_3 = (x − sin x)/x³, so the
constant-curvature maps of :mod:`.pcc3d` are polynomials in (Δx, Δy, L) and these: sinc Δ = c_1,
½ sinc²(Δ/2) = c_2, g(Δ) = c_3 (w = Δ²).  Two identities make the family cheap:

* c_k = 1/k! − w c_{k+2}, so one series pair (the two highest needed) gives all the others at
  small w, and the closed forms give them at large w by c_{k+2} = (1/k! − c_k)/w;
* dc_k/dw = −(c_{k+1} − k c_{k+2})/2, so derivatives stay in the family.

:class:`Family` evaluates c_0 … c_kmax at one w once, as SX symbols in the expressions built from
it; :meth:`Family.jacobian` differentiates through them by the identity above (instead of AD
through the piecewise series and closed forms, which costs several times more), and
:meth:`Family.values` substitutes the values at the end.
"""

from __future__ import annotations

from math import factorial

import casadi as ca

from ..errors import GenerationError

SX = ca.SX

#: series below this w (|x| < 2), closed forms above; 13 terms keep the series' truncation
#: error at the switch below 1e-17 relative for every k used
W_SWITCH = 4.0
_TERMS = 13


def _series(w: SX, k: int) -> SX:
    out: SX = SX((-1) ** (_TERMS - 1) / factorial(2 * (_TERMS - 1) + k))
    for j in range(_TERMS - 2, -1, -1):
        out = out * w + (-1) ** j / factorial(2 * j + k)
    return out


def values(w: SX, kmax: int) -> list[SX]:
    """c_0(w) … c_kmax(w) (kmax ≥ 1), finite with finite derivatives at every w ≥ 0: the
    series branch at fmin(w, W_SWITCH), the closed forms at fmax(w, W_SWITCH)."""
    ws = ca.fmin(w, W_SWITCH)
    small = [SX(0)] * (kmax + 1)
    small[kmax], small[kmax - 1] = _series(ws, kmax), _series(ws, kmax - 1)
    for k in range(kmax - 2, -1, -1):
        small[k] = 1.0 / factorial(k) - ws * small[k + 2]
    wl = ca.fmax(w, W_SWITCH)
    x = ca.sqrt(wl)
    large = [ca.cos(x), ca.sin(x) / x]
    for k in range(2, kmax + 1):
        large.append((1.0 / factorial(k - 2) - large[k - 2]) / wl)
    return [ca.if_else(w < W_SWITCH, s, big) for s, big in zip(small, large, strict=True)]


class Family:
    """c_0 … c_kmax at w(q) as symbols (index them: ``fam[k]``), with w's gradient dw/dq."""

    def __init__(self, name: str, w: SX, dw_dq: SX, kmax: int) -> None:
        self.c = SX.sym(name, kmax + 1)
        self.name, self.w, self.kmax = name, w, kmax
        rows = []
        for k in range(kmax + 1):
            if k + 2 <= kmax:
                rows.append(-(self.c[k + 1] - k * self.c[k + 2]) / 2 * dw_dq.T)
            else:  # needs c_{kmax+1}: :func:`jacobian` refuses expressions in these
                rows.append(SX.zeros(1, dw_dq.numel()))
        self.dc_dq = ca.vertcat(*rows)

    def __getitem__(self, k: int) -> SX:
        return self.c[k]

    def values(self) -> list[SX]:
        return values(self.w, self.kmax)


def _check(e: SX, families: list[Family]) -> None:
    for fam in families:
        if ca.depends_on(e, fam.c[fam.kmax - 1 : fam.kmax + 1]):
            raise GenerationError(f"Differentiating needs c_{fam.kmax + 1}: raise kmax of {fam.name}.")


def jacobian(e: SX, q: SX, families: list[Family]) -> SX:
    """d e / d q with the families' symbols as functions of q (their chain rule)."""
    _check(e, families)
    out = ca.jacobian(e, q)
    for fam in families:
        out = out + ca.jacobian(e, fam.c) @ fam.dc_dq
    return out


def jtimes(e: SX, q: SX, v: SX, families: list[Family]) -> SX:
    """(d e / d q) v, in forward mode."""
    _check(e, families)
    out = ca.jtimes(e, q, v)
    for fam in families:
        out = out + ca.jtimes(e, fam.c, fam.dc_dq @ v)
    return out


def substitute(exprs: list[SX], families: list[Family]) -> list[SX]:
    """The expressions with the families' symbols replaced by their values."""
    syms = [f.c for f in families]
    vals = [ca.vertcat(*f.values()) for f in families]
    return list(ca.substitute(exprs, syms, vals))
