"""Generated code of a fitted tree: one emitter, with a Python and a C dialect.

:func:`_emit_function_body` walks the tree once with
:func:`sktree_symbolic._tree.walk` and writes nested ``if``/``else`` blocks
whose leaves are sums of basis terms; a :class:`_Dialect` says how the target
language writes a number, a condition, an assignment, a return, a block and
the NaN guard. :func:`to_python` and :func:`to_c` only add what differs: the
module around the function (``import math``; the header, the static
evaluator and the batch entry point).

Expressions are printed by sympy's code printers (which know operator
precedence), with three changes: small integer powers of a symbol become
products, every number (and ``pi``, ``E``) is written as a literal of the
dialect (C99 has no ``M_PI``), and ``x % y`` keeps the floored modulo of
numpy and Python in C (``fmod`` truncates).
"""

from __future__ import annotations

import dis
import keyword
import linecache
import os
import re
from dataclasses import dataclass

import numpy as np
import sympy
from sklearn.utils.validation import check_is_fitted

from .._tree import RIGHT_OPERATOR, walk
from .text import _basis_expressions, _clip_bounds, _clip_lines, _clip_sides, _feature_names, _leaf_ids

__all__ = ["to_python", "compile_python", "to_c", "CCode"]


# ---------------------------------------------------------------- names
_C_KEYWORDS = frozenset(
    # C99, C11, C23
    "auto break case char const continue default do double else enum extern float for goto if "
    "inline int long register restrict return short signed sizeof static struct switch typedef "
    "union unsigned void volatile while _Bool _Complex _Imaginary _Alignas _Alignof _Atomic "
    "_Generic _Noreturn _Static_assert _Thread_local bool true false alignas alignof constexpr "
    "nullptr static_assert thread_local typeof typeof_unqual _BitInt _Decimal32 _Decimal64 "
    "_Decimal128 "
    # C++ (the header declares the functions inside extern "C" for C++ callers)
    "and and_eq asm bitand bitor catch class compl const_cast delete dynamic_cast explicit export "
    "friend mutable namespace new noexcept not not_eq operator or or_eq private protected public "
    "reinterpret_cast static_cast template this throw try typeid typename using virtual wchar_t "
    "xor xor_eq char8_t char16_t char32_t concept consteval constinit co_await co_return co_yield "
    "decltype requires".split()
)

_MATH_H_FUNCTIONS = (
    "acos asin atan atan2 cos sin tan acosh asinh atanh cosh sinh tanh exp exp2 expm1 frexp ilogb "
    "ldexp log log10 log1p log2 logb modf scalbn scalbln cbrt fabs hypot pow sqrt erf erfc lgamma "
    "tgamma ceil floor nearbyint rint lrint llrint round lround llround trunc fmod remainder remquo "
    "copysign nan nextafter nexttoward fdim fmax fmin fma "
    # POSIX and glibc extensions declared by <math.h> without -std=c99
    "j0 j1 jn y0 y1 yn gamma lgamma_r drem finite significand scalb exp10 pow10 sincos isinf "
    "isnan"
).split()
_C_LIBRARY_NAMES = frozenset(
    [f + suffix for f in _MATH_H_FUNCTIONS for suffix in ("", "f", "l")]
    + (
        # <math.h> macros and types
        "HUGE_VAL HUGE_VALF HUGE_VALL INFINITY NAN FP_INFINITE FP_NAN FP_NORMAL FP_SUBNORMAL "
        "FP_ZERO FP_FAST_FMA FP_FAST_FMAF FP_FAST_FMAL FP_ILOGB0 FP_ILOGBNAN MATH_ERRNO "
        "MATH_ERREXCEPT math_errhandling fpclassify isfinite isnormal signbit isgreater "
        "isgreaterequal isless islessequal islessgreater isunordered float_t double_t signgam "
        "M_E M_LOG2E M_LOG10E M_LN2 M_LN10 M_PI M_PI_2 M_PI_4 M_1_PI M_2_PI M_2_SQRTPI M_SQRT2 "
        "M_SQRT1_2 "
        # <stddef.h>
        "size_t ptrdiff_t max_align_t NULL offsetof "
        # <stdlib.h>, C99/C11 and POSIX
        "atof atoi atol atoll strtod strtof strtold strtol strtoll strtoul strtoull rand srand "
        "calloc free malloc realloc aligned_alloc abort atexit at_quick_exit exit quick_exit "
        "getenv system bsearch qsort abs labs llabs div ldiv lldiv mblen mbtowc wctomb mbstowcs "
        "wcstombs EXIT_FAILURE EXIT_SUCCESS RAND_MAX MB_CUR_MAX div_t ldiv_t lldiv_t random "
        "srandom initstate setstate drand48 erand48 lrand48 nrand48 mrand48 jrand48 srand48 "
        "seed48 lcong48 rand_r mkstemp mkdtemp mktemp setenv unsetenv putenv realpath "
        "posix_memalign a64l l64a grantpt ptsname unlockpt posix_openpt getsubopt ecvt fcvt gcvt "
        "valloc alloca"
    ).split()
)
# Identifiers of the generated C code itself; its helpers use the reserved prefix.
_C_OWN_NAMES = frozenset("x y X Y n i".split())
_C_OWN_PATTERN = re.compile(r"(x|t)[0-9]+|sks_.*")
_C_PREFIX = "sks_"


def _bad_name(name, language, why):
    raise ValueError(
        f"function_name={name!r} is not usable in the generated {language} code: {why}. "
        "Choose another name (letters, digits and underscores, not starting with a digit)."
    )


def _check_identifier(name, language):
    if not isinstance(name, str) or re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name) is None:
        raise ValueError(
            f"function_name={name!r} is not a valid {language} identifier; use letters, digits "
            "and underscores, not starting with a digit, and no keyword."
        )
    if language == "Python":
        if keyword.iskeyword(name):
            raise ValueError(f"function_name={name!r} is not a valid Python identifier: it is a "
                             "keyword. Choose another name.")
        return name
    if name in _C_KEYWORDS:
        raise ValueError(f"function_name={name!r} is not a valid C identifier: it is a C (or C++) "
                         "keyword. Choose another name.")
    if name in _C_LIBRARY_NAMES:
        _bad_name(name, "C", "it is declared by <math.h>, <stddef.h> or <stdlib.h>")
    if name in _C_OWN_NAMES or _C_OWN_PATTERN.fullmatch(name):
        _bad_name(name, "C", "the generated code uses it itself (x, y, X, Y, n, i, x0, x1, ..., t0, "
                             f"t1, ... and names starting with {_C_PREFIX!r})")
    if name.startswith("__") or re.match(r"_[A-Z]", name):
        _bad_name(name, "C", "names starting with two underscores or an underscore and a capital "
                             "are reserved to the C implementation")
    return name


def _comment_safe(text):
    # repr() escapes newlines; also break a C comment terminator inside a name.
    return repr(str(text)).replace("*/", "* /")


# ---------------------------------------------------------------- leaf programs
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


def _fold_constants(expr):
    """Replace constant subexpressions (``pi``, ``log(2)``, ``sqrt(3)``) by their double.

    Code printers would write some of them as macros (``M_PI``, ``M_LN2``)
    that C99 does not declare; a literal is portable and is what numpy uses.
    """
    return expr.replace(lambda e: e.is_number and not e.is_Number and not e.free_symbols,
                        lambda e: sympy.Float(float(e.evalf(30)), 53))


def _leaf_programs(model, what):
    """Per leaf: common subexpressions and, per output, the (coef, expression) terms.

    Subexpressions shared by the terms of a leaf (``exp(x0)``, ``1/x0``) are
    computed once (``sympy.cse``).
    """
    tree = model.tree_
    syms = _code_symbols(model.n_features_in_)
    exprs = [_fold_constants(e) for e in _basis_expressions(model, syms, what)]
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


# ---------------------------------------------------------------- printers
def _law_printer(base_class, settings, dialect):
    """A sympy code printer speaking ``dialect``'s numbers (see the module docstring)."""

    class Printer(base_class):
        def _print_Pow(self, expr, *args, **kwargs):
            base, exp = expr.as_base_exp()
            if base.is_Symbol and exp.is_Integer and 2 <= int(exp) <= 5:
                # x0*x0*x0 is faster than pow in both languages and rounds at
                # least as well for these small powers.
                return "(" + "*".join([self._print(base)] * int(exp)) + ")"
            if not exp.is_Integer and exp not in (sympy.S.Half, -sympy.S.Half):
                code = dialect.fractional_power(self._print(base), self._print(exp))
                if code is not None:
                    return code
            return super()._print_Pow(expr, *args, **kwargs)

        def _print_Float(self, expr):
            return dialect.number(float(expr))

        def _print_NumberSymbol(self, expr):
            return dialect.number(float(expr))

        _print_Pi = _print_Exp1 = _print_NumberSymbol

        def _print_Mod(self, expr):
            code = dialect.floored_mod(*(self._print(arg) for arg in expr.args))
            return super()._print_Mod(expr) if code is None else code

    return Printer(settings)


def _needs_parens(expr):
    """Whether ``c*expr`` needs ``expr`` in parentheses (anything but an atom or a call)."""
    if isinstance(expr, sympy.Mod):
        return True  # a Function to sympy, but the operator % in Python
    if expr.is_Atom or expr.is_Function:
        return False
    base, exp = expr.as_base_exp()
    # printed as a parenthesised product by _law_printer
    return not (expr.is_Pow and base.is_Symbol and exp.is_Integer and 2 <= int(exp) <= 5)


def _sum_code(terms, dialect):
    """``c0 + c1*phi1 - c2*phi2`` from (coef, expression) pairs, in the basis's order.

    Each term is ``c*(phi)``: the basis function is computed first and then
    scaled, as ``predict`` does, and an operator of the same precedence
    inside ``phi`` (``x % 1``, ``x*exp(x)``) cannot bind to ``c``.
    """
    if not terms:
        return dialect.number(0.0)
    printer = dialect.printer
    parts = []
    for c, expr in terms:
        mag = dialect.number(abs(c))
        if expr == 1:
            body = mag
        elif expr.is_Pow and expr.exp == -1 and expr.base.is_Symbol:
            body = f"{mag}/{printer.doprint(expr.base)}"  # c/t rather than c*1/t
        else:
            code = printer.doprint(expr)
            body = f"{mag}*({code})" if _needs_parens(expr) else f"{mag}*{code}"
        parts.append((c < 0, body))
    text = ("-" if parts[0][0] else "") + parts[0][1]
    for negative, body in parts[1:]:
        text += (" - " if negative else " + ") + body
    return text


# ---------------------------------------------------------------- dialects
class _Dialect:
    """How one target language writes the pieces of a law.

    Subclasses set ``name`` and implement the methods; :attr:`printer` prints
    sympy expressions. Blocks are lists of lines; the emitter indents them.
    """

    name = ""
    indent = "    "
    clip_bounds = None  # None, or [(lower, upper), ...] per output (see text._clip_bounds)
    clip_prefix = "u"  # the locals holding a clipped output's value: u0, u1, ...

    def number(self, value):
        """A literal of the language for a coefficient or constant."""
        raise NotImplementedError  # pragma: no cover - abstract

    def threshold(self, value):
        """The literal ``b`` such that ``a'x >= b`` in the language routes as in double."""
        return self.number(value)

    def linear_form(self, cond):
        """``a'x`` of a condition, from its terms (one unit term for an axis split)."""
        return cond.format_form(lambda f: f"x{f}", self.number)

    def condition(self, cond):
        """The test of the right branch: ``a'x >= b`` (the routing rule)."""
        return f"{self.linear_form(cond)} {RIGHT_OPERATOR} {self.threshold(cond.threshold)}"

    def fractional_power(self, base, exp):
        """Code of ``base ** exp`` for a non-integer ``exp``; ``None``: the printer's."""
        return None

    def floored_mod(self, a, b):
        """Code of numpy's ``a % b`` (the sign of ``b``); ``None``: the printer's."""
        return None

    def if_else(self, test, then_lines, else_lines):
        raise NotImplementedError  # pragma: no cover - abstract

    def assign(self, symbol, code):
        raise NotImplementedError  # pragma: no cover - abstract

    def select(self, test, then_code, else_code):
        """Code of the conditional expression ``test ? then_code : else_code``."""
        raise NotImplementedError  # pragma: no cover - abstract

    def clip(self, values):
        """The statements and the values of a leaf after the output clipping.

        An output with a finite bound has its value stored once in a local
        (``u0``, ...) and becomes ``lo if u < lo else (hi if u > hi else u)``
        on its finite sides, which is ``np.clip(u, lo, hi)`` for ``lo <= hi``
        and keeps a NaN value NaN (every comparison with NaN is false), where
        ``fmin``/``fmax`` or Python's ``max(lo, u)`` would return the bound.
        Without ``clip_bounds`` the values are returned unchanged.
        """
        if self.clip_bounds is None:
            return [], list(values)
        lines, out = [], []
        for o, (value, (lo, hi)) in enumerate(zip(values, self.clip_bounds, strict=True)):
            lo, hi = _clip_sides(lo, hi)
            if lo is None and hi is None:
                out.append(value)
                continue
            u = f"{self.clip_prefix}{o}"
            lines.append(self.assign(u, value))
            code = u
            if hi is not None:
                code = self.select(f"{u} > {self.number(hi)}", self.number(hi), code)
            if lo is not None:
                code = self.select(f"{u} < {self.number(lo)}", self.number(lo), code)
            out.append(code)
        return lines, out

    def leaf_return(self, values):
        """Return (or store) a leaf's output values, clipped by :meth:`clip`."""
        raise NotImplementedError  # pragma: no cover - abstract

    def prologue(self, n_features, features):
        """Copy the state into the locals ``x0, x1, ...``."""
        raise NotImplementedError  # pragma: no cover - abstract

    def nan_guard(self, n_features, n_outputs):
        """Return NaN when any input is NaN (every comparison with NaN is false)."""
        raise NotImplementedError  # pragma: no cover - abstract

    def leaf_programs(self, model, what):
        """``{leaf: program}`` that :meth:`leaf_lines` writes out (see :func:`_leaf_programs`)."""
        return _leaf_programs(model, what)

    def leaf_lines(self, node, program):
        """A leaf's statements: its temporaries, then its (clipped) return."""
        temps, outputs = program
        lines = [self.assign(sym, self.printer.doprint(expr)) for sym, expr in temps]
        return lines + self.leaf_return([_sum_code(terms, self) for terms in outputs])


class _PythonDialect(_Dialect):
    name = "Python"

    def __init__(self, clip_bounds=None):
        from sympy.printing.pycode import PythonCodePrinter

        self.clip_bounds = clip_bounds
        self.printer = _law_printer(PythonCodePrinter,
                                    {"fully_qualified_modules": True, "standard": "python3"}, self)

    def number(self, value):
        return repr(float(value))  # shortest decimal that parses back to the same double

    def fractional_power(self, base, exp):
        # ** of a negative float to a fractional power is a complex number in
        # Python; math.pow raises ValueError, as math does elsewhere.
        return f"math.pow({base}, {exp})"

    def if_else(self, test, then_lines, else_lines):
        return [f"if {test}:", *self._indent(then_lines), "else:", *self._indent(else_lines)]

    def _indent(self, lines):
        return [self.indent + line for line in lines]

    def assign(self, symbol, code):
        return f"{symbol} = {code}"

    def select(self, test, then_code, else_code):
        return f"({then_code} if {test} else {else_code})"

    def leaf_return(self, values):
        lines, values = self.clip(values)
        if len(values) == 1:
            return lines + [f"return {values[0]}"]
        return lines + [f"return ({', '.join(values)},)"]

    def prologue(self, n_features, features):
        return [f"x{j} = x[{j}]  # {_comment_safe(features[j])}" for j in range(n_features)]

    def nan_guard(self, n_features, n_outputs):
        # x != x holds only for NaN: one comparison per feature.
        nan = "math.nan" if n_outputs == 1 else "(" + ", ".join(["math.nan"] * n_outputs) + ",)"
        return ["if " + " or ".join(f"x{j} != x{j}" for j in range(n_features)) + ":",
                f"{self.indent}return {nan}"]


class _CDialect(_Dialect):
    name = "C"
    clip_prefix = f"{_C_PREFIX}u"

    def __init__(self, dtype, n_outputs, clip_bounds=None):
        from sympy.codegen.ast import float32, real
        from sympy.printing.c import C99CodePrinter

        self.dtype = dtype
        self.n_outputs = n_outputs
        self.clip_bounds = clip_bounds
        settings = {"type_aliases": {real: float32}} if dtype == "float" else {}
        self.printer = _law_printer(C99CodePrinter, settings, self)

    def _inf(self, negative):
        inf = "HUGE_VALF" if self.dtype == "float" else "HUGE_VAL"
        return f"(-{inf})" if negative else inf

    def number(self, value):
        value = float(value)
        if self.dtype == "double":
            if not np.isfinite(value):
                return self._inf(value < 0)
            return repr(value)
        with np.errstate(over="ignore"):
            f = np.float32(value)
        if np.isinf(f):
            return self._inf(f < 0)  # |value| > FLT_MAX: what float arithmetic gives
        return repr(float(f)) + "f"  # repr of the float32 value, parsed by C as that float

    def threshold(self, value):
        if self.dtype == "double":
            return self.number(value)
        # For float inputs, x >= t (in double) exactly when x >= the smallest
        # float not below t: round the threshold up, never to the nearest.
        with np.errstate(over="ignore"):
            f = np.float32(value)
            if float(f) < value:
                f = np.nextafter(f, np.float32(np.inf))
        if np.isinf(f):
            # t above FLT_MAX: only +inf goes right, as in double.
            return self._inf(f < 0)
        return repr(float(f)) + "f"

    def linear_form(self, cond):
        if self.dtype == "float" and cond.is_oblique:
            # An oblique form is computed in double, as predict computes it, so
            # that a float state takes the branch predict gives that state.
            return cond.format_form(lambda f: f"(double)x{f}", lambda a: repr(float(a)))
        return super().linear_form(cond)

    def condition(self, cond):
        if self.dtype == "float" and cond.is_oblique:
            return f"{self.linear_form(cond)} {RIGHT_OPERATOR} {repr(float(cond.threshold))}"
        return super().condition(cond)

    def floored_mod(self, a, b):
        return f"{_C_PREFIX}mod({a}, {b})"  # fmod truncates; the helper floors

    def if_else(self, test, then_lines, else_lines):
        ind = self.indent
        return [f"if ({test}) {{", *(ind + x for x in then_lines), "} else {",
                *(ind + x for x in else_lines), "}"]

    def assign(self, symbol, code):
        return f"const {self.dtype} {symbol} = {code};"

    def select(self, test, then_code, else_code):
        return f"({test} ? {then_code} : {else_code})"

    def leaf_return(self, values):
        lines, values = self.clip(values)
        if self.n_outputs == 1:
            return lines + [f"return {values[0]};"]
        return lines + [f"y[{o}] = {v};" for o, v in enumerate(values)] + ["return;"]

    def prologue(self, n_features, features):
        return [f"const {self.dtype} x{j} = x[{j}];" for j in range(n_features)]

    def nan_guard(self, n_features, n_outputs):
        test = " || ".join(f"isnan(x{j})" for j in range(n_features))
        if n_outputs == 1:
            return [f"if ({test}) return NAN;"]
        return [f"if ({test}) {{", *(f"{self.indent}y[{o}] = NAN;" for o in range(n_outputs)),
                f"{self.indent}return;", "}"]


class _FixedDialect(_Dialect):
    """Integer C of a :class:`~sktree_symbolic.export.fixed.FixedPointLaw`: no float, no division."""

    name = "C"

    def __init__(self, law):
        self.law = law
        self.printer = None

    def integer(self, value, bits=None):
        """A C literal of ``value`` in the arithmetic's (or a ``bits``-wide) type."""
        bits = bits or self.law.fmt.acc_bits
        value = int(value)
        if value == -(2 ** (bits - 1)):
            return f"(-INT{bits}_C({2 ** (bits - 1) - 1}) - 1)"
        return f"INT{bits}_C({value})"

    def condition(self, cond):
        return f"x{cond.feature} {RIGHT_OPERATOR} {self.integer(self.law.thresholds[cond.node])}"

    def if_else(self, test, then_lines, else_lines):
        return _CDialect.if_else(self, test, then_lines, else_lines)

    def prologue(self, n_features, features):
        acc = self.law.acc_type
        return [f"const {acc} x{j} = x[{j}];" for j in range(n_features)]

    def nan_guard(self, n_features, n_outputs):
        return []  # integers have no NaN

    def leaf_programs(self, model, what):
        return {leaf: self.law.leaves.get(leaf) for leaf in _leaf_ids(model.tree_)}

    def _store(self, values):
        io = self.law.io_type
        values = [f"({io}){v}" for v in values]
        if self.law.n_outputs == 1:
            return [f"return {values[0]};"]
        return [f"y[{o}] = {v};" for o, v in enumerate(values)] + ["return;"]

    def leaf_lines(self, node, prog):
        law, acc, n = self.law, self.law.acc_type, self.law.n
        if prog is None:
            return ["/* no integer state reaches this leaf */", *self._store(["0"] * law.n_outputs)]
        lines = [f"const {acc} {_C_PREFIX}d{j} = x{j} {'-' if prog.center[j] >= 0 else '+'} "
                 f"{self.integer(abs(prog.center[j]))};" for j in prog.variables]
        names = {}
        for j in prog.variables:
            e = [0] * law.n_features
            e[j] = 1
            names[tuple(e)] = f"{_C_PREFIX}d{j}"
        for k, (exps, parent, j) in enumerate(prog.monomials):
            names[exps] = f"{_C_PREFIX}m{k}"
            lines.append(f"const {acc} {names[exps]} = ({names[parent]} * {_C_PREFIX}d{j}) >> {n};")
        values = []
        for o, out in enumerate(prog.outputs):
            total = self.integer(out["const"])
            for B, exps in out["terms"]:
                total += f" + {self.integer(B)} * {names[exps]}"
            r = f"{_C_PREFIX}r{o}"
            lines.append(f"const {acc} {r} = ({total}) >> {out['F']};")
            lo, hi = (self.integer(v) for v in law.clip[o])
            values.append(f"({r} < {lo} ? {lo} : ({r} > {hi} ? {hi} : {r}))")
        return lines + self._store(values)


def _emit_function_body(model, dialect, what):
    """The statements of the one-state function, unindented, and the leaf programs.

    One walk of the tree: a branching node becomes ``if (right test) {right}
    else {left}``, a leaf its temporaries and its return.
    """
    tree = model.tree_
    programs = dialect.leaf_programs(model, what)

    def on_leaf(node, path):
        return dialect.leaf_lines(node, programs[node])

    def on_split(cond, left, right, path):
        return dialect.if_else(dialect.condition(cond), right, left)

    n_features = model.n_features_in_
    lines = (dialect.prologue(n_features, _feature_names(model))
             + dialect.nan_guard(n_features, tree.n_outputs)
             + walk(tree, on_leaf, on_split))
    return lines, programs


def _monomial_indices(model, what):
    """Each used basis function as the inputs it multiplies: ``{k: (j, j, ...)}`` (empty: 1).

    The table layout computes a term as ``c * (x_a * x_b * ...)``, the product
    first, as ``predict`` does; it needs every used basis function to be a
    monomial with coefficient 1 (the ``linear``, ``polynomial`` and ``cubic``
    presets).
    """
    syms = _code_symbols(model.n_features_in_)
    exprs = _basis_expressions(model, syms, what)
    coef = model.tree_.coef3[model.tree_.is_leaf]
    out = {}
    for k in np.flatnonzero(np.any(coef != 0, axis=(0, 1))):
        powers = sympy.Poly(exprs[k], *syms).terms() if exprs[k].is_polynomial(*syms) else None
        if not powers or len(powers) != 1 or powers[0][1] != 1:
            raise ValueError(
                f'layout="table" needs every used basis function to be a product of inputs (the '
                f"linear, polynomial and cubic presets); basis function {k} is {exprs[k]}. Use "
                'layout="unrolled".'
            )
        out[int(k)] = tuple(j for j, e in enumerate(powers[0][0]) for _ in range(e))
    return out


def _table_nodes(tree):
    """The table layout's numbering: ``(inner, leaves, child, child_type)``.

    Branches are numbered ``0, 1, ...`` in node order and leaves ``~0, ~1, ...``
    (negative), so ``child(node)`` is one signed index that the C loop follows
    until it turns negative; ``child_type`` is the smallest C type that holds it.
    """
    inner = [int(v) for v in np.flatnonzero(~tree.is_leaf)]
    leaves = _leaf_ids(tree)
    inner_index = {node: i for i, node in enumerate(inner)}
    leaf_index = {node: i for i, node in enumerate(leaves)}

    def child(node):
        node = int(node)
        return inner_index[node] if node in inner_index else ~leaf_index[node]

    child_type = "int8_t" if len(inner) < 128 and len(leaves) <= 128 else "int16_t"
    return inner, leaves, child, child_type


def _table_body(model, dialect, what):
    """The one-state function as tables walked by two loops: the tree, then the leaf's terms.

    ``sks_node`` holds per branching node the feature, the threshold and the
    two children (a branching node's index, or ``~leaf`` for a leaf);
    ``sks_coef`` / ``sks_var`` every term of every leaf and output (``var``:
    the inputs it multiplies, ``0`` for the constant 1 and ``j + 1`` for
    ``x[j]``), in the basis's order, with ``sks_first`` the start of each
    leaf's and output's run. Same routing and same rounding as the unrolled
    code: the product first, then the coefficient, summed in the basis's order.

    Returns ``(declarations, body)``: file-scope lines and the function's lines.
    """
    tree = model.tree_
    if np.any(tree.is_oblique):
        raise ValueError('layout="table" supports axis-aligned splits only; use layout="unrolled".')
    mono = _monomial_indices(model, what)
    degree = max([len(v) for v in mono.values()] + [1])
    T, n_out, p = dialect.dtype, tree.n_outputs, model.n_features_in_
    inner, leaves, child, child_type = _table_nodes(tree)
    decl = []
    if inner:
        decl += [f"static const struct {{ {T} threshold; {child_type} child[2]; uint8_t feature; }} "
                 f"{_C_PREFIX}node[{len(inner)}] = {{"]
        for node in inner:
            decl.append(f"    {{{dialect.threshold(tree.threshold[node])}, "
                        f"{{{child(tree.children_left[node])}, {child(tree.children_right[node])}}}, "
                        f"{int(tree.feature[node])}}},")
        decl.append("};")
    coefs, variables, first = [], [], [0]
    for leaf in leaves:
        for o in range(n_out):
            for k, c in enumerate(tree.coef3[leaf, o]):
                if c != 0:
                    coefs.append(dialect.number(c))
                    idx = [j + 1 for j in mono[k]]
                    variables.append(idx + [0] * (degree - len(idx)))
            first.append(len(coefs))
    index_type = "uint8_t" if len(coefs) < 256 else "uint16_t"
    decl += [f"static const {index_type} {_C_PREFIX}first[{len(first)}] = {{{', '.join(map(str, first))}}};"]
    if coefs:
        decl += [f"static const {T} {_C_PREFIX}coef[{len(coefs)}] = {{", *(f"    {c}," for c in coefs), "};",
                 f"static const uint8_t {_C_PREFIX}var[{len(coefs)}][{degree}] = {{",
                 *(f"    {{{', '.join(map(str, v))}}}," for v in variables), "};"]
    one = dialect.number(1.0)
    body = [f"for (int j = 0; j < {p}; ++j) {{",
            "    if (isnan(x[j])) {",
            *((f"        y[{o}] = NAN;" for o in range(n_out)) if n_out > 1 else ()),
            f"        return{' NAN' if n_out == 1 else ''};",
            "    }",
            "}"]
    if inner:
        body += [f"int {_C_PREFIX}n = 0;",
                 f"while ({_C_PREFIX}n >= 0) {{",
                 f"    const int f = {_C_PREFIX}node[{_C_PREFIX}n].feature;",
                 f"    {_C_PREFIX}n = {_C_PREFIX}node[{_C_PREFIX}n].child[x[f] {RIGHT_OPERATOR} "
                 f"{_C_PREFIX}node[{_C_PREFIX}n].threshold];",
                 "}",
                 f"const int {_C_PREFIX}leaf = ~{_C_PREFIX}n;"]
    else:
        body += [f"const int {_C_PREFIX}leaf = 0;"]
    # index 0 is the constant 1 (no copy of the state on the stack), j + 1 is x[j]
    factors = [f"({_C_PREFIX}var[k][{d}] ? x[{_C_PREFIX}var[k][{d}] - 1] : {one})" for d in range(degree)]
    product = " * ".join(factors)
    body += [f"{T} {_C_PREFIX}acc[{n_out}];",
             f"for (int o = 0; o < {n_out}; ++o) {{",
             f"    {T} s = {dialect.number(0.0)};",
             f"    for (int k = {_C_PREFIX}first[{_C_PREFIX}leaf * {n_out} + o]; "
             f"k < {_C_PREFIX}first[{_C_PREFIX}leaf * {n_out} + o + 1]; ++k) {{",
             f"        const {T} phi = {product};",
             f"        s = s + {_C_PREFIX}coef[k] * phi;" if coefs else "",
             "    }",
             f"    {_C_PREFIX}acc[o] = s;",
             "}"]
    body += dialect.leaf_return([f"{_C_PREFIX}acc[{o}]" for o in range(n_out)])
    return decl, [line for line in body if line != ""]


def _fixed_table_body(model, dialect, what):
    """The fixed-point program of :class:`_FixedDialect` as tables walked by loops.

    Per leaf: its centre (``sks_centre``), its monomials (``sks_mono``: the
    slot of the factor already computed and the input it is multiplied by,
    then ``>> n``), and per output the constant and the shift
    (``sks_out``) and the terms (``sks_coef``, ``sks_slot``). Slots ``0 ..
    p-1`` hold ``d_j = x_j - centre_j``, the next ones the leaf's monomials.
    Integer arithmetic without overflow is exact in any order, so the
    results are those of the unrolled code and of ``FixedPointLaw.evaluate``.
    """
    law = dialect.law
    tree = model.tree_
    acc, io, n = law.acc_type, law.io_type, law.n
    p, n_out = law.n_features, law.n_outputs
    lit = dialect.integer
    inner, leaves, child, child_type = _table_nodes(tree)
    # a threshold beyond the format still fits the arithmetic's type
    thr_type = "int32_t" if law.fmt.acc_bits == 32 else "int64_t"
    decl = []
    if inner:
        decl += [f"static const struct {{ {thr_type} threshold; {child_type} child[2]; uint8_t feature; }} "
                 f"{_C_PREFIX}node[{len(inner)}] = {{"]
        for node in inner:
            t = min(max(law.thresholds[node], law.fmt.lo), law.fmt.hi + 1)
            decl.append(f"    {{{lit(t, 64 if thr_type == 'int64_t' else 32)}, "
                        f"{{{child(tree.children_left[node])}, {child(tree.children_right[node])}}}, "
                        f"{int(tree.feature[node])}}},")
        decl.append("};")
    centres, monos, mono_first, outs, coefs, slots, first = [], [], [0], [], [], [], [0]
    n_slots = p
    for leaf in leaves:
        prog = law.leaves.get(leaf)
        if prog is None:  # unreachable: outputs 0 (constant 0, shift 1)
            centres.append([0] * p)
            mono_first.append(len(monos))
            for _ in range(n_out):
                outs.append((0, 1))
                first.append(len(coefs))
            continue
        centres.append([int(c) for c in prog.center])
        slot = {}
        for j in range(p):
            e = [0] * p
            e[j] = 1
            slot[tuple(e)] = j
        for k, (exps, parent, j) in enumerate(prog.monomials):
            slot[exps] = p + k
            monos.append((slot[parent], j))
        n_slots = max(n_slots, p + len(prog.monomials))
        mono_first.append(len(monos))
        for out in prog.outputs:
            outs.append((out["const"], out["F"]))
            for B, exps in out["terms"]:
                coefs.append(B)
                slots.append(slot[exps])
            first.append(len(coefs))
    index = "uint8_t" if max(len(coefs), len(monos)) < 256 else "uint16_t"
    decl += [f"static const {io} {_C_PREFIX}centre[{len(leaves)}][{p}] = {{",
             *(f"    {{{', '.join(lit(c, law.fmt.io_bits) for c in row)}}}," for row in centres), "};",
             f"static const struct {{ {acc} constant; uint8_t shift; }} {_C_PREFIX}out[{len(outs)}] = {{",
             *(f"    {{{lit(c)}, {F}}}," for c, F in outs), "};",
             f"static const {index} {_C_PREFIX}first[{len(first)}] = {{{', '.join(map(str, first))}}};"]
    if monos:
        decl += [f"static const {index} {_C_PREFIX}mono_first[{len(mono_first)}] = "
                 f"{{{', '.join(map(str, mono_first))}}};",
                 f"static const uint8_t {_C_PREFIX}mono[{len(monos)}][2] = {{",
                 *(f"    {{{a}, {b}}}," for a, b in monos), "};"]
    if coefs:
        decl += [f"static const {acc} {_C_PREFIX}coef[{len(coefs)}] = {{",
                 *(f"    {lit(B)}," for B in coefs), "};",
                 f"static const uint8_t {_C_PREFIX}slot[{len(coefs)}] = {{{', '.join(map(str, slots))}}};"]
    body = []
    if inner:
        body += [f"int {_C_PREFIX}n = 0;",
                 f"while ({_C_PREFIX}n >= 0) {{",
                 f"    const int f = {_C_PREFIX}node[{_C_PREFIX}n].feature;",
                 f"    {_C_PREFIX}n = {_C_PREFIX}node[{_C_PREFIX}n].child[x[f] >= "
                 f"{_C_PREFIX}node[{_C_PREFIX}n].threshold];",
                 "}",
                 f"const int {_C_PREFIX}leaf = ~{_C_PREFIX}n;"]
    else:
        body += [f"const int {_C_PREFIX}leaf = 0;"]
    body += [f"{acc} {_C_PREFIX}d[{n_slots}];",
             f"for (int j = 0; j < {p}; ++j) {{",
             f"    {_C_PREFIX}d[j] = ({acc})x[j] - {_C_PREFIX}centre[{_C_PREFIX}leaf][j];",
             "}"]
    if monos:
        body += [f"for (int k = {_C_PREFIX}mono_first[{_C_PREFIX}leaf], s = {p}; "
                 f"k < {_C_PREFIX}mono_first[{_C_PREFIX}leaf + 1]; ++k, ++s) {{",
                 f"    {_C_PREFIX}d[s] = ({_C_PREFIX}d[{_C_PREFIX}mono[k][0]] * "
                 f"{_C_PREFIX}d[{_C_PREFIX}mono[k][1]]) >> {n};",
                 "}"]
    body += [f"{acc} {_C_PREFIX}r[{n_out}];",
             f"for (int o = 0; o < {n_out}; ++o) {{",
             f"    const int i = {_C_PREFIX}leaf * {n_out} + o;",
             f"    {acc} a = {_C_PREFIX}out[i].constant;"]
    if coefs:
        body += [f"    for (int k = {_C_PREFIX}first[i]; k < {_C_PREFIX}first[i + 1]; ++k) "
                 f"a += {_C_PREFIX}coef[k] * {_C_PREFIX}d[{_C_PREFIX}slot[k]];"]
    body += [f"    {_C_PREFIX}r[o] = a >> {_C_PREFIX}out[i].shift;", "}"]
    values = []
    for o in range(n_out):
        lo, hi = (lit(v) for v in law.clip[o])
        r = f"{_C_PREFIX}r[{o}]"
        values.append(f"({r} < {lo} ? {lo} : ({r} > {hi} ? {hi} : {r}))")
    return decl, body + dialect._store(values)


def _indented(lines, dialect, depth=1):
    return [dialect.indent * depth + line for line in lines]


# ---------------------------------------------------------------- Python
def _python_globals(source):
    """Names the generated module's function loads as globals (``math``, builtins)."""
    module = compile(source, "<generated>", "exec")
    names = set()
    for const in module.co_consts:
        if hasattr(const, "co_code"):
            names.update(ins.argval for ins in dis.get_instructions(const)
                         if ins.opname == "LOAD_GLOBAL")
    return names


def to_python(model, function_name="control_law"):
    """Source of one dependency-free Python function computing the law for one state.

    The function ``function_name(x)`` takes one state as a sequence of floats
    (``x[0]``, ``x[1]``, ... in the order of the training columns) and
    returns a float, or a tuple of ``n_outputs_`` floats. It uses only the
    standard library's ``math`` (imported at the top of the source), routes
    with nested ``if`` statements exactly as ``predict`` does (right when
    ``x[f] >= threshold``, or ``a0*x0 + a1*x1 + ... >= threshold`` at an
    oblique split, summed in the order ``predict`` sums it), returns ``nan`` (or a tuple of them) when any
    input is NaN, and agrees with ``predict`` to the last few bits.

    Inputs outside the training range are extrapolated (the outermost leaves'
    expressions). A model with output clipping (``clip_bounds_`` not
    ``None``) returns ``clip(tree(x), lower, upper)`` as ``predict`` does:
    each leaf stores an output in a local ``u0``, ... and returns
    ``lo if u0 < lo else (hi if u0 > hi else u0)`` on its finite sides only,
    which keeps a NaN value NaN. Where a basis function is undefined (``1/x``
    at 0, ``exp`` overflowing, a fractional power of a negative number)
    ``math`` raises ``ZeroDivisionError``, ``OverflowError`` or
    ``ValueError``.

    Parameters
    ----------
    model : SymbolicTreeRegressor
        A fitted estimator whose basis has sympy expressions.
    function_name : str, default="control_law"
        Name of the generated function: an identifier, not a keyword, and
        not a name the generated module uses itself (``math``, or a builtin
        it calls such as ``abs``).

    Returns
    -------
    source : str
        Python source: ``import math`` and the function definition. Pass it
        to :func:`compile_python` to get the callable, or write it to a file.

    Raises
    ------
    ValueError
        If the basis has no sympy expressions or ``function_name`` is not
        usable.

    Examples
    --------
    >>> import numpy as np
    >>> from sktree_symbolic import SymbolicTreeRegressor
    >>> from sktree_symbolic.export import compile_python
    >>> X = np.linspace(0, 2, 12).reshape(-1, 1)
    >>> y = np.where(X[:, 0] < 1, 2 * X[:, 0], 3.0)
    >>> model = SymbolicTreeRegressor(max_depth=1, basis="linear", coef_penalty=0).fit(X, y)
    >>> law = compile_python(model.to_python())
    >>> law([0.5]), law([1.5])
    (1.0, 3.0)
    """
    check_is_fitted(model, "tree_")
    _check_identifier(function_name, "Python")
    bounds = _clip_bounds(model)
    dialect = _PythonDialect(bounds)
    n_features, n_outputs = model.n_features_in_, model.tree_.n_outputs
    body, _ = _emit_function_body(model, dialect, "to_python")
    out_doc = "a float" if n_outputs == 1 else f"a tuple of {n_outputs} floats"
    if bounds is None:
        range_doc = ["    extrapolated (no clipping)."]
    else:
        range_doc = ["    extrapolated, and the result is clipped (a NaN stays NaN):",
                     *(f"    {line}" for line in _clip_lines(bounds, n_outputs, repr))]
    lines = [
        "import math",
        "",
        "",
        f"def {function_name}(x):",
        '    """Control law of a symbolic decision tree, generated by sktree-symbolic.',
        "",
        f"    x: one state, a sequence of {n_features} float(s) in the training columns' order.",
        f"    Returns {out_doc}. A state goes right at a split when its test (x[f], or",
        "    a weighted sum of the x[f] for an oblique split) is >= the threshold;",
        "    NaN in any input gives NaN; inputs outside the training range are",
        *range_doc,
        '    """',
        *_indented(body, dialect),
    ]
    source = "\n".join(lines) + "\n"
    used = _python_globals(source)
    if function_name in used:
        raise ValueError(
            f"function_name={function_name!r} is not usable in the generated Python code: the "
            f"code uses that name itself (it uses {sorted(used)}). Choose another name."
        )
    return source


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


# ---------------------------------------------------------------- C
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
    dtype : str
        ``"double"``, ``"float"`` (the C type of inputs, outputs and
        arithmetic) or a fixed-point format (``"q15"``, ``"q31"``, ...).
    n_features, n_outputs : int
        Lengths of one state and one action.
    fixed : FixedPointLaw or None
        For a fixed-point ``dtype``: the integer program, its scaling
        (``quantize`` / ``dequantize``), its Python model (``evaluate``) and
        its certified error (``bound``, ``bound_away``).
    """

    source: str
    header: str
    function_name: str
    batch_name: str
    dtype: str
    n_features: int
    n_outputs: int
    fixed: object = None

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


def _c_mod_helper(T):
    f = "f" if T == "float" else ""
    return (
        f"/* x % y of numpy and Python (floored: the sign of y); fmod truncates. */\n"
        f"static {T} {_C_PREFIX}mod({T} a, {T} b)\n{{\n"
        f"    {T} m = fmod{f}(a, b);\n"
        "    if (m != 0) {\n"
        "        if ((b < 0) != (m < 0)) m += b;\n"
        "    } else {\n"
        f"        m = copysign{f}(0, b);\n"
        "    }\n"
        "    return m;\n}\n\n"
    )


def to_c(model, function_name="control_law", dtype="double", box=None, layout="unrolled"):
    """Generate a self-contained C99 function (and header) computing the law.

    The code has the splits as nested ``if`` statements following the
    routing rule exactly (right when ``x[f] >= threshold``) and each leaf as
    a sum of terms; it allocates nothing and needs only libm. NaN in any
    input gives NaN in every output. Inputs outside the training range are
    extrapolated; where a basis function is undefined the result is ``inf``
    or ``nan``. A model with output clipping (``clip_bounds_`` not ``None``)
    returns ``clip(tree(x), lower, upper)`` as ``predict`` does, in the
    one-state function and the batch entry point alike: each leaf stores an
    output in ``sks_u0``, ... and returns ``sks_u0 < lo ? lo : (sks_u0 > hi ?
    hi : sks_u0)`` on its finite sides only (comparisons, not ``fmin`` /
    ``fmax``, which would turn a NaN into the bound; with ``"float"`` the
    bounds are the nearest floats). Do not compile it with ``-ffast-math``:
    that removes the NaN checks and changes the rounding.

    The law itself is a ``static`` function; the public one-state function
    and the batch entry point both call it, so a ``function_name`` that some
    other library also defines (``time``, ``index``) cannot divert the batch
    loop to that library's function.

    Parameters
    ----------
    model : SymbolicTreeRegressor
        A fitted estimator whose basis has sympy expressions.
    function_name : str, default="control_law"
        Name of the one-state function; the batch entry point is
        ``<function_name>_batch``. Must be a C identifier that is not a C
        or C++ keyword, not declared by ``<math.h>``, ``<stddef.h>`` or
        ``<stdlib.h>`` (``exp``, ``abs``, ``size_t``, ``NAN``, ...), not an
        identifier of the generated code (``x``, ``y``, ``X``, ``Y``, ``n``,
        ``i``, ``x0``, ..., ``t0``, ..., ``sks_*``) and not reserved to the
        C implementation (``__*``, ``_[A-Z]*``).
    dtype : {"double", "float", "q15", "q31", "q<n>"}, default="double"
        C type used throughout. ``"double"`` agrees with ``predict`` to about
        1e-15 relative; ``"float"`` (``expf`` etc., ``f`` literals) to about
        1e-6 relative. With ``"float"`` the thresholds are rounded up to the
        next float, so a float state takes the branch ``predict`` gives
        that same (float) state; a threshold above the largest float becomes
        ``HUGE_VALF`` (only ``+inf`` goes right). An oblique split's form is
        computed in double even then (so that it routes as ``predict``).

        ``"q15"``, ``"q31"`` or ``"q<n>"`` (``1 <= n <= 31``): fixed point
        Q0.n over ``box``, integers only (no floating point, no division,
        ``<stdint.h>``; ``int16_t`` in and out with ``int32_t`` arithmetic for
        q15, ``int32_t`` and ``int64_t`` for q31). Inputs and outputs are the
        scaled integers of :class:`~sktree_symbolic.export.FixedPointLaw`
        (``code.fixed.quantize`` / ``dequantize``); the formats are chosen
        per leaf and output so that nothing overflows over the box, output
        clipping is applied in integers, and outputs saturate to the format.
        Only polynomial leaves (products and integer powers of the inputs)
        and axis-aligned splits are accepted; a basis function using
        ``exp``, ``sin``, a division, ... is refused with a ``ValueError``
        naming it. ``code.fixed.bound`` is the certified error against the
        law over the box (see :mod:`sktree_symbolic.export.fixed`).
    box : array-like of shape (n_features, 2), optional
        ``(lower, upper)`` per feature: the states a fixed-point law covers.
        Required by the fixed-point dtypes, refused by the others.
    layout : {"unrolled", "table"}, default="unrolled"
        ``"unrolled"``: nested ``if`` statements and one expression per leaf
        (fastest). ``"table"``: the tree and the terms as ``const`` arrays
        walked by loops, much smaller for large laws (flash on a
        microcontroller) and a few times slower, with the same routing and
        results as ``"unrolled"``; for ``double`` and ``float`` it needs
        axis-aligned splits and a basis of monomials (the ``linear``,
        ``polynomial``, ``cubic`` presets), for fixed point nothing more.

    Returns
    -------
    code : CCode
        ``.source``, ``.header``, the function names and sizes; ``.write(dir)``
        saves both files; :func:`compile_c` builds and loads it.

    Raises
    ------
    ValueError
        If the basis has no sympy expressions, ``dtype`` is unknown or
        ``function_name`` is not usable (the message says why).

    Examples
    --------
    >>> import numpy as np
    >>> from sktree_symbolic import SymbolicTreeRegressor
    >>> X = np.linspace(0, 2, 12).reshape(-1, 1)
    >>> y = np.where(X[:, 0] < 1, 2 * X[:, 0], 3.0)
    >>> model = SymbolicTreeRegressor(max_depth=1, basis="linear", coef_penalty=0).fit(X, y)
    >>> code = model.to_c()
    >>> for line in code.header.splitlines():
    ...     if line.startswith(("double", "void")):
    ...         print(line)
    double control_law(const double *x);
    void control_law_batch(const double *X, double *Y, size_t n);
    """
    from .fixed import fixed_point_law, parse_fixed_dtype

    check_is_fitted(model, "tree_")
    _check_identifier(function_name, "C")
    fmt = parse_fixed_dtype(dtype)
    if dtype not in ("double", "float") and fmt is None:
        raise ValueError(f'dtype must be "double" or "float", or a fixed-point format "q15", "q31" '
                         f'or "q<n>"; got {dtype!r}.')
    if fmt is not None and box is None:
        raise ValueError(f"dtype={dtype!r} needs box=[(lower, upper), ...] per feature: the states the "
                         "fixed-point law must cover (its scaling and error bound are over that box).")
    if fmt is None and box is not None:
        raise ValueError(f"box is used by the fixed-point dtypes only; dtype={dtype!r} takes none.")
    if layout not in ("unrolled", "table"):
        raise ValueError(f'layout must be "unrolled" or "table"; got {layout!r}.')
    batch_name = f"{function_name}_batch"
    tree = model.tree_
    n_features, n_outputs = model.n_features_in_, tree.n_outputs
    bounds = _clip_bounds(model)
    fixed = None
    if fmt is None:
        dialect = _CDialect(dtype, n_outputs, bounds)
        T = dtype
    else:
        fixed = fixed_point_law(model, box, dtype)
        dialect = _FixedDialect(fixed)
        T = fixed.io_type
    tables = []
    if layout == "table":
        table = _table_body if fixed is None else _fixed_table_body
        tables, body = table(model, dialect, "to_c")
        programs = {}
    else:
        body, programs = _emit_function_body(model, dialect, "to_c")
    features = _feature_names(model)
    single = n_outputs == 1
    evaluator = f"{_C_PREFIX}law"
    if single:
        signature = f"{T} {function_name}(const {T} *x)"
        static_signature = f"static {T} {evaluator}(const {T} *x)"
        public_body = f"    return {evaluator}(x);"
        batch_body = f"        Y[i] = {evaluator}(X + i * {n_features});"
    else:
        signature = f"void {function_name}(const {T} *x, {T} *y)"
        static_signature = f"static void {evaluator}(const {T} *x, {T} *y)"
        public_body = f"    {evaluator}(x, y);"
        batch_body = f"        {evaluator}(X + i * {n_features}, Y + i * {n_outputs});"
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
        + (_float_routing_doc(bounds, n_outputs) if fixed is None
           else _fixed_routing_doc(bounds, n_outputs) + _fixed_doc(fixed))
        + " */\n"
    )
    guard = f"SKTREE_SYMBOLIC_{function_name.upper()}_H"
    header = (
        f"#ifndef {guard}\n#define {guard}\n\n#include <stddef.h>\n"
        + ("" if fixed is None else "#include <stdint.h>\n")
        + f"\n{doc}\n"
        "#ifdef __cplusplus\nextern \"C\" {\n#endif\n\n"
        f"{signature};\n{batch_signature};\n\n"
        "#ifdef __cplusplus\n}\n#endif\n\n"
        f"#endif /* {guard} */\n"
    )
    uses_mod = fixed is None and any(
        expr.has(sympy.Mod) for temps, outputs in programs.values()
        for expr in [e for _, e in temps] + [e for terms in outputs for _, e in terms])
    includes = ("#include <math.h>\n#include <stddef.h>\n\n" + ("#include <stdint.h>\n\n" if tables else "")
                if fixed is None else
                "#include <stddef.h>\n#include <stdint.h>\n\n"
                "/* The code needs >> of a negative value to be arithmetic (gcc, clang, armcc). */\n"
                f"typedef char {_C_PREFIX}arithmetic_shift[((-1) >> 1) == -1 ? 1 : -1];\n\n")
    source = (
        f"{doc}\n{includes}"
        + ("\n".join(tables) + "\n\n" if tables else "")
        + (_c_mod_helper(T) if uses_mod else "")
        + f"{static_signature}\n{{\n" + "\n".join(_indented(body, dialect)) + "\n}\n\n"
        f"{signature}\n{{\n{public_body}\n}}\n\n"
        f"{batch_signature}\n{{\n"
        "    for (size_t i = 0; i < n; ++i) {\n"
        f"{batch_body}\n"
        "    }\n}\n"
    )
    return CCode(source=source, header=header, function_name=function_name,
                 batch_name=batch_name, dtype=dtype, n_features=n_features, n_outputs=n_outputs,
                 fixed=fixed)


def _float_routing_doc(bounds, n_outputs):
    return (
        " * A state goes right at a split when its test (x[f], or a weighted sum of\n"
        " * the x[f] for an oblique split) is >= the threshold. NaN in any input\n"
        + (
            " * gives NaN. Inputs outside the training range are extrapolated (no\n"
            " * clipping)."
            if bounds is None else
            " * gives NaN. Inputs outside the training range are extrapolated, and\n"
            " * the result is clipped (a NaN stays NaN):\n"
            + "".join(f" *   {line}\n" for line in _clip_lines(bounds, n_outputs, repr))
            + " *"
        )
        + " Compile as C99 and link with -lm; not with -ffast-math\n"
        " * (it removes the NaN checks).\n"
    )


def _fixed_routing_doc(bounds, n_outputs):
    return (
        " * A state goes right at a split when x[f] >= the (integer) threshold.\n"
        " * Integers have no NaN: check measurements before quantising them; a\n"
        " * state outside the box below is saturated to it when quantised.\n"
        + ("" if bounds is None else " * The result is clipped:\n"
           + "".join(f" *   {line}\n" for line in _clip_lines(bounds, n_outputs, repr)))
        + " *"
    )


def _fixed_doc(law):
    """The header comment's lines on a fixed-point law's scaling and certified error."""
    n = law.n
    lines = [f" Fixed point Q0.{n} ({law.io_type} in and out, {law.acc_type}",
             " * arithmetic, no floating point, no division). Over the box",
             " * it was designed for:"]
    for j, (lo, hi) in enumerate(law.box):
        c, h = float(law.input_center[j]), float(law.input_scale[j])
        lines.append(f" *   x[{j}] in [{float(lo)!r}, {float(hi)!r}]: state = {c!r} + {h!r} * x[{j}] / 2^{n}")
    for o in range(law.n_outputs):
        target = "y" if law.n_outputs == 1 else f"y[{o}]"
        c, s = float(law.output_center[o]), float(law.output_scale[o])
        lines.append(f" *   {target}: action = {c!r} + {s!r} * {target} / 2^{n}, certified |error| <= "
                     f"{law.bound_away[o]:.3g} away from")
        lines.append(f" *     split thresholds, <= {law.bound[o]:.3g} over the whole box")
    return "\n".join(lines) + "\n"
