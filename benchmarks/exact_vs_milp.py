"""The exact combinatorial solver against the MILP, in the same run.

1. The paper's problem: the isothermal CSTR's MPC law on 50 grid states
   (``sktree_symbolic.mpc``), depth 2, the 19 basis functions of the paper,
   in the "paper-reproduction" (split and coefficient penalties 2e-4) and
   "as-printed" (1e-2) settings, coefficient bound 100 and prediction bounds
   (-1000, 1000). For each: the exact search (best of ``--repeats``), the
   MILP with HiGHS as formulated (no start) and the MILP seeded with the
   exact tree (a MIP start), with their objectives and the time ratio (MILP
   times: median of ``--milp-repeats`` alternated runs).
2. A scaling table over samples x depth x features on a synthetic piecewise
   law (uniform random states in [0.1, 0.9]^p, degree-2 polynomial basis,
   paper-reproduction penalties): time, status and gap of both methods under
   ``--time-limit``. The MILP is skipped (``"skipped"``) when
   ``n_samples * 2**depth`` exceeds ``--milp-max-size``: its Pyomo model alone
   takes minutes to build there, and HiGHS does not get near optimality.
3. The one-feature goal: the CSTR law on ``--big-n`` grid states, depth 2,
   paper basis, exact search only.
4. ``--parts jobs``: the exact search in one process and in ``--n-jobs``
   (issue 15, ``solvers/_parallel.py``) on 200 synthetic samples of 2
   features at depth 3, linear leaves, all thresholds: the two alternated
   ``--repeats`` times, median wall times, their ratio, leaf LPs, and
   whether the trees are the same (``--jobs-thresholds T``: each feature
   snapped to ``T`` thresholds first, ``_common.snap``); and the small searches the size rule
   keeps in one process (``PARALLEL_MIN_WORK``), timed both ways with the
   rule off (``parallel_min_work=0``).

``--n-jobs`` also sets the processes of every other exact search here
(default 1).

Usage::

    python benchmarks/exact_vs_milp.py --out exact_vs_milp.json
    python benchmarks/exact_vs_milp.py --quick
    python benchmarks/exact_vs_milp.py --parts jobs --n-jobs 2 --repeats 3
    python benchmarks/exact_vs_milp.py --parts jobs --n-jobs 2 --repeats 3 --jobs-thresholds 32
"""

from __future__ import annotations

import argparse
import json
import os
import time
import warnings

import numpy as np
from _common import SETTINGS, cstr_grid_labels, fmt, machine_info, snap, synthetic_data
from sklearn.exceptions import ConvergenceWarning

from sktree_symbolic import SymbolicTreeRegressor
from sktree_symbolic._problem import Deadline, SolverSettings, TreeProblem
from sktree_symbolic.basis import make_basis
from sktree_symbolic.solvers import exact, milp

COEF_BOUNDS = (-100.0, 100.0)
PREDICTION_BOUNDS = (-1000.0, 1000.0)
N_JOBS = 1
"""Processes of every exact search of this script (``--n-jobs``; ``exact.solve(n_jobs=...)``)."""


def _problem(X, Phi, y, depth, split_penalty, coef_penalty, time_limit):
    n = len(y)
    return TreeProblem.from_user(X, Phi, y[:, None], np.full(n, 1.0 / n), np.ones(1), depth,
                                 split_penalty, coef_penalty, COEF_BOUNDS, PREDICTION_BOUNDS,
                                 Deadline(time_limit), SolverSettings(solver="highs", mip_gap=1e-4))


def _to_user(problem, report):
    report.objective = problem.scaling.objective_to_user(report.objective)
    report.bound = problem.scaling.objective_to_user(report.bound)
    return report


def run_exact(X, Phi, y, depth, split_penalty, coef_penalty, time_limit=None, **solve_kw):
    """One exact search (``exact.solve`` on the scaled problem, a fresh leaf model).

    Returns the tree (``Split``/``Leaf`` with samples, scaled thresholds), the
    report with its objective and bound in the user's units, the wall time
    and the counters.
    """
    start, cpu = time.perf_counter(), time.process_time()
    problem = _problem(X, Phi, y, depth, split_penalty, coef_penalty, time_limit)
    root, report = exact.solve(problem, **{"n_jobs": N_JOBS, **solve_kw})
    elapsed = time.perf_counter() - start
    report.stats["process_cpu"] = time.process_time() - cpu  # this process only
    return root, _to_user(problem, report), elapsed, report.stats


def run_milp(X, Phi, y, depth, split_penalty, coef_penalty, time_limit=None, seed=None):
    """The MILP with HiGHS (``milp.solve``): cold, or from the tree ``seed`` as an explicit
    MIP start. Returns the report (user units; ``solve_time`` the wall time of the call,
    model build included) and the seconds outside the solver (build and lazy rounds)."""
    problem = _problem(X, Phi, y, depth, split_penalty, coef_penalty, time_limit)
    _, report = milp.solve(problem, start=seed)
    build = report.solve_time - report.stats.get("solver_seconds", 0.0)
    return _to_user(problem, report), build


def _gap(objective, bound):
    if objective is None or bound is None:
        return None
    diff = max(objective - bound, 0.0)
    return 0.0 if diff <= 1e-12 else diff / max(abs(objective), 1e-12)


def paper_problem(repeats, milp_time_limit, milp_repeats=1):
    X, y = cstr_grid_labels(50)
    Phi = np.asarray(make_basis("paper").fit(X).transform(X))
    rows = []
    for name, params in SETTINGS.items():
        times, result = [], None
        for _ in range(repeats):
            root, report, elapsed, stats = run_exact(X, Phi, y, 2, **params)
            times.append(elapsed)
            result = (root, report, stats)
        root, ex, stats = result
        plain_times, seeded_times = [], []
        # Alternate the two so that a change in machine load hits both alike.
        for _ in range(milp_repeats):
            plain, _ = run_milp(X, Phi, y, 2, **params, time_limit=milp_time_limit)
            seeded, _ = run_milp(X, Phi, y, 2, **params, time_limit=milp_time_limit, seed=root)
            plain_times.append(plain.solve_time)
            seeded_times.append(seeded.solve_time)
        best = min(times)
        milp_time = float(np.median(plain_times))
        rows.append(dict(
            setting=name, n_samples=len(y), n_basis=Phi.shape[1],
            exact_time=best, exact_times=times, exact_objective=ex.objective,
            exact_leaf_lps=stats["leaf_solves"],
            milp_time=milp_time, milp_times=plain_times, milp_objective=plain.objective,
            milp_status=plain.status, milp_gap=_gap(plain.objective, plain.bound),
            seeded_milp_time=float(np.median(seeded_times)), seeded_milp_times=seeded_times,
            seeded_milp_objective=seeded.objective, seeded_milp_status=seeded.status,
            ratio=milp_time / best,
            objective_diff=abs(ex.objective - plain.objective) if plain.objective else None,
        ))
    return rows


def scaling(ns, depths, features, time_limit, milp_max_size):
    rows = []
    for p in features:
        for n in ns:
            X, y = synthetic_data(n, p)
            Phi = np.asarray(make_basis("polynomial").fit(X).transform(X))
            for depth in depths:
                params = SETTINGS["paper-reproduction"]
                _, ex, elapsed, stats = run_exact(X, Phi, y, depth, **params, time_limit=time_limit)
                row = dict(n_features=p, n_samples=n, depth=depth,
                           exact_time=elapsed, exact_optimal=ex.is_optimal,
                           exact_objective=ex.objective, exact_gap=_gap(ex.objective, ex.bound),
                           exact_leaf_lps=stats["leaf_solves"],
                           estimated_leaf_lps=exact.estimated_leaf_lps(X, depth))
                if n * 2**depth <= milp_max_size:
                    report, build = run_milp(X, Phi, y, depth, **params, time_limit=time_limit)
                    row.update(milp_time=report.solve_time, milp_build=build,
                               milp_status=report.status, milp_objective=report.objective,
                               milp_gap=_gap(report.objective, report.bound))
                else:
                    row.update(milp_status="skipped")
                rows.append(row)
                print(_scaling_line(row), flush=True)
    return rows


def big_one_feature(n, repeats):
    X, y = cstr_grid_labels(n)
    Phi = np.asarray(make_basis("paper").fit(X).transform(X))
    out = []
    for name, params in SETTINGS.items():
        _, report, elapsed, stats = run_exact(X, Phi, y, 2, **params)
        out.append(dict(setting=name, n_samples=n, exact_time=elapsed,
                        exact_optimal=report.is_optimal, exact_objective=report.objective,
                        exact_leaf_lps=stats["leaf_solves"],
                        interval_sets=n * (n + 1) // 2))
    return out


SEARCH_VARIANTS = {
    "plain": dict(solve_depth_one=False, dual_bounds=False),
    "depth-1 once": dict(solve_depth_one=True, dual_bounds=False),
    "dual bounds": dict(solve_depth_one=False, dual_bounds=True),
}


def dual_bounds_ab(repeats):
    """The search's variants (``exact.solve(solve_depth_one=..., dual_bounds=...)``).

    On the paper's problem (both settings, best of ``repeats``) and on 200
    synthetic samples of 2 features at depth 3 with linear leaves (once each),
    :data:`SEARCH_VARIANTS` one after the other in the same run: objective,
    leaf LPs, subproblems, gaps discarded and leaf LPs skipped by the dual
    bounds, and wall time.
    """
    X, y = cstr_grid_labels(50)
    Phi = np.asarray(make_basis("paper").fit(X).transform(X))
    cases = [(f"paper {name}", X, Phi, y, 2, params, repeats) for name, params in SETTINGS.items()]
    X2, y2 = synthetic_data(200, 2)
    Phi2 = np.asarray(make_basis("linear").fit(X2).transform(X2))
    cases.append(("200 x 2, depth 3, linear", X2, Phi2, y2, 3, SETTINGS["paper-reproduction"], 1))
    rows = []
    for name, X_, Phi_, y_, depth, params, reps in cases:
        for variant, options in SEARCH_VARIANTS.items():
            times = []
            for _ in range(reps):
                _, report, elapsed, stats = run_exact(X_, Phi_, y_, depth, **params, **options)
                times.append(elapsed)
            rows.append(dict(case=name, variant=variant, time=min(times), times=times,
                             objective=report.objective, leaf_lps=stats["leaf_solves"],
                             subproblems=stats["subproblems"],
                             gap_prunes=stats.get("gap_prunes", 0),
                             leaf_skips=stats.get("leaf_skips", 0)))
            r = rows[-1]
            print(f"{name:<26} {variant:>12} {r['time']:8.3f} s  objective "
                  f"{r['objective']:.10f}  LPs {r['leaf_lps']:>6}  subproblems {r['subproblems']:>6}"
                  f"  gaps cut {r['gap_prunes']:>5}  LPs skipped {r['leaf_skips']:>5}", flush=True)
    return rows


def _shape(node):
    """A tree as nested tuples (features, thresholds, leaf samples), to compare two fits."""
    if not hasattr(node, "left"):
        return tuple(np.sort(node.samples).tolist())
    return node.feature, float(node.threshold), _shape(node.left), _shape(node.right)


def jobs_ab(repeats, n_jobs, thresholds=0):
    """One process against ``n_jobs`` (part 4 of the module docstring), alternated.

    Besides the wall times, the CPU seconds on the critical path: this
    process's, with its own share of the parallel sweep replaced by the
    longest worker's (``stats["sweep_cpu"]``). On a busy machine the wall
    time of the processes depends on the cores the other jobs leave; this
    is about the wall time they would take with a core each.
    """
    X, y = synthetic_data(200, 2)
    if thresholds:  # peers.py's snapping: T + 1 training-quantile levels per feature
        X = snap(X, X, thresholds)[0]
    Phi = np.asarray(make_basis("linear").fit(X).transform(X))
    params = SETTINGS["paper-reproduction"]
    runs = {1: [], n_jobs: []}
    for _ in range(repeats):
        for jobs in runs:
            root, report, elapsed, stats = run_exact(X, Phi, y, 3, **params, n_jobs=jobs)
            sweep = stats.get("sweep_cpu")
            stats["critical_cpu"] = (stats["process_cpu"] if not sweep
                                     else stats["process_cpu"] - sweep[0] + max(sweep))
            runs[jobs].append((elapsed, report.objective, stats, _shape(root)))
            print(f"n_jobs={jobs}: {elapsed:8.3f} s  objective {report.objective:.12f}  "
                  f"LPs {stats['leaf_solves']:>6}  processes {stats['jobs']}  critical CPU "
                  f"{stats['critical_cpu']:7.3f} s (last sweep per process {sweep or '-'})",
                  flush=True)
    one, many = (float(np.median([r[0] for r in runs[j]])) for j in (1, n_jobs))
    cpu_1, cpu_n = (float(np.median([r[2]["critical_cpu"] for r in runs[j]])) for j in (1, n_jobs))
    row = dict(case=f"200 x 2, depth 3, linear, {thresholds or 'all'} thresholds", n_jobs=n_jobs,
               time_1=one, times_1=[r[0] for r in runs[1]], time_n=many,
               times_n=[r[0] for r in runs[n_jobs]], speedup=one / many,
               leaf_lps_1=runs[1][0][2]["leaf_solves"], leaf_lps_n=runs[n_jobs][0][2]["leaf_solves"],
               processes=runs[n_jobs][0][2]["jobs"],
               sweep_cpu=[r[2].get("sweep_cpu") for r in runs[n_jobs]],
               critical_cpu_1=cpu_1, critical_cpu_n=cpu_n, cpu_speedup=cpu_1 / cpu_n,
               same_tree=all(r[3] == runs[1][0][3] for r in runs[1] + runs[n_jobs]),
               load=os.getloadavg())
    print(f"median {one:.3f} s (1 process) / {many:.3f} s ({row['processes']} processes) = "
          f"{row['speedup']:.2f}x wall; critical CPU {cpu_1:.3f} / {cpu_n:.3f} s = "
          f"{row['cpu_speedup']:.2f}x; same tree: {row['same_tree']}; load {row['load'][0]:.1f}")
    return [row]


GOAL_ENGINES = ("highs", "auto")
"""Leaf-LP solvers of part 'goals' (``SKTREE_SYMBOLIC_LEAF_LP``): HiGHS, and the compiled
kernel where numba is installed."""


def _goal_problems():
    """The problems of issue 15's goals: (name, X, Phi, y, depth, params, goal text)."""
    X50, y50 = cstr_grid_labels(50)
    P50 = np.asarray(make_basis("paper").fit(X50).transform(X50))
    X1k, y1k = cstr_grid_labels(1000)
    P1k = np.asarray(make_basis("paper").fit(X1k).transform(X1k))
    X2, y2 = synthetic_data(200, 2)
    X32 = snap(X2, X2, 32)[0]
    lin = make_basis("linear")
    repro = SETTINGS["paper-reproduction"]
    return [
        ("paper's problem, paper-reproduction", X50, P50, y50, 2, repro, ">= 40x faster than the cold MILP"),
        ("paper's problem, as-printed", X50, P50, y50, 2, SETTINGS["as-printed"], "(as above)"),
        ("1000 x 1, depth 2, paper basis", X1k, P1k, y1k, 2, repro,
         "faster than the cold MILP on the paper's 50 samples"),
        ("200 x 2, depth 3, linear, all thresholds", X2, np.asarray(lin.fit(X2).transform(X2)), y2, 3, repro,
         "under twice the cold MILP's time"),
        ("200 x 2, depth 3, linear, 32 thresholds", X32, np.asarray(lin.fit(X32).transform(X32)), y2, 3,
         repro, "within 4x of STreeD"),
    ]


def goals(repeats, n_jobs, milp_time_limit):
    """Issue 15's goal problems: each leaf-LP engine with 1 and ``n_jobs`` processes, alternated.

    Per problem and configuration the median of ``repeats`` wall times of
    ``exact.solve`` (the leaf model built inside, so its set-up is timed);
    in the same run the cold MILP on the paper's problem (median of
    ``repeats``, no start, ``mip_gap`` 1e-4) and STreeD on the 32-threshold
    data (median of ``repeats``). Every configuration must reach the same
    objective; the row records it and the tree's shape. The compiled
    kernel's one-time load per process is timed first, apart from the fits.
    """
    from peers import run_streed  # one way only: peers imports no other script

    from sktree_symbolic import _leaf

    problems = _goal_problems()
    X50, P50, y50 = problems[0][1:4]
    # The compiled kernel loads once per process (numba's cache; compiled the first time after an
    # install): timed here, outside the fits'.
    start = time.perf_counter()
    _leaf.LeafProblem(P50, y50[:, None], np.full(len(y50), 1 / len(y50)), np.ones(1), COEF_BOUNDS,
                      0.0).solve(np.arange(len(y50)))
    kernel_load = time.perf_counter() - start
    print(f"leaf-LP kernel load: {kernel_load:.3f} s ({_leaf.leaf_lp_engine(P50.shape[1])})", flush=True)
    milp_times = []
    for _ in range(repeats):
        report, _ = run_milp(X50, P50, y50, 2, **SETTINGS["paper-reproduction"], time_limit=milp_time_limit)
        milp_times.append(report.solve_time)
    milp_time = float(np.median(milp_times))
    print(f"cold MILP, paper's problem: median {milp_time:.3f} s of {np.round(milp_times, 3).tolist()}",
          flush=True)
    X32, y32 = problems[4][1], problems[4][3]
    streed = [run_streed(X32, y32, X32, y32, 3, 32, 600.0) for _ in range(repeats)]
    streed_time = float(np.median([r["time"] for r in streed])) if "time" in streed[0] else None
    print(f"STreeD, 32 thresholds: median {streed_time} s", flush=True)
    configs = [(engine, jobs) for engine in GOAL_ENGINES for jobs in dict.fromkeys((1, n_jobs))]
    rows = []
    saved = os.environ.get(_leaf.LEAF_LP_ENV)
    try:
        for name, X, Phi, y, depth, params, goal in problems:
            runs = {c: [] for c in configs}
            for _ in range(repeats):
                for engine, jobs in configs:
                    os.environ[_leaf.LEAF_LP_ENV] = engine
                    used = _leaf.leaf_lp_engine(Phi.shape[1], len(y))
                    root, report, elapsed, stats = run_exact(X, Phi, y, depth, **params, n_jobs=jobs)
                    runs[(engine, jobs)].append((elapsed, report.objective, stats["leaf_solves"], used,
                                                 _shape(root), report.is_optimal))
            row = dict(problem=name, goal=goal, n_samples=len(y), n_basis=Phi.shape[1], depth=depth,
                       milp_time=milp_time, milp_times=milp_times, streed_time=streed_time,
                       kernel_load=kernel_load, load=os.getloadavg())
            shapes = set()
            for (_engine, jobs), rs in runs.items():
                key = f"{rs[0][3]}_{jobs}"
                row[f"time_{key}"] = float(np.median([r[0] for r in rs]))
                row[f"times_{key}"] = [r[0] for r in rs]
                row[f"objective_{key}"] = rs[0][1]
                row[f"leaf_lps_{key}"] = rs[0][2]
                row[f"proven_{key}"] = all(r[5] for r in rs)
                shapes.update(r[4] for r in rs)
                print(f"{name:<42} {rs[0][3]:>8} n_jobs={jobs}: median {row[f'time_{key}']:8.3f} s "
                      f"objective {rs[0][1]:.10f} LPs {rs[0][2]:>6} proven {row[f'proven_{key}']}",
                      flush=True)
            row["same_tree"] = len(shapes) == 1
            rows.append(row)
    finally:
        if saved is None:
            os.environ.pop(_leaf.LEAF_LP_ENV, None)
        else:
            os.environ[_leaf.LEAF_LP_ENV] = saved
    return rows


def goals_markdown(rows, n_jobs):
    """The goal table of part 'goals'."""
    engines = [e for e in ("highs", "compiled") if f"time_{e}_1" in rows[0]]
    cols = [(e, j) for e in engines for j in dict.fromkeys((1, n_jobs))]
    head = " | ".join(f"{e}, {j} proc." for e, j in cols)
    lines = [f"| problem | {head} | cold MILP (paper) | STreeD | goal |",
             "|---" * (len(cols) + 4) + "|"]
    for r in rows:
        cells = " | ".join(f"{r[f'time_{e}_{j}']:.3f} s" for e, j in cols)
        lines.append(f"| {r['problem']} | {cells} | {r['milp_time']:.2f} s | "
                     f"{fmt(r['streed_time'], '.3f')} s | {r['goal']} |")
    return "\n".join(lines)


def jobs_rule(repeats, n_jobs):
    """Small searches in one process and in ``n_jobs`` with the size rule off (part 4), median."""
    from sktree_symbolic.solvers import _parallel

    rng = np.random.default_rng(4)
    rows = []
    for n, depth in ((40, 1), (200, 1), (40, 2), (100, 2), (200, 2)):
        X = rng.uniform(0.1, 0.9, (n, 2))
        y = np.sin(5 * X[:, 0]) + X[:, 1] + 0.05 * rng.normal(size=n)
        Phi = np.asarray(make_basis("linear").fit(X).transform(X))
        times = {1: [], n_jobs: []}
        for _ in range(repeats):
            for jobs in times:
                _, _, elapsed, stats = run_exact(X, Phi, y, depth, **SETTINGS["paper-reproduction"],
                                                 n_jobs=jobs, parallel_min_work=0)
                times[jobs].append(elapsed)
        _, _, _, serial = run_exact(X, Phi, y, depth, **SETTINGS["paper-reproduction"], n_jobs=2)
        rows.append(dict(n_samples=n, depth=depth, time_1=float(np.median(times[1])),
                         time_n=float(np.median(times[n_jobs])), processes=stats["jobs"],
                         work=serial.get("sweep_estimate"),
                         rule_keeps_serial=serial["jobs"] == 1))
        r = rows[-1]
        print(f"{n:>4} x 2, depth {depth}: {1000 * r['time_1']:7.1f} ms in one process, "
              f"{1000 * r['time_n']:7.1f} ms in {r['processes']}; estimated sweep {r['work']} "
              f"subproblems, the rule (PARALLEL_MIN_WORK="
              f"{_parallel.PARALLEL_MIN_WORK}) keeps it serial: {r['rule_keeps_serial']}",
              flush=True)
    return rows


def _scaling_line(r):
    milp_part = (f"{r['milp_status']:>8}" if r["milp_status"] == "skipped" else
                 f"{r['milp_time']:8.2f} {r['milp_status'][:12]:>12} {fmt(r['milp_gap'], '.2e'):>9}")
    return (f"{r['n_features']:>2} {r['n_samples']:>5} {r['depth']:>2} | {r['exact_time']:8.3f} "
            f"{'opt' if r['exact_optimal'] else 'limit':>5} {fmt(r['exact_gap'], '.2e'):>9} "
            f"{r['exact_leaf_lps']:>7} | {milp_part}")


def growth_exponents(table):
    """Least-squares slope of log(time) and log(leaf LPs) against log(N).

    Per (features, depth), over the sample sizes the exact search finished
    (at least three).
    """
    out = {}
    for key in sorted({(r["n_features"], r["depth"]) for r in table}):
        rows = [r for r in table if (r["n_features"], r["depth"]) == key and r["exact_optimal"]]
        if len(rows) < 3:
            continue
        log_n = np.log([r["n_samples"] for r in rows])
        k_time = np.polyfit(log_n, np.log([r["exact_time"] for r in rows]), 1)[0]
        k_lps = np.polyfit(log_n, np.log([r["exact_leaf_lps"] for r in rows]), 1)[0]
        out[key] = (rows[0]["n_samples"], rows[-1]["n_samples"], float(k_time), float(k_lps))
    return out


def markdown(paper, table, big):
    """The three tables as Markdown (for docs/exact_vs_milp.md)."""
    out = []
    if paper:
        out += ["| setting | exact (s) | leaf LPs | MILP (s) | MILP from exact start (s) "
                "| MILP / exact | exact objective | MILP objective |",
                "|---|---|---|---|---|---|---|---|"]
    for r in paper:
        out.append(f"| {r['setting']} | {r['exact_time']:.3f} | {r['exact_leaf_lps']} | "
                   f"{r['milp_time']:.2f} | {r['seeded_milp_time']:.2f} | {r['ratio']:.0f} | "
                   f"{r['exact_objective']:.10f} | {fmt(r['milp_objective'], '.10f')} |")
    if table:
        out += ["", "| features | N | depth | exact (s) | exact end | exact gap | leaf LPs "
                "| MILP (s) | MILP end | MILP gap |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in table:
        if r["milp_status"] == "skipped":
            milp_cells = "- | skipped | -"
        else:
            end = "optimal" if r["milp_status"] == "convergenceCriteriaSatisfied" else "time limit"
            milp_cells = f"{r['milp_time']:.2f} | {end} | {fmt(r['milp_gap'], '.3g')}"
        out.append(f"| {r['n_features']} | {r['n_samples']} | {r['depth']} | {r['exact_time']:.3f} | "
                   f"{'optimal' if r['exact_optimal'] else 'time limit'} | "
                   f"{fmt(r['exact_gap'], '.3g')} | {r['exact_leaf_lps']} | {milp_cells} |")
    growth = growth_exponents(table)
    if growth:
        out += ["", "| features | depth | N range (exact optimal) | time ~ N^k: k | leaf LPs ~ N^k: k |",
                "|---|---|---|---|---|"]
        for (p, depth), (lo, hi, k_time, k_lps) in sorted(growth.items()):
            out.append(f"| {p} | {depth} | {lo} to {hi} | {k_time:.2f} | {k_lps:.2f} |")
    if big:
        out += ["", "| setting | N | exact (s) | optimal | objective | leaf LPs | runs of samples |",
                "|---|---|---|---|---|---|---|"]
        for r in big:
            out.append(f"| {r['setting']} | {r['n_samples']} | {r['exact_time']:.2f} | "
                       f"{r['exact_optimal']} | {r['exact_objective']:.10f} | "
                       f"{r['exact_leaf_lps']} | {r['interval_sets']} |")
    return "\n".join(out)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true",
                        help="paper problem once, scaling on N in {50, 100}, depth <= 2")
    parser.add_argument("--repeats", type=int, default=3, help="exact runs per setting (best)")
    parser.add_argument("--time-limit", type=float, default=30.0,
                        help="seconds per method per scaling cell")
    parser.add_argument("--milp-time-limit", type=float, default=300.0,
                        help="seconds for the MILP on the paper problem")
    parser.add_argument("--milp-repeats", type=int, default=1,
                        help="MILP runs (plain and from the exact start, alternated; median)")
    parser.add_argument("--milp-max-size", type=int, default=800,
                        help="largest n_samples * 2**depth for which the MILP is run")
    parser.add_argument("--big-n", type=int, default=1000, help="samples of the one-feature goal")
    parser.add_argument("--parts", nargs="+", default=["paper", "scaling", "big"],
                        choices=["paper", "scaling", "big", "bounds", "jobs", "goals"],
                        help="which parts to run ('bounds': the exact search's variants, "
                             "SEARCH_VARIANTS; 'jobs': one process against --n-jobs; 'goals': "
                             "issue 15's goal problems with each leaf-LP solver, 1 and --n-jobs "
                             "processes, --repeats runs each, medians)")
    parser.add_argument("--jobs-thresholds", type=int, default=0,
                        help="part 'jobs': snap each feature to this many thresholds (0: all)")
    parser.add_argument("--n-jobs", type=int, default=1,
                        help="processes of the exact search (exact.solve n_jobs; -1: all cores)")
    parser.add_argument("--out", default=None, help="write the results as JSON here")
    parser.add_argument("--markdown", action="store_true", help="also print Markdown tables")
    args = parser.parse_args(argv)
    global N_JOBS
    N_JOBS = args.n_jobs
    warnings.simplefilter("ignore", ConvergenceWarning)
    if args.quick:
        ns, depths, features, repeats = [50, 100], [1, 2], [1, 2], 1
    else:
        ns, depths, features, repeats = [50, 100, 200, 500, 1000], [1, 2, 3], [1, 2, 3], args.repeats

    # Import once so that HiGHS' banner and Pyomo's start-up are not timed.
    SymbolicTreeRegressor()
    paper, table, big, bounds, jobs, goal_rows = [], [], [], [], [], []
    if "paper" in args.parts:
        print("== The paper's problem (CSTR, 50 states, depth 2, paper basis) ==")
        paper = paper_problem(repeats, args.milp_time_limit, args.milp_repeats)
        print(f"{'setting':<20} {'exact s':>8} {'LPs':>5} {'MILP s':>8} {'seeded s':>9} "
              f"{'ratio':>6} {'objective':>14} {'|diff|':>8}")
        for r in paper:
            print(f"{r['setting']:<20} {r['exact_time']:8.3f} {r['exact_leaf_lps']:>5} "
                  f"{r['milp_time']:8.2f} {r['seeded_milp_time']:9.2f} {r['ratio']:6.1f} "
                  f"{r['exact_objective']:14.10f} {fmt(r['objective_diff'], '.1e'):>8}")
    if "scaling" in args.parts:
        print(f"\n== Scaling (synthetic law, polynomial basis, time limit {args.time_limit:g} s) ==")
        print(" p     N  D |  exact s   end       gap     LPs |   MILP s       status       gap")
        table = scaling(ns, depths, features, args.time_limit, args.milp_max_size)
    if not args.quick and "big" in args.parts:
        print(f"\n== One feature, {args.big_n} CSTR states, depth 2, exact ==")
        big = big_one_feature(args.big_n, 1)
        for r in big:
            print(f"{r['setting']:<20} {r['exact_time']:8.2f} s  optimal={r['exact_optimal']} "
                  f"objective={r['exact_objective']:.10f} LPs={r['exact_leaf_lps']} "
                  f"(of {r['interval_sets']} runs)")
    if "bounds" in args.parts:
        print("\n== The exact search's variants (plain, depth-1 subproblems once, dual bounds) ==")
        bounds = dual_bounds_ab(repeats)
    if "jobs" in args.parts:
        print(f"\n== One process against n_jobs={args.n_jobs} (200 x 2, depth 3, linear, "
              f"{args.jobs_thresholds or 'all'} thresholds) ==")
        jobs = jobs_ab(repeats, args.n_jobs, args.jobs_thresholds)
        if not args.jobs_thresholds:
            jobs += jobs_rule(max(repeats, 3), args.n_jobs)
    if "goals" in args.parts:
        print(f"\n== Issue 15's goal problems: leaf-LP solvers x (1, {args.n_jobs}) processes, "
              f"median of {args.repeats} ==")
        goal_rows = goals(args.repeats, args.n_jobs, args.milp_time_limit)
        print("\n" + goals_markdown(goal_rows, args.n_jobs))
    if args.markdown:
        print("\n" + markdown(paper, table, big))
    if args.out:
        meta = machine_info(args=vars(args))
        with open(args.out, "w") as fh:
            json.dump(dict(meta=meta, paper=paper, scaling=table, one_feature=big,
                           dual_bounds=bounds, jobs=jobs, goals=goal_rows), fh, indent=1)
        print(f"\nwrote {args.out}")


if __name__ == "__main__":
    main()
