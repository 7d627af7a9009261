"""--resume refuses options that would change the run; an agent's recorded environment is
checked against --env (--allow-other-env, and the result records both ids)."""

import json

import pytest
from conftest import needs_deep, refused, run_main

pytestmark = needs_deep


@pytest.mark.parametrize("extra,named", [
    (["--set", "epochs=3"], "--set"),
    (["--method", "sa-ppo"], "--method"),
    (["--env", "Hopper-v5"], "--env"),
    (["--config", "cfg.json"], "--config"),
    (["--seed", "7"], "--seed"),
    (["--out", "elsewhere"], "--out"),
])
def test_resume_refuses_an_option_that_would_change_the_run(run_copy, capsys, extra, named):
    from samdp.deep import train

    refused(train.main, ["--resume", str(run_copy), "--no-progress", *extra], capsys,
            [named, "--resume", "would change the run"], [run_copy])


def test_resume_names_every_refused_option(run_copy, capsys):
    from samdp.deep import train

    msg = refused(train.main, ["--resume", str(run_copy), "--seed", "1", "--env", "Hopper-v5",
                               "--set", "epochs=2", "--method", "ppo"], capsys,
                  ["--seed", "--env", "--set", "--method"], [run_copy])
    assert "--steps" in msg  # what may be given: more steps extend the run


def test_resume_with_more_steps_extends_the_run(run_copy, capsys):
    from samdp.deep import train

    code, text = run_main(train.main, ["--resume", str(run_copy), "--steps", "192",
                                       "--no-progress"], capsys)
    assert code == 0, text
    assert json.loads((run_copy / "config.json").read_text())["total_steps"] == 192


def test_resume_with_fewer_steps_than_trained_is_refused(run_copy, capsys):
    """It rewrote config.json with the smaller budget, beside an agent trained longer."""
    from samdp.deep import train

    refused(train.main, ["--resume", str(run_copy), "--steps", "64", "--no-progress"], capsys,
            [str(run_copy), "128 steps", "--steps may only extend"], [run_copy])


def test_evaluate_on_another_env_with_the_same_shapes_is_refused(tmp_path, capsys):
    """Walker2d-v5 and HalfCheetah-v5 share observation and action shapes."""
    from samdp.deep import evaluate
    from samdp.deep.agents.agent import PRETRAINED_DIR

    refused(evaluate.main, ["--agent", "pretrained:walker2d-ppo", "--env", "HalfCheetah-v5",
                            "--episodes", "1", "--out", str(tmp_path / "e.json")], capsys,
            ["Walker2d-v5", "HalfCheetah-v5", "--allow-other-env"],
            [tmp_path, PRETRAINED_DIR / "walker2d-ppo"])
    assert not (tmp_path / "e.json").exists()


def test_attacks_on_another_env_are_refused_too(tmp_path, capsys):
    from samdp.deep import evaluate

    refused(evaluate.main, ["--agent", "pretrained:walker2d-ppo", "--env", "HalfCheetah-v5",
                            "--attacks", "random", "--episodes", "1"], capsys,
            ["Walker2d-v5", "HalfCheetah-v5", "--allow-other-env"], [tmp_path])


@pytest.mark.parametrize("extra", [["--max-steps", "3"], ["--attacks", "random"]],
                         ids=["natural", "with-attacks"])
def test_allow_other_env_scores_it_and_records_both_ids(tmp_path, capsys, extra):
    from samdp.deep import evaluate

    out = tmp_path / "e.json"
    code, text = run_main(evaluate.main, ["--agent", "pretrained:walker2d-ppo", "--env",
                                          "HalfCheetah-v5", "--allow-other-env", "--episodes",
                                          "1", *extra, "--out", str(out)], capsys)
    assert code == 0, text
    d = json.loads(out.read_text())
    assert d["env_id"] == "HalfCheetah-v5" and d["agent_env_id"] == "Walker2d-v5"


def test_the_recorded_env_is_the_default_and_the_same_env_passes(tmp_path, capsys):
    from samdp.deep import evaluate

    out = tmp_path / "e.json"
    code, text = run_main(evaluate.main, ["--agent", "pretrained:walker2d-ppo", "--env",
                                          "Walker2d-v5", "--episodes", "1", "--max-steps", "3",
                                          "--out", str(out)], capsys)
    assert code == 0, text
    d = json.loads(out.read_text())
    assert d["env_id"] == d["agent_env_id"] == "Walker2d-v5"


def test_library_scoring_env_refuses_another_env():
    from samdp.deep import load_agent
    from samdp.deep.envs.agent_env import scoring_env

    agent = load_agent("pretrained:walker2d-ppo")
    with pytest.raises(ValueError, match="trained on Walker2d-v5, not on --env HalfCheetah-v5"):
        scoring_env(agent, "HalfCheetah-v5")
    assert scoring_env(agent, "HalfCheetah-v5", allow_other_env=True) == "HalfCheetah-v5"
    assert scoring_env(agent, None) == "Walker2d-v5"


def test_library_evaluate_robustness_refuses_another_env(tmp_path):
    from samdp.deep import load_agent
    from samdp.deep.evaluate import natural_evaluation
    from samdp.deep.workflows.robustness_eval import evaluate_robustness

    agent = load_agent("pretrained:walker2d-ppo")
    with pytest.raises(ValueError, match="--allow-other-env"):
        evaluate_robustness(agent, "HalfCheetah-v5", attacks="random", episodes=1,
                            out_dir=tmp_path / "r", log=None)
    with pytest.raises(ValueError, match="trained on Walker2d-v5"):
        natural_evaluation("pretrained:walker2d-ppo", episodes=1, env="HalfCheetah-v5")
    assert not (tmp_path / "r").exists()
