"""Damaged files (empty, cut short, random bytes, foreign content) are refused with an error that
names the file, says what is wrong and what to do; atomic writes leave no partial file."""

import os

import numpy as np
import pytest
from conftest import run_forked, train

from samdp.deep import load_agent
from samdp.deep.atomic_io import (
    FAULT_ENV,
    DamagedFileError,
    truncate_csv,
    write_json_atomic,
)

TINY = {"num_steps": 64, "num_minibatches": 1, "epochs": 1, "hidden": (8,), "checkpoint_every": 1}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "run"
    train("ppo", out, 128, TINY)
    return out


def damage(path, how):
    data = path.read_bytes()
    if how == "empty":
        path.write_bytes(b"")
    elif how == "truncated":
        path.write_bytes(data[: len(data) // 2])
    elif how == "random":
        path.write_bytes(np.random.default_rng(0).bytes(len(data)))
    elif how == "json":
        path.write_bytes(b'{"format": "something else"}')


EXPECT = {"empty": "empty", "truncated": "cut short", "random": "not a torch file",
          "json": "not a torch file"}


@pytest.mark.parametrize("how", ["empty", "truncated", "random", "json"])
def test_damaged_agent_file(run, tmp_path, how):
    p = tmp_path / "agent.pt"
    p.write_bytes((run / "agent.pt").read_bytes())
    load_agent(p)  # intact
    damage(p, how)
    with pytest.raises(DamagedFileError, match=EXPECT[how]) as e:
        load_agent(p)
    msg = str(e.value)
    assert str(p) in msg and "agent file" in msg and "Re-train" in msg
    assert isinstance(e.value, ValueError)


def test_foreign_torch_file_is_not_an_agent(tmp_path):
    import torch

    p = tmp_path / "agent.pt"
    torch.save({"weights": torch.zeros(3)}, p)
    with pytest.raises(DamagedFileError, match="not a samdp agent file"):
        load_agent(p)


@pytest.mark.parametrize("how", ["empty", "truncated", "random"])
def test_damaged_checkpoint_refuses_resume(run, tmp_path, how, capsys):
    from samdp.deep import train as train_cli

    out = tmp_path / "run"
    out.mkdir()
    for f in ("checkpoint.pt", "config.json", "log.csv"):
        (out / f).write_bytes((run / f).read_bytes())
    damage(out / "checkpoint.pt", how)
    assert train_cli.main(["--resume", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert str(out / "checkpoint.pt") in err and "training checkpoint" in err
    assert EXPECT[how] in err and "start the run again" in err
    assert not (out / "agent.pt").exists()


def test_damaged_config_refuses_resume(run, tmp_path):
    from samdp.deep.workflows.training import resume_config

    out = tmp_path / "run"
    out.mkdir()
    (out / "checkpoint.pt").write_bytes((run / "checkpoint.pt").read_bytes())
    (out / "config.json").write_text('{"env_id": "Hop')
    with pytest.raises(DamagedFileError, match="config.json: the run's config file is not valid"):
        resume_config(out)


def test_log_with_a_foreign_header_is_named(run, tmp_path):
    from samdp.deep.workflows.training import resume_config, train_agent

    out = tmp_path / "run"
    out.mkdir()
    for f in ("checkpoint.pt", "config.json"):
        (out / f).write_bytes((run / f).read_bytes())
    (out / "log.csv").write_text("a,b\n1,2\n")
    with pytest.raises(DamagedFileError, match="log.csv: its header has no 'iteration'"):
        train_agent(resume_config(out), out, resume=True)


def test_truncate_csv_keeps_rows_up_to_the_iteration_and_drops_a_cut_line(tmp_path):
    p = tmp_path / "log.csv"
    p.write_bytes(b"iteration,x\r\n1,a\r\n2,b\r\n3,c\r\n4,d")  # row 4 cut short
    assert truncate_csv(p, 2) == ["iteration", "x"]
    assert p.read_bytes() == b"iteration,x\r\n1,a\r\n2,b\r\n"
    p.write_bytes(b"iteration,x\r\n1,a\r\n2,b\r\n")
    assert truncate_csv(p, 5) == ["iteration", "x"]  # nothing to cut: unchanged
    assert p.read_bytes() == b"iteration,x\r\n1,a\r\n2,b\r\n"
    p.write_bytes(b"iteration,x\r\n1,a\r\nzz,b\r\n")
    with pytest.raises(DamagedFileError, match="line 3"):
        truncate_csv(p, 5)


def _write_twice(path):
    write_json_atomic(path, {"v": 1})
    write_json_atomic(path, {"v": 2, "pad": "x" * 100_000})


def test_kill_in_the_middle_of_a_write_keeps_the_old_file(tmp_path):
    p = tmp_path / "rec.json"
    assert run_forked(_write_twice, p, env={FAULT_ENV: "mid:rec.json@2"}) == -9
    assert p.read_text() == '{\n "v": 1\n}\n'  # the old, complete file
    stale = list(tmp_path.glob(".rec.json.*.tmp"))
    assert len(stale) == 1 and 0 < stale[0].stat().st_size < 100_000
    from samdp.deep.atomic_io import remove_stale_temporaries

    assert remove_stale_temporaries(tmp_path) == stale and not list(tmp_path.glob(".*.tmp"))


def test_kill_while_a_snapshot_is_written_leaves_no_partial_snapshot(tmp_path):
    out = tmp_path / "run"
    code = run_forked(train, "ppo", out, 192, TINY, env={FAULT_ENV: "mid:agent_iter00002.pt@1"})
    assert code == -9
    snaps = sorted(p.name for p in (out / "checkpoints").iterdir())
    assert snaps[1] == "agent_iter00001.pt" and snaps[0].startswith(".agent_iter00002.pt.")
    assert not (out / "checkpoints" / "agent_iter00002.pt").exists()
    load_agent(out / "checkpoints" / "agent_iter00001.pt")
    assert run_forked(train, "ppo", out, 192, TINY, True) == 0
    assert sorted(os.listdir(out / "checkpoints")) == [f"agent_iter0000{i}.pt" for i in (1, 2, 3)]
    for i in (1, 2, 3):
        load_agent(out / "checkpoints" / f"agent_iter0000{i}.pt")
