"""The one episode loop: an agent's episodes, natural or under an attack, and their returns.

Protocol (ATLA paper, Sec. 6): deterministic (mean-action) episodes, the environment's own time
limit (1000 steps for MuJoCo), the TRUE (unscaled) episode return; report mean, std, min, max.
Every command of the package (``python -m samdp.deep.evaluate``, ``python -m samdp.deep.attack``,
the attack suite, sweeps, learned-attack selection) runs its episodes here.

Seeding rule. Episode ``k`` (``k = 0, 1, ...``) starts from ``env.reset(seed=seed + k)``, so every
attack and the natural run see the same initial states; an attack is reset with
``attack.reset(n, seed=seed + k0)`` at the start of each block of ``n`` lockstep episodes that
begins with episode ``k0``. Commands default to ``seed = EVAL_SEED`` (10000, away from the
training seeds).

Lockstep. ``batch`` episodes run at once (one env each): the agent and the attack are called once
per time step on a ``(batch, obs_dim)`` array, so a gradient attack costs one batched computation
per step; an episode that has ended is no longer stepped. The agent's batched matrix products
round differently for different batch sizes, and over 1000 chaotic MuJoCo steps one rounding
difference moves a return by several units, so natural episodes run one at a time by default
(``batch=1``): a natural return is then the same in every command and equal to the one recorded
in a shipped agent's ``eval.json``. Under an attack the default is ``min(episodes, 50)``.

Every perturbed observation is checked against the ball (``RuntimeError`` if an attack ever
leaves it). Numbers depend on the environment version (Gymnasium ``-v5`` here; the paper used
gym ``-v2`` on MuJoCo 1.5): :class:`EpisodeBatch` records the env id.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from samdp.checks import check_values

__all__ = ["EVAL_SEED", "EpisodeBatch", "run_episodes", "perturbed", "raw_env_steps_per_s"]

#: Default seed of evaluation episodes (episode ``k`` resets with ``EVAL_SEED + k``).
EVAL_SEED = 10_000
#: Default number of lockstep episodes under an attack.
ATTACK_BATCH = 50


@dataclass(frozen=True)
class EpisodeBatch:
    """Episodes of one agent (natural or under one attack).

    Attributes
    ----------
    returns : tuple of float
        True (unscaled) return of each episode, ``(E,)``.
    lengths : tuple of int
        Length of each episode in steps, ``(E,)``.
    steps : int
        Agent steps in total.
    seconds : float
        Wall time of the loop.
    env_id : str
    seed : int
        Episode ``k`` was reset with ``seed + k``.
    deterministic : bool
        Whether the agent used its mean action.
    attack : str
        Name of the attack (``"none"`` without one).
    """

    returns: tuple[float, ...]
    lengths: tuple[int, ...]
    steps: int
    seconds: float
    env_id: str = ""
    seed: int = EVAL_SEED
    deterministic: bool = True
    attack: str = "none"

    @property
    def episodes(self) -> int:
        return len(self.returns)

    @property
    def mean(self) -> float:
        return float(np.mean(self.returns))

    @property
    def std(self) -> float:
        """Population standard deviation of the returns."""
        return float(np.std(self.returns))

    @property
    def min(self) -> float:
        return float(np.min(self.returns))

    @property
    def max(self) -> float:
        return float(np.max(self.returns))

    @property
    def steps_per_s(self) -> float:
        return self.steps / self.seconds if self.seconds > 0 else math.nan

    def to_dict(self) -> dict[str, Any]:
        """``{"env_id", "returns", "lengths", "seed", "deterministic", "attack", "episodes",
        "mean", "std", "min", "max"}`` (the fields of an ``eval.json``)."""
        return {"env_id": self.env_id, "returns": list(self.returns),
                "lengths": list(self.lengths), "seed": self.seed,
                "deterministic": self.deterministic, "attack": self.attack,
                "episodes": self.episodes, "mean": self.mean, "std": self.std, "min": self.min,
                "max": self.max}


def run_episodes(agent: Any, attack: Any = None, episodes: int = 50, seed: int = EVAL_SEED, *,
                 env_id: str | None = None, batch: int | None = None,
                 max_steps: int | None = None, deterministic: bool = True,
                 progress: bool = False) -> EpisodeBatch:
    """Episodes of ``agent``, its normalised observations perturbed by ``attack`` (or not).

    Parameters
    ----------
    agent : samdp.deep.agents.agent.Agent
        The agent (its normaliser stays frozen).
    attack : Attack, optional
        An object with ``reset(batch, seed)`` and ``perturb(obs (B, D)) -> (B, D)`` and ``eps``
        (:class:`samdp.deep.attacks.Attack`); None: natural episodes.
    episodes : int
        Number of episodes (paper: 50).
    seed : int
        Episode ``k`` starts from ``reset(seed=seed + k)`` (see the module docstring).
    env_id : str, optional
        Default ``agent.meta["env_id"]``.
    batch : int, optional
        Episodes run in lockstep; default 1 without an attack, ``min(episodes, 50)`` with one.
    max_steps : int, optional
        Time limit in steps (default: the environment's own).
    deterministic : bool
        Mean actions (the protocol) or samples from the agent's Gaussian.
    progress : bool
        Print each episode's return to stderr as it ends.
    """
    import gymnasium as gym

    from samdp.deep.envs.vector import check_env_id

    if attack is not None and not callable(getattr(attack, "perturb", None)):
        raise TypeError(f"attack must be an Attack (with reset() and perturb()), got "
                        f"{type(attack).__name__}; pass the environment as env_id=...")
    check_values({"episodes": episodes, "seed": seed, "max_steps": max_steps, "batch": batch})
    env_id = env_id or agent.meta.get("env_id")
    if not env_id:
        raise ValueError("the agent has no meta['env_id']; pass env_id")
    check_env_id(env_id)
    B = int(min(episodes, batch or (1 if attack is None else ATTACK_BATCH)))
    if B < 1:
        raise ValueError(f"batch must be >= 1, got {batch}")
    kw = {} if max_steps is None else {"max_episode_steps": int(max_steps)}
    envs = [gym.make(env_id, **kw) for _ in range(B)]
    if envs[0].observation_space.shape != (agent.obs_dim,):
        for e in envs:
            e.close()
        raise ValueError(f"{env_id} observations have shape {envs[0].observation_space.shape}, "
                         f"the agent expects ({agent.obs_dim},)")
    eps = getattr(attack, "eps", 0.0)
    returns, lengths = np.zeros(episodes), np.zeros(episodes, dtype=np.int64)
    steps = 0
    t0 = time.perf_counter()
    try:
        for k0 in range(0, episodes, B):
            n = min(B, episodes - k0)
            obs = np.stack([envs[i].reset(seed=seed + k0 + i)[0] for i in range(n)])
            active = np.ones(n, bool)
            ret, ln = np.zeros(n), np.zeros(n, dtype=np.int64)
            state = agent.initial_state(n)
            if attack is not None:
                attack.reset(n, seed=seed + k0)
            while active.any():
                o = agent.normalize(obs)
                o_hat = o if attack is None else perturbed(attack, o, eps)
                a, state = agent.act_normalized(o_hat, state, deterministic=deterministic)
                for i in np.flatnonzero(active):
                    ob, r, term, trunc, _ = envs[i].step(a[i])
                    obs[i] = ob
                    ret[i] += r
                    ln[i] += 1
                    steps += 1
                    if term or trunc:
                        active[i] = False
                        if progress:
                            print(f"episode {k0 + i + 1}/{episodes}: return {ret[i]:.1f}, "
                                  f"length {ln[i]}", file=sys.stderr)
            returns[k0:k0 + n], lengths[k0:k0 + n] = ret, ln
    finally:
        for e in envs:
            e.close()
    name = "none" if attack is None else str(getattr(attack, "name", type(attack).__name__))
    return EpisodeBatch(tuple(float(x) for x in returns), tuple(int(x) for x in lengths), steps,
                        time.perf_counter() - t0, env_id, int(seed), bool(deterministic), name)


def perturbed(attack: Any, obs: np.ndarray, eps: float) -> np.ndarray:
    """``attack.perturb(obs)``, checked to stay in the l_inf ball of radius ``eps`` around
    ``obs`` (normalised units, float tolerance 1e-5); ``RuntimeError`` naming the attack if not."""
    o_hat = attack.perturb(obs)
    dev = float(np.abs(o_hat - obs).max())
    if not dev <= eps + 1e-5:
        raise RuntimeError(f"attack {attack!r} left the ball: |s_hat - s|_inf = {dev} > "
                           f"eps = {eps}")
    return o_hat


def raw_env_steps_per_s(env_id: str, steps: int = 5000, seed: int = 0) -> float:
    """Steps/s of the bare environment with pre-drawn random actions (resets included)."""
    import gymnasium as gym

    env = gym.make(env_id)
    rng = np.random.default_rng(seed)
    low, high = env.action_space.low, env.action_space.high
    acts = rng.uniform(low, high, size=(steps, low.shape[0])).astype(np.float32)
    env.reset(seed=seed)
    t0 = time.perf_counter()
    for t in range(steps):
        _, _, term, trunc, _ = env.step(acts[t])
        if term or trunc:
            env.reset()
    dt = time.perf_counter() - t0
    env.close()
    return steps / dt
