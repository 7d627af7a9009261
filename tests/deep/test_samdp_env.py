"""The bridge from tabular SA-MDPs to the learned attacks (samdp.deep.tabular.samdp_env)."""

import itertools

import numpy as np
import pytest
from bridge_rollouts import assert_follows_table

from samdp import SAMDP, TabularMDP, policy_iteration
from samdp.deep.attacks.optimal import AdversarySettings, train_adversary
from samdp.deep.tabular.learned_vs_exact import (
    damage_ratio,
    learned_vs_exact,
    read_off_optimal,
    read_off_paad,
    train_director,
)
from samdp.deep.tabular.samdp_env import SAMDPEnv, ball_radius, tabular_victim
from samdp.random_models import random_policy, random_samdp

TINY = AdversarySettings(steps=256, num_steps=128, num_minibatches=4)
FAST = AdversarySettings(num_steps=256, num_minibatches=4)  # the paper's rates, small batches


def _ball_points(env: SAMDPEnv, s: int, rng: np.random.Generator, n: int = 400) -> np.ndarray:
    """Uniform points of the ball, all its corners, and the features of B(s)."""
    phi, eps = env.features[s].astype(np.float64), env.eps
    D = phi.size
    corners = np.array(list(itertools.product((-1.0, 1.0), repeat=D)))
    pts = [phi + eps * rng.uniform(-1, 1, (n, D)), phi + eps * corners,
           env.features[env.members[s]]]
    return np.concatenate(pts)


@pytest.mark.parametrize("seed", range(6))
def test_reachable_observations_are_exactly_B(seed):
    """Whatever point of the l_inf ball is shown, the victim sees a state of B(s); every state
    of B(s) is reached (B(s) random, s itself not always in it)."""
    rng = np.random.default_rng(seed)
    sm = random_samdp(12, 3, set_size=int(rng.integers(1, 6)), seed=seed)
    env = SAMDPEnv(sm, victim=np.zeros(12, int), feature_dim=3, feature_seed=seed)
    for s in range(sm.n_states):
        reached = {env.shown_state(s, x) for x in _ball_points(env, s, rng)}
        assert reached == set(sm.perturbation_set(s).tolist())
        # each member's own features snap to it and lie inside the ball
        for t in sm.perturbation_set(s):
            assert env.shown_state(s, env.features[t]) == t
            assert np.abs(env.features[t] - env.features[s]).max() <= env.eps


def test_reachable_through_the_adversary_env():
    """Driven by the deep attack's own env (AdversaryEnv around the identity victim), every
    perturbation of the ball shows a state of B(true state), and all of B(s) is met."""
    from samdp.deep.attacks.adversary_env import AdversaryEnv

    sm = random_samdp(5, 2, set_size=3, seed=3)
    env_fn, victim = tabular_victim(sm, np.array([0, 1, 0, 1, 1]), feature_dim=2)
    adv = AdversaryEnv(env_fn, victim, victim.meta["bridge_eps"])
    rng = np.random.default_rng(0)
    seen: dict[int, set] = {s: set() for s in range(5)}
    adv.reset(seed=0)
    for _ in range(3000):
        a = rng.choice([-1.0, 1.0], 2) if rng.random() < 0.5 else rng.uniform(-1.5, 1.5, 2)
        _, r, term, trunc, info = adv.step(a.astype(np.float32))
        assert info["shown_state"] in sm.perturbation_set(info["state"])
        seen[info["state"]].add(info["shown_state"])
        if term or trunc:
            adv.reset()
    for s in range(5):
        assert seen[s] == set(sm.perturbation_set(s).tolist())


def test_direction_actor_reaches_every_action_of_B():
    """PA-AD's tabular actor picks only states of B(s), and one-hot directions reach every action
    some state of B(s) shows."""
    sm = random_samdp(10, 3, set_size=4, seed=1)
    pol = random_policy(10, 3, seed=1)
    env = SAMDPEnv(sm, victim=pol, perturber="direction")
    for s in range(10):
        B = sm.perturbation_set(s)
        got = {env.shown_state(s, d) for d in np.eye(3)}
        assert got <= set(B.tolist())
        assert {int(pol[t]) for t in got} == {int(pol[t]) for t in B}


def test_bad_features_raise():
    sm = random_samdp(4, 2, set_size=2, include_self=True, seed=0)
    phi = np.random.default_rng(0).uniform(0, 1, (4, 2))
    with pytest.raises(ValueError, match="outside the l_inf ball"):
        SAMDPEnv(sm, features=phi, eps=0.5 * ball_radius(sm, phi))
    with pytest.raises(ValueError, match="same features"):
        SAMDPEnv(sm, features=np.zeros((4, 2)))
    with pytest.raises(ValueError, match="shape"):
        SAMDPEnv(sm, features=np.zeros((3, 2)))


def _rollout_return(env_fn, victim, act, episodes, seed, gamma):
    """Mean discounted (by the learner's gamma: the env's continuation makes up the rest) return
    of the AdversaryEnv, and the (true, shown) states met."""
    from samdp.deep.attacks.adversary_env import AdversaryEnv

    env = AdversaryEnv(env_fn, victim, victim.meta["bridge_eps"])
    rets, pairs = [], set()
    obs, _ = env.reset(seed=seed)
    for _ in range(episodes):
        g, k, done = 0.0, 1.0, False
        while not done:
            obs, r, term, trunc, info = env.step(act(obs))
            pairs.add((info["state"], info["shown_state"]))
            g += k * info["victim_reward"]
            k *= gamma
            done = term or trunc
        rets.append(g)
        obs, _ = env.reset()
    return np.array(rets), pairs


def test_read_off_adversary_matches_its_rollouts():
    """The tabular adversary read off a (briefly trained) deep adversary is what it does in the
    env at every step, and its exact value agrees with its rollouts within sampling error."""
    sm = random_samdp(8, 3, set_size=3, include_self=True, seed=5)
    pol = policy_iteration(sm.mdp).policy
    env_fn, victim = tabular_victim(sm, pol)
    env = env_fn()
    adversary = train_adversary(victim, env.eps, TINY, env_id=env_fn, seed=1).adversary
    nu = read_off_optimal(env, adversary)

    def act(obs):
        return adversary.act(obs, None, deterministic=True)[0]

    rets, pairs = _rollout_return(env_fn, victim, act, 200, 7, 0.99)
    assert all(nu[s] == t for s, t in pairs)
    exact = env.initial_belief @ sm.evaluate(pol, nu)
    se = rets.std() / np.sqrt(len(rets))
    assert abs(rets.mean() - exact) < 4 * se + 1e-3, (rets.mean(), exact, se)


def test_read_off_director_matches_its_env():
    sm = random_samdp(8, 3, set_size=3, include_self=True, seed=6)
    pol = policy_iteration(sm.mdp).policy
    env = SAMDPEnv(sm, victim=pol, perturber="direction")
    director = train_director(lambda: SAMDPEnv(sm, victim=pol, perturber="direction"), TINY,
                              (3e-3, 2.5e-3), seed=0)
    assert_follows_table(env, lambda obs: director.act(obs, None, deterministic=True)[0],
                         read_off_paad(env, director), "shown_state")


def _three_state():
    """3 states, 2 actions, transitions uniform whatever the action, reward 1 for action 0 and
    0 for action 1. The victim takes 0 at states 0 and 2, 1 at state 1; B(0) = {0, 1},
    B(1) = {1, 2}, B(2) = {0, 2}. Rewards do not depend on the future, so the optimal adversary
    minimises the immediate reward: show 1 at state 0, 1 (itself) at state 1 (showing 2 would
    give reward 1); at state 2 both choices give action 0. Per-step reward 1/3 (state 2 only),
    mean value (1/3) / (1 - gamma) = 10/3 at the uniform initial state; natural 20/3."""
    P = np.full((3, 2, 3), 1 / 3)
    R = np.array([[1.0, 0.0]] * 3)
    mdp = TabularMDP(P, R, 0.9)
    return SAMDP(mdp, [[0, 1], [1, 2], [0, 2]]), np.array([0, 1, 0])


def test_three_state_hand_optimum_is_found():
    sm, pol = _three_state()
    exact = sm.optimal_adversary(pol)
    assert np.array_equal(exact.adversary[:2], [1, 1])
    assert np.allclose(exact.agent_values, [3.0, 3.0, 4.0])  # V = r(s) + 0.9 * (10 / 3)
    res = learned_vs_exact(sm, pol, "optimal", steps=2048, seed=0,
                           settings=FAST, feature_dim=2)
    assert res["learned_adversary"][0] == 1 and res["learned_adversary"][1] == 1
    assert res["learned_adversary_value"] == pytest.approx(10 / 3, abs=1e-9)
    assert res["natural_value"] == pytest.approx(20 / 3, abs=1e-9)
    assert res["damage_ratio"] == pytest.approx(1.0)
    assert res["optimality_gap"] == pytest.approx(0.0, abs=1e-9)


def test_three_state_hand_optimum_paad():
    sm, pol = _three_state()
    res = learned_vs_exact(sm, pol, "paad", steps=2048, seed=0,
                           settings=FAST, feature_dim=2)
    assert res["damage_ratio"] == pytest.approx(1.0)


def test_damage_ratio():
    assert damage_ratio(10.0, 2.0, 4.0) == pytest.approx(0.75)
    assert damage_ratio(5.0, 5.0, 5.0) == 1.0
    assert damage_ratio(5.0, 5.0, 6.0) == float("-inf")
    assert np.isnan(damage_ratio(4.0, 5.0, 6.0))  # the optimal adversary helps: undefined
