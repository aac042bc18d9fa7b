"""Smoke test of benchmarks/certify_case_studies.py --quick (double integrator, the case's quick
labels, a 20 s budget per exact fit): the record's figures are the fitted models' own."""

import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("casadi")

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    import certify_case_studies

    tmp = tmp_path_factory.mktemp("certify")
    page = ROOT / "docs" / "case_studies_certified.md"
    before = page.read_text() if page.exists() else None
    record, models = certify_case_studies.main(["--quick", "--store", str(tmp / "store"),
                                                "--out", str(tmp / "out")])
    assert (page.read_text() if page.exists() else None) == before  # --quick leaves docs/ alone
    assert (tmp / "out" / "certified.json").stat().st_size > 0
    return record, models["double_integrator"], tmp


@pytest.mark.slow
def test_fit_rows_are_the_models(quick_run):
    record, models, _ = quick_run
    (res,) = record["cases"]
    fits = res["fits"]
    assert set(fits) in ({"greedy", "exact_all"}, {"greedy", "exact_all", "exact_32"})
    for key, row in fits.items():
        # the row of the fit over all thresholds is models["exact"] when it was proven (then no
        # fit over 32 thresholds follows), else models["exact_all"]
        est = models[key] if key in models else models["exact"]
        assert row["proven"] is bool(est.is_optimal_), key
        assert row["gap"] == (None if est.mip_gap_ is None else pytest.approx(est.mip_gap_)), key
        assert row["objective"] == pytest.approx(est.objective_, rel=1e-12), key
        assert row["scope"] == est.optimality_scope_ and row["leaves"] == est.n_leaves_, key
        assert row["method"] == est.method_
    assert fits["greedy"]["method"] == "greedy" and fits["exact_all"]["max_thresholds"] is None
    assert ("exact_32" in fits) is (not fits["exact_all"]["proven"])
    greedy = fits["greedy"]["objective"]
    row = fits["exact_all"]
    if row["proven"]:
        # greedy's tree is one of the trees over all splits, so the proven optimum is at most its
        # objective, up to the relative gap the proof stops at (mip_gap)
        est = models["exact"]
        assert row["objective"] <= greedy + est.mip_gap * abs(row["objective"]) + 1e-12
        assert row["gap"] is not None and row["gap"] <= est.mip_gap + 1e-12
        assert row["scope"] == "all splits"


@pytest.mark.slow
def test_closed_loop_against_the_mpc(quick_run):
    record, models, _ = quick_run
    (res,) = record["cases"]
    loops = res["closed_loop"]
    mpc = np.array(loops["mpc"]["cost"])
    assert len(mpc) == res["n_eval"] and np.all(mpc > 0)
    for name in ("greedy", "exact"):
        loss = 100 * (np.array(loops[name]["cost"]) - mpc) / mpc
        np.testing.assert_allclose(loops[name]["loss_pct"], loss, rtol=1e-12)
        assert loops[name]["mean_loss_pct"] == pytest.approx(loss.mean())
        assert loops[name]["n_failed"] == 0
    assert res["same_tree"] is (models["greedy"].export_text() == models["exact"].export_text())
    assert res["labels"]["n_train"] + res["labels"]["n_test"] > 0
