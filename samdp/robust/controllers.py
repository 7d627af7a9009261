"""Finite-state controllers for SA-MDP agents: memoryless ones, minimisation, and the tables
``psi`` (node -> action) and ``eta`` (memory, shown state -> node) the exact analyses use."""

from __future__ import annotations

import numpy as np

from samdp.pomdp.fsc import FiniteStateController

__all__ = ["memoryless_controller", "minimize_controller"]


def memoryless_controller(policy: np.ndarray) -> FiniteStateController:
    """A memoryless policy ``pi[s_hat]`` (S,) int or (S, A) as an FSC over observations = states.

    One node per observed state; the node is the last observation; the start node is the first
    observation (Lemma 2 timing).
    """
    return FiniteStateController.memoryless(np.asarray(policy))


def moore_classes(outputs: np.ndarray, successors: np.ndarray) -> np.ndarray:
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
    cls = moore_classes(fsc.actions[:, None], fsc.transitions)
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


def controller_tables(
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
