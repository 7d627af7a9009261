"""Bring the training runs of a published lane item back from the repository's history.

A published item's live folder leaves the tree (``bench/campaign/live/README.md``), and with it
the training runs of its agents; an item that adopts the item's results to run more of its
attacks (``adopt_results`` and ``runs`` in ``bench/campaign/lanes.py``) needs those runs in
``bench/campaign/``. This finds each of the item's training trials, by id, in the last commit
that held ``bench/campaign/live/<folder>/trials/<id>/run/`` and writes that run's files to the
item's ``runs`` folder. A run already there is left as it is; a trial whose run the history
does not hold (an agent trained outside the campaign) is reported.

    python bench/campaign/restore_runs.py ITEM_OUT [ITEM_OUT ...]   # items named by their out
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import lanes  # noqa: E402  (bench/campaign/lanes.py)

ROOT = lanes.ROOT


def _git(*args: str, binary: bool = False) -> str | bytes:
    out = subprocess.run(["git", "-C", str(ROOT), *args], check=True, capture_output=True)
    return out.stdout if binary else out.stdout.decode()


def run_in_history(trial_id: str) -> tuple[str, list[str]] | None:
    """``(commit, paths)`` of the last commit whose tree holds trial ``trial_id``'s run folder
    in some live sweep folder, and the paths of its files; None if no commit does."""
    pattern = f"bench/campaign/live/*/trials/{trial_id}/run/agent.pt"
    last = _git("log", "--all", "--format=%H", "-1", "--", pattern).strip()
    if not last:
        return None
    for commit in (last, f"{last}^"):  # the last commit touching it may be the one removing it
        paths = [p for p in _git("ls-tree", "-r", "--name-only", commit,
                                 "bench/campaign/live/").splitlines()
                 if f"/trials/{trial_id}/run/" in p]
        if any(p.endswith("/run/agent.pt") for p in paths):
            return commit, paths
    return None


def restore(item: lanes.Item, campaign: Path = lanes.CAMPAIGN) -> list[str]:
    """Write each training run of ``item`` that is not in ``campaign`` yet from the history;
    one line per run on what was done."""
    if not item.runs:
        raise ValueError(f"{item.out}: the item names no runs folder (its runs pattern)")
    lines = []
    for t in lanes._item_trains(item):
        dest = lanes.run_dir(item, t.params["seed"], t.params["method"], campaign)
        what = f"{t.params['setup']} seed {t.params['seed']} ({t.id})"
        if dest.exists():
            lines.append(f"{what}: {dest} is there already; left as it is")
            continue
        found = run_in_history(t.id)
        if found is None:
            lines.append(f"{what}: no commit holds its run; not restored")
            continue
        commit, paths = found
        dest.mkdir(parents=True)
        for p in paths:
            if Path(p).name in ("checkpoint.pt",):
                continue
            (dest / Path(p).name).write_bytes(_git("show", f"{commit}:{p}", binary=True))
        lines.append(f"{what}: restored to {dest} from {commit[:12]}")
    return lines


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("items", nargs="+", help="lane items, by their out folder name")
    args = p.parse_args(argv)
    by_out = {it.out: it for its in lanes.LANES.values() for it in its}
    unknown = [o for o in args.items if o not in by_out]
    if unknown:
        p.error(f"not a lane item: {', '.join(unknown)} (known: {', '.join(sorted(by_out))})")
    for out in args.items:
        for line in restore(by_out[out]):
            print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
