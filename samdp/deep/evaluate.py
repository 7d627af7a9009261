"""Evaluate an agent: python -m samdp.deep.evaluate --agent DIR --episodes 50

Protocol of the paper: deterministic (mean) actions, the environment's time limit (1000 steps
for MuJoCo), mean/std/min/max of the true (unnormalised) episode return over 50 episodes.
Episode k starts from env.reset(seed=SEED + k); natural episodes run one at a time, so the
returns are those of every other command of the package for the same agent and seeds (and, for
a shipped agent, those of its eval.json).

With --attacks NAMES|all (plus --eps, --steps, --grid) the natural run is followed by each
attack (the attack suite, samdp.deep.attack_suite) and --out receives the suite's JSON.

Examples:

    python -m samdp.deep.evaluate --agent pretrained:hopper-ppo --episodes 50
    python -m samdp.deep.evaluate --agent runs/hopper-ppo --attacks random,critic,mad
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from .atomic_io import write_text_atomic
from .cli_args import add_set_argument
from .episodes import EVAL_SEED, EpisodeBatch, run_episodes
from .table import Table, cell, to_text
from .threads import set_threads

__all__ = ["format_table", "main", "run_episodes", "natural_evaluation", "write_evaluation"]


def format_table(rows: list[tuple[str, EpisodeBatch]]) -> str:
    """Plain-text table: agent, attack, episodes, mean, std, min, max (one row per result)."""
    head = ("agent", "attack", "episodes", "mean", "std", "min", "max")
    body = tuple((cell(name), cell(r.attack), cell(str(r.episodes)),
                  *[cell(f"{v:.1f}") for v in (r.mean, r.std, r.min, r.max)]) for name, r in rows)
    return to_text(Table(head, body))


def natural_evaluation(agent: str, episodes: int = 50, seed: int = EVAL_SEED,
                       env: str | None = None, max_steps: int | None = None,
                       deterministic: bool = True, progress: bool = False
                       ) -> tuple[EpisodeBatch, dict]:
    """Episodes of ``agent`` without attack and the record a shipped ``eval.json`` holds.

    ``agent`` is anything :func:`samdp.deep.agents.load_victim` loads (a run dir, an
    ``agent.pt``, ``pretrained:NAME``, an outside policy with ``env``); episode ``k`` starts from
    ``reset(seed=seed + k)``. The record is the batch's :meth:`EpisodeBatch.to_dict` (returns,
    lengths, statistics, in true reward units) plus ``agent`` (as given), ``agent_steps``,
    ``method`` and ``wall_s`` (seconds). Raises ValueError when the agent names no environment
    and ``env`` is None.
    """
    from .agents import load_victim

    victim = load_victim(agent, env)
    env_id = env or victim.meta.get("env_id")
    if not env_id:
        raise ValueError("the agent file names no environment; pass --env")
    t0 = time.time()
    res = run_episodes(victim, None, episodes, seed, env_id=env_id, max_steps=max_steps,
                       deterministic=deterministic, progress=progress)
    d = res.to_dict()
    d.update(agent=str(agent), agent_steps=victim.meta.get("steps"),
             method=victim.meta.get("method"), wall_s=round(time.time() - t0, 2))
    return res, d


def write_evaluation(path: str | Path, record: dict) -> None:
    """Write a :func:`natural_evaluation` record as ``eval.json`` is written (atomically,
    indented JSON)."""
    write_text_atomic(path, json.dumps(record, indent=2) + "\n")


def main(argv: list[str] | None = None) -> int:
    from .cli_args import plain_text

    p = argparse.ArgumentParser(prog="python -m samdp.deep.evaluate", description=plain_text(__doc__),
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--agent", required=True,
                   help="run dir, path to agent.pt, pretrained:NAME, or an outside policy with "
                        "--env: sb3:MODEL.zip[,VECNORMALIZE.pkl] (Stable-Baselines3 PPO/A2C/SAC/"
                        "TD3, with its observation statistics) or module:PATH.pt (a torch module "
                        "saved whole)")
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--seed", type=int, default=EVAL_SEED,
                   help=f"episode i uses seed+i (default {EVAL_SEED}, away from training seeds)")
    p.add_argument("--env", help="environment (default: the one the agent was trained on)")
    p.add_argument("--max-steps", type=int, default=None,
                   help="time limit in steps (default: the environment's, 1000 for MuJoCo)")
    p.add_argument("--stochastic", action="store_true", help="sample actions instead of the mean")
    p.add_argument("--out", help="JSON output path (default: DIR/eval.json for a run dir)")
    p.add_argument("--threads", type=int, default=1,
                   help="threads of torch and of numpy's BLAS (default 1)")
    p.add_argument("--progress", action="store_true", help="print each episode")
    a = p.add_argument_group("attacks (the attack suite)")
    a.add_argument("--attacks", help="comma list of attack names, or 'all' (" +
                   ", ".join(_attack_names()) + ")")
    a.add_argument("--eps", type=float, help="l_inf radius, normalised units (default: env's)")
    a.add_argument("--steps", type=int, help="training budget of the learned attacks")
    a.add_argument("--grid", action="store_true", help="scan attack hyperparameters")
    add_set_argument(a, "ATTACK.KEY=VALUE: a setting of one attack of --attacks (e.g. "
                        "mad.steps=20 rs.iterations=5), checked before any episode runs; "
                        "python -m samdp.deep.attack --attack NAME --list-settings lists them")
    args = p.parse_args(argv)
    if args.attacks:
        return _attack_main(p, args)
    if args.set:
        p.exit(2, f"{p.prog}: error: --set sets attack settings: it needs --attacks\n")
    try:
        set_threads(args.threads)
        res, d = natural_evaluation(args.agent, args.episodes, args.seed, args.env,
                                    args.max_steps, not args.stochastic, args.progress)
    except (ValueError, FileNotFoundError) as e:
        p.exit(2, f"{p.prog}: error: {e}\n")
    print(format_table([(str(args.agent), res)]))
    out = args.out
    if out is None and Path(args.agent).is_dir():
        out = str(Path(args.agent) / "eval.json")
    if out:
        write_evaluation(out, d)
        print(f"wrote {out}", file=sys.stderr)
    else:
        print(json.dumps({k: d[k] for k in ("mean", "std", "min", "max", "episodes")}))
    return 0


def attack_overrides(items: list[str]) -> dict[str, dict]:
    """``["mad.steps=20", ...]`` -> ``{"mad": {"steps": 20}}``, each attack's settings checked
    (names, with suggestions, and types) by :func:`samdp.deep.attack.check_overrides`."""
    from .attack import check_overrides, parse_overrides
    from .cli_args import split_assignments

    by_attack: dict[str, list[str]] = {}
    for key, value in split_assignments(items).items():
        name, dot, field = key.partition(".")
        if not dot or not name or not field:
            raise ValueError(f"--set expects ATTACK.KEY=VALUE (e.g. mad.steps=20), got {key!r}")
        by_attack.setdefault(name, []).append(f"{field}={value}")
    return {n: check_overrides(n, parse_overrides(kv)) for n, kv in by_attack.items()}


def _attack_main(p: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    """--attacks: natural run plus each attack, via samdp.deep.robustness.run_robustness
    (the attack suite on our agent or an outside policy)."""

    set_threads(args.threads)
    try:
        from .agents import load_victim
        from .attack_suite import format_latex, format_markdown
        from .robustness import run_robustness

        if args.stochastic or args.max_steps is not None:
            raise ValueError("--stochastic and --max-steps apply to a natural evaluation only, "
                             "not with --attacks")
        overrides = attack_overrides(args.set)
        agent = load_victim(args.agent, args.env, log=lambda m: print(m, file=sys.stderr))
        out_dir = Path(args.out).with_suffix("") if args.out else None
        suite, extra = run_robustness(agent, args.attacks, episodes=args.episodes, eps=args.eps,
                                      seed=args.seed, steps=args.steps, grid=args.grid,
                                      out_dir=out_dir,
                                      log=lambda m: print(m, file=sys.stderr) if args.progress
                                      else None, progress=args.progress, overrides=overrides)
    except (ValueError, FileNotFoundError) as e:
        p.exit(2, f"{p.prog}: error: {e}\n")
    print(format_markdown(suite, label=str(args.agent)))
    print(format_latex(suite, label=str(args.agent)))
    if args.out:
        doc = {**suite.to_json(), **extra}
        write_text_atomic(args.out, json.dumps(doc, indent=2) + "\n")
        print(f"wrote {args.out}", file=sys.stderr)
    return 0


def _attack_names() -> tuple[str, ...]:
    from .attacks import attack_names

    return attack_names()


if __name__ == "__main__":
    sys.exit(main())
