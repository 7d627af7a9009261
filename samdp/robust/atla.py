"""Tabular ATLA (:func:`alternating_training`).

The tabular analogue of ATLA (Zhang et al., ICLR 2021, Section 3.3): alternate

1. the adversary's exact best response to the current agent (:func:`samdp.robust.fsc_worst_case`;
   round 0: against the memoryless policy-iteration agent, where it equals Lemma 1's optimum), and
2. the agent's best FSC (Lemma 2 + our point-based solver) against the *set* of adversaries found
   so far, each drawn with equal probability at the start of an episode (a fictitious-play style
   best response to the empirical mixture, as double-oracle methods do).

A past adversary is a function of the node of the controller it was computed against, so it is a
*finite-state adversary*: it keeps simulating that controller's node, driven by the states it
shows (the node update does not depend on the acting agent). Against such a mixture the agent
faces a POMDP whose hidden state is ``(adversary index, adversary memory, true state)``; the
observation, the shown state, is a deterministic function of it. Each round reports the agent's
exact worst-case value (:func:`samdp.robust.fsc_worst_case`), its value against the training
mixture, and its value without attack.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from samdp.dynamic_programming import policy_iteration
from samdp.pomdp.fsc import FiniteStateController
from samdp.pomdp.lemma2 import validate_initial_belief
from samdp.samdp import SAMDP

from .adversaries import FiniteStateAdversary, evaluate_fsc
from .best_response import solve_against
from .controllers import memoryless_controller, minimize_controller
from .worst_case import fsc_worst_case

__all__ = ["ATLARound", "ATLAResult", "alternating_training"]


@dataclass(frozen=True, repr=False)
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

    def __repr__(self) -> str:
        return (
            f"ATLARound({self.round}: worst case {self.worst_case_value:.6g}, training "
            f"{self.training_value:.6g}, natural {self.natural_value:.6g}, {self.n_nodes} nodes)"
        )


@dataclass(frozen=True, repr=False)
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

    def __repr__(self) -> str:
        wc = ", ".join(f"{x:.4g}" for x in self.worst_case_values)
        return (
            f"ATLAResult({len(self.rounds)} rounds, worst-case values [{wc}], best round "
            f"{self.best_round}, unattacked optimum {self.unattacked_optimal_value:.6g})"
        )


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
    b0 = validate_initial_belief(initial_belief, S)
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
