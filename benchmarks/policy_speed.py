"""Time per control action of the paper's reactor law: MPC, predict, generated Python and C.

Fits the paper's reactor tree once (``isothermal_cstr``, 50 grid states,
``max_depth=2``, ``basis="paper"``, penalties 2e-4, ``coef_bound=100``,
``prediction_bounds=(-1000, 1000)``) and measures, in one run:

1. one IPOPT solve of the MPC (warm-started, median over ``--n-mpc`` states);
2. ``model.predict`` on one sample (shape (1, 1));
3. the generated Python function ``to_python()`` on one state (a list);
4. the compiled C function ``to_c()`` called through ctypes on one state
   (``CompiledC.__call__``: copy into a ctypes buffer + the call), and the
   raw ctypes call on a prepared buffer;
5. ``TreePolicy`` (python and c backends) on a numpy state, as the closed
   loop calls it;
6. the C batch entry point and ``predict`` on ``--n-batch`` states;
7. with ``--safety-law PATH`` (a pickled ``ImitationReport`` of the quadcopter,
   e.g. the ``held_out_law_*.pkl`` of ``benchmarks/case_studies.py --held-out``'s
   store): that law plain and inside ``SafetyAugmentedPolicy`` (its options per
   row), one action each on ``--n-states`` states of the law's box, as a
   closed loop calls it (the augmented law keeps its plan from call to call).

Per-action figures are the best of ``--repeat`` rounds of the median time of
one call over ``--n-states`` random states in the training range (a
``timeit`` loop per state set; the loop overhead is subtracted). The paper
reports 2.27e-5 s per action for its tree; our goals are <= 1 us for the
generated Python, <= 0.5 us for the C through ctypes, < 20 ms for the C
batch on 10**6 states and < 0.3 s for ``predict`` on 10**6 states.

Usage::

    python benchmarks/policy_speed.py --out policy_speed.json
"""

from __future__ import annotations

import argparse
import ctypes
import json
import statistics
import time
import timeit

import numpy as np
from _common import machine_info


def _machine():
    from sktree_symbolic.export import find_c_compiler

    return machine_info(numpy=np.__version__, compiler=find_c_compiler())


def per_call(fn, args, repeat, number=None):
    """Seconds per call of ``fn(a)`` over ``args``: best of ``repeat`` rounds, overhead removed."""
    def loop(f):
        def run():
            for a in args:
                f(a)
        return run

    def noop(a):
        return None

    number = max(1, 20000 // len(args)) if number is None else number
    best = min(timeit.repeat(loop(fn), number=number, repeat=repeat))
    base = min(timeit.repeat(loop(noop), number=number, repeat=repeat))
    return max(best - base, 0.0) / (number * len(args))


def batch_time(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times), statistics.median(times)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--n-states", type=int, default=200, help="states for per-action timings")
    parser.add_argument("--n-mpc", type=int, default=50, help="MPC solves to time")
    parser.add_argument("--n-batch", type=int, default=10**6, help="states for batch timings")
    parser.add_argument("--repeat", type=int, default=5, help="timing rounds (best is kept)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default=None, help="write the results as JSON here")
    parser.add_argument("--safety-law", default=None,
                        help="a pickled ImitationReport of the quadcopter: time its law plain and augmented")
    args = parser.parse_args(argv)
    if args.safety_law:
        return safety_speed(args)

    from sktree_symbolic import SymbolicTreeRegressor
    from sktree_symbolic.export import compile_c, compile_python
    from sktree_symbolic.mpc import generate_dataset, grid_states, isothermal_cstr, uniform_states

    case = isothermal_cstr()
    data = generate_dataset(case.controller, grid_states(case.state_bounds, 50), progress=False)
    t0 = time.perf_counter()
    model = SymbolicTreeRegressor(max_depth=2, basis="paper", split_penalty=2e-4, coef_penalty=2e-4,
                                  coef_bound=100, prediction_bounds=(-1000, 1000)).fit(data.X, data.U)
    fit_time = time.perf_counter() - t0
    print(model.export_text())

    states = uniform_states(case.state_bounds, args.n_states, random_state=args.seed)
    lists = [[float(v) for v in x] for x in states]
    rows = [x.reshape(1, -1) for x in states]

    # 1. MPC, warm-started along the random states (as in benchmarks/mpc_speed.py).
    mpc = case.controller
    mpc.solve(states[0], warm_start=False)
    mpc.reset()
    mpc_times = [mpc.solve(x, warm_start=True).solve_time for x in states[: args.n_mpc]]
    results = {"mpc_solve_s": statistics.median(mpc_times)}

    # 2-5. one action
    results["predict_one_s"] = per_call(model.predict, rows[:50], args.repeat)
    law_py = compile_python(model.to_python())
    results["python_s"] = per_call(law_py, lists, args.repeat)
    law_c = compile_c(model.to_c())
    results["c_ctypes_s"] = per_call(law_c, lists, args.repeat)
    fn = law_c.function
    buffers = [(ctypes.c_double * 1)(*x) for x in lists]
    results["c_ctypes_raw_s"] = per_call(fn, buffers, args.repeat)
    results["policy_python_s"] = per_call(model.as_policy("python"), list(states), args.repeat)
    results["policy_c_s"] = per_call(model.as_policy("c"), list(states), args.repeat)

    # agreement on the per-action states and the training data
    check = np.vstack([data.X, states])
    ref = model.predict(check).ravel()
    results["max_abs_diff_python"] = float(
        max(abs(law_py(list(x)) - r) for x, r in zip(check, ref, strict=True)))
    results["max_abs_diff_c"] = float(np.max(np.abs(law_c.predict(check) - ref)))

    # 6. batches
    big = uniform_states(case.state_bounds, args.n_batch, random_state=args.seed + 1)
    law_c.predict(big[:1000])
    results["c_batch_s"], results["c_batch_median_s"] = batch_time(lambda: law_c.predict(big), args.repeat)
    model.predict(big[:1000])
    results["predict_batch_s"], results["predict_batch_median_s"] = batch_time(
        lambda: model.predict(big), args.repeat)

    paper = 2.27e-5
    table = [
        ("MPC solve (IPOPT, warm start, median)", results["mpc_solve_s"], None),
        ("predict, one sample", results["predict_one_s"], None),
        ("generated Python, one state (list)", results["python_s"], 1e-6),
        ("compiled C via ctypes, one state (CompiledC.__call__)", results["c_ctypes_s"], 0.5e-6),
        ("compiled C, raw ctypes call on a prepared buffer", results["c_ctypes_raw_s"], None),
        ("TreePolicy(backend='python'), numpy state", results["policy_python_s"], None),
        ("TreePolicy(backend='c'), numpy state", results["policy_c_s"], None),
        (f"C batch entry point, {args.n_batch} states", results["c_batch_s"], 20e-3),
        (f"predict, {args.n_batch} states", results["predict_batch_s"], 0.3),
    ]
    print(f"fit: {fit_time:.1f} s; paper: {paper:.3g} s per action")
    print(f"{'what':58s} {'time':>12s} {'vs paper':>10s} {'goal':>10s} {'met':>4s}")
    for name, value, goal in table:
        ratio = f"{paper / value:.3g}x" if "states" not in name else ""
        goal_txt = f"{goal:.3g} s" if goal else ""
        met = ("yes" if value <= goal else "NO") if goal else ""
        print(f"{name:58s} {value:12.3e} {ratio:>10s} {goal_txt:>10s} {met:>4s}")
    print(f"max |python - predict| = {results['max_abs_diff_python']:.3g}, "
          f"max |C - predict| = {results['max_abs_diff_c']:.3g}")
    results.update(machine=_machine(), fit_time_s=fit_time, n_batch=args.n_batch,
                   n_states=args.n_states, paper_s=paper, tree=model.export_text())
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(results, fh, indent=2)
        print(f"wrote {args.out}")
    return results


#: the augmented laws timed by --safety-law (the options benchmarks/case_studies.py ranks)
SAFETY_OPTIONS = [dict(initial="law", points_per_step=4), dict(initial="mpc", points_per_step=4),
                  dict(initial="mpc", points_per_step=4, plan_steps=30),
                  dict(initial="mpc", points_per_step=4, plan_steps=20),
                  dict(initial="mpc", cost_decrease=True, points_per_step=4)]


def safety_speed(args):
    """Time per action of a quadcopter law, plain and in ``SafetyAugmentedPolicy``."""
    import pickle

    from sktree_symbolic.mpc import SafetyAugmentedPolicy, law_of, quadcopter, uniform_states

    with open(args.safety_law, "rb") as fh:
        report = pickle.load(fh)  # noqa: S301 - the user's own store
    case = quadcopter()
    box = case.law_bounds
    mid, half = box.mean(axis=1), (box[:, 1] - box[:, 0]) / 4  # the law's hypercube: the box halved
    states = list(uniform_states(np.column_stack([mid - half, mid + half]), args.n_states,
                                 random_state=args.seed))
    plain = law_of(report.estimator)
    rows = [("plain law (ChannelPolicy, generated Python)", per_call(plain, states, args.repeat), None)]
    for opts in SAFETY_OPTIONS:
        law = SafetyAugmentedPolicy(plain, case.controller, **opts)
        law(states[0])  # the first call of a run (the MPC solve with initial="mpc") is not timed
        rows.append((f"SafetyAugmentedPolicy(**{opts})", per_call(law, states, args.repeat, number=1),
                     law.size(report.parameters)["total"]))
    print(f"{'what':72s} {'s per action':>12s} {'parameters':>10s}")
    for name, t, size in rows:
        print(f"{name:72s} {t:12.3e} {size if size is not None else report.parameters:>10}")
    results = dict(machine=_machine(), n_states=args.n_states, law=args.safety_law,
                   rows=[dict(what=n, seconds=t, parameters=p) for n, t, p in rows])
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(results, fh, indent=2)
        print(f"wrote {args.out}")
    return results


if __name__ == "__main__":
    main()
