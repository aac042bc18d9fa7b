"""sktree-symbolic: interpretable piecewise nonlinear control laws.

Symbolic decision trees, after "Discovering interpretable piecewise nonlinear
model predictive control laws via symbolic decision trees" (Ilias Mitrai): a
decision tree whose every leaf holds a sparse combination of basis functions,
trained to global optimality as a mixed-integer linear program.
"""

from ._estimator import SymbolicTreeRegressor
from .basis import FunctionBasis, LinearBasis, PaperBasis, PolynomialBasis
from .policy import TreePolicy

__version__ = "0.1.0.dev0"

__all__ = [
    "SymbolicTreeRegressor",
    "PaperBasis",
    "PolynomialBasis",
    "LinearBasis",
    "FunctionBasis",
    "TreePolicy",
    "__version__",
]
