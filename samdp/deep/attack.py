"""Attack one agent: ``python -m samdp.deep.attack --agent DIR_OR_PRETRAINED --attack NAME --out DIR``.

Trains what the attack needs (Robust Sarsa's Q function, the Snooping imitator, the learned
adversary or PA-AD director) and saves it in ``DIR``, evaluates ``--episodes`` deterministic
episodes (and as many natural ones, for ``natural_mean``), writes ``DIR/attack.json`` =
``{"attack", "eps", "episodes": [returns], "mean", "std", "min", "max", "natural_mean",
"settings", ...}`` and prints a one-line summary.

Examples::

    python -m samdp.deep.attack --agent pretrained:hopper-ppo --attack mad --out runs/atk/mad
    python -m samdp.deep.attack --agent runs/hopper-ppo --attack optimal --steps 1000000 --out o
    python -m samdp.deep.attack --agent runs/hopper-ppo --attack rs --grid --out runs/atk/rs
    python -m samdp.deep.attack --agent A --attack critic --set steps=20 --out D
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from .cli_args import add_set_argument, coerce_fields, split_assignments

__all__ = ["main", "parse_overrides", "check_overrides"]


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
    from .attack_suite import _settings_cls

    cls = _settings_cls(attack)
    if cls is None:
        if overrides:
            raise ValueError(f"--set: attack {attack!r} takes no settings, got {sorted(overrides)}")
        return {}
    return coerce_fields(cls, overrides, "--set")


def build_parser() -> argparse.ArgumentParser:
    from .attacks import ATTACK_NAMES

    p = argparse.ArgumentParser(prog="python -m samdp.deep.attack",
                                description="Attack one agent's observations and evaluate it "
                                            "(ATLA paper protocol).")
    p.add_argument("--agent", required=True,
                   help="run directory, path to agent.pt, or pretrained:NAME")
    p.add_argument("--attack", required=True, choices=ATTACK_NAMES)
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
    p.add_argument("--seed", type=int, default=10_000,
                   help="episode i resets with seed+i (default 10000, as samdp.deep.evaluate)")
    p.add_argument("--batch", type=int, default=None,
                   help="episodes run in lockstep (default min(episodes, 50))")
    add_set_argument(p, "attack settings (fields of the attack's settings dataclass)")
    p.add_argument("--no-natural", action="store_true",
                   help="skip the natural episodes (natural_mean is then null)")
    p.add_argument("--threads", type=int, default=1, help="torch threads")
    p.add_argument("--out", required=True, help="output directory")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    import math

    import torch

    from .attack_suite import evaluate_attack, grid_overrides, run_attack
    from .attacks import default_eps
    from .policy import load_agent

    torch.set_num_threads(max(1, args.threads))
    try:
        overrides = check_overrides(args.attack, parse_overrides(args.set))
        agent = load_agent(args.agent, seed=args.seed)
        env_id = agent.meta.get("env_id", "")
        eps = default_eps(env_id) if args.eps is None else args.eps
        if args.episodes < 1:
            raise ValueError(f"--episodes must be >= 1, got {args.episodes}")
    except (ValueError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    def log(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    natural_mean = math.nan
    if not args.no_natural:
        nat = evaluate_attack(agent, None, args.episodes, args.seed, batch=args.batch)
        natural_mean = nat.mean
        log(nat.summary())
    grid: bool | list = False
    if args.grid:
        pts = grid_overrides(args.attack)
        grid = pts[:args.grid_limit] if args.grid_limit else True
    try:
        res = run_attack(args.attack, agent, eps, args.episodes, args.seed, args.steps, grid,
                         overrides, out_dir=out, natural_mean=natural_mean, batch=args.batch,
                         log=log)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    d = res.to_json()
    d["agent"] = str(args.agent)
    (out / "attack.json").write_text(json.dumps(d, indent=2))
    print(res.summary())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
