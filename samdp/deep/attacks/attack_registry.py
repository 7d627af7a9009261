"""The one list of attacks: ``REGISTRY`` (name -> :class:`AttackEntry`), filled by the attack modules.

Each attack module registers one entry at import (``register_attack(AttackEntry(...))`` at its end);
importing :mod:`samdp.deep.attacks` imports them all. :func:`attack_names` lists them in the order
of the paper's Table 1 columns (critic, random, mad, snooping, rs, optimal, paad). The attack
CLI's choices, ``evaluate --attacks all``, the attack suite, the sweep spec's validation and the
tables all read it, so a new attack is one module plus its registration::

    from samdp.deep.attacks import AttackEntry, register_attack

    register_attack(AttackEntry(name="noise", label="Noise", build=lambda ctx: MyAttack(ctx.eps)))

An entry says how its attack is trained (:data:`TRAINING`): ``"none"`` (built directly: random,
critic, mad), ``"fitted"`` (fitted on the agent's own data first: rs, snooping) or ``"rl"`` (an
adversary trained by RL against the agent: optimal, paad).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import Any

from samdp.checks import did_you_mean
from samdp.registry import Registry

__all__ = ["TRAINING", "AttackEntry", "BuildContext", "REGISTRY", "register_attack", "get_attack",
           "attack_names", "parse_attacks", "did_you_mean"]

#: How an attack is trained before use: not at all, fitted on the agent's data, or by RL.
TRAINING = ("none", "fitted", "rl")


def _quiet(msg: str) -> None:
    pass


@dataclass(frozen=True)
class BuildContext:
    """What an entry's ``build`` receives.

    Attributes
    ----------
    agent : samdp.deep.agents.agent.Agent
        The attacked agent.
    eps : float
        l_inf radius, normalised units.
    settings : dataclass instance or None
        The attack's settings (:meth:`AttackEntry.make_settings`); None for an attack without.
    seed : int
        Seed of the attack (and of what it trains).
    out_dir : Path or None
        Where trained pieces are saved (None: not saved).
    cache : dict
        Shared between the points of one grid (Robust Sarsa collects its data once).
    log : callable
        ``str -> None``, progress messages.
    progress : bool or callable
        While an RL-trained attack trains: True shows a progress bar, a callable receives each
        training record (``steps``, ``victim_return``, ``fps``, ...), False logs a line now and
        then.
    """

    agent: Any
    eps: float
    settings: Any = None
    seed: int = 0
    out_dir: Path | None = None
    cache: dict = field(default_factory=dict)
    log: Callable[[str], None] = _quiet
    progress: bool | Callable[[dict], None] = False

    @property
    def env_id(self) -> str | None:
        """The agent's environment (``agent.meta["env_id"]``)."""
        return self.agent.meta.get("env_id")


@dataclass(frozen=True)
class AttackEntry:
    """One attack of the registry.

    Attributes
    ----------
    name : str
        What ``--attack`` and ``--attacks`` accept.
    label : str
        Table column header (plain text; curly quotes become LaTeX quotes in ``.tex`` output).
    build : callable
        ``BuildContext -> Attack``: constructs the attack, training what it needs first.
    settings : type or None
        Frozen dataclass of the attack's settings (``--set KEY=VALUE`` keys), or None.
    training : str
        One of :data:`TRAINING`.
    budget_field : str or None
        The settings field that a training budget in environment steps (``--steps``) sets, or
        None when the attack takes no such budget.
    budget_unit : int
        Environment steps per unit of ``budget_field`` (Robust Sarsa: 2048 per iteration).
    grid : tuple of dict
        The attack's hyperparameter scan (one settings-override dict per point; empty: none).
    needs : tuple of str
        What the attack needs of its victim: fields of
        :class:`samdp.deep.attacks.capabilities.Capabilities` (``"action_gradients"``, ``"value_function"``,
        ``"stochastic"``, ``"recurrent"``); a victim without one is refused with a message naming
        the attack and what is missing (:func:`samdp.deep.attacks.capabilities.require`).
    memoryless_equivalent : str or None
        The attack this one equals on a victim without recurrent state (a memory-aware variant's
        base attack): ``"all"`` then runs only the base attack on such a victim.
    column : int
        Position among the attacks (lower first): the order of :func:`attack_names`, of
        ``--attacks all`` and of the table columns; ties keep the registration order. The
        shipped attacks use 10 .. 70 (the paper's Table 1 order); the default puts a new attack
        after them.
    """

    name: str
    label: str
    build: Callable[[BuildContext], Any]
    settings: type | None = None
    training: str = "none"
    budget_field: str | None = None
    budget_unit: int = 1
    grid: tuple[dict[str, Any], ...] = ()
    needs: tuple[str, ...] = ()
    memoryless_equivalent: str | None = None
    column: int = 100

    def __post_init__(self) -> None:
        if not self.name or not isinstance(self.name, str) or "," in self.name \
                or self.name == "all":
            raise ValueError(f"an attack name must be a non-empty string without commas and not "
                             f"'all', got {self.name!r}")
        if self.training not in TRAINING:
            raise ValueError(f"attack {self.name!r}: training must be one of {TRAINING}, got "
                             f"{self.training!r}")
        if self.settings is not None and not is_dataclass(self.settings):
            raise ValueError(f"attack {self.name!r}: settings must be a dataclass, got "
                             f"{self.settings!r}")
        known = self.setting_names()
        if self.budget_field is not None and self.budget_field not in known:
            raise ValueError(f"attack {self.name!r}: budget_field {self.budget_field!r} is not a "
                             f"settings field ({', '.join(known) or 'no settings'})")
        from samdp.deep.attacks.capabilities import Capabilities

        unknown = sorted(set(self.needs) - {f.name for f in fields(Capabilities)})
        if unknown:
            raise ValueError(f"attack {self.name!r}: unknown needs {unknown} (known: "
                             f"{', '.join(f.name for f in fields(Capabilities))})")
        if self.memoryless_equivalent == self.name:
            raise ValueError(f"attack {self.name!r}: memoryless_equivalent names the attack itself")
        if self.budget_unit < 1:
            raise ValueError(f"attack {self.name!r}: budget_unit must be >= 1")
        for point in self.grid:
            self.check_overrides(point)

    @property
    def trained(self) -> bool:
        """Whether the attack trains something before use (``training != "none"``)."""
        return self.training != "none"

    def setting_names(self) -> tuple[str, ...]:
        """The fields of :attr:`settings` (empty without settings)."""
        return tuple(f.name for f in fields(self.settings)) if self.settings is not None else ()

    def check_overrides(self, overrides: dict[str, Any]) -> None:
        """``ValueError`` naming each unknown settings key (with the closest known ones)."""
        known = self.setting_names()
        bad = sorted(set(overrides) - set(known))
        if not bad:
            return
        if not known:
            raise ValueError(f"attack {self.name!r} takes no settings, got {bad}")
        hints = "".join(did_you_mean(b, known) for b in bad)
        raise ValueError(f"unknown setting(s) {bad} for attack {self.name!r}{hints} "
                         f"(known: {', '.join(known)})")

    def budget_overrides(self, steps: int | None) -> dict[str, Any]:
        """The settings a budget of ``steps`` environment steps sets (empty for None or an attack
        without a budget field)."""
        if steps is None or self.budget_field is None:
            return {}
        return {self.budget_field: max(1, int(steps) // self.budget_unit)}

    def make_settings(self, overrides: dict[str, Any] | None = None,
                      steps: int | None = None) -> Any:
        """The settings object: defaults, then the budget ``steps``, then ``overrides`` (which win
        over the budget). ``ValueError`` on an unknown key or a value the settings reject."""
        ov = dict(overrides or {})
        self.check_overrides(ov)
        if self.settings is None:
            return None
        try:
            return self.settings(**{**self.budget_overrides(steps), **ov})
        except TypeError as e:
            raise ValueError(f"attack {self.name!r}: bad settings {ov}: {e}") from None

    def grid_points(self, limit: int | None = None) -> list[dict[str, Any]]:
        """The scan's override dicts (``[{}]`` for an attack without a grid); the first
        ``limit`` only when given."""
        pts = [dict(p) for p in self.grid] or [{}]
        return pts[:limit] if limit else pts

    def grid_subset(self, n: int) -> list[dict[str, Any]]:
        """``n`` evenly spaced points of the scan (first and last included; all for ``n`` at
        least the scan's size), a reduced scan."""
        pts = self.grid_points()
        n = min(max(int(n), 1), len(pts))
        idx = sorted({round(i * (len(pts) - 1) / max(n - 1, 1)) for i in range(n)})
        return [pts[i] for i in idx]


#: name -> entry, in registration order (:func:`attack_names` gives the column order; a
#: :class:`samdp.registry.Registry`).
REGISTRY: Registry = Registry("attack", listed=lambda: attack_names())


def register_attack(entry: AttackEntry, replace: bool = False) -> AttackEntry:
    """Add ``entry`` to :data:`REGISTRY` and return it; ``ValueError`` if the name is taken (pass
    ``replace=True`` to redefine an attack)."""
    if not isinstance(entry, AttackEntry):
        raise ValueError(f"register_attack needs an AttackEntry, got {type(entry).__name__}")
    return REGISTRY.register(entry.name, entry, replace)


def get_attack(name: str) -> AttackEntry:
    """The entry of attack ``name``; ``ValueError`` with the closest names if unknown."""
    return REGISTRY.get(name)


def attack_names(trained: bool | str | None = None) -> tuple[str, ...]:
    """Registered names, ordered by :attr:`AttackEntry.column` (then registration).

    ``trained``: None, every attack; True / False, those that do / do not train something; one of
    :data:`TRAINING` (``"none"``, ``"fitted"``, ``"rl"``), those trained that way.
    """
    if not (trained is None or isinstance(trained, bool) or trained in TRAINING):
        raise ValueError(f"trained must be None, a bool or one of {TRAINING}, got {trained!r}")
    entries = sorted(REGISTRY.values(), key=lambda e: e.column)  # stable: ties by registration
    return tuple(e.name for e in entries
                 if trained is None or (e.trained == trained if isinstance(trained, bool)
                                        else e.training == trained))


def parse_attacks(spec: str | Sequence[str]) -> list[str]:
    """``"all"`` or a comma-separated list (or a list) of names -> validated list of names."""
    items = spec.split(",") if isinstance(spec, str) else list(spec)
    items = [x.strip() for x in items if x.strip()]
    if items == ["all"]:
        return list(attack_names())
    if not items:
        raise ValueError("no attack named; give 'all' or a comma-separated list of names")
    for x in items:
        get_attack(x)
    return items

