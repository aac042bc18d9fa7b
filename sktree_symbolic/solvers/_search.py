"""The search engine shared by ``method="exact"`` and ``method="greedy"``.

This module holds what both solvers need: the depth rule (:func:`usable_depth`,
:func:`check_depth`), the evaluation of a start tree (:func:`evaluate_start`)
and the cost comparison with its tolerance (:func:`improves`).
"""

from __future__ import annotations

import numpy as np

from .._tree import Leaf, Split

__all__ = ["MAX_SEARCH_DEPTH", "REL_TOL", "ABS_TOL", "improves", "distinct_inputs",
           "usable_depth", "check_depth", "evaluate_start"]

MAX_SEARCH_DEPTH = 200
"""Largest effective depth (:func:`usable_depth`) the searches take. The
branch and bound recurses about two Python frames per level (a node, then one
of its children) and the tree builders one, so 200 levels stay well inside
Python's default recursion limit of 1000, with room for the caller's frames.
No search of that depth finishes anyway unless the data make it trivial."""

REL_TOL = 1e-9
"""Relative tolerance of every cost comparison of the searches (see :func:`improves`)."""

ABS_TOL = 1e-12
"""Absolute floor of the tolerance, in the scaled units of
:class:`~sktree_symbolic._problem.TreeProblem` (where the root leaf costs at most 1)."""


def improves(cost, incumbent):
    """Whether ``cost`` beats ``incumbent`` by more than the tolerance.

    A candidate replaces the incumbent only when ``cost < incumbent -
    (REL_TOL * |incumbent| + ABS_TOL)``: two trees whose costs differ by
    rounding only (for example a sample of weight 2 and the same sample
    repeated) are a tie, and a tie keeps the tree found first in the search
    order.
    """
    return cost < incumbent - (REL_TOL * abs(incumbent) + ABS_TOL)


def distinct_inputs(X):
    """Number of distinct rows of ``X`` (the distinct training inputs)."""
    X = np.asarray(X)
    if X.shape[0] == 0:
        return 0
    return int(np.unique(X, axis=0).shape[0])


def usable_depth(X, max_depth):
    """The depth a tree on ``X`` can use: ``min(max_depth, u - 1)``, ``u`` distinct inputs.

    Every split of a search sends at least one distinct input each way, so a
    path from the root meets at most ``u - 1`` splits: the optimum of depth
    ``max_depth`` is that of depth ``min(max_depth, u - 1)``, and the searches
    run at that depth (an exact reduction, not an approximation).
    """
    return int(min(int(max_depth), max(distinct_inputs(X) - 1, 0)))


def check_depth(problem, method):
    """Raise ``ValueError`` when ``problem.max_depth`` is more than ``method`` can search.

    Parameters
    ----------
    problem : TreeProblem
    method : str
        The method's name, for the message.

    Raises
    ------
    ValueError
        If :func:`usable_depth` exceeds :data:`MAX_SEARCH_DEPTH`.
    """
    depth = usable_depth(problem.X, problem.max_depth)
    if depth > MAX_SEARCH_DEPTH:
        u = distinct_inputs(problem.X)
        raise ValueError(
            f"max_depth={problem.max_depth} is more than method={method!r} can search: on "
            f"this data ({u} distinct training inputs) a tree can use up to {u - 1} levels, "
            f"and the search takes at most {MAX_SEARCH_DEPTH}. Set max_depth <= "
            f"{MAX_SEARCH_DEPTH} (the largest depth usable here)."
        )
    return depth


def _copy_with_costs(node, leaf_problem):
    """A copy of a ``Split``/``Leaf`` tree with every leaf's cost; returns ``(copy, leaf_sum)``."""
    samples = np.asarray(node.samples, dtype=np.intp)
    if isinstance(node, Leaf):
        cost = node.cost
        if cost is None:
            cost = leaf_problem.solve(samples)[0]
        return Leaf(samples=samples, coef=node.coef, cost=float(cost)), float(cost)
    left, cost_l = _copy_with_costs(node.left, leaf_problem)
    right, cost_r = _copy_with_costs(node.right, leaf_problem)
    copy = Split(feature=node.feature, threshold=node.threshold, left=left, right=right,
                 samples=samples)
    return copy, cost_l + cost_r


def evaluate_start(start, leaf_problem, split_penalty):
    """The objective of a start tree and a copy of it with every leaf's cost.

    Parameters
    ----------
    start : Split or Leaf
        Every node with its ``samples``; a leaf's ``cost`` is used when set,
        else its leaf LP is solved (one per leaf, whatever the deadline: this
        is the bounded work of evaluating what the caller already has).
    leaf_problem : LeafProblem
    split_penalty : float

    Returns
    -------
    cost : float
    tree : Split or Leaf
    """
    tree, leaf_sum = _copy_with_costs(start, leaf_problem)
    n_splits = 0
    stack = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, Split):
            n_splits += 1
            stack += [node.left, node.right]
    return leaf_sum + split_penalty * n_splits, tree
