"""paper_figs/seed_curves.py: each seed's numbers come from its sweep's summary and its own
training log, published or live, and the released agent's from the head-to-head results."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from conftest import load_script

sc = load_script("paper_figs/seed_curves.py", "seed_curves_under_test")
PANEL = sc.PANELS[0]
ITEM = next(it for its in sc.lanes.LANES.values() for it in its if it.out == PANEL.sweep)


def kept(root: Path, seed: int) -> Path:
    """Where PANEL's lane item keeps seed ``seed``'s run under ``root``."""
    return sc.lanes.run_dir(ITEM, seed, "sa-ppo", root / "bench" / "campaign")


def write_log(run: Path, returns: list[float]) -> None:
    run.mkdir(parents=True)
    with open(run / "log.csv", "w", newline="") as f:
        w = csv.DictWriter(f, ["iteration", "steps", "ep_return_100"])
        w.writeheader()
        for i, r in enumerate(returns):
            w.writerow({"iteration": i + 1, "steps": 2048 * (i + 1), "ep_return_100": r})


def agent(seed: int, natural: float, attacks: dict[str, float]) -> dict:
    return {"seed": seed, "id": f"id{seed}", "natural": {"mean": natural},
            "attacks": {k: {"mean": v} for k, v in attacks.items()}}


def make_root(tmp_path: Path, where: str) -> Path:
    """A repository root holding PANEL's sweep (in paper_figs/ or live/), 3 seeds, the runs of
    seeds 0-1 (seed 0 in the live trial where live, seed 1 kept in bench/campaign/), and the
    released agent in head_to_head.json."""
    folder = (tmp_path / "paper_figs" / PANEL.sweep if where == "published"
              else tmp_path / "bench" / "campaign" / "live" / PANEL.sweep)
    folder.mkdir(parents=True)
    setup = {"setup": "Hopper-v5/sa-ppo", "method": "sa-ppo", "selected": {"id": "id1"},
             "missing": ["agent seed 2: 8 learned trial(s) not finished"],
             "agents": [agent(2, 900.0, {"random": 800.0}), agent(3, 950.0, {}),
                        agent(0, 3000.0, {"random": 2500.0, "paad": 600.0, "rs": 1400.0}),
                        agent(1, 2000.0, {"rs": 1100.0, "optimal": 1200.0})]}
    (folder / "summary.json").write_text(json.dumps({"setups": [setup]}))
    if where == "live":
        write_log(folder / "trials" / "id0" / "run", [10.0, 20.0, 30.0])
    else:
        write_log(kept(tmp_path, 0), [10.0, 20.0, 30.0])
    write_log(kept(tmp_path, 1), [5.0, 7.0])
    h2h = tmp_path / sc.HEAD_TO_HEAD
    h2h.parent.mkdir(parents=True)
    h2h.write_text(json.dumps({"Hopper-v5": {"released": {PANEL.released: {
        "natural": 3438.0, "worst": 1081.0, "worst_attack": "rs", "published_worst": 1076}},
        "ours": {}}}))
    return tmp_path


@pytest.mark.parametrize("where", ["published", "live"])
def test_panel_numbers_come_from_the_summary_and_each_seeds_own_log(tmp_path, where):
    d = sc.panel_data(PANEL, make_root(tmp_path, where))
    assert d["from"].endswith(PANEL.sweep) and ("live" in d["from"]) == (where == "live")
    by_seed = {r["seed"]: r for r in d["seeds"]}
    assert [r["seed"] for r in d["seeds"]] == [0, 1, 2, 3]
    assert (by_seed[3]["worst"], by_seed[3]["worst_attack"]) == (None, None)
    assert (by_seed[0]["worst"], by_seed[0]["worst_attack"]) == (600.0, "paad")
    assert (by_seed[1]["worst"], by_seed[1]["worst_attack"]) == (1100.0, "rs")
    assert [r["selected"] for r in d["seeds"]] == [False, True, False, False]
    assert [r["complete"] for r in d["seeds"]] == [True, True, False, True]
    assert [r["not_run"] for r in d["seeds"]] == [["optimal"], ["paad", "random"],
                                                  ["optimal", "paad", "rs"],
                                                  ["optimal", "paad", "random", "rs"]]
    assert by_seed[0]["steps"] == [2048.0, 4096.0, 6144.0]
    assert by_seed[0]["train_return"] == [10.0, 20.0, 30.0]
    assert by_seed[1]["train_return"] == [5.0, 7.0] and by_seed[2]["steps"] == []
    assert by_seed[3]["steps"] == []
    assert d["released"] == {"file": PANEL.released, "natural": 3438.0, "worst": 1081.0,
                             "worst_attack": "rs"}


def test_a_published_sweep_is_read_before_its_live_folder(tmp_path):
    root = make_root(tmp_path, "live")
    assert sc.sweep_folder(PANEL.sweep, root).parts[-3:] == ("campaign", "live", PANEL.sweep)
    pub = root / "paper_figs" / PANEL.sweep
    pub.mkdir(parents=True)
    (pub / "summary.json").write_text("{}")
    assert sc.sweep_folder(PANEL.sweep, root) == pub
    assert sc.sweep_folder("no_such_sweep", root) is None


def test_a_sweep_of_several_setups_is_refused(tmp_path):
    with pytest.raises(ValueError, match="one setup"):
        sc.seed_rows({"setups": [{"setup": "a", "agents": []}, {"setup": "b", "agents": []}]})


def test_the_figure_and_its_json_are_written_and_a_rerun_changes_nothing(tmp_path, capsys):
    root = make_root(tmp_path, "published")
    out = tmp_path / "fig" / "seed_curves.png"
    assert sc.main(["--out", str(out)], root=root) == 0
    js = json.loads(out.with_suffix(".json").read_text())
    assert [p["sweep"] for p in js] == [PANEL.sweep]  # the other panels' sweeps are absent
    assert js[0]["seeds"][0]["train_return"] == [10.0, 30.0]  # every 10th iteration, and the last
    first = out.read_bytes()
    assert sc.main(["--out", str(out)], root=root) == 0
    assert out.read_bytes() == first
    assert "left out" in capsys.readouterr().out
