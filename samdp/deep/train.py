"""Train an agent: ``python -m samdp.deep.train --env Hopper-v5 --method ppo --steps N --out DIR``.

Writes into DIR: config.json (fully resolved), log.csv (one row per iteration), TensorBoard
events (tb/), checkpoint.pt (full training state, every checkpoint_every iterations and at the
end), checkpoints/agent_iterNNNNN.pt (agent snapshots) and agent.pt (the final agent, loadable
with samdp.deep.load_agent). Every file is written atomically (log rows append-safely): a run
killed at any moment leaves complete files only.

Outputs: --out must be a missing or empty folder. A non-empty one is refused (nothing in it is
changed): --resume DIR continues the run there, --overwrite sets the folder aside (renamed
DIR.replaced-<time>, nothing deleted) and starts afresh.

Resume: --resume DIR continues a killed or interrupted run (same --steps) from
DIR/checkpoint.pt, and gives exactly the run that was never interrupted: the same agent files,
bit for bit, and the same log rows (but the timing columns). The checkpoint holds the whole
state, the environments in mid-episode included (MuJoCo simulator state, time-limit counters,
every random generator, the episode returns in progress, normalisers, optimiser), so episodes
continue where they were; log.csv (and atla_log.csv) are cut back to the checkpoint's iteration
first, so each iteration is logged once. (Environments in subprocesses, --set
vectorization=async, are not captured: they restart at a fresh episode.) With the default
checkpoint_every=50 a kill loses up to 50 iterations of work; the environments add about
6 KB and 0.1 ms to a Hopper checkpoint. Ctrl-C finishes the current iteration and writes a
checkpoint before exiting (a second Ctrl-C stops at once; the run then resumes from its
previous checkpoint). With --resume only --steps (a larger budget extends the run),
--threads, --no-progress and --list-settings may be given: an option that would change the run
(--env, --method, --seed, --config, --set, --out, --overwrite) is refused, naming it.

Config layers, later winning: defaults < method < preset configs/<env>_<method>.json <
--config FILE < --env/--steps/--seed/--threads < --set. Keys and values of --config and --set
are checked (types, booleans such as yes/no, ranges) before anything is written.

Examples:
    python -m samdp.deep.train --env Hopper-v5 --method ppo --steps 2000000 --seed 0 --out runs/hp
    python -m samdp.deep.train --env Hopper-v5 --method ppo-lstm --set policy_lr=1e-3 --out runs/x
    python -m samdp.deep.train --resume runs/hp
    python -m samdp.deep.train --env Walker2d-v5 --method wocar-ppo --list-settings

The library calls behind it: samdp.deep.resolve_config and samdp.deep.train_agent
(--list-settings: samdp.deep.settings_doc.describe_settings of the resolved config).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from samdp.checks import check_values
from samdp.cli import report_errors
from samdp.deep.cli_args import add_set_argument, plain_text, split_assignments
from samdp.deep.methods import method_names
from samdp.deep.settings_doc import describe_settings, format_settings
from samdp.deep.workflows.training import (
    check_run_dir,
    resolve_config,
    resume_config,
    run_config,
    train_agent,
)

__all__ = ["main", "build_parser", "config_from_args", "check_resume_options"]

PROG = "python -m samdp.deep.train"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description=plain_text(__doc__),
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", help="Gymnasium id, e.g. Hopper-v5 (default Hopper-v5)")
    p.add_argument("--method", help=f"one of: {', '.join(method_names())} (default ppo)")
    p.add_argument("--steps", type=int, help="total environment steps (default 2000000)")
    p.add_argument("--seed", type=int, help="random seed (default 0)")
    p.add_argument("--out", help="run directory (required unless --resume)")
    p.add_argument("--config", help="JSON/YAML file of config overrides")
    add_set_argument(p, "override config fields")
    p.add_argument("--threads", type=int, help="threads of torch and of numpy's BLAS (default 1)")
    p.add_argument("--resume", metavar="DIR", help="continue the run in DIR (only --steps and "
                                                   "--threads may be given with it)")
    p.add_argument("--overwrite", action="store_true",
                   help="set a non-empty --out aside (renamed DIR.replaced-<time>) and start "
                        "afresh")
    p.add_argument("--no-progress", action="store_true", help="no tqdm progress bar")
    p.add_argument("--list-settings", action="store_true",
                   help="print every config key with its resolved value (--env, --method, "
                        "preset, --config and --set applied; with --resume DIR, that run's, "
                        "finished or not) "
                        "and what it means, then exit")
    return p


def config_from_args(args: argparse.Namespace):
    """The resolved config of parsed command-line arguments (:func:`resolve_config`)."""
    return resolve_config(args.env, args.method, steps=args.steps, seed=args.seed,
                          threads=args.threads, config=args.config,
                          overrides=split_assignments(args.set), where="--set")


#: options that would change a run, refused with --resume (attribute -> option)
_CHANGES_THE_RUN = {"env": "--env", "method": "--method", "seed": "--seed", "config": "--config",
                    "set": "--set", "out": "--out", "overwrite": "--overwrite"}


def check_resume_options(args: argparse.Namespace) -> None:
    """``ValueError`` naming the options given with ``--resume`` that would change the run."""
    given = [opt for attr, opt in _CHANGES_THE_RUN.items() if getattr(args, attr) not in
             (None, False, [])]
    if given:
        raise ValueError(f"--resume {args.resume} continues that run with its own settings; "
                         f"refused: {', '.join(given)} (they would change the run): drop them "
                         "(--steps may extend the run), or start a new run with --out")


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    return report_errors(PROG, lambda: _main(args))


def _main(args: argparse.Namespace) -> int:
    check_values({"--steps": args.steps, "--seed": args.seed, "--threads": args.threads})
    if args.resume:
        check_resume_options(args)
    if args.list_settings:
        cfg = (run_config(args.resume, steps=args.steps, threads=args.threads)
               if args.resume else config_from_args(args))
        print(format_settings(describe_settings(cfg)))
        return 0
    if args.resume:
        out = Path(args.resume)
        cfg = resume_config(out, steps=args.steps, threads=args.threads)
    else:
        if not args.out:
            raise ValueError("--out DIR is required (or --resume DIR)")
        out = Path(args.out)
        check_run_dir(out, overwrite=args.overwrite)
        cfg = config_from_args(args)
    try:
        train_agent(cfg, out, resume=bool(args.resume), progress=not args.no_progress,
                    overwrite=args.overwrite)
    except KeyboardInterrupt:
        print(f"\ninterrupted; continue from the last checkpoint in {out} with: "
              f"python -m samdp.deep.train --resume {out}", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
