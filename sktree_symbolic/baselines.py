"""Baseline regressors beside the symbolic tree, all with scikit-learn's fit/predict.

- :func:`sparse_regression`: the paper's global sparse regression, a
  :class:`~sktree_symbolic.SymbolicTreeRegressor` of depth 0 (one leaf, the
  paper's basis, no penalty), solved to optimality.
- :class:`LinearTreeRegressor`: linear-tree's model tree (a CART-like tree
  with a linear model in every leaf), adapted to run on scikit-learn >= 1.7,
  which removed ``BaseEstimator._validate_data`` that linear-tree 0.3.5 calls.
- :func:`symbolic_regressor`: gplearn's ``SymbolicRegressor`` (genetic
  programming, one global formula, no partition). gplearn 0.4.3 runs on the
  current scikit-learn unchanged, so it needs no adapter.

The third-party baselines need the optional ``baselines`` extra::

    pip install "sktree-symbolic[baselines]"

They are imported lazily, so ``import sktree_symbolic.baselines`` works
without them.

Examples
--------
>>> import numpy as np
>>> from sklearn.linear_model import LinearRegression
>>> from sktree_symbolic.baselines import LinearTreeRegressor
>>> X = np.linspace(0, 1, 40).reshape(-1, 1)
>>> y = np.where(X[:, 0] < 0.5, 2 * X[:, 0], 3 - 4 * X[:, 0])
>>> model = LinearTreeRegressor(LinearRegression(), max_depth=1).fit(X, y)
>>> bool(np.abs(model.predict(X) - y).max() < 1e-4)
True
"""

from __future__ import annotations

import functools

from sklearn.utils.validation import validate_data

from ._estimator import SymbolicTreeRegressor

__all__ = ["sparse_regression", "LinearTreeRegressor", "symbolic_regressor"]  # noqa: F822 (lazy)

_INSTALL_HINT = 'install the optional baselines with `pip install "sktree-symbolic[baselines]"`'


def sparse_regression(**params):
    """The paper's sparse regression: one global expansion in the paper's basis.

    A :class:`~sktree_symbolic.SymbolicTreeRegressor` with ``max_depth=0``
    (a single leaf), ``basis="paper"``, no split or coefficient penalty and
    ``coef_bound=1000``: the coefficients minimise the mean absolute error
    alone, solved to optimality as a linear program.

    Parameters
    ----------
    **params
        Overrides of any of these defaults or other parameters of
        :class:`~sktree_symbolic.SymbolicTreeRegressor`.

    Returns
    -------
    estimator : SymbolicTreeRegressor
        Unfitted.

    Examples
    --------
    >>> from sktree_symbolic.baselines import sparse_regression
    >>> sparse_regression().get_params()["max_depth"]
    0
    """
    defaults = dict(max_depth=0, basis="paper", split_penalty=0.0, coef_penalty=0.0, coef_bound=1000.0)
    defaults.update(params)
    return SymbolicTreeRegressor(**defaults)


def _import_lineartree():
    try:
        import lineartree
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(f"LinearTreeRegressor needs the `linear-tree` package; {_INSTALL_HINT}.") from exc
    return lineartree


def _translate_check_params(params):
    # linear-tree passes `force_all_finite`, renamed `ensure_all_finite` in
    # scikit-learn 1.6 and removed in 1.8.
    params = dict(params)
    if "force_all_finite" in params:
        params["ensure_all_finite"] = params.pop("force_all_finite")
    return params


def _validate_data_compat(self, X="no_validation", y="no_validation", reset=True, **check_params):
    """``BaseEstimator._validate_data`` as scikit-learn < 1.6 had it."""
    return validate_data(self, X, y, reset=reset, **_translate_check_params(check_params))


_ADAPTER_EXAMPLES = """Examples
    --------
    >>> from sklearn.datasets import make_regression
    >>> from sklearn.linear_model import LinearRegression
    >>> from sktree_symbolic.baselines import LinearTreeRegressor
    >>> X, y = make_regression(n_samples=100, n_features=4, n_informative=2, random_state=0,
    ...                        shuffle=False)
    >>> regr = LinearTreeRegressor(base_estimator=LinearRegression()).fit(X, y)
    >>> regr.predict([[0, 0, 0, 0]]).shape
    (1,)
    """


def _adapter_doc(doc):
    """linear-tree's docstring with its examples replaced by ones of the adapter.

    linear-tree's own examples run its unpatched class, which fails on the
    scikit-learn this package supports; the docstring's examples must run.
    """
    doc = doc or ""
    head, marker, _ = doc.partition("Examples\n    --------\n")
    if not marker:
        head = doc.split(">>>", 1)[0]
    return head.rstrip() + "\n\n    " + _ADAPTER_EXAMPLES


def _make_linear_tree_class():
    lineartree = _import_lineartree()
    base = lineartree.LinearTreeRegressor

    class _LinearTreeRegressor(base):
        __doc__ = _adapter_doc(base.__doc__)
        _validate_data = _validate_data_compat

        def __sklearn_tags__(self):
            # linear-tree lists RegressorMixin after BaseEstimator, so on
            # scikit-learn >= 1.6 the chain of `__sklearn_tags__` breaks
            # (RegressorMixin's `super()` reaches `object`); build the tags of
            # a regressor directly.
            from sklearn.utils import InputTags, RegressorTags, Tags, TargetTags

            return Tags(
                estimator_type="regressor",
                target_tags=TargetTags(required=True, single_output=True, multi_output=True),
                regressor_tags=RegressorTags(),
                input_tags=InputTags(),
            )

    _LinearTreeRegressor.__name__ = "LinearTreeRegressor"
    _LinearTreeRegressor.__qualname__ = "LinearTreeRegressor"
    _LinearTreeRegressor.__module__ = __name__
    return _LinearTreeRegressor


@functools.cache
def _linear_tree_class():
    # Cached here, not in a module global: doctest collects the classes among a
    # module's globals, and this one carries linear-tree's docstring, whose examples
    # are linear-tree's own (they run its unpatched class).
    return _make_linear_tree_class()


def __getattr__(name):
    # `LinearTreeRegressor` is built on first access, so that importing this
    # module does not need linear-tree.
    if name == "LinearTreeRegressor":
        cls = _linear_tree_class()
        globals()["LinearTreeRegressor"] = cls
        return cls
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def symbolic_regressor(**params):
    """gplearn's genetic-programming ``SymbolicRegressor``: one global formula.

    gplearn 0.4.3 works on the current scikit-learn as it is; this factory
    only imports it lazily with a clear error and sets defaults suited to a
    one-state control law (a fixed ``random_state``, a parsimony pressure and
    the arithmetic function set).

    Parameters
    ----------
    **params
        Overrides of the defaults or other parameters of
        ``gplearn.genetic.SymbolicRegressor``.

    Returns
    -------
    estimator : gplearn.genetic.SymbolicRegressor
        Unfitted.

    Raises
    ------
    ImportError
        If gplearn is not installed.
    """
    try:
        from gplearn.genetic import SymbolicRegressor
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(f"symbolic_regressor needs the `gplearn` package; {_INSTALL_HINT}.") from exc
    defaults = dict(
        population_size=2000,
        generations=20,
        function_set=("add", "sub", "mul", "div"),
        metric="mean absolute error",
        parsimony_coefficient=0.001,
        p_crossover=0.7,
        p_subtree_mutation=0.1,
        p_hoist_mutation=0.05,
        p_point_mutation=0.1,
        max_samples=1.0,
        random_state=0,
        n_jobs=1,
    )
    defaults.update(params)
    return SymbolicRegressor(**defaults)
