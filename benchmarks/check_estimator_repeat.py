"""scikit-learn's estimator checks, run again and again: does any fail even once?

Equal-cost optima broken by timing, or a weight of 2 and a repeated sample
giving different trees, show up as checks that fail in some runs only. This
runs ``sklearn.utils.estimator_checks.check_estimator`` on the package's check
configurations (``sktree_symbolic.testing.check_estimator_instances``: with
and without a ``time_limit``, with ``n_jobs=2``) ``--runs`` times and prints
every failure.

Usage::

    python benchmarks/check_estimator_repeat.py --runs 10
"""

import argparse
import time
import warnings

from sklearn.utils.estimator_checks import check_estimator

from sktree_symbolic.testing import EXPECTED_FAILED_CHECKS, check_estimator_instances


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=10)
    args = parser.parse_args()
    failures = 0
    for run in range(1, args.runs + 1):
        for estimator in check_estimator_instances():
            start = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                results = check_estimator(estimator, expected_failed_checks=EXPECTED_FAILED_CHECKS,
                                          on_fail=None)
            failed = [r for r in results if r["status"] == "failed"]
            failures += len(failed)
            print(f"run {run}: {estimator!r}: {len(results)} checks, {len(failed)} failed, "
                  f"{time.perf_counter() - start:.1f} s", flush=True)
            for r in failed:
                print(f"    FAILED {r['check_name']}: {r['exception']!r}", flush=True)
    print(f"{failures} failures in {args.runs} runs")
    raise SystemExit(1 if failures else 0)


if __name__ == "__main__":
    main()
