"""The fitted tree as plain arrays, and the one routing rule every path follows.

A fitted :class:`SymbolicTree` mirrors scikit-learn's ``tree_``: nodes are
numbered in depth-first (pre-)order from the root 0, ``children_left[n] ==
children_right[n] == TREE_LEAF`` marks a leaf, and ``feature``/``threshold``
are ``TREE_UNDEFINED`` there. Each node carries the coefficients ``c_{kn}`` of
its expression ``y = sum_k c_{kn} phi_k(x)`` (zero on branching nodes, as in
the paper's eq. 7).

Routing rule (shared by the MILP's extraction check, ``predict``, ``apply``
and the generated code): a sample goes to the right child when
``x[feature] >= threshold`` and to the left child otherwise. ``predict`` and
``apply`` refuse NaN inputs; the generated code propagates NaN.

The one tree walker, :func:`walk`, folds a :class:`SymbolicTree` from its
leaves up; :func:`leaf_paths` (every leaf with the :class:`Condition` s on
its path), :func:`leaf_boxes` (every leaf's region within given limits) and
:func:`route` (one state's leaf) are built on it or on :func:`goes_right`.
Text, sympy, LaTeX, generated code, CasADi, plots and policies all use
these, so they cannot disagree on a path.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

TREE_LEAF = -1
TREE_UNDEFINED = -2

__all__ = ["TREE_LEAF", "TREE_UNDEFINED", "Split", "Leaf", "SymbolicTree", "goes_right",
           "split_threshold", "RIGHT_OPERATOR", "LEFT_OPERATOR", "Condition", "walk", "leaf_paths",
           "leaf_boxes", "route"]


def goes_right(x, threshold):
    """The routing rule: ``True`` where a sample goes to the right child.

    Works on numbers, arrays and symbols alike (a sympy symbol gives the
    relational ``x >= threshold``, a CasADi one its ``>=`` expression); the
    generated code writes :data:`RIGHT_OPERATOR`, which is this comparison's
    operator (a test checks the two agree).
    """
    return x >= threshold


RIGHT_OPERATOR = ">="
"""The operator of :func:`goes_right`, written by the text and code exports."""
LEFT_OPERATOR = "<"
"""Its negation for non-NaN values: the test of the left branch."""


@dataclass(frozen=True)
class Condition:
    """One test on the path to a leaf: the branch taken at branching node ``node``.

    A state satisfies it when ``goes_right(a'x, threshold) == right``, where
    the linear form ``a'x`` is given by :meth:`terms` (for an axis split, the
    one term ``(feature, 1.0)``, i.e. ``x[feature]``). Emitters print a
    condition from :meth:`terms`, ``threshold`` and ``right`` only, so an
    oblique split (several terms) needs a new :meth:`terms`, not a new emitter.

    Attributes
    ----------
    node : int
        The branching node's id in the tree.
    feature : int
        The feature tested.
    threshold : float
        The split's threshold ``b``.
    right : bool
        ``True`` for the right branch (``a'x >= b``), ``False`` for the left
        one (``a'x < b``).
    """

    node: int
    feature: int
    threshold: float
    right: bool

    def terms(self):
        """The linear form ``a'x`` as ``((feature, coefficient), ...)``."""
        return ((self.feature, 1.0),)

    def value(self, x):
        """``a'x`` for one state ``x`` (a sequence indexed by feature)."""
        (f, a), *rest = self.terms()
        if not rest and a == 1.0:
            return x[f]  # an axis split: the feature itself, no rounding
        return sum((c * x[g] for g, c in rest), a * x[f])

    def holds(self, x):
        """Whether state ``x`` takes this branch (the routing rule; ``False`` for NaN on the right)."""
        return bool(goes_right(self.value(x), self.threshold)) == self.right

    def flipped(self):
        """The same test, the other branch."""
        return replace(self, right=not self.right)

    def format_form(self, name, number):
        """``a'x`` as text: ``name(f)`` per feature, ``number(|a|)`` per coefficient
        (left out when 1), the signs between terms; the name alone for an axis split."""
        text = ""
        for i, (f, a) in enumerate(self.terms()):
            body = name(f) if abs(a) == 1.0 else f"{number(abs(a))}*{name(f)}"
            sign = ("-" if a < 0 else "") if i == 0 else (" - " if a < 0 else " + ")
            text += sign + body
        return text


def walk(tree, on_leaf, on_split):
    """The one tree walker: fold a :class:`SymbolicTree` from its leaves up.

    Parameters
    ----------
    tree : SymbolicTree
        The fitted arrays.
    on_leaf : callable ``(node, path) -> value``
        Called for every leaf with its id and its path, a tuple of
        :class:`Condition` from the root down.
    on_split : callable ``(condition, left_value, right_value, path) -> value``
        Called for every branching node, after both children, with the
        node's *right* branch as a :class:`Condition` (``condition.flipped()``
        is the left one), the values of the left and right subtrees and the
        path to the node.

    Returns
    -------
    value
        ``on_leaf``'s value for a tree of depth 0, else ``on_split``'s at the
        root. Children are visited left first.
    """

    def visit(node, path):
        if tree.children_left[node] == TREE_LEAF:
            return on_leaf(node, path)
        test = Condition(node, int(tree.feature[node]), float(tree.threshold[node]), True)
        left = visit(int(tree.children_left[node]), path + (test.flipped(),))
        right = visit(int(tree.children_right[node]), path + (test,))
        return on_split(test, left, right, path)

    return visit(0, ())


def leaf_paths(tree):
    """Every leaf, left to right, with the conditions on its path.

    Returns
    -------
    paths : list of (int, tuple of Condition)
        ``(leaf id, conditions from the root down)``; a state reaches the
        leaf exactly when it satisfies all of them.
    """
    return walk(tree, lambda node, path: [(node, path)], lambda _c, left, right, _p: left + right)


def leaf_boxes(tree, limits, reference=None):
    """The region of every leaf within a box, in some of the features.

    Parameters
    ----------
    tree : SymbolicTree
        The fitted arrays.
    limits : dict ``{feature: (lo, hi)}``
        The box, in the features that are cut; a split on one of them cuts the
        box (the left part ``[lo, min(hi, b)]``, the right ``[max(lo, b), hi]``).
    reference : sequence of float, optional
        Values of the other features: a split on one of them keeps only the
        branch ``reference`` takes. Needed when the tree splits on a feature
        not in ``limits``.

    Returns
    -------
    boxes : list of (int, dict)
        ``(leaf id, {feature: [lo, hi]})`` for the leaves whose region meets
        the box, left to right.
    """
    out = []
    for leaf, path in leaf_paths(tree):
        box = {f: [float(lo), float(hi)] for f, (lo, hi) in limits.items()}
        for cond in path:
            f, t = cond.feature, cond.threshold
            if f in box:
                lo, hi = box[f]
                # right: x >= t meets [lo, hi] when hi >= t; left: x < t when lo < t
                if (hi < t) if cond.right else (lo >= t):
                    break
                box[f] = [max(lo, t), hi] if cond.right else [lo, min(hi, t)]
            else:
                if reference is None:
                    raise ValueError(
                        f"leaf_boxes: the tree splits on feature {f}, which is not in limits; "
                        "pass reference= with a value for every feature."
                    )
                if not cond.holds(reference):
                    break
        else:
            out.append((leaf, box))
    return out


def route(tree_arrays, x):
    """The leaf of one state, from ``(left, right, feature, threshold)`` lists.

    ``tree_arrays`` is :meth:`SymbolicTree.routing_lists` (plain lists: this
    is the per-call path of a policy, where numpy scalars would be slow).
    """
    left, right, feature, threshold = tree_arrays
    node = 0
    while left[node] != TREE_LEAF:
        node = right[node] if goes_right(x[feature[node]], threshold[node]) else left[node]
    return node


def split_threshold(lo, hi):
    """The threshold between training values ``lo < hi`` (elementwise): their
    midpoint, as CART places it, or ``hi`` where the midpoint of adjacent
    floats rounds down onto ``lo`` (it must send ``lo`` left, ``hi`` right)."""
    mid = 0.5 * (lo + hi)
    return np.where(mid > lo, mid, hi)


@dataclass
class Leaf:
    """A leaf of a tree under construction: its training samples and coefficients.

    ``coef`` has shape ``(n_outputs, n_basis)``.
    """

    samples: np.ndarray
    coef: np.ndarray | None = None
    cost: float | None = None


@dataclass
class Split:
    """A branching node under construction (the paper's ``d_n = 1``)."""

    feature: int
    threshold: float
    left: "Split | Leaf"
    right: "Split | Leaf"
    samples: np.ndarray = field(default=None)


def leaves_of(node):
    """The leaves of a structure of ``Split``/``Leaf`` nodes, left to right."""
    if isinstance(node, Leaf):
        return [node]
    return leaves_of(node.left) + leaves_of(node.right)


def count_splits(node):
    """Number of branching nodes (the paper's ``sum_n d_n``)."""
    if isinstance(node, Leaf):
        return 0
    return 1 + count_splits(node.left) + count_splits(node.right)


class SymbolicTree:
    """Array representation of a fitted symbolic decision tree.

    Attributes
    ----------
    node_count : int
        Number of nodes.
    children_left, children_right : ndarray of int64, shape (node_count,)
        Child ids; ``TREE_LEAF`` (-1) for a leaf.
    feature : ndarray of int64, shape (node_count,)
        Feature tested at a branching node; ``TREE_UNDEFINED`` (-2) at a leaf.
    threshold : ndarray of float64, shape (node_count,)
        Split threshold ``b_n`` in the original units of the feature (a sample
        goes right when ``x >= threshold``); ``TREE_UNDEFINED`` at a leaf.
    n_node_samples : ndarray of int64, shape (node_count,)
        Training samples reaching each node.
    weighted_n_node_samples : ndarray of float64, shape (node_count,)
        Sum of the training sample weights reaching each node.
    coef : ndarray of float64
        Leaf coefficients ``c_{kn}``: shape ``(node_count, n_basis)`` for one
        output, ``(node_count, n_outputs, n_basis)`` for several; zero rows at
        branching nodes.
    max_depth : int
        Depth of the tree (0 for a single leaf).
    n_leaves : int
        Number of leaves.
    n_outputs : int
        Number of outputs.
    """

    def __init__(self, root, n_outputs, n_basis):
        left, right, feat, thr, coefs = [], [], [], [], []

        def visit(node):
            nid = len(left)
            left.append(TREE_LEAF)
            right.append(TREE_LEAF)
            if isinstance(node, Leaf):
                feat.append(TREE_UNDEFINED)
                thr.append(float(TREE_UNDEFINED))
                coefs.append(np.asarray(node.coef, dtype=np.float64).reshape(n_outputs, n_basis))
                return nid
            feat.append(int(node.feature))
            thr.append(float(node.threshold))
            coefs.append(np.zeros((n_outputs, n_basis)))
            left[nid] = visit(node.left)
            right[nid] = visit(node.right)
            return nid

        visit(root)
        self.children_left = np.asarray(left, dtype=np.int64)
        self.children_right = np.asarray(right, dtype=np.int64)
        self.feature = np.asarray(feat, dtype=np.int64)
        self.threshold = np.asarray(thr, dtype=np.float64)
        self.n_outputs = int(n_outputs)
        coef3 = np.stack(coefs)
        self.coef = coef3[:, 0, :] if n_outputs == 1 else coef3
        self.node_count = len(left)
        self.n_node_samples = np.zeros(self.node_count, dtype=np.int64)
        self.weighted_n_node_samples = np.zeros(self.node_count, dtype=np.float64)
        self.is_leaf = self.children_left == TREE_LEAF
        self.n_leaves = int(self.is_leaf.sum())
        self.max_depth = int(self.node_depths().max())

    def routing_lists(self):
        """``(children_left, children_right, feature, threshold)`` as lists, for :func:`route`."""
        return (self.children_left.tolist(), self.children_right.tolist(),
                self.feature.tolist(), self.threshold.tolist())

    @property
    def coef3(self):
        """Coefficients with the output axis, shape (node_count, n_outputs, n_basis)."""
        return self.coef if self.coef.ndim == 3 else self.coef[:, None, :]

    def node_depths(self):
        """Depth of every node (root 0)."""
        depth = np.zeros(self.node_count, dtype=np.int64)
        for n in range(self.node_count):  # preorder: parents come first
            for c in (self.children_left[n], self.children_right[n]):
                if c != TREE_LEAF:
                    depth[c] = depth[n] + 1
        return depth

    def apply(self, X):
        """Leaf id of every row of ``X`` (validated, finite, float64)."""
        node = np.zeros(X.shape[0], dtype=np.int64)
        if self.max_depth == 0:
            return node
        rows = np.arange(X.shape[0])
        one_feature = X.shape[1] == 1
        for _ in range(self.max_depth):
            internal = ~self.is_leaf[node]
            if not internal.any():
                break
            x = X[:, 0] if one_feature else X[rows, np.where(internal, self.feature[node], 0)]
            right = goes_right(x, self.threshold[node])
            nxt = np.where(right, self.children_right[node], self.children_left[node])
            node = np.where(internal, nxt, node)
        return node

    def decision_path_nodes(self, X):
        """Boolean matrix (n_samples, node_count): node on the sample's path."""
        path = np.zeros((X.shape[0], self.node_count), dtype=bool)
        node = np.zeros(X.shape[0], dtype=np.int64)
        rows = np.arange(X.shape[0])
        path[rows, 0] = True
        for _ in range(self.max_depth):
            internal = ~self.is_leaf[node]
            f = np.where(internal, self.feature[node], 0)
            right = goes_right(X[rows, f], self.threshold[node])
            nxt = np.where(right, self.children_right[node], self.children_left[node])
            node = np.where(internal, nxt, node)
            path[rows, node] = True
        return path

    def used_basis(self):
        """Basis columns with a nonzero coefficient in some leaf (sorted)."""
        return np.flatnonzero(np.any(self.coef3 != 0, axis=(0, 1)))

    def predict(self, X, Phi, columns=None):
        """Predictions, shape (n_samples, n_outputs), from ``X`` and its basis ``Phi``.

        ``Phi`` holds every basis column, or only ``columns`` of them (in that
        order) when given; columns without a nonzero coefficient may be left out.
        """
        leaf = self.apply(X)
        coef3 = self.coef3 if columns is None else self.coef3[:, :, columns]
        out = np.zeros((X.shape[0], self.n_outputs))
        # One pass per basis column: gathers each sample's coefficient by leaf
        # instead of copying the rows of every leaf.
        for j in np.flatnonzero(np.any(coef3 != 0, axis=(0, 1))):
            for o in range(self.n_outputs):
                out[:, o] += Phi[:, j] * coef3[leaf, o, j]
        return out

    def set_node_samples(self, X, sample_weight):
        """Fill ``n_node_samples`` and ``weighted_n_node_samples`` from training data."""
        path = self.decision_path_nodes(X)
        self.n_node_samples = path.sum(axis=0).astype(np.int64)
        self.weighted_n_node_samples = (path * sample_weight[:, None]).sum(axis=0)

    def objective(self, X, Phi, Y, sample_weight, split_penalty, coef_penalty, output_weight):
        """The paper's objective for this tree on the training data.

        ``sum_o output_weight[o] * (MAE_o + coef_penalty * sum |c_o|)
        + split_penalty * (number of branching nodes)``, with the MAE weighted
        by ``sample_weight`` (normalised to sum to 1). For one output with
        weight 1 this is the paper's ``L_acc + lambda_c L_c + lambda_m L_m``.

        Returns
        -------
        total, mae, n_splits, l1 : float, ndarray (n_outputs,), int, ndarray (n_outputs,)
        """
        pred = self.predict(X, Phi)
        mae = sample_weight @ np.abs(Y - pred)
        l1 = np.abs(self.coef3).sum(axis=(0, 2))
        n_splits = self.node_count - self.n_leaves
        total = float(output_weight @ (mae + coef_penalty * l1) + split_penalty * n_splits)
        return total, mae, n_splits, l1
