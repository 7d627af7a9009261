"""Ship a sweep setup's selected agent as ``pretrained:NAME`` (``samdp/deep/pretrained/NAME/``).

    python bench/campaign/ship_agent.py SWEEP_DIR SETUP NAME [--force]
    python bench/campaign/ship_agent.py bench/campaign/live/halfcheetah_v5 \\
        HalfCheetah-v5/atla-ppo-lstm-sa halfcheetah-atla-ppo-lstm-sa

Copies the run files of the agent the sweep selected for SETUP (its ``summary.json``; the trial
directory must still be there) — ``agent.pt``, ``config.json``, ``log.csv`` (shipped gzipped, as
``log.csv.gz``: the logs are most of a shipped folder's size) and, for an ATLA agent, its co-trained
``adversary.pt`` — and writes ``eval.json``: 50 deterministic episodes
with seeds 10000.. (:func:`samdp.deep.evaluate.natural_evaluation`, the protocol of every
shipped agent), and ``source.json`` (the setup and trial id: ``bench/campaign/robustness_table.py`` finds the
agent's row in the shipped sweep results by it). Add the agent's row to the first table of
``samdp/deep/pretrained/README.md`` by hand; its robustness row is written by
``python bench/campaign/robustness_table.py --write`` once the sweep's results are in
``paper_figs/`` (``python bench/campaign/lanes.py --publish``).
"""

from __future__ import annotations

import argparse
import gzip
import json
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
#: run files a shipped agent keeps as they are (the ones present are copied)
FILES = ("agent.pt", "config.json", "adversary.pt")
#: run files a shipped agent keeps gzipped, as ``<name>.gz``
GZIPPED = ("log.csv",)
EVAL_EPISODES, EVAL_SEED = 50, 10_000


def write_gzipped(src: Path, dest: Path) -> None:
    """Write ``src`` gzipped to ``dest``, byte-identical for identical input (no name, mtime 0)."""
    with open(dest, "wb") as raw, gzip.GzipFile(filename="", mode="wb", fileobj=raw, mtime=0,
                                                 compresslevel=9) as gz:
        gz.write(src.read_bytes())


def ship(sweep_dir: Path, setup: str, name: str, force: bool = False) -> Path:
    """Copy the selected agent of ``setup`` into ``pretrained/name`` and evaluate it there."""
    from samdp.deep.agents.agent import PRETRAINED_DIR
    from samdp.deep.engine.threads import set_threads
    from samdp.deep.evaluate import natural_evaluation, write_evaluation

    summary = json.loads((Path(sweep_dir) / "summary.json").read_text())
    st = next((s for s in summary["setups"] if s["setup"] == setup), None)
    if st is None:
        raise ValueError(f"{sweep_dir} has no setup {setup!r}; it has "
                         f"{', '.join(s['setup'] for s in summary['setups'])}")
    if st["selected"] is None:
        raise ValueError(f"{setup}: no agent selected yet in {sweep_dir}")
    run = Path(sweep_dir) / "trials" / st["selected"]["id"] / "run"
    if not (run / "agent.pt").exists():
        done = Path(sweep_dir) / "trials" / st["selected"]["id"] / "done.json"
        absent = done.exists() and json.loads(done.read_text()).get("result", {}).get(
            "agent_absent")
        raise FileNotFoundError(
            f"{setup}: the selected agent (seed {st['selected']['seed']}, trial "
            f"{st['selected']['id']}) has no {run / 'agent.pt'}" + (
                ": it was adopted as a record without its agent file (adopt --records-only); "
                "supply it first (python -m samdp.deep.sweep.adopt SPEC --out SWEEP_DIR --run "
                "METHOD:SEED=RUN_DIR)" if absent else
                " (the trial directory is not there): nothing shipped"))
    dest = PRETRAINED_DIR / name
    if dest.exists() and not force:
        raise FileExistsError(f"{dest} exists (--force replaces it)")
    dest.mkdir(parents=True, exist_ok=True)
    for f in FILES:
        if (run / f).exists():
            shutil.copy2(run / f, dest / f)
    for f in GZIPPED:
        if (run / f).exists():
            write_gzipped(run / f, dest / f"{f}.gz")
    (dest / "source.json").write_text(json.dumps({"setup": setup, "trial": st["selected"]["id"]},
                                                  indent=1) + "\n")
    set_threads(1)
    _, record = natural_evaluation(str(dest), EVAL_EPISODES, EVAL_SEED)
    record["agent"] = str(dest.relative_to(ROOT))  # as the other shipped eval.json files say
    if force:  # --force replaces the shipped agent in place (tracked by git), as the copies do
        (dest / "eval.json").unlink(missing_ok=True)
    write_evaluation(dest / "eval.json", record)
    return dest


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("sweep_dir", type=Path)
    p.add_argument("setup", help="ENV/METHOD, as in the sweep's summary")
    p.add_argument("name", help="the pretrained name, e.g. halfcheetah-atla-ppo-lstm-sa")
    p.add_argument("--force", action="store_true", help="replace an existing folder")
    args = p.parse_args(argv)
    try:
        dest = ship(args.sweep_dir, args.setup, args.name, args.force)
    except (ValueError, FileExistsError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    ev = json.loads((dest / "eval.json").read_text())
    print(f"{dest}: natural {ev['mean']:.0f} +- {ev['std']:.0f} over {ev['episodes']} episodes "
          f"(seeds {EVAL_SEED}..)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
