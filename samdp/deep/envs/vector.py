"""Gymnasium continuous-control environments, vectorised.

Any Gymnasium id with a ``Box`` action space works (``Hopper-v5``, ``Walker2d-v5``,
``HalfCheetah-v5``, ``Ant-v5``, ...). Vector environments use ``AutoresetMode.SAME_STEP``: when an
episode ends, ``step`` returns the first observation of the next episode and puts the last one in
``info["final_obs"]``, so a time-limit truncation can be bootstrapped with ``V(final_obs)``
(the reference treated time-limit ends as terminal). Gymnasium's default ``NEXT_STEP`` mode
would instead insert a dummy transition after every episode end.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AsyncVectorEnv, AutoresetMode, SyncVectorEnv

from samdp.checks import did_you_mean

__all__ = ["step_vec_env", "check_env_id", "make_env", "make_vec_env", "vec_env_from_fn", "VECTORIZATIONS",
           "V2_MODEL_IDS"]

VECTORIZATIONS = ("sync", "async")

#: Gymnasium ``-v5`` environments on the model file of gym ``-v2`` where the two differ:
#: Walker2d-v5 gives both feet friction 1.9, -v2 (Gymnasium's ``walker2d.xml``) 0.9 and 1.9.
V2_MODEL_IDS: dict[str, str] = {"v2model/Walker2d-v5": "walker2d.xml"}
for _id, _xml in V2_MODEL_IDS.items():
    if _id not in gym.registry:
        gym.register(id=_id, entry_point="gymnasium.envs.mujoco.walker2d_v5:Walker2dEnv",
                     kwargs={"xml_file": _xml}, max_episode_steps=1000)


def check_env_id(env_id: str) -> None:
    """Raise ``ValueError`` (with close matches) unless ``env_id`` is a registered Gymnasium id."""
    if env_id not in gym.registry:
        raise ValueError(f"unknown Gymnasium environment {env_id!r}"
                         f"{did_you_mean(env_id, gym.registry)}")


def make_env(env_id: str) -> gym.Env:
    """One environment with a continuous (Box) action space; ``ValueError`` otherwise."""
    check_env_id(env_id)
    env = gym.make(env_id)
    if not isinstance(env.action_space, gym.spaces.Box):
        env.close()
        raise ValueError(f"{env_id} has action space {env.action_space}; PPO here needs a Box")
    if not isinstance(env.observation_space, gym.spaces.Box) or \
            len(env.observation_space.shape) != 1:
        env.close()
        raise ValueError(f"{env_id} needs a flat Box observation space, "
                         f"got {env.observation_space}")
    return env


def make_vec_env(env_id: str, num_envs: int = 1, vectorization: str = "sync",
                 max_episode_steps: int | None = None) -> gym.vector.VectorEnv:
    """``num_envs`` copies of ``env_id`` in a SAME_STEP-autoreset vector env.

    Parameters
    ----------
    env_id : str
        Gymnasium id.
    num_envs : int
        Number of copies (reference: 1 actor).
    vectorization : {"sync", "async"}
        ``SyncVectorEnv`` (default; no process overhead) or ``AsyncVectorEnv`` (subprocesses).
    max_episode_steps : int, optional
        Time limit (truncation) in steps; None or 0 keeps the registered one.
    """
    if num_envs < 1:
        raise ValueError(f"num_envs must be >= 1, got {num_envs}")
    if vectorization not in VECTORIZATIONS:
        raise ValueError(f"vectorization must be one of {VECTORIZATIONS}, got {vectorization!r}")
    make_env(env_id).close()  # validate once, in this process, with a clear error
    kw = {"max_episode_steps": int(max_episode_steps)} if max_episode_steps else {}
    fns = [lambda: gym.make(env_id, **kw) for _ in range(num_envs)]
    cls = SyncVectorEnv if vectorization == "sync" else AsyncVectorEnv
    return cls(fns, autoreset_mode=AutoresetMode.SAME_STEP)


def vec_env_from_fn(env_fn, num_envs: int = 1) -> gym.vector.VectorEnv:
    """SAME_STEP ``SyncVectorEnv`` of ``num_envs`` copies of ``env_fn()``.

    ``env_fn`` may also be a ready ``VectorEnv`` (returned as is after a space check).
    """
    if isinstance(env_fn, gym.vector.VectorEnv):
        venv = env_fn
    else:
        venv = SyncVectorEnv([env_fn for _ in range(num_envs)],
                             autoreset_mode=AutoresetMode.SAME_STEP)
    if not isinstance(venv.single_action_space, gym.spaces.Box) or \
            len(venv.single_observation_space.shape) != 1:
        venv.close()
        raise ValueError("env_fn must build an env with a Box action space and a flat Box "
                         "observation space")
    return venv


def action_bounds(space: gym.spaces.Box) -> tuple[np.ndarray, np.ndarray]:
    """``(low, high)`` float32 arrays of a (single or batched) Box action space."""
    return space.low.astype(np.float32), space.high.astype(np.float32)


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
