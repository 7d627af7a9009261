"""Adopting a finished `samdp.deep.train` run as a sweep's training trial (samdp.deep.sweep.adopt)."""

import json
from pathlib import Path

import pytest

from samdp.deep.sweep.adopt import adopt_run
from samdp.deep.sweep.adopt_command import main
from samdp.deep.sweep.backends import InlineBackend
from samdp.deep.sweep.plan import train_trials
from samdp.deep.sweep.runner import run_sweep
from samdp.deep.sweep.spec import SpecError
from samdp.deep.sweep.spec_parse import load_spec
from samdp.deep.sweep.trials import execute_trial, read_done
from samdp.deep.train import main as train_main

REPO = Path(__file__).resolve().parents[2]
TINY = REPO / "bench" / "sweeps" / "tiny.yaml"


def _train(out: Path, seed: int = 0, extra: tuple = ()) -> Path:
    # what a user runs by hand: the CLI with the sweep's overrides, but logging left at its defaults
    argv = ["--env", "Pendulum-v1", "--method", "ppo", "--steps", "256", "--seed", str(seed),
            "--out", str(out), "--no-progress", "--set", "num_steps=128",
            "--set", "num_minibatches=2", "--set", "epochs=2", *extra]
    assert train_main(argv) == 0
    return out


@pytest.fixture(scope="module")
def hand_run(tmp_path_factory):
    return _train(tmp_path_factory.mktemp("hand") / "run")


def test_adopted_run_equals_the_trial_the_sweep_would_train(hand_run, tmp_path):
    spec = load_spec(TINY)
    rec = adopt_run(spec, tmp_path / "adopted", "ppo", 0, hand_run, log=lambda *_: None)
    trial = next(t for t in train_trials(spec) if t.params["method"] == "ppo")
    assert rec["id"] == trial.id
    assert (tmp_path / "adopted" / "trials" / trial.id / "run" / "agent.pt").exists()
    # the same trial trained by the sweep itself: same parameters, same natural episodes
    fresh = execute_trial({"id": trial.id, "dir": str(tmp_path / "fresh" / trial.id),
                           "params": trial.params, "deps": {}})
    assert fresh["status"] == "ok"
    assert rec["result"]["agent_digest"] == fresh["result"]["agent_digest"]
    assert rec["result"]["natural"] == fresh["result"]["natural"]
    assert rec["result"]["adopted_from"] == str(hand_run.resolve())


def test_sweep_after_adoption_trains_only_the_rest(hand_run, tmp_path):
    spec = load_spec(TINY)
    out = tmp_path / "sw"
    adopt_run(spec, out, "ppo", 0, hand_run, log=lambda *_: None)
    res = run_sweep(spec, out, InlineBackend(), progress=False, log=lambda *_: None)
    assert res.complete
    ppo = next(t for t in train_trials(spec) if t.params["method"] == "ppo")
    done = read_done(out / "trials" / ppo.id)
    assert done["attempt"] == 0 and "adopted_from" in done["result"]  # never retrained
    lines = [json.loads(x) for x in (out / "results.jsonl").read_text().splitlines()]
    assert sum(x["stage"] == "attack" for x in lines) == 2  # both agents attacked
    # training times: each run's own clock (its log), the adopted run's included, not the
    # adoption's evaluation time
    log = (hand_run / "log.csv").read_text().splitlines()
    logged = float(log[-1].split(",")[log[0].split(",").index("time_s")])
    times = {r["id"]: r["train_time_s"] for s in res.summary["setups"] for r in s["agents"]}
    assert times[ppo.id] == logged > 0 and all(t > 0 for t in times.values())


def test_a_run_with_another_config_is_refused_naming_the_field(tmp_path):
    spec = load_spec(TINY)
    other = _train(tmp_path / "other", extra=("--set", "policy_lr=0.001"))
    with pytest.raises(ValueError, match="policy_lr"):
        adopt_run(spec, tmp_path / "sw", "ppo", 0, other, log=lambda *_: None)
    assert not (tmp_path / "sw" / "trials").exists() or not any(
        (d / "done.json").exists() for d in (tmp_path / "sw" / "trials").iterdir())
    # a seed-0 run offered as the seed-1 trial of a sweep
    with pytest.raises(ValueError, match="seed"):
        adopt_run(load_spec_with_seed(tmp_path, 1), tmp_path / "sw2", "ppo", 1,
                  _train(tmp_path / "s0b"), log=lambda *_: None)


def load_spec_with_seed(tmp_path, seed):
    text = TINY.read_text().replace("seeds: [0]", f"seeds: [{seed}]")
    p = tmp_path / f"tiny_seed{seed}.yaml"
    p.write_text(text)
    return load_spec(p)


def test_unknown_trial_and_cli_errors(hand_run, tmp_path, capsys):
    spec = load_spec(TINY)
    with pytest.raises(SpecError, match="no training trial"):
        adopt_run(spec, tmp_path / "sw", "ppo", 7, hand_run, log=lambda *_: None)
    rc = main([str(TINY), "--out", str(tmp_path / "sw"), "--run", f"ppo:0={tmp_path}/missing"])
    assert rc == 1 and "config.json" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main([str(TINY), "--run", "ppo-without-seed"])


def test_a_field_missing_from_an_older_config_counts_as_its_default(hand_run, tmp_path):
    import shutil

    old = tmp_path / "old"
    shutil.copytree(hand_run, old)
    cfg = json.loads((old / "config.json").read_text())
    assert cfg.pop("max_episode_steps") == 0  # written before the field existed
    (old / "config.json").write_text(json.dumps(cfg))
    rec = adopt_run(load_spec(TINY), tmp_path / "sw", "ppo", 0, old, log=lambda *_: None)
    assert rec["status"] == "ok"
    cfg["bptt_len"] = cfg["bptt_len"] + 1  # a present field that differs is still refused
    (old / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(ValueError, match="bptt_len"):
        adopt_run(load_spec(TINY), tmp_path / "sw3", "ppo", 0, old, log=lambda *_: None)
