"""Issue 12: generated C and Python are correct for every accepted name and basis function,
every other name is a clear error; feature names stay unambiguous; policies pickle."""

from __future__ import annotations

import copy
import math
import multiprocessing
import operator
import pickle
import re
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest
import sympy
from _export_models import every_function_model as _every_function_model
from _export_models import needs_cc, predict2d, two_feature_tree, two_output_tree

from sktree_symbolic import FunctionBasis, SymbolicTreeRegressor
from sktree_symbolic.export import (
    compile_c,
    compile_python,
    export_text,
    to_c,
    to_latex,
    to_python,
    to_sympy,
)
from sktree_symbolic.policy import TreePolicy


def _close(a, b, rtol=1e-12):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return np.all(np.abs(a - b) <= rtol * np.maximum(1.0, np.abs(b)))


def _fit(basis, X, y, **kw):
    params = {"max_depth": 0, "coef_penalty": 0.0, "method": "exact", **kw}
    return SymbolicTreeRegressor(basis=basis, **params).fit(X, y)


# ------------------------------------------------------------------ C names
@needs_cc
@pytest.mark.parametrize("name", ["time", "index", "clock"])
def test_c_name_of_another_library_function_still_computes_the_law(name):
    # These names are defined by libc (not by the headers the code includes):
    # the batch loop must still call the law, and leave its input alone.
    model, X, _ = two_feature_tree()
    law = compile_c(to_c(model, function_name=name))
    states = np.ascontiguousarray(np.vstack([X, -X]))
    before = states.copy()
    got = law.predict(states)
    np.testing.assert_array_equal(states, before)
    assert _close(got, predict2d(model, states)[:, 0])
    assert _close(law(list(states[3])), predict2d(model, states[3:4])[0, 0])


@pytest.mark.parametrize("name, why", [
    ("n", "the generated code uses it itself"),
    ("X", "the generated code uses it itself"),
    ("i", "the generated code uses it itself"),
    ("x1", "the generated code uses it itself"),
    ("t0", "the generated code uses it itself"),
    ("sks_law", "the generated code uses it itself"),
    ("exp", "declared by <math.h>, <stddef.h> or <stdlib.h>"),
    ("NAN", "declared by <math.h>, <stddef.h> or <stdlib.h>"),
    ("size_t", "declared by <math.h>, <stddef.h> or <stdlib.h>"),
    ("abs", "declared by <math.h>, <stddef.h> or <stdlib.h>"),
    ("random", "declared by <math.h>, <stddef.h> or <stdlib.h>"),
    ("sinf", "declared by <math.h>, <stddef.h> or <stdlib.h>"),
    ("__law", "reserved to the C implementation"),
    ("_Law", "reserved to the C implementation"),
])
def test_c_clashing_names_are_refused(name, why):
    model, *_ = two_feature_tree()
    with pytest.raises(ValueError, match=re.escape(
            f"function_name={name!r} is not usable in the generated C code: ") + ".*" + re.escape(why)):
        to_c(model, function_name=name)


@pytest.mark.parametrize("name", ["class", "_Bool", "restrict"])
def test_c_keywords_are_refused(name):
    model, *_ = two_feature_tree()
    with pytest.raises(ValueError, match=re.escape(f"function_name={name!r} is not a valid C identifier")):
        to_c(model, function_name=name)


@needs_cc
@pytest.mark.parametrize("dtype", ["double", "float"])
def test_c_pi_and_e_compile_as_c99(dtype):
    X = np.linspace(-1, 1, 21).reshape(-1, 1)
    y = 0.7 * np.cos(np.pi * X[:, 0]) + 0.2 * np.exp(1) * X[:, 0]
    model = _fit(FunctionBasis(["cos(pi*x)", "E*x", "x*log(2)"]), X, y)
    code = to_c(model, dtype=dtype)
    assert "M_PI" not in code.source and "M_E" not in code.source and "M_LN2" not in code.source
    law = compile_c(code, flags=("-O2", "-Werror=implicit-function-declaration"))
    states = np.linspace(-1.5, 1.5, 41).reshape(-1, 1)
    rtol = 1e-12 if dtype == "double" else 1e-5
    assert _close(law.predict(states), model.predict(states), rtol=rtol)


def _constant_step(threshold):
    """A depth-1 tree with constant leaves 1 (left) and 2 (right), its threshold set by hand."""
    X = np.linspace(0, 1, 10).reshape(-1, 1)
    model = SymbolicTreeRegressor(max_depth=1, basis="constant", method="exact").fit(
        X, np.where(X[:, 0] < 0.5, 1.0, 2.0))
    model = copy.deepcopy(model)
    model.tree_.threshold[0] = threshold
    return model


@needs_cc
def test_c_float_threshold_beyond_float_range():
    big = compile_c(to_c(_constant_step(5e38), dtype="float"))
    # finite floats are all below 5e38: left; only +inf is above it: right
    got = big.predict(np.array([[3.4e38], [np.inf], [-np.inf], [0.0]]))
    np.testing.assert_array_equal(got, np.float32([1, 2, 1, 1]))
    small = compile_c(to_c(_constant_step(-5e38), dtype="float"))
    got = small.predict(np.array([[-3.4e38], [-np.inf], [np.inf]]))
    np.testing.assert_array_equal(got, np.float32([2, 1, 2]))


@needs_cc
def test_c_float_routes_float_states_as_predict():
    # A threshold a quarter of a float ulp above a float a: the nearest float
    # is a itself, which would send a right; predict sends it left.
    a = np.float32(0.3)
    up = np.nextafter(a, np.float32(1))
    t = float(a) + 0.25 * (float(up) - float(a))
    model = _constant_step(t)
    law = compile_c(to_c(model, dtype="float"))
    states = np.array([[a], [up], [np.nextafter(a, np.float32(0))]], dtype=np.float32)
    expected = model.predict(states.astype(np.float64))
    np.testing.assert_array_equal(expected, [1, 2, 1])
    np.testing.assert_array_equal(law.predict(states), expected.astype(np.float32))


# ------------------------------------------------------------------ Python
def test_python_mod_keeps_its_precedence_and_floored_sign():
    X = np.linspace(-2.3, 2.1, 23).reshape(-1, 1)
    y = 1.25 * (X[:, 0] % 1) - 0.5 * (X[:, 0] % 0.75)
    model = _fit(FunctionBasis(["x % 1", "x % 0.75"], include_constant=False), X, y)
    np.testing.assert_allclose(model.predict(X), y, atol=1e-9)
    states = np.linspace(-3.7, 3.3, 57).reshape(-1, 1)
    f = compile_python(to_python(model))
    assert _close([f([v]) for v in states[:, 0]], model.predict(states))


@needs_cc
def test_c_mod_is_floored_like_numpy():
    X = np.linspace(-2.3, 2.1, 23).reshape(-1, 1)
    model = _fit(FunctionBasis(["x % 1"], include_constant=False), X, 0.8 * (X[:, 0] % 1))
    states = np.linspace(-3.7, 3.3, 57).reshape(-1, 1)
    for dtype, rtol in (("double", 1e-12), ("float", 1e-5)):
        law = compile_c(to_c(model, dtype=dtype))
        assert _close(law.predict(states), model.predict(states), rtol=rtol)


@pytest.mark.parametrize("name", ["math", "abs"])
def test_python_names_the_module_uses_are_refused(name):
    X = np.linspace(-1, 1, 9).reshape(-1, 1)
    model = _fit(FunctionBasis(["abs(x)"]), X, 2 * np.abs(X[:, 0]))
    with pytest.raises(ValueError, match=re.escape(
            f"function_name={name!r} is not usable in the generated Python code: the code uses "
            "that name itself")):
        to_python(model, function_name=name)
    # a builtin the code does not call is fine
    assert compile_python(to_python(model, function_name="min"))([-0.5]) == pytest.approx(
        float(model.predict([[-0.5]])[0]), rel=1e-12)


def test_python_fractional_power_of_negative_raises_like_math():
    X = np.linspace(0.5, 2, 9).reshape(-1, 1)
    model = _fit(FunctionBasis(["x**1.5"], include_constant=False), X, X[:, 0] ** 1.5)
    f = compile_python(to_python(model))
    assert f([1.7]) == pytest.approx(1.7 ** 1.5, rel=1e-12)
    with pytest.raises(ValueError, match="math domain error"):
        f([-1.0])  # ** would give a complex number


# ------------------------------------------------------------------ basis functions
def test_every_accepted_function_works_in_predict_python_sympy_latex():
    model = _every_function_model()
    states = np.linspace(0.12, 0.88, 31).reshape(-1, 1)
    expected = model.predict(states)
    f = compile_python(to_python(model))
    assert _close([f([v]) for v in states[:, 0]], expected)
    law = sympy.lambdify([sympy.symbols("x0", real=True)], to_sympy(model), modules=["scipy", "numpy"])
    assert _close(law(states[:, 0]), expected)
    latex = to_latex(model, precision=3)
    for name in ("erf", "erfc", "asinh", "atanh"):
        assert f"\\operatorname{{{name}}}" in latex
    assert "\\bmod" in latex and "\\pi" in latex


@needs_cc
def test_every_accepted_function_works_in_c():
    model = _every_function_model()
    states = np.linspace(0.12, 0.88, 31).reshape(-1, 1)
    expected = model.predict(states)
    assert _close(compile_c(to_c(model)).predict(states), expected)
    assert _close(compile_c(to_c(model, dtype="float")).predict(states), expected, rtol=1e-4)


@pytest.mark.parametrize("text, what", [
    ("gamma(x)", "the function gamma"),
    ("sign(x)", "the function sign"),
    ("Heaviside(x)", "the function Heaviside"),
    ("x*sqrt(-1)", "the symbol or constant I"),
    ("x + oo", "the number oo"),
    ("x*1e400", "the number 1.00E+400 (beyond the range of a double)"),
])
def test_unsupported_function_is_named_with_the_accepted_ones(text, what):
    with pytest.raises(ValueError, match=re.escape(
            f"FunctionBasis: function {text!r} uses {what}, which is not supported (predict and "
            "every export must evaluate it); the accepted ones are abs, acos, acosh, asin,")):
        FunctionBasis([text]).fit(np.ones((2, 1)))


def test_erf_basis_fits_and_predicts():
    X = np.linspace(-2, 2, 15).reshape(-1, 1)
    y = 0.5 + 1.5 * np.array([math.erf(v) for v in X[:, 0]])
    model = _fit(FunctionBasis(["erf(x)"]), X, y)
    np.testing.assert_allclose(model.predict(X), y, atol=1e-8)
    assert "erf(x0)" in export_text(model)


# ------------------------------------------------------------------ feature names
def test_feature_names_that_are_not_identifiers_are_bracketed():
    pd = pytest.importorskip("pandas")
    X = pd.DataFrame({"1": np.linspace(0, 1, 8), "x-1": np.linspace(2, -1, 8) ** 2})
    y = 3.5 * X["1"].to_numpy() - 0.25 * X["x-1"].to_numpy()
    model = _fit("linear", X, y)
    text = export_text(model, precision=3)
    assert text == "|--- y = 3.5*[1] - 0.25*[x-1]  (samples: 8)\n"
    assert list(model.basis_names_) == ["1", "[1]", "[x-1]"]
    assert str(to_sympy(model, precision=3)) == "3.5*[1] - 0.25*[x-1]"
    assert to_latex(model, precision=3) == (
        "3.5 \\left[\\text{1}\\right] - 0.25 \\left[\\text{x-1}\\right]")


def test_bracketed_names_in_splits_and_plots():
    pd = pytest.importorskip("pandas")
    matplotlib = pytest.importorskip("matplotlib")
    matplotlib.use("Agg")
    from sktree_symbolic.plotting import plot_tree

    X = pd.DataFrame({"T (K)": np.linspace(300, 400, 12)})
    y = np.where(X["T (K)"] < 350, 1.0, 2.0)
    model = SymbolicTreeRegressor(max_depth=1, basis="constant", method="exact").fit(X, y)
    assert export_text(model, precision=3).splitlines()[0] == "|--- [T (K)] <  350"
    assert "\\left[\\text{T (K)}\\right] < 350" in to_latex(model, precision=3)
    ax = plot_tree(model, precision=3)
    labels = {t.get_gid(): t.get_text() for t in ax.texts if t.get_gid()}
    assert labels["split-0"] == "$\\left[\\text{T (K)}\\right] < 350$"
    ax.figure.canvas.draw()  # mathtext parses it
    plain = plot_tree(model, precision=3, latex=False)
    assert {t.get_gid(): t.get_text() for t in plain.texts if t.get_gid()}["split-0"] == "[T (K)] < 350"


# ------------------------------------------------------------------ pickling policies
BACKENDS = ["python", "numpy", pytest.param("c", marks=needs_cc)]


@pytest.mark.parametrize("backend", BACKENDS)
def test_policy_pickle_round_trip(backend):
    model, X, _ = two_output_tree()
    policy = TreePolicy(model, backend=backend)
    again = pickle.loads(pickle.dumps(policy))
    assert again.backend == backend and again.source == policy.source
    for x in X[:5]:
        assert again(x) == policy(x)
    assert all(math.isnan(v) for v in again(np.array([np.nan, 0.0])))


@pytest.mark.parametrize("backend", BACKENDS)
def test_policy_runs_in_a_spawned_worker(backend):
    model, X, _ = two_feature_tree()
    policy = TreePolicy(model, backend=backend)
    ctx = multiprocessing.get_context("spawn")  # a fresh process: nothing inherited
    with ProcessPoolExecutor(max_workers=1, mp_context=ctx) as pool:
        got = list(pool.map(operator.call, [policy] * 4, [x.tolist() for x in X[:4]]))
    assert _close(got, predict2d(model, X[:4])[:, 0])


@needs_cc
@pytest.mark.parametrize("dtype", ["double", "float"])
def test_c_compiles_cleanly_with_strict_warnings(dtype):
    from _export_models import ALL, every_function_model

    flags = ("-O2", "-Wall", "-Wextra", "-pedantic", "-Werror", "-Wconversion" if dtype == "float" else "-O2")
    for model in [every_function_model(), *(make()[0] for make in ALL.values())]:
        compile_c(to_c(model, dtype=dtype), flags=flags)
