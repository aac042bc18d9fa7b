"""The routing rule and the threshold between two training values."""

import numpy as np
import pytest

from sktree_symbolic._tree import goes_right, split_threshold


def test_threshold_is_the_midpoint_and_separates():
    lo, hi = np.array([0.2, 1.0]), np.array([0.4, 3.0])
    thr = split_threshold(lo, hi)
    np.testing.assert_allclose(thr, [0.3, 2.0])
    assert not goes_right(lo, thr).any() and goes_right(hi, thr).all()


def test_threshold_of_adjacent_floats_still_separates():
    lo = np.float64(1.0)
    hi = np.nextafter(lo, 2.0)
    assert 0.5 * (lo + hi) == lo  # the plain midpoint would send lo right
    thr = split_threshold(lo, hi)
    assert not goes_right(lo, thr) and goes_right(hi, thr)


# ------------------------------------------------------------------ the one walker
def _fitted():
    from _export_models import two_feature_tree

    model, X, _ = two_feature_tree()
    return model.tree_, X


def test_leaf_paths_select_exactly_the_leaf_apply_gives():
    from _export_models import random_states

    from sktree_symbolic._tree import leaf_paths

    tree, X = _fitted()
    paths = leaf_paths(tree)
    assert [leaf for leaf, _ in paths] == [int(n) for n in np.flatnonzero(tree.is_leaf)]
    states = np.vstack([random_states(X, 300, seed=4, widen=0.3),
                        # states exactly on every threshold, in the split's feature
                        *[np.column_stack([np.full(5, t) if f == 0 else X[:5, 0],
                                           np.full(5, t) if f == 1 else X[:5, 1]])
                          for f, t in zip(tree.feature[~tree.is_leaf], tree.threshold[~tree.is_leaf],
                                          strict=True)]])
    leaves = tree.apply(states)
    for x, leaf in zip(states, leaves, strict=True):
        hits = [lf for lf, path in paths if all(c.holds(x) for c in path)]
        assert hits == [leaf]


def test_walk_folds_bottom_up_with_paths():
    from sktree_symbolic._tree import Condition, walk

    tree, _ = _fitted()
    depth = walk(tree, lambda node, path: len(path), lambda c, left, right, path: max(left, right))
    assert depth == tree.max_depth
    root = walk(tree, lambda node, path: None, lambda c, left, right, path: c if not path else None)
    assert root == Condition(0, int(tree.feature[0]), float(tree.threshold[0]), True)
    assert root.terms() == ((root.feature, 1.0),) and not root.flipped().right
    x = np.zeros(2)
    x[root.feature] = root.threshold  # on the threshold: right (the routing rule)
    assert root.holds(x) and not root.flipped().holds(x)


def test_leaf_boxes_tile_the_box_and_follow_the_reference():
    from sktree_symbolic._tree import leaf_boxes, route

    tree, X = _fitted()
    limits = {0: (-1.0, 1.0), 1: (-1.0, 1.0)}
    boxes = leaf_boxes(tree, limits)
    area = sum((b[0][1] - b[0][0]) * (b[1][1] - b[1][0]) for _, b in boxes)
    assert area == pytest.approx(4.0, rel=1e-12)
    rng = np.random.default_rng(5)
    lists = tree.routing_lists()
    for leaf, box in boxes:
        pts = np.column_stack([rng.uniform(*box[0], 20), rng.uniform(*box[1], 20)])
        assert (tree.apply(pts) == leaf).all()
        assert all(route(lists, p.tolist()) == leaf for p in pts)
    # one feature cut, the other held at a reference value
    ref = np.array([0.0, 0.7])
    one = leaf_boxes(tree, {0: (-1.0, 1.0)}, reference=ref)
    for leaf, box in one:
        pts = np.column_stack([np.linspace(*box[0], 7)[:-1], np.full(6, ref[1])])
        assert (tree.apply(pts) == leaf).all()
    assert sum(b[0][1] - b[0][0] for _, b in one) == pytest.approx(2.0)
    with pytest.raises(ValueError, match="pass reference= with a value for every feature"):
        leaf_boxes(tree, {0: (-1.0, 1.0)})


def test_the_written_operators_are_the_routing_rule():
    import operator

    from sktree_symbolic._tree import LEFT_OPERATOR, RIGHT_OPERATOR

    ops = {">=": operator.ge, ">": operator.gt, "<": operator.lt, "<=": operator.le}
    values = np.array([-1.0, 0.0, np.nextafter(0.0, 1.0), 0.5, 1.0, -np.inf, np.inf])
    for x in values:
        for t in values:
            assert ops[RIGHT_OPERATOR](x, t) == goes_right(x, t)
            assert ops[LEFT_OPERATOR](x, t) == (not goes_right(x, t))


def test_leaf_boxes_leave_out_the_leaves_outside_the_limits():
    from sktree_symbolic._tree import leaf_boxes

    tree, _ = _fitted()
    root_t = float(tree.threshold[0])
    f = int(tree.feature[0])
    other = 1 - f
    # the whole box right of the root's threshold: no left-subtree leaf remains
    limits = {f: (root_t + 0.01, 1.0), other: (-1.0, 1.0)}
    boxes = leaf_boxes(tree, limits)
    grid = np.stack(np.meshgrid(np.linspace(*limits[0], 41), np.linspace(*limits[1], 41)), -1).reshape(-1, 2)
    assert {leaf for leaf, _ in boxes} == set(tree.apply(grid).tolist())
    assert all(b[f][0] >= root_t for _, b in boxes)
