"""Every export path: text, sympy, LaTeX, generated Python and C, against predict."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest
import sympy
from _export_models import (
    ALL,
    exp_tree,
    needs_cc,
    predict2d,
    random_states,
    step_tree,
    two_feature_tree,
    two_output_tree,
)
from sklearn.preprocessing import SplineTransformer

from sktree_symbolic import SymbolicTreeRegressor
from sktree_symbolic.export import (
    CCode,
    compile_c,
    compile_python,
    export_text,
    find_c_compiler,
    leaf_expressions,
    to_c,
    to_latex,
    to_python,
    to_sympy,
)


def _close(a, b, rtol=1e-12):
    """|a - b| <= rtol * max(1, |b|): relative for large values, absolute near 0."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return np.all(np.abs(a - b) <= rtol * np.maximum(1.0, np.abs(b)))


def _states(name):
    model, X, _ = ALL[name]()
    # exp_tree's basis needs x > 0: stay inside its domain when widening.
    widen = 0.0 if name == "exp" else 0.5
    return model, np.vstack([X, random_states(X, 300, seed=1), random_states(X, 100, 2, widen)])


# ------------------------------------------------------------------ text
def test_export_text_exact():
    model, *_ = step_tree()
    assert export_text(model, precision=3) == (
        "|--- x0 <  1\n"
        "|   |--- y = 2*x0  (samples: 6)\n"
        "|--- x0 >= 1\n"
        "|   |--- y = 3  (samples: 6)\n"
    )
    assert model.export_text(precision=3) == export_text(model, precision=3)


def test_export_text_two_outputs_and_depth0():
    model, *_ = two_output_tree()
    text = export_text(model, precision=3)
    assert "|   |--- y0 = x1  (samples: 12)" in text
    assert "|   |--- y1 = 2  (samples: 12)" in text
    model0, *_ = ALL["depth0"]()
    assert export_text(model0, precision=3) == "|--- y = 1.5 - 0.5*x0**2  (samples: 10)\n"


@pytest.mark.parametrize("precision", [0, -1, 2.5, True, "3"])
def test_precision_is_checked(precision):
    model, *_ = step_tree()
    with pytest.raises(ValueError, match="precision must be a positive int"):
        export_text(model, precision=precision)


# ------------------------------------------------------------------ sympy
def test_to_sympy_exact_small_tree():
    model, *_ = step_tree()
    x0 = sympy.Symbol("x0", real=True)
    law = to_sympy(model, precision=3)
    assert str(law) == "Piecewise((2*x0, x0 < 1), (3, x0 >= 1))"
    # every condition stays explicit (no trailing True that NaN would satisfy)
    assert [c for _, c in law.args] == [x0 < 1, x0 >= 1]
    assert model.to_sympy(precision=3) == law


def test_leaf_expressions_drop_zero_coefficients():
    model, *_ = step_tree()
    leaves = leaf_expressions(model, precision=3)
    x0 = sympy.Symbol("x0", real=True)
    assert leaves == {1: 2 * x0, 2: sympy.Integer(3)}
    # at full precision the constant 0 of the left leaf is gone too
    full = leaf_expressions(model)
    assert full[1].free_symbols == {x0} and len(full[1].as_ordered_terms()) == 1


@pytest.mark.parametrize("name", list(ALL))
def test_to_sympy_matches_predict(name):
    model, X = _states(name)
    law = to_sympy(model)
    syms = [sympy.Symbol(f"x{j}", real=True) for j in range(model.n_features_in_)]
    f = sympy.lambdify([syms], law, modules="numpy")
    expected = predict2d(model, X)
    got = np.array([np.asarray(f(list(x)), dtype=float).ravel() for x in X])
    assert _close(got, expected)


def test_to_sympy_nan_gives_nan():
    model, *_ = two_feature_tree()
    syms = sympy.symbols("x0 x1", real=True)
    f = sympy.lambdify([syms], to_sympy(model), modules="numpy")
    assert np.isnan(f([np.nan, 0.5])) and np.isnan(f([0.5, np.nan]))


def test_to_sympy_two_outputs_is_matrix_of_piecewise():
    model, *_ = two_output_tree()
    law = to_sympy(model, precision=3)
    assert isinstance(law, sympy.MatrixBase) and law.shape == (2, 1)
    assert str(law[0]) == "Piecewise((x1, x0 < 0.3), (1 - x0, x0 >= 0.3))"
    assert str(law[1]) == "Piecewise((2, x0 < 0.3), (0.5*x1, x0 >= 0.3))"


def test_depth0_sympy_is_plain_expression():
    model, *_ = ALL["depth0"]()
    x0 = sympy.Symbol("x0", real=True)
    assert to_sympy(model, precision=3) == sympy.Float("1.5", 3) - sympy.Float("0.5", 3) * x0**2


def test_feature_names_become_symbols():
    pd = pytest.importorskip("pandas")
    model, X, y = step_tree()
    named = SymbolicTreeRegressor(max_depth=1, basis="linear", coef_penalty=0).fit(
        pd.DataFrame({"C_A": X[:, 0]}), y)
    assert str(to_sympy(named, precision=3)) == "Piecewise((2*C_A, C_A < 1), (3, C_A >= 1))"
    assert to_latex(named, precision=3) == (
        "\\begin{cases} 2 C_{A} & \\text{if } C_{A} < 1 \\\\ 3 & \\text{if } C_{A} \\geq 1 "
        "\\end{cases}"
    )
    # generated code still reads positions, and names the columns in comments
    src = to_python(named)
    assert "x0 = x[0]  # 'C_A'" in src
    assert compile_python(src)([0.25]) == pytest.approx(0.5, abs=1e-12)


def test_custom_symbols():
    model, *_ = step_tree()
    s = sympy.Symbol("s")
    assert str(to_sympy(model, precision=3, symbols=[s])) == "Piecewise((2*s, s < 1), (3, s >= 1))"
    with pytest.raises(ValueError, match="got 2 symbols for a model fitted on 1 features"):
        to_sympy(model, symbols=[s, s])


# ------------------------------------------------------------------ latex
def test_to_latex_exact():
    model, *_ = step_tree()
    assert to_latex(model, precision=3) == (
        "\\begin{cases} 2 x_{0} & \\text{if } x_{0} < 1 \\\\ 3 & \\text{if } x_{0} \\geq 1 "
        "\\end{cases}"
    )
    assert to_latex(model, precision=3, leaf=1) == "2 x_{0}"
    assert model.to_latex(precision=3, leaf=2) == "3"


def test_to_latex_keeps_basis_order_and_signs():
    model, *_ = exp_tree()
    assert to_latex(model, precision=3, leaf=1) == "x_{0} e^{\\frac{1}{x_{0}}} - e^{- \\frac{1}{x_{0}}}"
    assert to_latex(model, precision=3, leaf=2) == "3 e^{x_{0}} + e^{- x_{0}}"


def test_to_latex_two_outputs_and_depth0():
    model, *_ = two_output_tree()
    assert to_latex(model, precision=3, leaf=1) == "\\begin{pmatrix} x_{1} \\\\ 2 \\end{pmatrix}"
    assert to_latex(model, precision=3).startswith(
        "\\begin{cases} \\begin{pmatrix} x_{1} \\\\ 2 \\end{pmatrix} & \\text{if } x_{0} < 0.3")
    model0, *_ = ALL["depth0"]()
    assert to_latex(model0, precision=3) == "1.5 - 0.5 x_{0}^{2}"


def test_to_latex_bad_leaf():
    model, *_ = step_tree()
    with pytest.raises(ValueError, match=r"leaf=0 is not a leaf of the tree; its leaves are \[1, 2\]"):
        to_latex(model, leaf=0)


# ------------------------------------------------------------------ no expressions
def test_basis_without_expressions_is_explained():
    X = np.linspace(0, 1, 15).reshape(-1, 1)
    model = SymbolicTreeRegressor(max_depth=0, basis=SplineTransformer(n_knots=3, degree=1)).fit(
        X, np.sin(3 * X[:, 0]))
    for fn in (to_sympy, to_latex, to_python, to_c, leaf_expressions):
        with pytest.raises(ValueError, match="needs the basis functions as sympy expressions, but "
                                             "the fitted basis SplineTransformer has none"):
            fn(model)
    assert export_text(model).startswith("|--- y = ")  # text needs only names


# ------------------------------------------------------------------ python
def test_to_python_exact_small_tree():
    model, *_ = step_tree()
    src = to_python(model, function_name="law")
    body = src.split('    """\n')[-1]
    assert body == (
        "    x0 = x[0]  # 'x0'\n"
        "    if x0 != x0:\n"
        "        return math.nan\n"
        f"    if x0 >= {float(model.tree_.threshold[0])!r}:\n"
        f"        return {float(model.tree_.coef[2, 0])!r}\n"
        "    else:\n"
        f"        return {float(model.tree_.coef[1, 1])!r}*x0\n"
    )
    assert src.startswith("import math\n\n\ndef law(x):\n")


@pytest.mark.parametrize("name", list(ALL))
def test_python_matches_predict(name):
    model, X = _states(name)
    f = compile_python(to_python(model))
    expected = predict2d(model, X)
    got = np.array([np.atleast_1d(f([float(v) for v in x])) for x in X])
    assert got.shape == expected.shape
    assert _close(got, expected)
    # also with a tuple and with a numpy row
    assert _close(np.atleast_1d(f(tuple(X[0]))), expected[0])
    assert _close(np.atleast_1d(f(X[0])), expected[0])


def test_python_uses_only_math():
    model, *_ = exp_tree()
    src = to_python(model)
    imports = [line for line in src.splitlines() if "import" in line]
    assert imports == ["import math"]
    f = compile_python(src)
    assert f.__globals__.keys() >= {"math"} and "np" not in f.__globals__
    # shared exp(x) / exp(-x): one exp call and a division
    assert "t0 = math.exp(x0)" in src and "/t0" in src


@pytest.mark.parametrize("name", list(ALL))
def test_python_nan_gives_nan(name):
    model, X, _ = ALL[name]()
    f = compile_python(to_python(model))
    for j in range(model.n_features_in_):
        x = [float(v) for v in X[0]]
        x[j] = math.nan
        out = np.atleast_1d(f(x))
        assert out.shape == (model.n_outputs_,) and np.isnan(out).all()


def test_python_two_outputs_return_tuple():
    model, X, _ = two_output_tree()
    out = compile_python(to_python(model))(list(X[0]))
    assert isinstance(out, tuple) and len(out) == 2


def test_python_threshold_routing_is_exact():
    # a state exactly on a threshold goes right, as predict does
    model, X, _ = two_feature_tree()
    f = compile_python(to_python(model))
    t = model.tree_.threshold[0]
    x = np.array([[t, 0.2], [np.nextafter(t, -np.inf), 0.2]])
    assert _close([f(list(r)) for r in x], predict2d(model, x)[:, 0])


def test_compile_python_errors_and_source():
    with pytest.raises(ValueError, match="source defines no function"):
        compile_python("x = 1\n")
    with pytest.raises(TypeError, match="source must be a str"):
        compile_python(b"def f(x): pass")
    model, *_ = step_tree()
    f = compile_python(model.to_python(function_name="u_of_x"))
    assert f.__name__ == "u_of_x" and f.__source__ == model.to_python(function_name="u_of_x")
    import inspect

    assert "def u_of_x(x):" in inspect.getsource(f)


@pytest.mark.parametrize("bad", ["1x", "my-law", "class", ""])
def test_function_name_checked(bad):
    model, *_ = step_tree()
    with pytest.raises(ValueError, match="is not a valid Python identifier"):
        to_python(model, function_name=bad)


# ------------------------------------------------------------------ C
def test_to_c_structure():
    model, *_ = step_tree()
    code = to_c(model)
    assert isinstance(code, CCode) and code.batch_name == "control_law_batch"
    src = code.source
    assert "#include <math.h>" in src and "malloc" not in src
    assert f"if (x0 >= {float(model.tree_.threshold[0])!r}) {{" in src
    assert "if (isnan(x0)) return NAN;" in src
    assert "double control_law(const double *x);" in code.header
    assert "void control_law_batch(const double *X, double *Y, size_t n);" in code.header
    fcode = to_c(model, dtype="float", function_name="law_f")
    assert "float law_f(const float *x);" in fcode.header and "double" not in fcode.source
    two = to_c(two_output_tree()[0])
    assert "void control_law(const double *x, double *y);" in two.header
    with pytest.raises(ValueError, match='dtype must be "double" or "float"'):
        to_c(model, dtype="long double")
    with pytest.raises(ValueError, match="is not a valid C identifier"):
        to_c(model, function_name="double")


def test_c_code_write(tmp_path):
    code = to_c(step_tree()[0])
    c_path, h_path = code.write(tmp_path, stem="law")
    assert open(c_path).read() == code.source and open(h_path).read() == code.header


@needs_cc
@pytest.mark.parametrize("name", list(ALL))
def test_c_matches_predict(name):
    model, X = _states(name)
    law = compile_c(to_c(model))
    expected = predict2d(model, X)
    one = np.array([np.atleast_1d(law(list(x))) for x in X])
    assert _close(one, expected)
    batch = law.predict(X).reshape(len(X), -1)
    assert batch.dtype == np.float64 and _close(batch, expected)
    # NaN in any input: NaN in every output, single call and batch
    for j in range(model.n_features_in_):
        x = X[:3].copy()
        x[1, j] = np.nan
        out = law.predict(x).reshape(3, -1)
        assert np.isnan(out[1]).all() and np.isfinite(out[[0, 2]]).all()
        assert np.isnan(np.atleast_1d(law(list(x[1])))).all()


@needs_cc
@pytest.mark.parametrize("name", ["two_feature", "exp", "two_output"])
def test_c_float(name):
    model, X = _states(name)
    law = compile_c(to_c(model, dtype="float"))
    expected = predict2d(model, X)
    got = law.predict(X).reshape(len(X), -1)
    assert got.dtype == np.float32
    # float32 arithmetic; states within float rounding of a threshold may switch leaf
    t = model.tree_.threshold[~model.tree_.is_leaf]
    f = model.tree_.feature[~model.tree_.is_leaf]
    far = np.all(np.abs(X[:, f] - t) > 1e-5, axis=1)
    assert np.allclose(got[far], expected[far], rtol=2e-5, atol=2e-5)


@needs_cc
def test_c_batch_and_call_shapes():
    model, X, _ = two_output_tree()
    law = compile_c(model.to_c())
    out = law(X[0])
    assert isinstance(out, tuple) and len(out) == 2
    assert law.predict(X).shape == (len(X), 2)
    with pytest.raises(ValueError, match=r"X must have shape \(n_samples, 2\)"):
        law.predict(X[:, :1])


@needs_cc
def test_compile_c_reports_compiler_errors():
    code = to_c(step_tree()[0])
    broken = CCode(**{**code.__dict__, "source": code.source + "\nthis is not C;\n"})
    with pytest.raises(RuntimeError, match="Compiling the generated C code failed"):
        compile_c(broken)
    with pytest.raises(TypeError, match="code must be the CCode returned by to_c"):
        compile_c(code.source)


def test_compile_c_without_compiler(monkeypatch):
    monkeypatch.setenv("CC", "")
    monkeypatch.setenv("PATH", "/nonexistent")
    assert find_c_compiler() is None
    with pytest.raises(RuntimeError, match="No C compiler found"):
        compile_c(to_c(step_tree()[0]))


def test_exports_survive_pickling():
    model, X, _ = exp_tree()
    clone = pickle.loads(pickle.dumps(model))
    assert to_python(clone) == to_python(model)
    assert to_c(clone).source == to_c(model).source


@pytest.mark.parametrize("name", list(ALL))
def test_python_and_c_come_from_one_walk(name):
    # the same tests, in the same order, from the one emitter's two dialects
    import re

    model, *_ = ALL[name]()
    py = re.findall(r"if (x\d+) >= ([^:]+):", to_python(model))
    c = re.findall(r"if \((x\d+) >= ([^)]+)\) \{", to_c(model).source)
    tree = model.tree_
    assert py == c
    assert len(py) == tree.node_count - tree.n_leaves


def test_every_emitter_writes_a_condition_from_its_linear_form():
    # Oblique splits are not implemented; a condition with several terms
    # (a'x >= b) must already print in every dialect without a new emitter.
    from sktree_symbolic._tree import Condition
    from sktree_symbolic.export.codegen import _CDialect, _PythonDialect
    from sktree_symbolic.export.text import _relational, _text_form

    class Oblique(Condition):
        def terms(self):
            return ((0, 1.0), (1, -0.5))

    cond = Oblique(0, 0, 1.25, True)
    assert _PythonDialect().condition(cond) == "x0 - 0.5*x1 >= 1.25"
    assert _CDialect("float", 1).condition(cond) == "x0 - 0.5f*x1 >= 1.25f"
    assert _text_form(cond, ["a", "b"], 3) == "a - 0.5*b"
    s0, s1 = sympy.symbols("s0 s1")
    assert _relational(cond, [s0, s1], None) == (s0 - 0.5 * s1 >= 1.25)
    assert _relational(cond.flipped(), [s0, s1], None) == (s0 - 0.5 * s1 < 1.25)
    assert cond.holds([2.0, 1.0]) and not cond.holds([1.0, 0.0])
