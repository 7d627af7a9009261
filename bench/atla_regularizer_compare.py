"""The SA regulariser, observation statistics and policy std of LSTM agents, compared on one env.

The ATLA-PPO (LSTM) + SA agents of the authors and ours, on the same states: what the method's
training minimises, the SA regulariser of an LSTM policy

    R = E_s [ max_{|s' - s|_inf <= eps} sum_j ((mu_j(s') - mu_j(s)) / sigma_j)^2 ]

estimated as training estimates it (:func:`samdp.deep.methods.sa_ppo.sa_regularizer_lstm`: SGLD
over 100-step chunks of an episode, all real steps of a chunk perturbed together, the policy's
memory entering each chunk carried from the clean sequence), here with 10 SGLD steps (training:
2) at the attack radius of the environment (HalfCheetah 0.15), in each agent's own normalised
units. Agents:

* ``released``: the authors' ATLA-PPO (LSTM) + SA agent of the environment
  (``atla/ATLA-LSTM-SAPPO/model-atla-lstm-sappo-<env>.model``, loaded by
  :func:`samdp.deep.agents.published.load_published`);
* ``--agent LABEL=SPEC`` (repeatable): ours (a run folder, ``agent.pt``, ``pretrained:NAME``);
  default the shipped ``pretrained:<env>-atla-ppo-lstm-sa``.

States: the raw observations of ``--episodes`` deterministic natural episodes of each agent
(seeds 10000, 10001, ...), each agent normalising them with its own frozen statistics and
carrying its own memory along them. Printed per agent and state source: the regulariser (mean
over the episodes' steps; the episodes' range in brackets), then the policy std and the
observation normaliser (its std's ratio to the released agent's), and a run folder's last
training-log rows.

Usage::

    OMP_NUM_THREADS=1 python bench/atla_regularizer_compare.py --env HalfCheetah-v5
    python bench/atla_regularizer_compare.py --env Hopper-v5 --agent s1=runs/x --json out.json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from sa_regularizer_compare import EVAL_SEED, load, log_columns  # noqa: E402

RELEASED = "/work/shared/released-agents/atla/ATLA-LSTM-SAPPO/model-atla-lstm-sappo-{env}.model"
FAMILY_FILE = {"Hopper": "hopper", "Walker2d": "walker", "HalfCheetah": "halfcheetah",
               "Ant": "ant"}
CHUNK = 100


def episodes(agent: Any, env_id: str, n: int, max_steps: int) -> tuple[list[np.ndarray],
                                                                        list[float]]:
    """Raw observation sequences ``(T_k, D)`` of ``n`` deterministic natural episodes of
    ``agent`` (its memory carried through each), and their returns."""
    import gymnasium as gym

    env = gym.make(env_id)
    seqs, rets = [], []
    for k in range(n):
        obs, _ = env.reset(seed=EVAL_SEED + k)
        memory, ret, seq = None, 0.0, []
        for _ in range(max_steps):
            seq.append(np.asarray(obs, np.float64))
            a, memory = agent.act(obs, memory)
            obs, r, term, trunc, _ = env.step(a)
            ret += float(r)
            if term or trunc:
                break
        seqs.append(np.stack(seq))
        rets.append(ret)
    env.close()
    return seqs, rets


def regulariser(agent: Any, seq: np.ndarray, eps: float, steps: int, seed: int = 0,
                absolute: bool = False) -> float:
    """The SA regulariser of LSTM ``agent`` along one raw observation sequence ``seq`` (T, D):
    SGLD over its ``CHUNK``-step pieces, the mean over its T steps. ``absolute``: with sigma = 1,
    the largest squared change of the mean action itself (action units), which does not depend
    on the policy's std."""
    import copy

    from samdp.deep.methods.sa_ppo import sa_regularizer_lstm

    net = agent.policy_net
    if absolute:
        net = copy.deepcopy(net)
        with torch.no_grad():
            net.log_std.zero_()
    x = torch.from_numpy(agent.normalize(seq)).float()[None]  # (1, T, D)
    starts = net.chunk_states(x, CHUNK)
    T, n = x.shape[1], len(starts)
    chunks = torch.zeros(n, CHUNK, x.shape[2])
    mask = torch.zeros(n, CHUNK, dtype=torch.bool)
    for k in range(n):
        piece = x[0, k * CHUNK:(k + 1) * CHUNK]
        chunks[k, :len(piece)] = piece
        mask[k, :len(piece)] = True
    h = torch.cat([s.h for s in starts], dim=1)
    c = torch.cat([s.c for s in starts], dim=1)
    state = type(starts[0])(h, c)
    with torch.no_grad():
        mean = net(chunks, state)[0]
    g = torch.Generator().manual_seed(seed)
    with torch.enable_grad():
        v = sa_regularizer_lstm(net, chunks, state, mean, mask, eps, steps=steps, generator=g)
    assert int(mask.sum()) == T
    return float(v.detach())


def main() -> None:
    from samdp.deep.attacks.protocol import default_eps

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--env", default="HalfCheetah-v5")
    p.add_argument("--released", help="the released ATLA-PPO (LSTM) + SA file (default: the "
                                      "environment's in ../shared/released-agents/)")
    p.add_argument("--agent", action="append", default=[], metavar="LABEL=SPEC",
                   help="our agent(s) to measure (default: pretrained:<env>-atla-ppo-lstm-sa)")
    p.add_argument("--eps", type=float, help="radius (default: the environment's attack eps)")
    p.add_argument("--episodes", type=int, default=3)
    p.add_argument("--max-steps", type=int, default=1000)
    p.add_argument("--sgld-steps", type=int, default=10)
    p.add_argument("--json", help="also write the figures to this file")
    args = p.parse_args()
    torch.set_num_threads(1)
    fam = args.env.split("-")[0]
    eps = args.eps if args.eps is not None else default_eps(args.env)
    specs = {"released": args.released or RELEASED.format(env=FAMILY_FILE[fam])}
    for a in args.agent or [f"ours=pretrained:{fam.lower()}-atla-ppo-lstm-sa"]:
        label, _, spec = a.partition("=")
        specs[label] = spec
    t0 = time.time()
    print(f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, {platform.node()}, "
          f"{os.cpu_count()} cpus, torch {torch.__version__}; {args.env}, eps {eps}, "
          f"{args.episodes} natural episodes per agent (seeds {EVAL_SEED}+), SGLD "
          f"{args.sgld_steps} steps over {CHUNK}-step chunks")
    agents = {k: load(v, args.env) for k, v in specs.items()}
    for k, a in agents.items():
        if not a.recurrent:
            raise SystemExit(f"{k} ({specs[k]}) is not an LSTM agent")
    out: dict[str, Any] = {"env": args.env, "eps": eps, "episodes": args.episodes,
                           "sgld_steps": args.sgld_steps, "specs": specs, "agents": {}}
    seqs: dict[str, list[np.ndarray]] = {}
    for k, a in agents.items():
        seqs[k], rets = episodes(a, args.env, args.episodes, args.max_steps)
        print(f"  episodes of {k}: returns {', '.join(f'{r:.0f}' for r in rets)}")
        out["agents"][k] = {"spec": specs[k], "natural_returns": rets}
    print("\nSA regulariser by SGLD, in squared policy-std units (what training minimises) and "
          "with sigma = 1 (squared action units); mean over the steps, the episodes' range in "
          "brackets:")
    for k, a in agents.items():
        for key, absolute in (("regulariser", False), ("absolute", True)):
            rec = out["agents"][k].setdefault(key, {})
            cells = []
            for src, ss in seqs.items():
                v = [regulariser(a, s, eps, args.sgld_steps, seed=i, absolute=absolute)
                     for i, s in enumerate(ss)]
                mean = float(np.average(v, weights=[len(s) for s in ss]))
                rec[src] = {"mean": mean, "per_episode": v}
                cells.append(f"on {src} {mean:.4f} ({min(v):.4f}-{max(v):.4f})")
            print(f"  {k:10s} {'sigma=1' if absolute else 'std units'}: " + "; ".join(cells))
    print("\npolicy std (min / mean / max over action dimensions), observation normaliser:")
    ref = np.asarray(agents["released"].normalizer.rms.std, float)
    for k, a in agents.items():
        rec = out["agents"][k]
        std = a.policy_std().detach().numpy().astype(float)
        rms = a.normalizer.rms
        s = np.asarray(rms.std, float)
        rec["policy_std"] = std.tolist()
        rec["obs_std_ratio_to_released"] = (s / ref).tolist()
        ratio = s / ref
        print(f"  {k:10s} std {std.min():.3f} / {std.mean():.3f} / {std.max():.3f}; normaliser "
              f"count {int(rms.count)}, clip {a.normalizer.clip:g}; obs std / released: median "
              f"{np.median(ratio):.2f}, range {ratio.min():.2f}-{ratio.max():.2f}")
        tail = log_columns(specs[k], ("iteration", "sa_eps", "sa_reg", "std", "ep_return_100"))
        if tail:
            rec["log_tail"] = tail
            print(f"  {'':10s} training log, last row: " + ", ".join(
                f"{c} {v}" for c, v in tail[-1].items()))
    out["seconds"] = time.time() - t0
    print(f"\n({out['seconds']:.0f} s)")
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1, default=float))


if __name__ == "__main__":
    main()
