"""Command-line entry points: bad input exits with a clear message; a tiny run, resume, evaluate."""

import json

from conftest import train_fails

from samdp.deep import evaluate, train

TINY_TB = ["--env", "Pendulum-v1", "--set", "num_steps=64", "--set", "num_minibatches=2",
           "--set", "epochs=1", "--no-progress"]
TINY = TINY_TB + ["--set", "tensorboard=false"]


_fails = train_fails


def test_unknown_env(tmp_path, capsys):
    err = _fails(["--env", "Hoper-v5", "--out", str(tmp_path / "r")], capsys,
                 "unknown Gymnasium environment 'Hoper-v5'")
    assert "Hopper-v5" in err  # suggestion
    assert not (tmp_path / "r").exists()


def test_negative_steps(tmp_path, capsys):
    _fails(["--steps", "-5", "--out", str(tmp_path / "r")], capsys,
           "--steps must be an integer >= 1")


def test_unknown_set_key(tmp_path, capsys):
    err = _fails(["--set", "polcy_lr=1e-3", "--out", str(tmp_path / "r")], capsys,
                 "unknown config key 'polcy_lr'")
    assert "did you mean policy_lr" in err


def test_bad_set_value_and_method(tmp_path, capsys):
    _fails(["--set", "epochs=lots", "--out", str(tmp_path / "r")], capsys,
           "--set: epochs='lots' is not an integer")
    _fails(["--method", "dqn", "--out", str(tmp_path / "r")], capsys, "unknown method 'dqn'")
    _fails([], capsys, "--out DIR is required")
    _fails(["--resume", str(tmp_path / "nothing")], capsys, "no checkpoint.pt")


def test_preset_applies_and_set_overrides(tmp_path):
    from samdp.deep import resolve_config

    cfg = resolve_config("Hopper-v5", "ppo-lstm", overrides={"value_lr": "1e-4"})
    assert cfg.network == "lstm" and cfg.policy_lr == 1e-3  # paper table, Hopper PPO (LSTM)
    assert cfg.value_lr == 1e-4 and cfg.num_minibatches == 1
    cfg_file = tmp_path / "c.json"
    cfg_file.write_text(json.dumps({"gamma": 0.98}))
    assert resolve_config("Hopper-v5", "ppo-lstm", config=cfg_file).gamma == 0.98


def test_tiny_run_resume_and_evaluate(tmp_path, capsys):
    out = tmp_path / "run"
    assert train.main(TINY + ["--steps", "128", "--out", str(out)]) == 0
    for f in ("config.json", "agent.pt", "checkpoint.pt", "log.csv"):
        assert (out / f).exists(), f
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["num_steps"] == 64 and cfg["env_id"] == "Pendulum-v1"
    assert len((out / "log.csv").read_text().strip().splitlines()) == 3  # header + 2 iterations
    # a second run into the same dir is refused; --resume continues it
    _fails(TINY + ["--out", str(out)], capsys, f"use --resume {out}")
    assert train.main(["--resume", str(out), "--steps", "192", "--no-progress"]) == 0
    rows = (out / "log.csv").read_text().strip().splitlines()
    assert len(rows) == 4 and rows[-1].startswith("3,192,")
    from samdp.deep import load_agent

    assert load_agent(out).meta["steps"] == 192
    capsys.readouterr()
    assert evaluate.main(["--agent", str(out), "--episodes", "2", "--max-steps", "20"]) == 0
    assert not (out / "eval.json").exists()  # nothing written into the agent's folder
    assert evaluate.main(["--agent", str(out), "--episodes", "2", "--max-steps", "20",
                          "--out", str(tmp_path / "eval.json")]) == 0
    res = json.loads((tmp_path / "eval.json").read_text())
    assert res["episodes"] == 2 and res["lengths"] == [20, 20] and res["agent_steps"] == 192
    assert "mean" in capsys.readouterr().out


def test_evaluate_bad_agent(capsys):
    assert evaluate.main(["--agent", "pretrained:nope"]) == 2
    assert "unknown pretrained agent" in capsys.readouterr().err


def test_ctrl_c_saves_checkpoint_then_resume(tmp_path, monkeypatch, capsys):
    """Ctrl-C (SIGINT) during an iteration: it is finished, checkpoint.pt written (exit 130);
    --resume continues."""
    import os
    import signal

    from samdp.deep.engine.ppo import PPOTrainer

    real = PPOTrainer.iterate
    calls = {"n": 0}

    def flaky(self):
        calls["n"] += 1
        if calls["n"] == 2:
            os.kill(os.getpid(), signal.SIGINT)
        return real(self)

    monkeypatch.setattr(PPOTrainer, "iterate", flaky)
    out = tmp_path / "run"
    assert train.main(TINY_TB + ["--steps", "192", "--out", str(out)]) == 130
    assert "--resume" in capsys.readouterr().err
    assert (out / "checkpoint.pt").exists() and not (out / "agent.pt").exists()
    assert any(p.name.startswith("events.out.tfevents") for p in (out / "tb").iterdir())
    monkeypatch.setattr(PPOTrainer, "iterate", real)
    assert train.main(["--resume", str(out), "--no-progress"]) == 0
    from samdp.deep import load_agent

    assert load_agent(out).meta["iteration"] == 3
    assert [r.split(",")[0] for r in (out / "log.csv").read_text().splitlines()[1:]] == \
        ["1", "2", "3"]
