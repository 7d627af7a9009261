"""One validator for values: every command and library entry point checks --steps, --eps,
--episodes, --threads, --seed and the like by the same rule, before any work."""

import pytest
from conftest import needs_deep, refused

pytestmark = needs_deep


def _cli(name):
    import importlib

    return importlib.import_module(f"samdp.deep.{name}").main


@pytest.mark.parametrize("steps", ["0", "-5"])
def test_attack_optimal_steps_zero_or_negative_refused_before_training(tiny_run, tmp_path, capsys,
                                                                       steps):
    """It trained for 1 step and reported that as the attack's result."""
    out = tmp_path / "opt"
    refused(_cli("attack"), ["--agent", str(tiny_run), "--attack", "optimal", "--steps", steps,
                             "--eps", "0.05", "--out", str(out)], capsys,
            ["--steps", "integer >= 1", steps], [tmp_path, tiny_run])
    assert not out.exists()


def test_attack_negative_eps_refused_before_the_natural_episodes(tiny_run, tmp_path, capsys,
                                                                monkeypatch):
    from samdp.deep.workflows import attack_run

    ran = []
    monkeypatch.setattr(attack_run, "run_episodes", lambda *a, **k: ran.append(1))
    out = tmp_path / "mad"
    refused(_cli("attack"), ["--agent", str(tiny_run), "--attack", "mad", "--eps", "-0.1",
                             "--out", str(out)], capsys, ["--eps", ">= 0", "-0.1"],
            [tmp_path, tiny_run])
    assert ran == [] and not out.exists()


# (command, base arguments, option, bad value, words of the rule): the same message everywhere
CASES = [
    ("train", ["--out", "{tmp}/r", "--env", "Pendulum-v1"], "--steps", "0", "integer >= 1"),
    ("train", ["--out", "{tmp}/r", "--env", "Pendulum-v1"], "--threads", "0", "integer >= 1"),
    ("train", ["--out", "{tmp}/r", "--env", "Pendulum-v1"], "--seed", "-1", "integer >= 0"),
    ("evaluate", ["--agent", "{run}"], "--episodes", "0", "integer >= 1"),
    ("evaluate", ["--agent", "{run}"], "--threads", "0", "integer >= 1"),
    ("evaluate", ["--agent", "{run}"], "--max-steps", "0", "integer >= 1"),
    ("evaluate", ["--agent", "{run}", "--attacks", "random"], "--eps", "-1", ">= 0"),
    ("evaluate", ["--agent", "{run}", "--attacks", "optimal"], "--steps", "-3", "integer >= 1"),
    ("attack", ["--agent", "{run}", "--attack", "random", "--out", "{tmp}/a"], "--episodes", "0",
     "integer >= 1"),
    ("attack", ["--agent", "{run}", "--attack", "random", "--out", "{tmp}/a"], "--threads", "0",
     "integer >= 1"),
    ("attack", ["--agent", "{run}", "--attack", "random", "--out", "{tmp}/a"], "--eps", "nan",
     "finite number"),
    ("attack", ["--agent", "{run}", "--attack", "random", "--out", "{tmp}/a"], "--seed", "-2",
     "integer >= 0"),
]


@pytest.mark.parametrize("cmd,base,opt,bad,rule", CASES,
                         ids=[f"{c[0]}{c[2]}={c[3]}" for c in CASES])
def test_every_command_checks_values_by_the_same_rule(cmd, base, opt, bad, rule, tiny_run, tmp_path,
                                                      capsys):
    argv = [a.format(tmp=tmp_path, run=tiny_run) for a in base] + [opt, bad]
    msg = refused(_cli(cmd), argv, capsys, [opt, rule], [tmp_path, tiny_run])
    assert f"{opt} must be" in msg
    assert not (tmp_path / "r").exists() and not (tmp_path / "a").exists()


def test_library_entry_points_check_values_by_the_same_rule(tiny_run, tmp_path):
    from samdp.deep import load_agent, run_attack, run_attack_suite, run_episodes
    from samdp.deep.evaluate import natural_evaluation
    from samdp.deep.workflows.robustness_eval import evaluate_robustness

    agent = load_agent(tiny_run)
    calls = [
        (lambda: run_attack(agent, "optimal", steps=0, eps=0.1), "steps must be an integer >= 1"),
        (lambda: run_attack(agent, "mad", eps=-0.1), "eps must be a finite number >= 0"),
        (lambda: run_episodes(agent, episodes=0), "episodes must be an integer >= 1"),
        (lambda: natural_evaluation(str(tiny_run), episodes=0), "episodes must be an integer >= 1"),
        (lambda: run_attack_suite(agent, "random", episodes=2, eps=-1.0), "eps must be"),
        (lambda: evaluate_robustness(agent, attacks="random", episodes=-1, log=None),
         "episodes must be an integer >= 1"),
    ]
    for call, words in calls:
        with pytest.raises(ValueError, match=words):
            call()
    assert list(tmp_path.iterdir()) == []


def test_check_value_rules():
    from samdp.checks import check_value

    assert check_value("--steps", 5.0) == 5 and check_value("eps", 0) == 0
    for name, bad in (("--steps", 1.5), ("--steps", True), ("--eps", float("inf")),
                      ("--eps", "x"), ("--time-limit", 0)):
        with pytest.raises(ValueError, match=f"{name} must be"):
            check_value(name, bad)
