r"""The MILP with oblique (hyperplane) splits: the columns and rows that differ from the axis model.

Everything else (terminal nodes, assignment, coefficients, errors, prediction
bounds, the objective) is the model of :mod:`.formulation`, built by its own
row builders; this module replaces the feature choice (2) and the routing
rows (4)-(5), and reads the normals in and out.

Formulation
-----------
For every internal node :math:`n` and splittable feature :math:`f` (in the
scaled units, :math:`x \in [0, 1]^p`), a weight :math:`a_{fn} \in [-1, 1]`
and a support binary :math:`s_{fn}`; the threshold :math:`b_n \in [-K', K']`
with :math:`K' = \min(K, F)`, :math:`K` = ``max_split_features``, :math:`F`
the splittable features:

.. math::

   (2o)\;& -s_{fn} \le a_{fn} \le s_{fn},\qquad
          \textstyle\sum_f s_{fn} \le K\, d_n\\
   (4o)\;& \textstyle\sum_f a_{fm} x_{if} + \mu \le b_m
          + M^L_i \big(1 - \sum_{q \in \mathrm{Left}(m)} z_{iq}\big)\\
   (5o)\;& \textstyle\sum_f a_{fm} x_{if} \ge b_m
          - M^R_i \big(1 - \sum_{q \in \mathrm{Right}(m)} z_{iq}\big)

with the margin :math:`\mu` = ``split_margin`` and per-sample big-Ms from
the data: :math:`|a' x_i| \le T_i`, the sum of the :math:`K'` largest
:math:`x_{if}` (at most :math:`K'` weights, each of magnitude at most 1, on
non-negative features), so :math:`M^L_i = T_i + \mu + K'` and :math:`M^R_i =
T_i + K'` make (4o) and (5o) void on the other side. A node that does not
branch has :math:`a = 0` (2o) and holds its samples on the left, as in the
axis model.

The margin is what makes the fitted routing rule reproduce the solver's
assignment: a sample sent left lies at least :math:`\mu` below the hyperplane
(in units of the :math:`\infty`-norm-bounded normal), so no tolerance of the
solver can put it on the other side of the extracted split. The price: the
MILP optimises over the partitions that a hyperplane separates with that
margin, which excludes partitions whose two sides come closer than
:math:`\mu / \lVert a \rVert_\infty` (the weights are bounded by 1), so its
bound is a bound over those trees. The normal's scale is free within the
box (the fitted tree's normal is rescaled to unit Euclidean length in the
user's units by :func:`~sktree_symbolic._problem.unscale_tree`).

The sparsity binaries are needed only when :math:`K < F`; with :math:`K \ge
F` they are still there (one row per node), which costs little at the sizes
the MILP takes.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..._tree import Leaf, Split, split_threshold
from .formulation import (
    MilpModel,
    _columns,
    _Leak,
    _RowBuilder,
    assignment_rows,
    coefficient_activation_rows,
    column_offsets,
    effective_depth,
    error_big_m,
    error_rows,
    hierarchy_rows,
    routing_epsilon,
    tightened_bounds,
)
from .formulation import start_vector as axis_start_vector

__all__ = ["ObliqueMilpModel", "build_model", "canonical_tree", "start_vector", "extract_tree",
           "SUPPORT_TOL"]

SUPPORT_TOL = 0.5
"""A weight counts as nonzero in the extracted normal when its support binary exceeds this."""


@dataclass
class ObliqueMilpModel(MilpModel):
    """:class:`~.formulation.MilpModel` with weights ``a`` in ``[-1, 1]``, support binaries
    ``s`` (features x internal nodes, after ``a``) and the margin (module docstring)."""

    max_split_features: int = 2
    margin: float = 1e-4
    oblique = True

    def __post_init__(self):
        p = self.problem
        self.n_internal = 2**self.depth - 1
        self.n_leaves = 2**self.depth
        n_a = len(self.splittable) * self.n_internal
        sizes = [("d", self.n_internal), ("a", n_a), ("s", n_a), ("b", self.n_internal),
                 ("z", p.n_samples * self.n_leaves),
                 ("cp", self.n_leaves * p.n_outputs * p.n_basis),
                 ("cm", self.n_leaves * p.n_outputs * p.n_basis),
                 ("e", p.n_samples * p.n_outputs)]
        self.offset, self.n_col = column_offsets(sizes)

    @property
    def one_feature(self):
        return False  # the symmetry rows (1b), (9) of one feature do not apply

    @property
    def k(self):
        """:math:`K' = \\min(K, F)`."""
        return min(int(self.max_split_features), len(self.splittable))

    def col_a(self, f_index, node):
        return self.offset["a"] + np.asarray(f_index) * self.n_internal + np.asarray(node) - 1

    def col_s(self, f_index, node):
        return self.offset["s"] + np.asarray(f_index) * self.n_internal + np.asarray(node) - 1

    def sample_reach(self):
        """:math:`T_i`: the largest :math:`|a'x_i|` the weights allow (module docstring)."""
        Xf = self.problem.X[:, self.splittable]
        top = -np.sort(-Xf, axis=1)[:, : self.k]
        return top.sum(axis=1)


def support_rows(model):
    """(2o) :math:`a_{fn} - s_{fn} \\le 0`, :math:`-a_{fn} - s_{fn} \\le 0`,
    :math:`\\sum_f s_{fn} - K d_n \\le 0`."""
    rb = _RowBuilder("support")
    F = len(model.splittable)
    if not model.n_internal:
        return rb.rows()
    nodes = np.arange(1, model.n_internal + 1)
    fi = np.arange(F)[None, :]
    a = model.col_a(fi, nodes[:, None]).ravel()
    s = model.col_s(fi, nodes[:, None]).ravel()
    for sign in (1.0, -1.0):
        rb.add(np.stack([a, s], axis=1), [sign, -1.0], -np.inf, 0.0)
    cols = np.concatenate([model.col_s(fi, nodes[:, None]), model.col_d(nodes)[:, None]], axis=1)
    rb.add(cols, np.r_[np.ones(F), -float(model.max_split_features)], -np.inf, 0.0)
    return rb.rows()


def routing_rows(model):
    """(4o) and (5o) for every internal node and sample (module docstring)."""
    rb = _RowBuilder("routing")
    p = model.problem
    n = p.n_samples
    F = np.asarray(model.splittable)
    Xf = p.X[:, F]
    reach = model.sample_reach()
    mu = float(model.margin)
    m_left = reach + mu + model.k
    m_right = reach + model.k
    samples = np.arange(n)[:, None]
    fi = np.arange(F.size)[None, :]
    for node in range(1, model.n_internal + 1):
        a_cols = np.broadcast_to(model.col_a(fi, node), (n, F.size))
        b_col = np.full((n, 1), model.col_b(node))
        for side in (0, 1):
            lo, hi = model.leaf_range(2 * node + side)
            z_cols = model.col_z(samples, np.arange(lo, hi)[None, :])
            cols = np.concatenate([a_cols, b_col, z_cols], axis=1)
            if side == 0:
                # a'x - b + M^L sum z <= M^L - mu
                vals = np.concatenate([Xf, -np.ones((n, 1)), np.repeat(m_left[:, None], hi - lo, 1)],
                                      axis=1)
                rb.add(cols, vals, -np.inf, m_left - mu)
            else:
                # a'x - b - M^R sum z >= -M^R
                vals = np.concatenate([Xf, -np.ones((n, 1)),
                                       -np.repeat(m_right[:, None], hi - lo, 1)], axis=1)
                rb.add(cols, vals, -m_right, np.inf)
    return rb.rows()


def build_model(problem, upper_objective=None, depth=None):
    """The oblique model of ``problem`` (module docstring), without the rows (8).

    Same arguments as :func:`.formulation.build_model`; needs two or more
    splittable features (with one, an oblique split is an axis split: use
    the axis model).
    """
    eps = routing_epsilon(problem.X)
    splittable = [f for f in range(problem.n_features) if eps[f] > 0]
    if len(splittable) < 2:
        raise ValueError("The oblique MILP needs two or more splittable features; with one, "
                         "oblique splits are axis splits (use the axis model).")
    lo, hi, err_ub = tightened_bounds(problem, upper_objective)
    model = ObliqueMilpModel(problem=problem,
                             depth=effective_depth(problem) if depth is None else depth,
                             splittable=splittable, eps=eps, coef_lower=lo, coef_upper=hi,
                             max_split_features=int(problem.settings.max_split_features),
                             margin=float(problem.settings.split_margin))
    model.big_m = error_big_m(problem, lo, hi)
    model.error_upper = np.minimum(err_ub, np.maximum(*model.big_m))
    _columns(model)  # the axis model's columns; then what differs
    n_a = len(splittable) * model.n_internal
    a = slice(model.offset["a"], model.offset["a"] + n_a)
    model.lower[a], model.upper[a], model.integrality[a] = -1.0, 1.0, 0
    s = slice(model.offset["s"], model.offset["s"] + n_a)
    model.lower[s], model.upper[s], model.integrality[s] = 0.0, 1.0, 1
    b = model.col_b(np.arange(1, model.n_internal + 1))
    model.lower[b], model.upper[b] = -float(model.k), float(model.k)
    model.rows = [family(model) for family in (hierarchy_rows, support_rows, assignment_rows,
                                               routing_rows, coefficient_activation_rows,
                                               error_rows)]
    return model


# ------------------------------------------------------------------ trees in and out


def _normal(model, node):
    """The scaled normal of a ``Split`` over all features (one-hot for an axis split)."""
    if node.normal is not None:
        return np.asarray(node.normal, dtype=np.float64)
    a = np.zeros(model.problem.n_features)
    a[node.feature] = 1.0
    return a


def canonical_tree(model, root):
    """``root`` without splits that send every sample one way (normals kept)."""
    if isinstance(root, Leaf):
        return root
    if len(root.left.samples) == 0:
        return canonical_tree(model, root.right)
    if len(root.right.samples) == 0:
        return canonical_tree(model, root.left)
    return replace(root, left=canonical_tree(model, root.left),
                   right=canonical_tree(model, root.right))


def start_vector(model, root, leaf_problem):
    """The column values of ``root`` (oblique or axis splits, any mix).

    Leaves (``z``, ``c``, ``e``) are placed as in the axis model
    (:func:`.formulation.start_vector` on the same tree with its splits read
    as axis splits on the first splittable feature; their ``a`` and ``b`` are
    then overwritten here): a split's normal is scaled to ``max |a_f| = 1``
    (the largest gap the box allows) and its threshold is the smallest
    projection it sends right.

    Raises
    ------
    ValueError
        If a split uses a feature the model cannot split on, or has more
        than ``max_split_features`` weights.
    """
    p = model.problem
    index = {f: k for k, f in enumerate(model.splittable)}
    splits = []

    def shadow(node, heap):
        if isinstance(node, Leaf):
            return node
        splits.append((node, heap))
        return Split(feature=model.splittable[0], threshold=0.0, samples=node.samples,
                     left=shadow(node.left, 2 * heap), right=shadow(node.right, 2 * heap + 1))

    x, objective = axis_start_vector(model, shadow(root, 1), leaf_problem)
    # A node that does not branch (a = 0) holds its samples on the left: (4o) needs mu <= b.
    x[model.col_b(np.arange(1, model.n_internal + 1))] = model.margin
    for node, heap in splits:
        a = _normal(model, node)
        support = np.flatnonzero(a)
        if any(f not in index for f in support) or support.size > model.max_split_features:
            raise ValueError(f"The start tree's split {a.tolist()} uses a feature that takes one "
                             f"value or more than max_split_features={model.max_split_features}.")
        a = a / np.abs(a).max()
        fi = np.arange(len(model.splittable))
        x[model.col_a(fi, heap)] = a[model.splittable]
        x[model.col_s(fi, heap)] = (a[model.splittable] != 0).astype(float)
        x[model.col_b(heap)] = float((p.X[node.right.samples] @ a).min())
    return x, objective


def extract_tree(model, x):
    """The tree of the column values ``x``, as ``Split`` nodes with scaled normals.

    Samples follow the solver's assignment ``z``; the normal keeps the
    weights whose support binary is set; the threshold is the midpoint of the
    two sides' projections. If the normal does not separate the assignment
    (a tolerance leaking through a big-M), samples are routed by the solver's
    hyperplane (at ``b - margin / 2``) instead; ``model.rerouted`` says so.
    """
    p = model.problem
    model.rerouted = False
    z = x[model.col_z(np.arange(p.n_samples)[:, None], np.arange(model.n_leaves)[None, :])]
    terminal = np.argmax(z, axis=1)
    d = x[model.col_d(np.arange(1, model.n_internal + 1))] > 0.5
    fi = np.arange(len(model.splittable))

    def normal_of(node):
        a = np.zeros(p.n_features)
        keep = x[model.col_s(fi, node)] > SUPPORT_TOL
        a[np.asarray(model.splittable)[keep]] = x[model.col_a(fi[keep], node)]
        return a

    def make(node, samples, a, left, right, recurse):
        va, vb = p.X[left] @ a, p.X[right] @ a
        thr = float(split_threshold(va.max(), vb.min()))
        return Split(feature=0, threshold=thr, normal=a, samples=samples,
                     left=recurse(2 * node, left), right=recurse(2 * node + 1, right))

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
        a = normal_of(node)
        if not a.any() or not (p.X[left] @ a).max() < (p.X[right] @ a).min():
            raise _Leak
        return make(node, samples, a, left, right, by_assignment)

    def by_threshold(node, samples):
        if node > model.n_internal or not d[node - 1]:
            return Leaf(samples=samples)
        a = normal_of(node)
        if not a.any():
            return by_threshold(2 * node, samples)
        right_side = p.X[samples] @ a >= x[model.col_b(node)] - 0.5 * model.margin
        left, right = samples[~right_side], samples[right_side]
        if left.size == 0:
            return by_threshold(2 * node + 1, samples)
        if right.size == 0:
            return by_threshold(2 * node, samples)
        return make(node, samples, a, left, right, by_threshold)

    samples = np.arange(p.n_samples)
    try:
        return by_assignment(1, samples)
    except _Leak:
        model.rerouted = True
        return by_threshold(1, samples)

