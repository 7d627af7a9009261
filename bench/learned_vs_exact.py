"""Learned attacks against the exact optimal adversary, on tabular SA-MDPs through the bridge.

    python bench/learned_vs_exact.py [--steps 200000] [--problems 21] [--attacks optimal paad]

Problems: the paper's gridworld (``gridworld.layouts.PAPER``; features = normalised cell
coordinates, initial state = the start cell) with policy iteration's agent, then seeded random
SA-MDPs (``samdp.random_models.random_samdp``; seed i, S from 6 to 50, 3 actions, 3 successors
per (s, a), |B(s)| = 2 + i % 4 with s in B(s), gamma 0.9, uniform initial state, default random
4-d feature embedding) with policy iteration's optimal policy as the victim. ``--problems N``
runs the gridworld and the first N - 1 random SA-MDPs (``--every k``: of seeds 0, k, 2k, ...);
``--select i j`` only those positions of that list.

Both learned attacks use the paper's adversary settings (``AdversarySettings()`` defaults; the
final adversary is read off) for ``--steps`` adversary steps each: "optimal" (the learned
state-space adversary, ``train_adversary``) and "paad" (a PA-AD director with the exact tabular
actor, see ``samdp.deep.bridge``). The peer is the exact optimum (Lemma 1, policy iteration) on the
same problem: the damage ratio is ``(natural - learned) / (natural - exact)``, the learned
adversary's value computed exactly from its greedy choice per state.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from samdp import policy_iteration
from samdp.deep.bridge import learned_vs_exact
from samdp.random_models import random_samdp

N_RANDOM = 20


def problems(n: int, every: int = 1) -> list[dict]:
    """The gridworld, then random SA-MDPs (every ``every``-th seed); ``n`` in all."""
    from gridworld.env import GridWorld
    from gridworld.layouts import PAPER

    w = GridWorld(PAPER)
    rc = np.array(w.cells, float)
    feats = rc / np.array([max(w.height - 1, 1), max(w.width - 1, 1)])
    out = [dict(name="gridworld PAPER", samdp=w.samdp, policy=policy_iteration(w.mdp).policy,
                kw=dict(features=feats, initial_belief=w.initial_belief))]
    sizes = np.linspace(6, 50, N_RANDOM).round().astype(int)
    for i in list(range(0, N_RANDOM, every))[:n - 1]:
        sm = random_samdp(int(sizes[i]), 3, n_successors=3, set_size=2 + i % 4, include_self=True,
                          seed=i)
        out.append(dict(name=f"random seed {i}", samdp=sm, policy=policy_iteration(sm.mdp).policy,
                        kw={}))
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--steps", type=int, default=200_000, help="adversary steps per attack")
    p.add_argument("--problems", type=int, default=N_RANDOM + 1,
                   help="gridworld + (N - 1) random SA-MDPs")
    p.add_argument("--every", type=int, default=1,
                   help="run every k-th random SA-MDP only (a subset spanning the sizes)")
    p.add_argument("--select", type=int, nargs="+", default=None,
                   help="run only these positions of the problem list (0 = gridworld)")
    p.add_argument("--attacks", nargs="+", default=["optimal", "paad"])
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    ratios: dict[str, list[float]] = {k: [] for k in a.attacks}
    head = "| problem | S | B(s) | natural | exact |" + "".join(
        f" {k} value | {k} ratio | {k} s |" for k in a.attacks)
    print(head)
    print("|" + "---|" * (5 + 3 * len(a.attacks)))
    t_all = time.perf_counter()
    todo = problems(a.problems, a.every)
    for pr in (todo if a.select is None else [todo[i] for i in a.select]):
        sm = pr["samdp"]
        sizes = sm.allowed.sum(axis=1)
        row = None
        cells = []
        for k in a.attacks:
            r = learned_vs_exact(sm, pr["policy"], k, steps=a.steps, seed=a.seed, **pr["kw"])
            ratios[k].append(r["damage_ratio"])
            row = r
            cells.append(f" {r['learned_adversary_value']:.4f} | {r['damage_ratio']:.3f} | "
                         f"{r['seconds']:.0f} |")
        print(f"| {pr['name']} | {sm.n_states} | {sizes.min()}-{sizes.max()} | "
              f"{row['natural_value']:.4f} | {row['exact_adversary_value']:.4f} |"
              + "".join(cells), flush=True)
    for k, v in ratios.items():
        v = np.array(v)
        print(f"{k}: median damage ratio {np.median(v):.3f}, worst {v.min():.3f}, "
              f">= 0.95 on {int((v >= 0.95).sum())}/{len(v)}; {a.steps} adversary steps each")
    print(f"total {time.perf_counter() - t_all:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
