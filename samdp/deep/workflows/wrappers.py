"""Run your own evaluation loop under attack: :class:`ObservationAttack`, a Gymnasium wrapper.

::

    victim = samdp.deep.agents.adapters.from_sb3("ppo_hopper.zip", "Hopper-v5", "vecnormalize.pkl")
    env = ObservationAttack(gym.make("Hopper-v5"), "mad", victim, eps=0.075)
    obs, _ = env.reset(seed=0)
    action, _ = model.predict(vecnormalize.normalize_obs(obs), deterministic=True)  # as before

Every observation the wrapper returns is the attacked one; the environment's true state is
untouched (``info["clean_obs"]`` holds the clean observation after each step). The attack works
where the attacks always do, on the victim's NORMALISED observation ``s = victim.normalize(obs)``:
``s_hat = project_linf(attack.perturb(s), s, eps)`` (the one projection every attack uses, applied
again here so that any object with the attack protocol stays inside the ball).

What comes back is what the user's policy consumes, the RAW observation
``obs_hat = victim.denormalize(s_hat)`` (for a victim without normalisation ``s`` is the raw
observation and ``obs_hat = s_hat``, exactly). Exactness with a normaliser: ``obs_hat`` is the
float64 inverse ``s_hat * scale + mean`` cast to the observation space's dtype, so the policy's
own normaliser maps it back to ``s_hat`` up to that one rounding divided by ``scale`` (below 1e-6
normalised units for float64 observations such as MuJoCo's; for float32 ones about
``1e-7 * |obs| / scale``), except on components where ``|s_hat|`` exceeds the normaliser's clip
(10), which it clips back: there the policy sees ``+-clip``, a point still inside the ball.
``obs_hat`` may lie outside the observation space's bounds.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from samdp.deep.attacks.projection import project_linf

__all__ = ["ObservationAttack"]


class ObservationAttack(gym.ObservationWrapper):
    """Apply an attack to every observation of ``env`` (see module docstring).

    Parameters
    ----------
    env : gymnasium.Env
        One environment with a flat Box observation space.
    attack : Attack or str
        An attack object built against ``victim`` (``reset``/``perturb``/``eps``), or an attack
        name, then built (and, for a learned attack, trained) here with ``eps``, ``seed``,
        ``steps``.
    victim : victim or policy
        Anything :func:`samdp.deep.agents.adapters.as_victim` accepts (the environment id is ``env``'s).
    eps : float, optional
        Needed with an attack name (default: the environment's, in normalised units).
    seed : int
        Attack seed; ``reset(seed=s)`` reseeds the attack with ``s`` (as the suite does for the
        episode starting from ``s``), ``reset()`` with ``seed + number of earlier episodes``.
    steps : int, optional
        Training budget of a learned attack given by name.
    """

    def __init__(self, env: gym.Env, attack: Any, victim: Any, eps: float | None = None,
                 seed: int = 0, steps: int | None = None) -> None:
        super().__init__(env)
        from samdp.deep.agents.adapters import as_victim

        env_id = env.spec.id if env.spec is not None else None
        self.victim = as_victim(victim, env_id)
        if isinstance(attack, str):
            from samdp.deep.workflows.robustness_eval import build_named_attack, resolve_eps

            attack = build_named_attack(attack, self.victim, resolve_eps(self.victim, eps),
                                        seed=seed, steps=steps)
        self.attack = attack
        self.eps = float(attack.eps)
        self.seed = int(seed)
        self._episodes = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        self.attack.reset(1, seed=seed if seed is not None else self.seed + self._episodes)
        self._episodes += 1
        obs, info = self.env.reset(seed=seed, options=options)
        return self.observation(obs), info

    def step(self, action: Any):
        obs, r, term, trunc, info = self.env.step(action)
        obs_hat = self.observation(obs)
        info = dict(info)
        info["clean_obs"] = obs
        return obs_hat, r, term, trunc, info

    def perturb_normalized(self, s: np.ndarray) -> np.ndarray:
        """The attacked normalised observation ``s_hat`` for a clean normalised ``s`` ``(D,)``."""
        s = np.asarray(s, np.float32)
        return project_linf(np.asarray(self.attack.perturb(s[None])[0], np.float32), s, self.eps)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        """Attacked raw observation (advances the attack's mirrored state by one step)."""
        s_hat = self.perturb_normalized(self.victim.normalize(observation))
        dtype = getattr(self.observation_space, "dtype", None) or np.float64
        return np.asarray(self.victim.denormalize(s_hat), dtype=dtype)
