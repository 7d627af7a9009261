"""Seeded determinism of the POMDP solvers under machine load (samdp.pomdp.solvers.solve).

Every scheduling decision of hsvi / pbvi / perseus (policy-graph steps, HSVI's initial burst,
pruning) depends on counted work, never on the clock; only the overall ``time_limit`` stop reads
it. So a solve that stops on its gap or iteration cap must be bit-identical when the clock jumps
around erratically (a loaded machine, seen from the solver) as with the real clock. The solvers
read time only through ``solve(..., timer=...)``; the tests pass an erratic timer there.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from samdp import random_models
from samdp.pomdp import pointbased, work
from samdp.pomdp.solvers import solve

TIME_LIMIT = 1.0e4  # seconds: never reached, by the real clock or by the erratic one below


class ErraticClock:
    """A monotone clock that jumps erratically: mostly tiny steps, sometimes a jump over a
    random share of the time left before ``0.9 * limit`` (so it never reaches the limit)."""

    def __init__(self, limit: float, seed: int) -> None:
        self.rng = np.random.default_rng(seed)
        self.t = 0.0
        self.cap = 0.9 * limit
        self.calls = 0

    def __call__(self) -> float:
        self.calls += 1
        if self.rng.random() < 0.3:
            self.t += self.rng.uniform(0.0, 0.5) * (self.cap - self.t)
        else:
            self.t += self.rng.exponential(1e-4)
        self.t = min(self.t, self.cap)
        return self.t


def _pomdp(seed: int, S: int, A: int, O: int):
    return random_models.random_pomdp(S, A, O, gamma=0.9, sparsity=0.3, observation_power=3,
                                      seed=seed)


# (method, model seed, (S, A, O), solver arguments): small models, stopped by gap or max_iter
CASES = [
    ("hsvi", 0, (4, 3, 3), dict(target_gap=1e-3, max_iter=80)),
    ("hsvi", 1, (6, 2, 3), dict(target_gap=1e-4, max_iter=60)),
    ("pbvi", 2, (5, 3, 2), dict(max_iter=30, n_beliefs=60)),
    ("pbvi", 3, (6, 2, 3), dict(max_iter=30, n_beliefs=60, seed=4)),
    ("perseus", 4, (5, 3, 3), dict(max_iter=12, n_beliefs=120)),
    ("perseus", 5, (6, 2, 2), dict(max_iter=12, n_beliefs=120, seed=7)),
]


def _same(a, b) -> None:
    """Everything but the times: bounds, vectors, actions, plans, bound history, work."""
    assert a.lower_bound == b.lower_bound and a.upper_bound == b.upper_bound
    assert np.array_equal(a.alpha_vectors, b.alpha_vectors)
    assert np.array_equal(a.actions, b.actions)
    assert np.array_equal(a.plans.vectors, b.plans.vectors)
    assert np.array_equal(a.plans.successors, b.plans.successors)
    assert np.array_equal(a.plans.active, b.plans.active)
    assert np.array_equal(a.history[:, 1:], b.history[:, 1:])
    assert np.array_equal(a.beliefs, b.beliefs)
    assert (a.iterations, a.message, a.converged, a.work) == (
        b.iterations, b.message, b.converged, b.work)


@pytest.mark.parametrize("free_work", ["default", "none"])
@pytest.mark.parametrize(("method", "model_seed", "shape", "kw"), CASES)
def test_result_does_not_depend_on_the_clock(monkeypatch, method, model_seed, shape, kw,
                                             free_work):
    if free_work == "none":
        # no free work: the work-share rule decides every policy-graph step from the start
        monkeypatch.setattr(work, "PG_FREE_WORK", 0.0)
    pomdp = _pomdp(model_seed, *shape)
    ref = solve(pomdp, method=method, time_limit=TIME_LIMIT, timer=time.perf_counter, **kw)
    assert "time" not in ref.message
    clock = ErraticClock(TIME_LIMIT, seed=model_seed)
    res = solve(pomdp, method=method, time_limit=TIME_LIMIT, timer=clock, **kw)
    assert clock.calls > 2 * res.iterations  # the solver did read the erratic clock
    assert res.elapsed > 1.0  # ... and saw it jump far past any "first second" of a real clock
    _same(ref, res)


def test_work_share_rule_skips_some_policy_graph_steps(monkeypatch):
    """The share rule is exercised (without free work, some policy-graph steps are skipped),
    so the test above covers both of its outcomes."""
    monkeypatch.setattr(work, "PG_FREE_WORK", 0.0)
    calls = []
    orig = pointbased.policy_graph_step

    def counting(k, al, B):
        calls.append(al.work)
        return orig(k, al, B)

    monkeypatch.setattr(pointbased, "policy_graph_step", counting)
    res = solve(_pomdp(4, 5, 3, 3), method="perseus", time_limit=TIME_LIMIT, max_iter=12,
                n_beliefs=120)
    assert 0 < len(calls) < res.iterations
