"""Basis functions phi_k for the leaves of a symbolic decision tree.

Every leaf of a :class:`~sktree_symbolic.SymbolicTreeRegressor` predicts
``y = sum_k c_k phi_k(x)``; the basis ``phi_1, ..., phi_K`` (the paper's set
:math:`\\mathcal{K}`) is a scikit-learn transformer that maps ``X`` of shape
``(n_samples, n_features)`` to ``Phi`` of shape ``(n_samples, K)``.

The transformers here also know their functions as sympy expressions
(:meth:`SymbolicBasis.expressions`), which is what the exports (text, LaTeX,
generated Python and C) are built from. Any other scikit-learn transformer
(``SplineTransformer``, ``PolynomialFeatures``, a ``Pipeline``) can serve as a
basis too; it then has names but no expressions.
"""

from __future__ import annotations

import itertools
from numbers import Integral

import numpy as np
import sympy
from sklearn.base import BaseEstimator, TransformerMixin
from sklearn.utils._param_validation import Interval
from sklearn.utils.validation import check_is_fitted, validate_data
from sympy.printing.str import StrPrinter

from ._formula import parse_formula

__all__ = [
    "SymbolicBasis",
    "FunctionBasis",
    "PaperBasis",
    "PolynomialBasis",
    "LinearBasis",
    "make_basis",
    "BASIS_PRESETS",
    "display_name",
]

# The 18 non-constant functions of Table 1 of the paper, in the paper's order,
# written in the single variable ``x``; the constant 1 comes first, once.
_PAPER_FUNCTIONS = (
    "x",
    "x**2",
    "x**3",
    "x**4",
    "x**5",
    "exp(x)",
    "x*exp(x)",
    "x**2*exp(x)",
    "x**3*exp(x)",
    "exp(-x)",
    "x*exp(-x)",
    "x**2*exp(-x)",
    "x**3*exp(-x)",
    "x*exp(1/x)",
    "x**2*exp(1/x)",
    "x**3*exp(1/x)",
    "exp(-1/x)",
    "x*exp(-1/x)",
)

_X = sympy.Symbol("x", real=True)

# The functions a FunctionBasis accepts: each one is evaluated by numpy (or
# scipy.special) in predict and translated by every export (Python's math, C99's
# math.h, sympy, LaTeX, CasADi). Keyed by the name a user writes.
ACCEPTED_FUNCTIONS = {
    "exp": sympy.exp, "log": sympy.log, "sqrt": sympy.sqrt,
    "sin": sympy.sin, "cos": sympy.cos, "tan": sympy.tan,
    "asin": sympy.asin, "acos": sympy.acos, "atan": sympy.atan,
    "sinh": sympy.sinh, "cosh": sympy.cosh, "tanh": sympy.tanh,
    "asinh": sympy.asinh, "acosh": sympy.acosh, "atanh": sympy.atanh,
    "abs": sympy.Abs, "erf": sympy.erf, "erfc": sympy.erfc,
}
"""Functions ``FunctionBasis`` accepts (with ``+ - * / ** %``, numbers, ``pi`` and ``E``).

The strings are read by a parser of that grammar alone (:mod:`sktree_symbolic._formula`):
nothing in them is evaluated as Python."""

class _FormulaPrinter(StrPrinter):
    """sympy's string printer, writing ``Abs`` as ``abs``: a basis function's name is then
    a string :class:`FunctionBasis` accepts (sympy prints every other accepted function
    under its accepted name)."""

    def _print_Abs(self, expr):
        return f"abs({self._print(expr.args[0])})"


_FORMULA_PRINTER = _FormulaPrinter()

# The named constants a formula may use (printed as literals by every export).
_CONSTANTS = {"pi": sympy.pi, "E": sympy.E}
_ARITIES = {"log": (1, 2)}  # log(x, b) is log(x)/log(b), as in sympy

# Evaluation in predict: numpy has no erf/erfc; scipy (a dependency) does.
_NUMPY_MODULES = None


def _numpy_modules():
    global _NUMPY_MODULES
    if _NUMPY_MODULES is None:
        from scipy import special

        _NUMPY_MODULES = [{"erf": special.erf, "erfc": special.erfc}, "numpy"]
    return _NUMPY_MODULES


# Names that would read as something else in a formula: sympy's constants.
_AMBIGUOUS_NAMES = frozenset({"pi", "E", "I", "oo", "nan", "zoo"})


def display_name(name):
    """A feature's name as written in formulas: bracketed unless it is an identifier.

    ``"x-1"`` becomes ``"[x-1]"`` and ``"1"`` becomes ``"[1]"``, so that
    ``0.63*[x-1]`` and ``3*[1]`` cannot be misread as ``0.63*x - 1`` or
    ``3``; a name that itself holds a bracket is quoted (``"'a[0]'"``). The
    sympy symbols of the basis, the text export, sympy, LaTeX and the plots
    all use this name.

    Parameters
    ----------
    name : str
        A feature name.

    Returns
    -------
    name : str
    """
    name = str(name)
    if name.isidentifier() and name not in _AMBIGUOUS_NAMES:
        return name
    if "[" in name or "]" in name:
        return repr(name)
    return f"[{name}]"


def _feature_symbols(names):
    return [sympy.Symbol(display_name(name), real=True) for name in names]


def _parse_function(text):
    """Parse one univariate function of ``x``, evaluating nothing (see :mod:`._formula`)."""
    if not isinstance(text, str):
        raise TypeError(
            f"FunctionBasis: each function must be a string in the variable 'x', "
            f"got {text!r} of type {type(text).__name__}."
        )
    return parse_formula(text, {"x": _X}, ACCEPTED_FUNCTIONS, _CONSTANTS, arities=_ARITIES,
                         owner="FunctionBasis", noun="function", example="x*exp(1/x)")


def _parse_expression(text, symbols, owner):
    """Parse a formula in the named ``symbols`` with the grammar of FunctionBasis."""
    return parse_formula(text, {str(s): s for s in symbols}, ACCEPTED_FUNCTIONS, _CONSTANTS,
                         arities=_ARITIES, owner=owner, noun="expression",
                         example=f"exp(-{symbols[0]})" if symbols else "2*pi")


class SymbolicBasis(TransformerMixin, BaseEstimator):
    """Base class of the bases that know their functions symbolically.

    Subclasses define :meth:`_univariate` (functions of one variable applied to
    every feature) and may set ``_constant`` (a leading constant column once).
    The transform evaluates the sympy expressions through numpy and checks the
    result: a basis value that is not finite raises a ``ValueError`` naming the
    function, the feature and the offending range of inputs.
    """

    _constant = True

    def _univariate(self):
        """Return the univariate functions of ``x`` as sympy expressions."""
        raise NotImplementedError  # pragma: no cover - abstract

    def _multivariate(self, symbols):
        """Return ``(expressions, source)`` in the feature symbols.

        ``source[k]`` is the ``(feature index, univariate expression)`` pair a
        column came from, or ``None`` for columns that mix features or are
        constant; it is what the domain error messages report.
        """
        exprs, source = [], []
        if self._constant:
            exprs.append(sympy.Integer(1))
            source.append(None)
        univariate = self._univariate()
        for j, sym in enumerate(symbols):
            for g in univariate:
                exprs.append(g.subs(_X, sym))
                source.append((j, g))
        return exprs, source

    def fit(self, X, y=None):
        """Record the number and names of the input features.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            Training data.
        y : None
            Ignored.

        Returns
        -------
        self : object
            The fitted basis.
        """
        self._validate_params()
        validate_data(self, X, dtype=np.float64, ensure_all_finite=True)
        names = getattr(self, "feature_names_in_", None)
        if names is None:
            names = [f"x{j}" for j in range(self.n_features_in_)]
        self._symbols = _feature_symbols(names)
        self._exprs, self._source = self._multivariate(self._symbols)
        self.n_output_features_ = len(self._exprs)
        return self

    @property
    def _funcs(self):
        # Compiled lazily and never pickled: lambdify's functions live in no
        # module, so a pickled basis rebuilds them from the expressions.
        funcs = self.__dict__.get("_compiled")
        if funcs is None:
            # lambdify pastes a string into the code it runs: only expressions go in.
            bad = [e for e in self._exprs if not isinstance(e, sympy.Expr)]
            if bad:
                raise TypeError(
                    f"{type(self).__name__}: the fitted basis holds {bad[0]!r} of type "
                    f"{type(bad[0]).__name__} where a sympy expression belongs (was it altered "
                    "after fit?); fit the basis again."
                )
            funcs = [sympy.lambdify([self._symbols], e, modules=_numpy_modules()) for e in self._exprs]
            self.__dict__["_compiled"] = funcs
        return funcs

    def __getstate__(self):
        state = super().__getstate__()
        state.pop("_compiled", None)
        return state

    def expressions(self, symbols=None):
        """The basis functions as sympy expressions.

        Parameters
        ----------
        symbols : list of sympy.Symbol, optional
            One symbol per input feature. Default: symbols named after the
            feature names seen in ``fit`` (``x0``, ``x1``, ... for arrays).

        Returns
        -------
        expressions : list of sympy.Expr
            One expression per output column, in column order.
        """
        check_is_fitted(self, "n_output_features_")
        if symbols is None:
            return list(self._exprs)
        if len(symbols) != self.n_features_in_:
            raise ValueError(
                f"expressions: got {len(symbols)} symbols for a basis fitted on "
                f"{self.n_features_in_} features; pass one symbol per feature."
            )
        return [e.subs(dict(zip(self._symbols, symbols, strict=True)), simultaneous=True)
                for e in self._exprs]

    def transform(self, X):
        """Evaluate every basis function on every sample.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            Input data.

        Returns
        -------
        Phi : ndarray of shape (n_samples, ``n_output_features_``)
            ``Phi[i, k] = phi_k(X[i])``.

        Raises
        ------
        ValueError
            If a basis function cannot be evaluated on ``X`` (outside its
            domain, overflow, or a non-finite value); the message names the
            function, the feature and the offending range.
        """
        check_is_fitted(self, "n_output_features_")
        X = validate_data(self, X, dtype=np.float64, reset=False, ensure_all_finite=True)
        return self.evaluate(X)

    def evaluate(self, X, columns=None):
        """Evaluate some basis functions on validated inputs, without re-validation.

        The fast path of ``predict``: a tree's law only needs the columns that
        carry a nonzero coefficient in some leaf.

        Parameters
        ----------
        X : ndarray of shape (n_samples, n_features), float64, finite
            Inputs, already validated.
        columns : array-like of int, optional
            Columns to evaluate (default: all).

        Returns
        -------
        Phi : ndarray of shape (n_samples, len(columns)), Fortran-ordered
            ``Phi[i, j] = phi_{columns[j]}(X[i])``.
        """
        self._check_domain(X)
        columns = range(self.n_output_features_) if columns is None else list(columns)
        n = X.shape[0]
        # Column-major: each function writes one contiguous column.
        Phi = np.empty((n, len(columns)), dtype=np.float64, order="F")
        cols = X.T
        funcs = self._funcs
        with np.errstate(all="ignore"):
            for j, k in enumerate(columns):
                Phi[:, j] = funcs[k](cols)
        bad = ~np.isfinite(Phi)
        if bad.any():
            j = int(np.flatnonzero(bad.any(axis=0))[0])
            self._raise_not_finite(X, columns[j], bad[:, j])
        return Phi

    def _check_domain(self, X):
        """Raise for inputs outside the basis's stated domain (none by default).

        Undefined values (``1/x`` at 0, ``log`` of a negative number) already
        show up as non-finite values in :meth:`transform`.
        """

    def _feature_name(self, j):
        return str(self._symbols[j])

    def _raise_not_finite(self, X, k, rows):
        name = self.get_feature_names_out()[k]
        src = self._source[k]
        if src is None:
            where = "the input features"
            vals = X[rows]
        else:
            j = src[0]
            where = f"feature {self._feature_name(j)!r}"
            vals = X[rows, j]
        raise ValueError(
            f"{type(self).__name__}: basis function {name!r} is not finite "
            f"(overflow or outside its domain) for {rows.sum()} sample(s) of {where} "
            f"with values in [{np.min(vals):.6g}, {np.max(vals):.6g}]. "
            "Rescale the feature or drop that function from the basis."
        )

    def get_feature_names_out(self, input_features=None):
        """Names of the basis functions, as written in the expressions.

        Parameters
        ----------
        input_features : array-like of str, optional
            Feature names to use instead of those seen in ``fit``.

        Returns
        -------
        names : ndarray of str
        """
        check_is_fitted(self, "n_output_features_")
        exprs = self._exprs
        if input_features is not None:
            if len(input_features) != self.n_features_in_:
                raise ValueError(
                    f"input_features has {len(input_features)} names, expected "
                    f"{self.n_features_in_}."
                )
            exprs = self.expressions(_feature_symbols(input_features))
        return np.asarray([_FORMULA_PRINTER.doprint(e) for e in exprs], dtype=object)

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.requires_fit = True
        return tags


class FunctionBasis(SymbolicBasis):
    """Basis from user-written univariate functions, applied to every feature.

    Each function is written in the variable ``x`` in Python syntax
    (``"x*exp(1/x)"``, ``"sin(x)"``, ``"log(1 + x**2)"``), read into a sympy
    expression by a parser of that grammar alone, which evaluates nothing
    (a string is never run as Python), then evaluated through numpy. A
    function is made of numbers (``2``, ``0.5``, ``1e-3``), ``x``, the
    constants ``pi`` and ``E``, parentheses, the operators ``+ - * / ** %``
    (``^`` is read as ``**``, as sympy does) with Python's precedence, and
    calls of the accepted functions (``log(x, b)`` is the logarithm to base
    ``b``). Anything else (another name, a string, ``.``, ``[``, a keyword)
    raises a ``ValueError`` in ``fit`` naming it. The accepted functions are those of
    ``sktree_symbolic.basis.ACCEPTED_FUNCTIONS`` (``exp``, ``log``, ``sqrt``, the trigonometric
    and hyperbolic functions and their inverses, ``abs``, ``erf``, ``erfc``),
    the operators ``+ - * / ** %`` (``%`` is the floored modulo of Python and
    numpy) and the constants ``pi`` and ``E``: every one of them works in
    ``predict`` and in every export (Python, C, sympy, LaTeX, CasADi). Any
    other function raises a ``ValueError`` in ``fit`` that lists them.

    For several features every function is applied to every feature; the
    constant column is included once.

    Parameters
    ----------
    functions : list of str
        The univariate functions of ``x``.
    include_constant : bool, default=True
        Whether to add the constant function 1 as the first column.

    Attributes
    ----------
    n_features_in_ : int
        Number of input features.
    feature_names_in_ : ndarray of str
        Input feature names, when ``X`` had string column names.
    n_output_features_ : int
        Number of basis functions ``K``.

    Examples
    --------
    >>> import numpy as np
    >>> from sktree_symbolic import FunctionBasis
    >>> basis = FunctionBasis(["x", "sin(x)"]).fit(np.zeros((1, 1)))
    >>> basis.get_feature_names_out().tolist()
    ['1', 'x0', 'sin(x0)']
    """

    _parameter_constraints = {"functions": [list, tuple], "include_constant": ["boolean"]}

    def __init__(self, functions=("x",), include_constant=True):
        self.functions = functions
        self.include_constant = include_constant

    @property
    def _constant(self):
        return self.include_constant

    def _univariate(self):
        if len(self.functions) == 0 and not self.include_constant:
            raise ValueError(
                "FunctionBasis: no functions given and include_constant=False; "
                "the basis would be empty."
            )
        return [_parse_function(f) for f in self.functions]


class PaperBasis(SymbolicBasis):
    """The 19 basis functions of Table 1 of the paper.

    From "Discovering interpretable piecewise nonlinear model predictive
    control laws via symbolic decision trees" (Ilias Mitrai): the constant 1,
    ``x, x^2, ..., x^5``, ``x^j e^x`` and ``x^j e^{-x}`` for ``j = 0..3``,
    ``x^j e^{1/x}`` for ``j = 1..3``, and ``e^{-1/x}``, ``x e^{-1/x}``.
    For several features the constant comes once and the other 18 functions
    are applied to every feature (``1 + 18 * n_features`` columns).

    The functions with ``1/x`` are defined for ``x > 0`` only, and
    ``exp(1/x)`` overflows for ``x`` below about 1/709: ``transform`` raises a
    ``ValueError`` naming the function, feature and range in either case.

    Attributes
    ----------
    n_features_in_ : int
        Number of input features.
    n_output_features_ : int
        ``1 + 18 * n_features_in_``.

    Examples
    --------
    >>> import numpy as np
    >>> from sktree_symbolic import PaperBasis
    >>> PaperBasis().fit(np.ones((1, 1))).n_output_features_
    19
    """

    _parameter_constraints: dict = {}

    def _univariate(self):
        return [_parse_function(f) for f in _PAPER_FUNCTIONS]

    def _check_domain(self, X):
        # exp(-1/x) and friends are finite for x < 0, but the paper's basis is
        # meant for x > 0 and changes character at 0: refuse rather than guess.
        bad = X <= 0
        if bad.any():
            j = int(np.flatnonzero(bad.any(axis=0))[0])
            vals = X[bad[:, j], j]
            name = self._feature_name(j)
            raise ValueError(
                f"PaperBasis: basis function '{name}*exp(1/{name})' (and the other 1/x terms) "
                f"needs feature {name!r} > 0; got {vals.size} value(s) in "
                f"[{vals.min():.6g}, {vals.max():.6g}]. Shift or rescale that feature "
                "to be positive, or choose a basis defined on all reals "
                "(e.g. basis='polynomial')."
            )


class PolynomialBasis(SymbolicBasis):
    """All monomials of the features up to a total degree.

    ``degree=2`` on two features gives ``1, x0, x1, x0**2, x0*x1, x1**2``.
    Defined for every real input, so it is the estimator's default basis.

    Parameters
    ----------
    degree : int, default=2
        Largest total degree of a monomial.
    interaction : bool, default=True
        Whether to include products of different features. ``False`` keeps
        the pure powers ``x_j**d`` only (``1 + degree * n_features`` columns).
    include_constant : bool, default=True
        Whether to include the constant 1.

    Attributes
    ----------
    n_features_in_ : int
        Number of input features.
    n_output_features_ : int
        Number of monomials.

    Examples
    --------
    >>> import numpy as np
    >>> from sktree_symbolic import PolynomialBasis
    >>> PolynomialBasis(degree=2).fit(np.zeros((1, 2))).get_feature_names_out().tolist()
    ['1', 'x0', 'x1', 'x0**2', 'x0*x1', 'x1**2']
    """

    _parameter_constraints = {
        "degree": [Interval(Integral, 0, None, closed="left")],
        "interaction": ["boolean"],
        "include_constant": ["boolean"],
    }

    def __init__(self, degree=2, interaction=True, include_constant=True):
        self.degree = degree
        self.interaction = interaction
        self.include_constant = include_constant

    def _multivariate(self, symbols):
        exprs = []
        if self.include_constant:
            exprs.append(sympy.Integer(1))
        for d in range(1, self.degree + 1):
            if self.interaction:
                for combo in itertools.combinations_with_replacement(symbols, d):
                    exprs.append(sympy.Mul(*combo))
            else:
                exprs.extend(s**d for s in symbols)
        if not exprs:
            raise ValueError(
                "PolynomialBasis: degree=0 with include_constant=False gives an "
                "empty basis; raise the degree or include the constant."
            )
        return exprs, [None] * len(exprs)


class LinearBasis(PolynomialBasis):
    """The affine basis ``1, x0, x1, ...``: a linear model in every leaf.

    This is the leaf model of a linear model tree (as in the ``linear-tree``
    package), but fitted to the optimal partition.

    Attributes
    ----------
    n_features_in_ : int
        Number of input features.
    n_output_features_ : int
        ``1 + n_features_in_``.
    """

    _parameter_constraints: dict = {}

    def __init__(self):
        super().__init__(degree=1, interaction=False, include_constant=True)

    def get_params(self, deep=True):
        return {}


BASIS_PRESETS = {
    "polynomial": lambda: PolynomialBasis(degree=2),
    "cubic": lambda: PolynomialBasis(degree=3),
    "linear": LinearBasis,
    "constant": lambda: PolynomialBasis(degree=0),
    "paper": PaperBasis,
}
"""Names accepted by ``SymbolicTreeRegressor(basis=...)``, with what they build."""


def make_basis(basis):
    """Resolve a ``basis`` argument into an unfitted transformer.

    Parameters
    ----------
    basis : str or transformer
        A key of :data:`BASIS_PRESETS` or a scikit-learn transformer (cloned).

    Returns
    -------
    transformer : estimator with ``fit`` and ``transform``
    """
    from sklearn.base import clone

    if isinstance(basis, str):
        try:
            return BASIS_PRESETS[basis]()
        except KeyError:
            raise ValueError(
                f"basis={basis!r} is not a known preset; use one of "
                f"{sorted(BASIS_PRESETS)} or pass a scikit-learn transformer."
            ) from None
    return clone(basis)
