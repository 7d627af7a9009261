"""Finite MDPs with one axis rule: state, then action, then outcome.

``transitions[s, a, s']`` is P(s' | s, a), stored either dense ``(S, A, S)`` or as a
``scipy.sparse`` matrix ``(S*A, S)`` whose row ``s*A + a`` is the distribution over s'.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.sparse as sp

ROW_SUM_TOL = 1e-8

__all__ = ["TabularMDP", "TabularTransitions", "ROW_SUM_TOL", "expected_rewards"]


class TabularTransitions:
    """The two views of ``transitions`` stored as the module docstring says (dense ``(S, A, S)``
    or sparse ``(S*A, S)``), for a model with ``transitions``, ``n_states`` and ``n_actions``:
    :class:`TabularMDP` and :class:`samdp.pomdp.TabularPOMDP` store their transitions alike."""

    transitions: np.ndarray | sp.csr_matrix
    n_states: int
    n_actions: int

    @property
    def transition_matrix(self) -> sp.csr_matrix:
        """Transitions as CSR ``(S*A, S)``, row ``s*A + a`` (cached)."""
        if not hasattr(self, "_csr"):
            P = self.transitions
            self._csr = P if sp.issparse(P) else sp.csr_matrix(
                P.reshape(self.n_states * self.n_actions, self.n_states))
        return self._csr

    def transitions_dense(self) -> np.ndarray:
        """Transitions as a dense ``(S, A, S)`` array (a new array when stored sparse); only for
        small problems."""
        if sp.issparse(self.transitions):
            return self.transitions.toarray().reshape(self.n_states, self.n_actions, self.n_states)
        return self.transitions


def expected_rewards(P, R: np.ndarray, n_states: int, n_actions: int) -> np.ndarray:
    """``R[s, a]`` from rewards given as ``(S, A)`` or per transition ``(S, A, S)``.

    ``P`` is the transition model, dense ``(S, A, S)`` or sparse ``(S*A, S)``; a per-transition
    reward is reduced to ``sum_s' P(s'|s,a) R[s, a, s']``. Raises ``ValueError`` on other shapes.
    """
    S, A = n_states, n_actions
    if R.shape == (S, A):
        return R
    if R.shape == (S, A, S):
        if sp.issparse(P):
            coo = P.tocoo()
            contrib = coo.data * R.reshape(S * A, S)[coo.row, coo.col]
            return np.bincount(coo.row, weights=contrib, minlength=S * A).reshape(S, A)
        return np.einsum("ijk,ijk->ij", P, R)
    raise ValueError(
        f"rewards must have shape (S, A) = {(S, A)} or (S, A, S) = {(S, A, S)}; got {R.shape}"
    )


def _name_list(names: Sequence[str] | None, n: int, what: str) -> tuple[str, ...] | None:
    if names is None:
        return None
    names = tuple(str(x) for x in names)
    if len(names) != n:
        raise ValueError(f"{what}: expected {n} names, got {len(names)}")
    if len(set(names)) != n:
        raise ValueError(f"{what}: names must be unique")
    return names


class TabularMDP(TabularTransitions):
    """A finite discounted MDP.

    Parameters
    ----------
    transitions : ndarray (S, A, S) or scipy.sparse (S*A, S)
        ``transitions[s, a, s']`` = P(s' | s, a); sparse row ``s*A + a``.
    rewards : ndarray (S, A) or (S, A, S)
        Reward for taking a in s (and landing in s'). Only the expectation
        ``R[s, a] = sum_s' P(s'|s,a) R[s, a, s']`` matters for values; it is ``expected_rewards``.
    gamma : float
        Discount factor, ``0 <= gamma < 1``.
    action_mask : ndarray (S, A) of bool, optional
        ``action_mask[s, a]`` is False when a may not be chosen in s. Masked actions are never
        selected by any solver; their transition rows may be all zero. Every state needs at least
        one allowed action. Default: all allowed.
    state_names, action_names : sequence of str, optional
        Labels only.

    Raises
    ------
    ValueError
        Naming the offending state/action: a row that does not sum to 1 within 1e-8, a negative
        probability, a shape mismatch, non-finite numbers, or gamma outside [0, 1).
    """

    def __init__(
        self,
        transitions: np.ndarray | sp.spmatrix | sp.sparray,
        rewards: np.ndarray,
        gamma: float,
        *,
        action_mask: np.ndarray | None = None,
        state_names: Sequence[str] | None = None,
        action_names: Sequence[str] | None = None,
    ) -> None:
        gamma = float(gamma)
        if not (0.0 <= gamma < 1.0) or not np.isfinite(gamma):
            raise ValueError(
                f"gamma must satisfy 0 <= gamma < 1 for an infinite-horizon MDP, got {gamma}"
            )
        self.gamma = gamma

        if sp.issparse(transitions):
            P = sp.csr_matrix(transitions, dtype=np.float64)
            P.sum_duplicates()
            n_rows, S = P.shape
            if S == 0 or n_rows % S != 0:
                raise ValueError(
                    f"sparse transitions must have shape (S*A, S); got {P.shape}, "
                    f"which is not a multiple of S={S} rows"
                )
            A = n_rows // S
            self.is_sparse = True
        else:
            P = np.asarray(transitions, dtype=np.float64)
            if P.ndim != 3 or P.shape[0] != P.shape[2]:
                raise ValueError(
                    f"dense transitions must have shape (S, A, S) with P[s, a, s'] = P(s'|s,a); "
                    f"got shape {P.shape}"
                )
            S, A = P.shape[0], P.shape[1]
            self.is_sparse = False
        if S == 0 or A == 0:
            raise ValueError(f"an MDP needs at least one state and one action; got S={S}, A={A}")
        self.n_states, self.n_actions = S, A

        if action_mask is None:
            mask = np.ones((S, A), dtype=bool)
        else:
            mask = np.asarray(action_mask, dtype=bool)
            if mask.shape != (S, A):
                raise ValueError(f"action_mask must have shape (S, A) = {(S, A)}; got {mask.shape}")
            empty = np.flatnonzero(~mask.any(axis=1))
            if empty.size:
                raise ValueError(f"state {int(empty[0])} has no allowed action in action_mask")
        self.action_mask = mask
        mask.setflags(write=False)

        self._validate_transitions(P, mask)
        self.transitions = P
        self.rewards, self.expected_rewards = self._validate_rewards(rewards, P, S, A)
        self.state_names = _name_list(state_names, S, "state_names")
        self.action_names = _name_list(action_names, A, "action_names")

    # ------------------------------------------------------------------ validation
    def _where(self, row: int) -> str:
        s, a = divmod(int(row), self.n_actions)
        return f"state {s}, action {a}"

    def _validate_transitions(self, P, mask: np.ndarray) -> None:
        if self.is_sparse:
            data = P.data
            if not np.all(np.isfinite(data)):
                bad = np.flatnonzero(~np.isfinite(data))[0]
                row = np.searchsorted(P.indptr, bad, side="right") - 1
                raise ValueError(f"non-finite transition probability at {self._where(row)}")
            if np.any(data < 0):
                bad = np.flatnonzero(data < 0)[0]
                row = np.searchsorted(P.indptr, bad, side="right") - 1
                col = P.indices[bad]
                raise ValueError(
                    f"negative transition probability P(s'={col} | {self._where(row)}) = {data[bad]}"
                )
            sums = np.asarray(P.sum(axis=1)).ravel()
        else:
            if not np.all(np.isfinite(P)):
                s, a, _ = np.argwhere(~np.isfinite(P))[0]
                raise ValueError(f"non-finite transition probability at state {s}, action {a}")
            if np.any(P < 0):
                s, a, s2 = np.argwhere(P < 0)[0]
                raise ValueError(
                    f"negative transition probability P(s'={s2} | state {s}, action {a}) "
                    f"= {P[s, a, s2]}"
                )
            sums = P.sum(axis=2).ravel()
        flat_mask = mask.ravel()
        bad_rows = np.flatnonzero(
            (flat_mask & (np.abs(sums - 1.0) > ROW_SUM_TOL))
            | (~flat_mask & (np.abs(sums - 1.0) > ROW_SUM_TOL) & (np.abs(sums) > ROW_SUM_TOL))
        )
        if bad_rows.size:
            r = bad_rows[0]
            raise ValueError(
                f"transition row for {self._where(r)} sums to {sums[r]:.12g}, not 1 "
                f"(tolerance {ROW_SUM_TOL}); {bad_rows.size} row(s) in all are wrong"
            )

    def _validate_rewards(self, rewards, P, S: int, A: int) -> tuple[np.ndarray, np.ndarray]:
        R = np.asarray(rewards, dtype=np.float64)
        expected = expected_rewards(P, R, S, A)
        if not np.all(np.isfinite(R)):
            idx = tuple(int(i) for i in np.argwhere(~np.isfinite(R))[0])
            raise ValueError(f"non-finite reward at index {idx} (state, action[, next state])")
        expected = np.where(self.action_mask, expected, 0.0)
        expected.setflags(write=False)
        return R, expected

    # ------------------------------------------------------------------ accessors
    # transition_matrix, transitions_dense: TabularTransitions
    def q_from_values(self, values: np.ndarray) -> np.ndarray:
        """One Bellman backup: ``Q[s, a] = R[s, a] + gamma * sum_s' P(s'|s,a) V[s']`` ``(S, A)``.

        Masked actions get ``-inf``.
        """
        v = np.asarray(values, dtype=np.float64)
        q = self.expected_rewards + self.gamma * (self.transition_matrix @ v).reshape(
            self.n_states, self.n_actions
        )
        return np.where(self.action_mask, q, -np.inf)

    def __repr__(self) -> str:
        kind = "sparse" if self.is_sparse else "dense"
        return (
            f"TabularMDP(S={self.n_states}, A={self.n_actions}, gamma={self.gamma}, {kind})"
        )
