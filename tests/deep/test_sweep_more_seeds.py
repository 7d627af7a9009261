"""A learned attack's ``more_seeds`` rule: extra adversary seeds, one at a time, while the two
strongest seeds so far disagree by more than a fraction of the agent's natural return."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import pytest
import sweep_toy
from test_sweep import toy_spec

from samdp.deep.sweep.backends import InlineBackend
from samdp.deep.sweep.command import main
from samdp.deep.sweep.plan import Trial, more_seed_values
from samdp.deep.sweep.progress import remaining_trials, sweep_progress
from samdp.deep.sweep.runner import run_sweep
from samdp.deep.sweep.spec import AttackSpec, MoreSeeds, SpecError
from samdp.deep.sweep.spec_parse import parse_spec
from samdp.deep.sweep.summary import summary_from_results

BASE, EXTRA = [1, 2], [3, 4, 5]


def seeded_spec(gap: float, **train_kw) -> dict:
    d = toy_spec(**train_kw)
    d["attacks"]["learned"] = [
        {"name": "paad", "grid": {"train_seed": BASE},
         "more_seeds": {"train_seed": EXTRA, "gap": gap}},
        {"name": "optimal", "grid": {"train_seed": BASE, "strength": [0.5, 1.0]},
         "more_seeds": {"train_seed": EXTRA, "gap": gap}}]
    return d


def rule_holds(seeds_run: list[int], per_seed: dict[int, float], natural: float,
               gap: float) -> bool:
    """Brute force: the seeds run are the base seeds, then the extra ones in order, each added
    only while the two lowest results of the seeds before it differ by more than the gap."""
    if seeds_run[:len(BASE)] != BASE or seeds_run[len(BASE):] != EXTRA[:len(seeds_run) - 2]:
        return False

    def disagree(seeds: list[int]) -> bool:
        low = sorted(per_seed[s] for s in seeds)
        return low[1] - low[0] > gap * abs(natural)

    for k in range(len(BASE), len(seeds_run)):  # every extra seed was called for
        if not disagree(seeds_run[:k]):
            return False
    return len(seeds_run) == len(BASE) + len(EXTRA) or not disagree(seeds_run)


@pytest.mark.parametrize("gap", [1e-9, 0.005, 0.01, 0.02, 100.0])
def test_extra_seeds_follow_the_rule_and_a_rerun_is_a_no_op(tmp_path, gap):
    spec = parse_spec(seeded_spec(gap))
    res = run_sweep(spec, tmp_path, InlineBackend(), progress=False)
    lines = [json.loads(x) for x in (tmp_path / "results.jsonl").read_text().splitlines()]
    natural = {r["id"]: r["result"]["natural"]["mean"] for r in lines if r["stage"] == "train"}
    counts = []
    for st in res.summary["setups"]:
        agent = st["selected"]["id"]
        for attack in ("paad", "optimal"):
            per_seed: dict[int, float] = {}
            for r in lines:
                p = r["params"]
                if r["stage"] == "learned" and p["agent"] == agent and p["attack"] == attack:
                    s = p["params"]["train_seed"]
                    per_seed[s] = min(per_seed.get(s, float("inf")), r["result"]["attack"]["mean"])
            seeds_run = sorted(per_seed)
            assert rule_holds(seeds_run, per_seed, natural[agent], gap), (attack, per_seed)
            assert st["attacks"][attack]["mean"] == min(per_seed.values())
            n_points = 2 if attack == "optimal" else 1
            assert st["attacks"][attack]["settings"] == n_points * len(seeds_run)
            counts.append(len(seeds_run))
        assert st["missing"] == []
    if gap == 1e-9:
        assert set(counts) == {5}  # the toy's seeds never agree to within 1e-9 x natural
    if gap == 100.0:
        assert set(counts) == {2}
    n_learned = sum(1 for r in lines if r["stage"] == "learned")
    assert res.done == res.total == 6 + 24 + n_learned
    assert sweep_progress(spec, tmp_path)["learned"] == (n_learned, n_learned)
    assert remaining_trials(spec, tmp_path) == []
    again = run_sweep(spec, tmp_path, InlineBackend(), progress=False)
    assert again.executed == 0 and again.summary == res.summary
    assert summary_from_results(spec, tmp_path) == res.summary


def test_a_gap_between_the_extremes_adds_seeds_on_some_attacks_only(tmp_path):
    """Across the toy's setups and attacks some pairs of seeds agree to within 1% of the
    natural return and some do not, so both branches of the rule are exercised."""
    run_sweep(parse_spec(seeded_spec(0.01)), tmp_path, InlineBackend(), progress=False)
    lines = [json.loads(x) for x in (tmp_path / "results.jsonl").read_text().splitlines()]
    runs = Counter((r["params"]["agent"], r["params"]["attack"]) for r in lines
                   if r["stage"] == "learned")
    assert len(set(runs.values())) > 1, runs  # not all the same number of seeds


def test_progress_counts_extra_seeds_once_called_for_and_resumes_them(tmp_path):
    spec = parse_spec(seeded_spec(1e-9))
    assert sweep_progress(spec, tmp_path)["learned"] == (12, 0)  # base seeds: 2 setups x (1 + 2) x 2
    run_sweep(spec, tmp_path, InlineBackend(), progress=False)
    assert sweep_progress(spec, tmp_path)["learned"] == (30, 30)  # 2 setups x (1 + 2) x 5 seeds
    last = [d for d in (tmp_path / "trials").iterdir()
            if json.loads((d / "spec.json").read_text())["params"]
            .get("params", {}).get("train_seed") == 5]
    assert len(last) == 6
    for d in last:
        (d / "done.json").unlink()
    assert sweep_progress(spec, tmp_path)["learned"] == (30, 24)
    assert Counter(t.stage for t in remaining_trials(spec, tmp_path)) == {"learned": 6}
    res = run_sweep(spec, tmp_path, InlineBackend(), progress=False)
    assert res.executed == 6 and res.done == res.total


def test_remaining_trials_counts_records_from_elsewhere_as_finished(tmp_path):
    """Records to be adopted (a results.jsonl) count as finished in an empty folder, and the
    extra seeds they call for are planned from them: the work left before adopting them."""
    from samdp.deep.sweep.records import read_results

    spec = parse_spec(seeded_spec(1e-9))
    run_sweep(spec, tmp_path / "ran", InlineBackend(), progress=False)
    records = read_results(tmp_path / "ran")
    empty = tmp_path / "empty"
    assert remaining_trials(spec, empty, recorded=records) == []
    last = {i for i, r in records.items() if r["params"].get("params", {}).get("train_seed") == 5}
    assert len(last) == 6  # 2 setups x 3 learned attacks, each with its last extra seed
    fewer = {i: r for i, r in records.items() if i not in last}
    assert {t.id for t in remaining_trials(spec, empty, recorded=fewer)} == last
    without_extras = {i: r for i, r in records.items()
                      if r["params"].get("params", {}).get("train_seed") not in EXTRA}
    left = remaining_trials(spec, empty, recorded=without_extras)
    assert Counter(t.params["params"]["train_seed"] for t in left) == {3: 6}  # one at a time


def test_more_seed_values_on_hand_made_results():
    rule = MoreSeeds(key="train_seed", values=(3, 4), gap=0.1)
    attack = AttackSpec(name="paad", grid={"train_seed": [1, 2]}, learned=True, more_seeds=rule)

    def trials_of(extra):
        return [Trial(f"s{s}", "learned", {"params": {"train_seed": s}})
                for s in (1, 2, *extra)]

    def values(**means):
        return more_seed_values(attack, means, 1000.0, trials_of)

    assert values(s1=500.0, s2=590.0) == ()  # agree to within 100
    assert values(s1=500.0, s2=610.0) == (3,)  # disagree: seed 3, not run yet
    assert values(s1=500.0, s2=610.0, s3=560.0) == (3,)  # lowest two 500, 560 agree
    assert values(s1=500.0, s2=610.0, s3=2000.0) == (3, 4)
    assert values(s1=500.0, s2=610.0, s3=2000.0, s4=9.0) == (3, 4)  # no value left
    assert values(s1=500.0) == ()  # seed 2 unfinished: nothing to compare yet
    assert more_seed_values(attack, {"s1": 0.0, "s2": 900.0}, None, trials_of) == ()


@pytest.mark.parametrize("more, match", [
    ({"policy_lr": [3], "gap": 0.1}, r"'policy_lr' is not a key of the attack's grid"),
    ({"train_seed": [3]}, r"more_seeds must be \{KEY: \[values\], gap: G\}"),
    ({"train_seed": [3], "gap": 0}, r"more_seeds.gap must be a positive number"),
    ({"train_seed": [2, 3], "gap": 0.1}, r"repeats a value"),
    ({"train_seed": [3, 3], "gap": 0.1}, r"repeats a value"),
    ({"train_seed": [], "gap": 0.1}, r"must be a non-empty list"),
])
def test_more_seeds_errors_name_the_key(more, match):
    d = toy_spec()
    d["attacks"]["learned"] = [{"name": "paad", "grid": {"train_seed": [1, 2]},
                                "more_seeds": more}]
    with pytest.raises(SpecError, match=match):
        parse_spec(d, source="s.yaml")
    d["attacks"]["learned"] = [{"name": "paad", "grid": {"train_seed": [1, 2]}, "split": False,
                                "more_seeds": {"train_seed": [3], "gap": 0.1}}]
    with pytest.raises(SpecError, match=r"split: true"):
        parse_spec(d, source="s.yaml")


def test_toy_kind_seeds_differ(tmp_path: Path):
    """The toy attack's result depends on the adversary seed (else the rule is never tested)."""
    p = {"agent": "a", "attack": "paad", "eps": 0.1, "seed": 0, "episodes": 3}
    (tmp_path / "agent.json").write_text(json.dumps({"natural": 3000.0, "robust": 0.2}))
    got = {s: sweep_toy.attack({**p, "params": {"train_seed": s}}, tmp_path,
                               {"a": str(tmp_path)})["attack"]["mean"] for s in (1, 2)}
    assert got[1] != got[2]


def test_dry_run_names_the_rule(tmp_path, capsys):
    import yaml

    (tmp_path / "s.yaml").write_text(yaml.safe_dump(seeded_spec(0.25)))
    assert main([str(tmp_path / "s.yaml"), "--out", str(tmp_path / "o"), "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "learned: 12 trials" in out
    assert "paad: then train_seed 3, 4, 5, one at a time" in out and "0.25 x the natural" in out
    assert not (tmp_path / "o" / "trials").exists()
