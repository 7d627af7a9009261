"""Files that are not what they should be: one message naming the file and what to do, never a
traceback, and never a misleading one (an intact file called corrupted)."""

import numpy as np
import pytest
from conftest import TINY, needs_deep, refused

pytestmark = needs_deep


def _evaluate():
    from samdp.deep import evaluate

    return evaluate.main


def _train():
    from samdp.deep import train

    return train.main


@pytest.fixture
def junk(tmp_path):
    p = tmp_path / "junk.bin"
    p.write_bytes(np.random.default_rng(0).bytes(300))
    return p


def test_module_agent_on_a_file_that_is_not_a_saved_module(junk, tmp_path, capsys):
    refused(_evaluate(), ["--agent", f"module:{junk}", "--env", "Pendulum-v1", "--episodes", "1"],
            capsys, [str(junk), "saved torch module", "torch.save(module, path)"], [tmp_path])


def test_module_agent_on_our_own_agent_file(tiny_run, capsys):
    refused(_evaluate(), ["--agent", f"module:{tiny_run / 'agent.pt'}", "--env", "Pendulum-v1",
                          "--episodes", "1"], capsys,
            [str(tiny_run / "agent.pt"), "not a torch.nn.Module", "without module:"], [tiny_run])


def test_sb3_agent_on_a_file_that_is_not_a_zip(junk, tmp_path, capsys):
    refused(_evaluate(), ["--agent", f"sb3:{junk}", "--env", "Pendulum-v1", "--episodes", "1"],
            capsys, [str(junk), "not a Stable-Baselines3 model"], [tmp_path])


def test_sb3_agent_on_a_zip_that_is_not_an_sb3_model(tiny_run, capsys):
    refused(_evaluate(), ["--agent", f"sb3:{tiny_run / 'agent.pt'}", "--env", "Pendulum-v1",
                          "--episodes", "1"], capsys,
            [str(tiny_run / "agent.pt"), "not a Stable-Baselines3 model"], [tiny_run])


def test_sb3_vecnormalize_that_is_not_one(tmp_path, junk, capsys):
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO

    model = tmp_path / "m.zip"
    PPO("MlpPolicy", "Pendulum-v1", n_steps=64, batch_size=32, device="cpu").save(model)
    refused(_evaluate(), ["--agent", f"sb3:{model},{junk}", "--env", "Pendulum-v1",
                          "--episodes", "1"], capsys, [str(junk), "not a saved VecNormalize"],
            [tmp_path])


def test_sb3_agent_without_stable_baselines3_installed(tmp_path, monkeypatch, capsys):
    import sys
    import zipfile

    model = tmp_path / "m.zip"
    with zipfile.ZipFile(model, "w") as z:
        z.writestr("data", "{}")
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)  # as if not installed
    refused(_evaluate(), ["--agent", f"sb3:{model}", "--env", "Pendulum-v1", "--episodes", "1"],
            capsys, [str(model), "stable-baselines3", "pip install"], [tmp_path])


def test_missing_agent_file(tmp_path, capsys):
    refused(_evaluate(), ["--agent", str(tmp_path / "nope"), "--episodes", "1"], capsys,
            [str(tmp_path / "nope"), "no agent file"], [tmp_path])


def test_an_intact_checkpoint_given_as_agent_is_not_called_corrupted(tiny_run, capsys):
    msg = refused(_evaluate(), ["--agent", str(tiny_run / "checkpoint.pt"), "--episodes", "1"],
                  capsys, [str(tiny_run / "checkpoint.pt"), "training checkpoint",
                           "agent.pt"], [tiny_run])
    assert "corrupted" not in msg and "Re-train" not in msg


def test_an_intact_checkpoint_given_to_attack(tiny_run, tmp_path, capsys):
    from samdp.deep import attack

    msg = refused(attack.main, ["--agent", str(tiny_run / "checkpoint.pt"), "--attack", "random",
                                "--eps", "0.1", "--out", str(tmp_path / "a")], capsys,
                  ["training checkpoint"], [tiny_run, tmp_path])
    assert "corrupted" not in msg and not (tmp_path / "a").exists()


def test_train_out_an_existing_file(tmp_path, capsys):
    f = tmp_path / "notes.txt"
    f.write_text("mine\n")
    refused(_train(), TINY + ["--out", str(f)], capsys, [str(f), "is a file"], [tmp_path])


def test_train_config_a_folder(tmp_path, capsys):
    refused(_train(), TINY + ["--out", str(tmp_path / "r"), "--config", str(tmp_path)], capsys,
            [str(tmp_path), "is a folder"], [tmp_path])
    assert not (tmp_path / "r").exists()


def test_train_config_a_binary_file(tmp_path, junk, capsys):
    cfg = tmp_path / "cfg.json"
    cfg.write_bytes(junk.read_bytes())
    refused(_train(), TINY + ["--out", str(tmp_path / "r"), "--config", str(cfg)], capsys,
            [str(cfg), "not text"], [tmp_path])


def test_train_config_bad_yaml_names_line_and_column(tmp_path, capsys):
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text("epochs: 2\nlr: [1, 2\n")
    refused(_train(), TINY + ["--out", str(tmp_path / "r"), "--config", str(cfg)], capsys,
            [str(cfg), "line"], [tmp_path])


def test_damaged_agent_file_names_it_and_the_snapshots(run_copy, capsys):
    p = run_copy / "agent.pt"
    p.write_bytes(p.read_bytes()[:1000])
    refused(_evaluate(), ["--agent", str(run_copy), "--episodes", "1"], capsys,
            [str(p), "cut short", "checkpoints"], [run_copy])


def test_unknown_attack_name_suggests_the_closest(tiny_run, tmp_path, capsys):
    from samdp.deep import attack

    refused(attack.main, ["--agent", str(tiny_run), "--attack", "optimall", "--out",
                          str(tmp_path / "a")], capsys, ["optimall", "optimal"], [tmp_path])
