"""Attacks on observations: the ball invariant (incl. the normaliser's clip), determinism, exact
worst cases on linear problems, the adversary MDP's reward, Robust Sarsa's true successors."""

from __future__ import annotations

import math

import numpy as np
import pytest

torch = pytest.importorskip("torch")
gym = pytest.importorskip("gymnasium")

from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from samdp.deep.agents.agent import Agent  # noqa: E402
from samdp.deep.attacks import (  # noqa: E402
    AdversaryEnv,
    CriticAttack,
    CriticSettings,
    MADAttack,
    MADSettings,
    OptimalAttack,
    PAADAttack,
    RandomAttack,
    RSAttack,
    SnoopingAttack,
    default_eps,
    paad_actor,
    project_linf,
)
from samdp.deep.attacks.robust_sarsa import (  # noqa: E402
    SarsaData,
    collect_sarsa_data,
    minibatch_indices,
    td_targets,
)
from samdp.deep.attacks.victims import memory_size  # noqa: E402
from samdp.deep.engine.networks import MLPPolicyNet, MLPValueNet, make_networks  # noqa: E402
from samdp.deep.engine.normalize import ObsNormalizer  # noqa: E402

D, A = 11, 3  # Hopper


def tiny_agent(kind: str = "mlp", seed: int = 0, obs_dim: int = D, act_dim: int = A,
               hidden=None, env_id: str = "Hopper-v5") -> Agent:
    torch.manual_seed(seed)
    hidden = hidden if hidden is not None else ([16, 16] if kind == "mlp" else [16])
    arch = {"kind": kind, "obs_dim": obs_dim, "act_dim": act_dim, "hidden": hidden,
            "init_log_std": 0.0}
    pol, val = make_networks(arch)
    with torch.no_grad():  # a visibly state-dependent policy (the 0.01 output gain is tiny)
        for p in pol.parameters():
            if p.dim() == 2:
                p.mul_(30.0 if p.shape[0] == act_dim else 1.0)
    norm = ObsNormalizer(obs_dim)
    norm.rms.update(np.random.default_rng(seed).normal(size=(64, obs_dim)))
    return Agent(pol, val, norm, -np.ones(act_dim), np.ones(act_dim), arch,
                 {"env_id": env_id}, seed=seed)


def all_attacks(agent: Agent, eps: float, seed: int = 0) -> dict:
    """Every attack, built without training (random Q net, imitator, adversary, director)."""
    torch.manual_seed(seed + 1)
    q = MLPValueNet(agent.obs_dim + agent.act_dim, (16, 16))
    imit = MLPPolicyNet(agent.obs_dim, agent.act_dim, (16, 16))
    adv = tiny_agent(agent.arch["kind"], seed + 2, agent.obs_dim, agent.obs_dim)
    director = tiny_agent(agent.arch["kind"], seed + 3, agent.obs_dim, agent.act_dim)
    m = memory_size(agent)
    return {
        "random": RandomAttack(eps, seed, obs_dim=agent.obs_dim),
        "critic": CriticAttack(agent, eps, seed=seed),
        "mad": MADAttack(agent, eps, seed=seed),
        "rs": RSAttack(agent, q, eps, seed=seed),
        "snooping": SnoopingAttack(imit, eps, seed=seed),
        "optimal": OptimalAttack(agent, adv, eps, seed=seed),
        "paad": PAADAttack(agent, director, eps, actor_steps=3, seed=seed),
        # white box: adversary and director read the victim's memory too (empty for an MLP)
        "optimal-memory": OptimalAttack(agent, tiny_agent("mlp", seed + 4, D + m, D), eps,
                                        seed=seed),
        "paad-memory": PAADAttack(agent, tiny_agent("mlp", seed + 5, D + m, A), eps,
                                  actor_steps=3, seed=seed, actor_objective="memory",
                                  memory_horizon=2),
    }


@pytest.fixture(scope="module")
def agents():
    return {"mlp": tiny_agent("mlp"), "lstm": tiny_agent("lstm")}


# -- projection -------------------------------------------------------------------------------


def test_project_linf_numpy_and_torch():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(5, 4)).astype(np.float32)
    xh = x + rng.normal(size=(5, 4)).astype(np.float32)
    p = project_linf(xh, x, 0.1)
    assert np.abs(p - x).max() <= 0.1 + 1e-7
    inside = np.abs(xh - x) <= 0.1
    np.testing.assert_array_equal(p[inside], xh[inside])  # identity inside the ball
    pt = project_linf(torch.from_numpy(xh), torch.from_numpy(x), 0.1)
    np.testing.assert_allclose(pt.numpy(), p)
    with pytest.raises(ValueError):
        project_linf(xh, x, -1.0)
    with pytest.raises(ValueError):
        project_linf(xh[:2], x, 0.1)


def test_default_eps():
    assert default_eps("Hopper-v5") == 0.075
    assert default_eps("Walker2d-v5") == 0.05
    assert default_eps("HalfCheetah-v5") == 0.15
    assert default_eps("Ant-v5") == 0.15
    with pytest.raises(ValueError, match="eps"):
        default_eps("CartPole-v1")


# -- the ball invariant, with the normaliser's clip ---------------------------------------------


@pytest.mark.parametrize("kind", ["mlp", "lstm"])
@settings(max_examples=8, deadline=None)
@given(scale=st.sampled_from([0.1, 1.0, 1e3, 1e6]), seed=st.integers(0, 10_000),
       eps=st.sampled_from([0.0, 0.05, 0.3]))
def test_every_attack_stays_in_the_ball(agents, kind, scale, seed, eps):
    agent = agents[kind]
    rng = np.random.default_rng(seed)
    attacks = all_attacks(agent, eps, seed)
    B = 4
    for name, att in attacks.items():
        att.reset(B, seed)
        for _ in range(3):  # a few steps: LSTM mirrored states move
            raw = rng.normal(size=(B, D)) * scale
            s = agent.normalize(raw)  # clipped to +-10 for large raw observations
            assert np.abs(s).max() <= agent.normalizer.clip
            s_hat = att.perturb(s)
            assert s_hat.shape == s.shape and s_hat.dtype == np.float32
            assert np.abs(s_hat - s).max() <= eps + 1e-6, name
            assert np.all(np.isfinite(s_hat)), name


def test_perturbation_not_reclipped_at_normaliser_clip(agents):
    """The ball is centred on the CLIPPED observation and s_hat is not clipped again: on saturated
    components s_hat may leave [-10, 10] by up to eps (documented in attacks/protocol.py)."""
    agent = agents["mlp"]
    s = agent.normalize(np.full((64, D), 1e6))
    assert np.allclose(s, agent.normalizer.clip)
    att = RandomAttack(0.075, seed=3, obs_dim=D)
    att.reset(64)
    s_hat = att.perturb(s)
    assert np.abs(s_hat - s).max() <= 0.075 + 1e-6
    assert s_hat.max() > agent.normalizer.clip  # not re-clipped
    assert s_hat.max() <= agent.normalizer.clip + 0.075 + 1e-6


def test_single_observation_and_bad_input(agents):
    att = MADAttack(agents["mlp"], 0.1, seed=0)
    s = agents["mlp"].normalize(np.zeros(D))
    s_hat = att.perturb(s)
    assert s_hat.shape == (D,)
    with pytest.raises(ValueError, match="dimension"):
        att.perturb(np.zeros(D + 1))
    with pytest.raises(ValueError, match="batch"):
        att.perturb(np.zeros((3, D)))  # reset(batch=1) was in force
    with pytest.raises(ValueError, match="eps"):
        RandomAttack(-0.1)


# -- determinism --------------------------------------------------------------------------------


@pytest.mark.parametrize("kind", ["mlp", "lstm"])
def test_attacks_deterministic_given_seed(agents, kind):
    agent = agents[kind]
    rng = np.random.default_rng(1)
    obs = [agent.normalize(rng.normal(size=(3, D))) for _ in range(4)]
    first = all_attacks(agent, 0.1, seed=5)
    second = all_attacks(agent, 0.1, seed=5)
    other = all_attacks(agent, 0.1, seed=6)
    for name in first:
        outs = []
        for att in (first[name], second[name], other[name]):
            att.reset(3, seed=None)
            outs.append(np.stack([att.perturb(o) for o in obs]))
        np.testing.assert_array_equal(outs[0], outs[1], err_msg=name)
        # reset(seed) restarts the randomness and any recurrent state
        first[name].reset(3)
        again = np.stack([first[name].perturb(o) for o in obs])
        np.testing.assert_array_equal(outs[0], again, err_msg=name)
        if name in ("random", "critic", "mad", "rs", "snooping", "paad"):
            assert not np.array_equal(outs[0], outs[2]), name  # the seed matters


def test_lstm_adversary_state_reset_at_episode_start(agents):
    """Fix of a reference flaw: the LSTM adversary restarts from zeros at every episode."""
    agent = agents["lstm"]
    adv = tiny_agent("lstm", 9, D, D)
    att = OptimalAttack(agent, adv, 0.1)
    rng = np.random.default_rng(0)
    seq = [agent.normalize(rng.normal(size=(1, D))) for _ in range(5)]
    att.reset(1)
    out1 = [att.perturb(o) for o in seq]
    att.reset(1)
    out2 = [att.perturb(o) for o in seq]
    np.testing.assert_array_equal(np.stack(out1), np.stack(out2))
    assert not np.array_equal(out1[0], out1[1]) or not np.array_equal(seq[0], seq[1])


# -- exact worst cases on linear problems -------------------------------------------------------


def linear_agent(W: np.ndarray, v: np.ndarray | None = None, std=None) -> Agent:
    """mu(s) = W s (no hidden layer), V(s) = v . s, identity normaliser."""
    act_dim, obs_dim = W.shape
    arch = {"kind": "mlp", "obs_dim": obs_dim, "act_dim": act_dim, "hidden": [],
            "init_log_std": 0.0}
    pol, val = make_networks(arch)
    with torch.no_grad():
        pol.mean_net[0].weight.copy_(torch.from_numpy(W.astype(np.float32)))
        pol.mean_net[0].bias.zero_()
        if std is not None:
            pol.log_std.copy_(torch.log(torch.as_tensor(std, dtype=torch.float32)))
        if v is not None:
            val.net[0].weight.copy_(torch.from_numpy(v.astype(np.float32))[None])
            val.net[0].bias.zero_()
    norm = ObsNormalizer(obs_dim)  # mean 0, std 1 before any update
    return Agent(pol, val, norm, -np.ones(act_dim) * 1e3, np.ones(act_dim) * 1e3, arch,
                 {"env_id": "Hopper-v5"})


@pytest.mark.parametrize("noise", [False, True])
def test_mad_reaches_closed_form_vertex(noise):
    """mu(s) = w . s, one action dim: max over the ball of ((w . delta) / sigma)^2 is attained at
    delta = +-eps * sign(w) (a convex function of delta is maximised at a vertex; the objective is
    |w . delta|^2, largest where every term has the same sign). MAD finds it."""
    rng = np.random.default_rng(0)
    w = rng.normal(size=(1, 6))
    agent = linear_agent(w, std=[0.7])
    eps = 0.1
    s = rng.normal(size=(8, 6)).astype(np.float32)
    att = MADAttack(agent, eps, MADSettings(steps=30, step_eps=eps / 10, noise=noise), seed=2)
    att.reset(8)
    delta = att.perturb(s) - s
    best = eps * np.sign(w[0])
    for d in delta:
        assert np.allclose(d, best, atol=1e-6) or np.allclose(d, -best, atol=1e-6), d
    obj = ((delta @ w.T) / 0.7) ** 2
    np.testing.assert_allclose(obj[:, 0], (eps * np.abs(w).sum() / 0.7) ** 2, rtol=1e-5)


def test_mad_multi_output_matches_brute_force_on_vertices():
    """mu(s) = W s: the max of ||W delta / sigma||^2 over the cube is at a vertex (convexity);
    brute force over all 2^6 vertices, MAD (PGD, several restarts via seeds) reaches it."""
    rng = np.random.default_rng(3)
    W = rng.normal(size=(2, 6))
    sigma = np.array([0.5, 1.5])
    agent = linear_agent(W, std=sigma)
    eps = 0.05
    verts = np.array(np.meshgrid(*[[-1, 1]] * 6)).reshape(6, -1).T * eps
    best = (((verts @ W.T) / sigma) ** 2).sum(1).max()
    s = np.zeros((16, 6), np.float32)
    att = MADAttack(agent, eps, MADSettings(steps=40, step_eps=eps / 10, noise=True), seed=0)
    att.reset(16)
    delta = att.perturb(s) - s
    vals = (((delta @ W.T) / sigma) ** 2).sum(1)
    assert vals.max() >= best * (1 - 1e-5)
    assert np.all(vals <= best * (1 + 1e-5))


def test_critic_pgd_reaches_closed_form_minimum():
    """V(s) = v . s: the minimum over the ball is at delta = -eps * sign(v)."""
    rng = np.random.default_rng(1)
    v = rng.normal(size=6)
    agent = linear_agent(rng.normal(size=(1, 6)), v=v)
    eps = 0.08
    s = rng.normal(size=(5, 6)).astype(np.float32)
    att = CriticAttack(agent, eps, CriticSettings(steps=12, step_eps=eps / 5), seed=0)
    att.reset(5)
    delta = att.perturb(s) - s
    np.testing.assert_allclose(delta, np.broadcast_to(-eps * np.sign(v), delta.shape), atol=1e-6)


def test_rs_pgd_reaches_closed_form_minimum():
    """Q([s, a]) = q_s . s + q_a . a, mu(s') = W s': Q(s, mu(s')) is minimised at
    s' = s - eps * sign(W^T q_a)."""
    rng = np.random.default_rng(2)
    W = rng.normal(size=(2, 6))
    agent = linear_agent(W)
    q = MLPValueNet(8, ())
    qw = rng.normal(size=8)
    with torch.no_grad():
        q.net[0].weight.copy_(torch.from_numpy(qw.astype(np.float32))[None])
    eps = 0.05
    s = rng.normal(size=(4, 6)).astype(np.float32)
    att = RSAttack(agent, q, eps, steps=15, seed=0, step_eps=eps / 5)
    att.reset(4)
    delta = att.perturb(s) - s
    expect = -eps * np.sign(W.T @ qw[6:])
    np.testing.assert_allclose(delta, np.broadcast_to(expect, delta.shape), atol=1e-6)


@pytest.mark.parametrize("objective", ["cos+norm", "projection"])
def test_paad_actor_moves_action_toward_direction(objective):
    """Sign check of the PA-AD actor: with mu(s) = s (W = I), maximising
    CosSim(delta, d) + ||delta|| (or <delta, d>) for d = e_0 and small eps puts delta_0 = +eps
    (toward d). (The authors' public code adds sign(grad of -(cos + norm)), a descent step: see
    attacks/paad.py.)"""
    agent = linear_agent(np.eye(3))
    eps = 0.05
    s = np.zeros((2, 3), np.float32)
    d = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0]], np.float32)

    def mean_fn(x):
        return agent.policy_mean(x)[0]

    s_hat = paad_actor(mean_fn, s, d, eps, steps=10, gen=torch.Generator().manual_seed(0),
                       objective=objective)
    delta = s_hat - s
    cos = (delta * d).sum(1) / (np.linalg.norm(delta, axis=1) + 1e-12)
    assert np.all(cos > 0.9), cos
    assert delta[0, 0] >= 0.95 * eps and delta[1, 1] <= -0.95 * eps


@pytest.mark.parametrize("numpy_path", [False, True])
def test_paad_projection_actor_reaches_the_support_vertex(numpy_path):
    """``actor_objective="projection"`` maximises <mu(s_hat) - mu(s), d/|d|>: for mu(s) = W s its
    maximiser over the ball is the vertex s + eps * sign(W^T d), reached exactly from s, through
    the attack (director -> direction -> actor) on both the numpy and the autograd path."""
    rng = np.random.default_rng(7)
    W = rng.normal(size=(3, 8))
    eps = 0.075
    s = rng.normal(size=(5, 8)).astype(np.float32)
    director = tiny_agent("mlp", 3, 8, 3)
    att = PAADAttack(linear_agent(W), director, eps, actor_steps=10,
                     actor_objective="projection")
    if not numpy_path:
        att.target.np_mean = None
    att.reset(5)
    s_hat = att.perturb(s)
    d, _ = director.act(s, director.initial_state(5), deterministic=True)
    np.testing.assert_allclose(s_hat - s, eps * np.sign(np.clip(d, -1, 1) @ W), atol=1e-6)
    assert att.settings()["actor_objective"] == "projection"
    with pytest.raises(ValueError, match="objective"):
        PAADAttack(linear_agent(W), director, eps, actor_objective="cos")


@pytest.mark.parametrize("objective", ["cos+norm", "projection"])
def test_paad_numpy_objective_gradient_matches_autograd(agents, objective):
    from samdp.deep.attacks.paad import paad_objective, paad_objective_grad_np
    from samdp.deep.engine.numpy_nets import NumpyMLP

    agent = agents["mlp"]
    rng = np.random.default_rng(1)
    s = rng.normal(size=(6, D)).astype(np.float32)
    d = rng.normal(size=(6, A)).astype(np.float32)
    x_adv = s + rng.uniform(-0.05, 0.05, s.shape).astype(np.float32)
    f = paad_objective(agent.policy_net, torch.from_numpy(s), torch.from_numpy(d), objective)
    xt = torch.from_numpy(x_adv).requires_grad_(True)
    with torch.enable_grad():
        (g_torch,) = torch.autograd.grad(f(xt).sum(), xt)
    m = NumpyMLP.maybe(agent.policy_net)
    mu0, _ = m.forward(s)
    g_np = paad_objective_grad_np(m, mu0, d, x_adv, objective)
    np.testing.assert_allclose(g_np, g_torch.numpy(), rtol=1e-3, atol=1e-5)
    with pytest.raises(ValueError, match="objective"):
        paad_objective_grad_np(m, mu0, d, x_adv, "cosine")


@pytest.mark.parametrize("objective", ["cos+norm", "projection", "memory"])
@pytest.mark.parametrize("victim", ["mlp", "lstm"])
@pytest.mark.parametrize("B", [1, 5])
def test_paad_numpy_actor_equals_step_by_step_reference_bit_for_bit(agents, objective, victim, B):
    """The actor's PGD (bounds, unit direction, the head's gradient and the later steps' input
    projection computed once per call) gives exactly the iterates of the plain loop: the
    objective's gradient by forward + vjp (rollout + rollout_vjp) and project_linf at every
    step."""
    from samdp.deep.attacks.paad import paad_actor_np, paad_objective_grad_np
    from samdp.deep.attacks.projection import project_linf
    from samdp.deep.engine.numpy_nets import NumpyLSTMStep, NumpyMLP

    rng = np.random.default_rng(3)
    eps, steps, horizon = 0.1, 7, 2
    s = rng.normal(size=(B, D)).astype(np.float32)
    d = rng.normal(size=(B, A)).astype(np.float32)
    if victim == "mlp":
        m = NumpyMLP.maybe(agents["mlp"].policy_net)
    else:
        net = tiny_agent("lstm", seed=5).policy_net
        H = net.hidden_size
        m = NumpyLSTMStep.maybe(net).bind(rng.normal(size=(B, H)).astype(np.float32),
                                          rng.normal(size=(B, H)).astype(np.float32))
    got = paad_actor_np(m, s, d, eps, steps, np.random.default_rng(9), objective, horizon)
    mu0, _ = m.forward(s)
    unit = d / (np.linalg.norm(d, axis=-1, keepdims=True) + 1e-8)

    def reference_grad(x):  # the objectives' gradients written out, step by step
        if objective == "cos+norm":
            return paad_objective_grad_np(m, mu0, d, x, objective)
        if objective == "memory" and victim == "lstm":
            mus, caches = m.rollout(x, s, horizon)
            return m.rollout_vjp(caches, np.broadcast_to(unit[:, None], mus.shape)
                                 .astype(np.float32))
        mu, hs = m.forward(x)
        return m.vjp(hs, np.broadcast_to(unit, mu.shape).astype(np.float32))

    st = eps / steps
    x = (s + np.random.default_rng(9).uniform(-st, st, s.shape).astype(np.float32)
         if objective == "cos+norm" else s)
    x = project_linf(x, s, eps)
    for _ in range(steps):
        x = project_linf((x + st * np.sign(reference_grad(x))).astype(np.float32), s, eps)
    assert np.abs(got - s).max() > 0.5 * eps  # the actor moved
    np.testing.assert_array_equal(got, x)


# -- the adversary MDP -------------------------------------------------------------------------


@pytest.mark.parametrize("mode", ["state", "direction"])
@pytest.mark.parametrize("kind", ["mlp", "lstm"])
def test_adversary_reward_is_exactly_minus_agent_reward(agents, mode, kind):
    """Replay the victim on the perturbed observations in a second copy of the env: the adversary's
    reward is exactly minus the env reward the victim gets, step by step."""
    victim = agents[kind]
    env = AdversaryEnv("Hopper-v5", victim, eps=0.075, mode=mode, actor_steps=2)
    ref = gym.make("Hopper-v5")
    s, _ = env.reset(seed=11)
    obs_ref, _ = ref.reset(seed=11)
    np.testing.assert_array_equal(s, victim.normalize(obs_ref))
    rng = np.random.default_rng(0)
    state = victim.initial_state(1)
    n = 0
    for _ in range(60):
        a = rng.normal(size=env.action_space.shape).astype(np.float32) * 2
        s, r_adv, term, trunc, info = env.step(a)
        o_hat = info["obs_hat"]
        assert np.abs(o_hat - victim.normalize(obs_ref)).max() <= 0.075 + 1e-6
        a_v, state = victim.act_normalized(o_hat, state, deterministic=True)
        # the env runs a numpy copy of the victim: same action up to float rounding
        np.testing.assert_allclose(info["victim_action"], a_v, atol=1e-5)
        obs_ref, r, term_r, trunc_r, _ = ref.step(info["victim_action"])
        assert r_adv == -r and info["victim_reward"] == r
        assert (term, trunc) == (term_r, trunc_r)
        n += 1
        if term or trunc:
            break
    assert n > 0
    if mode == "state":  # s_hat = s + eps * hardtanh(a)
        env.reset(seed=3)
        a = np.array([5.0, -5.0] + [0.5] * (D - 2), np.float32)
        s0 = env._s.copy()
        _, _, _, _, info = env.step(a)
        np.testing.assert_allclose(info["obs_hat"] - s0, 0.075 * np.clip(a, -1, 1), atol=1e-6)
    env.close()
    ref.close()


def test_adversary_env_direction_mode_uses_the_chosen_actor_objective():
    """The director's env runs the actor it is told to: with the projection objective and a
    linear victim, what the victim sees is the vertex s + eps * sign(W^T hardtanh(a))."""
    W = np.random.default_rng(3).normal(size=(A, D))
    env = AdversaryEnv("Hopper-v5", linear_agent(W), eps=0.075, mode="direction", actor_steps=5,
                       actor_objective="projection")
    env.reset(seed=0)
    a = np.array([2.0, -0.3, 0.7], np.float32)
    s0 = env._s.copy()
    _, _, _, _, info = env.step(a)
    np.testing.assert_allclose(info["obs_hat"] - s0, 0.075 * np.sign(W.T @ np.clip(a, -1, 1)),
                               atol=1e-6)
    env.close()
    with pytest.raises(ValueError, match="objective"):
        AdversaryEnv("Hopper-v5", linear_agent(W), eps=0.075, mode="direction",
                     actor_objective="norm")


def test_train_adversary_with_project_ppo(agents):
    """A few hundred steps of the real PPO on the adversary MDP: the pipeline runs, the adversary
    acts on the victim's state space, and the recorded victim return is minus PPO's return."""
    pytest.importorskip("samdp.deep.engine.ppo")
    from samdp.deep.attacks.optimal import AdversarySettings, train_adversary

    victim = agents["mlp"]
    got = []
    res = train_adversary(victim, 0.075, AdversarySettings(steps=256, num_steps=128), seed=0,
                          callback=got.append)
    adv = res.adversary
    assert adv.act_dim == D and adv.obs_dim == D
    assert len(res.history) == 2
    for st_ in got:
        if not math.isnan(st_["ep_return"]):
            assert st_["victim_return"] == -st_["ep_return"]
    att = OptimalAttack(victim, adv, 0.075)
    s = victim.normalize(np.random.default_rng(0).normal(size=(1, D)))
    assert np.abs(att.perturb(s) - s).max() <= 0.075 + 1e-6


def test_adversary_env_runs_a_victim_without_numpy_copies_exactly_and_registers_nothing(agents):
    """The victim reaches the adversary's env through ``env_fn`` (no Gymnasium id is registered
    while an adversary trains); a policy network outside the numpy-copied family (here with a
    ReLU) is never run through a wrong numpy copy: the env acts through its torch policy_mean."""
    from samdp.deep.attacks.optimal import AdversarySettings, train_adversary

    victim = tiny_agent("mlp", seed=9)
    victim.policy_net.mean_net.append(torch.nn.ReLU())  # not the Linear/Tanh family
    from samdp.deep.attacks.victims import TorchVictim

    env = AdversaryEnv("Hopper-v5", victim, eps=0.075)
    assert isinstance(env._victim_np, TorchVictim)
    s, _ = env.reset(seed=0)
    _, _, _, _, info = env.step(np.zeros(env.action_space.shape, np.float32))
    with torch.no_grad():
        want = victim.policy_mean(torch.from_numpy(info["obs_hat"][None]), None)[0][0].numpy()
    np.testing.assert_array_equal(info["victim_action"],
                                  np.clip(want, victim.action_low, victim.action_high))
    assert (info["victim_action"] >= 0).all()  # the ReLU was applied
    ids = set(gym.registry)
    train_adversary(agents["mlp"], 0.075, AdversarySettings(steps=64, num_steps=64))
    assert set(gym.registry) == ids


@pytest.mark.parametrize("kind,setting,expect", [("lstm", None, 1), ("mlp", None, 32),
                                                  ("lstm", 4, 4)])
def test_adversary_minibatches_default_by_family_and_can_be_set(agents, kind, setting, expect):
    pytest.importorskip("samdp.deep.engine.ppo")
    from samdp.deep.attacks.optimal import AdversarySettings, train_adversary

    res = train_adversary(agents[kind], 0.075, AdversarySettings(steps=128, num_steps=128,
                                                                 num_minibatches=setting))
    assert res.adversary.meta["config"]["num_minibatches"] == expect
    assert res.adversary.recurrent == (kind == "lstm")


def test_adversary_train_seed_replaces_the_attack_seed(agents):
    """``train_seed`` alone decides the adversary: same train_seed, different call seeds ->
    identical parameters; another train_seed -> different ones."""
    pytest.importorskip("samdp.deep.engine.ppo")
    import torch

    from samdp.deep.attacks.optimal import AdversarySettings, train_adversary

    victim = agents["mlp"]

    def params(call_seed: int, train_seed: int | None) -> torch.Tensor:
        s = AdversarySettings(steps=128, num_steps=64, train_seed=train_seed)
        adv = train_adversary(victim, 0.075, s, seed=call_seed).adversary
        return torch.cat([p.detach().flatten() for p in adv.policy_net.parameters()])

    a, b, c = params(0, 7), params(5, 7), params(0, 8)
    assert torch.equal(a, b)
    assert not torch.equal(a, c)
    assert torch.equal(params(7, None), a)


# -- Robust Sarsa: true successors -------------------------------------------------------------


def test_rs_data_successors_are_true_successors(agents):
    agent = agents["mlp"]
    data = collect_sarsa_data(agent, 300, "Hopper-v5", seed=0)
    assert len(data) == 300
    assert data.terminated_t.any()  # the tiny agent falls: episode ends are covered
    # within an episode, the successor of t is row t + 1 (state and the action actually taken)
    cont = ~data.terminated_t[:-1]
    same = np.all(data.s_next_t[:-1] == data.s_t[1:], axis=1)
    assert np.all(same[cont])
    assert np.all(np.all(data.a_next_t[:-1] == data.a_t[1:], axis=1)[cont])
    # after an episode end, row t + 1 starts a new episode: NOT the successor
    ends = np.flatnonzero(data.terminated_t[:-1])
    assert not np.any(same[ends])


def test_td_targets_pair_true_successors_across_shuffling():
    """Q(s, a) = s_0 (a linear probe): the target of row i in a shuffled minibatch must be
    r_i + gamma (1 - term_i) s_next_i[0], i.e. computed from row i's OWN successor; the reference's
    pairing (q[1:] of the shuffled batch) gives something else."""
    rng = np.random.default_rng(0)
    N, Dd, Aa = 64, 3, 2
    data = SarsaData(rng.normal(size=(N, Dd)).astype(np.float32),
                     rng.normal(size=(N, Aa)).astype(np.float32),
                     rng.normal(size=N).astype(np.float32), rng.random(N) < 0.2,
                     rng.normal(size=(N, Dd)).astype(np.float32),
                     rng.normal(size=(N, Aa)).astype(np.float32))
    q = MLPValueNet(Dd + Aa, ())
    with torch.no_grad():
        q.net[0].weight.zero_()
        q.net[0].weight[0, 0] = 1.0
        q.net[0].bias.zero_()
    gamma = 0.9
    mbs = minibatch_indices(N, 4, np.random.default_rng(1))
    assert sorted(np.concatenate(mbs).tolist()) == list(range(N))
    assert not np.array_equal(np.concatenate(mbs), np.arange(N))  # really shuffled
    for idx in mbs:
        y = td_targets(q, data, idx, gamma).numpy()
        expect = data.r_t[idx] + gamma * (~data.terminated_t[idx]) * data.s_next_t[idx, 0]
        np.testing.assert_allclose(y, expect, rtol=1e-6, atol=1e-6)
        wrong = data.r_t[idx][:-1] + gamma * (~data.terminated_t[idx][:-1]) * \
            data.s_t[idx][1:, 0]  # the reference's shuffled-neighbour pairing
        assert not np.allclose(y[:-1], wrong)


# -- the numpy fast path equals autograd ---------------------------------------------------------


def test_numpy_mlp_forward_and_vjp_match_torch(agents):
    from samdp.deep.engine.numpy_nets import NumpyMLP

    agent = agents["mlp"]
    rng = np.random.default_rng(0)
    x = rng.normal(size=(7, D)).astype(np.float32)
    g_out = rng.normal(size=(7, A)).astype(np.float32)
    m = NumpyMLP.maybe(agent.policy_net)
    out, hs = m.forward(x)
    xt = torch.from_numpy(x).requires_grad_(True)
    with torch.enable_grad():
        mu = agent.policy_net(xt)
        (g,) = torch.autograd.grad((mu * torch.from_numpy(g_out)).sum(), xt)
    np.testing.assert_allclose(out, mu.detach().numpy(), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(m.vjp(hs, g_out), g.numpy(), rtol=1e-4, atol=1e-5)
    assert NumpyMLP.maybe(agents["lstm"].policy_net) is None


def test_numpy_lstm_step_forward_and_vjp_match_torch():
    """One LSTM policy step from a non-zero state: same mean action and input gradient."""
    from samdp.deep.engine.networks import LSTMState
    from samdp.deep.engine.numpy_nets import NumpyLSTMStep

    agent = tiny_agent("lstm", seed=4)
    rng = np.random.default_rng(4)
    B, H = 6, agent.policy_net.hidden_size
    x = rng.normal(size=(B, D)).astype(np.float32)
    h, c = (rng.normal(size=(B, H)).astype(np.float32) for _ in range(2))
    g_out = rng.normal(size=(B, A)).astype(np.float32)
    xt = torch.from_numpy(x).requires_grad_(True)
    with torch.enable_grad():
        mu, _ = agent.policy_net(xt[:, None], LSTMState(torch.from_numpy(h)[None],
                                                        torch.from_numpy(c)[None]))
        (g,) = torch.autograd.grad((mu[:, 0] * torch.from_numpy(g_out)).sum(), xt)
    m = NumpyLSTMStep.maybe(agent.policy_net).bind(h, c)
    out, cache = m.forward(x)
    np.testing.assert_allclose(out, mu[:, 0].detach().numpy(), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(m.vjp(cache, g_out), g.numpy(), rtol=1e-4, atol=1e-6)
    assert NumpyLSTMStep.maybe(tiny_agent("mlp").policy_net) is None


def test_paad_on_lstm_victim_numpy_path_equals_torch_path():
    """PA-AD through an LSTM victim: the numpy actor, bound to the mirrored state, perturbs exactly
    as the autograd actor, step after step of an episode (so the state is tracked right)."""
    agent = tiny_agent("lstm", seed=5)
    director = tiny_agent("lstm", seed=6, act_dim=A)
    fast, slow = (PAADAttack(agent, director, 0.075, actor_steps=4, seed=0,
                             actor_objective="projection") for _ in range(2))
    slow._np_lstm = None
    assert fast._np_lstm is not None
    rng = np.random.default_rng(5)
    fast.reset(3)
    slow.reset(3)
    for _ in range(6):
        s = rng.normal(size=(3, D)).astype(np.float32)
        np.testing.assert_allclose(fast.perturb(s), slow.perturb(s), atol=1e-6)


@pytest.mark.parametrize("objective", ["cos+norm", "projection"])
def test_paad_objective_gradient_through_lstm_step_matches_autograd(objective):
    from samdp.deep.attacks.paad import paad_objective, paad_objective_grad_np
    from samdp.deep.engine.networks import LSTMState
    from samdp.deep.engine.numpy_nets import NumpyLSTMStep

    agent = tiny_agent("lstm", seed=7)
    rng = np.random.default_rng(7)
    H = agent.policy_net.hidden_size
    s = rng.normal(size=(4, D)).astype(np.float32)
    d = rng.normal(size=(4, A)).astype(np.float32)
    h, c = (rng.normal(size=(4, H)).astype(np.float32) for _ in range(2))
    x_adv = s + rng.uniform(-0.05, 0.05, s.shape).astype(np.float32)
    st = LSTMState(torch.from_numpy(h)[None], torch.from_numpy(c)[None])
    f = paad_objective(lambda t: agent.policy_mean(t, st)[0], torch.from_numpy(s),
                       torch.from_numpy(d), objective)
    xt = torch.from_numpy(x_adv).requires_grad_(True)
    with torch.enable_grad():
        (g_torch,) = torch.autograd.grad(f(xt).sum(), xt)
    m = NumpyLSTMStep.maybe(agent.policy_net).bind(h, c)
    mu0, _ = m.forward(s)
    np.testing.assert_allclose(paad_objective_grad_np(m, mu0, d, x_adv, objective),
                               g_torch.numpy(), rtol=1e-3, atol=1e-6)


@pytest.mark.parametrize("noise", [False, True])
def test_mad_torch_path_reaches_closed_form_vertex(noise):
    rng = np.random.default_rng(5)
    w = rng.normal(size=(1, 5))
    agent = linear_agent(w)
    eps = 0.1
    s = rng.normal(size=(6, 5)).astype(np.float32)
    att = MADAttack(agent, eps, MADSettings(steps=30, step_eps=eps / 10, noise=noise), seed=1)
    att.target.np_mean = None  # force the autograd path
    att.reset(6)
    delta = att.perturb(s) - s
    best = eps * np.sign(w[0])
    for d in delta:
        assert np.allclose(d, best, atol=1e-6) or np.allclose(d, -best, atol=1e-6), d


def test_learned_attack_lrs_follow_the_paper_protocol():
    """1x of the adversary lr grid: an ATLA agent's training-adversary rates, else 10x the agent's
    (the reference code's scan); the scales multiply it, explicit rates replace it."""
    from types import SimpleNamespace

    from samdp.deep.attacks.optimal import AdversarySettings, adversary_lrs, victim_lrs

    ppo = SimpleNamespace(meta={"config": {"policy_lr": 3e-4, "value_lr": 2.5e-4}})
    atla = SimpleNamespace(meta={"config": {"policy_lr": 1e-3, "value_lr": 3e-4,
                                            "adv_policy_lr": 3e-3, "adv_value_lr": 1e-2}})
    assert np.allclose(victim_lrs(ppo), (3e-3, 2.5e-3))
    assert victim_lrs(atla) == (3e-3, 1e-2)
    assert np.allclose(victim_lrs(SimpleNamespace(meta={})), (3e-3, 2.5e-3))
    assert np.allclose(adversary_lrs(atla, AdversarySettings(lr_scale=0.3, value_lr_scale=3.0)),
                       (9e-4, 3e-2))
    assert np.allclose(adversary_lrs(ppo, AdversarySettings(policy_lr=1e-3, value_lr_scale=0.5)),
                       (1e-3, 1.25e-3))


def test_rs_grid_subset_is_evenly_spaced_and_keeps_the_ends():
    from samdp.deep.attacks import get_attack

    rs = get_attack("rs")
    full = rs.grid_points()
    assert len(full) == 30 and rs.grid_subset(30) == full and rs.grid_subset(99) == full
    for n in (2, 3, 6, 10):
        sub = rs.grid_subset(n)
        assert len(sub) == n and sub[0] == full[0] and sub[-1] == full[-1]
        idx = [full.index(x) for x in sub]
        assert idx == sorted(idx) and max(idx[1:] - np.asarray(idx[:-1])) <= -(-29 // (n - 1))
