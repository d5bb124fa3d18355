"""The numpy-doc examples of analysis.ident and of the model classes it shares with control are executable."""
import doctest
import importlib

import pytest

MODULES = ["analysis.ident." + m for m in ("data", "arx_ls", "pem", "subspace", "compare", "resid", "criteria",
                                           "delay", "spectral", "inputs", "estimate")] + [
    "benchctl.models." + m for m in ("lti", "polynomial", "statespace", "convert", "io")]


@pytest.mark.parametrize("name", MODULES)
def test_doctests(name):
    mod = importlib.import_module(name)
    res = doctest.testmod(mod, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert res.failed == 0
