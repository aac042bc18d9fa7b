"""Smoke test of benchmarks/case_studies.py --quick on the double integrator."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("casadi")
pytest.importorskip("lineartree")
pytest.importorskip("matplotlib")

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "benchmarks" / "case_studies.py"
MODELS = {"mpc", "symbolic_tree", "linear_tree", "cart", "sparse_regression", "mlp"}


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("case_studies")
    page = ROOT / "docs" / "case_studies.md"
    before = page.read_text() if page.exists() else None
    subprocess.run([sys.executable, str(SCRIPT), "--case", "double_integrator", "--quick", "--out", str(out)],
                   check=True, capture_output=True, text=True, timeout=300, cwd=ROOT)
    after = page.read_text() if page.exists() else None
    assert before == after  # --quick leaves docs/ alone
    return out


@pytest.mark.slow
def test_outputs_and_metrics(quick_run):
    case_dir = quick_run / "double_integrator"
    for name in ("results.json", "law.py", "phase_portrait.png"):
        assert (case_dir / name).stat().st_size > 0, name
    assert (quick_run / "double_integrator_labels_quick.npz").exists()  # the label cache
    res = json.loads((case_dir / "results.json").read_text())
    assert res["quick"] is True and set(res["models"]) == MODELS
    d = res["data"]
    # the corners of the box are infeasible: failed solves, counted
    assert d["n_lhs_labelled"] + d["n_lhs_failed"] == d["n_lhs"] and d["n_lhs_failed"] > 0
    assert d["n_train"] + d["n_test"] == d["n_lhs_labelled"]
    mpc_cost = np.array(res["models"]["mpc"]["cost"])
    assert len(mpc_cost) == res["n_eval"] and np.all(mpc_cost > 0)
    for name, m in res["models"].items():
        loss = 100 * (np.array(m["cost"]) - mpc_cost) / mpc_cost
        np.testing.assert_allclose(m["loss_pct"], loss, rtol=1e-12)
        assert m["mean_loss_pct"] == pytest.approx(loss.mean())
        assert m["worst_loss_pct"] == pytest.approx(loss.max())
        assert m["n_failed"] == 0 and m["action_time_python_s"] > 0, name
    assert res["models"]["mpc"]["mean_loss_pct"] == 0.0 and res["models"]["mpc"]["runs_with_violation"] == 0
    st = res["models"]["symbolic_tree"]
    # a clipped law (clip_bounds = u in [-1, 1]): its two clip bounds count too
    assert st["leaves"] <= 4 and st["parameters"] == st["nonzero"] + 2 * (st["leaves"] - 1) + 2
    assert res["models"]["mlp"]["parameters"] == 2 * 50 + 50 + 2 * (50 * 50 + 50) + 50 + 1


@pytest.mark.slow
def test_law_file_is_to_python_then_clipping(quick_run):
    res = json.loads((quick_run / "double_integrator" / "results.json").read_text())
    text = (quick_run / "double_integrator" / "law.py").read_text()
    assert text.startswith(res["law_source"])
    ns = {}
    exec(compile(text, "law.py", "exec"), ns)
    rng = np.random.default_rng(0)
    for x in rng.uniform(-5, 5, size=(50, 2)):
        raw = ns["control_law"](x)
        assert ns["control_law_clipped"](x) == min(max(raw, -1.0), 1.0)


def test_on_policy_rounds_label_the_laws_own_states_and_keep_the_best_round():
    import importlib.util

    from sklearn.tree import DecisionTreeRegressor

    from sktree_symbolic.mpc import generate_dataset, latin_hypercube_states

    spec = importlib.util.spec_from_file_location("case_studies_under_test", SCRIPT)
    cs = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(cs)
    case = cs.make_case("double_integrator")
    data = generate_dataset(case.controller, latin_hypercube_states(case.law_bounds, 40, random_state=0),
                            progress=False)
    first = DecisionTreeRegressor(max_depth=2, random_state=0).fit(data.X, data.U[:, 0])
    d = dict(rounds=2, trajectories=2, steps=5, validation=3)
    best, info, validation = cs.dagger(case, d, "cart", first, data.X, data.U, 1)
    rounds = info["rounds"]
    assert [r["round"] for r in rounds] == [0, 1, 2]
    assert rounds[0]["n_train"] == data.n_samples
    for prev, r in zip(rounds, rounds[1:], strict=False):
        # at most 2 runs x 5 steps (states outside the hard bounds are dropped)
        assert 0 < r["n_visited"] <= 2 * 5 and r["n_labelled"] + r["n_failed"] == r["n_visited"]
        assert r["n_train"] == prev["n_train"] + r["n_labelled"]
    losses = [r["validation_loss_pct"] for r in rounds]
    # the lowest loss among the rounds without new violations (all of them if every round violates)
    ranked = [(r["validation_violating_runs"] > 0, r["validation_loss_pct"]) for r in rounds]
    assert info["chosen_round"] == min(range(len(rounds)), key=ranked.__getitem__)
    # the returned law is the chosen round's: its validation loss is the recorded one
    _, again, _v = cs.dagger(case, dict(d, rounds=0), "cart", best, data.X, data.U, 1, validation)
    assert again["rounds"][0]["validation_loss_pct"] == pytest.approx(losses[info["chosen_round"]], rel=1e-12)
    assert len(validation.initial_states) == 3


def _module():
    import importlib.util

    spec = importlib.util.spec_from_file_location("case_studies_under_test", SCRIPT)
    cs = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(cs)
    return cs


def test_output_sensitivity_of_a_law_whose_only_output_is_the_mpcs_is_zero():
    from sklearn.tree import DecisionTreeRegressor

    from sktree_symbolic.mpc import (
        evaluate_closed_loop,
        feasible_initial_states,
        generate_dataset,
        latin_hypercube_states,
    )

    cs = _module()
    case = cs.make_case("double_integrator")
    data = generate_dataset(case.controller, latin_hypercube_states(case.law_bounds, 40, random_state=0),
                            progress=False)
    tree = DecisionTreeRegressor(max_depth=1, random_state=0).fit(data.X, data.U[:, 0])
    lo, hi = case.system.input_bounds[:, 0], case.system.input_bounds[:, 1]
    law = cs.Law(lo, hi, model=tree)
    X0 = feasible_initial_states(case, 3, random_state=1)
    validation = evaluate_closed_loop(case, case.controller, X0, n_jobs=1)
    own = evaluate_closed_loop(case, law, X0, n_jobs=1)
    from sktree_symbolic.mpc import closed_loop_loss

    assert np.mean(closed_loop_loss(own, validation)) > 0.01  # the depth-1 tree alone loses
    sens = cs.output_sensitivity(case, law, validation, 1)
    assert list(sens) == list(case.system.input_names)
    assert abs(sens[case.system.input_names[0]]) < 1e-9  # every action the MPC's: its own cost


def test_mpc_trajectories_are_the_closed_loops_states_and_actions():
    from sktree_symbolic.mpc import evaluate_closed_loop, feasible_initial_states

    cs = _module()
    case = cs.make_case("double_integrator")
    X, U, n_failed = cs.mpc_trajectories(case, case.controller, 2, 5, 1)
    assert X.shape == (10, 2) and U.shape == (10, 1) and n_failed == 0
    X0 = feasible_initial_states(case, 2, random_state=cs.SEED_TRAJ)
    ev = evaluate_closed_loop(case, case.controller, X0, n_steps=5, n_jobs=1)
    np.testing.assert_array_equal(X, np.vstack([r.x[:-1] for r in ev.results]))
    np.testing.assert_array_equal(U, np.vstack([r.u for r in ev.results]))


def test_rounds_without_new_violations_win_over_lower_losses(monkeypatch):
    from sklearn.tree import DecisionTreeRegressor

    from sktree_symbolic.mpc import generate_dataset, latin_hypercube_states

    cs = _module()
    case = cs.make_case("double_integrator")
    data = generate_dataset(case.controller, latin_hypercube_states(case.law_bounds, 30, random_state=0),
                            progress=False)
    first = DecisionTreeRegressor(max_depth=1, random_state=0).fit(data.X, data.U[:, 0])
    validation = cs.validation_runs(case, 2, 1)
    # rounds 0, 1, 2, 3: (loss %, runs with new violations)
    scripted = iter([(0.5, 0), (0.2, 3), (0.3, 0), (0.4, 0)])
    monkeypatch.setattr(cs, "validation_loss", lambda *args: next(scripted))
    _, info, _ = cs.dagger(case, dict(rounds=3, trajectories=1, steps=3, validation=2), "cart", first,
                           data.X, data.U, 1, validation)
    assert info["chosen_round"] == 2  # round 1 is cheaper but leaves a bound the MPC keeps
    scripted = iter([(0.5, 1), (0.2, 3)])  # every round violates: the lowest loss
    _, info, _ = cs.dagger(case, dict(rounds=1, trajectories=1, steps=3, validation=2), "cart", first,
                           data.X, data.U, 1, validation)
    assert info["chosen_round"] == 1
