r"""The symbolic decision tree MILP as a sparse matrix model, one builder per constraint family.

Everything here is in the units of :class:`~sktree_symbolic._problem.TreeProblem`:
features in :math:`[0, 1]`, basis columns and targets of unit range, sample
weights summing to one. The model is a plain :class:`MilpModel` (column
costs, bounds and integrality, rows as sparse blocks); :mod:`.highs` passes
it to HiGHS as arrays and :mod:`.pyomo` writes it as a Pyomo model for the
other solvers.

Formulation
-----------
The tree has fixed depth :math:`D`; nodes are numbered as a heap, ``1`` is the
root, node :math:`n` has children :math:`2n` and :math:`2n+1`, the internal
nodes are :math:`\mathcal{N}_{int} = \{1, \dots, 2^D - 1\}` and the terminal
ones :math:`\mathcal{T} = \{2^D, \dots, 2^{D+1} - 1\}`, ordered left to right.
:math:`\epsilon_f` is the smallest gap between distinct values of feature
:math:`f` (features that take one value are never split on). Variables:

* :math:`d_n \in \{0, 1\}`, :math:`n \in \mathcal{N}_{int}`: node :math:`n`
  branches;
* :math:`a_{fn} \in \{0, 1\}`: it branches on feature :math:`f` (with a single
  splittable feature :math:`a_{fn}` is :math:`d_n` itself); :math:`b_n \in
  [0, 1]`: its threshold;
* :math:`z_{iq} \in \{0, 1\}`, :math:`q \in \mathcal{T}`: sample :math:`i`
  ends in terminal node :math:`q`;
* :math:`c^+_{oqk}, c^-_{oqk} \ge 0`: coefficients :math:`c = c^+ - c^-` of
  basis column :math:`k` for output :math:`o` at terminal node :math:`q`;
* :math:`e_{io} \ge 0`: absolute error of sample :math:`i` on output :math:`o`.

A node that does not branch sends all its samples to its left subtree, so a
tree whose node :math:`n` is a leaf is represented by the left-most terminal
node below :math:`n`. Terminal node :math:`q` can hold samples only if the
deepest node :math:`m(q)` that has :math:`q` in its right subtree branches:
:math:`r_q = d_{m(q)}` (:math:`r_q = 1` for the left-most terminal node).

.. math::

   (1)\;& d_{2n} \le d_n,\; d_{2n+1} \le d_n && n \in \mathcal{N}_{int}\\
   (2)\;& \textstyle\sum_f a_{fn} = d_n && n \in \mathcal{N}_{int}\\
   (3)\;& \textstyle\sum_q z_{iq} = 1,\quad
          \sum_{q \in \mathrm{Right}(m)} z_{iq} \le d_m\\
   (4)\;& \textstyle\sum_f a_{fm}(x_{if} + \epsilon_f) \le b_m
          + (1 + \epsilon_{max})(1 - \sum_{q \in \mathrm{Left}(m)} z_{iq})\\
   (5)\;& \textstyle\sum_f a_{fm} x_{if} \ge b_m - (1 - \sum_{q \in \mathrm{Right}(m)} z_{iq})\\
   (6)\;& c^+_{oqk} \le \bar c^{ub}_{ok} r_q,\quad c^-_{oqk} \le -\bar c^{lb}_{ok} r_q\\
   (7)\;& e_{io} \ge y_{io} - \textstyle\sum_k \phi_{ik} c_{oqk} - M^-_{io}(1 - z_{iq}),\quad
          e_{io} \ge \textstyle\sum_k \phi_{ik} c_{oqk} - y_{io} - M^+_{io}(1 - z_{iq})\\
   (8)\;& y^{lb}_o r_q \le \textstyle\sum_k \phi_{jk} c_{oqk} \le y^{ub}_o r_q
          \quad \forall j \text{ (only with prediction bounds; lazily)}

and, when a single feature can be split on (leaves are then intervals),

.. math::

   (1b)\;& d_{2n} \le d_{2n+1} && 2n+1 \in \mathcal{N}_{int}\\
   (9)\;& \textstyle\sum_{q \le r} z_{iq} \ge \sum_{q \le r} z_{jq}
          && i, j \text{ consecutive in the order of } x,\; r \in \mathcal{T}

with the objective (the scaled :math:`J'` of :mod:`sktree_symbolic._problem`)

.. math::

   \min\; \sum_o \omega_o \Big(\sum_i w_i e_{io}
       + \sum_{q,k} \lambda_k (c^+_{oqk} + c^-_{oqk})\Big)
       + \lambda_c \sum_{n} d_n .

``Left(m)`` and ``Right(m)`` are the terminal nodes of the left and right
subtrees of :math:`m`, so each sample and split has one routing row per side,
whatever the depth.

Differences from the paper's formulation, each on purpose:

* the root may stay a leaf (the paper fixes :math:`d_1 = 1`), so depth 0 and
  "no split is worth its penalty" are both part of the search;
* only terminal nodes hold samples and coefficients: 4 instead of 7 sets of
  :math:`z`, :math:`c` and (7) at depth 2, and no second representation of
  the same tree;
* the routing big-M is :math:`1 + \epsilon_{max}` on scaled features, not
  1000 on raw ones, and :math:`\epsilon_f` is per feature;
* the absolute error is written directly against each node's expression with
  one-sided per-sample big-Ms (:func:`error_big_m`), which removes the paper's
  :math:`\hat y` and :math:`\delta` variables;
* prediction bounds apply to the nodes acting as leaves only, and their rows
  are generated lazily (:func:`prediction_bound_rows`, driven by
  :func:`sktree_symbolic.solvers.milp.solve`);
* (1b) and (9) are valid for a single splittable feature only and cut no
  partition off: (9) is monotone routing, and (1b) removes the mirror image
  of every three-leaf tree (a rotation of the tree gives the same intervals
  with the same number of splits; :func:`.tree_ids.canonical_tree` maps any tree there);
* the depth is capped at what the data can use (:func:`effective_depth`), and
  the coefficient and error bounds are tightened by the objective of a known
  tree (:func:`tightened_bounds`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

__all__ = ["MilpModel", "Rows", "build_model", "effective_depth", "model_nonzeros",
           "routing_epsilon", "tightened_bounds", "error_big_m", "side_routing_rows",
           "infeasibilities", "prediction_bound_rows",
           "prediction_bound_violations", "PREDICTION_BOUND_TOL"]

PREDICTION_BOUND_TOL = 1e-9
"""Violation of a (scaled) prediction bound (8) above which its rows are added
and the MILP solved again."""


# --------------------------------------------------------------------------- model


@dataclass
class Rows:
    """One family of rows in coordinate form: ``lower <= A x <= upper``.

    ``row`` numbers the family's own rows from 0.
    """

    name: str
    row: np.ndarray
    col: np.ndarray
    val: np.ndarray
    lower: np.ndarray
    upper: np.ndarray

    @property
    def n_rows(self):
        return self.lower.size

    @classmethod
    def empty(cls, name):
        z = np.zeros(0)
        return cls(name, z.astype(np.intp), z.astype(np.intp), z, z, z)


@dataclass
class MilpModel:
    """The MILP as arrays, with the layout needed to read a tree in and out.

    Columns are, in order: ``d`` (internal nodes), ``a`` (splittable features x
    internal nodes, only with two or more), ``b`` (internal nodes), ``z``
    (samples x terminal nodes), ``c^+`` and ``c^-`` (terminal nodes x outputs x
    basis), ``e`` (samples x outputs).

    Attributes
    ----------
    problem : TreeProblem
    depth : int
        The depth of the model (:func:`effective_depth`).
    splittable : list of int
        Features that can be split on.
    eps : ndarray of shape (n_features,)
        :func:`routing_epsilon`.
    cost, lower, upper : ndarray of shape (n_col,)
    integrality : ndarray of int8, shape (n_col,)
        1 for the binaries.
    rows : list of Rows
    coef_lower, coef_upper : ndarray of shape (n_outputs, n_basis)
        The (possibly tightened) coefficient bounds the model uses.
    bounded_samples : set of int
        Samples whose rows (8) are in the model.
    """

    problem: object
    depth: int
    splittable: list
    eps: np.ndarray
    coef_lower: np.ndarray
    coef_upper: np.ndarray
    cost: np.ndarray = None
    lower: np.ndarray = None
    upper: np.ndarray = None
    integrality: np.ndarray = None
    rows: list = field(default_factory=list)
    bounded_samples: set = field(default_factory=set)

    # ---- layout
    def __post_init__(self):
        p = self.problem
        self.n_internal = 2**self.depth - 1
        self.n_leaves = 2**self.depth
        n_a = len(self.splittable) * self.n_internal if len(self.splittable) > 1 else 0
        sizes = [("d", self.n_internal), ("a", n_a), ("b", self.n_internal),
                 ("z", p.n_samples * self.n_leaves),
                 ("cp", self.n_leaves * p.n_outputs * p.n_basis),
                 ("cm", self.n_leaves * p.n_outputs * p.n_basis),
                 ("e", p.n_samples * p.n_outputs)]
        self.offset, self.n_col = column_offsets(sizes)

    @property
    def one_feature(self):
        return len(self.splittable) == 1

    def col_d(self, node):
        """Column of ``d_n`` (``node`` is a heap id, or an array of them)."""
        return self.offset["d"] + np.asarray(node) - 1

    def col_a(self, f_index, node):
        """Column of ``a_fn`` (``f_index`` into :attr:`splittable`); ``d_n`` for one feature."""
        if not len(self.splittable) > 1:
            return self.col_d(node)
        return self.offset["a"] + np.asarray(f_index) * self.n_internal + np.asarray(node) - 1

    def col_b(self, node):
        return self.offset["b"] + np.asarray(node) - 1

    def col_z(self, i, q):
        """Column of ``z_iq`` (``q``: terminal index 0..2^D-1, left to right)."""
        return self.offset["z"] + np.asarray(i) * self.n_leaves + np.asarray(q)

    def col_c(self, q, o, k, sign=+1):
        p = self.problem
        base = self.offset["cp" if sign > 0 else "cm"]
        return base + (np.asarray(q) * p.n_outputs + np.asarray(o)) * p.n_basis + np.asarray(k)

    def col_e(self, i, o):
        return self.offset["e"] + np.asarray(i) * self.problem.n_outputs + np.asarray(o)

    def leaf_range(self, node):
        """Terminal indices ``[lo, hi)`` below heap node ``node``."""
        h = self.depth - (int(node).bit_length() - 1)
        return node * 2**h - self.n_leaves, (node + 1) * 2**h - self.n_leaves

    def reach_col(self, q):
        """Column of :math:`r_q = d_{m(q)}`, or -1 for the left-most terminal node."""
        node = q + self.n_leaves
        while node > 1:
            if node % 2 == 1:
                return int(self.col_d(node // 2))
            node //= 2
        return -1

    # ---- assembly
    @property
    def n_row(self):
        return sum(r.n_rows for r in self.rows)

    def matrix(self):
        """All rows as one CSR matrix, with their bounds."""
        rows, cols, vals, lo, hi = [], [], [], [], []
        start = 0
        for block in self.rows:
            rows.append(block.row + start)
            cols.append(block.col)
            vals.append(block.val)
            lo.append(block.lower)
            hi.append(block.upper)
            start += block.n_rows
        A = sp.csr_matrix((np.concatenate(vals) if vals else np.zeros(0),
                           (np.concatenate(rows) if rows else np.zeros(0, np.intp),
                            np.concatenate(cols) if cols else np.zeros(0, np.intp))),
                          shape=(start, self.n_col))
        A.sum_duplicates()
        empty = np.zeros(0)
        return (A, np.concatenate(lo) if lo else empty, np.concatenate(hi) if hi else empty)

    def size(self):
        """``(n_variables, n_constraints, n_binary)``, fixed columns not counted."""
        free = self.upper > self.lower
        return (int(free.sum()), int(self.n_row), int((free & (self.integrality == 1)).sum()))


class _RowBuilder:
    """Collects rows of one family; each :meth:`add` is a batch of rows of equal length."""

    def __init__(self, name):
        self.name = name
        self.parts = []
        self.n = 0

    def add(self, cols, vals, lower, upper):
        """``cols``, ``vals``: (n_rows, width); ``lower``, ``upper``: (n_rows,)."""
        cols = np.atleast_2d(cols)
        vals = np.broadcast_to(vals, cols.shape)
        n_rows = cols.shape[0]
        row = np.repeat(np.arange(self.n, self.n + n_rows), cols.shape[1])
        self.parts.append((row, cols.ravel(), np.asarray(vals, dtype=np.float64).ravel(),
                           np.broadcast_to(np.asarray(lower, dtype=np.float64), (n_rows,)),
                           np.broadcast_to(np.asarray(upper, dtype=np.float64), (n_rows,))))
        self.n += n_rows

    def rows(self):
        if not self.parts:
            return Rows.empty(self.name)
        return Rows(self.name, *(np.concatenate(p) for p in zip(*self.parts, strict=True)))


# ----------------------------------------------------------------------- data-derived


def routing_epsilon(X):
    """Per-feature smallest gap between distinct values (0 for a constant feature)."""
    eps = np.zeros(X.shape[1])
    for f in range(X.shape[1]):
        gaps = np.diff(np.unique(X[:, f]))
        eps[f] = gaps.min() if gaps.size else 0.0
    return eps


def effective_depth(problem):
    r"""The depth the model needs: :math:`\min(D, u - 1)`, :math:`u` distinct rows of ``X``.

    A split with an empty side can be removed without raising the objective
    (its penalty is :math:`\lambda_c \ge 0`, the leaf it keeps is the same), so
    some optimum has only splits with two non-empty sides. Samples with equal
    features always take the same path, so such a tree has at most :math:`u`
    leaves and :math:`u - 1` splits, hence depth at most :math:`u - 1`.
    """
    if not problem.splittable:
        return 0
    u = np.unique(problem.X[:, problem.splittable], axis=0).shape[0]
    return int(min(problem.max_depth, max(u - 1, 0)))


def model_nonzeros(n, n_splittable, depth, n_basis, n_outputs):
    """Nonzeros of the model before any lazy row: the size :func:`check_depth` limits."""
    L = 2**depth
    n_int = L - 1
    width = max(n_splittable, 1) if n_splittable > 1 else 1
    routing = n * (depth * L) * 2 + 2 * n * n_int * (width + 1)  # z terms of (3b)/(4)/(5), a, b
    assign = n * L + n * n_int
    errors = 2 * n * L * n_outputs * (2 * n_basis + 2)
    monotone = n * L * min(L, 16) if n_splittable == 1 else 0
    return int(routing + assign + errors + monotone)


def tightened_bounds(problem, upper_objective=None):
    r"""Coefficient bounds of the model, and an upper bound on each error.

    Returns ``(coef_lower, coef_upper, error_upper)``, shapes ``(m, K)``,
    ``(m, K)``, ``(n, m)``.

    With :math:`U` the objective of any feasible tree (the caller passes the
    start's, or the root leaf's), every tree whose objective is at most
    :math:`U`, in particular every optimum, has, because each term of the
    objective is non-negative,

    .. math::

        \omega_o \lambda_k |c_{oqk}| \le U \;\Rightarrow\;
        |c_{oqk}| \le U / (\omega_o \lambda_k), \qquad
        \omega_o w_i e_{io} \le U \;\Rightarrow\; e_{io} \le U / (\omega_o w_i).

    The first caps the coefficient bounds (and so the big-Ms of (7), which
    :func:`error_big_m` computes from them) when it is tighter; the second is
    an upper bound on the column :math:`e_{io}`. Neither can cap the big-M
    of (7) directly: for a sample that terminal node :math:`q` does not
    hold, :math:`y_{io} - \phi_i c_{oq}` is node :math:`q`'s expression far from
    its own samples, which the objective does not bound (a cap at
    :math:`U/(\omega_o w_i)` cuts off optimal trees whose leaves extrapolate
    far from each other's data). The start itself stays feasible: its terms
    are at most its objective; a relative slack of ``1e-7`` keeps rounding
    out of it.

    Also :math:`e_{io} \le \max(M^-_{io}, M^+_{io})` (the largest error any
    prediction within the bounds makes).
    """
    lo = np.array(problem.coef_lower, dtype=np.float64)
    hi = np.array(problem.coef_upper, dtype=np.float64)
    n, m = problem.n_samples, problem.n_outputs
    err_ub = np.full((n, m), np.inf)
    if upper_objective is not None and np.isfinite(upper_objective):
        U = float(upper_objective) * (1 + 1e-7) + 1e-12
        om = problem.output_weight[:, None]
        lam = problem.coef_penalty[None, :]
        with np.errstate(divide="ignore", invalid="ignore"):
            cap = np.where((om > 0) & (lam > 0), U / (om * lam), np.inf)
            ecap = np.where((problem.output_weight[None, :] > 0)
                            & (problem.sample_weight[:, None] > 0),
                            U / (problem.output_weight[None, :] * problem.sample_weight[:, None]),
                            np.inf)
        hi = np.minimum(hi, cap)
        lo = np.maximum(lo, -cap)
        err_ub = ecap
    return lo, hi, err_ub


def error_big_m(problem, coef_lower, coef_upper):
    """Per-sample, per-output big-Ms ``(M^-_io, M^+_io)`` of (7), shape (n, m) each.

    ``M^-`` bounds ``y_io - prediction`` and ``M^+`` bounds ``prediction -
    y_io`` over every prediction a node's expression can make for sample
    ``i``: the coefficient bounds, the prediction bounds, and 0 (an unused
    node has ``c = 0``). Two one-sided values instead of one ``max``: each is
    as small as it can be, and together they keep a node's prediction for a
    sample it does not hold within ``e_io`` of the prediction bounds, which is
    why the rows (8) are rarely needed.
    """
    Phi = problem.Phi
    lo = np.stack([np.minimum(coef_lower[o] * Phi, coef_upper[o] * Phi).sum(axis=1)
                   for o in range(problem.n_outputs)], axis=1)
    hi = np.stack([np.maximum(coef_lower[o] * Phi, coef_upper[o] * Phi).sum(axis=1)
                   for o in range(problem.n_outputs)], axis=1)
    if problem.prediction_lower is not None:
        lo = np.maximum(lo, problem.prediction_lower[None, :])
        hi = np.minimum(hi, problem.prediction_upper[None, :])
    lo = np.minimum(lo, 0.0)
    hi = np.maximum(hi, 0.0)
    return np.maximum(problem.Y - lo, 0.0), np.maximum(hi - problem.Y, 0.0)


# --------------------------------------------------------------------- row families


def _columns(model):
    """Costs, bounds and integrality of every column (the objective and the domains)."""
    p = model.problem
    n, m, K = p.n_samples, p.n_outputs, p.n_basis
    L, n_int = model.n_leaves, model.n_internal
    cost = np.zeros(model.n_col)
    lower = np.zeros(model.n_col)
    upper = np.zeros(model.n_col)
    integ = np.zeros(model.n_col, dtype=np.int8)
    nodes = np.arange(1, n_int + 1)
    cd = model.col_d(nodes)
    cost[cd] = p.split_penalty
    upper[cd] = 1.0 if model.splittable else 0.0
    integ[cd] = 1
    if len(model.splittable) > 1:
        sl = slice(model.offset["a"], model.offset["a"] + len(model.splittable) * n_int)
        upper[sl] = 1.0
        integ[sl] = 1
    upper[model.col_b(nodes)] = 1.0
    sl = slice(model.offset["z"], model.offset["z"] + n * L)
    upper[sl] = 1.0
    integ[sl] = 1
    pen = (p.output_weight[:, None] * p.coef_penalty[None, :])  # (m, K)
    for sign, bound in ((+1, model.coef_upper), (-1, -model.coef_lower)):
        c = model.col_c(np.arange(L)[:, None, None], np.arange(m)[None, :, None],
                        np.arange(K)[None, None, :], sign)
        cost[c] = pen[None]
        upper[c] = np.maximum(bound, 0.0)[None]
    e = model.col_e(np.arange(n)[:, None], np.arange(m)[None, :])
    cost[e] = p.sample_weight[:, None] * p.output_weight[None, :]
    upper[e] = model.error_upper
    model.cost, model.lower, model.upper, model.integrality = cost, lower, upper, integ


def hierarchy_rows(model):
    """(1) :math:`d_c - d_n \\le 0` for both children ``c`` of ``n`` that are internal, and,
    with one splittable feature, (1b) :math:`d_{2n} - d_{2n+1} \\le 0`."""
    rb = _RowBuilder("hierarchy")
    parents = np.arange(1, 2 ** max(model.depth - 1, 0))
    if model.depth >= 2:
        for child in (2 * parents, 2 * parents + 1):
            rb.add(np.stack([model.col_d(child), model.col_d(parents)], axis=1), [1.0, -1.0],
                   -np.inf, 0.0)
        if model.one_feature:
            rb.add(np.stack([model.col_d(2 * parents), model.col_d(2 * parents + 1)], axis=1),
                   [1.0, -1.0], -np.inf, 0.0)
    return rb.rows()


def feature_choice_rows(model):
    """(2) :math:`\\sum_f a_{fn} - d_n = 0` (only with two or more splittable features)."""
    rb = _RowBuilder("feature_choice")
    F = len(model.splittable)
    if F > 1 and model.n_internal:
        nodes = np.arange(1, model.n_internal + 1)
        cols = np.concatenate([model.col_a(np.arange(F)[None, :], nodes[:, None]),
                               model.col_d(nodes)[:, None]], axis=1)
        rb.add(cols, np.r_[np.ones(F), -1.0], 0.0, 0.0)
    return rb.rows()


def assignment_rows(model):
    """(3) :math:`\\sum_q z_{iq} = 1` and :math:`\\sum_{q \\in Right(m)} z_{iq} - d_m \\le 0`."""
    rb = _RowBuilder("assignment")
    n, L = model.problem.n_samples, model.n_leaves
    samples = np.arange(n)
    rb.add(model.col_z(samples[:, None], np.arange(L)[None, :]), 1.0, 1.0, 1.0)
    for node in range(1, model.n_internal + 1):
        lo, hi = model.leaf_range(2 * node + 1)
        cols = np.concatenate([model.col_z(samples[:, None], np.arange(lo, hi)[None, :]),
                               np.full((n, 1), model.col_d(node))], axis=1)
        rb.add(cols, np.r_[np.ones(hi - lo), -1.0], -np.inf, 0.0)
    return rb.rows()


def routing_rows(model):
    """(4) and (5): a sample in the left subtree of ``m`` lies at least :math:`\\epsilon_f`
    below the threshold, one in the right subtree at or above it.

    (4) :math:`\\sum_f a_{fm}(x_{if} + \\epsilon_f) - b_m + (1 + \\epsilon_{max})
    \\sum_{q \\in Left(m)} z_{iq} \\le 1 + \\epsilon_{max}`;
    (5) :math:`\\sum_f a_{fm} x_{if} - b_m - \\sum_{q \\in Right(m)} z_{iq} \\ge -1`.
    """
    if not model.splittable:
        return Rows.empty("routing")
    p = model.problem
    F = np.asarray(model.splittable)
    Xf = p.X[:, F]
    big = np.full(p.n_samples, 1.0 + float(model.eps.max()))
    return side_routing_rows(model, (Xf + model.eps[F], big, big),
                             (Xf, np.ones(p.n_samples), -np.ones(p.n_samples)))


def side_routing_rows(model, left, right):
    r"""The routing rows of every internal node ``m`` and sample ``i``, one per side.

    Both models' routing, (4)-(5) and (4o)-(5o), have this form:

    left: :math:`\sum_f a_{fm} u_{if} - b_m + M^L_i \sum_{q \in Left(m)} z_{iq} \le U_i`,
    right: :math:`\sum_f a_{fm} v_{if} - b_m - M^R_i \sum_{q \in Right(m)} z_{iq} \ge L_i`,

    ``left = (u, M^L, U)`` and ``right = (v, M^R, L)``, ``u`` and ``v`` of
    shape ``(n, len(splittable))``, the others ``(n,)``.
    """
    rb = _RowBuilder("routing")
    n = model.problem.n_samples
    samples = np.arange(n)[:, None]
    fi = np.arange(len(model.splittable))[None, :]
    for node in range(1, model.n_internal + 1):
        a_cols = np.broadcast_to(model.col_a(fi, node), (n, fi.size))
        b_col = np.full((n, 1), model.col_b(node))
        for side, (values, big_m, bound) in enumerate((left, right)):
            lo, hi = model.leaf_range(2 * node + side)
            z_cols = model.col_z(samples, np.arange(lo, hi)[None, :])
            cols = np.concatenate([a_cols, b_col, z_cols], axis=1)
            sign = 1.0 if side == 0 else -1.0
            vals = np.concatenate([values, -np.ones((n, 1)),
                                   sign * np.repeat(big_m[:, None], hi - lo, axis=1)], axis=1)
            if side == 0:
                rb.add(cols, vals, -np.inf, bound)
            else:
                rb.add(cols, vals, bound, np.inf)
    return rb.rows()


def coefficient_activation_rows(model):
    """(6) :math:`c^+_{oqk} - \\bar c^{ub}_{ok} r_q \\le 0`, :math:`c^-_{oqk} + \\bar c^{lb}_{ok}
    r_q \\le 0`: an unreachable terminal node has zero coefficients."""
    rb = _RowBuilder("coefficient_activation")
    p = model.problem
    m, K = p.n_outputs, p.n_basis
    ok = np.stack(np.meshgrid(np.arange(m), np.arange(K), indexing="ij"), -1).reshape(-1, 2)
    for q in range(model.n_leaves):
        r = model.reach_col(q)
        if r < 0:
            continue
        for sign, bound in ((+1, model.coef_upper), (-1, -model.coef_lower)):
            b = np.maximum(bound[ok[:, 0], ok[:, 1]], 0.0)
            keep = b > 0
            c = model.col_c(q, ok[keep, 0], ok[keep, 1], sign)
            rb.add(np.stack([c, np.full(c.size, r)], axis=1),
                   np.stack([np.ones(c.size), -b[keep]], axis=1), -np.inf, 0.0)
    return rb.rows()


def error_rows(model):
    """(7), both sides, for every sample, terminal node and output.

    :math:`e_{io} + \\sum_k \\phi_{ik}(c^+ - c^-)_{oqk} - M^-_{io} z_{iq} \\ge y_{io} - M^-_{io}`,
    :math:`e_{io} - \\sum_k \\phi_{ik}(c^+ - c^-)_{oqk} - M^+_{io} z_{iq} \\ge -y_{io} - M^+_{io}`.

    A censored target (``clip_bounds``: ``problem.censored``) keeps one side:
    the first at the upper bound (only a prediction below ``y`` costs), the
    second at the lower bound.
    """
    rb = _RowBuilder("error")
    p = model.problem
    n, m, K = p.n_samples, p.n_outputs, p.n_basis
    m_under, m_over = model.big_m
    ks = np.arange(K)
    samples = np.arange(n)
    for q in range(model.n_leaves):
        z = model.col_z(samples, q)[:, None]
        for o in range(m):
            e = model.col_e(samples, o)[:, None]
            cp = np.broadcast_to(model.col_c(q, o, ks, +1), (n, K))
            cm = np.broadcast_to(model.col_c(q, o, ks, -1), (n, K))
            cols = np.concatenate([e, cp, cm, z], axis=1)
            for sign, M in ((+1.0, m_under[:, o]), (-1.0, m_over[:, o])):
                vals = np.concatenate([np.ones((n, 1)), sign * p.Phi, -sign * p.Phi, -M[:, None]],
                                      axis=1)
                keep = (slice(None) if p.censored is None
                        else p.censored[:, o] != (-1 if sign > 0 else 1))
                rb.add(cols[keep], vals[keep], (sign * p.Y[:, o] - M)[keep], np.inf)
    return rb.rows()


MONOTONE_PREFIX_MAX_LEAVES = 16
"""Up to this many terminal nodes, (9) is written per prefix (``2^D - 1`` rows per
pair, the tighter LP); above it, as one row per pair on the terminal index,
:math:`\\sum_q q z_{jq} - \\sum_q q z_{iq} \\ge 0` (the same integer points, with
``O(n 2^D)`` instead of ``O(n 4^D)`` nonzeros)."""


def monotone_rows(model):
    """(9), with one splittable feature: a sample never lands in a terminal node left of
    one holding a smaller value (see :data:`MONOTONE_PREFIX_MAX_LEAVES`)."""
    rb = _RowBuilder("monotone")
    if not model.one_feature or model.depth == 0:
        return rb.rows()
    p = model.problem
    L = model.n_leaves
    order = np.argsort(p.X[:, model.splittable[0]], kind="stable")
    i, j = order[:-1], order[1:]
    if L <= MONOTONE_PREFIX_MAX_LEAVES:
        for r in range(1, L):
            qs = np.arange(r)[None, :]
            cols = np.concatenate([model.col_z(i[:, None], qs), model.col_z(j[:, None], qs)],
                                  axis=1)
            rb.add(cols, np.r_[np.ones(r), -np.ones(r)], 0.0, np.inf)
    else:
        qs = np.arange(L)[None, :]
        cols = np.concatenate([model.col_z(j[:, None], qs), model.col_z(i[:, None], qs)], axis=1)
        rb.add(cols, np.r_[np.arange(L), -np.arange(L)].astype(float), 0.0, np.inf)
    return rb.rows()


def prediction_bound_rows(model, samples):
    """(8) for ``samples`` (every terminal node, every output); marks them as bounded.

    :math:`\\sum_k \\phi_{jk}(c^+ - c^-)_{oqk} - y^{lb}_o r_q \\ge 0` and
    :math:`\\sum_k \\phi_{jk}(c^+ - c^-)_{oqk} - y^{ub}_o r_q \\le 0`; for the
    left-most terminal node (:math:`r_q = 1`) the bounds are constants.
    """
    rb = _RowBuilder("prediction_bound")
    p = model.problem
    new = np.array(sorted(int(j) for j in samples if int(j) not in model.bounded_samples),
                   dtype=np.intp)
    if p.prediction_lower is None or new.size == 0:
        return rb.rows()
    K = p.n_basis
    ks = np.arange(K)
    Phi = p.Phi_bound[new]
    for q in range(model.n_leaves):
        r = model.reach_col(q)
        for o in range(p.n_outputs):
            cp = np.broadcast_to(model.col_c(q, o, ks, +1), (new.size, K))
            cm = np.broadcast_to(model.col_c(q, o, ks, -1), (new.size, K))
            lo, hi = float(p.prediction_lower[o]), float(p.prediction_upper[o])
            if r < 0:
                rb.add(np.concatenate([cp, cm], axis=1), np.concatenate([Phi, -Phi], axis=1),
                       lo, hi)
                continue
            cols = np.concatenate([cp, cm, np.full((new.size, 1), r)], axis=1)
            for bound, low, up in ((lo, 0.0, np.inf), (hi, -np.inf, 0.0)):
                vals = np.concatenate([Phi, -Phi, np.full((new.size, 1), -bound)], axis=1)
                rb.add(cols, vals, low, up)
    model.bounded_samples.update(new.tolist())
    return rb.rows()


FAMILIES = (hierarchy_rows, feature_choice_rows, assignment_rows, routing_rows,
            coefficient_activation_rows, error_rows, monotone_rows)
"""The row builders of the model as built (the rows (8) come later, lazily)."""


def build_model(problem, upper_objective=None, depth=None):
    """The model of ``problem`` (module docstring), without the rows (8).

    Parameters
    ----------
    problem : TreeProblem
    upper_objective : float or None
        The objective of a known feasible tree (:func:`tightened_bounds`).
    depth : int or None
        Default :func:`effective_depth`.
    """
    eps = routing_epsilon(problem.X)
    splittable = [f for f in range(problem.n_features) if eps[f] > 0]
    lo, hi, err_ub = tightened_bounds(problem, upper_objective)
    model = MilpModel(problem=problem, depth=effective_depth(problem) if depth is None else depth,
                      splittable=splittable, eps=eps, coef_lower=lo, coef_upper=hi)
    model.big_m = error_big_m(problem, lo, hi)
    model.error_upper = np.minimum(err_ub, np.maximum(*model.big_m))
    _columns(model)
    model.rows = [family(model) for family in FAMILIES]
    return model


def infeasibilities(model, x, tol=1e-9):
    """Names of the row families and column bounds that ``x`` violates by more than ``tol``."""
    bad = []
    if np.any(x < model.lower - tol) or np.any(x > model.upper + tol):
        bad.append("column bounds")
    integ = model.integrality == 1
    if np.any(np.abs(x[integ] - np.round(x[integ])) > tol):
        bad.append("integrality")
    for block in model.rows:
        if not block.n_rows:
            continue
        act = np.zeros(block.n_rows)
        np.add.at(act, block.row, block.val * x[block.col])
        if np.any(act < block.lower - tol) or np.any(act > block.upper + tol):
            bad.append(block.name)
    return bad


def column_offsets(sizes):
    """``({name: first column}, n_columns)`` of variable blocks ``[(name, size), ...]`` in order."""
    offset, start = {}, 0
    for name, size in sizes:
        offset[name] = start
        start += size
    return offset, start


def prediction_bound_violations(model, x, tol=PREDICTION_BOUND_TOL):
    """Samples at which a reachable terminal node's expression leaves the prediction bounds.

    An unreachable node (:math:`r_q = 0`) is not part of the tree; (6) holds
    its coefficients at 0, which need not lie within the bounds.
    """
    p = model.problem
    if p.prediction_lower is None:
        return np.zeros(0, dtype=np.intp)
    bad = np.zeros(p.Phi_bound.shape[0], dtype=bool)
    ks = np.arange(p.n_basis)
    for q in range(model.n_leaves):
        r = model.reach_col(q)
        if r >= 0 and x[r] < 0.5:
            continue
        for o in range(p.n_outputs):
            c = x[model.col_c(q, o, ks, +1)] - x[model.col_c(q, o, ks, -1)]
            pred = p.Phi_bound @ c
            lo, hi = p.prediction_lower[o], p.prediction_upper[o]
            bad |= (pred < lo - tol * max(1.0, abs(lo))) | (pred > hi + tol * max(1.0, abs(hi)))
    return np.flatnonzero(bad)
