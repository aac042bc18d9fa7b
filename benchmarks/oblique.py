"""Axis-aligned against oblique splits: test MAE, leaves, fit time and proven gap.

    python benchmarks/oblique.py [--quick] [--out benchmarks/results/oblique.json]
                                 [--page docs/oblique.md]

Problems (affine leaves, ``basis="linear"``, ``coef_penalty=1e-4``):

* ``sat2``: ``u = clip(-1.2 x1 - 0.8 x2, -1, 1)`` on ``[-2, 2]^2`` (a saturated
  linear law: exactly representable by a depth-2 oblique tree);
* ``sat3``: ``u = clip(-0.9 x1 - 0.6 x2 + 0.4 x3, -1, 1)`` on ``[-2, 2]^3``;
* ``nl2``: ``u = clip(-x1 - 0.7 x2 - 0.3 x1^2, -1, 1)`` (curved saturation edges);
* ``nl3``: ``u = clip(-x1 - 0.5 x2 + 0.3 x3 - 0.2 x1 x3, -1, 1)``;
* ``double_integrator``: the MPC labels that ``benchmarks/case_studies.py``
  caches (``benchmarks/results/case_studies/double_integrator_labels.npz``),
  when that file exists, split 80/20 at random (seed 0).

``--closed-loop`` instead runs the double integrator's laws in closed loop
(greedy fits on the same labels, axis at depths 2-4, oblique at 2-3, every
action clipped to the input bounds, from ``--n-eval`` seeded initial states
where the MPC is feasible; the initial states and the loss are those of
``benchmarks/case_studies.py``) and writes ``oblique_closed_loop.json``.

For each problem and depth 1 to 4 the greedy fit with each split type
(training samples: 400 uniform states, test: 2000), and the MILP with each
split type at depths 1 and 2 on a 60-sample subset (its proven gap; the
same test set), under a time limit (``--milp-time``, default 60 s).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import machine_info  # noqa: E402

from sktree_symbolic import SymbolicTreeRegressor  # noqa: E402

LAWS = {
    "sat2": (2, lambda X: np.clip(-1.2 * X[:, 0] - 0.8 * X[:, 1], -1, 1)),
    "sat3": (3, lambda X: np.clip(-0.9 * X[:, 0] - 0.6 * X[:, 1] + 0.4 * X[:, 2], -1, 1)),
    "nl2": (2, lambda X: np.clip(-X[:, 0] - 0.7 * X[:, 1] - 0.3 * X[:, 0] ** 2, -1, 1)),
    "nl3": (3, lambda X: np.clip(-X[:, 0] - 0.5 * X[:, 1] + 0.3 * X[:, 2]
                                 - 0.2 * X[:, 0] * X[:, 2], -1, 1)),
}
DI_LABELS = Path("benchmarks/results/case_studies/double_integrator_labels.npz")


def datasets(n_train, n_test):
    rng = np.random.default_rng(0)
    out = {}
    for name, (p, law) in LAWS.items():
        Xtr = rng.uniform(-2, 2, (n_train, p))
        Xte = rng.uniform(-2, 2, (n_test, p))
        out[name] = (Xtr, law(Xtr), Xte, law(Xte))
    if DI_LABELS.exists():
        z = np.load(DI_LABELS)
        X, U = z["X_lhs"], z["U_lhs"][:, 0]
        idx = np.random.default_rng(0).permutation(len(X))
        cut = int(0.8 * len(X))
        out["double_integrator"] = (X[idx[:cut]], U[idx[:cut]], X[idx[cut:]], U[idx[cut:]])
    return out


def fit(X, y, Xte, yte, method, split_type, depth, time_limit):
    model = SymbolicTreeRegressor(max_depth=depth, basis="linear", coef_penalty=1e-4,
                                  method=method, split_type=split_type, time_limit=time_limit)
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # time limits and binding bounds are in the table
        model.fit(X, y)
    seconds = time.perf_counter() - t0
    return dict(method=method, split_type=split_type, depth=depth, n_train=len(X),
                test_mae=float(np.abs(model.predict(Xte) - yte).mean()),
                train_mae=float(np.abs(model.predict(X) - y).mean()),
                leaves=int(model.n_leaves_), oblique_splits=int(model.tree_.is_oblique.sum()),
                seconds=seconds, objective=float(model.objective_),
                gap=None if model.mip_gap_ is None else float(model.mip_gap_),
                optimal=bool(model.is_optimal_))


def run(args):
    n_train, n_test = (150, 1000) if args.quick else (400, 2000)
    depths = (1, 2) if args.quick else (1, 2, 3, 4)
    rows = []
    for name, (X, y, Xte, yte) in datasets(n_train, n_test).items():
        for depth in depths:
            for split_type in ("axis", "oblique"):
                r = fit(X, y, Xte, yte, "greedy", split_type, depth, args.greedy_time)
                rows.append(dict(problem=name, **r))
                print(_line(rows[-1]), flush=True)
        sub = np.random.default_rng(1).permutation(len(X))[:args.milp_samples]
        for depth in (1, 2):
            for split_type in ("axis", "oblique"):
                r = fit(X[sub], y[sub], Xte, yte, "milp", split_type, depth, args.milp_time)
                rows.append(dict(problem=name, **r))
                print(_line(rows[-1]), flush=True)
    return rows


def _line(r):
    gap = "-" if r["gap"] is None else f"{100 * r['gap']:.2f} %"
    return (f"| {r['problem']} | {r['method']} | {r['split_type']} | {r['depth']} | {r['n_train']} | "
            f"{r['test_mae']:.4g} | {r['train_mae']:.3g} | {r['leaves']} | {r['oblique_splits']} | "
            f"{r['seconds']:.1f} | {gap} |")


HEADER = ("| problem | method | split type | depth | training samples | test MAE | training MAE "
          "| leaves | oblique splits | fit s | proven gap |\n|---|---|---|---|---|---|---|---|---|---|---|")


def closed_loop(args):
    """Mean and worst closed-loop loss against the MPC on the double integrator."""
    from case_studies import SEED_EVAL, Law

    from sktree_symbolic.mpc import (
        closed_loop_loss,
        double_integrator,
        evaluate_closed_loop,
        feasible_initial_states,
    )

    X, y, Xte, yte = datasets(10, 10)["double_integrator"]
    case = double_integrator()
    X0 = feasible_initial_states(case, args.n_eval, random_state=SEED_EVAL)
    ref = evaluate_closed_loop(case, case.controller, X0, n_jobs=2)
    rows = []
    for split_type, depth in (("axis", 2), ("axis", 3), ("axis", 4), ("oblique", 2),
                              ("oblique", 3)):
        model = SymbolicTreeRegressor(max_depth=depth, basis="linear", coef_penalty=1e-4,
                                      method="greedy", split_type=split_type,
                                      time_limit=args.greedy_time).fit(X, y)
        law = Law(np.array([-1.0]), np.array([1.0]), source=model.to_python())
        loss = 100 * closed_loop_loss(evaluate_closed_loop(case, law, X0, n_jobs=2), ref)
        rows.append(dict(split_type=split_type, depth=depth, leaves=int(model.n_leaves_),
                         test_mae=float(np.abs(model.predict(Xte) - yte).mean()),
                         mean_loss_pct=float(np.nanmean(loss)), worst_loss_pct=float(np.nanmax(loss)),
                         text=model.export_text()))
        r = rows[-1]
        print(f"| {split_type} | {depth} | {r['leaves']} | {r['test_mae']:.4g} | "
              f"{r['mean_loss_pct']:.3f} | {r['worst_loss_pct']:.3f} |", flush=True)
    return rows


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--quick", action="store_true", help="150 samples, depths 1-2 (a smoke run)")
    p.add_argument("--greedy-time", type=float, default=120.0, help="time limit per greedy fit")
    p.add_argument("--milp-time", type=float, default=60.0, help="time limit per MILP fit")
    p.add_argument("--milp-samples", type=int, default=60, help="training subset of the MILP")
    p.add_argument("--out", default="benchmarks/results/oblique.json")
    p.add_argument("--page", default=None, help="also write the table to this Markdown file")
    p.add_argument("--closed-loop", action="store_true",
                   help="the double integrator's closed-loop loss instead of the table")
    p.add_argument("--n-eval", type=int, default=50, help="closed-loop initial states")
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    if args.closed_loop:
        print("| split type | depth | leaves | test MAE | mean loss % | worst loss % |\n"
              "|---|---|---|---|---|---|")
        rows = closed_loop(args)
        info = machine_info(command="python benchmarks/oblique.py " + " ".join(argv or sys.argv[1:]),
                            seconds=time.perf_counter() - t0)
        out = Path(args.out).with_name("oblique_closed_loop.json")
        out.write_text(json.dumps(dict(machine=info, rows=rows), indent=1))
        return rows
    print(HEADER)
    rows = run(args)
    info = machine_info(command="python benchmarks/oblique.py " + " ".join(argv or sys.argv[1:]),
                        seconds=time.perf_counter() - t0)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(dict(machine=info, rows=rows), indent=1))
    if args.page:
        Path(args.page).write_text(HEADER + "\n" + "\n".join(_line(r) for r in rows) + "\n")
    return rows


if __name__ == "__main__":
    main()
