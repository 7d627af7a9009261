"""Command-line conventions shared by every ``samdp.deep`` command, and the one check of settings.

``--set KEY=VALUE`` is repeatable and multi-valued: ``--set a=1 b=2 --set c=3`` keeps all three
(:func:`add_set_argument`, :func:`split_assignments`). Every value, whether it comes from
``--set`` (a string), a ``--config`` file (YAML or JSON) or a Python mapping given to a library
function, goes through :func:`coerce_fields`: an unknown key fails with the closest known names
("did you mean ..."), and each value is converted to its field's type or refused, before any
work starts. The conversion rules, by the field's annotated type:

- ``bool``: ``True``/``False``, the integers 0 and 1, or one of the strings ``true, yes, on, 1``
  and ``false, no, off, 0`` (any case);
- ``int``: an integer, or a float or number string with an integral value (``2e6``); ``2.5`` is
  refused;
- ``float``: any number, or a number string (``1e-4``: YAML 1.1 reads it as a string);
- ``str``: a string;
- ``tuple[int, ...]``: a list of integers or a string ``"64,64"``;
- ``X | None``: also ``None`` or the strings ``none`` and ``null``;
- a dataclass: an instance, or a mapping checked by these same rules field by field.

Range checks (``epochs >= 1``, ...) stay with the settings class (its ``__post_init__``).
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import math
import re
import types
import typing
from collections.abc import Mapping
from typing import Any

from samdp.checks import did_you_mean

__all__ = ["add_set_argument", "split_assignments", "check_keys", "coerce_fields",
           "coerce_value", "load_yaml", "plain_text"]

_TRUE = ("true", "yes", "on", "1")
_FALSE = ("false", "no", "off", "0")


_ROLE = re.compile(r":(?:mod|func|class|meth|attr|data|obj|exc):`(~?)([^`]+)`")


def plain_text(doc: str | None) -> str:
    """A docstring as ``--help`` text: reST roles and double backticks removed, ``::`` -> ``:``.

    ``:func:`samdp.deep.train_agent``` becomes ``samdp.deep.train_agent`` (with ``~``, its last
    part); ````code```` becomes ``code``.
    """
    text = doc or ""
    text = _ROLE.sub(lambda m: m.group(2).rsplit(".", 1)[-1] if m.group(1) else m.group(2), text)
    return text.replace("``", "").replace("::\n", ":\n")


def add_set_argument(parser: argparse.ArgumentParser | Any, help: str) -> None:
    """Add ``--set KEY=VALUE [KEY=VALUE ...]`` (repeatable, every value kept) to ``parser``."""
    parser.add_argument("--set", action="extend", nargs="+", default=[], metavar="KEY=VALUE",
                        help=f"{help}; repeatable and multi-valued: --set a=1 b=2 --set c=3")


def split_assignments(items: list[str], where: str = "--set") -> dict[str, str]:
    """``["key=value", ...]`` -> ``{key: value}`` (strings; a later repeat of a key wins).

    Raises
    ------
    ValueError
        For an item without ``=`` or with an empty key.
    """
    out: dict[str, str] = {}
    for item in items:
        k, sep, v = item.partition("=")
        if not sep or not k.strip():
            raise ValueError(f"{where} expects KEY=VALUE, got {item!r}")
        out[k.strip()] = v.strip()
    return out


def check_keys(keys: Any, known: list[str], where: str, what: str = "key") -> None:
    """``ValueError`` naming the first of ``keys`` not in ``known``, with the closest matches."""
    for k in keys:
        if k not in known:
            raise ValueError(f"unknown {what} {k!r} in {where}{did_you_mean(k, known)} "
                             f"(known: {', '.join(known)})")


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


_EXPECTED = {bool: "a boolean", int: "an integer", float: "a number", str: "a string",
             type(None): "none"}


def _name(tp: Any) -> str:
    return _EXPECTED.get(tp) or getattr(tp, "__name__", None) or str(tp).replace("typing.", "")


def coerce_value(tp: Any, value: Any, key: str, where: str) -> Any:
    """``value`` converted to type ``tp`` by the rules of this module; ``ValueError`` otherwise."""
    def bad(expected: str) -> ValueError:
        return ValueError(f"{where}: {key}={value!r} is not {expected}")

    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if type(None) in args and (value is None or (isinstance(value, str)
                                                      and value.lower() in ("none", "null"))):
            return None
        for a in args:
            if a is not type(None):
                try:
                    return coerce_value(a, value, key, where)
                except ValueError:
                    pass
        raise bad(" or ".join(_name(a) for a in args))
    if tp is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, int) and value in (0, 1):
            return bool(value)
        if isinstance(value, str) and value.strip().lower() in _TRUE + _FALSE:
            return value.strip().lower() in _TRUE
        raise bad(f"a boolean ({'/'.join(_TRUE)} or {'/'.join(_FALSE)})")
    if tp is int:
        if isinstance(value, bool):
            raise bad("an integer")
        if isinstance(value, int):
            return value
        if isinstance(value, str):
            try:
                return int(value)
            except ValueError:
                try:
                    value = float(value)
                except ValueError:
                    raise bad("an integer") from None
        if isinstance(value, float) and math.isfinite(value) and value.is_integer():
            return int(value)
        raise bad("an integer")
    if tp is float:
        if isinstance(value, bool):
            raise bad("a number")
        if isinstance(value, int | float):
            return float(value)
        if isinstance(value, str):
            try:
                return float(value)
            except ValueError:
                raise bad("a number") from None
        raise bad("a number")
    if tp is str:
        if isinstance(value, str):
            return value
        raise bad("a string")
    if origin is tuple:
        args = typing.get_args(tp)
        item = args[0] if args else Any
        if isinstance(value, str):
            value = [x for x in value.strip("()[] ").split(",") if x.strip()]
        if not isinstance(value, list | tuple):
            raise bad(f"a list of {_name(item)}")
        return tuple(coerce_value(item, x.strip() if isinstance(x, str) else x, key, where)
                     for x in value)
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        if isinstance(value, tp):
            return value
        if isinstance(value, Mapping):
            return tp(**coerce_fields(tp, value, f"{where}: {key}"))
        raise bad(f"a {tp.__name__} or a mapping of its fields")
    return value


def coerce_fields(cls: type, values: Mapping[str, Any], where: str,
                  what: str = "setting") -> dict[str, Any]:
    """Check ``values`` against the fields of dataclass ``cls`` and convert them to their types.

    Parameters
    ----------
    cls : type
        A dataclass (a training config or an attack's settings class).
    values : mapping of str -> Any
        Strings (from ``--set``) or parsed values (from a config file or Python).
    where : str
        Where the values come from, for messages (``"--set"``, ``"--config run.yaml"``).
    what : str
        What a key is called in messages (``"config key"``, ``"setting"``).

    Returns
    -------
    dict
        The converted values, same keys.

    Raises
    ------
    ValueError
        For an unknown key (with close matches) or a value of the wrong type.
    """
    names = [f.name for f in dataclasses.fields(cls)]
    check_keys(values, names, where, what=what)
    hints = _hints(cls)
    return {k: coerce_value(hints.get(k, Any), v, k, where) for k, v in values.items()}


#: YAML 1.2's float syntax (YAML 1.1, which PyYAML follows, needs a dot: it reads 1e-4 as a string).
_FLOAT = re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                    |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                    |[-+]?\.(?:inf|Inf|INF)
                    |\.(?:nan|NaN|NAN))$""", re.X)


@functools.lru_cache(maxsize=1)
def _loader() -> type:
    import yaml

    class Loader(yaml.SafeLoader):
        """SafeLoader that also reads ``1e-4`` (no dot) as a float."""

    Loader.yaml_implicit_resolvers = {k: list(v) for k, v in
                                      yaml.SafeLoader.yaml_implicit_resolvers.items()}
    Loader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT, list("-+0123456789."))
    return Loader


def load_yaml(text: str) -> Any:
    """``yaml.safe_load`` that reads numbers like ``1e-4`` as numbers, as JSON does.

    Raises
    ------
    ValueError
        (``yaml.YAMLError``) for text that is not YAML.
    """
    import yaml

    try:
        return yaml.load(text, Loader=_loader())  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as e:
        raise ValueError(f"not valid YAML: {e}") from None
