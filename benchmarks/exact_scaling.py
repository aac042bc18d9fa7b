"""The exact search on families of seeded problems, beside greedy and STreeD in the same run.

Issue 23's goals are figures over *families* of problems, so that no bound or
setting is tuned to one data set. Each cell of the table is a size (samples x
features), a depth, a basis and a candidate set; each runs on ``--problems``
seeded problems (the defaults: 20 for the small cells, fewer for the large
ones, printed with the cell) whose targets cycle through four kinds:

``saturated``
    a random linear drive plus a sine of the second feature, clipped to
    ``[-1, 1]`` (the MPC law's shape);
``kinked``
    a sum of random ``|x_f - k_f|`` kinks and a linear term, not clipped;
``noisy``
    ``saturated`` plus Gaussian noise of standard deviation 0.05 (before the
    clip);
``smooth``
    ``sin`` of a random linear form plus a quadratic of the first feature.

The inputs are uniform in ``[0.1, 0.9]^p``. "32 thresholds" snaps every
feature to 33 training-quantile levels first (``peers.snap``), so that every
method sees the same at most 32 candidate thresholds per feature and node and
STreeD gets the very same arrays (``n_thresholds=32``); "all" leaves the data
as drawn (STreeD then gets ``n_thresholds`` = the largest number of distinct
values minus one). "clipped" cells set the clip bounds ``[-1, 1]``: a target at
a bound counts its error on one side only (``_leaf.censored_targets``).

Ours run on the scaled :class:`~sktree_symbolic._problem.TreeProblem`
(``solvers.exact.solve``, ``solvers.greedy.solve``; the paper-reproduction
penalties 2e-4, coefficient bound 100, prediction bounds +-1000), after a
warm-up fit, so that no figure includes the compiled kernels' loading. The
exact search has ``--time-limit`` per problem; "certified" counts the
problems it finished. Greedy's gap is its objective over the exact search's
(both ours; the exact one proven or not). STreeD (``pystreed``, optional:
``pip install pystreed scikit-survival``; its 1.4 imports ``sksurv``)
minimises another objective (squared error, see ``benchmarks/peers.py``), so
only its time is compared. The machine's load average is printed before and
after every cell: compare the ratios of one run, not times across runs. Each
method's process CPU time is recorded too (``cpu``; STreeD's includes its
threads): on a loaded machine it is the steadier figure. ``--methods ...
python`` runs the exact search a second time with the Python depth-1 sweeps
(``exact.solve(compiled=False)``), for the compiled core's speed-up in the same
run; ``plain`` a second time without the hinted and the seeded depth-1 bounds
(``exact.solve(hints=False, seeds=False)``), for what they save in leaf LPs and CPU
time; ``depth-one`` a second time with the compiled depth-1 sweeps only, the Python
recursion above them (``exact.solve(depth_two=False)``, the engine before the compiled
depth-2 sweep), for what that sweep saves in the same run.

Usage::

    python benchmarks/exact_scaling.py --quick                 # small cells, 5 problems each
    python benchmarks/exact_scaling.py --cells 200x2-d3-all 200x2-d3-t32
    python benchmarks/exact_scaling.py --out exact_scaling.json  # every cell, default families
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings
from dataclasses import dataclass

import numpy as np

from sktree_symbolic._leaf import LEAF_LP_ENV, censored_targets
from sktree_symbolic._problem import Deadline, SolverSettings, TreeProblem
from sktree_symbolic.basis import make_basis
from sktree_symbolic.solvers import exact, greedy

try:  # the script also runs as ``python benchmarks/exact_scaling.py``
    from benchmarks._common import machine_info, snap
except ImportError:  # pragma: no cover
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from _common import machine_info, snap

SPLIT_PENALTY = COEF_PENALTY = 2e-4
COEF_BOUND = 100.0
PREDICTION_BOUNDS = (-1000.0, 1000.0)
KINDS = ("saturated", "kinked", "noisy", "smooth")


@dataclass(frozen=True)
class Cell:
    name: str
    n: int
    p: int
    depth: int
    basis: str
    thresholds: int | None  # None: all; an int: snapped to that many
    clipped: bool
    problems: int  # default family size
    goal: str


CELLS = [
    Cell("200x2-d3-all", 200, 2, 3, "linear", None, False, 20, "certified <= 1 s (median)"),
    Cell("200x2-d3-t32", 200, 2, 3, "linear", 32, False, 20, "no slower than STreeD"),
    Cell("1500x2-d3-clip-t32", 1500, 2, 3, "linear", 32, True, 4, "certified <= 30 s"),
    Cell("1500x2-d3-clip-all", 1500, 2, 3, "linear", None, True, 4, "certified <= 120 s"),
    Cell("2000x4-d2-all", 2000, 4, 2, "linear", None, False, 4, "certified <= 10 s"),
    Cell("10000x6-d3-t32", 10_000, 6, 3, "linear", 32, False, 2, "certified <= 60 s"),
    # Smaller analogues of the 10^4 x 6 cell, for the root pass (docs/exact_scaling.md).
    Cell("2000x6-d3-t32", 2000, 6, 3, "linear", 32, False, 3, "-"),
    Cell("2000x4-d3-t32", 2000, 4, 3, "linear", 32, False, 3, "-"),
]
SMALL = ("200x2-d3-all", "200x2-d3-t32")


def family_problem(n, p, seed):
    """The seeded problem ``seed`` of a family: ``(X, y, kind)``, ``kind = KINDS[seed % 4]``."""
    rng = np.random.default_rng(seed)
    kind = KINDS[seed % len(KINDS)]
    X = rng.uniform(0.1, 0.9, size=(n, p))
    w = rng.uniform(-1.0, 1.0, size=p)
    w[0] = np.sign(w[0] or 1.0) * (2.0 + 2.0 * abs(w[0]))  # a steep first feature
    centre = rng.uniform(0.3, 0.7, size=p)
    drive = (X - centre) @ w
    if kind in ("saturated", "noisy"):
        if p > 1:
            drive = drive + np.sin(rng.uniform(3.0, 8.0) * X[:, 1] + rng.uniform(0, np.pi))
        if kind == "noisy":
            drive = drive + rng.normal(0.0, 0.05, size=n)
        y = np.clip(drive, -1.0, 1.0)
    elif kind == "kinked":
        kinks = rng.uniform(0.25, 0.75, size=p)
        slopes = rng.uniform(1.0, 3.0, size=p) * rng.choice([-1.0, 1.0], size=p)
        y = 0.5 * drive + np.abs(X - kinks) @ slopes
    else:  # smooth
        y = np.sin(drive) + 0.5 * (X[:, 0] - 0.5) ** 2
    return X, y, kind


def cell_data(cell, seed):
    """The arrays every method of ``cell`` gets for problem ``seed``."""
    X, y, kind = family_problem(cell.n, cell.p, seed)
    if cell.thresholds is not None:
        X = snap(X, X[:1], cell.thresholds)[0]
    if cell.clipped:
        y = np.clip(y, -1.0, 1.0)
    return X, y, kind


def tree_problem(cell, X, y, time_limit):
    Phi = np.asarray(make_basis(cell.basis).fit(X).transform(X))
    Y = y[:, None]
    n = len(y)
    censored = censored_targets(Y, np.array([-1.0]), np.array([1.0])) if cell.clipped else None
    return TreeProblem.from_user(X, Phi, Y, np.full(n, 1.0 / n), np.ones(1), cell.depth,
                                 SPLIT_PENALTY, COEF_PENALTY, (-COEF_BOUND, COEF_BOUND),
                                 PREDICTION_BOUNDS, Deadline(time_limit), SolverSettings(),
                                 censored=censored)


def on_highs(run, *args, **kwargs):
    """``run(*args, **kwargs)`` with every leaf LP on HiGHS (``SKTREE_SYMBOLIC_LEAF_LP``)."""
    saved = os.environ.get(LEAF_LP_ENV)
    os.environ[LEAF_LP_ENV] = "highs"
    try:
        return run(*args, **kwargs)
    finally:
        if saved is None:
            del os.environ[LEAF_LP_ENV]
        else:
            os.environ[LEAF_LP_ENV] = saved


def run_exact(cell, X, y, time_limit, compiled=True, bounds=True, depth_two=True):
    start, cpu = time.perf_counter(), time.process_time()
    problem = tree_problem(cell, X, y, time_limit)
    _, report = exact.solve(problem, compiled=compiled, hints=bounds, seeds=bounds, depth_two=depth_two)
    elapsed = time.perf_counter() - start
    scale = problem.scaling.objective_to_user
    return dict(time=elapsed, cpu=time.process_time() - cpu, objective=scale(report.objective),
                bound=scale(report.bound),
                proven=bool(report.is_optimal), leaf_lps=report.stats.get("leaf_solves"),
                subproblems=report.stats.get("subproblems"))


def run_greedy(cell, X, y, time_limit):
    start, cpu = time.perf_counter(), time.process_time()
    problem = tree_problem(cell, X, y, time_limit)
    _, report = greedy.solve(problem)
    return dict(time=time.perf_counter() - start, cpu=time.process_time() - cpu,
                objective=problem.scaling.objective_to_user(report.objective))


def run_streed(cell, X, y, time_limit):
    try:
        from pystreed import STreeDPiecewiseLinearRegressor
    except ImportError as exc:
        return dict(error=f"pystreed not importable: {exc}")
    n_thresholds = cell.thresholds or max(np.unique(X[:, f]).size - 1 for f in range(X.shape[1]))
    model = STreeDPiecewiseLinearRegressor(max_depth=cell.depth, n_thresholds=int(n_thresholds),
                                           time_limit=time_limit, cost_complexity=SPLIT_PENALTY,
                                           lasso_penalty=COEF_PENALTY)
    start, cpu = time.perf_counter(), time.process_time()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model.fit(X, y)
    return dict(time=time.perf_counter() - start, cpu=time.process_time() - cpu)


def _load():
    try:
        return round(os.getloadavg()[0], 2)
    except OSError:  # pragma: no cover
        return None


def warm_up():
    """One small fit of each of ours, so that the compiled kernels are loaded before timing."""
    from sktree_symbolic.solvers import load_kernels

    load_kernels()  # also the kernels a small fit does not reach (the seeds' mapping)
    cell = Cell("warm-up", 30, 2, 2, "linear", None, True, 1, "")
    X, y, _ = cell_data(cell, 0)
    run_exact(cell, X, y, None)
    run_greedy(cell, X, y, None)


def run_cell(cell, problems, time_limit, methods, streed_time_limit=None, first_seed=0):
    rows = []
    load_before = _load()
    for seed in range(first_seed, first_seed + problems):
        X, y, kind = cell_data(cell, seed)
        row = dict(seed=seed, kind=kind)
        if "exact" in methods:
            row["exact"] = run_exact(cell, X, y, time_limit)
        if "python" in methods:
            row["python"] = run_exact(cell, X, y, time_limit, compiled=False)
        if "plain" in methods:
            row["plain"] = run_exact(cell, X, y, time_limit, bounds=False)
        if "depth-one" in methods:
            row["depth-one"] = run_exact(cell, X, y, time_limit, depth_two=False)
        if "highs" in methods:
            row["highs"] = on_highs(run_exact, cell, X, y, time_limit)
        if "greedy" in methods:
            row["greedy"] = run_greedy(cell, X, y, time_limit)
        if "greedy-highs" in methods:
            row["greedy-highs"] = on_highs(run_greedy, cell, X, y, time_limit)
        if "streed" in methods:
            row["streed"] = run_streed(cell, X, y, streed_time_limit or time_limit)
        rows.append(row)
        ex = row.get("exact", {})
        print(f"  {cell.name} seed {seed:2d} {kind:>9}: exact {ex.get('time', float('nan')):8.3f} s"
              f" proven {str(ex.get('proven')):>5} LPs {ex.get('leaf_lps')}"
              + (f" cpu {ex['cpu']:7.3f} s" if ex else "")
              + (f"  python sweeps {row['python']['time']:7.3f} s" if "python" in row else "")
              + (f"  plain: cpu {row['plain']['cpu']:7.3f} s LPs {row['plain']['leaf_lps']}"
                 f" proven {row['plain']['proven']}" if "plain" in row else "")
              + (f"  depth-one: cpu {row['depth-one']['cpu']:7.3f} s LPs {row['depth-one']['leaf_lps']}"
                 f" proven {row['depth-one']['proven']}" if "depth-one" in row else "")
              + (f"  HiGHS leaf LPs: cpu {row['highs']['cpu']:7.3f} s LPs {row['highs']['leaf_lps']}"
                 f" proven {row['highs']['proven']}" if "highs" in row else "")
              + (f"  greedy {row['greedy']['time']:7.3f} s cpu {row['greedy']['cpu']:6.3f} s"
                 if "greedy" in row else "")
              + (f"  greedy on HiGHS cpu {row['greedy-highs']['cpu']:6.3f} s"
                 if "greedy-highs" in row else "")
              + (f"  STreeD {row['streed'].get('time', float('nan')):7.3f} s" if "streed" in row else ""),
              flush=True)
    return dict(cell=cell.__dict__, problems=problems, time_limit=time_limit,
                load_before=load_before, load_after=_load(), rows=rows, summary=summarise(rows))


def _against_exact(rows, method, key):
    """``<key>_cpu/_lps_median/_worst`` of ``method`` on ``rows``, the exact search's leaf LPs
    beside them, and whether the two agree where both proved their optimum."""
    def stat(m, field, f):
        return float(f([r[m][field] for r in rows]))
    return {f"{key}_cpu_median": stat(method, "cpu", np.median),
            f"{key}_cpu_worst": stat(method, "cpu", np.max),
            f"{key}_lps_median": stat(method, "leaf_lps", np.median),
            f"{key}_lps_worst": stat(method, "leaf_lps", np.max),
            "exact_lps_median": stat("exact", "leaf_lps", np.median),
            "exact_lps_worst": stat("exact", "leaf_lps", np.max),
            f"{key}_same_objective": all(abs(r[method]["objective"] - r["exact"]["objective"])
                                         <= 1e-9 * r["exact"]["objective"] for r in rows
                                         if r[method]["proven"] and r["exact"]["proven"])}


def summarise(rows):
    out = {}
    ex = [r["exact"] for r in rows if "exact" in r]
    if ex:
        t = np.array([e["time"] for e in ex])
        out.update(exact_median=float(np.median(t)), exact_worst=float(t.max()),
                   exact_cpu_median=float(np.median([e["cpu"] for e in ex])),
                   exact_cpu_worst=float(np.max([e["cpu"] for e in ex])),
                   certified=sum(e["proven"] for e in ex), n=len(ex),
                   gap_worst=max((e["objective"] - e["bound"]) / max(e["objective"], 1e-300) for e in ex))
    gr = [r for r in rows if "greedy" in r and "exact" in r]
    if gr:
        above = np.array([r["greedy"]["objective"] / r["exact"]["objective"] - 1.0 for r in gr])
        out.update(greedy_median=float(np.median([r["greedy"]["time"] for r in gr])),
                   greedy_above_median=float(np.median(above)), greedy_above_worst=float(above.max()))
    py = [r for r in rows if "python" in r and "exact" in r]
    if py:
        ratio = np.array([r["python"]["time"] / r["exact"]["time"] for r in py])
        out.update(python_median=float(np.median([r["python"]["time"] for r in py])),
                   python_over_compiled_median=float(np.median(ratio)),
                   python_same_objective=all(abs(r["python"]["objective"] - r["exact"]["objective"])
                                             <= 1e-9 * r["exact"]["objective"] for r in py))
    nh = [r for r in rows if "plain" in r and "exact" in r]
    if nh:
        out.update(_against_exact(nh, "plain", "plain"))
    d1 = [r for r in rows if "depth-one" in r and "exact" in r]
    if d1:
        cpu_ratio = np.array([r["exact"]["cpu"] / r["depth-one"]["cpu"] for r in d1])
        out.update(_against_exact(d1, "depth-one", "depth_one"),
                   depth_one_certified=sum(r["depth-one"]["proven"] for r in d1),
                   exact_over_depth_one_cpu_median=float(np.median(cpu_ratio)),
                   exact_over_depth_one_cpu_worst=float(cpu_ratio.max()))
    hi = [r for r in rows if "highs" in r and "exact" in r]
    if hi:
        # the same search, leaf LPs on HiGHS: CPU per leaf LP (a timed-out pair stops at different LPs)
        per_lp = np.array([(r["highs"]["cpu"] / r["highs"]["leaf_lps"])
                           / (r["exact"]["cpu"] / r["exact"]["leaf_lps"]) for r in hi])
        out.update(highs_cpu_median=float(np.median([r["highs"]["cpu"] for r in hi])),
                   highs_over_auto_per_lp_median=float(np.median(per_lp)),
                   highs_certified=sum(r["highs"]["proven"] for r in hi),
                   highs_same_objective=all(abs(r["highs"]["objective"] - r["exact"]["objective"])
                                            <= 1e-9 * r["exact"]["objective"] for r in hi
                                            if r["highs"]["proven"] and r["exact"]["proven"]))
    gh = [r for r in rows if "greedy-highs" in r and "greedy" in r]
    if gh:
        out.update(greedy_highs_over_auto_cpu_median=float(np.median(
            [r["greedy-highs"]["cpu"] / r["greedy"]["cpu"] for r in gh])))
    st = [r["streed"]["time"] for r in rows if "time" in r.get("streed", {})]
    if st:
        out.update(streed_median=float(np.median(st)), streed_worst=float(np.max(st)))
        out.update(streed_cpu_median=float(np.median([r["streed"]["cpu"] for r in rows
                                                       if "cpu" in r.get("streed", {})])))
        if ex:
            both = [r for r in rows if "time" in r.get("streed", {}) and "exact" in r]
            ratio = np.array([r["exact"]["time"] / r["streed"]["time"] for r in both])
            cpu_ratio = np.array([r["exact"]["cpu"] / r["streed"]["cpu"] for r in both])
            out.update(ratio_median=float(np.median(ratio)), ratio_worst=float(ratio.max()),
                       cpu_ratio_median=float(np.median(cpu_ratio)),
                       cpu_ratio_worst=float(cpu_ratio.max()))
    return out


def print_table(results):
    head = (f"{'cell':>20} {'n':>3} {'exact med':>9} {'worst':>8} {'cpu med':>8} {'cert':>6}"
            f" {'py/comp':>7} {'STreeD med':>10}"
            f" {'ex/ST med':>9} {'worst':>7} {'cpu ex/ST':>9} {'greedy med':>10}"
            f" {'gr above ex med/worst':>22} {'load':>10}")
    print(head)
    for res in results:
        s = res["summary"]

        def f(key, spec=".3f", s=s):
            return format(s[key], spec) if key in s else "-"
        print(f"{res['cell']['name']:>20} {res['problems']:>3} {f('exact_median'):>9} {f('exact_worst'):>8}"
              f" {f('exact_cpu_median'):>8}"
              f" {str(s.get('certified', '-')) + '/' + str(s.get('n', '-')):>6}"
              f" {f('python_over_compiled_median', '.2f'):>7} {f('streed_median'):>10}"
              f" {f('ratio_median', '.2f'):>9} {f('ratio_worst', '.2f'):>7}"
              f" {f('cpu_ratio_median', '.2f'):>9} {f('greedy_median'):>10}"
              f" {f('greedy_above_median', '.1%') + ' / ' + f('greedy_above_worst', '.1%'):>22}"
              f" {res['load_before']}-{res['load_after']:>4}")


def markdown_table(results):
    """The summary of every cell as a Markdown table (docs/exact_scaling.md)."""
    lines = ["| cell | problems | goal | exact median / worst (s) | exact CPU median / worst (s) "
             "| certified | Python sweeps / compiled (median) | STreeD median (s) "
             "| exact / STreeD, wall (median, worst) | exact / STreeD, CPU (median) "
             "| greedy median (s) | greedy above exact (median, worst) | load |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for res in results:
        s, cell = res["summary"], res["cell"]

        def f(key, spec=".3g", s=s):
            return format(s[key], spec) if key in s else "-"
        lines.append(
            f"| {cell['name']} | {res['problems']} | {cell['goal']} | {f('exact_median')} / "
            f"{f('exact_worst')} | {f('exact_cpu_median')} / {f('exact_cpu_worst')} | "
            f"{s.get('certified', '-')}/{s.get('n', '-')} | {f('python_over_compiled_median', '.2f')} | "
            f"{f('streed_median')} | {f('ratio_median', '.2f')}, {f('ratio_worst', '.2f')} | "
            f"{f('cpu_ratio_median', '.2f')} | {f('greedy_median')} | {f('greedy_above_median', '.1%')}, "
            f"{f('greedy_above_worst', '.1%')} | {res['load_before']}-{res['load_after']} |")
    return "\n".join(lines)


def depth_two_table(results):
    """The compiled depth-2 sweep against the depth-1 engine (``--methods exact depth-one``)."""
    lines = ["| cell | problems | CPU median / worst (s), depth-1 engine | CPU median / worst (s), "
             "depth-2 sweep | CPU ratio per problem (median, worst) | leaf LPs median / worst, depth-1 "
             "engine | leaf LPs median / worst, depth-2 sweep | certified | same objectives | load |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for res in results:
        s, cell = res["summary"], res["cell"]
        if "depth_one_cpu_median" not in s:
            continue

        def f(key, spec=".3g", s=s):
            return format(s[key], spec) if key in s else "-"
        cells = [cell["name"], str(res["problems"]),
                 f"{f('depth_one_cpu_median')} / {f('depth_one_cpu_worst')}",
                 f"{f('exact_cpu_median')} / {f('exact_cpu_worst')}",
                 f"{f('exact_over_depth_one_cpu_median', '.2f')}, "
                 f"{f('exact_over_depth_one_cpu_worst', '.2f')}",
                 f"{f('depth_one_lps_median', '.0f')} / {f('depth_one_lps_worst', '.0f')}",
                 f"{f('exact_lps_median', '.0f')} / {f('exact_lps_worst', '.0f')}",
                 f"{s.get('certified', '-')}/{s.get('n', '-')} ({s.get('depth_one_certified', '-')})",
                 str(s.get("depth_one_same_objective", "-")), f"{res['load_before']}-{res['load_after']}"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--cells", nargs="+", default=None, choices=[c.name for c in CELLS],
                        help="cells to run (default: all; --quick: the two 200x2 cells)")
    parser.add_argument("--problems", type=int, default=None,
                        help="problems per cell (default: each cell's family size; --quick: 5)")
    parser.add_argument("--first-seed", type=int, default=0,
                        help="seed of the first problem (default 0): e.g. 100 for a family no tuning saw")
    parser.add_argument("--time-limit", type=float, default=120.0, help="seconds per exact search")
    parser.add_argument("--streed-time-limit", type=float, default=None,
                        help="seconds per STreeD fit (default: --time-limit)")
    parser.add_argument("--methods", nargs="+", default=["exact", "greedy", "streed"],
                        choices=["exact", "python", "plain", "depth-one", "highs", "greedy", "greedy-highs",
                                 "streed"],
                        help="'python': the exact search again with the Python depth-1 sweeps; "
                             "'plain': again without the hinted and seeded depth-1 bounds; "
                             "'depth-one': again with the compiled depth-1 sweeps only (no "
                             "compiled depth-2 sweep); "
                             "'highs' / 'greedy-highs': the exact search / greedy again with every "
                             "leaf LP on HiGHS (the engine before the size rule, for cells above "
                             "1000 samples)")
    parser.add_argument("--quick", action="store_true", help="the small cells, 5 problems, 30 s limit")
    parser.add_argument("--out", default=None, help="write every row as JSON here")
    parser.add_argument("--markdown", action="store_true", help="also print the table as Markdown")
    parser.add_argument("--from-json", nargs="+", default=None,
                        help="print the tables of earlier --out files instead of running")
    args = parser.parse_args(argv)
    if args.from_json:
        for path in args.from_json:
            with open(path) as fh:
                saved = json.load(fh)
            print(f"# {path}: {saved['info'].get('command')}, {saved['info'].get('date')}")
            print(markdown_table(saved["results"]))
            print(depth_two_table(saved["results"]))
        return
    names = args.cells or (list(SMALL) if args.quick else [c.name for c in CELLS])
    time_limit = 30.0 if args.quick and args.time_limit == 120.0 else args.time_limit
    info = machine_info(command=" ".join(["python benchmarks/exact_scaling.py"] + (argv or sys.argv[1:])))
    print(f"# {info['date']} {info['cpu']}, {info['cores']} cores, load {info['load_average']}")
    warm_up()
    results = []
    for cell in CELLS:
        if cell.name not in names:
            continue
        problems = args.problems or (5 if args.quick else cell.problems)
        print(f"# {cell.name}: {problems} problems, goal: {cell.goal}", flush=True)
        results.append(run_cell(cell, problems, time_limit, args.methods, args.streed_time_limit,
                                args.first_seed))
    print_table(results)
    if args.markdown:
        print(markdown_table(results))
        if "depth-one" in args.methods:
            print(depth_two_table(results))
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(dict(info=info, results=results), fh, indent=1)


if __name__ == "__main__":
    main()
