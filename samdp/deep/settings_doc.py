"""What each field of a settings dataclass means: its numpydoc ``Attributes`` entries, as text.

Training configs (:class:`samdp.deep.engine.config.PPOConfig` and the methods' subclasses) and attack
settings (e.g. :class:`samdp.deep.attacks.optimal.AdversarySettings`) document every field in
their class docstring. :func:`field_docs` reads those entries (a subclass's entry wins over its
base's), :func:`describe_settings` pairs them with the values of one instance and
:func:`format_settings` lays them out for a terminal (``train --list-settings``,
``attack --list-settings``).
"""

from __future__ import annotations

import dataclasses
import inspect
import re
import textwrap
from typing import Any, NamedTuple

from samdp.deep.cli_args import plain_text

__all__ = ["SettingDoc", "field_docs", "describe_settings", "format_settings"]

_SECTION_RULE = re.compile(r"^-{3,}\s*$")
_ENTRY = re.compile(r"^(?P<names>[A-Za-z_][\w]*(?:\s*,\s*[A-Za-z_][\w]*)*)\s*(?::\s*(?P<type>.*))?$")


class SettingDoc(NamedTuple):
    """One field: its name, annotated type, value and description (plain text, may be empty)."""

    name: str
    type: str
    value: Any
    doc: str


def _attribute_entries(doc: str | None) -> dict[str, str]:
    """``name -> description`` of the ``Attributes`` section of one docstring."""
    lines = inspect.cleandoc(doc or "").splitlines()
    out: dict[str, str] = {}
    i = 0
    while i < len(lines) - 1:  # find the section: "Attributes" over a rule of dashes
        if lines[i].strip() == "Attributes" and _SECTION_RULE.match(lines[i + 1].strip()):
            break
        i += 1
    else:
        return out
    i += 2
    names: list[str] = []
    body: list[str] = []

    def flush() -> None:
        text = plain_text(" ".join(s.strip() for s in body)).strip()
        for n in names:
            out[n] = text

    while i < len(lines):
        line = lines[i]
        if i + 1 < len(lines) and line.strip() and _SECTION_RULE.match(lines[i + 1].strip()):
            break  # the next section starts
        if line and not line[0].isspace():
            m = _ENTRY.match(line.strip())
            if m is None:
                break
            flush()
            names = [n.strip() for n in m.group("names").split(",")]
            body = []
        elif line.strip():
            body.append(line)
        i += 1
    flush()
    return out


def field_docs(cls: type) -> dict[str, str]:
    """Description of each documented field of ``cls``, over its bases.

    Parameters
    ----------
    cls : type
        A class whose docstring (or a base's) has a numpydoc ``Attributes`` section; entries
        may name several fields (``gamma, gae_lambda : float``).

    Returns
    -------
    dict
        Field name -> one paragraph of plain text (reST roles and backticks removed; empty
        when the entry has no description). A subclass's entry replaces its base's.
    """
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if klass is object:
            continue
        docs.update(_attribute_entries(klass.__dict__.get("__doc__")))
    return docs


def _type_name(tp: Any) -> str:
    if isinstance(tp, str):
        return tp
    return getattr(tp, "__name__", None) or str(tp).replace("typing.", "")


def describe_settings(settings: Any) -> list[SettingDoc]:
    """Every field of a dataclass instance (or class: its defaults) with its description.

    Parameters
    ----------
    settings : dataclass instance or dataclass type
        E.g. a resolved training config (:func:`samdp.deep.resolve_config`) or an attack's
        settings class.

    Returns
    -------
    list of SettingDoc
        In field order. A field without a default (class given) has the value
        ``dataclasses.MISSING``.

    Raises
    ------
    TypeError
        ``settings`` is not a dataclass.
    """
    if not dataclasses.is_dataclass(settings):
        raise TypeError(f"expected a dataclass or dataclass instance, got {type(settings).__name__}")
    cls = settings if isinstance(settings, type) else type(settings)
    docs = field_docs(cls)
    rows = []
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        if not isinstance(settings, type):
            value = getattr(settings, f.name)
        elif f.default is not dataclasses.MISSING:
            value = f.default
        elif f.default_factory is not dataclasses.MISSING:
            value = f.default_factory()
        else:
            value = dataclasses.MISSING
        rows.append(SettingDoc(f.name, _type_name(f.type), value, docs.get(f.name, "")))
    return rows


def format_settings(rows: list[SettingDoc], width: int = 100) -> str:
    """``rows`` as text: ``name = value  (type)``, then the description indented, per field."""
    out = []
    for r in rows:
        value = "(required)" if r.value is dataclasses.MISSING else repr(r.value)
        out.append(f"{r.name} = {value}  ({r.type})")
        if r.doc:
            out.append(textwrap.fill(r.doc, width=width, initial_indent="    ",
                                     subsequent_indent="    "))
    return "\n".join(out)
