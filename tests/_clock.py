"""The tests' name for :class:`sktree_symbolic.testing.PastTheDeadline` (its docstring says why).

The helper lives in the package so that ``benchmarks/time_limits.py`` uses it
without importing ``tests/``.
"""

from sktree_symbolic.testing import PastTheDeadline

__all__ = ["PastTheDeadline"]
