"""paper_figs/head_to_head.py: released agents beside ours, from hand-made sweep summaries."""

import json
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "paper_figs"))
import head_to_head as hh  # noqa: E402


def att(mean):
    return {"mean": mean, "std": 1.0, "min": mean - 1, "max": mean + 1, "episodes": 50}


def setup(env, method, natural, attacks, selected=True, missing=()):
    return {"setup": f"{env}/{method}", "env": env, "method": method, "grid_point": {},
            "eps": 0.075, "agents": [{}], "n_agents": 1,
            "selected": {"id": "x", "seed": 0} if selected else None,
            "natural": att(natural) if selected else None, "attacks": attacks,
            "best_attack": None, "missing": list(missing)}


def test_worst_and_paper_suite_are_taken_over_the_right_attacks():
    e = hh.entry(att(3000), {"random": att(2500), "paad": att(900), "rs": att(1200)})
    assert (e["worst"], e["worst_attack"], e["worst_paper_suite"]) == (900, "paad", 1200)
    e = hh.entry(att(3000), {"paad": att(900), hh.AUTHORS_ADVERSARY: att(1500)})
    assert e["worst_paper_suite"] == 1500  # the authors' adversary is one of the paper's attacks
    assert hh.entry(None, {})["worst"] is None


def test_published_numbers_prefer_the_released_files_own_measurement():
    assert hh.published_numbers("atla/SAPPO/model-sappo-convex-hopper", "Hopper-v5")[:2] == (
        3705, 1076)  # the ATLA README's SA-PPO Hopper median agent
    nat, worst, source = hh.published_numbers("wocar/wocar_hopper", "Hopper-v5")
    assert (nat, worst) == (3624, 2642) and "released file" in source
    assert hh.published_numbers("atla/ATLA-PPO/model-atla-ppo-ant", "Ant-v5")[2] == "ATLA Tab. 2"
    assert hh.published_numbers("pa-atla/pa_atla_walker", "Walker2d-v5") == (None, None, None)


def test_released_entries_hold_the_authors_adversary_and_the_v2_model(tmp_path):
    key = "atla/SAPPO/model-sappo-convex-walker"
    sweep = tmp_path / "published_agents"
    sweep.mkdir()
    setups = [setup("Walker2d-v5", f"published:{key}", 3000, {"mad": att(2000), "paad": att(800)}),
              setup("v2model/Walker2d-v5", f"published:{key}", 4200, {"mad": att(3500)}),
              setup("Hopper-v5", "published:wocar/wocar_hopper", 3600, {}, missing=["rs"])]
    setups[2].update(selected=None, natural=None, agents=[{"natural": att(3600), "attacks": {
        "mad": att(3100)}}])  # attacks under way: the agent's own numbers so far
    (sweep / "summary.json").write_text(json.dumps({"kind": "deep", "setups": setups}))
    (tmp_path / "authors_adversary.json").write_text(json.dumps(
        {f"Walker2d-v5/{key}": {"attack": att(600)}}))
    rel = hh.released_entries(tmp_path)
    w = rel["Walker2d-v5"][key]
    assert (w["method"], w["natural"], w["worst"], w["worst_attack"]) == (
        "sa-ppo", 3000, 600, hh.AUTHORS_ADVERSARY)
    assert w["published_worst"] == 2908 and w["on_v2_model"]["natural"] == 4200
    assert "v2model/Walker2d-v5" not in rel  # a column of the -v5 row, not an environment
    wocar = rel["Hopper-v5"]["wocar/wocar_hopper"]
    assert (wocar["missing"], wocar["natural"], wocar["worst"]) == (["rs"], 3600, 3100)

    ours = hh.our_entries([setup("Walker2d-v5", "sa-ppo", 4500, {"mad": att(3549)}),
                           setup("Walker2d-v5", "ppo", 4400, {}, selected=False)])
    data = hh.head_to_head(rel, ours)
    assert list(data) == ["Hopper-v5", "Walker2d-v5"]  # the paper's order
    t = hh.env_table("Walker2d-v5", data["Walker2d-v5"])
    (released_row, ours_row) = t.rows
    assert released_row[1]["text"] == f"released `{key}`" and ours_row[1]["text"].startswith("ours")
    assert [released_row[7]["text"], ours_row[7]["text"]] == ["600", "3549"]
    assert released_row[5]["text"] == "4200"  # natural on the -v2 model
    assert hh.plot(data, tmp_path / "h.png").stat().st_size > 1000


def test_a_released_agent_of_another_network_than_our_method_is_noted(tmp_path):
    """A released file's method is its folder's, in the variant of the file's network where one
    is registered: the released PA-ATLA-PPO HalfCheetah agent is an LSTM agent, so its row is
    pa-atla-ppo-lstm-sa's. The WocaR-PPO HalfCheetah agent is an LSTM agent too, where our
    wocar-ppo trains an MLP one: the entry names its network (the sweep's agent record) and the
    table says so."""
    sweep = tmp_path / "published_agents"
    sweep.mkdir()
    keys = ("pa-atla/pa_atla_halfcheetah", "atla/PPO/model-ppo-halfcheetah", "wocar/wocar_halfcheetah")
    setups = [setup("HalfCheetah-v5", f"published:{k}", 6000, {"rs": att(5000)}) for k in keys]
    (sweep / "summary.json").write_text(json.dumps({"kind": "deep", "setups": setups}))
    (sweep / "sweep.json").write_text(json.dumps({"spec": {"train": {"agents": [
        {"label": f"published:{k}", "network": n} for k, n in zip(keys, ("lstm", "mlp", "lstm"),
                                                                   strict=True)]}}}))
    rel = hh.released_entries(tmp_path)["HalfCheetah-v5"]
    assert [rel[k]["network"] for k in keys] == ["lstm", "mlp", "lstm"]
    assert [rel[k]["method"] for k in keys] == ["pa-atla-ppo-lstm-sa", "ppo", "wocar-ppo"]
    notes = hh.env_table("HalfCheetah-v5", {"released": rel, "ours": {}}).notes
    assert [n for n in notes if "network" in n] == [
        f"{keys[2]}: the released agent is an LSTM agent, where our wocar-ppo trains an MLP "
        f"agent: its row compares the method's training, not one network"]


def test_the_shipped_head_to_head_matches_its_sources():
    """The committed head_to_head.json is what the committed results give (re-derived)."""
    f = hh.FOLDER / "head_to_head.json"
    if not f.exists():
        pytest.skip("no published head-to-head yet")
    import tables

    have = json.loads(f.read_text())
    ours, _ = tables.load_setups(tables.shipped_sweeps())
    want = hh.head_to_head(hh.released_entries(hh.FOLDER), hh.our_entries(ours))
    assert json.loads(json.dumps(want, sort_keys=True)) == have
