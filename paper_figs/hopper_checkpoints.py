"""Deterministic return of every saved checkpoint of the Hopper-v5 PPO and PPO-LSTM seeds.

The training curve (``hopper_curves.py``) shows the stochastic policy; the paper's protocol scores
the deterministic (mean-action) policy, and for the LSTM the two differ a lot from checkpoint to
checkpoint. This script evaluates ``runs/<name>[-s<k>]/checkpoints/agent_iter*.pt`` (saved every
50 iterations) and the final ``agent.pt`` on ``--episodes`` deterministic episodes with seeds
20000+ (away from the test seeds 10000+), writes ``paper_figs/hopper_checkpoints.json`` and
``paper_figs/hopper_checkpoints.png``. Finished evaluations are kept in the JSON and not redone.

No result is overwritten: when every checkpoint is in the JSON already, the figure is redrawn and
files with the same bytes are left as they are; when checkpoints are still to be evaluated (or
``--episodes`` differs from the JSON's), the JSON would change, so that is refused before any
evaluation unless ``--overwrite``, which sets the old files aside as ``NAME.replaced-<time>`` (the
new JSON keeps the old one's evaluations).

    python paper_figs/hopper_checkpoints.py [--runs runs] [--episodes 10] [--overwrite]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import matplotlib
import torch
from hopper_curves import NAMES, OVERWRITE_HELP, ROOT, run_dirs

from samdp.checks import check_value
from samdp.cli import report_errors
from samdp.deep.agents.agent import load_agent
from samdp.deep.workflows.episodes import run_episodes
from samdp.outputs import REPLACED_MARK, OutputExistsError, staged_files

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

SEED = 20_000


def checkpoints(d: Path) -> list[Path]:
    """Checkpoint agents in iteration order, then the final agent (skipped in :func:`main` when a
    checkpoint was saved at its step count)."""
    cks = sorted((d / "checkpoints").glob("agent_iter*.pt"))
    return [*cks, d / "agent.pt"]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python paper_figs/hopper_checkpoints.py",
                                description=__doc__.split("\n")[0])
    p.add_argument("--runs", default=str(ROOT / "runs"))
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--out", default=str(ROOT / "paper_figs" / "hopper_checkpoints"),
                   help="the figure's path without its suffix (.json and .png are written)")
    p.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    args = p.parse_args(argv)
    return report_errors(p.prog, lambda: _main(args))


def _plan(runs: Path, cache: dict[str, Any], episodes: int) -> list[tuple[str, int, Path, dict,
                                                                          list]]:
    """Per run, in drawing order: ``(name, seed, run dir, {steps: row} already evaluated with
    ``episodes`` episodes, [(checkpoint, agent) still to evaluate])``."""
    out = []
    for name in NAMES:
        for seed, d in run_dirs(runs, name, needs="agent.pt"):
            key = f"{name} seed {seed}"
            rows = {r["steps"]: r for r in cache.get(key, {}).get("rows", [])
                    if r["episodes"] == episodes}
            done = {r["file"] for r in rows.values()}
            todo, seen = [], set(rows)
            for f in checkpoints(d):
                if f.name in done:
                    continue
                agent = load_agent(f)
                steps = int(agent.meta["steps"])
                if steps in seen:  # the final agent is the last checkpoint
                    continue
                seen.add(steps)
                todo.append((f, agent))
            out.append((name, seed, d, rows, todo))
    return out


def _main(args: argparse.Namespace) -> int:
    check_value("--episodes", args.episodes)
    torch.set_num_threads(1)
    cache_path = Path(args.out).with_suffix(".json")
    png = Path(args.out).with_suffix(".png")
    cache = json.loads(cache_path.read_text()) if cache_path.exists() else {}
    plan = _plan(Path(args.runs), cache, args.episodes)
    todo = sum(len(t[4]) for t in plan)
    if todo and cache_path.exists() and not args.overwrite:
        raise OutputExistsError(cache_path, (
            f"{todo} checkpoint(s) are not in {cache_path} yet (with --episodes "
            f"{args.episodes}), so evaluating them would change that file; use --overwrite to "
            f"set the old files aside (renamed NAME{REPLACED_MARK}<time>, nothing deleted; the "
            "new JSON keeps their evaluations), or choose another --out"))
    with staged_files([cache_path, png], overwrite=args.overwrite,
                      same_bytes_ok=True) as staged:
        _evaluate_and_plot(plan, cache, args.episodes, staged[cache_path], staged[png])
    print(f"wrote {cache_path} and {png}")
    return 0


def _evaluate_and_plot(plan: list, cache: dict[str, Any], episodes: int, json_path: Path,
                       png_path: Path) -> None:
    """Evaluate what :func:`_plan` left to do, write the JSON and the figure."""
    fig, ax = plt.subplots(figsize=(7.0, 4.4))
    colors = dict(zip(NAMES, ("C0", "C1"), strict=True))
    for name, seed, d, rows, todo in plan:
        label, color = NAMES[name], colors[name]
        key = f"{name} seed {seed}"
        for f, agent in todo:
            steps = int(agent.meta["steps"])
            res = run_episodes(agent, None, episodes, SEED)
            rows[steps] = {"file": f.name, "steps": steps, "mean": float(res.mean),
                           "std": float(res.std), "episodes": episodes}
            print(f"{key} {f.name}: {steps} steps, {res.mean:.0f}", flush=True)
        ordered = [rows[k] for k in sorted(rows)]
        cache[key] = {"run": str(d), "config": json.loads((d / "config.json").read_text()),
                      "rows": ordered}
        json_path.write_text(json.dumps(cache, indent=1) + "\n")
        ax.plot([r["steps"] for r in ordered], [r["mean"] for r in ordered],
                marker="os^D"[seed % 4], ls=("-", "--", ":", "-.")[seed % 4], color=color,
                ms=3, lw=1, alpha=0.8, label=key.replace(name, label))
    ax.axhline(3000, color="gray", ls=":", lw=1)
    ax.set_xlabel("environment steps")
    ax.set_ylabel(f"deterministic return ({episodes} episodes, seeds {SEED}+)")
    ax.set_title("Hopper-v5: every checkpoint's deterministic return")
    ax.legend(fontsize=6.5, loc="lower right")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(png_path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
