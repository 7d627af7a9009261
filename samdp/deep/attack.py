"""Attack one agent: ``python -m samdp.deep.attack --agent DIR_OR_PRETRAINED --attack NAME --out DIR``.

A thin layer over :func:`samdp.deep.workflows.attack_run.run_attack` (``from samdp.deep import
run_attack``): checks the attack name and settings, runs ``--episodes`` natural episodes (for
``natural_mean``), trains what the attack needs (Robust Sarsa's Q function, the Snooping imitator,
the learned adversary or PA-AD director; saved in ``DIR``), evaluates ``--episodes``
deterministic episodes under the attack, writes ``DIR/attack.json`` = ``{"attack", "eps",
"episodes": [returns], "mean", "std", "min", "max", "natural_mean", "settings", "agent", ...}``
and prints a one-line summary. The attacks are those of :data:`samdp.deep.attacks.REGISTRY`.

Examples::

    python -m samdp.deep.attack --agent pretrained:hopper-ppo --attack mad --out runs/atk/mad
    python -m samdp.deep.attack --agent runs/hopper-ppo --attack optimal --steps 1000000 --out o
    python -m samdp.deep.attack --agent runs/hopper-ppo --attack rs --grid --out runs/atk/rs
    python -m samdp.deep.attack --agent A --attack critic --set steps=20 --out D
    python -m samdp.deep.attack --attack paad --list-settings   # every setting and its meaning
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from samdp.checks import check_values
from samdp.cli import report_errors
from samdp.deep.atomic_io import write_text_atomic
from samdp.deep.cli_args import add_set_argument, coerce_fields, split_assignments
from samdp.deep.engine.threads import set_threads

__all__ = ["main", "build_parser", "parse_overrides", "check_overrides", "list_settings"]

PROG = "python -m samdp.deep.attack"


def parse_overrides(items: list[str]) -> dict[str, Any]:
    """``["key=value", ...]`` -> dict (every item kept); values parsed as JSON (numbers,
    true/false, null), else kept as strings. :func:`check_overrides` then checks them."""
    out: dict[str, Any] = {}
    for k, v in split_assignments(items).items():
        low = v.lower()
        if low in ("true", "false"):
            out[k] = low == "true"
            continue
        try:
            out[k] = json.loads(v)
        except json.JSONDecodeError:
            out[k] = v
    return out


def check_overrides(attack: str, overrides: dict[str, Any]) -> dict[str, Any]:
    """``overrides`` checked against the settings of ``attack`` (names and types, by
    :func:`samdp.deep.cli_args.coerce_fields`): ``ValueError`` before any work starts."""
    from samdp.deep.attacks import get_attack

    cls = get_attack(attack).settings
    if cls is None:
        if overrides:
            raise ValueError(f"--set: attack {attack!r} takes no settings, got {sorted(overrides)}")
        return {}
    return coerce_fields(cls, overrides, "--set")


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``python -m samdp.deep.attack`` (nothing heavy imported: the attack
    name is checked against the registry after parsing, with suggestions)."""
    p = argparse.ArgumentParser(prog=PROG,
                                description="Attack one agent's observations and evaluate it "
                                            "(ATLA paper protocol). Outputs: a non-empty --out "
                                            "is refused unless --resume (the same request) or "
                                            "--overwrite (sets it aside as "
                                            "NAME.replaced-<time>).")
    p.add_argument("--agent", help="run directory, path to agent.pt, pretrained:NAME or "
                                   "published:PATH (a released .model file) "
                                   "(required unless --list-settings)")
    p.add_argument("--attack", required=True,
                   help="a registered attack (an unknown name is refused with the list of the "
                        "registered ones)")
    p.add_argument("--eps", type=float, default=None,
                   help="l_inf radius in normalised units (default: the env's, e.g. Hopper 0.075)")
    p.add_argument("--steps", type=int, default=None,
                   help="training budget of a learned attack, in env steps (optimal, paad: "
                        "adversary steps, default 1000000; rs: transitions, 2048 per iteration)")
    p.add_argument("--grid", action="store_true",
                   help="run the attack's hyperparameter scan (rs: 30 settings; optimal/paad: "
                        "72) and report the strongest")
    p.add_argument("--grid-limit", type=int, default=None,
                   help="only the first N settings of the scan (a reduced grid)")
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--seed", type=int, default=None,
                   help="episode i resets with seed+i (default: the evaluation seed "
                        "samdp.deep.workflows.episodes.EVAL_SEED, as samdp.deep.evaluate)")
    p.add_argument("--batch", type=int, default=None,
                   help="episodes run in lockstep (default min(episodes, 50))")
    add_set_argument(p, "attack settings (fields of the attack's settings dataclass)")
    p.add_argument("--no-natural", action="store_true",
                   help="skip the natural episodes (natural_mean is then null)")
    p.add_argument("--threads", type=int, default=1,
                   help="threads of torch and of numpy's BLAS (default 1)")
    p.add_argument("--out", help="output directory (required unless --list-settings); a "
                                 "non-empty one needs --resume or --overwrite")
    p.add_argument("--resume", action="store_true",
                   help="reuse the points already finished in --out with the same request "
                        "(agent, attack settings, eps, episodes, seed) instead of running them "
                        "again; another request is refused")
    p.add_argument("--overwrite", action="store_true",
                   help="set a non-empty --out aside (renamed NAME.replaced-<time>) and start "
                        "afresh")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bar while a learned attack (optimal, paad) trains")
    p.add_argument("--list-settings", action="store_true",
                   help="print the attack's settings (defaults, --set applied) and what each "
                        "means, then exit")
    return p


def list_settings(attack: str, overrides: dict[str, Any] | None = None) -> str:
    """The settings of ``attack`` (its defaults, ``overrides`` applied) with what each means, as
    text (:func:`samdp.deep.settings_doc.format_settings`); ``ValueError`` for a bad override."""
    from samdp.deep.attacks import get_attack
    from samdp.deep.settings_doc import describe_settings, format_settings

    cls = get_attack(attack).settings
    if cls is None:
        return f"attack {attack!r} takes no settings"
    return format_settings(describe_settings(cls(**check_overrides(attack, overrides or {}))))


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    return report_errors(PROG, lambda: _main(parser, args),
                         interrupted="the grid points finished so far are kept in --out: run "
                                     "the same command with --resume to go on")


def _main(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    from samdp.deep.attacks import get_attack

    get_attack(args.attack)  # an unknown name: the registered ones, with the closest
    if args.list_settings:
        print(list_settings(args.attack, parse_overrides(args.set)))
        return 0
    missing = [f"--{k}" for k in ("agent", "out") if getattr(args, k) is None]
    if missing:
        parser.error(f"the following arguments are required: {', '.join(missing)}")
    if args.seed is None:
        from samdp.deep.workflows.episodes import EVAL_SEED

        args.seed = EVAL_SEED
    check_values({"--episodes": args.episodes, "--seed": args.seed, "--steps": args.steps,
                  "--eps": args.eps, "--threads": args.threads, "--batch": args.batch,
                  "--grid-limit": args.grid_limit})
    if args.resume and args.overwrite:
        raise ValueError("--resume continues what --out holds and --overwrite sets it aside: "
                         "give one of them")
    from samdp.deep.workflows.attack_run import check_attack, run_attack

    set_threads(args.threads)

    def log(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    overrides = check_overrides(args.attack, parse_overrides(args.set))
    grid = get_attack(args.attack).grid_points(args.grid_limit) if args.grid else False
    check_attack(args.attack, overrides, args.steps, grid)
    out = Path(args.out)
    res = run_attack(args.agent, args.attack, eps=args.eps, episodes=args.episodes,
                     seed=args.seed, steps=args.steps, grid=grid, overrides=overrides,
                     natural=not args.no_natural, out_dir=out, batch=args.batch,
                     log=log, progress=not args.no_progress, resume=args.resume,
                     overwrite=args.overwrite)
    write_text_atomic(out / "attack.json", json.dumps(res.to_json(), indent=2))
    print(res.summary())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
