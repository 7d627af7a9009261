"""One convention for --set and config files in every command, one check of every value."""

import json

import pytest
from conftest import train_fails

from samdp.deep import resolve_config, train_agent
from samdp.deep.cli_args import coerce_fields, load_yaml
from samdp.deep.engine.config import PPOConfig, load_config_file

TINY = ["--env", "Pendulum-v1", "--steps", "128", "--seed", "1", "--set", "num_steps=64",
        "num_minibatches=2", "--set", "epochs=1", "tensorboard=false", "--no-progress"]


@pytest.mark.parametrize("module", ["train", "attack"])
def test_set_is_repeatable_and_multi_valued(module):
    import importlib

    mod = importlib.import_module(f"samdp.deep.{module}")
    base = {"train": [], "attack": ["--agent", "a", "--attack", "mad", "--out", "o"]}[module]
    args = mod.build_parser().parse_args(base + ["--set", "a=1", "b=2", "--set", "c=3"])
    assert args.set == ["a=1", "b=2", "c=3"]


def test_train_multi_valued_set_applies_every_value(tmp_path):
    from samdp.deep.train import build_parser, config_from_args

    args = build_parser().parse_args(["--env", "Pendulum-v1", "--set", "epochs=3", "gamma=0.9",
                                      "--set", "anneal_lr=no"])
    cfg = config_from_args(args)
    assert (cfg.epochs, cfg.gamma, cfg.anneal_lr) == (3, 0.9, False)


def test_misspelt_key_in_a_later_set_is_refused_with_a_suggestion(tmp_path, capsys):
    out = tmp_path / "r"
    err = train_fails(TINY + ["--set", "gamma=0.9", "polcy_lr=1e-3", "--out", str(out)], capsys,
                       "unknown config key 'polcy_lr'")
    assert "did you mean policy_lr" in err
    assert not out.exists()


def test_attack_set_is_checked_before_any_work(tmp_path, capsys):
    from samdp.deep.attack import main

    # the agent does not exist: the settings are refused first, by name, with a suggestion
    argv = ["--agent", str(tmp_path / "none"), "--attack", "critic", "--out", str(tmp_path / "o"),
            "--set", "steps=3", "--set", "stepz=2"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "unknown setting 'stepz'" in err and "did you mean steps" in err
    assert main(argv[:-2] + ["--set", "step_eps=abc"]) == 2
    assert "step_eps='abc' is not a number or none" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_yaml_numbers_without_a_dot_are_numbers(tmp_path):
    assert load_yaml("a: 1e-4\nb: -2E+3\nc: 3\nd: '1e-4'\ne: abc\n") == \
        {"a": 1e-4, "b": -2000.0, "c": 3, "d": "1e-4", "e": "abc"}
    f = tmp_path / "c.yaml"
    f.write_text("policy_lr: 1e-4\ntotal_steps: 2e6\n")
    assert load_config_file(f)["policy_lr"] == 1e-4
    cfg = resolve_config("Pendulum-v1", "ppo", config=f)
    assert cfg.policy_lr == 1e-4 and cfg.total_steps == 2_000_000
    assert isinstance(cfg.total_steps, int)


@pytest.mark.parametrize("text, match", [
    ('policy_lr: "abc"\n', "policy_lr='abc' is not a number"),
    ("epochs: 2.5\n", "epochs=2.5 is not an integer"),
    ('anneal_lr: "maybe"\n', "anneal_lr='maybe' is not a boolean"),
    ("hidden: [64, x]\n", "hidden='x' is not an integer"),
    ("polcy_lr: 1e-3\n", "did you mean policy_lr"),
    ("num_envs: 0\n", "num_envs must be >= 1"),
])
def test_config_file_is_checked_before_anything_is_written(tmp_path, capsys, text, match):
    f = tmp_path / "c.yaml"
    f.write_text(text)
    out = tmp_path / "r"
    err = train_fails(TINY + ["--config", str(f), "--out", str(out)], capsys, match)
    if "must be" not in match:  # a type error names the file; a range error, the field
        assert str(f) in err
    assert not out.exists()


def test_booleans_read_alike_from_set_config_and_python(tmp_path):
    from samdp.deep.train import build_parser, config_from_args

    f = tmp_path / "c.yaml"
    f.write_text('anneal_lr: "no"\nclip_value: yes\n')
    by_file = resolve_config("Pendulum-v1", "ppo", config=f)
    by_set = config_from_args(build_parser().parse_args(
        ["--env", "Pendulum-v1", "--set", "anneal_lr=no", "clip_value=yes"]))
    by_py = resolve_config("Pendulum-v1", "ppo", overrides={"anneal_lr": False,
                                                            "clip_value": True})
    assert by_file == by_set == by_py
    assert by_file.anneal_lr is False and by_file.clip_value is True


def test_one_check_for_library_overrides_and_sweep_specs():
    from samdp.deep.sweep.spec import SpecError
    from samdp.deep.sweep.spec_parse import parse_spec

    with pytest.raises(ValueError, match="overrides: epochs=2.5 is not an integer"):
        resolve_config("Pendulum-v1", "ppo", overrides={"epochs": 2.5})
    with pytest.raises(ValueError, match="did you mean policy_lr"):
        resolve_config("Pendulum-v1", "ppo", overrides={"polcy_lr": 1e-3})
    spec = {"kind": "deep", "train": {"envs": ["Pendulum-v1"], "methods": ["ppo"], "seeds": [0],
                                      "overrides": {"epochs": 2.5}}}
    with pytest.raises(SpecError, match="epochs=2.5 is not an integer"):
        parse_spec(spec)
    spec["train"]["overrides"] = {}
    spec["train"]["grid"] = {"anneal_lr": [True, "maybe"]}
    with pytest.raises(SpecError, match="train.grid.anneal_lr.*not a boolean"):
        parse_spec(spec)


def test_coerce_fields_rules():
    got = coerce_fields(PPOConfig, {"epochs": "1e1", "gamma": 1, "hidden": "32,16",
                                    "tensorboard": 0, "network": "lstm"}, "x")
    assert got == {"epochs": 10, "gamma": 1.0, "hidden": (32, 16), "tensorboard": False,
                   "network": "lstm"}
    assert isinstance(got["gamma"], float)
    for bad in ({"epochs": True}, {"gamma": "high"}, {"network": 3}, {"tensorboard": 2}):
        with pytest.raises(ValueError, match="x: "):
            coerce_fields(PPOConfig, bad, "x")


def test_library_equals_the_command_bit_for_bit(tmp_path):
    from samdp.deep import train

    assert train.main(TINY + ["--out", str(tmp_path / "cli")]) == 0
    cfg = resolve_config("Pendulum-v1", "ppo", steps=128, seed=1,
                         overrides={"num_steps": 64, "num_minibatches": 2, "epochs": 1,
                                    "tensorboard": False})
    agent = train_agent(cfg, tmp_path / "lib")
    assert agent.meta["steps"] == 128
    for f in ("agent.pt", "config.json"):
        assert (tmp_path / "cli" / f).read_bytes() == (tmp_path / "lib" / f).read_bytes(), f
    assert json.loads((tmp_path / "lib" / "config.json").read_text())["epochs"] == 1
    # the library raises (never exits) on a directory that already holds a run
    with pytest.raises(ValueError, match="is not empty"):
        train_agent(cfg, tmp_path / "lib")


@pytest.mark.parametrize("module", ["samdp.deep.train", "samdp.deep.sweep.command",
                                    "samdp.deep.sweep.adopt_command", "samdp.deep.evaluate"])
def test_help_texts_show_no_rest_markup(module, capsys):
    import importlib
    import re

    mod = importlib.import_module(module)
    with pytest.raises(SystemExit):
        mod.main(["--help"])
    text = capsys.readouterr().out
    assert "usage:" in text and "``" not in text
    assert not re.search(r":(mod|func|class|meth|data|attr):`", text), text


def test_plain_text():
    from samdp.deep.cli_args import plain_text

    assert plain_text("see :func:`samdp.deep.train_agent`, :class:`~samdp.deep.engine.ppo.PPOTrainer` "
                      "and ``--set``::\n") == \
        "see samdp.deep.train_agent, PPOTrainer and --set:\n"
