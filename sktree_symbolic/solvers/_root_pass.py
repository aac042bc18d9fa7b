r"""Lower bounds for the root's splits without searching its children (the root pass).

The depth-first sweeps of :class:`~._search.Search` bound a gap ``(a, b)`` of the
root's thresholds by :math:`\lambda_c + T(L_a, d-1) + T(R_b, d-1)` only once the
children at ``a`` and ``b`` have been searched, feature after feature; until most of
the root's candidates have had their depth-2 children searched, the proven bound of a
depth-3 search is the split penalty (docs/exact_scaling.md, "How many LPs 10^4 x 6 at
depth 3 needs"). This pass bounds every root candidate breadth-first instead, in the
spirit of Quant-BnB (Mazumder, Meng and Wang, 2022): coarse threshold intervals at
every level at once, refined best-first where the bound is lowest.

Bounds
------
A *box* of a node :math:`S` at depth :math:`d` is a feature and an interval
``a..b`` of :math:`S`'s candidate thresholds on it. Every split of the box sends
a superset of :math:`L_a` left and of :math:`R_b` right, and optimal subtree costs are
monotone in the sample set (a subset's optimal leaf cost is at most the set's, so
every tree's cost is too), so

.. math::

    \lambda_c + \underline{T}(L_a, d-1) + \underline{T}(R_b, d-1)
    \le \lambda_c + T(L_j, d-1) + T(R_j, d-1) \quad (a \le j \le b),

where only the samples whose routing the box decides enter the children. A node's
bound is :math:`\min(\ell(S), \min_{\rm boxes})` (it may stay a leaf); a leaf's is its
LP cost. A node starts with one box per feature (all its candidates) and children
of bound 0; refining a node refines its lowest box: an interval of three or more
candidates is halved at :math:`(a + b) // 2`, the search's own bisection point (two
boxes sharing the midpoint), an interval of two becomes its two thresholds, and a
single threshold refines its larger child that is not yet exact. A halved box keeps
its parent's bound as a floor (it covers fewer splits). The bound of a node whose
lowest box is a single threshold with exact children, or whose leaf is below every
box, is its optimum. Every bound here holds for the search's optimum over the same
candidates only where no node's candidates are thinned (:func:`applies`): a thinned
optimum is over each set's own quantiles and is not monotone.

Use
---
:func:`run` is called once by :meth:`~._search.Search.solve` at a root of depth 3 or
more, after its iterative deepening (whose tree is the incumbent). It refines the root
until every root box is closed by the incumbent (nothing can improve on it: the
incumbent is optimal), or for :data:`PASS_LEAF_LPS` leaf LPs. What it leaves is

* the root's bound, stored as the root's subproblem entry (what
  :meth:`~._search.Search.root_lower_bound` reports after a time-out) after every
  refinement, so an interrupted pass still reports it;
* the bounds of the depth ``d-1`` children it bounded, as their subproblem entries
  (a later search of such a child with a budget they rule out is answered at once);
* :meth:`RootPass.open`: whether a root feature has a box left that could improve on
  the incumbent; the root's sweep skips the features that have none.

None of it changes a returned tree: only splits that cannot improve on the incumbent
are skipped, which the sweeps would not take either.
"""

from __future__ import annotations

import numpy as np

from ._search import Entry, improves

__all__ = ["PASS_MIN_SAMPLES", "PASS_LEAF_LPS", "applies", "run", "RootPass"]

PASS_MIN_SAMPLES = 1000
"""Samples a root needs for the pass to run (:func:`applies`). Below it the sweeps
certify the small cells in well under a second, and the pass's own leaf LPs would be
extra work there (docs/exact_scaling.md, "The root pass")."""

PASS_LEAF_LPS = 3000
"""Leaf LPs the pass may solve before the root's sweeps take over (its own LPs; those
found in the leaf cache are free)."""


def applies(search, mask, depth):
    """Whether the pass runs at this root: depth 3 or more, at least
    :data:`PASS_MIN_SAMPLES` samples, the serial root sweep, and no thinned candidates
    anywhere (every feature has at most ``max_thresholds`` candidates at the root, so
    every subset has too)."""
    if depth < 3 or int(mask.sum()) < PASS_MIN_SAMPLES or search.root_sweep is not None:
        return False
    if search.max_thresholds is not None:
        for feature in search.splittable:
            if search.candidates(mask, feature, thin=False, mark=False)[1].size > search.max_thresholds:
                return False
    return True


class _Node:
    """A sample set at a depth: its leaf cost, its boxes and its bound (module docstring)."""

    __slots__ = ("mask", "depth", "size", "leaf", "boxes", "lb", "exact")

    def __init__(self, mask, depth):
        self.mask, self.depth = mask, depth
        self.size = int(mask.sum())
        self.leaf = None  # not expanded
        self.boxes = []
        self.lb = 0.0
        self.exact = False


class _Box:
    """Splits of a node on ``feature`` at its candidates ``a..b``: children ``L_a``, ``R_b``."""

    __slots__ = ("feature", "a", "b", "left", "right", "floor", "lb")

    def __init__(self, feature, a, b, left, right, floor):
        self.feature, self.a, self.b = feature, a, b
        self.left, self.right, self.floor = left, right, floor
        self.lb = floor

    def bound(self, lam):
        self.lb = max(self.floor, lam + self.left.lb + self.right.lb)
        return self.lb

    @property
    def exact(self):
        return self.a == self.b and self.left.exact and self.right.exact


class RootPass:
    """The best-first refinement of one root's boxes (module docstring).

    Parameters
    ----------
    search : Search
        The search whose leaf cache, candidates, deadline and subproblem entries are used.
    mask : ndarray of bool
        The root's samples.
    depth : int
        The root's depth (3 or more).
    """

    def __init__(self, search, mask, depth):
        self.search = search
        self.lam = search.split_penalty
        self.nodes = {}
        self.root = self._node(mask, depth)
        self.key = search.key(mask, depth)
        self.n_refines = 0

    def _node(self, mask, depth):
        key = (np.packbits(mask).tobytes(), depth)
        node = self.nodes.get(key)
        if node is None:
            node = self.nodes[key] = _Node(mask, depth)
        return node

    def _sides(self, node, feature):
        """The node's samples in ``feature`` order and its candidates' left sizes."""
        rows, _, n_left = self.search.candidates(node.mask, feature, mark=False)
        return rows, n_left

    def _child(self, rows, n_left, j, side, depth):
        mask = np.zeros(self.search.n, dtype=bool)
        mask[rows[: n_left[j]] if side == 0 else rows[n_left[j]:]] = True
        return self._node(mask, depth)

    def _expand(self, node):
        search = self.search
        node.leaf = search.leaves.cost(node.mask, deadline=search.deadline)
        if node.depth == 0 or node.leaf <= self.lam or node.size < 2:
            node.lb, node.exact = node.leaf, True
            return
        for feature in search.splittable:
            rows, n_left = self._sides(node, feature)
            m = n_left.size
            if m == 0:
                continue
            node.boxes.append(_Box(feature, 0, m - 1, self._child(rows, n_left, 0, 0, node.depth - 1),
                                   self._child(rows, n_left, m - 1, 1, node.depth - 1), 0.0))
        self._update(node)

    def _update(self, node):
        """The node's bound from its boxes; exact when its lowest option is."""
        if node.leaf is None:
            return
        lowest = min(node.boxes, key=lambda box: box.bound(self.lam), default=None)
        if lowest is None or lowest.lb >= node.leaf:
            node.lb, node.exact = node.leaf, True
        else:
            node.lb = max(node.lb, lowest.lb)
            node.exact = lowest.exact

    def _refine_box(self, node, box):
        """Halve ``box`` or refine one of its children; the node's boxes change in place."""
        a, b, depth = box.a, box.b, node.depth - 1
        if b > a:
            rows, n_left = self._sides(node, box.feature)
            j = (a + b) // 2 if b - a >= 2 else a
            k = j if b - a >= 2 else b
            node.boxes.remove(box)
            node.boxes += [_Box(box.feature, a, j, box.left, self._child(rows, n_left, j, 1, depth), box.lb),
                           _Box(box.feature, k, b, self._child(rows, n_left, k, 0, depth), box.right, box.lb)]
            return
        open_children = [c for c in (box.left, box.right) if not c.exact]
        self._refine(max(open_children, key=lambda c: c.size))

    def _refine(self, node):
        """One step on ``node`` (not exact): expand it, or refine its lowest box."""
        if node.leaf is None:
            self._expand(node)
            return
        self._update(node)
        if node.exact:
            return
        box = min(node.boxes, key=lambda box: box.lb)
        self._refine_box(node, box)
        self._update(node)

    def open_boxes(self, bound):
        """The root's boxes whose bound improves on ``bound``."""
        return [box for box in self.root.boxes if improves(box.bound(self.lam), bound)]

    def open(self, feature, bound):
        """Whether a split of the root on ``feature`` may improve on ``bound``."""
        if self.root.leaf is None:
            return True
        return any(box.feature == feature for box in self.open_boxes(bound))

    @property
    def lower_bound(self):
        """A lower bound of the root's optimum: ``min(leaf, every box)``."""
        if self.root.leaf is None:
            return 0.0
        self._update(self.root)
        return self.root.lb

    def refine(self, frame, max_lps):
        """Refine the root's lowest open box until none is left (the incumbent of ``frame``
        is then optimal) or ``max_lps`` leaf LPs are solved. Returns whether none is left."""
        leaves = self.search.leaves
        start = leaves.n_solves
        if self.root.leaf is None:
            self._expand(self.root)
            self._publish()
        while leaves.n_solves - start < max_lps:
            boxes = self.open_boxes(frame.bound)
            if not boxes:
                return True
            boxes = [box for box in boxes if not box.exact]
            if not boxes:  # an exact split improves on the incumbent: the sweeps will find it
                return False
            self._refine_box(self.root, min(boxes, key=lambda box: box.lb))
            self.n_refines += 1
            self._publish()
        return not self.open_boxes(frame.bound)

    def _publish(self):
        """Store the root's bound and its children's as subproblem entries (bounds only)."""
        search = self.search
        self._store(self.key, self.root.mask, self.lower_bound)
        for box in self.root.boxes:
            for child in (box.left, box.right):
                if child.lb > 0.0:
                    self._store(search.key(child.mask, child.depth), child.mask, child.lb)

    def _store(self, key, mask, lb):
        search = self.search
        if key[1] < 2:  # the compiled tables' depth-1 entries are the kernels' own
            return
        entry = search._memo_get(key, mask, peek=True)
        if entry is None:
            search._memo_put(key, mask, Entry(lb))
        elif entry.cost is None and lb > entry.lb:
            entry.lb = lb


def run(search, mask, depth, frame, max_lps=None):
    """The root pass at a root that :func:`applies`: returns its :class:`RootPass`
    (refined as :meth:`RootPass.refine` says), or ``None`` where it does not apply."""
    if not applies(search, mask, depth):
        return None
    root_pass = RootPass(search, mask, depth)
    root_pass.refine(frame, PASS_LEAF_LPS if max_lps is None else max_lps)
    return root_pass
