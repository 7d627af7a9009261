"""The agent's best controller against a mixture of finite-state adversaries (Lemma 2)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from samdp.pomdp.fsc import FiniteStateController
from samdp.pomdp.lemma2 import mixture_agent_pomdp
from samdp.pomdp.solvers import solve
from samdp.samdp import SAMDP

from .adversaries import FiniteStateAdversary

__all__ = ["AgentSolution", "solve_against"]


@dataclass(frozen=True, repr=False)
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

    def __repr__(self) -> str:
        return (
            f"AgentSolution(value={self.value:.6g} <= best <= {self.upper_bound:.6g}, "
            f"{self.fsc.n_nodes} nodes, {self.elapsed:.3g} s)"
        )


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

    Solves ``mixture_agent_pomdp(samdp, adversaries, initial_belief)`` with
    ``samdp.pomdp.solve`` (Lemma-2 timing: the controller sees the first shown state before it
    acts). Needs gamma > 0.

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
    agent = mixture_agent_pomdp(samdp, adversaries, initial_belief)
    res = solve(agent, method=method, time_limit=time_limit, target_gap=target_gap,
                max_iter=max_iter)
    # The "plans" controller's exact value at b0 is the solver's lower bound (SolveResult.fsc);
    # tests/test_robust.py checks it against an independent evaluation.
    fsc = res.fsc(kind=fsc_kind)
    value = res.lower_bound if fsc_kind == "plans" else fsc.value(agent)
    return AgentSolution(fsc, float(value), float(res.upper_bound), float(res.elapsed), res.message)
