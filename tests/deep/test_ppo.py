"""PPO core: GAE, normalisers, sequence layout, rollout/torch consistency, determinism, save/load."""

import numpy as np
import pytest
import torch
from conftest import tiny_config

from samdp.deep.agents.agent import load_agent, save_agent
from samdp.deep.engine.normalize import ObsNormalizer, RewardScaler, RunningMeanStd
from samdp.deep.engine.ppo import PPOTrainer
from samdp.deep.engine.rollout import build_sequence_layout, compute_gae


def test_gae_hand_computed_with_truncation_and_termination():
    """Hand-computed GAE (gamma 0.9, lambda 0.8).

    env 0: step 1 is TRUNCATED (bootstrap with V(final_obs) = 10), step 3 TERMINATES (no bootstrap):
      delta = [1 + .9*1 - .5, 2 + .9*10 - 1, 3 + .9*2 - 1.5, 4 - 2] = [1.4, 10, 3.3, 2]
      A3 = 2; A2 = 3.3 + .72*2 = 4.74; A1 = 10 (episode ended); A0 = 1.4 + .72*10 = 8.6
    env 1: no episode end, rollout-end bootstrap V = 5:
      delta = [1, 1, 1, 1 + 4.5]; A3 = 5.5, A2 = 4.96, A1 = 4.5712, A0 = 4.291264
    Treating the truncation as terminal (the reference's flaw) would give A1 = 1, A0 = 2.12.
    """
    r = np.array([[1, 1], [2, 1], [3, 1], [4, 1]], float)
    v = np.array([[0.5, 0], [1.0, 0], [1.5, 0], [2.0, 0]])
    v_next = np.array([[1.0, 0], [10.0, 0], [2.0, 0], [99.0, 5.0]])
    term = np.array([[0, 0], [0, 0], [0, 0], [1, 0]], bool)
    done = np.array([[0, 0], [1, 0], [0, 0], [1, 0]], bool)
    adv, ret = compute_gae(r, v, v_next, term, done, gamma=0.9, lam=0.8)
    np.testing.assert_allclose(adv[:, 0], [8.6, 10.0, 4.74, 2.0], rtol=1e-6)
    np.testing.assert_allclose(adv[:, 1], [4.291264, 4.5712, 4.96, 5.5], rtol=1e-6)
    np.testing.assert_allclose(ret, adv + v, rtol=1e-6)
    assert adv.dtype == np.float32 and adv.shape == (4, 2)


def test_gae_rejects_termination_without_done():
    z = np.zeros((2, 1))
    with pytest.raises(ValueError, match="terminated_t must imply done_t"):
        compute_gae(z, z, z, np.array([[1], [0]], bool), np.zeros((2, 1), bool), 0.9, 0.9)


def test_running_mean_std_matches_numpy():
    x = np.random.default_rng(0).normal(2.0, 3.0, size=(300, 4))
    a, b = RunningMeanStd((4,)), RunningMeanStd((4,))
    for row in x:
        a.update(row)
    b.update(x[:10])
    b.update(x[10:])
    for rms in (a, b):
        np.testing.assert_allclose(rms.mean, x.mean(0), atol=1e-12)
        np.testing.assert_allclose(rms.std, x.std(0, ddof=1), atol=1e-12)


def test_obs_normalizer_clip_and_freeze():
    norm = ObsNormalizer(2, clip=10.0)
    rng = np.random.default_rng(0)
    for _ in range(100):
        norm(rng.normal(5.0, 2.0, size=2), update=True)
    state = norm.state_dict()
    out = norm(np.array([5.0, 1e6]), update=False)
    assert out.dtype == np.float32 and out[1] == 10.0  # clipped to +-10
    assert norm.rms.count == 100  # update=False did not count
    norm.frozen = True
    norm(np.array([1e3, -1e3]), update=True)  # frozen: ignored
    assert norm.rms.count == 100
    np.testing.assert_array_equal(norm.rms.mean, state["rms"]["mean"])


def test_reward_scaler_divides_by_return_std_and_resets():
    rs = RewardScaler(1, gamma=0.5)
    out = [rs(np.array([1.0]), np.array([False]))[0] for _ in range(3)]
    # returns 1, 1.5, 1.75: std after one sample is |mean| = 1, then sample stds
    assert out[0] == pytest.approx(1.0)
    assert out[1] == pytest.approx(1.0 / np.std([1, 1.5], ddof=1), rel=1e-6)
    assert out[2] == pytest.approx(1.0 / np.std([1, 1.5, 1.75], ddof=1), rel=1e-6)
    rs(np.array([1.0]), np.array([True]))
    assert rs.ret[0] == 0.0


def test_sequence_layout_segments_and_padding():
    done = np.zeros((7, 2), bool)
    done[2, 0] = True  # env 0: segments [0..2], [3..6]; env 1: [0..6]
    layout = build_sequence_layout(done, np.array([False, True]), chunk=4)
    assert layout.length.tolist() == [3, 4, 7]
    assert layout.t0.tolist() == [0, 3, 0]
    assert layout.starts_episode.tolist() == [False, True, True]
    assert layout.padded_len == 8  # longest (7) + successor slot, rounded up to the chunk
    x = np.arange(14, dtype=np.float32).reshape(7, 2, 1)
    g = layout.gather(x)
    assert g[0, :3, 0].tolist() == [0, 2, 4] and g[0, 3, 0] == 0
    np.testing.assert_array_equal(layout.scatter(g, 7, 2), x)
    nxt = x + 100
    inp = layout.inputs(x, nxt)
    assert inp[0, 3, 0] == nxt[2, 0, 0] and inp[2, 7, 0] == nxt[6, 1, 0]


@pytest.mark.parametrize("network", ["mlp", "lstm"])
def test_rollout_means_match_torch_and_first_ratio_is_one(network):
    """The numpy rollout policy == the torch policy on the stored (sequence-aligned) inputs.

    Pendulum episodes are 200 steps, so with 256-step rollouts an episode crosses both a rollout
    boundary (kept LSTM state) and a 100-step chunk boundary. The first minibatch's PPO ratio must
    be 1 (log-probs re-evaluated before any update equal the rollout's).
    """
    tr = PPOTrainer(tiny_config(network=network, num_steps=256, num_envs=2,
                                num_minibatches=2))
    with torch.no_grad():
        head = tr.policy_net.head if network == "lstm" else tr.policy_net.mean_net[-1]
        head.weight.mul_(100)  # non-trivial means
    for _ in range(2):
        buf, _ = tr.collect()
        if network == "lstm":
            layout = build_sequence_layout(buf.done_t, buf.episode_start, 100)
            x = torch.from_numpy(layout.inputs(buf.obs, buf.next_obs))
            with torch.no_grad():
                m, _ = tr.policy_net(x, tr._segment_init_states(layout, 0))
            m = layout.scatter(m.numpy(), 256, 2)
        else:
            with torch.no_grad():
                m = tr.policy_net(torch.from_numpy(buf.obs)).numpy()
        assert np.abs(buf.mean).max() > 0.1
        np.testing.assert_allclose(m, buf.mean, atol=1e-5)
    assert not buf.episode_start.all()  # the second rollout continued episodes
    stats = tr.iterate()
    assert stats["ratio_dev0"] < 1e-5
    tr.close()


def test_lstm_chunked_training_forward_equals_full_forward():
    tr = PPOTrainer(tiny_config(network="lstm", num_steps=256, num_envs=1))
    tr.collect()
    buf, _ = tr.collect()
    d = tr._prepare_lstm(buf)
    assert d["K"] >= 2  # some segment spans more than one chunk
    sp = tr._stack_chunk_states(tr.policy_net.chunk_states(d["x"], 100, d["s_pol"]), d["keep"])
    with torch.no_grad():
        mc, _ = tr.policy_net(d["xc"], sp)
        mf, _ = tr.policy_net(d["x"], d["s_pol"])
    mf = mf.reshape(d["B"] * d["K"], 100, -1)[d["keep"]]
    assert torch.allclose(mc, mf, atol=1e-5)
    tr.close()


def test_truncation_is_bootstrapped_in_rollout():
    """A time-limit end is done but not terminated; its successor is the true final obs."""
    tr = PPOTrainer(tiny_config(max_episode_steps=10, num_steps=32))
    buf, info = tr.collect()
    assert buf.done_t[9, 0] and not buf.terminated_t[9, 0]
    assert not buf.terminated_t.any()  # Pendulum never terminates
    assert not np.allclose(buf.next_obs[9, 0], buf.obs[10, 0])  # not the reset observation
    np.testing.assert_array_equal(buf.next_obs[8, 0], buf.obs[9, 0])
    d = tr._prepare_mlp(buf)
    with torch.no_grad():
        v9 = tr.value_net(torch.from_numpy(buf.obs[9]))[0]
        vf = tr.value_net(torch.from_numpy(buf.next_obs[9]))[0]
    expect = buf.r_t[9, 0] + tr.config.gamma * vf - v9  # cut after the end, bootstrapped
    assert float(d["adv"][9]) == pytest.approx(float(expect), abs=1e-5)
    assert info["episodes"] == 3
    tr.close()


def _params(tr):
    return torch.cat([p.detach().flatten() for p in
                      list(tr.policy_net.parameters()) + list(tr.value_net.parameters())])


@pytest.mark.parametrize("network", ["mlp", "lstm"])
def test_same_seed_same_parameters_after_two_iterations(network):
    runs = []
    for seed in (7, 7, 8):
        tr = PPOTrainer(tiny_config(network=network, seed=seed))
        tr.iterate()
        tr.iterate()
        runs.append(_params(tr))
        tr.close()
    assert torch.equal(runs[0], runs[1])
    assert not torch.equal(runs[0], runs[2])


def test_logged_step_and_iteration_counts_are_exact_past_a_million(tmp_path):
    """The counters leave iterate() as integers, so log.csv keeps them to the step (a float
    column is written with 6 significant digits: 2000896 would read back as 2000900)."""
    import csv

    from samdp.deep.atomic_io import CsvLog

    tr = PPOTrainer(tiny_config())
    tr.steps, tr.iteration = 1_999_999, 1_234_567
    stats = tr.iterate()
    tr.close()
    log = CsvLog(tmp_path / "log.csv", ["iteration", "steps"])
    log.write(stats)
    log.close()
    with open(tmp_path / "log.csv", newline="") as f:
        (row,) = list(csv.DictReader(f))
    assert (row["iteration"], row["steps"]) == (str(tr.iteration), str(tr.steps))
    assert tr.steps > 2_000_000 and tr.steps % 100  # 6 significant digits would round it


@pytest.mark.parametrize("network", ["mlp", "lstm"])
def test_save_load_identical_actions(tmp_path, network):
    tr = PPOTrainer(tiny_config(network=network))
    tr.iterate()
    agent = tr.agent()
    save_agent(agent, tmp_path / "agent.pt")
    loaded = load_agent(tmp_path)
    assert loaded.meta["steps"] == 64 and loaded.recurrent == (network == "lstm")
    obs = np.random.default_rng(0).normal(size=(30, 3)) * 3
    s1, s2 = agent.initial_state(), loaded.initial_state()
    for o in obs:
        a1, s1 = agent.act(o, s1, deterministic=True)
        a2, s2 = loaded.act(o, s2, deterministic=True)
        np.testing.assert_array_equal(a1, a2)
        assert a1.shape == (1,) and a1.dtype == np.float32
    np.testing.assert_array_equal(loaded.normalize(obs), agent.normalize(obs))
    tr.close()


def test_agent_normaliser_is_frozen_during_evaluation():
    from samdp.deep.attacks import BaseAttack
    from samdp.deep.workflows.episodes import run_episodes

    tr = PPOTrainer(tiny_config())
    tr.iterate()
    agent = tr.agent()
    before = agent.normalizer.state_dict()
    res = run_episodes(agent, None, episodes=2, seed=0, env_id="Pendulum-v1", max_steps=20)
    assert res.lengths == (20, 20)
    after = agent.normalizer.state_dict()
    assert after["rms"]["count"] == before["rms"]["count"]
    np.testing.assert_array_equal(after["rms"]["mean"], before["rms"]["mean"])
    # the hook sees normalised observations and its output is what the agent acts on
    seen = []

    class Spy(BaseAttack):
        def _perturb(self, x):
            seen.append(x.copy())
            return x

    run_episodes(agent, Spy(0.0), episodes=1, seed=0, env_id="Pendulum-v1", max_steps=5)
    assert len(seen) == 5 and seen[0].dtype == np.float32
    tr.close()


def test_agent_act_batched_and_single():
    tr = PPOTrainer(tiny_config(network="lstm"))
    agent = tr.agent()
    obs = np.zeros((4, 3))
    a, st = agent.act(obs, agent.initial_state(4))
    assert a.shape == (4, 1) and st.h.shape == (1, 4, 64)
    with pytest.raises(ValueError, match="dimension"):
        agent.act(np.zeros(5))
    tr.close()
