"""Fixed costs of a solve that depend on the problem's size: the dense/sparse choice of the
discounted systems (the fast informed bound's policy iteration) and the size of HSVI's burst.
Each cheaper path must give the same numbers as the path it replaces."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from samdp import random_models
from samdp.pomdp import bounds, hsvi, linsolve
from samdp.pomdp.hsvi import HSVIOptions
from samdp.pomdp.linsolve import solve_discounted
from samdp.pomdp.solvers import solve


def _stochastic(n: int, fill: float, seed: int) -> sp.csr_matrix:
    rng = np.random.default_rng(seed)
    M = rng.random((n, n)) * (rng.random((n, n)) < fill)
    M[np.arange(n), rng.integers(n, size=n)] += 0.1
    M /= M.sum(axis=1, keepdims=True)
    return sp.csr_matrix(M)


@pytest.mark.parametrize(("fill", "way"), [(0.2, "dense"), (0.005, "splu")])
def test_filled_systems_up_to_dense_fill_max_are_solved_densely(fill, way):
    n = linsolve.DENSE_MAX + 200
    M = _stochastic(n, fill, 0)
    r = np.random.default_rng(1).normal(size=n)
    x, rep = solve_discounted(M, r, 0.99)
    assert rep.method == way
    y, _ = solve_discounted(M, r, 0.99, method="splu" if way == "dense" else "dense")
    assert np.abs(x - y).max() <= 1e-9 * (1 + np.abs(y).max())
    assert rep.error <= 1e-8 * (1 + np.abs(x).max())


def test_fast_informed_bound_dense_path_equals_sparse_path(monkeypatch):
    p = random_models.random_pomdp(60, 8, 12, gamma=0.95, sparsity=0.8, observation_power=3,
                                   seed=3)  # A * S = 480 > DENSE_MAX, noisy observations
    dense = bounds.fast_informed_bound(p, tol=1e-9)
    monkeypatch.setattr(bounds, "DENSE_FILL_MAX", 0)
    monkeypatch.setattr(linsolve, "DENSE_FILL_MAX", 0)
    sparse = bounds.fast_informed_bound(p, tol=1e-9)
    assert np.abs(dense.vectors - sparse.vectors).max() <= 1e-8 * (1 + np.abs(sparse.vectors).max())
    # and it is an upper bound: above every blind policy's value
    assert (dense.vectors.max(axis=0) >= bounds.blind_lower_bound(p).vectors.max(axis=0) - 1e-9).all()


@pytest.mark.parametrize(("A", "O", "n"), [(2, 3, 300), (10, 31, HSVIOptions().burst_successors // 310)])
def test_burst_size_from_actions_and_observations(monkeypatch, A, O, n):
    seen = []
    orig = hsvi.collect_beliefs

    def collect(k, n_beliefs, seed=0):
        seen.append(n_beliefs)
        return orig(k, n_beliefs, seed=seed)

    monkeypatch.setattr(hsvi, "collect_beliefs", collect)
    p = random_models.random_pomdp(6, A, O, gamma=0.9, sparsity=0.3, observation_power=3, seed=0)
    res = solve(p, max_iter=2, time_limit=1e4)
    assert seen == [n]
    assert res.lower_bound <= res.upper_bound
