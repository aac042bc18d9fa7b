"""validate_policy: the bounds, the criteria with their reasons, reproducibility, errors, plot."""

import math
import re

import numpy as np
import pytest

pytest.importorskip("casadi")

from scipy.optimize import brentq  # noqa: E402
from scipy.stats import binom  # noqa: E402

from sktree_symbolic.mpc import double_integrator, validate_policy  # noqa: E402
from sktree_symbolic.mpc.validate import clopper_pearson_lower, hoeffding_lower  # noqa: E402


@pytest.fixture(scope="module")
def di():
    return double_integrator()


@pytest.fixture(scope="module")
def di_mpc(di):
    return validate_policy(di, di.controller, n=25, random_state=3)


# ------------------------------------------------------------------ the bounds
@pytest.mark.parametrize("n", [1, 10, 1000])
@pytest.mark.parametrize("confidence", [0.9, 0.95, 0.99])
def test_clopper_pearson_no_failure_is_closed_form(n, confidence):
    # P(all n succeed | p) = p^n = 1 - confidence at the bound
    assert clopper_pearson_lower(n, n, confidence) == pytest.approx((1 - confidence) ** (1 / n), rel=1e-12)


@pytest.mark.parametrize("k, n", [(1, 10), (95, 100), (990, 1000), (500, 1000)])
def test_clopper_pearson_inverts_the_binomial_tail(k, n):
    # the bound p solves P(Binomial(n, p) >= k) = 1 - confidence, computed here by root finding
    c = 0.95
    p = brentq(lambda q: binom.sf(k - 1, n, q) - (1 - c), 1e-12, 1 - 1e-12, xtol=1e-14)
    assert clopper_pearson_lower(k, n, c) == pytest.approx(p, abs=1e-9)


def test_clopper_pearson_zero_successes_is_zero():
    assert clopper_pearson_lower(0, 50, 0.95) == 0.0


def test_hoeffding_by_hand():
    # 1 - sqrt(ln(20) / 2000) and 0.9 - sqrt(ln(100) / 200)
    ln20, ln100 = 2.995732273553991, 4.605170185988091
    assert hoeffding_lower(1000, 1000, 0.95) == pytest.approx(1 - math.sqrt(ln20 / 2000), rel=1e-12)
    assert hoeffding_lower(90, 100, 0.99) == pytest.approx(0.9 - math.sqrt(ln100 / 200), rel=1e-12)
    assert hoeffding_lower(1, 100, 0.95) == 0.0  # clipped
    # the exact bound is the tighter one
    assert clopper_pearson_lower(95, 100, 0.95) > hoeffding_lower(95, 100, 0.95)


@pytest.mark.parametrize("args, match", [
    ((5, 4, 0.95), r"`n_success` must be an integer in \[0, n\] = \[0, 4\]; got 5"),
    ((1, 0, 0.95), r"`n` must be a positive integer; got 0"),
    ((1, 2, 1.0), r"`confidence` must lie strictly between 0 and 1 \(e.g. 0.95\); got 1.0"),
])
def test_bound_errors(args, match):
    for fun in (clopper_pearson_lower, hoeffding_lower):
        with pytest.raises(ValueError, match=match):
            fun(*args)


# ------------------------------------------------------------------ the criteria
def test_mpc_itself_succeeds_everywhere(di, di_mpc):
    res = di_mpc
    assert res.n == 25 and res.n_success == 25 and res.success_rate == 1.0
    assert res.reasons == [""] * 25 and res.failures == [] and res.failing_states.shape == (0, 2)
    np.testing.assert_array_equal(res.loss, 0.0)
    assert res.evaluation is res.reference  # the MPC's runs are not made twice
    assert res.clopper_pearson_bound == pytest.approx(0.05 ** (1 / 25))
    assert res.hoeffding_bound == pytest.approx(1 - math.sqrt(math.log(20) / 50))
    assert "25/25 runs succeed (100.00 %)" in res.summary()


def test_constant_zero_input_fails_with_every_reason(di, di_mpc):
    # u = 0 keeps x2 constant: x1 drifts (out of |x1| <= 5 unless x2 is small) and never
    # reaches the set point
    res = validate_policy(di, lambda x: [0.0], initial_states=di_mpc.initial_states,
                          reference=di_mpc.reference)
    assert res.n_success == 0 and res.clopper_pearson_bound == 0.0 and res.hoeffding_bound == 0.0
    np.testing.assert_array_equal(res.failing_states, di_mpc.initial_states)
    n_out = 0
    for (_, why), loss, run in zip(res.failures, res.loss, res.evaluation.results, strict=True):
        if run.n_violations:
            n_out += 1
            assert why.startswith(f"state constraints violated at {run.n_violations} samples "
                                  f"(max excess {run.max_violation:.3g}); not converged: ")
        else:
            assert why.startswith("not converged: final |x - x_sp| = ")
        assert why.endswith(f"cost loss {loss:.4g} > max_loss 0.05")
    assert 0 < n_out < res.n


def test_slow_but_stable_law_fails_on_cost_only(di, di_mpc):
    # a detuned linear feedback settles without leaving the box, at 5 % to 40 % more cost
    def slow(x):
        return [-0.2 * x[0] - 0.6 * x[1]]

    res = validate_policy(di, slow, initial_states=di_mpc.initial_states, reference=di_mpc.reference)
    assert res.n_success == 0
    assert res.reasons == [f"cost loss {v:.4g} > max_loss 0.05" for v in res.loss]
    assert (res.loss > 0.05).all()
    lenient = validate_policy(di, slow, initial_states=res.initial_states, reference=res.reference,
                              max_loss=np.inf)
    assert lenient.n_success == res.n
    np.testing.assert_array_equal(lenient.loss, res.loss)


def test_cost_floor_judges_small_costs_in_absolute_terms(di, di_mpc):
    def slow(x):
        return [-0.2 * x[0] - 0.6 * x[1]]

    res = validate_policy(di, slow, initial_states=di_mpc.initial_states, reference=di_mpc.reference)
    J, J_mpc = res.evaluation.cost, res.reference.cost
    floor = float(np.median(J_mpc))
    floored = res.rejudge(cost_floor=floor)
    small = J_mpc < floor
    expected = np.where(small, J - J_mpc <= 0.05 * floor, (J - J_mpc) / J_mpc <= 0.05)
    assert 0 < expected.sum() < res.n  # the floor changes some verdicts, not all
    np.testing.assert_array_equal(floored.success, expected)
    for i in np.flatnonzero(small & ~expected):
        assert floored.reasons[i] == (f"cost excess {J[i] - J_mpc[i]:.4g} > max_loss * cost_floor = "
                                      f"{0.05 * floor:.4g} (MPC cost {J_mpc[i]:.4g} < cost_floor)")
    # the same verdicts when the floor is given to validate_policy (rejudge re-simulates nothing)
    direct = validate_policy(di, slow, initial_states=res.initial_states, reference=res.reference,
                             cost_floor=floor)
    np.testing.assert_array_equal(direct.success, floored.success)
    assert floored.evaluation is res.evaluation and floored.cost_floor == floor
    assert res.rejudge(max_loss=np.inf).n_success == res.n
    assert res.rejudge(confidence=0.99).confidence == 0.99


def test_band_decides_convergence(case):
    # F = 54 settles at x_sp = 0.6 up to ~1e-7 after 5 min; a band of 1e-12 is not met
    res = validate_policy(case, lambda x: [54.0], n=3, random_state=1, max_loss=np.inf, band=1e-12)
    assert all(r.startswith("not converged: final |x - x_sp| = ") for r in res.reasons)
    np.testing.assert_array_equal(res.band, [1e-12])


def test_a_policy_that_raises_is_a_failure_with_its_message(di, di_mpc):
    def bad(x):
        raise ZeroDivisionError("no law here")

    res = validate_policy(di, bad, initial_states=di_mpc.initial_states[:2], reference=None)
    assert res.n_success == 0
    assert all(r.startswith("run failed (PolicyError: The policy raised ZeroDivisionError at step 0")
               and "no law here" in r for r in res.reasons)


def test_seeded_reproducibility(di):
    a = validate_policy(di, lambda x: [-0.5 * x[0] - x[1]], n=8, random_state=7)
    b = validate_policy(di, lambda x: [-0.5 * x[0] - x[1]], n=8, random_state=7)
    c = validate_policy(di, lambda x: [-0.5 * x[0] - x[1]], n=8, random_state=8)
    np.testing.assert_array_equal(a.initial_states, b.initial_states)
    np.testing.assert_array_equal(a.success, b.success)
    np.testing.assert_array_equal(a.loss, b.loss)
    assert a.reasons == b.reasons
    assert not np.array_equal(a.initial_states, c.initial_states)


# ------------------------------------------------------------------ errors
@pytest.mark.parametrize("kwargs, exc, match", [
    (dict(n=0), ValueError, r"`n` must be a positive integer \(number of initial states\); got 0"),
    (dict(n=2.5), ValueError, r"`n` must be a positive integer"),
    (dict(confidence=95), ValueError, r"`confidence` must lie strictly between 0 and 1"),
    (dict(confidence="high"), TypeError, r"`confidence` must be a number in \(0, 1\); got 'high'"),
    (dict(max_loss=-0.1), ValueError, r"`max_loss` must be a non-negative number"),
    (dict(cost_floor=-1.0), ValueError, r"`cost_floor` must be a non-negative number \(0: the loss"),
    (dict(cost_floor=np.inf), ValueError, r"`cost_floor` must be a non-negative number"),
    (dict(cost_floor="x"), TypeError, r"`cost_floor` must be a non-negative number; got 'x'"),
    (dict(band=[0.1, 0.1, 0.1]), ValueError, r"`band` must be a number or 2 numbers, one per state"),
    (dict(band=0.0), ValueError, r"`band` must be positive \(inf ignores a state\)"),
    (dict(initial_states=[[0.0, 0.0, 0.0]]), ValueError, r"`initial_states` must have shape \(n, 2\)"),
])
def test_bad_arguments(di, kwargs, exc, match):
    with pytest.raises(exc, match=match):
        validate_policy(di, lambda x: [0.0], **kwargs)


NAN_ROW = [[1.0, 0.0], [0.5, np.nan], [np.inf, 0.0]]
STEPS = "`n_steps` must be a positive integer (control actions per run); got "


@pytest.mark.parametrize("kwargs, match", [
    # a NaN state used to reach closed_loop_loss: "evaluation and reference must come from the same ..."
    (dict(initial_states=NAN_ROW), "`initial_states` must be finite; row 1 is [0.5, nan] (2 non-finite "
                                   "row(s) in all). Drop or replace those rows."),
    (dict(initial_states=np.zeros((0, 2))), "`initial_states` must have shape (n, 2), one state per row, "
                                            "n >= 1; got (0, 2)."),
    (dict(initial_states=[["a", "b"]]), "`initial_states` must be a numeric array of shape (n, 2); got "
                                        "[['a', 'b']]."),
    # 0 and -1 counted every run, the MPC's too, as failed; 1.5 ran 1 step; nan failed in int()
    (dict(n_steps=0), STEPS + "0."),
    (dict(n_steps=-1), STEPS + "-1."),
    (dict(n_steps=1.5), STEPS + "1.5 (a float); pass a whole number as an int."),
    (dict(n_steps=30.0), STEPS + "30.0 (a float); pass a whole number as an int."),
    (dict(n_steps=float("nan")), STEPS + "nan (a float); pass a whole number as an int."),
    (dict(n_steps=True), STEPS + "True (a bool); pass a whole number."),
    (dict(n=True), "`n` must be a positive integer (number of initial states); got True (a bool); pass a "
                   "whole number."),
    (dict(n=np.float64(10)), "`n` must be a positive integer (number of initial states); got "
                             "np.float64(10.0) (a float64); pass a whole number as an int."),
    (dict(band="wide"), "`band` must be a number or 2 numbers, one per state; got 'wide'."),
    (dict(band=[0.1, "x"]), "`band` must be a number or 2 numbers, one per state; got [0.1, 'x']."),
    (dict(band=np.nan), "`band` must be positive (inf ignores a state); got [nan, nan]."),
    (dict(max_loss=np.nan), "`max_loss` must be a non-negative number (0.05 for 5 %); got nan."),
])
def test_bad_arguments_are_refused_before_any_run(di, monkeypatch, kwargs, match):
    import sktree_symbolic.mpc.simulate as simulate
    import sktree_symbolic.mpc.validate as validate

    def no_run(*args, **kwargs):
        raise AssertionError("a closed loop or a sample was started before the arguments were checked")

    monkeypatch.setattr(validate, "feasible_initial_states", no_run)
    monkeypatch.setattr(simulate, "_one_run", no_run)
    with pytest.raises(ValueError, match=f"^{re.escape(match)}$"):
        validate_policy(di, lambda x: [0.0], **kwargs)


@pytest.mark.parametrize("kwargs, match", [
    (dict(confidence=True), "`confidence` must be a number in (0, 1); got True."),
    (dict(confidence="0.9"), "`confidence` must be a number in (0, 1); got '0.9'."),
    (dict(max_loss=True), "`max_loss` must be a non-negative number; got True."),
    (dict(case=None), "`case` must be a CaseStudy (e.g. double_integrator()); got NoneType."),
    (dict(policy="mpc"), "`policy` must be a NonlinearMPC, an estimator with `.predict(X)` or a callable "
                         "x -> u; got str."),
])
def test_bad_types_are_refused_before_any_run(di, monkeypatch, kwargs, match):
    import sktree_symbolic.mpc.validate as validate

    monkeypatch.setattr(validate, "feasible_initial_states", None)  # calling it would be a TypeError too
    args = {"case": di, "policy": lambda x: [0.0], **kwargs}
    with pytest.raises(TypeError, match=f"^{re.escape(match)}$"):
        validate_policy(args.pop("case"), args.pop("policy"), **args)


def test_a_numpy_integer_is_a_count(di, di_mpc):
    res = validate_policy(di, di.controller, initial_states=di_mpc.initial_states[:2], n_steps=np.int64(4))
    assert [r.n_steps for r in res.evaluation.results] == [4, 4]


def test_bad_policy_and_reference(di, di_mpc):
    with pytest.raises(TypeError, match=r"`policy` must be a NonlinearMPC, an estimator .* got int"):
        validate_policy(di, 3, initial_states=di_mpc.initial_states, reference=di_mpc.reference)
    with pytest.raises(ValueError, match=r"`reference` must come from the same initial states"):
        validate_policy(di, lambda x: [0.0], initial_states=di_mpc.initial_states[:3],
                        reference=di_mpc.reference)
    with pytest.raises(ValueError, match=r"`reference` runs have 30 steps but this validation uses 5"):
        validate_policy(di, lambda x: [0.0], initial_states=di_mpc.initial_states,
                        reference=di_mpc.reference, n_steps=5)
    with pytest.raises(TypeError, match=r"`reference` must be a ClosedLoopEvaluation"):
        validate_policy(di, lambda x: [0.0], initial_states=di_mpc.initial_states, reference=[1])


# ------------------------------------------------------------------ plot
def test_plot_colours_by_success(di, di_mpc):
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    mixed = validate_policy(di, lambda x: [-0.5 * x[0] - x[1]], initial_states=di_mpc.initial_states,
                            reference=di_mpc.reference, max_loss=np.inf)
    ax = mixed.plot()
    good, bad = ax.collections
    np.testing.assert_allclose(good.get_offsets(), mixed.initial_states[mixed.success])
    np.testing.assert_allclose(bad.get_offsets(), mixed.failing_states)
    assert ax.get_xlabel() == "x1" and ax.get_ylabel() == "x2"
    with pytest.raises(ValueError, match=r"`dims` must be two state indices in \[0, 2\)"):
        mixed.plot(dims=(0, 2))
    plt.close("all")


def test_plot_one_state_uses_the_loss(case):
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    res = validate_policy(case, lambda x: [54.0], n=3, random_state=1)
    assert res.n_success == 3  # the steady-state feed costs less than this MPC in closed loop
    ax = res.plot()
    np.testing.assert_allclose(ax.collections[0].get_offsets(),
                               np.column_stack([res.initial_states[:, 0], res.loss]))
    assert ax.get_xlabel() == "x" and ax.get_ylabel() == "relative cost loss vs MPC"
    plt.close("all")
