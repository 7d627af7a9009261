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
- a SAME_STEP ``SyncVectorEnv`` is stepped by :func:`step_vec_env` (same transitions, without
  gymnasium's per-step info batching); the LSTM policy and value nets act in one numpy step.

LSTM (as CleanRL's ``ppo_atari_lstm.py``): the policy and value states at the start of
each rollout are kept; the rollout is cut into episode segments (a segment that continues an
episode from the previous rollout starts from the kept state, the others from zeros), padded, and
cut into ``bptt_len``-step chunks. Each epoch recomputes the (detached) state entering every chunk
with the current parameters, then takes gradient steps over minibatches of chunks: truncated BPTT
with the state carried across chunks. With one minibatch this is the reference's full-batch
update; it is then computed in one pass (the entering states are by-products of the gradient
forward, chunk column by chunk column) and, where no regulariser reads the padded outputs, on
each chunk's real steps only (:meth:`PPOTrainer._chunked_forward`; tested against the two-pass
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
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from samdp.deep.agents.agent import Agent, library_version
from samdp.deep.engine.config import PPOConfig
from samdp.deep.engine.networks import (
    LSTMState,
    gaussian_entropy,
    gaussian_log_prob,
    lstm_pair_snapshot,
    make_networks,
    mlp_snapshot,
)
from samdp.deep.engine.normalize import ObsNormalizer, RewardScaler
from samdp.deep.engine.numpy_ppo import LossSettings, NumpyMLPStep
from samdp.deep.engine.rollout import RolloutBuffer, build_sequence_layout, compute_gae
from samdp.deep.engine.threads import set_threads
from samdp.deep.envs.state import capture_env_state, restore_env_state
from samdp.deep.envs.vector import action_bounds, make_vec_env, vec_env_from_fn

__all__ = ["PPOTrainer", "ObsRole", "step_vec_env", "length_groups", "forward_trimmed"]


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


_TRIM_GROUPS = 4  # groups of similar real length per chunk column (see _chunked_forward)


def length_groups(lengths: torch.Tensor, n_groups: int = _TRIM_GROUPS
                  ) -> list[tuple[torch.Tensor, int]]:
    """Split sequences into ``n_groups`` groups of similar real length, longest first.

    Parameters
    ----------
    lengths : Tensor of int, shape (M,)
        Real length of each sequence (its real steps are a prefix, the rest padding), M >= 1.
    n_groups : int
        Number of groups (at most M are made).

    Returns
    -------
    list of (Tensor of int, int)
        ``(idx, L)`` per group: indices into ``lengths`` (sorted by decreasing length, stable;
        the concatenated ``idx`` are a permutation of ``0 .. M - 1``) and the group's longest
        real length ``L``. A causal network run on ``x[idx, :L]`` gives every real step's output
        of a run on the whole padded batch.
    """
    order = torch.argsort(lengths, descending=True, stable=True)
    return [(g, int(lengths[g].max()))
            for g in torch.tensor_split(order, min(n_groups, order.numel()))]


def forward_trimmed(net: Any, x: torch.Tensor, state: LSTMState, lengths: torch.Tensor,
                    n_groups: int = _TRIM_GROUPS) -> tuple[torch.Tensor, LSTMState]:
    """A recurrent ``net`` over padded sequences, each group of similar real length
    (:func:`length_groups`) cut after its longest real step.

    Parameters
    ----------
    net : callable
        ``net(x (n, L, D), LSTMState) -> (out (n, L, ...), LSTMState)``, causal.
    x : Tensor, shape (M, C, D)
        Sequences whose real steps are a prefix (``lengths``), the rest padding.
    state : LSTMState
        Entering each sequence, ``h``, ``c`` of shape ``(layers, M, H)``.
    lengths : Tensor of int, shape (M,)
        Real steps per sequence, at least one in all.

    Returns
    -------
    out : Tensor, shape (M, C, ...)
        In the order of ``x``: the network's outputs on the real steps (the values a run over the
        whole padded batch gives), zeros on the padded slots.
    state : LSTMState
        After each sequence's group length ``L`` (its own last state only where it is that long,
        e.g. a full sequence); a sequence without a real step keeps ``state``.
    """
    C = x.shape[1]
    groups = length_groups(lengths, n_groups)  # longest first
    if groups[0][1] == 0:
        raise ValueError("forward_trimmed: no sequence has a real step")
    outs, hs, cs = [], [], []
    for idx, L in groups:
        h0, c0 = state.h[:, idx], state.c[:, idx]
        if L == 0:  # no real step: zeros shaped like the first (longest) group's output
            outs.append(outs[0].new_zeros((idx.numel(), *outs[0].shape[1:])))
            hs.append(h0)
            cs.append(c0)
            continue
        out, st = net(x[idx, :L], LSTMState(h0, c0))
        if L < C:
            out = torch.nn.functional.pad(out, [0, 0] * (out.dim() - 2) + [0, C - L])
        outs.append(out)
        hs.append(st.h)
        cs.append(st.c)
    inv = torch.argsort(torch.cat([idx for idx, _ in groups]))  # grouped -> x's order
    return (torch.cat(outs)[inv],
            LSTMState(torch.cat(hs, 1)[:, inv], torch.cat(cs, 1)[:, inv]))


def step_vec_env(env: Any, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                          np.ndarray, dict[str, Any]]:
    """``env.step(actions)``, for a SAME_STEP ``SyncVectorEnv`` without its per-step info batching.

    Steps and resets the sub-environments exactly as ``SyncVectorEnv.step`` does (same calls, same
    order, same observations, rewards and flags); the returned info holds only ``final_obs`` (an
    object array, None for the environments that did not end), the one entry the rollout reads.
    Any other environment is stepped through its own ``step``.
    """
    if type(env) is not SyncVectorEnv or env.autoreset_mode != AutoresetMode.SAME_STEP:
        return env.step(actions)
    N = len(env.envs)
    obs = np.empty((N, *env.single_observation_space.shape), env.single_observation_space.dtype)
    rew = np.zeros(N)
    term, trunc = np.zeros(N, bool), np.zeros(N, bool)
    info: dict[str, Any] = {}
    for i, e in enumerate(env.envs):
        o, rew[i], term[i], trunc[i], _ = e.step(actions[i])
        if term[i] or trunc[i]:
            if "final_obs" not in info:
                info["final_obs"] = np.full(N, None, dtype=object)
            info["final_obs"][i] = o
            o, _ = e.reset()
        obs[i] = o
    env._autoreset_envs = term | trunc
    return obs, rew, term, trunc, info


class PPOTrainer:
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
    environments) and :meth:`extra_policy_loss` (a regulariser on a minibatch).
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
        try:  # fused CPU Adam: same algorithm, ~1.5x faster per step at these sizes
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

    def extra_policy_loss(self, obs: torch.Tensor, mean: torch.Tensor) -> torch.Tensor | None:
        """Extra loss on a minibatch (SA-PPO's regulariser); None for PPO."""
        return None

    def extra_policy_loss_seq(self, x: torch.Tensor, state: LSTMState, mean: torch.Tensor,
                              mask: torch.Tensor) -> torch.Tensor | None:
        """LSTM form of :meth:`extra_policy_loss`, on a minibatch of BPTT chunks.

        ``x (M, C, D)`` chunks, ``state`` the (detached) policy state entering each chunk,
        ``mean (M, C, A)`` with its graph, ``mask (M, C)`` the real steps. Default: the per-step
        hook on the real steps. (A recurrent SA regulariser overrides it: it must perturb whole
        chunks; one that reads real steps only sets :attr:`seq_loss_masks_padding`.)
        """
        return self.extra_policy_loss(x[mask], mean[mask])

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
        buf.next_obs[-1] = self.perturb_obs(self.obs_norm(obs, update=False), ObsRole.NEXT,
                                            all_envs)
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
            stats = {"approx_kl": float(((ratio - 1) - log_ratio).mean()),
                     "clip_frac": float(((ratio - 1).abs() > cfg.clip_eps).float().mean()),
                     "ratio_dev": float((ratio - 1).abs().max())}
        return pg_loss, v_loss, entropy, stats

    def _step(self, loss: torch.Tensor) -> None:
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if self.config.max_grad_norm > 0:
            torch.nn.utils.clip_grad_norm_(self.policy_net.parameters(), self.config.max_grad_norm)
            torch.nn.utils.clip_grad_norm_(self.value_net.parameters(), self.config.max_grad_norm)
        self.optimizer.step()

    # -- update: MLP --------------------------------------------------------------------------
    def _prepare_mlp(self, buf: RolloutBuffer) -> dict[str, torch.Tensor]:
        T, N = buf.r_t.shape
        obs = torch.from_numpy(buf.obs.reshape(T * N, -1))
        act = torch.from_numpy(buf.act.reshape(T * N, -1))
        with torch.no_grad():
            v = self.value_net(obs)
            v_next = self.value_net(torch.from_numpy(buf.next_obs.reshape(T * N, -1)))
            old_logp = gaussian_log_prob(act, self.policy_net(obs), self.policy_net.log_std)
        adv, ret = compute_gae(buf.r_t, v.numpy().reshape(T, N), v_next.numpy().reshape(T, N),
                               buf.terminated_t, buf.done_t, self.config.gamma,
                               self.config.gae_lambda)
        return {"obs": obs, "act": act, "old_logp": old_logp, "old_v": v,
                "adv": torch.from_numpy(adv.reshape(-1)), "ret": torch.from_numpy(ret.reshape(-1))}

    def _update_mlp(self, buf: RolloutBuffer) -> dict[str, float]:
        if self.update_backend == "numpy":
            return self._update_mlp_numpy(buf)
        if self.update_backend != "torch":
            raise ValueError(f"update_backend must be 'numpy' or 'torch', got {self.update_backend!r}")
        return self._update_mlp_torch(buf)

    def _numpy_step(self) -> NumpyMLPStep:
        if self._np_step is None:
            cfg = self.config
            self._np_step = NumpyMLPStep(
                self.policy_net, self.value_net, self.optimizer,
                LossSettings(clip_eps=cfg.clip_eps, clip_value=cfg.clip_value,
                             value_clip_eps=cfg.value_clip_eps, entropy_coef=cfg.entropy_coef,
                             normalize_advantages=cfg.normalize_advantages,
                             max_grad_norm=cfg.max_grad_norm, adam_eps=cfg.adam_eps,
                             betas=tuple(self.optimizer.param_groups[0]["betas"])))
        return self._np_step

    def _extra_grad_fn(self, obs: np.ndarray, step: NumpyMLPStep):
        """The :meth:`extra_policy_loss` hook for the numpy step: evaluated in torch at the current
        parameters, returned as gradients (see :meth:`NumpyMLPStep.loss_and_grad`)."""
        params = list(self.policy_net.parameters())

        def f(mean: np.ndarray):
            step.store_params()
            mean_t = torch.from_numpy(mean).requires_grad_(True)
            extra = self.extra_policy_loss(torch.from_numpy(obs), mean_t)
            if extra is None:
                return None, None, None
            grads = torch.autograd.grad(extra, [mean_t, *params], allow_unused=True)
            flat = np.concatenate([np.zeros(p.numel(), np.float32) if g is None
                                   else g.reshape(-1).numpy() for p, g in zip(params, grads[1:],
                                                                              strict=True)])
            dm = None if grads[0] is None else grads[0].numpy()
            return dm, flat, float(extra.detach())

        return f

    def _update_mlp_numpy(self, buf: RolloutBuffer) -> dict[str, float]:
        """:meth:`_update_mlp_torch` with the minibatch step in numpy (same minibatches, same
        order, same losses; float32 rounding aside)."""
        cfg = self.config
        d = self._prepare_mlp(buf)
        B, D = d["obs"].shape
        A = d["act"].shape[1]
        data = np.concatenate([d["obs"].numpy(), d["act"].numpy(),
                               np.stack([d[k].numpy() for k in ("old_logp", "adv", "old_v", "ret")],
                                        axis=1)], axis=1)
        step = self._numpy_step()
        step.load()
        hook = type(self).extra_policy_loss is not PPOTrainer.extra_policy_loss
        lr_p, lr_v = (g["lr"] for g in self.optimizer.param_groups)
        stats: dict[str, float] = {}
        st: dict[str, float] = {}
        for epoch in range(cfg.epochs):
            perm = self.rng.permutation(B)
            for k, mb in enumerate(np.array_split(perm, cfg.num_minibatches)):
                x = data[mb]
                obs = np.ascontiguousarray(x[:, :D])
                want = (epoch == 0 and k == 0) or (epoch == cfg.epochs - 1 and
                                                   k == cfg.num_minibatches - 1)
                st = step.loss_and_grad(obs, x[:, D:D + A], x[:, D + A], x[:, D + A + 1],
                                        x[:, D + A + 2], x[:, D + A + 3],
                                        extra_grad=self._extra_grad_fn(obs, step) if hook else None,
                                        want_stats=want)
                step.adam_step(lr_p, lr_v)
                if epoch == 0 and k == 0:
                    stats["ratio_dev0"] = st["ratio_dev"]
        step.store()
        stats.update({k: st[k] for k in ("pg_loss", "v_loss", "entropy", "approx_kl", "clip_frac")})
        return stats

    def _update_mlp_torch(self, buf: RolloutBuffer) -> dict[str, float]:
        """The autograd reference of the MLP update (``update_backend = "torch"``)."""
        cfg = self.config
        d = self._prepare_mlp(buf)
        B = d["obs"].shape[0]
        stats: dict[str, float] = {}
        for epoch in range(cfg.epochs):
            perm = torch.from_numpy(self.rng.permutation(B))
            for k, mb in enumerate(torch.tensor_split(perm, cfg.num_minibatches)):
                obs = d["obs"][mb]
                mean = self.policy_net(obs)
                v = self.value_net(obs)
                want = (epoch == 0 and k == 0) or (epoch == cfg.epochs - 1 and
                                                   k == cfg.num_minibatches - 1)
                pg, vl, ent, st = self._losses(mean, self.policy_net.log_std, d["act"][mb],
                                               d["old_logp"][mb], d["adv"][mb], v,
                                               d["old_v"][mb], d["ret"][mb], want_stats=want)
                loss = pg + vl - cfg.entropy_coef * ent
                extra = self.extra_policy_loss(obs, mean)
                if extra is not None:
                    loss = loss + extra
                self._step(loss)
                if epoch == 0 and k == 0:
                    stats["ratio_dev0"] = st["ratio_dev"]
        stats.update(pg_loss=pg.item(), v_loss=vl.item(), entropy=ent.item(),
                     approx_kl=st["approx_kl"], clip_frac=st["clip_frac"])
        return stats

    # -- update: LSTM -------------------------------------------------------------------------
    def _segment_init_states(self, layout, which: int) -> LSTMState:
        """Initial (h, c) of every segment for the policy (which=0) or value net (which=1)."""
        h0, c0 = self._rollout_start_state[2 * which], self._rollout_start_state[2 * which + 1]
        keep = ~layout.starts_episode[:, None]
        h = np.where(keep, h0[layout.env], 0.0).astype(np.float32)
        c = np.where(keep, c0[layout.env], 0.0).astype(np.float32)
        return LSTMState(torch.from_numpy(h)[None], torch.from_numpy(c)[None])

    def _prepare_lstm(self, buf: RolloutBuffer) -> dict[str, Any]:
        cfg = self.config
        T, N = buf.r_t.shape
        L = build_sequence_layout(buf.done_t, buf.episode_start, cfg.bptt_len)
        x = torch.from_numpy(L.inputs(buf.obs, buf.next_obs))
        act = torch.from_numpy(L.gather(buf.act))
        valid = torch.from_numpy(L.valid)
        s_pol, s_val = self._segment_init_states(L, 0), self._segment_init_states(L, 1)
        with torch.no_grad():
            mean, _ = self.policy_net(x, s_pol)
            old_logp = gaussian_log_prob(act, mean, self.policy_net.log_std)
            v_pad, _ = self.value_net(x, s_val)
        v_pad_np = v_pad.numpy()
        v_next_pad = np.zeros_like(v_pad_np)
        v_next_pad[:, :-1] = v_pad_np[:, 1:]
        v = L.scatter(v_pad_np, T, N)
        v_next = L.scatter(v_next_pad, T, N)
        adv, ret = compute_gae(buf.r_t, v, v_next, buf.terminated_t, buf.done_t, cfg.gamma,
                               cfg.gae_lambda)
        B, P = L.valid.shape
        K, C = P // cfg.bptt_len, cfg.bptt_len

        def chunks(t: torch.Tensor) -> torch.Tensor:  # (B, P, ...) -> (B*K, C, ...)
            return t.reshape(B * K, C, *t.shape[2:])

        keep = chunks(valid).any(dim=1)
        return {"x": x, "s_pol": s_pol, "s_val": s_val, "keep": keep, "B": B, "K": K,
                "valid_rows": chunks(valid).sum(dim=1),
                "xc": chunks(x)[keep], "act": chunks(act)[keep], "valid": chunks(valid)[keep],
                "old_logp": chunks(old_logp)[keep], "old_v": chunks(v_pad)[keep],
                "adv": chunks(torch.from_numpy(L.gather(adv)))[keep],
                "ret": chunks(torch.from_numpy(L.gather(ret)))[keep]}

    @staticmethod
    def _stack_chunk_states(states: list[LSTMState], keep: torch.Tensor) -> LSTMState:
        # states[k].h: (1, B, H) -> (1, B, K, H) -> (1, B*K, H), segment-major like chunks()
        h = torch.stack([s.h for s in states], dim=2).flatten(1, 2)[:, keep]
        c = torch.stack([s.c for s in states], dim=2).flatten(1, 2)[:, keep]
        return LSTMState(h.contiguous(), c.contiguous())

    def _chunked_forward(self, net, d: dict[str, Any], init: LSTMState, trim: bool = False
                         ) -> tuple[torch.Tensor, LSTMState]:
        """``net`` over every kept chunk, with gradient, in the order of ``d["xc"]``, and the
        (detached) state entering each chunk.

        One pass of truncated BPTT: chunk column ``k`` of all segments, from the detached state
        after column ``k - 1``. At the epoch's parameters this is the same function as
        :meth:`_LSTMCore.chunk_states` (a no-gradient pass) followed by a forward of all chunks
        from those states, without the first pass. Valid for one minibatch per epoch only (the
        parameters do not change between chunks).

        ``trim``: run each column's chunks in up to ``_TRIM_GROUPS`` groups of similar real length
        (:func:`length_groups`), each cut after its longest real step (real steps are a prefix of
        every chunk, and only a full chunk carries its state on). Outputs on the padded slots are
        then zeros instead of the network's output on padding: only for losses that mask those
        slots out.
        """
        B, K, C = d["B"], d["K"], self.config.bptt_len
        keep = d["keep"].view(B, K)
        n_valid = d["valid_rows"].view(B, K)  # real steps in each chunk
        h, c = init.h, init.c
        outs, hs, cs, ids = [], [], [], []
        for k in range(K):
            rows = torch.nonzero(keep[:, k]).squeeze(1)
            if rows.numel() == 0:
                break
            hk, ck = h[:, rows], c[:, rows]
            xk = d["x"][rows, k * C:(k + 1) * C]
            if trim:
                out, st = forward_trimmed(net, xk, LSTMState(hk, ck), n_valid[rows, k])
            else:
                out, st = net(xk, LSTMState(hk, ck))
            outs.append(out)
            hs.append(hk)
            cs.append(ck)
            ids.append(rows * K + k)
            if k + 1 < K:  # rows with a next chunk are full (length C), so their state is right
                h, c = h.clone(), c.clone()
                h[:, rows] = st.h.detach()
                c[:, rows] = st.c.detach()
        # column-major -> the segment-major order of the kept chunks (that of d["xc"])
        order = torch.argsort(torch.cat(ids))
        return (torch.cat(outs)[order],
                LSTMState(torch.cat(hs, 1)[:, order], torch.cat(cs, 1)[:, order]))

    def _update_lstm(self, buf: RolloutBuffer) -> dict[str, float]:
        cfg = self.config
        d = self._prepare_lstm(buf)
        M = d["xc"].shape[0]
        n_mb = min(cfg.num_minibatches, M)
        one_pass = n_mb == 1 and self.update_backend == "numpy"
        # padded outputs of the policy are only masked out when no regulariser reads them
        trim = (type(self).extra_policy_loss_seq is PPOTrainer.extra_policy_loss_seq
                or self.seq_loss_masks_padding)
        stats: dict[str, float] = {}
        for epoch in range(cfg.epochs):
            if one_pass:  # chunk states and the gradient forward in one pass (same function)
                mean_all, sp = self._chunked_forward(self.policy_net, d, d["s_pol"], trim=trim)
                v_all, sv = self._chunked_forward(self.value_net, d, d["s_val"], trim=True)
            else:
                sp = self._stack_chunk_states(
                    self.policy_net.chunk_states(d["x"], cfg.bptt_len, d["s_pol"]), d["keep"])
                sv = self._stack_chunk_states(
                    self.value_net.chunk_states(d["x"], cfg.bptt_len, d["s_val"]), d["keep"])
            perm = torch.from_numpy(self.rng.permutation(M))
            for k, mb in enumerate(torch.tensor_split(perm, n_mb)):
                xb = d["xc"][mb]
                if one_pass:
                    mean, v = mean_all[mb], v_all[mb]
                else:
                    mean, _ = self.policy_net(xb, LSTMState(sp.h[:, mb], sp.c[:, mb]))
                    v, _ = self.value_net(xb, LSTMState(sv.h[:, mb], sv.c[:, mb]))
                mask = d["valid"][mb]
                want = (epoch == 0 and k == 0) or (epoch == cfg.epochs - 1 and k == n_mb - 1)
                pg, vl, ent, st = self._losses(mean, self.policy_net.log_std, d["act"][mb],
                                               d["old_logp"][mb], d["adv"][mb], v,
                                               d["old_v"][mb], d["ret"][mb], mask=mask,
                                               want_stats=want)
                loss = pg + vl - cfg.entropy_coef * ent
                extra = self.extra_policy_loss_seq(
                    xb, LSTMState(sp.h[:, mb], sp.c[:, mb]), mean, mask)
                if extra is not None:
                    loss = loss + extra
                self._step(loss)
                if epoch == 0 and k == 0:
                    stats["ratio_dev0"] = st["ratio_dev"]
        stats.update(pg_loss=pg.item(), v_loss=vl.item(), entropy=ent.item(),
                     approx_kl=st["approx_kl"], clip_frac=st["clip_frac"], chunks=float(M))
        return stats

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
