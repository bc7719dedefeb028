"""The regressor Y(q, q̇, q̇_r, q̈_r) built automatically from a model (model.md §5).

With every physical parameter unknown (masses m_i, rest lengths L0_j, link inertias, stiffness
and damping per coordinate), the dynamics are linear in parameter *products*:

* each mass position is affine in the rest lengths, p_i = Σ_j L0_j a_ij(q) + c_i(q), so the
  kinetic energy is a sum of m_i L0_j L0_k, m_i L0_j and m_i times quadratic forms ½ q̇ᵀ M q̇;
* a body's rotational inertia I_i = c · Π_k p_k^e_k · S gives the column c · (½ ω_iᵀ S ω_i) for
  the product Π_k p_k^e_k (S its constant shape, e.g. diag(1, 1, 0); c a number).  Usually the
  product is one parameter ("inertia[3]"); the soft pendulum's tip body m D²/12 is the product
  m·D·D with c = 1/12 (named ``m[1]*D[1]*D[1]``, D the thickness): D only ever enters as m D²,
  so m D² — not D — is what a linear parameterization can identify.  The exponents and c are
  found numerically and checked (:func:`_monomial`); an inertia that is no such product gets
  one column for the whole expression (named ``I_body<k>``);
* the potential is a sum of m_i |g| L0_j and m_i |g| times −ĝᵀ a_ij, −ĝᵀ c_i (ĝ = g/|g| known);
* K q and D q̇_r are linear in the stiffness and damping entries.

A kinetic basis term ½ q̇ᵀ M q̇ contributes the column M q̈_r + C_M(q, q̇) q̇_r with C_M the
Christoffel matrix of M:  M q̈_r + ½[∂(M q̇_r)/∂q q̇ + ∂(M q̇)/∂q q̇_r − ∇_q(q̇ᵀ M q̇_r)];
a potential U gives ∇U.  Hence  Y π(p) = B q̈_r + C q̇_r + G + K q + D q̇_r  exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..errors import ParameterError
from ..params import ModelParams
from .lagrangian import Mechanics, body_angular_jacobian
from .params import views

SX = ca.SX


class _Vectors:
    """Distinct position-like vectors a(q) with their Jacobian J = ∂a/∂q and the
    "reference acceleration" α = J q̈_r + ∂²a[q̇, q̇_r] (the mixed second directional derivative).

    For M = J_aᵀ J_b + J_bᵀ J_a the Christoffel column is J_aᵀ α_b + J_bᵀ α_a, and for
    M = J_aᵀ J_a it is J_aᵀ α_a: the whole kinetic part of Y needs only these per-vector terms.
    Vectors equal as functions (checked at random q; e.g. ∂p_i/∂L0_j is the same for every mass
    i > j) are computed once.  J and α are formed on first use (:meth:`RegressorParts.products`
    needs neither).
    """

    def __init__(self, q: SX, qd: SX, qdr: SX, qddr: SX) -> None:
        self.q, self.qd, self.qdr, self.qddr = q, qd, qdr, qddr
        self.exprs: list[SX] = []
        self._J: list[SX] = []
        self._alpha: list[SX] = []
        self._samples: list[np.ndarray] = []
        rng = np.random.default_rng(12345)
        self._q_samples = [rng.uniform(-1.2, 1.2, q.numel()) for _ in range(3)]

    def index(self, a: SX) -> int:
        f = ca.Function("a", [self.q], [a])
        sample = np.concatenate([np.array(f(x)).ravel() for x in self._q_samples])
        for k, other in enumerate(self._samples):
            if other.shape == sample.shape and np.abs(other - sample).max() <= 1e-14 * (
                1 + np.abs(sample).max()
            ):
                return k
        self.exprs.append(a)
        self._samples.append(sample)
        return len(self.exprs) - 1

    def _derive(self) -> None:
        for a in self.exprs[len(self._J) :]:
            J = ca.jacobian(a, self.q)
            self._J.append(J)
            self._alpha.append(J @ self.qddr + ca.jtimes(ca.jtimes(a, self.q, self.qd), self.q, self.qdr))

    @property
    def J(self) -> list[SX]:
        self._derive()
        return self._J

    @property
    def alpha(self) -> list[SX]:
        self._derive()
        return self._alpha

    def column(self, a: int, b: int) -> SX:
        if a == b:
            return self.J[a].T @ self.alpha[a]
        return self.J[a].T @ self.alpha[b] + self.J[b].T @ self.alpha[a]


@dataclass(frozen=True)
class Pair:
    """The kinetic column of M = J_aᵀ J_b + J_bᵀ J_a (M = J_aᵀ J_a when a = b) times coef:
    coef (J_aᵀ α_b + J_bᵀ α_a), or coef J_aᵀ α_a (a, b: indices into :class:`_Vectors`)."""

    a: int
    b: int
    coef: float = 1.0


@dataclass(frozen=True)
class Weight:
    """The potential column −J_aᵀ ĝ of a vector a (ĝ the known gravity direction)."""

    a: int


@dataclass(frozen=True)
class Linear:
    """Any other column, given whole (stiffness, damping, a general rotational inertia)."""

    col: SX


Term = Pair | Weight | Linear


@dataclass
class RegressorParts:
    """Y's columns as terms over the distinct vectors ``vecs`` (:class:`Pair`, :class:`Weight`,
    :class:`Linear`), the matching entries of π(p) and their names.

    :attr:`columns` forms Y (nq × n_π entries, each a sum over the chain: O(n⁴) for the 3D
    robot); :meth:`products` gives Y π̂ and Yᵀσ without forming Y (O(n³))."""

    terms: list[Term]
    pi: list[SX]
    names: list[str]
    vecs: _Vectors
    gdir: SX

    @property
    def columns(self) -> list[SX]:
        v = self.vecs
        out = []
        for t in self.terms:
            if isinstance(t, Pair):
                out.append(t.coef * v.column(t.a, t.b))
            elif isinstance(t, Weight):
                out.append(-v.J[t.a].T @ self.gdir)
            else:
                out.append(t.col)
        return out

    def products(self, pi_hat: SX, sigma: SX) -> tuple[SX, SX]:
        """(Y π̂, Yᵀ σ) from the vectors' directional derivatives alone.

        With a(q) every distinct vector stacked, α = ∂a q̈_r + ∂²a[q̇, q̇_r] and s = ∂a σ (forward
        mode), a Pair's entry of Yᵀσ is coef (s_a·α_b + s_b·α_a) and a Weight's −s_a·ĝ; Y π̂ is
        ∂aᵀ β (one reverse sweep) with β_a the sum of π̂_k coef α_b over the Pairs (a, b) and of
        −π̂_k ĝ over the Weights of a."""
        v = self.vecs
        a = ca.vertcat(*v.exprs)
        q = v.q
        alpha = ca.jtimes(a, q, v.qddr) + ca.jtimes(ca.jtimes(a, q, v.qd), q, v.qdr)
        s = ca.jtimes(a, q, sigma)
        offs = [0]
        for e in v.exprs:
            offs.append(offs[-1] + e.numel())
        blk = [slice(offs[k], offs[k + 1]) for k in range(len(v.exprs))]
        beta: list[SX] = [SX.zeros(e.numel()) for e in v.exprs]
        ysig: list[SX] = []
        lin = SX.zeros(q.numel())
        for k, t in enumerate(self.terms):
            w = pi_hat[k]
            if isinstance(t, Pair):
                aa, ab = alpha[blk[t.a]], alpha[blk[t.b]]
                sa, sb = s[blk[t.a]], s[blk[t.b]]
                if t.a == t.b:
                    beta[t.a] = beta[t.a] + (t.coef * w) * aa
                    ysig.append(t.coef * ca.dot(sa, aa))
                else:
                    beta[t.a] = beta[t.a] + (t.coef * w) * ab
                    beta[t.b] = beta[t.b] + (t.coef * w) * aa
                    ysig.append(t.coef * (ca.dot(sa, ab) + ca.dot(sb, aa)))
            elif isinstance(t, Weight):
                beta[t.a] = beta[t.a] - w * self.gdir
                ysig.append(-ca.dot(s[blk[t.a]], self.gdir))
            else:
                lin = lin + w * t.col
                ysig.append(ca.dot(t.col, sigma))
        ypi = ca.jtimes(a, q, ca.vertcat(*beta), True) + lin
        return ypi, ca.vertcat(*ysig)


def _index_of(expr: SX, p: SX) -> int | None:
    """Index k if expr is exactly the symbol p[k]."""
    if not expr.is_symbolic():
        return None
    for k in range(p.numel()):
        if ca.is_equal(expr, p[k]):
            return k
    return None


def regressor_parts(
    mech: Mechanics, L0: SX, g: SX, gdir: SX, qdr: SX, qddr: SX, param_names: list[str]
) -> RegressorParts:
    """The terms of Y's columns and the matching entries of π(p), with readable names.

    L0 : (n,) the rest-length symbols (entries of mech.p); g : gravity vector symbols;
    gdir : symbol of the known gravity direction ĝ; param_names : a name per entry of mech.p.
    """
    q, qd, p = mech.q, mech.qd, mech.p
    vecs = _Vectors(q, qd, qdr, qddr)
    terms: list[Term] = []
    pis: list[SX] = []
    names: list[str] = []
    g_norm = ca.norm_2(g)
    n_L = L0.numel()
    zeros_L = SX.zeros(n_L)

    def pname(expr: SX) -> str:
        k = _index_of(expr, p)
        return param_names[k] if k is not None else str(expr)

    def add(term: Term, pi: SX, name: str) -> None:
        terms.append(term)
        pis.append(pi)
        names.append(name)

    for pm in mech.masses:
        if ca.depends_on(pm.m, q):
            raise ParameterError("A lumped mass must not depend on q.")
        mname = pname(pm.m)
        a = [ca.jacobian(pm.pos, L0[j]) for j in range(n_L)]
        for j, aj in enumerate(a):
            if ca.depends_on(aj, L0):
                raise ParameterError(
                    f"Mass {mname}: its position is not affine in the rest lengths (L0[{j}])."
                )
        c = ca.substitute(pm.pos, L0, zeros_L)
        if ca.depends_on(ca.vertcat(c, *a), p):
            raise ParameterError(
                f"Mass {mname}: its position depends on parameters other than the rest lengths."
            )
        live = [j for j in range(n_L) if not a[j].is_zero()]
        ia = {j: vecs.index(a[j]) for j in live}
        ic = vecs.index(c) if not c.is_zero() else None
        Ln = [pname(L0[j]) for j in range(n_L)]
        for x, j in enumerate(live):
            for k in live[x:]:
                add(Pair(ia[j], ia[k]), pm.m * L0[j] * L0[k], f"{mname}*{Ln[j]}*{Ln[k]}")
        if ic is not None:
            for j in live:
                add(Pair(ia[j], ic), pm.m * L0[j], f"{mname}*{Ln[j]}")
            add(Pair(ic, ic), pm.m, mname)
        for j in live:
            add(Weight(ia[j]), pm.m * g_norm * L0[j], f"{mname}*|g|*{Ln[j]}")
        if ic is not None:
            add(Weight(ic), pm.m * g_norm, f"{mname}*|g|")

    for b, body in enumerate(mech.bodies):
        I, R = body.inertia, body.orientation
        scale = I[0, 0] if I.shape[0] > 1 else I
        shape = _constant_shape(I, scale, p)
        mono = _monomial(scale, p, param_names)
        coef, prod, label = mono if mono is not None else (1.0, scale, f"I_body{b + 1}")
        if R.shape == (3, 3):
            if np.abs(shape - np.diag([1.0, 1.0, 0.0])).max() == 0:
                # ½ I (ω_x² + ω_y²) = ½ I |ż|² with z the body's third axis: a vector term
                z = vecs.index(R[:, 2])
                add(Pair(z, z, coef), prod, label)
            else:
                Jw = body.J if body.J is not None else body_angular_jacobian(R, q)
                add(
                    Linear(coef * _kinetic_column(Jw.T @ SX(ca.DM(shape)) @ Jw, q, qd, qdr, qddr)),
                    prod,
                    label,
                )
        else:  # planar: ½ I φ̇², φ the body angle
            phi = vecs.index(R)
            add(Pair(phi, phi, coef * float(shape[0, 0])), prod, label)

    for mat, vec, label in ((mech.K, q, "K"), (mech.D, qdr, "D")):
        lin = ca.jacobian(mat @ vec, p)
        if ca.depends_on(lin, p):
            raise ParameterError(f"{label} must be linear in the parameters.")
        for k in range(p.numel()):
            col = lin[:, k]
            if not col.is_zero():
                add(Linear(col), p[k], param_names[k])
    return RegressorParts(terms, pis, names, vecs, gdir)


def _kinetic_column(M: SX, q: SX, qd: SX, qdr: SX, qddr: SX) -> SX:
    """M q̈_r + C_M q̇_r for a general quadratic form (Christoffel, by AD)."""
    return M @ qddr + 0.5 * (
        ca.jtimes(M @ qdr, q, qd) + ca.jtimes(M @ qd, q, qdr) - ca.gradient(ca.dot(qd, M @ qdr), q)
    )


def _monomial(expr: SX, p: SX, names: list[str]) -> tuple[float, SX, str] | None:
    """(c, Π p_k^e_k, name) with expr(p) = c · Π_k p_k^e_k (e_k non-negative integers), or None.

    The exponents are the logarithmic derivatives e_k = p_k ∂expr/∂p_k / expr, required to be
    the same integers at several random p; c is then checked constant too.  The name repeats a
    factor e_k times, as the mass columns do (``m[1]*D[1]*D[1]``).
    """
    if expr.is_zero() or not ca.depends_on(expr, p):
        return None
    grad = ca.Function("dlog", [p], [expr, ca.gradient(expr, p)])
    rng = np.random.default_rng(1)
    exps: list[np.ndarray] = []
    for _ in range(3):
        x = rng.uniform(0.5, 2.0, p.numel())
        val, dval = (np.array(v, dtype=float).ravel() for v in grad(x))
        if val[0] == 0:
            return None
        exps.append(x * dval / val[0])
    e = np.rint(exps[0])
    if np.any(e < 0) or any(np.abs(ek - e).max() > 1e-9 for ek in exps):
        return None
    prod = SX(1)
    factors: list[str] = []
    for k in np.flatnonzero(e):
        prod = prod * p[int(k)] ** int(e[k]) if e[k] > 1 else prod * p[int(k)]
        factors += [names[int(k)]] * int(e[k])
    ratio = ca.Function("c", [p], [expr / prod])
    cs = [float(ratio(rng.uniform(0.5, 2.0, p.numel()))) for _ in range(3)]
    if any(abs(ci - cs[0]) > 1e-12 * abs(cs[0]) for ci in cs):
        return None
    return cs[0], prod, "*".join(factors)


def _constant_shape(I: SX, scale: SX, p: SX) -> np.ndarray:
    """S with I(p) = scale(p)·S, S constant (checked at random parameters)."""
    f = ca.Function("I", [p], [I / scale])
    rng = np.random.default_rng(0)
    samples = [np.array(f(rng.uniform(0.5, 2.0, p.numel()))) for _ in range(3)]
    if any(np.abs(s - samples[0]).max() > 1e-12 for s in samples[1:]):
        raise ParameterError("A body's inertia must be a scalar parameter times a constant matrix.")
    return samples[0]


def build(
    mech: Mechanics, L0: SX, g: SX, param_names: list[str], name: str, dense: bool = True
) -> tuple[dict[str, ca.Function], list[str]]:
    """``pi(p) -> π``, the column names and, with ``dense``, ``Y(q, qd, qdr, qddr, gdir) -> Y``
    (nq × n_π); without, ``Yprod(q, qd, qdr, qddr, gdir, pi_hat, sigma) -> (Ypi, Ysig)``, the
    products Y π̂ and Yᵀσ without Y (:meth:`RegressorParts.products`)."""
    n = mech.nq
    qdr, qddr = SX.sym("qdr", n), SX.sym("qddr", n)
    gdir = SX.sym("gdir", mech.dim)
    parts = regressor_parts(mech, L0, g, gdir, qdr, qddr, param_names)
    ins, in_names = [mech.q, mech.qd, qdr, qddr, gdir], ["q", "qd", "qdr", "qddr", "gdir"]
    fns = {"pi": ca.Function(f"{name}_pi", [mech.p], [ca.vertcat(*parts.pi)], ["p"], ["pi"])}
    if dense:
        fns["Y"] = ca.Function(f"{name}_Y", ins, [ca.horzcat(*parts.columns)], in_names, ["Y"])
    else:
        pi_hat, sigma = SX.sym("pi_hat", len(parts.terms)), SX.sym("sigma", n)
        fns["Yprod"] = ca.Function(
            f"{name}_Yprod",
            [*ins, pi_hat, sigma],
            list(parts.products(pi_hat, sigma)),
            [*in_names, "pi_hat", "sigma"],
            ["Ypi", "Ysig"],
        )
    return fns, parts.names


def for_model(
    mech: Mechanics, params_cls: type[ModelParams], n: int, name: str, dense: bool = True
) -> tuple[dict[str, ca.Function], list[str]]:
    """:func:`build` for a model whose parameter class has fields ``L0`` and ``g``."""
    P = views(params_cls, mech.p, n)
    names = [
        f"{f.name}[{i + 1}]" if s.stop - s.start > 1 or f.per != "scalar" else f.name
        for f, s in params_cls.layout(n)
        for i in range(s.stop - s.start)
    ]
    return build(mech, P["L0"], P["g"], names, name, dense)
