"""Meta-test: the public API's docstrings are numpydoc-complete (as python-control's docstring test).

Checked on every class and function in ``vibopt.__all__`` and their public methods: a docstring exists (GL08),
its summary is one line (SS01), every parameter is documented and no documented one is missing from the
signature (PR01, PR02), and a function that returns something says what (RT01). Dataclass fields are
documented as "Attributes", which numpydoc reads as missing parameters, so PR01 is not applied to classes.
"""

from __future__ import annotations

import inspect

import pytest

import vibopt

numpydoc_validate = pytest.importorskip("numpydoc.validate")

METHOD_CODES = {"GL08", "SS01", "PR01", "PR02", "RT01"}
CLASS_CODES = {"GL08", "SS01"}


def _public_objects():
    for name in vibopt.__all__:
        obj = getattr(vibopt, name)
        if inspect.isfunction(obj):
            yield obj, METHOD_CODES
        elif inspect.isclass(obj):
            yield obj, CLASS_CODES
            for attr, member in vars(obj).items():
                if attr.startswith("_"):
                    continue
                if isinstance(member, (classmethod, staticmethod)):
                    member = member.__func__
                if inspect.isfunction(member):
                    yield member, METHOD_CODES


def test_public_docstrings_are_complete():
    problems = []
    for obj, codes in _public_objects():
        name = f"{obj.__module__}.{obj.__qualname__}"
        for code, message in numpydoc_validate.validate(name)["errors"]:
            if code in codes:
                problems.append(f"{name}: {code} {message}")
    assert not problems, "\n".join(problems)
