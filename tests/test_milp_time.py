"""Issue 12, item 2 (the MILP's side): the model build, the solve and the lazy rounds
obey ``problem.deadline``; a model that cannot be built is refused up front."""

import warnings

import numpy as np
import pytest
from _clock import PastTheDeadline
from test_milp import _problem

from sktree_symbolic import SymbolicTreeRegressor
from sktree_symbolic._problem import Deadline
from sktree_symbolic._tree import leaves_of
from sktree_symbolic.basis import make_basis
from sktree_symbolic.solvers import Status, milp


def _wavy(n, p, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.uniform(size=(n, p))
    return X, np.sin(5 * X[:, 0]) + X[:, -1] + 0.1 * rng.normal(size=n)


@pytest.mark.parametrize("n, p, depth, limit", [(30, 2, 8, 2.0), (10, 1, 12, 1.0)])
def test_deep_models_return_by_the_deadline(n, p, depth, limit):
    # Today: depth 8 on 30 samples with 5 s took 21 s and raised; depth 12 on
    # 10 samples with 2 s did not return in 30 s.
    X, y = _wavy(n, p)
    problem, _ = _problem(X, y, depth, None, basis=make_basis("linear"),
                          deadline=Deadline(limit))
    with PastTheDeadline(limit) as clock:
        root, report = milp.solve(problem)
    assert clock.work_after <= 0.5 * limit + 1.0, clock
    assert report.solve_time == pytest.approx(clock.wall, abs=1.0)  # generous: a loaded machine
    assert report.stats["depth"] <= n - 1  # the depth the data can use
    assert sorted(np.concatenate([leaf.samples for leaf in leaves_of(root)])) == list(range(n))
    assert report.bound is None or report.bound <= report.objective


def test_a_fit_with_a_time_limit_takes_its_wall_time():
    X, y = _wavy(30, 2, seed=1)
    est = SymbolicTreeRegressor(method="milp", max_depth=8, basis="linear", time_limit=2.0)
    with PastTheDeadline(2.0) as clock, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        est.fit(X, y)
    assert clock.work_after <= 0.5 * 2.0 + 1.0, clock


def test_no_time_to_build_the_model_returns_the_best_tree_known():
    X, y = _wavy(200, 3)
    problem, _ = _problem(X, y, 6, None, basis=make_basis("linear"), deadline=Deadline(0.05))
    with PastTheDeadline(0.05) as clock:
        root, report = milp.solve(problem)
    assert clock.work_after < 1.0, clock
    assert report.message == "time limit: no time left to build the model"
    assert report.status is Status.TIME_LIMIT
    assert report.time_limit_reached and not report.is_optimal and report.model_size is None
    assert len(leaves_of(root)) == 1  # the root leaf, the only tree known


def test_a_model_too_large_to_build_is_refused_before_anything():
    X, y = _wavy(300, 2)
    problem, _ = _problem(X, y, 40, None, basis=make_basis("linear"))
    with pytest.raises(ValueError, match=r"max_depth=40 is too deep for method='milp'.*"
                                         r"takes max_depth <= 8 for 300 samples"):
        milp.check_depth(problem)
    with pytest.raises(ValueError, match="max_depth=40 is too deep"):
        SymbolicTreeRegressor(method="milp", max_depth=40).fit(X, y)
    shallow, _ = _problem(X, y, 8, None, basis=make_basis("linear"))
    milp.check_depth(shallow)  # the largest depth it names is accepted



@pytest.mark.parametrize("limit, options, expected", [
    (1.0, {}, False),  # ignores HiGHS's interrupts: off under a time limit
    (None, {}, True),  # HiGHS's own default without one
    (1.0, {"mip_heuristic_run_feasibility_jump": True}, True),  # the user's word stands
])
def test_the_feasibility_jump_runs_only_where_it_cannot_overrun(limit, options, expected):
    from sktree_symbolic.solvers.milp.highs import HighsSession

    X, y = _wavy(12, 2)
    problem, _ = _problem(X, y, 2, None, basis=make_basis("linear"))
    model = milp._build_model(problem)
    session = HighsSession(model, 1e-4, None, options, False)
    session.solve(limit)
    status, value = session.highs.getOptionValue("mip_heuristic_run_feasibility_jump")
    assert value is expected
