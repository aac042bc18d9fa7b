"""Helpers for testing sktree-symbolic estimators with scikit-learn's checks.

``EXPECTED_FAILED_CHECKS`` maps the name of each scikit-learn estimator check
that :class:`~sktree_symbolic.SymbolicTreeRegressor` is known to fail to the
reason, for ``parametrize_with_checks(..., expected_failed_checks=...)``.
"""

__all__ = ["EXPECTED_FAILED_CHECKS", "check_estimator_instance"]

EXPECTED_FAILED_CHECKS: dict[str, str] = {}


def check_estimator_instance():
    """The estimator configuration the scikit-learn checks run on.

    Depth 1 with the affine basis keeps every MILP of the checks small; the
    time limit bounds the few large ones (200 samples, 10 features), whose
    results the checks do not compare across fits.
    """
    from ._estimator import SymbolicTreeRegressor

    return SymbolicTreeRegressor(max_depth=1, basis="linear", time_limit=5.0)
