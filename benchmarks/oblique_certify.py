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

    python benchmarks/oblique_certify.py [--laws A C D R24] [--family N] [--seeds 12-35]
        [--time-limit 120] [--compare BASE] [--out oblique_certify.json]

``--family N`` adds N seeded laws F0..F<N-1> (``family_law``: a random direction,
slope 0.5-2, offset and saturation levels, each of the three pieces holding at
least 10 grid points), so that the figures are not one hand-picked law's;
``--seeds A-B`` the seeded laws FA..FB instead (held-out seeds). "start" is the
objective of the refined tree the MILP starts from, "law" the cost of the law's
own tree of three leaves (each leaf's LP on its piece), and the load average is
the machine's when the row ended.

``--compare BASE`` runs every law twice, each in a fresh process: once with the
package in the directory ``BASE`` on ``PYTHONPATH`` (e.g. an older commit:
``git archive <commit> | tar -x -C BASE``) and once with this checkout's, the
order alternating from law to law; it prints both rows and whether their
objectives agree (relative 1e-6).
"""

import argparse
import dataclasses
import json
import os
import subprocess
import sys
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


def _seed_range(text):
    lo, _, hi = text.partition("-")
    return range(int(lo), int(hi or lo) + 1)


def _laws(args):
    laws = {name: LAWS[name] for name in args.laws}
    seeds = _seed_range(args.seeds) if args.seeds else range(args.family)
    laws.update({f"F{i}": family_law(i) for i in seeds})
    return laws


def _law_from_name(name):
    return LAWS[name] if name in LAWS else family_law(int(name[1:]))


def certify(name, time_limit):
    """One law: greedy, refined, the MILP from the refined tree; the row (a dict)."""
    a, b, lo, hi = _law_from_name(name)
    g = np.linspace(-1, 1, 13)
    X = np.array([(u, v) for u in g for v in g])
    Phi = PolynomialBasis(degree=1).fit_transform(X)
    w = np.full(len(X), 1.0 / len(X))
    drive = X @ np.array(a) + b
    y = np.clip(drive, lo, hi)
    problem = TreeProblem.from_user(X, Phi, y[:, None], w, np.ones(1), 2, 1e-4, 1e-4, (-50.0, 50.0),
                                    settings=SolverSettings(split_type="oblique"))
    lp = problem.leaf_problem()
    pieces = (drive >= hi, drive <= lo, (drive > lo) & (drive < hi))
    law = 2 * problem.split_penalty + sum(lp.solve(np.flatnonzero(p))[0] for p in pieces)
    seed, _ = greedy.solve(problem)
    start, _ = refine_tree(problem, LeafCache(lp), seed)
    timed = dataclasses.replace(problem, deadline=Deadline(time_limit))
    t0, c0 = time.perf_counter(), time.process_time()
    _, report = milp.solve(timed, start=start)
    seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
    gap = None if report.bound is None else (report.objective - report.bound) / report.objective
    return dict(law=name, greedy_mae=_mae(seed, problem), refined_mae=_mae(start, problem),
                start=milp.tree_objective(start, problem, lp), law_cost=float(law),
                seconds=seconds, cpu_seconds=cpu, objective=report.objective, bound=report.bound, gap=gap,
                optimal=bool(report.is_optimal), load=os.getloadavg()[0])


def _in_process(name, time_limit, path):
    env = dict(os.environ, PYTHONPATH=path)
    out = subprocess.run([sys.executable, __file__, "--one", name, "--time-limit", str(time_limit)],
                         env=env, capture_output=True, text=True, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


HEADER = ("| law | code | greedy MAE | refined MAE | start | law's tree | MILP s | MILP CPU s | objective "
          "| bound | gap | optimal | load |")


def _print(row):
    print(f"| {row['law']} | {row.get('code', '-')} | {fmt(row['greedy_mae'], '.2g')} "
          f"| {fmt(row['refined_mae'], '.2g')} | {fmt(row['start'], '.6g')} | {fmt(row['law_cost'], '.6g')} "
          f"| {fmt(row['seconds'], '.1f')} | {fmt(row['cpu_seconds'], '.1f')} "
          f"| {fmt(row['objective'], '.6g')} "
          f"| {fmt(row['bound'], '.6g')} | {fmt(row['gap'], '.2g')} | {fmt(row['optimal'])} "
          f"| {row['load']:.1f} |", flush=True)


def _summary(rows, label):
    if not rows:
        return
    certified = sum(r["optimal"] for r in rows)
    parts = [f"{key} median {np.median([r[key] for r in rows]):.1f}, worst {max(r[key] for r in rows):.1f}"
             for key in ("seconds", "cpu_seconds")]
    loads = [r["load"] for r in rows]
    print(f"{label}: {'; '.join(parts)}; certified {certified}/{len(rows)}; "
          f"load {min(loads):.1f}-{max(loads):.1f}")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--laws", nargs="*", default=list(LAWS), choices=list(LAWS))
    parser.add_argument("--family", type=int, default=0, help="seeded laws F0..F<N-1> added")
    parser.add_argument("--seeds", default=None, help="seeded laws FA..FB added (A-B), instead of --family")
    parser.add_argument("--time-limit", type=float, default=120.0)
    parser.add_argument("--compare", default=None, metavar="BASE",
                        help="also run every law with the package in BASE (fresh processes)")
    parser.add_argument("--one", default=None, help=argparse.SUPPRESS)  # one law, its row as JSON
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    if args.one:
        print(json.dumps(certify(args.one, args.time_limit)))
        return
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    rows = []
    print(HEADER)
    print("|---" * (HEADER.count("|") - 1) + "|")
    for k, name in enumerate(_laws(args)):
        if args.compare is None:
            runs = [("this", None)]
        else:
            runs = [("base", args.compare), ("this", here)]
            runs = runs if k % 2 == 0 else runs[::-1]
        pair = []
        for code, path in runs:
            row = certify(name, args.time_limit) if path is None else _in_process(name, args.time_limit, path)
            row["code"] = code
            rows.append(row)
            pair.append(row)
            _print(row)
        if len(pair) == 2:
            same = abs(pair[0]["objective"] - pair[1]["objective"]) <= 1e-6 * abs(pair[0]["objective"])
            print(f"| {name} | same objective: {same} |" + " |" * (HEADER.count("|") - 3), flush=True)
    for code in ("base", "this"):
        _summary([r for r in rows if r["code"] == code], code)
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(dict(machine=machine_info(time_limit=args.time_limit), rows=rows), fh, indent=1)


if __name__ == "__main__":
    main()
