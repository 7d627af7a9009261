"""Tests of samdp.pomdp.solvers: valid bounds, against brute force and a known optimum."""

from __future__ import annotations

import dataclasses
import functools
import itertools
import os
import warnings
from pathlib import Path

import numpy as np
import pytest
from brute import pomdp_horizon_value, pomdp_value_interval
from tiger_model import tiger

from samdp import random_models
from samdp.pomdp.model import TabularPOMDP
from samdp.pomdp.solvers import SOLVERS, solve

# Tiger (Kaelbling, Littman, Cassandra 1998) at gamma 0.95: optimal value at the uniform belief is
# 19.37 (checked by POMDPs.jl's NativeSARSOP test suite); SARSOP's converged bounds on this file,
# ../shared/reference/sarsop-bounds.csv, bracket it as [19.3711, 19.3721].
TIGER_LO, TIGER_HI = 19.3711, 19.3721


def random_pomdp(seed: int, S=3, A=2, O=2, gamma=0.6, sparsity=0.3) -> TabularPOMDP:
    return random_models.random_pomdp(S, A, O, gamma=gamma, sparsity=sparsity,
                                      observation_power=3, seed=seed)


@pytest.mark.parametrize("method", SOLVERS)
def test_tiger_brackets_known_optimum(method):
    res = solve(tiger(), method=method, time_limit=1.0, target_gap=1e-3)
    assert res.lower_bound <= TIGER_HI + 1e-9
    assert res.upper_bound >= TIGER_LO - 1e-9
    assert res.lower_bound >= TIGER_LO - 0.01  # every method finds the optimal policy here


def test_hsvi_closes_the_gap_on_tiger():
    res = solve(tiger(), method="hsvi", time_limit=10.0, target_gap=1e-3)
    assert res.converged, res.message
    assert res.upper_bound - res.lower_bound <= 1e-3
    assert TIGER_LO - 1e-3 <= res.lower_bound <= TIGER_HI
    assert TIGER_LO <= res.upper_bound <= TIGER_HI + 1e-3


@functools.cache
def _case(seed: int):
    pomdp = random_pomdp(seed, gamma=0.5)
    return pomdp, pomdp_value_interval(pomdp, H=7)


@pytest.mark.parametrize("method", SOLVERS)
@pytest.mark.parametrize("seed", range(6))
def test_bounds_contain_brute_force_optimum(method, seed):
    pomdp, (lo_star, hi_star) = _case(seed)
    res = solve(pomdp, method=method, time_limit=0.4, target_gap=1e-4)
    assert res.lower_bound <= res.upper_bound + 1e-12
    assert res.lower_bound <= hi_star + 1e-9  # lower bound never above the optimum
    assert res.upper_bound >= lo_star - 1e-9  # upper bound never below it
    # and the bounds are informative: the lower bound is near the optimum
    assert res.lower_bound >= lo_star - 0.05 * (1 + abs(lo_star))


@pytest.mark.parametrize("seed", range(4))
def test_hsvi_gap_shrinks_on_random_pomdps(seed):
    pomdp = random_pomdp(seed, S=4, A=3, O=3, gamma=0.8)
    res = solve(pomdp, method="hsvi", time_limit=1.5, target_gap=1e-3)
    H = res.history
    assert H[-1, 2] - H[-1, 1] <= max(0.25 * (H[0, 2] - H[0, 1]), 1e-9)
    assert res.lower_bound <= res.upper_bound + 1e-12


@pytest.mark.parametrize("gamma", [1.0, 0.9])
@pytest.mark.parametrize("seed", range(4))
def test_finite_horizon_equals_enumeration(gamma, seed):
    pomdp = random_pomdp(seed, gamma=gamma)
    for H in (1, 3, 5):
        res = solve(pomdp, horizon=H)
        exact = pomdp_horizon_value(pomdp, H)
        assert res.lower_bound == pytest.approx(exact, abs=1e-9)
        assert res.upper_bound == pytest.approx(exact, abs=1e-9)


def test_finite_horizon_tiger_hand_value():
    # gamma = 1, H = 3: listen twice, open when the two observations agree:
    # -2 + 0.745 * (10 * 0.9698 - 100 * 0.0302) + 0.255 * (-1) = 2.72 (computed by hand).
    res = solve(tiger(1.0), horizon=3)
    assert res.lower_bound == pytest.approx(2.72, abs=1e-9)


def test_gamma_one_needs_a_horizon():
    for m in SOLVERS:
        with pytest.raises(ValueError, match="gamma"):
            solve(tiger(1.0), method=m)
    with pytest.raises(ValueError, match="horizon"):
        solve(tiger(1.0), method="hsvi")


def test_bad_arguments():
    with pytest.raises(ValueError, match="unknown solver 'sarsop-ish'"):
        solve(tiger(), method="sarsop-ish")
    with pytest.raises(ValueError, match="time_limit"):
        solve(tiger(), time_limit=0)
    with pytest.raises(ValueError, match="horizon"):
        solve(tiger(), horizon=0)


@pytest.mark.parametrize("method", SOLVERS)
def test_result_is_frozen_and_history_monotone(method):
    res = solve(random_pomdp(3, S=4, A=3, O=3, gamma=0.9), method=method, time_limit=1.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.lower_bound = 0.0
    H = res.history
    assert H.ndim == 2 and H.shape[1] == 3 and H.shape[0] == res.iterations + 1
    assert np.all(np.diff(H[:, 0]) >= 0)
    assert np.all(np.diff(H[:, 1]) >= -1e-12)
    assert np.all(np.diff(H[:, 2]) <= 1e-12)
    assert H[-1, 1] == pytest.approx(res.lower_bound)
    K = res.alpha_vectors.shape[0]
    assert res.actions.shape == (K,)
    # the lower bound is the value of the alpha vectors at b0
    assert res.value(res._b0) == pytest.approx(res.lower_bound)


def test_perseus_is_seeded():
    p = random_pomdp(5, S=5, A=3, O=3, gamma=0.9)
    a = solve(p, method="perseus", max_iter=5, time_limit=100, seed=3)
    b = solve(p, method="perseus", max_iter=5, time_limit=100, seed=3)
    np.testing.assert_array_equal(a.alpha_vectors, b.alpha_vectors)


def test_progress_callback_and_time_limit():
    seen = []
    res = solve(random_pomdp(1, S=6, A=3, O=3, gamma=0.95), method="hsvi", time_limit=0.3,
                target_gap=0.0, progress=seen.append)
    assert len(seen) == res.iterations
    assert res.elapsed < 3.0
    assert not res.converged and "time" in res.message


# ---------------------------------------------------------------- shared benchmark files
def _shared() -> Path:
    env = os.environ.get("SAMDP_SHARED")
    return Path(env) if env else Path(__file__).resolve().parents[2] / ".." / "shared"


FILES = sorted(p.name for p in (_shared() / "pomdp-files").glob("*")) if (
    _shared() / "pomdp-files"
).is_dir() else []


@pytest.mark.skipif(not FILES, reason="shared pomdp-files not found (set SAMDP_SHARED)")
@pytest.mark.parametrize("name", FILES)
def test_bounds_ordered_on_shared_files(name):
    from samdp.pomdp.fileformat import read_pomdp

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        pomdp = read_pomdp(_shared() / "pomdp-files" / name, repair=name.startswith("mini-hall2"))
    res = solve(pomdp, method="hsvi", time_limit=0.5)
    assert res.lower_bound <= res.upper_bound + 1e-9
    if name.startswith("tiger.95"):
        assert res.lower_bound <= TIGER_HI and res.upper_bound >= TIGER_LO


_ = itertools
