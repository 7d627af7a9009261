"""samdp: robust reinforcement learning on state observations (SA-MDPs).

The exact tabular theory lives here (numpy/scipy only); the deep MuJoCo half is ``samdp.deep``
(imported only when used; needs the ``[deep]`` extra).
"""

from . import pomdp, random_models, robust
from .adversary import AdversaryResult, adversary_mdp, optimal_adversary
from .dynamic_programming import (
    MDPSolveResult,
    certified_error_bound,
    evaluate_policy,
    policy_iteration,
    value_iteration,
)
from .mdp import TabularMDP
from .policy import as_policy_matrix
from .samdp import SAMDP

__version__ = "0.1.0"

__all__ = [
    "TabularMDP",
    "SAMDP",
    "MDPSolveResult",
    "AdversaryResult",
    "evaluate_policy",
    "certified_error_bound",
    "value_iteration",
    "policy_iteration",
    "adversary_mdp",
    "optimal_adversary",
    "as_policy_matrix",
    "random_models",
    "pomdp",
    "robust",
    "__version__",
]
