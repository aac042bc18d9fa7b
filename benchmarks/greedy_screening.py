"""Greedy fit with and without screening of the candidate splits (`screen_splits`).

The goal cell of ``scaling.py`` (5000 samples of 6 features, depth 3, the
polynomial basis, ``split_penalty=1e-3``, ``coef_penalty=1e-4``, one and two
outputs, the same data as ``scaling.py --parts goal``), fitted by
``method="greedy"`` with the default ``screen_splits=16`` and with
``screen_splits=None`` (every thinned candidate scored by its leaf LPs), no
time limit, in the same run: wall time, objective, leaves.

Usage::

    python benchmarks/greedy_screening.py [--out greedy_screening.json]
"""

import argparse
import json
import time
import warnings

from _machine import machine_info
from scaling import make_law

from sktree_symbolic import SymbolicTreeRegressor


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    rows = []
    for n_out in (1, 2):
        X, y = make_law(5000, 6, n_out, seed=5006)
        for screen in (16, None):
            model = SymbolicTreeRegressor(max_depth=3, basis="polynomial", split_penalty=1e-3,
                                          coef_penalty=1e-4, method="greedy",
                                          screen_splits=screen)
            start = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                model.fit(X, y)
            row = dict(outputs=n_out, screen_splits=screen, seconds=time.perf_counter() - start,
                       objective=model.objective_, leaves=int(model.n_leaves_))
            print(row, flush=True)
            rows.append(row)
    if args.out:
        with open(args.out, "w") as fh:
            json.dump({"machine": machine_info(), "rows": rows}, fh, indent=2)


if __name__ == "__main__":
    main()
