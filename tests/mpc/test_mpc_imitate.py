"""The imitation pipeline (sktree_symbolic.mpc.imitate) on the double integrator, in seconds."""

import numpy as np
import pytest

pytest.importorskip("casadi")

from sklearn.tree import DecisionTreeRegressor  # noqa: E402

from sktree_symbolic import SymbolicTreeRegressor  # noqa: E402
from sktree_symbolic.mpc import (  # noqa: E402
    Imitation,
    Seeds,
    closed_loop_loss,
    double_integrator,
    evaluate_closed_loop,
    feasible_initial_states,
    generate_dataset,
    latin_hypercube_states,
    learn_law,
)
from sktree_symbolic.policy import TreePolicy  # noqa: E402

SMALL = dict(n_samples=40, trajectories=2, trajectory_steps=5, rounds=1, round_runs=2, round_steps=5,
             n_validation=2, n_evaluation=3, n_jobs=1)


def tree():
    return SymbolicTreeRegressor(max_depth=1, basis="linear", method="greedy", coef_penalty=1e-4,
                                 clip_bounds=[[-1.0, 1.0]])


@pytest.fixture(scope="module")
def di():
    return double_integrator()


@pytest.fixture(scope="module")
def run(di, tmp_path_factory):
    store = tmp_path_factory.mktemp("imitate_store")
    law, report = learn_law(di, tree(), store=store, **SMALL)
    return store, law, report


def test_resume_from_the_store_gives_the_same_law_without_solving(di, run):
    store, law, report = run
    assert not report.labels["hypercube_from_store"]  # the first run solved its labels
    law2, report2 = learn_law(di, tree(), store=store, **SMALL)
    assert report2.labels["hypercube_from_store"]
    assert all(r["labels_from_store"] for r in report2.rounds[1:])
    assert law2.source == law.source
    assert report2.chosen_round == report.chosen_round
    assert report2.evaluation["cost"] == report.evaluation["cost"]


def test_selection_never_sees_the_evaluation_states(run):
    _, _, report = run
    E = {tuple(x) for x in report.evaluation_states.tolist()}
    assert len(E) == SMALL["n_evaluation"]
    for seen in (report.validation_states, report.trajectory_starts, report.round_starts):
        assert len(seen) and E.isdisjoint(tuple(x) for x in seen.tolist())


def test_colliding_seeds_are_refused(di):
    # validation drawn with the evaluation's seed: its states are the evaluation's first ones
    with pytest.raises(ValueError, match="evaluation start states and the validation start states share"):
        learn_law(di, tree(), seeds=Seeds(validation=Seeds().evaluation), **dict(SMALL, rounds=0))


def test_report_fields_are_the_measured_values(di, run):
    _, law, report = run
    assert isinstance(law, TreePolicy) and law.source == TreePolicy(report.estimator).source
    E0 = report.evaluation_states
    mpc = evaluate_closed_loop(di, di.controller, E0, n_jobs=1)
    own = evaluate_closed_loop(di, law, E0, n_jobs=1)
    loss = 100 * closed_loop_loss(own, mpc)
    assert report.evaluation["mean_loss_pct"] == pytest.approx(loss.mean(), rel=1e-9, abs=1e-12)
    assert report.evaluation["runs_with_violation"] == int(np.sum(own.n_violations > 0))
    assert report.evaluation["runs_exceeding_mpc"] == int(np.sum(own.max_violation > 1.01 * mpc.max_violation
                                                                 + 1e-3))
    assert report.mpc_evaluation["mean_loss_pct"] == 0.0
    # the size: nonzero leaf coefficients, feature and threshold per split, the two clip bounds
    t = report.estimator.tree_
    leaves = np.asarray(t.children_left) < 0
    assert report.leaves == int(leaves.sum())
    assert report.parameters == np.count_nonzero(np.asarray(t.coef)[leaves]) + 2 * (~leaves).sum() + 2
    labels = report.labels
    assert labels["n_hypercube_labelled"] + labels["n_hypercube_failed"] == 40
    n_rows = labels["n_hypercube_labelled"] + labels["n_trajectory_labels"]
    assert labels["n_train"] + labels["n_test"] == n_rows
    assert labels["n_trajectory_labels"] == 2 * 5
    ranked = [(r["validation_violating_runs"] > 0, r["validation_loss_pct"]) for r in report.rounds]
    assert report.chosen_round == min(range(len(ranked)), key=ranked.__getitem__)
    assert report.validation_loss_pct == report.rounds[report.chosen_round]["validation_loss_pct"]
    assert set(report.seconds) == {"labels", "selection", "rounds", "validation"}
    assert all(v > 0 for v in report.seconds.values())
    assert len(report.test_mae) == 1 and 0 <= report.test_mae[0] < 1


def test_rounds_label_the_laws_own_states_and_keep_the_best_round(di):
    stages = Imitation(di, n_jobs=1, n_validation=3)
    data = generate_dataset(di.controller, latin_hypercube_states(di.law_bounds, 40, random_state=0),
                            progress=False)
    first = DecisionTreeRegressor(max_depth=2, random_state=0).fit(data.X, data.U[:, 0])
    best, rows, models = stages.rounds(first, data.X, data.U, 2, n_runs=2, n_steps=5)
    assert [r["round"] for r in rows] == [0, 1, 2] and rows[0]["n_train"] == data.n_samples
    for prev, r in zip(rows, rows[1:], strict=False):
        assert 0 < r["n_visited"] <= 2 * 5 and r["n_labelled"] + r["n_failed"] == r["n_visited"]
        assert r["n_train"] == prev["n_train"] + r["n_labelled"]
    chosen = next(r["round"] for r in rows if r["chosen"])
    assert best is models[chosen]
    # the returned law is the chosen round's: its validation loss is the recorded one
    assert stages.score(best)[0] == pytest.approx(rows[chosen]["validation_loss_pct"], rel=1e-12)


def test_rounds_without_new_violations_win_over_lower_losses(di, monkeypatch):
    stages = Imitation(di, n_jobs=1, n_validation=2)
    data = generate_dataset(di.controller, latin_hypercube_states(di.law_bounds, 30, random_state=0),
                            progress=False)
    first = DecisionTreeRegressor(max_depth=1, random_state=0).fit(data.X, data.U[:, 0])
    scripted = iter([(0.5, 0), (0.2, 3), (0.3, 0), (0.4, 0)])  # rounds 0-3: (loss %, new violations)
    monkeypatch.setattr(stages, "score", lambda law: next(scripted))
    _, rows, _ = stages.rounds(first, data.X, data.U, 3, n_runs=1, n_steps=3)
    assert [r["chosen"] for r in rows] == [False, False, True, False]  # round 1 leaves a bound
    scripted = iter([(0.5, 1), (0.2, 3)])  # every round violates: the lowest loss
    _, rows, _ = stages.rounds(first, data.X, data.U, 1, n_runs=1, n_steps=3)
    assert [r["chosen"] for r in rows] == [False, True]


def test_select_keeps_the_best_validation_closed_loop(di, monkeypatch):
    stages = Imitation(di, n_jobs=1, n_validation=2)
    data = generate_dataset(di.controller, latin_hypercube_states(di.law_bounds, 30, random_state=0),
                            progress=False)
    scores = iter([(0.4, 0), (0.1, 2), (0.3, 0), (0.9, 0)])
    monkeypatch.setattr(stages, "score", lambda law: next(scores))
    grid = {"max_depth": [0, 1], "trajectory_weight": [1.0, 3.0]}
    model, settings, rows = stages.select(tree(), grid, data.X, data.U, 20)
    assert [r["settings"] for r in rows] == [
        {"max_depth": 0, "trajectory_weight": 1.0}, {"max_depth": 0, "trajectory_weight": 3.0},
        {"max_depth": 1, "trajectory_weight": 1.0}, {"max_depth": 1, "trajectory_weight": 3.0}]
    assert settings == {"max_depth": 1, "trajectory_weight": 1.0} and model.max_depth == 1
    assert [r["chosen"] for r in rows] == [False, False, True, False]


def test_output_sensitivity_of_a_law_whose_only_output_is_the_mpcs_is_zero(di):
    stages = Imitation(di, n_jobs=1, n_validation=3)
    data = generate_dataset(di.controller, latin_hypercube_states(di.law_bounds, 40, random_state=0),
                            progress=False)
    cart = DecisionTreeRegressor(max_depth=1, random_state=0).fit(data.X, data.U[:, 0])
    assert stages.score(cart)[0] > 1  # the depth-1 tree alone loses (percent)
    sens = stages.output_sensitivity(cart)
    assert list(sens) == ["u"] and abs(sens["u"]) < 1e-9  # every action the MPC's: its own cost


def test_trajectories_are_the_closed_loops_states_and_actions(di):
    X, U, n_failed = Imitation(di, n_jobs=1).trajectories(2, 5)
    assert X.shape == (10, 2) and U.shape == (10, 1) and n_failed == 0
    X0 = feasible_initial_states(di, 2, random_state=Seeds().trajectories)
    ev = evaluate_closed_loop(di, di.controller, X0, n_steps=5, n_jobs=1)
    np.testing.assert_array_equal(X, np.vstack([r.x[:-1] for r in ev.results]))
    np.testing.assert_array_equal(U, np.vstack([r.u for r in ev.results]))


def test_tightened_labels_search_and_rounds_together(di):
    """The Van de Vusse path of the case-study script, on the double integrator: tightened labels
    with the tightened MPC's own trajectories, a closed-loop search over output and trajectory
    weights, then rounds labelled by the tightened MPC."""
    from sktree_symbolic.mpc import NonlinearMPC, as_case

    # soft state bounds, as the Van de Vusse MPC's: the tightened MPC labels every state
    soft = NonlinearMPC(di.system, horizon=6, input_weight=1.0, terminal_weight="dare", soft_penalty=100.0)
    case = as_case(soft, n_steps=20, settle_band=[0.01, 0.01])
    search = {"output_weight_scale": [[1.0], [2.0]], "trajectory_weight": [1.0, 3.0]}
    law, report = learn_law(case, tree(), state_margin=2.0, search=search, **dict(SMALL, n_evaluation=2))
    assert report.labels["state_margin"] == [2.0, 2.0] and report.labels["own_trajectories"]
    assert len(report.selection) == 4 and sum(r["chosen"] for r in report.selection) == 1
    chosen = next(r for r in report.selection if r["chosen"])
    assert report.settings == chosen["settings"]
    # output_weight_scale is the multiple of the input's range share 1 / (1 - (-1))
    assert report.models[0].output_weights == [chosen["settings"]["output_weight_scale"][0] / 2.0]
    assert report.rounds[1]["n_labelled"] > 0 and report.evaluation["n_failed"] == 0
    # the labels are the tightened MPC's: the first training row's label is its move there
    stages = Imitation(case, n_jobs=1, n_validation=2)
    tight = soft.tightened(2.0)
    data = stages.hypercube(SMALL["n_samples"])
    U = stages.relabel(data.X, tight)
    for i in (0, 1, 2):
        np.testing.assert_allclose(U[i], tight.solve(data.X[i], warm_start=False).u0, atol=1e-7)
    assert abs(stages.output_sensitivity(law)["u"]) < 1e-9
