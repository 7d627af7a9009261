"""Every headline figure is stated by one rule, the worst case over the full suite of the shipped
sweep results: each ``pretrained:NAME WORST (PUBLISHED)`` in the README's list of the most robust
agents, each row of the headline table of ``bench/RESULTS.md`` (its last "Headline figures"
section), and the worst cases of ``samdp/deep/pretrained/README.md`` (its generated robustness
table, the only table there with a worst-case column), each checked against the sweep setup its
agent comes from."""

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
    published = [r for r in json.loads(tables.PUBLISHED.read_text())["rows"]
                 if r["source"] == "ATLA README"]
    for name, worst, pub in found:
        assert name in sources, f"README names pretrained:{name}, which is not shipped"
        low = _full_suite_worst(name)  # over every attack of the suite
        assert worst == round(low), (f"README says {name} {worst}; the worst case over the full "
                                     f"suite is {low:.0f}")
        setup, _ = rt.find_setup(sources[name], tables.shipped_sweeps())
        fam = setup["env"].split("-")[0]
        row = next((r for r in published if r["env"].split("-")[0] == fam
                    and r["method"] == "atla-ppo-lstm-sa"), None)
        if row is None:
            pytest.fail(f"no published ATLA-PPO (LSTM) + SA row for {fam}")
        assert pub == round(row["best_attack"]["mean"]), (name, pub)


def _full_suite_worst(name: str) -> float:
    """The worst case over the full suite of the sweep setup that shipped agent ``name`` is."""
    rt = load_script("bench/campaign/robustness_table.py", "robustness_table")
    setup, _ = rt.find_setup(pretrained_sources()[name], tables.shipped_sweeps())
    assert setup["missing"] == [], f"{name}: its sweep setup is not finished: {setup['missing']}"
    return min(a["mean"] for a in setup["attacks"].values())


#: the section of bench/RESULTS.md that states the headline figures (the last one counts)
RESULTS_HEADLINE = "## Headline figures"


def markdown_tables(text: str) -> list[list[list[str]]]:
    """The markdown tables of ``text``: each a list of rows (header first, no separator row),
    each row its cells' text."""
    out, rows = [], []
    for line in [*text.splitlines(), ""]:
        if line.startswith("|"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if not all(set(c) <= set("-: ") for c in cells):
                rows.append(cells)
        elif rows:
            out.append(rows)
            rows = []
    return out


def results_headlines(text: str) -> list[tuple[str, int]]:
    """``(name, worst)`` of each ``pretrained:NAME`` row in the headline table of the last
    :data:`RESULTS_HEADLINE` section of ``text``: the column whose header starts with "worst case"."""
    start = text.rindex("\n" + RESULTS_HEADLINE)
    end = text.find("\n## ", start + 1)
    section = text[start:] if end < 0 else text[start:end]
    out = []
    for table in markdown_tables(section):
        cols = [i for i, h in enumerate(table[0]) if h.lower().startswith("worst case")]
        if not cols:
            continue
        for row in table[1:]:
            m = re.search(r"`pretrained:([\w-]+)`", " ".join(row))
            if m:
                out.append((m.group(1), int(re.match(r"-?\d+", row[cols[0]]).group())))
    return out


def test_the_readers_find_tables_and_the_last_headline_section():
    text = ("## Headline figures, old\n\n| env | agent | worst case |\n|---|---|---|\n"
            "| Hopper-v5 | `pretrained:a` | 10 (RS) |\n\n## Other\n\n| x |\n|---|\n| 1 |\n\n"
            "## Headline figures, new\n\n| env | agent | natural | worst case, full suite |\n"
            "| --- | --- | --- | --- |\n| Hopper-v5 | `pretrained:b` | 3000 | -7 (PA-AD) |\n")
    assert markdown_tables(text)[1] == [["x"], ["1"]]
    assert results_headlines(text) == [("b", -7)]


def test_results_headlines_are_the_readmes_and_the_worst_case_over_the_full_suite():
    found = results_headlines((REPO / "bench" / "RESULTS.md").read_text())
    readme = {name: worst for name, worst, _ in headlines((REPO / "README.md").read_text())}
    assert dict(found) == readme, "bench/RESULTS.md's headline table and the README's list differ"
    for name, worst in found:
        low = _full_suite_worst(name)
        assert worst == round(low), (f"bench/RESULTS.md says {name} {worst}; the worst case over "
                                     f"the full suite is {low:.0f}")


def test_the_pretrained_readme_states_worst_cases_in_its_generated_table_only():
    rt = load_script("bench/campaign/robustness_table.py", "robustness_table")
    text = (REPO / "samdp" / "deep" / "pretrained" / "README.md").read_text()
    generated = text[text.index(rt.BEGIN):text.index(rt.END)]
    outside = text.replace(generated, "")
    with_worst = [t[0] for t in markdown_tables(outside)
                  if any(h.lower().startswith("worst") for h in t[0])]
    assert with_worst == [], f"a table outside the generated one states worst cases: {with_worst}"
    # the generated table's worst column is checked against the sweeps in test_robustness_table.py
    assert any(h == "worst" for h in markdown_tables(generated)[0][0])
