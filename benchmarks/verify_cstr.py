"""Certify an invariant box of the exothermic CSTR's sampled closed loop under a learned tree law.

The law: ``SymbolicTreeRegressor(max_depth=2, basis=<--basis>, coef_penalty=1e-4,
method="greedy", clip_bounds=(0, 2))`` (the case study's settings) fitted on the
labels of the case's nonlinear MPC (IPOPT, :func:`sktree_symbolic.mpc.exothermic_cstr`)
at a ``--grid`` x ``--grid`` grid of its state box ``|x - x_e| <= 0.2``. The
certificate: :func:`sktree_symbolic.verify.largest_invariant_box`, the largest
``c +- s (0.2 - |c - x_e|)`` proven invariant, ``c`` the closed loop's own
equilibrium (400 simulated periods from ``x_e``), under the sampled closed loop (period 2,
input held) by interval branch and bound on the one-step map with the integration
error enclosed; then ``--samples`` states drawn from the certified box are simulated
one period (RK4, 64 substeps) and must stay in it. Usage::

    python benchmarks/verify_cstr.py --out cstr.json
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
from _common import machine_info

from sktree_symbolic import SymbolicTreeRegressor
from sktree_symbolic.mpc import exothermic_cstr
from sktree_symbolic.mpc.data import grid_states
from sktree_symbolic.verify import exothermic_cstr_rhs, largest_invariant_box, simulate_sampled


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grid", type=int, default=21)
    parser.add_argument("--basis", default="linear")
    parser.add_argument("--steps", type=int, default=8)
    parser.add_argument("--substeps", type=int, default=8)
    parser.add_argument("--min-width", type=float, default=1e-3)
    parser.add_argument("--samples", type=int, default=100_000)
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    case = exothermic_cstr()
    xe = case.setpoint
    rec = {"machine": machine_info(), "grid": args.grid, "basis": args.basis}
    X = grid_states(case.state_bounds, args.grid)
    t = time.perf_counter()
    U, keep = [], []
    for x in X:
        try:
            U.append(float(np.ravel(case.controller(x))[0]))
            keep.append(True)
        except Exception:  # an IPOPT failure: the state is left out, counted
            keep.append(False)
    keep = np.array(keep)
    rec["label_seconds"], rec["label_states"], rec["label_failures"] = (
        time.perf_counter() - t, len(X), int((~keep).sum()))
    law = SymbolicTreeRegressor(max_depth=2, basis=args.basis, coef_penalty=1e-4, method="greedy",
                                clip_bounds=(0.0, 2.0)).fit(X[keep], np.array(U))
    rec["tree"] = law.export_text()
    f, x, u = exothermic_cstr_rhs()
    # the box is centred on the closed loop's own equilibrium (a tree law does not hit x_e exactly):
    # 400 sampled steps from x_e, converged when the last step moves less than 1e-10
    c = xe[None].copy()
    for _ in range(400):
        c, last = simulate_sampled(law, f, x, u, c, case.dt), c
    rec["equilibrium"], rec["equilibrium_step"] = c[0].tolist(), float(np.abs(c - last).max())
    c = c[0]
    # the sampled closed loop's Jacobian there (central differences): no box about c is invariant
    # when its infinity norm exceeds 1
    e = 1e-6
    J = np.column_stack([(simulate_sampled(law, f, x, u, (c + e * d)[None], case.dt)[0]
                          - simulate_sampled(law, f, x, u, (c - e * d)[None], case.dt)[0]) / (2 * e)
                         for d in np.eye(2)])
    rec["jacobian"], rec["jacobian_inf_norm"] = J.tolist(), float(np.abs(J).sum(axis=1).max())
    rec["jacobian_spectral_radius"] = float(np.abs(np.linalg.eigvals(J)).max())
    half = 0.2 - np.abs(c - xe)  # inside the state box
    rec["box_half_widths_at_scale_1"] = half.tolist()
    # the parallelotope shape: the real Jordan basis of J (columns of unit length), where J's
    # infinity norm is its spectral radius (real eigenvalues) or |a| + |b| (a +- ib)
    lam, vec = np.linalg.eig(J)
    V = np.column_stack([vec[:, 0].real, vec[:, 0].imag]) if np.iscomplexobj(lam) and abs(lam[0].imag) > 0 \
        else vec.real
    V = V / np.linalg.norm(V, axis=0)
    rec["shape"] = V.tolist()
    rec["shape_jacobian_inf_norm"] = float(np.abs(np.linalg.solve(V, J @ V)).sum(axis=1).max())
    zhalf = np.full(2, np.min(half / np.abs(V).sum(axis=1)))  # c + V z inside the state box at s = 1
    for name, kwargs, widths in (("box", {}, half), ("parallelotope", {"shape": V}, zhalf)):
        t = time.perf_counter()
        s, cert, failed = largest_invariant_box(law, f, x, u, c, widths, case.dt, steps=args.steps,
                                                substeps=args.substeps, min_width=args.min_width, **kwargs)
        r = {"seconds": time.perf_counter() - t, "largest_certified_scale": s,
             "half_widths": (s * widths).tolist()}
        if cert is not None:
            r["sub_boxes_enclosed"] = cert.n_boxes
            rng = np.random.default_rng(0)
            Z = rng.uniform(cert.box[:, 0], cert.box[:, 1], (args.samples, 2))
            S = Z if name == "box" else c + Z @ V.T
            nxt = simulate_sampled(law, f, x, u, S, case.dt)
            Zn = nxt if name == "box" else (nxt - c) @ np.linalg.inv(V).T
            r["samples"] = args.samples
            r["samples_leaving"] = int(np.any((Zn < cert.box[:, 0] - 1e-12) | (Zn > cert.box[:, 1] + 1e-12),
                                              axis=1).sum())
            r["area"] = float(np.prod(cert.box[:, 1] - cert.box[:, 0]) * abs(np.linalg.det(V if kwargs else
                                                                                          np.eye(2))))
            r["area_fraction_of_state_box"] = r["area"] / 0.4 ** 2
        if failed is not None:
            r["failed_scale_box"] = failed.box.tolist()
            cx, und = failed.counterexample, failed.undecided
            r["failed_counterexample"] = None if cx is None else cx.tolist()
            r["failed_undecided"] = None if und is None else und.tolist()
        rec[name] = r
    print(json.dumps(rec, indent=1, default=float))
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(rec, fh, indent=1, default=float)


if __name__ == "__main__":
    main()
