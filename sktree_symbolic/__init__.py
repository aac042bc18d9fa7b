"""sktree-symbolic: interpretable piecewise nonlinear control laws.

Symbolic decision trees, after "Discovering interpretable piecewise nonlinear
model predictive control laws via symbolic decision trees" (Ilias Mitrai): a
decision tree whose every leaf holds a sparse combination of basis functions,
trained to global optimality as a mixed-integer linear program.
"""

import importlib

__version__ = "0.1.0.dev0"

# Public names are imported on first use: scikit-learn, sympy and Pyomo take
# seconds to import, and ``sktree_symbolic.mpc`` (whose joblib workers import
# this package) needs none of them.
_LAZY = {
    "SymbolicTreeRegressor": "._estimator",
    "BoundBindingWarning": "._estimator",
    "UncertifiedBoundsWarning": "._estimator",
    "PaperBasis": ".basis",
    "PolynomialBasis": ".basis",
    "LinearBasis": ".basis",
    "FunctionBasis": ".basis",
    "TreePolicy": ".policy",
    "Exact": ".methods",
    "Greedy": ".methods",
    "MILP": ".methods",
    "ObliqueSplits": ".methods",
}

__all__ = [*_LAZY, "__version__"]


def __getattr__(name):
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name], __name__), name)
        globals()[name] = value
        if name == "SymbolicTreeRegressor":
            _warm_up(value)
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _warm_up(estimator):
    """Load once, where the estimator is imported, what a process's first fit would load.

    Without it the first fit of a process costs seconds more than the next
    (docs/first_fit.md): numba's compiled kernels are loaded from its cache,
    modules are imported on first use (the solvers', sympy's own lazy ones)
    and first calls set up state (sympy's printers, HiGHS's MIP solver). A
    fit of each method on four samples does all of that by the paths a fit
    takes, so nothing a fit needs is left to its first call.

    ``SKTREE_SYMBOLIC_WARM_UP=0`` in the environment skips it (the first fit
    then pays). A warm-up that fails is skipped too: the estimator stays
    importable, and the user's own fit raises the real error with its
    message.
    """
    import os

    if os.environ.get("SKTREE_SYMBOLIC_WARM_UP", "1").strip().lower() in ("0", "false", "no", "off"):
        return
    import warnings

    import numpy as np

    X = np.array([[1.0], [2.0], [3.0], [4.0]])
    y = np.array([0.0, 1.0, 0.0, 1.0])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the tiny fits' warnings are no user's concern
        for method in ("exact", "greedy", "milp"):
            try:
                estimator(max_depth=1, basis="paper", method=method).fit(X, y)
            except Exception:  # noqa: BLE001 - see the docstring
                pass


def __dir__():
    return sorted(set(globals()) | set(__all__))
