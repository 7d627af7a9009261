"""PA-ATLA-PPO: ATLA with a PA-AD attacker (Sun et al., "Who Is the Strongest Enemy? Towards
Optimal and Efficient Evasion Attacks in Deep RL", ICLR 2022, https://arxiv.org/abs/2106.05087;
the authors' ``umd-huang-lab/paad_adv_rl``, ``trainer_atla``).

The alternation of :mod:`samdp.deep.methods.atla_ppo` (:class:`ATLATrainer`: Algorithm 2 of the
ATLA paper, its schedule, budgets, logs, files and resume), with the learned adversary replaced
by PA-AD's two parts (:mod:`samdp.deep.attacks.paad`):

* the **director** (``self.adv``) is PPO on the adversary's MDP with ``mode="direction"``
  (:class:`samdp.deep.attacks.adversary_env.AdversaryEnv`): observation = the agent's clean
  normalised state, action ``d`` in the agent's ACTION space (``act_dim`` numbers, clipped to
  ``[-1, 1]`` before use; PPO's log-prob is taken on the unclipped sample), reward ``-r``,
  against a frozen snapshot of the agent taken before every adversary iteration, with the
  learning rates, entropy bonus, clip and initial std of ATLA's adversary (``adv_*``);
* the **actor** turns ``d`` into the state perturbation: :func:`~samdp.deep.attacks.paad.paad_actor_np`,
  ``actor_steps`` signed PGD steps of ``eps / actor_steps`` through the agent's policy, maximising
  ``actor_objective`` (the ``paad`` attack's defaults: ``"projection"``, 10 steps), so that every
  perturbation lies in the l_inf ball of radius ``eps`` around the clean normalised state.

Agent phase: at every rollout start the director's weights and std and the agent's own policy
(a frozen numpy copy, the victim of the actor: the networks do not change during a rollout) are
snapshot; each acting step samples ``d = mean + std * noise`` from the director at the clean
state (the ATLA adversary's stream ``adv_rng``), the actor computes ``s_hat`` from it, and the
agent acts on and learns from ``s_hat`` (its normaliser updated on the clean states). An
observation that only bootstraps a value (a truncated episode's last, the rollout's successor)
is perturbed through the director's MEAN direction, as ATLA does.

LSTM agents (``pa-atla-ppo-lstm``): the agent's policy and value are LSTMs, and so is the
director (ATLA's rule: the adversary has the agent's network family; it sees the clean state
only, its own state reset at every agent episode start). The actor's victim is then ONE step
of the agent's LSTM (:class:`~samdp.deep.engine.numpy_nets.NumpyLSTMStep`) bound, at every
perturbation, to the agent's memory at that point of the rollout
(:meth:`samdp.deep.engine.ppo.PPOTrainer.rollout_lstm_state`: the state the agent acts from on
this step's observation; for a bootstrap observation, the state after the episode's last step
or the one the next rollout starts from), so the PGD runs through the agent's LSTM step from
that memory, exactly as the ``paad`` attack's actor does against an LSTM victim at evaluation.
``actor_objective="memory"`` looks ``memory_horizon`` steps ahead through the recurrent state
(the ``paad-memory`` attack's objective; its director, which also observes the agent's memory,
is not this one). The adversary phase is PA-AD's adversary MDP against an LSTM victim
(:class:`~samdp.deep.attacks.adversary_env.AdversaryEnv` tracks the victim's state and binds it
in the same way).

Outputs: those of ATLA; ``adversary.pt`` is a PA-AD director (``attack_mode="direction"``, its
settings record ``actor_objective``, ``actor_steps`` and ``memory_horizon``) that the ``paad``
attack applies as a fixed adversary (``--set adversary_file=RUN/adversary.pt``, or the run's
folder), an LSTM director for an LSTM agent. The SA regulariser (``kappa``) is off in
``pa-atla-ppo`` and ``pa-atla-ppo-lstm``, as in ``atla-ppo``; ``pa-atla-ppo-sa`` and
``pa-atla-ppo-lstm-sa`` turn it on, as the authors' PA-ATLA-PPO configurations do (their agent
step is the SA-PPO step; presets ``configs/<env>_pa-atla-ppo-sa.json``).

Usage::

    python -m samdp.deep.train --env Hopper-v5 --method pa-atla-ppo --seed 0 --out runs/p
    python -m samdp.deep.attack --agent runs/p --attack paad --set adversary_file=runs/p \\
        --out runs/p-paad
    python -m samdp.deep.train --env HalfCheetah-v5 --method pa-atla-ppo-lstm --seed 0 \\
        --out runs/q
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from samdp.deep.agents.agent import Agent
from samdp.deep.attacks.paad import check_actor_objective, check_memory_horizon, paad_actor_np
from samdp.deep.engine.numpy_nets import NumpyLSTMStep, NumpyMLP
from samdp.deep.engine.ppo import ObsRole
from samdp.deep.methods.atla_ppo import ATLAConfig, ATLATrainer

__all__ = ["PAATLAConfig", "PAATLATrainer"]


@dataclass(frozen=True)
class PAATLAConfig(ATLAConfig):
    """Settings of a PA-ATLA run: those of ATLA (:class:`ATLAConfig`; its ``adv_*`` are the
    director's PPO settings) and the PA-AD actor's.

    Attributes
    ----------
    actor_steps : int
        PGD steps of the PA-AD actor, each of ``eps / actor_steps`` (the ``paad`` attack's
        default 10; 1 is the authors' single FGSM step of ``eps``).
    actor_objective : str
        What the actor maximises (:data:`samdp.deep.attacks.paad.ACTOR_OBJECTIVES`):
        ``"projection"`` (the ``paad`` attack's default), ``"cos+norm"`` (the authors') or
        ``"memory"`` (equal to ``"projection"`` on an MLP agent).
    memory_horizon : int
        ``actor_objective="memory"`` with an LSTM agent only: the future steps the actor looks
        ahead through the agent's recurrent state (the ``paad`` attack's default 4).
    """

    actor_steps: int = 10
    actor_objective: str = "projection"
    memory_horizon: int = 4

    def __post_init__(self) -> None:
        super().__post_init__()
        check_actor_objective(self.actor_objective)
        check_memory_horizon(self.memory_horizon)
        if isinstance(self.actor_steps, bool) or self.actor_steps < 1:
            raise ValueError(f"actor_steps must be >= 1, got {self.actor_steps}")


class PAATLATrainer(ATLATrainer):
    """PA-ATLA-PPO (MLP or LSTM, optionally with the SA regulariser); see the module docstring.

    Parameters
    ----------
    config : PAATLAConfig
    env_fn : callable, optional
        As in :class:`ATLATrainer`.

    Attributes
    ----------
    adv : PPOTrainer
        The director's learner (its environment is the adversary MDP, ``mode="direction"``,
        against this agent; an LSTM for an LSTM agent).
    schedule : list of str
        ``"agent"`` or ``"adversary"`` for every learner iteration so far, in order.
    eps : float
        Perturbation radius, normalised units.
    """

    config_cls = PAATLAConfig
    adversary_mode = "direction"

    def _adversary_env_kwargs(self) -> dict[str, Any]:
        cfg = self.config
        return {"actor_steps": int(cfg.actor_steps), "actor_objective": cfg.actor_objective,
                "memory_horizon": int(cfg.memory_horizon)}

    def _collect_begin(self) -> None:
        super()._collect_begin()
        # the actor's victim: this rollout's policy, copied (its updates come after the rollout);
        # an LSTM agent's is one step of its LSTM, bound to its memory at every perturbation
        net = self.policy_net
        self._victim_mean = (NumpyLSTMStep.maybe(net) if self.recurrent
                             else NumpyMLP.maybe(net))
        if self._victim_mean is None:
            raise ValueError(f"the PA-AD actor needs a numpy copy of the agent's policy, "
                             f"{type(net).__name__} has none")

    def perturb_obs(self, obs_norm: np.ndarray, role: ObsRole, envs: np.ndarray) -> np.ndarray:
        """ATLA's routing of the rollout's observations (:class:`PerturbedRolloutsMixin`), the
        actor's LSTM victim first bound to the agent's memory at this call
        (:meth:`~samdp.deep.engine.ppo.PPOTrainer.rollout_lstm_state`, rows ``envs``)."""
        if self.recurrent:
            self._victim_mean.bind(*self.rollout_lstm_state(envs))
        return super().perturb_obs(obs_norm, role, envs)

    def _perturber(self, x: np.ndarray, a: np.ndarray) -> np.ndarray:
        """The PA-AD actor's ``s_hat`` ``(M, D)`` for clean normalised ``x`` ``(M, D)`` and
        director actions ``a`` ``(M, A)`` (hardtanh-clipped directions), inside the ball; an LSTM
        agent's step runs from the memory bound by :meth:`perturb_obs`."""
        cfg = self.config
        d = np.minimum(np.maximum(a, -1.0), 1.0).astype(np.float32)
        return paad_actor_np(self._victim_mean, x, d, self.eps, cfg.actor_steps, self.adv_rng,
                             cfg.actor_objective, cfg.memory_horizon)

    def adversary(self) -> Agent:
        """A frozen copy of the director (an :class:`Agent` on the victim's normalised state,
        ``act_dim`` outputs; an LSTM for an LSTM agent), its meta as the ``paad`` attack reads
        a trained director's."""
        cfg = self.config
        adv = super().adversary()
        adv.meta["adversary_settings"].update(
            actor_steps=int(cfg.actor_steps), actor_objective=cfg.actor_objective,
            memory_horizon=int(cfg.memory_horizon), observe_memory=False,
            victim_deterministic=False, init_log_std=cfg.adv_init_log_std)
        adv.meta["adversary_lrs"] = [float(cfg.adv_policy_lr), float(cfg.adv_value_lr)]
        return adv
