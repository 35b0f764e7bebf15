"""docs/api.md: the API reference generated from the docstrings of ``vibopt.__all__``, kept current.

Per public object: its module path, signature, docstring summary and its Parameters, Attributes and
Returns sections; per class also each public method and property with its signature and summary.
Regenerate with ``python tests/test_api_docs.py --write``. Signatures sit in ```py blocks, which
tests/test_docs.py does not run (it runs ```python blocks).
"""

from __future__ import annotations

import enum
import inspect
import sys
from pathlib import Path
from typing import Any

from numpydoc.docscrape import NumpyDocString

import vibopt

API_MD = Path(__file__).resolve().parents[1] / "docs" / "api.md"
SECTIONS = ("Parameters", "Attributes", "Returns")


def _annotation(value: Any) -> str:
    return value if isinstance(value, str) else inspect.formatannotation(value)


def _is_declaration(obj: Any) -> bool:
    """Enums, protocols and exceptions: their constructor signature is machinery, not API."""
    return inspect.isclass(obj) and (
        issubclass(obj, (enum.Enum, BaseException)) or getattr(obj, "_is_protocol", False)
    )


def _signature(name: str, obj: Any, *, method: bool = False) -> str:
    """``name(p: T = default, *, q: U) -> R`` from the signature, annotations as in the source.

    Enums, protocols and exceptions render as ``class name(Base, ...)``; for a method, the first
    parameter (``self`` or ``cls``) is left out.
    """
    if _is_declaration(obj):
        return f"class {name}({', '.join(b.__name__ for b in obj.__bases__)})"
    sig = inspect.signature(obj)
    params, star_done = [], False
    for p in list(sig.parameters.values())[1 if method else 0 :]:
        if p.kind is p.KEYWORD_ONLY and not star_done:
            params.append("*")
        star_done = star_done or p.kind in (p.KEYWORD_ONLY, p.VAR_POSITIONAL)
        text = {p.VAR_POSITIONAL: "*", p.VAR_KEYWORD: "**"}.get(p.kind, "") + p.name
        if p.annotation is not p.empty:
            text += f": {_annotation(p.annotation)}"
        if p.default is not p.empty:  # PEP 8 spacing: "x=1" but "x: int = 1"
            text += f"{' = ' if p.annotation is not p.empty else '='}{p.default!r}"
        params.append(text)
    ret = "" if sig.return_annotation is sig.empty else f" -> {_annotation(sig.return_annotation)}"
    return f"{name}({', '.join(params)}){ret}"


def _docstring(obj: Any) -> NumpyDocString:
    return NumpyDocString(inspect.getdoc(obj) or "")


def _section(title: str, items: list[Any]) -> str:
    lines = [f"**{title}**", ""]
    for item in items:
        head = f"`{item.name}`" if item.name and item.type else f"`{item.name or item.type}`"
        kind = f" (*{item.type}*)" if item.name and item.type else ""
        desc = " ".join(line.strip() for line in item.desc).strip()
        lines.append(f"- {head}{kind}{': ' + desc if desc else ''}")
    return "\n".join(lines) + "\n"


def _summary(doc: NumpyDocString) -> str:
    return " ".join(doc["Summary"]).strip()


def _members(cls: type) -> list[str]:
    """One bullet per public method and property (also those from private bases): signature and summary."""
    rows = []
    own = {}
    for base in reversed([b for b in cls.__mro__ if b is cls or b.__name__.startswith("_")]):
        own.update(vars(base))
    for attr, member in own.items():
        if attr.startswith("_"):
            continue
        if isinstance(member, (classmethod, staticmethod)):
            member = member.__func__
        if isinstance(member, property):
            rows.append(f"- `{attr}` (property): {_summary(_docstring(member))}")
        elif inspect.isfunction(member):
            sig = _signature(attr, member, method=True)
            rows.append(f"- `{sig}`: {_summary(_docstring(member))}")
    return rows


def _entry(name: str, obj: Any) -> str:
    doc = _docstring(obj)
    parts = [f"## `{name}`\n", f"`{obj.__module__}.{obj.__qualname__}`\n",
             f"```py\n{_signature(name, obj)}\n```\n", _summary(doc) + "\n"]  # fmt: skip
    if inspect.isclass(obj) and issubclass(obj, enum.Enum):
        members = "\n".join(f"- `{m.name}` = `{m.value!r}`" for m in obj)
        parts.append(f"**Members**\n\n{members}\n")
    parts += [_section(title, doc[title]) for title in SECTIONS if doc[title]]
    if inspect.isclass(obj) and (rows := _members(obj)):
        parts.append("**Methods and properties**\n\n" + "\n".join(rows) + "\n")
    return "\n".join(parts)


def api_markdown() -> str:
    """The text of docs/api.md: one entry per class and function of ``vibopt.__all__``, in order."""
    names = [n for n in vibopt.__all__ if callable(getattr(vibopt, n))]
    head = ("# API reference\n\nThe public API of `vibopt` (`vibopt.__all__`), generated from the "
            "numpydoc docstrings by `python tests/test_api_docs.py --write` (a test checks it is "
            "current). The full docstrings, with Raises, Notes and Examples, are in "
            "`help(vibopt.NAME)`; the sub-modules' further functions (e.g. `vibopt.robust`, "
            "`vibopt.report`) are documented the same way there. "
            f"Package version {vibopt.__version__}.\n\n")  # fmt: skip
    index = "".join(f"- [`{n}`](#{n.lower()})\n" for n in names)
    return head + index + "".join(f"\n{_entry(n, getattr(vibopt, n))}" for n in names)


def test_api_reference_is_current():
    current = API_MD.read_text(encoding="utf-8")
    stale = "docs/api.md is stale: run python tests/test_api_docs.py --write"
    assert current == api_markdown(), stale


def test_api_reference_covers_every_public_object():
    text = api_markdown()
    public = [n for n in vibopt.__all__ if n != "__version__"]
    assert [n for n in public if f"\n## `{n}`\n" not in text] == []
    assert "0x" not in text  # no memory address from a default's repr: the page is reproducible


def test_signature_renders_kinds_annotations_and_defaults():
    def f(a: int, *args: str, b: float = 1.5, **kw: Any) -> None:
        """Do nothing."""

    assert _signature("f", f) == "f(a: int, *args: str, b: float = 1.5, **kw: Any) -> None"

    def g(x, *, y="s"):
        """Do nothing."""

    assert _signature("g", g) == "g(x, *, y='s')"
    assert _signature("m", g, method=True) == "m(*, y='s')"
    declared = _signature("InputError", vibopt.InputError)
    assert declared == "class InputError(VibOptError, ValueError)"


if __name__ == "__main__":  # pragma: no cover
    if sys.argv[1:] == ["--write"]:
        API_MD.write_text(api_markdown(), encoding="utf-8")
