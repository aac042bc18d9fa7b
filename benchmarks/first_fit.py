"""Does a process's first fit cost more than its next? First fit against warm fit, fresh processes.

Each run is a fresh ``python`` process that times, in order:
``import sktree_symbolic`` (``import_pkg``), ``from sktree_symbolic import
SymbolicTreeRegressor`` (``import_est``: the estimator's module and what it
loads at import; also its CPU seconds, steadier on a loaded machine), then
builds the problem's data (untimed), then the first ``fit`` (``first``) and
``--warm`` more fits of a fresh estimator on the same data (``warm``: their
median). The table gives, per problem, the medians over ``--runs`` processes
and ``first / warm`` of the medians. A user's script pays ``import_est`` once,
where it imports the estimator; the issue's promise is ``first / warm <= 1.3``.

Problems (``--problems``): ``paper-exact`` and ``paper-milp`` (the paper's
reactor, 50 grid states, ``basis="paper"``, depth 2, ``coef_bound=100``, the
paper-reproduction penalties); ``synth-d2-exact``, ``synth-d3-exact``,
``synth-d3-greedy`` (200 samples of 2 states of ``_common.synthetic_data``,
``basis="linear"``); ``synth-milp`` (its first 40 samples, depth 1, MILP).

Usage::

    python benchmarks/first_fit.py [--problems paper-exact ...] [--runs 5] [--warm 3]
        [--out first_fit.json]
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

from _common import SETTINGS, fmt, machine_info

PROBLEMS = {
    "paper-exact": dict(data="paper", max_depth=2, method="exact"),
    "paper-milp": dict(data="paper", max_depth=2, method="milp"),
    "synth-d2-exact": dict(data="synth", max_depth=2, method="exact"),
    "synth-d3-exact": dict(data="synth", max_depth=3, method="exact"),
    "synth-d3-greedy": dict(data="synth", max_depth=3, method="greedy"),
    "synth-milp": dict(data="synth40", max_depth=1, method="milp"),
}


def _child(name, n_warm):
    """One fresh process's record (printed as JSON): the import, first and warm seconds."""
    start = time.perf_counter()
    import sktree_symbolic  # noqa: F401

    import_pkg = time.perf_counter() - start
    start, cpu = time.perf_counter(), time.process_time()
    from sktree_symbolic import SymbolicTreeRegressor

    import_est, import_est_cpu = time.perf_counter() - start, time.process_time() - cpu
    spec = PROBLEMS[name]
    if spec["data"] == "paper":
        from _common import cstr_grid_labels

        X, y = cstr_grid_labels(50)
        params = dict(basis="paper", coef_bound=100.0, **SETTINGS["paper-reproduction"])
    else:
        from _common import synthetic_data

        X, y = synthetic_data(200, 2)
        if spec["data"] == "synth40":
            X, y = X[:40], y[:40]
        params = dict(basis="linear", split_penalty=1e-3, coef_penalty=1e-3)

    def fit():
        start = time.perf_counter()
        model = SymbolicTreeRegressor(max_depth=spec["max_depth"], method=spec["method"], **params).fit(X, y)
        return time.perf_counter() - start, model

    first, model = fit()
    warm = [fit()[0] for _ in range(n_warm)]
    print(json.dumps(dict(problem=name, import_pkg=import_pkg, import_est=import_est,
                          import_est_cpu=import_est_cpu, first=first,
                          warm=statistics.median(warm), objective=float(model.objective_),
                          optimal=bool(model.is_optimal_))))


def _run(name, n_warm):
    out = subprocess.run([sys.executable, __file__, "--child", name, "--warm", str(n_warm)],
                         capture_output=True, text=True, check=True, env=os.environ.copy())
    return json.loads(out.stdout.strip().splitlines()[-1])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--problems", nargs="+", default=list(PROBLEMS), choices=list(PROBLEMS))
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--warm", type=int, default=3)
    parser.add_argument("--child", default=None, help=argparse.SUPPRESS)
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    if args.child is not None:
        _child(args.child, args.warm)
        return
    rows = []
    print("| problem | import sktree_symbolic (s) | import estimator (s) | its CPU (s) | first fit (s) "
          "| warm fit (s) | first / warm | optimal |")
    print("|---|---|---|---|---|---|---|---|")
    for name in args.problems:
        runs = [_run(name, args.warm) for _ in range(args.runs)]
        row = {key: statistics.median(r[key] for r in runs)
               for key in ("import_pkg", "import_est", "import_est_cpu", "first", "warm")}
        row.update(problem=name, ratio=row["first"] / row["warm"], optimal=all(r["optimal"] for r in runs),
                   runs=runs)
        rows.append(row)
        print(f"| {name} | {fmt(row['import_pkg'], '.3f')} | {fmt(row['import_est'], '.2f')} "
              f"| {fmt(row['import_est_cpu'], '.2f')} | {fmt(row['first'], '.3f')} "
              f"| {fmt(row['warm'], '.3f')} | {fmt(row['ratio'], '.2f')} | {fmt(row['optimal'])} |",
              flush=True)
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(dict(machine=machine_info(runs=args.runs, warm=args.warm), rows=rows), fh, indent=1)


if __name__ == "__main__":
    main()
