"""Helpers for testing sktree-symbolic estimators with scikit-learn's checks.

``EXPECTED_FAILED_CHECKS`` maps the name of each scikit-learn estimator check
that :class:`~sktree_symbolic.SymbolicTreeRegressor` is known to fail to the
reason, for ``parametrize_with_checks(..., expected_failed_checks=...)``.
"""

__all__ = ["EXPECTED_FAILED_CHECKS", "check_estimator_instances"]

EXPECTED_FAILED_CHECKS: dict[str, str] = {}


def check_estimator_instances():
    """The estimator configurations scikit-learn's checks run on.

    The checks fit up to 200 samples of 10 features and compare the
    predictions of repeated fits (and of a weight of 2 against a repeated
    sample), so each configuration must return the same tree for the same
    data every time: the MILP at depth 0 (a single leaf), the exact search at
    depth 1, ``method="auto"`` at depth 2 (the exact search or greedy, by the
    data's size), and the same under a ``time_limit`` that these small fits
    do not reach, all with the affine basis; and ``method="auto"`` with
    ``n_jobs=2`` (greedy's threads, the exact search's worker processes
    where its size rule allows them), whose results must not depend on the
    workers' timing either. The MILP with splits is tested against an
    exhaustive reference in the package's own tests.
    """
    from ._estimator import SymbolicTreeRegressor

    return [
        SymbolicTreeRegressor(max_depth=0, basis="linear", method="milp"),
        SymbolicTreeRegressor(max_depth=1, basis="linear", method="exact"),
        SymbolicTreeRegressor(max_depth=2, basis="linear"),
        SymbolicTreeRegressor(max_depth=2, basis="linear", time_limit=60.0),
        SymbolicTreeRegressor(max_depth=2, basis="linear", n_jobs=2),
        SymbolicTreeRegressor(max_depth=2, basis="linear", method="greedy", n_jobs=2),
    ]
