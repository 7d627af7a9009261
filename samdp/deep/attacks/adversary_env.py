"""The adversary's MDP (ATLA paper, Lemma 1 and Algorithm 1) as a Gymnasium environment.

With the victim fixed, perturbing its observations is an MDP for the adversary:

- observation: the victim's CLEAN normalised state ``s`` (the victim's normaliser, frozen);
- action: a raw Gaussian sample ``a``; the action space is the box ``[-1, 1]^k``, so a trainer's
  clip of the action to its bounds IS the reference's ``hardtanh``;
- the victim acts (deterministically by default) on ``s_hat = Proj_B(s)(perturber(s, a))``;
- reward: exactly minus the environment's reward, ``-r_t`` (the true, unscaled one; a PPO trainer
  scales it further as it does any reward). ``info["victim_reward"]`` holds ``r_t``,
  ``info["obs_hat"]`` what the victim saw and ``info["victim_action"]`` what it did.

Two perturbers:

``mode="state"`` (the paper's learned "optimal" attack, and ATLA's adversary)
    ``k = obs_dim`` and ``s_hat = s + eps * hardtanh(a)``.
``mode="direction"`` (PA-AD's director, Sun et al. ICLR 2022, https://arxiv.org/abs/2106.05087)
    ``k = act_dim``; ``a`` is a direction in the victim's ACTION space and the PA-AD actor
    (:func:`samdp.deep.attacks.paad.paad_actor`, gradient steps through the victim) finds the state
    perturbation that moves the victim's action along it.

The memory view (``observe_memory=True``, white box). Against an LSTM victim the clean state
alone is not Markov for the adversary: what the victim does next depends on its recurrent state
too. The adversary's MDP state is the pair (true state, victim's memory), Lemma 1 applied to the
victim as a finite-state controller (the tabular half's :func:`samdp.robust.fsc_worst_case` uses
the same node-aware adversary). With ``observe_memory`` the observation is
:func:`~.victims.memory_view`, the concatenation ``[s, h, c]`` of the clean normalised state
``(D,)`` and the victim's policy LSTM state ``h``, ``c`` ``(H,)`` each
(:meth:`~.victims.NumpyVictim.memory`), taken BEFORE the victim consumes this step's perturbed
observation (``(D + 2H,)`` in all). That pair is Markov, so the adversary needs no memory of its
own: :func:`samdp.deep.attacks.optimal.train_adversary` then trains an MLP adversary over it.
Without the option (the default) an LSTM victim's adversary sees ``s`` only and is itself an LSTM
(the paper's black-box adversary). A victim without memory (an MLP) has an empty memory view:
the option changes nothing there.

**Observation projection (hook).** An environment whose observations may only be perturbed
within a set narrower than the l_inf ball (a tabular SA-MDP's B(s),
:class:`samdp.deep.tabular.samdp_env.SAMDPEnv`)
offers ``project_observation(shown, clean, normalize) -> shown'`` (``shown``, ``clean``
``(M, D)`` in the caller's normalised units, ``normalize`` its raw -> normalised map). Where the
underlying environment has it (:func:`observation_projector`), :meth:`AdversaryEnv.perturbed`
applies it after the l_inf projection, and so does ATLA's agent phase
(:class:`samdp.deep.methods.atla_ppo.ATLATrainer`): every observation a victim sees then lies in the
environment's own perturbation set.

The victim's environment is a Gymnasium id or a factory ``() -> gym.Env`` (an environment that
is not registered, e.g. a :class:`samdp.deep.tabular.samdp_env.SAMDPEnv` built around an SA-MDP).

Episodes end when the underlying environment's do (termination and the time limit, as
``terminated``/``truncated``). The recurrent state of an LSTM victim is reset at every episode
start. Train the adversary with the project's PPO: :func:`adversary_env_fn` gives the factory that
:class:`samdp.deep.engine.ppo.PPOTrainer` takes as ``env_fn`` (the victim is held by the closure, never
copied; :func:`samdp.deep.attacks.optimal.train_adversary` does this).

The victim's policy runs as a numpy copy with its memory (:class:`~.victims.NumpyVictim`, over
:func:`samdp.deep.engine.numpy_nets.mlp_snapshot` /
:func:`~samdp.deep.engine.numpy_nets.lstm_snapshot`) and the PA-AD actor's gradients through
:class:`~samdp.deep.engine.numpy_nets.NumpyMLP` /
:class:`~samdp.deep.engine.numpy_nets.NumpyLSTMStep`; every network
:func:`samdp.deep.engine.networks.make_networks` builds has these copies. A victim of another kind (a
tabular finite-state controller, say) brings its own copy by defining ``numpy_victim()``
(:func:`~.victims.numpy_victim`); its memory is then what the memory view shows. Any other victim
(an outside policy, :mod:`samdp.deep.agents.outside`) acts through its own torch ``policy_mean``
(:class:`~.victims.TorchVictim`), which also gives the PA-AD actor its gradients.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from samdp.deep.attacks.projection import clamp_box, linf_bounds
from samdp.deep.attacks.victims import memory_size, memory_view, numpy_victim

__all__ = ["AdversaryEnv", "adversary_env_fn", "observation_projector", "env_label", "MODES"]

MODES = ("state", "direction")
EnvSpec = str | Callable[[], gym.Env]
"""A Gymnasium id or a factory of the environment."""


def env_label(env: EnvSpec) -> str:
    """A name for ``env``: the id itself, or the factory's ``env_label`` attribute (else its
    ``__name__``) for a factory."""
    if isinstance(env, str):
        return env
    if not callable(env):
        raise TypeError(f"env must be a Gymnasium id or a factory () -> gym.Env, got "
                        f"{type(env).__name__}")
    return str(getattr(env, "env_label", getattr(env, "__name__", "custom-env")))


def _make_env(env: EnvSpec) -> gym.Env:
    """``gym.make(env)`` for an id, ``env()`` for a factory."""
    return gym.make(env) if isinstance(env, str) else env()


def observation_projector(env: Any) -> Callable[..., np.ndarray] | None:
    """The ``project_observation`` hook of ``env`` (see the module docstring), or None.

    ``env`` is an environment (its ``unwrapped`` is asked) or a synchronous vector environment
    of copies of one (its first sub-environment's hook serves every row: the hook is a function
    of the observations, not of an environment's current state).
    """
    envs = getattr(env, "envs", None)
    if envs:
        env = envs[0]
    hook = getattr(getattr(env, "unwrapped", env), "project_observation", None)
    return hook if callable(hook) else None



class AdversaryEnv(gym.Env):
    """Gymnasium env of the adversary's MDP (see module docstring).

    Parameters
    ----------
    env_id : str or callable
        The victim's Gymnasium environment (e.g. "Hopper-v5"), or a factory ``() -> gym.Env``.
    victim : samdp.deep.agents.agent.Agent
        The attacked agent (kept by reference).
    eps : float
        l_inf radius, normalised units.
    mode : {"state", "direction"}
        Perturber (see module docstring).
    victim_deterministic : bool
        Victim acts with its mean action (the evaluation protocol) or samples.
    actor_steps : int
        ``mode="direction"`` only: PGD steps of the PA-AD actor.
    actor_objective : str
        ``mode="direction"`` only: what the actor maximises
        (:data:`samdp.deep.attacks.paad.ACTOR_OBJECTIVES`).
    seed : int
        Seed of the victim's action noise (when stochastic).
    observe_memory : bool
        Observe :func:`~.victims.memory_view` (clean state and the victim's LSTM state) instead of the
        clean state alone (see module docstring).
    memory_horizon : int
        ``actor_objective="memory"`` only: future steps the actor looks ahead
        (:func:`samdp.deep.attacks.paad.paad_actor_np`).
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, env_id: EnvSpec, victim: Any, eps: float, mode: str = "state",
                 victim_deterministic: bool = True, actor_steps: int = 10, seed: int = 0,
                 actor_objective: str = "projection", observe_memory: bool = False,
                 memory_horizon: int = 4) -> None:
        from samdp.deep.attacks.paad import check_actor_objective, check_memory_horizon

        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        if not np.isfinite(eps) or eps < 0:
            raise ValueError(f"eps must be a finite non-negative radius, got {eps}")
        self.victim = victim
        self.env_id = env_label(env_id)
        self.env = _make_env(env_id)
        self._project = observation_projector(self.env)
        self.eps = float(eps)
        self.mode = mode
        self.victim_deterministic = bool(victim_deterministic)
        self.actor_steps = int(actor_steps)
        self.actor_objective = check_actor_objective(actor_objective)
        self.memory_horizon = check_memory_horizon(memory_horizon)
        self.observe_memory = bool(observe_memory)
        D, A = self.victim.obs_dim, self.victim.act_dim
        if self.env.observation_space.shape != (D,):
            raise ValueError(f"victim expects obs_dim {D}, {self.env_id} has "
                             f"{self.env.observation_space.shape}")
        self._memory = memory_size(victim) if self.observe_memory else 0
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (D + self._memory,), np.float32)
        k = D if mode == "state" else A
        self.action_space = gym.spaces.Box(-1.0, 1.0, (k,), np.float32)
        self._rng = np.random.default_rng(seed)
        self._gen = torch.Generator().manual_seed(int(seed))
        self._s: np.ndarray | None = None
        self._victim_np: Any = None
        self._np_mean: Any = None
        self.set_victim(self.victim)

    # -- the victim ---------------------------------------------------------------------------
    def set_victim(self, victim: Any) -> None:
        """Attack ``victim`` from now on (ATLA swaps in the current agent every iteration).

        The numpy copies of the victim's policy used for speed are rebuilt here, so call this
        after the victim's weights or normaliser change. Takes effect at the next ``reset``.
        """
        if victim.obs_dim + self._memory != self.observation_space.shape[0] or \
                (self.observe_memory and memory_size(victim) != self._memory) or \
                (self.mode == "direction" and victim.act_dim != self.action_space.shape[0]):
            raise ValueError("the new victim has other observation/action/memory dimensions")
        from samdp.deep.engine.numpy_nets import NumpyLSTMStep, NumpyMLP

        net = getattr(victim, "policy_net", None)
        # numpy copies of the frozen victim: its forward pass with its memory, and the PA-AD
        # actor's gradients (the same functions as the torch networks, tested); a victim without
        # them runs (and gives the actor its gradients) through torch (base.TorchVictim)
        np_mean = (None if net is None else
                   NumpyLSTMStep.maybe(net) if victim.recurrent else NumpyMLP.maybe(net))
        if np_mean is None and self.mode == "direction" and \
                not callable(getattr(victim, "policy_mean", None)):
            raise ValueError(f"PA-AD's actor needs the victim's action gradients: its policy "
                             f"({type(net).__name__}) has no numpy copy and no torch policy_mean")
        if (np_mean is None and self.mode == "direction" and self.actor_objective == "memory"
                and victim.recurrent):
            raise ValueError("actor_objective='memory' needs a numpy copy of the victim's LSTM "
                             "(a network built by samdp.deep.engine.networks.make_networks)")
        self.victim = victim
        self._victim_std: np.ndarray | None = None  # computed at its first use
        self._np_mean = np_mean
        prev, self._victim_np = self._victim_np, numpy_victim(victim)
        # an LSTM victim's state carries on until the next reset (ATLA swaps victims mid-episode)
        if getattr(prev, "h", None) is not None and getattr(self._victim_np, "H", -1) == prev.H:
            self._victim_np.h, self._victim_np.c = prev.h, prev.c

    def _victim_act(self, s_hat: np.ndarray) -> np.ndarray:
        v = self.victim
        mean = self._victim_np.step(s_hat[None])[0]  # advances an LSTM victim's state
        if not self.victim_deterministic:
            if self._victim_std is None:  # fixed until the next set_victim
                self._victim_std = v.policy_std().detach().numpy()
            mean = mean + self._victim_std * self._rng.standard_normal(mean.shape).astype(
                np.float32)
        # np.clip's values, without its per-call dispatch (one step at a time)
        return np.minimum(np.maximum(mean, v.action_low), v.action_high)

    def perturbed(self, s: np.ndarray, a: np.ndarray) -> np.ndarray:
        """``s_hat`` for clean ``s`` ``(D,)`` and adversary action ``a`` (inside the ball, then
        through the environment's ``project_observation`` where it has one)."""
        a = np.asarray(a, dtype=np.float32)
        a = np.minimum(np.maximum(a, -1.0), 1.0)  # hardtanh (np.clip, without its dispatch)
        if self.mode == "state":
            x = s + self.eps * a
        elif self._np_mean is not None:
            from samdp.deep.attacks.paad import paad_actor_np

            if self.victim.recurrent:  # the state before this step
                self._np_mean.bind(self._victim_np.h, self._victim_np.c)
            x = paad_actor_np(self._np_mean, s[None], a[None], self.eps, self.actor_steps,
                              self._rng, self.actor_objective, self.memory_horizon)[0]
        else:
            from samdp.deep.attacks.paad import paad_actor

            st = self._victim_np.state  # the torch state before this step

            def mean_fn(x: torch.Tensor) -> torch.Tensor:
                return self.victim.policy_mean(x, st)[0]

            # on a memoryless victim the memory objective is the projection one (H = 0)
            obj = "projection" if self.actor_objective == "memory" else self.actor_objective
            x = paad_actor(mean_fn, s[None], a[None], self.eps, self.actor_steps,
                           self._gen, obj)[0]
        x = clamp_box(np.asarray(x, np.float32), *linf_bounds(s, self.eps))
        if self._project is not None:
            x = np.asarray(self._project(x[None], s[None], self.victim.normalize)[0], np.float32)
        return x

    def _obs(self) -> np.ndarray:
        """What the adversary observes now: ``s``, or :func:`~.victims.memory_view` of ``s`` and the
        victim's state before it consumes this step's observation."""
        if self._memory:
            return memory_view(self._s, self._victim_np.memory()[0])
        return self._s.copy()

    # -- gym API ------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self._rng = np.random.default_rng(seed)
            self._gen = torch.Generator().manual_seed(int(seed))
        obs, info = self.env.reset(seed=seed)
        self._victim_np.reset(1)
        self._s = self.victim.normalize(obs)
        return self._obs(), info

    def step(self, action: np.ndarray):
        if self._s is None:
            raise RuntimeError("call reset() before step()")
        s_hat = self.perturbed(self._s, action)
        a_v = self._victim_act(s_hat)  # advances an LSTM victim's state on what it saw
        obs, r, term, trunc, info = self.env.step(a_v)
        info = dict(info)
        info["victim_reward"] = float(r)
        info["obs_hat"] = s_hat
        info["victim_action"] = a_v
        self._s = self.victim.normalize(obs)
        return self._obs(), -float(r), bool(term), bool(trunc), info

    def close(self) -> None:
        self.env.close()


def adversary_env_fn(env_id: EnvSpec, victim: Any, eps: float, mode: str = "state",
                     max_episode_steps: int | None = None,
                     **kwargs: Any) -> Callable[[], gym.Env]:
    """``() -> AdversaryEnv(env_id, victim, eps, mode, **kwargs)`` (``env_id``: an id or a
    factory of the victim's environment), the ``env_fn`` of
    :class:`samdp.deep.engine.ppo.PPOTrainer`; the closure holds the victim by reference.
    ``max_episode_steps`` (steps; None or 0: none beyond the environment's own) adds a
    ``TimeLimit`` around it, as ``gym.make`` would."""

    def make() -> gym.Env:
        env = AdversaryEnv(env_id, victim, eps, mode=mode, **kwargs)
        return gym.wrappers.TimeLimit(env, int(max_episode_steps)) if max_episode_steps else env

    return make
