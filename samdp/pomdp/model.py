"""Finite POMDPs with the package's one axis rule: state, then action, then outcome.

``transitions[s, a, s']`` = P(s' | s, a) (dense ``(S, A, S)`` or ``scipy.sparse`` ``(S*A, S)``
with row ``s*A + a``, exactly as :class:`samdp.mdp.TabularMDP`), ``observations[s', a, o]`` =
P(o | s', a) -- the observation is emitted by the state *reached* by action a (dense
``(S, A, O)`` or sparse ``(S*A, O)`` with row ``s'*A + a``) -- and ``rewards[s, a]`` (or
``rewards[s, a, s']``, reduced at construction to the expectation over s').

This module is the problem only; solvers live elsewhere (``samdp.pomdp.solvers`` etc.) and read the
model through the per-action accessors :meth:`TabularPOMDP.T`, :meth:`TabularPOMDP.Z` and
:attr:`TabularPOMDP.R`, which are built once, at construction.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from samdp.mdp import ROW_SUM_TOL, TabularTransitions, expected_rewards

__all__ = ["TabularPOMDP", "PomdpNames", "ROW_SUM_TOL"]


@dataclass(frozen=True)
class PomdpNames:
    """Optional labels of a POMDP's states, actions and observations (``None`` = unnamed)."""

    states: tuple[str, ...] | None
    actions: tuple[str, ...] | None
    observations: tuple[str, ...] | None


def _name_tuple(names: Sequence[str] | None, n: int, what: str) -> tuple[str, ...] | None:
    if names is None:
        return None
    if isinstance(names, str):
        raise ValueError(f"{what} must be a sequence of {n} strings, not one string {names!r}")
    out = tuple(str(x) for x in names)
    if len(out) != n:
        raise ValueError(f"{what}: expected {n} names, got {len(out)}")
    if len(set(out)) != n:
        dup = next(x for x in out if out.count(x) > 1)
        raise ValueError(f"{what}: names must be unique; {dup!r} appears more than once")
    return out


def _close(x: np.ndarray, y: np.ndarray, atol: float) -> bool:
    return bool(np.allclose(x, y, rtol=0.0, atol=atol))


def _label(names: tuple[str, ...] | None, i: int) -> str:
    return f"{i} ({names[i]!r})" if names is not None else f"{i}"


class TabularPOMDP(TabularTransitions):
    """A finite POMDP ``(S, A, O, T, Z, R, gamma, b0)``.

    Parameters
    ----------
    transitions : ndarray (S, A, S) or scipy.sparse (S*A, S)
        ``transitions[s, a, s']`` = P(s' | s, a); sparse row ``s*A + a``.
    observations : ndarray (S, A, O) or scipy.sparse (S*A, O)
        ``observations[s', a, o]`` = P(o | s', a): the probability of observing o after action a
        led to s'. Sparse row ``s'*A + a``. A broadcast view with stride 0 along the action axis
        (``np.broadcast_to(Z[:, None, :], (S, A, O))``) is stored once, not A times.
    rewards : ndarray (S, A) or (S, A, S)
        Immediate reward for a in s (and landing in s'). Only ``R[s, a]`` is kept (the expectation
        over s' under ``transitions``); rewards that depend on the observation must be reduced by
        the caller (:func:`samdp.pomdp.read_pomdp` does so for ``.pomdp`` files).
    gamma : float
        Discount factor in ``[0, 1]``. ``gamma = 1`` is legal here (finite-horizon problems);
        infinite-horizon solvers refuse it.
    initial_belief : ndarray (S,)
        Distribution of the initial state.
    state_names, action_names, observation_names : sequence of str, optional
        Unique labels only; indices are what every function uses.

    Attributes
    ----------
    n_states, n_actions, n_observations : int
    gamma : float
    transitions : ndarray (S, A, S) or scipy.sparse.csr_matrix (S*A, S)
        As given (copied, float64, read-only when dense).
    observations : ndarray (S, A, O) or scipy.sparse.csr_matrix (S*A, O)
        As given (copied, float64).
    rewards : ndarray (S, A)
        Expected immediate reward (same array as :attr:`R`).
    initial_belief : ndarray (S,)
    is_sparse : bool
        True when ``transitions`` was given sparse.
    state_names, action_names, observation_names : tuple of str or None
    names : PomdpNames
        The three name tuples together.

    Raises
    ------
    ValueError
        Naming what is wrong and where: a shape mismatch, a non-finite number, a negative
        probability, a transition row ``(s, a)`` or an observation row ``(s', a)`` not summing to 1
        within 1e-8, an initial belief not summing to 1, gamma outside ``[0, 1]``, or bad names.

    Notes
    -----
    Accessors for solvers (all cached at construction, read-only):
    ``T(a)`` -> CSR ``(S, S)``, ``Z(a)`` -> ndarray ``(S, O)`` indexed ``[s', o]``,
    ``R`` -> ndarray ``(S, A)``; ``transitions_dense()`` -> ``(S, A, S)`` for small problems.
    """

    def __init__(
        self,
        transitions: np.ndarray | sp.spmatrix | sp.sparray,
        observations: np.ndarray | sp.spmatrix | sp.sparray,
        rewards: np.ndarray,
        gamma: float,
        initial_belief: np.ndarray,
        state_names: Sequence[str] | None = None,
        action_names: Sequence[str] | None = None,
        observation_names: Sequence[str] | None = None,
    ) -> None:
        gamma = float(gamma)
        if not np.isfinite(gamma) or not (0.0 <= gamma <= 1.0):
            raise ValueError(f"gamma must satisfy 0 <= gamma <= 1, got {gamma}")
        self.gamma = gamma

        R_in = np.asarray(rewards, dtype=np.float64)
        if R_in.ndim not in (2, 3):
            raise ValueError(
                f"rewards must have shape (S, A) or (S, A, S); got {R_in.shape}"
            )

        # ---------------------------------------------------------------- transitions
        if sp.issparse(transitions):
            P = sp.csr_matrix(transitions, dtype=np.float64, copy=True)
            P.sum_duplicates()
            P.eliminate_zeros()
            P.sort_indices()
            n_rows, S = P.shape
            A = R_in.shape[1]
            if S == 0 or A == 0 or n_rows != S * A:
                raise ValueError(
                    f"sparse transitions must have shape (S*A, S) with row s*A + a; got {P.shape}, "
                    f"while rewards {R_in.shape} say A = {A}"
                )
            self.is_sparse = True
        else:
            P = np.array(transitions, dtype=np.float64, copy=True)
            if P.ndim != 3 or P.shape[0] != P.shape[2]:
                raise ValueError(
                    "dense transitions must have shape (S, A, S) with transitions[s, a, s'] = "
                    f"P(s' | s, a); got shape {P.shape}"
                )
            S, A = P.shape[0], P.shape[1]
            if S == 0 or A == 0:
                raise ValueError(
                    f"a POMDP needs at least one state and one action; got S={S}, A={A}"
                )
            self.is_sparse = False
        self.n_states, self.n_actions = int(S), int(A)

        self.state_names = _name_tuple(state_names, S, "state_names")
        self.action_names = _name_tuple(action_names, A, "action_names")

        self._check_rows(P, "transition", "P(s' | s, a)", "s")
        if not self.is_sparse:
            P.setflags(write=False)
        self.transitions = P

        # ---------------------------------------------------------------- observations
        if sp.issparse(observations):
            Zs = sp.csr_matrix(observations, dtype=np.float64, copy=True)
            Zs.sum_duplicates()
            Zs.eliminate_zeros()
            Zs.sort_indices()
            if Zs.shape[0] != S * A or Zs.shape[1] == 0:
                raise ValueError(
                    f"sparse observations must have shape (S*A, O) = ({S * A}, O) with row "
                    f"s'*A + a; got {Zs.shape}"
                )
            O = Zs.shape[1]
            Zobj = Zs
        else:
            Zin = np.asarray(observations)
            shared = Zin.ndim == 3 and Zin.shape[1] > 1 and Zin.strides[1] == 0
            if shared:
                # a broadcast view, the same matrix for every action (e.g. Lemma 2): store it once
                Zd = np.broadcast_to(
                    np.array(Zin[:, 0, :], dtype=np.float64, copy=True)[:, None, :], Zin.shape
                )
            else:
                Zd = np.array(Zin, dtype=np.float64, copy=True)
            if Zd.ndim != 3 or Zd.shape[:2] != (S, A) or Zd.shape[2] == 0:
                raise ValueError(
                    "dense observations must have shape (S, A, O) = "
                    f"({S}, {A}, O) with observations[s', a, o] = P(o | s', a); got {Zd.shape}"
                )
            O = Zd.shape[2]
            Zobj = Zd
        self.n_observations = int(O)
        self.observation_names = _name_tuple(observation_names, O, "observation_names")
        self._check_rows(Zobj, "observation", "P(o | s', a)", "s'")
        if isinstance(Zobj, np.ndarray) and Zobj.flags.writeable:
            Zobj.setflags(write=False)
        self.observations = Zobj

        # ---------------------------------------------------------------- rewards
        if not np.all(np.isfinite(R_in)):
            idx = tuple(int(i) for i in np.argwhere(~np.isfinite(R_in))[0])
            raise ValueError(f"non-finite reward at index {idx} (state, action[, next state])")
        R = np.array(expected_rewards(P, R_in, S, A), dtype=np.float64)
        R.setflags(write=False)
        self.rewards = R

        # ---------------------------------------------------------------- initial belief
        b0 = np.array(initial_belief, dtype=np.float64, copy=True)
        if b0.shape != (S,):
            raise ValueError(f"initial_belief must have shape (S,) = ({S},); got {b0.shape}")
        if not np.all(np.isfinite(b0)):
            raise ValueError("initial_belief holds a non-finite number")
        if np.any(b0 < 0):
            s = int(np.flatnonzero(b0 < 0)[0])
            raise ValueError(
                f"initial_belief is negative at state {_label(self.state_names, s)}: {b0[s]}"
            )
        if abs(b0.sum() - 1.0) > ROW_SUM_TOL:
            raise ValueError(
                f"initial_belief sums to {b0.sum():.12g}, not 1 (tolerance {ROW_SUM_TOL})"
            )
        b0.setflags(write=False)
        self.initial_belief = b0

        # ---------------------------------------------------------------- per-action caches
        if self.is_sparse:
            T_list = [sp.csr_matrix(P[a::A]) for a in range(A)]
        else:
            T_list = [sp.csr_matrix(P[:, a, :]) for a in range(A)]
        if sp.issparse(Zobj):
            Z_list = [np.asarray(Zobj[a::A].toarray()) for a in range(A)]
        elif Zobj.strides[1] == 0 and A > 1:
            Z_list = [np.ascontiguousarray(Zobj[:, 0, :])] * A  # one shared matrix
        else:
            Z_list = [np.ascontiguousarray(Zobj[:, a, :]) for a in range(A)]
        for Za in Z_list:
            Za.setflags(write=False)
        self._T = tuple(T_list)
        self._Z = tuple(Z_list)

    # ------------------------------------------------------------------ validation
    def _check_rows(self, M, kind: str, meaning: str, first: str) -> None:
        """Finite, nonnegative rows ``(x, a)`` summing to 1; M dense (S, A, n) or CSR (S*A, n)."""
        A = self.n_actions
        sn, an = self.state_names, self.action_names
        if sp.issparse(M):
            data = M.data
            if not np.all(np.isfinite(data)) or np.any(data < 0):
                k = int(np.flatnonzero(~np.isfinite(data) | (data < 0))[0])
                row = int(np.searchsorted(M.indptr, k, side="right") - 1)
                x, a, col = row // A, row % A, int(M.indices[k])
                raise ValueError(
                    f"{kind} probability {meaning} at {first}={_label(sn, x)}, "
                    f"a={_label(an, a)}, entry {col} is {data[k]} (must be finite and >= 0)"
                )
            sums = np.asarray(M.sum(axis=1)).ravel()
        else:
            bad = ~np.isfinite(M) | (M < 0)
            if np.any(bad):
                x, a, col = (int(i) for i in np.argwhere(bad)[0])
                raise ValueError(
                    f"{kind} probability {meaning} at {first}={_label(sn, x)}, "
                    f"a={_label(an, a)}, entry {col} is {M[x, a, col]} (must be finite and >= 0)"
                )
            sums = M.sum(axis=2).ravel()
        wrong = np.flatnonzero(np.abs(sums - 1.0) > ROW_SUM_TOL)
        if wrong.size:
            row = int(wrong[0])
            x, a = row // A, row % A
            raise ValueError(
                f"{kind} row {meaning} for {first}={_label(sn, x)}, a={_label(an, a)} sums to "
                f"{sums[row]:.12g}, not 1 (tolerance {ROW_SUM_TOL}); {wrong.size} row(s) in all "
                "are wrong"
            )

    # ------------------------------------------------------------------ accessors
    def T(self, a: int) -> sp.csr_matrix:
        """Transition matrix of action ``a``: CSR ``(S, S)``, entry ``[s, s']`` = P(s' | s, a)."""
        return self._T[a]

    def Z(self, a: int) -> np.ndarray:
        """Observation matrix of action ``a``: ndarray ``(S, O)``, ``[s', o]`` = P(o | s', a)."""
        return self._Z[a]

    @property
    def R(self) -> np.ndarray:
        """Expected immediate reward ``R[s, a]``, ndarray ``(S, A)`` (read-only)."""
        return self.rewards

    @property
    def names(self) -> PomdpNames:
        """State, action and observation labels (each a tuple of str or None)."""
        return PomdpNames(self.state_names, self.action_names, self.observation_names)

    # transition_matrix, transitions_dense: samdp.mdp.TabularTransitions

    def observations_dense(self) -> np.ndarray:
        """Observations as a dense ``(S, A, O)`` array, entry ``[s', a, o]`` = P(o | s', a)."""
        if sp.issparse(self.observations):
            return self.observations.toarray().reshape(
                self.n_states, self.n_actions, self.n_observations
            )
        return self.observations

    # ------------------------------------------------------------------ beliefs
    def observation_probabilities(self, belief: np.ndarray, action: int) -> np.ndarray:
        """P(o | b, a) for every o: ``(O,)``, ``= (b @ T(a)) @ Z(a)``."""
        b = np.asarray(belief, dtype=np.float64)
        return (self._T[action].T @ b) @ self._Z[action]

    def update_belief(self, belief: np.ndarray, action: int, observation: int) -> np.ndarray:
        """Bayes filter: ``b'(s') ∝ Z[s', a, o] * sum_s b(s) T[s, a, s']``, ``(S,)``.

        Raises
        ------
        ValueError
            If the observation has probability 0 under ``belief`` and ``action``.
        """
        b = np.asarray(belief, dtype=np.float64)
        pred = self._T[action].T @ b
        post = pred * self._Z[action][:, observation]
        total = post.sum()
        if total <= 0.0:
            raise ValueError(
                f"observation {observation} has probability 0 after action {action} "
                "from this belief"
            )
        return post / total

    # ------------------------------------------------------------------ comparison / display
    def allclose(self, other: TabularPOMDP, atol: float = 1e-12) -> bool:
        """Same sizes, names, gamma and arrays within ``atol`` (compared dense: small problems)."""
        if (self.n_states, self.n_actions, self.n_observations) != (
            other.n_states,
            other.n_actions,
            other.n_observations,
        ):
            return False
        return (
            self.names == other.names
            and abs(self.gamma - other.gamma) <= atol
            and _close(self.transitions_dense(), other.transitions_dense(), atol)
            and _close(self.observations_dense(), other.observations_dense(), atol)
            and _close(self.R, other.R, atol)
            and _close(self.initial_belief, other.initial_belief, atol)
        )

    def __repr__(self) -> str:
        kind = "sparse" if self.is_sparse else "dense"
        return (
            f"TabularPOMDP(S={self.n_states}, A={self.n_actions}, O={self.n_observations}, "
            f"gamma={self.gamma}, {kind})"
        )
