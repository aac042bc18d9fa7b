"""An independent reference for the symbolic tree problem, for the tests only.

It enumerates every tree of depth <= D over the midpoints between distinct
feature values and solves each leaf's LP with ``scipy.optimize.linprog``
written from scratch (variables c and t >= |c|, e >= |y - Phi c|), so it
shares no code with the package's MILP or leaf LP.
"""

import itertools

import numpy as np
from scipy.optimize import linprog


def leaf_cost(Phi, y, w, rows, coef_bounds, coef_penalty, prediction_bounds, side=None):
    """min sum_{i in rows} w_i |y_i - Phi_i c| + lambda_m |c|_1 within the bounds.

    ``side`` (n,): +1 keeps only ``y - Phi c <= e`` for that sample (a target at an
    upper clip bound), -1 only ``Phi c - y <= e``.
    """
    n, K = Phi.shape
    S = np.flatnonzero(rows)
    m = S.size
    # variables: c (K), t (K), e (m)
    cost = np.concatenate([np.zeros(K), np.full(K, coef_penalty), w[S]])
    A, b = [], []
    I_K = np.eye(K)
    A.append(np.hstack([I_K, -I_K, np.zeros((K, m))]))  # c - t <= 0
    b.append(np.zeros(K))
    A.append(np.hstack([-I_K, -I_K, np.zeros((K, m))]))  # -c - t <= 0
    b.append(np.zeros(K))
    if m:
        P = Phi[S]
        s = np.zeros(m, dtype=int) if side is None else np.asarray(side)[S]
        under, over = s != -1, s != 1
        A.append(np.hstack([-P, np.zeros((m, K)), -np.eye(m)])[under])  # y - Pc <= e
        b.append(-y[S][under])
        A.append(np.hstack([P, np.zeros((m, K)), -np.eye(m)])[over])  # Pc - y <= e
        b.append(y[S][over])
    if prediction_bounds is not None:
        lo, hi = prediction_bounds
        A.append(np.hstack([Phi, np.zeros((n, K)), np.zeros((n, m))]))
        b.append(np.full(n, hi))
        A.append(np.hstack([-Phi, np.zeros((n, K)), np.zeros((n, m))]))
        b.append(np.full(n, -lo))
    lb, ub = coef_bounds
    bounds = [(lb, ub)] * K + [(0, None)] * K + [(0, None)] * m
    res = linprog(cost, A_ub=np.vstack(A), b_ub=np.concatenate(b), bounds=bounds,
                  method="highs-ipm", options={"primal_feasibility_tolerance": 1e-10,
                                               "dual_feasibility_tolerance": 1e-10})
    assert res.status == 0, res.message
    return res.fun


def best_tree_cost(X, Phi, y, w, depth, split_penalty, coef_penalty, coef_bounds,
                   prediction_bounds=None, rows=None, side=None, max_thresholds=None):
    """Optimal objective over all trees of depth <= ``depth`` (exhaustive).

    ``max_thresholds=k``: over the trees whose every node splits a feature at
    one of ``k`` of its candidates there, the midpoints between the node's
    distinct values thinned to the evenly spread indices ``round(linspace(0,
    m - 1, k))`` (first and last kept), as the documented candidate set.
    """
    w = w / w.sum()
    if rows is None:
        rows = np.ones(X.shape[0], dtype=bool)
    best = leaf_cost(Phi, y, w, rows, coef_bounds, coef_penalty, prediction_bounds, side)
    if depth == 0:
        return best
    for f in range(X.shape[1]):
        pairs = list(itertools.pairwise(np.unique(X[rows, f])))
        if max_thresholds is not None and len(pairs) > max_thresholds:
            keep = np.unique(np.linspace(0, len(pairs) - 1, max_thresholds).round().astype(int))
            pairs = [pairs[j] for j in keep]
        for lo, hi in pairs:
            right = rows & (X[:, f] >= 0.5 * (lo + hi))
            left = rows & ~right
            total = split_penalty
            for part in (left, right):
                total += best_tree_cost(X, Phi, y, w, depth - 1, split_penalty, coef_penalty,
                                        coef_bounds, prediction_bounds, part, side,
                                        max_thresholds)
                if total >= best:
                    break
            best = min(best, total)
    return best


def tree_problem(X, y, *, basis="linear", max_depth=2, split_penalty=1e-3, coef_penalty=1e-3,
                 coef_bound=10.0, prediction_bounds=None, sample_weight=None, time_limit=None,
                 **settings):
    """The package's scaled ``TreeProblem`` of the same data, for calling the solvers directly.

    ``settings`` are :class:`~sktree_symbolic._problem.SolverSettings` fields
    (``max_thresholds``, ``refine``, ``refine_depth``, ...); the deadline
    starts now.
    """
    from sktree_symbolic._problem import Deadline, SolverSettings, TreeProblem
    from sktree_symbolic.basis import make_basis

    X = np.asarray(X, dtype=np.float64)
    Y = np.asarray(y, dtype=np.float64).reshape(X.shape[0], -1)
    Phi = np.asarray(make_basis(basis).fit(X).transform(X))
    w = np.ones(X.shape[0]) if sample_weight is None else np.asarray(sample_weight, float)
    bounds = coef_bound if isinstance(coef_bound, tuple) else (-coef_bound, coef_bound)
    return TreeProblem.from_user(X, Phi, Y, w / w.sum(), np.ones(Y.shape[1]), max_depth,
                                 split_penalty, coef_penalty, bounds, prediction_bounds,
                                 Deadline(time_limit), SolverSettings(**settings))
