"""The docstring examples of tetpipe's modules run as tests (STYLE rule 8)."""

from __future__ import annotations

import doctest
import importlib
import pkgutil

import pytest

import tetpipe

MODULES = sorted(
    m.name
    for m in pkgutil.walk_packages(tetpipe.__path__, "tetpipe.")
    if not m.name.endswith(("__main__", "._worker"))
)


@pytest.mark.parametrize("name", MODULES)
def test_module_doctests(name):
    mod = importlib.import_module(name)
    result = doctest.testmod(mod, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0, f"{result.failed} doctest(s) failed in {name}"


@pytest.mark.parametrize("name, module", [("crosscheck", "compare"), ("optimize", "optimization"), ("refine", "sizing"), ("sweep", "parallel")])
def test_public_functions_survive_their_module_being_imported(name, module):
    importlib.import_module(f"tetpipe.{module}")
    fn = getattr(tetpipe, name)
    assert callable(fn) and fn.__module__ == f"tetpipe.{module}"
