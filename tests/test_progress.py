"""Issue 15, "show progress on long fits": the ``verbose`` log of the exact search.

The lines (``solvers/_progress.py``) give the elapsed time, the leaf LPs
solved, the cache hits, the incumbent, the proven bound and the gap, with the
objectives in the user's units: the data below have ``y`` in the tens of
thousands, so a log in the solvers' scaled units would be off by that factor.
"""

import re
import threading
import time

import numpy as np
import pytest
from brute_force import tree_problem

from sktree_symbolic import SymbolicTreeRegressor
from sktree_symbolic.methods import Greedy
from sktree_symbolic.solvers import _progress, exact, run

HEADER = "exact search: "
COLUMNS = "time    leaf LPs  cache hits"


def _data(n=40, scale=1e4, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.uniform(0, 1, (n, 2))
    y = scale * (np.sin(4 * X[:, 0]) + X[:, 1] ** 2 + 0.1 * rng.normal(size=n))
    return X, y


def _number(text):
    return None if text == "-" else float(text)


def _rows(out, phases=None, header=HEADER):
    """The log's rows as dicts, checking the header first; phase lines go to ``phases``."""
    lines = out.splitlines()
    assert lines[0].startswith(header) and "objectives in the fit's units" in lines[0]
    assert COLUMNS in lines[1]
    rows = []
    for line in lines[2:]:
        if line.startswith(header):
            if phases is not None:
                phases.append(line[len(header):])
            continue
        parts = line.split()
        assert re.fullmatch(r"\d+\.\d\ds", parts[0]), line
        gap = None if parts[5] == "-" else float(parts[5].rstrip("%"))
        rows.append(dict(time=float(parts[0][:-1]), lps=int(parts[1]), hits=int(parts[2]),
                         incumbent=_number(parts[3]), bound=_number(parts[4]), gap=gap,
                         status=parts[6] if len(parts) > 6 else None))
    assert rows and all(r["status"] is None for r in rows[:-1])
    return rows


def _monotone(values, increasing=True):
    steps = np.diff([v for v in values if v is not None])
    return bool(np.all(steps >= 0 if increasing else steps <= 0))


def test_exact_fit_logs_its_search_in_the_users_units(capsys, monkeypatch):
    monkeypatch.setattr(_progress, "INTERVAL", 0.0)  # a line at every leaf cost
    X, y = _data()
    model = SymbolicTreeRegressor(max_depth=2, method="exact", basis="linear",
                                  split_penalty=1e-3, coef_bound=1e7, verbose=True).fit(X, y)
    rows = _rows(capsys.readouterr().out)
    assert len(rows) > 10
    for key in ("time", "lps", "hits"):
        assert _monotone([r[key] for r in rows]), key
    assert _monotone([r["incumbent"] for r in rows], increasing=False)
    assert _monotone([r["bound"] for r in rows])
    final = rows[-1]
    assert model.is_optimal_ and final["status"] == "optimal"
    # In the user's units: the fitted objective_, not objective_ / objective_scale.
    assert final["incumbent"] == pytest.approx(model.objective_, rel=1e-9)
    assert final["bound"] == pytest.approx(model.objective_bound_, rel=1e-9)
    assert final["gap"] == 0.0
    assert (final["lps"], final["hits"]) == (model.solver_stats_["leaf_solves"],
                                             model.solver_stats_["cache_hits"])
    # Before the end the bound was below the incumbent (a real gap), and it
    # never passed the optimum.
    assert any(r["gap"] is not None and r["gap"] > 1.0 for r in rows[:-1])
    assert all(r["bound"] <= model.objective_ * (1 + 1e-9) for r in rows if r["bound"] is not None)
    assert all(r["incumbent"] >= model.objective_ * (1 - 1e-9)
               for r in rows if r["incumbent"] is not None)


def test_the_last_line_is_the_reports_counts_and_objective(capsys, monkeypatch):
    monkeypatch.setattr(_progress, "INTERVAL", 0.0)
    X, y = _data(seed=1)
    problem = tree_problem(X, y, max_depth=2, coef_bound=1e7, verbose=True)
    _, report = exact.solve(problem)
    final = _rows(capsys.readouterr().out)[-1]
    assert final["lps"] == report.stats["leaf_solves"]
    assert final["hits"] == report.stats["cache_hits"]
    scale = problem.scaling.objective_scale
    assert scale > 1e3  # y ~ 1e4: the scaled objective is far from the user's
    assert final["incumbent"] == pytest.approx(report.objective * scale, rel=1e-9)
    assert final["bound"] == pytest.approx(report.bound * scale, rel=1e-9)


def test_lines_come_at_most_every_interval(capsys, monkeypatch):
    monkeypatch.setattr(_progress, "INTERVAL", 0.05)
    X, y = _data(seed=2)
    exact.solve(tree_problem(X, y, max_depth=2, coef_bound=1e7, verbose=True))
    times = [r["time"] for r in _rows(capsys.readouterr().out)[:-1]]
    # Printed to 0.01 s: consecutive lines at least 0.05 s apart read >= 0.04.
    assert np.all(np.diff(times) >= 0.04 - 1e-9)
    assert all(t >= 0.04 for t in times)


def test_the_log_does_not_change_the_search(monkeypatch):
    # A small subproblem cache evicts: a bound read for the log that touched
    # the caches' LRU order would change which entries are recomputed.
    monkeypatch.setattr(_progress, "INTERVAL", 0.0)
    X, y = _data(n=30, seed=3)
    results = []
    for verbose in (False, True):
        root, report = exact.solve(tree_problem(X, y, max_depth=3, coef_bound=1e7,
                                                verbose=verbose), cache_size=150)
        results.append((report.objective, report.stats["leaf_solves"],
                        report.stats["cache_hits"], report.stats["subproblems"],
                        report.stats["memo_evictions"], report.proven_over))
    assert results[1][4] > 0  # the caches did evict
    assert results[0] == results[1]


def test_not_verbose_prints_nothing_and_creates_no_log(capsys, monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("a Progress was created with verbose=False")

    monkeypatch.setattr(_progress.Progress, "__init__", refuse)
    X, y = _data(seed=4)
    SymbolicTreeRegressor(max_depth=2, method="exact", basis="linear", coef_bound=1e7).fit(X, y)
    assert capsys.readouterr().out == ""


def test_a_stopped_search_logs_its_gap(capsys):
    # 1500 samples at depth 3 take minutes: 0.4 s stops the search.
    rng = np.random.default_rng(3)
    X = rng.uniform(0, 1, (1500, 3))
    y = 1e4 * (np.abs(X[:, 0] - 0.3) * np.cos(3 * X[:, 1]) + X[:, 2] ** 2
               + 0.05 * rng.normal(size=1500))
    problem = tree_problem(X, y, basis="polynomial", max_depth=3, time_limit=0.4,
                           coef_bound=1e7, verbose=True)
    _, report = run(problem, "exact")
    assert report.time_limit_reached
    out = capsys.readouterr().out
    # the plan's stages, each announced: the greedy fallback (the search is too large to
    # finish, so half the time), then the search; the search's own log after its line
    assert out.startswith("plan: fallback (greedy, 50% of the time left)\ngreedy: ")
    line = "plan: exact (exact)\n"
    phases = []
    final = _rows(out[out.index(line) + len(line):], phases)[-1]
    assert phases == []
    scale = problem.scaling.objective_scale
    assert final["status"] == "time_limit"
    searched = report.stats["stages"][-1]
    assert searched.stage == "exact" and searched.status == "time_limit"
    assert final["incumbent"] == pytest.approx(searched.objective * scale, rel=1e-9)
    assert final["bound"] == pytest.approx(report.bound * scale, rel=1e-9)
    expected = 100 * (report.objective - report.bound) / report.objective
    assert expected > 0.01 and final["gap"] == pytest.approx(expected, abs=0.006)


def test_threads_share_one_log(capsys):
    progress = _progress.Progress("greedy", 2.0, interval=0.0)
    progress.incumbent(3.0)
    progress.bound(1.0)

    def work():
        for i in range(2000):
            progress.leaf(hit=bool(i % 2))

    threads = [threading.Thread(target=work) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert (progress.n_solves, progress.n_hits) == (4000, 4000)
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("greedy: ") and len(lines) == 2 + 8000
    last = lines[-1].split()
    # Whole lines only (the lock), objectives times the scale, the gap of 3 against 1.
    assert all(len(line.split()) == 6 for line in lines[2:])
    assert last[1:] == ["4000", "4000", "6", "2", "66.67%"]


def test_a_search_sharing_the_leaf_cache_reports_to_its_log(capsys, monkeypatch):
    # Greedy's pattern: a thinned search (its lookahead) holds the log, and
    # the exact completion, a second search on the same leaf cache, reports
    # to it without being told: its LPs, its incumbents and its root's bound.
    from sktree_symbolic.solvers._search import Search

    # The bound read at every line (not delayed after a read's cost), so the
    # line after the search has the final one.
    monkeypatch.setattr(_progress, "BOUND_COST_SHARE", np.inf)
    X, y = _data(n=30, seed=5)
    problem = tree_problem(X, y, max_depth=2, coef_bound=1e7)
    scale = problem.scaling.objective_scale
    progress = _progress.Progress("greedy", scale, interval=0.0)
    lp = problem.leaf_problem()
    mask = np.ones(problem.n_samples, dtype=bool)
    thinned = Search(problem.X, lp, problem.split_penalty, max_thresholds=4, progress=progress)
    thinned.solve(mask, 2)
    full = Search(problem.X, lp, problem.split_penalty, leaves=thinned.leaves)
    assert full.progress is progress
    entry = full.solve(mask, 2, np.inf, is_root=True)
    assert (progress.n_solves, progress.n_hits) == (thinned.leaves.n_solves,
                                                    thinned.leaves.n_hits)
    progress.leaf(hit=True)  # one more line, after the search
    last = capsys.readouterr().out.splitlines()[-1].split()
    assert float(last[3]) == pytest.approx(entry.cost * scale, rel=1e-9)
    # The finished root's bound is its optimum: the gap is closed.
    assert float(last[4]) == pytest.approx(entry.cost * scale, rel=1e-9)
    assert last[5] == "0.00%"


class _Clock:
    """A deadline with ``left`` seconds to go."""

    def __init__(self, left):
        self.left = left

    def remaining(self):
        return self.left


@pytest.mark.parametrize("left, reads", [(None, 3), (10.0, 3), (0.01, 1)])
def test_the_bound_is_not_read_when_the_deadline_is_near(capsys, monkeypatch, left, reads):
    # A read of 0.02 s with 0.01 s left would delay the time-out: skipped.
    monkeypatch.setattr(_progress, "BOUND_COST_SHARE", np.inf)  # no delay between reads
    calls = []

    def bound():
        calls.append(1)
        time.sleep(0.02)
        return 0.5

    progress = _progress.Progress("exact search", 1.0, interval=0.0,
                                  deadline=None if left is None else _Clock(left))
    progress.incumbent(1.0)
    progress.root(2, bound)
    for _ in range(3):
        progress.leaf(hit=False)
    assert len(calls) == reads
    assert capsys.readouterr().out.splitlines()[-1].split()[4:] == ["0.5", "50.00%"]


def test_greedy_fit_logs_growth_lookahead_and_completion(capsys, monkeypatch):
    monkeypatch.setattr(_progress, "INTERVAL", 0.0)
    X, y = _data(n=60, seed=6)
    model = SymbolicTreeRegressor(max_depth=2, method=Greedy(refine="exact"), max_thresholds=6,
                                  basis="linear", split_penalty=1e-3, coef_bound=1e7,
                                  verbose=True).fit(X, y)
    phases = []
    rows = _rows(capsys.readouterr().out, phases, header="greedy, refine='exact': ")
    assert phases == ["lookahead of 2 levels", "exact completion"]
    for key in ("lps", "hits"):
        assert _monotone([r[key] for r in rows]), key
    incumbents = [r["incumbent"] for r in rows if r["incumbent"] is not None]
    assert _monotone(incumbents, increasing=False) and len(set(incumbents)) >= 3
    final = rows[-1]
    assert model.is_optimal_ and final["status"] == "optimal" and final["gap"] == 0.0
    assert final["incumbent"] == pytest.approx(model.objective_, rel=1e-9)
    assert (final["lps"], final["hits"]) == (model.solver_stats_["leaf_solves"],
                                             model.solver_stats_["cache_hits"])


def test_the_oblique_greedy_fit_logs_too(capsys, monkeypatch):
    monkeypatch.setattr(_progress, "INTERVAL", 0.0)
    X, y = _data(n=80, seed=3)
    model = SymbolicTreeRegressor(max_depth=2, method="greedy", split_type="oblique", basis="linear",
                                  split_penalty=1e-3, coef_bound=1e7, verbose=True).fit(X, y)
    rows = _rows(capsys.readouterr().out, header="greedy, oblique splits: ")
    incumbents = [r["incumbent"] for r in rows if r["incumbent"] is not None]
    assert _monotone(incumbents, increasing=False) and len(set(incumbents)) >= 2  # the growing tree
    final = rows[-1]
    assert final["incumbent"] == pytest.approx(model.objective_, rel=1e-9)
    assert (final["lps"], final["hits"]) == (model.solver_stats_["leaf_solves"],
                                             model.solver_stats_["cache_hits"])
