"""The proven bound of one exact search at 10/30/60/120/300/600 s: what a search stopped then reports.

One problem of a cell of ``benchmarks/exact_scaling.py`` (``run_exact``, the exact search
alone) with a time limit; at each mark of wall time the search's root bound
(``Search.root_lower_bound``, what ``exact.solve`` reports after a time-out there), its
incumbent, leaf LPs and CPU time are recorded (read at the next subproblem or leaf-cost
lookup after the mark). One JSON line on stdout. ``TREE`` is the checkout to import (a
``git archive`` of another commit for a before/after in one run, alternating per problem)::

    python benchmarks/bound_trace.py TREE CELL SEED TIME_LIMIT

docs/exact_scaling.md, "The root pass", has the runs.
"""

import json
import sys
import time

import numpy as np


def main(tree, cell_name, seed, limit):
    sys.path[:0] = [tree, tree + "/benchmarks"]
    import exact_scaling as es

    from sktree_symbolic.solvers import _search

    es.warm_up()
    extra = [es.Cell("2000x6-d3-t32", 2000, 6, 3, "linear", 32, False, 3, "-"),
             es.Cell("2000x4-d3-t32", 2000, 4, 3, "linear", 32, False, 3, "-")]  # for older trees
    cell = next(c for c in es.CELLS + extra if c.name == cell_name)
    X, y, kind = es.cell_data(cell, seed)
    marks = [m for m in (10, 30, 60, 120, 300, 600) if m <= limit]
    trace, state = {}, {}
    check, cost = _search.Search.check_time, _search.LeafCache.cost

    def sample():
        search = state.get("search")
        if search is None or not marks or time.perf_counter() - state["t0"] < marks[0]:
            return
        mark = marks.pop(0)
        bound = search.root_lower_bound(np.ones(search.n, dtype=bool), cell.depth, peek=True)
        trace[mark] = dict(bound=bound, incumbent=search.root_best[0] if search.root_best else None,
                           lps=search.leaves.n_solves, cpu=time.process_time() - state["c0"])

    def timed_check(self):
        state["search"] = self
        sample()
        return check(self)

    def timed_cost(self, *args, **kwargs):
        sample()
        return cost(self, *args, **kwargs)

    _search.Search.check_time, _search.LeafCache.cost = timed_check, timed_cost
    state["t0"], state["c0"] = time.perf_counter(), time.process_time()
    record = es.run_exact(cell, X, y, limit)
    scale = es.tree_problem(cell, X, y, limit).scaling.objective_to_user
    for mark in trace.values():
        mark["bound"] = scale(mark["bound"])
        mark["incumbent"] = None if mark["incumbent"] is None else scale(mark["incumbent"])
    record.update(tree=tree, cell=cell_name, seed=seed, kind=kind, trace=trace)
    print(json.dumps(record))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], int(sys.argv[3]), float(sys.argv[4]))
