"""Sweep infrastructure on toy trials (no MuJoCo, no training): ids, stages, resume, selection.

The real-trial and Ray checks are in test_sweep_ray.py.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import sweep_toy
import yaml
from conftest import load_script

from samdp.deep.sweep.backends import InlineBackend, LocalBackend, make_backend
from samdp.deep.sweep.command import main
from samdp.deep.sweep.plan import Trial, train_trials
from samdp.deep.sweep.progress import sweep_progress
from samdp.deep.sweep.records import read_results
from samdp.deep.sweep.runner import run_sweep
from samdp.deep.sweep.selection import AgentScore, score_agents, select_median
from samdp.deep.sweep.spec import SpecError
from samdp.deep.sweep.spec_parse import _load_mapping, load_spec, parse_spec
from samdp.deep.sweep.summary import summary_from_results
from samdp.deep.sweep.trials import attempts, cpu_description

REPO = Path(__file__).resolve().parents[2]


def toy_spec(**train_kw):
    train = {"envs": ["Hopper-v5"], "methods": ["ppo", "atla-ppo-lstm"], "seeds": [0, 1, 2],
             "steps": 100, "eval_episodes": 4, **train_kw}
    return {"name": "t", "kind": "toy", "train": train,
            "attacks": {"episodes": 3, "eps": 0.075,
                        "suite": ["random", "critic", {"name": "rs", "grid": {"reg": [0.1, 1]}}],
                        "learned": [{"name": "optimal", "grid": {"policy_lr": [1, 2]}}]}}


def results(out):
    return {json.loads(x)["id"]: json.loads(x)["result"]
            for x in (Path(out) / "results.jsonl").read_text().splitlines()}


def ok_ends(d):
    return sum(1 for a in attempts(d) if a["event"] == "end" and a["status"] == "ok")


def starts(d):
    return sum(1 for a in attempts(d) if a["event"] == "start")


def test_toy_sweep_stages_and_rerun_is_a_no_op(tmp_path):
    spec = parse_spec(toy_spec())
    res = run_sweep(spec, tmp_path, InlineBackend(), progress=False)
    # 6 agents; 4 suite trials each (random, critic, 2 rs points); 2 learned points x 2 setups
    assert (res.total, res.done, res.executed, res.failed) == (6 + 24 + 4, 34, 34, ())
    assert len(results(tmp_path)) == 34
    for d in (tmp_path / "trials").iterdir():
        assert (d / "done.json").exists() and (d / "spec.json").exists()
        assert starts(d) == 1 and ok_ends(d) == 1
        assert not list(d.glob(".*.tmp"))  # atomic writes leave no temporaries
        start = next(a for a in attempts(d) if a["event"] == "start")
        assert start["cpu"] == cpu_description() != ""  # results are bit-identical per CPU model
    for row in (r for st in res.summary["setups"] for r in st["agents"]):
        assert row["train_elapsed_s"] >= 0  # run times beside the results
        assert all(a["elapsed_s"] >= 0 for a in row["attacks"].values())
    again = run_sweep(spec, tmp_path, InlineBackend(), progress=False)
    assert again.executed == 0 and again.done == 34
    assert again.summary == res.summary
    assert all(starts(d) == 1 for d in (tmp_path / "trials").iterdir())


def test_trial_ids_are_content_addressed():
    a = train_trials(parse_spec(toy_spec()))
    b = train_trials(parse_spec(toy_spec()))
    assert [t.id for t in a] == [t.id for t in b]
    assert len({t.id for t in a}) == len(a)
    c = train_trials(parse_spec(toy_spec(seeds=[0, 1, 2, 3])))
    assert {t.id for t in a} < {t.id for t in c}  # adding a seed reuses every other trial
    d = train_trials(parse_spec(toy_spec(steps=101)))
    assert not {t.id for t in a} & {t.id for t in d}


def test_seeds_per_method():
    """``seeds: {method: ..., default: ...}``: each method trains its own seeds, and the trials
    it shares with a spec of one seed list are the same trials."""
    per = train_trials(parse_spec(toy_spec(seeds={"ppo": [0, 1, 2], "default": {"count": 1}})))
    by_method = {}
    for t in per:
        by_method.setdefault(t.params["method"], []).append(t.params["seed"])
    assert by_method == {"ppo": [0, 1, 2], "atla-ppo-lstm": [0]}
    flat = {t.id for t in train_trials(parse_spec(toy_spec()))}
    assert {t.id for t in per} < flat  # 4 of the 6 agents, with the same ids
    assert parse_spec(toy_spec(seeds={"count": 2, "start": 5})).train.seeds == (5, 6)


def test_local_pool_gives_the_inline_results(tmp_path):
    spec = parse_spec(toy_spec())
    run_sweep(spec, tmp_path / "a", InlineBackend(), progress=False)
    pool = LocalBackend(2)
    try:
        run_sweep(spec, tmp_path / "b", pool, progress=False)
    finally:
        pool.close()
    assert results(tmp_path / "a") == results(tmp_path / "b")
    assert (tmp_path / "a" / "results.jsonl").read_text() != ""
    sa = json.loads((tmp_path / "a" / "summary.json").read_text())
    sb = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert sweep_toy.untimed(sa) == sweep_toy.untimed(sb)


def test_injected_failure_is_retried_once_on_rerun(tmp_path, monkeypatch):
    spec = parse_spec(toy_spec())
    victim = train_trials(spec)[1]
    monkeypatch.setenv("SAMDP_SWEEP_TEST_FAIL", victim.id)
    res = run_sweep(spec, tmp_path, InlineBackend(), progress=False)
    assert res.failed == (victim.id,) and not res.complete
    vd = tmp_path / "trials" / victim.id
    assert not (vd / "done.json").exists() and (vd / "error.json").exists()
    assert "injected failure" in json.loads((vd / "error.json").read_text())["error"]
    assert res.done == res.total - 1 - 4  # the agent and its 4 suite attacks are missing
    s = res.summary["setups"][0]
    assert any("not trained" in m for m in s["missing"])
    res2 = run_sweep(spec, tmp_path, InlineBackend(), progress=False)
    assert res2.complete and res2.executed == 1 + 4 + (res2.total - res.total)
    assert starts(vd) == 2 and ok_ends(vd) == 1 and not (vd / "error.json").exists()
    for d in (tmp_path / "trials").iterdir():
        assert ok_ends(d) == 1
        if d != vd:
            assert starts(d) == 1


def test_killed_sweep_resumes_each_trial_exactly_once(tmp_path):
    """SIGKILL a running sweep (driver and workers) after its first done.json; re-run it."""
    d = toy_spec(seeds=[0, 1, 2, 3], overrides={"toy_sleep_s": 0.4}, methods=["ppo"])
    p, out = sweep_toy.start_sweep(d, tmp_path, workers=1)
    try:
        t0 = time.time()
        while not list(out.glob("trials/*/done.json")):
            assert p.poll() is None, "the sweep ended before it could be killed"
            assert time.time() - t0 < 60, "no trial finished within 60 s"
            time.sleep(0.02)
    finally:
        os.killpg(p.pid, signal.SIGKILL)
        p.wait()
    before = {x.parent.name for x in out.glob("trials/*/done.json")}
    spec = load_spec(tmp_path / "spec.yaml")
    n_train = len(train_trials(spec))
    assert 1 <= len(before) < n_train  # killed mid-way through the training stage
    assert main([str(tmp_path / "spec.yaml"), "--out", str(out), "--resume", "--workers", "0",
                 "--no-progress"]) == 0
    dirs = list((out / "trials").iterdir())
    assert len(dirs) == n_train * (1 + 4) + 2
    for td in dirs:
        # each trial completed exactly once: by its last started attempt. (The kill may fall
        # between done.json and the attempt log's "end" line, so "end" lines are at most 1.)
        assert json.loads((td / "done.json").read_text())["attempt"] == starts(td), td.name
        assert ok_ends(td) <= 1 and starts(td) <= 2
        if td.name in before:
            assert starts(td) == 1  # finished trials were never run again
        else:
            assert ok_ends(td) == 1
    summary = json.loads((out / "summary.json").read_text())
    assert summary["trials"]["missing"] == 0 and summary["trials"]["done"] == len(dirs)
    assert len(results(out)) == len(dirs)


def test_sigint_stops_a_background_sweep_at_once_and_it_resumes(tmp_path):
    """A sweep started with SIGINT ignored (as a background job of a script) stops on kill -INT
    without waiting for its running trial (here a 60 s sleep), exit status 130."""
    import yaml as _yaml

    d = toy_spec(seeds=[0, 1], overrides={"toy_sleep_s": 60.0}, methods=["ppo"])
    (tmp_path / "spec.yaml").write_text(_yaml.safe_dump(d))
    out = tmp_path / "out"
    cmd = [sys.executable, "-c", sweep_toy.CLI, str(tmp_path / "spec.yaml"), "--out", str(out),
           "--workers", "1", "--no-progress"]
    p = subprocess.Popen(cmd, cwd=tmp_path, start_new_session=True,
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    try:
        t0 = time.time()
        while not any(starts(t) for t in out.glob("trials/*")):  # a trial is running
            assert p.poll() is None and time.time() - t0 < 60
            time.sleep(0.05)
        time.sleep(0.5)
        t_int = time.time()
        p.send_signal(signal.SIGINT)
        assert p.wait(timeout=30) == 130
        assert time.time() - t_int < 20  # not the 60 s of the running trial
        assert "interrupted" in p.stderr.read().decode()
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    assert not list(out.glob("trials/*/done.json")) and not (out / "sweep.lock").exists()
    t0 = time.time()
    while True:  # the worker went with the driver: nothing left in the sweep's process group
        try:
            os.killpg(p.pid, 0)
        except ProcessLookupError:
            break
        assert time.time() - t0 < 10, "a worker outlived the interrupted sweep"
        time.sleep(0.1)


# -- selection ----------------------------------------------------------------------------------


def test_select_median_on_hand_made_scores():
    sc = [AgentScore(f"a{i}", i, r, "rs") for i, r in enumerate([5.0, 1.0, 3.0, 4.0, 2.0])]
    assert select_median(sc).agent == "a2"  # robustness 3 is the median of 1..5
    assert select_median(sc[:4]).agent == "a2"  # even n: lower middle of [1, 3, 4, 5]
    tie = [AgentScore("x", 7, 1.0, "rs"), AgentScore("y", 3, 1.0, "rs"),
           AgentScore("z", 5, 1.0, "rs")]
    assert select_median(tie).seed == 5  # ties ordered by seed
    with pytest.raises(ValueError, match="no agents"):
        select_median([])


def test_score_uses_only_selection_attacks():
    ags = [Trial(f"g{i}", "train", {"seed": i}) for i in range(3)]

    def at(agent, name):
        return Trial(f"{agent}-{name}", "attack", {"agent": agent, "attack": name})

    res = {"g0": [(at("g0", "random"), 50.0), (at("g0", "rs"), 30.0), (at("g0", "optimal"), -9.0)],
           "g1": [(at("g1", "random"), 10.0), (at("g1", "rs"), 40.0)],
           "g2": [(at("g2", "mad"), 20.0)]}
    sc = {s.agent: s for s in score_agents(ags, res, ("random", "critic", "mad", "rs"))}
    assert (sc["g0"].robustness, sc["g0"].worst_attack) == (30.0, "rs")  # optimal ignored
    assert (sc["g1"].robustness, sc["g1"].worst_attack) == (10.0, "random")
    assert select_median(list(sc.values())).agent == "g2"  # 10 < 20 < 30


def test_sweep_selects_the_median_and_attacks_only_it(tmp_path):
    spec = parse_spec(toy_spec(seeds={"count": 5}))
    res = run_sweep(spec, tmp_path, InlineBackend(), progress=False)
    lines = [json.loads(x) for x in (tmp_path / "results.jsonl").read_text().splitlines()]
    for setup in res.summary["setups"]:
        # brute force from results.jsonl: worst mean over random/critic/rs per agent
        worst = {}
        for r in lines:
            if r["stage"] == "attack" and r["setup"] == setup["setup"]:
                a = r["params"]["agent"]
                worst[a] = min(worst.get(a, float("inf")), r["result"]["attack"]["mean"])
        ranked = sorted(worst, key=worst.get)
        assert len(ranked) == 5
        assert setup["selected"]["id"] == ranked[2]
        learned_on = {r["params"]["agent"] for r in lines
                      if r["stage"] == "learned" and r["setup"] == setup["setup"]}
        assert learned_on == {ranked[2]}
        best = min(setup["attacks"].values(), key=lambda a: a["mean"])
        assert setup["best_attack"]["mean"] == best["mean"]
        assert setup["attacks"]["rs"]["settings"] == 2  # strongest of the 2 grid points
        assert setup["missing"] == []


def test_summary_holds_the_suite_while_the_learned_attacks_run(tmp_path):
    seen = []

    class Peek(InlineBackend):
        def run(self, payloads):
            for p in payloads:
                stage = json.loads((Path(p["dir"]) / "spec.json").read_text())["stage"]
                if stage == "learned" and not seen:
                    seen.append(json.loads((tmp_path / "summary.json").read_text()))
                yield from super().run([p])

    spec = parse_spec(toy_spec())
    res = run_sweep(spec, tmp_path, Peek(), progress=False)
    assert res.complete and len(seen) == 1
    during = seen[0]
    for mid, end in zip(during["setups"], res.summary["setups"], strict=True):
        assert mid["selected"] == end["selected"] and mid["natural"] == end["natural"]
        assert "optimal" not in mid["attacks"] and "optimal" in end["attacks"]
        assert mid["attacks"] == {k: v for k, v in end["attacks"].items() if k != "optimal"}
        assert any("optimal" in m for m in mid["missing"]) and end["missing"] == []
        # the suite is complete: only learned trials are missing, and they are named so
        assert not any("attack trial" in m for m in mid["missing"])
        assert any("learned trial(s) not finished" in m for m in mid["missing"])
    assert during["trials"]["done"] == res.summary["trials"]["done"] - 4  # 2 learned x 2 setups


def test_only_runs_one_setup_to_the_end_and_the_rest_later(tmp_path, capsys):
    spec = parse_spec(toy_spec())
    part = run_sweep(spec, tmp_path, InlineBackend(), progress=False, only=["ppo"])
    # the ppo setup alone, every stage: 3 agents, 12 suite trials, 2 learned points
    assert (part.total, part.done, part.executed, part.failed) == (17, 17, 17, ())
    by_setup = {s["setup"]: s for s in part.summary["setups"]}
    assert by_setup["Hopper-v5/ppo"]["missing"] == [] and by_setup["Hopper-v5/ppo"]["selected"]
    other = by_setup["Hopper-v5/atla-ppo-lstm"]
    assert other["agents"] == [] and len(other["missing"]) == 3  # covered, not run
    assert part.summary["trials"]["total"] == 34 and part.summary["trials"]["done"] == 17
    assert all(r["setup"] == "Hopper-v5/ppo" for r in
               (json.loads(x) for x in (tmp_path / "results.jsonl").read_text().splitlines()))
    rest = run_sweep(spec, tmp_path, InlineBackend(), progress=False)
    assert (rest.total, rest.done, rest.executed) == (34, 34, 17)
    whole = run_sweep(spec, tmp_path / "whole", InlineBackend(), progress=False)
    assert sweep_toy.untimed(rest.summary) == sweep_toy.untimed(whole.summary)
    # a later partial run reads the other setups' finished trials into the summary
    again = run_sweep(spec, tmp_path, InlineBackend(), progress=False, only=["Hopper-v5/ppo"])
    assert again.executed == 0 and again.summary == rest.summary
    with pytest.raises(SpecError, match="did you mean ppo"):
        run_sweep(spec, tmp_path, InlineBackend(), progress=False, only=["ppp"])
    good = tmp_path / "good.yaml"
    good.write_text(yaml.safe_dump(toy_spec()))
    assert main([str(good), "--out", str(tmp_path / "o"), "--only", "atla-ppo-lstm",
                 "--dry-run"]) == 0
    assert "train: 3 trials, 0 finished, 3 to run" in capsys.readouterr().out
    assert main([str(good), "--out", str(tmp_path / "o"), "--only", "Ant-v5"]) == 2
    assert "matches no setup" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_grid_inside_one_trial_keeps_the_strongest_point(tmp_path):
    d = toy_spec()
    d["attacks"]["suite"] = [{"name": "rs", "grid": {"reg": [0.1, 1]}},
                             {"name": "rs", "grid": {"reg": [0.1, 1]}, "split": False}]
    d["selection"] = {"by": ["rs"]}
    spec = parse_spec(d)
    res = run_sweep(spec, tmp_path, InlineBackend(), progress=False)
    # 6 agents x (2 split points + 1 whole-grid trial) + the learned attack (2 points x 2 setups)
    assert res.complete and res.total == 6 + 6 * 3 + 4
    lines = [json.loads(x) for x in (tmp_path / "results.jsonl").read_text().splitlines()]
    for ag in {r["params"]["agent"] for r in lines if r["stage"] == "attack"}:
        split = [r["result"]["attack"]["mean"] for r in lines if r["stage"] == "attack" and
                 r["params"]["agent"] == ag and "grid_in_trial" not in r["params"]["params"]]
        whole = [r["result"]["attack"]["mean"] for r in lines if r["stage"] == "attack" and
                 r["params"]["agent"] == ag and "grid_in_trial" in r["params"]["params"]]
        assert len(split) == 2 and len(whole) == 1 and whole[0] == min(split)


# -- spec validation -------------------------------------------------------------------------


@pytest.mark.parametrize("mutate, match", [
    (lambda d: d.update(trian={}), r"unknown key 'trian'.*did you mean train"),
    (lambda d: d["train"].update(envz=["x"]), r"train: unknown key 'envz'.*did you mean envs"),
    (lambda d: d["train"].update(methods=["ppo", "atla-pp"]), r"unknown method 'atla-pp'"),
    (lambda d: d["train"].update(envs=["Hoper-v5"]), r"unknown Gymnasium environment 'Hoper-v5'"),
    (lambda d: d["train"].update(seeds=[0, 0]), r"seed twice"),
    (lambda d: d["train"].update(seeds={"ppo": [0], "sa-ppo": [1]}),
     r"train.seeds.sa-ppo: not one of train.methods"),
    (lambda d: d["train"].update(methods=["ppo", "ppo-lstm"], seeds={"ppo": [0, 1]}),
     r"no seeds for \['ppo-lstm'\]"),
    (lambda d: d["train"].update(seeds={"ppo": [2, 2]}), r"train.seeds.ppo lists a seed twice"),
    (lambda d: d["train"].update(steps=0), r"train.steps must be a positive integer"),
    (lambda d: d["attacks"].update(suite=["randm"]), r"unknown attack 'randm'.*random"),
    (lambda d: d["attacks"].update(eps=-1), r"attacks.eps must be a non-negative"),
    (lambda d: d["train"].update(overrides={"seed": 3}), r"set 'seed' through"),
    (lambda d: d["train"].update(grid={"kappa": 0.1}), r"train.grid.kappa must be a non-empty"),
    (lambda d: d.update(kind="gpu"), r"kind must be one of"),
    (lambda d: d.update(selection={"by": ["snooping"]}), r"none of selection.by"),
    (lambda d: d["train"].update(overrides={"policy_lr": "3e-4"}),
     r"train.overrides.policy_lr: '3e-4' is a string; write the number without quotes"),
])
def test_spec_errors_name_the_key(mutate, match):
    d = toy_spec()
    d["kind"] = "deep"
    d["train"]["envs"] = ["Pendulum-v1"]
    d["train"]["methods"] = ["ppo"]
    mutate(d)
    with pytest.raises(SpecError, match=match):
        parse_spec(d, source="s.yaml")


def test_unknown_override_field_is_caught_at_the_door():
    d = toy_spec()
    d.update(kind="deep")
    d["train"].update(envs=["Pendulum-v1"], methods=["ppo"], overrides={"polcy_lr": 1e-3})
    with pytest.raises(SpecError, match=r"unknown training config field 'polcy_lr'.*policy_lr"):
        parse_spec(d)


def test_cli_bad_yaml_and_missing_file(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("train: [envs: {\n")
    assert main([str(bad)]) == 2
    assert "not valid YAML" in capsys.readouterr().err
    assert main([str(tmp_path / "nope.yaml")]) == 2
    assert "does not exist" in capsys.readouterr().err
    good = tmp_path / "good.yaml"
    good.write_text(yaml.safe_dump(toy_spec()))
    assert main([str(good), "--out", str(tmp_path / "o"), "--resume"]) == 2
    assert "holds no sweep" in capsys.readouterr().err


def test_dry_run_plans_without_running(tmp_path, capsys):
    good = tmp_path / "good.yaml"
    good.write_text(yaml.safe_dump(toy_spec()))
    assert main([str(good), "--out", str(tmp_path / "o"), "--dry-run"]) == 0
    text = capsys.readouterr().out
    assert "train: 6 trials, 0 finished, 6 to run" in text
    assert "attack: 24 trials" in text and "learned: 4 trials (optimal on the median" in text
    assert not (tmp_path / "o").exists()


def test_progress_counts_the_finished_trials_of_each_stage(tmp_path):
    spec = parse_spec(toy_spec())
    assert sweep_progress(spec, tmp_path) == {"train": (6, 0), "attack": (24, 0),
                                              "learned": (4, 0)}
    run_sweep(spec, tmp_path, InlineBackend(), progress=False, only=["ppo"])
    assert sweep_progress(spec, tmp_path, ["ppo"]) == {"train": (3, 3), "attack": (12, 12),
                                                       "learned": (2, 2)}
    assert sweep_progress(spec, tmp_path) == {"train": (6, 3), "attack": (24, 12),
                                              "learned": (4, 2)}
    learned = next(d for d in (tmp_path / "trials").iterdir()
                   if json.loads((d / "spec.json").read_text())["stage"] == "learned")
    (learned / "done.json").unlink()
    assert sweep_progress(spec, tmp_path, ["ppo"])["learned"] == (2, 1)


def test_remaining_trials_are_the_unfinished_ones_of_each_stage(tmp_path):
    from collections import Counter

    from samdp.deep.sweep.progress import remaining_trials

    spec = parse_spec(toy_spec())

    def left(only=None):
        return Counter(t.stage for t in remaining_trials(spec, tmp_path, only))

    assert left() == {"train": 6, "attack": 24, "learned": 4}  # learned: on a stand-in agent
    run_sweep(spec, tmp_path, InlineBackend(), progress=False, only=["ppo"])
    assert left(["ppo"]) == {} and left() == {"train": 3, "attack": 12, "learned": 2}
    learned = next(d for d in (tmp_path / "trials").iterdir()
                   if json.loads((d / "spec.json").read_text())["stage"] == "learned")
    (learned / "done.json").unlink()
    (gone,) = remaining_trials(spec, tmp_path, ["ppo"])
    assert gone.stage == "learned"
    assert gone.params["attack"] == json.loads((learned / "spec.json").read_text())["params"][
        "attack"]


def test_remaining_learned_trials_with_learned_on_all_are_each_agents_own(tmp_path):
    """learned_on: all attacks every agent, so what is left are the learned trials of each
    agent that has not finished them: those finished on one seed do not count for another."""
    from samdp.deep.sweep.plan import attack_trials
    from samdp.deep.sweep.progress import remaining_trials

    raw = toy_spec(seeds={"count": 3}, methods=["ppo"])
    raw["selection"] = {"learned_on": "all"}
    spec = parse_spec(raw)
    run_sweep(spec, tmp_path, InlineBackend(), progress=False)
    agents = train_trials(spec)
    planned = {a.id: agent.id for agent in agents
               for a in attack_trials(spec, agent, spec.learned, "learned")}
    assert len(planned) == 3 * 2 and remaining_trials(spec, tmp_path) == []
    undone = sorted(planned)[:3]
    for tid in undone:
        (tmp_path / "trials" / tid / "done.json").unlink()
    assert sorted(t.id for t in remaining_trials(spec, tmp_path)) == undone
    assert sweep_progress(spec, tmp_path)["learned"] == (6, 3)


def test_memory_attacks_are_not_repeated_on_agents_without_memory(tmp_path, capsys):
    """optimal-memory / paad-memory beside optimal / paad: planned on an LSTM agent only (on an
    MLP agent they equal the memoryless attacks), and counted and reported as such."""
    pytest.importorskip("torch")
    from samdp.deep.sweep.deep_trials import redundant_attack
    from samdp.deep.sweep.plan import attack_trials, skipped_attacks

    d = {"name": "m", "kind": "deep",
         "train": {"envs": ["Hopper-v5"], "methods": ["ppo", "ppo-lstm"], "seeds": [0, 1],
                   "steps": 100},
         "attacks": {"episodes": 2, "suite": ["random"],
                     "learned": [{"name": "optimal", "grid": {"train_seed": [1, 2]}},
                                 "optimal-memory", "paad-memory"]}}
    spec = parse_spec(d)
    mlp, lstm = (next(t for t in train_trials(spec) if t.params["method"] == m)
                 for m in ("ppo", "ppo-lstm"))
    planned = {k: [a.params["attack"] for a in attack_trials(spec, t, spec.learned, "learned")]
               for k, t in (("mlp", mlp), ("lstm", lstm))}
    assert planned == {"mlp": ["optimal", "optimal", "paad-memory"],
                       "lstm": ["optimal", "optimal", "optimal-memory", "paad-memory"]}
    # paad-memory runs on the MLP agent too: its memoryless equivalent (paad) is not in the list
    assert skipped_attacks(spec, mlp, spec.learned) == {
        "optimal-memory": "equals optimal on an agent without memory"}
    assert redundant_attack(mlp.params, "paad-memory", ("paad", "paad-memory"))
    assert redundant_attack(lstm.params, "paad-memory", ("paad", "paad-memory")) is None
    assert redundant_attack(mlp.params, "optimal", ("optimal", "optimal-memory")) is None
    spec_file = tmp_path / "m.yaml"
    spec_file.write_text(yaml.safe_dump(d))
    assert main([str(spec_file), "--out", str(tmp_path / "o"), "--dry-run"]) == 0
    assert "learned: 7 trials" in capsys.readouterr().out  # (2 + 1) on ppo, 4 on ppo-lstm


def test_example_specs_parse():
    files = sorted([*(REPO / "bench" / "sweeps").glob("*.yaml"),
                    *(REPO / "tests" / "deep" / "specs").glob("*.yaml")])
    released = REPO.parent / "shared" / "released-agents"
    for p in files:
        # the spec with every base it extends merged in (as load_spec reads it)
        if "released-agents" in json.dumps(_load_mapping(p, ())) and not released.is_dir():
            continue  # lists the authors' released files, which are not beside this checkout
        assert train_trials(load_spec(p)), p
    assert len(files) >= 3  # tiny, toy, toy_kappa at least


def test_the_paad_first_spec_plans_a_part_of_the_released_agents_sweep():
    """published_agents_paad_first.yaml runs some of published_agents.yaml's learned trials first,
    in the same folder: its trials must be trials of the full sweep (same ids), or the full
    sweep would not reuse them."""
    if not (REPO.parent / "shared" / "released-agents").is_dir():
        pytest.skip("the authors' released agents are not beside this checkout")
    from samdp.deep.sweep.plan import learned_trials

    sweeps = REPO / "bench" / "sweeps"
    full, first = (load_spec(sweeps / f"{n}.yaml")
                   for n in ("published_agents", "published_agents_paad_first"))
    assert first.name == full.name and [t.id for t in train_trials(first)] == [
        t.id for t in train_trials(full)]
    in_full, in_first = ({t.id for a in train_trials(s) for t in learned_trials(s, a, None, True)}
                         for s in (full, first))
    assert in_first and in_first < in_full


def test_environment_specs_share_the_protocol_of_their_base():
    """Every MuJoCo environment's spec is mujoco_v5.yaml's protocol (methods, seeds, suite,
    learned attacks with their more_seeds rule, selection) on its own environment."""
    base = load_spec(REPO / "bench" / "sweeps" / "mujoco_v5.yaml")
    for name in ("hopper_v5", "walker2d_v5", "halfcheetah_v5", "ant_v5"):
        spec = load_spec(REPO / "bench" / "sweeps" / f"{name}.yaml")
        (env,) = spec.train.envs
        assert env in base.train.envs and spec.eps_for(env) == base.eps_for(env)
        assert (spec.suite, spec.learned, spec.select_by) == (base.suite, base.learned,
                                                              base.select_by)
        assert spec.train.methods == base.train.methods
        assert spec.train.seeds == base.train.seeds
        assert all(a.more_seeds is not None for a in spec.learned)


def test_a_spec_extends_its_base(tmp_path):
    base = toy_spec()
    (tmp_path / "base.yaml").write_text(yaml.safe_dump({**base, "out": "runs/base"}))
    child = {"extends": "base.yaml", "train": {"methods": ["ppo"], "seeds": [4],
                                                "grid": {"kappa": [0.1]}},
             "attacks": {"suite": ["random"]}}
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "child.yaml").write_text(yaml.safe_dump({**child,
                                                                 "extends": "../base.yaml"}))
    spec = load_spec(tmp_path / "sub" / "child.yaml")
    # the same as the merged mapping written out by hand
    by_hand = {**base, "name": "child",
               "train": {**base["train"], "methods": ["ppo"], "seeds": [4],
                         "grid": {"kappa": [0.1]}},
               "attacks": {**base["attacks"], "suite": ["random"]}}
    assert spec == parse_spec(by_hand, source=str(tmp_path / "sub" / "child.yaml"))
    assert spec.name == "child" and spec.out is None  # the base's own name and out stay its own
    assert [t.params["setup"] for t in train_trials(spec)] == ["Hopper-v5/ppo[kappa=0.1]"]
    (tmp_path / "a.yaml").write_text(yaml.safe_dump({"extends": "b.yaml"}))
    (tmp_path / "b.yaml").write_text(yaml.safe_dump({"extends": "a.yaml"}))
    with pytest.raises(SpecError, match="cycle"):
        load_spec(tmp_path / "a.yaml")
    (tmp_path / "c.yaml").write_text(yaml.safe_dump({"extends": "nope.yaml"}))
    with pytest.raises(SpecError, match="nope.yaml does not exist.*extended by"):
        load_spec(tmp_path / "c.yaml")


def test_a_spec_extends_a_list_of_bases_in_order(tmp_path):
    base = toy_spec()
    (tmp_path / "base.yaml").write_text(yaml.safe_dump(base))
    (tmp_path / "attacks.yaml").write_text(yaml.safe_dump(
        {"name": "fragment", "attacks": {"suite": ["random"], "episodes": 3}}))
    (tmp_path / "child.yaml").write_text(yaml.safe_dump(
        {"extends": ["base.yaml", "attacks.yaml"], "attacks": {"episodes": 4}}))
    spec = load_spec(tmp_path / "child.yaml")
    by_hand = {**base, "name": "child",
               "attacks": {**base["attacks"], "suite": ["random"], "episodes": 4}}
    assert spec == parse_spec(by_hand, source=str(tmp_path / "child.yaml"))
    # the later base wins over the earlier one, whatever the order of the keys
    (tmp_path / "swapped.yaml").write_text(yaml.safe_dump({"extends": ["attacks.yaml",
                                                                       "base.yaml"]}))
    assert load_spec(tmp_path / "swapped.yaml").suite == parse_spec(base).suite
    for bad in ([], ["base.yaml", 3], {"a": 1}):
        (tmp_path / "bad.yaml").write_text(yaml.safe_dump({**base, "extends": bad}))
        with pytest.raises(SpecError, match="extends must name a spec file or a list"):
            load_spec(tmp_path / "bad.yaml")
    (tmp_path / "loop.yaml").write_text(yaml.safe_dump({"extends": ["base.yaml", "loop.yaml"]}))
    with pytest.raises(SpecError, match="cycle"):
        load_spec(tmp_path / "loop.yaml")


def test_campaign_lanes_name_existing_specs_and_setups_and_never_share_a_folder(tmp_path, capsys,
                                                                              monkeypatch):
    lanes = load_script("bench/campaign/lanes.py", "campaign_lanes")
    lanes.check_lanes()  # raises on a missing spec, an unmatched setup, a folder used twice
    # the shipped items are published: an empty live folder leaves them nothing to run
    assert lanes.main(["--status", "--live", str(tmp_path)]) == 0
    shipped = capsys.readouterr().out
    assert "published in paper_figs/hopper_v5_seeds" in shipped
    figs = lanes.PAPER_FIGS
    monkeypatch.setattr(lanes, "PAPER_FIGS", tmp_path / "no-figs")  # as if none were published
    assert lanes.main(["--status", "--live", str(tmp_path)]) == 0
    monkeypatch.setattr(lanes, "PAPER_FIGS", figs)
    out = capsys.readouterr().out.splitlines()
    items, totals = out[:-len(lanes.LANES)], out[-len(lanes.LANES):]
    assert len(items) == sum(len(v) for v in lanes.LANES.values())
    assert all(" 0/" in line for line in items)  # nothing finished in an empty folder
    adopting = {it.out for its in lanes.LANES.values() for it in its if it.adopt_results}
    for line in items:  # nothing measured to go by, except for the trials an item adopts
        name = line.split()[1]
        assert line.endswith(" unmeasured") or name in adopting, line
    # an item adopting recorded trials counts no time for them, only for what they lack: the
    # extra adversary seeds its recorded learned attacks call for (more_seeds). The published
    # Walker2d-v5 PPO records hold "optimal" seeds 3 and 4, called for by seeds 1 / 2
    item = lanes.PPO_AGAIN[0]
    recorded = lanes._to_be_adopted(item)
    spec = lanes.item_spec(item.spec)

    def seed(r):
        return r["params"].get("params", {}).get("train_seed", 0)

    none = tmp_path / "none"
    left = lanes.remaining_trials(spec, none, ["ppo"], recorded)
    assert all(t.id not in recorded for t in left)
    assert lanes.hours_left(item, tmp_path) == (0.0, len(left))
    base = {i: r for i, r in recorded.items() if seed(r) <= 2}
    third = {i for i, r in recorded.items() if seed(r) == 3}
    assert third
    assert {t.id for t in lanes.remaining_trials(spec, none, ["ppo"], base)} == third
    assert len(lanes.remaining_trials(spec, none, ["ppo"])) > len(third)  # nothing recorded
    assert not any("training:" in line for line in out)
    assert [t.split(":")[0] for t in totals] == [f"lane {k}" for k in lanes.LANES]
    assert all("about 0.0 h of work left (+ " in t for t in totals)
    # an unfinished training trial that has logged: its steps; a finished one: nothing
    run = tmp_path / "x" / "trials" / "t1" / "run"
    run.mkdir(parents=True)
    (run / "config.json").write_text(json.dumps({"env_id": "Ant-v5", "method": "sa-ppo",
                                                 "seed": 0, "total_steps": 3_000_000}))
    (run / "log.csv").write_text("iteration,steps,time_s\n1,2048,1.0\n600,1228800,900.0\n")
    from samdp.deep.sweep.trials import trial_lock, trial_running

    assert not trial_running(run.parent)
    assert lanes.training_progress(tmp_path / "x") == (  # no process holds its lock
        "  (stopped: Ant-v5/sa-ppo seed 0 at 1.2M / 3M steps, about 22 min left)")
    with trial_lock(run.parent):
        assert trial_running(run.parent)
        assert lanes.training_progress(tmp_path / "x") == (
            "  (training: Ant-v5/sa-ppo seed 0 at 1.2M / 3M steps, about 22 min left)")
    assert not trial_running(run.parent)  # released with its holder
    (run.parent / "done.json").write_text("{}")
    assert lanes.training_progress(tmp_path / "x") == ""
    # the work left: a finished peer's minutes for each unfinished trial of its kind, a
    # training under way at its own pace
    item = lanes.Item("walker2d_v5", ("wocar-ppo",), "w")
    assert lanes.hours_left(item, tmp_path) == (0.0, 3 + 15 + 4)
    peer = tmp_path / "other" / "trials" / "p"
    (peer / "run").mkdir(parents=True)
    (peer / "done.json").write_text(json.dumps({"params": {
        "type": "train", "env": "Walker2d-v5", "method": "wocar-ppo", "steps": 2_000_000,
        "setup": "Walker2d-v5/wocar-ppo"}, "elapsed_s": 60.0}))
    (peer / "run" / "log.csv").write_text("iteration,steps,time_s\n1,2048,3000.0\n")
    # per million steps of its budget: 50 min for 2M steps
    assert lanes.measured_minutes(tmp_path)[("train", "Walker2d-v5", "wocar-ppo", "")] == [25.0]
    hours, unknown = lanes.hours_left(item, tmp_path)
    assert unknown == 15 + 4 and hours == pytest.approx(3 * 50 / 60)  # the item's 2M-step agents
    first = next(t for t in lanes.remaining_trials(lanes.item_spec("walker2d_v5"),
                                                   tmp_path / "w", ["wocar-ppo"]))
    run_dir = tmp_path / "w" / "trials" / first.id / "run"
    run_dir.mkdir(parents=True)
    (run_dir / "log.csv").write_text("iteration,steps,time_s\n1,500000,600.0\n")  # 1/4 in 10 min
    hours, _ = lanes.hours_left(item, tmp_path)
    assert hours == pytest.approx((2 * 50 + 30) / 60)
    # no peer on the item's environment: the same method on another one before other methods
    assert lanes.measured_minutes(tmp_path)[("train", "wocar-ppo", "")] == [25.0]
    ant = lanes.Item("ant_v5", ("wocar-ppo",), "a")  # 3M-step trainings
    assert lanes.hours_left(ant, tmp_path) == (pytest.approx(3 * 75 / 60), 15 + 4)
    lanes.LANES["c"] = [lanes.LANES["a"][0]]  # this module copy only
    with pytest.raises(ValueError, match="several items"):
        lanes.check_lanes()


def test_every_adopting_lane_item_finds_its_training_runs():
    """An unpublished item that adopts published results finds every agent's training run in
    bench/campaign/ (else the lane would train those agents again)."""
    lanes = load_script("bench/campaign/lanes.py", "campaign_lanes_runs")
    for item in (it for its in lanes.LANES.values() for it in its):
        if not item.adopt_results or lanes.is_published(item):
            continue
        assert item.runs, item.out
        for t in lanes._item_trains(item):
            run = lanes.run_dir(item, t.params["seed"], t.params["method"])
            assert (run / "agent.pt").is_file() and (run / "config.json").is_file(), (item.out,
                                                                                     run)


def test_campaign_publish_copies_only_complete_items_and_renders_their_tables(tmp_path,
                                                                            monkeypatch, capsys):
    from samdp.deep.sweep.backends import InlineBackend

    lanes = load_script("bench/campaign/lanes.py", "campaign_lanes_publish")
    monkeypatch.setattr(lanes, "SPECS", REPO / "tests" / "deep" / "specs")
    live, figs, campaign = tmp_path / "live", tmp_path / "figs", tmp_path / "campaign"
    monkeypatch.setattr(lanes, "LANES", {"t": [
        lanes.Item("toy", ("Hopper-v5/ppo",), "done", "done-ppo", runs="ppo-s{seed}"),
        lanes.Item("toy", ("Hopper-v5/sa-ppo",), "untouched")]})
    lanes.check_lanes()
    res = run_sweep(lanes.item_spec("toy"), live / "done", InlineBackend(), progress=False,
                    only=["Hopper-v5/ppo"])
    assert res.complete
    trains = lanes._item_trains(lanes.LANES["t"][0])
    for t in trains[1:]:  # the toy trials have no training run: give all but the first one
        run = live / "done" / "trials" / t.id / "run"
        (run / "tb").mkdir(parents=True)
        for name in ("agent.pt", "log.csv", "checkpoint.pt"):
            (run / name).write_text(f"{name} of seed {t.params['seed']}")
    lines = lanes.publish(live, figs, campaign)
    assert lines[0] == f"done: published to {figs / 'done-ppo'}"
    first = trains[0].params["seed"]
    assert lines[1] == (f"done: no training run to keep for Hopper-v5/ppo seed {first} "
                        f"({live / 'done' / 'trials' / trains[0].id / 'run'})")
    kept = sorted(p.relative_to(campaign).as_posix() for p in campaign.rglob("*"))
    assert kept == sorted(x for t in trains[1:] for x in (
        f"ppo-s{t.params['seed']}", f"ppo-s{t.params['seed']}/agent.pt",
        f"ppo-s{t.params['seed']}/log.csv"))  # no checkpoint, no folders
    assert lines[2].startswith("untouched: not published (trials left: train 5")
    assert not (figs / "untouched").exists()
    for f in lanes.PUBLISHED_FILES:
        assert (figs / "done-ppo" / f).read_bytes() == (live / "done" / f).read_bytes()
    assert not (figs / "done-ppo" / "trials").exists()
    table1 = (figs / "done-ppo" / "table1.md").read_text()
    assert "PPO (vanilla)" in table1
    # the item's own setups only: the spec's other methods (run by other items) are not "missing"
    assert lanes.item_methods(lanes.LANES["t"][0]) == ["ppo"]
    assert "SA-PPO" not in table1 and "sa-ppo" not in table1
    assert "PUBLISHED" not in (figs / "done-ppo" / "table2.md").read_text()
    assert lines[-1] == f"drew {figs / 'worst_case.png'}"
    assert "Hopper-v5" in json.loads((figs / "worst_case.json").read_text())
    other = campaign / f"ppo-s{trains[1].params['seed']}" / "log.csv"
    other.write_text("another run")
    again = lanes.publish(live, figs, campaign)
    assert again[0].startswith("done: up to date") and len(again) == 4  # nothing drawn again
    assert again[2] == f"done: {other.parent} holds another run; left as it is"
    assert other.read_text() == "another run"
    untouched = lanes.LANES["t"][1]
    lanes.LANES["t"][1] = lanes.Item("toy", ("Hopper-v5",), "both", runs="r-s{seed}")
    with pytest.raises(ValueError, match="several methods"):
        lanes.check_lanes()
    lanes.LANES["t"][1] = untouched
    # a summary that does not count every finished trial (a run stopped before writing it) is
    # not published
    summary = json.loads((live / "done" / "summary.json").read_text())
    summary["trials"]["done"] -= 1
    (live / "done" / "summary.json").write_text(json.dumps(summary))
    assert "summary.json counts" in lanes.item_state(lanes.LANES["t"][0], live)
    # once published and its live folder gone, an item is not run again (nor counted as work)
    import shutil

    monkeypatch.setattr(lanes, "PAPER_FIGS", figs)
    item = lanes.LANES["t"][0]
    assert not lanes.is_published(item, live)
    shutil.rmtree(live / "done")
    (live / "done" / "trials" / "x").mkdir(parents=True)  # what git leaves of a removed folder
    assert lanes.is_published(item, live) and not lanes.is_published(lanes.LANES["t"][1], live)
    lanes.run_lane("t", live, dry_run=True)
    out = capsys.readouterr().out
    assert "published in paper_figs/done-ppo, nothing to run: toy --only Hopper-v5/ppo" in out
    assert "toy --only Hopper-v5/sa-ppo" in out
    lanes.LANES["t"].append(lanes.Item("toy", ("Walker2d-v5/ppo",), "other", "done-ppo"))
    with pytest.raises(ValueError, match="paper_figs folders in several items"):
        lanes.check_lanes()


def test_summary_rebuilt_from_the_results_alone_equals_the_sweeps(tmp_path, capsys):
    import shutil

    spec = parse_spec(toy_spec())
    res = run_sweep(spec, tmp_path, InlineBackend(), progress=False)
    selection = json.loads((tmp_path / "selection.json").read_text())
    shutil.rmtree(tmp_path / "trials")  # what a shipped sweep folder keeps
    assert summary_from_results(spec, tmp_path) == res.summary
    (tmp_path / "spec.yaml").write_text(yaml.safe_dump(toy_spec()))
    (tmp_path / "summary.json").write_text(json.dumps({"setups": []}))
    (tmp_path / "selection.json").unlink()
    assert main([str(tmp_path / "spec.yaml"), "--out", str(tmp_path), "--summarize"]) == 0
    got = json.loads((tmp_path / "summary.json").read_text())
    assert got == {**res.summary, "code_versions": []}  # the code digests are not in the results
    assert json.loads((tmp_path / "selection.json").read_text()) == selection
    assert "optimal" in capsys.readouterr().out
    other = parse_spec(toy_spec(seeds=[7]))
    with pytest.raises(SpecError, match="not trials of sweep"):
        summary_from_results(other, tmp_path)
    with (tmp_path / "results.jsonl").open("a") as f:
        f.write('{"id": "torn", "params": {}\n')  # a line cut short
    n = len((tmp_path / "results.jsonl").read_text().splitlines())
    with pytest.raises(ValueError, match=rf"results.jsonl:{n}: not a trial result"):
        read_results(tmp_path)


def test_summary_of_a_live_folder_reads_the_trials_its_results_lack(tmp_path):
    """A sweep rewrites results.jsonl whole only when it ends: an interrupted one, or trials
    copied into its folder, leave it short. The summary rebuilt then also reads the finished
    trials' done.json, and equals the sweep's own; a damaged record is skipped, not moved."""
    spec = parse_spec(toy_spec())
    res = run_sweep(spec, tmp_path, InlineBackend(), progress=False)
    lines = (tmp_path / "results.jsonl").read_text().splitlines(keepends=True)
    (tmp_path / "results.jsonl").write_text("".join(lines[: len(lines) // 3]))
    assert summary_from_results(spec, tmp_path) == res.summary
    extra = tmp_path / "trials" / "not-a-trial"
    extra.mkdir()
    (extra / "done.json").write_text("{cut short")
    assert summary_from_results(spec, tmp_path) == res.summary
    assert (extra / "done.json").exists()


def test_ray_backend_without_ray_says_which_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    with pytest.raises(ImportError, match=r"samdp\[ray\]"):
        make_backend("ray", 2)
    with pytest.raises(ValueError, match="unknown backend"):
        make_backend("slurm", 2)


def test_lock_refuses_a_live_driver_and_takes_over_a_dead_one(tmp_path):
    spec = parse_spec(toy_spec(seeds=[0]))
    tmp_path.mkdir(exist_ok=True)
    (tmp_path / "sweep.lock").write_text(f"{os.getppid()}\n")  # a live process, not us
    with pytest.raises(RuntimeError, match="another sweep"):
        run_sweep(spec, tmp_path, InlineBackend(), progress=False)
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (tmp_path / "sweep.lock").write_text(f"{dead.pid}\n")  # a killed driver's lock
    assert run_sweep(spec, tmp_path, InlineBackend(), progress=False).complete
    assert not (tmp_path / "sweep.lock").exists()


def test_mixed_code_versions_are_flagged(tmp_path):
    spec = parse_spec(toy_spec(seeds=[0]))
    res = run_sweep(spec, tmp_path, InlineBackend(), progress=False)
    assert len(res.summary["code_versions"]) == 1
    done = next((tmp_path / "trials").glob("*/done.json"))
    rec = json.loads(done.read_text())
    rec["code"] = "000000000000"  # as if run by another version of the library
    done.write_text(json.dumps(rec))
    with pytest.warns(UserWarning, match="2 different versions of the samdp code"):
        again = run_sweep(spec, tmp_path, InlineBackend(), progress=False)
    assert again.executed == 0 and "000000000000" in again.summary["code_versions"]


def test_agents_trained_under_different_configs_are_flagged(tmp_path):
    """A setup whose agents' records hold different resolved configs (a preset changed between
    their trainings) is named: ``mixed_configs`` and a ``missing`` entry; the seed itself, and a
    record without a config, are not a difference."""
    from samdp.deep.sweep.summary import config_differences

    assert config_differences({0: {"seed": 0, "lr": 1}, 1: {"seed": 1, "lr": 1}, 2: None}) == {}
    assert config_differences({0: {"lr": 1, "a": [1]}, 1: {"lr": 2, "a": [1]},
                               2: {"lr": 2, "a": [1]}}) == {"lr": {"1": [0], "2": [1, 2]}}
    spec = parse_spec(toy_spec(seeds=[0, 1, 2]))
    res = run_sweep(spec, tmp_path, InlineBackend(), progress=False)
    assert all("mixed_configs" not in st for st in res.summary["setups"])
    first = train_trials(spec)[0].params["setup"]
    trains = [t for t in train_trials(spec) if t.params["setup"] == first]
    for t, lr in zip(trains, (3e-4, 3e-4, 1e-2), strict=True):
        done = tmp_path / "trials" / t.id / "done.json"
        rec = json.loads(done.read_text())
        rec["result"]["config"] = {"seed": t.params["seed"], "value_lr": lr}
        done.write_text(json.dumps(rec))
    with pytest.warns(UserWarning, match="trained under different configs"):
        again = run_sweep(spec, tmp_path, InlineBackend(), progress=False)
    st = next(s for s in again.summary["setups"] if s["setup"] == first)
    assert all("mixed_configs" not in s for s in again.summary["setups"] if s["setup"] != first)
    assert again.executed == 0
    assert st["mixed_configs"] == {"value_lr": {"0.0003": [trains[0].params["seed"],
                                                          trains[1].params["seed"]],
                                                "0.01": [trains[2].params["seed"]]}}
    assert any(m.startswith("agents trained under different configs (value_lr: 0.0003 for "
                            "seeds") for m in st["missing"])


def test_trial_kinds_are_looked_up_by_name_or_file(tmp_path):
    from samdp.deep.sweep import deep_trials
    from samdp.deep.sweep.kinds import KIND_MODULES, load_kind

    assert load_kind("deep") is deep_trials
    assert load_kind("toy").train.__module__ == load_kind("toy", str(sweep_toy.PATH)).__name__
    assert KIND_MODULES["toy"] == str(sweep_toy.PATH)
    with pytest.raises(ValueError, match=r"unknown sweep kind 'gpu' \(known: deep, toy\)"):
        load_kind("gpu")


def test_package_entry_points_run(tmp_path):
    """``python -m samdp.deep.sweep SPEC`` and ``python -m samdp.deep.sweep.adopt``."""
    outs = []
    for cmd in (["samdp.deep.sweep", str(REPO / "bench" / "sweeps" / "tiny.yaml"), "--dry-run",
                 "--out", str(tmp_path / "o")], ["samdp.deep.sweep.adopt", "--help"]):
        p = subprocess.run([sys.executable, "-m", *cmd], capture_output=True, text=True,
                           timeout=120)
        assert p.returncode == 0, p.stderr[-2000:]
        outs.append(p.stdout)
    assert "train: 2 trials" in outs[0] and "--run METHOD:SEED=RUN_DIR" in outs[1]


def test_code_digest_is_the_code_at_import_not_the_files_now(tmp_path, monkeypatch):
    """A worker records the sources it imported: a file edited (or a checkout pulled) while it
    runs must not change what its done.json says."""
    from samdp.deep.sweep import trials as trials_mod

    (tmp_path / "pkg").mkdir()
    (tmp_path / "pkg" / "a.py").write_text("x = 1\n")
    before = trials_mod.source_digest(tmp_path)
    (tmp_path / "pkg" / "a.py").write_text("x = 2\n")
    assert trials_mod.source_digest(tmp_path) != before  # the digest sees the edit
    recorded = trials_mod.code_digest()

    def no_reading(*a, **k):
        raise AssertionError("code_digest read the files again")

    monkeypatch.setattr(trials_mod, "source_digest", no_reading)
    monkeypatch.setattr(Path, "read_bytes", no_reading)
    assert trials_mod.code_digest() == recorded


def test_learned_on_all_selects_the_median_by_the_full_suite(tmp_path):
    """learned_on: all ranks every agent by its worst case over all attacks, the learned ones
    included, and selects that median once every agent has finished (brute force from
    results.jsonl)."""
    raw = toy_spec(seeds={"count": 5}, methods=["ppo"])
    raw["selection"] = {"by": ["random"], "learned_on": "all"}
    res = run_sweep(parse_spec(raw), tmp_path, InlineBackend(), progress=False)
    lines = [json.loads(x) for x in (tmp_path / "results.jsonl").read_text().splitlines()]
    (setup,) = res.summary["setups"]
    worst, cheap = {}, {}
    for r in lines:
        if r["stage"] in ("attack", "learned"):
            a, m = r["params"]["agent"], r["result"]["attack"]["mean"]
            worst[a] = min(worst.get(a, float("inf")), m)
            if r["params"]["attack"] == "random":
                cheap[a] = m
    seeds = {r["id"]: r["params"]["seed"] for r in lines if r["stage"] == "train"}
    ranked = sorted(worst, key=lambda a: (worst[a], seeds[a], a))
    full = setup["selection"]["full_suite"]
    assert [e["id"] for e in full["ranking"]] == ranked and full["ranked"] == 5
    assert [e["robustness"] for e in full["ranking"]] == [worst[a] for a in ranked]
    assert full["median"]["id"] == ranked[2] == setup["selected"]["id"]
    assert setup["best_attack"]["mean"] == worst[ranked[2]]
    by_cheap = sorted(cheap, key=lambda a: (cheap[a], seeds[a], a))
    assert setup["selection"]["selected"]["id"] == by_cheap[2]  # the selection attacks' median
    assert setup["missing"] == []


def test_a_deep_training_record_holds_its_resolved_config():
    """The record of a training trial names the config it was trained with (the method's preset
    and the trial's overrides): what ``mixed_configs`` compares."""
    from samdp.deep.agents.agent import load_agent
    from samdp.deep.sweep.deep_trials import train_result, trial_config

    params = {"env": "Hopper-v5", "method": "ppo", "steps": 2048, "seed": 4,
              "overrides": {"value_lr": 1e-3}, "eval_episodes": 1, "eval_seed": 0}
    rec = train_result(load_agent("pretrained:hopper-ppo"), params)
    assert rec["config"] == json.loads(json.dumps(trial_config(params).to_dict()))
    assert (rec["config"]["value_lr"], rec["config"]["seed"], rec["config"]["method"]) == (
        1e-3, 4, "ppo")
    outside = train_result(load_agent("pretrained:hopper-ppo"), {**params, "outside": {}})
    assert "config" not in outside  # an agent trained elsewhere: no config of ours
