"""The documentation builds with zero warnings and lists every public name.

The build runs every gallery example (``examples/plot_*.py``), so a broken
example, a docstring Sphinx or numpydoc cannot parse, or a page missing from
the table of contents fails here. It is the documented command::

    python -m sphinx -W --keep-going -b html docs docs/_build/html

with the output in a temporary directory.
"""

import importlib
import importlib.util
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
EXAMPLES = sorted((ROOT / "examples").glob("plot_*.py"))

# Module -> the public names its API section must list.
PUBLIC_MODULES = [
    "sktree_symbolic",
    "sktree_symbolic.methods",
    "sktree_symbolic.mpc",
    "sktree_symbolic.verify",
    "sktree_symbolic.embedded",
    "sktree_symbolic.basis",
    "sktree_symbolic.export",
    "sktree_symbolic.plotting",
    "sktree_symbolic.policy",
    "sktree_symbolic.baselines",
    "sktree_symbolic.testing",
]
# Constants are described in the text of api.rst rather than given a page.
NOT_OBJECTS = {"__version__", "BASIS_PRESETS", "EXPECTED_FAILED_CHECKS", "HIGHS_DEFAULTS", "TARGETS",
               "APT_PACKAGES"}

DOCS_PACKAGES = ["sphinx", "numpydoc", "sphinx_gallery", "pydata_sphinx_theme", "myst_parser"]


def _public_names():
    for module_name in PUBLIC_MODULES:
        module = importlib.import_module(module_name)
        for name in module.__all__:
            yield module_name, name


def _autosummary_entries():
    """Fully qualified names listed in the autosummary tables of api.rst."""
    entries, module = set(), None
    in_table = False
    for line in (DOCS / "api.rst").read_text().splitlines():
        m = re.match(r"\.\. currentmodule:: (\S+)", line)
        if m:
            module = m.group(1)
            continue
        if line.startswith(".. autosummary::"):
            in_table = True
            continue
        if in_table:
            if not line.strip() or line.strip().startswith(":"):
                continue
            if line.startswith("   "):
                entries.add(f"{module}.{line.strip()}")
                continue
            in_table = False
    return entries


def _canonical(module_name, name):
    """Where the object is documented: re-exported names may be listed under
    the package (``sktree_symbolic.TreePolicy``) or under their module."""
    obj = getattr(importlib.import_module(module_name), name)
    return {f"{module_name}.{name}", f"{getattr(obj, '__module__', module_name)}.{name}",
            f"sktree_symbolic.{name}"}


def test_api_reference_lists_every_public_name():
    entries = _autosummary_entries()
    text = (DOCS / "api.rst").read_text()
    missing = []
    for module_name, name in _public_names():
        if name in NOT_OBJECTS:
            if name not in text:
                missing.append(f"{module_name}.{name}")
        elif not _canonical(module_name, name) & entries:
            missing.append(f"{module_name}.{name}")
    assert not missing, f"public names missing from docs/api.rst: {missing}"


def test_gallery_has_the_examples_the_issue_asks_for():
    names = {p.stem for p in EXAMPLES}
    assert len(names) >= 6, names
    for path in EXAMPLES:
        source = path.read_text()
        assert source.startswith('"""'), f"{path.name}: sphinx-gallery needs a docstring title"
        assert "plt.show()" in source, f"{path.name} shows no figure"


@pytest.fixture(scope="module")
def built_docs(tmp_path_factory):
    missing = [p for p in DOCS_PACKAGES if importlib.util.find_spec(p) is None]
    if missing:
        pytest.skip(f"documentation packages not installed: {missing} "
                    '(pip install -e ".[docs]")')
    out = tmp_path_factory.mktemp("docs_html")
    cmd = [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-b", "html",
           "-d", str(out / ".doctrees"),
           # re-run every example even when docs/auto_examples holds a result
           # from an earlier build of the same source
           "-D", "sphinx_gallery_conf.run_stale_examples=True",
           str(DOCS), str(out)]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, (
        f"the documentation build failed (exit {proc.returncode}):\n"
        f"{proc.stderr[-6000:]}\n{proc.stdout[-3000:]}"
    )
    return out


@pytest.mark.slow
def test_docs_build_without_warnings(built_docs):
    for page in ["index", "api", "benchmarks", "user_guide/index", "auto_examples/index"]:
        assert (built_docs / f"{page}.html").is_file(), page


@pytest.mark.slow
def test_every_example_executes_and_shows_a_figure(built_docs):
    for path in EXAMPLES:
        page = built_docs / "auto_examples" / f"{path.stem}.html"
        assert page.is_file(), f"{path.name} was not rendered"
        html = page.read_text()
        assert re.search(rf"sphx_glr_{path.stem}_\d+\.png", html), f"{path.name} shows no figure"
        images = list((built_docs / "_images").glob(f"sphx_glr_{path.stem}_*.png"))
        assert images, f"{path.name}: no image in the build"


@pytest.mark.slow
def test_every_public_name_has_an_api_page(built_docs):
    pages = {p.stem for p in (built_docs / "gen_modules").glob("*.html")}
    missing = [f"{m}.{n}" for m, n in _public_names()
               if n not in NOT_OBJECTS and not {c for c in _canonical(m, n)} & pages]
    assert not missing, f"no API page for {missing}"
