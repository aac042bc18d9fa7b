"""One shared partition for both outputs against one tree per output.

``SymbolicTreeRegressor`` fitted on ``Y`` (n, 2) learns one partition with an
expression per output in each leaf; ``MultiOutputRegressor(
SymbolicTreeRegressor())`` learns an independent tree per output. Both are
scored on held-out states (the same law as benchmarks/scaling.py, two
outputs: u0 in [-1, 1], u1 in [-50, 50]) by each output's MAE divided by its
scale (the default output weighting), and by the size of the law: distinct
splits, leaves (regions of the state space the controller must locate), and
nonzero coefficients.

Usage::

    python benchmarks/multioutput_vs_separate.py --out multioutput.json
"""

from __future__ import annotations

import argparse
import json
import time
import warnings

import numpy as np
from _common import machine_info, make_law
from sklearn.exceptions import ConvergenceWarning
from sklearn.multioutput import MultiOutputRegressor

from sktree_symbolic import SymbolicTreeRegressor


def size(trees):
    splits = sum(t.tree_.node_count - t.tree_.n_leaves for t in trees)
    # Regions of the combined law: the product partition of separate trees.
    return splits, sum(int(np.count_nonzero(t.tree_.coef)) for t in trees)


def regions(models, X):
    labels = np.column_stack([m.apply(X) for m in models])
    return len({tuple(r) for r in labels})


def run(n, p, depth, method, time_limit, seed=0):
    X, Y = make_law(n, p, 2, seed=seed)
    Xt, Yt = make_law(5000, p, 2, seed=seed + 1)
    kw = dict(max_depth=depth, split_penalty=1e-3, method=method, time_limit=time_limit)
    out = {"n": n, "features": p, "depth": depth, "method": method}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        t = time.perf_counter()
        shared = SymbolicTreeRegressor(**kw).fit(X, Y)
        out["shared_time"] = time.perf_counter() - t
        t = time.perf_counter()
        sep = MultiOutputRegressor(SymbolicTreeRegressor(**kw)).fit(X, Y)
        out["separate_time"] = time.perf_counter() - t
    scale = 1.0 / shared.output_weights_
    for name, model, trees in (("shared", shared, [shared]),
                               ("separate", sep, sep.estimators_)):
        mae = np.mean(np.abs(Yt - model.predict(Xt)), axis=0) / scale
        splits, nnz = size(trees)
        out[name] = {"test_scaled_mae": mae.tolist(), "test_sum": float(mae.sum()),
                     "splits": splits, "regions": regions(trees, Xt), "nonzero_coef": nnz}
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--time-limit", type=float, default=30.0)
    parser.add_argument("--out", default=None)
    args = parser.parse_args(argv)
    SymbolicTreeRegressor()
    settings = [(100, 2, 2, "exact"), (150, 2, 3, "exact"), (2000, 6, 2, "greedy"),
                (2000, 6, 3, "greedy")]
    rows = []
    print("| N | p | D | method | shared: sum scaled test MAE | separate | shared splits / "
          "regions / nonzero c | separate splits / regions / nonzero c | shared s | separate s |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for n, p, depth, method in settings:
        r = run(n, p, depth, method, args.time_limit)
        rows.append(r)
        s, q = r["shared"], r["separate"]
        print(f"| {n} | {p} | {depth} | {method} | {s['test_sum']:.4f} "
              f"({s['test_scaled_mae'][0]:.4f} + {s['test_scaled_mae'][1]:.4f}) | "
              f"{q['test_sum']:.4f} ({q['test_scaled_mae'][0]:.4f} + "
              f"{q['test_scaled_mae'][1]:.4f}) | {s['splits']} / {s['regions']} / "
              f"{s['nonzero_coef']} | {q['splits']} / {q['regions']} / {q['nonzero_coef']} | "
              f"{r['shared_time']:.1f} | {r['separate_time']:.1f} |", flush=True)
    if args.out:
        with open(args.out, "w") as fh:
            json.dump({"machine": machine_info(), "args": vars(args), "rows": rows}, fh, indent=1)


if __name__ == "__main__":
    main()
