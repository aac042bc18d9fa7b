"""Sphinx configuration of the sktree-symbolic documentation.

Build (from the repository root), warnings as errors::

    python -m sphinx -W --keep-going -b html docs docs/_build/html
"""

import os
import sys
import warnings

import sktree_symbolic

project = "sktree-symbolic"
author = "sktree-symbolic developers"
copyright = "sktree-symbolic developers, BSD 3-Clause"
version = release = sktree_symbolic.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "numpydoc",
    "sphinx_gallery.gen_gallery",
    "myst_parser",
]

# Numbers the text quotes from the code, so that they cannot go stale.
from sktree_symbolic.solvers import AUTO_EXACT_MAX_LEAF_LPS as AUTO_MAX_LEAF_LPS  # noqa: E402

rst_epilog = f"""
.. |AUTO_MAX_LEAF_LPS| replace:: {AUTO_MAX_LEAF_LPS:.0e}
"""

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
templates_path = ["_templates"]
# docs/figures/*.md are the raw outputs of benchmarks/reproduce_paper.py; the
# results pages show their tables and images, so they are not pages themselves.
exclude_patterns = ["_build", "figures/**", "auto_examples/*.ipynb", "**/*.codeobj.json"]

# -- autodoc / autosummary / numpydoc ----------------------------------------
autosummary_generate = True
autodoc_default_options = {"members": True, "inherited-members": False}
autodoc_typehints = "none"
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_attributes_as_param_list = True

# -- myst (the benchmark tables in docs/*.md) --------------------------------
myst_enable_extensions = ["dollarmath"]
myst_heading_anchors = 3
suppress_warnings = ["myst.header"]

# -- sphinx-gallery ------------------------------------------------------------
os.environ.setdefault("MPLBACKEND", "Agg")
# Examples run in this process; keep their progress bars and MPC logs quiet.
warnings.filterwarnings("ignore", message="Matplotlib is currently using agg")

sphinx_gallery_conf = {
    "examples_dirs": [os.path.join("..", "examples")],
    "gallery_dirs": ["auto_examples"],
    "filename_pattern": r"/plot_",
    "ignore_pattern": r"__init__\.py",
    "within_subsection_order": "FileNameSortKey",
    "backreferences_dir": os.path.join("gen_modules", "backreferences"),
    "doc_module": ("sktree_symbolic",),
    "download_all_examples": False,
    "remove_config_comments": True,
    "matplotlib_animations": False,
    "show_memory": False,
    "min_reported_time": 1,
    "write_computation_times": False,
}

# -- HTML ----------------------------------------------------------------------
html_theme = "pydata_sphinx_theme"
html_title = "sktree-symbolic"
html_static_path = []
html_theme_options = {
    "navigation_with_keys": False,
    "show_toc_level": 2,
    "secondary_sidebar_items": ["page-toc"],
}
html_show_sourcelink = False



# -- hooks ---------------------------------------------------------------------
def _skip_member(app, what, name, obj, skip, options):
    # scikit-learn's generated metadata-routing setters (set_fit_request, ...)
    # have docstrings written for scikit-learn's own site (glossary terms and
    # labels that do not exist here).
    if name.startswith("set_") and name.endswith("_request"):
        return True
    return None


_LINEAR_TREE = "sktree_symbolic.baselines.LinearTreeRegressor"


def _linear_tree_docstring(app, what, name, obj, options, lines):
    # The adapter keeps linear-tree's own docstring, whose bullet lists follow
    # their paragraph without a blank line; add one (before numpydoc parses it).
    if name != _LINEAR_TREE or what != "class":
        return
    out = [
        "linear-tree's model tree, adapted to scikit-learn >= 1.7.",
        "",
        "A CART-like tree with a linear model in every leaf (the paper's",
        "linear-tree baseline). What follows is linear-tree's own docstring.",
        "",
    ]
    for line in lines:
        if line.lstrip().startswith("- ") and out and out[-1].strip() and not out[-1].lstrip().startswith("- "):
            if not out[-1].startswith(" " * (len(line) - len(line.lstrip()) + 1)):
                out.append("")
        out.append(line)
    lines[:] = out


def setup(app):
    app.connect("autodoc-skip-member", _skip_member)
    app.connect("autodoc-process-docstring", _linear_tree_docstring, priority=100)
