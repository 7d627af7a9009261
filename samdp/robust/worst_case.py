"""The exact worst case of a finite-state controller: the adversary's MDP over (memory, state).

Lemma 1 turns the adversary's problem against a *memoryless* agent into an MDP over true states.
Against a history-dependent agent, a finite-state controller (FSC) with nodes n, actions
``psi(a | n)`` and node updates ``eta(n' | n, o)``, the adversary's problem is again an MDP once
its state holds what the agent remembers. We give the adversary the agent's current node:

- adversary state ``(m, s)``: m = the node the agent acted from at the previous step (or
  ``START`` before the first step), s = the true state;
- adversary action: the shown state ``s_hat in B(s)``;
- the agent moves to node ``n ~ eta(. | m, o(s_hat))`` (at ``START``: the controller's start rule,
  ``start_from_observation[o(s_hat)]`` under Lemma 2 timing), acts ``a ~ psi(. | n)``, gets
  ``R(s, a)``; the next adversary state is ``(n, s')`` with ``s' ~ P(. | s, a)``;
- the adversary's reward is minus the agent's (as in Lemma 1).

Why this adversary: it is the strongest one. An adversary that sees less (the paper's adversary,
a function of the true state, or one that sees the whole true-state history) is a
history-dependent policy of this MDP, and none of those beats the MDP's optimal Markov policy
(Puterman 1994, Section 6.2). For a controller with deterministic node updates (its actions may
be random) the two coincide: an adversary that sees the true-state history can replay the
controller and knows its node anyway. With random node updates, seeing the node is extra power:
the worst-case value is then a lower bound on the agent's value against any adversary that sees
only the true states. (The previous action adds nothing: the future depends on the past only
through ``(m, s)``.) This MDP has ``(N + 1) * S`` states and is solved exactly by policy
iteration.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from samdp.dynamic_programming import MDPSolveResult, policy_iteration
from samdp.mdp import TabularMDP
from samdp.pomdp.fsc import FiniteStateController
from samdp.pomdp.lemma2 import validate_initial_belief
from samdp.samdp import SAMDP

from .controllers import controller_tables

__all__ = ["FSCWorstCase", "fsc_worst_case"]


@dataclass(frozen=True, repr=False)
class FSCWorstCase:
    """The exact worst case of a controller against the node-aware adversary (module doc).

    Attributes
    ----------
    value : float
        The agent's worst-case value at the initial belief, ``initial_belief @ values``.
    values : ndarray (S,)
        Worst-case value per initial true state.
    memory_values : ndarray (N + 1, S)
        The agent's value at adversary state (m, s); row N is ``START``.
    adversary : ndarray (N + 1, S) int
        The optimal shown state at (m, s) (row N: before the first step), always in B(s).
    mdp : TabularMDP
        The adversary's MDP: state ``m * S + s``, action = shown state (masked outside B(s)).
    solver : MDPSolveResult
        Policy iteration's result on ``mdp``.
    """

    value: float
    values: np.ndarray
    memory_values: np.ndarray
    adversary: np.ndarray
    mdp: TabularMDP
    solver: MDPSolveResult

    def __repr__(self) -> str:
        return (
            f"FSCWorstCase(value={self.value:.6g}, nodes={self.memory_values.shape[0] - 1}, "
            f"states={self.values.size}, adversary MDP with {self.mdp.n_states} states, "
            f"max|V - V*| <= {self.solver.error_bound:.3g}, {self.solver.elapsed:.3g} s)"
        )


def _joint_adversary_mdp(samdp: SAMDP, psi: np.ndarray, eta: np.ndarray) -> TabularMDP:
    mdp = samdp.mdp
    S = mdp.n_states
    N = psi.shape[0]
    M = N + 1
    P = mdp.transitions_dense()  # (S, A, S): small problems only
    Pn = np.einsum("na,sat->nst", psi, P)  # (N, S, S)
    Rn = psi @ mdp.expected_rewards.T  # (N, S)
    ps, ph = np.nonzero(samdp.allowed)  # allowed (s, s_hat) pairs, (K,)
    D = eta[:, ph, :]  # (M, K, N)
    if np.isnan(D).any():
        k = int(np.argwhere(np.isnan(D))[0, 1])
        raise ValueError(
            f"the adversary may show state {int(ph[k])} at state {int(ps[k])}, which the controller "
            'has no observation for; pass unseen="stay" to let such observations leave the node '
            "unchanged, or give the controller every observable state"
        )
    rows_all, cols_all, vals_all = [], [], []
    R_adv = np.zeros((M * S, S))
    for m in range(M):
        block = np.einsum("kn,nkt->knt", D[m], Pn[:, ps, :])  # (K, N, S): P((n, s') | m, s, s_hat)
        k_idx, n_idx, t_idx = np.nonzero(block)
        rows_all.append((m * S + ps[k_idx]) * S + ph[k_idx])
        cols_all.append(n_idx * S + t_idx)
        vals_all.append(block[k_idx, n_idx, t_idx])
        R_adv[m * S + ps, ph] = -(D[m] * Rn[:, ps].T).sum(axis=1)
    T = sp.csr_matrix(
        (np.concatenate(vals_all), (np.concatenate(rows_all), np.concatenate(cols_all))),
        shape=(M * S * S, M * S),
    )
    mask = np.tile(samdp.allowed, (M, 1))
    return TabularMDP(T, R_adv, mdp.gamma, action_mask=mask)


def fsc_worst_case(
    samdp: SAMDP,
    fsc: FiniteStateController,
    observation_states: np.ndarray | None = None,
    initial_belief: np.ndarray | None = None,
    unseen: str = "error",
) -> FSCWorstCase:
    """Exact worst-case value of a finite-state controller on an SA-MDP (module doc).

    Parameters
    ----------
    samdp : SAMDP
    fsc : FiniteStateController
        Deterministic or stochastic. With ``start_from_observation`` its start node is chosen by
        the first (perturbed) observation, as in Lemma 2; otherwise it acts first from
        ``fsc.start`` and the first observation is not seen (standard POMDP timing).
    observation_states : ndarray (O,) int, optional
        Observation id of the controller -> the state it shows (``AgentPOMDP.observation_states``).
        Default: the identity (needs O = S).
    initial_belief : ndarray (S,), optional
        Distribution of the initial true state (default uniform).
    unseen : {"error", "stay"}
        What a shown state that the controller has no observation for does: raise a ValueError
        (default), or leave the node unchanged (before the first step: ``fsc.start``).

    Returns
    -------
    FSCWorstCase

    Notes
    -----
    Cost: an MDP with ``(N + 1) S`` states and ``(N + 1) sum_s |B(s)|`` state-action pairs,
    built densely per memory (``(N, S, S)`` intermediate), solved by policy iteration.
    """
    S = samdp.n_states
    psi, eta, _ = controller_tables(fsc, S, samdp.n_actions, observation_states, unseen)
    b0 = validate_initial_belief(initial_belief, S)
    joint = _joint_adversary_mdp(samdp, psi, eta)
    res = policy_iteration(joint)
    N = fsc.n_nodes
    mv = -res.values.reshape(N + 1, S)
    values = mv[N].copy()
    return FSCWorstCase(
        value=float(b0 @ values),
        values=values,
        memory_values=mv,
        adversary=res.policy.reshape(N + 1, S).copy(),
        mdp=joint,
        solver=res,
    )
