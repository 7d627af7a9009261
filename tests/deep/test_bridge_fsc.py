"""A finite-state controller as a victim of the learned memory-aware attack
(samdp.deep.tabular.controller_victims), checked against exact values and brute force."""

import itertools

import numpy as np
import pytest

from samdp.deep.attacks.adversary_env import AdversaryEnv
from samdp.deep.attacks.optimal import AdversarySettings, MemoryAdversarySettings
from samdp.deep.tabular.controller_victims import FSCVictim, learned_vs_exact_fsc, node_aware_value
from samdp.deep.tabular.samdp_env import SAMDPEnv, env_factory
from samdp.pomdp.fsc import FiniteStateController
from samdp.random_models import random_samdp
from samdp.robust import fsc_worst_case

TINY = MemoryAdversarySettings(steps=256, num_steps=128, num_minibatches=4)


def _random_fsc(S, A, N, seed, lemma2=False, random_actions=False):
    rng = np.random.default_rng(seed)
    acts = (rng.dirichlet(np.ones(A), N) if random_actions else rng.integers(A, size=N))
    sfo = rng.integers(N, size=S) if lemma2 else None
    return FiniteStateController(acts, rng.integers(N, size=(N, S)), 0, sfo)


def _brute_force_value(sm, fsc, nu, b0, horizon):
    """Finite-horizon expected discounted return of the controller (deterministic node updates,
    possibly random actions) against the node-aware adversary ``nu`` (N + 1, S), by backward
    induction over (memory, state) straight from the controller's definition."""
    S, A = sm.n_states, sm.n_actions
    P, R, g = sm.mdp.transitions_dense(), sm.mdp.expected_rewards, sm.mdp.gamma
    N = fsc.n_nodes
    psi = np.eye(A)[fsc.actions] if fsc.actions.ndim == 1 else fsc.actions
    V = np.zeros((N + 1, S))
    for _ in range(horizon):
        W = np.zeros_like(V)
        for m, s in itertools.product(range(N + 1), range(S)):
            o = nu[m, s]
            if m == N:  # START
                n = int(fsc.start_from_observation[o]) if fsc.start_from_observation is not None \
                    else int(np.argmax(fsc.start))
            else:
                n = int(fsc.transitions[m, o])
            W[m, s] = sum(psi[n, a] * (R[s, a] + g * P[s, a] @ V[n]) for a in range(A))
        V = W
    return float(b0 @ V[N])


@pytest.mark.parametrize("seed,lemma2,random_actions", [(0, False, False), (1, True, False),
                                                        (2, False, True)])
def test_node_aware_value_agrees_with_brute_force(seed, lemma2, random_actions):
    """On a tiny problem: every node-aware deterministic adversary's exact value equals the
    finite-horizon brute force, and the best of them all is fsc_worst_case's optimum."""
    sm = random_samdp(3, 2, n_successors=2, set_size=2, gamma=0.5, seed=seed)
    fsc = _random_fsc(3, 2, 2, seed, lemma2, random_actions)
    b0 = np.array([0.5, 0.3, 0.2])
    worst = fsc_worst_case(sm, fsc, initial_belief=b0)
    choices = [sm.perturbation_set(s) for s in range(3)]
    values = []
    for flat in itertools.product(*(choices * 3)):  # (N + 1) * S entries
        nu = np.array(flat).reshape(3, 3)
        values.append(node_aware_value(worst, nu, b0))
        if len(values) % 37 == 1:  # a spread of tables against the brute force
            assert values[-1] == pytest.approx(_brute_force_value(sm, fsc, nu, b0, 60), abs=1e-12)
    assert min(values) == pytest.approx(worst.value, abs=1e-9)
    assert node_aware_value(worst, worst.adversary, b0) == pytest.approx(worst.value, abs=1e-12)


def test_fsc_victim_memory_is_the_controllers_node():
    """Through the memory-observing adversary MDP: the view's memory part is the one-hot of the
    controller's node before it sees this step's state (START first), the victim acts the
    controller's action, and every shown observation is the features of a state of B(s)."""
    sm = random_samdp(6, 3, set_size=3, seed=5)
    fsc = _random_fsc(6, 3, 3, 5)
    env = SAMDPEnv(sm, feature_dim=3)
    fn = env_factory(sm, features=env.features, eps=env.eps)
    victim = FSCVictim(env, fsc)
    adv = AdversaryEnv(fn, victim, env.eps, observe_memory=True)
    assert adv.observation_space.shape == (3 + 4,)
    rng = np.random.default_rng(0)
    obs, _ = adv.reset(seed=0)
    m, seen = 3, set()
    for _ in range(400):
        assert np.array_equal(obs[3:], np.eye(4)[m])
        obs, _, term, trunc, info = adv.step(rng.uniform(-1.5, 1.5, 3).astype(np.float32))
        s, t = info["state"], int(env.states_of(info["obs_hat"])[0])
        assert sm.allowed[s, t]
        m = 0 if m == 3 else int(fsc.transitions[m, t])  # start node 0
        assert info["action"] == fsc.actions[m]
        seen.add(m)
        if term or trunc:
            obs, _ = adv.reset()
            m = 3
    assert seen == {0, 1, 2}
    adv.close()


def test_fsc_read_off_adversary_matches_its_rollouts():
    """The node-aware adversary read off a briefly trained optimal-memory adversary is what it
    does at every step, and its exact value agrees with its rollouts within sampling error."""
    sm = random_samdp(6, 3, set_size=3, include_self=True, seed=7)
    fsc = _random_fsc(6, 3, 2, 7)
    r = learned_vs_exact_fsc(sm, fsc, "optimal-memory", steps=256, seed=0, settings=TINY,
                             feature_dim=3)
    nu, adversary = r["learned_adversary"], r["adversary"]
    assert nu.shape == (3, 6) and adversary.obs_dim == 3 + 3
    env = r["victim"].env
    fn = env_factory(sm, features=env.features, eps=env.eps, seed=11)
    adv = AdversaryEnv(fn, r["victim"], env.eps, observe_memory=True)
    rets = []
    obs, _ = adv.reset(seed=11)
    for _ in range(400):
        g, k, done = 0.0, 1.0, False
        while not done:
            m = int(np.argmax(obs[3:]))
            a, _ = adversary.act(obs, None, deterministic=True)
            obs, _, term, trunc, info = adv.step(a)
            assert nu[m, info["state"]] == env.states_of(info["obs_hat"])[0]
            g += k * info["victim_reward"]
            k *= 0.99  # the env's continuation makes up the SA-MDP's discount
            done = term or trunc
        rets.append(g)
        obs, _ = adv.reset()
    rets = np.array(rets)
    se = rets.std() / np.sqrt(len(rets))
    exact = r["learned_adversary_value"]
    assert abs(rets.mean() - exact) < 4 * se + 1e-3, (rets.mean(), exact, se)
    assert r["exact_adversary_value"] <= exact + 1e-9  # the optimum is the worst
    adv.close()


def test_state_only_attack_reads_off_one_row():
    sm = random_samdp(5, 2, set_size=2, include_self=True, seed=8)
    fsc = _random_fsc(5, 2, 2, 8)
    r = learned_vs_exact_fsc(sm, fsc, "optimal", steps=128, seed=0,
                             settings=AdversarySettings(num_steps=64, num_minibatches=2),
                             feature_dim=2)
    assert r["adversary"].obs_dim == 2
    assert (r["learned_adversary"] == r["learned_adversary"][0]).all()
    assert r["exact_adversary_value"] <= r["learned_adversary_value"] + 1e-9


def test_bad_inputs_raise():
    sm = random_samdp(4, 2, set_size=2, seed=0)
    fsc = _random_fsc(4, 2, 2, 0)
    with pytest.raises(ValueError, match="attack must be one of"):
        learned_vs_exact_fsc(sm, fsc, "paad", steps=64)
    env = SAMDPEnv(sm)
    small = FiniteStateController(np.zeros(2, int), np.zeros((2, 2), int))
    with pytest.raises(ValueError, match="no observation for"):
        FSCVictim(env, small, observation_states=np.array([0, 1]))
    with pytest.raises(ValueError, match="victim=None"):
        FSCVictim(SAMDPEnv(sm, victim=np.zeros(4, int)), fsc)
