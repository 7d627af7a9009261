"""Per-iteration cost of WocaR-PPO against plain PPO and SA-PPO (SGLD) on Hopper-v5, same run.

    python bench/wocar_overhead.py                 # 3 timed iterations per method, 1 warm-up
    python bench/wocar_overhead.py --iterations 5

Each method uses its Hopper preset (2048 steps per iteration, 10 epochs, 32 minibatches) and is
timed at the middle of a 2M-step run (iteration index set to 488 of 977: the SA regulariser's
radius and the advantage weight are at their full / half values, so every part does its full
work). The last line is WocaR-PPO with the autograd update (the SGLD regulariser and the PPO
step in torch, ``update_backend = "torch"``), the peer of the numpy fast paths. Methods are run
round-robin, one iteration each per round, so a busy machine slows them
alike. Prints wall and CPU seconds per iteration (median over the timed rounds), the rollout /
update split, the critic's share (``wocar_s``) and the ratio to PPO.
"""

from __future__ import annotations

import argparse
import statistics
import time

from samdp.deep import resolve_config
from samdp.deep.methods import get_method

METHODS = {  # name: (method, --set overrides, update backend)
    "ppo": ("ppo", [], "numpy"),
    "sa-ppo (sgld, 10 steps)": ("sa-ppo", ["sa_method=sgld", "sa_sgld_steps=10"], "numpy"),
    "wocar-ppo critic only (kappa 0)": ("wocar-ppo", ["kappa=0"], "numpy"),
    "wocar-ppo": ("wocar-ppo", [], "numpy"),
    "wocar-ppo, torch update (reference)": ("wocar-ppo", [], "torch"),
}


def build(method: str, sets: list[str], backend: str):
    overrides = dict(kv.split("=", 1) for kv in ["tensorboard=false", *sets])
    cfg = resolve_config(env_id="Hopper-v5", method=method, seed=0, threads=1, overrides=overrides)
    tr = get_method(method).load_trainer()(cfg)
    tr.iteration = cfg.num_iterations // 2
    tr.update_backend = backend
    return tr


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--iterations", type=int, default=3, help="timed rounds (default 3)")
    args = p.parse_args()
    trainers = {name: build(*m) for name, m in METHODS.items()}
    rows: dict[str, list[dict[str, float]]] = {name: [] for name in trainers}
    for r in range(args.iterations + 1):
        for name, tr in trainers.items():
            w0, c0 = time.perf_counter(), time.process_time()
            st = tr.iterate()
            st["wall"], st["cpu"] = time.perf_counter() - w0, time.process_time() - c0
            if r > 0:  # round 0 warms up
                rows[name].append(st)

    def med(name: str, key: str) -> float:
        return statistics.median(s.get(key, 0.0) for s in rows[name])

    base_wall, base_cpu = med("ppo", "wall"), med("ppo", "cpu")
    print(f"Hopper-v5, 2048 steps/iteration, median of {args.iterations} iterations")
    print(f"{'method':36s} {'wall s':>7s} {'cpu s':>7s} {'rollout':>8s} {'update':>7s} "
          f"{'critic':>7s} {'x PPO (cpu)':>11s}")
    for name in trainers:
        print(f"{name:36s} {med(name, 'wall'):7.2f} {med(name, 'cpu'):7.2f} "
              f"{med(name, 'rollout_s'):8.2f} {med(name, 'update_s'):7.2f} "
              f"{med(name, 'wocar_s'):7.2f} {med(name, 'cpu') / base_cpu:11.2f}")
    print(f"(PPO wall {base_wall:.2f} s)")
    for tr in trainers.values():
        tr.close()


if __name__ == "__main__":
    main()
