"""Read and deploy a fitted symbolic tree: text, sympy, LaTeX, generated Python and C.

Every view here is built from the fitted arrays ``model.tree_`` and the basis
functions' sympy expressions (:meth:`~sktree_symbolic.basis.SymbolicBasis.expressions`):

- :func:`export_text`: the splits and leaf formulas as indented text (works
  for any basis: it uses the basis's names);
- :func:`leaf_expressions`, :func:`to_sympy`: each leaf's expression, and the
  whole law as a :class:`sympy.Piecewise`, in symbols named after the
  features;
- :func:`to_latex`: LaTeX of one leaf or of the whole law;
- :func:`to_python` / :func:`compile_python`: the source of one
  dependency-free Python function (standard library ``math`` only) and the
  callable it defines;
- :func:`to_c` / :func:`compile_c`: a self-contained C99 function, its
  header and a batch entry point (``double`` or ``float``, no allocation,
  libm only), and a helper that builds it with the system's C compiler and
  loads it through :mod:`ctypes`.

Zero coefficients vanish from every view. The generated code follows the
routing rule of :func:`sktree_symbolic._tree.goes_right` exactly (right when
``x[feature] >= threshold``) and returns NaN when any input is NaN, so that a
missing measurement never selects a leaf silently. Inputs outside the
training data's range are *not* clipped: they fall into the outermost leaves,
whose expressions are then extrapolated (where a basis function is undefined,
e.g. ``exp(1/x)`` at ``x = 0``, the generated Python raises the ``math``
module's error and the C code returns ``inf`` or ``nan``).
"""

from __future__ import annotations

import ctypes
import keyword
import linecache
import os
import re
import shutil
import subprocess
import sys
import tempfile
import weakref
from dataclasses import dataclass

import numpy as np
import sympy
from sklearn.utils.validation import check_is_fitted

__all__ = [
    "export_text",
    "leaf_expression_text",
    "leaf_expressions",
    "to_sympy",
    "to_latex",
    "to_python",
    "compile_python",
    "to_c",
    "CCode",
    "compile_c",
    "CompiledC",
    "find_c_compiler",
]

_TREE_LEAF = -1


# ---------------------------------------------------------------- helpers
def _fmt(value, precision):
    return f"{value:.{precision}g}"


def _check_precision(precision, allow_none):
    if precision is None and allow_none:
        return None
    if isinstance(precision, bool) or not isinstance(precision, (int, np.integer)) or precision < 1:
        what = "a positive int or None" if allow_none else "a positive int"
        raise ValueError(f"precision must be {what} (significant digits); got {precision!r}.")
    return int(precision)


def _feature_names(model):
    names = getattr(model, "feature_names_in_", None)
    if names is None:
        return [f"x{j}" for j in range(model.n_features_in_)]
    return [str(n) for n in names]


def _feature_symbols(model, symbols=None):
    """One real sympy symbol per feature, named after the feature names."""
    if symbols is None:
        return [sympy.Symbol(name, real=True) for name in _feature_names(model)]
    symbols = list(symbols)
    if len(symbols) != model.n_features_in_:
        raise ValueError(
            f"symbols: got {len(symbols)} symbols for a model fitted on "
            f"{model.n_features_in_} features; pass one sympy symbol per feature."
        )
    return symbols


def _basis_expressions(model, symbols, what):
    """The basis functions in ``symbols``; a clear error for a basis without them."""
    basis = model.basis_
    if not callable(getattr(basis, "expressions", None)):
        raise ValueError(
            f"{what} needs the basis functions as sympy expressions, but the fitted basis "
            f"{type(basis).__name__} has none (it only has names, e.g. "
            f"{list(model.basis_names_[:3])}). Fit the model with a basis that knows its "
            "formulas (basis='polynomial', 'linear', 'cubic', 'paper', or a PolynomialBasis "
            "or FunctionBasis) to export it; export_text, plot_tree and "
            "TreePolicy(model, backend='numpy') work with any basis."
        )
    exprs = list(basis.expressions(symbols))
    if len(exprs) != model.tree_.coef3.shape[2]:
        raise ValueError(
            f"The basis {type(basis).__name__} gives {len(exprs)} expressions but the tree "
            f"has {model.tree_.coef3.shape[2]} coefficients per leaf; was the basis refitted "
            "after the model?"
        )
    return exprs


def _number(value, precision):
    """``value`` as a sympy number: the exact double, or rounded to ``precision`` digits.

    Rounded values that are whole numbers become Integers so that LaTeX shows
    ``2 x`` rather than ``2.0 x`` (and a coefficient of 1 disappears).
    """
    value = float(value)
    if precision is None:
        return sympy.Float(value)
    text = _fmt(value, precision)
    rounded = float(text)
    if rounded.is_integer() and abs(rounded) < 1e15:
        return sympy.Integer(int(rounded))
    return sympy.Float(text, precision)


def _leaf_ids(tree):
    return [int(n) for n in np.flatnonzero(tree.is_leaf)]


def _paths(tree):
    """``{leaf: [(feature, threshold, goes_right), ...]}`` from the root down."""
    paths = {}

    def visit(node, path):
        if tree.children_left[node] == _TREE_LEAF:
            paths[node] = path
            return
        f, t = int(tree.feature[node]), float(tree.threshold[node])
        visit(int(tree.children_left[node]), path + [(f, t, False)])
        visit(int(tree.children_right[node]), path + [(f, t, True)])

    visit(0, [])
    return paths


def _relational(symbol, threshold, right, precision):
    t = _number(threshold, precision)
    # The routing rule: right when x >= threshold, left when x < threshold.
    return sympy.GreaterThan(symbol, t) if right else sympy.StrictLessThan(symbol, t)


def _linear_combination(coef, exprs, precision):
    terms = [_number(c, precision) * e for c, e in zip(coef, exprs, strict=True) if c != 0]
    return sympy.Add(*terms) if terms else sympy.Integer(0)


# ---------------------------------------------------------------- text
def leaf_expression_text(coef, basis_names, precision=4):
    """``c1*phi1 + c2*phi2 ...`` with zero terms left out ("0" if all are)."""
    terms = []
    for c, name in zip(coef, basis_names, strict=True):
        if c == 0:
            continue
        mag = _fmt(abs(c), precision)
        # A unit coefficient is not written: "3 - x0", not "3 - 1*x0".
        term = mag if name == "1" else (name if mag == "1" else f"{mag}*{name}")
        terms.append(("- " if c < 0 else "+ ") + term)
    if not terms:
        return "0"
    text = " ".join(terms)
    return text[2:] if text.startswith("+ ") else "-" + text[2:]


def export_text(model, precision=4):
    """The splits and each leaf's expression of a fitted tree, as indented text.

    Works for any basis: the terms are written with the basis's names
    (``basis_names_``). Zero coefficients are left out.

    Parameters
    ----------
    model : SymbolicTreeRegressor
        A fitted estimator.
    precision : int, default=4
        Significant digits of thresholds and coefficients.

    Returns
    -------
    text : str
        One line per branch (``|--- x0 <  0.64``) and per leaf and output
        (``|--- y = 6.241 + 73.19*x0**3*exp(x0) ...``).

    Examples
    --------
    >>> import numpy as np
    >>> from sktree_symbolic import SymbolicTreeRegressor
    >>> X = np.linspace(0, 2, 12).reshape(-1, 1)
    >>> y = np.where(X[:, 0] < 1, 2 * X[:, 0], 3.0)
    >>> model = SymbolicTreeRegressor(max_depth=1, basis="linear", coef_penalty=0).fit(X, y)
    >>> print(model.export_text(precision=3))
    |--- x0 <  1
    |   |--- y = 2*x0  (samples: 6)
    |--- x0 >= 1
    |   |--- y = 3  (samples: 6)
    <BLANKLINE>
    """
    check_is_fitted(model, "tree_")
    precision = _check_precision(precision, allow_none=False)
    tree = model.tree_
    features = _feature_names(model)
    names = list(model.basis_names_)
    coef3 = tree.coef3
    lines = []

    def visit(node, depth):
        indent = "|   " * depth + "|--- "
        if tree.children_left[node] == _TREE_LEAF:
            for o in range(tree.n_outputs):
                target = "y" if tree.n_outputs == 1 else f"y{o}"
                expr = leaf_expression_text(coef3[node, o], names, precision)
                lines.append(f"{indent}{target} = {expr}  (samples: {tree.n_node_samples[node]})")
            return
        name = features[tree.feature[node]]
        thr = _fmt(tree.threshold[node], precision)
        lines.append(f"{indent}{name} <  {thr}")
        visit(tree.children_left[node], depth + 1)
        lines.append(f"{indent}{name} >= {thr}")
        visit(tree.children_right[node], depth + 1)

    visit(0, 0)
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------- sympy
def leaf_expressions(model, precision=None, symbols=None):
    """Each leaf's expression as a sympy expression in the feature symbols.

    Parameters
    ----------
    model : SymbolicTreeRegressor
        A fitted estimator whose basis has sympy expressions.
    precision : int or None, default=None
        ``None`` keeps every coefficient's exact double value; an int rounds
        the coefficients to that many significant digits (for display).
    symbols : list of sympy.Symbol, optional
        One symbol per feature. Default: real symbols named after the
        feature names (``x0``, ``x1``, ... for arrays).

    Returns
    -------
    expressions : dict
        ``{leaf id in tree_: expression}``, leaves in left-to-right order. The
        expression is a sympy ``Expr`` for one output and a column
        ``sympy.Matrix`` of ``n_outputs_`` expressions for several. Zero
        coefficients are left out.

    Raises
    ------
    ValueError
        If the basis has no sympy expressions (e.g. a ``SplineTransformer``).
    """
    check_is_fitted(model, "tree_")
    precision = _check_precision(precision, allow_none=True)
    tree = model.tree_
    exprs = _basis_expressions(model, _feature_symbols(model, symbols), "leaf_expressions")
    out = {}
    for leaf in _leaf_ids(tree):
        per_output = [_linear_combination(c, exprs, precision) for c in tree.coef3[leaf]]
        out[leaf] = per_output[0] if tree.n_outputs == 1 else sympy.Matrix(per_output)
    return out


def _leaf_conditions(model, symbols, precision):
    syms = _feature_symbols(model, symbols)
    return {
        leaf: [_relational(syms[f], t, right, precision) for f, t, right in path]
        for leaf, path in _paths(model.tree_).items()
    }


def to_sympy(model, precision=None, symbols=None):
    """The whole control law as a ``sympy.Piecewise`` in the feature symbols.

    Every leaf contributes one piece whose condition is the conjunction of
    the splits on its path (``x_f < b`` to the left, ``x_f >= b`` to the
    right), so the pieces do not depend on their order and no piece covers a
    NaN input (``lambdify`` then returns ``nan``, as the generated code does).

    Parameters
    ----------
    model : SymbolicTreeRegressor
        A fitted estimator whose basis has sympy expressions.
    precision : int or None, default=None
        ``None`` keeps the exact double values of coefficients and
        thresholds; an int rounds them to that many significant digits.
    symbols : list of sympy.Symbol, optional
        One symbol per feature; default: real symbols named after the
        features.

    Returns
    -------
    law : sympy.Expr or sympy.Matrix
        A ``Piecewise`` (for a tree of depth 0, the single leaf's expression
        itself). For several outputs, a column ``Matrix`` holding one such
        expression per output.

    Raises
    ------
    ValueError
        If the basis has no sympy expressions.

    Examples
    --------
    >>> import numpy as np
    >>> from sktree_symbolic import SymbolicTreeRegressor
    >>> X = np.linspace(0, 2, 12).reshape(-1, 1)
    >>> y = np.where(X[:, 0] < 1, 2 * X[:, 0], 3.0)
    >>> model = SymbolicTreeRegressor(max_depth=1, basis="linear", coef_penalty=0).fit(X, y)
    >>> model.to_sympy(precision=3)
    Piecewise((2*x0, x0 < 1), (3, x0 >= 1))
    """
    check_is_fitted(model, "tree_")
    precision = _check_precision(precision, allow_none=True)
    leaves = leaf_expressions(model, precision=precision, symbols=symbols)
    conditions = _leaf_conditions(model, symbols, precision)

    def piecewise(o):
        pieces = []
        for leaf, expr in leaves.items():
            e = expr if model.tree_.n_outputs == 1 else expr[o]
            pieces.append((e, sympy.And(*conditions[leaf])))
        if len(pieces) == 1:
            return pieces[0][0]  # depth 0: the leaf's expression, valid everywhere
        # evaluate=False keeps every condition explicit: sympy would otherwise
        # turn the last one into True, which a NaN input would satisfy.
        return sympy.Piecewise(*pieces, evaluate=False)

    if model.tree_.n_outputs == 1:
        return piecewise(0)
    return sympy.Matrix([piecewise(o) for o in range(model.tree_.n_outputs)])


def _latex_terms(coef, exprs, precision):
    """``[(negative, latex of |c_k| phi_k), ...]`` for the nonzero terms, in the basis's order."""
    parts = []
    for c, phi in zip(coef, exprs, strict=True):
        if c == 0:
            continue
        if isinstance(phi, sympy.Add):
            # Keep a composite basis function together: 2 (x + 1), not 2 x + 2.
            negative = c < 0
            mag = sympy.latex(_number(abs(c), precision))
            body = f"{mag} \\left({sympy.latex(phi)}\\right)"
        else:
            coeff, rest = (_number(c, precision) * phi).as_coeff_Mul()
            negative = coeff < 0
            body = sympy.latex(abs(coeff) * rest)
        parts.append((negative, body))
    return parts


def _join_terms(parts):
    if not parts:
        return "0"
    text = ("- " if parts[0][0] else "") + parts[0][1]
    for negative, body in parts[1:]:
        text += (" - " if negative else " + ") + body
    return text


def _latex_sum(coef, exprs, precision):
    """LaTeX of ``sum c_k phi_k`` in the basis's order (sympy would reorder the terms)."""
    return _join_terms(_latex_terms(coef, exprs, precision))


def to_latex(model, precision=4, leaf=None):
    """LaTeX of the whole law (a ``cases`` environment) or of one leaf.

    The terms keep the basis's order (the paper's order for
    ``basis="paper"``) and zero coefficients are left out.

    Parameters
    ----------
    model : SymbolicTreeRegressor
        A fitted estimator whose basis has sympy expressions.
    precision : int, default=4
        Significant digits of coefficients and thresholds.
    leaf : int or None, default=None
        ``None`` for the whole law; a leaf id of ``model.tree_`` (see
        :meth:`~sktree_symbolic.SymbolicTreeRegressor.apply`) for that leaf's
        expression only.

    Returns
    -------
    latex : str
        Without surrounding ``$``. For several outputs each leaf is a
        ``pmatrix`` column of its expressions.

    Raises
    ------
    ValueError
        If the basis has no sympy expressions, or ``leaf`` is not a leaf.

    Examples
    --------
    >>> import numpy as np
    >>> from sktree_symbolic import SymbolicTreeRegressor
    >>> X = np.linspace(0, 2, 12).reshape(-1, 1)
    >>> y = np.where(X[:, 0] < 1, 2 * X[:, 0], 3.0)
    >>> model = SymbolicTreeRegressor(max_depth=1, basis="linear", coef_penalty=0).fit(X, y)
    >>> print(model.to_latex(precision=3))
    \\begin{cases} 2 x_{0} & \\text{if } x_{0} < 1 \\\\ 3 & \\text{if } x_{0} \\geq 1 \\end{cases}
    """
    check_is_fitted(model, "tree_")
    precision = _check_precision(precision, allow_none=False)
    tree = model.tree_
    exprs = _basis_expressions(model, _feature_symbols(model), "to_latex")

    def leaf_latex(node):
        rows = [_latex_sum(c, exprs, precision) for c in tree.coef3[node]]
        if tree.n_outputs == 1:
            return rows[0]
        return "\\begin{pmatrix} " + " \\\\ ".join(rows) + " \\end{pmatrix}"

    leaves = _leaf_ids(tree)
    if leaf is not None:
        if isinstance(leaf, bool) or not isinstance(leaf, (int, np.integer)) or int(leaf) not in leaves:
            raise ValueError(f"leaf={leaf!r} is not a leaf of the tree; its leaves are {leaves}.")
        return leaf_latex(int(leaf))
    if len(leaves) == 1:
        return leaf_latex(leaves[0])
    conditions = _leaf_conditions(model, None, precision)
    pieces = []
    for node in leaves:
        cond = " \\wedge ".join(sympy.latex(c) for c in conditions[node])
        pieces.append(f"{leaf_latex(node)} & \\text{{if }} {cond}")
    return "\\begin{cases} " + " \\\\ ".join(pieces) + " \\end{cases}"


# ---------------------------------------------------------------- code generation
_C_KEYWORDS = frozenset(
    "auto break case char const continue default do double else enum extern float for goto if "
    "inline int long register restrict return short signed sizeof static struct switch typedef "
    "union unsigned void volatile while _Bool _Complex _Imaginary".split()
)


def _check_identifier(name, language):
    ok = isinstance(name, str) and re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name) is not None
    reserved = keyword.iskeyword(name) if language == "Python" else name in _C_KEYWORDS
    if not ok or reserved:
        raise ValueError(
            f"function_name={name!r} is not a valid {language} identifier; use letters, digits "
            "and underscores, not starting with a digit, and no keyword."
        )
    return name


def _comment_safe(text):
    # repr() escapes newlines; also break a C comment terminator inside a name.
    return repr(str(text)).replace("*/", "* /")


def _code_symbols(n_features):
    """The variables of generated code: ``x0, x1, ...`` holding ``x[0], x[1], ...``."""
    return [sympy.Symbol(f"x{j}", real=True) for j in range(n_features)]


def _share_reciprocal_exps(exprs, names):
    """Compute ``exp(-u)`` as ``1/exp(u)`` when a leaf needs both.

    The paper's basis uses ``exp(x)`` with ``exp(-x)`` and ``exp(1/x)`` with
    ``exp(-1/x)``: one division instead of a second ``exp`` call halves the
    work of such a leaf, at a cost of at most an ulp or so.

    Returns
    -------
    temps : list of (Symbol, Expr)
        ``t = exp(u)`` assignments, to be computed first.
    exprs : list of Expr
        The expressions in terms of those symbols.
    """
    atoms = set().union(*(e.atoms(sympy.exp) for e in exprs)) if exprs else set()
    temps, subs = [], {}
    for atom in sorted(atoms, key=sympy.default_sort_key):
        arg = atom.args[0]
        if atom in subs or arg.could_extract_minus_sign():
            continue
        negated = sympy.exp(-arg)
        if negated in atoms:
            sym = next(names)
            temps.append((sym, atom))
            subs[atom] = sym
            subs[negated] = 1 / sym
    if not subs:
        return [], list(exprs)
    return temps, [e.xreplace(subs) for e in exprs]


def _leaf_programs(model, what):
    """Per leaf: common subexpressions and, per output, the (coef, expression) terms.

    Subexpressions shared by the terms of a leaf (``exp(x0)``, ``1/x0``) are
    computed once (``sympy.cse``).
    """
    tree = model.tree_
    syms = _code_symbols(model.n_features_in_)
    exprs = _basis_expressions(model, syms, what)
    programs = {}
    for leaf in _leaf_ids(tree):
        coef = tree.coef3[leaf]  # (n_outputs, n_basis)
        used = [k for k in range(coef.shape[1]) if np.any(coef[:, k] != 0)]
        names = sympy.numbered_symbols("t")
        pre, leaf_exprs = _share_reciprocal_exps([exprs[k] for k in used], names)
        temps, reduced = sympy.cse(leaf_exprs, symbols=names, order="none")
        temps = pre + temps
        by_basis = dict(zip(used, reduced, strict=True))
        outputs = [[(float(c), by_basis[k]) for k, c in enumerate(row) if c != 0] for row in coef]
        programs[leaf] = (temps, outputs)
    return programs


def _expanding_printer(base_class, settings):
    """A code printer that writes ``x**2 .. x**5`` of a symbol as products.

    ``x0*x0*x0`` is faster than a call to ``pow`` in both C and Python and
    rounds at least as well for these small powers.
    """

    class Printer(base_class):
        def _print_Pow(self, expr, *args, **kwargs):
            base, exp = expr.as_base_exp()
            if base.is_Symbol and exp.is_Integer and 2 <= int(exp) <= 5:
                return "(" + "*".join([self._print(base)] * int(exp)) + ")"
            return super()._print_Pow(expr, *args, **kwargs)

    return Printer(settings)


def _sum_code(terms, number, printer):
    """``c0 + c1*phi1 - c2*phi2`` from (coef, expression) pairs, in the basis's order."""
    if not terms:
        return number(0.0)
    parts = []
    for c, expr in terms:
        mag = number(abs(c))
        if expr == 1:
            body = mag
        elif expr.is_Pow and expr.exp == -1 and expr.base.is_Symbol:
            body = f"{mag}/{printer.doprint(expr.base)}"  # c/t rather than c*1/t
        else:
            body = f"{mag}*{_paren(printer.doprint(expr), expr)}"
        parts.append((c < 0, body))
    text = ("-" if parts[0][0] else "") + parts[0][1]
    for negative, body in parts[1:]:
        text += (" - " if negative else " + ") + body
    return text


def _paren(code, expr):
    return f"({code})" if isinstance(expr, sympy.Add) else code


def to_python(model, function_name="control_law"):
    """Source of one dependency-free Python function computing the law for one state.

    The function ``function_name(x)`` takes one state as a sequence of floats
    (``x[0]``, ``x[1]``, ... in the order of the training columns) and
    returns a float, or a tuple of ``n_outputs_`` floats. It uses only the
    standard library's ``math`` (imported at the top of the source), routes
    with nested ``if`` statements exactly as ``predict`` does (right when
    ``x[f] >= threshold``), returns ``nan`` (or a tuple of them) when any
    input is NaN, and agrees with ``predict`` to the last few bits.

    Inputs outside the training range are extrapolated (the outermost leaves'
    expressions, no clipping). Where a basis function is undefined (``1/x``
    at 0, ``exp`` overflowing) ``math`` raises ``ZeroDivisionError``,
    ``OverflowError`` or ``ValueError``.

    Parameters
    ----------
    model : SymbolicTreeRegressor
        A fitted estimator whose basis has sympy expressions.
    function_name : str, default="control_law"
        Name of the generated function.

    Returns
    -------
    source : str
        Python source: ``import math`` and the function definition. Pass it
        to :func:`compile_python` to get the callable, or write it to a file.

    Raises
    ------
    ValueError
        If the basis has no sympy expressions or ``function_name`` is not an
        identifier.

    Examples
    --------
    >>> import numpy as np
    >>> from sktree_symbolic import SymbolicTreeRegressor
    >>> from sktree_symbolic.export import compile_python
    >>> X = np.linspace(0, 2, 12).reshape(-1, 1)
    >>> y = np.where(X[:, 0] < 1, 2 * X[:, 0], 3.0)
    >>> model = SymbolicTreeRegressor(max_depth=1, basis="linear", coef_penalty=0).fit(X, y)
    >>> law = compile_python(model.to_python())
    >>> law([0.5]), law([1.5])  # doctest: +SKIP
    (1.0, 3.0)
    """
    from sympy.printing.pycode import PythonCodePrinter

    check_is_fitted(model, "tree_")
    _check_identifier(function_name, "Python")
    tree = model.tree_
    n_features, n_outputs = model.n_features_in_, tree.n_outputs
    programs = _leaf_programs(model, "to_python")
    printer = _expanding_printer(PythonCodePrinter,
                                 {"fully_qualified_modules": True, "standard": "python3"})
    features = _feature_names(model)
    nan = "math.nan" if n_outputs == 1 else "(" + ", ".join(["math.nan"] * n_outputs) + ",)"
    out_doc = "a float" if n_outputs == 1 else f"a tuple of {n_outputs} floats"

    lines = [
        "import math",
        "",
        "",
        f"def {function_name}(x):",
        '    """Control law of a symbolic decision tree, generated by sktree-symbolic.',
        "",
        f"    x: one state, a sequence of {n_features} float(s) in the training columns' order.",
        f"    Returns {out_doc}. A state goes right at a split when x[f] >= threshold;",
        "    NaN in any input gives NaN; inputs outside the training range are",
        "    extrapolated (no clipping).",
        '    """',
    ]
    for j in range(n_features):
        lines.append(f"    x{j} = x[{j}]  # {_comment_safe(features[j])}")
    # x != x holds only for NaN: one comparison per feature keeps NaN from
    # silently taking the left branch (every comparison with NaN is False).
    lines.append("    if " + " or ".join(f"x{j} != x{j}" for j in range(n_features)) + ":")
    lines.append(f"        return {nan}")

    def number(v):
        return repr(float(v))

    def emit(node, depth):
        pad = "    " * depth
        if tree.children_left[node] == _TREE_LEAF:
            temps, outputs = programs[node]
            for sym, expr in temps:
                lines.append(f"{pad}{sym} = {printer.doprint(expr)}")
            values = [_sum_code(terms, number, printer) for terms in outputs]
            if n_outputs == 1:
                lines.append(f"{pad}return {values[0]}")
            else:
                lines.append(f"{pad}return ({', '.join(values)},)")
            return
        f, t = int(tree.feature[node]), float(tree.threshold[node])
        lines.append(f"{pad}if x{f} >= {number(t)}:")
        emit(int(tree.children_right[node]), depth + 1)
        lines.append(f"{pad}else:")
        emit(int(tree.children_left[node]), depth + 1)

    emit(0, 1)
    return "\n".join(lines) + "\n"


def compile_python(source, function_name=None):
    """Compile the source from :func:`to_python` and return the function it defines.

    Parameters
    ----------
    source : str
        Source from :func:`to_python`.
    function_name : str or None, default=None
        Name of the function to return; ``None`` takes the first function
        defined in ``source``.

    Returns
    -------
    function : callable
        ``function(x)`` for one state ``x`` (a sequence of floats). Its
        ``__source__`` attribute holds ``source``; tracebacks show the
        generated lines.

    Examples
    --------
    >>> from sktree_symbolic.export import compile_python
    >>> f = compile_python("import math\\n\\ndef f(x):\\n    return math.exp(x[0])\\n")
    >>> f([0.0])
    1.0
    """
    if not isinstance(source, str):
        raise TypeError(f"source must be a str (from to_python); got {type(source).__name__}.")
    if function_name is None:
        match = re.search(r"^def ([A-Za-z_][A-Za-z0-9_]*)\(", source, flags=re.MULTILINE)
        if match is None:
            raise ValueError("source defines no function; pass the output of to_python().")
        function_name = match.group(1)
    filename = f"<sktree_symbolic.generated:{function_name}:{abs(hash(source)):x}>"
    # Registering the source lets tracebacks and inspect.getsource show it.
    linecache.cache[filename] = (len(source), None, source.splitlines(True), filename)
    namespace = {"__name__": "sktree_symbolic.generated"}
    exec(compile(source, filename, "exec"), namespace)
    try:
        function = namespace[function_name]
    except KeyError:
        raise ValueError(f"source defines no function named {function_name!r}.") from None
    function.__source__ = source
    return function


@dataclass(frozen=True)
class CCode:
    """Generated C99 code of a control law: a source file and its header.

    Attributes
    ----------
    source : str
        Self-contained C99 source (includes only ``<math.h>`` and
        ``<stddef.h>``; link with ``-lm``).
    header : str
        Header declaring the two functions.
    function_name : str
        The one-state function: ``T name(const T *x)`` for one output,
        ``void name(const T *x, T *y)`` for several, with ``T`` the ``dtype``.
    batch_name : str
        ``void batch_name(const T *X, T *Y, size_t n)``: ``n`` states stored
        row-major in ``X`` (``n * n_features`` values), outputs row-major in
        ``Y`` (``n * n_outputs``).
    dtype : {"double", "float"}
        C type of inputs, outputs and arithmetic.
    n_features, n_outputs : int
        Lengths of one state and one action.
    """

    source: str
    header: str
    function_name: str
    batch_name: str
    dtype: str
    n_features: int
    n_outputs: int

    def write(self, directory, stem=None):
        """Write ``<stem>.c`` and ``<stem>.h`` into ``directory``.

        Parameters
        ----------
        directory : str or path-like
            An existing directory.
        stem : str, optional
            File name without extension; default: ``function_name``.

        Returns
        -------
        source_path, header_path : str
        """
        stem = stem or self.function_name
        c_path = os.path.join(directory, f"{stem}.c")
        h_path = os.path.join(directory, f"{stem}.h")
        with open(c_path, "w") as fh:
            fh.write(self.source)
        with open(h_path, "w") as fh:
            fh.write(self.header)
        return c_path, h_path


def to_c(model, function_name="control_law", dtype="double"):
    """Generate a self-contained C99 function (and header) computing the law.

    The code has the splits as nested ``if`` statements following the
    routing rule exactly (right when ``x[f] >= threshold``) and each leaf as
    a sum of terms; it allocates nothing and needs only libm. NaN in any
    input gives NaN in every output. Inputs outside the training range are
    extrapolated (no clipping); where a basis function is undefined the
    result is ``inf`` or ``nan``. Do not compile it with ``-ffast-math``:
    that removes the NaN checks and changes the rounding.

    Parameters
    ----------
    model : SymbolicTreeRegressor
        A fitted estimator whose basis has sympy expressions.
    function_name : str, default="control_law"
        Name of the one-state function; the batch entry point is
        ``<function_name>_batch``.
    dtype : {"double", "float"}, default="double"
        C type used throughout. ``"double"`` agrees with ``predict`` to about
        1e-15 relative; ``"float"`` (``expf`` etc., ``f`` literals) to about
        1e-6 relative, and a state within float rounding of a threshold may
        take the other branch.

    Returns
    -------
    code : CCode
        ``.source``, ``.header``, the function names and sizes; ``.write(dir)``
        saves both files; :func:`compile_c` builds and loads it.

    Raises
    ------
    ValueError
        If the basis has no sympy expressions, ``dtype`` is unknown or
        ``function_name`` is not a C identifier.

    Examples
    --------
    >>> import numpy as np
    >>> from sktree_symbolic import SymbolicTreeRegressor
    >>> X = np.linspace(0, 2, 12).reshape(-1, 1)
    >>> y = np.where(X[:, 0] < 1, 2 * X[:, 0], 3.0)
    >>> model = SymbolicTreeRegressor(max_depth=1, basis="linear", coef_penalty=0).fit(X, y)
    >>> code = model.to_c()
    >>> print(code.header.splitlines()[-6])  # doctest: +SKIP
    double control_law(const double *x);
    """
    from sympy.codegen.ast import float32, real
    from sympy.printing.c import C99CodePrinter

    check_is_fitted(model, "tree_")
    _check_identifier(function_name, "C")
    if dtype not in ("double", "float"):
        raise ValueError(f'dtype must be "double" or "float"; got {dtype!r}.')
    batch_name = f"{function_name}_batch"
    tree = model.tree_
    n_features, n_outputs = model.n_features_in_, tree.n_outputs
    programs = _leaf_programs(model, "to_c")
    settings = {"type_aliases": {real: float32}} if dtype == "float" else {}
    printer = _expanding_printer(C99CodePrinter, settings)
    features = _feature_names(model)
    T = dtype

    def number(v):
        if dtype == "float":
            # repr of the float32 value, parsed by C as that same float.
            return repr(float(np.float32(v))) + "f"
        return repr(float(v))  # shortest decimal that parses back to the same double

    single = n_outputs == 1
    if single:
        signature = f"{T} {function_name}(const {T} *x)"
    else:
        signature = f"void {function_name}(const {T} *x, {T} *y)"
    batch_signature = f"void {batch_name}(const {T} *X, {T} *Y, size_t n)"
    feature_doc = "\n".join(f" *   x[{j}] = {_comment_safe(features[j])}" for j in range(n_features))
    doc = (
        "/*\n"
        " * Control law of a symbolic decision tree, generated by sktree-symbolic.\n"
        f" * One state x has {n_features} value(s):\n{feature_doc}\n"
        + (
            f" * {function_name} returns the action.\n" if single
            else f" * {function_name} writes the {n_outputs} outputs to y[0..{n_outputs - 1}].\n"
        )
        + f" * {batch_name} evaluates n states stored row-major in X into Y.\n"
        " * A state goes right at a split when x[f] >= threshold. NaN in any input\n"
        " * gives NaN. Inputs outside the training range are extrapolated (no\n"
        " * clipping). Compile as C99 and link with -lm; not with -ffast-math\n"
        " * (it removes the NaN checks).\n"
        " */\n"
    )
    guard = re.sub(r"[^A-Z0-9_]", "_", function_name.upper()) + "_H"
    header = (
        f"#ifndef {guard}\n#define {guard}\n\n#include <stddef.h>\n\n{doc}\n"
        "#ifdef __cplusplus\nextern \"C\" {\n#endif\n\n"
        f"{signature};\n{batch_signature};\n\n"
        "#ifdef __cplusplus\n}\n#endif\n\n"
        f"#endif /* {guard} */\n"
    )

    body = []
    for j in range(n_features):
        body.append(f"    const {T} x{j} = x[{j}];")
    nan_test = " || ".join(f"isnan(x{j})" for j in range(n_features))
    if single:
        body.append(f"    if ({nan_test}) return NAN;")
    else:
        body.append(f"    if ({nan_test}) {{")
        body.extend(f"        y[{o}] = NAN;" for o in range(n_outputs))
        body.append("        return;")
        body.append("    }")

    def emit(node, depth):
        pad = "    " * depth
        if tree.children_left[node] == _TREE_LEAF:
            temps, outputs = programs[node]
            for sym, expr in temps:
                body.append(f"{pad}const {T} {sym} = {printer.doprint(expr)};")
            values = [_sum_code(terms, number, printer) for terms in outputs]
            if single:
                body.append(f"{pad}return {values[0]};")
            else:
                body.extend(f"{pad}y[{o}] = {v};" for o, v in enumerate(values))
                body.append(f"{pad}return;")
            return
        f, t = int(tree.feature[node]), float(tree.threshold[node])
        body.append(f"{pad}if (x{f} >= {number(t)}) {{")
        emit(int(tree.children_right[node]), depth + 1)
        body.append(f"{pad}}} else {{")
        emit(int(tree.children_left[node]), depth + 1)
        body.append(f"{pad}}}")

    emit(0, 1)
    if single:
        batch_body = f"        Y[i] = {function_name}(X + i * {n_features});"
    else:
        batch_body = f"        {function_name}(X + i * {n_features}, Y + i * {n_outputs});"
    source = (
        f"{doc}\n#include <math.h>\n#include <stddef.h>\n\n"
        f"{signature}\n{{\n" + "\n".join(body) + "\n}\n\n"
        f"{batch_signature}\n{{\n"
        "    for (size_t i = 0; i < n; ++i) {\n"
        f"{batch_body}\n"
        "    }\n}\n"
    )
    return CCode(source=source, header=header, function_name=function_name,
                 batch_name=batch_name, dtype=dtype, n_features=n_features, n_outputs=n_outputs)


# ---------------------------------------------------------------- building C
def find_c_compiler():
    """The system's C compiler: ``$CC`` if set, else the first of cc, gcc, clang on PATH.

    Returns
    -------
    compiler : str or None
        Path of the compiler, ``None`` if there is none.
    """
    env = os.environ.get("CC")
    if env:
        return shutil.which(env) or env
    for name in ("cc", "gcc", "clang"):
        path = shutil.which(name)
        if path:
            return path
    return None


class CompiledC:
    """A generated C law compiled into a shared library and loaded through ctypes.

    Create it with :func:`compile_c`.

    Attributes
    ----------
    code : CCode
        The code it was built from.
    function : ctypes function
        The raw one-state C function: pass a ctypes array of ``n_features``
        values (and, for several outputs, an output array). For one output
        it returns a Python float.
    batch_function : ctypes function
        The raw batch entry point ``(X, Y, n)``.
    library_path : str
        The shared library on disk.
    """

    def __init__(self, code, library_path):
        self.code = code
        self.library_path = library_path
        self._lib = ctypes.CDLL(library_path)
        ctype = ctypes.c_double if code.dtype == "double" else ctypes.c_float
        self._np_dtype = np.float64 if code.dtype == "double" else np.float32
        self._in_type = ctype * code.n_features
        fn = getattr(self._lib, code.function_name)
        # argtypes left unset on purpose: a ctypes array is passed as a pointer
        # with no per-call conversion check, the cheapest call ctypes offers.
        fn.restype = ctype if code.n_outputs == 1 else None
        batch = getattr(self._lib, code.batch_name)
        batch.restype = None
        batch.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t]
        self.function = fn
        self.batch_function = batch
        self._x = self._in_type()
        self._y = (ctype * code.n_outputs)()

    @property
    def n_features(self):
        """Length of one state."""
        return self.code.n_features

    @property
    def n_outputs(self):
        """Length of one action."""
        return self.code.n_outputs

    def __call__(self, x):
        """The action for one state.

        Parameters
        ----------
        x : sequence of float
            One state, ``n_features`` values.

        Returns
        -------
        action : float or tuple of float
            A float for one output, a tuple for several.

        Notes
        -----
        The state is copied into a buffer owned by this object, so one
        ``CompiledC`` must not be called from several threads at once.
        """
        buf = self._x
        buf[:] = x  # ctypes slice assignment: one C-level copy, checks the length
        if self.code.n_outputs == 1:
            return self.function(buf)
        self.function(buf, self._y)
        return tuple(self._y)

    def predict(self, X):
        """The actions for many states through the batch entry point.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)

        Returns
        -------
        Y : ndarray of shape (n_samples,) or (n_samples, n_outputs)
            In the code's ``dtype`` (float64 or float32).
        """
        X = np.ascontiguousarray(X, dtype=self._np_dtype)
        if X.ndim != 2 or X.shape[1] != self.n_features:
            raise ValueError(
                f"X must have shape (n_samples, {self.n_features}); got {X.shape}."
            )
        n = X.shape[0]
        shape = (n,) if self.n_outputs == 1 else (n, self.n_outputs)
        Y = np.empty(shape, dtype=self._np_dtype)
        self.batch_function(X.ctypes.data, Y.ctypes.data, n)
        return Y


def _rmtree(path):
    shutil.rmtree(path, ignore_errors=True)


def compile_c(code, compiler=None, flags=("-O2",), directory=None):
    """Build generated C code into a shared library and load it through ctypes.

    Parameters
    ----------
    code : CCode
        Output of :func:`to_c`.
    compiler : str or None, default=None
        C compiler command; ``None`` uses :func:`find_c_compiler` (``$CC``,
        then cc, gcc, clang).
    flags : sequence of str, default=("-O2",)
        Extra compiler flags (``-std=c99 -shared -fPIC`` and ``-lm`` are
        always passed). Avoid ``-ffast-math`` (it removes the NaN checks).
    directory : str or None, default=None
        Where to write the source and the library; ``None`` uses a temporary
        directory removed when the returned object is garbage collected.

    Returns
    -------
    compiled : CompiledC
        ``compiled(x)`` for one state, ``compiled.predict(X)`` for many.

    Raises
    ------
    RuntimeError
        If no C compiler is found or the compilation fails (the message
        holds the compiler's output).

    Examples
    --------
    >>> import numpy as np
    >>> from sktree_symbolic import SymbolicTreeRegressor
    >>> from sktree_symbolic.export import compile_c
    >>> X = np.linspace(0, 2, 12).reshape(-1, 1)
    >>> y = np.where(X[:, 0] < 1, 2 * X[:, 0], 3.0)
    >>> model = SymbolicTreeRegressor(max_depth=1, basis="linear", coef_penalty=0).fit(X, y)
    >>> law = compile_c(model.to_c())  # doctest: +SKIP
    >>> law([0.5]), law([1.5])  # doctest: +SKIP
    (1.0, 3.0)
    """
    if not isinstance(code, CCode):
        raise TypeError(f"code must be the CCode returned by to_c(); got {type(code).__name__}.")
    compiler = compiler or find_c_compiler()
    if compiler is None:
        raise RuntimeError(
            "No C compiler found: set the CC environment variable or install cc, gcc or "
            "clang (or pass compiler=...). The generated source itself (to_c().source) "
            "needs no compiler to be written out."
        )
    owned = directory is None
    directory = tempfile.mkdtemp(prefix="sktree_symbolic_c_") if owned else str(directory)
    c_path, _ = code.write(directory)
    suffix = ".dylib" if sys.platform == "darwin" else ".so"
    lib_path = os.path.join(directory, f"lib{code.function_name}{suffix}")
    cmd = [compiler, "-std=c99", "-shared", "-fPIC", *flags, c_path, "-o", lib_path, "-lm"]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    except OSError as exc:
        raise RuntimeError(f"Could not run the C compiler {compiler!r}: {exc}") from exc
    if proc.returncode != 0:
        raise RuntimeError(
            f"Compiling the generated C code failed (command: {' '.join(cmd)}):\n"
            f"{proc.stderr.strip()}"
        )
    compiled = CompiledC(code, lib_path)
    if owned:
        weakref.finalize(compiled, _rmtree, directory)
    return compiled
