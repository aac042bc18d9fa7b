"""Smoke test of benchmarks/reproduce_paper.py --quick."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("casadi")
pytest.importorskip("lineartree")
pytest.importorskip("gplearn")
pytest.importorskip("matplotlib")

pytestmark = pytest.mark.slow  # the paper's quick run: a subprocess of about 15 s

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "reproduce_paper.py"
MODELS = {"symbolic_tree", "sparse_regression", "cart", "linear_tree", "gplearn"}


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    subprocess.run([sys.executable, str(SCRIPT), "--quick", "--out", str(out)], check=True,
                   capture_output=True, text=True, timeout=300)
    return out


def test_files(quick_run):
    for name in ("results.json", "results.md", "table1.md", "fig2_tree.png", "fig3_prediction.png",
                 "fig4_abs_error.png", "fig5_closed_loop.png"):
        assert (quick_run / name).stat().st_size > 0, name


def test_json_keys_and_values(quick_run):
    res = json.loads((quick_run / "results.json").read_text())
    assert {"setting", "penalties", "method", "data", "models", "closed_loop", "goals", "paper",
            "mae_ratio_to_symbolic_tree", "table1", "machine", "date"} <= set(res)
    assert res["quick"] is True and res["setting"] == "paper-reproduction"
    assert res["penalties"] == {"split_penalty": 2e-4, "coef_penalty": 2e-4}
    assert set(res["models"]) == MODELS
    assert set(res["closed_loop"]) == MODELS | {"mpc"}
    assert res["data"]["n_train"] == 12 and res["data"]["n_test"] == 30
    for name, m in res["models"].items():
        assert np.isfinite(m["test_mae"]) and m["test_mae"] >= 0, name
    st = res["models"]["symbolic_tree"]
    for key in ("objective", "objective_bound", "mip_gap", "solve_time_s", "n_variables",
                "n_constraints", "n_binary", "thresholds"):
        assert key in st
    assert st["is_optimal"] and st["objective_bound"] <= st["objective"] + 1e-9
    assert len(st["thresholds"]) <= 3
    # the symbolic tree fits its own training data better than CART and the sparse regression
    assert st["train_mae"] < res["models"]["cart"]["train_mae"]
    assert st["train_mae"] < res["models"]["sparse_regression"]["train_mae"]
    mpc = res["closed_loop"]["mpc"]
    assert mpc["iae"] > 0 and mpc["iae_change_pct"] == 0
    for name, c in res["closed_loop"].items():
        assert np.isfinite(c["iae"]) and c["mean_time_per_action_s"] > 0, name
        expected = 100 * (c["iae"] - mpc["iae"]) / mpc["iae"]
        assert c["iae_change_pct"] == pytest.approx(expected)
    r = res["mae_ratio_to_symbolic_tree"]
    assert r["cart"] == pytest.approx(res["models"]["cart"]["test_mae"] / st["test_mae"])
    assert len(res["table1"]["rows"]) == 19
    rg = res["law_range"]  # the law's certified range over the state box
    assert rg["bounds"] == [[0.1, 0.9]] and rg["input_bounds"] == [0.0, 75.0]
    for leaf in rg["leaves"]:
        assert leaf["lower"] <= leaf["min_value"] <= leaf["max_value"] <= leaf["upper"]
        assert leaf["min_value"] - leaf["lower"] <= leaf["tol"] + 1e-12
        assert leaf["interval"][0] <= leaf["argmin"] <= leaf["interval"][1]
    assert rg["lower"] == min(leaf["lower"] for leaf in rg["leaves"])
    assert rg["upper"] == max(leaf["upper"] for leaf in rg["leaves"])
    assert rg["within_input_bounds"] == (rg["lower"] >= 0.0 and rg["upper"] <= 75.0)


def test_markdown_numbers_from_json(quick_run):
    res = json.loads((quick_run / "results.json").read_text())
    md = (quick_run / "results.md").read_text()
    for name in MODELS:
        assert format(res["models"][name]["test_mae"], ".4g") in md, name
    assert format(res["models"]["symbolic_tree"]["objective"], ".7g") in md
    assert "0.0621" in md and "1.2734"[:5] in md
