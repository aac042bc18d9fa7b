"""Time to a proven optimum on the paper's problem: our MILP vs the paper's literal one.

The paper's case study: 50 MPC labels of the isothermal reactor on an even
grid of states in [0.1, 0.9], depth 2, the 19 basis functions of Table 1. Both
formulations are solved with HiGHS in the same run; the paper reports 3.4 s
with Gurobi and a model of 3662 constraints, 1615 variables (363 binary).

    python benchmarks/milp_fit.py [--setting paper-reproduction|as-printed] [--out FILE]
"""

import argparse
import json
import platform
import time

import numpy as np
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


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--setting", choices=sorted(SETTINGS), default="paper-reproduction")
    parser.add_argument("--time-limit", type=float, default=300.0)
    parser.add_argument("--out", default="milp_fit.json")
    args = parser.parse_args(argv)
    pen = SETTINGS[args.setting]
    X, y = paper_data()
    rows = []

    start = time.perf_counter()
    est = SymbolicTreeRegressor(max_depth=2, basis="paper", coef_bound=100,
                                prediction_bounds=(-1000, 1000), time_limit=args.time_limit,
                                **pen).fit(X, y)
    rows.append(dict(formulation="sktree-symbolic", solve_s=est.solve_time_,
                     fit_s=time.perf_counter() - start, optimal=est.is_optimal_,
                     bound=est.objective_bound_, objective=est.objective_,
                     variables=est.n_variables_, constraints=est.n_constraints_,
                     binary=est.n_binary_))

    Phi = est.basis_.transform(X)
    start = time.perf_counter()
    model = build_paper_milp(X, Phi, y, 2, coef_bounds=(-100, 100),
                             prediction_bounds=(-1000, 1000), **pen)
    n_var, n_con, n_bin = milp.model_size(model)
    report = milp.solve_milp(model, "highs", time_limit=args.time_limit, mip_gap=1e-4,
                             solver_options={"random_seed": 0,
                                             "mip_feasibility_tolerance": 1e-6})
    rows.append(dict(formulation="paper literal (M=1000, unscaled)", solve_s=report.solve_time,
                     fit_s=time.perf_counter() - start, optimal=report.is_optimal,
                     bound=report.bound,
                     objective=true_objective(model, X, Phi, y, pen, (-100, 100)),
                     variables=n_var, constraints=n_con, binary=n_bin))
    rows.append(dict(formulation="paper (Gurobi, as reported)", solve_s=PAPER["time_s"],
                     fit_s=None, optimal=True, bound=None, objective=None,
                     variables=PAPER["variables"], constraints=PAPER["constraints"],
                     binary=PAPER["binary"]))

    ratio = rows[1]["solve_s"] / rows[0]["solve_s"]
    print(f"setting: {args.setting} {pen}; HiGHS, {platform.machine()}, "
          f"{__import__('os').cpu_count()} cores")
    print("| formulation | solve (s) | optimal | proven bound | objective of its tree "
          "| variables | constraints | binary |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        def f(v, spec):
            return "-" if v is None else format(v, spec)
        print(f"| {r['formulation']} | {f(r['solve_s'], '.2f')} | {r['optimal']} | "
              f"{f(r['bound'], '.7f')} | {f(r['objective'], '.7f')} | "
              f"{r['variables']} | {r['constraints']} | {r['binary']} |")
    print(f"literal / ours solve-time ratio (same run): {ratio:.2f}")
    with open(args.out, "w") as fh:
        json.dump({"setting": args.setting, "rows": rows, "ratio_literal_over_ours": ratio},
                  fh, indent=2)


if __name__ == "__main__":
    main()
