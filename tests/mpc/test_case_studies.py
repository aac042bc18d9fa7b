"""Smoke test of benchmarks/case_studies.py --quick on the double integrator (the pipeline itself:
test_mpc_imitate.py)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("casadi")
pytest.importorskip("lineartree")
pytest.importorskip("matplotlib")

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "benchmarks" / "case_studies.py"
sys.path.insert(0, str(ROOT / "benchmarks"))
MODELS = {"mpc", "symbolic_tree", "symbolic_tree_certified", "linear_tree", "cart", "sparse_regression",
          "mlp"}


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("case_studies")
    page = ROOT / "docs" / "case_studies.md"
    before = page.read_text() if page.exists() else None
    # the package of this checkout, not another one installed
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    subprocess.run([sys.executable, str(SCRIPT), "--case", "double_integrator", "--quick", "--certify", "60",
                    "--out", str(out)],
                   check=True, capture_output=True, text=True, timeout=600, cwd=ROOT, env=env)
    after = page.read_text() if page.exists() else None
    assert before == after  # --quick leaves docs/ alone
    return out


@pytest.mark.slow
def test_outputs_and_metrics(quick_run):
    case_dir = quick_run / "double_integrator"
    for name in ("results.json", "law.py", "phase_portrait.png"):
        assert (case_dir / name).stat().st_size > 0, name
    store = quick_run / "double_integrator_store_quick"  # the label store of the pipeline
    assert any(p.name.startswith("labels-") for p in store.iterdir())
    res = json.loads((case_dir / "results.json").read_text())
    assert res["quick"] is True and set(res["models"]) == MODELS
    d = res["data"]
    # the corners of the box are infeasible: failed solves, counted
    assert d["n_lhs_labelled"] + d["n_lhs_failed"] == d["n_lhs"] and d["n_lhs_failed"] > 0
    assert d["n_train"] + d["n_test"] == d["n_lhs_labelled"]
    mpc_cost = np.array(res["models"]["mpc"]["cost"])
    assert len(mpc_cost) == res["n_eval"] and np.all(mpc_cost > 0)
    for name, m in res["models"].items():
        loss = 100 * (np.array(m["cost"]) - mpc_cost) / mpc_cost
        np.testing.assert_allclose(m["loss_pct"], loss, rtol=1e-12)
        assert m["mean_loss_pct"] == pytest.approx(loss.mean())
        assert m["worst_loss_pct"] == pytest.approx(loss.max())
        assert m["n_failed"] == 0 and m["action_time_python_s"] > 0, name
    assert res["models"]["mpc"]["mean_loss_pct"] == 0.0 and res["models"]["mpc"]["runs_with_violation"] == 0
    st = res["models"]["symbolic_tree"]
    # a clipped law (clip_bounds = u in [-1, 1]): its two clip bounds count too
    assert st["leaves"] <= 4 and st["parameters"] == st["nonzero"] + 2 * (st["leaves"] - 1) + 2
    assert res["models"]["mlp"]["parameters"] == 2 * 50 + 50 + 2 * (50 * 50 + 50) + 50 + 1


@pytest.mark.slow
def test_certify_refits_the_law_on_its_training_labels(quick_run):
    """``--certify``: the law refitted by the exact search on its own labels (the quick data: 72 labels,
    depth 2, proven over 32 and then all thresholds), run in closed loop beside it, on the page."""
    import case_studies

    res = json.loads((quick_run / "double_integrator" / "results.json").read_text())
    c = res["certification"]
    assert c["law"] == "symbolic_tree" and c["time_limit"] == 60 and c["n_train"] == res["data"]["n_train"]
    thinned, full = c["rows"]
    assert (thinned["max_thresholds"], full["max_thresholds"]) == (32, None)
    assert thinned["proven"] and full["proven"] and full["scope"] == "all splits" and full["chosen"]
    # the law is greedy over the same 32 candidates: their proven optimum is at most its objective
    assert thinned["objective"] <= thinned["law_objective"] + 1e-12
    assert full["objective"] <= thinned["objective"] + 1e-12
    refit = res["models"]["symbolic_tree_certified"]
    assert res["tree_method"] == "greedy" and refit["leaves"] == full["leaves"]
    assert len(refit["cost"]) == res["n_eval"] and refit["n_failed"] == 0
    text = case_studies.certification_section(res)
    assert "`--certify 60`" in text and f"{full['objective']:.6g}" in text and "Not proven" not in text


@pytest.mark.slow
def test_law_file_is_to_python_then_clipping(quick_run):
    res = json.loads((quick_run / "double_integrator" / "results.json").read_text())
    text = (quick_run / "double_integrator" / "law.py").read_text()
    assert text.startswith(res["law_source"])
    ns = {}
    exec(compile(text, "law.py", "exec"), ns)
    rng = np.random.default_rng(0)
    for x in rng.uniform(-5, 5, size=(50, 2)):
        raw = ns["control_law"](x)
        assert ns["control_law_clipped"](x) == min(max(raw, -1.0), 1.0)


@pytest.mark.slow
def test_quadcopter_quick_run(tmp_path):
    """``--case quadcopter --quick`` (the CI variant of issue 24's case): every law in closed loop."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    subprocess.run([sys.executable, str(SCRIPT), "--case", "quadcopter", "--quick", "--no-figures", "--out",
                    str(tmp_path)], check=True, capture_output=True, text=True, timeout=900, cwd=ROOT,
                   env=env)
    res = json.loads((tmp_path / "quadcopter" / "results.json").read_text())
    assert res["quick"] and res["n_eval"] == 2
    # no --certify here: the certified refit is the double integrator fixture's row only
    expected = (MODELS - {"symbolic_tree_certified"}) | {"mlp_equal", "symbolic_tree_channels"}
    assert set(res["models"]) == expected
    assert res["data"]["n_lhs_labelled"] + res["data"]["n_lhs_failed"] == 60
    mpc_cost = np.array(res["models"]["mpc"]["cost"])
    st = res["models"]["symbolic_tree"]
    loss = 100 * (np.array(st["cost"]) - mpc_cost) / mpc_cost
    np.testing.assert_allclose(st["loss_pct"], loss, rtol=1e-12)
    assert len(st["test_mae"]) == 3 and st["parameters"] <= 2000  # one tree for the three inputs


@pytest.mark.slow
def test_quadcopter_held_out_quick_run(tmp_path):
    """``--case quadcopter --quick --held-out 3``: the goals' run (margin search, excess along the
    continuous trajectory, Clopper-Pearson rates), small; run again it reuses the stored law."""
    from sktree_symbolic.mpc import clopper_pearson_upper

    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    cmd = [sys.executable, str(SCRIPT), "--case", "quadcopter", "--quick", "--held-out", "3", "--out",
           str(tmp_path)]
    subprocess.run(cmd, check=True, capture_output=True, text=True, timeout=900, cwd=ROOT, env=env)
    res = json.loads((tmp_path / "quadcopter" / "held_out.json").read_text())
    assert res["quick"] and res["n_held_out"] == 3
    assert [r["group"] for r in res["margin_search"]] == ["start", "angles"]
    assert sum(r["chosen"] for r in res["margin_search"]) == 1
    for who in ("law", "mpc"):
        for key in ("exceeding", "not_converged", "failing"):
            r = res[who][key]
            assert r["n"] == 3 and r["upper"] == pytest.approx(clopper_pearson_upper(r["count"], 3, 0.95))
    # along the continuous trajectory the excess is at least the sampled one
    assert res["law"]["max_violation_continuous"] >= res["law"]["max_violation"] - 1e-12
    assert res["mpc"]["exceeding"]["count"] == 0
    # the safety augmentations ranked with the plain law on the validation states, both evaluated
    sa = res["safety_augmentation"]
    assert sa["rows"][0]["options"] is None and len(sa["rows"]) == 6  # the plain law and 5 options
    assert sum(r["chosen"] for r in sa["rows"]) == 1 and sa["chosen"] == (not sa["rows"][0]["chosen"])
    assert res["augmented"]["exceeding"]["n"] == 3 and 0 <= sa["accepted_share"] <= 1
    assert sa["size"]["total"] == res["parameters"] + sum(v for k, v in sa["size"].items()
                                                          if k not in ("law", "total"))
    again = subprocess.run(cmd, check=True, capture_output=True, text=True, timeout=900, cwd=ROOT, env=env)
    assert "pipeline in" in again.stdout
    assert json.loads((tmp_path / "quadcopter" / "held_out.json").read_text())["law"]["mean_loss_pct"] == \
        res["law"]["mean_loss_pct"]
