"""A sweep attacks agents trained elsewhere (``train.agents``) exactly as it attacks its own."""

import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from released_files import write_released

from samdp.deep.agents.published import load_published
from samdp.deep.sweep.backends import InlineBackend
from samdp.deep.sweep.plan import learned_trials, train_trials
from samdp.deep.sweep.runner import run_sweep
from samdp.deep.sweep.spec import SpecError
from samdp.deep.sweep.spec_parse import load_spec

SPEC = """
name: outside
train:
  agents: [published:agents/model-ppo-hopper.model]
  eval_episodes: 2
attacks:
  episodes: 2
  suite: [random]
  learned: [{name: optimal-memory, steps: 64}, {name: optimal, steps: 64}]
selection: {by: [random], learned_on: all}
"""


def _spec(folder: Path, text: str = SPEC, seed: int = 0) -> Path:
    (folder / "agents").mkdir(parents=True, exist_ok=True)
    f = folder / "agents" / "model-ppo-hopper.model"
    if not f.exists():
        write_released(f, seed=seed)
    p = folder / "spec.yaml"
    p.write_text(text)
    return p


def test_outside_agent_is_one_setup_of_its_own_env(tmp_path):
    spec = load_spec(_spec(tmp_path))
    (a,) = spec.train.agents
    assert (a.env, a.network, a.label) == ("Hopper-v5", "mlp", "published:model-ppo-hopper")
    (t,) = train_trials(spec)
    assert t.params["setup"] == "Hopper-v5/published:model-ppo-hopper"
    assert spec.eps_for("Hopper-v5") == pytest.approx(0.075)  # the paper's radius for its env
    # a memory-aware attack on an agent without memory repeats its memoryless twin: skipped
    assert [x.params["attack"] for x in learned_trials(spec, t, None)] == ["optimal"]


def test_trial_ids_follow_the_agent_not_where_its_file_lies(tmp_path):
    here = train_trials(load_spec(_spec(tmp_path / "a")))[0]
    shutil.copytree(tmp_path / "a", tmp_path / "moved")
    moved = train_trials(load_spec(tmp_path / "moved" / "spec.yaml"))[0]
    assert moved.id == here.id and moved.params["agent_path"] != here.params["agent_path"]
    other = train_trials(load_spec(_spec(tmp_path / "b", seed=1)))[0]  # other parameters
    assert other.id != here.id


def test_sweep_saves_the_agent_and_attacks_it(tmp_path):
    spec = load_spec(_spec(tmp_path))
    res = run_sweep(spec, tmp_path / "out", InlineBackend(), progress=False)
    assert not res.failed
    (setup,) = res.summary["setups"]
    assert setup["setup"] == "Hopper-v5/published:model-ppo-hopper"
    assert set(setup["attacks"]) == {"random", "optimal"}
    (t,) = train_trials(spec)
    from samdp.deep.agents.agent import load_agent

    saved = load_agent(tmp_path / "out" / "trials" / t.id / "run" / "agent.pt")
    direct = load_published(tmp_path / "agents" / "model-ppo-hopper.model")
    obs = np.random.default_rng(0).normal(0, 1, (8, 11)).astype(np.float32)
    with torch.no_grad():
        assert np.array_equal(saved.act(obs, deterministic=True)[0],
                              direct.act(obs, deterministic=True)[0])


def test_a_changed_file_is_refused_at_run_time(tmp_path):
    spec = load_spec(_spec(tmp_path))
    write_released(tmp_path / "agents" / "model-ppo-hopper.model", seed=5)
    from samdp.deep.sweep.deep_trials import train as run_train

    (t,) = train_trials(spec)
    with pytest.raises(ValueError, match="parameters changed"):
        run_train(t.params, tmp_path / "trial", {})


@pytest.mark.parametrize("entry, fault", [
    ("sb3:model.zip", "not sb3: models"),
    ("published:agents/missing.model", "missing.model"),
    ("{agent: published:agents/model-ppo-hopper.model, env: Hoper-v5}", "Hopper-v5"),
    ("{agent: published:agents/model-ppo-hopper.model, env: Walker2d-v5}", "not Walker2d-v5"),
    ("{agent: published:agents/model-ppo-hopper.model, envs: Hopper-v5}", "did you mean env"),
])
def test_bad_agents_entry_is_refused_naming_it(tmp_path, entry, fault):
    p = _spec(tmp_path, SPEC.replace("[published:agents/model-ppo-hopper.model]", f"[{entry}]"))
    with pytest.raises(SpecError, match="train.agents\\[0\\]") as e:
        load_spec(p)
    assert fault in str(e.value)


def test_agents_beside_trained_methods_need_the_full_training_keys(tmp_path):
    p = _spec(tmp_path, SPEC.replace("  eval_episodes: 2", "  envs: [Hopper-v5]\n  eval_episodes: 2"))
    with pytest.raises(SpecError, match="train.methods is required"):
        load_spec(p)
