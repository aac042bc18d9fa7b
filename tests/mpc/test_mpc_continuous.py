"""State-bound excess between the sampling instants, Clopper-Pearson upper bounds and chunked
reference closed loops."""

import numpy as np
import pytest

pytest.importorskip("casadi")

from scipy.stats import binom  # noqa: E402

from sktree_symbolic.mpc import (  # noqa: E402
    Imitation,
    NonlinearSystem,
    clopper_pearson_upper,
    concatenate_evaluations,
    continuous_excess,
    continuous_max_violation,
    double_integrator,
    evaluate_closed_loop,
    simulate_closed_loop,
)


def unit_mass(lo=-1.0, hi=1.0):
    return NonlinearSystem(lambda x, u: [x[1], u[0]], [(lo, hi), (-5.0, 5.0)], [(-2.0, 2.0)])


def peak_excess(x0, v0, a, dt, lo, hi):
    """Largest excess of x(t) = x0 + v0 t + a t^2 / 2 over [0, dt] beyond [lo, hi], in closed form."""
    ts = [0.0, dt]
    if a != 0 and 0 < -v0 / a < dt:
        ts.append(-v0 / a)
    xs = [x0 + v0 * t + 0.5 * a * t * t for t in ts]
    return max(0.0, max(xs) - hi, lo - min(xs))


@pytest.mark.parametrize("x0, v0, a", [(0.9, 0.5, -1.0), (0.7, 1.2, -1.9), (-0.8, -0.9, 1.5),
                                       (0.2, 0.3, 0.4)])
def test_excess_between_samples_of_a_braked_mass_is_the_parabola_peak(x0, v0, a):
    # a constant input for one period of 1 s: the peak of the parabola, between the samples
    sys = unit_mass()
    sim = simulate_closed_loop(sys, lambda x: [a], [x0, v0], dt=1.0, t_final=1.0)
    got = continuous_excess(sys, sim)
    assert got.shape == (1, 2)
    assert got[0, 0] == pytest.approx(peak_excess(x0, v0, a, 1.0, -1.0, 1.0), abs=1e-9)
    # the velocity is linear in t: its excess is at a sample (none here)
    assert got[0, 1] == 0.0


def test_excess_along_a_multi_step_run_matches_each_interval():
    # bang-bang on the velocity from (0.8, 1): every sample is (0.8, +-1), inside the bounds; the
    # position peaks at 1.05 in every other period
    sys = unit_mass()
    law = lambda x: [-2.0] if x[1] > 0 else [2.0]  # noqa: E731
    sim = simulate_closed_loop(sys, law, [0.8, 1.0], dt=1.0, t_final=4.0)
    got = continuous_excess(sys, sim)
    want = [peak_excess(sim.x[k, 0], sim.x[k, 1], sim.u[k, 0], 1.0, -1.0, 1.0) for k in range(4)]
    np.testing.assert_allclose(got[:, 0], want, atol=1e-8)
    assert sim.max_violation == 0.0
    np.testing.assert_allclose(got[:, 0], [0.05, 0.0, 0.05, 0.0], atol=1e-9)
    case = double_integrator()
    ev = evaluate_closed_loop(case, case.controller, [[1.0, 0.0], [-2.0, 1.0]], n_steps=5)
    with pytest.raises(ValueError, match="discrete-time: it has no trajectory between its samples"):
        continuous_excess(case.system, ev.results[0])
    np.testing.assert_array_equal(continuous_max_violation(case, ev), ev.max_violation)


def test_continuous_max_violation_of_a_case_is_the_run_maximum(tmp_path):
    import dataclasses

    from sktree_symbolic.mpc import as_case

    case = as_case(double_integrator().controller, n_steps=1)
    cont = dataclasses.replace(case, system=unit_mass(), dt=1.0)
    ev = evaluate_closed_loop(cont, lambda x: [-1.0], [[0.9, 0.5], [0.0, 0.0]], cost=lambda x, u, p: 0.0)
    got = continuous_max_violation(cont, ev)
    want = [max(continuous_excess(cont.system, r).max(), 0.0) for r in ev.results]
    np.testing.assert_allclose(got, want)
    assert got[0] == pytest.approx(0.025, abs=1e-9) and got[1] == 0.0


def test_clopper_pearson_upper_against_closed_form_and_binomial():
    assert clopper_pearson_upper(0, 1000, 0.95) == pytest.approx(1 - 0.05 ** (1 / 1000), rel=1e-12)
    for k, n in [(5, 100), (19, 30), (1, 1000)]:
        p = clopper_pearson_upper(k, n, 0.95)
        # the exact upper bound: P(Binomial(n, p) <= k) = 0.05
        assert binom.cdf(k, n, p) == pytest.approx(0.05, rel=1e-9)
    assert clopper_pearson_upper(7, 7, 0.95) == 1.0
    with pytest.raises(ValueError, match=r"`n_events` must be an integer in \[0, n\] = \[0, 10\]; got 11"):
        clopper_pearson_upper(11, 10, 0.95)


def test_reference_closed_loops_are_stored_in_chunks_and_a_longer_list_solves_only_new_chunks(
        tmp_path, monkeypatch):
    from sktree_symbolic.mpc import imitate

    case = double_integrator()
    X0 = np.array([[1.0, 0.0], [-2.0, 1.0], [0.5, 0.5], [2.0, -1.0], [-1.0, -1.0], [0.0, 1.0]])
    whole = evaluate_closed_loop(case, case.controller, X0)
    calls = []
    real = imitate.evaluate_closed_loop

    def counting(case, policy, states, **kw):
        calls.append(len(states))
        return real(case, policy, states, **kw)

    monkeypatch.setattr(imitate, "evaluate_closed_loop", counting)
    first = Imitation(case, store=tmp_path, reference_chunk=2).reference(X0[:4])
    assert calls == [2, 2]
    longer = Imitation(case, store=tmp_path, reference_chunk=2).reference(X0)
    assert calls == [2, 2, 2]  # the first four states' runs come from the store
    np.testing.assert_array_equal(longer.initial_states, X0)
    np.testing.assert_allclose(longer.cost, whole.cost)
    np.testing.assert_allclose(first.cost, whole.cost[:4])
    both = concatenate_evaluations([first, evaluate_closed_loop(case, case.controller, X0[4:])])
    np.testing.assert_allclose(both.cost, whole.cost)
    with pytest.raises(ValueError, match="at least one ClosedLoopEvaluation"):
        concatenate_evaluations([])
