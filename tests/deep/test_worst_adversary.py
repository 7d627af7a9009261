"""A learned attack runs from its saved adversary without training (``adversary_file``), a file
trained for another attack, environment or eps is refused, and every shipped agent carries the
adversary of its strongest learned attack (``worst_adversary.pt``), which gives the recorded
returns again."""

from __future__ import annotations

import json

import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("gymnasium")

from test_attacks import D, tiny_agent  # noqa: E402  (pytest puts tests/deep on sys.path)

from samdp.deep.agents.agent import PRETRAINED, PRETRAINED_DIR, load_agent  # noqa: E402
from samdp.deep.workflows.attack_run import run_attack  # noqa: E402

TINY = {"num_steps": 64, "actor_steps": 2}
PIECE = {"optimal": "adversary.pt", "optimal-memory": "adversary.pt", "paad": "director.pt",
         "paad-memory": "director.pt"}


@pytest.mark.parametrize("name,kind", [("optimal", "mlp"), ("paad", "mlp"),
                                       ("optimal-memory", "lstm"), ("paad-memory", "lstm")])
def test_a_saved_adversary_gives_the_attacks_own_returns_without_training(name, kind, tmp_path):
    agent = tiny_agent(kind, seed=5)
    trained = run_attack(agent, name, episodes=2, seed=0, steps=128, natural=False,
                         overrides=TINY, out_dir=tmp_path / "run")
    again = run_attack(agent, name, episodes=2, seed=0, natural=False,
                       overrides={"adversary_file": str(tmp_path / "run" / PIECE[name]),
                                  "actor_steps": 2})
    assert again.episodes == trained.episodes
    assert again.settings.get("director_steps", again.settings.get("adversary_steps")) == 128


def test_an_adversary_trained_for_another_attack_env_or_eps_is_refused(tmp_path):
    mlp, lstm = tiny_agent("mlp", seed=5), tiny_agent("lstm", seed=5)
    for agent, name, out in ((mlp, "paad", "paad"), (lstm, "paad-memory", "mem")):
        run_attack(agent, name, episodes=1, seed=0, steps=64, natural=False, overrides=TINY,
                   out_dir=tmp_path / out)
    director, memory = tmp_path / "paad" / "director.pt", tmp_path / "mem" / "director.pt"
    cases = [
        (mlp, "optimal", {}, director, "a director"),  # a PA-AD director is no state adversary
        (lstm, "paad", {}, memory, "observe_memory=True"),  # paad-memory's director under paad
        (mlp, "paad", {"eps": 0.05}, director, "eps 0.075"),
        (tiny_agent("mlp", seed=5, env_id="Walker2d-v5", obs_dim=D), "paad", {"eps": 0.075},
         director, "env Hopper-v5"),
    ]
    for agent, name, kw, f, word in cases:
        with pytest.raises(ValueError, match=word):
            run_attack(agent, name, episodes=1, natural=False,
                       overrides={"adversary_file": str(f)}, **kw)


def shipped(name: str) -> tuple[dict, object]:
    d = PRETRAINED_DIR / name
    return json.loads((d / "worst_adversary.json").read_text()), load_agent(d / "agent.pt")


@pytest.mark.parametrize("name", PRETRAINED)
def test_every_shipped_agent_carries_its_worst_adversary(name):
    rec, agent = shipped(name)
    adversary = load_agent(PRETRAINED_DIR / name / "worst_adversary.pt")
    assert rec["agent"] == f"pretrained:{name}" and rec["env"] == agent.meta["env_id"]
    assert adversary.meta["victim_env_id"] == agent.meta["env_id"]
    assert adversary.meta["eps"] == pytest.approx(rec["eps"])
    state = rec["attack"].startswith("optimal")
    assert adversary.act_dim == (agent.obs_dim if state else agent.act_dim)
    assert adversary.obs_dim in (agent.obs_dim, agent.obs_dim + 2 * agent.arch["hidden"][0])
    assert (PRETRAINED_DIR / name / "worst_adversary.pt").stat().st_size < 400_000
    assert rec["mean"] == rec["reproduced"]["mean"] and len(rec["reproduced"]["returns"]) == 50
    if rec["kept"]:  # the sweep trial's own file gives the sweep's numbers
        assert rec["mean"] == rec["recorded"]["mean"] and rec["std"] == rec["recorded"]["std"]


def test_a_shipped_worst_adversary_gives_its_recorded_first_episodes():
    """``pretrained:NAME`` as ``adversary_file``: the adversary shipped beside the agent."""
    name = "walker2d-sa-ppo"  # an MLP PA-AD director: 2 Walker2d episodes in seconds
    rec, agent = shipped(name)
    first = rec["first_episodes"]
    res = run_attack(agent, rec["attack"], eps=rec["eps"], episodes=len(first["returns"]),
                     seed=first["seed"], natural=False,
                     overrides={"adversary_file": f"pretrained:{name}"})
    assert list(res.episodes) == first["returns"]
