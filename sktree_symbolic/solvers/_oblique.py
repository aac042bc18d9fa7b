r"""Greedy growth with oblique (hyperplane) splits: candidate directions and their scores.

``method="greedy"`` with ``split_type="oblique"`` grows the tree top-down and
breadth first as the axis-aligned greedy fit does
(:mod:`sktree_symbolic.solvers.greedy`): a node splits on the candidate
whose two children, scored as leaves by the shared leaf LP, cost least,

.. math::

    \lambda_c + \ell(\{i : a'x_i < b\}) + \ell(\{i : a'x_i \ge b\}),

when that is below the node's own leaf cost. The candidates are hyperplanes
``a'x >= b`` with at most ``max_split_features`` nonzero weights; the axis
splits are among them (one-hot ``a``), so an oblique tree can always use one.

Directions
----------
The normal ``a`` is searched in the scaled units of
:class:`~sktree_symbolic._problem.TreeProblem` (every feature in ``[0, 1]``),
from directions that are cheap and good:

* the axes;
* for every pair of features, the angles ``k pi / N_ANGLES`` (``k = 1 ..
  N_ANGLES - 1``, the axes left out);
* the gradient of a least-squares affine fit of the node's targets (one per
  output): the direction along which the law changes most;
* *piece differences*: for the best few axis splits, an affine fit of each
  child, by least absolute deviations (an LP; it passes through data points
  and ignores a minority of samples on another piece) and by trimmed least
  squares (refitted on the ``TRIM`` share of samples it fits best), and the
  difference of the two children's slopes. Two
  affine pieces of a continuous piecewise-affine law meet on the hyperplane
  ``(c_R - c_L)'x = d_L - d_R``: this is the direction of that face, exact
  when each child is dominated by one piece;
* a local search from the best of these: the normal is rotated in the plane
  of two features (one of its support and any other while the sparsity limit
  allows) by ``+-delta``, ``delta`` halved from ``pi / 16`` to ``pi /
  1024``, a move kept when it lowers the score.

Every direction keeps its ``max_split_features`` largest weights (in
magnitude). Along one direction the candidates are the thresholds between
consecutive distinct projections of the node's samples at least
``split_margin`` apart (in scaled units, the normal of unit length; so the
greedy tree is a feasible start of the oblique MILP, whose normals are
bounded by 1 in every weight); a least-squares proxy scores all of
them in one pass (:func:`~sktree_symbolic.solvers._screen.split_scores`),
the leaf LPs score the ``LP_PER_DIRECTION`` best of every direction, and
then all the ``max_thresholds`` quantile thresholds of the ``REFINE_TOP``
best directions.

Units and routing
-----------------
Projections are computed in the *user's* units with the normal the fitted
tree will have (:func:`~sktree_symbolic._problem.user_normal`, unit length),
summed as the routing rule sums them
(:meth:`~sktree_symbolic._tree.Split.project`), so the sample sets scored
here are exactly the ones the fitted tree routes, and
:func:`~sktree_symbolic._problem.unscale_tree` separates them.

The tree's refinement
---------------------
A split is chosen for two leaves; the subtrees grown below it can make another
hyperplane better (on a saturated slanted law a root split that is best for two
leaves leaves a few samples of one face on the wrong side). :func:`refine_tree`
(:meth:`ObliqueSplits.refine`) revisits every split of the grown tree, top
down, with the rest of the tree fixed: each of its samples prefers the side
whose subtree predicts it better, and the hyperplane separating them by their
preferred sides (the widest margin, or the least hinge loss weighted by what
the wrong side costs, an LP) replaces the split's when the tree, its leaves
re-solved, costs less. It never raises the cost.

What it costs and proves
------------------------
A node of ``m`` samples and ``p`` features scores at most ``p + 3 p (p - 1)
+ 7 n_outputs`` directions (axes, six angles per pair, one gradient and six
piece differences per output) plus the local search's moves, each with one
proxy pass and ``2 LP_PER_DIRECTION`` leaf LPs, and ``2 max_thresholds``
leaf LPs for each of the ``REFINE_TOP`` best directions. No bound is claimed (the
directions are heuristics) except when the root leaf costs at most
:math:`\lambda_c` (nothing can beat it). ``refine="exact"`` enumerates
axis-aligned splits only and is refused.
"""

from __future__ import annotations

from itertools import combinations

import numpy as np

from .._problem import user_normal
from .._tree import Leaf, Split, leaves_of, tree_cost
from ._screen import split_scores
from ._search import SearchTimeout, improves, thin_thresholds

__all__ = ["ObliqueSplits", "node_directions", "refine_tree", "N_ANGLES", "TRIM", "MIN_GAP",
           "LP_PER_DIRECTION", "REFINE_TOP", "REFINE_ROUNDS"]

N_ANGLES = 8
"""Angles per pair of features: ``k pi / N_ANGLES`` for ``k = 1 .. N_ANGLES - 1`` but the axes."""
TRIM = 0.6
"""Share of a child's samples a trimmed least-squares piece is refitted on."""
MIN_GAP = 1e-9
"""Smallest gap between consecutive projections (scaled units) a threshold is put in."""
LP_PER_DIRECTION = 3
"""Candidates per direction that the leaf LPs score (the proxy's best)."""
REFINE_TOP = 3
"""Directions whose ``max_thresholds`` quantile thresholds the leaf LPs all score."""
N_PIECE_SPLITS = 3
"""Best axis splits whose children's affine pieces give a direction."""
REFINE_ROUNDS = 4
"""Passes of :func:`refine_tree` over the tree's splits at most (it stops at a pass that
changes nothing)."""
SIDE_TOL = 1e-12
"""Smallest difference of a sample's two errors (weighted, scaled units) that gives it a side."""
RESTRUCTURE_SHIFTS = 2
"""Gaps of the projections on either side of a hyperplane's own threshold that
:meth:`_Refiner.restructure` also tries."""


def _sparsify(a, k):
    """``a`` with only its ``k`` largest weights in magnitude, unit length; ``None`` if zero."""
    a = np.asarray(a, dtype=np.float64).copy()
    if k < a.size:
        a[np.argsort(-np.abs(a), kind="stable")[k:]] = 0.0
    norm = np.linalg.norm(a)
    if not np.isfinite(norm) or norm == 0:
        return None
    a = a / norm
    a[np.abs(a) < 1e-12] = 0.0
    return a if a.any() else None


def _affine_slopes(X, Y, w):
    """Slopes of the weighted least-squares affine fit of each output: shape (n_outputs, p)."""
    A = np.column_stack([np.ones(len(X)), X]) * np.sqrt(w)[:, None]
    coef, *_ = np.linalg.lstsq(A, Y * np.sqrt(w)[:, None], rcond=None)
    return coef[1:].T


def _trimmed_slopes(X, Y, w):
    """Affine slopes refitted twice on the ``TRIM`` share of samples fitted best."""
    keep = np.arange(len(X))
    for _ in range(3):
        A = np.column_stack([np.ones(keep.size), X[keep]]) * np.sqrt(w[keep])[:, None]
        coef, *_ = np.linalg.lstsq(A, Y[keep] * np.sqrt(w[keep])[:, None], rcond=None)
        resid = np.abs(np.column_stack([np.ones(len(X)), X]) @ coef - Y).sum(axis=1)
        n_keep = max(X.shape[1] + 2, int(np.ceil(TRIM * len(X))))
        if n_keep >= len(X):
            break
        keep = np.sort(np.argsort(resid, kind="stable")[:n_keep])
    return coef[1:].T


L1_MAX_SAMPLES = 1000
"""Samples (evenly spaced) an L1 piece fit uses at most."""


def _l1_slopes(X, Y, w):
    """Slopes of the weighted least-absolute-deviations affine fit of each output, (n_outputs, p).

    An L1 fit passes through data points and ignores a minority that another
    affine piece holds, which least squares cannot; one small LP per output
    (HiGHS through scipy).
    """
    from scipy import sparse
    from scipy.optimize import linprog

    if len(X) > L1_MAX_SAMPLES:
        idx = np.unique(np.linspace(0, len(X) - 1, L1_MAX_SAMPLES).round().astype(int))
        X, Y, w = X[idx], Y[idx], w[idx]
    n, p = X.shape
    A = sparse.csr_matrix(np.column_stack([np.ones(n), X]))
    eye = sparse.identity(n, format="csr")
    A_ub = sparse.vstack([sparse.hstack([A, -eye]), sparse.hstack([-A, -eye])], format="csr")
    cost = np.concatenate([np.zeros(p + 1), w / w.sum()])
    bounds = [(None, None)] * (p + 1) + [(0, None)] * n
    out = []
    for o in range(Y.shape[1]):
        res = linprog(cost, A_ub=A_ub, b_ub=np.concatenate([Y[:, o], -Y[:, o]]), bounds=bounds,
                      method="highs")
        out.append(res.x[1:p + 1] if res.status == 0 else np.zeros(p))
    return np.array(out)


def node_directions(X, Y, w, features, max_split_features, piece_splits=()):
    """Candidate normals (scaled units, unit length) of one node, without duplicates.

    Parameters
    ----------
    X : ndarray (m, p)
        The node's scaled features.
    Y : ndarray (m, n_outputs)
    w : ndarray (m,)
        Sample weights.
    features : list of int
        The splittable features.
    max_split_features : int
    piece_splits : sequence of ndarray of bool
        Left masks (within the node) of good axis splits, for the piece
        differences.

    Returns
    -------
    directions : list of ndarray (p,)
        Axes first, then pairs with angles, least-squares gradients and piece
        differences (module docstring).
    """
    p = X.shape[1]
    out = []

    def add(a):
        a = _sparsify(a, max_split_features)
        if a is None:
            return
        # a and -a are the same hyperplane: keep the first nonzero weight positive
        a = a * np.sign(a[np.flatnonzero(a)[0]])
        if not any(np.allclose(a, b, rtol=0, atol=1e-12) for b in out):
            out.append(a)

    for f in features:
        add(np.eye(p)[f])
    if max_split_features >= 2:
        for i, j in combinations(features, 2):
            for k in range(1, N_ANGLES):
                if 2 * k == N_ANGLES:
                    continue
                a = np.zeros(p)
                a[i], a[j] = np.cos(k * np.pi / N_ANGLES), np.sin(k * np.pi / N_ANGLES)
                add(a)
        cols = np.zeros(p, dtype=bool)
        cols[features] = True
        if len(X) > cols.sum() + 1:
            for g in _affine_slopes(X[:, cols], Y, w):
                a = np.zeros(p)
                a[cols] = g
                add(a)
            for left in piece_splits:
                if min(left.sum(), (~left).sum()) < cols.sum() + 2:
                    continue
                for fit in (_l1_slopes, _trimmed_slopes):
                    sl = fit(X[left][:, cols], Y[left], w[left])
                    sr = fit(X[~left][:, cols], Y[~left], w[~left])
                    for d in sr - sl:
                        a = np.zeros(p)
                        a[cols] = d
                        add(a)
    return out


class _Scorer:
    """Scores of candidate splits of one node along directions, by proxy and leaf LPs."""

    def __init__(self, problem, leaves, deadline):
        self.problem = problem
        self.leaves = leaves
        self.deadline = deadline
        self.lp = leaves.leaf_problem
        self.lam = float(problem.split_penalty)
        self.n = problem.n_samples

    def cost(self, rows, timed=True):
        mask = np.zeros(self.n, dtype=bool)
        mask[rows] = True
        return float(self.leaves.cost(mask, deadline=self.deadline if timed else None))

    def along(self, samples, a):
        """``(rows sorted by projection, values, n_left of every candidate)`` of direction ``a``."""
        support = np.flatnonzero(a)
        if support.size == 1:  # an axis split, as unscale_tree makes it: the feature itself
            f = int(support[0])
            values = np.sign(a[f]) * self.problem.X_user[samples, f]
        else:
            # the user normal unscale_tree will compute from a, summed as routing sums it
            normal = user_normal(a, self.problem.X_user)
            probe = Split(feature=0, threshold=0.0, left=None, right=None, normal=normal)
            values = probe.project(self.problem.X_user[samples])
        scaled = self.problem.X[samples] @ a  # for the gap test only
        order = np.argsort(values, kind="stable")
        rows, v, vs = samples[order], values[order], scaled[order]
        # split_margin as the MILP's: a greedy tree is a feasible start of the oblique MILP
        gap = max(MIN_GAP, float(self.problem.settings.split_margin))
        n_left = np.flatnonzero((v[1:] > v[:-1]) & (np.abs(vs[1:] - vs[:-1]) >= gap)) + 1
        return rows, vs, n_left

    def proxy(self, rows, n_left):
        if n_left.size == 0:
            return np.zeros(0)
        return split_scores(self.lp.Phi, self.lp.Y, self.lp.sample_weight, self.lp.output_weight,
                            rows, n_left)

    def lp_score(self, rows, n_left, js):
        """Best ``(cost, j)`` among candidates ``js`` by the leaf LPs (inf if none)."""
        best = (np.inf, -1)
        for j in js:
            total = self.lam + self.cost(rows[: n_left[j]]) + self.cost(rows[n_left[j]:])
            if improves(total, best[0]):
                best = (total, int(j))
        return best


def _best_split(scorer, samples, leaf_cost, settings):
    """The cheapest split of a node and whether the deadline stopped its search.

    Returns ``((cost, scaled normal, scaled threshold, left rows, right rows), stopped)``,
    the split ``None`` when none improves on ``leaf_cost``. At the deadline the
    best split scored so far is returned with ``stopped=True``.
    """
    problem = scorer.problem
    features = [f for f in problem.splittable if np.ptp(problem.X[samples, f]) > 0]
    if not features:
        return None, False
    k = int(settings.max_split_features)
    Xn, Yn = problem.X[samples], problem.Y[samples]
    wn = problem.sample_weight[samples] / problem.sample_weight[samples].sum()
    K = settings.max_thresholds

    evaluated = {}

    def evaluate(a, full=False):
        """Score direction ``a``: the proxy's best candidates, and with ``full`` every quantile."""
        key = tuple(np.round(a, 15))
        if key in evaluated and (evaluated[key][-1] or not full):
            return evaluated[key]
        rows, v, n_left = scorer.along(samples, a)
        if n_left.size == 0:
            entry = (np.inf, a, rows, v, n_left, -1, full)
        else:
            js = np.argsort(scorer.proxy(rows, n_left), kind="stable")[:LP_PER_DIRECTION]
            if full:
                js = np.union1d(js, thin_thresholds(n_left.size, K))
            cost, j = scorer.lp_score(rows, n_left, np.sort(js))
            entry = (cost, a, rows, v, n_left, j, full)
        evaluated[key] = entry
        return entry

    def search():
        # the axes first: their best splits seed the piece differences
        axes = [evaluate(np.eye(problem.n_features)[f]) for f in features]
        order = sorted(range(len(axes)), key=lambda i: axes[i][0])
        pieces = []
        for i in order[:N_PIECE_SPLITS]:
            cost, _, rows, _, n_left, j, _ = axes[i]
            if j >= 0:
                left = np.isin(samples, rows[: n_left[j]])
                pieces.append(left)
        for a in node_directions(Xn, Yn, wn, features, k, pieces):
            evaluate(a)
        ranked = sorted(evaluated.values(), key=lambda e: e[0])
        for entry in ranked[:REFINE_TOP]:
            evaluate(entry[1], full=True)
        best = min(evaluated.values(), key=lambda e: e[0])
        # local search: rotations of the best normal in planes of two features
        if k >= 2 and len(features) >= 2 and np.isfinite(best[0]):
            delta = np.pi / 16
            while delta >= np.pi / 1024:
                improved = False
                a = best[1]
                support = [f for f in features if a[f] != 0]
                for i in support:
                    for j in features:
                        if j == i or (a[j] == 0 and len(support) >= k):
                            continue
                        for sign in (1.0, -1.0):
                            c, s = np.cos(sign * delta), np.sin(sign * delta)
                            b = a.copy()
                            b[i], b[j] = c * a[i] - s * a[j], s * a[i] + c * a[j]
                            b = _sparsify(b, k)
                            if b is None:
                                continue
                            entry = evaluate(b)
                            if improves(entry[0], best[0]):
                                best, improved = entry, True
                if improved:
                    best = min(best, evaluate(best[1], full=True), key=lambda e: e[0])
                else:
                    delta /= 2

    stopped = False
    try:
        search()
    except SearchTimeout:  # keep the best split scored so far (every cost it holds was computed)
        stopped = True
    if not evaluated:
        return None, stopped
    best = min(evaluated.values(), key=lambda e: e[0])
    cost, a, rows, v, n_left, j, _ = best
    if j < 0 or not improves(cost, leaf_cost):
        return None, stopped
    # the scaled threshold between the two sides (unscale_tree recomputes it in user units)
    lo, hi = v[: n_left[j]].max(), v[n_left[j]:].min()
    return (cost, a, float(0.5 * (lo + hi)), rows[: n_left[j]], rows[n_left[j]:]), stopped


class ObliqueSplits:
    """The split finder of the greedy growth with oblique splits
    (:func:`~sktree_symbolic.solvers.greedy.grow`).

    Parameters
    ----------
    problem : TreeProblem
        ``settings.split_type == "oblique"``; ``max_split_features``,
        ``max_thresholds`` and ``split_margin`` are used.
    leaves : LeafCache
        The growth's leaf costs.

    Calling it with a leaf and its level gives ``(split, True, stopped)``
    (:func:`~sktree_symbolic.solvers.greedy.grow`'s finder): the cheapest
    split found (:func:`_best_split`), with its normal and threshold in
    scaled units (every split is given as a normal, axis ones one-hot:
    :func:`~sktree_symbolic._problem.unscale_tree` maps the normal to the
    user's units, turns one-hot ones into axis splits and recomputes the
    thresholds from the samples, with the very projections scored here), or
    ``None``.
    """

    def __init__(self, problem, leaves):
        self.scorer = _Scorer(problem, leaves, problem.deadline)
        self.leaves = leaves

    def refine(self, root):
        """``(root, stopped)``: the grown tree with its hyperplanes refined (:func:`refine_tree`)."""
        return refine_tree(self.scorer.problem, self.leaves, root, self.scorer.problem.deadline)

    def __call__(self, leaf, level):
        scorer = self.scorer
        found, stopped = _best_split(scorer, leaf.samples, leaf.cost, scorer.problem.settings)
        if found is None:
            return None, True, stopped
        _, normal, threshold, left, right = found
        # the children's LPs were solved while scoring (cache hits): no deadline here
        left, right = (Leaf(samples=np.sort(rows), cost=scorer.cost(rows, timed=False))
                       for rows in (left, right))
        return (Split(feature=0, threshold=threshold, normal=normal, samples=leaf.samples,
                      left=left, right=right), True, stopped)


# ------------------------------------------------------------------ the tree's refinement
# A greedy split is chosen for two leaves; the subtrees grown below it can make another
# hyperplane better. Tree alternating optimisation (Carreira-Perpinan and Tavallali, 2018): fix
# everything but one split; each of its samples then has a preferred side (the one whose
# subtree, as it is, predicts it better), and the split's best hyperplane is the one that
# separates the samples by their preferred sides, each weighted by what the wrong side costs
# it. The weighted hinge loss of that separation is an LP; its hyperplane is kept when the
# tree, its leaves re-solved, costs less.


def _leaf_errors(lp, coef, rows):
    """Weighted absolute error of every sample of ``rows`` under one leaf's coefficients."""
    pred = lp.Phi[rows] @ coef.T
    return (np.abs(lp.Y[rows] - pred) * lp.output_weight).sum(axis=1) * lp.sample_weight[rows]


def _separating_hyperplane(X, side, weight, cols, margin):
    """``(a, b)``, ``a`` on ``cols`` with every weight in ``[-1, 1]`` (the oblique MILP's
    normals): the hyperplane ``a'x = b`` that separates the samples by ``side`` (+1 right,
    -1 left) with the widest margin when they are separable by more than ``margin``, else
    the one of least weighted hinge loss ``sum_i weight_i max(0, margin - side_i (a'x_i -
    b))``; ``None`` if an LP fails or ``a`` is zero.

    The widest margin matters: a hinge-loss optimum sits on a vertex that passes as close
    to the samples as the loss allows, and the threshold would then fall within a sample
    gap narrower than ``split_margin``.
    """
    from scipy import sparse
    from scipy.optimize import linprog

    m, q = len(X), len(cols)
    signed = sparse.csr_matrix(-side[:, None] * X[:, cols])
    # widest margin: max delta subject to side_i (a'x_i - b) >= delta
    A = sparse.hstack([signed, sparse.csr_matrix(side[:, None]), sparse.csr_matrix(np.ones((m, 1)))],
                      format="csr")
    bounds = [(-1.0, 1.0)] * q + [(-(q + 1.0), q + 1.0), (None, 1.0)]
    res = linprog(np.concatenate([np.zeros(q + 1), [-1.0]]), A_ub=A, b_ub=np.zeros(m), bounds=bounds,
                  method="highs")
    if res.status == 0 and res.x[-1] > margin:
        x = res.x
    else:  # not separable by the margin: least weighted hinge loss;  -side_i (a'x_i - b) - xi_i <= -margin
        A = sparse.hstack([signed, sparse.csr_matrix(side[:, None]), -sparse.identity(m, format="csr")],
                          format="csr")
        bounds = [(-1.0, 1.0)] * q + [(-(q + 1.0), q + 1.0)] + [(0, None)] * m
        res = linprog(np.concatenate([np.zeros(q + 1), weight / weight.sum()]), A_ub=A,
                      b_ub=np.full(m, -margin), bounds=bounds, method="highs")
        if res.status != 0:
            return None
        x = res.x
    if not np.any(x[:q]):
        return None
    a = np.zeros(X.shape[1])
    a[cols] = x[:q]
    return a, float(x[q])


class _Refiner:
    """:func:`refine_tree`'s state: the problem, the leaf costs and every leaf's coefficients."""

    def __init__(self, problem, leaves, deadline):
        self.problem = problem
        self.leaves = leaves
        self.lp = leaves.leaf_problem
        self.deadline = deadline
        self.lam = float(problem.split_penalty)
        self.gap = max(MIN_GAP, float(problem.settings.split_margin))
        self.k = int(problem.settings.max_split_features)
        self._coef = {}

    def mask(self, rows):
        mask = np.zeros(self.problem.n_samples, dtype=bool)
        mask[rows] = True
        return mask

    def coef(self, leaf):
        key = leaf.samples.tobytes()
        if key not in self._coef:
            self._coef[key] = self.lp.solve(leaf.samples)[1]
        return self._coef[key]

    def errors(self, node, rows):
        """The error of each of ``rows`` routed through ``node`` as it is (leaves unchanged)."""
        if isinstance(node, Leaf):
            return _leaf_errors(self.lp, self.coef(node), rows)
        right = self.problem.X[rows] @ node.normal >= node.threshold
        out = np.empty(len(rows))
        out[~right] = self.errors(node.left, rows[~right])
        out[right] = self.errors(node.right, rows[right])
        return out

    def cost(self, node):
        return tree_cost(node, self.lam)

    def route(self, node, rows):
        """``node`` with its splits kept and ``rows`` (not empty) routed through it, leaves
        re-solved; a split whose samples all go one way is replaced by that side (the tree
        loses a split); ``None`` if a split separates two samples closer than the split
        margin."""
        if isinstance(node, Leaf):
            return Leaf(samples=rows, cost=float(self.leaves.cost(self.mask(rows), deadline=self.deadline)))
        go = self.problem.X[rows] @ node.normal >= node.threshold
        if go.all():
            return self.route(node.right, rows)
        if not go.any():
            return self.route(node.left, rows)
        return self.split(node.normal, node.threshold, rows, node.left, node.right)

    def split(self, normal, threshold, rows, left, right):
        proj = self.problem.X[rows] @ normal
        go = proj >= threshold
        if go.all() or not go.any() or proj[go].min() - proj[~go].max() < self.gap:
            return None
        new_left = self.route(left, rows[~go])
        new_right = None if new_left is None else self.route(right, rows[go])
        if new_right is None:
            return None
        return Split(feature=0, threshold=float(threshold), normal=normal, samples=rows,
                     left=new_left, right=new_right)

    def improve(self, node):
        """``node`` with a better hyperplane for its subtrees as they are, or ``node``."""
        rows = node.samples
        d = self.errors(node.left, rows) - self.errors(node.right, rows)  # > 0: right is better
        care = np.abs(d) > SIDE_TOL
        if not care.any():
            return node
        X = self.problem.X
        cols = [f for f in self.problem.splittable if np.ptp(X[rows, f]) > 0]
        if len(cols) > self.k:  # stay on the normal's own features (at most max_split_features)
            cols = [f for f in cols if node.normal[f] != 0]
        # the margin of the normal of unit length is at least split_margin
        found = _separating_hyperplane(X[rows[care]], np.sign(d[care]), np.abs(d[care]), cols,
                                       self.gap * np.sqrt(len(cols)))
        if found is None:
            return node
        a, b = found
        norm = np.linalg.norm(a)
        normal = _sparsify(a, self.k)
        if normal is None:
            return node
        # thresholds between consecutive projections, the ones nearest the LP's offset
        v = np.unique(X[rows] @ normal)
        mids = 0.5 * (v[1:] + v[:-1])[np.diff(v) >= self.gap]
        if mids.size == 0:
            return node
        best, best_cost = node, self.cost(node)
        for t in mids[np.argsort(np.abs(mids - b / norm), kind="stable")[:2]]:
            candidate = self.split(normal, t, rows, node.left, node.right)
            if candidate is not None and improves(self.cost(candidate), best_cost):
                best, best_cost = candidate, self.cost(candidate)
        return best

    def shifted(self, planes, rows):
        """Each of ``planes`` with its threshold, and moved to the :data:`RESTRUCTURE_SHIFTS`
        nearest gaps of ``rows``'s projections on either side: a child's hyperplane was placed
        between its own samples only, and heading the subtree it may hold one sample on the
        wrong side, which a split of its own then isolates."""
        for normal, threshold in planes:
            yield normal, threshold
            v = np.unique(self.problem.X[rows] @ normal)
            mids = 0.5 * (v[1:] + v[:-1])[np.diff(v) >= self.gap]
            at = np.searchsorted(mids, threshold)
            for t in np.r_[mids[max(at - RESTRUCTURE_SHIFTS, 0):at], mids[at:at + RESTRUCTURE_SHIFTS + 1]]:
                if t != threshold:
                    yield normal, float(t)

    def restructure(self, node):
        """``node`` rebuilt from its own hyperplanes when that costs less, or ``node``.

        The hyperplanes of ``node`` and of its split children each may head the subtree;
        each side of it is then a leaf, one of those hyperplanes over two leaves, or one of
        ``node``'s subtrees as it is (routed and re-solved by :meth:`route`). Refining one
        split at a time cannot reorder splits or remove one: on a saturated slanted law
        the greedy root cuts the linear band, which its two subtrees then fit twice (four
        leaves, one split too many, the same coefficients twice), where the law's tree
        heads with the hyperplane of one face and needs three leaves
        (docs/oblique.md). No candidate is higher than ``node``.
        """
        planes = [(n.normal, n.threshold) for n in (node, node.left, node.right) if isinstance(n, Split)]
        if len(planes) < 2:
            return node
        sides = [Leaf(samples=None)]
        sides += [Split(feature=0, threshold=t, normal=a, left=Leaf(samples=None), right=Leaf(samples=None))
                  for a, t in planes]
        sides += [n for n in (node.left, node.right) if isinstance(n, Split)]
        best, best_cost = node, self.cost(node)
        fewer = []  # candidates of fewer leaves: (cost, order, tree)
        n_leaves = len(leaves_of(node))
        for normal, threshold in self.shifted(planes, node.samples):
            for left in sides:
                for right in sides:
                    candidate = self.split(normal, threshold, node.samples, left, right)
                    if candidate is None:
                        continue
                    cost = self.cost(candidate)
                    if improves(cost, best_cost):
                        best, best_cost = candidate, cost
                    if len(leaves_of(candidate)) < n_leaves:
                        fewer.append((cost, len(fewer), candidate))
        # a tree of fewer leaves can need a new heading hyperplane, which none of the old ones
        # is: one refinement step (improve) on the cheapest few
        for _, _, candidate in sorted(fewer, key=lambda c: c[:2])[:REFINE_TOP]:
            moved = self.improve(candidate)
            if moved is not candidate:
                cost = self.cost(moved)
                if improves(cost, best_cost):
                    best, best_cost = moved, cost
        return best

    def visit(self, node):
        """One pass over ``node``'s subtree, top down; ``(node, changed)``."""
        if isinstance(node, Leaf):
            return node, False
        new = self.restructure(self.improve(node))
        changed = new is not node
        new.left, changed_left = self.visit(new.left)
        new.right, changed_right = self.visit(new.right)
        return new, changed or changed_left or changed_right


def refine_tree(problem, leaves, root, deadline=None):
    """The greedy tree ``root`` with its hyperplanes refined, and whether the deadline stopped it.

    Tree alternating optimisation of the splits (comment above): top down, every split's
    hyperplane is replaced by the weighted separation of its samples' preferred sides when
    the tree, its leaves re-solved on the new sets, costs less (by
    :func:`~sktree_symbolic.solvers._search.improves`); at most :data:`REFINE_ROUNDS`
    passes, stopping at one that changes nothing. The tree's cost never rises; its
    splits are kept but for those left with samples on one side only, which go.
    Normals are in scaled units, with at most ``max_split_features`` weights (the
    features of the split's own normal when there are more), thresholds between
    samples at least ``split_margin`` apart.
    """
    if isinstance(root, Leaf):
        return root, False
    refiner = _Refiner(problem, leaves, deadline)
    try:
        for _ in range(REFINE_ROUNDS):
            root, changed = refiner.visit(root)
            if not changed:
                break
    except SearchTimeout:  # every tree the pass built is whole; the last kept one stands
        return root, True
    return root, False
