"""bench/campaign/robustness_table.py: the pretrained README's robustness table is the shipped
sweep results' (checked against the repository's own README and agents)."""

import json
import shutil
from pathlib import Path

import pytest
from conftest import load_script

from samdp.deep.agents.agent import PRETRAINED_DIR, pretrained_sources

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def rt():
    return load_script("bench/campaign/robustness_table.py", "robustness_table")


def test_the_shipped_readme_table_is_the_shipped_results(rt):
    assert rt.main(["--check"]) == 0
    table = rt.robustness_table()
    sources = pretrained_sources()
    assert len(table.splitlines()) == 2 + len(sources) and len(sources) >= 1
    # every row's worst case is its sweep setup's best attack
    sweeps = rt.tables.shipped_sweeps(rt.PAPER_FIGS)
    for name, source in sources.items():
        st, _ = rt.find_setup(source, sweeps)
        row = next(r for r in table.splitlines()
                   if r.startswith((f"| `{name}` |", f"| **`{name}`** |")))
        assert row.endswith(f"| {st['best_attack']['mean']:.0f} "
                            f"({rt.tables.attack_label(st['best_attack']['attack'])}) |")
        # the name is bold exactly when no other shipped agent of its env has a higher worst case
        rivals = [rt.find_setup(o, sweeps)[0] for n, o in sources.items() if n != name]
        rivals = [r for r in rivals if r["env"] == st["env"]]
        top = all(r["best_attack"]["mean"] < st["best_attack"]["mean"] for r in rivals)
        assert row.startswith(f"| **`{name}`** |") == (top and bool(rivals)), name
        # each learned attack's bracket: the returns of its trials on the selected agent, by seed
        _, d = rt.find_setup(source, sweeps)
        lines = [json.loads(x) for x in (d / "results.jsonl").read_text().splitlines()]
        for attack in st["attacks"]:
            means = {x["params"]["params"]["train_seed"]: x["result"]["attack"]["mean"]
                     for x in lines if x["stage"] == "learned" and x["params"]["attack"] == attack
                     and x["params"]["agent"] == st["selected"]["id"]
                     and "train_seed" in x["params"]["params"]}
            if len(means) > 1:
                want = "(" + " / ".join(f"{means[k]:.0f}" for k in sorted(means)) + ")"
                assert want in row, (name, attack, want)


def test_an_edited_table_or_a_foreign_agent_is_caught(rt, tmp_path):
    readme = (PRETRAINED_DIR / "README.md").read_text()
    table = rt.robustness_table()
    assert rt.readme_with_table(readme, table) == readme
    edited = readme.replace(table.splitlines()[2], table.splitlines()[2].replace("|", "| 1", 1))
    assert edited != readme and rt.readme_with_table(edited, table) == readme  # --write mends it
    with pytest.raises(ValueError, match="exactly one pair"):
        rt.readme_with_table(readme.replace(rt.END, ""), table)
    sources = pretrained_sources()
    name, source = next(iter(sources.items()))
    sweeps = rt.tables.shipped_sweeps(rt.PAPER_FIGS)
    with pytest.raises(ValueError, match="not the shipped trial 0000000000000000"):
        rt.find_setup({**source, "trial": "0" * 16}, sweeps)
    with pytest.raises(ValueError, match="no shipped sweep selected an agent for Nowhere-v5/ppo"):
        rt.find_setup({**source, "setup": "Nowhere-v5/ppo"}, sweeps)
    _, d = rt.find_setup(source, sweeps)
    rt.check_identity(PRETRAINED_DIR / name, d, source["trial"])  # the right agent passes
    other = next(n for n in sources if n != name)
    with pytest.raises(ValueError, match="is not the agent of trial"):
        rt.check_identity(PRETRAINED_DIR / other, d, source["trial"])
    # an agent without source.json has no row; a source naming a missing trial is an error
    fake = tmp_path / "pretrained"
    shutil.copytree(PRETRAINED_DIR / name, fake / name)
    assert rt.robustness_table(fake).count("\n") == 2
    (fake / name / "source.json").write_text(json.dumps({**source, "trial": "1" * 16}))
    with pytest.raises(ValueError, match="not the shipped trial 1111111111111111"):
        rt.robustness_table(fake)
