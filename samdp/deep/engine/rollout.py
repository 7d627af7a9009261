"""Rollout storage, GAE with truncation bootstrapping, and the LSTM sequence layout (numpy).

Time-major arrays: ``x[t, n]`` is step ``t`` of environment ``n``. Names follow rlax: ``r_t`` is the
reward of the transition from ``s_t``; ``v_t = V(s_t)``; ``v_next_t`` is the value of the state that
follows ``s_t`` — the true last state ``final_obs`` when the episode was truncated there (time limit),
so truncation is bootstrapped, never treated as termination.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["compute_gae", "RolloutBuffer", "SequenceLayout", "build_sequence_layout"]


def compute_gae(r_t: np.ndarray, v_t: np.ndarray, v_next_t: np.ndarray,
                terminated_t: np.ndarray, done_t: np.ndarray, gamma: float,
                lam: float) -> tuple[np.ndarray, np.ndarray]:
    """Generalised advantage estimation (Schulman et al. 2016, https://arxiv.org/abs/1506.02438).

    Parameters
    ----------
    r_t, v_t, v_next_t : ndarray, shape (T, N)
        Rewards, values of ``s_t`` and values of the successor of ``s_t`` (for a truncated step,
        the value of the final observation; for the last step of the rollout, of the next state).
    terminated_t : ndarray of bool, shape (T, N)
        True where ``s_{t+1}`` is terminal (no bootstrap: ``V = 0`` there).
    done_t : ndarray of bool, shape (T, N)
        True where the episode ended after step ``t`` (terminated OR truncated): the advantage
        recursion is cut there, because step ``t + 1`` belongs to a new episode.
    gamma, lam : float
        Discount and GAE lambda.

    Returns
    -------
    adv_t, ret_t : ndarray, shape (T, N), float32
        Advantages and value targets ``ret_t = adv_t + v_t``.
    """
    r_t = np.asarray(r_t, dtype=np.float64)
    T = r_t.shape[0]
    not_term = 1.0 - np.asarray(terminated_t, dtype=np.float64)
    not_done = 1.0 - np.asarray(done_t, dtype=np.float64)
    if np.any(np.asarray(terminated_t) & ~np.asarray(done_t)):
        raise ValueError("terminated_t must imply done_t")
    delta = r_t + gamma * not_term * v_next_t - v_t
    adv = np.zeros_like(delta)
    last = np.zeros(delta.shape[1:])
    for t in range(T - 1, -1, -1):
        last = delta[t] + gamma * lam * not_done[t] * last
        adv[t] = last
    return adv.astype(np.float32), (adv + v_t).astype(np.float32)


@dataclass
class RolloutBuffer:
    """One iteration of experience, time-major, observations already normalised.

    Fields (``T`` steps, ``N`` envs, ``D`` obs dim, ``A`` action dim):
    ``obs (T, N, D)`` normalised observations the agent acted on; ``next_obs (T, N, D)``
    normalised successor (the final observation where the episode ended); ``act (T, N, A)`` the
    unclipped Gaussian samples; ``mean (T, N, A)`` the behaviour policy's mean (numpy rollout
    copy; PPO recomputes log-probs in torch, tests compare the two); ``r_t (T, N)`` scaled
    rewards; ``terminated_t``/``done_t (T, N)``; ``episode_start (N,)`` whether step 0 starts a
    new episode.
    """

    obs: np.ndarray
    next_obs: np.ndarray
    act: np.ndarray
    mean: np.ndarray
    r_t: np.ndarray
    terminated_t: np.ndarray
    done_t: np.ndarray
    episode_start: np.ndarray

    @classmethod
    def empty(cls, T: int, N: int, obs_dim: int, act_dim: int) -> RolloutBuffer:
        return cls(obs=np.zeros((T, N, obs_dim), np.float32),
                   next_obs=np.zeros((T, N, obs_dim), np.float32),
                   act=np.zeros((T, N, act_dim), np.float32),
                   mean=np.zeros((T, N, act_dim), np.float32),
                   r_t=np.zeros((T, N), np.float32),
                   terminated_t=np.zeros((T, N), bool),
                   done_t=np.zeros((T, N), bool),
                   episode_start=np.ones(N, bool))


@dataclass(frozen=True)
class SequenceLayout:
    """Rollout cut into per-episode segments, padded to a multiple of the BPTT chunk length.

    A segment is a maximal run of steps of one environment inside one episode. Segment ``b`` covers
    steps ``t0[b] .. t0[b] + length[b] - 1`` of env ``env[b]``; its padded input row holds those
    observations, then at position ``length[b]`` the successor of its last step (so that one pass
    also yields ``v_next``), then zeros.

    Fields: ``env, t0, length (B,)``; ``starts_episode (B,)`` (False only for a segment that
    continues an episode from the previous rollout, which then starts from the saved rollout
    state); ``t_idx, n_idx (B, P)`` flat-step indices of each padded slot (0 where invalid);
    ``valid (B, P)`` the slots that are real steps; ``chunk`` the BPTT length; ``P`` is a multiple of
    ``chunk``.
    """

    env: np.ndarray
    t0: np.ndarray
    length: np.ndarray
    starts_episode: np.ndarray
    t_idx: np.ndarray
    n_idx: np.ndarray
    valid: np.ndarray
    chunk: int

    @property
    def padded_len(self) -> int:
        return self.valid.shape[1]

    def gather(self, x: np.ndarray) -> np.ndarray:
        """Time-major ``x (T, N, ...)`` -> padded ``(B, P, ...)``, zeros outside valid slots."""
        out = x[self.t_idx, self.n_idx]
        out[~self.valid] = 0
        return out

    def inputs(self, obs: np.ndarray, next_obs: np.ndarray) -> np.ndarray:
        """Padded network input ``(B, P, D)``: segment observations, then the successor obs."""
        x = self.gather(obs)
        b = np.arange(len(self.length))
        last_t = self.t0 + self.length - 1
        x[b, self.length] = next_obs[last_t, self.env]
        return x

    def scatter(self, y: np.ndarray, T: int, N: int) -> np.ndarray:
        """Inverse of :meth:`gather` for valid slots: ``(B, P, ...)`` -> ``(T, N, ...)``."""
        out = np.zeros((T, N, *y.shape[2:]), dtype=y.dtype)
        out[self.t_idx[self.valid], self.n_idx[self.valid]] = y[self.valid]
        return out


def build_sequence_layout(done_t: np.ndarray, episode_start: np.ndarray,
                          chunk: int) -> SequenceLayout:
    """Cut a ``(T, N)`` rollout into episode segments (see :class:`SequenceLayout`)."""
    T, N = done_t.shape
    env, t0, length, starts = [], [], [], []
    for n in range(N):
        s = 0
        for t in range(T):
            if done_t[t, n] or t == T - 1:
                env.append(n)
                t0.append(s)
                length.append(t - s + 1)
                starts.append(bool(episode_start[n]) if s == 0 else True)
                s = t + 1
    env_a, t0_a, len_a = np.array(env), np.array(t0), np.array(length)
    P = int(np.ceil((len_a.max() + 1) / chunk) * chunk)
    j = np.arange(P)[None, :]
    valid = j < len_a[:, None]
    t_idx = np.where(valid, t0_a[:, None] + j, 0)
    n_idx = np.where(valid, env_a[:, None], 0)
    return SequenceLayout(env=env_a, t0=t0_a, length=len_a, starts_episode=np.array(starts),
                          t_idx=t_idx, n_idx=n_idx, valid=valid, chunk=int(chunk))
