"""What a victim offers the attacks, and the check that it offers what an attack needs.

Every attack declares its needs in its registry entry (``AttackEntry.needs``: names of
:class:`Capabilities` fields) and calls :func:`require` on its victim; the victims
(:mod:`samdp.deep.agents.outside`, :class:`samdp.deep.agents.agent.Agent`) describe themselves with a
``capabilities`` attribute. The protocol lives with the attacks, so that the attacks do not
import the victims' module.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

__all__ = ["Capabilities", "MissingCapability", "capabilities_of", "describe_victim", "require",
           "supported_attacks"]


@dataclass(frozen=True)
class Capabilities:
    """What a victim offers the attacks.

    Attributes
    ----------
    action_gradients : bool
        ``policy_mean`` is a differentiable torch function of the observation.
    value_function : bool
        ``value`` is a differentiable torch value function of the observation.
    recurrent : bool
        The policy keeps a recurrent state (``initial_state`` is not None).
    stochastic : bool
        A Gaussian policy with a state-independent std (``policy_std``); without it ``policy_std``
        returns ones (MAD then weighs the action dimensions equally).
    """

    action_gradients: bool
    value_function: bool
    recurrent: bool
    stochastic: bool


_WORDS = {"action_gradients": "gradients of the action with respect to the observation "
                              "(a differentiable torch policy)",
          "value_function": "a differentiable value function V(s)",
          "stochastic": "a stochastic Gaussian policy with a state-independent std (to sample "
                        "the transitions it learns from)",
          "recurrent": "a recurrent state"}

class MissingCapability(ValueError):
    """An attack was asked to run on a victim that lacks what it needs."""


def capabilities_of(victim: Any) -> Capabilities:
    """``victim.capabilities``; an object without one (our :class:`~samdp.deep.agents.agent.Agent`, or any
    object with the Agent's interface) is a white box: gradients, value, Gaussian std."""
    caps = getattr(victim, "capabilities", None)
    if isinstance(caps, Capabilities):
        return caps
    return Capabilities(True, True, bool(getattr(victim, "recurrent", False)), True)


def describe_victim(victim: Any) -> str:
    """The victim's ``meta['source']``, else its type's name (for messages)."""
    return str((getattr(victim, "meta", None) or {}).get("source") or type(victim).__name__)


def supported_attacks(victim: Any) -> list[str]:
    """Names of the registered attacks (registry order) whose needs ``victim`` meets."""
    from samdp.deep.attacks.attack_registry import attack_names, get_attack

    caps = capabilities_of(victim)
    return [n for n in attack_names() if all(getattr(caps, c) for c in get_attack(n).needs)]


def require(victim: Any, attack_name: str) -> None:
    """Raise :class:`MissingCapability` (a ``ValueError``) if ``victim`` lacks what attack
    ``attack_name`` needs (its registry entry's ``needs``); the message names the attack, what is
    missing, and the attacks the victim does support."""
    from samdp.deep.attacks.attack_registry import get_attack

    caps = capabilities_of(victim)
    missing = [c for c in get_attack(attack_name).needs if not getattr(caps, c)]
    if missing:
        raise MissingCapability(
            f"attack {attack_name!r} needs {' and '.join(_WORDS[c] for c in missing)}, which the "
            f"victim ({describe_victim(victim)}) does not offer; attacks it supports: "
            f"{', '.join(supported_attacks(victim))}")
