"""generate_dataset on a local Ray: set SKTREE_TEST_RAY=1 to run (Ray takes about 7 s to start)."""

import os

import numpy as np
import pytest

pytest.importorskip("casadi")
if os.environ.get("SKTREE_TEST_RAY") != "1":
    pytest.skip("Ray's test runs with SKTREE_TEST_RAY=1 (its start alone takes about 7 s)",
                allow_module_level=True)
ray = pytest.importorskip("ray")

from sktree_symbolic.mpc import generate_dataset, isothermal_cstr, latin_hypercube_states  # noqa: E402


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def test_ray_equals_serial_label_for_label(local_ray):
    mpc = isothermal_cstr().controller
    states = latin_hypercube_states([(0.1, 0.9)], 200, random_state=3)
    serial = generate_dataset(mpc, states, progress=False, chunk_size=20)
    remote = generate_dataset(mpc, states, progress=False, chunk_size=20, backend="ray")
    np.testing.assert_array_equal(remote.U, serial.U)
    np.testing.assert_array_equal(remote.iterations, serial.iterations)
    assert remote.n_chunks_solved == 10
