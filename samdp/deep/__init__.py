"""Deep half of samdp: PPO (MLP and LSTM) on Gymnasium MuJoCo, attacks and robust training.

Needs the ``[deep]`` extra (torch, gymnasium[mujoco]). Submodules are imported when first used, so
``import samdp.deep`` is cheap; ``samdp.deep.load_agent`` imports torch.

Library calls: ``from samdp.deep import resolve_config, train_agent, load_agent`` (training and
loading agents), ``run_episodes``, ``run_attack``, ``run_attack_suite``, ``make_vec_env``,
``register_method``; the attacks are listed in ``samdp.deep.attacks.REGISTRY`` (``from samdp.deep
import REGISTRY, register_attack, AttackEntry`` to add one). Commands (thin layers over them):
``python -m samdp.deep.train``, ``python -m samdp.deep.evaluate``, ``python -m samdp.deep.attack``,
``python -m samdp.deep.sweep``. Outside
policies (Stable-Baselines3, torch modules, callables): ``evaluate_robustness``,
``ObservationAttack``, ``as_victim``.
"""

from __future__ import annotations

import importlib
from typing import Any

from samdp.cli import check_extra

check_extra()  # python -m samdp.deep.* without the [deep] extra: one line saying what to install

__all__ = ["load_agent", "save_agent", "Agent", "Policy", "PPOConfig", "PPOTrainer",
           "run_episodes", "make_vec_env", "register_method", "MethodSpec", "run_attack",
           "run_attack_suite", "AttackResult", "REGISTRY", "AttackEntry", "register_attack",
           "attack_names", "resolve_config", "train_agent", "ObservationAttack",
           "evaluate_robustness", "RobustnessResult", "SuiteResult", "as_victim"]

_LAZY = {
    "load_agent": "samdp.deep.agents.agent",
    "save_agent": "samdp.deep.agents.agent",
    "Agent": "samdp.deep.agents.agent",
    "Policy": "samdp.deep.agents.agent",
    "PPOConfig": "samdp.deep.engine.config",
    "PPOTrainer": "samdp.deep.engine.ppo",
    "run_episodes": "samdp.deep.workflows.episodes",
    "run_attack": "samdp.deep.workflows.attack_run",
    "AttackResult": "samdp.deep.workflows.attack_run",
    "run_attack_suite": "samdp.deep.workflows.attack_suite",
    "REGISTRY": "samdp.deep.attacks",
    "AttackEntry": "samdp.deep.attacks",
    "register_attack": "samdp.deep.attacks",
    "attack_names": "samdp.deep.attacks",
    "make_vec_env": "samdp.deep.envs.vector",
    "register_method": "samdp.deep.methods",
    "MethodSpec": "samdp.deep.methods",
    "resolve_config": "samdp.deep.workflows.training",
    "train_agent": "samdp.deep.workflows.training",
    "ObservationAttack": "samdp.deep.workflows.wrappers",
    "evaluate_robustness": "samdp.deep.workflows.robustness_eval",
    "RobustnessResult": "samdp.deep.workflows.robustness_eval",
    "SuiteResult": "samdp.deep.workflows.attack_suite",
    "as_victim": "samdp.deep.agents.adapters",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'samdp.deep' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
