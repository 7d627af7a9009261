"""Deep ATLA on an SA-MDP's env (samdp.deep.tabular.deep_vs_tabular_atla): the snap hook, the read-off, the
comparison with tabular ATLA (tiny budgets: invariants, not learning)."""

import numpy as np
import pytest
from bridge_rollouts import assert_follows_table

from samdp import SAMDP, TabularMDP
from samdp.deep.methods.atla_ppo import ATLATrainer
from samdp.deep.tabular.deep_vs_tabular_atla import (
    best_memoryless_worst_case,
    bridge_atla_config,
    deep_atla_vs_tabular,
    greedy_policy,
)
from samdp.deep.tabular.samdp_env import SAMDPEnv, env_factory
from samdp.random_models import random_samdp

TINY = {"num_steps": 64, "num_minibatches": 4}


def _trainer(sm, seed=0, steps=256):
    env = SAMDPEnv(sm, feature_dim=3, feature_seed=seed)
    fn = env_factory(sm, features=env.features, eps=env.eps)
    tr = ATLATrainer(bridge_atla_config(env, steps, seed, TINY), env_fn=fn)
    tr.obs_norm.frozen = True
    return env, tr


def _record(tr):
    """Record (clean, shown) pairs of every perturbation of both ATLA phases."""
    pairs = {"agent": [], "adversary": []}
    agent_perturb = tr.perturb_obs

    def perturb_obs(obs_norm, role, envs):
        out = agent_perturb(obs_norm, role, envs)
        pairs["agent"].extend(zip(np.array(obs_norm), np.array(out), strict=True))
        return out

    tr.perturb_obs = perturb_obs
    for e in tr.adv.env.envs:
        adv_env = e.unwrapped
        inner = adv_env.perturbed

        def perturbed(s, a, inner=inner):
            out = inner(s, a)
            pairs["adversary"].append((np.array(s), np.array(out)))
            return out

        adv_env.perturbed = perturbed
    return pairs


@pytest.mark.parametrize("seed", [0, 1])
def test_atla_shows_only_states_of_B(seed):
    """Every observation the agent sees while deep ATLA trains on the env, in the agent phase
    (acting, final and bootstrap observations) and the adversary phase, is the feature row of a
    state of B(s), s the true state; B(s) need not contain s, and the adversary does perturb."""
    sm = random_samdp(7, 3, set_size=3, include_self=seed == 0, seed=seed)
    env, tr = _trainer(sm, seed)
    pairs = _record(tr)
    try:
        while not tr.done:
            tr.iterate()
    finally:
        tr.close()
    for phase, got in pairs.items():
        assert len(got) >= 256, phase
        clean, shown = (np.stack(x) for x in zip(*got, strict=True))
        s, t = env.states_of(clean), env.states_of(shown)  # raise unless feature rows
        assert all(sm.allowed[a, b] for a, b in zip(s, t, strict=True)), phase
        assert (s != t).any(), phase  # perturbations happen


def test_without_the_hook_atla_leaves_the_states():
    """The control: without the env's hook the ball's points are shown as they are, and most are
    no state's features (so the test above can fail)."""
    sm = random_samdp(7, 3, set_size=3, seed=0)
    env, tr = _trainer(sm, steps=64)
    tr._project = None
    pairs = _record(tr)
    try:
        tr.iterate()
    finally:
        tr.close()
    shown = np.stack([x for _, x in pairs["agent"]])
    with pytest.raises(ValueError, match="not the features of a state"):
        env.states_of(shown)


def test_greedy_policy_is_what_the_agent_does():
    sm = random_samdp(6, 3, set_size=2, include_self=True, seed=3)
    env, tr = _trainer(sm, steps=64)
    tr.iterate()
    agent = tr.agent()
    tr.close()
    assert_follows_table(env, lambda obs: agent.act(obs, None, deterministic=True)[0],
                         greedy_policy(env, agent), "action")


def test_best_memoryless_worst_case_is_the_maximum():
    sm = random_samdp(4, 2, set_size=2, include_self=True, seed=2)
    b0 = np.full(4, 0.25)
    v, pol = best_memoryless_worst_case(sm, b0)
    assert v == pytest.approx(b0 @ sm.optimal_adversary(pol).agent_values)
    rng = np.random.default_rng(0)
    for _ in range(5):
        p = rng.integers(2, size=4)
        assert b0 @ sm.optimal_adversary(p).agent_values <= v + 1e-12
    assert np.isnan(best_memoryless_worst_case(sm, b0, limit=15)[0])


def test_deep_atla_vs_tabular_invariants_and_determinism():
    sm = random_samdp(5, 2, n_successors=2, set_size=2, include_self=True, seed=4)
    kw = dict(steps=128, seed=1, overrides=TINY, feature_dim=3, tabular_rounds=1,
              tabular_time_limit=2.0, tabular_max_iter=20)
    r = deep_atla_vs_tabular(sm, **kw)
    assert r["steps"] == 128 and r["adv_steps"] == 128
    tol = 1e-9
    # the optimal adversary is at least as harmful as the read-off ATLA adversary; s in B(s):
    # no adversary harms less than showing the truth
    assert r["deep_worst_case"] <= r["deep_vs_own_adversary"] + tol
    assert r["deep_worst_case"] <= r["deep_natural_value"] + tol
    assert r["deep_worst_case"] <= r["best_memoryless_worst_case"] + tol
    assert r["natural_worst_case"] <= r["best_memoryless_worst_case"] + tol
    assert r["deep_natural_value"] <= r["unattacked_optimal_value"] + tol
    assert r["tabular_worst_cases"][0] == pytest.approx(r["natural_worst_case"], abs=1e-6)
    assert r["tabular_worst_case"] == pytest.approx(r["tabular_worst_cases"].max())
    assert r["tabular_worst_case"] <= r["unattacked_optimal_value"] + tol
    r2 = deep_atla_vs_tabular(sm, **kw)
    assert np.array_equal(r["deep_policy"], r2["deep_policy"])
    assert r["deep_worst_case"] == r2["deep_worst_case"]


def test_bad_inputs_raise():
    sm = random_samdp(4, 2, set_size=2, seed=0)
    env = SAMDPEnv(sm)
    with pytest.raises(ValueError, match="fixed by the bridge"):
        bridge_atla_config(env, 128, overrides={"eps": 0.3})
    mask = np.ones((4, 2), bool)
    mask[0, 1] = False
    masked = SAMDP(TabularMDP(np.full((4, 2, 4), 0.25), np.zeros((4, 2)), 0.9, action_mask=mask),
                   sm.allowed)
    with pytest.raises(ValueError, match="action masks"):
        deep_atla_vs_tabular(masked, steps=64)
