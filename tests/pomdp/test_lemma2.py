"""Lemma 2: with the adversary fixed, the agent's POMDP reproduces ``SAMDP.evaluate``.

The POMDP values are computed here by our own linear solve over (true state, last observation)
pairs, with standard POMDP timing (act, move to s', observe o ~ Z[s', a]) plus the explicit first
observation of lemma2's convention -- independently of any FSC or solver code.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from brute import dense_model, lemma2_horizon_value, lemma2_value_interval

from samdp import SAMDP, TabularMDP
from samdp.pomdp import (
    AgentPOMDP,
    FiniteStateController,
    TabularPOMDP,
    agent_pomdp,
    mixture_agent_pomdp,
    solve,
)
from samdp.random_models import random_adversary, random_policy, random_samdp
from samdp.robust import FiniteStateAdversary, evaluate_fsc, fsc_worst_case


def memoryless_values(agent: AgentPOMDP, pi_obs: np.ndarray) -> np.ndarray:
    """SA-MDP values (S,) of the memoryless policy ``pi_obs[o, a]`` on the agent POMDP.

    ``W[s, o]`` = value at true state s having just observed o (about to act):
    ``W[s, o] = sum_a pi[o, a] (R[s, a] + gamma sum_{s', o'} T[s, a, s'] Z[s', a, o'] W[s', o'])``
    and ``V[s] = sum_o P(o_0 = o | s) W[s, o]``.
    """
    P = agent.standard_timing_pomdp
    S, O = P.n_states, P.n_observations
    T = P.transitions_dense()
    Z = P.observations_dense()
    M = np.einsum("oa,sat,tap->sotp", pi_obs, T, Z).reshape(S * O, S * O)
    r = np.einsum("oa,sa->so", pi_obs, P.R).reshape(S * O)
    W = np.linalg.solve(np.eye(S * O) - P.gamma * M, r).reshape(S, O)
    return np.einsum("so,so->s", agent.first_observation_matrix, W)


def direct_samdp_values(samdp: SAMDP, pi: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """Textbook SA-MDP evaluation: V = (I - gamma P_eff)^-1 r_eff with pi_eff = nu @ pi."""
    mdp = samdp.mdp
    S, A = mdp.n_states, mdp.n_actions
    pi_m = np.eye(A)[pi] if pi.ndim == 1 else pi
    nu_m = np.eye(S)[nu] if nu.ndim == 1 else nu
    eff = nu_m @ pi_m
    T = mdp.transitions_dense()
    P_eff = np.einsum("sa,sat->st", eff, T)
    r_eff = np.einsum("sa,sa->s", eff, mdp.expected_rewards)
    return np.linalg.solve(np.eye(S) - mdp.gamma * P_eff, r_eff)


CASES = [(seed, det_pi, det_nu) for seed in range(75) for det_pi in (True, False)
         for det_nu in (True, False)]


@pytest.mark.parametrize("seed,det_pi,det_nu", CASES)
def test_memoryless_policy_value_equals_samdp_evaluate(seed, det_pi, det_nu):
    rng = np.random.default_rng(seed)
    S = int(rng.integers(1, 7))
    A = int(rng.integers(1, 4))
    gamma = float(rng.choice([0.0, 0.5, 0.9, 0.99]))
    samdp = random_samdp(S, A, seed=rng, gamma=gamma, sparse=bool(seed % 3 == 0))
    pi = random_policy(S, A, deterministic=det_pi, seed=rng)
    nu = random_adversary(samdp, deterministic=det_nu, seed=rng)
    agent = agent_pomdp(samdp, nu)
    pi_m = np.eye(A)[pi] if det_pi else pi
    V_pomdp = memoryless_values(agent, pi_m[agent.observation_states])
    V_samdp = samdp.evaluate(pi, nu)
    scale = 1.0 + np.abs(V_samdp).max()
    np.testing.assert_allclose(V_pomdp, V_samdp, rtol=0, atol=1e-9 * scale)
    V_direct = direct_samdp_values(samdp, pi, nu)
    np.testing.assert_allclose(V_direct, V_samdp, rtol=0, atol=1e-9 * scale)
    # through the SAMDP method, too
    agent2 = samdp.agent_pomdp(nu)
    assert agent2.standard_timing_pomdp.allclose(agent.standard_timing_pomdp)


def test_observations_are_union_of_supports_and_map_back():
    S = 5
    T = np.full((S, 2, S), 1.0 / S)
    mdp = TabularMDP(T, np.arange(2 * S, dtype=float).reshape(S, 2), 0.9,
                     state_names=[f"x{i}" for i in range(S)])
    allowed = np.eye(S, dtype=bool)
    allowed[0, 3] = allowed[1, 3] = True
    samdp = SAMDP(mdp, allowed)
    nu = np.array([3, 3, 2, 3, 4])  # states 0 and 1 are never shown
    agent = agent_pomdp(samdp, nu)
    np.testing.assert_array_equal(agent.observation_states, [2, 3, 4])
    assert agent.standard_timing_pomdp.n_observations == 3
    assert agent.standard_timing_pomdp.observation_names == ("x2", "x3", "x4")
    np.testing.assert_array_equal(agent.observation_of_state(), [-1, -1, 0, 1, 2])
    # deterministic adversary: observation at s' is the one for nu[s'], for every action
    for a in range(2):
        Z = agent.standard_timing_pomdp.Z(a)
        for s in range(S):
            assert Z[s, agent.observation_of_state()[nu[s]]] == 1.0
    np.testing.assert_allclose(agent.standard_timing_pomdp.initial_belief, np.full(S, 0.2))
    np.testing.assert_array_equal(agent.standard_timing_pomdp.R, mdp.expected_rewards)
    # stochastic adversary: only supports count
    nu2 = np.eye(S)
    nu2[0] = [0.5, 0, 0, 0.5, 0]
    agent2 = agent_pomdp(samdp, nu2, initial_belief=np.eye(S)[0])
    np.testing.assert_array_equal(agent2.observation_states, [0, 1, 2, 3, 4])
    np.testing.assert_allclose(agent2.first_observation_probabilities(), [0.5, 0, 0, 0.5, 0])
    post = agent2.first_observation_posteriors()
    np.testing.assert_allclose(post[0], np.eye(S)[0])
    np.testing.assert_allclose(post[1], 0.0)  # impossible first observation


def test_adversary_outside_perturbation_set_is_rejected():
    samdp = random_samdp(4, 2, set_size=1, include_self=True, seed=0)
    with pytest.raises(ValueError, match="adversary"):
        agent_pomdp(samdp, np.array([1, 1, 2, 3]))
    with pytest.raises(ValueError, match="initial_belief"):
        agent_pomdp(samdp, np.arange(4), initial_belief=np.ones(4))


def test_action_mask_is_rejected():
    T = np.zeros((2, 2, 2))
    T[:, 0] = np.eye(2)
    T[0, 1] = [0.5, 0.5]
    mask = np.array([[True, True], [True, False]])
    mdp = TabularMDP(T, np.zeros((2, 2)), 0.9, action_mask=mask)
    with pytest.raises(ValueError, match="masks action 1 at state 1"):
        agent_pomdp(SAMDP(mdp, np.ones((2, 2), dtype=bool)), np.array([0, 1]))


@pytest.mark.parametrize("seed", range(20))
def test_prestep_pomdp_value_is_gamma_times_lemma2_value(seed):
    rng = np.random.default_rng(1000 + seed)
    S, A = int(rng.integers(1, 6)), int(rng.integers(1, 4))
    samdp = random_samdp(S, A, seed=rng, gamma=0.9, sparse=bool(seed % 2))
    pi = random_policy(S, A, deterministic=False, seed=rng)
    nu = random_adversary(samdp, deterministic=False, seed=rng)
    b0 = rng.dirichlet(np.ones(S))
    agent = agent_pomdp(samdp, nu, initial_belief=b0)
    pre = agent.prestep_pomdp()
    assert isinstance(pre, TabularPOMDP) and pre.n_states == S + 1
    assert pre.is_sparse == samdp.mdp.is_sparse
    lemma2_value = b0 @ samdp.evaluate(pi, nu)
    # memoryless policy on the prestep POMDP, standard timing, start state known: the first
    # action at the start state is irrelevant (all actions equal there) -- use any node's action.
    hidden = np.column_stack([np.zeros((S + 1, 2), dtype=np.int64), np.arange(S + 1)])
    sub = AgentPOMDP(pre, agent.observation_states,
                     np.vstack([agent.first_observation_matrix,
                                np.eye(agent.n_observations)[:1]]), hidden, S + 1)
    pi_m = pi[agent.observation_states]
    V = memoryless_values(sub, pi_m)
    np.testing.assert_allclose(V[S], pre.gamma * lemma2_value, rtol=0, atol=1e-9)
    with pytest.raises(ValueError, match="gamma > 0"):
        zero = random_samdp(2, 2, set_size=1, include_self=True, seed=1, gamma=0.0)
        agent_pomdp(zero, np.array([0, 1])).prestep_pomdp()


@pytest.mark.parametrize("seed", range(60))
def test_memoryless_fsc_value_equals_samdp_evaluate(seed):
    """Through the solver side's FiniteStateController: the 1-node-per-observation controller
    with the first-observation start equals SAMDP.evaluate."""
    rng = np.random.default_rng(5000 + seed)
    S, A = int(rng.integers(1, 7)), int(rng.integers(1, 4))
    samdp = random_samdp(S, A, seed=rng, gamma=0.9, sparse=bool(seed % 2))
    det = bool(seed % 3)
    pi = random_policy(S, A, deterministic=det, seed=rng)
    nu = random_adversary(samdp, deterministic=bool(seed % 4), seed=rng)
    agent = agent_pomdp(samdp, nu)
    fsc = FiniteStateController.memoryless(pi[agent.observation_states])
    V_fsc = fsc.state_values(agent.standard_timing_pomdp, agent.first_observation_matrix)
    V = samdp.evaluate(pi, nu)
    np.testing.assert_allclose(V_fsc, V, rtol=0, atol=1e-9 * (1 + np.abs(V).max()))
    # (N, S) standard-timing node values, node o = observation o
    W = fsc.evaluate(agent.standard_timing_pomdp)
    np.testing.assert_allclose(agent.values_from_start(W), V, rtol=0,
                               atol=1e-9 * (1 + np.abs(V).max()))
    b0 = agent.standard_timing_pomdp.initial_belief
    assert fsc.value(agent.standard_timing_pomdp, agent.first_observation_matrix) == pytest.approx(b0 @ V)


def test_action_independent_observations_are_stored_once():
    samdp = random_samdp(6, 4, seed=3)
    agent = agent_pomdp(samdp, random_adversary(samdp, seed=4))
    P = agent.standard_timing_pomdp
    assert P.Z(0) is P.Z(3)
    assert P.observations.shape == (6, 4, P.n_observations)
    np.testing.assert_array_equal(P.observations_dense()[:, 2, :], agent.first_observation_matrix)
    with pytest.raises(ValueError):
        P.Z(1)[0, 0] = 0.5  # read-only


def test_prestep_state_name_is_fresh_and_writable(tmp_path):
    from samdp.pomdp import read_pomdp, write_pomdp

    T = np.full((2, 1, 2), 0.5)
    mdp = TabularMDP(T, np.array([[1.0], [2.0]]), 0.5, state_names=["prestep-start", "b"])
    agent = agent_pomdp(SAMDP(mdp, np.ones((2, 2), dtype=bool)), np.array([1, 0]))
    pre = agent.prestep_pomdp()
    assert pre.state_names == ("prestep-start", "b", "prestep-start-1")
    write_pomdp(pre, tmp_path / "pre.pomdp")
    assert read_pomdp(tmp_path / "pre.pomdp").allclose(pre, atol=0.0)


# ------------------------------------------------------------------ solve(AgentPOMDP) in one call
def _small_case(seed, gamma=0.4):
    rng = np.random.default_rng(7000 + seed)
    S, A = int(rng.integers(2, 4)), 2
    sm = random_samdp(S, A, seed=rng, gamma=gamma, sparse=bool(seed % 2))
    nu = random_adversary(sm, deterministic=bool(seed % 3), seed=rng)
    b0 = rng.dirichlet(np.ones(S))
    return sm, nu, b0


@pytest.mark.parametrize("seed", range(8))
def test_solve_agent_pomdp_brackets_the_belief_tree_value(seed):
    sm, nu, b0 = _small_case(seed)
    agent = agent_pomdp(sm, nu, initial_belief=b0)
    res = solve(agent, target_gap=1e-7, time_limit=20)
    assert res.timing == "lemma2" and res.lower_bound <= res.upper_bound + 1e-12
    lo, hi = lemma2_value_interval(sm, sm._adversary_matrix(nu), b0, H=7)
    assert res.lower_bound <= hi + 1e-9 and res.upper_bound >= lo - 1e-9
    # the controller's exact Lemma-2 value lies within the bounds (the "auto" controller within
    # SolveResult.fsc's relative 1e-9 of the lower bound), by two evaluators
    fsc = res.fsc()
    v = fsc.value(agent)
    assert res.lower_bound - 1e-9 * (1 + abs(res.lower_bound)) / sm.mdp.gamma <= v
    assert v <= res.upper_bound + 1e-9
    assert res.value(b0) >= v - 1e-9
    if nu.ndim == 1:
        ref = evaluate_fsc(sm, fsc, nu, agent.observation_states, b0)
        assert ref == pytest.approx(v, abs=1e-9)
    # no memoryless policy beats the upper bound (each is a Lemma-2 controller)
    assert dense_model(sm.mdp)[1].shape == (sm.n_states, 2)
    best = max(b0 @ sm.evaluate(np.array(pi), nu)
               for pi in itertools.product(range(2), repeat=sm.n_states))
    assert best <= res.upper_bound + 1e-9


@pytest.mark.parametrize("seed", range(4))
def test_solve_agent_pomdp_finite_horizon_is_the_belief_tree_value(seed):
    sm, nu, b0 = _small_case(seed, gamma=0.9)
    res = solve(agent_pomdp(sm, nu, initial_belief=b0), horizon=3)
    ref = lemma2_horizon_value(sm, sm._adversary_matrix(nu), b0, 3)
    assert res.lower_bound == pytest.approx(ref, abs=1e-9)
    assert res.upper_bound == pytest.approx(ref, abs=1e-9)


def test_solve_agent_pomdp_is_not_the_standard_timing_value():
    m = random_samdp(5, 2, seed=0)
    nu = np.array([np.flatnonzero(m.allowed[s])[-1] for s in range(5)])
    agent = m.agent_pomdp(nu)
    lemma2 = solve(agent, time_limit=10)
    standard = solve(agent.standard_timing_pomdp, time_limit=10)
    assert standard.timing == "standard" and lemma2.timing == "lemma2"
    assert lemma2.lower_bound > standard.upper_bound  # seeing the first observation helps here
    seen = []
    res = solve(agent, time_limit=10, progress=seen.append)
    np.testing.assert_allclose(seen[-1], res.history[-1])
    for r in (lemma2, standard):
        text = repr(r)
        assert len(text) < 400
        assert f"{r.lower_bound:.6g}" in text and "\n" not in text


def test_fsc_value_on_agent_pomdp_needs_lemma2_timing():
    sm, nu, b0 = _small_case(0)
    agent = agent_pomdp(sm, nu, initial_belief=b0)
    O = agent.n_observations
    standard = FiniteStateController(np.zeros(1, dtype=int), np.zeros((1, O), dtype=int), 0)
    with pytest.raises(ValueError, match="start_from_observation"):
        standard.value(agent)
    lem = FiniteStateController.memoryless(np.zeros(O, dtype=int))
    with pytest.raises(ValueError, match="do not pass it"):
        lem.value(agent, agent.first_observation_matrix)
    pi = np.zeros(sm.n_states, dtype=int)
    assert lem.value(agent) == pytest.approx(b0 @ sm.evaluate(pi, nu), abs=1e-9)


@pytest.mark.parametrize("seed", range(6))
def test_mixture_agent_pomdp_value_is_the_average_over_adversaries(seed):
    rng = np.random.default_rng(8000 + seed)
    S = 4
    sm = random_samdp(S, 2, seed=rng, include_self=True)
    advs = []
    for _ in range(int(rng.integers(1, 4))):
        N = int(rng.integers(1, 3))
        ctrl = FiniteStateController(rng.integers(0, 2, N), rng.integers(0, N, (N, S)), 0,
                                     rng.integers(0, N, S))
        advs.append(FiniteStateAdversary.from_worst_case(sm, ctrl, fsc_worst_case(sm, ctrl)))
    w = rng.dirichlet(np.ones(len(advs)))
    b0 = rng.dirichlet(np.ones(S))
    mix = mixture_agent_pomdp(sm, advs, b0, weights=w)
    assert mix.n_observations == S and np.array_equal(mix.observation_states, np.arange(S))
    for _ in range(3):
        N = int(rng.integers(1, 4))
        fsc = FiniteStateController(rng.integers(0, 2, N), rng.integers(0, N, (N, S)), 0,
                                    rng.integers(0, N, S))
        ref = sum(wk * evaluate_fsc(sm, fsc, adv, initial_belief=b0)
                  for wk, adv in zip(w, advs, strict=True))
        assert fsc.value(mix) == pytest.approx(ref, abs=1e-9)
    res = solve(mix, target_gap=1e-4, time_limit=20, max_iter=50)
    v = res.fsc(kind="plans").value(mix)  # the plans controller's value is the lower bound
    assert v == pytest.approx(res.lower_bound, abs=1e-9) and v <= res.upper_bound + 1e-9


def test_one_adversary_is_a_mixture_of_one():
    sm, _, b0 = _small_case(1)
    nu = np.array([sm.perturbation_set(s)[0] for s in range(sm.n_states)])
    single = agent_pomdp(sm, nu, initial_belief=b0)
    mix = mixture_agent_pomdp(sm, [FiniteStateAdversary.from_states(nu)], b0)
    fsc = FiniteStateController.memoryless(np.arange(sm.n_states) % 2)
    O = single.n_observations
    lifted = FiniteStateController(fsc.actions[single.observation_states],
                                   np.tile(np.arange(O), (O, 1)), 0, np.arange(O))
    assert lifted.value(single) == pytest.approx(fsc.value(mix), abs=1e-9)
