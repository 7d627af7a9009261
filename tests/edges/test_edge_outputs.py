"""The output rule: a result is never overwritten or mixed with another run's.

A non-empty output folder or an existing output file is refused, naming it and the ways on
(--resume where it applies, --overwrite); --overwrite sets the old files aside as
NAME.replaced-<time> (nothing deleted); evaluate without --out writes nothing.
"""

import json
import shutil

import pytest
from conftest import TINY, needs_deep, refused, run_main, tree_hashes

pytestmark = needs_deep


def _mains():
    from samdp.deep import attack, evaluate, train

    return train.main, attack.main, evaluate.main


def test_train_into_a_folder_with_an_agent_and_a_stale_eval_but_no_checkpoint(run_copy, capsys):
    train, _, _ = _mains()
    (run_copy / "checkpoint.pt").unlink()
    (run_copy / "eval.json").write_text('{"mean": 1234.5, "episodes": 50}\n')
    msg = refused(train, TINY + ["--out", str(run_copy)], capsys,
                  [str(run_copy), "is not empty", "--overwrite", "replaced-"], [run_copy])
    assert "--resume" not in msg  # nothing there to resume


def test_train_after_the_checkpoint_was_moved_aside(run_copy, tmp_path, capsys):
    """The old run's snapshots (and TensorBoard events) would mix with the new run's."""
    train, _, _ = _mains()
    (run_copy / "checkpoint.pt").rename(tmp_path / "checkpoint.pt.bak")
    (run_copy / "tb").mkdir()
    (run_copy / "tb" / "events.out.tfevents.1.host").write_bytes(b"old events")
    refused(train, TINY + ["--out", str(run_copy)], capsys,
            [str(run_copy), "checkpoints", "--overwrite"], [run_copy])


def test_train_into_a_finished_run_names_resume_and_overwrite(run_copy, capsys):
    train, _, _ = _mains()
    refused(train, TINY + ["--out", str(run_copy)], capsys,
            [f"--resume {run_copy}", "--overwrite"], [run_copy])


def test_train_overwrite_sets_the_old_run_aside(run_copy, tmp_path, capsys):
    train, _, _ = _mains()
    old = tree_hashes(run_copy)
    assert train(TINY + ["--out", str(run_copy), "--overwrite", "--seed", "1"]) == 0
    (aside,) = tmp_path.glob("run.replaced-*")
    moved = {k.replace(str(aside), str(run_copy)): v for k, v in tree_hashes(aside).items()}
    assert moved == old  # every old file kept, byte for byte
    assert json.loads((run_copy / "config.json").read_text())["seed"] == 1


def test_evaluate_without_out_writes_nothing_into_the_agents_folder(run_copy, capsys):
    _, _, evaluate = _mains()
    (run_copy / "eval.json").write_text('{"mean": 1.0, "episodes": 50}\n')
    before = tree_hashes(run_copy)
    code, text = run_main(evaluate, ["--agent", str(run_copy), "--episodes", "2",
                                     "--max-steps", "5"], capsys)
    assert code == 0 and "Traceback" not in text
    assert tree_hashes(run_copy) == before


def test_evaluate_without_out_on_a_shipped_agent_leaves_its_eval_json(capsys):
    from samdp.deep.agents.agent import PRETRAINED_DIR

    _, _, evaluate = _mains()
    shipped = PRETRAINED_DIR / "hopper-ppo"
    before = tree_hashes(shipped)
    code, text = run_main(evaluate, ["--agent", str(shipped), "--episodes", "1",
                                     "--max-steps", "5"], capsys)
    assert code == 0 and "Traceback" not in text
    assert tree_hashes(shipped) == before


def test_evaluate_out_existing_file_refused_then_set_aside(tiny_run, tmp_path, capsys):
    _, _, evaluate = _mains()
    out = tmp_path / "eval.json"
    out.write_text('{"mean": 3000.0}\n')
    argv = ["--agent", str(tiny_run), "--episodes", "1", "--max-steps", "5", "--out", str(out)]
    refused(evaluate, argv, capsys, [str(out), "exists", "--overwrite"], [tmp_path, tiny_run])
    assert evaluate(argv + ["--overwrite"]) == 0
    (aside,) = tmp_path.glob("eval.json.replaced-*")
    assert aside.read_text() == '{"mean": 3000.0}\n'
    assert json.loads(out.read_text())["episodes"] == 1


def test_evaluate_out_a_folder_refused(tiny_run, tmp_path, capsys):
    _, _, evaluate = _mains()
    (tmp_path / "res").mkdir()
    refused(evaluate, ["--agent", str(tiny_run), "--episodes", "1", "--out",
                       str(tmp_path / "res")], capsys, [str(tmp_path / "res"), "folder"],
            [tmp_path, tiny_run])


def test_attack_out_non_empty_refused_then_set_aside(tiny_run, tmp_path, capsys):
    _, attack, _ = _mains()
    out = tmp_path / "att"
    out.mkdir()
    (out / "attack.json").write_text('{"mean": 42.0}\n')
    argv = ["--agent", str(tiny_run), "--attack", "random", "--episodes", "1", "--no-natural",
            "--eps", "0.05", "--out", str(out)]
    refused(attack, argv, capsys, [str(out), "is not empty", "--resume", "--overwrite"],
            [tmp_path, tiny_run])
    assert attack(argv + ["--overwrite"]) == 0
    (aside,) = tmp_path.glob("att.replaced-*")
    assert (aside / "attack.json").read_text() == '{"mean": 42.0}\n'
    assert json.loads((out / "attack.json").read_text())["attack"] == "random"


def test_attack_resume_with_another_request_is_refused(tiny_run, tmp_path, capsys):
    _, attack, _ = _mains()
    out = tmp_path / "att"
    base = ["--agent", str(tiny_run), "--attack", "random", "--no-natural", "--eps", "0.05",
            "--out", str(out)]
    assert attack(base + ["--episodes", "1"]) == 0
    refused(attack, base + ["--episodes", "2", "--resume"], capsys,
            ["another request", "episodes", "--overwrite"], [tmp_path, tiny_run])


def test_resume_and_overwrite_together_refused(tiny_run, tmp_path, capsys):
    _, attack, _ = _mains()
    refused(attack, ["--agent", str(tiny_run), "--attack", "random", "--out", str(tmp_path / "a"),
                     "--resume", "--overwrite"], capsys, ["--resume", "--overwrite"], [tmp_path])
    assert not (tmp_path / "a").exists()


def test_evaluate_attacks_out_refused_when_its_attack_folder_is_not_empty(tiny_run, tmp_path,
                                                                          capsys):
    _, _, evaluate = _mains()
    (tmp_path / "suite").mkdir()
    (tmp_path / "suite" / "old.json").write_text("{}")
    refused(evaluate, ["--agent", str(tiny_run), "--attacks", "random", "--episodes", "1",
                       "--eps", "0.05", "--out", str(tmp_path / "suite.json")], capsys,
            [str(tmp_path / "suite"), "is not empty", "--overwrite"], [tmp_path, tiny_run])
    assert not (tmp_path / "suite.json").exists()


def test_library_train_agent_refuses_and_sets_aside(run_copy, tmp_path):
    from samdp.deep import train_agent
    from samdp.deep.workflows.training import run_config
    from samdp.outputs import OutputExistsError

    cfg = run_config(run_copy)
    before = tree_hashes(run_copy)
    with pytest.raises(OutputExistsError, match="is not empty"):
        train_agent(cfg, run_copy)
    assert tree_hashes(run_copy) == before
    shutil.rmtree(run_copy / "checkpoints")
    with pytest.raises(OutputExistsError, match="--overwrite"):
        train_agent(cfg, run_copy)
    with pytest.raises(ValueError, match="give one of them"):
        train_agent(cfg, run_copy, resume=True, overwrite=True)
    assert not list(tmp_path.glob("run.replaced-*"))


@pytest.mark.parametrize("cmd", ["train", "attack", "evaluate"])
def test_an_output_below_a_file_is_refused(tiny_run, tmp_path, capsys, cmd):
    train, attack, evaluate = _mains()
    f = tmp_path / "notes.txt"
    f.write_text("mine\n")
    below = f / "sub" / "out"
    argv = {"train": (train, TINY + ["--out", str(below)]),
            "attack": (attack, ["--agent", str(tiny_run), "--attack", "random", "--eps", "0.1",
                                "--out", str(below)]),
            "evaluate": (evaluate, ["--agent", str(tiny_run), "--episodes", "1",
                                    "--out", str(below / "e.json")])}[cmd]
    refused(*argv, capsys, [f"{f} is a file", "cannot be written"], [tmp_path, tiny_run])


def test_library_run_attack_refuses_a_non_empty_out_dir(tiny_run, tmp_path):
    from samdp.deep import load_agent, run_attack, run_attack_suite
    from samdp.outputs import OutputExistsError

    (tmp_path / "old.json").write_text("{}")
    before = tree_hashes(tmp_path)
    agent = load_agent(tiny_run)
    with pytest.raises(OutputExistsError, match="is not empty"):
        run_attack(agent, "random", eps=0.1, episodes=1, out_dir=tmp_path)
    with pytest.raises(OutputExistsError, match="is not empty"):
        run_attack_suite(agent, "random", eps=0.1, episodes=1, out_dir=tmp_path)
    assert tree_hashes(tmp_path) == before


def test_evaluate_attacks_out_without_a_suffix_refused(tiny_run, tmp_path, capsys):
    """The trained attacks' folder (--out without .json) would be the --out file itself."""
    _, _, evaluate = _mains()
    refused(evaluate, ["--agent", str(tiny_run), "--attacks", "random", "--episodes", "1",
                       "--eps", "0.05", "--out", str(tmp_path / "res")], capsys,
            ["--out", str(tmp_path / "res"), ".json"], [tmp_path, tiny_run])
    assert list(tmp_path.iterdir()) == []
