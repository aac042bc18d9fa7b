r"""An invariant box of a sampled nonlinear closed loop, by interval branch and bound.

The plant ``dx/dt = f(x, u)`` (sympy expressions) is sampled with period
``T``: the tree's input ``u = clip(T(x_k))`` is held over ``[0, T]``. A box
``S`` is invariant when every ``x_k`` in ``S`` gives ``x_{k+1}`` in ``S``.
:func:`certify_invariant_box` proves it by covering ``S`` with sub-boxes
``b`` and enclosing the exact one-step image of each (no integration error
left out):

1. the input: ``U_b``, the interval of the law over ``b``: each leaf whose
   region meets ``b`` contributes its expression's interval on the part of
   ``b`` it covers (the interval arithmetic of ``sktree_symbolic._range``,
   outward rounded), clipped;
2. ``T`` is cut into ``substeps`` steps of ``h``. For a box ``X`` of states
   at the start of a step, an a priori enclosure ``E`` of the trajectories on
   ``[0, h]`` is a box with ``X + [0, h] f(E, U_b)`` inside it (then no
   solution leaves ``E`` on ``[0, h]``: the Picard operator maps the
   continuous paths in ``E`` into themselves); with ``u`` constant, Taylor's
   theorem with the Lagrange remainder, component by component, and the
   mean-value theorem on ``p(x) = x + h f(x, u)`` give

   .. math::

      x(h) \in c + h f(c, U_b) + (I + h J_x f(X, U_b)) (X - c)
               + \tfrac{h^2}{2} (J_x f\, f)(E, U_b),

   ``c`` the centre of ``X``: the next box. Every term is an interval
   evaluation of ``f``, its Jacobian or ``J_x f f`` (derived symbolically).
3. ``b`` is certified when its final box lies in ``S``; a sub-box that
   does not is halved along its widest side (relative to ``S``) down to
   ``min_width``; the centre of one that is still uncertified is simulated
   (RK4 with 64 substeps per period); when that leaves ``S`` it is a
   counterexample, otherwise the result is undecided at that resolution.

The enclosure is sound for any law and any ``h``; its overestimate shrinks
with the sub-box (the input interval's width ``~ |dT/dx| width(b)`` and the
remainder's ``~ h``), so a box whose image lies strictly inside ``S``
certifies at a fine enough cover. :func:`largest_invariant_box` bisects on
a scaling of ``S`` about its centre.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy

from .._range import _interval, _leaf_regions, _out
from ._highs import Deadline

__all__ = ["BoxCertificate", "certify_invariant_box", "largest_invariant_box", "exothermic_cstr_rhs",
           "simulate_sampled"]


def exothermic_cstr_rhs():
    """``(f, x, u)``: the exothermic CSTR of :func:`sktree_symbolic.mpc.exothermic_cstr` in sympy.

    Its parameters are :data:`sktree_symbolic.mpc.cases.EXOTHERMIC_CSTR`.
    """
    from ..mpc.cases import EXOTHERMIC_CSTR as p

    x = sympy.symbols("x0 x1", real=True)
    u = sympy.symbols("u0", real=True)
    r = p["k"] * x[0] * sympy.exp(-p["M"] / x[1])
    f = [(1 - x[0]) / p["theta"] - r,
         (p["x_f"] - x[1]) / p["theta"] + r - p["alpha"] * u * (x[1] - p["x_c"])]
    return f, list(x), [u]


@dataclass
class BoxCertificate:
    """Whether a box is invariant under the sampled closed loop.

    Attributes
    ----------
    certified : bool
    box : ndarray of shape (n, 2)
    n_boxes : int
        Sub-boxes whose image was enclosed.
    counterexample : ndarray or None
        A state of the box that simulation maps out of it.
    undecided : ndarray or None
        The centre of a sub-box of ``min_width`` whose image was not proven
        inside (and whose simulated successor stays inside).
    seconds : float
    """

    certified: bool
    box: np.ndarray
    n_boxes: int
    counterexample: np.ndarray | None
    undecided: np.ndarray | None
    seconds: float


class _Dynamics:
    """Vectorised interval evaluations of ``f``, ``J_x f`` and ``J_x f f`` (``u`` held constant)."""

    def __init__(self, f, x, u):
        self.x, self.u = list(x), list(u)
        self.f = [sympy.sympify(e) for e in f]
        n = len(self.x)
        self.J = [[sympy.diff(self.f[i], self.x[j]) for j in range(n)] for i in range(n)]
        self.ddx = [sympy.expand(sum(self.J[i][j] * self.f[j] for j in range(n))) for i in range(n)]
        self._f_num = sympy.lambdify(self.x + self.u, self.f, "numpy")

    def _env(self, xlo, xhi, ulo, uhi):
        env = {s: (xlo[:, j], xhi[:, j]) for j, s in enumerate(self.x)}
        env.update({s: (ulo[:, j], uhi[:, j]) for j, s in enumerate(self.u)})
        return env

    def interval(self, exprs, env, k):
        out_lo, out_hi = [], []
        for e in exprs:
            if e.free_symbols:
                lo, hi = _interval(e, env)
            else:
                lo, hi = _out(np.full(k, float(e)), np.full(k, float(e)))
            out_lo.append(np.broadcast_to(lo, (k,)))
            out_hi.append(np.broadcast_to(hi, (k,)))
        return np.column_stack(out_lo), np.column_stack(out_hi)

    def rhs(self, X, u):
        return np.column_stack(np.broadcast_arrays(*self._f_num(*X.T, *u.T)))


def _law_interval(law, lo, hi):
    """``(ulo, uhi)`` enclosing ``clip(T(x))`` over each box ``[lo[k], hi[k]]``."""
    from ..export import leaf_expressions

    n = lo.shape[1]
    symbols = [sympy.Symbol(f"x{j}", real=True) for j in range(n)]
    exprs = leaf_expressions(law, symbols=symbols)
    m = law.n_outputs_ if hasattr(law, "n_outputs_") else 1
    ulo = np.full((len(lo), m), np.inf)
    uhi = np.full((len(lo), m), -np.inf)
    whole = np.column_stack([lo.min(axis=0), hi.max(axis=0)])
    for leaf, llo, lhi, region in _leaf_regions(law.tree_, whole):
        blo, bhi = np.maximum(lo, llo), np.minimum(hi, lhi)
        meets = np.all(blo <= bhi, axis=1)
        if region is not None:
            meets &= ~region.misses(blo, bhi)
        if not meets.any():
            continue
        env = {s: (blo[meets, j], bhi[meets, j]) for j, s in enumerate(symbols)}
        expr = exprs[leaf]
        per_output = list(expr) if isinstance(expr, sympy.MatrixBase) else [expr]
        for i, e in enumerate(per_output):
            e = sympy.sympify(e)
            if e.free_symbols:
                elo, ehi = _interval(e, env)
            else:
                elo = ehi = np.full(int(meets.sum()), float(e))
            ulo[meets, i] = np.minimum(ulo[meets, i], elo)
            uhi[meets, i] = np.maximum(uhi[meets, i], ehi)
    clip = getattr(law, "clip_bounds_", None)
    if clip is not None:
        c = np.asarray(clip, dtype=np.float64).reshape(m, 2)
        ulo, uhi = np.clip(ulo, c[:, 0], c[:, 1]), np.clip(uhi, c[:, 0], c[:, 1])
    return ulo, uhi


def _image(dyn, lo, hi, ulo, uhi, period, substeps):
    """Boxes enclosing the states at ``period`` from the boxes ``[lo, hi]`` under inputs in ``[ulo, uhi]``;
    NaN rows where no a priori enclosure was found."""
    h = period / substeps
    k, n = lo.shape
    for _ in range(substeps):
        c = 0.5 * (lo + hi)
        r = np.nextafter(0.5 * (hi - lo), np.inf)
        # a priori enclosure: E with X + [0, h] f(E, U) inside E
        flo, fhi = dyn.interval(dyn.f, dyn._env(lo, hi, ulo, uhi), k)
        elo, ehi = lo + np.minimum(0, h * flo), hi + np.maximum(0, h * fhi)
        found = np.zeros(k, dtype=bool)
        for _ in range(8):
            pad = 0.1 * (ehi - elo) + 1e-9
            elo, ehi = elo - pad, ehi + pad
            flo, fhi = dyn.interval(dyn.f, dyn._env(elo, ehi, ulo, uhi), k)
            nlo, nhi = _out(lo + np.minimum(0, h * flo), hi + np.maximum(0, h * fhi))
            found = np.all((nlo >= elo) & (nhi <= ehi), axis=1)
            if found.all():
                break
        elo, ehi = np.where(found[:, None], elo, np.nan), np.where(found[:, None], ehi, np.nan)
        # centre term c + h f(c, U)
        clo, chi = dyn.interval(dyn.f, dyn._env(c, c, ulo, uhi), k)
        # mean-value term (I + h J(X, U)) (X - c), symmetric: row sums of |entries| r_j
        env = dyn._env(lo, hi, ulo, uhi)
        spread = np.zeros((k, n))
        for i in range(n):
            jlo, jhi = dyn.interval(dyn.J[i], env, k)
            eye = np.zeros(n)
            eye[i] = 1.0
            mag = np.maximum(np.abs(eye + h * jlo), np.abs(eye + h * jhi))
            spread[:, i] = np.sum(mag * r, axis=1)
        # Lagrange remainder h^2 / 2 (J f)(E, U)
        with np.errstate(invalid="ignore"):
            dlo, dhi = dyn.interval(dyn.ddx, dyn._env(elo, ehi, ulo, uhi), k)
        lo, hi = _out(c + h * clo - spread + 0.5 * h * h * dlo, c + h * chi + spread + 0.5 * h * h * dhi)
        bad = ~found | np.any(np.isnan(lo) | np.isnan(hi), axis=1)
        lo[bad], hi[bad] = np.nan, np.nan
    return lo, hi


def simulate_sampled(law, f, x, u, X0, period, substeps=64):
    """One sampled step of the closed loop from each row of ``X0`` (RK4, ``substeps`` per period)."""
    dyn = f if isinstance(f, _Dynamics) else _Dynamics(f, x, u)
    X = np.array(X0, dtype=np.float64)
    U = law.predict(X).reshape(len(X), -1)
    if getattr(law, "clip_bounds_", None) is not None:
        c = np.asarray(law.clip_bounds_, dtype=np.float64).reshape(U.shape[1], 2)
        U = np.clip(U, c[:, 0], c[:, 1])
    h = period / substeps
    for _ in range(substeps):
        k1 = dyn.rhs(X, U)
        k2 = dyn.rhs(X + 0.5 * h * k1, U)
        k3 = dyn.rhs(X + 0.5 * h * k2, U)
        k4 = dyn.rhs(X + h * k3, U)
        X = X + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return X


def certify_invariant_box(law, f, x, u, box, period, *, substeps=8, initial=4, min_width=1e-3,
                          max_boxes=200_000, time_limit=None):
    """Certify that ``box`` is invariant under the sampled closed loop, by interval branch and bound.

    Parameters
    ----------
    law : SymbolicTreeRegressor
        Fitted, with sympy leaf expressions (any basis the package ships),
        features the states in the order of ``x``.
    f : list of sympy.Expr
        ``dx/dt`` in the symbols ``x`` and ``u``.
    x, u : list of sympy.Symbol
        States and inputs.
    box : array-like of shape (n, 2)
        The box ``S``, lower and upper bound per state.
    period : float
        Sampling period ``T``; the input is held over it.
    substeps : int, default=8
        Taylor steps per period (the enclosure is sound for any number).
    initial : int, default=4
        The first cover has ``initial`` sub-boxes per side.
    min_width : float, default=1e-3
        Smallest sub-box side, relative to ``box``'s.
    max_boxes : int, default=200_000
        Most sub-boxes enclosed; beyond, the call gives up (not certified).
    time_limit : float, optional
        Wall-clock seconds for the whole call (then not certified, undecided).

    Returns
    -------
    BoxCertificate
    """
    deadline = Deadline(time_limit)
    S = np.asarray(box, dtype=np.float64)
    n = len(x)
    if S.shape != (n, 2) or not np.all(np.isfinite(S)) or np.any(S[:, 0] >= S[:, 1]):
        raise ValueError(f"certify_invariant_box: box must be finite (lower, upper) pairs with lower < "
                         f"upper, of shape ({n}, 2); got {box!r}.")
    if not period > 0 or int(substeps) != substeps or substeps < 1:
        raise ValueError(f"certify_invariant_box: period must be positive and substeps a positive "
                         f"integer; got {period!r}, {substeps!r}.")
    if getattr(law, "n_features_in_", n) != n:
        raise ValueError(f"certify_invariant_box: the law has {law.n_features_in_} features; the plant "
                         f"has {n} states.")
    dyn = _Dynamics(f, x, u)
    width = S[:, 1] - S[:, 0]
    axes = [np.linspace(S[j, 0], S[j, 1], initial + 1) for j in range(n)]
    lo = np.stack(np.meshgrid(*[a[:-1] for a in axes], indexing="ij"), -1).reshape(-1, n)
    hi = np.stack(np.meshgrid(*[a[1:] for a in axes], indexing="ij"), -1).reshape(-1, n)
    count = 0
    undecided = None
    while len(lo):
        if deadline.expired() or count >= max_boxes:
            return BoxCertificate(False, S, count, None, 0.5 * (lo[0] + hi[0]), deadline.elapsed())
        take = slice(0, 4096)
        blo, bhi, lo, hi = lo[take], hi[take], lo[4096:], hi[4096:]
        count += len(blo)
        ulo, uhi = _law_interval(law, blo, bhi)
        ilo, ihi = _image(dyn, blo, bhi, ulo, uhi, period, substeps)
        inside = np.all((ilo >= S[:, 0]) & (ihi <= S[:, 1]), axis=1)
        open_lo, open_hi = blo[~inside], bhi[~inside]
        if not len(open_lo):
            continue
        centres = 0.5 * (open_lo + open_hi)
        nxt = simulate_sampled(law, dyn, x, u, centres, period)
        leaves = np.any((nxt < S[:, 0]) | (nxt > S[:, 1]), axis=1)
        if leaves.any():
            return BoxCertificate(False, S, count, centres[np.argmax(leaves)], None, deadline.elapsed())
        rel = (open_hi - open_lo) / width
        small = rel.max(axis=1) <= min_width
        if small.any():
            undecided = centres[np.argmax(small)]
            return BoxCertificate(False, S, count, None, undecided, deadline.elapsed())
        j = np.argmax(rel, axis=1)
        mid = 0.5 * (open_lo[np.arange(len(j)), j] + open_hi[np.arange(len(j)), j])
        left_hi, right_lo = open_hi.copy(), open_lo.copy()
        left_hi[np.arange(len(j)), j] = mid
        right_lo[np.arange(len(j)), j] = mid
        lo = np.vstack([lo, open_lo, right_lo])
        hi = np.vstack([hi, left_hi, open_hi])
    return BoxCertificate(True, S, count, None, None, deadline.elapsed())


def largest_invariant_box(law, f, x, u, centre, half_widths, period, *, steps=10, time_limit=None,
                          **options):
    """The largest ``centre +- s half_widths`` (``0 < s <= 1``) that :func:`certify_invariant_box` proves.

    Bisection on ``s`` from 1; every returned box is certified by its own call.

    Returns
    -------
    (float, BoxCertificate, BoxCertificate or None)
        The largest certified scaling (0.0 and ``None`` when none did), its
        certificate, and that of the smallest scaling that failed.
    """
    deadline = Deadline(time_limit)
    c = np.asarray(centre, dtype=np.float64)
    w = np.asarray(half_widths, dtype=np.float64)
    lo_s, hi_s, s = 0.0, 1.0, 1.0
    best, failed = None, None
    for _ in range(steps):
        cert = certify_invariant_box(law, f, x, u, np.column_stack([c - s * w, c + s * w]), period,
                                     time_limit=deadline.remaining(), **options)
        if cert.certified:
            best, lo_s = cert, s
            if s == hi_s:
                break
        else:
            failed, hi_s = cert, s
        s = 0.5 * (lo_s + hi_s)
        if deadline.expired():
            break
    return (lo_s if best is not None else 0.0), best, failed
