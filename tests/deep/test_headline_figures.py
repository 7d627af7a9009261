"""Every headline figure of the README is stated by one rule, the worst case over the full suite
of the shipped sweep results: each ``pretrained:NAME WORST (PUBLISHED)`` in the README's list of
the most robust agents is checked against the sweep setup its agent comes from."""

import json
import re
import sys
from pathlib import Path

import pytest
from conftest import load_script

from samdp.deep.agents.agent import pretrained_sources

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "paper_figs"))
import tables  # noqa: E402

#: "`pretrained:hopper-atla-ppo-lstm-sa` 1736 (1772)": our worst case, the published one
HEADLINE = re.compile(r"`pretrained:([\w-]+)` (-?\d+) \((-?\d+)\)")


def headlines(text: str) -> list[tuple[str, int, int]]:
    return [(m.group(1), int(m.group(2)), int(m.group(3))) for m in HEADLINE.finditer(text)]


def test_the_pattern_reads_a_headline_list():
    text = "shipped: `pretrained:a-b` 1736 (1772),\n`pretrained:c` -12 (5058)."
    assert headlines(text) == [("a-b", 1736, 1772), ("c", -12, 5058)]


def test_readme_headlines_are_the_worst_case_over_the_full_suite():
    rt = load_script("bench/campaign/robustness_table.py", "robustness_table")
    found = headlines((REPO / "README.md").read_text())
    assert len(found) >= 4  # one most robust agent per environment
    sources = pretrained_sources()
    sweeps = tables.shipped_sweeps()
    published = [r for r in json.loads(tables.PUBLISHED.read_text())["rows"]
                 if r["source"] == "ATLA README"]
    for name, worst, pub in found:
        assert name in sources, f"README names pretrained:{name}, which is not shipped"
        setup, sweep = rt.find_setup(sources[name], sweeps)
        attacks = setup["attacks"]
        assert setup["missing"] == [], f"{name}: its sweep setup is not finished: {setup['missing']}"
        low = min(a["mean"] for a in attacks.values())  # over every attack of the suite
        assert worst == round(low), (f"README says {name} {worst}; the worst case over the full "
                                     f"suite in {sweep.name} is {low:.0f}")
        fam = setup["env"].split("-")[0]
        row = next((r for r in published if r["env"].split("-")[0] == fam
                    and r["method"] == "atla-ppo-lstm-sa"), None)
        if row is None:
            pytest.fail(f"no published ATLA-PPO (LSTM) + SA row for {fam}")
        assert pub == round(row["best_attack"]["mean"]), (name, pub)
