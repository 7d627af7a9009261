"""Deterministic return of every saved checkpoint of the Hopper-v5 PPO and PPO-LSTM seeds.

The training curve (``hopper_curves.py``) shows the stochastic policy; the paper's protocol scores
the deterministic (mean-action) policy, and for the LSTM the two differ a lot from checkpoint to
checkpoint. This script evaluates ``runs/<name>[-s<k>]/checkpoints/agent_iter*.pt`` (saved every
50 iterations) and the final ``agent.pt`` on ``--episodes`` deterministic episodes with seeds
20000+ (away from the test seeds 10000+), writes ``paper_figs/hopper_checkpoints.json`` and
``paper_figs/hopper_checkpoints.png``. Finished evaluations are kept in the JSON and not redone.

    python paper_figs/hopper_checkpoints.py [--runs runs] [--episodes 10]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib
import torch
from hopper_curves import NAMES, ROOT, run_dirs

from samdp.deep.episodes import run_episodes
from samdp.deep.policy import load_agent

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

SEED = 20_000


def checkpoints(d: Path) -> list[Path]:
    """Checkpoint agents in iteration order, then the final agent (skipped in :func:`main` when a
    checkpoint was saved at its step count)."""
    cks = sorted((d / "checkpoints").glob("agent_iter*.pt"))
    return [*cks, d / "agent.pt"]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--runs", default=str(ROOT / "runs"))
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--out", default=str(ROOT / "paper_figs" / "hopper_checkpoints"))
    args = p.parse_args()
    torch.set_num_threads(1)
    cache_path = Path(args.out).with_suffix(".json")
    cache = json.loads(cache_path.read_text()) if cache_path.exists() else {}
    fig, ax = plt.subplots(figsize=(7.0, 4.4))
    for (name, label), color in zip(NAMES.items(), ("C0", "C1"), strict=True):
        for seed, d in run_dirs(Path(args.runs), name, needs="agent.pt"):
            key = f"{name} seed {seed}"
            rows = {r["steps"]: r for r in cache.get(key, {}).get("rows", [])
                    if r["episodes"] == args.episodes}
            done = {r["file"] for r in rows.values()}
            for f in checkpoints(d):
                if f.name in done:
                    continue
                agent = load_agent(f)
                steps = int(agent.meta["steps"])
                if steps in rows:  # the final agent is the last checkpoint
                    continue
                res = run_episodes(agent, None, args.episodes, SEED)
                rows[steps] = {"file": f.name, "steps": steps, "mean": float(res.mean),
                               "std": float(res.std), "episodes": args.episodes}
                print(f"{key} {f.name}: {steps} steps, {res.mean:.0f}", flush=True)
            ordered = [rows[k] for k in sorted(rows)]
            cache[key] = {"run": str(d), "config": json.loads((d / "config.json").read_text()),
                          "rows": ordered}
            cache_path.write_text(json.dumps(cache, indent=1) + "\n")
            ax.plot([r["steps"] for r in ordered], [r["mean"] for r in ordered],
                    marker="os^D"[seed % 4], ls=("-", "--", ":", "-.")[seed % 4], color=color,
                    ms=3, lw=1, alpha=0.8, label=key.replace(name, label))
    ax.axhline(3000, color="gray", ls=":", lw=1)
    ax.set_xlabel("environment steps")
    ax.set_ylabel(f"deterministic return ({args.episodes} episodes, seeds {SEED}+)")
    ax.set_title("Hopper-v5: every checkpoint's deterministic return")
    ax.legend(fontsize=6.5, loc="lower right")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(Path(args.out).with_suffix(".png"), dpi=120)
    print(f"wrote {cache_path} and {Path(args.out).with_suffix('.png')}")


if __name__ == "__main__":
    main()
