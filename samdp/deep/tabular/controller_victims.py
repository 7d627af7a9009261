"""A tabular finite-state controller as a victim of the learned memory-aware attack, judged
exactly against :func:`samdp.robust.fsc_worst_case`.

:class:`FSCVictim` wraps a :class:`~samdp.pomdp.fsc.FiniteStateController` as a deep victim of
the agent's env of an SA-MDP (:class:`~samdp.deep.tabular.samdp_env.SAMDPEnv` with ``victim=None``): it
observes features, outputs ``A`` action scores (+1 for its action, -1 for the others), and
brings its own numpy copy (``numpy_victim()``, :func:`samdp.deep.attacks.victims.numpy_victim`)
whose memory is the controller's node, one-hot over ``N + 1`` entries (entry N: ``START``,
before the first step). The timing is :func:`samdp.robust.fsc_worst_case`'s: at adversary state
(m, s) the victim, shown s_hat, moves to ``n ~ eta(. | m, s_hat)`` and acts ``a ~ psi(. | n)``;
the memory the adversary observes (:func:`~samdp.deep.attacks.victims.memory_view`, taken before
the victim consumes this step's observation) is m. The shown observation is the features of a
state of B(s) because :class:`~samdp.deep.attacks.adversary_env.AdversaryEnv` passes it through
the env's ``project_observation``; the controller reads that state off the features.

:func:`learned_vs_exact_fsc` trains the learned attack (``optimal-memory``: the adversary sees
(state, node), white box; or ``optimal``: the state only) against the controller, reads its
greedy choice per (node, state) off as a node-aware tabular adversary ``(N + 1, S)`` and
evaluates it exactly (:func:`node_aware_value`), beside the exact node-aware optimum.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any

import numpy as np

from samdp.deep.tabular.learned_vs_exact import damage_ratio
from samdp.deep.tabular.samdp_env import SAMDPEnv, env_factory
from samdp.pomdp.fsc import FiniteStateController
from samdp.robust.controllers import controller_tables
from samdp.samdp import SAMDP

__all__ = ["FSCVictim", "FSCMemory", "node_aware_value", "read_off_node_aware", "learned_vs_exact_fsc",
           "FSC_ATTACKS"]

FSC_ATTACKS = ("optimal-memory", "optimal")


class FSCMemory:
    """The numpy copy of an :class:`FSCVictim` (the interface of
    :class:`~samdp.deep.attacks.victims.NumpyVictim`): its memory is the controller's node.

    Parameters
    ----------
    env : SAMDPEnv
        Tells states from their features (:meth:`SAMDPEnv.states_of`).
    psi : ndarray (N, A)
        Action distribution per node.
    eta : ndarray (N + 1, S, N)
        Node distribution after being shown a state, from memory m (row N: ``START``); NaN rows
        for states the controller has no observation for.
    seed : int
        Of the controller's random choices (none when it is deterministic).
    """

    def __init__(self, env: SAMDPEnv, psi: np.ndarray, eta: np.ndarray, seed: int = 0) -> None:
        self.env, self.psi, self.eta = env, psi, eta
        self.N = psi.shape[0]
        self.memory_size = self.N + 1
        self._rng = np.random.default_rng(seed)
        self.reset(1)

    def reset(self, batch: int = 1) -> None:
        """Start ``batch`` episodes at ``START``."""
        self.node = np.full(int(batch), self.N, np.int64)

    def memory(self) -> np.ndarray:
        """One-hot of the current memory ``(B, N + 1)``."""
        return np.eye(self.N + 1, dtype=np.float32)[self.node]

    def _draw(self, p: np.ndarray) -> np.ndarray:
        """One index per row of the distributions ``p`` ``(B, K)`` (argmax where one-hot)."""
        if np.all(p.max(axis=1) == 1.0):
            return p.argmax(axis=1)
        c = np.cumsum(p, axis=1)
        u = self._rng.random(len(p))[:, None] * c[:, -1:]
        return np.minimum((u >= c).sum(axis=1), p.shape[1] - 1)

    def step(self, x: np.ndarray) -> np.ndarray:
        """Scores ``(B, A)`` for shown observations ``x`` ``(B, D)`` (features of states);
        advances the node."""
        t = self.env.states_of(x)
        d = self.eta[self.node, t]  # (B, N)
        if np.isnan(d).any():
            k = int(np.flatnonzero(np.isnan(d).any(axis=1))[0])
            raise ValueError(f"the controller has no observation for shown state {int(t[k])}; "
                             f'build the victim with unseen="stay" or give it every state')
        self.node = self._draw(d)
        a = self._draw(self.psi[self.node])
        A = self.psi.shape[1]
        return np.where(np.arange(A)[None] == a[:, None], 1.0, -1.0).astype(np.float32)


class FSCVictim:
    """A finite-state controller as a victim of the deep attacks on ``env`` (module docstring).

    Parameters
    ----------
    env : SAMDPEnv
        The agent's env (``victim=None``) of the SA-MDP.
    fsc : FiniteStateController
    observation_states : ndarray (O,) int, optional
        Observation id -> state (as in :func:`samdp.robust.fsc_worst_case`; default identity).
    unseen : {"error", "stay"}
        A shown state the controller has no observation for: ``ValueError``, or the node stays.
    seed : int
        Of the controller's random choices.
    hidden : tuple of int
        The adversary's widths (``arch["hidden"]``, as for a deep victim).

    Attributes
    ----------
    obs_dim, act_dim : int
        ``D`` features, ``A`` scores.
    recurrent : bool
        False: no LSTM (its memory is its own, seen through ``numpy_victim``).
    """

    recurrent = False

    def __init__(self, env: SAMDPEnv, fsc: FiniteStateController,
                 observation_states: np.ndarray | None = None, unseen: str = "error",
                 seed: int = 0, hidden: tuple[int, ...] = (64, 64)) -> None:
        if env.victim is not None:
            raise ValueError("FSCVictim needs the agent's env (SAMDPEnv with victim=None)")
        sm = env.samdp
        self.psi, self.eta, known = controller_tables(fsc, sm.n_states, sm.n_actions,
                                                       observation_states, unseen)
        if unseen == "error" and not known[sm.allowed.any(axis=0)].all():
            t = int(np.flatnonzero(sm.allowed.any(axis=0) & ~known)[0])
            raise ValueError(f"the adversary may show state {t}, which the controller has no "
                             f'observation for; pass unseen="stay" or give it every state')
        self.env, self.fsc, self.seed = env, fsc, int(seed)
        self.obs_dim, self.act_dim = int(env.features.shape[1]), int(sm.n_actions)
        self.action_low = -np.ones(self.act_dim, np.float32)
        self.action_high = np.ones(self.act_dim, np.float32)
        self.arch = {"hidden": list(hidden)}
        self.meta: dict[str, Any] = {"bridge_eps": env.eps, "source": "finite-state controller"}

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        """The identity (features are its observations), float32."""
        return np.asarray(obs, np.float32)

    def numpy_victim(self) -> FSCMemory:
        """A fresh copy with its memory at ``START``."""
        return FSCMemory(self.env, self.psi, self.eta, self.seed)


def node_aware_value(worst: Any, adversary: np.ndarray, initial_belief: np.ndarray) -> float:
    """The controller's exact value at ``initial_belief`` against a node-aware adversary.

    Parameters
    ----------
    worst : FSCWorstCase
        :func:`samdp.robust.fsc_worst_case` of the controller (its adversary MDP over
        ``(memory, state)`` is evaluated under ``adversary``).
    adversary : ndarray (N + 1, S) int
        Shown state at (memory m, true state s), row N: ``START``; must lie in B(s).
    initial_belief : ndarray (S,)
    """
    from samdp.dynamic_programming import evaluate_policy

    M, S = worst.adversary.shape
    nu = np.asarray(adversary, np.int64)
    if nu.shape != (M, S):
        raise ValueError(f"adversary must have shape (N + 1, S) = ({M}, {S}); got {nu.shape}")
    v = evaluate_policy(worst.mdp, nu.ravel())  # the adversary's values, minus the agent's
    return float(-(np.asarray(initial_belief) @ v.reshape(M, S)[M - 1]))


def read_off_node_aware(adv_env: Any, adversary: Any, n_memories: int) -> np.ndarray:
    """The tabular node-aware adversary ``(n_memories, S)`` of a trained memory-observing
    adversary: at each (memory m, state s), what ``adv_env`` (an
    :class:`~samdp.deep.attacks.adversary_env.AdversaryEnv` on the SA-MDP's env) shows for its
    mean action at the view ``[phi(s), onehot(m)]``. A state-only adversary (input ``D``) gives
    the same row for every m."""
    from samdp.deep.attacks.victims import memory_view

    env = adv_env.env.unwrapped
    phi = env.features.astype(np.float32)
    S, D = phi.shape
    out = np.zeros((n_memories, S), np.int64)
    for m in range(n_memories):
        view = memory_view(phi, np.tile(np.eye(n_memories, dtype=np.float32)[m], (S, 1)))
        a, _ = adversary.act(view if adversary.obs_dim > D else phi, None, deterministic=True)
        shown = np.stack([adv_env.perturbed(phi[s], a[s]) for s in range(S)])
        out[m] = env.states_of(shown)
    return out


def learned_vs_exact_fsc(samdp: SAMDP, fsc: FiniteStateController, attack: str = "optimal-memory",
                         steps: int = 200_000, seed: int = 0, *, settings: Any = None,
                         observation_states: np.ndarray | None = None, unseen: str = "error",
                         features: np.ndarray | None = None, eps: float | None = None,
                         initial_belief: np.ndarray | None = None, feature_dim: int = 4,
                         feature_seed: int = 0) -> dict[str, Any]:
    """Train a learned attack against a finite-state controller and compare it with the exact
    node-aware optimum (:func:`samdp.robust.fsc_worst_case`).

    Parameters
    ----------
    samdp : SAMDP
    fsc : FiniteStateController
        The victim (its nodes change on the shown states; :class:`FSCVictim`).
    attack : {"optimal-memory", "optimal"}
        "optimal-memory": the learned adversary observes (state, node) (white box, MLP);
        "optimal": the state only (a memoryless adversary, never stronger than the node-aware
        optimum).
    steps : int
        Adversary environment steps.
    seed : int
        Training seed.
    settings : AdversarySettings, optional
        Default: the attack's registered settings (paper defaults); the final adversary is read
        off (no snapshot selection), and the victim acts deterministically where it can.
    observation_states, unseen
        Of the controller (as in :func:`samdp.robust.fsc_worst_case`).
    features, eps, initial_belief, feature_dim, feature_seed
        Of the :class:`~samdp.deep.tabular.samdp_env.SAMDPEnv`.

    Returns
    -------
    dict
        ``natural_value`` (no attack), ``exact_adversary_value`` (the node-aware optimum),
        ``learned_adversary_value`` (the read-off adversary, :func:`node_aware_value`), all at
        ``initial_belief``; ``damage_ratio``, ``optimality_gap`` (learned - exact);
        ``learned_adversary`` and ``exact_adversary`` ``(N + 1, S)``; ``attack``, ``steps``,
        ``eps``, ``seconds``, ``adversary`` (the trained Agent), ``victim``.
    """
    from samdp.deep.attacks import get_attack
    from samdp.deep.attacks.adversary_env import AdversaryEnv
    from samdp.deep.attacks.optimal import train_adversary
    from samdp.robust import evaluate_fsc, fsc_worst_case

    if attack not in FSC_ATTACKS:
        raise ValueError(f"attack must be one of {FSC_ATTACKS}, got {attack!r}")
    s = replace(settings or get_attack(attack).settings(), steps=int(steps), select_every=0,
                observe_memory=attack == "optimal-memory", victim_deterministic=True)
    env_kw = dict(features=features, eps=eps, initial_belief=initial_belief,
                  feature_dim=feature_dim, feature_seed=feature_seed)
    env = SAMDPEnv(samdp, **env_kw)
    env_fn = env_factory(samdp, "SamdpBridgeFSC",
                         **{**env_kw, "features": env.features, "eps": env.eps})
    victim = FSCVictim(env_fn(), fsc, observation_states, unseen, seed=seed)
    t0 = time.perf_counter()
    adversary = train_adversary(victim, env.eps, s, mode="state", env_id=env_fn, seed=seed).adversary
    seconds = time.perf_counter() - t0
    b0 = env.initial_belief
    worst = fsc_worst_case(samdp, fsc, observation_states, b0, unseen)
    adv_env = AdversaryEnv(env_fn, victim, env.eps, observe_memory=s.observe_memory)
    nu = read_off_node_aware(adv_env, adversary, fsc.n_nodes + 1)
    adv_env.close()
    natural = evaluate_fsc(samdp, fsc, None, observation_states, b0, unseen)
    learned = node_aware_value(worst, nu, b0)
    return {"attack": attack, "natural_value": natural, "exact_adversary_value": worst.value,
            "learned_adversary_value": learned,
            "damage_ratio": damage_ratio(natural, worst.value, learned),
            "optimality_gap": learned - worst.value, "learned_adversary": nu,
            "exact_adversary": worst.adversary, "steps": int(s.steps), "eps": env.eps,
            "seconds": seconds, "adversary": adversary, "victim": victim}
