"""The routing rule and the threshold between two training values."""

import numpy as np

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
