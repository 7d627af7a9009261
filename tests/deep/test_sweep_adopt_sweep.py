"""Adopting another sweep directory's finished trials (samdp.deep.sweep.adopt.adopt_sweep)."""

import copy
import json
from pathlib import Path

import pytest
import yaml

from samdp.deep.sweep.adopt import adopt_sweep
from samdp.deep.sweep.adopt_command import main
from samdp.deep.sweep.backends import InlineBackend
from samdp.deep.sweep.plan import train_trials
from samdp.deep.sweep.runner import run_sweep
from samdp.deep.sweep.spec_parse import parse_spec
from samdp.deep.sweep.trials import read_done

REPO = Path(__file__).resolve().parents[2]
BASE = yaml.safe_load((REPO / "bench" / "sweeps" / "tiny.yaml").read_text())
BASE["attacks"]["learned"] = [{"name": "mad", "params": {"steps": 2}}]
BASE["selection"] = {"by": ["random"], "learned_on": "all"}


def _spec(**train_changes):
    d = copy.deepcopy(BASE)
    d["train"].update(train_changes)
    return parse_spec(d, source="test")


def _quiet(*_):
    return None


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A finished sweep of the base spec (2 agents, the suite and a learned attack on each)."""
    out = tmp_path_factory.mktemp("old") / "sweep"
    res = run_sweep(_spec(), out, InlineBackend(), progress=False, log=_quiet)
    assert res.complete and res.executed == 6
    return out, res


def _lines(out):
    return [json.loads(x) for x in (out / "results.jsonl").read_text().splitlines()]


def test_a_setting_made_explicit_keeps_every_finished_trial(finished, tmp_path):
    old, old_res = finished
    # epochs 2 is already the spec's override: as a grid point it renames every trial (new ids,
    # a new setup label) but computes the same agents and attacks
    spec = _spec(grid={"epochs": [2]})
    assert not {t.id for t in train_trials(spec)} & {t.id for t in train_trials(_spec())}
    logged = []
    mapping = adopt_sweep(spec, tmp_path / "new", old, log=logged.append)
    assert len(mapping) == 6 and len(set(mapping.values())) == 6
    res = run_sweep(spec, tmp_path / "new", InlineBackend(), progress=False, log=_quiet)
    assert res.complete and res.executed == 0
    by_stage = {}
    for a, b in zip(sorted(_lines(old), key=lambda x: mapping[x["id"]]),
                    sorted(_lines(tmp_path / "new"), key=lambda x: x["id"]), strict=True):
        assert mapping[a["id"]] == b["id"]
        assert a["result"] == b["result"]  # the very numbers
        assert b["setup"].endswith("[epochs=2]")
        by_stage[b["stage"]] = by_stage.get(b["stage"], 0) + 1
    assert by_stage == {"train": 2, "attack": 2, "learned": 2}
    rec = read_done(tmp_path / "new" / "trials" / mapping[next(iter(mapping))])
    assert rec["adopted_from"]["sweep"] == str(old.resolve())
    assert all(line.startswith("adopted: ") for line in logged)
    # the attack trials point at the adopted agents
    for line in _lines(tmp_path / "new"):
        if line["stage"] != "train":
            assert line["params"]["agent"] in mapping.values()


def test_another_config_or_attack_setting_is_not_adopted(finished, tmp_path):
    old, _ = finished
    logged = []
    assert adopt_sweep(_spec(grid={"epochs": [1]}), tmp_path / "a", old, log=logged.append) == {}
    assert sum("config differs" in x and "epochs" in x for x in logged) == 2
    assert not any((tmp_path / "a" / "trials").glob("*/done.json"))
    # same agents, but the attacks run 3 episodes: only the trainings carry over
    d = copy.deepcopy(BASE)
    d["train"]["grid"] = {"epochs": [2]}
    d["attacks"]["episodes"] = 3
    spec = parse_spec(d, source="test")
    mapping = adopt_sweep(spec, tmp_path / "b", old, log=_quiet)
    assert len(mapping) == 2
    res = run_sweep(spec, tmp_path / "b", InlineBackend(), progress=False, log=_quiet)
    assert res.complete and res.executed == 4  # the suite and the learned attack, on both agents


def test_a_training_trial_without_its_config_is_not_adopted(finished, tmp_path):
    import shutil

    old, _ = finished
    copy_dir = tmp_path / "copy"
    shutil.copytree(old, copy_dir)
    ppo = next(t for t in train_trials(_spec()) if t.params["method"] == "ppo")
    (copy_dir / "trials" / ppo.id / "run" / "config.json").unlink()
    logged = []
    mapping = adopt_sweep(_spec(grid={"epochs": [2]}), tmp_path / "new", copy_dir,
                          log=logged.append)
    assert ppo.id not in mapping and len(mapping) == 3  # the LSTM agent and its two attacks
    assert any(x.startswith(f"not adopted: {ppo.id}") and "config.json" in x for x in logged)


def test_dry_run_writes_nothing_and_errors_are_clear(finished, tmp_path, capsys):
    old, _ = finished
    before = sorted(p.relative_to(old) for p in old.rglob("*"))
    lines = []
    assert len(adopt_sweep(_spec(grid={"epochs": [2]}), tmp_path / "dry", old, dry_run=True,
                           log=lines.append)) == 6
    assert all(x.startswith("would adopt: ") for x in lines)
    assert not (tmp_path / "dry").exists()
    assert sorted(p.relative_to(old) for p in old.rglob("*")) == before  # the source only read
    with pytest.raises(ValueError, match="its own trials"):
        adopt_sweep(_spec(), old, old, log=_quiet)
    with pytest.raises(FileNotFoundError, match="not a sweep directory"):
        adopt_sweep(_spec(), tmp_path / "x", tmp_path / "nothing", log=_quiet)
    spec_file = tmp_path / "spec.yaml"
    spec_file.write_text(yaml.safe_dump({**BASE, "train": {**BASE["train"],
                                                             "grid": {"epochs": [2]}}}))
    assert main([str(spec_file), "--out", str(tmp_path / "cli"), "--from-sweep", str(old)]) == 0
    assert "6 trial(s)" in capsys.readouterr().out
    assert main([str(spec_file), "--out", str(tmp_path / "cli"), "--from-sweep",
                 str(tmp_path / "nothing")]) == 1
    with pytest.raises(SystemExit):  # --dry-run only goes with --from-sweep
        main([str(spec_file), "--run", f"ppo:0={tmp_path}", "--dry-run"])
