"""Adversarial training on critic-attack observations (Pattanaik et al., AAMAS 2018,
https://arxiv.org/abs/1712.03632), the baseline of the ATLA paper's Table 1.

At every training step the agent acts on ``s_hat``, the critic attack
(:class:`samdp.deep.attacks.critic.CriticAttack`: ``attack_steps`` signed-gradient steps DOWN the
agent's own value function from a small random start, projected onto the l_inf ball of radius
``eps`` around the clean normalised state) against its CURRENT value network (a snapshot taken at
the start of every rollout; the networks do not change during a rollout). Its rollouts store the
perturbed observations (it learns on what it sees); its normaliser is updated on the clean states.
MLP agents only (as in the paper).

The reference (SA_PPO ``apply_attack`` with ``attack_method = "critic"``) can store clean or
perturbed states (``collect_perturbed_states``); here the perturbed ones, as ATLA does.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from samdp.deep.attacks.critic import CriticAttack, CriticSettings
from samdp.deep.engine.ppo import PPOTrainer
from samdp.deep.methods.atla_ppo import PerturbedRolloutsMixin
from samdp.deep.methods.sa_ppo import RobustPPOConfig, SARegularizerMixin

__all__ = ["PattanaikConfig", "PattanaikTrainer"]


@dataclass(frozen=True)
class PattanaikConfig(RobustPPOConfig):
    """PPO settings, ``eps`` (attack radius, normalised units; negative: the environment's
    default), and the critic attack's.

    Attributes
    ----------
    attack_steps : int
        Signed-gradient steps of the critic attack (reference: 10).
    attack_step_eps : float
        Step size in normalised units; 0: ``eps / attack_steps`` (reference "auto").
    """

    attack_steps: int = 10
    attack_step_eps: float = 0.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.network != "mlp":
            raise ValueError("the Pattanaik baseline trains MLP agents (network='mlp')")
        if self.attack_steps < 0:
            raise ValueError(f"attack_steps must be >= 0, got {self.attack_steps}")
        if self.attack_step_eps < 0:
            raise ValueError(f"attack_step_eps must be >= 0, got {self.attack_step_eps}")


class PattanaikTrainer(SARegularizerMixin, PerturbedRolloutsMixin, PPOTrainer):
    """PPO on observations perturbed by the critic attack against the agent's current value net.

    Parameters
    ----------
    config : PattanaikConfig
    """

    config_cls = PattanaikConfig

    def __init__(self, config: PattanaikConfig) -> None:
        super().__init__(config)
        self.eps = self.config.attack_eps
        self._sa_setup()
        self._perturb_setup()
        self.attack_rng = np.random.default_rng([int(self.config.seed), 31_337])
        self._attack: CriticAttack | None = None

    def _collect_begin(self) -> None:
        cfg = self.config
        settings = CriticSettings(steps=cfg.attack_steps,
                                  step_eps=cfg.attack_step_eps if cfg.attack_step_eps > 0 else None)
        # a snapshot of the current agent: the attack freezes the parameters it differentiates
        self._attack = CriticAttack(self.agent(), self.eps, settings, seed=self._next_seed())
        self._attack.reset(cfg.num_envs, seed=self._next_seed())

    def _next_seed(self) -> int:
        return int(self.attack_rng.integers(2**31 - 1))

    def _critic(self, obs_norm: np.ndarray) -> np.ndarray:
        if self._attack is None:
            self._collect_begin()
        if obs_norm.shape[0] != self._attack.batch:
            self._attack.reset(obs_norm.shape[0], seed=self._next_seed())
        return self._attack.perturb(obs_norm)

    def _perturb_act(self, obs_norm: np.ndarray, episode_start: np.ndarray) -> np.ndarray:
        return self._critic(obs_norm)

    def _perturb_aux(self, obs_norm: np.ndarray, envs: np.ndarray) -> np.ndarray:
        return self._critic(obs_norm)

    def state_dict(self) -> dict[str, Any]:
        d = super().state_dict()
        d.update(self._sa_state())
        d["attack_rng"] = self.attack_rng.bit_generator.state
        return d

    def load_state_dict(self, d: dict[str, Any]) -> None:
        super().load_state_dict(d)
        self._sa_load(d)
        if "attack_rng" in d:
            self.attack_rng.bit_generator.state = d["attack_rng"]
