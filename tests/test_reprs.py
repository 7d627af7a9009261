"""Result objects print a one-line summary (bounds, sizes, time), not their arrays; names that
used to clash are distinct."""

import importlib
from pathlib import Path

import numpy as np

import samdp
from samdp import policy_iteration, value_iteration
from samdp.pomdp import SOLVERS, solve
from samdp.random_models import random_policy, random_samdp
from samdp.robust import alternating_training, fsc_worst_case, memoryless_controller


def _short(obj, *must_contain):
    text = repr(obj)
    assert "\n" not in text and len(text) < 400, text
    assert "array" not in text and "[[" not in text, text
    for word in must_contain:
        assert word in text, (word, text)
    return text


def test_result_reprs_are_short_summaries():
    sm = random_samdp(60, 3, seed=0)
    pi = policy_iteration(sm.mdp)
    _short(pi, "S=60", "max|V - V*| <=", " s;")
    _short(value_iteration(sm.mdp, tol=1e-6), "S=60")
    attack = sm.optimal_adversary(pi.policy)
    _short(attack, "S=60", "agent values in")
    _short(fsc_worst_case(sm, memoryless_controller(random_policy(60, 3, seed=1))), "value=")
    small = random_samdp(4, 2, seed=0)
    agent = small.agent_pomdp(small.optimal_adversary(policy_iteration(small.mdp).policy).adversary)
    res = solve(agent, time_limit=5)
    _short(res, f"{res.lower_bound:.6g}", f"{res.upper_bound:.6g}", "Lemma-2")
    _short(res.plans, "plans")
    _short(res.fsc(), "n_nodes=")
    _short(agent, "hidden_states=4")
    atla = alternating_training(small, 1, time_limit=5, max_iter=20)
    _short(atla, "2 rounds")
    _short(atla.rounds[1], "worst case")
    _short(atla.rounds[1].adversary, "memories=")


def test_names_no_longer_clash():
    assert not hasattr(samdp, "SolverResult") and hasattr(samdp, "MDPSolveResult")
    assert importlib.import_module("samdp.dynamic_programming").value_iteration is value_iteration
    assert not (Path(samdp.__file__).parent / "solve.py").exists()  # the module was renamed
    assert set(SOLVERS) == {"hsvi", "pbvi", "perseus"}
    assert not hasattr(samdp.pomdp, "METHODS")
    assert samdp.robust.alternating_training is alternating_training
    np.testing.assert_array_equal(samdp.robust.memoryless_controller([0, 1]).actions, [0, 1])
