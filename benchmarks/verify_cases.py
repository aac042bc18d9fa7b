"""Certify learned tree laws against their linear MPC: DC-DC converter and double integrator.

For each case (:func:`sktree_symbolic.verify.dcdc_converter`, N = 10, and
:func:`sktree_symbolic.verify.double_integrator`, N = 5):

1. the MPC's feasible set and its critical regions (:func:`explicit_mpc`);
2. labels: the MPC's QP (HiGHS) at the feasible states of a ``--grid`` x
   ``--grid`` grid of the state box;
3. the law: ``SymbolicTreeRegressor(max_depth=2, basis="linear",
   clip_bounds=<input bounds>)``, fitted with the package's default method;
4. the worst-case error ``max |u_tree - u_MPC|`` over the feasible set, by the
   LPs over (region, piece) pairs, by one MILP per direction with both laws
   in the hull encoding and by the KKT MILP with active-set binaries; the
   maximising state replayed (tree ``predict`` against the QP solved there);
5. brute force: the largest error on a ``--check-grid`` grid of feasible
   states (QP labels), which must not exceed the certificate;
6. the certified region of attraction: a contractive core about the closed
   loop's equilibrium (:func:`certify_region`) grown by backward
   reachability, its area against the MPC's feasible set and the law's
   empirical safe region, 10^5 states sampled from it and simulated, and the
   refutation of the law with its equilibrium leaf's gain times 1.5;
7. with ``--tighten d ...`` (DC-DC only): the same law learned from the labels
   of the MPC with ``x1`` tightened to ``[d, 0.2 - d]``, certified against the
   original MPC (issue 25's "labels from a tightened MPC");
8. with ``--refit-rounds R``: the loop of fit, certify and refit
   (:func:`refit_until_certified`) on the MPC's feasible set, for at most R
   fits, the counterexamples weighted by each ``--refit-weight``, starting
   from the labels of each ``--refit-tighten d`` (0: the MPC's own labels;
   DC-DC only for d > 0); every round's law gets the region certificate of
   step 6.

Times are wall-clock seconds of each step on this machine (load average
recorded). Usage::

    python benchmarks/verify_cases.py --out docs/verify_cases.json
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
from _common import machine_info

from sktree_symbolic import SymbolicTreeRegressor
from sktree_symbolic.verify import (
    QPError,
    dcdc_converter,
    double_integrator,
    explicit_mpc,
    nudge_into_leaf,
    refit_until_certified,
    worst_case_error,
)
from sktree_symbolic.verify.certify import as_law
from sktree_symbolic.verify.polytope import Polytope
from sktree_symbolic.verify.region import (
    backward_reachable,
    certify_region,
    check_contraction,
    closed_loop_equilibrium,
    contractive_set,
    gauge,
)


def grid_in(poly, k):
    box = poly.bounding_box()
    axes = [np.linspace(lo, hi, k) for lo, hi in box]
    X = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, poly.n)
    return X[np.all(X @ poly.H.T <= poly.h + 1e-12, axis=1)]


def qp_labels(mpc, X):
    U, failed = [], 0
    for x in X:
        try:
            U.append(mpc.control(x))
        except QPError:
            failed += 1
            U.append(np.full(mpc.n_inputs, np.nan))
    return np.array(U), failed


def run_case(name, mpc, args):
    rec = {"case": name, "horizon": mpc.horizon, "qp_rows": mpc.n_constraints}
    t = time.perf_counter()
    ex = explicit_mpc(mpc)
    rec["explicit_seconds"] = time.perf_counter() - t
    rec["critical_regions"] = len(ex.regions)
    rec["feasible_area"] = ex.domain.volume()
    rec["box_area"] = mpc.state_constraints.volume()
    X = grid_in(ex.domain, args.grid)
    t = time.perf_counter()
    U, failed = qp_labels(mpc, X)
    rec["label_seconds"] = time.perf_counter() - t
    rec["label_states"], rec["label_qp_failures"] = len(X), failed
    ok = ~np.isnan(U[:, 0])
    lo, hi = mpc.input_constraints.bounding_box()[0]
    t = time.perf_counter()
    law = SymbolicTreeRegressor(max_depth=2, basis="linear", clip_bounds=(lo, hi)).fit(X[ok], U[ok, 0])
    rec["fit_seconds"] = time.perf_counter() - t
    rec["tree"] = law.export_text()
    for method in ("enumerate", "milp", "kkt"):
        t = time.perf_counter()
        cert = worst_case_error(law, mpc, explicit=ex, method=method)
        rec[f"wce_{method}_seconds"] = time.perf_counter() - t
        rec[f"wce_{method}"] = cert.value
    rec["wce_gap"] = cert.gap
    rec["wce_state"] = cert.state.tolist()
    rec["wce_leaf"], rec["wce_direction"] = cert.leaf, cert.direction
    x = nudge_into_leaf(law, cert.state, cert.leaf)
    rec["wce_replay"] = float(abs(law.predict(x[None])[0] - mpc.control(x)[0]))
    rec["wce_total_seconds_with_cover"] = rec["explicit_seconds"] + rec["wce_enumerate_seconds"]
    Xc = grid_in(ex.domain, args.check_grid)
    t = time.perf_counter()
    Uc, failed = qp_labels(mpc, Xc)
    good = ~np.isnan(Uc[:, 0])
    err = np.abs(law.predict(Xc[good]) - Uc[good, 0])
    rec["check_states"], rec["check_qp_failures"] = len(Xc), failed
    rec["check_grid_max_error"] = float(err.max())
    rec["check_seconds"] = time.perf_counter() - t
    region, drawing = region_case(mpc, law, ex, args)
    rec.update(region)
    if args.figure and drawing is not None:
        figure(args.figure.replace("{case}", name), mpc, law, ex, *drawing)
    return rec, law, ex


def tight_dcdc(mpc, delta):
    """The DC-DC MPC with ``x1`` tightened to ``[delta, 0.2 - delta]``."""
    from sktree_symbolic.verify import LinearMPC
    from sktree_symbolic.verify.cases import DCDC_A, DCDC_B

    return LinearMPC(DCDC_A, DCDC_B, mpc.Q, mpc.R, horizon=mpc.horizon,
                     state_constraints=[(delta, 0.2 - delta), (0.0, 7.0)], input_constraints=[(0.0, 1.0)],
                     terminal_set="lqr", x_ref=mpc.x_ref, u_ref=mpc.u_ref)


def tightened_case(ex, delta, args):
    """The DC-DC law learned from a tightened MPC's labels, certified against the original MPC."""
    mpc = ex.mpc
    tight = tight_dcdc(mpc, delta)
    rec = {"case": f"dcdc_converter, labels from x1 in [{delta}, {0.2 - delta}]"}
    X = grid_in(tight.feasible_set(), args.grid)
    U, failed = qp_labels(tight, X)
    ok = ~np.isnan(U[:, 0])
    rec["label_states"], rec["label_qp_failures"] = len(X), failed
    t = time.perf_counter()
    law = SymbolicTreeRegressor(max_depth=2, basis="linear", clip_bounds=(0.0, 1.0)).fit(X[ok], U[ok, 0])
    rec["fit_seconds"] = time.perf_counter() - t
    rec["tree"] = law.export_text()
    t = time.perf_counter()
    cert = worst_case_error(law, mpc, explicit=ex)
    rec["wce_enumerate_seconds"], rec["wce_enumerate"] = time.perf_counter() - t, cert.value
    region, _ = region_case(mpc, law, ex, args)
    rec.update(region)
    return rec


def refit_case(name, ex, delta, weight, args):
    """The fit, certify and refit loop from the labels of the MPC (tightened by ``delta``)."""
    mpc = ex.mpc
    labeller = tight_dcdc(mpc, delta) if delta else mpc
    X = grid_in(labeller.feasible_set() if delta else ex.domain, args.grid)
    U, _ = qp_labels(labeller, X)
    ok = ~np.isnan(U[:, 0])
    lo, hi = mpc.input_constraints.bounding_box()[0]
    est = SymbolicTreeRegressor(max_depth=2, basis="linear", clip_bounds=(lo, hi))
    t = time.perf_counter()
    res = refit_until_certified(est, mpc, X[ok], U[ok, 0], region=ex.domain, rounds=args.refit_rounds,
                                counterexample_weight=weight, explicit=ex)
    rec = {"case": f"{name}, refit loop", "labels_tightened_by": delta, "counterexample_weight": weight,
           "loop_seconds": time.perf_counter() - t, "certified_invariant": res.certified, "rounds": []}
    for k, r in enumerate(res.rounds):
        row = {"round": k, "train_states": r.n_train,
               "max_invariance_violation": float(r.invariance.violations.max()),
               "counterexamples_found": len(r.counterexamples), "label_failures": r.label_failures,
               "worst_case_error": r.worst_case.value, "worst_case_gap": r.worst_case.gap,
               "round_seconds": r.seconds, "tree": r.estimator.export_text()}
        region, _ = region_case(mpc, r.estimator, ex, args)
        row.update({key: region.get(key) for key in (
            "region_fraction_of_feasible_set", "region_fraction_of_safe_region",
            "safe_fraction_of_feasible_set",
            "region_seconds", "backward_polytopes", "region_grid_states_unsafe", "samples_leaving_region",
            "samples_breaking_constraints", "region")})
        rec["rounds"].append(row)
    return rec


def simulate(law, mpc, X, steps):
    """Closed-loop runs from the rows of X: (keeps the state constraints, final states)."""
    Xs = mpc.state_constraints
    ok = np.ones(len(X), dtype=bool)
    x = X.copy()
    for _ in range(steps):
        ok &= np.all(x @ Xs.H.T <= Xs.h + 1e-9, axis=1)
        u = law.predict(x).reshape(len(x), -1)
        x = x @ mpc.A.T + u @ mpc.B.T
    return ok, x


def sample_union(union, box, rng, k):
    """k states drawn uniformly from the union (rejection from the state box)."""
    out, have = [], 0
    while have < k:
        Z = rng.uniform(box[:, 0], box[:, 1], (4 * k, box.shape[0]))
        Z = Z[union.member(Z)]
        out.append(Z)
        have += len(Z)
    return np.vstack(out)[:k]


def region_case(mpc, law, ex, args):
    """The certified region: a contractive core about the closed loop's equilibrium, grown backwards."""
    rec = {}
    lawp = as_law(law)
    X, U = mpc.state_constraints, mpc.input_constraints
    t = time.perf_counter()
    eq = closed_loop_equilibrium(lawp, mpc.A, mpc.B, X)
    if not eq:
        rec["region"] = "the closed loop has no equilibrium in X"
        return rec, None
    c, piece = eq[0]
    rec["equilibrium"] = c.tolist()
    Acl = mpc.A + mpc.B @ piece.C
    H = np.vstack([X.H, U.H @ piece.C])
    h = np.concatenate([X.h - X.H @ c, U.h - U.H @ (piece.C @ c + piece.d)])
    shape0 = contractive_set(Acl, Polytope(H, h), args.rate)
    shape = Polytope(shape0.H, shape0.h + shape0.H @ c)
    core = certify_region(lawp, mpc.A, mpc.B, shape, c, args.rate, X)
    rec["core_seconds"] = time.perf_counter() - t
    if core is None:
        rec["region"] = "no scaling of the contractive shape certifies"
        return rec, None
    rec["core_scale"], rec["core_area"] = core.scale, core.region.volume()
    rec["core_milps"] = core.certificate.n_programs * core.n_checks
    t = time.perf_counter()
    union = backward_reachable(lawp, mpc.A, mpc.B, core.region, X, steps=args.back_steps)
    rec["backward_seconds"] = time.perf_counter() - t
    rec["backward_polytopes"], rec["backward_complete"] = len(union.polytopes), union.complete
    rec["region_seconds"] = rec["core_seconds"] + rec["backward_seconds"]
    # areas on a grid of the state box
    box = X.bounding_box()
    axes = [np.linspace(lo, hi, args.area_grid) for lo, hi in box]
    G = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, X.n)
    inK = np.all(G @ ex.domain.H.T <= ex.domain.h + 1e-12, axis=1)
    mem = union.member(G)
    ok, final = simulate(law, mpc, G, args.sim_steps)
    safe = ok & (np.linalg.norm(final - c, axis=1) < 1e-6 * max(1.0, np.abs(c).max()))
    rec["area_grid"] = args.area_grid
    rec["region_fraction_of_feasible_set"] = float((mem & inK).sum() / inK.sum())
    rec["region_fraction_of_safe_region"] = float((mem & safe).sum() / max(safe.sum(), 1))
    rec["safe_fraction_of_feasible_set"] = float((safe & inK).sum() / inK.sum())
    rec["core_fraction_of_feasible_set"] = float(core.region.volume() / ex.domain.volume())
    rec["region_grid_states_unsafe"] = int((mem & ~safe).sum())
    # soundness: states sampled from the certified region stay in it, keep X, and the core's gauge falls;
    # every state of the region is safe in the simulated closed loop
    rng = np.random.default_rng(0)
    S = sample_union(union, box, rng, args.samples)
    ok1, _ = simulate(law, mpc, S, 1)
    nxt = S @ mpc.A.T + law.predict(S).reshape(len(S), -1) @ mpc.B.T
    rec["samples"] = len(S)
    out = np.flatnonzero(~union.member(nxt))  # then checked with the 1e-9 tolerance of contains
    rec["samples_leaving_region"] = int(sum(not union.contains(nxt[i]) for i in out))
    rec["samples_breaking_constraints"] = int((~ok1).sum())
    Sc = S[np.all(S @ core.region.H.T <= core.region.h, axis=1)]
    nc = Sc @ mpc.A.T + law.predict(Sc).reshape(len(Sc), -1) @ mpc.B.T
    rec["core_samples"] = len(Sc)
    falls = gauge(core.region, c, nc) <= args.rate * gauge(core.region, c, Sc) + 1e-9
    rec["core_samples_not_decreasing"] = int((~falls).sum())
    # a law perturbed on purpose: the equilibrium leaf's gain times 1.5, refuted on the core
    bad = lawp.scaled_leaf(piece.label[0], 1.5)
    refuted = check_contraction(bad, mpc.A, mpc.B, core.region, c, args.rate)
    rec["perturbed_refuted"] = not refuted.certified
    if not refuted.certified:
        x = nudge_into_leaf(bad, refuted.counterexample, refuted.leaf)
        x1 = mpc.A @ x + mpc.B @ np.atleast_1d(bad.predict(x[None])[0])
        rec["perturbed_counterexample"] = x.tolist()
        rec["perturbed_margin"] = float(refuted.margins.max())
        rec["perturbed_replayed_margin"] = float(gauge(core.region, c, x1[None])[0]
                                                 - args.rate * gauge(core.region, c, x[None])[0])
    return rec, (core, union, G, safe, refuted, bad)


def figure(path, mpc, law, ex, core, union, G, safe, refuted, bad):
    """The certified region over the MPC's feasible set, with the perturbed law's counterexample."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon

    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    ax.scatter(G[safe, 0], G[safe, 1], s=1, color="0.8", label="law's empirical safe region (grid)")
    for i, P in enumerate(union.polytopes):
        V = P.vertices()
        if len(V) >= 3:
            V = V[np.argsort(np.arctan2(*(V - V.mean(0)).T[::-1]))]
            ax.add_patch(Polygon(V, closed=True, color="tab:blue", alpha=0.35, lw=0,
                                 label="certified: reaches the core" if i == 0 else None))
    V = core.region.vertices()
    V = V[np.argsort(np.arctan2(*(V - V.mean(0)).T[::-1]))]
    ax.add_patch(Polygon(V, closed=True, fill=False, color="tab:green", lw=2,
                         label=f"certified core (gauge falls by {core.rate})"))
    V = ex.domain.vertices()
    V = V[np.argsort(np.arctan2(*(V - V.mean(0)).T[::-1]))]
    ax.add_patch(Polygon(V, closed=True, fill=False, color="k", lw=1.5, label="MPC's feasible set"))
    if not refuted.certified:
        x = refuted.counterexample
        ax.plot(*x, "rx", ms=10, mew=2, label="counterexample of the perturbed law")
    ax.plot(*core.centre, "k+", ms=10)
    box = mpc.state_constraints.bounding_box()
    pad = 0.03 * (box[:, 1] - box[:, 0])
    ax.set_xlim(box[0, 0] - pad[0], box[0, 1] + pad[0])
    ax.set_ylim(box[1, 0] - pad[1], box[1, 1] + pad[1])
    ax.set_xlabel("x1")
    ax.set_ylabel("x2")
    ax.legend(loc="best", fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grid", type=int, default=41)
    parser.add_argument("--check-grid", type=int, default=201)
    parser.add_argument("--rate", type=float, default=0.95)
    parser.add_argument("--back-steps", type=int, default=10)
    parser.add_argument("--area-grid", type=int, default=201)
    parser.add_argument("--sim-steps", type=int, default=300)
    parser.add_argument("--samples", type=int, default=100_000)
    parser.add_argument("--out", default=None)
    parser.add_argument("--figure", default=None, help="path of the figure; {case} is the case's name")
    parser.add_argument("--cases", nargs="*", default=["dcdc_converter", "double_integrator"])
    parser.add_argument("--tighten", nargs="*", type=float, default=[])
    parser.add_argument("--refit-rounds", type=int, default=0)
    parser.add_argument("--refit-weight", nargs="*", type=float, default=[1.0])
    parser.add_argument("--refit-tighten", nargs="*", type=float, default=[0.0])
    args = parser.parse_args()
    out = {"machine": machine_info(), "cases": []}
    presets = {"dcdc_converter": dcdc_converter, "double_integrator": double_integrator}
    for name in args.cases:
        rec, _, ex = run_case(name, presets[name](), args)
        out["cases"].append(rec)
        print(json.dumps(rec, indent=1, default=float))
        if name == "dcdc_converter":
            for delta in args.tighten:
                rec = tightened_case(ex, delta, args)
                out["cases"].append(rec)
                print(json.dumps(rec, indent=1, default=float))
        if args.refit_rounds:
            for delta in args.refit_tighten if name == "dcdc_converter" else [0.0]:
                for weight in args.refit_weight:
                    rec = refit_case(name, ex, delta, weight, args)
                    out["cases"].append(rec)
                    print(json.dumps(rec, indent=1, default=float))
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(out, fh, indent=1, default=float)


if __name__ == "__main__":
    main()
