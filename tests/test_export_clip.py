"""Every export writes the law's output clipping ``clip(tree(x), lower, upper)`` (``clip_bounds_``).

The fitted attribute is set by hand on fitted models, and the expected values
are ``np.clip`` of the raw ``predict`` computed here, independently of the
code that writes the clipping out.
"""

from __future__ import annotations

import copy
import functools

import numpy as np
import pytest
import sympy
from _export_models import needs_cc

from sktree_symbolic import SymbolicTreeRegressor
from sktree_symbolic.export import (
    compile_c,
    compile_python,
    export_text,
    to_c,
    to_latex,
    to_python,
    to_sympy,
)
from sktree_symbolic.export.codegen import _PythonDialect

INF = np.inf


def _fit(X, y, max_depth=1):
    return SymbolicTreeRegressor(max_depth=max_depth, basis="linear", method="exact",
                                 coef_penalty=0).fit(X, y)


@functools.lru_cache(maxsize=None)
def _one_output():
    """y = 2 x below 1, 3 above: raw values from -2 to 4 on the test states."""
    X = np.linspace(0, 2, 12).reshape(-1, 1)
    return _fit(X, np.where(X[:, 0] < 1, 2 * X[:, 0], 3.0)), X


@functools.lru_cache(maxsize=None)
def _two_outputs():
    rng = np.random.default_rng(1)
    X = rng.uniform(-1, 1, (16, 2))
    Y = np.column_stack([np.where(X[:, 0] < 0.2, X[:, 1], 1 - X[:, 0]),
                         np.where(X[:, 0] < 0.2, 2.0, 0.5 * X[:, 1])])
    return _fit(X, Y), X


def _clipped(make, bounds):
    """A fresh copy of a fitted model with ``clip_bounds_`` set (the cached one stays raw)."""
    model, X = make()
    model = copy.deepcopy(model)
    model.clip_bounds_ = np.array(bounds, dtype=float)
    return model, X


def _states(X, n=400, seed=0):
    lo, hi = X.min(axis=0), X.max(axis=0)
    span = hi - lo
    rng = np.random.default_rng(seed)
    # the training box widened by its span on each side: extrapolated leaves too
    return np.vstack([X, rng.uniform(lo - span, hi + span, (n, X.shape[1]))])


def _raw(model, X):
    """The tree's prediction without clipping, as (n_samples, n_outputs)."""
    model = copy.deepcopy(model)
    model.clip_bounds_ = None  # predict clips to clip_bounds_ once the estimator knows them
    return model.predict(X).reshape(len(X), -1)


def _expected(model, X):
    """``np.clip`` of the raw prediction, per output column, as (n_samples, n_outputs)."""
    raw = _raw(model, X)
    b = model.clip_bounds_
    return np.clip(raw, b[:, 0], b[:, 1])


def _close(a, b, rtol=1e-12):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return a.shape == b.shape and np.all(np.abs(a - b) <= rtol * np.maximum(1.0, np.abs(b)))


CASES = {
    # name: (model maker, bounds); every case clips part of the states (checked below)
    "one_output": (_one_output, [[0.5, 2.5]]),
    "one_output_upper_only": (_one_output, [[-INF, 2.5]]),
    "one_output_lower_only": (_one_output, [[0.5, INF]]),
    "two_outputs": (_two_outputs, [[-0.5, 0.5], [-INF, 1.5]]),
    "two_outputs_one_unbounded": (_two_outputs, [[-INF, INF], [0.0, 1.0]]),
}


# ------------------------------------------------------------------ evaluators
def _python(model, X):
    law = compile_python(to_python(model))
    return np.array([np.atleast_1d(law(list(x))) for x in X], dtype=float)


def _c(model, X, dtype="double"):
    law = compile_c(to_c(model, dtype=dtype))
    one = np.array([np.atleast_1d(law(list(x))) for x in X], dtype=float)
    batch = law.predict(X).reshape(len(X), -1).astype(float)
    assert np.array_equal(one, batch, equal_nan=True)  # the batch entry point clips as well
    return batch


def _casadi(model, X):
    pytest.importorskip("casadi")
    f = model.to_casadi()
    return np.asarray(f.map(len(X))(X.T), dtype=float).T


def _sympy(model, X):
    syms = [sympy.Symbol(f"x{j}", real=True) for j in range(model.n_features_in_)]
    law = to_sympy(model, symbols=syms)
    laws = [law] if model.n_outputs_ == 1 else list(law)
    cols = [np.broadcast_to(np.asarray(sympy.lambdify(syms, e, "numpy")(*X.T), dtype=float),
                            (len(X),)) for e in laws]
    return np.column_stack(cols)


EVALUATORS = {
    "python": _python,
    "c": pytest.param(_c, marks=needs_cc),
    "casadi": _casadi,
    "sympy": _sympy,
}


# ------------------------------------------------------------------ values
def test_cases_clip_part_of_the_states():
    """The comparisons below mean something: each finite side cuts some states, not all."""
    for name, (make, bounds) in CASES.items():
        model, X = _clipped(make, bounds)
        X = _states(X)
        raw = _raw(model, X)
        for o, (lo, hi) in enumerate(model.clip_bounds_):
            for side, cut in ((lo, raw[:, o] < lo), (hi, raw[:, o] > hi)):
                if np.isfinite(side):
                    assert 0 < cut.sum() < len(X), (name, o, side)


@pytest.mark.parametrize("evaluate", list(EVALUATORS.values()), ids=list(EVALUATORS))
@pytest.mark.parametrize("case", list(CASES))
def test_export_equals_clipped_predict(case, evaluate):
    model, X = _clipped(*CASES[case])
    X = _states(X)
    assert _close(evaluate(model, X), _expected(model, X))


@needs_cc
@pytest.mark.parametrize("case", list(CASES))
def test_c_float_equals_clipped_predict(case):
    model, X = _clipped(*CASES[case])
    X = _states(X)
    got = _c(model, X, dtype="float")
    # float32 arithmetic: states within float rounding of a threshold may switch leaf
    t = model.tree_.threshold[~model.tree_.is_leaf]
    f = model.tree_.feature[~model.tree_.is_leaf]
    far = np.all(np.abs(X[:, f] - t) > 1e-5, axis=1)
    assert np.allclose(got[far], _expected(model, X)[far], rtol=2e-5, atol=2e-5)
    # the bounds themselves are reached (as floats)
    for o, (lo, hi) in enumerate(model.clip_bounds_):
        for side in (lo, hi):
            if np.isfinite(side):
                assert np.any(got[:, o] == np.float32(side))


# ------------------------------------------------------------------ NaN
@pytest.mark.parametrize("evaluate", list(EVALUATORS.values()), ids=list(EVALUATORS))
def test_nan_input_still_gives_nan(evaluate):
    model, X = _clipped(_two_outputs, [[-0.5, 0.5], [-INF, 1.5]])
    assert set(model.tree_.feature[~model.tree_.is_leaf]) == {0}
    X = X[:4].copy()
    X[1, 0] = np.nan
    X[2, 1] = np.nan
    out = evaluate(model, X)
    assert np.isnan(out[1]).all() and np.isfinite(out[[0, 3]]).all()
    if evaluate is _sympy:
        # The Piecewise has no NaN guard of its own (as without clipping): NaN in
        # x1, which no split uses, gives NaN in the one output whose leaf
        # expression uses x1 (x1, or 0.5*x1 in the other leaf), and Min/Max
        # (numpy's amin/amax under lambdify) keep it NaN.
        assert np.isnan(out[2]).sum() == 1
    else:
        assert np.isnan(out[2]).all()


@functools.lru_cache(maxsize=None)
def _difference():
    """Depth 0, u = x0 - x1: inf - inf is a NaN leaf value from inputs that are not NaN."""
    rng = np.random.default_rng(0)
    X = rng.uniform(-1, 1, (20, 2))
    return _fit(X, X[:, 0] - X[:, 1], max_depth=0), X


@pytest.mark.parametrize("evaluate", list(EVALUATORS.values()), ids=list(EVALUATORS))
def test_a_nan_leaf_value_is_not_clipped_to_a_bound(evaluate):
    # fmin/fmax (C, CasADi) or max(lo, u) (Python) would return the bound here
    model, _ = _clipped(_difference, [[-1.0, 1.0]])
    np.testing.assert_allclose(model.tree_.coef3[0, 0], [0.0, 1.0, -1.0], atol=1e-12)
    X = np.array([[INF, INF], [INF, 0.0], [0.0, INF], [0.25, 0.0]])
    with np.errstate(invalid="ignore"):  # inf - inf
        out = evaluate(model, X)[:, 0]
    assert np.isnan(out[0])
    assert out[1:3].tolist() == [1.0, -1.0]
    np.testing.assert_allclose(out[3], 0.25, rtol=1e-12)


def test_python_clip_keeps_nan_and_matches_np_clip():
    dialect = _PythonDialect([(-1.0, 2.0), (-INF, 0.5), (0.0, INF), (-INF, INF)])
    for v in (np.nan, -3.0, -1.0, 0.25, 2.0, 7.0, -INF, INF, -0.0):
        lines, values = dialect.clip([repr(v).replace("nan", "math.nan").replace("inf", "math.inf")] * 4)
        ns = {}
        exec("import math\n" + "\n".join(lines) + f"\nout = ({', '.join(values)},)", ns)
        expected = np.clip(v, [-1.0, -INF, 0.0, -INF], [2.0, 0.5, INF, INF])
        assert np.array_equal(ns["out"], expected, equal_nan=True), v


# ------------------------------------------------------------------ text, LaTeX, sympy
def test_sympy_is_min_max_of_the_piecewise_on_the_finite_sides():
    model, _ = _clipped(_one_output, [[0.5, 2.5]])
    raw = to_sympy(_one_output()[0], precision=3)
    lo, hi = sympy.Float("0.5", 3), sympy.Float("2.5", 3)  # as precision=3 rounds them
    assert to_sympy(model, precision=3) == sympy.Min(sympy.Max(raw, lo), hi)
    model.clip_bounds_ = np.array([[-INF, 2.5]])
    law = to_sympy(model, precision=3)
    assert law == sympy.Min(raw, hi) and not law.has(sympy.Max)


def test_export_text_states_the_clipping_per_output():
    model, _ = _clipped(_one_output, [[0.5, 2.5]])
    assert export_text(model, precision=3) == (
        "|--- x0 <  1\n"
        "|   |--- y = 2*x0  (samples: 6)\n"
        "|--- x0 >= 1\n"
        "|   |--- y = 3  (samples: 6)\n"
        "y clipped to [0.5, 2.5]\n"
    )
    model, _ = _clipped(_two_outputs, [[-INF, 0.25], [0.0, INF]])
    assert export_text(model).endswith("\ny0 clipped to (-inf, 0.25]\ny1 clipped to [0, inf)\n")
    model.clip_bounds_ = np.array([[-INF, INF], [-1.0, 1.0]])
    text = export_text(model)
    assert text.endswith("\ny1 clipped to [-1, 1]\n") and "y0 clipped" not in text


def test_latex_wraps_the_law_in_min_max():
    model, _ = _clipped(_one_output, [[0.5, 2.5]])
    raw = to_latex(_one_output()[0], precision=3)
    assert to_latex(model, precision=3) == (
        "\\min\\left(\\max\\left(" + raw + ", 0.5\\right), 2.5\\right)")
    model.clip_bounds_ = np.array([[0.5, INF]])
    assert to_latex(model, precision=3) == "\\max\\left(" + raw + ", 0.5\\right)"
    # one leaf: that leaf's expression, as leaf_expressions gives it (not clipped)
    assert to_latex(model, precision=3, leaf=1) == "2 x_{0}"
    model, _ = _clipped(_two_outputs, [[-0.5, 0.5], [-INF, 1.5]])
    raw = to_latex(_two_outputs()[0], precision=3)
    assert to_latex(model, precision=3) == (
        "\\min\\left(\\max\\left(" + raw + ", \\begin{pmatrix} -0.5 \\\\ -\\infty \\end{pmatrix}"
        "\\right), \\begin{pmatrix} 0.5 \\\\ 1.5 \\end{pmatrix}\\right)")


def test_generated_code_documents_the_clipping():
    model, _ = _clipped(_one_output, [[0.5, 2.5]])
    assert "    y clipped to [0.5, 2.5]\n" in to_python(model)
    code = to_c(model)
    assert " *   y clipped to [0.5, 2.5]\n" in code.source and code.source.startswith(
        code.header[code.header.index("/*"):code.header.index("*/") + 2])


# ------------------------------------------------------------------ no clipping: as before
@pytest.mark.parametrize("make", [_one_output, _two_outputs])
def test_none_or_unbounded_exports_exactly_as_without_the_attribute(make):
    raw = copy.deepcopy(make()[0])
    if hasattr(raw, "clip_bounds_"):
        del raw.clip_bounds_  # as a model fitted before the parameter existed
    before = _all_exports(raw)
    for bounds in (None, np.full((raw.n_outputs_, 2), [-INF, INF])):
        model, _ = _clipped(make, [[0.0, 0.0]] * raw.n_outputs_)
        model.clip_bounds_ = bounds
        assert _all_exports(model) == before


def _all_exports(model):
    out = [export_text(model), str(to_sympy(model)), to_latex(model), to_python(model),
           to_c(model).source, to_c(model).header, to_c(model, dtype="float").source]
    try:
        import casadi as ca
    except ImportError:  # pragma: no cover - depends on the environment
        return out
    x = ca.SX.sym("x", model.n_features_in_)
    return out + [str(model.to_casadi()(x))]


@pytest.mark.parametrize("bounds, match", [
    ([[0.0, 1.0], [0.0, 1.0]], r"shape \(n_outputs_, 2\) = \(1, 2\)"),
    ([0.0, 1.0], r"shape \(n_outputs_, 2\)"),
    ([[1.0, 0.0]], "lower <= upper"),
    ([[np.nan, 1.0]], "no NaN"),
    ([[INF, INF]], "lower < inf"),
])
def test_bad_clip_bounds_are_refused(bounds, match):
    model, _ = _clipped(_one_output, [[0.0, 1.0]])
    model.clip_bounds_ = np.array(bounds)
    for export in (export_text, to_sympy, to_latex, to_python, to_c):
        with pytest.raises(ValueError, match=match):
            export(model)


# ------------------------------------------------------------------ with the estimator's parameter
@pytest.mark.parametrize("evaluate", list(EVALUATORS.values()), ids=list(EVALUATORS))
def test_exports_equal_predict_of_a_model_fitted_with_clip_bounds(evaluate):
    X = np.linspace(0, 2, 12).reshape(-1, 1)
    y = np.where(X[:, 0] < 1, 2 * X[:, 0], 3.0)
    model = SymbolicTreeRegressor(max_depth=1, basis="linear", method="exact", coef_penalty=0,
                                  clip_bounds=(0.5, 2.5)).fit(X, y)
    X = _states(X)
    expected = model.predict(X).reshape(len(X), -1)
    assert _close(expected, _expected(model, X))  # predict clips
    assert _close(evaluate(model, X), expected)
