"""The paper's robustness score of trained agents: the worst of random, critic, MAD and RS.

ATLA paper, appendix: every seed of a setting is attacked with random, critic, MAD and RS, ranked
by its lowest attacked return, and the median agent is reported. This script scores each agent
given (50 deterministic episodes, seeds 0..49 as the sweeps; RS over N evenly spaced settings of
its 30-setting scan), writes ``DIR/robust.json`` and prints the ranking.

    python bench/rank_robustness.py runs/hopper-ppo-lstm runs/hopper-ppo-lstm-s1 runs/hopper-ppo-lstm-s2
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from samdp.deep.agents.agent import load_agent
from samdp.deep.attacks import get_attack
from samdp.deep.sweep.selection import AgentScore, select_median
from samdp.deep.workflows.attack_run import evaluate_attack, run_attack

CHEAP = ("random", "critic", "mad", "rs")


def score(run_dir: str, episodes: int, seed: int, eps: float | None, rs_grid: int) -> dict:
    """Natural and attacked mean returns of one agent, and their minimum over the attacks."""
    agent = load_agent(run_dir)
    out = {"natural": evaluate_attack(agent, None, episodes, seed).mean}
    for name in CHEAP:
        grid = get_attack("rs").grid_subset(rs_grid) if name == "rs" and rs_grid > 1 else False
        out[name] = run_attack(agent, name, eps=eps, episodes=episodes, seed=seed, grid=grid,
                               natural=False).mean
        print(f"{run_dir} {name}: {out[name]:.0f}", flush=True)
    out["worst"] = min(out[n] for n in CHEAP)
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("runs", nargs="+", help="run directories (or agent paths)")
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--seed", type=int, default=0, help="episode i resets with seed+i")
    p.add_argument("--eps", type=float, default=None, help="default: the env's")
    p.add_argument("--rs-grid", type=int, default=6, help="RS settings of the 30 (30: all)")
    args = p.parse_args()
    torch.set_num_threads(1)
    scores = {}
    for r in args.runs:
        scores[r] = score(r, args.episodes, args.seed, args.eps, args.rs_grid)
        if Path(r).is_dir():
            (Path(r) / "robust.json").write_text(json.dumps(scores[r], indent=1) + "\n")
    ranks = [AgentScore(agent=r, seed=i, robustness=s["worst"],
                        worst_attack=min(CHEAP, key=s.__getitem__))
             for i, (r, s) in enumerate(scores.items())]
    median = select_median(ranks).agent
    for r in sorted(scores, key=lambda r: scores[r]["worst"]):
        s = scores[r]
        tag = "  <- median" if r == median else ""
        print(f"{r}: natural {s['natural']:.0f}, worst {s['worst']:.0f}{tag}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
