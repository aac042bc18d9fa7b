"""certify_law: a learned law's trees refitted by the exact search, with what each fit proves."""

import numpy as np
import pytest

pytest.importorskip("casadi")

from brute_force import best_tree_cost  # noqa: E402

from sktree_symbolic import SymbolicTreeRegressor  # noqa: E402
from sktree_symbolic.mpc import ChannelTrees, certify_law, double_integrator, learn_law  # noqa: E402

SETTINGS = dict(max_depth=2, basis="linear", split_penalty=2e-3, coef_penalty=1e-3, coef_bound=10.0,
                clip_bounds=(-0.4, 0.6), mip_gap=1e-9)


def _saturated(n, seed):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1, 1, (n, 2))
    y = np.clip(1.5 * X[:, 0] - 0.5 * X[:, 1] + 0.3 * np.sin(6 * X[:, 1]) + 0.1 * rng.normal(size=n),
                -0.4, 0.6)
    return X, y


def _brute_force(law, X, y, max_thresholds):
    """The optimum over all trees (or those on ``max_thresholds`` candidates), computed apart."""
    side = (y >= 0.6).astype(int) - (y <= -0.4).astype(int)
    return best_tree_cost(X, law.basis_.transform(X), y, np.ones(len(y)), 2, 2e-3, 1e-3, (-10.0, 10.0),
                          side=side, max_thresholds=max_thresholds)


@pytest.fixture(scope="module")
def tiny():
    X, y = _saturated(16, seed=4)
    law = SymbolicTreeRegressor(method="greedy", max_thresholds=4, **SETTINGS).fit(X, y)
    return X, y, law


def test_proven_refits_are_the_brute_force_optima(tiny):
    X, y, law = tiny
    certified, rows = certify_law(law, X, y, time_limit=300, max_thresholds=4)
    thinned, full = rows
    ref4, ref_all = _brute_force(law, X, y, 4), _brute_force(law, X, y, None)
    assert ref_all < ref4 - 1e-4  # the two candidate sets have different optima: the rows can tell
    assert thinned["max_thresholds"] == 4 and thinned["scope"] == "candidate thresholds"
    assert thinned["proven"] and thinned["objective"] == pytest.approx(ref4, rel=1e-6)
    assert full["max_thresholds"] is None and full["scope"] == "all splits"
    assert full["proven"] and full["objective"] == pytest.approx(ref_all, rel=1e-6)
    assert full["gap"] <= 1e-9 and full["bound"] == pytest.approx(ref_all, rel=1e-6)
    # greedy searched the same 4 candidates: the proven optimum over them is at most its objective
    assert thinned["law_objective"] == law.objective_ and ref4 <= law.objective_ + 1e-9
    assert full["relative_to_law"] == pytest.approx((ref_all - law.objective_) / law.objective_)
    # the law returned is the fit over all thresholds: a new exact fit, the greedy law untouched
    assert [r["chosen"] for r in rows] == [False, True]
    assert certified is not law and certified.method_ == "exact" and law.method_ == "greedy"
    assert certified.objective_ == pytest.approx(ref_all, rel=1e-6) and certified.is_optimal_
    assert certified.get_params()["clip_bounds"] == SETTINGS["clip_bounds"]


def test_channel_trees_are_certified_tree_by_tree(tiny):
    X, y, _ = tiny
    Y = np.column_stack([y, np.clip(-y + 0.1, -0.4, 0.6)])
    tree = SymbolicTreeRegressor(method="greedy", max_thresholds=4, **SETTINGS)
    law = ChannelTrees([tree, tree], [[0, 1], [1, 0]]).fit(X, Y)
    certified, rows = certify_law(law, X, Y, time_limit=300, max_thresholds=4, all_thresholds=False)
    assert [(r["tree"], r["max_thresholds"]) for r in rows] == [(0, 4), (1, 4)]
    assert isinstance(certified, ChannelTrees) and len(certified.estimators_) == 2
    for k, (est, row) in enumerate(zip(certified.estimators_, rows, strict=True)):
        assert row["proven"] and est.objective_ == row["objective"]
        assert row["law_objective"] == law.estimators_[k].objective_
    # the second tree's columns are swapped: its refit sees X[:, [1, 0]], as the law's did
    np.testing.assert_allclose(certified.predict(X)[:, 1], certified.estimators_[1].predict(X[:, [1, 0]]))
    assert rows[0]["objective"] == pytest.approx(_brute_force(law.estimators_[0], X, y, 4), rel=1e-6)


def test_an_unproven_refit_reports_its_gap_and_no_fit_over_all_thresholds():
    # depth 3 on 3000 samples: far from proven in 0.2 s on any machine (the proof takes minutes)
    rng = np.random.default_rng(0)
    X = rng.uniform(-1, 1, (3000, 2))
    y = np.clip(np.sin(3 * X[:, 0]) + X[:, 1] ** 2 + 0.1 * rng.normal(size=3000), -0.8, 0.9)
    law = SymbolicTreeRegressor(method="greedy", max_depth=3, basis="linear", coef_penalty=1e-4,
                                clip_bounds=(-0.8, 0.9)).fit(X, y)
    certified, rows = certify_law(law, X, y, time_limit=0.2)
    (row,) = rows  # not proven over 32 thresholds: no fit over all thresholds follows
    assert not row["proven"] and row["status"] != "optimal" and row["chosen"]
    assert row["gap"] is not None and row["gap"] > 1e-4
    if row["bound"] is not None:
        assert row["gap"] == pytest.approx((row["objective"] - row["bound"]) / abs(row["objective"]))
        assert row["bound"] <= min(row["objective"], law.objective_) + 1e-12
    if row.get("kept_law_tree"):  # the search's incumbent was worse: the law's own tree is kept
        assert certified is law and row["objective"] > law.objective_
        if row["bound"] is not None:  # and the gap proved is the law's tree's against the bound
            assert row["law_gap"] == pytest.approx((law.objective_ - row["bound"]) / law.objective_)
    else:
        assert certified.objective_ == row["objective"] and not certified.is_optimal_


def test_bad_input_is_refused_with_the_reason(tiny):
    X, y, law = tiny
    with pytest.raises(TypeError, match="fitted SymbolicTreeRegressor or ChannelTrees"):
        certify_law(object(), X, y)
    with pytest.raises(ValueError, match="`time_limit` must be a positive number"):
        certify_law(law, X, y, time_limit=0)
    with pytest.raises(ValueError, match="one row per label"):
        certify_law(law, X, y[:5])
    Z = np.random.default_rng(0).uniform(-1, 1, (60, 2))
    step = np.where(Z[:, 0] + Z[:, 1] > 0, 1.0, -1.0)  # one slanted split fits it
    oblique = SymbolicTreeRegressor(method="greedy", split_type="oblique", max_depth=1,
                                    basis="constant").fit(Z, step)
    assert oblique.tree_.is_oblique[0]
    with pytest.raises(ValueError, match="tree 0 has oblique splits"):
        certify_law(oblique, Z, step)


def test_learn_law_certifies_the_chosen_law_on_its_own_labels(tmp_path):
    case = double_integrator()
    tree = SymbolicTreeRegressor(max_depth=1, basis="linear", method="greedy", coef_penalty=1e-4,
                                 clip_bounds=[[-1.0, 1.0]])
    small = dict(n_samples=40, trajectories=2, trajectory_steps=5, rounds=1, round_runs=2, round_steps=5,
                 n_validation=2, n_evaluation=3, n_jobs=1, store=tmp_path)
    law, report = learn_law(case, tree, certify=120.0, **small)
    cert = report.certification
    chosen = report.rounds[report.chosen_round]
    assert cert["n_train"] == chosen["n_train"]  # the chosen round's labels, on-policy ones included
    rows = cert["rows"]
    assert rows[0]["max_thresholds"] == 32 and rows[0]["law_objective"] == report.estimator.objective_
    assert all(r["proven"] for r in rows) and rows[-1]["scope"] == "all splits"
    assert cert["estimator"].objective_ == rows[-1]["objective"] <= report.estimator.objective_ + 1e-9
    # the refit is measured from the same evaluation states as the law, which stays the greedy one
    assert len(cert["evaluation"]["cost"]) == len(report.evaluation["cost"]) == 3
    assert cert["evaluation"]["n_failed"] == 0 and len(cert["test_mae"]) == 1
    assert law.source == type(law)(report.estimator).source


def test_rounds_return_the_labels_of_the_chosen_round(monkeypatch):
    from sktree_symbolic.mpc import Imitation, generate_dataset, latin_hypercube_states

    case = double_integrator()
    stages = Imitation(case, n_jobs=1, n_validation=2)
    data = generate_dataset(case.controller, latin_hypercube_states(case.law_bounds, 30, random_state=0),
                            progress=False)
    tree = SymbolicTreeRegressor(max_depth=1, basis="linear", method="greedy", clip_bounds=[[-1.0, 1.0]])
    first = tree.fit(data.X, data.U[:, 0])
    scripted = iter([0.1, 0.5, 0.3])  # round 0 has the lowest validation loss: it is kept
    monkeypatch.setattr(stages, "validation_figures",
                        lambda law: dict(loss=next(scripted), violating=0, exceeding=0))
    w = np.linspace(1.0, 2.0, len(data.X))
    best, rows, models, (X, U, weights) = stages.rounds(first, data.X, data.U, 2, n_runs=1, n_steps=3,
                                                        sample_weight=w, return_training=True)
    assert best is first and rows[2]["n_train"] > rows[0]["n_train"] == len(X) == len(U) == len(weights)
    np.testing.assert_array_equal(X, data.X)
    np.testing.assert_array_equal(weights, w)


def test_an_unproven_refit_worse_than_the_law_keeps_the_laws_tree(tiny, monkeypatch):
    from sklearn.base import clone

    from sktree_symbolic.mpc import certify

    X, y, law = tiny

    def stopped_early(tree, X, y, sample_weight, max_thresholds, time_limit):
        """A search stopped before its greedy stage: one leaf, unproven, with a bound below it."""
        est = clone(tree).set_params(method="exact", max_depth=0).fit(X, y)
        est.is_optimal_, est.objective_bound_ = False, 0.25 * est.objective_
        est.mip_gap_ = 0.75
        return est, 0.1

    monkeypatch.setattr(certify, "_exact_fit", stopped_early)
    certified, (row,) = certify_law(law, X, y, time_limit=10, max_thresholds=4)
    assert row["objective"] > law.objective_ and not row["proven"] and row["gap"] == 0.75
    assert certified is law and row["kept_law_tree"] and row["chosen"]
    assert row["law_gap"] == pytest.approx((law.objective_ - row["bound"]) / law.objective_)
