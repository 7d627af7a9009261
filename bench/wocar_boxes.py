"""Width of WocaR-PPO's action box by bound method and radius, against a sampled range.

    python bench/wocar_boxes.py runs/hopper-wocar/agent.pt            # eps 0.01 and the agent's eps
    python bench/wocar_boxes.py pretrained:hopper-ppo --eps 0.01 0.075

For the states of one deterministic episode of the agent (normalised observations), prints the
mean width of the box of policy means over the l_inf ball (samdp.deep.methods.wocar.action_box) for IBP,
CROWN-IBP and CROWN, next to the sampled range (min / max over 400 points of the ball per state:
uniform points and vertices), which is a lower bound of the true range that every sound box
contains; and the CPU time of each box on 2048 states.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
import torch

from samdp.deep.agents.agent import load_agent
from samdp.deep.methods.crown import BOUND_METHODS
from samdp.deep.methods.wocar import action_box


def episode_states(agent, env_id: str, seed: int = 0, max_steps: int = 1000) -> torch.Tensor:
    env = gym.make(env_id)
    obs, _ = env.reset(seed=seed)
    states = []
    for _ in range(max_steps):
        states.append(agent.normalize(obs))
        a, _ = agent.act(obs)
        obs, _, term, trunc, _ = env.step(a)
        if term or trunc:
            break
    env.close()
    return torch.from_numpy(np.asarray(states, dtype=np.float32))


def sampled_range(net, x: torch.Tensor, eps: float, points: int = 400) -> torch.Tensor:
    g = torch.Generator().manual_seed(0)
    with torch.no_grad():
        lo = net(x).clone()
        hi = lo.clone()
        for k in range(points):
            u = 2 * torch.rand(x.shape, generator=g) - 1
            m = net(x + eps * (torch.sign(u) if k % 2 else u))
            lo, hi = torch.minimum(lo, m), torch.maximum(hi, m)
    return hi - lo


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("agent", help="agent file or pretrained:NAME (an MLP policy)")
    p.add_argument("--eps", type=float, nargs="+", help="radii (default 0.01 and the agent's eps)")
    args = p.parse_args()
    torch.set_num_threads(1)
    agent = load_agent(args.agent)
    env_id = agent.meta["env_id"]
    eps_list = args.eps or [0.01, float(agent.meta["config"].get("eps", 0.075))]
    x = episode_states(agent, env_id)
    net = agent.policy_net
    print(f"{args.agent} ({env_id}), {x.shape[0]} states of one episode")
    for eps in eps_list:
        widths = {m: float(action_box(net, x, eps, m).width.mean()) for m in BOUND_METHODS}
        s = float(sampled_range(net, x, eps).mean())
        print(f"eps {eps:g}: " + ", ".join(f"{m} {w:.3f}" for m, w in widths.items())
              + f"; sampled range >= {s:.3f}")
    xb = x[torch.randint(0, x.shape[0], (2048,), generator=torch.Generator().manual_seed(0))]
    for m in BOUND_METHODS:
        c0 = time.process_time()
        for _ in range(5):
            action_box(net, xb, eps_list[-1], m)
        print(f"{m}: {(time.process_time() - c0) / 5 * 1e3:.1f} ms CPU per 2048 states")


if __name__ == "__main__":
    main()
