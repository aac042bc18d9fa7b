"""The fitted tree as plain arrays, and the one routing rule every path follows.

A fitted :class:`SymbolicTree` mirrors scikit-learn's ``tree_``: nodes are
numbered in depth-first (pre-)order from the root 0, ``children_left[n] ==
children_right[n] == TREE_LEAF`` marks a leaf, and ``feature``/``threshold``
are ``TREE_UNDEFINED`` there. Each node carries the coefficients ``c_{kn}`` of
its expression ``y = sum_k c_{kn} phi_k(x)`` (zero on branching nodes, as in
the paper's eq. 7).

Routing rule (shared by the MILP's extraction check, ``predict``, ``apply``
and the generated code): a sample goes to the right child when
``a'x >= threshold`` and to the left child otherwise, where ``a`` is the
node's split normal (``split_normal[n]``): a one-hot row for an axis split
(``a'x`` is then ``x[feature]`` itself, no arithmetic), up to
``max_split_features`` nonzero weights for an oblique split (``feature`` is
then :data:`TREE_OBLIQUE`). ``a'x`` is always summed the same way, by
:func:`linear_form`: the nonzero terms ``a_f * x_f`` in increasing feature
order, left to right, so that ``predict``, the generated Python and C and
CasADi compute the same double and agree on states exactly on a hyperplane.
``predict`` and ``apply`` refuse NaN inputs; the generated code propagates
NaN.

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
TREE_OBLIQUE = -3
"""``feature`` of an oblique branching node (its test is ``split_normal[n] . x >= threshold``)."""

__all__ = ["TREE_LEAF", "TREE_UNDEFINED", "TREE_OBLIQUE", "Split", "Leaf", "SymbolicTree",
           "goes_right", "split_threshold", "RIGHT_OPERATOR", "LEFT_OPERATOR", "Condition", "walk",
           "leaf_paths", "leaf_boxes", "leaf_regions", "route", "linear_form", "normal_terms"]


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


def linear_form(terms, column):
    """``a'x`` from its terms, summed the one way every path sums it.

    Parameters
    ----------
    terms : sequence of (int, float)
        ``((feature, weight), ...)`` in increasing feature order, nonzero
        weights only (:func:`normal_terms`); one term ``(f, 1.0)`` is an
        axis split.
    column : callable ``feature -> value``
        The value of a feature: ``x.__getitem__`` for one state, ``lambda f:
        X[:, f]`` for rows, a symbol for symbolic forms.

    Returns
    -------
    value
        ``column(f)`` itself for an axis split; otherwise ``a_0 * x_0 + a_1 *
        x_1 + ...`` evaluated left to right (the order the generated code
        writes, so that it rounds the same way).
    """
    (f, a), *rest = terms
    if not rest and a == 1.0:
        return column(f)  # an axis split: the feature itself, no rounding
    value = a * column(f)
    for g, c in rest:
        value = value + c * column(g)
    return value


def normal_terms(normal):
    """The nonzero weights of a dense normal as ``((feature, weight), ...)``, features increasing."""
    normal = np.asarray(normal, dtype=np.float64)
    return tuple((int(f), float(normal[f])) for f in np.flatnonzero(normal))


@dataclass(frozen=True)
class Condition:
    """One test on the path to a leaf: the branch taken at branching node ``node``.

    A state satisfies it when ``goes_right(a'x, threshold) == right``, where
    the linear form ``a'x`` is given by :meth:`terms` (for an axis split, the
    one term ``(feature, 1.0)``, i.e. ``x[feature]``). Emitters print a
    condition from :meth:`terms`, ``threshold`` and ``right`` only, so an
    oblique split (several terms, ``weights``) prints through the same emitters.

    Attributes
    ----------
    node : int
        The branching node's id in the tree.
    feature : int
        The feature tested; :data:`TREE_OBLIQUE` for an oblique split.
    threshold : float
        The split's threshold ``b``.
    right : bool
        ``True`` for the right branch (``a'x >= b``), ``False`` for the left
        one (``a'x < b``).
    weights : tuple of (int, float) or None
        An oblique split's nonzero normal weights ``((feature, a_f), ...)``,
        features increasing; ``None`` for an axis split.
    """

    node: int
    feature: int
    threshold: float
    right: bool
    weights: tuple | None = None

    @property
    def is_oblique(self):
        """Whether the test is a hyperplane with several weights (or one that is not 1)."""
        return self.weights is not None

    def terms(self):
        """The linear form ``a'x`` as ``((feature, coefficient), ...)``."""
        return ((self.feature, 1.0),) if self.weights is None else self.weights

    def value(self, x):
        """``a'x`` for one state ``x`` (a sequence indexed by feature), by :func:`linear_form`."""
        return linear_form(self.terms(), x.__getitem__)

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
        test = Condition(node, int(tree.feature[node]), float(tree.threshold[node]), True,
                         tree.node_terms(node) if tree.is_oblique[node] else None)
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
            if cond.is_oblique and any(g in box for g, _ in cond.terms()):
                raise ValueError(
                    f"leaf_boxes: split {cond.node} is oblique "
                    f"({cond.format_form(lambda g: f'x{g}', repr)} >= {t!r}), so the leaves' "
                    "regions are not boxes; use leaf_regions for their polygons."
                )
            if cond.is_oblique:
                if reference is None:
                    raise ValueError(
                        f"leaf_boxes: the tree splits on features {[g for g, _ in cond.terms()]} "
                        "(oblique split), which are not in limits; pass reference= with a value "
                        "for every feature."
                    )
                if not cond.holds(reference):
                    break
                continue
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


def _clip_half_plane(poly, a, c, keep_right):
    """The part of the convex polygon ``poly`` (k, 2) where ``a . p >= c`` (or ``<``).

    Sutherland-Hodgman against one line; the boundary belongs to both sides
    (a drawing, not a routing: routing is :func:`goes_right`).
    """
    if len(poly) == 0:
        return poly
    s = poly @ a - c
    if not keep_right:
        s = -s
    out = []
    for i in range(len(poly)):
        p, q = poly[i], poly[(i + 1) % len(poly)]
        sp, sq = s[i], s[(i + 1) % len(poly)]
        if sp >= 0:
            out.append(p)
        if (sp >= 0) != (sq >= 0) and sp != sq:
            out.append(p + (q - p) * (sp / (sp - sq)))
    return np.asarray(out, dtype=np.float64).reshape(-1, 2)


def leaf_regions(tree, limits, reference=None):
    """The region of every leaf within an interval or rectangle, for any split type.

    Parameters
    ----------
    tree : SymbolicTree
        The fitted arrays.
    limits : dict ``{feature: (lo, hi)}``
        One or two features and their range. A condition on other features
        too is restricted to the plotted ones with the others at
        ``reference``: ``a_x x + a_y y >= b - sum_k a_k reference_k``.
    reference : sequence of float, optional
        Values of the features not in ``limits`` (needed when the tree splits
        on one of them).

    Returns
    -------
    regions : list of (int, ndarray)
        ``(leaf id, region)`` for the leaves whose region meets the limits
        with a nonzero length or area, left to right: for one feature
        ``array([lo, hi])``, for two the polygon's vertices, shape (k, 2),
        counter-clockwise, in the order of ``limits``' keys.
    """
    plotted = list(limits)
    if not 1 <= len(plotted) <= 2:
        raise ValueError(f"leaf_regions: limits must name one or two features; got {plotted}.")
    out = []
    for leaf, path in leaf_paths(tree):
        if len(plotted) == 1:
            region = np.array(limits[plotted[0]], dtype=np.float64)
        else:
            (x0, x1), (y0, y1) = limits[plotted[0]], limits[plotted[1]]
            region = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)
        for cond in path:
            a = np.zeros(len(plotted))
            c = cond.threshold
            for f, w in cond.terms():
                if f in limits:
                    a[plotted.index(f)] = w
                elif reference is None:
                    raise ValueError(
                        f"leaf_regions: the tree splits on feature {f}, which is not in limits; "
                        "pass reference= with a value for every feature."
                    )
                else:
                    c = c - w * float(reference[f])
            if not a.any():  # the test does not depend on the plotted features
                if not cond.holds(reference):
                    region = region[:0]
                    break
                continue
            if len(plotted) == 1:
                bound = c / a[0]
                lo, hi = region
                # the kept side is x >= bound when a > 0 on the right branch (or a < 0 on the left)
                region = np.array([max(lo, bound), hi] if (a[0] > 0) == cond.right
                                  else [lo, min(hi, bound)])
                if region[1] < region[0]:
                    region = region[:0]
                    break
            else:
                region = _clip_half_plane(region, a, c, cond.right)
        if len(plotted) == 1:
            if region.size == 2 and region[1] > region[0]:
                out.append((leaf, region))
        elif len(region) >= 3:
            x, y = region[:, 0], region[:, 1]
            if 0.5 * abs(x @ np.roll(y, -1) - y @ np.roll(x, -1)) > 0:
                out.append((leaf, region))
    return out


def route(tree_arrays, x):
    """The leaf of one state, from ``(left, right, feature, threshold, terms)`` lists.

    ``tree_arrays`` is :meth:`SymbolicTree.routing_lists` (plain lists: this
    is the per-call path of a policy, where numpy scalars would be slow);
    ``terms[n]`` is ``None`` at an axis split and the oblique split's
    :func:`normal_terms` otherwise.
    """
    left, right, feature, threshold, terms = tree_arrays
    node = 0
    get = x.__getitem__
    while left[node] != TREE_LEAF:
        t = terms[node]
        value = x[feature[node]] if t is None else linear_form(t, get)
        node = right[node] if goes_right(value, threshold[node]) else left[node]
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
    """A branching node under construction (the paper's ``d_n = 1``).

    An axis split tests ``x[feature] >= threshold``. An oblique one
    (``normal`` given: a dense vector of ``n_features`` weights, some of them
    zero) tests ``normal . x >= threshold`` (summed by :func:`linear_form`);
    its ``feature`` is set to :data:`TREE_OBLIQUE`. Solvers give normals and
    thresholds in their (scaled) units;
    :func:`~sktree_symbolic._problem.unscale_tree` maps them to the user's.
    """

    feature: int
    threshold: float
    left: "Split | Leaf"
    right: "Split | Leaf"
    samples: np.ndarray = field(default=None)
    normal: np.ndarray | None = None

    def __post_init__(self):
        if self.normal is not None:
            self.normal = np.asarray(self.normal, dtype=np.float64).reshape(-1)
            if not np.all(np.isfinite(self.normal)) or not self.normal.any():
                raise ValueError(f"Split: normal must be finite and not all zero; got {self.normal}.")
            self.feature = TREE_OBLIQUE

    @property
    def is_oblique(self):
        """Whether this is a hyperplane split (``normal`` given)."""
        return self.normal is not None

    def terms(self):
        """``((feature, weight), ...)`` of the test (one unit term for an axis split)."""
        return ((int(self.feature), 1.0),) if self.normal is None else normal_terms(self.normal)

    def project(self, X):
        """``a'x`` for every row of ``X`` (:func:`linear_form`)."""
        return linear_form(self.terms(), lambda f: X[:, f])

    def goes_right(self, X):
        """The routing rule for every row of ``X``."""
        return goes_right(self.project(X), self.threshold)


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


def tree_cost(node, split_penalty):
    """The objective of a ``Split``/``Leaf`` tree whose leaves carry their ``cost``.

    ``split_penalty + cost(left) + cost(right)`` at every split, summed in
    that order (the one way every solver adds a tree up).
    """
    if isinstance(node, Leaf):
        return node.cost
    return split_penalty + tree_cost(node.left, split_penalty) + tree_cost(node.right, split_penalty)


class SymbolicTree:
    """Array representation of a fitted symbolic decision tree.

    Attributes
    ----------
    node_count : int
        Number of nodes.
    children_left, children_right : ndarray of int64, shape (node_count,)
        Child ids; ``TREE_LEAF`` (-1) for a leaf.
    feature : ndarray of int64, shape (node_count,)
        Feature tested at an axis-aligned branching node; ``TREE_OBLIQUE``
        (-3) at an oblique one, ``TREE_UNDEFINED`` (-2) at a leaf.
    threshold : ndarray of float64, shape (node_count,)
        Split threshold ``b_n`` in the original units of the features (a
        sample goes right when ``split_normal[n] . x >= threshold``);
        ``TREE_UNDEFINED`` at a leaf.
    split_normal : ndarray of float64, shape (node_count, n_features)
        The normal ``a_n`` of every branching node: one-hot (a 1 at
        ``feature``) for an axis split, at most ``max_split_features``
        nonzero weights of unit Euclidean length (in the user's units) for an
        oblique one; zero rows at leaves.
    is_oblique : ndarray of bool, shape (node_count,)
        ``feature == TREE_OBLIQUE``.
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

    def __init__(self, root, n_outputs, n_basis, n_features=None):
        left, right, feat, thr, coefs, normals = [], [], [], [], [], []

        def visit(node):
            nid = len(left)
            left.append(TREE_LEAF)
            right.append(TREE_LEAF)
            if isinstance(node, Leaf):
                feat.append(TREE_UNDEFINED)
                thr.append(float(TREE_UNDEFINED))
                normals.append(None)
                coefs.append(np.asarray(node.coef, dtype=np.float64).reshape(n_outputs, n_basis))
                return nid
            feat.append(int(node.feature))
            thr.append(float(node.threshold))
            normals.append(node.normal)
            coefs.append(np.zeros((n_outputs, n_basis)))
            left[nid] = visit(node.left)
            right[nid] = visit(node.right)
            return nid

        visit(root)
        self.children_left = np.asarray(left, dtype=np.int64)
        self.children_right = np.asarray(right, dtype=np.int64)
        self.feature = np.asarray(feat, dtype=np.int64)
        self.threshold = np.asarray(thr, dtype=np.float64)
        if n_features is None:  # wide enough for every split (the estimator passes its own)
            widths = [len(a) for a in normals if a is not None] + [int(f) + 1 for f in feat]
            n_features = max(widths + [1])
        self.n_features = int(n_features)
        self.split_normal = np.zeros((len(left), self.n_features))
        for nid, (f, a) in enumerate(zip(feat, normals, strict=True)):
            if a is not None:
                if a.shape != (self.n_features,):
                    raise ValueError(f"SymbolicTree: node {nid}'s normal has {a.size} weights, "
                                     f"the tree {self.n_features} features.")
                self.split_normal[nid] = a
            elif f >= 0:
                self.split_normal[nid, f] = 1.0
        self.is_oblique = self.feature == TREE_OBLIQUE
        self.n_outputs = int(n_outputs)
        coef3 = np.stack(coefs)
        self.coef = coef3[:, 0, :] if n_outputs == 1 else coef3
        self.node_count = len(left)
        self.n_node_samples = np.zeros(self.node_count, dtype=np.int64)
        self.weighted_n_node_samples = np.zeros(self.node_count, dtype=np.float64)
        self.is_leaf = self.children_left == TREE_LEAF
        self.n_leaves = int(self.is_leaf.sum())
        self.max_depth = int(self.node_depths().max())

    def __setstate__(self, state):
        # Trees pickled before oblique splits existed: every split is an axis split.
        self.__dict__.update(state)
        if "split_normal" not in state:
            n_features = int(max(self.feature.max(initial=0), 0)) + 1
            self.n_features = n_features
            self.split_normal = np.zeros((self.node_count, n_features))
            internal = self.feature >= 0
            self.split_normal[np.flatnonzero(internal), self.feature[internal]] = 1.0
            self.is_oblique = np.zeros(self.node_count, dtype=bool)

    def node_terms(self, node):
        """The test of branching node ``node`` as ``((feature, weight), ...)`` (:func:`normal_terms`)."""
        if not self.is_oblique[node]:
            return ((int(self.feature[node]), 1.0),)
        return normal_terms(self.split_normal[node])

    def routing_lists(self):
        """``(children_left, children_right, feature, threshold, terms)`` as lists, for :func:`route`.

        ``terms[n]`` is ``None`` at axis splits and leaves, the oblique split's
        terms otherwise.
        """
        terms = [self.node_terms(n) if self.is_oblique[n] else None for n in range(self.node_count)]
        return (self.children_left.tolist(), self.children_right.tolist(),
                self.feature.tolist(), self.threshold.tolist(), terms)

    def _split_values(self, X, node, internal):
        """``a'x`` of every row at its current node (any value where not ``internal``)."""
        if X.shape[1] == 1 and not self.is_oblique.any():
            return X[:, 0]
        rows = np.arange(X.shape[0])
        value = X[rows, np.where(internal & ~self.is_oblique[node], self.feature[node], 0)]
        oblique = internal & self.is_oblique[node]
        if oblique.any():
            # linear_form over the columns the oblique nodes use, in increasing
            # order: a zero weight adds an exact zero, so each row gets the
            # same double as its node's own sparse sum (and the generated code).
            W = self.split_normal[node[oblique]]
            Xo = X[oblique]
            cols = np.flatnonzero(np.any(W != 0, axis=0))
            acc = W[:, cols[0]] * Xo[:, cols[0]]
            for j in cols[1:]:
                acc = acc + W[:, j] * Xo[:, j]
            value = value.copy()
            value[oblique] = acc
        return value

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
        for _ in range(self.max_depth):
            internal = ~self.is_leaf[node]
            if not internal.any():
                break
            right = goes_right(self._split_values(X, node, internal), self.threshold[node])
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
            right = goes_right(self._split_values(X, node, internal), self.threshold[node])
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

    def objective(self, X, Phi, Y, sample_weight, split_penalty, coef_penalty, output_weight,
                  censored=None):
        """The paper's objective for this tree on the training data.

        ``sum_o output_weight[o] * (MAE_o + coef_penalty * sum |c_o|)
        + split_penalty * (number of branching nodes)``, with the MAE weighted
        by ``sample_weight`` (normalised to sum to 1). For one output with
        weight 1 this is the paper's ``L_acc + lambda_c L_c + lambda_m L_m``.
        ``censored`` (:func:`~sktree_symbolic._leaf.censored_targets`): those
        targets' errors are one-sided (``clip_bounds``).

        Returns
        -------
        total, mae, n_splits, l1 : float, ndarray (n_outputs,), int, ndarray (n_outputs,)
        """
        pred = self.predict(X, Phi)
        from ._leaf import sided_error

        mae = sample_weight @ sided_error(Y - pred, censored)
        l1 = np.abs(self.coef3).sum(axis=(0, 2))
        n_splits = self.node_count - self.n_leaves
        total = float(output_weight @ (mae + coef_penalty * l1) + split_penalty * n_splits)
        return total, mae, n_splits, l1
