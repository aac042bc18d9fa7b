"""Helpers for testing sktree-symbolic estimators.

``EXPECTED_FAILED_CHECKS`` maps the name of each scikit-learn estimator check
that :class:`~sktree_symbolic.SymbolicTreeRegressor` is known to fail to the
reason, for ``parametrize_with_checks(..., expected_failed_checks=...)``;
:func:`check_estimator_instances` are the configurations those checks run on.

:class:`PastTheDeadline` checks time limits with a verdict that does not
depend on the machine's load (the package's tests and
``benchmarks/time_limits.py`` use it).
A ``time_limit`` is a wall-clock limit of the whole call, and past its
deadline a fit still does a bounded amount of work (the tree is extracted,
its leaves' LPs solved, the model polished). On a machine shared with other
jobs that work takes longer in wall time the fewer CPU cycles this process
gets, so a wall-clock assertion alone fails when the machine is busy, not
when the product is wrong. :class:`PastTheDeadline` measures the work done
after the deadline twice: in wall seconds and in this process's CPU seconds
(every thread, HiGHS's included). A call overran only if both exceed the
allowance: a loop that ignores the deadline burns CPU and wall time alike,
while a loaded machine stretches the wall time only. (Time spent waiting,
e.g. on a worker process, burns no CPU here: checks of such waits need a
wall-clock bound.)
"""

import threading
import time

__all__ = ["EXPECTED_FAILED_CHECKS", "PastTheDeadline", "check_estimator_instances"]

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

class PastTheDeadline:
    """Context manager: ``with PastTheDeadline(limit) as clock: call()``.

    After the block, ``clock.wall`` is the block's wall time,
    ``clock.wall_after`` and ``clock.cpu_after`` the wall and CPU seconds
    spent after ``limit`` seconds had passed, and ``clock.work_after`` the
    smaller of the two (see the module docstring).

    Parameters
    ----------
    limit : float
        The deadline, in seconds from entering the block.
    period : float, default=0.005
        Seconds between two samples of the CPU clock.

    Examples
    --------
    >>> import time
    >>> with PastTheDeadline(0.01) as clock:
    ...     _ = sum(range(10))
    >>> clock.work_after
    0.0
    >>> with PastTheDeadline(0.0) as clock:
    ...     time.sleep(0.05)  # waits: wall time past the deadline, hardly any CPU
    >>> clock.wall_after >= 0.05 and clock.cpu_after < clock.wall_after
    True
    """

    def __init__(self, limit, period=0.005):
        self.limit = float(limit)
        self.period = period
        self._samples = []
        self._stop = threading.Event()

    def _sample(self):
        while not self._stop.is_set():
            self._samples.append((time.perf_counter(), time.process_time()))
            self._stop.wait(self.period)

    def __enter__(self):
        self._t0 = time.perf_counter()
        self._samples.append((self._t0, time.process_time()))
        self._thread = threading.Thread(target=self._sample, daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc):
        end = (time.perf_counter(), time.process_time())
        self._stop.set()
        self._thread.join()
        self.wall = end[0] - self._t0
        deadline = self._t0 + self.limit
        self.wall_after = max(0.0, end[0] - deadline)
        # CPU time at the deadline: the last sample at or before it (an earlier
        # sample only adds to the CPU counted after it: the check errs strict).
        before = [cpu for wall, cpu in self._samples if wall <= deadline]
        self.cpu_after = max(0.0, end[1] - before[-1]) if self.wall_after > 0 else 0.0
        self.work_after = min(self.wall_after, self.cpu_after)
        return False

    def __repr__(self):
        return (f"PastTheDeadline(limit={self.limit}, wall={self.wall:.3f}, "
                f"wall_after={self.wall_after:.3f}, cpu_after={self.cpu_after:.3f})")
