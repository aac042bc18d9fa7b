"""MILP heap ids to and from ``Split``/``Leaf`` trees, for the axis and the oblique model alike.

The models (:mod:`.formulation`, :mod:`.oblique`) number their nodes as a
heap: ``1`` is the root, node ``n`` has children ``2n`` and ``2n + 1``, the
terminal nodes ``2^D .. 2^{D+1} - 1`` hold the samples and the coefficients.
This module is the one place that reads a tree into the model's columns and
out of them:

* :func:`canonical_tree`: a tree in the form the model holds it (no split
  with an empty side; with one splittable feature, the rotation (1b) asks);
* :func:`start_vector`: the column values of a tree (a MIP start), a leaf at
  the left-most terminal node below it;
* :func:`extract_tree`: the tree of the solver's column values.

A split is read the same way in both models, as a normal ``a`` (one-hot for an
axis split) and a threshold; only the columns differ: the axis model has a
feature choice ``a_fn`` in ``{0, 1}`` (``d_n`` itself with one splittable
feature) and ``b_n`` the smallest value sent right, the oblique one weights
``a_fn`` in ``[-1, 1]`` (scaled to ``max |a_f| = 1``), support binaries
``s_fn`` and ``b_n`` the smallest projection sent right.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..._leaf import sided_error
from ..._tree import Leaf, Split, split_threshold

__all__ = ["canonical_tree", "start_vector", "extract_tree", "SUPPORT_TOL"]

SUPPORT_TOL = 0.5
"""A weight counts as nonzero in an extracted oblique normal when its support binary exceeds this."""


def _is_oblique(model):
    return getattr(model, "oblique", False)


# ------------------------------------------------------------------ canonical form


def _prune_empty(node):
    """The same tree without splits that send every sample one way."""
    if isinstance(node, Leaf):
        return node
    if len(node.left.samples) == 0:
        return _prune_empty(node.right)
    if len(node.right.samples) == 0:
        return _prune_empty(node.left)
    return replace(node, left=_prune_empty(node.left), right=_prune_empty(node.right))


def _rotate_canonical(node):
    """With one feature: rotate until no split has a branching left and a leaf right child.

    ``Split(Split(A, B), C)`` with leaf ``C`` cuts the same intervals as
    ``Split(A, Split(B, C))``, with the same splits, and no greater height
    (``1 + max(h_A, 1 + max(h_B, 0)) <= 2 + max(h_A, h_B)``), so (1b) loses no
    tree. The new right subtree has fewer leaves than the node, so the
    recursion ends.
    """
    if isinstance(node, Leaf):
        return node
    left, right = _rotate_canonical(node.left), _rotate_canonical(node.right)
    if isinstance(left, Split) and isinstance(right, Leaf):
        new_right = replace(node, samples=np.concatenate([left.right.samples, right.samples]),
                            left=left.right, right=right)
        return replace(left, samples=node.samples, right=_rotate_canonical(new_right))
    return replace(node, left=left, right=right)


def canonical_tree(model, root):
    """``root`` in the model's canonical form: no empty sides, (1b) with one feature, and
    in the oblique model no split with a negative weight on the first splittable feature.

    The leaves' placement at the left-most terminal node below them is done by
    :func:`start_vector`; (9) then holds because a tree routes by thresholds.
    """
    root = _prune_empty(root)
    if model.one_feature:
        root = _rotate_canonical(root)
    if _is_oblique(model):
        root = _mirror_oblique(root, model.splittable[0])
    return root


def _mirror_oblique(node, first):
    """The same tree with every oblique split's weight on feature ``first`` made non-negative.

    ``normal . x >= t`` and ``-normal . x >= -t`` with the sides swapped route alike (no
    sample lies on a threshold); the oblique model keeps only the first
    (:func:`.oblique.build_model`'s symmetry bound ``a_{first, n} >= 0``).
    """
    if isinstance(node, Leaf):
        return node
    left, right = _mirror_oblique(node.left, first), _mirror_oblique(node.right, first)
    if node.normal is not None and node.normal[first] < 0:
        return replace(node, normal=-np.asarray(node.normal), threshold=-node.threshold, left=right,
                       right=left)
    return replace(node, left=left, right=right)


# ------------------------------------------------------------------ tree -> columns


def _height(node):
    return 0 if isinstance(node, Leaf) else 1 + max(_height(node.left), _height(node.right))


def _normal(model, node):
    """The scaled normal of a ``Split`` over all features (one-hot for an axis split)."""
    if node.normal is not None:
        return np.asarray(node.normal, dtype=np.float64)
    a = np.zeros(model.problem.n_features)
    a[node.feature] = 1.0
    return a


def _split_columns(model, x, node, heap, index):
    """Set the columns ``a`` (and ``s``) and ``b`` of the split ``node`` at heap id ``heap``."""
    p = model.problem
    if not _is_oblique(model):
        feature = node.feature
        if node.normal is not None:  # an oblique split on one feature is an axis split
            support = np.flatnonzero(node.normal)
            feature = int(support[0]) if support.size == 1 else node.feature
        if feature not in index:
            raise ValueError(f"The start tree splits on feature {feature}, which takes "
                             "a single value.")
        x[model.col_a(index[feature], heap)] = 1.0
        x[model.col_b(heap)] = float(p.X[node.right.samples, feature].min())
        return
    a = _normal(model, node)
    support = np.flatnonzero(a)
    if any(f not in index for f in support) or support.size > model.max_split_features:
        raise ValueError(f"The start tree's split {a.tolist()} uses a feature that takes one "
                         f"value or more than max_split_features={model.max_split_features}.")
    a = a / np.abs(a).max()  # the largest gap the box of the weights allows
    fi = np.arange(len(model.splittable))
    x[model.col_a(fi, heap)] = a[model.splittable]
    x[model.col_s(fi, heap)] = (a[model.splittable] != 0).astype(float)
    x[model.col_b(heap)] = float((p.X[node.right.samples] @ a).min())


def start_vector(model, root, leaf_problem):
    """The column values of the tree ``root`` (in canonical form, :func:`canonical_tree`).

    Leaves without coefficients get them from ``leaf_problem``. A split's
    threshold is the smallest value (projection) it sends right, which meets
    the routing rows; an oblique split's normal is scaled to ``max |a_f| = 1``.

    Returns
    -------
    x : ndarray of shape (n_col,)
    objective : float
        The tree's objective (scaled).

    Raises
    ------
    ValueError
        If the tree is deeper than the model, splits on a feature the model
        cannot split on, or (oblique model) has more than
        ``max_split_features`` weights in a split.
    """
    p = model.problem
    if _height(root) > model.depth:
        raise ValueError(f"The start tree has depth {_height(root)}, more than the model's "
                         f"{model.depth}.")
    x = np.zeros(model.n_col)
    if _is_oblique(model):
        # A node that does not branch (a = 0) holds its samples on the left: (4o) needs mu <= b.
        x[model.col_b(np.arange(1, model.n_internal + 1))] = model.margin
    index = {f: k for k, f in enumerate(model.splittable)}
    ks = np.arange(p.n_basis)
    total = [0.0]

    def visit(node, heap):
        if isinstance(node, Leaf):
            while heap < model.n_leaves:
                heap *= 2
            q = heap - model.n_leaves
            if node.coef is None or node.cost is None:
                node.cost, node.coef = leaf_problem.solve(node.samples)
            coef = np.asarray(node.coef, dtype=np.float64).reshape(p.n_outputs, p.n_basis)
            coef = np.clip(coef, model.coef_lower, model.coef_upper)
            s = np.asarray(node.samples, dtype=np.intp)
            x[model.col_z(s, q)] = 1.0
            for o in range(p.n_outputs):
                x[model.col_c(q, o, ks, +1)] = np.maximum(coef[o], 0.0)
                x[model.col_c(q, o, ks, -1)] = np.maximum(-coef[o], 0.0)
                x[model.col_e(s, o)] = sided_error(p.Y[s, o] - p.Phi[s] @ coef[o],
                                                   None if p.censored is None else p.censored[s, o])
            total[0] += leaf_problem.cost(s, coef)
            return
        x[model.col_d(heap)] = 1.0
        _split_columns(model, x, node, heap, index)
        total[0] += p.split_penalty
        visit(node.left, 2 * heap)
        visit(node.right, 2 * heap + 1)

    visit(root, 1)
    return x, total[0]


# ------------------------------------------------------------------ columns -> tree


class _Leak(Exception):
    """The solver's assignment is not reproduced by any threshold (tolerances leaked)."""


class _Test:
    """The test of one heap node in the solver's values: its normal and how it reads samples."""

    def __init__(self, model, x, node):
        p = model.problem
        self.X = p.X
        if _is_oblique(model):
            fi = np.arange(len(model.splittable))
            keep = x[model.col_s(fi, node)] > SUPPORT_TOL
            self.normal = np.zeros(p.n_features)
            self.normal[np.asarray(model.splittable)[keep]] = x[model.col_a(fi[keep], node)]
            self.feature = None
            self.half_gap = 0.5 * model.margin
        else:
            F = model.splittable
            self.feature = (F[0] if len(F) == 1
                            else F[int(np.argmax(x[model.col_a(np.arange(len(F)), node)]))])
            self.normal = None
            self.half_gap = 0.5 * model.eps[self.feature]
        self.b = x[model.col_b(node)]

    @property
    def void(self):
        """An oblique node without weights (it sends every sample left)."""
        return self.normal is not None and not self.normal.any()

    def values(self, samples):
        if self.normal is None:
            return self.X[samples, self.feature]
        return self.X[samples] @ self.normal

    def split(self, samples, left, right):
        """The ``Split`` between the samples ``left`` and ``right`` (the children's samples),
        its threshold the midpoint of their values."""
        thr = float(split_threshold(self.values(left.samples).max(),
                                    self.values(right.samples).min()))
        return Split(feature=0 if self.feature is None else self.feature, threshold=thr,
                     normal=self.normal, samples=samples, left=left, right=right)


def extract_tree(model, x):
    """The tree of the column values ``x`` as ``Split``/``Leaf`` nodes with samples.

    Samples follow the solver's assignment ``z``; a split's threshold is the
    midpoint (in scaled units) between the largest value (projection) sent
    left and the smallest sent right; an oblique normal keeps the weights
    whose support binary is set. A split that sends every sample one way is
    removed. If the assignment cannot come from the split (a tolerance
    leaking through a big-M), samples are routed by the solver's thresholds
    instead (at ``b - eps_f / 2``, oblique ``b - margin / 2``), which always
    gives a valid tree; ``model.rerouted`` says so.

    Returns
    -------
    root : Split or Leaf
    """
    p = model.problem
    model.rerouted = False
    z = x[model.col_z(np.arange(p.n_samples)[:, None], np.arange(model.n_leaves)[None, :])]
    terminal = np.argmax(z, axis=1)
    d = x[model.col_d(np.arange(1, model.n_internal + 1))] > 0.5

    def by_assignment(node, samples):
        if node > model.n_internal or not d[node - 1]:
            return Leaf(samples=samples)
        lo_q, mid_q = model.leaf_range(2 * node)
        left = samples[(terminal[samples] >= lo_q) & (terminal[samples] < mid_q)]
        right = samples[terminal[samples] >= mid_q]
        if left.size == 0:
            return by_assignment(2 * node + 1, samples)
        if right.size == 0:
            return by_assignment(2 * node, samples)
        test = _Test(model, x, node)
        if test.void or not test.values(left).max() < test.values(right).min():
            raise _Leak
        return test.split(samples, by_assignment(2 * node, left), by_assignment(2 * node + 1, right))

    def by_threshold(node, samples):
        if node > model.n_internal or not d[node - 1]:
            # the left-most path holds a node's samples when it does not branch
            return Leaf(samples=samples)
        test = _Test(model, x, node)
        if test.void:
            return by_threshold(2 * node, samples)
        go_right = test.values(samples) >= test.b - test.half_gap
        left, right = samples[~go_right], samples[go_right]
        if left.size == 0:
            return by_threshold(2 * node + 1, samples)
        if right.size == 0:
            return by_threshold(2 * node, samples)
        return test.split(samples, by_threshold(2 * node, left), by_threshold(2 * node + 1, right))

    samples = np.arange(p.n_samples)
    try:
        return by_assignment(1, samples)
    except _Leak:
        model.rerouted = True
        return by_threshold(1, samples)
