"""SA-MDP evaluation and Lemma 1 against brute force over all deterministic adversaries."""

import numpy as np
import pytest
from brute import brute_attacked_values, dense_model
from hypothesis import given, settings
from hypothesis import strategies as st

from samdp import SAMDP, TabularMDP, as_policy_matrix, policy_iteration
from samdp.random_models import random_adversary, random_policy, random_samdp

seeds = st.integers(0, 2**32 - 1)


@settings(max_examples=250, deadline=None)
@given(seed=seeds, S=st.integers(1, 6), A=st.integers(1, 3), deterministic=st.booleans(),
       method=st.sampled_from(["policy_iteration", "value_iteration"]),
       include_self=st.sampled_from([None, True]))
def test_optimal_adversary_is_brute_force_minimum(seed, S, A, deterministic, method, include_self):
    rng = np.random.default_rng(seed)
    m = random_samdp(S, A, include_self=include_self, gamma=float(rng.uniform(0, 0.95)), seed=rng)
    pol = random_policy(S, A, deterministic=deterministic, seed=rng)
    res = m.optimal_adversary(pol, method=method)
    all_vals = brute_attacked_values(m, as_policy_matrix(pol, S, A))  # (K, S)
    worst = all_vals.min(axis=0)
    # optimal adversary attains the componentwise minimum of all deterministic adversaries
    assert np.abs(res.agent_values - worst).max() <= 1e-8
    assert np.abs(res.agent_values + res.adversary_values).max() <= 1e-8
    assert m.allowed[np.arange(S), res.adversary].all()
    # and the result is the true value of the adversary it returns
    assert np.allclose(m.evaluate(pol, res.adversary), res.agent_values, atol=1e-10)
    # no stochastic adversary does better
    for _ in range(5):
        nu = random_adversary(m, deterministic=False, seed=rng)
        assert (m.evaluate(pol, nu) >= res.agent_values - 1e-9).all()


@settings(max_examples=100, deadline=None)
@given(seed=seeds, S=st.integers(1, 6), A=st.integers(1, 3))
def test_evaluate_matches_independent_formula(seed, S, A):
    rng = np.random.default_rng(seed)
    m = random_samdp(S, A, seed=rng)
    pol = random_policy(S, A, deterministic=False, seed=rng)
    nu = random_adversary(m, deterministic=False, seed=rng)
    P, R = dense_model(m.mdp)
    # direct definition: at true s, a ~ sum_shat nu[s,shat] pi[shat,a]
    pe = np.einsum("sh,ha->sa", nu, pol)
    P_pi = np.einsum("sa,sat->st", pe, P)
    v = np.linalg.solve(np.eye(S) - m.mdp.gamma * P_pi, (pe * R).sum(1))
    assert np.allclose(m.evaluate(pol, nu), v, atol=1e-10)


def _rollouts(m: SAMDP, pol, nu, s0, n, horizon, rng):
    P, R_sas = dense_model(m.mdp)
    S, A = R_sas.shape
    pol_m = as_policy_matrix(pol, S, A)
    nu_m = m._adversary_matrix(nu)
    returns = np.zeros(n)
    s = np.full(n, s0)
    disc = 1.0
    cumP = P.cumsum(axis=2)
    cum_nu = nu_m.cumsum(axis=1)
    cum_pi = pol_m.cumsum(axis=1)
    for _ in range(horizon):
        s_hat = np.minimum((rng.random(n)[:, None] > cum_nu[s]).sum(1), S - 1)
        a = np.minimum((rng.random(n)[:, None] > cum_pi[s_hat]).sum(1), A - 1)
        returns += disc * R_sas[s, a]
        s = np.minimum((rng.random(n)[:, None] > cumP[s, a]).sum(1), S - 1)
        disc *= m.mdp.gamma
    return returns


def test_evaluate_agrees_with_monte_carlo():
    rng = np.random.default_rng(0)
    failures = 0
    for trial in range(12):
        m = random_samdp(5, 3, gamma=0.8, seed=trial)
        pol = random_policy(5, 3, deterministic=trial % 2 == 0, seed=rng)
        nu = random_adversary(m, deterministic=trial % 3 == 0, seed=rng)
        v = m.evaluate(pol, nu)
        s0 = trial % 5
        ret = _rollouts(m, pol, nu, s0, 20000, 120, rng)  # 0.8^120 ~ 2e-12: truncation negligible
        se = ret.std(ddof=1) / np.sqrt(ret.size)
        failures += abs(ret.mean() - v[s0]) > 3 * se
    # each check fails with prob ~0.27%; allow one in twelve
    assert failures <= 1


def test_adversary_mdp_structure():
    m = random_samdp(4, 2, seed=5)
    pol = random_policy(4, 2, deterministic=False, seed=6)
    adv = m.adversary_mdp(pol)
    assert isinstance(adv, TabularMDP)
    assert adv.n_states == 4 and adv.n_actions == 4
    assert (adv.action_mask == m.allowed).all()
    P, R = dense_model(m.mdp)
    Ph = adv.transitions_dense()
    for s in range(4):
        for sh in np.flatnonzero(m.allowed[s]):
            assert np.allclose(Ph[s, sh], pol[sh] @ P[s])
            assert np.isclose(adv.expected_rewards[s, sh], -(pol[sh] * R[s]).sum())
        for sh in np.flatnonzero(~m.allowed[s]):
            assert np.all(Ph[s, sh] == 0)


def test_masked_adversary_cannot_pick_outside_even_if_tempting():
    # A state where the only allowed perturbation is harmless, and a forbidden one is terrible
    # for the agent: the solver must keep to B(s).
    P = np.zeros((2, 2, 2))
    P[:, 0, 0] = 1.0
    P[:, 1, 1] = 1.0
    R = np.array([[1.0, -100.0], [1.0, -100.0]])
    mdp = TabularMDP(P, R, 0.9)
    m = SAMDP(mdp, [[0], [1]])  # no perturbation possible
    pol = np.array([0, 1])  # in state 1 the agent would take the terrible action
    res = m.optimal_adversary(pol)
    assert (res.adversary == [0, 1]).all()
    nat = policy_iteration(mdp)
    assert np.isclose(res.agent_values[0], 10.0)
    assert nat.values[0] >= res.agent_values[0]


def test_the_method_passes_solver_arguments_through():
    m = random_samdp(4, 2, gamma=0.9, seed=3)
    pol = random_policy(4, 2, seed=4)
    loose = m.optimal_adversary(pol, method="value_iteration", tol=1e-2, max_iter=3)
    tight = m.optimal_adversary(pol, method="value_iteration", tol=1e-12)
    assert loose.solver.iterations <= 3 < tight.solver.iterations


def test_a_solver_argument_that_does_not_fit_is_refused():
    m = random_samdp(3, 2, gamma=0.9, seed=1)
    pol = random_policy(3, 2, seed=2)
    with pytest.raises(ValueError, match="policy_iteration takes no argument 'tol'.*its "
                                         "arguments: policy0, max_iter"):
        m.optimal_adversary(pol, tol=1e-3)
    with pytest.raises(ValueError, match="did you mean max_iter"):
        m.optimal_adversary(pol, method="value_iteration", max_itr=3)
    # the defaults live in samdp.adversary.optimal_adversary alone
    from samdp.adversary import optimal_adversary

    a, b = m.optimal_adversary(pol), optimal_adversary(m, pol)
    assert np.array_equal(a.adversary, b.adversary) and a.solver.message == b.solver.message
