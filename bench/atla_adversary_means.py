"""How hard the adversary an ATLA agent was trained against pushes at the end of training: the
released ATLA-PPO (LSTM) + SA agents' co-trained adversaries beside ours.

    OMP_NUM_THREADS=1 python bench/atla_adversary_means.py               # 2 episodes per agent
    OMP_NUM_THREADS=1 python bench/atla_adversary_means.py --episodes 5

Along each agent's own clean deterministic episodes (seeds 10000+), the co-trained adversary's
mean action ``a`` on the agent's normalised state (the perturbation is ``eps * hardtanh(a)``,
so an entry with ``|a| > 1`` puts that coordinate on the ball's face): the fraction of entries
beyond 1, and the median and mean of ``|a|``. Released: the ``adversary_policy_model`` inside
each ``atla/ATLA-LSTM-SAPPO/model-*.model`` file of ``../shared/released-agents/``
(:func:`samdp.deep.agents.published.load_published_adversary`); ours: ``adversary.pt`` beside
each shipped ``pretrained:<env>-atla-ppo-lstm-sa``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
RELEASED = ROOT.parent / "shared" / "released-agents" / "atla" / "ATLA-LSTM-SAPPO"
#: environment -> (the released file's name part, our shipped agent's name part)
AGENTS = {"Hopper-v5": ("hopper", "hopper"), "Walker2d-v5": ("walker", "walker2d"),
          "HalfCheetah-v5": ("halfcheetah", "halfcheetah"), "Ant-v5": ("ant", "ant")}


def adversary_means(victim: Any, adversary: Any, env_id: str, episodes: int,
                    seed: int = 10000) -> np.ndarray:
    """The adversary's mean ``(steps, obs_dim)`` on the victim's normalised clean states along
    ``episodes`` deterministic episodes of the victim (``reset(seed=seed + k)``)."""
    import gymnasium as gym

    env = gym.make(env_id)
    out = []
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        v_state, a_state = victim.initial_state(1), adversary.initial_state(1)
        done = False
        while not done:
            x = torch.from_numpy(victim.normalize(obs[None].astype(np.float32)).astype(np.float32))
            with torch.no_grad():
                mean, a_state = adversary.policy_mean(x, a_state)
            out.append(mean.numpy()[0])
            act, v_state = victim.act(obs[None], v_state, deterministic=True)
            obs, _, term, trunc, _ = env.step(act[0])
            done = term or trunc
    env.close()
    return np.array(out)


def summary(means: np.ndarray) -> dict[str, float]:
    """Fraction of ``|mean| > 1`` entries, median and mean of ``|mean|``."""
    m = np.abs(means)
    return {"saturated": float((m > 1).mean()), "median": float(np.median(m)),
            "mean": float(m.mean())}


def main(argv: list[str] | None = None) -> int:
    from samdp.deep.agents.agent import PRETRAINED_DIR, load_agent
    from samdp.deep.agents.published import load_published, load_published_adversary
    from samdp.deep.engine.threads import set_threads

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=2, help="episodes per agent (default 2)")
    args = ap.parse_args(argv)
    set_threads(1)
    print("| env | agent | steps | share of entries with abs(mean) > 1 | median abs(mean) | mean abs(mean) |")
    print("|---|---|---|---|---|---|")
    for env_id, (released, ours) in AGENTS.items():
        f = RELEASED / f"model-atla-lstm-sappo-{released}.model"
        pairs = []
        if f.exists():
            v = load_published(f, env_id)
            pairs.append(("released", v, load_published_adversary(f, v)))
        d = PRETRAINED_DIR / f"{ours}-atla-ppo-lstm-sa"
        pairs.append(("ours", load_agent(d / "agent.pt"), load_agent(d / "adversary.pt")))
        for who, victim, adversary in pairs:
            m = adversary_means(victim, adversary, env_id, args.episodes)
            s = summary(m)
            print(f"| {env_id} | {who} | {len(m)} | {s['saturated']:.2f} | {s['median']:.2f} | "
                  f"{s['mean']:.2f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
