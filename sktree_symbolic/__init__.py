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
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
