"""Natural vs every attack on a Hopper PPO agent (ATLA paper, Table 1 row "Hopper / PPO").

    python bench/attacks_hopper.py                          # shipped agent, 50 episodes, eps 0.075
    python bench/attacks_hopper.py --agent runs/hopper-ppo --episodes 20 --optimal-steps 300000
    python bench/attacks_hopper.py --agent pretrained:hopper-ppo-lstm \
        --attacks optimal-memory,paad-memory --learned-seeds 1 2 \
        --set optimal-memory.select_every=4 paad-memory.select_every=4 --resume

Prints the raw environment's steps/s and the attack evaluation's steps/s (random, MAD) from the same
run, one line per attack (mean +- std over the episodes, and each attack's training budget), and
the markdown and LaTeX rows with the strongest attack in bold. Every finished attack (grid point)
is saved under the output folder with its request; ``--resume`` reuses those instead of running
them again, so a stopped run continues where it stopped. Gymnasium Hopper-v5 (the paper used
gym Hopper-v2 on MuJoCo 1.5: the paper's numbers, natural 3167, RS 794, "optimal" 636, are not
directly comparable).
"""

from __future__ import annotations

import argparse
import glob
import json
import math
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

import torch

from samdp.deep.agents.agent import load_agent
from samdp.deep.attacks import get_attack, parse_attacks
from samdp.deep.evaluate import attack_overrides
from samdp.deep.workflows.attack_run import AttackResult, evaluate_attack, run_attack
from samdp.deep.workflows.attack_suite import SuiteResult, format_latex, format_markdown
from samdp.deep.workflows.episodes import EVAL_SEED, raw_env_steps_per_s


def resolve_agent(spec: str) -> str:
    """"auto": the shipped pretrained agent if present, else the newest PPO checkpoint."""
    if spec != "auto":
        return spec
    try:
        load_agent("pretrained:hopper-ppo")
        return "pretrained:hopper-ppo"
    except FileNotFoundError:
        pass
    if Path("runs/hopper-ppo/agent.pt").exists():
        return "runs/hopper-ppo/agent.pt"
    cks = sorted(glob.glob("runs/hopper-ppo/checkpoints/agent_iter*.pt"))
    if not cks:
        raise SystemExit("no Hopper agent found: pass --agent")
    return cks[-1]


def rs_subset(n: int) -> list[dict] | bool:
    """``n`` evenly spaced settings of the 30-setting RS scan (all 30 for n >= 30); False (RS's
    default setting) for n <= 1."""
    return get_attack("rs").grid_subset(n) if n > 1 else False


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--agent", default="auto")
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--eps", type=float, default=0.075)
    p.add_argument("--seed", type=int, default=EVAL_SEED,
                   help="episode i resets with seed+i (the package's default)")
    p.add_argument("--attacks", default="all")
    p.add_argument("--optimal-steps", type=int, default=1_000_000,
                   help="adversary training steps of the learned 'optimal' attack")
    p.add_argument("--paad-steps", type=int, default=300_000,
                   help="director training steps of PA-AD")
    p.add_argument("--memory-steps", type=int, default=200_000,
                   help="training steps of the memory-aware learned attacks (optimal-memory, "
                        "paad-memory), which find their strongest adversaries early")
    p.add_argument("--paad-actor-steps", type=int, default=10)
    p.add_argument("--paad-objective", default="projection", choices=("projection", "cos+norm"),
                   help="what PA-AD's actor maximises (samdp.deep.attacks.paad.ACTOR_OBJECTIVES)")
    p.add_argument("--rs-iterations", type=int, default=30, help="Sarsa iterations of 2048 steps")
    p.add_argument("--rs-grid", type=int, default=30,
                   help="number of the 30 (sarsa_eps, reg) settings to scan (N evenly spaced "
                        "ones; 30 = the full scan)")
    p.add_argument("--snoop-episodes", type=int, default=50)
    p.add_argument("--select-every", type=int, default=15,
                   help="learned attacks: evaluate the adversary every N PPO iterations on "
                        "--select-episodes held-out episodes and keep the strongest snapshot "
                        "(0: the final one)")
    p.add_argument("--select-episodes", type=int, default=5)
    p.add_argument("--adv-lr", type=float, nargs=2, default=(3e-3, 3e-3),
                   metavar=("POLICY", "VALUE"),
                   help="'optimal' and PA-AD: Adam learning rates (default: the top of the "
                        "reference's Hopper PPO scan, 10x the victim's; the victim's own rates "
                        "learn far slower); the memory-aware attacks keep the library's")
    p.add_argument("--learned-seeds", type=int, nargs="+", default=None, metavar="SEED",
                   help="learned attacks: train one independent adversary (and PA-AD director) "
                        "per training seed and report the strongest of them, a small-scale "
                        "version of the paper's best-of-grid (default: one, seeded by --seed)")
    p.add_argument("--set", nargs="+", action="extend", default=[], metavar="ATTACK.KEY=VALUE",
                   help="an attack's settings over the defaults above, e.g. "
                        "optimal-memory.select_every=4")
    p.add_argument("--resume", action="store_true",
                   help="reuse attacks finished under the output folder with the same request")
    p.add_argument("--out", default="runs/attacks_hopper/suite.json")
    args = p.parse_args()
    torch.set_num_threads(1)

    agent_path = resolve_agent(args.agent)
    agent = load_agent(agent_path, seed=args.seed)
    env_id = agent.meta.get("env_id")
    names = parse_attacks(args.attacks)
    set_overrides = attack_overrides(args.set)
    unknown = sorted(set(set_overrides) - set(names))
    if unknown:
        raise SystemExit(f"--set names attacks not run: {', '.join(unknown)}")
    out_dir = Path(args.out).parent
    out_dir.mkdir(parents=True, exist_ok=True)

    def log(msg: str) -> None:
        print(f"[{time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)

    print(f"agent {agent_path} ({agent!r}), {env_id}, eps {args.eps}, {args.episodes} episodes, "
          f"seed {args.seed}, {os.cpu_count()} CPUs, torch threads 1")
    raw = raw_env_steps_per_s(env_id, 20_000, args.seed)
    print(f"raw env {env_id}: {raw:.0f} steps/s (random actions, resets included)")
    natural = evaluate_attack(agent, None, args.episodes, args.seed)
    print(f"natural: {natural.mean:.0f} +- {natural.std:.0f}  "
          f"[{natural.steps_per_s:.0f} steps/s]", flush=True)
    select = {"select_every": args.select_every, "select_episodes": args.select_episodes}
    learned = {**select, "policy_lr": args.adv_lr[0], "value_lr": args.adv_lr[1]}
    seeds = args.learned_seeds or []
    learned_attacks = ("optimal", "paad", "optimal-memory", "paad-memory")
    budgets = {
        "optimal": {"steps": args.optimal_steps, "overrides": {**learned}},
        "paad": {"steps": args.paad_steps, "overrides": {"actor_steps": args.paad_actor_steps,
                                                         "actor_objective": args.paad_objective,
                                                         **learned}},
        "optimal-memory": {"steps": args.memory_steps, "overrides": {**select}},
        "paad-memory": {"steps": args.memory_steps, "overrides": {**select}},
        "rs": {"overrides": {"iterations": args.rs_iterations},
               "grid": rs_subset(args.rs_grid)},
        "snooping": {"overrides": {"episodes": args.snoop_episodes}},
    }
    for n, ov in set_overrides.items():
        budgets.setdefault(n, {})["overrides"] = {**budgets.get(n, {}).get("overrides", {}),
                                                  **ov}
    results: dict[str, AttackResult] = {}
    seconds: dict[str, float] = {}
    for n in names:
        b = budgets.get(n, {})
        raw_now = raw
        if n in ("random", "mad"):  # the box is shared: measure the raw env right beside it
            raw_now = raw_env_steps_per_s(env_id, 20_000, args.seed)
        t0 = time.perf_counter()
        kw = dict(eps=args.eps, episodes=args.episodes, seed=args.seed, steps=b.get("steps"),
                  grid=b.get("grid", False), natural=False, log=log, resume=args.resume)
        if n in learned_attacks and seeds:  # one folder per training seed: seeds can be added
            runs = [run_attack(agent, n, overrides={**b["overrides"], "train_seed": int(t)},
                               out_dir=out_dir / n / f"seed{t}", **kw) for t in seeds]
            r = min(runs, key=lambda x: x.mean)
            if len(runs) > 1:
                r = replace(r, grid=tuple((x.settings, x.mean) for x in runs))
            seconds[n] = sum(x.seconds for x in runs)
        else:
            r = run_attack(agent, n, overrides=b.get("overrides"), out_dir=out_dir / n, **kw)
            seconds[n] = r.seconds  # a resumed attack: the time it took when it ran
        r = replace(r, natural_mean=natural.mean)
        if math.isnan(seconds[n]):
            seconds[n] = time.perf_counter() - t0
        results[n] = r
        extra = ""
        resumed = time.perf_counter() - t0 < 0.5 * seconds[n]  # loaded, not run, just now
        if n in ("random", "mad") and resumed:
            extra = "  [resumed: its evaluation speed was measured in the run that made it]"
        elif n in ("random", "mad"):
            extra = (f"  [eval {r.steps_per_s:.0f} steps/s = {r.steps_per_s / raw_now:.0%} of "
                     f"raw env {raw_now:.0f} steps/s measured just before]")
        best_of = f", best of {len(r.grid)} training seeds" if r.grid else ""
        budget = {"optimal": f"{args.optimal_steps} adversary steps, "
                             f"lr {args.adv_lr[0]:g}/{args.adv_lr[1]:g}{best_of}",
                  "paad": f"{args.paad_steps} director steps, actor {args.paad_actor_steps} "
                          f"PGD steps on {args.paad_objective}, "
                          f"lr {args.adv_lr[0]:g}/{args.adv_lr[1]:g}{best_of}",
                  "rs": f"{args.rs_iterations}x2048 Sarsa steps, best of {len(r.grid) or 1} "
                        f"settings",
                  "snooping": f"imitator from {args.snoop_episodes} episodes"}.get(n, "")
        if n in ("optimal-memory", "paad-memory"):
            budget = f"{args.memory_steps} steps, {b['overrides']}{best_of}"
        print(f"{n:9s}: {r.mean:.0f} +- {r.std:.0f} (min {r.min:.0f}){extra}"
              f"{'  (' + budget + ')' if budget else ''}  [{seconds[n]:.0f} s]", flush=True)
        suite = SuiteResult(natural, dict(results), min(results, key=lambda k:
                                                      results[k].mean))
        d = suite.to_json()
        d.update(agent=agent_path, raw_env_steps_per_s=raw, seconds=seconds,
                 budgets=budgets)
        Path(args.out).write_text(json.dumps(d, indent=1))
    suite = SuiteResult(natural, results, min(results, key=lambda k: results[k].mean))
    label = agent_path.removeprefix("pretrained:")
    print()
    print(format_markdown(suite, label))
    print()
    print(format_latex(suite, label))
    if "optimal" in results and not math.isnan(natural.mean):
        print(f"\noptimal / natural = {results['optimal'].mean / natural.mean:.1%} "
              f"(goal <= 25%; paper 636/3167 = 20%)")
    if "paad" in results and "optimal" in results:
        k = max(len(seeds), 1)
        print(f"PA-AD {results['paad'].mean:.0f} vs optimal {results['optimal'].mean:.0f} "
              f"({args.paad_steps} vs {args.optimal_steps} adversary steps per run, "
              f"{k} run(s) each)")
        for n in ("optimal", "paad"):
            for settings, mean in results[n].grid:
                print(f"  {n} train_seed {settings.get('train_seed')}: {mean:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
