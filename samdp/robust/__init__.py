"""Robust tabular agents on SA-MDPs.

- :mod:`~samdp.robust.controllers`: memoryless controllers, controller minimisation;
- :mod:`~samdp.robust.worst_case`: the exact worst case of a finite-state controller
  (:func:`fsc_worst_case`, the adversary's MDP over (controller memory, state) pairs);
- :mod:`~samdp.robust.adversaries`: adversaries with memory (:class:`FiniteStateAdversary`) and a
  controller's exact value against one (:func:`evaluate_fsc`);
- :mod:`~samdp.robust.best_response`: the agent's best controller against a mixture of
  adversaries (:func:`solve_against`, Lemma 2 via ``samdp.pomdp.mixture_agent_pomdp``);
- :mod:`~samdp.robust.atla`: tabular ATLA (:func:`alternating_training`).
"""

from .adversaries import FiniteStateAdversary, evaluate_fsc
from .atla import ATLAResult, ATLARound, alternating_training
from .best_response import AgentSolution, solve_against
from .controllers import memoryless_controller, minimize_controller
from .worst_case import FSCWorstCase, fsc_worst_case

__all__ = [
    "FSCWorstCase",
    "FiniteStateAdversary",
    "ATLARound",
    "ATLAResult",
    "AgentSolution",
    "fsc_worst_case",
    "evaluate_fsc",
    "memoryless_controller",
    "minimize_controller",
    "solve_against",
    "alternating_training",
]
