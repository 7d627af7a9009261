"""ATLA: alternating training with learned adversaries (Zhang et al., ICLR 2021, Algorithm 2).

An ATLA run holds two PPO learners, both :class:`samdp.deep.engine.ppo.PPOTrainer` (one PPO, used twice):

* the **agent** (this trainer) acts in the real environment on ``s_hat = s + eps * hardtanh(a)``,
  ``a`` sampled from the adversary at the agent's CLEAN normalised state ``s``; its rollouts store
  the perturbed observations it acted on (it learns on what it sees, Lemma 2: a POMDP), and its
  observation normaliser is updated on the clean states, as PPO always does;
* the **adversary** (``self.adv``) is PPO on the adversary's MDP (Lemma 1,
  :class:`samdp.deep.attacks.adversary_env.AdversaryEnv`): observation = the agent's clean
  normalised state, action ``a`` in ``R^D`` (clipped to ``[-1, 1]``, i.e. hardtanh, before it is
  applied; PPO's log-prob is taken on the unclipped sample), reward ``-r``. The agent, whose
  actions are sampled as in the reference, is a frozen snapshot taken before every adversary
  iteration (so its normaliser is frozen during adversary rollouts). The adversary has the agent's
  network family (MLP agent -> MLP adversary, LSTM -> LSTM), initial std 1, and its own learning
  rates, entropy bonus and clip (``adv_*``). Its own observation normaliser is frozen at the
  identity: it learns on exactly the agent's clean normalised states, as in the reference.

An environment with a narrower perturbation set than the ball (an SA-MDP's B(s), through
:class:`samdp.deep.tabular.samdp_env.SAMDPEnv`) offers ``project_observation``; both phases then pass every
perturbed observation through it (:func:`samdp.deep.attacks.adversary_env.observation_projector`).

One :meth:`ATLATrainer.iterate` is one round of Algorithm 2: ``atla_n_pi`` agent iterations (each
``num_steps * num_envs`` environment steps and a PPO update), then ``atla_n_nu`` adversary
iterations (same size). ``total_steps`` counts AGENT steps (the paper's "5M steps" for ATLA; the
adversary's steps come on top and are logged as ``adv_steps``); both learning rates anneal over
their own number of iterations. :attr:`ATLATrainer.schedule` records which learner updated at
each learner iteration.

With ``kappa > 0`` the agent's policy loss also gets the SA regulariser
(:class:`samdp.deep.methods.sa_ppo.SARegularizerMixin`; ATLA-PPO (LSTM) + SA Reg uses SGLD with 2 steps).

The adversary's perturber is a hook (:attr:`ATLATrainer.adversary_mode`, ``_perturber``,
``_adversary_env_kwargs``): PA-ATLA-PPO (:mod:`samdp.deep.methods.pa_atla_ppo`) puts PA-AD's
director and actor in its place.

Outputs: ``adversary.pt`` beside ``agent.pt`` (a :class:`samdp.deep.agents.agent.Agent` that maps the
victim's normalised state to ``a``; :class:`samdp.deep.attacks.optimal.OptimalAttack` applies its
mean, the paper's learned attack), adversary snapshots ``checkpoints/adversary_iterNNNNN.pt``, the
adversary's full training state inside ``checkpoint.pt`` (``--resume`` restores both learners,
an LSTM victim's memory inside the adversary's environments included),
and ``atla_log.csv`` (one row per round: agent and adversary statistics, appended every round).

Usage::

    python -m samdp.deep.train --env Hopper-v5 --method atla-ppo-lstm-sa --seed 0 --out runs/a
    python -m samdp.deep.train --env Hopper-v5 --method atla-ppo --set atla_n_nu=2 --out runs/b
    python -m samdp.deep.train --resume runs/a

Choices where the reference differs or is silent:

- Episodes continue across iterations and phases (the reference resets the environment at every
  rollout), and time-limit ends are bootstrapped (the reference treats them as terminal).
- The observation that bootstraps a rollout's last step or a truncated episode is perturbed by
  the adversary's MEAN action (the agent will see a fresh sample there); acting steps use samples.
- An LSTM adversary's state is reset at every agent episode start (agent phase) and by the
  adversary environment at each of its episode starts (adversary phase).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from samdp.deep.agents.agent import Agent, save_agent
from samdp.deep.attacks.adversary_env import AdversaryEnv, adversary_env_fn, observation_projector
from samdp.deep.attacks.projection import project_linf
from samdp.deep.engine.config import PPOConfig, ppo_part
from samdp.deep.engine.numpy_nets import lstm_snapshot, mlp_snapshot
from samdp.deep.engine.ppo import ObsRole, PPOTrainer
from samdp.deep.methods.sa_ppo import RobustPPOConfig, SARegularizerMixin

__all__ = ["ATLAConfig", "ATLATrainer", "PerturbedRolloutsMixin", "AGENT", "ADVERSARY"]

AGENT, ADVERSARY = "agent", "adversary"
#: columns of ``atla_log.csv`` (one row per round; see :meth:`ATLATrainer.iterate`)
ATLA_LOG_FIELDS = ["iteration", "steps", "adv_steps", "ep_return", "ep_return_100", "std",
                   "sa_eps", "sa_reg", "adv_ep_return", "adv_victim_return", "adv_ep_return_100",
                   "adv_pg_loss", "adv_v_loss", "adv_std", "adv_policy_lr", "round_s"]


@dataclass(frozen=True)
class ATLAConfig(RobustPPOConfig):
    """Settings of an ATLA run: the agent's PPO settings (inherited), ``eps``, the SA regulariser
    (``kappa``, ``sa_*``; off by default) and the adversary's.

    Attributes
    ----------
    atla_n_pi : int
        Agent iterations per round (Algorithm 2's ``N_pi``; paper: 1).
    atla_n_nu : int
        Adversary iterations per round (``N_nu``; paper: 1).
    adv_policy_lr, adv_value_lr : float
        Adam learning rates of the adversary's policy and value networks.
    adv_entropy_coef : float
        Entropy bonus of the adversary's PPO loss.
    adv_clip_eps : float
        PPO ratio clip of the adversary.
    adv_anneal_lr : bool
        Anneal the adversary's learning rates linearly to 0 over its iterations.
    adv_init_log_std : float
        Initial log-std of the adversary's Gaussian (reference: std 1, log-std 0).
    sa_method : str
        As in :class:`RobustPPOConfig`; ATLA defaults to "sgld" (the ATLA-LSTM+SA regulariser).
    sa_sgld_steps : int
        SGLD steps (reference ATLA-LSTM+SA: 2).
    """

    sa_method: str = "sgld"
    sa_sgld_steps: int = 2
    atla_n_pi: int = 1
    atla_n_nu: int = 1
    adv_policy_lr: float = 3e-4
    adv_value_lr: float = 2.5e-4
    adv_entropy_coef: float = 0.0
    adv_clip_eps: float = 0.2
    adv_anneal_lr: bool = True
    adv_init_log_std: float = 0.0

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("atla_n_pi", "atla_n_nu"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        for name in ("adv_policy_lr", "adv_value_lr", "adv_clip_eps"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if self.adv_entropy_coef < 0:
            raise ValueError(f"adv_entropy_coef must be >= 0, got {self.adv_entropy_coef}")

    @property
    def num_rounds(self) -> int:
        """Rounds of Algorithm 2 (``ceil(num_iterations / atla_n_pi)``)."""
        return math.ceil(self.num_iterations / self.atla_n_pi)

    @property
    def adv_num_iterations(self) -> int:
        """Adversary iterations over the whole run (``num_rounds * atla_n_nu``)."""
        return self.num_rounds * self.atla_n_nu


class PerturbedRolloutsMixin:
    """Routes :meth:`PPOTrainer.perturb_obs` calls of a rollout by their :class:`ObsRole`: acting
    observations (one per step) to ``_perturb_act``, successor observations that only bootstrap a
    value (``FINAL``, ``NEXT``) to ``_perturb_aux``; records the clean acting observations.

    After :meth:`collect`, ``last_clean_obs`` ``(T, N, D)`` holds the clean normalised
    observations of the rollout (``buf.obs`` holds what the agent saw).
    """

    config: PPOConfig
    obs_dim: int
    _ep_len: np.ndarray

    def _perturb_setup(self) -> None:
        self._t = 0
        self.last_clean_obs: np.ndarray | None = None

    def _collect_begin(self) -> None:
        """Hook: called at the start of every rollout (snapshots of attackers)."""

    def _perturb_act(self, obs_norm: np.ndarray, episode_start: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _perturb_aux(self, obs_norm: np.ndarray, envs: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def collect(self):
        """:meth:`PPOTrainer.collect`, after the ``_collect_begin`` hook."""
        cfg = self.config
        self.last_clean_obs = np.zeros((cfg.num_steps, cfg.num_envs, self.obs_dim), np.float32)
        self._t = 0
        self._collect_begin()
        return super().collect()  # type: ignore[misc]

    def perturb_obs(self, obs_norm: np.ndarray, role: ObsRole, envs: np.ndarray) -> np.ndarray:
        if role is ObsRole.ACT:
            if self.last_clean_obs is not None and self._t < len(self.last_clean_obs):
                self.last_clean_obs[self._t, envs] = obs_norm
            self._t += 1
            return self._perturb_act(obs_norm, self._ep_len[envs] == 0)
        return self._perturb_aux(obs_norm, envs)


class _LastObs(gym.Wrapper):
    """Remembers the last raw observation of the real environment inside an adversary env, so
    that the adversary's current observation can be re-normalised when the victim's normaliser
    changes (between adversary phases)."""

    def reset(self, **kwargs: Any):
        obs, info = self.env.reset(**kwargs)
        self.last_obs = obs
        return obs, info

    def step(self, action: Any):
        out = self.env.step(action)
        self.last_obs = out[0]
        return out


def _set_victim(env: AdversaryEnv, victim: Agent, mode: str = "state") -> None:
    """Point an :class:`AdversaryEnv` of perturber ``mode`` at a new victim snapshot (its numpy
    copies included).

    The victim's LSTM state, if any, carries on until the env's next reset.
    """
    if env.mode != mode:
        raise ValueError(f"this trainer's adversary perturbs by mode={mode!r}, its environment "
                         f"by mode={env.mode!r}")
    env.set_victim(victim)


class ATLATrainer(SARegularizerMixin, PerturbedRolloutsMixin, PPOTrainer):
    """ATLA-PPO (MLP or LSTM, optionally with the SA regulariser); see the module docstring.

    Parameters
    ----------
    config : ATLAConfig
    env_fn : callable, optional
        ``env_fn() -> gym.Env`` for both learners instead of ``gym.make(config.env_id)`` (as in
        :class:`PPOTrainer`; ``config.env_id`` is then a label). Where the environment offers
        ``project_observation`` (:func:`~samdp.deep.attacks.adversary_env.observation_projector`)
        every perturbed observation goes through it, in both phases.

    Attributes
    ----------
    adv : PPOTrainer
        The adversary's learner (its environment is the adversary MDP against this agent).
    schedule : list of str
        ``"agent"`` or ``"adversary"`` for every learner iteration so far, in order.
    eps : float
        Perturbation radius, normalised units.
    """

    config_cls = ATLAConfig
    #: the adversary's perturber (:data:`samdp.deep.attacks.adversary_env.MODES`): "state",
    #: ``s_hat = s + eps * hardtanh(a)``; a subclass with another one overrides
    #: :meth:`_perturber` and :meth:`_adversary_env_kwargs` to match
    adversary_mode = "state"

    def __init__(self, config: ATLAConfig, env_fn: Any = None) -> None:
        super().__init__(config, env_fn=env_fn)
        cfg = self.config
        self.eps = cfg.attack_eps
        # an environment with its own perturbation set snaps every shown observation into it
        self._project = observation_projector(self.env)
        self._sa_setup()
        self._perturb_setup()
        self.schedule: list[str] = []
        self._log_rows: list[dict[str, float]] = []  # drained into atla_log.csv every round
        self.adv_rng = np.random.default_rng([int(cfg.seed), 7_919])
        adv_env_fn = adversary_env_fn(cfg.env_id if env_fn is None else env_fn, self.agent(),
                                      self.eps, mode=self.adversary_mode,
                                      max_episode_steps=cfg.max_episode_steps,
                                      victim_deterministic=False, seed=int(cfg.seed) + 104_729,
                                      **self._adversary_env_kwargs())
        # the agent's PPO settings, with the adversary's own budget, seed, rates, entropy, clip
        adv_cfg = dataclasses.replace(
            ppo_part(cfg), method="ppo-lstm" if self.recurrent else "ppo",
            total_steps=cfg.adv_num_iterations * cfg.batch_size, seed=int(cfg.seed) + 1,
            clip_eps=cfg.adv_clip_eps, policy_lr=cfg.adv_policy_lr, value_lr=cfg.adv_value_lr,
            anneal_lr=cfg.adv_anneal_lr, entropy_coef=cfg.adv_entropy_coef,
            init_log_std=cfg.adv_init_log_std, checkpoint_every=0, tensorboard=False,
            vectorization="sync")  # the victim is refreshed in-process (_set_victim)
        self.adv = PPOTrainer(adv_cfg, env_fn=adv_env_fn)
        # the adversary sees the agent's normalised state itself: identity normaliser (count 0
        # gives mean 0, std 1), never updated
        self.adv.obs_norm.frozen = True
        for e in self.adv.env.envs:
            e.unwrapped.env = _LastObs(e.unwrapped.env)
        self.adv._reset_envs(adv_cfg.seed)

    def _adversary_env_kwargs(self) -> dict[str, Any]:
        """Hook: the perturber's own arguments of the adversary's
        :class:`~samdp.deep.attacks.adversary_env.AdversaryEnv` (none for ``"state"``)."""
        return {}

    # -- agent phase: perturbations by the adversary -------------------------------------------
    def _reset_envs(self, seed: int | None) -> None:
        super()._reset_envs(seed)
        H = self.config.hidden[0]
        self._adv_h = [np.zeros((self.config.num_envs, H), np.float32) for _ in range(2)]

    def _collect_begin(self) -> None:
        net = self.adv.policy_net
        self._adv_step = lstm_snapshot(net) if self.recurrent else mlp_snapshot(net)
        self._adv_std = torch.exp(net.log_std).detach().numpy().astype(np.float32)

    def _adv_mean(self, x: np.ndarray, h: np.ndarray | None = None,
                  c: np.ndarray | None = None):
        z = self.adv.obs_norm(x, update=False)  # identity (frozen, see __init__)
        if self.recurrent:
            return self._adv_step(z, h, c)
        return self._adv_step(z), None, None

    def _perturber(self, x: np.ndarray, a: np.ndarray) -> np.ndarray:
        """Hook: the observation ``(M, D)`` the adversary's action ``a`` makes of the clean
        normalised ``x`` ``(M, D)``, before the projection: ``x + eps * hardtanh(a)``."""
        return x + self.eps * np.minimum(np.maximum(a, -1.0), 1.0)  # np.clip, without dispatch

    def _apply(self, x: np.ndarray, a: np.ndarray) -> np.ndarray:
        """:meth:`_perturber`'s ``s_hat`` (ATLA: ``s + eps * hardtanh(a)``), through the projection
        (and the environment's ``project_observation``, where it has one)."""
        x_hat = self._perturber(x, a)
        if x.dtype == np.float32:  # project_linf's clamp, without its checks (eps checked once)
            e = np.float32(self.eps)
            x_hat = np.minimum(np.maximum(x_hat.astype(np.float32), x - e), x + e)
        else:
            x_hat = project_linf(x_hat.astype(np.float32), x, self.eps)
        if self._project is not None:
            x_hat = np.asarray(self._project(x_hat, x, self._normalize_frozen), np.float32)
        return x_hat

    def _normalize_frozen(self, obs: np.ndarray) -> np.ndarray:
        return self.obs_norm(obs, update=False)

    def _perturb_act(self, obs_norm: np.ndarray, episode_start: np.ndarray) -> np.ndarray:
        h, c = self._adv_h
        if self.recurrent and episode_start.any():
            h = np.where(episode_start[:, None], 0.0, h).astype(np.float32)
            c = np.where(episode_start[:, None], 0.0, c).astype(np.float32)
        mean, h, c = self._adv_mean(obs_norm, h, c)
        if self.recurrent:
            self._adv_h = [h, c]
        a = mean + self._adv_std * self.adv_rng.standard_normal(mean.shape).astype(np.float32)
        return self._apply(obs_norm, a)

    def _perturb_aux(self, obs_norm: np.ndarray, envs: np.ndarray) -> np.ndarray:
        if self.recurrent:
            fresh = self._ep_len[envs] == 0  # the successor starts a new episode
            h = np.where(fresh[:, None], 0.0, self._adv_h[0][envs]).astype(np.float32)
            c = np.where(fresh[:, None], 0.0, self._adv_h[1][envs]).astype(np.float32)
            mean = self._adv_mean(obs_norm, h, c)[0]
        else:
            mean = self._adv_mean(obs_norm)[0]
        return self._apply(obs_norm, mean)

    # -- adversary phase -----------------------------------------------------------------------
    def _adversary_iteration(self) -> dict[str, float]:
        victim = self.agent()  # frozen snapshot: networks and normaliser statistics
        for i, e in enumerate(self.adv.env.envs):
            a = e.unwrapped
            _set_victim(a, victim, self.adversary_mode)
            # the adversary's current observation, normalised with the current statistics
            a._s = victim.normalize(a.env.last_obs)
            self.adv._obs[i] = a._s
        return self.adv.iterate()

    # -- one round of Algorithm 2 --------------------------------------------------------------
    def iterate(self) -> dict[str, float]:
        """``atla_n_pi`` agent iterations, then ``atla_n_nu`` adversary iterations.

        Returns the last agent iteration's PPO statistics (plus ``sa_*``), the last adversary
        iteration's under ``adv_*`` keys (``adv_ep_return`` is the adversary's own return, minus
        the agent's), ``adv_victim_return`` (the agent's mean episode return in adversary
        rollouts), ``adv_steps`` and ``round_s``.
        """
        cfg = self.config
        t0 = time.perf_counter()
        n_pi = min(cfg.atla_n_pi, cfg.num_iterations - self.iteration)
        stats: dict[str, float] = {}
        for _ in range(max(n_pi, 0)):
            stats = super().iterate()
            self.schedule.append(AGENT)
        adv_stats: dict[str, float] = {}
        for _ in range(cfg.atla_n_nu):
            adv_stats = self._adversary_iteration()
            self.schedule.append(ADVERSARY)
        for k in ("ep_return", "ep_return_100", "ep_length", "pg_loss", "v_loss", "entropy",
                  "approx_kl", "clip_frac", "std", "policy_lr", "value_lr", "fps"):
            if k in adv_stats:
                stats[f"adv_{k}"] = adv_stats[k]
        r = adv_stats.get("ep_return", math.nan)
        stats["adv_victim_return"] = -r if not math.isnan(r) else math.nan
        stats["adv_steps"] = int(self.adv.steps)
        stats["round_s"] = time.perf_counter() - t0
        self._log_rows.append({k: stats.get(k, math.nan) for k in ATLA_LOG_FIELDS})
        return stats

    # -- snapshots and state -------------------------------------------------------------------
    def adversary(self) -> Agent:
        """A frozen copy of the adversary (an :class:`Agent` on the victim's normalised state)."""
        cfg = self.config
        adv = self.adv.agent()
        adv.meta.update(env_id=cfg.env_id, victim_env_id=cfg.env_id,
                        attack_mode=self.adversary_mode,
                        eps=float(self.eps), trained_with=cfg.method,
                        agent_iteration=int(self.iteration), agent_steps=int(self.steps),
                        adversary_settings={"policy_lr": cfg.adv_policy_lr,
                                            "value_lr": cfg.adv_value_lr,
                                            "entropy_coef": cfg.adv_entropy_coef,
                                            "clip_eps": cfg.adv_clip_eps,
                                            "anneal_lr": cfg.adv_anneal_lr})
        return adv

    def save_artifacts(self, out: Path, final: bool = False) -> None:
        """Write the adversary beside the agent (called by ``samdp.deep.train`` at each save):
        ``checkpoints/adversary_iterNNNNN.pt`` and, at the end, ``adversary.pt``."""
        out = Path(out)
        adv = self.adversary()
        (out / "checkpoints").mkdir(parents=True, exist_ok=True)
        save_agent(adv, out / "checkpoints" / f"adversary_iter{self.iteration:05d}.pt")
        if final:
            save_agent(adv, out / "adversary.pt")

    def drain_logs(self) -> dict[str, tuple[list[str], list[dict[str, float]]]]:
        """The rows of the extra logs since the last call, ``{file name: (columns, rows)}``:
        ``atla_log.csv``, one row per round (agent and adversary statistics; ``log.csv`` holds
        the agent's standard columns). The training loop appends them after every round, before
        any checkpoint, and a resume cuts them back to the checkpoint's ``iteration``."""
        rows, self._log_rows = self._log_rows, []
        return {"atla_log.csv": (ATLA_LOG_FIELDS, rows)}

    def state_dict(self) -> dict[str, Any]:
        d = super().state_dict()
        d.update(self._sa_state())
        d["atla"] = {"adversary": self.adv.state_dict(),
                     "adv_rng": self.adv_rng.bit_generator.state,
                     "schedule": list(self.schedule),
                     "adv_h": [h.copy() for h in self._adv_h],
                     "adv_victim_memory": self._adv_victim_memory()}
        return d

    def _adv_victim_memory(self) -> list[tuple[np.ndarray, np.ndarray] | None]:
        """The LSTM victim's state ``(h, c)`` inside every adversary environment (None for a
        memoryless victim): mid-episode, it is part of the adversary MDP's state."""
        out: list[tuple[np.ndarray, np.ndarray] | None] = []
        for e in self.adv.env.envs:
            v = getattr(e.unwrapped, "_victim_np", None)
            h = getattr(v, "h", None)
            out.append(None if h is None else (h.copy(), v.c.copy()))
        return out

    def load_state_dict(self, d: dict[str, Any]) -> None:
        super().load_state_dict(d)
        self._sa_load(d)
        a = d["atla"]
        self.adv.load_state_dict(a["adversary"])
        self.adv.obs_norm.frozen = True
        self.adv_rng.bit_generator.state = a["adv_rng"]
        self.schedule = list(a["schedule"])
        if "adv_h" in a and d.get("env_state") is not None:
            self._adv_h = [np.array(h, copy=True) for h in a["adv_h"]]
        mem = a.get("adv_victim_memory")
        if mem is not None and a["adversary"].get("env_state") is not None:
            for e, m in zip(self.adv.env.envs, mem, strict=True):
                if m is not None:  # the victim's memory carries on (see _set_victim)
                    e.unwrapped._victim_np.h, e.unwrapped._victim_np.c = (
                        np.array(x, copy=True) for x in m)
        self._log_rows = []

    def close(self) -> None:
        super().close()
        self.adv.close()
