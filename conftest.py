"""The doctests' check: every module of the package with examples had one run.

``python -m pytest`` runs the package's docstring examples (``--doctest-modules``
over ``sktree_symbolic/``, pyproject.toml). A module whose examples pytest does
not collect (e.g. an import error swallowed by a plugin, or ``--doctest-modules``
dropped from the options), or whose examples are all skipped, would pass
silently; so when a run's paths include the whole package (as the default
``testpaths`` do), every module with a ``>>>`` line must have run at least one
example, else the run fails naming the modules (``tests/test_doctests.py``
tests this check).
"""

import re
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent / "sktree_symbolic"
EXAMPLE = re.compile(r"^\s*>>> ", re.MULTILINE)


def modules_with_examples(root=PACKAGE):
    """The ``.py`` files under ``root`` with a docstring example (a ``>>>`` line)."""
    return {p.resolve() for p in root.rglob("*.py") if EXAMPLE.search(p.read_text(encoding="utf-8"))}


def _covers_package(config):
    """Whether this run's paths include the whole package (or a folder above it)."""
    for arg in config.args:
        path = Path(config.invocation_params.dir, arg.split("::")[0]).resolve()
        if path == PACKAGE or path in PACKAGE.parents:
            return True
    return False


_COLLECTED = pytest.StashKey[set]()
_RAN = pytest.StashKey[set]()


def pytest_configure(config):
    config.stash[_COLLECTED] = set()
    config.stash[_RAN] = set()


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(session, config, items):
    # tryfirst: before ``-m``/``-k`` deselect anything.
    config.stash[_COLLECTED] = {Path(item.path).resolve() for item in items
                                if isinstance(item, pytest.DoctestItem)}


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item, call):
    report = yield
    if isinstance(item, pytest.DoctestItem) and call.when == "call" and not report.skipped:
        item.config.stash[_RAN].add(Path(item.path).resolve())
    return report


def missing_examples(expected, collected, ran, selected_doctests):
    """The modules of ``expected`` whose examples were not collected, or none ran.

    ``ran`` holds the modules with an example that ran (passed or failed);
    ``selected_doctests`` is False when the run deselected every doctest (``-m slow``),
    and then only collection is checked.
    """
    missing = {p: "no example collected" for p in expected - collected}
    if selected_doctests:
        missing.update({p: "every example skipped" for p in (expected & collected) - ran})
    return dict(sorted(missing.items()))


def pytest_sessionfinish(session, exitstatus):
    config = session.config
    # Without --doctest-modules nothing is collected from the package: that fails too.
    if not _covers_package(config):
        return
    # Whether the doctests were to run: not under --collect-only, -m slow, or a stop (-x).
    selected = (not config.option.collectonly and not session.shouldstop and not session.shouldfail
                and any(isinstance(item, pytest.DoctestItem) for item in session.items))
    missing = missing_examples(modules_with_examples(), config.stash[_COLLECTED],
                               config.stash[_RAN], selected)
    if missing:
        lines = [f"  {p.relative_to(PACKAGE.parent)}: {why}" for p, why in missing.items()]
        message = "docstring examples not run in modules that have them:\n" + "\n".join(lines)
        reporter = config.pluginmanager.get_plugin("terminalreporter")
        if reporter is not None:
            reporter.write_line(message, red=True, bold=True)
        session.exitstatus = pytest.ExitCode.TESTS_FAILED
