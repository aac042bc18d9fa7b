"""output_range: certified extremes of the law over a box, against closed forms and sampling."""

import warnings

import numpy as np
import pytest

from sktree_symbolic import BoundBindingWarning, FunctionBasis, PaperBasis, SymbolicTreeRegressor
from sktree_symbolic._range import expression_range


def _quadratic_model():
    X = np.linspace(0, 2, 41).reshape(-1, 1)
    y = np.where(X[:, 0] < 1.2, 2 * X[:, 0] ** 2 - 1.4 * X[:, 0] + 0.1, 3.0 - X[:, 0])
    return SymbolicTreeRegressor(max_depth=1, coef_penalty=0.0, method="exact").fit(X, y)


def test_interior_and_boundary_extremes_match_the_closed_form():
    model = _quadratic_model()
    ranges = model.output_range([[0.0, 2.0]], tol=1e-8)
    t = model.tree_
    left, right = t.children_left[0], t.children_right[0]
    b = t.threshold[0]
    names = list(model.basis_names_)
    c0, c1, c2 = (t.coef[left][names.index(n)] for n in ("1", "x0", "x0**2"))
    vertex = -c1 / (2 * c2)  # inside [0, b]: the minimum is interior
    assert 0 < vertex < b
    lo_left = ranges[0].outputs[0]
    assert ranges[0].leaf == left
    assert lo_left.min_value == pytest.approx(c0 + c1 * vertex + c2 * vertex**2, abs=1e-8)
    assert lo_left.argmin[0] == pytest.approx(vertex, abs=1e-3)
    assert lo_left.lower <= lo_left.min_value <= lo_left.lower + 1e-8
    # the maximum of the left piece is at a boundary of its region
    ends = [c0, c0 + c1 * b + c2 * b**2]
    assert lo_left.max_value == pytest.approx(max(ends), abs=1e-8)
    d0, d1 = (t.coef[right][names.index(n)] for n in ("1", "x0"))
    hi_right = ranges[1].outputs[0]
    assert ranges[1].leaf == right
    np.testing.assert_allclose(ranges[1].box, [[b, 2.0]])
    assert hi_right.max_value == pytest.approx(d0 + d1 * b, abs=1e-8)  # at the split
    assert hi_right.min_value == pytest.approx(d0 + d1 * 2.0, abs=1e-8)


def _dense_range(model, box, n=1_000_000, seed=0):
    rng = np.random.default_rng(seed)
    P = rng.uniform(box[:, 0], box[:, 1], size=(n, box.shape[0]))
    pred = model.predict(P).reshape(n, -1)
    return pred.min(axis=0), pred.max(axis=0)


@pytest.mark.parametrize("basis", ["polynomial", "paper",
                                   FunctionBasis(["sin(3*x)", "abs(x - 0.5)", "erf(x)",
                                                  "x % 0.7", "exp(-x)*x"])])
def test_never_narrower_than_a_dense_sampling(basis):
    rng = np.random.RandomState(3)
    X = rng.uniform(0.2, 1.0, size=(40, 2))
    Y = np.column_stack([np.sin(4 * X[:, 0]) * X[:, 1], np.exp(X[:, 0]) - X[:, 1] ** 2])
    model = SymbolicTreeRegressor(max_depth=2, basis=basis, coef_penalty=1e-3,
                                  split_penalty=0.01, method="greedy").fit(X, Y)
    box = np.array([[0.2, 1.0], [0.2, 1.0]])
    ranges = model.output_range(box, tol=1e-6)
    lower = np.min([[o.lower for o in r.outputs] for r in ranges], axis=0)
    upper = np.max([[o.upper for o in r.outputs] for r in ranges], axis=0)
    sampled_lo, sampled_hi = _dense_range(model, box)
    assert np.all(lower <= sampled_lo + 1e-12) and np.all(upper >= sampled_hi - 1e-12)
    # ... and the extremes are attained to the tolerance, at states inside the box
    for r in ranges:
        for out, o in enumerate(r.outputs):
            assert o.tol <= 1e-6 + 1e-12
            for state, value in ((o.argmin, o.min_value), (o.argmax, o.max_value)):
                assert np.all(state >= r.box[:, 0]) and np.all(state <= r.box[:, 1])
                if model.apply(state[None, :])[0] == r.leaf:  # not on a region's edge
                    assert model.predict(state[None, :])[0, out] == pytest.approx(value)
    # the attained extremes are at least as extreme as any sample, to the tolerance
    best_min = np.min([[o.min_value for o in r.outputs] for r in ranges], axis=0)
    best_max = np.max([[o.max_value for o in r.outputs] for r in ranges], axis=0)
    assert np.all(best_min <= sampled_lo + 1e-6) and np.all(best_max >= sampled_hi - 1e-6)


def test_paper_functions_with_known_extremes():
    import sympy

    x = sympy.Symbol("x0", real=True)
    # x exp(-x) has its maximum 1/e at x = 1; x exp(1/x) its minimum e at x = 1
    r = expression_range(x * sympy.exp(-x), [x], [0.1], [3.0], tol=1e-9)
    assert r.max_value == pytest.approx(np.exp(-1), abs=1e-9)
    assert r.argmax[0] == pytest.approx(1.0, abs=1e-3)
    r = expression_range(x * sympy.exp(1 / x), [x], [0.2], [2.0], tol=1e-9)
    assert r.min_value == pytest.approx(np.e, abs=1e-9) and r.lower <= np.e


def test_bad_bounds_are_named():
    model = _quadratic_model()
    with pytest.raises(ValueError, match=r"bounds must be finite \(lower, upper\) pairs, one per "
                                         r"feature: an array of shape \(1, 2\)"):
        model.output_range([0.0, 2.0])
    with pytest.raises(ValueError, match="lower <= upper"):
        model.output_range([[2.0, 0.0]])


def test_paper_basis_law_stays_in_its_input_bounds():
    X = np.linspace(0.1, 0.9, 30).reshape(-1, 1)
    y = 75 * np.clip(1.5 - 2 * X[:, 0], 0, 1)
    model = SymbolicTreeRegressor(max_depth=2, basis=PaperBasis(), method="exact",
                                  prediction_bounds=(0, 75), coef_bound=1e4).fit(X, y)
    ranges = model.output_range([[0.1, 0.9]])
    assert min(r.outputs[0].lower for r in ranges) <= model.predict(X).min() + 1e-9


def _overshooting_data():
    # Samples at both ends only: a quadratic through them overshoots in the gap.
    X = np.concatenate([np.linspace(0, 0.3, 4), np.linspace(0.7, 1.0, 4)]).reshape(-1, 1)
    y = np.clip(1 - 4 * (X[:, 0] - 0.5) ** 2, 0, 0.9)
    return X, y


@pytest.mark.parametrize("method", ["exact", "milp"])
def test_box_enforced_bounds_hold_over_the_whole_box(method):
    X, y = _overshooting_data()
    params = dict(max_depth=1, basis="polynomial", coef_penalty=0.0, split_penalty=0.05,
                  prediction_bounds=(0.0, 0.9), method=method)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BoundBindingWarning)
        loose = SymbolicTreeRegressor(**params).fit(X, y)
    upper = max(r.outputs[0].upper for r in loose.output_range([[0.0, 1.0]]))
    assert upper > 0.95  # on the samples only, the law leaves its bounds between them
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BoundBindingWarning)
        boxed = SymbolicTreeRegressor(prediction_bounds_on="box", **params).fit(X, y)
    ranges = boxed.output_range([[0.0, 1.0]], tol=1e-8)
    assert max(r.outputs[0].upper for r in ranges) <= 0.9 + 1e-6 * 0.9 + 2e-8
    assert min(r.outputs[0].lower for r in ranges) >= -1e-6
    assert boxed.n_constraint_points_ >= 1
    np.testing.assert_allclose(boxed.prediction_range_[0, 1], 0.9, atol=2e-6)
    assert boxed.objective_ >= loose.objective_ - 1e-12  # a tighter problem


def test_box_mode_needs_bounds_and_a_valid_box():
    X, y = _overshooting_data()
    with pytest.raises(ValueError, match="prediction_bounds_on='box' enforces prediction_bounds"):
        SymbolicTreeRegressor(prediction_bounds_on="box", method="exact").fit(X, y)
    with pytest.raises(ValueError, match=r"prediction_box must be finite \(lower, upper\) pairs"):
        SymbolicTreeRegressor(prediction_bounds_on="box", prediction_bounds=(0, 1),
                              prediction_box=[[1.0, 0.0]], method="exact").fit(X, y)
