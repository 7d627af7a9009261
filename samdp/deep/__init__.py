"""Deep half of samdp: PPO (MLP and LSTM) on Gymnasium MuJoCo, attacks and robust training.

Needs the ``[deep]`` extra (torch, gymnasium[mujoco]). Submodules are imported when first used, so
``import samdp.deep`` is cheap; ``samdp.deep.load_agent`` imports torch.

Entry points: ``python -m samdp.deep.train``, ``python -m samdp.deep.evaluate``. Outside policies
(Stable-Baselines3, torch modules, callables): ``samdp.deep.evaluate_robustness``,
``samdp.deep.ObservationAttack``, ``samdp.deep.as_victim``.
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = ["load_agent", "save_agent", "Agent", "Policy", "PPOConfig", "PPOTrainer",
           "run_episodes", "make_vec_env", "register_method", "MethodSpec", "ObservationAttack",
           "evaluate_robustness", "as_victim"]

_LAZY = {
    "load_agent": "samdp.deep.policy",
    "save_agent": "samdp.deep.policy",
    "Agent": "samdp.deep.policy",
    "Policy": "samdp.deep.policy",
    "PPOConfig": "samdp.deep.config",
    "PPOTrainer": "samdp.deep.ppo",
    "run_episodes": "samdp.deep.evaluate",
    "make_vec_env": "samdp.deep.envs",
    "register_method": "samdp.deep.methods",
    "MethodSpec": "samdp.deep.methods",
    "ObservationAttack": "samdp.deep.wrappers",
    "evaluate_robustness": "samdp.deep.robustness",
    "as_victim": "samdp.deep.agents",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'samdp.deep' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
