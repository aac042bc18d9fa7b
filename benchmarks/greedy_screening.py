"""Greedy fit with and without screening of the candidate splits (`screen_splits`).

Two parts.

``--parts goal`` (the default): the goal cell of ``scaling.py`` (5000 samples
of 6 features, depth 3, the polynomial basis, ``split_penalty=1e-3``,
``coef_penalty=1e-4``, one and two outputs, the same data as ``scaling.py
--parts goal``), fitted by ``method="greedy"`` with the default
``screen_splits=16`` and with ``screen_splits=None`` (every thinned candidate
scored by its leaf LPs), no time limit, in the same run: wall time,
objective, leaves.

``--parts family`` (issue 28, item 13): a family of saturated control laws,
``u = g x_1 + a . x + b max(x_0 - 0.2, 0) + c x_0 x_{p-1}`` with random
``g, a, b, c`` per seed, ``p`` in ``--features``, clean or with Gaussian noise
(5 % of ``u``'s standard deviation), censored (``y = clip(u, lo, hi)`` at
random quantiles, 3-30 % of the targets at each bound, fitted with
``clip_bounds=(lo, hi)``) or not (``y = u``), ``--n`` samples, depth
``--depth``, ``--basis`` (linear by default). Each problem is fitted three ways in the same
run: ``old`` (the least-squares screen of one round that greedy used before
issue 28, reproduced here by patching ``greedy._candidates``), ``new`` (the
default ``screen_splits=16``: the absolute-error screen with widening
rounds) and ``none`` (``screen_splits=None``). Every row, then per variant
the median and the worst of ``objective / objective(none)`` and of
the process CPU time ``cpu / cpu(none)`` (wall time is in the rows; on a
shared machine CPU time is the steadier measure).

``--parts noise``: the widening rounds' worst case, 5000 samples of 6
features with a pure-noise target, the quadratic basis, depth 3,
``split_penalty=0.02``: no split pays for itself, so the root stays a leaf,
and the new screen scores every candidate before saying so.

Usage::

    python benchmarks/greedy_screening.py [--parts goal family] [--out greedy_screening.json]
        [--markdown] [--table-from greedy_screening.json]
"""

import argparse
import json
import statistics
import time
import warnings
from contextlib import contextmanager

import numpy as np
from _common import machine_info, make_law

from sktree_symbolic import SymbolicTreeRegressor
from sktree_symbolic.methods import Greedy
from sktree_symbolic.solvers import greedy
from sktree_symbolic.solvers._screen import split_scores


def _old_candidates(search, mask, screen):
    """The screen before issue 28: the ``screen`` best candidates by least squares, one round."""
    (found,) = _new_candidates(search, mask, None)
    if screen is None or int(mask.sum()) <= greedy.SCREEN_MIN_SAMPLES or not found:
        return [found]
    lp = search.leaves.leaf_problem
    ranked = []
    for index, (_, rows, _, n_left, _) in enumerate(found):
        scores = split_scores(lp.Phi, lp.Y, lp.sample_weight, lp.output_weight, rows, n_left)
        ranked += [(float(v), index, j) for j, v in enumerate(scores)]
    keep = sorted(ranked)[:screen]
    return [[(f, rows, thr, nl, np.array(sorted(j for _, i, j in keep if i == index), dtype=int))
             for index, (f, rows, thr, nl, _) in enumerate(found)
             if any(i == index for _, i, _ in keep)]]


_new_candidates = greedy._candidates


@contextmanager
def old_screen():
    greedy._candidates = _old_candidates
    try:
        yield
    finally:
        greedy._candidates = _new_candidates


def noise_part():
    """The guarantee's worst case: pure noise, where no split pays ``split_penalty``."""
    rng = np.random.default_rng(0)
    X, y = rng.uniform(-1, 1, size=(5000, 6)), rng.normal(size=5000)
    rows = []
    for label, screen, old in (("old", 16, True), ("new", 16, False), ("none", None, False)):
        seconds, cpu, model = fit(X, y, screen, old, max_depth=3, basis="polynomial",
                                  split_penalty=0.02, coef_penalty=1e-4)
        row = dict(screen=label, seconds=seconds, cpu_seconds=cpu, objective=model.objective_,
                   leaves=int(model.n_leaves_))
        print(row, flush=True)
        rows.append(row)
    return rows


def family_law(n, p, seed, noisy, censored):
    """States, targets and clip bounds (``None`` if uncensored) of one family problem."""
    rng = np.random.default_rng([seed, p])
    X = rng.uniform(-1.0, 1.0, size=(n, p))
    g, b, c = rng.uniform(2.0, 5.0), rng.uniform(0.5, 1.5), rng.uniform(-0.5, 0.5)
    a = rng.uniform(-0.5, 0.5, size=p)
    u = g * X[:, min(1, p - 1)] + X @ a + b * np.maximum(X[:, 0] - 0.2, 0) + c * X[:, 0] * X[:, p - 1]
    if noisy:
        u = u + 0.05 * np.std(u) * rng.normal(size=n)
    if not censored:
        return X, u, None
    lo, hi = np.quantile(u, [rng.uniform(0.03, 0.3), 1 - rng.uniform(0.03, 0.3)])
    return X, np.clip(u, lo, hi), (float(lo), float(hi))


def fit(X, y, screen, old=False, **params):
    model = SymbolicTreeRegressor(method=Greedy(screen_splits=screen), **params)
    start, cpu = time.perf_counter(), time.process_time()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if old:
            with old_screen():
                model.fit(X, y)
        else:
            model.fit(X, y)
    return time.perf_counter() - start, time.process_time() - cpu, model


def goal_part():
    rows = []
    for n_out in (1, 2):
        X, y = make_law(5000, 6, n_out, seed=5006)
        for label, screen, old in (("old", 16, True), ("new", 16, False), ("none", None, False)):
            seconds, cpu, model = fit(X, y, screen, old, max_depth=3, basis="polynomial",
                                      split_penalty=1e-3, coef_penalty=1e-4)
            row = dict(outputs=n_out, screen=label, seconds=seconds, cpu_seconds=cpu,
                       objective=model.objective_, leaves=int(model.n_leaves_))
            print(row, flush=True)
            rows.append(row)
    return rows


def family_part(args):
    rows = []
    for p in args.features:
        for censored in (True, False):
            for noisy in (False, True):
                for seed in range(args.seeds):
                    X, y, bounds = family_law(args.n, p, seed, noisy, censored)
                    at_bounds = 0.0 if bounds is None else float(np.mean((y <= bounds[0]) | (y >= bounds[1])))
                    for label, screen, old in (("old", 16, True), ("new", 16, False),
                                               ("none", None, False)):
                        seconds, cpu, model = fit(X, y, screen, old, max_depth=args.depth,
                                                  basis=args.basis, split_penalty=1e-3,
                                                  coef_penalty=1e-4, clip_bounds=bounds)
                        row = dict(features=p, censored=censored, at_bounds=at_bounds, noisy=noisy,
                                   seed=seed, screen=label, seconds=seconds, cpu_seconds=cpu,
                                   objective=model.objective_, leaves=int(model.n_leaves_))
                        print(row, flush=True)
                        rows.append(row)
    return rows


def summary(rows):
    """Per variant and data kind: median and worst ratios to the unscreened fit."""
    key = ("features", "censored", "noisy", "seed")
    none = {tuple(r[k] for k in key): r for r in rows if r["screen"] == "none"}
    out = []
    for censored in (True, False):
        for label in ("old", "new"):
            sel = [r for r in rows if r["screen"] == label and r["censored"] == censored]
            obj = [r["objective"] / none[tuple(r[k] for k in key)]["objective"] for r in sel]
            sec = [r["cpu_seconds"] / none[tuple(r[k] for k in key)]["cpu_seconds"] for r in sel]
            out.append(dict(censored=censored, screen=label, problems=len(sel),
                            objective_ratio_median=statistics.median(obj),
                            objective_ratio_worst=max(obj),
                            above_none_by_1pct=sum(v > 1.01 for v in obj),
                            cpu_ratio_median=statistics.median(sec),
                            cpu_ratio_worst=max(sec),
                            cpu_seconds_total=sum(r["cpu_seconds"] for r in sel)))
        sel = [r for r in rows if r["screen"] == "none" and r["censored"] == censored]
        out.append(dict(censored=censored, screen="none", problems=len(sel),
                        cpu_seconds_total=sum(r["cpu_seconds"] for r in sel)))
    return out


def per_problem(rows):
    """One row per family problem: objective, leaves and CPU time of old / new / none."""
    key = ("features", "censored", "noisy", "seed")
    by = {}
    for r in rows:
        by.setdefault(tuple(r[k] for k in key), {})[r["screen"]] = r
    out = []
    for k, fits in by.items():
        row = dict(zip(key, k, strict=True), at_bounds=fits["none"]["at_bounds"])
        for label in ("old", "new", "none"):
            row[f"objective {label}"] = fits[label]["objective"]
        for label in ("old", "new", "none"):
            row[f"leaves {label}"] = fits[label]["leaves"]
        for label in ("old", "new", "none"):
            row[f"cpu s {label}"] = fits[label]["cpu_seconds"]
        out.append(row)
    return out


def markdown(rows, columns):
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for r in rows:
        cells = []
        for c in columns:
            v = r.get(c, "")
            cells.append(f"{v:.4g}" if isinstance(v, float) else str(v))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def print_tables(result):
    if "goal" in result:
        print(markdown(result["goal"], ["outputs", "screen", "seconds", "cpu_seconds", "objective",
                                        "leaves"]))
        print()
    if "noise" in result:
        print(markdown(result["noise"], ["screen", "seconds", "cpu_seconds", "objective", "leaves"]))
        print()
    if "family" in result:
        table = per_problem(result["family"])
        print(markdown(table, list(table[0])))
        print()
        print(markdown(result["summary"], list(result["summary"][0])))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--parts", nargs="+", default=["goal"], choices=["goal", "family", "noise"])
    parser.add_argument("--features", type=int, nargs="+", default=[2, 4, 6])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--n", type=int, default=4000)
    parser.add_argument("--depth", type=int, default=3)
    parser.add_argument("--basis", default="linear")
    parser.add_argument("--out", default=None)
    parser.add_argument("--markdown", action="store_true")
    parser.add_argument("--table-from", default=None,
                        help="print the markdown tables of a saved --out file and stop")
    args = parser.parse_args()
    if args.table_from:
        with open(args.table_from) as fh:
            result = json.load(fh)
        print_tables(result)
        return
    result = {"machine": machine_info()}
    if "goal" in args.parts:
        result["goal"] = goal_part()
    if "family" in args.parts:
        result["family"] = family_part(args)
        result["summary"] = summary(result["family"])
    if "noise" in args.parts:
        result["noise"] = noise_part()
    result["machine_end"] = machine_info()
    if args.markdown:
        print_tables(result)
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(result, fh, indent=2)


if __name__ == "__main__":
    main()
