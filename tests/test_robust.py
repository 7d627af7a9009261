"""samdp.robust: the exact worst case of a controller, against brute force; tabular ATLA."""

import itertools

import numpy as np
import pytest
from brute import brute_attacked_values

from gridworld import GridWorld
from gridworld.layouts import PAPER, SMALL
from samdp.pomdp.fsc import FiniteStateController
from samdp.pomdp.lemma2 import agent_pomdp
from samdp.random_models import random_policy, random_samdp
from samdp.robust import (
    FiniteStateAdversary,
    alternating_training,
    evaluate_fsc,
    fsc_worst_case,
    memoryless_controller,
    minimize_controller,
)


# ------------------------------------------------------------------ independent dense references
def _dense_P_R(samdp):
    m = samdp.mdp
    P = m.transitions_dense()
    return P, np.asarray(m.expected_rewards)


def _controller_value_dense(samdp, actions, trans, sfo, sigma, b0):
    """Value of a deterministic FSC (actions (N,), trans (N, S) on shown states, start node
    sfo[s_hat]) against a deterministic adversary sigma (N + 1, S) that sees the node the agent
    last acted from (row N: before the first step). Dense linear solve over (m, s)."""
    P, R = _dense_P_R(samdp)
    S = P.shape[0]
    N = len(actions)
    n_x = (N + 1) * S
    M = np.zeros((n_x, n_x))
    r = np.zeros(n_x)
    for m in range(N + 1):
        for s in range(S):
            sh = sigma[m, s]
            n = sfo[sh] if m == N else trans[m, sh]
            a = actions[n]
            r[m * S + s] = R[s, a]
            M[m * S + s, n * S:(n + 1) * S] += P[s, a]
    v = np.linalg.solve(np.eye(n_x) - samdp.mdp.gamma * M, r)
    return b0 @ v[N * S:]


def _brute_worst_case(samdp, actions, trans, sfo, b0):
    """Minimum over ALL deterministic node-aware adversaries sigma (N + 1, S) -> B(s)."""
    S = samdp.n_states
    N = len(actions)
    choices = [samdp.perturbation_set(s) for s in range(S)] * (N + 1)
    best = np.inf
    for flat in itertools.product(*choices):
        sigma = np.array(flat).reshape(N + 1, S)
        best = min(best, _controller_value_dense(samdp, actions, trans, sfo, sigma, b0))
    return best


def _random_fsc(rng, N, S, A):
    actions = rng.integers(0, A, size=N)
    trans = rng.integers(0, N, size=(N, S))
    sfo = rng.integers(0, N, size=S)
    fsc = FiniteStateController(actions, trans, int(sfo[0]), sfo)
    return fsc, actions, trans, sfo


# ------------------------------------------------------------------ worst case
@pytest.mark.parametrize("seed", range(8))
def test_memoryless_worst_case_is_lemma1_and_brute_force(seed):
    sm = random_samdp(4, 2, seed=seed, include_self=bool(seed % 2), set_size=2)
    pol = random_policy(4, 2, seed=seed)
    wc = fsc_worst_case(sm, memoryless_controller(pol))
    lemma1 = sm.optimal_adversary(pol)
    brute = brute_attacked_values(sm, np.eye(2)[pol]).min(axis=0)
    assert np.allclose(wc.values, lemma1.agent_values, atol=1e-9)
    assert np.allclose(wc.values, brute, atol=1e-9)


@pytest.mark.parametrize("seed", range(10))
def test_fsc_worst_case_equals_brute_force_random_samdps(seed):
    rng = np.random.default_rng(seed)
    S, A, N = 3, 2, 2
    sm = random_samdp(S, A, seed=rng, set_size=2, include_self=True)
    fsc, actions, trans, sfo = _random_fsc(rng, N, S, A)
    b0 = rng.dirichlet(np.ones(S))
    wc = fsc_worst_case(sm, fsc, initial_belief=b0)
    assert wc.value == pytest.approx(_brute_worst_case(sm, actions, trans, sfo, b0), abs=1e-9)
    # the node-aware adversary is at least as strong as every state adversary
    for nu in itertools.product(*[sm.perturbation_set(s) for s in range(S)]):
        sigma = np.tile(np.array(nu), (N + 1, 1))
        assert wc.value <= _controller_value_dense(sm, actions, trans, sfo, sigma, b0) + 1e-9
    # and its optimal adversary, replayed as a finite-state adversary, achieves that value
    adv = FiniteStateAdversary.from_worst_case(sm, fsc, wc)
    assert evaluate_fsc(sm, fsc, adv, initial_belief=b0) == pytest.approx(wc.value, abs=1e-9)


@pytest.mark.parametrize("layout", ["S.\nTG", "ST\n.G", "S.G"])
def test_fsc_worst_case_equals_brute_force_on_tiny_grids(layout):
    w = GridWorld(layout)
    rng = np.random.default_rng(1)
    S = w.n_states
    for _ in range(3):
        fsc, actions, trans, sfo = _random_fsc(rng, 2, S, 4)
        wc = fsc_worst_case(w.samdp, fsc, initial_belief=w.initial_belief)
        ref = _brute_worst_case(w.samdp, actions, trans, sfo, w.initial_belief)
        assert wc.value == pytest.approx(ref, abs=1e-9)


def test_node_aware_adversary_equals_history_adversary_finite_horizon():
    """Exhaustive search over adversaries that see the whole true-state history (deterministic
    world and controller: every branch is one trajectory) equals H backups of the joint MDP."""
    w = GridWorld("S.\nTG")
    rng = np.random.default_rng(3)
    H = 7
    P, R = _dense_P_R(w.samdp)
    for _ in range(3):
        fsc, actions, trans, sfo = _random_fsc(rng, 3, w.n_states, 4)

        def search(s, node, t, actions=actions, trans=trans, sfo=sfo):
            if t == H:
                return 0.0
            best = np.inf
            for sh in w.samdp.perturbation_set(s):
                n = sfo[sh] if node is None else trans[node, sh]
                a = actions[n]
                s2 = int(np.argmax(P[s, a]))
                best = min(best, R[s, a] + w.gamma * search(s2, n, t + 1))
            return best

        ref = search(w.start, None, 0)
        joint = fsc_worst_case(w.samdp, fsc, initial_belief=w.initial_belief).mdp
        v = np.zeros(joint.n_states)
        for _ in range(H):
            v = joint.q_from_values(v).max(axis=1)  # adversary maximises minus the agent
        N = fsc.n_nodes
        assert -v[N * w.n_states + w.start] == pytest.approx(ref, abs=1e-12)


@pytest.mark.parametrize("seed", range(4))
def test_stochastic_controller_worst_case_bounds(seed):
    rng = np.random.default_rng(seed)
    sm = random_samdp(3, 2, seed=rng, set_size=2, include_self=True)
    N, S = 2, 3
    act = rng.dirichlet(np.ones(2), size=N)
    det_tr = rng.integers(0, N, size=(N, S))
    sto_tr = rng.dirichlet(np.ones(N), size=(N, S))
    for tr in (det_tr, sto_tr):
        fsc = FiniteStateController(act, tr, 0, np.array([0, 1, 0]))
        wc = fsc_worst_case(sm, fsc)
        for nu in itertools.product(*[sm.perturbation_set(s) for s in range(S)]):
            assert wc.value <= evaluate_fsc(sm, fsc, np.array(nu)) + 1e-9
        replay = evaluate_fsc(sm, fsc, FiniteStateAdversary.from_worst_case(sm, fsc, wc))
        if tr is det_tr:  # deterministic node updates: the replayed adversary knows the node
            assert replay == pytest.approx(wc.value, abs=1e-9)
        else:  # it only samples a node of its own: weaker
            assert replay >= wc.value - 1e-9


@pytest.mark.parametrize("seed", range(6))
def test_evaluate_fsc_agrees_with_lemma2_controller_value(seed):
    rng = np.random.default_rng(seed)
    sm = random_samdp(5, 3, seed=rng, include_self=True)
    nu = np.array([rng.choice(sm.perturbation_set(s)) for s in range(5)])
    ag = agent_pomdp(sm, nu)
    O = ag.n_observations
    fsc = FiniteStateController(rng.integers(0, 3, 3), rng.integers(0, 3, (3, O)), 0,
                                rng.integers(0, 3, O))
    ref = fsc.value(ag)
    assert evaluate_fsc(sm, fsc, nu, ag.observation_states) == pytest.approx(ref, abs=1e-9)


def test_unseen_observations_are_refused_or_ignored():
    w = GridWorld(SMALL)
    fsc = FiniteStateController(np.array([0]), np.zeros((1, 2), dtype=np.int64), 0,
                                np.array([0, 0]))
    with pytest.raises(ValueError, match="no observation for"):
        fsc_worst_case(w.samdp, fsc, observation_states=np.array([0, 1]))
    wc = fsc_worst_case(w.samdp, fsc, observation_states=np.array([0, 1]), unseen="stay")
    blind = FiniteStateController(np.array([0]), np.zeros((1, w.n_states), dtype=np.int64), 0,
                                  np.zeros(w.n_states, dtype=np.int64))
    assert wc.value == pytest.approx(fsc_worst_case(w.samdp, blind).value)


@pytest.mark.parametrize("seed", range(5))
def test_minimisation_keeps_values(seed):
    rng = np.random.default_rng(seed)
    sm = random_samdp(4, 2, seed=rng, set_size=2, include_self=True)
    # a controller with duplicated nodes: node i + N copies node i (and points into the copies)
    N = 3
    act = rng.integers(0, 2, N)
    tr = rng.integers(0, 2 * N, (N, 4))
    fsc = FiniteStateController(np.concatenate([act, act]), np.vstack([tr, tr]), 0,
                                rng.integers(0, 2 * N, 4))
    small = minimize_controller(fsc)
    assert small.n_nodes <= N
    wc, ws = fsc_worst_case(sm, fsc), fsc_worst_case(sm, small)
    assert ws.value == pytest.approx(wc.value, abs=1e-9)
    assert evaluate_fsc(sm, small, None) == pytest.approx(evaluate_fsc(sm, fsc, None), abs=1e-9)
    adv = FiniteStateAdversary.from_worst_case(sm, fsc, wc)
    adv_small = adv.minimized()
    assert adv_small.n_memories <= adv.n_memories
    other = memoryless_controller(rng.integers(0, 2, 4))
    for agent in (fsc, other):
        assert evaluate_fsc(sm, agent, adv_small) == pytest.approx(
            evaluate_fsc(sm, agent, adv), abs=1e-9)


# ------------------------------------------------------------------ tabular ATLA
def test_alternating_training_reports_exact_worst_cases():
    sm = random_samdp(4, 2, seed=11, set_size=2, include_self=True)
    res = alternating_training(sm, 2, max_iter=30)
    assert len(res.rounds) == 3
    assert res.rounds[0].worst_case_value == pytest.approx(
        sm.optimal_adversary(res.rounds[0].agent.actions).agent_values.mean(), abs=1e-9)
    states = [sm.perturbation_set(s) for s in range(4)]
    for rnd in res.rounds:
        # independent: the reported worst case is achieved by the reported adversary, and no
        # state adversary (brute force) does worse to the agent
        assert evaluate_fsc(sm, rnd.agent, rnd.adversary) == pytest.approx(
            rnd.worst_case_value, abs=1e-8)
        for nu in itertools.product(*states):
            assert rnd.worst_case_value <= evaluate_fsc(sm, rnd.agent, np.array(nu)) + 1e-8
        assert rnd.worst_case_value <= res.unattacked_optimal_value + 1e-9
    # training value = mean over the set of past adversaries (per-episode mixture)
    for r in (1, 2):
        mix = np.mean([evaluate_fsc(sm, res.rounds[r].agent, res.rounds[k].adversary)
                       for k in range(r)])
        assert res.rounds[r].training_value == pytest.approx(mix, abs=1e-8)


def test_alternating_training_makes_the_paper_gridworld_robust():
    w = GridWorld(PAPER)
    res = alternating_training(w.samdp, 1, initial_belief=w.initial_belief, max_iter=50)
    r0, r1 = res.rounds
    assert r0.worst_case_value < 0 < r1.worst_case_value
    assert r1.worst_case_value == pytest.approx(res.unattacked_optimal_value, abs=1e-3)


def test_alternating_training_window_one_trains_on_the_last_adversary():
    sm = random_samdp(4, 2, seed=13, set_size=2, include_self=True)
    res = alternating_training(sm, 2, max_iter=20, window=1)
    for r in (1, 2):
        ref = evaluate_fsc(sm, res.rounds[r].agent, res.rounds[r - 1].adversary)
        assert res.rounds[r].training_value == pytest.approx(ref, abs=1e-8)
    with pytest.raises(ValueError, match="window"):
        alternating_training(sm, 1, window=0)


def test_alternating_training_is_repeatable():
    sm = random_samdp(4, 2, seed=12, set_size=2, include_self=True)
    a = alternating_training(sm, 2, max_iter=20)
    b = alternating_training(sm, 2, max_iter=20)
    # HSVI's internal schedule (policy-graph checks, sweeps) looks at elapsed time, so the
    # controllers may differ in size between runs; their values must not
    assert np.allclose(a.worst_case_values, b.worst_case_values, rtol=0, atol=1e-9)
    assert a.best_round == b.best_round
