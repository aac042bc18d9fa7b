r"""The previous Pyomo-based MILP entry points, kept until the estimator uses :func:`solve`.

Formulation
-----------
The tree has fixed depth :math:`D`; nodes are numbered as a heap, ``1`` is the
root, node :math:`n` has children :math:`2n` and :math:`2n+1`, the internal
nodes are :math:`\mathcal{N}_{int} = \{1, \dots, 2^D - 1\}` and the terminal
ones :math:`\mathcal{T} = \{2^D, \dots, 2^{D+1} - 1\}`, ordered left to right.
Features are scaled to :math:`[0, 1]`; :math:`\epsilon_f` is the smallest gap
between distinct scaled values of feature :math:`f`. Variables:

* :math:`d_n \in \{0, 1\}`, :math:`n \in \mathcal{N}_{int}`: node :math:`n`
  branches (``split``);
* :math:`a_{fn} \in \{0, 1\}`: it branches on feature :math:`f`; :math:`b_n
  \in [0, 1]`: its threshold;
* :math:`z_{iq} \in \{0, 1\}`, :math:`q \in \mathcal{T}`: sample :math:`i`
  ends in terminal node :math:`q`;
* :math:`c^+_{okq}, c^-_{okq} \ge 0`: coefficients :math:`c = c^+ - c^-` of
  basis function :math:`k` for output :math:`o` at terminal node :math:`q`;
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
   (6)\;& c^+_{okq} \le c^{ub} r_q,\quad c^-_{okq} \le -c^{lb} r_q\\
   (7)\;& e_{io} \ge y_{io} - \textstyle\sum_k \phi_k(x_i) c_{okq} - M^-_{io}(1 - z_{iq}),\quad
          e_{io} \ge \textstyle\sum_k \phi_k(x_i) c_{okq} - y_{io} - M^+_{io}(1 - z_{iq})\\
   (8)\;& y^{lb} r_q \le \textstyle\sum_k \phi_k(x_j) c_{okq} \le y^{ub} r_q
          \quad \forall j \text{ (only with prediction bounds; lazily, see below)}

and, when a single feature can be split on (leaves are then intervals),

.. math::

   (1b)\;& d_{2n} \le d_{2n+1} && 2n+1 \in \mathcal{N}_{int}\\
   (9)\;& \textstyle\sum_{q \le r} z_{iq} \ge \sum_{q \le r} z_{jq}
          && i, j \text{ consecutive in the order of } x,\; r \in \mathcal{T}

with the objective

.. math::

   \min\; \sum_o \omega_o \Big(\sum_i w_i e_{io}
       + \lambda_m \sum_{k,q} (c^+_{okq} + c^-_{okq})\Big)
       + \lambda_c \sum_{n} d_n

with :math:`w` the sample weights normalised to sum to one and
:math:`\omega_o = 1` for a single output. ``Left(m)`` and ``Right(m)`` are
the terminal nodes of the left and right subtrees of :math:`m`, so each sample
and split has one routing constraint per side, whatever the depth.

Differences from the paper's formulation, each on purpose:

* the root may stay a leaf (the paper fixes :math:`d_1 = 1`), so depth 0 and
  "no split is worth its penalty" are both part of the search;
* only terminal nodes hold samples and coefficients (a node that does not
  branch passes its samples to the left): 4 instead of 7 sets of
  :math:`z`, :math:`c` and (7) at depth 2, and no second representation of
  the same tree;
* the routing big-M is :math:`1 + \epsilon_{max}` on scaled features, not
  1000 on raw ones, and :math:`\epsilon_f` is per feature;
* the absolute error is written directly against each node's expression with
  one-sided per-sample big-Ms :math:`M^\mp_{io}` from the coefficient and
  prediction bounds (:func:`error_big_m`), which removes the paper's
  :math:`\hat y` and :math:`\delta` variables;
* prediction bounds apply to the nodes acting as leaves only (the paper's bound
  on every node makes a branching node, whose coefficients are zero,
  infeasible unless :math:`0 \in [y^{lb}, y^{ub}]`), and their rows are
  generated lazily (:func:`solve_milp`): with the one-sided big-Ms, (7)
  already keeps a node's prediction for a sample it does not hold within
  :math:`e_{io}` of the bounds, so the rows are rarely needed;
* (1b) and (9) are valid for a single splittable feature only and cut no
  partition off: (9) is monotone routing, and (1b) removes the mirror image
  of every three-leaf tree (a rotation of the tree gives the same intervals
  with the same number of splits).
"""

from __future__ import annotations

import logging
import math
import time

import numpy as np
import pyomo.environ as pyo

from ..._tree import Leaf, Split, split_threshold
from .. import SolveReport

__all__ = ["build_milp", "solve_milp", "mip_start_values", "extract_structure", "SolveReport",
           "model_size", "available_solvers", "add_prediction_bounds",
           "prediction_bound_violations", "HIGHS_DEFAULTS"]


PREDICTION_BOUND_TOL = 1e-9
"""Relative violation of a prediction bound (8) above which its row is added
and the MILP solved again."""


def _heap(max_depth):
    n_internal = 2**max_depth - 1
    n_nodes = 2 ** (max_depth + 1) - 1
    return list(range(1, n_internal + 1)), list(range(1, n_nodes + 1))


def _subtree(n, n_nodes):
    out, frontier = [], [n]
    while frontier:
        m = frontier.pop()
        if m <= n_nodes:
            out.append(m)
            frontier += [2 * m, 2 * m + 1]
    return sorted(out)


def routing_epsilon(X_scaled):
    """Per-feature smallest gap between distinct values (0 for a constant feature)."""
    eps = np.zeros(X_scaled.shape[1])
    for f in range(X_scaled.shape[1]):
        gaps = np.diff(np.unique(X_scaled[:, f]))
        eps[f] = gaps.min() if gaps.size else 0.0
    return eps


def terminal_nodes(max_depth):
    """Heap ids of the terminal nodes, the only ones that hold samples."""
    return list(range(2**max_depth, 2 ** (max_depth + 1)))


def error_big_m(Phi, Y, coef_bounds, prediction_bounds):
    """Per-sample, per-output big-Ms ``(M^-_io, M^+_io)`` of (7).

    ``M^-`` bounds ``y_io - prediction`` and ``M^+`` bounds ``prediction -
    y_io`` over every prediction a node's expression can make for sample
    ``i`` (coefficient bounds, prediction bounds, and 0 for an unused node).
    Two one-sided values instead of one ``max``: each is as small as it can
    be, and together they imply the prediction bounds up to ``e_io`` for the
    samples a node does not hold (see :func:`add_prediction_bounds`).
    """
    lb, ub = coef_bounds
    lo = np.minimum(lb * Phi, ub * Phi).sum(axis=1)
    hi = np.maximum(lb * Phi, ub * Phi).sum(axis=1)
    if prediction_bounds is not None:
        lo = np.maximum(lo, prediction_bounds[0])
        hi = np.minimum(hi, prediction_bounds[1])
    # An unused node has c = 0, so a prediction of 0 is always possible too.
    lo = np.minimum(lo, 0.0)[:, None]
    hi = np.maximum(hi, 0.0)[:, None]
    return np.maximum(Y - lo, 0.0), np.maximum(hi - Y, 0.0)


def _prediction(m, Phi, i_row, node, o):
    return sum(float(Phi[i_row, k]) * (m.cp[node, o, k] - m.cm[node, o, k])
               for k in range(Phi.shape[1]) if Phi[i_row, k] != 0.0)


def add_prediction_bounds(model, samples):
    """Add the rows (8) of ``samples`` (every leaf, every output); returns how many
    samples were new."""
    if model._prediction_bounds is None:
        return 0
    ylb, yub = (float(v) for v in model._prediction_bounds)
    new = [int(j) for j in samples if int(j) not in model._bounded_samples]
    for j in new:
        for q in model.L:
            active = model._reachable[q]
            active = 1 if active is None else active
            for o in model.O:
                pred = _prediction(model, model._Phi, j, q, o)
                model.prediction_bound.add(pred >= ylb * active)
                model.prediction_bound.add(pred <= yub * active)
        model._bounded_samples.add(j)
    return len(new)


def prediction_bound_violations(model, tol=PREDICTION_BOUND_TOL):
    """Samples at which the loaded solution's expressions of reachable terminal
    nodes leave the prediction bounds by more than ``tol * max(1, |y^lb|, |y^ub|)``.

    An unreachable node (:math:`r_q = 0`) is not part of the tree; (6) holds
    its coefficients at 0, which need not lie within the bounds.
    """
    if model._prediction_bounds is None:
        return np.zeros(0, dtype=np.intp)
    ylb, yub = model._prediction_bounds
    slack = tol * max(1.0, abs(ylb), abs(yub))
    bad = np.zeros(model._Phi.shape[0], dtype=bool)
    for q in model.L:
        active = model._reachable[q]
        if active is not None and pyo.value(active) < 0.5:
            continue
        for o in model.O:
            c = np.array([pyo.value(model.cp[q, o, k]) - pyo.value(model.cm[q, o, k])
                          for k in model.K])
            pred = model._Phi @ c
            bad |= (pred < ylb - slack) | (pred > yub + slack)
    return np.flatnonzero(bad)


def build_milp(X_scaled, Phi, Y, sample_weight, output_weight, max_depth, split_penalty,
               coef_penalty, coef_bounds, prediction_bounds=None):
    """Build the Pyomo model of the symbolic decision tree problem.

    Parameters
    ----------
    X_scaled : ndarray (n_samples, n_features)
        Features scaled to [0, 1]. Constant features are never split on.
    Phi : ndarray (n_samples, n_basis)
        Basis values.
    Y : ndarray (n_samples, n_outputs)
        Targets.
    sample_weight : ndarray (n_samples,)
        Weights summing to one.
    output_weight : ndarray (n_outputs,)
        Weight of each output's terms.
    max_depth : int
        ``D``.
    split_penalty, coef_penalty : float
        ``lambda_c`` and ``lambda_m``.
    coef_bounds : (float, float)
        ``(c^lb, c^ub)``, ``c^lb <= 0 <= c^ub``.
    prediction_bounds : (float, float) or None
        ``(y^lb, y^ub)``.

    Returns
    -------
    model : pyomo.environ.ConcreteModel
    """
    n, n_features = X_scaled.shape
    K = Phi.shape[1]
    n_out = Y.shape[1]
    internal, nodes = _heap(max_depth)
    n_nodes = len(nodes)
    eps = routing_epsilon(X_scaled)
    splittable = [f for f in range(n_features) if eps[f] > 0]
    m_under, m_over = error_big_m(Phi, Y, coef_bounds, prediction_bounds)
    lb, ub = coef_bounds

    m = pyo.ConcreteModel(name="symbolic_decision_tree")
    m.I = pyo.RangeSet(0, n - 1)
    m.Nint = pyo.Set(initialize=internal)
    m.F = pyo.Set(initialize=splittable)
    m.K = pyo.RangeSet(0, K - 1)
    m.O = pyo.RangeSet(0, n_out - 1)

    leaves = terminal_nodes(max_depth)
    m.L = pyo.Set(initialize=leaves)
    m.split = pyo.Var(m.Nint, domain=pyo.Binary)  # d_n
    m.z = pyo.Var(m.I, m.L, domain=pyo.Binary)
    m.cp = pyo.Var(m.L, m.O, m.K, bounds=(0.0, ub))
    m.cm = pyo.Var(m.L, m.O, m.K, bounds=(0.0, -lb))
    m.err = pyo.Var(m.I, m.O, domain=pyo.NonNegativeReals)
    m.b = pyo.Var(m.Nint, bounds=(0.0, 1.0))
    if len(splittable) > 1:
        m.a = pyo.Var(m.F, m.Nint, domain=pyo.Binary)

        def branch_on(f, node):
            return m.a[f, node]

        m.one_feature = pyo.Constraint(
            m.Nint, rule=lambda m, node: sum(m.a[f, node] for f in m.F) == m.split[node]
        )
    elif len(splittable) == 1:
        # One splittable feature: a_{fn} is d_n itself.
        def branch_on(f, node):
            return m.split[node]
    else:
        for node in internal:
            m.split[node].fix(0)

        def branch_on(f, node):
            return 0

    m.hierarchy = pyo.ConstraintList()
    for node in internal:
        for child in (2 * node, 2 * node + 1):
            if child in internal:
                m.hierarchy.add(m.split[child] <= m.split[node])

    m.assign = pyo.Constraint(m.I, rule=lambda m, i: sum(m.z[i, q] for q in m.L) == 1)

    eps_max = float(eps.max()) if eps.size else 0.0
    leaf_set = set(leaves)
    left_sub = {node: [q for q in _subtree(2 * node, n_nodes) if q in leaf_set]
                for node in internal}
    right_sub = {node: [q for q in _subtree(2 * node + 1, n_nodes) if q in leaf_set]
                 for node in internal}
    m.assign_leaf = pyo.ConstraintList()
    m.route_left = pyo.ConstraintList()
    m.route_right = pyo.ConstraintList()
    for node in internal:
        for i in range(n):
            in_left = sum(m.z[i, q] for q in left_sub[node])
            in_right = sum(m.z[i, q] for q in right_sub[node])
            m.assign_leaf.add(in_right <= m.split[node])
            if not splittable:
                continue
            m.route_left.add(
                sum(branch_on(f, node) * float(X_scaled[i, f] + eps[f]) for f in splittable)
                <= m.b[node] + (1.0 + eps_max) * (1 - in_left)
            )
            m.route_right.add(
                sum(branch_on(f, node) * float(X_scaled[i, f]) for f in splittable)
                >= m.b[node] - (1 - in_right)
            )

    if len(splittable) == 1 and internal:
        # One feature: leaves are intervals, ordered left to right. A sample
        # never lands in a leaf right of one holding a larger value (9), and
        # of the two trees that cut the same three intervals (a split below
        # the root on the left or on the right) only the second is kept (1b).
        for node in internal:
            if 2 * node + 1 in internal:
                m.hierarchy.add(m.split[2 * node] <= m.split[2 * node + 1])
        order = np.argsort(X_scaled[:, splittable[0]], kind="stable")
        m.monotone = pyo.ConstraintList()
        for i, j in zip(order[:-1].tolist(), order[1:].tolist(), strict=True):
            for r in range(1, len(leaves)):
                m.monotone.add(sum(m.z[i, q] for q in leaves[:r])
                               >= sum(m.z[j, q] for q in leaves[:r]))

    def reachable(q):
        # The deepest split that has q in its right subtree decides (hierarchy (1)).
        node = q
        while node > 1:
            if node % 2 == 1:
                return m.split[node // 2]
            node //= 2
        return None  # the left-most leaf is always reachable

    m._reachable = {q: reachable(q) for q in leaves}
    m.coef_active = pyo.ConstraintList()
    for q in leaves:
        active = m._reachable[q]
        if active is None:
            continue
        for o in range(n_out):
            for k in range(K):
                if ub > 0:
                    m.coef_active.add(m.cp[q, o, k] <= ub * active)
                if lb < 0:
                    m.coef_active.add(m.cm[q, o, k] <= -lb * active)

    m.abs_error = pyo.ConstraintList()
    for i in range(n):
        for q in leaves:
            for o in range(n_out):
                pred = _prediction(m, Phi, i, q, o)
                off = 1 - m.z[i, q]
                m.abs_error.add(m.err[i, o] >= float(Y[i, o]) - pred - float(m_under[i, o]) * off)
                m.abs_error.add(m.err[i, o] >= pred - float(Y[i, o]) - float(m_over[i, o]) * off)

    # Rows of (8) are added by add_prediction_bounds, for the samples that need them.
    m.prediction_bound = pyo.ConstraintList()
    m._bounded_samples = set()
    m._prediction_bounds = prediction_bounds

    w = [float(v) for v in sample_weight]
    om = [float(v) for v in output_weight]
    m.objective = pyo.Objective(
        expr=sum(om[o] * sum(w[i] * m.err[i, o] for i in range(n)) for o in range(n_out))
        + float(coef_penalty) * sum(om[o] * (m.cp[node, o, k] + m.cm[node, o, k])
                                    for node in leaves for o in range(n_out) for k in range(K))
        + float(split_penalty) * sum(m.split[node] for node in internal),
        sense=pyo.minimize,
    )
    m._splittable = splittable
    m._Phi, m._Y = Phi, Y  # for mip_start_values
    return m


def model_size(model):
    """``(n_variables, n_constraints, n_binary)`` of the model as built."""
    n_var = n_bin = 0
    for v in model.component_data_objects(pyo.Var, active=True):
        if v.fixed:
            continue
        n_var += 1
        n_bin += int(v.is_binary())
    n_con = sum(1 for _ in model.component_data_objects(pyo.Constraint, active=True))
    return n_var, n_con, n_bin


# Option names of the common MILP solvers, for the parameters every solver shares.
_OPTION_NAMES = {
    "gurobi": {"time_limit": "TimeLimit", "mip_gap": "MIPGap", "threads": "Threads"},
    "gurobi_direct": {"time_limit": "TimeLimit", "mip_gap": "MIPGap", "threads": "Threads"},
    "gurobi_persistent": {"time_limit": "TimeLimit", "mip_gap": "MIPGap", "threads": "Threads"},
    "cplex": {"time_limit": "timelimit", "mip_gap": "mipgap", "threads": "threads"},
    "cplex_direct": {"time_limit": "timelimit", "mip_gap": "mip_tolerances_mipgap", "threads": "threads"},
    "cbc": {"time_limit": "sec", "mip_gap": "ratio", "threads": "threads"},
    "scip": {"time_limit": "limits/time", "mip_gap": "limits/gap", "threads": "parallel/maxnthreads"},
    "glpk": {"time_limit": "tmlim", "mip_gap": "mipgap"},
    "appsi_highs": {"time_limit": "time_limit", "mip_gap": "mip_rel_gap", "threads": "threads"},
}

_KNOWN_SOLVERS = ("highs", "appsi_highs", "gurobi", "gurobi_direct", "gurobi_persistent",
                  "cplex", "cplex_direct", "scip", "cbc", "glpk", "xpress")

# HiGHS defaults. The integrality tolerance keeps the big-M constraints
# honest: with HiGHS's default of 1e-6, a binary at 1e-6 times a big-M of
# 1000 already moves a prediction by 1e-3. The other three make the branch
# and bound cheaper on this model, whose LP bound is weak until most ``z``
# are fixed: cuts separated at every node, strong branching to build
# reliable pseudo-costs and the RINS sub-MIPs cost more LP iterations than
# they save there (measured in docs/milp_fit.md); ``solver_options``
# overrides any of them.
HIGHS_DEFAULTS = {"mip_feasibility_tolerance": 1e-9, "random_seed": 0,
                  "mip_allow_cut_separation_at_nodes": False, "mip_pscost_minreliable": 0,
                  "mip_heuristic_run_rins": False}


def available_solvers():
    """Names of the MILP solvers Pyomo can reach on this machine."""
    found = []
    for name in _KNOWN_SOLVERS:
        if name == "highs":
            try:
                import highspy  # noqa: F401
            except ImportError:  # pragma: no cover - highspy is a dependency
                continue
            found.append(name)
            continue
        try:
            opt = pyo.SolverFactory(name)
            if opt is not None and opt.available(exception_flag=False):
                found.append(name)
        except Exception:  # noqa: BLE001 - probing foreign plugins must not fail
            continue
    return found


def solve_milp(model, solver="highs", time_limit=None, mip_gap=1e-4, threads=None,
               solver_options=None, verbose=False, mip_start=None):
    """Solve the model; load the incumbent (if any) into its variables.

    ``mip_start`` (a ``ComponentMap`` from :func:`mip_start_values`) is passed
    to HiGHS as its first incumbent; other solvers ignore it.

    Returns
    -------
    report : SolveReport

    Raises
    ------
    ValueError
        If ``solver`` is not installed (the message lists those that are).

    Notes
    -----
    The prediction bounds (8) are generated lazily: the model is solved
    without the rows of (8) that :func:`add_prediction_bounds` has not added
    (the one-sided big-Ms of (7) already keep every prediction within
    ``e_io`` of the bounds), and the rows of the samples where the incumbent
    leaves the bounds are added and the model solved again, until there are
    none. Each model solved is a relaxation of the full one, so its bound is
    valid, and the last incumbent meets every bound, so it is optimal for the
    full model when the solver says so. A time limit that stops the rounds
    with a violation left returns that incumbent as not optimal and with no
    objective (its leaves are re-solved with the bounds by the polish).
    """
    options = dict(solver_options or {})

    def solve_once(limit, start):
        if solver == "highs":
            return _solve_highs(model, limit, mip_gap, threads, options, verbose, start)
        return _solve_legacy(model, solver, limit, mip_gap, threads, dict(options), verbose)

    report = solve_once(time_limit, mip_start)
    spent = report.solve_time
    while report.has_solution and getattr(model, "_prediction_bounds", None) is not None:
        violated = prediction_bound_violations(model)
        if violated.size == 0:
            break
        if time_limit is not None and spent >= time_limit:
            report.is_optimal, report.objective = False, None
            report.time_limit_reached = True
            report.status = f"{report.status} (prediction bounds violated at the time limit)"
            break
        added = add_prediction_bounds(model, violated)
        logging.getLogger(__name__).debug(
            "prediction bounds violated at %d samples (%d new rows sets); solving again",
            violated.size, added)
        if added == 0:  # pragma: no cover - the solver ignored its own rows
            raise RuntimeError(
                "The solver's solution violates prediction bounds that are already in the "
                "model; tighten the solver's feasibility tolerance via solver_options."
            )
        limit = None if time_limit is None else time_limit - spent
        report = solve_once(limit, None)
        spent += report.solve_time
    report.solve_time = spent
    return report


def mip_start_values(model, root, X_scaled, max_depth):
    """Values of every model variable for a tree given as ``Split``/``Leaf`` nodes.

    Every leaf needs ``samples`` and ``coef`` (n_outputs, n_basis), e.g. the
    exact solver's structure after each leaf's LP is solved. A leaf at an
    internal heap position has ``d_n = 0``, as have all nodes below it, and
    its samples and coefficients sit at the left-most terminal node below it;
    a split's ``b_n`` is the smallest scaled value sent right, which meets
    both routing constraints (4) and (5).

    Returns
    -------
    values : pyomo.common.collections.ComponentMap
        Variable -> value.
    """
    from pyomo.common.collections import ComponentMap

    from ..._tree import Leaf

    values = ComponentMap()
    for var in model.component_data_objects(pyo.Var):
        values[var] = 0.0
    internal = set(_heap(max_depth)[0])
    Phi, Y = model._Phi, model._Y

    def visit(node, heap_id):
        if isinstance(node, Leaf):
            while heap_id in internal:
                heap_id *= 2
            coef = np.asarray(node.coef, dtype=np.float64).reshape(Y.shape[1], -1)
            for i in node.samples:
                values[model.z[int(i), heap_id]] = 1.0
            err = np.abs(Y[node.samples] - Phi[node.samples] @ coef.T)
            for o in range(coef.shape[0]):
                for k, c in enumerate(coef[o]):
                    values[model.cp[heap_id, o, k]] = max(float(c), 0.0)
                    values[model.cm[heap_id, o, k]] = max(-float(c), 0.0)
                for i, e in zip(node.samples, err[:, o], strict=True):
                    values[model.err[int(i), o]] = float(e)
            return
        if heap_id not in internal:
            raise ValueError(f"The tree is deeper than max_depth={max_depth}.")
        values[model.split[heap_id]] = 1.0
        if hasattr(model, "a"):
            values[model.a[node.feature, heap_id]] = 1.0
        values[model.b[heap_id]] = float(X_scaled[node.right.samples, node.feature].min())
        visit(node.left, 2 * heap_id)
        visit(node.right, 2 * heap_id + 1)

    visit(root, 1)
    return values


_SCHEDULER_THREADS = [None]


def _configure_thread_scheduler(threads):
    """HiGHS keeps one global thread pool per process, sized by the first solve
    (any LP counts); a later ``threads`` that differs is refused ("the scheduler
    has already been initialized") and the solve returns nothing. Reset the pool
    whenever the requested size changes."""
    import highspy

    wanted = 0 if threads is None else int(threads)
    if _SCHEDULER_THREADS[0] != wanted:
        highspy.Highs.resetGlobalScheduler(True)
        _SCHEDULER_THREADS[0] = wanted


def _solve_highs(model, time_limit, mip_gap, threads, options, verbose, mip_start=None):
    import highspy
    from pyomo.contrib.solver.common.factory import SolverFactory
    from pyomo.contrib.solver.common.results import SolutionStatus, TerminationCondition

    opt = SolverFactory("highs")
    opts = {**HIGHS_DEFAULTS, **options}
    _configure_thread_scheduler(threads)
    start = time.perf_counter()
    if mip_start is not None:
        # The contrib interface passes no warm start: load the model into its
        # persistent highspy instance first (solve() then reuses it) and set
        # the start there. HiGHS takes a feasible start as its incumbent.
        opt.set_instance(model)
        col_value = np.zeros(opt._solver_model.getNumCol())
        for var, value in mip_start.items():
            col = opt._pyomo_var_to_solver_var_map.get(id(var))
            if col is not None:
                col_value[col] = value
        solution = highspy.HighsSolution()
        solution.col_value = col_value
        solution.value_valid = True
        opt._solver_model.setSolution(solution)
    results = opt.solve(
        model,
        tee=verbose,
        load_solutions=False,
        raise_exception_on_nonoptimal_result=False,
        time_limit=time_limit,
        rel_gap=mip_gap,
        threads=threads,
        solver_options=opts,
    )
    elapsed = time.perf_counter() - start
    has_solution = results.solution_status in (SolutionStatus.optimal, SolutionStatus.feasible)
    if has_solution:
        results.solution_loader.load_vars()
    term = results.termination_condition
    return SolveReport(
        solver="highs",
        status=term.name,
        is_optimal=term == TerminationCondition.convergenceCriteriaSatisfied,
        has_solution=has_solution,
        objective=results.incumbent_objective,
        bound=results.objective_bound,
        solve_time=float(getattr(results.timing_info, "highs_time", elapsed) or elapsed),
        time_limit_reached=term == TerminationCondition.maxTimeLimit,
    )


def _solve_legacy(model, solver, time_limit, mip_gap, threads, options, verbose):
    from pyomo.opt import SolutionStatus, TerminationCondition

    try:
        opt = pyo.SolverFactory(solver)
        ok = opt is not None and opt.available(exception_flag=False)
    except Exception:  # noqa: BLE001 - an unknown plugin name raises in many ways
        ok = False
    if not ok:
        raise ValueError(
            f"solver={solver!r} is not available through Pyomo on this machine. "
            f"Available: {available_solvers()}. Install the solver (and its Pyomo "
            "interface) or pick one of those."
        )
    names = _OPTION_NAMES.get(solver, {})
    for key, value in (("time_limit", time_limit), ("mip_gap", mip_gap), ("threads", threads)):
        if value is not None and key in names:
            options.setdefault(names[key], value)
    for key, value in options.items():
        opt.options[key] = value
    start = time.perf_counter()
    results = opt.solve(model, tee=verbose, load_solutions=False)
    elapsed = time.perf_counter() - start
    term = results.solver.termination_condition
    has_solution = len(results.solution) > 0 and results.solution(0).status in (
        SolutionStatus.optimal, SolutionStatus.feasible, SolutionStatus.bestSoFar,
        SolutionStatus.globallyOptimal, SolutionStatus.locallyOptimal)
    if has_solution:
        model.solutions.load_from(results)
    objective = pyo.value(model.objective) if has_solution else None
    bound = results.problem.lower_bound
    bound = float(bound) if bound is not None and math.isfinite(float(bound)) else None
    return SolveReport(
        solver=solver,
        status=str(term),
        is_optimal=term == TerminationCondition.optimal,
        has_solution=has_solution,
        objective=objective,
        bound=bound,
        solve_time=float(getattr(results.solver, "wallclock_time", None) or elapsed),
        time_limit_reached=term == TerminationCondition.maxTimeLimit,
    )


def extract_structure(model, X, max_depth):
    """Read the solver's tree back as ``Split``/``Leaf`` nodes in original units.

    Samples follow the solver's assignment ``z``; each split's threshold is
    moved to the midpoint between the largest value sent left and the smallest
    sent right among the samples reaching it (as CART does). A split that
    sends every sample one way is removed (its empty side predicts nothing;
    removing it never raises the objective).

    Raises
    ------
    RuntimeError
        If the solver's assignment cannot come from an axis-aligned split.
    """
    internal, _ = _heap(max_depth)
    n = X.shape[0]
    holders = sorted({node for _, node in model.z.index_set()})
    z = np.array([[pyo.value(model.z[i, node]) for node in holders] for i in range(n)])
    assigned = np.asarray(holders)[np.argmax(z, axis=1)]  # heap id of each sample's node
    splittable = model._splittable

    def in_subtree(node):
        # sample's heap leaf is node or one of its descendants
        a = assigned.copy()
        hit = a == node
        while True:
            a = a // 2
            alive = a >= node
            if not alive.any():
                return hit
            hit |= alive & (a == node)

    def build(node, samples):
        if node not in internal or pyo.value(model.split[node]) < 0.5:
            return Leaf(samples=samples)
        if len(splittable) > 1:
            feature = max(splittable, key=lambda f: pyo.value(model.a[f, node]))
        else:
            feature = splittable[0]
        left = samples[in_subtree(2 * node)[samples]]
        right = samples[in_subtree(2 * node + 1)[samples]]
        if left.size == 0:
            return build(2 * node + 1, samples)
        if right.size == 0:
            return build(2 * node, samples)
        lo, hi = X[left, feature].max(), X[right, feature].min()
        if not lo < hi:
            raise RuntimeError(
                f"The solver's assignment at node {node} sends a sample with feature "
                f"{feature} = {hi!r} right and one with {lo!r} left: no threshold "
                "reproduces it (integrality or feasibility tolerance leaking through a "
                "big-M). Tighten the solver's tolerances via solver_options."
            )
        return Split(feature=feature, threshold=float(split_threshold(lo, hi)), samples=samples,
                     left=build(2 * node, left), right=build(2 * node + 1, right))

    logging.getLogger(__name__).debug("assignment %s", assigned)
    return build(1, np.arange(n))
