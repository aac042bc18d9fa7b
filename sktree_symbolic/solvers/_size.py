"""How large an exact search is, before it runs: the size test of ``method="auto"``.

A leaf module (numpy only): the plan (:func:`sktree_symbolic.solvers.choose_method`),
the exact search and the greedy fit's screening all read it, without importing
each other. The measurements behind the constants are in ``docs/solver_plan.md``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["AUTO_EXACT_MAX_LEAF_LPS", "LEAF_LP_REFERENCE", "estimated_leaf_lps", "leaf_lp_price",
           "exact_search_fits"]

AUTO_EXACT_MAX_LEAF_LPS = 2_000_000
"""Largest worst-case leaf-LP count (:func:`estimated_leaf_lps` times
:func:`leaf_lp_price`) at which :func:`exact_search_fits` holds, so that
``method="auto"`` runs the exact search; above it, the greedy fit
(docs/solver_plan.md, "The size rule")."""

LEAF_LP_REFERENCE = (300, 10)
"""``(n_samples, n_basis)`` of the leaf LPs the count
:data:`AUTO_EXACT_MAX_LEAF_LPS` was measured with (a degree-2 polynomial of 3
features on 300 samples)."""


def estimated_leaf_lps(X, max_depth):
    """A cheap upper estimate of the leaf LPs the exact search may need.

    With one splittable feature every node set is a run of the sorted samples:
    at most ``u (u + 1) / 2`` sets for ``u`` distinct values, whatever the
    depth. With several, a node of depth ``d`` has at most ``s = sum_f
    (u_f - 1)`` candidate splits, so the search visits at most about ``2 s``
    sets per node on each of the ``s^(D-1)`` paths: ``2 s^D`` without pruning.

    Parameters
    ----------
    X : ndarray of shape (n_samples, n_features)
    max_depth : int

    Returns
    -------
    n_lps : float
    """
    distinct = np.array([np.unique(X[:, f]).size for f in range(X.shape[1])])
    distinct = distinct[distinct > 1]
    if max_depth == 0 or distinct.size == 0:
        return 1.0
    if distinct.size == 1:
        u = float(distinct[0])
        return min(u * (u + 1) / 2, 1.0 + 2.0 * (u - 1) ** max_depth)
    s = float((distinct - 1).sum())
    return 1.0 + 2.0 * s**max_depth


def leaf_lp_price(n_samples, n_basis, n_outputs=1):
    """What one leaf LP costs, in leaf LPs of :data:`LEAF_LP_REFERENCE`'s size; at least 1.

    A leaf LP's dual has one row per basis function and one column per
    sample: each simplex iteration touches about ``n_samples * n_basis``
    numbers and the iterations grow with ``n_basis``, so the price is
    ``n_outputs * (n_samples / n_ref) * (n_basis / K_ref)**2``. It is never
    below 1, so a small problem is priced as before (the rule only moves
    large ones to the greedy fit).
    """
    n_ref, k_ref = LEAF_LP_REFERENCE
    return max(1.0, n_outputs * (n_samples / n_ref) * (n_basis / k_ref) ** 2)


def exact_search_fits(X, max_depth, n_basis, n_outputs=1, max_leaf_lps=None):
    """Whether an exact search of this size is expected to finish.

    The worst-case leaf LPs (:func:`estimated_leaf_lps`) times what each
    costs (:func:`leaf_lp_price`) are at most ``max_leaf_lps`` (``None``:
    :data:`AUTO_EXACT_MAX_LEAF_LPS`). It reads the data's size only, never
    the clock. The one rule of ``method="auto"``
    (:func:`sktree_symbolic.solvers.choose_method`) applies it; the plan asks
    that rule, never this test directly.
    """
    limit = AUTO_EXACT_MAX_LEAF_LPS if max_leaf_lps is None else max_leaf_lps
    price = leaf_lp_price(X.shape[0], n_basis, n_outputs)
    return estimated_leaf_lps(X, max_depth) * price <= limit
