"""The numpy-doc examples of analysis.ident are executable."""
import doctest
import importlib

import pytest

MODULES = ["model", "data", "polynomial", "pem", "statespace", "subspace", "compare", "resid",
           "criteria", "delay", "spectral", "convert", "inputs", "io", "estimate"]


@pytest.mark.parametrize("name", MODULES)
def test_doctests(name):
    mod = importlib.import_module(f"analysis.ident.{name}")
    res = doctest.testmod(mod, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert res.failed == 0
