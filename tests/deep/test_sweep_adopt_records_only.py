"""Adopting a sweep's recorded training trials without their agent files (``adopt
--from-results --records-only``): only the median agents kept, the suite records of every seed
still decide the selection, and nothing ever runs on an agent that is not there."""

from __future__ import annotations

import contextlib
import importlib.util
import io
import json
import shutil
from pathlib import Path

import pytest
import yaml
from test_sweep import toy_spec

from samdp.deep.sweep.adopt import adopt_results, adopt_sweep
from samdp.deep.sweep.adopt_command import main
from samdp.deep.sweep.backends import InlineBackend
from samdp.deep.sweep.command import main as sweep_main
from samdp.deep.sweep.records import read_results
from samdp.deep.sweep.remeasure import remeasure_sweep
from samdp.deep.sweep.runner import run_sweep
from samdp.deep.sweep.spec_parse import parse_spec
from samdp.deep.sweep.trials import attempts

ROOT = Path(__file__).resolve().parents[2]


def old_spec() -> dict:
    """The recorded sweep: the same training and suite, learned attacks of an older protocol
    (other parameters: none of its learned records is a trial of the new spec)."""
    d = toy_spec()
    d["attacks"]["learned"] = [{"name": "optimal", "grid": {"policy_lr": [7]}}]
    return d


NEW = toy_spec()  # learned: optimal at policy_lr 1 and 2, on each setup's median agent


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("recorded")
    assert run_sweep(parse_spec(old_spec()), out, InlineBackend(), progress=False).complete
    return out


def selected(out: Path) -> dict[str, dict]:
    """``{setup: selection entry}`` of the sweep in ``out``."""
    return json.loads((out / "selection.json").read_text())


def keep_agents(recorded: Path, dest: Path, ids: set[str]) -> None:
    """Copy the recorded training trials ``ids`` (their agent files with them) into ``dest``."""
    for rid in ids:
        shutil.copytree(recorded / "trials" / rid, dest / "trials" / rid)


def trains_of(recorded: Path) -> dict[str, dict]:
    return {rid: r for rid, r in read_results(recorded).items() if r["params"]["type"] == "train"}


def adopt_keeping_medians(recorded: Path, tmp_path: Path, records_only: bool):
    """Adopt ``recorded`` into ``tmp_path/o`` where only the median agents' files are kept:
    ``(spec, medians, trains, out, log lines, adopted ids)``."""
    spec = parse_spec(NEW)
    medians = {e["selected"]["id"] for e in selected(recorded).values()}
    out = tmp_path / "o"
    keep_agents(recorded, out, medians)
    lines: list[str] = []
    adopted = adopt_results(spec, out, recorded, records_only=records_only, log=lines.append)
    return spec, medians, trains_of(recorded), out, lines, adopted


def test_only_the_median_agents_kept_the_learned_attacks_run_on_them(recorded, tmp_path):
    spec, medians, trains, out, lines, adopted = adopt_keeping_medians(recorded, tmp_path, True)
    recs = read_results(recorded)
    suite = {rid for rid, r in recs.items()
             if r["params"]["type"] == "attack" and r["params"]["attack"] != "optimal"}
    assert set(adopted) == set(trains) | suite  # the old learned records are not trials of NEW
    assert sum("without its agent file" in x for x in lines) == len(trains) - len(medians)
    for rid in set(trains) - medians:
        done = json.loads((out / "trials" / rid / "done.json").read_text())
        res, was = done["result"], trains[rid]["result"]
        assert res["agent"] is None and res["agent_absent"] is True
        assert res["natural"] == was["natural"] and res["agent_digest"] == was["agent_digest"]
        assert done["adopted_from"]["agent"] == "absent" and done["adopted_from"]["id"] == rid
        assert not (out / "trials" / rid / "agent.json").exists()
    for rid in medians:  # kept: finished there, left as they are
        assert "agent_absent" not in json.loads(
            (out / "trials" / rid / "done.json").read_text())["result"]
    assert (out / "sweep.json").exists()  # a sweep folder: --resume continues it
    dry = io.StringIO()
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(NEW))
    with contextlib.redirect_stdout(dry):
        assert sweep_main([str(tmp_path / "s.yaml"), "--out", str(out), "--resume",
                           "--dry-run"]) == 0
    text = dry.getvalue()
    assert "attack: 24 trials, 24 finished, 0 to run" in text
    assert "train: 6 trials, 6 finished, 0 to run" in text
    assert "learned: 4 trials" in text and "its agent there" in text
    with pytest.warns(UserWarning, match="None"):  # results.jsonl does not name the code
        res = run_sweep(spec, out, InlineBackend(), progress=False)
    assert res.complete and res.executed == 4  # 2 learned points x 2 median agents, no more
    ran = set(read_results(out)) - set(adopted)
    assert len(ran) == 4 and {read_results(out)[t]["params"]["agent"] for t in ran} == medians
    assert all(not (out / "trials" / rid / "log.txt").exists() for rid in set(trains) - medians)
    now = selected(out)
    for key, entry in selected(recorded).items():
        assert now[key]["selected"] == entry["selected"]
        assert now[key]["ranking"] == entry["ranking"]
    summary = json.loads((out / "summary.json").read_text())
    assert {st["selected"]["id"] for st in summary["setups"]} == medians
    assert all(len(st["agents"]) == 3 for st in summary["setups"])


def test_a_needed_absent_agent_fails_the_trials_on_it_before_they_start(recorded, tmp_path):
    spec = parse_spec(NEW)
    sel = selected(recorded)
    key = sorted(sel)[0]
    gone = sel[key]["selected"]  # the median agent of this setup is the absent one
    trains = trains_of(recorded)
    out = tmp_path / "o"
    keep_agents(recorded, out, set(trains) - {gone["id"]})
    adopt_results(spec, out, recorded, records_only=True, log=lambda _: None)
    dry = io.StringIO()
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(NEW))
    with contextlib.redirect_stdout(dry):
        assert sweep_main([str(tmp_path / "s.yaml"), "--out", str(out), "--dry-run"]) == 0
    assert f"selected (median) seed {gone['seed']}, its agent absent" in dry.getvalue()
    log = io.StringIO()
    with pytest.warns(UserWarning):
        res = run_sweep(spec, out, InlineBackend(), progress=False, log=log)
    assert not res.complete
    method = trains[gone["id"]]["params"]["method"]
    on_gone = list(res.failed)
    assert len(on_gone) == 2 and res.executed == 2  # the other setup's median ran its two
    for tid in on_gone:
        d = out / "trials" / tid
        assert json.loads((d / "spec.json").read_text())["params"]["agent"] == gone["id"]
        assert not (d / "done.json").exists() and attempts(d) == []  # never started
        assert not (d / "error.json").exists() and not (d / "log.txt").exists()
    text = log.getvalue()
    for tid in on_gone:
        assert f"trial {tid} (learned {key} optimal) not run" in text
    assert f"{gone['id']} ({key} seed {gone['seed']})" in text
    assert f"--run {method}:{gone['seed']}=RUN_DIR" in text
    assert selected(out)[key]["selected"] == gone  # the selection itself is from the records
    # a second run refuses again, and still runs nothing on it
    with pytest.warns(UserWarning):
        again = run_sweep(spec, out, InlineBackend(), progress=False, log=io.StringIO())
    assert again.executed == 0 and sorted(again.failed) == sorted(on_gone)
    # remeasure: the absent agent's records cannot be measured again; nothing is changed
    before = sorted(p.name for p in (out / "trials").iterdir())
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("SAMDP_SWEEP_TEST_SIM", "2")
        with pytest.raises(ValueError, match=f"adopted without their agent files.*"
                           f"{gone['id']}.*--run {method}:{gone['seed']}=RUN_DIR"):
            remeasure_sweep(out, log=lambda _: None)
    assert sorted(p.name for p in (out / "trials").iterdir()) == before
    assert not list((out / "trials").glob("*/superseded-*"))
    # adopting from this sweep folder skips the absent agent, saying why
    lines: list[str] = []
    adopt_sweep(spec, tmp_path / "o2", out, dry_run=True, log=lines.append)
    assert any(gone["id"] in x and "agent file is absent" in x for x in lines)
    # shipping the selected agent refuses before it writes anything
    ship_py = ROOT / "bench" / "campaign" / "ship_agent.py"
    mod_spec = importlib.util.spec_from_file_location("_ship_agent_test", ship_py)
    ship_agent = importlib.util.module_from_spec(mod_spec)
    mod_spec.loader.exec_module(ship_agent)
    with pytest.raises(FileNotFoundError, match="without its agent file"):
        ship_agent.ship(out, key, "never-written-test-agent")
    from samdp.deep.agents.agent import PRETRAINED_DIR

    assert not (PRETRAINED_DIR / "never-written-test-agent").exists()


def test_the_deep_kind_names_an_absent_agent(tmp_path):
    from samdp.deep.sweep.deep_trials import _agent_file

    d = tmp_path / "trials" / "abc"
    d.mkdir(parents=True)
    (d / "done.json").write_text(json.dumps({
        "id": "abc", "status": "ok", "params": {"setup": "Hopper-v5/ppo", "seed": 2,
                                                "method": "ppo"},
        "result": {"agent": None, "agent_absent": True, "agent_digest": "d1"}}))
    with pytest.raises(FileNotFoundError, match=r"abc \(Hopper-v5/ppo seed 2\).*--run ppo:2="):
        _agent_file(d)


def test_without_the_option_agents_not_there_are_refused_as_before(recorded, tmp_path, capsys):
    spec, medians, trains, out, lines, adopted = adopt_keeping_medians(recorded, tmp_path, False)
    assert set(trains) & set(adopted) == medians
    assert sum("nor given as a run" in x for x in lines) == len(trains) - len(medians)
    assert not any((out / "trials" / rid).exists() for rid in set(trains) - medians)
    assert not (out / "sweep.json").exists()
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(NEW))
    with pytest.raises(SystemExit):
        main([str(tmp_path / "s.yaml"), "--out", str(out), "--records-only"])
    assert "--records-only goes with --from-results" in capsys.readouterr().err
    assert main([str(tmp_path / "s.yaml"), "--out", str(out), "--from-results", str(recorded),
                 "--records-only"]) == 0
    assert all(json.loads((out / "trials" / rid / "done.json").read_text())["result"][
        "agent_absent"] for rid in set(trains) - medians)


def test_an_absent_agent_supplied_later_by_its_run(tmp_path):
    """Real tiny trainings: both agents adopted as records only; an attack not recorded fails
    before it starts; the agents supplied by their runs (CLI ``--run`` alone, and beside
    ``--from-results``), checked to be the recorded ones; the attack then runs."""
    spec = parse_spec(yaml.safe_load((ROOT / "bench" / "sweeps" / "tiny.yaml").read_text()))
    recorded = tmp_path / "recorded"
    assert run_sweep(spec, recorded, InlineBackend(), progress=False, log=io.StringIO()).complete
    recs = read_results(recorded)
    trains = {(r["params"]["method"], r["params"]["seed"]): rid for rid, r in recs.items()
              if r["params"]["type"] == "train"}
    runs = {k: recorded / "trials" / rid / "run" for k, rid in trains.items()}
    out = tmp_path / "o"
    assert set(adopt_results(spec, out, recorded, records_only=True, log=lambda _: None)) == \
        set(recs)
    attack = next(rid for rid, r in recs.items()
                  if r["params"].get("agent") == trains[("ppo", 0)])
    (out / "trials" / attack / "done.json").unlink()  # as if it were not recorded
    log = io.StringIO()
    res = run_sweep(spec, out, InlineBackend(), progress=False, log=log)
    assert res.failed == (attack,) and res.executed == 0
    assert "--run ppo:0=RUN_DIR" in log.getvalue()
    assert attempts(out / "trials" / attack) == []
    with pytest.raises(ValueError, match="not trained with the trial's configuration"):
        adopt_results(spec, out, recorded, {("ppo", 0): runs[("ppo-lstm", 0)]},
                      log=lambda _: None)
    spec_file = ROOT / "bench" / "sweeps" / "tiny.yaml"
    assert main([str(spec_file), "--out", str(out), f"--run=ppo:0={runs[('ppo', 0)]}"]) == 0
    adopt_results(spec, out, recorded, {("ppo-lstm", 0): runs[("ppo-lstm", 0)]},
                  log=lambda _: None)
    for key, rid in trains.items():
        done = json.loads((out / "trials" / rid / "done.json").read_text())
        assert done["result"] == recs[rid]["result"]  # the record kept, its agent named again
        assert done["adopted_from"]["run"] == str(runs[key].resolve())
        assert (out / "trials" / rid / "run" / "agent.pt").read_bytes() == \
            (runs[key] / "agent.pt").read_bytes()
    (out / "trials" / attack / "done.json").unlink()  # adopted again by --from-results
    with pytest.warns(UserWarning, match="None"):  # results.jsonl does not name the code
        res = run_sweep(spec, out, InlineBackend(), progress=False, log=io.StringIO())
    assert res.complete and res.executed == 1
    assert read_results(out)[attack]["result"] == recs[attack]["result"]
