"""The case-study laws on emulated Cortex-M cores: flash, stack, worst path, certified error.

    python benchmarks/embedded.py                 # every case, target and dtype; markdown tables
    python benchmarks/embedded.py --case van_de_vusse_cstr --target cortex-m4 --json out.json
    python benchmarks/embedded.py --closed-loop   # closed-loop loss of the float64, float, q15, q31 laws
    python benchmarks/embedded.py --check-bounds  # the certified bounds against 10^6 states per law

The laws are the ones the case studies stored, ``docs/case_studies/<case>/law.py``
(``to_python()`` of the fitted tree): each is parsed back into a
``SymbolicTreeRegressor`` with the case's basis and input clipping, checked
equal to the stored function on 20 000 states of the case's box, then
measured with :func:`sktree_symbolic.embedded.measure` (``arm-none-eabi-gcc
-Os``, ``qemu-system-arm``) on random states of the box plus one per leaf.
"""

from __future__ import annotations

import argparse
import ast
import importlib.util
import json
import sys
import time
from pathlib import Path

import numpy as np
import sympy

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import machine_info  # noqa: E402

from sktree_symbolic import SymbolicTreeRegressor  # noqa: E402
from sktree_symbolic._tree import Leaf, Split, SymbolicTree  # noqa: E402
from sktree_symbolic.embedded import TARGETS, measure  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CASES = ("double_integrator", "exothermic_cstr", "van_de_vusse_cstr")
#: (dtype, layout) per target; the table layout is the one for large laws' flash
BUILDS = {"cortex-m4": (("float", "unrolled"), ("float", "table"), ("q15", "unrolled"), ("q15", "table"),
                        ("q31", "unrolled")),
          "cortex-m3": (("float", "unrolled"), ("float", "table"), ("q15", "unrolled"), ("q15", "table"),
                        ("q31", "unrolled")),
          "cortex-m0plus": (("q15", "unrolled"), ("q15", "table"), ("q31", "unrolled"), ("float", "unrolled"),
                            ("float", "table"))}


def _leaf_values(stmts, syms):
    """The outputs of a leaf block: ``u0 = ...; return (...)`` or ``return expr``."""
    env = {f"x{j}": s for j, s in enumerate(syms)}
    assigned = {}
    for st in stmts:
        if isinstance(st, ast.Assign):
            assigned[st.targets[0].id] = sympy.sympify(ast.unparse(st.value), locals=env)
        elif isinstance(st, ast.Return):
            if assigned:
                return [assigned[k] for k in sorted(assigned, key=lambda k: int(k[1:]))]
            return [sympy.sympify(ast.unparse(st.value), locals=env)]
    raise ValueError("leaf without a return")


def load_case_law(case):
    """``(model, box)``: the stored law of ``case`` as an estimator, and the case's state box."""
    folder = ROOT / "docs" / "case_studies" / case
    results = json.loads((folder / "results.json").read_text())
    box = np.array(results["data"]["box"], dtype=float)
    params = results["tree_params"]
    source = (folder / "law.py").read_text()
    fn = next(n for n in ast.parse(source).body if isinstance(n, ast.FunctionDef) and n.name == "control_law")
    p = box.shape[0]
    syms = [sympy.Symbol(f"x{j}", real=True) for j in range(p)]
    doc = ast.get_docstring(fn)
    clip = []
    for line in doc.splitlines():
        if "clipped to [" in line:
            lo, hi = line.split("[", 1)[1].rstrip("]").split(",")
            clip.append((float(lo), float(hi)))
    body = [st for st in fn.body if isinstance(st, (ast.If, ast.Assign, ast.Return))]
    top = [st for st in body if isinstance(st, ast.If) and not ast.unparse(st.test).startswith("x0 != x0")]
    n_out = len(clip) if clip else 1
    # a fitted estimator with the case's basis; its tree is replaced by the stored one
    rng = np.random.default_rng(0)
    Xd = rng.uniform(box[:, 0], box[:, 1], (40, p))
    Yd = rng.normal(size=(40, n_out)) if n_out > 1 else rng.normal(size=40)
    model = SymbolicTreeRegressor(max_depth=0, basis=params["basis"],
                                  clip_bounds=clip or None).fit(Xd, Yd)
    basis = [sympy.expand(e) for e in model.basis_.expressions(syms)]

    def coef_of(exprs):
        rows = []
        for e in exprs:
            poly = sympy.Poly(sympy.expand(e), *syms)
            rows.append([float(poly.coeff_monomial(b)) for b in basis])
        return np.array(rows)

    def build(stmts):
        st = stmts[0] if isinstance(stmts[0], ast.If) else None
        if st is None:
            return Leaf(samples=np.zeros(0, dtype=int), coef=coef_of(_leaf_values(stmts, syms)))
        test = st.test
        feature = int(test.left.id[1:])
        threshold = float(ast.literal_eval(test.comparators[0]))
        # to_python writes the right branch (x >= t) first
        return Split(feature, threshold, left=build(st.orelse), right=build(st.body))

    root = build(top) if top else Leaf(samples=np.zeros(0, dtype=int), coef=coef_of(
        _leaf_values([st for st in body if not isinstance(st, ast.If)], syms)))
    model.tree_ = SymbolicTree(root, n_out, len(basis), p)
    # the reconstruction must be the stored law
    spec = importlib.util.spec_from_file_location(f"law_{case}", folder / "law.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    S = np.random.default_rng(1).uniform(box[:, 0], box[:, 1], (20_000, p))
    ref = np.array([np.atleast_1d(mod.control_law(list(s))) for s in S]).reshape(len(S), -1)
    got = np.asarray(model.predict(S)).reshape(len(S), -1)
    if not np.allclose(got, ref, rtol=1e-12, atol=1e-9 * np.abs(ref).max()):
        raise RuntimeError(f"{case}: the reconstructed law differs from law.py by {np.abs(got - ref).max()}")
    return model, box


class _Policy:
    """``z -> clip(law(z), input bounds)``: the float64 law (``predict``) or a fixed-point one
    (its Python integer model, equal bit for bit to the generated C)."""

    def __init__(self, model, lo, hi, fixed=None, float32=False):
        self.model, self.lo, self.hi, self.fixed, self.float32 = model, lo, hi, fixed, float32

    def __call__(self, z):
        z = np.asarray(z, dtype=float).reshape(1, -1)
        if self.fixed is not None:
            u = self.fixed.predict(z)  # a state outside the box saturates to it
        elif self.float32:
            u = self.float32(z.astype(np.float32)).astype(float)
        else:
            u = self.model.predict(z)
        return np.clip(np.asarray(u, dtype=float).ravel(), self.lo, self.hi)


def closed_loop_losses(case_name, model, box, dtypes=("q15", "q31", "float")):
    """Mean closed-loop loss (%) against the stored MPC costs, from the case's 50 stored initial
    states: the float64 law and each dtype's law (fixed point: its integer model; float: the
    host build of the float C code)."""
    from sktree_symbolic import mpc
    from sktree_symbolic.export import compile_c, fixed_point_law, to_c
    from sktree_symbolic.mpc import evaluate_closed_loop

    results = json.loads((ROOT / "docs" / "case_studies" / case_name / "results.json").read_text())
    X0 = np.array(results["initial_states"])
    j_mpc = np.array(results["models"]["mpc"]["cost"], dtype=float)
    case = getattr(mpc, case_name)()
    lo, hi = np.asarray(case.system.input_bounds, dtype=float).T
    out = {}
    policies = {"float64": _Policy(model, lo, hi)}
    for dtype in dtypes:
        if dtype == "float":
            law = compile_c(to_c(model, dtype="float"))
            policies[dtype] = _Policy(model, lo, hi, float32=law.predict)
        else:
            policies[dtype] = _Policy(model, lo, hi, fixed=fixed_point_law(model, box, dtype))
    for name, policy in policies.items():
        ev = evaluate_closed_loop(case, policy, X0, n_jobs=1)
        loss = 100 * (np.asarray(ev.cost, dtype=float) - j_mpc) / j_mpc
        out[name] = dict(mean_loss_pct=float(np.nanmean(loss)), worst_loss_pct=float(np.nanmax(loss)),
                         n_failed=int(ev.n_failed))
    return out


def check_bounds(case_name, model, box, dtype, n=1_000_000, seed=0):
    """The certified bounds against ``n`` random states of the box and states at, beside and one
    quantisation step around every split threshold: violations and the largest error / bound."""
    from sktree_symbolic.export import fixed_point_law

    law = fixed_point_law(model, box, dtype)
    rng = np.random.default_rng(seed)
    parts = [rng.uniform(box[:, 0], box[:, 1], (n, len(box)))]
    tree = model.tree_
    for node in np.flatnonzero(~tree.is_leaf):
        f, t = int(tree.feature[node]), float(tree.threshold[node])
        step = law.input_scale[f] * 2.0**-law.n
        for v in (t, np.nextafter(t, -np.inf), t - step / 2, t + step / 2, t - step, t + step):
            if box[f, 0] <= v <= box[f, 1]:
                S = rng.uniform(box[:, 0], box[:, 1], (2000, len(box)))
                S[:, f] = v
                parts.append(S)
    S = np.vstack(parts)
    Q = law.quantize(S, outside="raise")
    err = np.abs(law.dequantize(law.evaluate(Q)).reshape(len(S), -1)
                 - np.asarray(model.predict(S)).reshape(len(S), -1))
    same = law.route(Q) == model.apply(S)
    return dict(case=case_name, dtype=dtype, n_states=len(S), n_crossing=int((~same).sum()),
                violations_whole_box=int(np.sum(err > law.bound)),
                violations_away=int(np.sum(err[same] > law.bound_away)),
                max_error_over_bound_away=(err[same].max(axis=0) / law.bound_away).tolist(),
                max_error_over_bound=(err.max(axis=0) / law.bound).tolist())


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--case", choices=CASES + ("all",), default="all")
    parser.add_argument("--target", choices=tuple(TARGETS) + ("all",), default="all")
    parser.add_argument("--n-states", type=int, default=500)
    parser.add_argument("--json", help="write every report here")
    parser.add_argument("--check-bounds", action="store_true",
                        help="only check the q15 and q31 certified bounds on 10^6 states per law")
    parser.add_argument("--closed-loop", action="store_true",
                        help="only re-run the closed loops of the float64, float, q15 and q31 laws")
    args = parser.parse_args(argv)
    cases = CASES if args.case == "all" else (args.case,)
    targets = tuple(TARGETS) if args.target == "all" else (args.target,)
    rows = []
    start = time.perf_counter()
    if args.check_bounds:
        for case in cases:
            model, box = load_case_law(case)
            for dtype in ("q15", "q31"):
                print(json.dumps(check_bounds(case, model, box, dtype)), flush=True)
        print(f"\nin {time.perf_counter() - start:.0f} s; machine: {machine_info()}")
        return
    if args.closed_loop:
        losses = {}
        for case in cases:
            model, box = load_case_law(case)
            losses[case] = closed_loop_losses(case, model, box)
            print(json.dumps({case: losses[case]}), flush=True)
        print("\n| law | " + " | ".join(losses[cases[0]]) + " |")
        print("|---|" + "---|" * len(losses[cases[0]]))
        for case, d in losses.items():
            print(f"| {case} | " + " | ".join(f"{v['mean_loss_pct']:.4f} %" for v in d.values()) + " |")
        print(f"\nin {time.perf_counter() - start:.0f} s; machine: {machine_info()}")
        if args.json:
            payload = {"machine": machine_info(), "closed_loop": losses}
            Path(args.json).write_text(json.dumps(payload, indent=1))
        return
    for case in cases:
        model, box = load_case_law(case)
        nnz = int(np.count_nonzero(model.tree_.coef3[model.tree_.is_leaf]))
        for tname in targets:
            for dtype, layout in BUILDS[tname]:
                r = measure(model, tname, dtype, box, n_states=args.n_states, seed=0,
                            layout=layout).as_dict()
                r.update(case=case, leaves=int(model.tree_.n_leaves), nonzero=nnz,
                         n_features=model.n_features_in_, n_outputs=int(model.tree_.n_outputs))
                rows.append(r)
                print(json.dumps({k: r[k] for k in ("case", "target", "dtype", "layout", "flash", "stack",
                                                     "stack_qemu", "worst_instructions",
                                                     "bit_exact_vs_host", "max_abs_error", "bound_away",
                                                     "bound")}), flush=True)
    print()
    for tname in targets:
        t = TARGETS[tname]
        print(f"\n### {tname} (QEMU {t.board}, {t.clock_hz / 1e6:g} MHz)\n")
        print("| law | dtype, layout | flash (B) | stack (B): -fstack-usage / QEMU | worst path (instr.) | "
              f"µs at {t.clock_hz / 1e6:g} MHz, 1 instr./cycle | bit-exact vs host | certified error / "
              "output range, away from thresholds | same, whole box | measured max error / range | "
              "library calls |")
        print("|---|---|---|---|---|---|---|---|---|---|---|")
        for r in rows:
            if r["target"] != tname:
                continue
            span = np.maximum(np.array(r["output_span"]), 1e-300)
            cert = ("-" if r["bound_away"] is None else
                    ", ".join(f"{v:.2g}" for v in np.array(r["bound_away"]) / span))
            whole = ("-" if r["bound"] is None else
                     ", ".join(f"{v:.2g}" for v in np.array(r["bound"]) / span))
            meas = ", ".join(f"{v:.2g}" for v in np.array(r["max_abs_error"]) / span)
            calls = ", ".join(r["library_calls"]) or "none"
            law = f"{r['case']} ({r['leaves']} leaves, {r['nonzero']} coef.)"
            print(f"| {law} | {r['dtype']}, {r['layout']} | {r['flash']} | "
                  f"{r['stack']} / {r['stack_qemu']} | {r['worst_instructions']} | "
                  f"{r['worst_path_us']:.2f} | "
                  f"{'yes' if r['bit_exact_vs_host'] else 'NO'} | {cert} | {whole} | {meas} | {calls} |")
    info = machine_info()
    print(f"\n{len(rows)} builds and runs in {time.perf_counter() - start:.0f} s; machine: {info}")
    if args.json:
        Path(args.json).write_text(json.dumps({"machine": info, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
