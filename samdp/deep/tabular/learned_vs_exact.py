"""Learned attacks judged by the exact theory.

:func:`learned_vs_exact` trains a learned attack against a tabular policy, reads the trained
adversary's greedy choice per state off as a tabular adversary, and evaluates it exactly
(:meth:`samdp.SAMDP.evaluate`) beside Lemma 1's optimum (:meth:`samdp.SAMDP.optimal_adversary`).
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any

import numpy as np

from samdp.deep.tabular.samdp_env import SAMDPEnv, env_factory, tabular_victim
from samdp.dynamic_programming import evaluate_policy
from samdp.policy import as_policy_matrix
from samdp.samdp import SAMDP

__all__ = ["ATTACKS", "read_off_optimal", "read_off_paad", "train_director", "damage_ratio",
           "learned_vs_exact"]


ATTACKS = ("optimal", "paad")


_TOL = 1e-9


def read_off_optimal(env: SAMDPEnv, adversary: Any) -> np.ndarray:
    """The tabular adversary ``(S,)`` of a trained state-space adversary: at each state, its mean
    perturbation (applied as :class:`~samdp.deep.attacks.optimal.OptimalAttack` does) snapped."""
    from samdp.deep.attacks.optimal import OptimalAttack

    S, D = env.features.shape
    att = OptimalAttack(_Dims(D), adversary, env.eps)
    att.reset(batch=S)
    x = att.perturb(env.features.astype(np.float32))
    return np.array([env.snap(s, x[s]) for s in range(S)], dtype=np.int64)


def read_off_paad(env: SAMDPEnv, director: Any) -> np.ndarray:
    """The tabular adversary ``(S,)`` of a trained PA-AD director on ``env`` (a
    ``perturber="direction"`` env): its mean direction per state through the actor."""
    d, _ = director.act(env.features.astype(np.float32), None, deterministic=True)
    return np.array([env.shown_state(s, d[s]) for s in range(env.samdp.n_states)], dtype=np.int64)


class _Dims:
    """Only the observation dimension of a victim (what OptimalAttack needs)."""

    def __init__(self, obs_dim: int) -> None:
        self.obs_dim = obs_dim


def train_director(env_fn: Any, settings: Any, lrs: tuple[float, float], seed: int = 0,
                   hidden: tuple[int, ...] = (64, 64)) -> Any:
    """PA-AD's director on a ``perturber="direction"`` :class:`SAMDPEnv`, with the project's PPO
    and the learned adversary's settings (the same fields ``train_adversary`` maps onto
    :class:`~samdp.deep.engine.config.PPOConfig`); returns the final director (an Agent)."""
    from samdp.deep.attacks.optimal import adversary_ppo_config
    from samdp.deep.engine.ppo import PPOTrainer

    cfg = adversary_ppo_config(settings, env_id="SamdpBridgeDirector", lstm=False, seed=seed,
                               lrs=lrs, hidden=hidden)
    trainer = PPOTrainer(cfg, env_fn=env_fn)
    try:
        while not trainer.done:
            trainer.iterate()
        return trainer.agent()
    finally:
        trainer.close()


def damage_ratio(natural: float, exact: float, learned: float) -> float:
    """``(natural - learned) / (natural - exact)``: 1 = the learned attack is optimal, 0 = no harm.

    Where no adversary can harm (``natural == exact`` within 1e-9 relative): 1.0 if the learned
    adversary's value equals the optimum there too, else ``-inf`` (it helped the agent). Where
    even the optimal adversary helps (``natural < exact``: possible when s is not in B(s), so
    "no attack" is not an adversary's choice) the ratio is undefined: ``nan`` (compare
    ``learned - exact`` instead).
    """
    tol = _TOL * max(1.0, abs(natural))
    if natural - exact < -tol:
        return float("nan")
    if natural - exact <= tol:
        return 1.0 if learned - exact <= tol else float("-inf")
    return float((natural - learned) / (natural - exact))


def learned_vs_exact(samdp: SAMDP, policy: np.ndarray, attack: str = "optimal",
                     steps: int = 200_000, seed: int = 0, *, settings: Any = None,
                     features: np.ndarray | None = None, eps: float | None = None,
                     initial_belief: np.ndarray | None = None, feature_dim: int = 4,
                     feature_seed: int = 0) -> dict[str, Any]:
    """Train a learned attack against a tabular ``policy`` and compare it with the exact optimum.

    Parameters
    ----------
    samdp : SAMDP
    policy : ndarray (S,) int or (S, A) row-stochastic
        The victim.
    attack : {"optimal", "paad"}
        "optimal": :func:`samdp.deep.attacks.optimal.train_adversary` (``mode="state"``) on the
        :func:`tabular_victim` glue; "paad": a director (:func:`train_director`) with the exact
        tabular actor (:func:`tabular_paad_actor`).
    steps : int
        Adversary environment steps (overrides ``settings.steps``).
    seed : int
        Training seed.
    settings : AdversarySettings, optional
        The learned adversary's settings (default: the paper's,
        :class:`~samdp.deep.attacks.optimal.AdversarySettings` with its defaults); snapshot
        selection (``select_every``) is not used: the final adversary is read off.
    features, eps, initial_belief, feature_dim, feature_seed
        Of the :class:`SAMDPEnv` (module docstring).

    Returns
    -------
    dict
        ``natural_value``, ``exact_adversary_value`` (Lemma 1), ``learned_adversary_value`` (the
        read-off tabular adversary evaluated exactly), all ``initial_belief @ V``;
        ``damage_ratio`` (:func:`damage_ratio`); ``optimality_gap`` = learned - exact (>= 0);
        ``learned_adversary`` and ``exact_adversary`` ``(S,)``; ``attack``, ``steps`` (adversary
        steps trained), ``eps``, ``seconds``, ``adversary`` (the trained Agent).
    """
    from samdp.deep.attacks.optimal import AdversarySettings, adversary_lrs, train_adversary

    if attack not in ATTACKS:
        raise ValueError(f"attack must be one of {ATTACKS}, got {attack!r}")
    s = replace(settings or AdversarySettings(), steps=int(steps), select_every=0)
    env_kw = dict(features=features, eps=eps, initial_belief=initial_belief,
                  feature_dim=feature_dim, feature_seed=feature_seed)
    env_fn, victim = tabular_victim(samdp, policy, **env_kw)
    t0 = time.perf_counter()
    if attack == "optimal":
        env = env_fn()
        res = train_adversary(victim, env.eps, s, mode="state", env_id=env_fn, seed=seed)
        adversary = res.adversary
        nu = read_off_optimal(env, adversary)
    else:
        env = SAMDPEnv(samdp, victim=policy, perturber="direction", **env_kw)
        adversary = train_director(env_factory(samdp, "SamdpBridgeDirector", victim=policy,
                                               perturber="direction",
                                               **{**env_kw, "features": env.features,
                                                  "eps": env.eps}),
                                   s, adversary_lrs(victim, s), seed=seed,
                                   hidden=tuple(victim.arch["hidden"]))
        nu = read_off_paad(env, adversary)
    seconds = time.perf_counter() - t0
    b0 = env.initial_belief
    exact = samdp.optimal_adversary(policy)
    # without attack the agent sees the true state (s need not be in B(s))
    natural = float(b0 @ evaluate_policy(samdp.mdp, as_policy_matrix(policy, samdp.n_states,
                                                                     samdp.n_actions)))
    exact_v = float(b0 @ exact.agent_values)
    learned_v = float(b0 @ samdp.evaluate(policy, nu))
    return {"attack": attack, "natural_value": natural, "exact_adversary_value": exact_v,
            "learned_adversary_value": learned_v,
            "damage_ratio": damage_ratio(natural, exact_v, learned_v),
            "optimality_gap": learned_v - exact_v,
            "learned_adversary": nu, "exact_adversary": exact.adversary, "steps": int(s.steps),
            "eps": env.eps, "seconds": seconds, "adversary": adversary}
