"""Time-limit checks whose verdict does not depend on the machine's load.

A ``time_limit`` is a wall-clock limit of the whole call, and past its
deadline a fit still does a bounded amount of work (the tree is extracted,
its leaves' LPs solved, the model polished). On a machine shared with other
jobs that work takes longer in wall time the fewer CPU cycles this process
gets, so a wall-clock assertion alone fails when the machine is busy, not
when the product is wrong.

:class:`PastTheDeadline` measures the work done after the deadline twice: in
wall seconds and in this process's CPU seconds (every thread, HiGHS's
included). A call overran only if both exceed the allowance: a loop that
ignores the deadline burns CPU and wall time alike, while a loaded machine
stretches the wall time only. (Time spent waiting, e.g. on a worker process,
burns no CPU here: tests of such waits keep a wall-clock bound.)
"""

import threading
import time


class PastTheDeadline:
    """Context manager: ``with PastTheDeadline(limit) as clock: call()``.

    After the block, ``clock.wall`` is the block's wall time,
    ``clock.wall_after`` and ``clock.cpu_after`` the wall and CPU seconds
    spent after ``limit`` seconds had passed, and ``clock.work_after`` the
    smaller of the two (see the module docstring).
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
