"""The one plan (issue 27 item 1): which stages each method runs, and what run records.

:func:`sktree_symbolic.solvers.plan` decides the stages, their time shares
and what starts what; :func:`sktree_symbolic.solvers.run` executes it and
credits the tree to the stage that produced it. The first tests read plans
(no solve); the fake-solver tests pin the rules of ``run``; the last ones
solve small problems end to end.
"""

import warnings

import numpy as np
import pytest
from brute_force import tree_problem
from sklearn.exceptions import ConvergenceWarning

from sktree_symbolic import SymbolicTreeRegressor
from sktree_symbolic._tree import Leaf, Split, leaves_of
from sktree_symbolic.methods import Greedy
from sktree_symbolic.solvers import (
    FALLBACK_SHARE,
    LARGE_FALLBACK_SHARE,
    MILP_SEED_SHARE,
    OBLIQUE_SEED_SHARE,
    Plan,
    SolveReport,
    Stage,
    Status,
    exact,
    plan,
    run,
)


def _small(n=16, time_limit=None, **settings):
    rng = np.random.default_rng(0)
    X = rng.uniform(0, 1, (n, 2))
    y = np.abs(X[:, 0] - 0.5) + X[:, 1]
    return tree_problem(X, y, max_depth=2, time_limit=time_limit, **settings)


def _stages(the_plan):
    return [(s.name, s.solver, s.role, s.share, s.start) for s in the_plan.stages]


@pytest.fixture
def large(monkeypatch):
    """Every problem is too large for the exact search (``method="auto"``'s size rule)."""
    import sktree_symbolic.solvers as solvers

    monkeypatch.setattr(solvers, "AUTO_EXACT_MAX_LEAF_LPS", 0)


# ---------------------------------------------------------------- the plans
def test_auto_on_a_small_problem_is_the_exact_search():
    assert _stages(plan(_small(), "auto")) == [("exact", "exact", "solve", None, None)]
    timed = plan(_small(time_limit=60.0), "auto")
    assert timed.method == "exact"
    assert _stages(timed) == [("fallback", "greedy", "fallback", FALLBACK_SHARE, None),
                              ("exact", "exact", "solve", None, None)]
    assert timed.stages[0].settings == {"refine": None}  # the plain greedy tree


def test_auto_on_a_large_problem_is_greedy(large):
    assert plan(_small(), "auto").method == "greedy"
    assert _stages(plan(_small(time_limit=60.0), "auto")) == [("greedy", "greedy", "solve", None, None)]
    # the exact search forced on it: the fallback gets the larger share
    assert plan(_small(time_limit=60.0), "exact").stages[0].share == LARGE_FALLBACK_SHARE


def test_auto_on_oblique_problems():
    small = plan(_small(split_type="oblique"), "auto")
    assert small.method == "milp"
    assert _stages(small) == [("seed", "oblique_greedy", "seed", OBLIQUE_SEED_SHARE, None),
                              ("milp", "milp", "solve", None, "seed")]  # no canonical stage
    big = plan(_small(n=200, split_type="oblique"), "auto")
    assert big.method == "greedy" and _stages(big) == [
        ("greedy", "oblique_greedy", "solve", None, None)]


def test_milp_with_and_without_a_time_limit(large):
    assert _stages(plan(_small(), "milp")) == [("milp", "milp", "solve", None, None)]
    assert _stages(plan(_small(time_limit=60.0), "milp")) == [
        ("seed", "exact", "seed", MILP_SEED_SHARE, None), ("milp", "milp", "solve", None, "seed")]
    # only HiGHS takes the seed as a MIP start
    assert _stages(plan(_small(time_limit=60.0, solver="appsi_highs"), "milp")) == [
        ("milp", "milp", "solve", None, None)]


def test_a_milp_where_the_exact_search_fits_ends_with_the_canonical_tie_break():
    assert _stages(plan(_small(), "milp")) == [("milp", "milp", "solve", None, None),
                                               ("canonical", "exact", "tie-break", None, None)]
    assert [s.name for s in plan(_small(time_limit=60.0), "milp").stages] == [
        "seed", "milp", "canonical"]


def test_greedy_refined_by_the_milp():
    the_plan = plan(_small(time_limit=60.0, refine="milp"), "greedy")
    assert _stages(the_plan) == [("greedy", "greedy", "solve", None, None),
                                 ("milp", "milp", "refine", None, "greedy"),
                                 ("canonical", "exact", "tie-break", None, None)]


def test_greedy_refined_by_the_milp_on_a_large_problem(large):
    assert [s.name for s in plan(_small(time_limit=60.0, refine="milp"), "greedy").stages] == [
        "greedy", "milp"]


def test_the_exact_completion_is_decided_by_the_plan(large):
    assert plan(_small(refine="exact"), "greedy").stages[0].options == {"complete": False}
    assert plan(_small(time_limit=9.0, refine="exact"), "greedy").stages[0].options == {
        "complete": True}
    assert plan(_small(), "greedy").stages[0].options == {}


# ----------------------------------------------------- what cannot run, named
@pytest.mark.parametrize("method, settings, time_limit, message", [
    ("exact", dict(split_type="oblique"), None,
     "split_type='oblique' is solved by method='milp' (certified) or method='greedy'; the "
     "exact search enumerates axis-aligned splits only"),
    ("greedy", dict(refine="milp"), None, "method=Greedy(refine='milp') needs a time_limit"),
    ("greedy", dict(refine="milp", solver="appsi_highs"), 5.0,
     "got time_limit=5, solver='appsi_highs'"),
    ("greedy", dict(refine="exact", split_type="oblique"), None,
     "refine='exact' runs the exact search, which enumerates axis-aligned splits only"),
    ("auto", dict(solver="no_such_solver"), None,
     "method=MILP(solver='no_such_solver'): not available through Pyomo on this machine"),
    ("exact", dict(solver_options={"mip_max_nodez": 1}), None,
     "MILP(options=...): 'mip_max_nodez' is not a HiGHS option. Did you mean 'mip_max_nodes'"),
])
def test_what_cannot_run_is_refused_naming_the_argument(method, settings, time_limit, message):
    problem = _small(time_limit=time_limit, **settings)
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        plan(problem, method).check(problem)
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        run(problem, method)  # run checks before any stage


def test_a_stage_too_deep_for_its_solver_is_refused_with_the_solvers_words():
    rng = np.random.default_rng(1)
    X = rng.uniform(0, 1, (300, 2))
    problem = tree_problem(X, X[:, 0], max_depth=40)
    with pytest.raises(ValueError, match="max_depth=40 is too deep for method='milp'"):
        plan(problem, "milp").check(problem)
    with pytest.raises(ValueError, match="max_depth=40 is too deep for method='milp'"):
        SymbolicTreeRegressor(method="milp", max_depth=40, basis="linear").fit(X, X[:, 0])


# ------------------------------------------------ run's rules, on fake solvers
class _Fake:
    """A solver returning a fixed tree and report; records the start it was given."""

    def __init__(self, name, objective, *, tree=None, optimal=False, bound=None, limit=False,
                 return_start=False):
        self.name, self.objective, self.optimal, self.bound = name, objective, optimal, bound
        self.limit, self.return_start = limit, return_start
        self.tree = tree if tree is not None else Leaf(samples=np.arange(3))
        self.starts = []

    def available(self):
        return True

    def supports(self, problem):
        return None

    def solve(self, problem, *, start=None):
        self.starts.append(start)
        root = start if self.return_start and start is not None else self.tree
        status = Status.OPTIMAL if self.optimal else (
            Status.TIME_LIMIT if self.limit else Status.HEURISTIC)
        return root, SolveReport(solver=self.name, status=status, is_optimal=self.optimal,
                                 has_solution=True, objective=self.objective, bound=self.bound,
                                 solve_time=1.0, time_limit_reached=self.limit)


@pytest.fixture
def fakes(monkeypatch):
    import sktree_symbolic.solvers as solvers

    table = {}
    monkeypatch.setattr(solvers, "get_solver", lambda name: table[name])
    return table


def _run(stages, problem=None):
    return run(_small() if problem is None else problem, Plan("test", tuple(stages)))


def test_a_start_returned_unchanged_is_credited_to_its_stage(fakes):
    fakes["a"] = _Fake("a", 2.0)
    fakes["b"] = _Fake("b", 2.0, optimal=True, bound=2.0, return_start=True)
    root, report = _run([Stage("first", "a"), Stage("second", "b", start="first")])
    assert fakes["b"].starts == [fakes["a"].tree] and root is fakes["a"].tree
    assert report.stage == "first" and report.stats["tree_stage"] == "first"
    assert report.solver == "b"  # the stage that returned it, whose numbers these are
    assert report.is_optimal and report.status is Status.OPTIMAL and report.bound == 2.0
    assert [r.stage for r in report.stats["stages"]] == ["first", "second"]


def test_a_tie_goes_to_the_later_stage_and_a_cheaper_earlier_tree_stays(fakes):
    fakes["a"] = _Fake("a", 1.0)
    fakes["b"] = _Fake("b", 1.0 + 1e-10, bound=0.5, limit=True)
    root, report = _run([Stage("fallback", "a", role="fallback", share=0.2), Stage("main", "b")])
    assert root is fakes["b"].tree and report.stage == "main"  # a tie within TIE_TOLERANCE
    assert report.time_limit_reached and report.status is Status.TIME_LIMIT
    fakes["b"].objective = 1.5
    root, report = _run([Stage("fallback", "a", role="fallback", share=0.2), Stage("main", "b")])
    assert root is fakes["a"].tree and report.stage == "fallback" and report.objective == 1.0
    assert report.bound == 0.5  # the best bound any stage proved
    assert report.time_limit_reached  # the full-time stage stopped at the limit


def test_a_stage_with_a_share_that_hits_its_own_limit_is_no_time_limit_of_the_fit(fakes):
    fakes["a"] = _Fake("a", 1.0, limit=True)
    fakes["b"] = _Fake("b", 1.0, optimal=True, bound=1.0)
    _, report = _run([Stage("seed", "a", role="seed", share=0.2), Stage("main", "b", start="seed")])
    assert not report.time_limit_reached and report.status is Status.OPTIMAL


def test_refine_is_skipped_after_a_proven_tree_and_a_tie_break_without_time(fakes):
    fakes["a"] = _Fake("a", 1.0, optimal=True, bound=1.0)
    fakes["b"] = _Fake("b", 0.5)
    _, report = _run([Stage("greedy", "a"), Stage("milp", "b", role="refine", start="greedy")])
    assert fakes["b"].starts == [] and [r.stage for r in report.stats["stages"]] == ["greedy"]
    # ... and the tie-break after that refinement does not run either
    fakes["c"] = _Fake("c", 1.0)
    _, report = _run([Stage("greedy", "a"), Stage("milp", "b", role="refine", start="greedy"),
                      Stage("canonical", "c", role="tie-break")])
    assert fakes["c"].starts == [] and report.stage == "greedy"
    fakes["c"] = _Fake("c", 0.5)
    _, report = _run([Stage("milp", "b"), Stage("canonical", "c", role="tie-break")],
                     problem=_small(time_limit=0.0))
    assert fakes["c"].starts == [] and report.stage == "milp"


# ----------------------------------------------------------- end to end
def _splits(root):
    if isinstance(root, Leaf):
        return ()
    return ((root.feature, root.threshold), _splits(root.left), _splits(root.right))


def test_the_milp_path_names_the_stage_that_produced_the_tree():
    problem = _small()
    root, report = run(problem, "milp")
    records = report.stats["stages"]
    assert [(r.stage, r.solver) for r in records] == [("milp", "highs"), ("canonical", "exact")]
    assert all(r.status is Status.OPTIMAL for r in records)
    # the canonical stage's tree is returned, under its own name, not the MILP's
    assert report.stage == report.stats["tree_stage"] == "canonical" and report.solver == "exact"
    assert report.model_size is not None  # the MILP's size stays in the report
    # ... and it is the exact search's tree: same data, same tree, whatever the MILP returned
    alone, _ = exact.solve(_small())
    assert _splits(root) == _splits(alone)
    assert report.objective == pytest.approx(records[0].objective, rel=1e-7)


def test_without_the_tie_break_the_milp_names_itself(large):
    problem = _small()
    root, report = run(problem, "milp")
    assert [r.stage for r in report.stats["stages"]] == ["milp"]
    assert report.stage == "milp" and report.solver == "highs" and report.is_optimal
    assert isinstance(root, (Split, Leaf)) and all(leaf.coef is not None for leaf in leaves_of(root))


@pytest.mark.parametrize("kwargs", [dict(method="milp"), dict(method="exact", time_limit=60.0),
                                    dict(method="greedy", refine="milp", time_limit=30.0)])
def test_the_estimators_stages_are_the_plans(kwargs):
    rng = np.random.default_rng(0)
    X = rng.uniform(0, 1, (16, 2))
    y = np.abs(X[:, 0] - 0.5) + X[:, 1]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        estimator_kwargs = dict(kwargs)
        if estimator_kwargs.pop("refine", None):
            estimator_kwargs["method"] = Greedy(refine=kwargs["refine"])
        model = SymbolicTreeRegressor(max_depth=2, basis="linear", **estimator_kwargs).fit(X, y)
    problem = tree_problem(X, y, max_depth=2, time_limit=kwargs.get("time_limit"),
                           refine=kwargs.get("refine"))
    names = [s.name for s in plan(problem, kwargs["method"]).stages]
    ran = [r.stage for r in model.solver_stats_["stages"]]
    # every stage ran, in the plan's order, except a refinement after a proven greedy tree
    assert ran == [n for n in names if n in ran] and set(names) - set(ran) <= {"milp", "canonical"}
    assert model.solver_stats_["tree_stage"] in ran
    assert model.method_ == kwargs["method"]
    assert model.solver_status_ in {str(s) for s in Status}
