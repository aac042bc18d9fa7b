"""Reproduce the paper's case study: baselines, test error, closed loop, table and figures.

The isothermal reactor of Mitrai, "Discovering interpretable piecewise
nonlinear model predictive control laws via symbolic decision trees": MPC
labels of 50 states on the even grid linspace(0.1, 0.9, 50), a symbolic tree
of depth 2 in the paper's 19-function basis, and the baselines

- the paper's sparse regression (one leaf, same basis, MAE alone),
- scikit-learn's ``DecisionTreeRegressor(max_depth=2)`` (CART),
- linear-tree's ``LinearTreeRegressor(LinearRegression(), max_depth=2)``,
- gplearn's ``SymbolicRegressor`` (global symbolic regression; not in the paper).

Every model is scored on a test set of MPC labels (``--n-test`` states drawn
uniformly in [0.1, 0.9] with ``--seed``; the paper gives neither) and run in
closed loop on the true plant from x0 = 0.75 with 0.1 min sampling, next to
the MPC itself.

    python benchmarks/reproduce_paper.py [--out DIR] [--setting paper-reproduction|as-printed]
                                         [--split-penalty L] [--coef-penalty L] [--method M] [--quick]

Writes ``DIR/results.json``, ``DIR/results.md`` (our numbers beside the
paper's), ``DIR/table1.md`` (coefficients per leaf) and the figures
``DIR/fig2_tree.png``, ``fig3_prediction.png``, ``fig4_abs_error.png``,
``fig5_closed_loop.png``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
from _common import SETTINGS, machine_info, timed
from _common import fmt as _fmt
from sklearn.base import clone

# numbers reported in the paper
PAPER = {
    "mae": {"symbolic_tree": 0.0621, "sparse_regression": 1.2734, "cart": 1.8727, "linear_tree": 0.4221},
    # "the integral absolute error increases by 89% for the linear decision trees, 32% for
    # the sparse regression model, and only 1.9% for the proposed approach"
    "iae_change_pct": {"symbolic_tree": 1.9, "linear_tree": 89.0, "sparse_regression": 32.0},
    "cpu_per_action_s": {
        "mpc": 6.3e-2,
        "symbolic_tree": 2.27e-5,
        "linear_tree": 7.38e-5,
        "sparse_regression": 1.58e-5,
    },
    "solve_time_s": 3.4,
    "objective": 3.2e-4,
}

LABELS = {
    "mpc": "MPC",
    "symbolic_tree": "Symbolic tree (depth 2)",
    "sparse_regression": "Sparse regression",
    "cart": "CART tree (depth 2)",
    "linear_tree": "Linear tree (depth 2)",
    "gplearn": "gplearn SymbolicRegressor",
}


def _method(requested):
    from sktree_symbolic import SymbolicTreeRegressor

    allowed = SymbolicTreeRegressor._parameter_constraints["method"]
    ok = any(getattr(c, "options", None) and requested in c.options for c in allowed)
    return requested if ok else "milp"


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default="benchmarks/results", help="output folder (default: %(default)s)")
    p.add_argument("--setting", choices=sorted(SETTINGS), default="paper-reproduction")
    p.add_argument("--split-penalty", type=float, default=None, help="overrides the setting's lambda_c")
    p.add_argument("--coef-penalty", type=float, default=None, help="overrides the setting's lambda_m")
    p.add_argument("--method", default="exact",
                   help='solver of the symbolic tree; falls back to "milp" if not available (default: exact)')
    p.add_argument("--n-train", type=int, default=50, help="grid states for training (default: 50)")
    p.add_argument("--n-test", type=int, default=1000, help="uniform test states (default: 1000)")
    p.add_argument("--seed", type=int, default=0, help="seed of the test states (default: 0)")
    p.add_argument("--t-final", type=float, default=10.0, help="closed-loop length, min (default: 10)")
    p.add_argument("--time-limit", type=float, default=600.0, help="solver time limit, s (default: 600)")
    p.add_argument("--quick", action="store_true",
                   help="tiny sizes for a smoke test (12 train, 30 test states, 1 min closed loop)")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    args = p.parse_args(argv)
    if args.quick:
        args.n_train, args.n_test, args.t_final = 12, 30, 1.0
    return args


def build_models(args, penalties):
    from sklearn.linear_model import LinearRegression
    from sklearn.tree import DecisionTreeRegressor

    from sktree_symbolic import SymbolicTreeRegressor
    from sktree_symbolic.baselines import LinearTreeRegressor, sparse_regression, symbolic_regressor

    method = _method(args.method)
    models = {
        "symbolic_tree": SymbolicTreeRegressor(
            max_depth=2, basis="paper", coef_bound=100, prediction_bounds=(-1000, 1000),
            method=method, time_limit=args.time_limit, **penalties,
        ),
        "sparse_regression": sparse_regression(method=method, time_limit=args.time_limit),
        "cart": DecisionTreeRegressor(max_depth=2, random_state=0),
        "linear_tree": LinearTreeRegressor(LinearRegression(), max_depth=2),
        "gplearn": symbolic_regressor(
            population_size=300 if args.quick else 2000, generations=3 if args.quick else 20
        ),
    }
    return models, method


def leaf_table(model):
    """Table 1: the coefficients of every leaf (rows: basis functions)."""
    tree = model.tree_
    leaves = [i for i in range(tree.node_count) if tree.children_left[i] < 0]
    names = list(model.basis_names_)
    coef = np.asarray(tree.coef)
    coef = coef.reshape(coef.shape[0], -1) if coef.ndim == 2 else coef[:, 0, :]
    rows = [{"basis": n, **{f"leaf_{j}": float(coef[j, k]) for j in leaves}} for k, n in enumerate(names)]
    return leaves, rows


def leaf_intervals(model):
    """Intervals of x covered by each leaf (one feature), from the thresholds."""
    tree = model.tree_
    out = {}

    def walk(i, lo, hi):
        if tree.children_left[i] < 0:
            out[int(i)] = (lo, hi)
            return
        b = float(tree.threshold[i])
        walk(tree.children_left[i], lo, min(hi, b))
        walk(tree.children_right[i], max(lo, b), hi)

    walk(0, -np.inf, np.inf)
    return out


def law_range(model, bounds, input_bounds):
    """Certified range of the law over the state box, per leaf and overall, against the input bounds."""
    ranges = model.output_range(bounds)
    leaves = [{"leaf": int(r.leaf), "interval": [float(r.box[0, 0]), float(r.box[0, 1])],
               "lower": float(r.outputs[0].lower), "upper": float(r.outputs[0].upper),
               "min_value": float(r.outputs[0].min_value), "argmin": float(r.outputs[0].argmin[0]),
               "max_value": float(r.outputs[0].max_value), "argmax": float(r.outputs[0].argmax[0]),
               "tol": float(r.outputs[0].tol)} for r in ranges]
    low = min(leaves, key=lambda e: e["lower"])
    high = max(leaves, key=lambda e: e["upper"])
    lo_u, hi_u = input_bounds
    return {"bounds": [list(map(float, b)) for b in bounds], "input_bounds": [lo_u, hi_u], "leaves": leaves,
            "lower": low["lower"], "argmin": low["argmin"], "min_value": low["min_value"],
            "upper": high["upper"], "argmax": high["argmax"], "max_value": high["max_value"],
            "within_input_bounds": bool(low["lower"] >= lo_u and high["upper"] <= hi_u)}


def _size(est):
    def num(v):
        return None if v is None else int(v)

    return dict(n_variables=num(est.n_variables_), n_constraints=num(est.n_constraints_),
                n_binary=num(est.n_binary_))


def run(args):
    from sktree_symbolic.mpc import (
        generate_dataset,
        grid_states,
        isothermal_cstr,
        simulate_closed_loop,
        uniform_states,
    )

    penalties = dict(SETTINGS[args.setting])
    if args.split_penalty is not None:
        penalties["split_penalty"] = args.split_penalty
    if args.coef_penalty is not None:
        penalties["coef_penalty"] = args.coef_penalty

    case = isothermal_cstr()
    t0 = time.perf_counter()
    train = generate_dataset(case.controller, grid_states(case.state_bounds, args.n_train), progress=False)
    test = generate_dataset(
        case.controller, uniform_states(case.state_bounds, args.n_test, random_state=args.seed),
        progress=False
    )
    data_time = time.perf_counter() - t0
    Xtr, ytr = train.X, train.U[:, 0]
    Xte, yte = test.X, test.U[:, 0]

    models, method = build_models(args, penalties)
    results = {}
    for name, est in models.items():
        _, fit_time, _ = timed(est.fit, Xtr, ytr)
        pred_te = np.asarray(est.predict(Xte), dtype=float).ravel()
        pred_tr = np.asarray(est.predict(Xtr), dtype=float).ravel()
        r = {
            "label": LABELS[name],
            "fit_time_s": fit_time,
            "train_mae": float(np.mean(np.abs(pred_tr - ytr))),
            "test_mae": float(np.mean(np.abs(pred_te - yte))),
            "test_max_abs_error": float(np.max(np.abs(pred_te - yte))),
        }
        if name in ("symbolic_tree", "sparse_regression"):
            r.update(
                objective=float(est.objective_), objective_bound=float(est.objective_bound_),
                mip_gap=float(est.mip_gap_), is_optimal=bool(est.is_optimal_),
                solve_time_s=float(est.solve_time_), sum_abs_coef=float(np.abs(est.tree_.coef).sum()),
                method=str(getattr(est, "method_", est.method)), **_size(est),
            )
        if name == "symbolic_tree" and r["method"] != "milp":
            # the MILP's size, time and gap on the same problem, for the paper's comparison
            milp_est = clone(est).set_params(method="milp")
            _, milp_fit, _ = timed(milp_est.fit, Xtr, ytr)
            r["milp"] = dict(
                fit_time_s=milp_fit, solve_time_s=float(milp_est.solve_time_),
                objective=float(milp_est.objective_), objective_bound=float(milp_est.objective_bound_),
                mip_gap=float(milp_est.mip_gap_), is_optimal=bool(milp_est.is_optimal_), **_size(milp_est),
                test_mae=float(np.mean(np.abs(milp_est.predict(Xte) - yte))),
            )
        if name == "symbolic_tree":
            tree = est.tree_
            r["thresholds"] = sorted(
                float(tree.threshold[i]) for i in range(tree.node_count) if tree.children_left[i] >= 0
            )
            r["n_leaves"] = int(sum(1 for i in range(tree.node_count) if tree.children_left[i] < 0))
            r["export_text"] = est.export_text()
        if name == "gplearn":
            r["program"] = str(est._program)
        results[name] = r

    # closed loop: the MPC, then every model through its `.predict`
    closed = {}
    sims = {}
    policies = {"mpc": case.controller, **models}
    for name, pol in policies.items():
        sim = simulate_closed_loop(case.system, pol, case.x0, dt=0.1, t_final=args.t_final)
        sims[name] = sim
        closed[name] = {
            "iae": float(sim.iae),
            "mean_time_per_action_s": float(np.mean(sim.action_time)),
            "x_final": float(sim.x[-1, 0]),
        }
    # the symbolic tree and the sparse regression also as generated Python code
    # (no input validation per call), the way a controller would run them
    for name in ("symbolic_tree", "sparse_regression"):
        sim = simulate_closed_loop(case.system, models[name].as_policy("python"), case.x0, dt=0.1,
                                   t_final=args.t_final)
        closed[name]["mean_time_per_action_generated_python_s"] = float(np.mean(sim.action_time))
        closed[name]["iae_generated_python"] = float(sim.iae)
    iae_mpc = closed["mpc"]["iae"]
    for name in closed:
        closed[name]["iae_change_pct"] = 100.0 * (closed[name]["iae"] - iae_mpc) / iae_mpc

    st = results["symbolic_tree"]["test_mae"]
    ratios = {k: results[k]["test_mae"] / st for k in ("linear_tree", "sparse_regression", "cart", "gplearn")}
    goals = {
        "linear_tree_ratio_ge_5": ratios["linear_tree"] >= 5,
        "sparse_ratio_ge_15": ratios["sparse_regression"] >= 15,
        "cart_ratio_ge_15": ratios["cart"] >= 15,
        "symbolic_iae_within_3pct": abs(closed["symbolic_tree"]["iae_change_pct"]) <= 3,
    }
    out = {
        "setting": args.setting,
        "penalties": penalties,
        "method": method,
        "quick": bool(args.quick),
        "data": {
            "train": f"grid linspace(0.1, 0.9, {args.n_train})",
            "n_train": int(Xtr.shape[0]),
            "test": f"uniform in [0.1, 0.9], n={args.n_test}, seed={args.seed}",
            "n_test": int(Xte.shape[0]),
            "seed": args.seed,
            "n_failed": int(train.n_failed + test.n_failed),
            "time_s": data_time,
        },
        "closed_loop_setup": {"x0": float(case.x0[0]), "dt_min": 0.1, "t_final_min": args.t_final,
                              "setpoint": float(case.setpoint[0])},
        "models": results,
        "closed_loop": closed,
        "mae_ratio_to_symbolic_tree": ratios,
        "goals": goals,
        "paper": PAPER,
        "machine": machine_info(),
        "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "command": "python benchmarks/reproduce_paper.py " + " ".join(sys.argv[1:]),
    }
    leaves, rows = leaf_table(models["symbolic_tree"])
    out["table1"] = {"leaves": leaves, "rows": rows}
    out["law_range"] = law_range(models["symbolic_tree"], case.state_bounds.tolist(),
                                 [float(v) for v in case.system.input_bounds[0]])
    return out, models, sims, (Xtr, ytr, Xte, yte)


def fmt(v, spec=".4g"):
    return _fmt(v, spec, none="–")


def markdown(out):
    m, c, p = out["models"], out["closed_loop"], out["paper"]
    st = m["symbolic_tree"]
    lines = [
        f"# Reproduction of the paper's case study ({out['setting']})",
        "",
        f"Command: `{out['command'].strip()}`  ",
        f"Date: {out['date']}; machine: {out['machine']['cores']} CPUs, {out['machine']['platform']}, "
        f"Python {out['machine']['python']}  ",
        f"Training: {out['data']['train']} ({out['data']['n_train']} MPC labels); "
        f"test: {out['data']['test']} ({out['data']['n_test']} labels).  ",
        f"Symbolic tree: penalties split = {out['penalties']['split_penalty']:g}, "
        f"coef = {out['penalties']['coef_penalty']:g} (on the mean error), "
        f"solver method `{out['method']}`.  ",
        f"Closed loop: x0 = {out['closed_loop_setup']['x0']}, dt = 0.1 min, "
        f"{out['closed_loop_setup']['t_final_min']:g} min.",
        "",
        "| Model | test MAE (paper) | test MAE (ours) | IAE change vs MPC (paper) | IAE change (ours) "
        "| time per action (paper) | time per action (ours, `.predict`) |",
        "|---|---|---|---|---|---|---|",
    ]
    for name in ("mpc", "symbolic_tree", "sparse_regression", "cart", "linear_tree", "gplearn"):
        ours_mae = "–" if name == "mpc" else fmt(m[name]["test_mae"])
        paper_iae = p["iae_change_pct"].get(name)
        lines.append(
            f"| {LABELS[name]} | {fmt(p['mae'].get(name))} | {ours_mae} | "
            f"{'–' if paper_iae is None else f'{paper_iae:+.3g}%'} | "
            f"{'0 (reference)' if name == 'mpc' else format(c[name]['iae_change_pct'], '+.3g') + '%'} | "
            f"{fmt(p['cpu_per_action_s'].get(name), '.3g')} s | {c[name]['mean_time_per_action_s']:.3g} s |"
        )
    lines += [
        "",
        f"MPC IAE (sum of |x_k - x_sp| over the samples after the start): {c['mpc']['iae']:.5g}; "
        f"symbolic tree {c['symbolic_tree']['iae']:.5g}.  ",
        "Time per action as generated Python code (`as_policy('python')`): symbolic tree "
        f"{c['symbolic_tree']['mean_time_per_action_generated_python_s']:.3g} s, sparse regression "
        f"{c['sparse_regression']['mean_time_per_action_generated_python_s']:.3g} s. "
        "All times are wall-clock `perf_counter` per call, one process.",
        "",
        "## Symbolic tree solve",
        "",
        "| | paper | ours |",
        "|---|---|---|",
        f"| method | Gurobi MILP | `{st['method']}` |",
        f"| time to solve | {p['solve_time_s']} s | {st['solve_time_s']:.3g} s "
        f"(fit {st['fit_time_s']:.3g} s) |",
        f"| objective | {p['objective']:g} | {st['objective']:.7g} (bound {st['objective_bound']:.7g}) |",
        f"| gap / optimal | – | {st['mip_gap']:.2g} / {fmt(st['is_optimal'])} |",
        f"| variables / constraints / binary | 1615 / 3662 / 363 | {st['n_variables']} / "
        f"{st['n_constraints']} / {st['n_binary']} |",
    ]
    if "milp" in st:
        mi = st["milp"]
        lines += [
            f"| our MILP (HiGHS) on the same problem: time | {p['solve_time_s']} s | "
            f"{mi['solve_time_s']:.3g} s "
            f"(fit {mi['fit_time_s']:.3g} s) |",
            f"| our MILP: objective / bound / gap | – | {mi['objective']:.7g} / "
            f"{mi['objective_bound']:.7g} / "
            f"{mi['mip_gap']:.2g} |",
            f"| our MILP: variables / constraints / binary | 1615 / 3662 / 363 | {mi['n_variables']} / "
            f"{mi['n_constraints']} / {mi['n_binary']} |",
        ]
    lines += [
        "| thresholds | 0.64, 0.56, 0.69 (Fig. 2; the text says 0.62, 0.48, 0.69) | "
        f"{', '.join(f'{b:.4g}' for b in st['thresholds'])} |",
        f"| sum of abs coefficients | – | {st['sum_abs_coef']:.5g} |",
        "",
        "## Test MAE ratios (baseline / symbolic tree)",
        "",
        "| Baseline | paper | ours | goal |",
        "|---|---|---|---|",
    ]
    pr = {k: p["mae"][k] / p["mae"]["symbolic_tree"] for k in ("linear_tree", "sparse_regression", "cart")}
    r, g = out["mae_ratio_to_symbolic_tree"], out["goals"]
    lines += [
        f"| Linear tree | {pr['linear_tree']:.3g} | {r['linear_tree']:.3g} | "
        f">= 5: {fmt(g['linear_tree_ratio_ge_5'])} |",
        f"| Sparse regression | {pr['sparse_regression']:.3g} | {r['sparse_regression']:.3g} | "
        f">= 15: {fmt(g['sparse_ratio_ge_15'])} |",
        f"| CART | {pr['cart']:.3g} | {r['cart']:.3g} | >= 15: {fmt(g['cart_ratio_ge_15'])} |",
        f"| gplearn | – | {r['gplearn']:.3g} | – |",
        "",
        f"Symbolic tree IAE within 3% of the MPC's: {fmt(g['symbolic_iae_within_3pct'])}.",
        "",
        "The paper's reported objective 3.2e-4 cannot be reached with its printed penalties: three splits "
        "alone cost 3 x 1e-2 = 0.03 at lambda_c = 1e-2.",
        "",
        f"gplearn program: `{m['gplearn']['program']}`",
        "",
    ]
    rg = out["law_range"]
    lo_u, hi_u = rg["input_bounds"]
    lines += [
        f"## Range of the symbolic tree over x in [{rg['bounds'][0][0]:g}, {rg['bounds'][0][1]:g}]",
        "",
        "Certified by `model.output_range` (interval branch and bound; the law never leaves "
        "[lower, upper] in the box, and the extremes are attained within `tol` at the states given), "
        f"against the input bounds F in [{lo_u:g}, {hi_u:g}] L/min:",
        "",
        "| leaf | x interval | lower (certified) | min, attained at x | upper (certified) | "
        "max, attained at x | tol |",
        "|---|---|---|---|---|---|---|",
    ]
    for e in rg["leaves"]:
        lines.append(
            f"| {e['leaf']} | [{e['interval'][0]:.4g}, {e['interval'][1]:.4g}] | {e['lower']:.6g} | "
            f"{e['min_value']:.6g} at {e['argmin']:.6g} | {e['upper']:.6g} | "
            f"{e['max_value']:.6g} at {e['argmax']:.6g} | {e['tol']:.1g} |"
        )
    inside = "inside" if rg["within_input_bounds"] else "**not** inside"
    lines += [
        "",
        f"The law ranges over [{rg['lower']:.6g}, {rg['upper']:.6g}] L/min (minimum {rg['min_value']:.6g} at "
        f"x = {rg['argmin']:.6g}, maximum {rg['max_value']:.6g} at x = {rg['argmax']:.6g}): {inside} the "
        f"input bounds [{lo_u:g}, {hi_u:g}]; the closed loop clips it to them.",
        "",
    ]
    return "\n".join(lines)


def table1_markdown(out):
    leaves, rows = out["table1"]["leaves"], out["table1"]["rows"]
    lines = ["# Table 1: coefficients of the symbolic tree's leaves", "",
             "| basis | " + " | ".join(f"leaf {j}" for j in leaves) + " |",
             "|---|" + "---|" * len(leaves)]
    for row in rows:
        lines.append(f"| `{row['basis']}` | " + " | ".join(f"{row[f'leaf_{j}']:.4g}" for j in leaves) + " |")
    return "\n".join(lines) + "\n"


def figures(out, models, sims, data, folder):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sktree_symbolic.plotting import plot_partition, plot_tree

    Xtr, ytr, Xte, yte = data
    tree = models["symbolic_tree"]

    ax = plot_tree(tree)
    ax.figure.savefig(folder / "fig2_tree.png", dpi=130, bbox_inches="tight")
    plt.close(ax.figure)

    order = np.argsort(Xte[:, 0])
    ax = plot_partition(tree, Xte[order], yte[order])
    ax.set_xlabel("x (state)")
    ax.set_ylabel("F (control action)")
    ax.set_title("Symbolic tree on the test set, leaf regions shaded")
    ax.figure.savefig(folder / "fig3_prediction.png", dpi=130, bbox_inches="tight")
    plt.close(ax.figure)

    fig, ax = plt.subplots(figsize=(7, 4))
    for name in ("symbolic_tree", "linear_tree", "sparse_regression", "cart", "gplearn"):
        err = np.abs(np.asarray(models[name].predict(Xte[order]), dtype=float).ravel() - yte[order])
        ax.semilogy(Xte[order, 0], np.maximum(err, 1e-8), label=LABELS[name], lw=1)
    ax.set_xlabel("x (state)")
    ax.set_ylabel("absolute test error |F - F_MPC|")
    ax.legend(fontsize=8)
    ax.set_title("Absolute test error per model")
    fig.savefig(folder / "fig4_abs_error.png", dpi=130, bbox_inches="tight")
    plt.close(fig)

    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for name, sim in sims.items():
        style = dict(lw=2, color="k") if name == "mpc" else dict(lw=1)
        ax1.plot(sim.t, sim.x[:, 0], label=LABELS[name], **style)
        ax2.step(sim.t[:-1], sim.u[:, 0], where="post", label=LABELS[name], **style)
    ax1.axhline(out["closed_loop_setup"]["setpoint"], ls=":", color="grey")
    ax1.set_ylabel("x")
    ax2.set_ylabel("F")
    ax2.set_xlabel("time (min)")
    ax1.legend(fontsize=8)
    ax1.set_title("Closed loop from x0 = 0.75")
    fig.savefig(folder / "fig5_closed_loop.png", dpi=130, bbox_inches="tight")
    plt.close(fig)


def main(argv=None):
    args = parse_args(argv)
    folder = Path(args.out)
    folder.mkdir(parents=True, exist_ok=True)
    out, models, sims, data = run(args)
    if not args.no_figures:
        figures(out, models, sims, data, folder)
    (folder / "results.json").write_text(json.dumps(out, indent=2) + "\n")
    (folder / "results.md").write_text(markdown(out))
    (folder / "table1.md").write_text(table1_markdown(out))
    print(markdown(out))
    print(table1_markdown(out))
    return out


if __name__ == "__main__":
    main()
