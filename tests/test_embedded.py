"""Cross-compiled laws in QEMU: flash, stack, instruction counts, bit-for-bit equal to the host build."""

from __future__ import annotations

import numpy as np
import pytest
from _export_models import needs_cc, step_tree, two_feature_tree, two_output_tree

from sktree_symbolic.embedded import APT_PACKAGES, TARGETS, leaf_states, measure, missing_tools
from sktree_symbolic.embedded._build import build_object, target
from sktree_symbolic.embedded._qemu import run_law
from sktree_symbolic.export import to_c

_MISSING = missing_tools()
needs_arm = pytest.mark.skipif(
    bool(_MISSING),
    reason=f"{', '.join(_MISSING)} not installed (apt-get install -y {' '.join(APT_PACKAGES)})",
)


def _box(X):
    return np.column_stack([X.min(axis=0), X.max(axis=0)])


@needs_cc
@needs_arm
@pytest.mark.parametrize(("target_name", "dtype", "name", "layout"), [
    ("cortex-m4", "float", "two_feature", "unrolled"),  # a*b + c: fused on the M4 unless contraction is off
    ("cortex-m4", "float", "two_output", "table"),
    ("cortex-m3", "float", "two_feature", "unrolled"),
    ("cortex-m0plus", "q15", "two_feature", "unrolled"),
    ("cortex-m0plus", "q15", "two_feature", "table"),
    ("cortex-m0plus", "q31", "two_output", "unrolled"),
    ("cortex-m4", "q15", "two_output", "unrolled"),
])
def test_law_runs_in_qemu_bit_for_bit(target_name, dtype, name, layout):
    model, X, _ = {"two_feature": two_feature_tree, "two_output": two_output_tree}[name]()
    r = measure(model, target_name, dtype, _box(X), n_states=150, seed=3, layout=layout)
    assert r.layout == layout
    assert r.board == TARGETS[target_name].board
    assert r.bit_exact_vs_host and r.n_differ_from_host == 0 and r.batch_mismatches == 0
    assert r.n_states == 150 + model.tree_.n_leaves
    assert 0 < r.flash < 512 and r.bss == 0 and r.data == 0
    assert r.stack_qemu >= r.stack - 8 and r.stack_qemu <= 128
    assert r.worst_instructions >= r.mean_instructions > 5
    if dtype == "float":
        np.testing.assert_array_less(r.max_abs_error, 1e-6 * (1 + np.abs(r.output_span)))
        soft = target_name != "cortex-m4"
        assert any(c.startswith("__aeabi_f") for c in r.library_calls) == soft
    else:
        assert np.all(np.array(r.max_abs_error) <= np.array(r.bound))
        # integer only: no float or double helper, no division
        assert not [c for c in r.library_calls if c.startswith(("__aeabi_f", "__aeabi_d")) or "div" in c]


@needs_cc
@needs_arm
def test_instruction_counts_are_per_call_and_per_leaf(tmp_path):
    # Integer code has no data-dependent timing: every state of a leaf costs the same
    # number of instructions, and the leaves of a deeper path cost more.
    model, X, _ = two_feature_tree()
    box = _box(X)
    code = to_c(model, dtype="q15", box=box)
    law = code.fixed
    rng = np.random.default_rng(0)
    S = np.vstack([leaf_states(model, box), rng.uniform(box[:, 0], box[:, 1], (60, 2))])
    Q = law.quantize(S)
    tgt = target("cortex-m3")
    obj = build_object(code, tgt, str(tmp_path))
    run = run_law(code, obj.path, tgt, Q.astype(np.int16), str(tmp_path))
    assert run.instructions.shape == (len(S),)
    np.testing.assert_array_equal(run.Y.astype(np.int64), law.evaluate(Q))
    leaves = law.route(Q)
    for leaf in np.unique(leaves):
        assert len(set(run.instructions[leaves == leaf])) == 1
    assert len(set(run.instructions)) > 1


def test_measure_without_toolchain_says_what_to_install(monkeypatch):
    monkeypatch.setenv("PATH", "/nonexistent")
    model, X, _ = step_tree()
    with pytest.raises(ValueError, match="target must be one of"):
        measure(model, "cortex-a53", "float", _box(X))
    with pytest.raises(RuntimeError, match="apt-get install -y gcc-arm-none-eabi libnewlib-arm-none-eabi"):
        measure(model, "cortex-m4", "float", _box(X))


@needs_cc
@needs_arm
def test_command_line(tmp_path, capsys):
    import json
    import pickle

    from sktree_symbolic.embedded.__main__ import main

    model, X, _ = two_feature_tree()
    path = tmp_path / "law.pkl"
    path.write_bytes(pickle.dumps(model))
    box = json.dumps(_box(X).tolist())
    assert main([str(path), "--target", "cortex-m0plus", "--dtype", "q15", "--box", box,
                 "--n-states", "40"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["target"] == "cortex-m0plus" and report["bit_exact_vs_host"] is True
    assert main([str(path), "--target", "cortex-m4", "--dtype", "q15", "--box", "[[0, 1]]"]) == 2
    assert "box must be finite" in capsys.readouterr().err


def _van_de_vusse_sized():
    """6 inputs, 2 outputs, 16 leaves (depth 4), 7 linear terms per leaf and output: 224 coefficients."""
    from sktree_symbolic import SymbolicTreeRegressor
    from sktree_symbolic._tree import Leaf, Split, SymbolicTree

    rng = np.random.default_rng(26)
    box = np.array([[0.3, 1.3], [0.3, 0.9], [110, 140], [100, 140], [5, 100], [-8500, 0]], dtype=float)
    X = rng.uniform(box[:, 0], box[:, 1], (50, 6))
    model = SymbolicTreeRegressor(max_depth=0, basis="linear", clip_bounds=[[5, 100], [-8500, 0]]).fit(
        X, rng.normal(size=(50, 2)))

    def grow(depth, lo, hi):
        if depth == 0:
            return Leaf(samples=np.zeros(0, dtype=int), coef=rng.normal(size=(2, 7)) * [[50], [4000]])
        f = int(rng.integers(6))
        t = float(rng.uniform(lo[f] + 0.3 * (hi[f] - lo[f]), hi[f] - 0.3 * (hi[f] - lo[f])))
        left_hi, right_lo = hi.copy(), lo.copy()
        left_hi[f], right_lo[f] = t, t
        return Split(f, t, left=grow(depth - 1, lo, left_hi), right=grow(depth - 1, right_lo, hi))

    model.tree_ = SymbolicTree(grow(4, box[:, 0].copy(), box[:, 1].copy()), 2, 7, 6)
    return model, box


@needs_cc
@needs_arm
def test_van_de_vusse_sized_law_fits_the_goals_with_the_table_layout():
    # the goal on a Cortex-M4F: flash <= 2 kB, stack <= 64 B, worst path <= 400 instructions
    model, box = _van_de_vusse_sized()
    assert model.tree_.n_leaves == 16 and np.count_nonzero(model.tree_.coef3[model.tree_.is_leaf]) == 224
    table = measure(model, "cortex-m4", "float", box, n_states=100, layout="table")
    assert table.bit_exact_vs_host and table.batch_mismatches == 0
    assert table.flash <= 2048 and table.stack <= 64 and table.stack_qemu <= 64
    assert table.worst_instructions <= 400
    unrolled = measure(model, "cortex-m4", "float", box, n_states=20)
    assert unrolled.flash > 2048 > table.flash
