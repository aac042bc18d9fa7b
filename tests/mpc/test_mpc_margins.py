"""learn_law's margin search: the label tightening per group of states chosen by validation
closed loops, checked against the same figures computed from scratch."""

import numpy as np
import pytest

pytest.importorskip("casadi")

from sklearn.model_selection import train_test_split  # noqa: E402
from sklearn.neighbors import KNeighborsRegressor  # noqa: E402

from sktree_symbolic.mpc import (  # noqa: E402
    Imitation,
    NonlinearMPC,
    Seeds,
    as_case,
    closed_loop_loss,
    double_integrator,
    evaluate_closed_loop,
    learn_law,
)

N, NV = 120, 6
GRID = {"x": ([0], [0.0, 1.0, 2.5]), "v": ([1], [0.0, 2.5])}
START = [4.0, 0.0]  # a margin too wide: the search must come back from it


def knn():
    # unlike a clipped affine tree it cannot copy the MPC's clip(K x), so the margins' closed
    # loops differ; unlike a regression tree its law moves little with labels that move little
    return KNeighborsRegressor(5)


@pytest.fixture(scope="module")
def soft_case():
    # soft state bounds: every tightened MPC labels every state
    di = double_integrator()
    mpc = NonlinearMPC(di.system, horizon=6, input_weight=1.0, terminal_weight="dare", soft_penalty=1e4)
    return as_case(mpc, n_steps=20, settle_band=[0.01, 0.01])


@pytest.fixture(scope="module")
def searched(soft_case):
    return learn_law(soft_case, knn(), n_samples=N, state_margin=START, margin_search=GRID,
                     select_by="excess", n_validation=NV, n_evaluation=2, n_jobs=1)


def figures_from_scratch(case, margin):
    """(mean loss %, runs beyond the MPC's excess) of k-NN fitted on the labels of the MPC
    tightened by ``margin``, from the validation start states, from scratch but for the labels
    (the store's, as the pipeline's: IPOPT's tolerance would move them)."""
    stages = Imitation(case, n_jobs=1, n_validation=NV)
    base = stages.hypercube(N)
    mpc = case.controller
    U = stages.relabel(base.X, mpc.tightened(margin)) if np.any(margin) else base.U
    X_tr, _, U_tr, _ = train_test_split(base.X, U, test_size=0.2, random_state=Seeds().split)
    model = knn().fit(X_tr, U_tr[:, 0])
    V0 = stages.validation_states()
    ref = evaluate_closed_loop(case, mpc, V0)
    ev = evaluate_closed_loop(case, model, V0)
    loss = 100 * np.mean(closed_loop_loss(ev, ref))
    return loss, int(np.sum(ev.max_violation > 1.01 * ref.max_violation + 1e-3))


@pytest.mark.slow  # about 40 s of CPU: five fits and their validation closed loops, twice
def test_margin_search_chooses_the_margin_with_the_best_validation_closed_loops(soft_case, searched):
    _, report = searched
    rows = report.margin_search
    # start (4, 0), then x in {0, 1, 2.5}, then v in {2.5} at the chosen x (v = 0 is scored)
    assert [r["group"] for r in rows] == ["start", "x", "x", "x", "v"]
    scratch = {}
    for r in rows:
        loss, exceeding = figures_from_scratch(soft_case, r["state_margin"])
        scratch[tuple(r["state_margin"])] = (exceeding, round(loss, 6))
        assert r["validation_loss_pct"] == pytest.approx(loss, rel=1e-6, abs=1e-9)
        assert r["validation_exceeding_runs"] == exceeding
    # the coordinate search by hand: per group, the best (exceeding, loss), ties to the current
    current = tuple(START)
    for k, (_, values) in enumerate(GRID.values()):
        best = current
        for v in values:
            m = list(current)
            m[k] = v
            if scratch[tuple(m)] < scratch[best]:
                best = tuple(m)
        current = best
    chosen = [r for r in rows if r["chosen"]]
    assert len(chosen) == 1 and tuple(chosen[0]["state_margin"]) == current
    assert report.labels["state_margin"] == (None if not any(current) else list(current))
    # the law is fitted on the chosen labels: its validation loss is the chosen row's
    assert report.validation_loss_pct == pytest.approx(chosen[0]["validation_loss_pct"], rel=1e-9)
    # the search made a difference on this case (else the test would not see a wrong choice): the
    # labels of the MPC tightened by 4 on x cost 16.5 % loss, the case's MPC's 14.7 %
    assert current == (0.0, 0.0) and scratch[current] < scratch[tuple(START)]


def test_margin_search_rejects_a_malformed_grid(soft_case):
    with pytest.raises(ValueError, match=r"`margin_search\['x'\]` names states \[5\]; the case has states "
                                         r"0..1"):
        learn_law(soft_case, knn(), n_samples=10, margin_search={"x": ([5], [0.1])}, n_evaluation=0)
    with pytest.raises(ValueError, match=r"margins must be finite and nonnegative; got \[-0.1\]"):
        learn_law(soft_case, knn(), n_samples=10, margin_search={"x": ([0], [-0.1])}, n_evaluation=0)
    with pytest.raises(ValueError, match="`select_by` must be 'violations' or 'excess'; got 'loss'"):
        learn_law(soft_case, knn(), n_samples=10, select_by="loss", n_evaluation=0)


@pytest.mark.slow  # shares the margin search's fixture
def test_final_validation_gives_rates_with_clopper_pearson_bounds(searched):
    from sktree_symbolic.mpc import clopper_pearson_upper

    _, report = searched
    for figures in (report.evaluation, report.mpc_evaluation):
        for key in ("exceeding", "not_converged", "failing"):
            r = figures[key]
            assert r["n"] == 2 and r["rate"] == r["count"] / 2
            assert r["upper"] == pytest.approx(clopper_pearson_upper(r["count"], 2, 0.95))
    assert report.mpc_evaluation["exceeding"]["count"] == 0  # the MPC is not beyond its own excess


def test_excess_rank_puts_the_loss_cap_first_and_the_loss_first_above_it():
    from sktree_symbolic.mpc import excess_rank

    def row(loss, beyond):
        return dict(validation_loss_pct=loss, validation_exceeding_runs=beyond)

    rank = excess_rank(1.0)
    # within the cap: fewer runs beyond the MPC's excess first
    assert rank(row(0.9, 2)) < rank(row(0.1, 3))
    # within the cap before above it, whatever the excess
    assert rank(row(0.9, 9)) < rank(row(1.5, 0))
    # above the cap: the lower loss first (the quadcopter's 6.9 % law before its 3,806 % one)
    assert rank(row(6.9, 13)) < rank(row(3806.0, 10))
    # no cap: excess first
    assert excess_rank(None)(row(3806.0, 10)) < excess_rank(None)(row(6.9, 13))
