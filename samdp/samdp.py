"""State-adversarial MDPs: an MDP plus a perturbation set B(s) of observable states per state."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from .dynamic_programming import evaluate_policy
from .mdp import TabularMDP
from .policy import as_policy_matrix

if TYPE_CHECKING:
    from .adversary import AdversaryResult
    from .pomdp.lemma2 import AgentPOMDP

__all__ = ["SAMDP"]


class SAMDP:
    """An SA-MDP ``(S, A, R, B, P, gamma)``.

    Parameters
    ----------
    mdp : TabularMDP
        The true environment.
    perturbation : ndarray (S, S) of bool, or sequence of S iterables of int
        ``allowed[s, s_hat]`` is True when the adversary may show ``s_hat`` at true state s
        (B(s)). s itself need not be in B(s). An empty B(s) is an error.

    Notes
    -----
    Under adversary nu, at true state s the agent observes ``s_hat ~ nu[s]`` and draws its action
    from ``policy[s_hat]``; transition and reward follow the true state s.
    """

    def __init__(self, mdp: TabularMDP, perturbation: np.ndarray | Sequence[Iterable[int]]) -> None:
        if not isinstance(mdp, TabularMDP):
            raise TypeError(f"mdp must be a TabularMDP, got {type(mdp).__name__}")
        S = mdp.n_states
        if isinstance(perturbation, np.ndarray) and perturbation.ndim == 2:
            if perturbation.shape != (S, S):
                raise ValueError(
                    f"perturbation matrix must have shape (S, S) = {(S, S)}; got {perturbation.shape}"
                )
            if perturbation.dtype != bool:
                vals = np.unique(perturbation)
                if not np.all(np.isin(vals, [0, 1])):
                    raise ValueError("perturbation matrix must be boolean (allowed[s, s_hat])")
            allowed = perturbation.astype(bool)
        else:
            sets = list(perturbation)
            if len(sets) != S:
                raise ValueError(f"perturbation needs one set per state: {S} expected, got {len(sets)}")
            allowed = np.zeros((S, S), dtype=bool)
            for s, members in enumerate(sets):
                idx = np.asarray(list(members))
                if idx.size == 0:
                    continue
                if idx.dtype.kind not in "iu":
                    raise ValueError(f"B({s}) must hold integer state ids; got {list(members)!r}")
                bad = idx[(idx < 0) | (idx >= S)]
                if bad.size:
                    raise ValueError(f"B({s}) holds state {int(bad[0])}, outside 0..{S - 1}")
                allowed[s, idx] = True
        empty = np.flatnonzero(~allowed.any(axis=1))
        if empty.size:
            raise ValueError(
                f"perturbation set B({int(empty[0])}) is empty: every state needs at least one "
                f"observable state (include s itself for 'no perturbation')"
            )
        allowed.setflags(write=False)
        self.mdp = mdp
        self.allowed = allowed

    @property
    def n_states(self) -> int:
        return self.mdp.n_states

    @property
    def n_actions(self) -> int:
        return self.mdp.n_actions

    def perturbation_set(self, s: int) -> np.ndarray:
        """B(s) as a sorted int array."""
        return np.flatnonzero(self.allowed[s])

    def _adversary_matrix(self, adversary: np.ndarray) -> np.ndarray:
        """Validate an adversary ((S,) int or (S, S) row-stochastic) and return it ``(S, S)``."""
        return as_policy_matrix(
            adversary,
            self.n_states,
            self.n_states,
            allowed=self.allowed,
            what="adversary",
            action_word="perturbed state",
        )

    def effective_policy(self, policy: np.ndarray, adversary: np.ndarray) -> np.ndarray:
        """The agent's action distribution at each TRUE state under attack, ``(S, A)``.

        ``pi_eff[s, a] = sum_{s_hat} nu[s, s_hat] pi[s_hat, a]``.
        """
        pi = as_policy_matrix(policy, self.n_states, self.n_actions)
        nu = self._adversary_matrix(adversary)
        return nu @ pi

    def evaluate(self, policy: np.ndarray, adversary: np.ndarray) -> np.ndarray:
        """The agent's exact values ``(S,)`` under a fixed adversary (indexed by true state).

        Parameters
        ----------
        policy : ndarray (S,) int or (S, A) row-stochastic
        adversary : ndarray (S,) int (``nu[s] = s_hat``) or (S, S) row-stochastic in B(s)
        """
        return evaluate_policy(self.mdp, self.effective_policy(policy, adversary))

    def adversary_mdp(self, policy: np.ndarray) -> TabularMDP:
        """Lemma 1: the adversary's MDP for a fixed agent policy (see :mod:`samdp.adversary`)."""
        from .adversary import adversary_mdp

        return adversary_mdp(self, policy)

    def optimal_adversary(self, policy: np.ndarray, **kwargs: Any) -> AdversaryResult:
        """The exact optimal (worst-case) deterministic adversary for ``policy``: Lemma 1's MDP
        solved by :func:`samdp.adversary.optimal_adversary`, whose arguments (``method``, the
        solver's own such as ``tol`` and ``max_iter``) and defaults ``kwargs`` are: one place
        for them."""
        from .adversary import optimal_adversary

        return optimal_adversary(self, policy, **kwargs)

    def agent_pomdp(self, adversary: np.ndarray, initial_belief: np.ndarray | None = None) -> AgentPOMDP:
        """Lemma 2: the agent's POMDP for a fixed adversary (see :mod:`samdp.pomdp.lemma2`)."""
        from .pomdp.lemma2 import agent_pomdp

        if initial_belief is None:
            return agent_pomdp(self, adversary)
        return agent_pomdp(self, adversary, initial_belief=initial_belief)

    def __repr__(self) -> str:
        sizes = self.allowed.sum(axis=1)
        return (
            f"SAMDP(S={self.n_states}, A={self.n_actions}, gamma={self.mdp.gamma}, "
            f"|B(s)| in [{sizes.min()}, {sizes.max()}])"
        )
