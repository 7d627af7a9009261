"""Robust tabular agents: the exact worst case of a finite-state controller, and tabular ATLA.

Worst case of a controller (the adversary's MDP over (memory, state) pairs)
---------------------------------------------------------------------------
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

Tabular ATLA (:func:`alternating_training`)
-------------------------------------------
The tabular analogue of ATLA (Zhang et al., ICLR 2021, Section 3.3): alternate

1. the adversary's exact best response to the current agent (the MDP above; round 0: against the
   memoryless policy-iteration agent, where it equals Lemma 1's optimum), and
2. the agent's best FSC (Lemma 2 + our point-based solver) against the *set* of adversaries found
   so far, each drawn with equal probability at the start of an episode (a fictitious-play style
   best response to the empirical mixture, as double-oracle methods do).

A past adversary is a function of the node of the controller it was computed against, so it is a
*finite-state adversary*: it keeps simulating that controller's node, driven by the states it
shows (the node update does not depend on the acting agent). Against such a mixture the agent
faces a POMDP whose hidden state is ``(adversary index, adversary memory, true state)``; the
observation, the shown state, is a deterministic function of it. Each round reports the agent's
exact worst-case value (the MDP above), its value against the training mixture, and its value
without attack.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .mdp import TabularMDP
from .policy import as_policy_matrix
from .pomdp.fsc import FiniteStateController
from .pomdp.model import TabularPOMDP
from .samdp import SAMDP
from .dynamic_programming import MDPSolveResult, policy_iteration

__all__ = [
    "FSCWorstCase",
    "FiniteStateAdversary",
    "ATLARound",
    "ATLAResult",
    "fsc_worst_case",
    "evaluate_fsc",
    "memoryless_controller",
    "minimize_controller",
    "mixture_pomdp",
    "solve_against",
    "alternating_training",
]


# ---------------------------------------------------------------------------------- controllers
def memoryless_controller(policy: np.ndarray) -> FiniteStateController:
    """A memoryless policy ``pi[s_hat]`` (S,) int or (S, A) as an FSC over observations = states.

    One node per observed state; the node is the last observation; the start node is the first
    observation (Lemma 2 timing).
    """
    return FiniteStateController.memoryless(np.asarray(policy))


def _moore_classes(outputs: np.ndarray, successors: np.ndarray) -> np.ndarray:
    """Coarsest partition of a deterministic Moore machine's states (rows) into classes with the
    same output row and, input by input, successors in the same classes (partition refinement).

    ``outputs`` (Z, k) any dtype, ``successors`` (Z, I) int; returns class ids (Z,) int.
    """
    _, cls = np.unique(outputs, axis=0, return_inverse=True)
    cls = cls.ravel()
    while True:
        sig = np.concatenate([cls[:, None], cls[successors]], axis=1)
        _, new = np.unique(sig, axis=0, return_inverse=True)
        new = new.ravel()
        if new.max() == cls.max():
            return new
        cls = new


def minimize_controller(fsc: FiniteStateController) -> FiniteStateController:
    """Merge the nodes of a deterministic controller that behave identically (same action, and
    for every observation equivalent successors); values are unchanged (bisimulation).

    Controllers with random actions or node updates are returned as they are.
    """
    if not fsc.deterministic:
        return fsc
    cls = _moore_classes(fsc.actions[:, None], fsc.transitions)
    n = int(cls.max()) + 1
    rep = np.zeros(n, dtype=np.int64)
    rep[cls[::-1]] = np.arange(fsc.n_nodes)[::-1]  # first node of each class
    sfo = None if fsc.start_from_observation is None else cls[fsc.start_from_observation]
    if sfo is None:
        start = np.zeros(n)
        np.add.at(start, cls, fsc.start)
    else:  # ``start`` is unused then; pick a node that pruning keeps
        start = int(sfo[0])
    return FiniteStateController(fsc.actions[rep], cls[fsc.transitions[rep]], start, sfo).prune()


def _controller_tables(
    fsc: FiniteStateController,
    n_states: int,
    n_actions: int,
    observation_states: np.ndarray | None,
    unseen: str,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``psi (N, A)``, ``eta (N + 1, S, N)`` = node distribution after seeing state s_hat from
    memory m (row N = START), and a bool ``(S,)`` of states the controller can observe."""
    N = fsc.n_nodes
    S = n_states
    O = fsc.n_observations
    if observation_states is None:
        if O != S:
            raise ValueError(
                f"the controller has {O} observations but the SA-MDP has {S} states: pass "
                "observation_states (observation id -> state id), e.g. AgentPOMDP.observation_states"
            )
        observation_states = np.arange(S)
    obs_states = np.asarray(observation_states, dtype=np.int64)
    if obs_states.shape != (O,):
        raise ValueError(f"observation_states must have shape (O,) = ({O},); got {obs_states.shape}")
    if obs_states.min() < 0 or obs_states.max() >= S or np.unique(obs_states).size != O:
        raise ValueError("observation_states must be distinct state ids in 0..S-1")
    if unseen not in ("error", "stay"):
        raise ValueError(f'unseen must be "error" or "stay"; got {unseen!r}')
    psi = fsc._action_probs(n_actions)  # (N, A), validates the action range
    step = fsc._node_probs()  # (N, O, N)
    if fsc.start_from_observation is not None:
        first = np.eye(N)[fsc.start_from_observation]  # (O, N)
    else:
        first = np.broadcast_to(fsc.start, (O, N))
    eta = np.full((N + 1, S, N), np.nan)
    eta[:N, obs_states, :] = step
    eta[N, obs_states, :] = first
    known = np.zeros(S, dtype=bool)
    known[obs_states] = True
    if unseen == "stay":
        missing = np.flatnonzero(~known)
        eta[:N, missing, :] = np.eye(N)[:, None, :]
        eta[N, missing, :] = fsc.start
    return psi, eta, known


@dataclass(frozen=True)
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
    psi, eta, _ = _controller_tables(fsc, S, samdp.n_actions, observation_states, unseen)
    b0 = _belief(initial_belief, S)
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


def _belief(b, S: int) -> np.ndarray:
    if b is None:
        return np.full(S, 1.0 / S)
    b = np.asarray(b, dtype=np.float64)
    if b.shape != (S,) or np.any(b < 0) or abs(b.sum() - 1.0) > 1e-8:
        raise ValueError(f"initial_belief must be a distribution of shape ({S},)")
    return b


# ---------------------------------------------------------------------------------- adversaries
@dataclass(frozen=True)
class FiniteStateAdversary:
    """An adversary with memory: shows ``show[z, s]`` at memory z and true state s.

    Attributes
    ----------
    show : ndarray (Z, S) int
        The shown state (must lie in B(s)).
    next_memory : ndarray (Z, S, Z)
        ``next_memory[z, s, z']``: distribution of the memory after showing at (z, s).
    start : int
        Initial memory.

    A state adversary ``nu`` (S,) is the one-memory case; the node-aware worst case of a controller
    is the adversary that simulates that controller's node (:meth:`from_worst_case`).
    """

    show: np.ndarray
    next_memory: np.ndarray
    start: int

    @property
    def n_memories(self) -> int:
        return int(self.show.shape[0])

    @classmethod
    def from_states(cls, adversary: np.ndarray) -> FiniteStateAdversary:
        """A memoryless state adversary ``nu[s] = s_hat`` (S,) int."""
        nu = np.asarray(adversary, dtype=np.int64)
        return cls(nu[None, :].copy(), np.ones((1, nu.size, 1)), 0)

    @property
    def deterministic(self) -> bool:
        """Deterministic memory updates."""
        return bool(np.all((self.next_memory == 0) | (self.next_memory == 1)))

    def minimized(self) -> FiniteStateAdversary:
        """Merge memories that behave identically (deterministic memory updates only; otherwise
        returned as is). The adversary's effect on any agent is unchanged."""
        if not self.deterministic:
            return self
        nxt = self.next_memory.argmax(axis=2)  # (Z, S)
        cls = _moore_classes(self.show, nxt)
        n = int(cls.max()) + 1
        rep = np.zeros(n, dtype=np.int64)
        rep[cls[::-1]] = np.arange(self.n_memories)[::-1]
        # keep only the classes reachable from the start
        new_next = cls[nxt[rep]]  # (n, S)
        seen = {int(cls[self.start])}
        stack = [int(cls[self.start])]
        while stack:
            c = stack.pop()
            for d in np.unique(new_next[c]):
                if int(d) not in seen:
                    seen.add(int(d))
                    stack.append(int(d))
        keep = np.array(sorted(seen), dtype=np.int64)
        relabel = np.full(n, -1, dtype=np.int64)
        relabel[keep] = np.arange(keep.size)
        show = self.show[rep[keep]]
        nm = np.zeros((keep.size, self.show.shape[1], keep.size))
        idx = relabel[new_next[keep]]  # (K, S)
        nm[np.arange(keep.size)[:, None], np.arange(self.show.shape[1])[None, :], idx] = 1.0
        return FiniteStateAdversary(show.copy(), nm, int(relabel[cls[self.start]]))

    @classmethod
    def from_worst_case(
        cls,
        samdp: SAMDP,
        fsc: FiniteStateController,
        worst: FSCWorstCase,
        observation_states: np.ndarray | None = None,
        unseen: str = "error",
    ) -> FiniteStateAdversary:
        """The optimal node-aware adversary of ``worst``, as an adversary that simulates ``fsc``.

        Memory z = the controller's node (z = N: ``START``); it shows ``worst.adversary[z, s]`` and
        updates its simulated node by the controller's rule on what it showed. Exact (it achieves
        ``worst.value``) when the controller's node updates and start are deterministic (its
        actions may be random); otherwise its simulated node is sampled independently of the
        agent's and it is weaker.
        """
        S = samdp.n_states
        _, eta, _ = _controller_tables(fsc, S, samdp.n_actions, observation_states, unseen)
        N = fsc.n_nodes
        show = worst.adversary
        nxt = np.zeros((N + 1, S, N + 1))
        z = np.arange(N + 1)[:, None]
        nxt[:, :, :N] = np.nan_to_num(eta[z, show, :])
        bad = np.abs(nxt.sum(axis=2) - 1.0) > 1e-8
        nxt[bad] = 0.0
        nxt[bad, N] = 1.0  # never used: shows outside the controller's alphabet were refused above
        return cls(show.copy(), nxt, N)


def _adversary_chain(
    samdp: SAMDP, fsc: FiniteStateController, adversary: FiniteStateAdversary, psi, eta
) -> tuple[sp.csr_matrix, np.ndarray]:
    """Markov chain over (m, z, s) of controller vs finite-state adversary: (P, r)."""
    mdp = samdp.mdp
    S = mdp.n_states
    N = psi.shape[0]
    M = N + 1
    Z = adversary.n_memories
    P = mdp.transitions_dense()
    Pn = np.einsum("na,sat->nst", psi, P)  # (N, S, S)
    Rn = psi @ mdp.expected_rewards.T  # (N, S)
    show = adversary.show  # (Z, S)
    rows, cols, vals = [], [], []
    r = np.zeros((M, Z, S))
    s_idx = np.arange(S)
    for m in range(M):
        for z in range(Z):
            D = eta[m, show[z], :]  # (S, N): node distribution at each true state
            if np.isnan(D).any():
                raise ValueError("the adversary shows a state the controller has no observation for")
            r[m, z] = (D * Rn.T).sum(axis=1)
            # P((n, z', s') | m, z, s) = D[s, n] * next[z, s, z'] * Pn[n, s, s']
            blk = np.einsum("sn,sy,nst->snyt", D, adversary.next_memory[z], Pn)
            si, ni, yi, ti = np.nonzero(blk)
            rows.append((m * Z + z) * S + s_idx[si])
            cols.append((ni * Z + yi) * S + ti)
            vals.append(blk[si, ni, yi, ti])
    n = M * Z * S
    Pc = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                       shape=(n, n))
    return Pc, r.reshape(n)


def evaluate_fsc(
    samdp: SAMDP,
    fsc: FiniteStateController,
    adversary: FiniteStateAdversary | np.ndarray | None,
    observation_states: np.ndarray | None = None,
    initial_belief: np.ndarray | None = None,
    unseen: str = "error",
) -> float:
    """Exact value of a controller against a fixed (finite-state) adversary, at the initial belief.

    Parameters
    ----------
    adversary : FiniteStateAdversary, ndarray (S,) int, or None
        None: no attack (the controller observes the true state, whether or not s is in B(s)).
    observation_states, initial_belief, unseen
        As in :func:`fsc_worst_case`.

    Independent of :meth:`FiniteStateController.evaluate`: one sparse linear solve over
    (controller memory, adversary memory, state) triples.
    """
    S = samdp.n_states
    if adversary is None:
        adversary = FiniteStateAdversary.from_states(np.arange(S))
    elif not isinstance(adversary, FiniteStateAdversary):
        nu = np.asarray(adversary)
        as_policy_matrix(nu, S, S, allowed=samdp.allowed, what="adversary",
                         action_word="perturbed state")
        adversary = FiniteStateAdversary.from_states(nu)
    psi, eta, _ = _controller_tables(fsc, S, samdp.n_actions, observation_states, unseen)
    b0 = _belief(initial_belief, S)
    Pc, r = _adversary_chain(samdp, fsc, adversary, psi, eta)
    n = Pc.shape[0]
    v = spla.spsolve((sp.identity(n, format="csc") - samdp.mdp.gamma * Pc).tocsc(), r)
    N, Z = fsc.n_nodes, adversary.n_memories
    v = np.asarray(v).reshape(N + 1, Z, S)
    return float(b0 @ v[N, adversary.start])


# ---------------------------------------------------------------------------------- agent side
def mixture_pomdp(
    samdp: SAMDP,
    adversaries: Sequence[FiniteStateAdversary],
    initial_belief: np.ndarray | None = None,
    weights: np.ndarray | None = None,
) -> tuple[TabularPOMDP, np.ndarray]:
    """The agent's POMDP against a mixture of finite-state adversaries (Lemma 2, generalised).

    The adversary k is drawn with probability ``weights[k]`` (default equal) at the start of an
    episode and kept. Hidden state: ``(k, z, s)``, reachable ones only; observation = the shown
    state (O = S, observation id = state id), a deterministic function of the hidden state.
    Lemma 2 timing (a first observation before the first action) is obtained with a *prestep*:
    hidden state 0 is a start state from which every action, with reward 0, moves to
    ``(k, start_k, s)`` with ``s ~ initial_belief``; the POMDP's value is ``gamma`` times the
    agent's value.

    Returns
    -------
    pomdp : TabularPOMDP
        Sparse, with the prestep state 0.
    hidden : ndarray (H, 3) int
        ``(k, z, s)`` of hidden states 1..H (row i describes state i + 1).
    """
    mdp = samdp.mdp
    S, A = mdp.n_states, mdp.n_actions
    K = len(adversaries)
    if K == 0:
        raise ValueError("need at least one adversary")
    w = np.full(K, 1.0 / K) if weights is None else np.asarray(weights, dtype=np.float64)
    b0 = _belief(initial_belief, S)
    for adv in adversaries:
        for z in range(adv.n_memories):
            as_policy_matrix(adv.show[z], S, S, allowed=samdp.allowed, what="adversary",
                             action_word="perturbed state")
    P = mdp.transitions_dense()
    index: dict[tuple[int, int, int], int] = {}
    order: list[tuple[int, int, int]] = []
    frontier = []
    for k, adv in enumerate(adversaries):
        for s in np.flatnonzero(b0 > 0):
            key = (k, adv.start, int(s))
            if key not in index:
                index[key] = len(order) + 1
                order.append(key)
                frontier.append(key)
    succ_s = [np.flatnonzero(P[s].sum(axis=0) > 0) for s in range(S)]
    while frontier:
        k, z, s = frontier.pop()
        adv = adversaries[k]
        for z2 in np.flatnonzero(adv.next_memory[z, s] > 0):
            for s2 in succ_s[s]:
                key = (k, int(z2), int(s2))
                if key not in index:
                    index[key] = len(order) + 1
                    order.append(key)
                    frontier.append(key)
    H = len(order) + 1
    rows, cols, vals = [], [], []
    for a in range(A):
        for key in index:
            if key[1] == adversaries[key[0]].start and b0[key[2]] > 0:
                rows.append(0 * A + a)
                cols.append(index[key])
                vals.append(w[key[0]] * b0[key[2]])
    R = np.zeros((H, A))
    obs = np.zeros(H, dtype=np.int64)
    for (k, z, s), i in index.items():
        adv = adversaries[k]
        obs[i] = adv.show[z, s]
        R[i] = mdp.expected_rewards[s]
        for z2 in np.flatnonzero(adv.next_memory[z, s] > 0):
            pz = adv.next_memory[z, s, z2]
            for a in range(A):
                for s2 in np.flatnonzero(P[s, a] > 0):
                    rows.append(i * A + a)
                    cols.append(index[(k, int(z2), int(s2))])
                    vals.append(pz * P[s, a, s2])
    T = sp.csr_matrix((vals, (rows, cols)), shape=(H * A, H))
    Zrows = np.repeat(np.arange(H) * A, A) + np.tile(np.arange(A), H)
    Zm = sp.csr_matrix((np.ones(H * A), (Zrows, np.repeat(obs, A))), shape=(H * A, S))
    start = np.zeros(H)
    start[0] = 1.0
    names = mdp.state_names
    pomdp = TabularPOMDP(T, Zm, R, mdp.gamma, start, observation_names=names,
                         action_names=mdp.action_names)
    return pomdp, np.array(order, dtype=np.int64).reshape(-1, 3)


@dataclass(frozen=True)
class AgentSolution:
    """The agent's controller against a fixed mixture of adversaries.

    Attributes
    ----------
    fsc : FiniteStateController
        Lemma 2 timing (``start_from_observation``), observations = states.
    value : float
        Its exact value against the mixture (at the initial belief).
    upper_bound : float
        The solver's upper bound on the best controller's value against the mixture.
    elapsed : float
        Solver seconds.
    message : str
    """

    fsc: FiniteStateController
    value: float
    upper_bound: float
    elapsed: float
    message: str


def solve_against(
    samdp: SAMDP,
    adversaries: Sequence[FiniteStateAdversary],
    initial_belief: np.ndarray | None = None,
    method: str = "hsvi",
    time_limit: float = 30.0,
    target_gap: float = 1e-4,
    max_iter: int = 100,
    fsc_kind: str = "plans",
) -> AgentSolution:
    """Best FSC (by our point-based solver) against a uniform per-episode mixture of adversaries.

    Parameters
    ----------
    method : {"hsvi", "pbvi", "perseus"}
    time_limit : float
        Wall-clock safety limit in seconds (results then depend on the machine's speed).
    target_gap : float
        Stop when the solver's bounds are this close (agent value units).
    max_iter : int
        Solver iterations (HSVI trials); the default stopping rule, which keeps runs repeatable.
    fsc_kind : {"plans", "auto", "witness"}
        Controller extraction (:meth:`SolveResult.fsc`). "plans" (default) is cheap and its value
        is exactly the solver's lower bound; "auto" may give a smaller controller but evaluates
        the witness graph on the whole mixture POMDP first. The reported value is the lower
        bound for "plans", else the controller's exact value.
    """
    from .pomdp.solvers import solve

    pomdp, _ = mixture_pomdp(samdp, adversaries, initial_belief)
    g = samdp.mdp.gamma
    if g == 0.0:
        raise ValueError("solve_against needs gamma > 0 (the prestep)")
    res = solve(pomdp, method=method, time_limit=time_limit, target_gap=target_gap * g,
                max_iter=max_iter)
    # The "plans" controller's exact value at b0 is the solver's lower bound (SolveResult.fsc);
    # tests/test_robust.py checks it against an independent evaluation.
    raw = res.fsc(kind=fsc_kind)
    value = res.lower_bound / g if fsc_kind == "plans" else raw.value(pomdp) / g
    return AgentSolution(FiniteStateController.from_prestep(raw), float(value),
                         float(res.upper_bound / g), float(res.elapsed), res.message)


# ---------------------------------------------------------------------------------- ATLA
@dataclass(frozen=True)
class ATLARound:
    """One round of :func:`alternating_training`.

    Attributes
    ----------
    round : int
        0 = the initial (memoryless) agent.
    worst_case_value : float
        The agent's exact worst-case value (node-aware adversary MDP), at the initial belief.
    training_value : float
        Its exact value against the uniform mixture of the adversaries it was trained on
        (round 0: nan).
    natural_value : float
        Its exact value without attack.
    n_nodes : int
    agent : FiniteStateController
    adversary : FiniteStateAdversary
        The optimal adversary against this agent (added to the set for the next round).
    solver_message : str
    """

    round: int
    worst_case_value: float
    training_value: float
    natural_value: float
    n_nodes: int
    agent: FiniteStateController
    adversary: FiniteStateAdversary
    solver_message: str


@dataclass(frozen=True)
class ATLAResult:
    """Result of :func:`alternating_training`.

    Attributes
    ----------
    rounds : tuple of ATLARound
    unattacked_optimal_value : float
        ``initial_belief @ V*`` of the MDP (no adversary): an upper bound for every agent.
    best_round : int
        The round whose agent has the highest worst-case value.
    """

    rounds: tuple[ATLARound, ...]
    unattacked_optimal_value: float
    best_round: int

    @property
    def worst_case_values(self) -> np.ndarray:
        """Per-round worst-case values ``(rounds + 1,)``."""
        return np.array([r.worst_case_value for r in self.rounds])

    @property
    def best_agent(self) -> FiniteStateController:
        return self.rounds[self.best_round].agent


def alternating_training(
    samdp: SAMDP,
    rounds: int,
    initial_policy: np.ndarray | None = None,
    initial_belief: np.ndarray | None = None,
    method: str = "hsvi",
    time_limit: float = 30.0,
    target_gap: float = 1e-4,
    max_iter: int = 100,
    window: int | None = None,
) -> ATLAResult:
    """Tabular ATLA: alternate exact adversaries and solver-found FSC agents (module doc).

    Parameters
    ----------
    samdp : SAMDP
    rounds : int
        Number of agent updates (the result has ``rounds + 1`` entries, round 0 = initial agent).
    initial_policy : ndarray (S,) int, optional
        The round-0 memoryless agent (default: policy iteration's optimal policy of the MDP).
    initial_belief : ndarray (S,), optional
        Initial true-state distribution (default uniform).
    method, time_limit, target_gap, max_iter
        Passed to :func:`solve_against` each round: the solver stops after ``max_iter``
        iterations (repeatable), at ``target_gap`` (value units), or at the wall-clock safety
        ``time_limit`` (seconds).
    window : int, optional
        Train each agent against the last ``window`` adversaries only (1 = plain alternation,
        as ATLA's deep version does); default all of them (fictitious play). Bounds the size of
        the agent's POMDP, which grows with the adversaries' memories.
    """
    if rounds < 0:
        raise ValueError(f"rounds must be >= 0, got {rounds}")
    if window is not None and window < 1:
        raise ValueError(f"window must be >= 1 or None, got {window}")
    S = samdp.n_states
    b0 = _belief(initial_belief, S)
    opt = policy_iteration(samdp.mdp)
    pol0 = opt.policy if initial_policy is None else np.asarray(initial_policy)
    agent = memoryless_controller(pol0)
    out: list[ATLARound] = []
    adversaries: list[FiniteStateAdversary] = []
    training_value, message = float("nan"), "initial memoryless agent"
    for r in range(rounds + 1):
        if r > 0:
            pool = adversaries if window is None else adversaries[-int(window):]
            sol = solve_against(samdp, pool, b0, method, time_limit, target_gap, max_iter)
            agent, training_value, message = minimize_controller(sol.fsc), sol.value, sol.message
        worst = fsc_worst_case(samdp, agent, initial_belief=b0)
        adv = FiniteStateAdversary.from_worst_case(samdp, agent, worst).minimized()
        adversaries.append(adv)
        natural = evaluate_fsc(samdp, agent, None, initial_belief=b0)
        out.append(ATLARound(r, worst.value, training_value, natural, agent.n_nodes, agent, adv,
                             message))
    wc = np.array([x.worst_case_value for x in out])
    return ATLAResult(tuple(out), float(b0 @ opt.values), int(np.argmax(wc)))
