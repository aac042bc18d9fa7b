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
   theorem to second order with the Lagrange remainder, component by
   component, and the mean-value theorem on ``p(x, u) = x + h f + h^2/2
   x''`` (``x'' = J_x f f``) give

   .. math::

      x(h) \in p(a, b) + [J_p](X, U_b) ((x, u) - (a, b))
               + \tfrac{h^3}{6} x'''(E, U_b),

   ``x''' = J_x(x'') f``. The state and the input are carried as affine
   forms in the sub-box's normalised coordinates ``eps`` (``x = a + G eps``,
   ``u = b + G_u eps``, the input's from the mean-value form of the leaf on
   the sub-box, see :func:`_law_affine`), so the feedback's correlation
   with the state is kept: the Jacobian's midpoint multiplies the
   generators, its radius and the remainder become new generators. Every
   term is an interval evaluation (outward rounded) of ``f``, ``x''``,
   ``x'''`` or their Jacobians, derived symbolically and left unexpanded
   (expanding them loses the cancellations the interval arithmetic needs).
3. ``b`` is certified when its final box lies in ``S``; a sub-box that
   does not is halved along its widest side (relative to ``S``) down to
   ``min_width``; the centre of one that is still uncertified is simulated
   (RK4 with 64 substeps per period); when that leaves ``S`` it is a
   counterexample, otherwise the result is undecided at that resolution.

The enclosure is sound for any law and any ``h``; its overestimate shrinks
with the sub-box (the input interval's width ``~ |dT/dx| width(b)`` and the
remainder's ``~ h^2``), so a box whose image lies strictly inside ``S``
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
        self.Ju = [[sympy.diff(self.f[i], v) for v in self.u] for i in range(n)]
        self.ddx = [sum(self.J[i][j] * self.f[j] for j in range(n)) for i in range(n)]
        # second-order Taylor: p2 = x + h f + h^2/2 x'' and its Jacobians; remainder h^3/6 x'''
        self.Jd = [[sympy.diff(self.ddx[i], v) for v in self.x] for i in range(n)]
        self.Jdu = [[sympy.diff(self.ddx[i], v) for v in self.u] for i in range(n)]
        self.d3 = [sum(self.Jd[i][j] * self.f[j] for j in range(n)) for i in range(n)]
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


def _law_affine(law, lo, hi, shape=None, origin=None):
    """The law on each box as an affine form ``u = b + Gu eps + [-w, w]``, ``x = c + diag(r) eps``.

    With ``shape`` (``V``) and ``origin`` (``o``), the boxes are of ``z`` and
    ``x = o + V z``: the law is bounded on each parallelotope's interval hull
    and ``Gu`` is the gradient times ``V diag(r_z)``.

    Where one leaf meets the box and its clip is inactive over the box (or
    saturated on all of it), the mean-value form ``T(c) + [grad T](box) (x -
    c)`` keeps the input tied to the state: ``Gu`` the midpoint gradient
    times ``r``, ``w`` the value's rounding and the gradient's radius times
    ``r``. Elsewhere (a box on a split, or straddling a clip bound) ``u`` is
    the interval of :func:`_law_interval`: ``Gu = 0``, ``w`` its radius.

    Returns
    -------
    b, Gu, w : arrays of shape (k, m), (k, m, n), (k, m)
    """
    from ..export import leaf_expressions

    k, n = lo.shape
    if shape is not None:
        zc, zr = 0.5 * (lo + hi), 0.5 * (hi - lo)
        xc = origin + zc @ shape.T
        xr = zr @ np.abs(shape).T
        xr = xr + 1e-12 * (np.abs(xc) + xr)
        lo, hi = _out(xc - xr, xc + xr)
    c, r = 0.5 * (lo + hi), 0.5 * (hi - lo)
    ulo, uhi = _law_interval(law, lo, hi)
    m = ulo.shape[1]
    b, w = 0.5 * (ulo + uhi), np.nextafter(0.5 * (uhi - ulo), np.inf)
    Gu = np.zeros((k, m, n))
    symbols = [sympy.Symbol(f"x{j}", real=True) for j in range(n)]
    exprs = leaf_expressions(law, symbols=symbols)
    whole = np.column_stack([lo.min(axis=0), hi.max(axis=0)])
    regions = list(_leaf_regions(law.tree_, whole))
    meets = np.zeros((k, len(regions)), dtype=bool)
    for i, (_, llo, lhi, region) in enumerate(regions):
        blo, bhi = np.maximum(lo, llo), np.minimum(hi, lhi)
        meets[:, i] = np.all(blo <= bhi, axis=1)
        if region is not None:
            meets[:, i] &= ~region.misses(blo, bhi)
    clip = getattr(law, "clip_bounds_", None)
    clip = None if clip is None else np.asarray(clip, dtype=np.float64).reshape(m, 2)
    for i, (leaf, llo, lhi, region) in enumerate(regions):
        alone = meets[:, i] & (meets.sum(axis=1) == 1)
        # the box must lie in the leaf's own box for the gradient's interval to be over it
        alone &= np.all((lo >= llo) & (hi <= lhi), axis=1)
        if region is not None and region.b.size:
            # the whole box inside the oblique half-spaces a'x >= b: min over the box of a'x
            pos = np.where(region.A > 0, 1.0, 0.0)
            smallest = lo @ (region.A * pos).T + hi @ (region.A * (1 - pos)).T
            alone &= np.all(smallest >= region.b, axis=1)
        if not alone.any():
            continue
        expr = exprs[leaf]
        per_output = list(expr) if isinstance(expr, sympy.MatrixBase) else [expr]
        env = {s: (lo[alone, j], hi[alone, j]) for j, s in enumerate(symbols)}
        centre = {s: (c[alone, j], c[alone, j]) for j, s in enumerate(symbols)}
        q = int(alone.sum())
        for o, e in enumerate(per_output):
            e = sympy.sympify(e)
            vlo, vhi = (_interval(e, centre) if e.free_symbols
                        else _out(np.full(q, float(e)), np.full(q, float(e))))
            grads = [sympy.diff(e, s) for s in symbols]
            glo = np.zeros((q, n))
            ghi = np.zeros((q, n))
            for j, g in enumerate(grads):
                if g.free_symbols:
                    glo[:, j], ghi[:, j] = _interval(g, env)
                elif g != 0:
                    glo[:, j], ghi[:, j] = _out(np.full(q, float(g)), np.full(q, float(g)))
            gmid, grad_rad = 0.5 * (glo + ghi), 0.5 * (ghi - glo)
            rows = np.flatnonzero(alone)
            ok = np.ones(q, dtype=bool)
            if clip is not None:
                # clipping inactive on the box: the interval of the leaf's value lies inside the bounds
                ok = (ulo[rows, o] > clip[o, 0]) & (uhi[rows, o] < clip[o, 1])
            sel = rows[ok]
            b[sel, o] = 0.5 * (vlo[ok] + vhi[ok])
            Gu[sel, o, :] = gmid[ok] * r[sel] if shape is None else (gmid[ok] @ shape) * zr[sel]
            spread = 0.5 * (vhi[ok] - vlo[ok]) + np.sum(grad_rad[ok] * r[sel], axis=1)
            w[sel, o] = np.nextafter(spread, np.inf)
    return b, Gu, w


# a box where an interval overflows gets NaN rows (inf - inf), which count as not inside
@np.errstate(invalid="ignore", over="ignore")
def _image_affine(dyn, lo, hi, b, Gu, w, period, substeps):
    """Boxes enclosing the states at ``period``, tracking ``x`` and ``u`` as affine forms in ``eps``.

    ``x = a + G eps``, ``u = b + Gu eps`` (``eps`` in ``[-1, 1]^q``; the
    input's interval part ``w`` is a generator of its own); per substep the
    mean-value form with the interval Jacobians split into midpoint (which
    multiplies the generators) and radius (a box, appended as new
    generators), plus the Lagrange remainder on the a priori enclosure.
    Floating-point rounding of the products is covered by a relative margin
    of 1e-12 on every radius. NaN rows where no a priori enclosure was found.
    """
    h = period / substeps
    k, n = lo.shape
    m = b.shape[1]
    a = 0.5 * (lo + hi)
    G = np.concatenate([np.eye(n)[None] * (0.5 * (hi - lo))[:, None, :], np.zeros((k, n, m))], axis=2)
    Gu = np.concatenate([Gu, np.eye(m)[None] * w[:, None, :]], axis=2)
    ulo, uhi = b - np.abs(Gu).sum(axis=2), b + np.abs(Gu).sum(axis=2)
    ulo, uhi = _out(ulo - 1e-12 * np.abs(ulo), uhi + 1e-12 * np.abs(uhi))
    eye = np.eye(n)
    for _ in range(substeps):
        rad = np.abs(G).sum(axis=2)
        rad = rad + 1e-12 * (np.abs(a) + rad)
        lo, hi = _out(a - rad, a + rad)
        flo, fhi = dyn.interval(dyn.f, dyn._env(lo, hi, ulo, uhi), k)
        elo, ehi = lo + np.minimum(0, h * flo), hi + np.maximum(0, h * fhi)
        found = np.zeros(k, dtype=bool)
        for _ in range(8):
            pad = 0.1 * (ehi - elo) + 1e-9
            elo, ehi = elo - pad, ehi + pad
            with np.errstate(invalid="ignore"):
                flo, fhi = dyn.interval(dyn.f, dyn._env(elo, ehi, ulo, uhi), k)
            nlo, nhi = _out(lo + np.minimum(0, h * flo), hi + np.maximum(0, h * fhi))
            found = np.all((nlo >= elo) & (nhi <= ehi), axis=1)
            if found.all():
                break
        elo, ehi = np.where(found[:, None], elo, np.nan), np.where(found[:, None], ehi, np.nan)
        # p2(a, b) = a + h f(a, b) + h^2/2 x''(a, b), as an interval (u constant: x'' = J_x f f)
        point = dyn._env(a, a, b, b)
        clo, chi = dyn.interval(dyn.f, point, k)
        qlo, qhi = dyn.interval(dyn.ddx, point, k)
        plo, phi = _out(a + h * clo + 0.5 * h * h * qlo, a + h * chi + 0.5 * h * h * qhi)
        env = dyn._env(lo, hi, ulo, uhi)
        Jx_lo, Jx_hi = np.empty((k, n, n)), np.empty((k, n, n))
        Ju_lo, Ju_hi = np.empty((k, n, m)), np.empty((k, n, m))
        for i in range(n):
            jlo, jhi = dyn.interval(dyn.J[i], env, k)
            dlo, dhi = dyn.interval(dyn.Jd[i], env, k)
            Jx_lo[:, i], Jx_hi[:, i] = _out(eye[i] + h * jlo + 0.5 * h * h * dlo,
                                            eye[i] + h * jhi + 0.5 * h * h * dhi)
            jlo, jhi = dyn.interval(dyn.Ju[i], env, k)
            dlo, dhi = dyn.interval(dyn.Jdu[i], env, k)
            Ju_lo[:, i], Ju_hi[:, i] = _out(h * jlo + 0.5 * h * h * dlo, h * jhi + 0.5 * h * h * dhi)
        Jx_mid, Jx_rad = 0.5 * (Jx_lo + Jx_hi), 0.5 * (Jx_hi - Jx_lo)
        Ju_mid, Ju_rad = 0.5 * (Ju_lo + Ju_hi), 0.5 * (Ju_hi - Ju_lo)
        G_new = Jx_mid @ G + Ju_mid @ Gu
        box = (Jx_rad @ np.abs(G).sum(axis=2)[..., None])[..., 0] \
            + (Ju_rad @ np.abs(Gu).sum(axis=2)[..., None])[..., 0]
        with np.errstate(invalid="ignore"):  # NaN rows (no enclosure, or inf - inf) fail below
            dlo, dhi = dyn.interval(dyn.d3, dyn._env(elo, ehi, ulo, uhi), k)
            tlo, thi = plo + h ** 3 / 6 * dlo, phi + h ** 3 / 6 * dhi
            a = 0.5 * (tlo + thi)
            box = box + 0.5 * (thi - tlo)
            box = box + 1e-12 * (np.abs(a) + box + np.abs(G_new).sum(axis=2))
        G = np.concatenate([G_new, eye[None] * box[:, None, :]], axis=2)
        Gu = np.concatenate([Gu, np.zeros((k, m, n))], axis=2)
        bad = ~found | np.any(np.isnan(a) | np.isnan(box), axis=1)
        a[bad] = np.nan
    rad = np.abs(G).sum(axis=2)
    rad = rad + 1e-12 * (np.abs(a) + rad)
    return _out(a - rad, a + rad)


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


def certify_invariant_box(law, f, x, u, box, period, *, shape=None, origin=None, substeps=8, initial=4,
                          min_width=1e-3, max_boxes=200_000, time_limit=None):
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
    shape, origin : array-like of shape (n, n) and (n,), optional
        Certify the parallelotope ``{origin + shape z : z in box}`` instead
        (``box`` then bounds ``z``): the dynamics are rewritten in ``z``
        (``dz/dt = shape^-1 f(origin + shape z, u)``), e.g. with ``shape``
        the eigenvectors of the closed loop's Jacobian, where a box of ``x``
        cannot be invariant.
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
    if shape is not None:
        V = np.asarray(shape, dtype=np.float64)
        o = np.asarray(origin, dtype=np.float64)
        if V.shape != (n, n) or o.shape != (n,) or abs(np.linalg.det(V)) < 1e-12:
            raise ValueError(f"certify_invariant_box: shape must be an invertible ({n}, {n}) matrix and "
                             f"origin a point of {n} states; got {shape!r}, {origin!r}.")
        z = [sympy.Symbol(f"z{j}", real=True) for j in range(n)]
        xs = [o[i] + sum(V[i, j] * z[j] for j in range(n)) for i in range(n)]
        fx = [sympy.sympify(e).subs(dict(zip(x, xs, strict=True)), simultaneous=True) for e in f]
        Vi = np.linalg.inv(V)
        dyn = _Dynamics([sum(Vi[i, j] * fx[j] for j in range(n)) for i in range(n)], z, u)
        xdyn = _Dynamics(f, x, u)
    else:
        V = o = Vi = None
        dyn = xdyn = _Dynamics(f, x, u)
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
        ilo, ihi = _image_affine(dyn, blo, bhi, *_law_affine(law, blo, bhi, V, o), period, substeps)
        inside = np.all((ilo >= S[:, 0]) & (ihi <= S[:, 1]), axis=1)
        open_lo, open_hi = blo[~inside], bhi[~inside]
        if not len(open_lo):
            continue
        centres = 0.5 * (open_lo + open_hi)
        if V is None:
            nxt = simulate_sampled(law, xdyn, x, u, centres, period)
        else:
            centres = o + centres @ V.T  # counterexamples are states
            nxt = (simulate_sampled(law, xdyn, x, u, centres, period) - o) @ Vi.T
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


def largest_invariant_box(law, f, x, u, centre, half_widths, period, *, shape=None, steps=10,
                          time_limit=None, **options):
    """The largest ``centre +- s half_widths`` (``0 < s <= 1``) that :func:`certify_invariant_box` proves.

    Bisection on ``s`` from 1; every returned box is certified by its own call.
    With ``shape`` ``V``: the parallelotope ``centre + V z``, ``|z| <= s
    half_widths`` (see :func:`certify_invariant_box`).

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
        if shape is None:
            cert = certify_invariant_box(law, f, x, u, np.column_stack([c - s * w, c + s * w]), period,
                                         time_limit=deadline.remaining(), **options)
        else:
            cert = certify_invariant_box(law, f, x, u, np.column_stack([-s * w, s * w]), period, shape=shape,
                                         origin=c, time_limit=deadline.remaining(), **options)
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
