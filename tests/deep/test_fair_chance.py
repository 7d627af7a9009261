"""The fair-chance stage of the released agents: the rule that picks them, the fold of its
results into the head-to-head, and its sweep spec (no MuJoCo, no training)."""

import json
import sys
from pathlib import Path

import pytest
from conftest import load_script

from samdp.deep.sweep.backends import InlineBackend
from samdp.deep.sweep.plan import learned_trials, skipped_attacks, train_trials
from samdp.deep.sweep.runner import run_sweep
from samdp.deep.sweep.spec import SpecError
from samdp.deep.sweep.spec_parse import load_spec, parse_spec

REPO = Path(__file__).resolve().parents[2]
SWEEPS = REPO / "bench" / "sweeps"
sys.path.insert(0, str(REPO / "paper_figs"))
import head_to_head as hh  # noqa: E402

pa = load_script("bench/published_agents.py", "published_agents_under_test")


def att(mean):
    return {"mean": mean, "std": 1.0, "min": mean - 1, "max": mean + 1, "episodes": 50}


def released(worst, published_worst, missing=()):
    return {"method": "ppo", "natural": 3000.0, "worst": worst, "worst_attack": "paad",
            "worst_paper_suite": worst, "attacks": {}, "missing": list(missing),
            "published_natural": 3100.0, "published_worst": published_worst}


def test_the_rule_picks_the_finished_agents_above_their_published_worst_case():
    entries = {"Hopper-v5": {"atla/PPO/a": released(1500, 1000),       # above: chosen
                             "atla/PPO/b": released(900, 1000),        # below
                             "atla/PPO/c": released(1000, 1000),       # equal: not above
                             "atla/PPO/d": released(1500, 1000, ["1 learned trial(s)"]),
                             "pa-atla/e": released(1500, None),        # nothing published
                             "atla/PPO/f": released(None, 1000)},      # nothing measured
               "Ant-v5": {"wocar/g": released(-200, -500)}}            # above, below zero
    assert pa.choose_fair_chance(entries) == ["Ant-v5/published:wocar/g",
                                              "Hopper-v5/published:atla/PPO/a"]
    assert pa.choose_fair_chance({}) == []


def summary_setup(env, key, natural, attacks, missing=()):
    """A released file's setup as a sweep summary has it (one agent, selected)."""
    agent = {"id": "x", "seed": 0, "natural": att(natural), "attacks": attacks}
    return {"setup": f"{env}/published:{key}", "env": env, "method": f"published:{key}",
            "grid_point": {}, "eps": 0.075, "agents": [agent], "n_agents": 1,
            "selected": {"id": "x", "seed": 0}, "natural": att(natural), "attacks": attacks,
            "best_attack": None, "missing": list(missing)}


def test_the_fold_takes_the_lower_result_per_attack_and_says_where_it_came_from(tmp_path):
    key = "atla/SAPPO/model-sappo-convex-hopper"  # published worst case 1076 (ATLA README)
    std = summary_setup("Hopper-v5", key, 3500, {"mad": att(2500), "optimal": att(1200),
                                                 "paad": att(1500)})
    other = summary_setup("Hopper-v5", "wocar/wocar_hopper", 3600, {"paad": att(2000)})
    fair = summary_setup("Hopper-v5", key, 3500, {"optimal": att(1300), "paad": att(900)},
                         missing=["agent seed 0: 2 learned trial(s) not finished"])
    not_run = {**summary_setup("Hopper-v5", "wocar/wocar_hopper", 0, {}), "agents": [],
               "natural": None, "selected": None}  # in the fair sweep, not chosen by the rule
    for name, setups in (("published_agents", [std, other]),
                         ("published_agents_fair", [fair, not_run])):
        (tmp_path / name).mkdir()
        (tmp_path / name / "summary.json").write_text(json.dumps({"setups": setups}))
    rel = hh.released_entries(tmp_path)["Hopper-v5"]
    e = rel[key]
    assert e["attacks"] == {"mad": 2500, "optimal": 1200, "paad": 900}  # per attack, the lower
    assert (e["worst"], e["worst_attack"], e["worst_paper_suite"]) == (900, "paad", 1200)
    assert e["fair_chance"] == {"attacks": {"optimal": 1300, "paad": 900}, "lowered": ["paad"],
                                "missing": ["agent seed 0: 2 learned trial(s) not finished"]}
    assert (e["natural"], e["published_worst"], e["missing"]) == (3500, 1076, [])
    assert "fair_chance" not in rel["wocar/wocar_hopper"]  # not given a fair chance
    assert rel["wocar/wocar_hopper"]["worst"] == 2000
    assert list(rel) == [key, "wocar/wocar_hopper"]  # the fair sweep adds no entries
    notes = hh.env_table("Hopper-v5", hh.head_to_head({"Hopper-v5": rel}, {})["Hopper-v5"]).notes
    assert any(n.startswith(f"{key}: its worst case stayed above") and "stronger: paad" in n
               for n in notes)


def test_a_learned_only_sweep_runs_on_the_chosen_setups_only(tmp_path):
    """No suite: with learned_on all the learned attacks need no selection (the fair-chance
    spec's shape, on the toy kind); with the median rule they do."""
    raw = {"name": "t", "kind": "toy",
           "train": {"envs": ["Hopper-v5"], "methods": ["ppo", "atla-ppo-lstm"], "seeds": [0],
                     "steps": 100, "eval_episodes": 4},
           "attacks": {"episodes": 3, "eps": 0.075, "suite": [],
                       "learned": [{"name": "optimal", "grid": {"policy_lr": [1, 2]}},
                                   {"name": "optimal", "params": {"policy_lr": 3}}]},
           "selection": {"learned_on": "all"}}
    spec = parse_spec(raw)
    res = run_sweep(spec, tmp_path, InlineBackend(), progress=False, only=["Hopper-v5/ppo"])
    assert res.complete and res.total == 1 + 3  # the agent's natural return, three adversaries
    by = {s["setup"]: s for s in res.summary["setups"]}
    ppo = by["Hopper-v5/ppo"]
    assert ppo["missing"] == [] and ppo["attacks"]["optimal"]["settings"] == 3
    assert by["Hopper-v5/atla-ppo-lstm"]["agents"] == []  # not chosen: nothing run
    with pytest.raises(SpecError, match="learned_on: all"):
        parse_spec({**raw, "selection": {"learned_on": "median"}})


@pytest.fixture(scope="module")
def fair_specs():
    if not (REPO.parent / "shared" / "released-agents").is_dir():
        pytest.skip("the authors' released agents are not beside this checkout")
    return {std: load_spec(SWEEPS / f"{name}.yaml") for std, name in pa.FAIR_CHANCE.items()}


def test_each_fair_spec_is_its_standard_sweeps_agents_under_the_wider_grid(fair_specs):
    """Each fair sweep has its standard sweep's agents (the same natural-return trials) and
    the learned stage of base/fair_chance.yaml, no suite; together they hold every released file
    of the standard sweeps on its -v5 environment (the rule's setup keys)."""
    fragment = load_spec(SWEEPS / "published_agents_fair.yaml").learned
    every = set()
    for std, spec in fair_specs.items():
        assert spec.name == pa.FAIR_CHANCE[std] and spec.name.endswith(hh.FAIR_CHANCE_SUFFIX)
        assert not spec.suite and spec.learned_on == "all" and spec.learned == fragment
        standard = load_spec(SWEEPS / f"{std}.yaml")
        assert ({t.params["setup"]: t.id for t in train_trials(spec)}
                == {t.params["setup"]: t.id for t in train_trials(standard)})
        every |= {t.params["setup"] for t in train_trials(spec)
                  if not t.params["env"].startswith(hh.V2_MODEL)}
    assert len(every) == 32


def test_the_fair_spec_plans_five_new_adversaries_per_learned_attack(fair_specs):
    """Per agent: each learned attack of suite_v5 (same steps) at five settings the standard
    sweep never trains (its more_seeds included), valid settings of the attack; an MLP agent
    skips the memory-aware attacks (10 trials), an LSTM agent runs all four (20)."""
    from samdp.deep.attacks import get_attack

    fair_spec = fair_specs["published_agents"]
    standard = [load_spec(SWEEPS / f"{n}.yaml") for n in pa.STANDARD_SWEEPS]
    steps = {a.name: a.steps for a in standard[0].learned}
    agents = {t.params["outside"]["network"]: t for t in train_trials(fair_spec)}
    assert set(agents) == {"mlp", "lstm"}
    want = {"mlp": ({"optimal", "paad"}, 10), "lstm": (set(steps), 20)}
    for net, agent in agents.items():
        trials = learned_trials(fair_spec, agent, None, every_extra=True)
        names, n = want[net]
        assert {t.params["attack"] for t in trials} == names and len(trials) == n
        assert set(skipped_attacks(fair_spec, agent, fair_spec.learned)) == set(steps) - names
        for t in trials:
            assert t.params["steps"] == steps[t.params["attack"]]
            get_attack(t.params["attack"]).make_settings(t.params["params"], t.params["steps"])
        for a in names:
            points = {json.dumps(t.params["params"], sort_keys=True) for t in trials
                      if t.params["attack"] == a}
            assert len(points) == 5
        # none of them is an adversary the standard sweep trains (same agent trial id)
        old = [t for s in standard for t in learned_trials(s, agent, None, every_extra=True)
               if agent.id in {x.id for x in train_trials(s)}]
        assert old and not {t.id for t in old} & {t.id for t in trials}
