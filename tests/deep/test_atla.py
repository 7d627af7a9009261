"""ATLA (Algorithm 2 of the ATLA paper): schedule, what each learner's rollouts record, normaliser
freezing, determinism, adversary files and resume. Tiny budgets on Pendulum-v1 (seconds)."""

import copy
import json

import numpy as np
import pytest
import torch
from env_recording import record_env_obs

from samdp.deep.agents.agent import load_agent
from samdp.deep.engine.normalize import ObsNormalizer
from samdp.deep.engine.numpy_nets import lstm_snapshot, mlp_snapshot
from samdp.deep.methods import get_method
from samdp.deep.methods.atla_ppo import ADVERSARY, AGENT, ATLAConfig, ATLATrainer

EPS = 0.1


def atla_config(**kw):
    base = dict(env_id="Pendulum-v1", total_steps=128, num_steps=64, num_minibatches=2,
                epochs=2, hidden=(16, 16), bptt_len=16, eps=EPS, tensorboard=False,
                checkpoint_every=0, max_episode_steps=25)
    base.update(kw)
    return ATLAConfig(**base)


def params(net):
    return torch.cat([p.detach().flatten().clone() for p in net.parameters()])


def test_alternation_schedule_is_honoured():
    """N_pi=2, N_nu=3 over 10 learner iterations: A A V V V A A V V V, recorded by spying on
    which PPO update actually ran, and only that learner's parameters move."""
    tr = ATLATrainer(atla_config(total_steps=4 * 64, atla_n_pi=2, atla_n_nu=3,
                                 num_minibatches=1, epochs=1))
    order = []
    upd_a, upd_v = tr._update_mlp, tr.adv._update_mlp

    def spy(name, upd, mine, other):
        def f(buf):
            before_other = params(other)
            out = upd(buf)
            assert torch.equal(params(other), before_other), f"{name} update moved the other net"
            order.append(name)
            return out
        return f

    tr._update_mlp = spy(AGENT, upd_a, tr.policy_net, tr.adv.policy_net)
    tr.adv._update_mlp = spy(ADVERSARY, upd_v, tr.adv.policy_net, tr.policy_net)
    rounds = 0
    while not tr.done:
        tr.iterate()
        rounds += 1
    expected = [AGENT] * 2 + [ADVERSARY] * 3
    assert order == expected * 2
    assert tr.schedule == expected * 2
    assert rounds == 2 == tr.config.num_rounds
    assert tr.iteration == 4 and tr.steps == 4 * 64
    assert tr.adv.iteration == 6 == tr.config.adv_num_iterations
    tr.close()


def test_schedule_truncates_last_round_to_the_agent_budget():
    tr = ATLATrainer(atla_config(total_steps=3 * 64, atla_n_pi=2, atla_n_nu=1,
                                 num_minibatches=1, epochs=1))
    while not tr.done:
        tr.iterate()
    assert tr.schedule == [AGENT, AGENT, ADVERSARY, AGENT, ADVERSARY]
    assert tr.iteration == 3
    tr.close()


@pytest.mark.parametrize("network,num_envs", [("mlp", 1), ("lstm", 1), ("lstm", 2)])
def test_agent_rollouts_record_perturbed_observations(network, num_envs, monkeypatch):
    """buf.obs = s + eps * hardtanh(a), a ~ adversary(s), with s the CLEAN normalised state (the
    normaliser updated on clean states); replayed independently from the raw observations, the
    adversary's weights and its random stream (LSTM: state reset at every episode start). The
    successors that bootstrap truncated episodes are the final observations perturbed by the
    adversary's mean, from the state the episode ended in."""
    tr = ATLATrainer(atla_config(network=network, total_steps=256, num_envs=num_envs))
    tr.iterate()  # one round: the adversary is no longer at its initialisation
    norm = ObsNormalizer(tr.obs_dim, clip=tr.obs_norm.clip, eps=tr.obs_norm.eps)
    norm.load_state_dict(copy.deepcopy(tr.obs_norm.state_dict()))
    rng = copy.deepcopy(tr.adv_rng)
    net = tr.adv.policy_net
    step = lstm_snapshot(net) if network == "lstm" else mlp_snapshot(net)
    std = torch.exp(net.log_std).detach().numpy()
    h, c = (x.copy() for x in tr._adv_h)
    first_starts = tr._ep_len == 0
    acted, finals = record_env_obs(tr, monkeypatch)
    buf, _ = tr.collect()
    T = tr.config.num_steps
    assert len(acted) == T and buf.done_t.any() and finals  # 25-step episodes end inside
    for t in range(T):
        clean = norm(acted[t], update=True)
        np.testing.assert_allclose(tr.last_clean_obs[t], clean, rtol=0, atol=1e-6)
        starts = first_starts if t == 0 else buf.done_t[t - 1]
        if network == "lstm":
            h = np.where(starts[:, None], 0.0, h).astype(np.float32)
            c = np.where(starts[:, None], 0.0, c).astype(np.float32)
            mean, h, c = step(clean, h, c)
        else:
            mean = step(clean)
        a = mean + std * rng.standard_normal(mean.shape).astype(np.float32)
        expected = clean + EPS * np.clip(a, -1, 1)
        np.testing.assert_allclose(buf.obs[t], expected, rtol=0, atol=1e-5)
        for n in range(num_envs):
            if (t, n) not in finals:
                continue
            fo = norm(finals[(t, n)][None], update=False)
            if network == "lstm":
                m_f = step(fo, h[n:n + 1], c[n:n + 1])[0]
            else:
                m_f = step(fo)
            np.testing.assert_allclose(buf.next_obs[t, n], (fo + EPS * np.clip(m_f, -1, 1))[0],
                                       rtol=0, atol=1e-5)
    dev = np.abs(buf.obs - tr.last_clean_obs)
    assert dev.max() <= EPS + 1e-6  # inside the ball
    assert (dev.max(axis=-1) > 0).all()  # and really perturbed at every step
    # the normaliser was updated on the clean states only, once per step
    np.testing.assert_allclose(tr.obs_norm.rms.mean, norm.rms.mean, atol=1e-9)
    assert tr.obs_norm.rms.count == norm.rms.count
    tr.close()


@pytest.mark.parametrize("network", ["mlp", "lstm"])
def test_adversary_rollouts_record_clean_states_and_freeze_the_agent_normaliser(network):
    """The adversary's buffer holds the agent's clean normalised states (raw states of the real
    env through the agent's normaliser, unperturbed); the agent's normaliser does not move during
    the adversary's rollouts, and moves again during the agent's."""
    tr = ATLATrainer(atla_config(network=network, total_steps=256))
    tr.iterate()
    tr.collect()  # an agent rollout: its normaliser moved since the last adversary phase
    aenv = tr.adv.env.envs[0].unwrapped
    acted = []
    cur = {"obs": aenv.env.last_obs.copy()}
    inner_step, inner_reset = aenv.env.step, aenv.env.reset

    def step(a):
        acted.append(cur["obs"].copy())
        out = inner_step(a)
        cur["obs"] = out[0].copy()
        return out

    def reset(**kw):
        out = inner_reset(**kw)
        cur["obs"] = out[0].copy()
        return out

    aenv.env.step, aenv.env.reset = step, reset
    bufs = []
    adv_collect = tr.adv.collect

    def collect():
        buf, info = adv_collect()
        bufs.append(buf)
        return buf, info

    tr.adv.collect = collect
    before = copy.deepcopy(tr.obs_norm.state_dict())
    tr._adversary_iteration()
    after = tr.obs_norm.state_dict()
    assert after["rms"]["count"] == before["rms"]["count"]
    np.testing.assert_array_equal(after["rms"]["mean"], before["rms"]["mean"])
    np.testing.assert_array_equal(after["rms"]["var"], before["rms"]["var"])
    # the victim the adversary trained against used exactly these (frozen) statistics
    np.testing.assert_array_equal(aenv.victim.normalizer.rms.mean, before["rms"]["mean"])
    assert aenv.victim.normalizer.frozen
    (buf,) = bufs
    T = tr.config.num_steps
    assert len(acted) == T and buf.done_t.any()
    expected = tr.obs_norm(np.stack(acted)[:, None, :], update=False)
    np.testing.assert_allclose(buf.obs, expected, rtol=0, atol=1e-6)
    assert buf.act.shape == (T, 1, tr.obs_dim)  # one perturbation per state dimension
    # the agent's normaliser moves again in its own (clean-state) rollouts
    tr.iterate()
    assert tr.obs_norm.rms.count > before["rms"]["count"]
    tr.close()


def test_adversary_env_victim_is_the_current_agent():
    """Before each adversary iteration the adversary env's victim is refreshed: same policy mean
    as the agent's current network, its normaliser a frozen copy (not the live one)."""
    tr = ATLATrainer(atla_config(total_steps=256))
    tr.iterate()
    x = np.random.default_rng(0).normal(size=(5, tr.obs_dim)).astype(np.float32)
    aenv = tr.adv.env.envs[0].unwrapped
    with torch.no_grad():
        agent_mean = tr.policy_net(torch.from_numpy(x)).numpy()
    np.testing.assert_allclose(aenv._victim_np.step(x), agent_mean, atol=1e-5)
    assert aenv.victim.normalizer is not tr.obs_norm
    tr.iterate()  # the agent moved; the next adversary phase sees the new one
    with torch.no_grad():
        agent_mean2 = tr.policy_net(torch.from_numpy(x)).numpy()
    assert not np.allclose(agent_mean, agent_mean2)
    np.testing.assert_allclose(aenv._victim_np.step(x), agent_mean2, atol=1e-5)
    tr.close()


def test_adversary_is_same_network_family_with_unit_initial_std():
    for network in ("mlp", "lstm"):
        tr = ATLATrainer(atla_config(network=network))
        assert tr.adv.config.network == network
        assert tr.adv.policy_net.recurrent == (network == "lstm")
        assert tr.adv.act_dim == tr.obs_dim  # output = a perturbation of the state
        np.testing.assert_allclose(torch.exp(tr.adv.policy_net.log_std).detach().numpy(), 1.0)
        tr.close()


def _run(cfg, rounds):
    tr = ATLATrainer(cfg)
    stats = [tr.iterate() for _ in range(rounds)]
    out = (params(tr.policy_net), params(tr.value_net), params(tr.adv.policy_net),
           params(tr.adv.value_net), [s["ep_return_100"] for s in stats],
           [s["adv_ep_return_100"] for s in stats])
    tr.close()
    return out


def test_seeded_determinism_of_a_two_iteration_run():
    cfg = atla_config(network="lstm", kappa=0.3, total_steps=128)
    a, b = _run(cfg, 2), _run(cfg, 2)
    for x, y in zip(a[:4], b[:4], strict=True):
        assert torch.equal(x, y)
    assert a[4:] == b[4:]
    c = _run(atla_config(network="lstm", kappa=0.3, total_steps=128, seed=1), 2)
    assert not torch.equal(a[0], c[0])


def test_cli_saves_adversary_and_resume_restores_both(tmp_path):
    from samdp.deep.attacks.optimal import OptimalAttack
    from samdp.deep.train import main

    out = tmp_path / "run"
    argv = ["--env", "Pendulum-v1", "--method", "atla-ppo", "--steps", "128", "--seed", "0",
            "--out", str(out), "--no-progress", "--set", "num_steps=64",
            "--set", "num_minibatches=2", "--set", "epochs=1", "--set", f"eps={EPS}",
            "--set", "tensorboard=false", "--set", "hidden=16,16", "--set", "checkpoint_every=1"]
    assert main(argv) == 0
    for f in ("agent.pt", "adversary.pt", "checkpoint.pt", "checkpoints/adversary_iter00001.pt",
              "checkpoints/adversary_iter00002.pt", "checkpoints/agent_iter00002.pt"):
        assert (out / f).exists(), f
    rows = (out / "atla_log.csv").read_text().splitlines()
    assert rows[0].startswith("iteration,steps,adv_steps") and len(rows) == 3
    assert [float(r.split(",")[2]) for r in rows[1:]] == [64.0, 128.0]  # adversary steps
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["method"] == "atla-ppo" and cfg["atla_n_pi"] == 1 and cfg["eps"] == EPS
    victim, adv = load_agent(out), load_agent(out / "adversary.pt")
    assert adv.act_dim == adv.obs_dim == victim.obs_dim == 3
    assert adv.meta["attack_mode"] == "state" and adv.meta["eps"] == EPS
    assert adv.meta["victim_env_id"] == "Pendulum-v1" and adv.meta["agent_iteration"] == 2
    attack = OptimalAttack(victim, adv, EPS)
    s = victim.normalize(np.zeros(3))
    assert np.abs(attack.perturb(s) - s).max() <= EPS + 1e-6
    # the checkpoint restores both learners exactly
    ck = torch.load(out / "checkpoint.pt", map_location="cpu", weights_only=False)
    tr = ATLATrainer(ATLAConfig(**{k: (tuple(v) if k == "hidden" else v)
                                   for k, v in cfg.items()}))
    tr.load_state_dict(ck)
    assert tr.iteration == 2 and tr.adv.iteration == 2 and tr.schedule == [AGENT, ADVERSARY] * 2
    saved = load_agent(out / "adversary.pt")
    assert torch.equal(params(tr.adv.policy_net), params(saved.policy_net))
    assert torch.equal(params(tr.policy_net), params(victim.policy_net))
    tr.close()
    assert main(["--resume", str(out), "--steps", "256", "--no-progress"]) == 0
    ck = torch.load(out / "checkpoint.pt", map_location="cpu", weights_only=False)
    assert ck["iteration"] == 4 and ck["atla"]["adversary"]["iteration"] == 4
    assert load_agent(out / "adversary.pt").meta["agent_iteration"] == 4
    assert len((out / "atla_log.csv").read_text().splitlines()) == 5  # 4 rounds, no duplicate


def test_registry_and_presets():
    from samdp.deep import resolve_config

    for name in ("atla-ppo", "atla-ppo-lstm", "atla-ppo-lstm-sa"):
        assert get_method(name).load_trainer() is ATLATrainer

    def resolve(method, env="Hopper-v5"):
        return resolve_config(env, method)

    c = resolve("atla-ppo-lstm-sa")
    assert (c.network, c.kappa, c.sa_method, c.sa_sgld_steps) == ("lstm", 0.3, "sgld", 2)
    assert (c.attack_eps, c.policy_lr, c.adv_policy_lr, c.total_steps) == (0.075, 1e-3, 3e-3,
                                                                          5_000_000)
    assert resolve("atla-ppo-lstm-sa", "HalfCheetah-v5").kappa == 0.03
    assert resolve("atla-ppo-lstm-sa", "Ant-v5").kappa == 0.1
    assert resolve("atla-ppo").network == "mlp" and resolve("atla-ppo").kappa == 0.0
    assert resolve("atla-ppo-lstm").kappa == 0.0


def test_config_validation():
    with pytest.raises(ValueError, match="atla_n_nu"):
        atla_config(atla_n_nu=0)
    with pytest.raises(ValueError, match="eps"):
        ATLAConfig(env_id="Pendulum-v1")  # no default radius for Pendulum
    assert ATLAConfig(env_id="Walker2d-v5").attack_eps == 0.05


def test_adversary_config_is_the_agents_with_its_own_settings():
    import dataclasses

    from samdp.deep.engine.config import PPOConfig

    cfg = atla_config(network="lstm", gamma=0.95, clip_value=True, adv_policy_lr=1e-2,
                      adv_value_lr=2e-2, adv_clip_eps=0.3, adv_entropy_coef=0.01,
                      adv_anneal_lr=False, adv_init_log_std=0.5, checkpoint_every=3,
                      tensorboard=True)
    import gymnasium as gym

    n_registered = len(gym.registry)
    tr = ATLATrainer(cfg)
    adv = tr.adv.config
    assert type(adv) is PPOConfig
    # the adversary's environment comes from env_fn (its victim's env id), never a registration
    assert len(gym.registry) == n_registered
    own = {"env_id": cfg.env_id, "method": "ppo-lstm",
           "total_steps": cfg.adv_num_iterations * cfg.batch_size, "seed": cfg.seed + 1,
           "clip_eps": 0.3, "policy_lr": 1e-2, "value_lr": 2e-2, "anneal_lr": False,
           "entropy_coef": 0.01, "init_log_std": 0.5, "checkpoint_every": 0,
           "tensorboard": False, "vectorization": "sync"}
    for f in dataclasses.fields(PPOConfig):
        want = own.get(f.name, getattr(cfg, f.name))
        assert getattr(adv, f.name) == want, f.name
    assert adv.gamma == 0.95 and adv.clip_value
    tr.close()


def test_each_round_logs_the_schedule_the_std_spread_and_the_adversary():
    """A round's stats carry what the training log needs per iteration: the regulariser's
    applied eps and kappa and its value, the policy std (mean, least, largest) and the
    adversary's return and episode length (max_episode_steps 25: every episode ends)."""
    cfg = atla_config(network="lstm", kappa=0.3, sa_method="sgld", sa_sgld_steps=1,
                      total_steps=3 * 64)
    tr = ATLATrainer(cfg)
    rows = [tr.iterate() for _ in range(3)]
    tr.close()
    for i, r in enumerate(rows):
        assert r["sa_kappa"] == 0.3
        assert r["sa_eps"] == pytest.approx(EPS * min(1.0, i / (0.75 * 3)))
        assert "sa_reg_ibp" not in r  # SGLD: no convex bounds
        assert (r["sa_reg"] > 0) == (i > 0)
        assert r["std_min"] <= r["std"] <= r["std_max"]
        assert r["adv_ep_length"] == 25
        assert r["adv_victim_return"] == pytest.approx(-r["adv_ep_return"])
