"""Greedy's rules for dear nodes (solvers/greedy.py): the leaf certificate, the smaller first
round, and the wide LPs solved on models of their own rows (also in the polish).

The size thresholds are lowered (``SCREEN_MIN_SAMPLES``, ``CERTIFY_MIN_PRICE``,
``DEAR_ROUND_PRICE``, ``IPM_MIN_WORK``) so that small problems take the paths that 10^4 samples of 20 features
take with the defaults.
"""

import numpy as np
import pytest
from brute_force import tree_problem

from sktree_symbolic import _leaf
from sktree_symbolic._polish import polish
from sktree_symbolic._tree import Leaf, Split, leaves_of
from sktree_symbolic.solvers import greedy
from sktree_symbolic.solvers._search import LeafCache, Search, improves


def _exact_data():
    rng = np.random.default_rng(0)
    X = rng.uniform(-1, 1, (80, 3))
    return X, np.where(X[:, 0] > 0.2, 1.0 + 2.0 * X[:, 1], -X[:, 2])


def _exact_problem(**settings):
    """Noise-free: two linear regimes split at x0 = 0.2, each fitted exactly by one leaf."""
    X, y = _exact_data()
    return tree_problem(X, y, max_depth=2, split_penalty=0.0, coef_penalty=1e-4, coef_bound=100.0,
                        max_thresholds=None, screen_splits=4, **settings)


def _noisy_data():
    rng = np.random.default_rng(1)
    X = rng.uniform(-1, 1, (200, 3))
    return X, np.where(X[:, 0] > 0.0, X[:, 1], -X[:, 2]) + 0.1 * rng.standard_normal(200)


def _noisy_problem(split_penalty):
    X, y = _noisy_data()
    return tree_problem(X, y, max_depth=1, split_penalty=split_penalty, coef_penalty=1e-4,
                        coef_bound=100.0, max_thresholds=16, screen_splits=4)


def _solve(monkeypatch, certify):
    monkeypatch.setattr(greedy, "SCREEN_MIN_SAMPLES", 0)  # every node is screened ...
    monkeypatch.setattr(greedy, "CERTIFY_MIN_PRICE", 0.0)  # ... and certified
    monkeypatch.setattr(greedy, "CERTIFY_SAMPLES", certify)
    return greedy.solve(_exact_problem())


def _shape(node):
    if isinstance(node, Leaf):
        return sorted(node.samples.tolist())
    return (node.feature, node.threshold, _shape(node.left), _shape(node.right))


def test_a_node_whose_leaf_fits_exactly_stays_a_leaf_with_few_lps(monkeypatch):
    root, report = _solve(monkeypatch, 16)
    plain_root, plain_report = _solve(monkeypatch, None)
    # The root splits at x0 = 0.2; both children fit their samples and stay leaves.
    X, _ = _exact_data()
    assert isinstance(root, Split) and root.feature == 0
    assert np.array_equal(np.sort(root.right.samples), np.flatnonzero(X[:, 0] > 0.2))
    assert all(isinstance(child, Leaf) for child in (root.left, root.right))
    assert _shape(root) == _shape(plain_root)
    assert report.objective == pytest.approx(plain_report.objective, rel=1e-9)
    # Without the certificate each child scores every candidate by its two leaf LPs
    # (2 x 3 features x about 35 thresholds each); with it, a few subset LPs per feature.
    assert plain_report.stats["leaf_solves"] > 300
    assert report.stats["leaf_solves"] < 0.2 * plain_report.stats["leaf_solves"]


def test_the_certificate_proves_every_candidate_of_an_exact_leaf(monkeypatch):
    problem = _exact_problem()
    search = Search(problem.X, problem.leaf_problem(), 0.0)
    mask = _exact_data()[0][:, 0] > 0.2  # one regime (the problem keeps the samples' order)
    found = greedy._node_candidates(search, mask)
    leaf = search.leaf_cost(mask)
    n_before = search.leaves.n_solves
    proven = greedy._leaf_certificate(search, mask, leaf, found, search.leaves, None)
    assert proven is not None and all(done.all() for done in proven.values())
    n_cert = search.leaves.n_solves - n_before
    assert n_cert <= 8 * len(found) < 2 * sum(item[2].size for item in found)


@pytest.mark.parametrize("share", [0.5, 0.9, 0.97])
def test_proven_candidates_cannot_improve_on_the_leaf(monkeypatch, share):
    """The bound is sound: every proven candidate's true cost (both children's LPs) does not
    improve on the leaf, on noisy data where some candidates do."""
    monkeypatch.setattr(greedy, "CERTIFY_PROMISE", 0.0)  # never give up
    probe = _noisy_problem(0.0)
    search = Search(probe.X, probe.leaf_problem(), 0.0, max_thresholds=16)
    mask = np.ones(probe.n_samples, dtype=bool)
    leaf = search.leaf_cost(mask)
    lam = share * leaf  # a split penalty that some candidates pay for and others do not
    search = Search(probe.X, probe.leaf_problem(), lam, max_thresholds=16)
    found = greedy._node_candidates(search, mask)
    proven = greedy._leaf_certificate(search, mask, leaf, found, search.leaves, None)
    n_proven = n_improving = 0
    for feature, rows, _, n_left, js in found:
        for j in js:
            left = search.mask(rows[: n_left[j]])
            total = lam + search.leaf_cost(left) + search.leaf_cost(mask & ~left)
            if proven[feature][j]:
                n_proven += 1
                assert not improves(total, leaf)
            n_improving += improves(total, leaf)
    assert n_proven > 0
    if share == 0.5:
        assert n_improving > 0  # the data hold splits that pay: those stay unproven


def test_dear_nodes_score_a_smaller_first_round_and_the_rounds_still_cover_every_candidate(monkeypatch):
    assert greedy._first_round(16, greedy.DEAR_ROUND_PRICE) == 16
    assert greedy._first_round(16, 2 * greedy.DEAR_ROUND_PRICE) == 4
    assert greedy._first_round(4, 2 * greedy.DEAR_ROUND_PRICE) == 2
    monkeypatch.setattr(greedy, "SCREEN_MIN_SAMPLES", 0)
    problem = _noisy_problem(0.0)
    search = Search(problem.X, problem.leaf_problem(), 0.0, max_thresholds=16)
    mask = np.ones(problem.n_samples, dtype=bool)

    def sizes():
        rounds = greedy._candidates(search, mask, 4)
        every = {(f, int(j)) for found in rounds for f, *_, js in found for j in js}
        assert len(every) == sum(len(js) for found in rounds for *_, js in found)  # no repeats
        assert every == {(f, j) for f, _, thr, _, _ in greedy._node_candidates(search, mask)
                         for j in range(thr.size)}
        return [sum(len(js) for *_, js in found) for found in rounds]

    assert sizes()[:3] == [4, 8, 16]
    monkeypatch.setattr(greedy, "DEAR_ROUND_PRICE", 0.0)
    assert sizes()[:3] == [2, 4, 8]


def test_wide_lps_far_from_the_last_set_are_solved_on_models_of_their_own_rows(monkeypatch):
    problem = _noisy_problem(0.0)
    lp = _leaf.LeafProblem(*problem.leaf_problem()._args, engine="highs")
    monkeypatch.setattr(_leaf, "IPM_MIN_WORK", 0.0)  # every model is "wide"
    held = []
    build = _leaf.LeafProblem.__init__

    def recording(self, *args, rows=None, **kwargs):
        held.append(None if rows is None else len(rows))
        build(self, *args, rows=rows, **kwargs)

    monkeypatch.setattr(_leaf.LeafProblem, "__init__", recording)
    X, _ = _noisy_data()
    mask = X[:, 0] >= 0
    leaves = LeafCache(lp)
    cost = greedy._cold_cost(leaves, mask, None)
    assert held == [int(mask.sum())] and leaves.n_solves == 1
    assert leaves.cost(mask) == cost and leaves.n_hits == 1  # in the shared table
    reference = _leaf.LeafProblem(*lp._args, engine="highs").solve(np.flatnonzero(mask))[0]
    assert cost == pytest.approx(reference, rel=1e-9)
    # The polish does the same for each leaf of a tree, with the same costs.
    root = Split(feature=0, threshold=0.0, samples=np.arange(problem.n_samples),
                 left=Leaf(samples=np.flatnonzero(~mask)), right=Leaf(samples=np.flatnonzero(mask)))
    held.clear()
    _, total = polish(root, lp, problem.scaling, X, np.full(X.shape[0], 1.0 / X.shape[0]), 1)
    assert held == [int((~mask).sum()), int(mask.sum())]
    expected = sum(_leaf.LeafProblem(*lp._args, engine="highs").solve(leaf.samples)[0]
                   for leaf in leaves_of(root))
    assert total == pytest.approx(expected, rel=1e-9)
