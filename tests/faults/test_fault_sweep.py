"""A killed sweep driver takes its workers with it; a trial never runs twice at once; a damaged
done.json is named, set aside and its trial run again."""

import json
import os
import signal
import time
from dataclasses import replace
from pathlib import Path

import pytest
import sweep_toy
from conftest import run_forked

from samdp.deep import train_agent
from samdp.deep.atomic_io import FAULT_ENV
from samdp.deep.sweep import trials as trials_mod
from samdp.deep.sweep.backends import InlineBackend
from samdp.deep.sweep.command import main
from samdp.deep.sweep.kinds import KIND_MODULES
from samdp.deep.sweep.plan import train_trials
from samdp.deep.sweep.runner import run_sweep
from samdp.deep.sweep.spec_parse import parse_spec
from samdp.deep.sweep.trials import attempts, execute_trial, read_done, trial_lock


def toy_spec(**train_kw):
    train = {"envs": ["Hopper-v5"], "methods": ["ppo"], "seeds": [0, 1], "steps": 100,
             "eval_episodes": 2, **train_kw}
    return {"name": "t", "kind": "toy", "train": train,
            "attacks": {"episodes": 2, "eps": 0.075, "suite": ["random"]}}


def starts(d):
    return sum(1 for a in attempts(d) if a["event"] == "start")


def children(pid):
    """Pids whose parent is ``pid`` (from /proc)."""
    out = []
    for p in Path("/proc").iterdir():
        if p.name.isdigit():
            try:
                stat = (p / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(p.name))
    return out


def running(pid):
    """Alive and not a zombie."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc (Linux)")
def test_killed_driver_takes_its_workers_and_no_trial_runs_twice(tmp_path):
    p, out = sweep_toy.start_sweep(toy_spec(seeds=[0, 1, 2, 3], overrides={"toy_sleep_s": 2.0}),
                                   tmp_path, workers=2)
    try:
        t0 = time.time()
        while not any(starts(d) for d in out.glob("trials/*")):
            assert p.poll() is None, "the sweep ended before it could be killed"
            assert time.time() - t0 < 120, "no trial started within 120 s"
            time.sleep(0.05)
        workers = children(p.pid)
        assert workers, "the driver has no worker processes"
        os.kill(p.pid, signal.SIGKILL)  # the driver only, not its process group
        p.wait()
        t0 = time.time()
        while any(running(w) for w in workers) and time.time() - t0 < 10:
            time.sleep(0.05)
        survivors = [w for w in workers if running(w)]
        assert not survivors, f"workers {survivors} outlived their driver"
    finally:
        try:
            os.killpg(p.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    assert not list(out.glob("trials/*/done.json"))  # killed while the first trials slept
    assert main([str(tmp_path / "spec.yaml"), "--out", str(out), "--workers", "0", "--no-progress"]) == 0
    for td in (out / "trials").iterdir():
        done = read_done(td)
        assert done is not None and done["attempt"] == starts(td), td.name
        assert not (td / "error.json").exists(), td.name  # no orphan attempt failed beside it
        assert starts(td) <= 2


def test_a_held_trial_lock_is_respected(tmp_path, monkeypatch):
    spec = parse_spec(toy_spec())
    t = train_trials(spec)[0]
    d = tmp_path / "trials" / t.id
    d.mkdir(parents=True)
    payload = {"id": t.id, "dir": str(d), "params": t.params, "deps": {},
               "kind_module": KIND_MODULES["toy"]}
    monkeypatch.setattr(trials_mod, "LOCK_WAIT_S", 0.3)
    with trial_lock(d):  # another process running the trial
        rec = execute_trial(payload)
        assert rec["status"] == "error" and "being run by another process" in rec["error"]
        assert f"pid {os.getpid()}" in rec["error"]
        assert starts(d) == 0 and not (d / "done.json").exists()
    rec = execute_trial(payload)  # the lock is free again
    assert rec["status"] == "ok" and starts(d) == 1


@pytest.mark.parametrize("damage", [b"", b'{"id": "x", "stat', b'[1, 2]', b'{"status": "error"}'])
def test_damaged_done_json_is_set_aside_and_the_trial_rerun(tmp_path, capsys, damage):
    spec = parse_spec(toy_spec())
    res = run_sweep(spec, tmp_path, InlineBackend(), progress=False)
    assert res.complete
    def results() -> list[dict]:  # every line, without its (timing) elapsed_s
        return [{k: v for k, v in json.loads(line).items() if k != "elapsed_s"}
                for line in (tmp_path / "results.jsonl").read_text().splitlines()]

    before = results()
    t = train_trials(spec)[1]
    td = tmp_path / "trials" / t.id
    good = json.loads((td / "done.json").read_text())
    (td / "done.json").write_bytes(damage)
    capsys.readouterr()
    res2 = run_sweep(spec, tmp_path, InlineBackend(), progress=False)
    err = capsys.readouterr().err
    assert res2.complete and res2.executed == 1
    assert f"trial {t.id}" in err and str(td / "done.json") in err and "run again" in err
    aside = list(td.glob("done.json.damaged-*"))
    assert len(aside) == 1 and aside[0].read_bytes() == damage
    new = json.loads((td / "done.json").read_text())
    assert new["result"] == good["result"] and new["attempt"] == 2 == starts(td)
    assert results() == before


def _deep_train_trial(tmp_path):
    from samdp.deep.sweep.records import prepare_trial_dir, trial_payload

    spec = parse_spec({
        "name": "resume", "kind": "deep",
        "train": {"envs": ["Hopper-v5"], "methods": ["ppo"], "seeds": [0], "steps": 512,
                  "eval_episodes": 1,
                  "overrides": {"num_steps": 128, "num_minibatches": 2, "epochs": 1,
                                "hidden": [16, 16], "max_episode_steps": 60,
                                "checkpoint_every": 1}},
        "attacks": {"episodes": 1, "suite": ["random"]}})
    (t,) = train_trials(spec)
    prepare_trial_dir(tmp_path, t)
    return trial_payload(tmp_path, t)


def test_a_killed_training_trial_resumes_from_its_checkpoint(tmp_path):
    """kill -9 a deep training trial in its third iteration (after checkpoint 2); the next attempt
    continues from that checkpoint (it does not start again) and ends with the agent of an
    uninterrupted trial, bit for bit."""
    ref = _deep_train_trial(tmp_path / "ref")
    assert execute_trial(ref)["status"] == "ok"
    cut = _deep_train_trial(tmp_path / "cut")
    d = Path(cut["dir"])
    assert run_forked(execute_trial, cut, env={FAULT_ENV: "iteration:3@1"}) == -9
    assert read_done(d) is None and (d / "run" / "checkpoint.pt").exists()
    done = execute_trial(cut)
    assert done["status"] == "ok" and done["attempt"] == 2
    assert "resuming" in (d / "log.txt").read_text()
    want = read_done(Path(ref["dir"]))["result"]
    assert done["result"]["agent_digest"] == want["agent_digest"]
    assert done["result"]["natural"] == want["natural"]
    log = (d / "run" / "log.csv").read_text().splitlines()
    assert [r.split(",")[0] for r in log[1:]] == ["1", "2", "3", "4"]  # each iteration once


def test_a_training_trial_with_another_config_starts_again(tmp_path, monkeypatch):
    """A run left in the trial by other settings (e.g. the library's defaults changed between
    attempts) is not resumed: the trial trains from the start."""
    from samdp.deep.sweep import deep_trials

    cut = _deep_train_trial(tmp_path)
    d = Path(cut["dir"])
    cfg = deep_trials.trial_config(cut["params"])
    train_agent(replace(cfg, seed=99, total_steps=256), d / "run")
    assert not deep_trials._resumable(d / "run", cfg)
    done = execute_trial(cut)
    assert done["status"] == "ok" and "resuming" not in (d / "log.txt").read_text()
    assert done["result"]["steps_trained"] >= 512
