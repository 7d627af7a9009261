"""One shape for every registry of the package: training methods, attacks, sweep trial kinds,
POMDP solvers.

A :class:`Registry` is a ``dict`` from name to thing with three more methods: ``register(name,
thing)`` (refusing a taken name unless ``replace``), ``get(name)`` (the thing, or a
``ValueError`` naming the closest registered names; ``get(name, default)`` is ``dict.get``) and
``names()`` (in registration order)::

    >>> r = Registry("colour")
    >>> r.register("red", 1)
    1
    >>> r.get("rde")
    Traceback (most recent call last):
    ...
    ValueError: unknown colour 'rde'; did you mean red? (known: red)
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any, TypeVar

from .checks import did_you_mean

__all__ = ["Registry"]

T = TypeVar("T")
_NO_DEFAULT = object()


class Registry(dict):
    """Name -> thing, in registration order.

    Parameters
    ----------
    what : str
        What the things are, for messages (``"attack"``, ``"method"``).
    listed : callable, optional
        The names an "unknown name" message lists (default :meth:`names`), e.g. in a display
        order of the registry's own.
    """

    def __init__(self, what: str, items: Iterable[tuple[str, Any]] = (),
                 listed: Callable[[], Iterable[str]] | None = None) -> None:
        super().__init__(items)
        self.what = what
        self._listed = listed

    def register(self, name: str, thing: T, replace: bool = False) -> T:
        """Add ``thing`` as ``name`` and return it; ``ValueError`` if ``name`` is taken (unless
        ``replace``)."""
        if not isinstance(name, str) or not name:
            raise ValueError(f"a {self.what} needs a non-empty name, got {name!r}")
        if name in self and not replace:
            raise ValueError(f"{self.what} {name!r} is already registered (replace=True "
                             f"redefines it)")
        self[name] = thing
        return thing

    def get(self, name: str, default: Any = _NO_DEFAULT) -> Any:
        """The thing registered as ``name``; without ``default``, ``ValueError`` with the closest
        names when there is none (with ``default``: ``dict.get``)."""
        if name in self:
            return self[name]
        if default is not _NO_DEFAULT:
            return default
        listed = list(self._listed() if self._listed else self.names())
        raise ValueError(f"unknown {self.what} {name!r}{did_you_mean(name, self)} "
                         f"(known: {', '.join(listed)})")

    def names(self) -> tuple[str, ...]:
        """The registered names, in registration order."""
        return tuple(self)
