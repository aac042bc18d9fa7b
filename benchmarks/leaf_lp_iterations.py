"""Simplex iterations per leaf LP of one exact search, and the LPs handed to HiGHS.

One problem of a cell of ``benchmarks/exact_scaling.py`` (``run_exact``, the exact search
alone, on the compiled leaf LP); every compiled leaf-LP model the search builds
(``_leaf._CompiledOutputLP``) is recorded and its counters (``iterations``, ``n_calls``,
``n_fallbacks``) summed. One JSON line on stdout per seed. ``TREE`` is the checkout to
import (a ``git archive`` of another commit for a before/after in one run, alternating per
problem)::

    python benchmarks/leaf_lp_iterations.py TREE CELL SEED [SEED ...]

docs/exact_scaling.md, "Degenerate leaves", has the runs.
"""

import json
import sys
import time


def main(tree, cell_name, seeds, limit=300.0):
    sys.path[:0] = [tree, tree + "/benchmarks"]
    import exact_scaling as es

    from sktree_symbolic import _leaf

    es.warm_up()
    made = []
    init = _leaf._CompiledOutputLP.__init__

    def recording_init(self, *args, **kwargs):
        init(self, *args, **kwargs)
        made.append(self)

    _leaf._CompiledOutputLP.__init__ = recording_init
    cell = next(c for c in es.CELLS if c.name == cell_name)
    for seed in seeds:
        made.clear()
        X, y, kind = es.cell_data(cell, seed)
        row = es.run_exact(cell, X, y, limit)
        calls = sum(lp.n_calls for lp in made)
        iterations = sum(lp.iterations for lp in made)
        print(json.dumps(dict(cell=cell_name, seed=seed, kind=kind, tree=tree, cpu=round(row["cpu"], 3),
                              leaf_lps=row["leaf_lps"], objective=row["objective"], proven=row["proven"],
                              iterations=iterations, per_lp=round(iterations / max(calls, 1), 2),
                              us_per_iteration=round(1e6 * row["cpu"] / max(iterations, 1), 2),
                              to_highs=sum(lp.n_fallbacks for lp in made),
                              at=time.strftime("%H:%M:%S", time.gmtime()))), flush=True)


if __name__ == "__main__":
    if len(sys.argv) < 4:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2], [int(s) for s in sys.argv[3:]])
