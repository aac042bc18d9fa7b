"""Our exact search and greedy fit beside STreeD (``pystreed``, optional) on the same data.

The data: ``_common.synthetic_data`` (a saturated piecewise law of 2
states, uniform in [0.1, 0.9]^2), ``--n`` training samples and 2000 test
samples (another seed), linear leaves (basis ``"linear"``: ``1, x0, x1``),
depth ``--depth``. With ``--thresholds T`` every feature is first snapped to
``T + 1`` levels (the training quantiles, applied to both sets), so that every
method sees the same ``T`` candidate thresholds per feature and node at most
(STreeD with ``n_thresholds=T``; ours search all the candidates that remain);
without it ours search every midpoint.

The objectives differ: ours is the weighted absolute error plus
``coef_penalty * |c|_1`` per leaf and ``split_penalty`` per split
(``objective_``); STreeD's piecewise-linear task minimises the squared error
with an elastic-net leaf and a cost-complexity term per leaf. So the table
shows each method's own objective where it has one, and for all of them the
training and test mean absolute and mean squared errors, the leaves, and
the wall time of ``fit``.

Usage::

    python benchmarks/peers.py --n 200 --depth 3 --thresholds 32
    python benchmarks/peers.py --n 200 --depth 3 --thresholds 0   # ours over all thresholds
    python benchmarks/peers.py --n 200 --depth 3 --thresholds 32 --n-jobs 2  # ours on 2 cores

``--n-jobs`` is the estimator's ``n_jobs`` (our exact search's worker
processes, greedy's threads); STreeD runs as it does by default.
"""

from __future__ import annotations

import argparse
import json
import time
import warnings

import numpy as np
from _common import SETTINGS, fmt, machine_info, snap, synthetic_data
from sklearn.exceptions import ConvergenceWarning

from sktree_symbolic import SymbolicTreeRegressor


def errors(model, X, y):
    pred = np.asarray(model.predict(X), dtype=np.float64).ravel()
    return float(np.mean(np.abs(pred - y))), float(np.mean((pred - y) ** 2))


def run_ours(method, X, y, X_test, y_test, depth, time_limit, n_jobs=None):
    params = SETTINGS["paper-reproduction"]
    model = SymbolicTreeRegressor(max_depth=depth, basis="linear", method=method,
                                  time_limit=time_limit, n_jobs=n_jobs, **params)
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        model.fit(X, y)
    elapsed = time.perf_counter() - start
    train, test = errors(model, X, y), errors(model, X_test, y_test)
    return dict(method=f"ours {method}", time=elapsed, objective=float(model.objective_),
                jobs=model.solver_stats_.get("jobs"),
                proven=bool(model.is_optimal_), leaves=int(model.n_leaves_),
                train_mae=train[0], train_mse=train[1], test_mae=test[0], test_mse=test[1])


def run_streed(X, y, X_test, y_test, depth, n_thresholds, time_limit):
    try:
        from pystreed import STreeDPiecewiseLinearRegressor
    except ImportError as exc:  # the optional extra
        return dict(method="STreeD", error=f"pystreed not importable: {exc}")
    model = STreeDPiecewiseLinearRegressor(
        max_depth=depth, n_thresholds=n_thresholds, time_limit=time_limit,
        cost_complexity=SETTINGS["paper-reproduction"]["split_penalty"],
        lasso_penalty=SETTINGS["paper-reproduction"]["coef_penalty"])
    start = time.perf_counter()
    model.fit(X, y)
    elapsed = time.perf_counter() - start
    train, test = errors(model, X, y), errors(model, X_test, y_test)
    leaves = None
    try:
        leaves = int(model.get_n_leaves())
    except Exception:  # noqa: BLE001 - only a label of the table
        pass
    return dict(method="STreeD", time=elapsed, objective=None, proven=None, leaves=leaves,
                train_mae=train[0], train_mse=train[1], test_mae=test[0], test_mse=test[1])


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--n", type=int, default=200, help="training samples")
    parser.add_argument("--depth", type=int, default=3)
    parser.add_argument("--thresholds", type=int, default=32,
                        help="snap each feature to this many thresholds (0: no snapping)")
    parser.add_argument("--time-limit", type=float, default=600.0)
    parser.add_argument("--methods", nargs="+", default=["exact", "greedy", "streed"])
    parser.add_argument("--n-jobs", type=int, default=None,
                        help="our n_jobs (exact: worker processes; greedy: threads)")
    parser.add_argument("--out", default=None, help="write the results as JSON here")
    args = parser.parse_args(argv)
    X, y = synthetic_data(args.n, 2, seed=0)
    X_test, y_test = synthetic_data(2000, 2, seed=1)
    if args.thresholds:
        X, X_test = snap(X, X_test, args.thresholds)
    rows = []
    for method in args.methods:
        if method == "streed":
            row = run_streed(X, y, X_test, y_test, args.depth, args.thresholds or 1024,
                             args.time_limit)
        else:
            row = run_ours(method, X, y, X_test, y_test, args.depth, args.time_limit, args.n_jobs)
        rows.append(row)
        if "error" in row:
            print(f"{row['method']:>14}: {row['error']}", flush=True)
            continue
        print(f"{row['method']:>14} {row['time']:9.3f} s  objective {fmt(row['objective'], '.6g'):>9}"
              f"  proven {str(row['proven']):>5}  leaves {fmt(row['leaves'], 'd'):>3}"
              f"  train MAE {row['train_mae']:.4f} MSE {row['train_mse']:.5f}"
              f"  test MAE {row['test_mae']:.4f} MSE {row['test_mse']:.5f}"
              f"  jobs {fmt(row.get('jobs'), 'd')}", flush=True)
    info = machine_info(args=vars(args), rows=rows)
    print(f"# {info['date']}, {info['cores']} CPUs, load {info['load_average'][0]:.1f}")
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(info, fh, indent=1)


if __name__ == "__main__":
    main()
