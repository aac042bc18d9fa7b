"""Issue 23, anytime: a time-limited ``method="exact"`` never returns a tree worse than greedy's.

``solvers.plan`` runs the plain greedy fit first (the ``fallback`` stage, for
a share of the time), then the exact search for the rest, and returns the
better tree. Deterministic: the fit's deadline is :class:`WorkDeadline`, which
"expires" after a fixed number of the search's clock readings, while the
fallback's share never expires, so the search stops at the same point on any
machine and load.
"""

from dataclasses import replace

import numpy as np
import pytest
from brute_force import tree_problem

from sktree_symbolic._problem import Deadline
from sktree_symbolic.solvers import Status, get_solver, plan, run
from sktree_symbolic.solvers import exact as exact_solver


class WorkDeadline(Deadline):
    """A timed deadline (an hour) that passes after ``checks`` readings of :meth:`expired`.

    :meth:`fraction` (a stage's share, here the greedy fallback's) gives an hour
    that does not count readings: greedy finishes.
    """

    def __init__(self, checks):
        super().__init__(3600.0)
        self.checks, self.readings = checks, 0

    def expired(self):
        self.readings += 1
        return self.readings > self.checks

    def fraction(self, share):
        return Deadline(3600.0)


def _problem(seed, deadline=None):
    """A noisy saturated law on 120 x 2, depth 2: greedy ends above the optimum."""
    rng = np.random.default_rng(seed)
    X = rng.uniform(0.1, 0.9, size=(120, 2))
    y = np.clip(4 * (X[:, 0] - 0.5) + np.sin(6 * X[:, 1] + seed), -1, 1) + 0.05 * rng.normal(size=120)
    problem = tree_problem(X, y, max_depth=2, split_penalty=2e-4, coef_penalty=2e-4, coef_bound=100.0)
    return problem if deadline is None else replace(problem, deadline=deadline)


@pytest.fixture
def _clock_every_few_lps(monkeypatch):
    """Compiled calls read no clock: each solves at most ``KERNEL_LP_BUDGET`` leaf LPs,
    then returns for the clock to be read. A budget of 8 keeps the readings as frequent
    as the Python recursion's (a reading per leaf LP), so that a search of these problems
    stops at these numbers of readings, as it did before the compiled depth-2 sweep."""
    from sktree_symbolic.solvers import _search

    monkeypatch.setattr(_search, "KERNEL_LP_BUDGET", 8)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
@pytest.mark.parametrize("checks", [1, 20, 200])
def test_a_timed_out_exact_fit_is_never_worse_than_greedy(seed, checks, _clock_every_few_lps):
    _, greedy = get_solver("greedy").solve(_problem(seed))
    _, optimum = exact_solver.solve(_problem(seed))
    assert optimum.is_optimal and optimum.objective <= greedy.objective + 1e-12
    problem = _problem(seed, WorkDeadline(checks))
    assert [s.name for s in plan(problem, "exact").stages] == ["fallback", "exact"]
    root, report = run(problem, "exact")
    stages = {s.stage: s for s in report.stats["stages"]}
    assert stages["exact"].status == Status.TIME_LIMIT  # the search did not finish
    assert stages["fallback"].objective == pytest.approx(greedy.objective, rel=1e-12)
    assert report.time_limit_reached and not report.is_optimal
    assert report.objective <= greedy.objective + 1e-12
    assert report.objective >= optimum.objective - 1e-12
    # the bound reported at the time-out: the exact search's, valid and at most the objective
    assert report.bound is not None and 0.0 < report.bound <= optimum.objective + 1e-12
    assert report.bound <= report.objective


def test_without_the_fallback_a_timed_out_search_can_be_worse_than_greedy():
    # Why the fallback stage is there: the search stopped early returns its
    # incumbent, which is worse than greedy's tree on this problem.
    _, greedy = get_solver("greedy").solve(_problem(0))
    _, alone = exact_solver.solve(_problem(0, WorkDeadline(20)))
    assert alone.time_limit_reached
    assert alone.objective > greedy.objective
