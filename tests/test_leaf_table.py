"""The compiled leaf-cost table grows as it fills (solvers/_kernels.py, LeafTable).

It starts small (a fresh process's first fit paid page faults for a table of its full
capacity, docs/first_fit.md) and must hold exactly what a table of its full capacity holds.
"""

import numpy as np
import pytest

from sktree_symbolic.solvers import _kernels

pytestmark = pytest.mark.skipif(not _kernels.AVAILABLE, reason="numba is not installed")


def _masks(n_sets, n_samples=100, seed=0):
    rng = np.random.default_rng(seed)
    masks = rng.random((n_sets, n_samples)) < 0.5
    return np.unique(masks, axis=0)  # distinct sets


def test_a_growing_table_keeps_every_entry_until_its_capacity():
    masks = _masks(6000)
    table = _kernels.LeafTable(100, 2 ** 14)
    assert table.slots == _kernels.TABLE_INITIAL_SLOTS < table.capacity
    for i, mask in enumerate(masks):
        table.put(mask, float(i))
    assert table.slots == 2 ** 14 and table.dropped == 0
    assert [table.get(mask) for mask in masks] == [float(i) for i in range(len(masks))]
    assert table.get(np.zeros(100, dtype=bool)) is None


def test_at_its_capacity_it_clears_as_a_full_size_table_does():
    masks = _masks(6000, seed=1)
    table = _kernels.LeafTable(100, 2 ** 13)  # 4096 entries at most before a clear
    for i, mask in enumerate(masks):
        table.put(mask, float(i))
    assert table.slots == 2 ** 13
    assert table.dropped == 4096
    kept = len(masks) - 4096
    assert [table.get(mask) for mask in masks[-kept:]] == [float(i) for i in range(4096, len(masks))]
    assert table.get(masks[0]) is None


def test_reserve_makes_room_for_a_sweeps_entries_before_it_runs():
    table = _kernels.LeafTable(100, 2 ** 16)
    masks = _masks(3000, seed=2)
    for i, mask in enumerate(masks[:1000]):
        table.put(mask, float(i))
    table.reserve(2500)  # a compiled sweep's worst case: it cannot grow the table itself
    assert table.slots >= 2 * 3500
    slots = table.slots
    keys, values, used, state, buf = table.arrays
    for i, mask in enumerate(masks[1000:3000], start=1000):  # what the compiled code does
        _kernels.table_put_mask(keys, values, used, state, buf, mask, float(i))
    assert table.slots == slots and table.dropped == 0
    assert [table.get(mask) for mask in masks[:3000]] == [float(i) for i in range(3000)]


def test_the_subproblem_table_keeps_whole_entries_as_it_grows_and_clears():
    # _kernels.SubproblemTable (Search.memo1): the same growth and clearing, four numbers an entry.
    masks = _masks(6000, seed=3)
    table = _kernels.SubproblemTable(100, 2 ** 13)
    entry = lambda i: [float(i), np.nan if i % 3 else float(i), float(i % 2) - 1.0, 0.5 * i]  # noqa: E731
    for i, mask in enumerate(masks[:4000]):
        table.put(mask, entry(i))
    assert table.slots == 2 ** 13 and table.dropped == 0
    for i in (0, 1, 2, 3999):
        np.testing.assert_array_equal(table.get(masks[i]), entry(i))
    stored = dict((m.tobytes(), v) for m, v in table.entries())
    assert len(stored) == 4000
    np.testing.assert_array_equal(stored[masks[7].tobytes()], entry(7))
    for i, mask in enumerate(masks[4000:4200], start=4000):  # past half of the capacity: cleared
        table.put(mask, entry(i))
    assert table.dropped == 4096 and table.get(masks[0]) is None
    np.testing.assert_array_equal(table.get(masks[4199]), entry(4199))
