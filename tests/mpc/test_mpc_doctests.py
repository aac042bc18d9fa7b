"""Run the examples of the public docstrings."""

import doctest
import importlib

import pytest

pytest.importorskip("casadi")

MODULES = ["__init__", "system", "controller", "cases", "data", "simulate", "records", "imitate"]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    module = importlib.import_module(
        "sktree_symbolic.mpc" if name == "__init__" else f"sktree_symbolic.mpc.{name}"
    )
    result = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0
