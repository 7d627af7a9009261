"""Deep ATLA on a tabular SA-MDP (through :class:`~samdp.deep.tabular.samdp_env.SAMDPEnv`) against tabular
ATLA, both agents judged by their exact worst case.

:func:`deep_atla_vs_tabular` trains the deep ATLA method (``atla-ppo``:
:class:`~samdp.deep.methods.atla_ppo.ATLATrainer`, an MLP agent alternating with a learned MLP adversary) on
the SA-MDP's env. The agent observes ``phi(s)`` and outputs ``A`` action scores (the env takes
the highest); the adversary perturbs the observation in the l_inf ball and the env's
``project_observation`` hook snaps it to the features of a state of B(s), in both of ATLA's
phases, so the agent is trained against exactly the SA-MDP's threat model. The agent's
observation normaliser is frozen at the identity (the features lie in ``[0, 1]`` already), so
the ball is the env's own, in feature units, as for the learned attacks of
:func:`samdp.deep.tabular.learned_vs_exact.learned_vs_exact`.

The trained agent is read off as a memoryless tabular policy, its greedy action at each state's
features (:func:`greedy_policy`), and judged exactly: its worst case is Lemma 1's optimal
adversary (:meth:`samdp.SAMDP.optimal_adversary`). Peers computed in the same call:

- the natural-optimal policy (policy iteration) and its worst case;
- tabular ATLA (:func:`samdp.robust.alternating_training`): finite-state controllers against
  exact adversaries, its best round's exact worst case (node-aware adversary);
- where the SA-MDP is small enough, the best worst case of any deterministic memoryless policy
  (exhaustive search): the ceiling of a memoryless read-off.
"""

from __future__ import annotations

import itertools
import time
from typing import Any

import numpy as np

from samdp.deep.tabular.learned_vs_exact import read_off_optimal
from samdp.deep.tabular.samdp_env import LEARNER_GAMMA, SAMDPEnv, env_factory
from samdp.dynamic_programming import evaluate_policy, policy_iteration
from samdp.policy import as_policy_matrix
from samdp.samdp import SAMDP

__all__ = ["bridge_atla_config", "greedy_policy", "best_memoryless_worst_case", "deep_atla_vs_tabular",
           "BRIDGE_ATLA_DEFAULTS"]

BRIDGE_ATLA_DEFAULTS: dict[str, Any] = {
    "num_steps": 2048, "num_minibatches": 32, "policy_lr": 3e-4, "value_lr": 2.5e-4,
    "adv_policy_lr": 3e-3, "adv_value_lr": 2.5e-3}
"""ATLA settings of :func:`deep_atla_vs_tabular`: the project's PPO defaults for the agent and,
for the adversary, the rates of the learned attack of
:func:`samdp.deep.tabular.learned_vs_exact.learned_vs_exact` (10x the agent's,
:data:`samdp.deep.attacks.optimal.PLAIN_VICTIM_LR_FACTOR`)."""


def bridge_atla_config(env: SAMDPEnv, steps: int, seed: int = 0,
                       overrides: dict[str, Any] | None = None) -> Any:
    """The :class:`~samdp.deep.methods.atla_ppo.ATLAConfig` of an ``atla-ppo`` run on ``env``.

    Parameters
    ----------
    env : SAMDPEnv
        The agent's env (``victim=None``); its radius ``eps`` is the attack radius.
    steps : int
        Agent environment steps (the adversary trains as many on top).
    seed : int
    overrides : dict, optional
        Config fields over :data:`BRIDGE_ATLA_DEFAULTS` (``eps``, ``gamma``, ``network`` and
        ``env_id`` are fixed by the bridge).
    """
    from samdp.deep.methods.atla_ppo import ATLAConfig

    fixed = {"env_id": "SamdpBridge", "method": "atla-ppo", "network": "mlp", "kappa": 0.0,
             "eps": float(env.eps), "gamma": LEARNER_GAMMA}
    bad = sorted(set(overrides or {}) & set(fixed))
    if bad:
        raise ValueError(f"{bad} are fixed by the bridge (the env's radius and discount, an MLP "
                         f"agent); drop them from overrides")
    kw = {**BRIDGE_ATLA_DEFAULTS, **(overrides or {}), **fixed, "total_steps": int(steps),
          "seed": int(seed), "checkpoint_every": 0, "tensorboard": False}
    return ATLAConfig(**kw)


def greedy_policy(env: SAMDPEnv, agent: Any) -> np.ndarray:
    """The memoryless tabular policy ``(S,)`` of a deep agent on ``env``: at each state s, the
    action the env takes for the agent's mean scores at ``phi(s)`` (:meth:`SAMDPEnv.agent_action`),
    i.e. what the deterministic agent does when it is shown s."""
    scores, _ = agent.act(env.features.astype(np.float32), None, deterministic=True)
    return np.array([env.agent_action(s, scores[s]) for s in range(env.samdp.n_states)],
                    dtype=np.int64)


def best_memoryless_worst_case(samdp: SAMDP, initial_belief: np.ndarray,
                               limit: int = 4096) -> tuple[float, np.ndarray | None]:
    """``max over deterministic memoryless policies of (initial_belief @ worst-case values)``, by
    exhaustive search over all ``A^S`` policies (Lemma 1 for each); ``(nan, None)`` when
    ``A^S > limit``. Returns the value and a maximising policy ``(S,)``."""
    S, A = samdp.n_states, samdp.n_actions
    if A ** S > limit:
        return float("nan"), None
    best, arg = -np.inf, None
    for pol in itertools.product(range(A), repeat=S):
        p = np.array(pol, dtype=np.int64)
        v = float(initial_belief @ samdp.optimal_adversary(p).agent_values)
        if v > best:
            best, arg = v, p
    return best, arg


def deep_atla_vs_tabular(samdp: SAMDP, steps: int = 100_000, seed: int = 0, *,
                         features: np.ndarray | None = None, eps: float | None = None,
                         initial_belief: np.ndarray | None = None, feature_dim: int = 4,
                         feature_seed: int = 0, overrides: dict[str, Any] | None = None,
                         tabular_rounds: int = 4, tabular_time_limit: float = 5.0,
                         tabular_max_iter: int = 200,
                         exhaustive_limit: int = 4096) -> dict[str, Any]:
    """Train deep ATLA on ``samdp``'s env and compare its exact worst case with tabular ATLA's.

    Parameters
    ----------
    samdp : SAMDP
        Without action masks (the deep agent's action at a shown state is applied at the true
        one).
    steps : int
        Agent environment steps of deep ATLA (its adversary trains as many on top).
    seed : int
        Training seed.
    features, eps, initial_belief, feature_dim, feature_seed
        Of the :class:`~samdp.deep.tabular.samdp_env.SAMDPEnv`.
    overrides : dict, optional
        ATLA config fields (:func:`bridge_atla_config`).
    tabular_rounds, tabular_time_limit, tabular_max_iter
        Of :func:`samdp.robust.alternating_training` (rounds; seconds and solver iterations per
        round).
    exhaustive_limit : int
        Largest ``A^S`` for which :func:`best_memoryless_worst_case` is searched (else nan).

    Returns
    -------
    dict
        Values at ``initial_belief`` (``b0 @ V``): ``unattacked_optimal_value`` (``V*``),
        ``natural_worst_case`` (the natural-optimal policy under its optimal adversary);
        ``deep_natural_value``, ``deep_worst_case`` (the read-off policy, Lemma 1),
        ``deep_vs_own_adversary`` (the read-off policy against the read-off final ATLA
        adversary); ``tabular_worst_case`` (tabular ATLA's best round) and
        ``tabular_worst_cases`` (per round), ``tabular_nodes``; ``best_memoryless_worst_case``
        (nan when not searched); ``deep_policy`` ``(S,)``, ``steps``, ``adv_steps``, ``eps``,
        ``deep_seconds``, ``tabular_seconds``, ``agent`` and ``adversary`` (Agents).
    """
    from samdp.deep.methods.atla_ppo import ATLATrainer
    from samdp.robust import alternating_training

    mask = samdp.mdp.action_mask
    if mask is not None and not mask.all():
        raise ValueError("the SA-MDP has action masks: a deep agent's action chosen at a shown "
                         "state may be disallowed at the true state; use an SA-MDP without them")
    env_kw = dict(features=features, eps=eps, initial_belief=initial_belief,
                  feature_dim=feature_dim, feature_seed=feature_seed, learner_gamma=LEARNER_GAMMA)
    env = SAMDPEnv(samdp, **env_kw)
    env_fn = env_factory(samdp, **{**env_kw, "features": env.features, "eps": env.eps})
    b0 = env.initial_belief
    cfg = bridge_atla_config(env, steps, seed, overrides)
    t0 = time.perf_counter()
    trainer = ATLATrainer(cfg, env_fn=env_fn)
    trainer.obs_norm.frozen = True  # identity: the ball is the env's, in feature units
    try:
        while not trainer.done:
            trainer.iterate()
        agent, adversary = trainer.agent(), trainer.adversary()
        agent_steps, adv_steps = int(trainer.steps), int(trainer.adv.steps)
    finally:
        trainer.close()
    deep_s = time.perf_counter() - t0
    pi = greedy_policy(env, agent)
    opt = policy_iteration(samdp.mdp)
    t1 = time.perf_counter()
    tab = alternating_training(samdp, tabular_rounds, initial_belief=b0,
                               time_limit=tabular_time_limit, max_iter=tabular_max_iter)
    tab_s = time.perf_counter() - t1
    best_ml, _ = best_memoryless_worst_case(samdp, b0, exhaustive_limit)
    return {
        "unattacked_optimal_value": float(b0 @ opt.values),
        "natural_worst_case": float(b0 @ samdp.optimal_adversary(opt.policy).agent_values),
        "deep_natural_value": float(b0 @ evaluate_policy(
            samdp.mdp, as_policy_matrix(pi, samdp.n_states, samdp.n_actions))),
        "deep_worst_case": float(b0 @ samdp.optimal_adversary(pi).agent_values),
        "deep_vs_own_adversary": float(b0 @ samdp.evaluate(pi, read_off_optimal(env, adversary))),
        "tabular_worst_case": float(tab.rounds[tab.best_round].worst_case_value),
        "tabular_worst_cases": tab.worst_case_values,
        "tabular_nodes": int(tab.rounds[tab.best_round].n_nodes),
        "best_memoryless_worst_case": best_ml,
        "deep_policy": pi, "steps": agent_steps, "adv_steps": adv_steps, "eps": env.eps,
        "deep_seconds": deep_s, "tabular_seconds": tab_s, "agent": agent, "adversary": adversary,
    }
