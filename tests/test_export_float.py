"""``to_c(dtype="float")`` is float throughout: no double literal, call or silent promotion."""

from __future__ import annotations

import numpy as np
import pytest
from _export_models import ALL, every_function_model, needs_cc, predict2d, random_states

from sktree_symbolic.export import compile_c, to_c

# -Wdouble-promotion flags every float silently widened to double (a literal
# without f, exp instead of expf, a double temporary); -Werror makes it fatal.
STRICT = ("-O2", "-Wall", "-Wextra", "-Wdouble-promotion", "-Wfloat-conversion", "-Werror")


def _far_from_thresholds(model, X, tol=1e-5):
    tree = model.tree_
    inner = ~tree.is_leaf
    t, f = tree.threshold[inner], tree.feature[inner]
    return np.all(np.abs(X[:, f] - t) > tol, axis=1)


@needs_cc
@pytest.mark.parametrize("name", list(ALL))
def test_float_code_has_no_double_and_matches_predict(name):
    model, X, _ = ALL[name]()
    code = to_c(model, dtype="float")
    assert "double" not in code.source and "double" not in code.header
    law = compile_c(code, flags=STRICT)  # fails on any promotion warning
    widen = 0.0 if name == "exp" else 0.3
    S = np.vstack([X, random_states(X, 400, seed=3, widen=widen)])
    got = law.predict(S).reshape(len(S), -1)
    assert got.dtype == np.float32
    far = _far_from_thresholds(model, S)
    expected = predict2d(model, S)
    np.testing.assert_allclose(got[far], expected[far], rtol=3e-6, atol=3e-6 * np.abs(expected).max())


@needs_cc
def test_every_function_in_float_uses_the_f_variant():
    model = every_function_model()
    code = to_c(model, dtype="float")
    for call in ("expf(", "logf(", "sqrtf(", "sinf(", "acoshf(", "erfcf(", "powf(", "fmodf("):
        assert call in code.source
    law = compile_c(code, flags=STRICT)
    X = np.linspace(0.15, 0.85, 50).reshape(-1, 1)
    expected = model.predict(X)
    np.testing.assert_allclose(law.predict(X), expected, rtol=1e-5, atol=1e-5 * np.abs(expected).max())


@needs_cc
@pytest.mark.parametrize("dtype", ["float", "double"])
@pytest.mark.parametrize("name", ["step", "two_feature", "depth0", "two_output"])
def test_table_layout_equals_unrolled_bit_for_bit(name, dtype):
    model, X, _ = ALL[name]()
    flags = STRICT if dtype == "float" else ("-O2", "-Wall", "-Wextra", "-Werror")
    table = to_c(model, dtype=dtype, layout="table")
    assert "static const" in table.source and ("double" not in table.source) == (dtype == "float")
    a = compile_c(to_c(model, dtype=dtype), flags=flags)
    b = compile_c(table, flags=flags)
    S = np.vstack([X, random_states(X, 2000, seed=5, widen=0.5)])
    S[::97, 0] = np.nan
    ya, yb = a.predict(S), b.predict(S)
    np.testing.assert_array_equal(ya.view(np.uint8), yb.view(np.uint8))
    assert np.isnan(yb.reshape(len(S), -1)[::97]).all()


def test_table_layout_refusals():
    from _export_models import exp_tree

    model, X, _ = exp_tree()
    with pytest.raises(ValueError, match=r'layout="table" needs every used basis function to be a product'):
        to_c(model, layout="table")
    with pytest.raises(ValueError, match='layout must be "unrolled" or "table"'):
        to_c(model, layout="tables")
