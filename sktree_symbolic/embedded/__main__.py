"""``python -m sktree_symbolic.embedded MODEL.pkl --target cortex-m4 --dtype float --box BOX.json``.

Cross-compiles the pickled, fitted ``SymbolicTreeRegressor`` in ``MODEL.pkl``
for the target, runs it in QEMU and prints the :class:`EmbeddedReport` as JSON
(see :func:`sktree_symbolic.embedded.measure`). ``--box`` is a JSON file or
string of ``[[lower, upper], ...]``, one pair per feature.
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import sys

from . import TARGETS, measure


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m sktree_symbolic.embedded",
                                     description="Cross-compile a fitted law, run it in QEMU, measure it.")
    parser.add_argument("model", help="pickle file of a fitted SymbolicTreeRegressor")
    parser.add_argument("--target", choices=sorted(TARGETS), default="cortex-m4")
    parser.add_argument("--dtype", default="float", help='"float", "double", "q15", "q31" or "q<n>"')
    parser.add_argument("--box", required=True,
                        help="[[lower, upper], ...] per feature: a JSON file or a JSON string")
    parser.add_argument("--n-states", type=int, default=300)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--opt", default="-Os", help="optimisation flag (-Os, -O2)")
    parser.add_argument("--layout", choices=("unrolled", "table"), default="unrolled")
    parser.add_argument("--keep", help="build in this directory and keep the files")
    args = parser.parse_args(argv)
    text = open(args.box).read() if os.path.exists(args.box) else args.box
    try:
        box = json.loads(text)
    except json.JSONDecodeError as exc:
        parser.error(f"--box must be JSON [[lower, upper], ...] or a file holding it: {exc}")
    with open(args.model, "rb") as fh:
        model = pickle.load(fh)  # the user's own file: unpickling runs its code, as always
    if args.keep:
        os.makedirs(args.keep, exist_ok=True)
    try:
        report = measure(model, args.target, args.dtype, box, n_states=args.n_states, seed=args.seed,
                         opt=args.opt, directory=args.keep, layout=args.layout)
    except (RuntimeError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(report.as_dict(), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
