"""Registry of training methods for ``python -m samdp.deep.train --method NAME``.

A method is a trainer class (``"module:Class"``, imported only when used) plus config overrides.
Later methods (``atla-ppo``, ``sa-ppo``, ...) add one entry to :data:`BUILTIN` (or call
:func:`register_method` from their own module) with a trainer that subclasses
:class:`samdp.deep.engine.ppo.PPOTrainer` and, if it needs more settings, a config dataclass that
subclasses :class:`samdp.deep.engine.config.PPOConfig` (named by the trainer's ``config_cls``).

Trainer interface used by the CLI: ``Trainer(config)``, ``config_cls`` (class attribute),
``iterate() -> dict`` (one iteration; returns scalar stats), ``steps``, ``iteration``,
``state_dict()`` / ``load_state_dict(d)`` (full training state), ``agent()`` (a
:class:`samdp.deep.agents.agent.Agent` snapshot) and ``close()``.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from typing import Any

from samdp.registry import Registry

__all__ = ["MethodSpec", "BUILTIN", "METHODS", "register_method", "get_method", "method_names",
           "with_network"]


@dataclass(frozen=True)
class MethodSpec:
    """One training method.

    Attributes
    ----------
    name : str
        CLI name (``--method``) and the ``<method>`` of preset file names.
    trainer : str
        ``"module:Class"`` of the trainer, imported lazily.
    overrides : dict
        Config values this method fixes before presets apply (e.g. ``{"network": "lstm"}``).
    description : str
        One line for ``--help``.
    label : str
        Its name in tables and figures (the paper's row label); default ``name``.
    """

    name: str
    trainer: str
    overrides: dict[str, Any] = field(default_factory=dict)
    description: str = ""
    label: str = ""

    def __post_init__(self) -> None:
        if not self.label:
            object.__setattr__(self, "label", self.name)

    def load_trainer(self) -> type:
        mod, cls = self.trainer.split(":")
        return getattr(importlib.import_module(mod), cls)


BUILTIN: dict[str, MethodSpec] = {
    "ppo": MethodSpec("ppo", "samdp.deep.engine.ppo:PPOTrainer", {"network": "mlp"},
                      "PPO, 64-64 tanh MLP policy and value", label="PPO (vanilla)"),
    "ppo-lstm": MethodSpec("ppo-lstm", "samdp.deep.engine.ppo:PPOTrainer", {"network": "lstm"},
                           "PPO, LSTM policy and value (truncated BPTT)", label="PPO (LSTM)"),
    # robust training (samdp/deep/methods/atla_ppo.py, pa_atla_ppo.py, sa_ppo.py,
    # pattanaik.py, wocar.py)
    "atla-ppo": MethodSpec("atla-ppo", "samdp.deep.methods.atla_ppo:ATLATrainer",
                           {"network": "mlp", "kappa": 0.0},
                           "ATLA: PPO agent alternating with a learned PPO adversary (MLP)",
                           label="ATLA-PPO (MLP)"),
    "atla-ppo-lstm": MethodSpec("atla-ppo-lstm", "samdp.deep.methods.atla_ppo:ATLATrainer",
                                {"network": "lstm", "kappa": 0.0},
                                "ATLA with LSTM agent and LSTM adversary", label="ATLA-PPO (LSTM)"),
    "atla-ppo-lstm-sa": MethodSpec("atla-ppo-lstm-sa", "samdp.deep.methods.atla_ppo:ATLATrainer",
                                   {"network": "lstm", "kappa": 0.3, "sa_method": "sgld",
                                    "sa_sgld_steps": 2},
                                   "ATLA (LSTM) + SA regulariser by SGLD",
                                   label="ATLA-PPO (LSTM) +SA Reg"),
    "pa-atla-ppo": MethodSpec("pa-atla-ppo", "samdp.deep.methods.pa_atla_ppo:PAATLATrainer",
                              {"network": "mlp", "kappa": 0.0},
                              "PA-ATLA: ATLA whose adversary is a learned PA-AD attacker (MLP)",
                              label="PA-ATLA-PPO"),
    "pa-atla-ppo-lstm": MethodSpec("pa-atla-ppo-lstm",
                                   "samdp.deep.methods.pa_atla_ppo:PAATLATrainer",
                                   {"network": "lstm", "kappa": 0.0},
                                   "PA-ATLA with LSTM agent and LSTM PA-AD director",
                                   label="PA-ATLA-PPO (LSTM)"),
    "pa-atla-ppo-sa": MethodSpec("pa-atla-ppo-sa", "samdp.deep.methods.pa_atla_ppo:PAATLATrainer",
                                 {"network": "mlp", "kappa": 0.3, "sa_method": "sgld",
                                  "sa_sgld_steps": 2},
                                 "PA-ATLA + SA regulariser: the released PA-ATLA-PPO's training "
                                 "(MLP)", label="PA-ATLA-PPO +SA Reg"),
    "pa-atla-ppo-lstm-sa": MethodSpec("pa-atla-ppo-lstm-sa",
                                      "samdp.deep.methods.pa_atla_ppo:PAATLATrainer",
                                      {"network": "lstm", "kappa": 0.3, "sa_method": "sgld",
                                       "sa_sgld_steps": 2},
                                      "PA-ATLA (LSTM) + SA regulariser by SGLD: the released "
                                      "PA-ATLA-PPO HalfCheetah agent's training",
                                      label="PA-ATLA-PPO (LSTM) +SA Reg"),
    "sa-ppo": MethodSpec("sa-ppo", "samdp.deep.methods.sa_ppo:SAPPOTrainer",
                         {"network": "mlp", "sa_method": "convex"},
                         "SA-PPO: PPO + SA regulariser by convex (CROWN-IBP) bounds (MLP)",
                         label="SA-PPO"),
    "pattanaik": MethodSpec("pattanaik", "samdp.deep.methods.pattanaik:PattanaikTrainer",
                            {"network": "mlp"},
                            "adversarial training on critic-attack observations (Pattanaik+18)",
                            label="Pattanaik et al."),
    "wocar-ppo": MethodSpec("wocar-ppo", "samdp.deep.methods.wocar:WocaRTrainer", {"network": "mlp"},
                            "WocaR-PPO: PPO + worst-attack critic in the advantage + SA regulariser",
                            label="WocaR-PPO"),
}

#: name -> :class:`MethodSpec` of every method, the built-in ones first (a
#: :class:`samdp.registry.Registry`; messages list the names sorted)
METHODS: Registry = Registry("method", BUILTIN.items(), listed=lambda: sorted(METHODS))


def register_method(spec: MethodSpec, replace: bool = False) -> MethodSpec:
    """Add a method and return it; ``ValueError`` if the name exists and ``replace`` is False."""
    return METHODS.register(spec.name, spec, replace)


def method_names() -> list[str]:
    return sorted(METHODS)


def get_method(name: str) -> MethodSpec:
    """The registered method ``name``; ``ValueError`` with the closest and the known ones."""
    return METHODS.get(name)


def with_network(name: str, network: str) -> str:
    """The variant of method ``name`` that trains ``network`` ("mlp" or "lstm"): the registered
    method with the same trainer and the same defaults but the network (``pa-atla-ppo-sa`` ->
    ``pa-atla-ppo-lstm-sa``); ``name`` itself where it trains that network or has no such
    variant. ``ValueError`` for an unknown method."""
    spec = get_method(name)
    if spec.overrides.get("network") == network:
        return name
    rest = {k: v for k, v in spec.overrides.items() if k != "network"}
    for other in method_names():
        o = get_method(other)
        if (o.trainer == spec.trainer and o.overrides.get("network") == network
                and {k: v for k, v in o.overrides.items() if k != "network"} == rest):
            return other
    return name
