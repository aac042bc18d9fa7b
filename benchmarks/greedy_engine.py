"""Greedy's fit on family problems of a given size and basis, for a before/after across checkouts.

The problems are ``benchmarks/exact_scaling.py``'s seeded family (``family_problem``: saturated,
kinked, noisy, smooth targets in turn), snapped to 32 thresholds per feature, depth 3; greedy
alone (``run_greedy``), one process, one thread. One JSON line per seed on stdout: CPU time,
objective, and the engine the root's leaf-LP model got. ``TREE`` is the checkout to import (a
``git archive`` of another commit, alternating per problem)::

    python benchmarks/greedy_engine.py TREE BASIS N_SAMPLES N_FEATURES SEED [SEED ...]

docs/exact_scaling.md, "Greedy's models on the kernel", has the runs.
"""

import json
import sys
import time


def main(tree, basis, n, p, seeds):
    sys.path[:0] = [tree, tree + "/benchmarks"]
    import exact_scaling as es

    from sktree_symbolic import _leaf

    es.warm_up()
    cell = es.Cell(f"{n}x{p}-d3-t32-{basis}", n, p, 3, basis, 32, False, 1, "-")
    for seed in seeds:
        X, y, kind = es.cell_data(cell, seed)
        problem = es.tree_problem(cell, X, y, None)
        n_basis = problem.leaf_problem().Phi.shape[1]
        row = es.run_greedy(cell, X, y, None)
        print(json.dumps(dict(tree=tree, basis=basis, n=n, p=p, K=n_basis, seed=seed, kind=kind,
                              root_engine=_leaf.leaf_lp_engine(n_basis, n), cpu=round(row["cpu"], 3),
                              objective=row["objective"], at=time.strftime("%H:%M:%S", time.gmtime()))),
              flush=True)


if __name__ == "__main__":
    if len(sys.argv) < 6:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), [int(s) for s in sys.argv[5:]])
