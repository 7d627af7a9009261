"""paper_figs/tables.py and paper_figs/kappa_sweep.py on hand-made and toy-sweep summaries."""

import json
import sys
from pathlib import Path

import pytest

from samdp.deep.sweep.backends import InlineBackend
from samdp.deep.sweep.runner import run_sweep
from samdp.deep.sweep.spec_parse import load_spec

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "paper_figs"))
import kappa_sweep  # noqa: E402
import tables  # noqa: E402


def att(mean, std=1.0):
    return {"mean": mean, "std": std, "min": mean - 1, "max": mean + 1, "episodes": 5}


def setup(env, method, natural, attacks, selected=True, missing=()):
    best = min(attacks, key=lambda a: attacks[a]["mean"]) if attacks else None
    return {"setup": f"{env}/{method}", "env": env, "method": method, "grid_point": {},
            "eps": 0.075, "agents": [{}] * 3, "n_agents": 3, "obs_dim": 11,
            "selected": {"id": "x", "seed": 0} if selected else None,
            "natural": att(natural) if selected else None, "attacks": attacks,
            "best_attack": None if best is None else {"attack": best, **attacks[best]},
            "versions": {"gymnasium": "1.4.0", "mujoco": "3.3"}, "missing": list(missing)}


@pytest.fixture
def hand_made(tmp_path):
    # numbers from the paper's Table 1, Hopper rows (for realism only; nothing is compared to them)
    s = {"kind": "deep", "setups": [
        setup("Hopper-v5", "ppo", 3167, {"critic": att(1464, 523), "random": att(2101, 793),
                                         "rs": att(794, 238), "optimal": att(636, 9)}),
        setup("Hopper-v5", "sa-ppo", 3705, {"critic": att(3789, 15), "random": att(2710, 801),
                                            "rs": att(1130, 42), "optimal": att(1076, 791)}),
        setup("Hopper-v5", "atla-ppo-lstm", 0, {}, selected=False,
              missing=["agent seed 0 not trained (abc)"]),
    ], "trials": {"total": 10, "missing": 2}}
    (tmp_path / "summary.json").write_text(json.dumps(s))
    return tmp_path


def test_table1_bolds_the_lowest_attack_of_each_row(hand_made):
    setups, notes = tables.load_setups([hand_made])
    t = tables.table1(setups)
    assert t.header[3:] == ("Natural", "Critic", "Random", "RS", "\u201cOptimal\u201d")
    bold = [[c["value"] for c in r if c["bold"]] for r in t.rows]
    assert bold == [[(636.0, 9.0)], [(1076.0, 791.0)], []]
    md = tables.to_markdown(t)
    assert "| Hopper-v5 | 0.075 | PPO (vanilla) | 3167 ± 1 | 1464 ± 523 | 2101 ± 793 | " \
           "794 ± 238 | **636 ± 9** |" in md
    assert "**1076 ± 791**" in md and md.count("**") == 4
    assert "Hopper-v5/atla-ppo-lstm: agent seed 0 not trained" in md
    assert "no selected agent" in md and "n/a" in md
    assert "gymnasium 1.4.0" in t.caption and "-v2" in t.caption
    tex = tables.to_latex(t)
    assert r"\textbf{636$\pm$9}" in tex and tex.count(r"\textbf") == 2
    assert notes == []  # unfinished work is noted per setup (above), not per directory
    assert "of the 3 agent(s) trained per setup" in t.caption
    timed = {**setups[0], "agents": [{"seed": 0, "train_time_s": 60.0}, {"seed": 1}]}
    times = tables.table_times([timed])
    assert times.rows[0][2]["text"] == "0: 1.0, 1: n/a"
    assert times.notes == (f"training time n/a: {timed['setup']} seed 1 (no training log was "
                           f"there when the sweep's results were summarised)",)
    one = {**setups[0], "n_agents": 1}
    assert "of the 1 or 3 agent(s) trained per setup" in tables.table1([one, *setups]).caption


def test_skipped_memory_attack_cell_names_its_equivalent():
    mlp = setup("Hopper-v5", "ppo", 3000, {"paad": att(400)})
    mlp["skipped"] = {"paad-memory": "equals paad on an agent without memory"}
    lstm = setup("Hopper-v5", "ppo-lstm", 3100, {"paad": att(1900), "paad-memory": att(1000)})
    t = tables.table1([mlp, lstm])
    md = tables.to_markdown(t)
    assert "| **400 ± 1** | = PA-AD |" in md and "| 1900 ± 1 | **1000 ± 1** |" in md


def test_table2_bolds_the_most_robust_method_per_env(hand_made):
    setups, _ = tables.load_setups([hand_made])
    t = tables.table2(setups)
    rows = {r[3]["text"]: r for r in t.rows}
    sa = rows["SA-PPO"]
    assert sa[3]["bold"] and sa[5]["bold"] and sa[5]["value"] == (1076.0, 791.0)
    assert sa[6]["text"] == "\u201cOptimal\u201d" and sa[1]["text"] == "11"
    assert not any(c["bold"] for c in rows["PPO (vanilla)"])
    md = tables.to_markdown(t)
    assert "| **SA-PPO** | 3705 ± 1 | **1076 ± 791** |" in md
    assert r"\textbf{SA-PPO}" in tables.to_latex(t)


def test_table2_bolds_nothing_in_an_env_with_one_measured_method():
    lone = setup("Walker2d-v5", "ppo", 4000, {"random": att(19)})
    empty = setup("Walker2d-v5", "sa-ppo", 0, {}, selected=False)
    pair = [setup("Ant-v5", "ppo", 3000, {"random": att(-600)}),
            setup("Ant-v5", "sa-ppo", 3000, {"random": att(900)})]
    rows = {(r[0]["text"], r[3]["text"]): r for r in tables.table2([lone, empty, *pair]).rows}
    assert not any(c["bold"] for r in rows.values() if r[0]["text"] == "Walker2d-v5" for c in r)
    assert rows[("Ant-v5", "SA-PPO")][5]["bold"]
    assert not rows[("Ant-v5", "PPO (vanilla)")][5]["bold"]


def test_table2_gives_an_untrained_row_its_envs_state_dimension():
    trained = setup("Walker2d-v5", "ppo", 4000, {"random": att(3000)})
    trained["obs_dim"] = 17
    untrained = setup("Walker2d-v5", "sa-ppo", 0, {}, selected=False)
    untrained["obs_dim"] = None
    other_env = setup("Ant-v5", "ppo", 0, {}, selected=False)
    other_env["obs_dim"] = None
    rows = {(r[0]["text"], r[3]["text"]): r for r in tables.table2([trained, untrained,
                                                                     other_env]).rows}
    assert rows[("Walker2d-v5", "SA-PPO")][1]["text"] == "17"
    assert rows[("Ant-v5", "PPO (vanilla)")][1]["text"] == "n/a"  # no row of Ant has one


def test_tables_from_a_toy_sweep(tmp_path, capsys):
    out = tmp_path / "sweep"
    res = run_sweep(load_spec(REPO / "tests" / "deep" / "specs" / "toy.yaml"), out, InlineBackend(),
                    progress=False)
    assert res.complete
    assert tables.main([str(out), "--out-dir", str(tmp_path / "t")]) == 0
    md = (tmp_path / "t" / "table1.md").read_text()
    assert md.startswith("TOY DATA")
    summary = json.loads((out / "summary.json").read_text())
    t = tables.table1(tables.load_setups([out])[0])
    assert len(t.rows) == len(summary["setups"]) == 8
    for row, s in zip(t.rows, summary["setups"], strict=True):
        bold = [c["value"][0] for c in row if c["bold"]]
        assert bold == [min(a["mean"] for a in s["attacks"].values())]  # brute force
    t2 = tables.table2(tables.load_setups([out])[0])
    for env in ("Hopper-v5", "Walker2d-v5"):
        ss = [s for s in summary["setups"] if s["env"] == env]
        most = max(ss, key=lambda s: s["best_attack"]["mean"])
        bold = [r[3]["text"] for r in t2.rows if r[0]["text"] == env and r[5]["bold"]]
        assert bold == [tables.method_label(most)]
    for f in ("table1.md", "table1.tex", "table2.md", "table2.tex", "times.md", "runs.md"):
        assert (tmp_path / "t" / f).stat().st_size > 0
    assert "## Table 2" in capsys.readouterr().out


def test_runs_table_lists_every_trial_of_an_attack_on_the_selected_agent(tmp_path):
    out = tmp_path / "sweep"
    assert run_sweep(load_spec(REPO / "tests" / "deep" / "specs" / "toy.yaml"), out,
                     InlineBackend(), progress=False).complete
    setups = tables.load_setups([out])[0]
    lines = [json.loads(x) for x in (out / "results.jsonl").read_text().splitlines()]
    t = tables.table_runs(setups, tables.attack_runs(tables.sweep_records([out]), setups))
    assert t.header == ("Env.", "Method", "Attack", "Trials", "Strongest", "Gap")
    rows = {(r[0]["text"], r[1]["text"], r[2]["text"]): r for r in t.rows}
    for s in setups:
        sel = s["selected"]["id"]
        for name, n_trials in (("rs", 4), ("optimal", 2)):  # the toy spec's grids
            means = [x["result"]["attack"]["mean"] for x in lines
                     if x["params"]["type"] == "attack" and x["params"]["agent"] == sel
                     and x["params"]["attack"] == name]
            assert len(means) == n_trials
            r = rows[(s["env"], tables.method_label(s), tables.attack_label(name))]
            assert r[3]["text"].count(";") == n_trials - 1
            assert r[4]["value"][0] == min(means) == s["attacks"][name]["mean"]
            assert r[5]["text"] == f"{max(means) - min(means):.0f}"
        opt = rows[(s["env"], tables.method_label(s), tables.attack_label("optimal"))]
        assert opt[3]["text"].startswith("policy_lr=0.0001: ")
    assert len(t.rows) == 2 * len(setups)  # single-trial attacks (random, paad, ...) have no row


def test_a_setup_shared_by_two_sweeps_comes_from_the_one_with_data(tmp_path):
    full = {"kind": "deep", "setups": [setup("Hopper-v5", "ppo", 3167, {"rs": att(794)})]}
    empty = {"kind": "deep", "setups": [
        setup("Hopper-v5", "ppo", 0, {}, selected=False, missing=["agent seed 0 not trained"]),
        setup("Hopper-v5", "wocar-ppo", 3000, {"rs": att(2000)})]}
    newer = {"kind": "deep", "setups": [setup("Hopper-v5", "ppo", 3500, {"rs": att(900)})]}
    for name, s in (("a", full), ("b", empty), ("c", newer)):
        (tmp_path / name).mkdir()
        (tmp_path / name / "summary.json").write_text(json.dumps(s))
    got = {s["method"]: s["natural"] for s in tables.load_setups([tmp_path / "a",
                                                                  tmp_path / "b"])[0]}
    assert got["ppo"]["mean"] == 3167 and got["wocar-ppo"]["mean"] == 3000
    got = {s["method"]: s["natural"] for s in tables.load_setups(
        [tmp_path / d for d in ("a", "b", "c")])[0]}
    assert got["ppo"]["mean"] == 3500  # of two with data, the later
    folders = tables.setup_folders([tmp_path / d for d in ("a", "b", "c")])
    assert folders["Hopper-v5/ppo"][1] == tmp_path / "c"  # the folder a shipped agent is read from
    assert folders["Hopper-v5/wocar-ppo"][1] == tmp_path / "b"


def test_rows_follow_the_papers_env_order_and_an_untrained_setup_is_one_note(tmp_path):
    empty = setup("Ant-v5", "wocar-ppo", 0, {}, selected=False,
                  missing=[f"agent seed {k} not trained" for k in range(3)])
    empty["agents"] = []
    s = {"kind": "deep", "setups": [setup(e, "ppo", 1000, {"rs": att(10)}) for e in
                                    ("HalfCheetah-v5", "Ant-v5", "Walker2d-v5", "Hopper-v5")]
         + [empty]}
    (tmp_path / "summary.json").write_text(json.dumps(s))
    setups = tables.load_setups([tmp_path])[0]
    assert [x["env"] for x in setups] == ["Hopper-v5", "Walker2d-v5", "HalfCheetah-v5",
                                          "Ant-v5", "Ant-v5"]
    assert tables.table1(setups).notes == (
        "Ant-v5/wocar-ppo: no agent trained yet (3 planned), the row is empty",)


def test_a_row_measured_under_two_simulators_is_named_in_the_notes():
    mixed = setup("Hopper-v5", "ppo", 3000, {"rs": att(900)})
    mixed["mixed_versions"] = [{"mujoco": "4.2.0"}, {"mujoco": "4.0.1"}]
    clean = {**setup("Hopper-v5", "sa-ppo", 3000, {"rs": att(900)}), "mixed_versions": []}
    notes = tables.table1([mixed, clean]).notes
    assert notes == ("Hopper-v5/ppo: results measured under different package versions "
                     "(mujoco 4.2.0; mujoco 4.0.1): not comparable within the row "
                     "(python -m samdp.deep.sweep.remeasure)",)


def test_run_times_table_gives_minutes_per_agent_and_attack():
    s = setup("Walker2d-v5", "ppo", 4000, {"rs": {**att(800), "elapsed_s": 300.0},
                                          "optimal": {**att(700), "elapsed_s": 1530.0}})
    s["agents"] = [{"seed": 1, "train_time_s": 6600.0}, {"seed": 0, "train_time_s": None}]
    s["skipped"] = {"paad-memory": "equals paad on an agent without memory"}
    t = tables.table_times([s])
    assert t.header[:3] == ("Env.", "Method", "Training, per agent (seed: min)")
    row = {h: c["text"] for h, c in zip(t.header, t.rows[0], strict=True)}
    assert row["Training, per agent (seed: min)"] == "0: n/a, 1: 110.0"
    assert row["RS"] == "5.0" and row[tables.attack_label("optimal")] == "25.5"


def test_a_missing_training_time_is_taken_from_the_shipped_agents_log(tmp_path):
    shipped = tmp_path / "pretrained" / "walker2d-ppo"
    shipped.mkdir(parents=True)
    (shipped / "source.json").write_text(json.dumps({"setup": "Walker2d-v5/ppo", "trial": "t0"}))
    (shipped / "log.csv").write_text("iteration,steps,time_s\n1,2048,30.0\n2,4096,240.0\n")
    (tmp_path / "pretrained" / "unlogged").mkdir()  # a shipped agent without a log adds nothing
    (tmp_path / "pretrained" / "unlogged" / "source.json").write_text(
        json.dumps({"setup": "Walker2d-v5/ppo", "trial": "t9"}))
    times = tables.shipped_training_times(tmp_path / "pretrained")
    assert times == {"t0": (240.0, "walker2d-ppo")}
    s = setup("Walker2d-v5", "ppo", 4000, {"rs": att(800)})
    s["agents"] = [{"id": "t0", "seed": 0}, {"id": "t1", "seed": 1, "train_time_s": 600.0},
                   {"id": "t2", "seed": 2}]
    t = tables.table_times([s], shipped=times)
    assert t.rows[0][2]["text"] == "0: 4.0*, 1: 10.0, 2: n/a"
    assert "marked * are those of the shipped agent's log" in t.caption
    assert "`pretrained:walker2d-ppo`" in t.caption
    assert len(t.notes) == 1 and t.notes[0].startswith("training time n/a: Walker2d-v5/ppo seed 2 ")
    # a time the summary has is kept, even where the agent is shipped
    s["agents"][0]["train_time_s"] = 120.0
    kept = tables.table_times([s], shipped=times)
    assert kept.rows[0][2]["text"].startswith("0: 2.0,") and "marked *" not in kept.caption


def test_tables_say_when_there_is_no_data(tmp_path, capsys):
    assert tables.main([str(tmp_path / "nothing")]) == 1
    assert "no summary.json" in capsys.readouterr().err


def test_kappa_figure_from_a_toy_sweep(tmp_path, capsys):
    spec = load_spec(REPO / "tests" / "deep" / "specs" / "toy_kappa.yaml")
    out = tmp_path / "k"
    assert run_sweep(spec, out, InlineBackend(), progress=False).complete
    pts, env = kappa_sweep.kappa_points(tables.load_setups([out])[0], None, "sa-ppo")
    assert env == "Hopper-v5"
    assert [p.kappa for p in pts] == [0.003, 0.01, 0.03, 0.1, 0.3, 1.0]
    summary = json.loads((out / "summary.json").read_text())
    by_k = {s["grid_point"]["kappa"]: s for s in summary["setups"]}
    for p in pts:
        assert p.natural[0] == by_k[p.kappa]["natural"]["mean"]
        assert p.worst[0] == by_k[p.kappa]["best_attack"]["mean"] <= p.natural[0] + 500
    fig = tmp_path / "fig" / "kappa.png"
    assert kappa_sweep.main([str(out), "--out", str(fig)]) == 0
    assert fig.stat().st_size > 10_000 and fig.with_suffix(".csv").exists()
    text = capsys.readouterr().out
    assert text.startswith("TOY DATA") and "| 0.3 | 3 |" in text
    # a reference method that is not in the sweep is reported missing, not silently dropped
    assert kappa_sweep.main([str(out), "--out", str(fig), "--reference", "atla-ppo-lstm-sa"]) == 0
    assert "missing: no atla-ppo-lstm-sa results on Hopper-v5" in capsys.readouterr().err
    assert kappa_sweep.main([str(out), "--method", "ppo", "--out", str(fig)]) == 1
    assert "no data" in capsys.readouterr().err


def test_published_numbers_are_the_papers():
    """Every mean +- std of the ATLA paper's rows in published.json appears in the paper's
    LaTeX source (whitespace ignored), in the row of its method."""
    tex = REPO.parent / "shared" / "reference" / "atla-paper.tex"
    if not tex.exists():
        pytest.skip("the paper's source (../shared/reference/atla-paper.tex) is not beside the repo")
    flat = "".join(tex.read_text().split())
    rows = json.loads(tables.PUBLISHED.read_text())["rows"]
    paper = [r for r in rows if r["source"].startswith("ATLA Tab.")]
    assert len(paper) == 4 * 2 + 4 * 7
    for r in paper:
        cells = [r["natural"], *r.get("attacks", {}).values()]
        cells += [r["best_attack"]] if "best_attack" in r else []
        for c in cells:
            m, s = f"{c['mean']:g}", f"{c['std']:g}"
            assert f"{m}$\\pm${s}" in flat, (r, c)


def test_published_block_is_separate_and_sourced(tmp_path, capsys):
    t1, t2 = tables.published_tables()
    doc = json.loads(tables.PUBLISHED.read_text())
    assert {r["source"] for r in doc["rows"]} <= set(doc["sources"])
    assert all(r[0]["text"].endswith("-v2") for r in (*t1.rows, *t2.rows))
    assert "not directly comparable" in t1.caption
    for r in t1.rows:  # the lowest published attack of each row is the bold one
        vals = [c["value"][0] if c["value"] else float(c["text"]) for c in r[4:-1]
                if c["text"] != "n/a" or c["value"]]
        bold = [c["value"][0] if c["value"] else float(c["text"]) for c in r[4:-1] if c["bold"]]
        assert bold == [min(vals)]
    # with no directory, the sweeps shipped in paper_figs/ are read and the block follows them
    assert tables.shipped_sweeps()
    assert tables.main(["--out-dir", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert out.index("## Table 2") < out.index("## Published numbers")
    assert "WocaR-PPO" in (tmp_path / "published.md").read_text()
    assert tables.main(["--out-dir", str(tmp_path / "n"), "--no-published"]) == 0
    assert not (tmp_path / "n" / "published.md").exists()


def test_worst_case_figure_data_pairs_each_measured_setup_with_its_published_worst_cases(
        hand_made, tmp_path):
    import worst_case

    setups, _ = tables.load_setups([hand_made])
    wocar = setup("Hopper-v5", "wocar-ppo", 3600, {"paad": att(500, 6)})
    data = worst_case.worst_case_data([*setups, wocar])
    assert list(data) == ["Hopper-v5"]
    bars = {b["method"]: b for b in data["Hopper-v5"]}
    assert set(bars) == {"ppo", "sa-ppo", "wocar-ppo"}  # the unselected setup has no bar
    assert bars["ppo"]["worst"] == [636.0, 9.0] and bars["ppo"]["attack"] == "optimal"
    assert bars["ppo"]["natural"] == [3167.0, 1.0]
    pub = {p["source"]: p["mean"] for p in bars["ppo"]["published"]}
    assert pub["ATLA Tab. 2"] == 636  # Hopper-v2 rows sit beside Hopper-v5
    assert bars["wocar-ppo"]["published"] == [{"source": "WocaR Tab. 1", "mean": 2500.0}]  # range
    png = worst_case.plot_worst_case(data, tmp_path / "f" / "w.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(ValueError, match="nothing to plot"):
        worst_case.plot_worst_case({}, tmp_path / "x.png")
    assert worst_case.main([str(tmp_path / "nothing"), "--out", str(tmp_path / "n.png")]) == 1
    assert worst_case.main([str(hand_made), "--out", str(tmp_path / "m.png")]) == 0
    assert json.loads((tmp_path / "m.json").read_text()).keys() == {"Hopper-v5"}


def test_comparison_table_sets_ours_beside_the_paper_and_the_best_published(hand_made):
    setups, _ = tables.load_setups([hand_made])
    t = tables.comparison_table(setups)
    (row,) = t.rows
    text = [c["text"] for c in row]
    assert text[0] == "Hopper-v5"
    assert row[1]["value"] == (3167.0, 1.0) and text[2] == "3167"  # ATLA Tab. 2's PPO
    assert row[3]["value"] == (636.0, 9.0) and text[4] == "636"
    assert text[5] == "SA-PPO" and row[6]["value"] == (1076.0, 791.0)  # the higher worst case
    assert text[7] == "2400 (WocaR-PPO, WocaR Tab. 1)"  # WocaR's 2400-2600, by its lower end


def test_a_training_grid_setting_in_a_method_label_is_explained_in_the_caption():
    plain = setup("Hopper-v5", "wocar-ppo", 3600, {"rs": att(1400)})
    boxed = {**setup("Hopper-v5", "wocar-ppo", 1500, {"rs": att(900)}),
             "grid_point": {"wocar_eps": -1.0}, "setup": "Hopper-v5/wocar-ppo[wocar_eps=-1.0]"}
    for make in (tables.table1, tables.table2):
        t = make([plain, boxed])
        labels = [c["text"] for row in t.rows for c in row]
        assert "WocaR-PPO [wocar_eps=-1.0]" in labels
        assert t.caption.count("wocar_eps (WocaR-PPO): l_inf radius") == 1
        assert "Negative: attack_eps" in t.caption
        assert "Settings in brackets" not in make([plain]).caption
    toy = {**setup("Hopper-v5", "toy-method", 1, {"rs": att(1)}), "grid_point": {"k": 1}}
    assert tables.grid_notes([toy]) == []  # an unregistered method: nothing to explain
