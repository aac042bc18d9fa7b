r"""The MILP with oblique (hyperplane) splits: the columns and rows that differ from the axis model.

Everything else (terminal nodes, assignment, coefficients, errors, prediction
bounds, the objective) is the model of :mod:`.formulation`, built by its own
row builders; this module replaces the feature choice (2) and the routing
rows (4)-(5) (through the same routing builder); the normals are read in and
out by :mod:`.tree_ids`, as the axis splits are.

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

Symmetry: the split :math:`(a_n, b_n)` with its two subtrees swapped and
:math:`(-a_n, \mu - b_n)` routes every sample as before (left samples at least
:math:`\mu` below, right ones at or above), so every tree has a twin at
each split; the model keeps the one with :math:`a_{f_0 n} \ge 0` on the first
splittable feature :math:`f_0` (:math:`b_n \le K' + \mu` then), and a start
tree is mirrored to it (:func:`.tree_ids.canonical_tree`). On a saturated
slanted law on a 13 x 13 grid (depth 2, started from the refined oblique
greedy tree) this closed the gap in 30 s, where without it the gap was
still 0.49 after 40 s (docs/oblique.md).

The sparsity binaries are needed only when :math:`K < F`; with :math:`K \ge
F` they are still there (one row per node), which costs little at the sizes
the MILP takes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .formulation import (
    MilpModel,
    _columns,
    _RowBuilder,
    assignment_rows,
    coefficient_activation_rows,
    column_offsets,
    effective_depth,
    error_big_m,
    error_rows,
    hierarchy_rows,
    routing_epsilon,
    side_routing_rows,
    tightened_bounds,
)

__all__ = ["ObliqueMilpModel", "build_model"]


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
    Xf = model.problem.X[:, np.asarray(model.splittable)]
    reach = model.sample_reach()
    mu = float(model.margin)
    m_left = reach + mu + model.k
    m_right = reach + model.k
    # a'x - b + M^L sum z <= M^L - mu;  a'x - b - M^R sum z >= -M^R
    return side_routing_rows(model, (Xf, m_left, m_left - mu), (Xf, m_right, -m_right))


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
    # symmetry: a split (a, b) and its mirror (-a, mu - b), subtrees swapped, are the same
    # tree; the mirror's weight on the first feature is kept non-negative (so b reaches K' + mu)
    model.lower[model.col_a(0, np.arange(1, model.n_internal + 1))] = 0.0
    b = model.col_b(np.arange(1, model.n_internal + 1))
    model.lower[b], model.upper[b] = -float(model.k), float(model.k) + model.margin
    model.rows = [family(model) for family in (hierarchy_rows, support_rows, assignment_rows,
                                               routing_rows, coefficient_activation_rows,
                                               error_rows)]
    return model
