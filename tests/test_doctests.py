"""The examples in the package's docstrings run and print what they say (on the installed package)."""

from __future__ import annotations

import doctest
import importlib
import pkgutil

import pytest

import vibopt

MODULES = sorted(
    info.name
    for info in pkgutil.walk_packages(vibopt.__path__, prefix="vibopt.")
    if not info.name.startswith(("vibopt._problems", "vibopt._benchmarks"))  # data and scripts, not modules
)


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples failed in {name}"
