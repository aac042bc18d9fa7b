"""A learned law certified: its trees refitted by the exact search, proven or not, with the gap.

A law fitted greedily (:func:`~sktree_symbolic.mpc.learn_law`, the case studies) is a heuristic
tree. :func:`certify_law` refits each of its trees on the same labels and sample weights, with the
same depth, basis, penalties, output weights and clip bounds, by the exact search
(``method="exact"``) under a wall-clock budget per tree: first over ``max_thresholds`` candidate
thresholds per feature and node (32, the greedy fit's own candidate set, so that a proof there
says greedy's candidates hold no better tree), then, if that fit is proven and budget is left,
over all thresholds (a proof there is a global optimum over every split). Each fit is recorded
with what it proves (``is_optimal_``, ``mip_gap_``, ``optimality_scope_``), its objective and the
law's own objective on the same labels.
"""

from __future__ import annotations

import time
import warnings

import numpy as np

__all__ = ["certify_law"]

_MIN_SECONDS = 1.0
"""Budget left below which the fit over all thresholds is not started (it could not prove)."""


def _trees(model):
    """``[(tree, columns or None, output index or None)]`` of a symbolic-tree law."""
    from .._estimator import SymbolicTreeRegressor
    from .channels import ChannelTrees

    if isinstance(model, ChannelTrees):
        return [(e, f, k) for k, (e, f) in enumerate(zip(model.estimators_, model.features_, strict=True))]
    if isinstance(model, SymbolicTreeRegressor):
        return [(model, None, None)]
    raise TypeError("`model` must be a fitted SymbolicTreeRegressor or ChannelTrees of them (the law to "
                    f"certify); got {type(model).__name__}.")


def _exact_fit(tree, X, y, sample_weight, max_thresholds, time_limit):
    from sklearn.base import clone

    est = clone(tree).set_params(method="exact", max_thresholds=max_thresholds, time_limit=time_limit)
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the time limit's warning: the row carries the status and gap
        est.fit(X, y, sample_weight=sample_weight)
    return est, time.perf_counter() - t0


def _row(est, seconds, law_objective, tree_index, max_thresholds):
    return dict(tree=tree_index, max_thresholds=max_thresholds, scope=str(est.optimality_scope_),
                proven=bool(est.is_optimal_), gap=None if est.mip_gap_ is None else float(est.mip_gap_),
                bound=None if est.objective_bound_ is None else float(est.objective_bound_),
                objective=float(est.objective_), law_objective=law_objective,
                relative_to_law=(float(est.objective_) - law_objective) / abs(law_objective)
                if law_objective else None,
                status=str(est.solver_status_), seconds=float(seconds), leaves=int(est.n_leaves_),
                chosen=False)


def certify_law(model, X, U, sample_weight=None, *, time_limit=120.0, max_thresholds=32,
                all_thresholds=True):
    """Refit a law's trees by the exact search on the labels they were fitted on.

    Parameters
    ----------
    model : SymbolicTreeRegressor or ChannelTrees
        The fitted law (axis-aligned splits: the exact search takes no oblique split).
    X : array-like of shape (n_samples, n_law_inputs)
        The law's training inputs (all columns; a :class:`ChannelTrees` tree sees its own).
    U : array-like of shape (n_samples,) or (n_samples, n_outputs)
        The training labels.
    sample_weight : array-like of shape (n_samples,), default=None
        The training weights the law was fitted with.
    time_limit : float, default=120.0
        Wall-clock seconds per tree, shared by its fits: the fit over ``max_thresholds`` gets
        all of it, the fit over all thresholds what is left.
    max_thresholds : int or None, default=32
        Candidate thresholds per feature and node of the first fit (``None``: all thresholds,
        then no second fit).
    all_thresholds : bool, default=True
        After a proven first fit over thinned candidates, fit over all thresholds with the
        budget left (at least one second).

    Returns
    -------
    certified : SymbolicTreeRegressor or ChannelTrees
        The law with each tree replaced by its refit: the fit over all thresholds where it is
        proven, else the first fit, proven or not. An unproven fit whose objective is above the
        law's tree's keeps the law's tree (the better incumbent; its row says so).
    rows : list of dict
        One per exact fit: ``tree`` (index), ``max_thresholds``, ``scope``
        (``optimality_scope_``), ``proven``, ``gap`` (``mip_gap_``), ``bound``, ``objective``,
        ``law_objective`` (the law's tree's ``objective_``, same labels), ``relative_to_law``,
        ``status``, ``seconds``, ``leaves`` and ``chosen`` (the fit in ``certified``);
        ``kept_law_tree`` and ``law_gap`` (the law's tree's objective against the fit's bound)
        on the row of a tree kept as the law's.

    Raises
    ------
    TypeError
        If ``model`` is not a symbolic-tree law.
    ValueError
        If a tree has oblique splits, or the labels do not pair with ``X``.

    Examples
    --------
    >>> import numpy as np
    >>> from sktree_symbolic import SymbolicTreeRegressor
    >>> from sktree_symbolic.mpc import certify_law
    >>> X = np.linspace(-1, 1, 40).reshape(-1, 1)
    >>> law = SymbolicTreeRegressor(max_depth=1, basis="linear", method="greedy").fit(X, np.abs(X[:, 0]))
    >>> certified, rows = certify_law(law, X, np.abs(X[:, 0]), time_limit=30)
    >>> [(r["max_thresholds"], r["scope"], r["proven"]) for r in rows]
    [(32, 'candidate thresholds', True), (None, 'all splits', True)]
    """
    from sklearn.base import clone

    from .._estimator import SymbolicTreeRegressor

    trees = _trees(model)
    X = np.asarray(X, dtype=float)
    U = np.asarray(U, dtype=float)
    if U.ndim == 1:
        U = U.reshape(-1, 1)
    if X.ndim != 2 or len(U) != len(X):
        raise ValueError(f"`X` must be 2-D with one row per label; got X of shape {X.shape} and U of "
                         f"shape {U.shape}.")
    budget = float(time_limit)
    if not np.isfinite(budget) or budget <= 0:
        raise ValueError(f"`time_limit` must be a positive number of seconds; got {time_limit!r}.")
    rows, refits = [], []
    for index, (tree, cols, k) in enumerate(trees):
        if np.any(getattr(tree.tree_, "is_oblique", False)):
            raise ValueError(f"tree {index} has oblique splits; the exact search fits axis-aligned splits "
                             "only, so it cannot certify this law.")
        Xk = X if cols is None else X[:, cols]
        y = (U[:, 0] if U.shape[1] == 1 else U) if k is None else U[:, k]
        law_objective = float(tree.objective_)
        t0 = time.perf_counter()
        first, seconds = _exact_fit(tree, Xk, y, sample_weight, max_thresholds, budget)
        fits = [(first, _row(first, seconds, law_objective, index, max_thresholds))]
        left = budget - (time.perf_counter() - t0)
        if all_thresholds and max_thresholds is not None and first.is_optimal_ and left >= _MIN_SECONDS:
            second, seconds = _exact_fit(tree, Xk, y, sample_weight, None, left)
            fits.append((second, _row(second, seconds, law_objective, index, None)))
        est, row = fits[-1] if fits[-1][0].is_optimal_ else fits[0]
        row["chosen"] = True
        if not row["proven"] and row["objective"] > law_objective:
            # the law's tree is the better incumbent (at a short limit the search may stop before
            # its own greedy stage is done); the bound holds for it too
            est, row["kept_law_tree"] = tree, True
            row["law_gap"] = (None if row["bound"] is None else
                              (law_objective - row["bound"]) / abs(law_objective) if law_objective else 0.0)
        refits.append(est)
        rows += [r for _, r in fits]
    if isinstance(model, SymbolicTreeRegressor):
        return refits[0], rows
    certified = clone(model)
    certified.estimators_, certified.features_ = refits, list(model.features_)
    certified.n_features_in_, certified.n_outputs_ = model.n_features_in_, model.n_outputs_
    return certified, rows
