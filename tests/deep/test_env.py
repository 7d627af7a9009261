"""Environment construction: validation and SAME_STEP autoreset (final observation kept)."""

import numpy as np
import pytest

from samdp.deep.envs.vector import make_env, make_vec_env


def test_unknown_and_discrete_envs_rejected():
    with pytest.raises(ValueError, match="unknown Gymnasium environment"):
        make_env("NoSuchEnv-v0")
    with pytest.raises(ValueError, match="Box"):
        make_env("CartPole-v1")
    with pytest.raises(ValueError, match="num_envs"):
        make_vec_env("Pendulum-v1", 0)


def test_vector_env_keeps_final_obs_on_truncation():
    env = make_vec_env("Pendulum-v1", 2, max_episode_steps=5)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (2, 3)
    for t in range(5):
        obs, r, term, trunc, info = env.step(np.zeros((2, 1), np.float32))
    assert trunc.all() and not term.any()
    assert info["final_obs"][0].shape == (3,)
    assert not np.allclose(info["final_obs"][0], obs[0])  # obs is already the next episode's
    env.close()


def test_hopper_v5_spaces():
    pytest.importorskip("mujoco")
    env = make_env("Hopper-v5")
    assert env.observation_space.shape == (11,) and env.action_space.shape == (3,)
    assert env.spec.max_episode_steps == 1000
    env.close()


def test_trainer_accepts_env_fn():
    import gymnasium as gym

    from samdp.deep.engine.config import PPOConfig
    from samdp.deep.engine.ppo import PPOTrainer

    made = []

    def env_fn():
        made.append(1)
        return gym.make("Pendulum-v1", max_episode_steps=7)

    tr = PPOTrainer(PPOConfig(env_id="custom-label", num_steps=16, num_minibatches=2, epochs=1,
                              tensorboard=False), env_fn=env_fn)
    buf, info = tr.collect()
    assert made and buf.done_t[6, 0] and info["episodes"] == 2
    with pytest.raises(ValueError, match="Box"):
        PPOTrainer(PPOConfig(), env_fn=lambda: gym.make("CartPole-v1"))
