"""Lemma 2 of Zhang et al. (ICLR 2021, "Robust RL on state observations with learned optimal
adversary"): with the adversary fixed, the agent faces a POMDP whose observation is the perturbed
state ``s_hat ~ nu[s]``.

One builder makes this POMDP, for one adversary (:func:`agent_pomdp`) and for a per-episode
mixture of finite-state adversaries (:func:`mixture_agent_pomdp`, used by tabular ATLA in
:mod:`samdp.robust`). The result is an :class:`AgentPOMDP`; ``samdp.pomdp.solve`` and
:meth:`FiniteStateController.value <samdp.pomdp.fsc.FiniteStateController.value>` take it directly
and work in Lemma-2 timing.

Timing convention (the one thing to get right)
----------------------------------------------
``SAMDP.evaluate`` follows the SA-MDP: at true state ``s`` the agent *first* observes
``s_hat ~ nu[s]`` and then acts on it ("Lemma-2 timing"). A standard (Cassandra) POMDP step
instead goes act -> move to s' -> observe ``o ~ Z[s', a]``: the observation is emitted by the state
reached, and no observation precedes the first action ("standard timing"). The builder therefore
makes a standard-timing POMDP (:attr:`AgentPOMDP.standard_timing_pomdp`) with
``Z[h', a, o] = P(shown state observation_states[o] | hidden state h')`` (every a) and keeps the
**first observation explicit**: before its first action the agent sees
``o_0 ~ first_observation_matrix[h_0]`` (the same matrix, ``(H, O)``), and a controller's start
node is chosen by ``o_0``. For a finite-state controller with standard-timing values ``W[n, h]``
(node n, hidden state h, about to act) and a start map ``start_node[o]``, the Lemma-2 values are::

    V[h] = sum_o first_observation_matrix[h, o] * W[start_node[o], h]        (H,)

(:meth:`AgentPOMDP.values_from_start`), and ``b0 @ V`` at the initial belief. A memoryless policy
``pi`` (perturbed state -> action) is the FSC with one node per observation, node o acting
``pi[observation_states[o]]``, moving to node o' on observation o', and ``start_node[o] = o``; its
``V`` equals ``SAMDP.evaluate(pi, nu)`` exactly (tests/pomdp/test_lemma2.py).

The one prestep convention: for solvers that only know standard timing,
:meth:`AgentPOMDP.prestep_pomdp` appends one start state (index H) from which every action leads
to ``h ~ b0`` with reward 0 and emits ``o ~ first_observation_matrix[h]``; its value is exactly
``gamma`` times the Lemma-2 value, and a controller solved on it becomes a Lemma-2 controller by
:meth:`FiniteStateController.from_prestep <samdp.pomdp.fsc.FiniteStateController.from_prestep>`.
``samdp.pomdp.solve`` does all of this when given an :class:`AgentPOMDP`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import breadth_first_order

from samdp.pomdp.model import ROW_SUM_TOL, TabularPOMDP

if TYPE_CHECKING:
    from samdp.samdp import SAMDP

__all__ = ["AgentPOMDP", "agent_pomdp", "mixture_agent_pomdp", "PRESTEP_STATE_NAME"]

PRESTEP_STATE_NAME = "prestep-start"
"""Name of the extra start state of :meth:`AgentPOMDP.prestep_pomdp` (a valid .pomdp name)."""


class _AdversaryLike(Protocol):
    """What :func:`mixture_agent_pomdp` reads of an adversary (``samdp.robust.FiniteStateAdversary``)."""

    show: np.ndarray  # (Z, S) int
    next_memory: np.ndarray  # (Z, S, Z)
    start: int


@dataclass(frozen=True, eq=False)
class AgentPOMDP:
    """The agent's POMDP for a fixed adversary or mixture of adversaries (Lemma 2).

    Attributes
    ----------
    standard_timing_pomdp : TabularPOMDP
        Hidden states h (for one adversary: the SA-MDP's states, in order), the SA-MDP's actions;
        observations are the perturbed states that can occur; standard timing (module
        docstring): its own value is *not* the Lemma-2 value.
    observation_states : ndarray (O,) int
        Observation id -> the state id s_hat it shows (sorted increasing).
    first_observation_matrix : ndarray (H, O)
        ``P(o_0 = o | h_0 = h)``: the observation seen *before* the first action (equal to
        ``standard_timing_pomdp.Z(a)`` for every a).
    hidden_states : ndarray (H, 3) int
        ``(adversary index k, adversary memory z, true state s)`` of each hidden state;
        ``(0, 0, s)`` for one memoryless adversary.
    n_true_states : int
        Number of states S of the SA-MDP.
    """

    standard_timing_pomdp: TabularPOMDP
    observation_states: np.ndarray
    first_observation_matrix: np.ndarray
    hidden_states: np.ndarray
    n_true_states: int

    @property
    def n_observations(self) -> int:
        return int(self.observation_states.size)

    @property
    def n_hidden_states(self) -> int:
        return int(self.hidden_states.shape[0])

    @property
    def gamma(self) -> float:
        return self.standard_timing_pomdp.gamma

    @property
    def initial_belief(self) -> np.ndarray:
        """Distribution of the initial hidden state ``(H,)`` (before the first observation)."""
        return self.standard_timing_pomdp.initial_belief

    def __repr__(self) -> str:
        P = self.standard_timing_pomdp
        n_adv = int(self.hidden_states[:, 0].max()) + 1
        return (
            f"AgentPOMDP(hidden_states={self.n_hidden_states}, true_states={self.n_true_states}, "
            f"actions={P.n_actions}, observations={self.n_observations}, adversaries={n_adv}, "
            f"gamma={P.gamma}, Lemma-2 timing)"
        )

    def observation_of_state(self) -> np.ndarray:
        """True state id -> observation id ``(S,)`` int, ``-1`` for states that are never shown."""
        out = np.full(self.n_true_states, -1, dtype=np.int64)
        out[self.observation_states] = np.arange(self.observation_states.size)
        return out

    def first_observation_probabilities(self, belief: np.ndarray | None = None) -> np.ndarray:
        """``P(o_0 = o)`` under ``belief`` (H,) (default: the initial belief), ``(O,)``."""
        b = self.initial_belief if belief is None else np.asarray(belief, dtype=np.float64)
        return b @ self.first_observation_matrix

    def first_observation_posteriors(self, belief: np.ndarray | None = None) -> np.ndarray:
        """Beliefs after the first observation, ``(O, H)``: row o is ``b(h) P(o|h) / P(o)``.

        Rows of observations with probability 0 under the belief are all zero. The optimal
        Lemma-2 value is ``sum_o P(o_0 = o) V*(posterior[o])`` with ``V*`` the standard-timing
        optimal value.
        """
        b = self.initial_belief if belief is None else np.asarray(belief, dtype=np.float64)
        joint = (b[:, None] * self.first_observation_matrix).T  # (O, H)
        p = joint.sum(axis=1, keepdims=True)
        return np.divide(joint, p, out=np.zeros_like(joint), where=p > 0)

    def values_from_start(self, start_values: np.ndarray) -> np.ndarray:
        """Lemma-2 values ``(H,)`` from standard-timing start values.

        Parameters
        ----------
        start_values : ndarray (O, H)
            ``start_values[o, h]`` = value (standard timing: about to act, no observation
            pending) of the controller state chosen after first observation o, at hidden state h;
            e.g. ``W[start_node[o], h]`` for an FSC with values ``W`` (N, H).

        Returns
        -------
        ndarray (H,)
            ``V[h] = sum_o first_observation_matrix[h, o] * start_values[o, h]``.
        """
        W = np.asarray(start_values, dtype=np.float64)
        if W.shape != (self.n_observations, self.n_hidden_states):
            raise ValueError(
                f"start_values must have shape (O, H) = "
                f"({self.n_observations}, {self.n_hidden_states}); got {W.shape}"
            )
        return np.einsum("ho,oh->h", self.first_observation_matrix, W)

    def prestep_pomdp(self) -> TabularPOMDP:
        """A standard-timing POMDP whose value is exactly ``gamma`` x the Lemma-2 value.

        One state is added (index ``H``, named ``"prestep-start"`` -- with a numeric suffix if
        that name is taken -- when the states are named), which
        is the initial state with certainty; every action there gives reward 0 and moves to
        ``h ~ b0``, emitting ``o ~ first_observation_matrix[h]`` as any other arrival does. Its
        observation row (never used: the state is never reached) is observation 0 with certainty.

        Raises
        ------
        ValueError
            If gamma = 0 (the prestep would discount the whole problem away).
        """
        P = self.standard_timing_pomdp
        if P.gamma == 0.0:
            raise ValueError("prestep_pomdp needs gamma > 0: with gamma = 0 it has value 0")
        S, A, O = P.n_states, P.n_actions, P.n_observations
        b0 = np.append(P.initial_belief, 0.0)
        if P.is_sparse:
            top = sp.hstack([P.transitions, sp.csr_matrix((S * A, 1))], format="csr")
            bottom = sp.csr_matrix(np.tile(b0, (A, 1)))
            T = sp.vstack([top, bottom], format="csr")
        else:
            T = np.zeros((S + 1, A, S + 1))
            T[:S, :, :S] = P.transitions
            T[S, :, :] = b0
        Z = np.zeros((S + 1, A, O))
        Z[:S] = P.observations_dense()
        Z[S, :, 0] = 1.0
        R = np.vstack([P.R, np.zeros((1, A))])
        start = np.zeros(S + 1)
        start[S] = 1.0
        names = None
        if P.state_names is not None:
            extra, k = PRESTEP_STATE_NAME, 1
            while extra in P.state_names:
                extra, k = f"{PRESTEP_STATE_NAME}-{k}", k + 1
            names = (*P.state_names, extra)
        return TabularPOMDP(
            T, Z, R, P.gamma, start, names, P.action_names, P.observation_names
        )



def validate_initial_belief(initial_belief: np.ndarray | None, n_states: int) -> np.ndarray:
    """The initial true-state distribution ``(S,)``: uniform when None, else checked.

    Raises
    ------
    ValueError
        If it is not a distribution over the ``n_states`` states.
    """
    S = int(n_states)
    if initial_belief is None:
        return np.full(S, 1.0 / S)
    b0 = np.asarray(initial_belief, dtype=np.float64)
    if b0.shape != (S,) or np.any(b0 < 0) or abs(b0.sum() - 1.0) > ROW_SUM_TOL:
        raise ValueError(
            f"initial_belief must be a distribution over the {S} states; got shape {b0.shape}"
            + (f", sum {b0.sum():.12g}" if b0.shape == (S,) else "")
        )
    return b0


def _require_all_actions(mdp) -> None:
    mask = getattr(mdp, "action_mask", None)
    if mask is not None and not np.all(mask):
        s, a = (int(i) for i in np.argwhere(~np.asarray(mask))[0])
        raise ValueError(
            f"the MDP masks action {a} at state {s}: Lemma 2's POMDP needs every action allowed "
            "in every state (the agent does not know its true state)"
        )


def _build(
    samdp: SAMDP,
    shows: Sequence[np.ndarray],
    memories: Sequence[np.ndarray],
    starts: Sequence[int],
    weights: np.ndarray,
    b0: np.ndarray,
    all_observations: bool,
    reachable_only: bool,
) -> AgentPOMDP:
    """The one builder of Lemma 2's POMDP.

    Adversary k (drawn with probability ``weights[k]`` at the start of an episode and kept) has
    memories z; at (z, s) it shows ``s_hat ~ shows[k][z, s]`` ((Z, S, S) row-stochastic, inside
    B(s)) and moves to memory ``z' ~ memories[k][z, s]`` ((Z, S, Z)); it starts in ``starts[k]``.
    Hidden state ``(k, z, s)``: transition ``P(s'|s, a) memories[k][z, s, z']``, reward
    ``R(s, a)``, emission on arrival ``shows[k][z', s', s_hat]``. With ``reachable_only`` only
    the hidden states reachable from the initial belief are kept.
    """
    mdp = samdp.mdp
    _require_all_actions(mdp)
    S, A = mdp.n_states, mdp.n_actions
    sizes = [int(m.shape[0]) for m in memories]
    offsets = np.concatenate([[0], np.cumsum(sizes)]) * S
    n_full = int(offsets[-1])
    hidden = np.concatenate(
        [np.stack([np.full(z * S, k), np.repeat(np.arange(z), S), np.tile(np.arange(S), z)], 1)
         for k, z in enumerate(sizes)]
    ).astype(np.int64)
    h0 = np.zeros(n_full)
    for k, start in enumerate(starts):
        h0[offsets[k] + int(start) * S: offsets[k] + (int(start) + 1) * S] = weights[k] * b0
    emit = np.concatenate([np.asarray(sh, dtype=np.float64).reshape(-1, S) for sh in shows])
    if len(sizes) == 1 and sizes[0] == 1 and not reachable_only:
        T = mdp.transitions  # one memoryless adversary: the SA-MDP's own states and format
        keep = np.arange(S)
    else:
        coo = mdp.transition_matrix.tocoo()
        s_e, a_e, t_e, p_e = coo.row // A, coo.row % A, coo.col, coo.data
        rows, cols, vals = [], [], []
        for k, nm in enumerate(memories):
            for z in range(sizes[k]):
                w = p_e[:, None] * nm[z][s_e]  # (nnz, Z): P(s', z' | s, a, z)
                e, z2 = np.nonzero(w)
                rows.append((offsets[k] + z * S + s_e[e]) * A + a_e[e])
                cols.append(offsets[k] + z2 * S + t_e[e])
                vals.append(w[e, z2])
        T = sp.csr_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
            shape=(n_full * A, n_full),
        )
        keep = np.arange(n_full)
        if reachable_only:
            source = sp.csr_matrix((h0 > 0).astype(np.float64)[None])
            graph = sp.vstack([_successor_graph(T, A), source])
            graph = sp.hstack([graph, sp.csr_matrix((n_full + 1, 1))], format="csr")
            order = breadth_first_order(graph, n_full, directed=True, return_predecessors=False)
            keep = np.sort(order[order < n_full])
            sel = (keep[:, None] * A + np.arange(A)).ravel()
            T = T[sel][:, keep]
    hidden, h0, emit = hidden[keep], h0[keep], emit[keep]
    if all_observations:
        obs_states = np.arange(S, dtype=np.int64)
    else:
        obs_states = np.flatnonzero((emit > 0).any(axis=0)).astype(np.int64)
    first = np.ascontiguousarray(emit[:, obs_states])
    first.setflags(write=False)
    obs_states.setflags(write=False)
    hidden.setflags(write=False)
    H = keep.size
    Z = np.broadcast_to(first[:, None, :], (H, A, obs_states.size))
    names = getattr(mdp, "state_names", None)
    obs_names = None if names is None else [names[j] for j in obs_states]
    pomdp = TabularPOMDP(
        T,
        Z,
        mdp.expected_rewards[hidden[:, 2]],
        mdp.gamma,
        h0,
        names if H == S and np.array_equal(hidden[:, 2], np.arange(S)) else None,
        getattr(mdp, "action_names", None),
        obs_names,
    )
    return AgentPOMDP(pomdp, obs_states, first, hidden, S)


def _successor_graph(T: sp.csr_matrix, A: int) -> sp.csr_matrix:
    """``G[h, h'] > 0`` when some action leads from h to h' (T has rows ``h*A + a``)."""
    n = T.shape[1]
    collapse = sp.csr_matrix((np.ones(n * A), (np.repeat(np.arange(n), A), np.arange(n * A))),
                             shape=(n, n * A))
    return (collapse @ T).tocsr()


def agent_pomdp(
    samdp: SAMDP, adversary: np.ndarray, initial_belief: np.ndarray | None = None
) -> AgentPOMDP:
    """Lemma 2: the POMDP the agent faces when the adversary ``nu`` is fixed.

    Parameters
    ----------
    samdp : SAMDP
        The SA-MDP (its ``mdp`` gives T, R and gamma).
    adversary : ndarray (S,) int or (S, S) row-stochastic
        ``nu[s] = s_hat`` or ``nu[s, s_hat]``, supported inside B(s) (validated by the SA-MDP).
    initial_belief : ndarray (S,), optional
        Distribution of the initial true state; default uniform.

    Returns
    -------
    AgentPOMDP
        Hidden states = the SA-MDP's states (same order, T, R, gamma, names); observations = the
        perturbed states that can occur (union of the adversary's supports, sorted), with
        ``Z[s', a, o] = nu[s', observation_states[o]]``. Observation names are the shown states'
        names when the MDP's states are named.

    Raises
    ------
    ValueError
        For an adversary outside B(s) or not row-stochastic, a bad initial belief, or an MDP with
        an action mask (under partial observability the agent cannot know which actions its true
        state allows).
    """
    nu = np.asarray(samdp._adversary_matrix(adversary), dtype=np.float64)
    S = samdp.n_states
    b0 = validate_initial_belief(initial_belief, S)
    return _build(samdp, [nu[None]], [np.ones((1, S, 1))], [0], np.ones(1), b0,
                  all_observations=False, reachable_only=False)


def mixture_agent_pomdp(
    samdp: SAMDP,
    adversaries: Sequence[_AdversaryLike],
    initial_belief: np.ndarray | None = None,
    weights: np.ndarray | None = None,
) -> AgentPOMDP:
    """Lemma 2 against a per-episode mixture of finite-state adversaries.

    Adversary k (a ``samdp.robust.FiniteStateAdversary``: ``show (Z, S)`` int, ``next_memory
    (Z, S, Z)``, ``start``) is drawn with probability ``weights[k]`` (default equal) at the start
    of an episode and kept. Hidden state ``(k, z, s)``, reachable ones only
    (:attr:`AgentPOMDP.hidden_states`); observation = the shown state, with every state an
    observation (``observation_states = arange(S)``) so that a solved controller can react to any
    state a later adversary shows.

    Raises
    ------
    ValueError
        No adversaries, weights that are not a distribution, a shown state outside B(s), or the
        conditions of :func:`agent_pomdp`.
    """
    K = len(adversaries)
    if K == 0:
        raise ValueError("need at least one adversary")
    S = samdp.n_states
    w = np.full(K, 1.0 / K) if weights is None else np.asarray(weights, dtype=np.float64)
    if w.shape != (K,) or np.any(w < 0) or abs(w.sum() - 1.0) > ROW_SUM_TOL:
        raise ValueError(f"weights must be a distribution over the {K} adversaries")
    b0 = validate_initial_belief(initial_belief, S)
    shows = [np.stack([samdp._adversary_matrix(row) for row in adv.show]) for adv in adversaries]
    return _build(samdp, shows, [np.asarray(a.next_memory, dtype=np.float64) for a in adversaries],
                  [int(a.start) for a in adversaries], w, b0,
                  all_observations=True, reachable_only=True)
