"""Learned attacks that see through an LSTM victim's memory: the memory-observing adversary MDP
holds the victim's true recurrent state, perturbations stay in the ball, the PA-AD memory
objective's numpy gradient equals autograd, training is seeded, and the default (black-box)
settings train exactly the adversaries they trained before the memory options existed."""

from __future__ import annotations

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")
gym = pytest.importorskip("gymnasium")

from test_attacks import A, D, tiny_agent  # noqa: E402  (pytest puts tests/deep on sys.path)

from samdp.deep.agents.agent import load_agent, save_agent  # noqa: E402
from samdp.deep.attack import main as attack_main  # noqa: E402
from samdp.deep.attacks import (  # noqa: E402
    AdversaryEnv,
    OptimalAttack,
    PAADAttack,
    attack_names,
    get_attack,
)
from samdp.deep.attacks.optimal import (  # noqa: E402
    AdversarySettings,
    MemoryAdversarySettings,
    MemoryPAADSettings,
    train_adversary,
)
from samdp.deep.attacks.paad import (  # noqa: E402
    memory_rollout,
    paad_objective,
    paad_objective_grad_np,
)
from samdp.deep.attacks.victims import memory_view, observes_memory  # noqa: E402
from samdp.deep.engine.networks import LSTMState  # noqa: E402
from samdp.deep.engine.numpy_nets import NumpyLSTMStep, lstm_snapshot  # noqa: E402

EPS = 0.075


@pytest.fixture(scope="module")
def lstm_victim():
    return tiny_agent("lstm", seed=0)


def _params(agent) -> np.ndarray:
    return torch.cat([p.detach().flatten() for p in agent.policy_net.parameters()]).numpy()


# -- the memory view ---------------------------------------------------------------------------


@pytest.mark.parametrize("mode,objective", [("state", "projection"), ("direction", "memory")])
def test_memory_observation_is_the_victims_recurrent_state(lstm_victim, mode, objective):
    """Step the victim by hand (its torch network and an independent numpy step) on what it saw:
    the adversary's observation is [clean state, h, c] of the victim's state BEFORE it consumes
    the next perturbed observation, and every perturbation stays in the ball."""
    v = lstm_victim
    H = v.policy_net.hidden_size
    env = AdversaryEnv("Hopper-v5", v, EPS, mode=mode, observe_memory=True, actor_steps=3,
                       actor_objective=objective, memory_horizon=2)
    assert env.observation_space.shape == (D + 2 * H,)
    ref = gym.make("Hopper-v5")
    obs, _ = env.reset(seed=5)
    raw, _ = ref.reset(seed=5)
    snap = lstm_snapshot(v.policy_net)
    h = c = np.zeros((1, H), np.float32)
    state = v.initial_state(1)
    rng = np.random.default_rng(1)
    moved = False
    for t in range(40):
        s = v.normalize(raw)
        np.testing.assert_array_equal(obs[:D], s)
        np.testing.assert_array_equal(obs[D:], np.concatenate([h[0], c[0]]))  # numpy copy
        np.testing.assert_allclose(obs[D:D + H], state.h[0, 0].numpy(), atol=1e-5)  # torch
        np.testing.assert_allclose(obs[D + H:], state.c[0, 0].numpy(), atol=1e-5)
        moved |= t > 0 and np.abs(obs[D:]).max() > 0
        a = rng.normal(size=env.action_space.shape).astype(np.float32) * 2
        obs, _, term, trunc, info = env.step(a)
        o_hat = info["obs_hat"]
        assert np.abs(o_hat - s).max() <= EPS + 1e-6
        _, h, c = snap(o_hat[None], h, c)
        a_v, state = v.act_normalized(o_hat, state, deterministic=True)
        np.testing.assert_allclose(info["victim_action"], a_v, atol=1e-5)
        raw, _, term_r, trunc_r, _ = ref.step(info["victim_action"])
        assert (term, trunc) == (term_r, trunc_r)
        if term or trunc:
            break
    assert moved  # the memory part is not trivially zero
    env.close()
    ref.close()


def test_memory_view_of_a_memoryless_victim_is_the_state():
    v = tiny_agent("mlp")
    env = AdversaryEnv("Hopper-v5", v, EPS, observe_memory=True)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.shape == (D,)
    np.testing.assert_array_equal(obs, env._s)
    np.testing.assert_array_equal(memory_view(obs, None), obs)
    env.close()


class _TwoNodeController:
    """A finite-state controller victim (2 memory nodes, one-hot memory): the node flips when
    the first observed coordinate is positive; the action is the node's constant."""

    memory_size = 2

    def reset(self, batch: int = 1) -> None:
        self.node = np.zeros(batch, int)

    def memory(self) -> np.ndarray:
        return np.eye(2, dtype=np.float32)[self.node]

    def step(self, x: np.ndarray) -> np.ndarray:
        self.node = np.where(x[:, 0] > 0, 1 - self.node, self.node)
        return np.where(self.node[:, None] == 1, 0.5, -0.5).astype(np.float32) * np.ones((1, A))


class _FSCVictim:
    """The duck-typed victim the deep attacks take (no policy network): its own numpy copy."""

    obs_dim, act_dim, recurrent, meta = D, A, False, {"env_id": "Hopper-v5"}
    action_low, action_high = -np.ones(A, np.float32), np.ones(A, np.float32)

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        return np.asarray(obs, np.float32)

    def numpy_victim(self) -> _TwoNodeController:
        return _TwoNodeController()


def test_a_victim_with_its_own_memory_is_attacked_through_its_numpy_victim():
    """The hook a tabular finite-state controller uses: the memory-observing adversary MDP reads
    the controller's node, stepped on what it saw, and the test-time attack mirrors it."""
    v = _FSCVictim()
    env = AdversaryEnv("Hopper-v5", v, EPS, observe_memory=True)
    assert env.observation_space.shape == (D + 2,)
    adv = tiny_agent("mlp", seed=2, obs_dim=D + 2, act_dim=D)
    att = OptimalAttack(v, adv, EPS)
    att.reset(1)
    obs, _ = env.reset(seed=0)
    node, seen = 0, set()
    for _ in range(30):
        np.testing.assert_array_equal(obs[D:], np.eye(2)[node])
        seen.add(node)
        a, _ = adv.act(obs, None, deterministic=True)
        x_hat = att.perturb(obs[:D])
        obs, _, term, trunc, info = env.step(a)
        np.testing.assert_array_equal(x_hat, info["obs_hat"])
        node = 1 - node if info["obs_hat"][0] > 0 else node
        np.testing.assert_array_equal(info["victim_action"], np.full(A, 0.5 if node else -0.5))
        if term or trunc:
            break
    assert seen == {0, 1}
    with pytest.raises(ValueError, match="no numpy copy"):  # PA-AD needs its gradients
        AdversaryEnv("Hopper-v5", v, EPS, mode="direction")
    env.close()
    trained = train_adversary(v, EPS, MemoryAdversarySettings(steps=64, num_steps=64)).adversary
    assert trained.obs_dim == D + 2 and not trained.recurrent


def test_test_time_attacks_feed_the_adversary_what_it_trained_on(lstm_victim):
    """The attacks mirror the victim's memory at test time: on the same episode they perturb
    exactly as the training env does when it is driven by the same adversary's mean actions."""
    v = lstm_victim
    H = v.policy_net.hidden_size
    for mode, settings in (("state", MemoryAdversarySettings), ("direction", MemoryPAADSettings)):
        adv = train_adversary(v, EPS, settings(steps=64, num_steps=64, actor_steps=2,
                                               memory_horizon=2), mode=mode, seed=1).adversary
        assert adv.obs_dim == D + 2 * H and not adv.recurrent
        att = (OptimalAttack(v, adv, EPS) if mode == "state"
               else PAADAttack(v, adv, EPS, seed=0))
        assert att.settings()["observe_memory"] is True
        env = AdversaryEnv("Hopper-v5", v, EPS, mode=mode, observe_memory=True, actor_steps=2,
                           actor_objective=settings.actor_objective, memory_horizon=2)
        obs, _ = env.reset(seed=2)
        att.reset(1)
        for _ in range(25):
            a, _ = adv.act(obs, None, deterministic=True)
            x_hat = att.perturb(obs[:D])
            obs, _, term, trunc, info = env.step(a)
            np.testing.assert_allclose(x_hat, info["obs_hat"], atol=1e-5)
            if term or trunc:
                break
        env.close()


def test_memory_adversary_input_size_is_checked(lstm_victim):
    v = lstm_victim
    H = v.policy_net.hidden_size
    assert observes_memory(v, tiny_agent("mlp", 1, D, D)) is False
    assert observes_memory(v, tiny_agent("mlp", 1, D + 2 * H, D)) is True
    with pytest.raises(ValueError, match="not an adversary of this victim"):
        OptimalAttack(v, tiny_agent("mlp", 1, D + H, D), EPS)
    with pytest.raises(ValueError, match="not an adversary of this victim"):
        OptimalAttack(tiny_agent("mlp"), tiny_agent("mlp", 1, D + 2 * H, D), EPS)


def test_memory_settings_are_validated():
    with pytest.raises(ValueError, match="memory_horizon"):
        AdversarySettings(memory_horizon=-1)
    with pytest.raises(ValueError, match="memory_horizon"):
        AdversarySettings(memory_horizon=1.5)
    with pytest.raises(ValueError, match="observe_memory"):
        AdversarySettings(observe_memory="yes")
    with pytest.raises(ValueError, match="objective"):
        AdversarySettings(actor_objective="future")


# -- the PA-AD memory objective ----------------------------------------------------------------


def _random_state(H: int, B: int, seed: int):
    rng = np.random.default_rng(seed)
    return tuple((0.5 * rng.normal(size=(B, H))).astype(np.float32) for _ in range(2))


@pytest.mark.parametrize("horizon", [0, 1, 3])
def test_memory_objective_numpy_gradient_matches_autograd(horizon):
    """The hand-written gradient through the LSTM step, its recurrent state and the next
    ``horizon`` actions equals autograd through the victim's torch network."""
    v = tiny_agent("lstm", seed=7)
    H = v.policy_net.hidden_size
    rng = np.random.default_rng(horizon)
    B = 4
    s = rng.normal(size=(B, D)).astype(np.float32)
    d = rng.normal(size=(B, A)).astype(np.float32)
    h, c = _random_state(H, B, horizon)
    x_adv = s + rng.uniform(-EPS, EPS, s.shape).astype(np.float32)
    st = LSTMState(torch.from_numpy(h)[None], torch.from_numpy(c)[None])
    s_t = torch.from_numpy(s)
    f = paad_objective(memory_rollout(v.policy_mean, st, s_t, horizon), s_t, torch.from_numpy(d),
                       "memory")
    xt = torch.from_numpy(x_adv).requires_grad_(True)
    with torch.enable_grad():
        (g_torch,) = torch.autograd.grad(f(xt).sum(), xt)
    m = NumpyLSTMStep.maybe(v.policy_net).bind(h, c)
    mu0, _ = m.forward(s)
    g_np = paad_objective_grad_np(m, mu0, d, x_adv, "memory", x_next=s, horizon=horizon)
    np.testing.assert_allclose(g_np, g_torch.numpy(), rtol=1e-3, atol=1e-6)
    g_proj = paad_objective_grad_np(m, mu0, d, x_adv, "projection")
    if horizon == 0:
        np.testing.assert_array_equal(g_np, g_proj)
    else:  # the later actions' terms count
        assert np.abs(g_np - g_proj).max() > 1e-4


def test_numpy_lstm_rollout_and_its_vjp_match_autograd():
    """The rollout's actions and the backward pass for arbitrary output gradients (not only the
    memory objective's) against torch."""
    v = tiny_agent("lstm", seed=8)
    H, K, B = v.policy_net.hidden_size, 4, 3
    rng = np.random.default_rng(8)
    x, x_next = (rng.normal(size=(B, D)).astype(np.float32) for _ in range(2))
    h, c = _random_state(H, B, 8)
    g_out = rng.normal(size=(B, K, A)).astype(np.float32)
    st = LSTMState(torch.from_numpy(h)[None], torch.from_numpy(c)[None])
    xt = torch.from_numpy(x).requires_grad_(True)
    with torch.enable_grad():
        mus = memory_rollout(v.policy_mean, st, torch.from_numpy(x_next), K - 1)(xt)
        (g,) = torch.autograd.grad((mus * torch.from_numpy(g_out)).sum(), xt)
    m = NumpyLSTMStep.maybe(v.policy_net).bind(h, c)
    out, caches = m.rollout(x, x_next, K - 1)
    np.testing.assert_allclose(out, mus.detach().numpy(), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(m.rollout_vjp(caches, g_out), g.numpy(), rtol=1e-3, atol=1e-6)


def test_memory_actor_numpy_path_equals_torch_path(lstm_victim):
    """PA-AD with the memory objective through an LSTM victim: the numpy actor and the autograd
    actor (torch rollout) perturb alike, step after step (the mirrored state is tracked)."""
    v = lstm_victim
    H = v.policy_net.hidden_size
    director = tiny_agent("mlp", seed=6, obs_dim=D + 2 * H, act_dim=A)
    fast, slow = (PAADAttack(v, director, EPS, actor_steps=4, seed=0, actor_objective="memory",
                             memory_horizon=3) for _ in range(2))
    slow._np_lstm = None
    rng = np.random.default_rng(5)
    fast.reset(3)
    slow.reset(3)
    for _ in range(6):
        s = rng.normal(size=(3, D)).astype(np.float32)
        out = fast.perturb(s)
        np.testing.assert_allclose(out, slow.perturb(s), atol=1e-6)
        assert np.abs(out - s).max() <= EPS + 1e-6


def test_memory_objective_on_a_memoryless_victim_is_the_projection_objective():
    v = tiny_agent("mlp", seed=3)
    director = tiny_agent("mlp", seed=4, obs_dim=D, act_dim=A)
    a, b = (PAADAttack(v, director, EPS, actor_steps=3, seed=0, actor_objective=o,
                       memory_horizon=3) for o in ("memory", "projection"))
    s = np.random.default_rng(0).normal(size=(2, D)).astype(np.float32)
    a.reset(2)
    b.reset(2)
    np.testing.assert_array_equal(a.perturb(s), b.perturb(s))
    a.target.np_mean = None  # the torch path too
    b.target.np_mean = None
    np.testing.assert_allclose(a.perturb(s), b.perturb(s), atol=1e-6)


# -- seeding, defaults, registry ---------------------------------------------------------------

@pytest.mark.parametrize("kind,mode", [("mlp", "state"), ("mlp", "direction"), ("lstm", "state"),
                                       ("lstm", "direction")])
def test_memory_entries_with_their_switches_off_train_the_default_adversary(kind, mode):
    """The memory entries' settings with the memory view and objective switched off give exactly
    the default (paper's black-box) adversary: the memory code paths leave it untouched."""
    cls = MemoryAdversarySettings if mode == "state" else MemoryPAADSettings
    base = dict(steps=128, num_steps=64, actor_steps=2)
    default = train_adversary(tiny_agent(kind), EPS, AdversarySettings(**base), mode=mode, seed=3)
    off = cls(**base, observe_memory=False, actor_objective="projection")
    again = train_adversary(tiny_agent(kind), EPS, off, mode=mode, seed=3)
    np.testing.assert_array_equal(_params(default.adversary), _params(again.adversary))
    assert default.adversary.obs_dim == tiny_agent(kind).obs_dim  # the clean state only


@pytest.mark.parametrize("mode,settings", [("state", MemoryAdversarySettings),
                                           ("direction", MemoryPAADSettings)])
def test_memory_adversary_training_is_seeded(lstm_victim, mode, settings):
    def train(seed: int) -> np.ndarray:
        s = settings(steps=128, num_steps=64, actor_steps=2, memory_horizon=2)
        return _params(train_adversary(lstm_victim, EPS, s, mode=mode, seed=seed).adversary)

    a, b, c = train(0), train(0), train(1)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_memory_attacks_are_registry_entries_next_to_their_black_box_versions():
    names = attack_names()
    assert names.index("optimal-memory") == names.index("optimal") + 1
    assert names.index("paad-memory") == names.index("paad") + 1
    assert attack_names(trained="rl") == ("optimal", "optimal-memory", "paad", "paad-memory")
    # the entries are presets of the same settings: the same switch on the plain entries
    assert get_attack("optimal-memory").make_settings({}) == \
        MemoryAdversarySettings() and MemoryAdversarySettings().observe_memory
    p = get_attack("paad-memory").make_settings({})
    assert (p.observe_memory, p.actor_objective) == (True, "memory")
    assert get_attack("optimal").make_settings({"observe_memory": True}).observe_memory
    assert not get_attack("optimal").make_settings({}).observe_memory
    assert get_attack("paad").make_settings({}).actor_objective == "projection"


def test_cli_set_observe_memory_trains_a_memory_observing_mlp_adversary(lstm_victim, tmp_path):
    (tmp_path / "agent").mkdir()
    save_agent(lstm_victim, tmp_path / "agent" / "agent.pt")
    out = tmp_path / "opt"
    rc = attack_main(["--agent", str(tmp_path / "agent"), "--attack", "optimal", "--steps", "64",
                      "--episodes", "1", "--no-natural", "--no-progress", "--set",
                      "num_steps=64", "observe_memory=true", "--out", str(out)])
    assert rc == 0
    adv = load_agent(out / "adversary.pt")
    H = lstm_victim.policy_net.hidden_size
    assert adv.obs_dim == D + 2 * H and not adv.recurrent
    d = json.loads((out / "attack.json").read_text())
    assert d["settings"]["observe_memory"] is True
