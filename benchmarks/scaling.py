"""Scaling of method="greedy" against the exact search and the MILP.

The data is a cheap synthetic multi-state control law: states ``x`` uniform in
``[-1, 1]^p`` and, for output ``o``, a saturated nonlinear feedback

    u_o = clip(k_o . x + 0.5 * x_0 * x_{p-1} - 0.3 * x_{o mod p}^2, -1, 1) * s_o

with fixed gains ``k_o`` (``k_0 = (2, 1, 0.5, ...)``, ``k_1 = (-1, 1.5, ...)``)
and scales ``s = (1, 50)``: two actuators in different units that saturate in
different places, so each output alone would want a different partition. The
polynomial (degree 2) basis is used, ``split_penalty=1e-3``,
``coef_penalty=1e-4``.

Every fit goes through ``SymbolicTreeRegressor.fit`` with a fixed per-fit
``time_limit``; a method stopped by it reports its incumbent and, where it has
one, its proven gap. The MILP is only built when ``n_samples * 2**depth`` is
at most ``--milp-max-size`` (building a Pyomo model of 10^4 samples alone
takes minutes).

Parts:

* ``grid``: N in ``--ns``, features in ``--features``, depth in ``--depths``,
  outputs in ``--outputs``; greedy, exact and MILP.
* ``small``: problems the exact search solves to optimality (N in
  ``--small-ns``, features in ``--small-features``, depths in
  ``--small-depths``), greedy against it (``--small-methods``, default all): plain (``refine=None``), with
  ``refine="exact"`` (``refine_depth=2``: the exact lookahead, the threshold
  polish and, on these small problems, the exact completion; "greedy+exact")
  and with ``refine="milp"`` (the MILP started from the greedy tree,
  "greedy+milp"): the 5 % goal. Every greedy variant gets
  ``--greedy-time-limit``. Results are written to ``--out`` after every
  cell.
* ``goal``: 5000 samples of 6 features at depth 3 (the 5-minute goal), one
  and two outputs, for each of ``--goal-methods`` (default plain greedy).
* ``threads``: plain greedy with each of ``--threads-list`` (default 1
  and 2) on ``--threads-cells`` (N:p:depth:outputs, default 5000 samples of 6
  features at depth 3 with one and two outputs, and 10^5 samples of 6
  features at depth 3), every fit in a fresh Python process so that its peak
  resident memory (``ru_maxrss``) is its own: wall time, objective, leaves,
  leaf LPs, peak memory, and whether the tree is the one-thread tree
  (``export_text(precision=12)`` equal). ``greedy_time_limit`` applies.
* ``--time-limit-check`` (the part ``timecheck``): every method (exact,
  greedy, greedy+exact, greedy+milp, milp) through the estimator on the
  largest problems (``--check-cells``, default N = 10^4 samples of 6
  features at depth 3, one and two outputs, and the largest the MILP accepts
  there: depth 1, and 2000 samples at depth 3) with
  ``time_limit=--check-time-limit``; the fit's wall time is compared with
  ``1.5 * time_limit + 1 s`` (issue 12). The MILP is built whatever
  ``--milp-max-size`` says (its build must fit in the limit too); a fit its
  ``check_depth`` refuses before building is recorded as refused.

Usage::

    python benchmarks/scaling.py --out scaling.json --markdown
    python benchmarks/scaling.py --quick
    python benchmarks/scaling.py --time-limit-check --out timecheck.json --markdown
    python benchmarks/scaling.py --parts threads --out threads.json --markdown
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
import warnings

from _common import machine_info, make_law
from sklearn.exceptions import ConvergenceWarning

from sktree_symbolic import SymbolicTreeRegressor
from sktree_symbolic.methods import Greedy

GREEDY_VARIANTS = {"greedy": {}, "greedy+exact": {"refine": "exact"},
                   "greedy+milp": {"refine": "milp"}}
CHECK_METHODS = [("exact", {}), ("greedy", {}), ("greedy", {"refine": "exact"}),
                 ("greedy", {"refine": "milp"}), ("milp", {})]


def fit_one(method, X, y, depth, time_limit, keep_text=False, **extra):
    greedy = {k: extra.pop(k) for k in ("refine", "refine_depth") if k in extra}
    model = SymbolicTreeRegressor(max_depth=depth, basis="polynomial", split_penalty=1e-3,
                                  coef_penalty=1e-4, method=Greedy(**greedy) if greedy else method,
                                  time_limit=time_limit, **extra)
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        model.fit(X, y)
    label = method if not greedy.get("refine") else f"{method}+{greedy['refine']}"
    if "refine_depth" in greedy:
        label += f"(r={'D' if greedy['refine_depth'] is None else greedy['refine_depth']})"
    row = {
        "method": label,
        "time": time.perf_counter() - start,
        "objective": float(model.objective_),
        "gap": None if model.mip_gap_ is None else float(model.mip_gap_),
        "optimal": bool(model.is_optimal_),
        "status": model.solver_status_,
        "leaves": int(model.n_leaves_),
        "leaf_lps": model.solver_stats_.get("leaf_solves"),
    }
    if keep_text:
        row["_text"] = model.export_text(precision=12)
    return row


def _threads_fit(spec):
    """One greedy fit of ``spec`` (a dict) in this process; its row, with the peak memory."""
    X, y = make_law(spec["n"], spec["p"], spec["outputs"], seed=spec["n"] + spec["p"])
    data_mb = (X.nbytes + y.nbytes) / 2**20
    row = fit_one("greedy", X, y, spec["depth"], spec["time_limit"], keep_text=True,
                  n_jobs=spec["threads"])
    usage = resource.getrusage(resource.RUSAGE_SELF)
    # CPU seconds of the whole process (data, imports and fit): against the fit's wall time,
    # the parallelism the threads got, whatever else the machine runs.
    row.update(spec, data_mb=data_mb, tree=row.pop("_text"), peak_mb=usage.ru_maxrss / 1024,
               cpu_s=usage.ru_utime + usage.ru_stime)
    return row


def threads_part(cells, thread_counts, time_limit):
    """The ``threads`` part: every fit in a fresh process (module docstring)."""
    rows = []
    for n, p, depth, n_out in cells:
        first_tree = None
        for threads in thread_counts:
            spec = dict(n=n, p=p, depth=depth, outputs=n_out, threads=threads, time_limit=time_limit)
            out = subprocess.run([sys.executable, __file__, "--one-threads-fit", json.dumps(spec)],
                                 check=True, capture_output=True, text=True).stdout
            row = json.loads(out.strip().splitlines()[-1])
            tree = row.pop("tree")
            first_tree = tree if first_tree is None else first_tree
            row["same_tree"] = tree == first_tree
            print(f"{p:>2} {n:>6} {depth:>2} {n_out:>2} | threads {threads}: {row['time']:.1f} s, "
                  f"obj {row['objective']:.8g}, {row['leaves']} leaves, {row['leaf_lps']} leaf LPs, "
                  f"peak {row['peak_mb']:.0f} MB, same tree as threads={thread_counts[0]}: "
                  f"{row['same_tree']}", flush=True)
            rows.append(row)
    return rows


def markdown_threads(rows):
    lines = ["| N | features | depth | outputs | n_jobs | time (s) | process CPU (s) | objective | leaves "
             "| leaf LPs | peak memory (MB) | same tree |", "|" + "---|" * 12]
    for r in rows:
        cpu = f"{r['cpu_s']:.1f}" if "cpu_s" in r else "-"
        lines.append(f"| {r['n']} | {r['p']} | {r['depth']} | {r['outputs']} | {r['threads']} | "
                     f"{r['time']:.1f} | {cpu} | {r['objective']:.8g} | {r['leaves']} | {r['leaf_lps']} | "
                     f"{r['peak_mb']:.0f} | {'yes' if r['same_tree'] else 'no'} |")
    return "\n".join(lines)


def _cell(n, p, depth, n_out, methods, args):
    X, y = make_law(n, p, n_out, seed=n + p)
    rows = []
    for method, extra in methods:
        if "milp" in (method, extra.get("refine")) and n * 2**depth > args.milp_max_size:
            label = "milp" if method == "milp" else "greedy+milp"
            rows.append({"method": label, "status": "skipped"})
            continue
        limit = args.greedy_time_limit if method == "greedy" else args.time_limit
        rows.append(fit_one(method, X, y, depth, limit, **extra))
    return {"n": n, "features": p, "depth": depth, "outputs": n_out, "fits": rows}


def _print_cell(cell):
    head = f"{cell['features']:>2} {cell['n']:>6} {cell['depth']:>2} {cell['outputs']:>2} |"
    parts = []
    for r in cell["fits"]:
        if r["status"] == "skipped":
            parts.append(f"{r['method']}: skipped")
        else:
            gap = "-" if r["gap"] is None else f"{r['gap']:.3g}"
            parts.append(f"{r['method']}: {r['time']:.1f}s obj {r['objective']:.5g} "
                         f"gap {gap} ({r['status']})")
    print(head, " | ".join(parts), flush=True)


def time_limit_check(cells, time_limit):
    """Wall time of every method on ``cells`` against ``1.5 * time_limit + 1``."""
    allowed = 1.5 * time_limit + 1.0
    rows = []
    for n, p, depth, n_out in cells:
        X, y = make_law(n, p, n_out, seed=n + p)
        for method, extra in CHECK_METHODS:
            try:
                r = fit_one(method, X, y, depth, time_limit, **extra)
            except ValueError as exc:  # refused before building (check_depth): a result too
                label = method if not extra.get("refine") else f"{method}+{extra['refine']}"
                r = {"method": label, "time": None, "objective": None, "gap": None,
                     "status": "refused: " + str(exc).split(": ", 1)[0][:120]}
            except Exception as exc:  # any other failure is a result, not the end of the run
                label = method if not extra.get("refine") else f"{method}+{extra['refine']}"
                r = {"method": label, "time": None, "objective": None, "gap": None,
                     "status": f"error: {exc!r}"[:200]}
            r.update(n=n, features=p, depth=depth, outputs=n_out, time_limit=time_limit,
                     allowed=allowed, within=None if r["time"] is None else r["time"] <= allowed)
            rows.append(r)
            t = "-" if r["time"] is None else f"{r['time']:.2f}"
            verdict = {True: "ok", False: "OVER", None: "-"}[r["within"]]
            print(f"{p:>2} {n:>6} {depth:>2} {n_out:>2} | {r['method']:<13} {t:>7} s "
                  f"(allowed {allowed:.1f}) {verdict} {r['status']}", flush=True)
    return rows


def markdown_check(rows):
    out = ["| p | N | D | outputs | method | time_limit s | wall s | 1.5 T + 1 s | within | "
           "status | objective | gap |", "|" + "---|" * 12]
    for r in rows:
        t = "-" if r["time"] is None else f"{r['time']:.2f}"
        obj = "-" if r["objective"] is None else f"{r['objective']:.5g}"
        gap = "none" if r["gap"] is None else f"{r['gap']:.3g}"
        out.append(f"| {r['features']} | {r['n']} | {r['depth']} | {r['outputs']} | "
                   f"{r['method']} | {r['time_limit']:g} | {t} | {r['allowed']:.1f} | "
                   f"{ {True: 'yes', False: '**no**', None: '-'}[r['within']] } | {r['status']} | "
                   f"{obj} | {gap} |")
    return "\n".join(out)


def markdown(cells, title):
    methods = []
    for c in cells:
        for r in c["fits"]:
            if r["method"] not in methods:
                methods.append(r["method"])
    vs = any("vs_optimum" in r for c in cells for r in c["fits"])
    per = 4 if vs else 3
    head = "| p | N | D | outputs | " + " | ".join(
        f"{m} s | {m} objective | {m} gap" + (f" | {m} / opt - 1" if vs else "")
        for m in methods) + " |"
    out = [f"**{title}**", "", head, "|" + "---|" * (4 + per * len(methods))]
    for c in cells:
        by = {r["method"]: r for r in c["fits"]}
        cells_txt = []
        for m in methods:
            r = by.get(m)
            if r is None or r["status"] == "skipped":
                cells_txt += ["skipped", "-", "-"] + (["-"] if vs else [])
                continue
            gap = "none" if r["gap"] is None else f"{r['gap']:.3g}"
            end = "" if r["optimal"] or r["status"] not in ("time_limit", "maxTimeLimit") \
                else " (limit)"
            cells_txt += [f"{r['time']:.1f}{end}", f"{r['objective']:.5g}", gap]
            if vs:
                v = r.get("vs_optimum")
                cells_txt.append("-" if "vs_optimum" not in r else
                                 "(not solved)" if v is None else
                                 f"{100 * (v if abs(v) >= 5e-5 else 0.0):+.1f} %")
        out.append(f"| {c['features']} | {c['n']} | {c['depth']} | {c['outputs']} | "
                   + " | ".join(cells_txt) + " |")
    return "\n".join(out)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="a tiny grid (a smoke test)")
    parser.add_argument("--parts", nargs="+", default=["small", "goal", "grid"],
                        choices=["small", "goal", "grid", "timecheck", "threads"])
    parser.add_argument("--time-limit-check", action="store_true",
                        help="only the part 'timecheck': wall time vs 1.5 * time_limit + 1 s")
    parser.add_argument("--check-time-limit", type=float, default=10.0)
    parser.add_argument("--check-cells", nargs="+", default=["10000:6:3:1", "10000:6:3:2",
                                                             "10000:6:1:1", "2000:6:3:1"],
                        help="N:p:depth:outputs of the timecheck problems")
    parser.add_argument("--threads-cells", nargs="+", default=["5000:6:3:1", "5000:6:3:2", "100000:6:3:1"],
                        help="N:p:depth:outputs of the threads part")
    parser.add_argument("--threads-list", nargs="+", type=int, default=[1, 2])
    parser.add_argument("--one-threads-fit", default=None, help=argparse.SUPPRESS)
    parser.add_argument("--ns", nargs="+", type=int, default=[1000, 10000])
    parser.add_argument("--features", nargs="+", type=int, default=[1, 2, 6])
    parser.add_argument("--depths", nargs="+", type=int, default=[2, 3])
    parser.add_argument("--outputs", nargs="+", type=int, default=[1, 2])
    parser.add_argument("--small-ns", nargs="+", type=int, default=[60, 150])
    parser.add_argument("--small-features", nargs="+", type=int, default=[1, 2])
    parser.add_argument("--small-depths", nargs="+", type=int, default=[2, 3])
    parser.add_argument("--small-methods", nargs="+", choices=sorted(GREEDY_VARIANTS),
                        default=["greedy", "greedy+exact", "greedy+milp"])
    parser.add_argument("--time-limit", type=float, default=30.0,
                        help="per-fit time limit of the exact search and the MILP")
    parser.add_argument("--greedy-time-limit", type=float, default=300.0)
    parser.add_argument("--goal-methods", nargs="+", default=["greedy"],
                        choices=sorted(GREEDY_VARIANTS))
    parser.add_argument("--milp-max-size", type=int, default=4000,
                        help="largest n_samples * 2**depth for which the MILP is built")
    parser.add_argument("--out", default=None, help="write the results as JSON here")
    parser.add_argument("--markdown", action="store_true")
    args = parser.parse_args(argv)
    if args.one_threads_fit:
        print(json.dumps(_threads_fit(json.loads(args.one_threads_fit))))
        return
    if args.time_limit_check:
        args.parts = ["timecheck"]
    if args.quick:
        args.ns, args.features, args.depths, args.outputs = [200], [1, 2], [2], [1, 2]
        args.small_ns, args.time_limit, args.parts = [40], 5.0, ["small", "grid"]
    SymbolicTreeRegressor()  # imports outside the timings
    result = {"machine": machine_info(), "args": vars(args)}
    all_methods = [("greedy", {}), ("exact", {}), ("milp", {})]
    if "small" in args.parts:
        print("== greedy against the exact optimum (p n D outputs) ==")
        cells = []
        for n in args.small_ns:
            for p in args.small_features:
                for depth in args.small_depths:
                    for n_out in args.outputs:
                        cell = _cell(n, p, depth, n_out, [("exact", {})] + [
                            ("greedy", GREEDY_VARIANTS[m]) for m in args.small_methods], args)
                        ex = cell["fits"][0]
                        for r in cell["fits"][1:]:
                            r["vs_optimum"] = (r["objective"] / ex["objective"] - 1
                                               if ex["optimal"] else None)
                        _print_cell(cell)
                        cells.append(cell)
                        result["small"] = cells
                        if args.out:
                            with open(args.out, "w") as fh:
                                json.dump(result, fh, indent=1)
        result["small"] = cells
    if "goal" in args.parts:
        print("== goal: greedy, 5000 samples, 6 features, depth 3 ==")
        result["goal"] = []
        for n_out in args.outputs:
            cell = _cell(5000, 6, 3, n_out,
                         [("greedy", GREEDY_VARIANTS[m]) for m in args.goal_methods], args)
            _print_cell(cell)
            result["goal"].append(cell)
            if args.out:
                with open(args.out, "w") as fh:
                    json.dump(result, fh, indent=1)
    if "grid" in args.parts:
        print(f"== grid (exact/MILP time limit {args.time_limit:g} s) ==")
        result["grid"] = []
        for n in args.ns:
            for p in args.features:
                for depth in args.depths:
                    for n_out in args.outputs:
                        cell = _cell(n, p, depth, n_out, all_methods, args)
                        _print_cell(cell)
                        result["grid"].append(cell)
                        if args.out:  # keep partial results of a long run
                            with open(args.out, "w") as fh:
                                json.dump(result, fh, indent=1)
    if "timecheck" in args.parts:
        print(f"== time limit check (time_limit {args.check_time_limit:g} s) ==")
        cells = [tuple(int(v) for v in c.split(":")) for c in args.check_cells]
        result["timecheck"] = time_limit_check(cells, args.check_time_limit)
    if "threads" in args.parts:
        print(f"== greedy threads (time limit {args.greedy_time_limit:g} s) ==")
        cells = [tuple(int(v) for v in c.split(":")) for c in args.threads_cells]
        result["threads"] = threads_part(cells, args.threads_list, args.greedy_time_limit)
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(result, fh, indent=1)
    if args.markdown and "threads" in result:
        print("\n" + markdown_threads(result["threads"]))
    if args.markdown and "timecheck" in result:
        print("\n" + markdown_check(result["timecheck"]))
    if args.markdown:
        for part, title in (("small", "Against the optimum"), ("goal", "Goal"),
                            ("grid", "Grid")):
            if part in result:
                print("\n" + markdown(result[part], title))


if __name__ == "__main__":
    main()
