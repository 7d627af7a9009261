"""The package-wide ``progress`` rule (ARCHITECTURE.md) in the deep library calls: True shows
progress on stderr, a callable receives each progress record, False is silent; anything else is
refused before any work."""

import pytest
from conftest import tiny_config

from samdp.deep import resolve_config, run_attack, train_agent


def test_train_agent_passes_each_iteration_to_a_progress_callable(tmp_path, capsys):
    records = []
    cfg = tiny_config(total_steps=128, num_steps=64, num_minibatches=1, epochs=1)
    train_agent(cfg, tmp_path / "run", progress=records.append)
    assert [r["iteration"] for r in records] == [1, 2]
    assert {"steps", "ep_return_100", "fps"} <= set(records[0])
    assert "step/s" not in capsys.readouterr().err  # no bar besides the callable


@pytest.mark.parametrize("bad", ["yes", 1, 0.5])
def test_a_progress_that_is_neither_bool_nor_callable_is_refused_before_any_work(bad, tmp_path):
    cfg = resolve_config("Pendulum-v1", "ppo", steps=64, overrides={"tensorboard": False})
    with pytest.raises(ValueError, match="progress must be"):
        train_agent(cfg, tmp_path / "run", progress=bad)
    assert not (tmp_path / "run").exists()
    with pytest.raises(ValueError, match="progress must be"):
        run_attack("pretrained:hopper-ppo", "random", episodes=1, progress=bad)


def test_resolve_config_names_the_environment_env_id():
    assert resolve_config(env_id="Pendulum-v1", method="ppo").env_id == "Pendulum-v1"
