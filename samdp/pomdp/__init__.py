"""POMDPs as problems, with solvers kept apart from the problem.

Problem side: :class:`TabularPOMDP` (model), :func:`read_pomdp` / :func:`write_pomdp` (Cassandra's
``.pomdp`` format), :func:`agent_pomdp` / :func:`mixture_agent_pomdp` (Lemma 2: the agent's
POMDP for a fixed adversary or a mixture of them, an :class:`AgentPOMDP`).
Solver side: :func:`solve` -> :class:`SolveResult` (a ``TabularPOMDP`` or an ``AgentPOMDP``), the
solvers as settings objects (:class:`HSVI`, :class:`PBVI`, :class:`Perseus`; ``solve(p,
HSVI(...))`` or ``solve(p, "hsvi", ...)``), registered in :data:`SOLVERS` (the protocol:
:class:`Solver`, :mod:`samdp.pomdp.solver_api`), :class:`FiniteStateController`.
"""

from samdp.pomdp.bounds import (
    BoundVectors,
    blind_lower_bound,
    fast_informed_bound,
    qmdp_bound,
    sawtooth,
)
from samdp.pomdp.fileformat import PomdpFormatError, PomdpFormatWarning, parse_pomdp, read_pomdp
from samdp.pomdp.fsc import FiniteStateController, SimulationResult
from samdp.pomdp.hsvi import HSVI, HSVIOptions
from samdp.pomdp.lemma2 import AgentPOMDP, agent_pomdp, mixture_agent_pomdp
from samdp.pomdp.model import PomdpNames, TabularPOMDP
from samdp.pomdp.pointbased import PBVI, Perseus
from samdp.pomdp.pomdp_writer import format_pomdp, write_pomdp
from samdp.pomdp.solver_api import ProgressRecord, SolveContext, Solver
from samdp.pomdp.solvers import SOLVERS, PlanGraph, SolveResult, solve

__all__ = [
    "SOLVERS",
    "AgentPOMDP",
    "BoundVectors",
    "HSVI",
    "HSVIOptions",
    "PBVI",
    "Perseus",
    "ProgressRecord",
    "SolveContext",
    "Solver",
    "PlanGraph",
    "SimulationResult",
    "blind_lower_bound",
    "fast_informed_bound",
    "qmdp_bound",
    "sawtooth",
    "FiniteStateController",
    "PomdpFormatError",
    "PomdpFormatWarning",
    "PomdpNames",
    "SolveResult",
    "TabularPOMDP",
    "agent_pomdp",
    "mixture_agent_pomdp",
    "format_pomdp",
    "parse_pomdp",
    "read_pomdp",
    "solve",
    "write_pomdp",
]
