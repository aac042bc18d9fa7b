"""Issue 12, items 6, 8 and 12 (the MILP's side): threads, solver settings, output."""

import threading
import warnings

import numpy as np
import pytest
from test_milp import _kinked, _problem

from sktree_symbolic import SymbolicTreeRegressor
from sktree_symbolic.basis import make_basis
from sktree_symbolic.methods import MILP
from sktree_symbolic.solvers import Status, milp


def _fit(X, y, method="milp", **kwargs):
    return SymbolicTreeRegressor(method=method, max_depth=2, basis="linear", split_penalty=1e-3,
                                 coef_penalty=1e-4, **kwargs).fit(X, y)


def test_two_fits_in_threads_finish_in_silence(capfd):
    # Today: two MILP fits under joblib's threading backend hang for ever
    # (Pyomo's output capture), after HiGHS printed "Hessian has dimension 102
    # but no nonzeros, so is ignored". Run them in a daemon thread, wait 60 s.
    from joblib import Parallel, delayed

    X, y = _kinked(3, n=16)
    result = {}

    def run():
        result["fits"] = Parallel(n_jobs=2, backend="threading")(
            delayed(_fit)(X, y + shift) for shift in (0.0, 1.0))

    worker = threading.Thread(target=run, daemon=True)
    worker.start()
    worker.join(timeout=60)
    assert not worker.is_alive(), "two MILP fits in threads did not finish within 60 s"
    a, b = result["fits"]
    serial = _fit(X, y)
    assert a.objective_ == pytest.approx(serial.objective_, rel=1e-9)
    assert a.is_optimal_ and b.is_optimal_
    assert capfd.readouterr() == ("", "")


@pytest.mark.parametrize("options, message", [
    ({"mip_rel_gapp": 1e-3}, r"'mip_rel_gapp' is not a HiGHS option\. Did you mean 'mip_rel_gap'"),
    ({"mip_max_nodes": 2.5}, r"'mip_max_nodes' takes a value of type int; got 2\.5 \(float\)"),
    ({"presolve": True}, r"'presolve' takes a value of type string; got True \(bool\)"),
    ({"mip_abs_gap": -1.0}, r"HiGHS refuses mip_abs_gap=-1\.0: out of the option's range"),
    ({"time_limit": 5.0}, r"'time_limit' is set from the estimator's parameter 'time_limit'"),
])
def test_bad_solver_options_are_errors_naming_the_option(options, message):
    X, y = _kinked(3, n=10)
    with pytest.raises(ValueError, match=message):
        _fit(X, y, method=MILP(options=options))
    problem, _ = _problem(X, y, 1, None, solver_options=options)
    with pytest.raises(ValueError, match=message):
        milp.solve(problem)


def test_solver_options_the_milp_uses_are_not_warned_of():
    X, y = _kinked(3, n=10)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        _fit(X, y, method=MILP(options={"presolve": "off"}))


def test_valid_solver_options_reach_highs():
    X, y = _kinked(3, n=10)
    problem, _ = _problem(X, y, 2, None, solver_options={"mip_max_nodes": 0})
    _, report = milp.solve(problem)
    assert report.message == "Solution limit reached"  # HiGHS's words for its node limit
    assert report.status is Status.WORK_LIMIT
    assert not report.is_optimal


def test_appsi_highs_is_the_direct_path():
    assert milp.available_solvers()[:2] == ["highs", "appsi_highs"]
    X, y = _kinked(4, n=12)
    a, b = _fit(X, y), _fit(X, y, method=MILP(solver="appsi_highs"))
    assert b.is_optimal_ and b.objective_ == pytest.approx(a.objective_, rel=1e-9)


def test_a_solver_that_is_not_installed_is_a_clear_error():
    X, y = _kinked(4, n=12)
    problem, _ = _problem(X, y, 1, None, solver="gurobi")
    with pytest.raises(ValueError, match=r"MILP\(solver='gurobi'\): not available through Pyomo.*Available: "
                                         r"\['highs', 'appsi_highs'"):
        milp.solve(problem)


def test_a_fit_prints_nothing(capfd):
    # Today HiGHS printed "Hessian has dimension ... but no nonzeros" (Pyomo's
    # interface passed an empty Hessian) and a banner on the first solve.
    X, y = _kinked(1)
    SymbolicTreeRegressor(method="milp", max_depth=1, basis="cubic", coef_bound=50,
                          prediction_bounds=(0.0, 2.0), split_penalty=1e-3).fit(X, y)
    out, err = capfd.readouterr()
    assert out == "" and err == ""


def test_verbose_shows_the_highs_log(capfd):
    X, y = _kinked(1)
    problem, _ = _problem(X, y, 1, None, verbose=True)
    milp.solve(problem)
    out, _ = capfd.readouterr()
    assert "Solving MIP model with:" in out


def test_model_size_is_the_model_as_last_solved():
    X, y = _kinked(1)
    problem, _ = _problem(X, y, 2, (0.0, 2.0), basis=make_basis("linear"))
    _, report = milp.solve(problem)
    n, L, K = 14, 4, 2
    n_int = L - 1
    # d, a (one feature: none), b, z, c+-, e; all free (bounds 0..1 or more)
    assert report.model_size[0] == n_int + n_int + n * L + 2 * L * K + n
    assert report.model_size[2] == n_int + n * L
    unbounded, _ = _problem(X, y, 2, None, basis=make_basis("linear"))
    _, plain = milp.solve(unbounded)
    rows_added = report.model_size[1] - plain.model_size[1]
    assert (rows_added > 0) == (report.stats["rounds"] > 1)


def test_the_pyomo_model_is_the_same_model():
    # For the solvers not installed here: rows, columns, domains and objective agree.
    pyo = pytest.importorskip("pyomo.environ")
    from sktree_symbolic.solvers.milp import formulation, tree_ids
    from sktree_symbolic.solvers.milp.pyomo import to_pyomo

    X, y = _kinked(2, n=8)
    problem, _ = _problem(X, y, 2, (0.0, 2.0), basis=make_basis("linear"))
    model = formulation.build_model(problem)
    model.rows.append(formulation.prediction_bound_rows(model, [0, 3]))
    m = to_pyomo(model)
    assert len(m.rows) == model.n_row and len(m.x) == model.n_col
    assert sum(m.x[j].is_binary() for j in m.x) == int(model.integrality.sum())
    root = tree_ids.canonical_tree(model, milp.solve(problem)[0])
    x, _ = tree_ids.start_vector(model, root, problem.leaf_problem())
    for j, v in enumerate(x):
        m.x[j].set_value(float(v), skip_validation=True)
    assert pyo.value(m.objective) == pytest.approx(float(model.cost @ x), rel=1e-12)
    def violation(c):
        body = pyo.value(c.body)
        low = -np.inf if c.lower is None else pyo.value(c.lower)
        up = np.inf if c.upper is None else pyo.value(c.upper)
        return max(low - body, body - up)

    assert max(violation(c) for c in m.rows.values()) <= 1e-9
    assert formulation.infeasibilities(model, x) == []


def test_the_pyomo_path_solves_the_same_model():
    # Pyomo's own appsi_highs plugin stands in for the solvers not installed here.
    from sktree_symbolic.solvers.milp import formulation
    from sktree_symbolic.solvers.milp.highs import HighsSession
    from sktree_symbolic.solvers.milp.pyomo import PyomoSession

    X, y = _kinked(1)
    problem, _ = _problem(X, y, 2, None)
    model = formulation.build_model(problem)
    direct = HighsSession(model, 1e-9, None, {}, False).solve(None)
    via_pyomo = PyomoSession(model, "appsi_highs", 1e-9, None, {}, False).solve(None)
    assert via_pyomo.optimal and direct.optimal
    assert via_pyomo.objective == pytest.approx(direct.objective, rel=1e-7)
    assert formulation.infeasibilities(model, via_pyomo.x, tol=1e-6) == []
