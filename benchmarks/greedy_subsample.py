"""Greedy's scoring on a subsample: the default fit's objective and time with and without it.

A dear node (``solvers.greedy._scoring_rows``: more than ``2 SCORE_SAMPLES``
samples and leaf LPs dearer than ``SCORE_MIN_PRICE``) scores its candidate
splits by leaf LPs on every ``k``-th of its samples and solves only the
chosen split on all of them. This script fits ``SymbolicTreeRegressor()``
(every parameter at its default: ``method="auto"``, depth 2, the degree-2
polynomial basis) on a family of problems with the mechanism on (``--mode
on``, the package as it is) or off (``--mode off``: ``SCORE_SAMPLES = None``,
the code path of before), one JSON line per fit; ``--compare OFF ON`` prints
the objective and CPU-time ratios, their medians and worst cases.

Data: states uniform in ``[-1, 1]^p``, ``y = x_1^2`` where ``x_0 > 0.2`` and
``1 - x_2`` elsewhere (``benchmarks/default_fit.py``'s law), plus 5 % noise
(``noisy``) or none (``clean``), seeded.

Usage (the two modes side by side, so that they share the machine's load; the
rows are appended to ``--out``)::

    python benchmarks/greedy_subsample.py --mode off --out off.jsonl &
    python benchmarks/greedy_subsample.py --mode on --out on.jsonl; wait
    python benchmarks/greedy_subsample.py --compare off.jsonl on.jsonl
"""

import argparse
import json
import os
import time
import warnings

import numpy as np

FAMILY = [
    # (n, p, seed, noise): where the subsample acts (20 and 15 features, 5000 and 10^4 samples) ...
    (5000, 20, 0, 0.05), (5000, 20, 1, 0.0), (10000, 20, 0, 0.05), (10000, 15, 0, 0.05),
    (5000, 20, 2, 0.05), (10000, 20, 1, 0.0),
    # ... and where it does not (the same code path: identical trees expected)
    (1000, 5, 0, 0.05), (3000, 10, 1, 0.0),
]


def data(n, p, seed, noise):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1, 1, (n, p))
    y = np.where(X[:, 0] > 0.2, X[:, 1] ** 2, 1 - X[:, 2 % p]) + noise * rng.normal(size=n)
    return X, y


def run(mode, out, first=0):
    from sktree_symbolic import SymbolicTreeRegressor
    from sktree_symbolic.solvers import greedy

    if mode == "off":
        greedy.SCORE_SAMPLES = None
    with open(out, "a") as fh:
        for n, p, seed, noise in FAMILY[first:]:
            X, y = data(n, p, seed, noise)
            load = os.getloadavg()[0]
            wall, cpu = time.perf_counter(), time.process_time()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                model = SymbolicTreeRegressor().fit(X, y)
            row = dict(n=n, p=p, seed=seed, noise=noise, mode=mode, method=model.method_,
                       wall=time.perf_counter() - wall, cpu=time.process_time() - cpu,
                       load=load, objective=float(model.objective_), leaves=int(model.n_leaves_),
                       leaf_solves=model.solver_stats_.get("leaf_solves"), code=greedy.__file__)
            print(json.dumps(row), flush=True)
            fh.write(json.dumps(row) + "\n")
            fh.flush()


def compare(off_file, on_file):
    def rows(path):
        with open(path) as fh:
            return {(r["n"], r["p"], r["seed"], r["noise"]): r for r in map(json.loads, fh)}

    off, on = rows(off_file), rows(on_file)
    print("| n x p | seed | noise | off: objective | on: objective | objective on/off "
          "| off: CPU s | on: CPU s | CPU on/off | leaf LPs off / on |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    ratios, times = [], []
    for key in [k for k in off if k in on]:
        a, b = off[key], on[key]
        r, t = b["objective"] / a["objective"], b["cpu"] / a["cpu"]
        ratios.append(r)
        times.append(t)
        n, p, seed, noise = key
        print(f"| {n} x {p} | {seed} | {noise:g} | {a['objective']:.8g} | {b['objective']:.8g} "
              f"| {r:.4f} | {a['cpu']:.1f} | {b['cpu']:.1f} | {t:.2f} "
              f"| {a['leaf_solves']} / {b['leaf_solves']} |")
    print(f"\nobjective on/off: median {np.median(ratios):.4f}, worst {max(ratios):.4f}; "
          f"CPU on/off: median {np.median(times):.2f}, worst {max(times):.2f} ({len(ratios)} fits)")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mode", choices=["on", "off"])
    parser.add_argument("--out")
    parser.add_argument("--first", type=int, default=0, help="start at this row of the family")
    parser.add_argument("--compare", nargs=2, metavar=("OFF", "ON"))
    args = parser.parse_args()
    if args.compare:
        compare(*args.compare)
    else:
        run(args.mode, args.out, args.first)


if __name__ == "__main__":
    main()
