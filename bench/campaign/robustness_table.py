"""The robustness table of the shipped agents that come from a benchmark sweep, from its results.

    python bench/campaign/robustness_table.py            # print the table
    python bench/campaign/robustness_table.py --write    # put it into samdp/deep/pretrained/README.md
    python bench/campaign/robustness_table.py --check    # exit 1 when the README's copy differs

A shipped agent made by ``bench/campaign/ship_agent.py`` names the sweep setup and trial it is
(``source.json``: ``{"setup": ENV/METHOD, "trial": ID}``). Its row is read from the shipped sweep
folder of ``paper_figs/`` whose ``summary.json`` selected that trial for that setup: the natural
return and each attack at its strongest setting (the summary's numbers: 50 deterministic episodes,
seeds 0..49), each learned attack with the return of every adversary training seed in brackets
(``results.jsonl``), the strongest attack in bold and the worst case last; in each environment
the name of the agent with the highest worst case is bold (``tables.most_robust_returns``, as
Table 2 bolds the most robust method). Each shipped agent is checked to be that trial's agent
(the weights' digest it recorded). The README holds the table between two marker lines and
nowhere else, so its numbers are those of the results.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
PAPER_FIGS = ROOT / "paper_figs"
sys.path.insert(0, str(PAPER_FIGS))
import tables  # noqa: E402  (paper_figs/tables.py: a folder of scripts, not a package)

from samdp.deep.agents.agent import PRETRAINED_DIR, pretrained_sources  # noqa: E402
from samdp.deep.sweep.records import read_results  # noqa: E402

BEGIN = ("<!-- robustness table: written by `python bench/campaign/robustness_table.py --write` "
         "from the shipped sweep results; not edited by hand -->")
END = "<!-- end of the robustness table -->"


def find_setup(source: dict[str, str], sweeps: list[Path]) -> tuple[dict[str, Any], Path]:
    """The summary setup ``source["setup"]`` of the tables (:func:`tables.setup_folders`: the
    last shipped sweep that selected an agent for it) and its folder; ValueError when no shipped
    sweep has that setup or the tables' agent for it is not trial ``source["trial"]``."""
    found = tables.setup_folders(sweeps).get(source["setup"])
    if found is None or (found[0].get("selected") or {}).get("id") is None:
        raise ValueError(f"no shipped sweep selected an agent for {source['setup']} "
                         f"(searched {', '.join(str(d) for d in sweeps) or 'nothing'})")
    st, d = found
    if st["selected"]["id"] != source["trial"]:
        raise ValueError(f"the tables take {source['setup']} from {d}, whose selected agent is "
                         f"trial {st['selected']['id']}, not the shipped trial {source['trial']}")
    return st, d


def seed_returns(sweep_dir: Path, setup: dict[str, Any],
                 records: dict[str, dict[str, Any]] | None = None
                 ) -> dict[str, dict[int, float]]:
    """``{attack: {adversary train_seed: mean return}}`` of the attack trials on the setup's
    selected agent (:func:`tables.attack_runs`; the lowest over any other parameter of the same
    seed, seed 0 for a trial without one), from ``records`` (the sweep's results, by trial id)
    where given, else read from ``sweep_dir``."""
    out: dict[str, dict[int, float]] = {}
    runs_of = tables.attack_runs(read_results(sweep_dir) if records is None else records,
                                 [setup])
    for attack, runs in runs_of.get(setup["setup"], {}).items():
        d = out.setdefault(attack, {})
        for r in runs:
            seed = int(r["params"].get("train_seed", 0))
            d[seed] = min(r["mean"], d.get(seed, r["mean"]))
    return out


def check_identity(agent_dir: Path, sweep_dir: Path, trial: str,
                   records: dict[str, dict[str, Any]] | None = None) -> None:
    """ValueError unless the agent in ``agent_dir`` is the one training trial ``trial`` of
    ``sweep_dir`` recorded (its ``agent_digest``, a hash of the weights and normaliser); the
    sweep's results from ``records`` where given, else read from ``sweep_dir``."""
    from samdp.deep.agents.agent import agent_digest, load_agent

    rec = (read_results(sweep_dir) if records is None else records).get(trial)
    want = None if rec is None else rec["result"].get("agent_digest")
    have = agent_digest(load_agent(Path(agent_dir) / "agent.pt"))
    if want != have:
        raise ValueError(f"{agent_dir} is not the agent of trial {trial} in {sweep_dir} (agent "
                         f"digest {have}, the trial recorded {want})")


def robustness_table(pretrained: Path = PRETRAINED_DIR, paper_figs: Path = PAPER_FIGS) -> str:
    """The markdown table (header, rows) of every shipped agent with a ``source.json``; each
    agent is checked to be its trial's (:func:`check_identity`)."""
    sweeps = tables.shipped_sweeps(Path(paper_figs))
    rows = []
    for name, source in pretrained_sources(pretrained).items():
        st, d = find_setup(source, sweeps)
        records = read_results(d)
        check_identity(Path(pretrained) / name, d, source["trial"], records)
        rows.append((name, st, seed_returns(d, st, records)))
    if not rows:
        raise ValueError(f"no shipped agent in {pretrained} has a source.json")
    rows.sort(key=lambda r: (tables.setup_order(r[1]), r[0]))
    most = tables.most_robust_returns([st for _, st, _ in rows])
    cols = tables.attack_columns({a for _, st, _ in rows for a in st["attacks"]})
    head = ["name", "env (eps)", "natural", *[tables.attack_label(a) for a in cols], "worst"]
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for name, st, seeds in rows:
        best = st["best_attack"]
        top = best is not None and best["mean"] == most.get(st["env"])
        cells = [f"**`{name}`**" if top else f"`{name}`",
                 f"{st['env']} ({st['eps']:g})",
                 f"{st['natural']['mean']:.0f} ± {st['natural']['std']:.0f}"]
        for a in cols:
            att = st["attacks"].get(a)
            if att is None:
                cells.append(tables.absent_cell(st, a))
                continue
            is_best = best is not None and a == best["attack"]
            v = f"**{att['mean']:.0f} ± {att['std']:.0f}**" if is_best else f"{att['mean']:.0f}"
            if a in seeds and len(seeds[a]) > 1:
                v += " (" + " / ".join(f"{seeds[a][k]:.0f}" for k in sorted(seeds[a])) + ")"
            cells.append(v)
        cells.append("n/a" if best is None else
                     f"{best['mean']:.0f} ({tables.attack_label(best['attack'])})")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def readme_with_table(readme: str, table: str) -> str:
    """``readme`` with the text between the marker lines replaced by ``table``."""
    if readme.count(BEGIN) != 1 or readme.count(END) != 1 or readme.index(BEGIN) > readme.index(END):
        raise ValueError("the README needs exactly one pair of robustness-table marker lines")
    head, rest = readme.split(BEGIN)
    _, tail = rest.split(END)
    return f"{head}{BEGIN}\n{table}\n{END}{tail}"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    g = p.add_mutually_exclusive_group()
    g.add_argument("--write", action="store_true", help="write the table into the README")
    g.add_argument("--check", action="store_true", help="exit 1 when the README's table differs")
    args = p.parse_args(argv)
    table = robustness_table()
    if not (args.write or args.check):
        print(table)
        return 0
    readme_path = PRETRAINED_DIR / "README.md"
    readme = readme_path.read_text()
    new = readme_with_table(readme, table)
    if args.write:
        readme_path.write_text(new)
        print(f"wrote the table into {readme_path}", file=sys.stderr)
    elif args.check:
        if new != readme:
            print(f"{readme_path}: the robustness table differs from the shipped results "
                  f"(python bench/campaign/robustness_table.py --write)", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
