"""Issue 23, item 7: saturated slanted laws on a 13 x 13 grid, greedy and certified.

Each law ``y = clip(a'x + b, lo, hi)`` on the grid of ``[-1, 1]^2`` is exactly a
depth-2 oblique tree with affine leaves. Per law: the training MAE of the plain
oblique greedy growth (``solvers.greedy.solve``) and of its tree after
``solvers._oblique.refine_tree``; then the oblique MILP started from the refined
tree with ``--time-limit`` seconds: its wall and CPU time (the process's, so
what another job takes of the core is left out), objective, bound and gap. Penalties
``split_penalty = coef_penalty = 1e-4`` (on the mean error), linear leaves,
coefficient bound 50.

Usage::

    python benchmarks/oblique_certify.py [--laws A C D R24] [--family N] [--time-limit 120]
        [--out oblique_certify.json]

``--family N`` adds N seeded laws (``family_law``: a random direction, slope
0.5-2, offset and saturation levels, each of the three pieces holding at least
10 grid points), so that the figures are not one hand-picked law's.
"""

import argparse
import dataclasses
import json
import time

import numpy as np
from _common import fmt, machine_info

from sktree_symbolic._problem import Deadline, SolverSettings, TreeProblem
from sktree_symbolic._tree import Leaf
from sktree_symbolic.basis import PolynomialBasis
from sktree_symbolic.solvers import greedy, milp
from sktree_symbolic.solvers._oblique import refine_tree
from sktree_symbolic.solvers._search import LeafCache

LAWS = {
    "A": ((0.8, 0.5), 0.1, -0.5, 0.5),
    "C": ((-1.2, 0.8), 0.05, -0.5, 0.5),
    "D": ((0.7, -1.3), 0.2, -0.6, 0.3),
    "R24": ((0.538182500265732, 1.0111433832252872), 0.2796372484704421, -0.5373391053370742,
            0.35531875590255935),
}
"""``(a, b, lo, hi)``; ``R24`` is one of a seeded family the plain growth missed."""


def family_law(seed):
    """``(a, b, lo, hi)`` of seeded law ``seed``: three pieces of >= 10 grid points each."""
    rng = np.random.default_rng(seed)
    g = np.linspace(-1, 1, 13)
    X = np.array([(u, v) for u in g for v in g])
    while True:
        angle = rng.uniform(0, 2 * np.pi)
        a = rng.uniform(0.5, 2.0) * np.array([np.cos(angle), np.sin(angle)])
        b, lo, hi = rng.uniform(-0.3, 0.3), rng.uniform(-0.6, -0.2), rng.uniform(0.2, 0.6)
        z = X @ a + b
        if min((z <= lo).sum(), (z >= hi).sum(), ((z > lo) & (z < hi)).sum()) >= 10:
            return tuple(a), b, lo, hi


def _mae(node, problem):
    """Training MAE (user units) of a tree of scaled-unit splits, each leaf re-solved."""
    lp = problem.leaf_problem()
    err = 0.0
    stack = [node]
    while stack:
        n = stack.pop()
        if isinstance(n, Leaf):
            _, coef = lp.solve(n.samples)
            err += np.abs(lp.Y[n.samples, 0] - lp.Phi[n.samples] @ coef[0]).sum()
        else:
            stack += [n.left, n.right]
    return err / problem.n_samples * float(problem.scaling.y_scale[0])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--laws", nargs="*", default=list(LAWS), choices=list(LAWS))
    parser.add_argument("--family", type=int, default=0, help="seeded laws F0..F<N-1> added")
    parser.add_argument("--time-limit", type=float, default=120.0)
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    g = np.linspace(-1, 1, 13)
    X = np.array([(u, v) for u in g for v in g])
    Phi = PolynomialBasis(degree=1).fit_transform(X)
    w = np.full(len(X), 1.0 / len(X))
    rows = []
    print("| law | greedy MAE | refined MAE | MILP s | MILP CPU s | objective | bound | gap | optimal |")
    print("|---|---|---|---|---|---|---|---|---|")
    laws = {name: LAWS[name] for name in args.laws}
    laws.update({f"F{i}": family_law(i) for i in range(args.family)})
    for name, (a, b, lo, hi) in laws.items():
        y = np.clip(X @ np.array(a) + b, lo, hi)
        problem = TreeProblem.from_user(X, Phi, y[:, None], w, np.ones(1), 2, 1e-4, 1e-4, (-50.0, 50.0),
                                        settings=SolverSettings(split_type="oblique"))
        seed, _ = greedy.solve(problem)
        start, _ = refine_tree(problem, LeafCache(problem.leaf_problem()), seed)
        timed = dataclasses.replace(problem, deadline=Deadline(args.time_limit))
        t0, c0 = time.perf_counter(), time.process_time()
        _, report = milp.solve(timed, start=start)
        seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
        gap = None if report.bound is None else (report.objective - report.bound) / report.objective
        row = dict(law=name, greedy_mae=_mae(seed, problem), refined_mae=_mae(start, problem),
                   seconds=seconds, cpu_seconds=cpu, objective=report.objective, bound=report.bound, gap=gap,
                   optimal=bool(report.is_optimal))
        rows.append(row)
        print(f"| {name} | {fmt(row['greedy_mae'], '.2g')} | {fmt(row['refined_mae'], '.2g')} "
              f"| {fmt(seconds, '.1f')} | {fmt(cpu, '.1f')} | {fmt(report.objective, '.6g')} "
              f"| {fmt(report.bound, '.6g')} "
              f"| {fmt(gap, '.2g')} | {fmt(row['optimal'])} |", flush=True)
    if len(rows) > 1:
        for key in ("seconds", "cpu_seconds"):
            v = [r[key] for r in rows]
            print(f"{key}: median {np.median(v):.1f}, worst {max(v):.1f}; "
                  f"certified {sum(r['optimal'] for r in rows)}/{len(rows)}")
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(dict(machine=machine_info(time_limit=args.time_limit), rows=rows), fh, indent=1)


if __name__ == "__main__":
    main()
