"""plot_tree and plot_partition (Agg backend; assertions on artists and texts)."""

from __future__ import annotations

import numpy as np
import pytest

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from _export_models import ALL, step_tree, two_feature_tree, two_output_tree  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402
from sklearn.preprocessing import SplineTransformer  # noqa: E402

from sktree_symbolic import SymbolicTreeRegressor  # noqa: E402
from sktree_symbolic.plotting import plot_partition, plot_tree  # noqa: E402


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def _texts(ax, prefix):
    return {t.get_gid(): t.get_text() for t in ax.texts if (t.get_gid() or "").startswith(prefix)}


def test_plot_tree_step():
    model, *_ = step_tree()
    ax = plot_tree(model, precision=3)
    assert _texts(ax, "split") == {"split-0": "$x_{0} < 1$"}
    assert _texts(ax, "leaf") == {"leaf-1": "$y = 2 x_{0}$\nsamples: 6",
                                  "leaf-2": "$y = 3$\nsamples: 6"}
    assert sorted(t.get_text() for t in ax.texts if t.get_gid() is None) == ["no", "yes"]
    assert len(ax.lines) == 2  # the two edges
    ax.figure.canvas.draw()  # mathtext must parse


@pytest.mark.parametrize("name", list(ALL))
def test_plot_tree_draws_every_node(name):
    model, *_ = ALL[name]()
    ax = plot_tree(model)
    tree = model.tree_
    assert len(_texts(ax, "leaf")) == tree.n_leaves
    assert len(_texts(ax, "split")) == tree.node_count - tree.n_leaves
    assert len(ax.lines) == tree.node_count - 1
    ax.figure.canvas.draw()


def test_plot_tree_wraps_and_plain_text():
    model, *_ = two_feature_tree()
    ax = plot_tree(model, precision=3, terms_per_line=2)
    leaf = _texts(ax, "leaf")["leaf-1"]
    lines = leaf.split("\n")
    assert lines[0].startswith("$y = ") and lines[-1] == "samples: 6"
    assert len(lines) == 1 + 3  # 6 terms in lines of 2, and the sample count
    ax.figure.canvas.draw()
    plain = plot_tree(model, precision=3, latex=False)
    assert _texts(plain, "split")["split-0"] == "x0 < 0.15"
    assert _texts(plain, "leaf")["leaf-3"] == "y = 1 + x1**2\nsamples: 9"


def test_plot_tree_two_outputs_and_any_basis():
    model, *_ = two_output_tree()
    ax = plot_tree(model, precision=3)
    assert _texts(ax, "leaf")["leaf-1"] == "$y_{0} = x_{1}$\n$y_{1} = 2$\nsamples: 12"
    X = np.linspace(0, 1, 15).reshape(-1, 1)
    spline = SymbolicTreeRegressor(max_depth=0, basis=SplineTransformer(n_knots=3, degree=1)).fit(
        X, np.sin(3 * X[:, 0]))
    text = _texts(plot_tree(spline), "leaf")["leaf-0"]
    assert text.startswith("y = ") and "x0_sp_" in text  # falls back to the basis's names


def test_plot_tree_uses_given_axes_and_checks_arguments():
    model, *_ = step_tree()
    fig, ax = plt.subplots()
    assert plot_tree(model, ax=ax) is ax
    with pytest.raises(ValueError, match="terms_per_line must be a positive int"):
        plot_tree(model, terms_per_line=0)


def test_plot_partition_one_feature():
    model, X, y = step_tree()
    ax = plot_partition(model, X, y)
    assert sorted(t.get_text() for t in ax.texts) == ["leaf 1", "leaf 2"]
    curves = [line for line in ax.lines if line.get_label().startswith("leaf")]
    assert len(curves) == 2
    for line in curves:  # each curve is the prediction on its own interval
        xs, ys = line.get_data()
        assert np.allclose(ys, model.predict(xs.reshape(-1, 1)), atol=1e-12)
    thresholds = [line for line in ax.lines if line.get_linestyle() == "--"]
    assert len(thresholds) == 1 and thresholds[0].get_xdata()[0] == pytest.approx(1.0)
    assert len(ax.collections) >= 1  # the data points
    assert ax.get_xlim() == (0.0, 2.0)


def test_plot_partition_two_features():
    model, X, y = two_feature_tree()
    ax = plot_partition(model, X, y, resolution=40)
    rects = [p for p in ax.patches if isinstance(p, Rectangle) and (p.get_gid() or "").startswith("leaf")]
    assert sorted(r.get_gid() for r in rects) == ["leaf-1", "leaf-3", "leaf-4"]
    # the rectangles tile the data's box
    area = sum(r.get_width() * r.get_height() for r in rects)
    box = np.prod(X.max(axis=0) - X.min(axis=0))
    assert area == pytest.approx(box)
    assert sorted(t.get_text() for t in ax.texts) == ["leaf 1", "leaf 3", "leaf 4"]
    mesh = ax.collections[0]
    assert mesh.get_array().size == 40 * 40


def test_plot_partition_one_of_two_features_and_outputs():
    model, X, Y = two_output_tree()
    ax = plot_partition(model, X, Y, features=[1], output=1)
    # x0 is held at its median (< 0.3 here), so only the left leaf is crossed
    assert [t.get_text() for t in ax.texts] == ["leaf 1"]
    assert ax.get_ylabel() == "y1"
    with pytest.raises(ValueError, match=r"output must be an int in \[0, 1\]"):
        plot_partition(model, X, Y, output=2)
    with pytest.raises(ValueError, match="is neither a feature name nor an index"):
        plot_partition(model, X, features=[5])
    with pytest.raises(ValueError, match="must name one or two distinct features"):
        plot_partition(model, X, features=[0, 0])
    with pytest.raises(ValueError, match=r"X must have shape \(n_samples, 2\)"):
        plot_partition(model, X[:, :1])
