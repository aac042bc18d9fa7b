"""The safety augmentation (sktree_symbolic.mpc.SafetyAugmentedPolicy) on plants with known answers."""

import pickle

import numpy as np
import pytest

pytest.importorskip("casadi")

from sktree_symbolic import SymbolicTreeRegressor  # noqa: E402
from sktree_symbolic.mpc import (  # noqa: E402
    NonlinearMPC,
    NonlinearSystem,
    SafetyAugmentedPolicy,
    double_integrator,
    evaluate_closed_loop,
    learn_law,
    simulate_closed_loop,
)
from sktree_symbolic.mpc.imitate import excess_rank  # noqa: E402

A = np.array([[1.0, 1.0], [0.0, 1.0]])
B = np.array([1.0, 0.5])


@pytest.fixture(scope="module")
def di():
    return double_integrator()


class bad_law:
    """The LQR, except a leaf that pushes on at full input towards the x1 wall (x1 > 1, moving up)."""

    def __init__(self, K):
        self.K = K

    def __call__(self, x):
        return [1.0] if x[0] > 1.0 and x[1] > 0.0 else [float(np.clip(-self.K @ x, -1.0, 1.0)[0])]


def hand_excess(x, V, K, tail):
    """The plan ``V`` from ``x`` on x+ = A x + B u, then ``tail`` clipped LQR moves: the largest
    excess of |x_i| <= 5 over the predicted states (plain numpy, not the policy's CasADi model)."""
    worst = 0.0
    for t in range(len(V) + tail):
        u = V[t][0] if t < len(V) else float(np.clip(-K @ x, -1.0, 1.0)[0])
        x = A @ x + B * u
        worst = max(worst, float(np.max(np.abs(x) - 5.0)))
    return worst


def hand_candidate(x, law, n):
    V = []
    for _ in range(n):
        V.append(law(x))
        x = A @ x + B * V[-1][0]
    return np.array(V)


def test_the_fallback_is_the_mpc_plan_until_the_law_s_plan_keeps_the_bounds(di):
    # From x0 = (0, 2) the bad leaf drives x1 to 246 (plain law); the augmented law applies the
    # MPC's plan from x0 while the law's own 5-move plan (+ LQR tail) leaves the box, then the law.
    c = di.controller
    K = c.lqr_gain()
    law = bad_law(K)
    x0 = np.array([0.0, 2.0])
    plain = simulate_closed_loop(di.system, law, x0, 1.0, 30.0)
    assert plain.x[:, 0].max() > 200
    safe = SafetyAugmentedPolicy(law, c, initial="mpc", tail_steps=20)
    sim = simulate_closed_loop(di.system, safe, x0, 1.0, 30.0)
    V0 = c.reset().solve(x0).u  # the MPC's plan from x0, solved here again
    # the law's plan is accepted exactly where its hand-computed excess is 0 (the fallback's is 0)
    expected = [hand_excess(x, hand_candidate(x, law, 5), K, 20) <= 1e-9 for x in sim.x[:-1]]
    assert safe.accepted == expected
    first = expected.index(True)
    assert first == 4
    np.testing.assert_allclose(sim.u[:first, 0], V0[:first, 0], atol=1e-9)
    for k in range(first, 30):
        assert sim.u[k, 0] == pytest.approx(law(sim.x[k])[0], abs=1e-12)
    assert np.abs(sim.x).max() <= 5.0 + 1e-9
    # the stored fallback after the first step: the plan shifted by one, the LQR's input at the
    # plan's last predicted state appended
    safe.reset()
    for V, x in ((V0, x0), (np.array([[-1.0], [-1.0], [-0.5], [0.0], [0.3]]), np.array([2.0, 1.0]))):
        safe.reset()
        safe.plan = V.copy()
        u = safe(x)
        assert safe.accepted == [False]
        xN = x.copy()
        for v in V:
            xN = A @ xN + B * v[0]
        np.testing.assert_allclose(u, V[0], atol=0)
        np.testing.assert_allclose(safe.plan[:-1], V[1:], atol=0)
        assert safe.plan[-1, 0] == pytest.approx(float(np.clip(-K @ xN, -1, 1)[0]), abs=1e-12)


@pytest.mark.parametrize("x0", [[0.0, 2.0], [1.5, 1.0], [-2.0, 3.0]])
def test_the_applied_plan_s_predicted_excess_never_increases(di, x0):
    # initial="law": the first candidate is accepted however far it leaves the box; from then on
    # the applied plan's predicted excess (computed by hand) never grows, and it bounds the loop's
    c = di.controller
    K = c.lqr_gain()
    law = bad_law(K)
    safe = SafetyAugmentedPolicy(law, c, tail_steps=20)
    sim = simulate_closed_loop(di.system, safe, x0, 1.0, 30.0)
    plain = simulate_closed_loop(di.system, law, x0, 1.0, 30.0)
    safe.reset()
    applied = []
    for x in sim.x[:-1]:
        u = safe(x)
        applied.append(hand_excess(x, np.vstack([u, safe.plan[:-1]]), K, 20))
    assert not all(safe.accepted)  # the fallback was used
    assert np.all(np.diff(applied) <= 1e-9), applied
    loop_excess = float(np.max(np.abs(sim.x) - 5.0))
    assert loop_excess <= applied[0] + 1e-9
    assert float(np.max(np.abs(plain.x) - 5.0)) > 10 * max(loop_excess, 1.0)


def wall_mass():
    """A unit mass x+ = (x0 + x1 + u / 2, x1 + u), |u| <= 1, a wall x0 <= 1, and its 1-move MPC."""
    sys = NonlinearSystem(lambda x, u: [x[0] + x[1] + 0.5 * u[0], x[1] + u[0]], [(-10, 1), (-5, 5)],
                          [(-1, 1)], setpoint=[0.0, 0.0], sampling_period=1.0)
    return sys, NonlinearMPC(sys, horizon=2, input_weight=1.0, terminal_weight="dare")


def test_a_longer_first_plan_keeps_the_wall_the_short_one_lets_the_law_cross():
    # From (-9, 3.7) towards the wall: the clipped LQR (the "law") crosses it by 0.97. The 1-move
    # MPC's plan, then 20 LQR moves, predicts the same 0.97, so the augmentation accepts the law at
    # every step; the first plan of 10 moves (the MPC over 10 moves) keeps the wall with its tail,
    # so the law is refused until its own plan keeps it too, and the loop keeps the wall.
    sys, mpc = wall_mass()
    K = mpc.lqr_gain()
    law = lambda x: np.clip(-K @ x, -1.0, 1.0)  # noqa: E731
    x0 = np.array([-9.0, 3.7])
    wall = lambda sim: float(max(sim.x[:, 0].max() - 1.0, 0.0))  # noqa: E731
    plain = simulate_closed_loop(sys, law, x0, 1.0, 20.0)
    assert wall(plain) == pytest.approx(0.9726, abs=1e-4)
    short = SafetyAugmentedPolicy(law, mpc, initial="mpc", tail_steps=20)
    sim = simulate_closed_loop(sys, short, x0, 1.0, 20.0)
    assert all(short.accepted) and wall(sim) == pytest.approx(wall(plain), abs=1e-12)
    long = SafetyAugmentedPolicy(law, mpc, initial="mpc", tail_steps=20, plan_steps=10)
    assert long.n_horizon == 10 and long.plan_steps == 10 and short.n_horizon == 1
    sim = simulate_closed_loop(sys, long, x0, 1.0, 20.0)
    assert wall(sim) <= 1e-9
    assert not long.accepted[0] and sum(long.accepted) >= 15  # the law's own from its 2nd move on
    # the first input is the 10-move MPC's, and so is the stored plan after it (shifted by one)
    V0 = mpc.with_horizon(11).solve(x0, warm_start=False).u
    np.testing.assert_allclose(sim.u[0], V0[0], atol=1e-9)
    long.reset()(x0)
    assert long.plan.shape == (10, 1)
    np.testing.assert_allclose(long.plan[:-1], V0[1:], atol=1e-9)
    assert hand_excess_wall(x0, V0, K, 20) == pytest.approx(0.0, abs=1e-9)
    assert hand_excess_wall(x0, mpc.solve(x0, warm_start=False).u, K, 20) == pytest.approx(0.9726, abs=1e-4)


class _Failed:
    success = False


def test_a_failed_longer_first_plan_falls_back_to_the_mpc_s_plan_and_the_lqr(monkeypatch):
    # the 10-move problem "fails": the first plan is the 1-move MPC's input, then 9 clipped LQR
    # inputs on the model, the 1-move augmentation's prediction (0.97 past the wall)
    sys, mpc = wall_mass()
    K = mpc.lqr_gain()
    x0 = np.array([-9.0, 3.7])
    safe = SafetyAugmentedPolicy(never(), mpc, initial="mpc", tail_steps=20, plan_steps=10)
    monkeypatch.setattr(safe._initial_mpc, "solve", lambda x, warm_start=None: _Failed())
    u = safe(x0)
    V, x = [mpc.solve(x0, warm_start=False).u[0]], x0.copy()
    x = np.array([x[0] + x[1] + 0.5 * V[0][0], x[1] + V[0][0]])
    for _ in range(9):
        V.append(np.clip(-K @ x, -1.0, 1.0))
        x = np.array([x[0] + x[1] + 0.5 * V[-1][0], x[1] + V[-1][0]])
    V = np.array(V)
    assert safe.accepted == [False]
    np.testing.assert_allclose(u, V[0], atol=1e-9)
    np.testing.assert_allclose(safe.plan[:-1], V[1:], atol=1e-9)
    assert hand_excess_wall(x0, V, K, 20) == pytest.approx(0.9726, abs=1e-4)


def hand_excess_wall(x, V, K, tail):
    """The wall mass's largest x0 - 1 over the plan ``V`` and ``tail`` clipped LQR moves (numpy)."""
    A, B = np.array([[1.0, 1.0], [0.0, 1.0]]), np.array([0.5, 1.0])
    worst = 0.0
    for t in range(len(V) + tail):
        u = V[t][0] if t < len(V) else float(np.clip(-K @ x, -1.0, 1.0)[0])
        x = A @ x + B * u
        worst = max(worst, float(x[0] - 1.0))
    return worst


def test_points_per_step_see_the_peak_between_samples():
    # a unit mass at 0.9 moving at 0.5 towards its bound 1, braked by -1 for one move of 1 s: the
    # samples keep the bound, the trajectory peaks at 1.025 at t = 0.5 (RK4 is exact on it)
    sys = NonlinearSystem(lambda x, u: [x[1], u[0]], [(-5, 1), (-5, 5)], [(-1, 1)], setpoint=[0.0, 0.0])
    mpc = NonlinearMPC(sys, horizon=2, step=1.0, stage_weight=1.0, input_weight=1.0,
                       terminal_weight="dare", discretization="rk4")
    x, V = [0.9, 0.5], [[-1.0]]
    assert SafetyAugmentedPolicy(lambda z: [0.0], mpc, tail_steps=0).predicted_excess(x, V) == 0.0
    ten = SafetyAugmentedPolicy(lambda z: [0.0], mpc, tail_steps=0, points_per_step=10)
    assert ten.predicted_excess(x, V) == pytest.approx(0.025, abs=1e-12)
    three = SafetyAugmentedPolicy(lambda z: [0.0], mpc, tail_steps=0, points_per_step=3)
    assert three.predicted_excess(x, V) == pytest.approx(0.5 / 3 - 0.5 / 9 - 0.1, abs=1e-12)


def test_cost_decrease_keeps_the_mpc_plan_where_the_law_costs_more(di):
    # the law u = 0 from (1, 0): inside the bounds, so only the cost check can refuse it; the
    # MPC's plan is optimal over the horizon with the DARE terminal cost (the same objective)
    c = di.controller
    x0 = np.array([1.0, 0.0])
    safe = SafetyAugmentedPolicy(lambda z: [0.0], c, initial="mpc", cost_decrease=True)
    u = safe(x0)
    assert safe.accepted == [False]
    assert u[0] == pytest.approx(c.reset().solve(x0).u0[0], abs=1e-9)
    loose = SafetyAugmentedPolicy(lambda z: [0.0], c, initial="mpc")
    assert loose(x0)[0] == 0.0 and loose.accepted == [True]


def test_a_run_starts_afresh_and_a_pickled_policy_acts_the_same(di):
    K = di.controller.lqr_gain()
    safe = SafetyAugmentedPolicy(bad_law(K), di.controller, tail_steps=20, initial="mpc")
    ev = evaluate_closed_loop(di, safe, [[0.0, 2.0], [0.0, 2.0]], n_steps=15, n_jobs=1)
    np.testing.assert_array_equal(ev.results[0].u, ev.results[1].u)
    copy = pickle.loads(pickle.dumps(safe))
    again = evaluate_closed_loop(di, copy, [[0.0, 2.0]], n_steps=15, n_jobs=1)
    np.testing.assert_array_equal(again.results[0].u, ev.results[0].u)
    # the first plan is a cold solve: what the shared controller solved before does not matter
    # (from (2, 1) the plan's third input is interior, where a warm start differs by about 1e-12)
    safe.reset()([2.0, 1.0])
    first = safe.plan.copy()
    assert safe.accepted == [False]  # the plan is the MPC's, shifted
    di.controller.solve([3.0, -1.0])
    safe.reset()([2.0, 1.0])
    np.testing.assert_array_equal(safe.plan, first)
    # the share of the law's own actions, recomputed from the runs
    acc = safe.accepted_share(ev)
    law = bad_law(K)
    run = ev.results[0]
    own = np.mean([abs(law(x)[0] - u[0]) <= 1e-12 for x, u in zip(run.x[:-1], run.u, strict=True)])
    assert acc == pytest.approx(own) and 0 < acc < 1


def test_size_counts_gain_bounds_model_and_cost(di):
    safe = SafetyAugmentedPolicy(lambda z: [0.0], di.controller)
    # K (1 x 2, both nonzero), |x_i| <= 5 and |u| <= 1 (6 bounds), the model's constant 0.5,
    # N, tail and points per move
    assert safe.size(7) == dict(law=7, gain=2, bounds=6, model=1, setpoint=0, horizon=3, total=19)
    # + Q = I (2), R = 1 (1) and P's upper triangle (3)
    assert SafetyAugmentedPolicy(lambda z: [0.0], di.controller, cost_decrease=True).size()["cost"] == 6


def test_bad_arguments_are_named(di):
    c = di.controller
    law = lambda z: [0.0]  # noqa: E731
    with pytest.raises(TypeError, match="`controller` must be a NonlinearMPC"):
        SafetyAugmentedPolicy(law, di.system)
    with pytest.raises(TypeError, match="`law` must be a callable"):
        SafetyAugmentedPolicy(3.0, c)
    with pytest.raises(ValueError, match="`plan_steps` must be a positive integer or None; got 0"):
        SafetyAugmentedPolicy(law, c, plan_steps=0)
    with pytest.raises(ValueError, match="`tail_steps` must be a nonnegative integer"):
        SafetyAugmentedPolicy(law, c, tail_steps=-1)
    with pytest.raises(ValueError, match="`points_per_step` must be 1 for the discrete-time system"):
        SafetyAugmentedPolicy(law, c, points_per_step=2)
    with pytest.raises(ValueError, match=r"`initial` must be one of \('law', 'mpc'\)"):
        SafetyAugmentedPolicy(law, c, initial="lqr")
    with pytest.raises(ValueError, match="`tolerance` must be a finite nonnegative"):
        SafetyAugmentedPolicy(law, c, tolerance=float("nan"))
    mpc = NonlinearMPC(di.system, horizon=3, previous_input=True, move_weight=0.1)
    with pytest.raises(ValueError, match="previous_input=True"):
        SafetyAugmentedPolicy(law, mpc)


def test_learn_law_ranks_the_augmented_law_beside_the_plain_one(di, tmp_path):
    tree = SymbolicTreeRegressor(max_depth=1, basis="linear", method="greedy", coef_penalty=1e-4,
                                 clip_bounds=[[-1.0, 1.0]])
    law, report = learn_law(di, tree, n_samples=40, n_validation=3, n_evaluation=3, n_jobs=1,
                            select_by="excess", safety_augmentation=[{"initial": "mpc"}, {"tail_steps": 0}],
                            store=tmp_path)
    sa = report.safety_augmentation
    rows = sa["rows"]
    assert [r["options"] for r in rows] == [None, {"initial": "mpc"}, {"tail_steps": 0}]
    rank = excess_rank(None)
    best = min(range(3), key=lambda i: (rank(rows[i]), i))
    assert [r["chosen"] for r in rows] == [i == best for i in range(3)]
    assert sa["chosen"] == (best > 0) == isinstance(law, SafetyAugmentedPolicy)
    assert rows[0]["validation_loss_pct"] == report.validation_loss_pct
    assert report.evaluation == (sa["augmented_evaluation"] if sa["chosen"] else sa["plain_evaluation"])
    assert sa["size"]["law"] == report.parameters
    assert 0 <= rows[1]["accepted_share"] <= 1
    assert [r["eligible"] for r in rows] == [True] + [r["accepted_share"] >= 0.5 for r in rows[1:]]
    with pytest.raises(ValueError, match="`safety_augmentation` must be a dict"):
        learn_law(di, tree, n_samples=40, n_validation=3, n_evaluation=0, n_jobs=1,
                  safety_augmentation=[], store=tmp_path)


class never:
    """A law whose plan is never acceptable (NaN inputs): the augmented law is its fallback alone."""

    def __call__(self, x):
        return [float("nan")]


def test_an_augmented_law_that_is_mostly_its_fallback_is_not_eligible(di):
    # with a law never accepted, the augmented law is the MPC's first plan, then the LQR: its
    # share of the law's own actions is 0, so the plain law is chosen even where it ranks worse
    from sktree_symbolic.mpc import Imitation

    stages = Imitation(di, n_validation=2, n_jobs=1)
    plain = dict(loss=1e9, violating=5, exceeding=5)  # a plain law that ranks last
    best, rows = stages.augment(never(), [{"initial": "mpc"}], plain=plain)
    assert rows[1]["accepted_share"] == 0.0 and not rows[1]["eligible"]
    assert best is not None and not isinstance(best, SafetyAugmentedPolicy) and rows[0]["chosen"]
    best, rows = stages.augment(never(), [{"initial": "mpc"}], plain=plain, min_law_share=0.0)
    assert isinstance(best, SafetyAugmentedPolicy) and rows[1]["chosen"]
    with pytest.raises(ValueError, match=r"`min_law_share` must be in \[0, 1\]"):
        stages.augment(never(), [{}], plain=plain, min_law_share=2)
