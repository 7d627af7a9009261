"""The one check of the values a user gives the commands and the library entry points.

``--steps``, ``--eps``, ``--episodes``, ``--threads``, ``--seed`` and the like mean the same thing
in every command (``train``, ``attack``, ``evaluate``, sweeps, figure scripts) and in the library
functions behind them, so they are checked by the same rules, here, before any work starts:

>>> check_values({"--steps": 1000, "--eps": 0.075})
{'--steps': 1000, '--eps': 0.075}
>>> check_value("--steps", 0)
Traceback (most recent call last):
...
ValueError: --steps must be an integer >= 1 (environment steps), got 0

A name is looked up without its leading dashes and with ``-`` read as ``_`` (``--max-steps`` and
``max_steps`` are the same rule), and the message uses the name as given: the commands pass
option names (``--steps``), the library its parameter names (``steps``). ``None`` means "not
given" and always passes. No torch here: ``gridworld/`` uses it too.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

__all__ = ["Rule", "RULES", "check_value", "check_values", "check_progress", "did_you_mean"]


def did_you_mean(word: Any, known: Iterable[Any], n: int = 3) -> str:
    """``"; did you mean X or Y?"`` for the (at most ``n``) closest of ``known`` to ``word``
    (difflib), else ``""``: the one suggestion of every "unknown name" message.

    >>> did_you_mean("mda", ["mad", "random"])
    '; did you mean mad?'
    """
    close = difflib.get_close_matches(str(word), [str(k) for k in known], n=n)
    return f"; did you mean {' or '.join(close)}?" if close else ""


@dataclass(frozen=True)
class Rule:
    """What one value must be.

    Attributes
    ----------
    kind : type
        ``int`` or ``float`` (a bool is neither; an int is a float).
    minimum : float
        The smallest value allowed.
    strict : bool
        ``minimum`` itself is not allowed (``> minimum``).
    meaning : str
        What the value is, for the message.
    """

    kind: type
    minimum: float
    strict: bool = False
    meaning: str = ""

    def text(self) -> str:
        """``"an integer >= 1 (environment steps)"``."""
        what = "an integer" if self.kind is int else "a finite number"
        op = ">" if self.strict else ">="
        low = int(self.minimum) if float(self.minimum).is_integer() else self.minimum
        return f"{what} {op} {low}" + (f" ({self.meaning})" if self.meaning else "")


#: name (no dashes, ``_`` for ``-``) -> rule
RULES: dict[str, Rule] = {
    "steps": Rule(int, 1, meaning="environment steps"),
    "total_steps": Rule(int, 1, meaning="environment steps"),
    "episodes": Rule(int, 1, meaning="episodes"),
    "threads": Rule(int, 1, meaning="threads"),
    "seed": Rule(int, 0, meaning="a random seed"),
    "eps": Rule(float, 0, meaning="an l_inf radius"),
    "max_steps": Rule(int, 1, meaning="a time limit in steps"),
    "batch": Rule(int, 1, meaning="episodes run in lockstep"),
    "grid_limit": Rule(int, 1, meaning="grid points"),
    "workers": Rule(int, 0, meaning="parallel trials, 0 = in this process"),
    "time_limit": Rule(float, 0, strict=True, meaning="seconds"),
    "rounds": Rule(int, 0, meaning="rounds"),
    "max_iter": Rule(int, 1, meaning="iterations"),
}


def _key(name: str) -> str:
    return name.lstrip("-").replace("-", "_")


def check_value(name: str, value: Any) -> Any:
    """``value`` if it passes the rule of ``name`` (:data:`RULES`), else ``ValueError`` naming
    ``name``, the rule and the value. ``None`` passes; an unknown name is a programming error
    (``KeyError``)."""
    rule = RULES[_key(name)]
    if value is None:
        return None
    bad = ValueError(f"{name} must be {rule.text()}, got {value!r}")
    if isinstance(value, bool):
        raise bad
    if rule.kind is int:
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        if not isinstance(value, int) and not hasattr(value, "__index__"):
            raise bad
        value = int(value)
    else:
        try:
            x = float(value)
        except (TypeError, ValueError):
            raise bad from None
        if not math.isfinite(x):
            raise bad
    if value < rule.minimum or (rule.strict and value == rule.minimum):
        raise bad
    return value


def check_values(values: Mapping[str, Any]) -> dict[str, Any]:
    """Every ``name: value`` of ``values`` through :func:`check_value` (the first failure
    raises); returns them, checked."""
    return {k: check_value(k, v) for k, v in values.items()}


def check_progress(progress: Any) -> Any:
    """``progress`` if it follows the package-wide rule (ARCHITECTURE.md): True (progress shown on
    standard error), a callable (it receives each progress record), False or None (silent);
    ``ValueError`` otherwise."""
    if progress is None or isinstance(progress, bool) or callable(progress):
        return progress
    raise ValueError(f"progress must be True, False or a callable receiving each progress "
                     f"record, got {progress!r}")
