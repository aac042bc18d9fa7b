"""Speed of the MPC data module on the paper's reactor.

Measures, for ``sktree_symbolic.mpc.isothermal_cstr()``:

1. IPOPT solve time per state (median and max) over ``--n-states`` states
   drawn uniformly at random (seeded), solved cold (each from the fixed
   initial guess) and warm-started (each from the previous state's solution,
   in the random order drawn);
2. dataset throughput of ``generate_dataset`` (labelled states per second)
   with 1 and 2 joblib jobs on ``--n-dataset`` Latin-hypercube states
   (median and best of ``--repeats`` calls), after
   one untimed call that starts the worker pool (the first call's time, pool
   start included, is reported too); the states are solved in sorted order,
   warm-started within chunks of ``--chunk-size``;
3. the closed loop from x0 = 0.75 (dt = 0.1 min, 5 min): x(5), IAE and the
   time per control action.

4. engines (``--sections engines``): labels per second of ``generate_dataset``
   on ``--engine-case`` (default the Van de Vusse CSTR, 6 law inputs, on the
   law box of ``benchmarks/case_studies.py``) with 1 joblib job, 2 loky jobs
   and a 2-worker ``dask.distributed.LocalCluster`` (processes, one thread
   each), each after one untimed call, in ``--engine-repeats`` rounds in
   which the engines take turns; the cluster's overhead against loky;
   the cost of ``store=`` (a fresh store against none) and of a resumed run
   with half of the chunk files deleted (it solves only those).

The paper (Mitrai, "Discovering interpretable piecewise nonlinear model
predictive control laws via symbolic decision trees") reports 6.3e-2 s per
MPC solve; our goals are a median under 2 ms and at least 800 labelled states
per second with 2 jobs.

Usage::

    python benchmarks/mpc_speed.py --out mpc_speed.json
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time

import numpy as np
from _common import machine_info, timed


def _machine():
    import casadi
    import joblib
    import scipy

    info = machine_info(casadi=casadi.__version__, joblib=joblib.__version__,
                        scipy=scipy.__version__, numpy=np.__version__)
    info["load_average_at_start"] = list(info.pop("load_average") or [])
    return info


def bench_solves(case, n_states, seed):
    from sktree_symbolic.mpc import uniform_states

    states = uniform_states(case.state_bounds, n_states, random_state=seed)
    mpc = case.controller
    mpc.solve(states[0], warm_start=False)  # build the solver, untimed
    out = {}
    for mode in ("cold", "warm"):
        mpc.reset()
        results = [mpc.solve(x, warm_start=(mode == "warm")) for x in states]
        t = np.array([r.solve_time for r in results])
        it = np.array([r.iterations for r in results])
        out[mode] = {
            "n_states": n_states,
            "median_s": float(np.median(t)),
            "mean_s": float(np.mean(t)),
            "max_s": float(np.max(t)),
            "median_iterations": float(np.median(it)),
            "max_iterations": int(np.max(it)),
            "n_failed": int(sum(not r.success for r in results)),
        }
    return out


def bench_dataset(case, n_dataset, repeats, chunk_size, seed):
    from sktree_symbolic.mpc import generate_dataset, latin_hypercube_states

    states = latin_hypercube_states(case.state_bounds, n_dataset, random_state=seed)
    out = {}
    reference = None
    for n_jobs in (1, 2):
        t0 = time.perf_counter()
        first = generate_dataset(case.controller, states, n_jobs=n_jobs, progress=False,
                                 chunk_size=chunk_size)
        first_wall = time.perf_counter() - t0
        walls = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            data = generate_dataset(case.controller, states, n_jobs=n_jobs, progress=False,
                                    chunk_size=chunk_size)
            walls.append(time.perf_counter() - t0)
        if reference is None:
            reference = data
        identical = bool(np.array_equal(reference.U, data.U) and np.array_equal(first.U, data.U))
        med = statistics.median(walls)
        best = min(walls)
        out[f"n_jobs={n_jobs}"] = {
            "n_states": n_dataset,
            "chunk_size": chunk_size,
            "repeats": repeats,
            "first_call_s": first_wall,
            "median_wall_s": med,
            "best_wall_s": best,
            "states_per_s": n_dataset / med,
            "best_states_per_s": n_dataset / best,
            "first_call_states_per_s": n_dataset / first_wall,
            "median_solve_s": float(np.median(data.solve_time)),
            "n_failed": data.n_failed,
            "identical_to_serial": identical,
        }
    return out


def bench_closed_loop(case):
    from sktree_symbolic.mpc import simulate_closed_loop

    t0 = time.perf_counter()
    sim = simulate_closed_loop(case.system, case.controller, case.x0, dt=0.1, t_final=5.0)
    wall = time.perf_counter() - t0
    return {
        "dt": 0.1,
        "t_final": 5.0,
        "x_final": float(sim.x[-1, 0]),
        "abs_error_final": float(abs(sim.x[-1, 0] - 0.6)),
        "iae": sim.iae,
        "median_action_s": float(np.median(sim.action_time)),
        "max_action_s": float(np.max(sim.action_time)),
        "wall_s": wall,
    }


VDV_LAW_BOX = [[0.3, 1.3], [0.3, 0.9], [110.0, 140.0], [100.0, 140.0], [5.0, 100.0], [-8500.0, 0.0]]


def bench_engines(case_name, n_states, chunk_size, repeats, seed):
    import shutil
    import tempfile

    from distributed import Client, LocalCluster

    from sktree_symbolic.mpc import cases, generate_dataset, latin_hypercube_states

    case = getattr(cases, case_name)()
    box = VDV_LAW_BOX if case_name == "van_de_vusse_cstr" else case.state_bounds
    states = latin_hypercube_states(box, n_states, random_state=seed)
    mpc = case.controller
    out = {"case": case_name, "n_states": n_states, "chunk_size": chunk_size, "repeats": repeats}

    engines = {"1 job": dict(n_jobs=1), "2 loky jobs": dict(n_jobs=2, backend="loky"),
               "2-worker LocalCluster": dict(backend="dask")}
    walls = {k: [] for k in engines}
    data = {}
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            Client(cluster):
        for kw in engines.values():  # untimed: worker pools start, solvers are built
            generate_dataset(mpc, states, progress=False, chunk_size=chunk_size, **kw)
        # the engines take turns in every round, so that a change of load hits them alike
        for _ in range(repeats):
            for key, kw in engines.items():
                data[key], wall, _ = timed(lambda kw=kw: generate_dataset(
                    mpc, states, progress=False, chunk_size=chunk_size, **kw))
                walls[key].append(wall)
    serial = data["1 job"]
    for key in engines:
        med, best = statistics.median(walls[key]), min(walls[key])
        out[key] = {"walls_s": walls[key], "median_wall_s": med, "best_wall_s": best,
                    "labels_per_s": n_states / med, "best_labels_per_s": n_states / best,
                    "n_failed": data[key].n_failed,
                    "identical_to_serial": bool(np.array_equal(data[key].U, serial.U))}
    out["cluster_overhead_vs_loky"] = (out["2-worker LocalCluster"]["median_wall_s"]
                                       / out["2 loky jobs"]["median_wall_s"] - 1.0)
    out["cluster_overhead_vs_loky_best"] = (out["2-worker LocalCluster"]["best_wall_s"]
                                            / out["2 loky jobs"]["best_wall_s"] - 1.0)

    tmp = tempfile.mkdtemp(prefix="mpc_speed_store_")
    try:
        store = os.path.join(tmp, "labels")
        stored, wall, _ = timed(lambda: generate_dataset(mpc, states, n_jobs=1, progress=False,
                                                       chunk_size=chunk_size, store=store))
        chunks = sorted(f for f in os.listdir(store) if f.startswith("chunk-"))
        for f in chunks[::2]:
            os.remove(os.path.join(store, f))
        resumed, resume_wall, _ = timed(lambda: generate_dataset(mpc, states, n_jobs=1, progress=False,
                                                               chunk_size=chunk_size, store=store))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    base = out["1 job"]["median_wall_s"]
    out["store"] = {
        "fresh_store_wall_s": wall, "store_overhead_vs_1_job": wall / base - 1.0,
        "n_chunks": len(chunks), "chunks_deleted": len(chunks[::2]),
        "resume_chunks_solved": resumed.n_chunks_solved, "resume_wall_s": resume_wall,
        "resume_fraction_of_full": resume_wall / base,
        "identical_to_serial": bool(np.array_equal(stored.U, serial.U)
                                    and np.array_equal(resumed.U, serial.U)),
    }
    return out


def print_engines(r):
    print(f"\nLabels per second, {r['case']}, {r['n_states']} Latin-hypercube states, "
          f"chunk_size={r['chunk_size']}, {r['repeats']} rounds (engines in turn), one untimed call each")
    print(f"{'engine':<24} {'labels/s':>9} {'best labels/s':>14} {'median wall s':>14} {'identical':>10}")
    for key in ("1 job", "2 loky jobs", "2-worker LocalCluster"):
        e = r[key]
        print(f"{key:<24} {e['labels_per_s']:>9.1f} {e['best_labels_per_s']:>14.1f} "
              f"{e['median_wall_s']:>14.2f} {str(e['identical_to_serial']):>10}")
    print(f"cluster overhead against loky: {100 * r['cluster_overhead_vs_loky']:+.1f} % (medians), "
          f"{100 * r['cluster_overhead_vs_loky_best']:+.1f} % (best)")
    s = r["store"]
    print(f"store: fresh {s['fresh_store_wall_s']:.2f} s ({100 * s['store_overhead_vs_1_job']:+.1f} % "
          f"against 1 job without); {s['chunks_deleted']} of {s['n_chunks']} chunks deleted, the resume "
          f"solved {s['resume_chunks_solved']} in {s['resume_wall_s']:.2f} s "
          f"({100 * s['resume_fraction_of_full']:.0f} % of a full run); "
          f"identical: {s['identical_to_serial']}")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n-states", type=int, default=200, help="states for the per-solve timing")
    parser.add_argument("--n-dataset", type=int, default=2000, help="states for the throughput")
    parser.add_argument("--repeats", type=int, default=5, help="timed dataset calls per n_jobs")
    parser.add_argument("--chunk-size", type=int, default=100, help="generate_dataset chunk_size")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="mpc_speed.json", help="path of the JSON report")
    parser.add_argument("--sections", default="solves,dataset,closed_loop,engines",
                        help="comma-separated parts to run")
    parser.add_argument("--engine-case", default="van_de_vusse_cstr", help="case of the engines part")
    parser.add_argument("--engine-states", type=int, default=200, help="states of the engines part")
    parser.add_argument("--engine-chunk", type=int, default=20, help="chunk_size of the engines part")
    parser.add_argument("--engine-repeats", type=int, default=3, help="timed rounds of the engines")
    args = parser.parse_args(argv)
    sections = set(args.sections.split(","))

    from sktree_symbolic.mpc import isothermal_cstr

    case = isothermal_cstr()
    report = {"machine": _machine(), "command": " ".join([os.path.basename(sys.executable)] + sys.argv),
              "paper_s_per_solve": 6.3e-2}
    if "solves" in sections:
        report["solves"] = bench_solves(case, args.n_states, args.seed)
    if "dataset" in sections:
        report["dataset"] = bench_dataset(case, args.n_dataset, args.repeats, args.chunk_size, args.seed)
    if "closed_loop" in sections:
        report["closed_loop"] = bench_closed_loop(case)
    if "engines" in sections:
        report["engines"] = bench_engines(args.engine_case, args.engine_states, args.engine_chunk,
                                          args.engine_repeats, args.seed)
    report["load_average_at_end"] = list(os.getloadavg())

    m = report["machine"]
    print(f"Machine: {m['cpu']}, {m['cores']} cores; Python {m['python']}, CasADi {m['casadi']}; {m['date']}")
    print("Load average (1, 5, 15 min) at start: {:.2f} {:.2f} {:.2f}; at end: {:.2f} {:.2f} {:.2f}".format(
        *m["load_average_at_start"], *report["load_average_at_end"]))
    if "solves" in report:
        print(f"\nIPOPT solve time per state, isothermal CSTR, {args.n_states} uniform random states")
        print(f"{'start':<6} {'median ms':>10} {'mean ms':>9} {'max ms':>8} "
              f"{'med it':>7} {'max it':>7} {'failed':>7}")
        for mode, r in report["solves"].items():
            print(f"{mode:<6} {r['median_s'] * 1e3:>10.3f} {r['mean_s'] * 1e3:>9.3f} "
                  f"{r['max_s'] * 1e3:>8.3f} {r['median_iterations']:>7.0f} {r['max_iterations']:>7d} "
                  f"{r['n_failed']:>7d}")
        print("(paper: 63 ms per solve)")
    if "dataset" in report:
        print(f"\nDataset throughput, {args.n_dataset} Latin-hypercube states, chunk_size={args.chunk_size}")
        print(f"{'jobs':<5} {'median states/s':>16} {'best states/s':>14} {'median wall s':>14} "
              f"{'1st call s':>11} {'identical':>10}")
        for key, r in report["dataset"].items():
            print(f"{key.split('=')[1]:<5} {r['states_per_s']:>16.0f} {r['best_states_per_s']:>14.0f} "
                  f"{r['median_wall_s']:>14.3f} {r['first_call_s']:>11.3f} "
                  f"{str(r['identical_to_serial']):>10}")
        print(f"(median and best of {args.repeats} timed calls after the first; the first call "
              "starts the joblib worker pool)")
    if "closed_loop" in report:
        cl = report["closed_loop"]
        print(f"\nClosed loop from 0.75, dt=0.1 min, 5 min: x(5) = {cl['x_final']:.6f} "
              f"(|x - 0.6| = {cl['abs_error_final']:.2e}), IAE = {cl['iae']:.4f}, "
              f"action median {cl['median_action_s'] * 1e3:.3f} ms, max {cl['max_action_s'] * 1e3:.3f} ms")
    if "engines" in report:
        print_engines(report["engines"])

    with open(args.out, "w") as fh:
        json.dump(report, fh, indent=2)
    print(f"\nWrote {args.out}")


if __name__ == "__main__":
    main()
