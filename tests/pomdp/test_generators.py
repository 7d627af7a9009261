"""Generated benchmark POMDPs: sizes of the published models, valid rows, a hand-derived value,
and a sparse .pomdp round trip of a 12,545-state RockSample in seconds."""

from __future__ import annotations

import time
import tracemalloc

import numpy as np
import pytest

from samdp.pomdp import read_pomdp, solve, write_pomdp
from samdp.pomdp.generators import noisy_maze, rocksample, tag


def _rows_sum_to_one(p):
    T, Z = p.transition_matrix, p.observations
    np.testing.assert_allclose(np.asarray(T.sum(axis=1)).ravel(), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.asarray(Z.sum(axis=1)).ravel(), 1.0, atol=1e-12)
    assert p.initial_belief.sum() == pytest.approx(1.0)


@pytest.mark.parametrize("n,k,S", [(1, 1, 3), (4, 4, 257), (7, 8, 12545)])
def test_rocksample_sizes(n, k, S):
    p = rocksample(n, k)
    assert (p.n_states, p.n_actions, p.n_observations) == (S, 5 + k, 2)
    assert p.is_sparse
    _rows_sum_to_one(p)
    # deterministic motion: one successor per (s, a)
    assert p.transition_matrix.nnz == S * (5 + k)
    # the start: rover at (0, n // 2), 2^k equally likely rock configurations
    assert np.count_nonzero(p.initial_belief) == 2**k


def test_rocksample_1_1_value_by_hand():
    """One cell with one rock: check (perfect at distance 0), sample if good, then exit east.
    V = gamma * (0.5 * (10 + 10 gamma) + 0.5 * 10) = gamma (10 + 5 gamma), better than exiting
    at once (10) or sampling blind (0 + 10 gamma)."""
    g = 0.95
    res = solve(rocksample(1, 1, gamma=g), time_limit=10, target_gap=1e-9)
    assert res.lower_bound <= g * (10 + 5 * g) <= res.upper_bound
    assert res.gap < 1e-6


def test_rocksample_check_is_noisier_far_away():
    p = rocksample(7, 8)
    k = 8
    check1 = 5  # rock 1 at (2, 0)
    # rover at (2, 0) (on the rock) vs (6, 6), rock 1 good (mask bit 0)
    near = (2 * 7 + 0) * 2**k + 1
    far = (6 * 7 + 6) * 2**k + 1
    Z = p.observations
    A = p.n_actions
    assert Z[near * A + check1, 0] == pytest.approx(1.0)
    eta = 2 ** (-np.hypot(4, 6) / 20)
    assert Z[far * A + check1, 0] == pytest.approx((1 + eta) / 2)


def test_tag_sizes_and_structure():
    p = tag()
    assert (p.n_states, p.n_actions, p.n_observations) == (870, 5, 30)
    _rows_sum_to_one(p)
    R = p.R
    assert set(np.unique(R)) == {-10.0, -1.0, 0.0, 10.0}
    assert (R[:, 4] == 10.0).sum() == 29  # tagging succeeds in the 29 same-cell states
    # the observation is the robot's cell unless the opponent shares it
    Z = p.observations.toarray().reshape(870, 5, 30)
    assert Z[0 * 30 + 5, 0, 0] == 1.0 and Z[0 * 30 + 0, 0, 29] == 1.0


def test_tag_lower_bound_is_a_policy_value():
    p = tag()
    res = solve(p, time_limit=3)
    assert -20.0 < res.lower_bound <= res.upper_bound
    assert res.fsc().value(p) >= res.lower_bound - 1e-6


@pytest.mark.parametrize("size,gamma", [(4, 0.9), (8, 0.99)])
def test_noisy_maze(size, gamma):
    p = noisy_maze(size, gamma=gamma, seed=1)
    assert p.n_actions == 4 and p.n_observations == 16 and p.gamma == gamma
    assert 2 <= p.n_states <= size * size
    _rows_sum_to_one(p)
    with pytest.raises(ValueError, match="size"):
        noisy_maze(1)


def test_noiseless_sensor_reads_the_walls():
    p = noisy_maze(5, sensor_noise=0.0, wall_prob=0.0)
    Z = p.observations.toarray()
    assert np.all(Z.max(axis=1) == 1.0)  # one observation per reached cell


def test_large_rocksample_file_reads_fast(tmp_path):
    p = rocksample(7, 8)
    f = tmp_path / "rs78.pomdp"
    write_pomdp(p, f)
    t = time.process_time()
    q = read_pomdp(f)
    elapsed = time.process_time() - t
    assert q.is_sparse and q.n_states == 12545
    assert (q.transition_matrix != p.transition_matrix).nnz == 0
    assert (q.observations != p.observations).nnz == 0
    np.testing.assert_array_equal(q.R, p.R)
    assert elapsed < 60, elapsed  # about 15 s on a loaded 2-core machine


def test_reader_memory_follows_the_nonzeros(tmp_path):
    """RockSample(5, 5): 801 states, 10 actions; dense (A, S, S) transitions would take 51 MB,
    the file has about 20 k nonzeros."""
    p = rocksample(5, 5)
    f = tmp_path / "rs55.pomdp"
    write_pomdp(p, f)
    tracemalloc.start()
    q = read_pomdp(f)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert q.is_sparse
    assert peak < 40e6, peak  # the token list of the 0.8 MB file is most of it (~25 MB)
