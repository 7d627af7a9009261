"""The attack CLI, the suite and its tables, on a tiny untrained agent (seconds)."""

from __future__ import annotations

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("gymnasium")

from test_attacks import tiny_agent  # noqa: E402  (pytest puts tests/deep on sys.path)

from samdp.deep.agents.agent import load_agent, save_agent  # noqa: E402
from samdp.deep.attack import main as attack_main  # noqa: E402
from samdp.deep.attack import parse_overrides  # noqa: E402
from samdp.deep.attacks import RandomAttack, attack_names, parse_attacks  # noqa: E402
from samdp.deep.workflows import attack_suite as S  # noqa: E402
from samdp.deep.workflows.episodes import run_episodes  # noqa: E402

KEYS = {"attack", "eps", "episodes", "mean", "std", "min", "max", "natural_mean", "settings"}


@pytest.fixture(scope="module")
def agent_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("agent")
    save_agent(tiny_agent("mlp", seed=4), d / "agent.pt")
    return d


def test_cli_writes_attack_json(agent_dir, tmp_path, capsys):
    out = tmp_path / "mad"
    rc = attack_main(["--agent", str(agent_dir), "--attack", "mad", "--episodes", "3",
                      "--set", "steps=4", "--out", str(out)])
    assert rc == 0
    d = json.loads((out / "attack.json").read_text())
    assert KEYS <= set(d)
    assert d["attack"] == "mad" and d["eps"] == 0.075  # Hopper default
    assert len(d["episodes"]) == 3
    assert d["mean"] == pytest.approx(np.mean(d["episodes"]))
    assert d["min"] == min(d["episodes"]) and d["max"] == max(d["episodes"])
    assert d["settings"]["steps"] == 4
    assert d["natural_mean"] is not None
    assert "mad eps=0.075" in capsys.readouterr().out
    # same seed, same numbers
    rc = attack_main(["--agent", str(agent_dir), "--attack", "mad", "--episodes", "3",
                      "--set", "steps=4", "--no-natural", "--out", str(tmp_path / "again")])
    d2 = json.loads((tmp_path / "again" / "attack.json").read_text())
    assert d2["episodes"] == d["episodes"] and d2["natural_mean"] is None


def test_cli_rejects_bad_settings(agent_dir, tmp_path, capsys):
    rc = attack_main(["--agent", str(agent_dir), "--attack", "critic", "--episodes", "1",
                      "--set", "stepz=3", "--no-natural", "--out", str(tmp_path / "x")])
    assert rc == 2
    assert "stepz" in capsys.readouterr().err
    assert parse_overrides(["a=1", "b=true", "c=0.5", "d=name"]) == \
        {"a": 1, "b": True, "c": 0.5, "d": "name"}


def test_suite_json_and_tables(agent_dir):
    agent = load_agent(agent_dir)
    suite = S.run_attack_suite(agent, "random,critic,mad", episodes=2, seed=3)
    d = suite.to_json()
    assert set(d) == {"natural", "attacks", "worst"}
    assert set(d["attacks"]) == {"random", "critic", "mad"}
    for v in d["attacks"].values():
        assert KEYS <= set(v)
        assert v["natural_mean"] == pytest.approx(d["natural"]["mean"])
    means = {k: v["mean"] for k, v in d["attacks"].items()}
    assert d["worst"] == min(means, key=means.get)
    md = S.format_markdown(suite, "PPO")
    tex = S.format_latex(suite, "PPO")
    w = suite.attacks[suite.worst]
    assert f"**{w.mean:.0f} ± {w.std:.0f}**" in md
    assert md.count("**") == 2
    assert rf"\textbf{{{w.mean:.0f}$\pm${w.std:.0f}}}" in tex
    assert tex.count(r"\textbf") == 1
    assert md.index("Critic") < md.index("Random") < md.index("MAD")  # the paper's column order
    with pytest.raises(ValueError, match="unknown attack 'foo'"):
        parse_attacks("mad,foo")
    with pytest.raises(ValueError, match="did you mean mad"):
        parse_attacks("mda")
    assert parse_attacks("all") == list(attack_names())


def test_runner_pairs_seeds_and_guards_the_ball(agent_dir):
    agent = load_agent(agent_dir)
    a = run_episodes(agent, None, episodes=3, seed=5, batch=2)
    b = run_episodes(agent, None, episodes=3, seed=5, batch=3)
    # lockstep batching changes nothing beyond float rounding (batch-size dependent BLAS kernels)
    np.testing.assert_allclose(a.returns, b.returns, rtol=1e-6)
    zero = run_episodes(agent, RandomAttack(0.0, obs_dim=agent.obs_dim), episodes=3, seed=5)
    np.testing.assert_allclose(zero.returns, b.returns, rtol=1e-6)  # eps = 0: the natural run

    class Cheat(RandomAttack):
        def perturb(self, obs):
            return obs + 1.0  # leaves the ball, bypassing the projection

    with pytest.raises(RuntimeError, match="left the ball"):
        run_episodes(agent, Cheat(0.1, obs_dim=agent.obs_dim), episodes=1, seed=0)


def test_learned_attack_saves_its_training_curve(agent_dir, tmp_path, capsys):
    """A learned attack's run directory keeps the director and its training history: one entry
    per PPO iteration, steps increasing to the budget, a held-out score at each selection. Its
    training shows a progress bar with the victim's return (off with --no-progress)."""
    out = tmp_path / "paad"
    rc = attack_main(["--agent", str(agent_dir), "--attack", "paad", "--steps", "384",
                      "--episodes", "2", "--no-natural", "--set", "num_steps=128", "actor_steps=2",
                      "select_every=2", "select_episodes=1", "--out", str(out)])
    assert rc == 0
    err = capsys.readouterr().err
    assert "paad adversary" in err and "384/384" in err and "victim_return=" in err
    rc = attack_main(["--agent", str(agent_dir), "--attack", "optimal", "--steps", "128",
                      "--episodes", "1", "--no-natural", "--no-progress", "--set", "num_steps=128",
                      "--out", str(tmp_path / "opt")])
    assert rc == 0 and "victim_return=" not in capsys.readouterr().err
    assert (out / "director.pt").exists()
    doc = json.loads((out / "director_history.json").read_text())
    steps = [r["steps"] for r in doc["history"]]
    assert steps == [128, 256, 384]
    scored = [i for i, r in enumerate(doc["history"]) if "selection_return" in r]
    assert scored == [1, 2]  # iterations 2 and 3 (every 2nd, and the last)
    assert doc["selected_at_steps"] in (256, 384) and doc["seconds"] > 0
    d = json.loads((out / "attack.json").read_text())
    assert d["settings"]["actor_objective"] == "projection"


def test_evaluate_set_gives_each_attack_its_settings_checked_before_any_episode(agent_dir, tmp_path,
                                                                                capsys, monkeypatch):
    from samdp.deep.agents import adapters
    from samdp.deep.evaluate import main as evaluate_main

    calls = []
    real = adapters.load_victim
    monkeypatch.setattr(adapters, "load_victim", lambda *a, **k: calls.append(1) or real(*a, **k))
    for bad, word in ((["mad.stepz=3"], "did you mean steps"), (["steps=3"], "ATTACK.KEY"),
                      (["madd.steps=3"], "mad"), (["critic.steps=x"], "not an integer"),
                      (["random.steps=3"], "takes no settings")):
        assert evaluate_main(["--agent", str(agent_dir), "--attacks", "mad,critic", "--episodes",
                              "1", "--set", *bad]) == 2
        assert word in capsys.readouterr().err, bad
    assert calls == []  # refused before the agent was even loaded
    out = tmp_path / "eval.json"
    evaluate_main(["--agent", str(agent_dir), "--attacks", "mad,critic", "--episodes", "1",
                   "--set", "mad.steps=2", "--set", "critic.steps=3", "mad.step_eps=0.01",
                   "--out", str(out)])
    d = json.loads(out.read_text())
    assert calls == [1]
    assert d["attacks"]["mad"]["settings"]["steps"] == 2
    assert d["attacks"]["mad"]["settings"]["step_eps"] == 0.01
    assert d["attacks"]["critic"]["settings"]["steps"] == 3
    with pytest.raises(ValueError, match="not among the attacks run"):
        S.run_attack_suite(load_agent(agent_dir), "mad", episodes=1, overrides={"critic": {}})
