"""WocaR's worst-action PGD: the numpy path against autograd (its peer), same run, same inputs.

    python bench/wocar_worst_action.py [--env Hopper-v5] [--repeats 5]

One iteration's batch of the env's WocaR-PPO preset (2048 successor observations from a rollout
of an untrained agent, their action boxes by the preset's bound and radius, the critic at its
initialisation), then :func:`samdp.deep.methods.wocar.worst_action` with the preset's PGD steps, numpy
and autograd alternately. Prints the median seconds of each, their ratio, and the fraction of
action coordinates on which the two paths agree exactly.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from samdp.deep import resolve_config
from samdp.deep.engine.threads import set_threads
from samdp.deep.methods import get_method
from samdp.deep.methods.wocar import action_box, worst_action


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", default="Hopper-v5")
    p.add_argument("--repeats", type=int, default=5)
    args = p.parse_args(argv)
    set_threads(1)
    cfg = resolve_config(args.env, "wocar-ppo", overrides={"tensorboard": False, "threads": 1},
                         where="bench")
    trainer = get_method("wocar-ppo").load_trainer()(cfg)
    buf = trainer.collect()[0]
    nxt = torch.from_numpy(buf.next_obs.reshape(-1, trainer.obs_dim))
    box = action_box(trainer.policy_net, nxt, cfg.box_eps, cfg.wocar_bound)
    times: dict[bool, list[float]] = {True: [], False: []}
    out = {}
    for _ in range(args.repeats):
        for numpy in (True, False):
            t0 = time.perf_counter()
            out[numpy] = worst_action(trainer.q_net, nxt, box, cfg.wocar_pgd_steps, numpy=numpy)
            times[numpy].append(time.perf_counter() - t0)
    t_np, t_ag = (statistics.median(times[k]) for k in (True, False))
    same = float((out[True] == out[False]).float().mean())
    print(f"{args.env}: batch {nxt.shape[0]}, {cfg.wocar_pgd_steps} PGD steps, "
          f"{args.repeats} repeats")
    print(f"numpy    {t_np:.3f} s\nautograd {t_ag:.3f} s\nratio    {t_ag / t_np:.2f}x")
    print(f"identical action coordinates: {same:.4f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
