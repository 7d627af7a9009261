"""The shipped pretrained agents load by name and act (skipped where not shipped)."""

import json
from pathlib import Path

import numpy as np
import pytest

from samdp.deep.policy import PRETRAINED, load_agent

PRE = Path(__file__).resolve().parents[2] / "samdp" / "deep" / "pretrained"


@pytest.mark.parametrize("name", PRETRAINED)
def test_pretrained_loads_and_acts(name):
    pytest.importorskip("mujoco")
    if not (PRE / name / "agent.pt").exists():
        pytest.skip(f"{name} not shipped")
    agent = load_agent(f"pretrained:{name}")
    assert agent.meta["env_id"] == "Hopper-v5"
    assert agent.recurrent == ("lstm" in name)
    ev = json.loads((PRE / name / "eval.json").read_text())
    assert ev["episodes"] == 50 and ev["agent_steps"] == agent.meta["steps"]
    a, state = agent.act(np.zeros(11), None, deterministic=True)
    assert a.shape == (3,) and np.all(np.abs(a) <= 1.0)
    from samdp.deep.episodes import run_episodes

    res = run_episodes(agent, None, episodes=1, seed=0, max_steps=50)
    assert np.isfinite(res.mean)
