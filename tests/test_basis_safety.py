"""A FunctionBasis string is read, never run (issue 28, item 1).

``sympy.sympify`` evaluates Python: a basis string could write files or list
directories before any whitelist saw the result. These tests watch for any
evaluation while strings are parsed (``builtins.__import__``, ``eval``,
``exec``, ``compile``, ``open`` and file-system functions patched to record
and raise), fuzz the parser with random and hostile strings, check that every
string accepted before parses to the same sympy expression as ``sympify``
gave, and that pickled or tampered fitted models never parse their strings.
The package has no JSON (or other text) file format that carries a law or
basis strings; the pickle is the only persisted form.
"""

import builtins
import contextlib
import os
import pathlib
import pickle
import re
import sys

import numpy as np
import pytest
import sympy
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sktree_symbolic import FunctionBasis, PaperBasis, SymbolicTreeRegressor
from sktree_symbolic._formula import check_supported
from sktree_symbolic._range import expression_range
from sktree_symbolic.basis import _CONSTANTS, _PAPER_FUNCTIONS, _X, ACCEPTED_FUNCTIONS, _parse_function
from sktree_symbolic.export import compile_python, export_text, to_c, to_latex, to_python, to_sympy

WRITE_FILE = "__import__('pathlib').Path('pwned').write_text('x')"
LIST_ROOT = "x + 0*len(__import__('os').listdir('/'))"
ACCEPTED = ", ".join(sorted(ACCEPTED_FUNCTIONS))

# Module names whose import during parsing would mean the string is being run.
_DANGEROUS = {"os", "posix", "nt", "pathlib", "subprocess", "shutil", "socket", "ctypes", "runpy",
              "importlib", "builtins", "sys", "io", "pickle", "marshal", "code", "pty"}
# Python's import machinery (frozen: _frozen_importlib*) and importlib.metadata: they list the
# directories of sys.path and run the code objects of module files when a module is imported late.
_IMPORT_MACHINERY = ("importlib.", "_frozen_importlib")


class _Ran(Exception):
    """Something a parser must never do happened."""


def _refuse(seen, what):
    def refused(*args, **kwargs):
        seen.append(f"{what}{args!r}"[:200])
        raise _Ran(what)

    return refused


def _refuse_unless_importing(seen, what, real):
    """Like _refuse, but let Python's import machinery list the directories of sys.path
    (a fit may import a module for the first time)."""
    refused = _refuse(seen, what)

    def guarded(*args, **kwargs):
        if sys._getframe(1).f_globals.get("__name__", "").startswith(_IMPORT_MACHINERY):
            return real(*args, **kwargs)
        return refused(*args, **kwargs)

    return guarded


@contextlib.contextmanager
def nothing_runs():
    """Record (and refuse) every way a string could be run while the block executes.

    ``eval``, ``exec``, ``compile``, ``open`` and the file-system calls raise;
    ``__import__`` is allowed only from sympy's and mpmath's own modules (sympy
    imports lazily inside its functions) and never of a module that reaches
    the system. A string run by ``eval`` has no module of its own, so any import
    it makes is caught.
    """
    seen = []
    real_import = builtins.__import__

    def guarded_import(name, globals=None, locals=None, fromlist=(), level=0):
        caller = sys._getframe(1)
        module = caller.f_globals.get("__name__", "")
        from_file = not caller.f_code.co_filename.startswith("<")
        internal = (module.startswith(("sympy.", "mpmath")) and from_file
                    or module.startswith(_IMPORT_MACHINERY))
        if not internal or name.partition(".")[0] in _DANGEROUS:
            seen.append(f"__import__({name!r}) from {module or caller.f_code.co_filename!r}")
            raise _Ran(seen[-1])
        return real_import(name, globals, locals, fromlist, level)

    def module_loader(real, what):
        # Python's import machinery runs a module's code object read from its file; a
        # string is never let through.
        refused = _refuse(seen, what)

        def guarded(source, *args, **kwargs):
            module = sys._getframe(1).f_globals.get("__name__", "")
            if (module.startswith(_IMPORT_MACHINERY) and not isinstance(source, (str, bytes))
                    and not source.co_filename.startswith("<")):
                return real(source, *args, **kwargs)
            return refused(source, *args, **kwargs)

        return guarded

    patches = {(builtins, "__import__"): guarded_import,
               (builtins, "exec"): module_loader(builtins.exec, "exec")}
    for name in ("eval", "compile", "open", "breakpoint", "input"):
        patches[builtins, name] = _refuse(seen, name)
    for name in ("listdir", "scandir", "system", "popen", "remove", "unlink", "mkdir", "open"):
        patches[os, name] = _refuse(seen, f"os.{name}")
    for name in ("write_text", "write_bytes", "open", "touch", "unlink", "iterdir"):
        patches[pathlib.Path, name] = _refuse(seen, f"Path.{name}")
    saved = {key: getattr(*key) for key in patches}
    for (obj, name), value in patches.items():
        setattr(obj, name, value)
    try:
        yield seen
    finally:
        for (obj, name), value in saved.items():
            setattr(obj, name, value)


@contextlib.contextmanager
def no_string_is_parsed():
    """Record every call of sympy's string parser (what ``sympify(str)`` runs) and every
    ``eval``; ``exec`` stays, as ``lambdify`` and ``compile_python`` use it on generated code."""
    import sympy.parsing.sympy_parser as sympy_parser

    seen = []
    saved = sympy_parser.parse_expr, builtins.eval
    sympy_parser.parse_expr = _refuse(seen, "parse_expr")
    builtins.eval = _refuse(seen, "eval")
    try:
        yield seen
    finally:
        sympy_parser.parse_expr, builtins.eval = saved


def _parse_watched(text):
    """``_parse_function(text)`` with nothing allowed to run: the expression or the ValueError."""
    with nothing_runs() as seen:
        try:
            result = _parse_function(text)
        except ValueError as exc:
            result = exc
    assert seen == [], f"parsing {text!r} ran {seen}"
    return result


def _sympify(text):
    """What FunctionBasis gave before (sympify), for strings of the grammar's own tokens only."""
    return sympy.sympify(text, locals={"x": _X, **ACCEPTED_FUNCTIONS})


_HEADS = (sympy.Add, sympy.Mul, sympy.Pow, sympy.Mod, sympy.Number,
          *(f for f in ACCEPTED_FUNCTIONS.values() if isinstance(f, type)))


def _assert_is_a_formula_in_x(expr, text):
    assert isinstance(expr, sympy.Expr), (text, expr)
    for node in sympy.preorder_traversal(expr):
        assert node == _X or node in (sympy.pi, sympy.E) or isinstance(node, _HEADS), (text, node)


# Warm sympy's lazy imports up, so the watched parses below import as little as possible.
for _text in (*_PAPER_FUNCTIONS, *(f"{f}(x)" for f in ACCEPTED_FUNCTIONS), "1/0", "sqrt(-1)", "x*1e400",
              "x % pi", "log(x, 2)", "2**1e30"):
    with contextlib.suppress(ValueError):
        _parse_function(_text)


# --------------------------------------------------------------- the two attacks
@pytest.mark.parametrize("text, message", [
    (WRITE_FILE, "uses the function __import__, which is not supported"),
    (LIST_ROOT, "uses the function len, which is not supported"),
])
def test_the_attack_strings_are_refused_and_run_nothing(text, message, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    calls = []
    for name in ("listdir", "scandir", "system", "popen"):
        monkeypatch.setattr(os, name, _refuse_unless_importing(calls, f"os.{name}", getattr(os, name)))
    monkeypatch.setattr(pathlib.Path, "write_text", _refuse(calls, "Path.write_text"))
    X = np.linspace(0.1, 1.0, 12).reshape(-1, 1)
    expected = (f"FunctionBasis: function {text!r} {message} (predict and every export must "
                f"evaluate it); the accepted ones are {ACCEPTED}, the operators + - * / ** % and "
                "the constants pi, E.")
    with pytest.raises(ValueError) as info:
        SymbolicTreeRegressor(max_depth=0, basis=FunctionBasis(["x", text])).fit(X, X[:, 0])
    monkeypatch.undo()
    assert str(info.value) == expected
    assert calls == []
    assert list(tmp_path.iterdir()) == []
    assert str(_parse_watched(text)) == expected


def test_the_guard_sees_sympify_run_a_string(tmp_path, monkeypatch):
    """The watch is not blind: sympify, the old parser, is caught running the attack."""
    monkeypatch.chdir(tmp_path)
    with nothing_runs() as seen, contextlib.suppress(Exception):
        sympy.sympify(WRITE_FILE)
    assert seen and seen[0].startswith(("exec('from sympy import *'", "eval"))
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("text, detail", [
    ("x.real", "cannot parse function 'x.real': '.' (attribute access) at column 2 is not allowed"),
    ("x[0]", "cannot parse function 'x[0]': '[' (subscripts and lists) at column 2 is not allowed"),
    ("x + 'os'", "cannot parse function \"x + 'os'\": the string 'os' at column 5 is not allowed"),
    ("lambda x: x", "cannot parse function 'lambda x: x': the keyword 'lambda' at column 1 is not allowed"),
    ("[x for x in (1,)]", "cannot parse function '[x for x in (1,)]': '[' (subscripts and lists) at "
                          "column 1 is not allowed"),
    ("sin(x=1)", "cannot parse function 'sin(x=1)': '=' (assignments and keyword arguments) at "
                 "column 6 is not allowed"),
    ("x // 2", "cannot parse function 'x // 2': '//' at column 3 is not allowed"),
    ("2x", "cannot parse function '2x': 'x' at column 2 follows '2' without an operator "
           "(write 2*x for a product)"),
    ("exp", "cannot parse function 'exp': the function 'exp' at column 1 is not called (write exp(x))"),
    ("sin(x, 2)", "cannot parse function 'sin(x, 2)': sin at column 1 takes 1 argument(s), got 2"),
    ("(x", "cannot parse function '(x': '(' at column 1 is never closed"),
    ("", "cannot parse function '': it is empty"),
])
def test_syntax_outside_the_grammar_is_named_with_what_is_allowed(text, detail):
    result = _parse_watched(text)
    assert isinstance(result, ValueError)
    assert str(result) == (
        f"FunctionBasis: {detail}. Write it in Python syntax with numbers, the variable 'x', the "
        f"constants pi, E, parentheses, the operators + - * / ** % (or ^ for **) and the functions "
        f"{ACCEPTED}, e.g. 'x*exp(1/x)'.")


@pytest.mark.parametrize("text, what", [
    ("eval('x')", "the function eval"),
    ("exec('x')", "the function exec"),
    ("getattr(x, 'real')", "the function getattr"),
    ("Symbol('y')", "the function Symbol"),
    ("9**9**9**9", "the number 9**387420489 (beyond the range of a double)"),
    ("x*1j", "the imaginary number 1j"),
])
def test_names_outside_the_grammar_are_named(text, what):
    assert str(_parse_watched(text)) == (
        f"FunctionBasis: function {text!r} uses {what}, which is not supported (predict and every "
        f"export must evaluate it); the accepted ones are {ACCEPTED}, the operators + - * / ** % "
        "and the constants pi, E.")


def test_unknown_and_dunder_names_are_listed():
    assert str(_parse_watched("__class__ + x*__builtins__")) == (
        "FunctionBasis: function '__class__ + x*__builtins__' uses unknown symbol(s) __builtins__, "
        "__class__; a function may only use the variable 'x'.")


def test_arithmetic_without_a_value_is_a_value_error():
    assert str(_parse_watched("x % 0")) == (
        "FunctionBasis: function 'x % 0' has no finite real value to compute (ZeroDivisionError: "
        "Modulo by zero); change its numbers.")
    assert "uses the number 3.11e+301029995663981195213738894724 (beyond the range of a double)" in str(
        _parse_watched("2**1e30"))
    assert "nested too deeply" in str(_parse_watched("(" * 400 + "x" + ")" * 400))


# --------------------------------------------------------------- accepted syntax is unchanged
_DOCUMENTED = [
    *_PAPER_FUNCTIONS,
    *(f"{name}(x)" for name in ACCEPTED_FUNCTIONS), "acosh(x + 1)",
    # docs, README, examples and tests
    "sin(x)", "x*exp(1/x)", "log(1 + x**2)", "exp(-x)", "sin(3*x)", "x**2", "x % 1", "x % -0.7",
    "x % 0.75", "cos(pi*x)", "E*x", "x*log(2)", "abs(x)", "x**1.5", "erf(x)", "abs(x - 0.5)",
    "x % 0.7", "exp(-x)*x", "x % 0.3", "x**2.5", "pi*x", "E**x",
    # syntax that sympify read and the grammar keeps
    "x^2", "2*x^2", "x**2^3", "2**3**2", "-x**2", "x**-1", "2**-x", "x ** - - 2", "+x", "x - -x",
    "1_000.5*x", "0x10*x", ".5*x", "1.*x", "1e-3*x", "2E3*x", "0.1234567890123456789*x", "1/3*x",
    "x**(1/2)", "sqrt(x)**3", "log(x, 2)", "  x  ", "x\n", "(x + 1)*(x - 1)", "x/2/3", "x % 2 * 3",
    "(-8)**(1/3)*x", "sqrt(8)*x", "exp(log(x))", "sin(x)**2 + cos(x)**2", "10**-300*x",
]


@pytest.mark.parametrize("text", _DOCUMENTED)
def test_accepted_strings_parse_to_what_sympify_gave(text):
    expr = _parse_watched(text)
    assert sympy.srepr(expr) == sympy.srepr(_sympify(text))
    _assert_is_a_formula_in_x(expr, text)


def test_paper_basis_is_unchanged():
    basis = PaperBasis().fit(np.ones((1, 2)))
    x0, x1 = sympy.symbols("x0 x1", real=True)
    expected = [sympy.Integer(1)] + [_sympify(f).subs(_X, s) for s in (x0, x1) for f in _PAPER_FUNCTIONS]
    assert [sympy.srepr(e) for e in basis.expressions()] == [sympy.srepr(e) for e in expected]


_ATOMS = st.sampled_from(["x", "pi", "E", "0", "1", "2", "3", "0.5", "2.5", "1e-3", "1_0", "0x1f", ".5"])
_EXPONENTS = st.sampled_from(["2", "3", "-1", "0.5", "x", "(x + 1)", "(-2)", "(1/3)"])


def _compound(inner):
    name = st.sampled_from(sorted(ACCEPTED_FUNCTIONS))
    return st.one_of(
        st.tuples(inner, st.sampled_from(["+", "-", "*", "/", "%"]), inner).map(" ".join),
        st.tuples(inner, st.sampled_from(["**", "^"]), _EXPONENTS).map("".join),
        st.tuples(st.sampled_from(["-", "+"]), inner).map("".join),
        inner.map(lambda s: f"({s})"),
        st.tuples(name, inner).map(lambda t: f"{t[0]}({t[1]})"),
        st.tuples(inner, inner).map(lambda t: f"log({t[0]}, {t[1]})"),
    )


_GRAMMAR = st.recursive(_ATOMS, _compound, max_leaves=8)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_GRAMMAR)
def test_strings_of_the_grammar_parse_as_sympify_read_them(text):
    """Precedence, numbers and functions: the parser agrees with sympify on the grammar."""
    ours = _parse_watched(text)
    try:
        before = _sympify(text)
        check_supported(before, [_X], ACCEPTED_FUNCTIONS, _CONSTANTS, owner="", noun="", text=text)
    except (ValueError, ArithmeticError):
        before = None  # refused before (or a raw sympy error): refused now, as a ValueError
    if before is None:
        assert isinstance(ours, ValueError), text
    else:
        assert not isinstance(ours, ValueError), (text, ours)
        assert sympy.srepr(ours) == sympy.srepr(before), text


# --------------------------------------------------------------- fuzzing: nothing ever runs
_HOSTILE = [
    "__import__", "eval", "exec", "compile", "lambda", "globals", "getattr", "open", "breakpoint",
    "__builtins__", "__class__", "__subclasses__", "__mro__", "__globals__", "__dict__", "os",
    "system", "listdir", "'os'", '"/"', "b'x'", "f'{x}'", ".", "[", "]", "{", "}", ":", "=", ";",
    "for", "in", "if", "else", "not", "and", "import", "yield", "await", "#", "\\", "@", "`", "$",
    "!", "~", "|", "&", "<", ">", "==", ":=", "...", "\n", "\t", "0", "1e400", "1j", "0x", "_",
]
_GRAMMAR_TOKENS = ["x", "pi", "E", "2", "0.5", "+", "-", "*", "/", "**", "^", "%", "(", ")", ",",
                   *sorted(ACCEPTED_FUNCTIONS)]
_PAYLOADS = [
    WRITE_FILE, LIST_ROOT, "__import__('os').system('touch pwned')", "eval('1')", "exec('x=1')",
    "(lambda: 1)()", "x.__class__.__mro__[1].__subclasses__()", "[c for c in ().__class__.__bases__]",
    "open('pwned', 'w')", "getattr(__builtins__, 'eval')('1')", "globals()['__builtins__']",
    "x.__globals__", "__builtins__.__dict__['__import__']('os')", "Symbol('x').func", "S('x')",
    "Function('f')(x)", "exp(x).subs(x, 1)", "x if 1 else 2", "x or __import__('os')",
]


def _watch_fuzzed(text):
    result = _parse_watched(text)  # asserts that nothing ran
    if not isinstance(result, ValueError):
        _assert_is_a_formula_in_x(result, text)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.text(max_size=40))
def test_fuzz_random_text_runs_nothing(text):
    _watch_fuzzed(text)


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.sampled_from(_HOSTILE + _GRAMMAR_TOKENS), max_size=14), st.sampled_from(["", " "]))
def test_fuzz_hostile_tokens_run_nothing(tokens, separator):
    _watch_fuzzed(separator.join(tokens))


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_GRAMMAR, st.sampled_from(_PAYLOADS), st.sampled_from(["+", "*", "**", "(", ",", " ", ""]))
def test_fuzz_payloads_inside_formulas_run_nothing(formula, payload, joint):
    _watch_fuzzed(f"{formula} {joint} {payload}")
    _watch_fuzzed(f"{payload}{joint}{formula}")
    _watch_fuzzed(f"sin({formula}, {payload})")


# --------------------------------------------------------------- no path parses a string
def _fit_function_model():
    X = np.linspace(0.1, 1.0, 24).reshape(-1, 1)
    y = np.where(X[:, 0] < 0.5, np.exp(-X[:, 0]), np.sin(3 * X[:, 0]))
    basis = FunctionBasis(["x", "exp(-x)", "sin(3*x)"])
    return SymbolicTreeRegressor(max_depth=1, basis=basis, method="exact").fit(X, y), X


def test_fit_predict_range_and_exports_never_parse_a_string():
    with no_string_is_parsed() as seen:
        model, X = _fit_function_model()
        paper = SymbolicTreeRegressor(max_depth=0, basis="paper").fit(X, X[:, 0])
        for m in (model, paper):
            m.predict(X)
            m.output_range([[0.1, 1.0]])
            export_text(m)
            to_sympy(m)
            to_latex(m)
            compile_python(to_python(m))(X[0])
            to_c(m)
            pickle.loads(pickle.dumps(m)).predict(X)
    assert seen == []


def test_expression_range_reads_strings_with_the_grammar(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    x0, x1 = sympy.symbols("x0 x1", real=True)
    lo, hi = [0.0, 1.0], [1.0, 2.0]
    with no_string_is_parsed() as seen:
        text = expression_range("x0*exp(-x1)", [x0, x1], lo, hi)
        expr = expression_range(x0 * sympy.exp(-x1), [x0, x1], lo, hi)
        with pytest.raises(ValueError, match=re.escape(
                "expression_range: expression \"__import__('pathlib').Path('pwned').write_text('x')\" "
                "uses the function __import__, which is not supported")):
            expression_range(WRITE_FILE, [x0, x1], lo, hi)
        with pytest.raises(ValueError, match=re.escape(
                "expression_range: expression 'x0*y' uses unknown symbol(s) y; an expression")):
            expression_range("x0*y", [x0, x1], lo, hi)
    assert seen == []
    assert list(tmp_path.iterdir()) == []
    assert (text.lower, text.upper) == (expr.lower, expr.upper)
    assert text.max_value == pytest.approx(np.exp(-1.0))
    with pytest.raises(TypeError, match="expr must be a sympy expression, a string or a real number"):
        expression_range([x0], [x0, x1], lo, hi)


# --------------------------------------------------------------- pickles and tampered models
def test_a_pickled_model_predicts_and_exports_the_same():
    model, X = _fit_function_model()
    again = pickle.loads(pickle.dumps(model))
    np.testing.assert_array_equal(again.predict(X), model.predict(X))
    assert export_text(again) == export_text(model)
    assert to_c(again).source == to_c(model).source


def test_a_model_with_tampered_strings_never_runs_them(tmp_path, monkeypatch):
    """Strings replaced after fit are never parsed again: predict, range and export use the
    fitted expressions; a refit reads the strings and refuses them."""
    monkeypatch.chdir(tmp_path)
    model, X = _fit_function_model()
    expected, text, source = model.predict(X), export_text(model), to_c(model).source
    model.basis_.functions = [WRITE_FILE, LIST_ROOT]
    model.basis.functions = [WRITE_FILE, LIST_ROOT]
    tampered = pickle.loads(pickle.dumps(model))
    with no_string_is_parsed() as seen:
        np.testing.assert_array_equal(tampered.predict(X), expected)
        assert export_text(tampered) == text
        assert to_c(tampered).source == source
        compile_python(to_python(tampered))(X[0])
        tampered.output_range([[0.1, 1.0]])
        refused = re.escape("uses the function __import__, which is not supported")
        with pytest.raises(ValueError, match=refused):
            tampered.fit(X, expected)
        with pytest.raises(ValueError, match=refused):
            tampered.basis_.fit(X)
    assert seen == []
    assert list(tmp_path.iterdir()) == []


def test_a_model_with_a_tampered_expression_refuses_to_compile_it(tmp_path, monkeypatch):
    """lambdify would paste a string into the code it runs: a basis whose expressions were
    replaced by a string refuses to evaluate it."""
    monkeypatch.chdir(tmp_path)
    model, X = _fit_function_model()
    model.basis_._exprs[1] = WRITE_FILE
    tampered = pickle.loads(pickle.dumps(model))
    with pytest.raises(TypeError, match=re.escape(
            f"FunctionBasis: the fitted basis holds {WRITE_FILE!r} of type str where a sympy "
            "expression belongs (was it altered after fit?); fit the basis again.")):
        tampered.predict(X)
    assert list(tmp_path.iterdir()) == []


def test_the_names_of_a_fitted_basis_are_formulas_it_accepts():
    # basis_names_ once printed sympy's Abs(x0), which FunctionBasis refuses
    X = np.linspace(0.1, 2.0, 20).reshape(-1, 2)
    formulas = ["abs(x)", "x*exp(1/x)", "sqrt(x)", "abs(x - 1)**2", "erf(x)/(1 + abs(x))"]
    names = list(FunctionBasis(formulas).fit(X).get_feature_names_out())
    assert "abs(x0)" in names and not any("Abs" in n for n in names)
    again = FunctionBasis([n.replace("x0", "x") for n in names if "x1" not in n and n != "1"])
    np.testing.assert_allclose(again.fit(X[:, :1]).transform(X[:, :1]),
                               FunctionBasis(formulas).fit(X[:, :1]).transform(X[:, :1]))
