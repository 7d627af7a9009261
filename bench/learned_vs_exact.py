"""Learned attacks against the exact optimal adversary, on tabular SA-MDPs through the bridge.

    python bench/learned_vs_exact.py [--steps 200000] [--problems 21] [--attacks optimal paad]
    python bench/learned_vs_exact.py --atla [--steps 100000] [--problems 6]
    python bench/learned_vs_exact.py --fsc [--steps 200000] [--problems 4]

Problems: the paper's gridworld (``gridworld.layouts.PAPER``; features = normalised cell
coordinates, initial state = the start cell) with policy iteration's agent, then seeded random
SA-MDPs (``samdp.random_models.random_samdp``; seed i, S from 6 to 50, 3 actions, 3 successors
per (s, a), |B(s)| = 2 + i % 4 with s in B(s), gamma 0.9, uniform initial state, default random
4-d feature embedding) with policy iteration's optimal policy as the victim. ``--problems N``
runs the gridworld and the first N - 1 random SA-MDPs (``--every k``: of seeds 0, k, 2k, ...);
``--select i j`` only those positions of that list.

``--seeds`` (default 0 1) trains one adversary per seed and keeps the strongest (the paper
reports the best of many adversaries; here two, each within ``--steps``; chosen on the 21
problems above, checked on ten outside them with ``--seed-offset 100``, ``bench/RESULTS.md``);
every finished training is saved to ``--out`` as it ends (``--resume`` continues a stopped run).
Both learned attacks use the paper's adversary settings (``AdversarySettings()`` defaults; the
final adversary is read off) for ``--steps`` adversary steps each: "optimal" (the learned
state-space adversary, ``train_adversary``) and "paad" (a PA-AD director with the exact tabular
actor, see ``samdp.deep.tabular.samdp_env``). The peer is the exact optimum (Lemma 1, policy iteration) on the
same problem: the damage ratio is ``(natural - learned) / (natural - exact)``, the learned
adversary's value computed exactly from its greedy choice per state.

``--atla``: deep ATLA (``samdp.deep.tabular.deep_vs_tabular_atla.deep_atla_vs_tabular``: atla-ppo, MLP agent,
``--steps`` agent steps and as many adversary steps, the adversary's perturbations snapped to
B(s) in both phases) on the gridworld, then on seeded random SA-MDPs of tabular ATLA's figure
(``gridworld.atla_figure``: seed i, 6 states, 2 actions, 2 successors, |B(s)| = 2 with s in B(s),
gamma 0.9). The deep agent's greedy tabular policy is judged by its exact worst case (Lemma 1),
beside the natural-optimal policy's, tabular ATLA's best round (``--rounds`` rounds of
``samdp.robust.alternating_training``, FSC agents, exact node-aware worst case) and, where
``A^S <= 4096``, the best worst case of any memoryless deterministic policy (exhaustive; on the
gridworld an upper bound: the best memoryless policy against one adversary, ``<= v``).

``--fsc``: the learned memory-aware attack (``optimal-memory``: the adversary observes the true
state and the controller's node) and the state-only one (``optimal``) against finite-state
controller victims (``samdp.deep.tabular.controller_victims.learned_vs_exact_fsc``): the
gridworld's controller
of Figure 1 (Lemma 2's POMDP against the natural-optimal policy's optimal adversary, solved by
HSVI for 5 s; shown states it has no observation for leave its node unchanged), then random
controllers (3 nodes, deterministic) on random SA-MDPs (seed i, S = 8 + 2 i, 3 actions,
3 successors, |B(s)| = 3 with s in B(s)). Peer: the exact node-aware optimum
(``samdp.robust.fsc_worst_case``); the damage ratio as above.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from samdp import policy_iteration
from samdp.deep.atomic_io import read_json_checked, write_json_atomic
from samdp.deep.tabular.learned_vs_exact import learned_vs_exact
from samdp.random_models import random_samdp

N_RANDOM = 20
#: What a saved row keeps of :func:`samdp.deep.tabular.learned_vs_exact.learned_vs_exact`'s result.
ROW_KEYS = ("attack", "natural_value", "exact_adversary_value", "learned_adversary_value",
            "damage_ratio", "steps", "seconds")
ATLA_PROBLEMS = 6
FSC_PROBLEMS = 4


def _load_rows(path: str) -> dict[str, dict]:
    if not Path(path).exists():
        return {}
    return read_json_checked(path, what="saved rows of learned_vs_exact",
                             remedy="delete it to start again, or run without --resume")


def _save_rows(path: str, rows: dict[str, dict]) -> None:
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    write_json_atomic(path, rows)


def problems(n: int, every: int = 1, seed_offset: int = 0) -> list[dict]:
    """The gridworld, then random SA-MDPs (every ``every``-th seed); ``n`` in all. Random
    problem ``i`` has seed ``seed_offset + i`` (its size and |B(s)| depend on ``i`` only)."""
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
                          seed=seed_offset + i)
        out.append(dict(name=f"random seed {seed_offset + i}", samdp=sm,
                        policy=policy_iteration(sm.mdp).policy, kw={}))
    return out


def atla_problems(n: int) -> list[dict]:
    """The gridworld, then ``n - 1`` random SA-MDPs of tabular ATLA's figure.

    The gridworld's ``bound``: the best memoryless deterministic policy's value against one
    adversary (the natural-optimal policy's optimal one; ``gridworld.memoryless``, exact search),
    an upper bound on every memoryless policy's worst case where exhaustive search is too big.
    """
    from gridworld.env import GridWorld
    from gridworld.layouts import PAPER
    from gridworld.memoryless import best_memoryless_policy

    out = problems(1)
    w = GridWorld(PAPER)
    out[0]["bound"] = best_memoryless_policy(
        w, w.samdp.optimal_adversary(out[0]["policy"]).adversary).value
    for i in range(n - 1):
        sm = random_samdp(6, 2, n_successors=2, set_size=2, include_self=True, seed=i)
        out.append(dict(name=f"random seed {i}", samdp=sm, kw={}))
    return out


def fsc_problems(n: int) -> list[dict]:
    """The gridworld's Figure-1 controller, then ``n - 1`` random controllers on random SA-MDPs."""
    from gridworld.figure1 import solve_fsc
    from samdp.pomdp.fsc import FiniteStateController
    from samdp.pomdp.lemma2 import agent_pomdp

    grid = problems(1)[0]
    sm = grid["samdp"]
    attack = sm.optimal_adversary(grid["policy"])
    agent = agent_pomdp(sm, attack.adversary, initial_belief=grid["kw"]["initial_belief"])
    _, fsc = solve_fsc(agent, time_limit=5.0)
    out = [dict(name="gridworld PAPER, Figure-1 FSC", samdp=sm, fsc=fsc,
                kw=dict(grid["kw"], observation_states=agent.observation_states, unseen="stay"))]
    for i in range(n - 1):
        S = 8 + 2 * i
        sm = random_samdp(S, 3, n_successors=3, set_size=3, include_self=True, seed=i)
        rng = np.random.default_rng(i)
        fsc = FiniteStateController(rng.integers(3, size=3), rng.integers(3, size=(3, S)), 0)
        out.append(dict(name=f"random seed {i}, random FSC", samdp=sm, fsc=fsc, kw={}))
    return out


def run_atla(a: argparse.Namespace) -> None:
    """The ``--atla`` table."""
    from samdp.deep.tabular.deep_vs_tabular_atla import deep_atla_vs_tabular

    print("| problem | S | V* | natural-optimal worst | deep natural | deep worst | deep vs own "
          "adversary | best memoryless worst | tabular ATLA worst (nodes) | deep s | tabular s |")
    print("|" + "---|" * 11)
    for pr in atla_problems(a.problems):
        sm = pr["samdp"]
        r = deep_atla_vs_tabular(sm, steps=a.steps, seed=a.seed, tabular_rounds=a.rounds,
                                 **pr["kw"])
        best = r["best_memoryless_worst_case"]
        best_s = (f"{best:.4f}" if not np.isnan(best) else
                  f"<= {pr['bound']:.4f}" if "bound" in pr else "n/a")
        print(f"| {pr['name']} | {sm.n_states} | {r['unattacked_optimal_value']:.4f} | "
              f"{r['natural_worst_case']:.4f} | {r['deep_natural_value']:.4f} | "
              f"{r['deep_worst_case']:.4f} | {r['deep_vs_own_adversary']:.4f} | "
              f"{best_s} | {r['tabular_worst_case']:.4f} "
              f"({r['tabular_nodes']}) | {r['deep_seconds']:.0f} | {r['tabular_seconds']:.0f} |",
              flush=True)


def run_fsc(a: argparse.Namespace) -> None:
    """The ``--fsc`` table."""
    from samdp.deep.tabular.controller_victims import learned_vs_exact_fsc

    attacks = ("optimal-memory", "optimal")
    print("| problem | S | nodes | natural | exact (node-aware) |" + "".join(
        f" {k} value | {k} ratio | {k} s |" for k in attacks))
    print("|" + "---|" * (5 + 3 * len(attacks)))
    ratios: dict[str, list[float]] = {k: [] for k in attacks}
    for pr in fsc_problems(a.problems):
        sm, fsc = pr["samdp"], pr["fsc"]
        cells, row = [], None
        for k in attacks:
            row = learned_vs_exact_fsc(sm, fsc, k, steps=a.steps, seed=a.seed, **pr["kw"])
            ratios[k].append(row["damage_ratio"])
            cells.append(f" {row['learned_adversary_value']:.4f} | {row['damage_ratio']:.3f} | "
                         f"{row['seconds']:.0f} |")
        print(f"| {pr['name']} | {sm.n_states} | {fsc.n_nodes} | {row['natural_value']:.4f} | "
              f"{row['exact_adversary_value']:.4f} |" + "".join(cells), flush=True)
    for k, v in ratios.items():
        v = np.array(v)
        print(f"{k}: median damage ratio {np.median(v):.3f}, worst {v.min():.3f}, "
              f">= 0.95 on {int((v >= 0.95).sum())}/{len(v)}; {a.steps} adversary steps each")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--steps", type=int, default=200_000, help="adversary steps per attack")
    p.add_argument("--problems", type=int, default=None,
                   help=f"gridworld + (N - 1) random SA-MDPs (default {N_RANDOM + 1}; --atla "
                        f"{ATLA_PROBLEMS}, --fsc {FSC_PROBLEMS})")
    p.add_argument("--every", type=int, default=1,
                   help="run every k-th random SA-MDP only (a subset spanning the sizes)")
    p.add_argument("--seed-offset", type=int, default=0,
                   help="random problem i gets seed OFFSET + i (same sizes): problems outside "
                        "the set the defaults were chosen on")
    p.add_argument("--select", type=int, nargs="+", default=None,
                   help="run only these positions of the problem list (0 = gridworld)")
    p.add_argument("--attacks", nargs="+", default=["optimal", "paad"])
    p.add_argument("--seed", type=int, default=0, help="--atla, --fsc: the training seed")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1],
                   help="train one adversary per seed and keep the strongest (the paper's "
                        "best-of-many protocol, on a small scale); each trains --steps")
    p.add_argument("--out", default="runs/learned_vs_exact.json",
                   help="every finished training's row is saved here as it ends")
    p.add_argument("--resume", action="store_true",
                   help="reuse the rows already in --out (same problem, attack, seed, steps)")
    section = p.add_mutually_exclusive_group()
    section.add_argument("--atla", action="store_true",
                         help="deep ATLA vs tabular ATLA (--problems: gridworld + N - 1 random)")
    section.add_argument("--fsc", action="store_true",
                         help="learned memory-aware attack vs finite-state controller victims")
    p.add_argument("--rounds", type=int, default=4, help="--atla: tabular ATLA rounds")
    a = p.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    if a.problems is None:
        a.problems = ATLA_PROBLEMS if a.atla else FSC_PROBLEMS if a.fsc else N_RANDOM + 1
    if a.atla or a.fsc:
        t_all = time.perf_counter()
        (run_atla if a.atla else run_fsc)(a)
        print(f"total {time.perf_counter() - t_all:.0f} s")
        return 0
    done = _load_rows(a.out) if a.resume else {}
    ratios: dict[str, list[float]] = {k: [] for k in a.attacks}
    head = "| problem | S | B(s) | natural | exact |" + "".join(
        f" {k} value | {k} ratio | {k} s |" for k in a.attacks)
    print(head)
    print("|" + "---|" * (5 + 3 * len(a.attacks)))
    t_all = time.perf_counter()
    todo = problems(a.problems, a.every, a.seed_offset)
    for pr in (todo if a.select is None else [todo[i] for i in a.select]):
        sm = pr["samdp"]
        sizes = sm.allowed.sum(axis=1)
        row = None
        cells = []
        for k in a.attacks:
            runs = []
            for seed in a.seeds:
                key = f"{pr['name']}|{k}|seed {seed}|{a.steps} steps"
                if key not in done:
                    r = learned_vs_exact(sm, pr["policy"], k, steps=a.steps, seed=seed,
                                         **pr["kw"])
                    done[key] = {n: r[n] for n in ROW_KEYS}
                    _save_rows(a.out, done)
                runs.append(done[key])
            r = min(runs, key=lambda x: x["learned_adversary_value"])  # the strongest seed
            ratios[k].append(r["damage_ratio"])
            row = r
            per_seed = "/".join(f"{x['damage_ratio']:.3f}" for x in runs)
            cells.append(f" {r['learned_adversary_value']:.4f} | {r['damage_ratio']:.3f}"
                         f"{f' ({per_seed})' if len(runs) > 1 else ''} | "
                         f"{sum(x['seconds'] for x in runs):.0f} |")
        print(f"| {pr['name']} | {sm.n_states} | {sizes.min()}-{sizes.max()} | "
              f"{row['natural_value']:.4f} | {row['exact_adversary_value']:.4f} |"
              + "".join(cells), flush=True)
    best_of = f", best of {len(a.seeds)} training seeds" if len(a.seeds) > 1 else ""
    for k, v in ratios.items():
        v = np.array(v)
        print(f"{k}: median damage ratio {np.median(v):.3f}, worst {v.min():.3f}, "
              f">= 0.95 on {int((v >= 0.95).sum())}/{len(v)}; {a.steps} adversary steps per "
              f"training{best_of}")
    print(f"total {time.perf_counter() - t_all:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
