"""Sweeps and figure scripts under the output rule; a sweep whose finished trial's file is
damaged says how to run that trial again (a plain re-run fails the same way)."""

import json

import pytest
from conftest import ROOT, refused, run_main, tree_hashes

TOY = ROOT / "tests" / "deep" / "sweep_toy.py"


@pytest.fixture
def toy_spec_file(tmp_path):
    pytest.importorskip("torch")
    yaml = pytest.importorskip("yaml")
    from samdp.deep.sweep.kinds import register_kind

    register_kind("toy", TOY)
    spec = {"name": "t", "kind": "toy",
            "train": {"envs": ["Hopper-v5"], "methods": ["ppo"], "seeds": [0], "steps": 100,
                      "eval_episodes": 2},
            "attacks": {"episodes": 2, "eps": 0.075, "suite": ["random"]}}
    p = tmp_path / "spec.yaml"
    p.write_text(yaml.safe_dump(spec))
    return p


def _sweep():
    from samdp.deep.sweep.command import main

    return main


def test_sweep_into_a_non_empty_folder_that_holds_no_sweep(toy_spec_file, tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("mine\n")
    refused(_sweep(), [str(toy_spec_file), "--out", str(out), "--workers", "0", "--no-progress"],
            capsys, [str(out), "is not empty", "--overwrite"], [tmp_path])


def test_sweep_overwrite_sets_the_folder_aside(toy_spec_file, tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("mine\n")
    code, text = run_main(_sweep(), [str(toy_spec_file), "--out", str(out), "--workers", "0",
                                     "--no-progress", "--overwrite"], capsys)
    assert code == 0, text
    (aside,) = tmp_path.glob("mine.replaced-*")
    assert (aside / "notes.txt").read_text() == "mine\n" and (out / "sweep.json").exists()


def test_sweep_out_an_existing_file(toy_spec_file, tmp_path, capsys):
    f = tmp_path / "notes.txt"
    f.write_text("mine\n")
    refused(_sweep(), [str(toy_spec_file), "--out", str(f), "--workers", "0"], capsys,
            [str(f), "is a file"], [tmp_path])


def test_sweep_summarize_a_folder_without_results(toy_spec_file, tmp_path, capsys):
    (tmp_path / "o").mkdir()
    refused(_sweep(), [str(toy_spec_file), "--out", str(tmp_path / "o"), "--summarize"], capsys,
            ["--summarize", str(tmp_path / "o"), "results.jsonl"], [tmp_path])
    assert list((tmp_path / "o").iterdir()) == []


def test_sweep_into_a_folder_another_live_driver_holds(toy_spec_file, tmp_path, capsys):
    import os

    out = tmp_path / "o"
    out.mkdir()
    (out / "sweep.lock").write_text(f"{os.getppid()}\n")  # a live process, not this one
    refused(_sweep(), [str(toy_spec_file), "--out", str(out), "--workers", "0", "--no-progress"],
            capsys, ["another sweep", str(out)], [tmp_path])


def test_sweep_bad_workers_refused(toy_spec_file, tmp_path, capsys):
    refused(_sweep(), [str(toy_spec_file), "--out", str(tmp_path / "o"), "--workers", "-1"],
            capsys, ["--workers", ">= 0"], [tmp_path])
    assert not (tmp_path / "o").exists()


def test_sweep_damaged_agent_of_a_finished_trial_says_redo_and_redo_works(toy_spec_file, tmp_path,
                                                                         capsys):
    out = tmp_path / "o"
    argv = [str(toy_spec_file), "--out", str(out), "--workers", "0", "--no-progress"]
    assert run_main(_sweep(), argv, capsys)[0] == 0
    (train_dir,) = [d for d in (out / "trials").iterdir()
                    if json.loads((d / "spec.json").read_text())["stage"] == "train"]
    for d in (out / "trials").iterdir():  # the attacks run again, on the damaged agent
        if d != train_dir:
            (d / "done.json").unlink()
    (train_dir / "agent.json").write_text('{"natural": 1')
    code, text = run_main(_sweep(), argv, capsys)
    assert code == 1 and "Traceback" not in text
    assert f"--redo {train_dir.name}" in text and "agent.json" in text
    before = tree_hashes(out / "trials" / train_dir.name)
    code, again = run_main(_sweep(), argv, capsys)  # a plain re-run: the same failure
    assert code == 1 and f"--redo {train_dir.name}" in again
    assert tree_hashes(out / "trials" / train_dir.name) == {
        k: v for k, v in tree_hashes(out / "trials" / train_dir.name).items() if k in before}
    code, text = run_main(_sweep(), argv + ["--redo", train_dir.name], capsys)
    assert code == 0, text
    (aside,) = train_dir.glob("superseded-*")
    assert (aside / "agent.json").read_text() == '{"natural": 1'
    assert json.loads((train_dir / "agent.json").read_text())["natural"] > 0


def test_sweep_redo_of_an_unknown_trial_refused(toy_spec_file, tmp_path, capsys):
    out = tmp_path / "o"
    argv = [str(toy_spec_file), "--out", str(out), "--workers", "0", "--no-progress"]
    assert run_main(_sweep(), argv, capsys)[0] == 0
    refused(_sweep(), argv + ["--redo", "nosuchtrial"], capsys, ["--redo", "nosuchtrial"],
            [out / "trials"])


def _figure1():
    from gridworld.figure1 import main

    return main


def test_figure1_out_an_existing_file(tmp_path, capsys):
    f = tmp_path / "fig"
    f.write_text("mine\n")
    refused(_figure1(), ["--out", str(f)], capsys, [str(f), "is a file"], [tmp_path])


def test_figure1_a_differing_existing_figure_refused_then_overwrite(tmp_path, capsys):
    (tmp_path / "figure1.json").write_text("{}\n")
    refused(_figure1(), ["--out", str(tmp_path), "--time-limit", "1"], capsys,
            [str(tmp_path / "figure1.json"), "differs", "--overwrite"], [tmp_path])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["figure1.json"]  # nothing written
    code, text = run_main(_figure1(), ["--out", str(tmp_path), "--time-limit", "1",
                                       "--overwrite"], capsys)
    assert code == 0, text
    (aside,) = tmp_path.glob("figure1.json.replaced-*")
    assert aside.read_text() == "{}\n" and (tmp_path / "figure1.png").exists()
    # regenerating the same bytes (as into the checkout's paper_figs/) needs no --overwrite,
    # changes nothing and sets nothing aside
    before = tree_hashes(tmp_path)
    assert run_main(_figure1(), ["--out", str(tmp_path), "--time-limit", "1"], capsys)[0] == 0
    assert tree_hashes(tmp_path) == before


def test_figure1_bad_time_limit(tmp_path, capsys):
    refused(_figure1(), ["--out", str(tmp_path / "f"), "--time-limit", "0"], capsys,
            ["--time-limit", "> 0"], [tmp_path])
    assert not (tmp_path / "f").exists()


def test_atla_figure_existing_png_refused_before_any_work(tmp_path, capsys, monkeypatch):
    from gridworld import atla_figure

    ran = []
    monkeypatch.setattr(atla_figure, "run", lambda **k: ran.append(k))
    (tmp_path / "gridworld_atla.png").write_bytes(b"old png")
    refused(atla_figure.main, ["--out", str(tmp_path)], capsys,
            [str(tmp_path / "gridworld_atla.png"), "exists", "--overwrite"], [tmp_path])
    refused(atla_figure.main, ["--out", str(tmp_path / "new"), "--rounds", "-1"], capsys,
            ["--rounds", ">= 0"], [tmp_path])
    assert ran == [] and not (tmp_path / "new").exists()
