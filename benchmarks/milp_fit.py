"""Time to a proven optimum on the paper's problem: our MILP vs the paper's literal one.

The paper's case study: 50 MPC labels of the isothermal reactor on an even
grid of states in [0.1, 0.9], depth 2, the 19 basis functions of Table 1. Both
formulations are solved with HiGHS in the same run, each ``--repeats`` times
(the median is reported, with the range): HiGHS's parallel branch and bound
takes a different path, and time, from run to run. Each formulation is solved
with the package's HiGHS settings (``sktree_symbolic.solvers.milp.HIGHS_DEFAULTS``)
and with HiGHS's own search settings (node cuts on, strong branching until
pseudo-costs are reliable, RINS on), so the table separates what the formulation gives
from what the settings give. The paper reports 3.4 s with Gurobi and a model of
3662 constraints, 1615 variables (363 binary).

Every solve here is cold: ``milp.solve(problem, start=None)``, no MIP start
(the estimator under a ``time_limit`` would seed the MILP with the exact
search's tree; this benchmark never does). "solve" is the time inside HiGHS,
"total" adds building the model, the leaf LPs of the returned tree and, for
the literal model, Pyomo's compilation to arrays.

``--old-src DIR`` also times the package as of another commit (``git archive
<commit> | tar -x -C DIR``) on the same problem, in a subprocess, interleaved
with the other rows, so that a loaded machine slows every row alike; the old
estimator without ``time_limit`` runs its MILP cold too.

    python benchmarks/milp_fit.py [--setting paper-reproduction|as-printed]
        [--repeats 3] [--threads N] [--old-src DIR] [--out FILE]
    python benchmarks/milp_fit.py --suite [--threads N] [--old-src DIR] [--out FILE]

``--suite`` checks that the package's HiGHS settings are not tuned to the
paper's problem alone: our formulation with both settings on a few synthetic
control laws of ``benchmarks/scaling.py`` (1 to 3 features, 1 or 2 outputs,
depth 2 and 3, polynomial basis), one cold solve each, 60 s limit.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

import numpy as np
from _common import cstr_grid_labels, machine_info
from paper_milp import ArrayModel, build_paper_milp, literal_tree

from sktree_symbolic._leaf import LeafProblem
from sktree_symbolic._problem import Deadline, SolverSettings, TreeProblem
from sktree_symbolic._tree import SymbolicTree, leaves_of
from sktree_symbolic.basis import make_basis
from sktree_symbolic.solvers import milp
from sktree_symbolic.solvers.milp.highs import HighsSession

SETTINGS = {
    # our reading of the paper, which reproduces its Table 1
    "paper-reproduction": dict(split_penalty=2e-4, coef_penalty=2e-4),
    # lambda_c = lambda_m = 1e-2, as printed
    "as-printed": dict(split_penalty=1e-2, coef_penalty=1e-2),
}
PAPER = {"constraints": 3662, "variables": 1615, "binary": 363, "time_s": 3.4}
# HiGHS's own values of the two search options the package changes.
HIGHS_OWN = {"mip_allow_cut_separation_at_nodes": True, "mip_pscost_minreliable": 8,
             "mip_heuristic_run_rins": True}


def paper_problem(X, y, pen, args, options=None, time_limit=None):
    """The paper's problem as the estimator builds it (``basis="paper"``, coef_bound=100,
    prediction_bounds=(-1000, 1000)), scaled."""
    Phi = make_basis("paper").fit(X).transform(X)
    n = len(y)
    settings = SolverSettings(mip_gap=1e-4, threads=args.threads, solver_options=options)
    return TreeProblem.from_user(X, Phi, y[:, None], np.full(n, 1 / n), np.ones(1), 2,
                                 pen["split_penalty"], pen["coef_penalty"], (-100, 100),
                                 (-1000, 1000), deadline=Deadline(time_limit), settings=settings)


def fit_ours(X, y, pen, options, args):
    start = time.perf_counter()
    problem = paper_problem(X, y, pen, args, options, args.time_limit)
    _, report = milp.solve(problem, start=None)  # cold
    variables, constraints, binary = report.model_size
    return dict(solve_s=report.stats["solver_seconds"], total_s=time.perf_counter() - start,
                optimal=report.is_optimal, bound=problem.scaling.objective_to_user(report.bound),
                objective=problem.scaling.objective_to_user(report.objective),
                variables=variables, constraints=constraints, binary=binary)


def true_objective(root, X, Phi, y, pen, bounds):
    """Polish the literal model's partition and evaluate the paper's objective."""
    w = np.full(len(y), 1 / len(y))
    lp = LeafProblem(Phi, y[:, None], w, np.ones(1), bounds, pen["coef_penalty"], (-1000, 1000))
    for leaf in leaves_of(root):
        leaf.cost, leaf.coef = lp.solve(leaf.samples)
    tree = SymbolicTree(root, 1, Phi.shape[1])
    return tree.objective(X, Phi, y[:, None], w, pen["split_penalty"], pen["coef_penalty"],
                          np.ones(1))[0]


def fit_literal(X, Phi, y, pen, options, args):
    start = time.perf_counter()
    model = build_paper_milp(X, Phi, y, 2, coef_bounds=(-100, 100),
                             prediction_bounds=(-1000, 1000), **pen)
    arrays = ArrayModel(model)
    # The literal model's M = 1000 needs HiGHS's default integrality tolerance
    # to be solved as the paper states it.
    session = HighsSession(arrays, 1e-4, args.threads,
                           {"mip_feasibility_tolerance": 1e-6, **options}, False)
    run = session.solve(args.time_limit)
    root = literal_tree(model, arrays.values(run.x), X, 2)
    variables, constraints, binary = arrays.size()
    return dict(solve_s=run.seconds, total_s=time.perf_counter() - start, optimal=run.optimal,
                bound=None if run.bound is None else run.bound + arrays.offset,
                objective=true_objective(root, X, Phi, y, pen, (-100, 100)),
                variables=variables, constraints=constraints, binary=binary)


_OLD_FIT = """
import json, sys, time, warnings
sys.path.insert(0, sys.argv[1]); sys.path.insert(1, sys.argv[1] + "/benchmarks")
warnings.simplefilter("ignore")
from milp_fit import paper_data
from sktree_symbolic import SymbolicTreeRegressor
X, y = paper_data()
pen = json.loads(sys.argv[2])
start = time.perf_counter()
est = SymbolicTreeRegressor(max_depth=2, basis="paper", coef_bound=100,
                            prediction_bounds=(-1000, 1000), **pen).fit(X, y)
print(json.dumps(dict(solve_s=est.solve_time_, total_s=time.perf_counter() - start,
                      optimal=bool(est.is_optimal_), bound=est.objective_bound_,
                      objective=est.objective_, variables=est.n_variables_,
                      constraints=est.n_constraints_, binary=est.n_binary_)))
"""


_OLD_SUITE_FIT = """
import json, sys, time, warnings
sys.path.insert(0, sys.argv[1]); sys.path.insert(1, sys.argv[1] + "/benchmarks")
warnings.simplefilter("ignore")
from scaling import make_law
from sktree_symbolic import SymbolicTreeRegressor
n, p, n_out, depth = json.loads(sys.argv[2])
X, Y = make_law(n, p, n_out, seed=1)
# HiGHS's own time limit: the estimator's time_limit would seed the MILP
est = SymbolicTreeRegressor(max_depth=depth, basis="polynomial", split_penalty=1e-3,
                            coef_penalty=1e-4, method="milp",
                            solver_options={"time_limit": 60.0}).fit(X, Y)
print(json.dumps(dict(solve_s=est.solve_time_, optimal=bool(est.is_optimal_),
                      gap=est.mip_gap_, objective=est.objective_)))
"""


def _run_old(code, arg, args):
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    out = subprocess.run([sys.executable, "-c", code, os.path.abspath(args.old_src), arg],
                         capture_output=True, text=True, check=True,
                         cwd=os.path.abspath(args.old_src), env=env)
    return json.loads(out.stdout.strip().splitlines()[-1])


def fit_old(pen, args):
    """The package of ``--old-src`` on the same problem, cold (no time_limit: no seed)."""
    return _run_old(_OLD_FIT, json.dumps(pen), args)


SUITE = [(60, 2, 1, 2), (40, 1, 2, 2), (40, 2, 2, 2), (30, 1, 1, 3), (50, 3, 1, 2)]


def run_suite(args):
    from _common import make_law

    rows = []
    print("| samples | features | outputs | depth | HiGHS settings | solve (s) | optimal "
          "| gap | objective |")
    print("|---|---|---|---|---|---|---|---|---|")
    for n, p, n_out, depth in SUITE:
        X, Y = make_law(n, p, n_out, seed=1)
        Phi = make_basis("polynomial").fit(X).transform(X)
        w = np.full(n, 1 / n)
        Y = Y.reshape(n, -1)
        ow = 1.0 / np.array([w @ np.abs(Y[:, o] - np.median(Y[:, o])) for o in range(Y.shape[1])])
        ow = np.ones(1) if Y.shape[1] == 1 else ow  # the estimator's default output weights
        for settings, options in (("package", None), ("HiGHS's own", HIGHS_OWN)):
            problem = TreeProblem.from_user(
                X, Phi, Y, w, ow, depth, 1e-3, 1e-4, (-100, 100), None, deadline=Deadline(60),
                settings=SolverSettings(threads=args.threads, solver_options=options))
            _, report = milp.solve(problem, start=None)  # cold
            row = dict(n=n, p=p, outputs=n_out, depth=depth, settings=settings,
                       solve_s=report.solve_time, optimal=report.is_optimal,
                       gap=report.stats["gap"],
                       objective=problem.scaling.objective_to_user(report.objective))
            rows.append(row)
            print(f"| {n} | {p} | {n_out} | {depth} | {settings} | {row['solve_s']:.2f} | "
                  f"{row['optimal']} | {row['gap']:.2g} | {row['objective']:.7f} |", flush=True)
        if args.old_src:  # the older package, cold too, with its own (package) settings
            old = _run_old(_OLD_SUITE_FIT, json.dumps([n, p, n_out, depth]), args)
            rows.append(dict(n=n, p=p, outputs=n_out, depth=depth, settings="package (then)",
                             **old))
            print(f"| {n} | {p} | {n_out} | {depth} | package, {args.old_src} | "
                  f"{old['solve_s']:.2f} | {old['optimal']} | {old['gap']:.2g} | "
                  f"{old['objective']:.7f} |", flush=True)
    for settings in ("package", "HiGHS's own", "package (then)"):
        if not any(r["settings"] == settings for r in rows):
            continue
        total = sum(r["solve_s"] for r in rows if r["settings"] == settings)
        print(f"total solve time, {settings} settings: {total:.1f} s")
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--setting", choices=sorted(SETTINGS), default="paper-reproduction")
    parser.add_argument("--time-limit", type=float, default=300.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, default=None,
                        help="HiGHS threads (default: HiGHS chooses, all cores)")
    parser.add_argument("--out", default="milp_fit.json")
    parser.add_argument("--old-src", default=None,
                        help="also time the package unpacked in this directory (same run)")
    parser.add_argument("--suite", action="store_true",
                        help="the synthetic problems instead of the paper's")
    args = parser.parse_args(argv)
    if args.suite:
        info = machine_info(threads=args.threads, time_utc=time.strftime("%H:%M", time.gmtime()))
        print(f"suite; HiGHS, {info['cpu']}, {info['cores']} cores, threads="
              f"{args.threads or 'HiGHS default'}, load average {info['load_average']}")
        rows = run_suite(args)
        with open(args.out, "w") as fh:
            json.dump({"suite": rows, "machine": info}, fh, indent=2)
        return
    pen = SETTINGS[args.setting]
    X, y = cstr_grid_labels(50)
    Phi = make_basis("paper").fit(X).transform(X)
    fit_ours(X, y, pen, None, args)  # warms up imports and HiGHS
    variants = [
        ("sktree-symbolic", "package", lambda o: fit_ours(X, y, pen, o, args), None),
        ("sktree-symbolic", "HiGHS's own", lambda o: fit_ours(X, y, pen, o, args), HIGHS_OWN),
        ("paper literal (M=1000, unscaled)", "package",
         lambda o: fit_literal(X, Phi, y, pen, o or {}, args), None),
        ("paper literal (M=1000, unscaled)", "HiGHS's own",
         lambda o: fit_literal(X, Phi, y, pen, o or {}, args), HIGHS_OWN),
    ]
    if args.old_src:
        variants.append((f"sktree-symbolic at {args.old_src}", "package (then)",
                         lambda o: fit_old(pen, args), None))
    runs = {i: [] for i in range(len(variants))}
    for _ in range(args.repeats):  # interleaved, so load drifts hit every variant alike
        for i, (_, _, run, options) in enumerate(variants):
            runs[i].append(run(options))
    rows = []
    for i, (name, settings, _, _) in enumerate(variants):
        times = [r["solve_s"] for r in runs[i]]
        totals = [r["total_s"] for r in runs[i]]
        last = runs[i][-1]
        rows.append(dict(formulation=name, settings=settings, solve_s=statistics.median(times),
                         solve_s_all=times, total_s=statistics.median(totals),
                         optimal=all(r["optimal"] for r in runs[i]),
                         **{k: last[k] for k in ("bound", "objective", "variables",
                                                 "constraints", "binary")}))
    ratio = rows[2]["solve_s"] / rows[0]["solve_s"]
    info = machine_info(threads=args.threads, repeats=args.repeats,
                        time_utc=time.strftime("%H:%M", time.gmtime()))
    print(f"setting: {args.setting} {pen}; HiGHS, {info['cpu']}, {info['cores']} cores, "
          f"threads={args.threads or 'HiGHS default'}, load average {info['load_average']}")
    print("| formulation (cold) | HiGHS settings | solve (s), median | runs (s) | total (s), "
          "median | optimal | objective of its tree | variables | constraints | binary |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        runs_s = ", ".join(f"{t:.2f}" for t in r["solve_s_all"])
        print(f"| {r['formulation']} | {r['settings']} | {r['solve_s']:.2f} | {runs_s} | "
              f"{r['total_s']:.2f} | {r['optimal']} | {r['objective']:.7f} | "
              f"{r['variables']} | {r['constraints']} | {r['binary']} |")
    print(f"| paper (Gurobi, as reported) | - | {PAPER['time_s']:.2f} | - | - | True | - | "
          f"{PAPER['variables']} | {PAPER['constraints']} | {PAPER['binary']} |")
    print(f"literal / ours solve-time ratio, package settings (same run): {ratio:.2f}")
    print(f"literal / ours solve-time ratio, HiGHS's own settings (same run): "
          f"{rows[3]['solve_s'] / rows[1]['solve_s']:.2f}")
    if args.old_src:
        old = rows[4]
        print(f"ours now / {args.old_src} solve-time ratio, package settings (same run): "
              f"{rows[0]['solve_s'] / old['solve_s']:.2f} (total: "
              f"{rows[0]['total_s'] / old['total_s']:.2f})")
    with open(args.out, "w") as fh:
        json.dump({"setting": args.setting, "machine": info, "rows": rows,
                   "ratio_literal_over_ours": ratio}, fh, indent=2)


if __name__ == "__main__":
    main()
