"""Adopting a sweep's recorded trials (its ``results.jsonl`` without its trial folders): on agents
the new sweep directory has already, or with the recorded agents' runs. The sweep then runs only
what the records lack."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import yaml
from test_sweep_more_seeds import seeded_spec

from samdp.deep.sweep.adopt import adopt_results
from samdp.deep.sweep.adopt_command import main
from samdp.deep.sweep.backends import InlineBackend
from samdp.deep.sweep.records import read_results
from samdp.deep.sweep.runner import run_sweep
from samdp.deep.sweep.spec_parse import load_spec, parse_spec

TINY = Path(__file__).resolve().parents[2] / "bench" / "sweeps" / "tiny.yaml"

NO_EXTRAS, ALL_EXTRAS = 100.0, 1e-9  # more_seeds gaps: never / always apart


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> Path:
    """A finished toy sweep whose learned attacks ran only their two base seeds; its trial
    folders stay (the training ones are copied), the attack ones are not used."""
    out = tmp_path_factory.mktemp("recorded")
    assert run_sweep(parse_spec(seeded_spec(NO_EXTRAS)), out, InlineBackend(),
                     progress=False).complete
    return out


def with_agents(recorded: Path, dest: Path, seeds: tuple[int, ...] = (0, 1, 2)) -> list[str]:
    """Copy the recorded sweep's training trials of ``seeds`` into ``dest``; their ids."""
    ids = []
    for rid, rec in read_results(recorded).items():
        if rec["params"]["type"] == "train" and rec["params"]["seed"] in seeds:
            shutil.copytree(recorded / "trials" / rid, dest / "trials" / rid)
            ids.append(rid)
    return ids


def untimed(x):
    """``x`` without its wall-clock fields (``*elapsed_s``, ``*time_s``)."""
    if isinstance(x, dict):
        return {k: untimed(v) for k, v in x.items()
                if not k.endswith(("elapsed_s", "time_s"))}
    return [untimed(v) for v in x] if isinstance(x, list) else x


def with_agents_ids(recorded: Path) -> list[str]:
    return [rid for rid, r in read_results(recorded).items() if r["params"]["type"] == "train"]


def test_adopted_results_leave_only_the_extra_seeds_and_equal_a_full_run(recorded, tmp_path):
    spec = parse_spec(seeded_spec(ALL_EXTRAS))
    out = tmp_path / "adopting"
    with_agents(recorded, out)
    recs = read_results(recorded)
    attacks = {rid for rid, r in recs.items() if r["params"]["type"] == "attack"}
    adopted = adopt_results(spec, out, recorded, log=lambda _: None)
    assert adopted == {a: a for a in attacks | set(with_agents_ids(recorded))}
    for a in attacks:
        done = json.loads((out / "trials" / a / "done.json").read_text())
        assert done["result"] == recs[a]["result"]
        assert done["adopted_from"]["id"] == a
    with pytest.warns(UserWarning, match="None"):  # results.jsonl does not name the code
        res = run_sweep(spec, out, InlineBackend(), progress=False)
    assert res.complete
    after = read_results(out)
    ran = set(after) - set(recs)
    assert ran and all(after[t]["params"]["params"]["train_seed"] > 2 for t in ran)
    assert res.executed == len(ran)  # nothing recorded ran again
    full = tmp_path / "full"
    run_sweep(spec, full, InlineBackend(), progress=False)
    assert {k: v["result"] for k, v in read_results(full).items()} == \
        {k: v["result"] for k, v in after.items()}
    assert untimed(json.loads((full / "summary.json").read_text())["setups"]) == \
        untimed(json.loads((out / "summary.json").read_text())["setups"])


def test_results_measured_on_another_agent_are_refused(recorded, tmp_path):
    out = tmp_path / "o"
    ids = with_agents(recorded, out)
    p = out / "trials" / ids[0] / "done.json"
    done = json.loads(p.read_text())
    done["result"]["natural"]["mean"] += 1.0
    p.write_text(json.dumps(done))
    with pytest.raises(ValueError, match="another agent or evaluation.*natural"):
        adopt_results(parse_spec(seeded_spec(NO_EXTRAS)), out, recorded, log=lambda _: None)
    assert sorted(d.name for d in (out / "trials").iterdir()) == sorted(ids)


def test_attacks_on_agents_not_there_are_reported_and_dry_run_writes_nothing(recorded, tmp_path,
                                                                           capsys):
    spec = parse_spec(seeded_spec(NO_EXTRAS))
    out = tmp_path / "o"
    agents = set(with_agents(recorded, out, seeds=(1,)))  # one agent of each method
    lines: list[str] = []
    would = adopt_results(spec, out, recorded, dry_run=True, log=lines.append)
    recs = read_results(recorded)
    on_agent = {rid for rid, r in recs.items() if r["params"].get("agent") in agents}
    assert set(would) == on_agent | agents and on_agent
    assert not any((out / "trials" / rid).exists() for rid in on_agent)
    n_other_agents = sum(1 for r in recs.values() if r["params"]["type"] == "train") - 2
    assert sum("not adopted" in x and "nor given as a run" in x for x in lines) == n_other_agents
    assert sum(x.startswith("would adopt") for x in lines) == len(on_agent)
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(seeded_spec(NO_EXTRAS)))
    args = [str(tmp_path / "s.yaml"), "--out", str(out)]
    assert main([*args, "--from-results", str(recorded)]) == 0
    assert f"{len(on_agent) + len(agents)} trial(s)" in capsys.readouterr().out
    assert all((out / "trials" / rid / "done.json").exists() for rid in on_agent)
    assert main([*args, "--from-results", str(tmp_path / "nothing")]) == 1
    assert "results.jsonl" in capsys.readouterr().err


def test_recorded_agents_given_as_runs_are_adopted_with_their_records(tmp_path, capsys):
    """Real tiny trainings: the recorded training trials adopted from their runs (records kept,
    agent files copied), their attacks with them; the sweep then has nothing left to run."""
    spec = load_spec(TINY)
    recorded = tmp_path / "recorded"
    assert run_sweep(spec, recorded, InlineBackend(), progress=False, log=lambda *_: None).complete
    recs = read_results(recorded)
    trains = {(r["params"]["method"], r["params"]["seed"]): rid for rid, r in recs.items()
              if r["params"]["type"] == "train"}
    runs = {k: recorded / "trials" / rid / "run" for k, rid in trains.items()}
    out = tmp_path / "adopting"
    assert set(adopt_results(spec, out, recorded, runs, log=lambda _: None)) == set(recs)
    for rid in trains.values():
        done = json.loads((out / "trials" / rid / "done.json").read_text())
        assert done["result"] == recs[rid]["result"]
        assert (out / "trials" / rid / "run" / "agent.pt").read_bytes() == \
            (recorded / "trials" / rid / "run" / "agent.pt").read_bytes()
    res = run_sweep(spec, out, InlineBackend(), progress=False, log=lambda *_: None)
    assert res.complete and res.executed == 0
    assert untimed(json.loads((out / "summary.json").read_text())["setups"]) == \
        untimed(json.loads((recorded / "summary.json").read_text())["setups"])
    swapped = {("ppo", 0): runs[("ppo-lstm", 0)], ("ppo-lstm", 0): runs[("ppo", 0)]}
    with pytest.raises(ValueError, match="not trained with the trial's configuration"):
        adopt_results(spec, tmp_path / "swapped", recorded, swapped, log=lambda _: None)
    forged = tmp_path / "forged"  # the records of another agent than the runs hold
    forged.mkdir()
    lines = [json.loads(x) for x in (recorded / "results.jsonl").read_text().splitlines()]
    for x in lines:
        if x["id"] == trains[("ppo", 0)]:
            x["result"]["agent_digest"] = "0" * 16
    (forged / "results.jsonl").write_text("".join(json.dumps(x) + "\n" for x in lines))
    with pytest.raises(ValueError, match="is not the agent"):
        adopt_results(spec, tmp_path / "f", forged, runs, log=lambda _: None)
    assert not (tmp_path / "f" / "trials" / trains[("ppo", 0)] / "done.json").exists()
    args = [str(TINY), "--out", str(tmp_path / "cli"), "--from-results", str(recorded)]
    runs_args = [f"--run={m}:{s}={d}" for (m, s), d in runs.items()]
    assert main([*args, *runs_args]) == 0
    assert f"{len(recs)} trial(s)" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main([str(TINY), "--from-sweep", str(recorded), *runs_args])
