"""The shipped pretrained agents load by name and act."""

import json
from pathlib import Path

import numpy as np
import pytest

from samdp.deep.agents.agent import PRETRAINED, load_agent

PRE = Path(__file__).resolve().parents[2] / "samdp" / "deep" / "pretrained"


def test_every_shipped_folder_is_a_pretrained_name():
    assert "hopper-ppo" in PRETRAINED
    assert set(PRETRAINED) == {p.parent.name for p in PRE.glob("*/agent.pt")}
    with pytest.raises(ValueError, match="unknown pretrained agent 'nope'; available: .*hopper-ppo"):
        load_agent("pretrained:nope")


@pytest.mark.parametrize("name", PRETRAINED)
def test_pretrained_loads_and_acts(name):
    pytest.importorskip("mujoco")
    import gymnasium as gym

    agent = load_agent(f"pretrained:{name}")
    env_id = agent.meta["env_id"]
    assert name == f"{env_id.split('-')[0].lower()}-{agent.meta['method']}"  # ENV-METHOD
    assert agent.recurrent == ("lstm" in name)
    ev = json.loads((PRE / name / "eval.json").read_text())
    assert ev["env_id"] == env_id
    assert ev["episodes"] == 50 and ev["agent_steps"] == agent.meta["steps"]
    env = gym.make(env_id)
    assert (agent.obs_dim, agent.act_dim) == (env.observation_space.shape[0],
                                              env.action_space.shape[0])
    env.close()
    a, state = agent.act(np.zeros(agent.obs_dim), None, deterministic=True)
    assert a.shape == (agent.act_dim,) and np.all(np.abs(a) <= 1.0)
    from samdp.deep.workflows.episodes import run_episodes

    res = run_episodes(agent, None, episodes=1, seed=0, max_steps=50)
    assert np.isfinite(res.mean)
