"""Evaluate an agent: python -m samdp.deep.evaluate --agent DIR --episodes 50

Protocol of the paper: deterministic (mean) actions, the environment's time limit (1000 steps
for MuJoCo), mean/std/min/max of the true (unnormalised) episode return over 50 episodes.
Episode k starts from env.reset(seed=SEED + k); natural episodes run one at a time, so the
returns are those of every other command of the package for the same agent and seeds (and, for
a shipped agent, those of its eval.json).

With --attacks NAMES|all (plus --eps, --steps, --grid) the natural run is followed by each
attack (the attack suite, samdp.deep.workflows.attack_suite) and --out receives the suite's JSON (the
trained attacks go into the folder of that name without .json).

Outputs: nothing is written without --out (the summary is printed); an existing --out is
refused unless --overwrite, which sets it aside as NAME.replaced-<time>. An --env other than the
one the agent was trained on is refused unless --allow-other-env (the result records both).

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

from samdp.checks import check_values
from samdp.cli import report_errors
from samdp.deep.atomic_io import write_text_atomic
from samdp.deep.cli_args import add_set_argument, plain_text
from samdp.deep.engine.threads import set_threads
from samdp.deep.workflows.episodes import EVAL_SEED, EpisodeBatch, run_episodes
from samdp.deep.workflows.table import Table, cell, to_text
from samdp.outputs import check_dir, check_file, claim_file

__all__ = ["format_table", "main", "build_parser", "run_episodes", "natural_evaluation",
           "write_evaluation"]

PROG = "python -m samdp.deep.evaluate"


def format_table(rows: list[tuple[str, EpisodeBatch]]) -> str:
    """Plain-text table: agent, attack, episodes, mean, std, min, max (one row per result)."""
    head = ("agent", "attack", "episodes", "mean", "std", "min", "max")
    body = tuple((cell(name), cell(r.attack), cell(str(r.episodes)),
                  *[cell(f"{v:.1f}") for v in (r.mean, r.std, r.min, r.max)]) for name, r in rows)
    return to_text(Table(head, body))


def natural_evaluation(agent: str, episodes: int = 50, seed: int = EVAL_SEED,
                       env: str | None = None, max_steps: int | None = None,
                       deterministic: bool = True, progress: bool = False,
                       allow_other_env: bool = False) -> tuple[EpisodeBatch, dict]:
    """Episodes of ``agent`` without attack and the record a shipped ``eval.json`` holds.

    ``agent`` is anything :func:`samdp.deep.agents.adapters.load_victim` loads (a run dir, an
    ``agent.pt``, ``pretrained:NAME``, an outside policy with ``env``); episode ``k`` starts from
    ``reset(seed=seed + k)``. The record is the batch's :meth:`EpisodeBatch.to_dict` (returns,
    lengths, statistics, in true reward units, ``env_id``: where the episodes ran) plus ``agent``
    (as given), ``agent_env_id`` (where the agent was trained, None for an outside policy),
    ``agent_steps``, ``method`` and ``wall_s`` (seconds). Every value is checked first
    (:func:`samdp.checks.check_values`); an ``env`` other than the one the agent records is
    refused unless ``allow_other_env`` (:func:`samdp.deep.envs.agent_env.scoring_env`). Raises
    ValueError for these, and when the agent names no environment and ``env`` is None.
    """
    from samdp.deep.agents.adapters import load_victim
    from samdp.deep.envs.agent_env import recorded_env, scoring_env

    check_values({"episodes": episodes, "seed": seed, "max_steps": max_steps})
    victim = load_victim(agent, env)
    env_id = scoring_env(victim, env, allow_other_env, label=f"the agent {agent}")
    t0 = time.time()
    res = run_episodes(victim, None, episodes, seed, env_id=env_id, max_steps=max_steps,
                       deterministic=deterministic, progress=progress)
    d = res.to_dict()
    d.update(agent=str(agent), agent_env_id=recorded_env(victim),
             agent_steps=victim.meta.get("steps"), method=victim.meta.get("method"),
             wall_s=round(time.time() - t0, 2))
    return res, d


def write_evaluation(path: str | Path, record: dict, overwrite: bool = False) -> None:
    """Write a :func:`natural_evaluation` record as ``eval.json`` is written (atomically,
    indented JSON), by the output rule: an existing ``path`` is refused
    (:class:`samdp.outputs.OutputExistsError`) unless ``overwrite``, which sets it aside."""
    write_text_atomic(claim_file(path, overwrite=overwrite), json.dumps(record, indent=2) + "\n")


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``python -m samdp.deep.evaluate`` (nothing heavy imported)."""
    p = argparse.ArgumentParser(prog=PROG, description=plain_text(__doc__),
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--agent", required=True,
                   help="run dir, path to agent.pt, pretrained:NAME, or an outside policy with "
                        "--env: sb3:MODEL.zip[,VECNORMALIZE.pkl] (Stable-Baselines3 PPO/A2C/SAC/"
                        "TD3, with its observation statistics) or module:PATH.pt (a torch module "
                        "saved whole)")
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--seed", type=int, default=EVAL_SEED,
                   help=f"episode i uses seed+i (default {EVAL_SEED}, away from training seeds)")
    p.add_argument("--env", help="environment (default: the one the agent was trained on; "
                                 "another one needs --allow-other-env)")
    p.add_argument("--allow-other-env", action="store_true",
                   help="score the agent on an --env other than the one it was trained on")
    p.add_argument("--max-steps", type=int, default=None,
                   help="time limit in steps (default: the environment's, 1000 for MuJoCo)")
    p.add_argument("--stochastic", action="store_true", help="sample actions instead of the mean")
    p.add_argument("--out", help="JSON output file (default: none, the summary is printed); an "
                                 "existing one needs --overwrite")
    p.add_argument("--overwrite", action="store_true",
                   help="set an existing --out aside (renamed NAME.replaced-<time>) and write it")
    p.add_argument("--threads", type=int, default=1,
                   help="threads of torch and of numpy's BLAS (default 1)")
    p.add_argument("--progress", action="store_true", help="print each episode")
    a = p.add_argument_group("attacks (the attack suite)")
    a.add_argument("--attacks", help="comma list of attack names, or 'all' (an unknown name is "
                                     "refused with the list of the registered attacks)")
    a.add_argument("--eps", type=float, help="l_inf radius, normalised units (default: env's)")
    a.add_argument("--steps", type=int, help="training budget of the learned attacks")
    a.add_argument("--grid", action="store_true", help="scan attack hyperparameters")
    add_set_argument(a, "ATTACK.KEY=VALUE: a setting of one attack of --attacks (e.g. "
                        "mad.steps=20 rs.iterations=5), checked before any episode runs; "
                        "python -m samdp.deep.attack --attack NAME --list-settings lists them")
    return p


def main(argv: list[str] | None = None) -> int:
    p = build_parser()
    args = p.parse_args(argv)
    return report_errors(PROG, lambda: _main(args), interrupted="the result (--out) was not written")


def _main(args: argparse.Namespace) -> int:
    check_values({"--episodes": args.episodes, "--seed": args.seed, "--max-steps": args.max_steps,
                  "--threads": args.threads, "--eps": args.eps, "--steps": args.steps})
    if args.out:
        check_file(args.out, overwrite=args.overwrite)
    if args.attacks:
        return _attack_main(args)
    if args.set:
        raise ValueError("--set sets attack settings: it needs --attacks")
    for flag in ("eps", "steps", "grid"):
        if getattr(args, flag) not in (None, False):
            raise ValueError(f"--{flag} applies to the attacks: it needs --attacks")
    set_threads(args.threads)
    res, d = natural_evaluation(args.agent, args.episodes, args.seed, args.env, args.max_steps,
                                not args.stochastic, args.progress, args.allow_other_env)
    print(format_table([(str(args.agent), res)]))
    if args.out:
        write_evaluation(args.out, d, overwrite=args.overwrite)
        print(f"wrote {args.out}", file=sys.stderr)
    else:
        print(json.dumps({k: d[k] for k in ("mean", "std", "min", "max", "episodes")}))
    return 0


def attack_overrides(items: list[str]) -> dict[str, dict]:
    """``["mad.steps=20", ...]`` -> ``{"mad": {"steps": 20}}``, each attack's settings checked
    (names, with suggestions, and types) by :func:`samdp.deep.attack.check_overrides`."""
    from samdp.deep.attack import check_overrides, parse_overrides
    from samdp.deep.cli_args import split_assignments

    by_attack: dict[str, list[str]] = {}
    for key, value in split_assignments(items).items():
        name, dot, field = key.partition(".")
        if not dot or not name or not field:
            raise ValueError(f"--set expects ATTACK.KEY=VALUE (e.g. mad.steps=20), got {key!r}")
        by_attack.setdefault(name, []).append(f"{field}={value}")
    return {n: check_overrides(n, parse_overrides(kv)) for n, kv in by_attack.items()}


def _attack_main(args: argparse.Namespace) -> int:
    """--attacks: natural run plus each attack, via samdp.deep.workflows.robustness_eval.run_robustness
    (the attack suite on our agent or an outside policy)."""
    from samdp.deep.agents.adapters import load_victim
    from samdp.deep.workflows.attack_suite import format_latex, format_markdown
    from samdp.deep.workflows.robustness_eval import run_robustness

    if args.stochastic or args.max_steps is not None:
        raise ValueError("--stochastic and --max-steps apply to a natural evaluation only, "
                         "not with --attacks")
    overrides = attack_overrides(args.set)
    out_dir = Path(args.out).with_suffix("") if args.out else None
    if out_dir is not None and out_dir == Path(args.out):
        raise ValueError(f"--out {args.out}: with --attacks give a file name ending in .json (the "
                         "trained attacks go into the folder of that name without .json)")
    if out_dir is not None:
        check_dir(out_dir, overwrite=args.overwrite, resume_option=None,
                  what="folder of the trained attacks")
    set_threads(args.threads)
    agent = load_victim(args.agent, args.env, log=lambda m: print(m, file=sys.stderr))
    res = run_robustness(agent, args.attacks, episodes=args.episodes, eps=args.eps,
                         seed=args.seed, steps=args.steps, grid=args.grid, out_dir=out_dir,
                         env_id=args.env, allow_other_env=args.allow_other_env,
                         label=f"the agent {args.agent}", overwrite=args.overwrite,
                         log=lambda m: print(m, file=sys.stderr) if args.progress else None,
                         progress=args.progress, overrides=overrides)
    print(format_markdown(res.suite, label=str(args.agent)))
    print(format_latex(res.suite, label=str(args.agent)))
    if args.out:
        doc = res.to_json()
        write_text_atomic(claim_file(args.out, overwrite=args.overwrite),
                          json.dumps(doc, indent=2) + "\n")
        print(f"wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
