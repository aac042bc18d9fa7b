"""Text, sympy and LaTeX views of a fitted symbolic tree.

Every view is built from the fitted arrays ``model.tree_``, walked by the one
walker of :mod:`sktree_symbolic._tree` (:func:`~sktree_symbolic._tree.walk`,
:func:`~sktree_symbolic._tree.leaf_paths`), and the basis functions' sympy
expressions. Feature names that are not identifiers are bracketed
(:func:`~sktree_symbolic.basis.display_name`): ``0.63*[x-1]``, never
``0.63*x-1``.
"""

from __future__ import annotations

import numpy as np
import sympy
from sklearn.utils.validation import check_is_fitted

from .._tree import LEFT_OPERATOR, RIGHT_OPERATOR, goes_right, leaf_paths, walk
from ..basis import display_name

__all__ = [
    "export_text",
    "leaf_expression_text",
    "leaf_expressions",
    "to_sympy",
    "to_latex",
]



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
    """One real sympy symbol per feature, named after the feature names (bracketed
    where they are not identifiers, see :func:`~sktree_symbolic.basis.display_name`)."""
    if symbols is None:
        return [sympy.Symbol(display_name(name), real=True) for name in _feature_names(model)]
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


def _clip_bounds(model):
    """The output clipping of the law: ``None``, or ``[(lower, upper), ...]`` per output.

    Read from the fitted attribute ``clip_bounds_`` (absent or ``None``: no
    clipping), an array of shape ``(n_outputs_, 2)`` whose sides may be
    ``-inf`` / ``inf`` (unbounded). ``None`` too when every side is infinite,
    so that such a model exports exactly as an unclipped one. The law is
    ``np.clip(tree(x), lower, upper)``, which every export writes out on the
    finite sides only, keeping a NaN value NaN.
    """
    bounds = getattr(model, "clip_bounds_", None)
    if bounds is None:
        return None
    n_outputs = model.tree_.n_outputs
    bounds = np.asarray(bounds, dtype=float)
    if bounds.shape != (n_outputs, 2):
        raise ValueError(
            f"clip_bounds_ must have shape (n_outputs_, 2) = ({n_outputs}, 2), one "
            f"[lower, upper] row per output; got shape {bounds.shape}."
        )
    if (np.isnan(bounds).any() or np.any(bounds[:, 0] > bounds[:, 1])
            or np.any(bounds[:, 0] == np.inf) or np.any(bounds[:, 1] == -np.inf)):
        raise ValueError(
            "clip_bounds_ must hold lower <= upper in every row, lower < inf and upper > "
            f"-inf (-inf / inf for an unbounded side), and no NaN; got {bounds.tolist()}."
        )
    if np.all(np.isinf(bounds)):
        return None
    return [(float(lo), float(hi)) for lo, hi in bounds]


def _clip_sides(lo, hi):
    """``(lower or None, upper or None)``: the finite sides of one output's clipping."""
    return (lo if np.isfinite(lo) else None), (hi if np.isfinite(hi) else None)


def _clip_lines(bounds, n_outputs, fmt):
    """``["y clipped to [-1, 1]", ...]``, one per output with a finite side (``fmt``: number -> text)."""
    lines = []
    for o, (lo, hi) in enumerate(bounds or ()):
        lo, hi = _clip_sides(lo, hi)
        if lo is None and hi is None:
            continue
        target = "y" if n_outputs == 1 else f"y{o}"
        left = "(-inf" if lo is None else f"[{fmt(lo)}"
        right = "inf)" if hi is None else f"{fmt(hi)}]"
        lines.append(f"{target} clipped to {left}, {right}")
    return lines


def _leaf_ids(tree):
    """The leaves, left to right."""
    return [leaf for leaf, _ in leaf_paths(tree)]


_LATEX_SPECIAL = {"\\": r"\textbackslash{}", "_": r"\_", "^": r"\^{}", "$": r"\$", "{": r"\{",
                  "}": r"\}", "#": r"\#", "%": r"\%", "&": r"\&", "~": r"\~{}"}


def _latex_symbol_names(symbols):
    """LaTeX for the symbols of bracketed feature names: ``\\left[\\text{x-1}\\right]``.

    sympy would read ``_`` and digits in such a name as subscripts (and keep
    ``-`` as a minus); the text form keeps the name whole and readable in
    mathtext as well.
    """
    out = {}
    for sym in symbols:
        name = str(sym)
        if name.isidentifier():
            continue
        inner = name[1:-1] if name.startswith("[") and name.endswith("]") else name
        text = "".join(_LATEX_SPECIAL.get(ch, ch) for ch in inner)
        out[sym] = f"\\left[\\text{{{text}}}\\right]"
    return out


def _latex(expr, symbol_names):
    return sympy.latex(expr, symbol_names=symbol_names) if symbol_names else sympy.latex(expr)


def _sympy_form(cond, syms, precision=None):
    """The linear form ``a'x`` of a condition in the feature symbols (the symbol itself
    for an axis split)."""
    terms = [syms[f] if a == 1.0 else _number(a, precision) * syms[f] for f, a in cond.terms()]
    return sympy.Add(*terms)


def _text_form(cond, names, precision):
    """The linear form ``a'x`` of a condition as text (the feature's name for an axis split)."""
    return cond.format_form(names.__getitem__, lambda a: _fmt(a, precision))


def _relational(cond, syms, precision):
    """The condition as a sympy relational (``x0 >= 1`` right, ``x0 < 1`` left)."""
    t = _number(cond.threshold, precision)
    # The routing rule itself; its negation is x < threshold (sympy.Not of a
    # relational is the opposite relational).
    rule = goes_right(_sympy_form(cond, syms, precision), t)
    return rule if cond.right else sympy.Not(rule)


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
        (``|--- y = 6.241 + 73.19*x0**3*exp(x0) ...``). A model with output
        clipping (``clip_bounds_``) ends with one line per clipped output:
        ``y clipped to [-1, 1]`` (``(-inf, 1]``, ``[-1, inf)`` for one side).
        A tree certified over thinned candidates only (``optimality_scope_``
        is ``"candidate thresholds"``) starts with a header line saying so.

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
    features = [display_name(f) for f in _feature_names(model)]
    names = list(model.basis_names_)
    coef3 = tree.coef3

    def indent(path):
        return "|   " * len(path) + "|--- "

    def on_leaf(node, path):
        lines = []
        for o in range(tree.n_outputs):
            target = "y" if tree.n_outputs == 1 else f"y{o}"
            expr = leaf_expression_text(coef3[node, o], names, precision)
            lines.append(f"{indent(path)}{target} = {expr}  (samples: {tree.n_node_samples[node]})")
        return lines

    def on_split(cond, left, right, path):
        name, thr = _text_form(cond, features, precision), _fmt(cond.threshold, precision)
        return [f"{indent(path)}{name} {LEFT_OPERATOR:<2} {thr}", *left,
                f"{indent(path)}{name} {RIGHT_OPERATOR:<2} {thr}", *right]

    # The law's output clipping (clip_bounds_), one line per clipped output.
    clips = _clip_lines(_clip_bounds(model), tree.n_outputs, lambda v: _fmt(v, precision))
    return "\n".join(_scope_header(model) + walk(tree, on_leaf, on_split) + clips) + "\n"


def _scope_header(model):
    """A header when the certificate covers the candidate thresholds only."""
    if getattr(model, "optimality_scope_", None) != "candidate thresholds":
        return []
    proven = "optimal" if getattr(model, "is_optimal_", False) else "bound proven"
    return [f"# {proven} over the candidate thresholds only (max_thresholds="
            f"{getattr(model, 'max_thresholds', None)!r}), not over all splits"]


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
    return {leaf: [_relational(c, syms, precision) for c in path]
            for leaf, path in leaf_paths(model.tree_)}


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
        expression per output. A model with output clipping
        (``clip_bounds_``) gives ``Min(Max(law, lower), upper)`` per output,
        on its finite sides only (``np.clip``); lambdified with numpy
        (``amin`` / ``amax``) a NaN stays NaN, with ``modules="math"``
        Python's ``min`` / ``max`` may return the bound instead.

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

    bounds = _clip_bounds(model)

    def clipped(o):
        law = piecewise(o)
        if bounds is None:
            return law
        lo, hi = _clip_sides(*bounds[o])
        # np.clip(law, lo, hi) = min(max(law, lo), hi), on the finite sides only
        if lo is not None:
            law = sympy.Max(law, _number(lo, precision))
        if hi is not None:
            law = sympy.Min(law, _number(hi, precision))
        return law

    if model.tree_.n_outputs == 1:
        return clipped(0)
    return sympy.Matrix([clipped(o) for o in range(model.tree_.n_outputs)])


def _latex_terms(coef, exprs, precision, symbol_names=None):
    """``[(negative, latex of |c_k| phi_k), ...]`` for the nonzero terms, in the basis's order."""
    parts = []
    for c, phi in zip(coef, exprs, strict=True):
        if c == 0:
            continue
        if isinstance(phi, sympy.Add):
            # Keep a composite basis function together: 2 (x + 1), not 2 x + 2.
            negative = c < 0
            mag = sympy.latex(_number(abs(c), precision))
            body = f"{mag} \\left({_latex(phi, symbol_names)}\\right)"
        else:
            coeff, rest = (_number(c, precision) * phi).as_coeff_Mul()
            negative = coeff < 0
            body = _latex(abs(coeff) * rest, symbol_names)
        parts.append((negative, body))
    return parts


def _join_terms(parts):
    if not parts:
        return "0"
    text = ("- " if parts[0][0] else "") + parts[0][1]
    for negative, body in parts[1:]:
        text += (" - " if negative else " + ") + body
    return text


def _latex_sum(coef, exprs, precision, symbol_names=None):
    """LaTeX of ``sum c_k phi_k`` in the basis's order (sympy would reorder the terms)."""
    return _join_terms(_latex_terms(coef, exprs, precision, symbol_names))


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
        ``pmatrix`` column of its expressions. A model with output clipping
        (``clip_bounds_``) wraps the whole law in
        ``\\min\\left(\\max\\left(law, lower\\right), upper\\right)`` on the
        finite sides (for several outputs elementwise, with ``pmatrix``
        columns of bounds and ``\\infty`` for an open side of one output);
        ``leaf=n`` gives the leaf's expression unclipped.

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
    symbols = _feature_symbols(model)
    exprs = _basis_expressions(model, symbols, "to_latex")
    names = _latex_symbol_names(symbols)

    def leaf_latex(node):
        rows = [_latex_sum(c, exprs, precision, names) for c in tree.coef3[node]]
        if tree.n_outputs == 1:
            return rows[0]
        return "\\begin{pmatrix} " + " \\\\ ".join(rows) + " \\end{pmatrix}"

    leaves = _leaf_ids(tree)
    if leaf is not None:
        if isinstance(leaf, bool) or not isinstance(leaf, (int, np.integer)) or int(leaf) not in leaves:
            raise ValueError(f"leaf={leaf!r} is not a leaf of the tree; its leaves are {leaves}.")
        return leaf_latex(int(leaf))
    if len(leaves) == 1:
        return _latex_clip(leaf_latex(leaves[0]), _clip_bounds(model), precision)
    conditions = _leaf_conditions(model, None, precision)
    pieces = []
    for node in leaves:
        cond = " \\wedge ".join(_latex(c, names) for c in conditions[node])
        pieces.append(f"{leaf_latex(node)} & \\text{{if }} {cond}")
    law = "\\begin{cases} " + " \\\\ ".join(pieces) + " \\end{cases}"
    return _latex_clip(law, _clip_bounds(model), precision)


def _latex_clip(law, bounds, precision):
    """``\\min\\left(\\max\\left(law, lower\\right), upper\\right)`` on the finite sides.

    For several outputs the bounds are columns (``pmatrix``) and ``\\min`` /
    ``\\max`` act elementwise; an output unbounded on a side that another
    output bounds shows ``-\\infty`` / ``\\infty`` there.
    """
    if bounds is None:
        return law
    sides = [_clip_sides(lo, hi) for lo, hi in bounds]

    def column(values, infinity):
        texts = [infinity if v is None else sympy.latex(_number(v, precision)) for v in values]
        if len(texts) == 1:
            return texts[0]
        return "\\begin{pmatrix} " + " \\\\ ".join(texts) + " \\end{pmatrix}"

    lower, upper = [lo for lo, _ in sides], [hi for _, hi in sides]
    if any(v is not None for v in lower):
        law = "\\max\\left(" + law + ", " + column(lower, "-\\infty") + "\\right)"
    if any(v is not None for v in upper):
        law = "\\min\\left(" + law + ", " + column(upper, "\\infty") + "\\right)"
    return law


