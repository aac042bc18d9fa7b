"""How far past its ``time_limit`` does a MILP fit return?

A family of problems (noisy sine-plus-linear targets, 30 and 60 samples of 2
features, depths 4, 6 and 8, three seeds) is fitted with ``method="milp"``
and ``time_limit=2``, once as the package runs HiGHS (its feasibility jump
off under a time limit: ``solvers.milp.highs.UNINTERRUPTIBLE_HEURISTICS``) and
once with the feasibility jump forced on through ``solver_options``. Each row
is the overrun ``wall time of fit - time_limit``, and the CPU seconds this
process spent after the deadline (on a loaded machine the wall time stretches,
the CPU time does not); the summary gives medians and worst cases.

Usage::

    python benchmarks/time_limits.py [--limit 2] [--seeds 0 1 2] [--out time_limits.json]
"""

import argparse
import json
import statistics
import warnings
from pathlib import Path

import numpy as np
from _common import machine_info

from sktree_symbolic import SymbolicTreeRegressor
from sktree_symbolic.methods import MILP
from sktree_symbolic.solvers import load_kernels
from sktree_symbolic.testing import PastTheDeadline


def data(n, seed):
    rng = np.random.default_rng(seed)
    X = rng.uniform(size=(n, 2))
    return X, np.sin(5 * X[:, 0]) + X[:, 1] + 0.1 * rng.normal(size=n)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--limit", type=float, default=2.0)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    load_kernels()
    variants = {"package (jump off)": None,
                "jump forced on": {"mip_heuristic_run_feasibility_jump": True}}
    rows = []
    print(f"{'variant':>20} {'n':>4} {'depth':>5} {'seed':>4} {'overrun s':>9} {'cpu after s':>11}")
    for n in (30, 60):
        for depth in (4, 6, 8):
            for seed in args.seeds:
                X, y = data(n, seed)
                for name, options in variants.items():
                    model = SymbolicTreeRegressor(method=MILP(options=options), max_depth=depth,
                                                  basis="linear", time_limit=args.limit)
                    with PastTheDeadline(args.limit) as clock, warnings.catch_warnings():
                        warnings.simplefilter("ignore")
                        model.fit(X, y)
                    overrun = clock.wall - args.limit
                    rows.append({"variant": name, "n": n, "depth": depth, "seed": seed,
                                 "overrun": overrun, "cpu_after": clock.cpu_after})
                    print(f"{name:>20} {n:>4} {depth:>5} {seed:>4} {overrun:>9.2f} "
                          f"{clock.cpu_after:>11.2f}", flush=True)
    summary = {}
    for name in variants:
        over = [r["overrun"] for r in rows if r["variant"] == name]
        cpu = [r["cpu_after"] for r in rows if r["variant"] == name]
        summary[name] = {"median_overrun": statistics.median(over), "worst_overrun": max(over),
                         "median_cpu_after": statistics.median(cpu), "worst_cpu_after": max(cpu)}
        print(f"{name}: overrun median {summary[name]['median_overrun']:.2f} s, worst "
              f"{summary[name]['worst_overrun']:.2f} s; CPU after the deadline median "
              f"{summary[name]['median_cpu_after']:.2f} s, worst {summary[name]['worst_cpu_after']:.2f} s")
    if args.out:
        Path(args.out).write_text(json.dumps({"machine": machine_info(limit=args.limit),
                                              "rows": rows, "summary": summary}, indent=1))


if __name__ == "__main__":
    main()
