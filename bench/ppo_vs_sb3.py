"""Training throughput: samdp.deep PPO, PPO-LSTM and the robust methods vs Stable-Baselines3 PPO.

Hopper-v5, CPU, torch 1 thread each. Same PPO work on the MLP lines: one environment, 64-64 tanh
policy and value networks, n_steps 2048, 10 epochs, 32 minibatches (batch 64), observation
normalisation and reward scaling (SB3: ``VecNormalize``), ``--steps`` environment steps (default
100k, rounded up to whole iterations). samdp PPO-LSTM, SA-PPO (convex), WocaR-PPO,
ATLA-PPO-LSTM+SA, ATLA-PPO, PA-ATLA-PPO, ATLA-PPO-LSTM and PA-ATLA-PPO-LSTM run their Hopper presets
(``samdp/deep/configs/hopper_<method>.json``) for the same number of agent steps, with the
presets' schedules compressed into that budget (SA-PPO's eps and IBP weight ramp over the first
75% of the iterations, so the CROWN-IBP share of the run is about the full run's; its first
iteration, at radius 0, has no regulariser, 1 of N iterations here against 1 of 976 in a 2M-step
run); ATLA's (and PA-ATLA's) time includes its adversary's training (PA-ATLA's: its director's,
and the PA-AD actor's PGD steps in both phases, through the agent's LSTM step for the LSTM
variant).
``sa-ppo-torch-reg`` is SA-PPO with its convex regulariser through torch autograd inside the numpy
PPO step (the path before the numpy regulariser, :mod:`samdp.deep.methods.numpy_convex`), and
``wocar-ppo-torch-critic`` WocaR-PPO with its critic's TD steps in torch (before the numpy ones),
``atla-ppo-lstm-sa-own-forward`` ATLA-PPO-LSTM+SA whose regulariser runs its own LSTM forward at
the SGLD maximiser (the reference path) instead of reusing the search's last forward.
Each line is reported as CPU time per agent step and as a multiple of samdp PPO's, both measured
in the same run (the ratio of the medians over rounds, and each round's ratio); ``--interleave``
trains the method lines side by side, one iteration of each in turn. Also prints raw environment
steps/s with random actions: the ceiling for any PPO. With ``--whole-process`` it also times
``python -m samdp.deep.train --steps N`` as a subprocess (startup and final checkpoint included)
next to the in-process figure.

Stable-Baselines3 is not a dependency of samdp (optional extra ``samdp[sb3]``); install it next to
the pinned torch with ``pip install stable-baselines3`` (then check ``pip show torch``).

Usage::

    python bench/ppo_vs_sb3.py                 # 100k steps each
    python bench/ppo_vs_sb3.py --steps 20480   # quicker
    python bench/ppo_vs_sb3.py --rounds 3      # alternate all lines 3 times, report the medians
    python bench/ppo_vs_sb3.py --only ppo,sb3  # a subset of the lines
    python bench/ppo_vs_sb3.py --only ppo,sa-ppo --interleave  # side by side, iteration by iteration
    OMP_NUM_THREADS=1 python bench/ppo_vs_sb3.py --steps 20480 --interleave --only \
        ppo,ppo-lstm,sa-ppo,sa-ppo-torch-reg,wocar-ppo,wocar-ppo-torch-critic,atla-ppo-lstm-sa

On a shared machine the load changes during a run; ``--rounds`` alternates the lines so that all
see similar load, the load average is printed with each figure, and steps per CPU-second of the
process (``time.process_time``; 1 thread, so ~ wall time on an idle machine) are printed beside
wall-clock steps/s: the CPU figure, and ratios measured in the same run, are the ones that survive
a busy machine.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from typing import Any

import numpy as np

#: lines that run a samdp method with its Hopper preset: line -> (registry name, trainer
#: attributes); ``sa-ppo-torch-reg`` computes the convex regulariser through torch autograd
#: inside the numpy PPO step, the path before :mod:`samdp.deep.methods.numpy_convex`;
#: ``wocar-ppo-torch-critic`` takes the critic's TD steps in torch, the path before the numpy ones;
#: ``atla-ppo-lstm-sa-own-forward`` runs the LSTM regulariser's forward at the SGLD maximiser
#: itself instead of reusing the search's last one
METHOD_LINES: dict[str, tuple[str, dict[str, object]]] = {
    "ppo": ("ppo", {}), "ppo-lstm": ("ppo-lstm", {}), "sa-ppo": ("sa-ppo", {}),
    "sa-ppo-torch-reg": ("sa-ppo", {"numpy_regularizer": False}),
    "wocar-ppo": ("wocar-ppo", {}),
    "wocar-ppo-torch-critic": ("wocar-ppo", {"numpy_critic": False}),
    "atla-ppo-lstm-sa": ("atla-ppo-lstm-sa", {}),
    "atla-ppo-lstm-sa-own-forward": ("atla-ppo-lstm-sa", {"sgld_reuse_forward": False}),
    "atla-ppo": ("atla-ppo", {}), "pa-atla-ppo": ("pa-atla-ppo", {}),
    "atla-ppo-lstm": ("atla-ppo-lstm", {}), "pa-atla-ppo-lstm": ("pa-atla-ppo-lstm", {}),
    "pa-atla-ppo-sa": ("pa-atla-ppo-sa", {}), "pa-atla-ppo-lstm-sa": ("pa-atla-ppo-lstm-sa", {})}
#: every line: the samdp methods, then Stable-Baselines3's PPO
LINES = (*METHOD_LINES, "sb3")


def load() -> float:
    return os.getloadavg()[0]


def raw_env_steps_per_s(n: int, seed: int = 0) -> float:
    import gymnasium as gym

    env = gym.make("Hopper-v5")
    env.reset(seed=seed)
    acts = np.random.default_rng(seed).uniform(-1, 1, size=(n, 3)).astype(np.float32)
    t0, c0 = time.perf_counter(), time.process_time()
    for i in range(n):
        _, _, term, trunc, _ = env.step(acts[i])
        if term or trunc:
            env.reset()
    dt, dc = time.perf_counter() - t0, time.process_time() - c0
    env.close()
    return n / dt, n / dc


def make_trainer(steps: int, seed: int = 0, method: str = "ppo",
                 attrs: dict[str, object] | None = None) -> Any:
    """A trainer of samdp ``method`` on Hopper-v5 with its preset for ``steps`` agent steps, the
    trainer's attributes ``attrs`` set."""
    from samdp.deep.engine.config import config_from_dict, load_config_file, preset_path
    from samdp.deep.methods import get_method

    spec = get_method(method)
    cls = spec.load_trainer()
    d = {"method": method, **spec.overrides}
    if preset_path("Hopper-v5", method).exists():
        d.update(load_config_file(preset_path("Hopper-v5", method)))
    d.update(env_id="Hopper-v5", total_steps=steps, seed=seed, threads=1, tensorboard=False,
             checkpoint_every=0)
    tr = cls(config_from_dict(cls.config_cls, d))
    for k, v in (attrs or {}).items():
        if not hasattr(tr, k):
            raise AttributeError(f"{type(tr).__name__} has no attribute {k!r}")
        setattr(tr, k, v)
    return tr


def ours(steps: int, seed: int = 0, method: str = "ppo",
         attrs: dict[str, object] | None = None) -> tuple[float, float, int]:
    """samdp ``method`` on Hopper-v5 with its preset, the trainer's attributes ``attrs`` set:
    (steps/s wall, steps per CPU-s, steps)."""
    tr = make_trainer(steps, seed, method, attrs)
    t0, c0 = time.perf_counter(), time.process_time()
    while not tr.done:
        tr.iterate()
    dt, dc = time.perf_counter() - t0, time.process_time() - c0
    tr.close()
    return tr.steps / dt, tr.steps / dc, tr.steps


def interleaved(lines: list[str], steps: int, seed: int = 0
                ) -> dict[str, tuple[float, float, int, list[float]]]:
    """The method ``lines`` (keys of :data:`METHOD_LINES`) trained side by side in this
    process, one iteration (ATLA: one round) of each in turn, so that a change of the machine's
    load hits all of them alike. Per line: (agent steps/s wall, agent steps per CPU-s, agent
    steps, the CPU seconds of each of its iterations)."""
    trainers = {k: make_trainer(steps, seed, *METHOD_LINES[k]) for k in lines}
    wall = dict.fromkeys(lines, 0.0)
    cpu: dict[str, list[float]] = {k: [] for k in lines}
    while not all(tr.done for tr in trainers.values()):
        for k, tr in trainers.items():
            if tr.done:
                continue
            t0, c0 = time.perf_counter(), time.process_time()
            tr.iterate()
            wall[k] += time.perf_counter() - t0
            cpu[k].append(time.process_time() - c0)
    out = {}
    for k, tr in trainers.items():
        out[k] = (tr.steps / wall[k], tr.steps / sum(cpu[k]), int(tr.steps), cpu[k])
        tr.close()
    return out


def whole_process(steps: int, method: str = "ppo", seed: int = 0) -> tuple[float, float, int]:
    """``python -m samdp.deep.train`` as a subprocess: (steps/s wall, steps per CPU-s, steps)."""
    import resource
    import subprocess
    import sys
    import tempfile

    with tempfile.TemporaryDirectory() as out:
        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "samdp.deep.train", "--env", "Hopper-v5",
                        "--method", method, "--steps", str(steps), "--seed", str(seed),
                        "--out", out, "--no-progress"], check=True, stdout=subprocess.DEVNULL)
        dt = time.perf_counter() - t0
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    dc = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    n = -(-steps // 2048) * 2048
    return n / dt, n / dc, n


def sb3(steps: int, seed: int = 0) -> tuple[float, float, int]:
    import gymnasium as gym
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    torch.set_num_threads(1)
    env = VecNormalize(DummyVecEnv([lambda: gym.make("Hopper-v5")]), gamma=0.99,
                       clip_obs=10.0, clip_reward=10.0)
    n_iter = -(-steps // 2048)
    model = PPO("MlpPolicy", env, n_steps=2048, batch_size=64, n_epochs=10, gamma=0.99,
                gae_lambda=0.95, clip_range=0.2, learning_rate=3e-4, ent_coef=0.0,
                policy_kwargs=dict(net_arch=dict(pi=[64, 64], vf=[64, 64]),
                                   activation_fn=torch.nn.Tanh),
                device="cpu", seed=seed, verbose=0)
    t0, c0 = time.perf_counter(), time.process_time()
    model.learn(total_timesteps=n_iter * 2048, progress_bar=False)
    dt, dc = time.perf_counter() - t0, time.process_time() - c0
    env.close()
    return n_iter * 2048 / dt, n_iter * 2048 / dc, n_iter * 2048


def threads_check(threads: list[int], repeats: int = 3) -> dict[int, float]:
    """Seconds per PPO update (10 epochs x 32 minibatches on one 2048-step batch) per thread count.
    """
    import copy

    import torch

    from samdp.deep.engine.config import PPOConfig
    from samdp.deep.engine.ppo import PPOTrainer

    tr = PPOTrainer(PPOConfig(env_id="Hopper-v5", tensorboard=False, checkpoint_every=0))
    buf, _ = tr.collect()
    start = copy.deepcopy(tr.state_dict())
    out = {}
    for n in threads:
        torch.set_num_threads(n)
        times = []
        for _ in range(repeats):
            tr.load_state_dict(copy.deepcopy(start))
            t0 = time.perf_counter()
            tr._update_mlp(buf)
            times.append(time.perf_counter() - t0)
        out[n] = min(times)
        print(f"torch threads {n}: PPO update {out[n]:.3f} s (best of {repeats}, load {load():.2f})")
    torch.set_num_threads(1)
    tr.close()
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--steps", type=int, default=100_000)
    p.add_argument("--rounds", type=int, default=1)
    p.add_argument("--raw-steps", type=int, default=20_000)
    p.add_argument("--only", default=",".join(LINES),
                   help=f"comma-separated subset of {', '.join(LINES)}")
    p.add_argument("--interleave", action="store_true",
                   help="train the (samdp method) lines side by side, one iteration of each in "
                        "turn, instead of one after the other: ratios robust to load changes")
    p.add_argument("--whole-process", action="store_true",
                   help="also time `python -m samdp.deep.train` (ppo) as a subprocess")
    p.add_argument("--threads-check", action="store_true",
                   help="only time our PPO update with torch threads 1 and 2")
    args = p.parse_args()
    if args.threads_check:
        threads_check([1, 2, 1, 2])
        return
    import torch
    import torch._dynamo  # noqa: F401  (see below)

    # torch.optim's first step imports torch._dynamo (about a CPU-second); import it here so that
    # no in-process line pays it inside its timed region (the whole-process line still does)
    torch.set_num_threads(1)
    names = [n for n in args.only.split(",") if n]
    unknown = sorted(set(names) - set(LINES))
    if unknown:
        raise SystemExit(f"unknown line(s) {unknown}; choose from {', '.join(LINES)}")
    if "sb3" in names:
        try:
            import stable_baselines3  # noqa: F401
        except ImportError:
            raise SystemExit("stable-baselines3 is not installed: pip install stable-baselines3 "
                             "(after torch==2.13.0; check `pip show torch` afterwards)") from None
    print(f"torch {torch.__version__}, threads {torch.get_num_threads()}, "
          f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}, "
          f"cpus {os.cpu_count()}, load {load():.2f}")
    raw, raw_cpu = raw_env_steps_per_s(args.raw_steps)
    print(f"raw Hopper-v5 env, random actions: {raw:9.0f} steps/s wall, {raw_cpu:9.0f} per "
          f"CPU-second   (load {load():.2f})")
    fns = {k: (lambda n, r, m=m, a=a: ours(n, r, m, a)) for k, (m, a) in METHOD_LINES.items()}
    fns.update({"sb3": lambda n, r: sb3(n, r),
                "train-cli": lambda n, r: whole_process(n, "ppo", r)})
    if args.whole_process:
        names.append("train-cli")
    res: dict[str, list[tuple[float, float]]] = {k: [] for k in names}
    if args.interleave:
        bad = sorted(set(names) - set(METHOD_LINES))
        if bad:
            raise SystemExit(f"--interleave runs samdp methods only, not {', '.join(bad)}")
    for r in range(args.rounds):
        if args.interleave:
            for name, (w, c, n, per_it) in interleaved(names, args.steps, r).items():
                res[name].append((w, c))
                print(f"round {r}: {name:22s} {w:8.0f} steps/s wall, {c:8.0f} per CPU-second, "
                      f"{n} steps, interleaved (CPU s per iteration: median "
                      f"{statistics.median(per_it):.3f}, first {per_it[0]:.3f})   "
                      f"(load {load():.2f})")
            continue
        for name in names:
            w, c, n = fns[name](args.steps, r)
            res[name].append((w, c))
            print(f"round {r}: {name:22s} {w:8.0f} steps/s wall, {c:8.0f} per CPU-second, "
                  f"{n} steps   (load {load():.2f})")
    med = {k: (statistics.median(x[0] for x in v), statistics.median(x[1] for x in v))
           for k, v in res.items()}
    print(f"\nmedians over {args.rounds} round(s); raw env {raw:.0f} steps/s wall, "
          f"{raw_cpu:.0f} per CPU-second")
    out: dict = {"raw_env_sps": raw, "raw_env_cpu_sps": raw_cpu, "rounds": res,
                 "steps": args.steps}
    for k, (w, c) in med.items():
        line = f"{k:22s} {w:8.0f} steps/s wall, {c:8.0f} per CPU-second"
        if "sb3" in med and k != "sb3":
            line += (f"; vs SB3 {w / med['sb3'][0]:.2f}x wall, {c / med['sb3'][1]:.2f}x CPU")
            out[f"ratio_cpu_{k}"] = c / med["sb3"][1]
            out[f"ratio_wall_{k}"] = w / med["sb3"][0]
        line += f"; {c / raw_cpu:.0%} of raw env per CPU-second"
        print(line)
    if "ppo" in med:
        print("\nCPU time per agent step, and as a multiple of samdp PPO's (same run; per round "
              "in brackets):")
        for k, (_, c) in med.items():
            per_round = [res["ppo"][i][1] / x[1] for i, x in enumerate(res[k])]
            out[f"cpu_ms_per_step_{k}"] = 1e3 / c
            out[f"ratio_cpu_vs_ppo_{k}"] = med["ppo"][1] / c
            print(f"{k:22s} {1e3 / c:7.3f} ms CPU per step, {med['ppo'][1] / c:5.2f}x PPO "
                  f"({' / '.join(f'{x:.2f}' for x in per_round)})")
    if "train-cli" in med and "ppo" in med:
        print(f"whole process vs in-process PPO, per CPU-second: "
              f"{med['train-cli'][1] / med['ppo'][1]:.2f}")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
