"""The attack registry: a toy attack registered here appears in the attack CLI's choices,
``evaluate --attacks all``, the suite and the tables; entries are validated; requests are checked
before any episode runs; one natural return for one agent and seed in every command."""

from __future__ import annotations

import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("gymnasium")

from test_attacks import tiny_agent  # noqa: E402  (pytest puts tests/deep on sys.path)

from samdp.deep.agents.agent import PRETRAINED, load_agent, save_agent  # noqa: E402
from samdp.deep.attack import main as attack_main  # noqa: E402
from samdp.deep.attacks import (  # noqa: E402
    REGISTRY,
    AttackEntry,
    CriticSettings,
    RandomAttack,
    attack_names,
    get_attack,
    parse_attacks,
    register_attack,
)
from samdp.deep.evaluate import main as evaluate_main  # noqa: E402
from samdp.deep.workflows import attack_run  # noqa: E402
from samdp.deep.workflows.attack_run import check_attack, run_attack  # noqa: E402
from samdp.deep.workflows.attack_suite import format_markdown, run_attack_suite  # noqa: E402
from samdp.deep.workflows.episodes import run_episodes  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
SHIPPED = ("critic", "random", "mad", "snooping", "rs", "optimal", "optimal-memory", "paad",
           "paad-memory")


@dataclass(frozen=True)
class ToySettings:
    scale: float = 1.0


class ToyAttack(RandomAttack):
    name = "toy"


@pytest.fixture
def toy():
    entry = register_attack(AttackEntry(
        name="toy", label="Toy", settings=ToySettings,
        build=lambda ctx: ToyAttack(ctx.eps * ctx.settings.scale, ctx.seed,
                                    obs_dim=ctx.agent.obs_dim)))
    yield entry
    del REGISTRY["toy"]


@pytest.fixture
def only_random_and_toy(toy):
    """The registry reduced to random + toy for the duration of a test (``--attacks all`` then
    stays fast)."""
    saved = dict(REGISTRY)
    for k in [k for k in REGISTRY if k not in ("random", "toy")]:
        del REGISTRY[k]
    yield
    REGISTRY.clear()
    REGISTRY.update(saved)


@pytest.fixture(scope="module")
def agent_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("agent")
    save_agent(tiny_agent("mlp", seed=4), d / "agent.pt")
    return d


def test_shipped_attacks_in_column_order_with_their_training_kinds():
    assert attack_names() == SHIPPED
    assert attack_names(trained=False) == ("critic", "random", "mad")
    assert attack_names(trained="fitted") == ("snooping", "rs")
    assert attack_names(trained="rl") == ("optimal", "optimal-memory", "paad", "paad-memory")
    assert attack_names(trained=True) == ("snooping", "rs", "optimal", "optimal-memory", "paad",
                                          "paad-memory")
    assert len(get_attack("rs").grid) == 30 and len(get_attack("optimal").grid) == 72
    assert get_attack("paad").grid == get_attack("optimal").grid
    assert get_attack("optimal").budget_field == "steps" and get_attack("mad").budget_field is None
    # a budget in environment steps becomes Robust Sarsa iterations of 2048 transitions
    assert get_attack("rs").make_settings({}, steps=3 * 2048 + 5).iterations == 3
    assert get_attack("rs").make_settings({"iterations": 7}, steps=4096).iterations == 7
    with pytest.raises(ValueError, match="trained must be"):
        attack_names(trained="learned")


def test_unknown_names_and_settings_get_close_matches():
    with pytest.raises(ValueError, match="did you mean optimal"):
        get_attack("optimla")
    with pytest.raises(ValueError, match="did you mean steps"):
        check_attack("critic", {"stepz": 3})
    with pytest.raises(ValueError, match="takes no settings"):
        check_attack("random", {"steps": 3})
    with pytest.raises(ValueError, match="did you mean clip_eps"):  # checked on every grid point
        check_attack("optimal", grid=[{"clip_epz": 0.2}])


def test_entries_are_validated():
    build = lambda ctx: None  # noqa: E731
    with pytest.raises(ValueError, match="training must be one of"):
        AttackEntry(name="x", label="X", build=build, training="learned")
    with pytest.raises(ValueError, match="budget_field 'budget'"):
        AttackEntry(name="x", label="X", build=build, settings=CriticSettings,
                    budget_field="budget")
    with pytest.raises(ValueError, match="unknown setting"):
        AttackEntry(name="x", label="X", build=build, settings=CriticSettings,
                    grid=({"stepz": 1},))
    with pytest.raises(ValueError, match="not 'all'"):
        AttackEntry(name="all", label="All", build=build)
    with pytest.raises(ValueError, match="already registered"):
        register_attack(AttackEntry(name="mad", label="MAD", build=build))


def test_a_registered_attack_appears_in_the_attack_cli(toy, agent_dir, tmp_path, capsys):
    assert parse_attacks("all") == [*SHIPPED, "toy"]  # after the shipped ones (default column)
    # the command checks --attack against the registry (not fixed argparse choices)
    assert attack_main(["--agent", str(agent_dir), "--attack", "tyo", "--out",
                        str(tmp_path / "u")]) == 2
    assert "did you mean toy" in capsys.readouterr().err and not (tmp_path / "u").exists()
    rc = attack_main(["--agent", str(agent_dir), "--attack", "toy", "--episodes", "2",
                      "--set", "scale=0.5", "--no-natural", "--out", str(tmp_path / "t")])
    assert rc == 0
    d = json.loads((tmp_path / "t" / "attack.json").read_text())
    assert d["attack"] == "toy" and d["settings"]["eps"] == pytest.approx(0.075 * 0.5)
    assert d["agent"] == str(agent_dir)


def test_a_registered_attack_appears_in_evaluate_all_the_suite_and_the_tables(
        only_random_and_toy, agent_dir, tmp_path, capsys):
    out = tmp_path / "suite.json"
    rc = evaluate_main(["--agent", str(agent_dir), "--attacks", "all", "--episodes", "2",
                        "--out", str(out)])
    assert rc == 0
    d = json.loads(out.read_text())
    assert list(d["attacks"]) == ["random", "toy"]
    printed = capsys.readouterr().out
    assert "| Random | Toy |" in printed and "Random & Toy" in printed
    suite = run_attack_suite(load_agent(agent_dir), "toy", episodes=2)
    assert "| Toy |" in format_markdown(suite)
    # the paper's Table 1 reads the registry's label and column order
    sys.path.insert(0, str(REPO / "paper_figs"))
    try:
        import tables
    finally:
        sys.path.remove(str(REPO / "paper_figs"))
    ms = {"mean": 1.0, "std": 0.0}
    setup = {"setup": "Hopper-v5/ppo", "env": "Hopper-v5", "method": "ppo", "grid_point": {},
             "eps": 0.075, "n_agents": 1, "natural": ms, "selected": {},
             "attacks": {"toy": ms, "random": ms, "zzz": ms}, "best_attack": None}
    assert tables.table1([setup]).header[4:] == ("Random", "Toy", "zzz")


def test_the_request_is_checked_before_the_natural_episodes(agent_dir, tmp_path, monkeypatch,
                                                            capsys):
    def no_episodes(*a, **k):
        raise AssertionError("episodes ran before the request was checked")

    monkeypatch.setattr(attack_run, "evaluate_attack", no_episodes)
    rc = attack_main(["--agent", str(agent_dir), "--attack", "mad", "--episodes", "2",
                      "--set", "stepz=3", "--out", str(tmp_path / "x")])
    assert rc == 2 and "did you mean steps" in capsys.readouterr().err
    with pytest.raises(ValueError, match="unknown setting"):
        run_attack(load_agent(agent_dir), "rs", grid=[{"reg": 1.0}, {"sarsa_epz": 0.1}])


def test_one_natural_return_in_every_command(agent_dir, tmp_path):
    """evaluate, evaluate --attacks (the suite), the attack CLI (with a lockstep batch for the
    attacked episodes) and run_attack give one natural return: that of one-at-a-time episodes."""
    ev = tmp_path / "eval.json"
    assert evaluate_main(["--agent", str(agent_dir), "--episodes", "3", "--seed", "7",
                          "--out", str(ev)]) == 0
    natural = json.loads(ev.read_text())["mean"]
    su = tmp_path / "suite.json"
    assert evaluate_main(["--agent", str(agent_dir), "--episodes", "3", "--seed", "7",
                          "--attacks", "random", "--out", str(su)]) == 0
    assert attack_main(["--agent", str(agent_dir), "--attack", "random", "--episodes", "3",
                        "--seed", "7", "--batch", "2", "--out", str(tmp_path / "a")]) == 0
    agent = load_agent(agent_dir)
    got = {"suite": json.loads(su.read_text())["natural"]["mean"],
           "attack cli": json.loads((tmp_path / "a" / "attack.json").read_text())["natural_mean"],
           "run_attack": run_attack(agent, "random", episodes=3, seed=7).natural_mean,
           "run_episodes": run_episodes(agent, None, 3, 7).mean}
    assert got == dict.fromkeys(got, natural)


@pytest.mark.parametrize("name", PRETRAINED)
def test_shipped_eval_json_returns_are_reproduced(name):
    """The first episodes of each shipped agent's recorded natural evaluation (``python -m
    samdp.deep.evaluate --agent pretrained:NAME``, 50 episodes) come out as recorded: bit for bit
    on a machine like the one that recorded them, and within the recorded episodes' range on
    any other. (Other CPUs round MuJoCo's and BLAS's floating point differently, and the
    difference grows along a 1000-step episode: the same episode can end in a fall on one
    machine and not on another, so only the distribution is portable.)"""
    pytest.importorskip("mujoco")
    ev = json.loads((REPO / "samdp" / "deep" / "pretrained" / name / "eval.json").read_text())
    res = run_episodes(load_agent(f"pretrained:{name}"), None, 3, ev["seed"])
    if list(res.returns) == ev["returns"][:3]:
        assert list(res.lengths) == ev["lengths"][:3]
        return
    slack = 0.02 * (ev["max"] - ev["min"]) + 0.01 * abs(ev["mean"])
    for ret in res.returns:
        assert ev["min"] - slack <= ret <= ev["max"] + slack
    sem = ev["std"] / math.sqrt(len(res.returns))
    assert abs(float(np.mean(res.returns)) - ev["mean"]) <= 4 * sem + slack
