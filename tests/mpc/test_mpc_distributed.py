"""generate_dataset on a dask.distributed LocalCluster (and Ray when it runs here)."""

import os

import numpy as np
import pytest

pytest.importorskip("casadi")
distributed = pytest.importorskip("distributed")

from sktree_symbolic.mpc import generate_dataset, isothermal_cstr, latin_hypercube_states  # noqa: E402


def test_dask_without_a_client_is_a_clear_error():
    # first in the module: the cluster fixture below is not started yet
    from distributed import get_client

    try:
        get_client()
        pytest.skip("a dask client is active in this process")
    except ValueError:
        pass
    with pytest.raises(ValueError, match="backend='dask' needs a running dask.distributed Client"):
        generate_dataset(abs, [[1.0]], progress=False, backend="dask")


@pytest.fixture(scope="module")
def client():
    from distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                           worker_class="distributed.Nanny")
    with Client(cluster) as c:
        yield c
    cluster.close()


class CountingLaw:
    """u = 2 x; every unpickling appends this process's id to a file (to count shipments)."""

    def __init__(self, log):
        self.log = log

    def __call__(self, x):
        return 2.0 * x

    def __getstate__(self):
        return {"log": self.log}

    def __setstate__(self, state):
        self.log = state["log"]
        with open(self.log, "a") as fh:
            fh.write(f"{os.getpid()}\n")


def test_local_cluster_equals_serial_label_for_label(client):
    mpc = isothermal_cstr().controller
    states = latin_hypercube_states([(0.1, 0.9)], 100, random_state=3)
    serial = generate_dataset(mpc, states, progress=False, chunk_size=10)
    dask = generate_dataset(mpc, states, progress=False, chunk_size=10, backend="dask")
    np.testing.assert_array_equal(dask.X, serial.X)
    np.testing.assert_array_equal(dask.U, serial.U)
    np.testing.assert_array_equal(dask.status, serial.status)
    np.testing.assert_array_equal(dask.iterations, serial.iterations)
    # both workers took part
    assert len(client.scheduler_info()["workers"]) == 2


def test_joblib_dask_config_runs_on_the_cluster_with_the_controller_shipped_once_per_worker(client, tmp_path):
    import joblib

    log = tmp_path / "unpickled.txt"
    law = CountingLaw(str(log))
    states = np.linspace(-1, 1, 120).reshape(-1, 1)
    with joblib.parallel_config(backend="dask"):
        data = generate_dataset(law, states, progress=False, chunk_size=10)  # 12 tasks
    np.testing.assert_array_equal(data.U, 2.0 * states)
    pids = log.read_text().split()
    assert os.getpid() not in map(int, pids)  # solved on the workers, not here
    # per worker: one copy from the scatter, one private copy for its thread, not one per
    # task (12); on a loaded machine dask may move a scattered copy once more (5 seen)
    assert len(pids) <= 6, pids
    assert len(set(pids)) <= 2


def crash_at_half(x):
    """u = x + 1, except at x = 0.5, where the process dies at once (as a segfault would)."""
    if x[0] == 0.5:
        os._exit(139)
    return x + 1.0


def test_a_state_that_kills_its_worker_is_one_failed_record(client):
    # last in the module: it kills workers of the shared cluster (their nannies restart them).
    # One death per task before dask gives up on it (the default, 3, only makes the test slower).
    scheduler = client.cluster.scheduler
    allowed, scheduler.allowed_failures = scheduler.allowed_failures, 0
    try:
        states = np.linspace(0, 1, 5).reshape(-1, 1)
        with pytest.warns(UserWarning, match="1 of 5"):
            data = generate_dataset(crash_at_half, states, progress=False, chunk_size=2, backend="dask")
    finally:
        scheduler.allowed_failures = allowed
    np.testing.assert_array_equal(data.failed_states, [[0.5]])
    assert list(data.failed_status) == ["crashed: the solve killed its worker (dask KilledWorker)"]
    np.testing.assert_array_equal(data.U.ravel(), np.delete(states.ravel(), 2) + 1.0)
