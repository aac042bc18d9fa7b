"""generate_dataset with controllers other than NonlinearMPC: do-mpc and plain callables."""

import functools
import warnings

import numpy as np
import pytest

pytest.importorskip("casadi")

from sktree_symbolic.mpc import (  # noqa: E402
    CallableController,
    DoMPCController,
    NonlinearMPC,
    generate_dataset,
    grid_states,
    isothermal_cstr,
)


def build_dompc(n_horizon=10):
    """A two-state discrete pendulum-like model under do-mpc's MPC (collocation-free)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # do-mpc warns about its optional features at import
        import do_mpc
    import casadi as ca

    model = do_mpc.model.Model("discrete")
    x = model.set_variable("_x", "x", shape=(2, 1))
    u = model.set_variable("_u", "u", shape=(1, 1))
    model.set_rhs("x", ca.vertcat(x[0] + 0.1 * x[1], x[1] + 0.1 * (u - 0.5 * ca.sin(x[0]))))
    model.set_expression("cost", ca.sumsqr(x))
    model.setup()
    mpc = do_mpc.controller.MPC(model)
    mpc.settings.n_horizon = n_horizon
    mpc.settings.t_step = 0.1
    mpc.settings.store_full_solution = False
    mpc.settings.nlpsol_opts = {"ipopt.print_level": 0, "print_time": 0, "ipopt.sb": "yes",
                                "ipopt.tol": 1e-10}
    mpc.set_objective(lterm=model.aux["cost"], mterm=model.aux["cost"])
    mpc.set_rterm(u=0.1)
    mpc.bounds["lower", "_u", "u"] = -1.0
    mpc.bounds["upper", "_u", "u"] = 1.0
    mpc.setup()
    mpc.set_initial_guess()
    return mpc


def fresh_make_step(states):
    """do-mpc's own labels: a freshly set-up MPC's make_step at each state."""
    return np.array([build_dompc().make_step(x.reshape(-1, 1)).ravel() for x in states])


@pytest.fixture(scope="module")
def dompc_states():
    pytest.importorskip("do_mpc")
    return grid_states([(-1.5, 1.5), (-1.0, 1.0)], [4, 3])


def test_dompc_object_labels_equal_make_step(dompc_states):
    mpc = build_dompc()
    data = generate_dataset(mpc, dompc_states, progress=False, chunk_size=5)
    assert data.n_failed == 0 and data.U.shape == (12, 1)
    np.testing.assert_allclose(data.U, fresh_make_step(dompc_states), atol=1e-6)
    assert set(data.status) == {"Solve_Succeeded"}
    assert (data.iterations > 0).all() and (data.solve_time > 0).all()
    # some labels saturate, some do not: the comparison is not trivial
    assert np.isclose(np.abs(data.U), 1.0).any() and (np.abs(data.U) < 0.99).any()
    # the user's MPC is handed back as it was: its next make_step is a fresh one's
    x = dompc_states[4].reshape(-1, 1)
    np.testing.assert_allclose(mpc.make_step(x), build_dompc().make_step(x), atol=1e-6)


def test_dompc_factory_travels_and_rebuilds(dompc_states):
    import pickle

    labeller = DoMPCController(build_dompc)
    copy = pickle.loads(pickle.dumps(labeller))  # what a worker process receives: the factory
    assert copy._mpc is None
    # threads: each builds its own MPC from the pickled factory, as a worker process does
    threads = generate_dataset(copy, dompc_states, n_jobs=2, backend="threading", progress=False,
                               chunk_size=4)
    serial = generate_dataset(labeller, dompc_states, progress=False, chunk_size=4)
    np.testing.assert_array_equal(serial.U, threads.U)
    np.testing.assert_allclose(serial.U, fresh_make_step(dompc_states), atol=1e-6)


def test_dompc_object_stays_in_this_process(dompc_states):
    mpc = build_dompc()
    with pytest.raises(ValueError, match=(
        r"cannot be sent to worker processes \(backend 'loky'\): a do-mpc MPC object holds CasADi SX "
        r"graphs, which do not pickle. Pass DoMPCController\(build\)")):
        generate_dataset(mpc, dompc_states, n_jobs=2, progress=False, backend="loky")
    # n_jobs=2 with the default backend: threads of this process taking turns on the object
    threads = generate_dataset(mpc, dompc_states, n_jobs=2, progress=False, chunk_size=4)
    serial = generate_dataset(mpc, dompc_states, n_jobs=1, progress=False, chunk_size=4)
    np.testing.assert_array_equal(threads.U, serial.U)


def cubic_law(x):
    return np.array([-x[0] ** 3 + 0.5 * x[-1]])


def law_with_info(x):
    if x[0] > 0.8:
        return np.array([np.nan]), {"status": "infeasible", "iterations": 7}
    return np.array([2 * x[0], -x[0]]), {"status": "optimal", "iterations": 3, "solve_time": 0.25}


def law_that_raises(x, bad=0.5):
    if np.isclose(x[0], bad):
        raise RuntimeError("solver crashed\nat this state")
    return np.array([x[0] + 1.0])


def test_callable_u_of_x():
    X = grid_states([(-1, 1), (0, 2)], 3)
    data = generate_dataset(cubic_law, X, progress=False, chunk_size=4, n_jobs=2)
    np.testing.assert_array_equal(data.U, np.array([cubic_law(x) for x in X]))
    assert set(data.status) == {"ok"} and set(data.iterations) == {-1}
    assert data.n_chunks_solved == 3 and data.n_chunks_loaded == 0


def test_lambda_in_this_process_and_in_workers():
    X = np.linspace(0, 1, 8).reshape(-1, 1)
    for n_jobs in (1, 2):  # loky sends it with cloudpickle
        data = generate_dataset(lambda x: 3 * x, X, progress=False, chunk_size=3, n_jobs=n_jobs)
        np.testing.assert_array_equal(data.U, 3 * X)


def test_callable_with_info_records_status_iterations_time():
    X = np.linspace(0, 1, 6).reshape(-1, 1)
    with pytest.warns(UserWarning, match=r"1 of 6 MPC solves failed .*'infeasible': 1"):
        data = generate_dataset(law_with_info, X, progress=False)
    np.testing.assert_array_equal(data.U, np.column_stack([2 * X[:5, 0], -X[:5, 0]]))
    assert set(data.status) == {"optimal"} and set(data.iterations) == {3}
    np.testing.assert_array_equal(data.solve_time, 0.25)
    np.testing.assert_array_equal(data.failed_states, [[1.0]])
    assert list(data.failed_status) == ["infeasible"]


@pytest.mark.parametrize("n_jobs", [1, 2])
def test_a_state_that_raises_is_one_failed_record(n_jobs):
    X = np.linspace(0, 1, 11).reshape(-1, 1)
    with pytest.warns(UserWarning, match="1 of 11"):
        data = generate_dataset(functools.partial(law_that_raises, bad=0.5), X, progress=False,
                                chunk_size=4, n_jobs=n_jobs)
    assert data.n_samples == 10 and data.n_failed == 1
    np.testing.assert_array_equal(data.failed_states, [[0.5]])
    assert list(data.failed_status) == ["error: RuntimeError: solver crashed at this state"]
    np.testing.assert_array_equal(data.U.ravel(), np.delete(X.ravel(), 5) + 1.0)


def test_mpc_that_raises_on_one_state_finishes():
    """A NonlinearMPC whose solve raises on one state (a CasADi error, say) is one failed record."""
    mpc = isothermal_cstr().controller
    X = np.linspace(0.1, 0.9, 9).reshape(-1, 1)
    flaky = pickle_copy(mpc)
    flaky.__class__ = FlakyMPC
    with pytest.warns(UserWarning, match="1 of 9"):
        data = generate_dataset(flaky, X, progress=False)
    np.testing.assert_array_equal(data.failed_states, [[0.4]])
    assert data.failed_status[0] == "error: FloatingPointError: NaN in the dynamics"
    good = generate_dataset(mpc, np.delete(X, 3, axis=0), progress=False)
    np.testing.assert_allclose(data.U, good.U, atol=1e-6)


class FlakyMPC(NonlinearMPC):
    """An MPC whose solve raises at x = 0.4."""

    def _solve_from(self, x0, start, u_prev=None):
        if np.isclose(x0[0], 0.4):
            raise FloatingPointError("NaN in the dynamics")
        return super()._solve_from(x0, start, u_prev)


def pickle_copy(obj):
    import pickle

    return pickle.loads(pickle.dumps(obj))


def test_bad_controller_and_backend_are_refused():
    with pytest.raises(TypeError, match="`controller` must be a NonlinearMPC, a do-mpc MPC"):
        generate_dataset("mpc", [[0.0]], progress=False)
    with pytest.raises(ValueError, match="`backend` must be one of"):
        generate_dataset(cubic_law, [[0.0]], progress=False, backend="spark")
    with pytest.raises(ValueError, match=r"`states` must have shape \(n_samples, 2\)"):
        generate_dataset(CallableController(cubic_law, n_law_inputs=2), [[0.0]], progress=False)


@pytest.mark.parametrize("name", ["adapters", "store"])
def test_docstring_examples(name):
    import doctest
    import importlib

    result = doctest.testmod(importlib.import_module(f"sktree_symbolic.mpc.{name}"),
                             optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0


def test_dompc_law_of_state_and_previous_input(dompc_states):
    rows = np.column_stack([dompc_states[:6], np.linspace(-1, 1, 6)])  # (x1, x2, u_prev)
    data = generate_dataset(DoMPCController(build_dompc(), previous_input=True), rows, progress=False)

    def reference(z):
        mpc = build_dompc()
        mpc.u0 = z[2:]  # do-mpc's previous input, penalised by its rterm
        return mpc.make_step(z[:2].reshape(-1, 1)).ravel()

    ref = np.array([reference(z) for z in rows])
    np.testing.assert_allclose(data.U, ref, atol=1e-6)
    # the move penalty matters: the same states with u_prev = 0 give other labels
    plain = generate_dataset(build_dompc(), dompc_states[:6], progress=False)
    assert np.abs(plain.U - data.U).max() > 1e-2


def test_dompc_store_fingerprint(dompc_states, tmp_path):
    store = tmp_path / "dompc"
    first = generate_dataset(build_dompc(), dompc_states, progress=False, chunk_size=6, store=store)
    again = generate_dataset(DoMPCController(build_dompc), dompc_states, progress=False, chunk_size=6,
                             store=store)  # the same MPC built again: same settings
    assert (again.n_chunks_loaded, again.n_chunks_solved) == (2, 0)
    np.testing.assert_array_equal(again.U, first.U)
    with pytest.raises(ValueError, match=r"different controller settings \(settings that differ: "
                                         r"bounds, cold_guess, nlp_sha256, settings\)"):
        generate_dataset(build_dompc(n_horizon=8), dompc_states, progress=False, chunk_size=6, store=store)
