"""Solvers against brute-force enumeration of all deterministic policies."""

import numpy as np
import pytest
import scipy.sparse as sp
from brute import brute_optimal_values, dense_model, values_of_effective_policies
from hypothesis import example, given, settings
from hypothesis import strategies as st

from samdp import TabularMDP, evaluate_policy, policy_iteration, value_iteration
from samdp.random_models import random_mdp, random_policy

seeds = st.integers(0, 2**32 - 1)


@settings(max_examples=200, deadline=None)
@given(seed=seeds, S=st.integers(1, 6), A=st.integers(1, 3), gamma=st.floats(0.0, 0.97),
       sparse=st.booleans(), per_transition=st.booleans())
# the span bound reached tol while the certified bound was a hair above it (declared a
# precision limit at a tol that float64 certifies easily)
@example(seed=38469, S=5, A=3, gamma=0.9699999999999999, sparse=False, per_transition=False)
def test_vi_equals_pi_equals_enumeration(seed, S, A, gamma, sparse, per_transition):
    rng = np.random.default_rng(seed)
    k = int(rng.integers(1, S + 1))
    mdp = random_mdp(S, A, n_successors=k, gamma=gamma, sparse=sparse and not per_transition,
                     reward_per_transition=per_transition and not sparse, seed=rng)
    v_star = brute_optimal_values(mdp)
    vi = value_iteration(mdp, tol=1e-10)
    pi = policy_iteration(mdp)
    assert vi.converged and pi.converged
    assert np.abs(vi.values - v_star).max() <= 1e-9
    assert np.abs(pi.values - v_star).max() <= 1e-8
    # the greedy policies are optimal too
    P, R = dense_model(mdp)
    for pol in (vi.policy, pi.policy):
        onehot = np.eye(A)[pol][None]
        assert np.abs(values_of_effective_policies(P, R, gamma, onehot)[0] - v_star).max() <= 1e-8
    assert vi.q_values.shape == (S, A) and pi.policy.shape == (S,)


@settings(max_examples=100, deadline=None)
@given(seed=seeds, S=st.integers(1, 6), A=st.integers(1, 4), deterministic=st.booleans())
def test_evaluate_policy_matches_dense_solve(seed, S, A, deterministic):
    rng = np.random.default_rng(seed)
    mdp = random_mdp(S, A, gamma=0.9, seed=rng)
    pol = random_policy(S, A, deterministic=deterministic, seed=rng)
    P, R = dense_model(mdp)
    mat = np.eye(A)[pol] if deterministic else pol
    ref = values_of_effective_policies(P, R, mdp.gamma, mat[None])[0]
    assert np.allclose(evaluate_policy(mdp, pol), ref, atol=1e-10)


def test_vi_error_guarantee_is_honest():
    # With a loose tol, VI must still be within tol of V* (span-bound midpoint).
    for seed in range(20):
        mdp = random_mdp(30, 3, n_successors=5, gamma=0.99, seed=seed)
        v_star = policy_iteration(mdp).values
        for tol in (1e-1, 1e-3, 1e-6):
            res = value_iteration(mdp, tol=tol)
            assert res.converged
            assert np.abs(res.values - v_star).max() <= tol * (1 + 1e-9)
            assert res.error_bound <= tol


def test_vi_reports_nonconvergence():
    mdp = random_mdp(20, 2, gamma=0.99, seed=0)
    res = value_iteration(mdp, tol=1e-12, max_iter=3)
    assert not res.converged and res.iterations == 3
    assert "max_iter" in res.message


def test_large_sparse_matches_between_methods():
    # S large enough to take the Krylov path of policy evaluation.
    mdp = random_mdp(20_000, 3, n_successors=5, gamma=0.95, sparse=True, seed=1)
    pi = policy_iteration(mdp)
    vi = value_iteration(mdp, tol=1e-9)
    assert pi.converged and vi.converged
    assert np.abs(pi.values - vi.values).max() <= 1e-8
    # Bellman optimality of PI's values
    assert np.abs(mdp.q_from_values(pi.values).max(axis=1) - pi.values).max() <= 1e-8


def test_action_mask_is_respected():
    rng = np.random.default_rng(3)
    S, A = 5, 3
    mdp0 = random_mdp(S, A, seed=rng)
    mask = rng.random((S, A)) < 0.6
    mask[np.arange(S), rng.integers(0, A, S)] = True
    # make the masked actions extremely attractive: a solver that ignores the mask would pick them
    R = np.where(mask, mdp0.expected_rewards, 1e6)
    mdp = TabularMDP(mdp0.transitions, R, 0.9, action_mask=mask)
    for res in (value_iteration(mdp), policy_iteration(mdp)):
        assert mask[np.arange(S), res.policy].all()
    # brute force over allowed deterministic policies only
    from brute import all_deterministic

    P, Rr = dense_model(mdp0)
    pols = all_deterministic(S, [np.flatnonzero(mask[s]) for s in range(S)])
    v_star = values_of_effective_policies(P, mdp0.expected_rewards, 0.9, np.eye(A)[pols]).max(0)
    assert np.allclose(policy_iteration(mdp).values, v_star, atol=1e-9)
    with pytest.raises(ValueError, match="not allowed"):
        bad = np.argwhere(~mask)[0]
        pol = policy_iteration(mdp).policy.copy()
        pol[bad[0]] = bad[1]
        evaluate_policy(mdp, pol)


def test_masked_rows_may_be_empty_in_sparse_form():
    P = sp.csr_matrix(np.array([[0.0, 1.0], [0.0, 0.0], [1.0, 0.0], [0.5, 0.5]]))
    mask = np.array([[True, False], [True, True]])
    mdp = TabularMDP(P, np.zeros((2, 2)), 0.5, action_mask=mask)
    assert policy_iteration(mdp).policy[0] == 0


@pytest.mark.parametrize("n_successors", [1, 3])
def test_iterative_evaluation_matches_direct(monkeypatch, n_successors):
    # n_successors=1: a deterministic, slowly mixing chain (many iterations of the bounded method)
    import samdp.dynamic_programming as solve_mod

    mdp = random_mdp(1500, 2, n_successors=n_successors, gamma=0.99, sparse=True, seed=4)
    pol = random_policy(1500, 2, deterministic=False, seed=5)
    direct = evaluate_policy(mdp, pol)
    monkeypatch.setattr(solve_mod, "DIRECT_SOLVE_MAX_STATES", 0)
    iterative = evaluate_policy(mdp, pol)
    scale = np.abs(mdp.expected_rewards).max() / (1 - mdp.gamma)
    assert np.abs(direct - iterative).max() <= 1e-11 * scale


def test_to_json_has_the_basic_fields_of_every_solver_result():
    import json

    mdp = random_mdp(5, 2, gamma=0.9, seed=3)
    for res in (value_iteration(mdp), policy_iteration(mdp)):
        d = json.loads(json.dumps(res.to_json(), allow_nan=False))
        assert {"status", "converged", "message", "iterations", "elapsed"} <= set(d)
        assert d["status"] == res.status and d["values"] == res.values.tolist()
        assert d["policy"] == res.policy.tolist() and d["error_bound"] == res.error_bound
