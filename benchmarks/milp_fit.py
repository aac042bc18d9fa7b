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

    python benchmarks/milp_fit.py [--setting paper-reproduction|as-printed]
        [--repeats 3] [--threads N] [--out FILE]
    python benchmarks/milp_fit.py --suite [--threads N] [--out FILE]

``--suite`` checks that the package's HiGHS settings are not tuned to the
paper's problem alone: our formulation with both settings on a few synthetic
control laws of ``benchmarks/scaling.py`` (1 to 3 features, 1 or 2 outputs,
depth 2 and 3, polynomial basis), one fit each, 60 s limit.
"""

import argparse
import json
import statistics
import time

import numpy as np
from _machine import machine_info
from paper_milp import build_paper_milp

from sktree_symbolic import SymbolicTreeRegressor
from sktree_symbolic._leaf import LeafProblem
from sktree_symbolic._tree import SymbolicTree, leaves_of
from sktree_symbolic.solvers import milp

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


def paper_data(n=50):
    from sktree_symbolic.mpc import generate_dataset, grid_states, isothermal_cstr

    case = isothermal_cstr()
    data = generate_dataset(case.controller, grid_states(case.state_bounds, n), progress=False)
    return data.X, data.U[:, 0]


def true_objective(model, X, Phi, y, pen, bounds):
    """Polish the literal model's partition and evaluate the paper's objective."""
    root = milp.extract_structure(model, X, 2)
    w = np.full(len(y), 1 / len(y))
    lp = LeafProblem(Phi, y[:, None], w, np.ones(1), bounds, pen["coef_penalty"], (-1000, 1000))
    for leaf in leaves_of(root):
        leaf.cost, leaf.coef = lp.solve(leaf.samples)
    tree = SymbolicTree(root, 1, Phi.shape[1])
    return tree.objective(X, Phi, y[:, None], w, pen["split_penalty"], pen["coef_penalty"],
                          np.ones(1))[0]


def fit_ours(X, y, pen, options, args):
    start = time.perf_counter()
    est = SymbolicTreeRegressor(max_depth=2, basis="paper", coef_bound=100,
                                prediction_bounds=(-1000, 1000), time_limit=args.time_limit,
                                threads=args.threads, solver_options=options, **pen).fit(X, y)
    return dict(solve_s=est.solve_time_, fit_s=time.perf_counter() - start,
                optimal=est.is_optimal_, bound=est.objective_bound_, objective=est.objective_,
                variables=est.n_variables_, constraints=est.n_constraints_,
                binary=est.n_binary_), est


def fit_literal(X, Phi, y, pen, options, args):
    start = time.perf_counter()
    model = build_paper_milp(X, Phi, y, 2, coef_bounds=(-100, 100),
                             prediction_bounds=(-1000, 1000), **pen)
    n_var, n_con, n_bin = milp.model_size(model)
    # The literal model's M = 1000 needs HiGHS's default integrality tolerance
    # to be solved as the paper states it.
    report = milp.solve_milp(model, "highs", time_limit=args.time_limit, mip_gap=1e-4,
                             threads=args.threads,
                             solver_options={"mip_feasibility_tolerance": 1e-6, **options})
    return dict(solve_s=report.solve_time, fit_s=time.perf_counter() - start,
                optimal=report.is_optimal, bound=report.bound,
                objective=true_objective(model, X, Phi, y, pen, (-100, 100)),
                variables=n_var, constraints=n_con, binary=n_bin)


SUITE = [(60, 2, 1, 2), (40, 1, 2, 2), (40, 2, 2, 2), (30, 1, 1, 3), (50, 3, 1, 2)]


def run_suite(args):
    import warnings

    from scaling import make_law
    from sklearn.exceptions import ConvergenceWarning

    rows = []
    print("| samples | features | outputs | depth | HiGHS settings | solve (s) | optimal "
          "| gap | objective |")
    print("|---|---|---|---|---|---|---|---|---|")
    for n, p, n_out, depth in SUITE:
        X, Y = make_law(n, p, n_out, seed=1)
        for settings, options in (("package", None), ("HiGHS's own", HIGHS_OWN)):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", ConvergenceWarning)
                est = SymbolicTreeRegressor(max_depth=depth, basis="polynomial",
                                            split_penalty=1e-3, coef_penalty=1e-4,
                                            time_limit=60, threads=args.threads,
                                            solver_options=options).fit(X, Y)
            row = dict(n=n, p=p, outputs=n_out, depth=depth, settings=settings,
                       solve_s=est.solve_time_, optimal=est.is_optimal_, gap=est.mip_gap_,
                       objective=est.objective_)
            rows.append(row)
            print(f"| {n} | {p} | {n_out} | {depth} | {settings} | {row['solve_s']:.2f} | "
                  f"{row['optimal']} | {row['gap']:.2g} | {row['objective']:.7f} |", flush=True)
    for settings in ("package", "HiGHS's own"):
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
    X, y = paper_data()
    variants = [
        ("sktree-symbolic", "package", lambda o: fit_ours(X, y, pen, o, args)[0], None),
        ("sktree-symbolic", "HiGHS's own", lambda o: fit_ours(X, y, pen, o, args)[0],
         HIGHS_OWN),
    ]
    Phi = fit_ours(X, y, pen, None, args)[1].basis_.transform(X)  # also warms up imports
    variants += [
        ("paper literal (M=1000, unscaled)", "package",
         lambda o: fit_literal(X, Phi, y, pen, o or {}, args), None),
        ("paper literal (M=1000, unscaled)", "HiGHS's own",
         lambda o: fit_literal(X, Phi, y, pen, o or {}, args), HIGHS_OWN),
    ]
    runs = {i: [] for i in range(len(variants))}
    for _ in range(args.repeats):  # interleaved, so load drifts hit every variant alike
        for i, (_, _, run, options) in enumerate(variants):
            runs[i].append(run(options))
    rows = []
    for i, (name, settings, _, _) in enumerate(variants):
        times = [r["solve_s"] for r in runs[i]]
        last = runs[i][-1]
        rows.append(dict(formulation=name, settings=settings, solve_s=statistics.median(times),
                         solve_s_all=times, optimal=all(r["optimal"] for r in runs[i]),
                         **{k: last[k] for k in ("bound", "objective", "variables",
                                                 "constraints", "binary")}))
    ratio = rows[2]["solve_s"] / rows[0]["solve_s"]
    info = machine_info(threads=args.threads, repeats=args.repeats,
                        time_utc=time.strftime("%H:%M", time.gmtime()))
    print(f"setting: {args.setting} {pen}; HiGHS, {info['cpu']}, {info['cores']} cores, "
          f"threads={args.threads or 'HiGHS default'}, load average {info['load_average']}")
    print("| formulation | HiGHS settings | solve (s), median | runs (s) | optimal "
          "| objective of its tree | variables | constraints | binary |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        runs_s = ", ".join(f"{t:.2f}" for t in r["solve_s_all"])
        print(f"| {r['formulation']} | {r['settings']} | {r['solve_s']:.2f} | {runs_s} | "
              f"{r['optimal']} | {r['objective']:.7f} | {r['variables']} | "
              f"{r['constraints']} | {r['binary']} |")
    print(f"| paper (Gurobi, as reported) | - | {PAPER['time_s']:.2f} | - | True | - | "
          f"{PAPER['variables']} | {PAPER['constraints']} | {PAPER['binary']} |")
    print(f"literal / ours solve-time ratio, package settings (same run): {ratio:.2f}")
    print(f"literal / ours solve-time ratio, HiGHS's own settings (same run): "
          f"{rows[3]['solve_s'] / rows[1]['solve_s']:.2f}")
    with open(args.out, "w") as fh:
        json.dump({"setting": args.setting, "machine": info, "rows": rows,
                   "ratio_literal_over_ours": ratio}, fh, indent=2)


if __name__ == "__main__":
    main()
