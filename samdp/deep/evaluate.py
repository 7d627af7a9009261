"""Evaluate an agent: ``python -m samdp.deep.evaluate --agent DIR --episodes 50``.

Protocol of the paper: deterministic (mean) actions, 1000-step episodes, mean/std/min/max of the
true (unnormalised) episode return over 50 episodes. With ``--attacks NAMES|all`` (plus ``--eps``,
``--steps``, ``--grid``) the run is delegated to :func:`samdp.deep.attack_suite.run_attack_suite`
and ``--out`` receives the suite's JSON. :func:`run_episodes` is the one loop, with a
``perturb`` hook for attacks: it receives the agent's normalised observation and returns the
perturbed normalised observation the agent acts on (DESIGN.md: perturbations act on normalised
observations). An object with ``reset()`` and ``perturb(obs_norm)`` (the ``Attack`` protocol) is
reset at every episode start; a plain callable is used as is.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["EvalResult", "run_episodes", "main"]


@dataclass(frozen=True)
class EvalResult:
    """Episode returns of one evaluation.

    Attributes
    ----------
    env_id : str
        Environment evaluated on.
    returns : tuple of float
        True (unnormalised) return of each episode.
    lengths : tuple of int
        Length of each episode, in steps (at most ``max_steps``).
    seed : int
        Episode ``i`` was reset with seed ``seed + i``.
    deterministic : bool
        Whether the agent used its mean action.
    attack : str
        Name of the perturbation (``"none"`` without one).
    """

    env_id: str
    returns: tuple[float, ...]
    lengths: tuple[int, ...]
    seed: int
    deterministic: bool
    attack: str = "none"

    @property
    def episodes(self) -> int:
        return len(self.returns)

    @property
    def mean(self) -> float:
        return float(np.mean(self.returns))

    @property
    def std(self) -> float:
        return float(np.std(self.returns))

    @property
    def min(self) -> float:
        return float(np.min(self.returns))

    @property
    def max(self) -> float:
        return float(np.max(self.returns))

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d.update(episodes=self.episodes, mean=self.mean, std=self.std, min=self.min, max=self.max)
        d["returns"], d["lengths"] = list(self.returns), list(self.lengths)
        return d


def run_episodes(agent, env_id: str, episodes: int = 50, seed: int = 0,
                 perturb: Callable[[np.ndarray], np.ndarray] | Any | None = None,
                 max_steps: int = 1000, deterministic: bool = True,
                 attack_name: str | None = None, progress: bool = False) -> EvalResult:
    """Run ``episodes`` episodes of ``agent`` on ``env_id``; optionally perturb what it sees.

    Parameters
    ----------
    agent : samdp.deep.policy.Agent
        The agent (its normaliser stays frozen).
    env_id : str
        Gymnasium id.
    episodes : int
        Number of episodes (paper: 50).
    seed : int
        Episode ``i`` is reset with ``seed + i``.
    perturb : callable or Attack, optional
        ``obs_norm (obs_dim,) -> obs_hat (obs_dim,)``, on normalised observations; an object with
        ``reset()`` and ``perturb()`` is reset at each episode start.
    max_steps : int
        Episode length limit (paper: 1000).
    deterministic : bool
        Mean actions (paper protocol) or samples.
    """
    from .envs import make_env

    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    import gymnasium as gym

    make_env(env_id).close()
    env = gym.make(env_id, max_episode_steps=max_steps)
    if env.observation_space.shape[0] != agent.obs_dim:
        raise ValueError(f"{env_id} observations have dimension {env.observation_space.shape[0]}"
                         f", the agent expects {agent.obs_dim}")
    fn = getattr(perturb, "perturb", perturb)
    reset = getattr(perturb, "reset", None)
    returns, lengths = [], []
    for i in range(episodes):
        obs, _ = env.reset(seed=seed + i)
        state = agent.initial_state()
        if reset is not None:
            reset()
        ret, n, done = 0.0, 0, False
        while not done:
            o = agent.normalize(obs)
            if fn is not None:
                o = np.asarray(fn(o), dtype=np.float32)
            action, state = agent.act_normalized(o, state, deterministic=deterministic)
            obs, r, term, trunc, _ = env.step(action)
            ret += float(r)
            n += 1
            done = term or trunc
        returns.append(ret)
        lengths.append(n)
        if progress:
            print(f"episode {i + 1}/{episodes}: return {ret:.1f}, length {n}", file=sys.stderr)
    env.close()
    name = attack_name or ("none" if perturb is None else type(perturb).__name__)
    return EvalResult(env_id=env_id, returns=tuple(returns), lengths=tuple(lengths), seed=seed,
                      deterministic=deterministic, attack=name)


def format_table(rows: list[tuple[str, EvalResult]]) -> str:
    """Plain-text table: name, episodes, mean, std, min, max."""
    head = f"{'agent':<32} {'attack':<10} {'episodes':>8} {'mean':>9} {'std':>8} {'min':>9} " \
           f"{'max':>9}"
    lines = [head, "-" * len(head)]
    for name, r in rows:
        lines.append(f"{name:<32} {r.attack:<10} {r.episodes:>8d} {r.mean:>9.1f} {r.std:>8.1f} "
                     f"{r.min:>9.1f} {r.max:>9.1f}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m samdp.deep.evaluate", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--agent", required=True,
                   help="run dir, path to agent.pt, pretrained:NAME, or an outside policy with "
                        "--env: sb3:MODEL.zip[,VECNORMALIZE.pkl] (Stable-Baselines3 PPO/A2C/SAC/"
                        "TD3, with its observation statistics) or module:PATH.pt (a torch module "
                        "saved whole)")
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--seed", type=int, default=10_000,
                   help="episode i uses seed+i (default 10000, away from training seeds)")
    p.add_argument("--env", help="environment (default: the one the agent was trained on)")
    p.add_argument("--max-steps", type=int, default=1000)
    p.add_argument("--stochastic", action="store_true", help="sample actions instead of the mean")
    p.add_argument("--out", help="JSON output path (default: DIR/eval.json for a run dir)")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--progress", action="store_true", help="print each episode")
    a = p.add_argument_group("attacks (delegated to samdp.deep.attack_suite)")
    a.add_argument("--attacks", help="comma list of attack names, or 'all'")
    a.add_argument("--eps", type=float, help="l_inf radius, normalised units (default: env's)")
    a.add_argument("--steps", type=int, help="training budget of the learned attacks")
    a.add_argument("--grid", action="store_true", help="scan attack hyperparameters")
    args = p.parse_args(argv)
    if args.attacks:
        return _attack_main(p, args)
    try:
        import torch

        torch.set_num_threads(args.threads)
        from .agents import load_victim

        agent = load_victim(args.agent, args.env)
        env_id = args.env or agent.meta.get("env_id")
        if not env_id:
            raise ValueError("the agent file names no environment; pass --env")
        t0 = time.time()
        res = run_episodes(agent, env_id, args.episodes, args.seed, max_steps=args.max_steps,
                           deterministic=not args.stochastic, progress=args.progress)
    except (ValueError, FileNotFoundError) as e:
        p.exit(2, f"{p.prog}: error: {e}\n")
    d = res.to_dict()
    d.update(agent=str(args.agent), agent_steps=agent.meta.get("steps"),
             method=agent.meta.get("method"), wall_s=round(time.time() - t0, 2))
    print(format_table([(str(args.agent), res)]))
    out = args.out
    if out is None and Path(args.agent).is_dir():
        out = str(Path(args.agent) / "eval.json")
    if out:
        Path(out).write_text(json.dumps(d, indent=2) + "\n")
        print(f"wrote {out}", file=sys.stderr)
    else:
        print(json.dumps({k: d[k] for k in ("mean", "std", "min", "max", "episodes")}))
    return 0


def _attack_main(p: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    """``--attacks``: natural run plus each attack, via :func:`samdp.deep.robustness.run_robustness`
    (``attack_suite.run_attack_suite`` on the agent or outside policy)."""
    import torch

    torch.set_num_threads(args.threads)
    try:
        from .agents import load_victim
        from .attack_suite import format_latex, format_markdown
        from .robustness import run_robustness

        agent = load_victim(args.agent, args.env, log=lambda m: print(m, file=sys.stderr))
        out_dir = Path(args.out).with_suffix("") if args.out else None
        suite, extra = run_robustness(agent, args.attacks, episodes=args.episodes, eps=args.eps,
                                      seed=args.seed, steps=args.steps, grid=args.grid,
                                      out_dir=out_dir,
                                      log=lambda m: print(m, file=sys.stderr) if args.progress
                                      else None)
    except (ValueError, FileNotFoundError) as e:
        p.exit(2, f"{p.prog}: error: {e}\n")
    print(format_markdown(suite, label=str(args.agent)))
    print(format_latex(suite, label=str(args.agent)))
    if args.out:
        doc = {**suite.to_json(), **extra}
        Path(args.out).write_text(json.dumps(doc, indent=2) + "\n")
        print(f"wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
