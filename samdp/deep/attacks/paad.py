"""``paad``: PA-AD (Sun et al., "Who Is the Strongest Enemy? Towards Optimal and Efficient Evasion
Attacks in Deep RL", ICLR 2022, https://arxiv.org/abs/2106.05087).

The learned attacker works in the victim's ACTION space:

- the *director*, an RL policy (trained with our PPO on the adversary MDP,
  :class:`~.adversary_env.AdversaryEnv` with ``mode="direction"``, reward ``-r``), outputs a
  direction ``d`` in action space (``act_dim`` numbers; only the direction matters);
- the *actor* (:func:`paad_actor`) finds the state perturbation that moves the victim's action
  that way: for continuous actions it MAXIMISES, over the ball,
  ``CosSim(mu(s_hat) - mu(s), d) + ||mu(s_hat) - mu(s)||_2``
  (alignment with the director's direction, and as large a change as possible), here by PGD
  (``actor_steps`` signed steps of ``eps / actor_steps`` from a small random start; ``actor_steps=1``
  with step ``eps`` is the authors' single FGSM step).

Sign check. The authors' public MuJoCo code (``umd-huang-lab/paad_adv_rl``,
``trainer_atla/policy_gradients/agent.py``, ``perturb_obs_fgsm``) builds
``loss = -(cos_sim(diff, d) + ||diff||)`` and then ADDS ``sign(grad loss) * eps`` to the state,
which DEScends the objective above (moves the action away from ``d`` while shrinking the change).
A director can partly undo a sign flip by learning ``-d``, but not the shrinking of ``||diff||``.
We ascend the objective, as the paper's actor is defined (steer the action toward the director's
target direction).

PA-AD needs the victim's gradients (white box) but its RL problem has ``act_dim`` outputs instead of
``obs_dim`` (Hopper 3 vs 11; Ant 8 vs 105).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from .base import AgentTarget, BaseAttack, NumpyMLP, pgd_linf, pgd_linf_np, uniform

__all__ = ["paad_actor", "paad_actor_np", "paad_objective", "PAADAttack"]


def paad_objective(mean_fn, x: torch.Tensor, direction: torch.Tensor):
    """``x_adv -> CosSim(mu(x_adv) - mu(x), d) + ||mu(x_adv) - mu(x)||``, shape (B,)."""
    with torch.no_grad():
        mu0 = mean_fn(x)
    d = direction

    def f(x_adv: torch.Tensor) -> torch.Tensor:
        diff = mean_fn(x_adv) - mu0
        cos = torch.nn.functional.cosine_similarity(diff, d, dim=-1, eps=1e-8)
        return cos + torch.linalg.vector_norm(diff, dim=-1)

    return f


def paad_actor(mean_fn, s: np.ndarray, direction: np.ndarray, eps: float, steps: int,
               gen: torch.Generator) -> np.ndarray:
    """PA-AD actor: the state perturbation that moves ``mean_fn`` toward ``direction``.

    Parameters
    ----------
    mean_fn : callable
        ``x (B, D) -> mu (B, A)``, differentiable (the victim's mean action, at its current state).
    s : ndarray, shape (B, D)
        Clean normalised observations.
    direction : ndarray, shape (B, A)
        The director's target directions (any scale).
    eps : float
        l_inf radius (normalised units).
    steps : int
        PGD steps (step size ``eps / steps``).
    gen : torch.Generator
        Source of the random start ``U[-step, step]``.

    Returns
    -------
    ndarray, shape (B, D)
        ``s_hat`` inside the ball.
    """
    x = torch.from_numpy(np.asarray(s, np.float32))
    d = torch.from_numpy(np.asarray(direction, np.float32))
    st = eps / max(int(steps), 1)
    x0 = x + uniform(gen, tuple(x.shape), st)
    f = paad_objective(mean_fn, x, d)
    return pgd_linf(f, x, eps, steps, st, x0, ascent=True).numpy()


def paad_actor_np(np_mean: NumpyMLP, s: np.ndarray, direction: np.ndarray, eps: float,
                  steps: int, rng: np.random.Generator) -> np.ndarray:
    """:func:`paad_actor` for an MLP victim, in numpy (hand-written gradient of the objective)."""
    x = np.asarray(s, np.float32)
    d = np.asarray(direction, np.float32)
    dn = np.linalg.norm(d, axis=-1, keepdims=True) + 1e-8
    mu0, _ = np_mean.forward(x)
    st = eps / max(int(steps), 1)

    def grad(xa: np.ndarray) -> np.ndarray:
        mu, hs = np_mean.forward(xa)
        diff = mu - mu0
        n = np.linalg.norm(diff, axis=-1, keepdims=True) + 1e-8
        cos = (diff * d).sum(-1, keepdims=True) / (n * dn)
        g_out = d / (n * dn) - cos * diff / (n * n) + diff / n
        return np_mean.vjp(hs, g_out)

    x0 = x + rng.uniform(-st, st, x.shape).astype(np.float32)
    return pgd_linf_np(grad, x, eps, steps, st, x0, ascent=True)


class PAADAttack(BaseAttack):
    """Apply a trained PA-AD director and the actor.

    Parameters
    ----------
    victim : samdp.deep.policy.Agent
    director : samdp.deep.policy.Agent
        From ``train_adversary(..., mode="direction")``: acts on the victim's normalised state,
        outputs ``act_dim`` numbers; its mean action is the direction.
    eps : float
    actor_steps : int
        PGD steps of the actor (use the director's training value).
    seed : int
    """

    name = "paad"

    def __init__(self, victim: Any, director: Any, eps: float, actor_steps: int | None = None,
                 seed: int = 0) -> None:
        if director.act_dim != victim.act_dim:
            raise ValueError(f"the director outputs {director.act_dim} values but the victim has "
                             f"{victim.act_dim} action dimensions")
        self.director = director
        trained = (director.meta.get("adversary_settings") or {}).get("actor_steps", 10)
        self.actor_steps = int(actor_steps if actor_steps is not None else trained)
        self._dstate = None
        super().__init__(eps, seed, obs_dim=victim.obs_dim)
        self.target = AgentTarget(victim)
        self.reset(1, seed)

    def _reset_extra(self) -> None:
        self._dstate = self.director.initial_state(self.batch)

    def _perturb(self, x: np.ndarray) -> np.ndarray:
        d, self._dstate = self.director.act(x, self._dstate, deterministic=True)
        d = np.clip(d, -1.0, 1.0)
        if self.target.np_mean is not None:
            return paad_actor_np(self.target.np_mean, x, d, self.eps, self.actor_steps, self.rng)
        return paad_actor(self.target.mean, x, d, self.eps, self.actor_steps, self.gen)

    def settings(self) -> dict[str, Any]:
        d = dict(self.director.meta.get("adversary_settings", {}))
        d.update(eps=self.eps, seed=self.seed, actor_steps=self.actor_steps,
                 director_steps=self.director.meta.get("steps"),
                 adversary_lrs=self.director.meta.get("adversary_lrs"))
        return d
