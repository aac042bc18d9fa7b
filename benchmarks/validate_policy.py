"""Probabilistic closed-loop validation of the learned laws, beside the MPC itself.

For the paper's reactor (a depth-2 symbolic tree fitted here with the
reproduction's settings) and the case-study presets (the laws cached by
``benchmarks/case_studies.py`` in ``docs/case_studies/<case>/law.py``, and
``law_oblique.py`` where present), :func:`sktree_symbolic.mpc.validate_policy`
runs the law and the MPC in closed loop from the same sampled feasible
initial states and reports the success rate and the lower bounds on the
success probability (Clopper-Pearson and Hoeffding) at ``--confidence``.

    python benchmarks/validate_policy.py [--cases C ...] [--n N] [--n-vdv N] [--seed S]
                                         [--max-loss L] [--out FILE] [--figures DIR]

Writes ``--out`` (JSON, rewritten after every case so a stopped run keeps
what it finished) and prints a markdown table.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import SETTINGS, cstr_grid_labels, machine_info  # noqa: E402

CASES = ("double_integrator", "isothermal_cstr", "exothermic_cstr", "van_de_vusse_cstr")


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--cases", nargs="+", choices=CASES, default=list(CASES))
    p.add_argument("--n", type=int, default=1000, help="initial states per case (default: %(default)s)")
    p.add_argument("--n-vdv", type=int, default=100,
                   help="initial states for the Van de Vusse CSTR, whose MPC loop takes ~1.5 s "
                        "(default: %(default)s)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--confidence", type=float, default=0.95)
    p.add_argument("--max-loss", type=float, default=0.05,
                   help="largest relative cost loss counted as success (default: %(default)s)")
    p.add_argument("--cost-floor-fraction", type=float, default=0.01,
                   help="also judge with cost_floor = this fraction of the median MPC cost over the states "
                        "(default: %(default)s)")
    p.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "validate_policy.json"))
    p.add_argument("--figures", default=None, help="folder for one PNG per law (default: none)")
    p.add_argument("--machine-note", default="no other job running",
                   help="what else ran on the machine, for the record (default: %(default)s)")
    return p.parse_args(argv)


def paper_law():
    """The paper's depth-2 tree (Table 1), fitted on 50 grid labels with the reproduction's settings."""
    from sktree_symbolic import SymbolicTreeRegressor

    model = SymbolicTreeRegressor(max_depth=2, basis="paper", coef_bound=100, prediction_bounds=(-1000, 1000),
                                  method="exact", **SETTINGS["paper-reproduction"])
    model.fit(*cstr_grid_labels(50))
    return {"symbolic_tree": model.as_policy("python")}


def cached_laws(name):
    """The clipped laws written by benchmarks/case_studies.py for this case."""
    laws = {}
    for file, label in (("law.py", "symbolic_tree"), ("law_oblique.py", "symbolic_tree_oblique")):
        path = ROOT / "docs" / "case_studies" / name / file
        if path.exists():
            spec = importlib.util.spec_from_file_location(f"_law_{name}_{label}", path)
            mod = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(mod)
            laws[label] = mod.control_law_clipped
    return laws


def _reason_key(part):
    """The criterion a reason names, without its numbers."""
    for start, key in (("cost loss", "cost loss > max_loss"),
                       ("cost excess", "cost excess > max_loss * floor"),
                       ("state constraints", "state constraints violated")):
        if part.startswith(start):
            return key
    return part.split(" (")[0].split(":")[0]


def record(res, seconds, floor=None):
    reasons = {}
    for r in res.reasons:
        for part in filter(None, r.split("; ")):
            key = _reason_key(part)
            reasons[key] = reasons.get(key, 0) + 1
    loss = res.loss[np.isfinite(res.loss)]
    return {
        "n": res.n, "n_success": res.n_success, "success_rate": res.success_rate,
        "clopper_pearson_bound": res.clopper_pearson_bound, "hoeffding_bound": res.hoeffding_bound,
        "failure_reasons": reasons,
        "mean_loss": float(loss.mean()) if loss.size else None,
        "max_loss_observed": float(loss.max()) if loss.size else None,
        "failures": [{"x0": x.tolist(), "reason": why} for x, why in res.failures[:20]],
        "seconds": seconds,
        **({} if floor is None else {"with_cost_floor": record(res.rejudge(cost_floor=floor), seconds)}),
    }


def run(args):
    from sktree_symbolic import mpc

    out = {"command": "python benchmarks/validate_policy.py " + " ".join(sys.argv[1:]),
           "confidence": args.confidence, "max_loss": args.max_loss, "seed": args.seed,
           "machine": machine_info(note=args.machine_note), "cases": {}}
    for name in args.cases:
        case = getattr(mpc, name)()
        laws = paper_law() if name == "isothermal_cstr" else cached_laws(name)
        n = args.n_vdv if name == "van_de_vusse_cstr" else args.n
        t0 = time.perf_counter()
        X0 = mpc.feasible_initial_states(case, n, random_state=args.seed)
        t_sample = time.perf_counter() - t0
        t0 = time.perf_counter()
        ref = mpc.validate_policy(case, case.controller, confidence=args.confidence, max_loss=args.max_loss,
                                  initial_states=X0)
        t_mpc = time.perf_counter() - t0
        floor = args.cost_floor_fraction * float(np.nanmedian(ref.reference.cost))
        entry = {"n": n, "band": ref.band.tolist(), "n_steps": case.n_steps, "dt": case.dt,
                 "cost_floor": floor, "sampling_seconds": t_sample, "mpc": record(ref, t_mpc, floor),
                 "laws": {}}
        print(f"{name}: MPC {ref.summary()} ({t_mpc:.0f} s)", flush=True)
        for label, law in laws.items():
            t0 = time.perf_counter()
            res = mpc.validate_policy(case, law, confidence=args.confidence, max_loss=args.max_loss,
                                      initial_states=X0, reference=ref.reference)
            entry["laws"][label] = record(res, time.perf_counter() - t0, floor)
            print(f"{name}: {label} {res.summary()}", flush=True)
            if args.figures:
                import matplotlib

                matplotlib.use("Agg")
                import matplotlib.pyplot as plt

                ax = res.plot()
                ax.set_title(f"{name}, {label}: {res.n_success}/{res.n} succeed,\n"
                             f"P(success) >= {res.clopper_pearson_bound:.3f} at "
                             f"{100 * args.confidence:g} % confidence", fontsize=9)
                Path(args.figures).mkdir(parents=True, exist_ok=True)
                ax.figure.savefig(Path(args.figures) / f"validation_{name}_{label}.png", dpi=110,
                                  bbox_inches="tight")
                plt.close(ax.figure)
        out["cases"][name] = entry
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(out, indent=2) + "\n")
    return out


def markdown(out):
    c = 100 * out["confidence"]
    lines = [f"| case | policy | n | success | success rate | Clopper-Pearson bound ({c:g} %) | "
             f"Hoeffding bound ({c:g} %) | mean loss | failures by reason | time (s) | "
             f"with cost floor: success, Clopper-Pearson bound |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, e in out["cases"].items():
        for label, r in [("MPC", e["mpc"])] + list(e["laws"].items()):
            counts = {}
            for k, v in r["failure_reasons"].items():
                counts[_reason_key(k)] = counts.get(_reason_key(k), 0) + v
            reasons = ", ".join(f"{k}: {v}" for k, v in counts.items()) or "–"
            loss = "–" if r["mean_loss"] is None else f"{100 * r['mean_loss']:.3g} %"
            rate = 100 * r["success_rate"]
            fl = r.get("with_cost_floor")
            floored = "–" if fl is None else f"{fl['n_success']}, {fl['clopper_pearson_bound']:.4f}"
            lines.append(f"| {name} | {label} | {r['n']} | {r['n_success']} | {rate:.2f} % "
                         f"| {r['clopper_pearson_bound']:.4f} | {r['hoeffding_bound']:.4f} | {loss} | "
                         f"{reasons} | {r['seconds']:.0f} | {floored} |")
    return "\n".join(lines)


def main(argv=None):
    args = parse_args(argv)
    out = run(args)
    print(markdown(out))
    return out


if __name__ == "__main__":
    main()
