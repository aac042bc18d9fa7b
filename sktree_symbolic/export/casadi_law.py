"""The law as a CasADi function: nested ``if_else`` over the leaves' expressions.

Built by the same walker as the other exports
(:func:`sktree_symbolic._tree.walk`): a branching node becomes
``if_else(a'x >= b, right, left)`` and a leaf the sum of its basis terms, each
basis function translated from its sympy expression to CasADi's symbolic
operations, so the function is differentiable inside each leaf and can be
used in a CasADi simulation, an integrator or as an NMPC's initial guess.
"""

from __future__ import annotations

import re

import sympy
from sklearn.utils.validation import check_is_fitted

from .._tree import goes_right, linear_form, walk
from .codegen import _code_symbols
from .text import _basis_expressions, _clip_bounds, _clip_sides

__all__ = ["to_casadi"]


def _import_casadi():
    try:
        import casadi
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "to_casadi needs CasADi: pip install casadi (or pip install sktree-symbolic[mpc])."
        ) from exc
    return casadi


def _casadi_functions(ca):
    """Every function a basis may use (see ``basis.ACCEPTED_FUNCTIONS``), in CasADi."""
    return {
        sympy.exp: ca.exp, sympy.log: ca.log,
        sympy.sin: ca.sin, sympy.cos: ca.cos, sympy.tan: ca.tan,
        sympy.asin: ca.asin, sympy.acos: ca.acos, sympy.atan: ca.atan,
        sympy.sinh: ca.sinh, sympy.cosh: ca.cosh, sympy.tanh: ca.tanh,
        sympy.asinh: ca.asinh, sympy.acosh: ca.acosh, sympy.atanh: ca.atanh,
        sympy.Abs: ca.fabs, sympy.erf: ca.erf,
        # CasADi has no erfc; 1 - erf loses relative accuracy only where erfc < ~1e-4.
        sympy.erfc: lambda a: 1 - ca.erf(a),
    }


class _Translator:
    """sympy expression -> CasADi expression, with shared subexpressions translated once."""

    def __init__(self, ca, env):
        self.ca = ca
        self.functions = _casadi_functions(ca)
        self.cache = dict(env)

    def __call__(self, expr):
        hit = self.cache.get(expr)
        if hit is None:
            hit = self.cache[expr] = self._translate(expr)
        return hit

    def _translate(self, expr):
        ca = self.ca
        if expr.is_number and not expr.free_symbols:
            return float(expr)  # numbers, pi, E, log(2)
        if expr.is_Add:
            args = [self(a) for a in expr.args]
            out = args[0]
            for a in args[1:]:
                out = out + a
            return out
        if expr.is_Mul:
            args = [self(a) for a in expr.args]
            out = args[0]
            for a in args[1:]:
                out = out * a
            return out
        if expr.is_Pow:
            base, exp = self(expr.base), expr.exp
            if exp == sympy.S.Half:
                return ca.sqrt(base)
            if exp == -sympy.S.Half:
                return 1 / ca.sqrt(base)
            if exp == -1:
                return 1 / base
            if exp.is_Integer:
                return ca.constpow(base, int(exp))
            return ca.power(base, self(exp))
        if isinstance(expr, sympy.Mod):
            # numpy's and Python's floored modulo: the result has the sign of b
            a, b = (self(arg) for arg in expr.args)
            m = ca.fmod(a, b)
            wrong_sign = ca.logic_and(m != 0, (b < 0) != (m < 0))
            return ca.if_else(wrong_sign, m + b, m)
        fn = self.functions.get(type(expr))
        if fn is None:
            raise ValueError(
                f"to_casadi: the basis uses {type(expr).__name__}, which has no CasADi "
                "translation; use the functions of sktree_symbolic.basis.ACCEPTED_FUNCTIONS."
            )
        return fn(*(self(a) for a in expr.args))


def to_casadi(model, function_name="control_law"):
    """The law as a ``casadi.Function`` ``u = f(x)`` equal to ``predict``.

    The splits become nested ``casadi.if_else`` following the routing rule
    exactly (right when ``x[f] >= threshold``); each leaf is the sum of its
    basis terms in CasADi's symbolic operations (``SX``), so the function is
    differentiable inside each leaf (its jacobian there is the leaf's
    expression's) and can be embedded in CasADi integrators, simulations and
    optimisation problems, e.g. as the initial guess of an NMPC. NaN in any
    input gives NaN in every output, as the generated code does; inputs
    outside the training range are extrapolated. A model with output
    clipping (``clip_bounds_`` not ``None``) gives ``clip(tree(x), lower,
    upper)`` as ``predict`` does: ``if_else(u < lo, lo, if_else(u > hi, hi,
    u))`` on the finite sides only (``fmin`` / ``fmax`` would turn a NaN
    into the bound); its jacobian is 0 where an output is clipped.

    Parameters
    ----------
    model : SymbolicTreeRegressor
        A fitted estimator whose basis has sympy expressions.
    function_name : str, default="control_law"
        Name of the CasADi function: letters, digits and single underscores,
        starting with a letter (CasADi's rule).

    Returns
    -------
    function : casadi.Function
        One input ``x`` (``n_features_in_`` values) and one output ``u``
        (``n_outputs_`` values): ``function(x)`` returns a ``casadi.DM``;
        ``function.map(n)`` evaluates ``n`` states at once (as columns).

    Raises
    ------
    ImportError
        If CasADi is not installed.
    ValueError
        If the basis has no sympy expressions or ``function_name`` is not an
        identifier.

    Examples
    --------
    >>> import numpy as np
    >>> from sktree_symbolic import SymbolicTreeRegressor
    >>> from sktree_symbolic.export import to_casadi
    >>> X = np.linspace(0, 2, 12).reshape(-1, 1)
    >>> y = np.where(X[:, 0] < 1, 2 * X[:, 0], 3.0)
    >>> model = SymbolicTreeRegressor(max_depth=1, basis="linear", coef_penalty=0).fit(X, y)
    >>> f = to_casadi(model)
    >>> float(f(0.25)), float(f(1.5))
    (0.5, 3.0)
    """
    check_is_fitted(model, "tree_")
    # CasADi's own rule for function names
    if not isinstance(function_name, str) or function_name in ("null", "jac", "hess") \
            or re.fullmatch(r"[A-Za-z](_?[A-Za-z0-9])*_?", function_name) is None:
        raise ValueError(
            f"function_name={function_name!r} is not usable as a CasADi function name; use "
            "letters, digits and single underscores, starting with a letter (and not 'null', "
            "'jac' or 'hess')."
        )
    syms = _code_symbols(model.n_features_in_)
    exprs = _basis_expressions(model, syms, "to_casadi")
    ca = _import_casadi()
    tree = model.tree_
    n_features = model.n_features_in_
    x = ca.SX.sym("x", n_features)
    xs = [x[j] for j in range(n_features)]
    translate = _Translator(ca, dict(zip(syms, xs, strict=True)))
    coef3 = tree.coef3

    def on_leaf(node, path):
        outputs = []
        for row in coef3[node]:
            # the basis's order, each term c*phi_k, as predict sums them
            acc = ca.SX(0.0)
            for k, c in enumerate(row):
                if c != 0:
                    acc = acc + float(c) * translate(exprs[k])
            outputs.append(acc)
        return outputs

    def on_split(cond, left, right, path):
        # the one summation order (linear_form), so that CasADi routes states on a
        # hyperplane as predict does
        test = goes_right(linear_form(cond.terms(), xs.__getitem__), cond.threshold)
        return [ca.if_else(test, r, le) for le, r in zip(left, right, strict=True)]

    outputs = walk(tree, on_leaf, on_split)
    bounds = _clip_bounds(model)
    if bounds is not None:
        # np.clip on the finite sides. if_else keeps a NaN value NaN (every comparison
        # with NaN is false), where fmin/fmax would return the bound.
        for o, (lo, hi) in enumerate(bounds):
            lo, hi = _clip_sides(lo, hi)
            if hi is not None:
                outputs[o] = ca.if_else(outputs[o] > hi, hi, outputs[o])
            if lo is not None:
                outputs[o] = ca.if_else(outputs[o] < lo, lo, outputs[o])
    # x <= inf fails for NaN only (CasADi simplifies x != x to 0)
    inf = float("inf")
    any_nan = ca.logic_not(xs[0] <= inf)
    for xj in xs[1:]:
        any_nan = ca.logic_or(any_nan, ca.logic_not(xj <= inf))
    u = ca.vertcat(*(ca.if_else(any_nan, float("nan"), o) for o in outputs))
    return ca.Function(function_name, [x], [u], ["x"], ["u"])
