"""PPO with the reference implementation details, for MLP and LSTM policies.

Schulman et al. 2017 (https://arxiv.org/abs/1707.06347) with the details of Engstrom et al. 2020
(https://arxiv.org/abs/2005.12729) as used by SA-PPO/ATLA: separate policy and value networks with
their own learning rates (one Adam, two parameter groups, eps 1e-5), both annealed linearly to 0;
running observation normalisation; reward scaling by the std of the discounted return; GAE; ratio
clipping; optional value clipping; no gradient clipping by default.

Deliberate differences from the reference (each a bug fix or a speed-up with the same maths):
- time-limit truncation is bootstrapped with ``V(final_obs)``; the reference treated it as terminal;
- policy and value losses are summed into one backward pass per minibatch: the networks share no
  parameters and have separate learning rates, so the update equals separate 10+10 epochs over the
  same minibatches;
- the rollout runs a numpy copy of the policy (torch's per-call overhead dominates at batch 1); the
  log-probs and values PPO uses are recomputed in torch, in one batched pass, from the stored
  observations and actions, so the first minibatch's ratio is exactly 1 (``ratio_dev0`` in the
  stats; tested);
- the MLP minibatch step (forward, backward, Adam of both networks) runs in numpy
  (:mod:`samdp.deep.engine.numpy_ppo`): same losses, minibatches and Adam, float32 rounding aside (tested
  against the autograd path, ``update_backend = "torch"``); the state-adversarial regulariser
  of SA-PPO, WocaR-PPO and ATLA-PPO (MLP) runs there too: SGLD by :mod:`samdp.deep.methods.numpy_sa`
  (the same generator draws and search), IBP / CROWN-IBP by :mod:`samdp.deep.methods.numpy_convex` (the
  same bounds and relaxations, with a hand-written backward pass);
- a SAME_STEP ``SyncVectorEnv`` is stepped by :func:`samdp.deep.envs.vector.step_vec_env`
  (same transitions, without gymnasium's per-step info batching); the LSTM policy and value nets
  act in one numpy step.

LSTM (as CleanRL's ``ppo_atari_lstm.py``): the policy and value states at the start of
each rollout are kept; the rollout is cut into episode segments (a segment that continues an
episode from the previous rollout starts from the kept state, the others from zeros), padded, and
cut into ``bptt_len``-step chunks. Each epoch recomputes the (detached) state entering every chunk
with the current parameters, then takes gradient steps over minibatches of chunks: truncated BPTT
with the state carried across chunks. With one minibatch this is the reference's full-batch
update; it is then computed in one pass (the entering states are by-products of the gradient
forward, chunk column by chunk column) and, where no regulariser reads the padded outputs, on
each chunk's real steps only (:mod:`samdp.deep.engine.lstm_update`; tested against the two-pass
path).
"""

from __future__ import annotations

import copy
import enum
import math
import time
from collections import deque
from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from samdp.deep.agents.agent import Agent, library_version
from samdp.deep.engine.config import PPOConfig
from samdp.deep.engine.lstm_update import LSTMUpdate
from samdp.deep.engine.mlp_update import MLPUpdate
from samdp.deep.engine.networks import (
    gaussian_entropy,
    gaussian_log_prob,
    make_networks,
)
from samdp.deep.engine.normalize import ObsNormalizer, RewardScaler
from samdp.deep.engine.numpy_nets import lstm_pair_snapshot, mlp_snapshot
from samdp.deep.engine.numpy_ppo import NumpyMLPStep
from samdp.deep.engine.rollout import RolloutBuffer
from samdp.deep.engine.threads import set_threads
from samdp.deep.envs.state import capture_env_state, restore_env_state
from samdp.deep.envs.vector import action_bounds, make_vec_env, step_vec_env, vec_env_from_fn

__all__ = ["PPOTrainer", "ObsRole"]


class ObsRole(enum.Enum):
    """The role of an observation :meth:`PPOTrainer.perturb_obs` is asked to perturb.

    - ``ACT``: the observation the agent acts on at this step; it is stored in the rollout
      buffer, and the normaliser has just been updated on its clean version (once per step);
    - ``FINAL``: the true final observation of an episode that ended at this step (it bootstraps
      a truncated episode's value; nobody acts on it; normaliser not updated);
    - ``NEXT``: the successor of the rollout's last step (it bootstraps the last value; the agent
      acts on it at the next rollout's first step, with a fresh ``ACT`` call).
    """

    ACT = "act"
    FINAL = "final"
    NEXT = "next"




class PPOTrainer(MLPUpdate, LSTMUpdate):
    """One PPO training run: environments, networks, optimiser, normalisers, counters.

    Parameters
    ----------
    config : PPOConfig
        All hyperparameters (see :class:`samdp.deep.engine.config.PPOConfig`).
    env_fn : callable, optional
        ``env_fn() -> gym.Env`` (Box spaces) used instead of ``gym.make(config.env_id)``, e.g. an
        adversary MDP around a victim; a ready ``gymnasium.vector.VectorEnv`` (SAME_STEP
        autoreset) is also accepted. ``config.env_id`` is then only a label.

    Notes
    -----
    Subclasses (ATLA, the Pattanaik baseline, SA-PPO) hook in through :meth:`perturb_obs` (the
    observation the agent sees, from the clean normalised one, told its :class:`ObsRole` and
    environments; an LSTM agent's memory at that call is :meth:`rollout_lstm_state`) and
    :meth:`extra_policy_loss` (a regulariser on a minibatch).
    """

    config_cls = PPOConfig
    #: "numpy" (default): the fast paths, i.e. the MLP update by
    #: :class:`samdp.deep.engine.numpy_ppo.NumpyMLPStep` and, for an LSTM with one minibatch per epoch,
    #: chunk states and forward in one pass (:meth:`_chunked_forward`); "torch": the reference
    #: paths they are tested against
    update_backend = "numpy"
    #: True when an overridden :meth:`extra_policy_loss_seq` never reads the policy's outputs on
    #: padded slots, so that the one-pass LSTM update may leave them out (the default hook reads
    #: the real steps only)
    seq_loss_masks_padding = False

    def __init__(self, config: PPOConfig, env_fn: Callable[[], Any] | None = None) -> None:
        self.config = cfg = config
        set_threads(cfg.threads)
        torch.manual_seed(cfg.seed)
        self.rng = np.random.default_rng(cfg.seed)
        if env_fn is None:
            self.env = make_vec_env(cfg.env_id, cfg.num_envs, cfg.vectorization,
                                    cfg.max_episode_steps)
        else:
            self.env = vec_env_from_fn(env_fn, cfg.num_envs)
        self.obs_dim = int(self.env.single_observation_space.shape[0])
        self.act_dim = int(self.env.single_action_space.shape[0])
        self.action_low, self.action_high = action_bounds(self.env.single_action_space)
        self.arch = {"kind": cfg.network, "obs_dim": self.obs_dim, "act_dim": self.act_dim,
                     "hidden": list(cfg.hidden), "init_log_std": cfg.init_log_std}
        self.policy_net, self.value_net = make_networks(self.arch)
        self.recurrent = cfg.network == "lstm"
        groups = [{"params": list(self.policy_net.parameters()), "lr": cfg.policy_lr},
                  {"params": list(self.value_net.parameters()), "lr": cfg.value_lr}]
        try:  # fused CPU Adam: same algorithm, faster per step (bench/RESULTS.md, PPO core)
            self.optimizer = torch.optim.Adam(groups, eps=cfg.adam_eps, fused=True)
        except (RuntimeError, TypeError, ValueError):
            self.optimizer = torch.optim.Adam(groups, eps=cfg.adam_eps)
        self.obs_norm = ObsNormalizer(self.obs_dim, clip=cfg.obs_clip)
        self.reward_scaler = RewardScaler(cfg.num_envs, cfg.gamma, clip=cfg.reward_clip)
        self._np_step: NumpyMLPStep | None = None
        self.iteration = 0
        self.steps = 0
        self.episode_returns: deque[float] = deque(maxlen=100)
        self.episode_lengths: deque[int] = deque(maxlen=100)
        self.episodes = 0
        #: an LSTM rollout's current (h, c) pair state, (N, 2H) each, for rollout_lstm_state
        self._hook_state: tuple[np.ndarray, np.ndarray] | None = None
        self._reset_envs(cfg.seed)

    # -- environment state --------------------------------------------------------------------
    def _reset_envs(self, seed: int | None) -> None:
        N, H = self.config.num_envs, self.config.hidden[0]
        self._obs, _ = self.env.reset(seed=seed)
        self._episode_start = np.ones(N, bool)
        self._ep_ret = np.zeros(N)
        self._ep_len = np.zeros(N, dtype=np.int64)
        self.reward_scaler.ret[:] = 0.0
        # numpy LSTM states (policy, value), each (N, H)
        self._h = [np.zeros((N, H), np.float32) for _ in range(4)]

    def perturb_obs(self, obs_norm: np.ndarray, role: ObsRole, envs: np.ndarray) -> np.ndarray:
        """Observation the agent sees, from the clean normalised ``obs_norm`` ``(len(envs), D)``.

        Parameters
        ----------
        obs_norm : ndarray, shape (M, D)
            Clean normalised observations, one row per environment of ``envs``.
        role : ObsRole
            Which observation of the rollout this is (see :class:`ObsRole`).
        envs : ndarray of int, shape (M,)
            The environments (indices in ``0 .. num_envs - 1``) of the rows.

        Identity for PPO; ATLA and the Pattanaik baseline override it with their attacker.
        """
        return obs_norm

    def rollout_lstm_state(self, envs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The LSTM agent's policy state ``(h, c)`` (each ``(len(envs), H)``, float32) at the
        :meth:`perturb_obs` call in progress of a rollout, for the rows ``envs``.

        Parameters
        ----------
        envs : ndarray of int, shape (M,)
            The environments of the call (its ``envs`` argument).

        Returns
        -------
        h, c : ndarray, shape (M, H)
            For an ``ACT`` observation, the memory the agent acts from on it (the state after
            the previous step; zeros at an episode start); for a ``FINAL`` one, the state after
            the episode's last step; for ``NEXT``, the state the next rollout starts from. A
            perturber that runs through the agent's recurrent step (the PA-AD actor of
            :mod:`samdp.deep.methods.pa_atla_ppo`) binds it.
        """
        if not self.recurrent:
            raise ValueError("rollout_lstm_state: this agent has no recurrent state (network="
                             f"{self.config.network!r})")
        if self._hook_state is None:
            raise RuntimeError("rollout_lstm_state is only defined during a rollout's "
                               "perturb_obs calls")
        h, c = self._hook_state
        H = self.config.hidden[0]
        return h[envs, :H], c[envs, :H]

    # -- rollout ------------------------------------------------------------------------------
    def collect(self) -> tuple[RolloutBuffer, dict[str, Any]]:
        """Run ``num_steps`` steps in every env with the current (stochastic) policy."""
        cfg = self.config
        T, N = cfg.num_steps, cfg.num_envs
        buf = RolloutBuffer.empty(T, N, self.obs_dim, self.act_dim)
        buf.episode_start[:] = self._episode_start
        std = torch.exp(self.policy_net.log_std).detach().numpy().astype(np.float32)
        if self.recurrent:
            pair_step = lstm_pair_snapshot(self.policy_net, self.value_net)
            self._rollout_start_state = [h.copy() for h in self._h]
            hp, cp, hv, cv = self._h
            h, c = np.concatenate([hp, hv], axis=1), np.concatenate([cp, cv], axis=1)
        else:
            pol = mlp_snapshot(self.policy_net)
        low, high = self.action_low, self.action_high
        final_obs: dict[tuple[int, int], np.ndarray] = {}
        finished_ret, finished_len = [], []
        obs = self._obs
        all_envs = np.arange(N)
        # the action noise of the whole rollout in one draw: the same numbers, in the same order,
        # as one draw per step (the generator fills arrays sequentially)
        noise = self.rng.standard_normal((T, N, self.act_dim)).astype(np.float32)
        for t in range(T):
            if self.recurrent:  # the memory the agent acts from at this step (rollout_lstm_state)
                self._hook_state = (h, c)
            o = self.perturb_obs(self.obs_norm(obs, update=True), ObsRole.ACT, all_envs)
            if self.recurrent:
                mean, h, c = pair_step(o, h, c)
            else:
                mean = pol(o)
            a = mean + std * noise[t]
            # np.minimum/np.maximum: np.clip's values without its per-call dispatch
            obs, r, term, trunc, info = step_vec_env(self.env, np.minimum(np.maximum(a, low), high))
            done = term | trunc
            buf.obs[t] = o
            buf.act[t] = a
            buf.mean[t] = mean
            buf.r_t[t] = self.reward_scaler(r, done)
            buf.terminated_t[t] = term
            buf.done_t[t] = done
            self._ep_ret += r
            self._ep_len += 1
            if done.any():
                if self.recurrent:  # the memory after the episode's last step
                    self._hook_state = (h, c)
                for n in np.flatnonzero(done):  # normalised with the statistics of step t
                    final_obs[(t, int(n))] = self.perturb_obs(
                        self.obs_norm(info["final_obs"][n][None], update=False), ObsRole.FINAL,
                        np.array([n]))[0]
                    finished_ret.append(float(self._ep_ret[n]))
                    finished_len.append(int(self._ep_len[n]))
                self._ep_ret[done] = 0.0
                self._ep_len[done] = 0
                if self.recurrent:
                    h, c = (np.where(done[:, None], 0.0, x).astype(np.float32) for x in (h, c))
        self._obs = obs
        self._episode_start = buf.done_t[-1].copy()
        if self.recurrent:
            H = self.config.hidden[0]
            self._h = [h[:, :H].copy(), c[:, :H].copy(), h[:, H:].copy(), c[:, H:].copy()]
        # successors: the next observation the agent saw, or the true final obs at an episode end
        buf.next_obs[:-1] = buf.obs[1:]
        if self.recurrent:  # the memory the next rollout starts from
            self._hook_state = (h, c)
        buf.next_obs[-1] = self.perturb_obs(self.obs_norm(obs, update=False), ObsRole.NEXT,
                                            all_envs)
        self._hook_state = None
        for (t, n), fo in final_obs.items():
            buf.next_obs[t, n] = fo
        self.steps += T * N
        self.episode_returns.extend(finished_ret)
        self.episode_lengths.extend(finished_len)
        self.episodes += len(finished_ret)
        info = {"episodes": len(finished_ret),
                "ep_return": float(np.mean(finished_ret)) if finished_ret else math.nan,
                "ep_length": float(np.mean(finished_len)) if finished_len else math.nan}
        return buf, info

    # -- losses -------------------------------------------------------------------------------
    def _losses(self, mean, log_std, act, old_logp, adv, v, old_v, ret, mask=None,
                want_stats=True):
        """Clipped-surrogate, entropy and value losses on one minibatch (``mask``: valid steps).

        Diagnostics (approx. KL, clip fraction, max |ratio - 1|) cost host syncs, so they are
        computed only when ``want_stats``.
        """
        cfg = self.config
        logp = gaussian_log_prob(act, mean, log_std)
        if mask is not None:
            logp, old_logp, adv, v, old_v, ret = (x[mask] for x in
                                                  (logp, old_logp, adv, v, old_v, ret))
        log_ratio = logp - old_logp
        ratio = torch.exp(log_ratio)
        if cfg.normalize_advantages and adv.numel() > 1:
            adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        pg_loss = -torch.min(ratio * adv, ratio.clamp(1 - cfg.clip_eps, 1 + cfg.clip_eps) * adv
                             ).mean()
        if cfg.clip_value:
            v_clip = old_v + (v - old_v).clamp(-cfg.value_clip_eps, cfg.value_clip_eps)
            v_loss = 0.5 * torch.max((v - ret) ** 2, (v_clip - ret) ** 2).mean()
        else:
            v_loss = 0.5 * ((v - ret) ** 2).mean()
        entropy = gaussian_entropy(log_std)
        if not want_stats:
            return pg_loss, v_loss, entropy, {}
        with torch.no_grad():
            stats = {"pg_loss": float(pg_loss), "v_loss": float(v_loss),
                     "entropy": float(entropy),
                     "approx_kl": float(((ratio - 1) - log_ratio).mean()),
                     "clip_frac": float(((ratio - 1).abs() > cfg.clip_eps).float().mean()),
                     "ratio_dev": float((ratio - 1).abs().max())}
        return pg_loss, v_loss, entropy, stats

    def _step(self, loss: torch.Tensor, extra: torch.Tensor | None = None) -> None:
        """One optimiser step on ``loss`` (PPO's ``pg + vl - entropy_coef * ent`` of
        :meth:`_losses`) plus ``extra`` (a method's policy loss, e.g. SA-PPO's regulariser) when
        not None, with per-network gradient-norm clipping."""
        if extra is not None:
            loss = loss + extra
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if self.config.max_grad_norm > 0:
            torch.nn.utils.clip_grad_norm_(self.policy_net.parameters(), self.config.max_grad_norm)
            torch.nn.utils.clip_grad_norm_(self.value_net.parameters(), self.config.max_grad_norm)
        self.optimizer.step()

    # -- what an update reports ---------------------------------------------------------------
    def _wants_stats(self, epoch: int, k: int, n_minibatches: int) -> bool:
        """Whether minibatch ``k`` of ``epoch`` is one whose diagnostics an update reports: its
        first (``ratio_dev0``) and its last (the losses)."""
        return (epoch == 0 and k == 0) or (epoch == self.config.epochs - 1
                                           and k == n_minibatches - 1)

    @staticmethod
    def _update_stats(first: dict[str, float], last: dict[str, float]) -> dict[str, float]:
        """An update's statistics from the diagnostics of its first and last minibatches: max
        ``|ratio - 1|`` on the first (``ratio_dev0``, 0 up to rounding where the rollout's
        log-probabilities are right), the losses, approx. KL and clip fraction of the last."""
        return {"ratio_dev0": first["ratio_dev"],
                **{k: last[k] for k in ("pg_loss", "v_loss", "entropy", "approx_kl", "clip_frac")}}

    # -- one iteration ------------------------------------------------------------------------
    def learning_rates(self) -> tuple[float, float]:
        """(policy lr, value lr) for the current iteration (linear annealing to 0)."""
        cfg = self.config
        frac = 1.0 - self.iteration / cfg.num_iterations if cfg.anneal_lr else 1.0
        frac = max(frac, 0.0)
        return cfg.policy_lr * frac, cfg.value_lr * frac

    def iterate(self) -> dict[str, float]:
        """Collect one batch and update on it; returns scalar statistics (``std``, ``std_min``,
        ``std_max``: the mean, least and largest standard deviation of the policy's action
        dimensions after the update)."""
        t0 = time.perf_counter()
        lrs = self.learning_rates()
        for g, lr in zip(self.optimizer.param_groups, lrs, strict=True):
            g["lr"] = lr
        buf, info = self.collect()
        t1 = time.perf_counter()
        self.policy_net.train()
        stats = self._update_lstm(buf) if self.recurrent else self._update_mlp(buf)
        t2 = time.perf_counter()
        self.iteration += 1
        std = torch.exp(self.policy_net.log_std.detach())
        stats.update(info)
        stats.update(iteration=int(self.iteration), steps=int(self.steps),
                     policy_lr=lrs[0], value_lr=lrs[1],
                     std=float(std.mean()), std_min=float(std.min()), std_max=float(std.max()),
                     rollout_s=t1 - t0, update_s=t2 - t1,
                     fps=self.config.batch_size / (t2 - t0),
                     ep_return_100=float(np.mean(self.episode_returns))
                     if self.episode_returns else math.nan)
        return stats

    @property
    def done(self) -> bool:
        return self.iteration >= self.config.num_iterations

    # -- snapshots ----------------------------------------------------------------------------
    def agent(self) -> Agent:
        """A frozen copy of the current policy, value net and normaliser."""
        norm = ObsNormalizer(self.obs_dim, clip=self.obs_norm.clip, eps=self.obs_norm.eps)
        norm.rms.load_state_dict(self.obs_norm.rms.state_dict())
        meta = {"env_id": self.config.env_id, "method": self.config.method,
                "steps": int(self.steps), "iteration": int(self.iteration),
                "config": self.config.to_dict(), "version": library_version()}
        return Agent(copy.deepcopy(self.policy_net), copy.deepcopy(self.value_net), norm,
                     self.action_low, self.action_high, self.arch, meta)

    def state_dict(self) -> dict[str, Any]:
        """Full training state (networks, optimiser, normalisers, counters, RNGs)."""
        return {"config": self.config.to_dict(), "iteration": self.iteration,
                "steps": self.steps, "episodes": self.episodes,
                "policy": self.policy_net.state_dict(), "value": self.value_net.state_dict(),
                "optimizer": self.optimizer.state_dict(),
                "obs_norm": self.obs_norm.state_dict(),
                "reward_scaler": self.reward_scaler.state_dict(),
                "rng": self.rng.bit_generator.state, "torch_rng": torch.get_rng_state(),
                "episode_returns": list(self.episode_returns),
                "episode_lengths": list(self.episode_lengths),
                "env_state": self.env_state_dict()}

    def env_state_dict(self) -> dict[str, Any] | None:
        """The environments mid-episode: simulator and wrapper state, random generators
        (:func:`samdp.deep.envs.state.capture_env_state`), the current observations, the episode
        returns and lengths in progress, the LSTM states. None for subprocess environments."""
        venv = capture_env_state(self.env)
        if venv is None:
            return None
        return {"vec": venv, "obs": np.array(self._obs, copy=True),
                "episode_start": self._episode_start.copy(), "ep_ret": self._ep_ret.copy(),
                "ep_len": self._ep_len.copy(), "lstm": [h.copy() for h in self._h]}

    def load_env_state_dict(self, d: dict[str, Any]) -> None:
        """Restore :meth:`env_state_dict` into this trainer's (freshly built) environments."""
        restore_env_state(self.env, d["vec"])
        self._obs = np.array(d["obs"], copy=True)
        self._episode_start = np.array(d["episode_start"], copy=True)
        self._ep_ret = np.array(d["ep_ret"], copy=True)
        self._ep_len = np.array(d["ep_len"], copy=True)
        self._h = [np.array(h, copy=True) for h in d["lstm"]]

    def load_state_dict(self, d: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`: the run continues exactly as if never interrupted. A
        state without the environments' (subprocess environments, or written by an older
        version) restarts them at a fresh episode, seeded from the iteration count."""
        self.iteration, self.steps = int(d["iteration"]), int(d["steps"])
        self.episodes = int(d.get("episodes", 0))
        self.policy_net.load_state_dict(d["policy"])
        self.value_net.load_state_dict(d["value"])
        self.optimizer.load_state_dict(d["optimizer"])
        self.obs_norm.load_state_dict(d["obs_norm"])
        self.reward_scaler.load_state_dict(d["reward_scaler"])
        self.rng.bit_generator.state = d["rng"]
        torch.set_rng_state(d["torch_rng"])
        self.episode_returns.extend(d.get("episode_returns", []))
        self.episode_lengths.extend(d.get("episode_lengths", []))
        if d.get("env_state") is not None and hasattr(self.env, "envs"):
            self.load_env_state_dict(d["env_state"])
        else:
            self._reset_envs(self.config.seed + 1_000_003 * self.iteration)

    def close(self) -> None:
        self.env.close()
