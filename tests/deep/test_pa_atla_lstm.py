"""PA-ATLA-PPO with an LSTM agent and an LSTM director (``pa-atla-ppo-lstm``): the actor runs
through the agent's LSTM step from the agent's memory at each perturbation (replayed here from
what the agent saw and checked against the ``paad`` attack's actor), the ball, determinism,
resume, the saved director as the ``paad`` attack's fixed adversary, the registry and presets.
Tiny budgets on Pendulum-v1 (seconds), as tests/deep/test_pa_atla.py."""

import copy
import dataclasses
import json

import numpy as np
import pytest
import torch
from trainer_rounds import run_rounds

from samdp.deep.agents.agent import load_agent
from samdp.deep.attacks.optimal import AdversarySettings
from samdp.deep.attacks.paad import PAADAttack, paad_actor, paad_actor_np
from samdp.deep.engine.networks import LSTMState
from samdp.deep.engine.ppo import ObsRole, PPOTrainer
from samdp.deep.methods import get_method
from samdp.deep.methods.atla_ppo import ATLAConfig, ATLATrainer
from samdp.deep.methods.pa_atla_ppo import PAATLAConfig, PAATLATrainer

EPS = 0.1


def lstm_config(**kw):
    base = dict(env_id="Pendulum-v1", network="lstm", total_steps=128, num_steps=64,
                num_minibatches=1, epochs=2, hidden=(16,), bptt_len=8, eps=EPS,
                tensorboard=False, checkpoint_every=0, max_episode_steps=25, actor_steps=3,
                num_envs=2)
    base.update(kw)
    return PAATLAConfig(**base)


def _record_perturbations(tr, monkeypatch):
    """Every call of the rollout's perturbation hook, in order: its role, rows, the clean
    observation and director action given to the actor, the memory the actor's LSTM step was
    bound to, and the actor's output."""
    calls = []
    hook, perturber = tr.perturb_obs, tr._perturber

    def perturb_obs(obs_norm, role, envs):
        calls.append({"role": role, "envs": np.array(envs)})
        return hook(obs_norm, role, envs)

    def actor(x, a):
        out = perturber(x, a)
        calls[-1].update(x=x.copy(), a=a.copy(), h=tr._victim_mean.h.copy(),
                         c=tr._victim_mean.c.copy(), out=out.copy())
        return out

    monkeypatch.setattr(tr, "perturb_obs", perturb_obs)
    monkeypatch.setattr(tr, "_perturber", actor)
    return calls


@pytest.mark.parametrize("objective", ["projection", "memory"])
def test_actor_runs_through_the_agents_lstm_step_from_its_memory(objective, monkeypatch):
    """Replay of one agent-phase rollout (two envs, episodes ending inside it): the memory the
    actor is bound to at every perturbation is the agent's own LSTM state there (replayed in
    torch from what the agent saw: after the previous step for an acting observation, after
    the episode's last step for a final one, the next rollout's start for the successor); the
    direction is the LSTM director's sample (mean for a bootstrap observation); and ``s_hat``
    equals the ``paad`` attack's actor against that agent state and direction (its numpy LSTM
    step, and within PGD's sign steps its torch path). Everything the agent sees lies in the
    ball and differs from the clean state."""
    tr = PAATLATrainer(lstm_config(actor_objective=objective, memory_horizon=2))
    tr.iterate()  # one round: the director and the agent's memory are no longer at zero
    agent, director = tr.agent(), tr.adversary()
    attack = PAADAttack(agent, director, EPS, actor_steps=tr.config.actor_steps,
                        actor_objective=objective, memory_horizon=2)
    N = tr.config.num_envs
    ph, pc = (torch.from_numpy(x.copy())[None] for x in tr._h[:2])  # agent, rollout start
    dh, dc = (torch.from_numpy(x.copy())[None] for x in tr._adv_h)  # director
    assert ph.abs().max() > 0 and dh.abs().max() > 0
    start = tr._episode_start.copy()
    rng = copy.deepcopy(tr.adv_rng)
    std = torch.exp(tr.adv.policy_net.log_std).detach().numpy()
    calls = _record_perturbations(tr, monkeypatch)
    buf, _ = tr.collect()
    T = tr.config.num_steps

    def reference(x, d, h, c):  # the paad attack's actor for an LSTM victim at state (h, c)
        attack._np_lstm.bind(h[0].numpy(), c[0].numpy())
        return paad_actor_np(attack._np_lstm, x, np.clip(d, -1, 1), EPS, attack.actor_steps,
                             attack.rng, objective, attack.memory_horizon)

    def check(call, h, c, d):
        np.testing.assert_allclose(call["h"], h[0].numpy(), rtol=0, atol=1e-5)
        np.testing.assert_allclose(call["c"], c[0].numpy(), rtol=0, atol=1e-5)
        np.testing.assert_allclose(call["a"], d, rtol=0, atol=1e-5)
        np.testing.assert_allclose(call["out"], reference(call["x"], d, h, c), rtol=0, atol=1e-5)

    it = iter(calls)
    finals = 0
    fresh = start.copy()
    for t in range(T):
        call = next(it)
        assert call["role"] is ObsRole.ACT and list(call["envs"]) == list(range(N))
        x = torch.from_numpy(call["x"])
        keep = torch.from_numpy(~fresh).float()[None, :, None]
        ph, pc, dh, dc = (s * keep for s in (ph, pc, dh, dc))  # episode starts: zero memory
        with torch.no_grad():
            mean, (dh, dc) = director.policy_mean(x, LSTMState(dh, dc))
        d = mean.numpy() + std * rng.standard_normal(mean.shape).astype(np.float32)
        check(call, ph, pc, d)
        if objective == "projection":  # the torch path of the paad attack, the same steps
            st = LSTMState(ph, pc)
            ref = paad_actor(lambda z, st=st: agent.policy_mean(z, st)[0],
                             call["x"], np.clip(d, -1, 1), EPS, attack.actor_steps,
                             torch.Generator(), objective)
            assert np.mean(np.abs(ref - call["out"]) < 1e-5) > 0.9
        np.testing.assert_allclose(buf.obs[t], call["out"], rtol=0, atol=1e-6)  # what it saw
        with torch.no_grad():
            ph, pc = agent.policy_mean(torch.from_numpy(buf.obs[t]), LSTMState(ph, pc))[1]
        fresh = buf.done_t[t].copy()
        for n in np.flatnonzero(fresh):  # the bootstrap of an episode that ended at step t
            call = next(it)
            assert call["role"] is ObsRole.FINAL and list(call["envs"]) == [n]
            with torch.no_grad():
                m = director.policy_mean(torch.from_numpy(call["x"]),
                                         LSTMState(dh[:, [n]], dc[:, [n]]))[0].numpy()
            check(call, ph[:, [n]], pc[:, [n]], m)
            np.testing.assert_allclose(buf.next_obs[t, n], call["out"][0], rtol=0, atol=1e-6)
            assert np.abs(buf.next_obs[t, n] - call["x"][0]).max() <= EPS + 1e-6
            finals += 1
    assert finals >= 2 * N  # 25-step episodes end inside the 64-step rollout
    call = next(it)  # the rollout's successor, from the memory the next rollout starts from
    assert call["role"] is ObsRole.NEXT and next(it, None) is None
    keep = torch.from_numpy(~fresh).float()[None, :, None]
    ph, pc, dh, dc = (s * keep for s in (ph, pc, dh, dc))
    with torch.no_grad():
        m = director.policy_mean(torch.from_numpy(call["x"]), LSTMState(dh, dc))[0].numpy()
    check(call, ph, pc, m)
    np.testing.assert_allclose(tr._h[0], ph[0].numpy(), rtol=0, atol=1e-5)
    dev = np.abs(buf.obs - tr.last_clean_obs)
    assert dev.max() <= EPS + 1e-6  # never outside the ball
    assert (dev.max(axis=-1) > 0).all()  # and really perturbed at every step
    tr.close()


def test_the_rollout_hands_no_memory_to_an_mlp_hook_and_none_outside_a_rollout():
    tr = PPOTrainer(lstm_config(method="ppo-lstm"))
    with pytest.raises(RuntimeError, match="during a rollout"):
        tr.rollout_lstm_state(np.arange(2))
    tr.collect()
    with pytest.raises(RuntimeError, match="during a rollout"):  # after it, neither
        tr.rollout_lstm_state(np.arange(2))
    tr.close()
    mlp = PAATLATrainer(lstm_config(network="mlp", hidden=(16, 16), num_minibatches=2))
    with pytest.raises(ValueError, match="no recurrent state"):
        mlp.rollout_lstm_state(np.arange(2))
    mlp.close()


def test_director_is_an_lstm_on_the_direction_mdp_against_the_lstm_agent():
    """ATLA's rule for an LSTM agent, with PA-AD's director: an LSTM adversary learner with
    ``act_dim`` outputs on the direction MDP, whose victim is the agent's LSTM (its numpy step)
    and whose actor has this run's settings."""
    tr = PAATLATrainer(lstm_config(actor_steps=4, memory_horizon=3))
    aenv = tr.adv.env.envs[0].unwrapped
    assert tr.recurrent and tr.adv.recurrent and tr.adv.config.network == "lstm"
    assert tr.adv.act_dim == tr.act_dim == 1 and tr.adv.obs_dim == tr.obs_dim
    assert (aenv.mode, aenv.actor_steps, aenv.actor_objective, aenv.memory_horizon) == (
        "direction", 4, "projection", 3)
    tr.iterate()
    x = np.random.default_rng(0).normal(size=(5, tr.obs_dim)).astype(np.float32)
    h = np.random.default_rng(1).normal(size=(5, 16)).astype(np.float32)
    with torch.no_grad():
        want = tr.agent().policy_mean(torch.from_numpy(x), LSTMState(
            torch.from_numpy(h)[None], torch.from_numpy(h)[None]))[0].numpy()
    np.testing.assert_allclose(aenv._np_mean.bind(h, h).forward(x)[0], want, atol=1e-5)
    tr.close()


def test_seeded_determinism_of_a_two_round_run():
    cfg = lstm_config(total_steps=2 * 128)
    a, b = run_rounds(cfg, 2), run_rounds(cfg, 2)
    for x, y in zip(a[0], b[0], strict=True):
        assert torch.equal(x, y)
    assert a[1] == b[1]
    c = run_rounds(lstm_config(total_steps=2 * 128, seed=1), 2)
    assert not torch.equal(a[0][0], c[0][0]) and not torch.equal(a[0][2], c[0][2])


@pytest.mark.parametrize("cls", [PAATLATrainer, ATLATrainer], ids=["pa-atla", "atla"])
def test_resume_from_a_checkpoint_equals_the_uninterrupted_run(cls, tmp_path):
    """Two rounds, the training state through a checkpoint file, two more rounds in a new
    trainer: the same weights (agent and director) and statistics as four rounds in one go.
    Episodes (40 steps) run across the checkpoint in both phases: the agent's and the
    director's LSTM states and the victim's LSTM state inside the adversary environments are
    part of the state (ATLA's LSTM variant, its state-space adversary, as well)."""
    cfg = lstm_config(total_steps=4 * 128, max_episode_steps=40)
    if cls is ATLATrainer:
        cfg = ATLAConfig(**{f.name: getattr(cfg, f.name) for f in dataclasses.fields(ATLAConfig)})
    whole, whole_ret, _ = run_rounds(cfg, 4, cls=cls)
    _, first_ret, state = run_rounds(cfg, 2, cls=cls)
    torch.save(state, tmp_path / "checkpoint.pt")
    state = torch.load(tmp_path / "checkpoint.pt", map_location="cpu", weights_only=False)
    assert np.abs(state["atla"]["adv_h"][0]).max() > 0  # mid-episode in the agent phase
    assert np.abs(state["atla"]["adv_victim_memory"][0][0]).max() > 0  # and the adversary's
    resumed, second_ret, _ = run_rounds(cfg, 2, state, cls=cls)
    for x, y in zip(whole, resumed, strict=True):
        assert torch.equal(x, y)
    assert first_ret + second_ret == whole_ret


def test_saved_director_is_the_paad_attacks_fixed_adversary_against_the_lstm_agent(tmp_path):
    """train --method pa-atla-ppo-lstm writes an LSTM agent and an LSTM director
    (adversary.pt) whose meta records the actor; the paad attack applies it as its fixed
    adversary against the trained agent (file or folder), with that actor, in the ball."""
    from samdp.deep.train import main
    from samdp.deep.workflows.attack_run import run_attack

    out = tmp_path / "run"
    argv = ["--env", "Pendulum-v1", "--method", "pa-atla-ppo-lstm", "--steps", "128",
            "--seed", "0", "--out", str(out), "--no-progress", "--set", "num_steps=64",
            "--set", "epochs=1", "--set", f"eps={EPS}", "--set", "tensorboard=false",
            "--set", "hidden=16", "--set", "bptt_len=8", "--set", "actor_steps=2"]
    assert main(argv) == 0
    cfg = json.loads((out / "config.json").read_text())
    assert (cfg["method"], cfg["network"], cfg["actor_objective"]) == (
        "pa-atla-ppo-lstm", "lstm", "projection")
    victim, director = load_agent(out), load_agent(out / "adversary.pt")
    assert victim.recurrent and director.recurrent
    assert director.act_dim == victim.act_dim == 1 and director.obs_dim == victim.obs_dim
    meta = director.meta
    assert (meta["attack_mode"], meta["eps"], meta["trained_with"]) == (
        "direction", EPS, "pa-atla-ppo-lstm")
    trained = meta["adversary_settings"]
    assert (trained["actor_steps"], trained["actor_objective"], trained["observe_memory"]) == (
        2, "projection", False)
    attack = PAADAttack(victim, director, EPS)
    assert (attack.actor_steps, attack.actor_objective, attack.observe_memory) == (
        2, "projection", False)
    s = victim.normalize(np.zeros((1, 3)))
    for _ in range(3):  # the victim's and the director's memories advance
        assert np.abs(attack.perturb(s) - s).max() <= EPS + 1e-6
    assert attack.target.policy_state.h.abs().max() > 0
    for where in (out / "adversary.pt", out):
        r = run_attack(victim, "paad", eps=EPS, episodes=1, seed=0, natural=False,
                       overrides={"adversary_file": str(where), "actor_steps": 2})
        assert len(r.episodes) == 1 and np.isfinite(r.mean)
        assert (r.settings["actor_steps"], r.settings["actor_objective"]) == (2, "projection")


def test_registry_presets_and_validation():
    from samdp.deep import resolve_config

    spec = get_method("pa-atla-ppo-lstm")
    assert spec.load_trainer() is PAATLATrainer and spec.label == "PA-ATLA-PPO (LSTM)"
    paad = AdversarySettings()
    released_lstm = {"HalfCheetah-v5": {"policy_lr": 1e-3, "value_lr": 3e-3,
                                        "adv_policy_lr": 1e-2, "adv_value_lr": 1e-2}}
    for env, steps in (("Hopper-v5", 5_000_000), ("Walker2d-v5", 5_000_000),
                       ("HalfCheetah-v5", 5_000_000), ("Ant-v5", 10_000_000)):
        c, atla = resolve_config(env, "pa-atla-ppo-lstm"), resolve_config(env, "atla-ppo-lstm")
        assert (c.network, c.kappa, c.total_steps, c.num_minibatches) == ("lstm", 0.0, steps, 1)
        assert (c.actor_steps, c.actor_objective, c.memory_horizon) == (
            paad.actor_steps, paad.actor_objective, paad.memory_horizon)
        rel = released_lstm.get(env, {})
        for k in ("policy_lr", "value_lr", "entropy_coef", "clip_value", "init_log_std",
                  "attack_eps", "epochs", "num_steps", "bptt_len", "adv_policy_lr",
                  "adv_value_lr", "adv_entropy_coef", "adv_init_log_std", "atla_n_pi",
                  "atla_n_nu"):
            assert getattr(c, k) == rel.get(k, getattr(atla, k)), (env, k)
    with pytest.raises(ValueError, match="memory_horizon"):
        lstm_config(memory_horizon=-1)
    with pytest.raises(ValueError, match="actor objective"):
        lstm_config(actor_objective="cosine")
