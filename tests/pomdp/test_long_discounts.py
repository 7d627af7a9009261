"""HSVI at long discounts with large rewards (trial depth from the problem's numbers), and the
solver's BLAS thread limit.

The exact references are by enumeration, no solver code: a fully observable POMDP's value is the
MDP's optimum over all deterministic policies (after the first, unobserved step from b0), and a
controller's value is that of a finite linear system.
"""

from __future__ import annotations

import numpy as np
import pytest
from brute import brute_optimal_values

from samdp import random_models
from samdp.mdp import TabularMDP
from samdp.pomdp import hsvi
from samdp.pomdp.compiled import compile_pomdp
from samdp.pomdp.hsvi import HSVIOptions, trial_depth
from samdp.pomdp.model import TabularPOMDP
from samdp.pomdp.solvers import solve


def _scaled(seed: int, S: int, A: int, O: int, gamma: float, scale: float) -> TabularPOMDP:
    p = random_models.random_pomdp(S, A, O, gamma=gamma, sparsity=0.3, observation_power=3,
                                   seed=seed)
    return TabularPOMDP(p.transitions_dense(), p.observations_dense(), scale * np.asarray(p.R),
                        gamma, p.initial_belief)


def _fully_observable(seed: int, S: int, A: int, gamma: float, scale: float):
    """A POMDP whose observation is the next state, and its exact value at b0 (enumeration)."""
    p = _scaled(seed, S, A, 2, gamma, scale)
    T, R = p.transitions_dense(), np.asarray(p.R)
    Z = np.zeros((S, A, S))
    Z[np.arange(S), :, np.arange(S)] = 1.0
    pomdp = TabularPOMDP(T, Z, R, gamma, p.initial_belief)
    v = brute_optimal_values(TabularMDP(T, R, gamma))  # (S,) optimum over all policies
    b0 = p.initial_belief
    q0 = b0 @ R + gamma * np.einsum("s,sat,t->a", b0, T, v)  # first step unobserved
    return pomdp, float(q0.max())


def test_trial_depth_is_hsvi_bound_from_discount_and_reward_range():
    for gamma in (0.5, 0.95, 0.999):
        k = compile_pomdp(_scaled(0, 4, 2, 3, gamma, 100.0))
        width = float(k.R.max() - k.R.min()) / (1 - gamma)
        for eps in (1e-3, 1.0, 0.3 * width):
            d = trial_depth(k, eps, HSVIOptions())
            # the smallest depth t with width * gamma^t <= eps (float slack of one step)
            t = int(np.ceil(np.log(width / eps) / np.log(1 / gamma)))
            assert d == t
            assert width * gamma**d <= eps * (1 + 1e-9)
            assert d == 1 or width * gamma ** (d - 2) > eps
    k = compile_pomdp(_scaled(0, 4, 2, 3, 0.999, 100.0))
    assert trial_depth(k, 1e-3, HSVIOptions()) > 250  # the former fixed cap
    assert trial_depth(k, 1e-3, HSVIOptions(max_depth=7)) == 7
    # the memory cap: depth * A * O * S * 8 bytes of successor beliefs
    assert trial_depth(k, 1e-3, HSVIOptions(trial_memory=8 * 2 * 3 * 4 * 10)) == 10
    assert trial_depth(k, 10 * float(k.R.max() - k.R.min()) / 1e-3, HSVIOptions()) == 1
    flat = TabularPOMDP(np.full((2, 1, 2), 0.5), np.full((2, 1, 1), 1.0), np.ones((2, 1)), 0.999,
                        np.array([0.5, 0.5]))
    assert trial_depth(compile_pomdp(flat), 1e-3, HSVIOptions()) == 1  # no gap to close


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("gamma", [0.99, 0.999])
def test_bounds_contain_exact_value_at_long_discounts(seed, gamma):
    pomdp, v_star = _fully_observable(seed, S=4, A=2, gamma=gamma, scale=100.0)
    res = solve(pomdp, time_limit=2.0, target_gap=1e-3 * abs(v_star))
    tol = 1e-9 * (1 + abs(v_star))
    assert res.lower_bound <= v_star + tol <= res.upper_bound + 2 * tol
    assert res.lower_bound >= v_star - 1e-3 * abs(v_star) - 1e-6  # the optimum is found
    fv = res.fsc().value(pomdp)
    assert res.lower_bound - 1e-6 * (1 + abs(v_star)) <= fv <= v_star + tol


@pytest.mark.parametrize("seed", range(3))
def test_controller_value_within_bounds_partially_observable(seed):
    pomdp = _scaled(seed, 5, 3, 3, 0.999, 100.0)
    depths = []
    orig = hsvi._HSVI.trial

    def trial(self, eps):
        d = orig(self, eps)
        depths.append((d, trial_depth(self.k, eps, self.o)))
        return d

    mp = pytest.MonkeyPatch()
    mp.setattr(hsvi._HSVI, "trial", trial)
    try:
        res = solve(pomdp, max_iter=12, time_limit=1e4)
    finally:
        mp.undo()
    assert depths and all(d <= cap for d, cap in depths)
    fv = res.fsc("plans").value(pomdp)
    span = 1 + abs(res.lower_bound)
    assert res.lower_bound - 1e-6 * span <= fv <= res.upper_bound + 1e-9 * span
    assert abs(fv - res.lower_bound) <= 1e-6 * span  # the plan graph's value is the lower bound


def test_seeded_long_discount_solves_are_deterministic():
    pomdp = _scaled(1, 6, 3, 3, 0.999, 100.0)
    a = solve(pomdp, max_iter=8, time_limit=1e4)
    b = solve(pomdp, max_iter=8, time_limit=1e4)
    assert (a.lower_bound, a.upper_bound, a.work, a.iterations) == (
        b.lower_bound, b.upper_bound, b.work, b.iterations)
    assert np.array_equal(a.history[:, 1:], b.history[:, 1:])
    assert np.array_equal(a.alpha_vectors, b.alpha_vectors)


def test_blas_threads_limited_during_the_solve_and_restored():
    threadpoolctl = pytest.importorskip("threadpoolctl")

    def threads() -> list[int]:
        return [i["num_threads"] for i in threadpoolctl.threadpool_info() if i["user_api"] == "blas"]

    pomdp = _scaled(0, 4, 2, 3, 0.9, 1.0)
    with threadpoolctl.threadpool_limits(2, user_api="blas"):
        before = threads()
        seen: list[list[int]] = []
        solve(pomdp, max_iter=3, progress=lambda row: seen.append(threads()))
        assert seen and all(t == [1] * len(before) for t in seen)
        assert threads() == before  # restored
        seen.clear()
        solve(pomdp, max_iter=3, blas_threads=None, progress=lambda row: seen.append(threads()))
        assert seen and all(t == before for t in seen)  # left alone
    with pytest.raises(ValueError, match="blas_threads"):
        solve(pomdp, blas_threads=0)


def test_trials_round_a_cycle_skip_quiet_rounds_and_stay_valid():
    """Deterministic cycle, observed state, discount 0.999: trials go round the same beliefs;
    the way up skips rounds that change no bound, and the bounds still hold the exact value."""
    S, A, gamma = 4, 2, 0.999
    T = np.zeros((S, A, S))
    T[np.arange(S), 0, (np.arange(S) + 1) % S] = 1.0  # step
    T[np.arange(S), 1, (np.arange(S) + 2) % S] = 1.0  # jump
    R = -np.ones((S, A))
    R[0, 0] = R[1, 1] = R[3, 0] = 10.0  # best: the cycle 0 -> 1 -> 3 -> 0, no blind policy
    Z = np.zeros((S, A, S))
    Z[np.arange(S), :, np.arange(S)] = 1.0
    b0 = np.eye(S)[0]
    pomdp = TabularPOMDP(T, Z, R, gamma, b0)
    v_star = float(brute_optimal_values(TabularMDP(T, R, gamma)) @ b0)
    counts = {"updates": 0, "depth": 0}
    up, tr = hsvi._HSVI.update, hsvi._HSVI.trial

    def update(self, *a, **kw):
        counts["updates"] += 1
        return up(self, *a, **kw)

    def trial(self, eps):
        d = tr(self, eps)
        counts["depth"] += d
        return d

    mp = pytest.MonkeyPatch()
    mp.setattr(hsvi._HSVI, "update", update)
    mp.setattr(hsvi._HSVI, "trial", trial)
    try:
        res = solve(pomdp, max_iter=6, time_limit=1e4, target_gap=1e-6,
                    options=HSVIOptions(burst_rounds=0))
    finally:
        mp.undo()
    tol = 1e-9 * (1 + abs(v_star))
    assert res.lower_bound <= v_star + tol <= res.upper_bound + 2 * tol
    assert counts["depth"] > 4 * S  # trials went round the cycle
    assert counts["updates"] < counts["depth"]  # and quiet rounds were skipped on the way up
