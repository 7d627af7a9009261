"""The Pattanaik et al. baseline: PPO trained on critic-attack observations against its own
current value function (tiny budgets on Pendulum-v1)."""

import copy

import numpy as np
import pytest
import torch

from samdp.deep.engine.normalize import ObsNormalizer
from samdp.deep.methods import get_method
from samdp.deep.methods.pattanaik import PattanaikConfig, PattanaikTrainer

EPS = 0.1


def config(**kw):
    base = dict(env_id="Pendulum-v1", total_steps=3 * 64, num_steps=64, num_minibatches=2,
                epochs=2, hidden=(16, 16), eps=EPS, tensorboard=False, checkpoint_every=0,
                max_episode_steps=25)
    base.update(kw)
    return PattanaikConfig(**base)


def test_training_observations_are_critic_perturbations_inside_the_ball(monkeypatch):
    from env_recording import record_env_obs  # tests/deep is on sys.path

    tr = PattanaikTrainer(config())
    tr.iterate()  # the value net has been trained once
    norm = ObsNormalizer(tr.obs_dim, clip=tr.obs_norm.clip, eps=tr.obs_norm.eps)
    norm.load_state_dict(copy.deepcopy(tr.obs_norm.state_dict()))
    acted, _ = record_env_obs(tr, monkeypatch)
    buf, _ = tr.collect()
    clean = np.stack([norm(o, update=True) for o in acted])
    np.testing.assert_allclose(tr.last_clean_obs, clean, atol=1e-6)  # normaliser on clean states
    dev = np.abs(buf.obs - clean)
    assert dev.max() <= EPS + 1e-6  # inside the ball
    assert (dev.max(axis=-1) > 0).all()  # perturbed at every step
    # against the agent's CURRENT value function: the attack lowers V at (almost) every state
    with torch.no_grad():
        v_clean = tr.value_net(torch.from_numpy(clean.reshape(-1, tr.obs_dim))).numpy()
        v_hat = tr.value_net(torch.from_numpy(buf.obs.reshape(-1, tr.obs_dim))).numpy()
    assert (v_hat < v_clean).mean() > 0.9
    assert v_hat.mean() < v_clean.mean()
    tr.close()


def test_registry_and_validation():
    assert get_method("pattanaik").load_trainer() is PattanaikTrainer
    with pytest.raises(ValueError, match="MLP"):
        config(network="lstm")
    assert PattanaikConfig(env_id="HalfCheetah-v5").attack_eps == 0.15
    tr = PattanaikTrainer(config())
    while not tr.done:
        st = tr.iterate()
    assert tr.iteration == 3 and np.isfinite(st["pg_loss"])
    tr.close()
