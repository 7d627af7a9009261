"""Resuming attacks: a finished point is reused only under the same request (agent, settings,
eps, episodes, seed); anything else runs again."""

from __future__ import annotations

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("gymnasium")

from test_attacks import tiny_agent  # noqa: E402  (pytest puts tests/deep on sys.path)

from samdp.deep.agents.agent import agent_digest, load_agent, save_agent  # noqa: E402
from samdp.deep.attack import main as attack_main  # noqa: E402
from samdp.deep.workflows import attack_run  # noqa: E402
from samdp.deep.workflows.attack_run import AttackResult, attack_request, run_attack  # noqa: E402
from samdp.deep.workflows.attack_suite import run_attack_suite  # noqa: E402

GRID = [{"steps": 2}, {"steps": 3}]


@pytest.fixture
def builds(monkeypatch):
    """Counts the attacks actually built (trained) by run_attack."""
    calls = []
    real = attack_run.build_attack

    def counted(name, *a, **k):
        calls.append((name, k.get("overrides")))
        return real(name, *a, **k)

    monkeypatch.setattr(attack_run, "build_attack", counted)
    return calls


def test_agent_digest_identifies_the_agent(tmp_path):
    a = tiny_agent("mlp", seed=4)
    save_agent(a, tmp_path / "agent.pt")
    assert agent_digest(load_agent(tmp_path)) == agent_digest(a)
    assert agent_digest(tiny_agent("mlp", seed=5)) != agent_digest(a)
    b = tiny_agent("mlp", seed=4)
    b.normalizer.rms.update(np.ones((3, b.obs_dim)))  # same nets, other statistics
    assert agent_digest(b) != agent_digest(a)
    assert agent_digest(object()) is None
    with pytest.raises(ValueError, match="fingerprint"):
        attack_request(object(), "mad", 0.1, 2, 0)


def test_result_json_round_trip(tmp_path):
    r = run_attack(tiny_agent("mlp", seed=1), "mad", episodes=2, seed=7, grid=GRID,
                   out_dir=tmp_path)
    back = AttackResult.from_json(json.loads(json.dumps(r.to_json())))
    assert back.to_json() == r.to_json()
    assert back.request == r.request and r.request["settings"]["steps"] == r.settings["steps"]


def test_grid_resumes_only_matching_points(tmp_path, builds):
    agent = tiny_agent("mlp", seed=1)
    first = run_attack(agent, "mad", episodes=2, seed=7, grid=GRID, out_dir=tmp_path)
    assert len(builds) == 2
    for i in range(2):
        saved = json.loads((tmp_path / f"grid{i:03d}" / "attack.json").read_text())
        assert saved["request"]["settings"]["steps"] == GRID[i]["steps"]
        assert saved["request"]["agent_digest"] == agent_digest(agent)

    again = run_attack(agent, "mad", episodes=2, seed=7, grid=GRID, out_dir=tmp_path,
                       resume=True)
    assert len(builds) == 2  # nothing trained or evaluated again
    assert again.episodes == first.episodes and again.grid == first.grid
    assert again.seconds == pytest.approx(first.seconds) and first.seconds > 0  # the run's time

    # one point's file lost: only that point runs again, and gives the same numbers
    (tmp_path / "grid001" / "attack.json").unlink()
    third = run_attack(agent, "mad", episodes=2, seed=7, grid=GRID, out_dir=tmp_path,
                       resume=True)
    assert builds[2:] == [("mad", GRID[1])]
    assert third.grid == first.grid

    # another request in the same folder is never taken for the saved one, nor written over it:
    # it is refused before any work, naming what differs
    before = {p: p.read_bytes() for p in tmp_path.rglob("attack.json")}
    for kw, what in (({"episodes": 3, "seed": 7}, "episodes"), ({"episodes": 2, "seed": 8}, "seed"),
                     ({"episodes": 2, "seed": 7, "eps": 0.2}, "eps")):
        n = len(builds)
        with pytest.raises(ValueError, match=f"another request .*differs in {what}"):
            run_attack(agent, "mad", grid=GRID, out_dir=tmp_path, resume=True, **kw)
        assert len(builds) == n, kw
    with pytest.raises(ValueError, match="agent_digest"):  # another agent
        run_attack(tiny_agent("mlp", seed=2), "mad", episodes=2, seed=7, grid=GRID,
                   out_dir=tmp_path, resume=True)
    assert {p: p.read_bytes() for p in tmp_path.rglob("attack.json")} == before


def test_damaged_file_runs_again(tmp_path, builds):
    agent = tiny_agent("mlp", seed=1)
    run_attack(agent, "critic", episodes=2, seed=7, out_dir=tmp_path)
    (tmp_path / "attack.json").write_text("{not json")
    said = []
    r = run_attack(agent, "critic", episodes=2, seed=7, out_dir=tmp_path, resume=True,
                   log=said.append)
    assert len(builds) == 2 and len(r.episodes) == 2
    assert any("unreadable" in m for m in said)
    with pytest.raises(ValueError, match="out_dir"):
        run_attack(agent, "critic", episodes=2, resume=True)


def test_suite_and_cli_resume(tmp_path, builds, capsys):
    agent = tiny_agent("mlp", seed=3)
    first = run_attack_suite(agent, "random,mad", episodes=2, seed=5, out_dir=tmp_path,
                             resume=True)
    assert [b[0] for b in builds] == ["random", "mad"]
    again = run_attack_suite(agent, "random,mad", episodes=2, seed=5, out_dir=tmp_path,
                             resume=True)
    assert len(builds) == 2
    assert {k: v.episodes for k, v in again.attacks.items()} == \
        {k: v.episodes for k, v in first.attacks.items()}

    (tmp_path / "agent").mkdir()
    save_agent(agent, tmp_path / "agent" / "agent.pt")
    argv = ["--agent", str(tmp_path / "agent"), "--attack", "mad", "--episodes", "2",
            "--set", "steps=2", "--no-natural", "--out", str(tmp_path / "cli")]
    assert attack_main(argv) == 0
    d1 = json.loads((tmp_path / "cli" / "attack.json").read_text())
    n = len(builds)
    assert attack_main(argv + ["--resume"]) == 0
    assert len(builds) == n
    d2 = json.loads((tmp_path / "cli" / "attack.json").read_text())
    assert d2["episodes"] == d1["episodes"] and d2["request"] == d1["request"]
    assert "resumed" in capsys.readouterr().err
