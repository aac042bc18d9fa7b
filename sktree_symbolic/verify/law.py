"""Piecewise-affine laws: a fitted tree with affine leaves, and its MILP encoding.

A :class:`~sktree_symbolic.SymbolicTreeRegressor` whose leaves are affine in
the state (a basis whose used columns are constants and features, such as
``basis="linear"``), with axis or oblique splits and ``clip_bounds``, is a
piecewise-affine function: on each *piece* (a leaf's region, intersected with
the set where each output is below, inside or above its clip bounds) the
output is ``C x + d``.

Closed pieces. A state goes right at a branch when ``a'x >= b`` and left
when ``a'x < b``; the left region is not closed. The certificates work on the
closure of every region (``a'x <= b`` on the left), so a maximum they find is
the supremum of the law over the true region: where it lies on a threshold,
it is approached from inside the leaf, and reached there when the leaf's
output is continuous across the threshold. The replay in the tests moves such
a state by a small step into its leaf.

The MILP encoding (:func:`encode_pieces`) is the convex-hull (disaggregated)
formulation of the disjunction over the pieces (Balas, "Disjunctive
programming", 1979; Jeroslow and Lowe, 1984): one binary ``z_p`` per piece, a
copy ``x_p`` of the state per piece with ``H_p x_p <= h_p z_p``, ``sum z_p =
1``, ``x = sum x_p`` and output ``sum C_p x_p + d_p z_p``. It has no big-M at
all: each piece is bounded (it is cut by the bounded domain), so ``z_p = 0``
forces ``x_p = 0``, and ``z_p = 1`` forces ``x = x_p`` in piece ``p``. Its LP
relaxation is the convex hull of the pieces' graphs, the tightest there is.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._tree import leaf_paths
from ._highs import Program
from .polytope import Polytope

__all__ = ["Piece", "AffineTreeLaw", "encode_pieces", "MilpBuilder"]


@dataclass
class Piece:
    """A closed polytope on which a law is affine: ``u = C x + d`` for ``x`` in ``region``.

    ``label`` says where the piece comes from (a tree's leaf and clip pattern,
    an MPC's active set).
    """

    region: Polytope
    C: np.ndarray
    d: np.ndarray
    label: tuple

    def value(self, x):
        return self.C @ np.asarray(x, float) + self.d


def _affine_columns(estimator, n):
    """``(alpha, beta)`` with ``phi_k(x) = alpha_k + beta_k' x`` for every basis column used.

    Raises ValueError for a basis without expressions or a used column that is
    not affine in the state.
    """
    import sympy

    from ..basis import SymbolicBasis

    basis = estimator.basis_
    if not isinstance(basis, SymbolicBasis):
        raise ValueError(
            f"verify: the law's basis {type(basis).__name__} has no symbolic expressions, so the "
            "verifier cannot tell whether its leaves are affine; fit the law with basis='linear' "
            "(or another SymbolicBasis whose used functions are affine in the state).")
    symbols = sympy.symbols(f"s0:{n}", real=True)
    exprs = basis.expressions(list(symbols))
    names = estimator.basis_names_
    K = len(exprs)
    alpha, beta = np.zeros(K), np.zeros((K, n))
    for k in estimator.tree_.used_basis():
        expr = sympy.expand(exprs[k])
        poly = sympy.Poly(expr, *symbols) if expr.free_symbols else None
        if poly is not None and poly.total_degree() > 1:
            raise ValueError(
                f"verify: the law uses basis function {names[k]!r}, which is not affine in the state; "
                "the certificates need leaves affine in x (fit with basis='linear', or a basis whose "
                "used functions are 1 and the features).")
        try:
            alpha[k] = float(expr.subs({s: 0 for s in symbols}))
            for j, s in enumerate(symbols):
                beta[k, j] = float(sympy.diff(expr, s))
        except TypeError:
            raise ValueError(f"verify: basis function {names[k]!r} is not a real affine function of "
                             "the state.") from None
    return alpha, beta


class AffineTreeLaw:
    """A fitted tree law with affine leaves, read as a piecewise-affine function.

    Parameters
    ----------
    estimator : SymbolicTreeRegressor
        Fitted, with leaves affine in the state (see :func:`_affine_columns`),
        axis or oblique splits, any ``clip_bounds``, one or several outputs.

    Attributes
    ----------
    n_features, n_outputs : int
    leaves : list of (int, Polytope, ndarray, ndarray)
        ``(leaf id, closed region, G, g)``: the leaf predicts ``G x + g``
        (before clipping), ``G`` of shape ``(n_outputs, n_features)``.
    clip : ndarray of shape (n_outputs, 2)
        Clip bounds (infinite for an open side).

    Raises
    ------
    ValueError
        If the estimator is not fitted or a leaf is not affine in the state.
    """

    def __init__(self, estimator):
        from sklearn.utils.validation import check_is_fitted

        check_is_fitted(estimator)
        if not hasattr(estimator, "tree_"):
            raise ValueError("verify: expected a fitted SymbolicTreeRegressor; got "
                             f"{type(estimator).__name__}.")
        self.estimator = estimator
        tree = estimator.tree_
        n = int(estimator.n_features_in_)
        self.n_features, self.n_outputs = n, int(tree.n_outputs)
        alpha, beta = _affine_columns(estimator, n)
        coef3 = tree.coef3
        self.leaves = []
        self._left_rows = {}
        for leaf, path in leaf_paths(tree):
            H, h = [], []
            self._left_rows[int(leaf)] = np.array([0.0 if cond.right else 1.0 for cond in path])
            for cond in path:
                a = np.zeros(n)
                for f, w in cond.terms():
                    a[f] = w
                # right: a'x >= b, i.e. -a'x <= -b; left (closure): a'x <= b
                H.append(-a if cond.right else a)
                h.append(-cond.threshold if cond.right else cond.threshold)
            region = Polytope(np.array(H).reshape(-1, n), np.array(h))
            G = coef3[leaf] @ beta
            g = coef3[leaf] @ alpha
            self.leaves.append((int(leaf), region, G, g))
        clip = estimator.clip_bounds_
        self.clip = (np.tile([-np.inf, np.inf], (self.n_outputs, 1)) if clip is None
                     else np.asarray(clip, dtype=np.float64))

    def _left(self, leaf):
        """1.0 for each row of ``leaf``'s region that is a left branch, 0.0 for a right one."""
        return self._left_rows[leaf]

    def predict(self, X):
        """The estimator's own ``predict``, always 2-D ``(n_samples, n_outputs)``."""
        out = np.asarray(self.estimator.predict(np.atleast_2d(np.asarray(X, float))))
        return out.reshape(out.shape[0], -1)

    def leaf_of(self, X):
        """Leaf id of every row (the estimator's ``apply``)."""
        return self.estimator.apply(np.atleast_2d(np.asarray(X, float)))

    def pieces(self, domain, left_margin=0.0):
        """The law's pieces inside ``domain``, a bounded :class:`Polytope`.

        Every leaf is split by each output's clip pattern: below the lower
        bound (output the bound), between (the leaf's affine output), above
        (the upper bound); empty pieces (LP) are left out.

        Parameters
        ----------
        domain : Polytope
        left_margin : float, default=0.0
            0: closed pieces (left branches ``a'x <= b``), whose union is
            ``domain``. A positive value moves every left branch's face inward
            to ``a'x <= b - left_margin |a|``, so every state of a piece is
            routed to the piece's own leaf by ``predict`` (right branches
            ``a'x >= b`` are closed already); the pieces then miss the slabs
            ``b - left_margin |a| < a'x < b``.

        Returns
        -------
        pieces : list of Piece
            Closed pieces whose union is ``domain``; ``label`` is ``(leaf id,
            pattern)`` with pattern a tuple of ``"low"``, ``"mid"``, ``"high"``.
        """
        import itertools

        n, m = self.n_features, self.n_outputs
        out = []
        for leaf, region, G, g in self.leaves:
            if left_margin:
                norms = np.linalg.norm(region.H, axis=1)
                region = Polytope(region.H, region.h - left_margin * norms * self._left(leaf))
            base = region.intersect(domain)
            options = []
            for o in range(m):
                lo, hi = self.clip[o]
                opts = [("mid", np.zeros((0, n)), np.zeros(0))]
                if np.isfinite(lo):
                    opts[0] = ("mid", -G[o][None], np.array([g[o] - lo]))
                    opts.append(("low", G[o][None], np.array([lo - g[o]])))
                if np.isfinite(hi):
                    name, Hm, hm = opts[0]
                    opts[0] = (name, np.vstack([Hm, G[o][None]]), np.concatenate([hm, [hi - g[o]]]))
                    opts.append(("high", -G[o][None], np.array([g[o] - hi])))
                options.append(opts)
            for combo in itertools.product(*options):
                H = np.vstack([base.H] + [c[1] for c in combo])
                h = np.concatenate([base.h] + [c[2] for c in combo])
                cell = Polytope(H, h)
                if cell.is_empty():
                    continue
                C, d = G.copy(), g.copy()
                for o, (name, _, _) in enumerate(combo):
                    if name != "mid":
                        C[o] = 0.0
                        d[o] = self.clip[o, 0] if name == "low" else self.clip[o, 1]
                out.append(Piece(cell, C, d, (leaf, tuple(c[0] for c in combo))))
        return out

    def scaled_leaf(self, leaf, factor):
        """A copy of the estimator with one leaf's coefficients on the state scaled by ``factor``.

        Only the coefficients of basis columns that depend on the state are
        scaled (the gain), the constant stays: the perturbed law of the
        refutation test.
        """
        import copy

        _, beta = _affine_columns(self.estimator, self.n_features)
        est = copy.deepcopy(self.estimator)
        gain = np.any(beta != 0, axis=1)
        coef = est.tree_.coef
        if coef.ndim == 2:
            coef[leaf, gain] *= factor
        else:
            coef[leaf][:, gain] *= factor
        return est


class MilpBuilder:
    """Columns and rows of a MILP, built up piece by piece, solved as a :class:`Program`."""

    def __init__(self):
        self.lb, self.ub, self.integer, self.cost = [], [], [], []
        self.rows_ub, self.rhs_ub, self.rows_eq, self.rhs_eq = [], [], [], []

    def add(self, k, lb=-np.inf, ub=np.inf, integer=False):
        """``k`` new columns; returns their indices."""
        start = len(self.lb)
        self.lb += [lb] * k
        self.ub += [ub] * k
        self.integer += [integer] * k
        self.cost += [0.0] * k
        return np.arange(start, start + k)

    def le(self, terms, rhs):
        """Row ``sum coef * col <= rhs`` from ``[(cols, coefs), ...]``."""
        self.rows_ub.append(terms)
        self.rhs_ub.append(float(rhs))

    def eq(self, terms, rhs):
        self.rows_eq.append(terms)
        self.rhs_eq.append(float(rhs))

    def _dense(self, rows):
        A = np.zeros((len(rows), len(self.lb)))
        for i, terms in enumerate(rows):
            for cols, coefs in terms:
                np.add.at(A[i], np.atleast_1d(cols), np.atleast_1d(coefs))
        return A

    def program(self, objective, maximize=True):
        """The :class:`Program` maximising (or minimising) ``objective`` ``[(cols, coefs), ...]``."""
        c = np.zeros(len(self.lb))
        for cols, coefs in objective:
            np.add.at(c, np.atleast_1d(cols), np.atleast_1d(coefs))
        return Program(c, self._dense(self.rows_ub), np.array(self.rhs_ub), self._dense(self.rows_eq),
                       np.array(self.rhs_eq), np.array(self.lb), np.array(self.ub),
                       np.array(self.integer), maximize=maximize)


def encode_pieces(model, x, pieces):
    """Add the convex-hull encoding of a piecewise-affine law to ``model``.

    Parameters
    ----------
    model : MilpBuilder
    x : ndarray of int
        The columns of the state.
    pieces : list of Piece
        Bounded closed pieces (:meth:`AffineTreeLaw.pieces`).

    Returns
    -------
    y : ndarray of int
        Columns equal to the law's output at ``x`` (for the piece the binaries
        select; on a shared boundary the MILP may pick either piece).
    z : ndarray of int
        The piece binaries.
    """
    n = len(x)
    m = pieces[0].C.shape[0]
    z = model.add(len(pieces), 0.0, 1.0, integer=True)
    model.eq([(z, np.ones(len(pieces)))], 1.0)
    copies = [model.add(n) for _ in pieces]
    for j in range(n):
        model.eq([(x[j], 1.0)] + [(xp[j], -1.0) for xp in copies], 0.0)
    for p, xp, zp in zip(pieces, copies, z, strict=True):
        for row, rhs in zip(p.region.H, p.region.h, strict=True):
            model.le([(xp, row), (zp, -rhs)], 0.0)
    y = model.add(m)
    for o in range(m):
        terms = [(y[o], -1.0)]
        for p, xp, zp in zip(pieces, copies, z, strict=True):
            terms += [(xp, p.C[o]), (zp, p.d[o])]
        model.eq(terms, 0.0)
    return y, z
