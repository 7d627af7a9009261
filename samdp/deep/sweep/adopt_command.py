"""The command ``python -m samdp.deep.sweep.adopt`` (see :mod:`samdp.deep.sweep.adopt`): parses
its arguments and calls :func:`~samdp.deep.sweep.adopt.adopt_run`,
:func:`~samdp.deep.sweep.adopt.adopt_sweep` or :func:`~samdp.deep.sweep.adopt.adopt_results`."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from samdp.deep.cli_args import plain_text
from samdp.deep.sweep.spec import SpecError
from samdp.deep.sweep.spec_parse import load_spec

__all__ = ["main", "parse_run"]


def parse_run(s: str) -> tuple[str, int, Path]:
    """``METHOD:SEED=RUN_DIR`` -> ``(method, seed, run_dir)``, for ``--run``."""
    try:
        key, path = s.split("=", 1)
        method, seed = key.rsplit(":", 1)
        return method, int(seed), Path(path)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--run wants METHOD:SEED=RUN_DIR, got {s!r}") from None


def main(argv: list[str] | None = None) -> int:
    """``python -m samdp.deep.sweep.adopt``; returns the exit status."""
    from samdp.deep.sweep import adopt
    from samdp.deep.sweep.adopt import adopt_results, adopt_run, adopt_sweep
    from samdp.deep.sweep.runner import default_out

    p = argparse.ArgumentParser(prog="python -m samdp.deep.sweep.adopt",
                                description=plain_text(adopt.__doc__),
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("spec", help="sweep spec (YAML)")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--from-sweep", type=Path, metavar="OLD_DIR",
                     help="adopt every finished trial of this sweep directory that computes what "
                          "a trial of SPEC computes")
    src.add_argument("--from-results", type=Path, metavar="DIR",
                     help="adopt the trials recorded in DIR/results.jsonl (with --run: the "
                          "recorded agents' runs)")
    p.add_argument("--run", action="append", type=parse_run, default=[],
                   metavar="METHOD:SEED=RUN_DIR", help="a finished run to adopt (repeatable)")
    p.add_argument("--records-only", action="store_true",
                   help="with --from-results: adopt a recorded training trial whose agent is "
                        "neither finished in OUT nor given by --run as a record without its "
                        "agent file (with its recorded attacks, so that selection ranks it); a "
                        "trial that needs that agent then fails before it starts")
    p.add_argument("--dry-run", action="store_true",
                   help="with --from-sweep or --from-results: list what would be adopted, "
                        "write nothing")
    p.add_argument("--out", help="sweep directory (default: the spec's out or runs/sweeps/NAME)")
    p.add_argument("--env", help="environment of the runs (needed when the sweep has several)")
    args = p.parse_args(argv)
    try:
        spec = load_spec(args.spec)
    except (SpecError, OSError) as e:
        p.exit(2, f"error: {e}\n")
    out = Path(args.out) if args.out else default_out(spec)
    if args.from_sweep is not None and args.run:
        p.error("--run goes without --from-sweep")
    if args.records_only and args.from_results is None:
        p.error("--records-only goes with --from-results")
    if args.from_sweep is not None or args.from_results is not None:
        try:
            if args.from_sweep is not None:
                what = str(args.from_sweep)
                n = len(adopt_sweep(spec, out, args.from_sweep, dry_run=args.dry_run))
            else:
                what = str(args.from_results / "results.jsonl")
                runs = {(method, seed): run_dir for method, seed, run_dir in args.run}
                n = len(adopt_results(spec, out, args.from_results, runs, dry_run=args.dry_run,
                                      records_only=args.records_only))
        except (ValueError, FileNotFoundError, RuntimeError) as e:
            print(f"error: {e}", file=sys.stderr)
            return 1
        print(f"{n} trial(s) of {what} "
              + ("would be adopted into " if args.dry_run else "adopted into ") + str(out))
        return 0
    if args.dry_run:
        p.error("--dry-run goes with --from-sweep or --from-results")
    if not args.run:
        p.error("give --run, --from-sweep or --from-results")
    status = 0
    for method, seed, run_dir in args.run:
        try:
            adopt_run(spec, out, method, seed, run_dir, env=args.env)
        except (SpecError, ValueError, FileNotFoundError) as e:
            print(f"error: {method}:{seed}={run_dir}: {e}", file=sys.stderr)
            status = 1
    return status
