"""Attacks on state observations: one module per attack, one :class:`Attack` protocol, one registry.

Every attack perturbs the agent's NORMALISED observation inside the l_inf ball of radius ``eps``
(normalised units; per-environment defaults :data:`DEFAULT_EPS`) through the one projection
:func:`project_linf`. Each attack module registers itself in :data:`REGISTRY`
(:mod:`.attack_registry`); ``attack_names()`` lists them, and each entry says how the attack is built,
trained, budgeted, scanned and labelled in tables. Importing this package registers the shipped
attacks: ``random`` (:mod:`.random_noise`), ``critic``, ``mad``, ``rs`` (:mod:`.robust_sarsa`),
``snooping``, ``optimal`` and ``paad`` (:mod:`.optimal`, :mod:`.paad`), and their white-box
versions against agents with memory, ``optimal-memory`` and ``paad-memory`` (the adversary sees
the agent's LSTM state; :mod:`.adversary_env`).

Running an attack by name: ``from samdp.deep import run_attack`` (:mod:`samdp.deep.workflows.attack_run`);
every attack on one agent: :mod:`samdp.deep.workflows.attack_suite`.
"""

from samdp.deep.attacks.adversary_env import AdversaryEnv, adversary_env_fn
from samdp.deep.attacks.attack_registry import (
    REGISTRY,
    TRAINING,
    AttackEntry,
    BuildContext,
    attack_names,
    get_attack,
    parse_attacks,
    register_attack,
)
from samdp.deep.attacks.critic import CriticAttack, CriticSettings
from samdp.deep.attacks.mad import MADAttack, MADSettings
from samdp.deep.attacks.optimal import (
    AdversarySettings,
    AdversaryTrainingResult,
    OptimalAttack,
    adversary_grid,
    train_adversary,
)
from samdp.deep.attacks.paad import PAADAttack, paad_actor
from samdp.deep.attacks.projection import project_linf
from samdp.deep.attacks.protocol import DEFAULT_EPS, Attack, BaseAttack, default_eps
from samdp.deep.attacks.random_noise import RandomAttack
from samdp.deep.attacks.robust_sarsa import (
    RS_GRID,
    RSAttack,
    RSSettings,
    collect_sarsa_data,
    train_robust_sarsa,
)
from samdp.deep.attacks.snooping import SnoopingAttack, SnoopingSettings, fit_imitator, record_episodes

__all__ = [
    "REGISTRY", "TRAINING", "AttackEntry", "BuildContext", "attack_names", "get_attack",
    "parse_attacks", "register_attack",
    "Attack", "BaseAttack", "DEFAULT_EPS", "default_eps",
    "project_linf", "RandomAttack", "CriticAttack", "CriticSettings", "MADAttack", "MADSettings",
    "RSAttack", "RSSettings", "RS_GRID", "collect_sarsa_data", "train_robust_sarsa",
    "SnoopingAttack", "SnoopingSettings", "record_episodes", "fit_imitator",
    "OptimalAttack", "AdversarySettings", "AdversaryTrainingResult", "train_adversary",
    "adversary_grid", "PAADAttack", "paad_actor", "AdversaryEnv", "adversary_env_fn",
]
