"""Basis functions: values, names, expressions and domain errors."""

import pickle
import re

import numpy as np
import pytest
import sympy
from sklearn.preprocessing import SplineTransformer

from sktree_symbolic import FunctionBasis, LinearBasis, PaperBasis, PolynomialBasis, SymbolicTreeRegressor


def test_paper_basis_values_follow_table_1():
    x = np.array([[0.3], [0.8]])
    Phi = PaperBasis().fit_transform(x)
    v = x[:, 0]
    e, em, e1, em1 = np.exp(v), np.exp(-v), np.exp(1 / v), np.exp(-1 / v)
    expected = np.column_stack([
        np.ones(2), v, v**2, v**3, v**4, v**5, e, v * e, v**2 * e, v**3 * e,
        em, v * em, v**2 * em, v**3 * em, v * e1, v**2 * e1, v**3 * e1, em1, v * em1,
    ])
    np.testing.assert_allclose(Phi, expected, rtol=1e-14)


def test_paper_basis_several_features_has_one_constant():
    basis = PaperBasis().fit(np.ones((2, 3)))
    names = basis.get_feature_names_out()
    assert basis.n_output_features_ == 1 + 18 * 3 == len(names)
    assert list(names[:3]) == ["1", "x0", "x0**2"]
    assert names[19] == "x1" and names[-1] == "x2*exp(-1/x2)"


def test_polynomial_basis_names_and_values():
    X = np.array([[2.0, 3.0]])
    basis = PolynomialBasis(degree=2).fit(X)
    assert list(basis.get_feature_names_out()) == ["1", "x0", "x1", "x0**2", "x0*x1", "x1**2"]
    np.testing.assert_array_equal(basis.transform(X), [[1, 2, 3, 4, 6, 9]])
    pure = PolynomialBasis(degree=3, interaction=False).fit(X)
    assert list(pure.get_feature_names_out()) == ["1", "x0", "x1", "x0**2", "x1**2", "x0**3", "x1**3"]
    assert list(LinearBasis().fit(X).get_feature_names_out()) == ["1", "x0", "x1"]


def test_function_basis_values_names_and_expressions():
    X = np.array([[0.5], [2.0]])
    basis = FunctionBasis(["sin(x)", "x*exp(1/x)"]).fit(X)
    np.testing.assert_allclose(basis.transform(X), np.column_stack(
        [np.ones(2), np.sin(X[:, 0]), X[:, 0] * np.exp(1 / X[:, 0])]), rtol=1e-14)
    assert list(basis.get_feature_names_out(["conc"])) == ["1", "sin(conc)", "conc*exp(1/conc)"]
    c = sympy.Symbol("c")
    assert basis.expressions([c])[1] == sympy.sin(c)


def test_function_basis_errors():
    with pytest.raises(ValueError, match=re.escape("FunctionBasis: cannot parse function 'x*'")):
        FunctionBasis(["x*"]).fit(np.ones((2, 1)))
    with pytest.raises(ValueError, match=re.escape(
            "FunctionBasis: function 'x*y' uses unknown symbol(s) y; a function may only use "
            "the variable 'x'.")):
        FunctionBasis(["x*y"]).fit(np.ones((2, 1)))
    with pytest.raises(ValueError, match="basis would be empty"):
        FunctionBasis([], include_constant=False).fit(np.ones((2, 1)))


def test_named_columns_give_named_basis():
    pd = pytest.importorskip("pandas")
    X = pd.DataFrame({"conc": [0.2, 0.5, 0.9, 0.4]})
    model = SymbolicTreeRegressor(max_depth=0, basis="linear").fit(X, [1.0, 2.0, 3.0, 1.5])
    assert list(model.basis_names_) == ["1", "conc"]
    assert list(model.feature_names_in_) == ["conc"]


def test_basis_pickles_without_compiled_functions():
    basis = PaperBasis().fit(np.ones((1, 1)))
    X = np.array([[0.4]])
    again = pickle.loads(pickle.dumps(basis))
    np.testing.assert_array_equal(again.transform(X), basis.transform(X))


def test_any_sklearn_transformer_is_a_basis():
    X = np.linspace(0, 1, 20).reshape(-1, 1)
    y = np.abs(X[:, 0] - 0.5)
    model = SymbolicTreeRegressor(max_depth=0, basis=SplineTransformer(n_knots=3, degree=1),
                                  coef_penalty=0.0).fit(X, y)
    assert model.objective_ == pytest.approx(0.0, abs=1e-9)
    assert model.basis_names_[0] == "x0_sp_0"
