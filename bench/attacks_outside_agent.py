"""An outside agent under the full attack suite: a Stable-Baselines3 PPO on Hopper-v5.

    python bench/attacks_outside_agent.py                       # train SB3 PPO 1M steps, then attack
    python bench/attacks_outside_agent.py --model runs/sb3/ppo.zip --vecnormalize runs/sb3/vn.pkl
    python bench/attacks_outside_agent.py --train-steps 4096 --episodes 2 --attacks random,mad \\
        --attack-steps 2048                                    # a smoke run (seconds to minutes)
    python bench/attacks_outside_agent.py --model M.zip --vecnormalize V.pkl \\
        --set optimal.select_every=10 paad.steps=300000 paad.select_every=10 \\
        --peer-attacks random,critic,mad,snooping,rs           # the recorded protocol

The SB3 agent (``PPO("MlpPolicy")`` with SB3's defaults and ``VecNormalize``, the setting of
``bench/ppo_vs_sb3.py``) is trained here or loaded, then :func:`samdp.deep.evaluate_robustness`
runs the natural episodes and every attack (the learned ones train their adversary against the SB3
policy) at the paper's Hopper eps, 0.075 in the ``VecNormalize`` units the policy sees. The peer
in the same run is our own PPO agent (``--peer``, default ``pretrained:hopper-ppo``) under the
same attacks and budgets. Prints one markdown row per agent, worst attack in bold; writes both
suites' JSON to ``--out``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path


def train_sb3(steps: int, seed: int, out: Path) -> tuple[Path, Path]:
    """Train SB3 PPO (defaults, ``VecNormalize``) on Hopper-v5; return (model.zip, stats.pkl)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    venv = VecNormalize(make_vec_env("Hopper-v5", n_envs=1, seed=seed))
    model = PPO("MlpPolicy", venv, seed=seed, device="cpu")
    t0 = time.perf_counter()
    model.learn(steps)
    print(f"trained SB3 PPO for {steps} steps in {time.perf_counter() - t0:.0f} s",
          file=sys.stderr)
    out.mkdir(parents=True, exist_ok=True)
    model.save(out / "sb3_ppo.zip")
    venv.save(str(out / "vecnormalize.pkl"))
    return out / "sb3_ppo.zip", out / "vecnormalize.pkl"


def main() -> int:
    from samdp.deep.cli_args import add_set_argument
    from samdp.deep.evaluate import attack_overrides

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--model", help="a saved SB3 model (.zip); default: train one here")
    p.add_argument("--vecnormalize", help="its VecNormalize statistics (.pkl)")
    p.add_argument("--train-steps", type=int, default=1_000_000)
    p.add_argument("--train-seed", type=int, default=0)
    p.add_argument("--peer", default="pretrained:hopper-ppo",
                   help="our agent attacked the same way in the same run ('none': skip)")
    p.add_argument("--attacks", default="all")
    p.add_argument("--peer-attacks", default=None,
                   help="the attacks run on the peer (default: --attacks); e.g. the untrained "
                        "ones when the peer's learned-attack figures are already known")
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--eps", type=float, default=0.075)
    p.add_argument("--seed", type=int, default=10_000, help="episode i resets with seed+i")
    p.add_argument("--attack-steps", type=int, default=None,
                   help="training budget of the learned attacks (default: the suite's, 1M "
                        "adversary steps)")
    add_set_argument(p, "attack settings, ATTACK.KEY=VALUE (e.g. optimal.select_every=10), on "
                        "both agents")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--out", default="runs/attacks_outside_agent")
    args = p.parse_args()
    overrides = attack_overrides(args.set)
    import torch

    from samdp.deep.agents.adapters import from_sb3
    from samdp.deep.agents.agent import load_agent
    from samdp.deep.atomic_io import write_json_atomic
    from samdp.deep.workflows import attack_suite as S
    from samdp.deep.workflows.robustness_eval import plan_attacks, run_robustness

    torch.set_num_threads(max(1, args.threads))
    out = Path(args.out)
    if args.model:
        model, stats = Path(args.model), args.vecnormalize
    else:
        model, stats = train_sb3(args.train_steps, args.train_seed, out)
    victims = {f"SB3 PPO ({model.name})": from_sb3(model, "Hopper-v5", stats)}
    if args.peer != "none":
        victims[f"PPO ({args.peer})"] = load_agent(args.peer)
    rows, docs = [], {}
    for i, (label, victim) in enumerate(victims.items()):
        t0 = time.perf_counter()
        attacks = args.attacks if i == 0 or args.peer_attacks is None else args.peer_attacks
        names = plan_attacks(victim, attacks)[0]
        res = run_robustness(victim, attacks, args.episodes, args.eps,
                             seed=args.seed, steps=args.attack_steps,
                             out_dir=out / label.split()[0].lower(),
                             overrides={k: v for k, v in overrides.items() if k in names})
        print(f"{label}: {time.perf_counter() - t0:.0f} s", file=sys.stderr)
        rows.append(S.format_markdown(res.suite, label))
        docs[label] = {**res.to_json(), "seconds": round(time.perf_counter() - t0)}
        out.mkdir(parents=True, exist_ok=True)  # saved after every agent: a stopped run keeps it
        write_json_atomic(out / "suites.json", docs)
        print(f"{label}: wrote {out / 'suites.json'}", file=sys.stderr)
    print("\n\n".join(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
