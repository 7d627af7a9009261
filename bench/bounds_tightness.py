"""Tightness and cost of IBP vs CROWN-IBP vs CROWN bounds on a 64-64 tanh policy mean.

Prints, for a Hopper-sized policy (11 -> 64 -> 64 -> 3, orthogonal init as in the reference, and
the same net with weights scaled up to mimic a trained policy), the mean output-bound width of each
method per eps, the SA regulariser (convex upper bound per method, SGLD-10 lower estimate), and the
wall time per batch of 2048 observations (forward bounds, and forward + backward of the
regulariser). Run: ``python bench/bounds_tightness.py [--batch 64]`` (CPU, one thread by
default; SA-PPO evaluates the regulariser on 64-state minibatches, 320 per iteration).
"""

from __future__ import annotations

import argparse
import time

import torch

from samdp.deep.engine.networks import MLPPolicyNet
from samdp.deep.methods.crown import BOUND_METHODS, compute_bounds
from samdp.deep.methods.sa_reg import sa_regularizer_convex, sa_regularizer_sgld


def _time(fn, reps: int) -> str:
    """``"wall / cpu"`` seconds per call (CPU time is the robust one on a shared machine)."""
    fn()  # warm-up
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(reps):
        fn()
    wall, cpu = (time.perf_counter() - t0) / reps, (time.process_time() - c0) / reps
    return f"{wall * 1e3:.1f} / {cpu * 1e3:.1f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--batch", type=int, default=2048)
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    obs = torch.randn(args.batch, 11)
    for label, scale in (("orthogonal init", 1.0), ("weights x2 (trained-like)", 2.0)):
        net = MLPPolicyNet(11, 3)
        with torch.no_grad():
            for m in net.mean_net:
                if isinstance(m, torch.nn.Linear):
                    m.weight.mul_(scale)
            net.mean_net[-1].weight.mul_(100.0)  # undo the 0.01 output gain: O(1) action means
        print(f"\n### 11-64-64-3 tanh, {label}, batch {args.batch}")
        print("| eps | width IBP | width CROWN-IBP | width CROWN | reg IBP | reg CROWN-IBP "
              "| reg CROWN | reg SGLD-10 (lower) |")
        print("|---|---|---|---|---|---|---|---|")
        for eps in (0.01, 0.05, 0.075, 0.15, 0.3):
            with torch.no_grad():
                w = [compute_bounds(net, obs, eps, method=m).width.mean().item() for m in BOUND_METHODS]
                r = [sa_regularizer_convex(net, None, obs, eps, method=m).item() for m in BOUND_METHODS]
            g = torch.Generator().manual_seed(0)
            s = sa_regularizer_sgld(net, None, obs, eps, steps=10, generator=g).item()
            print(f"| {eps} | " + " | ".join(f"{v:.4g}" for v in w + r + [s]) + " |")
    print(f"\n### time per batch of {args.batch}, ms wall / ms CPU, eps 0.075, "
          f"{args.threads} thread(s)")
    print("| method | bounds (no grad) | regulariser forward+backward |")
    print("|---|---|---|")
    for m in BOUND_METHODS:
        def fwd(m=m):
            with torch.no_grad():
                compute_bounds(net, obs, 0.075, method=m)

        def fb(m=m):
            net.zero_grad()
            sa_regularizer_convex(net, None, obs, 0.075, method=m).backward()

        print(f"| {m} | {_time(fwd, args.reps)} | {_time(fb, args.reps)} |")

    def sg():
        net.zero_grad()
        sa_regularizer_sgld(net, None, obs, 0.075, steps=10).backward()

    def plain():
        net.zero_grad()
        net(obs).square().mean().backward()

    print(f"| sgld-10 | - | {_time(sg, args.reps)} |")
    print(f"| (plain forward+backward of the mean) | - | {_time(plain, args.reps)} |")


if __name__ == "__main__":
    main()
