"""output_range: certified extremes of the law over a box, against closed forms and sampling."""

import warnings

import numpy as np
import pytest
from sklearn.exceptions import ConvergenceWarning

from sktree_symbolic import BoundBindingWarning, FunctionBasis, PaperBasis, SymbolicTreeRegressor
from sktree_symbolic._range import expression_range
from sktree_symbolic.testing import PastTheDeadline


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
    assert boxed.prediction_bounds_certified_ is True
    assert boxed.prediction_range_tol_[0] <= 1e-7 * 0.9
    np.testing.assert_allclose(boxed.prediction_range_[0, 1], 0.9, atol=2e-6)
    assert boxed.objective_ >= loose.objective_ - 1e-12  # a tighter problem


def test_box_mode_needs_bounds_and_a_valid_box():
    X, y = _overshooting_data()
    with pytest.raises(ValueError, match="prediction_bounds_on='box' enforces prediction_bounds"):
        SymbolicTreeRegressor(prediction_bounds_on="box", method="exact").fit(X, y)
    with pytest.raises(ValueError, match=r"prediction_bounds_on must be 'samples', 'box' or a box: "
                                         r"finite \(lower, upper\) pairs"):
        SymbolicTreeRegressor(prediction_bounds_on=[[1.0, 0.0]], prediction_bounds=(0, 1),
                              method="exact").fit(X, y)


def _clipped_model():
    # The leaves' quadratics run far past the clip bounds at the ends of the box.
    X = np.linspace(-1, 1, 40).reshape(-1, 1)
    y = np.clip(2 * X[:, 0] + 0.3 * np.sin(5 * X[:, 0]), -0.5, 0.5)
    return SymbolicTreeRegressor(max_depth=1, basis="polynomial", clip_bounds=(-0.5, 0.5),
                                 method="exact").fit(X, y)


def _per_leaf_samples(model, values, grid):
    leaf_of = model.apply(grid)
    return {leaf: values[leaf_of == leaf] for leaf in np.unique(leaf_of)}


def test_the_range_of_a_clipped_law_is_the_range_of_predict():
    model = _clipped_model()
    grid = np.linspace(-1, 1, 400_001).reshape(-1, 1)  # spacing 5e-6: slopes < 5 move < 2.5e-5
    sampled = _per_leaf_samples(model, model.predict(grid), grid)
    raw = _per_leaf_samples(model, model.tree_.predict(grid, model.basis_.transform(grid))[:, 0],
                            grid)
    clipped = model.output_range([[-1.0, 1.0]], tol=1e-8)
    unclipped = model.output_range([[-1.0, 1.0]], tol=1e-8, clipped=False)
    assert [r.leaf for r in clipped] == [r.leaf for r in unclipped] == sorted(sampled)
    for ranges, values in ((clipped, sampled), (unclipped, raw)):
        for r in ranges:
            o, v = r.outputs[0], values[r.leaf]
            assert o.converged and o.stopped_by is None and o.tol <= 1e-8
            assert o.lower <= v.min() + 1e-12 and o.upper >= v.max() - 1e-12  # contains them
            assert o.min_value == pytest.approx(v.min(), abs=3e-5)  # and is no wider
            assert o.max_value == pytest.approx(v.max(), abs=3e-5)
    # the clipped law stays in its clip bounds, reached at both ends; its raw leaves do not
    assert min(r.outputs[0].lower for r in clipped) == -0.5
    assert max(r.outputs[0].upper for r in clipped) == 0.5
    assert min(r.outputs[0].min_value for r in unclipped) < -1.0
    assert max(r.outputs[0].max_value for r in unclipped) > 1.0


def _counting_searches(monkeypatch, max_boxes=None):
    """Wrap the range search: record the boxes of every bound evaluation, per search,
    and (given ``max_boxes``) cap each search's work, as a law too hard for it would."""
    from sktree_symbolic import _range

    minimize, searches = _range._minimize, []

    def wrapped(point, bound, lo, hi, tol, boxes, *args, **kwargs):
        calls = []
        searches.append(calls)

        def counted(blo, bhi):
            calls.append(blo.shape[0])
            return bound(blo, bhi)

        return minimize(point, counted, lo, hi, tol, boxes if max_boxes is None else max_boxes,
                        *args, **kwargs)

    monkeypatch.setattr(_range, "_minimize", wrapped)
    return searches


def test_a_search_past_its_deadline_stops_after_one_box_with_certified_bounds(monkeypatch):
    from sktree_symbolic._problem import Deadline
    from sktree_symbolic._range import output_range

    model = _quadratic_model()
    searches = _counting_searches(monkeypatch)
    ranges = output_range(model, np.array([[0.0, 2.0]]), tol=1e-12, deadline=Deadline(0.0))
    assert searches == [[1]] * 4  # min and max of two leaves, one box each: no more work
    grid = np.linspace(0.0, 2.0, 200_001).reshape(-1, 1)
    sampled = _per_leaf_samples(model, model.predict(grid), grid)
    # the left leaf's quadratic has an interior minimum: one box cannot settle it (the
    # right leaf is linear, which a single interval evaluation bounds exactly)
    assert [r.outputs[0].converged for r in ranges] == [False, True]
    for r in ranges:
        o = r.outputs[0]
        assert o.stopped_by == (None if o.converged else "time_limit")
        assert o.converged or o.tol > 1e-12
        v = sampled[r.leaf]
        assert o.lower <= v.min() and o.upper >= v.max()  # still certified, only looser
        assert o.tol == max(o.min_value - o.lower, o.upper - o.max_value)
    # the public method takes a time limit in seconds, checked
    late = model.output_range([[0.0, 2.0]], tol=1e-12, time_limit=1e-9)
    assert [r.outputs[0].stopped_by for r in late] == ["time_limit", None]
    with pytest.raises(ValueError, match=r"time_limit must be a positive number of seconds or "
                                         r"None; got -1\."):
        model.output_range([[0.0, 2.0]], time_limit=-1)


def test_a_search_stopped_by_max_boxes_says_so():
    model = _quadratic_model()
    ranges = model.output_range([[0.0, 2.0]], tol=1e-12, max_boxes=3)
    assert [r.outputs[0].stopped_by for r in ranges] == ["max_boxes", None]  # as above
    assert [r.outputs[0].converged for r in ranges] == [False, True]
    assert ranges[0].outputs[0].tol > 1e-12
    assert all(r.outputs[0].converged for r in model.output_range([[0.0, 2.0]], tol=1e-6))


BOX_PARAMS = dict(max_depth=1, basis="polynomial", coef_penalty=0.0, split_penalty=0.05,
                  prediction_bounds=(0.0, 0.9), prediction_bounds_on="box")


def test_box_bounds_the_range_search_did_not_prove_are_not_claimed(monkeypatch):
    # A law too hard for the range search (here: its work capped at 20 boxes) is not
    # certified within the bounds: the fit says so, in an attribute and a warning.
    from sktree_symbolic import UncertifiedBoundsWarning

    X, y = _overshooting_data()
    _counting_searches(monkeypatch, max_boxes=20)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "prediction_bounds=.* bind", BoundBindingWarning)
        with pytest.warns(UncertifiedBoundsWarning,
                          match=r"prediction_bounds_on='box': after \d+ rounds \(\d+ constraint "
                                r"points\) the range search stopped \(max_boxes\) before it "
                                r"certified prediction_bounds=\(0\.0, 0\.9\): the law keeps them "
                                r"at every state it tried, but its certified range is .*; the "
                                r"law is returned as it is, with "
                                r"prediction_bounds_certified_=False\."):
            model = SymbolicTreeRegressor(method="exact", **BOX_PARAMS).fit(X, y)
    assert model.prediction_bounds_certified_ is False
    tol = 1e-6 * 0.9
    lo, hi = model.prediction_range_[0]
    assert lo < -tol or hi > 0.9 + tol  # what is reported as not proven is not proven
    assert model.prediction_range_tol_[0] > 0.1 * tol
    grid = np.linspace(0, 1, 100_001).reshape(-1, 1)
    pred = model.predict(grid)
    assert lo <= pred.min() and hi >= pred.max()  # ... and still a valid enclosure


def test_a_box_fit_keeps_its_time_limit_in_the_range_search(monkeypatch):
    # The deadline (1 ms) has passed when the range search starts: it bounds one box per
    # search and the fit returns at once, uncertified, with the warning.
    from sktree_symbolic import UncertifiedBoundsWarning

    X, y = _overshooting_data()
    searches = _counting_searches(monkeypatch)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        warnings.filterwarnings("ignore", "prediction_bounds=.* bind", BoundBindingWarning)
        with pytest.warns(UncertifiedBoundsWarning, match=r"after 1 rounds \(0 constraint "
                                                          r"points\)"):
            model = SymbolicTreeRegressor(method="exact", time_limit=1e-3, **BOX_PARAMS).fit(X, y)
    assert model.prediction_bounds_certified_ is False
    assert searches and all(calls == [1] for calls in searches)


def test_a_box_fit_with_a_time_limit_returns_by_it():
    # 1.5 x the limit + 1 s (the issue's margin), counted as work past the deadline so that a
    # loaded machine does not decide: a cubic law in two features, whose range search takes
    # far longer than the limit (3.6 s before the fix).
    rng = np.random.default_rng(0)
    X = rng.uniform(-1, 1, size=(30, 2))
    y = np.sin(3 * X[:, 0]) + X[:, 1] ** 2 + 0.1 * rng.normal(size=30)
    SymbolicTreeRegressor(max_depth=0, basis="cubic").fit(X, y)  # once per process: imports
    with PastTheDeadline(1.0) as clock, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = SymbolicTreeRegressor(max_depth=1, basis="cubic", prediction_bounds=(-1, 1),
                                      prediction_bounds_on="box", time_limit=1.0).fit(X, y)
    assert clock.work_after <= 0.5 * 1.0 + 1.0, clock
    assert model.solve_time_ <= clock.wall


@pytest.mark.parametrize("text", ["x0**3 - 2*x0*x1**2 + 0.5*x1 - 0.3",
                                  "exp(-x0)*sin(3*x1) + x0**2*tanh(x1)",
                                  "x0*x1/(x0**2 + 0.1) + erf(x1 - x0)"])
def test_the_centred_bound_holds_on_random_boxes(text):
    # lower <= the expression at every sampled state of the box, and where the
    # expression is monotone the box shrinks to the face that keeps its minimum:
    # moving a state onto that face never raises the expression.
    import sympy
    from scipy import special

    from sktree_symbolic._range import _centred_bound, _smooth

    x0, x1 = symbols = [sympy.Symbol("x0", real=True), sympy.Symbol("x1", real=True)]
    expr = sympy.sympify(text, locals={"x0": x0, "x1": x1})
    assert _smooth(expr)
    gradient = [sympy.diff(expr, s) for s in symbols]
    fn = sympy.lambdify(symbols, expr, [{"erf": special.erf}, "numpy"])
    rng = np.random.default_rng(0)
    centre = rng.uniform(-1, 1, size=(400, 2))
    width = 10.0 ** rng.uniform(-6, 0, size=(400, 1)) * rng.uniform(0.2, 1, size=(400, 2))
    blo, bhi = centre - width, centre + width
    u = rng.uniform(size=(400, 2000, 2))
    P = blo[:, None, :] + u * (bhi - blo)[:, None, :]
    shrunk = 0
    for sign in (1.0, -1.0):
        lower, slo, shi = _centred_bound(expr, gradient, symbols, blo, bhi, sign, True)
        values = sign * fn(P[..., 0], P[..., 1])
        assert np.all(lower[:, None] <= values)
        assert np.all((slo >= blo) & (shi <= bhi) & (slo <= shi))
        on_face = np.clip(P, slo[:, None, :], shi[:, None, :])
        assert np.all(sign * fn(on_face[..., 0], on_face[..., 1]) <= values + 1e-12 * (
            1 + np.abs(values)))
        shrunk += int(np.count_nonzero(shi - slo < bhi - blo))
    assert shrunk > 100  # (its tightness: the next test's box count)


def test_a_cubic_law_in_two_features_closes_to_a_tight_tolerance(monkeypatch):
    # The issue's case (cubic basis, depth 1, 30 x 2): the natural interval bound
    # alone stopped at max_boxes 1e4 times above tol; counted in boxes, not seconds.
    rng = np.random.default_rng(0)
    X = rng.uniform(-1, 1, size=(30, 2))
    y = np.sin(3 * X[:, 0]) + X[:, 1] ** 2 + 0.1 * rng.normal(size=30)
    model = SymbolicTreeRegressor(max_depth=1, basis="cubic", method="exact").fit(X, y)
    box = np.array([[-1.0, 1.0], [-1.0, 1.0]])
    searches = _counting_searches(monkeypatch)
    ranges = model.output_range(box, tol=1e-9)
    assert max(sum(calls) for calls in searches) < 20_000
    P = np.vstack([rng.uniform(-1, 1, size=(1_000_000, 2)),
                   np.stack(np.meshgrid(*[np.linspace(-1, 1, 1001)] * 2), -1).reshape(-1, 2)])
    sampled = _per_leaf_samples(model, model.predict(P), P)
    for r in ranges:
        o, v = r.outputs[0], sampled[r.leaf]
        assert o.converged and o.tol <= 1e-9
        assert o.lower <= v.min() and o.upper >= v.max()  # contains every sample
        # and is tight: its extremes are attained (on the leaf's closed region) and at
        # least as extreme as any sample
        assert o.min_value <= v.min() + 1e-12 and o.max_value >= v.max() - 1e-12
        for state, value in ((o.argmin, o.min_value), (o.argmax, o.max_value)):
            assert np.all(state >= r.box[:, 0]) and np.all(state <= r.box[:, 1])
            leaf_value = model.basis_.transform(state[None, :])[0] @ model.tree_.coef3[r.leaf][0]
            assert leaf_value == pytest.approx(value, abs=1e-12)


def test_states_where_the_expression_is_undefined_or_unbounded():
    # sqrt is undefined left of 0: such a state is never taken as attaining the maximum
    # (it made the maximum +inf, then the search failed); log is unbounded below at 0.
    import sympy

    x = sympy.Symbol("x0", real=True)
    r = expression_range(sympy.sqrt(x), [x], [-1.0], [1.0], tol=1e-9)
    assert (r.min_value, r.max_value) == (0.0, 1.0) and r.converged
    assert r.lower <= 0.0 and 1.0 <= r.upper <= 1.0 + 1e-9
    r = expression_range(sympy.log(x), [x], [-1.0], [1.0], tol=1e-9, max_boxes=1000)
    assert r.lower == r.min_value == -np.inf and r.max_value == 0.0 and r.tol <= 1e-9


def test_box_bounds_constrain_the_raw_leaves_of_a_clipped_law():
    # Clipped to the same bounds the law always looks within them; the box loop still
    # makes the leaves' expressions keep them (the leaf LP constrains the expressions).
    X, y = _overshooting_data()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BoundBindingWarning)
        model = SymbolicTreeRegressor(method="exact", clip_bounds=(0.0, 0.9), **BOX_PARAMS).fit(X, y)
    assert model.prediction_bounds_certified_ is True and model.n_constraint_points_ >= 1
    raw = model.output_range([[0.0, 1.0]], tol=1e-8, clipped=False)
    assert max(r.outputs[0].upper for r in raw) <= 0.9 + 1e-6 * 0.9 + 2e-8
    np.testing.assert_allclose(model.prediction_range_[0, 1], 0.9, atol=2e-6)


def test_a_search_step_bounds_at_most_chunk_boxes(monkeypatch):
    # Abs has no centred bound, so this search opens many boxes: each step still
    # bounds at most CHUNK of them (the deadline is looked at after every step).
    import sympy

    from sktree_symbolic._range import CHUNK

    x0, x1 = sympy.symbols("x0 x1", real=True)
    searches = _counting_searches(monkeypatch)
    expr = sympy.Abs(x0 - 0.3) + x0 * x1 - x1**2 + 0.2 * sympy.Abs(x1 + 0.1)
    r = expression_range(expr, [x0, x1], [-1.0, -1.0], [1.0, 1.0], tol=1e-12, max_boxes=40_000)
    assert r.stopped_by == "max_boxes"
    assert max(max(calls) for calls in searches) == CHUNK
    assert sum(searches[0]) > 40_000


# The right leaf of the law the issue's box fit (cubic, depth 1, 30 x 2, seed 4) returned:
# the natural interval bound stopped at max_boxes with tolerance 4.9e-3, its maximum found
# within the bound 1, so the fit took the law for certified. It leaves the bound by 3.8e-4.
ISSUE_LEAF = dict(
    coef=[0.6334863889917413, 0.8078263448597153, 0.053939722164304635, 0.6592814200162149,
          -1.1224757996490857, -1.8318183761526647, -1.9970942382025052, 0.8417350214134038,
          2.741318960860806, 0.3417947617094527],
    lo=[0.5413744501208512, -0.916063925637459], hi=[0.9683059998622427, 0.9250148226527568])


def _issue_leaf():
    import sympy

    x0, x1 = symbols = [sympy.Symbol("x0", real=True), sympy.Symbol("x1", real=True)]
    terms = [1, x0, x1, x0**2, x0 * x1, x1**2, x0**3, x0**2 * x1, x0 * x1**2, x1**3]
    expr = sum(float(c) * t for c, t in zip(ISSUE_LEAF["coef"], terms, strict=True))
    fn = sympy.lambdify(symbols, expr, "numpy")
    return expr, symbols, fn


def test_the_issue_law_closes_and_shows_where_it_leaves_the_bound(monkeypatch):
    from sktree_symbolic import _range

    expr, symbols, fn = _issue_leaf()
    lo, hi = ISSUE_LEAF["lo"], ISSUE_LEAF["hi"]
    searches = _counting_searches(monkeypatch)
    r = expression_range(expr, symbols, lo, hi, tol=2e-7)
    assert r.converged and r.tol <= 2e-7
    assert max(sum(calls) for calls in searches) < 5_000  # boxes, not seconds
    assert r.max_value > 1 + 3e-4 and fn(*r.argmax) == pytest.approx(r.max_value, abs=1e-12)
    rng = np.random.default_rng(0)
    P = rng.uniform(lo, hi, size=(1_000_000, 2))
    values = fn(P[:, 0], P[:, 1])
    assert r.lower <= values.min() and r.upper >= values.max()
    assert r.max_value >= values.max() - 1e-12 and r.min_value <= values.min() + 1e-12
    # the natural bound alone, as before: stopped by the work bound, far from tol
    monkeypatch.setattr(_range, "_smooth", lambda expr: False)
    natural = expression_range(expr, symbols, lo, hi, tol=2e-7, max_boxes=20_000)
    assert natural.stopped_by == "max_boxes" and natural.tol > 1e-4


def test_a_law_still_leaving_the_bounds_after_the_last_round_is_not_certified(monkeypatch):
    from sktree_symbolic import UncertifiedBoundsWarning, _box

    monkeypatch.setattr(_box, "MAX_BOX_ROUNDS", 1)
    X, y = _overshooting_data()
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "prediction_bounds=.* bind", BoundBindingWarning)
        with pytest.warns(UncertifiedBoundsWarning,
                          match=r"after 1 rounds \(0 constraint points\) the law still leaves "
                                r"prediction_bounds=\(0\.0, 0\.9\) inside the box, e\.g\. at "
                                r"\[0\.\d+\] \(certified range \[\[.*\]\]\); the law is returned "
                                r"as it is, with prediction_bounds_certified_=False\. Raise "
                                r"time_limit or widen the bounds\."):
            model = SymbolicTreeRegressor(method="exact", **BOX_PARAMS).fit(X, y)
    assert model.prediction_bounds_certified_ is False
    assert model.prediction_range_[0, 1] > 0.95  # the overshoot between the samples
