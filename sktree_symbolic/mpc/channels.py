"""A multi-output law of single-output estimators, each on its own states (a decoupled plant).

A plant whose inputs drive disjoint groups of states (the quadcopter: ``u0`` drives
``(x0, x3, x6, x7)``, ``u1`` drives ``(x1, x4, x8, x9)``, the thrust ``(x2, x5)``) has an MPC
law whose output ``k`` depends, near the set point, on its own group only. One tree per output on
its group's columns needs far fewer labels per leaf than one tree on every state, and a split
made for one output cannot cost another output its fit.
"""

from __future__ import annotations

import numpy as np
from sklearn.base import BaseEstimator, clone

__all__ = ["ChannelTrees"]


class ChannelTrees(BaseEstimator):
    """One single-output estimator per output, each fitted on its own columns of ``X``.

    Parameters
    ----------
    estimators : list of estimators
        One unfitted single-output estimator per output, in the order of the outputs, e.g.
        :class:`~sktree_symbolic.SymbolicTreeRegressor` with ``clip_bounds`` at that input's
        bounds. Cloned by :meth:`fit`.
    features : list of sequences of int
        ``features[k]``: the columns of ``X`` that output ``k``'s estimator sees.

    Attributes
    ----------
    estimators_ : list of estimators
        The fitted estimators.
    features_ : list of ndarray of int
        The columns of each output.
    n_features_in_, n_outputs_ : int

    Examples
    --------
    >>> import numpy as np
    >>> from sktree_symbolic import SymbolicTreeRegressor
    >>> from sktree_symbolic.mpc import ChannelTrees
    >>> X = np.random.default_rng(0).uniform(-1, 1, (40, 3))
    >>> Y = np.column_stack([2 * X[:, 0], -X[:, 2]])
    >>> tree = SymbolicTreeRegressor(max_depth=0, basis="linear")
    >>> law = ChannelTrees([tree, tree], [[0, 1], [2]]).fit(X, Y)
    >>> np.round(law.predict(X[:2]) - Y[:2], 8).tolist()
    [[0.0, 0.0], [0.0, 0.0]]
    """

    def __init__(self, estimators, features):
        self.estimators = estimators
        self.features = features

    def _check(self, n_features, n_outputs):
        estimators, features = list(self.estimators), list(self.features)
        if len(estimators) != n_outputs or len(features) != n_outputs:
            raise ValueError(f"`estimators` and `features` need one entry per output: y has {n_outputs} "
                             f"outputs, got {len(estimators)} estimators and {len(features)} feature lists.")
        cols = []
        for k, f in enumerate(features):
            f = np.asarray(f)
            if f.ndim != 1 or not f.size or not np.issubdtype(f.dtype, np.integer):
                raise ValueError(f"`features[{k}]` must be a non-empty list of column indices; got "
                                 f"{self.features[k]!r}.")
            if f.min() < 0 or f.max() >= n_features:
                raise ValueError(f"`features[{k}]` = {f.tolist()} holds a column outside X's "
                                 f"{n_features} columns.")
            cols.append(f.astype(int))
        return estimators, cols

    def fit(self, X, y, sample_weight=None):
        """Fit a clone of ``estimators[k]`` on ``X[:, features[k]]`` and ``y[:, k]``.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
        y : array-like of shape (n_samples, n_outputs)
        sample_weight : array-like of shape (n_samples,), default=None
            Passed to every estimator.

        Returns
        -------
        self : ChannelTrees
        """
        X = np.asarray(X, dtype=float)
        y = np.asarray(y, dtype=float)
        if X.ndim != 2:
            raise ValueError(f"X must be 2-D (n_samples, n_features); got shape {X.shape}.")
        y = y.reshape(len(y), -1)
        if len(y) != len(X):
            raise ValueError(f"X has {len(X)} rows and y {len(y)}; they must pair.")
        estimators, cols = self._check(X.shape[1], y.shape[1])
        fitted = []
        for est, f, k in zip(estimators, cols, range(y.shape[1]), strict=True):
            kw = {} if sample_weight is None else {"sample_weight": sample_weight}
            fitted.append(clone(est).fit(X[:, f], y[:, k], **kw))
        self.estimators_, self.features_ = fitted, cols
        self.n_features_in_, self.n_outputs_ = X.shape[1], y.shape[1]
        return self

    def predict(self, X):
        """The outputs, each from its estimator on its columns: shape (n_samples, n_outputs)."""
        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or X.shape[1] != self.n_features_in_:
            raise ValueError(f"X must have shape (n_samples, {self.n_features_in_}); got {X.shape}.")
        return np.column_stack([np.asarray(e.predict(X[:, f]), dtype=float).reshape(len(X))
                                for e, f in zip(self.estimators_, self.features_, strict=True)])

    def as_policy(self, backend="python"):
        """The law ``x -> u`` of the fitted trees (each a :class:`~sktree_symbolic.policy.TreePolicy`
        of ``backend``; its outputs clipped as ``predict`` clips)."""
        return ChannelPolicy(self, backend)

    def to_python(self, function_name="control_law"):
        """Python source of the law: one function per output (``<function_name>_<k>``, each
        ``to_python`` of its tree) and ``function_name(x)`` returning the tuple of outputs."""
        parts, calls = [], []
        for k, (e, f) in enumerate(zip(self.estimators_, self.features_, strict=True)):
            parts.append(e.to_python(function_name=f"{function_name}_{k}"))
            calls.append(f"{function_name}_{k}([" + ", ".join(f"x[{int(i)}]" for i in f) + "])")
        return "\n\n".join(parts) + (f"\n\n\ndef {function_name}(x):\n    return ("
                                    + ", ".join(calls) + ")\n")


class ChannelPolicy:
    """The callable law of a fitted :class:`ChannelTrees`: one TreePolicy per output."""

    def __init__(self, model, backend="python"):
        from ..policy import TreePolicy

        self.policies = [TreePolicy(e, backend=backend) for e in model.estimators_]
        self.features = [f.tolist() for f in model.features_]
        self.backend = backend

    def __call__(self, x):
        x = np.asarray(x, dtype=float)
        return tuple(float(p(x[f])) for p, f in zip(self.policies, self.features, strict=True))

    def __repr__(self):
        return f"ChannelPolicy(backend={self.backend!r}, n_outputs={len(self.policies)})"
