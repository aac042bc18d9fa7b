"""The default run includes the package's docstring examples, and checks they ran.

The examples themselves run as pytest's doctest items (``--doctest-modules`` over
``sktree_symbolic/``, pyproject.toml); the check that every module with examples
ran one is the root ``conftest.py``'s, tested here on its parts.
"""

import doctest
import importlib.util
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _root_conftest():
    spec = importlib.util.spec_from_file_location("root_conftest_under_test", ROOT / "conftest.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_default_run_collects_the_package_doctests():
    options = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["pytest"]["ini_options"]
    assert "sktree_symbolic" in options["testpaths"]
    assert "--doctest-modules" in options["addopts"].split()


def test_the_modules_with_examples_are_found(tmp_path):
    conftest = _root_conftest()
    found = {p.relative_to(conftest.PACKAGE).as_posix() for p in conftest.modules_with_examples()}
    assert {"export/codegen.py", "plotting.py", "verify/polytope.py", "_estimator.py"} <= found
    assert "_range.py" not in found  # no example there
    (tmp_path / "a.py").write_text('def f():\n    """Doc.\n\n    >>> f()\n    """\n')
    (tmp_path / "b.py").write_text('X = ">>> not at a line start"\n')
    assert conftest.modules_with_examples(tmp_path) == {(tmp_path / "a.py").resolve()}


def test_a_module_whose_examples_were_not_collected_or_all_skipped_is_named():
    missing = _root_conftest().missing_examples
    a, b, c = Path("/p/a.py"), Path("/p/b.py"), Path("/p/c.py")
    assert missing({a, b, c}, {a, b, c}, {a, b, c}, True) == {}
    assert missing({a, b, c}, {a, b}, {a}, True) == {b: "every example skipped",
                                                   c: "no example collected"}
    # -m slow deselects the doctests: only their collection is checked
    assert missing({a, b, c}, {a, b}, set(), False) == {c: "no example collected"}


def test_the_linear_tree_adapter_documents_examples_that_run():
    # The adapter's class is built on first access, so the doctest run collects it only
    # when something built it before (the full suite does): its docstring's examples are
    # the adapter's own, not linear-tree's (which run linear-tree's unpatched class).
    pytest.importorskip("lineartree")
    from sktree_symbolic.baselines import LinearTreeRegressor

    runner = doctest.DocTestRunner(optionflags=doctest.NORMALIZE_WHITESPACE | doctest.ELLIPSIS)
    for test in doctest.DocTestFinder(recurse=False).find(LinearTreeRegressor, "LinearTreeRegressor"):
        runner.run(test)
    assert runner.tries >= 5 and runner.failures == 0
