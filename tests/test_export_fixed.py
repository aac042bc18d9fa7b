"""Fixed-point C (q15, q31, q<n>): integer only, bit for bit its Python model, within its certified bound."""

from __future__ import annotations

import numpy as np
import pytest
from _export_models import (
    exp_tree,
    needs_cc,
    predict2d,
    random_states,
    step_tree,
    two_feature_tree,
    two_output_tree,
)

from sktree_symbolic.export import compile_c, to_c
from sktree_symbolic.export.fixed import fixed_point_law

MODELS = {"two_feature": two_feature_tree, "two_output": two_output_tree, "step": step_tree}


def _box(X):
    return np.column_stack([X.min(axis=0), X.max(axis=0)])


def _boundary_states(model, law, rng, per_split=400):
    """States on, just beside and one quantisation unit around every split threshold."""
    tree = model.tree_
    lo, hi = law.box[:, 0], law.box[:, 1]
    rows = []
    for node in np.flatnonzero(~tree.is_leaf):
        f, t = int(tree.feature[node]), float(tree.threshold[node])
        unit = law.input_scale[f] * 2.0**-law.n
        offsets = [0.0, -unit / 2, unit / 2, -unit, unit, -1.5 * unit, 1.5 * unit]
        for v in [t, np.nextafter(t, -np.inf), np.nextafter(t, np.inf)] + [t + o for o in offsets]:
            if lo[f] <= v <= hi[f]:
                S = rng.uniform(lo, hi, (per_split, len(lo)))
                S[:, f] = v
                rows.append(S)
    return np.vstack(rows) if rows else np.empty((0, len(lo)))


@needs_cc
@pytest.mark.parametrize("layout", ["unrolled", "table"])
@pytest.mark.parametrize("dtype", ["q15", "q31", "q11"])
@pytest.mark.parametrize("name", list(MODELS))
def test_fixed_c_is_its_python_model_bit_for_bit(name, dtype, layout):
    model, X, _ = MODELS[name]()
    code = to_c(model, dtype=dtype, box=_box(X), layout=layout)
    law = code.fixed
    lines = code.source.splitlines()
    body = "\n".join(line for line in lines if not line.lstrip().startswith(("/*", "*")))
    assert "double" not in body and "float" not in body and "math.h" not in body
    assert "/" not in body  # no division (and no comment left among the code lines)
    compiled = compile_c(code, flags=("-O2", "-Wall", "-Wextra", "-Wconversion", "-Werror"))
    rng = np.random.default_rng(4)
    Q = rng.integers(law.fmt.lo, law.fmt.hi + 1, (20_000, model.n_features_in_))
    Q[:7] = law.fmt.lo
    Q[7:14] = law.fmt.hi
    got = compiled.predict(Q.astype(law.fmt.np_io)).reshape(len(Q), -1).astype(np.int64)
    np.testing.assert_array_equal(got, law.evaluate(Q))
    one = np.atleast_1d(compiled(Q[20].astype(law.fmt.np_io).tolist()))
    np.testing.assert_array_equal(one, law.evaluate(Q[20:21])[0])


@pytest.mark.parametrize("dtype", ["q15", "q31"])
@pytest.mark.parametrize("name", list(MODELS))
def test_certified_bound_holds_on_random_and_boundary_states(name, dtype):
    model, X, _ = MODELS[name]()
    law = fixed_point_law(model, _box(X), dtype)
    rng = np.random.default_rng(11)
    S = np.vstack([random_states(X, 200_000, seed=12), _boundary_states(model, law, rng),
                   law.box[:, 0][None], law.box[:, 1][None]])
    Q = law.quantize(S, outside="raise")
    err = np.abs(law.dequantize(law.evaluate(Q)).reshape(len(S), -1) - predict2d(model, S))
    assert np.all(err <= law.bound), (err.max(axis=0), law.bound)
    # where the quantised state stays in the state's leaf, the tighter per-leaf bound holds
    same = law.route(Q) == model.apply(S)
    assert same.mean() > 0.95 and (~same).any()  # the boundary states do cross
    assert np.all(err[same] <= law.bound_away), (err[same].max(axis=0), law.bound_away)
    # and it is not loose by orders of magnitude: the arithmetic's real error reaches a good part of it
    assert np.all(err[same].max(axis=0) >= 0.05 * law.bound_away)
    if dtype == "q15":
        span = np.ptp(law.output_range, axis=1)
        assert np.all(law.bound_away <= 1e-3 * span)


def test_fixed_routes_as_the_law_routes_the_dequantised_state():
    model, X, _ = two_feature_tree()
    law = fixed_point_law(model, _box(X), "q15")
    Q = np.random.default_rng(2).integers(law.fmt.lo, law.fmt.hi + 1, (50_000, 2))
    np.testing.assert_array_equal(law.route(Q), model.apply(law.input_states(Q)))


def test_fixed_refuses_functions_and_bad_arguments():
    model, X, _ = exp_tree()
    with pytest.raises(ValueError, match=r"uses the function exp \(exp\(x0\)\)|uses the function exp"):
        to_c(model, dtype="q15", box=_box(X))
    model, X, _ = two_feature_tree()
    with pytest.raises(ValueError, match="needs box="):
        to_c(model, dtype="q15")
    with pytest.raises(ValueError, match="box is used by the fixed-point dtypes only"):
        to_c(model, dtype="float", box=_box(X))
    with pytest.raises(ValueError, match="box must be finite"):
        to_c(model, dtype="q15", box=[[0, 1]])
    with pytest.raises(ValueError, match="1 <= n <= 31"):
        to_c(model, dtype="q40", box=_box(X))
    law = fixed_point_law(model, _box(X), "q15")
    with pytest.raises(ValueError, match="outside the box"):
        law.quantize(_box(X)[:, 1][None] + 1, outside="raise")
    with pytest.raises(ValueError, match="NaN"):
        law.quantize([[np.nan, 0.0]])


def _clipped_two_output():
    import copy

    model, X, Y = two_output_tree()
    model = copy.deepcopy(model)
    # one side open, one output clipped inside its range on both sides
    model.clip_bounds_ = np.array([[-0.5, np.inf], [0.2, 1.5]])
    return model, X, Y


@needs_cc
@pytest.mark.parametrize("dtype", ["q15", "q31"])
def test_clipped_law_in_fixed_point(dtype):
    model, X, _ = _clipped_two_output()
    code = to_c(model, dtype=dtype, box=_box(X))
    law = code.fixed
    # the scaling uses the clipped range: output 1 spans [0.2, 1.5]
    np.testing.assert_allclose(law.output_range[1], [0.2, 1.5])
    assert law.output_range[0, 0] == -0.5
    compiled = compile_c(code, flags=("-O2", "-Wall", "-Wextra", "-Wconversion", "-Werror"))
    Q = np.random.default_rng(8).integers(law.fmt.lo, law.fmt.hi + 1, (20_000, 2))
    got = compiled.predict(Q.astype(law.fmt.np_io)).reshape(len(Q), -1).astype(np.int64)
    np.testing.assert_array_equal(got, law.evaluate(Q))
    S = np.vstack([random_states(X, 100_000, seed=9), _boundary_states(model, law, np.random.default_rng(1))])
    Qs = law.quantize(S)
    err = np.abs(law.dequantize(law.evaluate(Qs)) - predict2d(model, S))
    same = law.route(Qs) == model.apply(S)
    assert np.all(err <= law.bound) and np.all(err[same] <= law.bound_away)
    # the clip bounds themselves are reached, within the certified error
    Y = law.dequantize(law.evaluate(Qs))
    assert abs(Y[:, 1].min() - 0.2) <= law.bound_away[1] and abs(Y[:, 1].max() - 1.5) <= law.bound_away[1]
