"""PA-ATLA-PPO (ATLA with a PA-AD director and actor), MLP agents: what the agent acts on, the
ball, the schedule, determinism, resume, and its director as the ``paad`` attack's fixed
adversary. Tiny budgets on Pendulum-v1 (seconds), as tests/deep/test_atla.py (LSTM agents:
tests/deep/test_pa_atla_lstm.py)."""

import copy
import json

import numpy as np
import pytest
import torch
from env_recording import record_env_obs
from trainer_rounds import params, run_rounds

from samdp.deep.agents.agent import load_agent
from samdp.deep.attacks.optimal import AdversarySettings
from samdp.deep.attacks.paad import paad_actor_np
from samdp.deep.engine.normalize import ObsNormalizer
from samdp.deep.engine.numpy_nets import NumpyMLP, mlp_snapshot
from samdp.deep.methods import get_method
from samdp.deep.methods.atla_ppo import ADVERSARY, AGENT, ATLATrainer
from samdp.deep.methods.pa_atla_ppo import PAATLAConfig, PAATLATrainer

EPS = 0.1


def pa_config(**kw):
    base = dict(env_id="Pendulum-v1", total_steps=128, num_steps=64, num_minibatches=2,
                epochs=2, hidden=(16, 16), eps=EPS, tensorboard=False, checkpoint_every=0,
                max_episode_steps=25, actor_steps=3)
    base.update(kw)
    return PAATLAConfig(**base)


@pytest.mark.parametrize("objective", ["projection", "cos+norm"])
def test_agent_acts_on_the_actors_perturbation_of_a_sampled_direction(objective, monkeypatch):
    """buf.obs = actor(agent's policy, s, hardtanh(d)), d ~ director(s) (mean + std * noise),
    s the CLEAN normalised state; replayed from the raw observations, the director's and the
    agent's weights and the random stream (the actor's random start of "cos+norm" included).
    Truncated episodes bootstrap from the actor's perturbation along the director's mean.
    Every observation lies within eps of its clean state."""
    tr = PAATLATrainer(pa_config(actor_objective=objective))
    tr.iterate()  # one round: the director is no longer at its initialisation
    norm = ObsNormalizer(tr.obs_dim, clip=tr.obs_norm.clip, eps=tr.obs_norm.eps)
    norm.load_state_dict(copy.deepcopy(tr.obs_norm.state_dict()))
    rng = copy.deepcopy(tr.adv_rng)
    director = mlp_snapshot(tr.adv.policy_net)
    std = torch.exp(tr.adv.policy_net.log_std).detach().numpy()
    victim = NumpyMLP.maybe(tr.policy_net)
    steps = tr.config.actor_steps

    def actor(s, d):
        return paad_actor_np(victim, s, np.clip(d, -1, 1), EPS, steps, rng, objective)

    acted, finals = record_env_obs(tr, monkeypatch)
    buf, _ = tr.collect()
    T = tr.config.num_steps
    assert len(acted) == T and finals  # 25-step episodes end inside the rollout
    for t in range(T):
        clean = norm(acted[t], update=True)
        np.testing.assert_allclose(tr.last_clean_obs[t], clean, rtol=0, atol=1e-6)
        mean = director(clean)
        a = mean + std * rng.standard_normal(mean.shape).astype(np.float32)
        np.testing.assert_allclose(buf.obs[t], actor(clean, a), rtol=0, atol=1e-5)
        if (t, 0) in finals:
            fo = norm(finals[(t, 0)][None], update=False)
            boot = actor(fo, director(fo))
            np.testing.assert_allclose(buf.next_obs[t, 0], boot[0], rtol=0, atol=1e-5)
            assert np.abs(buf.next_obs[t, 0] - fo[0]).max() <= EPS + 1e-6
    dev = np.abs(buf.obs - tr.last_clean_obs)
    assert dev.max() <= EPS + 1e-6  # never outside the ball
    assert (dev.max(axis=-1) > 0).all()  # and really perturbed at every step
    tr.close()


def test_director_learns_on_the_direction_mdp_against_the_current_agent():
    """The adversary environment is PA-AD's (mode "direction", the actor's settings), its victim
    the current agent (frozen copy) before each adversary iteration; the director outputs one
    number per agent action dimension, with unit initial std."""
    tr = PAATLATrainer(pa_config(actor_steps=4, actor_objective="cos+norm"))
    aenv = tr.adv.env.envs[0].unwrapped
    assert (aenv.mode, aenv.actor_steps, aenv.actor_objective) == ("direction", 4, "cos+norm")
    assert tr.adv.act_dim == tr.act_dim == 1 and tr.adv.obs_dim == tr.obs_dim
    np.testing.assert_allclose(torch.exp(tr.adv.policy_net.log_std).detach().numpy(), 1.0)
    tr.iterate()
    x = np.random.default_rng(0).normal(size=(5, tr.obs_dim)).astype(np.float32)
    with torch.no_grad():
        agent_mean = tr.policy_net(torch.from_numpy(x)).numpy()
    np.testing.assert_allclose(aenv._np_mean.forward(x)[0], agent_mean, atol=1e-5)
    assert aenv.victim.normalizer is not tr.obs_norm
    tr.close()


def test_schedule_alternates_and_only_the_scheduled_learner_moves():
    """N_pi=2, N_nu=1 over 3 agent iterations: A A V A V; each update moves its own learner's
    policy only."""
    tr = PAATLATrainer(pa_config(total_steps=3 * 64, atla_n_pi=2, atla_n_nu=1,
                                 num_minibatches=1, epochs=1))
    order = []

    def spy(name, upd, other):
        def f(buf):
            before = params(other)
            out = upd(buf)
            assert torch.equal(params(other), before), f"{name} update moved the other net"
            order.append(name)
            return out
        return f

    tr._update_mlp = spy(AGENT, tr._update_mlp, tr.adv.policy_net)
    tr.adv._update_mlp = spy(ADVERSARY, tr.adv._update_mlp, tr.policy_net)
    while not tr.done:
        tr.iterate()
    assert order == tr.schedule == [AGENT, AGENT, ADVERSARY, AGENT, ADVERSARY]
    assert tr.iteration == 3 and tr.adv.iteration == 2 == tr.config.adv_num_iterations
    tr.close()


def test_seeded_determinism_of_a_two_round_run():
    cfg = pa_config(actor_objective="cos+norm")  # the actor's random start too
    a, b = run_rounds(cfg, 2), run_rounds(cfg, 2)
    for x, y in zip(a[0], b[0], strict=True):
        assert torch.equal(x, y)
    assert a[1] == b[1]
    c = run_rounds(pa_config(actor_objective="cos+norm", seed=1), 2)
    assert not torch.equal(a[0][0], c[0][0])


def test_resume_from_a_checkpoint_equals_the_uninterrupted_run(tmp_path):
    """Two rounds, the training state through a checkpoint file, two more rounds in a new
    trainer: the same weights (agent and director) and statistics as four rounds in one go."""
    cfg = pa_config(total_steps=4 * 64, actor_objective="cos+norm")
    whole, whole_ret, _ = run_rounds(cfg, 4)
    _, first_ret, state = run_rounds(cfg, 2)
    torch.save(state, tmp_path / "checkpoint.pt")
    state = torch.load(tmp_path / "checkpoint.pt", map_location="cpu", weights_only=False)
    resumed, second_ret, _ = run_rounds(cfg, 2, state)
    for x, y in zip(whole, resumed, strict=True):
        assert torch.equal(x, y)
    assert first_ret + second_ret == whole_ret


def test_saved_director_is_the_paad_attacks_fixed_adversary(tmp_path):
    """train --method pa-atla-ppo writes adversary.pt: a director whose meta records the actor
    it was trained with; the paad attack applies it (from the file or the run's folder) without
    training, with that actor, and every perturbation stays in the ball."""
    from samdp.deep.attacks.paad import PAADAttack
    from samdp.deep.train import main
    from samdp.deep.workflows.attack_run import run_attack

    out = tmp_path / "run"
    argv = ["--env", "Pendulum-v1", "--method", "pa-atla-ppo", "--steps", "128", "--seed", "0",
            "--out", str(out), "--no-progress", "--set", "num_steps=64",
            "--set", "num_minibatches=2", "--set", "epochs=1", "--set", f"eps={EPS}",
            "--set", "tensorboard=false", "--set", "hidden=16,16", "--set", "actor_steps=2"]
    assert main(argv) == 0
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["method"] == "pa-atla-ppo" and cfg["actor_objective"] == "projection"
    victim, director = load_agent(out), load_agent(out / "adversary.pt")
    assert director.act_dim == victim.act_dim == 1 and director.obs_dim == victim.obs_dim
    meta = director.meta
    assert (meta["attack_mode"], meta["eps"], meta["victim_env_id"]) == ("direction", EPS,
                                                                         "Pendulum-v1")
    trained = meta["adversary_settings"]
    assert (trained["actor_steps"], trained["actor_objective"]) == (2, "projection")
    attack = PAADAttack(victim, director, EPS)  # the actor as trained, read from the meta
    assert (attack.actor_steps, attack.actor_objective) == (2, "projection")
    s = victim.normalize(np.zeros((1, 3)))
    assert np.abs(attack.perturb(s) - s).max() <= EPS + 1e-6
    for where in (out / "adversary.pt", out):
        r = run_attack(victim, "paad", eps=EPS, episodes=1, seed=0, natural=False,
                       overrides={"adversary_file": str(where), "actor_steps": 2})
        assert len(r.episodes) == 1 and np.isfinite(r.mean)
        assert (r.settings["actor_steps"], r.settings["actor_objective"]) == (2, "projection")
    with pytest.raises(ValueError, match="actor_objective=projection"):
        run_attack(victim, "paad", eps=EPS, episodes=1, seed=0, natural=False,
                   overrides={"adversary_file": str(out), "actor_objective": "cos+norm",
                              "actor_steps": 2})
    with pytest.raises(ValueError, match="actor_steps=2"):  # the attack's default is 10
        run_attack(victim, "paad", eps=EPS, episodes=1, seed=0, natural=False,
                   overrides={"adversary_file": str(out)})


def test_registry_presets_and_validation():
    from samdp.deep import resolve_config

    spec = get_method("pa-atla-ppo")
    assert spec.load_trainer() is PAATLATrainer and issubclass(PAATLATrainer, ATLATrainer)
    assert spec.label == "PA-ATLA-PPO"
    paad = AdversarySettings()
    for env, steps in (("Hopper-v5", 5_000_000), ("Walker2d-v5", 5_000_000),
                       ("HalfCheetah-v5", 5_000_000), ("Ant-v5", 10_000_000)):
        c, atla = resolve_config(env, "pa-atla-ppo"), resolve_config(env, "atla-ppo")
        assert (c.network, c.kappa, c.total_steps) == ("mlp", 0.0, steps)
        assert (c.actor_steps, c.actor_objective) == (paad.actor_steps, paad.actor_objective)
        for k in ("policy_lr", "value_lr", "entropy_coef", "attack_eps", "adv_policy_lr",
                  "adv_value_lr", "adv_entropy_coef", "adv_init_log_std", "atla_n_pi",
                  "atla_n_nu"):
            assert getattr(c, k) == getattr(atla, k), (env, k)
    # LSTM agents are the pa-atla-ppo-lstm method's (tests/deep/test_pa_atla_lstm.py)
    assert get_method("pa-atla-ppo-lstm").overrides["network"] == "lstm"
    assert pa_config(network="lstm", hidden=(16,), num_minibatches=1).network == "lstm"
    with pytest.raises(ValueError, match="actor objective"):
        pa_config(actor_objective="cosine")
    with pytest.raises(ValueError, match="actor_steps"):
        pa_config(actor_steps=0)
