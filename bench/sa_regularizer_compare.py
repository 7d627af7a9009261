"""The SA regulariser, observation statistics and policy std of SA-PPO Hopper agents, compared.

Why is the released SA-PPO Hopper agent so much more robust than ours? This measures, on the
same states, what SA-PPO's training minimises: the SA regulariser

    R = E_s [ max_{|s' - s|_inf <= eps} sum_j ((mu_j(s') - mu_j(s)) / sigma_j)^2 ]

by the convex bounds the training uses (:func:`samdp.deep.methods.sa_reg.sa_regularizer_convex`: IBP,
which the training's mix reaches at the end of its ramp (IBP weight 1), CROWN-IBP, and the
tighter CROWN) and by SGLD (10 steps, a lower estimate of the max), at the attack radius
(Hopper 0.075, in each agent's own normalised units), for each agent:

* ``released``: the authors' SA-PPO (convex) Hopper agent
  (``samdp.deep.agents.published.load_published(...model-sappo-convex-hopper.model, env_id="Hopper-v5")``);
* ``ours``: our SA-PPO Hopper-v5 agent at the end of its 2M-step training (a run folder,
  ``agent.pt`` or ``pretrained:NAME``; its training log's last rows are printed beside it);
* ``ppo``: our shipped PPO Hopper agent (``pretrained:hopper-ppo``), an unregularised reference.

States: the raw observations of ``--episodes`` deterministic natural episodes of each agent
(episode seeds 10000, 10001, ...; at most ``--max-steps`` steps each), pooled; each agent
normalises them with its own frozen statistics. With ``--mad``, also the true states of each
agent's episodes under MAD (:class:`samdp.deep.attacks.mad.MADAttack`, radius ``--eps``), each
set on its own (``NAME@mad``; not in the pool), and with ``--paad LABEL=DIRECTOR`` the true
states of agent LABEL's episodes under PA-AD with that trained director (``LABEL@paad``;
``LABEL@paad2`` for a second director, which may have been trained against another agent); under
an attack, also how far the perturbation moved the agent's action at each step (``sum_j
((mu_j(s_hat) - mu_j(s)) / sigma_j)^2`` on the clipped actions, the quantity the regulariser
bounds). Printed per agent and per state source:
the regulariser by each bound and by SGLD (mean and 90th percentile over the states), the policy
std (min / mean / max over action dimensions), the observation normaliser (mean and std per
dimension; the std's ratio to the released agent's) and the normalised states (mean |s|, the
fraction at the clip), and, for a run folder, the last rows of its training log.

Usage::

    OMP_NUM_THREADS=1 python bench/sa_regularizer_compare.py
    OMP_NUM_THREADS=1 python bench/sa_regularizer_compare.py --mad   # and under MAD
    python bench/sa_regularizer_compare.py --ours runs/hopper-sa-ppo-s1 --episodes 3
    python bench/sa_regularizer_compare.py --agent mine=runs/x --json out.json
    python bench/sa_regularizer_compare.py --paad ours=runs/sweep/trials/ID/attack  # PA-AD
"""

from __future__ import annotations

import argparse
import csv
import gzip
import json
import os
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

RELEASED = "/work/shared/released-agents/atla/SAPPO/model-sappo-convex-hopper.model"
OURS = "bench/campaign/hopper-sa-ppo-s0"  # seed 0 of bench/sweeps/hopper_v5_seeds.yaml
PPO = "pretrained:hopper-ppo"
ENV = "Hopper-v5"
EVAL_SEED = 10_000
BOUNDS = ("ibp", "crown-ibp", "crown")


def load(spec: str, env_id: str = ENV) -> Any:
    """An agent for ``env_id`` from ``published:PATH`` / a ``.model`` file, a run folder,
    ``agent.pt`` or ``pretrained:NAME``."""
    from samdp.deep.agents.adapters import load_victim

    if spec.endswith(".model") and not spec.startswith("published:"):
        spec = f"published:{spec}"
    return load_victim(spec, env_id)


def states(agent: Any, episodes: int, max_steps: int, attack_eps: float | None = None,
           director: str | None = None, env_id: str = ENV
           ) -> tuple[np.ndarray, list[float], np.ndarray]:
    """Raw observations of ``episodes`` deterministic episodes, their returns, and the squared
    change of the mean action the perturbation caused at each step, ``sum_j ((mu_j(s_hat) -
    mu_j(s)) / sigma_j)^2`` (0 without an attack): natural, with the agent's observations
    perturbed by MAD at radius ``attack_eps``, or (with ``director``, a PA-AD director file or
    attack folder) by PA-AD with that director at ``attack_eps``. The true states are recorded.
    Natural episodes of an LSTM agent carry its memory; the attacks here take MLP agents."""
    import gymnasium as gym

    from samdp.deep.attacks.mad import MADAttack
    from samdp.deep.attacks.optimal import load_trained_adversary
    from samdp.deep.attacks.paad import PAADAttack

    if attack_eps is not None and agent.recurrent:
        raise ValueError("states under an attack are measured for MLP agents only")
    env = gym.make(env_id)
    d = load_trained_adversary(director, agent, "direction") if director else None
    sigma = agent.policy_std().detach().numpy().astype(np.float64)
    obs_all, rets, moved = [], [], []
    for k in range(episodes):
        obs, _ = env.reset(seed=EVAL_SEED + k)
        attack = None
        if attack_eps is not None:
            attack = (PAADAttack(agent, d, attack_eps, seed=k) if d is not None
                      else MADAttack(agent, attack_eps, seed=k))
            attack.reset(1, EVAL_SEED + k)
        ret, memory = 0.0, None
        for _ in range(max_steps):
            obs_all.append(np.asarray(obs, np.float64))
            if attack is None:
                a, memory = agent.act(obs, memory)
                moved.append(0.0)
            else:
                x0 = agent.normalize(obs)
                x = attack.perturb(x0[None])[0]
                a, _ = agent.act_normalized(x)
                a0, _ = agent.act_normalized(x0)
                moved.append(float((((np.asarray(a, np.float64) - a0) / sigma) ** 2).sum()))
            obs, r, term, trunc, _ = env.step(a)
            ret += float(r)
            if term or trunc:
                break
        rets.append(ret)
    env.close()
    return np.stack(obs_all), rets, np.asarray(moved)


def regulariser(agent: Any, raw: np.ndarray, eps: float, seed: int = 0) -> dict[str, Any]:
    """Per-state regulariser values of ``agent`` on raw states ``raw`` (its own normalisation):
    one array per bound and ``sgld``."""
    from samdp.deep.methods.sa_reg import sa_regularizer_convex, sa_regularizer_sgld

    net = agent.policy_net
    x = torch.from_numpy(agent.normalize(raw))
    out: dict[str, Any] = {}
    with torch.no_grad():
        for m in BOUNDS:
            out[m] = sa_regularizer_convex(net, None, x, eps, method=m, ibp_weight=0.0,
                                           reduction="none").numpy()
    g = torch.Generator().manual_seed(seed)
    out["sgld"] = sa_regularizer_sgld(net, None, x, eps, steps=10, generator=g,
                                      reduction="none").detach().numpy()
    out["x"] = x.numpy()
    return out


def log_tail(spec: str, rows: int = 5) -> list[dict[str, str]]:
    """The last ``rows`` rows of a run folder's training log (``log.csv`` or ``log.csv.gz``)."""
    p = Path(spec)
    if spec.startswith("pretrained:"):
        from samdp.deep.agents.agent import PRETRAINED_DIR

        p = Path(PRETRAINED_DIR) / spec.split(":", 1)[1]
    if p.is_file():
        p = p.parent
    for name, opener in (("log.csv", open), ("log.csv.gz", gzip.open)):
        f = p / name
        if f.exists():
            with opener(f, "rt") as fh:
                return list(csv.DictReader(fh))[-rows:]
    return []


def log_columns(spec: str, wanted: tuple[str, ...], rows: int = 5) -> list[dict[str, str]]:
    """The last ``rows`` rows of a run folder's training log, restricted to the ``wanted``
    columns it has (empty cells left out); ``[]`` without a log."""
    tail = log_tail(spec, rows)
    keys = [c for c in wanted if tail and c in tail[-1]]
    return [{c: row[c] for c in keys if row[c] != ""} for row in tail]


def moved_stats(moved: np.ndarray) -> dict[str, float]:
    """Mean, median and 90th percentile of the per-step squared action change."""
    return {"mean": float(moved.mean()), "median": float(np.median(moved)),
            "q90": float(np.quantile(moved, 0.9))}


def moved_text(moved: np.ndarray) -> str:
    m = moved_stats(moved)
    return f"mean {m['mean']:.3g}, median {m['median']:.3g}, q90 {m['q90']:.3g} (sq. std units)"


def fmt(v: float) -> str:
    return f"{v:.3g}" if abs(v) < 1e4 else f"{v:.3e}"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--released", default=RELEASED, help="the released SA-PPO Hopper file")
    p.add_argument("--ours", default=OURS, help="our SA-PPO Hopper agent at the end of training")
    p.add_argument("--ppo", default=PPO, help="an unregularised reference agent ('' to skip)")
    p.add_argument("--agent", action="append", default=[], metavar="LABEL=SPEC",
                   help="another agent to measure (repeatable)")
    p.add_argument("--eps", type=float, default=0.075)
    p.add_argument("--episodes", type=int, default=5)
    p.add_argument("--max-steps", type=int, default=1000)
    p.add_argument("--mad", action="store_true",
                   help="also the states of each agent's episodes under MAD at eps")
    p.add_argument("--paad", action="append", default=[], metavar="LABEL=DIRECTOR",
                   help="also the states of agent LABEL's episodes under PA-AD at eps with this "
                        "trained director (a director.pt or its attack folder; repeatable)")
    p.add_argument("--json", help="also write the figures to this file")
    args = p.parse_args()
    torch.set_num_threads(1)
    specs = {"released": args.released, "ours": args.ours}
    if args.ppo:
        specs["ppo"] = args.ppo
    for a in args.agent:
        label, _, spec = a.partition("=")
        specs[label] = spec
    t0 = time.time()
    print(f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, {platform.node()}, "
          f"{os.cpu_count()} cpus, torch {torch.__version__}; {ENV}, eps {args.eps}, "
          f"{args.episodes} episodes per agent (seeds {EVAL_SEED}+), at most {args.max_steps} "
          f"steps each")
    agents = {k: load(v) for k, v in specs.items()}
    pools: dict[str, np.ndarray] = {}
    out: dict[str, Any] = {"env": ENV, "eps": args.eps, "episodes": args.episodes,
                           "specs": specs, "agents": {}}
    for k, a in agents.items():
        raw, rets, _ = states(a, args.episodes, args.max_steps)
        pools[k] = raw
        print(f"  states of {k}: {len(raw)} (natural returns "
              f"{', '.join(f'{r:.0f}' for r in rets)})")
        out["agents"][k] = {"spec": specs[k], "natural_returns": rets, "n_states": len(raw)}
        if args.mad:
            raw, rets, moved = states(a, args.episodes, args.max_steps, args.eps)
            pools[f"{k}@mad"] = raw
            print(f"  states of {k} under MAD: {len(raw)} (returns "
                  f"{', '.join(f'{r:.0f}' for r in rets)}; action moved {moved_text(moved)})")
            out["agents"][k].update(mad_returns=rets, n_states_mad=len(raw),
                                    mad_action_moved=moved_stats(moved))
    for item in args.paad:
        k, _, director = item.partition("=")
        if k not in agents:
            raise SystemExit(f"--paad {item}: no agent labelled {k!r} (have {sorted(agents)})")
        raw, rets, moved = states(agents[k], args.episodes, args.max_steps, args.eps, director)
        n = sum(src.startswith(f"{k}@paad") for src in pools)
        pools[f"{k}@paad{n + 1 if n else ''}"] = raw  # a second director: LABEL@paad2
        print(f"  states of {k} under PA-AD ({director}): {len(raw)} (returns "
              f"{', '.join(f'{r:.0f}' for r in rets)}; action moved {moved_text(moved)})")
        out["agents"][k].update(paad_director=director, paad_returns=rets,
                                n_states_paad=len(raw), paad_action_moved=moved_stats(moved))
    pooled = np.concatenate([v for k, v in pools.items() if "@" not in k])
    ref = agents["released"].normalizer.rms
    print("\nSA regulariser (squared policy-std units; mean over the states, 90th percentile in "
          "brackets), per agent and state source:")
    head = f"{'agent':9s} {'states':12s} " + " ".join(f"{m:>19s}" for m in (*BOUNDS, "sgld"))
    print(head)
    for k, a in agents.items():
        rec = out["agents"][k]
        sources = {**pools, "pooled": pooled}
        for src, raw in sources.items():
            r = regulariser(a, raw, args.eps)
            cells = []
            for m in (*BOUNDS, "sgld"):
                mean, q90 = float(np.mean(r[m])), float(np.quantile(r[m], 0.9))
                rec.setdefault("regulariser", {}).setdefault(src, {})[m] = {"mean": mean,
                                                                             "q90": q90}
                cells.append(f"{fmt(mean):>9s} ({fmt(q90):>7s})")
            print(f"{k:9s} {src:12s} " + " ".join(cells))
            if src == "pooled":
                x = r["x"]
                clip = a.normalizer.clip
                rec["normalised_states"] = {"mean_abs": float(np.abs(x).mean()),
                                            "max_abs": float(np.abs(x).max()),
                                            "frac_clipped": float((np.abs(x) >= clip).mean())}
    print("\npolicy std (min / mean / max over action dimensions), observation normaliser:")
    for k, a in agents.items():
        rec = out["agents"][k]
        std = a.policy_std().detach().numpy().astype(float)
        rms = a.normalizer.rms
        s = np.asarray(rms.std, float)
        rec["policy_std"] = {"min": float(std.min()), "mean": float(std.mean()),
                             "max": float(std.max()), "all": std.tolist()}
        rec["obs_stats"] = {"count": int(rms.count), "mean": np.asarray(rms.mean).tolist(),
                            "std": s.tolist(), "clip": float(a.normalizer.clip),
                            "std_ratio_to_released": (s / np.asarray(ref.std, float)).tolist()}
        ns = rec["normalised_states"]
        print(f"{k:9s} std {std.min():.3f} / {std.mean():.3f} / {std.max():.3f} "
              f"({', '.join(f'{v:.3f}' for v in std)}); normaliser count {int(rms.count)}, "
              f"clip {a.normalizer.clip:g}; pooled states normalised: mean |s| "
              f"{ns['mean_abs']:.3f}, max {ns['max_abs']:.2f}, at the clip "
              f"{ns['frac_clipped']:.2%}")
        print(f"{'':9s} obs std   {' '.join(f'{v:7.3f}' for v in s)}")
        print(f"{'':9s} / released {' '.join(f'{v:7.2f}' for v in s / np.asarray(ref.std))}")
        print(f"{'':9s} obs mean  {' '.join(f'{v:7.3f}' for v in np.asarray(rms.mean))}")
        tail = log_columns(specs[k], ("iteration", "sa_eps", "sa_beta", "sa_reg", "std",
                                      "std_min", "std_max", "ep_return_100"))
        if tail:
            rec["log_tail"] = tail
            print(f"{'':9s} training log, last {len(tail)} rows: " + "; ".join(
                ", ".join(f"{c} {fmt(float(v))}" for c, v in row.items()) for row in tail[-2:]))
    out["seconds"] = time.time() - t0
    print(f"\n({out['seconds']:.0f} s)")
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1, default=float))


if __name__ == "__main__":
    main()
