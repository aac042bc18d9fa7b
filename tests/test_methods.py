"""Issue 27 item 3 and issue 23 item 1 (estimator side): the 16-parameter constructor, the
method configuration objects, the former parameters' errors, one candidate set for every
method."""

import re

import numpy as np
import pytest
from brute_force import best_tree_cost
from sklearn.base import clone
from sklearn.model_selection import GridSearchCV
from sklearn.utils._param_validation import InvalidParameterError

from sktree_symbolic import SymbolicTreeRegressor, _estimator
from sktree_symbolic._settings import MOVED, for_method, solver_settings
from sktree_symbolic.methods import MILP, Exact, Greedy, ObliqueSplits

NEW_PARAMETERS = ["max_depth", "basis", "split_penalty", "coef_penalty", "coef_bound",
                  "prediction_bounds", "prediction_bounds_on", "clip_bounds", "output_weights",
                  "split_type", "max_thresholds", "method", "time_limit", "mip_gap", "n_jobs",
                  "verbose"]


def _data(n=12, p=1, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1, 1, size=(n, p))
    y = np.where(X[:, 0] > 0.2, 1.0 - X[:, 0], X[:, 0] ** 2) + 0.05 * rng.normal(size=n)
    return X, y


def _spy_settings(monkeypatch):
    """The SolverSettings and method each solver run of a fit received."""
    seen = []
    real = _estimator.run

    def run(problem, method):
        seen.append((method, problem.settings))
        return real(problem, method)

    monkeypatch.setattr(_estimator, "run", run)
    return seen


def test_the_constructor_has_the_sixteen_parameters():
    assert sorted(SymbolicTreeRegressor().get_params(deep=False)) == sorted(NEW_PARAMETERS)


@pytest.mark.parametrize("name", sorted(MOVED))
def test_a_former_parameter_is_an_error_naming_its_new_place(name):
    message = f"{name!r} is now {MOVED[name]}"
    with pytest.raises(TypeError, match=re.escape(message)):
        SymbolicTreeRegressor(**{name: 1})
    with pytest.raises(TypeError, match=re.escape(message)):
        SymbolicTreeRegressor().set_params(**{name: 1})


def test_the_errors_say_where_each_former_parameter_went():
    with pytest.raises(TypeError, match=re.escape(
            "'screen_splits' is now method=Greedy(screen_splits=...)")):
        SymbolicTreeRegressor(screen_splits=8)
    with pytest.raises(TypeError, match=re.escape(
            "'prediction_box' is now prediction_bounds_on=<array of shape (n_features, 2)>")):
        SymbolicTreeRegressor().set_params(prediction_box=[[0, 1]])
    with pytest.raises(TypeError, match=re.escape(
            "SymbolicTreeRegressor.__init__() got an unexpected keyword argument 'nope'")):
        SymbolicTreeRegressor(nope=1)


def test_configs_are_sklearn_parameters_nested_in_the_estimator():
    model = SymbolicTreeRegressor(method=Greedy(screen_splits=8), split_type=ObliqueSplits())
    params = model.get_params()
    assert params["method__screen_splits"] == 8 and params["split_type__max_features"] == 2
    model.set_params(method__refine="exact", split_type__margin=1e-3)
    assert model.method.refine == "exact" and model.split_type.margin == 1e-3
    with pytest.raises(ValueError, match=re.escape(
            "method__screen_splits sets a field of method's object, but method='greedy' is a "
            "name; give the object")):
        SymbolicTreeRegressor(method="greedy").set_params(method__screen_splits=8)
    copy = clone(model)
    assert copy.method is not model.method and copy.method.get_params() == model.method.get_params()
    assert repr(copy) == ("SymbolicTreeRegressor(method=Greedy(refine='exact', screen_splits=8),\n"
                          "                      split_type=ObliqueSplits(margin=0.001))")
    assert repr(MILP(solver="appsi_highs")) == "MILP(solver='appsi_highs')"
    assert repr(Exact()) == "Exact()"


def test_grid_search_reaches_the_greedy_config(monkeypatch):
    seen = _spy_settings(monkeypatch)
    X, y = _data(n=20)
    search = GridSearchCV(SymbolicTreeRegressor(max_depth=1, basis="linear", method=Greedy()),
                          {"method__screen_splits": [3, 5]}, cv=2).fit(X, y)
    assert sorted({s.screen_splits for _, s in seen}) == [3, 5]
    assert search.best_params_["method__screen_splits"] in (3, 5)
    assert search.best_estimator_.method.screen_splits == search.best_params_["method__screen_splits"]


@pytest.mark.parametrize("param, value, message", [
    ("method", Greedy(screen_splits=0), "The 'method.screen_splits' parameter of "
     "SymbolicTreeRegressor must be None or an int in the range [1, inf). Got 0 instead."),
    ("method", Greedy(refine="lookahead"), "The 'method.refine' parameter"),
    ("method", Greedy(refine_depth=0), "The 'method.refine_depth' parameter"),
    ("method", MILP(solver=3), "The 'method.solver' parameter of SymbolicTreeRegressor must be "
     "an instance of 'str'"),
    ("method", MILP(options=[1]), "The 'method.options' parameter"),
    ("split_type", ObliqueSplits(max_features=0), "The 'split_type.max_features' parameter"),
    ("split_type", ObliqueSplits(margin=1.5), "The 'split_type.margin' parameter of "
     "SymbolicTreeRegressor must be a float in the range (0.0, 1.0). Got 1.5 instead."),
    ("max_thresholds", 0, "The 'max_thresholds' parameter"),
    ("prediction_bounds_on", "boxes", "The 'prediction_bounds_on' parameter"),
])
def test_each_config_validates_its_fields_in_fit(param, value, message):
    model = SymbolicTreeRegressor(**{param: value})  # stored untouched
    assert model.get_params()[param] is value
    with pytest.raises(InvalidParameterError, match=re.escape(message)):
        model.fit(*_data())


def test_the_configs_map_onto_the_solver_settings():
    model = SymbolicTreeRegressor(method=MILP(solver="appsi_highs", options={"presolve": "off"}),
                                  n_jobs=2, split_type=ObliqueSplits(max_features=1, margin=1e-3),
                                  mip_gap=1e-6, verbose=True)
    s = solver_settings(model)
    assert (s.solver, s.solver_options, s.threads, s.n_jobs) == ("appsi_highs", {"presolve": "off"},
                                                                  2, 2)
    assert (s.split_type, s.max_split_features, s.split_margin) == ("oblique", 1, 1e-3)
    assert (s.mip_gap, s.verbose) == (1e-6, True)
    assert (s.screen_splits, s.refine, s.refine_depth, s.max_thresholds) == (16, None, 2, 32)
    s = solver_settings(SymbolicTreeRegressor(method=Greedy(8, "exact", None), max_thresholds=5))
    assert (s.screen_splits, s.refine, s.refine_depth, s.max_thresholds) == (8, "exact", None, 5)
    assert (s.solver, s.solver_options, s.threads, s.split_type) == ("highs", None, None, "axis")
    assert solver_settings(SymbolicTreeRegressor(split_type="oblique")).max_split_features == 2
    # joblib's convention for n_jobs, HiGHS's default without it
    from joblib import effective_n_jobs

    assert solver_settings(SymbolicTreeRegressor(n_jobs=-1)).threads == effective_n_jobs(-1)


def test_max_thresholds_is_the_candidate_set_of_the_method_that_runs():
    s = solver_settings(SymbolicTreeRegressor())
    assert for_method(s, "exact", "auto", False).exact_max_thresholds is None
    assert for_method(s, "greedy", "auto", False).max_thresholds == 32
    assert for_method(s, "exact", None, False).exact_max_thresholds is None
    s = solver_settings(SymbolicTreeRegressor(max_thresholds=4))
    assert for_method(s, "exact", 4, False).exact_max_thresholds == 4
    # the MILP's exact stages (start, tie break) and greedy's completion keep all thresholds
    assert for_method(s, "greedy", 4, False).exact_max_thresholds is None
    assert for_method(s, "milp", None, False).exact_max_thresholds is None
    with pytest.raises(ValueError, match=re.escape(
            "max_thresholds=4 thins the candidate thresholds, but method='auto' chose 'milp', "
            "whose thresholds are continuous variables")):
        for_method(s, "milp", 4, True)


def test_an_int_max_thresholds_is_refused_by_the_milp():
    with pytest.raises(ValueError, match=re.escape(
            "max_thresholds=4 thins the candidate thresholds, but method='milp'")):
        SymbolicTreeRegressor(max_depth=1, method="milp", max_thresholds=4).fit(*_data())


def test_an_exact_fit_over_thinned_candidates_is_certified_over_those_candidates(monkeypatch):
    X, y = _data(n=14, p=2, seed=3)
    params = dict(max_depth=2, basis="linear", split_penalty=1e-3, coef_penalty=1e-3,
                  coef_bound=10.0, mip_gap=1e-9, method="exact")
    seen = _spy_settings(monkeypatch)
    thinned = SymbolicTreeRegressor(max_thresholds=4, **params).fit(X, y)
    assert seen[-1][1].exact_max_thresholds == 4
    full = SymbolicTreeRegressor(**params).fit(X, y)
    Phi = thinned.basis_.transform(X)
    w = np.ones(len(y))
    over_candidates = best_tree_cost(X, Phi, y, w, 2, 1e-3, 1e-3, (-10.0, 10.0), max_thresholds=4)
    optimum = best_tree_cost(X, Phi, y, w, 2, 1e-3, 1e-3, (-10.0, 10.0))
    assert thinned.optimality_scope_ == "candidate thresholds" and thinned.is_optimal_
    assert thinned.solver_stats_["thinned"]
    assert thinned.objective_ == pytest.approx(over_candidates, abs=1e-6)
    assert full.optimality_scope_ == "all splits" and full.is_optimal_
    assert full.objective_ == pytest.approx(optimum, abs=1e-6)
    # the thinned optimum is no better, and here worse: the certificate is over the candidates
    assert thinned.objective_ > full.objective_ + 1e-4
    header = thinned.export_text().splitlines()[0]
    assert header == ("# optimal over the candidate thresholds only (max_thresholds=4), not over "
                      "all splits")
    assert not full.export_text().startswith("#")


@pytest.mark.filterwarnings("ignore:prediction_bounds=.* bind")
def test_a_box_as_array_is_the_box_of_the_training_data():
    X, y = _data(n=16, seed=5)
    params = dict(max_depth=1, basis="polynomial", method="exact", prediction_bounds=(0.0, 0.8))
    box = np.column_stack([X.min(axis=0), X.max(axis=0)])
    as_box = SymbolicTreeRegressor(prediction_bounds_on="box", **params).fit(X, y)
    as_array = SymbolicTreeRegressor(prediction_bounds_on=box, **params).fit(X, y)
    np.testing.assert_array_equal(as_box.tree_.coef, as_array.tree_.coef)
    # the bounds hold over the box only through a constraint point off the samples
    assert as_box.n_constraint_points_ == as_array.n_constraint_points_ == 1
    assert as_array.prediction_bounds_certified_
    lo, hi = as_array.prediction_range_[0]
    assert -1e-6 <= lo and hi <= 0.8 + 1e-6


def test_greedy_refines_with_the_milp_object_it_is_given(monkeypatch):
    # Greedy(refine=MILP(...)): the refinement's solver and options are that object's, and
    # reach the MILP stage of the fit; the string "milp" keeps MILP()'s defaults.
    s = solver_settings(SymbolicTreeRegressor(method=Greedy(refine=MILP(options={"presolve": "off"}))))
    assert (s.refine, s.solver, s.solver_options) == ("milp", "highs", {"presolve": "off"})
    s = solver_settings(SymbolicTreeRegressor(method=Greedy(refine="milp")))
    assert (s.refine, s.solver_options) == ("milp", None)
    seen = _spy_settings(monkeypatch)
    X, y = _data(n=16)
    model = SymbolicTreeRegressor(max_depth=1, basis="linear", time_limit=20,
                                  method=Greedy(refine=MILP(options={"presolve": "off"})))
    model.set_params(method__refine__options={"presolve": "off", "mip_heuristic_effort": 0.1})
    model.fit(X, y)
    assert [stage.solver for stage in seen[0][0].stages] == ["greedy", "milp", "exact"]
    assert seen[0][1].solver_options == {"presolve": "off", "mip_heuristic_effort": 0.1}
    assert model.is_optimal_


def test_a_refining_milp_objects_fields_are_checked_by_their_names():
    X, y = _data()
    with pytest.raises(InvalidParameterError, match=re.escape(
            "The 'method.refine.solver' parameter of SymbolicTreeRegressor must be an instance of 'str'")):
        SymbolicTreeRegressor(method=Greedy(refine=MILP(solver=3)), time_limit=5).fit(X, y)
    message = "MILP(options=...): 'not_an_option' is not a HiGHS option"
    with pytest.raises(ValueError, match=re.escape(message)):
        SymbolicTreeRegressor(max_depth=1, method=Greedy(refine=MILP(options={"not_an_option": 1})),
                              time_limit=5).fit(X, y)
