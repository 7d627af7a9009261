"""Lemma 1 (Zhang et al. 2020; ATLA paper, Lemma 1): for a fixed agent policy, the adversary's
problem is an MDP whose actions are the perturbed states s_hat in B(s).

``P_hat(s' | s, s_hat) = sum_a pi(a | s_hat) P(s' | s, a)`` and the adversary's reward is minus the
agent's. The paper writes the reward per transition,
``R_hat(s, s_hat, s') = -sum_a pi(a|s_hat) P(s'|s,a) R(s,a,s') / P_hat(s'|s,s_hat)``; its
expectation over s' is ``-sum_a pi(a|s_hat) R(s, a)``, which is what we store (values depend only
on the expectation). Instead of the paper's large negative reward C outside B(s), perturbations
outside B(s) are masked (``action_mask``): no solver can choose them.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .checks import did_you_mean
from .dynamic_programming import MDPSolveResult, policy_iteration, value_iteration
from .mdp import TabularMDP
from .policy import as_policy_matrix
from .samdp import SAMDP

__all__ = ["AdversaryResult", "adversary_mdp", "optimal_adversary"]


@dataclass(frozen=True, repr=False)
class AdversaryResult:
    """The optimal adversary for a fixed agent policy.

    Attributes
    ----------
    adversary : ndarray (S,) int
        ``adversary[s]`` = the perturbed state shown at true state s (always in B(s)).
    agent_values : ndarray (S,)
        The agent's exact values under this adversary (= minus ``adversary_values``).
    adversary_values : ndarray (S,)
        The adversary's optimal values in the Lemma-1 MDP.
    mdp : TabularMDP
        The Lemma-1 MDP (actions = states, masked outside B(s)).
    solver : MDPSolveResult
    """

    adversary: np.ndarray
    agent_values: np.ndarray
    adversary_values: np.ndarray
    mdp: TabularMDP
    solver: MDPSolveResult

    def __repr__(self) -> str:
        v = self.agent_values
        moved = int(np.count_nonzero(self.adversary != np.arange(v.size)))
        return (
            f"AdversaryResult(S={v.size}, perturbs {moved} states, agent values in "
            f"[{v.min():.6g}, {v.max():.6g}], {self.solver.status}, "
            f"max|V - V*| <= {self.solver.error_bound:.3g}, {self.solver.elapsed:.3g} s)"
        )


def adversary_mdp(samdp: SAMDP, policy: np.ndarray) -> TabularMDP:
    """Build Lemma 1's adversary MDP for ``policy`` ((S,) int or (S, A) row-stochastic).

    Returns a sparse ``TabularMDP`` with S states and S actions (action = shown state), row
    ``s*S + s_hat``; rows outside B(s) are empty and masked.
    """
    mdp = samdp.mdp
    S, A = mdp.n_states, mdp.n_actions
    pi = as_policy_matrix(policy, S, A)
    pairs_s, pairs_hat = np.nonzero(samdp.allowed)  # (K,) each, the allowed (s, s_hat)
    # W[(s, s_hat), (s, a)] = pi[s_hat, a]; then W @ P gives P_hat rows.
    rows = np.repeat(pairs_s * S + pairs_hat, A)
    cols = (pairs_s[:, None] * A + np.arange(A)[None, :]).ravel()
    vals = pi[pairs_hat].ravel()
    keep = vals > 0
    W = sp.csr_matrix((vals[keep], (rows[keep], cols[keep])), shape=(S * S, S * A))
    P_hat = (W @ mdp.transition_matrix).tocsr()
    R_hat = np.zeros((S, S))
    R_hat[pairs_s, pairs_hat] = -(pi[pairs_hat] * mdp.expected_rewards[pairs_s]).sum(axis=1)
    names = mdp.state_names
    return TabularMDP(
        P_hat,
        R_hat,
        mdp.gamma,
        action_mask=samdp.allowed,
        state_names=names,
        action_names=names,
    )


def optimal_adversary(
    samdp: SAMDP, policy: np.ndarray, method: str = "policy_iteration", **solver_kwargs
) -> AdversaryResult:
    """Solve Lemma 1's MDP exactly: the worst-case deterministic adversary for ``policy``.

    Parameters
    ----------
    method : {"policy_iteration", "value_iteration"}
    solver_kwargs
        Passed to the solver (e.g. ``tol`` for value iteration); one it does not take is
        refused (``ValueError``, naming the ones it takes).
    """
    solvers = {"policy_iteration": policy_iteration, "value_iteration": value_iteration}
    if method not in solvers:
        raise ValueError(f"method must be 'policy_iteration' or 'value_iteration'; got {method!r}")
    solver = solvers[method]
    takes = [n for n in inspect.signature(solver).parameters if n != "mdp"]
    for key in solver_kwargs:
        if key not in takes:
            raise ValueError(f"{method} takes no argument {key!r}{did_you_mean(key, takes)}; "
                             f"its arguments: {', '.join(takes)}")
    adv = adversary_mdp(samdp, policy)
    res = solver(adv, **solver_kwargs)
    nu = res.policy
    agent_values = samdp.evaluate(policy, nu)
    return AdversaryResult(nu, agent_values, res.values, adv, res)
