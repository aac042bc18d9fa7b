"""Does a default fit finish? ``SymbolicTreeRegressor().fit(X, y)`` on growing data.

The issue's promise for default parameters: up to 10^4 samples of 10 features
return in under a minute on 2 cores and say what they proved. Data: states
uniform in ``[-1, 1]^p`` and ``y = x_1^2`` where ``x_0 > 0.2``, ``1 - x_2``
elsewhere, plus 5 % noise (seeded). Each row: the method ``auto`` chose, the
wall time and process CPU time of ``fit`` (the steadier measure on a shared
machine), ``is_optimal_``, ``mip_gap_`` and the objective, for each size and
seed of ``--seeds``.

``--noise`` sets the noise's scale (0: noise-free); ``--target`` another law
(:data:`TARGETS`): ``step`` (the law above), ``clipped`` (a saturated ramp,
``clip(x_0 + 0.5 x_1, -0.3, 0.3)``) or ``smooth`` (``sin(2 x_0) + x_1 x_2``).
``--score-samples`` and ``--score-from`` set the greedy fit's subsample rule
(``solvers.greedy.SCORE_SAMPLES``, ``SCORE_FROM``) for a comparison of rules.
``--lp-log`` prints, after each fit, its HiGHS leaf-LP solves grouped by the
function that asked for them (the greedy fit's stages, the polish), with
their count and CPU time, and which ran the interior point.

Usage::

    python benchmarks/default_fit.py [--sizes 300x3 1000x5 10000x10] [--seeds 0 1]
        [--noise 0.05] [--target step] [--score-samples 2000] [--score-from 2]
        [--lp-log] [--out default_fit.json]
"""

import argparse
import json
import time
import warnings

import numpy as np
from _common import machine_info

from sktree_symbolic import SymbolicTreeRegressor

TARGETS = {
    "step": lambda X: np.where(X[:, 0] > 0.2, X[:, 1] ** 2, 1 - X[:, 2 % X.shape[1]]),
    "clipped": lambda X: np.clip(X[:, 0] + 0.5 * X[:, 1 % X.shape[1]], -0.3, 0.3),
    "smooth": lambda X: np.sin(2 * X[:, 0]) + X[:, 1 % X.shape[1]] * X[:, 2 % X.shape[1]],
}
"""The laws of ``--target``."""


def data(n, p, seed=0, noise=0.05, target="step"):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1, 1, (n, p))
    y = TARGETS[target](X) + noise * rng.normal(size=n)
    return X, y


STAGES = ("polish", "_cold_cost", "_root_leaf", "_leaf_certificate", "_score", "leaf_cost",
          "_fit_problem")
"""The callers ``--lp-log`` groups the leaf LPs by (the innermost one on the stack)."""


def log_leaf_lps():
    """Record every HiGHS leaf-LP solve: ``[(stage, interior_point, cpu_seconds)]``."""
    import traceback

    from sktree_symbolic import _leaf

    solve, log = _leaf._OutputLP.solve, []

    def logged(self, sample_weight):
        changed = int(np.count_nonzero(sample_weight != self.bound))
        interior = _leaf.uses_interior_point(self.n, self.K, changed if self.solved else None)
        start = time.process_time()
        result = solve(self, sample_weight)
        names = [frame.name for frame in traceback.extract_stack()[:-1]]
        stage = next((name for name in reversed(names) if name in STAGES), "other")
        log.append((stage, interior, time.process_time() - start))
        return result

    _leaf._OutputLP.solve = logged
    return log


def print_lp_log(log):
    groups = {}
    for stage, interior, cpu in log:
        count, total = groups.get((stage, interior), (0, 0.0))
        groups[stage, interior] = (count + 1, total + cpu)
    for (stage, interior), (count, total) in sorted(groups.items()):
        how = "interior point" if interior else "simplex"
        print(f"    {stage:>18} {how:>14} {count:4d} LPs {total:7.1f} s CPU")
    print(f"    {'all':>18} {'':>14} {len(log):4d} LPs {sum(c for *_, c in log):7.1f} s CPU", flush=True)
    log.clear()


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", nargs="+", default=["300x3", "1000x5", "10000x10"])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0])
    parser.add_argument("--noise", type=float, default=0.05)
    parser.add_argument("--target", choices=sorted(TARGETS), default="step")
    parser.add_argument("--score-samples", type=int, default=None)
    parser.add_argument("--score-from", type=float, default=None)
    parser.add_argument("--lp-log", action="store_true")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    log = log_leaf_lps() if args.lp_log else None
    from sktree_symbolic.solvers import greedy

    if args.score_samples is not None:
        greedy.SCORE_SAMPLES = args.score_samples
    if args.score_from is not None:
        greedy.SCORE_FROM = args.score_from
    rows = []
    print(f"{'n x p':>10} {'seed':>4} {'method':>7} {'seconds':>8} {'cpu':>8} {'optimal':>8} {'gap':>8} "
          f"{'objective':>11}")
    for size in args.sizes:
        n, p = (int(v) for v in size.split("x"))
        for seed in args.seeds:
            X, y = data(n, p, seed, args.noise, args.target)
            start, cpu = time.perf_counter(), time.process_time()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                model = SymbolicTreeRegressor().fit(X, y)
            wall, cpu = time.perf_counter() - start, time.process_time() - cpu
            gap = "-" if model.mip_gap_ is None else f"{model.mip_gap_:.2g}"
            print(f"{size:>10} {seed:>4} {model.method_:>7} {wall:8.1f} {cpu:8.1f} {model.is_optimal_!s:>8} "
                  f"{gap:>8} {model.objective_:11.5g}", flush=True)
            if log is not None:
                print_lp_log(log)
            rows.append(dict(n=n, p=p, seed=seed, noise=args.noise, target=args.target,
                             score_samples=greedy.SCORE_SAMPLES, score_from=greedy.SCORE_FROM,
                             method=model.method_, seconds=wall, cpu_seconds=cpu,
                             is_optimal=model.is_optimal_, mip_gap=model.mip_gap_,
                             objective=model.objective_, leaves=int(model.n_leaves_)))
    if args.out:
        with open(args.out, "w") as fh:
            json.dump({"machine": machine_info(), "rows": rows}, fh, indent=2)


if __name__ == "__main__":
    main()
