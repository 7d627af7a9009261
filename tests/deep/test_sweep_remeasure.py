"""Results measured under other package versions: named in the summary, measured again
(samdp.deep.sweep.remeasure)."""

import json
import subprocess
import sys
import warnings
from pathlib import Path

import pytest
import sweep_toy
from test_sweep import toy_spec

from samdp.deep.sweep import deep_trials
from samdp.deep.sweep.backends import InlineBackend
from samdp.deep.sweep.remeasure import main, remeasure_sweep
from samdp.deep.sweep.runner import run_sweep
from samdp.deep.sweep.spec_parse import load_spec, parse_spec
from samdp.deep.sweep.trials import attempts, read_done

REPO = Path(__file__).resolve().parents[2]
QUIET = {"log": lambda *_: None}


def _sweep(spec, out, **kw):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = run_sweep(spec, out, InlineBackend(), progress=False, log=sys.stderr, **kw)
    return res, [str(w.message) for w in caught]


def _done(out):
    return {d.name: read_done(d) for d in (out / "trials").iterdir() if read_done(d)}


def _snapshot(out):
    return {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}


def test_remeasured_sweep_equals_a_sweep_run_under_the_new_versions(tmp_path, monkeypatch):
    spec = parse_spec(toy_spec())
    out = tmp_path / "old"
    monkeypatch.setenv(sweep_toy.SIM_ENV, "1")
    first, _ = _sweep(spec, out)
    assert first.complete and not any(s["mixed_versions"] for s in first.summary["setups"])
    before = _done(out)

    # the sweep goes on under a new simulator: one attack trial is run again there
    monkeypatch.setenv(sweep_toy.SIM_ENV, "2")
    redo = next(i for i, r in before.items() if r["params"].get("attack") == "critic")
    (out / "trials" / redo / "done.json").unlink()
    mixed, msgs = _sweep(spec, out)
    setup = before[redo]["params"]["setup"]
    flagged = {s["setup"]: s["mixed_versions"] for s in mixed.summary["setups"]}
    assert [v["toysim"] for v in flagged[setup]] == ["1", "2"]
    assert not any(v for k, v in flagged.items() if k != setup)
    assert any("remeasure" in m and setup in m for m in msgs)

    # dry run: says what it would do, changes nothing
    snap = _snapshot(out)
    dry = remeasure_sweep(out, dry_run=True, **QUIET)
    assert _snapshot(out) == snap
    trains = {i for i, r in before.items() if r["params"]["type"] == "train"}
    assert {e["id"] for e in dry.remeasured} == trains
    assert {e["id"] for e in dry.set_aside} == set(before) - trains - {redo}
    assert dry.current == 1 and dry.installed == {"toy": {"toysim": "2"}}

    rep = remeasure_sweep(out, **QUIET)
    assert {e["id"] for e in rep.remeasured} == trains
    for e in rep.remeasured:  # the pretend simulator shifts every return by +1
        assert e["now"]["mean"] == pytest.approx(e["was"]["mean"] + 1.0)
        res = read_done(out / "trials" / e["id"])["result"]
        assert res["versions"]["toysim"] == "2"
        assert res["superseded"][0]["natural"] == before[e["id"]]["result"]["natural"]
        assert res["trained_under"] == [before[e["id"]]["result"]["versions"]]
        assert res["agent_digest"] == before[e["id"]]["result"]["agent_digest"]  # not retrained
    for e in rep.set_aside:  # nothing lost: the old record and outputs beside the trial
        d = out / "trials" / e["id"]
        assert not (d / "done.json").exists()
        assert json.loads((Path(e["into"]) / "done.json").read_text()) == before[e["id"]]
    assert remeasure_sweep(out, dry_run=True, **QUIET).current == len(trains) + 1

    again, msgs = _sweep(spec, out)
    assert again.complete and again.executed == len(rep.set_aside)
    assert not any("remeasure" in m for m in msgs)
    for e in rep.set_aside:  # the set-aside copy survives the attempt that replaced it
        assert (Path(e["into"]) / "done.json").exists()
    fresh, _ = _sweep(spec, tmp_path / "fresh")
    assert sweep_toy.untimed(again.summary["setups"]) == sweep_toy.untimed(fresh.summary["setups"])


def test_an_attack_without_versions_counts_as_its_agents(tmp_path, monkeypatch):
    spec = parse_spec(toy_spec(seeds=[0]))
    out = tmp_path / "s"
    monkeypatch.setenv(sweep_toy.SIM_ENV, "1")
    _sweep(spec, out)
    recs = _done(out)
    old = next(i for i, r in recs.items() if r["params"]["type"] == "attack")
    rec = recs[old]
    del rec["result"]["versions"]  # as written before attack results recorded versions
    (out / "trials" / old / "done.json").write_text(json.dumps(rec))
    assert remeasure_sweep(out, dry_run=True, **QUIET).current == len(recs)
    monkeypatch.setenv(sweep_toy.SIM_ENV, "3")
    assert old in {e["id"] for e in remeasure_sweep(out, dry_run=True, **QUIET).set_aside}


def test_refused_while_a_sweep_holds_the_directory(tmp_path, monkeypatch):
    spec = parse_spec(toy_spec(seeds=[0]))
    _sweep(spec, tmp_path)
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        (tmp_path / "sweep.lock").write_text(f"{holder.pid}\n")
        with pytest.raises(RuntimeError, match="another sweep"):
            remeasure_sweep(tmp_path, **QUIET)
    finally:
        holder.kill()
        holder.wait()
    assert main([str(tmp_path / "nope")]) == 1


def test_deep_trials_record_versions_and_are_measured_again_identically(tmp_path):
    spec = load_spec(REPO / "bench" / "sweeps" / "tiny.yaml")
    out = tmp_path / "tiny"
    res, _ = _sweep(spec, out)
    assert res.complete
    installed = deep_trials.versions()
    recs = _done(out)
    for tid, r in recs.items():
        assert r["result"]["versions"] == installed
        assert [a["versions"] for a in attempts(out / "trials" / tid)
                if a["event"] == "start"] == [installed]
    train_id = next(i for i, r in recs.items() if r["params"]["type"] == "train")
    old = recs[train_id]
    faked = {**old, "result": {**old["result"],
                               "versions": {**installed, "mujoco": "0.0"}}}
    (out / "trials" / train_id / "done.json").write_text(json.dumps(faked))
    rep = remeasure_sweep(out, **QUIET)
    assert [e["id"] for e in rep.remeasured] == [train_id] and rep.set_aside == []
    new = read_done(out / "trials" / train_id)["result"]
    assert new["natural"] == old["result"]["natural"]  # the same measurement, on this machine
    assert new["versions"] == installed
    assert new["superseded"][0]["versions"]["mujoco"] == "0.0"
    assert new["trained_under"] == [installed]  # from the attempt log, not the faked result
