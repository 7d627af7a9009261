"""``paad``: PA-AD (Sun et al., "Who Is the Strongest Enemy? Towards Optimal and Efficient Evasion
Attacks in Deep RL", ICLR 2022, https://arxiv.org/abs/2106.05087).

The learned attacker works in the victim's ACTION space:

- the *director*, an RL policy (trained with our PPO on the adversary MDP,
  :class:`~.adversary_env.AdversaryEnv` with ``mode="direction"``, reward ``-r``), outputs a
  direction ``d`` in action space (``act_dim`` numbers; only the direction matters);
- the *actor* (:func:`paad_actor`) finds the state perturbation that moves the victim's action
  that way: for continuous actions it MAXIMISES over the ball, by PGD (``actor_steps`` signed
  steps of ``eps / actor_steps``; ``actor_steps=1`` is the authors' single FGSM step of ``eps``),
  one of the :data:`ACTOR_OBJECTIVES`:

  ``"projection"`` (the default)
      ``<mu(s_hat) - mu(s), d / ||d||>``: the change's component along ``d``. Its maximiser is
      the point of the set of reachable actions that is farthest in direction ``d`` (for a victim
      linear in the state, exactly ``s + eps * sign(J^T d)``), so every extreme point of that
      set is one director action away, as in the paper's theory (the director picks a policy on
      the outermost boundary, the actor realises it). The norm term of ``"cos+norm"`` pulls every
      direction toward the largest change, which the director cannot steer. Its gradient is
      defined at ``s_hat = s``, so PGD starts there (``"cos+norm"`` needs the random start) and
      ``actor_steps`` steps of ``eps / actor_steps`` can reach the ball's corners.
  ``"cos+norm"`` (the authors' code)
      ``CosSim(mu(s_hat) - mu(s), d) + ||mu(s_hat) - mu(s)||_2``: alignment with the director's
      direction, and as large a change as possible.
  ``"memory"`` (for victims with memory)
      ``sum_{k=0..K} <mu_{t+k}(s_hat) - mu_{t+k}(s), d / ||d||>`` with ``K = memory_horizon``:
      the projection objective summed over this step's action and the next ``K`` ones, where
      ``mu_{t+k}(x)`` is the LSTM victim's mean action ``k`` steps after it saw ``x`` at step
      ``t``, the clean future observations held at the current one (``s``). The gradient runs
      through the victim's LSTM step into its recurrent state and on into the next ``K``
      actions, so the actor also counts what the perturbation does to the victim's memory, not
      only to its current action. ``K = 0``, or a memoryless (MLP) victim, whose future actions
      do not depend on ``s_hat``, gives exactly ``"projection"``. PGD starts at ``s``.

Why the default departs from the authors' objective: on the shipped Hopper-v5 PPO agent (eps
0.075, 300k director steps, 50 evaluation episodes, ``bench/RESULTS.md``) the same three training
seeds gave 1086, 1122, 1684 with ``"cos+norm"`` and 724, 387, 360 with ``"projection"``; the
state-space "optimal" attack's best at 1M steps was 404. A director trained with one objective
must be applied with it: :class:`PAADAttack` reads it from the director's settings (directors
saved before the option existed were trained with ``"cos+norm"``).

Sign check. The authors' public MuJoCo code (``umd-huang-lab/paad_adv_rl``,
``trainer_atla/policy_gradients/agent.py``, ``perturb_obs_fgsm``) builds
``loss = -(cos_sim(diff, d) + ||diff||)`` and then ADDS ``sign(grad loss) * eps`` to the state,
which DEScends ``"cos+norm"`` (moves the action away from ``d`` while shrinking the change).
A director can partly undo a sign flip by learning ``-d``, but not the shrinking of ``||diff||``.
We ascend both objectives, as the paper's actor is defined (steer the action toward the director's
target direction).

The director of the memory-aware PA-AD (the ``paad-memory`` attack: ``actor_objective="memory"``
and ``observe_memory=True``) observes the clean state and the victim's LSTM state, the Markov
state of the adversary's MDP (:mod:`.adversary_env`), and is an MLP.

PA-AD needs the victim's gradients (white box) but its RL problem has ``act_dim`` outputs instead of
``obs_dim`` (Hopper 3 vs 11; Ant 8 vs 105).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from samdp.deep.attacks.attack_registry import AttackEntry, register_attack
from samdp.deep.attacks.capabilities import require
from samdp.deep.attacks.pgd import pgd_linf, pgd_linf_np, uniform
from samdp.deep.attacks.protocol import BaseAttack
from samdp.deep.attacks.victims import AgentTarget, memory_input, observes_memory
from samdp.deep.engine.numpy_nets import NumpyLSTMStep, NumpyMLP

__all__ = ["paad_actor", "paad_actor_np", "paad_objective", "paad_objective_grad_np", "PAADAttack",
           "ACTOR_OBJECTIVES", "check_actor_objective", "check_memory_horizon", "memory_rollout"]

ACTOR_OBJECTIVES = ("projection", "cos+norm", "memory")


def check_actor_objective(objective: str) -> str:
    """``objective`` if it is one of :data:`ACTOR_OBJECTIVES`, else ``ValueError``."""
    if objective not in ACTOR_OBJECTIVES:
        raise ValueError(f"actor objective must be one of {ACTOR_OBJECTIVES}, got {objective!r}")
    return objective


def check_memory_horizon(horizon: int) -> int:
    """``horizon`` as an int if it is a whole number >= 0, else ``ValueError``."""
    if isinstance(horizon, bool) or int(horizon) != horizon or horizon < 0:
        raise ValueError(f"memory_horizon must be a whole number of steps >= 0, got {horizon!r}")
    return int(horizon)


def memory_rollout(step_fn, state: Any, x_next: torch.Tensor, horizon: int):
    """Differentiable ``x_adv (B, D) -> (B, 1 + horizon, A)``: the victim's mean actions on
    ``x_adv`` from ``state`` and then ``horizon`` more steps on ``x_next`` ``(B, D)`` (held
    fixed), the torch form of :meth:`~samdp.deep.engine.numpy_nets.NumpyLSTMStep.rollout` for the ``"memory"``
    objective. ``step_fn(x, state) -> (mu (B, A), new_state)``, e.g.
    :meth:`samdp.deep.agents.agent.Agent.policy_mean`."""
    def f(x_adv: torch.Tensor) -> torch.Tensor:
        mu, st = step_fn(x_adv, state)
        mus = [mu]
        for _ in range(int(horizon)):
            mu, st = step_fn(x_next, st)
            mus.append(mu)
        return torch.stack(mus, dim=1)

    return f


def paad_objective(mean_fn, x: torch.Tensor, direction: torch.Tensor,
                   objective: str = "projection"):
    """The actor's objective ``x_adv -> (B,)`` (see :data:`ACTOR_OBJECTIVES`): ``"cos+norm"``
    ``CosSim(mu(x_adv) - mu(x), d) + ||mu(x_adv) - mu(x)||``, ``"projection"``
    ``<mu(x_adv) - mu(x), d / ||d||>``; ``"memory"``: ``mean_fn`` is a rollout ``(B, K, A)``
    (:func:`memory_rollout`) and the projections of its ``K`` actions are summed."""
    check_actor_objective(objective)
    with torch.no_grad():
        mu0 = mean_fn(x)
    d = direction
    d_unit = d / (torch.linalg.vector_norm(d, dim=-1, keepdim=True) + 1e-8)

    def f(x_adv: torch.Tensor) -> torch.Tensor:
        diff = mean_fn(x_adv) - mu0
        if objective == "memory" and diff.dim() == 3:  # a rollout (B, K, A)
            return (diff * d_unit[:, None]).sum((-2, -1))
        if objective in ("projection", "memory"):  # "memory" on a memoryless victim
            return (diff * d_unit).sum(-1)
        cos = torch.nn.functional.cosine_similarity(diff, d, dim=-1, eps=1e-8)
        return cos + torch.linalg.vector_norm(diff, dim=-1)

    return f


def paad_actor(mean_fn, s: np.ndarray, direction: np.ndarray, eps: float, steps: int,
               gen: torch.Generator, objective: str = "projection") -> np.ndarray:
    """PA-AD actor: the state perturbation that moves ``mean_fn`` toward ``direction``.

    Parameters
    ----------
    mean_fn : callable
        ``x (B, D) -> mu (B, A)``, differentiable (the victim's mean action, at its current state);
        for ``"memory"`` a rollout ``x -> (B, K, A)`` (:func:`memory_rollout`).
    s : ndarray, shape (B, D)
        Clean normalised observations.
    direction : ndarray, shape (B, A)
        The director's target directions (any scale).
    eps : float
        l_inf radius (normalised units).
    steps : int
        PGD steps (step size ``eps / steps``).
    gen : torch.Generator
        Source of the random start ``U[-step, step]`` (``"cos+norm"``; ``"projection"`` and
        ``"memory"`` start at ``s``).
    objective : {"projection", "cos+norm", "memory"}
        What the actor maximises (:data:`ACTOR_OBJECTIVES`).

    Returns
    -------
    ndarray, shape (B, D)
        ``s_hat`` inside the ball.
    """
    x = torch.from_numpy(np.asarray(s, np.float32))
    d = torch.from_numpy(np.asarray(direction, np.float32))
    st = eps / max(int(steps), 1)
    x0 = x + uniform(gen, tuple(x.shape), st) if objective == "cos+norm" else x
    f = paad_objective(mean_fn, x, d, objective)
    return pgd_linf(f, x, eps, steps, st, x0, ascent=True).numpy()


def paad_objective_grad_np(np_mean: NumpyMLP | NumpyLSTMStep, mu0: np.ndarray, direction: np.ndarray,
                           x_adv: np.ndarray, objective: str = "projection",
                           x_next: np.ndarray | None = None, horizon: int = 0) -> np.ndarray:
    """Hand-written gradient of :func:`paad_objective` at ``x_adv`` (B, D) for an MLP victim, or
    one bound step of an LSTM victim (:class:`~samdp.deep.engine.numpy_nets.NumpyLSTMStep`), with
    clean mean action ``mu0`` (B, A) and directions (B, A); returns (B, D).

    ``"memory"`` on an LSTM step: the gradient of the summed projections of the rollout
    (:meth:`~samdp.deep.engine.numpy_nets.NumpyLSTMStep.rollout`) of ``1 + horizon`` steps, the
    later ones on ``x_next`` (B, D), through the recurrent state; on an MLP victim it is the
    ``"projection"`` gradient (the future actions do not depend on ``x_adv``).
    """
    return _objective_grad_fn(np_mean, mu0, direction, objective, x_next, horizon)(x_adv)


def _objective_grad_fn(np_mean: NumpyMLP | NumpyLSTMStep, mu0: np.ndarray,
                       direction: np.ndarray, objective: str, x_next: np.ndarray | None,
                       horizon: int):
    """:func:`paad_objective_grad_np` as a function of ``x_adv`` alone, with what does not
    depend on ``x_adv`` (the direction's norm, the unit direction, the checks) computed once for
    all the PGD steps of one actor call."""
    check_actor_objective(objective)
    d = np.asarray(direction, np.float32)
    dn = np.linalg.norm(d, axis=-1, keepdims=True) + 1e-8
    if objective == "memory" and isinstance(np_mean, NumpyLSTMStep):
        if x_next is None:
            raise ValueError("the memory objective needs x_next, the clean observation the "
                             "later steps of the rollout see")
        return np_mean.fixed_rollout_vjp(x_next, check_memory_horizon(horizon),
                                         (d / dn).astype(np.float32))
    if objective in ("projection", "memory"):
        unit = (d / dn).astype(np.float32)
        if isinstance(np_mean, NumpyMLP):
            return np_mean.fixed_vjp(unit)
        return np_mean.fixed_rollout_vjp(None, 0, unit)  # one step from the bound state

    def cos_norm_grad(x_adv: np.ndarray) -> np.ndarray:
        mu, hs = np_mean.forward(x_adv)
        diff = mu - mu0
        n = np.linalg.norm(diff, axis=-1, keepdims=True) + 1e-8
        cos = (diff * d).sum(-1, keepdims=True) / (n * dn)
        return np_mean.vjp(hs, d / (n * dn) - cos * diff / (n * n) + diff / n)

    return cos_norm_grad


def paad_actor_np(np_mean: NumpyMLP | NumpyLSTMStep, s: np.ndarray, direction: np.ndarray, eps: float,
                  steps: int, rng: np.random.Generator, objective: str = "projection",
                  horizon: int = 0) -> np.ndarray:
    """:func:`paad_actor` for an MLP victim or a bound LSTM step, in numpy
    (:func:`paad_objective_grad_np`); ``"memory"`` looks ``horizon`` steps ahead with the clean
    future observations held at ``s``."""
    check_actor_objective(objective)
    x = np.asarray(s, np.float32)
    d = np.asarray(direction, np.float32)
    mu0, _ = np_mean.forward(x)
    st = eps / max(int(steps), 1)
    x0 = x + rng.uniform(-st, st, x.shape).astype(np.float32) if objective == "cos+norm" else x
    return pgd_linf_np(_objective_grad_fn(np_mean, mu0, d, objective, x, horizon),
                       x, eps, steps, st, x0, ascent=True)


class PAADAttack(BaseAttack):
    """Apply a trained PA-AD director and the actor.

    Parameters
    ----------
    victim : samdp.deep.agents.agent.Agent
    director : samdp.deep.agents.agent.Agent
        From ``train_adversary(..., mode="direction")``: acts on the victim's normalised state
        (or, a director trained with ``observe_memory``, on
        :func:`~.adversary_env.memory_view` of it and the victim's mirrored LSTM state: told
        apart by its input size), outputs ``act_dim`` numbers; its mean action is the
        direction.
    eps : float
    actor_steps : int, optional
        PGD steps of the actor (default: the director's training value).
    actor_objective : str, optional
        :data:`ACTOR_OBJECTIVES` entry (default: the director's training value; "cos+norm" for
        a director whose settings do not say, which predates the option).
    seed : int
    memory_horizon : int, optional
        ``"memory"`` objective: steps looked ahead (default: the director's training value).
    """

    name = "paad"

    def __init__(self, victim: Any, director: Any, eps: float, actor_steps: int | None = None,
                 seed: int = 0, actor_objective: str | None = None,
                 memory_horizon: int | None = None) -> None:
        require(victim, "paad")
        if director.act_dim != victim.act_dim:
            raise ValueError(f"the director outputs {director.act_dim} values but the victim has "
                             f"{victim.act_dim} action dimensions")
        self.director = director
        trained = director.meta.get("adversary_settings") or {}
        self.actor_steps = int(actor_steps if actor_steps is not None
                               else trained.get("actor_steps", 10))
        self.actor_objective = check_actor_objective(
            actor_objective if actor_objective is not None
            else trained.get("actor_objective", "cos+norm"))
        self.memory_horizon = check_memory_horizon(
            memory_horizon if memory_horizon is not None else trained.get("memory_horizon", 0))
        self.observe_memory = observes_memory(victim, director)
        self._dstate = None
        super().__init__(eps, seed, obs_dim=victim.obs_dim)
        self.target = AgentTarget(victim)
        self._np_lstm = NumpyLSTMStep.maybe(victim.policy_net) if victim.recurrent else None
        self.reset(1, seed)

    def _reset_extra(self) -> None:
        self._dstate = self.director.initial_state(self.batch)

    def _perturb(self, x: np.ndarray) -> np.ndarray:
        obs = memory_input(x, self.target.policy_state) if self.observe_memory else x
        d, self._dstate = self.director.act(obs, self._dstate, deterministic=True)
        d = np.clip(d, -1.0, 1.0)
        if self.target.np_mean is not None:
            return paad_actor_np(self.target.np_mean, x, d, self.eps, self.actor_steps, self.rng,
                                 self.actor_objective, self.memory_horizon)
        if self._np_lstm is not None:
            st = self.target.policy_state
            self._np_lstm.bind(st.h[0].numpy(), st.c[0].numpy())
            return paad_actor_np(self._np_lstm, x, d, self.eps, self.actor_steps, self.rng,
                                 self.actor_objective, self.memory_horizon)
        mean_fn = self.target.mean
        if self.actor_objective == "memory" and self.target.recurrent:
            mean_fn = memory_rollout(self.target.agent.policy_mean, self.target.policy_state,
                                     torch.from_numpy(x), self.memory_horizon)
        return paad_actor(mean_fn, x, d, self.eps, self.actor_steps, self.gen,
                          self.actor_objective)

    def settings(self) -> dict[str, Any]:
        d = dict(self.director.meta.get("adversary_settings", {}))
        d.update(eps=self.eps, seed=self.seed, actor_steps=self.actor_steps,
                 actor_objective=self.actor_objective, memory_horizon=self.memory_horizon,
                 observe_memory=self.observe_memory, director_steps=self.director.meta.get("steps"),
                 adversary_lrs=self.director.meta.get("adversary_lrs"))
        return d


def _register() -> None:
    from samdp.deep.attacks.optimal import (
        ADVERSARY_GRID,
        AdversarySettings,
        MemoryPAADSettings,
        build_learned_attack,
    )

    register_attack(AttackEntry(
        name="paad", label="PA-AD", settings=AdversarySettings, training="rl",
        needs=("action_gradients",),
        build=lambda ctx: build_learned_attack(ctx, "paad", "direction"), budget_field="steps",
        grid=ADVERSARY_GRID, column=70))
    # PA-AD with the memory view and the memory objective preset (see the module docstring)
    register_attack(AttackEntry(
        name="paad-memory", label="PA-AD (memory)", settings=MemoryPAADSettings, training="rl",
        needs=("action_gradients",),
        build=lambda ctx: build_learned_attack(ctx, "paad-memory", "direction"),
        budget_field="steps", grid=ADVERSARY_GRID, memoryless_equivalent="paad", column=75))


_register()
