"""Tabular ATLA (``samdp.robust.alternating_training``), per round: ``python -m gridworld.atla_figure``.

Plots the agent's exact worst-case value per round (against the node-aware optimal adversary)
for the PAPER gridworld and for a few seeded random SA-MDPs, next to the unattacked optimal
value, and writes ``gridworld_atla.png`` into ``--out`` (default ``paper_figs/``).
Round 0 is policy iteration's memoryless agent; every later agent is the FSC our solver finds
against the set of all previous optimal adversaries (uniform per-episode mixture).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from samdp.random_models import random_samdp
from samdp.robust import ATLAResult, alternating_training

from .env import GridWorld
from .figure1 import PNG_METADATA
from .layouts import PAPER

__all__ = ["run", "main"]


def run(rounds: int = 4, random_rounds: int = 8, seeds=(0, 1, 2), max_iter: int = 200,
        time_limit: float = 1.0):
    """``[(title, ATLAResult), ...]``: the PAPER gridworld, then one random SA-MDP per seed.

    Random SA-MDPs: 6 states, 2 actions, 2 successors per (s, a), |B(s)| = 2 with s in B(s),
    gamma = 0.9, uniform initial belief (``samdp.random_models.random_samdp``). The solver
    stops after ``max_iter`` HSVI trials, at its gap, or after ``time_limit`` seconds per round;
    the random SA-MDPs' mixture POMDPs grow to thousands of states, so there the time limit
    binds and numbers vary a little with the machine's speed and load (the gridworld converges).
    """
    w = GridWorld(PAPER)
    out = [("PAPER gridworld (start known)",
            alternating_training(w.samdp, rounds, initial_belief=w.initial_belief,
                                 max_iter=max_iter, time_limit=time_limit))]
    for seed in seeds:
        sm = random_samdp(6, 2, n_successors=2, set_size=2, include_self=True, seed=seed)
        out.append((f"random SA-MDP, seed {seed} (S=6, A=2, |B|=2)",
                    alternating_training(sm, random_rounds, max_iter=max_iter,
                                         time_limit=time_limit)))
    return out


def _plot(results: list[tuple[str, ATLAResult]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(results), figsize=(4.2 * len(results), 3.9), squeeze=False)
    for ax, (title, res) in zip(axes[0], results, strict=True):
        wc = res.worst_case_values
        k = np.arange(wc.size)
        ax.axhline(res.unattacked_optimal_value, color="#1f77b4", ls=":", lw=2,
                   label="unattacked optimum")
        ax.plot(k, wc, "o-", color="#7b3294", lw=2, label="worst case of round's agent")
        ax.plot(k, np.maximum.accumulate(wc), "--", color="#2ca02c", lw=1.5,
                label="best agent so far")
        nat = [r.natural_value for r in res.rounds]
        ax.plot(k, nat, "s", color="#999999", ms=4, label="round's agent, no attack")
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("ATLA round (0 = policy iteration's agent)")
        ax.set_xticks(k)
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("value at the initial belief (gamma = 0.9)")
    axes[0, 0].legend(fontsize=8, loc="lower right")
    fig.suptitle("Tabular ATLA: exact optimal adversary (node-aware MDP) vs FSC agent from our "
                 "POMDP solver against all past adversaries", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=110, metadata=PNG_METADATA)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m gridworld.atla_figure", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("paper_figs"),
                        help="output directory (default: paper_figs/); an existing "
                             "gridworld_atla.png there needs --overwrite")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace an existing gridworld_atla.png (set aside as "
                             "NAME.replaced-<time> when its bytes differ)")
    parser.add_argument("--rounds", type=int, default=8, help="rounds on random SA-MDPs")
    parser.add_argument("--max-iter", type=int, default=200,
                        help="HSVI trials per round (default 200)")
    parser.add_argument("--time-limit", type=float, default=1.0,
                        help="solver seconds per round (default 1)")
    args = parser.parse_args(argv)
    from samdp.cli import report_errors

    return report_errors(parser.prog, lambda: _main(args))


def _main(args: argparse.Namespace) -> int:
    from samdp.checks import check_values
    from samdp.outputs import staged_files

    check_values({"--rounds": args.rounds, "--max-iter": args.max_iter,
                  "--time-limit": args.time_limit})
    t0 = time.perf_counter()
    png = args.out / "gridworld_atla.png"
    with staged_files([png], overwrite=args.overwrite) as staged:
        results = run(random_rounds=args.rounds, max_iter=args.max_iter,
                      time_limit=args.time_limit)
        _plot(results, staged[png])
    for title, res in results:
        print(f"{title}: unattacked optimum {res.unattacked_optimal_value:.4f}")
        print("  round  worst-case  vs-training-set  no-attack  nodes")
        for r in res.rounds:
            print(f"  {r.round:5d}  {r.worst_case_value:10.4f}  {r.training_value:15.4f}  "
                  f"{r.natural_value:9.4f}  {r.n_nodes:5d}")
    print(f"wrote {args.out / 'gridworld_atla.png'} in {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
