"""The bridge between the exact tabular SA-MDP theory and the learned (deep) attacks.

:class:`SAMDPEnv` turns any :class:`samdp.SAMDP` into a Gymnasium environment whose observation is
a continuous feature vector ``phi(s)`` of the true state (float32, shape ``(D,)``):

- by default a fixed seeded random embedding, ``phi(s) ~ U[0, 1]^D`` (:func:`random_features`);
- or features given by the caller, e.g. the gridworld's normalised cell coordinates
  ``(row / (H - 1), column / (W - 1))``, built outside the library.

**Perturbation sets, exactly.** The radius is ``eps >= max_{s, s' in B(s)} ||phi(s') - phi(s)||_inf``
(default: that maximum times ``1 + EPS_MARGIN``, :func:`ball_radius`), so every state of B(s) has its
features inside the l_inf ball ``Ball(phi(s), eps)``. A shown point ``x`` of the ball is *snapped*
to the nearest (Euclidean; ties to the lowest state id) features among B(s) only
(:meth:`SAMDPEnv.snap`). Hence the set of states an adversary can show at s is exactly B(s): every
member is reached (by its own features, at distance 0), nothing outside B(s) ever is (the snap
never looks outside it). The l_inf distance is symmetric while B need not be (nor contain s), which
is why the snap, not the geometry alone, restricts the choice to B(s).

**The deep learners' hook.** :meth:`SAMDPEnv.project_observation` snaps a perturbed
observation (in the learner's normalised units) to the features of the nearest state of B(s),
s told by the clean observation's features (which must then differ between all states). The
adversary's MDP (:class:`~samdp.deep.attacks.adversary_env.AdversaryEnv`) and ATLA's agent phase
(:class:`~samdp.deep.methods.atla_ppo.ATLATrainer`) call it after their l_inf projection, so every
observation a deep agent or victim sees is the features of a state of B(s): a deep agent trained
on this env faces the tabular threat model exactly. Environments are passed to the learners as
factories (:func:`env_factory`), not registered ids.

**Discount.** The SA-MDP discounts by ``gamma``; a PPO learner discounts by its own
``learner_gamma`` (0.99). After every step the episode continues with probability
``gamma / learner_gamma`` (else it terminates), so a learner discounting at ``learner_gamma``
maximises exactly the SA-MDP's ``gamma``-discounted value in expectation. Absorbing zero-reward
states (every allowed action stays, reward 0: value 0) also terminate. Rewards are the expected
rewards ``R[s, a]`` (values depend only on them). The initial state is drawn from
``initial_belief`` (default uniform, as in :mod:`samdp.robust`); values are aggregated as
``initial_belief @ V``.

**Three kinds of action** (``perturber``):

``victim=None`` (the agent's environment)
    action: ``A`` scores in ``[-1, 1]``; the agent takes the allowed action of highest score.
``perturber="observation"`` with a tabular ``victim`` (the adversary's MDP, Lemma 1)
    action: the point ``x`` shown to the victim; the env snaps it to ``s_hat`` in B(s) and the
    victim acts on ``s_hat``; the reward is the victim's ``r`` (AdversaryEnv negates it).
    :func:`tabular_victim` wraps this env and an identity :class:`~samdp.deep.agents.agent.Agent` so
    that :func:`samdp.deep.attacks.optimal.train_adversary` (the paper's learned "optimal"
    attack, through :class:`~samdp.deep.attacks.adversary_env.AdversaryEnv`) attacks a tabular
    policy unchanged.
``perturber="direction"`` with a tabular ``victim`` (PA-AD's director MDP)
    action: a direction ``d`` in the victim's ACTION space ``R^A``; the reward is the
    adversary's, ``-r`` (this env is the director's MDP itself). A tabular victim's actions are
    discrete, so its policy at a shown state is a point ``pi(s_hat)`` of the simplex and the
    reachable policies at s are the finite set ``{pi(s') : s' in B(s)}``. The actor
    (:func:`tabular_paad_actor`) is PA-AD's "projection" objective maximised exactly over that
    set: ``s_hat = argmax_{s' in B(s)} <pi(s') - pi(s), d>`` (ties to the lowest id). The
    gradient actor of :mod:`samdp.deep.attacks.paad` cannot be used: a tabular policy is piecewise
    constant in the observation, its gradient is zero. Every extreme point of the reachable set
    (for a deterministic victim: every action some state of B(s) shows) is one direction away,
    and the Lemma-1 optimum is attained at an extreme point (the backup is linear in
    ``pi(s_hat)``), so PA-AD's optimum equals the exact optimal adversary's value.

Victims are objects with ``reset()`` and ``act(s_hat, rng) -> action`` (:class:`TabularVictim`);
:class:`PolicyVictim` wraps an ``(S,)`` or ``(S, A)`` policy. A finite-state controller victim
implements the same two methods (its node advances on each shown state).

Learned attacks judged by the exact optimum on this env: :mod:`samdp.deep.tabular.learned_vs_exact`.
Two companions build on this env: :mod:`samdp.deep.tabular.deep_vs_tabular_atla` (deep ATLA trained on it,
against tabular ATLA) and :mod:`samdp.deep.tabular.controller_victims` (a finite-state
controller as the victim
of the learned memory-aware attack, against :func:`samdp.robust.fsc_worst_case`).
"""

from __future__ import annotations

from typing import Any, Protocol

import gymnasium as gym
import numpy as np

from samdp.policy import as_policy_matrix
from samdp.samdp import SAMDP

__all__ = ["PERTURBERS", "EPS_MARGIN", "LEARNER_GAMMA", "random_features", "ball_radius", "TabularVictim",
           "PolicyVictim", "tabular_paad_actor", "SAMDPEnv", "env_factory", "tabular_victim"]


PERTURBERS = ("observation", "direction")


EPS_MARGIN = 0.05


LEARNER_GAMMA = 0.99


def random_features(n_states: int, dim: int = 4, seed: int = 0) -> np.ndarray:
    """The default embedding: ``phi(s) ~ U[0, 1]^dim`` i.i.d., seeded; ``(S, dim)`` float32."""
    if n_states < 1 or dim < 1:
        raise ValueError(f"need n_states >= 1 and dim >= 1, got {n_states}, {dim}")
    return np.random.default_rng(seed).uniform(0.0, 1.0, (int(n_states), int(dim))).astype(
        np.float32)


def ball_radius(samdp: SAMDP, features: np.ndarray) -> float:
    """``max_{s, s' in B(s)} ||phi(s') - phi(s)||_inf``: the smallest radius whose ball around
    every state's features holds the features of all of B(s)."""
    phi = np.asarray(features, np.float64)
    _check_shape(samdp, phi)
    s, t = np.nonzero(samdp.allowed)
    return float(np.abs(phi[t] - phi[s]).max())


def _check_shape(samdp: SAMDP, features: np.ndarray) -> None:
    S = samdp.n_states
    if features.ndim != 2 or features.shape[0] != S or features.shape[1] < 1:
        raise ValueError(f"features must have shape (S, D) = ({S}, D); got {features.shape}")
    if not np.all(np.isfinite(features)):
        raise ValueError("features must be finite")


def _check_features(samdp: SAMDP, features: np.ndarray, eps: float) -> None:
    S = samdp.n_states
    if not np.isfinite(eps) or eps < 0:
        raise ValueError(f"eps must be a finite non-negative radius, got {eps}")
    for s in range(S):
        members = samdp.perturbation_set(s)
        far = np.abs(features[members] - features[s]).max(axis=1) > eps
        if far.any():
            raise ValueError(f"state {int(members[far][0])} is in B({s}) but its features lie "
                             f"outside the l_inf ball of radius {eps} around state {s}'s; "
                             f"raise eps to at least ball_radius(samdp, features)")
        f = features[members]
        if len(np.unique(f, axis=0)) < len(members):
            raise ValueError(f"two states of B({s}) = {members.tolist()} have the same features; "
                             f"the snap could not tell them apart")


class TabularVictim(Protocol):
    """A victim acting on shown state ids: ``reset()`` at an episode start, then ``act(s_hat,
    rng) -> action`` once per step (a memoryful victim updates its memory there)."""

    def reset(self) -> None: ...

    def act(self, s_hat: int, rng: np.random.Generator) -> int: ...


class PolicyVictim:
    """A memoryless tabular policy ``(S,)`` int or ``(S, A)`` row-stochastic as a victim.

    Attributes
    ----------
    matrix : ndarray (S, A)
        The policy as a row-stochastic matrix.
    """

    def __init__(self, policy: np.ndarray, n_states: int, n_actions: int) -> None:
        self.matrix = as_policy_matrix(policy, n_states, n_actions)
        self.deterministic = bool(np.all(self.matrix.max(axis=1) == 1.0))
        self._greedy = self.matrix.argmax(axis=1)
        self._cum = np.cumsum(self.matrix, axis=1)

    def reset(self) -> None:
        """Nothing to reset (no memory)."""

    def act(self, s_hat: int, rng: np.random.Generator) -> int:
        if self.deterministic:
            return int(self._greedy[s_hat])
        c = self._cum[s_hat]
        return int(min(np.searchsorted(c, rng.random() * c[-1], side="right"), len(c) - 1))


def tabular_paad_actor(pi: np.ndarray, members: np.ndarray, s: int, d: np.ndarray) -> int:
    """PA-AD's actor for a tabular victim: ``argmax_{s' in members} <pi[s'] - pi[s], d>``.

    Parameters
    ----------
    pi : ndarray (S, A)
        The victim's policy matrix.
    members : ndarray (k,) int
        B(s), sorted (ties go to the lowest state id).
    s : int
        True state.
    d : ndarray (A,)
        The director's direction in the victim's action space (any scale).
    """
    score = (pi[members] - pi[s]) @ np.asarray(d, np.float64)
    return int(members[int(np.argmax(score))])


class SAMDPEnv(gym.Env):
    """An SA-MDP as a Gymnasium environment with continuous observations (module docstring).

    Parameters
    ----------
    samdp : SAMDP
    features : ndarray (S, D), optional
        ``phi(s)`` per state (default :func:`random_features` with ``feature_dim``,
        ``feature_seed``). Features of the states of each B(s) must differ.
    eps : float, optional
        l_inf radius in feature units (default :func:`ball_radius` times ``1 + EPS_MARGIN``); every
        member of B(s) must lie within it, else ``ValueError``.
    initial_belief : ndarray (S,), optional
        Initial true-state distribution (default uniform).
    victim : ndarray (S,) / (S, A) or TabularVictim, optional
        None: the agent's environment. Else the attacked tabular agent.
    perturber : {"observation", "direction"}
        With a victim: what the action is (module docstring).
    learner_gamma : float
        Discount of the learner; the episode continues with probability
        ``gamma / learner_gamma`` per step (``ValueError`` if ``gamma > learner_gamma``).
    max_episode_steps : int
        Time limit (a truncation).
    feature_dim, feature_seed : int
        Of the default random embedding.
    seed : int
        Seed of the env's randomness (transitions, initial state, continuation, victim's actions)
        until ``reset(seed=...)``.
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, samdp: SAMDP, features: np.ndarray | None = None, eps: float | None = None,
                 initial_belief: np.ndarray | None = None, victim: Any = None,
                 perturber: str = "observation", learner_gamma: float = LEARNER_GAMMA,
                 max_episode_steps: int = 1000, feature_dim: int = 4, feature_seed: int = 0,
                 seed: int = 0) -> None:
        if not isinstance(samdp, SAMDP):
            raise TypeError(f"samdp must be a SAMDP, got {type(samdp).__name__}")
        if perturber not in PERTURBERS:
            raise ValueError(f"perturber must be one of {PERTURBERS}, got {perturber!r}")
        mdp = samdp.mdp
        S, A = samdp.n_states, samdp.n_actions
        self.samdp = samdp
        phi = (random_features(S, feature_dim, feature_seed) if features is None
               else np.asarray(features, np.float32))
        self.eps = float(ball_radius(samdp, phi) * (1.0 + EPS_MARGIN) if eps is None else eps)
        _check_features(samdp, phi, self.eps)
        self.features = phi.copy()
        self.features.setflags(write=False)
        D = phi.shape[1]
        b0 = np.full(S, 1.0 / S) if initial_belief is None else np.asarray(initial_belief, float)
        if b0.shape != (S,) or np.any(b0 < 0) or abs(b0.sum() - 1.0) > 1e-8:
            raise ValueError(f"initial_belief must be a distribution of shape ({S},)")
        self.initial_belief = b0 / b0.sum()
        if not 0.0 < learner_gamma < 1.0 or mdp.gamma > learner_gamma:
            raise ValueError(f"learner_gamma must be in (0, 1) and >= the SA-MDP's gamma "
                             f"{mdp.gamma}, got {learner_gamma}")
        self.continue_prob = mdp.gamma / learner_gamma
        if max_episode_steps < 1:
            raise ValueError(f"max_episode_steps must be >= 1, got {max_episode_steps}")
        self.max_episode_steps = int(max_episode_steps)
        if victim is not None and not hasattr(victim, "act"):
            victim = PolicyVictim(victim, S, A)
        self.victim = victim
        self.perturber = perturber
        if perturber == "direction" and victim is not None and not isinstance(victim, PolicyVictim):
            raise ValueError("perturber='direction' needs a memoryless tabular policy victim")
        self.members = [samdp.perturbation_set(s) for s in range(S)]
        self._distinct = len(np.unique(self.features, axis=0)) == S
        P = mdp.transition_matrix
        self._P = (P.indptr, P.indices, P.data)
        self._R = np.asarray(mdp.expected_rewards, np.float64)
        self._mask = mdp.action_mask
        stays = np.asarray(P[np.arange(S * A), np.repeat(np.arange(S), A)]).reshape(S, A) == 1.0
        self.absorbing = np.all(~self._mask | (stays & (self._R == 0.0)), axis=1)
        lo, hi = phi.min(axis=0), phi.max(axis=0)
        self.observation_space = gym.spaces.Box(lo, hi, (D,), np.float32)
        if victim is None or perturber == "direction":
            self.action_space = gym.spaces.Box(-1.0, 1.0, (A,), np.float32)
        else:
            self.action_space = gym.spaces.Box(lo - self.eps, hi + self.eps, (D,), np.float32)
        self._rng = np.random.default_rng(seed)
        self.state: int | None = None
        self._t = 0

    # -- the perturbation sets --------------------------------------------------------------
    def snap(self, s: int, x: np.ndarray) -> int:
        """The state of B(s) whose features are nearest (Euclidean) to ``x`` ``(D,)``."""
        return self._nearest_member(s, x, self.features)

    def _nearest_member(self, s: int, x: np.ndarray, Z: np.ndarray) -> int:
        """The state t of B(s) whose row ``Z[t]`` is nearest (Euclidean; ties to the lowest id)
        to ``x`` ``(D,)``."""
        m = self.members[s]
        dist = ((np.asarray(Z[m], np.float64) - np.asarray(x, np.float64)) ** 2).sum(axis=1)
        return int(m[int(np.argmin(dist))])

    def shown_state(self, s: int, action: np.ndarray) -> int:
        """The state shown to the victim at true state ``s`` for this env's ``action``."""
        if self.perturber == "direction":
            return tabular_paad_actor(self.victim.matrix, self.members[s], s, np.clip(action, -1, 1))
        x = np.clip(np.asarray(action, np.float64), self.features[s] - self.eps,
                    self.features[s] + self.eps)
        return self.snap(s, x)

    def project_observation(self, shown: np.ndarray, clean: np.ndarray,
                            normalize: Any = None) -> np.ndarray:
        """The deep learners' hook (:func:`~samdp.deep.attacks.adversary_env.observation_projector`):
        snap perturbed observations to the features of the nearest state of B(s).

        Parameters
        ----------
        shown : ndarray (M, D)
            Perturbed observations, in the caller's normalised units.
        clean : ndarray (M, D)
            The clean observations they perturb, same units: ``normalize(phi(s))`` of the true
            states s (told apart by their features, which must then differ between all states).
        normalize : callable, optional
            The caller's map from raw observations ``(K, D)`` to its normalised units (default:
            the identity).

        Returns
        -------
        ndarray (M, D) float32
            ``normalize(phi(t))``, t the state of B(s) whose normalised features are nearest
            (Euclidean; ties to the lowest id) to the shown point; with the identity, what
            :meth:`snap` picks.
        """
        Z = np.asarray(self.features if normalize is None else normalize(self.features), np.float64)
        shown = np.atleast_2d(np.asarray(shown, np.float64))
        clean = np.atleast_2d(np.asarray(clean, np.float64))
        if shown.shape != clean.shape or shown.shape[1:] != Z.shape[1:]:
            raise ValueError(f"shown and clean must both have shape (M, {Z.shape[1]}); got "
                             f"{shown.shape} and {clean.shape}")
        out = np.empty(shown.shape, np.float32)
        for i, s in enumerate(self.states_of(clean, Z)):
            out[i] = Z[self._nearest_member(s, shown[i], Z)]
        return out

    def states_of(self, obs: np.ndarray, Z: np.ndarray | None = None) -> np.ndarray:
        """The states ``(M,)`` whose features (or rows of ``Z``, e.g. normalised features) the
        observations ``obs`` ``(M, D)`` are; ``ValueError`` if one is no state's features, or if
        two states share features (an observation would not tell them apart)."""
        Z = self.features.astype(np.float64) if Z is None else np.asarray(Z, np.float64)
        if not self._distinct:
            raise ValueError("two states have the same features, so an observation does not "
                             "identify the state; give every state its own features")
        obs = np.atleast_2d(np.asarray(obs, np.float64))
        d = ((obs[:, None, :] - Z[None]) ** 2).sum(axis=2)  # (M, S)
        s = d.argmin(axis=1)
        tol = 1e-10 * (1.0 + float(np.abs(Z).max())) ** 2
        far = d[np.arange(len(s)), s] > tol
        if far.any():
            raise ValueError(f"observation {obs[far][0].tolist()} is not the features of a state "
                             f"(nearest: state {int(s[far][0])})")
        return s

    def agent_action(self, s: int, scores: np.ndarray) -> int:
        """The allowed action at state ``s`` of highest score (ties to the lowest id): how an
        agent's ``A`` scores act (``victim=None``)."""
        return int(np.argmax(np.where(self._mask[s], np.asarray(scores, np.float64), -np.inf)))

    # -- gym API ----------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self.state = int(self._rng.choice(self.samdp.n_states, p=self.initial_belief))
        self._t = 0
        if self.victim is not None:
            self.victim.reset()
        return self.features[self.state].copy(), {"state": self.state}

    def step(self, action: np.ndarray):
        if self.state is None:
            raise RuntimeError("call reset() before step()")
        s = self.state
        info: dict[str, Any] = {"state": s}  # where this step acted (reset's: the first state)
        if self.victim is None:
            a = self.agent_action(s, action)
        else:
            s_hat = self.shown_state(s, action)
            a = int(self.victim.act(s_hat, self._rng))
            info["shown_state"] = s_hat
        info["action"] = a
        r = float(self._R[s, a])
        info["victim_reward"] = r
        indptr, idx, p = self._P
        lo, hi = indptr[s * self.samdp.n_actions + a], indptr[s * self.samdp.n_actions + a + 1]
        cum = np.cumsum(p[lo:hi])
        k = min(int(np.searchsorted(cum, self._rng.random() * cum[-1], side="right")), hi - lo - 1)
        self.state = int(idx[lo + k])
        self._t += 1
        term = bool(self.absorbing[self.state]) or (self.continue_prob < 1.0 and
                                                    self._rng.random() >= self.continue_prob)
        trunc = (not term) and self._t >= self.max_episode_steps
        reward = -r if self.perturber == "direction" and self.victim is not None else r
        return self.features[self.state].copy(), reward, term, trunc, info


def env_factory(samdp: SAMDP, label: str = "SamdpBridge", **env_kwargs: Any) -> Any:
    """``() -> SAMDPEnv(samdp, **env_kwargs)``, the environment factory the deep learners take
    (:class:`~samdp.deep.engine.ppo.PPOTrainer`'s ``env_fn``, :class:`~samdp.deep.attacks.adversary_env.
    AdversaryEnv`'s env); ``label`` names it in configs (its ``env_label``)."""

    def make() -> SAMDPEnv:
        return SAMDPEnv(samdp, **env_kwargs)

    make.env_label = label  # type: ignore[attr-defined]
    return make


def tabular_victim(samdp: SAMDP, policy: Any, hidden: tuple[int, ...] = (64, 64),
                   **env_kwargs: Any) -> tuple[Any, Any]:
    """A tabular policy as a victim of :func:`samdp.deep.attacks.optimal.train_adversary`.

    Returns ``(env_fn, agent)``: ``env_fn`` builds a :class:`SAMDPEnv` with ``victim=policy`` and
    ``perturber="observation"`` (:func:`env_factory`, pass it as ``env_id``), and ``agent`` is an
    identity
    :class:`~samdp.deep.agents.agent.Agent`: its "action" is the (perturbed) observation it saw, which
    the env snaps to B(s) and hands to the tabular policy. Its normaliser is the identity, so the
    adversary's ball is the env's (feature units). ``agent.arch["hidden"]`` is the width the
    adversary gets (its own network is one identity layer). This is the only place that knows
    how :class:`~samdp.deep.attacks.adversary_env.AdversaryEnv` reaches its victim.

    Parameters
    ----------
    samdp : SAMDP
    policy : ndarray (S,) / (S, A) or TabularVictim
    hidden : tuple of int
        The adversary's hidden widths (paper: 64, 64).
    env_kwargs
        Passed to :class:`SAMDPEnv` (features, eps, initial_belief, ...).
    """
    import torch

    from samdp.deep.agents.agent import Agent
    from samdp.deep.engine.networks import MLPPolicyNet, MLPValueNet
    from samdp.deep.engine.normalize import ObsNormalizer

    env = SAMDPEnv(samdp, victim=policy, perturber="observation", **env_kwargs)
    D = env.features.shape[1]
    env_fn = env_factory(samdp, "SamdpBridgeVictim", victim=env.victim, perturber="observation",
                         **{**env_kwargs, "features": env.features, "eps": env.eps})
    pol, val = MLPPolicyNet(D, D, ()), MLPValueNet(D, ())
    with torch.no_grad():
        lin = pol.mean_net[0]
        lin.weight.copy_(torch.eye(D))
        lin.bias.zero_()
    arch = {"kind": "mlp", "obs_dim": D, "act_dim": D, "hidden": list(hidden), "init_log_std": 0.0}
    agent = Agent(pol, val, ObsNormalizer(D, eps=0.0), env.action_space.low,
                  env.action_space.high, arch, {"bridge_eps": env.eps})
    return env_fn, agent
